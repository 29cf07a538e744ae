"""``clutch-twin export BAG --format mdf4|csv --out FILE [--topics …]``: bags to bench tools.

MDF4: see :mod:`clutch_twin.bag.mdf4` (one data group per topic, each topic on
its own time base).  CSV: one file, ``,``-separated, a ``#`` preamble naming
the bag, a ``time_s`` column holding the union of every exported topic's
stamps [s] and one column per channel (``<topic>.<field>``,
``<topic>.<joint>.<field>``, SI units); a cell where a topic has no sample at
that row's time is ``nan`` (nothing is interpolated), which ``import-csv``
reads back as NaN.  ``--write-map MAP.yaml`` writes the map that imports the
exported file back (``import-mdf``/``import-csv``).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from clutch_twin.bag.mdf4 import Channel, MdfError, bag_channels, export_map, export_mdf
from clutch_twin.progress import progress

FORMATS: tuple[str, ...] = ("mdf4", "csv")
TIME_COLUMN = "time_s"


def export_csv(channels: list[Channel], out: str | Path, source: str = "", quiet: bool = False
               ) -> Path:
    """Write ``channels`` as one CSV on the union of their stamps (``nan`` = no sample)."""
    out = Path(out)
    t = np.unique(np.concatenate([c.t for c in channels])) if channels else np.zeros(0)
    table = np.full((len(t), len(channels) + 1), np.nan)
    table[:, 0] = t
    for j, c in enumerate(channels, start=1):
        idx = np.searchsorted(t, c.t)
        table[idx, j] = c.y
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.partial")
    try:
        with tmp.open("w", encoding="utf-8", newline="\n") as fh:
            fh.write(f"# clutch-twin export of {source}: SI units (temperatures °C), "
                     "nan = no sample of that topic at this time\n")
            fh.write(",".join([TIME_COLUMN, *(c.name for c in channels)]) + "\n")
            with progress(total=len(t), desc="export csv", unit="row", quiet=quiet) as bar:
                for lo in range(0, len(t), 50000):
                    np.savetxt(fh, table[lo:lo + 50000], delimiter=",", fmt="%.17g")
                    bar.update(min(50000, len(t) - lo))
        tmp.replace(out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return out


def export_bag(bag: str | Path, fmt: str, out: str | Path, topics: Sequence[str] | None = None,
               write_map: str | Path | None = None, quiet: bool = False) -> Path:
    """Export ``bag`` (or its ``topics``) as ``fmt`` into ``out``; returns ``out``."""
    from clutch_twin.bag.topics import FIXED_JOINTS, TRUTH_JOINTS, packs_from_topics

    if fmt not in FORMATS:
        raise MdfError(out, f"format {fmt!r} is not one of {', '.join(FORMATS)}")
    channels = bag_channels(bag, topics)
    if not channels:
        raise MdfError(bag, "no numeric signal to export")
    source = str(bag)
    path = (export_mdf(channels, out, source) if fmt == "mdf4"
            else export_csv(channels, out, source, quiet=quiet))
    if write_map:
        packs = packs_from_topics([c.topic for c in channels])
        packs = list(dict.fromkeys(packs + [c.joint for c in channels if c.topic == TRUTH_JOINTS
                                            and c.joint and c.joint not in FIXED_JOINTS]))
        export_map(channels, packs, write_map,
                   csv_time_column=TIME_COLUMN if fmt == "csv" else None)
    return path


def run_export(args: argparse.Namespace) -> int:
    """Run ``export``; returns the exit code."""
    from clutch_twin.bag.reader import BagReadError

    try:
        path = export_bag(args.bag, args.format, args.out, args.topics, args.write_map,
                          quiet=args.quiet)
    except (MdfError, BagReadError) as exc:
        print(f"clutch-twin export: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"clutch-twin export: error: {args.out}: cannot write: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    print(f"export: {path}" + (f" (map: {args.write_map})" if args.write_map else ""))
    return 0


def add_export_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``export BAG --format mdf4|csv --out FILE …``."""
    p = subparsers.add_parser(
        "export", help="write a bag as ASAM MDF4 or CSV for bench tools",
        description="Export every numeric signal of BAG (or of --topics) to MDF4 (one data group "
                    "per topic, own time base) or CSV (union of stamps, nan = no sample). "
                    "Exit 0: written, 2: bad input.")
    p.add_argument("bag", metavar="BAG", help="bag directory (or .mcap/.db3 file)")
    p.add_argument("--format", choices=FORMATS, required=True)
    p.add_argument("--out", required=True, metavar="FILE", help="output file (.mf4 or .csv)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics "
                   "(relative to /bench)")
    p.add_argument("--write-map", metavar="MAP.yaml",
                   help="also write the map that imports FILE back (import-mdf / import-csv)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_export)
    return p


def add_import_mdf_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``import-mdf FILE.mf4 --map MAP.yaml --out DIR``."""
    p = subparsers.add_parser(
        "import-mdf", help="convert an ASAM MDF4 measurement file into a bag",
        description="Convert an MDF4 file (DAQ / bench automation) into a rosbag2 bag with the "
                    "/bench topics as a map YAML says (channels, groups, units). Each channel "
                    "keeps its own time base. Exit 0: written, 2: bad input.")
    p.add_argument("file", metavar="FILE.mf4", help="MDF4 file")
    p.add_argument("--map", required=True, metavar="MAP.yaml", help="channel → topic/field map")
    p.add_argument("--out", required=True, metavar="DIR", help="output bag directory")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    p.add_argument("--force", action="store_true", help="replace DIR if it exists")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_import_mdf)
    return p


def run_import_mdf(args: argparse.Namespace) -> int:
    """Run ``import-mdf``; returns the exit code."""
    from clutch_twin.bag.csv_import import CsvImportError
    from clutch_twin.bag.mdf4 import import_mdf
    from clutch_twin.bag.writer import BagError

    try:
        summary = import_mdf(args.file, args.map, args.out, storage=args.storage,
                             force=args.force, quiet=args.quiet)
    except (CsvImportError, BagError) as exc:
        print(f"clutch-twin import-mdf: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"clutch-twin import-mdf: error: {args.out}: cannot write bag: "
              f"{exc.strerror or exc}", file=sys.stderr)
        return 2
    print(summary.describe())
    return 0
