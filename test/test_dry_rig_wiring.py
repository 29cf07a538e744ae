"""The dry-clutch rig's DDS wiring without a running bench: node table, launch plan, the
actuator node's parameters equal the in-process ones, the info payloads, the analysis window
of a bag whose bench held before it started."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clutch_twin.analysis.stability import Signals, engagement_window
from clutch_twin.bench.config_model import load_bench_config
from clutch_twin.launcher import launch_plan
from clutch_twin.nodes.names import actuator_command, command_range
from rosutil import ros_context

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "config" / "dry_clutch_rig.yaml"
FAST = ROOT / "config" / "programs" / "dry_fast.yaml"


def test_the_launch_plan_of_the_rig_starts_its_devices_and_tells_the_recorder_the_dry_clutch(
        tmp_path: Path) -> None:
    plan = launch_plan(RIG, FAST, record=tmp_path / "bag")
    assert [[s.executable for s in stage] for stage in plan.stages] == [
        ["clutch_actuator", "drive_motor", "clutch_plant", "torque_speed_sensor",
         "clamp_load_sensor"], ["recorder"], ["controller"]]
    assert plan.params["recorder"]["actuated"] == ["c1"]
    wet = launch_plan(ROOT / "config" / "hmcvt.yaml", record=tmp_path / "wet")
    assert "actuated" not in wet.params["recorder"]


def test_actuator_commands_are_accepted_from_released_to_engaged() -> None:
    assert actuator_command("c1") == "actuator/c1/command"
    assert command_range("actuator/c1/command") == (0.0, 1.0)


def test_the_actuator_node_reads_the_in_process_actuator_and_clamp_load_parameters(
        ros_domain: int) -> None:
    import rclpy

    from clutch_twin.nodes.clutch_actuator import create_node

    cfg = load_bench_config(RIG)
    with ros_context(ros_domain) as context:
        node = create_node(context=context, namespace="/bench",
                           cli_args=["--ros-args", "--params-file", str(RIG)])
        try:
            assert node.clutches == ["c1"]
            a = node.actuators["c1"]
            assert a.params == cfg.actuators["c1"] and a.curve.params == cfg.clamp["c1"]
            assert a.load == pytest.approx(70.0, rel=1e-3)          # held at the kiss point
        finally:
            node.destroy_node()
    assert rclpy.ok(context=context) is False


def test_a_params_file_without_an_actuator_section_is_refused_by_the_actuator_node(
        ros_domain: int) -> None:
    from clutch_twin.nodes.clutch_actuator import create_node
    from clutch_twin.nodes.common import NodeParamError

    with ros_context(ros_domain) as context:
        with pytest.raises(NodeParamError, match="packs.*no pack has a clutch_actuator section"):
            create_node(context=context, namespace="/bench",
                        cli_args=["--ros-args", "--params-file",
                                  str(ROOT / "config" / "hmcvt.yaml")])


def test_actuator_and_bench_info_round_trip() -> None:
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.serialization import deserialize_message

    from clutch_twin.nodes.status import (
        actuator_info_status, bench_info_status, parse_actuator_info, parse_bench_info)

    msg = deserialize_message(actuator_info_status({"c1": 0.017635}), DiagnosticStatus)
    assert parse_actuator_info(msg) == {"c1": 0.017635}
    info = parse_bench_info(deserialize_message(
        bench_info_status(["c1"], {"c1": 1.0}, 1e-3, channels={"motor_torque": "flywheel"}), DiagnosticStatus))
    assert info.motor_at == "flywheel"
    wet = parse_bench_info(deserialize_message(bench_info_status(["k1"], {"k1": 1.0}, 1e-3),
                                               DiagnosticStatus))
    assert wet.motor_at == "motor"
    bad = deserialize_message(actuator_info_status({"c1": 0.5}), DiagnosticStatus)
    bad.values[1].value = "half"
    with pytest.raises(ValueError, match="initial_command.c1 missing or not a number"):
        parse_actuator_info(bad)


@pytest.mark.parametrize("held", [1, 40])
def test_the_engagement_starts_at_the_bench_start_when_the_bench_held_at_the_kiss_point(
        held: int) -> None:
    """DDS: the bench holds its initial state (70 N kiss load, no motion) until the controller
    starts it; the engagement starts at the last held sample, not at the first one."""
    n = 200
    t = 1e-3 * np.arange(1, n + 1)
    slip = np.where(np.arange(n) < held, 200.0, np.linspace(200.0, 0.0, n))
    slip[-50:] = 0.0
    torque = np.where(np.arange(n) < held, 0.0, 50.0)
    sig = Signals(t, np.full(n, 70.0), slip, torque)
    t_kiss, t_lock = engagement_window(sig, 35.0, 0.1)
    assert t_kiss == pytest.approx(t[held - 1])
    assert t_lock == pytest.approx(t[n - 50])


def test_describe_shows_the_disc_clamped_by_its_release_actuator(capsys) -> None:
    from clutch_twin.cli import main

    assert main(["describe", "--config", str(RIG)]) == 0
    out = capsys.readouterr().out
    assert "clamp_force <- clutch_actuator c1" in out
    assert "sensors/clamp_load/c1: clamp load of clutch_actuator c1" in out
    assert "solenoid_valve" not in out and "sensors/pressure" not in out
