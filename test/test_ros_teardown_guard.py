"""A device process whose rclpy teardown hangs while holding the GIL still ends (issue 9:
devices ignoring SIGINT/SIGTERM after a run made the launcher SIGKILL them and exit 1).

The hang is made real: ``destroy_node`` calls libc ``sleep`` through ``ctypes.PyDLL``,
which keeps the GIL, so neither the Python guard timer nor Python signal handlers can run;
faulthandler's thread dumps the stacks, SIGALRM's default action ends the process."""
from __future__ import annotations

import signal
import subprocess
import sys
import time

from rosutil import REPO

SCRIPT = """
import ctypes
import rclpy.node
from clutch_twin.nodes.common import run_nodes

class Stuck(rclpy.node.Node):
    def __init__(self, context):
        super().__init__("stuck_teardown", context=context)
    def done(self):
        return True
    def destroy_node(self):
        print("destroying", flush=True)
        ctypes.PyDLL(None).sleep(60)          # holds the GIL for 60 s
        super().destroy_node()

raise SystemExit(run_nodes(lambda context: [Stuck(context)], ["stuck"]))
"""


def test_a_teardown_stuck_holding_the_gil_ends_by_its_alarm_with_a_traceback(ros_env):
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, "-c", SCRIPT], env=ros_env, cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    elapsed = time.monotonic() - t0
    assert "destroying" in done.stdout, done.stderr
    assert done.returncode == -signal.SIGALRM, (done.returncode, done.stderr[-2000:])
    assert elapsed < 30.0
    # faulthandler's dump says where it hung
    assert "Timeout" in done.stderr and "destroy_node" in done.stderr, done.stderr[-2000:]
