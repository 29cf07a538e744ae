"""The sqlite3 layout of a rosbag2 bag (schema version 4), read and written here only.

Writing (:class:`Sqlite3Storage`): rosbag2's tables, messages inserted in
batches, one open transaction committed on flush.  Spans
(:func:`message_spans`): per topic count and first/last log time by SQL.
Messages are read by rosbags.
"""
from __future__ import annotations

import operator
import sqlite3
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from clutch_twin.bag.errors import BagError
from clutch_twin.bag.storage import (METADATA_VERSION, ROS_DISTRO, Span, Stats, add_span,
                                     merged_order)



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


class Sqlite3Storage:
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

    def write_merged(self, blocks: Sequence[tuple[int, np.ndarray, np.ndarray]],
                     events: Sequence[tuple[int, int, bytes]]) -> None:
        """Insert blocks ``(cid, stamps, payloads)`` and single messages ``(cid, stamp, data)``
        in log-time order (ties: channel id, then the order given), so row order is log-time
        order as in the mcap storage."""
        rows: list[tuple[int, int, bytes]] = []
        for cid, stamps, payloads in blocks:
            size = payloads.shape[1]
            flat = payloads.tobytes()
            rows.extend((cid, t, flat[i * size:(i + 1) * size])
                        for i, t in enumerate(stamps.tolist()))
        for cid, stamp, data in events:
            self.write_check(stamp, data)
            rows.append((cid, stamp, data))
        if not rows:
            return
        order = merged_order(np.array([r[1] for r in rows], dtype=np.uint64),
                             np.array([r[0] for r in rows], dtype=np.uint64))
        self._insert()
        self._conn.executemany("INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)",
                               [rows[i] for i in order.tolist()])

    def write_check(self, stamp_ns: object, data: object) -> None:
        """Raise :class:`BagError` unless ``stamp_ns`` is an int in 0..2**63-1 and ``data`` bytes."""
        if type(stamp_ns) is not int or not 0 <= stamp_ns < 1 << 63 \
                or not isinstance(data, _BLOB_TYPES):
            raise BagError(f"{self.path}: cannot write a message at stamp_ns={stamp_ns!r} with "
                           f"data of type {type(data).__name__} (need an int in 0..2**63-1 ns "
                           "and bytes)")

    def _insert(self) -> None:
        if self._rows:
            self._conn.executemany(
                "INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)", self._rows)
            self._rows.clear()

    def flush(self) -> None:
        self._insert()
        self._conn.execute("COMMIT")
        self._conn.execute("BEGIN")

    def stats(self) -> Stats:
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
        return Stats(counts, max(start, 0), max(end, 0))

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


# --------------------------------------------------------------------------- spans and version

def message_spans(file: Path, spans: dict[str, Span]) -> bool:
    """Add the spans of every topic of ``file`` (always possible: True)."""
    con = sqlite3.connect(f"file:{file}?mode=ro", uri=True)
    try:
        names = dict(con.execute("SELECT id, name FROM topics"))
        for tid, count, first, last in con.execute(
                "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages "
                "GROUP BY topic_id"):
            add_span(spans, names[tid], count, first, last)
    finally:
        con.close()
    return True


def embedded_version(file: Path) -> tuple[int | None, str | None]:
    """Metadata version and distro from the file's ``metadata`` table."""
    con = sqlite3.connect(f"file:{file}?mode=ro", uri=True)
    try:
        row = con.execute("SELECT metadata_version, metadata FROM metadata "
                          "ORDER BY id DESC LIMIT 1").fetchone()
    finally:
        con.close()
    if row is None:
        return None, None
    meta = yaml.safe_load(row[1]) or {}
    return int(row[0]), meta.get("ros_distro")
