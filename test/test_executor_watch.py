"""ProgramExecutor.watch: updates it calls quiet change nothing, and every change is announced.

The compiled period loop skips the controller updates a Watch calls quiet, so a
quiet update that changed the executor's state (or its commands) would make the
two loops differ.  These tests run whole programs through the pure-Python runner
with a checking executor: before every update it asks the last watch; a quiet
update must leave the state and the commands exactly as they were.
"""
from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest

from clutch_twin.bench import runner as runner_mod
from clutch_twin.bench.config_model import load_bench_config
from clutch_twin.programs.executor import Commands, Measurements, ProgramExecutor
from clutch_twin.programs.schema import load_program

ROOT = Path(__file__).resolve().parents[1]


def _state(ex: ProgramExecutor) -> dict:
    d = {k: copy.deepcopy(v) for k, v in vars(ex).items() if k not in ("program", "_last_t")}
    return d


class CheckingExecutor(ProgramExecutor):
    """Asserts the Watch contract at every update; counts quiet and changing updates."""

    quiet_updates = 0
    loud_updates = 0
    loud_but_unchanged = 0

    def update(self, m: Measurements) -> Commands:
        w = self.watch()
        if w is None:
            return super().update(m)
        quiet = self.quiet(w, m)
        before = _state(self)
        cmds_before = self._commands.copy()
        out = super().update(m)
        changed = _state(self) != before
        if quiet:
            assert not changed, f"a quiet update at t = {m.t} changed the executor"
            assert out == cmds_before
            CheckingExecutor.quiet_updates += 1
        else:
            CheckingExecutor.loud_updates += 1
            CheckingExecutor.loud_but_unchanged += not changed
        return out


#: a ramped speed and a ramped valve, then a hold (the ramps' updates are not quiet)
RAMPS = """
name: ramps
limits: {max_plate_temperature: 300.0, max_slip_time: 8.0, lock_threshold: 1.0}
steps:
  - name: ramp up
    set: {motor_speed: {ramp_to: 230.38, duration: 0.5}, brake_current: 0.14}
    wait: {time: 0.8}
  - name: engage
    set: {valve: {k1: {ramp_to: 1.0, duration: 0.3}}}
    wait:
      until: {slip_below: {pack: k1, value: 0.5}, hold: 0.2}
      timeout: 5.0
  - name: hold
    wait: {time: 0.5}
"""

#: (bench, program, the least share of quiet updates)
CASES = [("hmcvt.yaml", "engage.yaml", 0.99), ("hmcvt.yaml", "hm1_to_hm2.yaml", 0.99),
         ("single_clutch.yaml", "engage.yaml", 0.99), ("hmcvt.yaml", RAMPS, 0.6)]


@pytest.mark.parametrize("config,program,share", CASES, ids=["engage", "hm1_to_hm2", "single", "ramps"])
def test_updates_a_watch_calls_quiet_change_nothing(monkeypatch, tmp_path, config, program, share):
    cfg = load_bench_config(ROOT / "config" / config)
    if program == RAMPS:
        path = tmp_path / "ramps.yaml"
        path.write_text(RAMPS)
    else:
        path = ROOT / "config" / "programs" / program
    prog = load_program(path, cfg.packs)
    monkeypatch.setattr(runner_mod, "ProgramExecutor", CheckingExecutor)
    CheckingExecutor.quiet_updates = CheckingExecutor.loud_updates = 0
    res = runner_mod.run_program(cfg, prog, None)
    assert res.status == "done", res.reason
    periods = res.duration / cfg.common.device_period
    assert CheckingExecutor.quiet_updates > share * periods
    assert 0 < CheckingExecutor.loud_updates < (1.0 - share) * periods + 50


def _program(tmp_path: Path, text: str):
    p = tmp_path / "p.yaml"
    p.write_text(text)
    cfg = load_bench_config(ROOT / "config" / "hmcvt.yaml")
    return cfg, load_program(p, cfg.packs)


def test_a_ramping_command_gives_no_watch(tmp_path):
    cfg, prog = _program(tmp_path, """
name: ramp
steps:
  - name: ramp
    set: {motor_speed: {ramp_to: 100.0, duration: 1.0}}
    wait: {time: 2.0}
""")
    ex = ProgramExecutor(prog, cfg.packs, cfg.ratios)
    ex.start(0.0)
    m = Measurements(0.5, 0.0, 0.0)
    ex.update(m)
    assert ex.watch() is None
    ex.update(Measurements(1.5, 0.0, 0.0))
    w = ex.watch()
    assert w is not None and w.step_end == pytest.approx(2.0)


def test_a_condition_step_watches_its_condition_and_timeout(tmp_path):
    cfg, prog = _program(tmp_path, """
name: cond
limits: {max_plate_temperature: 250.0, max_slip_time: 3.0, lock_threshold: 1.0}
steps:
  - name: wait
    set: {valve: {k1: 1.0}}
    wait:
      until: {pressure_above: {pack: k1, value: 2.0e6}, hold: 0.5}
      timeout: 4.0
""")
    ex = ProgramExecutor(prog, cfg.packs, cfg.ratios)
    ex.start(1.0)
    m = Measurements(1.001, 100.0, 10.0, pressure={"k1": 1e6, "k2": 0.0}, temperature={"k1": 60.0})
    ex.update(m)
    w = ex.watch()
    assert w.condition == ("pressure", "k1", 2.0e6, True) and not w.expected
    assert w.timeout_at == pytest.approx(5.0) and math.isinf(w.step_end)
    assert w.max_plate_temperature == 250.0
    assert [s[0] for s in w.slip] == ["k1"] and not w.slip[0][2] != w.slip[0][2]  # timer set: slipping
    assert ex.quiet(w, Measurements(1.002, 100.0, 10.0, pressure={"k1": 1e6}, temperature={"k1": 60.0}))
    assert not ex.quiet(w, Measurements(1.002, 100.0, 10.0, pressure={"k1": 3e6}, temperature={"k1": 60.0}))
    assert not ex.quiet(w, Measurements(1.002, 100.0, 10.0, pressure={"k1": 1e6}, temperature={"k1": 260.0}))
    assert not ex.quiet(w, Measurements(1.002, 20.0, 10.0, pressure={"k1": 1e6}, temperature={"k1": 60.0}))
    assert not ex.quiet(w, Measurements(5.0, 100.0, 10.0, pressure={"k1": 1e6}, temperature={"k1": 60.0}))
