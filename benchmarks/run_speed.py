"""Real-time factor of ``clutch-twin run`` (in-process bench), and a solve_ivp baseline.

1. RTF (simulated seconds per wall second) of config/programs/engage.yaml and
   hm1_to_hm2.yaml on config/hmcvt.yaml, writing the full bag (every DESIGN §3
   topic at its rate), best of 3.  Goal (issue 3): RTF >= 20.  Printed next to the
   figures of the hard-wired two-node plant before the network form (issue 8), and,
   with ``--old-tree DIR`` (e.g. ``git archive 5d48cbe | tar -x -C DIR``), the old
   plant measured now, on the same machine under the same load.
2. The same engagement (engage.yaml timeline: valve k1 on at 3 s, run until 2 s
   after lock-up) with the same device models (hydraulics, diesel, brake) at
   the same 1 ms device period, but the 2-DoF driveline integrated by
   scipy.integrate.solve_ivp (RK45) with a lock-up event, restarted every 1 ms
   because the device inputs change every period.  Its tolerance is tightened
   until its peak friction torque is within 0.5 % of ours.  Printed as a ratio.

Run: .venv/bin/python benchmarks/run_speed.py

Issue 14 item 4 (a faster in-process core): hm1_to_hm2.yaml with the full bag and
without, pure Python and with the compiled period loop (``CLUTCH_TWIN_JIT=1``,
:mod:`clutch_twin.bench.compiled`), and with ``--before DIR`` (a ``git archive`` of the
commit before) that tree too, each in its own process, alternately (best of 3
rounds x 5 runs), wall and CPU-time RTF; a fresh process's first run with a cold and
a warm kernel cache (numba's cache and the mode modules in a temporary directory;
compile time included); the solve_ivp ratio with the compiled loop.
Goals: RTF >= 100 with the full bag, >= 200 without.

Also: RTF of config/programs/separation.yaml on config/separation_bench.yaml (plate
stack, oil film, temperature field; truth/plates at 1 kHz and the field at 10 Hz in the
bag).  Goal (issue 10): RTF >= 5 with the full bag; also with ``stack.substeps=1``.
"""
from __future__ import annotations

import math
import platform
import sys
import tempfile
import time
from pathlib import Path

from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clutch_twin.bench.config_model import load_bench_config  # noqa: E402
from clutch_twin.bench.runner import run_program  # noqa: E402
from clutch_twin.physics.brake import PowderBrake  # noqa: E402
from clutch_twin.physics.hydraulics import ClutchHydraulics  # noqa: E402
from clutch_twin.physics.motor import DriveMotor  # noqa: E402
from clutch_twin.programs.schema import load_program  # noqa: E402

CONFIG = ROOT / "config" / "hmcvt.yaml"
#: RTF with the full bag before the network form (commit 5d48cbe, quiet machine, issue 3/8)
OLD_RTF = {"engage.yaml": 22.3, "hm1_to_hm2.yaml": 20.7}
#: the old plant's initial state (no speed hold of the output before k1 engages)
AS_BEFORE = ['clutch_plant.hold=[""]']

_OLD_SNIPPET = """
import math, sys, tempfile, time
from pathlib import Path
from clutch_twin.bench.config_model import load_bench_config
from clutch_twin.bench.runner import run_program
from clutch_twin.programs.schema import load_program
root = Path(sys.argv[1])
cfg = load_bench_config(root / "config" / (sys.argv[3] if len(sys.argv) > 3 else "hmcvt.yaml"))
prog = load_program(root / "config" / "programs" / sys.argv[2], cfg.packs)
best = cpu = math.inf
for _ in range(3):
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_program(cfg, prog, Path(tmp) / "bag")
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
print(res.duration / best, res.duration / cpu)
"""


_FRESH_SNIPPET = """
import sys, tempfile, time
t00 = time.perf_counter()
from pathlib import Path
from clutch_twin.bench.config_model import load_bench_config
from clutch_twin.bench.runner import run_program
from clutch_twin.programs.schema import load_program
root = Path(sys.argv[1])
cfg = load_bench_config(root / "config" / "separation_bench.yaml")
prog = load_program(root / "config" / "programs" / "separation.yaml", cfg.packs)
with tempfile.TemporaryDirectory() as tmp:
    t0, c0 = time.perf_counter(), time.process_time()
    res = run_program(cfg, prog, Path(tmp) / "bag")
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
print(res.duration / wall, res.duration / cpu, res.duration / (time.perf_counter() - t00))
"""


def fresh_separation_rtf(env_extra: dict[str, str]) -> tuple[float, float, float]:
    """(wall, CPU, wall incl. imports) RTF of one separation run with the full bag in a
    fresh interpreter (``env_extra``: e.g. an empty ``NUMBA_CACHE_DIR`` for a cold
    compile, ``CLUTCH_TWIN_JIT=0`` for the numpy stack)."""
    import os
    import subprocess
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE="1", **env_extra)
    out = subprocess.run([sys.executable, "-c", _FRESH_SNIPPET, str(ROOT)], env=env,
                         capture_output=True, text=True, check=True)
    a, b, c = out.stdout.strip().splitlines()[-1].split()
    return float(a), float(b), float(c)


def old_rtf(tree: Path, program: str, config: str = "hmcvt.yaml") -> tuple[float, float]:
    """(wall, CPU) RTF with the full bag of the old tree at ``tree`` (its own interpreter)."""
    import os
    import subprocess
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1")
    out = subprocess.run([sys.executable, "-c", _OLD_SNIPPET, str(tree), program, config], env=env,
                         capture_output=True, text=True, check=True)
    wall, cpu = out.stdout.strip().splitlines()[-1].split()
    return float(wall), float(cpu)


def rtf(program: str, record: bool, overrides: list[str] | None = None,
        config: Path = CONFIG) -> tuple[float, float, object]:
    """(wall RTF, best wall [s], result); the CPU-time RTF is in ``result.cpu_rtf``."""
    cfg = load_bench_config(config, overrides or [])
    prog = load_program(ROOT / "config" / "programs" / program, cfg.packs)
    best, cpu, result = math.inf, math.inf, None
    for _ in range(3):
        with tempfile.TemporaryDirectory() as tmp:
            t0, c0 = time.perf_counter(), time.process_time()
            result = run_program(cfg, prog, Path(tmp) / "bag" if record else None)
            best = min(best, time.perf_counter() - t0)
            cpu = min(cpu, time.process_time() - c0)
    result.cpu_rtf = result.duration / cpu
    return result.duration / best, best, result


_ITEM4_SNIPPET = """
import math, sys, tempfile, time
t_start = time.perf_counter()
from pathlib import Path
from clutch_twin.bench.config_model import load_bench_config
from clutch_twin.bench.runner import run_program
from clutch_twin.programs.schema import load_program
root = Path(sys.argv[1])
cfg = load_bench_config(root / "config" / "hmcvt.yaml")
prog = load_program(root / "config" / "programs" / "hm1_to_hm2.yaml", cfg.packs)
t0 = time.perf_counter()
res = run_program(cfg, prog, None)
first, with_start = time.perf_counter() - t0, time.perf_counter() - t_start
out = []
for rec in (True, False):
    best = cpu = math.inf
    for _ in range(int(sys.argv[2])):
        with tempfile.TemporaryDirectory() as tmp:
            t0, c0 = time.perf_counter(), time.process_time()
            res = run_program(cfg, prog, Path(tmp) / "bag" if rec else None)
            best = min(best, time.perf_counter() - t0)
            cpu = min(cpu, time.process_time() - c0)
    out += [res.duration / best, res.duration / cpu]
print(*out, first, with_start, res.duration)
"""


def item4_rtf(tree: Path, jit: bool, cache: Path, runs: int = 5) -> list[float]:
    """[bag wall RTF, bag CPU RTF, no-bag wall RTF, no-bag CPU RTF, first run [s], process start
    to end of the first run [s], simulated [s]] of hm1_to_hm2 on ``tree`` in its own process."""
    import os
    import subprocess
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1",
               CLUTCH_TWIN_JIT="1" if jit else "0", CLUTCH_TWIN_JIT_CACHE=str(cache),
               NUMBA_CACHE_DIR=str(cache / "numba"))
    out = subprocess.run([sys.executable, "-c", _ITEM4_SNIPPET, str(tree), str(runs)], env=env,
                         capture_output=True, text=True, check=True)
    return [float(x) for x in out.stdout.split()]


def item4(before: Path | None) -> None:
    """Issue 14 item 4's figures (see the module doc)."""
    import os
    with tempfile.TemporaryDirectory() as tmp:
        cold = item4_rtf(ROOT, True, Path(tmp) / "cold", runs=1)      # compiles every mode
        warm = item4_rtf(ROOT, True, Path(tmp) / "cold", runs=1)      # loads them from the cache
        plain_start = item4_rtf(ROOT, False, Path(tmp) / "cold", runs=1)
        trees = [("before", before, False)] if before else []
        trees += [("pure Python", ROOT, False), ("compiled loop", ROOT, True)]
        best: dict[str, list[float]] = {}
        for _ in range(3):                      # alternately, so every variant sees the same load
            for label, tree, jit in trees:
                r = item4_rtf(tree, jit, Path(tmp) / "cold")
                best[label] = [max(a, b) for a, b in zip(best.get(label, r), r)]
    load = os.getloadavg()[0]
    print(f"issue 14 item 4, hm1_to_hm2.yaml ({plain_start[6]:.3f} s simulated), each variant in its own "
          f"process, best of 3 alternating rounds x 5 runs, load average {load:.1f} "
          f"(goals: RTF >= 100 with the full bag, >= 200 without):")
    for label, _, _ in trees:
        r = best[label]
        print(f"  {label:<14} full bag: RTF {r[0]:6.1f} (CPU-time RTF {r[1]:6.1f});  "
              f"no bag: RTF {r[2]:6.1f} (CPU-time RTF {r[3]:6.1f})")
    if before:
        b, a = best["before"], best["compiled loop"]
        p = best["pure Python"]
        print(f"  after/before, CPU-time RTF: full bag x{a[1] / b[1]:.2f} (pure Python x{p[1] / b[1]:.2f}), "
              f"no bag x{a[3] / b[3]:.2f} (pure Python x{p[3] / b[3]:.2f})")
    print(f"  fresh process, first run without a bag: pure Python {plain_start[4]:.2f} s "
          f"({plain_start[5]:.2f} s from process start, RTF incl. imports {plain_start[6] / plain_start[5]:.1f}); "
          f"compiled loop, cold cache {cold[4]:.2f} s (compiling the loop and every mode; {cold[5]:.2f} s from start, "
          f"RTF {cold[6] / cold[5]:.1f}), warm cache {warm[4]:.2f} s ({warm[5]:.2f} s from start, "
          f"RTF {warm[6] / warm[5]:.1f})")


def ivp_engagement(rtol: float) -> tuple[float, float, float]:
    """(peak friction torque [N·m], simulated [s], wall [s]) of engage.yaml with solve_ivp."""
    cfg = load_bench_config(CONFIG, AS_BEFORE)
    net, pk = cfg.network, cfg.pack["k1"]
    j1 = net.inertia("motor").J + net.inertia("input_shaft").J
    j2 = net.inertia("output_shaft").J + net.inertia("brake").J
    rb, cgeo, law, drag = pk.ratio, pk.cgeo, pk.make_law(), pk.drag_coefficient
    pk2 = cfg.pack["k2"]
    valve, motor, brake = ClutchHydraulics(cfg.hydraulics["k1"]), DriveMotor(cfg.motor), PowderBrake(cfg.brake)
    w_in = net.inertia("motor").w0
    y = [w_in, (w_in - net.friction("k1").initial_slip) / rb]
    dt, t, locked, t_lock, peak = 1e-3, 0.0, False, None, 0.0
    t0 = time.perf_counter()
    while t_lock is None or t < t_lock + 2.0 - 1e-9:
        on = t >= 3.0 - 1e-9
        fn = valve.step(dt, 1.0 if on else 0.0)
        tm = motor.step(dt, y[0], 230.38, None)
        tb = brake.step(dt, 0.14 if on else 0.0, y[1])

        def drags(w):
            return drag * (w[0] - rb * w[1]), pk2.drag_coefficient * (w[0] - pk2.ratio * w[1])

        def brake_t(w):
            return math.copysign(tb, w[1]) if w[1] != 0.0 else 0.0

        if not locked:
            def f(_t, w):
                slip = w[0] - rb * w[1]
                tf = cgeo * fn * law.mu(slip) * math.copysign(1.0, slip) if fn > 0 else 0.0
                d1, d2 = drags(w)
                return [(tm - tf - d1 - d2) / j1, (rb * (tf + d1) + pk2.ratio * d2 - brake_t(w)) / j2]

            def lock(_t, w):
                return w[0] - rb * w[1]
            lock.terminal, lock.direction = True, -1
            sol = solve_ivp(f, (t, t + dt), y, method="RK45", rtol=rtol, atol=rtol * 1e-3,
                            events=lock if fn > 0 else None)
            if fn > 0 and sol.t_events[0].size:
                locked, t_lock = True, float(sol.t_events[0][0])
                w = sol.y_events[0][0]
                y = [float(w[0]), float(w[0]) / rb]
                peak = max(peak, cgeo * fn * law.mu(0.0))
                # finish the period locked
                jeq = j1 + j2 / rb ** 2
                y = [y[0] + (tm - tb / rb) / jeq * (t + dt - t_lock), 0.0]
                y[1] = y[0] / rb
            else:
                y = [float(v) for v in sol.y[:, -1]]
                if fn > 0:
                    slip = y[0] - rb * y[1]
                    peak = max(peak, cgeo * fn * law.mu(slip))
        else:
            jeq = j1 + j2 / rb ** 2
            d2c = pk2.drag_coefficient * (1.0 - pk2.ratio / rb)
            sol = solve_ivp(lambda _t, w: [(tm - tb / rb - d2c * w[0] * (1 - pk2.ratio / rb)) / jeq],
                            (t, t + dt), [y[0]], method="RK45", rtol=rtol, atol=rtol * 1e-3)
            y = [float(sol.y[0][-1]), float(sol.y[0][-1]) / rb]
        t += dt
    return peak, t, time.perf_counter() - t0


def main() -> None:
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-tree", type=Path, help="source tree of the pre-network plant to measure now")
    ap.add_argument("--dry-before", type=Path, metavar="DIR",
                    help="source tree of the dry rig before a change (e.g. git archive COMMIT), "
                         "measured alternately with this one: the ratio of the same minute")
    ap.add_argument("--separation-only", action="store_true",
                    help="measure only the separation bench (issue 10)")
    ap.add_argument("--before", type=Path, metavar="DIR",
                    help="source tree before issue 14 item 4 (git archive 2d9cacb), measured "
                         "alternately with this one")
    ap.add_argument("--item4-only", action="store_true", help="only the issue 14 item 4 figures "
                    "and the solve_ivp ratios")
    args = ap.parse_args()
    print(f"machine: {platform.node()} {platform.machine()}, python {platform.python_version()}, "
          f"CPU-time RTF = simulated / process CPU time (less sensitive to other load), "
          f"load average {' '.join(f'{x:.1f}' for x in __import__('os').getloadavg())}; best of 3 runs")
    if not args.separation_only:
        item4(args.before)
        if args.item4_only:
            return ivp_ratios()
    for program in () if args.separation_only else ("engage.yaml", "hm1_to_hm2.yaml"):
        r, wall, res = rtf(program, record=True)
        print(f"{program:<16} network form, full bag: {res.duration:.3f} s simulated in {wall:.3f} s wall, "
              f"RTF {r:.1f} (CPU-time RTF {res.cpu_rtf:.1f}; goal >= 20; before the network form: "
              f"RTF {OLD_RTF[program]} on a quiet machine), {res.messages} messages")
        if args.old_tree:
            ow, oc = old_rtf(args.old_tree, program)
            print(f"{program:<16} old two-node plant ({args.old_tree}), full bag, now: "
                  f"RTF {ow:.1f} (CPU-time RTF {oc:.1f})")
        r2, wall2, _ = rtf(program, record=False)
        print(f"{program:<16} network form, no bag:  RTF {r2:.1f}")
    sep_cfg = ROOT / "config" / "separation_bench.yaml"
    for record in (True, False):
        r, wall, res = rtf("separation.yaml", record=record, config=sep_cfg)
        print(f"separation.yaml on separation_bench.yaml {'with recording' if record else 'without bag'}: "
              f"{res.duration:.3f} s simulated in {wall:.3f} s wall, RTF {r:.1f} (CPU-time RTF "
              f"{res.cpu_rtf:.1f}; goal >= 5)" + (f", {res.messages} messages" if record else ""))
    r, wall, res = rtf("separation.yaml", record=True, config=sep_cfg,
                       overrides=["clutch_plant.k1.stack.substeps=1"])
    print(f"separation.yaml on separation_bench.yaml with recording, stack.substeps=1 (one BDF2 "
          f"step per 1 ms period; figures within 3 % of 8 substeps): RTF {r:.1f} (CPU-time RTF "
          f"{res.cpu_rtf:.1f})")
    r, wall, res = rtf("separation.yaml", record=True, config=sep_cfg,
                       overrides=[])
    import os
    os.environ["CLUTCH_TWIN_JIT"] = "0"
    try:
        rn, walln, resn = rtf("separation.yaml", record=True, config=sep_cfg)
    finally:
        del os.environ["CLUTCH_TWIN_JIT"]
    print(f"separation.yaml on separation_bench.yaml with recording, numba stack kernel vs the "
          f"numpy stack (CLUTCH_TWIN_JIT=0), same minute: RTF {r:.1f} vs {rn:.1f} (CPU-time RTF "
          f"{res.cpu_rtf:.1f} vs {resn.cpu_rtf:.1f})")
    with tempfile.TemporaryDirectory() as cache:
        cold = fresh_separation_rtf({"NUMBA_CACHE_DIR": cache})
        warm = fresh_separation_rtf({"NUMBA_CACHE_DIR": cache})
    nonumba = fresh_separation_rtf({"CLUTCH_TWIN_JIT": "0"})
    for label, (w, c, total) in (("cold numba cache (compiles the kernel)", cold),
                                 ("warm numba cache", warm), ("numpy stack", nonumba)):
        print(f"separation.yaml, one run in a fresh process, {label}: RTF {w:.1f} (CPU-time RTF "
              f"{c:.1f}; {total:.1f} counting the imports and building the bench, where the "
              f"kernel compiles or loads from the cache)")
    if args.separation_only:
        return
    dry_cfg = ROOT / "config" / "dry_clutch_rig.yaml"
    for record in (True, False):
        r, wall, res = rtf("dry_fast.yaml", record=record, config=dry_cfg)
        print(f"dry_fast.yaml on dry_clutch_rig.yaml {'with recording' if record else 'without bag'}: "
              f"{res.duration:.3f} s simulated in {wall:.3f} s wall, RTF {r:.1f} (CPU-time RTF "
              f"{res.cpu_rtf:.1f}; goal >= 20)" + (f", {res.messages} messages" if record else ""))
    if args.dry_before:
        import os
        now = {"before": [], "after": []}
        for _ in range(5):          # alternately, so both see the same load
            now["before"].append(old_rtf(args.dry_before, "dry_fast.yaml", "dry_clutch_rig.yaml"))
            now["after"].append(old_rtf(ROOT, "dry_fast.yaml", "dry_clutch_rig.yaml"))
        (bw, bc), (aw, ac) = (tuple(max(x[i] for x in now[k]) for i in (0, 1))
                              for k in ("before", "after"))
        print(f"dry_fast.yaml full bag, {args.dry_before} vs this tree, alternately (best of 5 x 3 "
              f"runs each, load average {os.getloadavg()[0]:.1f}): wall RTF {bw:.1f} -> {aw:.1f}, "
              f"CPU-time RTF {bc:.1f} -> {ac:.1f} (x{ac / bc:.2f})")
    ivp_ratios()


def ivp_ratios() -> None:
    """solve_ivp's RTF and ours against it, pure Python and with the numba kernels."""
    import os
    _, wall_ours, ours = rtf("engage.yaml", record=False, overrides=AS_BEFORE)
    old_env = os.environ.get("CLUTCH_TWIN_JIT")
    os.environ["CLUTCH_TWIN_JIT"] = "1"
    try:
        _, wall_jit, ours_jit = rtf("engage.yaml", record=False, overrides=AS_BEFORE)
    finally:
        if old_env is None:
            del os.environ["CLUTCH_TWIN_JIT"]
        else:
            os.environ["CLUTCH_TWIN_JIT"] = old_env
    peak_ours = ours.packs["k1"].peak_torque
    rtol = 1e-3
    while True:
        peak, sim, wall = ivp_engagement(rtol)
        if abs(peak - peak_ours) <= 0.005 * peak_ours or rtol <= 1e-10:
            break
        rtol /= 10.0
    print(f"solve_ivp (RK45 + lock-up event, restarted each 1 ms device period) at rtol {rtol:g}: "
          f"peak {peak:.1f} N·m vs ours {peak_ours:.1f} N·m; {sim:.3f} s simulated in {wall:.3f} s, "
          f"RTF {sim / wall:.1f}")
    print(f"ratio RTF ours (no bag) / solve_ivp = {(ours.duration / wall_ours) / (sim / wall):.1f}; "
          f"with the compiled loop (CLUTCH_TWIN_JIT=1, same peak: "
          f"{ours_jit.packs['k1'].peak_torque == peak_ours}) "
          f"{(ours_jit.duration / wall_jit) / (sim / wall):.1f}")


if __name__ == "__main__":
    main()
