"""Node ``temperature_sensor``: the infrared steel-plate temperature sensor of every pack.

On each ``truth/temperature/<k>`` message (100 Hz) it advances pack ``k``'s
sensor channel (``dt`` from the stamps) one device period at a time, the truth
interpolated linearly between the samples (in-process the sensor sees every period's
temperature); a timer at ``rate`` on the node's
ROS clock publishes one reading per pack that has reported as
``sensors/temperature/<k>`` (sensor_msgs/Temperature [°C]), stamped with the
node clock.  Channels and noise seeds are those of the in-process bench (run
seed 0).  The centrifugal dyno's IR thermometer (the section has ``at``: the element whose
temperature it reads, e.g. ``clutch``; ``label``: its name, default ``drum``) is one
more channel: ``truth/temperature/<at>`` in, ``sensors/temperature/<label>`` out, seeded
``temperature/<label>`` as in-process.  Parameters: ``/**`` common ones and
:class:`~clutch_twin.physics.sensors.TemperatureSensorParams`.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

from sensor_msgs.msg import Temperature

from clutch_twin.bag.messages import CdrError, decode_temperature, encode_temperature
from clutch_twin.nodes.common import BENCH_QOS, declare_dataclass_parameters, run_node
from clutch_twin.nodes.wiring import (
    SAMPLES_QOS, BenchNode, PeriodSchedule, StampClock, sensor_temperature, truth_temperature)
from clutch_twin.physics.sensors import TemperatureSensorParams, temperature_sensor

NODE_NAME = "temperature_sensor"
SEED = 0
#: at most this many device-period updates per truth sample (a long stamp gap: one step each)
MAX_SUBSTEPS = 1000


class TemperatureSensor(BenchNode):
    """One IR temperature sensor per pack; readings at ``rate`` from a timer."""

    same_period_inputs = ("truth/",)

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params: TemperatureSensorParams = declare_dataclass_parameters(
            self, TemperatureSensorParams)
        channels = {k: k for k in self.packs}           # sensor label -> truth element
        if "at" in self._parameter_overrides:           # the dyno's IR on the drum
            at = self.declare_parameter("at", "clutch").value
            channels[self.declare_parameter("label", "drum").value] = at
        self.sensors = {k: temperature_sensor(self.params, f"temperature/{k}", SEED)
                        for k in channels}
        self.published = {k: 0 for k in channels}
        self._pubs = {k: self.create_publisher(Temperature, sensor_temperature(k), BENCH_QOS)
                      for k in channels}
        for k, element in channels.items():
            self.subscribe(Temperature, truth_temperature(element), self._handler(k, element),
                           SAMPLES_QOS, raw=True)
        if self.lockstep is None:
            self._timer = self.timer(1.0 / self.params.rate, self._tick)
        else:   # lockstep: readings in the handshake, every `every`-th device period
            self.schedule = PeriodSchedule(self.period)
            self._every = max(1, int(round(1.0 / (self.params.rate * self.period))))
            self._timer = self.period_timer(self._lockstep_tick)
        self.announce(f"{self.params.rate:g} Hz")

    def _handler(self, k: str, element: str) -> Callable[[bytes], None]:
        sensor = self.sensors[k]
        clock = StampClock(self.params.rate, self.period)
        topic = truth_temperature(element)

        def on_truth(raw: bytes) -> None:
            try:
                stamp, temperature, _ = decode_temperature(raw)
            except CdrError as exc:
                self.rejector.reject(topic, str(exc))
                return
            if not self.rejector.accept(topic, temperature, -273.15):
                return
            dt = self.sample_dt(clock, topic, stamp)
            if dt is None:
                return
            before, last[0] = last[0], temperature
            n = min(MAX_SUBSTEPS, int(round(dt / self.period))) if before is not None else 1
            if n <= 1:
                sensor.update(dt, temperature)
                return
            # one update per device period, the truth interpolated linearly between its
            # samples, as the in-process bench updates the sensor every period
            h = dt / n
            for i in range(1, n + 1):
                sensor.update(h, before + (temperature - before) * (i / n))
        last: list[float | None] = [None]
        return on_truth

    def _lockstep_tick(self) -> None:
        if self.schedule.due(self.now_ns()):
            stamp = self.schedule.next_stamp()
            if self.schedule.index % self._every == 0:
                self._publish(stamp)

    def _tick(self) -> None:
        self._publish(self.now_ns())

    def _publish(self, stamp: int) -> None:
        for k, sensor in self.sensors.items():
            if sensor.value is not None:
                self._pubs[k].publish(encode_temperature(stamp, sensor.read()))
                self.published[k] += 1

    def sensor_channels(self) -> dict[str, Any]:
        """The channels on ``/diagnostics`` (saturation)."""
        return {s.name: s for s in self.sensors.values()}


def create_node(**node_kwargs: Any) -> TemperatureSensor:
    """The ``temperature_sensor`` node (see :mod:`clutch_twin.nodes.table`)."""
    return TemperatureSensor(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
