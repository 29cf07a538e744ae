"""The centrifugal shoe clutch as a driveline element (``type: shoe_clutch``)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_twin.bench.network import parse_network
from clutch_twin.config import ConfigError
from clutch_twin.physics.drivetrain import Drivetrain, PlantParams
from clutch_twin.physics.elements import FRICTION_TYPES
from clutch_twin.physics.linings import load_linings
from clutch_twin.physics.shoe_clutch import DE_ENERGISING, SELF_ENERGISING, ShoeClutch

RPM = math.pi / 30.0
W = 1600.0 * RPM


def flat(d: dict, pre: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flat(v, pre + k + "."))
        else:
            out[pre + k] = v
    return out


def rig(spider_w0: float, drum_w0: float, *, lining: int = 7, d: float = 0.05,
        j_spider: float = 50.0, j_load: float = 500.0, load: bool = False, **clutch) -> Drivetrain:
    net = {
        "spider": {"type": "inertia", "J": j_spider, "w0": spider_w0},
        "drum": {"type": "inertia", "J": 0.004, "w0": drum_w0},
        "load": {"type": "inertia", "J": j_load, "w0": drum_w0, "torque": "shaft"},
        "clutch": {"type": "shoe_clutch", "a": "spider", "b": "drum", "lining": lining, **clutch},
        "shaft": {"type": "spring", "a": "drum", "b": "load", "c": 3230.0, "d": d},
    }
    if load:
        net["dyno"] = {"type": "torque", "at": "load", "input": "load_torque"}
    return Drivetrain(PlantParams(), parse_network(flat(net), file="rig.yaml"), 1e-3)


def run(dt: Drivetrain, seconds: float, load_torque: float | None = None) -> np.ndarray:
    rows = []
    for _ in range(int(round(seconds / 1e-3))):
        inputs = None
        if load_torque is not None:
            inputs = {"load_torque": -load_torque * math.tanh(dt.speed("load"))}
        dt.step(0.0, 0.0, {}, inputs=inputs)
        tr = dt.truth()
        rows.append([tr.t, *tr.velocity, *tr.effort])
    return np.array(rows)          # t, w(spider, drum, load, clutch), effort(same order)


def test_the_type_is_registered() -> None:
    assert "shoe_clutch" in FRICTION_TYPES
    assert FRICTION_TYPES["shoe_clutch"].input is None


def test_below_the_engagement_speed_the_clutch_is_free() -> None:
    w = 0.98 * ShoeClutch().engagement_speed
    r = run(rig(w, 0.0), 0.05)
    assert np.all(r[:, 8] == 0.0) and np.all(r[:, 2] == 0.0)     # no torque, drum at rest


@pytest.mark.parametrize("lining", [2, 7, 17])
def test_sliding_torque_is_the_shoe_balance_with_the_lining_law(lining: int) -> None:
    r = run(rig(W, 0.0, lining=lining), 0.002)
    law = load_linings()[lining].friction_law()
    slip = r[0, 4]
    expected = ShoeClutch().torque(r[0, 1], law.mu(slip), SELF_ENERGISING)
    assert r[0, 8] == pytest.approx(expected, rel=2e-3)


def test_lining_is_selected_by_its_key_and_checked(tmp_path) -> None:
    net = {"s": {"type": "inertia", "J": 1.0}, "d": {"type": "inertia", "J": 1.0},
           "c": {"type": "shoe_clutch", "a": "s", "b": "d", "lining": 19}}
    with pytest.raises(ConfigError, match=r"clutch_plant\.(network\.)?c\.lining: .*linings\.19: no such lining"):
        parse_network(flat(net), file="rig.yaml")


def test_overrunning_drum_sees_the_smaller_de_energising_torque() -> None:
    fwd = run(rig(W, W - 20.0), 0.001)[0]
    back = run(rig(W - 20.0, W), 0.001)[0]
    clutch = ShoeClutch()
    law = load_linings()[7].friction_law()
    assert back[8] < 0.0 < fwd[8]                   # effort: torque transmitted spider -> drum
    assert fwd[8] == pytest.approx(clutch.torque(fwd[1], law.mu(fwd[4]), SELF_ENERGISING), rel=2e-3)
    assert -back[8] == pytest.approx(clutch.torque(back[1], law.mu(back[4]), DE_ENERGISING), rel=2e-3)
    assert abs(back[8]) < 0.5 * fwd[8]


def test_the_drum_locks_up_and_then_carries_only_the_load() -> None:
    dt = rig(W, 0.0, j_spider=5.0, j_load=0.2, load=True, lining=10, d=0.5)
    r = run(dt, 8.0, load_torque=2.2)
    assert abs(r[-1, 4]) < 1e-6                      # slip 0: stuck
    assert dt.pack_mode("clutch") == 0
    # transmitted torque: what decelerates the coasting spider with the load, J_s/J_total * 2.2
    assert np.mean(r[-500:, 8]) == pytest.approx(2.2 * 5.0 / 5.204, rel=0.02)
    assert r[-1, 1] == pytest.approx(r[-1, 2], abs=1e-6)


def test_steep_negative_slope_self_excites_the_drum_and_a_gentle_one_does_not() -> None:
    # slip held near 10 rad/s (Vx = 0.65 m/s) by large spider/load inertias; the 8 N*m contact
    # step excites the drum-on-shaft mode (~144 Hz).  Lining 7 (dmu/dVx -0.048): the oscillation
    # grows into stick-slip (judder); lining 10 (-0.0072): it decays.  No excitation is added.
    steep = run(rig(W, W - 10.0, lining=7), 3.0)
    gentle = run(rig(W, W - 10.0, lining=10), 3.0)
    osc = lambda r, a, b: float(np.std(r[a:b, 7]))  # shaft torque (effort of 'load')
    assert osc(gentle, 2700, 3000) < 0.01 * osc(gentle, 0, 300)
    assert osc(steep, 2700, 3000) > 2.0
    assert steep[2000:, 4].min() < 1e-3             # slip reaches zero: stick-slip
    seg = steep[2000:3000, 7] - steep[2000:3000, 7].mean()
    f = np.fft.rfftfreq(len(seg), 1e-3)[np.argmax(np.abs(np.fft.rfft(seg))[1:]) + 1]
    assert 60.0 < f < 200.0


def test_friction_work_heats_drum_and_shoes_and_is_conserved() -> None:
    dt = rig(W, 0.0, j_spider=5.0, j_load=0.2, load=True, lining=7, d=0.5,
             thermal={"heat_transfer": 0.0})
    r = run(dt, 3.0, load_torque=2.2)
    elem = dt.elements["clutch"]
    work = float(np.sum(r[:, 8] * r[:, 4]) * 1e-3)   # friction power from truth, 1 ms samples
    assert elem.heat_in == pytest.approx(work, rel=0.01)
    stored = (elem.drum_capacity * (elem.drum_temperature - 26.0)
              + elem.shoe_capacity * (elem.lining_temperature - 26.0))
    assert stored == pytest.approx(elem.heat_in, rel=1e-9)
    assert elem.temperature == elem.drum_temperature > 26.0
    assert dt.truth().temperature["clutch"] == elem.drum_temperature
    # the hotter lining steepens its own friction slope (the study's trend over the cycles)
    assert elem.lining_law.effective_slope() < load_linings()[7].slope
