"""Node ``drive_motor``: the drive motor or engine of the bench (``DriveMotor``).

Subscribes ``motor/speed_command`` [rad/s], ``motor/torque_limit`` [N·m]
(std_msgs/Float64), ``estop`` and ``truth/joint_states``, whose ``motor``
joint velocity (or that of the inertia ``internal/bench_info`` names as
``at.motor_torque``, e.g. the dry rig's ``flywheel`` or the dyno's ``drive``) is the
drive's own speed feedback (its encoder).  Every device
period it steps the drive model and, once per tick, publishes the torque on
its rotor as ``internal/motor_torque`` (sensor_msgs/JointState, one joint
``motor``, effort [N·m]) for the plant; on ``estop`` it goes to
``DriveMotor.estop()`` and publishes the torque at once.  Until the first
speed command the diesel governs at ``governed_speed`` and the electric
drive holds 0 rad/s (the model's own default); the torque limit is absent
until one arrives; the model holds until the bench starts.  Runs the command
watchdog (wiring doc).  Parameters:
``/**`` common ones and :class:`~clutch_twin.physics.motor.DriveMotorParams`.
"""
from __future__ import annotations

from typing import Any, Sequence

from sensor_msgs.msg import JointState

from clutch_twin.bag.messages import JointStateEncoder
from clutch_twin.nodes.common import BENCH_QOS, declare_dataclass_parameters, run_node
from clutch_twin.nodes.wiring import (
    MOTOR_TORQUE, SPEED_COMMAND, TORQUE_LIMIT, BenchNode, PeriodSchedule)
from clutch_twin.physics.motor import DriveMotor, DriveMotorParams

NODE_NAME = "drive_motor"


class DriveMotorNode(BenchNode):
    """Drive motor / engine, stepped at the device period with the latest commands."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params: DriveMotorParams = declare_dataclass_parameters(self, DriveMotorParams)
        self.motor = DriveMotor(self.params)
        self.speed_command: float | None = None
        self.torque_limit: float | None = None
        self.schedule = PeriodSchedule(self.period)
        self._pub = self.create_publisher(JointState, MOTOR_TORQUE, BENCH_QOS)
        self._enc = JointStateEncoder(["motor"])
        self.enable_trips()
        self.subscribe_command(SPEED_COMMAND, self._on_speed_command)
        self.subscribe_command(TORQUE_LIMIT, self._on_torque_limit)
        self.follow_commands([SPEED_COMMAND, TORQUE_LIMIT], watchdog=True)
        self.subscribe_estop()
        self.follow_channel_speed("motor_torque", "motor")
        self._timer = self.period_timer(self._tick)
        self.announce(f"{self.params.motor_type} drive")

    # ------------------------------------------------------------ callbacks
    def _on_speed_command(self, value: float) -> None:
        self.speed_command = value

    def _on_torque_limit(self, value: float) -> None:
        self.torque_limit = value

    def on_estop(self, active: bool) -> None:
        if active:
            self.motor.estop()
            self._publish(self.schedule.stamp_ns or self.now_ns())
        else:
            self.motor.reset()

    def _publish(self, stamp: int) -> None:
        self._pub.publish(self._enc.encode(stamp, (), (), (self.motor.torque,)))

    def _tick(self) -> None:
        now = self.now_ns()
        n = self.schedule.due(now)
        if n:
            step, dt, w = self.motor.step, self.period, self.speed
            cmd, limit = self.speed_command, self.torque_limit
            started = self.bench_started
            for _ in range(n):
                stamp = self.schedule.next_stamp()
                if started:
                    step(dt, w, cmd, limit)
            self._publish(stamp)
        self.check_watchdog(now)


def create_node(**node_kwargs: Any) -> DriveMotorNode:
    """The ``drive_motor`` node (see :mod:`clutch_twin.nodes.table`)."""
    return DriveMotorNode(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
