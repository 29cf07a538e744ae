"""Separation study physics: plate stack, oil film, drag, gap recovery, plate temperature field."""
from __future__ import annotations

import math

import numpy as np
import pytest

from clutch_twin.analysis import separation as sep
from clutch_twin.physics.params import ParamError
from clutch_twin.physics.plate_field import FieldParams, PlateField
from clutch_twin.physics.plate_stack import PlateStack, StackParams, adams_to_si
from clutch_twin.physics.separation_run import simulate_separation

W180 = 180.0 * math.pi / 30.0
W720 = 720.0 * math.pi / 30.0


def _figures(stack: StackParams | None = None, dw: float = W720, duration: float = 1.5):
    run = simulate_separation(stack or StackParams(), dw=dw, duration=duration)
    res, ev = sep.analyse(run.t, run.x, run.v, run.gap, run.contact_force, run.torque,
                          run.nominal_gap, run.face_area, run.field)
    return run, res, ev


@pytest.fixture(scope="module")
def study():
    """The study's corners, one run each (720 r/min unless named)."""
    cases = {
        "eta_0.05": (StackParams(viscosity=0.05), W720),
        "eta_0.09": (StackParams(viscosity=0.09), W720),
        "zeta_0.729": (StackParams(damping_ratio=0.729), W720),
        "zeta_2.297": (StackParams(damping_ratio=2.297), W720),
        "dw_180": (StackParams(), W180),
        "dw_720": (StackParams(), W720),
    }
    return {name: _figures(p, dw) for name, (p, dw) in cases.items()}


def test_adams_contact_values_convert_from_n_mm_s_to_si():
    k, c, d = adams_to_si(1.0e5, 2.2, 20.0, 0.1)
    assert k == pytest.approx(1.0e5 * 1000.0 ** 2.2)
    assert k == pytest.approx(3.981e11, rel=1e-3)
    assert c == pytest.approx(2.0e4)
    assert d == pytest.approx(1.0e-4)
    # same force for the same penetration in both unit systems
    assert k * (0.05e-3) ** 2.2 == pytest.approx(1.0e5 * 0.05 ** 2.2)


@pytest.mark.parametrize("kwargs, key", [
    ({"r_inner": 0.07}, "r_inner"),
    ({"r_inner": 0.06545}, "r_inner"),
    ({"nominal_gap": 0.0}, "nominal_gap"),
    ({"viscosity": -0.01}, "viscosity"),
    ({"steel_plates": 6}, "steel_plates"),
    ({"friction_plates": 7}, "steel_plates"),
])
def test_non_physical_stack_is_rejected_naming_the_key(kwargs, key):
    with pytest.raises(ParamError, match=f"^{key}:") as err:
        PlateStack(StackParams(**kwargs))
    assert err.value.key == key


def test_friction_annulus_off_the_steel_plate_is_rejected():
    with pytest.raises(ParamError, match="r_outer"):
        PlateField(FieldParams(r_outer=0.07))


def test_open_pack_drag_is_the_film_shear_of_every_surface():
    p = StackParams(lift_coefficient=0.0)
    stack = PlateStack(p)
    dw = 10.0
    for _ in range(50):
        stack.step(1e-3, 0.0, dw, 0.25)
    per_surface = math.pi * p.viscosity * dw * (p.r_outer ** 4 - p.r_inner ** 4) / (2 * p.nominal_gap)
    assert stack.drag_torque_k == pytest.approx(per_surface, rel=1e-6)
    assert stack.torque == pytest.approx(12 * per_surface, rel=1e-6)
    assert stack.contact_torque == 0.0


def test_pressed_pack_torque_follows_each_interface_contact_force():
    stack = PlateStack(StackParams())
    for _ in range(300):
        stack.step(1e-3, 1.0e6, W720, 0.25)
    assert np.all(stack.contact_force > 0.0)
    expected = 0.25 * stack.contact_force * stack.params.mean_radius
    assert stack.interface_torque == pytest.approx(expected)
    assert stack.contact_torque == pytest.approx(expected.sum())
    # the interfaces carry different loads (plate springs, spline friction): not one clamp force
    assert np.ptp(stack.contact_force) > 1.0


def test_step_size_convergence_of_separation_time_and_speed():
    figs = {}
    for sub in (1, 2, 4, 8):
        _, res, _ = _figures(StackParams(substeps=sub), duration=0.9)
        figs[sub] = (res.separation_time, res.max_separation_speed_mm_s)
    ts = [figs[s][0] for s in (1, 2, 4, 8)]
    vs = [figs[s][1] for s in (1, 2, 4, 8)]
    assert all(math.isfinite(t) for t in ts)
    # the differences between successive halvings shrink, and the default (2) is within 5 %
    assert abs(vs[3] - vs[2]) < abs(vs[1] - vs[0])
    assert abs(vs[1] - vs[3]) / vs[3] < 0.05
    assert abs(ts[1] - ts[3]) / ts[3] < 0.05


def test_higher_viscosity_separates_faster_and_quicker(study):
    lo, hi = study["eta_0.05"][1], study["eta_0.09"][1]
    assert hi.separation_time < lo.separation_time
    assert hi.max_separation_speed_mm_s > lo.max_separation_speed_mm_s


def test_higher_damping_ratio_separates_slower_and_at_lower_speed(study):
    lo, hi = study["zeta_0.729"][1], study["zeta_2.297"][1]
    assert math.isfinite(lo.separation_time)
    # not separated within the record counts as slower
    assert not hi.separation_time <= lo.separation_time
    assert hi.max_separation_speed_mm_s < lo.max_separation_speed_mm_s


def test_larger_speed_difference_oscillates_more_and_heats_more(study):
    slow, fast = study["dw_180"][1], study["dw_720"][1]
    assert fast.oscillation_amplitude > slow.oscillation_amplitude
    assert fast.temperature_rise > slow.temperature_rise


def test_separation_torque_rises_falls_to_zero_and_rebounds(study):
    """The study's "rises, falls to zero and oscillates": the twin rises, falls and rebounds
    (film drag of the narrow gaps); a sustained oscillation is not there (README)."""
    run, res, ev = study["dw_720"]
    t, tq = run.t, run.torque
    ip = int(np.argmax(tq))
    assert tq[ip] > 20.0 * tq[0]                       # rises from the open-pack drag
    after = tq[ip:]
    assert after.min() < 0.02 * tq[ip]                  # falls to (near) zero
    i_min = ip + int(np.argmin(after[: int(0.1 / 1e-3)]))
    rebound = tq[i_min:i_min + 200]
    assert rebound.max() - tq[i_min] > 0.02 * tq[ip]     # and swings up again: oscillation
    assert res.oscillation_amplitude > 0.0


def test_gap_recovery_and_phases_follow_the_definitions(study):
    run, res, ev = study["dw_720"]
    h0 = sep.gap_recovery(run.gap, run.nominal_gap)
    labels = sep.phase_labels(run.gap, run.slip, ev)
    assert h0[ev.i_ref] == pytest.approx(1.0, abs=0.2)
    assert set(labels[: ev.i_ref]) == {"-"}
    assert "A1" in labels and "A0" not in labels         # slipping throughout (brake held)
    assert labels[ev.i_open] == "B0" and labels[-1] == "B1"
    dev = np.max(np.abs(run.x[ev.i_end] - run.x[ev.i_ref]))
    assert dev <= 0.05 * run.nominal_gap
    before = np.max(np.abs(run.x[ev.i_end - 1] - run.x[ev.i_ref]))
    assert before > 0.05 * run.nominal_gap


def test_drag_heat_is_counted_in_the_energy(study):
    run, _, _ = study["dw_720"]
    e = run.energy
    assert e["drag_work"] > 0.0
    work = np.sum(np.abs(run.torque * run.slip)) * 1e-3
    # the stack integrates per substep, the record holds the last substep of each period
    assert e["contact_work"] + e["drag_work"] == pytest.approx(work, rel=1e-3)


def _heat(field: FieldParams, seconds: float = 0.3, dt: float = 1e-3):
    f = PlateField(field)
    for _ in range(int(round(seconds / dt))):
        f.step(dt, W720, 0.25, 1.0e6, 0.8e6)
    return f


def test_field_conserves_the_friction_power_it_is_given():
    f = _heat(FieldParams())
    p = FieldParams()
    # independent: the interface friction power mu*p*w*2*pi/3*(ro^3 - ri^3), integrated
    power = 0.25 * (1.0e6 + 0.8e6) * W720 * 2 * math.pi / 3 * (p.r_outer ** 3 - p.r_inner ** 3)
    assert f.heat_in == pytest.approx(power * 0.3, rel=1e-9)
    assert f.heat_stored + f.heat_to_oil == pytest.approx(power * 0.3, rel=1e-9)
    assert 0.0 < f.heat_to_oil < 0.2 * f.heat_in


def test_field_converges_with_the_grid():
    peaks = []
    for nr, nz in ((8, 2), (16, 4), (32, 8), (64, 16)):
        f = _heat(FieldParams(radial_cells=nr, axial_cells=nz))
        peaks.append(f.temperature.max())
    d = np.abs(np.diff(peaks))
    assert d[2] < d[1] < d[0]
    assert d[2] / (peaks[-1] - 20.0) < 0.01


def test_field_is_hottest_at_the_outer_friction_radius_and_cooler_outside_it():
    f = _heat(FieldParams())
    t = f.temperature.mean(axis=1)
    r = f.r_centers
    i_hot = int(np.argmax(t))
    assert 0.060 < r[i_hot] < 0.0655
    assert t[0] < t[i_hot] and t[-1] < t[i_hot]


def test_ir_sensor_lags_the_tab_by_its_response_time():
    lagged = _heat(FieldParams())
    instant = _heat(FieldParams(ir_time_constant=0.0))
    assert instant.ir_reading == pytest.approx(instant.tab_temperature)
    assert 20.0 < lagged.ir_reading < lagged.tab_temperature


# ---------------------------------------------------------------- analysis on synthetic arrays
def _synthetic_torque(freq: float = 40.0, amp: float = 2.0):
    t = np.arange(0, 1.0, 1e-3)
    tq = np.where(t < 0.3, 200.0 * t / 0.3, 0.0)
    tq = np.where((t >= 0.3) & (t < 0.35), 200.0 * (0.35 - t) / 0.05, tq)
    after = t >= 0.35
    tq = np.where(after, 3.0 - amp * np.cos(2 * np.pi * freq * (t - 0.35)), tq)
    return t, tq


def test_torque_metrics_recover_a_known_oscillation():
    t, tq = _synthetic_torque(40.0, 2.0)
    m = sep.torque_metrics(t, tq)
    assert m.peak == pytest.approx(200.0, rel=1e-2)
    assert m.t_peak == pytest.approx(0.3, abs=2e-3)
    assert m.oscillation_frequency == pytest.approx(40.0, rel=0.02)
    assert m.oscillation_amplitude == pytest.approx(2.0, rel=0.05)


def test_torque_without_oscillation_has_no_frequency():
    t = np.arange(0, 1.0, 1e-3)
    tq = np.where(t < 0.3, 100.0, 100.0 * np.exp(-(t - 0.3) / 0.02))
    m = sep.torque_metrics(t, tq)
    assert math.isnan(m.oscillation_frequency)
    assert m.oscillation == "no oscillation detected" and m.maxima < 2


def test_torque_oscillation_is_reported_as_detected_with_its_maxima():
    t, tq = _synthetic_torque(40.0, 2.0)
    m = sep.torque_metrics(t, tq)
    assert m.oscillation == "detected"
    assert m.maxima == pytest.approx(0.2 * 40.0, abs=1.0)      # 40 Hz over the 0.2 s window


@pytest.mark.parametrize("case", ["dw_180", "dw_720", "zeta_0.729"])
def test_study_runs_report_the_oscillation_status_with_the_frequency(study, case):
    _, res, _ = study[case]
    assert res.oscillation in ("detected", "no oscillation detected")
    assert (res.oscillation == "detected") == math.isfinite(res.oscillation_frequency)
    assert (res.oscillation_maxima >= 2) == math.isfinite(res.oscillation_frequency)


def test_separation_events_follow_the_documented_definitions():
    t = np.arange(0, 1.0, 1e-3)
    n = len(t)
    x = np.zeros((n, 3))
    x[:, 0] = np.clip((t - 0.1) * 10.0, 0.0, 1e-3)          # piston leaves rest at 0.1 s
    x[t >= 0.5, 0] = 1e-3 * np.exp(-(t[t >= 0.5] - 0.5) / 0.02)
    x[:, 1] = x[:, 0] * 0.5
    x[:, 2] = x[:, 0] * 0.25
    gap = np.full((n, 2), 0.5e-3)
    gap[(t >= 0.2) & (t < 0.5)] = -1e-5
    ev = sep.separation_events(t, x, gap, tol=25e-6)
    assert t[ev.i_ref] == pytest.approx(0.1, abs=2e-3)
    assert ev.t_open == pytest.approx(0.5, abs=1e-9)
    # first sample with every body within 25 um: 1e-3*exp(-dt/0.02) <= 25e-6
    assert ev.t_end == pytest.approx(0.5 + 0.02 * math.log(1e-3 / 25e-6), abs=1.5e-3)
    labels = sep.phase_labels(gap, np.zeros(n), ev)
    assert set(labels[(t >= 0.2) & (t < 0.5)]) == {"A0"}
    assert labels[ev.i_open] == "B0" and labels[-1] == "B1" and labels[0] == "-"


def test_closed_record_is_not_a_separation():
    t = np.arange(0, 0.1, 1e-3)
    x = np.zeros((len(t), 2))
    x[50:, 0] = 1e-3
    with pytest.raises(sep.SeparationError, match="still closed"):
        sep.separation_events(t, x, np.full((len(t), 1), -1e-5), tol=25e-6)
    with pytest.raises(sep.SeparationError, match="never all in contact"):
        sep.separation_events(t, x, np.full((len(t), 1), 1e-4), tol=25e-6)


def test_temperature_field_image_round_trips_through_a_bag(tmp_path):
    from clutch_twin.bag import messages as M
    from clutch_twin.bag.reader import read_topics
    from clutch_twin.bag.writer import BagWriter
    fields = [np.arange(12.0).reshape(4, 3) + 20.0 + k for k in range(3)]
    with BagWriter(tmp_path / "b") as bag:
        h = bag.add_topic("/bench/truth/temperature_field/k1", "sensor_msgs/msg/Image")
        for k, f in enumerate(fields):
            bag.write(h, k * 100_000_000, M.encode_image_32fc1(k * 100_000_000, f, "k1"))
    td = read_topics(tmp_path / "b")["/bench/truth/temperature_field/k1"]
    got = sep._decode_field(td)
    assert got.shape == (3, 4, 3)
    assert got == pytest.approx(np.array(fields))
    rise, spread, i = sep.temperature_metrics(got)
    assert (rise, spread, i) == (pytest.approx(2.0), pytest.approx(11.0), 2)


@pytest.mark.parametrize("exponent", [1.0, 2.0])
def test_stacked_pack_driveline_mu_is_the_temperature_law_at_the_field_temperature(exponent):
    from clutch_twin.physics.elements.stacked_pack import StackedWetPack
    from clutch_twin.physics.elements.wet_pack import PackParams
    pack = PackParams(friction_law="temperature", mu_static=0.38, mu_slip=0.34,
                      stribeck_velocity=10.0, stribeck_exponent=exponent, drag_coefficient=0.0,
                      friction_surfaces=12, r_outer=0.06545, r_inner=0.0505)
    el = StackedWetPack("k1", pack, "a", "b")
    el.mode = 1
    mu = el.slow.mu
    el._stack_fn(1.0e6 * el.stack.params.piston_area, 75.4)   # pressed, slipping at 75.4 rad/s
    temps = []
    for _ in range(400):
        el.after_period(1e-3, 0.0)
        temps.append(el._law.temperature)
        for wr in (0.0, 0.3, -4.0, 75.4):
            assert mu(wr, 1.0) == el._law.mu(wr)      # the same operations: the same value
    assert temps[-1] > temps[0] + 1.0                  # the field heated the law's temperature


def test_joint_lists_are_the_joint_values_built_once_per_integrated_step():
    stack = PlateStack(StackParams())
    for i in range(60):
        stack.step(1e-3, 1.0e6 if i >= 10 else 0.0, W720, 0.25)
        lists = stack.joint_lists()
        for values, as_list in zip(stack.joint_values(), lists):
            assert as_list == values.tolist()
    assert stack.joint_lists() is lists               # not rebuilt while the stack holds still
    stack.step(1e-3, 0.0, W720, 0.25)                 # released: the stack moves
    assert stack.joint_lists() is not lists
