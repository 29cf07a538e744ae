"""Packed float64 state and constants of the bench devices, for compiled kernels (issue 14 item 4).

:mod:`.device_kernels` steps the valves, the drive motor, the powder brake, the
plate temperatures and the sensors inside numba code.  This module (plain
Python and numpy, numba is never imported here) moves each device object's
mutable state into one float64 array ``s`` and back, and collects the
constants its step needs (including the dt-dependent ones, computed exactly as
the object computes them) into one float64 array ``p``.  The Python classes
stay the reference; after ``*_unpack`` an object is exactly as if it had done
the kernel's steps itself (``vars()`` equal, test/test_device_kernels.py).

Booleans are 0.0/1.0, counters exact integers, the motor's ``limit`` a code
(:data:`LIMIT_CODES`).  The ``_dt`` slot and the slots after it hold the
object's own dt cache: the kernel copies the constants of ``p`` into them when
``p``'s dt differs from the cached one, as the object's ``step`` recomputes them.

Valve (:class:`~.hydraulics.ClutchHydraulics`), ``VALVE_N = 13``:

=====  ====================  ========  =========================================
slot   attribute             unit      meaning
=====  ====================  ========  =========================================
0      pressure              Pa        chamber pressure
1      valve_pressure        Pa        valve outlet pressure (lagging set-point)
2      command               -         last command, clipped to [0, 1]
3      estopped              0/1       e-stop latch (outlet at 0 until reset)
4      flow                  m^3/s     valve flow into the chamber at the step's end
5      leak_flow             m^3/s     leakage out of the chamber
6      _dt                   s         dt the cache below belongs to (-1: none)
7      _ev                   -         exp(-dt/valve_time_constant)
8      _ed                   -         exp(-dt/drain_time_constant)
9      _wv_oil               -         rising response weight, oil phase
10     _wv_fill              -         rising response weight, fill phase
11     _wd_oil               -         falling response weight, oil phase
12     _wd_fill              -         falling response weight, fill phase
=====  ====================  ========  =========================================

Drive motor (:class:`~.motor.DriveMotor`), ``MOTOR_N = 9``:

=====  ====================  ========  =========================================
slot   attribute             unit      meaning
=====  ====================  ========  =========================================
0      _dt                   s         dt of the cached lag factor (-1: none)
1      _alpha                -         1 - exp(-dt/torque_time_constant)
2      _integral             N*m       speed-controller integrator (electric)
3      _ref                  N*m       torque reference before the lag
4      torque                N*m       last output torque
5      power                 W         torque*speed
6      limit                 code      index in :data:`LIMIT_CODES`
7      speed_setpoint        rad/s     speed command after clipping
8      estopped              0/1       safe-torque-off / fuel-cut latch
=====  ====================  ========  =========================================

Powder brake (:class:`~.brake.PowderBrake`), ``BRAKE_N = 13``:

=====  ====================  ========  =========================================
slot   attribute             unit      meaning
=====  ====================  ========  =========================================
0      _dt                   s         dt of the cached lag factor (-1: none)
1      _alpha                -         1 - exp(-dt/time_constant)
2      _play                 A         play-operator current (hysteresis)
3      torque                N*m       brake torque magnitude
4      target_torque         N*m       static torque + hysteresis, before the coil lag
5      current               A         applied current magnitude
6      saturated             0/1       characteristic at rated_torque
7      slip_power            W         torque*|speed|
8      slip_power_exceeded   0/1       slip power above max_slip_power now
9      max_slip_power_seen   W         largest slip power so far
10     overpower_time        s         cumulative time above max_slip_power
11     overpower_events      count     excursions above max_slip_power
12     estopped              0/1       coil de-energised until reset
=====  ====================  ========  =========================================

Plate temperatures (:class:`~.thermal.PlateThermal`), ``THERMAL_N = 13``:

=====  ====================  ========  =========================================
slot   attribute             unit      meaning
=====  ====================  ========  =========================================
0      steel_temperature     degC      steel-plate node
1      friction_temperature  degC      friction-plate node
2      oil_temperature       degC      sump temperature (may change between steps)
3      heat_in               J         cumulative friction heat
4      heat_to_oil           J         cumulative heat to the oil
5      heat_flux             W/m^2     last step's flux P/friction_area
6      _dt                   s         dt of the cached matrix (-1: none)
7-12   _m                    W/K       (C_G/dt, C_m/dt, a11, a22, G_c, det)
=====  ====================  ========  =========================================

Sensor (:class:`~.sensors.Sensor`), ``SENSOR_N = 9`` (the noise buffer stays
in Python, :func:`sensor_noise` gives it as an array; ``value`` must not be None):

=====  ====================  ========  =========================================
slot   attribute             unit      meaning
=====  ====================  ========  =========================================
0      value                 unit      lagged, noise-free measurand
1      _dt                   s         dt of the cached lag factor (-1: none)
2      _alpha                -         1 - exp(-dt/time_constant)
3      _acc                  unit*s    averaging accumulator (integral of value)
4      _acc_t                s         averaging accumulator (time)
5      saturated             0/1       last reading's measurand out of range
6      saturation_count      count     readings out of range so far
7      reading_count         count     readings so far
8      _next                 index     next noise sample in the buffer
=====  ====================  ========  =========================================

Constants ``p`` (``*_params(obj, dt)``; the first slots are dt and the values of the
dt cache for that dt, in the order of the state's cache slots; flags are 0.0/1.0):

* valve, ``VALVE_P = 19``: 0 dt [s], 1-6 ``_ev, _ed, _wv_oil, _wv_fill, _wd_oil,
  _wd_fill`` [-], 7 proportional, 8 line pressure [Pa], 9 charge flow [m^3/s], 10
  conductance G [m^3/(s*Pa)], 11 leak coefficient [m^3/(s*Pa)], 12 valve pressure drop
  [Pa], 13 piston area [m^2], 14 rest and 15 kiss pressure [Pa], 16 oil and 17 fill
  capacitance [m^3/Pa], 18 piston force output;
* motor, ``MOTOR_P = 14``: 0 dt [s], 1 lag factor [-], 2 diesel, 3 rated power [W],
  4 max speed [rad/s], 5 max torque [N*m], 6 kp [N*m*s/rad], 7 ki [N*m/rad], 8 governed
  speed [rad/s], 9 droop [-], 10 diesel full-load and 11 friction torque [N*m], 12 idle
  speed [rad/s], 13 friction fade speed [rad/s];
* brake, ``BRAKE_P = 9``: 0 dt [s], 1 lag factor [-], 2 rated current [A], 3 play
  half-width [A], 4 torque per amp [N*m/A], 5 current offset [A], 6 rated torque and
  7 residual torque [N*m], 8 max slip power [W];
* thermal, ``THERMAL_P = 11``: 0 dt [s], 1-6 ``_m`` for dt [W/K], 7 gamma [-], 8 steel
  and 9 friction plates' cooling conductance h*A [W/K], 10 friction area [m^2];
* sensor, ``SENSOR_P = 8``: 0 dt [s], 1 lag factor [-], 2 averaging, 3 noise sigma of a
  reading, 4 dead band, 5 resolution, 6 range min, 7 range max [unit of the channel].

:func:`layout_digest` fingerprints every slot number; the kernels module checks it at
import (numba's disk cache does not see a change in this file).
"""
from __future__ import annotations

import copy
import hashlib
import math
from typing import Any

import numpy as np

from .brake import PowderBrake
from .hydraulics import ClutchHydraulics
from .motor import FRICTION_FADE_SPEED, DriveMotor
from .sensors import Sensor
from .thermal import PlateThermal

__all__ = ["VALVE_N", "MOTOR_N", "BRAKE_N", "THERMAL_N", "SENSOR_N", "LIMIT_CODES",
           "valve_params", "valve_pack", "valve_unpack", "motor_params", "motor_pack",
           "motor_unpack", "brake_params", "brake_pack", "brake_unpack", "thermal_params",
           "thermal_pack", "thermal_unpack", "sensor_params", "sensor_pack", "sensor_unpack",
           "sensor_noise", "supported", "layout_digest"]

# ------------------------------------------------------------------- valve state
V_PRESSURE, V_VALVE_PRESSURE, V_COMMAND, V_ESTOPPED, V_FLOW, V_LEAK_FLOW = range(6)
V_DT, V_EV, V_ED, V_WV_OIL, V_WV_FILL, V_WD_OIL, V_WD_FILL = range(6, 13)
VALVE_N = 13
#: valve constants: the dt cache's values (same order as V_DT..V_WD_FILL), then the step's constants
(VP_DT, VP_EV, VP_ED, VP_WV_OIL, VP_WV_FILL, VP_WD_OIL, VP_WD_FILL, VP_PROPORTIONAL, VP_LINE,
 VP_QC, VP_G, VP_K, VP_DPV, VP_AREA, VP_REST, VP_KISS, VP_C_OIL, VP_C_FILL,
 VP_PISTON_OUTPUT) = range(19)
VALVE_P = 19
#: how many dt-cache slots the kernel copies from p when dt changes
VALVE_DT_SLOTS = 7

# ------------------------------------------------------------------- motor state
(M_DT, M_ALPHA, M_INTEGRAL, M_REF, M_TORQUE, M_POWER, M_LIMIT, M_SPEED_SETPOINT,
 M_ESTOPPED) = range(9)
MOTOR_N = 9
(MP_DT, MP_ALPHA, MP_DIESEL, MP_RATED_POWER, MP_MAX_SPEED, MP_MAX_TORQUE, MP_KP, MP_KI,
 MP_GOVERNED, MP_DROOP, MP_DIESEL_MAX_TORQUE, MP_DIESEL_FRICTION, MP_IDLE,
 MP_FADE_SPEED) = range(14)
MOTOR_P = 14
#: ``DriveMotor.limit`` values; the state holds the index
LIMIT_CODES = ("none", "torque", "external", "power", "speed")
(LIMIT_NONE, LIMIT_TORQUE, LIMIT_EXTERNAL, LIMIT_POWER, LIMIT_SPEED) = range(5)

# ------------------------------------------------------------------- brake state
(B_DT, B_ALPHA, B_PLAY, B_TORQUE, B_TARGET, B_CURRENT, B_SATURATED, B_SLIP_POWER,
 B_EXCEEDED, B_MAX_SEEN, B_OVER_TIME, B_EVENTS, B_ESTOPPED) = range(13)
BRAKE_N = 13
(BP_DT, BP_ALPHA, BP_RATED_CURRENT, BP_PLAY_WIDTH, BP_TORQUE_PER_AMP, BP_OFFSET,
 BP_RATED_TORQUE, BP_RESIDUAL, BP_MAX_SLIP_POWER) = range(9)
BRAKE_P = 9

# ----------------------------------------------------------------- thermal state
T_STEEL, T_FRICTION, T_OIL, T_HEAT_IN, T_HEAT_TO_OIL, T_HEAT_FLUX, T_DT, T_M = range(8)
THERMAL_N = 13                   # T_M .. T_M + 5: the cached matrix _m
TP_DT, TP_M = 0, 1               # TP_M .. TP_M + 5: _m for p's dt
TP_GAMMA, TP_H_STEEL, TP_H_FRIC, TP_AREA = range(7, 11)
THERMAL_P = 11

# ------------------------------------------------------------------ sensor state
(S_VALUE, S_DT, S_ALPHA, S_ACC, S_ACC_T, S_SATURATED, S_SAT_COUNT, S_READ_COUNT,
 S_NEXT) = range(9)
SENSOR_N = 9
(SP_DT, SP_ALPHA, SP_AVERAGING, SP_SIGMA, SP_DEAD_BAND, SP_RESOLUTION, SP_MIN,
 SP_MAX) = range(8)
SENSOR_P = 8


def layout_digest() -> str:
    """Fingerprint of every slot constant of this module (names and numbers)."""
    names = sorted(k for k, v in globals().items()
                   if isinstance(v, int) and not isinstance(v, bool) and k[:1].isupper()
                   and "_" in k and k.split("_", 1)[0] in _PREFIXES)
    text = ";".join(f"{k}={globals()[k]}" for k in names)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


_PREFIXES = {"V", "VP", "VALVE", "M", "MP", "MOTOR", "LIMIT", "B", "BP", "BRAKE", "T", "TP",
             "THERMAL", "S", "SP", "SENSOR"}


def _check_dt(dt: float) -> float:
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    return float(dt)


def _lag(dt: float, tau: float) -> float:
    """``1 - exp(-dt/tau)`` (``tau = 0``: 1), as the motor, brake and sensors compute it."""
    return 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0


def _array(values: list[float], n: int) -> np.ndarray:
    a = np.array(values, dtype=np.float64)
    assert a.shape == (n,), (a.shape, n)
    return a


# ----------------------------------------------------------------------- valve
def valve_params(v: ClutchHydraulics, dt: float) -> np.ndarray:
    """Constants of ``v.step(dt, ...)`` (``VALVE_P`` float64), the dt cache by ``v``'s own ``_set_dt``."""
    dt = _check_dt(dt)
    c = copy.copy(v)             # the object's own code fills the dt cache, v stays as it is
    c._set_dt(dt)
    return _array([dt, c._ev, c._ed, c._wv_oil, c._wv_fill, c._wd_oil, c._wd_fill,
                   float(v._proportional), v._line, v._qc, v._g, v._k, v._dpv, v._area,
                   v.rest_pressure, v.kiss_pressure, v._c_oil, v._c_fill,
                   float(v._piston_output)], VALVE_P)


def valve_pack(v: ClutchHydraulics, s: np.ndarray) -> None:
    """Write ``v``'s mutable state into ``s`` (``VALVE_N``)."""
    s[:] = [v.pressure, v.valve_pressure, v.command, float(v.estopped), v.flow, v.leak_flow,
            v._dt, v._ev, v._ed, v._wv_oil, v._wv_fill, v._wd_oil, v._wd_fill]


def valve_unpack(v: ClutchHydraulics, s: np.ndarray) -> None:
    """Write ``s`` back into ``v``'s attributes."""
    (v.pressure, v.valve_pressure, v.command, estopped, v.flow, v.leak_flow,
     v._dt, v._ev, v._ed, v._wv_oil, v._wv_fill, v._wd_oil, v._wd_fill) = s.tolist()
    v.estopped = estopped != 0.0


# ----------------------------------------------------------------------- motor
def motor_params(m: DriveMotor, dt: float) -> np.ndarray:
    """Constants of ``m.step(dt, ...)`` (``MOTOR_P`` float64)."""
    dt = _check_dt(dt)
    p = m.params
    return _array([dt, _lag(dt, m._tau), float(m._diesel), p.rated_power, p.max_speed,
                   p.max_torque, p.speed_kp, p.speed_ki, p.governed_speed, p.governor_droop,
                   p.diesel_max_torque, p.diesel_friction_torque, p.idle_speed,
                   FRICTION_FADE_SPEED], MOTOR_P)


def motor_pack(m: DriveMotor, s: np.ndarray) -> None:
    """Write ``m``'s mutable state into ``s`` (``MOTOR_N``)."""
    s[:] = [m._dt, m._alpha, m._integral, m._ref, m.torque, m.power,
            LIMIT_CODES.index(m.limit), m.speed_setpoint, float(m.estopped)]


def motor_unpack(m: DriveMotor, s: np.ndarray) -> None:
    """Write ``s`` back into ``m``'s attributes (``limit`` as its string)."""
    (m._dt, m._alpha, m._integral, m._ref, m.torque, m.power, limit, m.speed_setpoint,
     estopped) = s.tolist()
    m.limit = LIMIT_CODES[int(limit)]
    m.estopped = estopped != 0.0


# ----------------------------------------------------------------------- brake
def brake_params(b: PowderBrake, dt: float) -> np.ndarray:
    """Constants of ``b.step(dt, ...)`` (``BRAKE_P`` float64)."""
    dt = _check_dt(dt)
    p = b.params
    return _array([dt, _lag(dt, b._tau), p.rated_current, b._play_width, p.torque_per_amp,
                   p.current_offset, p.rated_torque, b._residual, p.max_slip_power], BRAKE_P)


def brake_pack(b: PowderBrake, s: np.ndarray) -> None:
    """Write ``b``'s mutable state into ``s`` (``BRAKE_N``)."""
    s[:] = [b._dt, b._alpha, b._play, b.torque, b.target_torque, b.current, float(b.saturated),
            b.slip_power, float(b.slip_power_exceeded), b.max_slip_power_seen,
            b.overpower_time, b.overpower_events, float(b.estopped)]


def brake_unpack(b: PowderBrake, s: np.ndarray) -> None:
    """Write ``s`` back into ``b``'s attributes."""
    (b._dt, b._alpha, b._play, b.torque, b.target_torque, b.current, saturated,
     b.slip_power, exceeded, b.max_slip_power_seen, b.overpower_time, events,
     estopped) = s.tolist()
    b.saturated = saturated != 0.0
    b.slip_power_exceeded = exceeded != 0.0
    b.overpower_events = int(events)
    b.estopped = estopped != 0.0


# --------------------------------------------------------------------- thermal
def thermal_params(t: PlateThermal, dt: float) -> np.ndarray:
    """Constants of ``t.step(dt, ...)`` (``THERMAL_P`` float64), ``_m`` by ``t``'s own ``_set_dt``."""
    dt = _check_dt(dt)
    c = copy.copy(t)
    c._set_dt(dt)
    return _array([dt, *c._m, t.gamma, t._h_steel, t._h_fric, t.friction_area], THERMAL_P)


def thermal_pack(t: PlateThermal, s: np.ndarray) -> None:
    """Write ``t``'s mutable state into ``s`` (``THERMAL_N``)."""
    s[:] = [t.steel_temperature, t.friction_temperature, t.oil_temperature, t.heat_in,
            t.heat_to_oil, t.heat_flux, t._dt, *t._m]


def thermal_unpack(t: PlateThermal, s: np.ndarray) -> None:
    """Write ``s`` back into ``t``'s attributes."""
    v = s.tolist()
    (t.steel_temperature, t.friction_temperature, t.oil_temperature, t.heat_in,
     t.heat_to_oil, t.heat_flux, t._dt) = v[:T_M]
    t._m = tuple(v[T_M:T_M + 6])


# ---------------------------------------------------------------------- sensor
def sensor_params(x: Sensor, dt: float) -> np.ndarray:
    """Constants of ``x.update(dt, ...)`` and ``x.read()`` (``SENSOR_P`` float64)."""
    dt = _check_dt(dt)
    return _array([dt, _lag(dt, x.time_constant), float(x.averaging), x.noise_sigma,
                   x.dead_band, x.resolution, x.range_min, x.range_max], SENSOR_P)


def sensor_pack(x: Sensor, s: np.ndarray) -> None:
    """Write ``x``'s mutable state into ``s`` (``SENSOR_N``; ``x.value`` must not be None)."""
    if x.value is None:
        raise ValueError(f"sensor {x.name}: no value yet (update it once in Python first)")
    s[:] = [x.value, x._dt, x._alpha, x._acc, x._acc_t, float(x.saturated), x.saturation_count,
            x.reading_count, x._next]


def sensor_unpack(x: Sensor, s: np.ndarray) -> None:
    """Write ``s`` back into ``x``'s attributes (the noise buffer is untouched)."""
    (x.value, x._dt, x._alpha, x._acc, x._acc_t, saturated, sat, reads, nxt) = s.tolist()
    x.saturated = saturated != 0.0
    x.saturation_count = int(sat)
    x.reading_count = int(reads)
    x._next = int(nxt)


#: noise buffers as arrays, by ``id`` of the sensor's list (the list kept alive beside it)
_NOISE: dict[int, tuple[list[float], np.ndarray]] = {}
_NOISE_MAX = 256


def _register_block(noise: list[float], block: np.ndarray) -> None:
    """:attr:`Sensor.block_hook`: keep the array a refill drew (no copy from the list later)."""
    if len(_NOISE) >= _NOISE_MAX:
        del _NOISE[next(iter(_NOISE))]
    _NOISE[id(noise)] = (noise, block)


Sensor.block_hook = _register_block


def sensor_noise(x: Sensor) -> np.ndarray:
    """``x``'s current noise block as float64 (cached per list object; refills make a new list).

    An empty buffer (no reading yet) gives an empty array: ``sensor_can_read`` is then
    False and the Python ``read`` draws the first block.
    """
    noise = x._noise
    hit = _NOISE.get(id(noise))
    if hit is not None and hit[0] is noise:
        return hit[1]
    a = np.array(noise, dtype=np.float64)
    if len(_NOISE) >= _NOISE_MAX:
        del _NOISE[next(iter(_NOISE))]
    _NOISE[id(noise)] = (noise, a)
    return a


# ------------------------------------------------------------------- supported
_CLASSES = (ClutchHydraulics, DriveMotor, PowderBrake, PlateThermal, Sensor)


def supported(obj: Any) -> str | None:
    """None when the kernels step ``obj`` exactly as its Python class does; else why not.

    E-stopped valves, motors and brakes are handled (their latches are state); the
    kernels do not take subclasses (they may override ``step``), a sensor without a
    value (``initial=None`` before its first update) or a motor ``limit`` outside
    :data:`LIMIT_CODES`.
    """
    if type(obj) not in _CLASSES:
        return f"{type(obj).__name__} has no compiled kernel"
    if type(obj) is Sensor and obj.value is None:
        return f"sensor {obj.name} has no value yet"
    if type(obj) is DriveMotor and obj.limit not in LIMIT_CODES:
        return f"motor limit {obj.limit!r} has no code"
    return None
