"""Bench interlocks shared by both wirings (in-process runner and DDS nodes); no ROS here.

Plate over-temperature and shaft over-speed are checked on the plant's truth;
brake slip power above its rating trips after ``overpower_trip_time``.  The
texts are what ``controller/status`` reports as the reason.
"""
from __future__ import annotations

from typing import Mapping

from ..physics.brake import PowderBrake, PowderBrakeParams
from ..physics.drivetrain import PlantParams, Truth


SHAFTS = {"input": "input_shaft", "output": "output_shaft"}


def plant_interlock(params: PlantParams, truth: Truth,
                    shafts: Mapping[str, str] = SHAFTS) -> str | None:
    """Plate over-temperature or over-speed now, or None.

    Over-speed is checked on the measured shafts first (``shafts``: sensor label ->
    inertia, reported as "input shaft"), then on every other inertia of the network."""
    temps, n = truth.temperature, truth.inertias
    if ((not temps or max(temps.values()) <= params.interlock_temperature)
            and (not n or max(map(abs, truth.velocity[:n])) <= params.interlock_speed)):
        return None                 # every period: nothing to report (else the reason below)
    for k, temp in temps.items():
        if temp > params.interlock_temperature:
            return (f"plate over-temperature: pack {k} at {temp:.1f} °C > "
                    f"{params.interlock_temperature:g} °C")
    names, vel, lim = truth.names, truth.velocity, params.interlock_speed
    for label, joint in shafts.items():
        if joint in names[:truth.inertias]:
            w = vel[names.index(joint)]
            if abs(w) > lim:
                return f"over-speed: {label} shaft at {w:.1f} rad/s > {lim:g} rad/s"
    for i in range(truth.inertias):
        if abs(vel[i]) > lim:
            return f"over-speed: {names[i]} at {vel[i]:.1f} rad/s > {lim:g} rad/s"
    return None


class OverpowerMonitor:
    """Brake slip power above its rating for longer than ``overpower_trip_time``."""

    def __init__(self, params: PowderBrakeParams, period: float) -> None:
        self.params = params
        self.period = period
        self.time = 0.0

    def update(self, brake: PowderBrake) -> str | None:
        """Account one device period of ``brake``; the trip reason, or None."""
        self.time = self.time + self.period if brake.slip_power_exceeded else 0.0
        if self.time > self.params.overpower_trip_time:
            return (f"brake slip power {brake.slip_power / 1e3:.1f} kW above its "
                    f"{self.params.max_slip_power / 1e3:g} kW rating for {self.time:.3f} s")
        return None

    def reset(self) -> None:
        self.time = 0.0
