"""Speed-controlled drive of the bench: electric motor or diesel engine (PHYSICS 1.1, 1.2).

``DriveMotor.step(dt, speed, speed_command, torque_limit)`` returns the torque
[N·m] the drive applies to its own inertia over the next step (held constant,
zero-order hold); ``speed`` is the measured shaft speed [rad/s].

*Electric* (frequency converter, separation-study bench: 45 kW, 0-5000 r/min,
0-2000 N·m): a PI speed controller with anti-windup (conditional integration
plus an integrator clamp) computes a torque reference, clipped to
``min(max_torque, |torque_limit|, rated_power/|speed|)`` in both directions
(motoring and regenerating); the speed command is clipped to ``±max_speed``.
The delivered torque follows the reference through a first-order lag
(``torque_time_constant``, exact exponential update) and is held within the
limit of the present speed.

*Diesel* (HMCVT bench, governed at 2200 r/min): a proportional droop governor.
The speed command is the governor set-point (``None``: ``governed_speed``),
clipped to ``[idle_speed, governed_speed]``; at set-point ``w_set`` the torque is
``diesel_max_torque*(w_set - w)/(governor_droop*w_set)``, clipped to the
full-load torque above and to the engine's own friction
``-diesel_friction_torque`` below (fuel cut; no motoring beyond friction), so
the steady speed falls from ``w_set`` at no load to ``w_set*(1 - droop)`` at
full load.  The full-load curve is flat at ``diesel_max_torque`` [ASSUMED].
``rated_power`` and ``max_speed`` apply to the electric drive only.

``limit`` names the limit that clips the torque reference ("torque", "power",
"external") or, if none does, the speed limit when the command was clipped
("speed"); otherwise "none".  ``estop()``: the electric drive removes torque
(safe torque off, coasting); the diesel cuts fuel, leaving only its friction
drag.  Both hold that state until ``reset()``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from clutch_twin.physics.params import ParamError, check_bounds, param

__all__ = ["DriveMotorParams", "DriveMotor"]

#: Speed [rad/s] over which engine friction fades to zero at standstill, so the
#: friction drag never drives a stopped engine backwards.
FRICTION_FADE_SPEED = 1.0


@dataclass
class DriveMotorParams:
    """Drive motor / engine parameters (config section ``drive_motor``)."""

    motor_type: str = param("electric", "-", "electric (speed-controlled converter drive) or "
                            "diesel (droop-governed engine)", choices=("electric", "diesel"))
    rated_power: float = param(45.0e3, "W", "rated power of the electric drive (separation "
                               "study: 45 kW)", min=0.0, min_exclusive=True)
    max_speed: float = param(523.6, "rad/s", "speed limit of the electric drive (5000 r/min)",
                             min=0.0, min_exclusive=True)
    max_torque: float = param(2000.0, "N*m", "torque limit of the electric drive", min=0.0,
                              min_exclusive=True)
    speed_kp: float = param(20.0, "N*m*s/rad", "speed-controller proportional gain "
                            "[ASSUMED; ~0.7 damping with 0.5 kg*m^2]", min=0.0)
    speed_ki: float = param(400.0, "N*m/rad", "speed-controller integral gain [ASSUMED]", min=0.0)
    torque_time_constant: float = param(0.005, "s", "inverter / fuel-system torque lag "
                                        "[ASSUMED]", min=0.0)
    governed_speed: float = param(230.38, "rad/s", "diesel governor set-point, no-load "
                                  "(HMCVT study: 2200 r/min)", min=0.0, min_exclusive=True)
    governor_droop: float = param(0.08, "-", "diesel governor droop: relative speed drop from "
                                  "no load to full load", min=0.0, max=1.0, min_exclusive=True)
    diesel_max_torque: float = param(600.0, "N*m", "diesel full-load torque [ASSUMED]",
                                     min=0.0, min_exclusive=True)
    diesel_friction_torque: float = param(50.0, "N*m", "diesel friction (motoring) torque, the "
                                          "most negative torque it gives [ASSUMED]", min=0.0)
    idle_speed: float = param(83.78, "rad/s", "diesel idle speed, lowest governor set-point "
                              "(800 r/min) [ASSUMED]", min=0.0)

    def check(self) -> None:
        """Cross-field rule: idle below the governed speed."""
        if self.idle_speed > self.governed_speed:
            raise ParamError("idle_speed", f"{self.idle_speed:g} rad/s is above governed_speed "
                             f"{self.governed_speed:g} rad/s")


class DriveMotor:
    """Drive motor or engine; ``step`` returns the torque on its inertia [N·m].

    Attributes: ``torque`` [N·m] (last output), ``power`` [W] (``torque*speed``
    at the measured speed), ``limit`` (see module doc), ``estopped``,
    ``speed_setpoint`` [rad/s] (the command after clipping).
    """

    def __init__(self, params: DriveMotorParams) -> None:
        check_bounds(params)
        self.params = params
        self._diesel = params.motor_type == "diesel"
        self._tau = float(params.torque_time_constant)
        self._dt = -1.0
        self._alpha = 1.0
        self._integral = 0.0
        self._ref = 0.0
        self.torque = 0.0
        self.power = 0.0
        self.limit = "none"
        self.speed_setpoint = 0.0
        self.estopped = False

    def estop(self) -> None:
        """Safe state until :meth:`reset`: no torque (electric) / fuel cut (diesel)."""
        self.estopped = True
        self._integral = 0.0
        self._ref = 0.0
        self.torque = 0.0
        self.power = 0.0
        self.limit = "none"

    def reset(self) -> None:
        """Leave the e-stop state; the controller starts from zero torque."""
        self.estopped = False
        self._integral = 0.0

    def step(self, dt: float, speed: float, speed_command: float | None = None,
             torque_limit: float | None = None) -> float:
        """Torque [N·m] on the drive inertia over the next ``dt`` [s].

        ``speed``: measured shaft speed [rad/s]; ``speed_command``: set-point
        [rad/s] (``None``: 0 for the electric drive, ``governed_speed`` for the
        diesel); ``torque_limit``: optional external torque limit [N·m]
        (magnitude).
        """
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if dt != self._dt:
            self._dt = dt
            self._alpha = 1.0 - math.exp(-dt / self._tau) if self._tau > 0.0 else 1.0
        if self._diesel:
            torque = self._diesel_step(speed, speed_command, torque_limit)
        else:
            torque = self._electric_step(dt, speed, speed_command, torque_limit)
        self.torque = torque
        self.power = torque * speed
        return torque

    # ------------------------------------------------------------- electric
    def _electric_step(self, dt: float, speed: float, command: float | None,
                       torque_limit: float | None) -> float:
        p = self.params
        if self.estopped:
            return 0.0
        cmd = 0.0 if command is None else command
        speed_clipped = False
        if cmd > p.max_speed:
            cmd, speed_clipped = p.max_speed, True
        elif cmd < -p.max_speed:
            cmd, speed_clipped = -p.max_speed, True
        self.speed_setpoint = cmd
        lim, which = p.max_torque, "torque"
        if torque_limit is not None and abs(torque_limit) < lim:
            lim, which = abs(torque_limit), "external"
        w = abs(speed)
        if w * lim > p.rated_power:
            lim, which = p.rated_power / w, "power"
        err = cmd - speed
        integral = self._integral + p.speed_ki * err * dt
        if integral > lim:
            integral = lim
        elif integral < -lim:
            integral = -lim
        ref = p.speed_kp * err + integral
        if ref > lim:
            ref = lim
            if err < 0.0:               # integrate only when it pulls out of saturation
                self._integral = integral
            elif self._integral > lim:
                self._integral = lim
        elif ref < -lim:
            ref = -lim
            if err > 0.0:
                self._integral = integral
            elif self._integral < -lim:
                self._integral = -lim
        else:
            self._integral = integral
            which = "speed" if speed_clipped else "none"
        self.limit = which
        self._ref = ref
        t = self.torque + (ref - self.torque) * self._alpha
        if t > lim:
            return lim
        return -lim if t < -lim else t

    # --------------------------------------------------------------- diesel
    def _diesel_step(self, speed: float, command: float | None,
                     torque_limit: float | None) -> float:
        p = self.params
        fade = speed / FRICTION_FADE_SPEED
        fade = 1.0 if fade > 1.0 else (0.0 if fade < 0.0 else fade)
        low = -p.diesel_friction_torque * fade
        if self.estopped:
            self.limit = "none"
            return low
        cmd = p.governed_speed if command is None else command
        speed_clipped = False
        if cmd > p.governed_speed:
            cmd, speed_clipped = p.governed_speed, True
        elif cmd < p.idle_speed:
            cmd, speed_clipped = p.idle_speed, True
        self.speed_setpoint = cmd
        high, which = p.diesel_max_torque, "torque"
        if torque_limit is not None and abs(torque_limit) < high:
            high, which = abs(torque_limit), "external"
        if cmd > 0.0:
            ref = p.diesel_max_torque * (cmd - speed) / (p.governor_droop * cmd)
        else:
            ref = low
        if ref >= high:
            ref = high
        else:
            which = "speed" if speed_clipped else "none"
            if ref < low:
                ref = low
        self.limit = which
        self._ref = ref
        t = self.torque + (ref - self.torque) * self._alpha
        if t > high:
            return high
        return low if t < low else t
