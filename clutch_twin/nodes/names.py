"""Names and QoS of every topic the DDS wiring uses: one ROS-free table.

The public topics (DESIGN §3) take their names from here and their types and
rates from :mod:`clutch_twin.bag.topics`; the internal ones (``internal/*``,
which a controller never needs) are documented in :mod:`clutch_twin.nodes.wiring`.
QoS values are plain data (:class:`QosSpec`); :func:`clutch_twin.nodes.common.qos`
turns one into an rclpy profile.  No ROS import here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

__all__ = [
    "BENCH_INFO", "BRAKE_COMMAND", "BRAKE_TORQUE", "CLAMP_FORCE", "DIAGNOSTICS",
    "DIAGNOSTICS_TYPE", "ESTOP", "ESTOP_LATCHED", "HEARTBEAT", "HEARTBEAT_TYPE",
    "LOAD_SHAFT", "LOAD_TORQUE", "PACKLESS_BENCHES", "LOAD_TORQUE_COMMAND", "TACHOMETERS", "sensor_acceleration",
    "MOTOR_TORQUE", "QOS", "QosSpec", "SHAFT_JOINTS", "SHAFT_TOPICS", "SPEED_COMMAND",
    "STATUS", "TORQUE_LIMIT", "TRUTH_JOINTS", "command_range", "command_topics",
    "sensor_pressure", "sensor_temperature", "truth_pressure", "truth_temperature",
    "valve_command", "ACTUATOR_INFO", "actuator_command", "sensor_clamp_load",
]

# ------------------------------------------------------------------ topic names

CLAMP_FORCE = "internal/clamp_force"
MOTOR_TORQUE = "internal/motor_torque"
BRAKE_TORQUE = "internal/brake_torque"
BENCH_INFO = "internal/bench_info"
#: The latched stop state (std_msgs/Bool, transient-local), relayed from ``estop``.
ESTOP_LATCHED = "internal/estop"
#: Liveness of the controller (std_msgs/Header: frame_id = node name, stamp = its clock).
HEARTBEAT = "internal/heartbeat"
HEARTBEAT_TYPE = "std_msgs/msg/Header"
TRUTH_JOINTS = "truth/joint_states"
#: Dry clutches' release actuators (latched DiagnosticStatus, ``clutch_actuator``): the
#: actuated clutches and their initial commands, which a controller starts its program from.
ACTUATOR_INFO = "internal/actuator_info"
ESTOP = "estop"
STATUS = "controller/status"
SPEED_COMMAND = "motor/speed_command"
TORQUE_LIMIT = "motor/torque_limit"
BRAKE_COMMAND = "brake/current_command"
SHAFT_TOPICS = {"input": "sensors/torque_speed/input", "output": "sensors/torque_speed/output"}
SHAFT_JOINTS = {"input": "input_shaft", "output": "output_shaft"}
#: Bench kinds (common parameter ``bench``) without actuated packs: their nodes take
#: ``packs`` as empty (a params file cannot give rcl an empty list).
PACKLESS_BENCHES = frozenset({"centrifugal_dyno"})
# the centrifugal-clutch dynamometer (bench/centrifugal.py, nodes load_motor, accelerometer)
LOAD_TORQUE = "internal/load_torque"
LOAD_TORQUE_COMMAND = "load_motor/torque_command"
TACHOMETERS = "sensors/tachometers"
LOAD_SHAFT = "sensors/torque_speed/load"
#: Health of every node (absolute, as rqt_robot_monitor and Foxglove expect it).
DIAGNOSTICS = "/diagnostics"
DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"


def valve_command(k: str) -> str:
    return f"valve/{k}/command"


def actuator_command(k: str) -> str:
    """Release-actuator command of dry clutch ``k`` (0 released .. 1 engaged, DESIGN §3)."""
    return f"actuator/{k}/command"


def sensor_clamp_load(k: str) -> str:
    return f"sensors/clamp_load/{k}"


def truth_pressure(k: str) -> str:
    return f"truth/pressure/{k}"


def truth_temperature(k: str) -> str:
    return f"truth/temperature/{k}"


def sensor_pressure(k: str) -> str:
    return f"sensors/pressure/{k}"


def sensor_temperature(k: str) -> str:
    return f"sensors/temperature/{k}"


def sensor_acceleration(name: str) -> str:
    return f"sensors/acceleration/{name}"


def command_topics(packs: Sequence[str]) -> list[str]:
    """Every command topic a controller sends, estop excluded."""
    return [*(valve_command(k) for k in packs), SPEED_COMMAND, TORQUE_LIMIT, BRAKE_COMMAND]


def command_range(topic: str) -> tuple[float | None, float | None]:
    """Accepted ``(lo, hi)`` of a command topic: what a valid shift program may send.

    Valve and release actuator 0..1 [-]; drive speed any finite value [rad/s] (the drive clips
    it to its own range, as in the in-process bench); torque limit [N·m], load-motor torque [N·m]
    and brake
    current [A] >= 0 (the brake clips to its rated current).
    """
    if topic.startswith(("valve/", "actuator/")):
        return 0.0, 1.0
    if topic in (TORQUE_LIMIT, BRAKE_COMMAND, LOAD_TORQUE_COMMAND):
        return 0.0, None
    if topic == SPEED_COMMAND:
        return None, None
    raise KeyError(f"{topic!r} is not a command topic")


# -------------------------------------------------------------------------- QoS


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as data: always RELIABLE and KEEP_LAST ``depth``; ``latched`` =
    TRANSIENT_LOCAL durability (else VOLATILE)."""

    depth: int
    latched: bool = False
    doc: str = ""


#: Every QoS profile of the wiring, by name (``clutch_twin.nodes.common`` builds them).
QOS: dict[str, QosSpec] = {
    "bench": QosSpec(1000, doc="every periodic bench publisher (sensors, truth, internal, "
                               "clock); best-effort subscribers connect too; 1000 deep (1 s "
                               "of a 1 kHz topic): a reliable writer overwrites what a "
                               "starved reader has not acknowledged; depth 10 lost 1649 truth "
                               "samples in a 10-minute real-time soak, depth 100 lost ~0.3 s "
                               "of truth under a CPU hog with one process per device (CI)"),
    "command": QosSpec(10, doc="command topics and the public estop, publishers and "
                               "subscribers (what `ros2 topic pub` offers by default)"),
    "status": QosSpec(10, latched=True, doc="controller/status publishers: a late "
                                            "subscriber still sees the last state"),
    "status_sub": QosSpec(10, doc="controller/status subscriptions of the nodes: volatile, "
                                  "compatible with any publisher"),
    "recorder": QosSpec(10000, doc="the recorder's subscriptions: a deep queue rides out a "
                                   "slow bag write and a recorder starved of CPU for "
                                   "seconds (10 s of a 1 kHz topic)"),
    "recorder_latched": QosSpec(1000, latched=True, doc="the recorder's subscription to a "
                                "topic every publisher offers transient-local"),
    "info": QosSpec(1, latched=True, doc="internal/bench_info: a late controller still gets "
                                         "it"),
    "estop_latched": QosSpec(1, latched=True, doc="internal/estop: a device that (re)joins "
                                                  "late still sees an active stop"),
    "latest": QosSpec(1, doc="subscriptions of nodes that hold only the latest value"),
    "samples": QosSpec(200, doc="sensor-node subscriptions that integrate every truth sample"),
    "burst": QosSpec(1000, doc="sensors/acceleration/* publishers (accelerometer node): a batch "
                               "of ~256 samples is published at once, none may be overwritten"),
    "heartbeat": QosSpec(10, doc="internal/heartbeat, publishers and subscribers"),
    "diagnostics": QosSpec(10, doc="/diagnostics publishers (rqt_robot_monitor subscribes "
                                   "reliable or best-effort)"),
    "lockstep": QosSpec(1000, doc="internal/lockstep/<node> (the lockstep handshake): no "
                                  "report may be lost"),
}
