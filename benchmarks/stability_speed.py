"""Speed of ``clutch-twin analyze stability`` on one dry-clutch engagement (goal: < 5 s).

Without ``--bag`` it writes a bag of a SYNTHETIC fast engagement (not the
twin's torsional physics: clamp load on the study's exponential profile,
70 N -> 4.2 kN closing in 1.2 s, slip falling linearly from 2000 r/min to lock-up
at 1.1 s, mu 0.45), 1 kHz clamp load and joint states, then times the
analysis three ways: the eigen-analysis on arrays (2000 steps/s), the whole
verb without plots (bag read + analysis), and the verb with ``--plot`` (plus
the time simulation, the wavelet transform and two PNGs).  Each is the
median of ``--repeat`` runs in fresh processes (imports included, as a user
sees it).

Usage::

    .venv/bin/python benchmarks/stability_speed.py [--bag BAG] [--repeat 3]
"""
from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clutch_twin.bag import messages as MSG  # noqa: E402
from clutch_twin.bag.wrench import WRENCH_STAMPED_TYPE, encode_wrench_stamped  # noqa: E402
from clutch_twin.bag.writer import BagWriter  # noqa: E402
from clutch_twin.programs.profiles import exponential_profile  # noqa: E402


def synthetic_bag(path: Path) -> None:
    dt, t_kiss, t_lock = 1e-3, 0.2, 1.3
    t = np.arange(0.0, 1.8, dt)
    w = np.array([exponential_profile(x - t_kiss, 70.0, 4200.0, 1.2, 0.4) if x >= t_kiss else 0.0
                  for x in t])
    slip = np.clip(2000 * math.pi / 30 * (1 - (t - t_kiss) / (t_lock - t_kiss)), 0.0, 209.44)
    torque = 2 * 0.45 * w * 0.0936
    with BagWriter(path) as bag:
        hc = bag.add_topic("/bench/sensors/clamp_load/c1", WRENCH_STAMPED_TYPE)
        hj = bag.add_topic("/bench/truth/joint_states", "sensor_msgs/msg/JointState")
        for ti, wi, si, qi in zip(t, w, slip, torque):
            ns = int(round(ti * 1e9))
            bag.write(hc, ns, encode_wrench_stamped(ns, (0.0, 0.0, float(wi)), frame_id="c1"))
            bag.write(hj, ns, MSG.encode_joint_state(ns, ["c1"], [0.0], [si], [qi]))


def timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT,
                   env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bag", help="analyse this bag instead of the synthetic one")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(args.bag) if args.bag else Path(tmp) / "engagement"
        if not args.bag:
            synthetic_bag(bag)
        from clutch_twin.analysis import stability as ST
        sig, clutch = ST.read_signals(bag)
        t0 = time.perf_counter()
        res = ST.analyse(sig, simulate=False)
        t_arrays = time.perf_counter() - t0
        py = sys.executable
        verb = [py, "-m", "clutch_twin.cli", "analyze", "stability", str(bag)]
        t_cli = statistics.median(timed(verb) for _ in range(args.repeat))
        t_plot = statistics.median(timed(verb + ["--plot", str(Path(tmp) / "plots")])
                                   for _ in range(args.repeat))
    eng = (res.t_lock or res.t[-1]) - res.t_kiss
    print(f"engagement {eng:.3f} s, {len(res.t)} analysis steps ({len(res.t) / (res.t[-1] - res.t[0]):.0f}/s)"
          + (" [synthetic bag]" if not args.bag else f" [{bag}]"))
    print(f"eigen-analysis on arrays (in process):      {t_arrays:6.2f} s")
    print(f"analyze stability BAG (process, no plots):  {t_cli:6.2f} s   goal < 5 s")
    print(f"analyze stability BAG --plot DIR:           {t_plot:6.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
