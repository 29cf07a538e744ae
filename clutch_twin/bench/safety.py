"""Bench interlocks shared by both wirings (in-process runner and DDS nodes); no ROS here.

Plate over-temperature and shaft over-speed are checked on the plant's truth;
brake slip power above its rating trips after ``overpower_trip_time``.  The
texts are what ``controller/status`` reports as the reason.
"""
from __future__ import annotations

from ..physics.brake import PowderBrake, PowderBrakeParams
from ..physics.drivetrain import PlantParams, Truth


def plant_interlock(params: PlantParams, truth: Truth) -> str | None:
    """Plate over-temperature or shaft over-speed now, or None."""
    for k, temp in truth.temperature.items():
        if temp > params.interlock_temperature:
            return (f"plate over-temperature: pack {k} at {temp:.1f} °C > "
                    f"{params.interlock_temperature:g} °C")
    for name, w in (("input", truth.velocity[1]), ("output", truth.velocity[2])):
        if abs(w) > params.interlock_speed:
            return f"over-speed: {name} shaft at {w:.1f} rad/s > {params.interlock_speed:g} rad/s"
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
