"""Node ``recorder``: records bench topics, serialized, into a rosbag2 bag.

What it records (parameter ``topics``):

* empty (default): every bench topic of :func:`clutch_twin.bag.topics.bench_topics`
  (and the plate-stack topics of :func:`~clutch_twin.bag.topics.plate_topics`)
  for the packs of the params file (the common parameter ``packs``),
  subscribed at start with the type of the table, plus every other topic that
  appears later under the node's namespace (the graph is polled every
  ``discovery_period``, of steady time when on sim time);
* otherwise exactly the listed topics (absolute, or relative to the node's
  namespace), subscribed as soon as their type is known (table or graph).

Subscriptions are reliable (:data:`~clutch_twin.nodes.common.RECORDER_QOS`,
KEEP_LAST 10000) unless a discovered topic is offered best-effort only;
transient-local for topics every publisher offers so (``controller/status``
from the start, a latched message sent before the recorder subscribed is
still recorded; a discovered topic when all its publishers are latched), and
the bag's metadata says so (``offered_qos_profiles`` durability); a
volatile publisher appearing on such a topic makes the subscription volatile
again (DDS would not match it).  ``/diagnostics`` is recorded too (the bag
says how faithful the run was: each node's overruns).  The subscriptions are
*serialized* (``raw=True``): nothing is deserialized, the CDR bytes go to
:class:`clutch_twin.bag.writer.BagWriter` as received.  A topic enters the bag
with its first message.

Polled, not called back: the subscriptions sit in a callback group that no
executor waits on, and a timer takes every queued message of every
subscription each ``poll_period``.  An executor callback costs about 0.3 ms
of Python per message; polling takes a 1 kHz topic for a fifth of that
(benchmarks/ros_endpoint_cost.py).  The queue (10000 deep) holds 10 s of a
1 kHz topic: one process per device on a loaded 2-core machine starved the recorder
more than 1 s behind (a 1000-deep queue lost 0.56-0.66 s of every 1 kHz topic in such
runs; 10000 lost none, RSS unchanged while no backlog builds up).

A program with unlogged cycles (parameter ``program``; a repeat block's ``log_every``):
while it runs their steps, no truth or sensor sample is recorded, as in-process
(:mod:`clutch_twin.nodes.log_gate`; the commands and ``controller/status`` stay whole).

Timestamps: each message is logged at its **receive time**, the RMW's
reception timestamp (system clock, ns: the time the sample arrived, not when
it was taken, so polling adds no timing error), or, when ``use_sim_time`` is
true, the node's ``/clock`` time when it was taken (up to ``poll_period``
late).  The stamps the publishers put in their headers are inside the
payload, untouched (``clutch_twin.bag.reader`` reads both).

The bag is written into a temporary directory and flushed every
``flush_period`` (≤ 1 s); :meth:`Recorder.destroy_node`, which
:func:`~clutch_twin.nodes.common.run_node` always calls (SIGINT, SIGTERM, end
of spin), takes what is still queued and what still arrives (until nothing
came for 0.3 s, at most 3 s: the devices' last messages, :meth:`Recorder.drain`)
and closes it: metadata.yaml written, directory renamed to ``output``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from clutch_twin.bag.topics import bench_topics, check_packs, plate_topics
from clutch_twin.bag.writer import BagError, BagWriter, TopicHandle
from clutch_twin.nodes.common import (
    RECORDER_QOS, NodeParamError, declare_dataclass_parameters, log_late, message_class, qos,
    run_node)
from clutch_twin.nodes.diagnostics import Diagnostics, Report
from clutch_twin.nodes.log_gate import LogGate
from clutch_twin.nodes.names import DIAGNOSTICS, DIAGNOSTICS_TYPE, STATUS
from clutch_twin.physics.params import param
from clutch_twin.programs.schema import ProgramError, load_program

NODE_NAME = "recorder"

#: Topics never recorded (every node has them).
IGNORED_TOPICS = frozenset({"/rosout", "/parameter_events"})

#: Subscription for topics whose every publisher offers transient-local.
RECORDER_LATCHED_QOS = qos("recorder_latched")

#: Bench topics published transient-local (subscribed so from the start).
LATCHED_TOPICS = frozenset({STATUS})


@dataclass
class RecorderParams:
    """Parameters of ``recorder`` (params-file section ``/**/recorder``)."""

    output: str = param("", "-", "bag directory to create ('' = rosbag2_YYYY_MM_DD-HH_MM_SS in "
                        "the working directory)")
    storage: str = param("mcap", "-", "rosbag2 storage of the bag", choices=("mcap", "sqlite3"))
    force: bool = param(False, "-", "replace an existing bag at output once the new one is "
                        "complete")
    topics: list[str] = param([], "-", "topics to record, absolute or relative to the node's "
                              "namespace; empty = every bench topic (and any other that "
                              "appears under the namespace)")
    packs: list[str] = param([], "-", "clutch packs (the common /** parameter of the params "
                             "file): their bench topics are subscribed at start")
    actuated: list[str] = param([], "-", "dry clutches among packs (set by clutch-twin launch "
                                "from the clutch_actuator section): their actuator and "
                                "clamp-load topics are subscribed at start")
    flush_period: float = param(0.5, "s", "the bag is flushed to disk at least this often",
                                min=0.0, min_exclusive=True, max=1.0)
    discovery_period: float = param(0.5, "s", "the ROS graph is polled this often for topics "
                                    "that appear later", min=0.0, min_exclusive=True, max=10.0)
    poll_period: float = param(0.01, "s", "received messages are taken and written this often",
                               min=0.0, min_exclusive=True, max=0.5)
    program: str = param("", "-", "the program the controller runs (set by clutch-twin launch "
                         "when it has unlogged cycles): during the steps a repeat block's "
                         "log_every leaves unlogged, no truth/sensor sample is recorded "
                         "(clutch_twin.nodes.log_gate); '' = record every sample")


#: s; at shutdown the recorder takes messages until none arrived for DRAIN_QUIET, at most
#: DRAIN_LIMIT (:meth:`Recorder.drain`)
DRAIN_QUIET = 0.3
DRAIN_LIMIT = 3.0


def default_output() -> str:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS``, as ``ros2 bag record`` names a bag."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


class _Polled(CallbackGroup):
    """A callback group no executor runs: its subscriptions are taken by :meth:`Recorder.poll`."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass


class Recorder(Node):
    """Records serialized messages of the bench topics (see module doc)."""

    #: composed: destroyed after every other node, so their closing messages are recorded
    destroy_last = True

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params: RecorderParams = declare_dataclass_parameters(self, RecorderParams)
        p = self.params
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        known: dict[str, str] = {}
        if p.packs:
            try:
                specs = bench_topics(check_packs(p.packs), p.actuated)
                specs += plate_topics(p.packs)  # plate-stack packs publish them (from the start)
            except ValueError as exc:
                raise NodeParamError("packs", str(exc)) from None
            known = {self.resolve_topic_name(s.name): s.msgtype for s in specs}
            known[DIAGNOSTICS] = DIAGNOSTICS_TYPE
        latched = {self.resolve_topic_name(t) for t in LATCHED_TOPICS}
        try:
            self._explicit = {self.resolve_topic_name(t) for t in p.topics}
        except Exception as exc:  # noqa: BLE001 - rclpy raises its own invalid-name types
            raise NodeParamError("topics", f"invalid topic name: {exc}") from None
        self._prefix = self.get_namespace().rstrip("/") + "/"
        self._known_types = known
        self.gate: LogGate | None = None
        if p.program:
            try:
                prog = load_program(p.program, list(p.packs))
            except ProgramError as exc:
                raise NodeParamError("program", str(exc)) from None
            if not all(s.log for s in prog.steps):
                self.gate = LogGate(prog, self.get_namespace())
        self.output = p.output or default_output()
        try:
            self._bag: BagWriter | None = BagWriter(self.output, storage=p.storage,
                                                    force=p.force)
        except BagError as exc:
            raise NodeParamError("output", str(exc)) from None
        self._handles: dict[str, TopicHandle | None] = {}
        self._subs: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self._durability: dict[str, str] = {}
        self._depth: dict[str, int] = {}
        #: polls that found a subscription's queue full, per topic (possible drops)
        self.queue_full: dict[str, int] = {}
        self._polled = _Polled()
        self._warned: set[str] = set()
        self.counts: dict[str, int] = {}
        self.bytes = 0
        self.flushes = 0
        wanted = self._explicit if self._explicit else set(known)
        for name in sorted(wanted):
            if name in known:
                self._subscribe(name, known[name], RECORDER_LATCHED_QOS if name in latched
                                else RECORDER_QOS)
        self._poll_timer = self.create_timer(p.poll_period, self.poll)
        self._flush_timer = self.create_timer(p.flush_period, self.flush)
        # on sim time the graph is polled on the steady clock: a discovery timer on /clock
        # would first fire after discovery_period of simulated time, when a bench whose topics
        # are not in the table (no packs: the centrifugal dyno) has run that long (lockstep)
        steady = Clock(clock_type=ClockType.STEADY_TIME) if self._sim_time else None
        self._discovery_timer = self.create_timer(p.discovery_period, self.discover, clock=steady)
        self.diagnostics = Diagnostics(self, self._diagnostic_report)
        self.get_logger().info(
            f"recording {len(self._subs)} topic(s) into {self.output} ({p.storage}), "
            "discovering more every "
            f"{p.discovery_period:g} s")

    # -- topics ------------------------------------------------------------

    def wants(self, topic: str) -> bool:
        """True if ``topic`` (absolute) is to be recorded."""
        if self._explicit:
            return topic in self._explicit
        if topic in self._known_types:
            return True
        return topic.startswith(self._prefix) and topic not in IGNORED_TOPICS

    @property
    def subscribed(self) -> list[str]:
        """Absolute names of the topics subscribed so far."""
        return sorted(self._subs)

    def discover(self) -> None:
        """Subscribe to wanted topics that appeared in the graph since the last poll.

        A transient-local subscription that a volatile publisher cannot match
        (DDS rule) is made volatile again, so that publisher is recorded too.
        """
        for name, sub in list(self._subs.items()):
            if (sub is not None and self._durability.get(name) == "transient_local"
                    and any(i.qos_profile.durability != DurabilityPolicy.TRANSIENT_LOCAL
                            for i in self.get_publishers_info_by_topic(name))):
                self.destroy_subscription(sub)
                self._warn_once(name + "#qos", f"{name}: a publisher offers volatile "
                                "durability; recording it volatile")
                self._subscribe(name, self._types[name], RECORDER_QOS)
        for name, types in self.get_topic_names_and_types():
            if name in self._subs or name in IGNORED_TOPICS or not self.wants(name):
                continue
            if len(types) != 1:
                self._warn_once(name, f"{name}: published with several types "
                                f"({', '.join(types)}); not recorded")
                continue
            self._subscribe(name, types[0], self._qos_for(name))

    def _qos_for(self, topic: str) -> QoSProfile:
        """Reliable, unless every publisher of ``topic`` offers best-effort only;
        transient-local when every publisher offers it (a latched message is recorded)."""
        infos = self.get_publishers_info_by_topic(topic)
        if infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                         and i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                         for i in infos):
            return RECORDER_LATCHED_QOS
        if infos and all(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                         for i in infos):
            return QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                              history=RECORDER_QOS.history, depth=RECORDER_QOS.depth,
                              durability=RECORDER_QOS.durability)
        return RECORDER_QOS

    def _subscribe(self, topic: str, msgtype: str, qos: QoSProfile) -> None:
        try:
            cls = message_class(msgtype)
        except LookupError as exc:
            self._warn_once(topic, f"{topic}: not recorded: {exc}")
            self._subs[topic] = None
            return
        self._types[topic] = msgtype
        self._depth[topic] = qos.depth
        self._durability[topic] = ("transient_local" if qos.durability
                                   == DurabilityPolicy.TRANSIENT_LOCAL else "volatile")
        self._subs[topic] = self.create_subscription(
            cls, topic, self._callback(topic, msgtype), qos, raw=True,
            callback_group=self._polled)

    def _callback(self, topic: str, msgtype: str) -> Callable[[bytes, Any], None]:
        def on_message(data: bytes, info: Any) -> None:  # only if an executor ran it anyway
            self._record(topic, msgtype, data, info)
        return on_message

    def poll(self, limit: int = 100_000) -> int:
        """Take and write every message queued on the subscriptions; how many were taken."""
        if self.gate is not None:
            return self._poll_gated(limit)
        taken = 0
        for topic, msgtype, data, info in self._take_all(limit):
            self._record(topic, msgtype, data, info)
            taken += 1
        return taken

    def _take_all(self, limit: int) -> Iterator[tuple[str, str, bytes, Any]]:
        """``(topic, type, data, info)`` of every message queued, topic by topic (at most
        ``limit`` a topic), counting the polls that found a queue full."""
        for topic, sub in self._subs.items():
            if sub is None:
                continue
            msgtype = self._types[topic]
            handle = sub.handle
            n = 0
            for _ in range(limit):
                with handle:
                    got = handle.take_message(sub.msg_type, True)
                if got is None:
                    break
                yield topic, msgtype, got[0], got[1]
                n += 1
            if n >= self._depth.get(topic, limit + 1):
                # the queue was full: older samples may have been replaced before this poll
                self.queue_full[topic] = self.queue_full.get(topic, 0) + 1

    def _poll_gated(self, limit: int) -> int:
        """:meth:`poll` with :attr:`gate`: everything queued is taken first, then written
        (in the same order) as far as the gate keeps it."""
        batch = list(self._take_all(limit))
        if not batch:
            return 0
        now = self.get_clock().now().nanoseconds
        keep = self.gate.keep([(t, m, d, int(i.get("received_timestamp") or 0)
                                if isinstance(i, dict) else 0, now) for t, m, d, i in batch])
        for (topic, msgtype, data, info), ok in zip(batch, keep):
            if ok:
                self._record(topic, msgtype, data, info)
        return len(batch)

    # -- writing -----------------------------------------------------------

    def _record(self, topic: str, msgtype: str, data: bytes, info: Any) -> None:
        bag = self._bag
        if bag is None:
            return
        handle = self._handles.get(topic, False)
        if handle is False:
            try:
                handle = bag.add_topic(topic, msgtype,
                                       durability=self._durability.get(topic, "volatile"))
            except BagError as exc:
                self._warn_once(topic, f"{topic}: not recorded: {exc}")
                handle = None
            self._handles[topic] = handle
        if handle is None:
            return
        stamp = 0
        if not self._sim_time and isinstance(info, dict):
            stamp = int(info.get("received_timestamp") or 0)
        if stamp <= 0:
            stamp = self.get_clock().now().nanoseconds
        bag.write(handle, stamp, data)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.bytes += len(data)

    def flush(self) -> None:
        """Put everything received so far on disk."""
        if self._bag is not None:
            self._bag.flush()
            self.flushes += 1

    def close(self) -> None:
        """Take what is still arriving (:meth:`drain`), finish the bag (metadata.yaml, rename
        to ``output``); idempotent."""
        if self._bag is None:
            return
        try:
            self.drain()
        finally:
            bag, self._bag = self._bag, None
            bag.close()
        total = sum(self.counts.values())
        gated = (f"; {self.gate.dropped} sample(s) of unlogged cycles left out (log_every)"
                 if self.gate is not None else "")
        log_late(self, f"recorded {total} message(s) on {len(self.counts)} topic(s) "
                       f"into {self.output}{gated}")

    def drain(self, quiet: float = DRAIN_QUIET, limit: float = DRAIN_LIMIT) -> int:
        """Take messages until none arrived for ``quiet`` [s] (at most ``limit`` [s]).

        The launcher stops the recorder after the devices; what they published last may
        still be on its way (a starved recorder process has not read its sockets yet).
        """
        taken = 0
        start = time.monotonic()
        calm = start + quiet
        while True:
            n = self.poll()
            taken += n
            now = time.monotonic()
            if n:
                calm = now + quiet
            if now >= calm or now >= start + limit:
                return taken
            time.sleep(0.02)

    def destroy_node(self) -> None:
        try:
            self.close()
        finally:
            super().destroy_node()

    def _diagnostic_report(self) -> Report:
        values = {"output": self.output, "topics": len(self.counts),
                  "messages": sum(self.counts.values()), "bytes": self.bytes,
                  "flushes": self.flushes, "open": self._bag is not None,
                  "queue_full": sum(self.queue_full.values())}
        for topic, n in sorted(self.queue_full.items()):
            values[f"queue_full.{topic}"] = n
        if self.gate is not None:
            values["unlogged_dropped"] = self.gate.dropped
        level, message = "OK", "recording" if self._bag is not None else "closed"
        if self.queue_full:
            level = "WARN"
            message += (f"; {values['queue_full']} poll(s) found a queue full (samples may "
                        f"have been dropped): {', '.join(sorted(self.queue_full))}")
        return level, message, values, frozenset({"messages", "bytes", "flushes", "topics"})

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)


def create_node(**node_kwargs: Any) -> Recorder:
    """The ``recorder`` node (see :mod:`clutch_twin.nodes.table`)."""
    return Recorder(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
