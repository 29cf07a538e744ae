"""ASAM MDF4 measurement files in and out (asammdf).

**Import** (:func:`import_mdf`): a map YAML with the semantics of
``import-csv`` (:mod:`clutch_twin.bag.csv_import`), ``channels`` in place of
``columns`` and no ``csv`` section::

    packs: [k1]
    time: {offset: 0.0}            # [s] added to every channel's time (optional)
    frame_id: ""
    channels:
      n_in:  {topic: sensors/torque_speed/input, field: velocity, unit: rpm}  # r/min -> rad/s
      p_k1:  {topic: sensors/pressure/k1, unit: bar}                          # bar -> Pa
      T_oil: {topic: sensors/temperature/k1, group: slow, scale: 1.0}         # group: index or name

Per channel: ``topic``, ``field``, ``joint`` as for CSV; ``group`` (the data
group's index, or its acquisition name or comment) picks the channel when the
name occurs in several groups; ``unit``, when given, must equal the unit stored
in the file (else an error naming the channel) and, without ``scale``/``offset``,
converts by :data:`UNITS` to the topic's SI unit.  ``value_SI = value·scale +
offset`` applied to the physical values (asammdf applies the file's own raw →
physical conversions first).

Time bases: every channel keeps its own master time (its data group's raster):
a topic fed by one channel, or by channels of one group, gets exactly those
samples.  Only where one topic combines channels with different time bases
are they resampled, by this method: the topic's time base is that of its
channel with the most samples (the first in the map on a tie); the other
channels are linearly interpolated onto it inside their own time span and are
NaN outside it (never extrapolated).

**Export** (:func:`export_mdf`): one data group per topic with the topic's
header stamps as master time [s] and one channel per numeric field, named
``<topic>.<field>`` (``<topic>.<joint>.<field>`` for JointState), topic
relative to ``/bench``, SI units.  :func:`export_map` writes the map that
imports such a file back.

Errors: :class:`MdfError` (file, channel and reason); map errors are
:class:`~clutch_twin.bag.csv_import.CsvMapError` (map file, key and reason).
"""
from __future__ import annotations

import gc
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from clutch_twin.bag.csv_import import (
    ColumnMap,
    CsvImportError,
    CsvMap,
    CsvMapError,
    _block_encoder,
    _unknown_keys,
    parse_map,
    read_map_yaml,
)
from clutch_twin.bag.topics import NAMESPACE, full_name
from clutch_twin.bag.writer import BagWriter
from clutch_twin.progress import progress

#: Unit spelled in a file → (scale, offset) to the SI unit of DESIGN §3 (°C for temperatures).
UNITS: dict[str, tuple[float, float]] = {
    "rad/s": (1.0, 0.0), "rpm": (math.pi / 30, 0.0), "r/min": (math.pi / 30, 0.0),
    "1/min": (math.pi / 30, 0.0), "U/min": (math.pi / 30, 0.0),
    "Pa": (1.0, 0.0), "kPa": (1e3, 0.0), "MPa": (1e6, 0.0), "bar": (1e5, 0.0),
    "mbar": (1e2, 0.0), "psi": (6894.757293168, 0.0),
    "N·m": (1.0, 0.0), "Nm": (1.0, 0.0), "N.m": (1.0, 0.0), "N m": (1.0, 0.0),
    "kN·m": (1e3, 0.0), "kNm": (1e3, 0.0), "kN.m": (1e3, 0.0),
    "°C": (1.0, 0.0), "degC": (1.0, 0.0), "C": (1.0, 0.0), "K": (1.0, -273.15),
    "N": (1.0, 0.0), "kN": (1e3, 0.0), "m/s²": (1.0, 0.0), "m/s^2": (1.0, 0.0),
    "g": (9.80665, 0.0), "A": (1.0, 0.0), "mA": (1e-3, 0.0), "rad": (1.0, 0.0),
    "deg": (math.pi / 180, 0.0), "m": (1.0, 0.0), "mm": (1e-3, 0.0), "um": (1e-6, 0.0),
    "µm": (1e-6, 0.0), "-": (1.0, 0.0), "": (1.0, 0.0), "%": (0.01, 0.0), "s": (1.0, 0.0),
}

_CHANNEL_KEYS = ("topic", "field", "joint", "scale", "offset", "group", "unit")


class MdfError(CsvImportError):
    """An MDF4 file cannot be imported or written; names the file, channel and reason."""

    def __init__(self, path: str | Path, reason: str, *, channel: str | None = None) -> None:
        ValueError.__init__(self, f"{path}" + (f": channel {channel!r}" if channel else "")
                            + f": {reason}")
        self.path = str(path)
        self.line = None
        self.column = channel
        self.reason = reason


@dataclass(frozen=True)
class MdfMap:
    """A validated MDF4 map: the CSV map's columns plus group and unit per channel."""

    base: CsvMap
    groups: dict[str, int | str | None] = field(default_factory=dict)
    units: dict[str, str | None] = field(default_factory=dict)


def load_mdf_map(map_path: str | Path) -> MdfMap:
    """Read and validate an MDF4 map YAML; raises :class:`CsvMapError` naming the key."""
    path = str(map_path)
    data = read_map_yaml(map_path)
    if not isinstance(data, dict):
        raise CsvMapError(path, "(top level)", "must be a mapping with packs, time and channels")
    _unknown_keys(path, "", data, ("packs", "time", "frame_id", "channels"))
    tmap = data.get("time") or {}
    if not isinstance(tmap, dict):
        raise CsvMapError(path, "time", "must be a mapping {offset}")
    _unknown_keys(path, "time.", tmap, ("offset",))
    chans = data.get("channels")
    groups: dict[str, int | str | None] = {}
    units: dict[str, str | None] = {}
    plain: dict[str, Any] = {}
    if isinstance(chans, dict):
        for name, spec in chans.items():
            key = f"channels.{name}"
            if not isinstance(spec, dict):
                raise CsvMapError(path, key, "must be a mapping {topic, field, joint?, scale?, "
                                             "offset?, group?, unit?}")
            _unknown_keys(path, f"{key}.", spec, _CHANNEL_KEYS)
            spec = dict(spec)
            group = spec.pop("group", None)
            if group is not None and (isinstance(group, bool)
                                      or not isinstance(group, (int, str))):
                raise CsvMapError(path, f"{key}.group",
                                  f"must be a group index or name, got {group!r}")
            unit = spec.pop("unit", None)
            if unit is not None:
                if not isinstance(unit, str):
                    raise CsvMapError(path, f"{key}.unit", f"must be a string, got {unit!r}")
                if "scale" not in spec and "offset" not in spec:
                    if unit not in UNITS:
                        raise CsvMapError(path, f"{key}.unit",
                                          f"unknown unit {unit!r} (known: "
                                          f"{', '.join(u for u in UNITS if u)}); give scale "
                                          "and offset instead")
                    spec["scale"], spec["offset"] = UNITS[unit]
            groups[str(name)] = group
            units[str(name)] = unit
            plain[name] = spec
    csv_like = {"packs": data.get("packs"), "frame_id": data.get("frame_id", ""),
                "time": {"column": "\x00mdf master time", "unit": "s",
                         "offset": tmap.get("offset", 0.0)},
                "channels": plain if isinstance(chans, dict) else chans}
    base = parse_map(csv_like, path, section="channels")
    return MdfMap(base=base, groups=groups, units=units)


@dataclass(frozen=True)
class MdfImportSummary:
    """What :func:`import_mdf` wrote."""

    out: Path
    storage: str
    messages: dict[str, int]
    resampled: dict[str, list[str]]

    def describe(self) -> str:
        lines = [f"wrote {self.out} ({self.storage})"]
        for topic, n in self.messages.items():
            note = (f" (resampled onto {self.resampled[topic][0]}: "
                    f"{', '.join(self.resampled[topic][1:])})" if topic in self.resampled else "")
            lines.append(f"  {full_name(topic)}: {n} messages{note}")
        return "\n".join(lines)


def _open_mdf(path: Path) -> Any:
    from asammdf import MDF

    if not path.is_file():
        raise MdfError(path, "no such file")
    try:
        return MDF(str(path))
    except Exception as exc:  # asammdf raises many types for a bad file
        raise MdfError(path, f"not a readable MDF file: {exc}") from None


def _locate(mdf: Any, path: Path, name: str, group: int | str | None) -> tuple[int, int]:
    hits = list(mdf.channels_db.get(name, ()))
    if not hits:
        raise MdfError(path, "not in the file (its channels: "
                       f"{', '.join(sorted(n for n in mdf.channels_db if n != 't' and n != 'time'))})",
                       channel=name)
    if group is not None:
        def named(gi: int) -> bool:
            cg = mdf.groups[gi].channel_group
            return group in (getattr(cg, "acq_name", None), getattr(cg, "comment", None))

        hits = [h for h in hits if (h[0] == group if isinstance(group, int) else named(h[0]))]
        if not hits:
            raise MdfError(path, f"not in group {group!r}", channel=name)
    if len(hits) > 1:
        raise MdfError(path, f"occurs in groups {', '.join(str(h[0]) for h in hits)}; "
                             "give `group` in the map", channel=name)
    return hits[0]


def _signal(mdf: Any, path: Path, col: ColumnMap, mmap: MdfMap) -> tuple[np.ndarray, np.ndarray]:
    gi, ci = _locate(mdf, path, col.column, mmap.groups.get(col.column))
    try:
        sig = mdf.get(col.column, group=gi, index=ci)
    except Exception as exc:
        raise MdfError(path, f"cannot read: {exc}", channel=col.column) from None
    expected = mmap.units.get(col.column)
    if expected is not None and (sig.unit or "") != expected:
        raise MdfError(path, f"unit in the file is {sig.unit or '(none)'!r}, the map says "
                             f"{expected!r}", channel=col.column)
    y = np.asarray(sig.samples)
    if y.dtype.kind not in "biuf" or y.ndim != 1:
        raise MdfError(path, f"samples are not numeric scalars (dtype {y.dtype}, shape "
                             f"{y.shape})", channel=col.column)
    t = np.asarray(sig.timestamps, dtype=np.float64) + mmap.base.time_offset
    if t.size == 0:
        raise MdfError(path, "has no samples", channel=col.column)
    if not np.all(np.isfinite(t)):
        raise MdfError(path, "time is not finite", channel=col.column)
    back = np.flatnonzero(np.diff(t) <= 0.0)
    if back.size:
        raise MdfError(path, f"time is not increasing at sample {int(back[0]) + 1} "
                             f"({t[back[0] + 1]!r} s after {t[back[0]]!r} s)", channel=col.column)
    if t[0] < 0.0:
        raise MdfError(path, f"time {t[0]:.9g} s is before 0 (bag stamps cannot be negative; "
                             "set time.offset in the map)", channel=col.column)
    return t, y.astype(np.float64) * col.scale + col.offset


def import_mdf(mdf_path: str | Path, map_path: str | Path, out: str | Path,
               storage: str = "mcap", force: bool = False, quiet: bool = False
               ) -> MdfImportSummary:
    """Convert an MDF4 file into a bag at ``out`` (see the module docstring)."""
    mmap = load_mdf_map(map_path)
    path = Path(mdf_path)
    mdf = _open_mdf(path)
    try:
        signals = {c.column: _signal(mdf, path, c, mmap) for c in mmap.base.columns}
    finally:
        mdf.close()
    topics: dict[str, list[ColumnMap]] = {}
    for c in mmap.base.columns:
        topics.setdefault(c.topic, []).append(c)
    resampled: dict[str, list[str]] = {}
    plans = []
    for topic, cols in topics.items():
        base_col = max(cols, key=lambda c: (len(signals[c.column][0]), -cols.index(c)))
        t = signals[base_col.column][0]
        values = {}
        moved = []
        for c in cols:
            tc, yc = signals[c.column]
            if len(tc) == len(t) and np.array_equal(tc, t):
                values[c.column] = yc
            else:
                inside = (t >= tc[0]) & (t <= tc[-1])
                values[c.column] = np.where(inside, np.interp(t, tc, yc), np.nan)
                moved.append(c.column)
        if moved:
            resampled[topic] = [base_col.column, *moved]
        stamps = np.rint(t * 1e9).astype(np.int64)
        if np.any(np.diff(stamps) <= 0):
            raise MdfError(path, "time step below 1 ns", channel=base_col.column)
        plans.append((topic, cols, values, stamps))
    with BagWriter(out, storage=storage, force=force) as writer:
        handles = []
        encoded = []
        for topic, cols, values, stamps in plans:
            handles.append(writer.add_topic(full_name(topic), cols[0].msgtype))
            enc = _block_encoder(topic, cols[0].msgtype, mmap.base, cols, values, len(stamps))
            encoded.append(enc(stamps.tolist(), 0, len(stamps)))
        all_stamps = np.concatenate([p[3] for p in plans])
        which = np.concatenate([np.full(len(p[3]), i) for i, p in enumerate(plans)])
        row = np.concatenate([np.arange(len(p[3])) for p in plans])
        order = np.argsort(all_stamps, kind="stable")
        write = writer.write
        gc_was = gc.isenabled()
        gc.disable()
        try:
            with progress(total=len(order), desc="import-mdf", unit="msg", quiet=quiet,
                          delay=1.0) as bar:
                for lo in range(0, len(order), 20000):
                    for k in order[lo:lo + 20000].tolist():
                        i = int(which[k])
                        write(handles[i], int(all_stamps[k]), encoded[i][int(row[k])])
                    bar.update(min(20000, len(order) - lo))
        finally:
            if gc_was:
                gc.enable()
    return MdfImportSummary(out=Path(out), storage=storage,
                            messages={p[0]: len(p[3]) for p in plans}, resampled=resampled)


# --------------------------------------------------------------------------- export

@dataclass(frozen=True)
class Channel:
    """One exported signal: ``topic`` relative, ``field`` (and ``joint``), SI ``unit``."""

    name: str
    topic: str
    field: str
    joint: str | None
    unit: str
    t: np.ndarray
    y: np.ndarray


def bag_channels(bag: str | Path, topics: Sequence[str] | None = None) -> list[Channel]:
    """Every numeric signal of ``bag`` (or of ``topics``) as :class:`Channel` rows."""
    from clutch_twin.bag.compare import default_unit
    from clutch_twin.bag.reader import read_topics

    data = read_topics(bag, topics)
    ns = "/" + NAMESPACE.strip("/") + "/"
    out: list[Channel] = []
    for key, td in data.items():
        rel = td.topic[len(ns):] if td.topic.startswith(ns) else td.topic.lstrip("/")
        if not len(td):
            continue
        order = np.argsort(td.t, kind="stable")
        t = td.t[order]
        if td.names is not None:
            for j, jn in enumerate(td.names):
                for fld in ("position", "velocity", "effort"):
                    y = td.fields[fld][order, j]
                    if np.any(np.isfinite(y)):
                        out.append(Channel(f"{rel}.{jn}.{fld}", rel, fld, jn,
                                           default_unit(rel, fld), t, y))
            continue
        for fld, arr in td.fields.items():
            if not isinstance(arr, np.ndarray) or arr.ndim != 1 or arr.dtype.kind not in "biuf":
                continue
            if fld == "variance" and not np.any(arr):
                continue
            if fld == "level" and td.msgtype.endswith("DiagnosticStatus"):
                continue
            out.append(Channel(f"{rel}.{fld}", rel, fld, None, default_unit(rel, fld), t,
                               arr[order].astype(np.float64)))
    return out


def export_mdf(channels: list[Channel], out: str | Path, source: str = "") -> Path:
    """Write ``channels`` as an MDF 4.10 file, one data group per topic."""
    from asammdf import MDF, Signal

    out = Path(out)
    mdf = MDF(version="4.10")
    by_topic: dict[str, list[Channel]] = {}
    for c in channels:
        by_topic.setdefault(c.topic, []).append(c)
    for topic, chans in by_topic.items():
        sigs = [Signal(c.y, c.t, name=c.name, unit=c.unit,
                       comment=f"{full_name(topic)} {c.joint + ' ' if c.joint else ''}{c.field}")
                for c in chans]
        mdf.append(sigs, comment=full_name(topic), acq_name=topic)
    mdf.header.comment = f"clutch-twin export of {source}" if source else "clutch-twin export"
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.partial.mf4")
    try:
        written = Path(mdf.save(str(tmp), overwrite=True))
        mdf.close()
        written.replace(out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return out


def export_map(channels: list[Channel], packs: Sequence[str], out: str | Path, *,
               csv_time_column: str | None = None) -> Path:
    """Write the map YAML that imports an export of ``channels`` back (MDF4, or CSV when
    ``csv_time_column`` names the time column)."""
    from clutch_twin.bag.csv_import import FIELDS
    from clutch_twin.bag.topics import bench_topics

    importable = {t.name for t in bench_topics(packs) if t.msgtype in FIELDS} if packs else set()
    entries: dict[str, Any] = {}
    for c in channels:
        if c.topic not in importable:
            continue
        spec: dict[str, Any] = {"topic": c.topic, "field": c.field}
        if c.joint is not None:
            spec["joint"] = c.joint
        entries[c.name] = spec
    doc: dict[str, Any] = {"packs": list(packs)}
    if csv_time_column is None:
        doc["channels"] = entries
    else:
        doc["csv"] = {"delimiter": ",", "comment": "#"}
        doc["time"] = {"column": csv_time_column, "unit": "s"}
        doc["columns"] = entries
    out = Path(out)
    out.write_text("# written by clutch-twin export: imports the exported file back\n"
                   + yaml.safe_dump(doc, sort_keys=False, allow_unicode=True), encoding="utf-8")
    return out
