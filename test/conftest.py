"""Shared pytest setup: DDS stays on this machine (DESIGN §5), ROS test fixtures.

``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is set for the whole test run
before any test can start rclpy (unless the caller set it).  Fixtures for
tests that start nodes: ``ros_domain`` (a domain id of their own),
``ros_env`` (environment for node processes) and ``processes`` (starts
processes, stops every one at teardown).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Iterator

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

if not os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from rosutil import Processes, reserve_domain, ros_env as _ros_env  # noqa: E402


@pytest.fixture
def ros_domain() -> Iterator[int]:
    """A ROS_DOMAIN_ID in 100..200 that no other test uses meanwhile."""
    with reserve_domain() as domain:
        yield domain


@pytest.fixture
def ros_env(ros_domain: int) -> dict[str, str]:
    """Environment for node processes of this test (localhost, own domain)."""
    return _ros_env(ros_domain)


@pytest.fixture
def processes(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Processes]:
    """Start node processes; all are stopped (SIGINT→SIGTERM→SIGKILL) at teardown."""
    logs = tmp_path / "logs"
    logs.mkdir()
    procs = Processes(ros_env, logs)
    try:
        yield procs
    finally:
        procs.stop_all()
