"""Tests for clutch_twin.programs: schema validation and the executor."""
from __future__ import annotations

import math
import pickle
import textwrap
from pathlib import Path
from typing import Callable

import pytest

from clutch_twin.programs import (
    Commands,
    Measurements,
    Program,
    ProgramError,
    ProgramExecutor,
    Ramp,
    load_program,
    parse_program,
)

ROOT = Path(__file__).resolve().parents[1]
PROGRAMS = sorted((ROOT / "config" / "programs").glob("*.yaml"))
PACKS = ("k1", "k2")
DT = 1e-3  # s, controller period used by the simulated loops


@pytest.fixture
def write(tmp_path: Path) -> Callable[[str], Path]:
    """Write program text (dedented) to a file in ``tmp_path``; return its path."""
    def _write(text: str) -> Path:
        path = tmp_path / "program.yaml"
        path.write_text(textwrap.dedent(text), encoding="utf-8")
        return path
    return _write


def program(steps: list, limits: dict | None = None, packs: tuple[str, ...] = PACKS) -> Program:
    data: dict = {"name": "test", "steps": steps}
    if limits is not None:
        data["limits"] = limits
    return parse_program(data, packs, "test.yaml")


def meas(t: float, w_in: float = 0.0, w_out: float = 0.0, pressure: dict | None = None,
         temperature: dict | None = None) -> Measurements:
    return Measurements(t, w_in, w_out, 0.0, 0.0, pressure or {}, temperature or {})


def executor(prog: Program, ratios: dict | None = None, **kw) -> ProgramExecutor:
    return ProgramExecutor(prog, PACKS, ratios or {"k1": 1.0, "k2": 1.0}, **kw)


def run_until(ex: ProgramExecutor, t_end: float, make: Callable[[float], Measurements] = meas,
              ) -> list[tuple[float, Commands]]:
    """Update ``ex`` every DT from the current step up to ``t_end``; return (t, commands)."""
    out = []
    for i in range(int(round(t_end / DT)) + 1):
        t = i * DT
        out.append((t, ex.update(make(t))))
    return out


# ------------------------------------------------------------------ shipped programs

@pytest.mark.parametrize("path", PROGRAMS, ids=lambda p: p.name)
def test_every_shipped_program_loads(path: Path) -> None:
    packs = ("c1",) if path.name.startswith("dry_") else PACKS     # the dry-clutch rig's disc
    prog = load_program(path, packs)
    assert prog.steps
    assert prog.source == str(path)


def test_programs_are_shipped() -> None:
    assert {p.name for p in PROGRAMS} >= {"engage.yaml", "hm1_to_hm2.yaml"}


def test_engage_program_matches_the_hmcvt_study() -> None:
    prog = load_program(ROOT / "config/programs/engage.yaml", ["k1"])
    assert prog.packs_used == {"k1"}
    spin, engage, hold = prog.steps
    assert spin.set.motor_speed == pytest.approx(2200 * math.pi / 30, abs=0.01)
    assert spin.set.brake_current == 0.0          # the output coasts until the command
    assert spin.set.valve == {"k1": 0.0} and spin.wait.time == 3.0
    assert engage.set.valve == {"k1": 1.0}
    assert 2500.0 * (engage.set.brake_current - 0.02) == pytest.approx(300.0)
    assert (engage.wait.until.kind, engage.wait.until.subject, engage.wait.until.value) == ("slip_below", "k1", 0.5)
    assert (engage.wait.timeout, engage.wait.on_timeout) == (10.0, "abort")
    assert hold.wait.time == 2.0
    assert (prog.limits.max_plate_temperature, prog.limits.max_slip_time) == (300.0, 8.0)


def test_power_shift_energises_k2_before_releasing_k1() -> None:
    prog = load_program(ROOT / "config/programs/hm1_to_hm2.yaml", PACKS)
    valve_steps = [(i, s.set.valve) for i, s in enumerate(prog.steps) if s.set.valve]
    k2_on = next(i for i, v in valve_steps if v.get("k2") == 1.0)
    k1_off = next(i for i, v in valve_steps if v.get("k1") == 0.0 and i > 0)
    assert k2_on < k1_off
    overlap = prog.steps[k2_on].wait
    assert (overlap.until.kind, overlap.until.value, overlap.timeout) == ("pressure_above", 2.5e6, 1.0)
    assert prog.steps[1].wait.until.hold == 1.0


# ------------------------------------------------------------------ validation

GOOD_STEP = "  - {set: {valve: {k1: 1}}, wait: {time: 1}}\n"


@pytest.mark.parametrize(("text", "key", "reason"), [
    ("name: x\nsteps: []\n", "steps", "at least one step"),
    ("name: x\n", "steps", r"missing \(required\)"),
    ("steps:\n" + GOOD_STEP, "name", r"missing \(required\)"),
    ("name: ''\nsteps:\n" + GOOD_STEP, "name", "must not be empty"),
    ("name: x\nstep:\n" + GOOD_STEP, "step", "unknown key .*did you mean steps"),
    ("- 1\n", "<top level>", "expected a mapping"),
    ("", "<top level>", "empty program"),
    ("name: x\nsteps: {a: 1}\n", "steps", "expected a list of steps"),
    ("name: x\nsteps:\n  - 3\n", r"steps\[0\]", "expected a mapping, got 3"),
    ("name: x\nsteps:\n  - {sett: {}}\n", r"steps\[0\]\.sett", "unknown key .*did you mean set"),
    ("name: x\nsteps:\n  - {set: {valve: {k1: 1.5}}}\n", r"steps\[0\]\.set\.valve\.k1",
     "must be <= 1, got 1.5"),
    ("name: x\nsteps:\n  - {set: {valve: {k1: -0.1}}}\n", r"steps\[0\]\.set\.valve\.k1", "must be >= 0"),
    ("name: x\nsteps:\n  - {set: {valve: {k3: 1}}}\n", r"steps\[0\]\.set\.valve\.k3",
     r"unknown pack 'k3' \(packs: k1, k2\)"),
    ("name: x\nsteps:\n  - {set: {valve: {k1: {ramp_to: 2, duration: 1}}}}\n",
     r"steps\[0\]\.set\.valve\.k1\.ramp_to", "must be <= 1"),
    ("name: x\nsteps:\n  - {set: {valve: {k1: {ramp_to: 1, duration: -1}}}}\n",
     r"steps\[0\]\.set\.valve\.k1\.duration", "must be >= 0 s"),
    ("name: x\nsteps:\n  - {set: {valve: {k1: {ramp_to: 1}}}}\n",
     r"steps\[0\]\.set\.valve\.k1\.duration", r"missing \(required\)"),
    ("name: x\nsteps:\n  - {set: {valve: {k1: {ramp_to: 1, duration: 1, shape: s}}}}\n",
     r"steps\[0\]\.set\.valve\.k1\.shape", "unknown key"),
    ("name: x\nsteps:\n  - {set: {valve: 1}}\n", r"steps\[0\]\.set\.valve", "expected a mapping of pack"),
    ("name: x\nsteps:\n  - {set: {motor_speed: fast}}\n", r"steps\[0\]\.set\.motor_speed",
     "expected a number \\[rad/s\\] or \\{ramp_to, duration\\}, got 'fast'"),
    ("name: x\nsteps:\n  - {set: {motor_speed: true}}\n", r"steps\[0\]\.set\.motor_speed", "got True"),
    ("name: x\nsteps:\n  - {set: {brake_current: -0.1}}\n", r"steps\[0\]\.set\.brake_current", "must be >= 0 A"),
    ("name: x\nsteps:\n  - {set: {motor_torque_limit: {ramp_to: 1, duration: 1}}}\n",
     r"steps\[0\]\.set\.motor_torque_limit", "expected a number"),
    ("name: x\nsteps:\n  - {set: {motor_torque_limit: -5}}\n", r"steps\[0\]\.set\.motor_torque_limit",
     "must be >= 0 N·m"),
    ("name: x\nsteps:\n  - {set: {motor_speed: .inf}}\n", r"steps\[0\]\.set\.motor_speed", "must be finite"),
    ("name: x\nsteps:\n  - {wait: {time: -1}}\n", r"steps\[0\]\.wait\.time", "must be >= 0 s, got -1"),
    ("name: x\nsteps:\n  - {wait: {time: '3'}}\n", r"steps\[0\]\.wait\.time", "expected a number \\[s\\], got '3'"),
    ("name: x\nsteps:\n  - {wait: {}}\n", r"steps\[0\]\.wait", "needs time or until"),
    ("name: x\nsteps:\n  - {wait: {time: 1, until: {slip_below: {pack: k1, value: 1}}}}\n",
     r"steps\[0\]\.wait", "either time or until, not both"),
    ("name: x\nsteps:\n  - {wait: {time: 1, timeout: 2}}\n", r"steps\[0\]\.wait\.timeout", "only allowed with until"),
    ("name: x\nsteps:\n  - {wait: {until: {slip_below: {pack: k1, value: 1}}, on_timeout: abort}}\n",
     r"steps\[0\]\.wait\.on_timeout", "needs a timeout"),
    ("name: x\nsteps:\n  - {wait: {until: {slip_below: {pack: k1, value: 1}}, timeout: 1, on_timeout: skip}}\n",
     r"steps\[0\]\.wait\.on_timeout", "must be one of abort, continue, got 'skip'"),
    ("name: x\nsteps:\n  - {wait: {until: {slip_below: {pack: k1, value: 1}}, timeout: 0}}\n",
     r"steps\[0\]\.wait\.timeout", "must be > 0 s"),
    ("name: x\nsteps:\n  - {wait: {until: {}}}\n", r"steps\[0\]\.wait\.until", "needs one condition"),
    ("name: x\nsteps:\n  - {wait: {until: {slip_bellow: {pack: k1, value: 1}}}}\n",
     r"steps\[0\]\.wait\.until\.slip_bellow", "unknown key .*did you mean slip_below"),
    ("name: x\nsteps:\n  - {wait: {until: {slip_below: {pack: k1, value: 1},\n"
     "                            speed_above: {shaft: input, value: 1}}}}\n",
     r"steps\[0\]\.wait\.until", "only one condition per wait, got slip_below, speed_above"),
    ("name: x\nsteps:\n  - {wait: {until: {slip_below: {pack: k1, value: 1}, hold: -1}}}\n",
     r"steps\[0\]\.wait\.until\.hold", "must be >= 0 s"),
    ("name: x\nsteps:\n  - {wait: {until: {slip_below: {value: 1}}}}\n",
     r"steps\[0\]\.wait\.until\.slip_below\.pack", r"missing \(required\)"),
    ("name: x\nsteps:\n  - {wait: {until: {slip_below: {pack: k1, value: -1}}}}\n",
     r"steps\[0\]\.wait\.until\.slip_below\.value", "must be >= 0 rad/s"),
    ("name: x\nsteps:\n  - {wait: {until: {pressure_above: {pack: k1, value: high}}}}\n",
     r"steps\[0\]\.wait\.until\.pressure_above\.value", "expected a number \\[Pa\\]"),
    ("name: x\nsteps:\n  - {wait: {until: {temperature_above: {pack: k1, shaft: input, value: 1}}}}\n",
     r"steps\[0\]\.wait\.until\.temperature_above\.shaft", "unknown key"),
    ("name: x\nsteps:\n  - {wait: {until: {speed_below: {shaft: middle, value: 1}}}}\n",
     r"steps\[0\]\.wait\.until\.speed_below\.shaft", "must be one of input, output"),
    ("name: x\nlimits: {max_slip_time: 0}\nsteps:\n" + GOOD_STEP, r"limits\.max_slip_time", "must be > 0 s"),
    ("name: x\nlimits: {max_plate_temperature: -300}\nsteps:\n" + GOOD_STEP,
     r"limits\.max_plate_temperature", "must be > -273.15"),
    ("name: x\nlimits: {lock_threshold: 0}\nsteps:\n" + GOOD_STEP, r"limits\.lock_threshold", "must be > 0 rad/s"),
    ("name: x\nlimits: {max_temp: 1}\nsteps:\n" + GOOD_STEP, r"limits\.max_temp", "unknown key"),
    ("name: x\nsteps:\n  - {name: 3}\n", r"steps\[0\]\.name", "expected a string, got 3"),
    ("name: x\nsteps:\n  - {set: {valve: {k1: 1}}, wait: {time: 1}}\n  - {set: {valve: {k2: 1}}}\n"
     "  - wait:\n      until:\n        slip_below: {pack: k4, value: 0.5}\n",
     r"steps\[2\]\.wait\.until\.slip_below\.pack", r"unknown pack 'k4' \(packs: k1, k2\)"),
])
def test_bad_program_names_file_key_path_and_reason(write, text: str, key: str, reason: str) -> None:
    path = write(text)
    with pytest.raises(ProgramError, match=rf"^{path}: {key}: .*{reason}") as info:
        load_program(path, PACKS)
    assert info.value.file == str(path)
    assert info.value.key == key.replace("\\", "")


def test_yaml_syntax_error_names_the_line(write) -> None:
    path = write("name: x\nsteps:\n  - {wait: {time: 1}\n")
    with pytest.raises(ProgramError, match=rf"^{path}: line \d+: YAML syntax error"):
        load_program(path, PACKS)


def test_duplicate_key_is_an_error(write) -> None:
    path = write("name: x\nname: y\nsteps:\n" + GOOD_STEP)
    with pytest.raises(ProgramError, match=rf"^{path}: line 2: duplicate key 'name'"):
        load_program(path, PACKS)


def test_missing_program_file_is_a_program_error(tmp_path: Path) -> None:
    with pytest.raises(ProgramError, match="<file>: file not found"):
        load_program(tmp_path / "none.yaml", PACKS)


def test_exponent_values_read_as_numbers(write) -> None:
    path = write("name: x\nsteps:\n  - wait: {until: {pressure_above: {pack: k2, value: 2.5e6}}}\n")
    assert load_program(path, PACKS).steps[0].wait.until.value == 2.5e6


def test_ramp_and_defaults_parse() -> None:
    prog = program([{"set": {"motor_speed": {"ramp_to": 100, "duration": 2}}}])
    step = prog.steps[0]
    assert step.set.motor_speed == Ramp(100.0, 2.0)
    assert step.name == "step 0" and step.wait is None
    assert prog.limits.lock_threshold == 1.0 and prog.limits.max_slip_time is None


def test_program_error_pickles() -> None:
    err = ProgramError("p.yaml", "steps[0].wait", "needs time or until")
    assert str(pickle.loads(pickle.dumps(err))) == "p.yaml: steps[0].wait: needs time or until"


# ------------------------------------------------------------------ executor

def test_status_before_start_is_idle_and_commands_are_initial() -> None:
    ex = executor(program([{"wait": {"time": 1}}]),
                  initial=Commands({"k1": 0.0}, 10.0, 500.0, 0.1))
    assert ex.status.state == "idle" and ex.status.step_index == -1
    assert not ex.status_changed
    c = ex.update(meas(0.0))
    assert c == Commands({"k1": 0.0, "k2": 0.0}, 10.0, 500.0, 0.1)
    assert ex.status.state == "idle"


def test_time_wait_ends_exactly_at_its_duration() -> None:
    ex = executor(program([{"set": {"motor_speed": 100}, "wait": {"time": 1.0}},
                           {"set": {"motor_speed": 200}, "wait": {"time": 0.5}}]))
    ex.start(0.0)
    trace = run_until(ex, 2.0)
    speeds = {round(t, 6): c.motor_speed for t, c in trace}
    assert speeds[0.999] == 100.0 and speeds[1.0] == 200.0
    assert ex.status.state == "done" and ex.status.t == pytest.approx(1.5)


def test_coarse_updates_keep_the_nominal_schedule() -> None:
    ex = executor(program([{"wait": {"time": 1.0}},
                           {"set": {"motor_speed": {"ramp_to": 100, "duration": 1.0}}, "wait": {"time": 5}}]))
    ex.start(0.0)
    c = ex.update(meas(1.25))  # one late update: the ramp started at the nominal 1.0 s
    assert c.motor_speed == pytest.approx(25.0)
    assert ex.status.step_index == 1 and ex.status.t == pytest.approx(1.0)


def test_ramps_interpolate_linearly_and_cross_step_boundaries() -> None:
    ex = executor(program([
        {"set": {"brake_current": {"ramp_to": 1.0, "duration": 2.0}}, "wait": {"time": 1.0}},
        {"set": {"valve": {"k1": {"ramp_to": 0.5, "duration": 0.5}}}, "wait": {"time": 2.0}},
    ]))
    ex.start(0.0)
    values = {round(t, 6): c for t, c in run_until(ex, 3.0)}
    assert values[0.5].brake_current == pytest.approx(0.25)
    assert values[1.5].brake_current == pytest.approx(0.75)  # still ramping in step 1
    assert values[2.5].brake_current == 1.0
    assert values[1.25].valve["k1"] == pytest.approx(0.25)
    assert values[2.0].valve["k1"] == 0.5


def test_new_ramp_starts_from_the_value_in_force() -> None:
    ex = executor(program([
        {"set": {"motor_speed": {"ramp_to": 100, "duration": 1.0}}, "wait": {"time": 0.5}},
        {"set": {"motor_speed": {"ramp_to": 0, "duration": 1.0}}, "wait": {"time": 2.0}},
    ]))
    ex.start(0.0)
    values = {round(t, 6): c.motor_speed for t, c in run_until(ex, 2.0)}
    assert values[0.5] == pytest.approx(50.0)
    assert values[1.0] == pytest.approx(25.0)
    assert values[1.5] == 0.0


def test_condition_with_hold_needs_it_continuously() -> None:
    ex = executor(program([{"wait": {"until": {"pressure_above": {"pack": "k1", "value": 1e6}, "hold": 0.5}}},
                           {"wait": {"time": 10}}]))
    ex.start(0.0)

    def plant(t: float) -> Measurements:
        high = t >= 1.0 and not 1.2 <= t < 1.3  # true from 1.0, drops out for 0.1 s
        return meas(t, pressure={"k1": 2e6 if high else 0.5e6})

    run_until(ex, 3.0, plant)
    assert ex.status.step_index == 1
    assert ex.status.t == pytest.approx(1.8)


def test_condition_is_false_while_its_measurement_is_missing() -> None:
    ex = executor(program([{"wait": {"until": {"temperature_below": {"pack": "k2", "value": 100}}}},
                           {"wait": {"time": 10}}]))
    ex.start(0.0)
    ex.update(meas(0.0, temperature={"k1": 20.0}))
    assert ex.status.step_index == 0
    ex.update(meas(0.001, temperature={"k1": 20.0, "k2": math.nan}))
    assert ex.status.step_index == 0
    ex.update(meas(0.002, temperature={"k1": 20.0, "k2": 20.0}))
    assert ex.status.step_index == 1


@pytest.mark.parametrize(("kind", "subject", "value", "m", "expected"), [
    ("speed_below", "input", 10.0, meas(0, w_in=-20.0), False),   # compares |speed|
    ("speed_below", "output", 10.0, meas(0, w_out=-5.0), True),
    ("speed_above", "input", 10.0, meas(0, w_in=-20.0), True),
    ("slip_above", "k1", 10.0, meas(0, w_in=0.0, w_out=20.0), True),
    ("slip_below", "k1", 10.0, meas(0, w_in=100.0, w_out=95.0), True),
    ("pressure_below", "k1", 1e6, meas(0, pressure={"k1": 2e6}), False),
    ("temperature_above", "k2", 80.0, meas(0, temperature={"k2": 90.0}), True),
])
def test_condition_kinds(kind: str, subject: str, value: float, m: Measurements, expected: bool) -> None:
    key = "shaft" if kind.startswith("speed") else "pack"
    ex = executor(program([{"wait": {"until": {kind: {key: subject, "value": value}}}},
                           {"wait": {"time": 1}}]))
    ex.start(0.0)
    ex.update(m)
    assert (ex.status.step_index == 1) is expected


def test_slip_uses_the_pack_ratio() -> None:
    prog = program([{"wait": {"until": {"slip_below": {"pack": "k2", "value": 0.5}}}}, {"wait": {"time": 1}}])
    ex = executor(prog, ratios={"k1": 1.0, "k2": 2.0})
    ex.start(0.0)
    m = meas(0.0, w_in=200.0, w_out=100.0)
    assert ex.slip("k2", m) == 0.0 and ex.slip("k1", m) == 100.0
    ex.update(m)
    assert ex.status.step_index == 1
    ex1 = executor(prog, ratios={"k1": 1.0, "k2": 1.0})
    ex1.start(0.0)
    ex1.update(m)
    assert ex1.status.step_index == 0


def _waiting(on_timeout: str) -> Program:
    return program([{"set": {"valve": {"k1": 1}, "motor_speed": 100, "brake_current": 0.3},
                     "wait": {"until": {"slip_below": {"pack": "k1", "value": 0.5}},
                              "timeout": 1.0, "on_timeout": on_timeout}},
                    {"set": {"valve": {"k2": 1}}, "wait": {"time": 1.0}}])


def test_timeout_abort_aborts_with_reason_and_safe_commands() -> None:
    ex = executor(_waiting("abort"))
    ex.start(0.0)
    trace = run_until(ex, 2.0, lambda t: meas(t, w_in=100.0, w_out=0.0))
    assert ex.status.state == "aborted" and ex.finished
    assert ex.status.t == pytest.approx(1.0)
    assert "timeout after 1 s waiting for slip_below k1 0.5 rad/s" in ex.status.reason
    assert trace[-1][1] == Commands({"k1": 0.0, "k2": 0.0}, 0.0, None, 0.3)


def test_timeout_continue_goes_to_the_next_step_at_the_deadline() -> None:
    ex = executor(_waiting("continue"))
    ex.start(0.0)
    trace = dict((round(t, 6), c) for t, c in run_until(ex, 3.0, lambda t: meas(t, w_in=100.0)))
    assert trace[0.999].valve["k2"] == 0.0 and trace[1.0].valve["k2"] == 1.0
    assert ex.status.state == "done" and ex.status.t == pytest.approx(2.0)


def test_temperature_limit_aborts_and_names_the_pack() -> None:
    ex = executor(program([{"set": {"valve": {"k2": 1}}, "wait": {"time": 10}}],
                          limits={"max_plate_temperature": 300}))
    ex.start(0.0)
    ex.update(meas(0.0, temperature={"k1": 100.0, "k2": 300.0}))
    assert ex.status.state == "running"
    c = ex.update(meas(0.001, temperature={"k1": 100.0, "k2": 301.5}))
    assert ex.status.state == "aborted"
    assert "max_plate_temperature" in ex.status.reason and "k2" in ex.status.reason
    assert "301.5 °C" in ex.status.reason
    assert c.valve == {"k1": 0.0, "k2": 0.0}


def test_max_slip_time_aborts_a_slipping_commanded_pack() -> None:
    ex = executor(program([{"set": {"valve": {"k1": 0.5}}, "wait": {"time": 10}}],
                          limits={"max_slip_time": 2.0, "lock_threshold": 1.0}))
    ex.start(0.0)
    run_until(ex, 5.0, lambda t: meas(t, w_in=100.0, w_out=90.0))
    assert ex.status.state == "aborted"
    assert ex.status.t == pytest.approx(2.001)
    assert "max_slip_time" in ex.status.reason and "pack k1" in ex.status.reason
    assert "|slip| 10 rad/s" in ex.status.reason


def test_max_slip_time_ignores_released_packs_and_resets_on_lock() -> None:
    ex = executor(program([{"set": {"valve": {"k1": 1}}, "wait": {"time": 6}}],
                          limits={"max_slip_time": 2.0}))
    ex.start(0.0)

    def plant(t: float) -> Measurements:
        # k1 commanded: slips 1.5 s, locks briefly, slips 1.5 s again; k2 released: always slips
        locked = 1.5 <= t < 1.6 or t >= 3.1
        return meas(t, w_in=100.0, w_out=100.0 if locked else 50.0)

    ex2 = executor(program([{"set": {"valve": {"k1": 1}}, "wait": {"time": 6}}], limits={"max_slip_time": 2.0}),
                   ratios={"k1": 1.0, "k2": 3.0})
    ex2.start(0.0)
    run_until(ex, 6.5, plant)
    run_until(ex2, 6.5, plant)
    assert ex.status.state == "done"
    assert ex2.status.state == "done", "k2 slips all the time but its valve is 0"


def test_abort_keeps_brake_current_and_torque_limit() -> None:
    ex = executor(program([{"set": {"valve": {"k1": 1, "k2": 0.5}, "motor_speed": 200, "motor_torque_limit": 800,
                                    "brake_current": {"ramp_to": 1.0, "duration": 1.0}},
                            "wait": {"time": 10}}]))
    ex.start(0.0)
    run_until(ex, 0.4)
    ex.abort("estop", 0.4)
    after = [ex.update(meas(t)) for t in (0.5, 1.0, 5.0)]
    expected = Commands({"k1": 0.0, "k2": 0.0}, 0.0, 800.0, pytest.approx(0.4))
    assert all(c == expected for c in after)
    assert ex.status.reason == "estop" and ex.status.state == "aborted"


def test_abort_from_idle_or_done_reaches_the_safe_state_and_keeps_first_reason() -> None:
    ex = executor(program([{"set": {"valve": {"k1": 1}, "motor_speed": 50}}]))
    ex.start(0.0)
    assert ex.status.state == "done" and ex.update(meas(0.1)).valve["k1"] == 1.0
    ex.abort("estop", 0.2)
    ex.abort("second", 0.3)
    assert ex.status.reason == "estop" and ex.status.t == 0.2
    assert ex.update(meas(0.4)).valve == {"k1": 0.0, "k2": 0.0}
    idle = executor(program([{"wait": {"time": 1}}]), initial=Commands({"k1": 1.0}, 30.0))
    idle.abort("estop", 0.0)
    assert idle.update(meas(0.0)) == Commands({"k1": 0.0, "k2": 0.0}, 0.0)


def test_done_holds_the_last_commands() -> None:
    ex = executor(program([{"set": {"valve": {"k1": 1}, "motor_speed": {"ramp_to": 100, "duration": 2}},
                            "wait": {"time": 1.0}}]))
    ex.start(0.0)
    run_until(ex, 3.0)
    assert ex.status.state == "done" and ex.finished
    assert ex.update(meas(5.0)) == Commands({"k1": 1.0, "k2": 0.0}, pytest.approx(50.0), None, 0.0)


def test_status_changed_is_true_once_per_change() -> None:
    ex = executor(program([{"wait": {"time": 0.01}}, {"wait": {"time": 0.01}}]))
    seen = []
    ex.start(0.0)
    assert ex.status_changed and (ex.status.step_index, ex.status.state) == (0, "running")
    for i in range(40):
        ex.update(meas(i * DT))
        if ex.status_changed:
            seen.append((ex.status.step_index, ex.status.state))
        assert not ex.status_changed, "reading clears the flag"
    assert seen == [(1, "running"), (1, "done")]
    assert ex.status.t == pytest.approx(0.02)
    ex.update(meas(1.0))
    assert not ex.status_changed, "updates after done change nothing"


def test_steps_without_wait_advance_at_once() -> None:
    ex = executor(program([{"set": {"motor_speed": 10}}, {"set": {"brake_current": 0.2}},
                           {"set": {"valve": {"k1": 1}}, "wait": {"time": 1}}]))
    ex.start(2.0)
    assert ex.status.step_index == 2 and ex.commands == Commands({"k1": 1.0, "k2": 0.0}, 10.0, None, 0.2)


def test_start_while_running_is_refused_and_restart_after_done_works() -> None:
    ex = executor(program([{"set": {"motor_speed": 10}, "wait": {"time": 1}}]))
    ex.start(0.0)
    with pytest.raises(RuntimeError, match="already running"):
        ex.start(0.5)
    ex.update(meas(1.0))
    assert ex.status.state == "done"
    ex.start(2.0)
    assert ex.status.state == "running" and ex.status.t == 2.0


@pytest.mark.parametrize(("packs", "ratios", "match"), [
    (["k1"], {"k1": 1.0}, r"program uses pack\(s\) k2 the bench does not have \(packs: k1\)"),
    (["k1", "k2"], {"k1": 1.0}, "no gear ratio for pack k2"),
    (["k1", "k2"], {"k1": 1.0, "k2": 0.0}, "ratio of pack k2 must be a finite non-zero"),
])
def test_executor_rejects_a_program_that_does_not_fit_the_bench(packs, ratios, match) -> None:
    prog = program([{"set": {"valve": {"k2": 1}}}])
    with pytest.raises(ProgramError, match=rf"^test\.yaml: <\w+>: {match}"):
        ProgramExecutor(prog, packs, ratios)


# ------------------------------------------------------------------ scripted plants

class ScriptedBench:
    """A few lines of arithmetic standing in for the bench (not physics).

    The motor follows its speed command at once; each pack's pressure follows
    ``3 MPa * valve`` with a 50 ms lag; the output shaft is dragged towards
    ``w_in / ratio`` of the pack with the higher pressure (above 1 MPa) at up to
    200 rad/s² per 3 MPa.
    """

    def __init__(self, ratios: dict[str, float]) -> None:
        self.ratios = ratios
        self.w_in = 0.0
        self.w_out = 0.0
        self.p = {k: 0.0 for k in ratios}

    def measure(self, t: float) -> Measurements:
        return Measurements(t, self.w_in, self.w_out, 0.0, 0.0, dict(self.p), {k: 60.0 for k in self.p})

    def step(self, c: Commands) -> None:
        self.w_in = c.motor_speed
        for k in self.p:
            self.p[k] += DT / 0.05 * (3e6 * c.valve[k] - self.p[k])
        k = max(self.p, key=self.p.get)
        if self.p[k] > 1e6:
            target = self.w_in / self.ratios[k]
            rate = 200.0 * self.p[k] / 3e6 * DT
            self.w_out += max(-rate, min(rate, target - self.w_out))


def drive(path: Path, packs: list[str], ratios: dict[str, float], t_max: float = 30.0):
    bench = ScriptedBench(ratios)
    ex = ProgramExecutor(load_program(path, packs), packs, ratios)
    ex.start(0.0)
    entered: dict[str, float] = {}
    valve_on: dict[str, float] = {}
    valve_off: dict[str, float] = {}
    i = 0
    while not ex.finished and i * DT < t_max:
        t = i * DT
        c = ex.update(bench.measure(t))
        if ex.status_changed:
            entered.setdefault(ex.status.step_name if ex.status.state == "running" else ex.status.state,
                               ex.status.t)
        for k, v in c.valve.items():
            if v > 0:
                valve_on.setdefault(k, t)
            elif k in valve_on:
                valve_off.setdefault(k, t)
        bench.step(c)
        i += 1
    return ex, entered, valve_on, valve_off


def test_scripted_bench_runs_engage_program_to_done() -> None:
    ex, entered, valve_on, _ = drive(ROOT / "config/programs/engage.yaml", ["k1"], {"k1": 1.0})
    assert ex.status.state == "done", ex.status.reason
    assert valve_on["k1"] == pytest.approx(3.0)
    assert entered["engage k1"] == pytest.approx(3.0)
    t_lock = entered["locked"]
    assert 3.5 < t_lock < 13.0
    assert entered["done"] == pytest.approx(t_lock + 2.0)
    assert ex.commands.valve == {"k1": 1.0} and ex.commands.motor_speed == pytest.approx(230.38)


def test_scripted_bench_runs_power_shift_with_overlap() -> None:
    ratios = {"k1": 2.0, "k2": 1.2}
    ex, entered, valve_on, valve_off = drive(ROOT / "config/programs/hm1_to_hm2.yaml", ["k1", "k2"], ratios)
    assert ex.status.state == "done", ex.status.reason
    assert valve_on["k1"] == pytest.approx(0.5)
    assert valve_on["k2"] < valve_off["k1"], "k2 must be energised before k1 is released"
    assert entered["release k1"] - entered["energise k2 (overlap)"] < 1.0
    assert entered["done"] == pytest.approx(entered["HM2"] + 2.0)
    assert ex.commands.valve == {"k1": 0.0, "k2": 1.0}
