"""`clutch-twin fit`: known parameters recovered from a synthetic measured bag, the README
walk-through's output_inertia fix found by the fit, and bad bounds or keys refused."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from clutch_twin.cli import main

ROOT = Path(__file__).resolve().parents[1]
CFG = ROOT / "config"
HMCVT = str(CFG / "hmcvt.yaml")
ENGAGE = str(CFG / "programs" / "engage.yaml")
SHORT = ["--set", "program.steps[0].wait.time=0.3", "--set", "program.steps[2].wait.time=0.3"]
TRUE = {"clutch_plant.k1.mu_slip": 0.06, "clutch_plant.output_shaft.J": 4.5}

SYNTHETIC_SPEC = """\
signals:
  - {name: speed_out, topic: sensors/torque_speed/output, field: velocity, tolerance: {nrmse: 0.02}}
  - {name: speed_in, topic: sensors/torque_speed/input, field: velocity, tolerance: {nrmse: 0.02}}
  - {name: torque_in, topic: sensors/torque_speed/input, field: effort, tolerance: {nrmse: 0.05}}
alignment: {method: none}
clutch:
  packs: [k1]
  tolerance: {lockup_time: 0.01, slip_duration: 0.01, friction_work: 0.02, peak_power: 0.05,
              max_temperature: 1.0}
"""


@pytest.fixture
def synthetic(tmp_path) -> tuple[Path, Path]:
    """A SYNTHETIC 'measured' bag: the twin with known mu_slip and output inertia and another
    sensor-noise seed (7; the fit's twin runs with seed 0), and a spec on its sensor topics.
    Like a DAQ export with slip and clutch-torque channels, it carries truth/joint_states,
    from which the clutch metrics (lock-up time, friction work) are taken."""
    bag = tmp_path / "measured"
    args = ["run", "--config", HMCVT, "--program", ENGAGE, "--out", str(bag), "--seed", "7", *SHORT]
    for k, v in TRUE.items():
        args += ["--set", f"{k}={v}"]
    assert main(args) == 0
    spec = tmp_path / "spec.yaml"
    spec.write_text(SYNTHETIC_SPEC)
    return bag, spec


def test_fit_recovers_two_known_parameters_within_2_percent_in_bounded_runs(tmp_path, synthetic, capsys):
    bag, spec = synthetic
    out = tmp_path / "fit"
    code = main(["fit", "--config", HMCVT, "--program", ENGAGE, "--measured", str(bag), *SHORT,
                 "--signals", str(spec), "--free", "clutch_plant.k1.mu_slip=0.02:0.12",
                 "--free", "clutch_plant.output_shaft.J=2:10", "--max-runs", "30", "--jobs", "2",
                 "--out", str(out), "--quiet"])
    assert code == 0
    res = json.loads((out / "fit.json").read_text())
    assert res["start"] == {"clutch_plant.k1.mu_slip": 0.04, "clutch_plant.output_shaft.J": 5.7}
    for key, true in TRUE.items():
        assert res["values"][key] == pytest.approx(true, rel=0.02)
        assert 0 < res["sigma"][key] < 0.02 * true
    assert res["runs"] <= 30
    assert res["passed_before"] is False and res["passed_after"] is True
    assert (out / "report_before" / "index.md").is_file() and (out / "report_after" / "index.md").is_file()
    assert "compare before: FAIL, after: PASS" in (out / "fit.md").read_text()


WALK_SET = ["clutch_plant.k1.thermal.initial_temperature=40", "clutch_plant.k1.thermal.oil_temperature=40",
            "clutch_plant.motor.w0=104.72"]     # output shaft at 0: 104.72 rad/s initial slip of k1


def test_fit_finds_the_walkthrough_output_inertia_and_its_params_file_passes_compare(tmp_path, capsys):
    measured = tmp_path / "measured"
    assert main(["import-csv", str(CFG / "csv_maps" / "example_bench.csv"),
                 "--map", str(CFG / "csv_maps" / "example_map.yaml"), "--out", str(measured)]) == 0
    spec = str(CFG / "compare" / "example_spec.yaml")
    program = str(CFG / "programs" / "example_launch.yaml")
    drive = ["--drive-from", str(measured), "--drive-topics", "sensors/pressure/k1"]
    fixed = [a for s in WALK_SET for a in ("--set", s)]
    out = tmp_path / "fit"
    code = main(["fit", "--config", str(CFG / "single_clutch.yaml"), "--program", program,
                 "--measured", str(measured), "--signals", spec, *drive, *fixed,
                 "--free", "clutch_plant.output_shaft.J=0.05:5", "--max-runs", "30", "--out", str(out),
                 "--quiet"])
    assert code == 0
    res = json.loads((out / "fit.json").read_text())
    # the README's manual fix is 2.0 kg·m² (the example trace's generator has 2.0 + 0.2 behind the
    # sensor, the twin 0.25 of brake rotor): the fit lands within 10 % of it
    assert res["values"]["clutch_plant.output_shaft.J"] == pytest.approx(2.0, rel=0.10)
    assert res["runs"] <= 30
    # the params file it writes is a complete --config: run + compare pass with it and no --set
    twin = tmp_path / "twin"
    assert main(["run", "--config", str(out / "fitted_params.yaml"), "--program", program,
                 "--out", str(twin), *drive]) == 0
    assert main(["compare", str(measured), str(twin), "--signals", spec]) == 0
    # and the --set lines are the fitted value
    (line,) = (out / "fitted.args").read_text().splitlines()
    assert line.startswith("--set clutch_plant.output_shaft.J=")
    assert float(line.split("=", 1)[1]) == res["values"]["clutch_plant.output_shaft.J"]


@pytest.mark.parametrize("free, match", [
    ("clutch_plant.output_shaft.J=5:1", "empty range"),
    ("clutch_plant.output_shaft.J=1:x", "range bound 'x' is not a number"),
    ("clutch_plant.output_shaft.J=1,2", "expected NODE.PARAM=LO:HI"),
    ("clutch_plant.output_shaft.Ja=1:2", "unknown parameter"),
    ("clutch_plant.output_shaft.J=-1:2", "bound -1 is not a valid value"),
    ("clutch_plant.k1.friction_law=0:1", "bound 0 is not a valid value"),
    ("program.steps[7].set.motor_speed=1:2", "steps has 3 entries"),
    ("program.name=1:2", "name: expected a string"),
])
def test_bad_bounds_or_keys_exit_2_before_any_run(tmp_path, capsys, free, match):
    code = main(["fit", "--config", HMCVT, "--program", ENGAGE, "--measured", str(tmp_path),
                 "--free", free, "--out", str(tmp_path / "fit")])
    assert code == 2 and match in capsys.readouterr().err
    assert not (tmp_path / "fit").exists()


def test_fit_refuses_an_existing_output_and_a_missing_measured_bag(tmp_path, capsys):
    (tmp_path / "fit").mkdir()
    args = ["fit", "--config", HMCVT, "--program", ENGAGE, "--free", "clutch_plant.output_shaft.J=1:9"]
    assert main(args + ["--measured", str(tmp_path), "--out", str(tmp_path / "fit")]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(args + ["--measured", str(tmp_path / "nope"), "--out", str(tmp_path / "f2")]) == 2
    assert "measured bag not found" in capsys.readouterr().err
