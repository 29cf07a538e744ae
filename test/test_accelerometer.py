"""Housing accelerometer model (clutch_twin.physics.accelerometer)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.analysis.judder_indicators import spectrum
from clutch_twin.physics.accelerometer import Accelerometer, AccelerometerParams, StateFilter


def drive(acc: Accelerometer, seconds: float, alpha, w_spider: float = 0.0,
          w_drive: float = 0.0, period: float = 1e-3):
    ts, xs = [], []
    for k in range(int(round(seconds / period)) + 1):
        t = k * period
        a, b = acc.advance(t, alpha(t), w_spider, w_spider * t, w_drive, w_drive * t)
        ts.append(a)
        xs.append(b)
    a, b = acc.flush()
    return np.concatenate(ts + [a]), np.concatenate(xs + [b])


def test_samples_at_5120_hz_whatever_the_device_period() -> None:
    for period in (1e-3, 0.5e-3, 1.25e-3):
        acc = Accelerometer(AccelerometerParams(noise_sigma=0.0))
        t, _ = drive(acc, 1.0, lambda t: 0.0, period=period)
        assert np.allclose(np.diff(t), 1.0 / 5120.0)
        assert len(t) == 5121


@pytest.mark.parametrize("period", [1e-3, 1e-4])
def test_drum_torsional_oscillation_appears_at_its_frequency(period: float) -> None:
    # the drum oscillating at 143 Hz (judder) is the only excitation: the spectrum peaks there
    p = AccelerometerParams(noise_sigma=0.0)
    acc = Accelerometer(p)
    amp = 300.0                                       # rad/s^2
    t, x = drive(acc, 2.0, lambda t: amp * math.sin(2 * math.pi * 143.0 * t), period=period)
    f, a = spectrum(x[len(x) // 2:], 5120.0)
    assert f[np.argmax(a)] == pytest.approx(143.0, abs=2.5)
    # steady amplitude = force/m times the oscillator's acceleration gain at 143 Hz
    r = 143.0 / p.natural_frequency
    gain = r ** 2 / math.sqrt((1 - r ** 2) ** 2 + (2 * p.damping_ratio * r) ** 2)
    # linear interpolation of the forcing between device periods: factor sinc^2(f*period)
    hold = (math.sin(math.pi * 143.0 * period) / (math.pi * 143.0 * period)) ** 2
    expected = p.drum_inertia * amp / p.mount_lever / p.housing_mass * gain * hold
    # amplitude of the 143 Hz component (least squares; the device period adds weak
    # interpolation images near 1/period +- 143 Hz, outside the analysed band)
    tt, xx = t[len(t) // 2:], x[len(x) // 2:]
    basis = np.column_stack((np.sin(2 * math.pi * 143.0 * tt), np.cos(2 * math.pi * 143.0 * tt)))
    coef = np.linalg.lstsq(basis, xx, rcond=None)[0]
    # 2 %: the 5120 Hz first-order hold attenuates the oscillator's state by sinc^2(143/5120)
    # = 0.9974, and the reading subtracts that state from the direct term F/m (5x larger)
    assert math.hypot(*coef) == pytest.approx(expected, rel=0.02)


def test_unbalance_shows_the_rotation_frequency_in_phase_quadrature() -> None:
    w = 2 * math.pi * 27.0                            # spider at 1620 r/min
    out = {}
    for axis in ("vertical", "horizontal"):
        acc = Accelerometer(AccelerometerParams(axis=axis, noise_sigma=0.0, drive_unbalance=0.0))
        t, x = drive(acc, 2.0, lambda t: 0.0, w_spider=w)
        f, a = spectrum(x[len(x) // 2:], 5120.0, segment=1.0)
        assert f[np.argmax(a)] == pytest.approx(27.0, abs=1.0)
        out[axis] = x[len(x) // 2:]
    corr = np.corrcoef(out["vertical"], out["horizontal"])[0, 1]
    assert abs(corr) < 0.1                            # cos vs sin


def test_saturation_is_counted_and_clipped() -> None:
    acc = Accelerometer(AccelerometerParams(noise_sigma=0.0, range=1.0))
    _, x = drive(acc, 0.2, lambda t: 5e4 * math.sin(2 * math.pi * 300.0 * t))
    assert acc.saturation_count > 0 and np.abs(x).max() == 1.0


def test_same_seed_same_noise() -> None:
    runs = []
    for _ in range(2):
        acc = Accelerometer(AccelerometerParams(), name="vertical", seed=3)
        runs.append(drive(acc, 0.1, lambda t: 0.0)[1])
    np.testing.assert_array_equal(runs[0], runs[1])
    assert runs[0].std() == pytest.approx(0.02, rel=0.2)


@pytest.mark.parametrize("zeta", [0.0, 0.08, 1.0, 5.0])
@pytest.mark.parametrize("sizes", [[300], [1, 2, 700, 5], [257, 256, 1000]])
def test_block_filter_equals_the_sample_by_sample_recursion(zeta: float, sizes: list[int]) -> None:
    acc = Accelerometer(AccelerometerParams(damping_ratio=zeta))
    ref = acc._filter
    fast = StateFilter(ref.a, ref.b, ref.c, ref.d)
    f = np.random.default_rng(1).standard_normal(sum(sizes)) * 40.0
    edges = np.cumsum([0] + sizes)
    got = np.concatenate([fast.run(f[a:b]) for a, b in zip(edges[:-1], edges[1:])])
    want = ref.run_scalar(f)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-10 * np.abs(want).max())
    np.testing.assert_allclose(fast.state, ref.state, rtol=1e-9, atol=1e-18)


def test_block_filter_equals_the_transfer_function_form() -> None:
    # the same oscillator as scipy's lfilter of its transfer function (the former implementation)
    from scipy.signal import lfilter, ss2tf
    acc = Accelerometer(AccelerometerParams())
    flt = acc._filter
    num, den = ss2tf(flt.a, flt.b.reshape(2, 1), flt.c.reshape(1, 2), np.array([[flt.d]]))
    f = np.sin(np.arange(5000) * 0.17) * 30.0 + np.random.default_rng(2).standard_normal(5000)
    want = lfilter(num[0], den, f)
    got = np.concatenate([flt.run(f[i:i + 256]) for i in range(0, len(f), 256)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-11 * np.abs(want).max())


def test_the_model_does_not_import_scipy_signal() -> None:
    # scipy.signal costs about 0.5 s to import: a one-cycle dyno run is ~1.5 s
    import subprocess
    import sys
    code = ("import sys, math\n"
            "from clutch_twin.physics.accelerometer import Accelerometer, AccelerometerParams\n"
            "a = Accelerometer(AccelerometerParams())\n"
            "for k in range(200): a.advance(k * 1e-3, 1.0, 10.0, 0.01 * k, 20.0, 0.02 * k)\n"
            "assert len(a.flush()[0]) > 0\n"
            "print('scipy.signal' in sys.modules)\n")
    repo = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=repo)
    assert out.stdout.strip() == "False"
