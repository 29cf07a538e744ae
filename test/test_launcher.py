"""The node table, the node helpers, the launch file and ``clutch-twin launch``.

The launcher is generic over the node table; until the device nodes exist it
is run here with the nodes that do (bench_clock, recorder, replayer): a bag
written with BagWriter is replayed by a launched replayer and recorded by the
launched recorder, on a ROS domain of the test's own (DESIGN §5).
"""
from __future__ import annotations

import ast
import runpy
import sys
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from rosbags.highlevel import AnyReader

from clutch_twin import config as config_mod
from clutch_twin.bag import messages as M
from clutch_twin.bag.writer import BagWriter, default_typestore
from clutch_twin.config import ConfigError
from clutch_twin.launcher import LaunchError, launch, launch_plan
from clutch_twin.nodes import table
from clutch_twin.nodes.common import (
    NodeParamError, Rejector, declare_dataclass_parameters, localhost_env)
from clutch_twin.physics.params import param
from rosutil import REPO, ros_context

T0 = 1_700_000_000_000_000_000
PRESSURE = "/bench/sensors/pressure/k1"
VALVE = "/bench/valve/k1/command"
STATUS = "/bench/controller/status"


# ------------------------------------------------------------------ fixtures


@pytest.fixture
def config(tmp_path: Path) -> Path:
    path = tmp_path / "bench.yaml"
    path.write_text(
        "/**:\n  ros__parameters:\n    packs: [k1]\n"
        "/**/bench_clock:\n  ros__parameters:\n    rate: 20.0\n"
        "/**/recorder:\n  ros__parameters:\n    flush_period: 0.2\n")
    return path


def write_bag(path: Path, seconds: float = 1.0, status: list[tuple[float, str]] = ()) -> None:
    """Pressure at 100 Hz, valve command at 10 Hz, optional controller/status states."""
    with BagWriter(path) as bag:
        hp = bag.add_topic(PRESSURE, M.FLUID_PRESSURE_TYPE)
        hv = bag.add_topic(VALVE, M.FLOAT64_TYPE)
        for i in range(round(seconds * 100)):
            t = T0 + i * 10_000_000
            bag.write(hp, t, M.encode_fluid_pressure(t, 2.0e5 + i))
            if i % 10 == 0:
                bag.write(hv, t, M.encode_float64(i / 100.0))
        if status:
            hs = bag.add_topic(STATUS, M.STATUS_TYPE)
            for at, state in status:
                bag.write(hs, T0 + round(at * 1e9), M.encode_status(
                    "test_program", 0, state, "controller",
                    {"step": "1", "step_name": "fill", "state": state, "reason": ""}))


def read_raw(path: Path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    with AnyReader([path], default_typestore=default_typestore()) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(bytes(raw))
    return out


def logs(tmp_path: Path) -> str:
    return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')}"
                     for p in sorted((tmp_path / "logs").glob("*.log")))


# ---------------------------------------------------------------- the table


def test_table_names_match_setup_py_and_the_config_loader() -> None:
    tree = ast.parse((REPO / "setup.py").read_text())
    listed = next(node.value for node in ast.walk(tree) if isinstance(node, ast.Assign)
                  and any(getattr(t, "id", None) == "NODE_EXECUTABLES" for t in node.targets))
    assert table.executables() == list(ast.literal_eval(listed))
    assert set(table.executables()) == set(config_mod.NODE_NAMES)
    assert [s.executable for s in table.device_specs()] == [
        "solenoid_valve", "drive_motor", "clutch_plant", "powder_brake",
        "torque_speed_sensor", "pressure_sensor", "temperature_sensor"]
    assert [s.executable for s in table.bench_device_specs(REPO / "config" / "dry_clutch_rig.yaml")] == [
        "clutch_actuator", "drive_motor", "clutch_plant", "torque_speed_sensor", "clamp_load_sensor"]
    assert all(s.module == f"clutch_twin.nodes.{s.executable}" for s in table.NODES)


@pytest.mark.parametrize("sections, expected", [
    ((), list(table.DEFAULT_DEVICES)),
    (("bench_clock", "recorder"), list(table.DEFAULT_DEVICES)),
    (("temperature_sensor", "clutch_plant", "controller", "drive_motor"),
     ["drive_motor", "clutch_plant", "temperature_sensor"]),
])
def test_a_bench_runs_the_devices_its_params_file_has_sections_for(sections, expected) -> None:
    assert [s.executable for s in table.device_specs(sections)] == expected


def test_launch_plan_and_launch_file_start_only_the_devices_of_the_params_file(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    path = tmp_path / "two_devices.yaml"
    path.write_text("/**:\n  ros__parameters:\n    packs: [k1]\n"
                    "/**/drive_motor:\n  ros__parameters:\n    idle_speed: 80.0\n"
                    "/**/clutch_plant:\n  ros__parameters:\n    output_inertia: 2.0\n")
    assert [s.executable for s in table.bench_device_specs(path)] == ["drive_motor", "clutch_plant"]
    plan = launch_plan(path, controller=False)
    assert [s.executable for s in plan.specs] == ["drive_motor", "clutch_plant"]
    by_exe = _launched(monkeypatch, config=str(path), controller="false")
    by_exe.pop("_handlers")
    assert sorted(by_exe) == ["clutch_plant", "drive_motor"]


def test_the_centrifugal_dyno_launches_its_own_devices_without_packs() -> None:
    dyno = REPO / "config" / "centrifugal_dyno.yaml"
    plan = launch_plan(dyno, REPO / "config" / "programs" / "judder_3.yaml")
    assert plan.packs == []
    assert [s.executable for s in plan.specs] == [
        "drive_motor", "clutch_plant", "torque_speed_sensor", "temperature_sensor", "load_motor",
        "accelerometer", "controller"]
    assert {"load_motor", "accelerometer"} <= set(table.executables())


def test_unknown_executable_is_refused_with_the_known_names() -> None:
    with pytest.raises(table.TableError, match="unknown node executable 'valve'.*solenoid_valve"):
        table.by_name("valve")


@pytest.mark.parametrize(("value", "text"), [
    (["k1", "k2"], "packs:=[k1, k2]"),
    (True, "packs:=true"),
    (2.5e-3, "packs:=0.0025"),
    ("/tmp/a b.yaml", "packs:=/tmp/a b.yaml"),
    ("3.0", "packs:='3.0'"),
])
def test_param_arg_writes_yaml_values(value: Any, text: str) -> None:
    assert table.param_arg("packs", value) == text


def test_node_args_are_parsed_by_rcl_into_the_same_values(ros_domain: int,
                                                          config: Path) -> None:
    import rclpy

    params = {"topics": ["a/b", "/c"], "output": "/tmp/x y", "force": True, "rate": 3,
              "name": "1.5"}
    args = table.node_args(config, params)
    assert args[:3] == ["--ros-args", "-r", "__ns:=/bench"]
    with ros_context(ros_domain) as context:
        node = rclpy.create_node("recorder", context=context, cli_args=args)
        try:
            assert node.get_namespace() == "/bench"
            for name, value in params.items():
                assert node.declare_parameter(name, value).value == value
            assert node.declare_parameter("packs", ["x"]).value == ["k1"]  # from the file
        finally:
            node.destroy_node()


def test_build_nodes_creates_table_nodes_in_one_context(ros_domain: int, config: Path,
                                                        tmp_path: Path) -> None:
    bag = tmp_path / "src"
    write_bag(bag)
    with ros_context(ros_domain) as context:
        nodes = table.build_nodes(config, context,
                                  executables=["bench_clock", "recorder", "replayer"],
                                  overrides={"recorder": {"output": tmp_path / "rec"},
                                             "replayer": {"bag": str(bag), "rate": 4}})
        try:
            assert [(n.get_name(), n.get_namespace()) for n in nodes] == [
                ("bench_clock", "/bench"), ("recorder", "/bench"), ("replayer", "/bench")]
            assert nodes[0].params.rate == 20.0  # from the params file
            assert nodes[1].params.packs == ["k1"]  # the common /** parameter
            assert nodes[2].params.rate == 4.0  # an override wins, int accepted for float
        finally:
            for node in reversed(nodes):
                node.destroy_node()
    assert (tmp_path / "rec" / "metadata.yaml").is_file()


# ------------------------------------------------------------- node helpers


@dataclass
class Inner:
    gain: float = param(2.0, "-", "inner gain", min=0.0)


@dataclass
class Demo:
    """A params dataclass as the device models declare them."""

    pressure: float = param(1.0e5, "Pa", "line pressure", min=0.0, min_exclusive=True)
    mode: str = param("on_off", "-", "valve type", choices=("on_off", "proportional"))
    count: int = param(3, "-", "plates", min=1)
    names: list[str] = param(["a"], "-", "names")
    inner: Inner = field(default_factory=Inner)


def test_declare_dataclass_parameters_reads_file_values_with_units(ros_domain: int,
                                                                  tmp_path: Path) -> None:
    import rclpy
    from rclpy.parameter import Parameter

    with ros_context(ros_domain) as context:
        node = rclpy.create_node("demo", context=context, parameter_overrides=[
            Parameter("k1.pressure", value=3), Parameter("k1.inner.gain", value=0.5),
            Parameter("k1.names", value=["x", "y"])])
        try:
            demo = declare_dataclass_parameters(node, Demo, "k1.")
            assert demo == Demo(pressure=3.0, names=["x", "y"], inner=Inner(0.5))
            assert isinstance(demo.pressure, float)
            desc = node.describe_parameter("k1.pressure")
            assert desc.description == "line pressure [Pa]"
            assert desc.additional_constraints == "> 0"
            assert node.describe_parameter("k1.mode").additional_constraints == \
                "one of on_off, proportional"
        finally:
            node.destroy_node()


@pytest.mark.parametrize(("override", "match"), [
    (("k1.pressure", -1.0), r"parameter k1.pressure: must be > 0 Pa, got -1"),
    (("k1.pressure", "high"), r"parameter k1.pressure: must be a number"),
    (("k1.mode", "linear"), r"parameter k1.mode: must be one of on_off, proportional"),
    (("k1.count", 2.5), r"parameter k1.count: must be an integer"),
    (("k1.inner.gain", -2.0), r"parameter k1.inner.gain: must be >= 0"),
])
def test_declare_dataclass_parameters_rejects_bad_values_naming_them(
        ros_domain: int, override: tuple[str, Any], match: str) -> None:
    import rclpy
    from rclpy.parameter import Parameter

    with ros_context(ros_domain) as context:
        node = rclpy.create_node("demo", context=context,
                                 parameter_overrides=[Parameter(override[0], value=override[1])])
        try:
            with pytest.raises(NodeParamError, match=match):
                declare_dataclass_parameters(node, Demo, "k1.")
        finally:
            node.destroy_node()


def test_rejector_accepts_finite_in_range_values_and_counts_the_rest(ros_domain: int) -> None:
    import rclpy

    with ros_context(ros_domain) as context:
        node = rclpy.create_node("demo", context=context)
        try:
            rej = Rejector(node, period=60.0)
            assert rej.accept("valve/k1/command", 0.5, 0.0, 1.0)
            assert not rej.accept("valve/k1/command", float("nan"), 0.0, 1.0)
            assert not rej.accept("valve/k1/command", 1.5, 0.0, 1.0)
            assert not rej.accept("brake/current_command", float("inf"))
            assert rej.rejected == {"valve/k1/command": 2, "brake/current_command": 1}
            assert rej.check(-0.1, 0.0) == "-0.1 is below 0"
        finally:
            node.destroy_node()


@pytest.mark.parametrize(("given", "expected"), [
    ({}, "LOCALHOST"), ({"ROS_AUTOMATIC_DISCOVERY_RANGE": ""}, "LOCALHOST"),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, "SUBNET"),
])
def test_localhost_env_keeps_dds_local_unless_the_user_chose(given: dict[str, str],
                                                             expected: str) -> None:
    env = localhost_env(given, domain_id=150, ament_prefix="/opt/p")
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == expected
    assert env["ROS_DOMAIN_ID"] == "150"
    assert env["AMENT_PREFIX_PATH"] == "/opt/p"


# --------------------------------------------------------------- launch file


class _Stub:
    """Records its constructor arguments (stands in for launch / launch_ros classes)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class _Config(_Stub):
    """LaunchConfiguration: ``perform(context)`` gives the argument's value from the context."""

    def perform(self, context: dict[str, str]) -> str:
        return context[self.args[0]]


def _stub_modules() -> dict[str, types.ModuleType]:
    names = {
        "launch": ["LaunchDescription"],
        "launch.actions": ["DeclareLaunchArgument", "OpaqueFunction", "RegisterEventHandler",
                           "TimerAction"],
        "launch.event_handlers": ["OnProcessExit"],
        "launch.substitutions": ["PathJoinSubstitution"],
        "launch_ros": [], "launch_ros.actions": ["Node"],
        "launch_ros.substitutions": ["FindPackageShare"],
    }
    mods = {}
    for mod, classes in names.items():
        m = types.ModuleType(mod)
        for cls in classes:
            setattr(m, cls, type(cls, (_Stub,), {}))
        mods[mod] = m
    mods["launch.substitutions"].LaunchConfiguration = _Config
    return mods


def _launched(monkeypatch: pytest.MonkeyPatch, **arguments: str) -> dict[str, dict[str, Any]]:
    """``{executable: Node kwargs}`` that bench.launch.py starts with ``arguments``."""
    for name, mod in _stub_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    ns = runpy.run_path(str(REPO / "launch" / "bench.launch.py"))
    ld = ns["generate_launch_description"]()
    entities = ld.args[0]
    args = {e.args[0]: e.kwargs for e in entities if type(e).__name__ == "DeclareLaunchArgument"}
    assert {"config", "program", "record", "lockstep"} <= set(args)
    context = {name: kw["default_value"] for name, kw in args.items()}
    context.update({"config": str(REPO / "config" / "hmcvt.yaml"), **arguments})
    opaque = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    assert len(opaque) == 1
    actions = opaque[0].kwargs["function"](context)
    nodes = [a for a in actions if type(a).__name__ == "Node"]
    nodes += [n for a in actions if type(a).__name__ == "TimerAction" for n in a.kwargs["actions"]]
    handlers = [a for a in actions if type(a).__name__ == "RegisterEventHandler"]
    by_exe = {n.kwargs["executable"]: n.kwargs for n in nodes}
    by_exe["_handlers"] = handlers  # type: ignore[assignment]
    return by_exe


def test_launch_file_starts_every_device_of_the_table_with_the_config(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path, config: Path) -> None:
    by_exe = _launched(monkeypatch, program="/p.yaml", record=str(tmp_path / "bag"),
                       config=str(config))
    handlers = by_exe.pop("_handlers")
    expected = [s.executable for s in table.device_specs()] + ["recorder", "controller"]
    assert sorted(by_exe) == sorted(expected)
    for exe, kw in by_exe.items():
        assert kw["package"] == "clutch_twin" and kw["namespace"] == table.NAMESPACE
        assert kw["name"] == exe
        assert kw["parameters"][0] == str(config)
    assert by_exe["controller"]["parameters"][1]["program"] == "/p.yaml"
    assert by_exe["recorder"]["parameters"][1]["output"] == str(tmp_path / "bag")
    # when the recorder exits, the effective configuration goes beside its bag
    (handler,) = handlers
    on_exit = handler.args[0].kwargs["on_exit"][0].kwargs["function"]
    assert handler.args[0].kwargs["target_action"].kwargs["executable"] == "recorder"
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    on_exit(None, {})
    assert "packs" in (bag / "clutch_twin_config.yaml").read_text()


def test_launch_file_lockstep_adds_the_clock_and_makes_devices_and_controller_participants(
        monkeypatch: pytest.MonkeyPatch) -> None:
    by_exe = _launched(monkeypatch, lockstep="true", program="/p.yaml")
    by_exe.pop("_handlers")
    participants = [s.executable for s in table.device_specs()] + ["controller"]
    assert "bench_clock" in by_exe and "recorder" not in by_exe
    assert by_exe["bench_clock"]["parameters"][1] == {"lockstep_nodes": participants}
    for exe in participants:
        assert {"use_sim_time": True, "lockstep_nodes": participants} in by_exe[exe]["parameters"]


def test_launch_file_lockstep_join_adds_an_external_participant(
        monkeypatch: pytest.MonkeyPatch) -> None:
    by_exe = _launched(monkeypatch, lockstep="true", controller="false",
                       lockstep_join=" ext_controller, ")
    by_exe.pop("_handlers")
    participants = [s.executable for s in table.device_specs()] + ["ext_controller"]
    assert "controller" not in by_exe
    assert by_exe["bench_clock"]["parameters"][1] == {"lockstep_nodes": participants}
    for s in table.device_specs():
        assert {"use_sim_time": True, "lockstep_nodes": participants} in \
            by_exe[s.executable]["parameters"]


def test_effective_configuration_is_written_beside_a_complete_bag_only(config: Path,
                                                                       tmp_path: Path) -> None:
    from clutch_twin.launcher import write_effective_config

    bag = tmp_path / "bag"
    bag.mkdir()
    assert write_effective_config(config, bag) is None
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    written = write_effective_config(config, bag)
    assert written == bag / "clutch_twin_config.yaml" and "packs" in written.read_text()


# -------------------------------------------------------------- launch plan


def test_launch_plan_stages_devices_then_recorder_then_sources(config: Path,
                                                               tmp_path: Path) -> None:
    plan = launch_plan(config, record=tmp_path / "rec", storage="sqlite3",
                       executables=["replayer", "bench_clock"],
                       overrides={"replayer": {"bag": "x"}})
    assert [[s.executable for s in st] for st in plan.stages] == [
        ["bench_clock"], ["recorder"], ["replayer"]]
    assert plan.packs == ["k1"]
    assert plan.params["recorder"] == {"output": str(tmp_path / "rec"), "storage": "sqlite3",
                                       "force": False}
    assert plan.params["replayer"] == {"bag": "x"}


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"executables": ["nope"]}, LaunchError, "unknown node executable 'nope'"),
    ({"executables": ["bench_clock"], "program": "p.yaml"}, LaunchError,
     "--program needs the controller"),
    ({"executables": ["bench_clock"], "overrides": {"replayer": {}}}, LaunchError,
     "not launched"),
])
def test_launch_plan_refuses_bad_options(config: Path, kwargs: dict[str, Any],
                                         error: type[Exception], match: str) -> None:
    with pytest.raises(error, match=match):
        launch_plan(config, **kwargs)


def test_launch_plan_refuses_an_existing_record_bag(config: Path, tmp_path: Path) -> None:
    (tmp_path / "rec").mkdir()
    with pytest.raises(LaunchError, match="rec: exists already"):
        launch_plan(config, record=tmp_path / "rec", executables=["bench_clock"])


def test_launch_plan_reports_config_errors_naming_file_and_key(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    pack: [k1]\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: /\*\*\.packs: missing"):
        launch_plan(bad, executables=["bench_clock"])


# ------------------------------------------------------------------ launching


@pytest.mark.parametrize("composed", [False, True], ids=["processes", "composed"])
def test_launch_records_what_a_launched_replayer_publishes(
        tmp_path: Path, config: Path, ros_env: dict[str, str], composed: bool) -> None:
    src, out = tmp_path / "src", tmp_path / "rec"
    write_bag(src)
    code = launch(config, record=out, composed=composed, extra_env=ros_env,
                  executables=["bench_clock", "replayer"],
                  overrides={"replayer": {"bag": str(src), "wait_for_subscribers": 20.0}},
                  startup_timeout=30.0, log_dir=tmp_path / "logs")
    assert code == 0, logs(tmp_path)
    source, recorded = read_raw(src), read_raw(out)
    assert recorded[PRESSURE] == source[PRESSURE], logs(tmp_path)
    assert recorded[VALVE] == source[VALVE]
    assert "/clock" in recorded  # bench_clock ran, and the recorder took it too
    assert (out / "clutch_twin_config.yaml").is_file()


@pytest.mark.parametrize(("final", "code"), [("done", 0), ("aborted", 1)])
def test_launch_ends_when_the_program_status_is_final(tmp_path: Path, config: Path, capsys,
                                                      ros_env: dict[str, str], final: str,
                                                      code: int) -> None:
    src, out = tmp_path / "src", tmp_path / "rec"
    # a controller's status: on change and at 10 Hz; running for 0.5 s, then final
    states = [(0.1 * i, "running" if i < 5 else final) for i in range(1, 300)]
    write_bag(src, seconds=30.0, status=states)
    assert launch(config, record=out, extra_env=ros_env, executables=["replayer"],
                  overrides={"replayer": {"bag": str(src), "wait_for_subscribers": 20.0}},
                  startup_timeout=30.0, log_dir=tmp_path / "logs") == code, logs(tmp_path)
    assert f"program test_program: {final}" in capsys.readouterr().err
    recorded = read_raw(out)
    assert recorded[STATUS]
    assert len(recorded[PRESSURE]) < 3000  # stopped before the bag's end


def test_launch_stops_after_duration_leaving_a_complete_bag(tmp_path: Path, config: Path,
                                                            ros_env: dict[str, str]) -> None:
    out = tmp_path / "rec"
    code = launch(config, record=out, duration=3.0, extra_env=ros_env,
                  executables=["bench_clock"], startup_timeout=30.0, log_dir=tmp_path / "logs")
    assert code == 0, logs(tmp_path)
    clock = [M.decode_clock(r) for r in read_raw(out)["/clock"]]
    assert len(clock) >= 5 and clock == sorted(clock)


def test_launch_fails_and_stops_everything_when_a_node_cannot_start(
        tmp_path: Path, config: Path, ros_env: dict[str, str]) -> None:
    out = tmp_path / "rec"
    code = launch(config, record=out, extra_env=ros_env, executables=["bench_clock", "replayer"],
                  overrides={"replayer": {"bag": str(tmp_path / "missing")}},
                  startup_timeout=30.0, log_dir=tmp_path / "logs")
    assert code == 1
    assert "no such bag" in (tmp_path / "logs" / "replayer.log").read_text()
    assert (out / "metadata.yaml").is_file()  # the recorder was stopped cleanly


def test_launch_command_exits_2_naming_the_problem(tmp_path: Path, config: Path,
                                                   capsys) -> None:
    from clutch_twin.cli import main as cli_main

    (tmp_path / "rec").mkdir()
    assert cli_main(["launch", "--config", str(config), "--record", str(tmp_path / "rec")]) == 2
    assert "rec: exists already" in capsys.readouterr().err
    assert cli_main(["launch", "--config", str(tmp_path / "none.yaml")]) == 2
    assert "none.yaml: <file>: file not found" in capsys.readouterr().err


def _state(pid: int) -> str | None:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return None


def test_children_die_with_a_killed_launcher(tmp_path: Path, config: Path, processes) -> None:
    from rosutil import wait_until

    script = (f"from clutch_twin.launcher import launch\n"
              f"launch({str(config)!r}, executables=['bench_clock'], "
              f"log_dir={str(tmp_path / 'logs' / 'children')!r})\n")
    launcher = processes.start(["python", "-c", script], "launcher")
    children = Path(f"/proc/{launcher.pid}/task/{launcher.pid}/children")
    assert wait_until(lambda: children.read_text().split() != [], 30.0), \
        processes.log(launcher)
    child = int(children.read_text().split()[0])
    assert _state(child) not in (None, "Z")
    launcher.kill()
    launcher.wait()
    assert wait_until(lambda: _state(child) in (None, "Z"), 10.0), "orphaned child"


@pytest.mark.parametrize(("node_name", "section"), [
    ("solenoid_valve", "hydraulics"), ("clutch_plant", "plant"), ("clutch_plant", "pack"),
    ("clutch_plant", "thermal"), ("drive_motor", "motor"), ("powder_brake", "brake"),
    ("pressure_sensor", "pressure_sensor"), ("controller", "controller"),
])
def test_node_parameters_from_the_shipped_config_equal_the_in_process_config(
        ros_domain: int, node_name: str, section: str) -> None:
    """The two wirings of the twin read the same values from one params file."""
    import dataclasses

    import rclpy

    from clutch_twin.bench.config_model import load_bench_config

    path = REPO / "config" / "hmcvt.yaml"
    cfg = load_bench_config(path)
    expected = getattr(cfg, section)
    prefixes = {"hydraulics": "{k}.", "pack": "{k}.", "thermal": "{k}.thermal."}
    with ros_context(ros_domain) as context:
        node = rclpy.create_node(node_name, context=context, namespace="/bench",
                                 cli_args=["--ros-args", "--params-file", str(path)])
        try:
            if section in prefixes:
                for k in cfg.packs:
                    got = declare_dataclass_parameters(node, type(expected[k]),
                                                       prefixes[section].format(k=k))
                    assert got == expected[k]
            else:
                assert dataclasses.is_dataclass(expected)
                assert declare_dataclass_parameters(node, type(expected)) == expected
        finally:
            node.destroy_node()


def test_launcher_parameters_win_over_the_params_file(ros_domain: int, config: Path,
                                                       tmp_path: Path) -> None:
    """rcl lets a file's /**/<node> section beat `-p`; the launcher's override file wins."""
    import rclpy
    import yaml

    cfg = tmp_path / "cfg.yaml"
    data = yaml.safe_load(config.read_text())
    data["/**/recorder"] = {"ros__parameters": {"flush_period": 0.5}}
    cfg.write_text(yaml.safe_dump(data))
    args = table.node_args(cfg, {"flush_period": 0.25}, node="recorder", override_dir=tmp_path)
    with ros_context(ros_domain) as context:
        node = rclpy.create_node("recorder", context=context, cli_args=args)
        try:
            assert node.declare_parameter("flush_period", 1.0).value == 0.25
        finally:
            node.destroy_node()
