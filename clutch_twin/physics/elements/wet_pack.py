"""Wet multi-plate clutch pack (PHYSICS 2.3, 2.4): ``type: wet_pack``.

The pack's torque is ``Tf = z * mu * Fn * r_m`` (``cgeo = z * r_m``, ``r_m`` the
uniform-pressure mean radius of the friction annulus), the press force ``Fn`` its
clamp-force input (from the pack's hydraulic valve), ``mu`` the Stribeck or
temperature law, plus the open pack's viscous oil drag ``drag_coefficient * wr``
while not locked.  Flange ``b`` reaches its inertia through the pack's gear
(``ratio`` = input speed / output speed when locked).  The pack owns its plate
temperatures (:class:`~clutch_twin.physics.thermal.PlateThermal`, params
``thermal.*``), stepped after every device period from its friction power.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ..friction import FrictionLaw, StribeckFriction, TemperatureFriction
from ..params import ParamError, param
from ..thermal import PlateThermal, ThermalParams
from .base import FrictionElement
from .registry import register


@dataclass
class PackParams:
    """Parameters of one pack (params file: ``clutch_plant: <k>: ...``)."""

    ratio: float = param(1.0, "-", "gear ratio input speed / output speed when the pack is locked",
                         min=0.0, min_exclusive=True)
    friction_surfaces: int = param(12, "-", "number of friction surfaces z (6 friction plates x 2 faces)",
                                   min=1)
    r_outer: float = param(0.06545, "m", "outer radius of the friction annulus (130.9 mm OD)",
                           min=0.0, min_exclusive=True)
    r_inner: float = param(0.0505, "m", "inner radius of the friction annulus (101.0 mm ID)",
                           min=0.0, min_exclusive=True)
    friction_law: str = param("stribeck", "-", "stribeck (PHYSICS 2.4a) or temperature "
                              "(2.4b table times the normalised Stribeck shape)",
                              choices=("stribeck", "temperature"))
    mu_static: float = param(0.14, "-", "sticking coefficient mu_s (Stribeck law)", min=0.0, max=2.0)
    mu_slip: float = param(0.04, "-", "slipping coefficient mu_c (Stribeck law)", min=0.0, max=2.0)
    stribeck_velocity: float = param(23.0, "rad/s", "Stribeck velocity w_s", min=0.0, min_exclusive=True)
    stribeck_exponent: float = param(2.0, "-", "Stribeck shape exponent sigma", min=0.0, min_exclusive=True)
    peak: float = param(1.0, "-", "static capacity / sliding torque at zero slip (>= 1)", min=1.0)
    drag_coefficient: float = param(0.02, "N*m*s/rad", "viscous drag torque of the open pack per rad/s "
                                    "of slip (oil shear)", min=0.0)
    hot_ramp: float = param(5.0, "K", "temperature law: ramp from the 200 degC value to 0.25 above it",
                            min=0.0)

    def check(self) -> None:
        if not self.r_outer > self.r_inner:
            raise ParamError("r_outer", f"must be larger than r_inner ({self.r_inner:g} m), "
                                        f"got {self.r_outer:g} m")
        if self.mu_slip > self.mu_static:
            raise ParamError("mu_slip", f"must not exceed mu_static ({self.mu_static:g}), got {self.mu_slip:g}")

    @property
    def mean_radius(self) -> float:
        """Uniform-pressure mean friction radius r_m [m] (PHYSICS 2.3)."""
        ro, ri = self.r_outer, self.r_inner
        return (2.0 / 3.0) * (ro ** 3 - ri ** 3) / (ro ** 2 - ri ** 2)

    @property
    def cgeo(self) -> float:
        """Geometry constant of the driveline element, z * r_m [m]."""
        return self.friction_surfaces * self.mean_radius

    @property
    def face_area(self) -> float:
        """Area of one friction face [m²]."""
        return math.pi * (self.r_outer ** 2 - self.r_inner ** 2)

    def make_law(self) -> FrictionLaw:
        """The friction law object this pack uses (temperature law: ``.temperature`` is updated)."""
        if self.friction_law == "temperature":
            ratio = self.mu_slip / self.mu_static if self.mu_static > 0 else 1.0
            return TemperatureFriction(mu_slip_ratio=ratio, w_s=self.stribeck_velocity,
                                       sigma=self.stribeck_exponent, hot_ramp=self.hot_ramp)
        return StribeckFriction(self.mu_static, self.mu_slip, self.stribeck_velocity, self.stribeck_exponent)



@register
class WetPack(FrictionElement):
    """Wet multi-plate pack between ``a`` (drum side) and ``b`` (hub side, geared by ``ratio``)."""

    type_name = "wet_pack"
    Params = PackParams
    input = "clamp_force"
    Sections = {"thermal": ThermalParams}
    FN = "u"
    TORQUE = "cgeo * fn * mu"
    CAPACITY = "peak * cgeo * fn * mu0"
    DRAG = "drag * wr"

    def __init__(self, name: str, params: PackParams, a: str | None, b: str,
                 thermal: ThermalParams | None = None) -> None:
        self.pack = params
        super().__init__(name, params, a, b, params.ratio)
        if params.drag_coefficient == 0.0:
            self.DRAG = None
        self.thermal = PlateThermal(thermal or ThermalParams(),
                                    params.face_area * params.friction_surfaces)
        self.thermal_params = thermal or ThermalParams()
        self._temp_law = self._law if isinstance(self._law, TemperatureFriction) else None
        if self._temp_law is not None:
            self._temp_law.temperature = self.thermal.steel_temperature

    def law(self) -> FrictionLaw:
        return self.pack.make_law()

    def constants(self) -> dict[str, Any]:
        p = self.pack
        return {"cgeo": p.cgeo, "peak": p.peak, "drag": p.drag_coefficient}

    def after_period(self, period: float, friction_power: float) -> None:
        """Plate temperatures after one device period of mean friction power [W]."""
        self.thermal.step(period, friction_power)
        if self._temp_law is not None:
            self._temp_law.temperature = self.thermal.steel_temperature

    @property
    def temperature(self) -> float:
        """Steel-plate temperature [degC]."""
        return self.thermal.steel_temperature
