"""The dry-clutch rig (config/dry_clutch_rig.yaml): calibration pinned, in-process run and bag,
stability analysis of the recorded engagement."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from clutch_twin.bag.reader import joint, read_topics
from clutch_twin.bench.dry_rig import TARGETS, engagement_figures, load_rig
from clutch_twin.bench.runner import run_program
from clutch_twin.cli import main
from clutch_twin.config import ConfigError
from clutch_twin.physics.clamp_load import ClampLoadCurve
from clutch_twin.programs import load_program

ROOT = Path(__file__).resolve().parents[1]
RIG = str(ROOT / "config" / "dry_clutch_rig.yaml")
FAST = ROOT / "config" / "programs" / "dry_fast.yaml"
SLOW = ROOT / "config" / "programs" / "dry_slow.yaml"


@pytest.fixture(scope="module")
def cfg():
    return load_rig(RIG)


def test_calibration_reproduces_the_fast_2000_rpm_launch(cfg) -> None:
    """The only calibration targets: lock-up 1.1 s after the kiss point, 3.9 kN and 359 N·m at
    lock-up, lock-up speed 1053 r/min (the study's fast closure from 2000 r/min)."""
    f = engagement_figures(cfg, load_program(FAST, cfg.packs))
    assert f.status == "done"
    assert f.lock_up_time == pytest.approx(TARGETS["lock_up_time"], abs=0.005)
    assert f.clamp_load == pytest.approx(TARGETS["clamp_load"], rel=0.01)
    assert f.friction_torque == pytest.approx(TARGETS["friction_torque"], rel=0.01)
    assert f.lock_up_speed == pytest.approx(TARGETS["lock_up_speed"], rel=0.005)


def test_the_run_starts_at_the_kiss_point(cfg) -> None:
    curve = ClampLoadCurve(cfg.clamp["c1"])
    assert cfg.actuators["c1"].initial_command * curve.w_max == pytest.approx(70.0, rel=1e-3)


@pytest.mark.parametrize("program, rpm", [(FAST, 1600.0), (SLOW, 2000.0), (SLOW, 1600.0)])
def test_the_other_manoeuvres_lock_up_during_the_closure(program: Path, rpm: float) -> None:
    cfg = load_rig(RIG, speed_rpm=rpm)
    f = engagement_figures(cfg, load_program(program, cfg.packs))
    closure = 1.2 if program == FAST else 1.8
    assert f.status == "done" and 0.3 < f.lock_up_time < closure
    assert 0.3 * rpm < f.lock_up_speed < rpm


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory, cfg) -> Path:
    out = tmp_path_factory.mktemp("rig") / "fast"
    res = run_program(cfg, load_program(FAST, cfg.packs), out)
    assert res.status == "done"
    assert res.packs["c1"].lock_up_time == pytest.approx(1.1, abs=0.005)
    return out


def test_bag_has_the_dry_rig_topics(bag: Path) -> None:
    data = read_topics(bag)
    names = set(data)
    assert {"/bench/actuator/c1/command", "/bench/sensors/clamp_load/c1", "/bench/truth/joint_states",
            "/bench/sensors/torque_speed/input", "/bench/motor/speed_command"} <= names
    assert not any("/valve/" in n or "/pressure/" in n or "/temperature/" in n for n in names)
    js = data["/bench/truth/joint_states"]
    assert js.names == ["flywheel", "disc", "shaft", "c1"]
    clamp = data["/bench/sensors/clamp_load/c1"]
    assert len(clamp) == pytest.approx(2000, abs=2)                 # 1 kHz for 2 s
    w = clamp.fields["wrench.force.z"]
    assert w[0] == pytest.approx(70.0, abs=10.0) and w[-1] == pytest.approx(3966.0, rel=0.01)
    slip = joint(js, "c1", "velocity")
    assert slip[0] > 200.0 and abs(slip[-1]) < 1e-9              # flywheel - disc: locked at the end
    cmd = data["/bench/actuator/c1/command"].fields["data"]
    assert cmd.min() >= 0.0 and cmd.max() == pytest.approx(1.0)


def test_analyze_stability_on_the_rig_bag(bag: Path, tmp_path: Path, capsys) -> None:
    assert main(["analyze", "stability", str(bag), "--json", "--plot", str(tmp_path), "--config", RIG]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["clutch"] == "c1"
    assert out["t_lock_s"] - out["t_kiss_s"] == pytest.approx(1.1, abs=0.01)
    assert out["steps_per_second"] >= 1000.0
    assert out["unstable"] is True and out["t_stable_again_s"] == pytest.approx(out["t_lock_s"], abs=2e-3)
    assert (tmp_path / "eigen_real.png").exists() and (tmp_path / "cwt_radial.png").exists()


@pytest.mark.parametrize("old, new, key", [
    ("/**/drive_motor:", "/**/solenoid_valve:\n  ros__parameters:\n    c1: {line_pressure: 1.0e+6}\n\n"
     "/**/drive_motor:", "solenoid_valve.c1"),
    ("command_map: load", "command_map: force", "clutch_actuator.c1.command_map"),
    ("cone_height: 3.6e-3", "cone_height: 0.01", "clutch_actuator.c1.clamp_load.cone_height"),
    ("type: road_load", "type: road_lod", "clutch_plant.road.type"),
])
def test_bad_rig_sections_name_the_key(tmp_path: Path, old: str, new: str, key: str) -> None:
    text = Path(RIG).read_text()
    assert old in text
    f = tmp_path / "rig.yaml"
    f.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_rig(str(f))


def test_analyze_stability_refuses_a_clutch_that_is_not_a_dry_disc(bag: Path, capsys) -> None:
    hmcvt = str(ROOT / "config" / "hmcvt.yaml")
    assert main(["analyze", "stability", str(bag), "--config", hmcvt]) == 2
    assert "clutch_plant.c1: not a dry_disc element" in capsys.readouterr().err
