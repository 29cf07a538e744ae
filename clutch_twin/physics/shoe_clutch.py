"""Centrifugal shoe clutch: shoe mechanics of the centrifugal judder study (PHYSICS 2.12, 3.4).

Each of the ``shoes`` shoes pivots about a hinge pin at distance ``a`` from the
clutch centre.  Its centrifugal force ``F_clu = m*w**2*r_cm`` (``w``: spider
speed) acts at the arm ``c`` about the pivot; the springs (``F_spr1`` at
``r_s1``, ``F_spr2`` at ``r_s2``) and the rebound force ``F_rbr`` at ``d``
hold it back.  The lining presses on the drum (inner radius ``r``, lining width
``b``) over ``th_c1 <= th <= th_c2`` with the long-shoe pressure law
``p(th) = p_max*sin(th)/sin(th_a)``.  The moment balance about the pivot::

    F_clu*c - F_spr1*r_s1 - F_spr2*r_s2 - F_rbr*d - M_n + s*M_f = 0
    M_n = a*b*r*p_max/sin(th_a) * I_nn,         I_nn = int sin(th)**2 dth
    M_f = mu*b*r*p_max/sin(th_a) * I_fr,        I_fr = int sin(th)*(r - a*cos(th)) dth

is linear in ``p_max``.  ``s = +1`` when the drum slips against the shoe in the
self-energising direction (spider faster than drum: the drive case), ``s = -1``
in the opposite direction (drum overrunning the spider), so::

    p_max = sin(th_a)*M_ex/(b*r*(a*I_nn - s*mu*I_fr)),   M_ex = F_clu*c - M_spr  (0 if < 0)
    T     = shoes*mu*b*r**2*p_max/sin(th_a)*I_t,         I_t = int sin(th) dth

Contact starts once ``M_ex > 0``, i.e. above the engagement speed
``w_e = sqrt(M_spr/(m*r_cm*c))``.  The spring forces are the values at contact
(PHYSICS 3.4 Table 2 lists one value each); the shoe's travel across the small
lining-drum clearance is neglected, so the spring force does not grow with
speed (the geometry of Eqs. 1-4 that would give ``ds(phi)`` is garbled in the
source).  If ``mu*I_fr >= a*I_nn`` the shoe self-locks in the self-energising
direction: :meth:`ShoeClutch.check_mu` raises.

Table 2 gives ``F_spr2`` no value and ``r_s2 = 0``, so the second spring's
moment vanishes whatever its force; ``spring_force_2`` defaults to 0.

Geometry figures with the default (Table 2) parameters: ``M_spr = 5.954 N*m``,
engagement at 132.8 rad/s (1268 r/min spider speed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from clutch_twin.physics.params import ParamError, check_bounds, param

__all__ = ["ShoeClutchParams", "ShoeClutch", "SELF_ENERGISING", "DE_ENERGISING"]

#: Slip direction in which friction adds to the centrifugal moment (spider faster than drum).
SELF_ENERGISING = 1
#: Opposite slip direction (drum faster than spider).
DE_ENERGISING = -1


@dataclass
class ShoeClutchParams:
    """Shoe-clutch geometry and forces (PHYSICS 3.4 Table 2; config section ``clutch_plant.<k>``)."""

    shoes: int = param(3, "-", "number of shoes", min=1)
    pivot_distance: float = param(0.042, "m", "a: hinge-pin distance from the clutch centre",
                                  min=0.0, min_exclusive=True)
    lining_width: float = param(0.024, "m", "b: lining width (axial)", min=0.0,
                                min_exclusive=True)
    centrifugal_arm: float = param(0.03466, "m", "c: arm of the centrifugal force about the "
                                   "pivot", min=0.0, min_exclusive=True)
    mass_radius: float = param(0.0437, "m", "r_cm: radius of the shoe's centre of mass",
                               min=0.0, min_exclusive=True)
    drum_radius: float = param(0.065, "m", "r: drum inner radius", min=0.0, min_exclusive=True)
    spring_arm_1: float = param(0.0444, "m", "r_s1: arm of spring 1 about the pivot", min=0.0)
    spring_arm_2: float = param(0.0, "m", "r_s2: arm of spring 2 about the pivot", min=0.0)
    contact_start: float = param(58.6, "deg", "th_c1: start angle of the lining arc", min=0.0,
                                 max=180.0)
    contact_end: float = param(91.2, "deg", "th_c2: end angle of the lining arc", min=0.0,
                               max=180.0)
    shoe_mass: float = param(0.223, "kg", "m: mass of one shoe", min=0.0, min_exclusive=True)
    rebound_arm: float = param(0.05917, "m", "d: arm of the rebound force about the pivot",
                               min=0.0)
    spring_force: float = param(122.1, "N", "F_spr1: spring force at contact", min=0.0)
    spring_force_2: float = param(0.0, "N", "F_spr2: second spring force (Table 2 gives none; "
                                  "its arm r_s2 is 0)", min=0.0)
    rebound_force: float = param(9.0, "N", "F_rbr: rebound force", min=0.0)
    max_pressure_angle: float = param(90.0, "deg", "th_a: angle of the largest pressure of the "
                                      "long-shoe law (90 deg lies inside the arc)", min=0.0,
                                      max=180.0, min_exclusive=True)

    def check(self) -> None:
        """Cross-field rules: a whole number of shoes, an arc with th_c1 < th_c2."""
        if isinstance(self.shoes, bool) or self.shoes != int(self.shoes):
            raise ParamError("shoes", f"must be a whole number, got {self.shoes!r}")
        if not self.contact_start < self.contact_end:
            raise ParamError("contact_end", f"{self.contact_end:g} deg is not above contact_start "
                             f"{self.contact_start:g} deg")


class ShoeClutch:
    """Torque, contact pressure and normal force of a centrifugal shoe clutch.

    All methods are cheap (the arc integrals are computed once).  Speeds in
    rad/s, torques in N*m, pressures in Pa, forces in N.
    """

    def __init__(self, params: ShoeClutchParams | None = None) -> None:
        p = params if params is not None else ShoeClutchParams()
        check_bounds(p)
        self.params = p
        th1, th2 = math.radians(p.contact_start), math.radians(p.contact_end)
        self.arc = th2 - th1
        self.i_t = math.cos(th1) - math.cos(th2)
        self.i_nn = 0.5 * self.arc - 0.25 * (math.sin(2.0 * th2) - math.sin(2.0 * th1))
        i_sc = 0.5 * (math.sin(th2) ** 2 - math.sin(th1) ** 2)
        self.i_fr = p.drum_radius * self.i_t - p.pivot_distance * i_sc
        self.sin_a = math.sin(math.radians(p.max_pressure_angle))
        self.spring_moment = (p.spring_force * p.spring_arm_1 + p.spring_force_2 * p.spring_arm_2
                              + p.rebound_force * p.rebound_arm)
        self.centrifugal_gain = p.shoe_mass * p.mass_radius * p.centrifugal_arm
        self.mu_lock = p.pivot_distance * self.i_nn / self.i_fr
        self._br = p.lining_width * p.drum_radius
        self._t_gain = p.shoes * p.drum_radius * self.i_t
        self._a_inn = p.pivot_distance * self.i_nn

    # ------------------------------------------------------------ kinematics
    @property
    def engagement_speed(self) -> float:
        """Spider speed [rad/s] above which the shoes touch the drum."""
        return math.sqrt(self.spring_moment / self.centrifugal_gain)

    def excess_moment(self, w: float) -> float:
        """Centrifugal moment beyond the springs' about the pivot [N*m] (0 below engagement)."""
        m = self.centrifugal_gain * w * w - self.spring_moment
        return m if m > 0.0 else 0.0

    def check_mu(self, mu: float) -> None:
        """ValueError if ``mu`` would self-lock the shoe (``mu*I_fr >= a*I_nn``)."""
        if not 0.0 <= mu < self.mu_lock:
            raise ValueError(f"friction coefficient {mu!r} is outside [0, {self.mu_lock:.4g}): "
                             "the shoe would self-lock")

    # -------------------------------------------------------------- contact
    def max_pressure(self, w: float, mu: float, direction: int = SELF_ENERGISING) -> float:
        """``p_max`` [Pa] of each shoe at spider speed ``w`` with coefficient ``mu``.

        ``direction``: :data:`SELF_ENERGISING` (+1) or :data:`DE_ENERGISING` (-1).
        """
        m = self.excess_moment(w)
        if m == 0.0:
            return 0.0
        den = self._a_inn - (mu if direction >= 0 else -mu) * self.i_fr
        if den <= 0.0:
            self.check_mu(mu)
        return self.sin_a * m / (self._br * den)

    def pressure(self, theta: float, p_max: float) -> float:
        """Long-shoe law ``p(th) = p_max*sin(th)/sin(th_a)`` [Pa] at ``theta`` [rad]."""
        return p_max * math.sin(theta) / self.sin_a

    def mean_pressure(self, p_max: float) -> float:
        """Arc-mean contact pressure ``int p dth / arc`` [Pa]."""
        return p_max * self.i_t / (self.sin_a * self.arc)

    def normal_force(self, p_max: float) -> float:
        """Sum over the shoes of the radial contact forces ``b*r*int p dth`` [N].

        (Scalar sum of the magnitudes, the ``Fn`` of the negative-damping
        criterion; the friction force is ``T/r = mu*Fn``.)
        """
        return self.params.shoes * self._br * p_max * self.i_t / self.sin_a

    def torque_per_mu(self, w: float, mu: float, direction: int = SELF_ENERGISING) -> float:
        """``T/mu`` [N*m]: the clutch torque for a unit coefficient at the shoe state for ``mu``."""
        return self.normal_force(self.max_pressure(w, mu, direction)) * self.params.drum_radius

    def torque(self, w: float, mu: float, direction: int = SELF_ENERGISING) -> float:
        """Friction torque magnitude [N*m] of all shoes at spider speed ``w``.

        ``T = shoes*mu*b*r**2*int p dth``; the caller applies the sign of the slip.
        """
        m = self.excess_moment(w)
        if m == 0.0 or mu == 0.0:
            return 0.0
        den = self._a_inn - (mu if direction >= 0 else -mu) * self.i_fr
        if den <= 0.0:
            self.check_mu(mu)
        return mu * self._t_gain * m / den

    def mu_from_torque(self, torque: float, w: float, direction: int = SELF_ENERGISING) -> float:
        """Coefficient that gives ``|torque|`` at spider speed ``w`` (inverse of :meth:`torque`).

        ``mu = T*a*I_nn/(shoes*r*I_t*M_ex + s*T*I_fr)``; NaN below engagement.
        """
        m = self.excess_moment(w)
        t = abs(torque)
        if m == 0.0:
            return math.nan
        s = 1.0 if direction >= 0 else -1.0
        return t * self._a_inn / (self._t_gain * m + s * t * self.i_fr)
