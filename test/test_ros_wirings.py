"""Two wirings, one physics (issue 4, items 7 and 9; issue 9, item 3): the DDS bench in real
time against `clutch-twin run` under a CPU hog, and the bench on simulated time.

Real time under a bounded hog (two busy loops, one per core, for the run) -- what holds,
measured on the 2-core development machine with engage.yaml on hmcvt.yaml, errors against
the in-process run, while other engineers' work loaded it (load average 7-23):

* hog at equal priority (test_ros_load.py, nice 0), 8 runs: peak torque down to -89 %,
  lock-up up to 624 ms early, slip time up to 62 ms short; one composed run tripped the
  over-speed interlock, one composed bag ends before the engagement (the plant's model time
  3.1 s behind the program's end).  One such hog: lock-up up to 464 ms, slip 144 ms.  No
  absolute bound holds there.
* hog at nice 19 (background work the bench takes precedence over; what this test runs):
  composed, 4 runs: peak within 0.62 %, lock-up errors 3.5, 0.2, 3.3 and 28 ms (the last
  with max lags of 74-90 ms at load average ~12 of other work), slip time within 28 ms;
  a fifth, while a second test ran two hogs at nice 0, tripped the over-speed interlock.
  One process per device (the bench alone takes about 1.9 of the 2 cores,
  bench_rates.py), 5 runs: peak within 0.48 %, lock-up errors 3.6, 7.0, 64, 99 and 159 ms
  (64 and 159 while that second test ran; 99 ms under other work at load average ~12).
* in every run of all of these (23) in which the engagement is in the bag, the lock-up and
  the slip-time errors stayed below the SUM of the worst lags the four stepping devices
  report in the bag's ``/diagnostics`` (a late device integrates its periods with inputs
  that arrived up to that lag early).  No absolute timing bound held in both wirings.

* one fresh-clone CI run (2026-12-16, one process per device) had the valve and the brake
  lag 349 and 334 ms: peak 359 against 1351 N m, lock-up +95 ms, slip time +442 ms (both
  within the summed-lag bound, the peak far outside 3 %).

Since then the lock-up delay is measured from the torque rise, both on the plant's stamps
(the figures above are from the command's log time, which carries the recorder's lag too).

Asserted, with margin over those figures, in both wirings: peak torque within 3 % when no
stepping device lagged more than 20 ms (otherwise the peak is not bounded, and the bag's
diagnostics say so); lock-up and slip time within the four devices' summed max lag + 20 ms -- the bound the bag itself
states (a bench that kept up, lags ~1 ms, must then be within ~25 ms).  Lockstep is exact under any load
(test_ros_lockstep.py).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag.reader import read_topics
from clutch_twin.cli import main
from clutch_twin.launcher import launch
from rosutil import cpu_hog
from test_ros_load import last_health

ROOT = Path(__file__).resolve().parents[1]
HMCVT = ROOT / "config" / "hmcvt.yaml"
ENGAGE = ROOT / "config" / "programs" / "engage.yaml"


def engagement(bag: Path) -> tuple[float, float]:
    """(peak |friction torque| of k1 after the valve edge [N·m], lock-up delay after the torque
    rise [s]).

    Both times are the plant's own stamps (``truth/joint_states``): the command's time in a
    DDS bag is the recorder's log time, which carries the recorder's own lag (which no device
    reports, so no bound covers it), so it is used only to find the engagement.
    """
    data = read_topics(bag, ["/bench/truth/joint_states", "/bench/valve/k1/command"])
    cmd = data["/bench/valve/k1/command"]
    t_cmd = float(cmd.t[np.argmax(cmd.fields["data"] >= 0.5)])
    js = data["/bench/truth/joint_states"]
    k1 = js.names.index("k1")
    t = np.asarray(js.t, dtype=float)
    after = t > t_cmd - 1.0
    eff, vel, t = js.fields["effort"][after, k1], js.fields["velocity"][after, k1], t[after]
    engaged = np.abs(eff) > 1.0
    assert engaged.any(), f"{bag}: k1 never transmitted torque"
    first_torque = int(np.argmax(engaged))
    locked = np.nonzero((np.abs(vel) < 1e-6) & (np.arange(len(vel)) > first_torque))[0]
    assert locked.size, f"{bag}: k1 never locked up"
    return float(np.abs(eff).max()), float(t[locked[0]] - t[first_torque])


def _logs(folder: Path) -> str:
    return "\n".join(f"== {p.name}\n{p.read_text()[-2000:]}" for p in sorted(folder.glob("*.log")))


#: What real time holds against the in-process run under the background hog below, asserted
#: with margin over the runs measured (module docstring: the figures and how).
PEAK_BOUND = 0.03      # relative peak |torque| of k1, when no stepping device lagged more than
PEAK_LAG = 0.020       # s: with a longer lag a device integrates its inputs that late, so the
#                        peak is not bounded; the bag then says so (its diagnostics' max lag)
LAG_MARGIN = 0.020     # s, lock-up and slip-time errors <= the devices' summed max lag + this
STEPPING = ("solenoid_valve", "drive_motor", "clutch_plant", "powder_brake")


@pytest.mark.parametrize("composed", [True, False], ids=["composed", "process_per_device"])
def test_real_time_under_a_background_cpu_hog_stays_within_the_measured_bounds(
        tmp_path, ros_env, composed):
    ref = tmp_path / "inproc"
    assert main(["run", "--config", str(HMCVT), "--program", str(ENGAGE), "--out", str(ref),
                 "--quiet"]) == 0
    dds = tmp_path / "dds"
    # a busy loop on every core at nice 19 (work the bench takes precedence over); a starved
    # controller is no dead one: the watchdog gets room (test_ros_safety pins 0.2 s)
    relaxed = {exe: {"watchdog_timeout": 2.0} for exe in ("solenoid_valve", "drive_motor")}
    with cpu_hog(os.cpu_count() or 2, seconds=240.0, nice=19):
        code = launch(HMCVT, ENGAGE, record=dds, extra_env=ros_env, startup_timeout=120,
                      composed=composed, overrides=relaxed, log_dir=tmp_path / "logs")
    assert code == 0, "the launched program did not end done:\n" + _logs(tmp_path / "logs")
    peak_ref, lock_ref = engagement(ref)
    peak_dds, lock_dds = engagement(dds)
    # the validation tools read the recorder's bag like any other
    assert main(["info", str(dds)]) == 0
    code = main(["compare", str(ref), str(dds), "--align", "event", "--json", str(tmp_path / "m.json")])
    metrics = json.loads((tmp_path / "m.json").read_text())
    # compare's exit code is its verdict (its default spec is stricter than the bounds here)
    assert code == (0 if metrics["passed"] else 1)
    k1 = {m["name"]: m for m in next(c for c in metrics["clutch"] if c["pack"] == "k1")["metrics"]}
    slip = float(k1["slip_duration"]["difference"])
    health = last_health(dds)
    # the bag says how faithful it is: every stepping device's overruns and worst lag
    lags = {n: float(health[n]["max_lag_ms"]) / 1e3 for n in STEPPING}
    assert all(health[n]["time"] == "real time" for n in STEPPING)
    detail = (f"peak {peak_dds:.1f} vs {peak_ref:.1f} N m, lock-up after the torque rise "
              f"{lock_dds:.4f} vs "
              f"{lock_ref:.4f} s, slip time {slip * 1e3:+.1f} ms; max lag "
              + ", ".join(f"{n} {v * 1e3:.1f} ms" for n, v in lags.items()))
    if max(lags.values()) <= PEAK_LAG:
        assert abs(peak_dds / peak_ref - 1.0) <= PEAK_BOUND, detail
    bound = sum(lags.values()) + LAG_MARGIN
    assert abs(lock_dds - lock_ref) <= bound, detail
    assert abs(slip) <= bound, detail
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
