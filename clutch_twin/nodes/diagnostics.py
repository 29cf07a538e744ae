"""``/diagnostics`` (diagnostic_msgs/DiagnosticArray) of every node: 1 Hz and on change.

:class:`Diagnostics` asks its node for one ``DiagnosticStatus`` worth of
``(level, message, values)`` every ``check_period`` (0.1 s) of the node clock
and publishes it when the level or the *state* values (those not listed as
counters) changed, and at least every ``period`` (1 s).  The status is named
``<namespace>/<node>`` (rqt_robot_monitor groups by the slashes) with
``hardware_id`` = the node name; values are strings, as KeyValue defines.
:meth:`Diagnostics.publish` also sends one at once (the nodes send a final one
when they are destroyed, so the launcher and the bag get the closing counts).
"""
from __future__ import annotations

from typing import Any, Callable, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from clutch_twin.nodes.common import qos
from clutch_twin.nodes.names import DIAGNOSTICS

__all__ = ["LEVELS", "Diagnostics", "Report"]

LEVELS = {"OK": 0, "WARN": 1, "ERROR": 2, "STALE": 3}

#: ``(level name, message, values, counter keys)`` -- counter keys change without a publish.
Report = tuple[str, str, Mapping[str, Any], frozenset]


class Diagnostics:
    """Publishes ``report()`` of a node on ``/diagnostics`` (module doc)."""

    def __init__(self, node: Any, report: Callable[[], Report], period: float = 1.0,
                 check_period: float = 0.1) -> None:
        self._node = node
        self._report = report
        self._period_ns = int(period * 1e9)
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, qos("diagnostics"))
        self._name = f"{node.get_namespace().strip('/')}/{node.get_name()}".lstrip("/")
        self._last_key: Any = None
        self._last_ns = 0
        self.published = 0
        self._timer = node.create_timer(check_period, self.check, clock=node.get_clock())

    def check(self) -> None:
        level, message, values, counters = self._report()
        key = (level, message if not counters else None,
               tuple(sorted((k, str(v)) for k, v in values.items() if k not in counters)))
        now = self._node.get_clock().now().nanoseconds
        if key != self._last_key or now - self._last_ns >= self._period_ns:
            self._last_key = key
            self._send(level, message, values, now)

    def publish(self) -> None:
        """Publish the current report now (if the context still runs)."""
        if not self._node.context.ok():
            return
        level, message, values, _ = self._report()
        self._send(level, message, values, self._node.get_clock().now().nanoseconds)

    def _send(self, level: str, message: str, values: Mapping[str, Any], now: int) -> None:
        self._last_ns = now
        msg = DiagnosticArray()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
        msg.status = [DiagnosticStatus(
            level=bytes([LEVELS[level]]), name=self._name, message=message,
            hardware_id=self._node.get_name(),
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])]
        self._pub.publish(msg)
        self.published += 1
