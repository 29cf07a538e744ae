"""CDR encoders/decoders against rosbags, and the bench topic table."""
from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
import pytest

from clutch_twin.bag import messages as M
from clutch_twin.bag import topics as T
from clutch_twin.bag.writer import default_typestore

FRAMES = ["", "a", "ab", "abc", "abcd", "abcde"]
STAMPS = [0, 1, 999_999_999, 1_000_000_000, 1_734_000_000_123_456_789, -1, -1_500_000_001]
BENCH_JOINTS = ["motor", "input_shaft", "output_shaft", "brake", "k1", "k2"]


@pytest.fixture(scope="module")
def ts() -> Any:
    return default_typestore()


def ser(ts: Any, msg: Any) -> bytes:
    return bytes(ts.serialize_cdr(msg, msg.__msgtype__))


def header(ts: Any, stamp_ns: int, frame_id: str) -> Any:
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return ts.types["std_msgs/msg/Header"](
        stamp=ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id)


def joint_state(ts: Any, stamp_ns: int, names: list[str], pos: list[float], vel: list[float],
                eff: list[float], frame_id: str = "") -> Any:
    return ts.types[M.JOINT_STATE_TYPE](
        header=header(ts, stamp_ns, frame_id), name=names,
        position=np.array(pos, dtype=np.float64), velocity=np.array(vel, dtype=np.float64),
        effort=np.array(eff, dtype=np.float64))


# --------------------------------------------------------------------------- std_msgs, Clock

@pytest.mark.parametrize("x", [0.0, -1.5, 1e300, -2.5e-310, math.inf, 2.0e5])
def test_float64_is_byte_identical_and_round_trips(ts: Any, x: float) -> None:
    ref = ser(ts, ts.types[M.FLOAT64_TYPE](data=x))
    assert M.encode_float64(x) == ref
    assert M.decode_float64(ref) == x


@pytest.mark.parametrize("b", [True, False])
def test_bool_is_byte_identical_and_round_trips(ts: Any, b: bool) -> None:
    ref = ser(ts, ts.types[M.BOOL_TYPE](data=b))
    assert M.encode_bool(b) == ref
    assert M.decode_bool(ref) is b


def test_bool_decodes_a_dds_padded_message() -> None:
    assert M.decode_bool(b"\x00\x01\x00\x03\x01\x00\x00\x00") is True


@pytest.mark.parametrize("stamp", STAMPS)
def test_clock_is_byte_identical_and_round_trips(ts: Any, stamp: int) -> None:
    sec, nsec = divmod(stamp, 1_000_000_000)
    msg = ts.types[M.CLOCK_TYPE](clock=ts.types["builtin_interfaces/msg/Time"](sec=sec,
                                                                              nanosec=nsec))
    ref = ser(ts, msg)
    assert M.encode_clock(stamp) == ref
    assert M.decode_clock(ref) == stamp


# --------------------------------------------------------------------------- header + 2 doubles

@pytest.mark.parametrize("frame_id", FRAMES + ["k1_pressure_sensor", "ä°"])
@pytest.mark.parametrize("stamp", STAMPS)
def test_fluid_pressure_is_byte_identical_and_round_trips(ts: Any, frame_id: str,
                                                          stamp: int) -> None:
    msg = ts.types[M.FLUID_PRESSURE_TYPE](header=header(ts, stamp, frame_id),
                                          fluid_pressure=2.5e5, variance=12.5)
    ref = ser(ts, msg)
    assert M.encode_fluid_pressure(stamp, 2.5e5, 12.5, frame_id) == ref
    assert M.decode_fluid_pressure(ref) == (stamp, 2.5e5, 12.5)


@pytest.mark.parametrize("frame_id", FRAMES)
@pytest.mark.parametrize("stamp", [0, 1_734_000_000_123_456_789, -7])
def test_temperature_is_byte_identical_and_round_trips(ts: Any, frame_id: str,
                                                       stamp: int) -> None:
    msg = ts.types[M.TEMPERATURE_TYPE](header=header(ts, stamp, frame_id), temperature=-12.25,
                                       variance=0.0)
    ref = ser(ts, msg)
    assert M.encode_temperature(stamp, -12.25, 0.0, frame_id) == ref
    assert M.decode_temperature(ref) == (stamp, -12.25, 0.0)


def test_default_variance_and_frame_are_zero_and_empty(ts: Any) -> None:
    msg = ts.types[M.FLUID_PRESSURE_TYPE](header=header(ts, 5, ""), fluid_pressure=1.0,
                                          variance=0.0)
    assert M.encode_fluid_pressure(5, 1.0) == ser(ts, msg)


# --------------------------------------------------------------------------- JointState

JS_NAMES = [[], ["a"], ["ab", "c", "def"], BENCH_JOINTS]
JS_PATTERNS = [(1, 1, 1), (0, 1, 1), (1, 0, 0), (0, 0, 0), (0, 0, 1)]


@pytest.mark.parametrize("frame_id", FRAMES)
@pytest.mark.parametrize("names", JS_NAMES, ids=lambda n: f"{len(n)}joints")
@pytest.mark.parametrize("pattern", JS_PATTERNS, ids=str)
def test_joint_state_is_byte_identical_and_round_trips(ts: Any, frame_id: str, names: list[str],
                                                       pattern: tuple[int, int, int]) -> None:
    n = len(names)
    pos, vel, eff = ([float(10 * k + i) + 0.25 for i in range(n * used)]
                     for k, used in enumerate(pattern))
    stamp = 1_734_000_000_000_000_123
    ref = ser(ts, joint_state(ts, stamp, names, pos, vel, eff, frame_id))
    enc = M.JointStateEncoder(names, frame_id)
    assert enc.encode(stamp, pos, vel, eff) == ref
    assert M.encode_joint_state(stamp, names, pos, vel, eff, frame_id) == ref
    assert M.decode_joint_state(ref) == (stamp, names, pos, vel, eff)


def test_joint_state_encoder_takes_numpy_arrays_and_tuples(ts: Any) -> None:
    enc = M.JointStateEncoder(BENCH_JOINTS)
    values = np.linspace(-3.0, 3.0, 6)
    expected = ser(ts, joint_state(ts, 42, BENCH_JOINTS, list(values), list(values * 2),
                                   list(values * 3)))
    assert enc.encode(42, values, values * 2, values * 3) == expected
    assert enc.encode(np.int64(42), tuple(values), tuple(values * 2), tuple(values * 3)) \
        == expected


def test_joint_state_encoder_is_reusable_over_many_stamps(ts: Any) -> None:
    enc = M.JointStateEncoder(["input_shaft"])
    for k in range(50):
        stamp = k * 1_000_000
        ref = ser(ts, joint_state(ts, stamp, ["input_shaft"], [], [k * 1.5], [-k * 0.5]))
        assert enc.encode(stamp, [], [k * 1.5], [-k * 0.5]) == ref


@pytest.mark.parametrize("label,arrays", [
    ("position", ([1.0], [1.0, 2.0], [1.0, 2.0])),
    ("velocity", ([1.0, 2.0], [1.0, 2.0, 3.0], [])),
    ("effort", ([], [], [1.0])),
])
def test_joint_state_encoder_rejects_arrays_of_the_wrong_length(label: str,
                                                                arrays: tuple) -> None:
    enc = M.JointStateEncoder(["a", "b"])
    with pytest.raises(M.CdrError, match=f"{label} has"):
        enc.encode(0, *arrays)


def test_joint_state_decoder_reads_names_with_utf8(ts: Any) -> None:
    ref = ser(ts, joint_state(ts, 3, ["Kupplung_ä", "b"], [1.0, 2.0], [], []))
    assert M.decode_joint_state(ref)[1] == ["Kupplung_ä", "b"]


# --------------------------------------------------------------------------- DiagnosticStatus

STATUS_VALUES = [
    {},
    {"step": "3"},
    {"step": "12", "step_name": "fill k2", "state": "running", "reason": ""},
    {"reason": "estop pressed", "x": "abcde"},
]


@pytest.mark.parametrize("name", FRAMES)
@pytest.mark.parametrize("values", STATUS_VALUES, ids=lambda v: f"{len(v)}values")
@pytest.mark.parametrize("level", [0, 1, 2])
def test_status_is_byte_identical_and_round_trips(ts: Any, name: str, values: dict[str, str],
                                                  level: int) -> None:
    kv = ts.types["diagnostic_msgs/msg/KeyValue"]
    msg = ts.types[M.STATUS_TYPE](level=level, name=name, message=name + "running",
                                  hardware_id=name[:3],
                                  values=[kv(key=k, value=v) for k, v in values.items()])
    ref = ser(ts, msg)
    assert M.encode_status(name, level, name + "running", name[:3], values) == ref
    assert M.decode_status(ref) == {"level": level, "name": name, "message": name + "running",
                                    "hardware_id": name[:3], "values": values}


@pytest.mark.parametrize("level", [-1, 256, True, 1.0])
def test_status_rejects_a_level_that_is_not_a_byte(level: Any) -> None:
    with pytest.raises(M.CdrError, match="level must be an int in 0..255"):
        M.encode_status("p", level, "idle", "", {})


def test_status_rejects_non_string_values() -> None:
    with pytest.raises(M.CdrError, match=r"values\['step'\] must map str to str"):
        M.encode_status("p", 0, "running", "", {"step": 3})  # type: ignore[dict-item]


# --------------------------------------------------------------------------- errors

@pytest.mark.parametrize("decode,raw", [
    (M.decode_float64, M.encode_float64(1.0)[:8]),
    (M.decode_bool, M.ENCAPSULATION),
    (M.decode_clock, M.encode_clock(5)[:9]),
    (M.decode_fluid_pressure, M.encode_fluid_pressure(5, 1.0, 0.0, "abc")[:-1]),
    (M.decode_temperature, M.encode_temperature(5, 1.0)[:10]),
    (M.decode_joint_state, M.encode_joint_state(5, ["a", "b"], [1.0, 2.0], [], [])[:-3]),
    (M.decode_joint_state, M.encode_joint_state(5, ["abcdef"], [], [], [])[:24]),
    (M.decode_status, M.encode_status("prog", 0, "idle", "", {"k": "v"})[:-2]),
])
def test_decoders_reject_truncated_buffers(decode: Any, raw: bytes) -> None:
    with pytest.raises(M.CdrError, match="truncated|runs past|cannot fit"):
        decode(raw)


@pytest.mark.parametrize("decode", [M.decode_float64, M.decode_fluid_pressure,
                                    M.decode_joint_state, M.decode_status, M.decode_clock])
def test_decoders_reject_a_big_endian_or_foreign_header(decode: Any) -> None:
    with pytest.raises(M.CdrError, match="not a little-endian CDR message"):
        decode(b"\x00\x00\x00\x00" + bytes(64))


@pytest.mark.parametrize("stamp", [2**31 * 1_000_000_000, -(2**31 + 1) * 1_000_000_000])
def test_encoders_reject_stamps_outside_int32_seconds(stamp: int) -> None:
    for encode in (lambda: M.encode_fluid_pressure(stamp, 1.0), lambda: M.encode_clock(stamp),
                   lambda: M.JointStateEncoder(["a"]).encode(stamp, [1.0], [1.0], [1.0])):
        with pytest.raises(M.CdrError, match="builtin_interfaces/Time"):
            encode()


def test_encoder_rejects_a_float_stamp() -> None:
    with pytest.raises(M.CdrError, match="stamp_ns=1.5"):
        M.encode_temperature(1.5, 20.0)  # type: ignore[arg-type]


def test_fast_types_are_all_known_to_the_typestore(ts: Any) -> None:
    assert all(t in ts.fielddefs for t in M.FAST_TYPES)
    assert struct.calcsize("<4sd") == len(M.encode_float64(0.0))


# --------------------------------------------------------------------------- topic table

def test_bench_topics_follow_the_design_table_order_with_packs_expanded() -> None:
    names = [t.name for t in T.bench_topics(["k1", "k2"])]
    assert names == [
        "valve/k1/command", "valve/k2/command", "motor/speed_command", "motor/torque_limit",
        "brake/current_command", "estop", "sensors/torque_speed/input",
        "sensors/torque_speed/output", "sensors/pressure/k1", "sensors/pressure/k2",
        "sensors/temperature/k1", "sensors/temperature/k2", "truth/joint_states",
        "truth/pressure/k1", "truth/pressure/k2", "truth/temperature/k1",
        "truth/temperature/k2", "controller/status", "/clock"]


@pytest.mark.parametrize("name,msgtype,rate,direction", [
    ("valve/k1/command", "std_msgs/msg/Float64", None, "command"),
    ("estop", "std_msgs/msg/Bool", None, "command"),
    ("sensors/torque_speed/output", "sensor_msgs/msg/JointState", 1000.0, "sensor"),
    ("sensors/pressure/k1", "sensor_msgs/msg/FluidPressure", 1000.0, "sensor"),
    ("sensors/temperature/k1", "sensor_msgs/msg/Temperature", 10.0, "sensor"),
    ("truth/joint_states", "sensor_msgs/msg/JointState", 1000.0, "truth"),
    ("truth/pressure/k1", "sensor_msgs/msg/FluidPressure", 1000.0, "truth"),
    ("truth/temperature/k1", "sensor_msgs/msg/Temperature", 100.0, "truth"),
    ("controller/status", T.STATUS_TYPE, 10.0, "status"),
    ("/clock", "rosgraph_msgs/msg/Clock", None, "clock"),
])
def test_bench_topic_has_the_contract_type_rate_and_direction(name: str, msgtype: str,
                                                              rate: float | None,
                                                              direction: str) -> None:
    spec = {t.name: t for t in T.bench_topics(["k1"])}[name]
    assert (spec.msgtype, spec.rate_hz, spec.direction) == (msgtype, rate, direction)
    assert spec.description


def test_every_bench_topic_type_has_a_fast_encoder_and_a_known_direction() -> None:
    for spec in T.bench_topics(["k1", "k2", "k3"]):
        assert spec.msgtype in M.FAST_TYPES
        assert spec.direction in T.DIRECTIONS


def test_single_pack_bench_has_one_topic_of_each_per_pack_kind() -> None:
    names = [t.name for t in T.bench_topics(["main"])]
    assert len(names) == len(set(names)) == 14
    assert "sensors/pressure/main" in names and "truth/temperature/main" in names


@pytest.mark.parametrize("packs,match", [
    (["K1"], "'K1'"), (["1k"], "'1k'"), (["k-1"], "'k-1'"), ([""], "''"),
    (["k1", "k 2"], "'k 2'"), (["k1", "k1"], "given twice"), (["motor"], "clashes"),
    ([], "at least one"), ("k1", "string"),
])
def test_bad_pack_names_raise_value_error_naming_the_pack(packs: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        T.bench_topics(packs)


def test_truth_joint_names_are_fixed_joints_then_packs() -> None:
    assert T.truth_joint_names(["k1", "k2"]) == BENCH_JOINTS


@pytest.mark.parametrize("rel,ns,expected", [
    ("estop", T.NAMESPACE, "/bench/estop"),
    ("sensors/pressure/k1", "/rig2/bench", "/rig2/bench/sensors/pressure/k1"),
    ("estop", "rig2/", "/rig2/estop"),
    ("estop", "/", "/estop"),
    ("estop", "", "/estop"),
    ("/clock", "/bench", "/clock"),
])
def test_full_name_resolves_relative_names_and_keeps_absolute_ones(rel: str, ns: str,
                                                                   expected: str) -> None:
    assert T.full_name(rel, ns) == expected


def test_topic_spec_full_name_uses_the_default_namespace() -> None:
    spec = T.bench_topics(["k1"])[0]
    assert spec.full_name() == "/bench/valve/k1/command"


def test_status_contract_constants() -> None:
    assert T.STATUS_TYPE == "diagnostic_msgs/msg/DiagnosticStatus"
    assert T.STATUS_KEYS == ("step", "step_name", "state", "reason")
    assert set(T.STATUS_STATES) == {"idle", "running", "done", "aborted"}
    assert T.STATUS_LEVELS == {"OK": 0, "WARN": 1, "ERROR": 2}
