"""Node ``torque_speed_sensor``: the torque/speed sensors on the input and output shafts.

On each ``truth/joint_states`` message it advances the four sensor channels
(speed and torque of the network inertias ``input_at`` and ``output_at``, by
default ``input_shaft`` and ``output_shaft``; ``dt`` from the
stamps) and, when the stamp enters a new period of ``rate``, publishes one
reading per shaft: ``sensors/torque_speed/input`` and ``.../output``
(sensor_msgs/JointState, one joint ``input_shaft`` / ``output_shaft``,
velocity [rad/s], effort [N·m], no position), stamped with the truth stamp.
Channels and noise seeds are those of the in-process bench (run seed 0).
On the centrifugal dyno (the section has ``drive_at``; :mod:`clutch_twin.bench.centrifugal`)
it is the dyno's tachometers and torque meter instead, as in-process:
``sensors/tachometers`` (joints ``drive``, ``spider``, ``drum``: the speeds of
``drive_at``, ``spider_at``, ``drum_at``) and ``sensors/torque_speed/load`` (joint
``load``: speed and torque of ``output_at``).
Parameters: ``/**`` common ones and
:class:`~clutch_twin.physics.sensors.TorqueSpeedSensorParams`.
"""
from __future__ import annotations

from typing import Any, Sequence

from sensor_msgs.msg import JointState

from clutch_twin.bag.messages import CdrError, JointStateEncoder
from clutch_twin.nodes.common import BENCH_QOS, declare_dataclass_parameters, run_node
from clutch_twin.nodes.wiring import (
    LOAD_SHAFT, SAMPLES_QOS, SHAFT_JOINTS, SHAFT_TOPICS, TACHOMETERS, TRUTH_JOINTS, BenchNode, JointStateDecoder, StampClock,
    joint_columns)
from clutch_twin.physics.sensors import TorqueSpeedSensorParams, speed_sensor, torque_sensor

NODE_NAME = "torque_speed_sensor"
SEED = 0
#: the centrifugal dyno's tachometers (``sensors/tachometers`` joints), each on ``<name>_at``
DYNO_TACHOMETERS = ("drive", "spider", "drum")


class TorqueSpeedSensor(BenchNode):
    """Input and output shaft torque/speed sensors, driven by the truth stream."""

    same_period_inputs = ("truth/",)

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params: TorqueSpeedSensorParams = declare_dataclass_parameters(
            self, TorqueSpeedSensorParams)
        p = self.params
        self.shafts = {}
        if "drive_at" in self._parameter_overrides:
            self._init_dyno(p)
            return
        # the network inertia each sensor sits on (``input_at``/``output_at``, as in-process);
        # the published joint keeps the side's name (``input_shaft``/``output_shaft``)
        self._at = {"input": p.input_at, "output": p.output_at}
        for side, joint in SHAFT_JOINTS.items():
            self.shafts[side] = (speed_sensor(p, joint, SEED), torque_sensor(p, joint, SEED),
                                 JointStateEncoder([joint]),
                                 self.create_publisher(JointState, SHAFT_TOPICS[side], BENCH_QOS))
        self.clock = StampClock(p.rate, self.period)
        self.published = 0
        self._decoder = JointStateDecoder()
        self._names: tuple[str, ...] | None = None
        self._index: list[tuple[Any, ...]] = []
        self.subscribe(JointState, TRUTH_JOINTS, self._on_truth, SAMPLES_QOS, raw=True)
        self.announce(f"{self.params.rate:g} Hz")

    def _init_dyno(self, p: TorqueSpeedSensorParams) -> None:
        at = {k: self.declare_parameter(f"{k}_at", k).value for k in DYNO_TACHOMETERS}
        self.declare_parameter("clutch", "clutch")
        self._tach = [(at[k], speed_sensor(p, f"tachometer/{k}", SEED)) for k in DYNO_TACHOMETERS]
        self._load = (p.output_at, speed_sensor(p, "load_shaft", SEED),
                      torque_sensor(p, "load_shaft", SEED))
        self._tach_enc = JointStateEncoder(list(DYNO_TACHOMETERS))
        self._load_enc = JointStateEncoder(["load"])
        self._tach_pub = self.create_publisher(JointState, TACHOMETERS, BENCH_QOS)
        self._load_pub = self.create_publisher(JointState, LOAD_SHAFT, BENCH_QOS)
        self.clock = StampClock(p.rate, self.period)
        self.published = 0
        self._decoder = JointStateDecoder()
        self._names = None
        self._cols: list[int] = []
        self.subscribe(JointState, TRUTH_JOINTS, self._on_dyno_truth, SAMPLES_QOS, raw=True)
        self.announce(f"{p.rate:g} Hz, dyno tachometers and torque meter")

    def _on_dyno_truth(self, raw: bytes) -> None:
        try:
            stamp, names, _, vel, eff = self._decoder.decode(raw)
            if names is not self._names:
                joints = [j for j, _ in self._tach] + [self._load[0]]
                self._names, self._cols = names, joint_columns(names, joints)
        except (CdrError, KeyError) as exc:
            self.rejector.reject(TRUTH_JOINTS, str(exc))
            return
        dt = self.sample_dt(self.clock, TRUTH_JOINTS, stamp)
        if dt is None:
            return
        cols = self._cols
        for (_, sensor), i in zip(self._tach, cols):
            sensor.update(dt, vel[i])
        _, speed, torque = self._load
        speed.update(dt, vel[cols[-1]])
        torque.update(dt, eff[cols[-1]])
        if self.clock.due(stamp):
            self._tach_pub.publish(self._tach_enc.encode(
                stamp, (), [sensor.read() for _, sensor in self._tach], ()))
            self._load_pub.publish(self._load_enc.encode(stamp, (), (speed.read(),),
                                                         (torque.read(),)))
            self.published += 1

    def _bind(self, names: tuple[str, ...]) -> None:
        cols = joint_columns(names, [self._at[s] for s in SHAFT_JOINTS])
        self._names = names
        self._index = [(i, *self.shafts[s]) for i, s in zip(cols, SHAFT_JOINTS)]

    def _on_truth(self, raw: bytes) -> None:
        try:
            stamp, names, _, vel, eff = self._decoder.decode(raw)
            if names is not self._names:
                self._bind(names)
        except (CdrError, KeyError) as exc:
            self.rejector.reject(TRUTH_JOINTS, str(exc))
            return
        dt = self.sample_dt(self.clock, TRUTH_JOINTS, stamp)
        if dt is None:
            return
        for i, speed, torque, _, _ in self._index:
            speed.update(dt, vel[i])
            torque.update(dt, eff[i])
        if self.clock.due(stamp):
            for _, speed, torque, enc, pub in self._index:
                pub.publish(enc.encode(stamp, (), (speed.read(),), (torque.read(),)))
            self.published += 1

    def sensor_channels(self) -> dict[str, Any]:
        """The channels on ``/diagnostics`` (saturation)."""
        return {ch.name: ch for speed, torque, *_ in self.shafts.values() for ch in (speed, torque)}


def create_node(**node_kwargs: Any) -> TorqueSpeedSensor:
    """The ``torque_speed_sensor`` node (see :mod:`clutch_twin.nodes.table`)."""
    return TorqueSpeedSensor(**node_kwargs)


def main(args: Sequence[str] | None = None) -> int:
    return run_node(create_node, args)


if __name__ == "__main__":
    raise SystemExit(main())
