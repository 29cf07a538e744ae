"""Helpers for tests that start ROS 2 nodes (DESIGN §5 networking rule).

* :func:`reserve_domain`: a ROS_DOMAIN_ID in 100..200 picked at random and
  held with an exclusive file lock for the test, so tests running in parallel
  (other pytest processes on this machine) never share a domain;
* :func:`ros_env`: the environment for a node process: localhost-only
  discovery, the test's domain, the package importable;
* :class:`Processes`: starts node processes and always stops them (SIGINT,
  SIGTERM, SIGKILL) at teardown: no orphans after a failed test;
* :func:`ros_context`: an own ``rclpy.context.Context`` on the test's domain,
  always shut down;
* :func:`spin_until`, :func:`wait_until`: bounded waits;
* :func:`cpu_hog`: busy-loop processes that load the machine for a bounded time.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

REPO = Path(__file__).resolve().parent.parent
DOMAIN_MIN, DOMAIN_MAX = 100, 200
LOCK_DIR = Path(tempfile.gettempdir())


@contextlib.contextmanager
def reserve_domain() -> Iterator[int]:
    """Yield a ROS domain id in 100..200 that no other test holds meanwhile."""
    ids = list(range(DOMAIN_MIN, DOMAIN_MAX + 1))
    random.SystemRandom().shuffle(ids)
    for domain in ids:
        path = LOCK_DIR / f"clutch_twin_ros_domain_{domain}.lock"
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        try:
            yield domain
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
        return
    raise RuntimeError(f"every ROS domain id in {DOMAIN_MIN}..{DOMAIN_MAX} is in use")


def ros_env(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment of a node process: localhost discovery, ``domain_id``, the repo on the path."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if not env["ROS_AUTOMATIC_DISCOVERY_RANGE"]:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    parts = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *parts])
    env.update(extra or {})
    return env


class Processes:
    """Start processes for a test; :meth:`stop_all` (fixture teardown) ends every one."""

    def __init__(self, env: Mapping[str, str], log_dir: Path) -> None:
        self.env = dict(env)
        self.log_dir = log_dir
        self.procs: list[subprocess.Popen[bytes]] = []
        self._logs: dict[int, Path] = {}

    def start(self, args: Sequence[str], name: str = "proc",
              env: Mapping[str, str] | None = None) -> subprocess.Popen[bytes]:
        """Start ``args`` (``python`` is replaced by this interpreter), output to a log file."""
        cmd = [sys.executable if a == "python" else a for a in args]
        log = self.log_dir / f"{name}-{len(self.procs)}.log"
        with open(log, "wb") as out:
            proc = subprocess.Popen(cmd, env=dict(env or self.env), cwd=REPO,
                                    stdin=subprocess.DEVNULL, stdout=out,
                                    stderr=subprocess.STDOUT, process_group=0)
        self.procs.append(proc)
        self._logs[proc.pid] = log
        return proc

    def node(self, module: str, *ros_args: str, name: str | None = None) -> subprocess.Popen[bytes]:
        """``python -m module --ros-args ros_args...``."""
        args = ["python", "-m", module]
        if ros_args:
            args += ["--ros-args", *ros_args]
        return self.start(args, name or module.rsplit(".", 1)[-1])

    def log(self, proc: subprocess.Popen[bytes]) -> str:
        """Everything ``proc`` printed so far."""
        return self._logs[proc.pid].read_text(errors="replace")

    def interrupt(self, proc: subprocess.Popen[bytes], sig: int = signal.SIGINT,
                  timeout: float = 15.0) -> int:
        """Send ``sig`` and wait for the exit code (SIGKILL after ``timeout``)."""
        if proc.poll() is None:
            proc.send_signal(sig)
        try:
            return proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise AssertionError(f"process {proc.args} ignored {signal.Signals(sig).name} "
                                 f"for {timeout} s:\n{self.log(proc)}") from None

    def stop_all(self) -> None:
        """SIGINT, then SIGTERM, then SIGKILL every process still running."""
        for sig, wait in ((signal.SIGINT, 5.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 5.0)):
            live = [p for p in self.procs if p.poll() is None]
            if not live:
                break
            for p in live:
                with contextlib.suppress(ProcessLookupError):
                    p.send_signal(sig)
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(p.poll() is None for p in live):
                time.sleep(0.02)
        for p in self.procs:
            if p.poll() is None:
                p.wait()


@contextlib.contextmanager
def ros_context(domain_id: int) -> Iterator[Any]:
    """An initialised own ``rclpy.context.Context`` on ``domain_id``; always shut down."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        context.try_shutdown()


def wait_until(predicate: Callable[[], bool], timeout: float, interval: float = 0.05) -> bool:
    """Poll ``predicate`` until it is true or ``timeout`` [s] passed; its last value."""
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(interval)


def spin_until(executor: Any, predicate: Callable[[], bool], timeout: float) -> bool:
    """Spin ``executor`` until ``predicate()`` or ``timeout`` [s]; the predicate's last value."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() >= deadline:
            return False
        executor.spin_once(timeout_sec=0.05)
    return True


_HOG = "import sys, time\nend = time.monotonic() + float(sys.argv[1])\nwhile time.monotonic() < end:\n    pass\n"


@contextlib.contextmanager
def cpu_hog(processes: int = 2, seconds: float = 240.0,
            nice: int = 0) -> Iterator[list[subprocess.Popen[bytes]]]:
    """``processes`` busy-loop processes (one core each) that end by themselves after
    ``seconds`` at the latest, and are killed when the block ends; ``nice`` > 0 runs them
    at that lower priority (background work the bench takes precedence over)."""
    procs = [subprocess.Popen([sys.executable, "-c", _HOG, str(seconds)],
                              stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              preexec_fn=(lambda: os.nice(nice)) if nice else None)
             for _ in range(processes)]
    try:
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.wait()
