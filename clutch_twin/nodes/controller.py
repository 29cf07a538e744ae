"""Node ``controller``: runs a shift program on the bench over its topic contract (DESIGN §3).

The core's :class:`~clutch_twin.programs.executor.ProgramExecutor` runs at
``rate`` on the node's ROS clock, on the MEASURED sensor topics only (the
latest ``sensors/torque_speed/*``, ``sensors/pressure/<k>`` and
``sensors/temperature/<k>``; on a bench without packs, the centrifugal dyno, the drive and
drum speeds of ``sensors/tachometers`` and the torque of ``sensors/torque_speed/load``, and
``load_motor/torque_command`` is sent too); the pack ratios come from the latched
``internal/bench_info`` of the plant, the dry clutches' initial actuator
commands (the kiss point the program's profiles start from) from the latched
``internal/actuator_info`` of ``clutch_actuator``.  While a program runs, the command
topics (``valve/<k>/command`` or, for a dry clutch, ``actuator/<k>/command``,
``motor/speed_command``,
``brake/current_command``, ``motor/torque_limit`` once set) are published on
change and all of them at least at ``command_rate`` (the bench watchdog's
heartbeat); after the end they hold their last values and nothing more is
sent.

``controller/status`` (diagnostic_msgs/DiagnosticStatus, transient-local;
the same fields the in-process runner writes): ``name`` = program name,
``message`` = state (idle, running, done, aborted), ``hardware_id`` =
``controller``, level ERROR when aborted, else OK; values ``step`` (index,
-1 before the start), ``step_name``, ``state``, ``reason``.  Published on
change and at ``status_rate``.

Start: with ``autostart`` and a ``program``, as soon as the bench is up
(``internal/bench_info`` and both shaft sensors received); otherwise with
the ``controller/start`` service (std_srvs/Trigger), which also restarts a
finished program.  ``program`` may be set at run time (``ros2 param set``)
while no program runs; the file is validated before it is accepted.
``controller/abort`` (std_srvs/Trigger) aborts a running program: the commands
go to the safe state (valves 0, motor speed 0, brake current kept); on a
program that is not running it answers failure and changes nothing.  The
controller publishes ``internal/heartbeat`` (std_msgs/Header) at
``command_rate`` from a timer of its own (the bench watchdog's sign of life).  An ``estop`` true, or a
``controller/status`` in state aborted from another node (an interlock or
watchdog trip), aborts the program with that reason; an abort by ``estop`` takes the cause
another node reports within :data:`CAUSE_WINDOW` (the launcher's "node X died", published with
its e-stop: the two topics may be taken in either order), as ``<cause> (estop)``.  The node itself never
exits when the program ends: whoever started it watches the status.
Parameters: ``/**`` common ones and
:class:`~clutch_twin.bench.config_model.ControllerParams`.
"""
from __future__ import annotations

from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import FluidPressure, JointState, Temperature
from std_msgs.msg import Float64, Header
from std_srvs.srv import Trigger

from clutch_twin.bag.messages import (
    CdrError, decode_fluid_pressure, decode_temperature, encode_float64)
from clutch_twin.bench.config_model import ControllerParams
from clutch_twin.nodes.common import (
    COMMAND_QOS, STATUS_QOS, NodeParamError, declare_dataclass_parameters, qos, run_node)
from clutch_twin.nodes.wiring import (
    BENCH_INFO, BRAKE_COMMAND, HEARTBEAT, INFO_QOS, LATEST_QOS, LOAD_SHAFT, LOAD_TORQUE_COMMAND,
    SHAFT_TOPICS, TACHOMETERS, SPEED_COMMAND, STATUS,
    STATUS_SUB_QOS, TORQUE_LIMIT, BenchInfo, BenchNode, JointStateDecoder, parse_bench_info,
    PeriodSchedule, program_status, sensor_pressure, sensor_temperature, status_fields,
    valve_command)
from clutch_twin.nodes.names import ACTUATOR_INFO, actuator_command
from clutch_twin.nodes.status import parse_actuator_info
from clutch_twin.programs.executor import (
    ABORTED, IDLE, RUNNING, Commands, Measurements, ProgramExecutor)
from clutch_twin.programs.schema import Program, ProgramError, load_program

NODE_NAME = "controller"
_NS = 1_000_000_000
#: an abort by ``estop`` adopts the cause another node reports within this window [s]
CAUSE_WINDOW = 2.0


class Controller(BenchNode):
    """Shift-program controller on the measured sensor topics."""

    same_period_inputs = ("sensors/",)   # lockstep: the readings of this period

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params: ControllerParams = declare_dataclass_parameters(
            self, ControllerParams, read_only=False)
        self.program: Program | None = None
        if self.params.program:
            try:
                self.program = load_program(self.params.program, self.packs)
            except ProgramError as exc:
                raise NodeParamError("program", str(exc)) from None
        self.bench: BenchInfo | None = None
        self.program_executor: ProgramExecutor | None = None
        self.started = False
        self.speed = {"input": float("nan"), "output": float("nan")}
        self.torque = {"input": 0.0, "output": 0.0}
        self.pressure: dict[str, float] = {}
        self.temperature: dict[str, float] = {}
        self._sent: dict[str, float] = {}
        #: dry clutches' initial commands (internal/actuator_info of clutch_actuator)
        self.actuator_initial: dict[str, float] = {}
        self._last_heartbeat = 0
        self._heartbeat_ns = int(round(_NS / self.params.command_rate))
        planned = self._initial_commands()
        planned.actuator.update({k: 0.0 for k in _actuated(self.program)})
        self._cmd_pubs = {t: self.create_publisher(Float64, t, COMMAND_QOS)
                          for t in self._command_values(planned)}
        self._cmd_pubs[TORQUE_LIMIT] = self.create_publisher(Float64, TORQUE_LIMIT, COMMAND_QOS)
        if not self.packs:      # the centrifugal dyno: its load motor, tachometers, torque meter
            self._tach_decoder = JointStateDecoder()
            self._cmd_pubs[LOAD_TORQUE_COMMAND] = self.create_publisher(
                Float64, LOAD_TORQUE_COMMAND, COMMAND_QOS)
            self.subscribe(JointState, TACHOMETERS, self._on_tachometers, LATEST_QOS, raw=True)
            self.subscribe(JointState, LOAD_SHAFT, self._shaft_handler("output", LOAD_SHAFT,
                                                                       speed=False),
                           LATEST_QOS, raw=True)
        self._status_pub = self.create_publisher(DiagnosticStatus, STATUS, STATUS_QOS)
        #: when an ``estop`` aborted the program [ns], and the cause another node gave for it
        self._estop_abort_ns: int | None = None
        self._cause: str | None = None
        self.subscribe(DiagnosticStatus, BENCH_INFO, self._on_bench_info, INFO_QOS)
        self.subscribe(DiagnosticStatus, ACTUATOR_INFO, self._on_actuator_info, INFO_QOS)
        for side, topic in SHAFT_TOPICS.items() if self.packs else ():
            self.subscribe(JointState, topic, self._shaft_handler(side, topic), LATEST_QOS,
                           raw=True)
        for k in (k for k in self.packs if k not in _actuated(self.program)):  # wet packs
            self.subscribe(FluidPressure, sensor_pressure(k), self._pressure_handler(k),
                           LATEST_QOS, raw=True)
            self.subscribe(Temperature, sensor_temperature(k), self._temperature_handler(k),
                           LATEST_QOS, raw=True)
        self.subscribe_estop()
        self.subscribe(DiagnosticStatus, STATUS, self._on_status, STATUS_SUB_QOS)
        self.create_service(Trigger, "controller/start", self.metered(self._srv_start))
        self.create_service(Trigger, "controller/abort", self.metered(self._srv_abort))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._program_timer = self.timer(1.0 / self.params.rate, self._tick)
        self._program_timer.cancel()
        if self.lockstep is not None:
            # lockstep: the program advances in the handshake, every `every`-th device period
            self.schedule = PeriodSchedule(self.period)
            self._every = max(1, int(round(1.0 / (self.params.rate * self.period))))
            self._start_index = 0
            self._lockstep_timer = self.period_timer(self._lockstep_period)
        self._status_timer = self.timer(1.0 / self.params.status_rate, self._status_tick)
        # the watchdog's heartbeat: own timer, own topic, whatever the program does
        self._heartbeat_pub = self.create_publisher(Header, HEARTBEAT, qos("heartbeat"))
        self._heartbeat = Header(frame_id=self.get_name())
        self._heartbeat_timer = self.timer(1.0 / self.params.command_rate, self._beat)
        self._publish_status()
        self.announce(f"program {self.program.name!r}" if self.program else "no program")

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> str:
        """idle, running, done or aborted."""
        return self.program_executor.status.state if self.program_executor is not None else IDLE

    @property
    def ready(self) -> bool:
        """The bench is up: its info, both shaft speeds and the initial command of every
        dry clutch the program actuates have arrived."""
        return (self.bench is not None and all(v == v for v in self.speed.values())
                and _actuated(self.program) <= set(self.actuator_initial))

    def measurements(self, t: float) -> Measurements:
        """What the program sees at ``t`` [s]: the latest sensor readings."""
        s, q = self.speed, self.torque
        return Measurements(t, s["input"], s["output"], q["input"], q["output"],
                            dict(self.pressure), dict(self.temperature))

    def start(self) -> str | None:
        """Start (or restart) the program now; the reason it cannot, or None."""
        if self.program is None:
            return "no program (set the program parameter)"
        if not self.ready:
            return ("the bench is not up (no internal/bench_info, shaft sensors or "
                    "internal/actuator_info yet)")
        if self.estopped:
            return "estop is active (publish estop false first)"
        if self.state == RUNNING:
            return f"program {self.program.name!r} is already running"
        if self.program_executor is None or self.program_executor.program is not self.program:
            try:
                self.program_executor = ProgramExecutor(
                    self.program, self.packs, self.bench.ratios, self._initial_commands())
            except ProgramError as exc:
                return str(exc)
        now = self.now_ns()
        self.program_executor.start(now / _NS)
        self._estop_abort_ns = self._cause = None
        self.started = True
        self.get_logger().info(f"program {self.program.name!r} started")
        if self.lockstep is None:
            self._program_timer.reset()
        else:
            self._start_index = self.schedule.index
        self._step(now, force_commands=True)
        return None

    def abort(self, reason: str) -> bool:
        """Abort the running program now (commands to the safe state); False if none runs."""
        if self.program_executor is None or self.state != RUNNING:
            return False
        was = self.state
        now = self.now_ns()
        self.program_executor.abort(reason, now / _NS)
        if was != ABORTED:
            self.get_logger().error(f"program aborted: {reason}")
        self._step(now, force_commands=was == RUNNING)
        return True

    # -------------------------------------------------------------- callbacks
    def _initial_commands(self) -> Commands:
        return Commands({k: 0.0 for k in self.packs}, 0.0, None, 0.0, dict(self.actuator_initial))

    def _on_actuator_info(self, msg: DiagnosticStatus) -> None:
        try:
            initial = parse_actuator_info(msg)
        except ValueError as exc:
            self.rejector.reject(ACTUATOR_INFO, str(exc))
            return
        initial = {k: c for k, c in initial.items() if k in self.packs}
        if initial != self.actuator_initial and self.state != RUNNING:
            self.actuator_initial = initial
            self.program_executor = None        # started anew from these initial commands

    def _on_bench_info(self, msg: DiagnosticStatus) -> None:
        try:
            info = parse_bench_info(msg)
        except ValueError as exc:
            self.rejector.reject(BENCH_INFO, str(exc))
            return
        if list(info.packs) != self.packs:
            self.rejector.reject(BENCH_INFO, f"the bench has packs {', '.join(info.packs)}, "
                                 f"this controller {', '.join(self.packs)}")
            return
        if self.bench is None:
            self.get_logger().info("bench up: ratios " + ", ".join(
                f"{k} {r:g}" for k, r in info.ratios.items()))
        self.bench = info

    def _on_tachometers(self, raw: bytes) -> None:
        """The dyno: the program sees the drive tachometer as input, the drum's as output
        speed (as in-process, :mod:`clutch_twin.bench.centrifugal`)."""
        try:
            _, names, _, vel, _ = self._tach_decoder.decode(raw)
            w_in, w_out = vel[names.index("drive")], vel[names.index("drum")]
        except (CdrError, ValueError, IndexError) as exc:
            self.rejector.reject(TACHOMETERS, str(exc))
            return
        if self.rejector.accept(TACHOMETERS, w_in) and self.rejector.accept(TACHOMETERS, w_out):
            self.speed["input"], self.speed["output"] = w_in, w_out

    def _shaft_handler(self, side: str, topic: str, speed: bool = True) -> Any:
        decoder = JointStateDecoder()

        def on_msg(raw: bytes) -> None:
            try:
                _, _, _, vel, eff = decoder.decode(raw)
            except CdrError as exc:
                self.rejector.reject(topic, str(exc))
                return
            if not (vel and eff):
                self.rejector.reject(topic, "no velocity or effort")
                return
            w, q = vel[0], eff[0]
            if self.rejector.accept(topic, w) and self.rejector.accept(topic, q):
                if speed:
                    self.speed[side] = w
                self.torque[side] = q
        return on_msg

    def _pressure_handler(self, k: str) -> Any:
        topic = sensor_pressure(k)

        def on_msg(raw: bytes) -> None:
            try:
                _, p, _ = decode_fluid_pressure(raw)
            except CdrError as exc:
                self.rejector.reject(topic, str(exc))
                return
            if self.rejector.accept(topic, p):
                self.pressure[k] = p
        return on_msg

    def _temperature_handler(self, k: str) -> Any:
        topic = sensor_temperature(k)

        def on_msg(raw: bytes) -> None:
            try:
                _, temp, _ = decode_temperature(raw)
            except CdrError as exc:
                self.rejector.reject(topic, str(exc))
                return
            if self.rejector.accept(topic, temp):
                self.temperature[k] = temp
        return on_msg

    def on_estop(self, active: bool) -> None:
        if active and self.state == RUNNING and self.abort("estop"):
            self._estop_abort_ns = self.now_ns()

    def _on_status(self, msg: DiagnosticStatus) -> None:
        state, reason, who = status_fields(msg)
        if who == self.get_name() or state != ABORTED:
            return
        cause = f"{who}: {reason}" if who else reason
        if self.state == RUNNING:
            self.abort(cause)
        elif (self._estop_abort_ns is not None and self._cause is None
              and self.now_ns() - self._estop_abort_ns <= CAUSE_WINDOW * _NS):
            self._cause = f"{cause} (estop)"
            self.get_logger().error(f"cause of the estop: {cause}")
            self._publish_status()

    def _srv_start(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        why = self.start()
        response.success = why is None
        response.message = why or f"program {self.program.name!r} started"
        return response

    def _srv_abort(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        response.success = self.abort("abort service")
        if response.success:
            response.message = f"program {self.program_executor.program.name!r}: {self.state}"
        elif self.program_executor is None:
            response.message = "no program was started"
        else:
            response.message = (f"program {self.program_executor.program.name!r} is not "
                                f"running ({self.state}): nothing to abort")
        return response

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        for p in params:
            if p.name != "program":
                return SetParametersResult(successful=False,
                                           reason=f"{p.name} cannot change at run time")
            if self.state == RUNNING:
                return SetParametersResult(successful=False,
                                           reason="a program is running (abort it first)")
            if not isinstance(p.value, str):
                return SetParametersResult(successful=False, reason="program must be a path")
            try:
                program = load_program(p.value, self.packs) if p.value else None
            except ProgramError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.program = program
            self.program_executor = None
            for k in _actuated(program):
                if actuator_command(k) not in self._cmd_pubs:
                    self._cmd_pubs[actuator_command(k)] = self.create_publisher(
                        Float64, actuator_command(k), COMMAND_QOS)
            self.started = False
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ timers
    def _tick(self) -> None:
        if self.program_executor is None or self.state != RUNNING:
            self._program_timer.cancel()
            return
        self._step(self.now_ns())

    def _beat(self) -> None:
        self._heartbeat.stamp = self.get_clock().now().to_msg()
        self._heartbeat_pub.publish(self._heartbeat)

    def _autostart_due(self) -> bool:
        return (not self.started and self.params.autostart and self.program is not None
                and self.ready and not self.estopped)

    def _status_tick(self) -> None:
        if self.lockstep is None and self._autostart_due():
            self.start()
            return
        self._publish_status()

    def _lockstep_period(self) -> None:
        """One device period of the lockstep handshake: start, or one program update."""
        if not self.schedule.due(self.now_ns()):
            return
        self.schedule.next_stamp()
        if self._autostart_due():
            self.start()
        elif (self.program_executor is not None and self.state == RUNNING
              and (self.schedule.index - self._start_index) % self._every == 0):
            self._step(self.schedule.stamp_ns)

    def _step(self, now: int, force_commands: bool = False) -> None:
        ex = self.program_executor
        assert ex is not None
        if ex.status.state == RUNNING:
            cmds = ex.update(self.measurements(now / _NS))
        else:
            cmds = ex.commands
        heartbeat = force_commands or (ex.status.state == RUNNING
                                       and now - self._last_heartbeat >= self._heartbeat_ns)
        if heartbeat:
            self._last_heartbeat = now
        for topic, value in self._command_values(cmds).items():
            if heartbeat or self._sent.get(topic) != value:
                pub = self._cmd_pubs.get(topic)
                if pub is None:
                    pub = self._cmd_pubs[topic] = self.create_publisher(Float64, topic,
                                                                        COMMAND_QOS)
                pub.publish(encode_float64(value))
                self._sent[topic] = value
        if ex.status_changed:
            self._publish_status()
        if ex.finished:
            self._program_timer.cancel()

    def _command_values(self, cmds: Commands) -> dict[str, float]:
        values = {valve_command(k): v for k, v in cmds.valve.items() if k not in cmds.actuator}
        values.update({actuator_command(k): v for k, v in cmds.actuator.items()})
        values[SPEED_COMMAND] = cmds.motor_speed
        values[BRAKE_COMMAND] = cmds.brake_current
        if cmds.motor_torque_limit is not None:
            values[TORQUE_LIMIT] = cmds.motor_torque_limit
        if cmds.load_motor_torque is not None and LOAD_TORQUE_COMMAND in self._cmd_pubs:
            values[LOAD_TORQUE_COMMAND] = cmds.load_motor_torque
        return values

    def _publish_status(self) -> None:
        if self.program_executor is not None:
            st = self.program_executor.status
            name, state, step, step_name, reason = (st.program, st.state, st.step_index,
                                                    st.step_name, st.reason)
            if state == ABORTED and self._cause is not None:
                reason = self._cause
        else:
            name = self.program.name if self.program is not None else ""
            state, step, step_name, reason = IDLE, -1, "", ""
        self._status_pub.publish(program_status(name, state, step, step_name, reason,
                                                self.get_name()))


def _actuated(program: Program | None) -> set[str]:
    """The dry clutches whose release actuator ``program`` commands."""
    if program is None:
        return set()
    return {k for step in program.steps for k in step.set.actuator}


def create_node(**node_kwargs: Any) -> Controller:
    """The ``controller`` node (see :mod:`clutch_twin.nodes.table`)."""
    return Controller(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
