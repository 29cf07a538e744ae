"""Centrifugal shoe clutch mechanics (clutch_twin.physics.shoe_clutch, PHYSICS 2.12, 3.4)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from clutch_twin.physics.params import ParamError
from clutch_twin.physics.shoe_clutch import (DE_ENERGISING, SELF_ENERGISING, ShoeClutch,
                                              ShoeClutchParams)

RPM = math.pi / 30.0
TH1, TH2 = math.radians(58.6), math.radians(91.2)
A, B, R = 0.042, 0.024, 0.065


def by_quadrature(w: float, mu: float, s: int) -> float:
    """Torque of three Table-2 shoes from the pivot balance with the integrals done numerically."""
    p = lambda th: math.sin(th)                     # p/p_max (th_a = 90 deg)
    m_n = A * B * R * quad(lambda th: p(th) * math.sin(th), TH1, TH2)[0]
    m_f = mu * B * R * quad(lambda th: p(th) * (R - A * math.cos(th)), TH1, TH2)[0]
    excess = 0.223 * w ** 2 * 0.0437 * 0.03466 - 122.1 * 0.0444 - 9.0 * 0.05917
    if excess <= 0.0:
        return 0.0
    p_max = excess / (m_n - s * m_f)                # balance: excess - p_max*(M_n - s*M_f) = 0
    return 3 * mu * B * R ** 2 * p_max * quad(p, TH1, TH2)[0]


def test_engagement_speed_matches_the_hand_calculation() -> None:
    # springs: 122.1 N * 0.0444 m + 9 N * 0.05917 m = 5.95377 N m
    # centrifugal: 0.223 kg * 0.0437 m * 0.03466 m = 3.37767e-4 kg m^2 per (rad/s)^2
    hand = math.sqrt(5.95377 / 3.37767e-4)          # 132.77 rad/s = 1267.8 r/min
    clutch = ShoeClutch()
    assert clutch.spring_moment == pytest.approx(5.95377, rel=1e-9)
    assert clutch.engagement_speed == pytest.approx(hand, rel=1e-5)
    assert clutch.engagement_speed / RPM == pytest.approx(1267.8, abs=0.1)


def test_no_torque_until_the_centrifugal_moment_beats_the_springs() -> None:
    clutch = ShoeClutch()
    we = clutch.engagement_speed
    assert clutch.torque(0.999 * we, 0.3) == 0.0
    assert clutch.max_pressure(0.999 * we, 0.3) == 0.0
    assert clutch.torque(1.001 * we, 0.3) > 0.0


@pytest.mark.parametrize("rpm", [1300.0, 1450.0, 1600.0, 2000.0])
@pytest.mark.parametrize("mu", [0.1, 0.28, 0.45])
@pytest.mark.parametrize("direction", [SELF_ENERGISING, DE_ENERGISING])
def test_torque_equals_the_numerically_integrated_moment_balance(rpm: float, mu: float,
                                                                 direction: int) -> None:
    w = rpm * RPM
    assert ShoeClutch().torque(w, mu, direction) == pytest.approx(
        by_quadrature(w, mu, direction), rel=1e-9)


def test_torque_at_the_study_speed_is_near_the_observed_8_nm() -> None:
    # 1600 r/min spider speed, mu = 0.3: hand value 8.69 N m (PHYSICS 3.4 observes ~8 N m)
    assert ShoeClutch().torque(1600.0 * RPM, 0.3) == pytest.approx(8.69, abs=0.01)


def test_torque_grows_with_the_square_of_speed_above_engagement() -> None:
    clutch = ShoeClutch()
    we = clutch.engagement_speed
    w = np.linspace(we * 1.01, 2.5 * we, 30)
    t = np.array([clutch.torque(x, 0.3) for x in w])
    assert np.all(np.diff(t) > 0.0)
    ratio = t / (w ** 2 - we ** 2)                  # fixed mu: T = const*(w^2 - w_e^2)
    assert np.ptp(ratio) / ratio.mean() < 1e-12


def test_self_energising_direction_gives_the_larger_torque() -> None:
    clutch = ShoeClutch()
    w = 1600.0 * RPM
    for mu in (0.1, 0.3, 0.5):
        plus = clutch.torque(w, mu, SELF_ENERGISING)
        minus = clutch.torque(w, mu, DE_ENERGISING)
        assert plus > minus > 0.0
        i_nn = quad(lambda th: math.sin(th) ** 2, TH1, TH2)[0]
        i_fr = quad(lambda th: math.sin(th) * (R - A * math.cos(th)), TH1, TH2)[0]
        assert plus / minus == pytest.approx((A * i_nn + mu * i_fr) / (A * i_nn - mu * i_fr),
                                             rel=1e-9)


def test_a_self_locking_coefficient_is_refused() -> None:
    clutch = ShoeClutch()
    assert clutch.mu_lock == pytest.approx(0.7356, abs=1e-4)
    with pytest.raises(ValueError, match="self-lock"):
        clutch.torque(1600.0 * RPM, 0.8)
    assert clutch.torque(1600.0 * RPM, 0.8, DE_ENERGISING) > 0.0


@pytest.mark.parametrize("direction", [SELF_ENERGISING, DE_ENERGISING])
def test_mu_from_torque_inverts_torque(direction: int) -> None:
    clutch = ShoeClutch()
    w = 1500.0 * RPM
    for mu in (0.05, 0.3, 0.6):
        assert clutch.mu_from_torque(clutch.torque(w, mu, direction), w, direction) == \
            pytest.approx(mu, rel=1e-12)
    assert math.isnan(clutch.mu_from_torque(1.0, 0.5 * clutch.engagement_speed))


def test_pressure_law_and_normal_force_are_consistent() -> None:
    clutch = ShoeClutch()
    w, mu = 1600.0 * RPM, 0.3
    p_max = clutch.max_pressure(w, mu)
    assert clutch.pressure(math.pi / 2, p_max) == pytest.approx(p_max)
    mean = quad(lambda th: clutch.pressure(th, p_max), TH1, TH2)[0] / (TH2 - TH1)
    assert clutch.mean_pressure(p_max) == pytest.approx(mean, rel=1e-9)
    # friction force at the drum surface = mu * Fn
    assert clutch.torque(w, mu) == pytest.approx(mu * clutch.normal_force(p_max) * R, rel=1e-12)


def test_lining_arc_equals_the_37_mm_lining_length() -> None:
    assert ShoeClutch().arc * R == pytest.approx(0.037, abs=2e-4)


@pytest.mark.parametrize("field,value,match", [
    ("contact_end", 50.0, "contact_end: .* not above contact_start"),
    ("shoes", 2.5, "shoes: must be a whole number"),
    ("drum_radius", 0.0, "drum_radius: must be > 0"),
])
def test_bad_geometry_is_refused_naming_the_key(field: str, value: float, match: str) -> None:
    with pytest.raises(ParamError, match=match):
        ShoeClutch(ShoeClutchParams(**{field: value}))
