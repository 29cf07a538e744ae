"""``clutch-twin view --foxglove``: a Foxglove WebSocket client sees the live bench.

The client is written here on the protocol (websocket-client, subprotocol
``foxglove.sdk.v1``): it reads the advertised channels, subscribes to
``/bench/truth/joint_states`` and decodes the CDR payloads it gets with the
project's own decoder.  Bench and view as in test_view_browser.py.
"""
from __future__ import annotations

import json
import re
import struct
import time
from pathlib import Path

from clutch_twin.bag.messages import decode_joint_state
from rosutil import Processes, wait_until
from test_view_browser import WAIT, start_bench, start_view


def test_foxglove_client_gets_the_bench_topics_as_ros2_cdr(processes: Processes,
                                                          tmp_path: Path) -> None:
    import websocket

    bench = start_bench(processes, tmp_path, 4.0)
    view, url, _ = start_view(bench, "--foxglove", "--foxglove-port", "0")
    assert wait_until(lambda: "Foxglove WebSocket on" in bench.log(view), WAIT)
    port = int(re.search(r"Foxglove WebSocket on ws://127\.0\.0\.1:(\d+)",
                         bench.log(view)).group(1))
    ws = websocket.create_connection(f"ws://127.0.0.1:{port}", timeout=WAIT,
                                     subprotocols=["foxglove.sdk.v1"])
    try:
        channels: dict[str, dict] = {}
        deadline = time.monotonic() + WAIT
        while "/bench/truth/joint_states" not in channels and time.monotonic() < deadline:
            msg = ws.recv()
            if isinstance(msg, str):
                data = json.loads(msg)
                if data.get("op") == "advertise":
                    channels.update({c["topic"]: c for c in data["channels"]})
        channel = channels["/bench/truth/joint_states"]
        assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg"
        assert channel["schemaName"] == "sensor_msgs/msg/JointState"
        assert channel["schema"].startswith("std_msgs/Header header\nstring[] name")
        assert {"/bench/sensors/pressure/k1", "/bench/sensors/torque_speed/input"} <= set(channels)
        ws.send(json.dumps({"op": "subscribe",
                            "subscriptions": [{"id": 7, "channelId": channel["id"]}]}))
        stamps = []
        deadline = time.monotonic() + WAIT
        while len(stamps) < 600 and time.monotonic() < deadline:
            msg = ws.recv()
            if isinstance(msg, bytes) and msg[0] == 0x01:
                sub_id, _ = struct.unpack_from("<IQ", msg, 1)
                assert sub_id == 7
                stamp, names, _, velocity, _ = decode_joint_state(msg[13:])
                assert names[:4] == ["motor", "input_shaft", "output_shaft", "brake"]
                stamps.append(stamp)
        assert len(stamps) == 600, bench.log(view)
        # once subscribed (the view switches within its 1 s discovery period), every
        # message at 1 kHz, not the 50 Hz display sampling
        periods = sorted(b - a for a, b in zip(stamps[-300:], stamps[-299:]))
        assert periods[len(periods) // 2] == 1_000_000, periods   # ns: the device period
    finally:
        ws.close()


def test_foxglove_port_in_use_exits_2_naming_it(capsys) -> None:
    import socket

    from clutch_twin.cli import main

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["view", "--port", "0", "--foxglove", "--foxglove-port", str(port)]) == 2
    assert f"cannot serve Foxglove on 127.0.0.1:{port}" in capsys.readouterr().err
