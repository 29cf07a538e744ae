"""The compiled period loop (CLUTCH_TWIN_JIT=1, bench/compiled.py) writes the pure-Python run's bag.

Every case runs twice in this process, pure Python (``CLUTCH_TWIN_JIT=0``) and with
the compiled loop, into bags of the same name: the bag files must be equal byte for
byte and the run summaries equal, and the compiled loop must have run nearly every
period (the rest, the periods where something happens, ran in Python).
"""
from __future__ import annotations

from pathlib import Path

import pytest

from clutch_twin.bench import compiled
from clutch_twin.bench.config_model import load_bench_config
from clutch_twin.bench.devices import BenchDevices
from clutch_twin.bench.drive import DriveTraces
from clutch_twin.bench.runner import run_program
from clutch_twin.programs.schema import load_program

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"


@pytest.fixture(scope="module")
def jit_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("jit_cache")


def _both(tmp_path: Path, monkeypatch, jit_cache: Path, config: Path, program: Path,
          overrides=(), storage: str = "mcap"):
    out = {}
    for jit in ("0", "1"):
        monkeypatch.setenv("CLUTCH_TWIN_JIT", jit)
        monkeypatch.setenv("CLUTCH_TWIN_JIT_CACHE", str(jit_cache))
        cfg = load_bench_config(config, list(overrides))
        prog = load_program(program, cfg.packs)
        before = compiled.STATS["periods"]
        bag = tmp_path / jit / "bag"
        res = run_program(cfg, prog, bag, storage=storage)
        files = {f.name: f.read_bytes() for f in sorted(bag.iterdir())}
        out[jit] = (res.as_dict() | {"bag": None}, files, compiled.STATS["periods"] - before,
                    round(res.duration / cfg.common.device_period))
    return out


@pytest.mark.parametrize("config,program,storage,overrides", [
    ("hmcvt.yaml", "hm1_to_hm2.yaml", "mcap", []),
    ("hmcvt.yaml", "engage.yaml", "sqlite3", []),
    ("hmcvt.yaml", "engage.yaml", "mcap", ["drive_motor.motor_type=electric"]),
    ("hmcvt.yaml", "judder_3.yaml", "mcap", []),   # ramped commands: those periods run in Python
])
def test_compiled_loop_writes_the_pure_python_bag_byte_for_byte(tmp_path, monkeypatch, jit_cache,
                                                                config, program, storage, overrides):
    out = _both(tmp_path, monkeypatch, jit_cache, CONFIG / config, CONFIG / "programs" / program,
                overrides, storage=storage)
    (plain, plain_files, plain_fast, periods), (fast, fast_files, fast_periods, _) = out["0"], out["1"]
    assert plain_fast == 0
    assert plain["status"] == "done" and plain["messages"] > 5000
    assert fast == plain
    assert fast_files.keys() == plain_files.keys()
    for name in plain_files:
        assert fast_files[name] == plain_files[name], name
    share = 0.8 if program == "judder_3.yaml" else 0.98
    assert fast_periods > share * periods


def _program(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "program.yaml"
    p.write_text(text)
    return p


ENGAGE = """
name: engage_short
limits: {{max_plate_temperature: 300.0, max_slip_time: {slip_time}, lock_threshold: 1.0}}
steps:
  - name: spin up
    set: {{motor_speed: 230.38, brake_current: 0.0, valve: {{k1: 0.0}}}}
    wait: {{time: 0.5}}
  - name: engage k1
    set: {{valve: {{k1: 1.0}}, brake_current: 0.14}}
    wait:
      until: {{slip_below: {{pack: k1, value: 0.5}}}}
      timeout: {timeout}
  - name: locked
    wait: {{time: 0.5}}
"""


@pytest.mark.parametrize("overrides,slip_time,timeout,reason", [
    (["clutch_plant.interlock_temperature=61.5"], 8.0, 10.0, "plate over-temperature"),
    ([], 8.0, 0.3, "timeout"),
    ([], 0.25, 10.0, "max_slip_time"),
    (["powder_brake.max_slip_power=2.0e3", "powder_brake.overpower_trip_time=0.05"], 8.0, 10.0,
     "brake slip power"),
])
def test_an_abort_stops_both_loops_at_the_same_period(tmp_path, monkeypatch, jit_cache, overrides,
                                                      slip_time, timeout, reason):
    prog = _program(tmp_path, ENGAGE.format(slip_time=slip_time, timeout=timeout))
    out = _both(tmp_path, monkeypatch, jit_cache, CONFIG / "hmcvt.yaml", prog, overrides)
    plain, fast = out["0"], out["1"]
    assert plain[0]["status"] == "aborted" and reason in plain[0]["reason"], plain[0]["reason"]
    assert fast[0] == plain[0]
    assert fast[1] == plain[1]
    assert fast[2] > 0.9 * plain[3]


def test_why_not_names_what_the_compiled_loop_does_not_cover(monkeypatch, jit_cache):
    monkeypatch.setenv("CLUTCH_TWIN_JIT_CACHE", str(jit_cache))
    monkeypatch.setenv("CLUTCH_TWIN_JIT", "0")
    dev = BenchDevices(load_bench_config(CONFIG / "hmcvt.yaml"))
    assert "CLUTCH_TWIN_JIT" in compiled.why_not(dev)
    monkeypatch.setenv("CLUTCH_TWIN_JIT", "1")
    assert compiled.why_not(dev) is None
    traces = DriveTraces(motor_speed=lambda t: 100.0)
    assert "traces" in compiled.why_not(dev, traces)
    assert "actuators" in compiled.why_not(BenchDevices(load_bench_config(CONFIG / "dry_clutch_rig.yaml")))
    assert "plate stack" in compiled.why_not(BenchDevices(load_bench_config(CONFIG / "separation_bench.yaml")))
    assert "temperature-dependent" in compiled.why_not(BenchDevices(load_bench_config(CONFIG / "single_clutch.yaml")))


def test_a_study_point_uses_the_compiled_loop_by_default_with_the_same_result(monkeypatch, jit_cache):
    from clutch_twin.study.task import RunSpec, run_point
    monkeypatch.setenv("CLUTCH_TWIN_JIT_CACHE", str(jit_cache))
    spec = RunSpec(str(CONFIG / "hmcvt.yaml"), str(CONFIG / "programs" / "engage.yaml"))
    point = ["solenoid_valve.k1.line_pressure=3.5e6"]
    monkeypatch.setenv("CLUTCH_TWIN_JIT", "0")
    plain = run_point(spec, 0, point)
    monkeypatch.delenv("CLUTCH_TWIN_JIT")
    before = compiled.STATS["periods"]
    fast = run_point(spec, 0, point)
    assert compiled.STATS["periods"] - before > 0.98 * plain["duration"] / 1e-3
    assert plain["status"] == "done" and fast == plain


def test_a_mode_cache_that_cannot_be_written_runs_those_periods_in_python_with_a_warning(
        tmp_path, monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    monkeypatch.setattr(compiled, "_BY_SOURCE", {})
    monkeypatch.setattr(compiled, "_KERNELS", {})
    monkeypatch.setattr(compiled, "_WARNED", set())
    cfg = load_bench_config(CONFIG / "hmcvt.yaml")
    prog = load_program(CONFIG / "programs" / "engage.yaml", cfg.packs)
    monkeypatch.setenv("CLUTCH_TWIN_JIT", "0")
    plain = run_program(cfg, prog, None).as_dict()
    monkeypatch.setenv("CLUTCH_TWIN_JIT", "1")
    monkeypatch.setenv("CLUTCH_TWIN_JIT_CACHE", str(blocker / "jit"))
    before = compiled.STATS["periods"]
    with pytest.warns(UserWarning, match="runs in Python"):
        res = run_program(cfg, prog, None).as_dict()
    assert compiled.STATS["periods"] == before
    assert res == plain
