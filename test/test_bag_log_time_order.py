"""In-process bags are in log-time order in the file (issue 9, item 7).

A streaming reader reads a bag in file order; the in-process recorder writes
its periodic topics in blocks, so these tests read every file in file order
(mcap records as stored, sqlite3 rows by id) and check that log time never
decreases, and that at equal log time the messages follow the topics' channel
ids (the documented tie order), for real program runs.  The merge must not
change a single byte of any message (checked against per-topic block writes).
"""
from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from clutch_twin.bag.bulk import FixedLayout
from clutch_twin.bag.errors import BagError
from clutch_twin.bag.messages import encode_float64, encode_fluid_pressure
from clutch_twin.bag.ordered import LogTimeQueue
from clutch_twin.bag.writer import BagWriter
from clutch_twin.cli import main

ROOT = Path(__file__).resolve().parents[1]


def file_order(bag: Path) -> list[tuple[int, int, str, bytes]]:
    """(log time [ns], channel id, topic, data) of every message of ``bag`` in file order."""
    files = sorted(bag.glob("*.mcap")) + sorted(bag.glob("*.db3"))
    assert len(files) == 1, files
    f = files[0]
    if f.suffix == ".mcap":
        with f.open("rb") as fh:
            return [(m.log_time, ch.id, ch.topic, m.data)
                    for _, ch, m in make_reader(fh).iter_messages(log_time_order=False)]
    con = sqlite3.connect(f"file:{f}?mode=ro", uri=True)
    try:
        return [(t, tid, name, data) for t, tid, name, data in con.execute(
            "SELECT m.timestamp, m.topic_id, t.name, m.data FROM messages m "
            "JOIN topics t ON t.id = m.topic_id ORDER BY m.id")]
    finally:
        con.close()


def assert_log_time_order(rows: list[tuple[int, int, str, bytes]]) -> None:
    keys = [(t, cid) for t, cid, _, _ in rows]
    bad = next((i for i in range(1, len(keys)) if keys[i] < keys[i - 1]), None)
    assert bad is None, (f"message {bad} ({rows[bad][2]} at {rows[bad][0]} ns) follows "
                         f"{rows[bad - 1][2]} at {rows[bad - 1][0]} ns in the file")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("config, program, max_duration, code", [
    ("hmcvt.yaml", "engage.yaml", None, 0),
    ("hmcvt.yaml", "hm1_to_hm2.yaml", None, 0),
    # stopped before the program ends (exit 1), the bag is still complete and ordered
    ("separation_bench.yaml", "separation.yaml", "1.2", 1),
    # the centrifugal dyno's own runner, accelerometers at 5120 Hz in batches
    ("centrifugal_dyno.yaml", "judder_3.yaml", "4.0", 1),
], ids=["engage", "hm1_to_hm2", "separation_plates_and_field", "dyno_accelerometers"])
def test_a_program_run_writes_its_bag_in_log_time_order(tmp_path, storage, config, program,
                                                        max_duration, code):
    bag = tmp_path / "bag"
    args = ["run", "--config", str(ROOT / "config" / config), "--program",
            str(ROOT / "config" / "programs" / program), "--out", str(bag), "--storage", storage,
            "--quiet"]
    if max_duration:
        args += ["--max-duration", max_duration]
    assert main(args) == code
    rows = file_order(bag)
    topics = {topic for _, _, topic, _ in rows}
    # more than one window of every periodic topic, events and status in between
    assert len(rows) > 5000 and {"/bench/truth/joint_states", "/bench/controller/status",
                                 "/bench/motor/speed_command"} <= topics
    if config == "centrifugal_dyno.yaml":
        assert any(t.startswith("/bench/sensors/acceleration/") for t in topics)
    if config == "separation_bench.yaml":
        assert any(t.startswith("/bench/truth/plates/") for t in topics)
        assert any(t.startswith("/bench/truth/temperature_field/") for t in topics)
    assert_log_time_order(rows)
    # commands and status are spread through the file, not appended at its end
    status_at = [i for i, r in enumerate(rows) if r[2] == "/bench/controller/status"]
    assert status_at[0] < len(rows) // 10


def _pressure_layout() -> FixedLayout:
    return FixedLayout(lambda t, v: encode_fluid_pressure(t, v[0], v[1]), 2)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_merging_keeps_every_message_byte_identical_to_per_topic_blocks(tmp_path, storage):
    layout = _pressure_layout()
    rng = np.random.default_rng(7)
    dense = np.arange(1, 3001, dtype=np.int64) * 1_000_000          # 1 kHz
    sparse = dense[::10]                                            # 100 Hz
    series = {"/a": (dense, rng.normal(size=(len(dense), 2))),
              "/b": (dense, rng.normal(size=(len(dense), 2))),
              "/c": (sparse, rng.normal(size=(len(sparse), 2)))}
    events = [(int(t), float(v)) for t, v in zip(rng.choice(dense, 200), rng.normal(size=200))]
    events.sort(key=lambda e: e[0])

    def record(out: Path, merged: bool) -> None:
        with BagWriter(out, storage=storage) as w:
            hs = {name: w.add_topic(name, "sensor_msgs/msg/FluidPressure") for name in series}
            he = w.add_topic("/cmd", "std_msgs/msg/Float64")
            if not merged:
                for name, (st, v) in series.items():
                    w.write_block(hs[name], st, layout.encode_many(st, v))
                for t, v in events:
                    w.write(he, t, encode_float64(v))
                return
            q = LogTimeQueue(w)
            # windows of 700 periods, cut at each window's last stamp
            for lo in range(0, len(dense), 700):
                hi = min(lo + 700, len(dense))
                t_lo, t_hi = dense[lo], dense[hi - 1]
                for name, (st, v) in series.items():
                    sel = (st >= t_lo) & (st <= t_hi)
                    q.block(hs[name], st[sel], layout.encode_many(st[sel], v[sel]))
                for t, v in events:
                    if t_lo <= t <= t_hi:
                        q.message(he, t, encode_float64(v))
                q.write_before(int(t_hi))
            q.write_all()
            assert q.written == sum(len(s) for s, _ in series.values()) + len(events)

    record(tmp_path / "blocks", merged=False)
    record(tmp_path / "merged", merged=True)
    by_topic = file_order(tmp_path / "blocks")
    merged = file_order(tmp_path / "merged")
    assert_log_time_order(merged)
    for topic in [*series, "/cmd"]:
        assert [(t, d) for t, _, n, d in merged if n == topic] == \
               [(t, d) for t, _, n, d in by_topic if n == topic]
    assert len(merged) == len(by_topic)


def test_a_message_older_than_what_was_written_is_refused(tmp_path):
    layout = _pressure_layout()
    with BagWriter(tmp_path / "b") as w:
        h = w.add_topic("/p", "sensor_msgs/msg/FluidPressure")
        q = LogTimeQueue(w)
        st = np.array([1, 2, 3], dtype=np.int64) * 1_000_000
        q.block(h, st, layout.encode_many(st, np.zeros((3, 2))))
        q.write_before(3_000_000)
        with pytest.raises(BagError, match="before the 3000000 ns already written"):
            q.block(h, st[:1], layout.encode_many(st[:1], np.zeros((1, 2))))
        with pytest.raises(BagError, match="after the 3000000 ns already written"):
            q.message(h, 2_999_999, b"")
        q.write_all()
    assert [t for t, *_ in file_order(tmp_path / "b")] == [1_000_000, 2_000_000, 3_000_000]
