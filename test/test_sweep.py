"""`clutch-twin sweep`: parameter studies over a grid of overrides."""
from __future__ import annotations

import csv
from pathlib import Path

import pytest

from clutch_twin.cli import main

ROOT = Path(__file__).resolve().parents[1]
HMCVT = str(ROOT / "config" / "hmcvt.yaml")
ENGAGE = str(ROOT / "config" / "programs" / "engage.yaml")


def test_sweep_runs_the_full_grid_and_writes_the_metrics(tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main(["sweep", "--config", HMCVT, "--program", ENGAGE, "--out", str(out), "--jobs", "2",
                 "--vary", "solenoid_valve.k1.line_pressure=3e6,4e6",
                 "--vary", "clutch_plant.k1.mu_slip=0.04,0.12"])
    assert code == 0
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert len(rows) == 4
    peaks = {(float(r["solenoid_valve.k1.line_pressure"]), float(r["clutch_plant.k1.mu_slip"])):
             float(r["k1.peak_torque"]) for r in rows}
    assert peaks[(3e6, 0.04)] == pytest.approx(954.0, rel=0.03)
    assert peaks[(4e6, 0.12)] == pytest.approx(1352.0, rel=0.03)
    slip = {(float(r["solenoid_valve.k1.line_pressure"]), float(r["clutch_plant.k1.mu_slip"])):
            float(r["k1.slip_time"]) for r in rows}
    assert slip[(4e6, 0.04)] < slip[(3e6, 0.04)]
    assert "k1.peak_torque" in capsys.readouterr().out
    assert (out / "sweep.json").is_file()


@pytest.mark.parametrize("vary, match", [
    ("solenoid_valve.k1.line_pressure", "NODE.PARAM=V1,V2"),
    ("solenoid_valve.k1.line_pressure=7e6", "exceeds the pack limit"),
    ("clutch_plant.k1.mu_slipp=0.1", "unknown parameter"),
])
def test_bad_sweep_axes_exit_2_before_running(tmp_path, capsys, vary, match):
    code = main(["sweep", "--config", HMCVT, "--program", ENGAGE, "--out", str(tmp_path / "s"),
                 "--vary", vary])
    assert code == 2 and match in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_sweep_never_overwrites_an_existing_output(tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    code = main(["sweep", "--config", HMCVT, "--program", ENGAGE, "--out", str(out),
                 "--vary", "clutch_plant.k1.mu_slip=0.04"])
    assert code == 2 and "--force" in capsys.readouterr().err
