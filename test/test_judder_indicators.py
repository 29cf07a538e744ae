"""Judder indicators against hand-computed cases (clutch_twin.analysis.judder_indicators)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_twin.analysis import judder_indicators as J


def synthetic_cycle(dt: float = 1e-3):
    """Synthetic torque trace: 0.2 s contact ramp to a 4 N*m jump, 2.2 N*m plateau, lock at 3 s.

    Vx rises from 8 to 10 m/s over the first second, then falls linearly to 0 at 3 s.
    """
    t = np.arange(0.0, 3.5, dt)
    torque = np.where(t < 0.2, 20.0 * t, 2.2)
    torque = np.where((t >= 0.2) & (t < 0.3), 4.0, torque)
    torque = np.where(t > 3.0, 1.0, torque)         # locked: transmitted load torque
    vx = np.where(t < 1.0, 8.0 + 2.0 * t, np.clip(10.0 * (3.0 - t) / 2.0, 0.0, None))
    return t, torque, vx


def test_ts_td_on_a_synthetic_torque_trace() -> None:
    t, torque, vx = synthetic_cycle()
    r = J.ts_td(t, torque, vx)
    # Vx reaches 9.5 m/s at t = 0.75 s; Td window 0.75 .. 1.75 s lies on the 2.2 N*m plateau
    assert r.td_start == pytest.approx(0.75, abs=1e-3)
    assert r.td == pytest.approx(2.2, rel=1e-12)
    assert r.ts == pytest.approx(4.0) and 0.2 <= r.ts_time < 0.3
    assert r.ratio == pytest.approx(4.0 / 2.2)
    assert J.judder_class(r.ratio) == "judder"
    assert r.lock_time == pytest.approx(3.0, abs=2e-3)
    assert not r.adapted


def test_ts_ignores_torque_after_full_engagement() -> None:
    t, torque, vx = synthetic_cycle()
    torque = np.where(t > 3.2, 9.0, torque)          # a spike after lock-up is not Ts
    assert J.ts_td(t, torque, vx).ts == pytest.approx(4.0)


def test_td_window_starts_at_the_largest_vx_when_9_5_is_never_reached() -> None:
    t, torque, vx = synthetic_cycle()
    r = J.ts_td(t, torque, 0.5 * vx)                 # peaks at 5 m/s at t = 1 s
    assert r.adapted and r.td_start == pytest.approx(1.0, abs=1e-3)
    assert r.td_velocity == pytest.approx(5.0, abs=1e-2)


@pytest.mark.parametrize("ratio,cls", [(1.0, "acceptable"), (1.2749, "acceptable"),
                                       (1.275, "judder"), (2.0, "judder"),
                                       (math.nan, "undefined")])
def test_judder_class_against_1_275(ratio: float, cls: str) -> None:
    assert J.judder_class(ratio) == cls


def test_friction_slope_on_a_synthetic_mu_vx_line() -> None:
    vx = np.linspace(0.0, 8.0, 801)
    mu = np.where(vx <= 1.0, 0.35 - 0.05 * vx, 0.30)  # line at low Vx, flat above
    slope, intercept, n = J.friction_slope(vx, mu, v_max=1.0)
    assert slope == pytest.approx(-0.05, rel=1e-9)
    assert intercept == pytest.approx(0.35, rel=1e-9)
    assert n == 100                                    # 0 < Vx <= 1 m/s
    assert math.isnan(J.friction_slope(vx[:2], mu[:2])[0])


@pytest.mark.parametrize("slope,unstable", [(-0.05, True), (-0.01, False), (0.02, False)])
def test_negative_damping_criterion(slope: float, unstable: bool) -> None:
    # C = 0.1 N*m*s/rad at r = 0.065 m -> 23.67 N*s/m; Fn = 1000 N -> critical -0.02367 s/m
    c_lin = 0.1 / 0.065 ** 2
    crit, bad = J.negative_damping(slope, c_lin, 1000.0)
    assert crit == pytest.approx(-0.023669, rel=1e-4)
    assert bad is unstable


def test_pressure_undulation_blows_up_as_vx_approaches_vc() -> None:
    e_r, delta, lam, c_d, mu, p = 1.0e10, 100e-9, 16e-3, 6.7e-7, 0.3, 1.6e5
    vc = J.critical_velocity(mu, e_r, lam, c_d)
    assert vc == pytest.approx(4 * math.pi / (6.7e-7 * 0.3 * 1.0e10 * 16e-3))
    iso = math.pi * e_r * delta / (lam * p)
    # hand values: Vx = 0 -> iso; Vx = Vc/2 -> 2*iso; Vx = 0.99*Vc -> 100*iso
    vx = np.array([0.0, 0.5, 0.9, 0.99, 0.999]) * vc
    r = J.pressure_undulation(vx, np.full(5, p), np.full(5, mu), e_r, delta, lam, c_d)
    np.testing.assert_allclose(r, iso / (1.0 - np.array([0.0, 0.5, 0.9, 0.99, 0.999])),
                               rtol=1e-9)
    assert np.all(np.diff(r) > 0) and r[-1] > 500 * r[0]
    beyond = J.pressure_undulation(np.array([2.0 * vc]), np.array([p]), np.array([mu]),
                                   e_r, delta, lam, c_d)
    assert beyond[0] == pytest.approx(-iso)
    assert np.isnan(J.pressure_undulation(np.array([0.0]), np.array([0.0]), np.array([mu]),
                                          e_r, delta, lam, c_d)[0])


def test_max_with_time_ignores_nan() -> None:
    t = np.arange(5.0)
    assert J.max_with_time(t, np.array([np.nan, 1.0, -7.0, 2.0, np.nan])) == (7.0, 2.0)
    assert all(math.isnan(v) for v in J.max_with_time(t, np.full(5, np.nan)))


def test_temperature_rise_under_a_constant_flux_is_the_closed_form() -> None:
    k, alpha, q, dt = 8.5, 2.83e-5, 2.0e5, 1e-3
    rise = J.surface_temperature_rise(np.full(2000, q), dt, k, alpha)
    tk = dt * np.arange(1, 2001)
    np.testing.assert_allclose(rise, 2 * q / k * np.sqrt(alpha * tk / math.pi), rtol=1e-9)


def test_temperature_rise_under_a_ramped_flux_matches_duhamel_in_closed_form() -> None:
    # q = c*t: dT = sqrt(alpha/pi)/K * c * (4/3) * t**1.5
    k, alpha, c, dt = 60.2, 1.59e-5, 1.0e6, 1e-4
    n = 20000
    q = c * (np.arange(n) + 0.5) * dt                # midpoint of each hold interval
    rise = J.surface_temperature_rise(q, dt, k, alpha)
    t_end = n * dt
    exact = math.sqrt(alpha / math.pi) / k * c * 4.0 / 3.0 * t_end ** 1.5
    assert rise[-1] == pytest.approx(exact, rel=1e-3)


def test_temperature_decays_after_the_flux_stops() -> None:
    q = np.concatenate((np.full(1000, 1e5), np.zeros(3000)))
    rise = J.surface_temperature_rise(q, 1e-3, 8.5, 2.83e-5)
    assert rise.argmax() == 999 and rise[-1] < 0.3 * rise[999]


def test_spectrum_finds_a_judder_tone() -> None:
    fs = 5120.0
    t = np.arange(0.0, 4.0, 1.0 / fs)
    x = 3.0 * np.sin(2 * math.pi * 143.0 * t) + 0.1 * np.random.default_rng(1).normal(size=len(t))
    f, a = J.spectrum(x, fs)
    assert f[np.argmax(a)] == pytest.approx(143.0, abs=2.0)


def test_defect_lines_of_the_study_frequencies() -> None:
    lines = J.defect_lines(67.0, 27.0, m_max=2, n_max=1)
    assert [d.f for d in lines] == [27.0 + 67.0, 27.0 + 134.0]
    lines = J.defect_lines(20.0, 67.0, m_max=2, n_max=1)
    assert [(d.f, d.label) for d in lines] == [(27.0, "-2fd+1ffl"), (47.0, "-1fd+1ffl"),
                                               (87.0, "+1fd+1ffl"), (107.0, "+2fd+1ffl")]


def test_segment_cycles_merges_short_gaps_and_drops_blips() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    tq = np.zeros_like(t)
    tq[(t > 1) & (t < 4)] = 5.0
    tq[(t > 4.2) & (t < 5)] = 5.0                    # 0.2 s dip: same cycle
    tq[(t > 8) & (t < 8.1)] = 5.0                    # blip: dropped
    tq[(t > 12) & (t < 15)] = 5.0
    cycles = J.segment_cycles(t, tq)
    assert [(round(t[a], 2), round(t[b - 1], 2)) for a, b in cycles] == [(1.01, 4.99),
                                                                         (12.01, 14.99)]


def test_moving_source_at_low_speed_on_a_large_source_is_the_1d_solution() -> None:
    k, alpha, q, t = 60.2, 1.59e-5, 1.0e5, 0.5
    rise = J.moving_source_temperature(1e-4, q, t, 0.2, 0.2, k, alpha, order=48)
    assert rise == pytest.approx(2 * q / k * math.sqrt(alpha * t / math.pi), rel=1e-3)


def test_moving_source_at_high_peclet_number_heats_the_trailing_edge_for_the_contact_time() -> None:
    # Vx = 9 m/s over a 37 mm lining: each drum point is under the source for l/V = 4.1 ms,
    # so the trailing edge sees the 1-D rise of that contact time; the leading edge stays cold
    k, alpha, q, v, l = 60.2, 1.59e-5, 1.0e5, 9.0, 0.037
    trailing = J.moving_source_temperature(v, q, 1.0, l, 0.022, k, alpha, x=-l / 2, order=48)
    assert trailing == pytest.approx(2 * q / k * math.sqrt(alpha * (l / v) / math.pi), rel=0.01)
    leading = J.moving_source_temperature(v, q, 1.0, l, 0.022, k, alpha, x=l / 2, order=48)
    assert leading < 0.01 * trailing
    assert J.moving_source_temperature(v, q, 1.0, l, 0.022, k, alpha, fraction=0.25,
                                       x=-l / 2, order=48) == pytest.approx(0.25 * trailing)
