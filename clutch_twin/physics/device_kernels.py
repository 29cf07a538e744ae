"""numba kernels of the bench devices' steps, bit-identical to the Python classes (issue 14 item 4).

Each kernel is one Python step written again on the packed state ``s`` and the
constants ``p`` of :mod:`.device_state` (which documents every slot), with every
side effect of the step on the object's state:

* :func:`valve_step` -- :meth:`ClutchHydraulics.step <.hydraulics.ClutchHydraulics.step>`
* :func:`motor_step` -- :meth:`DriveMotor.step <.motor.DriveMotor.step>` (electric and diesel)
* :func:`brake_step` -- :meth:`PowderBrake.step <.brake.PowderBrake.step>`
* :func:`thermal_step` -- :meth:`PlateThermal.step <.thermal.PlateThermal.step>`
  (NaN and ``s`` untouched where Python raises)
* :func:`sensor_update` / :func:`sensor_read` -- :meth:`Sensor.update
  <.sensors.Sensor.update>` / :meth:`Sensor.read <.sensors.Sensor.read>` (the caller
  checks :func:`sensor_can_read` first)
* :func:`overpower_update` -- one period of :class:`~clutch_twin.bench.safety.OverpowerMonitor`

The arithmetic is the Python's, operation for operation and in the same order
(IEEE float64, no fast-math; ``math.exp``/``math.log`` are the same libm calls,
``min``/``max`` written as the comparisons CPython makes, so NaN picks the same
operand), hence results equal to the last bit (test/test_device_kernels.py).
Compiled on first call (or :func:`compile_all`) and cached on disk (``cache=True``).
Only imported when the compiled kernels are switched on (:mod:`.jit`).
"""
from __future__ import annotations

import math

import numba
import numpy as np

from . import device_state as _ds
from .device_state import (
    B_ALPHA, B_CURRENT, B_DT, B_EVENTS, B_ESTOPPED, B_EXCEEDED, B_MAX_SEEN, B_OVER_TIME, B_PLAY,
    B_SATURATED, B_SLIP_POWER, B_TARGET, B_TORQUE, BP_ALPHA, BP_DT, BP_MAX_SLIP_POWER, BP_OFFSET,
    BP_PLAY_WIDTH, BP_RATED_CURRENT, BP_RATED_TORQUE, BP_RESIDUAL, BP_TORQUE_PER_AMP,
    LIMIT_EXTERNAL, LIMIT_NONE, LIMIT_POWER, LIMIT_SPEED, LIMIT_TORQUE,
    M_ALPHA, M_DT, M_ESTOPPED, M_INTEGRAL, M_LIMIT, M_POWER, M_REF, M_SPEED_SETPOINT, M_TORQUE,
    MP_ALPHA, MP_DIESEL, MP_DIESEL_FRICTION, MP_DIESEL_MAX_TORQUE, MP_DROOP, MP_DT, MP_FADE_SPEED,
    MP_GOVERNED, MP_IDLE, MP_KI, MP_KP, MP_MAX_SPEED, MP_MAX_TORQUE, MP_RATED_POWER,
    S_ACC, S_ACC_T, S_ALPHA, S_DT, S_NEXT, S_READ_COUNT, S_SAT_COUNT, S_SATURATED, S_VALUE,
    SP_ALPHA, SP_AVERAGING, SP_DEAD_BAND, SP_DT, SP_MAX, SP_MIN, SP_RESOLUTION, SP_SIGMA,
    T_DT, T_FRICTION, T_HEAT_FLUX, T_HEAT_IN, T_HEAT_TO_OIL, T_M, T_OIL, T_STEEL,
    TP_AREA, TP_DT, TP_GAMMA, TP_H_FRIC, TP_H_STEEL, TP_M,
    V_COMMAND, V_DT, V_ED, V_ESTOPPED, V_EV, V_FLOW, V_LEAK_FLOW, V_PRESSURE, V_VALVE_PRESSURE,
    V_WD_FILL, V_WD_OIL, V_WV_FILL, V_WV_OIL, VALVE_DT_SLOTS,
    VP_AREA, VP_C_FILL, VP_C_OIL, VP_DPV, VP_DT, VP_G, VP_K, VP_KISS, VP_LINE, VP_PROPORTIONAL,
    VP_PISTON_OUTPUT, VP_QC, VP_REST,
)

__all__ = ["valve_step", "valve_advance", "valve_normal_force", "motor_step", "brake_step",
           "thermal_step", "thermal_power_ok", "sensor_update", "sensor_read", "sensor_can_read",
           "overpower_update", "compile_all", "SIGNATURES"]

#: :func:`.device_state.layout_digest` these kernels were written for.  numba's disk cache
#: only watches this file: when the slot numbers change, update it here (it recompiles).
LAYOUT_DIGEST = "5038c61ac34da483"
if _ds.layout_digest() != LAYOUT_DIGEST:
    raise ImportError(f"device_state layout {_ds.layout_digest()} != {LAYOUT_DIGEST} of "
                      f"device_kernels.py: update LAYOUT_DIGEST there (recompiles the kernels)")

_INF = math.inf
_jit = numba.njit(cache=True, nogil=True)


# ----------------------------------------------------------------------- valve
@_jit
def valve_advance(p, pv, h, P):
    """:meth:`ClutchHydraulics._advance`: exact solution over ``h`` [s] from ``p`` [Pa] with ``pv`` held."""
    qc = P[VP_QC]
    g = P[VP_G]
    k = P[VP_K]
    p_rest = P[VP_REST]
    p_kiss = P[VP_KISS]
    p_sw = pv - P[VP_DPV]
    for _ in range(8):
        if p < p_sw:
            a = qc
            b = k
        else:
            a = g * pv
            b = g + k
        f = a - b * p
        if f > 0.0:
            c = P[VP_C_FILL] if p_rest <= p < p_kiss else P[VP_C_OIL]
            nb = _INF
            if p < p_rest < nb:
                nb = p_rest
            if p < p_kiss < nb:
                nb = p_kiss
            if p < p_sw < nb:
                nb = p_sw
        elif f < 0.0:
            if p == p_sw:
                a = qc
                b = k
            c = P[VP_C_FILL] if p_rest < p <= p_kiss else P[VP_C_OIL]
            nb = -_INF
            if nb < p_rest < p:
                nb = p_rest
            if nb < p_kiss < p:
                nb = p_kiss
            if nb < p_sw < p:
                nb = p_sw
        else:
            return p
        if b > 0.0:
            p_inf = a / b
            if (f > 0.0 and nb < p_inf) or (f < 0.0 and nb > p_inf):
                tc = c / b * math.log((p - p_inf) / (nb - p_inf))
            else:
                tc = _INF
            if tc >= h:
                return p_inf + (p - p_inf) * math.exp(-b * h / c)
        else:
            tc = (nb - p) * c / a
            if tc >= h:
                return p + a * h / c
        p = nb
        h -= tc
    return p


@_jit
def valve_step(s, p, command):
    """:meth:`ClutchHydraulics.step` with ``p``'s dt: updates ``s``, returns the clamp force [N]."""
    if s[V_DT] != p[VP_DT]:
        for j in range(VALVE_DT_SLOTS):
            s[V_DT + j] = p[VP_DT + j]
    c = command if command > 0.0 else 0.0        # max(0.0, command): NaN -> 0
    c = c if c < 1.0 else 1.0                    # min(1.0, c)
    s[V_COMMAND] = c
    if s[V_ESTOPPED] != 0.0:
        target = 0.0
    elif p[VP_PROPORTIONAL] != 0.0:
        target = c * p[VP_LINE]
    else:
        target = p[VP_LINE] if c >= 0.5 else 0.0
    pv = s[V_VALVE_PRESSURE]
    if pv == target:
        pv_mean = pv
    else:
        pr = s[V_PRESSURE]
        fill = p[VP_REST] <= pr < p[VP_KISS]
        if pv < target:
            w = s[V_WV_FILL] if fill else s[V_WV_OIL]
            s[V_VALVE_PRESSURE] = target + (pv - target) * s[V_EV]
        else:
            w = s[V_WD_FILL] if fill else s[V_WD_OIL]
            s[V_VALVE_PRESSURE] = target + (pv - target) * s[V_ED]
        pv_mean = target + (pv - target) * w
    pr = valve_advance(s[V_PRESSURE], pv_mean, p[VP_DT], p)
    s[V_PRESSURE] = pr
    q = p[VP_G] * (pv_mean - pr)
    s[V_FLOW] = q if q < p[VP_QC] else p[VP_QC]
    s[V_LEAK_FLOW] = p[VP_K] * pr
    f = (pr - p[VP_KISS]) * p[VP_AREA]
    return f if f > 0.0 else 0.0


@_jit
def valve_normal_force(s, p):
    """:attr:`ClutchHydraulics.normal_force` [N] (clamp force, or ``p*A`` with ``force_output: piston``)."""
    if p[VP_PISTON_OUTPUT] != 0.0:
        return s[V_PRESSURE] * p[VP_AREA]
    f = (s[V_PRESSURE] - p[VP_KISS]) * p[VP_AREA]
    return f if f > 0.0 else 0.0


# ----------------------------------------------------------------------- motor
@_jit
def motor_step(s, p, speed, speed_command, has_command, torque_limit, has_limit):
    """:meth:`DriveMotor.step` (``speed_command``/``torque_limit`` count as None unless
    ``has_command``/``has_limit``): updates ``s``, returns the torque [N·m]."""
    if s[M_DT] != p[MP_DT]:
        s[M_DT] = p[MP_DT]
        s[M_ALPHA] = p[MP_ALPHA]
    if p[MP_DIESEL] != 0.0:
        torque = _diesel(s, p, speed, speed_command, has_command, torque_limit, has_limit)
    else:
        torque = _electric(s, p, speed, speed_command, has_command, torque_limit, has_limit)
    s[M_TORQUE] = torque
    s[M_POWER] = torque * speed
    return torque


@_jit
def _electric(s, p, speed, command, has_command, torque_limit, has_limit):
    if s[M_ESTOPPED] != 0.0:
        return 0.0
    cmd = command if has_command else 0.0
    speed_clipped = False
    max_speed = p[MP_MAX_SPEED]
    if cmd > max_speed:
        cmd = max_speed
        speed_clipped = True
    elif cmd < -max_speed:
        cmd = -max_speed
        speed_clipped = True
    s[M_SPEED_SETPOINT] = cmd
    lim = p[MP_MAX_TORQUE]
    which = LIMIT_TORQUE
    if has_limit and abs(torque_limit) < lim:
        lim = abs(torque_limit)
        which = LIMIT_EXTERNAL
    w = abs(speed)
    if w * lim > p[MP_RATED_POWER]:
        lim = p[MP_RATED_POWER] / w
        which = LIMIT_POWER
    err = cmd - speed
    integral = s[M_INTEGRAL] + p[MP_KI] * err * p[MP_DT]
    if integral > lim:
        integral = lim
    elif integral < -lim:
        integral = -lim
    ref = p[MP_KP] * err + integral
    if ref > lim:
        ref = lim
        if err < 0.0:
            s[M_INTEGRAL] = integral
        elif s[M_INTEGRAL] > lim:
            s[M_INTEGRAL] = lim
    elif ref < -lim:
        ref = -lim
        if err > 0.0:
            s[M_INTEGRAL] = integral
        elif s[M_INTEGRAL] < -lim:
            s[M_INTEGRAL] = -lim
    else:
        s[M_INTEGRAL] = integral
        which = LIMIT_SPEED if speed_clipped else LIMIT_NONE
    s[M_LIMIT] = which
    s[M_REF] = ref
    torque = s[M_TORQUE]
    t = torque + (ref - torque) * s[M_ALPHA]
    if t > lim:
        return lim
    return -lim if t < -lim else t


@_jit
def _diesel(s, p, speed, command, has_command, torque_limit, has_limit):
    fade = speed / p[MP_FADE_SPEED]
    fade = 1.0 if fade > 1.0 else (0.0 if fade < 0.0 else fade)
    low = -p[MP_DIESEL_FRICTION] * fade
    if s[M_ESTOPPED] != 0.0:
        s[M_LIMIT] = LIMIT_NONE
        return low
    governed = p[MP_GOVERNED]
    cmd = command if has_command else governed
    speed_clipped = False
    if cmd > governed:
        cmd = governed
        speed_clipped = True
    elif cmd < p[MP_IDLE]:
        cmd = p[MP_IDLE]
        speed_clipped = True
    s[M_SPEED_SETPOINT] = cmd
    high = p[MP_DIESEL_MAX_TORQUE]
    which = LIMIT_TORQUE
    if has_limit and abs(torque_limit) < high:
        high = abs(torque_limit)
        which = LIMIT_EXTERNAL
    if cmd > 0.0:
        ref = p[MP_DIESEL_MAX_TORQUE] * (cmd - speed) / (p[MP_DROOP] * cmd)
    else:
        ref = low
    if ref >= high:
        ref = high
    else:
        which = LIMIT_SPEED if speed_clipped else LIMIT_NONE
        if ref < low:
            ref = low
    s[M_LIMIT] = which
    s[M_REF] = ref
    torque = s[M_TORQUE]
    t = torque + (ref - torque) * s[M_ALPHA]
    if t > high:
        return high
    return low if t < low else t


# ----------------------------------------------------------------------- brake
@_jit
def brake_step(s, p, current, speed):
    """:meth:`PowderBrake.step`: updates ``s``, returns the torque magnitude [N·m]."""
    if s[B_DT] != p[BP_DT]:
        s[B_DT] = p[BP_DT]
        s[B_ALPHA] = p[BP_ALPHA]
    rated = p[BP_RATED_CURRENT]
    i = 0.0 if s[B_ESTOPPED] != 0.0 else abs(current)
    if not i <= rated:
        i = rated if i > rated else 0.0
    s[B_CURRENT] = i
    width = p[BP_PLAY_WIDTH]
    play = s[B_PLAY]
    if play < i - width:
        play = i - width
    elif play > i + width:
        play = i + width
    s[B_PLAY] = play
    target = p[BP_TORQUE_PER_AMP] * (play - p[BP_OFFSET])
    saturated = target >= p[BP_RATED_TORQUE]
    s[B_SATURATED] = 1.0 if saturated else 0.0
    if target < p[BP_RESIDUAL]:
        target = p[BP_RESIDUAL]
    elif saturated:
        target = p[BP_RATED_TORQUE]
    s[B_TARGET] = target
    torque = s[B_TORQUE]
    tb = torque + (target - torque) * s[B_ALPHA]
    s[B_TORQUE] = tb
    power = tb * abs(speed)
    s[B_SLIP_POWER] = power
    if power > s[B_MAX_SEEN]:
        s[B_MAX_SEEN] = power
    if power > p[BP_MAX_SLIP_POWER]:
        if s[B_EXCEEDED] == 0.0:
            s[B_EVENTS] += 1.0
        s[B_EXCEEDED] = 1.0
        s[B_OVER_TIME] += p[BP_DT]
    else:
        s[B_EXCEEDED] = 0.0
    return tb


@_jit
def overpower_update(time, exceeded, period, trip):
    """One period of ``OverpowerMonitor.update``: ``(new_time, tripped)`` for the
    brake's ``slip_power_exceeded`` and ``overpower_trip_time`` ``trip`` [s]."""
    time = time + period if exceeded else 0.0
    return time, time > trip


# --------------------------------------------------------------------- thermal
@_jit
def thermal_power_ok(friction_power):
    """False where :meth:`PlateThermal.step` raises (below -1e-6 W, NaN or infinite)."""
    return 0.0 <= friction_power < _INF or -1e-6 <= friction_power < 0.0


@_jit
def thermal_step(s, p, friction_power):
    """:meth:`PlateThermal.step`: updates ``s``, returns the steel temperature [degC];
    NaN and ``s`` untouched where Python raises (hand that period to Python)."""
    if not 0.0 <= friction_power < _INF:
        if -1e-6 <= friction_power < 0.0:
            friction_power = 0.0
        else:
            return math.nan
    if s[T_DT] != p[TP_DT]:
        for j in range(6):
            s[T_M + j] = p[TP_M + j]
        s[T_DT] = p[TP_DT]
    cg_dt = s[T_M]
    cm_dt = s[T_M + 1]
    a11 = s[T_M + 2]
    a22 = s[T_M + 3]
    gc = s[T_M + 4]
    det = s[T_M + 5]
    dt = p[TP_DT]
    gamma = p[TP_GAMMA]
    t_oil = s[T_OIL]
    th_g = s[T_STEEL] - t_oil
    th_m = s[T_FRICTION] - t_oil
    b1 = cg_dt * th_g + gamma * friction_power
    b2 = cm_dt * th_m + (1.0 - gamma) * friction_power
    th_g = (a22 * b1 + gc * b2) / det
    th_m = (a11 * b2 + gc * b1) / det
    s[T_STEEL] = t_oil + th_g
    s[T_FRICTION] = t_oil + th_m
    s[T_HEAT_IN] += friction_power * dt
    s[T_HEAT_TO_OIL] += dt * (p[TP_H_STEEL] * th_g + p[TP_H_FRIC] * th_m)
    s[T_HEAT_FLUX] = friction_power / p[TP_AREA]
    return s[T_STEEL]


# ---------------------------------------------------------------------- sensor
@_jit
def sensor_update(s, p, true_value):
    """:meth:`Sensor.update` with ``p``'s dt (``value`` not None): updates ``s``."""
    if s[S_DT] != p[SP_DT]:
        s[S_DT] = p[SP_DT]
        s[S_ALPHA] = p[SP_ALPHA]
    y = s[S_VALUE]
    y += (true_value - y) * s[S_ALPHA]
    s[S_VALUE] = y
    if p[SP_AVERAGING] != 0.0:
        s[S_ACC] += y * p[SP_DT]
        s[S_ACC_T] += p[SP_DT]


@_jit
def sensor_can_read(s, noise):
    """True when :func:`sensor_read` has a noise sample left (else ``Sensor.read`` refills)."""
    return s[S_NEXT] < len(noise)


@_jit
def sensor_read(s, p, noise):
    """:meth:`Sensor.read` with noise block ``noise`` (:func:`sensor_can_read` must hold).

    Updates ``s``; returns the reading.  Where Python raises (a quantized channel whose
    reading is NaN or infinite) it returns NaN with ``s`` untouched: a NaN reading that
    advanced ``s[S_READ_COUNT]`` is a genuine one, else hand the read to Python."""
    averaging = p[SP_AVERAGING] != 0.0 and s[S_ACC_T] > 0.0
    if averaging:
        y = s[S_ACC] / s[S_ACC_T]
    else:
        y = s[S_VALUE]
    i = int(s[S_NEXT])
    x = y + p[SP_SIGMA] * noise[i]
    db = p[SP_DEAD_BAND]
    if db != 0.0 and -db < y < db:
        x = 0.0
    res = p[SP_RESOLUTION]
    if res > 0.0:
        if not (-_INF < x < _INF):
            return math.nan          # math.floor raises in Python
        x = np.floor(x / res + 0.5) * res
    if averaging:
        s[S_ACC] = 0.0
        s[S_ACC_T] = 0.0
    s[S_NEXT] = i + 1
    s[S_READ_COUNT] += 1.0
    lo = p[SP_MIN]
    hi = p[SP_MAX]
    if lo <= y <= hi:
        s[S_SATURATED] = 0.0
    else:
        s[S_SATURATED] = 1.0
        s[S_SAT_COUNT] += 1.0
    if x > hi:
        return hi
    return lo if x < lo else x


# -------------------------------------------------------------------- compile
_A = "float64[::1]"
#: the signatures :func:`compile_all` compiles (C-contiguous float64 arrays)
SIGNATURES = {
    "valve_step": f"float64({_A}, {_A}, float64)",
    "valve_normal_force": f"float64({_A}, {_A})",
    "motor_step": f"float64({_A}, {_A}, float64, float64, boolean, float64, boolean)",
    "brake_step": f"float64({_A}, {_A}, float64, float64)",
    "thermal_step": f"float64({_A}, {_A}, float64)",
    "thermal_power_ok": "boolean(float64)",
    "sensor_update": f"void({_A}, {_A}, float64)",
    "sensor_can_read": f"boolean({_A}, {_A})",
    "sensor_read": f"float64({_A}, {_A}, {_A})",
    "overpower_update": "Tuple((float64, boolean))(float64, boolean, float64, float64)",
}


def compile_all() -> None:
    """Compile (or load from numba's disk cache) every kernel for :data:`SIGNATURES` now."""
    g = globals()
    for name, sig in SIGNATURES.items():
        g[name].compile(sig)
