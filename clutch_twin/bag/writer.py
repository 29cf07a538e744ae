"""Writing rosbag2 bags (mcap or sqlite3, metadata version 9) without ROS.

:class:`BagWriter` takes already serialized CDR messages (see
:mod:`clutch_twin.bag.messages`) and writes the layout ``ros2 bag record``
(Jazzy) writes, for ``ros2 bag`` and Foxglove: message definitions and RIHS01
type hashes from the rosbags Jazzy typestore, each topic's offered QoS
recorded as ``ros2 bag record`` records it.  The tests check the result with
rosbags and the ``mcap`` library; no rosbag2 install was at hand to check
``ros2 bag`` itself.

rosbags 0.11.9 can write both storages, but its per-message path costs about
3 µs; the bench writes ~10⁶ messages a minute of simulated time, so the two
storages are written here directly (mcap: chunked, per-chunk message indexes,
summary with statistics and chunk indexes, a ``rosbag2`` metadata record, as
rosbag2's mcap plugin writes; sqlite3: rosbag2's schema version 4 tables,
messages inserted in batches).  The round-trip tests read the results back
with rosbags and with the mcap library.

Safety:

* the bag is written into a temporary directory beside ``out``
  (``out.parent/.<name>.partial-XXXXXXXX``) and renamed to ``out`` only by a
  clean :meth:`BagWriter.close`;
* an exception inside ``with BagWriter(...)`` removes the partial bag and
  propagates;
* an existing ``out`` raises :class:`BagExistsError` before anything is
  written, unless ``force``; with ``force`` the old bag is replaced only once
  the new one is complete, and only if it is a rosbag2 bag directory (or an
  empty directory), never an arbitrary file or directory.

Crash behaviour (:meth:`BagWriter.flush`): see its docstring.
"""
from __future__ import annotations

import functools
import operator
import os
import secrets
import shutil
import sqlite3
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Callable, Protocol, Sequence

import numpy as np
import yaml

STORAGES: tuple[str, ...] = ("mcap", "sqlite3")
MCAP_COMPRESSIONS: tuple[str, ...] = ("none", "lz4", "zstd")
QOS_RELIABILITIES: tuple[str, ...] = ("reliable", "best_effort")
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
QOS_DEPTH = 10
LIBRARY = "clutch_twin.bag.writer"

_INFINITE = {"sec": 9223372036, "nsec": 854775807}
"""RMW_DURATION_INFINITE as ``ros2 bag record`` writes it (Jazzy)."""


class BagError(Exception):
    """A bag cannot be written (or read): the message names the path and the reason."""


class BagExistsError(BagError):
    """The output bag exists already and ``force`` was not given."""


@functools.lru_cache(maxsize=1)
def default_typestore() -> Any:
    """The rosbags ROS 2 Jazzy typestore (built once)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def qos_profile(reliability: str = "reliable", depth: int = QOS_DEPTH,
                durability: str = "volatile") -> dict[str, Any]:
    """An offered QoS profile as ``ros2 bag record`` (metadata v9) records it."""
    if reliability not in QOS_RELIABILITIES:
        raise BagError(f"qos {reliability!r} is not one of {', '.join(QOS_RELIABILITIES)}")
    if durability not in ("volatile", "transient_local"):
        raise BagError(f"durability {durability!r} is not one of volatile, transient_local")
    return {
        "history": "keep_last",
        "depth": depth,
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(_INFINITE),
        "lifespan": dict(_INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(_INFINITE),
        "avoid_ros_namespace_conventions": False,
    }


_YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def _dump_yaml(obj: Any) -> str:
    return yaml.dump(obj, Dumper=_YAML_DUMPER, default_flow_style=False, sort_keys=False,
                     width=1 << 16)


@dataclass(frozen=True, slots=True)
class TopicHandle:
    """A topic added to a :class:`BagWriter`; pass it to :meth:`BagWriter.write`."""

    id: int
    topic: str
    msgtype: str
    owner: object = field(compare=False, repr=False)


@dataclass
class _Stats:
    counts: dict[int, int]
    start_ns: int
    end_ns: int


class _Storage(Protocol):
    path: Path

    def add_schema(self, sid: int, msgtype: str, msgdef: str, rihs01: str) -> None: ...
    def add_channel(self, cid: int, sid: int, topic: str, msgtype: str, qos_yaml: str,
                    rihs01: str) -> None: ...
    def write(self, cid: int, stamp_ns: int, data: bytes) -> None: ...
    def write_block(self, cid: int, stamps: np.ndarray, payloads: np.ndarray) -> None: ...
    def flush(self) -> None: ...
    def stats(self) -> _Stats: ...
    def close(self, metadata_yaml: str) -> None: ...
    def abort(self) -> None: ...


# --------------------------------------------------------------------------- mcap

_MAGIC = b"\x89MCAP0\r\n"
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<BQHIQQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")


def _mstr(text: str) -> bytes:
    raw = text.encode("utf-8")
    return _U32.pack(len(raw)) + raw


def _mmap(entries: dict[str, str]) -> bytes:
    body = b"".join(_mstr(k) + _mstr(v) for k, v in entries.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _REC.pack(opcode, len(body)) + body


def _compressor(name: str) -> Callable[[bytes], bytes] | None:
    if name == "none":
        return None
    if name == "lz4":
        import lz4.frame

        return lz4.frame.compress
    if name == "zstd":
        try:
            from compression import zstd  # type: ignore[import-not-found]
        except ImportError:
            from backports import zstd  # type: ignore[import-not-found,no-redef]
        return zstd.compress
    raise BagError(f"mcap compression {name!r} is not one of {', '.join(MCAP_COMPRESSIONS)}")


class _McapStorage:
    """Chunked mcap file, ros2 profile.

    Schema and Channel records go straight into the data section when added,
    messages into an in-memory chunk of about ``chunk_size`` bytes that is
    written, with one Message Index record per channel, when full or on
    :meth:`flush`.
    """

    suffix = ".mcap"

    def __init__(self, path: Path, compression: str = "none", chunk_size: int = 1 << 20) -> None:
        self.path = path
        self._compress = _compressor(compression)
        self._compression = "" if compression == "none" else compression
        self._chunk_size = chunk_size
        self._file = path.open("xb")
        self._file.write(_MAGIC + _record(0x01, _mstr("ros2") + _mstr(LIBRARY)))
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._start = -1
        self._end = -1
        self._buf = bytearray()
        self._idx_t: list[list[int]] = [[]]
        self._idx_o: list[list[int]] = [[]]

    def add_schema(self, sid: int, msgtype: str, msgdef: str, rihs01: str) -> None:
        rec = _record(0x03, _U16.pack(sid) + _mstr(msgtype) + _mstr("ros2msg") + _mstr(msgdef))
        self._file.write(rec)
        self._schemas.append(rec)

    def add_channel(self, cid: int, sid: int, topic: str, msgtype: str, qos_yaml: str,
                    rihs01: str) -> None:
        meta = {"offered_qos_profiles": qos_yaml, "topic_type_hash": rihs01}
        rec = _record(0x04, _U16.pack(cid) + _U16.pack(sid) + _mstr(topic) + _mstr("cdr")
                      + _mmap(meta))
        self._file.write(rec)
        self._channels.append(rec)
        assert cid == len(self._idx_t), "channel ids are consecutive from 1"
        self._idx_t.append([])
        self._idx_o.append([])
        self._counts[cid] = 0

    def write(self, cid: int, stamp_ns: int, data: bytes) -> None:
        buf = self._buf
        off = len(buf)
        try:
            buf += _MSG.pack(0x05, 22 + len(data), cid, 0, stamp_ns, stamp_ns)
            buf += data
        except (struct.error, TypeError) as exc:
            del buf[off:]
            raise BagError(f"{self.path}: cannot write a message at stamp_ns={stamp_ns!r} with "
                           f"data of type {type(data).__name__} (need an int in 0..2**64-1 ns "
                           f"and bytes): {exc}") from None
        self._idx_t[cid].append(stamp_ns)
        self._idx_o[cid].append(off)
        if len(buf) >= self._chunk_size:
            self._close_chunk()

    def write_block(self, cid: int, stamps: np.ndarray, payloads: np.ndarray) -> None:
        """Append ``len(stamps)`` messages of fixed size at once (rows of ``payloads``)."""
        n, size = payloads.shape
        rec = np.empty((n, 31 + size), dtype=np.uint8)
        rec[:, 0] = 0x05
        rec[:, 1:9] = np.frombuffer(struct.pack("<Q", 22 + size), dtype=np.uint8)
        rec[:, 9:11] = np.frombuffer(_U16.pack(cid), dtype=np.uint8)
        rec[:, 11:15] = 0
        st = np.ascontiguousarray(stamps, dtype="<u8").view(np.uint8).reshape(n, 8)
        rec[:, 15:23] = st
        rec[:, 23:31] = st
        rec[:, 31:] = payloads
        buf = self._buf
        off = len(buf)
        buf += rec.tobytes()
        self._idx_t[cid].extend(stamps.tolist())
        self._idx_o[cid].extend(range(off, off + n * (31 + size), 31 + size))
        if len(buf) >= self._chunk_size:
            self._close_chunk()

    def _close_chunk(self) -> None:
        buf = self._buf
        if not buf:
            return
        start = min(min(t) for t in self._idx_t if t)
        end = max(max(t) for t in self._idx_t if t)
        records = bytes(buf)
        payload = self._compress(records) if self._compress else records
        head = (struct.pack("<QQQI", start, end, len(records), zlib.crc32(records))
                + _mstr(self._compression) + _U64.pack(len(payload)))
        f = self._file
        chunk_start = f.tell()
        f.write(_REC.pack(0x06, len(head) + len(payload)))
        f.write(head)
        f.write(payload)
        chunk_length = f.tell() - chunk_start
        offsets = []
        index_start = f.tell()
        for cid, times in enumerate(self._idx_t):
            if not times:
                continue
            t = np.array(times, dtype=np.uint64)
            o = np.array(self._idx_o[cid], dtype=np.uint64)
            if len(t) > 1 and bool(np.any(t[1:] < t[:-1])):
                order = np.argsort(t, kind="stable")
                t, o = t[order], o[order]
            pairs = np.empty((len(t), 2), dtype="<u8")
            pairs[:, 0] = t
            pairs[:, 1] = o
            offsets.append((cid, f.tell()))
            body = pairs.tobytes()
            f.write(_record(0x07, _U16.pack(cid) + _U32.pack(len(body)) + body))
            self._counts[cid] += len(times)
            times.clear()
            self._idx_o[cid].clear()
        index_length = f.tell() - index_start
        offsets_map = b"".join(struct.pack("<HQ", cid, off) for cid, off in offsets)
        self._chunk_indexes.append(_record(
            0x08, struct.pack("<QQQQ", start, end, chunk_start, chunk_length)
            + _U32.pack(len(offsets_map)) + offsets_map + _U64.pack(index_length)
            + _mstr(self._compression) + struct.pack("<QQ", len(payload), len(records))))
        self._start = start if self._start < 0 else min(self._start, start)
        self._end = max(self._end, end)
        buf.clear()

    def flush(self) -> None:
        self._close_chunk()
        self._file.flush()
        os.fsync(self._file.fileno())

    def stats(self) -> _Stats:
        self._close_chunk()
        return _Stats(dict(self._counts), max(self._start, 0), max(self._end, 0))

    def close(self, metadata_yaml: str) -> None:
        self._close_chunk()
        f = self._file
        meta_start = f.tell()
        f.write(_record(0x0C, _mstr("rosbag2") + _mmap({"serialized_metadata": metadata_yaml,
                                                         "ROS_DISTRO": ROS_DISTRO})))
        meta_length = f.tell() - meta_start
        f.write(_record(0x0F, _U32.pack(0)))
        summary_start = f.tell()
        summary = bytearray()
        groups: list[tuple[int, int, int]] = []

        def group(opcode: int, records: list[bytes]) -> None:
            if records:
                groups.append((opcode, summary_start + len(summary), sum(map(len, records))))
                summary.extend(b"".join(records))

        stats = self.stats()
        counts = b"".join(struct.pack("<HQ", cid, n) for cid, n in sorted(stats.counts.items()))
        statistics = _record(0x0B, struct.pack(
            "<QHIIIIQQ", sum(stats.counts.values()), len(self._schemas), len(self._channels),
            0, 1, len(self._chunk_indexes), stats.start_ns, stats.end_ns)
            + _U32.pack(len(counts)) + counts)
        group(0x03, self._schemas)
        group(0x04, self._channels)
        group(0x0B, [statistics])
        group(0x08, self._chunk_indexes)
        group(0x0D, [_record(0x0D, struct.pack("<QQ", meta_start, meta_length)
                             + _mstr("rosbag2"))])
        summary_offset_start = summary_start + len(summary)
        for opcode, start, length in groups:
            summary.extend(_record(0x0E, struct.pack("<BQQ", opcode, start, length)))
        summary.extend(_REC.pack(0x02, 20) + struct.pack("<QQ", summary_start,
                                                         summary_offset_start))
        crc = zlib.crc32(summary)
        f.write(summary)
        f.write(_U32.pack(crc) + _MAGIC)
        f.flush()
        os.fsync(f.fileno())
        f.close()

    def abort(self) -> None:
        self._file.close()


# --------------------------------------------------------------------------- sqlite3

_SQLITE_SCHEMA = """
CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL,
                      metadata TEXT NOT NULL);
CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                    serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL,
                    type_description_hash TEXT NOT NULL);
CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL,
                                 encoding TEXT NOT NULL,
                                 encoded_message_definition TEXT NOT NULL,
                                 type_description_hash TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
                      timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);
"""
_BLOB_TYPES = (bytes, bytearray, memoryview)


class _Sqlite3Storage:
    """rosbag2 sqlite3 storage (schema version 4), inserts batched."""

    suffix = ".db3"
    batch = 20000

    def __init__(self, path: Path) -> None:
        self.path = path
        if path.exists():
            raise BagError(f"{path}: exists already")
        self._conn = sqlite3.connect(str(path), isolation_level=None)
        self._conn.executescript(_SQLITE_SCHEMA)
        self._conn.execute("INSERT INTO schema(schema_version, ros_distro) VALUES (4, ?)",
                           (ROS_DISTRO,))
        self._conn.execute("BEGIN")
        self._rows: list[tuple[int, int, bytes]] = []

    def add_schema(self, sid: int, msgtype: str, msgdef: str, rihs01: str) -> None:
        self._conn.execute(
            "INSERT INTO message_definitions(id, topic_type, encoding, "
            "encoded_message_definition, type_description_hash) VALUES (?, ?, ?, ?, ?)",
            (sid, msgtype, "ros2msg", msgdef, rihs01))

    def add_channel(self, cid: int, sid: int, topic: str, msgtype: str, qos_yaml: str,
                    rihs01: str) -> None:
        self._conn.execute("INSERT INTO topics VALUES (?, ?, ?, ?, ?, ?)",
                           (cid, topic, msgtype, "cdr", qos_yaml, rihs01))

    def write(self, cid: int, stamp_ns: int, data: bytes) -> None:
        if type(stamp_ns) is not int:
            try:
                stamp_ns = operator.index(stamp_ns)
            except TypeError:
                pass
        if type(stamp_ns) is not int or not 0 <= stamp_ns < 1 << 63 \
                or not isinstance(data, _BLOB_TYPES):
            raise BagError(f"{self.path}: cannot write a message at stamp_ns={stamp_ns!r} with "
                           f"data of type {type(data).__name__} (need an int in 0..2**63-1 ns "
                           "and bytes)")
        rows = self._rows
        rows.append((cid, stamp_ns, data))
        if len(rows) >= self.batch:
            self._insert()

    def write_block(self, cid: int, stamps: np.ndarray, payloads: np.ndarray) -> None:
        """Insert ``len(stamps)`` messages of fixed size (rows of ``payloads``)."""
        self._insert()
        size = payloads.shape[1]
        flat = payloads.tobytes()
        self._conn.executemany(
            "INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)",
            [(cid, t, flat[i * size:(i + 1) * size]) for i, t in enumerate(stamps.tolist())])

    def _insert(self) -> None:
        if self._rows:
            self._conn.executemany(
                "INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)", self._rows)
            self._rows.clear()

    def flush(self) -> None:
        self._insert()
        self._conn.execute("COMMIT")
        self._conn.execute("BEGIN")

    def stats(self) -> _Stats:
        self._insert()
        counts: dict[int, int] = {
            cid: 0 for (cid,) in self._conn.execute("SELECT id FROM topics")}
        start, end = -1, -1
        for cid, n, lo, hi in self._conn.execute(
                "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) "
                "FROM messages GROUP BY topic_id"):
            counts[cid] = n
            start = lo if start < 0 else min(start, lo)
            end = max(end, hi)
        return _Stats(counts, max(start, 0), max(end, 0))

    def close(self, metadata_yaml: str) -> None:
        self._insert()
        self._conn.execute("INSERT INTO metadata(metadata_version, metadata) VALUES (?, ?)",
                           (METADATA_VERSION, metadata_yaml))
        self._conn.execute("COMMIT")
        self._conn.close()

    def abort(self) -> None:
        try:
            self._conn.rollback()
        finally:
            self._conn.close()


# --------------------------------------------------------------------------- BagWriter

def _make_partial_dir(out: Path) -> Path:
    """A new ``out.parent/.<name>.partial-XXXXXXXX`` directory (mode from the umask)."""
    for _ in range(100):
        candidate = out.with_name(f".{out.name}.partial-{secrets.token_hex(4)}")
        try:
            candidate.mkdir()
        except FileExistsError:
            continue
        return candidate
    raise BagError(f"{out}: cannot create a partial directory beside it")


def _is_replaceable(path: Path) -> bool:
    """True for an empty directory or a rosbag2 bag directory (no subdirectories)."""
    if path.is_symlink() or not path.is_dir():
        return False
    entries = list(path.iterdir())
    if not entries:
        return True
    if any(e.is_dir() for e in entries):
        return False
    return any(e.name == "metadata.yaml" or e.suffix in (".mcap", ".db3") for e in entries)


class BagWriter:
    """Write a rosbag2 bag (metadata version 9) from serialized CDR messages.

    ``out`` is the bag directory to create, ``storage`` ``"mcap"`` (default) or
    ``"sqlite3"``; ``force`` replaces an existing bag at ``out`` once the new
    one is complete.  ``compression`` (mcap only) compresses chunks with
    ``"lz4"`` or ``"zstd"``; ``typestore`` defaults to rosbags' Jazzy store.

    Use it as a context manager::

        with BagWriter(out) as bag:
            h = bag.add_topic("/bench/sensors/pressure/k1", "sensor_msgs/msg/FluidPressure")
            bag.write(h, stamp_ns, encode_fluid_pressure(stamp_ns, 2.0e5))
    """

    def __init__(self, out: Path | str, storage: str = "mcap", force: bool = False, *,
                 compression: str = "none", typestore: Any = None) -> None:
        self._closed = True
        if storage not in STORAGES:
            raise BagError(f"storage {storage!r} is not one of {', '.join(STORAGES)}")
        if compression not in MCAP_COMPRESSIONS:
            raise BagError(f"compression {compression!r} is not one of "
                           f"{', '.join(MCAP_COMPRESSIONS)}")
        if compression != "none" and storage != "mcap":
            raise BagError(f"compression {compression!r} needs storage 'mcap', not {storage!r}")
        self.path = Path(out)
        if self.path.name in ("", ".", ".."):
            raise BagError(f"{out}: not a usable bag directory name")
        self.force = force
        self._check_target()
        self.storage = storage
        self._typestore = typestore if typestore is not None else default_typestore()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial_path = _make_partial_dir(self.path)
        self._file_name = f"{self.path.name}_0{'.mcap' if storage == 'mcap' else '.db3'}"
        file_path = self.partial_path / self._file_name
        try:
            self._storage: _Storage = (_McapStorage(file_path, compression) if storage == "mcap"
                                       else _Sqlite3Storage(file_path))
        except BaseException:
            shutil.rmtree(self.partial_path, ignore_errors=True)
            raise
        self.compression = compression
        self._topics: dict[str, TopicHandle] = {}
        self._qos: dict[str, dict[str, Any]] = {}
        self._rihs: dict[str, str] = {}
        self._schemas: dict[str, int] = {}
        self._write = self._storage.write
        self._closed = False

    # -- state -------------------------------------------------------------

    def _check_target(self) -> None:
        out = self.path
        if not (out.exists() or out.is_symlink()):
            return
        if not self.force:
            raise BagExistsError(f"{out}: exists already, not overwriting it "
                                 "(use --force to replace it)")
        if not _is_replaceable(out):
            raise BagError(f"{out}: exists and is not a rosbag2 bag directory (no metadata.yaml "
                           "or .mcap/.db3 file, or it holds subdirectories); refusing to replace "
                           "it even with --force, remove it yourself")

    def _closed_write(self, cid: int, stamp_ns: int, data: bytes) -> None:
        raise BagError(f"{self.path}: bag is closed, cannot write")

    @property
    def closed(self) -> bool:
        """True after :meth:`close` or :meth:`abort`."""
        return self._closed

    @property
    def topics(self) -> dict[str, TopicHandle]:
        """Topics added so far, by absolute name."""
        return dict(self._topics)

    # -- writing -----------------------------------------------------------

    def add_topic(self, name: str, msgtype: str, qos: str = "reliable",
                  durability: str = "volatile") -> TopicHandle:
        """Add topic ``name`` (absolute, e.g. ``/bench/estop``) of type ``msgtype``.

        ``qos`` is the offered reliability recorded in the bag (``"reliable"``
        or ``"best_effort"``), with KEEP_LAST depth 10 and ``durability``
        (``"volatile"`` or ``"transient_local"``), as ros2 bag records a
        bench publisher.
        """
        if self._closed:
            raise BagError(f"{self.path}: bag is closed, cannot add topic {name!r}")
        if not isinstance(name, str) or not name.startswith("/") or name.endswith("/") \
                or "//" in name or any(c.isspace() for c in name):
            raise BagError(f"{self.path}: topic name {name!r} must be absolute, e.g. "
                           "'/bench/estop'")
        if name in self._topics:
            raise BagError(f"{self.path}: topic {name!r} is added twice")
        profile = qos_profile(qos, durability=durability)
        if msgtype not in self._schemas:
            if msgtype not in self._typestore.fielddefs:
                raise BagError(f"{self.path}: message type {msgtype!r} of topic {name!r} is "
                               "unknown to the typestore")
            msgdef, _ = self._typestore.generate_msgdef(msgtype, ros_version=2)
            rihs01 = self._typestore.hash_rihs01(msgtype)
            sid = len(self._schemas) + 1
            self._storage.add_schema(sid, msgtype, msgdef, rihs01)
            self._schemas[msgtype] = sid
            self._rihs[msgtype] = rihs01
        handle = TopicHandle(len(self._topics) + 1, name, msgtype, self)
        self._storage.add_channel(handle.id, self._schemas[msgtype], name, msgtype,
                                  _dump_yaml([profile]).strip(), self._rihs[msgtype])
        self._topics[name] = handle
        self._qos[name] = profile
        return handle

    def write(self, handle: TopicHandle, stamp_ns: int, data: bytes) -> None:
        """Write serialized message ``data`` at ``stamp_ns`` [ns] (log and publish time)."""
        if handle.owner is not self:
            raise BagError(f"{self.path}: topic handle {handle!r} belongs to another bag")
        self._write(handle.id, stamp_ns, data)

    def write_block(self, handle: TopicHandle, stamps_ns: Sequence[int] | np.ndarray,
                    payloads: np.ndarray) -> None:
        """Write many fixed-size serialized messages of one topic at once.

        ``stamps_ns`` [ns] (N,) non-decreasing; ``payloads`` (N, size) uint8, one
        serialized message per row.  Equivalent to N calls of :meth:`write`.
        """
        if handle.owner is not self:
            raise BagError(f"{self.path}: topic handle {handle!r} belongs to another bag")
        if self._closed:
            raise BagError(f"{self.path}: the bag is closed")
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        if payloads.dtype != np.uint8 or payloads.ndim != 2 or payloads.shape[0] != stamps.shape[0]:
            raise BagError(f"{self.path}: write_block needs (N, size) uint8 payloads for N stamps")
        if stamps.size == 0:
            return
        if stamps.min() < 0:
            raise BagError(f"{self.path}: negative stamp in write_block")
        self._storage.write_block(handle.id, stamps.astype(np.uint64), payloads)

    def flush(self) -> None:
        """Put everything written so far on disk (fsync), as far as the format allows.

        mcap: the pending chunk is written with its message indexes.  A crash
        then leaves ``partial_path`` holding an mcap file without summary and
        footer and no metadata.yaml; every flushed message is readable with a
        streaming mcap reader (``mcap.stream_reader.StreamReader``) and
        ``mcap recover`` (mcap CLI) rewrites it as a complete file.
        sqlite3: the open transaction is committed (rosbag2 schema, readable
        with sqlite at once); ``ros2 bag reindex`` recreates metadata.yaml.
        Messages written after the last flush may be lost in a crash.
        """
        if self._closed:
            raise BagError(f"{self.path}: bag is closed, cannot flush")
        self._storage.flush()

    def close(self) -> None:
        """Finish the bag, write metadata.yaml and move it to ``path``."""
        if self._closed:
            return
        try:
            stats = self._storage.stats()
            info = self._metadata(stats)
            self._storage.close(_dump_yaml(info).strip())
            self._closed = True
            self._write = self._closed_write
            meta = self.partial_path / "metadata.yaml"
            with meta.open("w", encoding="utf-8") as f:
                f.write(_dump_yaml({"rosbag2_bagfile_information": info}))
                f.flush()
                os.fsync(f.fileno())
            self._publish()
        except BaseException:
            if not self._closed:
                self.abort()
            raise

    def _publish(self) -> None:
        out = self.path
        old: Path | None = None
        if out.exists() or out.is_symlink():
            if not self.force:
                raise BagExistsError(
                    f"{out}: appeared while writing, not overwriting it (use --force to replace "
                    f"it); the complete new bag is kept at {self.partial_path}")
            if not _is_replaceable(out):
                raise BagError(f"{out}: appeared while writing and is not a rosbag2 bag "
                               f"directory; the complete new bag is kept at {self.partial_path}")
            old = out.with_name(f".{out.name}.old-{secrets.token_hex(4)}")
            os.rename(out, old)
        try:
            os.rename(self.partial_path, out)
        except BaseException:
            if old is not None:
                os.rename(old, out)
            raise
        dir_fd = os.open(out.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def abort(self) -> None:
        """Discard the bag: close the storage and remove the partial directory."""
        if not self._closed:
            self._closed = True
            self._write = self._closed_write
            try:
                self._storage.abort()
            finally:
                shutil.rmtree(self.partial_path, ignore_errors=True)

    def _metadata(self, stats: _Stats) -> dict[str, Any]:
        total = sum(stats.counts.values())
        start = stats.start_ns if total else 0
        duration = stats.end_ns - stats.start_ns if total else 0
        return {
            "version": METADATA_VERSION,
            "storage_identifier": self.storage,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {"topic_metadata": {"name": h.topic, "type": h.msgtype,
                                    "serialization_format": "cdr",
                                    "offered_qos_profiles": [self._qos[h.topic]],
                                    "type_description_hash": self._rihs[h.msgtype]},
                 "message_count": stats.counts.get(h.id, 0)}
                for h in self._topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self._file_name],
            "files": [{"path": self._file_name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration},
                       "message_count": total}],
            "custom_data": {},
            "ros_distro": ROS_DISTRO,
        }

    # -- context manager ---------------------------------------------------

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
