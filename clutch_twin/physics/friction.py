"""Friction-coefficient laws for clutches and brakes (PHYSICS 2.4).

Every law maps the magnitude of the slip speed ``|w_rel|`` [rad/s] to a
coefficient ``mu >= 0``; the friction element applies it with the sign of the
slip (MSL semantics).  ``mu(0)`` is the sticking coefficient that sets the
static capacity ``peak * cgeo * mu(0) * fn``.

Laws that depend on more than the slip (temperature) keep that state as
attributes which the owning model updates between steps.  A law states its
coefficient once, as an expression over the slip ``wr`` [rad/s] and the normal
force ``fn`` [N] (:meth:`FrictionLaw.expr`, see :mod:`clutch_twin.physics.expr`):
the driveline's code generator inlines it, :meth:`FrictionLaw.mu` evaluates it.
"""
from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from typing import Any, Sequence

from .expr import compile_expr


class FrictionError(ValueError):
    """A friction law was given parameters that make no physical sense."""


class FrictionLaw(ABC):
    """Coefficient of friction as a function of slip speed."""

    @abstractmethod
    def mu(self, w_rel: float) -> float:
        """Coefficient at slip speed ``w_rel`` [rad/s] (sign ignored)."""

    def expr(self) -> tuple[str, dict[str, Any]]:
        """``(source, constants)``: the coefficient as an expression of ``wr`` (slip, rad/s)
        and ``fn`` (normal force, N).  Default: a call of :meth:`mu` (laws with state)."""
        return "law(wr)", {"law": self.mu}

    @property
    def mu0(self) -> float:
        """Sticking coefficient ``mu(0)``."""
        return self.mu(0.0)


class ConstantFriction(FrictionLaw):
    """``mu`` independent of slip."""

    def __init__(self, mu: float) -> None:
        if not mu >= 0.0:
            raise FrictionError(f"mu must be >= 0, got {mu!r}")
        self.value = float(mu)

    def mu(self, w_rel: float) -> float:
        return self.value

    def expr(self) -> tuple[str, dict[str, Any]]:
        return "mu_const", {"mu_const": self.value}


class TableFriction(FrictionLaw):
    """Piecewise-linear ``mu(|w_rel|)`` table, as MSL's ``mu_pos``.

    ``points`` is a sequence of ``(w, mu)`` with ``w >= 0`` strictly
    increasing; outside the table the end values hold.
    """

    def __init__(self, points: Sequence[Sequence[float]]) -> None:
        pts = [(float(w), float(m)) for w, m in points]
        if not pts:
            raise FrictionError("friction table is empty")
        ws = [p[0] for p in pts]
        if ws[0] < 0.0 or any(b <= a for a, b in zip(ws, ws[1:])):
            raise FrictionError("friction table speeds must start >= 0 and increase strictly")
        if any(m < 0.0 for _, m in pts):
            raise FrictionError("friction table coefficients must be >= 0")
        self._w = ws
        self._m = [p[1] for p in pts]

    def mu(self, w_rel: float) -> float:
        w = abs(w_rel)
        ws, ms = self._w, self._m
        if w <= ws[0]:
            return ms[0]
        if w >= ws[-1]:
            return ms[-1]
        i = bisect.bisect_right(ws, w)
        w0, w1 = ws[i - 1], ws[i]
        return ms[i - 1] + (ms[i] - ms[i - 1]) * (w - w0) / (w1 - w0)


class StribeckFriction(FrictionLaw):
    """``mu = mu_slip + (mu_static - mu_slip) * exp(-(|w|/w_s)**sigma)`` (PHYSICS 2.4a).

    mu_static: sticking coefficient [-]; mu_slip: slipping coefficient [-];
    w_s: Stribeck velocity [rad/s]; sigma: shape exponent [-].
    """

    def __init__(self, mu_static: float, mu_slip: float, w_s: float = 10.0,
                 sigma: float = 1.0) -> None:
        if not (mu_static >= 0.0 and mu_slip >= 0.0):
            raise FrictionError("mu_static and mu_slip must be >= 0")
        if not (w_s > 0.0 and sigma > 0.0):
            raise FrictionError("Stribeck velocity w_s and exponent sigma must be > 0")
        self.mu_static = float(mu_static)
        self.mu_slip = float(mu_slip)
        self.w_s = float(w_s)
        self.sigma = float(sigma)
        self._inv_ws = 1.0 / self.w_s
        source, consts = self.expr()
        self._mu = compile_expr(source, ("wr",), consts)

    def expr(self) -> tuple[str, dict[str, Any]]:
        consts = {"mu_slip": self.mu_slip, "dmu": self.mu_static - self.mu_slip,
                  "inv_ws": self._inv_ws, "sigma": self.sigma}
        if self.sigma == 1.0:
            return "mu_slip + dmu * exp(-abs(wr) * inv_ws)", consts
        if self.sigma == 2.0:
            return "mu_slip + dmu * exp(-(wr * inv_ws) ** 2)", consts
        return "mu_slip + dmu * exp(-(abs(wr) * inv_ws) ** sigma)", consts

    def shape(self, w_rel: float) -> float:
        """Normalised Stribeck shape ``g`` in [0, 1]: 1 at zero slip."""
        dmu = self.mu_static - self.mu_slip
        return (self._mu(w_rel) - self.mu_slip) / dmu if dmu else 1.0

    def mu(self, w_rel: float) -> float:
        return self._mu(w_rel)


#: Temperature table of the separation study (PHYSICS 2.4b): (T [degC], mu).
SEPARATION_STUDY_MU_T: tuple[tuple[float, float], ...] = (
    (20.0, 0.38), (100.0, 0.39), (150.0, 0.42), (200.0, 0.39),
)
#: Coefficient above the table's last point (PHYSICS 2.4b).
SEPARATION_STUDY_MU_HOT = 0.25


class TemperatureFriction(FrictionLaw):
    """``mu = mu_T(T) * g(|w|)`` (PHYSICS 2.4b with the combined form).

    ``mu_T`` interpolates ``table`` linearly in temperature [degC]; above the
    last point it ramps to ``mu_hot`` over ``hot_ramp`` kelvin (0 = a step).
    ``g`` is a normalised Stribeck shape: ``g = r + (1 - r) * exp(-(|w|/w_s)**sigma)``
    where ``r = mu_slip_ratio`` is the slipping/sticking ratio (1 = no
    Stribeck effect).  ``temperature`` is set by the thermal model.
    """

    def __init__(self, table: Sequence[Sequence[float]] = SEPARATION_STUDY_MU_T,
                 mu_hot: float = SEPARATION_STUDY_MU_HOT, hot_ramp: float = 5.0,
                 mu_slip_ratio: float = 1.0, w_s: float = 10.0, sigma: float = 1.0,
                 temperature: float = 20.0) -> None:
        pts = [(float(t), float(m)) for t, m in table]
        if len(pts) < 1 or any(b[0] <= a[0] for a, b in zip(pts, pts[1:])):
            raise FrictionError("temperature table must have increasing temperatures")
        if hot_ramp < 0.0 or mu_hot < 0.0 or not 0.0 <= mu_slip_ratio <= 1.0:
            raise FrictionError("hot_ramp, mu_hot must be >= 0 and mu_slip_ratio in [0, 1]")
        if not (w_s > 0.0 and sigma > 0.0):
            raise FrictionError("Stribeck velocity w_s and exponent sigma must be > 0")
        self._t = [p[0] for p in pts]
        self._m = [p[1] for p in pts]
        self.mu_hot = float(mu_hot)
        self.hot_ramp = float(hot_ramp)
        self.ratio = float(mu_slip_ratio)
        self.w_s = float(w_s)
        self.sigma = float(sigma)
        self.temperature = float(temperature)

    def mu_t(self, temperature: float) -> float:
        """Temperature factor ``mu_T`` at ``temperature`` [degC]."""
        ts, ms = self._t, self._m
        if temperature <= ts[0]:
            return ms[0]
        if temperature > ts[-1]:
            if self.hot_ramp == 0.0 or temperature >= ts[-1] + self.hot_ramp:
                return self.mu_hot
            f = (temperature - ts[-1]) / self.hot_ramp
            return ms[-1] + (self.mu_hot - ms[-1]) * f
        i = bisect.bisect_left(ts, temperature)
        t0, t1 = ts[i - 1], ts[i]
        return ms[i - 1] + (ms[i] - ms[i - 1]) * (temperature - t0) / (t1 - t0)

    def mu(self, w_rel: float) -> float:
        g = self.ratio + (1.0 - self.ratio) * math.exp(-((abs(w_rel) / self.w_s) ** self.sigma))
        return self.mu_t(self.temperature) * g
