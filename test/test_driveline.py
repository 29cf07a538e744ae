"""Element tests of the driveline solver (issue 2, item 5)."""
from __future__ import annotations


import pytest

from clutch_twin.physics.driveline import BACKWARD, FREE, STUCK, Driveline, DrivelineError
from clutch_twin.physics.friction import ConstantFriction, StribeckFriction


def two_inertia(w1=100.0, w2=0.0, fn=1000.0, law=None, torque=0.0, load=0.0, J1=0.5, J2=1.5, **clutch):
    spec = {
        "inertias": {"in": {"J": J1, "w0": w1}, "out": {"J": J2, "w0": w2}},
        "torques": {"drive": {"at": "in", "torque": torque}, "load": {"at": "out", "torque": -load}},
        "clutches": {"c": {"a": "in", "b": "out", "cgeo": 0.1, "fn_max": 1.0,
                           "friction": law or ConstantFriction(0.3), "fn": fn, **clutch}},
    }
    return Driveline(spec)


def test_gear_kinematics_and_torque_balance():
    spec = {"inertias": {"a": {"J": 0.2, "w0": 30.0}, "b": {"J": 2.0, "w0": 10.0}},
            "gears": {"g": {"a": "a", "b": "b", "ratio": 3.0}},
            "torques": {"m": {"at": "a", "torque": 12.0}}}
    d = Driveline(spec)
    d.advance_to(0.5)
    wa, wb = d.node("a")[1], d.node("b")[1]
    assert wa == pytest.approx(3.0 * wb, rel=1e-12)
    # reflected inertia: J_eq at a = 0.2 + 2.0/9
    acc = 12.0 / (0.2 + 2.0 / 9.0)
    assert wa == pytest.approx(30.0 + acc * 0.5, rel=1e-9)
    # gear torque on a plus input torque accelerates a's own inertia
    lam = d.constraint_torque("g")
    assert 12.0 + lam == pytest.approx(0.2 * acc, rel=1e-9)
    # output side gets ratio times the torque
    assert -3.0 * lam == pytest.approx(2.0 * acc / 3.0, rel=1e-9)


def test_initial_speeds_inconsistent_with_a_gear_are_projected_conserving_momentum():
    spec = {"inertias": {"a": {"J": 1.0, "w0": 10.0}, "b": {"J": 1.0, "w0": 0.0}},
            "gears": {"g": {"a": "a", "b": "b", "ratio": 1.0}}}
    d = Driveline(spec)
    assert d.node("a")[1] == pytest.approx(5.0)
    assert d.node("b")[1] == pytest.approx(5.0)


def test_planetary_willis_kinematics_and_lossless_torque_split():
    k = 1.5
    spec = {"inertias": {"sun": {"J": 1.0}, "ring": {"J": 0.5}, "carrier": {"J": 3.0}},
            "planetaries": {"p": {"sun": "sun", "ring": "ring", "carrier": "carrier", "ratio": k}},
            "torques": {"ts": {"at": "sun", "torque": 10.0}, "tr": {"at": "ring", "torque": -4.0}}}
    d = Driveline(spec)
    d.advance_to(1.0)
    ws, wr, wc = (d.node(n)[1] for n in ("sun", "ring", "carrier"))
    assert (1 + k) * wc == pytest.approx(ws + k * wr, rel=1e-10)
    # power balance: the set is lossless, so input power = rate of kinetic energy
    ke = d.kinetic_energy()
    work_in = 10.0 * d.node("sun")[0] - 4.0 * d.node("ring")[0]
    assert ke == pytest.approx(work_in, rel=1e-6)


def test_spring_damper_conserves_energy_without_damping_and_loses_it_with():
    def run(d_coef):
        spec = {"inertias": {"a": {"J": 1.0, "w0": 5.0}, "b": {"J": 2.0}},
                "springs": {"s": {"a": "a", "b": "b", "c": 400.0, "d": d_coef}}}
        d = Driveline(spec)
        e0 = d.kinetic_energy()
        d.advance_to(2.0)
        dphi = d.node("b")[0] - d.node("a")[0]
        return e0, d.kinetic_energy() + 0.5 * 400.0 * dphi ** 2
    e0, e1 = run(0.0)
    assert e1 == pytest.approx(e0, rel=1e-4)
    e0, e1 = run(2.0)
    assert e1 < 0.5 * e0


def test_stuck_clutch_transmits_exactly_the_constraint_torque():
    # drive 50 N·m into J1 = 0.5, load 20 N·m on J2 = 1.5: both accelerate at 30/2 = 15 rad/s²
    d = two_inertia(w1=0.0, w2=0.0, fn=3000.0, torque=50.0, load=20.0)
    d.advance_to(0.2)
    st = d.friction_state("c")
    assert st.mode == STUCK
    t_req = (1.5 * 50.0 + 0.5 * 20.0) / 2.0       # (I2*Tin + I1*Tout)/(I1 + I2), PHYSICS 2.5
    assert -st.tau == pytest.approx(t_req, rel=1e-12)
    assert d.node("in")[1] == pytest.approx(15.0 * 0.2, rel=1e-9)
    assert st.power == 0.0


def test_break_away_at_peak_cgeo_mu0_fn():
    # ramp drive torque; with free output the stuck torque is 0.75 * Tin
    peak, cgeo, mu0, fn = 1.2, 0.1, 0.3, 1000.0
    cap = peak * cgeo * mu0 * fn
    rate = 100.0   # N·m/s
    spec = {"inertias": {"in": {"J": 0.5}, "out": {"J": 1.5}},
            "torques": {"drive": {"at": "in", "torque": lambda t: rate * t}},
            "clutches": {"c": {"a": "in", "b": "out", "cgeo": cgeo, "fn_max": fn, "peak": peak,
                               "friction": ConstantFriction(mu0), "fn": 1.0}}}
    d = Driveline(spec)
    d.advance_to(1.0)
    breaks = [(t, new) for t, name, old, new in d.events if old == STUCK]
    assert len(breaks) == 1
    t_break, new_mode = breaks[0]
    expected = cap / 0.75 / rate                 # 0.75*rate*t = cap
    assert t_break == pytest.approx(expected, abs=2e-4)
    # input faster than output: w_rel = w_b - w_a < 0 -> backward sliding
    assert new_mode == BACKWARD
    # after break-away the sliding torque is cgeo*mu(0)*fn (no peak)
    assert abs(d.friction_state("c").tau) == pytest.approx(cgeo * mu0 * fn, rel=1e-9)


def test_free_clutch_transmits_nothing():
    d = two_inertia(w1=100.0, w2=0.0, fn=0.0)
    d.advance_to(0.5)
    st = d.friction_state("c")
    assert st.mode == FREE and st.tau == 0.0 and st.work == 0.0
    assert d.node("in")[1] == 100.0 and d.node("out")[1] == 0.0


@pytest.mark.parametrize("law", [ConstantFriction(0.3), StribeckFriction(0.14, 0.04, 10.0, 1.0),
                                 StribeckFriction(0.14, 0.04, 23.0, 2.0)])
def test_sliding_engagement_energy_lost_equals_friction_work(law):
    d = two_inertia(w1=100.0, w2=0.0, fn=3000.0, law=law)
    e0 = d.kinetic_energy()
    d.advance_to(3.0)
    st = d.friction_state("c")
    assert st.mode == STUCK, "the engagement must end locked"
    assert e0 - d.kinetic_energy() == pytest.approx(st.work, rel=1e-3)
    # angular momentum is conserved (no external torque)
    assert 0.5 * d.node("in")[1] + 1.5 * d.node("out")[1] == pytest.approx(0.5 * 100.0, rel=1e-9)


def test_lock_up_has_no_chatter_and_no_torque_spike():
    d = two_inertia(w1=100.0, w2=0.0, fn=10000.0, torque=10.0, load=5.0,
                    law=StribeckFriction(0.14, 0.04))
    taus = []
    for i in range(1, 30001):
        d.advance_to(i * 1e-4)
        taus.append(abs(d.friction_state("c").tau))
    switches = [e for e in d.events if e[0] > 0]
    assert len(switches) == 1 and switches[0][3] == STUCK
    cap = 0.1 * 0.14 * 10000.0
    assert max(taus) <= cap * (1 + 1e-9)


def test_reversal_when_zero_slip_cannot_hold():
    # a large drive torque keeps pushing through zero slip: the clutch cannot hold and reverses
    d = two_inertia(w1=-5.0, w2=0.0, fn=100.0, torque=200.0)
    d.advance_to(0.5)
    modes = [new for t, name, old, new in d.events if t > 0]
    assert modes[:1] == [BACKWARD]
    assert d.friction_state("c").mode == BACKWARD


def test_rigid_loop_of_stuck_clutches_is_an_error_naming_them():
    spec = {"inertias": {"a": {"J": 1.0}, "b": {"J": 1.0}},
            "clutches": {"c1": {"a": "a", "b": "b", "fn": 1.0}, "c2": {"a": "a", "b": "b", "fn": 1.0}}}
    with pytest.raises(DrivelineError, match=r"indeterminate.*clutch c1.*clutch c2"):
        Driveline(spec)


def test_tie_up_of_two_stuck_packs_at_different_ratios_is_solved():
    # two packs joining in -> out at ratios 1 and 0.5, both stuck at standstill, drive torque on 'in'
    spec = {"inertias": {"in": {"J": 0.5}, "out": {"J": 1.5}, "h1": {"J": 0.0}, "h2": {"J": 0.0}},
            "gears": {"g1": {"a": "h1", "b": "out", "ratio": 1.0}, "g2": {"a": "h2", "b": "out", "ratio": 0.5}},
            "torques": {"drive": {"at": "in", "torque": 10.0}},
            "clutches": {"k1": {"a": "in", "b": "h1", "fn": 1000.0}, "k2": {"a": "in", "b": "h2", "fn": 1000.0}}}
    d = Driveline(spec)
    d.advance_to(0.1)
    assert d.modes() == {"k1": STUCK, "k2": STUCK}
    assert d.node("in")[1] == 0.0
    s1, s2 = d.friction_state("k1"), d.friction_state("k2")
    # torque balance on 'in': drive + (+tau1) + (+tau2) = 0
    assert 10.0 + s1.tau + s2.tau == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("spec, match", [
    ({"inertias": {}}, "at least one inertia"),
    ({"inertias": {"a": {"J": -1.0}}}, r"a\.J: must be >= 0"),
    ({"inertias": {"a": {"J": 1.0, "x": 1}}}, r"a\.x: unknown key"),
    ({"inertias": {"a": {"J": 1.0}}, "gears": {"g": {"a": "a", "b": "zz", "ratio": 2}}}, r"g\.b: unknown inertia 'zz'"),
    ({"inertias": {"a": {"J": 1.0}}, "clutches": {"c": {"a": "a", "b": "a"}}}, "same inertia"),
    ({"inertias": {"a": {"J": 1.0}}, "brakes": {"b": {"at": "a", "peak": 0.5}}}, r"b\.peak: must be >= 1"),
    ({"inertias": {"a": {"J": 1.0}}, "springs": {"a": {"a": "a", "b": "a"}}}, "duplicate element name"),
    ({"inertias": {"a": {"J": 0.0}}}, "no inertia"),
    ({"inertias": {"a": {"J": 1.0}}, "wheels": {}}, "unknown network keys"),
])
def test_bad_network_descriptions_name_the_element_and_key(spec, match):
    with pytest.raises(DrivelineError, match=match):
        Driveline(spec)


def test_set_input_changes_torque_between_steps():
    spec = {"inertias": {"a": {"J": 2.0}}, "torques": {"m": {"at": "a", "torque": 0.0}}}
    d = Driveline(spec)
    d.advance_to(0.1)
    d.set_input("m", 4.0)
    d.advance_to(0.6)
    assert d.node("a")[1] == pytest.approx(1.0, rel=1e-9)
    d.set_input("m", lambda t: 0.0)
    d.advance_to(1.0)
    assert d.node("a")[1] == pytest.approx(1.0, rel=1e-9)
    with pytest.raises(DrivelineError, match="no such input"):
        d.set_input("zz", 1.0)


def test_sample_matches_friction_state_and_accelerations():
    d = two_inertia(w1=100.0, w2=0.0, fn=10000.0, torque=30.0, load=10.0, law=StribeckFriction(0.14, 0.04))
    for t_end in (0.05, 3.0):          # sliding, then stuck
        d.advance_to(t_end)
        acc, taus = d.sample()
        st = d.friction_state("c")
        assert taus[0] == pytest.approx(st.tau, rel=1e-12)
        # node 'in': J1 * a = drive + tau (clutch acts on a with +tau)
        assert 0.5 * acc[0] == pytest.approx(30.0 + st.tau, rel=1e-9)


def test_geared_clutch_flange_with_drag():
    # clutch flange b sees the output through ratio 2: w_rel = 2*w_out - w_in
    spec = {"inertias": {"in": {"J": 1.0, "w0": 50.0}, "out": {"J": 4.0}},
            "clutches": {"c": {"a": "in", "b": "out", "ratio_b": 2.0, "cgeo": 1.0, "fn_max": 100.0,
                               "friction": ConstantFriction(0.5), "fn": 1.0, "drag": 0.0}}}
    d = Driveline(spec)
    e0 = d.kinetic_energy()
    d.advance_to(5.0)
    st = d.friction_state("c")
    assert st.mode == STUCK
    assert d.node("in")[1] == pytest.approx(2.0 * d.node("out")[1], rel=1e-9)
    # momentum through the gear: J_in*w_in + J_out*w_out/2 conserved
    assert 1.0 * d.node("in")[1] + 4.0 * d.node("out")[1] / 2.0 == pytest.approx(50.0, rel=1e-9)
    assert e0 - d.kinetic_energy() == pytest.approx(st.work, rel=1e-3)
    # an open clutch with drag slows the slip down
    spec["clutches"]["c"].update(fn=0.0, drag=0.5)
    d = Driveline(spec)
    d.advance_to(1.0)
    assert d.friction_state("c").mode == FREE and d.node("out")[1] > 0.0
