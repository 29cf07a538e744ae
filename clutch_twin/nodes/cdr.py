"""Fast readers of serialized sensor_msgs/JointState buffers (no ROS import)."""
from __future__ import annotations

import struct
from typing import Sequence

from clutch_twin.bag.messages import decode_joint_state

__all__ = ["JointField", "JointStateDecoder"]

_NS = 1_000_000_000

_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")


def _align(off: int, n: int) -> int:
    return off + (-(off - 4) % n)


def joint_columns(names: Sequence[str], joints: Sequence[str]) -> list[int]:
    """The index of each of ``joints`` in a JointState's ``names``; KeyError naming the
    joints it lacks."""
    missing = [j for j in joints if j not in names]
    if missing:
        raise KeyError(f"no joint {', '.join(missing)} in {list(names)}")
    return [names.index(j) for j in joints]


class JointStateDecoder:
    """sensor_msgs/JointState buffers to ``(stamp_ns, names, position, velocity, effort)``.

    The layout of the last buffer (frame id, names, array lengths) is kept:
    a buffer of the same length whose bytes outside the stamp and the three
    arrays are the same is read with three precompiled ``unpack_from``
    calls; any other goes through
    :func:`clutch_twin.bag.messages.decode_joint_state`.  Raises
    :class:`~clutch_twin.bag.messages.CdrError` for a bad buffer.
    """

    def __init__(self) -> None:
        self._size = -1
        self._fixed: tuple[tuple[int, int, bytes], ...] = ()
        self.names: tuple[str, ...] = ()
        self._arrays: tuple[tuple[struct.Struct, int], ...] = ()

    def decode(self, raw: bytes) -> tuple[int, tuple[str, ...], tuple[float, ...],
                                          tuple[float, ...], tuple[float, ...]]:
        if len(raw) == self._size:
            for a, b, blob in self._fixed:
                if raw[a:b] != blob:
                    break
            else:
                sec, nsec = _STAMP.unpack_from(raw, 4)
                (p, op), (v, ov), (e, oe) = self._arrays
                return (sec * _NS + nsec, self.names, p.unpack_from(raw, op),
                        v.unpack_from(raw, ov), e.unpack_from(raw, oe))
        stamp, names, pos, vel, eff = decode_joint_state(raw)
        self._learn(raw, len(names), (len(pos), len(vel), len(eff)))
        self.names = tuple(names)
        return stamp, self.names, tuple(pos), tuple(vel), tuple(eff)

    def _learn(self, raw: bytes, n_names: int, counts: tuple[int, int, int]) -> None:
        (flen,) = _U32.unpack_from(raw, 12)
        off = _align(16 + flen, 4) + 4
        for _ in range(n_names):
            off = _align(off, 4)
            (slen,) = _U32.unpack_from(raw, off)
            off += 4 + slen
        arrays = []
        fixed = []
        start = 12                      # after the stamp: frame id, names, counts, padding
        for count in counts:
            off = _align(off, 4) + 4
            if count:
                off = _align(off, 8)
            fixed.append((start, off, bytes(raw[start:off])))
            arrays.append((struct.Struct(f"<{count}d"), off))
            off += 8 * count
            start = off
        self._size = len(raw)
        self._fixed = tuple(fixed)
        self._arrays = tuple(arrays)


class JointField:
    """One field of one joint in a stream of JointState buffers (e.g. ``motor`` velocity)."""

    def __init__(self, joint: str, field: str) -> None:
        if field not in ("position", "velocity", "effort"):
            raise ValueError(f"JointState has no field {field!r}")
        self.joint = joint
        self._field = ("position", "velocity", "effort").index(field)
        self._decoder = JointStateDecoder()
        self._names: tuple[str, ...] | None = None
        self._index = -1

    def rebind(self, joint: str) -> None:
        """Read joint ``joint`` from now on."""
        self.joint = joint
        self._names = None

    def read(self, raw: bytes) -> tuple[int, float]:
        """``(stamp_ns, value)``; CdrError for a bad buffer, KeyError if the joint is missing."""
        stamp, names, *arrays = self._decoder.decode(raw)
        if names is not self._names:
            self._names = names
            self._index = names.index(self.joint) if self.joint in names else -1
        values = arrays[self._field]
        if self._index < 0 or self._index >= len(values):
            raise KeyError(f"no {('position', 'velocity', 'effort')[self._field]} of joint "
                           f"{self.joint!r} in {list(names)}")
        return stamp, values[self._index]
