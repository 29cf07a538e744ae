"""The bench configuration: every device's parameters from one ROS params file.

Sections (DESIGN §4 node names) and their keys:

* ``/**``: ``packs`` (list of pack names, e.g. ``[k1, k2]``)
* ``solenoid_valve``: ``<k>.*`` -> :class:`~clutch_twin.physics.hydraulics.HydraulicParams`
* ``clutch_plant``: top-level -> :class:`~clutch_twin.physics.drivetrain.PlantParams`;
  the driveline network: one nested mapping per element with a ``type:`` key
  (:mod:`clutch_twin.bench.network`), e.g. ``k1: {type: wet_pack, ...}``; or the
  legacy two-node form (:class:`~clutch_twin.physics.drivetrain.LegacyPlantParams`
  keys, ``<k>.*`` -> PackParams, ``<k>.thermal.*`` -> ThermalParams)
* ``drive_motor`` -> DriveMotorParams; ``powder_brake`` -> PowderBrakeParams
* ``torque_speed_sensor``, ``pressure_sensor``, ``temperature_sensor`` -> sensor params
* ``controller`` -> :class:`ControllerParams`

The same file is what the ROS nodes take with ``--ros-args --params-file``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..config import ConfigError, ParamsFile, apply_overrides, build, load_params_file, pack_names
from ..physics.brake import PowderBrakeParams
from ..physics.drivetrain import LegacyPlantParams, PlantParams, legacy_network
from ..physics.network import NetworkError, NetworkSpec
from ..physics.hydraulics import HydraulicParams
from ..physics.motor import DriveMotorParams
from ..physics.pack import PackParams
from ..physics.params import ParamError, param
from ..physics.sensors import PressureSensorParams, TemperatureSensorParams, TorqueSpeedSensorParams
from ..physics.thermal import ThermalParams
from .network import check_bindings, parse_network


@dataclass
class CommonParams:
    """Parameters every node shares (params file: ``/**``)."""

    packs: list[str] = param(["k1"], "-", "names of the clutch packs, e.g. [k1, k2]")
    device_period: float = param(1e-3, "s", "period at which the devices step and the 1 kHz topics "
                                 "are sampled", min=1e-4, max=0.01)
    watchdog_timeout: float = param(0.2, "s", "while a program is active, no command for this long "
                                    "puts the bench in its safe state (DDS wiring)", min=0.0,
                                    min_exclusive=True)


@dataclass
class ControllerParams:
    """The controller node's (and the in-process runner's) program execution."""

    program: str = param("", "-", "shift program YAML file to run ('' = wait for the start service)")
    rate: float = param(1000.0, "Hz", "program executor update rate", min=1.0, max=10000.0)
    command_rate: float = param(50.0, "Hz", "commands are re-sent at least at this rate (heartbeat "
                                "for the bench watchdog), and at once on change", min=1.0)
    status_rate: float = param(10.0, "Hz", "controller/status publish rate (and on change)", min=0.1)
    autostart: bool = param(True, "-", "start the program as soon as the bench is up")


@dataclass
class BenchConfig:
    """Validated parameters of every bench device."""

    path: str
    params: ParamsFile
    packs: list[str]
    common: CommonParams
    plant: PlantParams
    pack: dict[str, PackParams]
    thermal: dict[str, ThermalParams]
    hydraulics: dict[str, HydraulicParams]
    motor: DriveMotorParams
    brake: PowderBrakeParams
    torque_speed_sensor: TorqueSpeedSensorParams
    pressure_sensor: PressureSensorParams
    temperature_sensor: TemperatureSensorParams
    controller: ControllerParams
    network: NetworkSpec | None = None

    @property
    def ratios(self) -> dict[str, float]:
        """Gear ratio of each pack's flange b (input / output speed when locked)."""
        return {k: float(getattr(self.network.friction(k).params, "ratio", 1.0)) for k in self.packs}


def _per_pack(pf: ParamsFile, node: str, packs: Sequence[str],
              allow_top: Sequence[str] = ()) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """Split a node's own parameters into per-pack mappings and top-level ones."""
    own = pf.nodes.get(node, {})
    per = {k: {} for k in packs}
    top: dict[str, Any] = {}
    for key, value in own.items():
        head, _, rest = key.partition(".")
        if rest and head in per:
            per[head][rest] = value
        elif rest and head not in allow_top:
            raise ConfigError(pf.path, f"{node}.{key}",
                              f"unknown pack {head!r} (packs: {', '.join(packs)})")
        else:
            top[key] = value
    return per, top


def bench_config(pf: ParamsFile) -> BenchConfig:
    """Validate every device section of ``pf`` into a :class:`BenchConfig`."""
    path = pf.path
    packs = pack_names(pf)
    common = build(CommonParams, pf.common, file=path, prefix="/**")
    per, top = _per_pack(pf, "solenoid_valve", packs)
    if top:
        key = next(iter(top))
        raise ConfigError(path, f"solenoid_valve.{key}", "expected <pack>.<parameter> "
                          f"(packs: {', '.join(packs)})")
    hydraulics = {k: build(HydraulicParams, per[k], file=path, prefix=f"solenoid_valve.{k}") for k in packs}
    plant, network, pack, thermal = plant_config(pf.nodes.get("clutch_plant", {}), packs, file=path)
    try:
        plant.substeps(common.device_period)
    except ParamError as exc:
        raise ConfigError(path, "/**.device_period", exc.reason) from None
    check_bindings(network, file=path, devices=bench_devices(pf), clamp=packs)
    check_hold(plant, network, packs, file=path)
    check_plant(plant, network, common.device_period, file=path)
    def section(node: str, cls: type) -> Any:
        return build(cls, pf.nodes.get(node, {}), file=path, prefix=node)

    cfg = BenchConfig(
        path=path, params=pf, packs=packs, common=common, plant=plant, pack=pack, thermal=thermal,
        hydraulics=hydraulics, network=network,
        motor=section("drive_motor", DriveMotorParams),
        brake=section("powder_brake", PowderBrakeParams),
        torque_speed_sensor=section("torque_speed_sensor", TorqueSpeedSensorParams),
        pressure_sensor=section("pressure_sensor", PressureSensorParams),
        temperature_sensor=section("temperature_sensor", TemperatureSensorParams),
        controller=section("controller", ControllerParams),
    )
    ts = cfg.torque_speed_sensor
    for key, at in (("input_at", ts.input_at), ("output_at", ts.output_at)):
        if network.inertia(at) is None:
            raise ConfigError(path, f"torque_speed_sensor.{key}", f"no inertia {at!r} in the network "
                              f"(inertias: {', '.join(i.name for i in network.inertias)})")
    return cfg


#: device nodes and the plant input channel each produces (clamp forces: per element, /**.packs)
DEVICE_CHANNELS = {"drive_motor": "motor_torque", "powder_brake": "brake_torque",
                   "load_motor": "load_torque"}
#: the shipped wet bench's devices
BENCH_DEVICES = {"motor_torque": "drive_motor", "brake_torque": "powder_brake"}


def bench_devices(pf: ParamsFile) -> dict[str, str]:
    """Channel -> device node: the in-process bench's drive motor and powder brake (always
    present), and every other device with a section in the params file."""
    out = dict(BENCH_DEVICES)
    out.update({ch: node for node, ch in DEVICE_CHANNELS.items() if node in pf.nodes})
    return out


def is_network_form(own: Mapping[str, Any]) -> bool:
    """True if ``clutch_plant``'s parameters describe the network (some ``NAME.type``)."""
    return any(k.count(".") == 1 and k.endswith(".type") for k in own)


def check_plant(plant: PlantParams, network: NetworkSpec, period: float, *, file: str,
                prefix: str = "clutch_plant") -> None:
    """Build the plant once: a rigid loop of gears, an inconsistent initial state or a
    connection inside a rigid group is a ConfigError naming the element."""
    from ..physics.drivetrain import Drivetrain
    try:
        Drivetrain(plant, network, period)
    except NetworkError as exc:
        key = prefix if exc.key == "network" else f"{prefix}.{exc.key}"
        raise ConfigError(file, key, exc.reason) from None


def check_hold(plant: PlantParams, network: NetworkSpec, clamp: Sequence[str], *, file: str,
               prefix: str = "clutch_plant") -> None:
    """``hold`` names inertias, ``hold_release`` a clamp-force element."""
    held = [h for h in plant.hold if h]
    for h in held:
        if network.inertia(h) is None:
            raise ConfigError(file, f"{prefix}.hold", f"unknown inertia {h!r} "
                              f"(inertias: {', '.join(i.name for i in network.inertias)})")
    if held and plant.hold_release not in clamp:
        raise ConfigError(file, f"{prefix}.hold_release", f"must name a clamp-force element "
                          f"({', '.join(clamp)}), got {plant.hold_release!r}")


def plant_config(own: Mapping[str, Any], packs: Sequence[str], *, file: str, prefix: str = "clutch_plant"
                 ) -> tuple[PlantParams, NetworkSpec, dict[str, PackParams], dict[str, ThermalParams]]:
    """``clutch_plant``'s own parameters -> (plant params, network, wet-pack params, thermal params).

    Network form: top-level keys are PlantParams, every ``NAME.*`` an element.  Legacy form
    (no ``type:``): LegacyPlantParams keys and ``<k>.*`` pack sections."""
    plant_keys = {f.name for f in dataclasses.fields(PlantParams)}
    if is_network_form(own):
        top = {k: v for k, v in own.items() if "." not in k}
        elems = {k: v for k, v in own.items() if "." in k}
        for k in top:
            if k not in plant_keys:
                raise ConfigError(file, f"{prefix}.{k}", "unknown parameter (known: "
                                  f"{', '.join(sorted(plant_keys))}; elements are mappings with a type:)")
        for k in elems:
            if k.split(".", 1)[0] in plant_keys:
                raise ConfigError(file, f"{prefix}.{k}", "an element may not be named after a plant parameter")
        plant = build(PlantParams, top, file=file, prefix=prefix)
        network = parse_network(elems, file=file, prefix=prefix)
        pack = {f.name: f.params for f in network.frictions if isinstance(f.params, PackParams)}
        thermal = {f.name: f.sections["thermal"] for f in network.frictions if "thermal" in f.sections}
        return plant, network, pack, thermal
    per = {k: {} for k in packs}
    top: dict[str, Any] = {}
    for key, value in own.items():
        head, _, rest = key.partition(".")
        if rest and head in per:
            per[head][rest] = value
        elif rest:
            raise ConfigError(file, f"{prefix}.{key}", f"unknown pack {head!r} (packs: {', '.join(packs)}); "
                              "network elements need a type: key")
        else:
            top[key] = value
    plant_top = {k: v for k, v in top.items() if k in plant_keys}
    legacy_top = {k: v for k, v in top.items() if k not in plant_keys}
    plant = build(PlantParams, plant_top, file=file, prefix=prefix, allow_unknown=True)
    legacy = build(LegacyPlantParams, legacy_top, file=file, prefix=prefix)
    if legacy.initial_slip_pack and legacy.initial_slip_pack not in packs:
        raise ConfigError(file, f"{prefix}.initial_slip_pack",
                          f"unknown pack {legacy.initial_slip_pack!r} (packs: {', '.join(packs)})")
    pack, thermal = {}, {}
    for k in packs:
        own_k = {key: v for key, v in per[k].items() if not key.startswith("thermal.")}
        th = {key[len("thermal."):]: v for key, v in per[k].items() if key.startswith("thermal.")}
        pack[k] = build(PackParams, own_k, file=file, prefix=f"{prefix}.{k}")
        thermal[k] = build(ThermalParams, th, file=file, prefix=f"{prefix}.{k}.thermal")
    try:
        network = legacy_network(legacy, pack, thermal)
    except NetworkError as exc:
        raise ConfigError(file, f"{prefix}.{exc.key}", exc.reason) from None
    return plant, network, pack, thermal


#: parameter dataclasses of each device section: (key prefix pattern, class); "<k>" = a pack name
SCHEMA: dict[str, list[tuple[str, type]]] = {
    "solenoid_valve": [("<k>.", HydraulicParams)],
    "clutch_plant": [("", PlantParams), ("", LegacyPlantParams), ("<k>.", PackParams),
                     ("<k>.thermal.", ThermalParams)],
    "drive_motor": [("", DriveMotorParams)],
    "powder_brake": [("", PowderBrakeParams)],
    "torque_speed_sensor": [("", TorqueSpeedSensorParams)],
    "pressure_sensor": [("", PressureSensorParams)],
    "temperature_sensor": [("", TemperatureSensorParams)],
    "controller": [("", ControllerParams)],
}


def schema_default(node: str, name: str, packs: Sequence[str],
                   types: Mapping[str, str] | None = None) -> tuple[bool, Any]:
    """``(True, default)`` if ``node.name`` is a declared bench parameter, else ``(False, None)``.

    ``types``: network element name -> ``type:`` (a friction element's Params and Sections)."""
    head, _, rest = name.partition(".")
    if node == "clutch_plant" and types and head in types:
        from ..physics.elements import FRICTION_TYPES
        cls = FRICTION_TYPES.get(types[head])
        if cls is not None:
            sec, _, field = rest.partition(".")
            target = cls.Sections.get(sec) if field else cls.Params
            for f in dataclasses.fields(target) if target else ():
                if f.name == (field or rest) and f.metadata:
                    return True, f.default if f.default is not dataclasses.MISSING else f.default_factory()
        return False, None
    for prefix, cls in SCHEMA.get(node, []):
        for k in (packs if "<k>" in prefix else [""]):
            lead = prefix.replace("<k>", k)
            if not name.startswith(lead):
                continue
            rest = name[len(lead):]
            for f in dataclasses.fields(cls):
                if f.name == rest and f.metadata:
                    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
                    return True, default
    return False, None


def load_bench_config(path: str | Path, overrides: Sequence[str] = ()) -> BenchConfig:
    """Load, override (``NODE.PARAM=VALUE``) and validate a bench params file.

    An override may name any declared parameter, also one the file leaves at
    its default (it is added with the default's type, then overridden).
    """
    pf = load_params_file(path)
    if overrides:
        packs = pack_names(pf)
        for item in overrides:
            target = item.split("=", 1)[0].strip()
            node, _, name = target.partition(".")
            if node in SCHEMA and name and name not in pf.get(node):
                own = pf.nodes.get("clutch_plant", {})
                types = {k[:-5]: v for k, v in own.items() if k.count(".") == 1 and k.endswith(".type")}
                known, default = schema_default(node, name, packs, types)
                if known:
                    pf.nodes.setdefault(node, {})[name] = default
        pf = apply_overrides(pf, overrides)
    return bench_config(pf)


def override_mapping(overrides: Mapping[str, Any]) -> list[str]:
    """``{"solenoid_valve.k1.line_pressure": 3e6}`` -> ``["solenoid_valve.k1.line_pressure=3000000.0"]``."""
    return [f"{k}={v!r}" if not isinstance(v, str) else f"{k}={v}" for k, v in overrides.items()]
