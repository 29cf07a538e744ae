"""The mcap layout of a rosbag2 bag (ros2 profile), read and written here only.

Writing (:class:`McapStorage`): chunked file, per-chunk message indexes, a
summary with statistics and chunk indexes and a ``rosbag2`` metadata record, as
rosbag2's mcap plugin writes.  Reading (:func:`scan_bag`): the data section
scanned record by record (chunked or not, lz4/zstd chunks, CRCs checked), about
three times faster than rosbags' iterator.  Spans (:func:`message_spans`): per
topic count and first/last log time from the chunks' message indexes, without
reading any message.
"""
from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path, PurePath
from typing import Callable, Sequence

import numpy as np
import yaml

from clutch_twin.bag.errors import BagError, BagReadError
from clutch_twin.bag.storage import ROS_DISTRO, Span, Stats, add_span, merged_order

LIBRARY = "clutch_twin.bag.writer"
"""Library string in the mcap header (what wrote the file)."""
MCAP_COMPRESSIONS: tuple[str, ...] = ("none", "lz4", "zstd")

# --------------------------------------------------------------------------- layout

_MAGIC = b"\x89MCAP0\r\n"
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<BQHIQQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MCAP_MSG = struct.Struct("<BQHIQ")
_MCAP_CHUNK = struct.Struct("<QQQI")
_MCAP_REC = _REC
_MCAP_MAGIC = _MAGIC

# --------------------------------------------------------------------------- writing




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


class McapStorage:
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

    def write_merged(self, blocks: Sequence[tuple[int, np.ndarray, np.ndarray]],
                     events: Sequence[tuple[int, int, bytes]]) -> None:
        """Append blocks ``(cid, stamps, payloads)`` and single messages ``(cid, stamp, data)``
        interleaved in log-time order (ties: channel id, then the order given; see
        :func:`clutch_twin.bag.storage.merged_order`).

        Blocks with equal stamps are laid out row by row side by side first, so
        the sorted messages mostly form long contiguous runs that are copied at
        once: the bytes of each message are those :meth:`write_block` writes.
        """
        groups: list[tuple[np.ndarray, list[tuple[int, np.ndarray]]]] = []
        for cid, stamps, payloads in blocks:
            if not len(stamps):
                continue
            for g_stamps, members in groups:
                if len(g_stamps) == len(stamps) and np.array_equal(g_stamps, stamps):
                    members.append((cid, payloads))
                    break
            else:
                groups.append((stamps, [(cid, payloads)]))
        for _, members in groups:
            members.sort(key=lambda m: m[0])      # side by side in channel order: long runs
        src = bytearray()
        keys_t: list[np.ndarray] = []
        keys_c: list[np.ndarray] = []
        offs: list[np.ndarray] = []
        lens: list[np.ndarray] = []
        base = 0
        for stamps, members in groups:
            n = len(stamps)
            widths = [31 + p.shape[1] for _, p in members]
            row = sum(widths)
            rec = np.empty((n, row), dtype=np.uint8)
            st = np.ascontiguousarray(stamps, dtype="<u8").view(np.uint8).reshape(n, 8)
            col = 0
            for (cid, payloads), w in zip(members, widths):
                r = rec[:, col:col + w]
                r[:, 0] = 0x05
                r[:, 1:9] = np.frombuffer(_U64.pack(w - 9), dtype=np.uint8)
                r[:, 9:11] = np.frombuffer(_U16.pack(cid), dtype=np.uint8)
                r[:, 11:15] = 0
                r[:, 15:23] = st
                r[:, 23:31] = st
                r[:, 31:] = payloads
                keys_t.append(stamps)
                keys_c.append(np.full(n, cid, dtype=np.uint64))
                offs.append(np.arange(base + col, base + col + n * row, row, dtype=np.int64)
                            if n else np.empty(0, dtype=np.int64))
                lens.append(np.full(n, w, dtype=np.int64))
                col += w
            src += rec.data
            base += n * row
        if events:
            ev_t, ev_c, ev_o, ev_l = [], [], [], []
            for cid, stamp, data in events:
                try:
                    head = _MSG.pack(0x05, 22 + len(data), cid, 0, stamp, stamp)
                except (struct.error, TypeError) as exc:
                    raise BagError(f"{self.path}: cannot write a message at stamp_ns={stamp!r} "
                                   f"with data of type {type(data).__name__} (need an int in "
                                   f"0..2**64-1 ns and bytes): {exc}") from None
                src += head
                src += data
                ev_t.append(stamp)
                ev_c.append(cid)
                ev_o.append(base)
                ev_l.append(31 + len(data))
                base += 31 + len(data)
            keys_t.append(np.array(ev_t, dtype=np.uint64))
            keys_c.append(np.array(ev_c, dtype=np.uint64))
            offs.append(np.array(ev_o, dtype=np.int64))
            lens.append(np.array(ev_l, dtype=np.int64))
        if not keys_t:
            return
        t = np.concatenate(keys_t).astype(np.uint64, copy=False)
        c = np.concatenate(keys_c)
        order = merged_order(t, c)
        t, c = t[order], c[order]
        o, ln = np.concatenate(offs)[order], np.concatenate(lens)[order]
        mv = memoryview(src)
        # contiguous runs of the source in the sorted order, copied slice by slice
        cut = np.flatnonzero(o[1:] != o[:-1] + ln[:-1]) + 1
        first = np.concatenate(([0], cut))
        last = np.concatenate((cut, [len(o)])) - 1
        buf = self._buf
        off0 = len(buf)
        buf += b"".join([mv[a:b] for a, b in zip(o[first].tolist(),
                                                  (o[last] + ln[last]).tolist())])
        mv.release()
        dest = off0 + np.concatenate(([0], np.cumsum(ln[:-1])))
        for cid in np.unique(c).tolist():
            mask = c == cid
            self._idx_t[cid].extend(t[mask].tolist())
            self._idx_o[cid].extend(dest[mask].tolist())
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

    def stats(self) -> Stats:
        self._close_chunk()
        return Stats(dict(self._counts), max(self._start, 0), max(self._end, 0))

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


# --------------------------------------------------------------------------- reading



def _mcap_files(path: Path) -> list[Path] | None:
    """The mcap files of a bag whose messages the fast scanner can read, else None."""
    if path.is_file():
        return [path] if path.suffix == ".mcap" else None
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    if info.get("storage_identifier") != "mcap" or (info.get("compression_mode") or "").lower() \
            not in ("", "none"):
        return None
    return [path / PurePath(p).name for p in info["relative_file_paths"]]


def _decompressor(name: str) -> Callable[[bytes], bytes] | None:
    if name == "":
        return lambda data: data
    if name == "lz4":
        import lz4.frame

        return lz4.frame.decompress
    if name == "zstd":
        try:
            from compression import zstd  # type: ignore[import-not-found]
        except ImportError:
            from backports import zstd  # type: ignore[import-not-found,no-redef]
        return zstd.decompress
    return None


def scan_bag(path: Path, wanted: dict[str, tuple[str, int]]
                   ) -> tuple[list[list[bytes]], list[list[int]]] | None:
    """Raw messages and log times of the ``wanted`` topics (topic → (msgtype, slot))
    scanned straight from the bag's mcap files; None if it has none, or if they use
    a chunk compression this scanner does not know (rosbags then reads them)."""
    files = _mcap_files(path)
    if not files:
        return None
    raws: list[list[bytes]] = [[] for _ in wanted]
    logs: list[list[int]] = [[] for _ in wanted]
    for file in files:
        if not _scan_mcap_file(file, wanted, raws, logs):
            return None
    return raws, logs


def _scan_mcap_file(file: Path, wanted: dict[str, tuple[str, int]], raws: list[list[bytes]],
                    logs: list[list[int]]) -> bool:
    """Scan the data section of one mcap file record by record (chunked or not)."""
    scan = _McapScan(file, wanted, raws, logs)
    with file.open("rb") as f:
        if f.read(8) != _MCAP_MAGIC:
            raise BagReadError(f"{file}: not an mcap file (bad magic)")
        while True:
            head = f.read(9)
            if len(head) < 9:
                if head:
                    raise BagReadError(f"{file}: truncated record at offset {f.tell() - len(head)}")
                return True
            op, length = _MCAP_REC.unpack(head)
            if op in (0x0F, 0x02):  # data end, footer: the summary follows
                return True
            if op in (0x03, 0x04, 0x05, 0x06):
                body = f.read(length)
                if len(body) != length:
                    raise BagReadError(f"{file}: record at offset {f.tell() - len(body) - 9} "
                                       "is truncated")
                if op == 0x06:
                    if not scan.chunk(body):
                        return False
                else:
                    scan.records(head + body)
            else:
                f.seek(length, 1)


class _McapScan:
    """Collects the wanted messages from mcap records."""

    def __init__(self, file: Path, wanted: dict[str, tuple[str, int]],
                 raws: list[list[bytes]], logs: list[list[int]]) -> None:
        self.file = file
        self.wanted = wanted
        self.raws = raws
        self.logs = logs
        self.schemas: dict[int, str] = {}
        self.slots: dict[int, tuple[list[bytes], list[int]]] = {}

    def chunk(self, body: bytes) -> bool:
        _, _, size, crc = _MCAP_CHUNK.unpack_from(body, 0)
        (clen,) = _U32.unpack_from(body, 28)
        compression = body[32:32 + clen].decode()
        (rlen,) = struct.unpack_from("<Q", body, 32 + clen)
        decompress = _decompressor(compression)
        if decompress is None:
            return False
        start = 40 + clen
        data = decompress(body[start:start + rlen])
        if len(data) != size or (crc and zlib.crc32(data) != crc):
            raise BagReadError(f"{self.file}: a chunk is corrupt (size or CRC mismatch)")
        self.records(data)
        return True

    def _register(self, op: int, data: bytes, o: int) -> None:
        (rid,) = struct.unpack_from("<H", data, o + 9)
        if op == 0x03:
            name, _ = _mcap_string(data, o + 11)
            self.schemas[rid] = name
            return
        (sid,) = struct.unpack_from("<H", data, o + 11)
        topic, _ = _mcap_string(data, o + 13)
        want = self.wanted.get(topic)
        if want is not None and (sid == 0 or self.schemas.get(sid, want[0]) == want[0]):
            self.slots[rid] = (self.raws[want[1]], self.logs[want[1]])

    def records(self, data: bytes) -> None:
        unpack = _MCAP_MSG.unpack_from
        slots = self.slots
        o, n = 0, len(data)
        while o < n:
            if o + 23 <= n:
                op, length, cid, _, log_time = unpack(data, o)
            elif o + 9 <= n:
                op, length = _MCAP_REC.unpack_from(data, o)
            else:
                raise BagReadError(f"{self.file}: truncated record in a chunk")
            end = o + 9 + length
            if end > n or (op == 0x05 and length < 22):
                raise BagReadError(f"{self.file}: a record runs past its chunk")
            if op == 0x05:
                slot = slots.get(cid)
                if slot is not None:
                    slot[0].append(data[o + 31:end])
                    slot[1].append(log_time)
            elif op in (0x03, 0x04):
                self._register(op, data, o)
            o = end


def _mcap_string(data: bytes, o: int) -> tuple[str, int]:
    (length,) = _U32.unpack_from(data, o)
    return data[o + 4:o + 4 + length].decode("utf-8"), o + 4 + length


# --------------------------------------------------------------------------- spans and version

def message_spans(file: Path, spans: dict[str, Span]) -> bool:
    """Add the spans of every topic of ``file`` from its chunk indexes; False if it has none."""
    from mcap.reader import make_reader

    with file.open("rb") as f:
        summary = make_reader(f).get_summary()
        if summary is None:
            return False
        if not summary.chunk_indexes and (summary.statistics is None
                                          or summary.statistics.message_count):
            return False
        topics = {cid: ch.topic for cid, ch in summary.channels.items()}
        for index in summary.chunk_indexes:
            if not index.message_index_offsets:
                continue
            start = min(index.message_index_offsets.values())
            end = index.chunk_start_offset + index.chunk_length + index.message_index_length
            f.seek(start)
            block = f.read(end - start)
            o = 0
            while o + 15 <= len(block):
                op, length = _REC.unpack_from(block, o)
                if op == 0x07:
                    (cid,) = struct.unpack_from("<H", block, o + 9)
                    (size,) = _U32.unpack_from(block, o + 11)
                    if size:
                        times = np.frombuffer(block, dtype="<u8", count=size // 8,
                                              offset=o + 15)[::2]
                        add_span(spans, topics[cid], len(times), int(times.min()), int(times.max()))
                o += 9 + length
    return True


def embedded_version(file: Path) -> tuple[int | None, str | None]:
    """Metadata version and distro from the file's ``rosbag2`` metadata record."""
    from mcap.reader import make_reader

    with file.open("rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == "rosbag2" and "serialized_metadata" in record.metadata:
                meta = yaml.safe_load(record.metadata["serialized_metadata"]) or {}
                return meta.get("version"), meta.get("ros_distro")
    return None, None
