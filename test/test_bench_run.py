"""The in-process bench and `clutch-twin run` (issue 3, items 3 and 6-8)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

from clutch_twin.bench.config_model import load_bench_config
from clutch_twin.bench.devices import BenchDevices
from clutch_twin.bench.runner import run_program
from clutch_twin.cli import main
from clutch_twin.programs.executor import Commands
from clutch_twin.programs.schema import load_program

ROOT = Path(__file__).resolve().parents[1]
HMCVT = ROOT / "config" / "hmcvt.yaml"
ENGAGE = ROOT / "config" / "programs" / "engage.yaml"
SHIFT = ROOT / "config" / "programs" / "hm1_to_hm2.yaml"


def inertia(cfg, *names: str) -> float:
    """Sum of the named network inertias [kg·m²]."""
    return sum(cfg.network.inertia(n).J for n in names)


def engage(*overrides: str):
    cfg = load_bench_config(HMCVT, list(overrides))
    return run_program(cfg, load_program(ENGAGE, cfg.packs), None)


# --------------------------------------------------------------- calibration
@pytest.mark.parametrize("pressure, peak", [(3e6, 954.0), (4e6, 1352.0)])
def test_peak_friction_torque_matches_the_hmcvt_study(pressure, peak):
    r = engage(f"solenoid_valve.k1.line_pressure={pressure}")
    assert r.status == "done"
    assert r.packs["k1"].peak_torque == pytest.approx(peak, rel=0.03)


@pytest.mark.parametrize("mu_slip", [0.04, 0.08, 0.12])
def test_peak_at_4_mpa_does_not_depend_on_the_slipping_coefficient(mu_slip):
    r = engage(f"clutch_plant.k1.mu_slip={mu_slip}")
    assert r.packs["k1"].peak_torque == pytest.approx(1352.0, rel=0.03)


def test_friction_torque_rises_0_2_s_after_the_valve_command():
    r = engage()
    # engage.yaml switches the valve on at t = 3 s
    assert r.packs["k1"].torque_rise_time - 3.0 == pytest.approx(0.20, abs=0.05)


def test_slipping_time_is_shorter_at_higher_pressure_and_higher_mu_slip():
    slip = {(p, m): engage(f"solenoid_valve.k1.line_pressure={p}", f"clutch_plant.k1.mu_slip={m}")
            .packs["k1"].slip_time for p in (3e6, 4e6) for m in (0.04, 0.12)}
    assert all(math.isfinite(v) and v > 0 for v in slip.values())
    assert slip[(4e6, 0.04)] < slip[(3e6, 0.04)]
    assert slip[(4e6, 0.12)] < slip[(3e6, 0.12)]
    assert slip[(3e6, 0.12)] < slip[(3e6, 0.04)]
    assert slip[(4e6, 0.12)] < slip[(4e6, 0.04)]


def test_cli_run_with_3_mpa_gives_the_calibration_peak_in_the_bag(tmp_path, capsys):
    from clutch_twin.bag.reader import read_topics
    out = tmp_path / "bag"
    code = main(["run", "--config", str(HMCVT), "--program", str(ENGAGE), "--out", str(out),
                 "--set", "solenoid_valve.k1.line_pressure=3e6"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "k1" in printed and "peak torque" in printed
    td = read_topics(out, ["/bench/truth/joint_states"])["/bench/truth/joint_states"]
    k1 = td.names.index("k1")
    peak = abs(td.fields["effort"][:, k1]).max()
    assert peak == pytest.approx(954.0, rel=0.03)
    summary = json.loads((out / "clutch_twin_summary.json").read_text())
    assert summary["packs"]["k1"]["peak_torque"] == pytest.approx(peak, rel=1e-12)


# -------------------------------------------------------------- conservation
def test_friction_work_equals_heat_into_plates_plus_heat_to_oil():
    r = engage()
    k1 = r.packs["k1"]
    assert k1.friction_work > 1e3
    assert k1.heat_stored + k1.heat_to_oil == pytest.approx(k1.friction_work, rel=0.01)


def test_ratio_weighted_angular_momentum_is_conserved_without_motor_and_brake_torque():
    # no speed hold of the output before k1 engages: it would be an external torque
    cfg = load_bench_config(HMCVT, ["drive_motor.motor_type=electric", "clutch_plant.k2.drag_coefficient=0.0",
                                    'clutch_plant.hold=[""]'])
    dev = BenchDevices(cfg)
    r1 = cfg.pack["k1"].ratio
    j_in, j_out = inertia(cfg, "motor", "input_shaft"), inertia(cfg, "output_shaft", "brake")

    def momentum() -> float:
        w_in, w_out = dev.plant.speeds()
        return j_in * w_in + j_out * w_out / r1      # torques tau on input, -r1*tau on output
    cmd = Commands({"k1": 1.0, "k2": 0.0}, motor_speed=0.0, motor_torque_limit=0.0, brake_current=0.0)
    before = momentum()
    for _ in range(1500):
        dev.step(cmd)
    assert dev.plant.pack_mode("k1") == 0, "k1 must have locked up"
    assert abs(dev.truth.effort[0]) == 0.0 and dev.plant.brake_torque == 0.0
    assert momentum() == pytest.approx(before, rel=1e-3)


def test_locked_pack_transmits_exactly_the_constraint_torque():
    cfg = load_bench_config(HMCVT, ["clutch_plant.k2.drag_coefficient=0.0"])   # only k1 couples the shafts
    dev = BenchDevices(cfg)
    cmd = Commands({"k1": 1.0, "k2": 0.0}, motor_speed=230.38, motor_torque_limit=None, brake_current=0.14)
    for _ in range(2000):
        dev.step(cmd)
    assert dev.plant.pack_mode("k1") == 0
    rb = cfg.pack["k1"].ratio
    j1, j2 = inertia(cfg, "motor", "input_shaft"), inertia(cfg, "output_shaft", "brake")
    tr = dev.truth
    tm, tb = tr.effort[0], -tr.effort[3]
    # J1*rb*a_out = Tm - T, J2*a_out = rb*T - Tb  ->  T = (J2*Tm + J1*rb*Tb)/(J2 + J1*rb²)
    expected = (j2 * tm + j1 * rb * tb) / (j2 + j1 * rb ** 2)
    assert tr.effort[tr.names.index("k1")] == pytest.approx(expected, rel=1e-9)


# ------------------------------------------------------------- determinism
def test_same_inputs_and_seed_give_identical_payloads(tmp_path):
    from rosbags.highlevel import AnyReader
    bags = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert main(["run", "--config", str(HMCVT), "--program", str(ENGAGE), "--out", str(out),
                     "--seed", "7"]) == 0
        with AnyReader([out]) as reader:
            bags.append([(c.topic, t, raw) for c, t, raw in reader.messages()])
    assert len(bags[0]) > 10000
    assert bags[0] == bags[1]


# -------------------------------------------------------------- bag contents
@pytest.fixture(scope="module")
def shift_bag(tmp_path_factory):
    out = tmp_path_factory.mktemp("shift") / "bag"
    assert main(["run", "--config", str(HMCVT), "--program", str(SHIFT), "--out", str(out)]) == 0
    return out


def test_bag_has_every_topic_of_the_contract_at_its_rate(shift_bag):
    from clutch_twin.bag.topics import bench_topics, full_name
    from rosbags.highlevel import AnyReader
    with AnyReader([shift_bag]) as reader:
        topics = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        duration = (reader.end_time - reader.start_time) * 1e-9
    for spec in bench_topics(["k1", "k2"]):
        if spec.direction == "clock" or spec.name in ("estop", "motor/torque_limit"):
            continue
        name = full_name(spec.name)
        assert name in topics, f"{name} missing"
        assert topics[name][0] == spec.msgtype
        if spec.direction == "status":           # 10 Hz plus every change of state or step
            assert topics[name][1] >= duration * spec.rate_hz
        elif spec.rate_hz:
            assert topics[name][1] == pytest.approx(duration * spec.rate_hz, rel=0.02, abs=2)


def test_header_stamps_equal_simulated_time_and_the_mcap_library_reads_the_bag(shift_bag):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    with AnyReader([shift_bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/bench/truth/joint_states"]
        for i, (c, t, raw) in enumerate(reader.messages(connections=conns)):
            msg = reader.deserialize(raw, c.msgtype)
            assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == t
            assert t == (i + 1) * 1_000_000        # 1 kHz in simulated time from t = 0
            if i > 50:
                break
    mcap_file = next(shift_bag.glob("*.mcap"))
    with mcap_file.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    schemas = {s.name for s in summary.schemas.values()}
    assert "sensor_msgs/msg/JointState" in schemas
    assert sum(summary.statistics.channel_message_counts.values()) > 10000
    meta = yaml.safe_load((shift_bag / "metadata.yaml").read_text())
    assert meta["rosbag2_bagfile_information"]["version"] == 9


def test_sqlite3_storage_is_readable(tmp_path):
    from rosbags.highlevel import AnyReader
    out = tmp_path / "bag"
    assert main(["run", "--config", str(HMCVT), "--program", str(ENGAGE), "--out", str(out),
                 "--storage", "sqlite3"]) == 0
    with AnyReader([out]) as reader:
        assert reader.message_count > 10000


# --------------------------------------------------------------- bad input
@pytest.fixture
def params(tmp_path):
    """Write a modified copy of config/hmcvt.yaml; returns a function(edit) -> path."""
    def make(edit) -> Path:
        data = yaml.safe_load(HMCVT.read_text())
        edit(data)
        path = tmp_path / "bench.yaml"
        path.write_text(yaml.safe_dump(data))
        return path
    return make


def _set(section: str, *keys_value):
    *keys, value = keys_value

    def edit(data):
        d = data[f"/**/{section}"]["ros__parameters"]
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
    return edit


@pytest.mark.parametrize("edit, key, reason", [
    (_set("clutch_plant", "k1", "mu_statik", 0.1), "clutch_plant.k1.mu_statik", "unknown parameter"),
    (_set("clutch_plant", "motor", "J", "heavy"), "clutch_plant.motor.J", "expected a number"),
    (_set("clutch_plant", "output_shaft", "J", -1.0), "clutch_plant.output_shaft.J", "must be > 0"),
    (_set("solenoid_valve", "k1", "line_pressure", 7.0e6), "solenoid_valve.k1.line_pressure",
     "exceeds the pack limit"),
    (_set("solenoid_valve", "k3", {"line_pressure": 3.0e6}), "solenoid_valve.k3.line_pressure", "unknown pack"),
])
def test_bad_config_exits_2_with_one_line_naming_file_key_reason(params, tmp_path, capsys, edit, key, reason):
    path = params(edit)
    out = tmp_path / "out"
    code = main(["run", "--config", str(path), "--program", str(ENGAGE), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1
    assert str(path) in err and key in err and reason in err
    assert not out.exists()


def test_unknown_pack_in_program_exits_2(tmp_path, capsys):
    prog = tmp_path / "p.yaml"
    prog.write_text("name: x\nsteps:\n  - name: s\n    set: {valve: {k9: 1.0}}\n    wait: {time: 0.1}\n")
    code = main(["run", "--config", str(HMCVT), "--program", str(prog), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and str(prog) in err and "k9" in err


@pytest.mark.parametrize("which", ["config", "program"])
def test_missing_file_exits_2(tmp_path, capsys, which):
    args = {"config": str(HMCVT), "program": str(ENGAGE)}
    args[which] = str(tmp_path / "nope.yaml")
    code = main(["run", "--config", args["config"], "--program", args["program"], "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "nope.yaml" in err


def test_existing_out_is_never_overwritten_without_force(tmp_path, capsys):
    out = tmp_path / "bag"
    out.mkdir()
    (out / "precious.txt").write_text("measured")
    code = main(["run", "--config", str(HMCVT), "--program", str(ENGAGE), "--out", str(out)])
    assert code == 2 and "--force" in capsys.readouterr().err
    assert (out / "precious.txt").read_text() == "measured"


def test_failed_run_leaves_no_partial_bag(tmp_path, monkeypatch):
    import clutch_twin.bench.devices as devices
    cfg = load_bench_config(HMCVT)
    prog = load_program(ENGAGE, cfg.packs)
    calls = {"n": 0}
    original = devices.BenchDevices.step

    def failing(self, cmd):
        calls["n"] += 1
        if calls["n"] == 500:
            raise RuntimeError("simulated crash")
        original(self, cmd)
    monkeypatch.setattr(devices.BenchDevices, "step", failing)
    with pytest.raises(RuntimeError, match="simulated crash"):
        run_program(cfg, prog, tmp_path / "bag")
    assert list(tmp_path.iterdir()) == []


def test_set_accepts_a_declared_parameter_the_file_leaves_at_its_default():
    cfg = load_bench_config(HMCVT, ["drive_motor.rated_power=90e3", "clutch_plant.k2.thermal.steel_plates=5"])
    assert cfg.motor.rated_power == 90e3
    assert cfg.thermal["k2"].steel_plates == 5


@pytest.mark.parametrize("override, match", [
    ("clutch_plant.k1.mu_slipp=0.1", "unknown parameter"),
    ("solenoid_valve.k1.line_pressure=high", "expected a number"),
    ("wheel.k1.mu_slip=0.1", "unknown node"),
    ("clutch_plant.k1.mu_slip", "NODE.PARAM=VALUE"),
])
def test_bad_set_is_a_config_error_naming_the_key(override, match):
    from clutch_twin.config import ConfigError
    with pytest.raises(ConfigError, match=match):
        load_bench_config(HMCVT, [override])


def test_single_clutch_config_has_the_separation_study_pack():
    cfg = load_bench_config(ROOT / "config" / "single_clutch.yaml")
    pack = cfg.pack["k1"]
    assert cfg.packs == ["k1"]
    assert pack.friction_surfaces == 12                      # 6 friction plates x 2 faces
    assert cfg.thermal["k1"].steel_plates == 7 and cfg.thermal["k1"].friction_plates == 6
    assert pack.mean_radius == pytest.approx(0.0583, abs=1e-4)   # PHYSICS 2.3
    assert pack.face_area == pytest.approx(5.446e-3, rel=1e-3)
    r = run_program(cfg, load_program(ROOT / "config" / "programs" / "separation.yaml", cfg.packs), None)
    assert r.status == "done" and r.packs["k1"].friction_work > 0


@pytest.mark.parametrize("override, reason", [
    ("clutch_plant.interlock_temperature=62.0", "plate over-temperature: pack k1"),
    ("clutch_plant.interlock_speed=200.0", "over-speed: input shaft"),
    ("powder_brake.max_slip_power=5e3", "brake slip power"),
])
def test_interlock_puts_the_bench_in_its_safe_state_and_says_why(override, reason):
    cfg = load_bench_config(HMCVT, [override])
    dev = BenchDevices(cfg)
    r = run_program(cfg, load_program(ENGAGE, cfg.packs), None, devices=dev)
    assert r.status == "aborted" and reason in r.reason
    assert dev.estopped and dev.motor.estopped
    for _ in range(300):                         # the valves drain (gradually), no motor torque
        dev.step(Commands({"k1": 1.0, "k2": 0.0}, 230.0, None, 0.14))
    assert dev.valves["k1"].normal_force == 0.0 and dev.truth.effort[0] <= 0.0


def test_interlock_is_recorded_as_estop_and_aborted_status(tmp_path):
    from clutch_twin.bag.reader import read_topics
    out = tmp_path / "bag"
    code = main(["run", "--config", str(HMCVT), "--program", str(ENGAGE), "--out", str(out),
                 "--set", "clutch_plant.interlock_temperature=62.0"])
    assert code == 1
    data = read_topics(out, ["/bench/estop", "/bench/controller/status"])
    assert data["/bench/estop"].fields["data"].tolist() == [True]
    last = data["/bench/controller/status"].fields["messages"][-1]
    assert last["message"] == "aborted" and "over-temperature" in str(last)
