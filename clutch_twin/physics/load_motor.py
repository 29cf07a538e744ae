"""Dynamometer load motor of the centrifugal-clutch rig (DESIGN §3 ``load_motor/*``) [ASSUMED ratings].

Torque-controlled absorber: the commanded torque ``T_cmd >= 0`` [N*m] (``load_motor/
torque_command``) is followed through a first-order lag (``torque_time_constant``,
exact exponential update), clipped to ``max_torque``, and applied against the
rotation of the load inertia: ``T = -T_lag*tanh(w/speed_band)`` -- a smooth sign,
so a standing load is not driven backwards and the torque fades out within
``speed_band`` of standstill.  ``estop()`` removes the torque command.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from clutch_twin.physics.params import check_bounds, param

__all__ = ["LoadMotorParams", "LoadMotor"]


@dataclass
class LoadMotorParams:
    """Load motor (config section ``load_motor``)."""

    max_torque: float = param(50.0, "N*m", "torque limit [ASSUMED]", min=0.0, min_exclusive=True)
    torque_time_constant: float = param(0.005, "s", "torque lag of the drive [ASSUMED]", min=0.0)
    speed_band: float = param(1.0, "rad/s", "smooth-sign band around standstill", min=0.0,
                              min_exclusive=True)
    torque_command: float = param(2.2, "N*m", "absorbed torque before any command arrives",
                                  min=0.0)


class LoadMotor:
    """``step(dt, speed, command)`` -> torque [N*m] on the load inertia (held over the step)."""

    def __init__(self, params: LoadMotorParams) -> None:
        check_bounds(params)
        self.params = params
        self.level = min(params.torque_command, params.max_torque)
        self.torque = 0.0
        self.estopped = False
        self._dt = -1.0
        self._alpha = 1.0

    def estop(self) -> None:
        """No torque until :meth:`reset`."""
        self.estopped = True

    def reset(self) -> None:
        self.estopped = False

    def step(self, dt: float, speed: float, command: float | None) -> float:
        """Torque on the load inertia [N*m]; ``command`` [N*m] >= 0 (None: keep the last)."""
        p = self.params
        if dt != self._dt:
            self._dt = dt
            tau = p.torque_time_constant
            self._alpha = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
        target = 0.0 if self.estopped else min(max(command if command is not None else
                                                   p.torque_command, 0.0), p.max_torque)
        self.level += (target - self.level) * self._alpha
        self.torque = -self.level * math.tanh(speed / p.speed_band)
        return self.torque
