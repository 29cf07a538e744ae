"""Lockstep time (issue 9, items 2 and 3): deterministic, independent of CPU load, and equal to
the in-process run.

The lockstep handshake removes the one-period device-to-device latency of the real-time
wiring (the plant steps with the valve, drive and brake outputs of the same period, as
``BenchDevices.step`` does), so the truth of a lockstep run equals ``clutch-twin run`` of the
same program: the only difference is the one period the bench holds its initial state while
the controller starts (DDS truth has one leading sample more, dropped here).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag.reader import read_topics
from clutch_twin.cli import main
from clutch_twin.launcher import launch
from rosutil import cpu_hog

ROOT = Path(__file__).resolve().parents[1]
HMCVT = ROOT / "config" / "hmcvt.yaml"
TRUTH = ["/bench/truth/joint_states", "/bench/truth/pressure/k1"]

#: k1 engaging against the brake load: fill, torque rise and part of the slip phase (0.3 s)
PROGRAM = """\
name: lockstep_engage
description: k1 engages against the 300 N m load (lockstep test)
steps:
  - name: spin up
    set: {motor_speed: 230.38, brake_current: 0.0, valve: {k1: 0.0}}
    wait: {time: 0.05}
  - name: engage k1
    set: {valve: {k1: 1.0}, brake_current: 0.14}
    wait: {time: 0.25}
"""


def truth_values(bag: Path) -> dict[str, np.ndarray]:
    """Every truth payload of ``bag`` as rows of numbers, in stamp order (stamps left out)."""
    data = read_topics(bag, TRUTH)
    js = data[TRUTH[0]]
    out = {TRUTH[0]: np.hstack([js.fields["position"], js.fields["velocity"],
                                js.fields["effort"]])}
    for topic in TRUTH[1:]:
        series = data[topic]
        out[topic] = np.column_stack([np.asarray(v, dtype=float)
                                      for k, v in series.fields.items()
                                      if k == "fluid_pressure"])
    return out


def drop_held(rows: np.ndarray) -> np.ndarray:
    """Without the leading samples equal to the first one (the bench held before its start)."""
    i = 0
    while i < len(rows) and np.array_equal(rows[i], rows[0]):
        i += 1
    return rows[i:]


def _logs(folder: Path) -> str:
    return "\n".join(f"== {p.name}\n{p.read_text()[-3000:]}" for p in sorted(folder.glob("*.log")))


@pytest.fixture(scope="module")
def program(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("program") / "lockstep_engage.yaml"
    path.write_text(PROGRAM, encoding="utf-8")
    return path


def test_lockstep_runs_are_identical_to_each_other_and_to_the_in_process_run_even_under_load(
        tmp_path: Path, ros_env: dict[str, str], program: Path) -> None:
    ref = tmp_path / "inproc"
    assert main(["run", "--config", str(HMCVT), "--program", str(program), "--out", str(ref)]) == 0
    runs = {}
    # composed on a quiet machine, then one process per device with two busy-loop processes
    # taking both cores of a 2-core machine
    for name, composed, hog in (("composed", True, 0), ("per_process_loaded", False, 2)):
        bag = tmp_path / name
        with cpu_hog(hog, seconds=180.0):
            code = launch(HMCVT, program, record=bag, extra_env=ros_env, lockstep=True,
                          composed=composed, startup_timeout=120, log_dir=tmp_path / f"{name}_logs")
        assert code == 0, f"{name}: the lockstep run did not end done:\n" + _logs(tmp_path / f"{name}_logs")
        runs[name] = truth_values(bag)
    expected = truth_values(ref)
    js, pressure = TRUTH[0], TRUTH[1]
    assert len(expected[js]) == 300
    held = {}
    for name, got in runs.items():
        rows = drop_held(got[js])
        held[name] = len(got[js]) - len(rows)
        assert held[name] >= 1 and len(rows) >= len(expected[js]), name
        # the in-process run and the lockstep runs compute the same periods in the same order
        np.testing.assert_allclose(rows[:300], expected[js], rtol=1e-9, atol=0.0, err_msg=name)
        # the valve's truth (every period, like truth/joint_states) lines up the same way
        p_rows = got[pressure][held[name]:]
        np.testing.assert_allclose(p_rows[:300], expected[pressure], rtol=1e-9, atol=0.0,
                                   err_msg=f"{name} {pressure}")
    # two lockstep runs: identical truth payloads (composed quiet, per process loaded)
    a, b = (r[js][held[name]:] for name, r in runs.items())
    n = min(len(a), len(b))
    assert n >= 300 and np.array_equal(a[:n], b[:n])
