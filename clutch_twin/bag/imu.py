"""sensor_msgs/msg/Imu CDR (little endian) encoded and decoded in blocks with numpy.

The centrifugal dyno's accelerometers publish at 5120 Hz in-process, so their
messages are built as one ``(N, size)`` byte matrix (for
:meth:`clutch_twin.bag.writer.BagWriter.write_block`) rather than one by one.
Layout (offsets from the start of the CDR body, after the 4-byte encapsulation
header): stamp sec/nanosec, frame_id (uint32 length incl. NUL, chars), pad to
8, then 37 float64: orientation (4), orientation_covariance (9),
angular_velocity (3), its covariance (9), linear_acceleration (3), its
covariance (9).  A single-axis accelerometer fills ``linear_acceleration.z``
(its own sensing axis, frame ``frame_id``); orientation and angular velocity
are marked unknown (covariance[0] = -1, REP 145).
"""
from __future__ import annotations

import functools
import struct

import numpy as np

__all__ = ["IMU_TYPE", "imu_size", "encode_imu_block", "decode_imu_block"]

IMU_TYPE = "sensor_msgs/msg/Imu"
_ENCAP = b"\x00\x01\x00\x00"
_N_DOUBLES = 37
_ACC = 4 + 9 + 3 + 9        # index of linear_acceleration.x among the doubles


def _layout(frame_id: str) -> tuple[bytes, int]:
    name = frame_id.encode() + b"\x00"
    head = struct.pack("<I", len(name)) + name
    body = 8 + len(head)
    pad = (-body) % 8
    return head + b"\x00" * pad, 4 + body + pad


def imu_size(frame_id: str) -> int:
    """Serialized size [bytes] of one Imu message with ``frame_id``."""
    return _layout(frame_id)[1] + 8 * _N_DOUBLES


@functools.lru_cache(maxsize=32)
def _template(frame_id: str, variance: float) -> tuple[np.ndarray, int]:
    """One message's bytes with stamp 0 and zero acceleration, and the doubles' offset."""
    head, off = _layout(frame_id)
    doubles = np.zeros(_N_DOUBLES, dtype="<f8")
    doubles[4] = -1.0                         # orientation unknown
    doubles[4 + 9 + 3] = -1.0                 # angular velocity unknown
    for i in (0, 4, 8):
        doubles[_ACC + 3 + i] = variance
    row = np.frombuffer(_ENCAP + b"\x00" * 8 + head + doubles.tobytes(), dtype=np.uint8).copy()
    row.flags.writeable = False
    return row, off


def encode_imu_block(stamps_ns: np.ndarray, accel: np.ndarray, frame_id: str,
                     variance: float = 0.0) -> np.ndarray:
    """``(N, size)`` uint8 rows of Imu messages with ``linear_acceleration = (0, 0, accel)``.

    ``stamps_ns`` [ns] (N,), ``accel`` [m/s^2] (N,) or (N, 3) for x, y, z;
    ``variance`` [(m/s^2)^2] goes on the diagonal of the linear covariance.  One byte
    template per frame id and variance; only the stamps and accelerations are filled in.
    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    acc = np.asarray(accel, dtype="<f8")
    n = len(stamps)
    row, off = _template(frame_id, float(variance))
    out = np.empty((n, len(row)), dtype=np.uint8)
    out[:] = row
    sec, nsec = np.divmod(stamps, 1_000_000_000)
    out[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(n, 4)
    out[:, 8:12] = nsec.astype("<u4").view(np.uint8).reshape(n, 4)
    a = off + 8 * _ACC
    if acc.ndim == 1:
        out[:, a + 16:a + 24] = np.ascontiguousarray(acc).view(np.uint8).reshape(n, 8)
    else:
        out[:, a:a + 24] = np.ascontiguousarray(acc).view(np.uint8).reshape(n, 24)
    return out


def decode_imu_block(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(stamps_ns (N,), linear_acceleration (N, 3))`` of same-layout Imu rows."""
    rows = np.ascontiguousarray(rows, dtype=np.uint8)
    n = rows.shape[0]
    sec = rows[:, 4:8].copy().view("<i4").reshape(n).astype(np.int64)
    nsec = rows[:, 8:12].copy().view("<u4").reshape(n).astype(np.int64)
    flen = int(rows[0, 12:16].copy().view("<u4")[0]) if n else 0
    off = 4 + 8 + 4 + flen
    off += (-(off - 4)) % 8
    acc = rows[:, off + 8 * _ACC: off + 8 * (_ACC + 3)].copy().view("<f8").reshape(n, 3)
    return sec * 1_000_000_000 + nsec, acc
