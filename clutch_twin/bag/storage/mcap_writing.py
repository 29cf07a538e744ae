"""Writing the mcap layout of a rosbag2 bag (ros2 profile; the records are in
:mod:`clutch_twin.bag.storage.mcap_layout`).

:class:`McapStorage`: chunked file, per-chunk message indexes, a summary with
statistics and chunk indexes and a ``rosbag2`` metadata record, as rosbag2's
mcap plugin writes.  Messages written merged (:meth:`McapStorage.write_merged`,
the in-process recorder's windows) are laid out with numpy and copied run by
run into a chunk buffer reused from chunk to chunk.
"""
from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from clutch_twin.bag.bulk import Deferred
from clutch_twin.bag.errors import BagError
from clutch_twin.bag.storage import ROS_DISTRO, Stats, merged_order
from clutch_twin.bag.storage.mcap_layout import (LIBRARY, MCAP_COMPRESSIONS, _MAGIC, _MSG,
                                                 _MSG_HEAD, _REC, _U16, _U32, _U64)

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


class _ChunkBuffer:
    """The records of the open chunk: a growable byte array written in place and reused
    from chunk to chunk (and, through a small pool, from bag to bag), so the pages of
    a fresh allocation are touched once per process rather than once per window."""

    _pool: list[np.ndarray] = []

    def __init__(self, capacity: int) -> None:
        arr = None
        while self._pool:
            try:
                cand = self._pool.pop()
            except IndexError:
                break
            if len(cand) >= capacity:
                arr = cand
                break
        self.arr = arr if arr is not None else np.empty(capacity, dtype=np.uint8)
        self.mv = memoryview(self.arr)
        self.pos = 0

    def reserve(self, n: int) -> None:
        """Room for ``n`` more bytes."""
        if self.pos + n > len(self.arr):
            arr = np.empty(max(2 * len(self.arr), self.pos + n), dtype=np.uint8)
            arr[:self.pos] = self.arr[:self.pos]
            self.mv.release()
            self.arr, self.mv = arr, memoryview(arr)

    def release(self) -> None:
        """Give the array back to the pool (the buffer is not used after this)."""
        self.mv.release()
        if len(self._pool) < 2:
            self._pool.append(self.arr)
        self.arr = np.empty(0, dtype=np.uint8)
        self.mv = memoryview(self.arr)
        self.pos = 0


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
        self._buf = _ChunkBuffer(min(2 * chunk_size, 4 << 20) + (64 << 10))
        # message index of the open chunk, per channel: single writes as ints in
        # _idx_t/_idx_o, blocks as arrays in _idx_seg (the ints first moved there, so
        # the entries keep the order written)
        self._idx_t: list[list[int]] = [[]]
        self._idx_o: list[list[int]] = [[]]
        self._idx_seg: list[list[tuple[np.ndarray, np.ndarray]]] = [[]]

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
        self._idx_seg.append([])
        self._counts[cid] = 0

    def write(self, cid: int, stamp_ns: int, data: bytes) -> None:
        buf = self._buf
        off = buf.pos
        try:
            head = _MSG.pack(0x05, 22 + len(data), cid, 0, stamp_ns, stamp_ns)
            n = 31 + len(data)
            if off + n > len(buf.arr):
                buf.reserve(n)
            mv = buf.mv
            mv[off:off + 31] = head
            mv[off + 31:off + n] = data
        except (struct.error, TypeError, ValueError) as exc:
            raise BagError(f"{self.path}: cannot write a message at stamp_ns={stamp_ns!r} with "
                           f"data of type {type(data).__name__} (need an int in 0..2**64-1 ns "
                           f"and bytes): {exc}") from None
        buf.pos = off + n
        self._idx_t[cid].append(stamp_ns)
        self._idx_o[cid].append(off)
        if buf.pos >= self._chunk_size:
            self._close_chunk()

    def write_block(self, cid: int, stamps: np.ndarray, payloads: np.ndarray) -> None:
        """Append ``len(stamps)`` messages of fixed size at once (rows of ``payloads``)."""
        n, size = payloads.shape
        buf = self._buf
        buf.reserve(n * (31 + size))
        off = buf.pos
        rec = buf.arr[off:off + n * (31 + size)].reshape(n, 31 + size)
        rec[:, 0:15] = np.frombuffer(_MSG_HEAD.pack(0x05, 22 + size, cid, 0), dtype=np.uint8)
        st = np.ascontiguousarray(stamps, dtype="<u8").view(np.uint8).reshape(n, 8)
        rec[:, 15:23] = st
        rec[:, 23:31] = st
        if isinstance(payloads, Deferred):
            payloads.encode_into(rec[:, 31:])
        else:
            rec[:, 31:] = payloads
        buf.pos = off + n * (31 + size)
        self._index(cid, np.asarray(stamps, dtype=np.uint64),
                    np.arange(off, off + n * (31 + size), 31 + size, dtype=np.uint64))
        if buf.pos >= self._chunk_size:
            self._close_chunk()

    def _index(self, cid: int, stamps: np.ndarray, offsets: np.ndarray) -> None:
        """Add message index entries (log times, offsets in the chunk) of channel ``cid``."""
        seg = self._idx_seg[cid]
        if self._idx_t[cid]:
            seg.append((np.array(self._idx_t[cid], dtype=np.uint64),
                        np.array(self._idx_o[cid], dtype=np.uint64)))
            self._idx_t[cid].clear()
            self._idx_o[cid].clear()
        seg.append((stamps, offsets))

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
        # the source: one record array per group (rows: the members side by side in channel
        # order), then the events' records; messages keyed in the order of merged_order's
        # tie rule (group by group, member by member, then the events)
        pieces: list[memoryview] = []
        keys_t: list[np.ndarray] = []
        keys_c: list[np.ndarray] = []
        offs: list[np.ndarray] = []
        lens: list[np.ndarray] = []
        base = 0
        for stamps, members in groups:
            members.sort(key=lambda m: m[0])      # side by side in channel order: long runs
            n = len(stamps)
            widths = [31 + p.shape[1] for _, p in members]
            row = sum(widths)
            rec = np.empty((n, row), dtype=np.uint8)
            st = np.empty((n, 2), dtype="<u8")
            st[:, 0] = stamps
            st[:, 1] = stamps
            st16 = st.view(np.uint8)
            col = 0
            starts = []
            for (cid, payloads), w in zip(members, widths):
                rec[:, col:col + 15] = np.frombuffer(_MSG_HEAD.pack(0x05, w - 9, cid, 0), dtype=np.uint8)
                rec[:, col + 15:col + 31] = st16
                if isinstance(payloads, Deferred):
                    payloads.encode_into(rec[:, col + 31:col + w])
                else:
                    rec[:, col + 31:col + w] = payloads
                starts.append(col)
                col += w
            k = len(members)
            keys_t.append(np.tile(stamps, k))
            keys_c.append(np.repeat(np.array([m[0] for m in members], dtype=np.uint64), n))
            offs.append((base + np.array(starts, dtype=np.int64)[:, None]
                         + np.arange(0, n * row, row, dtype=np.int64)[None, :]).reshape(-1))
            lens.append(np.repeat(np.array(widths, dtype=np.int64), n))
            pieces.append(rec.data.cast("B"))
            base += n * row
        if events:
            parts = []
            ev_l = []
            for cid, stamp, data in events:
                try:
                    parts.append(_MSG.pack(0x05, 22 + len(data), cid, 0, stamp, stamp))
                except (struct.error, TypeError) as exc:
                    raise BagError(f"{self.path}: cannot write a message at stamp_ns={stamp!r} "
                                   f"with data of type {type(data).__name__} (need an int in "
                                   f"0..2**64-1 ns and bytes): {exc}") from None
                parts.append(data)
                ev_l.append(31 + len(data))
            src = b"".join(parts)
            ln_ev = np.array(ev_l, dtype=np.int64)
            keys_t.append(np.array([e[1] for e in events], dtype=np.uint64))
            keys_c.append(np.array([e[0] for e in events], dtype=np.uint64))
            offs.append(base + np.concatenate(([0], np.cumsum(ln_ev[:-1]))))
            lens.append(ln_ev)
            pieces.append(memoryview(src))
            base += len(src)
        if not keys_t:
            return
        t = np.concatenate(keys_t).astype(np.uint64, copy=False)
        c = np.concatenate(keys_c)
        order = merged_order(t, c)
        t, c = t[order], c[order]
        o, ln = np.concatenate(offs)[order], np.concatenate(lens)[order]
        # contiguous runs of the source in the sorted order, copied slice by slice (a run
        # never spans two pieces)
        ends = o + ln
        brk = o[1:] != ends[:-1]
        if len(pieces) > 1:
            bounds = np.cumsum([len(pc) for pc in pieces])
            piece = np.searchsorted(bounds, o, side="right")
            brk |= piece[1:] != piece[:-1]
        cut = np.flatnonzero(brk) + 1
        first = np.concatenate(([0], cut))
        last = np.concatenate((cut, [len(o)])) - 1
        run_a, run_b = o[first], ends[last]
        buf = self._buf
        buf.reserve(base)
        off0 = buf.pos
        mv, p = buf.mv, off0
        if len(pieces) == 1:
            src = pieces[0]
            for a, b in zip(run_a.tolist(), run_b.tolist()):
                mv[p:p + b - a] = src[a:b]
                p += b - a
        else:
            p_run = piece[first]
            shift = np.concatenate(([0], bounds[:-1]))[p_run]
            for i, a, b in zip(p_run.tolist(), (run_a - shift).tolist(), (run_b - shift).tolist()):
                mv[p:p + b - a] = pieces[i][a:b]
                p += b - a
        buf.pos = p
        dest = np.empty(len(ln), dtype=np.int64)
        dest[0] = off0
        np.cumsum(ln[:-1], out=dest[1:])
        dest[1:] += off0
        # the index entries per channel, in the sorted order
        by_c = np.argsort(c.astype(np.uint16), kind="stable")   # channel ids are u16: a radix sort
        cs = c[by_c]
        bnd = np.flatnonzero(cs[1:] != cs[:-1]) + 1
        ts, ds = t[by_c], dest[by_c]
        for a, b in zip([0, *bnd.tolist()], [*bnd.tolist(), len(cs)]):
            self._index(int(cs[a]), ts[a:b], ds[a:b])
        if buf.pos >= self._chunk_size:
            self._close_chunk()

    def _close_chunk(self) -> None:
        buf = self._buf
        if not buf.pos:
            return
        index = []
        for cid in range(1, len(self._idx_t)):
            if self._idx_t[cid]:
                self._index(cid, np.empty(0, dtype=np.uint64), np.empty(0, dtype=np.uint64))
            seg = self._idx_seg[cid]
            if not seg:
                continue
            if len(seg) == 1:
                t, o = seg[0]
            else:
                t = np.concatenate([x[0] for x in seg])
                o = np.concatenate([x[1] for x in seg])
            seg.clear()
            if len(t):
                index.append((cid, t, o))
        start = min(int(t.min()) for _, t, _ in index)
        end = max(int(t.max()) for _, t, _ in index)
        records = buf.mv[:buf.pos]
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
        pos = index_start
        out = []
        for cid, t, o in index:
            if len(t) > 1 and bool(np.any(t[1:] < t[:-1])):
                order = np.argsort(t, kind="stable")
                t, o = t[order], o[order]
            pairs = np.empty((len(t), 2), dtype="<u8")
            pairs[:, 0] = t
            pairs[:, 1] = o
            offsets.append((cid, pos))
            body = pairs.data.cast("B")
            head = _REC.pack(0x07, 6 + len(body)) + _U16.pack(cid) + _U32.pack(len(body))
            out.append(head)
            out.append(body)
            pos += len(head) + len(body)
            self._counts[cid] += len(t)
        f.write(b"".join(out))
        index_length = pos - index_start
        offsets_map = b"".join(struct.pack("<HQ", cid, off) for cid, off in offsets)
        self._chunk_indexes.append(_record(
            0x08, struct.pack("<QQQQ", start, end, chunk_start, chunk_length)
            + _U32.pack(len(offsets_map)) + offsets_map + _U64.pack(index_length)
            + _mstr(self._compression) + struct.pack("<QQ", len(payload), len(records))))
        self._start = start if self._start < 0 else min(self._start, start)
        self._end = max(self._end, end)
        records.release()
        buf.pos = 0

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
        self._buf.release()

    def abort(self) -> None:
        self._file.close()
        self._buf.release()
