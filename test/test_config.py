"""Tests for clutch_twin.config: params files, --set overrides, build()."""
from __future__ import annotations

import dataclasses
import pickle
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import pytest

from clutch_twin.config import (
    NODE_NAMES,
    ConfigError,
    ParamsFile,
    apply_overrides,
    build,
    load_params_file,
    pack_names,
    split_prefixed,
)
from clutch_twin.physics.params import ParamError, param

BENCH = """\
/**:
  ros__parameters:
    packs: [k1, k2]
    use_sim_time: true
/**/solenoid_valve:
  ros__parameters:
    k1:
      line_pressure: 3e6
      tau_fill: 0.2
    k2:
      line_pressure: 4.0e+6
      tau_fill: 0.25
/bench/clutch_plant:
  ros__parameters:
    k1: {mu_slip: 0.04, mu_stick: 0.14, plates: 6}
    friction: stribeck
    table: [0.0, 0.5, 1.0]
recorder:
  ros__parameters:
    storage: mcap
"""


@pytest.fixture
def write(tmp_path: Path) -> Callable[[str, str], Path]:
    """Write ``text`` (dedented) to ``tmp_path / name`` and return the path."""
    def _write(name: str, text: str) -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text), encoding="utf-8")
        return path
    return _write


@pytest.fixture
def bench(write: Callable[[str, str], Path]) -> ParamsFile:
    return load_params_file(write("bench.yaml", BENCH))


# ------------------------------------------------------------------ loading

def test_nested_parameters_flatten_to_dotted_names(bench: ParamsFile) -> None:
    assert bench.nodes["solenoid_valve"] == {
        "k1.line_pressure": 3e6, "k1.tau_fill": 0.2,
        "k2.line_pressure": 4e6, "k2.tau_fill": 0.25,
    }
    assert bench.nodes["clutch_plant"]["k1.plates"] == 6
    assert bench.common == {"packs": ["k1", "k2"], "use_sim_time": True}


@pytest.mark.parametrize("text", ["3e6", "3E6", "3e+6", "1.5e6", "3.0e+6", "3000000.0"])
def test_exponent_floats_read_as_float_as_rcl_does(write, text: str) -> None:
    pf = load_params_file(write("p.yaml", f"drive_motor:\n  ros__parameters:\n    x: {text}\n"))
    value = pf.nodes["drive_motor"]["x"]
    assert isinstance(value, float)
    assert value == float(text)


def test_quoted_exponent_stays_a_string(write) -> None:
    pf = load_params_file(write("p.yaml", "drive_motor:\n  ros__parameters:\n    x: '3e6'\n"))
    assert pf.nodes["drive_motor"]["x"] == "3e6"


@pytest.mark.parametrize("key", ["solenoid_valve", "/**/solenoid_valve", "/bench/solenoid_valve"])
def test_every_node_key_form_addresses_the_node(write, key: str) -> None:
    pf = load_params_file(write("p.yaml", f"{key}:\n  ros__parameters:\n    k1.line_pressure: 1.0\n"))
    assert pf.nodes == {"solenoid_valve": {"k1.line_pressure": 1.0}}


def test_forms_of_one_node_merge(write) -> None:
    pf = load_params_file(write("p.yaml", """\
        /**/drive_motor:
          ros__parameters: {a: 1}
        /bench/drive_motor:
          ros__parameters: {b: 2}
        """))
    assert pf.nodes["drive_motor"] == {"a": 1, "b": 2}


def test_get_merges_common_under_the_nodes_own(write) -> None:
    pf = load_params_file(write("p.yaml", """\
        /**:
          ros__parameters: {use_sim_time: false, packs: [k1]}
        /**/bench_clock:
          ros__parameters: {use_sim_time: true}
        """))
    assert pf.get("bench_clock") == {"use_sim_time": True, "packs": ["k1"]}
    assert pf.get("controller") == {"use_sim_time": False, "packs": ["k1"]}


def test_get_of_unknown_node_names_the_known_ones(bench: ParamsFile) -> None:
    with pytest.raises(ConfigError, match=r"bench\.yaml: valve: unknown node \(known: solenoid_valve"):
        bench.get("valve")


def test_empty_ros_parameters_mapping_is_allowed(write) -> None:
    pf = load_params_file(write("p.yaml", "controller:\n  ros__parameters: {}\n"))
    assert pf.nodes == {"controller": {}}
    assert pf.get("controller") == {}


@pytest.mark.parametrize(("text", "key", "reason"), [
    ("a: [1, 2\nb: 3\n", "line 2", "YAML syntax error"),
    ("- 1\n- 2\n", "<top level>", "expected a mapping of node names, got list"),
    ("", "<top level>", "empty file"),
    ("solenoid_vlave:\n  ros__parameters: {a: 1}\n", "solenoid_vlave", "unknown node name"),
    ("/other/solenoid_valve:\n  ros__parameters: {a: 1}\n", "/other/solenoid_valve", "unknown node name"),
    ("drive_motor:\n  parameters: {a: 1}\n", "drive_motor", "missing ros__parameters"),
    ("drive_motor: 3\n", "drive_motor", "missing ros__parameters"),
    ("drive_motor:\n  ros__parameters:\n", r"drive_motor\.ros__parameters",
     "expected a mapping of parameters, got NoneType"),
    ("drive_motor:\n  ros__parameters: {a: 1}\n  extra: 2\n", r"drive_motor\.extra", "unknown key"),
    ("drive_motor:\n  ros__parameters:\n    k1:\n      a:\n", r"drive_motor\.k1\.a", r"null"),
    ("drive_motor:\n  ros__parameters: {a: []}\n", r"drive_motor\.a", "empty list"),
    ("drive_motor:\n  ros__parameters: {a: [1, 2.5]}\n", r"drive_motor\.a", "mixed list of float and int"),
    ("drive_motor:\n  ros__parameters: {a: [x, 1]}\n", r"drive_motor\.a", "mixed list of int and str"),
    ("drive_motor:\n  ros__parameters: {a: [[1, 2]]}\n", r"drive_motor\.a", "list element 0 is list"),
    # (2024-01-01 is a string for rcl, so it is one here too: test_params_rcl.py)
    ("drive_motor:\n  ros__parameters: {a: !!timestamp 2024-01-01}\n", r"drive_motor\.a",
     "date is not a ROS parameter type"),
    ("drive_motor:\n  ros__parameters: {a: {}}\n", r"drive_motor\.a", "empty mapping"),
    ("drive_motor:\n  ros__parameters: {k-1: 1}\n", r"drive_motor\.k-1", "invalid parameter name"),
    ("drive_motor:\n  ros__parameters: {1: 1}\n", r"drive_motor\.1", "invalid parameter name"),
    ("drive_motor:\n  ros__parameters:\n    a: 1\n    a: 2\n", "line 4", r"duplicate key 'a' \(first at line 3\)"),
    ("drive_motor:\n  ros__parameters:\n    k1: {a: 1}\n    k1.a: 2\n", r"drive_motor\.k1\.a", "given twice"),
    ("drive_motor:\n  ros__parameters: {a: 1}\n/**/drive_motor:\n  ros__parameters: {a: 2}\n",
     r"/\*\*/drive_motor\.a", "already set under 'drive_motor'"),
    ("drive_motor:\n  ros__parameters: {a: 1}\n/**:\n  ros__parameters: {a: 2}\n",
     r"/\*\*\.a", "put the /\\*\\* section first"),
])
def test_bad_params_file_names_file_key_and_reason(write, text: str, key: str, reason: str) -> None:
    path = write("bad.yaml", text)
    with pytest.raises(ConfigError, match=rf"^{path}: {key}: .*{reason}") as info:
        load_params_file(path)
    assert info.value.file == str(path)
    assert "\n" not in str(info.value)


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match=rf"^{path}: <file>: file not found$"):
        load_params_file(path)


def test_directory_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="is a directory"):
        load_params_file(tmp_path)


def test_config_error_keeps_its_parts_and_pickles() -> None:
    err = ConfigError("a.yaml", "drive_motor.x", "expected a number, got 'abc'")
    assert (err.file, err.key, err.reason) == ("a.yaml", "drive_motor.x", "expected a number, got 'abc'")
    assert str(err) == "a.yaml: drive_motor.x: expected a number, got 'abc'"
    assert str(pickle.loads(pickle.dumps(err))) == str(err)


def test_node_names_are_the_executables() -> None:
    assert set(NODE_NAMES) == {
        "solenoid_valve", "drive_motor", "clutch_plant", "powder_brake", "torque_speed_sensor",
        "pressure_sensor", "temperature_sensor", "controller", "recorder", "replayer", "bench_clock",
        "clutch_actuator", "clamp_load_sensor", "load_motor", "accelerometer"}


# ------------------------------------------------------------------ to_yaml

def test_to_yaml_round_trips(bench: ParamsFile, write) -> None:
    again = load_params_file(write("again.yaml", bench.to_yaml()))
    assert again.common == bench.common
    assert again.nodes == bench.nodes
    for node in NODE_NAMES:
        assert again.get(node) == bench.get(node)


def test_to_yaml_keeps_types_of_tricky_values(write) -> None:
    pf = ParamsFile("x.yaml", {"s": "3e6", "t": "yes", "n": "1"},
                    {"drive_motor": {"tiny": 1e-5, "big": 3e6, "flag": False, "xs": [1.0, 2.5],
                                     "a": 1, "a.b": 2}})
    again = load_params_file(write("again.yaml", pf.to_yaml()))
    assert again.common == pf.common
    assert again.nodes == pf.nodes
    assert isinstance(again.nodes["drive_motor"]["tiny"], float)


def test_to_yaml_writes_common_first_and_portable_node_keys(bench: ParamsFile) -> None:
    text = bench.to_yaml()
    keys = [line.rstrip(":") for line in text.splitlines() if line and line[0] not in " #"]
    assert keys == ["/**", "/**/solenoid_valve", "/**/clutch_plant", "/**/recorder"]


# ------------------------------------------------------------------ --set

def test_override_parses_exponent_as_float(bench: ParamsFile) -> None:
    out = apply_overrides(bench, ["solenoid_valve.k1.line_pressure=3.5e6", "clutch_plant.k1.mu_slip=0.08"])
    assert out.get("solenoid_valve")["k1.line_pressure"] == 3.5e6
    assert isinstance(out.get("solenoid_valve")["k1.line_pressure"], float)
    assert out.get("clutch_plant")["k1.mu_slip"] == 0.08
    assert bench.get("solenoid_valve")["k1.line_pressure"] == 3e6, "input must not change"


def test_override_accepts_int_for_float_and_converts(bench: ParamsFile) -> None:
    out = apply_overrides(bench, ["solenoid_valve.k1.tau_fill=1"])
    value = out.get("solenoid_valve")["k1.tau_fill"]
    assert value == 1.0 and isinstance(value, float)


def test_override_of_common_parameter_applies_to_that_node_only(bench: ParamsFile) -> None:
    out = apply_overrides(bench, ["bench_clock.use_sim_time=false"])
    assert out.get("bench_clock")["use_sim_time"] is False
    assert out.get("controller")["use_sim_time"] is True


@pytest.mark.parametrize(("override", "param", "expected"), [
    ("clutch_plant.friction=table", "friction", "table"),
    ("recorder.storage=3e6", "storage", "3e6"),
    ("clutch_plant.table=[0, 1, 2.5]", "table", [0.0, 1.0, 2.5]),
    ("clutch_plant.k1.plates=8", "k1.plates", 8),
])
def test_override_values_take_the_type_in_the_file(bench: ParamsFile, override: str, param: str,
                                                   expected: object) -> None:
    node = override.split(".", 1)[0]
    value = apply_overrides(bench, [override]).get(node)[param]
    assert value == expected
    assert type(value) is type(expected)


@pytest.mark.parametrize(("override", "key", "reason"), [
    ("solenoid_valve.k1.line_pressure", "--set", "no '='"),
    ("line_pressure=3e6", "--set", r"no '\.'"),
    ("solenoid_valve.=3", "--set", "expected NODE.PARAM=VALUE"),
    ("valve.k1.line_pressure=3e6", "--set", "unknown node 'valve'"),
    ("solenoid_valve.k1.line_presure=3e6", r"solenoid_valve\.k1\.line_presure",
     r"unknown parameter 'k1\.line_presure' of solenoid_valve, known: k1\.line_pressure"),
    ("controller.gain=1", r"controller\.gain", "unknown parameter 'gain' of controller, known: packs, use_sim_time"),
    ("solenoid_valve.k1.line_pressure=abc", r"solenoid_valve\.k1\.line_pressure",
     "expected a number .*got 'abc'"),
    ("solenoid_valve.k1.line_pressure=true", r"solenoid_valve\.k1\.line_pressure",
     "expected a number .*got True"),
    ("clutch_plant.k1.plates=6.5", r"clutch_plant\.k1\.plates", "expected an integer"),
    ("bench_clock.use_sim_time=1", r"bench_clock\.use_sim_time", "expected true or false"),
    ("clutch_plant.table=[a, b]", r"clutch_plant\.table", "expected a list of numbers"),
    ("clutch_plant.table=3", r"clutch_plant\.table", "expected a list of numbers"),
    ("solenoid_valve.k1.line_pressure=[1", r"solenoid_valve\.k1\.line_pressure", "cannot parse value"),
])
def test_bad_override_names_key_and_reason(bench: ParamsFile, override: str, key: str,
                                           reason: str) -> None:
    with pytest.raises(ConfigError, match=rf"bench\.yaml: {key}: .*{reason}"):
        apply_overrides(bench, [override])


def test_override_of_node_without_parameters_says_so() -> None:
    with pytest.raises(ConfigError, match=r"^b\.yaml: controller\.gain: unknown parameter: node controller has no"):
        apply_overrides(ParamsFile("b.yaml"), ["controller.gain=1"])


def test_unknown_override_lists_close_names(bench: ParamsFile) -> None:
    with pytest.raises(ConfigError) as info:
        apply_overrides(bench, ["solenoid_valve.k1.tau=0.1"])
    assert "k1.tau_fill" in info.value.reason
    assert "k2.line_pressure" not in info.value.reason


# ------------------------------------------------------------------ build

@dataclass
class Valve:
    line_pressure: float = param(3.0e6, "Pa", "relief-valve pressure", min=0.0, min_exclusive=True)
    tau_fill: float = param(0.2, "s", "fill time constant", min=0.0)
    plates: int = param(6, "-", "friction plates", min=1)
    on_off: bool = param(True, "-", "on/off valve")
    law: str = param("stribeck", "-", "friction law", choices=("stribeck", "table"))
    table: list[float] = param([0.0, 1.0], "-", "breakpoints", min=0.0)
    peak: float | None = param(None, "N·m", "optional peak")

    def check(self) -> None:
        if self.tau_fill > 10.0 and self.on_off:
            raise ParamError("tau_fill", "an on/off valve fills in well under 10 s")


@dataclass
class Pack:
    name: str = param("k1", "-", "pack name")
    valve: Valve = dataclasses.field(default_factory=Valve)


def test_build_maps_keys_to_fields_and_keeps_defaults() -> None:
    v = build(Valve, {"line_pressure": 4e6, "plates": 8}, file="b.yaml", prefix="solenoid_valve.k1")
    assert v == Valve(line_pressure=4e6, plates=8)


def test_build_accepts_int_for_float() -> None:
    v = build(Valve, {"line_pressure": 4000000, "table": [0, 2]}, file="b.yaml", prefix="x")
    assert isinstance(v.line_pressure, float) and v.line_pressure == 4e6
    assert v.table == [0.0, 2.0] and all(isinstance(x, float) for x in v.table)


def test_build_takes_a_split_prefixed_section(bench: ParamsFile) -> None:
    values = split_prefixed(bench.get("solenoid_valve"), "k2")
    assert values == {"line_pressure": 4e6, "tau_fill": 0.25}
    v = build(Valve, values, file=bench.path, prefix="solenoid_valve.k2")
    assert (v.line_pressure, v.tau_fill) == (4e6, 0.25)


def test_build_nested_dataclass_from_dotted_keys() -> None:
    p = build(Pack, {"name": "k2", "valve.plates": 4}, file="b.yaml", prefix="clutch_plant.k2")
    assert p == Pack(name="k2", valve=Valve(plates=4))


def test_build_nested_errors_name_the_full_key() -> None:
    with pytest.raises(ConfigError, match=r"^b\.yaml: clutch_plant\.k2\.valve\.plates: must be >= 1"):
        build(Pack, {"valve.plates": 0}, file="b.yaml", prefix="clutch_plant.k2")


@pytest.mark.parametrize(("values", "key", "reason"), [
    ({"line_presure": 1.0}, "line_presure", r"unknown parameter \(did you mean: line_pressure\)"),
    ({"zzz": 1.0}, "zzz", r"unknown parameter \(known: line_pressure, tau_fill, plates"),
    ({"line_pressure": "abc"}, "line_pressure", "expected a number, got 'abc'"),
    ({"line_pressure": True}, "line_pressure", "expected a number, got True"),
    ({"plates": 6.0}, "plates", "expected an integer, got 6.0"),
    ({"on_off": 1}, "on_off", "expected true or false, got 1"),
    ({"law": 3}, "law", "expected a string, got 3"),
    ({"law": "coulomb"}, "law", "must be one of stribeck, table, got 'coulomb'"),
    ({"table": 1.0}, "table", "expected a list of numbers, got 1.0"),
    ({"table": [0.0, "x"]}, "table", "element 1: expected a number, got 'x'"),
    ({"table": [0.0, -1.0]}, "table", "must be >= 0, got -1"),
    ({"peak": "big"}, "peak", "expected a number, got 'big'"),
    ({"line_pressure": 0.0}, "line_pressure", "must be > 0 Pa, got 0"),
    ({"tau_fill": 11.0}, "tau_fill", "an on/off valve fills in well under 10 s"),
    ({"line_pressure": float("nan")}, "line_pressure", "must be finite"),
])
def test_build_errors_name_file_key_and_reason(values: dict, key: str, reason: str) -> None:
    with pytest.raises(ConfigError, match=rf"^bench\.yaml: solenoid_valve\.k1\.{key}: {reason}"):
        build(Valve, values, file="bench.yaml", prefix="solenoid_valve.k1")


def test_build_allow_unknown_ignores_other_keys() -> None:
    v = build(Valve, {"plates": 3, "other_model.x": 1}, file="b.yaml", prefix="p", allow_unknown=True)
    assert v.plates == 3


def test_build_without_prefix_uses_bare_key() -> None:
    with pytest.raises(ConfigError, match=r"^b\.yaml: plates: expected an integer"):
        build(Valve, {"plates": "6"}, file="b.yaml", prefix="")


def test_build_with_local_dataclass_falls_back_to_default_types() -> None:
    @dataclass
    class Local:
        gain: float = param(1.0, "-", "gain", min=0.0)
        inner: Valve | None = None

    assert build(Local, {"gain": 2}, file="b.yaml", prefix="c").gain == 2.0
    with pytest.raises(ConfigError, match=r"c\.gain: expected a number, got 'x'"):
        build(Local, {"gain": "x"}, file="b.yaml", prefix="c")


def test_split_prefixed_accepts_trailing_dot() -> None:
    values = {"k1.a": 1, "k1.b.c": 2, "k10.a": 3, "k1": 4}
    assert split_prefixed(values, "k1") == {"a": 1, "b.c": 2}
    assert split_prefixed(values, "k1.") == {"a": 1, "b.c": 2}


# ------------------------------------------------------------------ packs

def test_pack_names_reads_common_packs(bench: ParamsFile) -> None:
    assert pack_names(bench) == ["k1", "k2"]


@pytest.mark.parametrize(("packs", "reason"), [
    (None, "missing"),
    ([], "needs at least one pack"),
    (["k1", "k1"], "pack listed twice: k1"),
    (["K1"], "invalid pack name 'K1'"),
    (["1k"], "invalid pack name '1k'"),
    (["k-1"], "invalid pack name 'k-1'"),
    ("k1", "expected a list of pack names"),
    ([1, 2], "expected a list of pack names"),
])
def test_bad_packs_are_config_errors(packs: object, reason: str) -> None:
    common = {} if packs is None else {"packs": packs}
    with pytest.raises(ConfigError, match=rf"^b\.yaml: /\*\*\.packs: {reason}"):
        pack_names(ParamsFile("b.yaml", common, {}))
