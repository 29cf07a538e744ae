"""The one table of bench topics (DESIGN §3).

The in-process runner, the device nodes, the recorder and the launch file all
take their topic names, message types and default rates from
:func:`bench_topics`, so the contract is written down once.  Names are relative
to :data:`NAMESPACE` except ``/clock``, which is absolute.  No ROS import here.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Sequence

NAMESPACE = "/bench"
"""Default namespace of every relative bench topic."""

FLOAT64_TYPE = "std_msgs/msg/Float64"
BOOL_TYPE = "std_msgs/msg/Bool"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
FLUID_PRESSURE_TYPE = "sensor_msgs/msg/FluidPressure"
TEMPERATURE_TYPE = "sensor_msgs/msg/Temperature"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
WRENCH_STAMPED_TYPE = "geometry_msgs/msg/WrenchStamped"
STATUS_TYPE = "diagnostic_msgs/msg/DiagnosticStatus"
"""Type of ``controller/status``.

``name`` = program name, ``level`` = :data:`STATUS_LEVELS` (OK/WARN/ERROR),
``message`` = state (one of :data:`STATUS_STATES`), ``hardware_id`` = the
controller's node name, ``values`` = KeyValue pairs with keys
:data:`STATUS_KEYS` (all values are strings, as KeyValue defines).
"""

STATUS_KEYS: tuple[str, ...] = ("step", "step_name", "state", "reason")
STATUS_STATES: tuple[str, ...] = ("idle", "running", "done", "aborted")
STATUS_LEVELS: dict[str, int] = {"OK": 0, "WARN": 1, "ERROR": 2}
"""``DiagnosticStatus.level`` byte values used by the controller."""

DIRECTIONS: tuple[str, ...] = ("command", "sensor", "truth", "status", "clock")

FIXED_JOINTS: tuple[str, ...] = ("motor", "input_shaft", "output_shaft", "brake")
"""Joints of ``truth/joint_states`` before the one-per-pack joints."""

_PACK_RE = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass(frozen=True)
class TopicSpec:
    """One bench topic.

    ``name`` is relative to the namespace (e.g. ``"sensors/pressure/k1"``)
    unless it starts with ``/`` (only ``/clock``).  ``rate_hz`` is the default
    publishing rate in Hz, ``None`` meaning "as sent" (event driven).
    """

    name: str
    msgtype: str
    rate_hz: float | None
    direction: str
    description: str

    def full_name(self, namespace: str = NAMESPACE) -> str:
        """Absolute topic name under ``namespace``."""
        return full_name(self.name, namespace)


def full_name(rel: str, namespace: str = NAMESPACE) -> str:
    """Absolute name of topic ``rel`` under ``namespace``.

    Names starting with ``/`` are absolute and returned unchanged; an empty
    namespace or ``"/"`` puts the topic at the root.
    """
    if rel.startswith("/"):
        return rel
    ns = namespace.strip("/")
    return f"/{ns}/{rel}" if ns else f"/{rel}"


def check_packs(packs: Sequence[str]) -> list[str]:
    """Validate clutch-pack names and return them as a list.

    Raises ``ValueError`` naming the pack for a name not matching
    ``^[a-z][a-z0-9_]*$``, a duplicate, a name that clashes with a fixed joint
    of ``truth/joint_states``, or for an empty list.
    """
    if isinstance(packs, str):
        raise ValueError(f"packs must be a sequence of pack names, got the string {packs!r}")
    names = list(packs)
    if not names:
        raise ValueError("packs: at least one clutch pack is required")
    seen: set[str] = set()
    for name in names:
        if not isinstance(name, str) or not _PACK_RE.match(name):
            raise ValueError(
                f"pack name {name!r} is invalid: it must match ^[a-z][a-z0-9_]*$ "
                "(lower case letter, then lower case letters, digits or _)")
        if name in FIXED_JOINTS:
            raise ValueError(
                f"pack name {name!r} clashes with the fixed joint {name!r} of truth/joint_states")
        if name in seen:
            raise ValueError(f"pack name {name!r} is given twice")
        seen.add(name)
    return names


def truth_joint_names(packs: Sequence[str]) -> list[str]:
    """Joint names of ``truth/joint_states``: fixed joints, then one per pack."""
    return [*FIXED_JOINTS, *check_packs(packs)]


def bench_topics(packs: Sequence[str], actuated: Sequence[str] = ()) -> list[TopicSpec]:
    """Every bench topic of DESIGN §3, in table order, ``<k>`` expanded per pack.

    ``actuated``: dry clutches (in ``packs``) set by a release actuator: they have
    ``actuator/<k>/command`` and ``sensors/clamp_load/<k>`` instead of the valve,
    pressure and temperature topics of a wet pack.
    """
    all_names = check_packs(packs)
    dry = [k for k in all_names if k in set(actuated)]
    names = [k for k in all_names if k not in set(actuated)]

    def per_pack(pattern: str, msgtype: str, rate: float | None, direction: str,
                 text: str, which: Sequence[str] | None = None) -> list[TopicSpec]:
        return [TopicSpec(pattern.format(k=k), msgtype, rate, direction, text.format(k=k))
                for k in (names if which is None else which)]

    joints = ", ".join(truth_joint_names(all_names))
    return [
        *per_pack("valve/{k}/command", FLOAT64_TYPE, None, "command",
                  "valve command of pack {k}, 0 = drained ... 1 = full line pressure [-]"),
        *per_pack("actuator/{k}/command", FLOAT64_TYPE, None, "command",
                  "release actuator of dry clutch {k}, 0 = released (open) ... 1 = fully engaged [-]",
                  dry),
        TopicSpec("motor/speed_command", FLOAT64_TYPE, None, "command",
                  "drive speed set-point [rad/s]"),
        TopicSpec("motor/torque_limit", FLOAT64_TYPE, None, "command",
                  "drive torque limit [N m] (optional)"),
        TopicSpec("brake/current_command", FLOAT64_TYPE, None, "command",
                  "powder-brake excitation current [A]"),
        TopicSpec("estop", BOOL_TYPE, None, "command",
                  "true: every device goes to its safe state at once"),
        TopicSpec("sensors/torque_speed/input", JOINT_STATE_TYPE, 1000.0, "sensor",
                  "input shaft: measured speed (velocity) [rad/s] and torque (effort) [N m]"),
        TopicSpec("sensors/torque_speed/output", JOINT_STATE_TYPE, 1000.0, "sensor",
                  "output shaft: measured speed (velocity) [rad/s] and torque (effort) [N m]"),
        *per_pack("sensors/pressure/{k}", FLUID_PRESSURE_TYPE, 1000.0, "sensor",
                  "measured piston pressure of pack {k} [Pa]"),
        *per_pack("sensors/temperature/{k}", TEMPERATURE_TYPE, 10.0, "sensor",
                  "measured steel-plate temperature of pack {k} (IR sensor) [degC]"),
        *per_pack("sensors/clamp_load/{k}", WRENCH_STAMPED_TYPE, 1000.0, "sensor",
                  "measured clamp load of dry clutch {k}: force.z [N]", dry),
        TopicSpec("truth/joint_states", JOINT_STATE_TYPE, 1000.0, "truth",
                  f"ground truth of every rotating part ({joints}); a pack joint's velocity "
                  "is its slip speed [rad/s] and effort its friction torque [N m]"),
        *per_pack("truth/pressure/{k}", FLUID_PRESSURE_TYPE, 1000.0, "truth",
                  "true piston pressure of pack {k} [Pa]"),
        *per_pack("truth/temperature/{k}", TEMPERATURE_TYPE, 100.0, "truth",
                  "true steel-plate temperature of pack {k} [degC]"),
        TopicSpec("controller/status", STATUS_TYPE, 10.0, "status",
                  "program name, step, state (idle/running/done/aborted) and reason; "
                  "on change and at 10 Hz"),
        TopicSpec("/clock", CLOCK_TYPE, None, "clock",
                  "simulated time, only in sim-time mode"),
    ]


# --------------------------------------------------------------------------- names used by readers

TRUTH_JOINTS = "truth/joint_states"
"""Ground truth of every rotating part (one joint per inertia, one per pack)."""
STATUS_TOPIC = "controller/status"
TORQUE_SPEED_PREFIX = "sensors/torque_speed/"
MOTOR_SPEED_COMMAND = "motor/speed_command"
INTERNAL_PREFIX = "internal/"
"""Wiring between device nodes in the DDS bench (not part of the §3 contract)."""

#: Per-pack topic patterns (``{k}`` = pack name) that tell which packs a bag holds.
PER_PACK_PATTERNS: tuple[str, ...] = (
    "valve/{k}/command", "actuator/{k}/command", "truth/pressure/{k}", "sensors/pressure/{k}",
    "truth/temperature/{k}", "sensors/temperature/{k}", "truth/plates/{k}",
    "truth/temperature_field/{k}", "sensors/clamp_load/{k}")


def valve_command_topic(pack: str) -> str:
    """``valve/<k>/command`` of pack ``pack``."""
    return f"valve/{pack}/command"


def actuator_command_topic(pack: str) -> str:
    """``actuator/<k>/command`` (dry-clutch release actuator) of pack ``pack``."""
    return f"actuator/{pack}/command"


def packs_from_topics(names: Sequence[str] | dict) -> list[str]:
    """Pack names found in relative topic ``names`` by :data:`PER_PACK_PATTERNS`, first seen first."""
    regexes = [re.compile("^" + re.escape(p).replace(re.escape("{k}"), r"([a-z][a-z0-9_]*)") + "$")
               for p in PER_PACK_PATTERNS]
    found: list[str] = []
    for name in names:
        for rx in regexes:
            m = rx.match(name)
            if m and m.group(1) not in found:
                found.append(m.group(1))
    return found


SOURCES: tuple[str, ...] = ("truth", "sensors")
"""Where a per-pack signal comes from: the model's truth or the bench's sensors."""
SHAFT_JOINTS: dict[str, str] = {"input": "input_shaft", "output": "output_shaft"}
"""Torque/speed sensor side → the joint it measures (``sensors/torque_speed/<side>``)."""
VALVE_COMMAND_RE = re.compile(r"^valve/([^/]+)/command$")


def pressure_topic(pack: str, source: str = "truth") -> str:
    """``truth|sensors/pressure/<k>``."""
    return f"{source}/pressure/{pack}"


def temperature_topic(pack: str, source: str = "truth") -> str:
    """``truth|sensors/temperature/<k>``."""
    return f"{source}/temperature/{pack}"


def torque_speed_topic(side: str) -> str:
    """``sensors/torque_speed/<side>`` (``input`` or ``output``)."""
    return f"{TORQUE_SPEED_PREFIX}{side}"
IMAGE_TYPE = "sensor_msgs/msg/Image"
"""Type of ``truth/temperature_field/<k>``: encoding ``32FC1``, ``height`` = radial cells
(row 0 at the inner radius), ``width`` = axial cells (column 0 at face a), degC."""


def plate_topics(packs: Sequence[str]) -> list[TopicSpec]:
    """The plate-dynamics truth topics (DESIGN §3) of packs with a resolved plate stack.

    ``truth/plates/<k>`` joints: ``piston``, ``steel_i``/``friction_i`` (position =
    displacement from rest [m], velocity [m/s], effort = net axial force [N]),
    ``gap_i`` (position = gap [m], velocity = gap rate [m/s], effort = film force
    [N]) and ``contact_i`` (position = penetration [m], velocity = its rate,
    effort = contact force [N]), ``i`` counted from the piston.
    """
    out = []
    for k in check_packs(packs):
        out.append(TopicSpec(f"truth/plates/{k}", JOINT_STATE_TYPE, 1000.0, "truth",
                             f"plate-stack axial state of pack {k}: piston, plates, gaps, contacts"))
        out.append(TopicSpec(f"truth/temperature_field/{k}", IMAGE_TYPE, 10.0, "truth",
                             f"steel-plate temperature field of pack {k} (r x z, 32FC1) [degC]"))
    return out
IMU_TYPE = "sensor_msgs/msg/Imu"


def centrifugal_topics(clutch: str, accelerometers: Sequence[str]) -> list[TopicSpec]:
    """Topics of the centrifugal-clutch dynamometer (README "Centrifugal-clutch dynamometer")."""
    return [
        TopicSpec("motor/speed_command", FLOAT64_TYPE, None, "command",
                  "drive-motor speed set-point [rad/s]"),
        TopicSpec("load_motor/torque_command", FLOAT64_TYPE, None, "command",
                  "load-motor absorbed torque [N m] (>= 0, opposes rotation)"),
        TopicSpec("truth/joint_states", JOINT_STATE_TYPE, 1000.0, "truth",
                  f"every inertia of the network, then {clutch} (velocity = slip spider - drum "
                  "[rad/s], effort = friction torque [N m])"),
        TopicSpec(f"truth/temperature/{clutch}", TEMPERATURE_TYPE, 100.0, "truth",
                  "true drum temperature [degC]"),
        TopicSpec("sensors/tachometers", JOINT_STATE_TYPE, 1000.0, "sensor",
                  "drive, spider (clutch) and drum tachometers: velocity [rad/s]"),
        TopicSpec("sensors/torque_speed/load", JOINT_STATE_TYPE, 1000.0, "sensor",
                  "load shaft: load tachometer (velocity) [rad/s] and torque meter (effort) [N m]"),
        TopicSpec("sensors/temperature/drum", TEMPERATURE_TYPE, 10.0, "sensor",
                  "infrared thermometer on the drum [degC]"),
        *[TopicSpec(f"sensors/acceleration/{a}", IMU_TYPE, 5120.0, "sensor",
                    f"housing accelerometer {a}: linear_acceleration.z of its own frame [m/s^2]")
          for a in accelerometers],
        TopicSpec("controller/status", STATUS_TYPE, 10.0, "status",
                  "program name, step, state and reason; on change and at 10 Hz"),
    ]
