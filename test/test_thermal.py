"""Lumped plate temperatures of one pack (clutch_twin.physics.thermal)."""
from __future__ import annotations

import math

import pytest

from clutch_twin.physics.params import ParamError
from clutch_twin.physics.thermal import PlateThermal, ThermalParams

FACE = 5.446e-3          # one friction face of the separation-study pack [m^2] (PHYSICS 2.3)
AREA = 12 * FACE         # its total friction area, z = 12 faces


def engagement_power(t: float) -> float:
    """A parabolic friction-power pulse of an engagement: 0 -> 40 kW -> 0 over 0.8 s."""
    return 40.0e3 * 4.0 * (t / 0.8) * (1.0 - t / 0.8) if 0.0 <= t <= 0.8 else 0.0


def test_heat_split_by_effusivity_is_088_with_the_study_materials() -> None:
    th = PlateThermal(ThermalParams(), AREA)
    e_g = math.sqrt(50.0 * 7850.0 * 450.0)
    e_m = math.sqrt(0.9 * 2500.0 * 1500.0)
    assert e_g == pytest.approx(1.33e4, rel=0.01)
    assert e_m == pytest.approx(1.84e3, rel=0.01)
    assert th.gamma == pytest.approx(e_g / (e_g + e_m), rel=1e-12)
    assert th.gamma == pytest.approx(0.88, abs=0.005)


def test_without_cooling_each_plate_set_stores_its_share_of_the_work() -> None:
    th = PlateThermal(ThermalParams(oil_heat_transfer=0.0), AREA)
    for i in range(1000):
        th.step(1e-3, engagement_power(i * 1e-3))
    work = th.heat_in
    assert th.steel_capacity * (th.steel_temperature - 20.0) == pytest.approx(th.gamma * work, rel=1e-9)
    assert th.friction_capacity * (th.friction_temperature - 20.0) == pytest.approx(
        (1.0 - th.gamma) * work, rel=1e-9)
    assert th.heat_to_oil == 0.0


@pytest.mark.parametrize("dt", [1e-4, 1e-3])
@pytest.mark.parametrize("conductance", [0.0, 60.0, 1.0e6])
@pytest.mark.parametrize("initial", [20.0, 80.0])
def test_friction_work_equals_stored_heat_plus_heat_to_oil(dt: float, conductance: float,
                                                           initial: float) -> None:
    th = PlateThermal(ThermalParams(contact_conductance=conductance, oil_temperature=40.0,
                                    initial_temperature=initial), AREA)
    n = int(round(2.0 / dt))
    for i in range(n):
        th.step(dt, engagement_power(i * dt))
        if i % 997 == 0:
            assert th.heat_in == pytest.approx(th.heat_stored + th.heat_to_oil,
                                               rel=1e-9, abs=1e-9 * max(1.0, abs(th.heat_stored)))
    assert th.heat_in == pytest.approx(0.5 * 40.0e3 * 0.8 * 4.0 / 6.0 * 2.0, rel=1e-3)
    assert th.heat_in == pytest.approx(th.heat_stored + th.heat_to_oil, rel=1e-9)


@pytest.mark.parametrize("power", [500.0, 2000.0])
def test_steady_temperature_is_oil_plus_power_over_h_a(power: float) -> None:
    p = ThermalParams(oil_temperature=40.0)
    th = PlateThermal(p, AREA)
    for _ in range(2000):                      # 2000 s, ~80 time constants; backward Euler
        th.step(1.0, power)
    ha_steel = p.oil_heat_transfer * p.steel_plates * p.steel_cooled_area
    ha_fric = p.oil_heat_transfer * p.friction_plates * p.friction_cooled_area
    assert th.steel_temperature == pytest.approx(40.0 + th.gamma * power / ha_steel, rel=1e-9)
    assert th.friction_temperature == pytest.approx(40.0 + (1.0 - th.gamma) * power / ha_fric,
                                                    rel=1e-9)
    assert (th.steel_temperature, th.friction_temperature) == pytest.approx(
        th.steady_temperatures(power), rel=1e-9)


def test_steady_state_with_plate_to_plate_conductance_matches_the_solution() -> None:
    p = ThermalParams(contact_conductance=80.0)
    th = PlateThermal(p, AREA)
    for _ in range(3000):
        th.step(1.0, 1000.0)
    t_g, t_m = th.steady_temperatures(1000.0)
    assert (th.steel_temperature, th.friction_temperature) == pytest.approx((t_g, t_m), rel=1e-9)
    # all the power leaves through the oil
    ha_g = p.oil_heat_transfer * p.steel_plates * p.steel_cooled_area
    ha_m = p.oil_heat_transfer * p.friction_plates * p.friction_cooled_area
    assert ha_g * (t_g - 20.0) + ha_m * (t_m - 20.0) == pytest.approx(1000.0, rel=1e-12)


def test_plates_cool_to_the_oil_temperature_with_the_convective_time_constant() -> None:
    p = ThermalParams(oil_temperature=40.0, initial_temperature=150.0)
    th = PlateThermal(p, AREA)
    tau = th.steel_capacity / (p.oil_heat_transfer * p.steel_plates * p.steel_cooled_area)
    assert 15.0 < tau < 40.0
    temps = []
    dt = 0.01
    for _ in range(int(round(tau / dt))):
        temps.append(th.step(dt, 0.0))
    assert (th.steel_temperature - 40.0) / 110.0 == pytest.approx(math.exp(-1.0), rel=1e-3)
    assert all(b < a for a, b in zip(temps, temps[1:]))
    for _ in range(1500):
        th.step(1.0, 0.0)
    assert th.steel_temperature == pytest.approx(40.0, abs=1e-9)
    assert th.friction_temperature == pytest.approx(40.0, abs=1e-9)
    assert th.heat_stored == pytest.approx(-(th.steel_capacity + th.friction_capacity) * 110.0,
                                           rel=1e-9)
    assert th.heat_to_oil == pytest.approx(-th.heat_stored, rel=1e-9)


def test_time_steps_1ms_and_01ms_agree() -> None:
    results = []
    for dt in (1e-3, 1e-4):
        th = PlateThermal(ThermalParams(contact_conductance=60.0), AREA)
        for i in range(int(round(1.0 / dt))):
            th.step(dt, engagement_power(i * dt))
        results.append((th.steel_temperature, th.friction_temperature))
    assert results[0] == pytest.approx(results[1], rel=1e-4)


def test_heat_flux_and_specific_work_use_the_total_friction_area() -> None:
    th = PlateThermal(ThermalParams(), AREA)
    th.step(0.5, 12.0e3)
    assert th.heat_flux == pytest.approx(12.0e3 / (12 * FACE))
    assert th.specific_work == pytest.approx(6.0e3 / (12 * FACE))


def test_rounding_noise_below_zero_power_counts_as_zero() -> None:
    th = PlateThermal(ThermalParams(), AREA)
    th.step(1e-3, -1e-12)
    assert th.heat_in == 0.0 and th.steel_temperature == 20.0


def test_default_cooled_areas_come_from_the_study_plates() -> None:
    p = ThermalParams()
    assert p.steel_cooled_area == pytest.approx(2 * math.pi / 4 * (0.1328 ** 2 - 0.0984 ** 2))
    assert p.friction_cooled_area == pytest.approx(2 * FACE, rel=1e-3)


@pytest.mark.parametrize("power", [-1.0, -1e-3, float("nan"), float("inf")])
def test_negative_or_non_finite_power_is_rejected(power: float) -> None:
    th = PlateThermal(ThermalParams(), AREA)
    with pytest.raises(ValueError, match="friction_power must be a finite power >= 0"):
        th.step(1e-3, power)


@pytest.mark.parametrize("area", [0.0, -1.0, float("nan")])
def test_friction_area_must_be_positive(area: float) -> None:
    with pytest.raises(ParamError, match="friction_area: must be a finite area > 0"):
        PlateThermal(ThermalParams(), area)


def test_fractional_plate_count_is_rejected() -> None:
    with pytest.raises(ParamError, match="steel_plates: must be a whole number"):
        PlateThermal(ThermalParams(steel_plates=6.5), AREA)
