"""read_topics/joint on bags from BagWriter and from other rosbag2 writers; bag_info/info CLI."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapLibWriter
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter

from clutch_twin.bag import messages as M
from clutch_twin.bag.info import add_info_parser, bag_info, format_info
from clutch_twin.bag.reader import BagReadError, TopicData, joint, read_topics
from clutch_twin.bag.writer import BagError, BagWriter, default_typestore

STORAGES = ["mcap", "sqlite3"]
JOINTS = ["motor", "input_shaft", "output_shaft", "brake", "k1", "k2"]
N = 200
T0 = 1_734_000_000_000_000_000  # wall-clock stamps [ns]
DT = 1_000_000  # 1 kHz
LAG = 400_000  # header stamp = log time - LAG


def stamp(k: int) -> int:
    return T0 + k * DT


def truth(k: int) -> tuple[list[float], list[float], list[float]]:
    return ([k * 0.01 + i for i in range(6)], [k * 0.5 - i for i in range(6)],
            [k * -0.25 + 10 * i for i in range(6)])


def write_bench_bag(out: Path, storage: str) -> Path:
    truth_enc = M.JointStateEncoder(JOINTS, "world")
    shaft_enc = M.JointStateEncoder(["input_shaft"])
    with BagWriter(out, storage) as bag:
        h_truth = bag.add_topic("/bench/truth/joint_states", M.JOINT_STATE_TYPE)
        h_shaft = bag.add_topic("/bench/sensors/torque_speed/input", M.JOINT_STATE_TYPE)
        h_p = bag.add_topic("/bench/sensors/pressure/k1", M.FLUID_PRESSURE_TYPE)
        h_temp = bag.add_topic("/bench/truth/temperature/k1", M.TEMPERATURE_TYPE)
        h_cmd = bag.add_topic("/bench/valve/k1/command", M.FLOAT64_TYPE)
        h_estop = bag.add_topic("/bench/estop", M.BOOL_TYPE)
        h_clock = bag.add_topic("/clock", M.CLOCK_TYPE)
        h_status = bag.add_topic("/bench/controller/status", M.STATUS_TYPE)
        for k in range(N):
            t = stamp(k)
            bag.write(h_truth, t, truth_enc.encode(t - LAG, *truth(k)))
            bag.write(h_shaft, t, shaft_enc.encode(t - LAG, [], [100.0 + k], [-5.0 * k]))
            bag.write(h_p, t, M.encode_fluid_pressure(t - LAG, 1e5 + 10 * k, 4.0, "k1"))
            bag.write(h_clock, t, M.encode_clock(t))
            if k % 10 == 0:
                bag.write(h_temp, t, M.encode_temperature(t - LAG, 40.0 + k, 0.01))
            if k % 50 == 0:
                bag.write(h_cmd, t, M.encode_float64(k / 200))
                bag.write(h_status, t, M.encode_status(
                    "shift_1_2", 0, "running", "controller",
                    {"step": str(k // 50), "step_name": f"s{k}", "state": "running",
                     "reason": ""}))
        bag.write(h_estop, stamp(N), M.encode_bool(True))
    return out


@pytest.fixture(scope="module", params=STORAGES)
def bench_bag(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_bench_bag(tmp_path_factory.mktemp(request.param) / "bench", request.param)


@pytest.fixture(scope="module")
def bench_data(bench_bag: Path) -> dict[str, TopicData]:
    return read_topics(bench_bag)


def seconds(ns: np.ndarray | list[int]) -> np.ndarray:
    ns = np.asarray(ns, dtype=np.int64)
    return (ns // 10**9).astype(float) + (ns % 10**9) * 1e-9


# --------------------------------------------------------------------------- bench types

def test_every_topic_is_read_with_its_type_and_count(bench_data: dict[str, TopicData]) -> None:
    counts = {k: (v.msgtype, len(v)) for k, v in bench_data.items()}
    assert counts == {
        "/bench/truth/joint_states": (M.JOINT_STATE_TYPE, N),
        "/bench/sensors/torque_speed/input": (M.JOINT_STATE_TYPE, N),
        "/bench/sensors/pressure/k1": (M.FLUID_PRESSURE_TYPE, N),
        "/bench/truth/temperature/k1": (M.TEMPERATURE_TYPE, N // 10),
        "/bench/valve/k1/command": (M.FLOAT64_TYPE, N // 50),
        "/bench/estop": (M.BOOL_TYPE, 1),
        "/clock": (M.CLOCK_TYPE, N),
        "/bench/controller/status": (M.STATUS_TYPE, N // 50),
    }


def test_joint_state_fields_are_joint_matrices_and_t_is_the_header_stamp(
        bench_data: dict[str, TopicData]) -> None:
    td = bench_data["/bench/truth/joint_states"]
    assert td.names == JOINTS
    expected = [np.array([truth(k)[f] for k in range(N)]) for f in range(3)]
    for label, values in zip(("position", "velocity", "effort"), expected):
        assert td.fields[label].shape == (N, 6)
        np.testing.assert_array_equal(td.fields[label], values)
    np.testing.assert_array_equal(td.log_t, seconds([stamp(k) for k in range(N)]))
    np.testing.assert_array_equal(td.t, seconds([stamp(k) - LAG for k in range(N)]))


def test_empty_joint_arrays_read_as_nan(bench_data: dict[str, TopicData]) -> None:
    td = bench_data["/bench/sensors/torque_speed/input"]
    assert td.names == ["input_shaft"]
    assert np.isnan(td.fields["position"]).all() and td.fields["position"].shape == (N, 1)
    np.testing.assert_array_equal(joint(td, "input_shaft", "velocity"), 100.0 + np.arange(N))
    np.testing.assert_array_equal(joint(td, "input_shaft", "effort"), -5.0 * np.arange(N))


def test_joint_helper_returns_one_column(bench_data: dict[str, TopicData]) -> None:
    td = bench_data["/bench/truth/joint_states"]
    np.testing.assert_array_equal(joint(td, "k2", "effort"), [truth(k)[2][5] for k in range(N)])


@pytest.mark.parametrize("topic,name,field,match", [
    ("/bench/truth/joint_states", "k9", "velocity", "no joint 'k9'; joints are motor"),
    ("/bench/truth/joint_states", "k1", "speed", "field 'speed' is not one of"),
    ("/bench/sensors/pressure/k1", "k1", "position", "has no joints"),
])
def test_joint_helper_errors_name_topic_and_reason(bench_data: dict[str, TopicData], topic: str,
                                                   name: str, field: str, match: str) -> None:
    with pytest.raises(BagReadError, match=match):
        joint(bench_data[topic], name, field)


def test_pressure_temperature_command_estop_clock_fields(bench_data: dict[str, TopicData]) -> None:
    p = bench_data["/bench/sensors/pressure/k1"]
    np.testing.assert_array_equal(p.fields["fluid_pressure"], 1e5 + 10 * np.arange(N))
    np.testing.assert_array_equal(p.fields["variance"], np.full(N, 4.0))
    np.testing.assert_array_equal(p.t, seconds([stamp(k) - LAG for k in range(N)]))
    temp = bench_data["/bench/truth/temperature/k1"]
    np.testing.assert_array_equal(temp.fields["temperature"], 40.0 + np.arange(0, N, 10))
    cmd = bench_data["/bench/valve/k1/command"]
    np.testing.assert_array_equal(cmd.fields["data"], np.arange(0, N, 50) / 200)
    np.testing.assert_array_equal(cmd.t, cmd.log_t)  # no header: t is the log time
    estop = bench_data["/bench/estop"]
    assert estop.fields["data"].dtype == bool and estop.fields["data"].tolist() == [True]
    clock = bench_data["/clock"]
    np.testing.assert_array_equal(clock.fields["clock"], clock.log_t)


def test_status_messages_are_kept_as_dicts(bench_data: dict[str, TopicData]) -> None:
    td = bench_data["/bench/controller/status"]
    first = td.fields["messages"][0]
    assert td.fields["messages"].dtype == object
    assert first == {"level": 0, "name": "shift_1_2", "message": "running",
                     "hardware_id": "controller",
                     "values": {"step": "0", "step_name": "s0", "state": "running",
                                "reason": ""}}
    assert td.fields["level"].tolist() == [0] * (N // 50)


def test_topics_can_be_chosen_by_absolute_or_unique_relative_name(bench_bag: Path) -> None:
    got = read_topics(bench_bag, ["truth/joint_states", "/bench/estop", "pressure/k1"])
    assert list(got) == ["truth/joint_states", "/bench/estop", "pressure/k1"]
    assert got["truth/joint_states"].topic == "/bench/truth/joint_states"
    assert got["pressure/k1"].topic == "/bench/sensors/pressure/k1"


def test_unknown_topic_raises_naming_it_and_the_bag(bench_bag: Path) -> None:
    with pytest.raises(BagReadError, match=r"bench: topic\(s\) truth/joint_state not in the bag"):
        read_topics(bench_bag, ["truth/joint_state"])


def test_single_storage_file_is_read_like_the_bag(bench_bag: Path,
                                                  bench_data: dict[str, TopicData]) -> None:
    (file,) = [p for p in bench_bag.iterdir() if p.suffix in (".mcap", ".db3")]
    got = read_topics(file, ["/bench/truth/joint_states"])["/bench/truth/joint_states"]
    np.testing.assert_array_equal(got.fields["effort"],
                                  bench_data["/bench/truth/joint_states"].fields["effort"])


# --------------------------------------------------------------------------- other writers

def fp_messages(ts: Any, n: int = 30) -> list[tuple[int, bytes]]:
    out = []
    for k in range(n):
        msg = ts.types[M.FLUID_PRESSURE_TYPE](
            header=ts.types["std_msgs/msg/Header"](
                stamp=ts.types["builtin_interfaces/msg/Time"](sec=k, nanosec=5), frame_id="p"),
            fluid_pressure=1000.0 * k, variance=0.5)
        out.append((k * 10**9 + 7, bytes(ts.serialize_cdr(msg, M.FLUID_PRESSURE_TYPE))))
    return out


@pytest.mark.parametrize("version", [8, 9])
@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
def test_bags_from_rosbags_writer_versions_8_and_9_are_read(tmp_path: Path, version: int,
                                                            storage: StoragePlugin) -> None:
    ts = default_typestore()
    out = tmp_path / "rec"
    with RosbagsWriter(out, version=version, storage_plugin=storage) as writer:
        conn = writer.add_connection("/bench/truth/pressure/k1", M.FLUID_PRESSURE_TYPE,
                                     typestore=ts)
        for t, raw in fp_messages(ts):
            writer.write(conn, t, raw)
    td = read_topics(out)["/bench/truth/pressure/k1"]
    np.testing.assert_array_equal(td.fields["fluid_pressure"], 1000.0 * np.arange(30))
    np.testing.assert_allclose(td.t, np.arange(30) + 5e-9, rtol=0, atol=1e-12)
    np.testing.assert_allclose(td.log_t, np.arange(30) + 7e-9, rtol=0, atol=1e-12)
    assert bag_info(out).version == version


@pytest.mark.parametrize("chunked", [False, True])
def test_mcap_from_the_mcap_library_is_read_with_or_without_chunks(tmp_path: Path,
                                                                   chunked: bool) -> None:
    ts = default_typestore()
    path = tmp_path / "lib.mcap"
    msgdef, _ = ts.generate_msgdef(M.FLUID_PRESSURE_TYPE, ros_version=2)
    with path.open("wb") as f:
        writer = McapLibWriter(f, use_chunking=chunked, compression=CompressionType.LZ4)
        writer.start("ros2", "test")
        sid = writer.register_schema(M.FLUID_PRESSURE_TYPE, "ros2msg", msgdef.encode())
        cid = writer.register_channel("/p", "cdr", sid, {"offered_qos_profiles": ""})
        for t, raw in reversed(fp_messages(ts)):  # written out of time order
            writer.add_message(cid, t, raw, t)
        writer.finish()
    td = read_topics(path)["/p"]
    np.testing.assert_array_equal(td.fields["fluid_pressure"], 1000.0 * np.arange(30))
    assert np.all(np.diff(td.log_t) > 0)


@pytest.mark.parametrize("storage", STORAGES)
def test_varying_layouts_fall_back_to_per_message_decoding(tmp_path: Path, storage: str) -> None:
    with BagWriter(tmp_path / "bag", storage) as bag:
        h_js = bag.add_topic("/js", M.JOINT_STATE_TYPE)
        h_p = bag.add_topic("/p", M.FLUID_PRESSURE_TYPE)
        bag.write(h_js, 1, M.encode_joint_state(1, ["a", "b"], [1.0, 2.0], [], []))
        bag.write(h_js, 2, M.encode_joint_state(2, ["b", "c"], [3.0, 4.0], [5.0, 6.0], []))
        bag.write(h_js, 3, M.encode_joint_state(3, ["a", "b"], [7.0, 8.0], [], [], "frame"))
        for k, frame in enumerate(["", "ab", "abcdefghi"]):
            bag.write(h_p, k + 1, M.encode_fluid_pressure(k + 1, 10.0 * k, 1.0, frame))
    got = read_topics(tmp_path / "bag")
    js = got["/js"]
    assert js.names == ["a", "b", "c"]
    np.testing.assert_array_equal(js.fields["position"],
                                  [[1, 2, np.nan], [np.nan, 3, 4], [7, 8, np.nan]])
    np.testing.assert_array_equal(js.fields["velocity"][1], [np.nan, 5, 6])
    np.testing.assert_array_equal(got["/p"].fields["fluid_pressure"], [0.0, 10.0, 20.0])


@pytest.mark.parametrize("storage", STORAGES)
def test_big_endian_messages_are_read_through_rosbags(tmp_path: Path, storage: str) -> None:
    ts = default_typestore()
    js = ts.types[M.JOINT_STATE_TYPE](
        header=ts.types["std_msgs/msg/Header"](
            stamp=ts.types["builtin_interfaces/msg/Time"](sec=3, nanosec=0), frame_id=""),
        name=["a"], position=np.array([1.5]), velocity=np.array([2.5]), effort=np.array([]))
    with BagWriter(tmp_path / "bag", storage) as bag:
        h_js = bag.add_topic("/js", M.JOINT_STATE_TYPE)
        h_f = bag.add_topic("/f", M.FLOAT64_TYPE)
        bag.write(h_js, 5, bytes(ts.serialize_cdr(js, M.JOINT_STATE_TYPE, little_endian=False)))
        bag.write(h_f, 5, bytes(ts.serialize_cdr(ts.types[M.FLOAT64_TYPE](data=-4.0),
                                                 M.FLOAT64_TYPE, little_endian=False)))
    got = read_topics(tmp_path / "bag")
    assert got["/js"].names == ["a"] and got["/js"].t.tolist() == [3.0]
    np.testing.assert_array_equal(got["/js"].fields["velocity"], [[2.5]])
    assert np.isnan(got["/js"].fields["effort"]).all()
    assert got["/f"].fields["data"].tolist() == [-4.0]


def test_other_types_are_flattened_to_numeric_fields(tmp_path: Path) -> None:
    ts = default_typestore()
    ty = ts.types
    with BagWriter(tmp_path / "bag") as bag:
        h_tw = bag.add_topic("/tw", "geometry_msgs/msg/TwistStamped")
        h_imu = bag.add_topic("/imu", "sensor_msgs/msg/Imu")
        for k in range(5):
            hdr = ty["std_msgs/msg/Header"](
                stamp=ty["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id="base")
            v = ty["geometry_msgs/msg/Vector3"]
            tw = ty["geometry_msgs/msg/TwistStamped"](header=hdr, twist=ty[
                "geometry_msgs/msg/Twist"](linear=v(x=k, y=0.0, z=0.0), angular=v(x=0.0, y=0.0,
                                                                                  z=-k)))
            bag.write(h_tw, 100 + k, bytes(ts.serialize_cdr(tw, tw.__msgtype__)))
            imu = ty["sensor_msgs/msg/Imu"](
                header=hdr, orientation=ty["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1),
                orientation_covariance=np.full(9, float(k)), angular_velocity=v(x=0, y=0, z=k),
                angular_velocity_covariance=np.zeros(9), linear_acceleration=v(x=0, y=0, z=9.81),
                linear_acceleration_covariance=np.zeros(9))
            bag.write(h_imu, 100 + k, bytes(ts.serialize_cdr(imu, imu.__msgtype__)))
    got = read_topics(tmp_path / "bag")
    tw = got["/tw"]
    np.testing.assert_array_equal(tw.fields["twist.linear.x"], np.arange(5.0))
    np.testing.assert_array_equal(tw.fields["twist.angular.z"], -np.arange(5.0))
    np.testing.assert_array_equal(tw.t, np.arange(5.0))
    assert tw.names is None
    imu = got["/imu"]
    assert imu.fields["orientation_covariance"].shape == (5, 9)
    np.testing.assert_array_equal(imu.fields["linear_acceleration.z"], np.full(5, 9.81))


def test_all_zero_header_stamps_fall_back_to_log_time(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "bag") as bag:
        h = bag.add_topic("/p", M.FLUID_PRESSURE_TYPE)
        for k in range(3):
            bag.write(h, (k + 1) * 10**9, M.encode_fluid_pressure(0, 1.0))
    td = read_topics(tmp_path / "bag")["/p"]
    assert td.t.tolist() == [1.0, 2.0, 3.0]


# --------------------------------------------------------------------------- bad bags

def test_missing_bag_raises_naming_the_path(tmp_path: Path) -> None:
    with pytest.raises(BagReadError, match="nowhere: no such bag"):
        read_topics(tmp_path / "nowhere")
    assert issubclass(BagReadError, BagError)


def test_directory_without_metadata_raises_naming_metadata_yaml(tmp_path: Path) -> None:
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "half_0.mcap").write_bytes(b"\x89MCAP0\r\n")
    with pytest.raises(BagReadError, match="half: not a readable rosbag2 bag: metadata.yaml"):
        read_topics(tmp_path / "half")


def test_file_of_another_kind_raises(tmp_path: Path) -> None:
    (tmp_path / "trace.csv").write_text("t,p\n")
    with pytest.raises(BagReadError, match=r"trace.csv: not a rosbag2 bag"):
        read_topics(tmp_path / "trace.csv")


@pytest.mark.parametrize("storage", STORAGES)
def test_truncated_storage_file_raises_naming_the_bag(tmp_path: Path, storage: str) -> None:
    bag = write_bench_bag(tmp_path / "bag", storage)
    (file,) = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
    data = file.read_bytes()
    file.write_bytes(data[:len(data) // 2])
    with pytest.raises(BagReadError, match=r"bag.*: cannot (open bag|read messages)"):
        read_topics(bag)


def test_corrupt_chunk_raises_naming_the_bag(tmp_path: Path) -> None:
    bag = write_bench_bag(tmp_path / "bag", "mcap")
    file = bag / "bag_0.mcap"
    with file.open("rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[0]
    data = bytearray(file.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle:middle + 60] = b"\xff" * 60
    file.write_bytes(bytes(data))
    with pytest.raises(BagReadError, match=r"bag_0.mcap: a chunk is corrupt"):
        read_topics(bag)


# --------------------------------------------------------------------------- info

def test_bag_info_reports_storage_version_span_and_per_topic_rates(bench_bag: Path) -> None:
    info = bag_info(bench_bag)
    assert info.storage in STORAGES and info.version == 9 and info.ros_distro == "jazzy"
    assert info.message_count == N * 4 + N // 10 + 2 * (N // 50) + 1
    assert info.start_s == pytest.approx(T0 * 1e-9)
    assert info.duration_s == pytest.approx(N * DT * 1e-9)
    topics = {t.name: t for t in info.topics}
    assert topics["/bench/truth/joint_states"].count == N
    assert topics["/bench/truth/joint_states"].rate_hz == pytest.approx(1000.0)
    assert topics["/bench/truth/temperature/k1"].rate_hz == pytest.approx(100.0)
    assert topics["/bench/estop"].rate_hz is None
    assert topics["/clock"].msgtype == M.CLOCK_TYPE


def test_bag_info_of_a_single_file_reads_the_embedded_version(bench_bag: Path) -> None:
    (file,) = [p for p in bench_bag.iterdir() if p.suffix in (".mcap", ".db3")]
    info = bag_info(file)
    assert info.version == 9
    assert info.message_count == bag_info(bench_bag).message_count


def test_format_info_lists_every_topic_with_count_and_rate(bench_bag: Path) -> None:
    text = format_info(bag_info(bench_bag))
    assert "Metadata version: 9" in text
    assert "2024-12-12T10:40:00.000 UTC" in text
    line = next(s for s in text.splitlines() if "/bench/sensors/pressure/k1" in s)
    assert "sensor_msgs/msg/FluidPressure" in line and f"{N} msgs" in line
    assert "1000.00 Hz" in line


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="clutch-twin")
    add_info_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(argv)


def test_info_command_prints_the_summary_and_returns_0(bench_bag: Path,
                                                       capsys: pytest.CaptureFixture) -> None:
    args = parse(["info", str(bench_bag)])
    assert args.func(args) == 0
    assert "/bench/truth/joint_states" in capsys.readouterr().out


@pytest.mark.parametrize("make", ["missing", "no_metadata", "text_file"])
def test_info_command_on_a_bad_path_names_it_on_stderr_and_returns_2(
        tmp_path: Path, capsys: pytest.CaptureFixture, make: str) -> None:
    path = tmp_path / "thing"
    if make == "no_metadata":
        path.mkdir()
    elif make == "text_file":
        path.write_text("x")
    args = parse(["info", str(path)])
    assert args.func(args) == 2
    captured = capsys.readouterr()
    assert str(path) in captured.err and captured.out == ""


def test_the_same_topic_asked_twice_is_read_once_under_both_names(bench_bag: Path) -> None:
    got = read_topics(bench_bag, ["/bench/estop", "estop"])
    assert got["/bench/estop"] is got["estop"]
    assert got["estop"].fields["data"].tolist() == [True]
