"""Compile time and cost per call of the device kernels (clutch_twin/physics/device_kernels.py).

1. Compile time: a fresh process imports ``device_kernels`` and compiles every
   kernel (:func:`~clutch_twin.physics.device_kernels.compile_all`), first with an
   empty numba cache directory (cold: numba compiles and writes the cache), then
   again in another fresh process with that directory (warm: loaded from disk).
   numba's own import is timed apart.
2. Cost per call: 10^5 calls of each kernel inside one ``@njit`` loop (how the
   compiled per-chunk period loop calls them), best of 5, in ns per call, next to the
   same step of the Python object called from Python and the kernel called from
   Python (numba's dispatch); and what packing and unpacking one device costs (the
   price of handing a period to Python and back).

Wall time and CPU time (``time.process_time``) are both printed: the machine may be
shared.  Run: .venv/bin/python benchmarks/device_kernels_speed.py
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from clutch_twin.bench.config_model import load_bench_config  # noqa: E402
from clutch_twin.bench.devices import BenchDevices  # noqa: E402
from clutch_twin.physics import device_kernels as K  # noqa: E402
from clutch_twin.physics import device_state as D  # noqa: E402

N = 100_000

_COMPILE = """
import time
t0, c0 = time.perf_counter(), time.process_time()
import numba
t1, c1 = time.perf_counter(), time.process_time()
from clutch_twin.physics import device_kernels as k
k.compile_all()
t2, c2 = time.perf_counter(), time.process_time()
print(t1 - t0, c1 - c0, t2 - t1, c2 - c1)
"""


def compile_times() -> None:
    print("compile time of device_kernels (fresh process each; wall / CPU s)")
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": cache}
        for label in ("cold cache", "warm cache"):
            out = subprocess.run([sys.executable, "-c", _COMPILE], env=env, check=True,
                                 capture_output=True, text=True).stdout.split()
            nw, nc, kw, kc = map(float, out)
            print(f"  {label}: import numba {nw:.2f} / {nc:.2f} s, import + compile_all "
                  f"{kw:.2f} / {kc:.2f} s")


@numba.njit
def loop_valve(s, p, cmd):
    f = 0.0
    for i in range(cmd.shape[0]):
        f += K.valve_step(s, p, cmd[i])
    return f


@numba.njit
def loop_motor(s, p, speed):
    t = 0.0
    for i in range(speed.shape[0]):
        t += K.motor_step(s, p, speed[i], 0.0, False, 0.0, False)
    return t


@numba.njit
def loop_brake(s, p, current):
    t = 0.0
    for i in range(current.shape[0]):
        t += K.brake_step(s, p, current[i], 100.0)
    return t


@numba.njit
def loop_thermal(s, p, power):
    t = 0.0
    for i in range(power.shape[0]):
        t += K.thermal_step(s, p, power[i])
    return t


@numba.njit
def loop_sensor(s, p, truth, noise):
    r = 0.0
    for i in range(truth.shape[0]):
        K.sensor_update(s, p, truth[i])
        if not K.sensor_can_read(s, noise):
            s[D.S_NEXT] = 0.0
        r += K.sensor_read(s, p, noise)
    return r


def per_call() -> None:
    import copy

    cfg = load_bench_config(ROOT / "config" / "hmcvt.yaml")
    dev = BenchDevices(cfg)
    dt = cfg.common.device_period
    valve, motor, brake = dev.valves["k1"], dev.motor, dev.brake
    thermal, sensor = dev.plant.thermal["k1"], dev.pressure_sensors["k1"]
    sensor.read()
    square = np.where((np.arange(N) // 400) % 2 == 0, 1.0, 0.0)
    speed = 200.0 + 20.0 * np.sin(np.arange(N) * 1e-3)
    current = 1.5 + 1.2 * np.sin(np.arange(N) * 2e-3)
    power = 2e4 * square
    truth = 2e6 * square
    # the Python steps take Python floats, as the bench gives them
    sq, sp, cu, pw, tr = (a.tolist() for a in (square, speed, current, power, truth))

    cases = [
        ("valve_step", valve, D.VALVE_N, D.valve_pack, D.valve_params, loop_valve, (square,),
         lambda o, i: o.step(dt, sq[i]), lambda s, p, i: K.valve_step(s, p, sq[i])),
        ("motor_step (diesel)", motor, D.MOTOR_N, D.motor_pack, D.motor_params, loop_motor,
         (speed,), lambda o, i: o.step(dt, sp[i], None, None),
         lambda s, p, i: K.motor_step(s, p, sp[i], 0.0, False, 0.0, False)),
        ("brake_step", brake, D.BRAKE_N, D.brake_pack, D.brake_params, loop_brake, (current,),
         lambda o, i: o.step(dt, cu[i], 100.0),
         lambda s, p, i: K.brake_step(s, p, cu[i], 100.0)),
        ("thermal_step", thermal, D.THERMAL_N, D.thermal_pack, D.thermal_params, loop_thermal,
         (power,), lambda o, i: o.step(dt, pw[i]),
         lambda s, p, i: K.thermal_step(s, p, pw[i])),
        ("sensor_update + sensor_read", sensor, D.SENSOR_N, D.sensor_pack, D.sensor_params,
         loop_sensor, (truth, D.sensor_noise(sensor)),
         lambda o, i: (o.update(dt, tr[i]), o.read()),
         None),
    ]
    py_n = 20_000
    print(f"cost per call (hmcvt devices, {N} calls in one njit loop; best of 5; "
          f"wall / CPU ns per call)")
    for name, obj, n, pack, params, loop, args, py_step, k_step in cases:
        s = np.zeros(n)
        pack(copy.deepcopy(obj), s)
        p = params(obj, dt)
        s0 = s.copy()
        t_compile = time.perf_counter()
        loop(s, p, *args)                       # compile the loop (kernels from the cache)
        t_compile = time.perf_counter() - t_compile
        best_w = best_c = float("inf")
        for _ in range(5):
            s[:] = s0
            w0, c0 = time.perf_counter(), time.process_time()
            loop(s, p, *args)
            best_w = min(best_w, time.perf_counter() - w0)
            best_c = min(best_c, time.process_time() - c0)
        py = copy.deepcopy(obj)
        w0, c0 = time.perf_counter(), time.process_time()
        for i in range(py_n):
            py_step(py, i)
        py_w, py_c = (time.perf_counter() - w0) / py_n, (time.process_time() - c0) / py_n
        line = (f"  {name:28s} njit loop {best_w / N * 1e9:6.1f} / {best_c / N * 1e9:6.1f} ns"
                f"   Python object {py_w * 1e9:7.0f} / {py_c * 1e9:7.0f} ns"
                f"   ratio {py_c / (best_c / N):5.0f}x (CPU)")
        if k_step is not None:
            s[:] = s0
            k_step(s, p, 0)
            w0, c0 = time.perf_counter(), time.process_time()
            for i in range(py_n):
                k_step(s, p, i)
            line += (f"   kernel from Python {(time.perf_counter() - w0) / py_n * 1e9:5.0f} / "
                     f"{(time.process_time() - c0) / py_n * 1e9:5.0f} ns")
        print(line + f"   (loop compile {t_compile:.1f} s)")
    print(f"pack + unpack of one device (Python, {py_n} times; wall / CPU ns)")
    for name, obj, n, pack, params, *_ in cases:
        unpack = getattr(D, pack.__name__.replace("_pack", "_unpack"))
        o, s = copy.deepcopy(obj), np.zeros(n)
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(py_n):
            pack(o, s)
            unpack(o, s)
        print(f"  {name.split()[0]:28s} {(time.perf_counter() - w0) / py_n * 1e9:6.0f} / "
              f"{(time.process_time() - c0) / py_n * 1e9:6.0f} ns")


def main() -> int:
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} "
          f"{os.getloadavg()[2]:.2f} (1/5/15 min), {os.cpu_count()} CPUs")
    compile_times()
    per_call()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
