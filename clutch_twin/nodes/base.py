"""The base of the device nodes and the controller: :class:`BenchNode`.

Common parameters, rejected messages, bench start, estop (through the latch
of :mod:`clutch_twin.nodes.safety`), the command watchdog, trips, CPU
accounting, overrun counts and ``/diagnostics`` (:mod:`clutch_twin.nodes.diagnostics`).
Generic over the node table: a new device node derives from it and gets all of
it; a node that keeps a :class:`~clutch_twin.nodes.schedule.PeriodSchedule`
in ``self.schedule`` has its overruns reported.
"""
from __future__ import annotations

import functools

import time
from typing import Any, Callable, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, Header

from clutch_twin.bag.messages import CdrError, decode_status, encode_bool, encode_status
from clutch_twin.bag.topics import check_packs
from clutch_twin.bench.config_model import CommonParams
from clutch_twin.nodes.cdr import JointField
from clutch_twin.nodes.common import (
    COMMAND_QOS, STATUS_QOS, NodeParamError, Rejector, declare_dataclass_parameters, log_late,
    qos)
from clutch_twin.nodes.diagnostics import Diagnostics, Report
from clutch_twin.nodes.lockstep import (
    DONE, JOIN, READY, Handshake, LockstepParams, counted_topic, handshake_topic, parse_message)
from clutch_twin.nodes.names import (
    BENCH_INFO, ESTOP, ESTOP_LATCHED, HEARTBEAT, PACKLESS_BENCHES, STATUS, TRUTH_JOINTS, command_range, command_topics)
from clutch_twin.nodes.safety import EstopLatch, Watchdog
from clutch_twin.nodes.schedule import PeriodSchedule, StampClock
from clutch_twin.nodes.status import device_status, status_fields
from clutch_twin.programs.executor import RUNNING

__all__ = ["BenchNode", "LATEST_QOS", "STATUS_SUB_QOS"]

LATEST_QOS = qos("latest")
STATUS_SUB_QOS = qos("status_sub")
ESTOP_LATCHED_QOS = qos("estop_latched")


class BenchNode(Node):
    """Base of the device nodes and the controller (spun on the EventsExecutor).

    Attributes: ``common`` (:class:`CommonParams`), ``packs``, ``period`` [s],
    ``rejector``, ``estopped``, ``bench_started``, ``watchdog`` (or None),
    ``cpu_seconds`` (thread CPU time spent in this node's callbacks) and
    ``callbacks`` (their count), ``trip_reason`` (the first trip of this node,
    or None), ``diagnostics`` (:class:`Diagnostics`).
    """

    uses_events_executor = True
    #: Topics (relative-name prefixes) whose SAME-period messages a lockstep period needs
    #: (:mod:`clutch_twin.nodes.lockstep`); the others are taken from the previous period.
    same_period_inputs: tuple[str, ...] = ()

    def __init__(self, node_name: str, **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self.common: CommonParams = declare_dataclass_parameters(self, CommonParams)
        try:
            self.packs = check_packs(self.common.packs)
        except ValueError as exc:
            raise NodeParamError("packs", str(exc)) from None
        bench = self._parameter_overrides.get("bench")
        if bench is not None and bench.value in PACKLESS_BENCHES:
            self.packs = []             # rcl cannot read an empty list: the bench kind says so
        self.period = self.common.device_period
        self.rejector = Rejector(self)
        self.estopped = False
        self.cpu_seconds = 0.0
        self.callbacks = 0
        self.trip_reason: str | None = None
        self.bench_started = False
        self.watchdog: Watchdog | None = None
        self.estop_latch: EstopLatch | None = None
        self._estop_pub: Any = None
        self._status_pub: Any = None
        self._latch_pub: Any = None
        self._watched_topics: list[str] = []
        self._estop_listening = False
        self.lockstep: Handshake | None = None
        self._init_lockstep(node_name)
        self.diagnostics = Diagnostics(self, self.diagnostic_report)

    # ----------------------------------------------------------- plumbing
    def announce(self, detail: str = "") -> None:
        """Log that the node is up (the first log call of a process costs milliseconds:
        better here than in the first estop)."""
        text = f"up: packs {', '.join(self.packs)}, device period {self.period * 1e3:g} ms"
        self.get_logger().info(text + (f"; {detail}" if detail else ""))

    def sample_dt(self, clock: StampClock, topic: str, stamp: int) -> float | None:
        """Time [s] from the previous sample of ``clock`` to ``stamp`` [ns]; None (the
        message rejected, naming ``topic``) when the stamp is not after the previous one."""
        dt = clock.dt(stamp)
        if dt is None:
            self.rejector.reject(topic, f"stamp {stamp} ns is not after the previous one")
        return dt

    def now_ns(self) -> int:
        """Node clock [ns] (sim time when ``use_sim_time``; in lockstep the handshake's
        clock, the period ``bench_clock`` last announced)."""
        if self.lockstep is not None:
            return self._ls_clock_ns
        return self.get_clock().now().nanoseconds

    def metered(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn`` wrapped to add its thread CPU time to ``cpu_seconds``."""
        clock = time.thread_time

        def wrapper(*args: Any) -> Any:
            t0 = clock()
            try:
                return fn(*args)
            finally:
                self.cpu_seconds += clock() - t0
                self.callbacks += 1
        return wrapper

    def subscribe(self, msgtype: type, topic: str, callback: Callable[..., Any],
                  qos: QoSProfile, raw: bool = False) -> Any:
        ls = self.lockstep
        if ls is not None and counted_topic(topic):
            full = self.resolve_topic_name(topic)
            ls.listen([full])
            self._ls_inputs.append((topic, full))
            inner, count, poke = callback, ls.count_received, self._ls_poke

            def callback(*args: Any) -> None:  # noqa: F811 - counted, then the period may run
                count(full)
                inner(*args)
                poke()
        return self.create_subscription(msgtype, topic, self.metered(callback), qos, raw=raw)

    def create_publisher(self, msg_type: Any, topic: str, qos_profile: Any,
                         **kwargs: Any) -> Any:
        """rclpy's, counting the messages of lockstep-counted topics in lockstep mode."""
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        ls = getattr(self, "lockstep", None)
        if ls is not None and counted_topic(topic):
            return _Counted(pub, ls)
        return pub

    def timer(self, period: float, callback: Callable[[], Any]) -> Any:
        """A timer on the node's ROS clock (sim time honoured)."""
        return self.create_timer(period, self.metered(callback), clock=self.get_clock())

    def period_timer(self, callback: Callable[[], Any]) -> Any:
        """The device-period timer running ``callback``; in lockstep no timer: the handshake
        runs ``callback`` whenever a period may have become ready (it then runs at most one
        period per call, through ``self.schedule``)."""
        if self.lockstep is None:
            return self.timer(self.period, callback)
        self._period_fn = self.metered(callback)
        return None

    # ------------------------------------------------------------- lockstep
    def _init_lockstep(self, node_name: str) -> None:
        params: LockstepParams = declare_dataclass_parameters(self, LockstepParams)
        self.lockstep_nodes = list(params.lockstep_nodes)
        if node_name not in self.lockstep_nodes:
            return                      # real time, or free on sim time
        self.lockstep = Handshake(node_name, int(round(self.period * 1e9)))
        self._ls_clock_ns = 0
        self._ls_inputs: list[tuple[str, str]] = []
        self._ls_subs: dict[str, Any] = {}
        self._ls_pub: Any = None
        self._period_fn: Callable[[], Any] | None = None
        self._ls_follower: PeriodSchedule | None = None
        self._ls_busy = False
        self._ls_topic_subs: dict[str, Any] = {}
        self._ls_subs["bench_clock"] = self.create_subscription(
            DiagnosticStatus, handshake_topic("bench_clock"), self.metered(self._ls_on_report),
            qos("lockstep"), raw=True)

    def _ls_schedule(self) -> PeriodSchedule:
        sched = getattr(self, "schedule", None)
        if not isinstance(sched, PeriodSchedule):
            if self._ls_follower is None:
                self._ls_follower = PeriodSchedule(self.period)
            sched = self._ls_follower
        if sched.gate is None:
            sched.gate = self.lockstep.ready
        return sched

    def _ls_on_report(self, raw: bytes) -> None:
        try:
            st = decode_status(raw)
            kind, number = parse_message(st["message"])
        except (CdrError, ValueError) as exc:
            self.rejector.reject("internal/lockstep", str(exc))
            return
        who = st["hardware_id"]
        if who == "bench_clock":
            if kind == JOIN:
                self._ls_join(number)
            elif kind == DONE:
                self._ls_clock_ns = max(self._ls_clock_ns, number)
                self._ls_poke()
        elif kind == DONE:
            try:
                counts = {t: int(n) for t, n in st["values"].items()}
            except ValueError as exc:
                self.rejector.reject("internal/lockstep", str(exc))
                return
            self.lockstep.report(who, number, counts)
            self._ls_poke()

    def _ls_join(self, round_: int) -> None:
        """Answer a join round: ready once every input and producer is matched."""
        ls = self.lockstep
        if self._ls_pub is None:
            self._ls_pub = super().create_publisher(
                DiagnosticStatus, handshake_topic(self.get_name()), qos("lockstep"))
        if self._ls_schedule().start_ns is not None:
            return
        ok = True
        producers: set[str] = set()
        same: set[str] = set()
        ns = self.get_namespace()
        subs = {s.topic_name: s for s in self.subscriptions}
        for rel, full in self._ls_inputs:
            infos = self.get_publishers_info_by_topic(full)
            same_period = rel.startswith(self.same_period_inputs) if self.same_period_inputs \
                else False
            if not infos:
                ok = ok and not same_period
                continue
            sub = subs.get(full)
            if sub is not None and sub.get_publisher_count() < len(infos):
                ok = False
            for info in infos:
                if (info.node_name in self.lockstep_nodes and info.node_name != self.get_name()
                        and info.node_namespace == ns):
                    producers.add(info.node_name)
                    if same_period:
                        same.add(info.node_name)
        for p in producers:
            sub = self._ls_subs.get(p)
            if sub is None:
                sub = self._ls_subs[p] = self.create_subscription(
                    DiagnosticStatus, handshake_topic(p), self.metered(self._ls_on_report),
                    qos("lockstep"), raw=True)
            if sub.get_publisher_count() < 1:
                ok = False
        ls.producers, ls.same_period = producers, same
        if ok:
            self._ls_pub.publish(encode_status("lockstep", 0, f"{READY} {round_}",
                                               self.get_name(),
                                               {"producers": ",".join(sorted(producers))}))

    def _ls_done(self, stamp_ns: int) -> None:
        self._ls_pub.publish(encode_status(
            "lockstep", 0, f"{DONE} {stamp_ns}", self.get_name(),
            {t: str(n) for t, n in self.lockstep.sent.items()}))

    def _ls_poke(self) -> None:
        """Run every period that has become ready, reporting each (lockstep only)."""
        if self.lockstep is None or self._ls_busy or self._ls_pub is None:
            return
        self._ls_busy = True
        try:
            sched = self._ls_schedule()
            while True:
                started = sched.start_ns is not None
                before = sched.index
                if self._period_fn is not None:
                    self._period_fn()
                elif sched.due(self.now_ns()):
                    sched.next_stamp()
                if not started and sched.start_ns is not None:
                    self._ls_done(sched.start_ns)
                elif sched.index != before:
                    self._ls_done(sched.stamp_ns)
                else:
                    break
        finally:
            self._ls_busy = False

    def follow_joint_speed(self, joint: str) -> None:
        """Keep ``self.speed`` [rad/s] at the velocity of ``joint`` in ``truth/joint_states``
        (the device's own encoder); bad buffers are rejected."""
        self.speed = 0.0
        self._speed_field = JointField(joint, "velocity")
        self._speed_bound = True

        def on_truth(raw: bytes) -> None:
            try:
                _, self.speed = self._speed_field.read(raw)
            except (CdrError, KeyError) as exc:
                if self._speed_bound:
                    self.rejector.reject(TRUTH_JOINTS, str(exc))
        self.subscribe(JointState, TRUTH_JOINTS, on_truth, LATEST_QOS, raw=True)

    def follow_channel_speed(self, channel: str, joint: str) -> None:
        """:meth:`follow_joint_speed` of the inertia the plant's ``internal/bench_info`` names
        for ``channel`` (value ``at.<channel>``, e.g. ``at.motor_torque``); ``joint`` until
        it arrives (truth without that joint is then ignored, not rejected)."""
        self.follow_joint_speed(joint)
        self._speed_bound = False

        def on_info(msg: DiagnosticStatus) -> None:
            values = {kv.key: kv.value for kv in msg.values}
            at = values.get(f"at.{channel}") or joint
            if at != self._speed_field.joint:
                self._speed_field = JointField(at, "velocity")
            self._speed_bound = True
        self.subscribe(DiagnosticStatus, BENCH_INFO, on_info, qos("info"))

    def subscribe_command(self, topic: str, accept: Callable[[float], None] | None = None) -> Any:
        """Float64 command topic: values in :func:`command_range` go to ``accept`` (and feed
        the watchdog), others are rejected."""
        lo, hi = command_range(topic)

        def on_msg(msg: Float64) -> None:
            value = msg.data
            if self.rejector.accept(topic, value, lo, hi):
                if accept is not None:
                    accept(value)
                self.start_bench()
                if self.watchdog is not None:
                    self.watchdog.command(self.now_ns())
        self._watched_topics.append(topic)
        return self.subscribe(Float64, topic, on_msg, COMMAND_QOS)

    # ---------------------------------------------------------------- estop
    def subscribe_estop(self) -> Any:
        """The stop state: calls :meth:`on_estop` on every change.

        From the latch (``internal/estop``, transient-local: a late joiner still
        sees an active stop) and, for speed, from the public ``estop`` directly;
        a stop received directly is published once more on ``estop`` (the
        one-shot publisher may have matched this node before the latch), so the
        latch relays it to every device.  A release is never republished.
        """
        def on_latched(msg: Bool) -> None:
            self._set_estop(bool(msg.data))

        self._estop_listening = True

        if self.estop_latch is None:
            relay = self._estop_pub or self.create_publisher(Bool, ESTOP, COMMAND_QOS)

            def on_public(msg: Bool) -> None:
                active = bool(msg.data)
                if active != self.estopped:
                    self._set_estop(active)
                    if active:
                        relay.publish(msg)
            self.subscribe(Bool, ESTOP, on_public, COMMAND_QOS)
        return self.subscribe(Bool, ESTOP_LATCHED, on_latched, ESTOP_LATCHED_QOS)

    def host_estop_latch(self) -> None:
        """Be the one subscriber of the public ``estop`` and relay it, latched, on
        ``internal/estop`` (:class:`~clutch_twin.nodes.safety.EstopLatch`)."""
        self.estop_latch = latch = EstopLatch()
        self._latch_pub = self.create_publisher(Bool, ESTOP_LATCHED, ESTOP_LATCHED_QOS)

        def on_msg(msg: Bool) -> None:
            state = latch.update(bool(msg.data))
            if state is not None:
                self._latch_pub.publish(Bool(data=state))
                self._set_estop(state)      # at once, not one more DDS hop later
        self.subscribe(Bool, ESTOP, on_msg, COMMAND_QOS)

    def _set_estop(self, active: bool) -> None:
        if active != self.estopped:
            self.estopped = active
            self.get_logger().warning("estop: safe state" if active else "estop released")
            if self.watchdog is not None:
                self.watchdog.estop(active)
            self.on_estop(active)

    def on_estop(self, active: bool) -> None:
        """Put the device in its safe state (``active``) or release it."""

    # ------------------------------------------------------------- watchdog
    def subscribe_channel_commands(self, topics: Mapping[str, str],
                                   commands: dict[str, Any]) -> None:
        """One command topic per channel (``topics[k]``, e.g. ``valve/<k>/command``): accepted
        values go to ``commands[k]``; the topics feed the watchdog (:meth:`follow_commands`)."""
        for k, topic in topics.items():
            self.subscribe_command(topic, functools.partial(commands.__setitem__, k))
        self.follow_commands(list(topics.values()), watchdog=True)

    def follow_commands(self, own_topics: Sequence[str], watchdog: bool = False) -> None:
        """Listen to every command topic (``own_topics`` the node subscribes itself with
        :meth:`subscribe_command`) and to ``controller/status``: the first accepted command
        or a status running starts the bench (:meth:`start_bench`); with ``watchdog`` they
        and the controller's ``internal/heartbeat`` feed the :class:`Watchdog`."""
        if watchdog:
            self.watchdog = Watchdog(self.common.watchdog_timeout)
            self.subscribe(Header, HEARTBEAT, self._on_heartbeat, qos("heartbeat"))
        for topic in command_topics(self.packs):
            if topic not in own_topics:
                self.subscribe_command(topic)
        self.subscribe(DiagnosticStatus, STATUS, self._on_controller_status, STATUS_SUB_QOS)

    def _on_heartbeat(self, msg: Header) -> None:
        if self.watchdog is not None:
            self.watchdog.heartbeat(self.now_ns())

    def _on_controller_status(self, msg: DiagnosticStatus) -> None:
        state = status_fields(msg)[0]
        if state == RUNNING:
            self.start_bench()
        if self.watchdog is not None:
            self.watchdog.status(state, self.now_ns())

    def start_bench(self) -> None:
        """From now on the models advance (before, they hold their initial state)."""
        if not self.bench_started:
            self.bench_started = True
            self.get_logger().info("bench started: the models advance from their initial state")

    def controller_present(self) -> bool:
        """A heartbeat or command publisher is in the ROS graph (the controller lives)."""
        return any(self.count_publishers(t) for t in (HEARTBEAT, *self._watched_topics))

    def check_watchdog(self, now_ns: int) -> None:
        """Trip when the watchdog has expired (a dead controller, not a starved one)."""
        wd = self.watchdog
        if wd is None or not wd.silent(now_ns):
            return
        starved = wd.starved
        silence = wd.check(now_ns, self.controller_present())
        if silence is not None:
            self.trip(f"watchdog: no command for {silence:.3f} s")
        elif wd.starved != starved:
            self.get_logger().warning(
                f"watchdog: controller silent for more than {wd.timeout:g} s but still in "
                "the graph (starved, not dead): no trip")

    # ----------------------------------------------------------- diagnostics
    def overruns(self) -> Any:
        """The :class:`~clutch_twin.nodes.schedule.Overruns` of the node's schedule, or None."""
        schedule = getattr(self, "schedule", None)
        return schedule.overruns if isinstance(schedule, PeriodSchedule) else None

    def diagnostic_values(self) -> dict[str, Any]:
        """Node-specific ``/diagnostics`` values (subclasses add theirs)."""
        return {}

    def sensor_channels(self) -> dict[str, Any]:
        """The sensor channels (:class:`~clutch_twin.physics.sensors.Sensor`:
        ``saturated``, ``saturation_count``) of a sensor node, by name; on ``/diagnostics``
        as ``saturated`` (channels whose last reading was out of range; level WARN) and
        ``count.saturated.<name>``."""
        return {}

    def diagnostic_report(self) -> Report:
        """Level, message and values of this node's ``/diagnostics`` status."""
        sim = bool(self.get_parameter("use_sim_time").value)
        values: dict[str, Any] = {"time": "sim time" if sim else "real time",
                                  "device_period": repr(self.period),
                                  "bench_started": self.bench_started}
        if self._estop_listening:
            values["estop"] = self.estopped
        counters = {"rejected", "cpu_seconds", "callbacks"}
        over = self.overruns()
        if self.lockstep is not None:
            values["time"] = "lockstep"
        if over is not None:
            sched = self.schedule
            values.update(periods=sched.index, start_ns=sched.first_ns or 0,
                          model_time_ns=sched.stamp_ns, backlog_ticks=over.backlog_ticks,
                          late_ticks=over.late_ticks,
                          caught_up_periods=over.caught_up,
                          max_lag_ms=f"{over.max_lag * 1e3:.3f}")
            counters |= {"periods", "model_time_ns", "late_ticks", "caught_up_periods",
                         "max_lag_ms", "backlog_ticks"}
        rejected = self.rejector.rejected
        values["rejected"] = sum(rejected.values())
        for topic, n in sorted(rejected.items()):
            values[f"rejected.{topic}"] = n
            counters.add(f"rejected.{topic}")
        if self.watchdog is not None:
            values["watchdog"] = self.watchdog.state
            values["watchdog_starved"] = self.watchdog.starved
        values["trip"] = self.trip_reason or ""
        values["cpu_seconds"] = f"{self.cpu_seconds:.3f}"
        values["callbacks"] = self.callbacks
        extra = self.diagnostic_values()
        values.update(extra)
        counters |= {k for k in extra if k.startswith("count.")}
        saturated = []
        for name, channel in self.sensor_channels().items():
            values[f"count.saturated.{name}"] = channel.saturation_count
            counters.add(f"count.saturated.{name}")
            if channel.saturated:
                saturated.append(name)
        if self.sensor_channels():
            values["saturated"] = ",".join(saturated)
        if self.trip_reason is not None:
            level, message = "ERROR", f"tripped: {self.trip_reason}"
        elif self.estopped:
            level, message = "WARN", "estop: safe state"
        elif over is not None and over.late_ticks:
            level, message = "WARN", f"overruns: {over.text()}"
        elif values["rejected"]:
            level, message = "WARN", f"{values['rejected']} message(s) rejected"
        elif saturated:
            level, message = "WARN", f"sensor saturated: {', '.join(saturated)}"
        else:
            level, message = "OK", "ok"
        return level, message, values, frozenset(counters)

    def destroy_node(self) -> None:
        over = self.overruns()
        if over is not None and over.late_ticks:
            log_late(self, f"overruns: {over.text()} (every period integrated)",
                     "warning")
        try:
            self.diagnostics.publish()
        except Exception:  # noqa: BLE001 - the context may be going away
            pass
        super().destroy_node()

    # ----------------------------------------------------------------- trip
    def enable_trips(self) -> None:
        """Create the ``estop`` and ``controller/status`` publishers :meth:`trip` uses."""
        self._estop_pub = self.create_publisher(Bool, ESTOP, COMMAND_QOS)
        self._status_pub = self.create_publisher(DiagnosticStatus, STATUS, STATUS_QOS)

    def trip(self, reason: str) -> None:
        """Safe state at once, then say why on ``controller/status`` and publish ``estop``
        (which the latch relays to every device)."""
        if self.trip_reason is None:
            self.trip_reason = reason
        self.get_logger().error(f"tripped: {reason}")
        if not self.estopped:
            self.estopped = True
            if self.watchdog is not None:
                self.watchdog.estop(True)
            self.on_estop(True)
        self._status_pub.publish(device_status(self.get_name(), reason))
        self._estop_pub.publish(encode_bool(True))
        self.diagnostics.check()


class _Counted:
    """A publisher whose messages the lockstep handshake counts."""

    def __init__(self, pub: Any, handshake: Handshake) -> None:
        self._pub = pub
        self._count = handshake.count_sent
        self._topic = pub.topic_name

    def publish(self, msg: Any) -> None:
        self._pub.publish(msg)
        self._count(self._topic)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._pub, name)
