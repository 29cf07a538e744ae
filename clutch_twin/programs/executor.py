"""Executing a shift program: measured values in, commands out.

The same :class:`ProgramExecutor` runs in the in-process runner and in the ROS
controller node, so it is pure Python: no ROS, no physics, no clock of its own.
The caller passes the time with every :class:`Measurements` (bench clock, s)
and applies the returned :class:`Commands`.

Semantics
---------
* ``start(t)`` enters step 0 at ``t``.  Entering a step applies its ``set``:
  a number takes effect at once, a ramp runs linearly from the value in force
  at step start to ``ramp_to`` over ``duration``.  A ramp belongs to its
  channel, not its step: it keeps running when the step ends and is replaced
  only when a later step sets the same channel.
* ``update(m)`` evaluates, in this order: the limits (with the commands in
  force since the last update), the step transitions, then the commands at
  ``m.t``.  Several steps can end in one update.
* ``wait: {time: T}`` ends exactly at ``step start + T``; the next step
  starts at that nominal instant (not at the later update that noticed), so
  schedules do not drift with the update rate.  A step without ``wait`` ends
  at its start.
* ``wait: {until: C}`` ends at the first update where ``C`` has been true
  (at every update since) for ``hold`` seconds; the next step starts at
  ``m.t``.  A quantity that is missing from ``m`` or NaN makes ``C`` false.
  If ``timeout`` (from step start) passes first, the program aborts or, with
  ``on_timeout: continue``, goes on at ``step start + timeout``.
* Limits, checked only while running: any measured plate temperature above
  ``max_plate_temperature``; a pack with valve command > 0 whose
  ``|slip| > lock_threshold`` continuously for longer than
  ``max_slip_time``.  Slip of pack ``k``:
  ``speed_input - ratios[k] * speed_output``.
* Abort (a limit, a timeout, or :meth:`ProgramExecutor.abort`, e.g. on
  estop) puts the commands in the safe state of :func:`safe_commands`: every
  valve 0, every dry-clutch actuator 0 (released), motor speed 0, motor
  torque limit unchanged, brake current kept at its value at that instant
  (the brake keeps holding the load).
* When the last step ends the program is done and the commands hold the
  values they had at that instant (ramps still in progress freeze; end a
  program with a wait if a ramp must finish).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

from clutch_twin.programs.profiles import exponential_profile
from clutch_twin.programs.schema import Condition, Profile, Program, ProgramError, Ramp, Setpoint, Step

__all__ = [
    "Commands", "Measurements", "ProgramStatus", "ProgramExecutor", "Watch", "safe_commands",
    "IDLE", "RUNNING", "DONE", "ABORTED",
]

IDLE = "idle"
RUNNING = "running"
DONE = "done"
ABORTED = "aborted"

_EPS = 1e-9  # s; tolerance of time comparisons (sums of controller periods)


@dataclass
class Commands:
    """Commands to the bench (DESIGN §3).

    ``valve`` per pack [-] (0 drained .. 1 full line pressure),
    ``motor_speed`` [rad/s], ``motor_torque_limit`` [N·m] (``None``: never
    set), ``brake_current`` [A], ``actuator`` per dry clutch [-] (0 released
    .. 1 engaged; only clutches the program or the initial commands name),
    ``load_motor_torque`` [N·m] (dynamometer load motor; ``None``: never set).
    """

    valve: dict[str, float]
    motor_speed: float = 0.0
    motor_torque_limit: float | None = None
    brake_current: float = 0.0
    actuator: dict[str, float] = field(default_factory=dict)
    load_motor_torque: float | None = None

    def copy(self) -> Commands:
        return Commands(dict(self.valve), self.motor_speed, self.motor_torque_limit, self.brake_current,
                        dict(self.actuator), self.load_motor_torque)


def safe_commands(commands: Commands) -> Commands:
    """The safe state: every valve 0, every actuator released (0), motor speed 0, torque limit
    and brake current kept."""
    return Commands({k: 0.0 for k in commands.valve}, 0.0, commands.motor_torque_limit,
                    commands.brake_current, {k: 0.0 for k in commands.actuator},
                    commands.load_motor_torque)


@dataclass
class Measurements:
    """Measured sensor values at time ``t`` [s] (bench clock).

    Shaft speeds [rad/s] and torques [N·m] from the torque/speed sensors;
    ``pressure`` [Pa] and ``temperature`` [°C] per pack (a pack may be
    missing until its sensor has reported).
    """

    t: float
    speed_input: float
    speed_output: float
    torque_input: float = 0.0
    torque_output: float = 0.0
    pressure: dict[str, float] = field(default_factory=dict)
    temperature: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class ProgramStatus:
    """Where the program is: ``state`` is idle, running, done or aborted.

    ``step_index`` is -1 before the start; ``reason`` says why it aborted
    (empty otherwise); ``t`` [s] is the time of the last change.
    """

    program: str
    step_index: int
    step_name: str
    state: str
    reason: str
    t: float


@dataclass(frozen=True)
class Watch:
    """What leaves the executor's state unchanged at the next updates (:meth:`ProgramExecutor.watch`).

    While every update sees ``t < until`` and every test below gives its
    ``expected`` result, :meth:`ProgramExecutor.update` changes nothing and
    returns the same commands, so a caller may skip those updates (the compiled
    period loop does) and must call ``update`` at the first one where a test
    fails.  Each test is written as ``update`` evaluates it (same expressions):

    * ``step_end``: ``t >= step_end - 1e-9`` ends a ``wait: {time}`` step (inf: none);
    * ``condition``: ``(quantity, subject, value, above)`` of a ``wait: {until}``
      step, ``expected`` = it held at the last update; ``since``: when it began
      to hold (``t - since >= hold - 1e-9`` ends the step; NaN: not holding);
      ``timeout_at``: ``t >= timeout_at - 1e-9`` (inf: none);
    * ``max_plate_temperature``: a measured temperature above it aborts (NaN: no limit);
    * ``slip``: per commanded pack ``(pack, ratio, since)`` with ``lock_threshold``
      and ``max_slip_time``: ``|slip| > lock_threshold`` must equal ``since`` being
      set (not NaN), and ``t - since > max_slip_time + 1e-9`` aborts.
    """

    until: float
    step_end: float
    condition: tuple[str, str, float, bool] | None
    expected: bool
    since: float
    hold: float
    timeout_at: float
    max_plate_temperature: float
    slip: tuple[tuple[str, float, float], ...]
    lock_threshold: float
    max_slip_time: float


@dataclass
class _Channel:
    """One command channel: ``start`` at ``t0`` going linearly to ``target`` over ``duration``."""

    start: float
    target: float
    t0: float = 0.0
    duration: float = 0.0
    tau: float = 0.0        # > 0: exponential profile with this time constant [s] instead of linear

    def value(self, t: float) -> float:
        if self.duration <= 0.0 or t >= self.t0 + self.duration:
            return self.target
        if t <= self.t0:
            return self.start
        if self.tau > 0.0:
            return exponential_profile(t - self.t0, self.start, self.target, self.duration, self.tau)
        return self.start + (self.target - self.start) * (t - self.t0) / self.duration

    def set(self, setpoint: Setpoint, t: float) -> None:
        start = self.value(t)
        self.tau = 0.0
        if isinstance(setpoint, Profile):
            self.start, self.target, self.t0, self.duration = start, setpoint.to, t, setpoint.closure
            self.tau = setpoint.tau
        elif isinstance(setpoint, Ramp):
            self.start, self.target, self.t0, self.duration = start, setpoint.ramp_to, t, setpoint.duration
        else:
            self.start, self.target, self.t0, self.duration = float(setpoint), float(setpoint), t, 0.0

    def constant_from(self, t: float) -> bool:
        """True when the value no longer changes from ``t`` on."""
        return self.duration <= 0.0 or t >= self.t0 + self.duration

    def hold(self, value: float) -> None:
        self.start = self.target = value
        self.duration = 0.0
        self.tau = 0.0


class ProgramExecutor:
    """Runs ``program`` on a bench with ``packs``; see the module doc for the semantics.

    ``ratios[k]`` is the input/output speed ratio of pack ``k``'s gear when
    the pack is locked; ``initial`` the commands in force before the start
    (default: valves 0, motor speed 0, no torque limit, brake current 0).
    """

    def __init__(self, program: Program, packs: Sequence[str], ratios: Mapping[str, float],
                 initial: Commands | None = None) -> None:
        self.program = program
        self.packs = list(packs)
        src = program.source
        missing = sorted(program.packs_used - set(self.packs))
        if missing:
            raise ProgramError(src, "<packs>", (
                f"program uses pack(s) {', '.join(missing)} the bench does not have "
                f"(packs: {', '.join(self.packs)})"))
        for k in self.packs:
            if k not in ratios:
                raise ProgramError(src, "<ratios>", f"no gear ratio for pack {k}")
            r = ratios[k]
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r == 0:
                raise ProgramError(src, "<ratios>", f"ratio of pack {k} must be a finite non-zero number, got {r!r}")
        self.ratios = {k: float(ratios[k]) for k in self.packs}
        init = initial.copy() if initial is not None else Commands({})
        extra = sorted(set(init.valve) - set(self.packs))
        if extra:
            raise ProgramError(src, "<initial>", f"valve command for unknown pack(s) {', '.join(extra)}")
        self._valve = {k: _Channel(init.valve.get(k, 0.0), init.valve.get(k, 0.0)) for k in self.packs}
        extra = sorted(set(init.actuator) - set(self.packs))
        if extra:
            raise ProgramError(src, "<initial>",
                               f"actuator command for unknown clutch(es) {', '.join(extra)}")
        actuated = sorted(set(init.actuator).union(*(s.set.actuator for s in program.steps)))
        self._actuator = {k: _Channel(init.actuator.get(k, 0.0), init.actuator.get(k, 0.0))
                          for k in actuated}
        self._motor = _Channel(init.motor_speed, init.motor_speed)
        self._brake = _Channel(init.brake_current, init.brake_current)
        load0 = init.load_motor_torque
        self._load = _Channel(load0, load0) if load0 is not None else None
        self._torque_limit = init.motor_torque_limit
        self._commands = self._evaluate(0.0)
        self._state = IDLE
        self._index = -1
        self._step_t0 = 0.0
        self._cond_since: float | None = None
        self._slip_since: dict[str, float | None] = {k: None for k in self.packs}
        self._status = ProgramStatus(program.name, -1, "", IDLE, "", 0.0)
        self._changed = False
        self._last_t = math.nan

    # ------------------------------------------------------------------ public

    @property
    def status(self) -> ProgramStatus:
        """Current status (an immutable snapshot)."""
        return self._status

    @property
    def status_changed(self) -> bool:
        """True once after each status change (start, new step, done, abort); reading clears it."""
        changed, self._changed = self._changed, False
        return changed

    @property
    def finished(self) -> bool:
        """True when done or aborted."""
        return self._state in (DONE, ABORTED)

    @property
    def commands(self) -> Commands:
        """The commands of the last update (a copy)."""
        return self._commands.copy()

    def slip(self, pack: str, m: Measurements) -> float:
        """Measured slip of ``pack`` [rad/s]: ``speed_input - ratios[pack] * speed_output``."""
        return m.speed_input - self.ratios[pack] * m.speed_output

    def start(self, t: float) -> None:
        """Enter step 0 at ``t`` [s]; also restarts a finished program (from the commands in force)."""
        if self._state == RUNNING:
            raise RuntimeError(f"program {self.program.name!r} is already running")
        self._slip_since = {k: None for k in self.packs}
        self._enter(0, t)
        self._settle_timeless(t)
        self._commands = self._evaluate(t)

    def update(self, m: Measurements) -> Commands:
        """Advance to measurement time ``m.t`` and return the commands to apply (a copy)."""
        if self._state != RUNNING:
            return self._commands.copy()
        t = m.t
        self._last_t = t
        reason = self._check_limits(m)
        if reason is not None:
            self.abort(reason, t)
            return self._commands.copy()
        self._process(m)
        if self._state == RUNNING:
            self._commands = self._evaluate(t)
        return self._commands.copy()

    def watch(self) -> Watch | None:
        """The tests under which the next updates change nothing (see :class:`Watch`), or None
        when the next update may change something whatever it measures (not running, a
        command still ramping, a step without a wait, a released pack's slip timer set)."""
        if self._state != RUNNING:
            return None
        t = self._last_t
        if not t >= self._step_t0:
            return None
        channels = [*self._valve.values(), *self._actuator.values(), self._motor, self._brake]
        if self._load is not None:
            channels.append(self._load)
        if not all(ch.constant_from(t) for ch in channels):
            return None
        step = self.program.steps[self._index]
        wait = step.wait
        if wait is None:
            return None
        inf, nan = math.inf, math.nan
        t0 = self._step_t0
        step_end, cond, expected, since, hold, timeout_at = inf, None, False, nan, 0.0, inf
        if wait.time is not None:
            step_end = t0 + wait.time
        else:
            c = wait.until
            assert c is not None
            cond = (c.quantity, c.subject, c.value, c.above)
            expected = self._cond_since is not None
            since = self._cond_since if expected else nan
            hold = c.hold
            if wait.timeout is not None:
                timeout_at = t0 + wait.timeout
        lim = self.program.limits
        slip = []
        if lim.max_slip_time is not None:
            cmds = self._commands
            for k in self.packs:
                since_k = self._slip_since[k]
                if cmds.valve[k] > 0.0 or cmds.actuator.get(k, 0.0) > 0.0:
                    slip.append((k, self.ratios[k], nan if since_k is None else since_k))
                elif since_k is not None:
                    return None
        until = min(step_end, timeout_at)
        return Watch(until, step_end, cond, expected, since, hold, timeout_at,
                     nan if lim.max_plate_temperature is None else lim.max_plate_temperature,
                     tuple(slip), lim.lock_threshold,
                     nan if lim.max_slip_time is None else lim.max_slip_time)

    def quiet(self, w: Watch, m: Measurements) -> bool:
        """True when :meth:`update` with ``m`` would change nothing under watch ``w`` (the
        tests of :class:`Watch` in Python, for checking a compiled copy of them)."""
        t = m.t
        if t >= w.step_end - _EPS or t >= w.timeout_at - _EPS:
            return False
        if w.condition is not None:
            q, subject, value, above = w.condition
            if q == "slip":
                x = abs(m.speed_input - self.ratios[subject] * m.speed_output)
            elif q == "speed":
                x = abs(m.speed_input if subject == "input" else m.speed_output)
            elif q == "pressure":
                x = m.pressure.get(subject, math.nan)
            else:
                x = m.temperature.get(subject, math.nan)
            holds = x > value if above else x < value
            if holds != w.expected or (holds and t - w.since >= w.hold - _EPS):
                return False
        if w.max_plate_temperature == w.max_plate_temperature:
            for temp in m.temperature.values():
                if temp > w.max_plate_temperature:
                    return False
        for k, ratio, since in w.slip:
            slipping = abs(m.speed_input - ratio * m.speed_output) > w.lock_threshold
            if slipping != (since == since) or (slipping and t - since > w.max_slip_time + _EPS):
                return False
        return True

    def abort(self, reason: str, t: float) -> None:
        """Abort (e.g. on estop) at ``t`` [s]: commands go to the safe state.

        Works from any state (also idle or done, so an estop always reaches
        the safe state); an aborted program stays aborted with its first reason.
        """
        if self._state == ABORTED:
            return
        now = self._evaluate(t) if self._state == RUNNING else self._commands
        self._commands = safe_commands(now)
        for ch in self._valve.values():
            ch.hold(0.0)
        for ch in self._actuator.values():
            ch.hold(0.0)
        self._motor.hold(0.0)
        self._brake.hold(self._commands.brake_current)
        if self._load is not None:
            self._load.hold(self._commands.load_motor_torque)
        self._set_status(ABORTED, reason, t)

    # ------------------------------------------------------------------ internals

    def _evaluate(self, t: float) -> Commands:
        return Commands({k: ch.value(t) for k, ch in self._valve.items()},
                        self._motor.value(t), self._torque_limit, self._brake.value(t),
                        {k: ch.value(t) for k, ch in self._actuator.items()},
                        self._load.value(t) if self._load is not None else None)

    def _set_status(self, state: str, reason: str, t: float) -> None:
        self._state = state
        step = self.program.steps[self._index] if 0 <= self._index < len(self.program.steps) else None
        self._status = ProgramStatus(self.program.name, self._index, step.name if step else "",
                                     state, reason, t)
        self._changed = True

    def _enter(self, index: int, t: float) -> None:
        step: Step = self.program.steps[index]
        self._index = index
        self._step_t0 = t
        self._cond_since = None
        s = step.set
        for k, sp in s.valve.items():
            self._valve[k].set(sp, t)
        for k, sp in s.actuator.items():
            self._actuator[k].set(sp, t)
        if s.motor_speed is not None:
            self._motor.set(s.motor_speed, t)
        if s.brake_current is not None:
            self._brake.set(s.brake_current, t)
        if s.load_motor_torque is not None:
            if self._load is None:
                start = s.load_motor_torque if isinstance(s.load_motor_torque, float) else 0.0
                self._load = _Channel(start, start)
            self._load.set(s.load_motor_torque, t)
        if s.motor_torque_limit is not None:
            self._torque_limit = s.motor_torque_limit
        self._set_status(RUNNING, "", t)

    def _advance(self, t: float) -> None:
        if self._index + 1 < len(self.program.steps):
            self._enter(self._index + 1, t)
            return
        final = self._evaluate(t)
        for k, ch in self._valve.items():
            ch.hold(final.valve[k])
        for k, ch in self._actuator.items():
            ch.hold(final.actuator[k])
        self._motor.hold(final.motor_speed)
        self._brake.hold(final.brake_current)
        if self._load is not None:
            self._load.hold(final.load_motor_torque)
        self._commands = final
        self._set_status(DONE, "", t)

    def _settle_timeless(self, t: float) -> None:
        """At start: run through steps that end without a measurement (no wait, zero time)."""
        while self._state == RUNNING:
            wait = self.program.steps[self._index].wait
            if wait is None:
                self._advance(self._step_t0)
            elif wait.time is not None and wait.time <= _EPS:
                self._advance(self._step_t0 + wait.time)
            else:
                return

    def _process(self, m: Measurements) -> None:
        t = m.t
        while self._state == RUNNING:
            step = self.program.steps[self._index]
            wait = step.wait
            t0 = self._step_t0
            if wait is None:
                self._advance(t0)
                continue
            if wait.time is not None:
                end = t0 + wait.time
                if t >= end - _EPS:
                    self._advance(end)
                    continue
                return
            cond = wait.until
            assert cond is not None
            if self._holds(cond, m):
                if self._cond_since is None:
                    self._cond_since = t
                if t - self._cond_since >= cond.hold - _EPS:
                    self._advance(t)
                    continue
            else:
                self._cond_since = None
            if wait.timeout is not None and t >= t0 + wait.timeout - _EPS:
                if wait.on_timeout == "continue":
                    self._advance(t0 + wait.timeout)
                    continue
                self.abort(f"step {self._index} '{step.name}': timeout after {wait.timeout:g} s "
                           f"waiting for {cond.describe()}", t)
            return

    def _holds(self, cond: Condition, m: Measurements) -> bool:
        q = cond.quantity
        if q == "slip":
            x = abs(self.slip(cond.subject, m))
        elif q == "speed":
            x = abs(m.speed_input if cond.subject == "input" else m.speed_output)
        elif q == "pressure":
            x = m.pressure.get(cond.subject, math.nan)
        else:
            x = m.temperature.get(cond.subject, math.nan)
        return x > cond.value if cond.above else x < cond.value

    def _check_limits(self, m: Measurements) -> str | None:
        lim = self.program.limits
        if lim.max_plate_temperature is not None:
            for k, temp in m.temperature.items():
                if temp > lim.max_plate_temperature:
                    return (f"limit max_plate_temperature: pack {k} plate at {temp:.1f} °C "
                            f"> {lim.max_plate_temperature:g} °C")
        if lim.max_slip_time is not None:
            t = m.t
            for k in self.packs:
                s = self.slip(k, m)
                commanded = self._commands.valve[k] > 0.0 or self._commands.actuator.get(k, 0.0) > 0.0
                if commanded and abs(s) > lim.lock_threshold:
                    since = self._slip_since[k]
                    if since is None:
                        self._slip_since[k] = t
                    elif t - since > lim.max_slip_time + _EPS:
                        return (f"limit max_slip_time: pack {k} slipping for {t - since:.3f} s "
                                f"(|slip| {abs(s):.3g} rad/s > lock threshold {lim.lock_threshold:g} rad/s) "
                                f"> {lim.max_slip_time:g} s")
                else:
                    self._slip_since[k] = None
        return None
