"""The ``compare`` and ``import-csv`` sub-commands of ``clutch-twin``.

``clutch_twin.cli`` calls :func:`add_compare_parser` and
:func:`add_import_csv_parser` on its sub-parsers; each sets ``func`` to a
function ``(argparse.Namespace) -> int`` returning the exit code:

* ``compare``: 0 all signals and clutch metrics within tolerance, 1 some
  outside, 2 bad input (missing or unreadable bag, bad spec, signal missing
  from a bag, unwritable report) with one line on stderr naming file, key and
  reason.
* ``import-csv``: 0 written, 2 bad input (CSV, map, existing output).
"""
from __future__ import annotations

import argparse
import sys
from typing import Any

from clutch_twin.bag.compare import ALIGN_METHODS, CompareError, SpecError, compare_bags, load_spec

EXIT_OK = 0
EXIT_OUT_OF_TOLERANCE = 1
EXIT_BAD_INPUT = 2


def _error(prog: str, exc: BaseException) -> int:
    text = " ".join(str(exc).split())
    print(f"{prog}: error: {text}", file=sys.stderr)
    return EXIT_BAD_INPUT


def add_compare_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``compare REFERENCE CANDIDATE …``."""
    p = subparsers.add_parser(
        "compare", help="compare a candidate bag against a reference bag",
        description="Aligned per-signal metrics (RMSE, NRMSE, max error, weighted RMS norm, "
                    "gain, peaks) and clutch metrics (lock-up, slip duration, friction work, "
                    "peak power, max temperature) of CANDIDATE against REFERENCE. "
                    "Exit 0: all within tolerance, 1: some outside, 2: bad input.")
    p.add_argument("reference", metavar="REFERENCE", help="reference bag directory")
    p.add_argument("candidate", metavar="CANDIDATE", help="candidate bag directory")
    p.add_argument("--signals", metavar="SPEC.yaml",
                   help="comparison spec: signals, tolerances, alignment, clutch (default: "
                        "pack torque, shaft speeds, piston pressure, plate temperature)")
    p.add_argument("--align", choices=ALIGN_METHODS, default=None,
                   help="time alignment of the candidate (default: the spec's, else none)")
    p.add_argument("--align-signal", metavar="NAME",
                   help="signal to cross-correlate for --align xcorr (default: the first)")
    p.add_argument("--max-lag", type=float, metavar="S",
                   help="largest offset searched by --align xcorr [s] (default 1)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC",
                   help="compare only signals on these topics (relative to /bench)")
    p.add_argument("--report", metavar="DIR", help="write PNG plots and index.md into DIR")
    p.add_argument("--json", metavar="FILE", help="write every metric as JSON to FILE")
    p.set_defaults(func=run_compare)
    return p


def run_compare(args: argparse.Namespace) -> int:
    """Run ``compare``; returns the exit code."""
    from clutch_twin.bag.reader import BagReadError
    from clutch_twin.bag.report import (
        ReportError, alignment_line, text_table, write_json, write_report)

    prog = "clutch-twin compare"
    if args.max_lag is not None and not args.max_lag > 0.0:
        return _error(prog, ValueError(f"--max-lag: must be > 0 s, got {args.max_lag:g}"))
    try:
        spec = load_spec(args.signals) if args.signals else None
        result = compare_bags(args.reference, args.candidate, spec, align=args.align,
                              align_signal=args.align_signal, topics=args.topics,
                              max_lag=args.max_lag)
    except (SpecError, CompareError, BagReadError) as exc:
        return _error(prog, exc)
    print(alignment_line(result))
    print(text_table(result))
    try:
        if args.report:
            index = write_report(result, args.report)
            print(f"report: {index}")
        if args.json:
            write_json(result, args.json)
            print(f"json: {args.json}")
    except ReportError as exc:
        return _error(prog, exc)
    return EXIT_OK if result.passed else EXIT_OUT_OF_TOLERANCE


def add_import_csv_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``import-csv FILE --map MAP.yaml --out DIR …``."""
    p = subparsers.add_parser(
        "import-csv", help="convert a bench DAQ CSV export into a bag",
        description="Convert a measured bench trace (CSV: one time column, signal columns) into "
                    "a rosbag2 bag with the /bench topics, as a map YAML says. "
                    "Exit 0: written, 2: bad input.")
    p.add_argument("file", metavar="FILE", help="CSV export")
    p.add_argument("--map", required=True, metavar="MAP.yaml", help="column → topic/field map")
    p.add_argument("--out", required=True, metavar="DIR", help="output bag directory")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="rosbag2 storage plugin (default mcap)")
    p.add_argument("--force", action="store_true", help="replace DIR if it exists")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_import_csv)
    return p


def run_import_csv(args: argparse.Namespace) -> int:
    """Run ``import-csv``; returns the exit code."""
    from clutch_twin.bag.csv_import import CsvImportError, import_csv
    from clutch_twin.bag.writer import BagError

    prog = "clutch-twin import-csv"
    try:
        summary = import_csv(args.file, args.map, args.out, storage=args.storage, force=args.force,
                             quiet=args.quiet)
    except (CsvImportError, BagError) as exc:
        return _error(prog, exc)
    except OSError as exc:
        return _error(prog, OSError(f"{args.out}: cannot write bag: {exc.strerror or exc}"))
    print(summary.describe())
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m clutch_twin.bag.cli_validation compare …``)."""
    parser = argparse.ArgumentParser(prog="clutch-twin")
    sub = parser.add_subparsers(dest="command", required=True)
    add_compare_parser(sub)
    add_import_csv_parser(sub)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
