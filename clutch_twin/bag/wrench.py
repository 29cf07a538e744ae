"""CDR encoder/decoder of geometry_msgs/msg/WrenchStamped (``sensors/clamp_load/<k>``).

Byte-identical to ``rosbags`` ``typestore.serialize_cdr`` (little-endian plain
CDR, as :mod:`clutch_twin.bag.messages`): Header (stamp, frame_id), then
force x, y, z and torque x, y, z as float64 aligned to 8.  No ROS import here.
"""
from __future__ import annotations

import struct
from typing import Callable, Sequence

from .messages import ENCAPSULATION, CdrError

WRENCH_STAMPED_TYPE = "geometry_msgs/msg/WrenchStamped"

_NS = 1_000_000_000
_PACKERS: dict[str, tuple[Callable[..., bytes], bytes]] = {}


def _packer(frame_id: str) -> tuple[Callable[..., bytes], bytes]:
    data = frame_id.encode("utf-8") + b"\x00"
    blob = struct.pack("<I", len(data)) + data
    off = 8 + len(blob)                      # body offset after stamp + string
    blob += b"\x00" * (-off % 8)
    entry = (struct.Struct(f"<4siI{len(blob)}s6d").pack, blob)
    if len(_PACKERS) > 256:
        _PACKERS.clear()
    _PACKERS[frame_id] = entry
    return entry


def encode_wrench_stamped(stamp_ns: int, force: Sequence[float], torque: Sequence[float] = (0.0, 0.0, 0.0),
                          frame_id: str = "") -> bytes:
    """WrenchStamped at ``stamp_ns`` [ns]; ``force`` [N] and ``torque`` [N·m] as (x, y, z)."""
    try:
        pack, blob = _PACKERS[frame_id]
    except KeyError:
        pack, blob = _packer(frame_id)
    sec, nsec = divmod(int(stamp_ns), _NS)
    try:
        return pack(ENCAPSULATION, sec, nsec, blob, *force, *torque)
    except struct.error as exc:
        raise CdrError(f"{WRENCH_STAMPED_TYPE}: cannot encode stamp {stamp_ns!r} / values: {exc}") from None


def decode_wrench_stamped(raw: bytes | memoryview) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
    """``(stamp_ns, force (x, y, z) [N], torque (x, y, z) [N·m])``."""
    try:
        if bytes(raw[:4]) != ENCAPSULATION:
            raise CdrError(f"{WRENCH_STAMPED_TYPE}: not little-endian plain CDR")
        sec, nsec, flen = struct.unpack_from("<iII", raw, 4)
        off = 16 + flen
        off += -(off - 4) % 8
        vals = struct.unpack_from("<6d", raw, off)
    except (struct.error, IndexError) as exc:
        raise CdrError(f"{WRENCH_STAMPED_TYPE}: truncated buffer of {len(raw)} bytes: {exc}") from None
    return sec * _NS + nsec, vals[:3], vals[3:]
