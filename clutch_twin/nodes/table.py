"""The one table of clutch_twin node executables (DESIGN §4).

``clutch-twin launch`` (:mod:`clutch_twin.launcher`), the composed mode
(:func:`build_nodes`), ``launch/bench.launch.py`` and the install test all
take the executables from :data:`NODES`; setup.py's ``NODE_EXECUTABLES`` must
list the same names (a test checks it).

Contract of a node module ``clutch_twin.nodes.<executable>``:

* ``create_node(**node_kwargs) -> rclpy.node.Node``: builds the node named
  ``<executable>``, passing ``node_kwargs`` (``context``, ``cli_args``,
  ``namespace``, ``parameter_overrides``, ``use_global_arguments``) on to
  ``rclpy.node.Node.__init__``; usually the node class itself.  It declares
  its parameters (with :func:`clutch_twin.nodes.common.declare_dataclass_parameters`)
  and creates its publishers, subscriptions and timers; it does not spin.
* ``main(args=None) -> int``: ``return run_node(create_node, args)``.
* optional ``done() -> bool`` and ``exit_code`` on the node: a node that
  finishes on its own (the replayer at the end of its bag) returns True from
  ``done()``; :func:`~clutch_twin.nodes.common.run_node` then exits with
  ``exit_code``.
* ``destroy_node()`` releases everything (the recorder closes its bag there).
"""
from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable, Mapping

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.node import Node

__all__ = ["DEFAULT_DEVICES", "NAMESPACE", "NODES", "NodeSpec", "ROLES", "TableError",
           "bench_device_specs", "build_nodes", "by_name", "device_specs", "executables", "node_args", "param_arg"]

#: Namespace every node of the table runs in (``-r __ns:=/bench``), without slash.
NAMESPACE = "bench"

ROLES: tuple[str, ...] = ("device", "controller", "recorder", "replayer", "clock")


class TableError(LookupError):
    """An executable is not in the node table, or its module breaks the contract."""


@dataclass(frozen=True)
class NodeSpec:
    """One node executable.

    ``executable`` is also the node name and the params-file section
    (``/**/<executable>``); ``module`` holds ``create_node`` and ``main``;
    ``params_sections`` are the params-file node sections whose parameters the
    node declares (besides the common ``/**``); ``role`` is one of
    :data:`ROLES`: the launcher starts devices first, then the recorder, then
    the controller (and a replayer, which also feeds the bench), so that the
    bag holds the whole program.
    """

    executable: str
    module: str
    params_sections: tuple[str, ...]
    description: str
    role: str

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise TableError(f"{self.executable}: role {self.role!r} is not one of {ROLES}")

    @property
    def device(self) -> bool:
        """True for a bench device (valve, motor, plant, brake, sensors)."""
        return self.role == "device"

    @property
    def node_name(self) -> str:
        return self.executable

    def load(self) -> Any:
        """Import the node module; :class:`TableError` if it lacks the contract."""
        try:
            module = importlib.import_module(self.module)
        except ModuleNotFoundError as exc:
            if exc.name == self.module:
                raise TableError(f"{self.executable}: node module {self.module} does not exist "
                                 "yet") from None
            raise
        for attr in ("create_node", "main"):
            if not callable(getattr(module, attr, None)):
                raise TableError(f"{self.executable}: {self.module} has no {attr}()")
        return module


def _spec(exe: str, role: str, description: str) -> NodeSpec:
    return NodeSpec(exe, f"clutch_twin.nodes.{exe}", (exe,), description, role)


#: Every node executable of DESIGN §4, devices first, in the launcher's start order.
NODES: tuple[NodeSpec, ...] = (
    _spec("solenoid_valve", "device",
          "proportional / on-off solenoid valve and piston hydraulics of every pack: "
          "valve/<k>/command in, truth/pressure/<k> out"),
    _spec("clutch_actuator", "device",
          "release actuator and diaphragm/cushion clamp load of every dry clutch: "
          "actuator/<k>/command in, clamp load to the plant"),
    _spec("drive_motor", "device",
          "drive motor / engine: motor/speed_command and motor/torque_limit in, drive torque "
          "to the plant"),
    _spec("clutch_plant", "device",
          "driveline with the clutch packs (stick-slip, thermal): truth/joint_states and "
          "truth/temperature/<k> out (a plate-stack pack also truth/plates/<k> and "
          "truth/temperature_field/<k>)"),
    _spec("powder_brake", "device",
          "magnetic powder brake (the load): brake/current_command in, brake torque to the "
          "plant"),
    _spec("torque_speed_sensor", "device",
          "torque/speed sensors on the input and output shafts: sensors/torque_speed/*"),
    _spec("pressure_sensor", "device",
          "piston-line pressure sensor of every pack: sensors/pressure/<k>"),
    _spec("temperature_sensor", "device",
          "infrared steel-plate temperature sensor of every pack: sensors/temperature/<k>"),
    _spec("clamp_load_sensor", "device",
          "clamp-load cell of every dry clutch: sensors/clamp_load/<k>"),
    _spec("load_motor", "device",
          "dynamometer load motor (centrifugal dyno): load_motor/torque_command in, load "
          "torque to the plant"),
    _spec("accelerometer", "device",
          "housing accelerometers (centrifugal dyno): sensors/acceleration/<name> "
          "(sensor_msgs/Imu)"),
    _spec("controller", "controller",
          "executes a shift program: the command topics and controller/status"),
    _spec("recorder", "recorder",
          "records every bench topic, serialized, into a rosbag2 bag"),
    _spec("replayer", "replayer",
          "publishes the messages of a bag with their original timing"),
    _spec("bench_clock", "clock",
          "publishes /clock for sim-time runs"),
)


def executables() -> list[str]:
    """Names of every executable of the table, in table order."""
    return [s.executable for s in NODES]


def by_name(executable: str) -> NodeSpec:
    """The :class:`NodeSpec` of ``executable``; :class:`TableError` if unknown."""
    for spec in NODES:
        if spec.executable == executable:
            return spec
    raise TableError(f"unknown node executable {executable!r} (known: {', '.join(executables())})")


#: The devices of the wet-pack benches (HMCVT, single clutch, separation), in start order: what
#: a params file without any device section runs.
DEFAULT_DEVICES: tuple[str, ...] = (
    "solenoid_valve", "drive_motor", "clutch_plant", "powder_brake",
    "torque_speed_sensor", "pressure_sensor", "temperature_sensor")


def device_specs(sections: Iterable[str] | None = None) -> list[NodeSpec]:
    """The bench devices (role ``device``) in start order.

    A bench runs the devices its params file has a section for: ``sections``
    are the file's node sections (:attr:`clutch_twin.config.ParamsFile.nodes`).
    Without ``sections``, or when the file has no device section at all, the
    :data:`DEFAULT_DEVICES`.
    """
    present = set(sections or ())
    chosen = [s for s in NODES if s.device and s.executable in present]
    if not chosen:
        chosen = [s for s in NODES if s.device and s.executable in DEFAULT_DEVICES]
    return chosen


def bench_device_specs(config_path: str | os.PathLike[str]) -> list[NodeSpec]:
    """:func:`device_specs` of the params file at ``config_path`` (read and validated; a bad
    file raises :class:`clutch_twin.config.ConfigError` naming file and key)."""
    from clutch_twin.config import load_params_file

    return device_specs(load_params_file(config_path).nodes)


# ------------------------------------------------------------------ arguments


def param_arg(name: str, value: Any) -> str:
    """``name:=value`` for ``--ros-args -p``, the value written as YAML (rcl parses it so)."""
    import yaml

    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 16).strip()
    if text.endswith("\n..."):
        text = text[: -len("\n...")]
    if text.endswith("..."):
        text = text[: -len("...")].strip()
    return f"{name}:={text}"


def node_args(config: str | os.PathLike[str] | None, params: Mapping[str, Any] | None = None,
              namespace: str = NAMESPACE, *, node: str | None = None,
              override_dir: str | os.PathLike[str] | None = None) -> list[str]:
    """The ``--ros-args`` part of a node's command line.

    ``-r __ns:=/<namespace> [--params-file CONFIG] [-p name:=value ...]``.
    rcl lets a params file's ``/**/<node>`` section win over ``-p`` (a ``-p``
    is a wildcard rule), so with ``node`` and ``override_dir`` the ``params``
    go into ``<override_dir>/<node>.params.yaml`` (a ``/**/<node>`` section),
    passed after CONFIG: the later file wins, so the overrides do.
    """
    args = ["--ros-args", "-r", f"__ns:=/{namespace.strip('/')}"]
    if config is not None:
        args += ["--params-file", os.fspath(config)]
    if params and node is not None and override_dir is not None:
        import yaml

        path = os.path.join(os.fspath(override_dir), f"{node}.params.yaml")
        values = {k: (os.fspath(v) if isinstance(v, os.PathLike) else
                      list(v) if isinstance(v, tuple) else v) for k, v in params.items()}
        with open(path, "w", encoding="utf-8") as fh:
            yaml.safe_dump({f"/**/{node}": {"ros__parameters": values}}, fh, sort_keys=False)
        return args + ["--params-file", path]
    for name, value in (params or {}).items():
        args += ["-p", param_arg(name, value)]
    return args


# ------------------------------------------------------------------ composed


def build_nodes(config_path: str | os.PathLike[str] | None, context: Context, *,
                executables: Iterable[str] | None = None,
                overrides: Mapping[str, Mapping[str, Any]] | None = None,
                namespace: str = NAMESPACE) -> list[Node]:
    """Create the nodes of ``executables`` (default: the devices) in one process.

    Every node gets ``--params-file config_path`` as its own argument, the
    namespace ``/<namespace>`` and ``overrides[executable]`` as parameter
    overrides (these win over the file), all in the initialised ``context``.
    The caller spins them on one executor and destroys them.  On an error the
    nodes created so far are destroyed before it propagates.
    """
    from rclpy.parameter import Parameter

    if executables is not None:
        names = list(executables)
    elif config_path is not None:
        names = [s.executable for s in bench_device_specs(config_path)]
    else:
        names = [s.executable for s in device_specs()]
    specs = [by_name(n) for n in names]
    modules = [s.load() for s in specs]
    nodes: list[Node] = []
    try:
        for spec, module in zip(specs, modules):
            cli_args = ["--ros-args"]
            if config_path is not None:
                cli_args += ["--params-file", os.fspath(config_path)]
            params = (overrides or {}).get(spec.executable, {})
            node = module.create_node(
                context=context, cli_args=cli_args, namespace=f"/{namespace.strip('/')}",
                parameter_overrides=[Parameter(k, value=_param_value(v))
                                     for k, v in params.items()])
            if node.get_name() != spec.node_name:
                node.destroy_node()
                raise TableError(f"{spec.module}.create_node() made a node named "
                                 f"{node.get_name()!r}, the table says {spec.node_name!r}")
            nodes.append(node)
    except BaseException:
        for node in reversed(nodes):
            node.destroy_node()
        raise
    return nodes


def _param_value(value: Any) -> Any:
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, tuple):
        return list(value)
    return value
