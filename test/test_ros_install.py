"""The ``ros2 run`` install contract (DESIGN §4), checked on a colcon-style install.

The package is installed the way colcon's ament_python build does it
(``setup.py install --prefix P --single-version-externally-managed``) from a
copy of the source tree (no build/ litter in the repo) into a temporary
prefix; then every executable of the node table must be in
``P/lib/clutch_twin/`` with a ``main`` to run, the ament index must find the
package, and an installed executable must run from the prefix alone.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from clutch_twin.nodes.table import NODES, executables
from rosutil import REPO, ros_context, spin_until

SOURCE_ITEMS = ("setup.py", "setup.cfg", "package.xml", "resource", "clutch_twin", "launch",
                "config", "README.md")
IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")


@pytest.fixture(scope="module")
def prefix(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A colcon-style install of a copy of the source tree; returns the prefix P."""
    root = tmp_path_factory.mktemp("install")
    src = root / "src"
    src.mkdir()
    for item in SOURCE_ITEMS:
        path = REPO / item
        if path.is_dir():
            shutil.copytree(path, src / item, ignore=IGNORE)
        elif path.exists():
            shutil.copy2(path, src / item)
    prefix = root / "P"
    result = subprocess.run(
        [sys.executable, "setup.py", "install", "--prefix", str(prefix),
         "--single-version-externally-managed", "--record", str(root / "record.txt")],
        cwd=src, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    return prefix


def site_dir(prefix: Path) -> Path:
    """``P/lib/pythonX.Y/site-packages``, where setup.py install put the package."""
    rel = Path(sysconfig.get_path("purelib")).relative_to(sysconfig.get_path("data"))
    return prefix / rel


def prefix_env(prefix: Path, base: dict[str, str]) -> dict[str, str]:
    """Environment that sees the package only through the install prefix."""
    env = dict(base)
    env["PYTHONPATH"] = str(site_dir(prefix))
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(prefix), sys.prefix])
    return env


def test_table_executables_are_the_setup_console_scripts() -> None:
    import ast

    tree = ast.parse((REPO / "setup.py").read_text())
    listed = next(node.value for node in ast.walk(tree) if isinstance(node, ast.Assign)
                  and any(getattr(t, "id", None) == "NODE_EXECUTABLES" for t in node.targets))
    assert sorted(ast.literal_eval(listed)) == sorted(executables())


@pytest.mark.parametrize("exe", executables())
def test_every_executable_is_installed_under_lib_package(prefix: Path, exe: str) -> None:
    path = prefix / "lib" / "clutch_twin" / exe
    assert path.is_file(), f"{path} missing"
    assert os.access(path, os.X_OK), f"{path} is not executable"


def test_every_executable_has_a_main_in_its_installed_node_module(
        prefix: Path, tmp_path: Path, ros_env: dict[str, str]) -> None:
    probe = (
        "import importlib, json, sys\n"
        "bad = {}\n"
        "for exe, mod in json.loads(sys.argv[1]).items():\n"
        "    try:\n"
        "        m = importlib.import_module(mod)\n"
        "    except Exception as exc:\n"
        "        bad[exe] = f'{type(exc).__name__}: {exc}'\n"
        "        continue\n"
        "    if not m.__file__.startswith(sys.argv[2]):\n"
        "        bad[exe] = f'imported from {m.__file__}, not the prefix'\n"
        "    elif not (callable(getattr(m, 'main', None))\n"
        "              and callable(getattr(m, 'create_node', None))):\n"
        "        bad[exe] = 'no main() and create_node()'\n"
        "print(json.dumps(bad))\n")
    mods = {spec.executable: spec.module for spec in NODES}
    result = subprocess.run([sys.executable, "-c", probe, json.dumps(mods), str(prefix)],
                            cwd=tmp_path, env=prefix_env(prefix, ros_env),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    bad = json.loads(result.stdout.strip().splitlines()[-1])
    assert bad == {}, "node modules not ready: " + "; ".join(f"{k}: {v}" for k, v in bad.items())


def test_ament_index_finds_package_share_launch_and_config(prefix: Path,
                                                           monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / "clutch_twin"
    assert marker.is_file()
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert Path(get_package_prefix("clutch_twin")) == prefix
    share = Path(get_package_share_directory("clutch_twin"))
    assert (share / "package.xml").read_text() == (REPO / "package.xml").read_text()
    assert (share / "launch" / "bench.launch.py").is_file()
    configs = sorted(p.name for p in (REPO / "config").glob("*.yaml"))
    assert configs and sorted(p.name for p in (share / "config").glob("*.yaml")) == configs


def test_installed_bench_clock_runs_from_the_prefix_and_publishes_clock(
        prefix: Path, tmp_path: Path, ros_domain: int, ros_env: dict[str, str]) -> None:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    exe = prefix / "lib" / "clutch_twin" / "bench_clock"
    log = tmp_path / "bench_clock.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen([str(exe), "--ros-args", "-p", "rate:=50.0",
                                 "-p", "start_time:=100.0"],
                                cwd=tmp_path, env=prefix_env(prefix, ros_env),
                                stdout=out, stderr=subprocess.STDOUT, process_group=0)
    try:
        with ros_context(ros_domain) as context:
            import rclpy

            node = rclpy.create_node("probe", context=context)
            got: list[Clock] = []
            node.create_subscription(Clock, "/clock", got.append,
                                     QoSProfile(depth=1,
                                                reliability=ReliabilityPolicy.BEST_EFFORT))
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            ok = spin_until(executor, lambda: len(got) >= 3 or proc.poll() is not None, 30.0)
            executor.shutdown(timeout_sec=0)
            node.destroy_node()
        assert ok and len(got) >= 3, log.read_text()
        assert got[0].clock.sec >= 100
    finally:
        if proc.poll() is None:
            proc.send_signal(2)
        try:
            rc = proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise
    assert rc == 0, log.read_text()
