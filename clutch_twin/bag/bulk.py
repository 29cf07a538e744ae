"""Vectorised serialization of many fixed-layout messages at once.

A message type whose CDR layout does not change from message to message (a
JointState with fixed joint names, a FluidPressure or Temperature with a fixed
frame id) is a byte template with the stamp and the float64 fields at fixed
offsets.  :class:`FixedLayout` finds those offsets from the scalar encoders of
:mod:`clutch_twin.bag.messages` (so the bytes are identical to theirs, which the
tests check) and fills N messages with numpy in one go.  :class:`Deferred` holds
N such messages not encoded yet, so that a writer encodes them straight into its
record rows (:meth:`FixedLayout.encode_into`) instead of copying them there.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

_NS = 1_000_000_000
_TINY = 2.2250738585072014e-308  # smallest normal float64


class FixedLayout:
    """Byte template of one message type with ``n_values`` float64 fields.

    ``encode_one(stamp_ns, values) -> bytes`` is the scalar encoder; the
    layout is derived by encoding two probe messages.  ``stamped``: the message
    has a header stamp (False: e.g. std_msgs/Float64); ``flush_denormals``: the
    scalar encoder writes denormal values as 0.0 (those of messages.py with a
    header do, encode_float64 does not).
    """

    def __init__(self, encode_one: Callable[[int, Sequence[float]], bytes], n_values: int,
                 stamped: bool = True, flush_denormals: bool = True) -> None:
        self.n_values = n_values
        self.flush_denormals = flush_denormals
        probe_a = [1.0e-300 * (i + 1) for i in range(n_values)]
        probe_b = [-3.5e300 / (i + 2) for i in range(n_values)]
        stamp_a, stamp_b = 1 * _NS + 2, 3 * _NS + 4
        a = encode_one(stamp_a, probe_a)
        b = encode_one(stamp_b, probe_b)
        if len(a) != len(b):
            raise ValueError("message layout is not fixed")
        self.size = len(a)
        self.template = np.frombuffer(a, dtype=np.uint8).copy()
        self.value_offsets = []
        for i, v in enumerate(probe_a):
            key = np.array([v], dtype="<f8").tobytes()
            off = a.find(key)
            if off < 0 or b[off:off + 8] != np.array([probe_b[i]], dtype="<f8").tobytes():
                raise ValueError(f"cannot locate value {i} in the message layout")
            self.value_offsets.append(off)
        # runs of values at consecutive offsets (a JointState's arrays): copied at once
        self._runs: list[tuple[int, int, int]] = []          # (first value, count, offset)
        for i, off in enumerate(self.value_offsets):
            if self._runs and self._runs[-1][2] + 8 * self._runs[-1][1] == off \
                    and self._runs[-1][0] + self._runs[-1][1] == i:
                first, count, start = self._runs[-1]
                self._runs[-1] = (first, count + 1, start)
            else:
                self._runs.append((i, 1, off))
        if not stamped:
            self.stamp_offset = -1
            return
        sec = np.array([1], dtype="<i4").tobytes() + np.array([2], dtype="<u4").tobytes()
        self.stamp_offset = a.find(sec)
        if self.stamp_offset < 0:
            raise ValueError("cannot locate the header stamp in the message layout")

    def encode_many(self, stamps_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
        """(N, size) uint8 rows: messages at ``stamps_ns`` [ns] with ``values`` (N, n_values)."""
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        out = np.empty((stamps.shape[0], self.size), dtype=np.uint8)
        self.encode_into(out, stamps, values)
        return out

    def encode_into(self, out: np.ndarray, stamps_ns: np.ndarray, values: np.ndarray) -> None:
        """Fill ``out`` (N, size) uint8, which may be a strided view (columns of wider rows),
        with the messages at ``stamps_ns`` [ns] with ``values`` (N, n_values)."""
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        n = stamps.shape[0]
        out[:] = self.template
        so = self.stamp_offset
        if so >= 0:
            sec, nsec = np.divmod(stamps, _NS)
            out[:, so:so + 4] = sec.astype("<i4").view(np.uint8).reshape(n, 4)
            out[:, so + 4:so + 8] = nsec.astype("<u4").view(np.uint8).reshape(n, 4)
        vals = np.ascontiguousarray(values, dtype="<f8").reshape(n, self.n_values)
        if self.flush_denormals:
            tiny = (vals != 0.0) & (np.abs(vals) < _TINY)
            if tiny.any():                  # denormals, as the scalar encoders (on a copy)
                vals = vals.copy()
                vals[tiny] = 0.0
        raw = vals.view(np.uint8).reshape(n, 8 * self.n_values)
        for first, count, off in self._runs:
            out[:, off:off + 8 * count] = raw[:, 8 * first:8 * (first + count)]


class Deferred:
    """N messages of one :class:`FixedLayout` to be encoded where they are written.

    Stands for the (N, size) uint8 array :meth:`FixedLayout.encode_many` would give
    (``shape``, ``dtype``, ``ndim``, ``len``, row slices, ``tobytes``, ``np.asarray``).
    """

    __slots__ = ("layout", "stamps", "values")
    dtype = np.dtype(np.uint8)
    ndim = 2

    def __init__(self, layout: FixedLayout, stamps_ns: np.ndarray, values: np.ndarray) -> None:
        self.layout = layout
        self.stamps = np.asarray(stamps_ns, dtype=np.int64)
        self.values = np.asarray(values, dtype=np.float64).reshape(len(self.stamps), layout.n_values)

    @property
    def shape(self) -> tuple[int, int]:
        return (len(self.stamps), self.layout.size)

    def __len__(self) -> int:
        return len(self.stamps)

    def __getitem__(self, rows: slice) -> Deferred:
        if not isinstance(rows, slice):
            raise TypeError("Deferred messages are sliced by rows only")
        return Deferred(self.layout, self.stamps[rows], self.values[rows])

    def encode_into(self, out: np.ndarray) -> None:
        self.layout.encode_into(out, self.stamps, self.values)

    def __array__(self, dtype: object = None, copy: object = None) -> np.ndarray:
        out = self.layout.encode_many(self.stamps, self.values)
        return out if dtype is None else out.astype(dtype)

    def tobytes(self) -> bytes:
        return np.asarray(self).tobytes()

    @staticmethod
    def concatenate(parts: Sequence[Deferred]) -> Deferred:
        """The rows of ``parts`` (of one layout) one after the other."""
        return Deferred(parts[0].layout, np.concatenate([p.stamps for p in parts]),
                        np.concatenate([p.values for p in parts]))


def concatenate_payloads(parts: Sequence[np.ndarray | Deferred]) -> np.ndarray | Deferred:
    """Row-wise concatenation of payload blocks (arrays, or :class:`Deferred` of one layout)."""
    if all(isinstance(p, Deferred) for p in parts) \
            and all(p.layout is parts[0].layout for p in parts):
        return Deferred.concatenate(parts)
    return np.concatenate([np.asarray(p) for p in parts])
