"""Node ``accelerometer``: the housing accelerometers of the centrifugal dyno (``Accelerometer``).

One :class:`~clutch_twin.physics.accelerometer.Accelerometer` per sensor of the
params-file section ``accelerometer`` (``<name>.<key>`` ->
:class:`~clutch_twin.physics.accelerometer.AccelerometerParams`), seeded as
in-process (run seed 0).  On every ``truth/joint_states`` sample it feeds each
model what the in-process bench feeds it after each device period: the drum's
angular acceleration (velocity difference of the joint ``drum_at`` over the
stamp difference), the speeds and angles of ``spider_at`` and ``drive_at``.

Rate over DDS: the models produce their samples at ``sample_rate`` (the study's
5120 Hz, as in-process) in batches of 50 device periods; each sample is
published as one ``sensors/acceleration/<name>`` message (sensor_msgs/Imu,
``linear_acceleration.z``, frame ``<name>``, stamped with the sample time; QoS ``burst``,
reliable keep-last 1000, so that no sample of a batch is overwritten before it is sent), so
the topic carries the full rate in bursts of about 256 messages every 50 ms of
bench time (README "Centrifugal dyno over DDS" gives the rate measured in the
bag).  With the common ``record_accelerometers: false`` the node publishes
nothing (the in-process bench then has no accelerometers either).
Parameters: ``/**`` common ones, ``record_accelerometers``, ``drive_at``,
``spider_at``, ``drum_at`` (truth joints, defaults as the tachometers') and the
sensors' ``<name>.*``.
"""
from __future__ import annotations

from typing import Any, Sequence

from rcl_interfaces.msg import ParameterDescriptor
from sensor_msgs.msg import Imu, JointState

from clutch_twin.bag.imu import encode_imu_block
from clutch_twin.bag.messages import CdrError
from clutch_twin.nodes.common import NodeParamError, declare_dataclass_parameters, qos, run_node
from clutch_twin.nodes.wiring import (
    SAMPLES_QOS, TRUTH_JOINTS, BenchNode, JointStateDecoder, StampClock, joint_columns,
    sensor_acceleration)
from clutch_twin.physics.accelerometer import Accelerometer, AccelerometerParams

NODE_NAME = "accelerometer"
#: keep-last 1000: a whole batch (50 periods, ~256 samples per sensor) fits the writer history
BURST_QOS = qos("burst")
SEED = 0
NS = 1_000_000_000
#: node parameters besides the sensors: name -> default
OWN = {"record_accelerometers": True, "drive_at": "drive", "spider_at": "spider",
       "drum_at": "drum"}


class AccelerometerNode(BenchNode):
    """Every housing accelerometer of the bench, driven by the truth stream."""

    same_period_inputs = ("truth/",)

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        own = {k: self.declare_parameter(k, v, ParameterDescriptor(read_only=True)).value
               for k, v in OWN.items()}
        names = sorted({k.split(".", 1)[0] for k in self._parameter_overrides
                        if "." in k and not k.startswith("qos_overrides.")
                        and k.split(".", 1)[0] not in ("lockstep_nodes",)})
        self.sensors: dict[str, tuple[Accelerometer, Any]] = {}
        for name in names if own["record_accelerometers"] else ():
            params = declare_dataclass_parameters(self, AccelerometerParams, f"{name}.")
            try:
                model = Accelerometer(params, name, SEED)
            except ValueError as exc:
                raise NodeParamError(name, str(exc)) from None
            self.sensors[name] = (model, self.create_publisher(Imu, sensor_acceleration(name),
                                                                BURST_QOS))
        self._joints = (own["drum_at"], own["spider_at"], own["drive_at"])
        self.clock = StampClock(1.0 / self.period, self.period)
        self._decoder = JointStateDecoder()
        self._names: tuple[str, ...] | None = None
        self._index: tuple[int, int, int] = (0, 0, 0)
        self._w_drum: float | None = None
        self.published = {name: 0 for name in self.sensors}
        if self.sensors:
            self.subscribe(JointState, TRUTH_JOINTS, self._on_truth, SAMPLES_QOS, raw=True)
        self.announce(", ".join(f"{n} {m.params.sample_rate:g} Hz"
                                for n, (m, _) in self.sensors.items()) or "not recording")

    def _bind(self, names: tuple[str, ...]) -> None:
        self._index = tuple(joint_columns(names, self._joints))
        self._names = names

    def _on_truth(self, raw: bytes) -> None:
        try:
            stamp, names, pos, vel, _ = self._decoder.decode(raw)
            if names is not self._names:
                self._bind(names)
        except (CdrError, KeyError) as exc:
            self.rejector.reject(TRUTH_JOINTS, str(exc))
            return
        dt = self.sample_dt(self.clock, TRUTH_JOINTS, stamp)
        if dt is None:
            return
        i_drum, i_spider, i_drive = self._index
        wd = vel[i_drum]
        alpha = 0.0 if self._w_drum is None or dt <= 0.0 else (wd - self._w_drum) / dt
        self._w_drum = wd
        t = stamp / NS
        for name, (model, pub) in self.sensors.items():
            ts, xs = model.advance(t, alpha, vel[i_spider], pos[i_spider], vel[i_drive],
                                   pos[i_drive])
            if len(ts):
                self._publish(name, pub, ts, xs)

    def _publish(self, name: str, pub: Any, ts: Any, xs: Any) -> None:
        stamps = (ts * NS).round().astype("int64")
        for row in encode_imu_block(stamps, xs, name):
            pub.publish(row.tobytes())
        self.published[name] += len(stamps)


def create_node(**node_kwargs: Any) -> AccelerometerNode:
    """The ``accelerometer`` node (see :mod:`clutch_twin.nodes.table`)."""
    return AccelerometerNode(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
