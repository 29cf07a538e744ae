"""Node ``solenoid_valve``: the valve, line and piston of every pack (``ClutchHydraulics``).

Subscribes ``valve/<k>/command`` (std_msgs/Float64, 0 drained .. 1 full line
pressure) and ``estop``; every device period it steps each pack's hydraulics
with the latest accepted command and publishes ``truth/pressure/<k>``
(sensor_msgs/FluidPressure [Pa], one per period) and, once per tick,
``internal/clamp_force`` (sensor_msgs/JointState, names = packs, position =
piston travel [m], effort = clamp force on the plates [N]) for the plant.
It also runs the command watchdog and holds the hydraulics at rest until the
bench starts (wiring doc), so it listens to every command topic and to
``controller/status``.  Parameters: ``/**`` common ones,
``<k>.*`` of :class:`~clutch_twin.physics.hydraulics.HydraulicParams`.
"""
from __future__ import annotations

from typing import Any, Sequence

from sensor_msgs.msg import FluidPressure, JointState

from clutch_twin.bag.messages import JointStateEncoder, encode_fluid_pressure
from clutch_twin.nodes.common import BENCH_QOS, declare_dataclass_parameters, run_node
from clutch_twin.nodes.wiring import (
    CLAMP_FORCE, BenchNode, PeriodSchedule, truth_pressure, valve_command)
from clutch_twin.physics.hydraulics import ClutchHydraulics, HydraulicParams

NODE_NAME = "solenoid_valve"


class SolenoidValve(BenchNode):
    """Valve + line + piston of every pack, stepped at the device period."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params: dict[str, HydraulicParams] = {
            k: declare_dataclass_parameters(self, HydraulicParams, f"{k}.") for k in self.packs}
        self.valves = {k: ClutchHydraulics(self.params[k]) for k in self.packs}
        self.commands = {k: 0.0 for k in self.packs}
        self.schedule = PeriodSchedule(self.period)
        self._pressure_pubs = [(self.valves[k], self.create_publisher(
            FluidPressure, truth_pressure(k), BENCH_QOS)) for k in self.packs]
        self._force_pub = self.create_publisher(JointState, CLAMP_FORCE, BENCH_QOS)
        self._force_enc = JointStateEncoder(self.packs)
        self.enable_trips()
        self.subscribe_channel_commands({k: valve_command(k) for k in self.packs}, self.commands)
        self.subscribe_estop()
        self._timer = self.period_timer(self._tick)
        self.announce()

    # ------------------------------------------------------------ callbacks
    def on_estop(self, active: bool) -> None:
        for v in self.valves.values():
            if active:
                v.drain_now()
            else:
                v.reset()

    def _tick(self) -> None:
        now = self.now_ns()
        n = self.schedule.due(now)
        if n:
            dt = self.period
            cmd = self.commands
            started = self.bench_started
            for _ in range(n):
                stamp = self.schedule.next_stamp()
                if started:
                    for k, v in self.valves.items():
                        v.step(dt, cmd[k])
                for v, pub in self._pressure_pubs:
                    pub.publish(encode_fluid_pressure(stamp, v.pressure))
            vs = self.valves.values()
            self._force_pub.publish(self._force_enc.encode(
                stamp, [v.position for v in vs], (), [v.normal_force for v in vs]))
        self.check_watchdog(now)


def create_node(**node_kwargs: Any) -> SolenoidValve:
    """The ``solenoid_valve`` node (see :mod:`clutch_twin.nodes.table`)."""
    return SolenoidValve(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
