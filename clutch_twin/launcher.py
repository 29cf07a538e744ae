"""``clutch-twin launch``: every bench device as its own ROS process (DESIGN §4).

What ``ros2 launch clutch_twin bench.launch.py`` does, for machines without
``ros2 launch``, driven by the node table (:mod:`clutch_twin.nodes.table`):

1. check the params file (and the program) before anything starts;
2. start the devices, each as ``python -m clutch_twin.nodes.<exe> --ros-args
   -r __ns:=/bench --params-file CONFIG [-p ...]`` in a process group of its
   own (a Ctrl-C reaches the launcher only, which stops the children in
   order), and wait until every node is in the ROS graph;
3. with ``--record``, start the recorder and wait until it is subscribed;
4. start the controller (``-p program:=P``), which runs the program;
5. run until the program ends (``controller/status`` state ``done`` or
   ``aborted``), ``--duration`` elapses, a node exits, or SIGINT/SIGTERM;
6. stop the controller, then the devices, the recorder last: SIGINT, then
   SIGTERM after ``stop_timeout``, then SIGKILL, so the bag is always closed
   completely when the recorder can close it at all.

With ``--composed`` all nodes run in ONE process on one executor
(``python -m clutch_twin.launcher composed ...``, built with
:func:`clutch_twin.nodes.table.build_nodes`): fewer processes and DDS
participants, same topics.

Every child gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the user
set it (DESIGN §5).  Exit codes of :func:`launch`: 0 the run ended normally
(program done, duration, signal, a replayer at its end), 1 the program
aborted or a node failed, 2 bad input (raised as :class:`LaunchError`,
:class:`~clutch_twin.config.ConfigError` or ``ProgramError``).
"""
from __future__ import annotations

import argparse
import ctypes
import importlib.util
import json
import os
import shutil
import signal
import tempfile
import site
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from clutch_twin.nodes.table import (
    NAMESPACE, NodeSpec, TableError, by_name, device_specs, node_args)

__all__ = ["LaunchError", "Child", "add_launch_parser", "launch", "launch_plan",
           "composed_main", "lockstep_participants", "write_effective_config"]

STATUS_TOPIC = "controller/status"
FINAL_STATES = ("done", "aborted")
LAUNCHER_NODE = "_clutch_twin_launcher"
_PR_SET_PDEATHSIG = 1
#: Seconds the devices and the recorder keep running after an abort (the bag shows the safe state).
ABORT_GRACE = 1.0


class LaunchError(Exception):
    """The launch cannot start: bad options, a node module missing, a bag in the way."""


def _say(text: str) -> None:
    sys.stderr.write(f"clutch-twin launch: {text}\n")
    sys.stderr.flush()


# ----------------------------------------------------------------------- plan


@dataclass
class Plan:
    """What :func:`launch` starts, in stages (each waited for before the next)."""

    config: Path
    packs: list[str]
    stages: list[list[NodeSpec]]
    params: dict[str, dict[str, Any]]
    record: Path | None

    @property
    def specs(self) -> list[NodeSpec]:
        return [s for stage in self.stages for s in stage]


def launch_plan(config: str | os.PathLike[str], program: str | os.PathLike[str] | None = None,
                record: str | os.PathLike[str] | None = None, controller: bool = True,
                storage: str = "mcap", *, executables: Sequence[str] | None = None,
                overrides: Mapping[str, Mapping[str, Any]] | None = None,
                force: bool = False, sim_time: float | None = None,
                lockstep: bool = False, lockstep_join: Sequence[str] = ()) -> Plan:
    """Check the inputs and work out the nodes, their stages and parameters.

    ``executables`` (default: every device, plus the controller unless
    ``controller`` is False) picks nodes of the table; the recorder is added
    when ``record`` is given.  Stages: devices and clock; recorder; controller
    and replayer.  ``overrides[exe]`` are extra parameters of node ``exe``.
    ``sim_time`` (a real-time factor) adds ``bench_clock`` publishing /clock at
    that factor and runs every other node with ``use_sim_time``.  ``lockstep``
    adds ``bench_clock`` too, runs every node on sim time and makes the devices
    and the controller the participants of the lockstep handshake
    (:mod:`clutch_twin.nodes.lockstep`, parameter ``lockstep_nodes``);
    ``lockstep_join`` names further participants started by the user (an
    external controller speaking the handshake), which the bench waits for.
    """
    from clutch_twin.config import ConfigError, load_params_file, pack_names

    config_path = Path(config).resolve()
    pf = load_params_file(config_path)
    from clutch_twin.nodes.names import PACKLESS_BENCHES

    packless = pf.common.get("bench") in PACKLESS_BENCHES
    packs = [] if packless else pack_names(pf)
    if executables is None:
        names = ([s.executable for s in device_specs(pf.nodes)]
                 + (["controller"] if controller else []))
    else:
        names = list(dict.fromkeys(executables))
        if not controller:
            names = [n for n in names if n != "controller"]
    try:
        specs = [by_name(n) for n in names]
    except TableError as exc:
        raise LaunchError(str(exc)) from None
    if record is not None and "recorder" not in names:
        specs.append(by_name("recorder"))
    if lockstep and sim_time is not None:
        raise LaunchError("--lockstep and --sim-time exclude each other (lockstep runs as fast "
                          "as the slowest device allows)")
    if lockstep and not any(s.executable == "bench_clock" for s in specs):
        specs.insert(0, by_name("bench_clock"))
    if sim_time is not None:
        if not sim_time > 0:
            raise LaunchError(f"--sim-time real-time factor must be > 0, got {sim_time}")
        if not any(s.executable == "bench_clock" for s in specs):
            specs.insert(0, by_name("bench_clock"))
    if any(s.executable == "recorder" for s in specs) and record is None:
        raise LaunchError("the recorder needs --record DIR")
    params: dict[str, dict[str, Any]] = {s.executable: {} for s in specs}
    if program is not None:
        if "controller" not in params:
            raise LaunchError("--program needs the controller (drop --no-controller)")
        from clutch_twin.programs.schema import load_program

        program_path = Path(program).resolve()
        steps = load_program(program_path, packs).steps
        params["controller"]["program"] = str(program_path)
        if "recorder" in params and not all(s.log for s in steps):
            params["recorder"]["program"] = str(program_path)   # log_every: unlogged cycles
    record_path = None
    if record is not None:
        if storage not in ("mcap", "sqlite3"):
            raise LaunchError(f"storage {storage!r} is not one of mcap, sqlite3")
        record_path = Path(record).resolve()
        if (record_path.exists() or record_path.is_symlink()) and not force:
            raise LaunchError(f"{record_path}: exists already, not overwriting it "
                              "(use --force to replace it)")
        params["recorder"].update(output=str(record_path), storage=storage, force=force)
    if sim_time is not None:
        params["bench_clock"]["real_time_factor"] = float(sim_time)
        for exe in params:
            if exe != "bench_clock":
                params[exe]["use_sim_time"] = True
    if lockstep_join and not lockstep:
        raise LaunchError("--lockstep-join needs --lockstep")
    if lockstep:
        participants = lockstep_participants(specs)
        for name in lockstep_join:
            if not name or "/" in name or name in participants:
                raise LaunchError(f"--lockstep-join {name!r}: not a node name of its own "
                                  f"(participants already: {', '.join(participants)})")
            participants.append(name)
        for exe in params:
            if exe != "bench_clock":
                params[exe]["use_sim_time"] = True
            if exe == "bench_clock" or exe in participants:
                params[exe]["lockstep_nodes"] = participants
    for exe, values in (overrides or {}).items():
        if exe not in params:
            raise LaunchError(f"parameters given for {exe!r}, which is not launched "
                              f"(launched: {', '.join(params)})")
        params[exe].update(values)
    if not specs:
        raise ConfigError(str(config_path), "<launch>", "nothing to launch")
    if any(s.device for s in specs) and packless:
        from clutch_twin.bench.centrifugal_config import load_dyno_config

        load_dyno_config(config_path)
    elif any(s.device for s in specs):
        from clutch_twin.bench.config_model import bench_config

        actuated = list(bench_config(pf).actuators)
        if actuated and "recorder" in params:    # dry clutches' topics subscribed at start
            params["recorder"].setdefault("actuated", actuated)
    missing = [s for s in specs if importlib.util.find_spec(s.module) is None]
    if missing:
        raise LaunchError("node executable(s) not available (module missing): "
                          + ", ".join(f"{s.executable} ({s.module})" for s in missing))
    order = [("device", "clock"), ("recorder",), ("controller", "replayer")]
    stages = [[s for s in specs if s.role in roles] for roles in order]
    return Plan(config_path, packs, [st for st in stages if st], params, record_path)


def lockstep_participants(specs: Sequence[NodeSpec]) -> list[str]:
    """The nodes of ``specs`` that take part in the lockstep handshake: devices, controller."""
    return [s.executable for s in specs if s.role in ("device", "controller")]


# -------------------------------------------------------------------- children


def _find_prctl() -> Any:
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):  # not Linux
        return None


#: Resolved before any fork: the child only calls it (see _set_pdeathsig).
_PRCTL = _find_prctl()


def _set_pdeathsig() -> None:  # pragma: no cover - runs in the child
    """Let the kernel SIGTERM the child if the launcher dies (Linux; no orphans)."""
    if _PRCTL is not None:
        _PRCTL(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)


@dataclass
class Child:
    """One started process and the nodes it runs."""

    name: str
    nodes: list[NodeSpec]
    proc: subprocess.Popen[bytes]
    log: Any = None
    stopped_by_us: bool = False

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()


def child_env(extra_env: Mapping[str, str] | None = None) -> dict[str, str]:
    """The children's environment: ours, ``extra_env``, localhost discovery, the package."""
    from clutch_twin.nodes.common import localhost_env

    env = dict(os.environ)
    env.update(extra_env or {})
    env = localhost_env(env)
    env.setdefault("PYTHONUNBUFFERED", "1")
    root = str(Path(__file__).resolve().parent.parent)
    sites = {str(Path(p).resolve()) for p in site.getsitepackages()}
    if root not in sites:
        parts = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
        if root not in parts:
            env["PYTHONPATH"] = os.pathsep.join([root, *parts])
    return env


def _spawn(name: str, cmd: list[str], nodes: list[NodeSpec], env: Mapping[str, str],
           log_dir: Path | None) -> Child:
    log = None
    out: Any = None
    if log_dir is not None:
        log_dir.mkdir(parents=True, exist_ok=True)
        log = open(log_dir / f"{name}.log", "wb")  # noqa: SIM115 - closed in _reap
        out = log
    proc = subprocess.Popen(cmd, env=dict(env), stdin=subprocess.DEVNULL, stdout=out,
                            stderr=subprocess.STDOUT if out is not None else None,
                            process_group=0, preexec_fn=_set_pdeathsig)
    return Child(name, nodes, proc, log)


def stop_children(children: Sequence[Child], timeout: float = 10.0,
                  term_timeout: float = 3.0, idle: Any = None) -> None:
    """SIGINT every running child, SIGTERM after ``timeout`` [s], SIGKILL after ``term_timeout``.

    ``idle(seconds)`` is called while waiting (default ``time.sleep``; the launcher
    spins its watcher there, to take the children's final ``/diagnostics``).
    """
    idle = idle or time.sleep
    live = [c for c in children if c.proc.poll() is None]
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, term_timeout),
                      (signal.SIGKILL, 5.0)):
        if not live:
            break
        if sig != signal.SIGINT:
            _say(f"{', '.join(c.name for c in live)} still running: sending {sig.name}")
        for c in live:
            c.stopped_by_us = True
            try:
                c.proc.send_signal(sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        while live and time.monotonic() < deadline:
            live = [c for c in live if c.proc.poll() is None]
            if live:
                idle(0.02)
    for c in children:
        if c.proc.poll() is None:
            c.proc.wait()
        if c.log is not None:
            c.log.close()
            c.log = None


# ----------------------------------------------------------------------- graph


def _matched_all(node: Any, pub: Any) -> bool:
    """True once ``pub`` is matched with every subscription of its topic in the graph (>= 1)."""
    return pub.get_subscription_count() >= max(1, node.count_subscribers(pub.topic_name))


class _Watcher:
    """The launcher's own hidden node: graph queries and controller/status."""

    def __init__(self, domain_id: int | None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(LAUNCHER_NODE, context=self.context,
                                      namespace=f"/{NAMESPACE}")
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.state: str | None = None
        self._status_sub: Any = None
        self._diag_sub: Any = None
        #: the latest ``/diagnostics`` values per node (hardware_id)
        self.health: dict[str, dict[str, str]] = {}
        #: ``estop`` and ``controller/status`` publishers of :meth:`node_died`
        self._stop_pubs: tuple[Any, Any] | None = None

    def watch_status(self) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus

        from rclpy.qos import QoSProfile, ReliabilityPolicy

        # reliable + volatile: compatible with a volatile or a transient-local publisher
        qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, depth=10)
        self._status_sub = self.node.create_subscription(DiagnosticStatus, STATUS_TOPIC,
                                                         self._on_status, qos, raw=True)

    def watch_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from clutch_twin.nodes.common import qos
        from clutch_twin.nodes.names import DIAGNOSTICS

        def on_diag(msg: Any) -> None:
            for st in msg.status:
                self.health[st.hardware_id] = {kv.key: kv.value for kv in st.values}
        self._diag_sub = self.node.create_subscription(DiagnosticArray, DIAGNOSTICS, on_diag,
                                                       qos("diagnostics"))

    def arm_stop(self) -> None:
        """Create the ``estop`` and ``controller/status`` publishers :meth:`node_died` uses, now,
        so that DDS has matched them with every device long before a node dies."""
        from diagnostic_msgs.msg import DiagnosticStatus
        from std_msgs.msg import Bool

        from clutch_twin.nodes.common import COMMAND_QOS, STATUS_QOS
        from clutch_twin.nodes.names import ESTOP

        if self._stop_pubs is None:
            self._stop_pubs = (self.node.create_publisher(Bool, ESTOP, COMMAND_QOS),
                               self.node.create_publisher(DiagnosticStatus, STATUS_TOPIC,
                                                          STATUS_QOS))

    def node_died(self, name: str, code: int | None, children: Sequence[Child]) -> None:
        """A device or the controller process died: stop the bench at once (``estop``, which
        every device takes directly) and abort the program naming the node (the controller
        takes that cause also when it sees the estop first)."""
        from clutch_twin.bag.messages import encode_bool
        from clutch_twin.nodes.status import device_status

        self.arm_stop()
        estop, status = self._stop_pubs
        live = [c for c in children if c.proc.poll() is None]
        # matched with every subscriber in the graph before the first message (a no-op when
        # arm_stop ran at start-up; bounded, the estop goes out regardless)
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and live and not (
                _matched_all(self.node, estop) and _matched_all(self.node, status)):
            self.spin(0.01)
        reason = f"node {name} died (exit code {code})"
        status.publish(device_status("launcher", reason))
        estop.publish(encode_bool(True))

    def overrun_summary(self) -> str:
        """One line: the overruns each device node reported last on ``/diagnostics``."""
        parts = []
        for name, values in sorted(self.health.items()):
            if "late_ticks" not in values:
                continue
            late = int(values.get("late_ticks", "0") or 0)
            if late:
                parts.append(f"{name} {late} late tick(s), {values.get('caught_up_periods')} "
                             f"period(s) caught up, max lag {values.get('max_lag_ms')} ms, "
                             f"{values.get('backlog_ticks', '0')} tick(s) with a backlog")
            else:
                parts.append(f"{name} 0")
        if not parts:
            return "overruns: no device reported"
        return "overruns: " + "; ".join(parts)

    def status_matched(self) -> bool:
        """True once the status subscription is matched with every publisher in the graph.

        DDS matching can lag the graph by seconds on a loaded machine; the
        controller repeats its status at 10 Hz, so a late match only delays
        the end, but waiting here keeps the first states too.
        """
        if self._status_sub is None:
            return True
        in_graph = self.node.count_publishers(self._status_sub.topic_name)
        return self._status_sub.get_publisher_count() >= in_graph

    def _on_status(self, raw: bytes) -> None:
        from clutch_twin.bag.messages import CdrError, decode_status

        try:
            status = decode_status(raw)
        except CdrError as exc:
            _say(f"{STATUS_TOPIC}: undecodable message ignored ({exc})")
            return
        state = status["values"].get("state") or status["message"]
        if state != self.state:
            reason = status["values"].get("reason", "")
            _say(f"program {status['name'] or '-'}: {state}"
                 + (f" ({reason})" if reason else ""))
        self.state = state

    def spin(self, timeout: float) -> None:
        self.executor.spin_once(timeout_sec=timeout)

    def nodes_up(self) -> set[tuple[str, str]]:
        return set(self.node.get_node_names_and_namespaces())

    def subscriptions_of(self, name: str, namespace: str) -> list[str]:
        try:
            return [t for t, _ in self.node.get_subscriber_names_and_types_by_node(name,
                                                                                 namespace)]
        except Exception:  # noqa: BLE001 - the node is not in the graph (yet)
            return []

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=0)
            self.node.destroy_node()
        finally:
            self.context.try_shutdown()


# ---------------------------------------------------------------------- launch


class _Signals:
    """SIGINT/SIGTERM set a flag while the launcher runs (main thread only)."""

    def __init__(self) -> None:
        self.received: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum: int, frame: Any) -> None:
        if self.received is None:
            _say(f"{signal.Signals(signum).name}: stopping")
        self.received = signum

    def __exit__(self, *exc: Any) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _commands(plan: Plan, composed: bool, override_dir: str | None = None
              ) -> list[tuple[str, list[NodeSpec], list[str]]]:
    """``(process name, nodes, argv)`` per process and stage, in start order.

    Per-node parameters go into params files in ``override_dir`` (they must win
    over the config file, see :func:`~clutch_twin.nodes.table.node_args`).
    """
    py = sys.executable
    if composed:
        specs = plan.specs
        argv = [py, "-m", "clutch_twin.launcher", "composed", "--config", str(plan.config),
                "--nodes", ",".join(s.executable for s in specs),
                "--params", json.dumps({s.executable: plan.params[s.executable] for s in specs})]
        return [("composed", specs, argv)]
    return [(s.executable, [s], [py, "-m", s.module,
                                  *node_args(plan.config, plan.params[s.executable],
                                             node=s.executable, override_dir=override_dir)])
            for s in plan.specs]


def launch(config: str | os.PathLike[str], program: str | os.PathLike[str] | None = None,
           record: str | os.PathLike[str] | None = None, duration: float | None = None,
           composed: bool = False, controller: bool = True, storage: str = "mcap",
           extra_env: Mapping[str, str] | None = None, *,
           executables: Sequence[str] | None = None,
           overrides: Mapping[str, Mapping[str, Any]] | None = None, force: bool = False,
           startup_timeout: float = 60.0, stop_timeout: float = 10.0,
           log_dir: str | os.PathLike[str] | None = None, sim_time: float | None = None,
           grace: float = ABORT_GRACE, lockstep: bool = False,
           lockstep_join: Sequence[str] = ()) -> int:
    """Run the bench as ROS processes until it ends; returns the exit code (module doc).

    ``executables``, ``overrides`` and ``force``: see :func:`launch_plan`.
    ``startup_timeout`` [s] bounds the wait for each stage's nodes,
    ``stop_timeout`` [s] the wait after SIGINT before SIGTERM; ``log_dir``
    sends each child's output to ``<log_dir>/<name>.log`` (default: ours);
    ``grace`` [s]: after an abort (an e-stop, a trip, the abort service) the
    devices and the recorder keep running this long, so the bag shows the
    bench reaching its safe state.  At the end one line sums up the overruns
    the device nodes reported on ``/diagnostics``.
    """
    from clutch_twin.nodes.common import DISCOVERY_RANGE_VAR, env_domain_id

    if duration is not None and not duration > 0:
        raise LaunchError(f"--duration must be > 0 s, got {duration}")
    plan = launch_plan(config, program, record, controller, storage, executables=executables,
                       overrides=overrides, force=force, sim_time=sim_time, lockstep=lockstep,
                       lockstep_join=lockstep_join)
    env = child_env(extra_env)
    if not os.environ.get(DISCOVERY_RANGE_VAR):
        os.environ[DISCOVERY_RANGE_VAR] = env[DISCOVERY_RANGE_VAR]
    logs = Path(log_dir) if log_dir is not None else None
    children: list[Child] = []
    code = 0
    watcher: _Watcher | None = None
    override_dir: str | None = None
    with _Signals() as signals:
        try:
            watcher = _Watcher(env_domain_id(env))
            # whoever publishes controller/status (the controller, or a replayed run)
            watcher.watch_status()
            watcher.watch_diagnostics()
            watcher.arm_stop()
            override_dir = tempfile.mkdtemp(prefix="clutch_twin_launch_")
            commands = _commands(plan, composed, override_dir)
            if composed:
                name, nodes, argv = commands[0]
                children.append(_spawn(name, argv, nodes, env, logs))
                code = _wait_up(watcher, children, nodes, startup_timeout, signals)
            else:
                for stage in plan.stages:
                    if code:
                        break
                    names = {s.executable for s in stage}
                    started = []
                    for name, nodes, argv in commands:
                        if name in names:
                            started.append(_spawn(name, argv, nodes, env, logs))
                    children.extend(started)
                    code = _wait_up(watcher, children, stage, startup_timeout, signals)
            if code == 0 and signals.received is None:
                _say(f"up: {', '.join(s.executable for s in plan.specs)}"
                     + (" (one process)" if composed else ""))
                code = _run(watcher, children, duration, signals, grace)
        finally:
            _stop_in_order(children, stop_timeout,
                           watcher.spin if watcher is not None else None)
            if watcher is not None and children:
                _say(watcher.overrun_summary())
            if watcher is not None:
                watcher.close()
            if override_dir is not None:
                shutil.rmtree(override_dir, ignore_errors=True)
    for c in children:
        rc = c.proc.returncode
        if c.stopped_by_us and rc == -signal.SIGALRM:
            # its rclpy teardown hung holding the GIL; its work was done (nodes/common.py)
            _say(f"{c.name}: rclpy teardown hung, ended by its alarm (traceback in its log)")
        elif c.stopped_by_us and rc not in (0, None, -signal.SIGINT):
            _say(f"{c.name} exited with code {rc} when stopped")
            code = code or 1
    if plan.record is not None:
        code = _check_bag(plan, code)
    return code


def _wait_up(watcher: _Watcher, children: Sequence[Child], stage: Sequence[NodeSpec],
             timeout: float, signals: _Signals) -> int:
    """Wait until every node of ``stage`` is in the graph (and the recorder subscribed)."""
    want = {(s.node_name, f"/{NAMESPACE}") for s in stage}
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if signals.received is not None:
            return 0
        for c in children:
            rc = c.proc.poll()
            if rc is None:
                continue
            if rc == 0 and {s.role for s in c.nodes} & {"controller", "replayer"}:
                return 0  # done before the graph showed it; _run reports it
            _say(f"{c.name} exited with code {rc} while starting")
            return 1
        missing = want - watcher.nodes_up()
        if not missing:
            recorder = [s for s in stage if s.executable == "recorder"]
            if ((not recorder or watcher.subscriptions_of("recorder", f"/{NAMESPACE}"))
                    and watcher.status_matched()):
                return 0
        watcher.spin(0.05)
    missing = sorted(n for n, _ in want - watcher.nodes_up())
    _say(f"timeout after {timeout:g} s waiting for {', '.join(missing) or 'the recorder'}")
    return 1


def _run(watcher: _Watcher, children: Sequence[Child], duration: float | None,
         signals: _Signals, grace: float = 0.0) -> int:
    """Until the program ends, ``duration`` passes, a node exits, or a signal."""
    end = time.monotonic() + duration if duration is not None else None
    while True:
        if signals.received is not None:
            return 0
        if watcher.state in FINAL_STATES:
            if watcher.state == "done":
                return 0
            _grace(watcher, grace, signals, "aborted")
            return 1
        for c in children:
            rc = c.proc.poll()
            if rc is None:
                continue
            roles = {s.role for s in c.nodes}
            if rc == 0 and roles & {"controller", "replayer"}:
                _say(f"{c.name} finished")
                return 0
            _say(f"{c.name} exited with code {rc}")
            if roles & {"device", "controller"}:
                watcher.node_died(c.name, rc, children)
                _grace(watcher, grace, signals, f"{c.name} died")
            return 1
        if end is not None and time.monotonic() >= end:
            _say(f"duration of {duration:g} s reached")
            return 0
        watcher.spin(0.05)


def _grace(watcher: _Watcher, grace: float, signals: _Signals, why: str) -> None:
    """Keep everything still running for ``grace`` [s] (the bag shows the safe state)."""
    if grace <= 0:
        return
    _say(f"{why}: the bench keeps running {grace:g} s (grace period) so the bag shows its "
         "safe state")
    until = time.monotonic() + grace
    while time.monotonic() < until and signals.received is None:
        watcher.spin(0.05)


def _stop_in_order(children: Sequence[Child], timeout: float, idle: Any = None) -> None:
    """Stop sources first (controller, replayer), then devices, the recorder last."""
    rank = {"controller": 0, "replayer": 0, "device": 1, "clock": 1, "recorder": 2}

    def level(c: Child) -> int:
        return max(rank[s.role] for s in c.nodes)

    for lvl in (0, 1, 2):
        group = [c for c in children if level(c) == lvl]
        if group:
            stop_children(group, timeout, idle=idle)


def _check_bag(plan: Plan, code: int) -> int:
    assert plan.record is not None
    if not (plan.record / "metadata.yaml").is_file():
        _say(f"{plan.record}: no complete bag was written (the recorder did not close it)")
        return code or 1
    write_effective_config(plan.config, plan.record)
    _say(f"bag: {plan.record}")
    return code


#: The effective configuration written beside a recorded bag.
CONFIG_NAME = "clutch_twin_config.yaml"


def write_effective_config(config: str | os.PathLike[str], bag: str | os.PathLike[str]
                           ) -> Path | None:
    """Write the params file ``config`` as the nodes read it into ``bag/clutch_twin_config.yaml``
    (also used by ``bench.launch.py``); None when ``bag`` is no complete bag."""
    from clutch_twin.config import load_params_file

    bag = Path(bag)
    if not (bag / "metadata.yaml").is_file():
        return None
    path = bag / CONFIG_NAME
    path.write_text(load_params_file(Path(config)).to_yaml(), encoding="utf-8")
    return path


# -------------------------------------------------------------------- composed


def composed_main(argv: Sequence[str] | None = None) -> int:
    """The one process of ``--composed``: every node in one process.

    ``composed --config C --nodes a,b,c --params JSON`` (``{exe: {name: value}}``).
    Nodes are created in the given order with
    :func:`~clutch_twin.nodes.table.build_nodes` and run with the lifecycle and
    shutdown handling of every node executable
    (:func:`~clutch_twin.nodes.common.run_nodes`): one EventsExecutor for the
    devices and the controller, one SingleThreadedExecutor thread for the
    recorder, replayer and clock, destroyed in reverse order (the recorder,
    created before the controller, closes its bag after it stopped).  Ends on
    SIGINT/SIGTERM or when a node's ``done()`` is True.
    """
    from clutch_twin.nodes.common import run_nodes
    from clutch_twin.nodes.table import build_nodes

    parser = argparse.ArgumentParser(prog="clutch_twin.launcher composed")
    parser.add_argument("--config", required=True)
    parser.add_argument("--nodes", required=True)
    parser.add_argument("--params", default="{}")
    args = parser.parse_args(argv)
    names = [n for n in args.nodes.split(",") if n]
    overrides = json.loads(args.params)
    return run_nodes(lambda context: build_nodes(args.config, context, executables=names,
                                                 overrides=overrides),
                     ["composed"], name="composed")


# ------------------------------------------------------------------------ CLI


def _launch_command(args: argparse.Namespace) -> int:
    try:
        return launch(args.config, program=args.program, record=args.record,
                      duration=args.duration, composed=args.composed,
                      controller=not args.no_controller, storage=args.storage,
                      force=args.force, startup_timeout=args.startup_timeout,
                      sim_time=args.sim_time, grace=args.grace, lockstep=args.lockstep,
                      lockstep_join=args.lockstep_join or ())
    except LaunchError as exc:
        print(f"clutch-twin launch: error: {exc}", file=sys.stderr)
        return 2


def add_launch_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``clutch-twin launch`` to ``subparsers``; its ``func`` returns the exit code."""
    p = subparsers.add_parser(
        "launch", help="run every bench device as its own ROS process (real time, over DDS)",
        description="Start every bench device as its own ROS 2 process (what `ros2 launch "
                    "clutch_twin bench.launch.py` does), optionally record, run until the "
                    "program ends.  Exit codes: 0 normal end, 1 program aborted or a node "
                    "failed, 2 bad input.")
    p.add_argument("--config", required=True, help="bench params file (ROS params-file format)")
    p.add_argument("--program", help="shift program YAML for the controller")
    p.add_argument("--record", metavar="DIR", help="record every bench topic into this bag")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="bag storage with --record")
    p.add_argument("--force", action="store_true", help="replace an existing --record bag")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--composed", action="store_true",
                   help="all nodes in one process on one executor")
    p.add_argument("--no-controller", action="store_true", help="do not start the controller")
    p.add_argument("--startup-timeout", type=float, default=60.0, metavar="S",
                   help="give up if the nodes are not up after S seconds (default 60)")
    p.add_argument("--sim-time", type=float, metavar="FACTOR",
                   help="run on simulated time: bench_clock publishes /clock at this real-time "
                        "factor and every node uses it (use_sim_time)")
    p.add_argument("--lockstep", action="store_true",
                   help="lockstep time: bench_clock advances /clock one device period only when "
                        "every device and the controller have published theirs; deterministic, "
                        "independent of CPU load, as fast as the slowest node allows")
    p.add_argument("--lockstep-join", action="append", metavar="NODE",
                   help="with --lockstep: node NODE (in namespace /bench, started by you, e.g. "
                        "an external controller) takes part in the handshake; the bench waits "
                        "for it every period (repeatable; see clutch_twin.nodes.lockstep)")
    p.add_argument("--grace", type=float, default=ABORT_GRACE, metavar="S",
                   help="after an abort or e-stop keep the devices and the recorder running S "
                        f"seconds, so the bag shows the safe state (default {ABORT_GRACE:g})")
    p.set_defaults(func=_launch_command)
    return p


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "composed":
        raise SystemExit(composed_main(sys.argv[2:]))
    raise SystemExit("usage: python -m clutch_twin.launcher composed ... "
                     "(or clutch-twin launch --help)")
