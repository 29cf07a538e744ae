"""Magnetic powder brake, the bench load (PHYSICS 2.13; CZ-500: 5000 N·m, 45 kW).

``PowderBrake.step(dt, current, speed)`` returns the brake torque *magnitude*
``T_b >= 0`` [N·m].  The driveline applies it as a friction element: opposing
rotation (``T_load = -T_b*sign(w)``) and holding the shaft at standstill up to
``T_b``.  The torque hardly depends on slip speed, so ``speed`` only enters the
slip-power bookkeeping.

Static characteristic (excitation current magnitude ``I``)::

    T_s(I) = min(rated_torque, max(residual, torque_per_amp*(I - current_offset)))

with ``residual = residual_torque*rated_torque`` (remanence at zero current),
magnetic saturation at ``rated_torque`` and the current clipped to
``rated_current``.  Hysteresis: ``T_s`` is evaluated at a play-operator current
``I_p`` that trails ``I`` by at most ``h_I = hysteresis*rated_torque/(2*torque_per_amp)``,
so in the linear range the falling branch lies ``hysteresis*rated_torque`` above
the rising one, and the loop closes at saturation and at zero current.  Coil
lag: ``time_constant*dT_b/dt = T_target - T_b`` (exact exponential update).

Slip power ``P = T_b*|w|`` is watched against ``max_slip_power``: exceeding it
is reported through ``slip_power_exceeded`` (now), ``overpower_time`` [s]
(cumulative), ``overpower_events`` (count of excursions) and
``max_slip_power_seen`` [W]; the brake does not reduce its torque on its own.

E-stop (``estop()``): the brake is de-energised (current forced to 0 until
``reset()``) -- the usual stop category 0, removal of power.  The torque decays
with the coil time constant to the residual torque (1 % of rated by default);
the shafts then coast down against it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from clutch_twin.physics.params import ParamError, check_bounds, param

__all__ = ["PowderBrakeParams", "PowderBrake"]


@dataclass
class PowderBrakeParams:
    """Powder-brake parameters (config section ``powder_brake``)."""

    torque_per_amp: float = param(1800.0, "N*m/A", "torque gain K_I of the excitation current "
                                  "[ASSUMED]", min=0.0, min_exclusive=True)
    current_offset: float = param(0.1, "A", "current I_0 below which only the residual torque "
                                  "acts [ASSUMED]", min=0.0)
    rated_current: float = param(3.0, "A", "rated excitation current; larger commands are "
                                 "clipped to it [ASSUMED]", min=0.0, min_exclusive=True)
    rated_torque: float = param(5000.0, "N*m", "rated (saturation) torque (CZ-500)",
                                min=0.0, min_exclusive=True)
    residual_torque: float = param(0.01, "-", "torque at zero current as a fraction of "
                                   "rated_torque [ASSUMED]", min=0.0, max=1.0)
    hysteresis: float = param(0.03, "-", "width of the torque-current hysteresis loop as a "
                              "fraction of rated_torque [ASSUMED]", min=0.0, max=1.0)
    time_constant: float = param(0.1, "s", "coil time constant tau_e (PHYSICS 3.5)", min=0.0)
    max_slip_power: float = param(45.0e3, "W", "permissible slip power T_b*|w| (CZ-500)",
                                  min=0.0, min_exclusive=True)
    overpower_trip_time: float = param(0.5, "s", "slip power above max_slip_power for longer than "
                                       "this trips the bench interlock (0: at once)", min=0.0)

    def check(self) -> None:
        """Cross-field rule: the rated current must produce more than the residual torque."""
        if self.torque_per_amp * (self.rated_current - self.current_offset) \
                <= self.residual_torque * self.rated_torque:
            raise ParamError("rated_current", f"{self.rated_current:g} A gives no torque above "
                             f"the residual with torque_per_amp {self.torque_per_amp:g} N*m/A "
                             f"and current_offset {self.current_offset:g} A")


class PowderBrake:
    """Powder brake; ``step`` returns the torque magnitude [N·m].

    Attributes: ``torque`` [N·m], ``target_torque`` [N·m] (static + hysteresis,
    before the coil lag), ``current`` [A] (applied magnitude, after clipping / e-stop),
    ``saturated`` (the characteristic is at ``rated_torque``), ``slip_power``
    [W], ``slip_power_exceeded``, ``max_slip_power_seen`` [W],
    ``overpower_time`` [s], ``overpower_events``, ``estopped``.
    """

    def __init__(self, params: PowderBrakeParams) -> None:
        check_bounds(params)
        self.params = params
        self._residual = params.residual_torque * params.rated_torque
        self._play_width = 0.5 * params.hysteresis * params.rated_torque / params.torque_per_amp
        self._tau = float(params.time_constant)
        self._dt = -1.0
        self._alpha = 1.0
        self._play = 0.0
        self.torque = self._residual
        self.target_torque = self._residual
        self.current = 0.0
        self.saturated = False
        self.slip_power = 0.0
        self.slip_power_exceeded = False
        self.max_slip_power_seen = 0.0
        self.overpower_time = 0.0
        self.overpower_events = 0
        self.estopped = False

    def static_torque(self, current: float) -> float:
        """Torque [N·m] of the static characteristic at ``current`` [A] (no hysteresis, no lag)."""
        p = self.params
        t = p.torque_per_amp * (min(abs(current), p.rated_current) - p.current_offset)
        if t < self._residual:
            return self._residual
        return p.rated_torque if t > p.rated_torque else t

    def current_for(self, torque: float) -> float:
        """Current [A] that settles at ``torque`` [N·m] when raised from below (rising branch).

        Inverse of the characteristic including the hysteresis offset; torques at
        or below the residual need 0 A.  Raises ``ValueError`` above what the
        rated current gives.
        """
        p = self.params
        if torque <= self._residual:
            return 0.0
        i = p.current_offset + torque / p.torque_per_amp + self._play_width
        if torque > p.rated_torque or i > p.rated_current:
            raise ValueError(f"{torque:g} N*m is beyond the brake's reach at rated_current "
                             f"{p.rated_current:g} A")
        return i

    def estop(self) -> None:
        """De-energise the coil until :meth:`reset` (torque decays to the remanent torque)."""
        self.estopped = True

    def reset(self) -> None:
        """Leave the e-stop state; the current command acts again."""
        self.estopped = False

    def step(self, dt: float, current: float, speed: float) -> float:
        """Advance ``dt`` [s] with excitation ``current`` [A] at shaft ``speed`` [rad/s]; returns ``T_b``."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if dt != self._dt:
            self._dt = dt
            self._alpha = 1.0 - math.exp(-dt / self._tau) if self._tau > 0.0 else 1.0
        p = self.params
        i = 0.0 if self.estopped else abs(current)
        if not i <= p.rated_current:   # above the rating: clipped; NaN: 0
            i = p.rated_current if i > p.rated_current else 0.0
        self.current = i
        play = self._play
        if play < i - self._play_width:
            play = i - self._play_width
        elif play > i + self._play_width:
            play = i + self._play_width
        self._play = play
        target = p.torque_per_amp * (play - p.current_offset)
        self.saturated = target >= p.rated_torque
        if target < self._residual:
            target = self._residual
        elif self.saturated:
            target = p.rated_torque
        self.target_torque = target
        tb = self.torque + (target - self.torque) * self._alpha
        self.torque = tb
        power = tb * abs(speed)
        self.slip_power = power
        if power > self.max_slip_power_seen:
            self.max_slip_power_seen = power
        if power > p.max_slip_power:
            if not self.slip_power_exceeded:
                self.overpower_events += 1
            self.slip_power_exceeded = True
            self.overpower_time += dt
        else:
            self.slip_power_exceeded = False
        return tb
