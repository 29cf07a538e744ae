"""Replayer and recorder over DDS: a BagWriter bag replayed and recorded again.

Each test runs its nodes as processes on a ROS domain of its own with
localhost-only discovery (DESIGN §5); the ``processes`` fixture stops them all.
"""
from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from clutch_twin.bag import messages as M
from clutch_twin.bag.writer import BagWriter, default_typestore
from clutch_twin.cli import main as cli_main
from rosutil import wait_until

T0 = 1_700_000_000_000_000_000
PRESSURE = "/bench/sensors/pressure/k1"
VALVE = "/bench/valve/k1/command"
TRUTH = "/bench/truth/joint_states"


def source_messages() -> list[tuple[str, str, int, bytes]]:
    """1 s of bench traffic: pressure and truth at 200 Hz, valve command at 10 Hz."""
    out = []
    for i in range(200):
        t = T0 + i * 5_000_000
        out.append((PRESSURE, M.FLUID_PRESSURE_TYPE, t, M.encode_fluid_pressure(t, 1e5 + i)))
        out.append((TRUTH, M.JOINT_STATE_TYPE, t + 1_000_000, M.encode_joint_state(
            t, ["motor", "k1"], [0.0, 0.0], [float(i), 2.0], [3.0, -1.0 * i])))
        if i % 20 == 0:
            out.append((VALVE, M.FLOAT64_TYPE, t + 2_000_000, M.encode_float64(i / 200.0)))
    return out


def write_source_bag(path: Path, storage: str = "mcap", writer: str = "clutch_twin") -> None:
    """:func:`source_messages` as a bag of BagWriter, or of rosbags (metadata version 8)."""
    if writer == "clutch_twin":
        with BagWriter(path, storage=storage) as bag:
            handles = {}
            for topic, msgtype, t, raw in source_messages():
                if topic not in handles:
                    handles[topic] = bag.add_topic(topic, msgtype)
                bag.write(handles[topic], t, raw)
        return
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as bag:
        conns = {}
        for topic, msgtype, t, raw in source_messages():
            if topic not in conns:
                conns[topic] = bag.add_connection(topic, msgtype,
                                                  typestore=default_typestore())
            bag.write(conns[topic], t, raw)


def read_raw(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    """``{topic: [(log time ns, payload), ...]}`` of any rosbag2 bag."""
    out: dict[str, list[tuple[int, bytes]]] = {}
    with AnyReader([path], default_typestore=default_typestore()) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, bytes(raw)))
    return out


def recorder_args(out: Path, storage: str = "mcap", *extra: str) -> list[str]:
    return ["-r", "__ns:=/bench", "-p", f"output:={out}", "-p", f"storage:={storage}",
            "-p", "packs:=[k1]", "-p", "flush_period:=0.2", *extra]


def run_replay(processes, *args: str, timeout: float = 40.0) -> None:
    proc = processes.start(["python", "-m", "clutch_twin.cli", "replay", *args,
                            "--wait-for-subscribers", "20"], "replay")
    rc = proc.wait(timeout)
    assert rc == 0, processes.log(proc)


@pytest.mark.parametrize(("source", "storage", "stop_signal", "rate"), [
    (("mcap", "clutch_twin"), "mcap", signal.SIGINT, 1.0),
    (("sqlite3", "clutch_twin"), "mcap", signal.SIGTERM, 1.0),
    (("sqlite3", "rosbags-v8"), "sqlite3", signal.SIGTERM, 2.0),
], ids=["mcap-sigint", "sqlite3-sigterm", "rosbags-v8-sqlite3-rate2"])
def test_replayed_bag_is_recorded_with_same_payloads_and_timing(
        tmp_path: Path, processes, source: tuple[str, str], storage: str, stop_signal: int,
        rate: float) -> None:
    src, out = tmp_path / "src", tmp_path / "rec"
    write_source_bag(src, *source)
    recorder = processes.node("clutch_twin.nodes.recorder", *recorder_args(out, storage))
    run_replay(processes, str(src), "--rate", str(rate))
    assert processes.interrupt(recorder, stop_signal) == 0, processes.log(recorder)

    assert (out / "metadata.yaml").is_file(), "the recorder did not close the bag"
    assert f"storage_identifier: {storage}" in (out / "metadata.yaml").read_text()
    assert not list(tmp_path.glob(".rec.partial-*"))
    source, recorded = read_raw(src), read_raw(out)
    # besides the replayed topics, the recorder records /diagnostics (its own health here)
    assert recorded.pop("/diagnostics")
    assert sorted(recorded) == sorted(source)
    for topic, msgs in source.items():
        assert [raw for _, raw in recorded[topic]] == [raw for _, raw in msgs], topic
    # timing: receive times against the bag's log times / rate, constant latency removed
    src_t = np.array([t for m in source.values() for t, _ in m], dtype=np.int64)
    rec_t = np.array([t for m in recorded.values() for t, _ in m], dtype=np.int64)
    src_rel = (src_t - src_t.min()) / rate
    rec_rel = rec_t - rec_t.min()
    err = (rec_rel - src_rel) - np.median(rec_rel - src_rel)
    # the typical message within 2 ms; single late ones are the machine's load (other
    # tests share the 2 cores), their figures are in benchmarks/ros_endpoint_cost.py
    assert np.median(np.abs(err)) < 2e6, f"timing errors [ns]: {np.sort(np.abs(err))}"
    span = (src_t.max() - src_t.min()) / rate
    assert abs((rec_t.max() - rec_t.min()) - span) < 0.2 * span, "playback rate not kept"


def test_topics_and_remap_select_and_rename_replayed_topics(tmp_path: Path, processes) -> None:
    src, out = tmp_path / "src", tmp_path / "rec"
    write_source_bag(src)
    new_valve = "/bench/valve/k9/command"  # not a table topic: the recorder discovers it
    recorder = processes.node("clutch_twin.nodes.recorder", *recorder_args(out))
    run_replay(processes, str(src), "--topics", "sensors/pressure/k1", VALVE,
               "--remap", f"valve/k1/command:={new_valve}", "--clock", "--clock-rate", "50")
    assert processes.interrupt(recorder) == 0, processes.log(recorder)

    source, recorded = read_raw(src), read_raw(out)
    assert sorted(recorded) == sorted(["/clock", "/diagnostics", PRESSURE, new_valve])
    assert [r for _, r in recorded[new_valve]] == [r for _, r in source[VALVE]]
    assert [r for _, r in recorded[PRESSURE]] == [r for _, r in source[PRESSURE]]
    clock = [M.decode_clock(r) for _, r in recorded["/clock"]]
    assert clock == sorted(clock)
    assert T0 <= clock[0] and clock[-1] <= T0 + 1_000_000_000


def test_recorder_closes_bag_on_sigint_while_messages_arrive(tmp_path: Path, processes) -> None:
    src, out = tmp_path / "src", tmp_path / "rec"
    write_source_bag(src)
    recorder = processes.node("clutch_twin.nodes.recorder", *recorder_args(out))
    replay = processes.start(["python", "-m", "clutch_twin.cli", "replay", str(src), "--loop",
                              "--wait-for-subscribers", "20"], "replay")
    # let it record while the replayer loops, then stop the recorder mid-stream (a loaded
    # machine takes seconds to start a process: wait until the recorder is up first)
    assert wait_until(lambda: "recording " in processes.log(recorder), 60.0), \
        processes.log(recorder)
    assert not wait_until(lambda: replay.poll() is not None, 4.0), processes.log(replay)
    assert processes.interrupt(recorder) == 0, processes.log(recorder)
    recorded = read_raw(out)
    assert recorded[PRESSURE], "nothing recorded"
    assert "recorded" in processes.log(recorder)


@pytest.mark.parametrize(("make", "reason"), [
    (lambda p: None, "no such bag"),
    (lambda p: p.mkdir(), "metadata.yaml is missing"),
    (lambda p: p.write_text("not a bag"), "not a rosbag2 bag"),
])
def test_replay_of_a_bad_bag_exits_2_naming_the_file(tmp_path: Path, capsys, make,
                                                     reason: str) -> None:
    bag = tmp_path / "broken"
    make(bag)
    assert cli_main(["replay", str(bag)]) == 2
    err = capsys.readouterr().err
    assert str(bag) in err and reason in err


def test_replay_of_an_unknown_topic_exits_2_listing_the_bag_topics(tmp_path: Path,
                                                                   capsys) -> None:
    src = tmp_path / "src"
    write_source_bag(src)
    assert cli_main(["replay", str(src), "--topics", "/bench/nope"]) == 2
    err = capsys.readouterr().err
    assert "/bench/nope" in err and PRESSURE in err
