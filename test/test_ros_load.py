"""The real-time DDS bench under a bounded CPU hog (issue 9, items 1 and 3b): honest overruns.

What holds, measured on the 2-core development machine while other work ran on it
(load average 7-23): with busy-loop processes on every core at equal priority, the
real-time bench falls behind by tens of milliseconds to seconds; every device then
integrates all the elapsed periods (nothing is skipped, physics never freezes), but with
the inputs it held at the late tick, so the engagement differs from the in-process run
far beyond peak torque 3 % / slip time 10 ms (8 runs: peak down to -89 %, lock-up up to
624 ms early; a composed run tripped the over-speed interlock; figures and the bounds
that do hold with a nice-19 hog: test_ros_wirings.py).  The bound that holds here is
honesty: every overrun is counted per node, published on /diagnostics, recorded in the
bag, and summed up by the launcher; the model time of every truth sample is a period
that was integrated.  For results independent of CPU load use lockstep
(test_ros_lockstep.py runs it under the same hog).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from clutch_twin.bag.messages import decode_joint_state
from clutch_twin.bag.writer import default_typestore
from clutch_twin.launcher import launch
from rosutil import cpu_hog
from test_ros_lockstep import HMCVT, PROGRAM

STEPPING = ("solenoid_valve", "drive_motor", "clutch_plant", "powder_brake")


def last_health(bag: Path) -> dict[str, dict[str, str]]:
    """The last /diagnostics values of every node in ``bag``."""
    out: dict[str, dict[str, str]] = {}
    with AnyReader([bag], default_typestore=default_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == "/diagnostics"]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            for st in msg.status:
                out[st.hardware_id] = {kv.key: kv.value for kv in st.values}
    return out


def truth_stamps(bag: Path) -> list[int]:
    """Header stamps [ns] of every truth/joint_states message of ``bag``, exact."""
    with AnyReader([bag], default_typestore=default_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == "/bench/truth/joint_states"]
        return [decode_joint_state(bytes(raw))[0]
                for _, _, raw in reader.messages(connections=conns)]


@pytest.mark.parametrize("composed", [True, False], ids=["composed", "process_per_device"])
def test_real_time_under_a_cpu_hog_integrates_every_period_and_reports_its_overruns(
        tmp_path: Path, ros_env: dict[str, str], composed: bool, capsys) -> None:
    program = tmp_path / "engage.yaml"
    program.write_text(PROGRAM, encoding="utf-8")
    bag = tmp_path / "rt"
    # a starved controller is no dead one: the watchdog gets room (its own test pins it)
    relaxed = {exe: {"watchdog_timeout": 2.0} for exe in ("solenoid_valve", "drive_motor")}
    with cpu_hog(os.cpu_count() or 2, seconds=150.0):
        code = launch(HMCVT, program, record=bag, extra_env=ros_env, composed=composed,
                      overrides=relaxed, startup_timeout=120, log_dir=tmp_path / "logs")
    err = capsys.readouterr().err
    assert code == 0, err
    health = last_health(bag)
    for node in STEPPING:
        assert node in health, f"no /diagnostics of {node} in the bag: {sorted(health)}"
        assert health[node]["time"] == "real time"
    plant = health["clutch_plant"]
    # the machine was saturated: the plant fell behind, and the bag says so
    assert int(plant["late_ticks"]) > 0 and int(plant["caught_up_periods"]) > 0, plant
    summary = [line for line in err.splitlines() if "overruns: " in line]
    assert len(summary) == 1 and "clutch_plant " in summary[0] and "late tick" in summary[0]
    # no period skipped: the plant's model time is its start + the periods integrated, and
    # every truth sample is stamped with one of them, in order
    start, end, periods = (int(plant[k]) for k in ("start_ns", "model_time_ns", "periods"))
    assert end - start == periods * 1_000_000
    stamps = np.array(truth_stamps(bag), dtype=np.int64)
    assert len(stamps) > 100 and np.all(np.diff(stamps) > 0) and stamps[-1] <= end
    assert np.all((stamps - start) % 1_000_000 == 0)
