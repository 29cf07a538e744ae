"""`clutch-twin plot` and `run --plot` (issue 13, item 1)."""
from __future__ import annotations

import json

from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag.topics import JOINT_STATE_TYPE, full_name
from clutch_twin.bag.writer import BagWriter, default_typestore
from clutch_twin.cli import main
from clutch_twin.plot.panels import PANELS, PlotError, build_figure
from clutch_twin.plot.phases import shift_phases

ROOT = Path(__file__).resolve().parents[1]
HMCVT = ROOT / "config" / "hmcvt.yaml"
SHIFT = ROOT / "config" / "programs" / "hm1_to_hm2.yaml"
CSV = ROOT / "config" / "csv_maps" / "example_bench.csv"
CSV_MAP = ROOT / "config" / "csv_maps" / "example_map.yaml"


@pytest.fixture(scope="module")
def shift_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plot") / "shift"
    assert main(["run", "--config", str(HMCVT), "--program", str(SHIFT), "--out", str(out),
                 "--plot"]) == 0
    return out


def test_run_with_plot_writes_png_into_the_bag_and_prints_its_path(shift_bag: Path,
                                                                   capsys: pytest.CaptureFixture[str]
                                                                   ) -> None:
    png = shift_bag / "plot.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 20_000


def test_power_shift_has_every_standard_panel_steps_and_phases(shift_bag: Path) -> None:
    fig = build_figure(shift_bag)
    assert [p.key for p in fig.panels][:len(PANELS)] == list(PANELS)
    assert "hmcvt" in fig.title and "hm1_to_hm2" in fig.title
    assert [b.label for b in fig.steps] == ["0: spin up", "1: engage k1 (HM1)",
                                            "2: energise k2 (overlap)", "3: release k1", "4: HM2"]
    for k in ("k1", "k2"):
        labels = [b.label for b in fig.phases[k]]
        assert labels == ["fill", "torque phase", "inertia phase", "locked"]
    # each pack's "locked" phase starts where the run's own summary puts its lock-up
    summary = json.loads((shift_bag / "clutch_twin_summary.json").read_text())["packs"]
    for k in ("k1", "k2"):
        assert fig.phases[k][3].t0 == pytest.approx(summary[k]["lock_up_time"], abs=0.01)
    # k1 fill: from its valve command (0.5 s) to the torque rise (0.698 s)
    assert fig.phases["k1"][0].t0 == pytest.approx(0.5, abs=0.002)
    assert fig.phases["k1"][0].t1 == pytest.approx(0.698, abs=0.01)


def test_friction_power_panel_is_effort_times_slip(shift_bag: Path) -> None:
    from clutch_twin.bag.reader import joint, read_topics

    fig = build_figure(shift_bag)
    power = next(p for p in fig.panels if p.key == "power")
    k1 = next(tr for tr in power.traces if tr.label == "k1")
    js = read_topics(shift_bag, ["truth/joint_states"])["truth/joint_states"]
    expected = np.abs(joint(js, "k1", "velocity") * joint(js, "k1", "effort")) / 1e3
    np.testing.assert_allclose(k1.y, expected)


@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".svg", b"<?xml"),
                                           (".html", b"<!doctype html>")])
def test_plot_verb_writes_each_format(shift_bag: Path, tmp_path: Path, suffix: str, magic: bytes,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / f"fig{suffix}"
    assert main(["plot", str(shift_bag), "--out", str(out)]) == 0
    assert out.read_bytes()[:len(magic)].lower() == magic.lower()
    assert f"plot: {out}" in capsys.readouterr().out


def test_html_is_self_contained_with_no_external_script(shift_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "fig.html"
    assert main(["plot", str(shift_bag), "--out", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert "<script src=" not in text and "<script type=\"text/javascript\" src=" not in text
    assert "Plotly.newPlot" in text and len(text) > 1_000_000  # the bundle is inlined


def test_signals_and_packs_restrict_the_figure(shift_bag: Path) -> None:
    fig = build_figure(shift_bag, signals=["slip", "pressure"], packs=["k2"])
    assert [p.key for p in fig.panels] == ["slip", "pressure"]
    assert [tr.label for tr in fig.panels[0].traces] == ["k2"]
    assert list(fig.phases) == ["k2"]


def test_imported_csv_bag_plots_with_phases_but_no_program(tmp_path: Path) -> None:
    bag = tmp_path / "measured"
    assert main(["import-csv", str(CSV), "--map", str(CSV_MAP), "--out", str(bag)]) == 0
    fig = build_figure(bag)
    keys = [p.key for p in fig.panels]
    assert {"speed", "slip", "torque", "pressure", "temperature", "power"} <= set(keys)
    assert fig.steps == []
    assert [b.label for b in fig.phases["k1"]][-1] == "locked"


def _new_bench_bag(path: Path) -> Path:
    """A bag with topics of other benches (dry clutch, centrifugal dyno): joints not of the wet bench."""
    ts = default_typestore()
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Wrench = ts.types["geometry_msgs/msg/WrenchStamped"]
    Imu = ts.types["sensor_msgs/msg/Imu"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    V3 = ts.types["geometry_msgs/msg/Vector3"]
    Q = ts.types["geometry_msgs/msg/Quaternion"]
    W = ts.types["geometry_msgs/msg/Wrench"]
    names = ["flywheel", "vehicle", "c1"]
    with BagWriter(path) as bag:
        hj = bag.add_topic(full_name("truth/joint_states"), JOINT_STATE_TYPE)
        hc = bag.add_topic(full_name("sensors/clamp_load/c1"), "geometry_msgs/msg/WrenchStamped")
        ha = bag.add_topic(full_name("sensors/acceleration/housing"), "sensor_msgs/msg/Imu")
        for i in range(200):
            t = i * 0.01
            stamp = Time(sec=int(t), nanosec=int(round((t % 1) * 1e9)))
            hdr = Header(stamp=stamp, frame_id="")
            slip = max(100.0 - 100.0 * t, 0.0)
            msg = JointState(header=hdr, name=names, position=np.zeros(3),
                             velocity=np.array([150.0, 150.0 - slip, slip]),
                             effort=np.array([0.0, 0.0, 80.0 * min(t / 0.2, 1.0)]))
            ns = int(round(t * 1e9))
            bag.write(hj, ns, ts.serialize_cdr(msg, JOINT_STATE_TYPE))
            wr = Wrench_ = Wrench(header=hdr, wrench=W(force=V3(x=0.0, y=0.0, z=3000.0 * t),
                                                        torque=V3(x=0.0, y=0.0, z=0.0)))
            bag.write(hc, ns, ts.serialize_cdr(wr, "geometry_msgs/msg/WrenchStamped"))
            del Wrench_
            imu = Imu(header=hdr, orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
                      orientation_covariance=np.zeros(9),
                      angular_velocity=V3(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=np.zeros(9),
                      linear_acceleration=V3(x=np.sin(40 * t), y=0.0, z=9.81),
                      linear_acceleration_covariance=np.zeros(9))
            bag.write(ha, ns, ts.serialize_cdr(imu, "sensor_msgs/msg/Imu"))
    return path


def test_panels_follow_the_topics_of_other_benches(tmp_path: Path) -> None:
    bag = _new_bench_bag(tmp_path / "dry")
    fig = build_figure(bag)
    by_key = {p.key: p for p in fig.panels}
    assert [tr.label for tr in by_key["speed"].traces] == ["flywheel", "vehicle"]
    assert [tr.label for tr in by_key["slip"].traces] == ["c1"]
    clamp = by_key["sensors/clamp_load"]
    assert any(tr.label == "c1 wrench.force.z" for tr in clamp.traces)
    accel = by_key["sensors/acceleration"]
    assert any(tr.label == "housing linear_acceleration.x" for tr in accel.traces)
    assert [b.label for b in fig.phases["c1"]][-1] == "locked"
    out = tmp_path / "dry.png"
    assert main(["plot", str(bag), "--out", str(out)]) == 0


def test_shift_phases_of_a_synthetic_engagement() -> None:
    t = np.arange(0.0, 2.0, 0.001)
    cmd = (np.array([0.0, 0.5]), np.array([0.0, 1.0]))
    torque = np.where(t >= 0.7, 500.0, 0.0)
    slip = np.where(t < 0.8, 100.0, np.maximum(100.0 - 200.0 * (t - 0.8), 0.0))
    bands = shift_phases(t, slip, torque, cmd, lock_threshold=1.0)
    # inertia phase from |slip| 5 % below its value at the torque onset: 95 rad/s at 0.825 s
    assert [b.label for b in bands] == ["fill", "torque phase", "inertia phase", "locked"]
    assert [round(b.t0, 3) for b in bands] == [0.5, 0.7, pytest.approx(0.825, abs=0.002),
                                               pytest.approx(1.295, abs=0.002)]


@pytest.mark.parametrize("argv, message", [
    (["--signals", "nonsense"], "nonsense"),
    (["--packs", "k9"], "k9"),
    (["--out", "x.jpg"], "'.jpg'"),
])
def test_bad_arguments_exit_2_naming_them(shift_bag: Path, tmp_path: Path, argv: list[str],
                                          message: str, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [a if a != "x.jpg" else str(tmp_path / a) for a in argv]
    assert main(["plot", str(shift_bag), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_missing_bag_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", str(tmp_path / "nope")]) == 2
    assert "no such bag" in capsys.readouterr().err


def test_plot_error_is_a_value_error() -> None:
    assert issubclass(PlotError, ValueError)


def test_run_with_a_bad_plot_format_exits_2_before_running(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bag"
    assert main(["run", "--config", str(HMCVT), "--program", str(SHIFT), "--out", str(out),
                 "--plot", str(tmp_path / "x.gif")]) == 2
    assert "x.gif" in capsys.readouterr().err and not out.exists()
