"""What every clutch_twin node shares: QoS, environment, parameters, main().

* QoS profiles of the topic contract (DESIGN §3): bench publishers are
  RELIABLE / KEEP_LAST(10) / VOLATILE, so that both sensor-data (best-effort)
  subscribers and the reliable recorder connect to them.
* :func:`localhost_env`: the environment for child processes that keeps DDS on
  this machine (DESIGN §5).
* :func:`declare_dataclass_parameters`: one ROS parameter per field of a
  params dataclass (``clutch_twin.physics.params.param``), with the unit in
  the description, read back into a validated instance.
* :func:`run_node`: the thin ``main()`` of every node executable.
* :class:`Rejector`: throttled warnings for rejected command values.

No physics here; nothing below ``clutch_twin.physics`` imports this module.
"""
from __future__ import annotations

import dataclasses
import importlib
import math
import os
import signal
import sys
import threading
import time
import typing
from typing import Any, Callable, Mapping, Sequence

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from clutch_twin.nodes.names import QOS
from clutch_twin.physics.params import ParamError, check_bounds

__all__ = [
    "BENCH_QOS", "COMMAND_QOS", "RECORDER_QOS", "STATUS_QOS", "NAMESPACE",
    "NodeParamError", "Rejector", "qos", "reliable_qos", "declare_dataclass_parameters", "localhost_env", "log_late",
    "ShutdownSignals", "message_class", "run_node", "run_nodes", "spin_node", "spin_nodes",
]

#: The bench namespace of DESIGN §3 (nodes are started with ``__ns:=/bench``).
NAMESPACE = "/bench"

def reliable_qos(depth: int, *, latched: bool = False) -> QoSProfile:
    """RELIABLE, KEEP_LAST ``depth``; TRANSIENT_LOCAL when ``latched``, else VOLATILE."""
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE,
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def qos(name: str) -> QoSProfile:
    """The rclpy profile of entry ``name`` of :data:`clutch_twin.nodes.names.QOS`."""
    spec = QOS[name]
    return reliable_qos(spec.depth, latched=spec.latched)


#: Every bench publisher (sensors, truth, clock): reliable, so the recorder
#: gets every sample; best-effort subscribers connect too.
BENCH_QOS = qos("bench")

#: Command topics (valve, motor, brake, estop), publishers and subscribers.
COMMAND_QOS = qos("command")

#: ``controller/status`` publisher: reliable and transient-local, so a late
#: subscriber (the launcher, the recorder) still sees the last state.
STATUS_QOS = qos("status")

#: The recorder's subscriptions: reliable, with a deep queue so that a
#: momentarily slow bag write does not drop 1 kHz samples.
RECORDER_QOS = qos("recorder")

DISCOVERY_RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"


class NodeParamError(ValueError):
    """A node's ROS parameter has the wrong type or an invalid value.

    ``name`` is the full ROS parameter name (prefix included).
    """

    def __init__(self, name: str, reason: str) -> None:
        super().__init__(f"parameter {name}: {reason}")
        self.name = name
        self.reason = reason


# --------------------------------------------------------------------- env


def localhost_env(env: Mapping[str, str] | None = None, domain_id: int | None = None,
                  ament_prefix: str | os.PathLike[str] | None = None) -> dict[str, str]:
    """A copy of ``env`` (default ``os.environ``) that keeps DDS on this host.

    Sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the variable is
    already set, ``ROS_DOMAIN_ID`` when ``domain_id`` is given, and prepends
    ``ament_prefix`` to ``AMENT_PREFIX_PATH`` when given.
    """
    out = dict(os.environ if env is None else env)
    if not out.get(DISCOVERY_RANGE_VAR):
        out[DISCOVERY_RANGE_VAR] = "LOCALHOST"
    if domain_id is not None:
        if not 0 <= int(domain_id) <= 232:
            raise ValueError(f"ROS_DOMAIN_ID must be in 0..232, got {domain_id}")
        out["ROS_DOMAIN_ID"] = str(int(domain_id))
    if ament_prefix is not None:
        parts = [p for p in out.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
        out["AMENT_PREFIX_PATH"] = os.pathsep.join([os.fspath(ament_prefix), *parts])
    return out


def ensure_localhost_discovery() -> None:
    """Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in this process unless set.

    Must run before ``rclpy.init`` (the RMW reads it when the context starts).
    """
    if not os.environ.get(DISCOVERY_RANGE_VAR):
        os.environ[DISCOVERY_RANGE_VAR] = "LOCALHOST"


def env_domain_id(env: Mapping[str, str] | None = None) -> int | None:
    """``ROS_DOMAIN_ID`` of ``env`` (default ``os.environ``) as int, or None."""
    value = (os.environ if env is None else env).get("ROS_DOMAIN_ID", "").strip()
    return int(value) if value else None


# ----------------------------------------------------------------- messages


def message_class(msgtype: str) -> type:
    """The rclpy message class of ``"pkg/msg/Name"`` (also ``"pkg/Name"``).

    Raises ``LookupError`` naming the type when its Python package is missing.
    """
    parts = msgtype.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise LookupError(f"{msgtype!r} is not a message type name like pkg/msg/Name")
    pkg, kind, name = parts
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise LookupError(f"message type {msgtype} is not available to rclpy: {exc}") from None


# --------------------------------------------------------------- parameters

_SCALARS: dict[type, str] = {float: "double", int: "integer", bool: "bool", str: "string"}


def _field_kind(tp: Any, name: str) -> tuple[type, bool]:
    """``(element type, is_list)`` of a dataclass field's annotation."""
    origin = typing.get_origin(tp)
    if origin in (list, tuple, Sequence):
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        elem = args[0] if args else float
        if elem not in _SCALARS:
            raise TypeError(f"field {name}: list of {elem!r} cannot be a ROS parameter")
        return elem, True
    if tp in _SCALARS:
        return tp, False
    raise TypeError(f"field {name}: type {tp!r} cannot be a ROS parameter")


def _coerce_scalar(elem: type, value: Any, name: str) -> Any:
    if elem is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise NodeParamError(name, f"must be a number, got {value!r}")
        return float(value)
    if elem is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise NodeParamError(name, f"must be an integer, got {value!r}")
        return int(value)
    if elem is bool:
        if not isinstance(value, bool):
            raise NodeParamError(name, f"must be true or false, got {value!r}")
        return value
    if not isinstance(value, str):
        raise NodeParamError(name, f"must be a string, got {value!r}")
    return value


def _constraints_text(meta: Mapping[str, Any]) -> str:
    parts = []
    if meta.get("min") is not None:
        parts.append(f"{'>' if meta.get('min_exclusive') else '>='} {meta['min']:g}")
    if meta.get("max") is not None:
        parts.append(f"<= {meta['max']:g}")
    if meta.get("choices"):
        parts.append("one of " + ", ".join(meta["choices"]))
    return "; ".join(parts)


def declare_dataclass_parameters(node: Node, cls: type, prefix: str = "", *,
                                 read_only: bool = True) -> Any:
    """Declare one ROS parameter per field of params dataclass ``cls``, read them back.

    Parameter names are ``prefix + field`` (use ``prefix="k1."`` for a nested
    section ``k1: {...}`` of the params file): the same names as in the
    params file.  A field whose type is itself a dataclass declares its
    fields under ``field.`` (as :func:`clutch_twin.config.build` reads them).
    The description is ``"{doc} [{unit}]"``, the bounds go in
    ``additional_constraints``; integers are accepted for float fields.
    Returns a ``cls`` instance checked with
    :func:`clutch_twin.physics.params.check_bounds`; raises
    :class:`NodeParamError` naming the ROS parameter otherwise.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            values[f.name] = declare_dataclass_parameters(node, tp, f"{prefix}{f.name}.",
                                                          read_only=read_only)
            continue
        if not f.metadata or "unit" not in f.metadata or not f.init:
            continue
        name = prefix + f.name
        elem, is_list = _field_kind(tp, name)
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        descriptor = ParameterDescriptor(
            name=name,
            description=f"{f.metadata['doc']} [{f.metadata['unit']}]",
            additional_constraints=_constraints_text(f.metadata),
            read_only=read_only,
            dynamic_typing=True,  # accept 2 for 2.0; the type is checked below
        )
        declared = node.declare_parameter(name, list(default) if is_list else default,
                                          descriptor)
        value = declared.value
        if is_list:
            if value is None:
                value = []
            if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
                raise NodeParamError(name, f"must be a list, got {value!r}")
            value = [_coerce_scalar(elem, v, name) for v in value]
        else:
            value = _coerce_scalar(elem, value, name)
        values[f.name] = value
    obj = cls(**values)
    try:
        check_bounds(obj)
    except ParamError as exc:
        raise NodeParamError(prefix + exc.key, exc.reason) from None
    return obj


# ------------------------------------------------------------------ rejects


class Rejector:
    """Counts and reports rejected incoming values, at most one warning per period.

    ``accept(topic, value, lo, hi)`` is True for a finite value inside the
    (inclusive) bounds; otherwise it counts the rejection and logs a warning
    naming the topic, the reason and how many were rejected since the last
    warning, at most once per ``period`` [s] per topic.
    """

    def __init__(self, node: Node, period: float = 1.0) -> None:
        self._logger = node.get_logger()
        self._period = period
        self._last: dict[str, float] = {}
        self._pending: dict[str, int] = {}
        self.rejected: dict[str, int] = {}

    def check(self, value: float, lo: float | None = None, hi: float | None = None) -> str | None:
        """The reason ``value`` is rejected, or None when it is accepted."""
        if isinstance(value, bool):
            return None
        if not math.isfinite(value):
            return f"{value!r} is not finite"
        if lo is not None and value < lo:
            return f"{value:g} is below {lo:g}"
        if hi is not None and value > hi:
            return f"{value:g} is above {hi:g}"
        return None

    def accept(self, topic: str, value: float, lo: float | None = None,
               hi: float | None = None) -> bool:
        reason = self.check(value, lo, hi)
        if reason is None:
            return True
        self.reject(topic, reason)
        return False

    def reject(self, topic: str, reason: str) -> None:
        """Count one rejected message on ``topic``; warn (throttled)."""
        self.rejected[topic] = self.rejected.get(topic, 0) + 1
        self._pending[topic] = self._pending.get(topic, 0) + 1
        now = time.monotonic()
        if now - self._last.get(topic, -math.inf) >= self._period:
            count = self._pending.pop(topic)
            self._last[topic] = now
            self._logger.warning(f"{topic}: rejected {count} message(s): {reason}")


def log_late(node: Node, text: str, level: str = "info") -> None:
    """Log ``text`` through ``node``'s logger, or to stderr once its context is shut down.

    rclpy cannot publish to ``/rosout`` once the context is shut down (a
    ``destroy_node()`` may run after that); closing messages go through here.
    """
    if node.context.ok():
        getattr(node.get_logger(), level)(text)
    else:
        sys.stderr.write(f"[{level.upper()}] [{node.get_fully_qualified_name().lstrip('/')}]: "
                         f"{text}\n")


# --------------------------------------------------------------------- main


class ShutdownSignals:
    """While active, SIGINT and SIGTERM set :attr:`event` instead of killing the process.

    The node loop polls the event between executor iterations, so shutdown
    never races a callback or the executor's wait set (rclpy's own handlers
    shut the context down from another thread, which makes ``spin()`` raise
    at arbitrary points).  A second signal raises ``KeyboardInterrupt``, for
    a process stuck in its shutdown.  Only the main thread can install
    handlers; elsewhere this is a no-op.
    """

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: Any) -> None:
        if self.event.is_set():
            raise KeyboardInterrupt
        self.signum = signum
        self.event.set()

    def __enter__(self) -> ShutdownSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: Any) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()


def wants_events_executor(node: Node) -> bool:
    """True for nodes that declare ``uses_events_executor`` (the device nodes and the controller).

    rclpy's EventsExecutor halves the CPU of the 1 kHz device nodes, but it
    crashes on raw subscriptions whose callback takes the message info and
    busy-spins with steady-clock timers (rclpy 7.1,
    benchmarks/ros_endpoint_cost.py), so the recorder, replayer and clock stay
    on the SingleThreadedExecutor.
    """
    return bool(getattr(node, "uses_events_executor", False))


def make_executor(context: Context, events: bool) -> Any:
    """An EventsExecutor (``events``) or a SingleThreadedExecutor on ``context``."""
    if events:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_node(node: Node, context: Context | None = None,
              until: Callable[[], bool] | None = None, period: float = 0.1) -> None:
    """Spin ``node`` until shutdown or ``until()`` (checked at least every ``period`` [s]).

    The executor is chosen by :func:`wants_events_executor`.
    """
    spin_nodes([node], context, until, period)


def _spin_while(executor: Any, stop: threading.Event) -> None:
    """Spin ``executor`` until ``stop`` is set or its context shuts down (a thread)."""
    try:
        while not stop.is_set() and executor.context.ok():
            executor.spin_once(timeout_sec=0.05)
    except Exception:  # noqa: BLE001 - the context went away under us at shutdown
        pass


def spin_nodes(nodes: Sequence[Node], context: Context | None = None,
               until: Callable[[], bool] | None = None, period: float = 0.1) -> None:
    """Spin ``nodes`` until shutdown or ``until()`` (checked at least every ``period`` [s]).

    Nodes that want the EventsExecutor (:func:`wants_events_executor`) share
    one in this thread; the others (recorder, replayer, clock) share a
    SingleThreadedExecutor, in a second thread when both kinds are present.
    """
    if not nodes:
        return
    context = context or nodes[0].context
    fast = [n for n in nodes if wants_events_executor(n)]
    rest = [n for n in nodes if not wants_events_executor(n)]
    executor = make_executor(context, bool(fast))
    main = fast or rest
    for node in main:
        executor.add_node(node)
    stop = threading.Event()
    other = thread = None
    if fast and rest:
        other = SingleThreadedExecutor(context=context)
        for node in rest:
            other.add_node(node)
        thread = threading.Thread(target=_spin_while, args=(other, stop), daemon=True)
        thread.start()
    try:
        while executor.context.ok() and not (until is not None and until()):
            executor.spin_once(timeout_sec=period)
    finally:
        stop.set()
        if thread is not None:
            thread.join(5.0)
        for ex, group in ((executor, main), (other, rest if other is not None else [])):
            if ex is None:
                continue
            for node in group:
                ex.remove_node(node)
            ex.shutdown(timeout_sec=0)


def run_node(node_factory: Callable[..., Node], args: Sequence[str] | None = None) -> int:
    """The ``main()`` of a node executable; returns the exit code.

    ``rclpy.init(args)``, ``node_factory()`` (called without arguments, the
    node reads its ROS arguments from the global context), spin until
    SIGINT or SIGTERM (both handled alike, see :class:`ShutdownSignals`) or
    until the node's optional ``done()`` is True; then always
    ``node.destroy_node()`` (recorders close their bags there) and
    ``rclpy.try_shutdown()``.  Exit codes: 0 normal (or the node's
    ``exit_code`` attribute), 2 invalid parameters, 1 other errors.
    """
    return run_nodes(lambda context: [node_factory()], args)


def run_nodes(nodes_factory: Callable[[Context], Sequence[Node]],
              args: Sequence[str] | None = None, name: str | None = None) -> int:
    """:func:`run_node` for several nodes in one process (the composed bench).

    ``nodes_factory(context)`` creates them (destroying what it made on an
    error); they are spun by :func:`spin_nodes` until a signal or until any
    node's ``done()`` is True, then destroyed in reverse order, a node with
    ``destroy_last`` (the recorder) after all others, and the context shut down.  The exit code is the highest ``exit_code`` of the nodes.
    """
    ensure_localhost_discovery()
    argv = list(sys.argv if args is None else args)
    nodes: list[Node] = []
    code = 0
    with ShutdownSignals() as signals:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        try:
            nodes = list(nodes_factory(rclpy.get_default_context()))
            finished = [n for n in nodes if callable(getattr(n, "done", None))]
            spin_nodes(nodes, until=lambda: signals.event.is_set()
                       or any(n.done() for n in finished))
            code = max([int(getattr(n, "exit_code", 0) or 0) for n in nodes] or [0])
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except NodeParamError as exc:
            sys.stderr.write(f"{name or _exe_name(argv)}: {exc}\n")
            code = 2
        finally:
            # A device process whose middleware teardown hangs (seen once in a CI run: a
            # sensor node ignored SIGINT and SIGTERM after its loop had ended) exits anyway
            # after TEARDOWN_TIMEOUT; a process that records (``destroy_last``) never does,
            # it must close its bag.
            guard = None
            if not any(getattr(n, "destroy_last", False) for n in nodes):
                guard = threading.Timer(TEARDOWN_TIMEOUT, _teardown_stuck,
                                        (name or _exe_name(argv), code))
                guard.daemon = True
                guard.start()
                _arm_teardown_alarm()
            # reverse order, nodes that record (``destroy_last``) after all others, so the
            # bag gets everyone's closing messages (final /diagnostics)
            for node in sorted(reversed(nodes), key=lambda n: bool(getattr(n, "destroy_last",
                                                                           False))):
                node.destroy_node()
            rclpy.try_shutdown()
            if guard is not None:
                guard.cancel()
                _disarm_teardown_alarm()
    return code


#: s; longest a device process may spend destroying its nodes and shutting rclpy down
TEARDOWN_TIMEOUT = 5.0


#: s; a teardown that holds the GIL (the timer above cannot run) ends by SIGALRM after this
TEARDOWN_ALARM = 7


def _arm_teardown_alarm() -> None:
    """Kernel-level fallback of the teardown guard (main thread only).

    The guard timer needs the GIL; a teardown stuck inside the middleware while holding it
    (SIGINT and SIGTERM then do nothing either: Python handlers need the GIL too) is dumped
    by faulthandler's own thread after TEARDOWN_TIMEOUT and ended by the default action of
    SIGALRM after TEARDOWN_ALARM: exit status -SIGALRM, which the launcher reports as a
    hung teardown, not a failure.
    """
    if threading.current_thread() is not threading.main_thread():
        return
    import faulthandler

    faulthandler.dump_traceback_later(TEARDOWN_TIMEOUT + 0.5, exit=False)
    signal.signal(signal.SIGALRM, signal.SIG_DFL)
    signal.alarm(TEARDOWN_ALARM)


def _disarm_teardown_alarm() -> None:
    if threading.current_thread() is not threading.main_thread():
        return
    import faulthandler

    signal.alarm(0)
    faulthandler.cancel_dump_traceback_later()


def _teardown_stuck(name: str, code: int) -> None:
    """Leave a process whose rclpy teardown hangs: its work is done, nothing is lost."""
    sys.stderr.write(f"{name}: rclpy teardown did not finish within {TEARDOWN_TIMEOUT:g} s; "
                     "exiting without it\n")
    sys.stderr.flush()
    os._exit(code)


def _exe_name(argv: Sequence[str]) -> str:
    name = os.path.basename(argv[0]) if argv else "node"
    return name[:-3] if name.endswith(".py") else name
