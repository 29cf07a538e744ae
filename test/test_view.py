"""``clutch-twin view`` without a browser: panels per bench, decimation, state, bag, HTTP, auth.

The server runs in this process on 127.0.0.1 (port 0) with a model fed by the
test and a recording command function in place of the ROS node; the browser
and the DDS bench are in test_view_browser.py.
"""
from __future__ import annotations

import http.client
import json
import re
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Iterator

import pytest

from clutch_twin.bag.topics import (
    BOOL_TYPE, FLOAT64_TYPE, FLUID_PRESSURE_TYPE, JOINT_STATE_TYPE, STATUS_TYPE,
    TEMPERATURE_TYPE)
from clutch_twin.cli import main
from clutch_twin.view.bagsource import decimate, load_bag
from clutch_twin.view.panels import (
    DIAGNOSTIC_ARRAY_TYPE, IMU_TYPE, WRENCH_TYPE, BenchState, ViewModel, signal_spec)
from clutch_twin.view.server import Hub, ViewServer, bind_warning, static_file

REPO = Path(__file__).resolve().parent.parent
STATIC = REPO / "clutch_twin" / "view" / "static"
PROGRAM = """\
name: short
description: spin up, engage k1
steps:
  - name: spin up
    set: {motor_speed: 104.72, brake_current: 0.0, valve: {k1: 0.0}}
    wait: {time: 0.5}
  - name: engage k1
    set: {valve: {k1: 1.0}, brake_current: 0.1973}
    wait: {time: 0.7}
"""


# ------------------------------------------------------------------ panels


@pytest.mark.parametrize(("rel", "msgtype", "field", "panel", "unit", "label"), [
    ("sensors/torque_speed/input", JOINT_STATE_TYPE, "velocity/input_shaft",
     "sensors/torque_speed#velocity", "rad/s", "input_shaft"),
    ("sensors/torque_speed/output", JOINT_STATE_TYPE, "effort/output_shaft",
     "sensors/torque_speed#effort", "N·m", "output_shaft"),
    ("truth/joint_states", JOINT_STATE_TYPE, "effort/k1", "truth/joint_states#effort", "N·m",
     "k1"),
    ("truth/plates/k1", JOINT_STATE_TYPE, "position/gap_1", "truth/plates/k1#position", "m",
     "gap_1"),
    ("truth/plates/k1", JOINT_STATE_TYPE, "effort/piston", "truth/plates/k1#effort", "N",
     "piston"),
    ("sensors/pressure/k2", FLUID_PRESSURE_TYPE, "fluid_pressure", "pressure", "Pa",
     "sensors/pressure/k2"),
    ("truth/temperature/k1", TEMPERATURE_TYPE, "temperature", "temperature", "°C",
     "truth/temperature/k1"),
    ("valve/k2/command", FLOAT64_TYPE, "data", "valve_commands", "-", "k2"),
    ("actuator/k1/command", FLOAT64_TYPE, "data", "actuator_commands", "-", "k1"),
    ("load_motor/torque_command", FLOAT64_TYPE, "data", "load_motor/torque_command", "N·m",
     "value"),
    ("brake/current_command", FLOAT64_TYPE, "data", "brake/current_command", "A", "value"),
    ("sensors/clamp_load/k1", WRENCH_TYPE, "wrench.force.z", "clamp_load", "N", "k1"),
    ("sensors/acceleration/housing", IMU_TYPE, "linear_acceleration.y",
     "sensors/acceleration/housing", "m/s²", "y"),
    ("custom/signal", "my_msgs/msg/Thing", "gain", "custom/signal", "", "gain"),
])
def test_signals_go_on_panels_chosen_from_topic_and_type(rel: str, msgtype: str, field: str,
                                                         panel: str, unit: str,
                                                         label: str) -> None:
    spec = signal_spec(rel, msgtype, field)
    assert spec is not None
    assert (spec.panel.id, spec.panel.unit, spec.label) == (panel, unit, label)


@pytest.mark.parametrize(("rel", "msgtype", "field"), [
    ("estop", BOOL_TYPE, "data"),
    ("controller/status", STATUS_TYPE, "level"),
    ("/diagnostics", DIAGNOSTIC_ARRAY_TYPE, "header.seq"),
    ("internal/clamp_force", JOINT_STATE_TYPE, "effort/k1"),
    ("truth/joint_states", JOINT_STATE_TYPE, "position/motor"),
    ("sensors/clamp_load/k1", WRENCH_TYPE, "wrench.force.x"),
    ("sensors/acceleration/housing", IMU_TYPE, "orientation.w"),
    ("sensors/pressure/k1", FLUID_PRESSURE_TYPE, "variance"),
])
def test_state_internal_and_unbounded_signals_are_not_charted(rel: str, msgtype: str,
                                                              field: str) -> None:
    assert signal_spec(rel, msgtype, field) is None


def test_model_keeps_at_most_rate_samples_per_second_and_the_window() -> None:
    model = ViewModel(window=2.0, rate=50.0)
    for i in range(5000):   # 5 s at 1 kHz
        model.add("/bench/truth/pressure/k1", FLUID_PRESSURE_TYPE, 100.0 + i * 1e-3,
                  {"fluid_pressure": float(i)}, True)
    with model.lock:
        update = model.take_update_locked(105.0)
        snapshot = model.snapshot_locked(105.0)
    t, v = update["points"]["/bench/truth/pressure/k1:fluid_pressure"]
    assert 245 <= len(t) <= 251   # 50 Hz of 5 s
    assert all(0.0199 <= b - a <= 0.0211 for a, b in zip(t, t[1:]))
    assert [p["id"] for p in update["panels"]] == ["pressure"]
    hist_t, _ = snapshot["points"]["/bench/truth/pressure/k1:fluid_pressure"]
    assert len(hist_t) == 101 and hist_t[-1] == t[-1]   # the window: 2 s at 50 Hz
    with model.lock:
        assert model.take_update_locked(106.0) is None   # nothing new


def test_snapshot_and_updates_give_a_new_page_every_sample_once() -> None:
    model = ViewModel(window=10.0, rate=50.0)
    sid = "/bench/valve/k1/command:data"
    page: list[float] | None = None   # a page that connects after the 13th sample
    for i in range(30):
        model.add("/bench/valve/k1/command", FLOAT64_TYPE, i * 0.1, {"data": float(i)}, False)
        if i == 12:
            with model.lock:
                page = list(model.snapshot_locked(1.2)["points"][sid][1])
        if i % 5 == 4:
            with model.lock:
                update = model.take_update_locked(i * 0.1)
            if page is not None:
                page += update["points"][sid][1]
    assert page == [float(i) for i in range(30)]


def test_every_program_state_reaches_the_page_in_order() -> None:
    model = ViewModel()
    for state in ("idle", "idle", "running", "running", "done"):
        model.on_status({"level": 0, "name": "p", "message": state, "hardware_id": "controller",
                         "values": {"step": "0", "state": state}}, 1.0)
    model.on_status({"level": 2, "name": "", "message": "aborted", "hardware_id": "drive_motor",
                     "values": {"state": "aborted", "reason": "watchdog"}}, 1.0)
    with model.lock:
        update = model.take_update_locked(2.0)
        assert model.take_update_locked(2.1) is None
    assert update["transitions"] == ["idle", "running", "done"]
    assert update["state"]["program"]["state"] == "done"
    assert update["state"]["trips"]["drive_motor"]["reason"] == "watchdog"


def test_bench_state_tells_program_status_from_device_trips_and_estop_release_clears_them(
) -> None:
    state = BenchState()
    state.on_status({"level": 0, "name": "engage", "message": "running",
                     "hardware_id": "controller",
                     "values": {"step": "1", "step_name": "engage k1", "state": "running",
                                "reason": ""}}, 1.0)
    state.on_status({"level": 2, "name": "", "message": "aborted",
                     "hardware_id": "clutch_plant",
                     "values": {"state": "aborted", "reason": "over-speed: input shaft at 210"}},
                    2.0)
    state.on_estop(True, 2.0)
    state.on_diagnostics([{"level": 1, "name": "solenoid_valve", "message": "overruns",
                           "hardware_id": "", "values": {"overruns": "3"}}], 2.5)
    d = state.as_dict()
    assert d["program"]["state"] == "running" and d["program"]["step_name"] == "engage k1"
    assert d["trips"] == {"clutch_plant": {"reason": "over-speed: input shaft at 210",
                                           "state": "aborted", "t": 2.0}}
    assert d["estop"] == {"active": True, "t": 2.0}
    assert d["diagnostics"]["solenoid_valve"]["values"] == {"overruns": "3"}
    state.on_estop(False, 3.0)
    assert state.as_dict()["trips"] == {}


def test_decimate_keeps_the_last_finite_sample_per_bin_and_at_most_max_points() -> None:
    import numpy as np

    t = np.arange(1000) * 1e-3
    v = np.arange(1000, dtype=float)
    v[999] = np.nan
    td, vd = decimate(t, v, 50.0, 10_000)
    assert len(td) == 50 and vd[0] == 19.0 and vd[-1] == 998.0
    td, vd = decimate(t, v, 1000.0, 100)
    assert len(td) <= 101 and td[0] == 0.0 and vd[-1] == 998.0


# ------------------------------------------------------------------ bag


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("view_bag")
    program = tmp / "short.yaml"
    program.write_text(PROGRAM)
    out = tmp / "run"
    assert main(["run", "--config", str(REPO / "config" / "single_clutch.yaml"), "--program",
                 str(program), "--out", str(out)]) == 0
    return out


def test_bag_payload_has_the_bench_panels_decimated_and_the_program_events(run_bag: Path) -> None:
    payload = load_bag(run_bag)
    assert 1.15 < payload["duration"] < 1.3
    panels = [p["id"] for p in payload["panels"]]
    assert panels[:2] == ["sensors/torque_speed#velocity", "truth/joint_states#velocity"]
    assert {"pressure", "temperature", "valve_commands", "brake/current_command"} <= set(panels)
    t, v = payload["points"]["/bench/truth/pressure/k1:fluid_pressure"]
    assert 55 <= len(t) <= 66 and t == sorted(t)   # 50 Hz of 1.2 s (from 1 kHz)
    assert max(v) > 0.9e6
    states = [e["data"]["values"]["state"] for e in payload["events"] if e["kind"] == "status"]
    assert states[0] == "running" and states[-1] == "done"
    json.dumps(payload, allow_nan=False)   # what the server sends


DRY_PROGRAM = """\
name: dry_short
description: a short launch of the dry-clutch rig
steps:
  - name: engage
    set:
      motor_speed: 1000.0
      actuator: {c1: {profile: exponential, closure: 0.4, tau: 0.2}}
    wait: {time: 0.6}
"""
DYNO_PROGRAM = """\
name: dyno_short
description: idle, then a short ramp of the centrifugal-clutch dynamometer
steps:
  - name: idle
    set: {motor_speed: 172.788, load_motor_torque: 2.2}
    wait: {time: 0.3}
  - name: ramp
    set: {motor_speed: {ramp_to: 420.97, duration: 0.3}}
    wait: {time: 0.3}
"""


@pytest.mark.parametrize(("config", "program", "own_panels"), [
    ("dry_clutch_rig.yaml", DRY_PROGRAM, {"clamp_load", "actuator_commands"}),
    ("centrifugal_dyno.yaml", DYNO_PROGRAM, {"load_motor/torque_command",
                                             "sensors/acceleration/vertical",
                                             "sensors/acceleration/horizontal"}),
], ids=["dry_clutch_rig", "centrifugal_dyno"])
def test_bags_of_the_in_process_benches_play_with_panels_of_their_own_topics(
        tmp_path: Path, config: str, program: str, own_panels: set[str]) -> None:
    # the dry rig and the dynamometer run in-process only: the view shows their bags
    (tmp_path / "p.yaml").write_text(program)
    out = tmp_path / "run"
    assert main(["run", "--config", str(REPO / "config" / config), "--program",
                 str(tmp_path / "p.yaml"), "--out", str(out)]) == 0
    payload = load_bag(out)
    panels = {p["id"] for p in payload["panels"]}
    assert own_panels | {"sensors/torque_speed#velocity", "truth/joint_states#velocity"} \
        <= panels, panels
    assert "pressure" not in panels and "valve_commands" not in panels   # no wet packs
    for panel in payload["panels"]:
        if panel["id"] in own_panels:   # every line of the bench's own panels has samples
            assert all(payload["points"][s["id"]][0] for s in panel["series"]), panel
    states = [e["data"]["values"]["state"] for e in payload["events"] if e["kind"] == "status"]
    assert states[-1] == "done"


def test_bag_state_events_carry_trips_estop_and_diagnostics(tmp_path: Path) -> None:
    from clutch_twin.bag.messages import encode_bool, encode_status
    from clutch_twin.bag.writer import BagWriter, default_typestore

    ts = default_typestore()
    DA, DS, KV, Header, Time = (ts.types[n] for n in (
        "diagnostic_msgs/msg/DiagnosticArray", "diagnostic_msgs/msg/DiagnosticStatus",
        "diagnostic_msgs/msg/KeyValue", "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    t0 = 1_000_000_000_000
    with BagWriter(tmp_path / "bag") as bag:
        status = bag.add_topic("/bench/controller/status", STATUS_TYPE)
        estop = bag.add_topic("/bench/estop", BOOL_TYPE)
        diag = bag.add_topic("/diagnostics", DIAGNOSTIC_ARRAY_TYPE)
        bag.write(status, t0 + 100_000_000, encode_status(
            "", 2, "aborted", "powder_brake", {"state": "aborted",
                                               "reason": "brake slip power 9 kW"}))
        bag.write(estop, t0 + 110_000_000, encode_bool(True))
        msg = DA(header=Header(stamp=Time(sec=1000, nanosec=500_000_000), frame_id=""),
                 status=[DS(level=2, name="powder_brake", message="tripped",
                            hardware_id="powder_brake",
                            values=[KV(key="slip_power", value="9000")])])
        bag.write(diag, t0 + 500_000_000, ts.serialize_cdr(msg, DIAGNOSTIC_ARRAY_TYPE))
    payload = load_bag(tmp_path / "bag")
    kinds = [(e["t"], e["kind"]) for e in payload["events"]]
    assert kinds == [(0.0, "status"), (0.01, "estop"), (0.4, "diagnostics")]
    assert payload["events"][0]["data"]["hardware_id"] == "powder_brake"
    assert payload["events"][1]["data"] is True
    assert payload["events"][2]["data"] == [{"level": 2, "name": "powder_brake",
                                             "message": "tripped",
                                             "hardware_id": "powder_brake",
                                             "values": {"slip_power": "9000"}}]
    assert payload["panels"] == []


def test_the_bind_warning_is_printed_before_the_view_serves(run_bag: Path, capsys,
                                                           monkeypatch) -> None:
    import argparse

    from clutch_twin.view import server

    # the tests serve on loopback only: stand in a warning for 127.0.0.1
    warned: list[tuple[str, bool]] = []

    def warning(host: str, commands: bool = False) -> str:
        warned.append((host, commands))
        return f"WARNING: serving on {host} (test)"
    monkeypatch.setattr(server, "bind_warning", warning)
    parser = argparse.ArgumentParser()
    server.add_view_parser(parser.add_subparsers())
    args = parser.parse_args(["view", "--bag", str(run_bag), "--port", "0"])
    stop = threading.Event()
    assert server.run_view(args, ready=lambda _: stop.set(), stop=stop) == 0
    captured = capsys.readouterr()
    assert warned == [("127.0.0.1", False)]
    assert "clutch-twin view: WARNING: serving on 127.0.0.1 (test)" in captured.err
    assert "serving http://127.0.0.1:" in captured.out


def test_view_of_a_missing_bag_exits_2_naming_it(tmp_path: Path, capsys) -> None:
    assert main(["view", "--bag", str(tmp_path / "nope")]) == 2
    assert "nope: no such bag" in capsys.readouterr().err


@pytest.mark.parametrize(("args", "message"), [
    (["--port", "70000"], "--port 70000: must be 0..65535"),
    (["--foxglove-port", "-1"], "--foxglove-port -1: must be 0..65535"),
    (["--rate", "0"], "--rate 0.0: must be in (0, 1000] Hz"),
    (["--bag", "b", "--allow-commands"], "--allow-commands and --foxglove need a live bench"),
    (["--bag", "b", "--foxglove"], "--allow-commands and --foxglove need a live bench"),
    (["--namespace", "bench"], "must be absolute"),
])
def test_view_refuses_bad_options_with_exit_2(args: list[str], message: str, capsys) -> None:
    assert main(["view", *args]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(("host", "warned"), [
    ("127.0.0.1", False), ("localhost", False), ("::1", False), ("127.0.0.2", False),
    ("0.0.0.0", True), ("192.0.2.10", True), ("bench-pc.example", True),
])
def test_only_a_non_loopback_bind_address_is_warned_about(host: str, warned: bool) -> None:
    warning = bind_warning(host)
    assert (warning is not None) == warned
    if warned:
        assert warning.startswith(f"WARNING: serving on {host}")


# ------------------------------------------------------------------ server


class Served:
    def __init__(self, allow: bool) -> None:
        self.model = ViewModel(window=5.0, rate=50.0)
        self.calls: list[str] = []
        self.hub = Hub(self.model, time.time, period=0.02)
        self.server = ViewServer(("127.0.0.1", 0), mode="live", meta={"namespace": "/bench"},
                                 hub=self.hub, command=self.command, allow_commands=allow,
                                 token="s3cret" if allow else None)
        self.hub.start()
        self.thread = threading.Thread(target=self.server.serve_forever,
                                       kwargs={"poll_interval": 0.05}, daemon=True)
        self.thread.start()

    def command(self, action: str) -> tuple[bool, str]:
        self.calls.append(action)
        return True, f"{action} done"

    def request(self, method: str, path: str, body: Any = None,
                headers: dict[str, str] | None = None) -> tuple[int, dict[str, str], bytes]:
        conn = http.client.HTTPConnection("127.0.0.1", self.server.port, timeout=10)
        try:
            conn.request(method, path, body=json.dumps(body) if body is not None else None,
                         headers=headers or {})
            r = conn.getresponse()
            return r.status, dict(r.getheaders()), r.read()
        finally:
            conn.close()

    def close(self) -> None:
        self.hub.stop()
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def served() -> Iterator[Served]:
    s = Served(allow=True)
    try:
        yield s
    finally:
        s.close()


@pytest.fixture
def read_only() -> Iterator[Served]:
    s = Served(allow=False)
    try:
        yield s
    finally:
        s.close()


def test_page_and_assets_are_served_from_the_package(served: Served) -> None:
    status, headers, body = served.request("GET", "/")
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    assert b'src="/static/view.js"' in body and b'href="/static/view.css"' in body
    for name, ctype in (("view.js", "text/javascript"), ("view.css", "text/css")):
        status, headers, body = served.request("GET", f"/static/{name}")
        assert status == 200 and headers["Content-Type"].startswith(ctype)
        assert body == (STATIC / name).read_bytes()
    assert served.request("GET", "/static/../server.py")[0] == 404
    assert served.request("GET", "/static/nope.js")[0] == 404
    status, _, body = served.request("GET", "/api/meta")
    assert json.loads(body) == {"namespace": "/bench", "mode": "live", "commands": True}


def test_the_page_loads_nothing_from_outside_the_server() -> None:
    for path in STATIC.iterdir():
        text = path.read_text()
        assert not re.search(r"(https?:)?//[a-z0-9.-]+\.[a-z]{2,}", text, re.I), path.name
        assert static_file(path.name) == path.read_bytes()


@pytest.mark.parametrize(("headers", "status", "logged"), [
    ({}, 401, "no token"),
    ({"Authorization": "Bearer wrong"}, 401, "wrong token"),
    ({"Authorization": "s3cret"}, 401, "no token"),
], ids=["no-token", "wrong-token", "not-bearer"])
def test_commands_without_the_token_are_refused_and_logged(served: Served, capsys,
                                                           headers: dict[str, str],
                                                           status: int, logged: str) -> None:
    code, _, body = served.request("POST", "/api/command", {"action": "estop"}, headers)
    assert code == status and json.loads(body)["ok"] is False
    assert served.calls == [] and served.server.rejected == 1
    assert f"rejected command 'estop' from 127.0.0.1: {logged}" in capsys.readouterr().err


def test_a_command_with_the_token_is_carried_out_and_logged(served: Served, capsys) -> None:
    auth = {"Authorization": "Bearer s3cret", "Content-Type": "application/json"}
    code, _, body = served.request("POST", "/api/command", {"action": "estop"}, auth)
    assert code == 200 and json.loads(body) == {"ok": True, "message": "estop done"}
    assert served.request("POST", "/api/command", {"action": "reboot"}, auth)[0] == 400
    assert served.calls == ["estop"]
    err = capsys.readouterr().err
    assert "command estop from 127.0.0.1: estop done" in err
    assert "rejected command 'reboot'" in err


def test_commands_are_refused_unless_allowed(read_only: Served, capsys) -> None:
    code, _, body = read_only.request("POST", "/api/command", {"action": "start"},
                                      {"Authorization": "Bearer anything"})
    assert code == 403 and "--allow-commands" in json.loads(body)["message"]
    assert read_only.calls == []
    assert "rejected command 'start' from 127.0.0.1: commands are disabled" in \
        capsys.readouterr().err


@pytest.mark.parametrize("headers", [
    {"Host": "evil.example:80"},
    {"Origin": "http://evil.example"},
], ids=["host", "origin"])
def test_requests_for_another_host_or_from_another_origin_are_refused(
        served: Served, headers: dict[str, str], capsys) -> None:
    headers = {"Authorization": "Bearer s3cret", **headers}
    assert served.request("POST", "/api/command", {"action": "estop"}, headers)[0] == 421
    assert served.request("GET", "/api/meta", None, headers)[0] == 421
    assert served.calls == []
    assert "not this server" in capsys.readouterr().err


def test_event_stream_sends_a_snapshot_then_new_samples(served: Served) -> None:
    served.model.add("/bench/sensors/pressure/k1", FLUID_PRESSURE_TYPE, 10.0,
                     {"fluid_pressure": 1.0}, True)
    conn = http.client.HTTPConnection("127.0.0.1", served.server.port, timeout=10)
    try:
        conn.request("GET", "/api/events")
        r = conn.getresponse()
        assert r.status == 200 and r.getheader("Content-Type") == "text/event-stream"

        def next_event() -> dict[str, Any]:
            while True:
                line = r.fp.readline()
                if line.startswith(b"data: "):
                    return json.loads(line[len(b"data: "):])

        first = next_event()
        assert [p["id"] for p in first["panels"]] == ["pressure"]
        served.model.add("/bench/sensors/pressure/k1", FLUID_PRESSURE_TYPE, 10.1,
                         {"fluid_pressure": 2.0}, True)
        served.model.on_estop(True, 10.1)
        sid = "/bench/sensors/pressure/k1:fluid_pressure"
        points = first["points"].get(sid, [[], []])[1]
        state = None
        for _ in range(10):   # the hub may split the news over several events
            update = next_event()
            points += update.get("points", {}).get(sid, [[], []])[1]
            state = update.get("state", state)
            if state is not None and len(points) >= 2:
                break
        assert points == [1.0, 2.0] and state["estop"]["active"] is True
    finally:
        conn.close()


def test_without_a_page_the_hub_encodes_nothing_and_a_page_gets_the_samples_once() -> None:
    model = ViewModel(window=5.0, rate=50.0)
    hub = Hub(model, time.time)
    sid = "/bench/sensors/pressure/k1:fluid_pressure"
    model.add("/bench/sensors/pressure/k1", FLUID_PRESSURE_TYPE, 10.0, {"fluid_pressure": 1.0},
              True)
    model.on_estop(True, 10.0)
    hub.step()
    assert hub.sent == 0
    q, first = hub.register()
    snapshot = json.loads(first[len(b"data: "):])
    assert snapshot["points"][sid] == [[10.0], [1.0]]
    assert snapshot["state"]["estop"]["active"] is True
    hub.step()
    assert hub.sent == 0 and q.empty()          # nothing new since the snapshot
    model.add("/bench/sensors/pressure/k1", FLUID_PRESSURE_TYPE, 10.1, {"fluid_pressure": 2.0},
              True)
    hub.step()
    update = json.loads(q.get_nowait()[len(b"data: "):])
    assert update["points"] == {sid: [[10.1], [2.0]]} and "panels" not in update


def test_stats_are_served_only_when_the_subscriber_gives_them() -> None:
    counters = {"taken": 3, "published": {"/bench/truth/joint_states": 60}, "topics": 1}
    with_stats = ViewServer(("127.0.0.1", 0), mode="live", meta={}, stats=lambda: counters)
    without = ViewServer(("127.0.0.1", 0), mode="bag", meta={}, bag_json=b"{}")
    threads = [threading.Thread(target=s.serve_forever, kwargs={"poll_interval": 0.05},
                                daemon=True) for s in (with_stats, without)]
    for t in threads:
        t.start()
    try:
        for server, status in ((with_stats, 200), (without, 404)):
            conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
            conn.request("GET", "/api/stats")
            r = conn.getresponse()
            body = json.loads(r.read())
            conn.close()
            assert r.status == status
            if status == 200:
                assert body == counters
    finally:
        for server in (with_stats, without):
            server.shutdown()
            server.server_close()


def test_install_carries_the_page(tmp_path: Path) -> None:
    subprocess.run([sys.executable, "setup.py", "-q", "egg_info", "--egg-base", str(tmp_path)],
                   cwd=REPO, check=True, capture_output=True)
    sources = (next(tmp_path.glob("*.egg-info")) / "SOURCES.txt").read_text().split()
    for name in ("index.html", "view.js", "view.css"):
        assert f"clutch_twin/view/static/{name}" in sources
