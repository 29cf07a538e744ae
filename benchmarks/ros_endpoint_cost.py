"""CPU cost of rclpy endpoints at bench rates, and replay -> record timing.

Prints, for processes running alone on a ROS domain of their own (localhost
discovery only, DESIGN §5):

1. one 1 kHz publisher (a timer publishing std_msgs/Float64) under the
   SingleThreadedExecutor loop of ``clutch_twin.nodes.common.spin_node`` and
   under rclpy's EventsExecutor, CPU in % of one core;
2. ``bench_clock`` at 1 kHz (run_node as shipped);
3. the recorder taking one 1 kHz topic, and the replayer publishing it;
4. the timing error of replay -> record of a 1 kHz bag: each received
   message's time minus its bag time, median latency removed.

Usage: ``.venv/bin/python benchmarks/ros_endpoint_cost.py [--seconds S]``.
"""
from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

TICK = os.sysconf("SC_CLK_TCK")

PUBLISHER = r"""
import sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64
from clutch_twin.nodes.common import BENCH_QOS, spin_node
kind = sys.argv[1]
rclpy.init()
node = rclpy.create_node("pub")
pub = node.create_publisher(Float64, "/bench/x", BENCH_QOS)
msg = Float64()
def tick():
    msg.data = time.time()
    pub.publish(msg)
node.create_timer(0.001, tick)
if kind == "events":
    from rclpy.experimental import EventsExecutor
    ex = EventsExecutor()
    ex.add_node(node)
    try:
        ex.spin()
    except BaseException:
        pass
else:
    try:
        spin_node(node)
    except BaseException:
        pass
"""


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def env_for(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["ROS_DOMAIN_ID"] = str(domain)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    return env


def measure(cmd: list[str], env: dict[str, str], seconds: float, warmup: float = 3.0,
            pids: list[subprocess.Popen[bytes]] | None = None) -> float:
    """CPU [% of one core] of ``cmd`` over ``seconds`` after ``warmup``."""
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, process_group=0)
    try:
        time.sleep(warmup)
        c0, t0 = cpu_seconds(proc.pid), time.monotonic()
        time.sleep(seconds)
        c1, t1 = cpu_seconds(proc.pid), time.monotonic()
        return 100.0 * (c1 - c0) / (t1 - t0)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def write_bag(path: Path, seconds: float) -> None:
    from clutch_twin.bag import messages as M
    from clutch_twin.bag.writer import BagWriter

    t0 = 1_700_000_000_000_000_000
    with BagWriter(path) as bag:
        h = bag.add_topic("/bench/sensors/pressure/k1", M.FLUID_PRESSURE_TYPE)
        for i in range(round(seconds * 1000)):
            t = t0 + i * 1_000_000
            bag.write(h, t, M.encode_fluid_pressure(t, 1.0e5 + i))


def log_times(path: Path) -> np.ndarray:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        return np.array([t for _, t, _ in reader.messages()], dtype=np.int64)


def replay_record(env: dict[str, str], seconds: float, tmp: Path) -> tuple[float, ...]:
    """Replay a 1 kHz bag into the recorder: CPU of both, timing error figures."""
    src, out = tmp / "src", tmp / "rec"
    write_bag(src, seconds)
    py = sys.executable
    rec = subprocess.Popen([py, "-m", "clutch_twin.nodes.recorder", "--ros-args", "-r",
                            "__ns:=/bench", "-p", f"output:={out}", "-p", "packs:=[k1]"],
                           env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           process_group=0)
    try:
        rep = subprocess.Popen([py, "-m", "clutch_twin.cli", "replay", str(src),
                                "--wait-for-subscribers", "30"], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               process_group=0)
        time.sleep(2.0 + 0.3 + 1.0)
        c_rec0, c_rep0, t0 = cpu_seconds(rec.pid), cpu_seconds(rep.pid), time.monotonic()
        time.sleep(max(seconds - 3.0, 1.0))
        c_rec1, c_rep1, t1 = cpu_seconds(rec.pid), cpu_seconds(rep.pid), time.monotonic()
        rep.wait(seconds + 60)
        time.sleep(0.5)
    finally:
        rec.send_signal(signal.SIGINT)
        rec.wait(30)
    src_t, rec_t = log_times(src), log_times(out)
    n = min(len(src_t), len(rec_t))
    err = (rec_t[:n] - rec_t[0]) - (src_t[:n] - src_t[0])
    err = err - np.median(err)
    return (100.0 * (c_rec1 - c_rec0) / (t1 - t0), 100.0 * (c_rep1 - c_rep0) / (t1 - t0),
            float(np.median(np.abs(err))) / 1e6, float(np.percentile(np.abs(err), 99)) / 1e6,
            float(np.max(np.abs(err))) / 1e6, len(src_t), len(rec_t))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=6.0, help="measuring time per case")
    args = parser.parse_args()
    env = env_for(random.randint(100, 200))
    py = sys.executable
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}; "
          f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}")
    for kind in ("single", "events"):
        cpu = measure([py, "-c", PUBLISHER, kind], env, args.seconds)
        print(f"1 kHz Float64 publisher, {kind:6s} executor: {cpu:5.1f} % of a core")
    cpu = measure([py, "-m", "clutch_twin.nodes.bench_clock", "--ros-args", "-p",
                   "rate:=1000.0"], env, args.seconds)
    print(f"bench_clock at 1 kHz (run_node):          {cpu:5.1f} % of a core")
    with tempfile.TemporaryDirectory() as tmp:
        rec, rep, med, p99, worst, n_src, n_rec = replay_record(
            env, max(args.seconds, 5.0) + 3.0, Path(tmp))
    print(f"recorder taking one 1 kHz topic:          {rec:5.1f} % of a core")
    print(f"replayer publishing one 1 kHz topic:      {rep:5.1f} % of a core")
    print(f"replay -> record timing error at 1 kHz: median {med:.3f} ms, 99th percentile "
          f"{p99:.3f} ms, max {worst:.3f} ms; {n_rec} of {n_src} messages recorded")


if __name__ == "__main__":
    main()
