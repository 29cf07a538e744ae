"""Comparing bags: alignment, metrics, tolerances, specs, reports and the compare CLI."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag import messages
from clutch_twin.bag.cli_validation import main
from clutch_twin.bag.compare import (
    CompareError,
    CompareSpec,
    SpecError,
    compare_bags,
    load_spec,
    parse_spec,
)
from clutch_twin.bag.report import write_json, write_report
from clutch_twin.bag.topics import full_name, truth_joint_names
from clutch_twin.bag.writer import BagWriter

W0 = 1000.0 * math.pi / 30.0     # input speed [rad/s]
T_LOAD = 60.0                    # brake load [N·m]


def engagement(t: np.ndarray, *, t_cmd: float = 0.5) -> dict[str, np.ndarray]:
    """An analytic launch of pack k1 (ratio 1): fill, pressure rise, slip to lock-up.

    Valve step at ``t_cmd``; 0.2 s fill; first-order pressure rise (40 ms) to
    1 MPa; friction torque proportional to pressure (400 N·m at 1 MPa) while
    slipping; the output (1.5 kg·m²) accelerates against a 60 N·m load until
    the slip reaches zero, then the pack carries the load torque.
    """
    dt = float(t[1] - t[0])
    p_kiss, p_set = 0.5e5, 1.0e6
    s = t - t_cmd
    p = np.where(s < 0.0, 0.0, np.where(s < 0.2, p_kiss * s / 0.2,
                                         p_kiss + (p_set - p_kiss) * (1.0 - np.exp(-(s - 0.2) / 0.04))))
    torque = 400.0 * np.clip((p - p_kiss) / (p_set - p_kiss), 0.0, None)
    w_out = np.cumsum(np.maximum(torque - T_LOAD, 0.0) / 1.5) * dt
    slip = W0 - w_out
    locked = slip <= 0.0
    slip[locked] = 0.0
    w_out[locked] = W0
    torque[locked] = T_LOAD
    temp = 40.0 + np.cumsum(torque * slip) * dt / 2000.0
    return {"valve": (s >= 0.0).astype(float), "p": p, "torque": torque, "slip": slip,
            "w_in": np.full_like(t, W0), "w_out": w_out, "temp": temp}


def write_bag(path: Path, t: np.ndarray, ch: dict[str, np.ndarray], *, stamp0_ns: int = 0,
              truth: bool = True, sensors: bool = True, valve: bool = True,
              temperature: bool = True) -> Path:
    """Write the §3 topics of one pack k1 from channel arrays sampled at ``t``."""
    stamps = (stamp0_ns + np.rint(t * 1e9).astype(np.int64)).tolist()
    names = truth_joint_names(["k1"])
    js = messages.JointStateEncoder(names).encode
    js_in = messages.JointStateEncoder(["input_shaft"]).encode
    js_out = messages.JointStateEncoder(["output_shaft"]).encode
    c = {k: v.tolist() for k, v in ch.items()}
    with BagWriter(path) as bag:
        h = {}
        if truth:
            h["js"] = bag.add_topic(full_name("truth/joint_states"), "sensor_msgs/msg/JointState")
            h["p"] = bag.add_topic(full_name("truth/pressure/k1"), "sensor_msgs/msg/FluidPressure")
            if temperature:
                h["temp"] = bag.add_topic(full_name("truth/temperature/k1"), "sensor_msgs/msg/Temperature")
        if sensors:
            h["in"] = bag.add_topic(full_name("sensors/torque_speed/input"), "sensor_msgs/msg/JointState")
            h["out"] = bag.add_topic(full_name("sensors/torque_speed/output"), "sensor_msgs/msg/JointState")
            h["sp"] = bag.add_topic(full_name("sensors/pressure/k1"), "sensor_msgs/msg/FluidPressure")
        if valve:
            h["valve"] = bag.add_topic(full_name("valve/k1/command"), "std_msgs/msg/Float64")
        last = None
        for i, s in enumerate(stamps):
            if valve and c["valve"][i] != last:
                bag.write(h["valve"], s, messages.encode_float64(c["valve"][i]))
                last = c["valve"][i]
            tq, sl, wi, wo = c["torque"][i], c["slip"][i], c["w_in"][i], c["w_out"][i]
            if truth:
                bag.write(h["js"], s, js(s, [], [wi, wi, wo, wo, sl], [tq, tq, tq, -T_LOAD, tq]))
                bag.write(h["p"], s, messages.encode_fluid_pressure(s, c["p"][i]))
                if temperature and i % 10 == 0:
                    bag.write(h["temp"], s, messages.encode_temperature(s, c["temp"][i]))
            if sensors:
                bag.write(h["in"], s, js_in(s, [], [wi], [tq]))
                bag.write(h["out"], s, js_out(s, [], [wo], [T_LOAD]))
                bag.write(h["sp"], s, messages.encode_fluid_pressure(s, c["p"][i]))
    return path


T = np.arange(0.0, 3.0, 0.001)


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Reference, an identical copy, and a candidate 37 ms late with 2 % gain and noise."""
    d = tmp_path_factory.mktemp("bags")
    ref = engagement(T)
    late = engagement(T - 0.037)
    rng = np.random.default_rng(7)
    cand = dict(late)
    cand["torque"] = 1.02 * late["torque"] + rng.normal(0.0, 1.0, T.size)
    cand["p"] = 1.02 * late["p"] + rng.normal(0.0, 2e3, T.size)
    cand["w_out"] = 1.02 * late["w_out"] + rng.normal(0.0, 0.05, T.size)
    cand["w_in"] = 1.02 * late["w_in"] + rng.normal(0.0, 0.05, T.size)
    gain_only = {k: (1.02 * v if k in ("torque", "p") else v) for k, v in ref.items()}
    return {
        "ref": write_bag(d / "ref", T, ref),
        "copy": write_bag(d / "copy", T, ref),
        "shifted": write_bag(d / "shifted", T, cand),
        "late": write_bag(d / "late", T, late),
        "gain": write_bag(d / "gain", T, gain_only),
        "wall": write_bag(d / "wall", T, ref, stamp0_ns=1_734_000_000_123_456_789),
        "sensors_only": write_bag(d / "sensors_only", T, ref, truth=False),
        "no_temp": write_bag(d / "no_temp", T, ref, temperature=False),
    }


def run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


# --------------------------------------------------------------------------- alignment

def test_xcorr_recovers_37_ms_and_reports_2_percent_gain(bags: dict[str, Path], tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    out_json = tmp_path / "m.json"
    code, out, _ = run_cli(["compare", str(bags["ref"]), str(bags["shifted"]), "--align", "xcorr",
                            "--json", str(out_json)], capsys)
    data = json.loads(out_json.read_text())
    assert data["alignment"]["method"] == "xcorr"
    assert data["alignment"]["signal"] == "torque_k1"
    assert data["alignment"]["offset_s"] == pytest.approx(-0.037, abs=1e-3)
    assert "offset -0.037" in out
    torque = next(s for s in data["signals"] if s["name"] == "torque_k1")
    assert torque["metrics"]["gain"] == pytest.approx(1.02, abs=0.005)
    pressure = next(s for s in data["signals"] if s["name"] == "pressure_k1")
    assert pressure["metrics"]["gain"] == pytest.approx(1.02, abs=0.005)
    assert code == 1          # a 2 % gain error is outside the default tolerance
    assert "FAIL" in out


def test_without_alignment_the_delay_shows_in_lockup_time(bags: dict[str, Path]) -> None:
    res = compare_bags(bags["ref"], bags["late"], None)
    assert res.offset == 0.0
    lock = next(m for m in res.packs[0].metrics if m.name == "lockup_time")
    assert lock.diff == pytest.approx(0.037, abs=1e-3)
    assert not lock.passed
    aligned = compare_bags(bags["ref"], bags["late"], None, align="xcorr")
    lock = next(m for m in aligned.packs[0].metrics if m.name == "lockup_time")
    assert abs(lock.diff) < 1e-3 and lock.passed
    assert aligned.passed


def test_event_alignment_on_valve_rising_edge(bags: dict[str, Path]) -> None:
    res = compare_bags(bags["ref"], bags["late"], None, align="event")
    assert res.align_signal == "valve/k1/command.data"
    assert res.offset == pytest.approx(-0.037, abs=1e-6)
    assert res.passed


def test_event_alignment_on_lockup_from_spec(bags: dict[str, Path]) -> None:
    spec = parse_spec({
        "signals": [{"name": "slip", "topic": "truth/joint_states", "field": "velocity", "joint": "k1",
                     "tolerance": {"nrmse": 0.01}}],
        "alignment": {"method": "event", "event": {"signal": "slip", "kind": "lockup", "threshold": 1.0}},
    })
    res = compare_bags(bags["ref"], bags["late"], spec)
    assert res.offset == pytest.approx(-0.037, abs=1e-3)
    assert res.passed


def test_xcorr_on_named_signal(bags: dict[str, Path]) -> None:
    res = compare_bags(bags["ref"], bags["shifted"], None, align="xcorr", align_signal="pressure_k1")
    assert res.align_signal == "pressure_k1"
    assert res.offset == pytest.approx(-0.037, abs=1e-3)


def test_unknown_align_signal_is_a_spec_error(bags: dict[str, Path]) -> None:
    with pytest.raises(SpecError, match="alignment.signal.*'nope'"):
        compare_bags(bags["ref"], bags["copy"], None, align="xcorr", align_signal="nope")


# --------------------------------------------------------------------------- identity, time base

def test_bag_against_itself_has_zero_errors_and_exits_0(bags: dict[str, Path], tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    out_json = tmp_path / "self.json"
    code, out, err = run_cli(["compare", str(bags["ref"]), str(bags["ref"]), "--json", str(out_json)],
                             capsys)
    assert code == 0, err
    data = json.loads(out_json.read_text())
    names = [s["name"] for s in data["signals"]]
    assert names == ["torque_k1", "speed_input", "speed_output", "pressure_k1", "temperature_k1"]
    for s in data["signals"]:
        assert s["metrics"]["rmse"] == 0.0 and s["metrics"]["max_abs"] == 0.0, s["name"]
        assert s["passed"]
    metrics = {m["name"]: m for m in data["clutch"][0]["metrics"]}
    assert metrics["lockup_time"]["difference"] == 0.0
    assert metrics["friction_work"]["reference"] > 1e3
    assert "result: PASS" in out


def test_default_signals_use_truth_joints_and_truth_topics(bags: dict[str, Path]) -> None:
    res = compare_bags(bags["ref"], bags["copy"], None)
    by = {s.spec.name: s.spec for s in res.signals}
    assert (by["speed_input"].topic, by["speed_input"].joint) == ("truth/joint_states", "input_shaft")
    assert by["pressure_k1"].topic == "truth/pressure/k1"
    assert by["temperature_k1"].unit == "°C"


def test_default_signals_fall_back_to_sensors(bags: dict[str, Path]) -> None:
    res = compare_bags(bags["ref"], bags["sensors_only"], None)
    by = {s.spec.name: s.spec for s in res.signals}
    assert set(by) == {"speed_input", "speed_output", "pressure_k1"}
    assert by["speed_input"].topic == "sensors/torque_speed/input"
    assert by["pressure_k1"].topic == "sensors/pressure/k1"
    assert res.packs == []
    assert any("torque_k1: skipped" in n for n in res.notes)
    assert any("clutch metrics: skipped" in n and "sensors_only" in n for n in res.notes)
    assert res.passed


def test_wall_time_bag_is_compared_relative_to_first_stamp(bags: dict[str, Path]) -> None:
    res = compare_bags(bags["ref"], bags["wall"], None)
    assert res.time_base == "relative"
    assert any("time bases do not overlap" in n for n in res.notes)
    # float64 seconds near 1.7e9 s resolve 0.24 µs: only that rounding remains
    assert all(s.metrics.nrmse < 1e-5 for s in res.signals)
    assert res.passed


def test_absolute_time_base_forced_fails_for_wall_time_bag(bags: dict[str, Path]) -> None:
    spec = parse_spec({"time_base": "absolute"})
    with pytest.raises(CompareError, match="do not overlap"):
        compare_bags(bags["ref"], bags["wall"], spec)


# --------------------------------------------------------------------------- tolerances, specs

def test_gain_error_fails_default_but_passes_spec_tolerance(bags: dict[str, Path], tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    code, _, _ = run_cli(["compare", str(bags["ref"]), str(bags["gain"])], capsys)
    assert code == 1
    spec = tmp_path / "loose.yaml"
    spec.write_text(
        "signals:\n"
        "  - {name: torque, topic: truth/joint_states, field: effort, joint: k1,\n"
        "     tolerance: {nrmse: 0.05, peak: 0.03, gain: 0.025}}\n"
        "  - {name: pressure, topic: /bench/truth/pressure/k1, tolerance: {abs_tol: 0.01, rel_tol: 0.03}}\n"
        "clutch:\n"
        "  packs: [k1]\n"
        "  tolerance: {peak_power: 0.03, friction_work: 0.05}\n")
    code, out, err = run_cli(["compare", str(bags["ref"]), str(bags["gain"]), "--signals", str(spec)],
                             capsys)
    assert code == 0, out + err
    assert "pass" in out
    tight = tmp_path / "tight.yaml"
    tight.write_text("signals:\n  - {name: torque, topic: truth/joint_states, field: effort, joint: k1,\n"
                     "     tolerance: {gain: 0.01}}\nclutch: false\n")
    code, out, _ = run_cli(["compare", str(bags["ref"]), str(bags["gain"]), "--signals", str(tight)],
                           capsys)
    assert code == 1
    assert "FAIL (gain)" in out


def test_missing_temperature_makes_clutch_max_temperature_none(bags: dict[str, Path]) -> None:
    res = compare_bags(bags["ref"], bags["no_temp"], None)
    assert "temperature_k1" not in {s.spec.name for s in res.signals}
    tmax = next(m for m in res.packs[0].metrics if m.name == "max_temperature")
    assert tmax.ref is None and tmax.cand is None and tmax.passed


def test_missing_signal_in_candidate_exits_2_naming_bag_and_topic(
        bags: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "s.yaml"
    spec.write_text("signals:\n  - {name: temp, topic: truth/temperature/k1}\n")
    code, out, err = run_cli(["compare", str(bags["ref"]), str(bags["no_temp"]), "--signals", str(spec)],
                             capsys)
    assert code == 2
    assert str(bags["no_temp"]) in err and "/bench/truth/temperature/k1" in err and "'temp'" in err
    assert len(err.strip().splitlines()) == 1 and out == ""


def test_optional_missing_signal_is_skipped(bags: dict[str, Path]) -> None:
    spec = parse_spec({"signals": [
        {"name": "temp", "topic": "truth/temperature/k1", "optional": True},
        {"name": "p", "topic": "truth/pressure/k1"}]})
    res = compare_bags(bags["ref"], bags["no_temp"], spec)
    assert [s.spec.name for s in res.signals] == ["p"]
    assert any("temp: skipped (optional)" in n for n in res.notes)


def test_required_clutch_pack_missing_is_an_error(bags: dict[str, Path]) -> None:
    spec = parse_spec({"signals": [{"name": "p", "topic": "sensors/pressure/k1"}],
                       "clutch": {"packs": ["k1"]}})
    with pytest.raises(CompareError, match="sensors_only.*pack 'k1'"):
        compare_bags(bags["ref"], bags["sensors_only"], spec)


def test_topics_filter_restricts_signals(bags: dict[str, Path]) -> None:
    res = compare_bags(bags["ref"], bags["copy"], None, topics=["truth/pressure/k1"])
    assert [s.spec.name for s in res.signals] == ["pressure_k1"]


@pytest.mark.parametrize(("text", "key"), [
    ("signals: {name: a}\n", "signals"),
    ("signalz: []\n", "signalz"),
    ("signals:\n  - {topic: truth/pressure/k1}\n", r"signals\[0\].name"),
    ("signals:\n  - {name: a, topic: truth/presure/k1}\n", r"signals\[0\].topic"),
    ("signals:\n  - {name: a, topic: truth/pressure/k1, field: pressure}\n", r"signals\[0\].field"),
    ("signals:\n  - {name: a, topic: truth/joint_states, field: effort}\n", r"signals\[0\].joint"),
    ("signals:\n  - {name: a, topic: truth/joint_states, joint: k1}\n", r"signals\[0\].field"),
    ("signals:\n  - {name: a, topic: truth/pressure/k1, joint: k1}\n", r"signals\[0\].joint"),
    ("signals:\n  - {name: a, topic: truth/pressure/k1, tolerance: {nrmse: -1}}\n",
     r"signals\[0\].tolerance.nrmse"),
    ("signals:\n  - {name: a, topic: truth/pressure/k1, tolerance: {rmsee: 1}}\n",
     r"signals\[0\].tolerance.rmsee"),
    ("signals:\n  - {name: a, topic: truth/pressure/k1}\n  - {name: a, topic: truth/pressure/k1}\n",
     r"signals\[1\].name"),
    ("signals:\n  - {name: a, topic: truth/pressure/k1}\nalignment: {method: xcorr, signal: b}\n",
     "alignment.signal"),
    ("alignment: {method: wiggle}\n", "alignment.method"),
    ("alignment: {method: event}\n", "alignment.event"),
    ("alignment: {method: event, event: {topic: valve/k1/command, kind: up, threshold: 0.5}}\n",
     "alignment.event.kind"),
    ("alignment: {method: xcorr, max_lag: 0}\n", "alignment.max_lag"),
    ("clutch: {lock_threshold: fast}\n", "clutch.lock_threshold"),
    ("clutch: {tolerance: {lockup: 0.1}}\n", "clutch.tolerance.lockup"),
    ("time_base: wall\n", "time_base"),
    ("signals: [\n", "line 2"),
])
def test_bad_spec_files_exit_2_naming_file_and_key(
        bags: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
        text: str, key: str) -> None:
    spec = tmp_path / "bad.yaml"
    spec.write_text(text)
    with pytest.raises(SpecError, match=key):
        load_spec(spec)
    code, out, err = run_cli(["compare", str(bags["ref"]), str(bags["copy"]), "--signals", str(spec)],
                             capsys)
    assert code == 2
    assert str(spec) in err
    assert len(err.strip().splitlines()) == 1 and out == ""


def test_shipped_default_spec_loads_and_runs(bags: dict[str, Path]) -> None:
    path = Path(__file__).resolve().parents[1] / "config" / "compare" / "default_spec.yaml"
    spec = load_spec(path)
    assert spec.signals is not None and spec.clutch is not None
    res = compare_bags(bags["ref"], bags["copy"], spec)
    assert res.passed


@pytest.mark.parametrize("which", ["reference", "candidate"])
def test_missing_bag_exits_2(bags: dict[str, Path], tmp_path: Path,
                             capsys: pytest.CaptureFixture[str], which: str) -> None:
    missing = tmp_path / "nope"
    args = [str(missing), str(bags["ref"])] if which == "reference" else [str(bags["ref"]), str(missing)]
    code, _, err = run_cli(["compare", *args], capsys)
    assert code == 2
    assert f"{missing}: bag not found" in err


def test_unreadable_bag_exits_2(bags: dict[str, Path], tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("not: a bag\n")
    code, _, err = run_cli(["compare", str(bags["ref"]), str(broken)], capsys)
    assert code == 2
    assert str(broken) in err


def test_no_common_signal_is_an_error(bags: dict[str, Path], tmp_path: Path) -> None:
    other = tmp_path / "only_valve"
    write_bag(other, T, engagement(T), truth=False, sensors=False)
    with pytest.raises(CompareError, match="no signal to compare"):
        compare_bags(bags["ref"], other, CompareSpec())


# --------------------------------------------------------------------------- report, JSON

def test_report_writes_png_per_signal_and_index(bags: dict[str, Path], tmp_path: Path) -> None:
    res = compare_bags(bags["ref"], bags["gain"], None)
    index = write_report(res, tmp_path / "rep")
    text = index.read_text()
    for s in res.signals:
        png = tmp_path / "rep" / f"{s.spec.name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({s.spec.name}.png)" in text
    assert "| torque_k1 | N·m |" in text
    assert "FAIL" in text and "## Clutch metrics" in text
    write_json(res, tmp_path / "r.json")
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["passed"] is False
    assert set(data["signals"][0]["metrics"]) >= {"rmse", "nrmse", "max_abs", "wrms", "gain",
                                                  "peak_ref", "peak_cand", "peak_time_error"}
