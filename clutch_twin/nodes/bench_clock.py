"""Node ``bench_clock``: publishes ``/clock`` (rosgraph_msgs/Clock) for sim-time runs.

Simulated time is ``start_time + real_time_factor * (t_wall - t_wall_at_start)``,
published at ``rate`` on the absolute topic ``/clock`` with the bench QoS
(reliable; rclpy's and rclcpp's best-effort ``/clock`` subscribers connect).
Nodes started with ``use_sim_time:=true`` then stamp with and time by it.
The clock itself always runs on the steady wall clock: ``use_sim_time`` is
refused for it.

Lockstep (parameter ``lockstep_nodes`` not empty, :mod:`clutch_twin.nodes.lockstep`):
the clock runs the join rounds on ``internal/lockstep/bench_clock``, then
starts at ``t0`` (``start_time``, or one device period if that is 0) and
advances by one ``device_period`` each time every participant has reported
the current period done, announcing each period on its handshake topic
(``done <t>``) and publishing ``/clock`` whenever simulated time enters a new
period of ``rate``; ``real_time_factor`` does not apply.  ``periods``
counts the periods advanced; ``wall_seconds`` the wall time since the start.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from diagnostic_msgs.msg import DiagnosticStatus

from clutch_twin.bag.messages import CdrError, decode_status, encode_status
from clutch_twin.bench.config_model import CommonParams
from clutch_twin.nodes.common import (
    BENCH_QOS, NodeParamError, declare_dataclass_parameters, qos, run_node)
from clutch_twin.nodes.lockstep import (
    DONE, JOIN, READY, LockstepParams, handshake_topic, parse_message)
from clutch_twin.physics.params import param

NODE_NAME = "bench_clock"
TOPIC = "/clock"


@dataclass
class BenchClockParams:
    """Parameters of ``bench_clock`` (params-file section ``/**/bench_clock``)."""

    rate: float = param(100.0, "Hz", "/clock publishing rate", min=0.0, min_exclusive=True,
                        max=10000.0)
    real_time_factor: float = param(1.0, "-", "simulated seconds per wall-clock second",
                                    min=0.0, min_exclusive=True)
    start_time: float = param(0.0, "s", "simulated time of the first /clock message", min=0.0)


class BenchClock(Node):
    """Publishes simulated time on ``/clock``."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        if self.get_parameter("use_sim_time").value:
            raise NodeParamError("use_sim_time", "bench_clock is the clock source; it cannot "
                                 "run on /clock itself")
        self.params: BenchClockParams = declare_dataclass_parameters(self, BenchClockParams)
        self._pub = self.create_publisher(ClockMsg, TOPIC, BENCH_QOS)
        self._start_ns = round(self.params.start_time * 1e9)
        self._t0 = time.monotonic_ns()
        self._msg = ClockMsg()
        self.published = 0
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.participants = list(declare_dataclass_parameters(self, LockstepParams)
                                 .lockstep_nodes)
        if self.participants:
            self._init_lockstep(steady)
            return
        self._timer = self.create_timer(1.0 / self.params.rate, self._tick, clock=steady)
        self._tick()

    # ------------------------------------------------------------ lockstep
    def _init_lockstep(self, steady: Clock) -> None:
        common: CommonParams = declare_dataclass_parameters(self, CommonParams)
        self.period_ns = int(round(common.device_period * 1e9))
        self.now = self._start_ns or self.period_ns
        self.started = False
        self.periods = 0
        self.wall_seconds = 0.0
        self._wall0 = 0
        self._clock_slot = -1
        self._slot_ns = max(1, int(round(1e9 / self.params.rate)))
        self._round = 0
        self._ready_rounds = 0
        self._ready: dict[int, set[str]] = {}
        self._last = {p: -1 for p in self.participants}
        self._hs_pub = self.create_publisher(DiagnosticStatus, handshake_topic(NODE_NAME),
                                             qos("lockstep"))
        self._hs_subs = [self.create_subscription(DiagnosticStatus, handshake_topic(p),
                                                  self._on_report, qos("lockstep"), raw=True)
                         for p in self.participants]
        self._join_timer = self.create_timer(0.2, self._join_round, clock=steady)
        self.get_logger().info(f"lockstep: waiting for {', '.join(self.participants)}")

    def _announce(self, kind: str, number: int) -> None:
        self._hs_pub.publish(encode_status("lockstep", 0, f"{kind} {number}", NODE_NAME, {}))

    def _join_round(self) -> None:
        if self.started:
            self._join_timer.cancel()
            return
        everyone = self._ready.pop(self._round, set()) >= set(self.participants)
        self._ready_rounds = self._ready_rounds + 1 if everyone else 0
        if self._ready_rounds >= 3:
            self.started = True
            self._join_timer.cancel()
            self._wall0 = time.monotonic_ns()
            self.get_logger().info(f"lockstep: every participant ready, starting at "
                                   f"{self.now / 1e9:g} s")
            self._publish_clock(force=True)
            self._announce(DONE, self.now)
            return
        self._round += 1
        self._announce(JOIN, self._round)

    def _on_report(self, raw: bytes) -> None:
        try:
            st = decode_status(raw)
            kind, number = parse_message(st["message"])
        except (CdrError, ValueError):
            return
        who = st["hardware_id"]
        if kind == READY:
            self._ready.setdefault(number, set()).add(who)
        elif kind == DONE and who in self._last and self.started:
            if number > self._last[who]:
                self._last[who] = number
            if min(self._last.values()) >= self.now:
                self.now += self.period_ns
                self.periods += 1
                self.wall_seconds = (time.monotonic_ns() - self._wall0) / 1e9
                self._publish_clock()
                self._announce(DONE, self.now)

    def _publish_clock(self, force: bool = False) -> None:
        slot = self.now // self._slot_ns
        if force or slot != self._clock_slot:
            self._clock_slot = slot
            self._msg.clock.sec, self._msg.clock.nanosec = divmod(self.now, 1_000_000_000)
            self._pub.publish(self._msg)
            self.published += 1

    def sim_time_ns(self) -> int:
        """Current simulated time [ns]."""
        elapsed = time.monotonic_ns() - self._t0
        return self._start_ns + round(elapsed * self.params.real_time_factor)

    def _tick(self) -> None:
        ns = self.sim_time_ns()
        self._msg.clock.sec, self._msg.clock.nanosec = divmod(ns, 1_000_000_000)
        self._pub.publish(self._msg)
        self.published += 1


def create_node(**node_kwargs: Any) -> BenchClock:
    """The ``bench_clock`` node (see :mod:`clutch_twin.nodes.table`)."""
    return BenchClock(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
