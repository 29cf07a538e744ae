"""PNG plots of ``clutch-twin analyze judder`` (per cycle, over cycles, across bags)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from clutch_twin.analysis.judder_indicators import JUDDER_LIMIT

RPM = 30.0 / math.pi
MAX_POINTS = 4000


def _plt() -> Any:
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    return plt


def _thin(*arrays: np.ndarray) -> list[np.ndarray]:
    n = len(arrays[0])
    step = max(1, n // MAX_POINTS)
    return [a[::step] for a in arrays]


def cycle_plot(path: Path, ctx: Any, res: Any, tr: Any) -> None:
    """Six panels of one cycle: speeds, torque, Vx, mu(Vx), |pn/p|, surface temperature rise."""
    plt = _plt()
    t = tr.t - tr.t[0]
    fig, ax = plt.subplots(2, 3, figsize=(15, 8))
    tt, drive, spider, drum = _thin(t, tr.drive, tr.spider, tr.drum)
    a = ax[0, 0]
    a.plot(tt, drive * RPM, label="drive motor")
    a.plot(tt, spider * RPM, label="spider (shoes)")
    a.plot(tt, drum * RPM, label="drum")
    a.set(xlabel="time in cycle [s]", ylabel="speed [r/min]", title="speeds")
    a.legend(fontsize=8)
    a = ax[0, 1]
    tt, tq = _thin(t, tr.torque)
    a.plot(tt, tq, lw=0.7, color="k")
    a.plot([res.ts_time_rel], [res.ts], "rv", label=f"Ts = {res.ts:.2f} N m")
    a.axvspan(res.td_start_rel, res.td_start_rel + res.td_window, color="tab:green", alpha=0.2,
              label=f"Td = {res.td:.2f} N m")
    a.set(xlabel="time in cycle [s]", ylabel="clutch torque [N m]",
          title=f"torque: Ts/Td = {res.ratio:.3f} ({res.judder_class}, limit {JUDDER_LIMIT})")
    a.legend(fontsize=8)
    a = ax[0, 2]
    tt, vx = _thin(t, tr.vx)
    a.plot(tt, vx, color="tab:purple")
    a.axhline(res.vc, color="r", ls="--", lw=0.8, label=f"Vc = {res.vc:.3g} m/s")
    a.set(xlabel="time in cycle [s]", ylabel="sliding velocity Vx [m/s]", title="Vx = r*slip")
    a.legend(fontsize=8)
    a = ax[1, 0]
    ok = np.isfinite(tr.mu)
    vx_ok, mu_ok = _thin(tr.vx[ok], tr.mu[ok]) if ok.any() else (np.array([]), np.array([]))
    a.plot(vx_ok, mu_ok, ".", ms=1.5, color="tab:blue", label="mu from torque")
    slope, icpt = tr.fit
    if math.isfinite(slope):
        v = np.linspace(0.0, res.fit_velocity, 20)
        a.plot(v, icpt + slope * v, "r-", lw=2, label=f"fit dmu/dVx = {slope:.4f} s/m")
    a.set(xlabel="Vx [m/s]", ylabel="mu [-]", title="friction coefficient vs sliding velocity")
    a.legend(fontsize=8)
    a = ax[1, 1]
    tt, pn = _thin(t, np.abs(tr.pn))
    a.semilogy(tt, pn, color="tab:orange")
    if math.isfinite(res.pn_max):
        a.semilogy([res.pn_max_time], [res.pn_max], "rv",
                   label=f"max {res.pn_max:.3g} at {res.pn_max_time:.3f} s")
        a.legend(fontsize=8)
    a.set(xlabel="time in cycle [s]", ylabel="|pn/p| [-]", title="pressure undulation ratio")
    a = ax[1, 2]
    tt, rise = _thin(t, tr.rise)
    a.plot(tt, rise, color="tab:red")
    a.set(xlabel="time in cycle [s]", ylabel="surface temperature rise [K]",
          title="lining surface dT (1-D Duhamel surrogate)")
    fig.suptitle(f"cycle {res.cycle} (lining {ctx.lining}), starts at {res.t_start:.2f} s")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def spectrum_plot(path: Path, res: Any, tr: Any, f_max: float) -> None:
    """Accelerometer amplitude spectra of one cycle with the defect lines marked."""
    plt = _plt()
    fig, ax = plt.subplots(len(tr.spectra), 1, figsize=(11, 3.2 * len(tr.spectra)),
                           squeeze=False)
    for a, (name, (f, amp)) in zip(ax[:, 0], tr.spectra.items()):
        sel = f <= f_max
        a.semilogy(f[sel], amp[sel], lw=0.8, label=name)
        for k, d in enumerate(tr.lines):
            a.axvline(d.f, color="r", ls="--", lw=0.7)
            a.text(d.f, a.get_ylim()[1], d.label, rotation=90, va="top", ha="right", fontsize=7,
                   color="r")
        a.set(xlabel="frequency [Hz]", ylabel="ASD [m/s^2/sqrt(Hz)]",
              title=f"{name}: peak {res.accel_peak_hz.get(name, float('nan')):.1f} Hz, "
                    f"RMS {res.accel_rms.get(name, float('nan')):.3g} m/s^2")
        a.legend(fontsize=8, loc="upper right")
    fig.suptitle(f"cycle {res.cycle}: accelerometer spectra, defect lines f = +-m fd + n ffl")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def summary_plot(path: Path, ctx: Any, results: Sequence[Any]) -> None:
    """Indicators over the cycles of one bag."""
    plt = _plt()
    c = np.array([r.cycle for r in results])
    fig, ax = plt.subplots(2, 2, figsize=(12, 7))
    a = ax[0, 0]
    a.plot(c, [r.ratio for r in results], "o-")
    a.axhline(JUDDER_LIMIT, color="r", ls="--", label=f"judder limit {JUDDER_LIMIT}")
    a.set(xlabel="cycle", ylabel="Ts/Td", title="Ts/Td")
    a.legend(fontsize=8)
    a = ax[0, 1]
    a.plot(c, [r.slope for r in results], "o-", label="dmu/dVx (fit)")
    a.plot(c, [r.critical_slope for r in results], "r--", label="-C/Fn (criterion)")
    a.set(xlabel="cycle", ylabel="slope [s/m]", title="low-speed friction slope")
    a.legend(fontsize=8)
    a = ax[1, 0]
    a.semilogy(c, [r.pn_max for r in results], "o-")
    a.set(xlabel="cycle", ylabel="max |pn/p|", title="pressure undulation peak")
    a = ax[1, 1]
    a.plot(c, [r.temperature_rise for r in results], "o-", label="lining surface (1-D)")
    a.plot(c, [r.flash_temperature for r in results], "^-",
           label="drum trailing edge (moving source)")
    if any(math.isfinite(r.ir_rise) for r in results):
        a.plot(c, [r.ir_rise for r in results], "s-", label="drum IR reading")
    a.set(xlabel="cycle", ylabel="temperature rise [K]", title="temperature rise per cycle")
    a.legend(fontsize=8)
    from matplotlib.ticker import MaxNLocator
    for a in ax.flat:
        a.xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.suptitle(f"judder indicators over {len(results)} cycles, lining {ctx.lining}")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def write_plots(directory: Path, ctx: Any, results: Sequence[Any], traces: Sequence[Any],
                every: int, f_max: float = 500.0, fit_velocity: float = 1.0,
                td_window: float = 1.0) -> list[Path]:
    """Per-cycle plots (cycle 1 and every ``every``-th) and the summary; returns the files."""
    directory.mkdir(parents=True, exist_ok=True)
    out = []
    for res, tr in zip(results, traces):
        if not (res.cycle == 1 or (every > 0 and (res.cycle - 1) % every == 0)
                or res.cycle == len(results)):
            continue
        view = _View(res, tr, fit_velocity, td_window)
        p = directory / f"cycle_{res.cycle:03d}.png"
        cycle_plot(p, ctx, view, tr)
        out.append(p)
        if tr.spectra:
            p = directory / f"spectrum_{res.cycle:03d}.png"
            spectrum_plot(p, res, tr, f_max)
            out.append(p)
    p = directory / "summary.png"
    summary_plot(p, ctx, results)
    out.append(p)
    return out


class _View:
    """A cycle result with the times the plots need relative to the cycle start."""

    def __init__(self, res: Any, tr: Any, fit_velocity: float, td_window: float) -> None:
        self.__dict__.update(vars(res))
        self.ts_time_rel = res.ts_time
        self.td_start_rel = res.td_start
        self.td_window = td_window
        self.fit_velocity = fit_velocity


def comparison_plot(directory: Path, rows: Sequence[tuple[str, dict[str, Any], Sequence[Any]]]
                    ) -> Path:
    """One bar per bag (lining): mean Ts/Td, mean dmu/dVx, max pn/p, max temperature rise."""
    plt = _plt()
    directory.mkdir(parents=True, exist_ok=True)
    labels = [f"{s['lining']}" for _, s, _ in rows]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(2, 2, figsize=(13, 7))
    for a, key, title in ((ax[0, 0], "mean_ratio", "mean Ts/Td"),
                          (ax[0, 1], "mean_slope", "mean dmu/dVx [s/m]"),
                          (ax[1, 0], "max_pn", "max |pn/p|"),
                          (ax[1, 1], "max_temperature_rise", "max surface dT [K]")):
        a.bar(x, [s[key] for _, s, _ in rows])
        a.set_xticks(x, labels)
        a.set(xlabel="lining code", title=title)
        if key == "mean_ratio":
            a.axhline(JUDDER_LIMIT, color="r", ls="--")
        if key == "max_pn":
            a.set_yscale("log")
    fig.suptitle("lining comparison")
    fig.tight_layout()
    p = directory / "comparison.png"
    fig.savefig(p, dpi=80)
    plt.close(fig)
    return p
