"""Sweep workers that start warm: the warm-up run, the pool initializer, and rows that do not
depend on how (or whether) a process was warmed."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from clutch_twin.bench import runner
from clutch_twin.study import task
from clutch_twin.study.backends import ProcessBackend
from clutch_twin.study.task import RunSpec, run_point, warm

ROOT = Path(__file__).resolve().parents[1]
HMCVT = str(ROOT / "config" / "hmcvt.yaml")
ENGAGE = str(ROOT / "config" / "programs" / "engage.yaml")
SHORT = ("program.steps[0].wait.time=0.3", "program.steps[2].wait.time=0.3")

_MARK: list[str] = []


def _mark(text: str) -> None:
    _MARK.append(text)


def _marks(_: int) -> tuple[list[str], int]:
    return list(_MARK), os.getpid()


@pytest.fixture
def cold(monkeypatch):
    """This process counts as never warmed; run_program calls are recorded (and not run)."""
    calls: list[dict] = []
    monkeypatch.setattr(task, "_WARM", set())
    monkeypatch.setattr(runner, "run_program", lambda cfg, prog, bag, **k: calls.append({"bag": bag, **k}))
    return calls


def test_the_warm_up_runs_once_per_process_without_a_bag_and_capped(cold):
    spec = RunSpec(HMCVT, ENGAGE, SHORT, max_duration=3600.0)
    warm(spec)
    warm(spec)
    assert len(cold) == 1
    assert cold[0]["bag"] is None and cold[0]["study"] is True
    assert cold[0]["max_duration"] == task.WARM_DURATION


@pytest.mark.parametrize("spec", [
    RunSpec("/nonexistent/bench.yaml", ENGAGE),
    RunSpec(HMCVT, ENGAGE, ("solenoid_valve.k1.line_pressure=abc",)),
    RunSpec(HMCVT, "/nonexistent/program.yaml"),
])
def test_a_warm_up_of_a_bad_spec_never_raises_and_runs_nothing(cold, spec):
    warm(spec)
    assert cold == []


def test_every_pool_worker_runs_the_initializer_before_its_tasks():
    with ProcessBackend(2, _mark, ("ready",)) as pool:
        results = pool.map(_marks, [(i,) for i in range(6)])
    assert all(marks == ["ready"] for marks, _ in results)
    assert all(pid != os.getpid() for _, pid in results)


def _point_in_fresh_process(warm_first: bool) -> dict:
    code = (
        "import json, sys\n"
        "from clutch_twin.study.task import RunSpec, run_point, warm\n"
        f"spec = RunSpec({HMCVT!r}, {ENGAGE!r}, {SHORT!r})\n"
        + ("warm(spec)\n" if warm_first else "")
        + "print(json.dumps(run_point(spec, 3, ['clutch_plant.k1.mu_slip=0.07'])))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_point_after_the_warm_up_gives_the_result_of_a_cold_process():
    cold_result = _point_in_fresh_process(warm_first=False)
    warm_result = _point_in_fresh_process(warm_first=True)
    assert cold_result["status"] == "done"
    assert warm_result == cold_result
    in_process = json.loads(json.dumps(run_point(RunSpec(HMCVT, ENGAGE, SHORT), 3,
                                                 ["clutch_plant.k1.mu_slip=0.07"])))
    assert in_process == cold_result


def test_forked_spawned_and_serial_sweeps_write_the_same_rows(tmp_path):
    """Forked workers inherit the parent's warm-up; spawned ones warm in the initializer."""
    code = (
        "import json, multiprocessing, sys\n"
        "from pathlib import Path\n"
        "from clutch_twin.bench.sweep import run_sweep\n"
        "multiprocessing.set_start_method(sys.argv[1])\n"
        f"rows = run_sweep({HMCVT!r}, {ENGAGE!r}, ['clutch_plant.k1.mu_slip=0.04,0.08,0.12'],\n"
        f"                 Path(sys.argv[2]), fixed={list(SHORT)!r}, jobs=int(sys.argv[3]), quiet=True)\n"
        "print(json.dumps(rows))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = {}
    for method, jobs in (("fork", 1), ("fork", 2), ("spawn", 2)):
        proc = subprocess.run([sys.executable, "-c", code, method, str(tmp_path / f"{method}{jobs}"), str(jobs)],
                              env=env, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
        out[(method, jobs)] = json.loads(proc.stdout.strip().splitlines()[-1])
        assert (tmp_path / f"{method}{jobs}" / "sweep.csv").read_text() == \
            (tmp_path / "fork1" / "sweep.csv").read_text()
    assert [r["status"] for r in out[("fork", 1)]] == ["done"] * 3
    assert out[("fork", 2)] == out[("fork", 1)]
    assert out[("spawn", 2)] == out[("fork", 1)]


def test_on_the_pool_a_failing_warm_up_and_a_failing_point_leave_the_other_points_done(tmp_path, monkeypatch):
    """Forked workers inherit the patched runner: the warm-up (base config) and mu_slip 0.08 raise."""
    from clutch_twin.bench.sweep import run_sweep
    real = runner.run_program

    def flaky(cfg, program, *a, **k):
        if cfg.pack["k1"].mu_slip not in (0.05, 0.12):     # the file's 0.04 (the warm-up) raises
            raise FloatingPointError("solver diverged (injected)")
        return real(cfg, program, *a, **k)
    monkeypatch.setattr(runner, "run_program", flaky)
    monkeypatch.setattr(task, "_WARM", set())
    out = tmp_path / "s"
    rows = run_sweep(HMCVT, ENGAGE, ["clutch_plant.k1.mu_slip=0.05,0.08,0.12"], out, fixed=SHORT, jobs=2,
                     quiet=True)
    assert [r["status"] for r in rows] == ["done", "error", "done"]
    assert "FloatingPointError: solver diverged (injected)" in rows[1]["error"]
    streamed = [json.loads(line) for line in (out / "points.jsonl").read_text().splitlines()]
    assert sorted(r["point"] for r in streamed) == [0, 1, 2]
