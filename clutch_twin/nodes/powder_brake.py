"""Node ``powder_brake``: the magnetic powder brake, the bench load (``PowderBrake``).

Subscribes ``brake/current_command`` [A] (std_msgs/Float64), ``estop`` and
``truth/joint_states`` (the ``brake`` joint velocity, for the slip power).
Every device period it steps the brake model and, once per tick, publishes
its torque magnitude as ``internal/brake_torque`` (sensor_msgs/JointState,
one joint ``brake``, effort [N·m]; position and velocity empty) for the
plant.  The current is 0 A until the first command; the model holds until the
bench starts (wiring doc).  ``estop`` leaves the
current as it is: the brake keeps holding the load (as the in-process bench
and the controller's safe state do); it only suspends the slip-power
interlock, which trips the bench when the slip power stays above
``max_slip_power`` for longer than ``overpower_trip_time`` (wiring doc).
Parameters: ``/**`` common ones and
:class:`~clutch_twin.physics.brake.PowderBrakeParams`.
"""
from __future__ import annotations

from typing import Any, Sequence

from sensor_msgs.msg import JointState

from clutch_twin.bag.messages import JointStateEncoder
from clutch_twin.nodes.common import BENCH_QOS, declare_dataclass_parameters, run_node
from clutch_twin.nodes.wiring import (
    BRAKE_COMMAND, BRAKE_TORQUE, BenchNode, PeriodSchedule)
from clutch_twin.bench.safety import OverpowerMonitor
from clutch_twin.physics.brake import PowderBrake, PowderBrakeParams

NODE_NAME = "powder_brake"


class PowderBrakeNode(BenchNode):
    """Powder brake, stepped at the device period with the latest current command."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params: PowderBrakeParams = declare_dataclass_parameters(self, PowderBrakeParams)
        self.brake = PowderBrake(self.params)
        self.overpower = OverpowerMonitor(self.params, self.period)
        self.current = 0.0
        self.schedule = PeriodSchedule(self.period)
        self._pub = self.create_publisher(JointState, BRAKE_TORQUE, BENCH_QOS)
        self._enc = JointStateEncoder(["brake"])
        self.enable_trips()
        self.subscribe_command(BRAKE_COMMAND, self._on_current)
        self.follow_commands([BRAKE_COMMAND])
        self.subscribe_estop()
        self.follow_joint_speed("brake")
        self._timer = self.period_timer(self._tick)
        self.announce()

    # ------------------------------------------------------------ callbacks
    def _on_current(self, value: float) -> None:
        self.current = value

    def on_estop(self, active: bool) -> None:
        self.overpower.reset()

    def _tick(self) -> None:
        n = self.schedule.due(self.now_ns())
        if not n:
            return
        brake, dt, i, w = self.brake, self.period, self.current, self.speed
        reason = None
        started = self.bench_started
        for _ in range(n):
            stamp = self.schedule.next_stamp()
            if not started:
                continue
            brake.step(dt, i, w)
            if not self.estopped and reason is None:
                reason = self.overpower.update(brake)
        self._pub.publish(self._enc.encode(stamp, (), (), (brake.torque,)))
        if reason is not None:
            self.trip(reason)


def create_node(**node_kwargs: Any) -> PowderBrakeNode:
    """The ``powder_brake`` node (see :mod:`clutch_twin.nodes.table`)."""
    return PowderBrakeNode(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
