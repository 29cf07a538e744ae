"""Plain brake (``type: brake``): a friction element from one inertia to ground whose
torque is its input -- e.g. the powder brake's torque, or a load-motor-free dynamometer
absorber.  It opposes rotation with ``T = u`` [N·m] while sliding and holds the
inertia at standstill up to ``peak * u`` (MSL semantics, mu = 1, cgeo = 1)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..params import param
from .base import FrictionElement
from .registry import register


@dataclass
class BrakeParams:
    """Plain brake (params file: ``network.<name>``, ``type: brake``)."""

    peak: float = param(1.0, "-", "static holding torque / sliding torque (>= 1)", min=1.0)


@register
class PlainBrake(FrictionElement):
    """Torque-input brake to ground on inertia ``at``."""

    type_name = "brake"
    Params = BrakeParams
    grounded = True
    input = "brake_torque"
    truth_joint = False          # its torque is in the effort of the inertia it acts on
    FN = "u"
    MU = "1.0"
    TORQUE = "fn"
    CAPACITY = "peak * fn"

    def __init__(self, name: str, params: BrakeParams, at: str) -> None:
        super().__init__(name, params, None, at, 1.0)

    def constants(self) -> dict[str, Any]:
        return {"peak": self.params.peak}
