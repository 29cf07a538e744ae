"""What accelerometer rate the centrifugal dyno holds over DDS (issue 12).

Launches config/centrifugal_dyno.yaml with a one-cycle program (real time, one process
per device, or ``--composed``) and reads the recorded bag: per accelerometer the samples
recorded, the mean rate over the span of their stamps, the gaps in the 1/5120 s grid, and
the device overruns the launcher reports; with the load average, as the machine may be
shared.  Run it inside its own network namespace:

    unshare --net -- bash -c 'ip link set lo up && PYTHONPATH=. ROS_DOMAIN_ID=150 \\
        python benchmarks/judder_dds_rate.py [--composed]'
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from clutch_twin.bag.reader import read_topics  # noqa: E402
from clutch_twin.launcher import launch  # noqa: E402

PROGRAM = """\
name: judder_1
description: one engagement cycle (DDS rate benchmark)
steps:
  - name: idle
    set: {motor_speed: 172.788, load_motor_torque: 2.2}
    wait: {time: 0.5}
  - repeat: 1
    name: cycle
    steps:
      - {name: ramp, set: {motor_speed: {ramp_to: 420.97, duration: 1.0}}, wait: {time: 1.0}}
      - {name: hold, wait: {time: 3.0}}
      - {name: release, set: {motor_speed: {ramp_to: 172.788, duration: 1.0}}, wait: {time: 1.0}}
      - {name: cool-down, set: {load_motor_torque: 6.0}, wait: {time: 1.0}}
"""


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--composed", action="store_true", help="all nodes in one process")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="judder_dds_rate_"))
    program = tmp / "judder_1.yaml"
    program.write_text(PROGRAM)
    bag = tmp / "bag"
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    code = launch(REPO / "config" / "centrifugal_dyno.yaml", program, record=bag,
                  composed=args.composed, startup_timeout=120, log_dir=tmp / "logs")
    wall = time.perf_counter() - t0
    print(f"launch ({'composed' if args.composed else 'process per device'}) exit {code} in "
          f"{wall:.1f} s wall; load average at start {', '.join(f'{x:.1f}' for x in load0)}, "
          f"at the end {', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    topics = [f"/bench/sensors/acceleration/{n}" for n in ("vertical", "horizontal")]
    data = read_topics(bag, topics)
    for topic in topics:
        t = np.asarray(data[topic].t)
        span = float(t[-1] - t[0])
        gaps = np.diff(t) > 1.5 / 5120.0
        lost = int(np.round(np.diff(t)[gaps] * 5120.0).sum() - gaps.sum())
        print(f"{topic}: {len(t)} samples over {span:.3f} s -> {(len(t) - 1) / span:.1f} Hz "
              f"held; {int(gaps.sum())} gap(s), {lost} sample(s) missing from the 5120 Hz grid")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
