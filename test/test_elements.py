"""Friction element types: equations written once, used by the generated stepper and the slow path."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pytest

from clutch_twin.physics.driveline import BACKWARD, STUCK, Driveline
from clutch_twin.physics.elements import FRICTION_TYPES, FrictionElement
from clutch_twin.physics.elements.brake import BrakeParams, PlainBrake
from clutch_twin.physics.params import param


@dataclass
class ShoeParams:
    m_r: float = param(0.01, "N*s^2/rad^2", "centrifugal force per (rad/s)^2")
    f_spring: float = param(50.0, "N", "return spring force")
    k_w: float = param(2e-4, "1/N", "load sensitivity of mu")


class SpeedAndLoadDependent(FrictionElement):
    """Normal force from its own speed (centrifugal shoes), mu from slip and normal force."""
    type_name = "test_shoes"
    Params = ShoeParams
    input = None
    FN = "max(0.0, m_r * wa * wa - f_spring)"
    MU = "0.4 * (1.0 - k_w * fn) / (1.0 + 0.01 * abs(wr))"
    TORQUE = "0.1 * fn * mu"
    CAPACITY = "0.1 * fn * mu0"

    def constants(self) -> dict[str, Any]:
        p = self.params
        return {"m_r": p.m_r, "f_spring": p.f_spring, "k_w": p.k_w}


def _shoe_network() -> Driveline:
    return Driveline({"inertias": {"engine": {"J": 0.2, "w0": 0.0}, "drum": {"J": 1.0}},
                      "torques": {"motor": {"at": "engine", "torque": 20.0}},
                      "frictions": {"shoes": SpeedAndLoadDependent("shoes", ShoeParams(), "engine", "drum")}})


def test_generated_stepper_and_slow_path_give_the_same_torque_for_a_speed_driven_clutch():
    dl = _shoe_network()
    seen = set()
    for _ in range(2000):
        dl.step(10)
        _, taus = dl.sample()                       # generated code
        state = dl.friction_state("shoes")          # interpreted path, same expressions
        seen.add(state.mode)
        assert taus[0] == pytest.approx(state.tau, rel=1e-12, abs=1e-12)
    assert {2, BACKWARD} <= seen             # free below the spring speed, then sliding


def test_normal_force_from_the_elements_own_speed_engages_it_above_the_spring_speed():
    dl = _shoe_network()
    events = []
    while dl.t < 3.0:
        dl.step(100)
        events = [e for e in dl.events if e[1] == "shoes"]
        if len(events) >= 1:
            break
    w_engine = dl.node("engine")[1]
    # m_r * w^2 = f_spring at w = sqrt(50 / 0.01) = 70.7 rad/s: engages there, not before
    assert events and events[0][3] != 2
    assert w_engine == pytest.approx(70.71, abs=0.5)


@pytest.mark.parametrize("torque, mode", [(90.0, STUCK), (110.0, BACKWARD)])
def test_plain_brake_holds_up_to_its_input_torque_and_slides_above(torque, mode):
    brake = PlainBrake("load", BrakeParams(), "rotor")
    dl = Driveline({"inertias": {"rotor": {"J": 1.0}},
                    "torques": {"drive": {"at": "rotor", "torque": -torque}},
                    "frictions": {"load": brake}})
    dl.set_input("load", 100.0)
    dl.step(100)
    assert dl.modes()["load"] == mode


def test_constants_may_not_shadow_expression_symbols():
    class Bad(SpeedAndLoadDependent):
        def constants(self) -> dict[str, Any]:
            return {**super().constants(), "fn": 1.0}
    with pytest.raises(TypeError, match="symbol names"):
        Bad("bad", ShoeParams(), "a", "b")


def test_registry_holds_the_shipped_types_by_their_type_names():
    assert {"wet_pack", "brake", "clutch"} <= set(FRICTION_TYPES)
    assert all(cls.type_name == name for name, cls in FRICTION_TYPES.items())
