"""The mcap layout of a rosbag2 bag (ros2 profile): its records, and reading them.

Writing (:class:`~clutch_twin.bag.storage.mcap_writing.McapStorage`, in its own
module): chunked file, per-chunk message indexes, a summary with statistics and
chunk indexes and a ``rosbag2`` metadata record, as rosbag2's mcap plugin
writes.  Reading (:func:`scan_bag`): the data section
scanned record by record (chunked or not, lz4/zstd chunks, CRCs checked), about
three times faster than rosbags' iterator.  Spans (:func:`message_spans`): per
topic count and first/last log time from the chunks' message indexes, without
reading any message.
"""
from __future__ import annotations

import struct
import zlib
from pathlib import Path, PurePath
from typing import Callable

import numpy as np
import yaml

from clutch_twin.bag.errors import BagReadError
from clutch_twin.bag.storage import Span, add_span

LIBRARY = "clutch_twin.bag.writer"
"""Library string in the mcap header (what wrote the file)."""
MCAP_COMPRESSIONS: tuple[str, ...] = ("none", "lz4", "zstd")

# --------------------------------------------------------------------------- layout

_MAGIC = b"\x89MCAP0\r\n"
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<BQHIQQ")
_MSG_HEAD = struct.Struct("<BQHI")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MCAP_MSG = struct.Struct("<BQHIQ")
_MCAP_CHUNK = struct.Struct("<QQQI")
_MCAP_REC = _REC
_MCAP_MAGIC = _MAGIC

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
