"""The centrifugal-clutch dynamometer in-process: config, a 3-cycle run and `analyze judder` on it."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag.reader import joint, read_topics
from clutch_twin.bench.centrifugal import is_centrifugal, load_dyno_config
from clutch_twin.cli import main
from clutch_twin.config import ConfigError

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config" / "centrifugal_dyno.yaml"
RPM = math.pi / 30.0


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dyno") / "judder3"
    rc = main(["run", "--config", str(CONFIG), "--program",
               str(REPO / "config" / "programs" / "judder_3.yaml"), "--out", str(out)])
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def report(bag: Path) -> dict:
    import io
    from contextlib import redirect_stdout
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["analyze", "judder", str(bag), "--json"]) == 0
    return json.loads(buf.getvalue())


def test_the_shipped_config_is_a_centrifugal_bench_with_its_lining_selectable() -> None:
    assert is_centrifugal(CONFIG)
    cfg = load_dyno_config(CONFIG, ["clutch_plant.clutch.lining=2"])
    assert cfg.network.friction("clutch").params.lining == 2
    assert set(cfg.accelerometers) == {"vertical", "horizontal"}
    with pytest.raises(ConfigError, match=r"clutch_plant\.clutch.*lining"):
        load_dyno_config(CONFIG, ["clutch_plant.clutch.lining=40"])


def test_a_bad_tachometer_name_is_refused_naming_the_key(tmp_path: Path) -> None:
    text = CONFIG.read_text().replace("drum_at: drum", "drum_at: barrel")
    path = tmp_path / "dyno.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"torque_speed_sensor\.drum_at.*barrel"):
        load_dyno_config(path)


def test_the_run_records_the_dyno_topics_at_their_rates(bag: Path) -> None:
    data = read_topics(bag, ["truth/joint_states", "sensors/acceleration/vertical",
                             "sensors/acceleration/horizontal", "sensors/temperature/drum",
                             "sensors/torque_speed/load", "sensors/tachometers"])
    js = data["truth/joint_states"]
    assert js.names == ["drive", "spider", "drum", "load", "clutch"]
    assert np.median(np.diff(js.t)) == pytest.approx(1e-3)
    acc = data["sensors/acceleration/vertical"]
    assert np.median(np.diff(acc.t)) == pytest.approx(1 / 5120.0, rel=1e-6)
    assert len(acc) == pytest.approx(5120 * js.t[-1], rel=1e-3)
    # drive speed idles at 1650 r/min and reaches the 4020 r/min test speed
    drive = joint(js, "drive", "velocity")
    assert drive[0] == pytest.approx(1650 * RPM, rel=0.01)
    assert drive.max() == pytest.approx(4020 * RPM, rel=0.01)
    ir = data["sensors/temperature/drum"].fields["temperature"]
    assert ir[-1] > ir[0] + 20.0                     # heat carried over the three cycles


def test_the_drum_locks_up_each_cycle_and_then_carries_the_load(bag: Path) -> None:
    js = read_topics(bag, ["truth/joint_states"])["truth/joint_states"]
    slip = joint(js, "clutch", "velocity")
    torque = joint(js, "clutch", "effort")
    t = js.t - js.t[0]
    for k in range(3):
        start = 1.0 + 14.5 * k                        # cycle start (program)
        hold_end = start + 7.5
        sel = (t > hold_end - 0.5) & (t < hold_end)
        assert np.all(np.abs(slip[sel]) < 1e-6)       # locked at the end of the hold
        assert np.mean(torque[sel]) == pytest.approx(2.2, abs=0.15)


def test_analyze_judder_on_the_rig_bag(report: dict) -> None:
    cycles = report["cycles"]
    assert len(cycles) == 3 and report["summary"]["lining"] == 7
    for c in cycles:
        assert c["lock_time"] is not None and 3.0 < c["lock_time"] < 7.5
        assert 7.0 < c["td"] < 9.0                     # sliding torque levels near 8 N m
        assert c["ratio"] > 1.0
        assert c["slope"] < 0.0 and c["unstable"]      # lining 7: steep negative slope
        # pn/p peaks where the sliding velocity crosses Vc, before lock-up
        assert c["pn_max_time"] < c["lock_time"]
        for name in ("vertical", "horizontal"):
            assert 120.0 < c["accel_peak_hz"][name] < 170.0   # drum torsional mode (judder)
    rises = [c["temperature_rise"] for c in cycles]
    assert all(r > 5.0 for r in rises)


def test_linings_comparison_runs_each_lining_once_and_reports_them_together(tmp_path: Path,
                                                                           capsys) -> None:
    one = tmp_path / "judder_1.yaml"
    one.write_text((REPO / "config" / "programs" / "judder_3.yaml").read_text()
                   .replace("repeat: 3", "repeat: 1"))
    runs = tmp_path / "runs"
    args = ["analyze", "judder", "--linings", "7,17", "--runs", str(runs), "--program", str(one),
            "--json"]
    assert main(args) == 0
    rep = json.loads(capsys.readouterr().out)
    by = {r["summary"]["lining"]: r for r in rep}
    assert set(by) == {7, 17}
    # the steep lining judders, the gentle one does not (PHYSICS 2.12 criterion and Ts/Td)
    assert by[7]["cycles"][0]["unstable"] and not by[17]["cycles"][0]["unstable"]
    assert by[7]["summary"]["mean_ratio"] > by[17]["summary"]["mean_ratio"]
    assert by[7]["cycles"][0]["judder_class"] == "judder"
    assert by[17]["cycles"][0]["judder_class"] == "acceptable"
    stamp = (runs / "lining_07" / "metadata.yaml").stat().st_mtime
    assert main(args) == 0                            # existing bags are analysed, not re-run
    assert (runs / "lining_07" / "metadata.yaml").stat().st_mtime == stamp
    assert main(["analyze", "judder", "--linings", "7"]) == 2
    assert "--runs" in capsys.readouterr().err


def test_load_motor_and_accelerometer_sections_take_overrides_and_land_in_the_bag_config() -> None:
    from clutch_twin.bench.centrifugal import dyno_yaml
    import yaml
    cfg = load_dyno_config(CONFIG, ["load_motor.torque_command=3.5",
                                    "accelerometer.vertical.natural_frequency=400"])
    assert cfg.load_motor.torque_command == 3.5
    assert cfg.accelerometers["vertical"].natural_frequency == 400.0
    doc = yaml.safe_load(dyno_yaml(cfg))
    assert doc["/**/load_motor"]["ros__parameters"]["torque_command"] == 3.5
    assert doc["/**/clutch_plant"]["ros__parameters"]["clutch"]["lining"] == 7
    with pytest.raises(ConfigError, match=r"load_motor\.colour: unknown parameter"):
        load_dyno_config(CONFIG, ["load_motor.colour=1"])


def test_the_recording_window_changes_the_chunks_not_the_messages(tmp_path: Path,
                                                                   monkeypatch) -> None:
    # ~1 MiB of messages per window (252 periods with the 5120 Hz accelerometers) instead of
    # 2000 periods: the same messages in the same file order, in more, smaller mcap chunks
    from mcap.reader import make_reader

    import clutch_twin.bench.centrifugal as dyno
    from clutch_twin.programs.schema import load_program
    cfg = load_dyno_config(CONFIG)
    program = load_program(REPO / "config" / "programs" / "judder_3.yaml", [])

    def rows(out: Path) -> tuple[list, int]:
        dyno.run_dyno(cfg, program, out, max_duration=2.5)
        with next(out.glob("*.mcap")).open("rb") as fh:
            reader = make_reader(fh)
            got = [(m.log_time, ch.topic, m.data)
                   for _, ch, m in reader.iter_messages(log_time_order=False)]
            return got, len(reader.get_summary().chunk_indexes)

    small, n_small = rows(tmp_path / "small")
    monkeypatch.setattr(dyno, "WINDOW_BYTES", 1 << 40)       # the cap: 2000 periods
    large, n_large = rows(tmp_path / "large")
    assert len(small) > 30_000 and small == large
    assert n_small > 2 * n_large
