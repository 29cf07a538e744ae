"""The view's DDS subscriber node in this process: topics of other benches, state, commands.

A publisher node stands for a bench the view has never seen (clamp load,
accelerometer, plate stack) and for the nodes publishing ``/diagnostics``,
``controller/status`` and ``estop``; both nodes share an own rclpy Context on
the test's ROS domain (localhost discovery) and are destroyed at the end.
"""
from __future__ import annotations

import threading
import time
from typing import Any, Iterator

import pytest

from rosutil import ros_context, wait_until


@pytest.fixture
def view(ros_domain: int) -> Iterator[tuple[Any, Any, Any]]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from clutch_twin.view.live import ViewNode
    from clutch_twin.view.panels import ViewModel

    with ros_context(ros_domain) as context:
        model = ViewModel(window=10.0, rate=50.0)
        node = ViewNode(model, context=context, namespace="/bench", discovery_period=0.2)
        source = rclpy.create_node("fake_bench", context=context, namespace="/bench")
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(source)
        stop = threading.Event()

        def spin() -> None:
            while not stop.is_set():
                executor.spin_once(timeout_sec=0.05)

        thread = threading.Thread(target=spin, daemon=True)
        thread.start()
        try:
            yield model, node, source
        finally:
            stop.set()
            thread.join(timeout=5.0)
            executor.shutdown(timeout_sec=0)
            node.destroy_node()
            source.destroy_node()


def test_panels_follow_the_topics_of_any_bench(view: tuple[Any, Any, Any]) -> None:
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import Imu, JointState

    from clutch_twin.nodes.common import BENCH_QOS

    model, node, source = view
    clamp = source.create_publisher(WrenchStamped, "sensors/clamp_load/k1", BENCH_QOS)
    imu = source.create_publisher(Imu, "sensors/acceleration/housing", BENCH_QOS)
    plates = source.create_publisher(JointState, "truth/plates/k1", BENCH_QOS)
    n = 0

    def publish_until_shown() -> bool:
        nonlocal n
        n += 1
        stamp = source.get_clock().now().to_msg()
        w = WrenchStamped()
        w.header.stamp = stamp
        w.wrench.force.z = 1000.0 + n
        clamp.publish(w)
        a = Imu()
        a.header.stamp = stamp
        a.linear_acceleration.y = 9.81
        imu.publish(a)
        plates.publish(JointState(header=w.header, name=["piston", "gap_1"],
                                  position=[1e-3, 2e-4], velocity=[0.0, 0.0],
                                  effort=[500.0, 20.0]))
        with model.lock:
            ids = {p["id"] for p in model.panels_locked()}
        return {"clamp_load", "sensors/acceleration/housing",
                "truth/plates/k1#position"} <= ids
    assert wait_until(publish_until_shown, 30.0, interval=0.02)
    with model.lock:
        snap = model.snapshot_locked(0.0)
    labels = {p["id"]: [s["label"] for s in p["series"]] for p in snap["panels"]}
    assert labels["clamp_load"] == ["k1"]
    assert labels["sensors/acceleration/housing"] == ["x", "y", "z"]
    assert labels["truth/plates/k1#effort"] == ["gap_1", "piston"]
    assert all(s["stamped"] for p in snap["panels"] for s in p["series"])


def test_diagnostics_status_and_estop_reach_the_state(view: tuple[Any, Any, Any]) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from std_msgs.msg import Bool

    from clutch_twin.nodes.common import COMMAND_QOS, STATUS_QOS
    from clutch_twin.nodes.wiring import program_status

    model, node, source = view
    diag = source.create_publisher(DiagnosticArray, "/diagnostics", 10)
    status = source.create_publisher(DiagnosticStatus, "controller/status", STATUS_QOS)
    estop = source.create_publisher(Bool, "estop", COMMAND_QOS)
    array = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.WARN, name="solenoid_valve", message="2 overruns",
        hardware_id="solenoid_valve", values=[KeyValue(key="overruns", value="2")])])
    from rclpy.serialization import deserialize_message

    running = deserialize_message(program_status("engage", "running", 1, "engage k1", ""),
                                  DiagnosticStatus)

    def publish_until_seen() -> bool:
        diag.publish(array)
        status.publish(running)
        estop.publish(Bool(data=True))
        with model.lock:
            s = model.state.as_dict()
        return bool(s["diagnostics"] and s["program"] and s["estop"])
    assert wait_until(publish_until_seen, 30.0, interval=0.05)
    with model.lock:
        s = model.state.as_dict()
    assert s["diagnostics"]["solenoid_valve"]["level"] == 1
    assert s["diagnostics"]["solenoid_valve"]["values"] == {"overruns": "2"}
    assert (s["program"]["state"], s["program"]["step_name"]) == ("running", "engage k1")
    assert s["estop"]["active"] is True


def test_estop_command_publishes_and_a_missing_controller_is_reported(
        view: tuple[Any, Any, Any]) -> None:
    from std_msgs.msg import Bool

    from clutch_twin.nodes.common import COMMAND_QOS

    model, node, source = view
    got: list[bool] = []
    source.create_subscription(Bool, "estop", lambda m: got.append(m.data), COMMAND_QOS)
    assert wait_until(lambda: node.count_subscribers("estop") >= 2, 30.0)

    def sent() -> bool:
        node.command("estop")
        return True in got
    assert wait_until(sent, 30.0, interval=0.2)
    ok, message = node.command("start", timeout=0.5)
    assert not ok and message == "/bench/controller/start is not available " \
                                 "(is the controller running?)"
    with pytest.raises(ValueError, match="unknown command 'reboot'"):
        node.command("reboot")


def test_the_view_counts_what_the_bench_published_from_the_samples_it_took(
        view: tuple[Any, Any, Any]) -> None:
    from std_msgs.msg import Float64

    from clutch_twin.nodes.common import BENCH_QOS

    model, node, source = view
    pub = source.create_publisher(Float64, "motor/torque_limit", BENCH_QOS)
    topic = "/bench/motor/torque_limit"

    def first_taken() -> bool:
        pub.publish(Float64(data=1.0))
        return topic in node.stats()["published"] or node.taken > 0
    assert wait_until(first_taken, 30.0, interval=0.01)
    before = node.stats()["published"].get(topic, 0)
    for i in range(300):
        pub.publish(Float64(data=float(i)))
        time.sleep(0.001)
    # KEEP_LAST 1: the last message is taken in the end, so every one published counts
    assert wait_until(lambda: node.stats()["published"].get(topic, 0) - before >= 300, 30.0)
    stats = node.stats()
    assert stats["taken"] < stats["published"][topic]   # decimated: not every one was taken
