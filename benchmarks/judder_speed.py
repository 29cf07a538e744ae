"""Speed of the centrifugal-clutch dyno and of ``analyze judder`` (issue 12 goals).

Prints: one cycle in-process with the full bag (accelerometers at 5120 Hz included):
real-time factor (goal >= 10); the 100-cycle judder_100 program without accelerometer
recording: wall time (goal < 5 min); ``analyze judder`` on that bag: wall time (goal < 30 s).
Wall and CPU (process) times are both printed: the machine may be shared.  The one-cycle run
is the first in a fresh process (imports and first-use costs included) writing a new bag
directory, as ``clutch-twin run`` does; its CPU time is split into user and system time.

    PYTHONPATH=. python benchmarks/judder_speed.py [--skip-100] [--keep]
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import resource
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from clutch_twin.bench.centrifugal import dyno_yaml, load_dyno_config, run_dyno  # noqa: E402
from clutch_twin.cli import main  # noqa: E402
from clutch_twin.programs.schema import load_program  # noqa: E402

CONFIG = REPO / "config" / "centrifugal_dyno.yaml"


def timed(fn):
    w0, c0 = time.perf_counter(), time.process_time()
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    out = fn()
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    timed.split = (r1.ru_utime - r0.ru_utime, r1.ru_stime - r0.ru_stime)
    return out, time.perf_counter() - w0, time.process_time() - c0


def bag_mib(path: Path) -> float:
    return sum(f.stat().st_size for f in path.iterdir()) / 2 ** 20


def main_() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--skip-100", action="store_true")
    ap.add_argument("--keep", action="store_true", help="keep the bags (about 0.9 GB)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="judder_speed_"))
    try:
        measure(args, tmp)
    finally:
        if args.keep:
            print(f"bags kept in {tmp}", file=sys.stderr)
        else:
            shutil.rmtree(tmp, ignore_errors=True)


def measure(args: argparse.Namespace, tmp: Path) -> None:
    text = (REPO / "config" / "programs" / "judder_3.yaml").read_text()
    one = tmp / "judder_1.yaml"
    one.write_text(re.sub(r"repeat: 3", "repeat: 1", text).replace("name: judder_3", "name: judder_1"))
    print("load average (1, 5, 15 min) at start: " + ", ".join(f"{x:.1f}" for x in os.getloadavg()))
    cfg = load_dyno_config(CONFIG)
    res, wall, cpu = timed(lambda: run_dyno(cfg, load_program(one, []), tmp / "one"))
    sim = res["duration"]
    print(f"one cycle, full bag ({res['messages']} messages, accelerometers at 5120 Hz): "
          f"{sim:.1f} s simulated in {wall:.2f} s wall / {cpu:.2f} s CPU -> RTF {sim / wall:.1f} "
          f"(wall), {sim / cpu:.1f} (CPU: {timed.split[0]:.2f} s user, {timed.split[1]:.2f} s "
          f"system: page faults, writing the {bag_mib(tmp / 'one'):.0f} MiB bag to a new file)")
    if args.skip_100:
        return
    cfg = load_dyno_config(CONFIG, ["drive_motor.record_accelerometers=false"])
    prog = load_program(REPO / "config" / "programs" / "judder_100.yaml", [])
    res, wall, cpu = timed(lambda: run_dyno(cfg, prog, tmp / "hundred"))
    print(f"100 cycles without accelerometers: {res['duration']:.0f} s simulated in {wall:.1f} s "
          f"wall / {cpu:.1f} s CPU (RTF {res['duration'] / wall:.1f}); {res['messages']} messages; "
          f"drum {res['final_drum_temperature']:.1f} degC at the end")
    (tmp / "hundred" / "clutch_twin_config.yaml").write_text(dyno_yaml(cfg))
    import contextlib
    import io
    with contextlib.redirect_stdout(io.StringIO()):     # the report itself is not the figure
        rc, wall, cpu = timed(lambda: main(["analyze", "judder", str(tmp / "hundred"), "--json"]))
    print(f"analyze judder on the 100-cycle bag: {wall:.1f} s wall / {cpu:.1f} s CPU (exit {rc})",
          file=sys.stderr)
    print("load average (1, 5, 15 min) at the end: " + ", ".join(f"{x:.1f}" for x in os.getloadavg()),
          file=sys.stderr)


if __name__ == "__main__":
    main_()
