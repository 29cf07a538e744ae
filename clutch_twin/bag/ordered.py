"""Writing a bag in log-time order from per-topic blocks (DESIGN §3, issue 9 item 7).

A writer that serializes each topic in blocks (:mod:`clutch_twin.bag.bulk`)
would put a window of one topic, then the same window of the next, into the
file, so log time goes backwards in file order and a streaming reader
(``mcap cat``, a socket bridge, ``ros2 bag play`` reading chunk by chunk)
sees time jump.  :class:`LogTimeQueue` holds blocks and single messages and
writes, on :meth:`LogTimeQueue.write_before`, every message older than a cut
merged by log time (:meth:`~clutch_twin.bag.writer.BagWriter.write_merged`);
messages at or after the cut wait for the next call.  As long as nothing
older than the last cut is queued (checked), the whole file is ordered by
log time; at equal log time by channel id (the order the topics were added),
then in the order queued.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from clutch_twin.bag.bulk import Deferred, concatenate_payloads
from clutch_twin.bag.errors import BagError
from clutch_twin.bag.writer import BagWriter, TopicHandle


class LogTimeQueue:
    """Blocks and single messages of ``writer``'s topics, written in log-time order."""

    def __init__(self, writer: BagWriter) -> None:
        self.writer = writer
        self._blocks: dict[TopicHandle, list[tuple[np.ndarray, np.ndarray]]] = {}
        self._messages: list[tuple[TopicHandle, int, bytes]] = []
        self._cut = 0
        self.written = 0
        """Messages written so far."""

    def block(self, handle: TopicHandle, stamps_ns: np.ndarray | Sequence[int],
              payloads: np.ndarray | Deferred) -> None:
        """Queue ``len(stamps_ns)`` messages of ``handle`` (stamps [ns] non-decreasing);
        ``payloads`` (N, size) uint8, or :class:`~clutch_twin.bag.bulk.Deferred`."""
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        if not stamps.size:
            return
        if int(stamps[0]) < self._cut:
            raise BagError(f"{self.writer.path}: a block of {handle.topic} starts at "
                           f"{int(stamps[0])} ns, before the {self._cut} ns already written")
        self._blocks.setdefault(handle, []).append((stamps, payloads))

    def message(self, handle: TopicHandle, stamp_ns: int, data: bytes) -> None:
        """Queue one serialized message of ``handle`` at ``stamp_ns`` [ns]."""
        if stamp_ns < self._cut:
            raise BagError(f"{self.writer.path}: a message of {handle.topic} at {stamp_ns} ns "
                           f"comes after the {self._cut} ns already written")
        self._messages.append((handle, stamp_ns, data))

    def queued_stamps(self, handle: TopicHandle) -> np.ndarray:
        """Stamps [ns] of the block messages of ``handle`` queued and not written yet."""
        parts = self._blocks.get(handle) or []
        if not parts:
            return np.empty(0, dtype=np.int64)
        return parts[0][0] if len(parts) == 1 else np.concatenate([p[0] for p in parts])

    def write_before(self, cut_ns: int) -> None:
        """Write every queued message with log time < ``cut_ns`` [ns], merged by log time."""
        cut_ns = max(int(cut_ns), self._cut)
        blocks = []
        for handle, parts in self._blocks.items():
            if not parts:
                continue
            if len(parts) == 1:
                stamps, payloads = parts[0]
            else:
                stamps = np.concatenate([p[0] for p in parts])
                payloads = concatenate_payloads([p[1] for p in parts])
            k = int(np.searchsorted(stamps, cut_ns, side="left"))
            if k:
                blocks.append((handle, stamps[:k], payloads[:k]))
            parts[:] = [(stamps[k:], payloads[k:])] if k < len(stamps) else []
        due = [m for m in self._messages if m[1] < cut_ns]
        if len(due) < len(self._messages):
            self._messages = [m for m in self._messages if m[1] >= cut_ns]
        else:
            self._messages = []
        if blocks or due:
            self.writer.write_merged(blocks, due)
            self.written += sum(len(b[1]) for b in blocks) + len(due)
        self._cut = cut_ns

    def write_all(self) -> None:
        """Write everything queued (the end of a recording)."""
        last = [int(p[0][-1]) for parts in self._blocks.values() for p in parts if len(p[0])]
        last += [m[1] for m in self._messages]
        if last:
            self.write_before(max(last) + 1)
