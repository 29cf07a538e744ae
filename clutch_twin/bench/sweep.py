"""Parameter studies: ``clutch-twin sweep`` runs the in-process bench over a grid of overrides.

``--vary NODE.PARAM=V1,V2,...`` (repeatable) spans a full-factorial grid; each
point is one deterministic run of the program (same seed), optionally with its
bag.  The clutch metrics of every pack are written to ``DIR/sweep.csv`` and
``DIR/sweep.json`` and printed as a table.  Points run in parallel processes
(``--jobs``, default: the number of cores).
"""
from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Sequence

from ..bag.writer import BagError
from ..config import ConfigError, parse_yaml_scalar

METRICS = ("peak_torque", "lock_up_time", "slip_time", "friction_work", "peak_friction_power",
           "max_temperature")


def parse_vary(items: Sequence[str]) -> list[tuple[str, list[str]]]:
    """``["a.b=1,2"]`` -> ``[("a.b", ["1", "2"])]``; ConfigError on bad syntax."""
    out = []
    for item in items:
        key, sep, values = item.partition("=")
        vals = [v.strip() for v in values.split(",") if v.strip()]
        if not sep or "." not in key or not vals:
            raise ConfigError("--vary", item, "expected NODE.PARAM=V1,V2,... (e.g. "
                              "solenoid_valve.k1.line_pressure=3e6,4e6)")
        out.append((key.strip(), vals))
    return out


def _point(args: tuple[str, str, list[str], str | None, int, float]) -> dict[str, Any]:
    config, program, overrides, bag, seed, max_duration = args
    from ..programs.schema import load_program
    from .config_model import load_bench_config
    from .runner import run_program
    cfg = load_bench_config(config, overrides)
    result = run_program(cfg, load_program(program, cfg.packs), bag, seed=seed,
                         max_duration=max_duration)
    return result.as_dict()


def run_sweep(config: str, program: str, vary: Sequence[str], out: Path, *, fixed: Sequence[str] = (),
              bags: bool = False, seed: int = 0, jobs: int | None = None, force: bool = False,
              max_duration: float = 3600.0) -> list[dict[str, Any]]:
    """Run every grid point; returns one row per point (overrides, status, metrics per pack)."""
    from .config_model import load_bench_config
    axes = parse_vary(vary)
    if out.exists() and not force:
        raise BagError(f"{out}: output exists; refusing to overwrite it (use --force)")
    # validate every override once, before spending time on runs
    grid = [list(zip([k for k, _ in axes], combo)) for combo in itertools.product(*[v for _, v in axes])]
    for point in grid[:1] + grid[-1:]:
        load_bench_config(config, list(fixed) + [f"{k}={v}" for k, v in point])
    out.mkdir(parents=True, exist_ok=True)
    tasks = []
    for i, point in enumerate(grid):
        overrides = list(fixed) + [f"{k}={v}" for k, v in point]
        bag = str(out / f"point_{i:03d}") if bags else None
        if bag and Path(bag).exists():
            raise BagError(f"{bag}: exists; refusing to overwrite it")
        tasks.append((config, program, overrides, bag, seed, max_duration))
    jobs = jobs or os.cpu_count() or 1
    if jobs > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(max_workers=min(jobs, len(tasks))) as pool:
            results = list(pool.map(_point, tasks))
    else:
        results = [_point(t) for t in tasks]
    rows = []
    for point, res in zip(grid, results):
        row: dict[str, Any] = {k: parse_yaml_scalar(v) for k, v in point}
        row["status"] = res["status"]
        row["reason"] = res["reason"]
        for pack, metrics in res["packs"].items():
            for m in METRICS:
                row[f"{pack}.{m}"] = metrics[m]
        if res["bag"]:
            row["bag"] = res["bag"]
        rows.append(row)
    with (out / "sweep.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    (out / "sweep.json").write_text(json.dumps(rows, indent=2, default=str) + "\n")
    return rows


def format_rows(rows: Sequence[dict[str, Any]]) -> str:
    cols = [c for c in rows[0] if c not in ("reason", "bag")]

    def cell(v: Any) -> str:
        if isinstance(v, float):
            return "-" if not math.isfinite(v) else f"{v:.5g}"
        return str(v)
    table = [[cell(r.get(c, "")) for c in cols] for r in rows]
    widths = [max(len(c), *(len(t[i]) for t in table)) for i, c in enumerate(cols)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(cols, widths))]
    lines += ["  ".join(v.ljust(w) for v, w in zip(t, widths)) for t in table]
    return "\n".join(lines)


def _run(args: argparse.Namespace) -> int:
    rows = run_sweep(args.config, args.program, args.vary, Path(args.out), fixed=args.set or [],
                     bags=args.bags, seed=args.seed, jobs=args.jobs, force=args.force,
                     max_duration=args.max_duration)
    print(format_rows(rows))
    print(f"wrote {Path(args.out) / 'sweep.csv'} and sweep.json ({len(rows)} points)")
    return 0 if all(r["status"] == "done" for r in rows) else 1


def add_sweep_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="run a program over a grid of parameter values (in-process)")
    p.add_argument("--config", required=True)
    p.add_argument("--program", required=True)
    p.add_argument("--vary", action="append", required=True, metavar="NODE.PARAM=V1,V2,...",
                   help="a grid axis (repeatable; full-factorial)")
    p.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE", help="fixed override")
    p.add_argument("--out", required=True, help="output directory for sweep.csv/json (and bags)")
    p.add_argument("--bags", action="store_true", help="also write one bag per point")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=None, help="parallel processes (default: cores)")
    p.add_argument("--force", action="store_true", help="write into an existing --out")
    p.add_argument("--max-duration", type=float, default=3600.0)
    p.set_defaults(func=_run)
