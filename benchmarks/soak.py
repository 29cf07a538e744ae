"""Soak: the composed DDS bench for 10 minutes on a looping program; memory, CPU, rate drift.

Runs ``clutch-twin launch --composed`` on ``config/hmcvt.yaml`` with a generated program
that engages and releases pack k1 again and again (a 2 s cycle: 1 s engaged against the
300 N m load, 1 s released) for ``--minutes`` (default 10), recording every topic.  Every
minute it prints the RSS and CPU use of the composed process (from /proc).  At the end it
reads the bag and prints, per periodic topic, the message rate of the first and the last
full minute and their drift, and the samples missing (stamp gaps on the 1 kHz truth
topics).  Goals (issue 9): RSS growth < 5 % from minute 1 to the end, no rate drift, no
missing samples in lockstep (``--lockstep``; in real time no period is skipped, so a
missing sample is one lost between the publisher and the recorder, e.g. a catch-up burst
deeper than the publisher's history, while the bag's /diagnostics report the overruns).

Run (with DDS kept local): unshare --net -- bash -c 'ip link set lo up &&
  .venv/bin/python benchmarks/soak.py [--minutes 10] [--lockstep]'
"""
from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clutch_twin.bag.reader import read_topics  # noqa: E402

CYCLE = """\
  - name: engage {i}
    set: {{valve: {{k1: 1.0}}, brake_current: 0.14}}
    wait: {{time: 1.0}}
  - name: release {i}
    set: {{valve: {{k1: 0.0}}, brake_current: 0.0}}
    wait: {{time: 1.0}}
"""
TOPICS = ["/bench/truth/joint_states", "/bench/truth/pressure/k1", "/bench/truth/temperature/k1",
          "/bench/sensors/torque_speed/input", "/bench/sensors/pressure/k1",
          "/bench/sensors/temperature/k1"]
TICK = os.sysconf("SC_CLK_TCK")


def looping_program(path: Path, seconds: float) -> None:
    cycles = max(1, int(seconds // 2.0) + 1)
    text = ("name: soak\ndescription: k1 engaged and released in 2 s cycles (soak)\nsteps:\n"
            "  - name: spin up\n    set: {motor_speed: 230.38, brake_current: 0.0, "
            "valve: {k1: 0.0}}\n    wait: {time: 1.0}\n")
    text += "".join(CYCLE.format(i=i) for i in range(cycles))
    path.write_text(text, encoding="utf-8")


def composed_pid(parent: int, timeout: float = 60.0) -> int | None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
            except OSError:
                continue
            if int(stat[1]) == parent and b"composed" in cmd:
                return int(pid)
        time.sleep(0.2)
    return None


def sample(pid: int) -> tuple[float, float]:
    """(RSS [MiB], CPU time [s]) of ``pid``."""
    rss = 0.0
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            rss = int(line.split()[1]) / 1024.0
    stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return rss, (int(stat[11]) + int(stat[12])) / TICK


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--lockstep", action="store_true")
    ap.add_argument("--out", type=Path, help="keep the bag here (default: a temporary dir)")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="clutch_twin_soak_"))
    bag = args.out or work / "soak"
    program = work / "soak.yaml"
    seconds = args.minutes * 60.0
    looping_program(program, seconds + 60.0)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(100, 200)),
               PYTHONPATH=str(ROOT), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [sys.executable, "-m", "clutch_twin.cli", "launch", "--composed", "--config",
           str(ROOT / "config" / "hmcvt.yaml"), "--program", str(program), "--record",
           str(bag), "--duration", str(seconds)] + (["--lockstep"] if args.lockstep else [])
    print(f"soak: {'lockstep' if args.lockstep else 'real time'}, composed, "
          f"{args.minutes:g} min, load average {os.getloadavg()[0]:.1f} at start", flush=True)
    launcher = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL,
                                stderr=open(work / "launch.log", "wb"))
    pid = composed_pid(launcher.pid)
    if pid is None:
        print("soak: the composed process did not start", file=sys.stderr)
        launcher.kill()
        return 1
    rows = []
    t0 = time.monotonic()
    last_cpu, last_t = sample(pid)[1], t0
    while launcher.poll() is None:
        time.sleep(min(60.0, max(0.0, t0 + 60.0 * (len(rows) + 1) - time.monotonic())))
        try:
            rss, cpu = sample(pid)
        except OSError:
            break
        now = time.monotonic()
        rows.append((rss, 100.0 * (cpu - last_cpu) / (now - last_t)))
        last_cpu, last_t = cpu, now
        print(f"minute {len(rows):3d}: RSS {rss:7.1f} MiB  CPU {rows[-1][1]:5.1f} %  "
              f"(load {os.getloadavg()[0]:.1f})", flush=True)
    code = launcher.wait()
    print(f"launcher exit code {code}; its summary: "
          + (work / "launch.log").read_text(errors="replace").strip().splitlines()[-2:][0])
    if len(rows) >= 2:
        growth = 100.0 * (rows[-1][0] / rows[0][0] - 1.0)
        print(f"RSS growth minute 1 -> {len(rows)}: {growth:+.2f} % (goal < 5 %)")
    data = read_topics(bag, TOPICS)
    if args.lockstep and TOPICS[0] in data:
        stamps = np.asarray(data[TOPICS[0]].t, dtype=float)
        print(f"lockstep: {stamps.max() - stamps.min():.1f} s simulated in "
              f"{time.monotonic() - t0:.0f} s of wall time "
              f"({(stamps.max() - stamps.min()) / (time.monotonic() - t0) * 1e3:.0f} periods/s)")
    for topic in TOPICS:
        if topic not in data:
            print(f"{topic}: not recorded")
            continue
        t = np.asarray(data[topic].log_t, dtype=float)
        start = t.min()
        per_min = np.bincount(((t - start) // 60.0).astype(int))
        full = per_min[:-1] if len(per_min) > 1 else per_min
        first, last = full[0] / 60.0, full[-1] / 60.0
        line = (f"{topic}: {first:8.1f} Hz first minute, {last:8.1f} Hz last full minute, "
                f"drift {100.0 * (last / first - 1.0):+.2f} %")
        if topic.startswith("/bench/truth/joint_states") or topic.endswith("pressure/k1"):
            stamps = np.asarray(data[topic].t, dtype=float)
            gaps = np.diff(stamps)
            missing = int(np.sum(np.round(gaps[gaps > 1.5e-3] / 1e-3) - 1))
            line += f", {missing} sample(s) missing"
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
