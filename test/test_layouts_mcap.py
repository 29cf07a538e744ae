"""Foxglove/PlotJuggler layouts and bags read by the `mcap` reader with mcap-ros2-support (issue 13, item 4)."""
from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from clutch_twin.bag.info import bag_info
from clutch_twin.bag.layouts import foxglove_layout, plotjuggler_layout
from clutch_twin.bag.reader import joint, read_topics
from clutch_twin.cli import main

ROOT = Path(__file__).resolve().parents[1]
HMCVT = ROOT / "config" / "hmcvt.yaml"
SHIFT = ROOT / "config" / "programs" / "hm1_to_hm2.yaml"
CSV = ROOT / "config" / "csv_maps" / "example_bench.csv"
CSV_MAP = ROOT / "config" / "csv_maps" / "example_map.yaml"
FOXGLOVE = ROOT / "config" / "foxglove" / "bench_layout.json"
PLOTJUGGLER = ROOT / "config" / "plotjuggler" / "bench.xml"


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("mcapbags")
    out = {"run": d / "run", "csv": d / "csv", "mdf": d / "mdf"}
    assert main(["run", "--config", str(HMCVT), "--program", str(SHIFT), "--out",
                 str(out["run"])]) == 0
    assert main(["import-csv", str(CSV), "--map", str(CSV_MAP), "--out", str(out["csv"])]) == 0
    assert main(["export", str(out["run"]), "--format", "mdf4", "--out", str(d / "run.mf4"),
                 "--write-map", str(d / "map.yaml")]) == 0
    assert main(["import-mdf", str(d / "run.mf4"), "--map", str(d / "map.yaml"), "--out",
                 str(out["mdf"])]) == 0
    return out


def _decoded(bag: Path) -> dict[str, list]:
    """Every message of the bag's mcap files decoded from the embedded schemas, by topic."""
    by_topic: dict[str, list] = {}
    for file in sorted(bag.glob("*.mcap")):
        with file.open("rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for schema, channel, message, msg in reader.iter_decoded_messages(log_time_order=True):
                assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
                by_topic.setdefault(channel.topic, []).append((message.log_time, msg))
    return by_topic


@pytest.mark.parametrize("which", ["run", "csv", "mdf"])
def test_every_message_decodes_from_the_embedded_schemas(bags: dict[str, Path], which: str) -> None:
    bag = bags[which]
    decoded = _decoded(bag)
    info = bag_info(bag)
    assert sum(len(v) for v in decoded.values()) == info.message_count
    assert {t: len(v) for t, v in decoded.items()} == \
        {s.name: s.count for s in info.topics if s.count}
    # values agree with clutch_twin's own reader
    ours = read_topics(bag)
    for topic, rows in decoded.items():
        td = ours[topic]
        if td.msgtype == "sensor_msgs/msg/JointState":
            names = list(rows[0][1].name)
            j = names[-1]
            got = np.array([m.velocity[names.index(j)] if len(m.velocity) else np.nan
                            for _, m in rows])
            np.testing.assert_array_equal(got, joint(td, j, "velocity"), err_msg=topic)
        elif td.msgtype == "sensor_msgs/msg/FluidPressure":
            np.testing.assert_array_equal([m.fluid_pressure for _, m in rows],
                                          td.fields["fluid_pressure"], err_msg=topic)
        elif td.msgtype == "std_msgs/msg/Float64":
            np.testing.assert_array_equal([m.data for _, m in rows], td.fields["data"],
                                          err_msg=topic)


def test_shipped_layouts_are_the_generated_ones() -> None:
    assert json.loads(FOXGLOVE.read_text(encoding="utf-8")) == foxglove_layout()
    assert PLOTJUGGLER.read_text(encoding="utf-8") == plotjuggler_layout()


_PATH = re.compile(r"^(?P<topic>/[^.]+)\.(?P<field>[a-z_]+)(?:\[(?P<index>\d+)\])?$")


def test_every_foxglove_path_resolves_in_a_run_bag(bags: dict[str, Path]) -> None:
    decoded = _decoded(bags["run"])
    layout = json.loads(FOXGLOVE.read_text(encoding="utf-8"))
    paths = [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", [])]
    assert len(paths) > 15
    for path in paths:
        m = _PATH.match(path)
        assert m, path
        msg = decoded[m["topic"]][-1][1]
        value = getattr(msg, m["field"])
        if m["index"] is not None:
            value = value[int(m["index"])]
        assert isinstance(value, float), path
    # indices follow the joint order of the bag
    names = list(decoded["/bench/truth/joint_states"][0][1].name)
    slip = layout["configById"]["Plot!clutch1"]["paths"]
    assert [names[int(_PATH.match(p["value"])["index"])] for p in slip] == ["k1", "k2"]
    assert layout["configById"]["RawMessages!clutchstatus"]["topicPath"] in decoded


def test_every_plotjuggler_curve_is_a_field_of_a_run_bag_topic(bags: dict[str, Path]) -> None:
    decoded = _decoded(bags["run"])
    root = ET.parse(PLOTJUGGLER).getroot()
    curves = [c.get("name") for c in root.iter("curve")]
    assert len(curves) > 15
    for name in curves:
        topic = next((t for t in decoded if name.startswith(t + "/")), None)
        assert topic is not None, name
        rest = name[len(topic) + 1:].split("/")
        msg = decoded[topic][-1][1]
        if len(rest) == 2:
            assert rest[0] in msg.name and hasattr(msg, rest[1]), name
        else:
            assert hasattr(msg, rest[0]), name
