"""Metrics on analytic signals (clutch_twin.bag.metrics)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_twin.bag.metrics import (
    MetricsError,
    clutch_events,
    first_crossing,
    gain_estimate,
    interpolate,
    lockup_time,
    median_period,
    resample_pair,
    signal_metrics,
    wrms_norm,
    xcorr_offset,
)


def smooth_step(t: np.ndarray, t0: float, width: float) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh((t - t0) / width))


def test_median_period_ignores_duplicate_stamps() -> None:
    t = np.array([0.0, 0.001, 0.001, 0.002, 0.003, 0.0045])
    assert median_period(t) == pytest.approx(0.001)


def test_resample_pair_uses_overlap_and_coarser_period() -> None:
    t_ref = np.arange(0.0, 2.0 + 1e-9, 0.001)
    t_cand = np.arange(0.5, 3.0 + 1e-9, 0.002)
    res = resample_pair(t_ref, 2.0 * t_ref, t_cand, 2.0 * t_cand)
    assert res.dt == pytest.approx(0.002)
    assert res.t[0] == pytest.approx(0.5)
    assert res.t[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(res.ref, 2.0 * res.t, atol=1e-12)
    np.testing.assert_allclose(res.cand, 2.0 * res.t, atol=1e-12)


def test_resample_pair_applies_offset_to_candidate() -> None:
    t = np.arange(0.0, 1.0, 0.001)
    res = resample_pair(t, t, t + 10.0, t, offset=-10.0)
    np.testing.assert_allclose(res.cand, res.ref, atol=1e-12)


def test_resample_pair_without_overlap_raises() -> None:
    t = np.arange(0.0, 1.0, 0.01)
    with pytest.raises(MetricsError, match="do not overlap"):
        resample_pair(t, t, t + 5.0, t)


def test_interpolate_previous_holds_steps() -> None:
    t = np.array([0.0, 1.0, 2.0])
    y = np.array([0.0, 1.0, 0.0])
    out = interpolate(t, y, np.array([0.5, 1.0, 1.99, 2.5]), kind="previous")
    np.testing.assert_array_equal(out, [0.0, 1.0, 1.0, 0.0])


@pytest.mark.parametrize("shift", [0.037, -0.0123, 0.0004, 0.25])
def test_xcorr_recovers_subsample_shift_despite_gain_and_level(shift: float) -> None:
    t = np.arange(0.0, 4.0, 0.001)
    ref = 300.0 * smooth_step(t, 1.5, 0.05) - 120.0 * smooth_step(t, 2.5, 0.1)
    cand = 1.02 * (300.0 * smooth_step(t - shift, 1.5, 0.05)
                   - 120.0 * smooth_step(t - shift, 2.5, 0.1)) + 40.0
    res = xcorr_offset(t, ref, t, cand, max_lag=0.5)
    assert res.offset == pytest.approx(-shift, abs=1e-4)
    assert res.score > 0.999
    assert not res.at_limit


def test_xcorr_handles_different_rates_and_start_times() -> None:
    t_ref = np.arange(0.0, 3.0, 0.001)
    t_cand = np.arange(0.2, 3.3, 0.0025)
    ref = smooth_step(t_ref, 1.0, 0.05)
    cand = smooth_step(t_cand - 0.02, 1.0, 0.05)
    res = xcorr_offset(t_ref, ref, t_cand, cand)
    assert res.dt == pytest.approx(0.0025)
    assert res.offset == pytest.approx(-0.02, abs=5e-4)


def test_xcorr_reports_limit_when_shift_exceeds_search_range() -> None:
    t = np.arange(0.0, 4.0, 0.001)
    ref = smooth_step(t, 1.5, 0.02)
    cand = smooth_step(t - 0.3, 1.5, 0.02)
    res = xcorr_offset(t, ref, t, cand, max_lag=0.1)
    assert res.at_limit
    assert abs(res.offset) == pytest.approx(0.1, abs=1e-3)


def test_xcorr_of_constant_signal_raises() -> None:
    t = np.arange(0.0, 1.0, 0.001)
    with pytest.raises(MetricsError, match="constant"):
        xcorr_offset(t, np.ones_like(t), t, np.ones_like(t))


@pytest.mark.parametrize(("direction", "threshold", "expected"), [
    ("rising", 0.5, 0.25),
    ("falling", 0.5, 0.75),
    ("rising", 2.0, None),
])
def test_first_crossing_interpolates_between_samples(direction: str, threshold: float,
                                                     expected: float | None) -> None:
    t = np.linspace(0.0, 1.0, 5)            # 0, .25, .5, .75, 1
    y = np.array([0.0, 0.5, 1.0, 0.5, 0.0])
    got = first_crossing(t, y, threshold, direction=direction)
    assert got == (None if expected is None else pytest.approx(expected))
    t2 = np.array([0.0, 0.1, 0.2, 0.3])
    y2 = np.array([0.0, 0.2, 0.8, 1.0])
    assert first_crossing(t2, y2, 0.5) == pytest.approx(0.15)


def test_first_crossing_without_interpolation_gives_step_sample() -> None:
    t = np.array([0.0, 0.1, 0.2, 0.3])
    y = np.array([0.0, 0.0, 1.0, 1.0])
    assert first_crossing(t, y, 0.5, interpolate_time=False) == pytest.approx(0.2)


def test_first_crossing_of_signal_starting_above_is_none() -> None:
    t = np.linspace(0.0, 1.0, 11)
    assert first_crossing(t, np.ones_like(t), 0.5) is None


def test_first_crossing_respects_after() -> None:
    t = np.linspace(0.0, 1.0, 101)
    y = np.sin(2.0 * math.pi * 2.0 * t)       # rises through 0 at 0.5 again
    assert first_crossing(t, y, 0.0, after=0.2) == pytest.approx(0.5, abs=1e-9)


def test_lockup_time_on_linear_slip_decay() -> None:
    t = np.linspace(0.0, 3.0, 3001)
    slip = np.maximum(0.0, 100.0 * (1.0 - t / 2.0))
    assert lockup_time(t, slip, 1.0) == pytest.approx(2.0 * (1.0 - 1.0 / 100.0), abs=1e-9)


def test_lockup_time_needs_slip_above_threshold_first() -> None:
    t = np.linspace(0.0, 3.0, 301)
    slip = np.where(t < 1.0, 0.0, 50.0)       # locked, then separates: never locks again
    assert lockup_time(t, slip, 1.0) is None
    assert lockup_time(t, np.zeros_like(t), 1.0) is None


def test_lockup_time_ignores_locks_before_after() -> None:
    t = np.linspace(0.0, 4.0, 4001)
    slip = np.where((t > 1.0) & (t < 3.0), 20.0, 0.0) + np.where(t < 0.5, 20.0, 0.0)
    assert lockup_time(t, slip, 1.0) == pytest.approx(0.5, abs=2e-3)
    assert lockup_time(t, slip, 1.0, after=1.5) == pytest.approx(3.0, abs=2e-3)


def test_signal_metrics_of_identical_signals_are_zero() -> None:
    t = np.linspace(0.0, 1.0, 1001)
    r = np.sin(2.0 * math.pi * t)
    m = signal_metrics(t, r, r.copy())
    assert m.rmse == 0.0 and m.max_abs == 0.0 and m.nrmse == 0.0 and m.wrms == 0.0
    assert m.gain == pytest.approx(1.0) and m.bias == pytest.approx(0.0, abs=1e-12)
    assert m.peak_error == 0.0 and m.peak_time_error == 0.0


def test_signal_metrics_of_constant_offset() -> None:
    t = np.linspace(0.0, 1.0, 1001)
    r = np.sin(2.0 * math.pi * t)
    m = signal_metrics(t, r, r + 0.1)
    assert m.rmse == pytest.approx(0.1)
    assert m.max_abs == pytest.approx(0.1)
    assert m.mean_error == pytest.approx(0.1)
    assert m.nrmse == pytest.approx(0.1 / 2.0, rel=1e-6)
    assert m.gain == pytest.approx(1.0)
    assert m.bias == pytest.approx(0.1)


def test_signal_metrics_reports_gain_error_and_peak() -> None:
    t = np.linspace(0.0, 2.0, 2001)
    r = 300.0 * np.exp(-((t - 1.0) / 0.1) ** 2)
    c = 1.02 * 300.0 * np.exp(-((t - 1.01) / 0.1) ** 2)
    m = signal_metrics(t, r, c)
    assert m.peak_ref == pytest.approx(300.0)
    assert m.peak_cand == pytest.approx(306.0)
    assert m.peak_error == pytest.approx(0.02)
    assert m.t_peak_ref == pytest.approx(1.0)
    assert m.peak_time_error == pytest.approx(0.01, abs=1e-9)
    assert gain_estimate(r, 1.02 * r)[0] == pytest.approx(1.02)


def test_signal_metrics_skip_nan_pairs() -> None:
    t = np.linspace(0.0, 1.0, 11)
    r = t.copy()
    c = t.copy()
    c[3] = np.nan
    m = signal_metrics(t, r, c)
    assert m.n == 10 and m.rmse == 0.0


def test_signal_metrics_all_nan_raises() -> None:
    t = np.linspace(0.0, 1.0, 11)
    with pytest.raises(MetricsError, match="finite"):
        signal_metrics(t, t, np.full_like(t, np.nan))


def test_wrms_norm_is_one_on_the_tolerance_band() -> None:
    r = np.linspace(0.0, 10.0, 101)
    band = 1e-3 * 10.0 + 1e-3 * np.abs(r)
    assert wrms_norm(r, r + band) == pytest.approx(1.0)
    assert wrms_norm(r, r - 0.5 * band) == pytest.approx(0.5)
    assert wrms_norm(r, r + band, abs_tol=2e-3, rel_tol=2e-3) == pytest.approx(0.5)


def test_wrms_norm_of_zero_reference() -> None:
    z = np.zeros(10)
    assert wrms_norm(z, z) == 0.0
    assert wrms_norm(z, z + 1.0) == math.inf


def test_clutch_events_on_analytic_engagement() -> None:
    # Torque 200 N·m from t=1 s; slip falls linearly from 100 rad/s to 0 at t=2 s.
    t = np.linspace(0.0, 3.0, 30001)
    torque = np.where(t >= 1.0, 200.0, 0.0)
    slip = np.clip(100.0 * (2.0 - t), 0.0, 100.0)
    temp_t = np.linspace(0.0, 3.0, 31)
    temp = 40.0 + 5.0 * temp_t
    ev = clutch_events(t, slip, torque, lock_threshold=1.0, torque_threshold=10.0,
                       t_temp=temp_t, temperature=temp)
    assert ev.t_onset == pytest.approx(1.0, abs=1e-4)
    assert ev.t_lockup == pytest.approx(1.99, abs=1e-4)
    assert ev.slip_duration == pytest.approx(0.99, abs=2e-4)
    assert ev.friction_work == pytest.approx(200.0 * 100.0 * 1.0 / 2.0, rel=1e-3)
    assert ev.peak_power == pytest.approx(200.0 * 100.0, rel=1e-3)
    assert ev.max_temperature == pytest.approx(55.0)


def test_clutch_events_of_off_going_pack_has_no_lockup() -> None:
    t = np.linspace(0.0, 2.0, 2001)
    torque = np.where(t < 1.0, 150.0, 0.0)
    slip = np.where(t < 1.0, 0.0, 30.0)
    ev = clutch_events(t, slip, torque, lock_threshold=1.0, torque_threshold=10.0)
    assert ev.t_onset == pytest.approx(0.0)
    assert ev.t_lockup is None and ev.slip_duration is None
    assert ev.max_temperature is None
