"""The two MSL reference networks (shared/reference/msl/README.md) as driveline specs."""
from __future__ import annotations

import math

from clutch_twin.physics.friction import ConstantFriction


def coupled_clutches() -> dict:
    """Modelica.Mechanics.Rotational.Examples.CoupledClutches."""
    def clutch(a: str, b: str, fn) -> dict:
        return {"a": a, "b": b, "cgeo": 1.0, "fn_max": 20.0, "peak": 1.1,
                "friction": ConstantFriction(0.5), "fn": fn}
    return {
        "inertias": {"J1": {"J": 1.0, "w0": 10.0}, "J2": {"J": 1.0}, "J3": {"J": 1.0}, "J4": {"J": 1.0}},
        "torques": {"torque": {"at": "J1", "torque": lambda t: 10.0 * math.sin(2 * math.pi * 5 * t)}},
        "clutches": {
            "clutch1": clutch("J1", "J2", lambda t: math.sin(2 * math.pi * 0.2 * t + math.pi / 2)),
            "clutch2": clutch("J2", "J3", lambda t: 1.0 if t >= 0.4 else 0.0),
            "clutch3": clutch("J3", "J4", lambda t: 1.0 if t >= 0.9 else 0.0),
        },
    }


def _ramp(t: float, t0: float, duration: float) -> float:
    return min(max((t - t0) / duration, 0.0), 1.0)


def simple_gear_shift() -> dict:
    """Modelica.Mechanics.Rotational.Examples.SimpleGearShift."""
    return {
        "inertias": {"engine": {"J": 1.0}, "ring": {"J": 0.0}, "load": {"J": 10.0}},
        "planetaries": {"planetary": {"sun": "engine", "ring": "ring", "carrier": "load", "ratio": 75 / 50}},
        "torques": {"engine_torque": {"at": "engine", "torque": lambda t: 20.0 if t >= 0.5 else 0.0}},
        "quadratic_loads": {"load_torque": {"at": "load", "tau_nominal": -20.0,
                                            "w_nominal": 10.471975511966}},
        "clutches": {"clutch": {"a": "engine", "b": "ring", "cgeo": 2.0, "fn_max": 100.0,
                                "fn": lambda t: _ramp(t, 2.0, 0.1)}},
        "brakes": {"brake": {"at": "ring", "cgeo": 2.0, "fn_max": 100.0,
                             "fn": lambda t: 1.0 - _ramp(t, 2.0, 0.1)}},
    }
