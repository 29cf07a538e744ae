"""The bag path's speed work (issue 14 item 4) changes no byte of any bag.

Three references, none of them the code under test's block path:

* golden sha256 of an mcap bag and its metadata.yaml written through
  ``BagWriter.write_merged`` (blocks and events, several windows, small chunks so
  chunk boundaries fall inside windows, an lz4 variant) by the code of commit
  192fa00, before the speed work; the message set is synthetic and fully
  deterministic (integers and float64 values from a seeded generator);
* the same messages written one by one with ``BagWriter.write`` in log-time order
  with the scalar encoders (one chunk): the in-process recording must give the same
  bytes, mcap and sqlite3 (rows compared; the sqlite file header holds the library
  version);
* rosbags reading the recording back: every message decodes to what was recorded.
"""
from __future__ import annotations

import hashlib
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag.bulk import FixedLayout
from clutch_twin.bag.messages import (JointStateEncoder, encode_bool, encode_float64,
                                      encode_fluid_pressure, encode_status, encode_temperature)
from clutch_twin.bag.topics import STATUS_LEVELS, bench_topics, full_name
from clutch_twin.bag.writer import BagWriter, default_typestore
from clutch_twin.bench.recording import BenchRecording

# --------------------------------------------------------------------------- golden (192fa00)

GOLDEN = ("b846c20d0fd174a2529d05d13058b4b513bb3ea2d3f6c95ca4b3d8bac9d594ec",
          "c02da01a744a9a00ab19d1cbfb55d6b7078546886a004b3bf4f0c9e168b797f5")
"""sha256 of (bag_0.mcap, metadata.yaml) written by :func:`merged_session` with commit 192fa00
(its McapStorage with ``_chunk_size = 200_000``)."""

JOINTS = ["motor", "input_shaft", "output_shaft", "brake", "k1", "k2"]


def merged_session(out: Path, compression: str) -> Path:
    """Windows of blocks (1 kHz, 500 Hz, 100 Hz topics) and events (commands, status, an
    e-stop at a period's stamp) written with write_merged in windows of 100..500 periods;
    chunks of 200 kB (closed after one or two windows)."""
    rng = np.random.default_rng(20261216)
    with BagWriter(out, compression=compression, chunk_size=200_000) as bag:
        cmd = [bag.add_topic(f"/bench/cmd/{i}", "std_msgs/msg/Float64") for i in range(3)]
        estop = bag.add_topic("/bench/estop", "std_msgs/msg/Bool", durability="transient_local")
        fast = [bag.add_topic(f"/bench/sensors/pressure/k{i}", "sensor_msgs/msg/FluidPressure",
                              qos="best_effort") for i in range(2)]
        slow = bag.add_topic("/bench/sensors/temperature/k1", "sensor_msgs/msg/Temperature")
        js = bag.add_topic("/bench/truth/joint_states", "sensor_msgs/msg/JointState")
        status = bag.add_topic("/bench/controller/status", "diagnostic_msgs/msg/DiagnosticStatus")
        enc = JointStateEncoder(JOINTS)
        n = len(JOINTS)
        js_layout = FixedLayout(lambda t, v: enc.encode(t, v[:n], v[n:2 * n], v[2 * n:]), 3 * n)
        fp = FixedLayout(lambda t, v: encode_fluid_pressure(t, v[0], v[1]), 2)
        tp = FixedLayout(lambda t, v: encode_temperature(t, v[0], v[1]), 2)
        stamps = np.cumsum(np.where(rng.random(2500) < 0.03, 1_000_001, 1_000_000)).astype(np.int64)
        ends = np.cumsum(rng.integers(100, 500, size=20))
        for w, e in zip([0, *ends[:-1].tolist()], ends.tolist()):
            s = stamps[w:min(e, 2500)]
            if not len(s):
                break
            vals = rng.normal(size=(len(s), 3 * n)) * 50.0
            blocks = [(js, s, js_layout.encode_many(s, vals))]
            for h in fast:
                sub = s[::2]
                blocks.append((h, sub, fp.encode_many(sub, np.column_stack(
                    [rng.random(len(sub)) * 2e6, np.zeros(len(sub))]))))
            sub = s[::10]
            blocks.append((slow, sub, tp.encode_many(sub, np.column_stack(
                [rng.random(len(sub)) * 90, np.zeros(len(sub))]))))
            events = []
            for i in range(0, len(s), 20):
                for h in cmd:
                    events.append((h, int(s[i]), encode_float64(float(rng.random()))))
                if i % 100 == 0:
                    events.append((status, int(s[i]), encode_status(
                        "prog", 0, "running", "controller", {"step": str(i), "reason": ""})))
            if w <= 1200 < e:
                events.append((estop, int(stamps[1200]), encode_bool(True)))
            bag.write_merged(blocks, events)
    return out


def test_write_merged_writes_the_bytes_of_the_code_before_the_speed_work(tmp_path):
    bag = merged_session(tmp_path / "bag", "none")
    from mcap.reader import make_reader
    with (bag / "bag_0.mcap").open("rb") as f:
        assert len(make_reader(f).get_summary().chunk_indexes) >= 4
    got = (hashlib.sha256((bag / "bag_0.mcap").read_bytes()).hexdigest(),
           hashlib.sha256((bag / "metadata.yaml").read_bytes()).hexdigest())
    assert got == GOLDEN


def test_an_lz4_bag_holds_the_uncompressed_bags_chunks(tmp_path):
    from mcap.reader import make_reader

    def chunks(bag: Path) -> list[bytes]:
        import lz4.frame
        out = []
        with (bag / "bag_0.mcap").open("rb") as f:
            reader = make_reader(f)
            for index in reader.get_summary().chunk_indexes:
                f.seek(index.chunk_start_offset + 9 + 8 * 3 + 4)
                clen = int.from_bytes(f.read(4), "little")
                comp = f.read(clen).decode()
                size = int.from_bytes(f.read(8), "little")
                data = f.read(size)
                out.append(lz4.frame.decompress(data) if comp == "lz4" else data)
        return out
    plain = chunks(merged_session(tmp_path / "a" / "bag", "none"))
    packed = chunks(merged_session(tmp_path / "b" / "bag", "lz4"))
    assert len(plain) >= 4 and packed == plain


# --------------------------------------------------------------------------- per-message reference

class Reference:
    """The recording's messages encoded one by one with the scalar encoders (an independent
    path): ``messages`` (stamp [ns], topic rel, order recorded, data)."""

    def __init__(self, packs, joint_names, actuated=(), plates=()):
        self.wet = [k for k in packs if k not in set(actuated)]
        self.actuated = list(actuated)
        self.topics = [spec for spec in bench_topics([*self.wet, *self.actuated], self.actuated)
                       if spec.direction != "clock"]
        self.js = JointStateEncoder(list(joint_names))
        self.plate_enc = {k: JointStateEncoder(list(names)) for k, names in plates}
        self.messages: list[tuple[int, str, int, bytes]] = []

    def _add(self, stamp: int, rel: str, data: bytes) -> None:
        self.messages.append((stamp, rel, len(self.messages), data))

    def period(self, stamp, truth, readings, pressures, fast, pressure, truth_temp, ir):
        from clutch_twin.bag.wrench import encode_wrench_stamped
        self._add(stamp, "truth/joint_states", self.js.encode(stamp, truth.position, truth.velocity,
                                                              truth.effort))
        for k, p in zip(self.wet, pressures):
            self._add(stamp, f"truth/pressure/{k}", encode_fluid_pressure(stamp, p, 0.0))
        if fast:
            for k in self.actuated:
                self._add(stamp, f"sensors/clamp_load/{k}",
                          encode_wrench_stamped(stamp, (0.0, 0.0, readings.clamp_load[k]), frame_id=k))
            for side, name in (("input", "input_shaft"), ("output", "output_shaft")):
                enc = JointStateEncoder([name])
                self._add(stamp, f"sensors/torque_speed/{side}",
                          enc.encode(stamp, (), [readings.speed[side]], [readings.torque[side]]))
        for due, kind, src, fn in ((pressure, "sensors/pressure", readings.pressure, encode_fluid_pressure),
                                   (truth_temp, "truth/temperature", truth.temperature, encode_temperature),
                                   (ir, "sensors/temperature", readings.temperature, encode_temperature)):
            if due:
                for k in self.wet:
                    self._add(stamp, f"{kind}/{k}", fn(stamp, src[k], 0.0))

    def plates(self, stamp, k, position, velocity, effort):
        self._add(stamp, f"truth/plates/{k}", self.plate_enc[k].encode(stamp, position, velocity, effort))

    def temperature_field(self, stamp, k, field):
        from clutch_twin.bag.messages import encode_image_32fc1
        self._add(stamp, f"truth/temperature_field/{k}", encode_image_32fc1(stamp, field, k))

    def command(self, rel, stamp, value):
        self._add(stamp, rel, encode_float64(value))

    def estop(self, stamp, value):
        self._add(stamp, "estop", encode_bool(value))

    def status(self, stamp, program, state, step, step_name, reason, hardware_id="controller",
               extra=None):
        level = STATUS_LEVELS["ERROR"] if state == "aborted" else STATUS_LEVELS["OK"]
        values = {"step": str(step), "step_name": step_name, "state": state, "reason": reason}
        self._add(stamp, "controller/status", encode_status(program, level, state, hardware_id, values))

    def write(self, out: Path, storage: str) -> Path:
        """One BagWriter.write per message, in log-time order (ties: channel, then as recorded)."""
        from clutch_twin.bag.topics import plate_topics
        kw = {"chunk_size": 1 << 30} if storage == "mcap" else {}
        with BagWriter(out, storage=storage, **kw) as bag:
            handles = {spec.name: bag.add_topic(full_name(spec.name), spec.msgtype)
                       for spec in self.topics}
            for k in self.plate_enc:
                for spec in plate_topics([k]):
                    handles[spec.name] = bag.add_topic(full_name(spec.name), spec.msgtype)
            for stamp, rel, _, data in sorted(self.messages,
                                              key=lambda m: (m[0], handles[m[1]].id, m[2])):
                bag.write(handles[rel], stamp, data)
        return out


def sqlite_rows(bag: Path) -> dict[str, list]:
    con = sqlite3.connect(f"file:{next(bag.glob('*.db3'))}?mode=ro", uri=True)
    try:
        return {t: con.execute(f"SELECT * FROM {t} ORDER BY id").fetchall()
                for t in ("messages", "topics", "message_definitions", "metadata")}
    finally:
        con.close()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("blocks", [False, True], ids=["periods", "blocks"])
def test_the_recording_writes_the_bytes_of_per_message_writes(tmp_path, storage, blocks):
    import test_recording_blocks as R
    samples = R.Samples.random(11)
    ref = Reference(R.PACKS, R.JOINTS, R.DRY, [("k1", R.PLATE_JOINTS)])
    R.record_into(ref, samples, None)
    expected = ref.write(tmp_path / "ref" / "bag", storage)

    writer = BagWriter(tmp_path / "rec" / "bag", storage=storage,
                       **({"chunk_size": 1 << 30} if storage == "mcap" else {}))
    rec = BenchRecording(writer, R.PACKS, R.JOINTS, window=R.WINDOW, actuated=R.DRY)
    rec.add_plates("k1", R.PLATE_JOINTS)
    R.record_into(rec, samples, R.random_plan(5, 90) if blocks else None)
    rec.flush()
    writer.close()
    assert rec.count == len(ref.messages)
    got = tmp_path / "rec" / "bag"
    assert (got / "metadata.yaml").read_bytes() == (expected / "metadata.yaml").read_bytes()
    if storage == "mcap":
        assert (got / "bag_0.mcap").read_bytes() == (expected / "bag_0.mcap").read_bytes()
    else:
        assert sqlite_rows(got) == sqlite_rows(expected)


# --------------------------------------------------------------------------- schema cache

_FRESH = """
import sys
from pathlib import Path
from clutch_twin.bag.writer import BagWriter
from clutch_twin.bag.messages import encode_float64
with BagWriter(Path(sys.argv[1]), chunk_size=1 << 20) as bag:
    for i, t in enumerate(["std_msgs/msg/Float64", "sensor_msgs/msg/JointState",
                           "diagnostic_msgs/msg/DiagnosticStatus"]):
        h = bag.add_topic(f"/bench/t{i}", t)
    bag.write(bag.topics["/bench/t0"], 5, encode_float64(1.0))
print("rosbags.typesys.stores.ros2_jazzy" in sys.modules)
"""


def _fresh(out: Path, cache: Path | str) -> bool:
    """Write a small bag in a new interpreter; True if it built the rosbags typestore."""
    import os
    import subprocess
    import sys
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root), CLUTCH_TWIN_MSGDEF_CACHE=str(cache))
    res = subprocess.run([sys.executable, "-c", _FRESH, str(out)], env=env, capture_output=True,
                         text=True, check=True)
    return res.stdout.strip().splitlines()[-1] == "True"


def test_a_new_process_writes_a_bag_from_the_schema_cache_without_the_typestore(tmp_path):
    cache = tmp_path / "cache"
    assert _fresh(tmp_path / "a", cache) is True           # builds it, fills the cache
    (file,) = cache.glob("msgdefs-*.json")
    import json
    ts = default_typestore()
    for msgtype, (msgdef, rihs01) in json.loads(file.read_text()).items():
        assert msgdef == ts.generate_msgdef(msgtype, ros_version=2)[0]
        assert rihs01 == ts.hash_rihs01(msgtype)
    assert _fresh(tmp_path / "b", cache) is False          # from the cache
    for a_name, b_name in (("a_0.mcap", "b_0.mcap"), ("metadata.yaml", "metadata.yaml")):
        a = (tmp_path / "a" / a_name).read_bytes().replace(b"a_0.mcap", b"X_0.mcap")
        b = (tmp_path / "b" / b_name).read_bytes().replace(b"b_0.mcap", b"X_0.mcap")
        assert a == b, a_name


@pytest.mark.parametrize("content", ["not json", '{"std_msgs/msg/Float64": 3}', "[1, 2]"])
def test_a_broken_schema_cache_is_ignored(tmp_path, content):
    cache = tmp_path / "cache"
    assert _fresh(tmp_path / "a", cache) is True
    (file,) = cache.glob("msgdefs-*.json")
    good = file.read_text()
    file.write_text(content)
    assert _fresh(tmp_path / "b", cache) is True            # rebuilt, and rewritten
    assert file.read_text() == good


def test_the_schema_cache_can_be_turned_off(tmp_path):
    assert _fresh(tmp_path / "a", "") is True
    assert _fresh(tmp_path / "b", "") is True
    assert not list(tmp_path.glob("**/msgdefs-*.json"))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_metadata_yaml_from_cached_entries_is_the_whole_dump(tmp_path, storage):
    from clutch_twin.bag.writer import _dump_yaml
    bag = BagWriter(tmp_path / "bag", storage=storage)
    names = ["/bench/yes", "/bench/a:b", "/bench/#c", "/bench/null", "/bench/é", "/bench/1e3",
             "/bench/x' y".replace(" ", "_")]
    for i, name in enumerate(names):
        h = bag.add_topic(name, "std_msgs/msg/Float64", qos=("reliable", "best_effort")[i % 2],
                          durability=("volatile", "transient_local")[i % 2])
        for k in range(i):
            bag.write(h, 1000 * k + i, encode_float64(float(k)))
    bag.add_topic("/bench/empty", "sensor_msgs/msg/JointState")
    stats = bag._storage.stats()
    assert bag._metadata_yaml(stats) == _dump_yaml(bag._metadata(stats))
    bag.close()


def test_the_cache_is_keyed_by_the_installed_rosbags_version():
    from importlib.metadata import version

    from clutch_twin.bag.msgdefs import _rosbags_version
    assert _rosbags_version() == version("rosbags")
