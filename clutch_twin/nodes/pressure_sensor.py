"""Node ``pressure_sensor``: the piston-line pressure sensor of every pack.

On each ``truth/pressure/<k>`` message it advances pack ``k``'s sensor
channel (``dt`` from the stamps) and, when the stamp enters a new period of
``rate``, publishes the reading -- the mean of the sensor's internal samples
since the previous one -- as ``sensors/pressure/<k>``
(sensor_msgs/FluidPressure [Pa]) with the truth stamp.  Channels and noise
seeds are those of the in-process bench (run seed 0).  Parameters: ``/**``
common ones and :class:`~clutch_twin.physics.sensors.PressureSensorParams`.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

from sensor_msgs.msg import FluidPressure

from clutch_twin.bag.messages import CdrError, decode_fluid_pressure, encode_fluid_pressure
from clutch_twin.nodes.common import BENCH_QOS, declare_dataclass_parameters, run_node
from clutch_twin.nodes.wiring import (
    SAMPLES_QOS, BenchNode, StampClock, sensor_pressure, truth_pressure)
from clutch_twin.physics.sensors import PressureSensorParams, pressure_sensor

NODE_NAME = "pressure_sensor"
SEED = 0


class PressureSensor(BenchNode):
    """One pressure sensor per pack, driven by the truth pressure streams."""

    same_period_inputs = ("truth/",)

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params: PressureSensorParams = declare_dataclass_parameters(
            self, PressureSensorParams)
        self.sensors = {k: pressure_sensor(self.params, f"pressure/{k}", SEED)
                        for k in self.packs}
        self.published = {k: 0 for k in self.packs}
        for k in self.packs:
            pub = self.create_publisher(FluidPressure, sensor_pressure(k), BENCH_QOS)
            self.subscribe(FluidPressure, truth_pressure(k), self._handler(k, pub), SAMPLES_QOS,
                           raw=True)
        self.announce(f"{self.params.rate:g} Hz")

    def _handler(self, k: str, pub: Any) -> Callable[[bytes], None]:
        sensor = self.sensors[k]
        clock = StampClock(self.params.rate, self.period)
        topic = truth_pressure(k)

        def on_truth(raw: bytes) -> None:
            try:
                stamp, pressure, _ = decode_fluid_pressure(raw)
            except CdrError as exc:
                self.rejector.reject(topic, str(exc))
                return
            if not self.rejector.accept(topic, pressure):
                return
            dt = self.sample_dt(clock, topic, stamp)
            if dt is None:
                return
            sensor.update(dt, pressure)
            if clock.due(stamp):
                pub.publish(encode_fluid_pressure(stamp, sensor.read()))
                self.published[k] += 1
        return on_truth

    def sensor_channels(self) -> dict[str, Any]:
        """The channels on ``/diagnostics`` (saturation)."""
        return {s.name: s for s in self.sensors.values()}


def create_node(**node_kwargs: Any) -> PressureSensor:
    """The ``pressure_sensor`` node (see :mod:`clutch_twin.nodes.table`)."""
    return PressureSensor(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
