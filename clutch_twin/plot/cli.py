"""``clutch-twin plot BAG [--out FILE.png|.svg|.html] [--signals …] [--packs …]``.

Exit codes: 0 written (the path is printed), 2 bad input (no such bag, unknown
panel/topic/pack, unsupported output suffix) with one line on stderr.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

from clutch_twin.plot.panels import PANELS

SUFFIXES: tuple[str, ...] = (".png", ".svg", ".html")


def plot_bag(bag: str | Path, out: str | Path | None = None, *, signals: Sequence[str] | None = None,
             packs: Sequence[str] | None = None, lock_threshold: float = 1.0) -> Path:
    """Draw ``bag`` into ``out`` (default ``BAG/plot.png``) and return the written path.

    Raises :class:`~clutch_twin.plot.panels.PlotError` or the reader's
    ``BagReadError`` for bad input.
    """
    from clutch_twin.plot.panels import PlotError, build_figure

    bag = Path(bag)
    if out is None:
        out = (bag if bag.is_dir() else bag.parent) / "plot.png"
    out = Path(out)
    if out.suffix.lower() not in SUFFIXES:
        raise PlotError(f"--out {out}: unknown format {out.suffix or '(none)'!r}; "
                        f"use one of {', '.join(SUFFIXES)}")
    data = build_figure(bag, signals=signals, packs=packs, lock_threshold=lock_threshold)
    if out.suffix.lower() == ".html":
        from clutch_twin.plot.html import render_html

        return render_html(data, out)
    from clutch_twin.plot.static import render

    return render(data, out)


def run_plot(args: argparse.Namespace) -> int:
    """Run ``plot``; returns the exit code."""
    from clutch_twin.bag.reader import BagReadError
    from clutch_twin.plot.panels import PlotError

    try:
        path = plot_bag(args.bag, args.out, signals=_split(args.signals), packs=_split(args.packs),
                        lock_threshold=args.lock_threshold)
    except (PlotError, BagReadError) as exc:
        print(f"clutch-twin plot: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"clutch-twin plot: error: {args.out}: cannot write: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    print(f"plot: {path}")
    return 0


def _split(items: Sequence[str] | None) -> list[str] | None:
    if not items:
        return None
    return [s for item in items for s in item.split(",") if s.strip()]


def add_plot_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``plot BAG …``."""
    p = subparsers.add_parser(
        "plot", help="one figure of a bag: speeds, slip, torques, pressures, temperatures, power",
        description="Aligned panels of every signal the bag holds (chosen from its topics), the "
                    "program steps and each pack's shift phases (fill, torque phase, inertia "
                    "phase, locked) shaded. PNG/SVG (matplotlib) or interactive HTML (plotly, "
                    "self-contained: opens offline). Exit 0: written, 2: bad input.")
    p.add_argument("bag", metavar="BAG", help="bag directory (or .mcap/.db3 file)")
    p.add_argument("--out", metavar="FILE", help="FILE.png, FILE.svg or FILE.html "
                   "(default BAG/plot.png)")
    p.add_argument("--signals", nargs="+", metavar="NAME",
                   help=f"panels ({', '.join(PANELS)}) and/or topics (relative to /bench) "
                        "to draw (default: every panel the bag has data for)")
    p.add_argument("--packs", nargs="+", metavar="K", help="only these clutch packs")
    p.add_argument("--lock-threshold", type=float, default=1.0, metavar="RAD_S",
                   help="|slip| at or below which a pack counts as locked [rad/s] (default 1)")
    p.set_defaults(func=run_plot)
    return p
