"""Bench sensors: torque/speed (TR-1C), piston pressure (FS), IR plate temperature (D4060A).

PHYSICS 1.1 and 1.4.  One :class:`Sensor` is one measured channel:

* ``update(dt, true_value)`` advances the sensing element, a first-order lag
  ``tau*dy/dt = x - y`` (exact exponential update; ``tau = 0``: none);
* ``read()`` returns one reading: lagged value + white noise (standard
  deviation ``noise_sigma``, from a seeded numpy Generator), quantized to
  ``resolution`` and clipped to ``[range_min, range_max]``.  When the measurand
  (the lagged value) is outside the range the reading is clipped AND
  ``saturated`` is set and ``saturation_count`` incremented -- never clipped
  silently.  Noise excursions of an in-range measurand past a range end (e.g.
  zero pressure) are clipped without counting as saturation.
  ``dead_band``: readings of a measurand with ``|y| < dead_band`` are 0 (the
  speed sensor's 1.2 r/min threshold).

Averaging (pressure): the FS sensor samples at ``sample_rate`` (9600 Hz) and the
bench publishes at ``rate`` (1 kHz) the MEAN of the internal samples of each
period.  The channel therefore returns the time mean of the lagged value since
the previous reading, with the noise of a mean of ``n = sample_rate/rate``
samples (``sigma/sqrt(n)``; a Gaussian, drawn as one sample).

Noise: seed = ``numpy.random.SeedSequence([seed, zlib.crc32(name)])``, i.e. the
run seed combined with a stable hash of the channel name; standard normals are
drawn in blocks of :data:`NOISE_BLOCK`.  Same seed and name -> identical
readings; different names -> independent noise.

The channel does not schedule itself: the caller reads at ``rate`` (stored on
the channel) and updates at the physics rate.  Factories build the channels of
each device from its params section (DESIGN §4 node names):
:func:`torque_sensor` / :func:`speed_sensor` (``torque_speed_sensor``),
:func:`pressure_sensor` (``pressure_sensor``), :func:`temperature_sensor`
(``temperature_sensor``).
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from clutch_twin.physics.params import ParamError, check_bounds, param

__all__ = ["Sensor", "TorqueSpeedSensorParams", "PressureSensorParams", "TemperatureSensorParams",
           "torque_sensor", "speed_sensor", "pressure_sensor", "temperature_sensor", "NOISE_BLOCK"]

#: Standard normals drawn per refill of a channel's noise buffer.
NOISE_BLOCK = 4096

_RPM = math.pi / 30.0


@dataclass
class TorqueSpeedSensorParams:
    """TR-1C torque/speed sensor (config section ``torque_speed_sensor``)."""

    torque_range: float = param(1000.0, "N*m", "torque range +-torque_range (TR-1C: 0-1000 N*m)",
                                min=0.0, min_exclusive=True)
    speed_min: float = param(1.2 * _RPM, "rad/s", "lowest measurable speed (1.2 r/min); below "
                             "it the speed reads 0", min=0.0)
    speed_max: float = param(6000.0 * _RPM, "rad/s", "speed range +-speed_max (6000 r/min)",
                             min=0.0, min_exclusive=True)
    accuracy: float = param(0.001, "-", "torque noise sigma as a fraction of full scale "
                            "(TR-1C: 0.1-0.2 %)", min=0.0)
    speed_accuracy: float = param(1e-4, "-", "speed noise sigma as a fraction of speed_max "
                                  "(pulse-counting speed channel [ASSUMED] 0.01 %)", min=0.0)
    time_constant: float = param(0.002, "s", "first-order lag of both channels [ASSUMED]", min=0.0)
    rate: float = param(1000.0, "Hz", "published rate", min=0.0, min_exclusive=True)
    torque_resolution: float = param(0.1, "N*m", "torque quantization step (0: none) [ASSUMED]",
                                     min=0.0)
    speed_resolution: float = param(0.01, "rad/s", "speed quantization step (0: none) [ASSUMED]",
                                    min=0.0)
    input_at: str = param("input_shaft", "-", "network inertia the input sensor measures (its speed "
                          "and its truth joint's effort)")
    output_at: str = param("output_shaft", "-", "network inertia the output sensor measures")

    def check(self) -> None:
        """Cross-field rule: a non-empty speed range."""
        if self.speed_min >= self.speed_max:
            raise ParamError("speed_min", f"{self.speed_min:g} rad/s is not below speed_max "
                             f"{self.speed_max:g} rad/s")


@dataclass
class PressureSensorParams:
    """FS piston-pressure sensor (config section ``pressure_sensor``)."""

    range_max: float = param(10.0e6, "Pa", "full scale; range 0..range_max [ASSUMED]",
                             min=0.0, min_exclusive=True)
    accuracy: float = param(0.0036, "-", "noise sigma of one internal sample as a fraction of "
                            "full scale (FS: 0.36 %)", min=0.0)
    sample_rate: float = param(9600.0, "Hz", "internal sampling rate (FS: 9600 Hz)",
                               min=0.0, min_exclusive=True)
    rate: float = param(1000.0, "Hz", "published rate; each reading is the mean of the internal "
                        "samples of its period", min=0.0, min_exclusive=True)
    time_constant: float = param(0.0005, "s", "first-order lag [ASSUMED]", min=0.0)
    resolution: float = param(100.0, "Pa", "quantization step (0: none) [ASSUMED]", min=0.0)

    def check(self) -> None:
        """Cross-field rule: at least one internal sample per published reading."""
        if self.sample_rate < self.rate:
            raise ParamError("sample_rate", f"{self.sample_rate:g} Hz is below the published "
                             f"rate {self.rate:g} Hz")


@dataclass
class TemperatureSensorParams:
    """D4060A infrared steel-plate temperature sensor (config section ``temperature_sensor``)."""

    range_min: float = param(-60.0, "degC", "lower end of the range (D4060A)", min=-273.15)
    range_max: float = param(380.0, "degC", "upper end of the range (D4060A)", min=-273.15)
    time_constant: float = param(0.1, "s", "first-order lag: the 300 ms response read as a 95 % "
                                 "rise (3*tau)", min=0.0)
    accuracy: float = param(1.0, "K", "noise sigma [ASSUMED]", min=0.0)
    rate: float = param(10.0, "Hz", "published rate", min=0.0, min_exclusive=True)
    resolution: float = param(0.1, "K", "quantization step (0: none) [ASSUMED]", min=0.0)

    def check(self) -> None:
        """Cross-field rule: a non-empty range."""
        if self.range_min >= self.range_max:
            raise ParamError("range_min", f"{self.range_min:g} degC is not below range_max "
                             f"{self.range_max:g} degC")


class Sensor:
    """One measured channel: lag, noise, quantization, range with saturation flag.

    ``name`` identifies the channel (it seeds the noise); ``seed`` is the run
    seed (int >= 0).  ``initial``: the element's starting value; ``None`` takes
    the first ``update``'s true value (a sensor that was on before the run).
    ``samples_per_reading`` > 1 makes ``read`` return the mean over its period
    (see module doc).

    Attributes: ``value`` (lagged, noise-free measurand), ``saturated`` (last
    reading), ``saturation_count``, ``reading_count``, ``rate`` [Hz],
    ``noise_sigma`` (of one reading).
    """

    #: called with (list, array) of every new noise block (the compiled loop keeps the array)
    block_hook = None

    def __init__(self, name: str, *, range_min: float, range_max: float,
                 noise_sigma: float = 0.0, time_constant: float = 0.0, resolution: float = 0.0,
                 dead_band: float = 0.0, samples_per_reading: float = 1.0, rate: float = 1000.0,
                 seed: int = 0, initial: float | None = None) -> None:
        if not range_min < range_max:
            raise ValueError(f"sensor {name}: range_min {range_min!r} must be below range_max "
                             f"{range_max!r}")
        if not (noise_sigma >= 0.0 and time_constant >= 0.0 and resolution >= 0.0
                and dead_band >= 0.0 and samples_per_reading >= 1.0 and rate > 0.0):
            raise ValueError(f"sensor {name}: noise_sigma, time_constant, resolution and "
                             f"dead_band must be >= 0, samples_per_reading >= 1, rate > 0")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"sensor {name}: seed must be an int >= 0, got {seed!r}")
        self.name = name
        self.range_min = float(range_min)
        self.range_max = float(range_max)
        self.averaging = samples_per_reading > 1.0
        self.noise_sigma = float(noise_sigma) / math.sqrt(samples_per_reading)
        self.time_constant = float(time_constant)
        self.resolution = float(resolution)
        self.dead_band = float(dead_band)
        self.rate = float(rate)
        self._rng = np.random.default_rng(
            np.random.SeedSequence([int(seed), zlib.crc32(name.encode("utf-8"))]))
        self._noise: list[float] = []
        self._next = 0
        self._dt = -1.0
        self._alpha = 1.0
        self.value: float | None = None if initial is None else float(initial)
        self._acc = 0.0
        self._acc_t = 0.0
        self.saturated = False
        self.saturation_count = 0
        self.reading_count = 0

    def update(self, dt: float, true_value: float) -> None:
        """Advance the sensing element by ``dt`` [s] towards ``true_value``."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        y = self.value
        if y is None:
            y = float(true_value)
        else:
            if dt != self._dt:
                self._dt = dt
                self._alpha = (1.0 - math.exp(-dt / self.time_constant)
                               if self.time_constant > 0.0 else 1.0)
            y += (true_value - y) * self._alpha
        self.value = y
        if self.averaging:
            self._acc += y * dt
            self._acc_t += dt

    def read(self) -> float:
        """One reading: noisy, quantized, clipped; sets ``saturated``."""
        if self.averaging and self._acc_t > 0.0:
            y = self._acc / self._acc_t
            self._acc = self._acc_t = 0.0
        else:
            y = self.value
            if y is None:
                y = 0.0
        i = self._next
        noise = self._noise
        if i >= len(noise):
            block = self._rng.standard_normal(NOISE_BLOCK)
            noise = self._noise = block.tolist()
            hook = Sensor.block_hook
            if hook is not None:
                hook(noise, block)
            i = 0
        self._next = i + 1
        x = y + self.noise_sigma * noise[i]
        db = self.dead_band
        if db and -db < y < db:
            x = 0.0
        res = self.resolution
        if res > 0.0:
            x = math.floor(x / res + 0.5) * res
        self.reading_count += 1
        lo, hi = self.range_min, self.range_max
        if lo <= y <= hi:
            self.saturated = False
        else:
            self.saturated = True
            self.saturation_count += 1
        if x > hi:
            return hi
        return lo if x < lo else x


def torque_sensor(params: TorqueSpeedSensorParams, name: str, seed: int = 0) -> Sensor:
    """Torque channel [N·m] of a TR-1C at ``name`` (noise seeded by ``name + '/torque'``)."""
    check_bounds(params)
    return Sensor(f"{name}/torque", range_min=-params.torque_range, range_max=params.torque_range,
                  noise_sigma=params.accuracy * params.torque_range,
                  time_constant=params.time_constant, resolution=params.torque_resolution,
                  rate=params.rate, seed=seed)


def speed_sensor(params: TorqueSpeedSensorParams, name: str, seed: int = 0) -> Sensor:
    """Speed channel [rad/s] of a TR-1C at ``name`` (noise seeded by ``name + '/speed'``)."""
    check_bounds(params)
    return Sensor(f"{name}/speed", range_min=-params.speed_max, range_max=params.speed_max,
                  noise_sigma=params.speed_accuracy * params.speed_max,
                  time_constant=params.time_constant, resolution=params.speed_resolution,
                  dead_band=params.speed_min, rate=params.rate, seed=seed)


def pressure_sensor(params: PressureSensorParams, name: str, seed: int = 0) -> Sensor:
    """Piston-pressure channel [Pa]: mean of ``sample_rate/rate`` internal samples per reading."""
    check_bounds(params)
    return Sensor(name, range_min=0.0, range_max=params.range_max,
                  noise_sigma=params.accuracy * params.range_max,
                  time_constant=params.time_constant, resolution=params.resolution,
                  samples_per_reading=params.sample_rate / params.rate, rate=params.rate,
                  seed=seed)


def temperature_sensor(params: TemperatureSensorParams, name: str, seed: int = 0) -> Sensor:
    """IR steel-plate temperature channel [degC]."""
    check_bounds(params)
    return Sensor(name, range_min=params.range_min, range_max=params.range_max,
                  noise_sigma=params.accuracy, time_constant=params.time_constant,
                  resolution=params.resolution, rate=params.rate, seed=seed)
