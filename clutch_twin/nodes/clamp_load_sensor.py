"""Node ``clamp_load_sensor``: the clamp-load cell of every dry clutch.

Learns the dry clutches from the latched ``internal/actuator_info`` of
``clutch_actuator``; on each ``internal/clamp_force`` message (the
actuator's clamp load, effort [N], stamped with the actuator's model time)
it advances clutch ``k``'s channel (``dt`` from the stamps) and, when the
stamp enters a new period of ``rate``, publishes the reading -- the mean of
the sensor's internal samples since the previous one -- as
``sensors/clamp_load/<k>`` (geometry_msgs/WrenchStamped, ``force.z`` [N],
``frame_id`` = ``k``) with that stamp (1 kHz by default).  Channels and
noise seeds are those of the in-process bench (run seed 0).  Parameters:
``/**`` common ones and
:class:`~clutch_twin.physics.clamp_sensor.ClampLoadSensorParams`.
"""
from __future__ import annotations

from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from clutch_twin.bag.messages import CdrError
from clutch_twin.bag.wrench import encode_wrench_stamped
from clutch_twin.nodes.common import BENCH_QOS, declare_dataclass_parameters, run_node
from clutch_twin.nodes.names import ACTUATOR_INFO, sensor_clamp_load
from clutch_twin.nodes.status import parse_actuator_info
from clutch_twin.nodes.wiring import (
    CLAMP_FORCE, INFO_QOS, SAMPLES_QOS, BenchNode, JointStateDecoder, StampClock)
from clutch_twin.physics.clamp_sensor import ClampLoadSensorParams, clamp_load_sensor

NODE_NAME = "clamp_load_sensor"
SEED = 0


class ClampLoadSensor(BenchNode):
    """One clamp-load cell per dry clutch, driven by the actuator's clamp-load stream."""

    same_period_inputs = ("internal/",)

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params: ClampLoadSensorParams = declare_dataclass_parameters(
            self, ClampLoadSensorParams)
        #: clutch -> (sensor, publisher); filled from internal/actuator_info
        self.channels: dict[str, tuple[Any, Any]] = {}
        self.published = {k: 0 for k in self.packs}
        self.clock = StampClock(self.params.rate, self.period)
        self._decoder = JointStateDecoder()
        self.subscribe(DiagnosticStatus, ACTUATOR_INFO, self._on_info, INFO_QOS)
        self.subscribe(JointState, CLAMP_FORCE, self._on_load, SAMPLES_QOS, raw=True)
        self.announce(f"{self.params.rate:g} Hz")

    def _on_info(self, msg: DiagnosticStatus) -> None:
        try:
            clutches = parse_actuator_info(msg)
        except ValueError as exc:
            self.rejector.reject(ACTUATOR_INFO, str(exc))
            return
        for k in clutches:
            if k in self.packs and k not in self.channels:
                self.channels[k] = (
                    clamp_load_sensor(self.params, f"clamp_load/{k}", SEED),
                    self.create_publisher(WrenchStamped, sensor_clamp_load(k), BENCH_QOS))

    def _on_load(self, raw: bytes) -> None:
        try:
            stamp, names, _, _, effort = self._decoder.decode(raw)
        except CdrError as exc:
            self.rejector.reject(CLAMP_FORCE, str(exc))
            return
        loads = [(self.channels[k], f) for k, f in zip(names, effort) if k in self.channels]
        if not loads:
            return                      # a wet pack's clamp force, or no actuator info yet
        dt = self.sample_dt(self.clock, CLAMP_FORCE, stamp)
        if dt is None:
            return
        for (sensor, _), f in loads:
            if self.rejector.accept(CLAMP_FORCE, f, 0.0):
                sensor.update(dt, f)
        if self.clock.due(stamp):
            for k, (sensor, pub) in self.channels.items():
                pub.publish(encode_wrench_stamped(stamp, (0.0, 0.0, sensor.read()), frame_id=k))
                self.published[k] += 1


def create_node(**node_kwargs: Any) -> ClampLoadSensor:
    """The ``clamp_load_sensor`` node (see :mod:`clutch_twin.nodes.table`)."""
    return ClampLoadSensor(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
