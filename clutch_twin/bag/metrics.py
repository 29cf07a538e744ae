"""Comparison metrics for a candidate trace against a reference trace (pure numpy).

Everything here works on plain arrays: time stamps ``t`` in seconds (sorted,
non-decreasing) and sample values ``y`` in SI units.  ``clutch_twin.bag.compare``
reads the bags and calls these functions; nothing here knows about bags.

Conventions
-----------
* Offsets follow one sign rule everywhere: ``candidate_time + offset ≈
  reference_time``.  A candidate that lags the reference by 37 ms gives
  ``offset = -0.037``.
* Resampling is onto a common uniform grid over the overlap of the two records,
  by linear interpolation (``kind="linear"``) or zero-order hold
  (``kind="previous"``, for commands that are sent as steps).
* NaN samples (e.g. a JointState joint that a CSV import did not fill) are
  excluded pairwise from every metric; ``n`` reports how many pairs were used.
* The weighted RMS norm is the FMI cross-check style
  ``sqrt(mean(((c - r) / (abs_tol*range(r) + rel_tol*|r|))**2))`` with default
  ``abs_tol = rel_tol = 1e-3`` (0.1 % of the reference's range plus 0.1 % of its
  local magnitude); a norm ``<= 1`` passes.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

#: Default weights of the weighted RMS norm (see module docstring).
DEFAULT_ABS_TOL = 1e-3
DEFAULT_REL_TOL = 1e-3


class MetricsError(ValueError):
    """Signals cannot be compared (too short, no overlap, nothing finite)."""


# --------------------------------------------------------------------------- resampling

def _as_trace(t: Any, y: Any, what: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if t.shape != y.shape:
        raise MetricsError(f"{what}: {t.size} time stamps but {y.size} values")
    if t.size < 2:
        raise MetricsError(f"{what}: needs at least 2 samples, has {t.size}")
    if np.any(np.diff(t) < 0.0):
        raise MetricsError(f"{what}: time stamps are not sorted")
    return t, y


def median_period(t: Any) -> float:
    """Median sample period [s] of the stamps ``t`` (zero periods ignored)."""
    d = np.diff(np.asarray(t, dtype=np.float64))
    d = d[d > 0.0]
    if d.size == 0:
        raise MetricsError("cannot take a sample period: fewer than 2 distinct time stamps")
    return float(np.median(d))


def interpolate(t: np.ndarray, y: np.ndarray, grid: np.ndarray, kind: str = "linear") -> np.ndarray:
    """Values of the trace ``(t, y)`` at ``grid``.

    ``kind="linear"`` interpolates linearly; ``kind="previous"`` holds the last
    sample at or before each grid time (zero-order hold, for step commands).
    Grid points outside ``[t[0], t[-1]]`` hold the end values.
    """
    if kind == "linear":
        return np.interp(grid, t, y)
    if kind == "previous":
        idx = np.searchsorted(t, grid, side="right") - 1
        return y[np.clip(idx, 0, y.size - 1)]
    raise MetricsError(f"unknown interpolation kind {kind!r} (linear, previous)")


@dataclass(frozen=True)
class Resampled:
    """Two signals on one uniform grid ``t`` [s] (reference time base)."""

    t: np.ndarray
    ref: np.ndarray
    cand: np.ndarray
    dt: float


def resample_pair(t_ref: Any, y_ref: Any, t_cand: Any, y_cand: Any, *, dt: float | None = None,
                  offset: float = 0.0, kind: str = "linear") -> Resampled:
    """Put reference and candidate on a common grid over their overlap.

    The candidate's stamps are shifted by ``offset`` first (``t_cand + offset``
    is on the reference time base).  The grid step is ``dt`` or, if None, the
    coarser of the two median sample periods.
    """
    t_ref, y_ref = _as_trace(t_ref, y_ref, "reference")
    t_cand, y_cand = _as_trace(t_cand, y_cand, "candidate")
    t_cand = t_cand + offset
    lo = max(t_ref[0], t_cand[0])
    hi = min(t_ref[-1], t_cand[-1])
    if not hi > lo:
        raise MetricsError(
            f"reference [{t_ref[0]:.6g}, {t_ref[-1]:.6g}] s and candidate "
            f"[{t_cand[0]:.6g}, {t_cand[-1]:.6g}] s do not overlap")
    if dt is None:
        dt = max(median_period(t_ref), median_period(t_cand))
    if not dt > 0.0:
        raise MetricsError(f"grid step must be > 0 s, got {dt!r}")
    n = int(math.floor((hi - lo) / dt * (1.0 + 1e-12))) + 1
    if n < 2:
        raise MetricsError(f"overlap of {hi - lo:.6g} s is shorter than one grid step "
                           f"of {dt:.6g} s")
    grid = lo + dt * np.arange(n)
    return Resampled(grid, interpolate(t_ref, y_ref, grid, kind),
                     interpolate(t_cand, y_cand, grid, kind), dt)


# --------------------------------------------------------------------------- alignment

@dataclass(frozen=True)
class XcorrResult:
    """Outcome of a cross-correlation alignment.

    ``offset`` [s]: ``candidate_time + offset ≈ reference_time``.  ``score`` is
    the Pearson correlation at the best integer lag; ``at_limit`` is True when the
    best lag sits on the edge of the search range (the true offset may be
    outside it).
    """

    offset: float
    score: float
    at_limit: bool
    dt: float


def xcorr_offset(t_ref: Any, y_ref: Any, t_cand: Any, y_cand: Any, *, max_lag: float = 1.0,
                 dt: float | None = None, min_overlap: float = 0.5,
                 kind: str = "linear") -> XcorrResult:
    """Time offset that best lines the candidate up with the reference.

    Both traces are sampled on one lattice of step ``dt`` (default: the coarser
    median period).  For every lag within ``±max_lag`` the Pearson correlation
    over the overlapping samples is computed (via FFT and running sums, so a
    constant level or a gain error does not bias it, and step-shaped signals
    are not penalised by zero padding).  Lags whose overlap is shorter than
    ``min_overlap`` times the shorter record are ignored.  The best lag is
    refined to a fraction of a sample by fitting a parabola through the peak
    and its two neighbours.
    """
    t_ref, y_ref = _as_trace(t_ref, y_ref, "reference")
    t_cand, y_cand = _as_trace(t_cand, y_cand, "candidate")
    if not max_lag > 0.0:
        raise MetricsError(f"max_lag must be > 0 s, got {max_lag!r}")
    if dt is None:
        dt = max(median_period(t_ref), median_period(t_cand))
    t0 = t_ref[0]
    nr = int(math.floor((t_ref[-1] - t0) / dt)) + 1
    m = int(math.ceil((t_cand[0] - t0) / dt))          # lattice index of the first candidate sample
    nc = int(math.floor((t_cand[-1] - t0) / dt)) - m + 1
    if nr < 3 or nc < 3:
        raise MetricsError("records too short for cross-correlation")
    r = interpolate(t_ref, y_ref, t0 + dt * np.arange(nr), kind)
    c = interpolate(t_cand, y_cand, t0 + dt * (m + np.arange(nc)), kind)
    for arr in (r, c):
        if not np.all(np.isfinite(arr)):
            arr[~np.isfinite(arr)] = np.nanmean(arr) if np.any(np.isfinite(arr)) else 0.0
    r = r - r.mean()
    c = c - c.mean()

    # s = m + k: candidate local index j pairs with reference index j + s; offset = k*dt.
    k_lo = int(math.ceil(-max_lag / dt - 1e-9))
    k_hi = int(math.floor(max_lag / dt + 1e-9))
    s = np.arange(k_lo, k_hi + 1) + m
    j0 = np.maximum(0, -s)
    j1 = np.minimum(nc, nr - s)
    count = j1 - j0
    need = max(3, int(min_overlap * min(nr, nc)))
    valid = count >= need
    if not np.any(valid):
        raise MetricsError(f"reference and candidate do not overlap within ±{max_lag:g} s")
    size = 1 << int(math.ceil(math.log2(nr + nc)))
    q = np.fft.irfft(np.fft.rfft(r, size) * np.conj(np.fft.rfft(c, size)), size)
    sxy = q[np.mod(s, size)]
    cr = np.concatenate(([0.0], np.cumsum(r)))
    cr2 = np.concatenate(([0.0], np.cumsum(r * r)))
    cc = np.concatenate(([0.0], np.cumsum(c)))
    cc2 = np.concatenate(([0.0], np.cumsum(c * c)))
    j0c = np.clip(j0, 0, nc)
    j1c = np.clip(j1, 0, nc)
    rs0 = np.clip(j0 + s, 0, nr)
    rs1 = np.clip(j1 + s, 0, nr)
    sx = cr[rs1] - cr[rs0]
    sxx = cr2[rs1] - cr2[rs0]
    sy = cc[j1c] - cc[j0c]
    syy = cc2[j1c] - cc2[j0c]
    n = np.maximum(count, 1).astype(np.float64)
    var = (n * sxx - sx * sx) * (n * syy - sy * sy)
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = (n * sxy - sx * sy) / np.sqrt(var)
    rho[~valid | ~(var > 0.0) | ~np.isfinite(rho)] = -np.inf
    best = int(np.argmax(rho))
    if not np.isfinite(rho[best]):
        raise MetricsError("cross-correlation undefined: a signal is constant over the overlap")
    frac = 0.0
    at_limit = best == 0 or best == rho.size - 1 \
        or not (np.isfinite(rho[best - 1]) and np.isfinite(rho[best + 1]))
    if not at_limit:
        a, b, cpk = rho[best - 1], rho[best], rho[best + 1]
        den = a - 2.0 * b + cpk
        if den < 0.0:
            frac = float(np.clip(0.5 * (a - cpk) / den, -0.5, 0.5))
    k = (s[best] - m) + frac
    return XcorrResult(offset=float(k * dt), score=float(rho[best]), at_limit=bool(at_limit),
                       dt=float(dt))


def _crossing(t: np.ndarray, y: np.ndarray, thr: float, i: int, interpolate_time: bool) -> float:
    """Time at which the segment ``i-1 → i`` reaches ``thr`` (linear), or ``t[i]``."""
    if not interpolate_time or i == 0:
        return float(t[i])
    y0, y1 = y[i - 1], y[i]
    if y1 == y0:
        return float(t[i])
    return float(t[i - 1] + (thr - y0) / (y1 - y0) * (t[i] - t[i - 1]))


def first_crossing(t: Any, y: Any, threshold: float, *, direction: str = "rising",
                   after: float | None = None, interpolate_time: bool = True) -> float | None:
    """First time [s] the signal crosses ``threshold`` in ``direction``.

    ``rising``: from below to ``>= threshold``; ``falling``: from above to
    ``<= threshold``.  A record that already starts beyond the threshold has
    not crossed it.  Only crossings at or after ``after`` count.  With
    ``interpolate_time`` the time is interpolated linearly between the two
    samples; without it (step commands) it is the first sample beyond.
    Returns None if the signal never crosses.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if direction == "rising":
        beyond = y >= threshold
    elif direction == "falling":
        beyond = y <= threshold
    else:
        raise MetricsError(f"unknown crossing direction {direction!r} (rising, falling)")
    hit = beyond[1:] & ~beyond[:-1] & np.isfinite(y[:-1])
    if after is not None:
        hit &= t[1:] >= after
    idx = np.flatnonzero(hit)
    if idx.size == 0:
        return None
    return _crossing(t, y, threshold, int(idx[0]) + 1, interpolate_time)


def lockup_time(t: Any, slip: Any, threshold: float, *, after: float | None = None) -> float | None:
    """First time [s] ``|slip|`` falls below ``threshold`` after having been at or above it.

    Only the part of the record at or after ``after`` is searched for the
    fall (the "having been above" may lie before it).  Returns None if the
    clutch never locks.
    """
    t = np.asarray(t, dtype=np.float64)
    a = np.abs(np.asarray(slip, dtype=np.float64))
    above = np.flatnonzero(a >= threshold)
    if above.size == 0:
        return None
    start = int(above[0]) + 1
    if after is not None:
        start = max(start, int(np.searchsorted(t, after, side="left")))
    below = np.flatnonzero(a[start:] < threshold)
    if below.size == 0:
        return None
    i = start + int(below[0])
    if a[i - 1] >= threshold:
        tc = _crossing(t, a, threshold, i, True)
        return tc if after is None else max(tc, float(after))
    return float(t[i])


# --------------------------------------------------------------------------- signal metrics

@dataclass(frozen=True)
class SignalMetrics:
    """Errors of a candidate against a reference on a common grid (SI units of the signal).

    ``nrmse`` is ``rmse / range(ref)`` (range = max - min; if the reference is
    constant, its magnitude is used, and if that is zero too, ``nrmse`` is 0 for
    a zero error and inf otherwise).  ``gain``/``bias`` are the least-squares
    fit ``cand ≈ gain*ref + bias``.  Peaks are the samples of largest
    magnitude (signed values); ``peak_error`` is ``(peak_cand - peak_ref) /
    |peak_ref|`` and ``peak_time_error`` is ``t_peak_cand - t_peak_ref`` [s].
    """

    n: int
    rmse: float
    nrmse: float
    max_abs: float
    mean_error: float
    wrms: float
    abs_tol: float
    rel_tol: float
    gain: float
    bias: float
    ref_range: float
    peak_ref: float
    peak_cand: float
    t_peak_ref: float
    t_peak_cand: float
    peak_error: float
    peak_time_error: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def wrms_norm(ref: Any, cand: Any, *, abs_tol: float = DEFAULT_ABS_TOL,
              rel_tol: float = DEFAULT_REL_TOL) -> float:
    """FMI cross-check weighted RMS norm; ``<= 1`` passes (see module docstring).

    If the weight is zero somewhere (constant zero reference), the norm is 0
    when the errors are zero there too, inf otherwise.
    """
    r = np.asarray(ref, dtype=np.float64)
    c = np.asarray(cand, dtype=np.float64)
    w = abs_tol * float(np.ptp(r)) + rel_tol * np.abs(r)
    e = c - r
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(w > 0.0, e / np.where(w > 0.0, w, 1.0), np.where(e == 0.0, 0.0, np.inf))
    return float(np.sqrt(np.mean(q * q)))


def gain_estimate(ref: Any, cand: Any) -> tuple[float, float]:
    """Least-squares ``(gain, bias)`` of ``cand ≈ gain*ref + bias``; NaN if ref is constant."""
    r = np.asarray(ref, dtype=np.float64)
    c = np.asarray(cand, dtype=np.float64)
    rm = r - r.mean()
    den = float(np.dot(rm, rm))
    if not den > 0.0:
        return math.nan, math.nan
    gain = float(np.dot(rm, c - c.mean()) / den)
    return gain, float(c.mean() - gain * r.mean())


def signal_metrics(t: Any, ref: Any, cand: Any, *, abs_tol: float = DEFAULT_ABS_TOL,
                   rel_tol: float = DEFAULT_REL_TOL) -> SignalMetrics:
    """Every per-signal metric for reference and candidate sampled at the same times ``t``."""
    t = np.asarray(t, dtype=np.float64)
    r = np.asarray(ref, dtype=np.float64)
    c = np.asarray(cand, dtype=np.float64)
    ok = np.isfinite(r) & np.isfinite(c)
    if not np.any(ok):
        raise MetricsError("no sample where both reference and candidate are finite")
    t, r, c = t[ok], r[ok], c[ok]
    e = c - r
    rmse = float(np.sqrt(np.mean(e * e)))
    rng = float(np.ptp(r))
    scale = rng if rng > 0.0 else float(np.max(np.abs(r)))
    if scale > 0.0:
        nrmse = rmse / scale
    else:
        nrmse = 0.0 if rmse == 0.0 else math.inf
    ir = int(np.argmax(np.abs(r)))
    ic = int(np.argmax(np.abs(c)))
    pr, pc = float(r[ir]), float(c[ic])
    if pr != 0.0:
        peak_error = (pc - pr) / abs(pr)
    else:
        peak_error = 0.0 if pc == 0.0 else math.inf
    gain, bias = gain_estimate(r, c)
    return SignalMetrics(
        n=int(r.size), rmse=rmse, nrmse=float(nrmse), max_abs=float(np.max(np.abs(e))),
        mean_error=float(np.mean(e)), wrms=wrms_norm(r, c, abs_tol=abs_tol, rel_tol=rel_tol),
        abs_tol=float(abs_tol), rel_tol=float(rel_tol), gain=gain, bias=bias, ref_range=rng,
        peak_ref=pr, peak_cand=pc, t_peak_ref=float(t[ir]), t_peak_cand=float(t[ic]),
        peak_error=float(peak_error), peak_time_error=float(t[ic] - t[ir]))


# --------------------------------------------------------------------------- clutch metrics

@dataclass(frozen=True)
class ClutchEvents:
    """Engagement figures of one pack from its slip speed and friction torque.

    ``t_onset`` [s]: first time ``|T|`` rises to ``torque_threshold`` (or the
    first sample, if the pack already carries torque at the start);
    ``t_lockup`` [s]: first time ``|slip|`` falls below ``lock_threshold`` after
    having been above it, at or after the onset (None if it never locks, e.g.
    the off-going pack of a power shift); ``slip_duration`` [s] = lock-up -
    onset; ``friction_work`` [J] = ∫|T·w| dt over the record; ``peak_power``
    [W] = max |T·w|; ``max_temperature`` [°C] (None without a temperature trace).
    """

    t_onset: float | None
    t_lockup: float | None
    slip_duration: float | None
    friction_work: float
    peak_power: float
    max_temperature: float | None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    if y.size < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def clutch_events(t: Any, slip: Any, torque: Any, *, lock_threshold: float, torque_threshold: float,
                  t_temp: Any = None, temperature: Any = None) -> ClutchEvents:
    """:class:`ClutchEvents` of one pack.

    ``t`` [s], ``slip`` [rad/s] and ``torque`` [N·m] share the stamps ``t``;
    ``t_temp``/``temperature`` [°C] are the optional plate-temperature trace.
    NaN samples count as zero power.
    """
    t = np.asarray(t, dtype=np.float64)
    w = np.asarray(slip, dtype=np.float64)
    tq = np.asarray(torque, dtype=np.float64)
    if not (t.shape == w.shape == tq.shape) or t.size < 2:
        raise MetricsError("clutch trace needs matching time, slip and torque arrays "
                           "of >= 2 samples")
    at = np.abs(tq)
    if at[0] >= torque_threshold:
        t_onset: float | None = float(t[0])
    else:
        t_onset = first_crossing(t, at, torque_threshold, direction="rising")
    t_lock = None
    if t_onset is not None:
        t_lock = lockup_time(t, w, lock_threshold, after=t_onset)
    power = np.nan_to_num(np.abs(tq * w))
    t_max = None
    if temperature is not None:
        temp = np.asarray(temperature, dtype=np.float64)
        if np.any(np.isfinite(temp)):
            t_max = float(np.nanmax(temp))
    return ClutchEvents(
        t_onset=t_onset, t_lockup=t_lock,
        slip_duration=None if (t_lock is None or t_onset is None) else t_lock - t_onset,
        friction_work=_trapezoid(power, t), peak_power=float(np.max(power)), max_temperature=t_max)
