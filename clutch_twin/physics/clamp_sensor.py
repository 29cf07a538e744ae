"""Clamp-load sensor of a dry clutch (``sensors/clamp_load/<k>``, PHYSICS 1.4 sensor model).

A load cell under the release bearing, referred to the clamp load: range
``0 .. range_max``, first-order lag, white noise as a fraction of full scale,
quantization; all `[ASSUMED]` (the study gives no sensor data for it).
"""
from __future__ import annotations

from dataclasses import dataclass

from .params import check_bounds, param
from .sensors import Sensor


@dataclass
class ClampLoadSensorParams:
    """Params file: ``clamp_load_sensor``."""

    range_max: float = param(10.0e3, "N", "full scale [ASSUMED]", min=0.0, min_exclusive=True)
    accuracy: float = param(0.002, "-", "noise sigma as a fraction of full scale [ASSUMED]", min=0.0)
    time_constant: float = param(0.001, "s", "first-order lag [ASSUMED]", min=0.0)
    resolution: float = param(1.0, "N", "quantization step (0: none) [ASSUMED]", min=0.0)
    rate: float = param(1000.0, "Hz", "published rate", min=0.0, min_exclusive=True)


def clamp_load_sensor(params: ClampLoadSensorParams, name: str, seed: int = 0) -> Sensor:
    """Clamp-load channel [N]."""
    check_bounds(params)
    return Sensor(name, range_min=0.0, range_max=params.range_max,
                  noise_sigma=params.accuracy * params.range_max, time_constant=params.time_constant,
                  resolution=params.resolution, rate=params.rate, seed=seed)
