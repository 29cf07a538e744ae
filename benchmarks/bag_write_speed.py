"""Speed of the bag layer: encoding, encode+write, and reading back.

Prints messages per second for

* encoding alone: clutch_twin.bag.messages vs rosbags ``serialize_cdr``
  (message objects built beforehand, so only serialization is timed);
* encode + write of FluidPressure and of an 8-joint JointState into mcap and
  sqlite3: fast encoders + :class:`BagWriter` vs building the rosbags message,
  ``serialize_cdr`` and rosbags' ``Writer.write`` (the ratio is ours / rosbags);
* reading a bench-like bag of ``--seconds`` × 1 kHz × 8 topics with
  :func:`read_topics` (mcap and sqlite3), vs rosbags AnyReader iteration plus
  ``deserialize_cdr`` of the same messages.

Best of ``--repeat`` runs; the machine is shared, so figures vary by ~20 %.
Run: ``.venv/bin/python benchmarks/bag_write_speed.py [--seconds 60]``.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from clutch_twin.bag import messages as M  # noqa: E402
from clutch_twin.bag.reader import read_topics  # noqa: E402
from clutch_twin.bag.writer import BagWriter, default_typestore  # noqa: E402

JOINTS8 = ["motor", "input_shaft", "output_shaft", "brake", "k1", "k2", "k3", "k4"]


def best(fn: Callable[[], Any], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


class Rosbags:
    """Message builders for the rosbags baseline."""

    def __init__(self) -> None:
        self.ts = default_typestore()
        ty = self.ts.types
        self.time = ty["builtin_interfaces/msg/Time"]
        self.header = ty["std_msgs/msg/Header"]
        self.fp = ty[M.FLUID_PRESSURE_TYPE]
        self.js = ty[M.JOINT_STATE_TYPE]

    def stamp(self, t: int) -> Any:
        sec, nsec = divmod(t, 1_000_000_000)
        return self.header(stamp=self.time(sec=sec, nanosec=nsec), frame_id="")

    def fluid_pressure(self, t: int, p: float) -> Any:
        return self.fp(header=self.stamp(t), fluid_pressure=p, variance=0.0)

    def joint_state(self, t: int, values: np.ndarray) -> Any:
        return self.js(header=self.stamp(t), name=JOINTS8, position=values, velocity=values,
                       effort=values)

    def serialize(self, msg: Any) -> memoryview:
        return self.ts.serialize_cdr(msg, msg.__msgtype__)


def bench_encode(rb: Rosbags, n: int, repeat: int) -> None:
    fp_msgs = [rb.fluid_pressure(k * 1_000_000, 1e5 + k) for k in range(n)]
    values = np.linspace(0.0, 1.0, 8)
    js_msgs = [rb.joint_state(k * 1_000_000, values) for k in range(n)]
    enc = M.JointStateEncoder(JOINTS8)
    vals = values.tolist()

    ours_fp = best(lambda: [M.encode_fluid_pressure(k * 1_000_000, 1e5 + k) for k in range(n)],
                   repeat)
    theirs_fp = best(lambda: [rb.serialize(m) for m in fp_msgs], repeat)
    ours_js = best(lambda: [enc.encode(k * 1_000_000, vals, vals, vals) for k in range(n)], repeat)
    theirs_js = best(lambda: [rb.serialize(m) for m in js_msgs], repeat)
    print("encode only (messages/s)")
    for label, ours, theirs in (("FluidPressure", ours_fp, theirs_fp),
                                ("JointState 8 joints", ours_js, theirs_js)):
        print(f"  {label:<22} clutch_twin {n / ours:>11,.0f}   rosbags serialize_cdr "
              f"{n / theirs:>11,.0f}   ratio {theirs / ours:5.1f}x")


def bench_write(rb: Rosbags, n: int, repeat: int, tmp: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as RosbagsWriter

    enc = M.JointStateEncoder(JOINTS8)
    values = np.linspace(0.0, 1.0, 8)
    vals = values.tolist()
    counter = iter(range(10**9))

    def ours(storage: str, kind: str) -> None:
        out = tmp / f"ours_{next(counter)}"
        with BagWriter(out, storage) as bag:
            h = bag.add_topic("/bench/x", M.FLUID_PRESSURE_TYPE if kind == "fp"
                              else M.JOINT_STATE_TYPE)
            write = bag.write
            if kind == "fp":
                for k in range(n):
                    t = k * 1_000_000
                    write(h, t, M.encode_fluid_pressure(t, 1e5 + k))
            else:
                for k in range(n):
                    t = k * 1_000_000
                    write(h, t, enc.encode(t, vals, vals, vals))
        shutil.rmtree(out)

    def theirs(storage: str, kind: str) -> None:
        out = tmp / f"theirs_{next(counter)}"
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        with RosbagsWriter(out, version=9, storage_plugin=plugin) as writer:
            conn = writer.add_connection("/bench/x", M.FLUID_PRESSURE_TYPE if kind == "fp"
                                         else M.JOINT_STATE_TYPE, typestore=rb.ts)
            for k in range(n):
                t = k * 1_000_000
                msg = rb.fluid_pressure(t, 1e5 + k) if kind == "fp" else rb.joint_state(t, values)
                writer.write(conn, t, rb.serialize(msg))
        shutil.rmtree(out)

    print("encode + write (messages/s, including open and close of the bag)")
    for storage in ("mcap", "sqlite3"):
        for kind, label in (("fp", "FluidPressure"), ("js", "JointState 8 joints")):
            a = best(lambda: ours(storage, kind), repeat)
            b = best(lambda: theirs(storage, kind), repeat)
            print(f"  {storage:<7} {label:<22} clutch_twin {n / a:>11,.0f}   rosbags "
                  f"{n / b:>11,.0f}   ratio {b / a:5.1f}x")


def write_bench_bag(out: Path, storage: str, seconds: float) -> int:
    """8 topics at 1 kHz: 3 JointState (6, 1, 1 joints), 4 FluidPressure, 1 Temperature."""
    truth = M.JointStateEncoder(JOINTS8[:6])
    shaft = M.JointStateEncoder(["input_shaft"])
    n = int(seconds * 1000)
    with BagWriter(out, storage) as bag:
        h_truth = bag.add_topic("/bench/truth/joint_states", M.JOINT_STATE_TYPE)
        h_in = bag.add_topic("/bench/sensors/torque_speed/input", M.JOINT_STATE_TYPE)
        h_out = bag.add_topic("/bench/sensors/torque_speed/output", M.JOINT_STATE_TYPE)
        h_p = [bag.add_topic(f"/bench/{kind}/pressure/{k}", M.FLUID_PRESSURE_TYPE)
               for kind in ("sensors", "truth") for k in ("k1", "k2")]
        h_t = bag.add_topic("/bench/truth/temperature/k1", M.TEMPERATURE_TYPE)
        six = [0.0] * 6
        for k in range(n):
            t = k * 1_000_000
            x = k * 1e-3
            six[:] = [x, x + 1, x + 2, x + 3, x + 4, x + 5]
            bag.write(h_truth, t, truth.encode(t, six, six, six))
            bag.write(h_in, t, shaft.encode(t, [], [x], [2 * x]))
            bag.write(h_out, t, shaft.encode(t, [], [x], [3 * x]))
            for i, h in enumerate(h_p):
                bag.write(h, t, M.encode_fluid_pressure(t, 1e5 * i + x))
            bag.write(h_t, t, M.encode_temperature(t, 40.0 + x))
    return n * 8


def bench_read(seconds: float, repeat: int, tmp: Path) -> None:
    from rosbags.highlevel import AnyReader

    print(f"read {seconds:g} s x 1 kHz x 8 topics")
    for storage in ("mcap", "sqlite3"):
        out = tmp / f"read_{storage}"
        count = write_bench_bag(out, storage, seconds)
        size = sum(p.stat().st_size for p in out.iterdir())
        elapsed = best(lambda: read_topics(out), repeat)

        def rosbags_read() -> None:
            with AnyReader([out]) as reader:
                for conn, _, raw in reader.messages():
                    reader.deserialize(raw, conn.msgtype)

        ref = best(rosbags_read, 1)
        print(f"  {storage:<7} {count:,} messages, {size / 2**20:.1f} MiB: read_topics "
              f"{elapsed:.3f} s ({count / elapsed:,.0f} msg/s)   rosbags AnyReader+deserialize "
              f"{ref:.3f} s   ratio {ref / elapsed:5.1f}x")
        shutil.rmtree(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--messages", type=int, default=100_000,
                        help="messages per encode / write measurement (default 100000)")
    parser.add_argument("--seconds", type=float, default=60.0,
                        help="length of the bag read back [s] (default 60)")
    parser.add_argument("--repeat", type=int, default=3, help="best of N runs (default 3)")
    args = parser.parse_args(argv)
    rb = Rosbags()
    tmp = Path(tempfile.mkdtemp(prefix="bag_write_speed-"))
    try:
        bench_encode(rb, args.messages, args.repeat)
        bench_write(rb, args.messages, args.repeat, tmp)
        bench_read(args.seconds, args.repeat, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
