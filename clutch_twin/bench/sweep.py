"""Parameter studies: ``clutch-twin sweep`` runs the in-process bench over a design of overrides.

``--vary KEY=V1,V2,...`` (repeatable) spans a full-factorial grid;
``--vary KEY=LO:HI`` with ``--design lhs:N`` / ``sobol:N`` samples N points
(:mod:`clutch_twin.study.designs`).  KEY is a bench parameter ``NODE.PARAM`` or
a program value ``program.PATH`` (:mod:`clutch_twin.programs.overrides`).
Each point is one deterministic run of the program (same seed), optionally
with its bag.

Every point is validated before anything runs (exit 2 naming the axis and
value).  Results are written as points complete: ``DIR/points.jsonl`` (one JSON
object per finished point) and ``DIR/sweep.csv``; at the end both
``sweep.csv`` and ``sweep.json`` are rewritten in point order.  A point that
fails is recorded with its error and the others go on (exit 1 at the end).
``--resume`` keeps the finished points of an interrupted study in ``DIR`` and
runs the rest (failed points again).  Points run on a local process pool
(``--jobs``) or a Dask cluster (``--scheduler``, :mod:`clutch_twin.study.backends`).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any, Sequence

from ..bag.writer import BagError
from ..config import ConfigError, LocatedError, parse_yaml_scalar
from ..physics.params import ParamError
from ..progress import progress
from ..study.backends import ProcessBackend, forks, open_backend
from ..study.designs import Axis, design_points, parse_axes, parse_design
from ..study.task import RunSpec, prepare, resolve_paths, run_point, warm

METRICS = ("peak_torque", "lock_up_time", "slip_time", "friction_work", "peak_friction_power",
           "max_temperature")
MANIFEST = "study.json"
STREAM = "points.jsonl"


def parse_vary(items: Sequence[str]) -> list[tuple[str, list[str]]]:
    """``["a.b=1,2"]`` -> ``[("a.b", ["1", "2"])]`` (list axes only); ConfigError on bad syntax."""
    out = []
    for a in parse_axes(items):
        if a.is_range:
            raise ConfigError("--vary", a.key, "expected NODE.PARAM=V1,V2,...")
        out.append((a.key, list(a.values or ())))
    return out


def _reason(exc: BaseException) -> str:
    return exc.reason if isinstance(exc, LocatedError) else " ".join(str(exc).split())


def validate_points(spec: RunSpec, axes: Sequence[Axis], points: Sequence[list[tuple[str, str]]]) -> list[str]:
    """Check every axis value and every point; ConfigError naming the axis and value.

    Returns the bench's pack names.
    """
    # the axis checks' configs: in a grid they are points too, checked once (the axes' sizes summed)
    checked: dict[tuple[str, ...], Any] = {}

    def check(overrides: list[str], what: str, with_drive: bool = False, opt: str = "--vary",
              remember: bool = False) -> Any:
        key = tuple(overrides)
        if key in checked:
            return checked[key]
        try:
            cfg = prepare(spec, overrides, with_drive=with_drive)[0]
        except (LocatedError, ParamError, BagError) as exc:
            raise ConfigError(opt, what, f"{exc}") from None
        if remember:
            checked[key] = cfg
        return cfg

    cfg = check([], " ".join(spec.fixed) or "(no overrides)", with_drive=True, opt="--set")
    # each value of a list axis alone first: the message then names the culprit exactly
    first = dict(points[0]) if points else {}
    for a in axes:
        for v in (a.values or ()):
            check([f"{k}={first[k] if k != a.key else v}" for k in first], f"{a.key}={v}", remember=True)
    for point in points:
        cfg = check([f"{k}={v}" for k, v in point], ", ".join(f"{k}={v}" for k, v in point))
    return list(cfg.packs)


def _columns(axes: Sequence[Axis], packs: Sequence[str], bags: bool) -> list[str]:
    cols = ["point"] + [a.key for a in axes] + ["status", "reason", "error"]
    cols += [f"{k}.{m}" for k in packs for m in METRICS]
    return cols + (["bag"] if bags else [])


def _row(index: int, point: list[tuple[str, str]], res: Any, packs: Sequence[str]) -> dict[str, Any]:
    row: dict[str, Any] = {"point": index}
    row.update({k: parse_yaml_scalar(v) for k, v in point})
    if isinstance(res, BaseException):  # the backend lost the task (e.g. a worker died)
        res = {"status": "error", "error": f"{type(res).__name__}: {' '.join(str(res).split())}"}
    row["status"] = res["status"]
    row["reason"] = res.get("reason", "")
    row["error"] = res.get("error", "")
    for k in packs:
        metrics = res.get("packs", {}).get(k, {})
        for m in METRICS:
            row[f"{k}.{m}"] = metrics.get(m, math.nan)
    if res.get("bag"):
        row["bag"] = res["bag"]
    return row


def _manifest(spec: RunSpec, axes: Sequence[Axis], design: str, points: Sequence[list[tuple[str, str]]],
              bags: bool) -> dict[str, Any]:
    return {"run": asdict(spec), "axes": [asdict(a) for a in axes], "design": design, "bags": bags,
            "points": [[list(kv) for kv in p] for p in points]}


def _read_stream(out: Path) -> dict[int, dict[str, Any]]:
    """Finished points recorded in ``points.jsonl`` (a torn last line is ignored)."""
    done: dict[int, dict[str, Any]] = {}
    path = out / STREAM
    if not path.exists():
        return done
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(row, dict) and row.get("status") not in (None, "error"):
            done[int(row["point"])] = row
    return done


def _write_table(out: Path, rows: Sequence[dict[str, Any]], cols: Sequence[str]) -> None:
    """Write ``sweep.csv`` and ``sweep.json`` atomically (temp file + rename)."""
    tmp = out / ".sweep.csv.tmp"
    with tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(cols), extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, out / "sweep.csv")
    tmp = out / ".sweep.json.tmp"
    tmp.write_text(json.dumps(list(rows), indent=2, default=str) + "\n")
    os.replace(tmp, out / "sweep.json")


def run_sweep(config: str, program: str, vary: Sequence[str], out: Path, *, fixed: Sequence[str] = (),
              design: str = "grid", design_seed: int = 0, bags: bool = False, seed: int = 0,
              jobs: int | None = None, scheduler: str | None = None, force: bool = False,
              resume: bool = False, max_duration: float = 3600.0, drive_from: str | None = None,
              drive_topics: Sequence[str] = (), quiet: bool = False) -> list[dict[str, Any]]:
    """Run every point of the design; returns one row per point (in point order)."""
    out = Path(out)
    spec = RunSpec(str(config), str(program), tuple(fixed), seed, max_duration, drive_from,
                   tuple(drive_topics))
    axes = parse_axes(vary)
    kind, n = parse_design(design)
    points = design_points(axes, kind, n, design_seed)
    if out.exists() and not (force or resume):
        raise BagError(f"{out}: output exists; refusing to overwrite it (use --resume to continue "
                       "the study in it, --force to start it again)")
    packs = validate_points(spec, axes, points)
    manifest = _manifest(spec, axes, design, points, bags)
    done: dict[int, dict[str, Any]] = {}
    if resume and (out / MANIFEST).exists():
        try:
            old = json.loads((out / MANIFEST).read_text())
        except json.JSONDecodeError as exc:
            raise ConfigError(str(out / MANIFEST), "--resume", f"unreadable: {exc}") from None
        diff = [k for k in manifest if old.get(k) != json.loads(json.dumps(manifest[k]))]
        if diff:
            raise ConfigError(str(out / MANIFEST), "--resume", "the study in this directory differs "
                              f"from this command in: {', '.join(diff)}")
        done = _read_stream(out)
    elif resume and out.exists() and any(out.iterdir()):
        raise ConfigError(str(out), "--resume", f"no {MANIFEST}: not a sweep directory")
    todo = [i for i in range(len(points)) if i not in done]
    # workers of a Dask cluster may run elsewhere: absolute paths (on a filesystem they share)
    worker_spec = resolve_paths(spec) if scheduler else spec
    tasks = []
    for i in todo:
        bag = str((out.resolve() if scheduler else out) / f"point_{i:03d}") if bags else None
        if bag and Path(bag).exists():
            if not resume:
                raise BagError(f"{bag}: exists; refusing to overwrite it")
            raise BagError(f"{bag}: a bag of an unfinished point exists; remove it to resume")
        tasks.append((worker_spec, i, [f"{k}={v}" for k, v in points[i]], bag))
    # the backend (a cluster to reach or start) before anything is written
    backend = open_backend(scheduler, jobs, warm, (worker_spec,)) if tasks else None
    if isinstance(backend, ProcessBackend) and forks():
        warm(worker_spec)           # once here: the forked workers start warm
    out.mkdir(parents=True, exist_ok=True)
    (out / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    cols = _columns(axes, packs, bags)
    rows: dict[int, dict[str, Any]] = dict(done)
    # the stream keeps the finished points (failed ones are run again)
    stream_rows = [rows[i] for i in sorted(rows)]
    (out / STREAM).write_text("".join(json.dumps(r, default=str) + "\n" for r in stream_rows))
    _write_table(out, stream_rows, cols)
    if backend is not None:
        with backend, (out / STREAM).open("a") as js, (out / "sweep.csv").open("a", newline="") as fh, \
                progress(total=len(tasks), desc="sweep", unit="pt", quiet=quiet) as bar:
            writer = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
            for pos, res in backend.as_completed(run_point, tasks):
                i = tasks[pos][1]
                row = _row(i, points[i], res, packs)
                rows[i] = row
                js.write(json.dumps(row, default=str) + "\n")
                js.flush()
                writer.writerow(row)
                fh.flush()
                bar.update(1)
                if row["status"] == "error":
                    bar.set_postfix_str(f"point {i} failed")
    ordered = [rows[i] for i in sorted(rows)]
    _write_table(out, ordered, cols)
    return ordered


def format_rows(rows: Sequence[dict[str, Any]]) -> str:
    cols = [c for c in rows[0] if c not in ("reason", "bag", "error")]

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
    out = Path(args.out)
    rows = run_sweep(args.config, args.program, args.vary, out, fixed=args.set or [],
                     design=args.design, design_seed=args.design_seed, bags=args.bags, seed=args.seed,
                     jobs=args.jobs, scheduler=args.scheduler, force=args.force, resume=args.resume,
                     max_duration=args.max_duration, drive_from=args.drive_from,
                     drive_topics=[s for s in (args.drive_topics or "").split(",") if s.strip()],
                     quiet=args.quiet)
    if len(rows) <= 200:
        print(format_rows(rows))
    failed = [r for r in rows if r["status"] == "error"]
    for r in failed:
        print(f"point {r['point']} failed: {r['error']}")
    print(f"wrote {out / 'sweep.csv'} and sweep.json ({len(rows)} points, {len(failed)} failed)")
    return 0 if all(r["status"] == "done" for r in rows) else 1


def add_sweep_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="run a program over a grid or design of parameter values (in-process)")
    p.add_argument("--config", required=True)
    p.add_argument("--program", required=True)
    p.add_argument("--vary", action="append", required=True, metavar="KEY=V1,V2,...|KEY=LO:HI",
                   help="an axis (repeatable): NODE.PARAM or program.PATH; a list (full factorial) "
                        "or a range (with --design lhs:N|sobol:N)")
    p.add_argument("--design", default="grid", metavar="grid|lhs:N|sobol:N",
                   help="full-factorial grid (default), Latin hypercube or Sobol sample of N points")
    p.add_argument("--design-seed", type=int, default=0, help="seed of the lhs/sobol sample (default 0)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="fixed override (NODE.PARAM or "
                   "program.PATH)")
    p.add_argument("--out", required=True, help="output directory for sweep.csv/json (and bags)")
    p.add_argument("--bags", action="store_true", help="also write one bag per point (with a Dask "
                   "cluster: --out must be on a path every worker can write)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=None, help="parallel processes (default: cores)")
    p.add_argument("--scheduler", metavar="local[:N]|tcp://HOST:PORT",
                   help="run the points on Dask: a LocalCluster of N workers, or an existing cluster")
    p.add_argument("--resume", action="store_true", help="continue the study in --out: skip finished points")
    p.add_argument("--force", action="store_true", help="start the study again in an existing --out")
    p.add_argument("--max-duration", type=float, default=3600.0)
    p.add_argument("--drive-from", metavar="BAG", help="as for run: traces replacing device outputs")
    p.add_argument("--drive-topics", metavar="SPEC[,SPEC]", help="as for run")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)
