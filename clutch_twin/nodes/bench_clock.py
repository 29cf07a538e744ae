"""Node ``bench_clock``: publishes ``/clock`` (rosgraph_msgs/Clock) for sim-time runs.

Simulated time is ``start_time + real_time_factor * (t_wall - t_wall_at_start)``,
published at ``rate`` on the absolute topic ``/clock`` with the bench QoS
(reliable; rclpy's and rclcpp's best-effort ``/clock`` subscribers connect).
Nodes started with ``use_sim_time:=true`` then stamp with and time by it.
The clock itself always runs on the steady wall clock: ``use_sim_time`` is
refused for it.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg

from clutch_twin.nodes.common import BENCH_QOS, NodeParamError, declare_dataclass_parameters, run_node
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
        self._timer = self.create_timer(1.0 / self.params.rate, self._tick,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._tick()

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
