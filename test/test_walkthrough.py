"""The README's "Validate against your bench" walk-through, end to end."""
from __future__ import annotations

import json
from pathlib import Path

from clutch_twin.cli import main

ROOT = Path(__file__).resolve().parents[1]
CFG = ROOT / "config"
INITIAL = ["clutch_plant.k1.thermal.initial_temperature=40", "clutch_plant.k1.thermal.oil_temperature=40",
           "clutch_plant.motor.w0=104.72"]     # output shaft at 0: 104.72 rad/s initial slip of k1


def _twin(out: Path, measured: Path, *extra: str) -> None:
    args = ["run", "--config", str(CFG / "single_clutch.yaml"),
            "--program", str(CFG / "programs" / "example_launch.yaml"), "--out", str(out),
            "--drive-from", str(measured), "--drive-topics", "sensors/pressure/k1"]
    for s in INITIAL + list(extra):
        args += ["--set", s]
    assert main(args) == 0


def test_daq_csv_to_pass_fail_report(tmp_path, capsys):
    measured = tmp_path / "measured"
    assert main(["import-csv", str(CFG / "csv_maps" / "example_bench.csv"),
                 "--map", str(CFG / "csv_maps" / "example_map.yaml"), "--out", str(measured)]) == 0
    spec = str(CFG / "compare" / "example_spec.yaml")
    # the uncalibrated twin (light output side) locks up far too early: compare fails (exit 1)
    _twin(tmp_path / "twin0", measured)
    assert main(["compare", str(measured), str(tmp_path / "twin0"), "--signals", spec]) == 1
    # with the bench's output inertia the twin is within the tolerances: exit 0, report written
    _twin(tmp_path / "twin1", measured, "clutch_plant.output_shaft.J=2.0")
    report, js = tmp_path / "report", tmp_path / "metrics.json"
    assert main(["compare", str(measured), str(tmp_path / "twin1"), "--signals", spec,
                 "--report", str(report), "--json", str(js)]) == 0
    assert (report / "index.md").is_file() and (report / "torque_k1.png").is_file()
    metrics = json.loads(js.read_text())
    assert metrics["passed"] is True
    assert "PASS" in capsys.readouterr().out
