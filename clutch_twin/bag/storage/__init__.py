"""Storage formats of rosbag2 bags: one module per format with its read and write layout.

* :mod:`clutch_twin.bag.storage.mcap_layout`: the mcap file (records, chunks,
  message indexes, summary) — the reader's fast scan and ``info``'s span count
  from the chunk indexes; :mod:`~clutch_twin.bag.storage.mcap_writing`: the
  writer's storage;
* :mod:`clutch_twin.bag.storage.sqlite3_layout`: rosbag2's sqlite3 schema
  version 4 — the writer's storage and ``info``'s span count.

What they share is here: the statistics a storage reports and the protocol
:class:`~clutch_twin.bag.writer.BagWriter` drives.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, Sequence

import numpy as np

MAX_NS = 2**63 - 1
METADATA_VERSION = 9
"""rosbag2 metadata version written (Jazzy)."""
ROS_DISTRO = "jazzy"

Span = list[int]
"""``[count, first_ns, last_ns]`` of one topic."""


@dataclass
class Stats:
    counts: dict[int, int]
    start_ns: int
    end_ns: int


class Storage(Protocol):
    path: Path

    def add_schema(self, sid: int, msgtype: str, msgdef: str, rihs01: str) -> None: ...
    def add_channel(self, cid: int, sid: int, topic: str, msgtype: str, qos_yaml: str,
                    rihs01: str) -> None: ...
    def write(self, cid: int, stamp_ns: int, data: bytes) -> None: ...
    def write_block(self, cid: int, stamps: np.ndarray, payloads: np.ndarray) -> None: ...
    def write_merged(self, blocks: Sequence[tuple[int, np.ndarray, np.ndarray]],
                     events: Sequence[tuple[int, int, bytes]]) -> None: ...
    def flush(self) -> None: ...
    def stats(self) -> Stats: ...
    def close(self, metadata_yaml: str) -> None: ...
    def abort(self) -> None: ...


def merged_order(stamps: np.ndarray, cids: np.ndarray) -> np.ndarray:
    """The order of messages written merged (:meth:`Storage.write_merged`): by log time
    ``stamps`` [ns], at equal log time by channel id ``cids`` (the order the topics were
    added), then in the order given (a stable sort)."""
    return np.lexsort((cids, stamps))


def add_span(spans: dict[str, Span], topic: str, count: int, first: int, last: int) -> None:
    """Merge ``count`` messages of ``topic`` between ``first`` and ``last`` [ns] into ``spans``."""
    span = spans.setdefault(topic, [0, MAX_NS, -1])
    span[0] += count
    span[1] = min(span[1], first)
    span[2] = max(span[2], last)
