"""Valve, line, piston and return spring of one pack (clutch_twin.physics.hydraulics)."""
from __future__ import annotations

import dataclasses
import math

import pytest

from clutch_twin.physics.hydraulics import ClutchHydraulics, HydraulicParams
from clutch_twin.physics.params import ParamError, check_bounds


Trace = list[tuple[float, float, float, float]]


def run(h: ClutchHydraulics, dt: float, duration: float, command: float, t0: float = 0.0) -> Trace:
    """Step ``h`` for ``duration`` s from time ``t0``; ``(t, pressure, position, normal_force)`` per step."""
    out = []
    for i in range(1, int(round(duration / dt)) + 1):
        f = h.step(dt, command)
        out.append((t0 + i * dt, h.pressure, h.position, f))
    return out


def first_contact(trace: Trace) -> float:
    return next(t for t, _, _, f in trace if f > 0.0)


@pytest.mark.parametrize("area, stroke, flow", [
    (4.0e-3, 4.0e-3, 8.333e-5),      # HMCVT: ~0.19 s
    (4.0e-3, 2.0e-3, 8.333e-5),
    (6.0e-3, 4.0e-3, 1.6e-4),
])
def test_clamp_force_starts_after_swept_volume_over_charge_flow(area: float, stroke: float, flow: float) -> None:
    params = HydraulicParams(piston_area=area, stroke=stroke, charge_flow=flow,
                             spring_stiffness=1.25e5 * area / 4.0e-3,
                             chamber_volume=2.0 * area * stroke)
    h = ClutchHydraulics(params)
    trace = run(h, 1e-3, 0.6, 1.0)
    expected = area * stroke / flow
    assert first_contact(trace) == pytest.approx(expected, rel=0.04)
    # no clamp force at all before the kiss point
    assert all(f == 0.0 for t, _, _, f in trace if t < 0.97 * expected)


def test_pressure_during_the_stroke_is_the_spring_pressure() -> None:
    p = HydraulicParams()
    h = ClutchHydraulics(p)
    trace = run(h, 1e-3, 0.18, 1.0)
    stroking = [(t, pr, y, f) for t, pr, y, f in trace if 0.0 < y < p.stroke]
    assert len(stroking) > 150
    for _, pr, y, f in stroking:
        assert pr == pytest.approx(p.spring_stiffness * (y + p.spring_preload) / p.piston_area, rel=1e-12)
        assert f == 0.0
    assert not h.in_contact
    ys = [y for _, _, y, _ in trace]
    assert all(b >= a for a, b in zip(ys, ys[1:]))
    # the piston moves at charge_flow / A (less a tiny leak)
    (t1, _, y1, _), (t2, _, y2, _) = stroking[10], stroking[-10]
    assert (y2 - y1) / (t2 - t1) == pytest.approx(p.charge_flow / p.piston_area, rel=0.01)


@pytest.mark.parametrize("leak", [0.0, 1.5e-12, 5.0e-12])
def test_steady_pressure_sits_below_the_setpoint_only_with_leakage(leak: float) -> None:
    p = HydraulicParams(leak_coefficient=leak)
    h = ClutchHydraulics(p)
    run(h, 1e-3, 1.0, 1.0)
    g = p.charge_flow / p.valve_pressure_drop
    assert h.pressure == pytest.approx(p.line_pressure * g / (g + leak), rel=1e-9)
    assert h.pressure == pytest.approx(h.steady_pressure(1.0), rel=1e-9)
    if leak == 0.0:
        assert h.pressure == pytest.approx(p.line_pressure, rel=1e-12)
    else:
        assert 0.95 * p.line_pressure < h.pressure < p.line_pressure
    assert h.in_contact
    assert h.position == p.stroke
    assert h.normal_force == pytest.approx(h.pressure * p.piston_area
                                           - p.spring_stiffness * (p.stroke + p.spring_preload))
    # steady state: valve flow feeds exactly the leakage
    assert h.flow == pytest.approx(h.leak_flow, rel=1e-6, abs=1e-15)


def test_proportional_command_scales_the_pressure() -> None:
    p = HydraulicParams(valve_type="proportional")
    pressures = {}
    for command in (0.4, 0.6, 0.8, 1.0):
        h = ClutchHydraulics(p)
        run(h, 1e-3, 1.5, command)
        pressures[command] = h.pressure
    for command, pr in pressures.items():
        assert pr / command == pytest.approx(pressures[1.0], rel=1e-9)
    assert pressures[1.0] < p.line_pressure


@pytest.mark.parametrize("command, is_open", [(0.0, False), (0.49, False), (0.5, True), (1.0, True),
                                              (1.7, True), (float("nan"), False)])
def test_on_off_valve_opens_at_half_command(command: float, is_open: bool) -> None:
    h = ClutchHydraulics(HydraulicParams())
    run(h, 1e-3, 0.5, command)
    assert h.in_contact is is_open
    assert (h.pressure > 3.9e6) is is_open


def test_drain_is_gradual_and_returns_the_piston_to_rest() -> None:
    p = HydraulicParams()
    h = ClutchHydraulics(p)
    run(h, 1e-3, 0.5, 1.0)
    p_held = h.pressure
    trace = run(h, 1e-3, 1.0, 0.0, t0=0.5)
    pressures = [p_held] + [pr for _, pr, _, _ in trace]
    assert all(b <= a for a, b in zip(pressures, pressures[1:]))
    # not a step: after 1 ms most of the pressure is still there, after 20 ms still more than half
    assert pressures[1] > 0.95 * p_held
    assert pressures[20] > 0.5 * p_held
    # the release follows the drain time constant while the plates are pressed
    t_half = next(t for t, pr, _, _ in trace if pr < 0.5 * p_held) - 0.5
    assert t_half == pytest.approx(p.drain_time_constant * math.log(2.0), rel=0.1)
    ys = [y for _, _, y, _ in trace]
    assert all(b <= a for a, b in zip(ys, ys[1:]))
    assert ys[-1] == 0.0
    assert h.normal_force == 0.0 and not h.in_contact
    # the spring pushes the piston back after contact is lost: it takes a while, not one step
    t_lost = next(t for t, _, _, f in trace if f == 0.0)
    t_rest = next(t for t, _, y, _ in trace if y == 0.0)
    assert t_rest - t_lost > 0.05
    assert h.pressure < 0.01 * p.spring_stiffness * p.spring_preload / p.piston_area


@pytest.mark.parametrize("dt", [1e-4, 1e-3])
@pytest.mark.parametrize("valve_type", ["on_off", "proportional"])
def test_stays_bounded_and_monotone_without_oscillation(dt: float, valve_type: str) -> None:
    p = HydraulicParams(valve_type=valve_type)
    h = ClutchHydraulics(p)
    up = run(h, dt, 0.6, 1.0)
    down = run(h, dt, 0.8, 0.0)
    rise = [pr for _, pr, _, _ in up]
    fall = [pr for _, pr, _, _ in down]
    assert all(math.isfinite(x) and 0.0 <= x <= p.line_pressure for x in rise + fall)
    assert all(b >= a for a, b in zip(rise, rise[1:]))
    assert all(b <= a for a, b in zip(fall, fall[1:]))


def test_time_steps_1ms_and_01ms_agree() -> None:
    p = HydraulicParams()
    traces = {}
    for dt in (1e-3, 1e-4):
        h = ClutchHydraulics(p)
        up = run(h, dt, 0.5, 1.0)
        down = run(h, dt, 0.8, 0.0)
        traces[dt] = (up, down)
    coarse_up, coarse_down = traces[1e-3]
    fine_up, fine_down = traces[1e-4]
    # contact within one coarse step
    assert abs(first_contact(coarse_up) - first_contact(fine_up)) <= 1.0e-3
    # same samples away from the ~1 ms build-up edge: stroke within half a millisecond
    # of piston travel, held pressure within 0.2 %
    for (t, pr, y, _), (_, pr2, y2, _) in zip(coarse_up, fine_up[9::10]):
        if abs(t - first_contact(fine_up)) > 3e-3:
            assert y == pytest.approx(y2, abs=0.5e-3 * 8.333e-5 / 4.0e-3)
            assert pr == pytest.approx(pr2, rel=2e-3)
    # drain: clamp force, pressure and piston return agree through the whole release
    for (_, pr, y, f), (_, pr2, y2, f2) in zip(coarse_down, fine_down[9::10]):
        assert f == pytest.approx(f2, rel=1e-3, abs=1.0)
        assert pr == pytest.approx(pr2, rel=0.02, abs=1e4)
        assert y == pytest.approx(y2, abs=1e-6)


def test_drain_now_vents_at_once_and_latches_until_reset() -> None:
    p = HydraulicParams()
    h = ClutchHydraulics(p)
    run(h, 1e-3, 0.5, 1.0)
    h.drain_now()
    assert h.estopped
    run(h, 1e-3, 0.002, 1.0)
    assert h.normal_force == 0.0
    run(h, 1e-3, 1.0, 1.0)            # command ignored while latched
    assert h.position == 0.0
    h.reset()
    run(h, 1e-3, 0.5, 1.0)
    assert h.in_contact


def test_settle_starts_an_engaged_pack_in_its_steady_state() -> None:
    h = ClutchHydraulics(HydraulicParams())
    h.settle(1.0)
    p0 = h.pressure
    assert p0 == pytest.approx(h.steady_pressure(1.0), rel=1e-12)
    run(h, 1e-3, 0.1, 1.0)
    assert h.pressure == pytest.approx(p0, rel=1e-12)


def test_imposed_pressure_sets_position_and_clamp_force() -> None:
    p = HydraulicParams()
    h = ClutchHydraulics(p)
    h.impose_pressure(3.0e6)
    assert h.in_contact and h.position == p.stroke
    assert h.normal_force == pytest.approx(3.0e6 * p.piston_area
                                           - p.spring_stiffness * (p.stroke + p.spring_preload))
    spring = 0.5 * (h.rest_pressure + h.kiss_pressure)
    h.impose_pressure(spring)
    assert h.normal_force == 0.0
    assert h.position == pytest.approx(0.5 * p.stroke)
    h.impose_pressure(-5.0)
    assert h.pressure == 0.0 and h.position == 0.0
    with pytest.raises(ValueError, match="imposed pressure must be finite"):
        h.impose_pressure(float("nan"))


def test_line_pressure_above_the_pack_limit_is_rejected() -> None:
    bad = HydraulicParams(line_pressure=7.0e6, max_pressure=6.0e6)
    with pytest.raises(ParamError, match="line_pressure.*exceeds the pack limit max_pressure") as info:
        bad.check()
    assert info.value.key == "line_pressure"
    with pytest.raises(ParamError, match="exceeds the pack limit"):
        ClutchHydraulics(bad)
    check_bounds(dataclasses.replace(bad, line_pressure=6.0e6))


@pytest.mark.parametrize("change, key, message", [
    ({"spring_preload": 0.15}, "line_pressure", "does not reach the kiss-point spring pressure"),
    ({"chamber_volume": 1.0e-6}, "chamber_volume", "smaller than the swept volume"),
    ({"valve_type": "servo"}, "valve_type", "must be one of on_off, proportional"),
    ({"charge_flow": 0.0}, "charge_flow", "must be > 0"),
])
def test_inconsistent_parameters_are_rejected(change: dict, key: str, message: str) -> None:
    with pytest.raises(ParamError, match=message) as info:
        check_bounds(HydraulicParams(**change))
    assert info.value.key == key


def test_step_rejects_a_non_positive_time_step() -> None:
    h = ClutchHydraulics(HydraulicParams())
    with pytest.raises(ValueError, match="dt must be > 0"):
        h.step(0.0, 1.0)
