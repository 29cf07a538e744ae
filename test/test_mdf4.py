"""MDF4 import/export and CSV export (issue 13, item 2)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from asammdf import MDF, Signal

from clutch_twin.bag.reader import joint, read_topics
from clutch_twin.bag.csv_import import CsvMapError
from clutch_twin.bag.mdf4 import MdfError, import_mdf, load_mdf_map
from clutch_twin.cli import main

ROOT = Path(__file__).resolve().parents[1]
HMCVT = ROOT / "config" / "hmcvt.yaml"
SHIFT = ROOT / "config" / "programs" / "hm1_to_hm2.yaml"
RPM = np.pi / 30


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mdf") / "run"
    assert main(["run", "--config", str(HMCVT), "--program", str(SHIFT), "--out", str(out)]) == 0
    return out


def _count(bag: Path, topic: str) -> int:
    """Messages of ``topic`` in ``bag`` (the run's length moves with the bench)."""
    return len(read_topics(bag, [topic])[topic].t)


def _same_topics(a: Path, b: Path) -> None:
    da, db = read_topics(a), read_topics(b)
    nonempty = {k for k, v in da.items() if len(v) and not k.endswith("controller/status")}
    assert nonempty == {k for k, v in db.items() if len(v)}
    for key in nonempty:
        x, y = da[key], db[key]
        np.testing.assert_array_equal(x.t, y.t, err_msg=key)
        assert x.msgtype == y.msgtype
        for fld, arr in x.fields.items():
            if fld == "variance" and not np.any(arr):
                continue
            if x.names is not None:
                for j in x.names:
                    np.testing.assert_allclose(joint(y, j, fld), joint(x, j, fld), rtol=1e-15,
                                               atol=0, equal_nan=True, err_msg=f"{key} {j} {fld}")
            else:
                np.testing.assert_allclose(y.fields[fld], arr, rtol=1e-15, atol=0,
                                           err_msg=f"{key} {fld}")


def test_bag_to_mdf4_to_bag_round_trip_is_exact(run_bag: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    mf4, mp, back = tmp_path / "run.mf4", tmp_path / "map.yaml", tmp_path / "back"
    assert main(["export", str(run_bag), "--format", "mdf4", "--out", str(mf4),
                 "--write-map", str(mp)]) == 0
    assert main(["import-mdf", str(mf4), "--map", str(mp), "--out", str(back)]) == 0
    _same_topics(run_bag, back)
    assert "resampled" not in capsys.readouterr().out
    # the export is a standard MDF 4.10 file: one group per topic, units in SI
    with MDF(str(mf4)) as mdf:
        assert mdf.version == "4.10"
        sig = mdf.get("sensors/pressure/k1.fluid_pressure")
        assert sig.unit == "Pa" and len(sig.samples) == _count(run_bag, "sensors/pressure/k1")


def test_exported_topics_can_be_restricted(run_bag: Path, tmp_path: Path) -> None:
    mf4 = tmp_path / "p.mf4"
    assert main(["export", str(run_bag), "--format", "mdf4", "--out", str(mf4), "--topics",
                 "sensors/pressure/k1", "truth/temperature/k2"]) == 0
    with MDF(str(mf4)) as mdf:
        names = sorted(n for n in mdf.channels_db if not n.startswith("time"))
    assert names == ["sensors/pressure/k1.fluid_pressure", "truth/temperature/k2.temperature"]


def test_csv_export_imports_back_with_its_map(run_bag: Path, tmp_path: Path) -> None:
    csv, mp, back = tmp_path / "p.csv", tmp_path / "map.yaml", tmp_path / "back"
    assert main(["export", str(run_bag), "--format", "csv", "--out", str(csv), "--topics",
                 "sensors/pressure/k1", "truth/joint_states", "--write-map", str(mp)]) == 0
    lines = csv.read_text().splitlines()
    assert lines[0].startswith("# clutch-twin export of")
    assert lines[1].startswith("time_s,sensors/pressure/k1.fluid_pressure,")
    assert len(lines) == 2 + _count(run_bag, "sensors/pressure/k1")
    assert main(["import-csv", str(csv), "--map", str(mp), "--out", str(back)]) == 0
    a = read_topics(run_bag, ["sensors/pressure/k1", "truth/joint_states"])
    b = read_topics(back, ["sensors/pressure/k1", "truth/joint_states"])
    np.testing.assert_array_equal(b["sensors/pressure/k1"].fields["fluid_pressure"],
                                  a["sensors/pressure/k1"].fields["fluid_pressure"])
    np.testing.assert_array_equal(joint(b["truth/joint_states"], "k2", "effort"),
                                  joint(a["truth/joint_states"], "k2", "effort"))


def test_csv_export_of_topics_with_different_rasters_leaves_nan_not_interpolation(
        run_bag: Path, tmp_path: Path) -> None:
    csv = tmp_path / "mixed.csv"
    assert main(["export", str(run_bag), "--format", "csv", "--out", str(csv), "--topics",
                 "sensors/temperature/k1", "truth/temperature/k1"]) == 0
    table = np.genfromtxt(csv, delimiter=",", skip_header=2)
    n10, n100 = _count(run_bag, "sensors/temperature/k1"), _count(run_bag, "truth/temperature/k1")
    assert n100 > 5 * n10 > 0
    assert table.shape == (n100, 3)  # the 10 Hz stamps are a subset of the 100 Hz ones
    assert np.count_nonzero(np.isfinite(table[:, 1])) == n10
    assert np.count_nonzero(np.isfinite(table[:, 2])) == n100


# --------------------------------------------------------------------------- asammdf-written files

@pytest.fixture
def daq_file(tmp_path: Path) -> Path:
    """Two rasters: 1 kHz (speed in rpm, pressure stored raw with a linear conversion to bar,
    torque), 100 Hz (temperature in degC, output torque); as a DAQ writes them."""
    fast = np.arange(0, 2000) * 1e-3 + 0.5
    slow = np.arange(0, 150) * 1e-2 + 0.6
    raw = np.round(np.linspace(0, 4000, fast.size)).astype(np.int16)
    mdf = MDF(version="4.10")
    mdf.append([Signal(1000.0 + 0.0 * fast, fast, name="n_in", unit="rpm"),
                Signal(raw, fast, name="p_k1", unit="bar", conversion={"a": 0.01, "b": 0.0}),
                Signal(100.0 * np.sin(fast), fast, name="T_in", unit="Nm")],
               comment="fast raster", acq_name="fast")
    mdf.append([Signal(40.0 + slow, slow, name="temp_k1", unit="degC"),
                Signal(0.5 * slow, slow, name="T_out", unit="kNm"),
                Signal(np.full(slow.size, 7.0), slow, name="n_in", unit="rpm")],
               comment="slow raster", acq_name="slow")
    path = tmp_path / "daq.mf4"
    mdf.save(str(path), overwrite=True)
    mdf.close()
    return path


MAP = """\
packs: [k1]
channels:
  n_in:    {topic: sensors/torque_speed/input, field: velocity, unit: rpm, group: fast}
  T_in:    {topic: sensors/torque_speed/input, field: effort, unit: Nm}
  p_k1:    {topic: sensors/pressure/k1, unit: bar}
  temp_k1: {topic: sensors/temperature/k1, unit: degC}
  T_out:   {topic: sensors/torque_speed/output, field: effort, unit: kNm}
"""


def _write(tmp_path: Path, text: str, name: str = "map.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_two_rasters_and_unit_conversions_import_on_their_own_time_bases(daq_file: Path,
                                                                         tmp_path: Path) -> None:
    out = tmp_path / "bag"
    summary = import_mdf(daq_file, _write(tmp_path, MAP), out)
    assert summary.resampled == {}
    d = read_topics(out)
    fast = np.arange(0, 2000) * 1e-3 + 0.5
    slow = np.arange(0, 150) * 1e-2 + 0.6
    p = d["/bench/sensors/pressure/k1"]
    np.testing.assert_allclose(p.t, fast, atol=1e-9)
    raw = np.round(np.linspace(0, 4000, fast.size))
    np.testing.assert_allclose(p.fields["fluid_pressure"], raw * 0.01 * 1e5, rtol=1e-12)
    temp = d["/bench/sensors/temperature/k1"]
    np.testing.assert_allclose(temp.t, slow, atol=1e-9)
    np.testing.assert_allclose(temp.fields["temperature"], 40.0 + slow, rtol=1e-12)
    inp = d["/bench/sensors/torque_speed/input"]
    np.testing.assert_allclose(joint(inp, "input_shaft", "velocity"), 1000.0 * RPM, rtol=1e-12)
    out_t = d["/bench/sensors/torque_speed/output"]
    np.testing.assert_allclose(joint(out_t, "output_shaft", "effort"), 500.0 * slow, rtol=1e-12)
    assert len(out_t) == 150


def test_a_topic_combining_rasters_is_interpolated_inside_each_span_only(daq_file: Path,
                                                                         tmp_path: Path) -> None:
    text = MAP.replace("T_out:   {topic: sensors/torque_speed/output,",
                       "T_out:   {topic: sensors/torque_speed/input,")
    text = text.replace("  T_in:    {topic: sensors/torque_speed/input, field: effort, unit: Nm}\n",
                        "")
    out = tmp_path / "bag"
    summary = import_mdf(daq_file, _write(tmp_path, text), out)
    assert summary.resampled == {"sensors/torque_speed/input": ["n_in", "T_out"]}
    inp = read_topics(out, ["sensors/torque_speed/input"])["sensors/torque_speed/input"]
    fast = np.arange(0, 2000) * 1e-3 + 0.5
    np.testing.assert_allclose(inp.t, fast, atol=1e-9)
    effort = joint(inp, "input_shaft", "effort")
    inside = (fast >= 0.6 - 1e-12) & (fast <= 0.6 + 1.49 + 1e-12)
    assert np.all(np.isnan(effort[~inside]))
    np.testing.assert_allclose(effort[inside], 500.0 * fast[inside], rtol=1e-9)


@pytest.mark.parametrize("text, message", [
    (MAP.replace("p_k1:", "p_k9:"), "channel 'p_k9': not in the file"),
    (MAP.replace("unit: bar", "unit: kPa"), "channel 'p_k1': unit in the file is 'bar'"),
    (MAP.replace(", group: fast}", "}"), "channel 'n_in': occurs in groups 0, 1"),
    (MAP.replace(", group: fast}", ", group: nope}"), "channel 'n_in': not in group 'nope'"),
])
def test_bad_channels_exit_2_naming_the_channel(daq_file: Path, tmp_path: Path, text: str,
                                                message: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["import-mdf", str(daq_file), "--map", str(_write(tmp_path, text)), "--out",
                 str(tmp_path / "bag")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1
    assert not (tmp_path / "bag").exists()


@pytest.mark.parametrize("text, key", [
    (MAP + "extra: 1\n", "extra"),
    (MAP.replace("unit: degC}", "unit: degC, colour: red}"), "channels.temp_k1.colour"),
    (MAP.replace("sensors/pressure/k1", "sensors/pressure/k3"), "channels.p_k1.topic"),
    (MAP.replace("unit: kNm}", "unit: furlong}"), "channels.T_out.unit"),
    (MAP.replace("group: fast}", "group: [1]}"), "channels.n_in.group"),
    (MAP.replace("packs: [k1]", "packs: [K1]"), "packs"),
    ("packs: [k1]\n", "channels"),
])
def test_bad_maps_exit_2_naming_the_key(daq_file: Path, tmp_path: Path, text: str, key: str,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(CsvMapError) as info:
        load_mdf_map(_write(tmp_path, text))
    assert info.value.key == key
    code = main(["import-mdf", str(daq_file), "--map", str(tmp_path / "map.yaml"), "--out",
                 str(tmp_path / "bag")])
    assert code == 2 and key in capsys.readouterr().err


def test_a_file_that_is_not_mdf_exits_2_naming_it(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.mf4"
    bad.write_bytes(b"not an mdf file at all" * 10)
    code = main(["import-mdf", str(bad), "--map", str(_write(tmp_path, MAP)), "--out",
                 str(tmp_path / "bag")])
    err = capsys.readouterr().err
    assert code == 2 and str(bad) in err and "not a readable MDF file" in err


def test_missing_file_raises_mdf_error(tmp_path: Path) -> None:
    with pytest.raises(MdfError, match="no such file"):
        import_mdf(tmp_path / "none.mf4", _write(tmp_path, MAP), tmp_path / "bag")


def test_export_of_a_missing_bag_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", str(tmp_path / "nope"), "--format", "csv", "--out",
                 str(tmp_path / "x.csv")]) == 2
    assert "no such bag" in capsys.readouterr().err
