"""``clutch-twin repair``: a bag from what a crashed recorder flushed (issue 9, item 6)."""
from __future__ import annotations

from pathlib import Path

import pytest

from clutch_twin.bag.messages import encode_bool, encode_fluid_pressure
from clutch_twin.bag.reader import read_topics
from clutch_twin.bag.repair import find_partial, repair
from clutch_twin.bag.writer import BagError, BagWriter
from clutch_twin.cli import main

PRESSURE = "/bench/truth/pressure/k1"


def crashed_recording(out: Path, storage: str, flushed: int, unflushed: int) -> BagWriter:
    """A writer left open as a killed recorder leaves it: ``flushed`` messages on disk."""
    w = BagWriter(out, storage=storage)
    p = w.add_topic(PRESSURE, "sensor_msgs/msg/FluidPressure")
    s = w.add_topic("/bench/controller/status", "std_msgs/msg/Bool", durability="transient_local")
    for i in range(flushed):
        w.write(p, 1_000_000 * (i + 1), encode_fluid_pressure(1_000_000 * (i + 1), 1e3 * i))
    w.write(s, 5, encode_bool(True))
    w.flush()
    for i in range(flushed, flushed + unflushed):
        w.write(p, 1_000_000 * (i + 1), encode_fluid_pressure(1_000_000 * (i + 1), 1e3 * i))
    return w


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_repair_rebuilds_every_flushed_message_with_topics_types_and_qos(tmp_path: Path,
                                                                        storage: str) -> None:
    out = tmp_path / "rec"
    w = crashed_recording(out, storage, flushed=250, unflushed=7)
    try:
        assert not out.exists() and find_partial(out) == w.partial_path
        assert main(["repair", str(out)]) == 0
        data = read_topics(out, [PRESSURE])[PRESSURE]
        # everything flushed is back, in order; the unflushed tail may be lost
        assert 250 <= len(data.t) <= 257
        assert list(data.fields["fluid_pressure"][:250]) == [1e3 * i for i in range(250)]
        meta = (out / "metadata.yaml").read_text()
        assert "transient_local" in meta and "sensor_msgs/msg/FluidPressure" in meta
        assert w.partial_path.is_dir()            # nothing recorded is removed
    finally:
        w.abort()


def test_repair_of_the_partial_directory_itself_writes_the_bag_beside_it(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    w = crashed_recording(out, "mcap", flushed=10, unflushed=0)
    try:
        result = repair(w.partial_path)
        assert result.output == out and result.counts[PRESSURE] == 10
        assert (out / "metadata.yaml").is_file()
    finally:
        w.abort()


def test_repair_refuses_a_complete_bag_and_a_missing_recording(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    with BagWriter(out) as w:
        w.add_topic(PRESSURE, "sensor_msgs/msg/FluidPressure")
    with pytest.raises(BagError, match="the bag is complete"):
        repair(out)
    with pytest.raises(BagError, match="no partial recording found"):
        repair(tmp_path / "nothing")
    assert main(["repair", str(tmp_path / "nothing")]) == 2
