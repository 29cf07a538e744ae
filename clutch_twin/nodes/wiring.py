"""How the bench device nodes are wired together over DDS, and their shared helpers.

The device nodes wrap the SAME models as the in-process bench
(:class:`clutch_twin.bench.devices.BenchDevices`), one node per device; a
node only translates messages into its model's ``step`` and back.  All names
are relative (the nodes run in the namespace ``/bench``).  Besides the
public topics of DESIGN §3, the devices talk over four internal topics
(``internal/*``), which a controller never needs.

Per node (``in`` = subscribed, ``out`` = published):

* ``solenoid_valve`` -- one ``ClutchHydraulics`` per pack.
  in: ``valve/<k>/command`` (std_msgs/Float64, 0..1), ``estop``; for the
  start and the watchdog also ``motor/*``, ``brake/current_command``,
  ``controller/status`` (so do the other stepping devices, for the start).
  out: ``truth/pressure/<k>`` (sensor_msgs/FluidPressure [Pa], every period);
  ``internal/clamp_force`` (sensor_msgs/JointState, names = packs, position =
  piston travel [m], effort = clamp force on the plates [N], every tick).
* ``drive_motor`` -- ``DriveMotor``.
  in: ``motor/speed_command`` [rad/s], ``motor/torque_limit`` [N·m],
  ``estop``, ``truth/joint_states`` (velocity of joint ``motor``: the drive's
  own speed feedback); watchdog topics as above.
  out: ``internal/motor_torque`` (JointState, joint ``motor``, effort = torque
  on the rotor [N·m], every tick, and at once on estop).
* ``powder_brake`` -- ``PowderBrake``.
  in: ``brake/current_command`` [A], ``estop``, ``truth/joint_states``
  (velocity of joint ``brake``, for the slip power).
  out: ``internal/brake_torque`` (JointState, joint ``brake``, effort =
  torque magnitude [N·m]; position and velocity empty, every tick).
* ``clutch_plant`` -- ``Drivetrain`` (driveline, packs, plate thermal).
  in: the three ``internal/*`` inputs above (latest value held), ``estop``.
  out: ``truth/joint_states`` (every period), ``truth/temperature/<k>``
  (sensor_msgs/Temperature [°C], 100 Hz), ``internal/bench_info`` (once,
  latched).
* ``torque_speed_sensor``: in ``truth/joint_states``; out
  ``sensors/torque_speed/input`` and ``.../output`` at its ``rate``.
* ``pressure_sensor``: in ``truth/pressure/<k>``; out ``sensors/pressure/<k>``
  at its ``rate``.
* ``temperature_sensor``: in ``truth/temperature/<k>``; out
  ``sensors/temperature/<k>`` at its ``rate`` (timer).
* ``controller``: in ``sensors/*``, ``internal/bench_info``, ``estop``,
  ``controller/status``; out the command topics and ``controller/status``.
* ``estop`` and ``controller/status`` are also published by the device
  nodes that trip (interlocks, watchdog; see Safety).

``internal/bench_info`` (diagnostic_msgs/DiagnosticStatus): ``name`` =
``bench_info``, ``hardware_id`` = ``clutch_plant``, values ``packs`` (comma
separated), ``ratio.<k>`` (input/output speed ratio of pack ``k``) and
``device_period`` [s]; the controller learns the pack ratios from it.

QoS: every publisher of a periodic topic (truth, sensors, internal) uses
:data:`~clutch_twin.nodes.common.BENCH_QOS` (reliable, keep-last 10,
volatile); subscriptions are reliable and volatile too, keep-last 1 where the
node holds only the latest value (:data:`LATEST_QOS`: plant inputs, speed
feedback, controller measurements) and keep-last 200 where every sample is
integrated (:data:`SAMPLES_QOS`: the sensor nodes); commands and ``estop``
use :data:`~clutch_twin.nodes.common.COMMAND_QOS`; ``controller/status`` is
published with :data:`~clutch_twin.nodes.common.STATUS_QOS`
(transient-local) and subscribed reliable/volatile (:data:`STATUS_SUB_QOS`,
compatible with any publisher); ``internal/bench_info`` uses :data:`INFO_QOS`
(reliable, transient-local, depth 1).  Periodic topics are published and read
as serialized CDR (the encoders of :mod:`clutch_twin.bag.messages`,
byte-identical to what the in-process runner writes), which costs a fraction
of rclpy's message conversion.

Start: the stepping devices (valve, drive, brake, plant) hold their models at
their initial state -- ``t = 0`` of ``clutch-twin run`` -- until the bench
starts: at the first accepted command on any command topic or a
``controller/status`` in state running (:meth:`BenchNode.start_bench`).
Until then the truth topics carry the initial state with advancing stamps
(the sensors and a controller see the bench) and the interlocks watch it; a
program therefore meets the same initial state over DDS as in-process, however
long the bench waited for its controller.

Timing: every node runs on its own ROS clock (``use_sim_time`` honoured).
A device node keeps a :class:`PeriodSchedule`: on each timer tick it runs
every whole device period that has become due on its clock since it started
(several when the timer was late, at most :data:`MAX_CATCH_UP` per tick; the
periods beyond are skipped and counted in ``skipped_periods``), so model time
never drifts from the clock.  Each period's truth sample is stamped with the
model time ``start + index * device_period``.  The plant steps with the
latest value it holds of each internal input: one period of latency between
device nodes, where the in-process bench has none.  The sensor nodes take
``dt`` from the stamps of the truth messages and publish, with the truth
stamp, when the stamp enters a new period of their rate.  Sensor noise is
seeded as in the in-process bench with run seed 0.

Safety:

* ``estop`` true: the valves drain at once (``ClutchHydraulics.drain_now``);
  the drive goes to ``DriveMotor.estop()`` (electric: no torque; diesel: fuel
  cut, only its friction drag remains) and publishes that torque at once; the
  plant zeroes the drive torque it holds and, while the estop lasts, applies
  no positive drive torque.  The powder brake keeps its current (it holds the
  load, as in the in-process bench and the controller's safe state).
  Interlocks are not evaluated during an estop.  ``estop`` false: every
  device follows the latest command it received again.
* Interlocks (the checks and texts of ``BenchDevices.interlock``):
  ``clutch_plant`` trips on plate over-temperature and over-speed,
  ``powder_brake`` on slip power above its rating for longer than
  ``overpower_trip_time``.  A trip puts the node in its safe state, publishes
  a ``controller/status`` (:func:`device_status`: ``hardware_id`` = the node
  name, level ERROR, message ``aborted``, values ``state`` = aborted and
  ``reason``) and then ``estop`` true.
* Watchdog (``solenoid_valve`` and ``drive_motor``, :class:`Watchdog`): armed
  by an accepted command on ``valve/*``, ``motor/*`` or ``brake/*`` or by a
  ``controller/status`` in state running; once armed, no accepted command for
  ``watchdog_timeout`` trips it like an interlock, reason ``watchdog: no
  command for X s``.  A status done or aborted disarms it; it stays disarmed
  until a status running or an estop release.
* Rejected messages -- non-finite values or values outside what a valid
  shift program may send (:func:`command_range`), undecodable buffers, truth
  stamps not after the previous one -- are counted in
  ``rejector.rejected[topic]`` with a throttled warning; they neither act nor
  feed the watchdog.
"""
from __future__ import annotations

import struct
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64

from clutch_twin.bag.messages import CdrError, decode_joint_state, encode_bool, encode_status
from clutch_twin.bag.topics import STATUS_LEVELS, check_packs
from clutch_twin.bench.config_model import CommonParams
from clutch_twin.nodes.common import (
    COMMAND_QOS, NodeParamError, Rejector, STATUS_QOS, declare_dataclass_parameters, log_late,
    reliable_qos)
from clutch_twin.programs.executor import ABORTED, DONE, RUNNING

__all__ = [
    "BENCH_INFO", "BRAKE_COMMAND", "BRAKE_TORQUE", "CLAMP_FORCE", "ESTOP", "INFO_QOS",
    "LATEST_QOS", "MAX_CATCH_UP", "MOTOR_TORQUE", "SAMPLES_QOS", "SHAFT_JOINTS", "SHAFT_TOPICS",
    "SPEED_COMMAND", "STATUS",
    "STATUS_SUB_QOS", "TORQUE_LIMIT", "TRUTH_JOINTS", "BenchInfo", "BenchNode", "JointField",
    "JointStateDecoder", "PeriodSchedule", "StampClock", "Watchdog",
    "bench_info_status", "command_range", "command_topics", "device_status", "parse_bench_info",
    "program_status", "sensor_pressure", "sensor_temperature",
    "status_fields", "truth_pressure", "truth_temperature", "valve_command",
]

# ------------------------------------------------------------------ topic names

CLAMP_FORCE = "internal/clamp_force"
MOTOR_TORQUE = "internal/motor_torque"
BRAKE_TORQUE = "internal/brake_torque"
BENCH_INFO = "internal/bench_info"
TRUTH_JOINTS = "truth/joint_states"
ESTOP = "estop"
STATUS = "controller/status"
SPEED_COMMAND = "motor/speed_command"
TORQUE_LIMIT = "motor/torque_limit"
BRAKE_COMMAND = "brake/current_command"
SHAFT_TOPICS = {"input": "sensors/torque_speed/input", "output": "sensors/torque_speed/output"}
SHAFT_JOINTS = {"input": "input_shaft", "output": "output_shaft"}


def valve_command(k: str) -> str:
    return f"valve/{k}/command"


def truth_pressure(k: str) -> str:
    return f"truth/pressure/{k}"


def truth_temperature(k: str) -> str:
    return f"truth/temperature/{k}"


def sensor_pressure(k: str) -> str:
    return f"sensors/pressure/{k}"


def sensor_temperature(k: str) -> str:
    return f"sensors/temperature/{k}"


def command_topics(packs: Sequence[str]) -> list[str]:
    """Every command topic a controller sends (the watchdog's heartbeat), estop excluded."""
    return [*(valve_command(k) for k in packs), SPEED_COMMAND, TORQUE_LIMIT, BRAKE_COMMAND]


def command_range(topic: str) -> tuple[float | None, float | None]:
    """Accepted ``(lo, hi)`` of a command topic: what a valid shift program may send.

    Valve 0..1 [-]; drive speed any finite value [rad/s] (the drive clips it to
    its own range, as in the in-process bench); torque limit [N·m] and brake
    current [A] >= 0 (the brake clips to its rated current).
    """
    if topic.startswith("valve/"):
        return 0.0, 1.0
    if topic in (TORQUE_LIMIT, BRAKE_COMMAND):
        return 0.0, None
    if topic == SPEED_COMMAND:
        return None, None
    raise KeyError(f"{topic!r} is not a command topic")


#: ``internal/bench_info``: latched, so a controller started later still gets it.
INFO_QOS = reliable_qos(1, latched=True)

#: Subscriptions whose node holds only the latest value (the plant's internal inputs,
#: the drive's and the brake's speed feedback, the controller's measurements): a node
#: that falls behind takes the newest sample instead of working through a backlog.
LATEST_QOS = reliable_qos(1)

#: Subscriptions of the sensor nodes, which integrate every truth sample: a deep
#: queue rides out a burst (a late publisher catching up) without losing one.
SAMPLES_QOS = reliable_qos(200)

#: Subscriptions to ``controller/status``: reliable and volatile, compatible
#: with transient-local and volatile publishers alike.
STATUS_SUB_QOS = reliable_qos(10)

#: Whole device periods a node runs in one timer tick at most; beyond, periods are skipped.
MAX_CATCH_UP = 50

_NS = 1_000_000_000


# ---------------------------------------------------------------- the schedule


class PeriodSchedule:
    """Whole device periods due on a node clock since the first :meth:`due` call.

    ``index`` counts the periods elapsed (run or skipped); the model time of
    period ``index`` is ``start_ns + index * period_ns``.  A clock at 0 (sim
    time before the first ``/clock``) starts nothing.
    """

    def __init__(self, period: float, max_catch_up: int = MAX_CATCH_UP) -> None:
        self.period_ns = int(round(period * _NS))
        self.max_catch_up = max_catch_up
        self.start_ns: int | None = None
        self.index = 0
        self.skipped_periods = 0
        self.late_ticks = 0

    def due(self, now_ns: int) -> int:
        """Number of periods to run now (at most ``max_catch_up``; the excess is skipped)."""
        if self.start_ns is None:
            if now_ns <= 0:
                return 0
            self.start_ns = now_ns
            return 0
        n = (now_ns - self.start_ns) // self.period_ns - self.index
        if n <= 0:
            return 0
        if n > 1:
            self.late_ticks += 1
        if n > self.max_catch_up:
            skip = n - self.max_catch_up
            self.skipped_periods += skip
            self.index += skip
            n = self.max_catch_up
        return n

    def next_stamp(self) -> int:
        """Advance one period; the model time at its end [ns]."""
        self.index += 1
        assert self.start_ns is not None
        return self.start_ns + self.index * self.period_ns

    @property
    def stamp_ns(self) -> int:
        """Model time of the last period run [ns] (0 before the start)."""
        return 0 if self.start_ns is None else self.start_ns + self.index * self.period_ns


class StampClock:
    """Time between the stamps of one truth stream, and the publish slots of a rate.

    :meth:`dt` is the time [s] since the previous stamp (``first_dt`` for the
    first one), None when the stamp is not after it (rejected);
    :meth:`due` is True when the stamp lies in a new period of ``rate`` [Hz]
    (``stamp // (1/rate)`` changed), i.e. when a sensor reading is published.
    """

    def __init__(self, rate: float, first_dt: float) -> None:
        self._slot_ns = max(1, int(round(_NS / rate)))
        self._first_dt = first_dt
        self._last: int | None = None
        self._slot: int | None = None

    def dt(self, stamp_ns: int) -> float | None:
        last = self._last
        if last is None:
            self._last = stamp_ns
            return self._first_dt
        if stamp_ns <= last:
            return None
        self._last = stamp_ns
        return (stamp_ns - last) / _NS

    def due(self, stamp_ns: int) -> bool:
        slot = stamp_ns // self._slot_ns
        if slot == self._slot:
            return False
        self._slot = slot
        return True


# ------------------------------------------------------------------- decoding

_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")


def _align(off: int, n: int) -> int:
    return off + (-(off - 4) % n)


class JointStateDecoder:
    """sensor_msgs/JointState buffers to ``(stamp_ns, names, position, velocity, effort)``.

    The layout of the last buffer (frame id, names, array lengths) is kept:
    a buffer of the same length whose bytes outside the stamp and the three
    arrays are the same is read with three precompiled ``unpack_from``
    calls; any other goes through
    :func:`clutch_twin.bag.messages.decode_joint_state`.  Raises
    :class:`~clutch_twin.bag.messages.CdrError` for a bad buffer.
    """

    def __init__(self) -> None:
        self._size = -1
        self._fixed: tuple[tuple[int, int, bytes], ...] = ()
        self.names: tuple[str, ...] = ()
        self._arrays: tuple[tuple[struct.Struct, int], ...] = ()

    def decode(self, raw: bytes) -> tuple[int, tuple[str, ...], tuple[float, ...],
                                          tuple[float, ...], tuple[float, ...]]:
        if len(raw) == self._size:
            for a, b, blob in self._fixed:
                if raw[a:b] != blob:
                    break
            else:
                sec, nsec = _STAMP.unpack_from(raw, 4)
                (p, op), (v, ov), (e, oe) = self._arrays
                return (sec * _NS + nsec, self.names, p.unpack_from(raw, op),
                        v.unpack_from(raw, ov), e.unpack_from(raw, oe))
        stamp, names, pos, vel, eff = decode_joint_state(raw)
        self._learn(raw, len(names), (len(pos), len(vel), len(eff)))
        self.names = tuple(names)
        return stamp, self.names, tuple(pos), tuple(vel), tuple(eff)

    def _learn(self, raw: bytes, n_names: int, counts: tuple[int, int, int]) -> None:
        (flen,) = _U32.unpack_from(raw, 12)
        off = _align(16 + flen, 4) + 4
        for _ in range(n_names):
            off = _align(off, 4)
            (slen,) = _U32.unpack_from(raw, off)
            off += 4 + slen
        arrays = []
        fixed = []
        start = 12                      # after the stamp: frame id, names, counts, padding
        for count in counts:
            off = _align(off, 4) + 4
            if count:
                off = _align(off, 8)
            fixed.append((start, off, bytes(raw[start:off])))
            arrays.append((struct.Struct(f"<{count}d"), off))
            off += 8 * count
            start = off
        self._size = len(raw)
        self._fixed = tuple(fixed)
        self._arrays = tuple(arrays)


class JointField:
    """One field of one joint in a stream of JointState buffers (e.g. ``motor`` velocity)."""

    def __init__(self, joint: str, field: str) -> None:
        if field not in ("position", "velocity", "effort"):
            raise ValueError(f"JointState has no field {field!r}")
        self.joint = joint
        self._field = ("position", "velocity", "effort").index(field)
        self._decoder = JointStateDecoder()
        self._names: tuple[str, ...] | None = None
        self._index = -1

    def read(self, raw: bytes) -> tuple[int, float]:
        """``(stamp_ns, value)``; CdrError for a bad buffer, KeyError if the joint is missing."""
        stamp, names, *arrays = self._decoder.decode(raw)
        if names is not self._names:
            self._names = names
            self._index = names.index(self.joint) if self.joint in names else -1
        values = arrays[self._field]
        if self._index < 0 or self._index >= len(values):
            raise KeyError(f"no {('position', 'velocity', 'effort')[self._field]} of joint "
                           f"{self.joint!r} in {list(names)}")
        return stamp, values[self._index]


# --------------------------------------------------------------------- status


def program_status(program: str, state: str, step: int, step_name: str, reason: str,
                   hardware_id: str = "controller") -> bytes:
    """``controller/status`` as ``clutch_twin.bench.recording.BenchRecording.status`` writes it."""
    level = STATUS_LEVELS["ERROR"] if state == ABORTED else STATUS_LEVELS["OK"]
    return encode_status(program, level, state, hardware_id,
                         {"step": str(step), "step_name": step_name, "state": state,
                          "reason": reason})


def device_status(hardware_id: str, reason: str) -> bytes:
    """The ``controller/status`` a device node publishes when it trips (interlock, watchdog)."""
    return encode_status("", STATUS_LEVELS["ERROR"], ABORTED, hardware_id,
                         {"state": ABORTED, "reason": reason})


def status_fields(msg: DiagnosticStatus) -> tuple[str, str, str]:
    """``(state, reason, hardware_id)`` of a ``controller/status`` message."""
    values = {kv.key: kv.value for kv in msg.values}
    return values.get("state") or msg.message, values.get("reason", ""), msg.hardware_id


@dataclass(frozen=True)
class BenchInfo:
    """What ``internal/bench_info`` tells a controller: packs, ratios, device period [s]."""

    packs: tuple[str, ...]
    ratios: Mapping[str, float]
    device_period: float


def bench_info_status(packs: Sequence[str], ratios: Mapping[str, float], device_period: float,
                      hardware_id: str = "clutch_plant") -> bytes:
    """Serialized ``internal/bench_info`` (see the module doc)."""
    values = {"packs": ",".join(packs)}
    values.update({f"ratio.{k}": repr(float(ratios[k])) for k in packs})
    values["device_period"] = repr(float(device_period))
    return encode_status("bench_info", STATUS_LEVELS["OK"], "", hardware_id, values)


def parse_bench_info(msg: DiagnosticStatus) -> BenchInfo:
    """:class:`BenchInfo` of an ``internal/bench_info`` message; ValueError naming the key."""
    values = {kv.key: kv.value for kv in msg.values}
    if "packs" not in values:
        raise ValueError(f"{BENCH_INFO}: no value 'packs'")
    packs = tuple(check_packs([p for p in values["packs"].split(",") if p]))
    ratios = {}
    for k in packs:
        key = f"ratio.{k}"
        try:
            ratios[k] = float(values[key])
        except (KeyError, ValueError):
            raise ValueError(f"{BENCH_INFO}: {key} missing or not a number: "
                             f"{values.get(key)!r}") from None
    try:
        period = float(values["device_period"])
    except (KeyError, ValueError):
        raise ValueError(f"{BENCH_INFO}: device_period missing or not a number: "
                         f"{values.get('device_period')!r}") from None
    return BenchInfo(packs, ratios, period)


# --------------------------------------------------------------------- safety


class Watchdog:
    """Command watchdog of the DDS bench (see the module doc); times in ns of the node clock.

    ``armed``: watching; ``held``: disarmed by a status done/aborted (or a
    trip) until a status running or an estop release; nothing arms it while
    an estop is active.
    """

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self._timeout_ns = int(round(timeout * _NS))
        self.armed = False
        self.held = False
        self.estopped = False
        self.last_ns = 0
        self.trips = 0
        self._last_check = 0

    def command(self, now_ns: int) -> None:
        """An accepted command arrived."""
        self.last_ns = now_ns
        if not (self.held or self.estopped):
            self.armed = True

    def status(self, state: str, now_ns: int) -> None:
        """A ``controller/status`` in ``state`` arrived."""
        if state == RUNNING:
            self.held = False
            if not (self.armed or self.estopped):
                self.armed = True
                self.last_ns = now_ns
        elif state in (DONE, ABORTED):
            self.armed = False
            self.held = True

    def estop(self, active: bool) -> None:
        """No watching during an estop; its release clears the hold."""
        self.estopped = active
        self.armed = False
        if not active:
            self.held = False

    def check(self, now_ns: int) -> float | None:
        """Seconds without a command when the watchdog trips now, else None.

        A node that was itself not running for more than half the timeout (a
        starved process on a loaded machine) first takes the commands queued
        meanwhile: the check is deferred, unless the silence exceeds twice the
        timeout.
        """
        gap = now_ns - self._last_check if self._last_check else 0
        self._last_check = now_ns
        silence = now_ns - self.last_ns
        if (self.armed and silence > self._timeout_ns and gap > self._timeout_ns // 2
                and silence <= 2 * self._timeout_ns):
            return None
        if self.armed and silence > self._timeout_ns:
            self.armed = False
            self.held = True
            self.trips += 1
            return (now_ns - self.last_ns) / _NS
        return None


# ------------------------------------------------------------------ base node


class BenchNode(Node):
    """Base of the device nodes and the controller (spun on the EventsExecutor).

    Common parameters, rejected messages, estop, trips and CPU accounting.

    Attributes: ``common`` (:class:`CommonParams`), ``packs``, ``period`` [s],
    ``rejector``, ``estopped``, ``bench_started``, ``watchdog`` (or None),
    ``cpu_seconds`` (thread CPU time spent in this node's callbacks) and
    ``callbacks`` (their count), ``trip_reason`` (the first trip of this node,
    or None).
    """

    uses_events_executor = True


    def __init__(self, node_name: str, **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self.common: CommonParams = declare_dataclass_parameters(self, CommonParams)
        try:
            self.packs = check_packs(self.common.packs)
        except ValueError as exc:
            raise NodeParamError("packs", str(exc)) from None
        self.period = self.common.device_period
        self.rejector = Rejector(self)
        self.estopped = False
        self.cpu_seconds = 0.0
        self.callbacks = 0
        self.trip_reason: str | None = None
        self.bench_started = False
        self.watchdog: Watchdog | None = None
        self._estop_pub: Any = None
        self._status_pub: Any = None

    # ----------------------------------------------------------- plumbing
    def announce(self, detail: str = "") -> None:
        """Log that the node is up (the first log call of a process costs milliseconds:
        better here than in the first estop)."""
        text = f"up: packs {', '.join(self.packs)}, device period {self.period * 1e3:g} ms"
        self.get_logger().info(text + (f"; {detail}" if detail else ""))

    def now_ns(self) -> int:
        """Node clock [ns] (sim time when ``use_sim_time``)."""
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
        return self.create_subscription(msgtype, topic, self.metered(callback), qos, raw=raw)

    def timer(self, period: float, callback: Callable[[], Any]) -> Any:
        """A timer on the node's ROS clock (sim time honoured)."""
        return self.create_timer(period, self.metered(callback), clock=self.get_clock())

    def follow_joint_speed(self, joint: str) -> None:
        """Keep ``self.speed`` [rad/s] at the velocity of ``joint`` in ``truth/joint_states``
        (the device's own encoder); bad buffers are rejected."""
        self.speed = 0.0
        field = JointField(joint, "velocity")

        def on_truth(raw: bytes) -> None:
            try:
                _, self.speed = field.read(raw)
            except (CdrError, KeyError) as exc:
                self.rejector.reject(TRUTH_JOINTS, str(exc))
        self.subscribe(JointState, TRUTH_JOINTS, on_truth, LATEST_QOS, raw=True)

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
        return self.subscribe(Float64, topic, on_msg, COMMAND_QOS)

    def subscribe_estop(self) -> Any:
        """``estop``: calls :meth:`on_estop` on every change."""
        def on_msg(msg: Bool) -> None:
            active = bool(msg.data)
            if active != self.estopped:
                self.estopped = active
                self.get_logger().warning("estop: safe state" if active else "estop released")
                if self.watchdog is not None:
                    self.watchdog.estop(active)
                self.on_estop(active)
        return self.subscribe(Bool, ESTOP, on_msg, COMMAND_QOS)

    def follow_commands(self, own_topics: Sequence[str], watchdog: bool = False) -> None:
        """Listen to every command topic (``own_topics`` the node subscribes itself with
        :meth:`subscribe_command`) and to ``controller/status``: the first accepted command
        or a status running starts the bench (:meth:`start_bench`); with ``watchdog`` they
        also feed the command :class:`Watchdog`."""
        if watchdog:
            self.watchdog = Watchdog(self.common.watchdog_timeout)
        for topic in command_topics(self.packs):
            if topic not in own_topics:
                self.subscribe_command(topic)
        self.subscribe(DiagnosticStatus, STATUS, self._on_controller_status, STATUS_SUB_QOS)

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

    def check_watchdog(self, now_ns: int) -> None:
        """Trip when the watchdog has expired."""
        silence = self.watchdog.check(now_ns) if self.watchdog is not None else None
        if silence is not None:
            self.trip(f"watchdog: no command for {silence:.3f} s")

    def on_estop(self, active: bool) -> None:
        """Put the device in its safe state (``active``) or release it."""

    def destroy_node(self) -> None:
        schedule = getattr(self, "schedule", None)
        if isinstance(schedule, PeriodSchedule) and schedule.skipped_periods:
            log_late(self, f"{schedule.skipped_periods} device period(s) skipped: the timer was "
                     f"more than {schedule.max_catch_up} periods late", "warning")
        super().destroy_node()

    # ----------------------------------------------------------------- trip
    def enable_trips(self) -> None:
        """Create the ``estop`` and ``controller/status`` publishers :meth:`trip` uses."""
        self._estop_pub = self.create_publisher(Bool, ESTOP, COMMAND_QOS)
        self._status_pub = self.create_publisher(DiagnosticStatus, STATUS, STATUS_QOS)

    def trip(self, reason: str) -> None:
        """Safe state at once, then say why on ``controller/status`` and publish ``estop``."""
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
