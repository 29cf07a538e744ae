"""Centrifugal shoe clutch (``type: shoe_clutch``), PHYSICS 2.12, 3.4.

Flange ``a`` is the spider with the shoes, flange ``b`` the drum.  No device
input: the normal load comes from the element's own speed.  With the shoe
mechanics of :mod:`clutch_twin.physics.shoe_clutch`::

    FN       = max(0, m*r_cm*c*wa**2 - M_spr)            # excess pivot moment [N*m]
    MU       = mu_eff(wr) = mu*a*I_nn/(a*I_nn - s*mu*I_fr)  # self-energising factor folded in
    TORQUE   = shoes*r*I_t/(a*I_nn) * fn * mu            # = shoes*mu*r*I_t*M_ex/(a*I_nn - s*mu*I_fr)
    CAPACITY = peak * shoes*r*I_t/(a*I_nn) * fn * mu0

``s = +1`` when the spider is faster than the drum (``wr = w_drum - w_spider < 0``:
the drive case, self-energising) and also at zero slip (the capacity of a locked
clutch is taken in the driving direction), ``-1`` when the drum overruns.  ``fn``
therefore carries the centrifugal excess moment [N*m], not a force; the stick/slip
machine only needs ``fn > 0`` for contact and the two torque expressions.
``mu`` is the lining's law (:class:`~clutch_twin.physics.linings.LiningFriction`)
at the sliding velocity ``Vx = r*|wr|`` and the lining temperature.

Lining: ``lining`` (code 1-18 of ``linings_file``, default ``config/linings.yaml``);
``--set clutch_plant.<name>.lining=7`` selects another.

Temperatures (section ``thermal``, :class:`ShoeThermalParams`, lumped, [ASSUMED]
masses and air cooling): the drum node and the shoe/lining node share the
friction power by the effusivity split ``Rw`` (lining share), both cool to
ambient; backward Euler per device period, so the temperature is carried from one
cycle to the next.  ``temperature`` (truth and IR thermometer) is the drum's;
the friction law sees the lining node's.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..linings import LiningError, LiningLibrary, load_linings
from ..params import ParamError, param
from ..shoe_clutch import ShoeClutch, ShoeClutchParams
from .base import FrictionElement
from .registry import register

__all__ = ["ShoeClutchElementParams", "ShoeThermalParams", "ShoeClutchElement"]

_LIBRARIES: dict[str, LiningLibrary] = {}


def _library(path: str) -> LiningLibrary:
    lib = _LIBRARIES.get(path)
    if lib is None:
        lib = _LIBRARIES[path] = load_linings(path or None)
    return lib


@dataclass
class ShoeClutchElementParams(ShoeClutchParams):
    """Shoe geometry (PHYSICS 3.4 Table 2) plus the lining selection."""

    lining: int = param(1, "-", "lining code of the lining library (1-18)", min=1)
    linings_file: str = param("", "-", "lining library YAML ('' = config/linings.yaml)")
    peak: float = param(1.0, "-", "static capacity / sliding torque at zero slip (>= 1)", min=1.0)

    def check(self) -> None:
        """Geometry rules, then the lining exists and does not self-lock the shoes."""
        ShoeClutchParams.check(self)
        if isinstance(self.lining, bool) or self.lining != int(self.lining):
            raise ParamError("lining", f"must be a whole lining code, got {self.lining!r}")
        try:
            lib = _library(self.linings_file)
            lining = lib[int(self.lining)]
        except LiningError as exc:
            raise ParamError("lining", str(exc)) from None
        law = lining.friction_law(self.drum_radius)
        mu_top = law.mu_inf + law.amplitude(law.t_ref + 400.0)
        if mu_top >= ShoeClutch(ShoeClutchParams(**{
                k: getattr(self, k) for k in ShoeClutchParams.__dataclass_fields__})).mu_lock:
            raise ParamError("lining", f"lining {self.lining}: mu up to {mu_top:.3g} would "
                             "self-lock the shoes")


@dataclass
class ShoeThermalParams:
    """Lumped drum and shoe/lining temperatures (``<name>.thermal.*``) [ASSUMED values]."""

    drum_mass: float = param(0.6, "kg", "drum mass (SPCC steel) [ASSUMED]", min=0.0,
                             min_exclusive=True)
    shoe_mass: float = param(0.69, "kg", "shoes + linings heated by the lining's share "
                             "(3 x 0.223 kg shoes + 3 x 7.5 g linings)", min=0.0,
                             min_exclusive=True)
    shoe_specific_heat: float = param(470.0, "J/(kg*K)", "mass-weighted specific heat of "
                                      "shoes + linings [ASSUMED]", min=0.0, min_exclusive=True)
    heat_transfer: float = param(40.0, "W/(m^2*K)", "air-side convection [ASSUMED]", min=0.0)
    drum_area: float = param(0.035, "m^2", "cooled drum area [ASSUMED]", min=0.0)
    shoe_area: float = param(0.015, "m^2", "cooled shoe area [ASSUMED]", min=0.0)
    ambient_temperature: float = param(26.0, "degC", "ambient (the study: about 26 degC)",
                                       min=-273.15)
    initial_temperature: float = param(26.0, "degC", "drum and shoe temperature at t = 0",
                                       min=-273.15)


@register
class ShoeClutchElement(FrictionElement):
    """Centrifugal shoe clutch between the spider (``a``) and the drum (``b``)."""

    type_name = "shoe_clutch"
    Params = ShoeClutchElementParams
    input = None
    truth_joint = True
    Sections = {"thermal": ShoeThermalParams}
    FN = "max(0.0, cg * wa * wa - ms)"
    # lining law mu_inf + A(T)*exp(-r|wr|/v_s) (A in the mutable st[0], set from the lining
    # temperature after every period) times the self-energising factor of the slip direction
    MU = ("(mi + st[0] * exp(-abs(wr) * inv)) * an"
          " / (an - (fr if wr <= 0.0 else -fr) * (mi + st[0] * exp(-abs(wr) * inv)))")
    TORQUE = "tq * fn * mu"
    CAPACITY = "peak * tq * fn * mu0"

    def __init__(self, name: str, params: ShoeClutchElementParams, a: str, b: str,
                 thermal: ShoeThermalParams | None = None) -> None:
        geo = ShoeClutchParams(**{k: getattr(params, k)
                                  for k in ShoeClutchParams.__dataclass_fields__})
        self.shoe = ShoeClutch(geo)
        self.library = _library(params.linings_file)
        self.lining = self.library[int(params.lining)]
        self.lining_law = self.lining.friction_law(params.drum_radius)
        th = thermal or ShoeThermalParams()
        self.thermal_params = th
        self.rw = self.library.heat_partition(self.lining.code)
        self.drum_capacity = th.drum_mass * self.library.drum.specific_heat
        self.shoe_capacity = th.shoe_mass * th.shoe_specific_heat
        self.drum_temperature = th.initial_temperature
        self.lining_temperature = th.initial_temperature
        self.heat_in = 0.0
        self.lining_law.temperature = self.lining_temperature
        self._amplitude = [self.lining_law.amplitude()]
        s = self.shoe
        self._an, self._fr = s._a_inn, s.i_fr
        super().__init__(name, params, a, b, 1.0)

    # ------------------------------------------------------------ expressions
    def constants(self) -> dict[str, Any]:
        s = self.shoe
        law = self.lining_law
        return {"cg": s.centrifugal_gain, "ms": s.spring_moment, "tq": s._t_gain / s._a_inn,
                "peak": self.params.peak, "mi": law.mu_inf, "inv": law.radius / law.v_s,
                "an": s._a_inn, "fr": s.i_fr, "st": self._amplitude}

    def effective_mu(self, wr: float) -> float:
        """Lining mu at slip ``wr`` [rad/s] times the self-energising factor of its direction."""
        mu = self.lining_law.mu(wr)
        fr = self._fr if wr <= 0.0 else -self._fr
        return mu * self._an / (self._an - fr * mu)

    # ------------------------------------------------------------ temperature
    @property
    def temperature(self) -> float:
        """Drum temperature [degC] (what the IR thermometer sees)."""
        return self.drum_temperature

    def after_period(self, period: float, friction_power: float) -> None:
        """Drum and shoe temperatures after one device period of ``friction_power`` [W]."""
        p = max(friction_power, 0.0)
        th = self.thermal_params
        amb = th.ambient_temperature
        hd = th.heat_transfer * th.drum_area
        hs = th.heat_transfer * th.shoe_area
        cd, cs = self.drum_capacity / period, self.shoe_capacity / period
        self.drum_temperature = amb + (cd * (self.drum_temperature - amb)
                                       + (1.0 - self.rw) * p) / (cd + hd)
        self.lining_temperature = amb + (cs * (self.lining_temperature - amb)
                                         + self.rw * p) / (cs + hs)
        self.heat_in += p * period
        self.lining_law.temperature = self.lining_temperature
        self._amplitude[0] = self.lining_law.amplitude()

    def torque(self, wa: float, wr: float) -> float:
        """Sliding torque magnitude [N*m] at spider speed ``wa`` and slip ``wr`` (slow path)."""
        return self.sliding_torque(self.slow.fn(0.0, wa, wa + wr, wr, 0.0), wr)

    def describe(self) -> str:
        return f"lining {self.lining.code}, " + super().describe()
