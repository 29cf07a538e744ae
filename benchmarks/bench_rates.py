"""Which topic rates the DDS wiring holds: `clutch-twin launch` in real time, recorded.

For each mode (``--composed``: every device in one process on one executor; and
one process per device) it runs ``config/programs/hm1_to_hm2.yaml`` on
``config/hmcvt.yaml`` for ``--duration`` seconds of wall time (default 30) with
the recorder, then reads the bag and prints per topic: messages, achieved rate,
nominal rate, p50/p99 of the period error (from header stamps), samples missing
(stamp gaps longer than 1.5 nominal periods), and the CPU time per process (from
/proc, sampled while the bench runs).  Goals (issue 4): composed mode holds
1 kHz on the sensor and truth topics with no missing samples; one process per
device holds >= 250 Hz on them.

Run: .venv/bin/python benchmarks/bench_rates.py [--duration 30] [--mode composed|processes|both]

Separation bench (issue 10: the DDS clutch_plant holds 1 kHz with the plate stack in composed
mode, ``truth/plates/k1`` at 1 kHz and ``truth/temperature_field/k1`` at 10 Hz included):
``--config config/separation_bench.yaml --program config/programs/separation.yaml --mode composed``.
The plant's share of a core and its overrun report (from the launcher's summary) are printed.
"""
from __future__ import annotations

import argparse
import os
import platform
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
from clutch_twin.bag.topics import bench_topics, full_name, plate_topics  # noqa: E402

CLK = os.sysconf("SC_CLK_TCK")


def _cpu_of(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK
    except (OSError, IndexError, ValueError):
        return None


def _node_processes(root_pid: int) -> dict[int, str]:
    """pid -> label of the launcher process and every descendant."""
    out = {}
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        children.setdefault(ppid, []).append(int(entry.name))
    stack = [root_pid]
    while stack:
        pid = stack.pop()
        try:
            cmd = (Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode().strip())
        except OSError:
            continue
        label = "launcher"
        for part in cmd.split():
            if part.startswith("clutch_twin.nodes."):
                label = part.split(".")[-1]
        out[pid] = label
        stack.extend(children.get(pid, []))
    return out


def analyse(bag: Path, packs: list[str]) -> list[tuple]:
    """(topic, count, rate, nominal, p50 err, p99 err, missing) per periodic topic."""
    specs = [s for s in bench_topics(packs) if s.rate_hz and s.direction in ("sensor", "truth")]
    data = read_topics(bag, None)
    specs += [s for s in plate_topics(packs) if full_name(s.name) in data]
    rows = []
    for s in specs:
        td = data.get(full_name(s.name))
        if td is None or len(td.t) < 3:
            rows.append((s.name, 0 if td is None else len(td.t), 0.0, s.rate_hz, np.nan, np.nan, np.nan))
            continue
        t = np.sort(np.asarray(td.t, dtype=float))
        dt = np.diff(t)
        nominal = 1.0 / s.rate_hz
        # period error of the arrivals at the recorder (its log time = reception time); the
        # header stamps are the model's period grid, so gaps in them are samples missing
        err = np.abs(np.diff(np.sort(np.asarray(td.log_t, dtype=float))) - nominal)
        missing = int(np.sum(np.maximum(np.round(dt / nominal) - 1, 0)[dt > 1.5 * nominal]))
        rate = (len(t) - 1) / (t[-1] - t[0])
        rows.append((s.name, len(t), rate, s.rate_hz, float(np.percentile(err, 50)),
                     float(np.percentile(err, 99)), missing))
    return rows


def node_cpu(bag: Path) -> dict[str, float]:
    """Last ``cpu_seconds`` each node reported on ``/diagnostics`` in ``bag`` (thread CPU time
    of its callbacks: the node's own load, whatever else runs on the machine)."""
    from clutch_twin.view.bagsource import _diagnostic_events
    out: dict[str, float] = {}
    for ev in _diagnostic_events(bag, ["/diagnostics"], 0.0):
        for st in ev["data"]:
            if "cpu_seconds" in st["values"]:
                out[st["name"].rsplit("/", 1)[-1]] = float(st["values"]["cpu_seconds"])
    return out


def model_seconds(bag: Path) -> float:
    """Model time the plant ran: the span of ``truth/joint_states`` header stamps [s]."""
    td = read_topics(bag, [full_name("truth/joint_states")])[full_name("truth/joint_states")]
    return float(td.t[-1] - td.t[0]) if len(td.t) > 1 else 0.0


def long_program(program: Path, duration: float, folder: Path) -> Path:
    """``program`` followed by a hold, so the bench runs about ``duration`` s after the start."""
    import yaml
    data = yaml.safe_load(program.read_text())
    data["steps"].append({"name": "hold for the measurement", "wait": {"time": max(duration - 5.0, 1.0)}})
    out = folder / "program.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def run_mode(mode: str, duration: float, program: Path, config: Path = ROOT / "config" / "hmcvt.yaml",
             packs: list[str] | None = None, lockstep: bool = False) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "bag"
        program = long_program(program, duration, Path(tmp))
        env = dict(os.environ)
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        env["ROS_DOMAIN_ID"] = str(random.randint(120, 200))
        cmd = [sys.executable, "-m", "clutch_twin.cli", "launch", "--config",
               str(config), "--program", str(program), "--record", str(bag),
               "--duration", str(duration + 5.0)]
        if mode == "composed":
            cmd.append("--composed")
        if lockstep:
            cmd.append("--lockstep")
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True)
        cpu_first: dict[int, tuple[str, float]] = {}
        cpu_last: dict[int, tuple[str, float]] = {}
        while proc.poll() is None:
            for pid, label in _node_processes(proc.pid).items():
                c = _cpu_of(pid)
                if c is not None:
                    cpu_first.setdefault(pid, (label, c))
                    cpu_last[pid] = (label, c)
            time.sleep(0.5)
        wall = time.monotonic() - t0
        output = proc.stdout.read() if proc.stdout else ""
        print(f"\n== mode: {mode} ({'all devices in one process' if mode == 'composed' else 'one process per device'}), "
              f"{wall:.1f} s wall, exit code {proc.returncode}")
        if proc.returncode not in (0, 1) or not bag.exists():
            print(output[-3000:])
            return
        print("period error = |arrival interval at the recorder - nominal period|; missing = gaps "
              "in the header stamps (the model's period grid)")
        print(f"{'topic':<30}{'msgs':>8}{'rate Hz':>10}{'nominal':>9}{'p50 err ms':>12}{'p99 err ms':>12}"
              f"{'missing':>9}")
        for name, n, rate, nominal, p50, p99, missing in analyse(bag, packs or ["k1", "k2"]):
            print(f"{name:<30}{n:>8}{rate:>10.1f}{nominal:>9.0f}{p50 * 1e3:>12.3f}{p99 * 1e3:>12.3f}"
                  f"{missing:>9}")
        for line in output.splitlines():
            if line.startswith("clutch-twin launch: overruns") or "program" in line and "aborted" in line:
                print(line[:400])
        cpu = node_cpu(bag)
        if cpu:
            sim = model_seconds(bag)
            print(f"CPU in each node's callbacks (last /diagnostics cpu_seconds) per simulated second "
                  f"({sim:.2f} s simulated): " + ", ".join(
                      f"{k} {v / max(sim, 1e-9) * 1e3:.0f} ms/s" for k, v in sorted(cpu.items())))
        print("CPU per process (share of one core over the run, from /proc):")
        for pid, (label, c1) in sorted(cpu_last.items(), key=lambda kv: kv[1][0]):
            c0 = cpu_first[pid][1]
            print(f"  {label:<22} pid {pid:<8} {100.0 * (c1 - c0) / max(wall, 1e-9):6.1f} %  "
                  f"({c1 - c0:.2f} s CPU)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--mode", choices=("composed", "processes", "both"), default="both")
    parser.add_argument("--program", default=str(ROOT / "config" / "programs" / "hm1_to_hm2.yaml"))
    parser.add_argument("--config", default=str(ROOT / "config" / "hmcvt.yaml"),
                        help="bench params file (default config/hmcvt.yaml)")
    parser.add_argument("--lockstep", action="store_true",
                        help="lockstep time (rates are then not real time; the CPU seconds per "
                             "process per simulated second are the nodes' cost, independent of load)")
    args = parser.parse_args()
    from clutch_twin.bench.config_model import load_bench_config
    packs = list(load_bench_config(Path(args.config), []).packs)
    print(f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}; bench {args.config}")
    modes = ("composed", "processes") if args.mode == "both" else (args.mode,)
    for mode in modes:
        run_mode(mode, args.duration, Path(args.program), Path(args.config), packs, args.lockstep)
        print(f"load average after the run: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
