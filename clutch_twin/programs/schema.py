"""Shift programs: the YAML schema and its strict validation.

A program is a named sequence of steps run by
:class:`clutch_twin.programs.executor.ProgramExecutor`::

    name: engage
    description: single engagement of k1
    limits:                       # optional; abort when exceeded
      max_plate_temperature: 300  # °C (measured), null = no limit
      max_slip_time: 8.0          # s a commanded pack may slip, null = no limit
      lock_threshold: 1.0         # rad/s; |slip| at or below counts as locked
    steps:
      - name: spin up
        set:                      # applied at step start
          motor_speed: 230.38     # rad/s, or {ramp_to: v, duration: s}
          motor_torque_limit: 2000  # N·m
          brake_current: 0.14     # A, or {ramp_to: v, duration: s}
          load_motor_torque: 2.2  # N·m absorbed (dynamometer load motor), or a ramp
          valve: {k1: 0}          # per pack, 0 (drained) .. 1, or a ramp
          actuator: {c1: 0}       # dry clutch release actuator, 0 (released) .. 1 (engaged),
                                  # a ramp, or {profile: exponential, closure: s, tau: s, to: 1}
        wait: {time: 3.0}         # s
      - name: engage
        set: {valve: {k1: 1}}
        wait:
          until: {slip_below: {pack: k1, value: 0.5}, hold: 0.0}
          timeout: 10.0           # s from step start; null/absent = no timeout
          on_timeout: abort       # or continue (go to the next step)

Conditions (one per ``until``): ``slip_below``/``slip_above`` ``{pack, value
[rad/s]}`` compare ``|slip|``; ``pressure_below``/``pressure_above`` ``{pack,
value [Pa]}``; ``temperature_below``/``temperature_above`` ``{pack, value
[°C]}``; ``speed_below``/``speed_above`` ``{shaft: input|output, value
[rad/s]}`` compare ``|speed|``.  ``below`` is ``<``, ``above`` is ``>``.
``hold`` [s] asks the condition to stay true that long without interruption.
A step without ``wait`` advances at once.  ``{repeat: N, name: cycle, steps: [...]}``
in a step list stands for its steps N times (expanded when the program is read;
the step names get `` [cycle i/N]``); blocks may nest.  ``log_every: M`` in a block logs
only repetitions 1, M, 2M, ... (the judder study's "cycle 1, then every 4th": ``M = 4``, 26 of
100 cycles): their steps have ``Step.log`` true, the others false, and a runner that honours
it (the centrifugal dyno's, :mod:`clutch_twin.bench.centrifugal`; over DDS the recorder,
:mod:`clutch_twin.nodes.log_gate`) records no periodic topics during the unlogged ones.

A ``profile`` (:mod:`clutch_twin.programs.profiles`) runs, like a ramp, from
the value in force at step start to ``to`` (default 1) over ``closure`` [s]
with time constant ``tau`` [s] (default ``closure/3``).

Validation is strict: unknown keys, wrong types, negative times, valve values
outside [0, 1], unknown packs and empty programs raise :class:`ProgramError`
with the key path, e.g. ``steps[2].wait.until.slip_below.pack``.
"""
from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Sequence, Union

from clutch_twin.config import LocatedError, read_yaml_file
from clutch_twin.programs.profiles import PROFILES

__all__ = [
    "ProgramError", "Program", "Limits", "Step", "StepCommands", "Ramp", "Wait",
    "Condition", "CONDITIONS", "Key", "SECTIONS", "load_program", "parse_program", "Profile",
]

_PACK_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


class ProgramError(LocatedError):
    """A shift program is invalid (or does not fit the bench it is run on).

    ``file`` names the program file, ``key`` the key path
    (``steps[2].wait.until.slip_below.pack``) and ``reason`` the problem.
    """


@dataclass(frozen=True)
class Key:
    """What one program key accepts; the parser and the JSON Schema
    (:mod:`clutch_twin.programs.json_schema`) both read it, so a key is declared once.

    ``kind``: ``number``, ``count`` (a whole number), ``time`` (s, >= 0; > 0 with
    ``lo_exclusive``), ``string``,
    ``choice`` (one of ``choices``), ``setpoint`` (a number or ``{ramp_to, duration}``),
    ``per_pack`` (mapping pack name → setpoint), or ``section`` (a mapping described by
    ``SECTIONS[section]``) / ``list`` (a list of such mappings).  ``unit`` as in the
    messages; ``lo``/``hi`` bounds; ``nullable``: ``null`` means "not set".
    """

    kind: str
    doc: str = ""
    unit: str = "-"
    lo: float | None = None
    hi: float | None = None
    lo_exclusive: bool = False
    required: bool = False
    nullable: bool = False
    default: Any = None
    choices: tuple[str, ...] = ()
    section: str = ""


def key(kind: str, doc: str = "", **kw: Any) -> dict[str, Key]:
    """Dataclass-field metadata declaring a program key (see :class:`Key`)."""
    return {"key": Key(kind, doc, **kw)}


@dataclass(frozen=True)
class Ramp:
    """Linear ramp from the value in force at step start to ``ramp_to`` over ``duration`` [s]."""

    ramp_to: float
    duration: float


@dataclass(frozen=True)
class Profile:
    """Shaped transition (``kind`` in :data:`~clutch_twin.programs.profiles.PROFILES`) from the
    value in force at step start to ``to`` over ``closure`` [s], time constant ``tau`` [s]."""

    kind: str
    closure: float
    tau: float
    to: float = 1.0


Setpoint = Union[float, Ramp, Profile]


@dataclass(frozen=True)
class StepCommands:
    """Commands a step applies at its start; ``None`` (or an absent pack) keeps the value in force.

    ``valve`` per pack [-] (0..1), ``motor_speed`` [rad/s],
    ``motor_torque_limit`` [N·m], ``brake_current`` [A], ``actuator`` per
    dry clutch [-] (0 released .. 1 engaged).
    """

    valve: dict[str, Setpoint] = field(default_factory=dict, metadata=key(
        "per_pack", "valve command per pack, 0 = drained .. 1 = full line pressure", lo=0.0,
        hi=1.0))
    motor_speed: Setpoint | None = field(default=None, metadata=key(
        "setpoint", "drive speed set-point", unit="rad/s"))
    motor_torque_limit: float | None = field(default=None, metadata=key(
        "number", "drive torque limit", unit="N·m", lo=0.0))
    brake_current: Setpoint | None = field(default=None, metadata=key(
        "setpoint", "powder-brake excitation current", unit="A", lo=0.0))
    actuator: dict[str, Setpoint] = field(default_factory=dict, metadata=key(
        "per_pack_profile", "dry-clutch release actuator per clutch, 0 = released .. 1 = engaged, "
        "or a {profile, closure[, tau, to]} engagement profile", lo=0.0, hi=1.0))
    load_motor_torque: Setpoint | None = field(default=None, metadata=key(
        "setpoint", "dynamometer load-motor torque set-point", unit="N·m", lo=0.0))


# condition name -> (quantity, above, subject key, unit)
CONDITIONS: dict[str, tuple[str, bool, str, str]] = {
    "slip_below": ("slip", False, "pack", "rad/s"),
    "slip_above": ("slip", True, "pack", "rad/s"),
    "pressure_below": ("pressure", False, "pack", "Pa"),
    "pressure_above": ("pressure", True, "pack", "Pa"),
    "temperature_below": ("temperature", False, "pack", "°C"),
    "temperature_above": ("temperature", True, "pack", "°C"),
    "speed_below": ("speed", False, "shaft", "rad/s"),
    "speed_above": ("speed", True, "shaft", "rad/s"),
}
SHAFTS = ("input", "output")


@dataclass(frozen=True)
class Condition:
    """``quantity`` of ``subject`` (a pack, or shaft ``input``/``output``) below/above ``value``.

    ``kind`` is the YAML name (``slip_below``...).  Slip and speed compare
    magnitudes.  ``hold`` [s]: the condition must be true that long without
    interruption.
    """

    kind: str
    subject: str
    value: float
    hold: float = 0.0

    @property
    def quantity(self) -> str:
        """``slip``, ``pressure``, ``temperature`` or ``speed``."""
        return CONDITIONS[self.kind][0]

    @property
    def above(self) -> bool:
        """True for ``*_above`` (``>``), False for ``*_below`` (``<``)."""
        return CONDITIONS[self.kind][1]

    @property
    def unit(self) -> str:
        return CONDITIONS[self.kind][3]

    def describe(self) -> str:
        """Human form, e.g. ``"slip_below k1 0.5 rad/s (hold 1 s)"``."""
        text = f"{self.kind} {self.subject} {self.value:g} {self.unit}"
        return f"{text} (hold {self.hold:g} s)" if self.hold > 0 else text


@dataclass(frozen=True)
class Wait:
    """When a step ends: after ``time`` [s], or when ``until`` holds.

    ``timeout`` [s] is counted from step start (``None``: wait indefinitely);
    on timeout the program aborts (``on_timeout="abort"``) or goes on to the
    next step (``"continue"``).
    """

    time: float | None = None
    until: Condition | None = None
    timeout: float | None = None
    on_timeout: str = "abort"


@dataclass(frozen=True)
class Step:
    """One program step: ``set`` applied at its start, then ``wait`` (``None``: advance at once)."""

    name: str
    set: StepCommands
    wait: Wait | None = None
    log: bool = True        # False: a repeat block's ``log_every`` leaves this cycle unlogged


@dataclass(frozen=True)
class Limits:
    """Safety limits checked while the program runs (``None``: not checked).

    ``max_plate_temperature`` [°C]: abort when any measured plate temperature
    exceeds it.  ``max_slip_time`` [s]: abort when a pack whose valve command
    is > 0 slips with ``|slip| > lock_threshold`` [rad/s] continuously for
    longer than this.
    """

    max_plate_temperature: float | None = field(default=None, metadata=key(
        "number", "abort above this measured plate temperature (null = no limit)", unit="°C",
        lo=-273.15, lo_exclusive=True, nullable=True))
    max_slip_time: float | None = field(default=None, metadata=key(
        "time", "abort when a commanded pack slips longer than this (null = no limit)",
        lo_exclusive=True, nullable=True))
    lock_threshold: float = field(default=1.0, metadata=key(
        "number", "|slip| at or below counts as locked", unit="rad/s", lo=0.0,
        lo_exclusive=True, default=1.0))


@dataclass(frozen=True)
class Program:
    """A validated shift program; ``source`` is the file it came from."""

    name: str
    description: str
    limits: Limits
    steps: tuple[Step, ...]
    source: str = "<program>"

    @property
    def packs_used(self) -> set[str]:
        """Packs the program commands or tests."""
        used: set[str] = set()
        for step in self.steps:
            used.update(step.set.valve)
            used.update(step.set.actuator)
            until = step.wait.until if step.wait else None
            if until is not None and CONDITIONS[until.kind][2] == "pack":
                used.add(until.subject)
        return used


# --------------------------------------------------------------------------- the key table

def _keys_of(cls: type) -> dict[str, Key]:
    return {f.name: f.metadata["key"] for f in fields(cls)}


#: Every mapping of a program file and its keys: the one definition the parser and the
#: JSON Schema read.  ``set`` and ``limits`` come from the fields of :class:`StepCommands`
#: and :class:`Limits` (a new command is one field there); conditions from :data:`CONDITIONS`.
SECTIONS: dict[str, dict[str, Key]] = {
    "program": {
        "name": Key("string", "program name", required=True),
        "description": Key("string", "free text", default=""),
        "limits": Key("section", "safety limits checked while the program runs",
                      section="limits"),
        "steps": Key("list", "the steps, run in order", required=True, section="step"),
    },
    "limits": _keys_of(Limits),
    "step": {
        "name": Key("string", "step name (default: step <index>)"),
        "set": Key("section", "commands applied at step start", section="set"),
        "wait": Key("section", "when the step ends (absent: at once)", section="wait"),
    },
    "set": _keys_of(StepCommands),
    "wait": {
        "time": Key("time", "end after this time"),
        "until": Key("section", "end when this condition holds", section="until"),
        "timeout": Key("time", "from step start; null/absent = no timeout", lo_exclusive=True,
                       nullable=True),
        "on_timeout": Key("choice", "abort the program or go on to the next step",
                          choices=("abort", "continue"), default="abort"),
    },
    "ramp": {
        "ramp_to": Key("number", "value at the end of the ramp", required=True),
        "duration": Key("time", "ramp duration", required=True),
    },
    "repeat": {
        "repeat": Key("count", "how many times the steps run", required=True, lo=1.0),
        "name": Key("string", "label of the block (step names get [name i/N]; default repeat)"),
        "steps": Key("list", "the steps repeated (steps or repeat blocks)", required=True,
                     section="step"),
        "log_every": Key("count", "log (record) the first repetition and then every N-th "
                         "only, e.g. 4: 1, 4, 8, ... (the judder study); default 1 = every one",
                         lo=1.0, default=1),
    },
    "profile": {
        "profile": Key("choice", "profile shape", required=True, choices=tuple(PROFILES)),
        "closure": Key("time", "closure time, kiss point to full engagement", required=True,
                       lo_exclusive=True),
        "tau": Key("time", "time constant (default closure/3)", lo_exclusive=True),
        "to": Key("number", "value at the end of the profile", lo=0.0, hi=1.0, default=1.0),
    },
}


# --------------------------------------------------------------------------- validation

class _Parser:
    """Strict reader of program data; every error names ``file`` and the key path."""

    def __init__(self, file: str, packs: Sequence[str]) -> None:
        self.file = file
        self.packs = list(packs)

    def error(self, key: str, reason: str) -> ProgramError:
        return ProgramError(self.file, key, reason)

    @staticmethod
    def join(key: str, child: str) -> str:
        return f"{key}.{child}" if key else child

    def mapping(self, value: Any, key: str, allowed: Sequence[str],
                required: Sequence[str] = ()) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.error(key or "<top level>", f"expected a mapping, got {_show(value)}")
        for k in value:
            if not isinstance(k, str):
                raise self.error(self.join(key, str(k)), "keys must be strings")
            if k not in allowed:
                close = difflib.get_close_matches(k, allowed, n=1, cutoff=0.6)
                hint = f"did you mean {close[0]}? " if close else ""
                raise self.error(self.join(key, k), f"unknown key ({hint}allowed: {', '.join(allowed)})")
        for k in required:
            if k not in value:
                raise self.error(self.join(key, k), "missing (required)")
        return value

    def number(self, value: Any, key: str, unit: str, *, lo: float | None = None,
               hi: float | None = None, lo_exclusive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"expected a number{'' if unit == '-' else f' [{unit}]'}, got {_show(value)}")
        v = float(value)
        if not math.isfinite(v):
            raise self.error(key, f"must be finite, got {v!r}")
        u = "" if unit == "-" else f" {unit}"
        if lo is not None and (v <= lo if lo_exclusive else v < lo):
            raise self.error(key, f"must be {'>' if lo_exclusive else '>='} {lo:g}{u}, got {v:g}")
        if hi is not None and v > hi:
            raise self.error(key, f"must be <= {hi:g}{u}, got {v:g}")
        return v

    def time(self, value: Any, key: str, *, positive: bool = False) -> float:
        return self.number(value, key, "s", lo=0.0, lo_exclusive=positive)

    def string(self, value: Any, key: str, *, choices: Sequence[str] | None = None) -> str:
        if not isinstance(value, str):
            raise self.error(key, f"expected a string, got {_show(value)}")
        if choices is not None and value not in choices:
            raise self.error(key, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def pack(self, value: Any, key: str) -> str:
        if not isinstance(value, str):
            raise self.error(key, f"expected a pack name, got {_show(value)}")
        if value not in self.packs:
            known = ", ".join(self.packs) if self.packs else "none configured"
            raise self.error(key, f"unknown pack {value!r} (packs: {known})")
        return value

    # ---- program parts

    def section(self, value: Any, key: str, name: str) -> dict[str, Any]:
        """``value`` checked as the mapping ``SECTIONS[name]`` (keys only)."""
        keys = SECTIONS[name]
        return self.mapping(value, key, tuple(keys), required=tuple(k for k, v in keys.items()
                                                                    if v.required))

    def value(self, spec: Key, value: Any, key: str) -> Any:
        """A ``number``/``time``/``setpoint``/``per_pack`` value as ``spec`` declares it."""
        if spec.nullable and value is None:
            return None
        if spec.kind == "number":
            return self.number(value, key, spec.unit, lo=spec.lo, hi=spec.hi,
                               lo_exclusive=spec.lo_exclusive)
        if spec.kind == "time":
            return self.time(value, key, positive=spec.lo_exclusive)
        if spec.kind == "setpoint":
            return self.setpoint(value, key, spec.unit, lo=spec.lo, hi=spec.hi)
        if spec.kind in ("per_pack", "per_pack_profile"):
            if not isinstance(value, dict):
                raise self.error(key, f"expected a mapping of pack: command, got {_show(value)}")
            out: dict[str, Setpoint] = {}
            for pack, v in value.items():
                pkey = self.join(key, str(pack))
                self.pack(pack, pkey)
                if spec.kind == "per_pack_profile" and isinstance(v, dict) and "profile" in v:
                    out[pack] = self.profile(v, pkey)
                else:
                    out[pack] = self.setpoint(v, pkey, spec.unit, lo=spec.lo, hi=spec.hi)
            return out
        raise AssertionError(f"no generic parser for kind {spec.kind!r}")

    def program(self, data: Any) -> Program:
        if data is None:
            raise self.error("<top level>", "empty program")
        top = self.section(data, "", "program")
        name = self.string(top["name"], "name")
        if not name.strip():
            raise self.error("name", "must not be empty")
        description = self.string(top.get("description", ""), "description")
        limits = self.limits(top["limits"], "limits") if "limits" in top else Limits()
        steps_data = top["steps"]
        if not isinstance(steps_data, list):
            raise self.error("steps", f"expected a list of steps, got {_show(steps_data)}")
        if not steps_data:
            raise self.error("steps", "a program needs at least one step")
        steps = tuple(self.steps(steps_data, "steps"))
        return Program(name, description, limits, steps, self.file)

    def steps(self, items: list[Any], key: str, suffix: str = "", log: bool = True) -> list[Step]:
        """Steps of a list, ``repeat`` blocks expanded in place (names get ``[i/N]``; with
        ``log_every: M`` the repetitions other than 1, M, 2M, ... get ``log`` False)."""
        out: list[Step] = []
        for i, item in enumerate(items):
            ikey = f"{key}[{i}]"
            if isinstance(item, dict) and "repeat" in item:
                d = self.section(item, ikey, "repeat")
                count = d["repeat"]
                if isinstance(count, bool) or not isinstance(count, int) or count < 1:
                    raise self.error(self.join(ikey, "repeat"),
                                     f"expected a whole number >= 1, got {_show(count)}")
                body = d["steps"]
                bkey = self.join(ikey, "steps")
                if not isinstance(body, list) or not body:
                    raise self.error(bkey, "expected a non-empty list of steps")
                label = self.string(d.get("name", "repeat"), self.join(ikey, "name"))
                every = d.get("log_every", 1)
                if isinstance(every, bool) or not isinstance(every, int) or every < 1:
                    raise self.error(self.join(ikey, "log_every"),
                                     f"expected a whole number >= 1, got {_show(every)}")
                for n in range(count):
                    logged = log and (n == 0 or (n + 1) % every == 0)
                    out.extend(self.steps(body, bkey, f"{suffix} [{label} {n + 1}/{count}]",
                                          logged))
                continue
            step = self.step(item, ikey, len(out))
            out.append(Step(step.name + suffix, step.set, step.wait, log) if suffix else step)
        return out

    def limits(self, data: Any, key: str) -> Limits:
        d = self.section(data, key, "limits")
        return Limits(**{name: self.value(spec, d[name], self.join(key, name))
                         for name, spec in SECTIONS["limits"].items() if name in d})

    def step(self, data: Any, key: str, index: int) -> Step:
        d = self.section(data, key, "step")
        name = self.string(d["name"], self.join(key, "name")) if "name" in d else f"step {index}"
        commands = self.commands(d["set"], self.join(key, "set")) if "set" in d else StepCommands()
        wait = self.wait(d["wait"], self.join(key, "wait")) if "wait" in d else None
        return Step(name, commands, wait)

    def setpoint(self, value: Any, key: str, unit: str, *, lo: float | None = None,
                 hi: float | None = None) -> Setpoint:
        if isinstance(value, dict):
            d = self.section(value, key, "ramp")
            return Ramp(self.number(d["ramp_to"], self.join(key, "ramp_to"), unit, lo=lo, hi=hi),
                        self.time(d["duration"], self.join(key, "duration")))
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            what = "a number" if unit == "-" else f"a number [{unit}]"
            raise self.error(key, f"expected {what} or {{ramp_to, duration}}, got {_show(value)}")
        return self.number(value, key, unit, lo=lo, hi=hi)

    def commands(self, data: Any, key: str) -> StepCommands:
        d = self.section(data, key, "set")
        return StepCommands(**{name: self.value(spec, d[name], self.join(key, name))
                               for name, spec in SECTIONS["set"].items() if name in d})

    def profile(self, value: dict[str, Any], key: str) -> Profile:
        d = self.mapping(value, key, ("profile", "closure", "tau", "to"),
                         required=("profile", "closure"))
        kind = self.string(d["profile"], self.join(key, "profile"), choices=PROFILES)
        closure = self.time(d["closure"], self.join(key, "closure"), positive=True)
        tau = (self.time(d["tau"], self.join(key, "tau"), positive=True) if "tau" in d
               else closure / 3.0)
        to = self.number(d.get("to", 1.0), self.join(key, "to"), "-", lo=0.0, hi=1.0)
        return Profile(kind, closure, tau, to)

    def wait(self, data: Any, key: str) -> Wait:
        d = self.section(data, key, "wait")
        if "time" in d and "until" in d:
            raise self.error(key, "give either time or until, not both")
        if "time" in d:
            for extra in ("timeout", "on_timeout"):
                if extra in d:
                    raise self.error(self.join(key, extra), "only allowed with until")
            return Wait(time=self.time(d["time"], self.join(key, "time")))
        if "until" not in d:
            raise self.error(key, "needs time or until")
        until = self.condition(d["until"], self.join(key, "until"))
        timeout = d.get("timeout")
        if timeout is not None:
            timeout = self.time(timeout, self.join(key, "timeout"), positive=True)
        on_timeout = "abort"
        if "on_timeout" in d:
            on_timeout = self.string(d["on_timeout"], self.join(key, "on_timeout"),
                                     choices=("abort", "continue"))
            if timeout is None:
                raise self.error(self.join(key, "on_timeout"), "needs a timeout")
        return Wait(until=until, timeout=timeout, on_timeout=on_timeout)

    def condition(self, data: Any, key: str) -> Condition:
        d = self.mapping(data, key, (*CONDITIONS, "hold"))
        kinds = [k for k in d if k in CONDITIONS]
        if not kinds:
            raise self.error(key, f"needs one condition ({', '.join(CONDITIONS)})")
        if len(kinds) > 1:
            raise self.error(key, f"only one condition per wait, got {', '.join(kinds)}")
        kind = kinds[0]
        hold = self.time(d["hold"], self.join(key, "hold")) if "hold" in d else 0.0
        quantity, _, subject_key, unit = CONDITIONS[kind]
        ckey = self.join(key, kind)
        c = self.mapping(d[kind], ckey, (subject_key, "value"), required=(subject_key, "value"))
        skey = self.join(ckey, subject_key)
        if subject_key == "pack":
            subject = self.pack(c["pack"], skey)
        else:
            subject = self.string(c["shaft"], skey, choices=SHAFTS)
        magnitude = quantity in ("slip", "speed")
        value = self.number(c["value"], self.join(ckey, "value"), unit,
                            lo=0.0 if magnitude else None)
        return Condition(kind, subject, value, hold)


def _show(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, (dict, list)):
        return f"a {type(value).__name__}"
    return repr(value)


def _check_packs(packs: Sequence[str], file: str) -> None:
    if isinstance(packs, str):
        raise ProgramError(file, "<packs>", f"expected a list of pack names, got {packs!r}")
    for p in packs:
        if not isinstance(p, str) or not _PACK_NAME.match(p):
            raise ProgramError(file, "<packs>", f"invalid pack name {p!r}")


def parse_program(data: Any, packs: Sequence[str], file: str = "<program>") -> Program:
    """Validate parsed program YAML ``data`` against the bench's ``packs``."""
    _check_packs(packs, file)
    return _Parser(str(file), packs).program(data)


def load_program(path: str | Path, packs: Sequence[str]) -> Program:
    """Read and validate the program file at ``path`` for a bench with ``packs``."""
    data = read_yaml_file(path, ProgramError, nulls=True)
    return parse_program(data, packs, str(path))

