"""Reading signals from any rosbag2 bag into numpy arrays.

Works on bags from :class:`clutch_twin.bag.writer.BagWriter` and from
``ros2 bag record`` (sqlite3 or mcap, metadata versions up to 9, a bag
directory or a single ``.mcap``/``.db3`` file); ``rosbags`` AnyReader opens
them and supplies the message definitions.  mcap files are then scanned
record by record (:func:`clutch_twin.bag.storage.mcap_layout.scan_bag`) (chunked or not, lz4/zstd chunks, CRCs checked), about
three times faster than rosbags' message iterator; sqlite3 (and anything the
scanner does not know) is read by rosbags.

The bench types are decoded fast: when every message of a topic has the same
byte layout (same length, frame id length and joint names — the normal case)
the fields are cut out of one ``(N, size)`` byte matrix with numpy, else each
message goes through :mod:`clutch_twin.bag.messages`; other types (and
big-endian CDR) go through rosbags deserialization.  Times are in seconds.
"""
from __future__ import annotations

import dataclasses
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from clutch_twin.bag import messages as M
from clutch_twin.bag.errors import BagError, BagReadError  # noqa: F401 (re-exported)
from clutch_twin.bag.writer import default_typestore

_U32 = struct.Struct("<I")

JOINT_FIELDS: tuple[str, ...] = ("position", "velocity", "effort")


@dataclass
class TopicData:
    """The messages of one topic as arrays.

    ``t`` is the header stamp [s] for types with a header (the log time if the
    type has none or every stamp is zero), ``log_t`` the time the recorder
    logged the message [s].  ``fields`` by type:

    * JointState: ``position``, ``velocity``, ``effort`` as (N, joints), NaN
      where a message leaves an array empty or lacks a joint; ``names``
      lists the joints (the union over all messages, in order of appearance);
    * FluidPressure: ``fluid_pressure`` [Pa], ``variance``;
    * Temperature: ``temperature`` [°C], ``variance``;
    * Float64, Bool: ``data``;  Clock: ``clock`` [s];
    * DiagnosticStatus: ``messages`` (object array of dicts, see
      :func:`clutch_twin.bag.messages.decode_status`) and ``level``;
    * other types: numeric attributes flattened with dotted names
      (``linear.x``), Time/Duration fields as seconds.
    """

    topic: str
    msgtype: str
    t: np.ndarray
    log_t: np.ndarray
    fields: dict[str, np.ndarray]
    names: list[str] | None = None

    def __len__(self) -> int:
        return len(self.log_t)


def joint(td: TopicData, name: str, field: str) -> np.ndarray:
    """Column ``field`` (position/velocity/effort) of joint ``name`` of a JointState topic."""
    if td.names is None:
        raise BagReadError(f"{td.topic}: type {td.msgtype} has no joints")
    if field not in JOINT_FIELDS:
        raise BagReadError(f"{td.topic}: field {field!r} is not one of {', '.join(JOINT_FIELDS)}")
    try:
        i = td.names.index(name)
    except ValueError:
        raise BagReadError(f"{td.topic}: no joint {name!r}; joints are "
                           f"{', '.join(td.names) or '(none)'}") from None
    return td.fields[field][:, i]


# --------------------------------------------------------------------------- opening

def check_bag_path(path: Path) -> None:
    """BagReadError naming ``path`` unless it looks like a rosbag2 bag (directory, .mcap, .db3)."""
    if not path.exists():
        raise BagReadError(f"{path}: no such bag (neither a bag directory nor a file)")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        raise BagReadError(f"{path}: not a readable rosbag2 bag: metadata.yaml is missing "
                           "(an unfinished recording? `ros2 bag reindex` can recreate it)")
    if path.is_file() and path.suffix not in (".mcap", ".db3"):
        raise BagReadError(f"{path}: not a rosbag2 bag (expected a directory, .mcap or .db3)")


def _open(path: Path) -> Any:
    from rosbags.highlevel import AnyReader

    check_bag_path(path)
    try:
        reader = AnyReader([path], default_typestore=default_typestore())
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated types for bad files
        raise BagReadError(f"{path}: cannot open bag: {exc}") from exc
    return reader


def _select(path: Path, reader: Any, topics: Sequence[str] | None
            ) -> dict[str, tuple[str, str, list[Any]]]:
    """Requested key → (bag topic, msgtype, connections)."""
    by_topic: dict[str, list[Any]] = {}
    for conn in reader.connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    if topics is None:
        wanted = {t: t for t in by_topic}
    else:
        if isinstance(topics, str):
            topics = [topics]
        wanted = {}
        missing = []
        for req in topics:
            if req in by_topic:
                wanted[req] = req
                continue
            matches = [t for t in by_topic if not req.startswith("/") and t.endswith("/" + req)]
            if len(matches) == 1:
                wanted[req] = matches[0]
            else:
                missing.append(req)
        if missing:
            raise BagReadError(f"{path}: topic(s) {', '.join(missing)} not in the bag; it has "
                               f"{', '.join(sorted(by_topic)) or 'no topics'}")
    selection = {}
    for key, topic in wanted.items():
        conns = by_topic[topic]
        types = sorted({c.msgtype for c in conns})
        if len(types) > 1:
            raise BagReadError(f"{path}: topic {topic} is recorded with several types "
                               f"({', '.join(types)}); cannot read it as one signal")
        selection[key] = (topic, types[0], conns)
    return selection


def read_topics(path: Path | str, topics: Sequence[str] | None = None) -> dict[str, TopicData]:
    """Read ``topics`` (all if None) of the bag at ``path``.

    ``topics`` are absolute names, or relative ones (``truth/joint_states``)
    matching exactly one topic's trailing part; the result is keyed by the
    names as given (the bag's names if ``topics`` is None).
    """
    path = Path(path)
    reader = _open(path)
    try:
        selection = _select(path, reader, topics)
        unique: list[tuple[str, str, list[Any]]] = []
        slot_of: dict[str, int] = {}
        for topic, msgtype, conns in selection.values():
            if topic not in slot_of:
                slot_of[topic] = len(unique)
                unique.append((topic, msgtype, conns))
        conn_slot = {id(c): slot_of[topic] for topic, _, conns in unique for c in conns}
        conns = [c for _, _, topic_conns in unique for c in topic_conns]
        scanned = None
        if conns:
            try:
                scanned = _scan_mcap_bag(path, {topic: (msgtype, slot_of[topic])
                                                for topic, msgtype, _ in unique})
            except BagReadError:
                raise
            except Exception:  # anything unexpected: let rosbags read it (and report errors)
                scanned = None
        if scanned is None:
            scanned = ([[] for _ in unique], [[] for _ in unique])
            if conns:
                try:
                    _collect(reader.messages(connections=conns), conn_slot, *scanned)
                except Exception as exc:
                    raise BagReadError(f"{path}: cannot read messages (corrupt or truncated "
                                       f"bag?): {exc}") from exc
        raws, logs = scanned
        decoded = []
        for i, (topic, msgtype, _) in enumerate(unique):
            topic_raws, topic_logs = _in_time_order(raws[i], logs[i])
            decoded.append(_decode_topic(path, reader, topic, msgtype, topic_raws, topic_logs))
        return {key: decoded[slot_of[topic]] for key, (topic, _, _) in selection.items()}
    finally:
        reader.close()


def _in_time_order(raws: list[bytes], logs: list[int]) -> tuple[list[bytes], np.ndarray]:
    log_ns = np.array(logs, dtype=np.int64)
    if len(log_ns) > 1 and bool(np.any(log_ns[1:] < log_ns[:-1])):
        order = np.argsort(log_ns, kind="stable")
        return [raws[i] for i in order], log_ns[order]
    return raws, log_ns


def _collect(messages: Any, conn_slot: dict[int, int], raws: list[list[bytes]],
             logs: list[list[int]]) -> None:
    """Sort rosbags' message stream into per-topic lists (``conn_slot``: id(conn) → slot)."""
    last_conn = None
    raw_list: list[bytes] = []
    log_list: list[int] = []
    for conn, stamp, raw in messages:
        if conn is not last_conn:
            i = conn_slot[id(conn)]
            raw_list, log_list, last_conn = raws[i], logs[i], conn
        raw_list.append(raw)
        log_list.append(stamp)


# --------------------------------------------------------------------------- fast mcap scan

from clutch_twin.bag.storage.mcap_layout import scan_bag as _scan_mcap_bag  # noqa: E402


# --------------------------------------------------------------------------- decoding

def _seconds(ns: np.ndarray) -> np.ndarray:
    ns = np.asarray(ns, dtype=np.int64)
    return (ns // 1_000_000_000).astype(np.float64) + (ns % 1_000_000_000) * 1e-9


def _decode_topic(path: Path, reader: Any, topic: str, msgtype: str, raws: list[bytes],
                  logs: list[int]) -> TopicData:
    log_t = _seconds(np.array(logs, dtype=np.int64))
    decoder = _FAST.get(msgtype)
    try:
        if decoder is not None:
            try:
                stamps, fields, names = decoder(raws)
            except M.CdrError:
                stamps, fields, names = _FALLBACK[msgtype](reader, raws, msgtype)
        else:
            stamps, fields, names = _generic(reader, raws, msgtype)
    except BagReadError:
        raise
    except Exception as exc:
        raise BagReadError(f"{path}: topic {topic} ({msgtype}): cannot decode its messages: "
                           f"{exc}") from exc
    if stamps is None or (len(stamps) and not np.any(stamps)):
        t = log_t.copy()
    else:
        t = _seconds(stamps)
    return TopicData(topic, msgtype, t, log_t, fields, names)


Decoded = tuple["np.ndarray | None", dict[str, np.ndarray], "list[str] | None"]


def _matrix(raws: list[bytes]) -> np.ndarray | None:
    """Messages as an (N, size) uint8 matrix if all have one size and CDR-LE header."""
    if not raws:
        return None
    size = len(raws[0])
    if size < 4 or any(len(r) != size for r in raws):
        return None
    mat = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), size)
    if mat[:, 0].any() or not (mat[:, 1] == 1).all():
        return None
    return mat


def _same(mat: np.ndarray, a: int, b: int) -> bool:
    return a >= b or bool((mat[:, a:b] == mat[0, a:b]).all())


def _f64(mat: np.ndarray, off: int, count: int = 1) -> np.ndarray:
    cols = np.ascontiguousarray(mat[:, off:off + 8 * count])
    out = cols.view("<f8")
    return out.reshape(len(mat)) if count == 1 else out.reshape(len(mat), count)


def _stamps(mat: np.ndarray) -> np.ndarray:
    sec = np.ascontiguousarray(mat[:, 4:8]).view("<i4").reshape(len(mat)).astype(np.int64)
    nsec = np.ascontiguousarray(mat[:, 8:12]).view("<u4").reshape(len(mat)).astype(np.int64)
    return sec * 1_000_000_000 + nsec


def _hdr2d(raws: list[bytes], first: str, decode: Callable[[bytes], tuple[int, float, float]]
           ) -> Decoded:
    mat = _matrix(raws)
    if mat is not None and len(mat[0]) >= 16 and _same(mat, 12, 16):
        (flen,) = _U32.unpack_from(raws[0], 12)
        off = 16 + flen
        off += -(off - 4) % 8
        if off + 16 <= mat.shape[1]:
            return _stamps(mat), {first: _f64(mat, off), "variance": _f64(mat, off + 8)}, None
    if not raws:
        empty = np.zeros(0)
        return np.zeros(0, np.int64), {first: empty, "variance": empty.copy()}, None
    rows = [decode(r) for r in raws]
    stamps, a, b = (np.array(col) for col in zip(*rows))
    return stamps.astype(np.int64), {first: a.astype(np.float64),
                                     "variance": b.astype(np.float64)}, None


def _fast_fluid_pressure(raws: list[bytes]) -> Decoded:
    return _hdr2d(raws, "fluid_pressure", M.decode_fluid_pressure)


def _fast_temperature(raws: list[bytes]) -> Decoded:
    return _hdr2d(raws, "temperature", M.decode_temperature)


def _fast_float64(raws: list[bytes]) -> Decoded:
    mat = _matrix(raws)
    if mat is not None and mat.shape[1] >= 12:
        return None, {"data": _f64(mat, 4)}, None
    return None, {"data": np.array([M.decode_float64(r) for r in raws], dtype=np.float64)}, None


def _fast_bool(raws: list[bytes]) -> Decoded:
    return None, {"data": np.array([M.decode_bool(r) for r in raws], dtype=bool)}, None


def _fast_clock(raws: list[bytes]) -> Decoded:
    mat = _matrix(raws)
    if mat is not None and mat.shape[1] >= 12:
        ns = _stamps(mat)
    else:
        ns = np.array([M.decode_clock(r) for r in raws], dtype=np.int64)
    return None, {"clock": _seconds(ns)}, None


def _fast_status(raws: list[bytes]) -> Decoded:
    return _status_fields([M.decode_status(r) for r in raws])


def _status_fields(rows: list[dict[str, Any]]) -> Decoded:
    msgs = np.empty(len(rows), dtype=object)
    for i, row in enumerate(rows):
        msgs[i] = row
    level = np.array([row["level"] for row in rows], dtype=np.int64)
    return None, {"messages": msgs, "level": level}, None


def _js_layout(raw: bytes) -> tuple[list[str], list[tuple[int, int]], list[int]] | None:
    """Names, (start, end) of the three arrays' data and the ends of the structure
    ranges of one JointState: offsets into the buffer."""
    (flen,) = _U32.unpack_from(raw, 12)
    off = 16 + flen
    frame_end = off
    off += -(off - 4) % 4
    (count,) = _U32.unpack_from(raw, off)
    off += 4
    names = []
    for _ in range(count):
        off += -(off - 4) % 4
        name, off = M._read_string(raw, off)
        names.append(name)
    spans = []
    marks = [frame_end]
    for _ in range(3):
        off += -(off - 4) % 4
        (n,) = _U32.unpack_from(raw, off)
        off += 4
        if n:
            off += -(off - 4) % 8
        if n not in (0, count):
            return None
        spans.append((off, off + 8 * n))
        marks.append(off)
        off += 8 * n
    if off != len(raw):
        return None
    return names, spans, marks


def _fast_joint_state(raws: list[bytes]) -> Decoded:
    mat = _matrix(raws)
    if mat is not None and mat.shape[1] >= 16 and _same(mat, 12, 16):
        try:
            layout = _js_layout(raws[0])
        except (M.CdrError, struct.error):
            layout = None
        if layout is not None:
            names, spans, marks = layout
            # structure bytes: names block, then the count/pad words before each array
            ranges = [(marks[0], marks[1]), (spans[0][1], marks[2]), (spans[1][1], marks[3])]
            if all(_same(mat, a, b) for a, b in ranges):
                n = len(raws)
                fields = {}
                for label, (a, b) in zip(JOINT_FIELDS, spans):
                    if b > a:
                        fields[label] = _f64(mat, a, len(names)).reshape(n, len(names))
                    else:
                        fields[label] = np.full((n, len(names)), np.nan)
                return _stamps(mat), fields, names
    return _joint_rows([M.decode_joint_state(r) for r in raws])


def _joint_rows(rows: list[tuple[int, list[str], list[float], list[float], list[float]]]
                ) -> Decoded:
    names: list[str] = []
    index: dict[str, int] = {}
    for row in rows:
        for name in row[1]:
            if name not in index:
                index[name] = len(names)
                names.append(name)
    n, j = len(rows), len(names)
    fields = {label: np.full((n, j), np.nan) for label in JOINT_FIELDS}
    for i, (_, row_names, *arrays) in enumerate(rows):
        cols = [index[name] for name in row_names]
        for label, values in zip(JOINT_FIELDS, arrays):
            if len(values):
                m = min(len(values), len(cols))
                fields[label][i, cols[:m]] = values[:m]
    stamps = np.array([row[0] for row in rows], dtype=np.int64)
    return stamps, fields, names


_FAST: dict[str, Callable[[list[bytes]], Decoded]] = {
    M.FLUID_PRESSURE_TYPE: _fast_fluid_pressure,
    M.TEMPERATURE_TYPE: _fast_temperature,
    M.FLOAT64_TYPE: _fast_float64,
    M.BOOL_TYPE: _fast_bool,
    M.CLOCK_TYPE: _fast_clock,
    M.JOINT_STATE_TYPE: _fast_joint_state,
    M.STATUS_TYPE: _fast_status,
}


# --------------------------------------------------------------------------- rosbags fallback

def _time_ns(value: Any) -> int:
    return int(value.sec) * 1_000_000_000 + int(value.nanosec)


def _is_time(value: Any) -> bool:
    return getattr(value, "__msgtype__", "") in ("builtin_interfaces/msg/Time",
                                                 "builtin_interfaces/msg/Duration")


def _deser(reader: Any, raws: list[bytes], msgtype: str) -> list[Any]:
    return [reader.deserialize(r, msgtype) for r in raws]


def _fallback_known(reader: Any, raws: list[bytes], msgtype: str) -> Decoded:
    """The bench types through rosbags (e.g. big-endian CDR)."""
    msgs = _deser(reader, raws, msgtype)
    if msgtype == M.JOINT_STATE_TYPE:
        return _joint_rows([(_time_ns(m.header.stamp), list(m.name), list(m.position),
                             list(m.velocity), list(m.effort)) for m in msgs])
    if msgtype == M.STATUS_TYPE:
        return _status_fields([{"level": int(m.level), "name": m.name, "message": m.message,
                                "hardware_id": m.hardware_id,
                                "values": {kv.key: kv.value for kv in m.values}} for m in msgs])
    if msgtype == M.CLOCK_TYPE:
        ns = np.array([_time_ns(m.clock) for m in msgs], dtype=np.int64)
        return None, {"clock": _seconds(ns)}, None
    if msgtype in (M.FLOAT64_TYPE, M.BOOL_TYPE):
        dtype = bool if msgtype == M.BOOL_TYPE else np.float64
        return None, {"data": np.array([m.data for m in msgs], dtype=dtype)}, None
    first = "fluid_pressure" if msgtype == M.FLUID_PRESSURE_TYPE else "temperature"
    stamps = np.array([_time_ns(m.header.stamp) for m in msgs], dtype=np.int64)
    return stamps, {first: np.array([getattr(m, first) for m in msgs], dtype=np.float64),
                    "variance": np.array([m.variance for m in msgs], dtype=np.float64)}, None


_FALLBACK: dict[str, Callable[[Any, list[bytes], str], Decoded]] = {
    t: _fallback_known for t in _FAST}


def _flatten(msg: Any, prefix: str, out: dict[str, Any]) -> None:
    for f in dataclasses.fields(msg):
        value = getattr(msg, f.name)
        key = prefix + f.name
        if isinstance(value, (bool, int, float, np.number, np.bool_)):
            out[key] = value
        elif isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
            out[key] = value
        elif _is_time(value):
            out[key] = _time_ns(value) * 1e-9
        elif dataclasses.is_dataclass(value):
            if getattr(value, "__msgtype__", "") == "std_msgs/msg/Header":
                continue
            _flatten(value, key + ".", out)


def _generic(reader: Any, raws: list[bytes], msgtype: str) -> Decoded:
    msgs = _deser(reader, raws, msgtype)
    rows = []
    stamps = []
    for m in msgs:
        row: dict[str, Any] = {}
        _flatten(m, "", row)
        rows.append(row)
        header = getattr(m, "header", None)
        if header is not None and getattr(header, "__msgtype__", "") == "std_msgs/msg/Header":
            stamps.append(_time_ns(header.stamp))
    fields: dict[str, np.ndarray] = {}
    if rows:
        keys = [k for k in rows[0] if all(k in r for r in rows)]
        for key in keys:
            values = [r[key] for r in rows]
            if isinstance(values[0], np.ndarray):
                if len({v.shape for v in values}) == 1:
                    fields[key] = np.stack(values)
                else:
                    arr = np.empty(len(values), dtype=object)
                    for i, v in enumerate(values):
                        arr[i] = v
                    fields[key] = arr
            else:
                fields[key] = np.array(values)
    has_header = len(stamps) == len(msgs) and len(msgs) > 0
    return (np.array(stamps, dtype=np.int64) if has_header else None), fields, None


# --------------------------------------------------------------------------- Imu (fast path)

def _fast_imu(raws: list[bytes]) -> Decoded:
    """sensor_msgs/Imu of one layout cut out of the byte matrix (same fields as rosbags')."""
    mat = _matrix(raws)
    if mat is None or len(mat[0]) < 16 or not _same(mat, 12, 16):
        raise M.CdrError("sensor_msgs/msg/Imu: messages of several layouts")
    (flen,) = _U32.unpack_from(raws[0], 12)
    off = 16 + flen
    off += -(off - 4) % 8
    if off + 8 * 37 != mat.shape[1]:
        raise M.CdrError("sensor_msgs/msg/Imu: unexpected size")
    fields: dict[str, np.ndarray] = {}
    for name, count in (("orientation", 4), ("orientation_covariance", 9),
                        ("angular_velocity", 3), ("angular_velocity_covariance", 9),
                        ("linear_acceleration", 3), ("linear_acceleration_covariance", 9)):
        block = _f64(mat, off, count)
        off += 8 * count
        if name.endswith("covariance"):
            fields[name] = block
        else:
            for i, axis in enumerate("xyzw"[:count]):
                fields[f"{name}.{axis}"] = np.ascontiguousarray(block[:, i])
    return _stamps(mat), fields, None


_FAST["sensor_msgs/msg/Imu"] = _fast_imu
_FALLBACK["sensor_msgs/msg/Imu"] = _generic
