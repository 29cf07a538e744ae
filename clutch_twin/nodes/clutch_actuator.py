"""Node ``clutch_actuator``: the release actuator of every dry clutch (``ClutchActuator``).

Subscribes ``actuator/<k>/command`` (std_msgs/Float64, 0 released .. 1
engaged, DESIGN §3) and ``estop``; every device period it steps each dry
clutch's actuator (first-order bearing-travel lag, diaphragm spring in series
with the cushion: :mod:`clutch_twin.physics.actuator`,
:mod:`clutch_twin.physics.clamp_load`) with the latest accepted command and,
once per tick, publishes ``internal/clamp_force`` (sensor_msgs/JointState,
names = the dry clutches, position = bearing travel [m], effort = clamp load
[N]) -- the topic the solenoid valve feeds for a wet pack; the plant and the
``clamp_load_sensor`` take the load from there.  At start it publishes
``internal/actuator_info`` once, latched (the dry clutches and their
``initial_command``), from which the controller starts its program and the
clamp-load sensor learns its channels.  Before the first command the
actuator holds its ``initial_command`` (the kiss point of the dry rig); the
model holds until the bench starts; ``estop`` releases the clutch.  Runs the
command watchdog (wiring doc).  Parameters: ``/**`` common ones, for every
pack ``k`` with a section ``k.*`` of
:class:`~clutch_twin.physics.actuator.ClutchActuatorParams` and ``k.clamp_load.*``
of :class:`~clutch_twin.physics.clamp_load.ClampLoadParams` (as ``clutch-twin run``
reads ``/**/clutch_actuator``).
"""
from __future__ import annotations

from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import JointState

from clutch_twin.bag.messages import JointStateEncoder
from clutch_twin.nodes.common import BENCH_QOS, NodeParamError, declare_dataclass_parameters, run_node
from clutch_twin.nodes.names import ACTUATOR_INFO, actuator_command
from clutch_twin.nodes.status import actuator_info_status
from clutch_twin.nodes.wiring import CLAMP_FORCE, INFO_QOS, BenchNode, PeriodSchedule
from clutch_twin.physics.actuator import ClutchActuator, ClutchActuatorParams
from clutch_twin.physics.clamp_load import ClampLoadParams
from clutch_twin.physics.params import ParamError

NODE_NAME = "clutch_actuator"


class ClutchActuatorNode(BenchNode):
    """Release actuator + clamp-load curve of every dry clutch, stepped at the device period."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        given = {name.partition(".")[0] for name in self._parameter_overrides}
        self.clutches = [k for k in self.packs if k in given]
        if not self.clutches:
            raise NodeParamError("packs", f"no pack has a {NODE_NAME} section <k>.* "
                                 f"(packs: {', '.join(self.packs)})")
        self.actuators: dict[str, ClutchActuator] = {}
        for k in self.clutches:
            params = declare_dataclass_parameters(self, ClutchActuatorParams, f"{k}.")
            clamp = declare_dataclass_parameters(self, ClampLoadParams, f"{k}.clamp_load.")
            try:
                self.actuators[k] = ClutchActuator(params, clamp)
            except (ParamError, ValueError) as exc:
                raise NodeParamError(f"{k}.clamp_load", str(exc)) from None
        self.commands: dict[str, float | None] = {k: None for k in self.clutches}
        self.schedule = PeriodSchedule(self.period)
        self._force_pub = self.create_publisher(JointState, CLAMP_FORCE, BENCH_QOS)
        self._force_enc = JointStateEncoder(self.clutches)
        self._info_pub = self.create_publisher(DiagnosticStatus, ACTUATOR_INFO, INFO_QOS)
        self.enable_trips()
        self.subscribe_channel_commands({k: actuator_command(k) for k in self.clutches}, self.commands)
        self.subscribe_estop()
        self._info_pub.publish(actuator_info_status(
            {k: a.command for k, a in self.actuators.items()}, self.get_name()))
        self._timer = self.period_timer(self._tick)
        self.announce("dry clutches " + ", ".join(
            f"{k} (W_max {a.w_max:.0f} N)" for k, a in self.actuators.items()))

    # ------------------------------------------------------------ callbacks
    def on_estop(self, active: bool) -> None:
        for a in self.actuators.values():
            if active:
                a.estop()
            else:
                a.reset()

    def _tick(self) -> None:
        now = self.now_ns()
        n = self.schedule.due(now)
        if n:
            dt = self.period
            cmd = self.commands
            started = self.bench_started
            items = list(self.actuators.items())
            for _ in range(n):
                stamp = self.schedule.next_stamp()
                if started:
                    for k, a in items:
                        a.step(dt, cmd[k])
            acts = self.actuators.values()
            self._force_pub.publish(self._force_enc.encode(
                stamp, [a.travel for a in acts], (), [a.load for a in acts]))
        self.check_watchdog(now)


def create_node(**node_kwargs: Any) -> ClutchActuatorNode:
    """The ``clutch_actuator`` node (see :mod:`clutch_twin.nodes.table`)."""
    return ClutchActuatorNode(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
