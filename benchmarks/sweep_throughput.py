"""Sweep throughput: engagements per minute of ``clutch-twin sweep`` on each backend, against a base commit.

The full engage.yaml engagement on config/hmcvt.yaml (3 s spin-up, engagement,
2 s after lock-up: about 5.5 s simulated per point), no bags, a grid of
``--points`` values of clutch_plant.k1.mu_slip x solenoid_valve.k1.line_pressure
(the grid rounds up: 30 -> 30, 200 -> 210 points), run through
:func:`clutch_twin.bench.sweep.run_sweep` (validation of every point, streaming
of results and all) in a fresh Python process per measurement:

* ``cold``: the first sweep of that process (imports, numba's start-up and the
  kernels' load from the disk cache included: what ``clutch-twin sweep`` pays);
* ``warm``: a process that ran a one-point sweep first (a script or a fit calling
  ``run_sweep`` again);
* ``cli``: the whole ``python -m clutch_twin.cli sweep`` command (interpreter
  start-up and argument parsing included);

on the local process pool (``--jobs 1``, ``--jobs N``) and a Dask LocalCluster
(``--scheduler local:N``, start-up included, and a cluster already up).

Per row: wall time, engagements per minute (wall), CPU seconds of the sweep's
processes (the parent's ``time.process_time`` plus its reaped pool workers'
``RUSAGE_CHILDREN``) and the CPU-bound figure ``N cores x 60 s / CPU s per
point`` (what N otherwise idle cores would give: other work on the machine
slows the wall figure, much less the CPU one).  The rows marked ``vs base`` are
measured for this tree and for ``--base-rev`` (a ``git archive`` of that commit
in a temporary directory), alternately, ``--repeat`` times each; the medians
and the ratio are printed.  The load average is printed at start and end.

Goal (issue 14 item 4): >= 2000 engagements per minute on 2 cores.

Run: .venv/bin/python benchmarks/sweep_throughput.py [--points 30 200] [--workers 2]
     [--base-rev e9f2fea] [--repeat 2] [--no-dask]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOAL = 2000.0
#: the commit before the sweep's overheads were cut (workers start warm, cheaper validation)
BASE_REV = "e9f2fea"


def grid(n: int) -> list[str]:
    a = max(1, int(round(n ** 0.5)))
    b = max(1, -(-n // a))
    mus = [f"{0.04 + 0.08 * i / max(1, a - 1):.4f}" for i in range(a)]
    ps = [f"{3.0e6 + 1.0e6 * j / max(1, b - 1):.6g}" for j in range(b)]
    return [f"clutch_plant.k1.mu_slip={','.join(mus)}", f"solenoid_valve.k1.line_pressure={','.join(ps)}"]


def _child(job: dict) -> None:
    """One measurement in this (fresh) process; prints a JSON line."""
    tree = Path(job["tree"])
    sys.path.insert(0, str(tree))
    from clutch_twin.bench.sweep import run_sweep
    config, program = str(tree / "config" / "hmcvt.yaml"), str(tree / "config" / "programs" / "engage.yaml")
    kw = {"jobs": job["jobs"]} if job.get("jobs") else {"scheduler": job["scheduler"]}
    with tempfile.TemporaryDirectory() as tmp:
        if job["mode"] == "warm":           # a Dask cluster's workers are not this process: warm it alone
            run_sweep(config, program, grid(1), Path(tmp) / "w", quiet=True, **(kw if job.get("jobs") else {"jobs": 1}))
        cluster = None
        if job.get("scheduler") == "up":
            from distributed import LocalCluster
            cluster = LocalCluster(n_workers=job["workers"], threads_per_worker=1, host="127.0.0.1",
                                   dashboard_address=None)
            kw = {"scheduler": cluster.scheduler_address}
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        c0, t0 = time.process_time(), time.perf_counter()
        rows = run_sweep(config, program, grid(job["points"]), Path(tmp) / "s", quiet=True, **kw)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        if cluster is not None:
            cluster.close()
    children = (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)
    print(json.dumps({"points": len(rows), "bad": sum(r["status"] != "done" for r in rows), "wall": wall,
                      "cpu": cpu + children}))


def measure(tree: Path, mode: str, points: int, workers: int, jobs: int | None = None,
            scheduler: str | None = None) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    if mode == "cli":
        tmp = tempfile.mkdtemp(prefix="sweep_bench_")
        try:
            cmd = [sys.executable, "-m", "clutch_twin.cli", "sweep", "--config", "config/hmcvt.yaml",
                   "--program", "config/programs/engage.yaml", "--out", str(Path(tmp) / "s"), "--quiet",
                   "--jobs", str(jobs)]
            for v in grid(points):
                cmd += ["--vary", v]
            ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, timeout=1800)
            wall = time.perf_counter() - t0
            ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            if proc.returncode not in (0, 1):
                raise RuntimeError(proc.stderr)
            n = len(json.loads((Path(tmp) / "s" / "sweep.json").read_text()))
            return {"points": n, "bad": 0 if proc.returncode == 0 else -1, "wall": wall,
                    "cpu": (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)}
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    job = {"tree": str(tree), "mode": mode, "points": points, "workers": workers, "jobs": jobs,
           "scheduler": scheduler}
    proc = subprocess.run([sys.executable, __file__, "--child", json.dumps(job)], env=env,
                          capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _line(label: str, r: dict, cores: int) -> str:
    n = r["points"]
    per_min = n / r["wall"] * 60
    cpu_bound = cores * 60 * n / r["cpu"] if r["cpu"] > 0 else float("nan")
    bad = f"  ({r['bad']} not done)" if r["bad"] else ""
    return (f"  {label:<46} {n:>4} pts {r['wall']:7.2f} s {per_min:7.0f}/min wall   "
            f"cpu {r['cpu']:6.2f} s {cpu_bound:7.0f}/min on {cores} cores{bad}")


def _median(runs: list[dict]) -> dict:
    return {"points": runs[0]["points"], "bad": max(r["bad"] for r in runs),
            "wall": statistics.median(r["wall"] for r in runs), "cpu": statistics.median(r["cpu"] for r in runs)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, nargs="+", default=[30, 200])
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--base-rev", default=BASE_REV, help="commit to compare with ('' for none)")
    ap.add_argument("--repeat", type=int, default=2, help="alternate runs per compared row (median)")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(json.loads(args.child))
        return
    n = args.workers
    print(f"sweep throughput: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"load average at start {os.getloadavg()[0]:.2f} (1 min); goal >= {GOAL:.0f} engagements/min "
          f"on 2 cores (issue 14 item 4)")
    trees = {"this tree": ROOT}
    tmp_base = None
    if args.base_rev:
        tmp_base = Path(tempfile.mkdtemp(prefix="sweep_base_"))
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.base_rev], capture_output=True,
                                 check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tmp_base)], input=archive, check=True)
        trees[f"base {args.base_rev}"] = tmp_base
    try:
        for name, tree in trees.items():       # first use of a tree compiles its static kernels once
            t0 = time.perf_counter()
            measure(tree, "cold", 1, n, jobs=1)
            print(f"  ({name}: kernel caches checked/warmed in {time.perf_counter() - t0:.1f} s, not counted)")
        compared = []
        for p in args.points:
            compared += [(f"--jobs {n}, cold process", "cold", p, n), (f"--jobs {n}, warm process", "warm", p, n)]
        compared += [(f"--jobs 1, warm process", "warm", args.points[0], 1),
                     (f"CLI clutch-twin sweep --jobs {n}", "cli", args.points[-1], n)]
        print(f"process pool, medians of {args.repeat} alternate runs per tree:")
        for label, mode, p, jobs in compared:
            runs: dict[str, list[dict]] = {k: [] for k in trees}
            for _ in range(args.repeat):
                for name, tree in trees.items():
                    runs[name].append(measure(tree, mode, p, n, jobs=jobs))
            med = {k: _median(v) for k, v in runs.items()}
            mine = med["this tree"]
            print(_line(label, mine, n))
            for name in trees:
                if name != "this tree":
                    b = med[name]
                    print(_line(f"  {name}", b, n) + f"   ratio wall x{b['wall'] / mine['wall']:.2f}, "
                          f"cpu x{b['cpu'] / mine['cpu']:.2f}")
            print(f"    {'meets' if mine['points'] / mine['wall'] * 60 >= GOAL else 'misses'} the goal "
                  f"(wall, load {os.getloadavg()[0]:.2f})")
        if not args.no_dask:
            p = args.points[0]
            print("Dask (this tree only):")
            print(_line(f"LocalCluster local:{n} (start-up included)",
                        measure(ROOT, "warm", p, n, scheduler=f"local:{n}"), n))
            print(_line(f"cluster already up ({n} workers, tcp)", measure(ROOT, "warm", p, n, scheduler="up"), n))
    finally:
        if tmp_base is not None:
            shutil.rmtree(tmp_base, ignore_errors=True)
    print(f"load average at end {os.getloadavg()[0]:.2f} (1 min); Dask rows: the CPU of the cluster's "
          "workers is not counted (not children of the sweep's process)")


if __name__ == "__main__":
    main()
