"""Benches as driveline networks: the network form reproduces the old plant, rcl parses it,
both wirings build the same plant from it."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bench.config_model import load_bench_config
from clutch_twin.bench.devices import BenchDevices
from clutch_twin.config import load_params_file

ROOT = Path(__file__).resolve().parents[1]
CFG = ROOT / "config"
sys.path.insert(0, str(ROOT / "test" / "fixtures"))
from make_plant_truth import truth_of  # noqa: E402

# The old plant's results are a fixture generated once from the pre-network code (commit
# 5d48cbe, test/fixtures/make_plant_truth.py, truth topics every 25 ms plus the exact run
# summaries), not a run from git history: CI need not have the history.
FIXTURE = json.loads((ROOT / "test" / "fixtures" / "plant_truth_5d48cbe.json").read_text())
HMCVT_AS_BEFORE = ['clutch_plant.hold=[""]']   # the old plant let the output coast before the command


def _close(old: float, new: float, scale: float) -> bool:
    if isinstance(old, float) and math.isnan(old):
        return math.isnan(new)
    return abs(new - old) <= 1e-9 * max(abs(old), scale)


@pytest.mark.parametrize("case", sorted(FIXTURE["cases"]))
def test_network_form_reproduces_the_old_plant_truth_within_1e_9(case):
    config, program = case.split(":")
    overrides = HMCVT_AS_BEFORE if config == "hmcvt.yaml" else []
    new = truth_of(CFG / config, CFG / "programs" / program, overrides)
    old = FIXTURE["cases"][case]
    assert set(new["topics"]) == set(old["topics"])
    for topic, rec in old["topics"].items():
        got = new["topics"][topic]
        assert got.get("names") == rec.get("names"), topic
        assert len(got["t"]) == len(rec["t"]), topic
        for f, values in rec.items():
            if f == "names":
                continue
            a, b = np.asarray(values, float), np.asarray(got[f], float)
            scale = max(float(np.nanmax(np.abs(a))), 1e-12)      # relative to the signal's range
            assert np.allclose(b, a, rtol=1e-9, atol=1e-9 * scale, equal_nan=True), (topic, f)
    for pack, summary in old["summary"].items():
        for key, value in summary.items():
            assert _close(value, new["summary"][pack][key], 0.0), (pack, key)


@pytest.mark.parametrize("config, joints", [
    ("hmcvt.yaml", ["motor", "input_shaft", "output_shaft", "brake", "k1", "k2"]),
    ("single_clutch.yaml", ["motor", "input_shaft", "output_shaft", "brake", "k1"]),
])
def test_truth_names_one_joint_per_inertia_then_one_per_clutch_in_declared_order(config, joints):
    dev = BenchDevices(load_bench_config(CFG / config))
    assert dev.truth.names == joints


@pytest.mark.parametrize("config", ["hmcvt.yaml", "single_clutch.yaml", "separation_bench.yaml"])
def test_rcl_parses_the_network_section_and_the_dds_plant_builds_the_same_network(ros_domain, config):
    from rosutil import ros_context
    from clutch_twin.nodes.clutch_plant import create_node

    path = CFG / config
    cfg = load_bench_config(path)
    flat = load_params_file(path).get("clutch_plant")
    with ros_context(ros_domain) as context:
        node = create_node(context=context, namespace="/bench",
                           cli_args=["--ros-args", "--params-file", str(path)])
        try:
            params = {name: node.get_parameter(name).value for name in flat}
            net = node.network
            names = node.truth.names
            period = node.period
        finally:
            node.destroy_node()
    assert params == flat                          # every element key, typed as our loader reads it
    assert net.order == cfg.network.order          # declaration order survives rcl
    assert [(i.name, i.J, i.w0) for i in net.inertias] == [(i.name, i.J, i.w0) for i in cfg.network.inertias]
    assert [(f.name, f.params, f.a, f.b, f.input) for f in net.frictions] == \
        [(f.name, f.params, f.a, f.b, f.input) for f in cfg.network.frictions]
    assert names == BenchDevices(cfg).truth.names and period == cfg.common.device_period


def _slip_at(config: Path, program: str, t_command: float, overrides=()) -> tuple[float, object]:
    """Slip of k1 [r/min] at ``t_command`` [s] and the run summary of ``program``."""
    from clutch_twin.bench.runner import run_program
    from clutch_twin.programs.schema import load_program

    cfg = load_bench_config(config, list(overrides))
    dev = BenchDevices(cfg)
    seen = {}
    step = dev.step

    def recording_step(cmd):
        step(cmd)
        if abs(dev.t - t_command) < 1e-9:
            seen["slip"] = dev.truth.velocity[dev.truth.names.index("k1")] * 30.0 / math.pi
    dev.step = recording_step
    result = run_program(cfg, load_program(CFG / "programs" / program, cfg.packs), None, devices=dev)
    return seen["slip"], result


def test_hmcvt_slip_of_k1_is_the_studys_1000_rpm_at_the_engagement_command():
    slip, result = _slip_at(CFG / "hmcvt.yaml", "engage.yaml", 3.0)    # engage.yaml: valve on at 3 s
    assert slip == pytest.approx(1000.0, rel=1e-3)
    assert result.packs["k1"].peak_torque == pytest.approx(1352.0, rel=0.03)


def test_without_the_hold_open_pack_drag_spins_the_output_up_during_the_coast():
    slip, _ = _slip_at(CFG / "hmcvt.yaml", "engage.yaml", 3.0, HMCVT_AS_BEFORE)
    assert slip == pytest.approx(923.0, abs=1.0)        # the old plant's state at the command


def test_separation_bench_coupling_carries_the_pack_torque_through_its_twist(tmp_path):
    from clutch_twin.bag.reader import joint, read_topics
    from clutch_twin.bench.runner import run_program
    from clutch_twin.programs.schema import load_program

    cfg = load_bench_config(CFG / "separation_bench.yaml")
    coupling = next(c for c in cfg.network.connections if c.name == "input_coupling")
    result = run_program(cfg, load_program(CFG / "programs" / "separation.yaml", cfg.packs), tmp_path / "bag")
    assert result.status == "done"
    td = read_topics(tmp_path / "bag", ["truth/joint_states"])["truth/joint_states"]
    k1 = np.abs(joint(td, "k1", "effort"))
    i = int(np.argmax(k1))                              # slipping at the peak (no lock-up here)
    shaft = joint(td, "input_shaft", "effort")[i]       # torque through the flexible coupling
    twist = joint(td, "motor", "position")[i] - joint(td, "input_shaft", "position")[i]
    rate = joint(td, "motor", "velocity")[i] - joint(td, "input_shaft", "velocity")[i]
    assert shaft == pytest.approx(coupling.params["c"] * twist + coupling.params["d"] * rate, rel=1e-9)
    assert shaft == pytest.approx(k1[i], rel=0.05)      # the drive side passes the pack torque on
    assert k1[i] == pytest.approx(result.packs["k1"].peak_torque, rel=1e-12)


# ------------------------------------------------------------------ bad input
def _edit_hmcvt(tmp_path, edit):
    import yaml
    data = yaml.safe_load((CFG / "hmcvt.yaml").read_text())
    edit(data)
    path = tmp_path / "bench.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _plant(data):
    return data["/**/clutch_plant"]["ros__parameters"]


def _drop(name):
    return lambda d: _plant(d).pop(name)


def _put(name, key, value):
    return lambda d: _plant(d)[name].__setitem__(key, value)


def _add(name, element):
    return lambda d: _plant(d).__setitem__(name, element)


def _gears(*gears):
    def edit(d):
        for i, (a, b, r) in enumerate(gears):
            _plant(d)[f"g{i}"] = {"type": "gear", "a": a, "b": b, "ratio": r}
    return edit


@pytest.mark.parametrize("edit, key, reason", [
    (_put("k2", "type", "wet_pak"), "clutch_plant.k2.type", "unknown element type 'wet_pak'"),
    (_put("k1", "b", "output"), "clutch_plant.k1.b", "unknown inertia 'output'"),
    (_add("spin", {"type": "torque", "at": "drum", "input": "load_torque"}), "clutch_plant.spin.at",
     "unknown inertia 'drum'"),
    (_drop("engine"), "clutch_plant", "the drive_motor input 'motor_torque' is bound to no element"),
    (_drop("k2"), "/**.packs", "the clamp force of 'k2' is bound to no element"),
    (_add("spin", {"type": "torque", "at": "brake", "input": "load_torque"}), "clutch_plant.spin.input",
     "no device of this bench produces 'load_torque'"),
    (lambda d: d["/**/torque_speed_sensor"]["ros__parameters"].__setitem__("output_at", "shaft9"),
     "torque_speed_sensor.output_at", "no inertia 'shaft9' in the network"),
    (_add("loop", {"type": "rigid", "a": "input_shaft", "b": "motor"}), "clutch_plant.loop", "rigid loop"),
    (_gears(("input_shaft", "output_shaft", 2.0), ("input_shaft", "output_shaft", 2.0)), "clutch_plant",
     "redundant rigid constraints (a rigid loop) among gear g0, gear g1"),
    (_gears(("motor", "input_shaft", 1.0)), "clutch_plant.g0", "rigidly joined (a rigid loop)"),
    (_put("brake", "J", 0.0), "clutch_plant.brake.J", "must be > 0"),
    (_put("motor", "J", -0.3), "clutch_plant.motor.J", "must be > 0"),
    (_put("input_shaft", "w0", 100.0), "clutch_plant.input_shaft.w0", "inconsistent initial state"),
    (_put("k1", "mu_statik", 0.1), "clutch_plant.k1.mu_statik", "unknown parameter"),
    (_put("engine", "input", "motor_torq"), "clutch_plant.engine.input", "unknown input channel"),
])
def test_bad_network_exits_2_with_one_line_naming_file_key_reason(tmp_path, capsys, edit, key, reason):
    from clutch_twin.cli import main

    path = _edit_hmcvt(tmp_path, edit)
    out = tmp_path / "out"
    code = main(["run", "--config", str(path), "--program", str(CFG / "programs" / "engage.yaml"),
                 "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert f"{path}: {key}: " in err and reason in err, err
    assert not out.exists()


def test_describe_prints_every_element_its_connections_inputs_and_the_sensor_placement(capsys):
    from clutch_twin.cli import main

    assert main(["describe", "--config", str(CFG / "separation_bench.yaml")]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line for line in out.splitlines() if line and not line.startswith(" ")}
    assert "spring" in rows["input_coupling"] and "motor -> input_shaft" in rows["input_coupling"]
    assert "c=20000" in rows["input_coupling"]
    assert "clamp_force <- solenoid_valve k1" in rows["k1"] and "wet_pack" in rows["k1"]
    assert "brake_torque <- powder_brake" in rows["load"] and "ground -> brake" in rows["load"]
    assert "motor_torque <- drive_motor" in rows["drive"]
    assert "rigid group output_shaft+brake" in rows["output_shaft"]
    assert "truth/joint_states: motor, input_shaft, output_shaft, brake, k1" in out
    assert "sensors/torque_speed/input: speed of input_shaft, torque = torque of input_coupling" in out


def test_describe_of_a_bad_network_exits_2(tmp_path, capsys):
    from clutch_twin.cli import main

    path = _edit_hmcvt(tmp_path, _put("k1", "a", "nowhere"))
    assert main(["describe", "--config", str(path)]) == 2
    assert "clutch_plant.k1.a: unknown inertia 'nowhere'" in capsys.readouterr().err


def test_the_readme_network_example_is_a_complete_bench(tmp_path):
    text = (ROOT / "README.md").read_text()
    section = text[text.index("### The bench as a driveline network"):]
    example = section[section.index("```yaml") + len("```yaml"):section.index("```", section.index("```yaml") + 7)]
    path = tmp_path / "example.yaml"
    path.write_text(example)
    cfg = load_bench_config(path)
    dev = BenchDevices(cfg)
    assert dev.truth.names == ["motor", "input_shaft", "output_shaft", "brake", "k1"]
    assert [c.type for c in cfg.network.connections] == ["spring", "rigid", "torque"]
