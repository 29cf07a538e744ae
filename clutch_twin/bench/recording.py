"""Writing the bench's topics (DESIGN §3) into a bag, serialized once with the fast encoders."""
from __future__ import annotations

from typing import Mapping, Sequence

from ..bag.messages import (JointStateEncoder, encode_bool, encode_float64, encode_fluid_pressure,
                            encode_status, encode_temperature)
from ..bag.topics import STATUS_LEVELS, bench_topics, full_name
from ..bag.writer import BagWriter


class BenchRecording:
    """Topic handles and encoders of every bench topic for one writer.

    ``write_*`` take the stamp in ns of the bench clock; the log time written
    into the bag equals the stamp (simulated time in-process).
    """

    def __init__(self, writer: BagWriter, packs: Sequence[str], joint_names: Sequence[str],
                 namespace: str = "/bench") -> None:
        self.writer = writer
        self.handles = {}
        for spec in bench_topics(packs):
            if spec.direction == "clock":
                continue
            self.handles[spec.name] = writer.add_topic(full_name(spec.name, namespace), spec.msgtype)
        self._truth = JointStateEncoder(list(joint_names))
        self._shaft = {"input": JointStateEncoder(["input_shaft"]),
                       "output": JointStateEncoder(["output_shaft"])}
        self.count = 0

    def _put(self, rel: str, stamp_ns: int, data: bytes) -> None:
        self.writer.write(self.handles[rel], stamp_ns, data)
        self.count += 1

    def truth_joints(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
                     effort: Sequence[float]) -> None:
        self._put("truth/joint_states", stamp_ns, self._truth.encode(stamp_ns, position, velocity, effort))

    def shaft(self, which: str, stamp_ns: int, speed: float, torque: float) -> None:
        """``sensors/torque_speed/<which>``: velocity = speed [rad/s], effort = torque [N·m]."""
        self._put(f"sensors/torque_speed/{which}", stamp_ns,
                  self._shaft[which].encode(stamp_ns, (), (speed,), (torque,)))

    def pressure(self, kind: str, pack: str, stamp_ns: int, value: float, variance: float = 0.0) -> None:
        """``kind`` = ``truth`` or ``sensors``; value [Pa]."""
        self._put(f"{kind}/pressure/{pack}", stamp_ns, encode_fluid_pressure(stamp_ns, value, variance))

    def temperature(self, kind: str, pack: str, stamp_ns: int, value: float, variance: float = 0.0) -> None:
        """``kind`` = ``truth`` or ``sensors``; value [degC]."""
        self._put(f"{kind}/temperature/{pack}", stamp_ns, encode_temperature(stamp_ns, value, variance))

    def command(self, rel: str, stamp_ns: int, value: float) -> None:
        self._put(rel, stamp_ns, encode_float64(value))

    def estop(self, stamp_ns: int, value: bool) -> None:
        self._put("estop", stamp_ns, encode_bool(value))

    def status(self, stamp_ns: int, program: str, state: str, step: int, step_name: str,
               reason: str, hardware_id: str = "controller", extra: Mapping[str, str] | None = None) -> None:
        level = STATUS_LEVELS["ERROR"] if state == "aborted" else STATUS_LEVELS["OK"]
        values = {"step": str(step), "step_name": step_name, "state": state, "reason": reason}
        if extra:
            values.update(extra)
        self._put("controller/status", stamp_ns, encode_status(program, level, state, hardware_id, values))
