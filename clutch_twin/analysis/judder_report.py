"""Tables, JSON and the per-lining runs of ``clutch-twin analyze judder``."""
from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from clutch_twin.physics.linings import load_linings


COLUMNS = ("cycle", "t_start", "ts", "td", "ratio", "judder_class", "slope", "critical_slope",
           "unstable", "vc", "pn_max", "pn_max_time", "temperature_rise", "flash_temperature",
           "ir_rise")
HEADS = ("cyc", "t0 s", "Ts Nm", "Td Nm", "Ts/Td", "class", "dmu/dVx", "-C/Fn", "unstable",
         "Vc m/s", "pn/p max", "at s", "dT_s K", "dT_drum K", "dT_IR K")


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "-"
        return f"{v:.4g}"
    return str(v)


def table(rows: list[list[Any]], heads: tuple[str, ...]) -> str:
    """A plain text table."""
    cells = [list(heads)] + [[_fmt(v) for v in r] for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(heads))]
    return "\n".join("  ".join(c[i].rjust(widths[i]) for i in range(len(heads))) for c in cells)


def summary(ctx: Any, results: list[Any]) -> dict[str, Any]:
    """Bag-level figures over its cycles."""
    def mean(key: str) -> float:
        v = np.array([getattr(r, key) for r in results], float)
        return float(np.nanmean(v)) if np.isfinite(v).any() else math.nan
    return {"lining": ctx.lining, "cycles": len(results), "mean_ratio": mean("ratio"),
            "judder_cycles": sum(r.judder_class == "judder" for r in results),
            "mean_slope": mean("slope"), "unstable_cycles": sum(r.unstable for r in results),
            "mean_vc": mean("vc"), "max_pn": max((r.pn_max for r in results
                                                   if math.isfinite(r.pn_max)), default=math.nan),
            "max_temperature_rise": max((r.temperature_rise for r in results), default=math.nan)}


def clean(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: clean(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [clean(v) for v in obj]
    return obj


def lining_runs(args: argparse.Namespace) -> list[Path]:
    """Run the rig once per lining of ``--linings`` into ``--runs``; returns the bags."""
    from clutch_twin.analysis.judder import CONFIG_FILE, JudderError
    from clutch_twin.bench.centrifugal import dyno_yaml, load_dyno_config, run_dyno
    from clutch_twin.config import ConfigError
    from clutch_twin.programs.schema import ProgramError, load_program
    from clutch_twin.progress import progress
    if args.runs is None:
        raise JudderError("--linings needs --runs DIR (where the per-lining bags go)")
    library = load_linings(args.linings_file)
    if args.linings == "all":
        codes = library.codes()
    else:
        try:
            codes = [int(c) for c in args.linings.split(",") if c.strip()]
        except ValueError:
            raise JudderError(f"--linings: expected all or a comma list of codes, got "
                              f"{args.linings!r}") from None
        for c in codes:
            library[c]
    try:
        program = load_program(args.program, [])
    except ProgramError as exc:
        raise JudderError(str(exc)) from None
    bags = []
    for code in progress(codes, total=len(codes), desc="linings"):
        out = args.runs / f"lining_{code:02d}"
        bags.append(out)
        if out.exists():
            continue
        try:
            cfg = load_dyno_config(args.config, [f"clutch_plant.{args.clutch_joint}.lining={code}"])
        except ConfigError as exc:
            raise JudderError(str(exc)) from None
        run_dyno(cfg, program, out)
        (out / CONFIG_FILE).write_text(dyno_yaml(cfg))
    return bags


