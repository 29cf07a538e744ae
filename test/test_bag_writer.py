"""BagWriter: round trips through rosbags and the mcap library, metadata, safety rules."""
from __future__ import annotations

import os
import shutil
import sqlite3
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader

from clutch_twin.bag import messages as M
from clutch_twin.bag.writer import BagError, BagExistsError, BagWriter

STORAGES = ["mcap", "sqlite3"]
JOINTS = ["motor", "input_shaft", "output_shaft", "brake", "k1"]


def sample() -> list[tuple[str, str, int, bytes]]:
    """(topic, msgtype, stamp_ns, data) of every bench type, stamps interleaved."""
    enc = M.JointStateEncoder(JOINTS)
    out = []
    for k in range(40):
        t = 1_000_000_000 + k * 1_000_000
        out.append(("/bench/truth/joint_states", M.JOINT_STATE_TYPE, t,
                    enc.encode(t, [k * 0.1] * 5, [k * 1.0] * 5, [-k * 2.0] * 5)))
        out.append(("/bench/sensors/pressure/k1", M.FLUID_PRESSURE_TYPE, t,
                    M.encode_fluid_pressure(t, 1e5 + k, 0.0, "k1")))
        if k % 10 == 0:
            out.append(("/bench/truth/temperature/k1", M.TEMPERATURE_TYPE, t,
                        M.encode_temperature(t, 40.0 + k)))
            out.append(("/bench/controller/status", M.STATUS_TYPE, t,
                        M.encode_status("shift", 0, "running", "controller",
                                        {"step": str(k), "state": "running"})))
    out.append(("/bench/valve/k1/command", M.FLOAT64_TYPE, 1_000_500_000, M.encode_float64(0.5)))
    out.append(("/bench/estop", M.BOOL_TYPE, 1_000_600_000, M.encode_bool(True)))
    out.append(("/clock", M.CLOCK_TYPE, 1_000_700_000, M.encode_clock(1_000_700_000)))
    return out


def write_bag(out: Path, storage: str = "mcap", messages: list | None = None,
              **kwargs: Any) -> list[tuple[str, str, int, bytes]]:
    messages = sample() if messages is None else messages
    with BagWriter(out, storage, **kwargs) as bag:
        handles: dict[str, Any] = {}
        for topic, msgtype, stamp, data in messages:
            if topic not in handles:
                handles[topic] = bag.add_topic(topic, msgtype)
            bag.write(handles[topic], stamp, data)
    return messages


def read_all(path: Path) -> tuple[dict[str, str], dict[str, int], list[tuple[str, int, bytes]]]:
    with AnyReader([path]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        msgs = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)  # every message decodes with the bag's defs
    return types, counts, msgs


def mcap_file(bag: Path) -> Path:
    return bag / f"{bag.name}_0.mcap"


# --------------------------------------------------------------------------- round trips

@pytest.mark.parametrize("storage", STORAGES)
def test_round_trip_through_anyreader_keeps_topics_types_counts_stamps_and_bytes(
        tmp_path: Path, storage: str) -> None:
    written = write_bag(tmp_path / "bag", storage)
    types, counts, msgs = read_all(tmp_path / "bag")
    assert types == {topic: msgtype for topic, msgtype, _, _ in written}
    assert counts == {topic: sum(1 for w in written if w[0] == topic) for topic in types}
    expected = sorted(((topic, t, data) for topic, _, t, data in written), key=lambda m: m[1])
    assert sorted(msgs, key=lambda m: (m[1], m[0])) == sorted(expected, key=lambda m: (m[1], m[0]))


@pytest.mark.parametrize("storage", STORAGES)
def test_bag_has_ros2_bag_layout_and_file_name(tmp_path: Path, storage: str) -> None:
    write_bag(tmp_path / "run1", storage)
    suffix = ".mcap" if storage == "mcap" else ".db3"
    assert sorted(p.name for p in (tmp_path / "run1").iterdir()) == \
        sorted(["metadata.yaml", f"run1_0{suffix}"])
    assert [p.name for p in tmp_path.iterdir()] == ["run1"]


@pytest.mark.parametrize("storage", STORAGES)
def test_metadata_yaml_is_version_9_with_counts_qos_and_type_hashes(tmp_path: Path,
                                                                    storage: str) -> None:
    written = write_bag(tmp_path / "bag", storage)
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == storage
    assert info["message_count"] == len(written)
    stamps = [w[2] for w in written]
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(stamps)
    assert info["duration"]["nanoseconds"] == max(stamps) - min(stamps)
    assert info["files"][0]["path"] == info["relative_file_paths"][0]
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"].startswith("RIHS01_")
        (qos,) = meta["offered_qos_profiles"]
        assert (qos["reliability"], qos["history"], qos["depth"], qos["durability"]) == \
            ("reliable", "keep_last", 10, "volatile")
        assert entry["message_count"] == sum(1 for w in written if w[0] == meta["name"])


@pytest.mark.parametrize("storage", STORAGES)
def test_metadata_yaml_is_exactly_what_pyyaml_dumps_of_its_content(tmp_path: Path,
                                                                   storage: str) -> None:
    # the writer builds metadata.yaml from the dump of the inner mapping (one dump, not two)
    write_bag(tmp_path / "bag", storage)
    text = (tmp_path / "bag" / "metadata.yaml").read_text()
    assert text == yaml.dump(yaml.safe_load(text), Dumper=getattr(yaml, "CSafeDumper",
                                                                   yaml.SafeDumper),
                             default_flow_style=False, sort_keys=False, width=1 << 16)


def test_mcap_file_is_read_by_the_mcap_library_with_crcs_checked(tmp_path: Path) -> None:
    written = write_bag(tmp_path / "bag")
    with mcap_file(tmp_path / "bag").open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert reader.get_header().profile == "ros2"
        topics = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        assert topics == {topic: msgtype for topic, msgtype, _, _ in written}
        assert all(ch.message_encoding == "cdr" for ch in summary.channels.values())
        assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
        assert summary.statistics.message_count == len(written)
        got = [(ch.topic, msg.log_time, msg.data) for _, ch, msg in reader.iter_messages()]
        assert len(got) == len(written)
        assert sorted(got) == sorted((w[0], w[2], w[3]) for w in written)
        (meta,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert yaml.safe_load(meta.metadata["serialized_metadata"])["version"] == 9


def test_mcap_channels_carry_offered_qos_like_ros2_bag(tmp_path: Path) -> None:
    write_bag(tmp_path / "bag")
    with mcap_file(tmp_path / "bag").open("rb") as f:
        channel = next(iter(make_reader(f).get_summary().channels.values()))
    (qos,) = yaml.safe_load(channel.metadata["offered_qos_profiles"])
    assert qos["reliability"] == "reliable" and qos["depth"] == 10
    assert qos["deadline"] == {"sec": 9223372036, "nsec": 854775807}


def test_message_definitions_are_stored_for_mcap(tmp_path: Path) -> None:
    write_bag(tmp_path / "bag")
    with mcap_file(tmp_path / "bag").open("rb") as f:
        schemas = {s.name: s.data.decode() for s in make_reader(f).get_summary().schemas.values()}
    assert "float64 fluid_pressure" in schemas[M.FLUID_PRESSURE_TYPE]
    assert "MSG: std_msgs/Header" in schemas[M.JOINT_STATE_TYPE]
    assert "KeyValue[] values" in schemas[M.STATUS_TYPE]


def test_message_definitions_are_stored_for_sqlite3(tmp_path: Path) -> None:
    write_bag(tmp_path / "bag", "sqlite3")
    con = sqlite3.connect(tmp_path / "bag" / "bag_0.db3")
    rows = dict(con.execute("SELECT topic_type, encoded_message_definition "
                            "FROM message_definitions"))
    qos = con.execute("SELECT offered_qos_profiles FROM topics").fetchone()[0]
    version = con.execute("SELECT metadata_version FROM metadata").fetchone()[0]
    con.close()
    assert "float64 variance" in rows[M.TEMPERATURE_TYPE]
    assert "string[] name" in rows[M.JOINT_STATE_TYPE]
    assert yaml.safe_load(qos)[0]["reliability"] == "reliable"
    assert version == 9


def test_best_effort_qos_is_recorded_when_asked(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("/bench/sensors/pressure/k1", M.FLUID_PRESSURE_TYPE, qos="best_effort")
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    qos = info["rosbag2_bagfile_information"]["topics_with_message_count"][0]["topic_metadata"]
    assert qos["offered_qos_profiles"][0]["reliability"] == "best_effort"


@pytest.mark.parametrize("compression", ["lz4", "zstd"])
def test_compressed_mcap_chunks_round_trip(tmp_path: Path, compression: str) -> None:
    written = write_bag(tmp_path / "bag", compression=compression)
    _, _, msgs = read_all(tmp_path / "bag")
    assert sorted(msgs) == sorted((w[0], w[2], w[3]) for w in written)
    if compression == "lz4":
        with mcap_file(tmp_path / "bag").open("rb") as f:
            assert sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages()) \
                == len(written)


@pytest.mark.parametrize("storage", STORAGES)
def test_many_chunks_and_out_of_order_stamps_read_back_in_time_order(tmp_path: Path,
                                                                     storage: str) -> None:
    enc = M.JointStateEncoder([f"j{i}" for i in range(8)])
    messages = []
    for k in range(6000):  # ~1.9 MB of JointState: several 1 MiB mcap chunks
        t = (6000 - k) * 1_000_000 if k % 500 == 0 else 10_000_000_000 + k * 1_000_000
        messages.append(("/bench/truth/joint_states", M.JOINT_STATE_TYPE, t,
                         enc.encode(t, [1.0] * 8, [2.0] * 8, [3.0] * 8)))
    write_bag(tmp_path / "bag", storage, messages)
    _, counts, msgs = read_all(tmp_path / "bag")
    assert counts == {"/bench/truth/joint_states": 6000}
    assert [m[1] for m in msgs] == sorted(m[2] for m in messages)


@pytest.mark.parametrize("storage", STORAGES)
def test_empty_bag_with_topics_but_no_messages_is_readable(tmp_path: Path, storage: str) -> None:
    with BagWriter(tmp_path / "bag", storage) as bag:
        bag.add_topic("/bench/estop", M.BOOL_TYPE)
    types, counts, msgs = read_all(tmp_path / "bag")
    assert types == {"/bench/estop": M.BOOL_TYPE} and counts == {"/bench/estop": 0}
    assert msgs == []


# --------------------------------------------------------------------------- flush

def test_flushed_mcap_data_is_readable_from_the_partial_file_before_close(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / "bag")
    try:
        h = bag.add_topic("/bench/sensors/pressure/k1", M.FLUID_PRESSURE_TYPE)
        for k in range(100):
            bag.write(h, k, M.encode_fluid_pressure(k, float(k)))
        bag.flush()
        bag.write(h, 100, M.encode_fluid_pressure(100, 100.0))  # not flushed
        crashed = tmp_path / "crashed.mcap"
        shutil.copy(bag.partial_path / "bag_0.mcap", crashed)
    finally:
        bag.abort()
    count = 0
    with crashed.open("rb") as f:
        records = StreamReader(f, validate_crcs=True).records
        with pytest.raises(EndOfFile):  # no summary, no footer: the stream just stops
            for record in records:
                count += type(record).__name__ == "Message"
    assert count == 100


def test_flushed_sqlite3_data_is_committed_before_close(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / "bag", "sqlite3")
    try:
        h = bag.add_topic("/bench/estop", M.BOOL_TYPE)
        for k in range(30):
            bag.write(h, k, M.encode_bool(k % 2 == 0))
        bag.flush()
        con = sqlite3.connect(f"file:{bag.partial_path / 'bag_0.db3'}?mode=ro", uri=True)
        count = con.execute("SELECT COUNT(*) FROM messages").fetchone()[0]
        con.close()
    finally:
        bag.abort()
    assert count == 30


# --------------------------------------------------------------------------- safety rules

@pytest.mark.parametrize("storage", STORAGES)
def test_bag_appears_only_on_close_and_is_written_beside_it(tmp_path: Path, storage: str) -> None:
    out = tmp_path / "bag"
    bag = BagWriter(out, storage)
    h = bag.add_topic("/bench/estop", M.BOOL_TYPE)
    bag.write(h, 1, M.encode_bool(True))
    assert not out.exists()
    assert bag.partial_path.parent == tmp_path
    assert bag.partial_path.name.startswith(".bag.partial-")
    bag.close()
    assert out.is_dir() and not bag.partial_path.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bag"]


@pytest.mark.parametrize("storage", STORAGES)
def test_exception_inside_with_removes_the_partial_bag_and_propagates(tmp_path: Path,
                                                                      storage: str) -> None:
    with pytest.raises(RuntimeError, match="simulated failure"):
        with BagWriter(tmp_path / "bag", storage) as bag:
            h = bag.add_topic("/bench/estop", M.BOOL_TYPE)
            bag.write(h, 1, M.encode_bool(True))
            raise RuntimeError("simulated failure")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("existing", ["bag", "empty_dir", "file"])
def test_existing_output_raises_bag_exists_error_before_writing(tmp_path: Path,
                                                                existing: str) -> None:
    out = tmp_path / "out"
    if existing == "bag":
        write_bag(out)
    elif existing == "empty_dir":
        out.mkdir()
    else:
        out.write_text("notes")
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(BagExistsError, match=r"out: exists already.*--force"):
        BagWriter(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert issubclass(BagExistsError, BagError)


@pytest.mark.parametrize("storage", STORAGES)
def test_force_replaces_the_old_bag_only_after_the_new_one_is_complete(tmp_path: Path,
                                                                       storage: str) -> None:
    out = tmp_path / "bag"
    old = write_bag(out, "mcap")
    new = [("/bench/estop", M.BOOL_TYPE, 7, M.encode_bool(False))]
    bag = BagWriter(out, storage, force=True)
    h = bag.add_topic("/bench/estop", M.BOOL_TYPE)
    bag.write(h, 7, new[0][3])
    assert len(read_all(out)[2]) == len(old)  # old bag intact while the new one is written
    bag.close()
    assert read_all(out)[2] == [("/bench/estop", 7, new[0][3])]
    assert [p.name for p in tmp_path.iterdir()] == ["bag"]


def test_force_keeps_the_old_bag_when_the_new_one_fails(tmp_path: Path) -> None:
    out = tmp_path / "bag"
    old = write_bag(out)
    with pytest.raises(KeyboardInterrupt):
        with BagWriter(out, force=True) as bag:
            bag.add_topic("/bench/estop", M.BOOL_TYPE)
            raise KeyboardInterrupt
    assert len(read_all(out)[2]) == len(old)
    assert [p.name for p in tmp_path.iterdir()] == ["bag"]


@pytest.mark.parametrize("content", ["file", "subdir", "other_files"])
def test_force_refuses_to_replace_something_that_is_not_a_bag(tmp_path: Path,
                                                              content: str) -> None:
    out = tmp_path / "results"
    if content == "file":
        out.write_text("important")
    elif content == "subdir":
        out.mkdir()
        (out / "sub").mkdir()
        (out / "metadata.yaml").write_text("")
    else:
        out.mkdir()
        (out / "notes.txt").write_text("important")
    with pytest.raises(BagError, match=r"results: exists and is not a rosbag2 bag"):
        BagWriter(out, force=True)
    assert out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


@pytest.mark.parametrize("storage", ["hdf5", "MCAP", ""])
def test_invalid_storage_raises_bag_error_naming_it(tmp_path: Path, storage: str) -> None:
    with pytest.raises(BagError, match=f"storage '{storage}' is not one of mcap, sqlite3"):
        BagWriter(tmp_path / "bag", storage)
    assert list(tmp_path.iterdir()) == []


def test_compression_needs_mcap(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="needs storage 'mcap'"):
        BagWriter(tmp_path / "bag", "sqlite3", compression="zstd")


# --------------------------------------------------------------------------- misuse

@pytest.fixture(params=STORAGES)
def open_bag(request: pytest.FixtureRequest, tmp_path: Path) -> Any:
    bag = BagWriter(tmp_path / "bag", request.param)
    yield bag
    bag.abort()


@pytest.mark.parametrize("name", ["bench/estop", "/bench/", "/bench//estop", "/bench/e stop"])
def test_add_topic_rejects_names_that_are_not_absolute_topics(open_bag: BagWriter,
                                                              name: str) -> None:
    with pytest.raises(BagError, match="must be absolute"):
        open_bag.add_topic(name, M.BOOL_TYPE)


def test_add_topic_rejects_a_duplicate_topic(open_bag: BagWriter) -> None:
    open_bag.add_topic("/bench/estop", M.BOOL_TYPE)
    with pytest.raises(BagError, match="'/bench/estop' is added twice"):
        open_bag.add_topic("/bench/estop", M.BOOL_TYPE)


def test_add_topic_rejects_an_unknown_type(open_bag: BagWriter) -> None:
    with pytest.raises(BagError, match="'clutch_msgs/msg/Nope' .* unknown to the typestore"):
        open_bag.add_topic("/bench/x", "clutch_msgs/msg/Nope")


def test_add_topic_rejects_an_unknown_qos(open_bag: BagWriter) -> None:
    with pytest.raises(BagError, match="qos 'transient_local'"):
        open_bag.add_topic("/bench/x", M.BOOL_TYPE, qos="transient_local")


@pytest.mark.parametrize("stamp,data", [(-1, b"\x00\x01\x00\x00\x01"), (1.5, b"x"),
                                        (5, "not bytes")])
def test_write_rejects_bad_stamps_and_data(open_bag: BagWriter, stamp: Any, data: Any) -> None:
    h = open_bag.add_topic("/bench/estop", M.BOOL_TYPE)
    with pytest.raises(BagError, match="cannot write a message at stamp_ns="):
        open_bag.write(h, stamp, data)


def test_write_with_a_handle_of_another_bag_is_refused(open_bag: BagWriter,
                                                       tmp_path: Path) -> None:
    with BagWriter(tmp_path / "other") as other:
        foreign = other.add_topic("/bench/estop", M.BOOL_TYPE)
        with pytest.raises(BagError, match="belongs to another bag"):
            open_bag.write(foreign, 1, M.encode_bool(True))


def test_write_after_close_is_refused(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / "bag")
    h = bag.add_topic("/bench/estop", M.BOOL_TYPE)
    bag.close()
    bag.close()  # idempotent
    assert bag.closed
    with pytest.raises(BagError, match="bag is closed"):
        bag.write(h, 1, M.encode_bool(True))
    with pytest.raises(BagError, match="bag is closed"):
        bag.flush()


def test_bag_directory_gets_the_usual_permissions_not_a_private_temp_mode(tmp_path: Path) -> None:
    write_bag(tmp_path / "bag")
    assert (tmp_path / "bag").stat().st_mode & 0o055 == 0o055 & ~_umask()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
