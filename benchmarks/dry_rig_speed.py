"""Speed of the dry-clutch rig: RTF of the fast engagement in-process with the full bag
(goal >= 20), and ``analyze stability`` of that engagement (goal < 5 s).

The run is ``config/dry_clutch_rig.yaml`` with ``config/programs/dry_fast.yaml`` (2 s
simulated, every bench topic at its rate into an mcap bag); RTF = simulated time / wall
time of :func:`clutch_twin.bench.runner.run_program` (config loaded beforehand), best of
``--repeat`` runs.  The analysis is timed in process (bag read + eigen-analysis, and with
the time simulation and plots) and as the CLI in a fresh process (imports included).

Usage::

    .venv/bin/python benchmarks/dry_rig_speed.py [--repeat 3]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clutch_twin.bench.config_model import load_bench_config  # noqa: E402
from clutch_twin.bench.runner import run_program  # noqa: E402
from clutch_twin.programs import load_program  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cfg = load_bench_config(ROOT / "config" / "dry_clutch_rig.yaml")
    prog = load_program(ROOT / "config" / "programs" / "dry_fast.yaml", cfg.packs)
    with tempfile.TemporaryDirectory() as tmp:
        walls, cpus = [], []
        for i in range(args.repeat):
            out = Path(tmp) / f"run{i}"
            t0, c0 = time.perf_counter(), time.process_time()
            res = run_program(cfg, prog, out)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        wall, cpu = min(walls), min(cpus)
        print(f"dry_fast.yaml in-process with the full bag: {res.duration:.2f} s simulated, "
              f"{res.messages} messages, wall {wall:.3f} s -> RTF {res.duration / wall:.1f} (goal >= 20); "
              f"CPU time {cpu:.3f} s -> {res.duration / cpu:.1f} per CPU-second")
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_program(cfg, prog, None)
        w2, c2 = time.perf_counter() - t0, time.process_time() - c0
        print(f"  without a bag: wall {w2:.3f} s -> RTF {res.duration / w2:.1f}; CPU {c2:.3f} s -> "
              f"{res.duration / c2:.1f}")
        bag = Path(tmp) / "run0"
        from clutch_twin.analysis import stability as ST
        t0 = time.perf_counter()
        sig, clutch = ST.read_signals(bag)
        r = ST.analyse(sig, simulate=False)
        t_an = time.perf_counter() - t0
        t0 = time.perf_counter()
        r = ST.analyse(sig, simulate=True)
        ST.plot_result(r, Path(tmp) / "plots", clutch)
        t_plot = time.perf_counter() - t0
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        cli = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "clutch_twin.cli", "analyze", "stability", str(bag)],
                           check=True, stdout=subprocess.DEVNULL, env=env, cwd=ROOT)
            cli.append(time.perf_counter() - t0)
    print(f"analyze stability of that engagement ({len(r.t)} steps, "
          f"{(r.t_lock or r.t[-1]) - r.t_kiss:.3f} s engagement):")
    print(f"  in process, bag read + eigen-analysis: {t_an:.2f} s (goal < 5 s)")
    print(f"  in process, + time simulation, CWT and two PNGs: {t_plot:.2f} s")
    print(f"  CLI in a fresh process (imports included), best of {args.repeat}: {min(cli):.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
