"""Judder indicators of the centrifugal judder study as array functions (PHYSICS 2.12).

No bag, no plotting here: every function takes numpy arrays (SI units: s, N*m,
m/s, Pa, W/m^2) and returns numbers or arrays, so each can be checked against a
hand-computed case.  :mod:`clutch_twin.analysis.judder` applies them to a bag.

* :func:`segment_cycles`      engagement cycles from the clutch torque;
* :func:`ts_td`               Ts (largest torque before full engagement), Td (mean
  torque over ``window`` s after the sliding velocity first reaches ``td_velocity``),
  their ratio and the judder class against 1.275 (:func:`judder_class`);
* :func:`friction_slope`      dmu/dVx of a straight-line fit at low Vx;
* :func:`negative_damping`    the criterion ``dmu/dVx < -C/Fn``;
* :func:`pressure_undulation` pn/p(t) = (pi*E_r*Delta/(lam*p))/(1 - Vx/Vc);
* :func:`critical_velocity`   Vc = 4*pi/(c_d*mu*E_r*lam);
* :func:`surface_temperature_rise` the 1-D surrogate ``dT = (2q/K)*sqrt(alpha*t/pi)``
  generalised to a time-varying flux by Duhamel superposition (exact for a
  piecewise-constant flux, one FFT convolution);
* :func:`spectrum`, :func:`defect_lines` accelerometer spectrum and the lines
  ``f = +-m*f_drive + n*f_fl``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["JUDDER_LIMIT", "TD_VELOCITY", "TD_WINDOW", "segment_cycles", "TsTd", "ts_td",
           "judder_class", "friction_slope", "negative_damping", "critical_velocity",
           "pressure_undulation", "max_with_time", "surface_temperature_rise", "resample",
           "spectrum", "defect_lines", "DefectLine", "moving_source_temperature"]

#: Ts/Td below which the study classes a cycle judder-acceptable (1.2 in earlier work).
JUDDER_LIMIT = 1.275
#: Sliding velocity that starts the Td window [m/s].
TD_VELOCITY = 9.5
#: Length of the Td window [s].
TD_WINDOW = 1.0


def segment_cycles(t: np.ndarray, torque: np.ndarray, threshold: float = 0.2,
                   min_gap: float = 0.5, min_duration: float = 0.2) -> list[tuple[int, int]]:
    """Index ranges ``[i0, i1)`` where ``|torque| > threshold`` [N*m] (one per engagement).

    Runs separated by less than ``min_gap`` [s] are merged; runs shorter than
    ``min_duration`` [s] are dropped.
    """
    t = np.asarray(t, float)
    on = np.abs(np.asarray(torque, float)) > threshold
    if not on.any():
        return []
    edges = np.diff(np.concatenate(([0], on.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    runs: list[list[int]] = []
    for a, b in zip(starts, ends):
        if runs and t[a] - t[runs[-1][1] - 1] < min_gap:
            runs[-1][1] = int(b)
        else:
            runs.append([int(a), int(b)])
    return [(a, b) for a, b in runs if t[b - 1] - t[a] >= min_duration]


@dataclass(frozen=True)
class TsTd:
    """Result of :func:`ts_td` (torques in N*m, times in s)."""

    ts: float
    ts_time: float
    td: float
    td_start: float
    td_velocity: float      # the velocity that started the window [m/s]
    adapted: bool           # True: Vx never reached td_velocity; the window starts at max Vx
    lock_time: float        # full engagement (first |Vx| <= lock_velocity), NaN if none

    @property
    def ratio(self) -> float:
        """Ts/Td (NaN if Td is not positive)."""
        return self.ts / self.td if self.td > 0.0 else math.nan


def ts_td(t: np.ndarray, torque: np.ndarray, vx: np.ndarray, td_velocity: float = TD_VELOCITY,
          window: float = TD_WINDOW, lock_velocity: float = 0.01) -> TsTd:
    """Ts, Td of one cycle (PHYSICS 2.12).

    ``Ts`` = largest ``|torque|`` before full engagement (the first sample with
    ``|vx| <= lock_velocity`` after the sliding started; the whole trace if the
    clutch never locks).  ``Td`` = mean ``|torque|`` over ``[t_x, t_x + window]``,
    ``t_x`` = first time ``|vx| >= td_velocity``.  If the cycle never slides
    that fast (the twin's speeds may differ from the study's), the window
    starts at the time of the largest ``|vx|`` and ``adapted`` is set.
    """
    t, tq, v = (np.asarray(a, float) for a in (t, torque, vx))
    if len(t) == 0:
        raise ValueError("ts_td: empty cycle")
    av, at = np.abs(v), np.abs(tq)
    sliding = np.flatnonzero(av > lock_velocity)
    lock = math.nan
    end = len(t)
    if len(sliding):
        after = np.flatnonzero(av[sliding[0]:] <= lock_velocity)
        if len(after):
            end = sliding[0] + int(after[0]) + 1
            lock = float(t[end - 1])
    i_ts = int(np.argmax(at[:end]))
    reached = np.flatnonzero(av >= td_velocity)
    if len(reached):
        i_x, adapted = int(reached[0]), False
    else:
        i_x, adapted = int(np.argmax(av)), True
    t_x = float(t[i_x])
    sel = (t >= t_x) & (t <= t_x + window)
    td = float(np.mean(at[sel]))
    return TsTd(ts=float(at[i_ts]), ts_time=float(t[i_ts]), td=td, td_start=t_x,
                td_velocity=float(av[i_x]), adapted=adapted, lock_time=lock)


def judder_class(ratio: float, limit: float = JUDDER_LIMIT) -> str:
    """``"acceptable"`` if ``ratio < limit``, ``"judder"`` if not, ``"undefined"`` for NaN."""
    if not math.isfinite(ratio):
        return "undefined"
    return "acceptable" if ratio < limit else "judder"


def friction_slope(vx: np.ndarray, mu: np.ndarray, v_max: float = 1.0,
                   v_min: float = 0.0) -> tuple[float, float, int]:
    """``(slope [s/m], intercept, points)`` of a straight line mu = a*Vx + b fitted at low Vx.

    Uses the samples with ``v_min < |vx| <= v_max`` and finite mu; slope and
    intercept are NaN with fewer than 3 points (or no spread in Vx).
    """
    v = np.abs(np.asarray(vx, float))
    m = np.asarray(mu, float)
    sel = (v > v_min) & (v <= v_max) & np.isfinite(m)
    n = int(sel.sum())
    if n < 3 or np.ptp(v[sel]) <= 0.0:
        return math.nan, math.nan, n
    a, b = np.polyfit(v[sel], m[sel], 1)
    return float(a), float(b), n


def negative_damping(slope: float, damping: float, normal_force: float) -> tuple[float, bool]:
    """``(critical slope -C/Fn [s/m], unstable)``: unstable if ``slope < -C/Fn``.

    ``damping`` C [N*s/m] is the system's linear damping at the friction
    interface (a torsional damping c_t [N*m*s/rad] at radius r gives c_t/r**2),
    ``normal_force`` Fn [N].
    """
    if not normal_force > 0.0:
        return math.nan, False
    crit = -damping / normal_force
    return crit, bool(slope < crit)


def critical_velocity(mu: np.ndarray | float, e_r: float, lam: float,
                      c_d: float) -> np.ndarray | float:
    """``Vc = 4*pi/(c_d*mu*E_r*lam)`` [m/s] (inf where mu = 0)."""
    mu = np.asarray(mu, float)
    with np.errstate(divide="ignore"):
        return 4.0 * math.pi / (c_d * mu * e_r * lam)


def pressure_undulation(vx: np.ndarray, p: np.ndarray, mu: np.ndarray, e_r: float, delta: float,
                        lam: float, c_d: float) -> np.ndarray:
    """pn/p(t) = (pi*E_r*Delta/(lam*p))/(1 - |Vx|/Vc) (PHYSICS 2.12); NaN where p <= 0.

    Signed: it grows without bound as |Vx| -> Vc from below and is negative
    beyond Vc (past the TEI threshold); plots and maxima use its magnitude.
    """
    v = np.abs(np.asarray(vx, float))
    p = np.asarray(p, float)
    mu = np.asarray(mu, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        iso = np.where(p > 0.0, math.pi * e_r * delta / (lam * p), np.nan)
        den = 1.0 - v * c_d * mu * e_r * lam / (4.0 * math.pi)
        return iso / den


def max_with_time(t: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """``(max |x|, time)`` over the finite samples; ``(nan, nan)`` if none."""
    a = np.abs(np.asarray(x, float))
    ok = np.isfinite(a)
    if not ok.any():
        return math.nan, math.nan
    i = int(np.flatnonzero(ok)[np.argmax(a[ok])])
    return float(a[i]), float(np.asarray(t, float)[i])


def resample(t: np.ndarray, x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``x`` linearly interpolated onto a uniform grid of step ``dt`` from ``t[0]``."""
    t = np.asarray(t, float)
    n = int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
    grid = t[0] + dt * np.arange(n)
    return grid, np.interp(grid, t, np.asarray(x, float))


def surface_temperature_rise(q: np.ndarray, dt: float, conductivity: float,
                             diffusivity: float) -> np.ndarray:
    """Surface temperature rise [K] of a semi-infinite body under flux ``q`` [W/m^2].

    ``q[j]`` is held over ``[j*dt, (j+1)*dt)``; the result ``[k]`` is the rise
    at ``(k+1)*dt``.  Duhamel superposition of the constant-flux solution
    ``dT = (2q/K)*sqrt(alpha*t/pi)`` (PHYSICS 2.12, 1-D surrogate)::

        dT_k = 2*sqrt(alpha*dt/pi)/K * sum_{m=0}^{k} q_{k-m}*(sqrt(m+1) - sqrt(m))
    """
    q = np.asarray(q, float)
    if len(q) == 0:
        return q.copy()
    m = np.arange(len(q), dtype=float)
    kernel = np.sqrt(m + 1.0) - np.sqrt(m)
    if len(q) > 64:
        from scipy.signal import fftconvolve
        conv = fftconvolve(q, kernel)[:len(q)]
    else:
        conv = np.convolve(q, kernel)[:len(q)]
    return 2.0 * math.sqrt(diffusivity * dt / math.pi) / conductivity * conv


def spectrum(x: np.ndarray, fs: float, segment: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """``(f [Hz], amplitude spectral density [unit/sqrt(Hz)])`` by Welch (Hann, 50 % overlap).

    ``segment`` [s] sets the resolution (2 Hz for 0.5 s).
    """
    from scipy.signal import welch
    x = np.asarray(x, float)
    nper = max(8, min(len(x), int(round(segment * fs))))
    f, pxx = welch(x - np.mean(x), fs=fs, nperseg=nper, window="hann", detrend="constant")
    return f, np.sqrt(pxx)


@dataclass(frozen=True)
class DefectLine:
    """One defect line ``f = sign*m*f_drive + n*f_fl`` [Hz]."""

    f: float
    m: int
    n: int
    sign: int

    @property
    def label(self) -> str:
        s = "+" if self.sign > 0 else "-"
        return f"{s}{self.m}fd+{self.n}ffl"


def defect_lines(f_drive: float, f_fl: float, m_max: int = 2, n_max: int = 2,
                 f_max: float | None = None) -> list[DefectLine]:
    """Lines ``f = +-m*f_drive + n*f_fl`` for 1 <= m <= m_max, 1 <= n <= n_max with 0 < f <= f_max.

    Sorted by frequency; duplicates (same f to 1e-9 Hz) keep the first.
    """
    out: list[DefectLine] = []
    for m in range(1, m_max + 1):
        for n in range(1, n_max + 1):
            for sign in (1, -1):
                f = sign * m * f_drive + n * f_fl
                if f > 0.0 and (f_max is None or f <= f_max):
                    if all(abs(f - d.f) > 1e-9 for d in out):
                        out.append(DefectLine(float(f), m, n, sign))
    return sorted(out, key=lambda d: d.f)


def _time_integral_scaled(a: np.ndarray, big_w: float, shift: np.ndarray) -> np.ndarray:
    """``exp(shift) * int_0^W w**-1.5 * exp(-w - a**2/(4w)) dw`` without overflow.

    Closed form ``sqrt(pi)/a*(exp(-a)*erfc(a/(2 sqrt W) - sqrt W) + exp(a)*erfc(a/(2 sqrt W)
    + sqrt W))``; the second term is written with erfcx, and ``shift`` (the
    moving-frame factor, <= a) is folded into the exponents.
    """
    from scipy.special import erfc, erfcx
    sw = math.sqrt(big_w)
    s1 = a / (2.0 * sw) - sw
    s2 = a / (2.0 * sw) + sw
    t1 = np.exp(shift - a) * erfc(s1)
    t2 = np.exp(shift - (a * a / (4.0 * big_w) + big_w)) * erfcx(s2)
    return math.sqrt(math.pi) / a * (t1 + t2)


def moving_source_temperature(vx: float, flux: float, t: float, length: float, width: float,
                              conductivity: float, diffusivity: float, fraction: float = 1.0,
                              x: float = 0.0, y: float = 0.0, z: float = 0.0,
                              order: int = 24) -> float:
    """Temperature rise [K] of a half-space under a rectangular source moving at ``vx``.

    PHYSICS 2.12 Eqs. 24-26 (the source's full moving-source integral)::

        T = fraction*q*Vx/(8*K*alpha*pi**1.5) * int_{-l/2}^{l/2} int_{-B/2}^{B/2}
            exp(-(X - Xi)*Vx/(2 alpha)) * int_0^{Vx**2 t/(4 alpha)} w**-1.5
            exp(-w - u**2/(4w)) dw  dy_i dX_i,     u = Vx*r/(2 alpha)

    with ``q = flux`` [W/m^2] over the ``length x width`` [m] rectangle (so
    ``Q = q*l*B``), heating for ``t`` [s]; ``(x, y, z)`` [m] is the point in the
    source's frame (x along the motion, z into the body).  The time integral is
    done in closed form; the rectangle is split at the point into up to four
    sub-rectangles with the point at a corner, each integrated by Gauss-Legendre
    (``order`` points per side) after ``Xi = x + dX*s**2`` (likewise y), which
    clusters the nodes at the point and cancels the 1/r singularity.
    """
    if not (vx > 0.0 and t > 0.0):
        return 0.0
    k = vx / (2.0 * diffusivity)
    big_w = vx * vx * t / (4.0 * diffusivity)
    g, wts = np.polynomial.legendre.leggauss(order)
    s_nodes, s_w = 0.5 * (g + 1.0), 0.5 * wts          # Gauss-Legendre on [0, 1]
    total = 0.0
    xc = min(max(x, -length / 2), length / 2)
    yc = min(max(y, -width / 2), width / 2)
    # sub-rectangles with the point at a corner; Xi = xc + dX*s**2 (Jacobian 2*dX*s)
    for span_x in (-length / 2 - xc, length / 2 - xc):
        if span_x == 0.0:
            continue
        xi = xc + span_x * s_nodes ** 2
        wx = 2.0 * abs(span_x) * s_nodes * s_w
        for span_y in (-width / 2 - yc, width / 2 - yc):
            if span_y == 0.0:
                continue
            yi = yc + span_y * s_nodes ** 2
            wy = 2.0 * abs(span_y) * s_nodes * s_w
            dx = x - xi[:, None]
            r = np.sqrt(dx ** 2 + (y - yi[None, :]) ** 2 + z * z)
            a = np.maximum(k * r, 1e-300)
            vals = _time_integral_scaled(a, big_w, -dx * k)
            total += float(np.sum(wx[:, None] * wy[None, :] * vals))
    return fraction * flux * vx / (8.0 * conductivity * diffusivity * math.pi ** 1.5) * total
