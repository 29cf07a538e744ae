"""Generic MSL clutch and brake (``Modelica.Mechanics.Rotational.Components.Clutch/Brake``):
``tau = cgeo * mu(wr) * fn_max * u`` with a normalised force input ``u`` and any friction
law; the driveline spec's ``clutches:`` / ``brakes:`` (MSL conformance networks)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..friction import ConstantFriction, FrictionLaw
from ..params import param
from .base import FrictionElement
from .registry import register


@dataclass
class MslClutchParams:
    """Generic clutch (params file: ``type: clutch``; ``brake_msl`` for the grounded form)."""

    cgeo: float = param(1.0, "m", "geometry constant (torque per normal force and mu)",
                        min=0.0, min_exclusive=True)
    fn_max: float = param(1.0, "N", "normal force at input 1", min=0.0, min_exclusive=True)
    peak: float = param(1.0, "-", "static / sliding coefficient at zero slip (>= 1)", min=1.0)
    mu: float = param(0.5, "-", "constant friction coefficient (params-file form)", min=0.0)
    drag: float = param(0.0, "N*m*s/rad", "viscous drag while not stuck", min=0.0)
    ratio: float = param(1.0, "-", "flange b gear: w_flange_b = ratio * w_b")


@register
class MslClutch(FrictionElement):
    """Clutch between inertias ``a`` and ``b``."""

    type_name = "clutch"
    Params = MslClutchParams
    input = "clamp_force"
    FN = "fn_max * u"
    TORQUE = "cgeo * fn * mu"
    CAPACITY = "peak * cgeo * fn * mu0"
    DRAG = "drag * wr"

    def __init__(self, name: str, params: MslClutchParams, a: str | None, b: str,
                 law: FrictionLaw | None = None) -> None:
        self._given_law = law if law is not None else ConstantFriction(params.mu)
        super().__init__(name, params, a, b, params.ratio)
        if params.drag == 0.0:
            self.DRAG = None

    def law(self) -> FrictionLaw:
        return self._given_law

    def constants(self) -> dict[str, Any]:
        p = self.params
        return {"cgeo": p.cgeo, "fn_max": p.fn_max, "peak": p.peak, "drag": p.drag}


@register
class MslBrake(MslClutch):
    """Brake from inertia ``at`` to ground."""

    type_name = "brake_msl"
    grounded = True
    input = "brake_torque"

    def __init__(self, name: str, params: MslClutchParams, at: str,
                 law: FrictionLaw | None = None) -> None:
        super().__init__(name, params, None, at, law)
