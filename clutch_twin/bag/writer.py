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
storages are written directly by their layout modules,
:mod:`clutch_twin.bag.storage.mcap_writing` and :mod:`~clutch_twin.bag.storage.sqlite3_layout` (mcap: chunked, per-chunk message indexes,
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

import os
import secrets
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Sequence

import numpy as np
import yaml

from clutch_twin.bag.errors import BagError, BagExistsError
from clutch_twin.bag.msgdefs import default_schema, schema_of, default_typestore  # noqa: F401
from clutch_twin.bag.storage import METADATA_VERSION, ROS_DISTRO
from clutch_twin.bag.storage.mcap_layout import LIBRARY, MCAP_COMPRESSIONS  # noqa: F401

STORAGES: tuple[str, ...] = ("mcap", "sqlite3")
QOS_RELIABILITIES: tuple[str, ...] = ("reliable", "best_effort")
QOS_DEPTH = 10

_INFINITE = {"sec": 9223372036, "nsec": 854775807}
"""RMW_DURATION_INFINITE as ``ros2 bag record`` writes it (Jazzy)."""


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


_QOS_YAML: dict[str, str] = {}


def _qos_yaml(profile: dict[str, Any]) -> str:
    """``offered_qos_profiles`` text of one profile (cached: a bag's topics share a few)."""
    key = repr(profile)
    text = _QOS_YAML.get(key)
    if text is None:
        text = _QOS_YAML[key] = _dump_yaml([profile]).strip()
    return text


_TOPIC_YAML: dict[tuple[str, str, str, str], str] = {}


def _topic_entries_yaml(topics: Sequence[tuple[str, str, dict[str, Any], str]]) -> list[str]:
    """The ``topics_with_message_count`` items of ``topics`` (name, type, QoS profile, RIHS01)
    dumped, each up to the text of its count.  Cached: the same topics recur in every bag
    of a process; the ones not cached yet are dumped in one call and split at the items."""
    keys = [(name, msgtype, repr(profile), rihs01) for name, msgtype, profile, rihs01 in topics]
    missing = [i for i, key in enumerate(keys) if key not in _TOPIC_YAML]
    if missing:
        entries = [{"topic_metadata": {"name": name, "type": msgtype, "serialization_format": "cdr",
                                       "offered_qos_profiles": [profile],
                                       "type_description_hash": rihs01},
                    "message_count": 0} for name, msgtype, profile, rihs01 in
                   (topics[i] for i in missing)]
        items: list[list[str]] = []
        for line in _dump_yaml(entries).splitlines(keepends=True):
            if line.startswith("- "):
                items.append([])
            items[-1].append(line)
        tail = "  message_count: 0\n"
        if len(items) != len(missing) or any(not item[-1] == tail for item in items):
            raise AssertionError("unexpected YAML of the topic entries")
        if len(_TOPIC_YAML) > 4096:
            _TOPIC_YAML.clear()
        for i, item in zip(missing, items):
            _TOPIC_YAML[keys[i]] = "".join(item)[:-len("0\n")]
    return [_TOPIC_YAML[key] for key in keys]


def _wrapped(key: str, body: str) -> str:
    """``{key: value}`` dumped, from ``body`` = the dump of ``value`` (a mapping): block
    style indents the mapping by two spaces (and sequences in it stay indentless), so this
    is the same text :func:`_dump_yaml` gives, at half the cost (test_bag_writer checks it)."""
    if body.startswith(("{", "[")):           # an empty mapping: flow style, one line
        return f"{key}: {body}"
    return f"{key}:\n" + "".join(f"  {line}\n" if line else "\n" for line in body.splitlines())


@dataclass(frozen=True, slots=True)
class TopicHandle:
    """A topic added to a :class:`BagWriter`; pass it to :meth:`BagWriter.write`."""

    id: int
    topic: str
    msgtype: str
    owner: object = field(compare=False, repr=False)


from clutch_twin.bag.storage import Stats as _Stats
from clutch_twin.bag.storage import Storage as _Storage
from clutch_twin.bag.storage.mcap_writing import McapStorage as _McapStorage
from clutch_twin.bag.storage.sqlite3_layout import Sqlite3Storage as _Sqlite3Storage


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
    ``"lz4"`` or ``"zstd"``; ``typestore`` defaults to rosbags' Jazzy store;
    ``chunk_size`` (mcap only) is the uncompressed chunk size [bytes] at which a
    chunk is closed.

    Use it as a context manager::

        with BagWriter(out) as bag:
            h = bag.add_topic("/bench/sensors/pressure/k1", "sensor_msgs/msg/FluidPressure")
            bag.write(h, stamp_ns, encode_fluid_pressure(stamp_ns, 2.0e5))
    """

    def __init__(self, out: Path | str, storage: str = "mcap", force: bool = False, *,
                 compression: str = "none", typestore: Any = None,
                 chunk_size: int = 1 << 20) -> None:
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
        self._typestore = typestore       # None: the default (Jazzy) store, through its cache
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial_path = _make_partial_dir(self.path)
        self._file_name = f"{self.path.name}_0{'.mcap' if storage == 'mcap' else '.db3'}"
        file_path = self.partial_path / self._file_name
        try:
            self._storage: _Storage = (_McapStorage(file_path, compression, chunk_size)
                                       if storage == "mcap"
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
            schema = (schema_of(self._typestore, msgtype) if self._typestore is not None
                      else default_schema(msgtype))
            if schema is None:
                raise BagError(f"{self.path}: message type {msgtype!r} of topic {name!r} is "
                               "unknown to the typestore")
            msgdef, rihs01 = schema
            sid = len(self._schemas) + 1
            self._storage.add_schema(sid, msgtype, msgdef, rihs01)
            self._schemas[msgtype] = sid
            self._rihs[msgtype] = rihs01
        handle = TopicHandle(len(self._topics) + 1, name, msgtype, self)
        self._storage.add_channel(handle.id, self._schemas[msgtype], name, msgtype,
                                  _qos_yaml(profile), self._rihs[msgtype])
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

    def write_merged(self, blocks: Sequence[tuple[TopicHandle, np.ndarray, np.ndarray]],
                     messages: Sequence[tuple[TopicHandle, int, bytes]] = ()) -> None:
        """Write blocks ``(handle, stamps_ns, payloads)`` (as :meth:`write_block`) and single
        messages ``(handle, stamp_ns, data)`` (as :meth:`write`) interleaved in log-time order.

        In the file the messages then follow each other by log time; at equal log time by
        topic in the order the topics were added (channel id), then in the order given.
        Each message's bytes are those :meth:`write_block` / :meth:`write` write.
        """
        if self._closed:
            raise BagError(f"{self.path}: the bag is closed")
        raw_blocks = []
        for handle, stamps_ns, payloads in blocks:
            if handle.owner is not self:
                raise BagError(f"{self.path}: topic handle {handle!r} belongs to another bag")
            stamps = np.asarray(stamps_ns, dtype=np.int64)
            if payloads.dtype != np.uint8 or payloads.ndim != 2 \
                    or payloads.shape[0] != stamps.shape[0]:
                raise BagError(f"{self.path}: write_merged needs (N, size) uint8 payloads for N "
                               "stamps")
            if stamps.size and stamps.min() < 0:
                raise BagError(f"{self.path}: negative stamp in write_merged")
            raw_blocks.append((handle.id, stamps.astype(np.uint64), payloads))
        raw_messages = []
        for handle, stamp_ns, data in messages:
            if handle.owner is not self:
                raise BagError(f"{self.path}: topic handle {handle!r} belongs to another bag")
            raw_messages.append((handle.id, stamp_ns, data))
        self._storage.write_merged(raw_blocks, raw_messages)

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
            body = self._metadata_yaml(stats)
            self._storage.close(body.strip())
            self._closed = True
            self._write = self._closed_write
            meta = self.partial_path / "metadata.yaml"
            with meta.open("w", encoding="utf-8") as f:
                f.write(_wrapped("rosbag2_bagfile_information", body))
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

    def _metadata_yaml(self, stats: _Stats) -> str:
        """``_dump_yaml(self._metadata(stats))``, from cached pieces: a block mapping is dumped
        key by key, and an (indentless) block sequence item by item, the same text
        (test_bag_writer and test_bag_fast_path compare it with the whole dump)."""
        info = self._metadata(stats)
        keys = list(info)
        i = keys.index("topics_with_message_count")
        head = _dump_yaml({k: info[k] for k in keys[:i]})
        tail = _dump_yaml({k: info[k] for k in keys[i + 1:]})
        counts = stats.counts
        handles = list(self._topics.values())
        if not handles:
            return _dump_yaml(info)
        texts = _topic_entries_yaml([(h.topic, h.msgtype, self._qos[h.topic], self._rihs[h.msgtype])
                                     for h in handles])
        items = [f"{text}{counts.get(h.id, 0)}\n" for text, h in zip(texts, handles)]
        return "".join([head, "topics_with_message_count:\n", *items, tail])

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
