"""Safety of the DDS bench: estop, command watchdog, interlocks (issue 4, item 6).

The device nodes are composed in this process with a probe node
(:class:`test_ros_devices.ComposedBench`: own Context and ROS domain,
localhost discovery, everything destroyed at the end).  Reaction times are
checked on the truth streams, in device periods, not against the wall clock.
"""
from __future__ import annotations

import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool

from rosutil import wait_until
from test_ros_devices import COMMANDS, composed_bench, joint

RECORD = {"truth/joint_states": JointState, "truth/pressure/k1": FluidPressure,
          "estop": Bool, "controller/status": DiagnosticStatus}
PUBLISH = COMMANDS | {"controller/status": DiagnosticStatus}


def values(msg: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.values}


def engage_k1(bench) -> None:
    """Valve k1 open and the 300 N·m brake load on, held by the probe's heartbeat, until
    the engine drives the locked pack against the load."""
    bench.send("valve/k1/command", 1.0)
    bench.send("brake/current_command", 0.14)
    bench.wait_for("truth/pressure/k1", lambda m: m.fluid_pressure > 3.5e6)
    time.sleep(0.5)   # lock-up, brake torque up (0.1 s coil lag)
    bench.wait_for("truth/joint_states", lambda m: joint(m, "motor", "effort") > 100.0,
                   since=len(bench.msgs["truth/joint_states"]))


def test_estop_drains_the_valves_and_removes_motor_torque_at_once_and_release_resets() -> None:
    with composed_bench(record=RECORD, publish=PUBLISH) as bench:
        engage_k1(bench)
        valve = bench.node("solenoid_valve").valves["k1"]
        # from the last samples before the estop on
        n_truth = len(bench.msgs["truth/joint_states"]) - 1
        n_p = len(bench.msgs["truth/pressure/k1"]) - 1
        bench.send("estop", True, hold=False)
        bench.wait_for("truth/joint_states", lambda m: joint(m, "motor", "effort") <= 0.0,
                       since=n_truth)
        bench.wait_for("truth/pressure/k1", lambda m: m.fluid_pressure < valve.kiss_pressure,
                       since=n_p)
        time.sleep(0.1)
        truth = [m for _, m in bench.msgs["truth/joint_states"][n_truth:]]
        motor = [joint(m, "motor", "effort") for m in truth]
        i = next(i for i, e in enumerate(motor) if e <= 0.0)
        # from full drive torque to none between two samples (the drive's 10 ms torque lag
        # would take tens of periods), and no drive torque after
        assert i > 0 and motor[i - 1] > 50.0, motor[max(0, i - 5):i + 5]  # governed: ~100-150
        assert max(motor[i:]) <= 0.0
        pressure = [m.fluid_pressure for _, m in bench.msgs["truth/pressure/k1"][n_p:]]
        last_full = max(j for j, p in enumerate(pressure) if p > 3.5e6)
        first_open = next(j for j, p in enumerate(pressure) if p < valve.kiss_pressure)
        assert first_open - last_full <= 3, pressure[last_full:first_open + 1]
        # the pack lets go: friction torque down to oil drag within 50 ms of the stop.  The
        # plant removes the drive torque itself at once; the valve's drained clamp force
        # reaches it over DDS (internal/clamp_force), measured 3-36 periods later in the
        # composed real-time bench (until then the locked pack carries the brake's 36 N·m)
        k1 = [joint(m, "k1", "effort") for m in truth]
        big = max(j for j, e in enumerate(k1) if abs(e) > 20.0)
        assert big <= i + 50, k1[i:big + 1]
        assert valve.estopped and bench.node("drive_motor").motor.estopped

        n_p = len(bench.msgs["truth/pressure/k1"])
        bench.send("estop", False, hold=False)   # the held valve command acts again
        bench.wait_for("truth/pressure/k1", lambda m: m.fluid_pressure > 3.5e6, since=n_p)
        assert not valve.estopped and not bench.node("drive_motor").motor.estopped
        bench.release()


def _running(bench) -> None:
    bench.send("controller/status", DiagnosticStatus(
        name="external", message="running", hardware_id="test",
        values=[KeyValue(key="state", value="running")]), hold=False)


def _done(bench) -> None:
    bench.send("controller/status", DiagnosticStatus(
        name="external", message="done", hardware_id="test",
        values=[KeyValue(key="state", value="done")]), hold=False)


@pytest.mark.parametrize(("scenario", "trips"), [
    ("commands stop", True),
    ("status running, no command", True),
    ("status done after the commands", False),
    ("never armed", False),
])
def test_watchdog_trips_only_when_an_active_controller_goes_silent(scenario: str,
                                                                   trips: bool) -> None:
    watched = {"solenoid_valve", "drive_motor"}
    overrides = {n: {"watchdog_timeout": 0.15} for n in watched}
    with composed_bench(record=RECORD, publish=PUBLISH, overrides=overrides) as bench:
        bench.wait_for("truth/joint_states")
        if scenario in ("commands stop", "status done after the commands"):
            bench.send("valve/k1/command", 1.0)
            bench.send("brake/current_command", 0.1)
            bench.wait_for("truth/pressure/k1", lambda m: m.fluid_pressure > 3.5e6)
            bench.release()
            if scenario == "status done after the commands":
                _done(bench)
        elif scenario == "status running, no command":
            _running(bench)
        if trips:
            status = bench.wait_for("controller/status", lambda m: m.hardware_id in watched)
            assert status.level == DiagnosticStatus.ERROR and status.message == "aborted"
            reason = values(status)["reason"]
            assert reason.startswith("watchdog: no command for ") and reason.endswith(" s")
            assert float(reason.split()[-2]) >= 0.15
            bench.wait_for("estop", lambda m: m.data)
            assert wait_until(lambda: bench.node("solenoid_valve").valves["k1"].estopped, 5.0)
            assert bench.node("drive_motor").motor.estopped
        else:
            time.sleep(1.0)   # > 6 watchdog timeouts
            assert not [m for _, m in bench.msgs["controller/status"] if m.hardware_id in watched]
            assert not [m for _, m in bench.msgs["estop"] if m.data]
            assert not bench.node("solenoid_valve").estopped


@pytest.mark.parametrize(("node", "overrides", "commands", "reason"), [
    ("clutch_plant", {"interlock_temperature": 62.0},   # as test_bench_run: peak ~64-65 °C
     {"valve/k1/command": 1.0, "brake/current_command": 0.14},
     "plate over-temperature: pack k1 at "),
    ("clutch_plant", {"interlock_speed": 200.0}, {}, "over-speed: input shaft at "),
    ("powder_brake", {"max_slip_power": 1000.0, "overpower_trip_time": 0.05},
     {"brake/current_command": 0.14}, "brake slip power "),
], ids=["plate-over-temperature", "over-speed", "brake-slip-power"])
def test_interlock_trips_the_bench_and_says_why(node: str, overrides: dict, commands: dict,
                                                reason: str) -> None:
    with composed_bench(record=RECORD, publish=PUBLISH, overrides={node: overrides}) as bench:
        bench.wait_for("truth/joint_states")
        for topic, value in commands.items():
            bench.send(topic, value)
        status = bench.wait_for("controller/status", lambda m: m.hardware_id == node)
        assert status.level == DiagnosticStatus.ERROR and status.message == "aborted"
        assert values(status)["state"] == "aborted"
        assert values(status)["reason"].startswith(reason), values(status)
        bench.wait_for("estop", lambda m: m.data)
        valves = bench.node("solenoid_valve").valves
        assert wait_until(lambda: all(v.estopped for v in valves.values()), 5.0)
        assert bench.node(node).trip_reason == values(status)["reason"]
        # one trip per node: the estop suspends the interlocks
        time.sleep(0.3)
        assert len([m for _, m in bench.msgs["controller/status"] if m.hardware_id == node]) == 1
        bench.release()
