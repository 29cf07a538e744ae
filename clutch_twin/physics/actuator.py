"""Dry-clutch release actuator: command -> bearing travel (first-order lag) -> clamp load.

The command ``c`` (DESIGN §3 ``actuator/<k>/command``) is 0 = released (open)
... 1 = fully engaged, clipped to [0, 1] (clipping is counted in
``rejected``).  ``command_map`` says what it demands:

* ``load`` (default, clutch-by-wire with a calibrated load map): clamp load
  ``c * W_max``; the target bearing travel is the clamp-load curve's inverse,
  and ``c = 0`` means the fully released travel (clearance beyond the kiss
  point);
* ``travel``: normalised bearing travel, target ``(1 - c) * release_travel``.

The bearing travel follows the target through a first-order lag
``tau * dx/dt = x_target - x`` (exact exponential update per step), and the
clamp load is the curve's ``W(x)`` (:mod:`clutch_twin.physics.clamp_load`).
``estop()`` releases the clutch (target = released travel) until ``reset()``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .clamp_load import ClampLoadCurve, ClampLoadParams
from .params import check_bounds, param

__all__ = ["ClutchActuatorParams", "ClutchActuator"]


@dataclass
class ClutchActuatorParams:
    """Release actuator (params file: ``clutch_actuator: <k>: ...``)."""

    time_constant: float = param(0.02, "s", "first-order travel lag of the release actuator "
                                 "[ASSUMED]", min=0.0)
    command_map: str = param("load", "-", "load: command = clamp-load demand / W_max; travel: "
                             "command = 1 - travel/release_travel", choices=("load", "travel"))
    initial_command: float = param(0.0, "-", "command in force at start (0 released .. 1 engaged)",
                                   min=0.0, max=1.0)


class ClutchActuator:
    """Release actuator with its clamp-load curve; ``step(dt, command)`` returns ``W`` [N].

    Attributes: ``travel`` [m] (bearing travel from engaged), ``load`` [N],
    ``command`` [-] (after clipping), ``rejected`` (clipped commands),
    ``estopped``.
    """

    def __init__(self, params: ClutchActuatorParams, clamp: ClampLoadParams | ClampLoadCurve) -> None:
        check_bounds(params)
        self.params = params
        self.curve = clamp if isinstance(clamp, ClampLoadCurve) else ClampLoadCurve(clamp)
        self.rejected = 0
        self.estopped = False
        self.command = float(params.initial_command)
        self.travel = self.target_travel(self.command)
        self.load = self.curve.load(self.travel)
        self._dt = -1.0
        self._alpha = 1.0
        self._target_of: tuple[float, float] = (math.nan, 0.0)    # (command, travel) cache

    @property
    def w_max(self) -> float:
        """Clamp load of the fully engaged clutch [N]."""
        return self.curve.w_max

    def target_travel(self, command: float) -> float:
        """Bearing travel [m] the actuator settles at for ``command`` [-]."""
        cp = self.curve.params
        if self.params.command_map == "travel":
            return (1.0 - command) * cp.release_travel
        if command <= 0.0:
            return cp.release_travel
        return self.curve.travel_for_load(command * self.curve.w_max)

    def estop(self) -> None:
        """Release the clutch (safe state) until :meth:`reset`."""
        self.estopped = True

    def reset(self) -> None:
        self.estopped = False

    def step(self, dt: float, command: float | None = None) -> float:
        """Advance ``dt`` [s] with ``command`` (None: keep the last) and return ``W`` [N]."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if command is not None:
            c = float(command)
            if not (0.0 <= c <= 1.0):
                self.rejected += 1
                c = 0.0 if not math.isfinite(c) else min(max(c, 0.0), 1.0)
            self.command = c
        if dt != self._dt:
            tau = self.params.time_constant
            self._dt = dt
            self._alpha = 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0
        if self.estopped:
            target = self.curve.params.release_travel
        else:
            c, target = self._target_of
            if c != self.command:
                target = self.target_travel(self.command)
                self._target_of = (self.command, target)
        x = self.travel
        self.travel = x = x + (target - x) * self._alpha
        self.load = w = self.curve.load(x)
        return w
