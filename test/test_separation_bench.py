"""The separation bench end to end: stacked pack in the network, truth topics, analyze, bad input."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag.reader import read_topics
from clutch_twin.cli import main

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "config" / "separation_bench.yaml"
PROGRAM = ROOT / "config" / "programs" / "separation.yaml"

SHORT_PROGRAM = """\
name: separation_short
limits:
  max_plate_temperature: 350.0
steps:
  - name: hold output, spin up
    set: {brake_current: 2.0, motor_speed: 75.40, valve: {k1: 0.0}}
    wait: {time: 0.6}
  - name: press
    set: {valve: {k1: 1.0}}
    wait: {time: 0.5}
  - name: separate
    set: {valve: {k1: 0.0}}
    wait: {time: 0.9}
"""


@pytest.fixture(scope="module")
def bench_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("sep")
    program = tmp / "separation_short.yaml"
    program.write_text(SHORT_PROGRAM)
    out = tmp / "bag"
    assert main(["run", "--config", str(BENCH), "--program", str(program), "--out", str(out)]) == 0
    return out


def test_bag_holds_the_plate_and_field_truth_topics(bench_bag: Path):
    data = read_topics(bench_bag)
    plates = data["/bench/truth/plates/k1"]
    names = list(plates.names)
    assert names[:3] == ["piston", "steel_1", "friction_1"]
    assert sum(n.startswith("gap_") for n in names) == 12
    assert sum(n.startswith("contact_") for n in names) == 12
    assert len(plates.t) == pytest.approx(2000, abs=2)          # 1 kHz over 2 s
    field = data["/bench/truth/temperature_field/k1"]
    assert len(field.t) == pytest.approx(20, abs=1)             # 10 Hz
    assert int(field.fields["height"][0]) == 24 and int(field.fields["width"][0]) == 6


def test_open_pack_torque_is_the_film_drag_of_the_recorded_gaps(bench_bag: Path):
    data = read_topics(bench_bag)
    plates, js = data["/bench/truth/plates/k1"], data["/bench/truth/joint_states"]
    names = list(plates.names)
    gaps = plates.fields["position"][-1, [i for i, n in enumerate(names) if n.startswith("gap_")]]
    j = list(js.names).index("k1")
    slip, torque = js.fields["velocity"][-1, j], js.fields["effort"][-1, j]
    ro, ri, eta = 0.06545, 0.0505, 0.07
    drag = np.sum(math.pi * eta * abs(slip) * (ro ** 4 - ri ** 4) / (2.0 * gaps))
    assert np.all(gaps > 0.4e-3)
    assert abs(torque) == pytest.approx(drag, rel=0.02)


def test_analyze_separation_on_an_in_process_bag(bench_bag: Path, tmp_path: Path, capsys):
    plots = tmp_path / "plots"
    assert main(["analyze", "separation", str(bench_bag), "--json", "--plot", str(plots)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert 0.0 < res["separation_time"] < 0.6
    assert res["max_separation_speed_mm_s"] > 1.0
    assert res["torque_peak"] > 100.0
    assert res["mean_contact_stress"] > 1.0e5
    assert res["temperature_rise"] > 0.5 and res["temperature_spread"] > 0.0
    for png in ("separation_torque.png", "separation_h0.png", "separation_temperature_field.png"):
        assert (plots / png).stat().st_size > 1000
    # a frequency that does not exist is null in the JSON, and the report says so
    assert (res["oscillation_frequency"] is None) == (res["oscillation"] == "no oscillation detected")


def test_analyze_separation_text_report_names_a_missing_oscillation(bench_bag: Path, capsys):
    assert main(["analyze", "separation", str(bench_bag), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert main(["analyze", "separation", str(bench_bag)]) == 0
    lines = {ln.split()[0]: ln for ln in capsys.readouterr().out.splitlines() if ln.strip()}
    freq = lines["oscillation_frequency"]
    if res["oscillation_frequency"] is None:
        assert "no oscillation detected" in freq and "nan" not in freq
    else:
        assert float(freq.split()[1]) == pytest.approx(res["oscillation_frequency"], rel=1e-5)


def test_analyze_separation_without_plate_topics_exits_2(tmp_path: Path, capsys):
    from clutch_twin.bag.writer import BagWriter
    from clutch_twin.bag import messages as M
    out = tmp_path / "plain"
    with BagWriter(out) as bag:
        h = bag.add_topic("/bench/estop", M.BOOL_TYPE)
        bag.write(h, 0, M.encode_bool(False))
    assert main(["analyze", "separation", str(out)]) == 2
    assert "truth/plates/k1" in capsys.readouterr().err


@pytest.mark.parametrize("override, key", [
    ("clutch_plant.k1.r_inner=0.07", "clutch_plant.k1.r_outer"),
    ("clutch_plant.k1.stack.nominal_gap=0", "clutch_plant.k1.stack.nominal_gap"),
    ("clutch_plant.k1.stack.viscosity=-0.01", "clutch_plant.k1.stack.viscosity"),
    ("clutch_plant.k1.stack.steel_plates=6", "clutch_plant.k1.stack.steel_plates"),
    ("clutch_plant.k1.friction_surfaces=10", "clutch_plant.k1.stack.friction_plates"),
    ("clutch_plant.k1.drag_coefficient=0.05", "clutch_plant.k1.drag_coefficient"),
])
def test_non_physical_separation_bench_exits_2_naming_the_key(override, key, tmp_path, capsys):
    out = tmp_path / "bag"
    rc = main(["run", "--config", str(BENCH), "--program", str(PROGRAM), "--out", str(out),
               "--set", override])
    assert rc == 2
    err = capsys.readouterr().err
    assert f"{key}:" in err and "separation_bench.yaml" in err
    assert not out.exists()


def _coupling_frequency() -> float:
    """Damped natural frequency [Hz] of the flexible coupling between the motor and the
    input shaft, from the params file (the pack open: the input shaft's side is free)."""
    from clutch_twin.bench.config_model import load_bench_config
    net = load_bench_config(BENCH, []).network
    spring = next(c for c in net.connections if c.name == "input_coupling").params
    jm, ji = net.inertia("motor").J, net.inertia("input_shaft").J
    c, d = float(spring["c"]), float(spring["d"])
    jeq = jm * ji / (jm + ji)
    zeta = d / (2.0 * math.sqrt(c * jeq))
    return math.sqrt(c / jeq) * math.sqrt(1.0 - zeta ** 2) / (2.0 * math.pi)


@pytest.fixture(scope="module")
def shaft_figures(tmp_path_factory: pytest.TempPathFactory) -> dict[float, dict]:
    """``analyze separation --json`` of the short program at 180 and 720 r/min."""
    tmp = tmp_path_factory.mktemp("sep_dw")
    out = {}
    for rpm, w in ((180, 18.85), (720, 75.40)):
        program = tmp / f"sep_{rpm}.yaml"
        program.write_text(SHORT_PROGRAM.replace("motor_speed: 75.40", f"motor_speed: {w}"))
        bag = tmp / f"bag_{rpm}"
        assert main(["run", "--config", str(BENCH), "--program", str(program),
                     "--out", str(bag)]) == 0
        out[rpm] = bag
    return out


def test_measured_separation_torque_rings_at_the_coupling_mode_growing_with_speed_difference(
        shaft_figures, capsys):
    """The torque meter's shaft torque falls with the pack's and rings at the flexible
    coupling's torsional frequency (independent of the speed difference), with an amplitude
    that grows with it; the pack torque itself only rebounds once (README)."""
    res = {}
    for rpm, bag in shaft_figures.items():
        capsys.readouterr()
        assert main(["analyze", "separation", str(bag), "--json"]) == 0
        res[rpm] = json.loads(capsys.readouterr().out)
    f_c = _coupling_frequency()
    assert 100.0 < f_c < 115.0
    for r in res.values():
        assert r["shaft_oscillation"] == "detected" and r["shaft_oscillation_maxima"] >= 3
        assert r["shaft_oscillation_frequency"] == pytest.approx(f_c, rel=0.05)
        assert r["oscillation"] == "no oscillation detected"
    assert res[720]["shaft_oscillation_frequency"] == pytest.approx(
        res[180]["shaft_oscillation_frequency"], rel=0.03)
    assert res[720]["shaft_oscillation_amplitude"] > 1.1 * res[180]["shaft_oscillation_amplitude"]


def test_analyze_separation_names_a_missing_shaft_joint(bench_bag: Path, capsys):
    assert main(["analyze", "separation", str(bench_bag), "--shaft", "no_such_shaft"]) == 2
    err = capsys.readouterr().err
    assert "--shaft" in err and "no_such_shaft" in err and "input_shaft" in err


def test_analyze_separation_plots_the_shaft_torque_after_the_fall(bench_bag: Path, tmp_path):
    assert main(["analyze", "separation", str(bench_bag), "--plot", str(tmp_path / "p")]) == 0
    assert (tmp_path / "p" / "separation_shaft_torque.png").stat().st_size > 10_000
