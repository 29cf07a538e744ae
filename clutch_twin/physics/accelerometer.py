"""Housing accelerometers of the centrifugal-clutch dynamometer (PHYSICS 1.3) [model ASSUMED].

The study mounts two accelerometers on the clutch housing (PCB 352C68 vertical,
352C22 horizontal) and stores them at 5120 Hz; it gives no housing data, so the
signal model here is an assumption, chosen so that every line in the spectrum
comes from the simulated dynamics (nothing is injected at a fixed frequency):

* the housing seen by one sensor is a single-mode oscillator along the sensing
  axis (modal mass ``housing_mass``, natural frequency ``natural_frequency``,
  damping ratio ``damping_ratio``): ``m*x'' + c*x' + k*x = F(t)``;
* the force on it is the bearing reaction of the drum's torsional motion,
  ``J_drum*alpha_drum/mount_lever`` (``alpha_drum`` the drum's angular
  acceleration: judder, the drum oscillating on the torsional compliance, shows
  up here), plus the rotating unbalances of the spider and the drive shaft,
  ``u*w**2*cos(theta + phase)`` (``u`` = mass x eccentricity; horizontal
  sensors see the sine: ``phase`` = -90 deg);
* the sensor reads the housing acceleration ``x''`` plus white noise,
  clipped to its range (the saturation is counted, not silent).

Sampling: :meth:`Accelerometer.advance` is called once per device period with
the drum acceleration and the spider/drive speeds and angles at the end of the
period; the samples at ``sample_rate`` are produced in batches of periods
(:meth:`~Accelerometer.flush` at the end), with the forcing interpolated
linearly between the periods, through the oscillator's exact first-order-hold
discretisation at ``1/sample_rate`` (exact for that piecewise-linear forcing),
written as one linear state-space filter (:class:`StateFilter`: a batch at a time,
vectorised through tabulated powers of the transition matrix, state kept between
batches; no ``scipy.signal``, whose import alone costs about 0.5 s).  Angles must be
unwrapped (continuous shaft positions [rad]).
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from clutch_twin.physics.params import check_bounds, param

__all__ = ["AccelerometerParams", "Accelerometer", "StateFilter"]

_EMPTY = np.zeros(0)


@dataclass
class AccelerometerParams:
    """One housing accelerometer (config section ``accelerometer.<name>``)."""

    axis: str = param("vertical", "-", "sensing direction: vertical (sees cos of the unbalance "
                      "angle) or horizontal (sin)", choices=("vertical", "horizontal"))
    sample_rate: float = param(5120.0, "Hz", "stored sample rate (the study: 5120 Hz)", min=0.0,
                               min_exclusive=True)
    housing_mass: float = param(4.0, "kg", "modal mass of the housing along the axis [ASSUMED]",
                                min=0.0, min_exclusive=True)
    natural_frequency: float = param(320.0, "Hz", "housing mode along the axis [ASSUMED]",
                                     min=0.0, min_exclusive=True)
    damping_ratio: float = param(0.08, "-", "damping ratio of that mode [ASSUMED]", min=0.0)
    mount_lever: float = param(0.12, "m", "lever of the drum's torsional reaction on the "
                               "housing mount [ASSUMED]", min=0.0, min_exclusive=True)
    drum_inertia: float = param(0.004, "kg*m^2", "drum inertia whose torsional acceleration "
                                "loads the bearings", min=0.0)
    spider_unbalance: float = param(2.0e-5, "kg*m", "spider/shoe unbalance m*e [ASSUMED]",
                                    min=0.0)
    drive_unbalance: float = param(1.0e-5, "kg*m", "drive-shaft unbalance m*e [ASSUMED]", min=0.0)
    noise_sigma: float = param(0.02, "m/s^2", "white noise of the reading", min=0.0)
    range: float = param(490.0, "m/s^2", "measuring range +-range (PCB 352C68: +-50 g)",
                         min=0.0, min_exclusive=True)


class Accelerometer:
    """One accelerometer: housing oscillator + sensor; see the module doc.

    Attributes: ``saturation_count``; ``t`` [s] the time of the last sample.
    """

    def __init__(self, params: AccelerometerParams, name: str = "accelerometer",
                 seed: int = 0) -> None:
        check_bounds(params)
        p = params
        self.params = p
        self.name = name
        self.dt = 1.0 / p.sample_rate
        wn = 2.0 * math.pi * p.natural_frequency
        self._k_over_m = wn * wn
        self._c_over_m = 2.0 * p.damping_ratio * wn
        a = np.array([[0.0, 1.0], [-self._k_over_m, -self._c_over_m]])
        from scipy.linalg import expm
        # first-order hold (force linear between samples, as it is interpolated):
        # x[k+1] = Ad x[k] + G1 f[k] + G2 (f[k+1] - f[k])
        big = np.zeros((4, 4))
        big[:2, :2] = a * self.dt
        big[1, 2] = self.dt / p.housing_mass
        big[2, 3] = 1.0
        e = expm(big)
        self._ad = e[:2, :2]
        self._g1 = e[:2, 2]
        self._g2 = e[:2, 3]
        # as one LTI filter from the force samples f[k] to the reading y[k] = x''(t_k):
        # z = x - G2 f  ->  z[k+1] = Ad z + (Ad G2 + G1 - G2) f,  y = -C z + (1/m - C G2) f
        c = np.array([self._k_over_m, self._c_over_m])
        bz = self._ad @ self._g2 + self._g1 - self._g2
        self._filter = StateFilter(self._ad, bz, -c, 1.0 / p.housing_mass - c @ self._g2)
        self._queue: list[tuple[float, ...]] = []
        self._next_sample: float | None = None
        self.batch = 50
        self._phase = 0.0 if p.axis == "vertical" else -0.5 * math.pi
        self._rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(name.encode())]))
        self.t = 0.0
        self.saturation_count = 0
        self._buf = np.zeros(0)
        self._buf_i = 0

    def force(self, alpha_drum: float, w_spider: float, th_spider: float, w_drive: float,
              th_drive: float) -> float:
        """Force on the housing mode [N] (see module doc)."""
        p = self.params
        return (p.drum_inertia * alpha_drum / p.mount_lever
                + p.spider_unbalance * w_spider ** 2 * math.cos(th_spider + self._phase)
                + p.drive_unbalance * w_drive ** 2 * math.cos(th_drive + self._phase))

    def advance(self, t: float, alpha_drum: float, w_spider: float, th_spider: float,
                w_drive: float, th_drive: float) -> tuple[np.ndarray, np.ndarray]:
        """Queue the state at ``t``; returns ``(times [s], readings [m/s^2])`` when a batch is due.

        Samples in ``(t_prev, t]`` are produced in batches of ``batch`` device
        periods (vectorised); :meth:`flush` returns what is still queued.  The
        first call only sets the starting state.
        """
        self._queue.append((t, alpha_drum, w_spider, th_spider, w_drive, th_drive))
        if len(self._queue) > self.batch:
            return self.flush()
        return _EMPTY, _EMPTY

    def next_sample_time(self) -> float | None:
        """Earliest time [s] a sample not yet returned can have; None: none queued yet (the
        next one comes at or after the next state :meth:`advance` is given)."""
        if self._next_sample is not None:
            return self._next_sample
        return self._queue[0][0] if self._queue else None

    def flush(self) -> tuple[np.ndarray, np.ndarray]:
        """Samples of every queued period (see :meth:`advance`)."""
        q = self._queue
        if len(q) < 2:
            if q and self._next_sample is None:
                self._next_sample = q[0][0]
            return _EMPTY, _EMPTY
        arr = np.array(q)
        self._queue = [q[-1]]
        t0, t1 = arr[0, 0], arr[-1, 0]
        if self._next_sample is None:
            self._next_sample = t0
        n = int(math.floor((t1 - self._next_sample) / self.dt + 1e-9)) + 1
        if n <= 0:
            return _EMPTY, _EMPTY
        ts = self._next_sample + self.dt * np.arange(n)
        self._next_sample = float(ts[-1] + self.dt)
        tp = arr[:, 0]
        p = self.params
        force = (p.drum_inertia / p.mount_lever * np.interp(ts, tp, arr[:, 1])
                 + p.spider_unbalance * np.interp(ts, tp, arr[:, 2]) ** 2
                 * np.cos(np.interp(ts, tp, arr[:, 3]) + self._phase)
                 + p.drive_unbalance * np.interp(ts, tp, arr[:, 4]) ** 2
                 * np.cos(np.interp(ts, tp, arr[:, 5]) + self._phase))
        acc = self._filter.run(force)
        self.t = float(ts[-1])
        if p.noise_sigma > 0.0:
            acc = acc + p.noise_sigma * self._noise(len(acc))
        over = np.abs(acc) > p.range
        if over.any():
            self.saturation_count += int(over.sum())
            acc = np.clip(acc, -p.range, p.range)
        return ts, acc

    def _noise(self, n: int) -> np.ndarray:
        """``n`` standard normals from a pre-drawn block (same seed and name: same noise)."""
        if self._buf_i + n > len(self._buf):
            self._buf = self._rng.standard_normal(max(4096, n))
            self._buf_i = 0
        out = self._buf[self._buf_i:self._buf_i + n]
        self._buf_i += n
        return out


class StateFilter:
    """Discrete LTI filter ``z[k+1] = A z[k] + b f[k]``, ``y[k] = c.z[k] + d f[k]`` (state z,
    starting at 0 and kept between calls), run a block of samples at a time.

    Within a sub-block of at most ``length`` samples from state ``z0``:
    ``z[k] = A^k (z0 + sum_{j<k} A^-(j+1) b f[j])``, one cumulative sum over tabulated
    ``A^k`` and ``A^-(j+1) b``.  ``length`` is the largest (at most ``max_length``) for
    which ``|A^-length|`` stays below ``max_growth``, which bounds the rounding error to
    about ``max_growth`` ulps of the largest term (a heavily damped ``A`` gets short
    sub-blocks, down to one sample).  Equal, to rounding, to the sample-by-sample recursion
    (:meth:`run_scalar`, which the tests compare it with).
    """

    def __init__(self, a: np.ndarray, b: np.ndarray, c: np.ndarray, d: float, *,
                 max_length: int = 512, max_growth: float = 1.0e4) -> None:
        a = np.asarray(a, dtype=float)
        self.a, self.b, self.c, self.d = a, np.asarray(b, dtype=float), np.asarray(c, float), d
        n = a.shape[0]
        inv = np.linalg.inv(a)
        rho = float(np.abs(np.linalg.eigvals(inv)).max())     # growth of A^-k per sample
        length = max_length if rho <= 1.0 else int(math.log(max_growth) / math.log(rho))
        self.length = max(1, min(max_length, length))
        pw, ipw = [np.eye(n)], [np.eye(n)]
        for _ in range(self.length):
            ipw.append(ipw[-1] @ inv)
            pw.append(pw[-1] @ a)
        self._pow = np.array(pw)                              # A^k, k = 0..length
        self._u = np.array([m @ self.b for m in ipw[1:]])     # A^-(j+1) b, j < length
        self.state = np.zeros(n)

    def run(self, f: np.ndarray) -> np.ndarray:
        """Outputs ``y`` for the inputs ``f`` (1-D); advances the state."""
        f = np.asarray(f, dtype=float)
        y = np.empty(len(f))
        z0 = self.state
        L = self.length
        for s in range(0, len(f), L):
            fs = f[s:s + L]
            m = len(fs)
            acc = np.empty((m + 1, len(z0)))
            acc[0] = z0
            np.cumsum(self._u[:m] * fs[:, None], axis=0, out=acc[1:])
            acc[1:] += z0
            z = np.einsum("kij,kj->ki", self._pow[:m + 1], acc)
            y[s:s + m] = z[:m] @ self.c + self.d * fs
            z0 = z[m]
        self.state = z0
        return y

    def run_scalar(self, f: np.ndarray) -> np.ndarray:
        """The same outputs, one sample at a time (the reference of :meth:`run`)."""
        y = np.empty(len(f))
        z = self.state
        for k, fk in enumerate(np.asarray(f, dtype=float)):
            y[k] = self.c @ z + self.d * fk
            z = self.a @ z + self.b * fk
        self.state = z
        return y
