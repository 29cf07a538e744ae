"""Device nodes over DDS: contract topics, hold until start, a valve engaging a pack, bad input.

Each test composes the nodes it needs in this process
(:func:`clutch_twin.nodes.table.build_nodes`) with a probe node of its own,
all spun by one executor in a background thread, on an rclpy Context and a
ROS domain of its own with localhost-only discovery (DESIGN §5).  Every node
is destroyed and the context shut down, whatever the test's outcome.
:class:`ComposedBench` is also used by test_ros_safety.py and
test_ros_external_controller.py.
"""
from __future__ import annotations

import contextlib
import math
import threading
import time
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool, Float64

from clutch_twin.bag.topics import bench_topics
from clutch_twin.nodes.common import COMMAND_QOS, message_class
from clutch_twin.nodes.table import build_nodes, device_specs
from clutch_twin.nodes.wiring import INFO_QOS
from rosutil import REPO, reserve_domain, ros_context, wait_until

CONFIG = REPO / "config" / "hmcvt.yaml"
DEVICES = [s.executable for s in device_specs()]
PACKS = ["k1", "k2"]
#: reliable and deep: the probe misses no 1 kHz sample
PROBE_QOS = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
HEARTBEAT = 0.02  # s; the probe re-sends held commands at 50 Hz (the watchdog's heartbeat)


def make_executor(context: Any) -> Any:
    """rclpy's EventsExecutor (the composed bench holds 1 kHz on it; the
    SingleThreadedExecutor saturates a core with it)."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context)


class ComposedBench:
    """Nodes of the table plus a probe node, spun by one executor in a background thread.

    ``record``: ``{topic: message class}`` the probe subscribes to (relative
    names, namespace ``/bench``); ``msgs[topic]`` collects ``(receive time
    [s], message)``.  :meth:`send` publishes a command once and, with
    ``hold``, again every :data:`HEARTBEAT` s until :meth:`release`.
    """

    def __init__(self, context: Any, executables: Sequence[str],
                 overrides: Mapping[str, Mapping[str, Any]] | None = None,
                 record: Mapping[str, type] | None = None,
                 publish: Mapping[str, type] | None = None,
                 config: Path | None = CONFIG) -> None:
        self.context = context
        self.nodes: list[Any] = []
        self.probe: Any = None
        self.executor: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.msgs: dict[str, list[tuple[float, Any]]] = {}
        self.held: dict[str, Any] = {}
        self.domain: int | None = None
        try:
            self.nodes = build_nodes(config, context, executables=executables,
                                     overrides=overrides)
            self.probe = rclpy.create_node("test_probe", context=context, namespace="/bench")
            for topic, cls in (record or {}).items():
                self.msgs[topic] = []
                qos = INFO_QOS if topic == "internal/bench_info" else PROBE_QOS
                self.probe.create_subscription(cls, topic, self._recorder(topic), qos)
            self.pubs = {t: self.probe.create_publisher(cls, t, COMMAND_QOS)
                         for t, cls in (publish or {}).items()}
            self.probe.create_timer(HEARTBEAT, self._heartbeat)
            self.executor = make_executor(context)
            for node in [*self.nodes, self.probe]:
                self.executor.add_node(node)
            self._thread = threading.Thread(target=self._spin, daemon=True)
            self._thread.start()
        except BaseException:
            self.close()
            raise

    def _recorder(self, topic: str) -> Any:
        out = self.msgs[topic]

        def on_msg(msg: Any) -> None:
            out.append((time.monotonic(), msg))
        return on_msg

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def _heartbeat(self) -> None:
        with self._lock:
            held = list(self.held.items())
        for topic, msg in held:
            self.pubs[topic].publish(msg)

    # ------------------------------------------------------------------ api
    def node(self, name: str) -> Any:
        return next(n for n in self.nodes if n.get_name() == name)

    def send(self, topic: str, value: Any, hold: bool = True) -> None:
        """Publish ``value`` (a message, or the ``data`` of one) on ``topic`` once, and keep
        re-sending it if ``hold``."""
        cls = self.pubs[topic].msg_type
        msg = value if isinstance(value, cls) else cls(data=value)
        with self._lock:
            if hold:
                self.held[topic] = msg
            else:
                self.held.pop(topic, None)
        self.pubs[topic].publish(msg)

    def release(self) -> None:
        """Stop re-sending every held command."""
        with self._lock:
            self.held.clear()

    def wait_for(self, topic: str, predicate: Any = lambda m: True, timeout: float = 20.0,
                 since: int = 0) -> Any:
        """The first message on ``topic`` (from index ``since``) for which ``predicate`` holds."""
        found: list[Any] = []

        def check() -> bool:
            for _, m in self.msgs[topic][since:]:
                if predicate(m):
                    found.append(m)
                    return True
            return False
        assert wait_until(check, timeout), (
            f"no matching message on {topic} within {timeout} s "
            f"({len(self.msgs[topic])} received)")
        return found[0]

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(10.0)
        if self.executor is not None:
            self.executor.shutdown()
        if self.probe is not None:
            self.probe.destroy_node()
        for node in reversed(self.nodes):
            node.destroy_node()
        self.nodes = []


@contextlib.contextmanager
def composed_bench(executables: Sequence[str] = DEVICES, **kwargs: Any) -> Iterator[ComposedBench]:
    """A :class:`ComposedBench` on a domain and context of its own; always torn down."""
    with reserve_domain() as domain, ros_context(domain) as context:
        bench = ComposedBench(context, executables, **kwargs)
        bench.domain = domain
        try:
            yield bench
        finally:
            bench.close()


def stamp_ns(msg: Any) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def joint(msg: JointState, name: str, field: str) -> float:
    return getattr(msg, field)[list(msg.name).index(name)]


COMMANDS = {f"valve/{k}/command": Float64 for k in PACKS} | {
    "motor/speed_command": Float64, "motor/torque_limit": Float64,
    "brake/current_command": Float64, "estop": Bool}

#: what each device node publishes (relative name -> type), DESIGN §3 plus the internal wiring
PUBLISHED = {
    "solenoid_valve": {"truth/pressure/k1": "sensor_msgs/msg/FluidPressure",
                       "truth/pressure/k2": "sensor_msgs/msg/FluidPressure",
                       "internal/clamp_force": "sensor_msgs/msg/JointState",
                       "estop": "std_msgs/msg/Bool",
                       "controller/status": "diagnostic_msgs/msg/DiagnosticStatus"},
    "drive_motor": {"internal/motor_torque": "sensor_msgs/msg/JointState",
                    "estop": "std_msgs/msg/Bool",
                    "controller/status": "diagnostic_msgs/msg/DiagnosticStatus"},
    "clutch_plant": {"truth/joint_states": "sensor_msgs/msg/JointState",
                     "truth/temperature/k1": "sensor_msgs/msg/Temperature",
                     "truth/temperature/k2": "sensor_msgs/msg/Temperature",
                     "internal/bench_info": "diagnostic_msgs/msg/DiagnosticStatus",
                     "internal/estop": "std_msgs/msg/Bool",
                     "estop": "std_msgs/msg/Bool",
                     "controller/status": "diagnostic_msgs/msg/DiagnosticStatus"},
    "powder_brake": {"internal/brake_torque": "sensor_msgs/msg/JointState",
                     "estop": "std_msgs/msg/Bool",
                     "controller/status": "diagnostic_msgs/msg/DiagnosticStatus"},
    "torque_speed_sensor": {"sensors/torque_speed/input": "sensor_msgs/msg/JointState",
                            "sensors/torque_speed/output": "sensor_msgs/msg/JointState"},
    "pressure_sensor": {"sensors/pressure/k1": "sensor_msgs/msg/FluidPressure",
                        "sensors/pressure/k2": "sensor_msgs/msg/FluidPressure"},
    "temperature_sensor": {"sensors/temperature/k1": "sensor_msgs/msg/Temperature",
                           "sensors/temperature/k2": "sensor_msgs/msg/Temperature"},
}

for _published in PUBLISHED.values():   # every node reports its health
    _published["/diagnostics"] = "diagnostic_msgs/msg/DiagnosticArray"

#: the periodic bench topics of DESIGN §3 (the probe records them all)
PERIODIC = {s.name: message_class(s.msgtype) for s in bench_topics(PACKS)
            if s.direction in ("sensor", "truth")}


# ---------------------------------------------------------------------- tests


def test_every_device_node_publishes_its_contract_topics_with_their_types() -> None:
    record = dict(PERIODIC) | {"internal/bench_info": DiagnosticStatus}
    with composed_bench(record=record) as bench:
        for topic in PERIODIC:
            bench.wait_for(topic)
        info = bench.wait_for("internal/bench_info")
        graph = bench.probe
        for name, expected in PUBLISHED.items():
            assert wait_until(lambda: len(graph.get_publisher_names_and_types_by_node(
                name, "/bench")) >= len(expected), 10.0), name
            got = {t.removeprefix("/bench/"): types for t, types in
                   graph.get_publisher_names_and_types_by_node(name, "/bench")
                   if not t.startswith("/rosout") and "/parameter_events" not in t}
            assert got == {t: [ty] for t, ty in expected.items()}, name
        for topic in PERIODIC:
            for info_ in graph.get_publishers_info_by_topic(f"/bench/{topic}"):
                assert info_.qos_profile.reliability == ReliabilityPolicy.RELIABLE, topic
                assert info_.qos_profile.durability == DurabilityPolicy.VOLATILE, topic

        truth = bench.msgs["truth/joint_states"][-1][1]
        assert list(truth.name) == ["motor", "input_shaft", "output_shaft", "brake", "k1", "k2"]
        assert len(truth.position) == len(truth.velocity) == len(truth.effort) == 6
        for side in ("input", "output"):
            msg = bench.msgs[f"sensors/torque_speed/{side}"][-1][1]
            assert list(msg.name) == [f"{side}_shaft"] and len(msg.velocity) == 1
            assert len(msg.effort) == 1 and len(msg.position) == 0
        # the engine governs at 2200 r/min, k1 slips at its initial 1000 r/min
        assert joint(truth, "input_shaft", "velocity") == pytest.approx(230.4, abs=5.0)
        assert joint(truth, "k1", "velocity") > 50.0
        assert bench.msgs["truth/temperature/k1"][-1][1].temperature == pytest.approx(60.0, abs=1)
        assert bench.msgs["sensors/temperature/k1"][-1][1].temperature == pytest.approx(60, abs=6)
        values = {kv.key: kv.value for kv in info.values}
        assert values == {"packs": "k1,k2", "ratio.k1": "2.0", "ratio.k2": "1.5",
                          "device_period": "0.001", "at.motor_torque": "motor"}
        # truth samples are stamped one device period apart
        stamps = [stamp_ns(m) for _, m in bench.msgs["truth/joint_states"][-200:]]
        assert {b - a for a, b in zip(stamps, stamps[1:])} == {1_000_000}


def test_valve_command_raises_truth_pressure_and_engages_the_pack() -> None:
    record = {"truth/pressure/k1": FluidPressure, "sensors/pressure/k1": FluidPressure,
              "truth/joint_states": JointState}
    with composed_bench(record=record, publish=COMMANDS) as bench:
        first = bench.wait_for("truth/joint_states")
        assert joint(first, "k1", "effort") == pytest.approx(0.0, abs=5.0)  # open: drag only
        kiss = bench.node("solenoid_valve").valves["k1"].kiss_pressure
        bench.send("valve/k1/command", 1.0)
        bench.wait_for("truth/pressure/k1", lambda m: m.fluid_pressure > 3.5e6)
        bench.wait_for("sensors/pressure/k1", lambda m: m.fluid_pressure > 3.5e6)
        engaged = bench.wait_for("truth/joint_states", lambda m: joint(m, "k1", "effort") > 300)
        assert bench.node("solenoid_valve").valves["k1"].pressure > kiss
        # k2 stays drained and open
        assert bench.node("solenoid_valve").valves["k2"].pressure == 0.0
        assert abs(joint(engaged, "k2", "effort")) < 10.0


@pytest.mark.parametrize("trigger", ["command", "status running"])
def test_devices_hold_the_initial_state_until_the_bench_starts(trigger: str) -> None:
    record = {"truth/joint_states": JointState}
    publish = COMMANDS | {"controller/status": DiagnosticStatus}
    with composed_bench(record=record, publish=publish) as bench:
        bench.wait_for("truth/joint_states")
        # a few hundred held periods (bounded wait: the composed bench is one Python thread
        # at 1 kHz and may run slower than real time while other processes take the cores)
        deadline = time.monotonic() + 10.0
        while len(bench.msgs["truth/joint_states"]) < 300 and time.monotonic() < deadline:
            time.sleep(0.05)
        held = [m for _, m in bench.msgs["truth/joint_states"]]
        assert len(held) >= 300
        # t = 0 of `clutch-twin run`: 2200 r/min, k1 slipping at 1000 r/min, nothing moves on
        assert {tuple(m.position) for m in held} == {tuple(held[0].position)}
        assert {tuple(m.velocity) for m in held} == {tuple(held[0].velocity)}
        assert joint(held[0], "input_shaft", "velocity") == pytest.approx(230.383)
        assert joint(held[0], "k1", "velocity") == pytest.approx(104.720)
        assert not any(bench.node(n).bench_started for n in DEVICES)
        n = len(bench.msgs["truth/joint_states"])
        if trigger == "command":
            bench.send("motor/speed_command", 230.38)
        else:
            bench.send("controller/status", DiagnosticStatus(
                name="external", message="running", hardware_id="test",
                values=[KeyValue(key="state", value="running")]), hold=False)
        moved = bench.wait_for("truth/joint_states", lambda m: m.position[0] != held[0].position[0],
                               since=n)
        assert moved.position[0] > held[0].position[0]    # the input shaft turns
        stepping = ["solenoid_valve", "drive_motor", "clutch_plant", "powder_brake"]
        assert wait_until(lambda: all(bench.node(k).bench_started for k in stepping), 5.0)
        bench.release()


BAD_VALUES = [math.nan, math.inf, -math.inf, -1.0, 7.0]


@pytest.mark.parametrize(("topic", "values"), [
    ("valve/k1/command", BAD_VALUES),
    ("motor/speed_command", [math.nan, math.inf]),
    ("brake/current_command", [math.nan, -1.0, math.inf]),
    ("motor/torque_limit", [-1.0, math.nan]),
], ids=["valve", "motor-speed", "brake-current", "torque-limit"])
def test_bad_command_values_are_rejected_and_counted_without_effect(
        topic: str, values: list[float]) -> None:
    owner = {"valve": "solenoid_valve", "motor": "drive_motor", "brake": "powder_brake"}[
        topic.split("/")[0]]
    record = {"truth/joint_states": JointState}
    with composed_bench(record=record, publish=COMMANDS,
                        overrides={n: {"watchdog_timeout": 60.0} for n in DEVICES}) as bench:
        bench.wait_for("truth/joint_states")
        node = bench.node(owner)
        before = {k: v for k, v in vars(node).items() if k in ("commands", "speed_command",
                                                               "torque_limit", "current")}
        before = {k: dict(v) if isinstance(v, dict) else v for k, v in before.items()}
        for value in values:
            bench.send(topic, value, hold=False)
        assert wait_until(lambda: node.rejector.rejected.get(topic, 0) == len(values), 10.0), \
            node.rejector.rejected
        after = {k: dict(v) if isinstance(v, dict) else v for k, v in vars(node).items()
                 if k in before}
        assert after == before
        n = len(bench.msgs["truth/joint_states"])
        bench.wait_for("truth/joint_states", since=n + 50)   # the bench keeps running
        assert node.watchdog is None or not node.watchdog.armed  # bad values are no heartbeat


def test_undecodable_internal_and_truth_buffers_are_rejected_without_crashing() -> None:
    record = {"truth/joint_states": JointState}
    with composed_bench(record=record) as bench:
        bench.wait_for("truth/joint_states")
        internal = bench.probe.create_publisher(JointState, "internal/motor_torque", COMMAND_QOS)
        truth = bench.probe.create_publisher(JointState, "truth/joint_states", COMMAND_QOS)
        plant, motor = bench.node("clutch_plant"), bench.node("drive_motor")
        assert wait_until(lambda: internal.get_subscription_count() >= 1
                          and truth.get_subscription_count() >= 3, 10.0)
        # the plant holds only the latest internal sample, so a bad one may be superseded
        # by the drive's next one before it is taken: publish until it is counted
        for pub, node, topic, msg in [
                (internal, plant, "internal/motor_torque", b"\x00\x01\x00\x00\x07"),
                (internal, plant, "internal/motor_torque",
                 JointState(name=["motor"], effort=[math.nan])),
                (truth, motor, "truth/joint_states",
                 JointState(name=["somewhere_else"], velocity=[1.0]))]:
            count = node.rejector.rejected.get(topic, 0)

            def counted() -> bool:
                pub.publish(msg)
                return node.rejector.rejected.get(topic, 0) > count
            assert wait_until(counted, 10.0, interval=0.01), topic
        n = len(bench.msgs["truth/joint_states"])
        bench.wait_for("truth/joint_states", since=n + 50)   # the bench keeps running
        assert math.isfinite(plant.motor_torque)


def test_torque_speed_sensor_node_measures_the_inertia_its_params_place_it_on() -> None:
    """``torque_speed_sensor.input_at`` moves the DDS sensor as it moves the in-process one:
    the input sensor placed on ``output_shaft`` reads the output speed (initial state held:
    (2200 - 1000) r/min / ratio 2 = 62.8 rad/s), still published as joint ``input_shaft``."""
    record = {"sensors/torque_speed/input": JointState, "truth/joint_states": JointState}
    with composed_bench(["clutch_plant", "torque_speed_sensor"], record=record,
                        overrides={"torque_speed_sensor": {"input_at": "output_shaft"}}) as bench:
        truth = bench.wait_for("truth/joint_states")
        w_out = joint(truth, "output_shaft", "velocity")
        assert w_out == pytest.approx(62.83, abs=0.5)
        msg = bench.wait_for("sensors/torque_speed/input",
                             lambda m: abs(m.velocity[0] - w_out) < 0.01 * w_out)
        assert list(msg.name) == ["input_shaft"]
