"""Bench sensors (clutch_twin.physics.sensors)."""
from __future__ import annotations

import math
import statistics

import pytest

from clutch_twin.physics.params import ParamError, check_bounds
from clutch_twin.physics.sensors import (NOISE_BLOCK, PressureSensorParams, Sensor,
                                         TemperatureSensorParams, TorqueSpeedSensorParams,
                                         pressure_sensor, speed_sensor, temperature_sensor,
                                         torque_sensor)

DT = 1e-3


def readings(sensor: Sensor, true_value: float, n: int, updates_per_read: int = 1) -> list[float]:
    out = []
    for _ in range(n):
        for _ in range(updates_per_read):
            sensor.update(DT, true_value)
        out.append(sensor.read())
    return out


@pytest.mark.parametrize("tau", [0.002, 0.1, 0.5])
def test_first_order_lag_reaches_63_percent_after_one_time_constant(tau: float) -> None:
    s = Sensor("lag", range_min=-10.0, range_max=10.0, time_constant=tau, initial=0.0)
    for _ in range(int(round(tau / DT))):
        s.update(DT, 1.0)
    assert s.value == pytest.approx(1.0 - math.exp(-1.0), rel=1e-9)
    assert s.read() == pytest.approx(s.value, rel=1e-12)   # no noise, no quantization


def test_infrared_sensor_rises_95_percent_in_300_ms() -> None:
    s = temperature_sensor(TemperatureSensorParams(accuracy=0.0, resolution=0.0), "temperature/k1")
    s.update(DT, 20.0)                 # a sensor that was on before: starts at the true value
    assert s.value == 20.0
    trace = []
    for _ in range(400):
        s.update(DT, 120.0)
        trace.append(s.value)
    t95 = (next(i for i, v in enumerate(trace) if v >= 20.0 + 0.95 * 100.0) + 1) * DT
    assert t95 == pytest.approx(0.300, abs=0.005)


@pytest.mark.parametrize("true_torque, reading", [(1352.0, 1000.0), (-1352.0, -1000.0)])
def test_torque_above_the_tr1c_range_is_clipped_and_flagged(true_torque: float, reading: float) -> None:
    s = torque_sensor(TorqueSpeedSensorParams(), "torque_speed/output", seed=1)
    values = readings(s, true_torque, 50)
    assert all(v == reading for v in values[5:])
    assert s.saturated
    assert s.saturation_count >= 45
    count = s.saturation_count
    back = readings(s, 500.0, 50)
    assert not s.saturated
    assert back[-1] == pytest.approx(500.0, abs=5.0)
    assert count <= s.saturation_count <= count + 3     # until the 2 ms lag has come down


def test_noise_at_a_range_end_is_clipped_but_not_saturation() -> None:
    s = pressure_sensor(PressureSensorParams(), "pressure/k1", seed=3)
    values = readings(s, 0.0, 500, updates_per_read=1)
    assert min(values) == 0.0 and max(values) > 0.0
    assert s.saturation_count == 0


def test_same_seed_and_name_give_identical_readings() -> None:
    def sequence(name: str, seed: int) -> list[float]:
        s = torque_sensor(TorqueSpeedSensorParams(), name, seed=seed)
        return readings(s, 300.0, NOISE_BLOCK + 500)    # across a noise-block refill

    a = sequence("torque_speed/input", 7)
    assert a == sequence("torque_speed/input", 7)
    assert a != sequence("torque_speed/output", 7)
    assert a != sequence("torque_speed/input", 8)


def test_torque_and_speed_channels_of_one_sensor_have_independent_noise() -> None:
    p = TorqueSpeedSensorParams(torque_resolution=0.0, speed_resolution=0.0)
    t = torque_sensor(p, "torque_speed/input", seed=2)
    w = speed_sensor(p, "torque_speed/input", seed=2)
    assert t.name == "torque_speed/input/torque" and w.name == "torque_speed/input/speed"
    nt = [(x - 100.0) / t.noise_sigma for x in readings(t, 100.0, 2000)][10:]
    nw = [(x - 100.0) / w.noise_sigma for x in readings(w, 100.0, 2000)][10:]
    assert abs(statistics.correlation(nt, nw)) < 0.1


@pytest.mark.parametrize("resolution, true_value, expected", [
    (0.1, 12.34, 12.3), (0.1, 12.36, 12.4), (0.5, -3.3, -3.5), (0.0, 12.34, 12.34)])
def test_readings_are_quantized_to_the_resolution(resolution: float, true_value: float,
                                                  expected: float) -> None:
    s = Sensor("q", range_min=-100.0, range_max=100.0, resolution=resolution)
    assert readings(s, true_value, 3)[-1] == pytest.approx(expected, abs=1e-12)


def test_noisy_readings_are_multiples_of_the_resolution() -> None:
    p = TemperatureSensorParams()
    s = temperature_sensor(p, "temperature/k2", seed=5)
    for v in readings(s, 87.654, 200):
        assert v / p.resolution == pytest.approx(round(v / p.resolution), abs=1e-6)


@pytest.mark.parametrize("factory, params, true_value, sigma", [
    (torque_sensor, TorqueSpeedSensorParams(torque_resolution=0.0), 400.0, 0.001 * 1000.0),
    (speed_sensor, TorqueSpeedSensorParams(speed_resolution=0.0), 200.0, 1e-4 * 6000.0 * math.pi / 30),
    (temperature_sensor, TemperatureSensorParams(resolution=0.0), 120.0, 1.0),
    (pressure_sensor, PressureSensorParams(resolution=0.0), 3.0e6, 0.0036 * 10e6 / math.sqrt(9.6)),
])
def test_noise_sigma_is_the_accuracy_band(factory, params, true_value: float, sigma: float) -> None:
    s = factory(params, "noise", seed=11)
    values = readings(s, true_value, 20000)
    assert statistics.fmean(values) == pytest.approx(true_value, abs=4.0 * sigma / math.sqrt(20000))
    assert statistics.stdev(values) == pytest.approx(sigma, rel=0.03)


def test_pressure_reading_is_the_mean_of_its_period() -> None:
    p = PressureSensorParams(accuracy=0.0, resolution=0.0, time_constant=0.0)
    s = pressure_sensor(p, "pressure/k1")
    s.update(1e-4, 0.0)
    s.read()
    for i in range(1, 11):               # a 1 ms ramp at 0.1 ms physics steps
        s.update(1e-4, 1.0e6 * i)
    assert s.read() == pytest.approx(5.5e6)
    s.update(1e-4, 2.0e6)
    assert s.read() == pytest.approx(2.0e6)


def test_speed_below_the_threshold_reads_zero() -> None:
    p = TorqueSpeedSensorParams(speed_accuracy=0.0)
    s = speed_sensor(p, "torque_speed/input")
    assert readings(s, 0.5 * p.speed_min, 5)[-1] == 0.0
    assert not s.saturated
    assert readings(s, 50.0, 200)[-1] == pytest.approx(50.0, abs=p.speed_resolution)


@pytest.mark.parametrize("params, key, message", [
    (TorqueSpeedSensorParams(speed_min=700.0), "speed_min", "not below speed_max"),
    (PressureSensorParams(sample_rate=500.0), "sample_rate", "below the published rate"),
    (TemperatureSensorParams(range_min=400.0), "range_min", "not below range_max"),
    (TemperatureSensorParams(rate=0.0), "rate", "must be > 0"),
])
def test_inconsistent_sensor_parameters_are_rejected(params, key: str, message: str) -> None:
    with pytest.raises(ParamError, match=message) as info:
        check_bounds(params)
    assert info.value.key == key


@pytest.mark.parametrize("kwargs, message", [
    ({"range_min": 1.0, "range_max": 0.0}, "range_min 1.0 must be below range_max"),
    ({"seed": -1}, "seed must be an int >= 0"),
    ({"samples_per_reading": 0.5}, "samples_per_reading >= 1"),
])
def test_sensor_rejects_bad_construction(kwargs: dict, message: str) -> None:
    args = {"range_min": 0.0, "range_max": 1.0} | kwargs
    with pytest.raises(ValueError, match=message):
        Sensor("bad", **args)
