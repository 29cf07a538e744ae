"""Lockstep time (``clutch-twin launch --lockstep``): the handshake, ROS-free.

``bench_clock`` owns ``/clock`` and advances it by one device period only
when every participant (parameter ``lockstep_nodes``: the devices and the
controller) has reported that period done.  A participant runs period ``k``
(time ``t_k = t0 + k * device_period``) only when

* its clock has reached ``t_k``;
* every *producer* of a topic it subscribes (a participant publishing it) has
  reported ``t_{k-1}`` done -- or ``t_k`` for the producers of its
  *same-period inputs* (``same_period_inputs`` of the node class: the
  plant's internal inputs, the sensors' truth streams, the controller's
  sensor topics);
* it has received every message those reports count on the topics it
  subscribes (the reports carry each participant's cumulative number of
  messages published per topic: DDS does not order messages across topics,
  the counts make the handshake exact).

Then it runs the period, publishes its outputs and reports the period done.
The plant therefore steps with the valve, drive and brake outputs of the SAME
period, as the in-process bench does (``BenchDevices.step``): lockstep removes
the one-period device-to-device latency of the real-time wiring, and a
lockstep run equals ``clutch-twin run`` of the same program.

Handshake topic (one per participant, documented in the wiring table):
``internal/lockstep/<node>`` (diagnostic_msgs/DiagnosticStatus, reliable,
volatile, depth 1000): ``name`` = ``lockstep``, ``hardware_id`` = the node,
``message`` = ``done <t_k in ns>`` or ``ready <round>``, values = one
``KeyValue(topic, count)`` per counted topic (absolute names).  Counted are
the topics a participant publishes except ``controller/status``, ``estop``,
``internal/estop``, ``internal/heartbeat``, ``internal/bench_info`` and
``/diagnostics`` (events outside the period cycle).

Join: before ``/clock`` starts, ``bench_clock`` sends ``join <round>`` on its
own handshake topic every 0.2 s; a participant answers ``ready <round>``
once every topic it subscribes has a publisher it is matched with and it is
matched with its producers' handshake topics; the clock starts (``/clock`` =
``t0``) after three consecutive rounds in which every participant was ready.
An external controller joins by being listed in ``lockstep_nodes``
(``clutch-twin launch --lockstep --no-controller --lockstep-join NAME``,
``bench.launch.py lockstep_join:=NAME``) and speaking this protocol as node
``NAME`` in the bench namespace; otherwise it runs free on sim time (not a
participant: the bench does not wait for it).  Joining, step by step (a
plain rclpy example without any clutch_twin import: ``test/lockstep_controller.py``):

1. create the publisher of ``internal/lockstep/NAME`` and the command
   publishers at start (the devices find their producers in the ROS graph
   and subscribe their handshake topics when a join round comes);
2. on ``join N`` from ``bench_clock`` answer ``ready N`` once every topic it
   reads has its publishers matched and every command topic is matched by
   its device and by the recorder (the launcher starts the recorder after the
   devices and the clock: without this wait the bag may miss the first periods);
3. on the first ``done t0`` from ``bench_clock`` report ``done t0`` (the
   start; nothing runs);
4. for every following period ``t``: when ``bench_clock`` announced ``t`` and
   every producer of what it reads reported ``t`` (a controller reads the
   sensors of the same period) with the messages its counts announce
   received, run the control step, publish the commands, then report
   ``done t`` with its own cumulative message count per published counted
   topic (absolute names);
5. publish ``controller/status`` (state ``done``) at the end; the launcher
   ends the run on it.  A participant that stops reporting holds the bench.

The devices take the commands of period ``t`` in period ``t + 1`` (they wait
for the controller's report of ``t``), as the in-process runner applies
the commands computed at ``t`` in the step to ``t + 1``: the truth is a
function of the commands per period only, whatever the wiring or the CPU
load (``test/test_ros_lockstep_external.py``: equal to ``clutch-twin run``
of the program giving the same commands, to 1e-9 relative).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Mapping

from clutch_twin.nodes.names import (
    BENCH_INFO, DIAGNOSTICS, ESTOP, ESTOP_LATCHED, HEARTBEAT, STATUS)
from clutch_twin.physics.params import param

__all__ = ["DONE", "JOIN", "READY", "Handshake", "LockstepParams", "counted_topic",
           "handshake_topic", "parse_message"]

DONE, READY, JOIN = "done", "ready", "join"
HANDSHAKE_PREFIX = "internal/lockstep/"
_UNCOUNTED = frozenset({STATUS, ESTOP, ESTOP_LATCHED, HEARTBEAT, BENCH_INFO, DIAGNOSTICS})


@dataclass
class LockstepParams:
    """The lockstep parameter every node and ``bench_clock`` read (params file ``/**``)."""

    lockstep_nodes: list[str] = param([], "-", "participants of the lockstep handshake "
                                      "(node names); empty = not lockstep")


def handshake_topic(node: str) -> str:
    """The handshake topic of participant ``node`` (relative to the namespace)."""
    return HANDSHAKE_PREFIX + node


def counted_topic(topic: str) -> bool:
    """True for a topic whose messages the handshake counts (``topic`` relative or absolute)."""
    rel = topic.split("/", 2)[-1] if topic.startswith("/bench/") else topic
    return rel not in _UNCOUNTED and topic not in _UNCOUNTED and HANDSHAKE_PREFIX not in topic


def parse_message(message: str) -> tuple[str, int]:
    """``(kind, number)`` of a handshake message text (``done 123``); ValueError if bad."""
    kind, _, number = message.partition(" ")
    if kind not in (DONE, READY, JOIN):
        raise ValueError(f"handshake message {message!r}: kind is not done, ready or join")
    return kind, int(number)


@dataclass
class Handshake:
    """One participant's view of the handshake (module doc); times in ns.

    ``producers``: participants publishing a topic this node subscribes;
    ``same_period``: those whose reports of the SAME period are awaited;
    ``sent``/``received``: cumulative message counts per absolute topic.
    """

    me: str
    period_ns: int
    producers: set[str] = field(default_factory=set)
    same_period: set[str] = field(default_factory=set)
    sent: dict[str, int] = field(default_factory=dict)
    received: dict[str, int] = field(default_factory=dict)
    _reports: dict[str, dict[int, Mapping[str, int]]] = field(default_factory=dict)
    _last: dict[str, int] = field(default_factory=dict)

    def report(self, node: str, stamp_ns: int, counts: Mapping[str, int]) -> None:
        """Participant ``node`` reported ``stamp_ns`` done with ``counts``."""
        self._reports.setdefault(node, {})[stamp_ns] = dict(counts)
        if stamp_ns > self._last.get(node, -1):
            self._last[node] = stamp_ns

    def ready(self, stamp_ns: int) -> bool:
        """True when period ``stamp_ns`` may run (the producers' reports and messages are in)."""
        needed: dict[str, int] = {}
        for p in self.producers:
            need = stamp_ns if p in self.same_period else stamp_ns - self.period_ns
            if self._last.get(p, -1) < need:
                return False
            counts = self._reports[p].get(need)
            if counts is None:
                return False
            for topic, n in counts.items():
                if topic in self.received:
                    needed[topic] = needed.get(topic, 0) + n
        received = self.received
        if any(received[t] < n for t, n in needed.items()):
            return False
        self._prune(stamp_ns - 2 * self.period_ns)
        return True

    def _prune(self, before_ns: int) -> None:
        for reports in self._reports.values():
            if len(reports) > 8:
                for s in [s for s in reports if s < before_ns]:
                    del reports[s]

    def counts(self) -> dict[str, int]:
        return dict(self.sent)

    def count_sent(self, topic: str) -> None:
        self.sent[topic] = self.sent.get(topic, 0) + 1

    def count_received(self, topic: str) -> None:
        self.received[topic] = self.received.get(topic, 0) + 1

    def listen(self, topics: Iterable[str]) -> None:
        """Count the messages received on ``topics`` (absolute)."""
        for t in topics:
            self.received.setdefault(t, 0)
