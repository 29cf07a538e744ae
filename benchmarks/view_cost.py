"""Cost of ``clutch-twin view`` while a composed bench runs, and the page's update latency.

Starts a composed bench (every device and the controller in one process, a
program holding k1 engaged for the whole measurement), then ``clutch-twin view``
(a process of its own), and measures the view's CPU from /proc (user + system
time of the process over a wall-clock interval, in % of one core):

1. subscribed to the bench, no page open;
2. with one page open in headless Chromium (selenium, Debian's chromium and
   chromium-driver) drawing the strip charts.

The load of the machine changes both: a loaded machine makes every wake-up
dearer and may make the bench publish fewer messages.  So the view's CPU is
also given per bench-second (CPU seconds of the view / (messages the bench
published on truth/joint_states during the interval / 1000 Hz, its device
rate); the counts come from the publication sequence numbers of the samples the
view took, ``/api/stats``) and per thousand messages published on all the
topics the view subscribed to.  Run it several times; the load average is
printed with the figures.

Latency: the page records, at each draw, now − the newest header stamp drawn
of each stamped topic (bench stamps are wall time; browser and bench share the
clock), i.e. DDS → 50 Hz sampling → the server's 50 ms push → SSE → drawn.
Goals (issue 15): view < 15 % of one core, latency < 200 ms.

DDS: run it in a network namespace of its own, e.g.
``unshare --net -- bash -c 'ip link set lo up && python benchmarks/view_cost.py'``;
it uses ROS_DOMAIN_ID 231 (or $ROS_DOMAIN_ID) and localhost discovery.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config" / "single_clutch.yaml"
NODES = ("solenoid_valve,drive_motor,clutch_plant,powder_brake,torque_speed_sensor,"
         "pressure_sensor,temperature_sensor,controller")
PROGRAM = """\
name: view_cost
description: k1 engaged against the brake load for the whole measurement
steps:
  - name: spin up
    set: {motor_speed: 104.72, brake_current: 0.0, valve: {k1: 0.0}}
    wait: {time: 1.0}
  - name: engage k1
    set: {valve: {k1: 1.0}, brake_current: 0.1973}
    wait: {time: 600.0}
"""
SETTLE = 6.0      # s after the view is up (discovery, subscriptions)
MEASURE = 20.0    # s per phase
JOINT_STATES = "/bench/truth/joint_states"
DEVICE_RATE = 1000.0   # Hz: single_clutch.yaml's device_period 1 ms


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def cpu_percent(pid: int, seconds: float) -> float:
    c0, t0 = cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    return 100.0 * (cpu_seconds(pid) - c0) / (time.monotonic() - t0)


def stats(url: str) -> dict:
    with urllib.request.urlopen(url + "api/stats", timeout=10) as reply:
        return json.load(reply)


class Phase:
    """The view's CPU over ``seconds``: % of one core, per bench-second, per 1000 messages."""

    def __init__(self, pid: int, url: str, seconds: float) -> None:
        s0, c0, t0 = stats(url), cpu_seconds(pid), time.monotonic()
        time.sleep(seconds)
        s1, c1, t1 = stats(url), cpu_seconds(pid), time.monotonic()
        self.cpu = c1 - c0
        self.percent = 100.0 * self.cpu / (t1 - t0)
        pub = {k: v - s0["published"].get(k, 0) for k, v in s1["published"].items()}
        self.bench_seconds = pub.get(JOINT_STATES, 0) / DEVICE_RATE
        self.messages = sum(pub.values())
        self.wall = t1 - t0

    def line(self, label: str) -> str:
        per_bench = (f"{1e3 * self.cpu / self.bench_seconds:5.0f} ms CPU per bench-second"
                     if self.bench_seconds else "no bench-seconds (joint_states not seen)")
        per_msg = (f", {1e6 * self.cpu / self.messages:5.1f} us per message published "
                   f"({self.messages / self.wall:.0f}/s)" if self.messages else "")
        return (f"  view CPU, {label:22s} {self.percent:5.1f} % of one core (goal < 15 %); "
                f"{per_bench}{per_msg}; bench ran {self.bench_seconds / self.wall:.2f}x "
                "its 1 kHz")


def main() -> int:
    tmp = Path(tempfile.mkdtemp(prefix="view_cost_"))
    program = tmp / "program.yaml"
    program.write_text(PROGRAM)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ.get(
        "ROS_AUTOMATIC_DISCOVERY_RANGE") or "LOCALHOST",
        ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "231"), PYTHONUNBUFFERED="1",
        PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]))
    procs = []
    logs = {name: open(tmp / f"{name}.log", "w+") for name in ("bench", "view")}
    try:
        bench = subprocess.Popen(
            [sys.executable, "-m", "clutch_twin.launcher", "composed", "--config", str(CONFIG),
             "--nodes", NODES, "--params", json.dumps({"controller": {"program": str(program)}})],
            env=env, stdout=logs["bench"], stderr=subprocess.STDOUT, cwd=REPO)
        procs.append(bench)
        view = subprocess.Popen([sys.executable, "-m", "clutch_twin.cli", "view", "--port", "0"],
                                env=env, stdout=logs["view"], stderr=subprocess.STDOUT, cwd=REPO)
        procs.append(view)
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            m = re.search(r"serving (http://127\.0\.0\.1:\d+/)", (tmp / "view.log").read_text())
            url = m.group(1) if m else None
            time.sleep(0.1)
        if url is None:
            print("the view did not start:\n" + (tmp / "view.log").read_text())
            return 1
        time.sleep(SETTLE)
        load_idle = os.getloadavg()
        idle = Phase(view.pid, url, MEASURE)
        bench_cpu = cpu_percent(bench.pid, 5.0)

        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        options = webdriver.ChromeOptions()
        options.binary_location = "/usr/bin/chromium"
        for arg in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                    "--no-first-run", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync",
                    f"--user-data-dir={tmp / 'chromium'}", "--window-size=1400,1050"):
            options.add_argument(arg)
        driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
        try:
            driver.get(url)
            time.sleep(SETTLE)
            driver.execute_script("window.viewStats.latencies = []")
            n0 = driver.execute_script("return window.viewStats.samples")
            paged = Phase(view.pid, url, MEASURE)
            stats = driver.execute_script("return window.viewStats")
        finally:
            driver.quit()
        lat = sorted(1e3 * x for x in stats["latencies"])
        if not lat:
            print("no latency figures: the page drew no stamped topic")
            return 1
        p = lambda q: lat[min(len(lat) - 1, int(q * len(lat)))]  # noqa: E731
        load = os.getloadavg()
        print(f"clutch-twin view while a composed bench runs (single_clutch.yaml, k1 engaged; "
              f"bench process {bench_cpu:.0f} % of one core)")
        print(f"  machine load average {load_idle[0]:.2f} then {load[0]:.2f} (1 min), "
              f"{load[1]:.2f} (5 min) on {os.cpu_count()} cores: figures measured under it")
        print(idle.line("subscribed, no page:"))
        print(paged.line("one page open:"))
        print(f"  samples to the page: {(stats['samples'] - n0) / MEASURE:.0f}/s over "
              f"{stats['panels']} panels; draws {stats['draws']}")
        print(f"  latency topic stamp -> drawn: p50 {p(0.5):.0f} ms, p95 {p(0.95):.0f} ms, "
              f"max {lat[-1]:.0f} ms over {len(lat)} topic updates  (goal < 200 ms)")
        return 0
    finally:
        for proc in reversed(procs):
            proc.send_signal(2)
        for proc in procs:
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
        for fh in logs.values():
            fh.close()


if __name__ == "__main__":
    sys.exit(main())
