"""``controller/status`` and ``internal/bench_info`` payloads (DiagnosticStatus)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from clutch_twin.bag.messages import encode_status
from clutch_twin.bag.topics import STATUS_LEVELS, check_packs
from clutch_twin.nodes.names import BENCH_INFO
from clutch_twin.programs.executor import ABORTED

__all__ = ["BenchInfo", "actuator_info_status", "bench_info_status", "device_status",
           "parse_actuator_info", "parse_bench_info", "program_status", "status_fields"]


def program_status(program: str, state: str, step: int, step_name: str, reason: str,
                   hardware_id: str = "controller") -> bytes:
    """``controller/status`` as ``clutch_twin.bench.recording.BenchRecording.status`` writes it."""
    level = STATUS_LEVELS["ERROR"] if state == ABORTED else STATUS_LEVELS["OK"]
    return encode_status(program, level, state, hardware_id,
                         {"step": str(step), "step_name": step_name, "state": state,
                          "reason": reason})


def device_status(hardware_id: str, reason: str) -> bytes:
    """The ``controller/status`` a device node publishes when it trips (interlock, watchdog)."""
    return encode_status("", STATUS_LEVELS["ERROR"], ABORTED, hardware_id,
                         {"state": ABORTED, "reason": reason})


def status_fields(msg: Any) -> tuple[str, str, str]:
    """``(state, reason, hardware_id)`` of a ``controller/status`` message."""
    values = {kv.key: kv.value for kv in msg.values}
    return values.get("state") or msg.message, values.get("reason", ""), msg.hardware_id


@dataclass(frozen=True)
class BenchInfo:
    """What ``internal/bench_info`` tells a controller: packs, ratios, device period [s];
    ``channels``: device input channel -> the network inertia it acts on."""

    packs: tuple[str, ...]
    ratios: Mapping[str, float]
    device_period: float
    channels: Mapping[str, str] = field(default_factory=dict)

    @property
    def motor_at(self) -> str:
        """The inertia the drive torque acts on (the drive's speed feedback), ``motor`` if
        the plant names none."""
        return self.channels.get("motor_torque", "motor")


def bench_info_status(packs: Sequence[str], ratios: Mapping[str, float], device_period: float,
                      hardware_id: str = "clutch_plant",
                      channels: Mapping[str, str] | None = None) -> bytes:
    """Serialized ``internal/bench_info`` (see the module doc); ``channels``: device input
    channel -> the inertia it acts on (values ``at.<channel>``, e.g. ``at.motor_torque``)."""
    values = {"packs": ",".join(packs)}
    values.update({f"ratio.{k}": repr(float(ratios[k])) for k in packs})
    values["device_period"] = repr(float(device_period))
    values.update({f"at.{ch}": at for ch, at in (channels or {}).items()})
    return encode_status("bench_info", STATUS_LEVELS["OK"], "", hardware_id, values)


def parse_bench_info(msg: Any) -> BenchInfo:
    """:class:`BenchInfo` of an ``internal/bench_info`` message; ValueError naming the key."""
    values = {kv.key: kv.value for kv in msg.values}
    if "packs" not in values:
        raise ValueError(f"{BENCH_INFO}: no value 'packs'")
    names = [p for p in values["packs"].split(",") if p]
    packs = tuple(check_packs(names)) if names else ()     # a bench without packs (the dyno)
    ratios = {}
    for k in packs:
        key = f"ratio.{k}"
        try:
            ratios[k] = float(values[key])
        except (KeyError, ValueError):
            raise ValueError(f"{BENCH_INFO}: {key} missing or not a number: "
                             f"{values.get(key)!r}") from None
    try:
        period = float(values["device_period"])
    except (KeyError, ValueError):
        raise ValueError(f"{BENCH_INFO}: device_period missing or not a number: "
                         f"{values.get('device_period')!r}") from None
    channels = {k[len("at."):]: v for k, v in values.items() if k.startswith("at.") and v}
    return BenchInfo(packs, ratios, period, channels)


def actuator_info_status(initial: Mapping[str, float], hardware_id: str = "clutch_actuator"
                         ) -> bytes:
    """Serialized ``internal/actuator_info``: values ``packs`` (the actuated dry clutches,
    comma separated) and ``initial_command.<k>`` (the command in force at start [-])."""
    values = {"packs": ",".join(initial)}
    values.update({f"initial_command.{k}": repr(float(c)) for k, c in initial.items()})
    return encode_status("actuator_info", STATUS_LEVELS["OK"], "", hardware_id, values)


def parse_actuator_info(msg: Any) -> dict[str, float]:
    """Initial command per actuated clutch of an ``internal/actuator_info`` message;
    ValueError naming the key."""
    values = {kv.key: kv.value for kv in msg.values}
    packs = check_packs([p for p in values.get("packs", "").split(",") if p])
    out = {}
    for k in packs:
        key = f"initial_command.{k}"
        try:
            out[k] = float(values[key])
        except (KeyError, ValueError):
            raise ValueError(f"internal/actuator_info: {key} missing or not a number: "
                             f"{values.get(key)!r}") from None
    return out
