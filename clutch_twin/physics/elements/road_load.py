"""Flat-road driving resistance reflected to a shaft (PHYSICS 2.11): ``type: road_load``.

``T_r = m_v * g * C_rr * r_wheel / i_total`` [N·m], rolling resistance only (flat
road, no aerodynamic drag).  It is a grounded friction element without an input:
while the shaft turns it opposes the motion with ``T_r``; at standstill it holds
up to ``T_r`` (a vehicle does not roll back on a flat road), through the
driveline's stick/slip machine.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..params import param
from .base import FrictionElement
from .registry import register

G = 9.81  # m/s²


@dataclass
class RoadLoadParams:
    """Vehicle data of the road resistance (all `[ASSUMED]` mid-size car defaults)."""

    vehicle_mass: float = param(1400.0, "kg", "vehicle mass m_v", min=0.0)
    rolling_coefficient: float = param(0.012, "-", "rolling-resistance coefficient C_rr", min=0.0)
    wheel_radius: float = param(0.30, "m", "dynamic wheel radius", min=0.0, min_exclusive=True)
    total_ratio: float = param(13.0, "-", "gearbox x final-drive ratio (shaft speed / wheel speed)",
                               min=0.0, min_exclusive=True)

    @property
    def torque(self) -> float:
        """Resistance torque at the shaft [N·m]."""
        return self.vehicle_mass * G * self.rolling_coefficient * self.wheel_radius / self.total_ratio


@register
class RoadLoad(FrictionElement):
    """Rolling resistance on inertia ``at``."""

    type_name = "road_load"
    Params = RoadLoadParams
    grounded = True
    input = None
    truth_joint = False           # its torque is in the effort of the inertia it acts on
    FN = "1.0"
    MU = "1.0"
    TORQUE = "t_r * fn"
    CAPACITY = "t_r * fn"

    def __init__(self, name: str, params: RoadLoadParams, at: str) -> None:
        super().__init__(name, params, None, at, 1.0)

    def constants(self) -> dict[str, Any]:
        return {"t_r": self.params.torque}
