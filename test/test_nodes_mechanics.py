"""The ROS-free mechanics of the DDS wiring (issue 9): schedule, watchdog, e-stop latch,
lockstep handshake, QoS table, denormals."""
from __future__ import annotations

import pytest

from clutch_twin.bag.messages import decode_fluid_pressure, encode_fluid_pressure
from clutch_twin.nodes.lockstep import Handshake, counted_topic, parse_message
from clutch_twin.nodes.names import QOS, command_range
from clutch_twin.nodes.safety import STARVED_FACTOR, EstopLatch, Watchdog
from clutch_twin.nodes.schedule import MAX_CATCH_UP, PeriodSchedule

MS = 1_000_000


def test_schedule_integrates_every_elapsed_period_of_a_late_tick_and_counts_the_overrun() -> None:
    s = PeriodSchedule(1e-3)
    assert s.due(1000 * MS) == 0           # starts
    assert s.due(1001 * MS) == 1 and s.next_stamp() == 1001 * MS
    assert s.overruns.late_ticks == 0
    n = s.due(1013 * MS)                    # 12 periods elapsed: all of them run
    assert n == 12
    stamps = [s.next_stamp() for _ in range(n)]
    assert stamps == [(1001 + i) * MS for i in range(1, 13)]
    assert (s.overruns.late_ticks, s.overruns.caught_up, s.overruns.backlog_ticks) == (1, 11, 0)
    assert s.overruns.max_lag == pytest.approx(0.011)


def test_schedule_runs_a_long_backlog_over_several_ticks_and_never_skips_a_period() -> None:
    s = PeriodSchedule(1e-3)
    s.due(1000 * MS)
    now = (1000 + MAX_CATCH_UP + 30) * MS
    stamps = []
    for _ in range(3):
        stamps += [s.next_stamp() for _ in range(s.due(now))]
    # 20, then the remaining 30 (at most 20 per tick), contiguous, ending at the node clock
    assert len(stamps) == MAX_CATCH_UP + 30 and stamps[-1] == now
    assert all(b - a == MS for a, b in zip(stamps, stamps[1:]))
    assert s.overruns.backlog_ticks == 2 and s.stamp_ns - s.first_ns == s.index * MS


def test_gated_schedule_runs_one_period_at_a_time_when_the_gate_opens() -> None:
    opened: list[int] = []
    s = PeriodSchedule(1e-3, gate=lambda t: t in opened)
    s.due(5 * MS)
    assert s.due(9 * MS) == 0               # clock ahead, gate closed
    opened.append(6 * MS)
    assert s.due(9 * MS) == 1 and s.next_stamp() == 6 * MS
    assert s.due(9 * MS) == 0 and s.overruns.late_ticks == 0


@pytest.mark.parametrize(("present", "silence_ms", "trip_after_ms"), [
    (True, 300, None),                       # starved: silent beyond the timeout, in the graph
    (True, 200 * STARVED_FACTOR + 100, 200 * STARVED_FACTOR),   # silent too long: dead
    (False, 300, 200),                       # gone from the graph: dead after the timeout
    (False, 150, None),                      # within the timeout
])
def test_watchdog_tells_a_starved_controller_from_a_dead_one(
        present: bool, silence_ms: int, trip_after_ms: int | None) -> None:
    wd = Watchdog(0.2)
    wd.command(1000 * MS)
    trips = []
    for t in range(1010, 1001 + silence_ms, 10):      # the node itself runs every 10 ms
        got = wd.check(t * MS, present)
        if got is not None:
            trips.append(got)
    if trip_after_ms is None:
        assert trips == [] and wd.armed
        assert wd.starved == (1 if silence_ms > 200 else 0)
    else:
        assert len(trips) == 1 and wd.held and not wd.armed
        assert trip_after_ms / 1e3 < trips[0] <= trip_after_ms / 1e3 + 0.011


def test_watchdog_heartbeat_keeps_it_alive_without_arming_it() -> None:
    wd = Watchdog(0.2)
    wd.heartbeat(1000 * MS)
    assert not wd.armed and wd.check(2000 * MS) is None
    wd.command(2000 * MS)
    for t in range(2010, 3000, 10):
        wd.heartbeat(t * MS)
        assert wd.check(t * MS, True) is None


def test_estop_latch_republishes_changes_only() -> None:
    latch = EstopLatch()
    assert [latch.update(v) for v in (True, True, False, False, True)] == [True, None, False,
                                                                           None, True]


def test_handshake_waits_for_the_producers_reports_and_their_counted_messages() -> None:
    hs = Handshake("clutch_plant", MS, producers={"solenoid_valve", "controller"},
                   same_period={"solenoid_valve"})
    hs.listen(["/bench/internal/clamp_force", "/bench/valve/k1/command"])
    hs.report("controller", 1 * MS, {"/bench/valve/k1/command": 1})
    assert not hs.ready(2 * MS)             # the valve has not reported period 2
    hs.report("solenoid_valve", 2 * MS, {"/bench/internal/clamp_force": 2})
    assert not hs.ready(2 * MS)             # reported, but its messages are not in yet
    for _ in range(2):
        hs.count_received("/bench/internal/clamp_force")
    assert not hs.ready(2 * MS)             # the controller's command of period 1 is missing
    hs.count_received("/bench/valve/k1/command")
    assert hs.ready(2 * MS)


@pytest.mark.parametrize(("topic", "counted"), [
    ("truth/joint_states", True), ("/bench/valve/k1/command", True),
    ("controller/status", False), ("estop", False), ("/diagnostics", False),
    ("internal/estop", False), ("internal/lockstep/clutch_plant", False),
])
def test_handshake_counts_period_topics_not_events(topic: str, counted: bool) -> None:
    assert counted_topic(topic) is counted


def test_handshake_message_text_is_checked() -> None:
    assert parse_message("done 123") == ("done", 123)
    with pytest.raises(ValueError, match="kind is not done, ready or join"):
        parse_message("finished 1")


def test_qos_table_is_reliable_data_with_the_latched_topics_transient_local() -> None:
    latched = {name for name, spec in QOS.items() if spec.latched}
    assert latched == {"status", "recorder_latched", "info", "estop_latched"}
    assert QOS["command"].depth >= 10 and QOS["bench"].depth >= 10
    assert command_range("valve/k1/command") == (0.0, 1.0)


def test_denormal_pressure_is_flushed_to_zero() -> None:
    _, p, _ = decode_fluid_pressure(encode_fluid_pressure(1, 1.687e-315))
    assert p == 0.0 and decode_fluid_pressure(encode_fluid_pressure(1, 2.5e-300))[1] == 2.5e-300


def test_denormals_are_flushed_alike_by_the_scalar_and_the_block_encoders() -> None:
    import numpy as np

    from clutch_twin.bag.bulk import FixedLayout
    from clutch_twin.bag.messages import JointStateEncoder, decode_joint_state

    enc = JointStateEncoder(["a", "b"])
    raw = enc.encode(5, [1e-320, -0.0], [], [2.0, -4e-310])
    _, _, pos, _, eff = decode_joint_state(raw)
    assert list(pos) == [0.0, 0.0] and str(pos[1]) == "-0.0" and list(eff) == [2.0, 0.0]
    layout = FixedLayout(lambda t, v: encode_fluid_pressure(t, v[0], v[1]), 2)
    rows = layout.encode_many(np.array([7]), np.array([[1.687e-315, -0.0]]))
    assert rows[0].tobytes() == encode_fluid_pressure(7, 1.687e-315, -0.0)
    assert decode_fluid_pressure(rows[0].tobytes())[1] == 0.0
