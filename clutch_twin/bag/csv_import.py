"""Measured bench traces (DAQ CSV exports) into rosbag2 bags with the DESIGN §3 topics.

A CSV export has one time column and any number of signal columns, one row per
sample instant (100 Hz - 10 kHz); optional preamble lines (DAQ name, date, …)
and ``#`` comment lines may precede the column header.  A map YAML says which
column becomes which message field::

    packs: [k1]                      # clutch packs of the bench (names the <k> topics)
    csv:                             # all optional
      delimiter: auto                # ",", ";", "\\t" or auto (most frequent in the header)
      decimal: "."                   # "," for decimal commas (delimiter must then differ)
      skip_lines: 0                  # preamble lines before the header, skipped unread
      comment: "#"                   # lines starting with this are ignored ("" = none)
    time: {column: t_ms, unit: ms, offset: 0.0}   # unit s|ms|us|ns, offset [s] added after
    frame_id: ""                     # header.frame_id of every message
    columns:
      n_in_rpm:   {topic: sensors/torque_speed/input, field: velocity,
                   scale: 0.10471975511965977}    # r/min -> rad/s
      p_k1_bar:   {topic: sensors/pressure/k1, scale: 1.0e5}       # bar -> Pa
      T_k1_kNm:   {topic: truth/joint_states, joint: k1, field: effort, scale: 1000.0}

``value_SI = raw*scale + offset``.  Every column mapped to the same topic is
combined into one message per CSV row, stamped (header and log time) with the
row's time.  JointState messages carry every joint of the topic — for
``truth/joint_states`` all of :func:`~clutch_twin.bag.topics.truth_joint_names`,
for a torque/speed sensor its one joint (``joint`` in the map, default
``input_shaft``/``output_shaft``) — and position, velocity and effort; joints
and fields no column fills are NaN.  ``variance`` of FluidPressure/Temperature
is 0 unless a column maps to it.  Values may be ``nan``; empty cells are errors.

Errors raise :class:`CsvImportError` (file, line, column and reason) or its
subclass :class:`CsvMapError` (map file, key and reason).
"""
from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import yaml

from clutch_twin.bag import messages
from clutch_twin.bag.topics import (
    BOOL_TYPE,
    FLOAT64_TYPE,
    FLUID_PRESSURE_TYPE,
    JOINT_STATE_TYPE,
    SHAFT_JOINTS,
    TEMPERATURE_TYPE,
    TRUTH_JOINTS,
    bench_topics,
    full_name,
    torque_speed_topic,
    truth_joint_names,
)
from clutch_twin.bag.writer import BagWriter
from clutch_twin.progress import progress

TIME_UNITS: dict[str, float] = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
"""Factor from each accepted time unit to seconds."""

JOINT_FIELDS: tuple[str, ...] = ("position", "velocity", "effort")

#: Message fields a column may fill, per message type (first = default when ``field`` is omitted).
FIELDS: dict[str, tuple[str, ...]] = {
    JOINT_STATE_TYPE: JOINT_FIELDS,
    FLUID_PRESSURE_TYPE: ("fluid_pressure", "variance"),
    TEMPERATURE_TYPE: ("temperature", "variance"),
    FLOAT64_TYPE: ("data",),
    BOOL_TYPE: ("data",),
}

#: Default joint name of the single-joint torque/speed sensor topics.
SENSOR_JOINTS: dict[str, str] = {torque_speed_topic(side): j for side, j in SHAFT_JOINTS.items()}

_DELIMITERS = (",", ";", "\t")


class CsvImportError(ValueError):
    """A CSV export cannot be imported; names the file, line, column and reason."""

    def __init__(self, path: str | Path, reason: str, *, line: int | None = None,
                 column: str | None = None) -> None:
        where = str(path) + (f":{line}" if line is not None else "")
        col = f": column {column!r}" if column is not None else ""
        super().__init__(f"{where}{col}: {reason}")
        self.path = str(path)
        self.line = line
        self.column = column
        self.reason = reason


class CsvMapError(CsvImportError):
    """The map YAML is invalid; names the map file and the key."""

    def __init__(self, path: str | Path, key: str, reason: str) -> None:
        ValueError.__init__(self, f"{path}: {key}: {reason}")
        self.path = str(path)
        self.line = None
        self.column = None
        self.key = key
        self.reason = reason


@dataclass(frozen=True)
class ColumnMap:
    """One CSV column → one message field.  ``joint`` only for JointState topics."""

    column: str
    topic: str
    msgtype: str
    field: str
    joint: str | None = None
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class CsvMap:
    """A parsed and validated map YAML (see the module docstring)."""

    path: str
    packs: tuple[str, ...]
    time_column: str
    time_unit: str = "s"
    time_offset: float = 0.0
    delimiter: str | None = None          # None = auto-detect
    decimal: str = "."
    skip_lines: int = 0
    comment: str = "#"
    frame_id: str = ""
    columns: tuple[ColumnMap, ...] = ()

    def topic_joints(self, topic: str) -> list[str]:
        """Joint names of JointState topic ``topic`` in the imported messages."""
        if topic == TRUTH_JOINTS:
            return truth_joint_names(self.packs)
        names = [c.joint for c in self.columns if c.topic == topic and c.joint is not None]
        return [names[0]] if names else [SENSOR_JOINTS.get(topic, topic.rsplit("/", 1)[-1])]


@dataclass(frozen=True)
class ImportSummary:
    """What :func:`import_csv` wrote.  Times [s] on the bag's time base."""

    out: Path
    storage: str
    rows: int
    t_start: float
    t_end: float
    rate_hz: float
    messages: dict[str, int] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)

    def describe(self) -> str:
        lines = [f"wrote {self.out} ({self.storage}): {self.rows} rows, "
                 f"{self.t_start:.6g} … {self.t_end:.6g} s, {self.rate_hz:.6g} Hz"]
        lines += [f"  {full_name(t)}: {n} messages" for t, n in self.messages.items()]
        return "\n".join(lines)


# --------------------------------------------------------------------------- map

def _number(path: str, key: str, value: Any) -> float:
    # PyYAML (YAML 1.1) reads 1.0e5 (no exponent sign) as a string: accept numeric strings.
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CsvMapError(path, key, f"must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise CsvMapError(path, key, f"must be finite, got {value!r}")
    return v


def _string(path: str, key: str, value: Any) -> str:
    if not isinstance(value, str):
        raise CsvMapError(path, key, f"must be a string, got {value!r}")
    return value


def _unknown_keys(path: str, prefix: str, data: dict, allowed: Sequence[str]) -> None:
    for k in data:
        if k not in allowed:
            raise CsvMapError(path, f"{prefix}{k}", f"unknown key (allowed: {', '.join(allowed)})")


def read_map_yaml(map_path: str | Path) -> Any:
    """The parsed YAML of a map file; :class:`CsvMapError` if unreadable or not YAML."""
    path = str(map_path)
    try:
        text = Path(map_path).read_text(encoding="utf-8")
    except OSError as exc:
        raise CsvMapError(path, "(file)", f"cannot read: {exc.strerror or exc}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "(file)"
        raise CsvMapError(path, where, f"not valid YAML: {getattr(exc, 'problem', exc)}") from None


def load_map(map_path: str | Path) -> CsvMap:
    """Read and validate a map YAML; raises :class:`CsvMapError`."""
    return parse_map(read_map_yaml(map_path), str(map_path))


def parse_map(data: Any, path: str, *, section: str = "columns") -> CsvMap:
    """Validate the map ``data`` read from ``path``; ``section`` names the signal mapping
    (``columns`` for CSV, ``channels`` for MDF4 via :mod:`clutch_twin.bag.mdf4`)."""
    if not isinstance(data, dict):
        raise CsvMapError(path, "(top level)", f"must be a mapping with packs, time and {section}")
    _unknown_keys(path, "", data, ("packs", "csv", "time", "frame_id", section))

    packs_raw = data.get("packs")
    if packs_raw is None:
        raise CsvMapError(path, "packs", "missing (list of clutch pack names, e.g. [k1])")
    try:
        packs = tuple(truth_joint_names(packs_raw)[4:])
    except (ValueError, TypeError) as exc:
        raise CsvMapError(path, "packs", str(exc)) from None

    csv_opts = data.get("csv") or {}
    if not isinstance(csv_opts, dict):
        raise CsvMapError(path, "csv", "must be a mapping")
    _unknown_keys(path, "csv.", csv_opts, ("delimiter", "decimal", "skip_lines", "comment"))
    delim = csv_opts.get("delimiter", "auto")
    delim = _string(path, "csv.delimiter", delim)
    delim = {"tab": "\t", "\\t": "\t"}.get(delim, delim)
    if delim != "auto" and delim not in _DELIMITERS:
        raise CsvMapError(path, "csv.delimiter", f"must be ',', ';', tab or auto, got {delim!r}")
    decimal = _string(path, "csv.decimal", csv_opts.get("decimal", "."))
    if decimal not in (".", ","):
        raise CsvMapError(path, "csv.decimal", f"must be '.' or ',', got {decimal!r}")
    if decimal == "," and delim == ",":
        raise CsvMapError(path, "csv.decimal", "decimal comma needs a delimiter other than ','")
    skip = csv_opts.get("skip_lines", 0)
    if isinstance(skip, bool) or not isinstance(skip, int) or skip < 0:
        raise CsvMapError(path, "csv.skip_lines", f"must be an integer >= 0, got {skip!r}")
    comment = csv_opts.get("comment", "#")
    comment = "" if comment is None else _string(path, "csv.comment", comment)

    tmap = data.get("time")
    if not isinstance(tmap, dict):
        raise CsvMapError(path, "time", "missing or not a mapping ({column, unit, offset})")
    _unknown_keys(path, "time.", tmap, ("column", "unit", "offset"))
    if "column" not in tmap:
        raise CsvMapError(path, "time.column", "missing (name of the time column)")
    tcol = _string(path, "time.column", tmap["column"])
    tunit = _string(path, "time.unit", tmap.get("unit", "s"))
    if tunit not in TIME_UNITS:
        raise CsvMapError(path, "time.unit",
                          f"must be one of {', '.join(TIME_UNITS)}, got {tunit!r}")
    toff = _number(path, "time.offset", tmap.get("offset", 0.0))
    frame_id = _string(path, "frame_id", data.get("frame_id", ""))

    cols_raw = data.get(section)
    if not isinstance(cols_raw, dict) or not cols_raw:
        raise CsvMapError(path, section,
                          "missing or empty (mapping of signal name to topic/field)")
    types = {t.name: t.msgtype for t in bench_topics(packs)}
    truth_joints = truth_joint_names(packs)
    columns: list[ColumnMap] = []
    targets: dict[tuple[str, str | None, str], str] = {}
    sensor_joint: dict[str, str] = {}
    for name, spec in cols_raw.items():
        key = f"{section}.{name}"
        name = str(name)
        if name == tcol:
            raise CsvMapError(path, key, "is the time column; it cannot also be a signal")
        if not isinstance(spec, dict):
            raise CsvMapError(path, key,
                              "must be a mapping {topic, field, joint?, scale?, offset?}")
        _unknown_keys(path, f"{key}.", spec, ("topic", "field", "joint", "scale", "offset"))
        if "topic" not in spec:
            raise CsvMapError(path, f"{key}.topic", "missing")
        topic = _string(path, f"{key}.topic", spec["topic"]).strip()
        prefix = "/bench/"
        if topic.startswith(prefix):
            topic = topic[len(prefix):]
        if topic not in types:
            raise CsvMapError(path, f"{key}.topic",
                              f"unknown topic {topic!r} for packs {list(packs)} "
                              "(DESIGN §3 topics, relative to /bench)")
        msgtype = types[topic]
        if msgtype not in FIELDS:
            raise CsvMapError(path, f"{key}.topic",
                              f"{topic} ({msgtype}) cannot be imported from a CSV")
        allowed = FIELDS[msgtype]
        if "field" in spec:
            fld = _string(path, f"{key}.field", spec["field"])
        elif msgtype == JOINT_STATE_TYPE:
            raise CsvMapError(path, f"{key}.field",
                              f"missing: one of {', '.join(allowed)} for {topic}")
        else:
            fld = allowed[0]
        if fld not in allowed:
            raise CsvMapError(path, f"{key}.field",
                              f"unknown field {fld!r} for {topic} ({msgtype}); "
                              f"one of {', '.join(allowed)}")
        joint: str | None = None
        if msgtype == JOINT_STATE_TYPE:
            if topic == TRUTH_JOINTS:
                if "joint" not in spec:
                    raise CsvMapError(path, f"{key}.joint",
                                      f"missing: one of {', '.join(truth_joints)}")
                joint = _string(path, f"{key}.joint", spec["joint"])
                if joint not in truth_joints:
                    raise CsvMapError(path, f"{key}.joint",
                                      f"unknown joint {joint!r}; one of {', '.join(truth_joints)}")
            else:
                joint = _string(path, f"{key}.joint",
                                spec.get("joint", SENSOR_JOINTS.get(topic, "")))
                other = sensor_joint.setdefault(topic, joint)
                if other != joint:
                    raise CsvMapError(path, f"{key}.joint",
                                      f"{topic} carries one joint; {other!r} is already "
                                      f"mapped, got {joint!r}")
        elif "joint" in spec:
            raise CsvMapError(path, f"{key}.joint", f"{topic} ({msgtype}) has no joints")
        target = (topic, joint, fld)
        if target in targets:
            raise CsvMapError(path, key, f"same target as {section}.{targets[target]} "
                                         f"({topic}{' ' + joint if joint else ''} {fld})")
        targets[target] = name
        columns.append(ColumnMap(
            column=name, topic=topic, msgtype=msgtype, field=fld, joint=joint,
            scale=_number(path, f"{key}.scale", spec.get("scale", 1.0)),
            offset=_number(path, f"{key}.offset", spec.get("offset", 0.0))))
    return CsvMap(path=path, packs=packs, time_column=tcol, time_unit=tunit, time_offset=toff,
                  delimiter=None if delim == "auto" else delim, decimal=decimal, skip_lines=skip,
                  comment=comment, frame_id=frame_id, columns=tuple(columns))


# --------------------------------------------------------------------------- CSV parsing

@dataclass(frozen=True)
class CsvTable:
    """The parsed numeric columns of a CSV file.

    ``values`` has one column per requested name (file order of the request);
    ``lines`` is the 1-based file line of each row.
    """

    path: str
    header: tuple[str, ...]
    delimiter: str
    names: tuple[str, ...]
    values: np.ndarray
    lines: np.ndarray


def _clean(name: str) -> str:
    return name.strip().strip('"').strip("'").strip()


def _locate_bad_value(path: str, rows: list[str], lines: list[int], delim: str, decimal: str,
                      cols: list[int], header: Sequence[str], width: int) -> CsvImportError:
    """Find the first bad cell by a slow row-by-row pass (only after the fast parse failed)."""
    for row, line in zip(rows, lines):
        cells = row.split(delim)
        if len(cells) != width:
            return CsvImportError(path, f"row has {len(cells)} fields, the header has {width}",
                                  line=line)
        for j in cols:
            cell = cells[j].strip()
            if decimal == ",":
                cell = cell.replace(",", ".")
            try:
                float(cell)
            except ValueError:
                shown = cell if cell else "(empty)"
                return CsvImportError(path, f"cannot parse {shown!r} as a number", line=line,
                                      column=header[j])
    return CsvImportError(path, "cannot parse the data rows as numbers")


def read_csv_columns(csv_path: str | Path, names: Sequence[str], *, delimiter: str | None = None,
                     decimal: str = ".", skip_lines: int = 0, comment: str = "#") -> CsvTable:
    """Parse the named columns of a DAQ CSV export as float64.

    The header is the first line after ``skip_lines`` lines that is neither
    blank nor a comment; blank and comment lines among the data are skipped.
    ``delimiter=None`` picks the most frequent of ``,`` ``;`` tab in the header.
    Raises :class:`CsvImportError` for missing columns, bad cells, ragged rows
    and files without data rows.
    """
    path = str(csv_path)
    try:
        with open(csv_path, encoding="utf-8-sig", newline="") as fh:
            text = fh.read()
    except OSError as exc:
        raise CsvImportError(path, f"cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise CsvImportError(path, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    all_lines = text.splitlines()
    i = skip_lines
    n_all = len(all_lines)

    def ignorable(s: str) -> bool:
        st = s.strip()
        return not st or (bool(comment) and st.startswith(comment))

    while i < n_all and ignorable(all_lines[i]):
        i += 1
    if i >= n_all:
        raise CsvImportError(path, "no column header found (file empty or only comments)")
    header_line = all_lines[i]
    if delimiter is None:
        counts = [header_line.count(d) for d in _DELIMITERS]
        delimiter = _DELIMITERS[int(np.argmax(counts))] if max(counts) > 0 else ","
    if decimal == "," and delimiter == ",":
        raise CsvImportError(path, "decimal comma with ',' as delimiter: "
                                   "set csv.delimiter in the map", line=i + 1)
    header = tuple(_clean(h) for h in header_line.split(delimiter))
    width = len(header)
    cols: list[int] = []
    for name in names:
        hits = [j for j, h in enumerate(header) if h == name]
        if not hits:
            raise CsvImportError(path, f"column {name!r} named in the map is not in the header "
                                       f"(line {i + 1}: {', '.join(header)})", line=i + 1)
        if len(hits) > 1:
            raise CsvImportError(path, f"column {name!r} appears {len(hits)} times in the header",
                                 line=i + 1)
        cols.append(hits[0])
    first = i + 1
    data = all_lines[first:]
    if comment:
        keep = [k for k, s in enumerate(data) if s.strip() and not s.lstrip().startswith(comment)]
    else:
        keep = [k for k, s in enumerate(data) if s.strip()]
    if len(keep) == len(data):
        rows = data
        line_no = np.arange(first + 1, first + 1 + len(data), dtype=np.int64)
    else:
        rows = [data[k] for k in keep]
        line_no = np.asarray(keep, dtype=np.int64) + first + 1
    if not rows:
        raise CsvImportError(path, "no data rows after the header", line=first)
    parse_rows = [r.replace(",", ".") for r in rows] if decimal == "," else rows
    try:
        values = np.loadtxt(parse_rows, delimiter=delimiter, usecols=cols, dtype=np.float64,
                            ndmin=2, comments=None)
        ragged = np.flatnonzero(np.fromiter((r.count(delimiter) for r in rows), dtype=np.int64,
                                            count=len(rows)) != width - 1)
        if ragged.size:
            raise ValueError("ragged")
    except ValueError:
        raise _locate_bad_value(path, rows, line_no.tolist(), delimiter, decimal, cols, header,
                                width) from None
    return CsvTable(path=path, header=header, delimiter=delimiter, names=tuple(names),
                    values=values, lines=line_no)


# --------------------------------------------------------------------------- import

_BLOCK = 8192
"""Rows encoded per block (bounds the memory of encoded messages held at once)."""


def _block_encoder(topic: str, msgtype: str, cmap: CsvMap, cols: list[ColumnMap],
                   values: dict[str, np.ndarray], n: int
                   ) -> Callable[[list[int], int, int], list[bytes]]:
    """``encode(stamps, lo, hi)``: the messages of rows ``lo:hi`` of one topic (H2's encoders)."""
    frame = cmap.frame_id
    if msgtype == JOINT_STATE_TYPE:
        joints = cmap.topic_joints(topic)
        arrays = {f: np.full((n, len(joints)), np.nan) for f in JOINT_FIELDS}
        for c in cols:
            arrays[c.field][:, joints.index(c.joint)] = values[c.column]
        pos, vel, eff = (arrays[f] for f in JOINT_FIELDS)
        js = messages.JointStateEncoder(joints, frame_id=frame).encode
        return lambda st, lo, hi: [js(s, p, v, e) for s, p, v, e in
                                   zip(st, pos[lo:hi].tolist(), vel[lo:hi].tolist(),
                                       eff[lo:hi].tolist())]
    by_field = {c.field: values[c.column] for c in cols}
    if msgtype in (FLUID_PRESSURE_TYPE, TEMPERATURE_TYPE):
        main = by_field.get(FIELDS[msgtype][0], np.full(n, np.nan))
        var = by_field.get("variance", np.zeros(n))
        fn = (messages.encode_fluid_pressure if msgtype == FLUID_PRESSURE_TYPE
              else messages.encode_temperature)
        return lambda st, lo, hi: [fn(s, x, v, frame) for s, x, v in
                                   zip(st, main[lo:hi].tolist(), var[lo:hi].tolist())]
    data = by_field["data"]
    if msgtype == BOOL_TYPE:
        flags = (np.nan_to_num(data) != 0.0).tolist()
        enc_b = messages.encode_bool
        return lambda st, lo, hi: [enc_b(f) for f in flags[lo:hi]]
    f64 = messages.encode_float64
    return lambda st, lo, hi: [f64(x) for x in data[lo:hi].tolist()]


def _write_rows(write: Callable[[Any, int, bytes], None],
                sinks: list[tuple[Any, Callable[[list[int], int, int], list[bytes]]]],
                stamps: list[int], n: int, quiet: bool = False) -> None:
    """Encode block by block and write row by row, so the bag is in time order."""
    bar = progress(total=n, desc="import-csv", unit="row", quiet=quiet, delay=1.0)
    for lo in range(0, n, _BLOCK):
        bar.update(min(_BLOCK, n - lo))
        hi = min(n, lo + _BLOCK)
        st = stamps[lo:hi]
        blocks = [(h, encode(st, lo, hi)) for h, encode in sinks]
        for j, s in enumerate(st):
            for h, blk in blocks:
                write(h, s, blk[j])
    bar.close()


def import_csv(csv_path: str | Path, map_path: str | Path, out: str | Path, storage: str = "mcap",
               force: bool = False, quiet: bool = False) -> ImportSummary:
    """Convert a bench DAQ CSV export into a bag at ``out`` (see module docstring).

    Raises :class:`CsvImportError`/:class:`CsvMapError` for bad input (nothing
    is written then), and the writer's ``BagExistsError`` if ``out`` exists
    and not ``force``.
    """
    cmap = load_map(map_path)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    names = [cmap.time_column] + [c.column for c in cmap.columns]
    table = read_csv_columns(csv_path, names, delimiter=cmap.delimiter, decimal=cmap.decimal,
                             skip_lines=cmap.skip_lines, comment=cmap.comment)
    timings["parse"] = time.perf_counter() - t0
    path = table.path
    raw_t = table.values[:, 0]
    bad = np.flatnonzero(~np.isfinite(raw_t))
    if bad.size:
        raise CsvImportError(path, f"time value {raw_t[bad[0]]!r} is not finite",
                             line=int(table.lines[bad[0]]), column=cmap.time_column)
    t = raw_t * TIME_UNITS[cmap.time_unit] + cmap.time_offset
    back = np.flatnonzero(np.diff(t) <= 0.0)
    if back.size:
        k = int(back[0]) + 1
        raise CsvImportError(
            path, f"time is not increasing: {raw_t[k]!r} {cmap.time_unit} after {raw_t[k - 1]!r} "
                  f"{cmap.time_unit} (line {int(table.lines[k - 1])})",
            line=int(table.lines[k]), column=cmap.time_column)
    if t[0] < 0.0:
        raise CsvImportError(path, f"time {t[0]:.9g} s is before 0 (bag stamps cannot be negative; "
                                   "set time.offset in the map)", line=int(table.lines[0]),
                             column=cmap.time_column)
    if t[-1] >= 2.0 ** 31:
        raise CsvImportError(path, f"time {t[-1]:.9g} s is beyond the int32 seconds of a ROS stamp",
                             line=int(table.lines[-1]), column=cmap.time_column)
    stamps = np.rint(t * 1e9).astype(np.int64)
    if np.any(np.diff(stamps) <= 0):
        k = int(np.flatnonzero(np.diff(stamps) <= 0)[0]) + 1
        raise CsvImportError(path, "time step below 1 ns", line=int(table.lines[k]),
                             column=cmap.time_column)
    values = {c.column: table.values[:, j + 1] * c.scale + c.offset
              for j, c in enumerate(cmap.columns)}
    n = t.size

    topics: dict[str, list[ColumnMap]] = {}
    for c in cmap.columns:
        topics.setdefault(c.topic, []).append(c)
    t1 = time.perf_counter()
    stamp_list = stamps.tolist()
    with BagWriter(out, storage=storage, force=force) as writer:
        sinks = [(writer.add_topic(full_name(topic), cols[0].msgtype),
                  _block_encoder(topic, cols[0].msgtype, cmap, cols, values, n))
                 for topic, cols in topics.items()]
        write = writer.write
        # Millions of short-lived messages: the cyclic GC would only rescan the
        # caller's objects over and over; nothing here creates cycles.
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            _write_rows(write, sinks, stamp_list, n, quiet)
        finally:
            if gc_was_enabled:
                gc.enable()
    counts = {topic: n for topic in topics}
    timings["write"] = time.perf_counter() - t1
    rate = (n - 1) / (t[-1] - t[0]) if n > 1 else 0.0
    return ImportSummary(out=Path(out), storage=storage, rows=n, t_start=float(t[0]),
                         t_end=float(t[-1]), rate_hz=float(rate), messages=counts, seconds=timings)
