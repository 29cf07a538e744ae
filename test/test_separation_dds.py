"""The separation bench over DDS: ``clutch_plant`` publishes the plate-stack truth.

One ``clutch-twin launch --composed --lockstep`` run of a short separation program on
``config/separation_bench.yaml``, recorded: ``truth/plates/k1`` and
``truth/temperature_field/k1`` are in the bag with the in-process layout, and (lockstep
computes the same periods in the same order as ``clutch-twin run``) with the in-process
values; ``clutch-twin analyze separation`` works on the bag and gives the in-process
figures.  Lockstep makes the run independent of the machine's load; composed mode keeps
it to one process.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag.reader import read_topics
from clutch_twin.cli import main
from clutch_twin.launcher import launch
from rosutil import reserve_domain, ros_env

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "config" / "separation_bench.yaml"
PLATES = "/bench/truth/plates/k1"
FIELD = "/bench/truth/temperature_field/k1"

PROGRAM = """\
name: separation_dds
limits:
  max_plate_temperature: 350.0
steps:
  - name: hold output, spin up
    set: {brake_current: 2.0, motor_speed: 75.40, valve: {k1: 0.0}}
    wait: {time: 0.4}
  - name: press
    set: {valve: {k1: 1.0}}
    wait: {time: 0.5}
  - name: separate
    set: {valve: {k1: 0.0}}
    wait: {time: 0.6}
"""


def _logs(folder: Path) -> str:
    return "\n".join(f"== {p.name}\n{p.read_text()[-3000:]}" for p in sorted(folder.glob("*.log")))


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(in-process bag, lockstep composed DDS bag) of the same program."""
    tmp = tmp_path_factory.mktemp("sep_dds")
    program = tmp / "separation_dds.yaml"
    program.write_text(PROGRAM, encoding="utf-8")
    ref = tmp / "inproc"
    assert main(["run", "--config", str(BENCH), "--program", str(program), "--out", str(ref)]) == 0
    dds = tmp / "dds"
    with reserve_domain() as domain:
        code = launch(BENCH, program, record=dds, extra_env=ros_env(domain), lockstep=True,
                      composed=True, startup_timeout=120, log_dir=tmp / "logs")
    assert code == 0, "the lockstep run did not end done:\n" + _logs(tmp / "logs")
    return ref, dds


def _rows(td) -> np.ndarray:
    return np.hstack([td.fields["position"], td.fields["velocity"], td.fields["effort"]])


def _start(data) -> float:
    """Stamp of the first period the model advanced: the first ``truth/joint_states`` row that
    differs from the held initial state (the spin-up moves the motor at once)."""
    js = data["/bench/truth/joint_states"]
    rows = _rows(js)
    i = 0
    while i < len(rows) and np.array_equal(rows[i], rows[0]):
        i += 1
    return float(js.t[i])


def test_dds_plant_publishes_the_plate_truth_with_the_in_process_layout_and_values(bags):
    ref, dds = bags
    topics = [PLATES, FIELD, "/bench/truth/joint_states"]
    want, got = read_topics(ref, topics), read_topics(dds, topics)
    assert got[PLATES].msgtype == "sensor_msgs/msg/JointState"
    assert list(got[PLATES].names) == list(want[PLATES].names)
    expected = _rows(want[PLATES])
    rows = _rows(got[PLATES])
    n = len(expected)
    assert n == 1500
    # the DDS plates from the bench start on (1 kHz, every period recorded from the first)
    t0 = _start(got)
    i0 = int(np.searchsorted(got[PLATES].t, t0 - 1e-6))
    assert i0 >= 1 and got[PLATES].t[i0] == pytest.approx(t0, abs=1e-9)
    assert np.allclose(np.diff(got[PLATES].t[:i0 + n]), 1e-3, atol=1e-9)
    # lockstep: the same periods in the same order as the in-process run
    np.testing.assert_allclose(rows[i0:i0 + n], expected, rtol=1e-9, atol=1e-15)
    # the field: sensor_msgs/Image 32FC1, 24 x 6, the in-process snapshots (10 Hz from the start)
    f_want, f_got = want[FIELD], got[FIELD]
    assert f_got.msgtype == "sensor_msgs/msg/Image"
    assert int(f_got.fields["height"][0]) == 24 and int(f_got.fields["width"][0]) == 6
    assert len(f_want.t) == 15 and len(f_got.t) >= 15
    a = np.asarray(f_want.fields["data"], dtype=np.uint8)
    b = np.asarray(f_got.fields["data"], dtype=np.uint8)
    # 10 Hz counted from the bench start: the in-process snapshots at the same model times
    j0 = int(np.searchsorted(f_got.t, t0 - 1e-3 + 0.1 - 1e-6))
    assert f_got.t[j0] - t0 == pytest.approx(0.1 - 1e-3, abs=1e-9)
    assert np.array_equal(b[j0:j0 + 15], a)
    assert np.allclose(np.diff(f_got.t[j0:j0 + 15]), 0.1, atol=1e-9)


def test_analyze_separation_works_on_the_launch_bag_with_the_in_process_figures(bags, capsys):
    ref, dds = bags
    figures = []
    for bag in (ref, dds):
        assert main(["analyze", "separation", str(bag), "--json"]) == 0
        figures.append(json.loads(capsys.readouterr().out))
    want, got = figures
    assert got["separation_time"] > 0.0 and math.isfinite(got["separation_time"])
    for key in ("separation_time", "max_separation_speed_mm_s", "torque_peak",
                "mean_contact_stress", "temperature_rise", "temperature_spread",
                "shaft_torque_peak", "shaft_oscillation_amplitude"):
        assert got[key] == pytest.approx(want[key], rel=1e-6), key
    assert got["shaft_oscillation"] == want["shaft_oscillation"]
