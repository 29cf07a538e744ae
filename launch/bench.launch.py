"""Launch the clutch_twin bench: every device as its own node (needs a full ROS 2 install).

    ros2 launch clutch_twin bench.launch.py [config:=FILE] [program:=FILE] [record:=DIR]
        [storage:=mcap|sqlite3] [controller:=true|false] [controller_delay:=S]

The nodes come from the one node table, ``clutch_twin.nodes.table`` (the
same table ``clutch-twin launch`` uses): one ``launch_ros`` Node per device,
in namespace ``bench``, each with the params file ``config``; the controller
(with ``program``) starts ``controller_delay`` seconds after the others so
that the recorder (started when ``record`` is not empty) holds the whole
program.  Machines without ``ros2 launch``: ``clutch-twin launch --config ...``.
"""
from __future__ import annotations

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, TimerAction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from clutch_twin.nodes.table import NAMESPACE, by_name, device_specs

PACKAGE = "clutch_twin"


def _node(executable: str, parameters: list, **kwargs) -> Node:
    spec = by_name(executable)
    return Node(package=PACKAGE, executable=spec.executable, name=spec.node_name,
                namespace=NAMESPACE, parameters=parameters, output="screen", **kwargs)


def generate_launch_description() -> LaunchDescription:
    config = LaunchConfiguration("config")
    program = LaunchConfiguration("program")
    record = LaunchConfiguration("record")
    storage = LaunchConfiguration("storage")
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
    ]
    devices = [_node(spec.executable, [config]) for spec in device_specs()]
    recorder = _node("recorder", [config, {"output": record, "storage": storage}],
                     condition=IfCondition(PythonExpression(["'", record, "' != ''"])))
    controller = TimerAction(
        period=LaunchConfiguration("controller_delay"),
        actions=[_node("controller", [config, {"program": program}],
                       condition=IfCondition(LaunchConfiguration("controller")))])
    return LaunchDescription([*arguments, *devices, recorder, controller])
