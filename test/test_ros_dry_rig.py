"""The dry-clutch rig on DDS (issue 11): ``clutch_actuator`` and ``clamp_load_sensor`` nodes, the
plant taking the dry disc's clamp load from the actuator, the controller running the
exponential profile over ``actuator/<k>/command``, the engine on the flywheel.

Lockstep proves the wiring faithful: its truth equals ``clutch-twin run`` of the same program
(1e-9 relative, as the HMCVT lockstep test; the profile's time is the controller's clock, so
the last digits differ, not bit-identical).  One real-time run checks the lock-up time.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag.reader import read_topics
from clutch_twin.cli import main
from clutch_twin.launcher import launch

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "config" / "dry_clutch_rig.yaml"
FAST = ROOT / "config" / "programs" / "dry_fast.yaml"
SLOW = ROOT / "config" / "programs" / "dry_slow.yaml"
TRUTH = "/bench/truth/joint_states"
CLAMP = "/bench/sensors/clamp_load/c1"
#: real time: lock-up after the bench start within this of the in-process run [s]
REAL_TIME_LOCK_TOLERANCE = 0.05


def truth(bag: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Stamps [s], rows (positions, velocities, efforts) and joint names of the truth."""
    js = read_topics(bag, [TRUTH])[TRUTH]
    rows = np.hstack([js.fields["position"], js.fields["velocity"], js.fields["effort"]])
    return np.asarray(js.t, dtype=float), rows, list(js.names)


def held(rows: np.ndarray) -> int:
    """Leading samples equal to the first one (the DDS bench holds its initial state until the
    controller starts it; the in-process bag starts after the first period)."""
    i = 0
    while i < len(rows) and np.array_equal(rows[i], rows[0]):
        i += 1
    return i


def lock_after_start(bag: Path, dds: bool, threshold: float = 0.1) -> float:
    """Time [s] from the bench start to the first truth sample with |slip of c1| <= threshold."""
    t, rows, names = truth(bag)
    n = len(names)
    start = held(rows) if dds else 0
    t0 = t[start - 1] if dds else 0.0
    slip = rows[start:, n + names.index("c1")]
    return float(t[start + int(np.argmax(np.abs(slip) <= threshold))] - t0)


def _logs(folder: Path) -> str:
    return "\n".join(f"== {p.name}\n{p.read_text()[-3000:]}" for p in sorted(folder.glob("*.log")))


@pytest.fixture(scope="module")
def in_process(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = {}
    for name, program in (("fast", FAST), ("slow", SLOW)):
        bag = tmp_path_factory.mktemp("inproc") / name
        assert main(["run", "--config", str(RIG), "--program", str(program), "--out", str(bag)]) == 0
        out[name] = bag
    return out


@pytest.mark.parametrize("name, program, composed", [
    ("fast", FAST, True),          # all devices in one process
    ("slow", SLOW, False),         # one process per device
])
def test_lockstep_runs_of_both_programs_equal_the_in_process_runs(
        tmp_path: Path, ros_env: dict[str, str], in_process: dict[str, Path], name: str,
        program: Path, composed: bool, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / name
    code = launch(RIG, program, record=bag, extra_env=ros_env, lockstep=True, composed=composed,
                  startup_timeout=120, log_dir=tmp_path / "logs")
    assert code == 0, _logs(tmp_path / "logs")
    t, rows, names = truth(bag)
    _, expected, ref_names = truth(in_process[name])
    assert names == ref_names == ["flywheel", "disc", "shaft", "c1"]
    h = held(rows)
    assert h >= 1 and len(rows) - h >= len(expected)
    np.testing.assert_allclose(rows[h:h + len(expected)], expected, rtol=1e-9, atol=0.0)
    # the dry rig's topics: actuator command and clamp-load sensor from the first period,
    # no valve, pressure or temperature topics
    data = read_topics(bag, [CLAMP, "/bench/actuator/c1/command"])
    assert len(data[CLAMP].t) >= len(t) - 1
    assert data[CLAMP].t[0] <= t[0] + 1e-9
    w = np.asarray(data[CLAMP].fields["wrench.force.z"])
    assert 50.0 < w[0] < 100.0 and w.max() > 3800.0      # kiss point 70 N ... W_max 3.97 kN
    assert max(data["/bench/actuator/c1/command"].fields["data"]) == 1.0
    capsys.readouterr()
    assert main(["info", str(bag)]) == 0
    listing = capsys.readouterr().out
    assert "/bench/valve/" not in listing and "/bench/sensors/pressure" not in listing
    assert "/bench/truth/temperature" not in listing
    # the stability analysis reads the DDS bag as it reads the in-process one
    assert main(["analyze", "stability", str(bag), "--config", str(RIG), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert main(["analyze", "stability", str(in_process[name]), "--config", str(RIG),
                 "--json"]) == 0
    reference = json.loads(capsys.readouterr().out)
    assert result["engagement_s"] == pytest.approx(reference["engagement_s"], abs=2.5e-3)
    assert result["unstable_mode"] == reference["unstable_mode"]
    assert result["unstable_frequency_hz"] == pytest.approx(
        reference["unstable_frequency_hz"], rel=1e-3)


def test_a_real_time_run_locks_up_within_the_stated_tolerance_of_the_in_process_run(
        tmp_path: Path, ros_env: dict[str, str], in_process: dict[str, Path]) -> None:
    bag = tmp_path / "real_time"
    code = launch(RIG, FAST, record=bag, extra_env=ros_env, composed=True,
                  startup_timeout=120, log_dir=tmp_path / "logs")
    assert code == 0, _logs(tmp_path / "logs")
    expected = lock_after_start(in_process["fast"], dds=False)
    assert expected == pytest.approx(1.1, abs=0.002)
    assert lock_after_start(bag, dds=True) == pytest.approx(expected,
                                                            abs=REAL_TIME_LOCK_TOLERANCE)
