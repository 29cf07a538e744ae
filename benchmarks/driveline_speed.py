"""Driveline solver speed: steps per second, against scipy's solve_ivp at equal accuracy.

Cases: a two-inertia wet-clutch engagement (Stribeck friction, drive and load
torque, lock-up) and the MSL CoupledClutches network.  The solve_ivp baseline
integrates the same engagement as a sliding ODE with a terminal lock-up event
followed by the locked ODE; its tolerance is tightened until its error against a
tight reference (rtol 1e-11) is no larger than ours.  Prints figures and ratios.

Run: .venv/bin/python benchmarks/driveline_speed.py
"""
from __future__ import annotations

import math
import platform
import sys
import time
from pathlib import Path

from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))

from clutch_twin.physics.driveline import Driveline  # noqa: E402
from clutch_twin.physics.friction import StribeckFriction  # noqa: E402
from networks.msl_networks import coupled_clutches  # noqa: E402

J1, J2, W1, W2 = 0.5, 1.5, 230.0, 125.0
T_IN, T_LOAD, FN, CGEO = 300.0, 300.0, 13800.0, 12 * 0.0583
LAW = StribeckFriction(0.14, 0.04, 10.0, 1.0)
T_END = 3.0


def engagement() -> Driveline:
    return Driveline({
        "inertias": {"in": {"J": J1, "w0": W1}, "out": {"J": J2, "w0": W2}},
        "torques": {"drive": {"at": "in", "torque": T_IN}, "load": {"at": "out", "torque": -T_LOAD}},
        "clutches": {"k1": {"a": "in", "b": "out", "cgeo": CGEO, "fn_max": FN, "friction": LAW, "fn": 1.0}},
    })


def ivp_engagement(rtol: float, hold: float | None = None) -> tuple[float, float, float]:
    """(lock-up time, w_in at T_END, w_out at T_END) with solve_ivp and a lock-up event.

    ``hold``: restart the integration every ``hold`` seconds, as a co-simulation
    whose device models update their inputs at that period must.
    """
    def sliding(t, y):
        slip = y[0] - y[1]
        tf = CGEO * FN * LAW.mu(slip) * math.copysign(1.0, slip)
        return [(T_IN - tf) / J1, (tf - T_LOAD) / J2]

    def lock(t, y):
        return y[0] - y[1]
    lock.terminal, lock.direction = True, -1
    t0, y0 = 0.0, [W1, W2]
    while True:
        t1 = T_END if hold is None else min(T_END, t0 + hold)
        s1 = solve_ivp(sliding, (t0, t1), y0, method="RK45", rtol=rtol, atol=rtol * 1e-2, events=lock)
        if s1.t_events[0].size:
            break
        t0, y0 = t1, s1.y[:, -1]
    t_lock = float(s1.t_events[0][0])
    w_lock = float(s1.y_events[0][0][0])
    # locked: (J1 + J2) dw/dt = T_IN - T_LOAD (T_req stays within capacity here)
    s2 = solve_ivp(lambda t, y: [(T_IN - T_LOAD) / (J1 + J2)], (t_lock, T_END), [w_lock],
                   method="RK45", rtol=rtol, atol=rtol * 1e-2)
    return t_lock, float(s2.y[0][-1]), float(s2.y[0][-1])


def timed(fn, repeat: int = 5) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    print(f"machine: {platform.node()} {platform.machine()} python {platform.python_version()}")
    ref_lock, ref_w, _ = ivp_engagement(1e-11)
    d = engagement()
    n = int(round(T_END / d.dt))
    wall = timed(lambda: engagement().advance_to(T_END))
    d.advance_to(T_END)
    lock_ours = next(t for t, name, old, new in d.events if new == 0)
    err_ours = max(abs(lock_ours - ref_lock) * 1000.0, abs(d.node("in")[1] - ref_w))
    print(f"two-inertia engagement (slides to lock-up, then locked): {n} steps of {d.dt * 1e3:g} ms in {wall * 1e3:.1f} ms "
          f"= {n / wall:,.0f} steps/s (goal >= 200,000); lock-up {lock_ours:.5f} s (ref {ref_lock:.5f} s), "
          f"final speed error {abs(d.node('in')[1] - ref_w):.2e} rad/s")
    rtol = 1e-3
    while True:
        lock_i, w_i, _ = ivp_engagement(rtol)
        err_i = max(abs(lock_i - ref_lock) * 1000.0, abs(w_i - ref_w))
        if err_i <= err_ours or rtol < 1e-12:
            break
        rtol /= 10.0
    wall_ivp = timed(lambda: ivp_engagement(rtol))
    print(f"solve_ivp RK45 + lock-up event at rtol {rtol:g} (error {err_i:.2e} <= ours {err_ours:.2e}): "
          f"{wall_ivp * 1e3:.1f} ms; ratio solve_ivp/ours wall time = {wall_ivp / wall:.2f} "
          "(adaptive steps through a smooth, input-free engagement)")
    wall_hold = timed(lambda: ivp_engagement(rtol, hold=1e-3), repeat=2)
    print(f"solve_ivp restarted every 1 ms (inputs updated at the bench's 1 kHz device rate): "
          f"{wall_hold * 1e3:.1f} ms; ratio solve_ivp/ours wall time = {wall_hold / wall:.2f}")

    cc = coupled_clutches()
    wall_cc = timed(lambda: Driveline(coupled_clutches()).advance_to(1.5), repeat=3)
    n_cc = int(round(1.5 / 1e-4))
    print(f"CoupledClutches (4 inertias, 3 clutches, 10 mode events): {n_cc} steps in {wall_cc * 1e3:.1f} ms "
          f"= {n_cc / wall_cc:,.0f} steps/s (includes building the network)")
    del cc


if __name__ == "__main__":
    main()
