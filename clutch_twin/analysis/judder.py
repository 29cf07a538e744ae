"""``clutch-twin analyze judder BAG [BAG ...]``: judder indicators of a centrifugal-clutch bag.

Topics read (relative to the bench namespace; see the README "Centrifugal-clutch
dynamometer" section):

* ``truth/joint_states`` (required): joints ``drive`` (drive-motor shaft),
  ``clutch`` (velocity = slip spider - drum [rad/s], effort = friction torque
  [N*m]) and ``drum``; ``spider`` if present, else spider = drum + slip;
* ``sensors/torque_speed/load`` (optional; JointState, effort = load torque
  meter [N*m]) with ``--torque-source meter``;
* ``sensors/acceleration/<name>`` (optional; sensor_msgs/Imu, the reading is
  ``linear_acceleration.z`` of the single-axis sensor's own frame);
* ``sensors/temperature/drum`` (optional; IR thermometer on the drum).

Per engagement cycle (segmented from the clutch torque): Ts, Td, Ts/Td and its
class against 1.275, dmu/dVx of a straight-line fit at low Vx, the
negative-damping criterion, Vc, max pn/p with its time, the lining surface
temperature rise (1-D Duhamel surrogate, lining side, heat share Rw), the drum's
trailing-edge rise from the full moving-source integral (PHYSICS 2.12 Eq. 24-26
with the cycle's mean flux and Vx over its sliding time; the drum moves past
the contact at Vx, so the moving-source solution belongs to the drum, with heat
share 1 - Rw), the accelerometers' peak frequency and RMS.  mu(t) is inferred from the torque through the shoe model's moment
balance (PHYSICS 2.12 "friction from measured torque"), which also gives the
contact pressure p(t) and the normal force Fn(t).  The shoe geometry and the
lining come from the bag's ``clutch_twin_config.yaml`` when it has them (any
section with a ``lining`` key), else from the Table-2 defaults and
``--lining``.  Several bags make one comparison table (one row per bag).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np
import yaml

from clutch_twin.analysis import judder_indicators as J
from clutch_twin.analysis.judder_report import COLUMNS, HEADS, clean, lining_runs, summary, table
from clutch_twin.bag.info import bag_info
from clutch_twin.bag.reader import BagReadError, joint, read_topics
from clutch_twin.physics.linings import LiningError, LiningLibrary, load_linings
from clutch_twin.physics.params import ParamError, check_bounds
from clutch_twin.physics.shoe_clutch import ShoeClutch, ShoeClutchParams

NAME = "judder"
HELP = "centrifugal-clutch judder indicators per cycle (Ts/Td, dmu/dVx, Vc, pn/p, temperature)"

JOINT_TOPIC = "truth/joint_states"
METER_TOPIC = "sensors/torque_speed/load"
IR_TOPIC = "sensors/temperature/drum"
ACCEL_PREFIX = "sensors/acceleration/"
STATUS_TOPIC = "controller/status"
CONFIG_FILE = "clutch_twin_config.yaml"
_REPO = Path(__file__).resolve().parents[2]

#: Torsional damping at the drum [N*m*s/rad] used by the criterion when the bag has none [ASSUMED].
DEFAULT_DAMPING = 0.02


class JudderError(ValueError):
    """The bag lacks what the judder analysis needs (message names bag, topic/key, reason)."""


@dataclass
class Context:
    """What the analysis needs besides the signals."""

    clutch: ShoeClutch
    library: LiningLibrary
    lining: int
    damping: float           # torsional damping at the drum [N*m*s/rad]
    source: str              # where geometry/lining came from


@dataclass
class CycleResult:
    """Indicators of one cycle (times relative to the bag start unless noted)."""

    cycle: int
    t_start: float
    duration: float
    ts: float
    td: float
    ratio: float
    judder_class: str
    td_adapted: bool
    ts_time: float           # relative to the cycle start
    td_start: float          # relative to the cycle start
    lock_time: float         # relative to the cycle start, NaN if no lock-up
    slope: float
    slope_points: int
    critical_slope: float
    unstable: bool
    normal_force: float
    vc: float
    pn_max: float
    pn_max_time: float       # relative to the cycle start
    temperature_rise: float
    flash_temperature: float  # drum trailing edge, moving-source integral [K]
    ir_rise: float
    accel_peak_hz: dict[str, float] = field(default_factory=dict)
    accel_rms: dict[str, float] = field(default_factory=dict)


@dataclass
class Signals:
    """Signals of one bag on the truth time base."""

    t: np.ndarray
    drive: np.ndarray
    spider: np.ndarray
    drum: np.ndarray
    slip: np.ndarray
    torque: np.ndarray
    accel: dict[str, tuple[np.ndarray, np.ndarray]]
    ir: tuple[np.ndarray, np.ndarray] | None
    #: ``controller/status``: (times [s] on the truth time base, step names), if recorded
    steps: tuple[np.ndarray, list[str]] | None = None


@dataclass
class CycleTraces:
    """Per-cycle arrays kept for the plots."""

    t: np.ndarray
    torque: np.ndarray
    vx: np.ndarray
    mu: np.ndarray
    pn: np.ndarray
    rise: np.ndarray
    drive: np.ndarray
    spider: np.ndarray
    drum: np.ndarray
    fit: tuple[float, float]
    accel: dict[str, tuple[np.ndarray, np.ndarray]]
    spectra: dict[str, tuple[np.ndarray, np.ndarray]]
    lines: list[J.DefectLine]


# ------------------------------------------------------------------ context

def _sections(doc: Any) -> Iterator[Mapping[str, Any]]:
    if isinstance(doc, Mapping):
        yield doc
        for v in doc.values():
            yield from _sections(v)
    elif isinstance(doc, list):
        for v in doc:
            yield from _sections(v)


def load_context(bag: Path, lining: int | None, linings_file: Path | None,
                 damping: float | None) -> Context:
    """Geometry, lining and damping for ``bag`` (its config file first, then the options)."""
    library = load_linings(linings_file)
    params = ShoeClutchParams()
    code, damp, source = 1, None, "defaults (PHYSICS 3.4 Table 2)"
    cfg = bag / CONFIG_FILE if bag.is_dir() else bag.parent / CONFIG_FILE
    if cfg.is_file():
        try:
            doc = yaml.safe_load(cfg.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise JudderError(f"{cfg}: cannot read the bag's configuration: {exc}") from None
        names = {f.name for f in dataclasses.fields(ShoeClutchParams)}
        for sec in _sections(doc):
            if "lining" in sec:
                code = sec["lining"]
                given = {k: sec[k] for k in names if k in sec}
                try:
                    params = ShoeClutchParams(**given)
                    check_bounds(params)
                except (TypeError, ParamError) as exc:
                    raise JudderError(f"{cfg}: shoe clutch: {exc}") from None
                source = str(cfg)
                break
        for sec in _sections(doc):
            if "judder_damping" in sec:
                damp = sec["judder_damping"]
                break
        drum = next((sec.get("b") for sec in _sections(doc) if sec.get("type") == "shoe_clutch"),
                    None)
        if damp is None and drum is not None:
            # the torsional damping of the spring on the drum (the dyno's compliance)
            for sec in _sections(doc):
                if sec.get("type") == "spring" and drum in (sec.get("a"), sec.get("b")):
                    damp = float(sec.get("d", 0.0))
                    break
    if lining is not None:
        code = lining
    try:
        library[code]
    except LiningError as exc:
        raise JudderError(str(exc)) from None
    d = damping if damping is not None else (damp if damp is not None else DEFAULT_DAMPING)
    return Context(ShoeClutch(params), library, int(code), float(d), source)


# ------------------------------------------------------------------ signals

def load_signals(bag: Path, joints: Mapping[str, str], torque_source: str) -> Signals:
    """Read the judder topics of ``bag`` (JudderError naming bag and topic if missing)."""
    try:
        info = bag_info(bag)
    except BagReadError as exc:
        raise JudderError(str(exc)) from None
    names = [ts.name for ts in info.topics]

    def find(rel: str) -> str | None:
        hits = [n for n in names if n == rel or n.endswith("/" + rel)]
        return hits[0] if len(hits) == 1 else None

    jt = find(JOINT_TOPIC)
    if jt is None:
        raise JudderError(f"{bag}: topic {JOINT_TOPIC} is not in the bag (topics: "
                          f"{', '.join(names) or 'none'})")
    accel = sorted(n for n in names if ACCEL_PREFIX in n)
    wanted = [jt, *accel]
    meter = find(METER_TOPIC)
    if torque_source == "meter":
        if meter is None:
            raise JudderError(f"{bag}: --torque-source meter needs topic {METER_TOPIC}")
        wanted.append(meter)
    ir = find(IR_TOPIC)
    if ir is not None:
        wanted.append(ir)
    status = find(STATUS_TOPIC)
    if status is not None:
        wanted.append(status)
    data = read_topics(bag, wanted)
    js = data[jt]
    try:
        slip = joint(js, joints["clutch"], "velocity")
        torque = joint(js, joints["clutch"], "effort")
        drum = joint(js, joints["drum"], "velocity")
        drive = joint(js, joints["drive"], "velocity")
        spider = (joint(js, joints["spider"], "velocity") if joints["spider"] in js.names
                  else drum + slip)
    except BagReadError as exc:
        raise JudderError(f"{bag}: {exc}") from None
    t = js.t - js.t[0] if len(js.t) else js.t
    t0 = js.t[0] if len(js.t) else 0.0
    if torque_source == "meter" and meter is not None:
        md = data[meter]
        torque = np.interp(js.t, md.t, md.fields["effort"][:, 0])
    acc = {}
    for name in accel:
        d = data[name]
        key = "linear_acceleration.z"
        if key not in d.fields:
            raise JudderError(f"{bag}: {name}: no linear_acceleration.z (not a sensor_msgs/Imu?)")
        acc[name.rsplit("/", 1)[-1]] = (d.t - t0, np.asarray(d.fields[key], float))
    irs = None
    if ir is not None:
        irs = (data[ir].t - t0, np.asarray(data[ir].fields["temperature"], float))
    steps = None
    if status is not None and len(data[status].t):
        st = data[status]
        steps = (st.t - t0, [str(m.get("values", {}).get("step_name", ""))
                             for m in st.fields["messages"]])
    return Signals(t, drive, spider, drum, slip, torque, acc, irs, steps)


_BLOCK_RE = re.compile(r"\[[^\[\]]+ (?P<i>\d+)/(?P<n>\d+)\]")


def cycle_numbers(sig: Signals, starts: list[float]) -> list[int]:
    """Program cycle of each engagement starting at ``starts`` [s], from the step in force then
    (``controller/status``): the repetition of the ``repeat`` blocks in its name
    (``... [cycle i/N]``; nested blocks count through: ``[unit 2/10] [cycle 3/10]`` is 13);
    1, 2, ... when the bag has no such steps.  With ``log_every`` the bag holds cycles
    1, 4, 8, ... only, and they are reported under those numbers."""
    seq = list(range(1, len(starts) + 1))
    if sig.steps is None:
        return seq
    times, names = sig.steps
    out = []
    for t in starts:
        k = int(np.searchsorted(times, t + 1e-9, side="right")) - 1
        blocks = _BLOCK_RE.findall(names[k]) if k >= 0 else []
        if not blocks:
            return seq
        number = 0
        for i, n in blocks:
            number = number * int(n) + int(i) - 1
        out.append(number + 1)
    return out if len(set(out)) == len(out) else seq


# ----------------------------------------------------------------- analysis

def shoe_state(clutch: ShoeClutch, spider: np.ndarray, slip: np.ndarray, torque: np.ndarray,
               lock_velocity: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(mu, mean pressure p [Pa], normal force Fn [N])`` from torque and spider speed.

    NaN where the shoes do not touch or the clutch does not slide (``|Vx| <=
    lock_velocity``: a locked clutch transmits less than its capacity).
    """
    p = clutch.params
    excess = clutch.centrifugal_gain * spider ** 2 - clutch.spring_moment
    s = np.where(slip >= 0.0, 1.0, -1.0)
    at = np.abs(torque)
    ok = (excess > 0.0) & (np.abs(slip) * p.drum_radius > lock_velocity)
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.where(ok, at * clutch._a_inn / (clutch._t_gain * excess + s * at * clutch.i_fr),
                      np.nan)
        p_max = clutch.sin_a * excess / (p.lining_width * p.drum_radius
                                         * (clutch._a_inn - s * mu * clutch.i_fr))
    p_mean = p_max * clutch.i_t / (clutch.sin_a * clutch.arc)
    fn = p.shoes * p.lining_width * p.drum_radius * p_max * clutch.i_t / clutch.sin_a
    return mu, p_mean, fn


def analyze_cycle(ctx: Context, sig: Signals, i0: int, i1: int, number: int,
                  opts: argparse.Namespace) -> tuple[CycleResult, CycleTraces]:
    """Indicators of the cycle ``[i0, i1)`` of ``sig``."""
    t = sig.t[i0:i1]
    r = ctx.clutch.params.drum_radius
    vx = r * sig.slip[i0:i1]
    torque = sig.torque[i0:i1]
    mu, p_mean, fn = shoe_state(ctx.clutch, sig.spider[i0:i1], sig.slip[i0:i1], torque,
                                opts.lock_velocity)
    tt = J.ts_td(t, torque, vx, td_velocity=opts.td_velocity, window=opts.td_window,
                 lock_velocity=opts.lock_velocity)
    # the fit uses the engagement (up to full engagement), not the release after it
    engaging = np.ones(len(t), bool)
    if math.isfinite(tt.lock_time):
        engaging = t <= tt.lock_time
    mu_fit = np.where(engaging, mu, np.nan)
    slope, icpt, npts = J.friction_slope(vx, mu_fit, v_max=opts.fit_velocity)
    low = np.isfinite(mu_fit) & (np.abs(vx) <= opts.fit_velocity)
    fn_low = float(np.nanmean(fn[low])) if low.any() else float(np.nanmean(fn)) \
        if np.isfinite(fn).any() else math.nan
    crit, unstable = J.negative_damping(slope, ctx.damping / r ** 2, fn_low)
    lib, code = ctx.library, ctx.lining
    e_r, c_d, lin = lib.reduced_modulus(code), lib.distortivity(code), lib[code]
    mu_mean = float(np.nanmean(mu)) if np.isfinite(mu).any() else math.nan
    vc = float(J.critical_velocity(mu_mean, e_r, lin.lam, c_d))
    pn = J.pressure_undulation(vx, p_mean, mu, e_r, lin.delta, lin.lam, c_d)
    pn_max, pn_t = J.max_with_time(t - t[0], np.where(engaging, pn, np.nan))
    q = lib.heat_partition(code) * np.nan_to_num(mu * np.abs(vx) * p_mean)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1e-3
    mat = lin.material
    rise = J.surface_temperature_rise(q, dt, mat.conductivity, mat.diffusivity)
    sliding = np.isfinite(mu) & (q > 0.0)
    flash = math.nan
    if sliding.any():
        cl = ctx.clutch
        length = cl.params.drum_radius * cl.arc
        flash = J.moving_source_temperature(
            float(np.mean(np.abs(vx[sliding]))), float(np.mean(q[sliding])) / lib.heat_partition(code),
            float(sliding.sum()) * dt, length, cl.params.lining_width, lib.drum.conductivity,
            lib.drum.diffusivity, fraction=1.0 - lib.heat_partition(code), x=-0.5 * length)
    ir_rise = math.nan
    if sig.ir is not None:
        it, iv = sig.ir
        sel = (it >= t[0]) & (it <= t[-1] + opts.td_window)
        if sel.any():
            ir_rise = float(iv[sel].max() - iv[sel][0])
    f_drive = float(np.mean(np.abs(sig.drive[i0:i1]))) / (2 * math.pi)
    f_fl = opts.f_fl if opts.f_fl is not None else \
        float(np.mean(np.abs(sig.spider[i0:i1]))) / (2 * math.pi)
    peaks, rms, spectra, accel = {}, {}, {}, {}
    for name, (at_, av) in sig.accel.items():
        sel = (at_ >= t[0]) & (at_ <= t[-1])
        if sel.sum() < 16:
            continue
        fs = 1.0 / float(np.median(np.diff(at_[sel])))
        f, a = J.spectrum(av[sel], fs, segment=opts.segment)
        spectra[name] = (f, a)
        accel[name] = (at_[sel], av[sel])
        peaks[name] = float(f[1:][np.argmax(a[1:])]) if len(f) > 1 else math.nan
        rms[name] = float(np.sqrt(np.mean((av[sel] - av[sel].mean()) ** 2)))
    lines = J.defect_lines(f_drive, f_fl, opts.defect_m, opts.defect_n, f_max=opts.f_max)
    res = CycleResult(
        cycle=number, t_start=float(t[0]), duration=float(t[-1] - t[0]), ts=tt.ts, td=tt.td,
        ratio=tt.ratio, judder_class=J.judder_class(tt.ratio), td_adapted=tt.adapted,
        ts_time=tt.ts_time - t[0], td_start=tt.td_start - t[0],
        lock_time=tt.lock_time - t[0] if math.isfinite(tt.lock_time) else math.nan,
        slope=slope, slope_points=npts, critical_slope=crit, unstable=unstable,
        normal_force=fn_low, vc=vc, pn_max=pn_max, pn_max_time=pn_t,
        temperature_rise=float(rise.max()) if len(rise) else math.nan,
        flash_temperature=flash, ir_rise=ir_rise,
        accel_peak_hz=peaks, accel_rms=rms)
    tr = CycleTraces(t, torque, vx, mu, pn, rise, sig.drive[i0:i1], sig.spider[i0:i1],
                     sig.drum[i0:i1], (slope, icpt), accel, spectra, lines)
    return res, tr


def analyze_bag(bag: Path, opts: argparse.Namespace) -> tuple[Context, list[CycleResult],
                                                               list[CycleTraces]]:
    """Context, per-cycle results and traces of one bag."""
    ctx = load_context(bag, opts.lining, opts.linings_file, opts.damping)
    joints = {"drive": opts.drive_joint, "clutch": opts.clutch_joint, "drum": opts.drum_joint,
              "spider": opts.spider_joint}
    sig = load_signals(bag, joints, opts.torque_source)
    cycles = J.segment_cycles(sig.t, sig.torque, threshold=opts.threshold)
    if not cycles:
        raise JudderError(f"{bag}: no engagement cycle (clutch torque never above "
                          f"{opts.threshold:g} N*m)")
    results, traces = [], []
    numbers = cycle_numbers(sig, [float(sig.t[a]) for a, _ in cycles])
    for n, (a, b) in zip(numbers, cycles):
        r, tr = analyze_cycle(ctx, sig, a, b, n, opts)
        results.append(r)
        traces.append(tr)
    return ctx, results, traces


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bags", nargs="*", type=Path, metavar="BAG",
                   help="bag(s); several make one comparison report")
    p.add_argument("--linings", metavar="all|CODES", help="run the rig once per lining (all 18, "
                   "or a comma list) into --runs and report them together")
    p.add_argument("--runs", type=Path, metavar="DIR", help="with --linings: directory of the "
                   "per-lining bags (lining_NN; an existing bag is analysed, never overwritten)")
    p.add_argument("--config", type=Path, default=_REPO / "config" / "centrifugal_dyno.yaml",
                   help="with --linings: the rig params file")
    p.add_argument("--program", type=Path, default=_REPO / "config" / "programs" / "judder_3.yaml",
                   help="with --linings: the program run per lining")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument("--plot", type=Path, metavar="DIR", help="write PNG plots into DIR")
    p.add_argument("--plot-every", type=int, default=4, metavar="N",
                   help="plot cycle 1 and every N-th cycle (default 4, as the study logged)")
    p.add_argument("--lining", type=int, help="lining code (default: from the bag's config, else 1)")
    p.add_argument("--linings-file", type=Path, help="lining library (default config/linings.yaml)")
    p.add_argument("--damping", type=float, help="torsional damping at the drum [N*m*s/rad] for "
                   f"the negative-damping criterion (default: bag config, else {DEFAULT_DAMPING})")
    p.add_argument("--torque-source", choices=("truth", "meter"), default="truth",
                   help="clutch torque from truth/joint_states or the load torque meter")
    p.add_argument("--td-velocity", type=float, default=J.TD_VELOCITY, help="Vx that starts the "
                   "Td window [m/s] (9.5)")
    p.add_argument("--td-window", type=float, default=J.TD_WINDOW, help="Td window [s] (1.0)")
    p.add_argument("--fit-velocity", type=float, default=1.0,
                   help="upper Vx of the low-speed dmu/dVx fit [m/s] (1.0)")
    p.add_argument("--lock-velocity", type=float, default=0.01,
                   help="|Vx| at or below which the clutch counts as locked [m/s]")
    p.add_argument("--threshold", type=float, default=0.2, help="torque that marks a cycle [N*m]")
    p.add_argument("--f-fl", type=float, help="f_fl of the defect lines [Hz] (default: spider "
                   "rotation frequency)")
    p.add_argument("--defect-m", type=int, default=2)
    p.add_argument("--defect-n", type=int, default=2)
    p.add_argument("--f-max", type=float, default=500.0, help="upper frequency of spectra [Hz]")
    p.add_argument("--segment", type=float, default=0.25, help="Welch segment length [s]")
    for j in ("drive", "clutch", "drum", "spider"):
        p.add_argument(f"--{j}-joint", default=j, help=f"joint name of the {j} (default {j})")


def run(args: argparse.Namespace) -> int:
    try:
        reports = []
        if args.linings:
            args.bags = list(args.bags) + lining_runs(args)
        if not args.bags:
            raise JudderError("give a BAG, or --linings with --runs")
        for bag in args.bags:
            ctx, results, traces = analyze_bag(bag, args)
            reports.append((bag, ctx, results, traces))
            if args.plot is not None:
                from clutch_twin.analysis import judder_plots
                sub = args.plot if len(args.bags) == 1 else args.plot / bag.name
                judder_plots.write_plots(sub, ctx, results, traces, args.plot_every,
                                         args.f_max, args.fit_velocity, args.td_window)
        if args.plot is not None and len(reports) > 1:
            from clutch_twin.analysis import judder_plots
            judder_plots.comparison_plot(args.plot, [(b.name, summary(c, r), r)
                                                      for b, c, r, _ in reports])
    except (JudderError, BagReadError, LiningError, OSError) as exc:
        print(f"clutch-twin analyze judder: {exc}", file=sys.stderr)
        return 2
    if args.json:
        out = [{"bag": str(b), "source": c.source, "summary": summary(c, r),
                "cycles": [dataclasses.asdict(x) for x in r]} for b, c, r, _ in reports]
        print(json.dumps(clean(out if len(out) > 1 else out[0]), indent=2))
        return 0
    for bag, ctx, results, _ in reports:
        print(f"{bag}: lining {ctx.lining}, {len(results)} cycle(s); geometry/lining from "
              f"{ctx.source}; damping {ctx.damping:g} N*m*s/rad")
        print(table([[getattr(r, c) for c in COLUMNS] for r in results], HEADS))
        print()
    if len(reports) > 1:
        keys = ("lining", "cycles", "mean_ratio", "judder_cycles", "mean_slope",
                "unstable_cycles", "mean_vc", "max_pn", "max_temperature_rise")
        heads = ("bag", "lining", "cycles", "mean Ts/Td", "judder", "mean dmu/dVx", "unstable",
                 "mean Vc", "max pn/p", "max dT_s K")
        rows = [[b.name] + [summary(c, r)[k] for k in keys] for b, c, r, _ in reports]
        print(table(rows, heads))
    return 0
