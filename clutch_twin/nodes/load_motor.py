"""Node ``load_motor``: the dynamometer load motor of the centrifugal dyno (``LoadMotor``).

Subscribes ``load_motor/torque_command`` [N·m absorbed, >= 0] (std_msgs/Float64,
DESIGN §3 ``load_motor/*``), ``estop`` and ``truth/joint_states``, whose joint
named by ``internal/bench_info`` as ``at.load_torque`` (the dyno: ``load``) is
the motor's own speed feedback.  Every device period it steps the model and,
once per tick, publishes the torque on the load inertia as
``internal/load_torque`` (sensor_msgs/JointState, one joint ``load``, effort
[N·m], signed: it opposes the rotation) for the plant, as the powder brake
does with ``internal/brake_torque``.  Until the first command the model
absorbs its ``torque_command`` parameter (as in-process); it holds until the
bench starts (wiring doc).  On ``estop`` the model drops its torque
(``LoadMotor.estop``, as ``DynoDevices.estop`` in-process) and publishes it at once.
Parameters: ``/**`` common ones and
:class:`~clutch_twin.physics.load_motor.LoadMotorParams`.
"""
from __future__ import annotations

from typing import Any, Sequence

from sensor_msgs.msg import JointState

from clutch_twin.bag.messages import JointStateEncoder
from clutch_twin.nodes.common import BENCH_QOS, declare_dataclass_parameters, run_node
from clutch_twin.nodes.wiring import (
    LOAD_TORQUE, LOAD_TORQUE_COMMAND, BenchNode, PeriodSchedule)
from clutch_twin.physics.load_motor import LoadMotor, LoadMotorParams

NODE_NAME = "load_motor"


class LoadMotorNode(BenchNode):
    """Load motor, stepped at the device period with the latest torque command."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params: LoadMotorParams = declare_dataclass_parameters(self, LoadMotorParams)
        self.motor = LoadMotor(self.params)
        self.command: float | None = None
        self.schedule = PeriodSchedule(self.period)
        self._pub = self.create_publisher(JointState, LOAD_TORQUE, BENCH_QOS)
        self._enc = JointStateEncoder(["load"])
        self.subscribe_command(LOAD_TORQUE_COMMAND, self._on_command)
        self.follow_commands([LOAD_TORQUE_COMMAND])
        self.subscribe_estop()
        self.follow_channel_speed("load_torque", "load")
        self._timer = self.period_timer(self._tick)
        self.announce(f"max {self.params.max_torque:g} N m")

    # ------------------------------------------------------------ callbacks
    def _on_command(self, value: float) -> None:
        self.command = value

    def on_estop(self, active: bool) -> None:
        if active:
            self.motor.estop()
            self._publish(self.schedule.stamp_ns or self.now_ns())
        else:
            self.motor.reset()

    def _publish(self, stamp: int) -> None:
        self._pub.publish(self._enc.encode(stamp, (), (), (self.motor.torque,)))

    def _tick(self) -> None:
        n = self.schedule.due(self.now_ns())
        if not n:
            return
        step, dt, w, cmd = self.motor.step, self.period, self.speed, self.command
        started = self.bench_started
        for _ in range(n):
            stamp = self.schedule.next_stamp()
            if started:
                step(dt, w, cmd)
        self._publish(stamp)


def create_node(**node_kwargs: Any) -> LoadMotorNode:
    """The ``load_motor`` node (see :mod:`clutch_twin.nodes.table`)."""
    return LoadMotorNode(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
