"""Faults of the distributed bench (issue 9, item 6): a device or the recorder killed.

A device process killed with SIGKILL mid-program: the launcher notices at once (it polls
its children every 50 ms, faster than any watchdog timeout), stops the remaining devices
with ``estop`` and aborts the program naming the node, keeps the bench running for the
grace period, exits 1, and the bag is complete up to the end.  The recorder killed:
``clutch-twin repair`` rebuilds the bag from what it flushed.
"""
from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader

from clutch_twin.bag.messages import decode_joint_state, decode_status
from clutch_twin.bag.writer import default_typestore
from clutch_twin.cli import main
from clutch_twin.launcher import launch
from test_ros_estop import SLOW_PROGRAM
from test_ros_lockstep import HMCVT

#: the devices that step the plant (no sensor nodes)
STEPPING = ("solenoid_valve", "drive_motor", "clutch_plant", "powder_brake")


def find_node_process(module: str, domain: str, timeout: float = 120.0) -> int:
    """Pid of the process running ``python -m module`` in ROS domain ``domain``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
                env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
            except OSError:
                continue
            if module.encode() in cmd and f"ROS_DOMAIN_ID={domain}".encode() in env:
                return int(pid)
        time.sleep(0.1)
    raise AssertionError(f"no process runs {module} in domain {domain}")


def raw_messages(bag: Path, topic: str) -> list[tuple[int, bytes]]:
    with AnyReader([bag], default_typestore=default_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [(t, bytes(raw)) for _, t, raw in reader.messages(connections=conns)]


def kill_later(module: str, domain: str, after: float, killed: list, log: Path,
               text: str) -> threading.Thread:
    """SIGKILL ``module``'s process ``after`` s after ``log`` shows ``text`` (bounded wait)."""
    def run() -> None:
        pid = find_node_process(module, domain)
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline:
            if log.is_file() and text in log.read_text(errors="replace"):
                break
            time.sleep(0.1)
        else:
            return
        time.sleep(after)
        killed.append(time.time_ns())
        os.kill(pid, signal.SIGKILL)
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_a_killed_device_stops_the_bench_aborts_naming_it_and_leaves_a_complete_bag(
        tmp_path: Path, ros_env: dict[str, str], capsys) -> None:
    program = tmp_path / "hold.yaml"
    program.write_text(SLOW_PROGRAM, encoding="utf-8")
    bag = tmp_path / "rec"
    killed: list[int] = []
    # the brake dies while the program holds the drive at speed
    thread = kill_later("clutch_twin.nodes.powder_brake", ros_env["ROS_DOMAIN_ID"], 1.5, killed,
                        tmp_path / "logs" / "controller.log", "program 'hold_then_engage' started")
    code = launch(HMCVT, program, record=bag, extra_env=ros_env, startup_timeout=120,
                  log_dir=tmp_path / "logs")
    thread.join(5)
    err = capsys.readouterr().err
    assert killed and code == 1, err
    assert "powder_brake exited with code -9" in err
    assert (bag / "metadata.yaml").is_file()
    reasons = [decode_status(raw)["values"].get("reason", "")
               for _, raw in raw_messages(bag, "/bench/controller/status")]
    assert any("powder_brake died" in r for r in reasons), reasons
    # the controller aborted the program with that reason
    assert any(r.startswith("launcher: node powder_brake died") for r in reasons), reasons
    # the survivors went to the safe state: estop recorded, then no drive torque on the rotor
    estops = [t for t, raw in raw_messages(bag, "/bench/estop") if raw[4] == 1]
    assert estops, "no estop in the bag"
    truth = [decode_joint_state(raw) for _, raw in raw_messages(bag, "/bench/truth/joint_states")]
    motor = [(stamp, eff[0]) for stamp, names, _, _, eff in truth]
    after = [e for stamp, e in motor if stamp > estops[0] + 50_000_000]
    assert after and max(after) <= 0.0, after[:10]


def test_a_killed_recorder_leaves_a_recording_that_repair_rebuilds_up_to_the_last_flush(
        tmp_path: Path, ros_env: dict[str, str]) -> None:
    bag = tmp_path / "rec"
    killed: list[int] = []
    thread = kill_later("clutch_twin.nodes.recorder", ros_env["ROS_DOMAIN_ID"], 3.0, killed,
                        tmp_path / "logs" / "recorder.log", "recording ")
    # the four stepping devices and the recorder, one process each: what is tested is the
    # repair of what the recorder flushed, not a recorder starved of CPU (all seven devices
    # take ~1.9 of the 2 cores; a recorder that far behind at the kill has not taken what it
    # lacks, so the last-stamp check below would measure its lag; test_ros_load.py and the
    # recorder's queue diagnostics cover the saturated bench)
    code = launch(HMCVT, record=bag, controller=False, duration=60.0, extra_env=ros_env,
                  startup_timeout=120, log_dir=tmp_path / "logs", executables=STEPPING)
    thread.join(5)
    assert killed and code == 1 and not (bag / "metadata.yaml").exists()
    assert main(["repair", str(bag)]) == 0
    stamps = np.array([decode_joint_state(raw)[0]
                       for _, raw in raw_messages(bag, "/bench/truth/joint_states")])
    assert len(stamps) > 500
    # the device periods from the first recorded one on, in order on the 1 ms grid; real time
    # on a loaded machine may drop a few live samples before the recorder took them (a
    # catch-up tick publishes a burst; the recorder's diagnostics count full queues), so
    # they are counted against the stamps: at most 5 % missing (1 run in 5 lost 3.1 % on the
    # quiet machine, in the tree before issue 14's compiled loop too: five processes at 1 kHz
    # on 2 cores; what is tested here is the repair) ...
    d = np.diff(stamps)
    assert np.all(d > 0) and np.all(d % 1_000_000 == 0)
    missing = int((stamps[-1] - stamps[0]) // 1_000_000) + 1 - len(stamps)
    assert missing <= 0.05 * len(stamps), f"{missing} of {len(stamps) + missing} periods missing"
    # ... up to at most the last flush interval (0.5 s) before the kill (plus delivery slack)
    assert stamps[-1] >= killed[0] - 500_000_000 - 300_000_000
