"""Parameters of the plate stack of one wet pack (config section ``clutch_plant.<k>.stack``).

Split from :mod:`clutch_twin.physics.plate_stack` (which re-exports them): the
:class:`StackParams` dataclass with its geometry, and the ADAMS IMPACT unit
conversion N-mm-s -> SI (PHYSICS 2.10, 3.2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from clutch_twin.physics.params import ParamError, param

__all__ = ["StackParams", "adams_to_si", "ADAMS_STIFFNESS_SI", "ADAMS_DAMPING_SI",
           "ADAMS_PENETRATION_SI"]


def adams_to_si(stiffness_nmm: float, exponent: float, damping_nmm: float,
                penetration_mm: float) -> tuple[float, float, float]:
    """ADAMS IMPACT parameters in N-mm-s to SI: ``(K [N/m^e], c [N*s/m], d_max [m])``."""
    return stiffness_nmm * 1000.0 ** exponent, damping_nmm * 1000.0, penetration_mm * 1e-3


ADAMS_STIFFNESS_SI, ADAMS_DAMPING_SI, ADAMS_PENETRATION_SI = adams_to_si(1.0e5, 2.2, 20.0, 0.1)


@dataclass
class StackParams:
    """Plate-stack parameters of one pack (config section ``clutch_plant.<k>.stack``)."""

    steel_plates: int = param(7, "-", "number of steel plates (stack starts and ends with steel)", min=1)
    friction_plates: int = param(6, "-", "number of friction plates", min=1)
    steel_plate_mass: float = param(0.680, "kg", "mass of one steel plate (PHYSICS 3.2)",
                                    min=0.0, min_exclusive=True)
    friction_plate_mass: float = param(0.292, "kg", "mass of one friction plate (PHYSICS 3.2)",
                                       min=0.0, min_exclusive=True)
    piston_mass: float = param(0.5, "kg", "piston mass [ASSUMED]", min=0.0, min_exclusive=True)
    piston_damping: float = param(200.0, "N*s/m", "piston seal damping [ASSUMED]", min=0.0)
    piston_area: float = param(4.0e-3, "m^2", "equivalent piston area A", min=0.0,
                               min_exclusive=True)
    spring_stiffness: float = param(1.25e5, "N/m", "return-spring stiffness B", min=0.0,
                                    min_exclusive=True)
    spring_preload: float = param(0.012, "m", "return-spring preload displacement y0", min=0.0)
    r_outer: float = param(0.06545, "m", "outer radius of the friction annulus", min=0.0,
                           min_exclusive=True)
    r_inner: float = param(0.0505, "m", "inner radius of the friction annulus", min=0.0,
                           min_exclusive=True)
    nominal_gap: float = param(0.5e-3, "m", "rest gap delta_0 of every friction interface "
                               "(ADAMS runs: 0.50 mm)", min=0.0, min_exclusive=True)
    piston_clearance: float = param(0.0, "m", "rest gap piston | first steel plate", min=0.0)
    end_clearance: float = param(0.0, "m", "rest gap last steel plate | reaction plate", min=0.0)
    contact_stiffness: float = param(ADAMS_STIFFNESS_SI, "N/m^e", "ADAMS IMPACT stiffness "
                                     "(1.0e5 N/mm^2.2 = 3.981e11 N/m^2.2)", min=0.0,
                                     min_exclusive=True)
    contact_exponent: float = param(2.2, "-", "ADAMS IMPACT force exponent", min=1.0)
    contact_damping: float = param(ADAMS_DAMPING_SI, "N*s/m", "ADAMS IMPACT maximum damping "
                                   "(20 N*s/mm)", min=0.0)
    contact_penetration: float = param(ADAMS_PENETRATION_SI, "m", "penetration at which the "
                                       "damping reaches its maximum (0.1 mm)", min=0.0,
                                       min_exclusive=True)
    plate_stiffness: float = param(1.0e3, "N/m", "axial restoring stiffness of each plate to "
                                   "its initial position [ASSUMED]", min=0.0, min_exclusive=True)
    damping_ratio: float = param(1.0, "-", "damping ratio zeta of each plate on its restoring "
                                 "stiffness, c = 2*zeta*sqrt(k*m) (study: 0.729-2.297)", min=0.0)
    viscosity: float = param(0.07, "Pa*s", "dynamic viscosity of the oil (study: 0.05-0.09)",
                             min=0.0)
    lift_coefficient: float = param(4.0, "-", "C_L of the hydrodynamic lift C_L*eta*dV*A/h "
                                    "[ASSUMED; calibrated to the viscosity trend]", min=0.0)
    squeeze_factor: float = param(0.01, "-", "fraction of the flat-annulus squeeze film that "
                                  "acts (groove relief) [ASSUMED]", min=0.0)
    min_film: float = param(5.0e-5, "m", "film thickness floor (composite roughness); the "
                            "film ramps in over 0..min_film [ASSUMED]", min=0.0, min_exclusive=True)
    cavitation_pressure: float = param(1.0e5, "Pa", "largest suction of an opening film "
                                       "(cavitation) [ASSUMED]", min=0.0, min_exclusive=True)
    spline_friction: float = param(0.1, "-", "friction coefficient of the plate splines "
                                   "[ASSUMED]", min=0.0)
    steel_spline_radius: float = param(0.0664, "m", "spline radius of the steel plates (OD)",
                                       min=0.0, min_exclusive=True)
    friction_spline_radius: float = param(0.0505, "m", "spline radius of the friction plates "
                                          "(ID)", min=0.0, min_exclusive=True)
    spline_velocity: float = param(1.0e-2, "m/s", "velocity scale of the smoothed spline "
                                   "friction", min=0.0, min_exclusive=True)
    substeps: int = param(2, "-", "integration steps per call (per 1 ms device period)", min=1)

    def check(self) -> None:
        """Cross-field rules: geometry and a stack that starts and ends with steel."""
        if not self.r_outer > self.r_inner:
            raise ParamError("r_inner", f"must be smaller than r_outer ({self.r_outer:g} m), "
                                        f"got {self.r_inner:g} m")
        for key in ("steel_plates", "friction_plates", "substeps"):
            value = getattr(self, key)
            if isinstance(value, bool) or value != int(value):
                raise ParamError(key, f"must be a whole number, got {value!r}")
        if self.steel_plates != self.friction_plates + 1:
            raise ParamError("steel_plates", f"a stack of {self.friction_plates} friction plates "
                             f"needs {self.friction_plates + 1} steel plates (steel at both "
                             f"ends), got {self.steel_plates}")

    # geometry ---------------------------------------------------------------------------
    @property
    def face_area(self) -> float:
        """Area of one friction face [m²]."""
        return math.pi * (self.r_outer ** 2 - self.r_inner ** 2)

    @property
    def mean_radius(self) -> float:
        """Uniform-pressure mean friction radius r_m [m] (PHYSICS 2.3)."""
        ro, ri = self.r_outer, self.r_inner
        return (2.0 / 3.0) * (ro ** 3 - ri ** 3) / (ro ** 2 - ri ** 2)

    @property
    def squeeze_geometry(self) -> float:
        """``G = ro^4 - ri^4 - (ro^2 - ri^2)^2/ln(ro/ri)`` [m^4] of the squeeze film."""
        ro, ri = self.r_outer, self.r_inner
        return ro ** 4 - ri ** 4 - (ro ** 2 - ri ** 2) ** 2 / math.log(ro / ri)

    @property
    def drag_geometry(self) -> float:
        """``pi*(ro^4 - ri^4)/2`` [m^4]: drag torque per surface = this*eta*dw/h."""
        return math.pi * (self.r_outer ** 4 - self.r_inner ** 4) / 2.0
