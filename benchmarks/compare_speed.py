"""Speed of the validation toolkit: ``compare`` of two 60 s runs, ``import-csv`` of a big export.

Goals (issue 5): comparing two 60 s runs recorded at 1 kHz (every default
signal, packs k1 and k2) in under 2 s; importing a 60 s × 10 kHz × 8-column
DAQ CSV export in under 10 s.

The runs come from a small stand-alone engagement model (below; not the
twin's physics): speed-controlled drive → input shaft → packs k1 (ratio 1.6)
and k2 (ratio 1.0) → output shaft → powder brake, with valve fill, pressure
build-up and drain, Stribeck friction, and a lumped plate temperature; one
launch on k1, a k1 → k2 power shift and a release every 10 s.  The
candidate run differs from the reference by sensor noise, a 1 % friction
change and a 5 ms later valve command.

Usage::

    .venv/bin/python benchmarks/compare_speed.py            # both benchmarks
    .venv/bin/python benchmarks/compare_speed.py --example-csv config/csv_maps/example_bench.csv

``--example-csv`` regenerates the shipped example export (one pack, 3 s at 100 Hz).
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from clutch_twin.bag import messages  # noqa: E402
from clutch_twin.bag.topics import full_name, truth_joint_names  # noqa: E402
from clutch_twin.bag.writer import BagWriter  # noqa: E402

RPM = math.pi / 30.0


@dataclass
class Engagement:
    """Bench and program of the synthetic engagement model (SI units)."""

    packs: tuple[str, ...] = ("k1", "k2")
    ratios: tuple[float, ...] = (1.6, 1.0)
    w_set: float = 1000.0 * RPM        # drive speed set-point [rad/s]
    kp_drive: float = 200.0            # drive speed controller gain [N·m/(rad/s)]
    t_max_drive: float = 2000.0        # drive torque limit [N·m]
    i_in: float = 0.5                  # input side inertia [kg·m²]
    i_out: float = 2.0                 # output side inertia [kg·m²]
    i_brake: float = 0.2               # brake rotor inertia behind the output sensor [kg·m²]
    t_brake: float = 100.0             # brake torque [N·m]
    p_line: float = 1.0e6              # line pressure [Pa]
    p_spring: float = 0.5e5            # pressure that holds the return spring [Pa]
    t_fill: float = 0.15               # piston stroke time [s]
    tau_rise: float = 0.03             # pressure build-up time constant [s]
    tau_drain: float = 0.06            # drain time constant [s]
    area: float = 4.0e-3               # piston area [m²]
    z: int = 12                        # friction surfaces
    r_m: float = 0.0583                # mean friction radius [m]
    mu_c: float = 0.11
    mu_s: float = 0.14
    w_s: float = 10.0                  # Stribeck speed [rad/s]
    w_reg: float = 0.3                 # friction regularisation slip [rad/s]
    heat_cap: float = 2142.0           # steel plates of one pack [J/K]
    h_a: float = 20.0                  # plate-to-oil conductance [W/K]
    gamma: float = 0.88                # share of friction heat into the steel plates
    t_oil: float = 40.0                # [°C]
    mu_gain: float = 1.0               # friction scale (candidate perturbation)
    cmd_delay: float = 0.0             # extra valve command delay [s]


def valve_schedule(model: Engagement, duration: float) -> list[tuple[float, str, float]]:
    """(time, pack, command) events: launch on the first pack, shift to the second, release."""
    events: list[tuple[float, str, float]] = []
    packs = model.packs
    for start in np.arange(0.0, duration, 10.0):
        d = model.cmd_delay
        events.append((start + 1.0 + d, packs[0], 1.0))
        if len(packs) > 1:
            events += [(start + 4.0 + d, packs[1], 1.0), (start + 4.15 + d, packs[0], 0.0),
                       (start + 7.0 + d, packs[1], 0.0)]
        else:
            events.append((start + 7.0 + d, packs[0], 0.0))
    return sorted(e for e in events if e[0] < duration)


def simulate(model: Engagement, duration: float, rate_hz: float, substeps: int = 10,
             seed: int = 0) -> dict[str, np.ndarray]:
    """Sample the model at ``rate_hz``; returns named arrays (SI, temperatures in °C)."""
    n = int(round(duration * rate_hz)) + 1
    dt = 1.0 / rate_hz / substeps
    npk = len(model.packs)
    ratio = np.asarray(model.ratios[:npk])
    cmd = np.zeros(npk)
    y = np.zeros(npk)
    p = np.zeros(npk)
    temp = np.full(npk, model.t_oil)
    w1, w2, a1, a2 = model.w_set, 0.0, 0.0, 0.0
    events = valve_schedule(model, duration)
    ev = 0
    out = {k: np.zeros(n) for k in ("t", "w1", "w2", "a1", "a2", "t_motor", "t_brake", "dw1", "dw2")}
    for k in ("cmd", "p", "tf", "slip", "temp"):
        out[k] = np.zeros((n, npk))
    cap = model.z * model.r_m * model.mu_gain
    for i in range(n):
        t = i / rate_hz
        while ev < len(events) and events[ev][0] <= t:
            cmd[model.packs.index(events[ev][1])] = events[ev][2]
            ev += 1
        for _ in range(substeps):
            y = np.clip(y + np.where(cmd > 0.0, dt / model.t_fill, -dt / model.t_fill), 0.0, 1.0)
            target = np.where(cmd > 0.0, np.where(y >= 1.0, model.p_line * cmd, model.p_spring * y), 0.0)
            tau = np.where(target > p, model.tau_rise, model.tau_drain)
            p = p + (target - p) * dt / tau
            fn = np.maximum(0.0, (p - model.p_spring) * model.area)
            slip = w1 - ratio * w2
            mu = model.mu_c + (model.mu_s - model.mu_c) * np.exp(-np.abs(slip) / model.w_s)
            tf = cap * mu * fn * np.tanh(slip / model.w_reg)
            t_m = float(np.clip(model.kp_drive * (model.w_set - w1), -model.t_max_drive,
                                model.t_max_drive))
            t_b = model.t_brake * math.tanh(w2 / 1.0)
            dw1 = (t_m - tf.sum()) / model.i_in
            dw2 = (float(np.dot(ratio, tf)) - t_b) / model.i_out
            heat = model.gamma * np.abs(tf * slip) - model.h_a * (temp - model.t_oil)
            temp = temp + dt * heat / model.heat_cap
            w1 += dt * dw1
            w2 += dt * dw2
            a1 += dt * w1
            a2 += dt * w2
        out["t"][i] = t
        out["w1"][i], out["w2"][i], out["a1"][i], out["a2"][i] = w1, w2, a1, a2
        out["t_motor"][i], out["t_brake"][i] = t_m, t_b
        out["dw1"][i], out["dw2"][i] = dw1, dw2
        out["cmd"][i], out["p"][i], out["tf"][i] = cmd, p, tf
        out["slip"][i], out["temp"][i] = w1 - ratio * w2, temp
    rng = np.random.default_rng(seed)
    out["sens_w1"] = out["w1"] + rng.normal(0.0, 0.05, n)
    out["sens_w2"] = out["w2"] + rng.normal(0.0, 0.05, n)
    out["sens_t_in"] = out["tf"].sum(axis=1) + rng.normal(0.0, 1.0, n)
    out["sens_t_out"] = out["t_brake"] + model.i_brake * out["dw2"] + rng.normal(0.0, 1.0, n)
    out["sens_p"] = out["p"] + rng.normal(0.0, 2.5e3, out["p"].shape)
    lag = np.zeros_like(out["temp"])                       # IR sensor, first-order lag 0.1 s
    alpha = 1.0 / rate_hz / 0.1
    lag[0] = out["temp"][0]
    for i in range(1, n):
        lag[i] = lag[i - 1] + alpha * (out["temp"][i] - lag[i - 1])
    out["sens_temp"] = lag + rng.normal(0.0, 0.2, lag.shape)
    return out


def write_run_bag(path: Path, model: Engagement, run: dict[str, np.ndarray], rate_hz: float) -> int:
    """Write every DESIGN §3 topic of ``run`` (sampled at ``rate_hz``) into a bag; returns messages."""
    packs = list(model.packs)
    names = truth_joint_names(packs)
    stamps = np.rint(run["t"] * 1e9).astype(np.int64).tolist()
    n_msgs = 0
    every_temp_truth = max(1, int(round(rate_hz / 100.0)))
    every_temp_sens = max(1, int(round(rate_hz / 10.0)))
    with BagWriter(path) as bag:
        h_js = bag.add_topic(full_name("truth/joint_states"), "sensor_msgs/msg/JointState")
        h_in = bag.add_topic(full_name("sensors/torque_speed/input"), "sensor_msgs/msg/JointState")
        h_out = bag.add_topic(full_name("sensors/torque_speed/output"), "sensor_msgs/msg/JointState")
        fp_t, tt_t = "sensor_msgs/msg/FluidPressure", "sensor_msgs/msg/Temperature"
        h_tp = [bag.add_topic(full_name(f"truth/pressure/{k}"), fp_t) for k in packs]
        h_sp = [bag.add_topic(full_name(f"sensors/pressure/{k}"), fp_t) for k in packs]
        h_tt = [bag.add_topic(full_name(f"truth/temperature/{k}"), tt_t) for k in packs]
        h_st = [bag.add_topic(full_name(f"sensors/temperature/{k}"), tt_t) for k in packs]
        h_cmd = [bag.add_topic(full_name(f"valve/{k}/command"), "std_msgs/msg/Float64")
                 for k in packs]
        js = messages.JointStateEncoder(names).encode
        js_in = messages.JointStateEncoder(["input_shaft"]).encode
        js_out = messages.JointStateEncoder(["output_shaft"]).encode
        fp, tt = messages.encode_fluid_pressure, messages.encode_temperature
        cols = {k: run[k].tolist() for k in ("a1", "a2", "w1", "w2", "t_motor", "t_brake", "sens_w1",
                                             "sens_w2", "sens_t_in", "sens_t_out")}
        tf, slip, p, sp = (run[k].tolist() for k in ("tf", "slip", "p", "sens_p"))
        temp, stemp, cmd = run["temp"].tolist(), run["sens_temp"].tolist(), run["cmd"].tolist()
        zeros = [0.0] * len(packs)
        last_cmd = [None] * len(packs)
        for i, s in enumerate(stamps):
            a1, a2, w1, w2 = cols["a1"][i], cols["a2"][i], cols["w1"][i], cols["w2"][i]
            t_in = sum(tf[i])
            t_out = sum(r * q for r, q in zip(model.ratios, tf[i]))
            for j in range(len(packs)):
                if cmd[i][j] != last_cmd[j]:
                    bag.write(h_cmd[j], s, messages.encode_float64(cmd[i][j]))
                    last_cmd[j] = cmd[i][j]
                    n_msgs += 1
            bag.write(h_js, s, js(s, [a1, a1, a2, a2, *zeros], [w1, w1, w2, w2, *slip[i]],
                                  [cols["t_motor"][i], t_in, t_out, -cols["t_brake"][i], *tf[i]]))
            bag.write(h_in, s, js_in(s, [], [cols["sens_w1"][i]], [cols["sens_t_in"][i]]))
            bag.write(h_out, s, js_out(s, [], [cols["sens_w2"][i]], [cols["sens_t_out"][i]]))
            n_msgs += 3
            for j in range(len(packs)):
                bag.write(h_tp[j], s, fp(s, p[i][j]))
                bag.write(h_sp[j], s, fp(s, sp[i][j]))
                n_msgs += 2
                if i % every_temp_truth == 0:
                    bag.write(h_tt[j], s, tt(s, temp[i][j]))
                    n_msgs += 1
                if i % every_temp_sens == 0:
                    bag.write(h_st[j], s, tt(s, stemp[i][j]))
                    n_msgs += 1
    return n_msgs


def write_csv(path: Path, run: dict[str, np.ndarray], *, every: int = 1, delimiter: str = ",",
              with_truth: bool = False, pack: int = 0, preamble: list[str] | None = None) -> list[str]:
    """Write a DAQ-style export of ``run`` (r/min, N·m, bar, °C, ms); returns the column names."""
    sl = slice(None, None, every)
    cols = {
        "time_ms": run["t"][sl] * 1e3,
        "n_in_rpm": run["sens_w1"][sl] / RPM, "T_in_Nm": run["sens_t_in"][sl],
        "n_out_rpm": run["sens_w2"][sl] / RPM, "T_out_Nm": run["sens_t_out"][sl],
    }
    npk = run["p"].shape[1]
    for j in range(npk):
        cols[f"p_k{j + 1}_bar"] = run["sens_p"][sl, j] / 1e5
    for j in range(npk):
        cols[f"temp_k{j + 1}_C"] = run["sens_temp"][sl, j]
    if with_truth:
        cols[f"valve_k{pack + 1}"] = run["cmd"][sl, pack]
        cols[f"slip_k{pack + 1}_rpm"] = run["slip"][sl, pack] / RPM
        cols[f"T_k{pack + 1}_kNm"] = run["tf"][sl, pack] / 1e3
    names = list(cols)
    data = np.column_stack([cols[k] for k in names])
    fmt = ["%.3f"] + ["%.6g"] * (len(names) - 1)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        for line in preamble or []:
            fh.write(line + "\n")
        np.savetxt(fh, data, fmt=fmt, delimiter=delimiter, header=delimiter.join(names), comments="")
    return names


def write_example_csv(path: Path) -> None:
    """The shipped example: one pack, launch at 0.5 s, 3 s at 100 Hz, ';' delimited, preamble."""
    model = Engagement(packs=("k1",), ratios=(1.0,))
    run = simulate(model, 3.5, 1000.0, substeps=10, seed=1)
    # shift the program so the launch is at 0.5 s: drop the first 0.5 s of the 1.0 s idle
    keep = run["t"] >= 0.5
    for k, v in run.items():
        run[k] = v[keep]
    run["t"] = run["t"] - 0.5
    preamble = ["DAQ export;clutch bench 1 (synthetic: benchmarks/compare_speed.py --example-csv)",
                "# SYNTHETIC DATA, NOT A BENCH MEASUREMENT: generated by the toy engagement model "
                "in benchmarks/compare_speed.py",
                "# (not the clutch_twin physics, not a real bench). It stands in for a DAQ export "
                "so that the README walk-through",
                "# (import -> run with imposed pressure -> compare -> fix a parameter -> pass) "
                "runs end to end.",
                "# one pack k1, ratio 1, launch against a 100 N.m brake load at t = 500 ms",
                "# units: time ms, speed r/min, torque N.m (clutch torque kN.m), pressure bar, "
                "temperature degC"]
    write_csv(path, run, every=10, delimiter=";", with_truth=True, preamble=preamble)


# --------------------------------------------------------------------------- benchmarks

def bench_compare(tmp: Path, repeats: int) -> None:
    from clutch_twin.bag.compare import compare_bags
    from clutch_twin.bag.report import write_report

    t0 = time.perf_counter()
    ref_model = Engagement()
    cand_model = Engagement(mu_gain=1.01, cmd_delay=0.005)
    ref_run = simulate(ref_model, 60.0, 1000.0, substeps=4, seed=1)
    cand_run = simulate(cand_model, 60.0, 1000.0, substeps=4, seed=2)
    n_ref = write_run_bag(tmp / "ref", ref_model, ref_run, 1000.0)
    n_cand = write_run_bag(tmp / "cand", cand_model, cand_run, 1000.0)
    print(f"setup: two 60 s runs at 1 kHz, packs k1 k2, {n_ref} + {n_cand} messages "
          f"({time.perf_counter() - t0:.1f} s, not timed)")
    for method in ("none", "xcorr"):
        times = []
        result = None
        for _ in range(repeats):
            t1 = time.perf_counter()
            result = compare_bags(tmp / "ref", tmp / "cand", None, align=method)
            times.append(time.perf_counter() - t1)
        assert result is not None
        print(f"compare --align {method:5s}: {len(result.signals)} signals "
              f"({', '.join(s.spec.name for s in result.signals)}), {len(result.packs)} packs: "
              f"best {min(times):.3f} s, median {statistics.median(times):.3f} s over {repeats} "
              f"(goal < 2 s); offset {result.offset * 1e3:+.2f} ms")
    t2 = time.perf_counter()
    write_report(result, tmp / "report")
    print(f"report (PNG per signal + index.md): {time.perf_counter() - t2:.2f} s (no goal)")


def bench_import(tmp: Path, repeats: int) -> None:
    from clutch_twin.bag.csv_import import import_csv

    t0 = time.perf_counter()
    model = Engagement()
    slow = simulate(model, 60.0, 1000.0, substeps=4, seed=3)
    t10 = np.arange(600001) / 10000.0                     # 10 kHz: interpolate the 1 kHz run
    run = {k: (np.interp(t10, slow["t"], v) if v.ndim == 1 else
               np.column_stack([np.interp(t10, slow["t"], v[:, j]) for j in range(v.shape[1])]))
           for k, v in slow.items()}
    run["t"] = t10
    csv = tmp / "big.csv"
    names = write_csv(csv, run)
    assert len(names) == 9
    mp = tmp / "big_map.yaml"
    mp.write_text(
        "packs: [k1, k2]\n"
        "time: {column: time_ms, unit: ms}\n"
        "columns:\n"
        "  n_in_rpm: {topic: sensors/torque_speed/input, field: velocity, scale: 0.10471975511965977}\n"
        "  T_in_Nm: {topic: sensors/torque_speed/input, field: effort}\n"
        "  n_out_rpm: {topic: sensors/torque_speed/output, field: velocity, scale: 0.10471975511965977}\n"
        "  T_out_Nm: {topic: sensors/torque_speed/output, field: effort}\n"
        "  p_k1_bar: {topic: sensors/pressure/k1, scale: 1.0e5}\n"
        "  p_k2_bar: {topic: sensors/pressure/k2, scale: 1.0e5}\n"
        "  temp_k1_C: {topic: sensors/temperature/k1}\n"
        "  temp_k2_C: {topic: sensors/temperature/k2}\n", encoding="utf-8")
    size = csv.stat().st_size / 1e6
    print(f"setup: CSV 60 s x 10 kHz x 8 signal columns + time, {size:.0f} MB "
          f"({time.perf_counter() - t0:.1f} s, not timed)")
    times = []
    summary = None
    for r in range(repeats):
        t1 = time.perf_counter()
        summary = import_csv(csv, mp, tmp / f"imported_{r}")
        times.append(time.perf_counter() - t1)
    assert summary is not None
    msgs = sum(summary.messages.values())
    split = ", ".join(f"{k} {v:.2f} s" for k, v in summary.seconds.items())
    print(f"import-csv: {summary.rows} rows -> {len(summary.messages)} topics, {msgs} messages: "
          f"best {min(times):.2f} s, median {statistics.median(times):.2f} s over {repeats} "
          f"(goal < 10 s); last run: {split}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--only", choices=("compare", "import"))
    ap.add_argument("--example-csv", type=Path, metavar="PATH",
                    help="write the example bench CSV to PATH and exit")
    args = ap.parse_args(argv)
    if args.example_csv:
        write_example_csv(args.example_csv)
        print(f"wrote {args.example_csv}")
        return 0
    with tempfile.TemporaryDirectory(prefix="compare_speed_") as d:
        tmp = Path(d)
        if args.only in (None, "compare"):
            bench_compare(tmp, args.repeats)
        if args.only in (None, "import"):
            bench_import(tmp, args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
