"""An external controller joins the lockstep handshake (issue 9, item 2).

``test/lockstep_controller.py`` is a plain rclpy script (no clutch_twin import, not
the controller node) that speaks the protocol of ``clutch_twin/nodes/lockstep.py``:
it is listed in ``lockstep_nodes`` (``launch(..., lockstep_join=[...])``, CLI
``--lockstep-join``), answers the join rounds and reports every period done with
its message counts.  What the protocol promises for such a participant: the bench
waits for it every period, and the truth is a function of the commands it sent
per period only, so a run is deterministic whatever the wiring or the CPU load, and
equals ``clutch-twin run`` of a program that gives the same commands at the same
periods (``test_ros_lockstep.PROGRAM``; as with the controller node, the bench
holds its initial state until the first command, leading samples dropped).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clutch_twin.cli import main
from clutch_twin.launcher import LaunchError, launch, launch_plan
from rosutil import REPO, cpu_hog
from test_ros_lockstep import HMCVT, PROGRAM, TRUTH, drop_held, truth_values

NAME = "ext_controller"


def _logs(folder: Path) -> str:
    return "\n".join(f"== {p.name}\n{p.read_text()[-3000:]}" for p in sorted(folder.glob("*.log")))


def test_an_external_rclpy_controller_in_the_handshake_gives_the_in_process_run(
        tmp_path: Path, ros_env: dict[str, str], processes) -> None:
    program = tmp_path / "lockstep_engage.yaml"
    program.write_text(PROGRAM, encoding="utf-8")
    ref = tmp_path / "inproc"
    assert main(["run", "--config", str(HMCVT), "--program", str(program), "--out", str(ref),
                 "--quiet"]) == 0
    expected = truth_values(ref)
    runs = {}
    # composed on a quiet machine, then one process per device with a busy loop on each core
    for name, composed, hog in (("composed", True, 0), ("per_process_loaded", False, 2)):
        ctl = processes.start(["python", str(REPO / "test" / "lockstep_controller.py"),
                               "--name", NAME, "--switch", "0.05", "--end", "0.30"],
                              name=f"{name}_controller")
        bag = tmp_path / name
        with cpu_hog(hog, seconds=180.0):
            code = launch(HMCVT, record=bag, controller=False, extra_env=ros_env, lockstep=True,
                          lockstep_join=[NAME], composed=composed, startup_timeout=120,
                          log_dir=tmp_path / f"{name}_logs")
        assert code == 0, (f"{name}: the run did not end done:\n{processes.log(ctl)}\n"
                           + _logs(tmp_path / f"{name}_logs"))
        assert ctl.poll() is None, processes.log(ctl)    # it ran the whole handshake
        processes.interrupt(ctl)
        runs[name] = truth_values(bag)
    js, pressure = TRUTH
    assert len(expected[js]) == 300
    held = {}
    for name, got in runs.items():
        rows = drop_held(got[js])
        held[name] = len(got[js]) - len(rows)
        assert held[name] >= 1 and len(rows) >= 300, (name, len(rows))
        np.testing.assert_allclose(rows[:300], expected[js], rtol=1e-9, atol=0.0, err_msg=name)
        np.testing.assert_allclose(got[pressure][held[name]:][:300], expected[pressure],
                                   rtol=1e-9, atol=0.0, err_msg=f"{name} {pressure}")
    # deterministic: the two wirings give identical truth payloads
    a, b = (r[js][held[name]:] for name, r in runs.items())
    n = min(len(a), len(b))
    assert n >= 300 and np.array_equal(a[:n], b[:n])


def test_lockstep_join_adds_the_node_to_every_participants_list() -> None:
    plan = launch_plan(HMCVT, controller=False, lockstep=True, lockstep_join=[NAME])
    lists = {exe: p["lockstep_nodes"] for exe, p in plan.params.items() if "lockstep_nodes" in p}
    assert set(lists) >= {"bench_clock", "solenoid_valve", "clutch_plant", "torque_speed_sensor"}
    assert all(v[-1] == NAME and "controller" not in v for v in lists.values())


@pytest.mark.parametrize("kwargs, match", [
    ({"lockstep": False, "lockstep_join": [NAME]}, "needs --lockstep"),
    ({"lockstep": True, "lockstep_join": ["clutch_plant"]}, "not a node name of its own"),
    ({"lockstep": True, "lockstep_join": ["a/b"]}, "not a node name of its own"),
])
def test_lockstep_join_refuses_bad_names(kwargs, match) -> None:
    with pytest.raises(LaunchError, match=match):
        launch_plan(HMCVT, controller=False, **kwargs)
