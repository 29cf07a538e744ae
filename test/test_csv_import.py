"""Importing bench DAQ CSV exports into bags (clutch_twin.bag.csv_import, import-csv CLI)."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bag import messages
from clutch_twin.bag.cli_validation import main
from clutch_twin.bag.compare import compare_bags, parse_spec
from clutch_twin.bag.csv_import import CsvImportError, CsvMapError, import_csv, load_map
from clutch_twin.bag.reader import read_topics
from clutch_twin.bag.topics import full_name, truth_joint_names
from clutch_twin.bag.writer import BagExistsError, BagWriter

RPM = math.pi / 30.0
ROOT = Path(__file__).resolve().parents[1]

BASIC_MAP = """\
packs: [k1]
time: {column: t, unit: s}
columns:
  n: {topic: sensors/torque_speed/input, field: velocity, scale: 0.10471975511965977}
  p: {topic: sensors/pressure/k1, scale: 1.0e5}
"""

BASIC_CSV = "t,n,p\n0.000,1000,2.5\n0.001,1001,3.0\n0.002,1002,3.5\n"


def write(path: Path, text: str, *, newline: str = "\n", encoding: str = "utf-8") -> Path:
    with open(path, "w", encoding=encoding, newline=newline) as fh:
        fh.write(text)
    return path


@pytest.fixture
def basic(tmp_path: Path) -> tuple[Path, Path]:
    return write(tmp_path / "run.csv", BASIC_CSV), write(tmp_path / "map.yaml", BASIC_MAP)


def read_basic(out: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    data = read_topics(out)
    speed = data[full_name("sensors/torque_speed/input")]
    pressure = data[full_name("sensors/pressure/k1")]
    return speed.t, speed.fields["velocity"][:, 0], pressure.fields["fluid_pressure"]


# --------------------------------------------------------------------------- formats

def test_basic_import_scales_to_si_and_stamps_rows(basic: tuple[Path, Path], tmp_path: Path) -> None:
    csv, mp = basic
    summary = import_csv(csv, mp, tmp_path / "bag")
    assert summary.rows == 3
    assert summary.rate_hz == pytest.approx(1000.0)
    assert summary.messages == {"sensors/torque_speed/input": 3, "sensors/pressure/k1": 3}
    data = read_topics(tmp_path / "bag")
    speed = data[full_name("sensors/torque_speed/input")]
    assert speed.names == ["input_shaft"]
    np.testing.assert_allclose(speed.t, [0.0, 0.001, 0.002], atol=1e-12)
    np.testing.assert_allclose(speed.log_t, speed.t, atol=1e-12)
    np.testing.assert_allclose(speed.fields["velocity"][:, 0], np.array([1000, 1001, 1002]) * RPM)
    assert np.all(np.isnan(speed.fields["effort"])) and np.all(np.isnan(speed.fields["position"]))
    pressure = data[full_name("sensors/pressure/k1")]
    np.testing.assert_allclose(pressure.fields["fluid_pressure"], [2.5e5, 3.0e5, 3.5e5])
    np.testing.assert_array_equal(pressure.fields["variance"], [0.0, 0.0, 0.0])


@pytest.mark.parametrize(("text", "csv_opts"), [
    ("t;n;p\n0;1000;2.5\n0.001;1001;3\n0.002;1002;3.5\n", ""),
    ("t\tn\tp\n0\t1000\t2.5\n0.001\t1001\t3\n0.002\t1002\t3.5\n", ""),
    ("t;n;p\n0;1000;2.5\n0.001;1001;3\n0.002;1002;3.5\n", "csv: {delimiter: ';'}\n"),
    ("t\tn\tp\n0\t1000\t2.5\n0.001\t1001\t3\n0.002\t1002\t3.5\n", "csv: {delimiter: tab}\n"),
    ("t;n;p\n0;1000;2,5\n0,001;1001;3\n0,002;1002;3,5\n", "csv: {decimal: ','}\n"),
    ("# DAQ v2\n# channel list below\n\nt,n,p\n0,1000,2.5\n# pause\n0.001,1001,3\n\n0.002,1002,3.5\n", ""),
    ("Bench 1 export,2024-05-01\nrate: 1000 Hz\nt,n,p\n0,1000,2.5\n0.001,1001,3\n0.002,1002,3.5\n",
     "csv: {skip_lines: 2}\n"),
    ('"t" , "n" , "p"\n0, 1000 ,2.5\n0.001,1001, 3\n0.002,1002,3.5\n', ""),
    ("t,n,p,comment_col\n0,1000,2.5,x\n0.001,1001,3,y\n0.002,1002,3.5,z\n", ""),
    ("% t,n,p\n% a comment\nt,n,p\n0,1000,2.5\n0.001,1001,3\n0.002,1002,3.5\n",
     "csv: {comment: '%'}\n"),
])
def test_csv_dialects_import_to_the_same_signals(tmp_path: Path, text: str, csv_opts: str) -> None:
    csv = write(tmp_path / "run.csv", text)
    mp = write(tmp_path / "map.yaml", BASIC_MAP + csv_opts)
    import_csv(csv, mp, tmp_path / "bag")
    t, n, p = read_basic(tmp_path / "bag")
    np.testing.assert_allclose(t, [0.0, 0.001, 0.002], atol=1e-12)
    np.testing.assert_allclose(n, np.array([1000, 1001, 1002]) * RPM)
    np.testing.assert_allclose(p, [2.5e5, 3.0e5, 3.5e5])


def test_crlf_and_byte_order_mark_are_accepted(tmp_path: Path) -> None:
    csv = write(tmp_path / "run.csv", BASIC_CSV.replace("\n", "\r\n"), newline="", encoding="utf-8-sig")
    mp = write(tmp_path / "map.yaml", BASIC_MAP)
    import_csv(csv, mp, tmp_path / "bag")
    _, n, _ = read_basic(tmp_path / "bag")
    assert n.size == 3


@pytest.mark.parametrize(("unit", "values", "offset"), [
    ("s", "0,0.5,1", 0.0), ("ms", "0,500,1000", 0.0), ("us", "0,500000,1000000", 0.0),
    ("ms", "-1000,-500,0", 2.0),
])
def test_time_units_and_offset(tmp_path: Path, unit: str, values: str, offset: float) -> None:
    rows = values.split(",")
    csv = write(tmp_path / "run.csv", "t,n,p\n" + "".join(f"{r},1,1\n" for r in rows))
    mp = write(tmp_path / "map.yaml", BASIC_MAP.replace("unit: s", f"unit: {unit}, offset: {offset}"))
    import_csv(csv, mp, tmp_path / "bag")
    t, _, _ = read_basic(tmp_path / "bag")
    base = 1.0 if offset else 0.0
    np.testing.assert_allclose(t, np.array([0.0, 0.5, 1.0]) + base, atol=1e-9)


def test_columns_of_one_topic_combine_and_missing_joints_are_nan(tmp_path: Path) -> None:
    csv = write(tmp_path / "run.csv",
                "time,slip,Tk,nm,stop\n0,100,0.1,1000,0\n0.01,50,0.2,1000,1\n0.02,0,0.05,990,0\n")
    mp = write(tmp_path / "map.yaml", """\
packs: [k1, k2]
time: {column: time}
columns:
  slip: {topic: truth/joint_states, joint: k1, field: velocity}
  Tk:   {topic: truth/joint_states, joint: k1, field: effort, scale: 1000.0}
  nm:   {topic: /bench/truth/joint_states, joint: motor, field: velocity, scale: 0.10471975511965977}
  stop: {topic: estop}
""")
    summary = import_csv(csv, mp, tmp_path / "bag")
    assert summary.messages == {"truth/joint_states": 3, "estop": 3}
    data = read_topics(tmp_path / "bag")
    js = data[full_name("truth/joint_states")]
    assert js.names == truth_joint_names(["k1", "k2"])
    k1 = js.names.index("k1")
    np.testing.assert_allclose(js.fields["velocity"][:, k1], [100.0, 50.0, 0.0])
    np.testing.assert_allclose(js.fields["effort"][:, k1], [100.0, 200.0, 50.0])
    np.testing.assert_allclose(js.fields["velocity"][:, 0], np.array([1000, 1000, 990]) * RPM)
    for j, name in enumerate(js.names):
        if name not in ("k1", "motor"):
            assert np.all(np.isnan(js.fields["velocity"][:, j])), name
    assert np.all(np.isnan(js.fields["position"]))
    np.testing.assert_array_equal(data[full_name("estop")].fields["data"], [False, True, False])


def test_nan_cells_are_kept_as_nan(tmp_path: Path) -> None:
    csv = write(tmp_path / "run.csv", "t,n,p\n0,1000,nan\n0.001,NaN,3\n")
    mp = write(tmp_path / "map.yaml", BASIC_MAP)
    import_csv(csv, mp, tmp_path / "bag")
    _, n, p = read_basic(tmp_path / "bag")
    assert math.isnan(p[0]) and math.isnan(n[1]) and p[1] == pytest.approx(3e5)


def test_sqlite3_storage(basic: tuple[Path, Path], tmp_path: Path) -> None:
    csv, mp = basic
    summary = import_csv(csv, mp, tmp_path / "bag", storage="sqlite3")
    assert summary.storage == "sqlite3"
    assert any(p.suffix == ".db3" for p in (tmp_path / "bag").iterdir())
    _, _, p = read_basic(tmp_path / "bag")
    np.testing.assert_allclose(p, [2.5e5, 3.0e5, 3.5e5])


def test_shipped_example_imports_and_compares_with_itself(tmp_path: Path) -> None:
    out = tmp_path / "example"
    summary = import_csv(ROOT / "config/csv_maps/example_bench.csv",
                         ROOT / "config/csv_maps/example_map.yaml", out)
    assert 200 <= summary.rows <= 1000
    assert summary.rate_hz == pytest.approx(100.0)
    data = read_topics(out)
    pressure = data[full_name("sensors/pressure/k1")].fields["fluid_pressure"]
    assert 0.8e6 < pressure.max() < 1.2e6                       # bar -> Pa: about 1 MPa line pressure
    js = data[full_name("truth/joint_states")]
    torque = js.fields["effort"][:, js.names.index("k1")]
    assert 200.0 < torque.max() < 1000.0                        # kN·m -> N·m
    res = compare_bags(out, out, None)
    assert res.passed and res.packs and res.packs[0].ref.t_lockup is not None


# --------------------------------------------------------------------------- round trip

def test_bag_to_csv_to_bag_round_trip_is_lossless_to_printed_precision(tmp_path: Path) -> None:
    t = np.arange(0.0, 2.0, 0.001)
    n = t.size
    slip = np.maximum(0.0, 104.7 * (1.0 - np.clip(t - 0.5, 0.0, None) / 1.0))
    torque = np.where(t > 0.5, 300.0 * (1.0 - np.exp(-(t - 0.5) / 0.05)), 0.0)
    torque[slip == 0.0] = 60.0
    pressure = np.where(t > 0.4, 1.0e6 * (1.0 - np.exp(-(t - 0.4) / 0.04)), 0.0)
    temp = 40.0 + np.cumsum(torque * slip) * 1e-3 / 2000.0
    w_in = 104.72 + 0.3 * np.sin(2.0 * math.pi * 3.0 * t)
    names = truth_joint_names(["k1"])
    orig = tmp_path / "orig"
    with BagWriter(orig) as bag:
        h_js = bag.add_topic(full_name("truth/joint_states"), "sensor_msgs/msg/JointState")
        h_in = bag.add_topic(full_name("sensors/torque_speed/input"), "sensor_msgs/msg/JointState")
        h_p = bag.add_topic(full_name("sensors/pressure/k1"), "sensor_msgs/msg/FluidPressure")
        h_t = bag.add_topic(full_name("sensors/temperature/k1"), "sensor_msgs/msg/Temperature")
        js = messages.JointStateEncoder(names).encode
        js_in = messages.JointStateEncoder(["input_shaft"]).encode
        for i in range(n):
            s = i * 1_000_000
            bag.write(h_js, s, js(s, [], [w_in[i], w_in[i], w_in[i] - slip[i], 0.0, slip[i]],
                                  [torque[i], torque[i], torque[i], 0.0, torque[i]]))
            bag.write(h_in, s, js_in(s, [], [w_in[i]], [torque[i]]))
            bag.write(h_p, s, messages.encode_fluid_pressure(s, pressure[i]))
            bag.write(h_t, s, messages.encode_temperature(s, temp[i]))

    # Export as a DAQ would: ms, r/min, kN·m, bar, degC, 10 significant digits.
    data = read_topics(orig)
    jsd = data[full_name("truth/joint_states")]
    k1 = jsd.names.index("k1")
    sin = data[full_name("sensors/torque_speed/input")]
    cols = {
        "time_ms": jsd.t * 1e3,
        "n_in_rpm": sin.fields["velocity"][:, 0] / RPM,
        "T_in_Nm": sin.fields["effort"][:, 0],
        "slip_rpm": jsd.fields["velocity"][:, k1] / RPM,
        "T_k1_kNm": jsd.fields["effort"][:, k1] / 1e3,
        "p_bar": data[full_name("sensors/pressure/k1")].fields["fluid_pressure"] / 1e5,
        "temp_C": data[full_name("sensors/temperature/k1")].fields["temperature"],
    }
    csv = tmp_path / "export.csv"
    np.savetxt(csv, np.column_stack(list(cols.values())), fmt=["%.3f"] + ["%.10g"] * 6,
               delimiter=",", header=",".join(cols), comments="")
    mp = write(tmp_path / "map.yaml", f"""\
packs: [k1]
time: {{column: time_ms, unit: ms}}
columns:
  n_in_rpm: {{topic: sensors/torque_speed/input, field: velocity, scale: {RPM!r}}}
  T_in_Nm: {{topic: sensors/torque_speed/input, field: effort}}
  slip_rpm: {{topic: truth/joint_states, joint: k1, field: velocity, scale: {RPM!r}}}
  T_k1_kNm: {{topic: truth/joint_states, joint: k1, field: effort, scale: 1000.0}}
  p_bar: {{topic: sensors/pressure/k1, scale: 1.0e+5}}
  temp_C: {{topic: sensors/temperature/k1}}
""")
    imported = tmp_path / "imported"
    assert import_csv(csv, mp, imported).rows == n

    sig = [("n_in", "sensors/torque_speed/input", "velocity", None, w_in),
           ("T_in", "sensors/torque_speed/input", "effort", None, torque),
           ("slip", "truth/joint_states", "velocity", "k1", slip),
           ("T_k1", "truth/joint_states", "effort", "k1", torque),
           ("p", "sensors/pressure/k1", "fluid_pressure", None, pressure),
           ("temp", "sensors/temperature/k1", "temperature", None, temp)]
    # 10 significant digits: each value is within 5e-10 relative of the original.
    spec = parse_spec({"signals": [
        {"name": name, "topic": topic, "field": fld, **({"joint": j} if j else {}),
         "tolerance": {"max_abs": 6e-10 * float(np.max(np.abs(ref))), "gain": 1e-6}}
        for name, topic, fld, j, ref in sig]})
    res = compare_bags(orig, imported, spec)
    failed = [(s.spec.name, c) for s in res.signals for c in s.checks if not c.passed]
    assert res.passed, failed + [m for p in res.packs for m in p.metrics if not m.passed]
    assert all(s.metrics.n == n for s in res.signals)
    assert res.packs[0].cand.t_lockup == pytest.approx(res.packs[0].ref.t_lockup, abs=1e-9)
    imp = read_topics(imported)[full_name("truth/joint_states")]
    np.testing.assert_array_equal(imp.t, jsd.t)


# --------------------------------------------------------------------------- bad input

@pytest.mark.parametrize(("text", "line", "column", "match"), [
    ("t,n,p\n0,1,2\n0.002,1,2\n0.001,1,2\n", 4, "t", "time is not increasing.*line 3"),
    ("t,n,p\n0,1,2\n0,1,2\n", 3, "t", "time is not increasing"),
    ("t,n,p\n0,1,2\n0.001,1,abc\n", 3, "p", "cannot parse 'abc'"),
    ("t,n,p\n0,1,2\n0.001,,2\n", 3, "n", r"cannot parse '\(empty\)'"),
    ("t,n,p\n0,1,2\n0.001,1\n", 3, None, "row has 2 fields, the header has 3"),
    ("# c\n\nt,n,p\n# c2\n0,1,2\n\n0.001,1,x2\n", 7, "p", "cannot parse 'x2'"),
    ("t,n,p\n", 1, None, "no data rows"),
    ("# only a comment\n", None, None, "no column header"),
    ("t,n,q\n0,1,2\n", 1, None, "column 'p' named in the map is not in the header"),
    ("t,n,p,p\n0,1,2,3\n", 1, None, "column 'p' appears 2 times"),
    ("t,n,p\n-0.5,1,2\n0,1,2\n", 2, "t", "before 0"),
    ("t,n,p\nnan,1,2\n", 2, "t", "not finite"),
    ("t,n,p\n0,1,2\n3e9,1,2\n", 3, "t", "int32 seconds"),
])
def test_bad_csv_raises_with_file_line_and_column(tmp_path: Path, text: str, line: int | None,
                                                  column: str | None, match: str) -> None:
    csv = write(tmp_path / "bad.csv", text)
    mp = write(tmp_path / "map.yaml", BASIC_MAP)
    with pytest.raises(CsvImportError, match=match) as info:
        import_csv(csv, mp, tmp_path / "bag")
    err = info.value
    assert err.path == str(csv)
    assert err.line == line
    assert err.column == column
    prefix = f"{csv}:{line}" if line is not None else str(csv)
    assert str(err).startswith(prefix)
    assert not (tmp_path / "bag").exists()


@pytest.mark.parametrize(("map_text", "key"), [
    (BASIC_MAP.replace("sensors/pressure/k1", "sensors/pressure/k9"), "columns.p.topic"),
    (BASIC_MAP.replace("sensors/pressure/k1", "sensors/presure/k1"), "columns.p.topic"),
    (BASIC_MAP.replace("field: velocity", "field: speed"), "columns.n.field"),
    (BASIC_MAP.replace("field: velocity, ", ""), "columns.n.field"),
    (BASIC_MAP.replace("topic: sensors/pressure/k1", "topic: sensors/pressure/k1, field: data"),
     "columns.p.field"),
    (BASIC_MAP.replace("topic: sensors/pressure/k1", "topic: sensors/pressure/k1, joint: k1"),
     "columns.p.joint"),
    (BASIC_MAP.replace("topic: sensors/pressure/k1", "topic: truth/joint_states, field: effort, joint: k3"),
     "columns.p.joint"),
    (BASIC_MAP.replace("topic: sensors/pressure/k1", "topic: truth/joint_states, field: effort"),
     "columns.p.joint"),
    (BASIC_MAP.replace("topic: sensors/pressure/k1", "topic: controller/status"), "columns.p.topic"),
    (BASIC_MAP.replace("topic: sensors/pressure/k1", "topic: sensors/torque_speed/input, field: velocity"),
     "columns.p"),
    (BASIC_MAP.replace("scale: 1.0e5", "scale: lots"), "columns.p.scale"),
    (BASIC_MAP.replace("scale: 1.0e5", "scael: 1.0"), "columns.p.scael"),
    (BASIC_MAP.replace("unit: s", "unit: min"), "time.unit"),
    (BASIC_MAP.replace("column: t, ", ""), "time.column"),
    (BASIC_MAP.replace("packs: [k1]\n", ""), "packs"),
    (BASIC_MAP.replace("packs: [k1]", "packs: [K1]"), "packs"),
    (BASIC_MAP.replace("packs: [k1]", "packs: [k1]\ncsv: {delimiter: '|'}"), "csv.delimiter"),
    (BASIC_MAP.replace("packs: [k1]", "packs: [k1]\ncsv: {decimal: ',', delimiter: ','}"), "csv.decimal"),
    (BASIC_MAP.replace("packs: [k1]", "packs: [k1]\ncsv: {skip_lines: -1}"), "csv.skip_lines"),
    (BASIC_MAP + "  t: {topic: sensors/pressure/k1, field: variance}\n", "columns.t"),
    (BASIC_MAP + "extra: 1\n", "extra"),
    ("packs: [k1\n", "line 2"),
    ("- just\n- a list\n", r"\(top level\)"),
    ("packs: [k1]\ntime: {column: t}\ncolumns: {}\n", "columns"),
])
def test_bad_map_raises_naming_map_file_and_key(tmp_path: Path, map_text: str, key: str) -> None:
    mp = write(tmp_path / "map.yaml", map_text)
    with pytest.raises(CsvMapError, match=f"^{mp}: {key}"):
        load_map(mp)


def test_missing_map_and_csv_files_are_reported(tmp_path: Path, basic: tuple[Path, Path]) -> None:
    csv, mp = basic
    with pytest.raises(CsvMapError, match=r"nope\.yaml: \(file\): cannot read"):
        import_csv(csv, tmp_path / "nope.yaml", tmp_path / "bag")
    with pytest.raises(CsvImportError, match=r"nope\.csv: cannot read"):
        import_csv(tmp_path / "nope.csv", mp, tmp_path / "bag")


def run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_import_writes_bag_and_prints_summary(basic: tuple[Path, Path], tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    csv, mp = basic
    out = tmp_path / "bag"
    code, text, err = run_cli(["import-csv", str(csv), "--map", str(mp), "--out", str(out)], capsys)
    assert code == 0, err
    assert "3 rows" in text and "/bench/sensors/pressure/k1: 3 messages" in text
    assert (out / "metadata.yaml").exists()


@pytest.mark.parametrize(("csv_text", "match"), [
    ("t,n,p\n0,1,2\n0.001,1,oops\n", r"bad\.csv:3: column 'p': cannot parse 'oops'"),
    ("t,n,p\n0.001,1,2\n0,1,2\n", r"bad\.csv:3: column 't': time is not increasing"),
    ("t,n\n0,1\n", r"bad\.csv:1: column 'p' named in the map is not in the header"),
])
def test_cli_bad_csv_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          csv_text: str, match: str) -> None:
    csv = write(tmp_path / "bad.csv", csv_text)
    mp = write(tmp_path / "map.yaml", BASIC_MAP)
    code, out, err = run_cli(["import-csv", str(csv), "--map", str(mp), "--out", str(tmp_path / "b")],
                             capsys)
    assert code == 2
    assert out == "" and len(err.strip().splitlines()) == 1
    assert re.search(match, err), err


def test_cli_bad_map_exits_2_naming_key(basic: tuple[Path, Path], tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    csv, _ = basic
    mp = write(tmp_path / "bad_map.yaml", BASIC_MAP.replace("sensors/pressure/k1", "sensors/pressure/k7"))
    code, _, err = run_cli(["import-csv", str(csv), "--map", str(mp), "--out", str(tmp_path / "b")], capsys)
    assert code == 2
    assert f"{mp}: columns.p.topic: unknown topic 'sensors/pressure/k7'" in err


def test_existing_output_exits_2_unless_force(basic: tuple[Path, Path], tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    csv, mp = basic
    out = tmp_path / "bag"
    import_csv(csv, mp, out)
    with pytest.raises(BagExistsError):
        import_csv(csv, mp, out)
    code, _, err = run_cli(["import-csv", str(csv), "--map", str(mp), "--out", str(out)], capsys)
    assert code == 2 and "exists" in err
    code, _, _ = run_cli(["import-csv", str(csv), "--map", str(mp), "--out", str(out), "--force",
                          "--storage", "sqlite3"], capsys)
    assert code == 0
    assert any(p.suffix == ".db3" for p in out.iterdir())


def test_decimal_comma_with_auto_detected_comma_delimiter_is_an_error(tmp_path: Path) -> None:
    csv = write(tmp_path / "run.csv", "t,n,p\n0,1,2\n")
    mp = write(tmp_path / "map.yaml", BASIC_MAP + "csv: {decimal: ','}\n")
    with pytest.raises(CsvImportError, match=r"run\.csv:1: decimal comma"):
        import_csv(csv, mp, tmp_path / "bag")
