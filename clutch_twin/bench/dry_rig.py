"""Dry-clutch rig figures: lock-up time, clamp load, friction torque and speed at lock-up.

:func:`engagement_figures` runs a program in-process (no bag) and reads the true
values at the first lock-up of the dry disc after the kiss point (program start):
the friction torque of the last sliding device period (the 1 kHz truth sample
before the lock), the clamp load and the flywheel speed at the lock.  The
calibration of ``config/dry_clutch_rig.yaml`` (:func:`calibrate`) and the
predictions in the README come from it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..programs.executor import Commands
from ..programs.schema import Program
from .config_model import BenchConfig, load_bench_config
from .devices import BenchDevices
from .runner import run_program

RPM = math.pi / 30.0


@dataclass
class EngagementFigures:
    """The study's figures of one launch; times from the kiss point [s], N, N·m, r/min."""

    lock_up_time: float
    clamp_load: float
    friction_torque: float
    lock_up_speed: float
    status: str

    def as_dict(self) -> dict[str, float | str]:
        return dict(vars(self))


class _Tracing(BenchDevices):
    """Bench devices that remember (t, W, friction torque, flywheel speed, mode) per period."""

    def __init__(self, cfg: BenchConfig, clutch: str, flywheel: str) -> None:
        super().__init__(cfg)
        self.clutch, self.flywheel = clutch, flywheel
        self.trace: list[tuple[float, float, float, float, int]] = []
        self._col = self.truth.names.index(clutch)

    def step(self, cmd: Commands) -> None:
        super().step(cmd)
        tr = self.truth
        self.trace.append((tr.t, self.actuators[self.clutch].load, tr.effort[self._col],
                           self.plant.speed(self.flywheel), self.plant.pack_mode(self.clutch)))


def engagement_figures(cfg: BenchConfig, program: Program, clutch: str = "c1",
                       flywheel: str = "flywheel") -> EngagementFigures:
    """Run ``program`` on ``cfg`` and return the figures at the first lock-up of ``clutch``."""
    dev = _Tracing(cfg, clutch, flywheel)
    result = run_program(cfg, program, None, devices=dev)
    nan = math.nan
    locks = dev.plant.stuck_times(clutch)
    for i, (t, w, _, speed, mode) in enumerate(dev.trace):
        if mode == 0 and i > 0 and locks:
            prev_torque = abs(dev.trace[i - 1][2])
            return EngagementFigures(locks[0], w, prev_torque, speed / RPM, result.status)
    return EngagementFigures(nan, nan, nan, nan, result.status)


def load_rig(config: str, overrides: list[str] | None = None, speed_rpm: float | None = None) -> BenchConfig:
    """The rig's config, optionally at initial flywheel speed ``speed_rpm`` (w0 and set-point)."""
    sets = list(overrides or [])
    if speed_rpm is not None:
        w = speed_rpm * RPM
        sets += [f"clutch_plant.flywheel.w0={w!r}", f"drive_motor.governed_speed={w!r}"]
    return load_bench_config(config, sets)


#: The study's published figures of the fast launch from 2000 r/min (the calibration targets).
TARGETS = {"lock_up_time": 1.1, "clamp_load": 3900.0, "friction_torque": 359.0, "lock_up_speed": 1053.0}


def calibrate(config: str, program: Program, clutch: str = "c1") -> dict[str, float]:
    """Fit the rig's [FITTED] values to :data:`TARGETS` (fast closure, 2000 r/min).

    Three unknowns for three targets, solved together (``scipy.optimize.least_squares``
    on relative errors): ``u_engaged`` (W_max) for the clamp load at lock-up, the
    engine's full-load torque and the reflected inertia ``shaft.J`` for the lock-up
    speed and time (the lock-up time is the driveline's exact event time).  The
    friction level ``mu_0`` is fixed beforehand by hand (config header), so the
    torque at lock-up follows from the clamp load.  Returns the fitted values.
    """
    import numpy as np
    from scipy.optimize import least_squares

    base = load_rig(config)
    x0 = np.array([base.clamp[clutch].u_engaged, base.network.inertia("shaft").J,
                   base.motor.diesel_max_torque])

    def residual(scale: np.ndarray) -> np.ndarray:
        u, j, tm = (float(v) for v in x0 * scale)
        cfg = load_rig(config, [f"clutch_actuator.{clutch}.clamp_load.u_engaged={u!r}",
                                f"clutch_plant.shaft.J={j!r}", f"drive_motor.diesel_max_torque={tm!r}"],
                       speed_rpm=2000.0)
        f = engagement_figures(cfg, program, clutch)
        return np.array([f.lock_up_time / TARGETS["lock_up_time"] - 1.0,
                         f.clamp_load / TARGETS["clamp_load"] - 1.0,
                         f.lock_up_speed / TARGETS["lock_up_speed"] - 1.0])

    sol = least_squares(residual, np.ones(3), diff_step=1e-3, x_scale=np.full(3, 0.05), xtol=1e-8,
                        ftol=1e-10, gtol=1e-10)
    u, j, tm = x0 * sol.x
    return {"u_engaged": float(u), "shaft.J": float(j), "diesel_max_torque": float(tm)}
