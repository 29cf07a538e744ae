"""``clutch-twin analyze judder`` on a SYNTHETIC 3-cycle bag (standalone integration, no rig)."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from clutch_twin.bag.imu import IMU_TYPE, decode_imu_block, encode_imu_block, imu_size
from clutch_twin.bag.messages import encode_joint_state, encode_temperature
from clutch_twin.bag.writer import BagWriter
from clutch_twin.cli import main
from clutch_twin.physics.linings import load_linings
from clutch_twin.physics.shoe_clutch import ShoeClutch

REPO = Path(__file__).resolve().parents[1]
RPM = math.pi / 30.0
CYCLE = 6.0


def spider_speed(t: float) -> float:
    """Synthetic spider speed [rad/s]: idle 660 r/min, ramp to 1600 r/min, hold, back to idle."""
    tc = t % CYCLE
    lo, hi = 660.0 * RPM, 1600.0 * RPM
    if tc < 0.5:
        return lo
    if tc < 1.5:
        return lo + (hi - lo) * (tc - 0.5)
    if tc < 4.0:
        return hi
    if tc < 4.5:
        return hi - (hi - lo) * (tc - 4.0) / 0.5
    return lo


def synthetic_run(cycles: int = 3, dt: float = 1e-3):
    """Drum of 0.15 kg m^2 with viscous load 0.06 N m s/rad driven by lining 7 (explicit Euler)."""
    clutch = ShoeClutch()
    law = load_linings()[7].friction_law()
    n = int(round(cycles * CYCLE / dt))
    t = dt * np.arange(n)
    ws, wd, tq = np.zeros(n), np.zeros(n), np.zeros(n)
    drum = 0.0
    for i in range(n):
        w = spider_speed(t[i])
        slip = max(w - drum, 0.0)
        torque = clutch.torque(w, law.mu(slip)) if slip > 0.0 else 0.0
        ws[i], wd[i], tq[i] = w, drum, torque
        drum += dt * (torque - 0.06 * drum) / 0.15
    return t, ws, wd, tq


@pytest.fixture(scope="module")
def synthetic_bag(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("judder") / "synthetic"
    t, ws, wd, tq = synthetic_run()
    with BagWriter(out) as bag:
        js = bag.add_topic("/bench/truth/joint_states", "sensor_msgs/msg/JointState")
        for i in range(len(t)):
            ns = int(round(t[i] * 1e9))
            bag.write(js, ns, encode_joint_state(ns, ["drive", "clutch", "drum"], [0, 0, 0],
                                                 [2.5 * ws[i], ws[i] - wd[i], wd[i]],
                                                 [0.0, tq[i], 0.0]))
        ir = bag.add_topic("/bench/sensors/temperature/drum", "sensor_msgs/msg/Temperature")
        for i in range(0, len(t), 100):
            ns = int(round(t[i] * 1e9))
            bag.write(ir, ns, encode_temperature(ns, 26.0 + 0.5 * t[i]))
        fs = 5120.0
        ta = np.arange(0.0, t[-1], 1.0 / fs)
        contact = np.interp(ta, t, (tq > 0).astype(float))
        acc = contact * 2.0 * np.sin(2 * math.pi * 143.0 * ta)        # synthetic judder tone
        h = bag.add_topic("/bench/sensors/acceleration/vertical", IMU_TYPE)
        stamps = np.round(ta * 1e9).astype(np.int64)
        bag.write_block(h, stamps, encode_imu_block(stamps, acc, "vertical"))
    return out


def test_imu_block_matches_rosbags_serialization() -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    rows = encode_imu_block(np.array([1_500_000_123, 7]), np.array([0.25, -3.0]), "horizontal",
                            variance=0.01)
    assert rows.shape[1] == imu_size("horizontal")
    msg = store.deserialize_cdr(rows[0].tobytes(), IMU_TYPE)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_123)
    assert msg.header.frame_id == "horizontal"
    assert msg.linear_acceleration.z == 0.25 and msg.linear_acceleration.x == 0.0
    assert msg.orientation_covariance[0] == -1.0
    assert msg.linear_acceleration_covariance[8] == 0.01
    assert store.serialize_cdr(msg, IMU_TYPE) == rows[0].tobytes()
    stamps, acc = decode_imu_block(rows)
    assert stamps.tolist() == [1_500_000_123, 7] and acc[:, 2].tolist() == [0.25, -3.0]


@pytest.mark.parametrize("frame_id", ["vertical", "horizontal", "x", "abcdefgh"])
@pytest.mark.parametrize("axes", [1, 3])
@pytest.mark.parametrize("variance", [0.0, 4.0e-4])
def test_every_imu_block_row_is_byte_identical_to_rosbags(frame_id: str, axes: int,
                                                          variance: float) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    rng = np.random.default_rng(axes)
    stamps = np.array([0, 7, 1_999_999_999, 2_000_000_000, 1_765_000_000_123_456_789])
    acc = rng.standard_normal((len(stamps), 3)) * 100.0 if axes == 3 else \
        np.array([0.0, -0.0, 1e-310, -489.9, 3.25])
    rows = encode_imu_block(stamps, acc, frame_id, variance=variance)
    Imu = store.types[IMU_TYPE]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Quat = store.types["geometry_msgs/msg/Quaternion"]
    Vec = store.types["geometry_msgs/msg/Vector3"]
    unknown = np.zeros(9)
    unknown[0] = -1.0
    for k, st in enumerate(stamps.tolist()):
        xyz = acc[k] if axes == 3 else (0.0, 0.0, acc[k])
        msg = Imu(Header(Time(st // 1_000_000_000, st % 1_000_000_000), frame_id),
                  Quat(0.0, 0.0, 0.0, 0.0), unknown, Vec(0.0, 0.0, 0.0), unknown,
                  Vec(*map(float, xyz)), np.diag([variance] * 3).ravel())
        assert rows[k].tobytes() == store.serialize_cdr(msg, IMU_TYPE), (k, st)
    again = encode_imu_block(stamps[:2], acc[:2], frame_id, variance=variance)
    assert again.tobytes() == rows[:2].tobytes()          # the cached template is untouched


def test_reader_decodes_imu_topics_with_the_fast_path(synthetic_bag: Path) -> None:
    from clutch_twin.bag.reader import read_topics
    td = read_topics(synthetic_bag, ["sensors/acceleration/vertical"])["sensors/acceleration/vertical"]
    ta = np.arange(0.0, 3 * CYCLE - 1e-3, 1.0 / 5120.0)
    assert len(td) == len(ta)
    np.testing.assert_allclose(td.t, np.round(ta * 1e9) * 1e-9, atol=1e-9)
    assert np.abs(td.fields["linear_acceleration.z"]).max() == pytest.approx(2.0, abs=0.01)
    assert not td.fields["linear_acceleration.x"].any()
    assert td.fields["orientation_covariance"].shape == (len(ta), 9)


@dataclass
class Result:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def run_cli(capsys):
    """``clutch-twin analyze judder ARGS`` in this process (as the console script runs it)."""
    def run(*args: str) -> Result:
        capsys.readouterr()
        rc = main(["analyze", "judder", *args])
        out = capsys.readouterr()
        return Result(rc, out.out, out.err)
    return run


def test_analyze_judder_finds_three_cycles_with_their_indicators(run_cli, synthetic_bag: Path,
                                                                 tmp_path: Path) -> None:
    proc = run_cli(str(synthetic_bag), "--json", "--lining", "7", "--plot", str(tmp_path / "p"),
                   "--plot-every", "2")
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(proc.stdout)
    cycles = rep["cycles"]
    assert len(cycles) == 3 and rep["summary"]["lining"] == 7
    lib = load_linings()
    for c in cycles:
        # mu is recovered from torque through the shoe balance, so the low-Vx fit sees the
        # lining's law: mean slope over the 0..1 m/s window of lining 7 (at 26 degC)
        assert c["slope"] is None or c["slope"] < 0.0
        assert c["ratio"] > 0.0 and c["judder_class"] in ("acceptable", "judder")
        assert c["vc"] == pytest.approx(float(lib.critical_velocity(7, 0.28)), rel=0.05)
        assert c["temperature_rise"] > 0.0
        assert c["accel_peak_hz"]["vertical"] == pytest.approx(143.0, abs=4.0)
        assert c["ir_rise"] > 0.0
    assert cycles[1]["t_start"] == pytest.approx(cycles[0]["t_start"] + CYCLE, abs=0.01)
    files = sorted(p.name for p in (tmp_path / "p").iterdir())
    assert {"summary.png", "cycle_001.png", "cycle_003.png", "spectrum_003.png"} <= set(files)
    assert "cycle_002.png" not in files                # plotted: 1, every 2nd, the last


def test_td_uses_the_study_definition_on_the_synthetic_cycle(run_cli, synthetic_bag: Path) -> None:
    t, ws, wd, tq = synthetic_run(cycles=1)
    vx = 0.065 * (ws - wd)
    i = int(np.flatnonzero(vx >= 9.5)[0])
    sel = (t >= t[i]) & (t <= t[i] + 1.0)
    proc = run_cli(str(synthetic_bag), "--json", "--lining", "7")
    first = json.loads(proc.stdout)["cycles"][0]
    assert first["td"] == pytest.approx(float(np.mean(tq[sel])), rel=2e-3)
    assert first["ts"] == pytest.approx(float(tq[:int(CYCLE / 1e-3)].max()), rel=1e-6)


def test_several_bags_make_one_comparison(run_cli, synthetic_bag: Path, tmp_path: Path) -> None:
    proc = run_cli(str(synthetic_bag), str(synthetic_bag), "--plot", str(tmp_path / "c"))
    assert proc.returncode == 0, proc.stderr
    assert "mean Ts/Td" in proc.stdout
    assert (tmp_path / "c" / "comparison.png").is_file()


def test_bag_without_truth_joint_states_exits_2_naming_the_topic(run_cli, tmp_path: Path) -> None:
    out = tmp_path / "empty"
    with BagWriter(out) as bag:
        h = bag.add_topic("/bench/sensors/temperature/drum", "sensor_msgs/msg/Temperature")
        bag.write(h, 0, encode_temperature(0, 20.0))
    proc = run_cli(str(out))
    assert proc.returncode == 2
    assert "truth/joint_states is not in the bag" in proc.stderr


def test_unknown_lining_exits_2(run_cli, synthetic_bag: Path) -> None:
    proc = run_cli(str(synthetic_bag), "--lining", "42")
    assert proc.returncode == 2 and "linings.42: no such lining" in proc.stderr
