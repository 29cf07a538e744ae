"""The centrifugal-clutch dynamometer's params file: loading and validation (no ROS).

``config/centrifugal_dyno.yaml`` (common ``bench: centrifugal_dyno``, no ``packs``): the
network in ``clutch_plant``, ``drive_motor``, ``load_motor``, ``torque_speed_sensor`` (the
torque meter on ``output_at`` and the ``drive_at``/``spider_at``/``drum_at`` tachometers),
``temperature_sensor`` (IR: ``at``, ``label``), ``accelerometer.<name>`` and ``controller``.
Both wirings read it: :mod:`clutch_twin.bench.centrifugal` in process, the nodes over DDS.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from ..config import ConfigError, ParamsFile, apply_overrides, build, load_params_file
from ..physics.accelerometer import AccelerometerParams
from ..physics.elements.shoe_clutch import ShoeClutchElement
from ..physics.load_motor import LoadMotorParams
from ..physics.motor import DriveMotorParams
from ..physics.params import ParamError, param
from ..physics.sensors import TemperatureSensorParams, TorqueSpeedSensorParams
from .config_model import ControllerParams, plant_config
from .network import check_bindings

__all__ = ["BENCH_NAME", "DEVICES", "EXTRA_SECTIONS", "DynoCommon", "DynoConfig",
           "DynoTachometers", "DynoThermometer", "dyno_yaml", "is_centrifugal",
           "load_dyno_config", "load_params"]

BENCH_NAME = "centrifugal_dyno"
DEVICES = {"motor_torque": "drive_motor", "load_torque": "load_motor"}


@dataclass
class DynoCommon:
    """``/**`` of the centrifugal dyno."""

    bench: str = param(BENCH_NAME, "-", "bench kind", choices=(BENCH_NAME,))
    device_period: float = param(1e-3, "s", "device period", min=1e-4, max=0.01)
    watchdog_timeout: float = param(0.2, "s", "DDS watchdog", min=0.0, min_exclusive=True)
    record_accelerometers: bool = param(True, "-", "write sensors/acceleration/* (5120 Hz)")
    packs: list = param([], "-", "no actuated packs on this bench (must be empty)")


@dataclass
class DynoTachometers:
    """Which inertias the tachometers read (``torque_speed_sensor``)."""

    drive_at: str = param("drive", "-", "drive-motor tachometer inertia")
    spider_at: str = param("spider", "-", "clutch (spider) tachometer inertia")
    drum_at: str = param("drum", "-", "drum tachometer inertia")
    clutch: str = param("clutch", "-", "the shoe-clutch element")


@dataclass
class DynoThermometer:
    """What the IR thermometer reads (``temperature_sensor``: ``at``, ``label``)."""

    at: str = param("clutch", "-", "the element whose (drum) temperature it reads")
    label: str = param("drum", "-", "its name: sensors/temperature/<label>", choices=("drum",))


@dataclass
class DynoConfig:
    """Validated parameters of the centrifugal dyno."""

    path: str
    params: ParamsFile
    common: DynoCommon
    plant: Any
    network: Any
    motor: DriveMotorParams
    load_motor: LoadMotorParams
    torque_speed_sensor: TorqueSpeedSensorParams
    tachometers: DynoTachometers
    temperature_sensor: TemperatureSensorParams
    thermometer: DynoThermometer
    accelerometers: dict[str, AccelerometerParams]
    controller: ControllerParams
    extra: dict[str, dict[str, Any]] = field(default_factory=dict)
    packs: list[str] = field(default_factory=list)


#: params-file sections of this bench's own devices (DDS nodes ``load_motor``, ``accelerometer``)
EXTRA_SECTIONS = ("load_motor", "accelerometer")


def load_params(path: str | Path) -> tuple[ParamsFile, dict[str, dict[str, Any]]]:
    """The params file, and its flat ``EXTRA_SECTIONS`` (``load_motor``, ``accelerometer``)."""
    pf = load_params_file(path)
    return pf, {name: dict(pf.nodes[name]) for name in EXTRA_SECTIONS if name in pf.nodes}


def dyno_yaml(cfg: DynoConfig) -> str:
    """The effective configuration as one params file (what ``run`` stores beside the bag)."""
    return cfg.params.to_yaml()


def is_centrifugal(path: str | Path) -> bool:
    """True if the params file's common section says ``bench: centrifugal_dyno``."""
    try:
        pf, _ = load_params(path)
    except ConfigError:
        return False
    return pf.common.get("bench") == BENCH_NAME


def load_dyno_config(path: str | Path, overrides: Sequence[str] = ()) -> DynoConfig:
    """Load and validate a centrifugal-dyno params file (ConfigError naming file and key)."""
    pf, _ = load_params(path)
    if overrides:
        pf = apply_overrides(pf, overrides)
        # a common key overridden through a node (--set drive_motor.record_accelerometers=false)
        for own in pf.nodes.values():
            for key in list(own):
                if key in DynoCommon.__dataclass_fields__ and key in pf.common:
                    pf.common[key] = own.pop(key)
    file = pf.path
    extra = {name: dict(pf.nodes[name]) for name in EXTRA_SECTIONS if name in pf.nodes}
    common = build(DynoCommon, pf.common, file=file, prefix="/**")
    if common.packs:
        raise ConfigError(file, "/**.packs", "the centrifugal dyno has no actuated packs")
    plant, network, _, _ = plant_config(pf.nodes.get("clutch_plant", {}), [], file=file)
    try:
        plant.substeps(common.device_period)
    except ParamError as exc:
        raise ConfigError(file, "/**.device_period", exc.reason) from None
    check_bindings(network, file=file, devices=DEVICES, clamp=[])
    ts_own = dict(pf.nodes.get("torque_speed_sensor", {}))
    tach = {k: ts_own.pop(k) for k in list(ts_own) if k in DynoTachometers.__dataclass_fields__}
    tachometers = build(DynoTachometers, tach, file=file, prefix="torque_speed_sensor")
    ts = build(TorqueSpeedSensorParams, ts_own, file=file, prefix="torque_speed_sensor")
    for key in ("drive_at", "spider_at", "drum_at"):
        name = getattr(tachometers, key)
        if network.inertia(name) is None:
            raise ConfigError(file, f"torque_speed_sensor.{key}", f"no inertia {name!r} in the "
                              "network")
    if network.inertia(ts.output_at) is None:
        raise ConfigError(file, "torque_speed_sensor.output_at", f"no inertia {ts.output_at!r}")
    fr = next((f for f in network.frictions if f.name == tachometers.clutch), None)
    if fr is None or fr.cls is not ShoeClutchElement:
        raise ConfigError(file, "torque_speed_sensor.clutch", f"{tachometers.clutch!r} is not a "
                          "shoe_clutch element of the network")
    ir_own = dict(pf.nodes.get("temperature_sensor", {}))
    ir_keys = {k: ir_own.pop(k) for k in list(ir_own) if k in DynoThermometer.__dataclass_fields__}
    thermometer = build(DynoThermometer, ir_keys, file=file, prefix="temperature_sensor")
    if network.friction(thermometer.at) is None:
        raise ConfigError(file, "temperature_sensor.at", f"no friction element "
                          f"{thermometer.at!r} in the network")
    acc_own = extra.get("accelerometer", {})
    groups: dict[str, dict[str, Any]] = {}
    for key, value in acc_own.items():
        name, _, rest = key.partition(".")
        if not rest:
            raise ConfigError(file, f"accelerometer.{key}", "expected accelerometer.<name>.<key>")
        groups.setdefault(name, {})[rest] = value
    accs = {n: build(AccelerometerParams, g, file=file, prefix=f"accelerometer.{n}")
            for n, g in groups.items()}
    return DynoConfig(
        path=file, params=pf, common=common, plant=plant, network=network,
        motor=build(DriveMotorParams, pf.nodes.get("drive_motor", {}), file=file,
                    prefix="drive_motor"),
        load_motor=build(LoadMotorParams, extra.get("load_motor", {}), file=file,
                         prefix="load_motor"),
        torque_speed_sensor=ts, tachometers=tachometers,
        temperature_sensor=build(TemperatureSensorParams, ir_own, file=file,
                                 prefix="temperature_sensor"),
        thermometer=thermometer,
        accelerometers=accs,
        controller=build(ControllerParams, pf.nodes.get("controller", {}), file=file,
                         prefix="controller"),
        extra=extra)
