"""The centrifugal-clutch dynamometer over DDS (issue 12: "the rig runs in both wirings").

`clutch-twin launch` starts the dyno's own devices (drive motor, plant with the shoe
clutch, load motor, tachometers/torque meter, IR, accelerometers) from the same params
file as `clutch-twin run`; a one-cycle program runs over DDS in real time, the bag has the dyno's
topics (accelerometers at their full 5120 Hz) and `analyze judder` reads it like the
in-process bag; in lockstep the truth equals the in-process run's.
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
    # one process per device in real time, as `clutch-twin launch` runs it; the drive's
    # watchdog gets 1 s: a loaded machine may starve the controller (test_ros_wirings), and
    # stopping nine processes may take longer than the default 10 s before SIGTERM
    code = launch(DYNO, program, record=dds, extra_env=ros_env, startup_timeout=120,
                  stop_timeout=60, overrides={"drive_motor": {"watchdog_timeout": 1.0}},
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
    # the speed-controlled drive reached the test speed, the shoes dragged the drum up.  Only
    # bounds here: in real time a loaded machine makes the nodes overrun, and periods caught
    # up on held inputs shake the stiff speed loop (the physics equality is the lockstep test's)
    assert joint(js, "drive", "velocity").max() > 0.95 * 420.97
    assert joint(js, "drum", "velocity").max() > 20.0
    tach = data["/bench/sensors/tachometers"]
    assert list(tach.names) == ["drive", "spider", "drum"]
    # the accelerometers publish on their 5120 Hz sample grid over DDS (how much of it a
    # loaded recorder keeps is a measurement, README "The dyno over DDS", not asserted here)
    acc = data["/bench/sensors/acceleration/vertical"]
    steps = np.diff(np.asarray(acc.t))
    assert len(acc.t) > 5120 and (steps > 0).all()
    assert float(np.median(steps)) == pytest.approx(1.0 / 5120.0, rel=1e-3)
    got, want = cycles(judder(dds)), cycles(judder(ref))
    assert len(got) == len(want) == 1
    assert got[0]["cycle"] == 1
    for key in ("ts", "td", "ratio", "vc", "temperature_rise"):
        assert got[0][key] > 0.0, key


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


def run_both(tmp_path: Path, ros_env: dict[str, str], text: str) -> tuple[Path, Path]:
    """Bags of program ``text`` on the dyno: in-process, and launched composed in lockstep."""
    program = tmp_path / "program.yaml"
    program.write_text(text)
    ref = tmp_path / "inproc"
    assert main(["run", "--config", str(DYNO), "--program", str(program), "--out", str(ref)]) == 0
    dds = tmp_path / "dds"
    code = launch(DYNO, program, record=dds, extra_env=ros_env, startup_timeout=120,
                  stop_timeout=60, composed=True, lockstep=True, log_dir=tmp_path / "logs")
    assert code == 0, "the lockstep program did not end done:\n" + _logs(tmp_path / "logs")
    return ref, dds


def test_lockstep_over_dds_equals_the_in_process_run(tmp_path, ros_env):
    ref, dds = run_both(tmp_path, ros_env, SHORT)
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
    assert shift <= 3
    # the whole program is in the bag (the recorder found the dyno's topics before the clock ran)
    assert len(kb) >= len(ka) and n == len(ka)
    # engaged and sliding: the compared rows include the shoes' friction torque
    assert np.abs(b[:, -1]).max() > 1.0
    assert err < 1e-6, f"lockstep truth differs from the in-process run by {err} (shift {shift})"
    # the IR thermometer advances every device period over DDS too (the 100 Hz truth
    # interpolated linearly), as in-process: the same readings (noise included, same seed).
    # Updated once per 10 ms truth sample, one of these 20 readings was 0.1 K (its
    # resolution) off
    ir = "/bench/sensors/temperature/drum"
    want = read_topics(ref, [ir])[ir]
    got = read_topics(dds, [ir])[ir]
    # readings every 100 ms from 0.1 s on in both (the DDS stamps a period or two later)
    a_ir = np.asarray(want.fields["temperature"]).ravel()
    b_ir = np.asarray(got.fields["temperature"]).ravel()
    n = min(len(a_ir), len(b_ir))
    assert n >= len(a_ir) - 1 and abs(float(got.t[0]) - float(want.t[0])) < 0.0035
    diff = np.abs(a_ir[:n] - b_ir[:n])
    assert diff.max() < 1e-9, f"IR readings differ: {a_ir[:n]} vs {b_ir[:n]}"


#: three short cycles, the second unlogged (log_every 3: cycles 1 and 3 are recorded)
GATED = """\
name: judder_gated
description: three short cycles, cycle 2 unlogged (log_every 3; DDS recorder test)
steps:
  - name: idle
    set: {motor_speed: 172.788, load_motor_torque: 2.2}
    wait: {time: 0.3}
  - repeat: 3
    name: cycle
    log_every: 3
    steps:
      - name: ramp
        set: {motor_speed: {ramp_to: 420.97, duration: 0.6}, load_motor_torque: 2.2}
        wait: {time: 0.6}
      - name: hold
        wait: {time: 0.6}
      - name: release
        set: {motor_speed: {ramp_to: 172.788, duration: 0.3}}
        wait: {time: 0.3}
      - name: cool-down
        set: {load_motor_torque: 6.0}
        wait: {time: 0.3}
"""
ACCEL = "/bench/sensors/acceleration/vertical"


def test_lockstep_recorder_leaves_out_the_unlogged_cycle_as_the_in_process_run(tmp_path,
                                                                               ros_env):
    ref, dds = run_both(tmp_path, ros_env, GATED)
    # cycle 2 runs from 2.1 s to 3.9 s of the program; in-process nothing of it is in the bag
    ka, _ = truth_rows(ref)
    assert not ((ka > 2100) & (ka <= 3900)).any()
    assert len(ka) == 5700 - 1800                        # 1 ms periods, stamps (0, 5.7 s]
    kb, _ = truth_rows(dds)
    # over DDS the bench time is a few periods ahead of the program's (the bench holds its
    # initial state until the first command); the recorder places each switch at the last
    # truth sample received before the controller's status: the same periods are left out
    gaps = [(int(kb[g]), int(kb[g + 1])) for g in np.flatnonzero(np.diff(kb) > 1)]
    assert len(gaps) == 1, f"recorded periods have gaps {gaps}"
    (lo, hi), = gaps
    assert 0 <= lo - 2100 <= 4 and 0 <= hi - 3901 <= 4 and abs((hi - 3901) - (lo - 2100)) <= 2, \
        f"unlogged span {lo}..{hi} ms over DDS, in-process 2100..3901 ms"
    for lo, hi in ((305, 2095), (3905, 5695)):          # cycles 1 and 3: every period recorded
        seen = set(kb[(kb >= lo) & (kb <= hi)].tolist())
        assert seen == set(range(lo, hi + 1)), f"periods of {lo}..{hi} ms missing"
    assert abs(len(kb[kb <= 5700]) - len(ka)) <= 20
    acc = np.asarray(read_topics(dds, [ACCEL])[ACCEL].t)
    assert not ((acc > 2.11) & (acc < 3.89)).any()
    assert ((acc > 0.5) & (acc < 2.0)).sum() > 5000 and ((acc > 4.0) & (acc < 5.6)).sum() > 5000
    # the program's record stays whole, and the analysis sees cycles 1 and 3 in both bags
    names = {m["values"].get("step_name", "") for m in
             read_topics(dds, ["/bench/controller/status"])["/bench/controller/status"]
             .fields["messages"]}
    assert any("[cycle 2/3]" in n for n in names)
    assert [c["cycle"] for c in cycles(judder(dds))] == [1, 3]
    assert [c["cycle"] for c in cycles(judder(ref))] == [1, 3]
