"""Lumped plate temperatures of one wet pack (PHYSICS 2.6-2.8, 3.2, 3.5).

Two nodes: all steel plates together (``steel_temperature``, their mean) and all
friction plates together (``friction_temperature``).  The pack's friction power
``P = Tf*|dw|`` [W] is split by thermal effusivity ``e = sqrt(k*rho*c)``
(PHYSICS 2.7)::

    gamma = e_G/(e_G + e_m)          (~0.88 with the separation-study materials)
    C_G*dT_G/dt = gamma*P     - h*A_G*(T_G - T_oil) - G_c*(T_G - T_m)
    C_m*dT_m/dt = (1-gamma)*P - h*A_m*(T_m - T_oil) - G_c*(T_m - T_G)

with ``C_G = steel_plates*steel_plate_mass*steel_specific_heat`` (likewise
``C_m``), the wetted areas ``A_G = steel_plates*steel_cooled_area`` and
``A_m = friction_plates*friction_cooled_area``, ``h = oil_heat_transfer`` and the
optional plate-to-plate conductance ``G_c = contact_conductance`` (0: off).
Summed over the pack this is the plate-node form of PHYSICS 2.8 (each face's
flux ``q = P/(z*A_f)`` over the ``z = 2*friction_plates`` faces adds up to ``P``).

Integration: backward Euler with ``P`` held over the step -- L-stable for any
``G_c`` and dt.  The heat to the oil is accumulated from the *same* discrete
update (``dt*h*A*(T_new - T_oil)``), so ``heat_in == heat_stored + heat_to_oil``
holds to rounding, step by step.

Defaults of the cooled areas come from the separation study's plates (PHYSICS
1.1, 3.2): both faces of each annulus, rims neglected -- steel OD 132.8 / ID
98.4 mm: 2*pi/4*(0.1328**2 - 0.0984**2) = 1.2493e-2 m²; friction OD 130.9 / ID
101.0 mm: 2*5.4457e-3 = 1.0891e-2 m².  With h = 1000 W/(m²·K) the steel plates'
cooling time constant is C_G/(h*A_G) ~ 25 s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from clutch_twin.physics.params import ParamError, check_bounds, param

__all__ = ["ThermalParams", "PlateThermal"]


def _annulus(od: float, id_: float) -> float:
    return math.pi / 4.0 * (od * od - id_ * id_)


#: Both faces of a separation-study steel plate (OD 132.8, ID 98.4 mm) [m²].
STEEL_COOLED_AREA = 2.0 * _annulus(0.1328, 0.0984)
#: Both faces of a separation-study friction plate (OD 130.9, ID 101.0 mm) [m²].
FRICTION_COOLED_AREA = 2.0 * _annulus(0.1309, 0.1010)


@dataclass
class ThermalParams:
    """Plate thermal parameters of one pack (config section ``clutch_plant.<k>``)."""

    steel_plates: int = param(7, "-", "number of steel (separator) plates", min=1)
    friction_plates: int = param(6, "-", "number of friction plates", min=1)
    steel_plate_mass: float = param(0.680, "kg", "mass of one steel plate (separation study)",
                                    min=0.0, min_exclusive=True)
    friction_plate_mass: float = param(0.292, "kg", "mass of one friction plate (separation "
                                       "study)", min=0.0, min_exclusive=True)
    steel_specific_heat: float = param(450.0, "J/(kg*K)", "steel specific heat", min=0.0,
                                       min_exclusive=True)
    friction_specific_heat: float = param(1500.0, "J/(kg*K)", "friction-material specific heat "
                                          "[ASSUMED]", min=0.0, min_exclusive=True)
    steel_conductivity: float = param(50.0, "W/(m*K)", "steel thermal conductivity", min=0.0,
                                      min_exclusive=True)
    steel_density: float = param(7850.0, "kg/m^3", "steel density", min=0.0, min_exclusive=True)
    friction_conductivity: float = param(0.9, "W/(m*K)", "friction-material thermal "
                                         "conductivity", min=0.0, min_exclusive=True)
    friction_density: float = param(2500.0, "kg/m^3", "friction-material density", min=0.0,
                                     min_exclusive=True)
    oil_heat_transfer: float = param(1000.0, "W/(m^2*K)", "convective heat transfer to the oil "
                                     "[ASSUMED; 500-2000]", min=0.0)
    steel_cooled_area: float = param(STEEL_COOLED_AREA, "m^2", "oil-wetted area of ONE steel "
                                     "plate (default: both faces, separation-study plate)",
                                     min=0.0)
    friction_cooled_area: float = param(FRICTION_COOLED_AREA, "m^2", "oil-wetted area of ONE "
                                        "friction plate (default: both faces, separation-study "
                                        "plate)", min=0.0)
    contact_conductance: float = param(0.0, "W/K", "steel-to-friction-plate conductance of the "
                                       "whole pack (0: off)", min=0.0)
    oil_temperature: float = param(20.0, "degC", "oil (sump) temperature", min=-273.15)
    initial_temperature: float = param(20.0, "degC", "plate temperature at t = 0", min=-273.15)

    def check(self) -> None:
        """Cross-field rule: integer plate counts."""
        for key in ("steel_plates", "friction_plates"):
            value = getattr(self, key)
            if isinstance(value, bool) or value != int(value):
                raise ParamError(key, f"must be a whole number of plates, got {value!r}")


class PlateThermal:
    """Steel- and friction-plate temperatures of one pack.

    ``friction_area`` [m²] is the pack's total friction area, all ``z`` faces
    (``z*pi*(ro**2 - ri**2)``; 12*5.446e-3 m² for the separation-study pack); it
    sets the reported flux and specific work, not the temperatures.
    ``oil_temperature`` may be changed between steps.

    Attributes: ``steel_temperature``, ``friction_temperature``, ``oil_temperature``
    [degC]; ``gamma`` [-]; ``heat_in``, ``heat_to_oil`` [J] (cumulative);
    ``heat_stored`` [J] (relative to t = 0); ``heat_flux`` [W/m²] (last step,
    uniform-flux model ``P/friction_area``); ``specific_work`` [J/m²]
    (``heat_in/friction_area``); ``steel_capacity``, ``friction_capacity`` [J/K].
    """

    def __init__(self, params: ThermalParams, friction_area: float) -> None:
        check_bounds(params)
        if not (isinstance(friction_area, (int, float)) and friction_area > 0.0
                and math.isfinite(friction_area)):
            raise ParamError("friction_area", f"must be a finite area > 0 m^2, got {friction_area!r}")
        p = params
        self.params = p
        self.friction_area = float(friction_area)
        e_steel = math.sqrt(p.steel_conductivity * p.steel_density * p.steel_specific_heat)
        e_fric = math.sqrt(p.friction_conductivity * p.friction_density * p.friction_specific_heat)
        self.gamma = e_steel / (e_steel + e_fric)
        self.steel_capacity = p.steel_plates * p.steel_plate_mass * p.steel_specific_heat
        self.friction_capacity = p.friction_plates * p.friction_plate_mass * p.friction_specific_heat
        self._h_steel = p.oil_heat_transfer * p.steel_plates * p.steel_cooled_area
        self._h_fric = p.oil_heat_transfer * p.friction_plates * p.friction_cooled_area
        self._gc = float(p.contact_conductance)
        self.oil_temperature = float(p.oil_temperature)
        self._t0 = float(p.initial_temperature)
        self.steel_temperature = self._t0
        self.friction_temperature = self._t0
        self.heat_in = 0.0
        self.heat_to_oil = 0.0
        self.heat_flux = 0.0
        self._dt = -1.0
        self._m = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def heat_stored(self) -> float:
        """Heat stored in the plates relative to the initial state [J]."""
        return (self.steel_capacity * (self.steel_temperature - self._t0)
                + self.friction_capacity * (self.friction_temperature - self._t0))

    @property
    def specific_work(self) -> float:
        """Friction work per friction area ``W_f/(z*A_f)`` [J/m²] (PHYSICS 2.6)."""
        return self.heat_in / self.friction_area

    def steady_temperatures(self, friction_power: float) -> tuple[float, float]:
        """Steady ``(steel, friction)`` temperatures [degC] for a held ``friction_power`` [W]."""
        a11 = self._h_steel + self._gc
        a22 = self._h_fric + self._gc
        det = a11 * a22 - self._gc * self._gc
        if det <= 0.0:
            raise ValueError("no steady state without cooling (oil_heat_transfer or areas are 0)")
        b1 = self.gamma * friction_power
        b2 = (1.0 - self.gamma) * friction_power
        return (self.oil_temperature + (a22 * b1 + self._gc * b2) / det,
                self.oil_temperature + (a11 * b2 + self._gc * b1) / det)

    def step(self, dt: float, friction_power: float) -> float:
        """Advance ``dt`` [s] with the pack's ``friction_power`` [W]; returns the steel temperature.

        ``friction_power`` must be finite and >= 0; rounding noise down to
        -1e-6 W (e.g. from differencing a work counter) counts as 0.
        """
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if not 0.0 <= friction_power < math.inf:
            if -1e-6 <= friction_power < 0.0:
                friction_power = 0.0
            else:
                raise ValueError(f"friction_power must be a finite power >= 0 W, "
                                 f"got {friction_power!r}")
        if dt != self._dt:
            self._set_dt(dt)
        cg_dt, cm_dt, a11, a22, gc, det = self._m
        t_oil = self.oil_temperature
        th_g = self.steel_temperature - t_oil
        th_m = self.friction_temperature - t_oil
        b1 = cg_dt * th_g + self.gamma * friction_power
        b2 = cm_dt * th_m + (1.0 - self.gamma) * friction_power
        th_g = (a22 * b1 + gc * b2) / det
        th_m = (a11 * b2 + gc * b1) / det
        self.steel_temperature = t_oil + th_g
        self.friction_temperature = t_oil + th_m
        self.heat_in += friction_power * dt
        self.heat_to_oil += dt * (self._h_steel * th_g + self._h_fric * th_m)
        self.heat_flux = friction_power / self.friction_area
        return self.steel_temperature

    def _set_dt(self, dt: float) -> None:
        cg_dt = self.steel_capacity / dt
        cm_dt = self.friction_capacity / dt
        a11 = cg_dt + self._h_steel + self._gc
        a22 = cm_dt + self._h_fric + self._gc
        self._m = (cg_dt, cm_dt, a11, a22, self._gc, a11 * a22 - self._gc * self._gc)
        self._dt = dt
