"""The view's DDS subscriber node: the running bench's topics into a :class:`ViewModel`.

Node ``view`` in the bench namespace (``/bench``).  Every ``discovery_period``
it looks at the ROS graph and subscribes to each new topic of the namespace
(``internal/*`` excluded), so the panels follow the bench that runs.

Cost: an rclpy callback per message would cost a third of a core per 1 kHz
topic (DESIGN §3).  Every subscription of the view is therefore in a callback
group no executor runs (and without QoS event handlers, so it adds nothing to
a wait set), and one thread of the node takes the messages at ``rate``
(50 Hz): the data topics are BEST_EFFORT with KEEP_LAST 1, so the middleware
keeps overwriting one sample and Python takes (and decodes) the newest one of
each topic per poll -- decimation by sampling, before deserialising;
``estop``, ``controller/status`` and ``/diagnostics``
(diagnostic_msgs/DiagnosticArray, whether or not a node publishes it yet) are
low-rate state, every message of which the poll takes.  The same thread looks
at the graph every ``discovery_period``.  An executor is needed only for the
answers of the controller's services (commands), so it hardly ever wakes.
What remains is mostly Fast DDS receiving every sample of the 1 kHz topics
(its shared-memory listener thread, outside Python: 5-25 µs a sample with the
load of the machine).  A DDS
content filter on the header stamp would keep those samples out of the view,
but Fast DDS evaluates it in the publisher: it made each publish() of the
bench 30-40 µs dearer (measured), more than the view saves, on the process
that must keep 1 kHz.

Commands (only when the server allows them): ``start``/``abort`` call the
controller's ``controller/start`` and ``controller/abort`` services
(std_srvs/Trigger), ``estop``/``release`` publish ``estop`` true/false.
"""
from __future__ import annotations

import threading
import time
from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from clutch_twin.bag import messages as M
from clutch_twin.bag.topics import (
    BOOL_TYPE, FLOAT64_TYPE, FLUID_PRESSURE_TYPE, JOINT_STATE_TYPE, STATUS_TYPE,
    TEMPERATURE_TYPE)
from clutch_twin.nodes.common import COMMAND_QOS, message_class, reliable_qos
from clutch_twin.view.panels import (
    DIAGNOSTICS, DIAGNOSTIC_ARRAY_TYPE, MAX_GENERIC_FIELDS, ViewModel, relative)

__all__ = ["ViewNode", "COMMANDS", "decode_fields"]

NODE_NAME = "view"
COMMANDS = ("start", "abort", "estop", "release")
IGNORED = frozenset({"/rosout", "/parameter_events"})
#: what the charts take: only the newest sample matters
SAMPLE_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                        history=HistoryPolicy.KEEP_LAST, depth=1,
                        durability=DurabilityPolicy.VOLATILE)
#: the poll takes every state message: depth for a poll delayed by seconds (status at 10 Hz)
STATE_QOS = reliable_qos(100)
NO_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)
#: /diagnostics: best-effort matches publishers of either reliability (1 Hz on this host)
DIAGNOSTICS_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                             history=HistoryPolicy.KEEP_LAST, depth=50,
                             durability=DurabilityPolicy.VOLATILE)
_NS = 1_000_000_000


class _Polled(CallbackGroup):
    """A callback group no executor runs: the subscriptions are taken by the poll timer."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass


def _flatten(msg: Any, prefix: str, out: dict[str, float]) -> None:
    for name, kind in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if kind == "std_msgs/Header":
            continue
        if isinstance(value, bool):
            out[prefix + name] = float(value)
        elif isinstance(value, (int, float)):
            out[prefix + name] = float(value)
        elif hasattr(value, "get_fields_and_field_types"):
            _flatten(value, f"{prefix}{name}.", out)
        if len(out) >= 4 * MAX_GENERIC_FIELDS:
            return


def decode_fields(msgtype: str, raw: bytes, cls: type | None = None
                  ) -> tuple[int | None, dict[str, float]]:
    """``(header stamp [ns] or None, field key → value)`` of one serialized message.

    The bench types go through the CDR decoders of :mod:`clutch_twin.bag.messages`;
    others through rclpy (``cls``), numeric attributes flattened (field keys:
    :mod:`clutch_twin.view.panels`).  Raises :class:`~clutch_twin.bag.messages.CdrError`
    (or rclpy's error) for a buffer that does not decode.
    """
    if msgtype == JOINT_STATE_TYPE:
        stamp, names, pos, vel, eff = M.decode_joint_state(raw)
        fields: dict[str, float] = {}
        for label, values in (("position", pos), ("velocity", vel), ("effort", eff)):
            for name, value in zip(names, values):
                fields[f"{label}/{name}"] = value
        return stamp, fields
    if msgtype == FLUID_PRESSURE_TYPE:
        stamp, p, _ = M.decode_fluid_pressure(raw)
        return stamp, {"fluid_pressure": p}
    if msgtype == TEMPERATURE_TYPE:
        stamp, temp, _ = M.decode_temperature(raw)
        return stamp, {"temperature": temp}
    if msgtype == FLOAT64_TYPE:
        return None, {"data": M.decode_float64(raw)}
    if msgtype == BOOL_TYPE:
        return None, {"data": float(M.decode_bool(raw))}
    if cls is None:
        cls = message_class(msgtype)
    msg = deserialize_message(raw, cls)
    out: dict[str, float] = {}
    _flatten(msg, "", out)
    header = getattr(msg, "header", None)
    stamp = None
    if header is not None and hasattr(header, "stamp"):
        stamp = header.stamp.sec * _NS + header.stamp.nanosec
    return (stamp or None), out


class ViewNode(Node):
    """Subscribes to the bench (see module doc) and feeds ``model``.

    ``bridge`` (optional, :class:`clutch_twin.view.foxglove_live.FoxgloveBridge`)
    gets every message taken, and full rate for the topics a Foxglove client
    subscribed to.
    """

    def __init__(self, model: ViewModel, *, rate: float = 50.0, discovery_period: float = 1.0,
                 bridge: Any = None, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.model = model
        self.bridge = bridge
        self._prefix = self.get_namespace().rstrip("/") + "/"
        self._polled = _Polled()
        self._subs: dict[str, tuple[Any, str, type]] = {}
        self._full: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._lock = threading.Lock()
        self.rejected: dict[str, int] = {}
        self.taken = 0
        #: per data topic: messages its publisher sent while subscribed (from the
        #: publication sequence numbers of the samples taken; one publisher per topic)
        self.published: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._estop_pub = self.create_publisher(Bool, "estop", COMMAND_QOS)
        self._triggers = {"start": self.create_client(Trigger, "controller/start"),
                         "abort": self.create_client(Trigger, "controller/abort")}
        self._status = self._polled_sub(DiagnosticStatus, "controller/status", STATE_QOS)
        self._estop = self._polled_sub(Bool, "estop", STATE_QOS)
        self._diagnostics = self._polled_sub(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._state_topics = {self.resolve_topic_name("controller/status"),
                              self.resolve_topic_name("estop"), DIAGNOSTICS}
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._discovery_period = discovery_period
        self._next_discovery = time.monotonic() + discovery_period
        self.discover()
        self._period = 1.0 / rate
        self._stop = threading.Event()
        self._poller = threading.Thread(target=self._poll_loop, name="view-poll", daemon=True)
        self._poller.start()

    # ------------------------------------------------------------ topics
    def _polled_sub(self, cls: type, topic: str, qos: QoSProfile) -> Any:
        return self.create_subscription(cls, topic, _never, qos, raw=True,
                                        callback_group=self._polled, event_callbacks=NO_EVENTS)

    def now(self) -> float:
        """The node's time [s]: wall clock, or ``/clock`` with use_sim_time."""
        if self._sim_time:
            return self.get_clock().now().nanoseconds / _NS
        return time.time()

    def discover(self) -> None:
        """Subscribe to the namespace's topics that appeared since the last call."""
        for name, types in self.get_topic_names_and_types():
            if (name in self._subs or name in self._skipped or name in IGNORED
                    or name in self._state_topics or not name.startswith(self._prefix)
                    or relative(name, self._prefix).startswith("internal/")):
                continue
            if len(types) != 1:
                self._skip(name, f"published with several types ({', '.join(types)})")
                continue
            try:
                cls = message_class(types[0])
            except LookupError as exc:
                self._skip(name, str(exc))
                continue
            if types[0] in (STATUS_TYPE, DIAGNOSTIC_ARRAY_TYPE):
                self._skipped.add(name)
                continue
            with self._lock:
                sub = self._polled_sub(cls, name, SAMPLE_QOS)
                self._subs[name] = (sub, types[0], cls)
            if self.bridge is not None:
                self.bridge.advertise(name, types[0])
        if self.bridge is not None:
            self._follow_bridge()

    def _skip(self, name: str, why: str) -> None:
        self._skipped.add(name)
        self.get_logger().warning(f"{name}: not shown: {why}")

    def _follow_bridge(self) -> None:
        """Full-rate subscriptions for the topics a Foxglove client subscribed to."""
        for name, (_, msgtype, cls) in self._subs.items():
            wanted = self.bridge.has_sinks(name)
            with self._lock:
                if wanted and name not in self._full:
                    self._full[name] = self._polled_sub(cls, name, reliable_qos(1000))
                elif not wanted and name in self._full:
                    self.destroy_subscription(self._full.pop(name))

    def _poll_loop(self) -> None:
        due = time.monotonic()
        while not self._stop.is_set():
            due += self._period
            delay = due - time.monotonic()
            if delay < -self._period:
                due = time.monotonic()   # fell behind (a loaded machine): no burst to catch up
            elif delay > 0 and self._stop.wait(delay):
                break
            if time.monotonic() >= self._next_discovery:
                self._next_discovery = time.monotonic() + self._discovery_period
                try:
                    self.discover()
                except Exception as exc:  # noqa: BLE001 - the context went away at shutdown
                    if self.context.ok():
                        self.get_logger().error(f"discovery failed: {exc}")
                    break
            with self._lock:
                if self._stop.is_set():
                    break
                try:
                    self.poll()
                except Exception as exc:  # noqa: BLE001 - the context went away at shutdown
                    if self.context.ok():
                        self.get_logger().error(f"poll failed: {exc}")
                    break

    def destroy_node(self) -> None:
        self._stop.set()
        if self._poller.is_alive() and self._poller is not threading.current_thread():
            self._poller.join(timeout=2.0)
        super().destroy_node()

    def poll(self) -> None:
        """Take the newest message of every data topic (and, for Foxglove, all of some), and
        every state message."""
        now = self.now()
        self._take_all(self._status, self._on_status)
        self._take_all(self._estop, self._on_estop)
        self._take_all(self._diagnostics, self._on_diagnostics)
        for name, (sub, msgtype, cls) in list(self._subs.items()):
            # KEEP_LAST 1: one take empties the queue (a sample arriving meanwhile waits
            # for the next poll)
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, True)
            if got is not None:
                self.taken += 1
                self._count(name, got[1])
                self._add(name, msgtype, cls, got[0], now)
                if self.bridge is not None and name not in self._full:
                    self.bridge.log(name, got[0], int(now * _NS))
            full = self._full.get(name)
            if full is not None:
                for _ in range(10_000):
                    with full.handle:
                        nxt = full.handle.take_message(full.msg_type, True)
                    if nxt is None:
                        break
                    self.bridge.log(name, nxt[0], int(now * _NS))

    def _count(self, name: str, info: Any) -> None:
        seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
        if not seq:
            return
        last = self._seq.get(name)
        self._seq[name] = seq
        if last is not None and seq > last:
            self.published[name] = self.published.get(name, 0) + seq - last

    def stats(self) -> dict[str, Any]:
        """Messages taken and published on the data topics (for benchmarks/view_cost.py)."""
        with self._lock:
            return {"taken": self.taken, "published": dict(self.published),
                    "topics": len(self._subs)}

    @staticmethod
    def _take_all(sub: Any, handler: Any, most: int = 1000) -> None:
        for _ in range(most):
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, True)
            if got is None:
                return
            handler(got[0])

    def _add(self, name: str, msgtype: str, cls: type, raw: bytes, now: float) -> None:
        try:
            stamp, fields = decode_fields(msgtype, raw, cls)
        except Exception as exc:  # noqa: BLE001 - CdrError or rclpy's deserialisation error
            count = self.rejected.get(name, 0) + 1
            self.rejected[name] = count
            if count == 1:
                self.get_logger().warning(f"{name}: undecodable message ignored ({exc})")
            return
        if stamp:
            self.model.add(name, msgtype, stamp / _NS, fields, True)
        else:
            self.model.add(name, msgtype, now, fields, False)

    # ------------------------------------------------------------- state
    def _on_status(self, raw: bytes) -> None:
        try:
            status = M.decode_status(raw)
        except M.CdrError as exc:
            self.get_logger().warning(f"controller/status: undecodable message ignored ({exc})")
            return
        self.model.on_status(status, self.now())
        if self.bridge is not None:
            self.bridge.log_state(self.resolve_topic_name("controller/status"), STATUS_TYPE,
                                  raw)

    def _on_estop(self, raw: bytes) -> None:
        try:
            active = M.decode_bool(raw)
        except M.CdrError as exc:
            self.get_logger().warning(f"estop: undecodable message ignored ({exc})")
            return
        self.model.on_estop(bool(active), self.now())

    def _on_diagnostics(self, raw: bytes) -> None:
        try:
            msg = deserialize_message(raw, DiagnosticArray)
        except Exception as exc:  # noqa: BLE001 - rclpy's deserialisation error
            self.get_logger().warning(f"{DIAGNOSTICS}: undecodable message ignored ({exc})")
            return
        statuses = [{"level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes)
                     else int(s.level), "name": s.name, "message": s.message,
                     "hardware_id": s.hardware_id,
                     "values": {kv.key: kv.value for kv in s.values}} for s in msg.status]
        self.model.on_diagnostics(statuses, self.now())

    # ---------------------------------------------------------- commands
    def command(self, action: str, timeout: float = 5.0) -> tuple[bool, str]:
        """Carry out an operator command (thread-safe); ``(success, message)``."""
        if action in ("estop", "release"):
            msg = Bool(data=action == "estop")
            self._estop_pub.publish(msg)
            return True, f"estop {'true' if msg.data else 'false'} published"
        client = self._triggers.get(action)
        if client is None:
            raise ValueError(f"unknown command {action!r} (known: {', '.join(COMMANDS)})")
        service = self.resolve_service_name(client.srv_name)
        if not client.wait_for_service(timeout_sec=timeout):
            return False, f"{service} is not available (is the controller running?)"
        done = threading.Event()
        future = client.call_async(Trigger.Request())
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            future.cancel()
            return False, f"{service}: no answer within {timeout:g} s"
        response = future.result()
        return bool(response.success), f"{service}: {response.message}"


def _never(*_: Any) -> None:  # the polled callback group never runs it
    pass

