"""Dry disc and road-load elements in the driveline (type: dry_disc, type: road_load)."""
from __future__ import annotations

import pytest

from clutch_twin.physics.driveline import Driveline
from clutch_twin.physics.dry_friction import DryDiscParams, surrogate_table
from clutch_twin.physics.elements import FRICTION_TYPES
from clutch_twin.physics.elements.dry_disc import DryDisc
from clutch_twin.physics.elements.road_load import RoadLoad, RoadLoadParams

MU_K, MU_S = 0.4, 0.5


def flat_disc(**kw) -> DryDiscParams:
    return DryDiscParams(mu_speeds=[0.0], mu_loads=[0.0], mu_table=[[MU_K]], mu_static=MU_S, **kw)


def two_inertias(params: DryDiscParams, j1: float, j2: float, w10: float, load: float,
                 torque: float = 0.0) -> Driveline:
    disc = DryDisc("c1", params, "flywheel", "disc")
    dl = Driveline({"inertias": {"flywheel": {"J": j1, "w0": w10}, "disc": {"J": j2}},
                    "torques": {"engine": {"at": "flywheel", "torque": torque}},
                    "frictions": {"c1": disc}}, dt=1e-4)
    dl.set_input("c1", load)
    return dl


def test_types_are_registered() -> None:
    assert FRICTION_TYPES["dry_disc"] is DryDisc and FRICTION_TYPES["road_load"] is RoadLoad


def test_element_mu_is_the_table_at_the_sliding_speed_and_load() -> None:
    p = DryDiscParams(mu_speeds=[0.0, 10.0], mu_loads=[1000.0, 3000.0],
                      mu_table=[[0.40, 0.44], [0.34, 0.38]], mu_static=0.5)
    el = DryDisc("c1", p, "a", "b")
    wr = 5.0 / p.r_eff                                 # 5 m/s at r_eff
    assert el.slow.mu(wr, 2000.0) == pytest.approx(0.5 * 0.42 + 0.5 * 0.36)
    assert el.slow.mu(-wr, 2000.0) == pytest.approx(0.39)
    assert el.sliding_torque(2000.0, wr) == pytest.approx(2 * p.r_eff * 2000.0 * 0.39)
    assert el.capacity(2000.0) == pytest.approx(2 * p.r_eff * 2000.0 * 0.5)
    assert el.slow.mu(100.0 / p.r_eff, 9000.0) == pytest.approx(0.38)     # clamped at the edges


def test_lock_up_matches_the_analytic_two_inertia_case() -> None:
    # constant T = n*mu*W*r_eff decelerates J1 and accelerates J2 until the speeds meet:
    # t* = w10 / (T*(1/J1 + 1/J2)), common speed J1*w10/(J1 + J2) (momentum)
    p = flat_disc()
    j1, j2, w10, load = 0.2, 0.06, 200.0, 2000.0
    torque = 2 * MU_K * load * p.r_eff
    t_star = w10 / (torque * (1 / j1 + 1 / j2))
    dl = two_inertias(p, j1, j2, w10, load)
    dl.advance_to(0.5 * t_star)
    fs = dl.friction_state("c1")
    assert abs(fs.tau) == pytest.approx(torque, rel=1e-9)
    assert dl.node("disc")[1] == pytest.approx(torque * dl.t / j2, rel=1e-9)
    assert dl.node("flywheel")[1] == pytest.approx(w10 - torque * dl.t / j1, rel=1e-9)
    dl.advance_to(t_star * 1.5)
    locks = [t for t, name, _, new in dl.events if name == "c1" and new == 0]
    assert locks and locks[0] == pytest.approx(t_star, abs=1e-6)
    w_common = j1 * w10 / (j1 + j2)
    assert dl.node("flywheel")[1] == pytest.approx(w_common, rel=1e-9)
    assert dl.node("disc")[1] == pytest.approx(w_common, rel=1e-9)


@pytest.mark.parametrize("engine_torque, stays_locked", [(0.9, True), (1.1, False)])
def test_static_capacity_uses_mu_static(engine_torque: float, stays_locked: bool) -> None:
    # locked pair accelerated by the engine: the disc needs T_req = J2/(J1+J2)*T_e, the capacity
    # is n*mu_s*W*r_eff; engine_torque is given as a fraction of the torque that just breaks away
    p = flat_disc()
    j1, j2, load = 0.2, 0.06, 500.0
    capacity = 2 * MU_S * load * p.r_eff
    t_break = capacity * (j1 + j2) / j2
    dl = two_inertias(p, j1, j2, 0.0, load, torque=0.0)
    dl.advance_to(0.01)
    assert dl.modes()["c1"] == 0                       # both at rest: stuck
    dl.set_input("engine", engine_torque * t_break)
    dl.advance_to(0.05)
    assert (dl.modes()["c1"] == 0) is stays_locked


def test_released_disc_is_free() -> None:
    dl = two_inertias(flat_disc(), 0.2, 0.06, 100.0, 0.0)
    dl.advance_to(0.05)
    assert dl.modes()["c1"] == 2 and dl.node("flywheel")[1] == pytest.approx(100.0)


def test_road_load_torque_and_holding() -> None:
    p = RoadLoadParams(vehicle_mass=1500.0, rolling_coefficient=0.01, wheel_radius=0.3, total_ratio=10.0)
    assert p.torque == pytest.approx(1500 * 9.81 * 0.01 * 0.3 / 10)
    road = RoadLoad("road", p, "shaft")
    dl = Driveline({"inertias": {"shaft": {"J": 0.5, "w0": 1.0}},
                    "torques": {"push": {"at": "shaft", "torque": 0.0}},
                    "frictions": {"road": road}}, dt=1e-4)
    dl.advance_to(0.2)
    # decelerates at T_r / J, then holds at standstill
    t_stop = 1.0 * 0.5 / p.torque
    assert t_stop < 0.2
    assert dl.node("shaft")[1] == 0.0 and dl.modes()["road"] == 0
    dl.set_input("push", 0.9 * p.torque)
    dl.advance_to(0.3)
    assert dl.node("shaft")[1] == 0.0
