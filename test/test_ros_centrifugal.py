"""The centrifugal-clutch dynamometer over DDS (issue 12: "the rig runs in both wirings").

`clutch-twin launch` starts the dyno's own devices (drive motor, plant with the shoe
clutch, load motor, tachometers/torque meter, IR, accelerometers) from the same params
file as `clutch-twin run`; a one-cycle program runs over DDS, the bag has the dyno's
topics and `analyze judder` reads it like the in-process bag, with the same indicators
within what the real-time wiring's one period of device latency allows; in lockstep the
truth equals the in-process run's.
"""
from __future__ import annotations

import io
import json
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag.info import bag_info
from clutch_twin.bag.reader import joint, read_topics
from clutch_twin.cli import main
from clutch_twin.launcher import launch

ROOT = Path(__file__).resolve().parents[1]
DYNO = ROOT / "config" / "centrifugal_dyno.yaml"

#: one short engagement cycle (ramp, hold, release, cool-down) of the judder programs
PROGRAM = """\
name: judder_1
description: one short engagement cycle (DDS test)
steps:
  - name: idle
    set: {motor_speed: 172.788, load_motor_torque: 2.2}
    wait: {time: 0.5}
  - repeat: 1
    name: cycle
    steps:
      - name: ramp
        set: {motor_speed: {ramp_to: 420.97, duration: 1.0}, load_motor_torque: 2.2}
        wait: {time: 1.0}
      - name: hold
        wait: {time: 3.0}
      - name: release
        set: {motor_speed: {ramp_to: 172.788, duration: 1.0}}
        wait: {time: 1.0}
      - name: cool-down
        set: {load_motor_torque: 6.0}
        wait: {time: 1.0}
"""


def _logs(folder: Path) -> str:
    return "\n".join(f"== {p.name}\n{p.read_text()[-2000:]}" for p in sorted(folder.glob("*.log")))


def judder(bag: Path) -> dict:
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["analyze", "judder", str(bag), "--json"]) == 0
    return json.loads(buf.getvalue())


def cycles(report: dict) -> list[dict]:
    return report["bags"][0]["cycles"] if "bags" in report else report["cycles"]


def test_the_dyno_runs_a_cycle_over_dds_and_analyze_judder_reads_its_bag(tmp_path, ros_env):
    program = tmp_path / "judder_1.yaml"
    program.write_text(PROGRAM)
    ref = tmp_path / "inproc"
    assert main(["run", "--config", str(DYNO), "--program", str(program), "--out", str(ref)]) == 0
    dds = tmp_path / "dds"
    # one process per device, as `clutch-twin launch` runs it; on simulated time at half real
    # time and with a 1 s drive watchdog, so that a loaded machine (other tests, other users)
    # does not starve the devices (overruns integrate periods on stale inputs) or the controller
    code = launch(DYNO, program, record=dds, extra_env=ros_env, startup_timeout=120,
                  sim_time=0.5, overrides={"drive_motor": {"watchdog_timeout": 1.0}},
                  log_dir=tmp_path / "logs")
    assert code == 0, "the launched program did not end done:\n" + _logs(tmp_path / "logs")
    topics = {t.name: t for t in bag_info(dds).topics}
    for rel in ("truth/joint_states", "truth/temperature/clutch", "sensors/tachometers",
                "sensors/torque_speed/load", "sensors/temperature/drum",
                "sensors/acceleration/vertical", "sensors/acceleration/horizontal",
                "motor/speed_command", "load_motor/torque_command", "controller/status"):
        assert f"/bench/{rel}" in topics, f"{rel} missing from the DDS bag: {sorted(topics)}"
    assert topics["/bench/sensors/acceleration/vertical"].msgtype == "sensor_msgs/msg/Imu"
    data = read_topics(dds, ["/bench/truth/joint_states", "/bench/sensors/tachometers",
                             "/bench/sensors/acceleration/vertical"])
    js = data["/bench/truth/joint_states"]
    assert js.names[:4] == ["drive", "spider", "drum", "load"] and "clutch" in js.names
    # the speed-controlled drive reached the test speed, the drum was dragged up by the shoes
    assert joint(js, "drive", "velocity").max() == pytest.approx(420.97, rel=0.05)
    ref_js = read_topics(ref, ["/bench/truth/joint_states"])["/bench/truth/joint_states"]
    drum_max = joint(ref_js, "drum", "velocity").max()
    assert drum_max > 50.0
    assert joint(js, "drum", "velocity").max() == pytest.approx(drum_max, rel=0.1)
    tach = data["/bench/sensors/tachometers"]
    assert list(tach.names) == ["drive", "spider", "drum"]
    # the accelerometers keep their sample rate over DDS: every sample of the run is in the bag
    acc = data["/bench/sensors/acceleration/vertical"]
    span = acc.t[-1] - acc.t[0]
    assert len(acc.t) == pytest.approx(5120.0 * span, rel=0.02)
    got, want = cycles(judder(dds)), cycles(judder(ref))
    assert len(got) == len(want) == 1
    for key in ("ts", "td"):
        assert got[0][key] == pytest.approx(want[0][key], rel=0.15), key


#: the ramp into engagement and the first second of sliding (lockstep is slower than real time)
SHORT = """\
name: judder_engage
description: ramp to the test speed, the shoes engage and drag the drum (lockstep test)
steps:
  - name: idle
    set: {motor_speed: 172.788, load_motor_torque: 2.2}
    wait: {time: 0.2}
  - name: ramp
    set: {motor_speed: {ramp_to: 420.97, duration: 1.0}}
    wait: {time: 1.0}
  - name: hold
    wait: {time: 0.8}
"""
TRUTH = "/bench/truth/joint_states"


def truth_rows(bag: Path) -> tuple[np.ndarray, np.ndarray]:
    js = read_topics(bag, [TRUTH])[TRUTH]
    return (np.round(np.asarray(js.t) * 1e3).astype(int),
            np.hstack([js.fields["position"], js.fields["velocity"], js.fields["effort"]]))


def test_lockstep_over_dds_equals_the_in_process_run(tmp_path, ros_env):
    program = tmp_path / "engage.yaml"
    program.write_text(SHORT)
    ref = tmp_path / "inproc"
    assert main(["run", "--config", str(DYNO), "--program", str(program), "--out", str(ref)]) == 0
    dds = tmp_path / "dds"
    code = launch(DYNO, program, record=dds, extra_env=ros_env, startup_timeout=120,
                  composed=True, lockstep=True, log_dir=tmp_path / "logs")
    assert code == 0, "the lockstep program did not end done:\n" + _logs(tmp_path / "logs")
    ka, a = truth_rows(ref)
    kb, b = truth_rows(dds)
    at = {k: i for i, k in enumerate(ka)}
    # DDS stamps run on while the bench holds its initial state until the controller's first
    # command (a period or two): the same state is `shift` periods later on the DDS clock
    best = None
    for shift in range(6):
        pairs = [(at[k - shift], j) for j, k in enumerate(kb) if k - shift in at]
        if len(pairs) < 0.8 * len(ka) * min(1.0, len(kb) / len(ka)):
            continue
        i, j = np.array(pairs).T
        err = float(np.abs(a[i] - b[j]).max())
        if best is None or err < best[0]:
            best = (err, shift, len(pairs))
    assert best is not None, "no common stamps between the bags"
    err, shift, n = best
    assert n > 1000 and shift <= 3
    # engaged and sliding: the compared rows include the shoes' friction torque
    assert np.abs(b[:, -1]).max() > 1.0
    assert err < 1e-6, f"lockstep truth differs from the in-process run by {err} (shift {shift})"
