"""Launch the clutch_twin bench: every device as its own node (needs a full ROS 2 install).

    ros2 launch clutch_twin bench.launch.py [config:=FILE] [program:=FILE] [record:=DIR]
        [storage:=mcap|sqlite3] [controller:=true|false] [controller_delay:=S]
        [lockstep:=true|false] [lockstep_join:=NODE[,NODE]]

The nodes come from the one node table, ``clutch_twin.nodes.table`` (the
same table ``clutch-twin launch`` uses): one ``launch_ros`` Node per device
the params file has a section for (``bench_device_specs``),
in namespace ``bench``, each with the params file ``config``; the controller
(with ``program``) starts ``controller_delay`` seconds after the others so
that the recorder (started when ``record`` is not empty) holds the whole
program.  ``lockstep:=true`` adds ``bench_clock`` and runs every node on its
lockstep ``/clock`` (``use_sim_time``, ``lockstep_nodes`` = the devices and the
controller; see ``clutch_twin.nodes.lockstep``), as ``clutch-twin launch
--lockstep`` does; ``lockstep_join`` adds participants you start yourself (an
external controller speaking the handshake), as ``--lockstep-join``.  When the recorder has closed a bag, the effective
configuration is written beside it (``clutch_twin_config.yaml``), as
``clutch-twin launch`` does.  Machines without ``ros2 launch``:
``clutch-twin launch --config ...``.
"""
from __future__ import annotations

from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler,
                            TimerAction)
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from clutch_twin.launcher import lockstep_participants, write_effective_config
from clutch_twin.nodes.table import NAMESPACE, bench_device_specs, by_name

PACKAGE = "clutch_twin"


def _node(executable: str, parameters: list, **kwargs) -> Node:
    spec = by_name(executable)
    return Node(package=PACKAGE, executable=spec.executable, name=spec.node_name,
                namespace=NAMESPACE, parameters=parameters, output="screen", **kwargs)


def _true(text: str) -> bool:
    return text.strip().lower() in ("1", "true", "yes", "on")


def _bench(context, *args, **kwargs) -> list:
    """The nodes, built once the launch arguments are known."""
    config = LaunchConfiguration("config").perform(context)
    program = LaunchConfiguration("program").perform(context)
    record = LaunchConfiguration("record").perform(context)
    storage = LaunchConfiguration("storage").perform(context)
    with_controller = _true(LaunchConfiguration("controller").perform(context))
    lockstep = _true(LaunchConfiguration("lockstep").perform(context))
    delay = float(LaunchConfiguration("controller_delay").perform(context))
    devices = bench_device_specs(config)       # the devices the params file has sections for
    specs = [*devices, *([by_name("controller")] if with_controller else [])]
    extra: dict = {}
    actions: list = []
    if lockstep:
        participants = lockstep_participants(specs)
        participants += [n.strip() for n in
                         LaunchConfiguration("lockstep_join").perform(context).split(",")
                         if n.strip()]
        extra = {"use_sim_time": True, "lockstep_nodes": participants}
        actions.append(_node("bench_clock", [config, {"lockstep_nodes": participants}]))
    actions += [_node(spec.executable, [config, extra]) for spec in devices]
    if record:
        from clutch_twin.bench.config_model import load_bench_config

        actuated = list(load_bench_config(config).actuators)   # dry clutches' topics from the start
        recorder = _node("recorder", [config, {"output": record, "storage": storage},
                                      {"actuated": actuated} if actuated else {},
                                      {"use_sim_time": True} if lockstep else {}])

        def beside_bag(event, context) -> None:
            write_effective_config(config, record)
        actions += [recorder, RegisterEventHandler(OnProcessExit(
            target_action=recorder, on_exit=[OpaqueFunction(function=beside_bag)]))]
    if with_controller:
        actions.append(TimerAction(period=delay, actions=[
            _node("controller", [config, {"program": program}, extra])]))
    return actions


def generate_launch_description() -> LaunchDescription:
    arguments = [
        DeclareLaunchArgument(
            "config", default_value=PathJoinSubstitution(
                [FindPackageShare(PACKAGE), "config", "hmcvt.yaml"]),
            description="bench params file (ROS params-file format)"),
        DeclareLaunchArgument("program", default_value="",
                              description="shift program YAML for the controller ('' = none)"),
        DeclareLaunchArgument("record", default_value="",
                              description="record every bench topic into this bag ('' = no)"),
        DeclareLaunchArgument("storage", default_value="mcap",
                              description="bag storage: mcap or sqlite3"),
        DeclareLaunchArgument("controller", default_value="true",
                              description="start the controller"),
        DeclareLaunchArgument("controller_delay", default_value="3.0",
                              description="seconds between the devices and the controller"),
        DeclareLaunchArgument("lockstep", default_value="false",
                              description="lockstep time: bench_clock advances /clock one "
                                          "device period after every node published it"),
        DeclareLaunchArgument("lockstep_join", default_value="",
                              description="with lockstep: further participants (node names, "
                                          "comma-separated) started outside this launch"),
    ]
    return LaunchDescription([*arguments, OpaqueFunction(function=_bench)])
