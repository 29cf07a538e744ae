"""Speed of the bag path of an in-process run: from the samples handed to the recording to the
bag closed (issue 14 item 4).

The calls a ``run_program(hmcvt.yaml, hm1_to_hm2.yaml, out)`` makes on its
:class:`~clutch_twin.bench.recording.BenchRecording` (period(), plates(),
commands, status, e-stop, temperature fields; 35 235 messages, 4.74 s simulated)
are captured once, then replayed into a new bag with no device model running:

* ``periods``: period() / plates() per device period, as the runner records today;
* ``blocks10`` / ``blocks1000``: the same samples as numpy blocks
  (:meth:`BenchRecording.block`, 10 or 1000 periods each, the events of those periods
  queued before, end_block) — what a compiled period loop hands over; only in trees
  that have block().

Timed: BagWriter() to close() (encoding, log-time merge, mcap/sqlite3 layout,
metadata, fsyncs), CPU (process_time) and wall, best of ``--repeat`` replays in one
process (the typestore loaded beforehand); and one replay in a fresh process
including the rosbags typestore load.  With ``--before DIR`` (e.g. ``git -C
/work/main archive 192fa00 | tar -x -C DIR``) the replays run alternately in
that tree and this one, each in its own interpreter, and the ratio is printed.
The bags of both trees are compared byte for byte.  ``fresh, no cache``: the
fresh process with the message-definition cache off (``CLUTCH_TWIN_MSGDEF_CACHE=``),
as the very first bag on a machine.

``--runs``: also ``run_program`` itself, with the full bag and without, in both
trees (alternately, own processes, best of 5): the difference is the bag's share
of a real run through the runner's period() path.

Run: .venv/bin/python benchmarks/bag_path_speed.py [--before DIR] [--storage mcap] [--runs]
"""
from __future__ import annotations

import argparse
import hashlib
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CAPTURE = Path(tempfile.gettempdir()) / "clutch_twin_bag_path_capture.pkl"


# --------------------------------------------------------------------------- capture

def capture(path: Path) -> None:
    """Run hm1_to_hm2 with a bag and keep every call made on its BenchRecording."""
    sys.path.insert(0, str(ROOT))
    from clutch_twin.bench import runner
    from clutch_twin.bench.config_model import load_bench_config
    from clutch_twin.bench.recording import BenchRecording
    from clutch_twin.programs.schema import load_program

    ops: list[tuple] = []
    init: dict[str, Any] = {}

    class Capturing(BenchRecording):
        def __init__(self, writer, packs, joint_names, **kw):
            init.update(packs=list(packs), joint_names=list(joint_names), **kw)
            init["plates"] = []
            super().__init__(writer, packs, joint_names, **kw)

        def add_plates(self, k, joint_names):
            init["plates"].append((k, list(joint_names)))
            super().add_plates(k, joint_names)

        def period(self, stamp_ns, truth, readings, pressures, *flags):
            ops.append(("period", stamp_ns, list(truth.position), list(truth.velocity),
                        list(truth.effort), dict(truth.temperature),
                        {f: dict(getattr(readings, f)) for f in
                         ("speed", "torque", "clamp_load", "pressure", "temperature")},
                        list(pressures), flags))
            super().period(stamp_ns, truth, readings, pressures, *flags)

        def plates(self, stamp_ns, k, position, velocity, effort):
            ops.append(("plates", stamp_ns, k, list(position), list(velocity), list(effort)))
            super().plates(stamp_ns, k, position, velocity, effort)

        def temperature_field(self, stamp_ns, k, field):
            ops.append(("temperature_field", stamp_ns, k, field.copy()))
            super().temperature_field(stamp_ns, k, field)

        def command(self, rel, stamp_ns, value):
            ops.append(("command", rel, stamp_ns, value))
            super().command(rel, stamp_ns, value)

        def estop(self, stamp_ns, value):
            ops.append(("estop", stamp_ns, value))
            super().estop(stamp_ns, value)

        def status(self, *args, **kw):
            ops.append(("status", args, kw))
            super().status(*args, **kw)

    cfg = load_bench_config(ROOT / "config" / "hmcvt.yaml")
    prog = load_program(ROOT / "config" / "programs" / "hm1_to_hm2.yaml", cfg.packs)
    runner.BenchRecording = Capturing
    try:
        with tempfile.TemporaryDirectory() as tmp:
            res = runner.run_program(cfg, prog, Path(tmp) / "bag")
    finally:
        runner.BenchRecording = BenchRecording
    with path.open("wb") as f:
        pickle.dump({"init": init, "ops": ops, "messages": res.messages,
                     "duration": res.duration}, f)


# --------------------------------------------------------------------------- replay

def _prepared(ops: list[tuple]) -> list[tuple]:
    """The ops with the truth/readings objects built (not timed)."""
    out = []
    for op in ops:
        if op[0] == "period":
            _, stamp, pos, vel, eff, temp, rd, pressures, flags = op
            out.append(("period", stamp, SimpleNamespace(position=pos, velocity=vel, effort=eff,
                                                         temperature=temp),
                        SimpleNamespace(**rd), pressures, flags))
        else:
            out.append(op)
    return out


def replay_periods(rec: Any, ops: list[tuple]) -> None:
    for op in ops:
        kind = op[0]
        if kind == "period":
            rec.period(op[1], op[2], op[3], op[4], *op[5])
        elif kind == "plates":
            rec.plates(*op[1:])
        elif kind == "command":
            rec.command(*op[1:])
        elif kind == "status":
            rec.status(*op[1], **op[2])
        elif kind == "estop":
            rec.estop(*op[1:])
        else:
            rec.temperature_field(*op[1:])


def as_blocks(init: dict[str, Any], ops: list[tuple], size: int) -> list[tuple]:
    """The ops regrouped: per ``size`` periods, the events, then one block per topic."""
    import numpy as np

    packs = [k for k in init["packs"] if k not in set(init.get("actuated", ()))]
    actuated = list(init.get("actuated", ()))
    segments: list[tuple[list[tuple], dict[str, tuple[list, list]]]] = []
    events: list[tuple] = []
    rows: dict[str, tuple[list, list]] = {}
    periods = 0

    def add(rel: str, stamp: int, row: list[float]) -> None:
        r = rows.setdefault(rel, ([], []))
        r[0].append(stamp)
        r[1].append(row)
    for op in ops:
        if op[0] == "period":
            _, stamp, pos, vel, eff, temp, rd, pressures, (fast, pressure, tt, ir) = op
            add("truth/joint_states", stamp, pos + vel + eff)
            for k, p in zip(packs, pressures):
                add(f"truth/pressure/{k}", stamp, [p, 0.0])
            if fast:
                for k in actuated:
                    add(f"sensors/clamp_load/{k}", stamp, [rd["clamp_load"][k]])
                for side in ("input", "output"):
                    add(f"sensors/torque_speed/{side}", stamp, [rd["speed"][side], rd["torque"][side]])
            for due, kind, src in ((pressure, "sensors/pressure", rd["pressure"]),
                                   (tt, "truth/temperature", temp),
                                   (ir, "sensors/temperature", rd["temperature"])):
                if due:
                    for k in packs:
                        add(f"{kind}/{k}", stamp, [src[k], 0.0])
            periods += 1
        elif op[0] == "plates":
            add(f"truth/plates/{op[2]}", op[1], op[3] + op[4] + op[5])
        else:
            events.append(op)
        if op[0] == "period" and periods % size == 0:
            segments.append((events, rows))
            events, rows = [], {}
    if rows or events:
        segments.append((events, rows))
    out = []
    for ev, rw in segments:
        first = min(s[0][0] for s in rw.values()) if rw else None
        out.append((ev, first, {rel: (np.array(s, dtype=np.int64), np.array(v, dtype=np.float64))
                                for rel, (s, v) in rw.items()}))
    return out


def replay_blocks(rec: Any, segments: list[tuple]) -> None:
    """The segments' events, end_block, then one block per topic (fresh arrays, not copied)."""
    for events, first, blocks in segments:
        replay_periods(rec, events)
        if first is not None:
            rec.end_block(first)
        for rel, (stamps, values) in blocks.items():
            rec.block(rel, stamps, values, copy=False)


def replay(tree: Path, capture_path: Path, mode: str, storage: str, repeat: int,
           keep: Path | None) -> list[tuple[float, float]]:
    """(CPU, wall) [s] of ``repeat`` replays in this interpreter (``tree``'s clutch_twin)."""
    sys.path.insert(0, str(tree))
    from clutch_twin.bag.writer import BagWriter, default_typestore
    from clutch_twin.bench.recording import BenchRecording

    with capture_path.open("rb") as f:
        cap = pickle.load(f)
    init, ops = cap["init"], _prepared(cap["ops"])
    kw = {k: v for k, v in init.items() if k not in ("packs", "joint_names", "plates")}
    segments = as_blocks(init, cap["ops"], int(mode[6:])) if mode.startswith("blocks") else None
    cold = repeat == 0
    if not cold:
        default_typestore()
    times = []
    for i in range(max(repeat, 1)):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "bag"
            c0, t0 = time.process_time(), time.perf_counter()
            writer = BagWriter(out, storage=storage)
            rec = BenchRecording(writer, init["packs"], init["joint_names"], **kw)
            for k, names in init["plates"]:
                rec.add_plates(k, names)
            if segments is None:
                replay_periods(rec, ops)
            else:
                replay_blocks(rec, segments)
            rec.flush()
            writer.close()
            times.append((time.process_time() - c0, time.perf_counter() - t0))
            assert rec.count == cap["messages"], (rec.count, cap["messages"])
            if keep is not None and i == 0:
                keep.mkdir(parents=True, exist_ok=True)
                for p in out.iterdir():
                    (keep / p.name).write_bytes(p.read_bytes())
    return times


# --------------------------------------------------------------------------- driver

_RUN_SNIPPET = """
import math, sys, tempfile, time
from pathlib import Path
from clutch_twin.bench.config_model import load_bench_config
from clutch_twin.bench.runner import run_program
from clutch_twin.programs.schema import load_program
root = Path(sys.argv[1])
cfg = load_bench_config(root / "config" / "hmcvt.yaml")
prog = load_program(root / "config" / "programs" / "hm1_to_hm2.yaml", cfg.packs)
for bag in (True, False):
    wall = cpu = math.inf
    for _ in range(5):
        with tempfile.TemporaryDirectory() as tmp:
            t0, c0 = time.perf_counter(), time.process_time()
            run_program(cfg, prog, Path(tmp) / "bag" if bag else None)
            wall, cpu = min(wall, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    print(cpu, wall)
"""


def _run_program_times(tree: Path) -> list[list[float]]:
    """[[CPU, wall] with the bag, [CPU, wall] without] [s] of run_program in ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1")
    out = subprocess.run([sys.executable, "-c", _RUN_SNIPPET, str(tree)], env=env,
                         capture_output=True, text=True, check=True)
    return [[float(x) for x in line.split()] for line in out.stdout.strip().splitlines()[-2:]]


def _run_tree(tree: Path, mode: str, storage: str, repeat: int, keep: Path | None,
              **env_extra: str) -> list[list[float]]:
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1", **env_extra)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--replay", str(tree), "--mode", mode,
           "--storage", storage, "--repeat", str(repeat)]
    if keep is not None:
        cmd += ["--keep", str(keep)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return [[float(x) for x in line.split()] for line in out.stdout.strip().splitlines()]


def _digest(bag: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(bag.iterdir())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, help="tree of the commit before (git archive)")
    ap.add_argument("--storage", default="mcap", choices=("mcap", "sqlite3"))
    ap.add_argument("--repeat", type=int, default=7, help="replays per process (best of)")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds of processes")
    ap.add_argument("--recapture", action="store_true")
    ap.add_argument("--runs", action="store_true", help="also time run_program with/without bag")
    ap.add_argument("--replay", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--mode", default="periods", help=argparse.SUPPRESS)
    ap.add_argument("--keep", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.replay is not None:
        for cpu, wall in replay(args.replay, CAPTURE, args.mode, args.storage, args.repeat, args.keep):
            print(cpu, wall)
        return 0
    if args.recapture or not CAPTURE.exists():
        capture(CAPTURE)
    with CAPTURE.open("rb") as f:
        cap = pickle.load(f)
    print(f"hm1_to_hm2 on hmcvt.yaml: {cap['messages']} messages, {cap['duration']:.3f} s simulated; "
          f"storage {args.storage}; load: {os.getloadavg()[0]:.2f} (1-min)")
    trees = [("this tree", ROOT)] + ([("before", args.before)] if args.before else [])
    modes = {"this tree": ["periods", "blocks10", "blocks1000"], "before": ["periods"]}
    best: dict[tuple[str, str], list[float]] = {}
    cold: dict[tuple[str, str], list[float]] = {}
    nocache: dict[tuple[str, str], list[float]] = {}
    runs: dict[str, list[list[float]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        kept = {}
        for r in range(args.rounds):
            for name, tree in (trees if r % 2 == 0 else trees[::-1]):
                for mode in modes[name]:
                    keep = Path(tmp) / f"{name}-{mode}" / "bag"
                    times = _run_tree(tree, mode, args.storage, args.repeat, keep if r == 0 else None)
                    if r == 0:
                        kept[(name, mode)] = _digest(keep)
                    b = best.setdefault((name, mode), [float("inf"), float("inf")])
                    b[0] = min(b[0], min(t[0] for t in times))
                    b[1] = min(b[1], min(t[1] for t in times))
                    c = _run_tree(tree, mode, args.storage, 0, None)[0]
                    cb = cold.setdefault((name, mode), [float("inf"), float("inf")])
                    cb[0], cb[1] = min(cb[0], c[0]), min(cb[1], c[1])
                    c = _run_tree(tree, mode, args.storage, 0, None, CLUTCH_TWIN_MSGDEF_CACHE="")[0]
                    cb = nocache.setdefault((name, mode), [float("inf"), float("inf")])
                    cb[0], cb[1] = min(cb[0], c[0]), min(cb[1], c[1])
                if args.runs:
                    t = _run_program_times(tree)
                    old = runs.setdefault(name, [[float("inf")] * 2, [float("inf")] * 2])
                    for i in range(2):
                        old[i] = [min(a, b) for a, b in zip(old[i], t[i])]
        ref = kept[("this tree", "periods")]
        print("bag path [ms], best: in one process (typestore loaded) / a fresh process's first "
              "bag / the same with no message-definition cache")
        print(f"{'tree':10} {'mode':10} {'CPU':>7} {'wall':>7} {'fresh CPU':>9} {'wall':>7}"
              f" {'no cache CPU':>12} {'wall':>7}  bag bytes")
        for (name, mode), (c, w) in best.items():
            fc, fw = cold[(name, mode)]
            nc, nw = nocache[(name, mode)]
            same = "same as this tree's periods" if kept[(name, mode)] == ref else "DIFFERENT"
            print(f"{name:10} {mode:10} {c * 1e3:7.1f} {w * 1e3:7.1f} {fc * 1e3:9.1f} {fw * 1e3:7.1f}"
                  f" {nc * 1e3:12.1f} {nw * 1e3:7.1f}  {same}")
        if args.before:
            bc, bw = best[("before", "periods")]
            for mode in modes["this tree"]:
                c, w = best[("this tree", mode)]
                print(f"ratio before/this tree ({mode}): CPU {bc / c:.2f}x, wall {bw / w:.2f}x")
        for name, ((bc, bw), (nc, nw)) in runs.items():
            print(f"run_program, {name}: with the bag CPU {bc * 1e3:.0f} ms / wall {bw * 1e3:.0f} ms "
                  f"(RTF {cap['duration'] / bw:.1f}), without CPU {nc * 1e3:.0f} / wall {nw * 1e3:.0f} ms "
                  f"(RTF {cap['duration'] / nw:.1f}): the bag's share CPU {(bc - nc) * 1e3:.0f} ms, "
                  f"wall {(bw - nw) * 1e3:.0f} ms")
        print("goal: the bag's share of a hm1_to_hm2 run <= 20 ms (RTF 100 needs the whole run "
              f"<= {cap['duration'] / 100 * 1e3:.0f} ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
