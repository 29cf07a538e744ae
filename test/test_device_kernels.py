"""The devices' numba kernels (physics/device_kernels.py) step bit for bit as the Python classes.

Each test runs a Python device object and a twin (a deep copy, packed into a
float64 state at the start) side by side over a few thousand random steps and
compares every output and, after unpacking, the twin's full ``vars()`` with the
Python object's: equal to the last bit (``float.hex``), not approximately.
"""
from __future__ import annotations

import copy
import functools
import math
import os
import re
import subprocess
import sys
import zlib
from pathlib import Path

import numba
import numpy as np
import pytest

from clutch_twin.bench.config_model import load_bench_config
from clutch_twin.bench.devices import BenchDevices
from clutch_twin.bench.safety import OverpowerMonitor
from clutch_twin.physics import device_kernels as K
from clutch_twin.physics import device_state as D
from clutch_twin.physics.brake import PowderBrake, PowderBrakeParams
from clutch_twin.physics.clamp_sensor import ClampLoadSensorParams, clamp_load_sensor
from clutch_twin.physics.hydraulics import ClutchHydraulics, HydraulicParams
from clutch_twin.physics.motor import DriveMotor, DriveMotorParams
from clutch_twin.physics.sensors import (
    PressureSensorParams, Sensor, TemperatureSensorParams, TorqueSpeedSensorParams,
    pressure_sensor, speed_sensor, temperature_sensor, torque_sensor,
)
from clutch_twin.physics.thermal import PlateThermal, ThermalParams

ROOT = Path(__file__).resolve().parents[1]
#: the bench params files (the other config/*.yaml are a dyno and a linings table)
CONFIGS = [ROOT / "config" / f"{n}.yaml"
           for n in ("hmcvt", "separation_bench", "single_clutch", "dry_clutch_rig")]
DT = 1e-3


def _bits(x):
    """A number's exact float64 bit pattern (ints as the float they convert to)."""
    return float(x).hex() if not (isinstance(x, float) and math.isnan(x)) else "nan"


def _same(a, b) -> bool:
    if isinstance(a, bool) or isinstance(b, bool) or isinstance(a, str) or a is None:
        return type(a) is type(b) and a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        # an int parameter may reach a Python attribute as an int; the twin holds its float
        return (type(a) is type(b) or type(a) is int) and _bits(a) == _bits(b)
    if isinstance(a, tuple):
        return type(b) is tuple and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, list):
        return type(b) is list and a == b
    if isinstance(a, np.random.Generator):
        return a.bit_generator.state == b.bit_generator.state
    return a == b


def assert_same_vars(py, twin) -> None:
    va, vb = vars(py), vars(twin)
    assert va.keys() == vb.keys()
    bad = {k: (va[k], vb[k]) for k in va if not _same(va[k], vb[k])}
    assert not bad, bad


def _configs(section):
    """(name, params) of every device section ``section`` of the bench params files."""
    out = []
    for path in CONFIGS:
        cfg = load_bench_config(path)
        value = getattr(cfg, section)
        if isinstance(value, dict):
            out += [(f"{path.stem}.{k}", v) for k, v in value.items()]
        else:
            out.append((path.stem, value))
    return out


def _holds(rng, n, draw, lo=20, hi=400):
    """``n`` values held for random stretches of ``lo``..``hi`` steps, each drawn by ``draw``."""
    out = []
    while len(out) < n:
        out += [draw()] * int(rng.integers(lo, hi))
    return out[:n]


def _dts(rng, n, dt2=None):
    """The step sizes: ``DT``, switching to ``dt2`` for random stretches when given."""
    if dt2 is None:
        return [DT] * n
    return _holds(rng, n, lambda: DT if rng.random() < 0.6 else dt2, 50, 500)


# ------------------------------------------------------------------------- valve
def _valve_cases():
    return _configs("hydraulics") + [
        ("on_off", HydraulicParams()),
        ("proportional", HydraulicParams(valve_type="proportional")),
        ("no_lag", HydraulicParams(valve_time_constant=0.0)),
        ("no_drain_lag", HydraulicParams(valve_type="proportional", drain_time_constant=0.0)),
        ("no_leak", HydraulicParams(leak_coefficient=0.0)),
        ("piston_output", HydraulicParams(force_output="piston", valve_type="proportional")),
        ("slow_valve", HydraulicParams(valve_time_constant=0.05, drain_time_constant=0.2)),
    ]


@pytest.mark.parametrize("name,params", _valve_cases(), ids=[c[0] for c in _valve_cases()])
@pytest.mark.parametrize("dt2", [None, 2.5e-4])
def test_valve_step_matches_python_bit_for_bit(name, params, dt2):
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    v = ClutchHydraulics(params)
    twin = copy.deepcopy(v)
    s = np.zeros(D.VALVE_N)
    D.valve_pack(twin, s)
    n = 4000
    levels = [0.0, 1.0, 0.2, 0.45, 0.55, 0.8, 1.7, -0.3, math.nan]
    commands = _holds(rng, n, lambda: levels[int(rng.integers(len(levels)))]
                      if rng.random() < 0.6 else float(rng.random()))
    dts = _dts(rng, n, dt2)
    pars = {dt: D.valve_params(twin, dt) for dt in set(dts)}
    phases = set()
    for i, (dt, c) in enumerate(zip(dts, commands)):
        if i in (1200, 2500, 3200):      # an imposed pressure, e-stop (drain), reset: on
            D.valve_unpack(twin, s)      # both, the twin through unpack and pack
            for obj in (v, twin):
                if i == 1200:
                    obj.impose_pressure(0.7 * obj.kiss_pressure)
                else:
                    obj.drain_now() if i == 2500 else obj.reset()
            D.valve_pack(twin, s)
        f_py = v.step(dt, c)
        f_k = K.valve_step(s, pars[dt], c)
        assert _bits(f_py) == _bits(f_k), (i, f_py, f_k)
        assert _bits(v.normal_force) == _bits(K.valve_normal_force(s, pars[dt]))
        phases.add("rest" if v.pressure < v.rest_pressure else
                   "fill" if v.pressure < v.kiss_pressure else "oil")
    D.valve_unpack(twin, s)
    assert_same_vars(v, twin)
    assert phases == {"rest", "fill", "oil"}


def test_valve_params_leave_the_object_untouched():
    v = ClutchHydraulics(HydraulicParams())
    before = copy.deepcopy(v)
    D.valve_params(v, DT)
    assert_same_vars(before, v)


def test_valve_after_unpack_steps_on_in_python_as_if_it_had_never_left():
    v = ClutchHydraulics(HydraulicParams(valve_type="proportional"))
    twin = copy.deepcopy(v)
    s = np.zeros(D.VALVE_N)
    D.valve_pack(twin, s)
    p = D.valve_params(twin, DT)
    for i in range(300):
        v.step(DT, 0.7)
        K.valve_step(s, p, 0.7)
    D.valve_unpack(twin, s)
    for i in range(300):
        assert _bits(v.step(DT, 0.3)) == _bits(twin.step(DT, 0.3))
    assert_same_vars(v, twin)


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan])
def test_params_reject_a_step_python_rejects(dt):
    with pytest.raises(ValueError, match="dt must be > 0"):
        D.valve_params(ClutchHydraulics(HydraulicParams()), dt)
    with pytest.raises(ValueError, match="dt must be > 0"):
        D.sensor_params(pressure_sensor(PressureSensorParams(), "p"), dt)


def test_kernels_run_inside_a_compiled_loop():
    @numba.njit
    def run(s, p, commands, out):
        for i in range(len(commands)):
            out[i] = K.valve_step(s, p, commands[i])

    v = ClutchHydraulics(HydraulicParams())
    twin = copy.deepcopy(v)
    s = np.zeros(D.VALVE_N)
    D.valve_pack(twin, s)
    commands = np.repeat([1.0, 0.0, 1.0], 400)
    out = np.zeros(len(commands))
    run(s, D.valve_params(twin, DT), commands, out)
    ref = [v.step(DT, c) for c in commands]
    assert [_bits(x) for x in out.tolist()] == [_bits(x) for x in ref]
    D.valve_unpack(twin, s)
    assert_same_vars(v, twin)


# ------------------------------------------------------------------------- motor
def _motor_cases():
    cases = _configs("motor")
    cases += [
        ("electric", DriveMotorParams()),
        ("electric_no_lag", DriveMotorParams(torque_time_constant=0.0)),
        ("diesel", DriveMotorParams(motor_type="diesel")),
        ("diesel_no_lag", DriveMotorParams(motor_type="diesel", torque_time_constant=0.0)),
        # whole numbers in a params file stay ints in the dataclass
        ("electric_ints", DriveMotorParams(rated_power=45000, max_speed=520, max_torque=2000,
                                           speed_kp=20, speed_ki=400)),
        ("diesel_ints", DriveMotorParams(motor_type="diesel", governed_speed=230, governor_droop=1,
                                         diesel_max_torque=600, diesel_friction_torque=50,
                                         idle_speed=80)),
    ]
    return cases


@pytest.mark.parametrize("name,params", _motor_cases(), ids=[c[0] for c in _motor_cases()])
@pytest.mark.parametrize("has_command,has_limit", [(True, True), (True, False), (False, True),
                                                   (False, False)])
def test_motor_step_matches_python_bit_for_bit(name, params, has_command, has_limit):
    rng = np.random.default_rng([zlib.crc32(name.encode()), has_command, has_limit])
    m = DriveMotor(params)
    twin = copy.deepcopy(m)
    s = np.zeros(D.MOTOR_N)
    D.motor_pack(twin, s)
    electric = params.motor_type == "electric"
    top = params.max_speed if electric else params.governed_speed
    lo, hi = (-top, top) if electric else (params.idle_speed, top)

    def asked(c):                    # the speed the command asks for, within the limits
        return min(hi, max(lo, c)) if has_command else (0.0 if electric else hi)
    # (speed, command, limit) held for 600 steps (1500 the first two): at standstill with a
    # large error (torque limit, both signs), above the power corner, at the clipped speed
    # limit (both ends), tracking, overrunning (diesel friction), within the friction fade;
    # then random
    corner = 0.5 * params.rated_power / params.max_torque
    segments = [(corner if electric else 0.5 * top, 0.3 * top if electric else top, 1e4),
                (-corner, -0.3 * top, 1e4), (corner, 0.3 * top, 300.0),
                (0.5 * top, 0.9 * top, 1e4), (asked(1.2 * top), 1.2 * top, 1e4),
                (asked(-1.3 * top), -1.3 * top, 50.0), (asked(0.3 * top), 0.3 * top, 1e4),
                (1.05 * asked(0.9 * top), 0.9 * top, 1e4), (0.5, 0.9 * top, 0.0),
                (-1.0, 0.5 * top, -300.0)]
    for _ in range(10):
        c = float(rng.choice([-1.3, -0.5, 0.0, 0.3, 0.9, 1.2]) * top + rng.normal(0.0, 5.0))
        w = float(rng.choice([-0.8, -0.01, 0.002, 0.1, 0.5, 0.95])) * top
        segments.append((asked(c) if rng.random() < 0.3 else w, c,
                         float(rng.choice([-300.0, 50.0, 500.0, 1e4, 0.0]))))
    speeds, commands, limits = [], [], []
    for j, (w, c, lim) in enumerate(segments):
        k = 1500 if j < 2 else 600       # the integrator needs time to reach the limit
        speeds += (w + rng.normal(0.0, 0.02, k)).tolist()
        commands += [c] * k
        limits += [lim] * k
    n = len(speeds)
    dts = _dts(rng, n, 5e-4 if has_limit else None)
    pars = {dt: D.motor_params(twin, dt) for dt in set(dts)}
    seen = set()
    for i in range(n):
        if i in (5000, 5200):            # e-stop / reset, on both, through unpack/pack
            D.motor_unpack(twin, s)
            for obj in (m, twin):
                obj.estop() if i == 5000 else obj.reset()
            D.motor_pack(twin, s)
        w, c, lim, dt = speeds[i], commands[i], limits[i], dts[i]
        t_py = m.step(dt, w, c if has_command else None, lim if has_limit else None)
        t_k = K.motor_step(s, pars[dt], w, c, has_command, lim, has_limit)
        assert _bits(t_py) == _bits(t_k), (i, t_py, t_k)
        seen.add(m.limit)
    D.motor_unpack(twin, s)
    assert_same_vars(m, twin)
    want = {"none", "torque"} | ({"external"} if has_limit else set()) \
        | ({"speed"} if has_command else set())
    if electric:
        want.add("power")
    assert want <= seen, seen


@pytest.mark.parametrize("limit", D.LIMIT_CODES)
def test_motor_limit_survives_pack_and_unpack_as_its_string(limit):
    m = DriveMotor(DriveMotorParams())
    m.limit = limit
    s = np.zeros(D.MOTOR_N)
    D.motor_pack(m, s)
    m.limit = "?"
    D.motor_unpack(m, s)
    assert m.limit == limit


# ------------------------------------------------------------------------- brake
def _brake_cases():
    return _configs("brake") + [
        ("default", PowderBrakeParams()),
        ("no_lag", PowderBrakeParams(time_constant=0.0)),
        ("no_hysteresis", PowderBrakeParams(hysteresis=0.0, residual_torque=0.0)),
        ("ints", PowderBrakeParams(torque_per_amp=1800, current_offset=0, rated_current=3,
                                   rated_torque=5000, max_slip_power=45000)),
    ]


@pytest.mark.parametrize("name,params", _brake_cases(), ids=[c[0] for c in _brake_cases()])
@pytest.mark.parametrize("dt2", [None, 2e-3])
def test_brake_step_matches_python_bit_for_bit(name, params, dt2):
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    b = PowderBrake(params)
    twin = copy.deepcopy(b)
    s = np.zeros(D.BRAKE_N)
    D.brake_pack(twin, s)
    n = 5000
    rated = params.rated_current
    # ramps up and down across the hysteresis band, above the rating, negative and NaN
    # currents; speeds low and high enough for slip power above the rating
    ramp = np.abs(np.cumsum(rng.normal(0.0, 0.02 * rated, n)))
    jumps = _holds(rng, n, lambda: float(rng.choice([0.0, 0.0, 0.5 * rated, 1.5 * rated,
                                                     -0.7 * rated, math.nan])))
    currents = [j if rng.random() < 0.3 or j != 0.0 else float(r) for j, r in zip(jumps, ramp)]
    speeds = _holds(rng, n, lambda: float(rng.choice([0.0, 2.0, -30.0, 150.0, 400.0])), 50, 600)
    dts = _dts(rng, n, dt2)
    pars = {dt: D.brake_params(twin, dt) for dt in set(dts)}
    saturated = 0
    for i in range(n):
        if i in (2000, 2600):
            D.brake_unpack(twin, s)
            for obj in (b, twin):
                obj.estop() if i == 2000 else obj.reset()
            D.brake_pack(twin, s)
        t_py = b.step(dts[i], currents[i], speeds[i])
        t_k = K.brake_step(s, pars[dts[i]], currents[i], speeds[i])
        assert _bits(t_py) == _bits(t_k), (i, t_py, t_k)
        saturated += b.saturated
    D.brake_unpack(twin, s)
    assert_same_vars(b, twin)
    reach = params.torque_per_amp * (rated - params.current_offset) >= params.rated_torque
    assert b.overpower_events > 1 and saturated < n and (saturated > 0 or not reach)


@pytest.mark.parametrize("trip", [0.0, 0.05, 0.5])
def test_overpower_update_matches_the_monitor(trip):
    params = PowderBrakeParams(overpower_trip_time=trip)
    mon = OverpowerMonitor(params, DT)
    brake = PowderBrake(params)
    rng = np.random.default_rng(7)
    time, trips = 0.0, 0
    for exceeded in _holds(rng, 5000, lambda: bool(rng.random() < 0.5), 10, 800):
        brake.slip_power_exceeded = exceeded
        reason = mon.update(brake)
        time, tripped = K.overpower_update(time, exceeded, DT, trip)
        assert _bits(time) == _bits(mon.time)
        assert tripped == (reason is not None)
        trips += tripped
    assert trips > 0


# -------------------------------------------------------------- bench-built devices
@functools.lru_cache(maxsize=None)
def _bench(name):
    """The devices of config/``name``.yaml as BenchDevices builds them (seed 3)."""
    return BenchDevices(load_bench_config(ROOT / "config" / f"{name}.yaml"), seed=3)


BENCHES = [p.stem for p in CONFIGS]


# ----------------------------------------------------------------------- thermal
def _thermal_cases():
    cases = [(f"{b}.{k}", b, k, None) for b, k in (("hmcvt", "k1"), ("hmcvt", "k2"),
                                                   ("single_clutch", "k1"))]
    return cases + [("default", None, None, ThermalParams()),
                    ("contact", None, None, ThermalParams(contact_conductance=40.0)),
                    ("no_cooling", None, None, ThermalParams(oil_heat_transfer=0.0))]


def _thermal(bench, key, params):
    if params is not None:
        return PlateThermal(params, 12 * 5.446e-3)
    th = _bench(bench).plant.thermal
    if key not in th:
        pytest.fail(f"{bench} has no wet pack {key} (its packs: {sorted(th)})")
    return copy.deepcopy(th[key])


@pytest.mark.parametrize("name,bench,key,params", _thermal_cases(),
                         ids=[c[0] for c in _thermal_cases()])
@pytest.mark.parametrize("dt2", [None, 4e-3])
def test_thermal_step_matches_python_bit_for_bit(name, bench, key, params, dt2):
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    th = _thermal(bench, key, params)
    twin = copy.deepcopy(th)
    s = np.zeros(D.THERMAL_N)
    D.thermal_pack(twin, s)
    n = 4000
    powers = _holds(rng, n, lambda: float(rng.choice([0.0, -5e-7, -1e-6, 3e3, 4e4, -1.0,
                                                      math.nan, math.inf, 1.5e5])))
    powers = [x * (1.0 + 0.1 * rng.random()) if x == x and x > 0.0 else x for x in powers]
    dts = _dts(rng, n, dt2)
    pars = {dt: D.thermal_params(twin, dt) for dt in set(dts)}
    refused = 0
    for i, (dt, q) in enumerate(zip(dts, powers)):
        if i % 700 == 0:                 # the sump temperature changes between steps
            th.oil_temperature = s[D.T_OIL] = 20.0 + 60.0 * float(rng.random())
        before = s.copy()
        try:
            t_py = th.step(dt, q)
        except ValueError:
            t_py = None
        t_k = K.thermal_step(s, pars[dt], q)
        assert K.thermal_power_ok(q) == (t_py is not None)
        if t_py is None:
            refused += 1
            assert math.isnan(t_k) and before.tobytes() == s.tobytes(), i
        else:
            assert _bits(t_py) == _bits(t_k), (i, t_py, t_k)
    D.thermal_unpack(twin, s)
    assert_same_vars(th, twin)
    assert 0 < refused < n and th.heat_in > 0.0


# ------------------------------------------------------------------------ sensor
def _bench_sensors(bench):
    dev = _bench(bench)
    return [copy.deepcopy(sensor) for group in ("speed_sensors", "torque_sensors",
                                                "pressure_sensors", "temperature_sensors",
                                                "clamp_sensors")
            for sensor in getattr(dev, group).values()]


ts = TorqueSpeedSensorParams()
_CUSTOM = {
    "plain": lambda: Sensor("plain", range_min=-1.0, range_max=1.0, seed=1, initial=0.0),
    "lag_noise": lambda: Sensor("lag_noise", range_min=-10.0, range_max=10.0, noise_sigma=0.3,
                                time_constant=0.004, seed=2),
    "speed": lambda: speed_sensor(ts, "shaft", 5),
    "speed_res0": lambda: speed_sensor(TorqueSpeedSensorParams(speed_resolution=0.0), "shaft", 5),
    "torque": lambda: torque_sensor(ts, "shaft", 6),
    "pressure": lambda: pressure_sensor(PressureSensorParams(), "pressure/k9", 7),
    "pressure_res0": lambda: pressure_sensor(PressureSensorParams(resolution=0.0), "p", 7),
    "temperature": lambda: temperature_sensor(TemperatureSensorParams(), "temperature/k9", 8),
    "clamp": lambda: clamp_load_sensor(ClampLoadSensorParams(), "clamp_load/c9", 9),
}


def _run_sensor(x, rng):
    """Run ``x`` and a kernel twin over 10000 random updates with reads at its rate."""
    assert D.supported(x) is None
    twin = copy.deepcopy(x)
    s = np.zeros(D.SENSOR_N)
    D.sensor_pack(twin, s)
    noise = D.sensor_noise(twin)
    n = 10000
    lo, hi = x.range_min, x.range_max
    span = hi - lo
    # in range, at and beyond both ends, inside the dead band, near zero
    levels = [lo - 0.2 * span, lo, lo + 0.01 * span, 0.0, 0.5 * x.dead_band, -x.dead_band,
              0.5 * (lo + hi), hi - 1e-3 * span, hi, hi + 0.3 * span]
    truth = _holds(rng, n, lambda: levels[int(rng.integers(len(levels)))]
                   + float(rng.normal(0.0, 0.02 * span)) * (rng.random() < 0.5), 5, 300)
    every = max(1, round(1.0 / (x.rate * DT)))
    dts = _dts(rng, n, 5e-4)
    pars = {dt: D.sensor_params(twin, dt) for dt in set(dts)}
    refills = saturated = 0
    for i, (dt, v) in enumerate(zip(dts, truth)):
        x.update(dt, v)
        K.sensor_update(s, pars[dt], v)
        if i % every == 0 or rng.random() < 0.05:
            r_py = x.read()
            if not K.sensor_can_read(s, noise):
                D.sensor_unpack(twin, s)
                r_k = twin.read()                # the Python read draws the next block
                D.sensor_pack(twin, s)
                noise = D.sensor_noise(twin)
                refills += 1
            else:
                r_k = K.sensor_read(s, pars[dt], noise)
            assert _bits(r_py) == _bits(r_k), (x.name, i, r_py, r_k)
            saturated += x.saturated
    D.sensor_unpack(twin, s)
    assert_same_vars(x, twin)
    assert x.saturation_count == saturated > 0 and x.reading_count > saturated
    assert refills >= (1 if every == 1 else 0)


@pytest.mark.parametrize("name", sorted(_CUSTOM))
def test_sensor_update_and_read_match_python_bit_for_bit(name):
    x = _CUSTOM[name]()
    if x.value is None:
        x.update(DT, 0.0)
    _run_sensor(x, np.random.default_rng(zlib.crc32(name.encode())))


@pytest.mark.parametrize("bench", BENCHES)
def test_bench_sensors_match_python_bit_for_bit(bench):
    sensors = _bench_sensors(bench)
    assert len(sensors) >= 5
    for x in sensors:
        _run_sensor(x, np.random.default_rng(zlib.crc32(x.name.encode())))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_sensor_read_refuses_what_python_refuses(bad):
    x = speed_sensor(ts, "shaft", 5)
    x.update(DT, 1.0)
    x.read()
    twin = copy.deepcopy(x)
    s = np.zeros(D.SENSOR_N)
    D.sensor_pack(twin, s)
    p = D.sensor_params(twin, DT)
    x.update(DT, bad)
    K.sensor_update(s, p, bad)
    before = s.copy()
    with pytest.raises((ValueError, OverflowError)):
        x.read()
    assert math.isnan(K.sensor_read(s, p, D.sensor_noise(twin)))
    assert before.tobytes() == s.tobytes()


def test_unquantized_nan_reading_is_a_reading():
    x = Sensor("raw", range_min=0.0, range_max=1.0, seed=1, initial=0.5)
    twin = copy.deepcopy(x)
    x.update(DT, math.nan)
    r_py = x.read()
    s = np.zeros(D.SENSOR_N)
    D.sensor_pack(twin, s)
    p = D.sensor_params(twin, DT)
    K.sensor_update(s, p, math.nan)
    assert not K.sensor_can_read(s, D.sensor_noise(twin))     # no block drawn yet
    D.sensor_unpack(twin, s)
    twin.read()
    D.sensor_pack(twin, s)
    twin_next = x.read()
    r_k = K.sensor_read(s, p, D.sensor_noise(twin))
    assert math.isnan(r_py) and math.isnan(r_k) and math.isnan(twin_next)
    assert s[D.S_READ_COUNT] == 2 and s[D.S_SAT_COUNT] == 2


def test_sensor_noise_is_cached_per_block():
    x = pressure_sensor(PressureSensorParams(), "p", 1)
    x.update(DT, 1e5)
    x.read()
    a = D.sensor_noise(x)
    assert a is D.sensor_noise(x) and a.tolist() == x._noise
    x._next = len(x._noise)
    x.read()                                      # a new block
    b = D.sensor_noise(x)
    assert b is not a and b.tolist() == x._noise


# ------------------------------------------------------------------ pack / unpack
_TRIPLES = {"valve": (D.VALVE_N, D.valve_pack, D.valve_unpack),
            "motor": (D.MOTOR_N, D.motor_pack, D.motor_unpack),
            "brake": (D.BRAKE_N, D.brake_pack, D.brake_unpack),
            "thermal": (D.THERMAL_N, D.thermal_pack, D.thermal_unpack),
            "sensor": (D.SENSOR_N, D.sensor_pack, D.sensor_unpack)}


def _hmcvt_devices():
    dev = _bench("hmcvt")
    return {"valve": dev.valves["k2"], "motor": dev.motor, "brake": dev.brake,
            "thermal": dev.plant.thermal["k2"], "sensor": dev.pressure_sensors["k2"]}


@pytest.mark.parametrize("kind", sorted(_TRIPLES))
@pytest.mark.parametrize("stepped", [False, True])
def test_pack_then_unpack_leaves_the_object_as_it_was(kind, stepped):
    obj = copy.deepcopy(_hmcvt_devices()[kind])
    if stepped:                          # the dt caches filled, odd values in the counters
        step = {"valve": lambda o: o.step(DT, 0.8), "motor": lambda o: o.step(DT, 150.0),
                "brake": lambda o: o.step(DT, 2.0, 300.0), "thermal": lambda o: o.step(DT, 7e3),
                "sensor": lambda o: (o.update(DT, 4e6), o.read())}[kind]
        for _ in range(37):
            step(obj)
    n, pack, unpack = _TRIPLES[kind]
    before = copy.deepcopy(obj)
    s = np.full(n, np.nan)
    pack(obj, s)
    assert not np.isnan(s).any()
    unpack(obj, s)
    assert_same_vars(before, obj)


def _doc_tables():
    """{device: [(slot, attribute)]} from device_state's docstring tables."""
    tables, kind = {}, None
    names = {"Valve": "valve", "Drive motor": "motor", "Powder brake": "brake",
             "Plate temperatures": "thermal", "Sensor": "sensor"}
    for line in D.__doc__.splitlines():
        for head, k in names.items():
            if line.startswith(head + " ("):
                kind = k
                tables[k] = []
        m = re.match(r"^(\d+)(?:-(\d+))?\s+(\w+)\s", line)
        if kind and m:
            first, last = int(m.group(1)), int(m.group(2) or m.group(1))
            tables[kind] += [(i, m.group(3), i - first) for i in range(first, last + 1)]
    return tables


@pytest.mark.parametrize("kind", sorted(_TRIPLES))
def test_docstring_tables_name_the_slots_pack_writes(kind):
    obj = copy.deepcopy(_hmcvt_devices()[kind])
    rows = _doc_tables()[kind]
    n, pack, _ = _TRIPLES[kind]
    assert [r[0] for r in rows] == list(range(n))
    for slot, attr, j in rows:            # a distinct marker in each attribute in turn
        saved = getattr(obj, attr)
        if isinstance(saved, tuple):
            setattr(obj, attr, saved[:j] + (1234.5,) + saved[j + 1:])
        elif attr == "limit":
            setattr(obj, attr, "speed")
        else:
            setattr(obj, attr, 3 if isinstance(saved, (bool, int)) else 1234.5)
        s = np.zeros(n)
        pack(obj, s)
        want = {"limit": D.LIMIT_CODES.index("speed")}.get(attr, 3 if isinstance(
            saved, (bool, int)) else 1234.5)
        assert s[slot] == want, (slot, attr)
        setattr(obj, attr, saved)


# --------------------------------------------------------------------- supported
class _OwnValve(ClutchHydraulics):
    pass


@pytest.mark.parametrize("obj,reason", [
    (lambda: Sensor("fresh", range_min=0.0, range_max=1.0), "no value yet"),
    (lambda: _OwnValve(HydraulicParams()), "_OwnValve has no compiled kernel"),
    (lambda: OverpowerMonitor(PowderBrakeParams(), DT), "has no compiled kernel"),
])
def test_supported_names_what_the_kernels_cannot_step(obj, reason):
    assert reason in D.supported(obj())


@pytest.mark.parametrize("obj", [
    lambda: ClutchHydraulics(HydraulicParams()), lambda: DriveMotor(DriveMotorParams()),
    lambda: PowderBrake(PowderBrakeParams()), lambda: PlateThermal(ThermalParams(), 0.06),
    lambda: Sensor("x", range_min=0.0, range_max=1.0, initial=0.0)])
@pytest.mark.parametrize("estop", [False, True])
def test_supported_takes_every_device_also_estopped(obj, estop):
    o = obj()
    if estop and hasattr(o, "estop"):
        o.estop()
    assert D.supported(o) is None


# ------------------------------------------------------------- the pure-Python path
def _fresh(code, **env):
    e = {**os.environ, "PYTHONPATH": str(ROOT), **env}
    return subprocess.run([sys.executable, "-c", code], env=e, capture_output=True, text=True,
                          timeout=600)


def test_device_state_imports_without_numba():
    r = _fresh("import sys\nimport clutch_twin.physics.device_state as d\n"
               "print('numba' in sys.modules, d.VALVE_N)")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "13"]


def test_jit_off_runs_the_bench_without_numba_or_the_kernels():
    code = ("import sys\n"
            "from clutch_twin.bench.config_model import load_bench_config\n"
            "from clutch_twin.bench.runner import run_program\n"
            "from clutch_twin.programs import load_program\n"
            "cfg = load_bench_config('config/hmcvt.yaml')\n"
            "prog = load_program('config/programs/hm1_to_hm2.yaml', cfg.packs)\n"
            "run_program(cfg, prog, None, max_duration=0.05)\n"
            "print('numba' in sys.modules, 'clutch_twin.physics.device_kernels' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=600, env={**os.environ, "PYTHONPATH": str(ROOT),
                                         "CLUTCH_TWIN_JIT": "0"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[-2:] == ["False", "False"]
