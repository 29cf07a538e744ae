"""`clutch-twin sweep` at scale: validation first, streamed results, failed points, --resume,
designs, program values as axes, and the Dask backend giving the process pool's results."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from clutch_twin.bench import runner
from clutch_twin.cli import main
from clutch_twin.config import ConfigError
from clutch_twin.programs.overrides import apply_program_overrides, parse_key_path
from clutch_twin.programs.schema import ProgramError
from clutch_twin.study.designs import design_points, parse_axes

ROOT = Path(__file__).resolve().parents[1]
HMCVT = str(ROOT / "config" / "hmcvt.yaml")
ENGAGE = str(ROOT / "config" / "programs" / "engage.yaml")
#: a shorter engagement (0.3 s spin-up, 0.3 s after lock-up) to keep the tests quick
SHORT = ["--set", "program.steps[0].wait.time=0.3", "--set", "program.steps[2].wait.time=0.3"]


def _sweep(out: Path, *args: str) -> int:
    return main(["sweep", "--config", HMCVT, "--program", ENGAGE, "--out", str(out), "--quiet",
                 *SHORT, *args])


def _rows(out: Path) -> list[dict[str, str]]:
    return list(csv.DictReader((out / "sweep.csv").open()))


@pytest.mark.parametrize("vary, named", [
    ("solenoid_valve.k1.line_pressure=3e6,abc,4e6", "solenoid_valve.k1.line_pressure=abc"),
    ("solenoid_valve.k1.line_pressure=3e6,4e6,9e6", "solenoid_valve.k1.line_pressure=9e6"),
    ("program.steps[1].set.valve.k1=1.0,1.5", "program.steps[1].set.valve.k1=1.5"),
    ("program.steps[5].set.motor_speed=10,20", "steps has 3 entries"),
])
def test_every_point_is_validated_before_any_run_and_the_bad_one_named(tmp_path, capsys, monkeypatch,
                                                                       vary, named):
    calls = []
    monkeypatch.setattr(runner, "run_program", lambda *a, **k: calls.append(a))
    code = _sweep(tmp_path / "s", "--jobs", "1", "--vary", vary)
    assert code == 2 and named in capsys.readouterr().err
    assert calls == [] and not (tmp_path / "s").exists()


def test_a_failing_point_is_recorded_with_its_error_while_the_others_finish(tmp_path, capsys, monkeypatch):
    real = runner.run_program

    def flaky(cfg, program, *a, **k):
        if cfg.pack["k1"].mu_slip == 0.08:
            raise FloatingPointError("solver diverged (injected)")
        return real(cfg, program, *a, **k)
    monkeypatch.setattr(runner, "run_program", flaky)
    out = tmp_path / "s"
    code = _sweep(out, "--jobs", "1", "--vary", "clutch_plant.k1.mu_slip=0.04,0.08,0.12")
    assert code == 1
    rows = {r["clutch_plant.k1.mu_slip"]: r for r in _rows(out)}
    assert [rows[v]["status"] for v in ("0.04", "0.08", "0.12")] == ["done", "error", "done"]
    assert "FloatingPointError: solver diverged (injected)" in rows["0.08"]["error"]
    assert 0 < float(rows["0.12"]["k1.slip_time"]) < float(rows["0.04"]["k1.slip_time"])
    assert len(json.loads((out / "sweep.json").read_text())) == 3
    assert "point 1 failed" in capsys.readouterr().out


def test_resume_runs_only_the_points_missing_from_the_output(tmp_path, monkeypatch):
    out = tmp_path / "s"
    axis = ["--vary", "clutch_plant.k1.mu_slip=0.04,0.08,0.12"]
    assert _sweep(out, "--jobs", "1", *axis) == 0
    first = _rows(out)
    # as if interrupted after the first point: one complete record and a torn one
    lines = (out / "points.jsonl").read_text().splitlines()
    (out / "points.jsonl").write_text(lines[0] + "\n" + lines[1][:20])
    real, calls = runner.run_program, []

    def counting(cfg, *a, **k):
        calls.append(cfg.pack["k1"].mu_slip)
        return real(cfg, *a, **k)
    monkeypatch.setattr(runner, "run_program", counting)
    assert _sweep(out, "--jobs", "1", "--resume", *axis) == 0
    done_first = json.loads(lines[0])["clutch_plant.k1.mu_slip"]
    assert sorted(calls) == sorted(v for v in (0.04, 0.08, 0.12) if v != done_first)
    assert _rows(out) == first


def test_resume_refuses_a_different_study_and_a_plain_rerun_refuses_the_directory(tmp_path, capsys):
    out = tmp_path / "s"
    assert _sweep(out, "--jobs", "1", "--vary", "clutch_plant.k1.mu_slip=0.04") == 0
    assert _sweep(out, "--jobs", "1", "--vary", "clutch_plant.k1.mu_slip=0.05") == 2
    assert "--resume" in capsys.readouterr().err
    assert _sweep(out, "--jobs", "1", "--resume", "--vary", "clutch_plant.k1.mu_slip=0.05") == 2
    assert "differs from this command in: axes, points" in capsys.readouterr().err
    assert [r["clutch_plant.k1.mu_slip"] for r in _rows(out)] == ["0.04"]


def test_program_values_vary_by_key_path_and_run_takes_them_in_set(tmp_path):
    out = tmp_path / "s"
    assert _sweep(out, "--jobs", "2", "--vary", "program.steps[1].set.brake_current=0.06,0.14") == 0
    rows = {r["program.steps[1].set.brake_current"]: r for r in _rows(out)}
    # a lighter load (0.06 A: 100 N·m instead of 300 N·m) locks up sooner
    assert float(rows["0.06"]["k1.slip_time"]) < float(rows["0.14"]["k1.slip_time"])
    summary = []
    for current in ("0.06", "0.14"):
        bag = tmp_path / f"run_{current}"
        assert main(["run", "--config", HMCVT, "--program", ENGAGE, "--out", str(bag), *SHORT,
                     "--set", f"program.steps[1].set.brake_current={current}"]) == 0
        summary.append(json.loads((bag / "clutch_twin_summary.json").read_text()))
    for current, s in zip(("0.06", "0.14"), summary):
        assert s["packs"]["k1"]["slip_time"] == pytest.approx(float(rows[current]["k1.slip_time"]), abs=1e-12)


def test_lhs_design_samples_each_range_once_per_stratum(tmp_path):
    out = tmp_path / "s"
    assert _sweep(out, "--jobs", "2", "--design", "lhs:4", "--vary", "clutch_plant.k1.mu_slip=0.04:0.12",
                  "--vary", "program.steps[1].set.brake_current=0.06:0.14") == 0
    rows = _rows(out)
    assert len(rows) == 4 and all(r["status"] == "done" for r in rows)
    for key, lo, hi in (("clutch_plant.k1.mu_slip", 0.04, 0.12),
                        ("program.steps[1].set.brake_current", 0.06, 0.14)):
        strata = sorted(int((float(r[key]) - lo) / (hi - lo) * 4) for r in rows)
        assert strata == [0, 1, 2, 3]


def test_sobol_design_is_seeded_and_inside_the_box():
    axes = parse_axes(["a.x=0:1", "b.y=3e6:4e6"])
    pts = design_points(axes, "sobol", 8, seed=3)
    assert pts == design_points(axes, "sobol", 8, seed=3) != design_points(axes, "sobol", 8, seed=4)
    assert len(pts) == 8
    assert all(0 <= float(p[0][1]) <= 1 and 3e6 <= float(p[1][1]) <= 4e6 for p in pts)


@pytest.mark.parametrize("args, match", [
    (["--design", "lhs", "--vary", "clutch_plant.k1.mu_slip=0.04:0.12"], "expected grid, lhs:N or sobol:N"),
    (["--design", "lhs:3", "--vary", "clutch_plant.k1.mu_slip=0.04,0.12"], "give clutch_plant.k1.mu_slip=LO:HI"),
    (["--vary", "clutch_plant.k1.mu_slip=0.04:0.12"], "a range axis needs --design"),
    (["--design", "sobol:4", "--vary", "clutch_plant.k1.mu_slip=0.12:0.04"], "empty range"),
    (["--scheduler", "udp://x:1", "--vary", "clutch_plant.k1.mu_slip=0.04"], "tcp://HOST:PORT"),
])
def test_bad_designs_and_schedulers_exit_2(tmp_path, capsys, args, match):
    assert _sweep(tmp_path / "s", *args) == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_dask_local_cluster_gives_the_results_of_the_process_pool(tmp_path):
    axes = ["--vary", "solenoid_valve.k1.line_pressure=3e6,4e6", "--vary", "clutch_plant.k1.mu_slip=0.04,0.12"]
    assert _sweep(tmp_path / "pool", "--jobs", "2", *axes) == 0
    assert _sweep(tmp_path / "dask", "--scheduler", "local:2", *axes) == 0
    pool = json.loads((tmp_path / "pool" / "sweep.json").read_text())
    dask = json.loads((tmp_path / "dask" / "sweep.json").read_text())
    assert len(pool) == 4 and dask == pool


# --------------------------------------------------------------------------- program overrides

def test_key_paths_are_spelled_as_program_errors_spell_them():
    assert parse_key_path("steps[0].set.valve.k1") == ["steps", 0, "set", "valve", "k1"]
    data = {"name": "p", "steps": [{"set": {"motor_speed": 1.0}}, {"wait": {"time": 1.0}}]}
    new = apply_program_overrides(data, ["program.steps[0].set.motor_speed=37.7",
                                         "program.steps[1].set.valve.k1={ramp_to: 1, duration: 0.3}",
                                         "program.limits.max_slip_time=5"])
    assert new["steps"][0]["set"]["motor_speed"] == 37.7
    assert new["steps"][1]["set"]["valve"]["k1"] == {"ramp_to": 1, "duration": 0.3}
    assert new["limits"] == {"max_slip_time": 5}
    assert data["steps"][0]["set"]["motor_speed"] == 1.0  # the input is not changed


@pytest.mark.parametrize("item, match", [
    ("program.steps[2].set.motor_speed=1", r"steps\[2\].set.motor_speed: steps has 2 entries"),
    ("program.name[0]=x", "name is not a list"),
    ("program.steps.0=1", "malformed key path"),
    ("program.=1", "empty key path"),
])
def test_bad_program_key_paths_name_the_path(item, match):
    data = {"name": "p", "steps": [{"wait": {"time": 1.0}}, {"wait": {"time": 1.0}}]}
    with pytest.raises(ProgramError, match=match):
        apply_program_overrides(data, [item], "prog.yaml")


def test_an_unknown_program_key_is_caught_by_the_schema_with_its_path(tmp_path, capsys):
    code = main(["run", "--config", HMCVT, "--program", ENGAGE, "--out", str(tmp_path / "b"),
                 "--set", "program.steps[0].set.motor_sped=10"])
    err = capsys.readouterr().err
    assert code == 2 and "steps[0].set.motor_sped: unknown key (did you mean motor_speed?" in err


def test_the_sweep_axis_parser_rejects_malformed_items():
    with pytest.raises(ConfigError, match="expected NODE.PARAM=V1"):
        parse_axes(["nodot=1,2"])
    with pytest.raises(ConfigError, match="varied twice"):
        parse_axes(["a.b=1", "a.b=2"])


def test_the_default_process_pool_does_not_import_dask(tmp_path):
    code = (
        "import sys\n"
        "from clutch_twin.cli import main\n"
        f"rc = main(['sweep', '--config', {HMCVT!r}, '--program', {ENGAGE!r}, '--out', {str(tmp_path / 's')!r},"
        f" '--quiet', '--jobs', '2', *{SHORT!r}, '--vary', 'clutch_plant.k1.mu_slip=0.04,0.12'])\n"
        "assert rc == 0, rc\n"
        "assert not [m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')]\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert len(_rows(tmp_path / "s")) == 2
