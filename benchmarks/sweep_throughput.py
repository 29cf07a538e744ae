"""Sweep throughput: engagements per minute of ``clutch-twin sweep`` on each backend.

The full engage.yaml engagement on config/hmcvt.yaml (3 s spin-up, engagement,
2 s after lock-up: about 5.4 s simulated per point), no bags, a grid of
``--points`` values of clutch_plant.k1.mu_slip x solenoid_valve.k1.line_pressure,
run through :func:`clutch_twin.bench.sweep.run_sweep` (validation, streaming
and all) on:

* the local process pool (``--jobs 1`` and ``--jobs N``),
* a Dask LocalCluster of N workers on 127.0.0.1 (``--scheduler local:N``),
  its start-up included and, separately, excluded (a cluster already up).

* the process pool again with the numba driveline kernels (``CLUTCH_TWIN_JIT=1``,
  issue 14 item 4; the workers inherit the variable; the kernel cache warmed by one
  run first, so the figures exclude compilation, which a cold cache adds once per
  worker and mode, about 1 s each).

Wall time per backend, engagements per minute, and the machine's load average
at the start (other work on the machine slows every figure).  The goal of issue 14
item 4 (>= 2000 engagements/min on 2 cores) is for the faster in-process core,
not for these backends; it is printed for reference.

Run: .venv/bin/python benchmarks/sweep_throughput.py [--points 30] [--workers 2]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("PYTHONPATH", str(ROOT))  # so Dask's worker processes import this tree

from clutch_twin.bench.sweep import run_sweep  # noqa: E402

CONFIG = str(ROOT / "config" / "hmcvt.yaml")
PROGRAM = str(ROOT / "config" / "programs" / "engage.yaml")


def grid(n: int) -> list[str]:
    a = max(1, int(round(n ** 0.5)))
    b = max(1, -(-n // a))
    mus = [f"{0.04 + 0.08 * i / max(1, a - 1):.4f}" for i in range(a)]
    ps = [f"{3.0e6 + 1.0e6 * j / max(1, b - 1):.6g}" for j in range(b)]
    return [f"clutch_plant.k1.mu_slip={','.join(mus)}", f"solenoid_valve.k1.line_pressure={','.join(ps)}"]


def timed(label: str, vary: list[str], **kw: object) -> tuple[float, int]:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        rows = run_sweep(CONFIG, PROGRAM, vary, Path(tmp) / "s", quiet=True, **kw)
        dt = time.perf_counter() - t0
    bad = sum(r["status"] != "done" for r in rows)
    print(f"  {label:<44} {len(rows):>4} points {dt:8.2f} s  {len(rows) / dt * 60:8.0f} engagements/min"
          + (f"  ({bad} not done)" if bad else ""))
    return dt, len(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=30)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    args = ap.parse_args()
    n = args.workers
    vary = grid(args.points)
    print(f"sweep throughput: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"load average at start {os.getloadavg()[0]:.1f} (1 min)")
    timed("process pool, --jobs 1", vary, jobs=1)
    timed(f"process pool, --jobs {n}", vary, jobs=n)
    timed(f"Dask LocalCluster local:{n} (start-up included)", vary, scheduler=f"local:{n}")
    # a cluster that is already up: start it, then time the sweep against its address
    from distributed import LocalCluster
    with LocalCluster(n_workers=n, threads_per_worker=1, host="127.0.0.1", dashboard_address=None) as c:
        timed(f"Dask cluster already up ({n} workers, tcp)", vary, scheduler=c.scheduler_address)
    os.environ["CLUTCH_TWIN_JIT"] = "1"
    timed("warm-up of the kernel cache (numba, --jobs 1)", vary[:1], jobs=1)
    timed("process pool, --jobs 1, numba kernels", vary, jobs=1)
    timed(f"process pool, --jobs {n}, numba kernels", vary, jobs=n)
    del os.environ["CLUTCH_TWIN_JIT"]
    print(f"  issue 14 item 4 goal (faster core, not these backends): >= 2000 engagements/min on 2 cores; "
          f"load average at end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
