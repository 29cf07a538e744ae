"""Trace-driven plant: replace device outputs with a recorded or imported trace.

``clutch-twin run ... --drive-from BAG --drive-topics SPEC[,SPEC...]`` validates
the clutch plant against a measured run independently of the models upstream
of it.  Each SPEC names a topic of the bag (DESIGN §3 names, relative to
``/bench``), optionally ``:JOINT`` for a JointState:

* ``truth/pressure/<k>`` or ``sensors/pressure/<k>``: pack k's piston pressure
  [Pa] is imposed on the hydraulics every device period (clamp force, kiss point
  and contact follow from it);
* ``sensors/torque_speed/input``, ``truth/joint_states:input_shaft`` or
  ``truth/joint_states:motor``: the shaft speed [rad/s] becomes the drive's speed
  set-point (the drive's own controller follows it, as on the bench);
* ``truth/joint_states:brake``: the brake torque magnitude [N·m] replaces the
  powder-brake model's output.

Trace time is the bag's header stamps relative to the bag's first message, so a
trace recorded or imported from t = 0 lines up with the run's t = 0; values are
interpolated linearly and held beyond the ends.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..bag.reader import BagReadError, read_topics
from ..bag.writer import BagError


class DriveError(BagError):
    """A ``--drive-topics`` entry names something the bag cannot supply."""


Trace = Callable[[float], float]


def _trace(t: np.ndarray, v: np.ndarray, what: str, path: Path) -> Trace:
    ok = np.isfinite(v)
    t, v = t[ok], v[ok]
    if t.size == 0:
        raise DriveError(f"{path}: {what}: the trace has no finite samples")
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    t, v = np.ascontiguousarray(t), np.ascontiguousarray(v)

    def value(x: float) -> float:
        return float(np.interp(x, t, v))
    return value


@dataclass
class DriveTraces:
    """Functions of run time [s] replacing device outputs."""
    pressure: dict[str, Trace] = field(default_factory=dict)
    motor_speed: Trace | None = None
    brake_torque: Trace | None = None

    @property
    def empty(self) -> bool:
        return not self.pressure and self.motor_speed is None and self.brake_torque is None


def load_drive(bag: str | Path, specs: Sequence[str], packs: Sequence[str]) -> DriveTraces:
    """Read the traces named by ``specs`` from ``bag``."""
    path = Path(bag)
    if not specs:
        raise DriveError(f"{path}: --drive-topics names no topic")
    wanted = {}
    for spec in specs:
        topic, _, joint = spec.strip().partition(":")
        topic = topic.strip().lstrip("/")
        if topic.startswith("bench/"):
            topic = topic[len("bench/"):]
        wanted[spec] = (topic, joint.strip())
    try:
        data = read_topics(path)
    except BagReadError as exc:
        raise DriveError(str(exc)) from None
    by_rel = {name.split("/bench/", 1)[-1] if name.startswith("/bench/") else name.lstrip("/"): td
              for name, td in data.items()}
    if not by_rel:
        raise DriveError(f"{path}: the bag has no messages")
    t0 = min(float(td.t[0]) for td in by_rel.values() if len(td.t))
    out = DriveTraces()
    for spec, (topic, joint) in wanted.items():
        if topic not in by_rel:
            raise DriveError(f"{path}: --drive-topics {spec}: topic /bench/{topic} is not in the bag "
                             f"(topics: {', '.join(sorted(by_rel))})")
        td = by_rel[topic]
        t = np.asarray(td.t, dtype=float) - t0
        parts = topic.split("/")
        if parts[1:2] == ["pressure"] and parts[0] in ("truth", "sensors") and len(parts) == 3:
            pack = parts[2]
            if pack not in packs:
                raise DriveError(f"{path}: --drive-topics {spec}: unknown pack {pack!r} "
                                 f"(packs: {', '.join(packs)})")
            out.pressure[pack] = _trace(t, td.fields["fluid_pressure"], spec, path)
        elif topic == "sensors/torque_speed/input" and not joint:
            out.motor_speed = _trace(t, td.fields["velocity"][:, 0], spec, path)
        elif topic == "truth/joint_states" and joint in ("motor", "input_shaft", "brake"):
            if joint not in (td.names or []):
                raise DriveError(f"{path}: --drive-topics {spec}: joint {joint!r} not in {td.names}")
            col = td.names.index(joint)
            if joint == "brake":
                out.brake_torque = _trace(t, np.abs(td.fields["effort"][:, col]), spec, path)
            else:
                out.motor_speed = _trace(t, td.fields["velocity"][:, col], spec, path)
        else:
            raise DriveError(f"{path}: --drive-topics {spec}: cannot drive the plant from this "
                             "(use truth|sensors/pressure/<k>, sensors/torque_speed/input, "
                             "truth/joint_states:motor|input_shaft|brake)")
    return out
