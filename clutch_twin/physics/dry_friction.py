"""Dry single-plate clutch disc: friction table mu_k(v, W) and disc geometry (PHYSICS 2.4c, 2.11).

The dry-clutch NVH study measured the coefficient on a pin-on-disc rig as a
carpet plot over sliding speed and clamp load (lowest at high speed / low
load, highest at low speed / high load); no numbers survive, so the shipped
table is the `[STD]` bilinear surrogate ``mu_0 + a_v*v + a_W*W`` sampled on a
grid, with `[ASSUMED]` constants.  A measured carpet replaces it point by point.

Units of the table (:class:`DryFrictionTable`):

* ``speeds``: sliding speed ``v`` [m/s] at the effective radius,
  ``v = |w_rel| * r_eff`` (``w_rel`` the slip speed in rad/s), strictly increasing, >= 0;
* ``loads``: clamp load ``W`` [N], strictly increasing, >= 0;
* ``mu``: rows per speed, columns per load [-].

Bilinear interpolation inside the grid; outside it the value at the nearest
edge holds (clamped per axis), so the gradient is zero there.  After lock-up the
static coefficient ``mu_static`` applies (capacity ``n*mu_static*W*r_eff``).
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .friction import FrictionError, FrictionLaw
from .params import ParamError, check_bounds, param

__all__ = ["DryFrictionTable", "DryDiscParams", "DryDiscFriction", "effective_radius",
           "DEFAULT_SPEEDS", "DEFAULT_LOADS", "surrogate_table"]

#: Default grid of the surrogate table: sliding speed [m/s] (0 .. 25 m/s ~ 2550 r/min
#: at r_eff 93.6 mm) and clamp load [N].
DEFAULT_SPEEDS: tuple[float, ...] = (0.0, 2.5, 5.0, 10.0, 15.0, 20.0, 25.0)
DEFAULT_LOADS: tuple[float, ...] = (0.0, 1000.0, 2000.0, 3000.0, 4000.0, 5000.0)


def surrogate_table(mu_0: float, a_v: float, a_w: float,
                    speeds: Sequence[float] = DEFAULT_SPEEDS,
                    loads: Sequence[float] = DEFAULT_LOADS) -> list[list[float]]:
    """``mu_0 + a_v*v + a_W*W`` [-] on the grid (rows: speeds [m/s], columns: loads [N]).

    ``a_v`` [s/m] < 0, ``a_w`` [1/N] > 0 as PHYSICS 2.4(c) prescribes.
    """
    return [[mu_0 + a_v * v + a_w * w for w in loads] for v in speeds]


def effective_radius(r_outer: float, r_inner: float) -> float:
    """Uniform-pressure effective radius ``(2/3)(ro^3 - ri^3)/(ro^2 - ri^2)`` [m]."""
    ro, ri = float(r_outer), float(r_inner)
    if not ro > ri > 0.0:
        raise FrictionError(f"need r_outer > r_inner > 0, got ro={ro!r} m, ri={ri!r} m")
    return (2.0 / 3.0) * (ro ** 3 - ri ** 3) / (ro ** 2 - ri ** 2)


def _axis(values: Sequence[float], what: str, unit: str) -> list[float]:
    xs = [float(x) for x in values]
    if len(xs) < 1:
        raise FrictionError(f"friction table {what} axis is empty")
    if not all(math.isfinite(x) for x in xs) or xs[0] < 0.0 \
            or any(b <= a for a, b in zip(xs, xs[1:])):
        raise FrictionError(f"friction table {what} [{unit}] must be finite, start >= 0 and "
                            f"increase strictly, got {xs}")
    return xs


def _cell(xs: list[float], x: float) -> tuple[int, float, bool]:
    """Lower index ``i``, fraction ``f`` in [0, 1] and whether ``x`` is inside the axis."""
    n = len(xs)
    if n == 1 or x <= xs[0]:
        return 0, 0.0, False
    if x >= xs[-1]:
        return n - 2, 1.0, False
    i = bisect.bisect_right(xs, x) - 1
    return i, (x - xs[i]) / (xs[i + 1] - xs[i]), True


class DryFrictionTable:
    """Kinetic coefficient ``mu_k(v, W)``: bilinear table, clamped at the edges (module doc)."""

    def __init__(self, speeds: Sequence[float], loads: Sequence[float],
                 mu: Sequence[Sequence[float]]) -> None:
        self.speeds = _axis(speeds, "speeds", "m/s")
        self.loads = _axis(loads, "loads", "N")
        rows = [[float(m) for m in row] for row in mu]
        if len(rows) != len(self.speeds) or any(len(r) != len(self.loads) for r in rows):
            raise FrictionError(f"friction table mu must have {len(self.speeds)} rows (speeds) of "
                                f"{len(self.loads)} values (loads)")
        if any(not (math.isfinite(m) and m >= 0.0) for r in rows for m in r):
            raise FrictionError("friction table coefficients must be finite and >= 0")
        self.mu = rows
        self._grid = len(self.speeds) > 1 and len(self.loads) > 1
        self._last = (len(self.speeds) - 2, len(self.loads) - 2)

    def __call__(self, v: float, w: float) -> float:
        """``mu_k`` at sliding speed ``|v|`` [m/s] and clamp load ``w`` [N]."""
        if v < 0.0:
            v = -v
        xs, ys = self.speeds, self.loads
        if self._grid:                            # the hot path, inlined
            if v <= xs[0]:
                i, fi = 0, 0.0
            elif v >= xs[-1]:
                i, fi = self._last[0], 1.0
            else:
                i = bisect.bisect_right(xs, v) - 1
                fi = (v - xs[i]) / (xs[i + 1] - xs[i])
            if w <= ys[0]:
                j, fj = 0, 0.0
            elif w >= ys[-1]:
                j, fj = self._last[1], 1.0
            else:
                j = bisect.bisect_right(ys, w) - 1
                fj = (w - ys[j]) / (ys[j + 1] - ys[j])
            r0, r1 = self.mu[i], self.mu[i + 1]
            a = r0[j] + (r0[j + 1] - r0[j]) * fj
            return a + (r1[j] + (r1[j + 1] - r1[j]) * fj - a) * fi
        i, fi, _ = _cell(xs, v)
        j, fj, _ = _cell(ys, w)
        m = self.mu
        if len(self.speeds) == 1:
            row = m[0]
            return row[0] if len(row) == 1 else row[j] + (row[j + 1] - row[j]) * fj
        if len(self.loads) == 1:
            return m[i][0] + (m[i + 1][0] - m[i][0]) * fi
        a = m[i][j] + (m[i][j + 1] - m[i][j]) * fj
        b = m[i + 1][j] + (m[i + 1][j + 1] - m[i + 1][j]) * fj
        return a + (b - a) * fi

    def of_slip(self, r_eff: float) -> Callable[[float, float], float]:
        """``mu_k(wr, W)`` at slip ``wr`` [rad/s] (sliding speed ``|wr| * r_eff``) and clamp load
        ``W`` [N] as one closure: the hot path of the driveline's substeps.

        The interpolation along the load axis is kept for the last ``W`` (the clamp load is
        constant over a device period's substeps), so a call interpolates along speed only;
        the arithmetic is that of :meth:`__call__` step by step, the values are identical.
        """
        if not self._grid:
            return lambda wr, w: self(abs(wr) * r_eff, w)
        xs, ys, rows = self.speeds, self.loads, self.mu
        x0, xn, y0, yn = xs[0], xs[-1], ys[0], ys[-1]
        il, jl = self._last
        bisect_right = bisect.bisect_right
        last_w = math.nan
        col: list[float] = []

        def mu_k(wr: float, w: float) -> float:
            nonlocal last_w, col
            if w != last_w:
                if w <= y0:
                    j, fj = 0, 0.0
                elif w >= yn:
                    j, fj = jl, 1.0
                else:
                    j = bisect_right(ys, w) - 1
                    fj = (w - ys[j]) / (ys[j + 1] - ys[j])
                col = [r[j] + (r[j + 1] - r[j]) * fj for r in rows]
                last_w = w
            v = abs(wr) * r_eff
            if v <= x0:
                i, fi = 0, 0.0
            elif v >= xn:
                i, fi = il, 1.0
            else:
                i = bisect_right(xs, v) - 1
                fi = (v - xs[i]) / (xs[i + 1] - xs[i])
            a = col[i]
            return a + (col[i + 1] - a) * fi
        return mu_k

    def gradient_v(self, v: float, w: float) -> float:
        """``d mu_k / d v`` [s/m] at ``(|v|, w)``; zero outside the speed axis (clamped)."""
        i, fi, inside = _cell(self.speeds, abs(v))
        if not inside:
            return 0.0
        j, fj, _ = _cell(self.loads, w)
        m = self.mu
        dv = self.speeds[i + 1] - self.speeds[i]
        if len(self.loads) == 1:
            return (m[i + 1][0] - m[i][0]) / dv
        a = m[i][j] + (m[i][j + 1] - m[i][j]) * fj
        b = m[i + 1][j] + (m[i + 1][j + 1] - m[i + 1][j]) * fj
        return (b - a) / dv

    def evaluate(self, v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised ``(mu_k, dmu_k/dv)`` at arrays of ``|v|`` [m/s] and ``w`` [N]."""
        v = np.abs(np.asarray(v, dtype=float))
        w = np.asarray(w, dtype=float)
        v, w = np.broadcast_arrays(v, w)
        mu = np.array([self(a, b) for a, b in zip(v.ravel(), w.ravel())]).reshape(v.shape)
        dmu = np.array([self.gradient_v(a, b) for a, b in zip(v.ravel(), w.ravel())]).reshape(v.shape)
        return mu, dmu


@dataclass
class DryDiscParams:
    """A dry single-plate disc (params file: the clutch's element section).

    Defaults: PHYSICS 3.3 mid-size car radii; the friction table is the
    bilinear surrogate of PHYSICS 2.4(c) with `[ASSUMED]` constants.
    """

    faces: int = param(2, "-", "number of friction faces n (single plate: 2)", min=1)
    r_outer: float = param(0.110, "m", "outer facing radius ro (PHYSICS 3.3 default 110 mm) [ASSUMED]",
                           min=0.0, min_exclusive=True)
    r_inner: float = param(0.075, "m", "inner facing radius ri (PHYSICS 3.3 default 75 mm) [ASSUMED]",
                           min=0.0, min_exclusive=True)
    mu_static: float = param(0.50, "-", "static coefficient after lock-up [ASSUMED; calibrate]",
                             min=0.0, max=2.0)
    mu_speeds: list = param(list(DEFAULT_SPEEDS), "m/s", "friction table: sliding speeds at r_eff",
                            min=0.0)
    mu_loads: list = param(list(DEFAULT_LOADS), "N", "friction table: clamp loads", min=0.0)
    mu_table: list = param([m for row in surrogate_table(0.42, -0.002, 1.0e-5) for m in row], "-",
                           "friction table mu_k, row-major: len(mu_speeds) rows of len(mu_loads) "
                           "values, flat (a ROS parameter is a flat array) or as nested rows "
                           "(surrogate mu_0 0.42, a_v -0.002 s/m, a_W 1e-5 1/N) [ASSUMED]",
                           min=0.0, max=2.0)

    def check(self) -> None:
        if not self.r_outer > self.r_inner:
            raise ParamError("r_outer", f"must be larger than r_inner ({self.r_inner:g} m), "
                                        f"got {self.r_outer:g} m")
        try:
            self.table()
        except FrictionError as exc:
            raise ParamError("mu_table", str(exc)) from None

    @property
    def r_eff(self) -> float:
        """Effective friction radius [m] (PHYSICS 2.11)."""
        return effective_radius(self.r_outer, self.r_inner)

    @property
    def cgeo(self) -> float:
        """Torque per unit (mu * W): ``n * r_eff`` [m]."""
        return self.faces * self.r_eff

    def table(self) -> DryFrictionTable:
        """The :class:`DryFrictionTable` of these parameters (flat ``mu_table`` split into rows)."""
        mu = self.mu_table
        if mu and not isinstance(mu[0], (list, tuple)):
            n = len(self.mu_loads)
            if n == 0 or len(mu) != n * len(self.mu_speeds):
                raise FrictionError(f"friction table mu_table has {len(mu)} values, need "
                                    f"{len(self.mu_speeds)} speeds x {n} loads = {n * len(self.mu_speeds)}")
            mu = [mu[i * n:(i + 1) * n] for i in range(len(self.mu_speeds))]
        return DryFrictionTable(self.mu_speeds, self.mu_loads, mu)


class DryDiscFriction(FrictionLaw):
    """The disc's coefficient as a slip-speed law for the driveline's friction element.

    ``mu(w_rel)`` [-] is ``mu_k(|w_rel| * r_eff, clamp_load)`` for ``w_rel != 0``;
    ``clamp_load`` [N] is set by the owner between steps.  As the
    :class:`FrictionLaw` contract says, ``mu(0)`` is the sticking coefficient:
    here ``mu_static`` (the coefficient after lock-up), a jump, not a smoothed
    transition.
    """

    def __init__(self, params: DryDiscParams) -> None:
        check_bounds(params)
        self.params = params
        self.table = params.table()
        self.r_eff = params.r_eff
        self.mu_static = float(params.mu_static)
        self.clamp_load = 0.0

    def mu(self, w_rel: float) -> float:
        if w_rel == 0.0:
            return self.mu_static
        return self.table(abs(w_rel) * self.r_eff, self.clamp_load)

    def sliding_torque(self, w_rel: float, clamp_load: float) -> float:
        """``n*mu_k*W*r_eff*sign(w_rel)`` [N·m] (zero at zero slip)."""
        if w_rel == 0.0 or clamp_load <= 0.0:
            return 0.0
        t = self.params.faces * self.table(abs(w_rel) * self.r_eff, clamp_load) * clamp_load * self.r_eff
        return t if w_rel > 0.0 else -t

    def static_capacity(self, clamp_load: float) -> float:
        """``n*mu_s*W*r_eff`` [N·m]."""
        return self.params.faces * self.mu_static * max(clamp_load, 0.0) * self.r_eff
