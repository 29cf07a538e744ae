"""Trace-driven plant: `clutch-twin run --drive-from BAG --drive-topics ...` (issue 5, item 4)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clutch_twin.cli import main

ROOT = Path(__file__).resolve().parents[1]
HMCVT = str(ROOT / "config" / "hmcvt.yaml")
ENGAGE = str(ROOT / "config" / "programs" / "engage.yaml")


@pytest.fixture(scope="module")
def measured_3mpa(tmp_path_factory) -> Path:
    """A 'measured' run at 3 MPa line pressure."""
    out = tmp_path_factory.mktemp("ref") / "bag"
    assert main(["run", "--config", HMCVT, "--program", ENGAGE, "--out", str(out),
                 "--set", "solenoid_valve.k1.line_pressure=3e6"]) == 0
    return out


@pytest.mark.parametrize("topic", ["truth/pressure/k1", "/bench/sensors/pressure/k1"])
def test_imposed_pressure_trace_overrides_the_hydraulics(measured_3mpa, tmp_path, capsys, topic):
    import json
    out = tmp_path / "driven"
    # the config says 4 MPa; the imposed 3 MPa trace must win
    assert main(["run", "--config", HMCVT, "--program", ENGAGE, "--out", str(out),
                 "--drive-from", str(measured_3mpa), "--drive-topics", topic]) == 0
    peak = json.loads((out / "clutch_twin_summary.json").read_text())["packs"]["k1"]["peak_torque"]
    assert peak == pytest.approx(954.0, rel=0.03)
    if topic.startswith("truth"):
        capsys.readouterr()
        assert main(["compare", str(measured_3mpa), str(out)]) == 0


def test_brake_torque_and_motor_speed_traces_drive_the_plant(measured_3mpa, tmp_path):
    from clutch_twin.bag.reader import read_topics
    out = tmp_path / "driven"
    # an electric drive (2000 N·m) can follow the recorded engine speed; the diesel's droop governor cannot
    assert main(["run", "--config", HMCVT, "--program", ENGAGE, "--out", str(out),
                 "--set", "drive_motor.motor_type=electric", "--set", "drive_motor.rated_power=500e3",
                 "--drive-from", str(measured_3mpa),
                 "--drive-topics", "truth/joint_states:brake,truth/joint_states:motor"]) == 0
    ref = read_topics(measured_3mpa, ["truth/joint_states"])["truth/joint_states"]
    got = read_topics(out, ["truth/joint_states"])["truth/joint_states"]
    b = ref.names.index("brake")
    n = min(len(ref.t), len(got.t))
    # the brake torque of each period is the trace at the period's end: the truth samples agree
    diff = abs(abs(got.fields["effort"][:n, b]) - abs(ref.fields["effort"][:n, b])).max()
    assert diff < 1e-6
    # the drive follows the recorded speed through its own controller
    m = ref.names.index("motor")
    err = abs(got.fields["velocity"][:n, m] - ref.fields["velocity"][:n, m])
    # a PI speed loop dips under the 954 N·m engagement but tracks the recorded speed otherwise
    assert float(np.median(err)) < 0.5 and err[-1] < 0.5


@pytest.mark.parametrize("spec, message", [
    ("truth/pressure/k9", "not in the bag"),
    ("truth/joint_states:wheel", "cannot drive the plant"),
    ("valve/k1/command", "cannot drive the plant"),
])
def test_bad_drive_topics_exit_2_naming_the_bag_and_spec(measured_3mpa, tmp_path, capsys, spec, message):
    code = main(["run", "--config", HMCVT, "--program", ENGAGE, "--out", str(tmp_path / "o"),
                 "--drive-from", str(measured_3mpa), "--drive-topics", spec])
    err = capsys.readouterr().err
    assert code == 2 and str(measured_3mpa) in err and message in err
    assert not (tmp_path / "o").exists()


def test_drive_from_a_missing_bag_exits_2(tmp_path, capsys):
    code = main(["run", "--config", HMCVT, "--program", ENGAGE, "--out", str(tmp_path / "o"),
                 "--drive-from", str(tmp_path / "nope"), "--drive-topics", "truth/pressure/k1"])
    assert code == 2 and "nope" in capsys.readouterr().err
