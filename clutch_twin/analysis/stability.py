"""``clutch-twin analyze stability BAG``: 6-DoF friction-induced stability along a dry-clutch engagement.

The torsional run (a bag) supplies, for clutch ``<k>``:

* ``sensors/clamp_load/<k>`` (geometry_msgs/WrenchStamped): clamp load ``W = force.z`` [N];
* ``truth/joint_states``, joint ``<k>``: slip speed ``velocity`` [rad/s] and
  friction torque ``effort`` [N·m], so ``mu = T/(n*W*r_eff)``.

``dmu/dv`` comes from the disc's friction table (:mod:`clutch_twin.physics.dry_friction`)
at the sliding speed ``|slip|*r_eff`` and ``W``.  The engagement runs from the
kiss point (first ``W > kiss_load``) to lock-up (first ``|slip| <= lock_threshold``
after it); the signals are resampled on a grid of ``rate`` steps per second
(>= 1000) over the engagement plus ``tail`` s, the eigenproblem of
:mod:`clutch_twin.analysis.six_dof` is solved at every step in one batch, the
modes are followed through the steps, and the 6-DoF model is integrated in time
for the wavelet transform of the disc's radial motion.

Wavelet: an analytic Morlet by FFT in numpy (:func:`six_dof.morlet_cwt`).
``scipy.signal.cwt`` was removed in SciPy 1.15 (1.17 is installed) and
PyWavelets would be a new dependency for one transform; the FFT form is
30 lines, exact for the analytic wavelet and amplitude-calibrated (tested).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from clutch_twin.analysis import six_dof as S
from clutch_twin.physics.dry_friction import DryDiscParams
from clutch_twin.physics.params import ParamError, check_bounds

NAME = "stability"
HELP = "6-DoF friction-induced stability of a dry-clutch engagement (eigenvalues, wavelet)"

CLAMP_TOPIC = "sensors/clamp_load/{k}"
JOINTS_TOPIC = "truth/joint_states"
CLAMP_FIELD = "wrench.force.z"


@dataclass
class Signals:
    """Engagement signals on one time base: ``t`` [s], ``load`` W [N], ``slip`` [rad/s], ``torque`` [N·m]."""

    t: np.ndarray
    load: np.ndarray
    slip: np.ndarray
    torque: np.ndarray


@dataclass
class StabilityResult:
    """Outcome of :func:`analyse`; times [s] on the bag's clock, frequencies [Hz], rates [1/s]."""

    t: np.ndarray
    mu: np.ndarray
    load: np.ndarray
    slip: np.ndarray
    dmu_dv: np.ndarray
    lam: np.ndarray                 # (N, 6) tracked modes, Im >= 0
    names: list[str]
    t_kiss: float
    t_lock: float | None
    unstable: np.ndarray            # (N,) any Re(lam) > 0
    unstable_fraction: float        # of kiss .. lock-up (or .. end if it never locks)
    t_unstable_first: float | None
    t_stable_again: float | None    # from here to the end every mode is stable
    unstable_mode: str | None
    unstable_frequency: float | None
    max_growth_rate: float
    radial_t: np.ndarray = field(default=None, repr=False)      # type: ignore[assignment]
    radial_x: np.ndarray = field(default=None, repr=False)      # type: ignore[assignment]

    @property
    def frequencies(self) -> np.ndarray:
        return np.abs(self.lam.imag) / (2.0 * math.pi)

    def summary(self) -> dict[str, Any]:
        modes = []
        for j, name in enumerate(self.names):
            re = self.lam[:, j].real
            f = self.frequencies[:, j]
            i = int(np.argmax(re))
            modes.append({"mode": name, "frequency_start_hz": float(f[0]),
                          "frequency_min_hz": float(f.min()), "frequency_max_hz": float(f.max()),
                          "re_max_per_s": float(re[i]), "t_re_max_s": float(self.t[i]),
                          "unstable_fraction": float(np.mean(re > 0.0))})
        return {
            "t_kiss_s": self.t_kiss, "t_lock_s": self.t_lock,
            "engagement_s": None if self.t_lock is None else self.t_lock - self.t_kiss,
            "steps": int(len(self.t)),
            "steps_per_second": float((len(self.t) - 1) / (self.t[-1] - self.t[0])) if len(self.t) > 1 else 0.0,
            "unstable": bool(self.unstable.any()),
            "unstable_fraction": self.unstable_fraction,
            "t_unstable_first_s": self.t_unstable_first,
            "t_stable_again_s": self.t_stable_again,
            "unstable_mode": self.unstable_mode,
            "unstable_frequency_hz": self.unstable_frequency,
            "max_growth_rate_per_s": self.max_growth_rate,
            "modes": modes,
        }


def engagement_window(sig: Signals, kiss_load: float, lock_threshold: float) -> tuple[float, float | None]:
    """``(t_kiss, t_lock)`` [s]: first ``W > kiss_load``; first ``|slip| <= lock_threshold`` after it.

    A bench that held its initial state before it started (the DDS wiring holds until the
    controller starts it, so a run that starts at the kiss point records the kiss load
    meanwhile) starts the engagement at its last held sample, the start instant.
    """
    above = np.nonzero(sig.load > kiss_load)[0]
    if len(above) == 0:
        raise S.StabilityError(f"the clamp load never exceeds the kiss load {kiss_load:g} N "
                               f"(max {float(np.max(sig.load)) if len(sig.load) else 0.0:g} N): no engagement")
    moved = np.nonzero((sig.slip != sig.slip[0]) | (sig.torque != sig.torque[0]))[0]
    last_held = int(moved[0]) - 1 if len(moved) else len(sig.slip) - 1
    i0 = max(int(above[0]), last_held)
    locked = np.nonzero(np.abs(sig.slip[i0:]) <= lock_threshold)[0]
    t_lock = float(sig.t[i0 + int(locked[0])]) if len(locked) else None
    return float(sig.t[i0]), t_lock


def analyse(sig: Signals, model: S.SixDofParams | None = None, disc: DryDiscParams | None = None, *,
            rate: float = 2000.0, kiss_load: float = 35.0, lock_threshold: float = 0.1,
            tail: float = 0.1, simulate: bool = True, substeps: int = 5,
            force_rms: float = 1.0, seed: int = 0) -> StabilityResult:
    """Stability of the engagement in ``sig`` (module doc); ``rate`` [steps/s] >= 1000."""
    model = model or S.SixDofParams()
    disc = disc or DryDiscParams(faces=model.faces, r_outer=model.r_outer, r_inner=model.r_inner)
    check_bounds(model)
    check_bounds(disc)
    if not rate >= 1000.0:
        raise S.StabilityError(f"rate must be >= 1000 steps per second, got {rate:g}")
    if len(sig.t) < 2:
        raise S.StabilityError("need at least two samples of clamp load and slip")
    t_kiss, t_lock = engagement_window(sig, kiss_load, lock_threshold)
    t_end = min(float(sig.t[-1]), (t_lock if t_lock is not None else float(sig.t[-1])) + tail)
    n = max(int(math.floor((t_end - t_kiss) * rate + 1e-9)) + 1, 2)
    t = t_kiss + np.arange(n) / rate
    load = np.interp(t, sig.t, sig.load)
    slip = np.interp(t, sig.t, sig.slip)
    torque = np.interp(t, sig.t, sig.torque)
    slip = np.where(np.abs(slip) <= lock_threshold, 0.0, slip)
    if t_lock is not None:
        slip = np.where(t >= t_lock, 0.0, slip)
    r_eff = disc.r_eff
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.where(load > 1.0, np.abs(torque) / (disc.faces * load * r_eff), 0.0)
    _, dmu = disc.table().evaluate(np.abs(slip) * r_eff, load)
    M, C, K = S.system_matrices(model, mu, load, slip, dmu, lock_threshold=0.0)
    lam_all, vec = S.eigen(M, C, K)
    lam, shapes = S.track_modes(lam_all, vec)
    # name the tracked modes by matching their first-step shapes to the friction-free modes
    M0, C0, K0 = S.system_matrices(model, [0.0], [0.0], [0.0], [0.0])
    ref_shapes = S.track_modes(*S.eigen(M0, C0, K0))[1][0]
    names = _names_by_shape(ref_shapes, shapes[0], S.mode_labels(M0, ref_shapes))
    re_max = lam_all.real.max(axis=1)
    unstable = re_max > 0.0
    t_stop = t_lock if t_lock is not None else float(t[-1])
    in_eng = (t >= t_kiss) & (t < t_stop)
    fraction = float(np.mean(unstable[in_eng])) if in_eng.any() else 0.0
    first = float(t[np.argmax(unstable)]) if unstable.any() else None
    again = None
    if unstable.any():
        last = int(np.nonzero(unstable)[0][-1])
        again = float(t[last + 1]) if last + 1 < len(t) else None
    mode = freq = None
    if unstable.any():
        i, j = np.unravel_index(int(np.argmax(lam.real)), lam.shape)
        mode, freq = names[j], float(abs(lam[i, j].imag) / (2.0 * math.pi))
    res = StabilityResult(t, mu, load, slip, dmu, lam, names, t_kiss, t_lock, unstable, fraction,
                          first, again, mode, freq, float(lam.real.max()))
    if simulate:
        q0 = np.zeros(6)
        q0[S.X_CD] = 1e-6
        q = S.simulate(M, C, K, 1.0 / rate, substeps, q0, force_rms=force_rms, seed=seed)
        res.radial_t = t[0] + np.arange(len(q)) / (rate * substeps)
        res.radial_x = q[:, S.X_CD]
    return res


def _names_by_shape(ref_shapes: np.ndarray, shapes: np.ndarray, ref_names: list[str]) -> list[str]:
    from scipy.optimize import linear_sum_assignment

    _, cols = linear_sum_assignment(-np.abs(ref_shapes.T @ shapes))
    names = [""] * shapes.shape[1]
    for r, c in enumerate(cols):
        names[c] = ref_names[r]
    return names


# --------------------------------------------------------------------------- bag and model files

def read_signals(bag: str | Path, clutch: str | None = None) -> tuple[Signals, str]:
    """Clamp load, slip and friction torque of ``clutch`` (found from the topics if None)."""
    from clutch_twin.bag.info import bag_info
    from clutch_twin.bag.reader import joint, read_topics

    if clutch is None:
        found = sorted(t.name.rsplit("/", 1)[-1] for t in bag_info(bag).topics
                       if "/sensors/clamp_load/" in "/" + t.name.lstrip("/"))
        if len(found) != 1:
            raise S.StabilityError(f"{bag}: cannot tell the clutch: {len(found)} "
                                   f"sensors/clamp_load/<k> topics ({', '.join(found) or 'none'}); "
                                   "give --clutch")
        clutch = found[0]
    clamp_topic = CLAMP_TOPIC.format(k=clutch)
    data = read_topics(bag, [clamp_topic, JOINTS_TOPIC])
    clamp = data[clamp_topic]
    if CLAMP_FIELD not in clamp.fields:
        raise S.StabilityError(f"{bag}: {clamp_topic} ({clamp.msgtype}) has no {CLAMP_FIELD}")
    js = data[JOINTS_TOPIC]
    slip = joint(js, clutch, "velocity")
    torque = joint(js, clutch, "effort")
    ok = np.isfinite(slip) & np.isfinite(torque)
    t_js = js.t[ok]
    load = np.interp(t_js, clamp.t, np.asarray(clamp.fields[CLAMP_FIELD], dtype=float))
    return Signals(t_js, load, slip[ok], torque[ok]), clutch


def _dataclass_from(cls: type, data: Any, file: str, key: str) -> Any:
    if data is None:
        return cls()
    if not isinstance(data, dict):
        raise S.StabilityError(f"{file}: {key}: expected a mapping")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise S.StabilityError(f"{file}: {key}.{unknown[0]}: unknown parameter (allowed: "
                               f"{', '.join(sorted(names))})")
    obj = cls(**data)
    try:
        check_bounds(obj)
    except ParamError as exc:
        raise S.StabilityError(f"{file}: {key}.{exc.key}: {exc.reason}") from None
    return obj


def load_model(path: str | Path) -> tuple[S.SixDofParams, DryDiscParams | None]:
    """``stability:`` (6-DoF parameters) and optional ``disc:`` (dry disc) sections of a YAML file."""
    from clutch_twin.config import ConfigError, read_yaml_file

    try:
        data = read_yaml_file(path)
    except ConfigError as exc:
        raise S.StabilityError(str(exc)) from None
    if not isinstance(data, dict):
        raise S.StabilityError(f"{path}: <top level>: expected a mapping with stability: / disc:")
    unknown = sorted(set(data) - {"stability", "disc"})
    if unknown:
        raise S.StabilityError(f"{path}: {unknown[0]}: unknown section (allowed: stability, disc)")
    model = _dataclass_from(S.SixDofParams, data.get("stability"), str(path), "stability")
    disc = _dataclass_from(DryDiscParams, data["disc"], str(path), "disc") if "disc" in data else None
    return model, disc


def disc_from_config(path: str, clutch: str) -> DryDiscParams:
    """The ``dry_disc`` parameters of element ``clutch`` in the bench params file ``path``."""
    from clutch_twin.bench.config_model import load_bench_config
    from clutch_twin.config import ConfigError

    try:
        cfg = load_bench_config(path)
    except ConfigError as exc:
        raise S.StabilityError(str(exc)) from None
    f = cfg.network.friction(clutch)
    if f is None or not isinstance(f.params, DryDiscParams):
        raise S.StabilityError(f"{path}: clutch_plant.{clutch}: not a dry_disc element of this bench")
    return f.params


# --------------------------------------------------------------------------- output

def format_result(res: StabilityResult, clutch: str) -> str:
    s = res.summary()
    lines = [f"stability of clutch {clutch}: {s['steps']} steps ({s['steps_per_second']:.0f}/s) "
             f"from kiss point {res.t_kiss:.3f} s to "
             + (f"lock-up {res.t_lock:.3f} s" if res.t_lock is not None else "end (no lock-up)")]
    if res.unstable.any():
        again = (f"{res.t_stable_again:.3f} s" if res.t_stable_again is not None
                 else "not within the analysed window")
        lines.append(f"  UNSTABLE {100 * res.unstable_fraction:.1f} % of the engagement: from "
                     f"{res.t_unstable_first:.3f} s, stable again at {again}")
        lines.append(f"  unstable mode: {res.unstable_mode} at {res.unstable_frequency:.1f} Hz, "
                     f"max growth rate {res.max_growth_rate:.2f} 1/s")
    else:
        lines.append(f"  stable throughout (max Re(lambda) {res.max_growth_rate:.3g} 1/s)")
    lines.append(f"  {'mode':24s} {'f start':>9s} {'f min':>9s} {'f max':>9s} {'max Re':>9s} {'at':>8s}")
    for m in s["modes"]:
        lines.append(f"  {m['mode']:24s} {m['frequency_start_hz']:8.1f}Hz {m['frequency_min_hz']:8.1f}Hz "
                     f"{m['frequency_max_hz']:8.1f}Hz {m['re_max_per_s']:8.2f}/s {m['t_re_max_s']:7.3f}s")
    return "\n".join(lines)


def write_modes_csv(res: StabilityResult, path: Path) -> None:
    """Re(lambda) [1/s] and frequency [Hz] of every mode vs time, with mu, W, slip."""
    cols = ["t_s", "mu", "clamp_load_N", "slip_rad_s", "dmu_dv_s_m"]
    data = [res.t, res.mu, res.load, res.slip, res.dmu_dv]
    for j, name in enumerate(res.names):
        tag = name.replace(" ", "_").replace("-", "_")
        cols += [f"re_{tag}_per_s", f"f_{tag}_hz"]
        data += [res.lam[:, j].real, res.frequencies[:, j]]
    np.savetxt(path, np.column_stack(data), delimiter=",", header=",".join(cols), comments="",
               fmt="%.6g")


def plot_result(res: StabilityResult, out: Path, clutch: str) -> list[Path]:
    """``eigen_real.png`` (Re and frequency of every mode) and ``cwt_radial.png``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    files = []
    t = res.t - res.t_kiss
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(9, 9), sharex=True,
                                        gridspec_kw={"height_ratios": [3, 2, 1.4]})
    for j, name in enumerate(res.names):
        ax1.plot(t, res.lam[:, j].real, label=name, lw=1.4)
        ax2.plot(t, res.frequencies[:, j], lw=1.4)
    ax1.axhline(0.0, color="k", lw=0.8)
    for ax in (ax1, ax2, ax3):
        _shade_unstable(ax, t, res.unstable)
        if res.t_lock is not None:
            ax.axvline(res.t_lock - res.t_kiss, color="k", ls="--", lw=0.8)
    ax1.set_ylabel("Re(λ) [1/s]")
    ax1.set_title(f"6-DoF stability, clutch {clutch}: eigenvalue real parts (shaded: unstable; "
                  "dashed: lock-up)", fontsize=10)
    ax1.legend(fontsize=8, ncol=3, loc="lower left")
    ax1.grid(alpha=0.3)
    ax2.set_ylabel("frequency [Hz]")
    ax2.grid(alpha=0.3)
    ax3.plot(t, res.load / 1000.0, color="tab:red", label="clamp load W [kN]")
    ax3.plot(t, res.mu * 10.0, color="tab:green", label="10 × μ")
    ax3.plot(t, np.abs(res.slip) * 30 / math.pi / 1000.0, color="tab:blue", label="|slip| [1000 r/min]")
    ax3.set_xlabel("time after kiss point [s]")
    ax3.legend(fontsize=8, ncol=3, loc="upper right")
    ax3.grid(alpha=0.3)
    fig.tight_layout()
    files.append(out / "eigen_real.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    if res.radial_x is not None:
        fs = 1.0 / (res.radial_t[1] - res.radial_t[0])
        freqs = np.geomspace(50.0, min(1500.0, 0.4 * fs), 140)
        amp = S.morlet_cwt(res.radial_x, fs, freqs)
        tr = res.radial_t - res.t_kiss
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 7), sharex=True, layout="constrained",
                                     gridspec_kw={"height_ratios": [1, 2.2]})
        a1.plot(tr, res.radial_x * 1e6, lw=0.6)
        a1.set_ylabel("x_cd [µm]")
        a1.set_title("disc radial motion, 6-DoF time simulation (1 µm initial offset + 1 N rms "
                     "roughness force)", fontsize=10)
        a1.grid(alpha=0.3)
        step = max(1, int(round(fs / 2000.0)))          # draw the scalogram at ~2 kHz
        mesh = a2.pcolormesh(tr[::step], freqs, np.log10(amp[:, ::step] * 1e6 + 1e-6),
                             shading="auto", cmap="viridis")
        a2.set_yscale("log")
        a2.set_ylabel("frequency [Hz]")
        a2.set_xlabel("time after kiss point [s]")
        a2.set_title("Morlet CWT of x_cd: log10 amplitude [µm]", fontsize=10)
        fig.colorbar(mesh, ax=[a1, a2], pad=0.01, fraction=0.04)
        for ax in (a1, a2):
            if res.t_lock is not None:
                ax.axvline(res.t_lock - res.t_kiss, color="w" if ax is a2 else "k", ls="--", lw=0.8)
        files.append(out / "cwt_radial.png")
        fig.savefig(files[-1], dpi=110)
        plt.close(fig)
    return files


def _shade_unstable(ax: Any, t: np.ndarray, unstable: np.ndarray) -> None:
    if not unstable.any():
        return
    edges = np.diff(np.concatenate([[0], unstable.astype(int), [0]]))
    for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]):
        ax.axvspan(t[a], t[min(b, len(t) - 1)], color="tab:red", alpha=0.08, lw=0)


def tilt_report(csv_path: Path) -> tuple[S.TiltFit, str]:
    phi, moment = S.read_tilt_csv(csv_path)
    fit = S.fit_tilt_stiffness(phi, moment)
    return fit, (f"tilt stiffness from {csv_path} ({len(phi)} points): k1 = {fit.k1:.1f} N·m/rad, "
                 f"k3 = {fit.k3:.4g} N·m/rad³, rms {fit.rms:.3f} N·m, R² {fit.r2:.5f}")


# --------------------------------------------------------------------------- CLI

def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="bag of a dry-clutch engagement (sensors/clamp_load/<k>, truth/joint_states)")
    p.add_argument("--clutch", help="clutch name <k> (default: the one sensors/clamp_load/<k> topic)")
    p.add_argument("--model", help="YAML with stability: (6-DoF parameters) and disc: (dry disc "
                   "radii, faces, friction table) sections; default: the [ASSUMED] defaults")
    p.add_argument("--config", help="bench params file of the run (e.g. config/dry_clutch_rig.yaml): "
                   "the clutch's dry_disc radii, faces and friction table (instead of --model disc:)")
    p.add_argument("--tilt-csv", help="tilt-test CSV (load_N, lever_m, angle_deg): fit "
                   "M = k1*phi + k3*phi^3 and use k1 as the disc tilt stiffness")
    p.add_argument("--rate", type=float, default=2000.0, help="analysis steps per second (>= 1000)")
    p.add_argument("--kiss-load", type=float, default=35.0, help="clamp load marking the kiss point [N]")
    p.add_argument("--lock-threshold", type=float, default=0.1, help="|slip| counted as locked [rad/s]")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--plot", metavar="DIR", help="write eigen_real.png, cwt_radial.png and modes.csv here")


def run(args: argparse.Namespace) -> int:
    try:
        model, disc = load_model(args.model) if args.model else (S.SixDofParams(), None)
        tilt_text = None
        if args.tilt_csv:
            fit, tilt_text = tilt_report(Path(args.tilt_csv))
            model = dataclasses.replace(model, k_ct=max(fit.k1, 0.0))
        sig, clutch = read_signals(args.bag, args.clutch)
        if args.config:
            disc = disc_from_config(args.config, clutch)
        res = analyse(sig, model, disc, rate=args.rate, kiss_load=args.kiss_load,
                      lock_threshold=args.lock_threshold, simulate=bool(args.plot))
        files: list[Path] = []
        if args.plot:
            out = Path(args.plot)
            files = plot_result(res, out, clutch)
            write_modes_csv(res, out / "modes.csv")
            files.append(out / "modes.csv")
    except S.StabilityError as exc:
        print(f"clutch-twin analyze stability: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        s = res.summary()
        s["clutch"] = clutch
        if tilt_text:
            s["tilt_k1_n_m_per_rad"], s["tilt_k3_n_m_per_rad3"] = fit.k1, fit.k3
        s["files"] = [str(f) for f in files]
        print(json.dumps(s, indent=2))
    else:
        if tilt_text:
            print(tilt_text)
        print(format_result(res, clutch))
        for f in files:
            print(f"  wrote {f}")
    return 0
