"""Controllers of the DDS bench: a plain rclpy script, and the controller node (issue 4, 4 and 8).

The bench devices are composed in this process
(:class:`test_ros_devices.ComposedBench`: own Context and ROS domain,
localhost discovery); the external controller is a plain rclpy node on a
second Context -- another DDS participant, as a controller process would be
-- that uses nothing but the topic contract (and the latched
``internal/bench_info`` for the pack ratio).
"""
from __future__ import annotations

import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger

from clutch_twin.nodes.common import COMMAND_QOS
from clutch_twin.nodes.wiring import INFO_QOS, parse_bench_info
from rosutil import REPO, ros_context, wait_until
from test_ros_devices import DEVICES, composed_bench, joint

ENGAGE = REPO / "config" / "programs" / "engage.yaml"

SHORT = """\
name: short_engage
limits: {max_plate_temperature: 300.0, max_slip_time: 8.0, lock_threshold: 1.0}
steps:
  - name: spin up
    set: {motor_speed: 230.38, brake_current: 0.0, valve: {k1: 0.0}}
    wait: {time: 0.3}
  - name: engage k1
    set: {valve: {k1: 1.0}, brake_current: 0.14}
    wait: {time: 30.0}
"""


def values(msg: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.values}


def test_plain_rclpy_script_engages_k1_through_the_topic_contract() -> None:
    record = {"truth/joint_states": JointState}
    with composed_bench(record=record) as bench, ros_context(bench.domain) as context:
        node = rclpy.create_node("external_controller", context=context, namespace="/bench")
        executor = SingleThreadedExecutor(context=context)
        try:
            latest: dict[str, float] = {}
            ratio: list[float] = []
            node.create_subscription(DiagnosticStatus, "internal/bench_info",
                                     lambda m: ratio.append(parse_bench_info(m).ratios["k1"]),
                                     INFO_QOS)
            for side in ("input", "output"):
                # a best-effort (sensor-data) subscriber connects to the reliable publishers
                node.create_subscription(
                    JointState, f"sensors/torque_speed/{side}",
                    lambda m, s=side: latest.update({s: m.velocity[0]}), qos_profile_sensor_data)
            node.create_subscription(FluidPressure, "sensors/pressure/k1", lambda m: latest.update(
                {"p": m.fluid_pressure}), qos_profile_sensor_data)
            pubs = {t: node.create_publisher(Float64, t, COMMAND_QOS)
                    for t in ("valve/k1/command", "motor/speed_command", "brake/current_command")}
            commands = {"motor/speed_command": 230.38, "brake/current_command": 0.14,
                        "valve/k1/command": 1.0}
            executor.add_node(node)

            slips: list[float] = []
            deadline = time.monotonic() + 30.0
            next_send = 0.0
            while time.monotonic() < deadline:
                if time.monotonic() >= next_send:      # commands at 50 Hz: the watchdog's heartbeat
                    for topic, value in commands.items():
                        pubs[topic].publish(Float64(data=value))
                    next_send = time.monotonic() + 0.02
                executor.spin_once(timeout_sec=0.005)
                if ratio and "input" in latest and "output" in latest:
                    slips.append(latest["input"] - ratio[-1] * latest["output"])
                    if abs(slips[-1]) < 1.0 and latest.get("p", 0.0) > 3.0e6:
                        break
            assert ratio == [2.0]
            assert slips and max(slips) > 50.0, "k1 never slipped"
            assert abs(slips[-1]) < 1.0, f"no lock-up within 30 s (last slip {slips[-1]:.2f})"
        finally:
            executor.shutdown()
            node.destroy_node()
        # the truth agrees: k1 locked and carries the load (300 N·m / ratio 2)
        truth = bench.msgs["truth/joint_states"][-1][1]
        assert abs(joint(truth, "k1", "velocity")) < 2.0
        assert not bench.node("solenoid_valve").estopped


def test_controller_node_runs_the_engage_program_to_done() -> None:
    record = {"controller/status": DiagnosticStatus, "valve/k1/command": Float64,
              "truth/joint_states": JointState}
    overrides = {"controller": {"program": str(ENGAGE)}}
    with composed_bench([*DEVICES, "controller"], record=record, overrides=overrides) as bench:
        final = bench.wait_for("controller/status", lambda m: m.message in ("done", "aborted"),
                               timeout=40.0)
        assert final.message == "done", values(final)
        assert final.name == "engage" and final.hardware_id == "controller"
        assert final.level == DiagnosticStatus.OK
        steps = []
        for _, m in bench.msgs["controller/status"]:
            if m.hardware_id == "controller" and m.message == "running":
                if not steps or steps[-1] != values(m)["step_name"]:
                    steps.append(values(m)["step_name"])
        assert steps == ["spin up", "engage k1", "locked"]
        assert values(final) == {"step": "2", "step_name": "locked", "state": "done",
                                 "reason": ""}
        valve = [m.data for _, m in bench.msgs["valve/k1/command"]]
        assert valve[0] == 0.0 and valve[-1] == 1.0
        truth = bench.msgs["truth/joint_states"][-1][1]
        assert abs(joint(truth, "k1", "velocity")) < 1.0
        assert joint(truth, "k1", "effort") == pytest.approx(150.0, rel=0.05)  # 300 N·m / 2
        controller = bench.node("controller")
        assert controller.state == "done" and not bench.node("solenoid_valve").estopped


@pytest.mark.parametrize(("how", "reason"), [
    ("abort service", "abort service"),
    ("estop", "estop"),
    # the launcher publishes its e-stop and the cause together; taken in this order, the
    # controller keeps the cause
    ("estop, then its cause", "launcher: node powder_brake died (exit code -9) (estop)"),
    ("device trip", "clutch_plant: plate over-temperature: pack k1 at 351.0 °C > 350 °C"),
])
def test_controller_started_by_service_aborts_to_the_safe_state(tmp_path: Path, how: str,
                                                                reason: str) -> None:
    program = tmp_path / "short.yaml"
    program.write_text(SHORT, encoding="utf-8")
    record = {"controller/status": DiagnosticStatus, "valve/k1/command": Float64,
              "motor/speed_command": Float64, "brake/current_command": Float64}
    overrides = {"controller": {"program": str(program), "autostart": False}}
    publish = {"estop": Bool, "controller/status": DiagnosticStatus}
    with composed_bench([*DEVICES, "controller"], record=record, overrides=overrides,
                        publish=publish) as bench:
        controller = bench.node("controller")
        assert wait_until(lambda: controller.ready, 10.0)
        client_start = bench.probe.create_client(Trigger, "controller/start")
        client_abort = bench.probe.create_client(Trigger, "controller/abort")

        def call(client) -> Trigger.Response:
            assert client.wait_for_service(10.0)
            future = client.call_async(Trigger.Request())
            assert wait_until(future.done, 10.0)
            return future.result()

        time.sleep(0.3)
        assert controller.state == "idle" and not bench.msgs["valve/k1/command"]
        response = call(client_start)
        assert response.success, response.message
        bench.wait_for("controller/status", lambda m: values(m).get("step_name") == "engage k1")
        assert not call(client_start).success        # already running
        if how == "abort service":
            assert call(client_abort).success
        elif how.startswith("estop"):
            bench.send("estop", True, hold=False)
        if how == "estop, then its cause":
            bench.wait_for("controller/status", lambda m: m.hardware_id == "controller"
                           and m.message == "aborted")
            bench.send("controller/status", DiagnosticStatus(
                level=DiagnosticStatus.ERROR, message="aborted", hardware_id="launcher",
                values=[KeyValue(key="state", value="aborted"),
                        KeyValue(key="reason", value="node powder_brake died (exit code -9)")]),
                hold=False)
        elif how == "device trip":
            bench.send("controller/status", DiagnosticStatus(
                level=DiagnosticStatus.ERROR, message="aborted", hardware_id="clutch_plant",
                values=[KeyValue(key="state", value="aborted"),
                        KeyValue(key="reason", value=reason.split(": ", 1)[1])]), hold=False)
        final = bench.wait_for("controller/status", lambda m: m.hardware_id == "controller"
                               and m.message == "aborted" and values(m)["reason"] == reason)
        assert final.level == DiagnosticStatus.ERROR
        assert values(final)["reason"] == reason
        # safe state: valves 0, motor speed 0, the brake keeps its current
        bench.wait_for("valve/k1/command", lambda m: m.data == 0.0,
                       since=len(bench.msgs["valve/k1/command"]) - 1)
        assert bench.msgs["motor/speed_command"][-1][1].data == 0.0
        assert bench.msgs["brake/current_command"][-1][1].data == pytest.approx(0.14)
        n = len(bench.msgs["valve/k1/command"])
        time.sleep(0.3)   # no heartbeat after the end
        assert len(bench.msgs["valve/k1/command"]) == n
