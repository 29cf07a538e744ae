"""Clamp load of a dry clutch: Almen-Laszlo diaphragm spring in series with the cushion (PHYSICS 2.11).

Kinematics `[ASSUMED]` (the study's equations are lost): the release bearing
travel ``x`` [m] is measured from the fully engaged position (``x = 0``) towards
release.  Through the finger lever ratio ``lever`` it sets the series
deflection of diaphragm and cushion::

    u = max(0, u_engaged - x/lever)           [m]
    u = d + delta_c,   W = F_AL(d) = F_c(delta_c)   (same force through both springs)

so the kiss point (``u = 0``, ``W = 0``) is at bearing travel ``u_engaged*lever``
and the engaged clutch carries ``W_max = W(u_engaged)``.  Strap forces are
neglected (PHYSICS 2.11).

Diaphragm (Almen-Laszlo, ``d`` the cone deflection from free, ``a = Do/Di``)::

    F_AL(d) = 4 E d / ((1 - nu^2) K1 Do^2) * ((h - d)(h - d/2) t + t^3)
    K1 = (1/pi) ((a - 1)/a)^2 / ((a + 1)/(a - 1) - 2/ln a)

``h/t < sqrt(2)`` keeps ``F_AL`` rising (``dF/dd`` is smallest at ``d = h``,
where it is proportional to ``t^2 - h^2/2``), so ``W(u)`` is single valued.

Cushion (progressive segments, then bottoming on the facings)::

    F_c(dc) = F_bottom (dc/dc_bottom)^p            dc <= dc_bottom
            = F_bottom + k_bottom (dc - dc_bottom)   beyond

Units: m, N, Pa.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from .params import ParamError, check_bounds, param

__all__ = ["ClampLoadParams", "ClampLoadCurve", "almen_laszlo_k1", "almen_laszlo_force",
           "cushion_force", "cushion_deflection"]


def almen_laszlo_k1(d_outer: float, d_inner: float) -> float:
    """Almen-Laszlo shape factor ``K1`` [-] for outer/inner diameters [m]."""
    a = d_outer / d_inner
    if not a > 1.0:
        raise ValueError(f"Do/Di must be > 1, got {a!r}")
    return (1.0 / math.pi) * ((a - 1.0) / a) ** 2 / ((a + 1.0) / (a - 1.0) - 2.0 / math.log(a))


def almen_laszlo_force(d: np.ndarray | float, *, youngs_modulus: float, poisson: float,
                       d_outer: float, d_inner: float, thickness: float,
                       cone_height: float) -> np.ndarray | float:
    """Diaphragm force ``F_AL(d)`` [N] at cone deflection ``d`` [m] (module doc)."""
    k1 = almen_laszlo_k1(d_outer, d_inner)
    h, t = cone_height, thickness
    d = np.asarray(d, dtype=float) if not isinstance(d, float) else d
    return (4.0 * youngs_modulus * d / ((1.0 - poisson ** 2) * k1 * d_outer ** 2)
            * ((h - d) * (h - d / 2.0) * t + t ** 3))


def cushion_force(dc: np.ndarray, f_bottom: float, dc_bottom: float, exponent: float,
                  k_bottom: float) -> np.ndarray:
    """Cushion force [N] at deflection ``dc`` [m] (module doc); zero for ``dc <= 0``."""
    dc = np.maximum(np.asarray(dc, dtype=float), 0.0)
    below = f_bottom * (np.minimum(dc, dc_bottom) / dc_bottom) ** exponent
    return below + k_bottom * np.maximum(dc - dc_bottom, 0.0)


def cushion_deflection(force: np.ndarray, f_bottom: float, dc_bottom: float, exponent: float,
                       k_bottom: float) -> np.ndarray:
    """Inverse of :func:`cushion_force`: deflection [m] carrying ``force`` [N] (>= 0)."""
    f = np.maximum(np.asarray(force, dtype=float), 0.0)
    below = dc_bottom * (np.minimum(f, f_bottom) / f_bottom) ** (1.0 / exponent)
    return below + np.maximum(f - f_bottom, 0.0) / k_bottom


@dataclass
class ClampLoadParams:
    """Diaphragm, cushion and release kinematics (params file: ``clamp_load`` of a dry clutch).

    Every value is `[ASSUMED]` (the study's table is lost); the defaults are a
    mid-size passenger-car clutch of about 4 kN clamp load.
    """

    youngs_modulus: float = param(2.06e11, "Pa", "diaphragm spring steel E", min=0.0,
                                  min_exclusive=True)
    poisson: float = param(0.30, "-", "diaphragm Poisson's ratio", min=0.0, max=0.5)
    d_outer: float = param(0.215, "m", "diaphragm Belleville outer diameter Do", min=0.0,
                           min_exclusive=True)
    d_inner: float = param(0.165, "m", "diaphragm Belleville inner diameter Di (finger roots)",
                           min=0.0, min_exclusive=True)
    thickness: float = param(2.8e-3, "m", "diaphragm thickness t", min=0.0, min_exclusive=True)
    cone_height: float = param(3.6e-3, "m", "diaphragm free cone height h (h/t < sqrt 2)",
                               min=0.0, min_exclusive=True)
    cushion_bottom_force: float = param(3000.0, "N", "cushion load where the segments bottom",
                                        min=0.0, min_exclusive=True)
    cushion_bottom_deflection: float = param(0.8e-3, "m", "cushion deflection at bottoming",
                                             min=0.0, min_exclusive=True)
    cushion_exponent: float = param(2.0, "-", "cushion progression exponent p (1 = linear)",
                                    min=1.0)
    cushion_bottom_stiffness: float = param(5.0e7, "N/m", "stiffness of the bottomed cushion "
                                            "(facings)", min=0.0, min_exclusive=True)
    u_engaged: float = param(4.7e-3, "m", "series deflection d + dc of the engaged clutch",
                             min=0.0, min_exclusive=True)
    lever: float = param(4.0, "-", "finger lever ratio: bearing travel per series deflection",
                         min=0.0, min_exclusive=True)
    release_travel: float = param(0.022, "m", "bearing travel of the fully released clutch "
                                  "(beyond the kiss point: clearance)", min=0.0, min_exclusive=True)

    def check(self) -> None:
        if not self.d_outer > self.d_inner:
            raise ParamError("d_outer", f"must be larger than d_inner ({self.d_inner:g} m), "
                                        f"got {self.d_outer:g} m")
        if not self.cone_height / self.thickness < math.sqrt(2.0):
            raise ParamError("cone_height", f"h/t = {self.cone_height / self.thickness:.3g} must be "
                             "< sqrt(2) so that the diaphragm force rises with deflection")
        if not self.release_travel > self.kiss_travel:
            raise ParamError("release_travel", f"must exceed the kiss-point travel u_engaged*lever "
                             f"= {self.kiss_travel:g} m, got {self.release_travel:g} m")

    @property
    def kiss_travel(self) -> float:
        """Bearing travel of the kiss point [m]."""
        return self.u_engaged * self.lever

    def diaphragm(self, d: np.ndarray | float) -> np.ndarray | float:
        """``F_AL(d)`` [N] of this diaphragm."""
        return almen_laszlo_force(d, youngs_modulus=self.youngs_modulus, poisson=self.poisson,
                                  d_outer=self.d_outer, d_inner=self.d_inner,
                                  thickness=self.thickness, cone_height=self.cone_height)

    def cushion(self, dc: np.ndarray) -> np.ndarray:
        return cushion_force(dc, self.cushion_bottom_force, self.cushion_bottom_deflection,
                             self.cushion_exponent, self.cushion_bottom_stiffness)

    def cushion_inverse(self, force: np.ndarray) -> np.ndarray:
        return cushion_deflection(force, self.cushion_bottom_force, self.cushion_bottom_deflection,
                                  self.cushion_exponent, self.cushion_bottom_stiffness)


class ClampLoadCurve:
    """``W`` [N] from series deflection or bearing travel, and the inverse, by table.

    The curve is tabulated once on ``samples`` diaphragm deflections
    (``u = d + F_c^-1(F_AL(d))`` is increasing in ``d``), then interpolated
    linearly; lookups are O(log n).
    """

    def __init__(self, params: ClampLoadParams, samples: int = 2001) -> None:
        check_bounds(params)
        self.params = params
        p = params
        # deflection range: up to the diaphragm deflection of the engaged clutch (and a margin)
        d_hi = p.u_engaged * 1.05
        d = np.linspace(0.0, d_hi, samples)
        f = np.asarray(p.diaphragm(d))
        u = d + p.cushion_inverse(f)
        keep = u <= p.u_engaged * 1.05
        self._u = u[keep]
        self._w = f[keep]
        self._d = d[keep]
        self._ul = self._u.tolist()
        self._wl = self._w.tolist()
        self.w_max = float(np.interp(p.u_engaged, self._u, self._w))
        self._u_engaged, self._lever = p.u_engaged, p.lever
        self._u_last, self._w_last = self._ul[-1], self._wl[-1]

    def load_of_deflection(self, u: float) -> float:
        """``W`` [N] at series deflection ``u`` [m] (0 for u <= 0)."""
        if u <= 0.0:
            return 0.0
        us, ws = self._ul, self._wl
        if u >= us[-1]:
            return ws[-1]
        i = bisect.bisect_right(us, u) - 1
        return ws[i] + (ws[i + 1] - ws[i]) * (u - us[i]) / (us[i + 1] - us[i])

    def split(self, u: float) -> tuple[float, float]:
        """(diaphragm deflection d, cushion deflection dc) [m] at series deflection ``u``."""
        if u <= 0.0:
            return 0.0, 0.0
        d = float(np.interp(u, self._u, self._d))
        return d, u - d

    def deflection(self, travel: float) -> float:
        """Series deflection ``u`` [m] at bearing travel ``travel`` [m] from engaged."""
        p = self.params
        return max(0.0, p.u_engaged - travel / p.lever)

    def load(self, travel: float) -> float:
        """Clamp load ``W`` [N] at bearing travel ``travel`` [m] from the engaged position.

        ``load_of_deflection(deflection(travel))`` inlined (the actuator's per-period call).
        """
        u = self._u_engaged - travel / self._lever
        if not u > 0.0:
            return 0.0
        if u >= self._u_last:
            return self._w_last
        us, ws = self._ul, self._wl
        i = bisect.bisect_right(us, u) - 1
        return ws[i] + (ws[i + 1] - ws[i]) * (u - us[i]) / (us[i + 1] - us[i])

    def travel_for_load(self, load: float) -> float:
        """Bearing travel [m] giving clamp load ``load`` [N] (clipped to [0, W_max]).

        Zero load maps to the kiss point; use ``release_travel`` for an open clutch.
        """
        p = self.params
        w = min(max(load, 0.0), self.w_max)
        us, ws = self._ul, self._wl
        if w <= ws[0]:
            u = us[0]
        else:
            i = min(bisect.bisect_right(ws, w), len(ws) - 1) - 1
            u = us[i] + (us[i + 1] - us[i]) * (w - ws[i]) / (ws[i + 1] - ws[i])
        return (p.u_engaged - u) * p.lever
