"""``clutch-twin view`` in a real browser: Debian's headless Chromium driven by selenium.

A composed bench (every device and the controller in one process, program not
started) and the view run as processes on the test's own ROS domain with
localhost-only discovery (DESIGN §5); the page is opened in Chromium (the
distribution's ``chromium`` and ``chromium-driver``, no browser download).
The page's ``window.viewStats`` says what it received and drew.  Screenshots
are kept in the test's tmp_path and, when ``CLUTCH_TWIN_ARTIFACTS`` is set,
copied there.  Waits are bounded and generous (a loaded 2-core machine).
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any, Iterator

import pytest

from rosutil import REPO, Processes, ros_context, wait_until

CONFIG = REPO / "config" / "single_clutch.yaml"
DEVICES_AND_CONTROLLER = ("solenoid_valve,drive_motor,clutch_plant,powder_brake,"
                          "torque_speed_sensor,pressure_sensor,temperature_sensor,controller")
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
WAIT = 60.0  # s; bounded, generous: the machine is shared
PROGRAM = """\
name: view_test
description: spin up, engage k1 against the brake load, hold (test of the bench view)
limits:
  max_plate_temperature: 350.0
steps:
  - name: spin up
    set: {motor_speed: 104.72, brake_current: 0.0, valve: {k1: 0.0}}
    wait: {time: 1.0}
  - name: engage k1
    set: {valve: {k1: 1.0}, brake_current: 0.1973}
    wait: {time: %(hold)s}
"""


def keep_artifact(path: Path) -> None:
    """Copy ``path`` to ``$CLUTCH_TWIN_ARTIFACTS`` when that is set."""
    target = os.environ.get("CLUTCH_TWIN_ARTIFACTS")
    if target:
        Path(target).mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, Path(target) / path.name)


@contextlib.contextmanager
def chromium(tmp_path: Path) -> Iterator[Any]:
    """A headless Chromium (selenium), fresh profile, no network beyond the page."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    profile = tempfile.mkdtemp(prefix="chromium-", dir=tmp_path)
    for arg in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
                "--window-size=1400,1050"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(WAIT)
    driver.set_script_timeout(WAIT)
    try:
        yield driver
    finally:
        driver.quit()


def page_until(driver: Any, script: str, timeout: float = WAIT, what: str = "") -> Any:
    """Evaluate ``return <script>`` until truthy (bounded); its value."""
    from selenium.webdriver.support.ui import WebDriverWait

    try:
        return WebDriverWait(driver, timeout, poll_frequency=0.1).until(
            lambda d: d.execute_script(f"return {script}"))
    except Exception:
        stats = driver.execute_script(
            "return JSON.stringify(Object.assign({}, window.viewStats || {}, {latencies: "
            "(window.viewStats || {latencies: []}).latencies.length}))")
        raise AssertionError(f"page never showed {what or script} within {timeout:g} s; "
                             f"viewStats {stats}") from None


def screenshot(driver: Any, tmp_path: Path, name: str) -> Path:
    path = tmp_path / name
    driver.save_screenshot(str(path))
    keep_artifact(path)
    return path


def start_view(processes: Processes, *args: str) -> tuple[Any, str, str | None]:
    """``clutch-twin view --port 0 ARGS``: (process, base URL, token or None)."""
    proc = processes.start(["python", "-m", "clutch_twin.cli", "view", "--port", "0", *args],
                           name="view")
    found: dict[str, str] = {}

    def up() -> bool:
        log = processes.log(proc)
        m = re.search(r"serving (http://127\.0\.0\.1:\d+/)", log)
        if m:
            found["url"] = m.group(1)
            t = re.search(r"token (\S+)", log)
            if t:
                found["token"] = t.group(1)
            return "commands" in log
        return proc.poll() is not None

    assert wait_until(up, WAIT), processes.log(proc)
    assert "url" in found, processes.log(proc)
    return proc, found["url"], found.get("token")


def post_command(url: str, action: str, token: str | None) -> tuple[int, dict[str, Any]]:
    headers = {"Content-Type": "application/json"}
    if token is not None:
        headers["Authorization"] = f"Bearer {token}"
    req = urllib.request.Request(url + "api/command", data=json.dumps({"action": action}).encode(),
                                 headers=headers, method="POST")
    try:
        with urllib.request.urlopen(req, timeout=WAIT) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def start_bench(processes: Processes, tmp_path: Path, hold: float) -> Processes:
    """A composed bench whose controller waits for the start service (program: PROGRAM)."""
    program = tmp_path / "view_test.yaml"
    program.write_text(PROGRAM % {"hold": hold})
    params = {"controller": {"program": str(program), "autostart": False}}
    processes.start(["python", "-m", "clutch_twin.launcher", "composed", "--config",
                     str(CONFIG), "--nodes", DEVICES_AND_CONTROLLER, "--params",
                     json.dumps(params)], name="bench")
    return processes


@pytest.fixture
def bench(processes: Processes, tmp_path: Path) -> Processes:
    """The bench of :func:`start_bench`, its program ending 4 s after the engagement."""
    return start_bench(processes, tmp_path, 4.0)


class Probe:
    """The test's own node: the valve commands (every one), truth pressure and motor torque.

    The 1 kHz truth topics are sampled (the newest message every 10 ms, as the
    view does) so that the probe does not load the machine.
    """

    def __init__(self, context: Any) -> None:
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import FluidPressure, JointState
        from std_msgs.msg import Float64

        from clutch_twin.view.live import SAMPLE_QOS, _Polled

        self.node = rclpy.create_node("view_test_probe", context=context, namespace="/bench")
        group = _Polled()
        every = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.subs = {
            "valve": self.node.create_subscription(Float64, "valve/k1/command", print, every,
                                                   raw=True, callback_group=group),
            "pressure": self.node.create_subscription(FluidPressure, "truth/pressure/k1", print,
                                                      SAMPLE_QOS, raw=True, callback_group=group),
            "motor": self.node.create_subscription(JointState, "truth/joint_states", print,
                                                   SAMPLE_QOS, raw=True, callback_group=group),
        }
        self.valve: list[float] = []
        self.pressure: list[float] = []
        self.motor: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)
        self._thread.start()

    def _take(self, name: str) -> list[bytes]:
        sub, out = self.subs[name], []
        while True:
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, True)
            if got is None:
                return out
            out.append(got[0])

    def _poll(self) -> None:
        from clutch_twin.bag.messages import (
            decode_float64, decode_fluid_pressure, decode_joint_state)

        while not self._stop.wait(0.01):
            self.valve += [decode_float64(raw) for raw in self._take("valve")]
            for raw in self._take("pressure")[-1:]:
                self.pressure.append(decode_fluid_pressure(raw)[1])
            for raw in self._take("motor")[-1:]:
                _, names, _, _, effort = decode_joint_state(raw)
                self.motor.append(effort[names.index("motor")])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.node.destroy_node()


def test_live_page_charts_the_bench_and_follows_the_program_idle_running_done(
        bench: Processes, tmp_path: Path) -> None:
    view, url, token = start_view(bench, "--allow-commands")
    assert token is not None
    with chromium(tmp_path) as driver:
        driver.get(url + "#token=" + token)
        page_until(driver, "window.viewStats.state === 'idle'", what="program state idle")
        page_until(driver, "window.viewStats.panels >= 5 && window.viewStats.samples > 500",
                   what="charts receiving data")
        panels = driver.execute_script(
            "return [...document.querySelectorAll('.chart')].map(e => e.dataset.panel)")
        for panel in ("sensors/torque_speed#velocity", "sensors/torque_speed#effort",
                      "truth/joint_states#velocity", "pressure", "temperature"):
            assert panel in panels, panels
        # without the token (or with a wrong one) the request is refused, and logged
        assert post_command(url, "start", None)[0] == 401
        assert post_command(url, "start", token + "x")[0] == 401
        assert wait_until(lambda: bench.log(view).count("rejected command 'start'") == 2, 10)
        time.sleep(0.5)
        assert driver.execute_script("return window.viewStats.state") == "idle"
        # the operator starts the program from the page
        driver.find_element("id", "btn-start").click()
        page_until(driver, "window.viewStats.state === 'running'", what="state running")
        page_until(driver, "window.viewStats.lastCommand && window.viewStats.lastCommand.ok",
                   what="start accepted")
        assert "command start from 127.0.0.1" in bench.log(view)
        page_until(driver, "document.querySelector('[data-panel=valve_commands]') !== null",
                   what="the valve command chart")
        time.sleep(1.5)   # into the engagement: pressure up, the charts moving
        running = screenshot(driver, tmp_path, "view_live_running.png")
        # every chart has samples; those of the periodic topics (sensors, truth) recent ones
        counts = driver.execute_script(
            "const now = Date.now() / 1000, out = {};"
            "for (const ch of document.querySelectorAll('.chart'))"
            "  out[ch.dataset.panel] = [0, 0];"
            "for (const s of window.viewSeries.values()) if (s.chart) {"
            "  const c = out[s.chart.panel.id]; c[0] += s.t.length;"
            "  c[1] += s.t.filter(t => t > now - 3).length; }"
            "return out;")
        assert counts and all(n > 0 for n, _ in counts.values()), counts
        periodic = {k: v for k, v in counts.items() if k.startswith(("sensors/", "truth/"))
                    or k in ("pressure", "temperature")}
        assert len(periodic) >= 5 and all(r > 0 for _, r in periodic.values()), counts
        page_until(driver, "window.viewStats.state === 'done'", what="state done")
        assert driver.execute_script("return window.viewStats.transitions") == \
            ["idle", "running", "done"]
        stats = driver.execute_script("return window.viewStats")
        assert stats["draws"] > 20 and stats["samples"] > 2000 and stats["latencies"]
        screenshot(driver, tmp_path, "view_live_done.png")
    assert running.stat().st_size > 10_000


def test_estop_button_drains_every_valve_and_removes_the_motor_torque(
        processes: Processes, ros_domain: int, tmp_path: Path) -> None:
    bench = start_bench(processes, tmp_path, 30.0)   # the estop ends the program
    view, url, token = start_view(bench, "--allow-commands")
    with ros_context(ros_domain) as context, chromium(tmp_path) as driver:
        probe = Probe(context)
        try:
            driver.get(url + "#token=" + token)
            page_until(driver, "window.viewStats.state === 'idle'", what="program state idle")
            driver.find_element("id", "btn-start").click()
            page_until(driver, "window.viewStats.state === 'running'", what="state running")
            assert wait_until(lambda: probe.pressure and probe.pressure[-1] > 0.9e6
                              and probe.motor and probe.motor[-1] > 50.0, WAIT), \
                (probe.pressure[-3:], probe.motor[-3:])
            # the controller re-sends its commands at command_rate while the program runs
            assert wait_until(lambda: probe.valve and probe.valve[-1] == 1.0, WAIT), probe.valve[-3:]
            n_valve = len(probe.valve)
            driver.find_element("id", "btn-estop").click()
            page_until(driver, "document.getElementById('estop-state').textContent === 'ACTIVE'",
                       what="e-stop ACTIVE")
            page_until(driver, "window.viewStats.state === 'aborted'", what="program aborted")
            assert "command estop from 127.0.0.1: estop true published" in bench.log(view)
            # on the topics: the valve command drains, the piston pressure with it, no drive torque
            assert wait_until(lambda: len(probe.valve) > n_valve and probe.valve[-1] == 0.0, WAIT)
            assert wait_until(lambda: probe.pressure[-1] < 0.05e6, WAIT), probe.pressure[-3:]
            assert wait_until(lambda: probe.motor[-1] <= 0.0, WAIT), probe.motor[-3:]
            n_motor = len(probe.motor)
            time.sleep(0.5)
            assert max(probe.motor[n_motor:]) <= 0.0
            after = probe.valve[n_valve:]   # heartbeats of 1.0 until the controller aborted
            assert all(v == 0.0 for v in after[after.index(0.0):]), after
            # (the program's abort reason is not checked: on a machine stalled for longer than
            # watchdog_timeout the bench's watchdog may trip before the estop arrives)
            shot = screenshot(driver, tmp_path, "view_live_estop.png")
            assert shot.stat().st_size > 10_000
        finally:
            probe.close()


def test_read_only_view_refuses_every_command_with_its_buttons_disabled(
        bench: Processes, tmp_path: Path) -> None:
    view, url, token = start_view(bench)
    assert token is None
    with chromium(tmp_path) as driver:
        driver.get(url)
        page_until(driver, "window.viewStats.state === 'idle'", what="program state idle")
        for button in ("btn-start", "btn-abort", "btn-estop", "btn-release"):
            assert not driver.find_element("id", button).is_enabled()
    status, body = post_command(url, "estop", "anything")
    assert status == 403 and "--allow-commands" in body["message"]
    assert "rejected command 'estop' from 127.0.0.1: commands are disabled" in bench.log(view)


def test_bag_plays_into_the_page_with_a_time_slider(processes: Processes,
                                                    tmp_path: Path) -> None:
    from clutch_twin.cli import main

    program = tmp_path / "view_test.yaml"
    program.write_text(PROGRAM % {"hold": 1.5})
    bag = tmp_path / "run"
    assert main(["run", "--config", str(CONFIG), "--program", str(program), "--out",
                 str(bag)]) == 0
    view, url, token = start_view(processes, "--bag", str(bag))
    with chromium(tmp_path) as driver:
        driver.get(url)
        duration = page_until(driver, "window.viewStats.bag && window.viewStats.bag.duration",
                              what="the bag loaded")
        assert 2.4 < duration < 2.7
        panels = driver.execute_script(
            "return [...document.querySelectorAll('.chart')].map(e => e.dataset.panel)")
        assert {"sensors/torque_speed#velocity", "pressure", "valve_commands"} <= set(panels)

        def at(t: float) -> str:
            driver.execute_script(
                "const s = document.getElementById('slider'); s.value = String(arguments[0]);"
                "s.dispatchEvent(new Event('input'));", t)
            return driver.execute_script(
                "return [document.getElementById('program-state').textContent,"
                " document.getElementById('program-step').textContent]")

        assert at(0.5) == ["running", "0: spin up"]
        assert at(1.6) == ["running", "1: engage k1"]
        state = at(duration)
        assert state[0] == "done"
        shot = screenshot(driver, tmp_path, "view_bag.png")
        assert shot.stat().st_size > 10_000


HMCVT_NODES = DEVICES_AND_CONTROLLER   # the same devices, two packs


def test_hmcvt_page_charts_both_packs_and_shows_every_node_diagnostics(
        processes: Processes, tmp_path: Path) -> None:
    """The README's screenshot (docs/view.png is this test's ``view_hmcvt.png``)."""
    params = {"controller": {"program": str(REPO / "config" / "programs" / "hm1_to_hm2.yaml"),
                             "autostart": False}}
    processes.start(["python", "-m", "clutch_twin.launcher", "composed", "--config",
                     str(REPO / "config" / "hmcvt.yaml"), "--nodes", HMCVT_NODES, "--params",
                     json.dumps(params)], name="hmcvt")
    view, url, token = start_view(processes, "--allow-commands")
    with chromium(tmp_path) as driver:
        driver.get(url + "#token=" + token)
        page_until(driver, "window.viewStats.state === 'idle'", what="program state idle")
        names = page_until(
            driver, "(() => { const n = [...document.querySelectorAll('#diagnostics tr')]"
                    ".filter(r => r.querySelector('.lvl')).map(r => r.children[1].textContent);"
                    " return n.length >= 8 && n; })()",
            what="/diagnostics of the bench's nodes")
        for node in ("solenoid_valve", "clutch_plant", "drive_motor", "powder_brake",
                     "torque_speed_sensor", "pressure_sensor", "temperature_sensor",
                     "controller"):
            assert any(node in n for n in names), names
        legends = page_until(
            driver, "(() => { const out = {}; for (const s of window.viewSeries.values())"
                    " if (s.chart) (out[s.chart.panel.id] = out[s.chart.panel.id] || [])"
                    ".push(s.label); return out.pressure && out.pressure.length >= 4 && out; })()",
            what="the pressure lines of both packs")
        assert {"sensors/pressure/k1", "sensors/pressure/k2", "truth/pressure/k1",
                "truth/pressure/k2"} <= set(legends["pressure"]), legends
        assert {"sensors/temperature/k1", "sensors/temperature/k2"} <= \
            set(legends["temperature"]), legends
        driver.find_element("id", "btn-start").click()
        page_until(driver, "window.viewStats.state === 'running'", what="state running")
        # the shift's last step, or its end: on a loaded machine the bench may lag and the
        # program abort on its overlap timeout (the bench's business, not the view's)
        page_until(driver, "document.getElementById('program-step').textContent"
                           ".includes('HM2') || ['done', 'aborted'].includes("
                           "window.viewStats.state)", timeout=2 * WAIT,
                   what="the program's HM2 step or its end")
        page_until(driver, "document.querySelector('[data-panel=valve_commands]') !== null",
                   what="the valve command chart")
        time.sleep(1.0)
        shot = screenshot(driver, tmp_path, "view_hmcvt.png")
        page_until(driver, "['done', 'aborted'].includes(window.viewStats.state)",
                   timeout=2 * WAIT, what="the program's end")
    assert shot.stat().st_size > 10_000
