"""E-stop and watchdog that hold with every device in a process of its own (issue 9, item 5).

``ros2 topic pub --once /bench/estop std_msgs/msg/Bool '{data: true}'`` publishes with the
default QoS (reliable, volatile) as soon as ONE subscription matched, then exits after
0.1 s: :data:`ONE_SHOT` does exactly that.  Every device must stop, every time, and a device
started while the stop is active must come up stopped.  Each node's stop state is read from
its ``/diagnostics`` (value ``estop``), which it publishes on every change.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Bool

from clutch_twin.launcher import launch
from clutch_twin.nodes.table import device_specs
from rosutil import REPO, ros_context, spin_until
from test_ros_lockstep import HMCVT

DEVICES = [s.executable for s in device_specs()]
#: the devices with a safe state (they report ``estop`` on /diagnostics); the sensors have none
STOPPING = ("solenoid_valve", "drive_motor", "clutch_plant", "powder_brake")

#: what `ros2 topic pub --once` does: publish once the first subscription matched, keep
#: alive 0.1 s, exit (argv: true|false, subscriptions to wait for)
ONE_SHOT = """\
import sys, time
import rclpy
from std_msgs.msg import Bool
rclpy.init()
node = rclpy.create_node("oneshot_pub", namespace="/bench")
pub = node.create_publisher(Bool, "estop", 10)
end = time.monotonic() + 60
while pub.get_subscription_count() < int(sys.argv[2]) and time.monotonic() < end:
    time.sleep(0.001)
pub.publish(Bool(data=sys.argv[1] == "true"))
time.sleep(0.1)
node.destroy_node()
rclpy.shutdown()
"""


class Health:
    """The latest /diagnostics values per node, from a probe in this process."""

    def __init__(self, context) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.node = rclpy.create_node("estop_probe", context=context, namespace="/bench")
        self.values: dict[str, dict[str, str]] = {}
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 100)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def _on(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self.values[st.hardware_id] = {kv.key: kv.value for kv in st.values}

    def wait(self, predicate, timeout: float = 30.0) -> bool:
        return spin_until(self.executor, predicate, timeout)

    def estop(self, node: str) -> str | None:
        return self.values.get(node, {}).get("estop")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def start_device(processes, exe: str):
    return processes.node(f"clutch_twin.nodes.{exe}", "-r", "__ns:=/bench", "--params-file",
                          str(HMCVT), name=exe)


def test_one_shot_estop_stops_every_device_process_every_time_and_a_late_device_starts_stopped(
        processes, ros_domain: int, tmp_path: Path) -> None:
    script = tmp_path / "oneshot.py"
    script.write_text(ONE_SHOT, encoding="utf-8")
    procs = {exe: start_device(processes, exe) for exe in DEVICES}
    with ros_context(ros_domain) as context:
        health = Health(context)
        try:
            assert health.wait(lambda: all(health.estop(d) == "False" for d in STOPPING), 90), \
                health.values
            for cycle in range(3):
                oneshot = processes.start(["python", str(script), "true", "1"], "oneshot")
                assert health.wait(lambda: all(health.estop(d) == "True" for d in STOPPING)), \
                    f"cycle {cycle}: {[(d, health.estop(d)) for d in STOPPING]}"
                assert oneshot.wait(60) == 0
                if cycle == 1:
                    # a device (re)started during the stop comes up stopped (latched state)
                    assert processes.interrupt(procs["drive_motor"]) == 0
                    health.values.pop("drive_motor", None)
                    procs["drive_motor"] = start_device(processes, "drive_motor")
                    assert health.wait(lambda: health.estop("drive_motor") == "True", 90), \
                        health.values.get("drive_motor")
                # the release is never repeated by the devices: send it to every subscription
                release = processes.start(["python", str(script), "false",
                                           str(len(STOPPING))], "release")
                assert health.wait(lambda: all(health.estop(d) == "False" for d in STOPPING)), \
                    f"cycle {cycle}: {[(d, health.estop(d)) for d in STOPPING]}"
                assert release.wait(60) == 0
            for exe, proc in procs.items():
                assert proc.poll() is None, processes.log(proc)
            # nodes without a safe state do not pretend to have one
            assert "estop" not in health.values["pressure_sensor"]
        finally:
            health.close()


SLOW_PROGRAM = """\
name: hold_then_engage
description: 4 s at speed (CLI tools start meanwhile), then k1 engages for 0.2 s
steps:
  - name: spin up
    set: {motor_speed: 230.38, brake_current: 0.0, valve: {k1: 0.0}}
    wait: {time: 4.0}
  - name: engage k1
    set: {valve: {k1: 1.0}, brake_current: 0.14}
    wait: {time: 0.2}
"""

#: a ros2 CLI tool starting up: a new rclpy participant that discovers the graph and leaves
CLI_TOOL = """\
import time
import rclpy
rclpy.init()
node = rclpy.create_node("cli_tool_%d" % int(time.monotonic_ns() % 1000000))
end = time.monotonic() + 1.0
while time.monotonic() < end:
    node.get_topic_names_and_types()
    time.sleep(0.05)
node.destroy_node()
rclpy.shutdown()
"""


def test_starting_cli_tools_during_a_program_does_not_trip_the_watchdog(
        processes, ros_env: dict[str, str], tmp_path: Path) -> None:
    program = tmp_path / "hold.yaml"
    program.write_text(SLOW_PROGRAM, encoding="utf-8")
    tool = tmp_path / "tool.py"
    tool.write_text(CLI_TOOL, encoding="utf-8")
    done = threading.Event()

    def storm() -> None:   # three rclpy processes at a time, again and again, during the run
        while not done.is_set():
            tools = [processes.start(["python", str(tool)], "cli") for _ in range(3)]
            for t in tools:
                t.wait(60)
    thread = threading.Thread(target=storm, daemon=True)
    thread.start()
    try:
        code = launch(HMCVT, program, extra_env=ros_env, startup_timeout=120,
                      log_dir=tmp_path / "logs")   # the default 0.2 s watchdog
    finally:
        done.set()
        thread.join(120)
    logs = "\n".join(p.read_text()[-1500:] for p in sorted((tmp_path / "logs").glob("*.log")))
    assert code == 0, logs
    assert "tripped" not in logs


def test_abort_on_a_program_that_is_not_running_answers_failure_and_keeps_its_state(
        tmp_path: Path) -> None:
    from std_srvs.srv import Trigger

    from test_ros_devices import composed_bench
    from test_ros_lockstep import PROGRAM

    program = tmp_path / "short.yaml"
    program.write_text(PROGRAM, encoding="utf-8")
    overrides = {"controller": {"program": str(program)}}
    with composed_bench([*DEVICES, "controller"], overrides=overrides) as bench:
        controller = bench.node("controller")
        client = bench.probe.create_client(Trigger, "controller/abort")
        assert client.wait_for_service(timeout_sec=30.0)

        def call() -> Trigger.Response:
            future = client.call_async(Trigger.Request())
            deadline = time.monotonic() + 30.0
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.02)
            assert future.done(), "no answer from controller/abort"
            return future.result()
        deadline = time.monotonic() + 60.0
        while controller.state != "done" and time.monotonic() < deadline:
            time.sleep(0.05)
        assert controller.state == "done"
        answer = call()
        assert not answer.success and "not running (done)" in answer.message
        assert controller.state == "done"
