"""The bench's devices wired together in one process (no ROS).

:class:`BenchDevices` owns one model per device (DESIGN §1): a solenoid valve
and hydraulic line per pack, the drive motor, the powder brake, the drivetrain
plant (driveline + packs + plate temperatures) and the sensors.  ``step``
advances all of them by one device period in the fixed order

    valves -> motor -> brake -> plant (physics substeps) -> sensors

using the commands in force, exactly as the DDS nodes do with the values they
last received; the ROS nodes wrap the same models one per process.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

from ..physics.brake import PowderBrake
from ..physics.drivetrain import Drivetrain, Truth
from ..physics.hydraulics import ClutchHydraulics
from ..physics.motor import DriveMotor
from ..physics.sensors import pressure_sensor, speed_sensor, temperature_sensor, torque_sensor
from ..programs.executor import Commands, Measurements
from .config_model import BenchConfig
from .drive import DriveTraces
from .safety import OverpowerMonitor, plant_interlock


@dataclass
class Readings:
    """Latest sensor readings (measured values, SI; temperatures in degC)."""
    speed: dict[str, float] = field(default_factory=lambda: {"input": 0.0, "output": 0.0})
    torque: dict[str, float] = field(default_factory=lambda: {"input": 0.0, "output": 0.0})
    pressure: dict[str, float] = field(default_factory=dict)
    temperature: dict[str, float] = field(default_factory=dict)


class BenchDevices:
    """Every device model of the bench, stepped together at the device period."""

    def __init__(self, cfg: BenchConfig, seed: int = 0) -> None:
        self.cfg = cfg
        self.packs = list(cfg.packs)
        self.period = cfg.common.device_period
        self.valves = {k: ClutchHydraulics(cfg.hydraulics[k]) for k in self.packs}
        self.motor = DriveMotor(cfg.motor)
        self.brake = PowderBrake(cfg.brake)
        self.plant = Drivetrain(cfg.plant, cfg.network, self.period)
        ts = cfg.torque_speed_sensor
        names = self.plant.truth().names
        self._shaft_cols = (names.index(ts.input_at), names.index(ts.output_at))
        self.speed_sensors = {s: speed_sensor(ts, f"{s}_shaft", seed) for s in ("input", "output")}
        self.torque_sensors = {s: torque_sensor(ts, f"{s}_shaft", seed) for s in ("input", "output")}
        self.pressure_sensors = {k: pressure_sensor(cfg.pressure_sensor, f"pressure/{k}", seed)
                                 for k in self.packs}
        self.temperature_sensors = {k: temperature_sensor(cfg.temperature_sensor, f"temperature/{k}", seed)
                                    for k in self.packs}
        self._shafts = {"input": ts.input_at, "output": ts.output_at}
        self.readings = Readings()
        self.estopped = False
        self._overpower = OverpowerMonitor(cfg.brake, self.period)
        self.drive = DriveTraces()
        self.truth: Truth = self.plant.truth()
        self._update_sensors(self.period)
        self.read_fast()
        self.read_temperatures()

    @property
    def t(self) -> float:
        return self.plant.t

    def estop(self) -> None:
        """Safe state at once: valves to tank, no motor torque (the brake keeps its current)."""
        self.estopped = True
        for v in self.valves.values():
            v.drain_now()
        self.motor.estop()
        self.plant.estop_state()

    def step(self, cmd: Commands) -> None:
        """Advance every device by one device period with commands ``cmd``."""
        dt = self.period
        valve_cmd = cmd.valve
        forces = {}
        drive = self.drive
        t_end = self.plant.t + dt
        for k, v in self.valves.items():
            v.step(dt, 0.0 if self.estopped else valve_cmd.get(k, 0.0))
            if k in drive.pressure:
                v.impose_pressure(drive.pressure[k](t_end))
            forces[k] = v.normal_force
        w_in, w_out = self.plant.speeds()
        speed_cmd = cmd.motor_speed if drive.motor_speed is None else drive.motor_speed(t_end)
        tm = self.motor.step(dt, w_in, speed_cmd, cmd.motor_torque_limit)
        tb = self.brake.step(dt, cmd.brake_current, w_out)
        if drive.brake_torque is not None:
            tb = drive.brake_torque(t_end)
        self.plant.step(tm, tb, forces)
        self.truth = self.plant.truth()
        self._update_sensors(dt)

    def interlock(self) -> str | None:
        """Why the bench must go to its safe state now (plate over-temperature, over-speed,
        brake slip power above its rating for longer than the trip time), or None."""
        reason = plant_interlock(self.cfg.plant, self.truth, self._shafts)
        return reason if reason is not None else self._overpower.update(self.brake)

    def _update_sensors(self, dt: float) -> None:
        tr = self.truth
        v, e = tr.velocity, tr.effort
        i, o = self._shaft_cols
        self.speed_sensors["input"].update(dt, v[i])
        self.speed_sensors["output"].update(dt, v[o])
        self.torque_sensors["input"].update(dt, e[i])
        self.torque_sensors["output"].update(dt, e[o])
        for k in self.packs:
            self.pressure_sensors[k].update(dt, self.valves[k].pressure)
            self.temperature_sensors[k].update(dt, tr.temperature[k])

    def read_fast(self) -> Readings:
        """Take one reading of the 1 kHz sensors (shaft speed/torque, pressure)."""
        r = self.readings
        for s in ("input", "output"):
            r.speed[s] = self.speed_sensors[s].read()
            r.torque[s] = self.torque_sensors[s].read()
        for k in self.packs:
            r.pressure[k] = self.pressure_sensors[k].read()
        return r

    def read_temperatures(self) -> Readings:
        """Take one reading of the IR temperature sensors."""
        for k in self.packs:
            self.readings.temperature[k] = self.temperature_sensors[k].read()
        return self.readings

    def measurements(self) -> Measurements:
        """What a controller sees: the latest readings at the bench time."""
        r = self.readings
        return Measurements(self.plant.t, r.speed["input"], r.speed["output"], r.torque["input"],
                            r.torque["output"], dict(r.pressure), dict(r.temperature))

    def saturation_counts(self) -> Mapping[str, int]:
        """Readings outside each sensor's range so far (flagged, never clipped silently)."""
        out = {}
        for s in ("input", "output"):
            out[f"torque_speed/{s}/speed"] = self.speed_sensors[s].saturation_count
            out[f"torque_speed/{s}/torque"] = self.torque_sensors[s].saturation_count
        for k in self.packs:
            out[f"pressure/{k}"] = self.pressure_sensors[k].saturation_count
            out[f"temperature/{k}"] = self.temperature_sensors[k].saturation_count
        return out
