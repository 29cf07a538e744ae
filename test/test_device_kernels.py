"""The devices' numba kernels (physics/device_kernels.py) step bit for bit as the Python classes.

Each test runs a Python device object and a twin (a deep copy, packed into a
float64 state at the start) side by side over a few thousand random steps and
compares every output and, after unpacking, the twin's full ``vars()`` with the
Python object's: equal to the last bit (``float.hex``), not approximately.
"""
from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from clutch_twin.bench.config_model import load_bench_config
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
        return _bits(a) == _bits(b)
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
    """(config name, key, params) of every device section ``section`` in config/*.yaml."""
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
    cases = [(name, p) for name, p in _configs("hydraulics")]
    base = HydraulicParams()
    cases += [
        ("on_off", base),
        ("proportional", HydraulicParams(valve_type="proportional")),
        ("no_lag", HydraulicParams(valve_time_constant=0.0)),
        ("no_drain_lag", HydraulicParams(valve_type="proportional", drain_time_constant=0.0)),
        ("no_leak", HydraulicParams(leak_coefficient=0.0)),
        ("piston_output", HydraulicParams(force_output="piston", valve_type="proportional")),
        ("slow_valve", HydraulicParams(valve_time_constant=0.05, drain_time_constant=0.2)),
    ]
    return cases


@pytest.mark.parametrize("name,params", _valve_cases(), ids=[c[0] for c in _valve_cases()])
@pytest.mark.parametrize("dt2", [None, 2.5e-4])
def test_valve_step_matches_python_bit_for_bit(name, params, dt2):
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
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
        if i == 2500:                    # e-stop (drain) and reset, on both, through unpack/pack
            D.valve_unpack(twin, s)
            v.drain_now(), twin.drain_now()
            D.valve_pack(twin, s)
        elif i == 3200:
            D.valve_unpack(twin, s)
            v.reset(), twin.reset()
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
