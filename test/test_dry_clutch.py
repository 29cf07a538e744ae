"""Dry-clutch physics: friction table mu_k(v, W), Almen-Laszlo/cushion clamp load, release actuator."""
from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_twin.physics.actuator import ClutchActuator, ClutchActuatorParams
from clutch_twin.physics.clamp_load import (ClampLoadCurve, ClampLoadParams, almen_laszlo_force,
                                            almen_laszlo_k1)
from clutch_twin.physics.dry_friction import (DryDiscFriction, DryDiscParams, DryFrictionTable,
                                              effective_radius, surrogate_table)
from clutch_twin.physics.friction import FrictionError
from clutch_twin.physics.params import ParamError, check_bounds

# ----------------------------------------------------------------------------- friction table

SPEEDS = [0.0, 10.0, 20.0]          # m/s
LOADS = [1000.0, 3000.0]            # N
MU = [[0.40, 0.44],                 # v = 0
      [0.34, 0.38],                 # v = 10
      [0.30, 0.36]]                 # v = 20


@pytest.fixture
def table() -> DryFrictionTable:
    return DryFrictionTable(SPEEDS, LOADS, MU)


@pytest.mark.parametrize("v, w, expected", [
    (0.0, 1000.0, 0.40),                       # grid point
    (20.0, 3000.0, 0.36),                      # grid point
    (5.0, 1000.0, 0.37),                       # halfway along speed
    (0.0, 2000.0, 0.42),                       # halfway along load
    (15.0, 2500.0, 0.5 * 0.37 + 0.5 * 0.345),   # bilinear: rows at load fraction 0.75
    (-5.0, 1000.0, 0.37),                      # sign of the speed ignored
])
def test_table_interpolates_bilinearly(table: DryFrictionTable, v: float, w: float,
                                       expected: float) -> None:
    assert table(v, w) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("v, w, expected", [
    (50.0, 3000.0, 0.36),        # beyond the fastest speed
    (20.0, 9000.0, 0.36),        # beyond the highest load
    (0.0, 0.0, 0.40),            # below the lowest load
    (30.0, 500.0, 0.30),         # corner
])
def test_table_holds_edge_values_outside(table: DryFrictionTable, v: float, w: float,
                                         expected: float) -> None:
    assert table(v, w) == pytest.approx(expected, abs=1e-12)


def test_speed_gradient_is_the_cell_slope_and_zero_outside(table: DryFrictionTable) -> None:
    assert table.gradient_v(5.0, 1000.0) == pytest.approx(-0.006)
    assert table.gradient_v(15.0, 3000.0) == pytest.approx(-0.002)
    assert table.gradient_v(25.0, 3000.0) == 0.0
    mu, dmu = table.evaluate(np.array([5.0, 15.0]), np.array([1000.0, 3000.0]))
    assert mu == pytest.approx([0.37, 0.37])
    assert dmu == pytest.approx([-0.006, -0.002])


def test_surrogate_table_is_the_bilinear_law_of_physics_2_4c() -> None:
    tab = DryFrictionTable([0.0, 10.0], [0.0, 4000.0], surrogate_table(0.4, -0.003, 1e-5,
                                                                       [0.0, 10.0], [0.0, 4000.0]))
    for v, w in [(3.0, 1234.0), (7.5, 3999.0)]:
        assert tab(v, w) == pytest.approx(0.4 - 0.003 * v + 1e-5 * w)


@pytest.mark.parametrize("speeds, loads, mu, match", [
    ([0.0, 0.0], [1.0], [[0.3], [0.3]], "increase strictly"),
    ([-1.0], [1.0], [[0.3]], "start >= 0"),
    ([0.0, 1.0], [1.0], [[0.3]], "2 rows"),
    ([0.0], [1.0, 2.0], [[0.3]], "of 2 values"),
    ([0.0], [1.0], [[-0.1]], ">= 0"),
])
def test_bad_tables_are_rejected(speeds, loads, mu, match: str) -> None:
    with pytest.raises(FrictionError, match=match):
        DryFrictionTable(speeds, loads, mu)


def test_effective_radius_of_the_mid_size_disc() -> None:
    # (2/3)(0.110^3 - 0.075^3)/(0.110^2 - 0.075^2) = (2/3)(9.09125e-4/6.475e-3) = 0.093604 m
    assert effective_radius(0.110, 0.075) == pytest.approx(0.0936036, rel=1e-6)
    with pytest.raises(FrictionError, match="r_outer > r_inner"):
        effective_radius(0.07, 0.075)


def test_disc_torque_uses_two_faces_and_sign_of_slip() -> None:
    p = DryDiscParams(mu_speeds=[0.0], mu_loads=[0.0], mu_table=[[0.4]], mu_static=0.5)
    law = DryDiscFriction(p)
    r = p.r_eff
    assert law.sliding_torque(100.0, 3000.0) == pytest.approx(2 * 0.4 * 3000.0 * r)
    assert law.sliding_torque(-100.0, 3000.0) == pytest.approx(-2 * 0.4 * 3000.0 * r)
    assert law.sliding_torque(0.0, 3000.0) == 0.0
    assert law.static_capacity(3000.0) == pytest.approx(2 * 0.5 * 3000.0 * r)
    assert p.cgeo == pytest.approx(2 * r)


def test_disc_law_reads_the_table_at_the_sliding_speed_of_r_eff() -> None:
    p = DryDiscParams()
    law = DryDiscFriction(p)
    law.clamp_load = 2500.0
    w_rel = 120.0                                   # rad/s
    assert law.mu(w_rel) == pytest.approx(p.table()(w_rel * p.r_eff, 2500.0))
    assert law.mu(-w_rel) == law.mu(w_rel)
    assert law.mu(0.0) == p.mu_static == law.mu0        # sticking coefficient (capacity)


def test_flat_table_is_split_row_major_and_checked() -> None:
    p = DryDiscParams(mu_speeds=[0.0, 10.0], mu_loads=[1000.0, 3000.0], mu_table=[0.4, 0.44, 0.34, 0.38])
    assert p.table()(10.0, 3000.0) == pytest.approx(0.38)
    with pytest.raises(ParamError, match="mu_table: friction table mu_table has 3 values, need 2 speeds x 2"):
        check_bounds(DryDiscParams(mu_speeds=[0.0, 10.0], mu_loads=[1000.0, 3000.0],
                                   mu_table=[0.4, 0.44, 0.34]))


def test_disc_params_reject_inverted_radii() -> None:
    with pytest.raises(ParamError, match="r_outer"):
        check_bounds(DryDiscParams(r_outer=0.07))


# ----------------------------------------------------------------------------- clamp load

def test_k1_against_hand_calculation() -> None:
    # a = 0.215/0.165 = 1.303030; ((a-1)/a)^2 = 0.0540833; (a+1)/(a-1) - 2/ln a = 7.6 - 7.555936
    # = 0.0440640; K1 = 0.0540833/0.0440640/pi = 0.390687
    assert almen_laszlo_k1(0.215, 0.165) == pytest.approx(0.390687, rel=1e-5)


@pytest.mark.parametrize("d, expected", [
    # C = 4E/(1-nu^2) * t^4/(K1 Do^2) = 4*2.06e11/0.91 * (2.8e-3)^4/(0.390687*0.215^2) = 3081.85 N
    # F = C*(d/t)*((h/t - d/t)(h/t - d/(2t)) + 1), h/t = 1.285714
    (1.8e-3, 3209.33),      # d/t = 0.642857: 0.642857*(0.642857*0.964286 + 1) = 1.041363
    (3.6e-3, 3962.38),      # d = h: bracket = 1, F = C*1.285714
    (0.0, 0.0),
])
def test_almen_laszlo_force_against_hand_calculation(d: float, expected: float) -> None:
    f = almen_laszlo_force(d, youngs_modulus=2.06e11, poisson=0.3, d_outer=0.215, d_inner=0.165,
                           thickness=2.8e-3, cone_height=3.6e-3)
    assert float(f) == pytest.approx(expected, rel=1e-5)


def test_series_curve_carries_the_same_force_through_diaphragm_and_cushion() -> None:
    p = ClampLoadParams()
    curve = ClampLoadCurve(p)
    for u in np.linspace(0.2e-3, p.u_engaged, 7):
        w = curve.load_of_deflection(u)
        d, dc = curve.split(u)
        assert d + dc == pytest.approx(u)
        assert float(p.diaphragm(d)) == pytest.approx(w, rel=2e-3)
        assert float(p.cushion(np.array(dc))) == pytest.approx(w, rel=2e-3)


def test_series_curve_at_flat_diaphragm_against_hand_calculation() -> None:
    # at d = h the diaphragm carries 3962.38 N (above); the cushion is bottomed
    # (3000 N at 0.8 mm) and adds (3962.38 - 3000)/5e7 = 0.019248 mm: u = 3.6 + 0.8 + 0.019248 mm
    curve = ClampLoadCurve(ClampLoadParams())
    assert curve.load_of_deflection(4.419248e-3) == pytest.approx(3962.38, rel=1e-4)


def test_bearing_travel_kinematics_and_inverse() -> None:
    p = ClampLoadParams()
    curve = ClampLoadCurve(p)
    assert curve.load(0.0) == pytest.approx(curve.w_max)
    assert curve.load(p.kiss_travel) == 0.0
    assert curve.load(p.release_travel) == 0.0
    loads = [curve.load(x) for x in np.linspace(0.0, p.kiss_travel, 50)]
    assert all(b < a for a, b in zip(loads, loads[1:]))             # releasing lowers the load
    for w in (70.0, 1500.0, 3900.0):
        assert curve.load(curve.travel_for_load(w)) == pytest.approx(w, rel=1e-3)


@pytest.mark.parametrize("change, key", [
    ({"cone_height": 4.2e-3}, "cone_height"),         # h/t = 1.5 > sqrt 2
    ({"d_inner": 0.22}, "d_outer"),
    ({"release_travel": 0.01}, "release_travel"),
])
def test_clamp_params_reject_unusable_designs(change: dict, key: str) -> None:
    with pytest.raises(ParamError, match=key):
        check_bounds(ClampLoadParams(**change))


# ----------------------------------------------------------------------------- actuator

def test_actuator_travel_follows_a_first_order_lag() -> None:
    clamp = ClampLoadCurve(ClampLoadParams())
    act = ClutchActuator(ClutchActuatorParams(time_constant=0.05, command_map="travel"), clamp)
    x0 = act.travel
    assert x0 == pytest.approx(clamp.params.release_travel)
    dt = 1e-3
    for _ in range(50):                      # one time constant
        act.step(dt, 1.0)
    # exact discrete lag: x = x0 * exp(-t/tau) towards target 0
    assert act.travel == pytest.approx(x0 * math.exp(-1.0), rel=1e-9)
    for _ in range(2000):
        act.step(dt)
    assert act.load == pytest.approx(clamp.w_max, rel=1e-6)


def test_load_map_commands_a_fraction_of_full_clamp_load() -> None:
    clamp = ClampLoadCurve(ClampLoadParams())
    act = ClutchActuator(ClutchActuatorParams(time_constant=0.0), clamp)
    assert act.load == 0.0
    assert act.step(1e-3, 0.5) == pytest.approx(0.5 * clamp.w_max, rel=1e-3)
    assert act.step(1e-3, 70.0 / clamp.w_max) == pytest.approx(70.0, rel=1e-2)
    assert act.step(1e-3, 0.0) == 0.0
    assert act.travel == pytest.approx(clamp.params.release_travel)


def test_actuator_clips_and_counts_bad_commands_and_releases_on_estop() -> None:
    act = ClutchActuator(ClutchActuatorParams(time_constant=0.0), ClampLoadParams())
    act.step(1e-3, 1.7)
    assert act.command == 1.0 and act.rejected == 1
    act.step(1e-3, float("nan"))
    assert act.command == 0.0 and act.rejected == 2
    act.step(1e-3, 1.0)
    act.estop()
    assert act.step(1e-3, 1.0) == 0.0
    act.reset()
    assert act.step(1e-3) > 0.0


@pytest.mark.parametrize("tab", [
    DryFrictionTable([0.0, 2.5, 5.0, 10.0], [0.0, 1000.0, 4000.0],
                     [[0.45, 0.46, 0.49], [0.44, 0.45, 0.48], [0.43, 0.44, 0.47], [0.41, 0.42, 0.45]]),
    DryFrictionTable([0.0, 10.0], [1000.0], [[0.5], [0.4]]),          # one load: no grid
])
def test_the_slip_closure_of_the_driveline_equals_the_table_exactly(tab: DryFrictionTable) -> None:
    """The hot-path closure (load-axis interpolation kept per clamp load) gives the table's
    values bit for bit, inside, on the nodes and clamped outside, whatever the load order."""
    r_eff = 0.0936
    mu = tab.of_slip(r_eff)
    rng = np.random.default_rng(3)
    slips = np.concatenate([rng.uniform(-150.0, 150.0, 300), [0.0, 2.5 / r_eff, -10.0 / r_eff, 1e4]])
    loads = np.concatenate([rng.uniform(-10.0, 5000.0, 40), [0.0, 1000.0, 4000.0, 6000.0]])
    for w in np.concatenate([loads, loads[::-1]]):
        for wr in slips:
            assert mu(float(wr), float(w)) == tab(abs(float(wr)) * r_eff, float(w))


def test_the_clamp_load_of_a_travel_is_the_curve_at_its_deflection_exactly() -> None:
    curve = ClampLoadCurve(ClampLoadParams())
    p = curve.params
    for x in np.linspace(-0.001, p.release_travel * 1.2, 997):
        assert curve.load(float(x)) == curve.load_of_deflection(curve.deflection(float(x)))
