"""Two wirings, one physics (issue 4, items 7 and 9): the DDS bench against `clutch-twin run`,
and the bench on simulated time."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag.reader import read_topics
from clutch_twin.cli import main
from clutch_twin.launcher import launch
from test_ros_load import last_health

ROOT = Path(__file__).resolve().parents[1]
HMCVT = ROOT / "config" / "hmcvt.yaml"
ENGAGE = ROOT / "config" / "programs" / "engage.yaml"


def engagement(bag: Path) -> tuple[float, float]:
    """(peak |friction torque| of k1 after the valve edge [N·m], lock-up delay after the edge [s])."""
    data = read_topics(bag, ["/bench/truth/joint_states", "/bench/valve/k1/command"])
    cmd = data["/bench/valve/k1/command"]
    t_cmd = float(cmd.t[np.argmax(cmd.fields["data"] >= 0.5)])
    js = data["/bench/truth/joint_states"]
    k1 = js.names.index("k1")
    t = np.asarray(js.t, dtype=float)
    after = t > t_cmd
    eff, vel = js.fields["effort"][after, k1], js.fields["velocity"][after, k1]
    engaged = np.abs(eff) > 1.0
    first_torque = int(np.argmax(engaged))
    locked = np.nonzero((np.abs(vel) < 1e-6) & (np.arange(len(vel)) > first_torque))[0]
    assert locked.size, f"{bag}: k1 never locked up"
    return float(np.abs(eff).max()), float(t[after][locked[0]] - t_cmd)


def _logs(folder: Path) -> str:
    return "\n".join(f"== {p.name}\n{p.read_text()[-2000:]}" for p in sorted(folder.glob("*.log")))


@pytest.mark.parametrize("composed", [True, False], ids=["composed", "process_per_device"])
def test_launch_over_dds_gives_the_peak_and_lock_up_of_the_in_process_run(tmp_path, ros_env, composed):
    ref = tmp_path / "inproc"
    assert main(["run", "--config", str(HMCVT), "--program", str(ENGAGE), "--out", str(ref)]) == 0
    dds = tmp_path / "dds"
    # One process per device takes ~80 % of this 2-core machine (benchmarks/bench_rates.py): a
    # loaded CI run can starve the controller for 200 ms, which the watchdog rightly trips on.
    # This test is about the physics, so it gives the watchdog 1 s (test_ros_safety pins 0.2 s).
    relaxed = {} if composed else {exe: {"watchdog_timeout": 1.0} for exe in ("solenoid_valve", "drive_motor")}
    code = launch(HMCVT, ENGAGE, record=dds, extra_env=ros_env, startup_timeout=90, composed=composed,
                  overrides=relaxed,
                  log_dir=tmp_path / "logs")
    assert code == 0, "the launched program did not end done:\n" + _logs(tmp_path / "logs")
    peak_ref, lock_ref = engagement(ref)
    peak_dds, lock_dds = engagement(dds)
    # the validation tools read the recorder's bag like any other
    assert main(["info", str(dds)]) == 0
    code = main(["compare", str(ref), str(dds), "--align", "event", "--json", str(tmp_path / "m.json")])
    metrics = json.loads((tmp_path / "m.json").read_text())
    # compare's exit code is its verdict
    assert code == (0 if metrics["passed"] else 1)
    k1 = {m["name"]: m for m in next(c for c in metrics["clutch"] if c["pack"] == "k1")["metrics"]}
    deviations = {"peak torque": abs(peak_dds / peak_ref - 1.0) / 0.03,
                  "lock-up": abs(lock_dds - lock_ref) / 0.010,
                  "slip time": abs(k1["slip_duration"]["difference"]) / 0.010}
    plant = last_health(dds)["clutch_plant"]
    lag_ms = float(plant["max_lag_ms"])
    # Real time agrees with the in-process run within peak torque 3 % and lock-up / slip time
    # 10 ms when the devices kept up.  On a loaded machine they fall behind and the physics
    # with them (test_ros_load.py): then the bag must say so -- a device period late by more
    # than the 10 ms bound on /diagnostics.  What never passes: a bag outside the bounds
    # that claims to be faithful.
    outside = {k: round(v, 2) for k, v in deviations.items() if v > 1.0}
    assert not outside or lag_ms > 10.0, (
        f"outside the bounds {outside} (1 = the bound) with a max lag of only {lag_ms} ms: "
        f"peak {peak_dds:.1f} vs {peak_ref:.1f} N m, lock-up {lock_dds:.4f} vs {lock_ref:.4f} s")
    if composed:
        # ... and the replayer publishes it again (own process, this test's domain)
        done = subprocess.run([sys.executable, "-m", "clutch_twin.cli", "replay", str(dds), "--rate", "4",
                               "--topics", "/bench/truth/joint_states", "/bench/valve/k1/command",
                               "--duration", "2"], env=ros_env, timeout=120, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr[-2000:]


def test_bench_on_simulated_time_stamps_follow_clock(tmp_path, ros_env):
    bag = tmp_path / "sim"
    wall = 6.0
    t0 = time.monotonic()
    code = launch(HMCVT, record=bag, controller=False, duration=wall, sim_time=0.5, extra_env=ros_env,
                  startup_timeout=90, log_dir=tmp_path / "logs")
    elapsed = time.monotonic() - t0
    assert code == 0
    data = read_topics(bag, ["/clock", "/bench/truth/joint_states"])
    clock = np.asarray(data["/clock"].fields["clock"], dtype=float)
    js = data["/bench/truth/joint_states"]
    stamps, taken = np.asarray(js.t, dtype=float), np.asarray(js.log_t, dtype=float)
    assert len(stamps) > 100
    # stamps are simulated time (from 0, not the wall clock's epoch) and agree with the /clock
    # time at which the recorder took each message
    assert stamps.max() < 1e6 and stamps.max() <= clock.max() + 0.05
    assert np.median(np.abs(taken - stamps)) < 0.1
    # simulated time ran at half the wall rate: the recorded /clock span is at most half of the
    # whole launch (start-up and shut-down included) and at least most of half the run
    span = clock.max() - clock.min()
    assert 0.35 * wall < span <= 0.5 * elapsed + 0.2
