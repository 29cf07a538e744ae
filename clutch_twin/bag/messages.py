"""Fast CDR encoders and decoders for the bench message types.

Byte-identical to ``rosbags`` ``typestore.serialize_cdr`` (ROS 2 Jazzy,
little-endian plain CDR): a 4-byte encapsulation header ``00 01 00 00``, then
the body, where every primitive is aligned to its size relative to the first
byte after the header, strings are a uint32 length (including the NUL
terminator) followed by the UTF-8 bytes and a NUL, sequences are a uint32
count followed by the elements (aligned only if there is at least one).

Layouts that depend only on ``frame_id`` or on the joint names are compiled
once into a :class:`struct.Struct`, so encoding a message costs one
``Struct.pack`` call.  Stamps are integer nanoseconds (``stamp_ns``) and are
split into ``builtin_interfaces/Time`` ``sec``/``nanosec`` with floor division,
as ``rclpy.time.Time`` does.  No ROS import here.
"""
from __future__ import annotations

import struct
from typing import Any, Callable, Mapping, Sequence

import numpy as np

ENCAPSULATION = b"\x00\x01\x00\x00"
"""CDR little-endian encapsulation header of every ROS 2 message."""

_NS = 1_000_000_000
_CACHE_MAX = 256
_TINY = 2.2250738585072014e-308  # smallest normal float64: below it, values are flushed to 0

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_STAMP_LEN = struct.Struct("<iII")
_DD = struct.Struct("<dd")
_F64_PACK = struct.Struct("<4sd").pack
_F64_UNPACK = struct.Struct("<d").unpack_from
_CLOCK_PACK = struct.Struct("<4siI").pack
_BOOL_TRUE = ENCAPSULATION + b"\x01"
_BOOL_FALSE = ENCAPSULATION + b"\x00"

from .topics import (BOOL_TYPE, CLOCK_TYPE, FLOAT64_TYPE, FLUID_PRESSURE_TYPE,  # noqa: E402
                     JOINT_STATE_TYPE, STATUS_TYPE, TEMPERATURE_TYPE)

FAST_TYPES: tuple[str, ...] = (FLOAT64_TYPE, BOOL_TYPE, JOINT_STATE_TYPE, FLUID_PRESSURE_TYPE,
                               TEMPERATURE_TYPE, CLOCK_TYPE, STATUS_TYPE)
"""Message types this module encodes and decodes."""


class CdrError(ValueError):
    """A buffer is not a decodable CDR message of the expected type, or a value
    cannot be encoded (out of range, wrong length)."""


# --------------------------------------------------------------------------- helpers

def _pad(offset: int, align: int) -> bytes:
    return b"\x00" * (-offset % align)


def _string(text: str, offset: int) -> tuple[bytes, int]:
    """CDR string ``text`` at body ``offset``, with its leading alignment pad.

    Returns the bytes and the body offset after them.
    """
    if not isinstance(text, str):
        raise CdrError(f"expected a str, got {type(text).__name__} {text!r}")
    raw = text.encode("utf-8") + b"\x00"
    blob = _pad(offset, 4) + _U32.pack(len(raw)) + raw
    return blob, offset + len(blob)


def _split_stamp(stamp_ns: int) -> tuple[int, int]:
    return divmod(stamp_ns, _NS)


def _stamp_error(stamp_ns: Any, exc: Exception) -> CdrError:
    return CdrError(f"cannot encode stamp_ns={stamp_ns!r} as builtin_interfaces/Time "
                    f"(int32 sec, uint32 nanosec) or a value as float64: {exc}")


def _check_header(raw: bytes | memoryview, msgtype: str) -> None:
    if len(raw) < 4 or raw[0] != 0 or raw[1] != 1:
        head = bytes(raw[:4]).hex(" ")
        raise CdrError(f"{msgtype}: not a little-endian CDR message "
                       f"(encapsulation header {head!r}, expected '00 01 00 00')")


def _read_string(raw: bytes | memoryview, off: int) -> tuple[str, int]:
    """Read a CDR string at buffer offset ``off`` (already aligned)."""
    (length,) = _U32.unpack_from(raw, off)
    end = off + 4 + length
    if end > len(raw):
        raise CdrError(f"string of length {length} at offset {off} runs past the end "
                       f"of the {len(raw)}-byte buffer")
    try:
        text = str(raw[off + 4:end - 1], "utf-8") if length else ""
    except UnicodeDecodeError as exc:
        raise CdrError(f"string at offset {off} is not UTF-8: {exc}") from None
    return text, end


def _align(off: int, align: int) -> int:
    """Align buffer offset ``off`` (which counts the 4-byte header) to ``align``."""
    return off + (-(off - 4) % align)


# --------------------------------------------------------------------------- std_msgs

def encode_float64(x: float) -> bytes:
    """std_msgs/msg/Float64."""
    try:
        return _F64_PACK(ENCAPSULATION, x)
    except struct.error as exc:
        raise CdrError(f"{FLOAT64_TYPE}: cannot encode data={x!r}: {exc}") from None


def decode_float64(raw: bytes | memoryview) -> float:
    """``data`` of a std_msgs/msg/Float64."""
    _check_header(raw, FLOAT64_TYPE)
    try:
        return _F64_UNPACK(raw, 4)[0]
    except struct.error as exc:
        raise CdrError(f"{FLOAT64_TYPE}: truncated buffer of {len(raw)} bytes: {exc}") from None


def encode_bool(b: bool) -> bytes:
    """std_msgs/msg/Bool."""
    return _BOOL_TRUE if b else _BOOL_FALSE


def decode_bool(raw: bytes | memoryview) -> bool:
    """``data`` of a std_msgs/msg/Bool."""
    _check_header(raw, BOOL_TYPE)
    if len(raw) < 5:
        raise CdrError(f"{BOOL_TYPE}: truncated buffer of {len(raw)} bytes")
    return raw[4] != 0


# --------------------------------------------------------------------------- Clock

def encode_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/msg/Clock with ``clock`` = ``stamp_ns`` [ns]."""
    sec, nsec = divmod(stamp_ns, _NS)
    try:
        return _CLOCK_PACK(ENCAPSULATION, sec, nsec)
    except struct.error as exc:
        raise _stamp_error(stamp_ns, exc) from None


def decode_clock(raw: bytes | memoryview) -> int:
    """``clock`` of a rosgraph_msgs/msg/Clock [ns]."""
    _check_header(raw, CLOCK_TYPE)
    try:
        sec, nsec = _STAMP.unpack_from(raw, 4)
    except struct.error as exc:
        raise CdrError(f"{CLOCK_TYPE}: truncated buffer of {len(raw)} bytes: {exc}") from None
    return sec * _NS + nsec


# --------------------------------------------------------------------------- header + 2 float64

_HDR2D: dict[str, tuple[Callable[..., bytes], bytes]] = {}


def _hdr2d(frame_id: str) -> tuple[Callable[..., bytes], bytes]:
    """Packer for Header + float64 + float64 (FluidPressure, Temperature)."""
    blob, off = _string(frame_id, 8)
    blob += _pad(off, 8)
    entry = (struct.Struct(f"<4siI{len(blob)}sdd").pack, blob)
    if len(_HDR2D) >= _CACHE_MAX:
        _HDR2D.clear()
    _HDR2D[frame_id] = entry
    return entry


def _encode_hdr2d(msgtype: str, stamp_ns: int, a: float, b: float, frame_id: str) -> bytes:
    try:
        pack, blob = _HDR2D[frame_id]
    except KeyError:
        pack, blob = _hdr2d(frame_id)
    if -_TINY < a < _TINY and a:
        a = 0.0                         # denormals flushed to zero (a drained line reads 0 Pa)
    if -_TINY < b < _TINY and b:
        b = 0.0
    sec, nsec = divmod(stamp_ns, _NS)
    try:
        return pack(ENCAPSULATION, sec, nsec, blob, a, b)
    except struct.error as exc:
        raise CdrError(f"{msgtype}: {_stamp_error(stamp_ns, exc)}") from None


def _decode_hdr2d(raw: bytes | memoryview, msgtype: str) -> tuple[int, float, float]:
    if len(raw) < 4 or raw[0] != 0 or raw[1] != 1:
        _check_header(raw, msgtype)
    try:
        sec, nsec, flen = _STAMP_LEN.unpack_from(raw, 4)
        off = 16 + flen
        off += -(off - 4) % 8
        a, b = _DD.unpack_from(raw, off)
    except (struct.error, IndexError) as exc:
        raise CdrError(f"{msgtype}: truncated buffer of {len(raw)} bytes: {exc}") from None
    return sec * _NS + nsec, a, b


def encode_fluid_pressure(stamp_ns: int, pressure: float, variance: float = 0.0,
                          frame_id: str = "") -> bytes:
    """sensor_msgs/msg/FluidPressure; ``pressure`` [Pa], ``variance`` [Pa²]."""
    return _encode_hdr2d(FLUID_PRESSURE_TYPE, stamp_ns, pressure, variance, frame_id)


def decode_fluid_pressure(raw: bytes | memoryview) -> tuple[int, float, float]:
    """``(stamp_ns, fluid_pressure [Pa], variance)`` of a sensor_msgs/msg/FluidPressure."""
    return _decode_hdr2d(raw, FLUID_PRESSURE_TYPE)


def encode_temperature(stamp_ns: int, temperature: float, variance: float = 0.0,
                       frame_id: str = "") -> bytes:
    """sensor_msgs/msg/Temperature; ``temperature`` [°C], ``variance`` [K²]."""
    return _encode_hdr2d(TEMPERATURE_TYPE, stamp_ns, temperature, variance, frame_id)


def decode_temperature(raw: bytes | memoryview) -> tuple[int, float, float]:
    """``(stamp_ns, temperature [°C], variance)`` of a sensor_msgs/msg/Temperature."""
    return _decode_hdr2d(raw, TEMPERATURE_TYPE)


# --------------------------------------------------------------------------- JointState


def _has_denormal(values: Sequence[float]) -> bool:
    for x in values:
        if -_TINY < x < _TINY and x:
            return True
    return False


def _flush(values: Sequence[float]) -> list[float]:
    """``values`` with denormals as 0.0 (-0.0 and normal values unchanged)."""
    return [0.0 if (-_TINY < x < _TINY and x) else x for x in values]


_Layout = tuple[Callable[..., bytes], bytes, bytes, bytes]
"""Packer and the three constant blobs before position, velocity and effort."""


class JointStateEncoder:
    """sensor_msgs/msg/JointState encoder for a fixed list of joint names.

    The frame id and names are serialized once; :meth:`encode` packs the stamp
    and the three arrays with a single precompiled ``Struct``.  Each of
    ``position``, ``velocity``, ``effort`` must have ``len(names)`` entries or
    be empty (the JointState convention); units are those of the joints
    (rad, rad/s, N·m for the bench).
    """

    def __init__(self, names: Sequence[str], frame_id: str = "") -> None:
        if isinstance(names, str):
            raise CdrError(f"{JOINT_STATE_TYPE}: names must be a sequence of str, "
                           f"got the string {names!r}")
        self.names: tuple[str, ...] = tuple(names)
        self.frame_id = frame_id
        self._n = len(self.names)
        head, off = _string(frame_id, 8)
        head += _pad(off, 4) + _U32.pack(self._n)
        off += len(_pad(off, 4)) + 4
        for name in self.names:
            blob, off = _string(name, off)
            head += blob
        self._head = head
        self._head_end = off
        self._layouts: dict[tuple[int, int, int], _Layout] = {}
        self._full = self._layout(self._n, self._n, self._n)

    def _layout(self, lp: int, lv: int, le: int) -> _Layout:
        off = self._head_end
        fmt = ["<4siI"]
        blobs: list[bytes] = []
        pending = self._head
        for count in (lp, lv, le):
            pad = _pad(off, 4)
            pending += pad + _U32.pack(count)
            off += len(pad) + 4
            if count:
                pad = _pad(off, 8)
                pending += pad
                off += len(pad)
            blobs.append(pending)
            fmt.append(f"{len(pending)}s")
            if count:
                fmt.append(f"{count}d")
                off += 8 * count
            pending = b""
        layout = (struct.Struct("".join(fmt)).pack, blobs[0], blobs[1], blobs[2])
        self._layouts[(lp, lv, le)] = layout
        return layout

    def encode(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float]) -> bytes:
        """Serialized JointState at ``stamp_ns`` [ns]; lists, tuples or numpy arrays."""
        if type(position) is np.ndarray:
            position = position.tolist()
        if type(velocity) is np.ndarray:
            velocity = velocity.tolist()
        if type(effort) is np.ndarray:
            effort = effort.tolist()
        n = self._n
        lp, lv, le = len(position), len(velocity), len(effort)
        if lp == n and lv == n and le == n:
            pack, b0, b1, b2 = self._full
        else:
            for label, count in (("position", lp), ("velocity", lv), ("effort", le)):
                if count not in (0, n):
                    raise CdrError(f"{JOINT_STATE_TYPE}: {label} has {count} values, expected "
                                   f"{n} (one per joint of {list(self.names)}) or 0")
            layout = self._layouts.get((lp, lv, le))
            pack, b0, b1, b2 = layout if layout is not None else self._layout(lp, lv, le)
        if _has_denormal(position) or _has_denormal(velocity) or _has_denormal(effort):
            position, velocity, effort = (_flush(position), _flush(velocity), _flush(effort))
        sec, nsec = divmod(stamp_ns, _NS)
        try:
            return pack(ENCAPSULATION, sec, nsec, b0, *position, b1, *velocity, b2, *effort)
        except struct.error as exc:
            raise CdrError(f"{JOINT_STATE_TYPE}: {_stamp_error(stamp_ns, exc)}") from None


_JS_ENCODERS: dict[tuple[tuple[str, ...], str], JointStateEncoder] = {}


def encode_joint_state(stamp_ns: int, names: Sequence[str], position: Sequence[float],
                       velocity: Sequence[float], effort: Sequence[float],
                       frame_id: str = "") -> bytes:
    """sensor_msgs/msg/JointState; caches a :class:`JointStateEncoder` per names/frame."""
    key = (tuple(names), frame_id)
    enc = _JS_ENCODERS.get(key)
    if enc is None:
        if len(_JS_ENCODERS) >= _CACHE_MAX:
            _JS_ENCODERS.clear()
        enc = _JS_ENCODERS[key] = JointStateEncoder(key[0], frame_id)
    return enc.encode(stamp_ns, position, velocity, effort)


def decode_joint_state(raw: bytes | memoryview
                       ) -> tuple[int, list[str], list[float], list[float], list[float]]:
    """``(stamp_ns, names, position, velocity, effort)`` of a sensor_msgs/msg/JointState."""
    _check_header(raw, JOINT_STATE_TYPE)
    size = len(raw)
    try:
        sec, nsec, flen = _STAMP_LEN.unpack_from(raw, 4)
        off = _align(16 + flen, 4)
        (count,) = _U32.unpack_from(raw, off)
        off += 4
        if 4 * count > size - off:
            raise CdrError(f"{JOINT_STATE_TYPE}: {count} names cannot fit in "
                           f"{size - off} remaining bytes")
        names = []
        for _ in range(count):
            name, off = _read_string(raw, _align(off, 4))
            names.append(name)
        arrays: list[list[float]] = []
        for _ in range(3):
            off = _align(off, 4)
            (count,) = _U32.unpack_from(raw, off)
            off += 4
            if count:
                off = _align(off, 8)
                arrays.append(list(struct.unpack_from(f"<{count}d", raw, off)))
                off += 8 * count
            else:
                arrays.append([])
    except struct.error as exc:
        raise CdrError(f"{JOINT_STATE_TYPE}: truncated buffer of {size} bytes: {exc}") from None
    return sec * _NS + nsec, names, arrays[0], arrays[1], arrays[2]


# --------------------------------------------------------------------------- DiagnosticStatus

def encode_status(name: str, level: int, message: str, hardware_id: str,
                  values: Mapping[str, str]) -> bytes:
    """diagnostic_msgs/msg/DiagnosticStatus; ``values`` become KeyValue pairs in order."""
    if isinstance(level, bool) or not isinstance(level, int) or not 0 <= level <= 255:
        raise CdrError(f"{STATUS_TYPE}: level must be an int in 0..255 (a byte), got {level!r}")
    parts = [ENCAPSULATION, bytes((level,))]
    off = 1
    for label, text in (("name", name), ("message", message), ("hardware_id", hardware_id)):
        if not isinstance(text, str):
            raise CdrError(f"{STATUS_TYPE}: {label} must be a str, got {text!r}")
        blob, off = _string(text, off)
        parts.append(blob)
    parts.append(_pad(off, 4) + _U32.pack(len(values)))
    off += len(_pad(off, 4)) + 4
    for key, value in values.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise CdrError(f"{STATUS_TYPE}: values[{key!r}] must map str to str, "
                           f"got {value!r}")
        for text in (key, value):
            blob, off = _string(text, off)
            parts.append(blob)
    return b"".join(parts)


def decode_status(raw: bytes | memoryview) -> dict[str, Any]:
    """A diagnostic_msgs/msg/DiagnosticStatus as a dict.

    Keys ``level`` (int), ``name``, ``message``, ``hardware_id`` (str) and
    ``values`` (dict str → str; a repeated key keeps its last value).
    """
    _check_header(raw, STATUS_TYPE)
    try:
        level = raw[4]
        off = 5
        texts = []
        for _ in range(3):
            text, off = _read_string(raw, _align(off, 4))
            texts.append(text)
        off = _align(off, 4)
        (count,) = _U32.unpack_from(raw, off)
        off += 4
        if 8 * count > len(raw) - off:
            raise CdrError(f"{STATUS_TYPE}: {count} values cannot fit in "
                           f"{len(raw) - off} remaining bytes")
        values: dict[str, str] = {}
        for _ in range(count):
            key, off = _read_string(raw, _align(off, 4))
            value, off = _read_string(raw, _align(off, 4))
            values[key] = value
    except (struct.error, IndexError) as exc:
        raise CdrError(f"{STATUS_TYPE}: truncated buffer of {len(raw)} bytes: {exc}") from None
    return {"level": level, "name": texts[0], "message": texts[1], "hardware_id": texts[2],
            "values": values}


def encode_image_32fc1(stamp_ns: int, field: Any, frame_id: str = "") -> bytes:
    """``sensor_msgs/Image`` (encoding ``32FC1``, little endian) of a 2-D float array."""
    from .writer import default_typestore
    arr = np.ascontiguousarray(np.asarray(field, dtype="<f4"))
    if arr.ndim != 2:
        raise CdrError(f"an image needs a 2-D array, got shape {arr.shape}")
    ts = default_typestore()
    sec, nsec = _split_stamp(int(stamp_ns))
    msg = ts.types["sensor_msgs/msg/Image"](
        header=ts.types["std_msgs/msg/Header"](
            stamp=ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id),
        height=arr.shape[0], width=arr.shape[1], encoding="32FC1", is_bigendian=0,
        step=4 * arr.shape[1], data=np.frombuffer(arr.tobytes(), dtype=np.uint8))
    return bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/Image"))
