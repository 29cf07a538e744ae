"""Render a :class:`~clutch_twin.plot.panels.FigureData` with matplotlib (PNG or SVG).

Layout: a strip on top with the program steps and each pack's shift phases
as coloured bars, then the aligned panels (shared time axis) with the program
steps shaded in alternating grey.  Long traces are reduced to a min/max
envelope of :data:`MAX_POINTS` bins (every peak stays visible).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from clutch_twin.plot.panels import FigureData
from clutch_twin.plot.phases import PHASES

MAX_POINTS = 4000
"""Bins of the min/max envelope a trace is reduced to before drawing."""

PHASE_COLOURS = {"fill": "#9ecae1", "torque phase": "#fdae6b", "inertia phase": "#fb6a4a",
                 "locked": "#74c476"}
STEP_SHADES = ("#f0f0f0", "#ffffff")


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS
             ) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` reduced to min and max per bin (2 points per bin) when longer than ``max_points``."""
    n = len(t)
    if n <= max_points:
        return t, y
    bins = max_points // 2
    edges = np.linspace(0, n, bins + 1).astype(np.int64)
    tb, yb = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        seg = y[a:b]
        if not np.any(np.isfinite(seg)):
            continue
        i, j = int(np.nanargmin(seg)), int(np.nanargmax(seg))
        for k in sorted((i, j)):
            tb.append(t[a + k])
            yb.append(seg[k])
    return np.asarray(tb), np.asarray(yb)


def render(fig_data: FigureData, out: str | Path, dpi: int = 110) -> Path:
    """Write the figure to ``out`` (``.png`` or ``.svg``) and return its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    panels = fig_data.panels
    strip_rows = (1 if fig_data.steps else 0) + len(fig_data.phases)
    heights = ([0.32 * max(strip_rows, 1) + 0.25] if strip_rows else []) + [2.0] * len(panels)
    fig, axes = plt.subplots(len(heights), 1, sharex=True, figsize=(12, sum(heights) + 1.0),
                             gridspec_kw={"height_ratios": heights}, squeeze=False)
    axes = list(axes[:, 0])
    t_end = max((float(tr.t[-1]) for p in panels for tr in p.traces if len(tr.t)), default=1.0)
    if strip_rows:
        strip = axes.pop(0)
        _strip(strip, fig_data, t_end)
        strip.set_title(fig_data.title, fontsize=10, loc="left")
    else:
        axes[0].set_title(fig_data.title, fontsize=10, loc="left")
    for ax, panel in zip(axes, panels):
        for i, band in enumerate(fig_data.steps):
            ax.axvspan(band.t0, band.t1, color=STEP_SHADES[i % 2], zorder=0, lw=0)
        for edge in fig_data.steps[1:]:
            ax.axvline(edge.t0, color="#bbbbbb", lw=0.6, zorder=0.5)
        right = None
        palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        keys: dict[str, str] = {}
        for tr in panel.traces:
            colour = keys.setdefault(tr.key or tr.label, palette[len(keys) % len(palette)])
            target = ax
            if tr.right:
                right = right or ax.twinx()
                target = right
            t, y = envelope(tr.t, tr.y)
            target.plot(t, y, lw=1.0, ls="--" if tr.dashed else ("-." if tr.right else "-"),
                        color=colour, label=tr.label)
        ax.set_ylabel(f"{panel.title}\n[{panel.unit}]", fontsize=8)
        ax.grid(True, lw=0.3, alpha=0.6)
        ax.set_facecolor("none")
        handles, labels = ax.get_legend_handles_labels()
        if right is not None:
            right.set_ylabel(panel.right_unit or "", fontsize=8)
            right.set_ylim(-0.05, 1.15)
            h2, l2 = right.get_legend_handles_labels()
            handles, labels = handles + h2, labels + l2
        ax.legend(handles, labels, fontsize=7, loc="upper left", ncol=min(4, len(labels)),
                  framealpha=0.8)
        ax.tick_params(labelsize=8)
    axes[-1].set_xlabel("time from bag start [s]")
    axes[-1].set_xlim(0.0, t_end)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def _strip(ax, fig_data: FigureData, t_end: float) -> None:  # type: ignore[no-untyped-def]
    """Program steps and per-pack phases as labelled horizontal bars."""
    rows: list[str] = []
    if fig_data.steps:
        rows.append("program")
    rows += [f"{k} phases" for k in fig_data.phases]
    y = {name: len(rows) - 1 - i for i, name in enumerate(rows)}
    if fig_data.steps:
        for i, band in enumerate(fig_data.steps):
            ax.broken_barh([(band.t0, band.t1 - band.t0)], (y["program"] - 0.4, 0.8),
                           facecolors=("#d9d9d9", "#bdbdbd")[i % 2], edgecolor="white")
            wide = band.t1 - band.t0 > 0.12 * t_end
            ax.text(0.5 * (band.t0 + band.t1), y["program"],
                    band.label if wide else band.label.split(":")[0], ha="center",
                    va="center", fontsize=7, clip_on=True)
    seen = set()
    for k, bands in fig_data.phases.items():
        for band in bands:
            label = band.label if band.label not in seen else None
            seen.add(band.label)
            ax.broken_barh([(band.t0, band.t1 - band.t0)], (y[f"{k} phases"] - 0.4, 0.8),
                           facecolors=PHASE_COLOURS.get(band.label, "#cccccc"), label=label)
    ax.set_yticks(list(y.values()), list(y.keys()), fontsize=8)
    ax.set_ylim(-0.6, len(rows) - 0.4)
    if seen:
        handles, labels = ax.get_legend_handles_labels()
        order = [labels.index(p) for p in PHASES if p in labels]
        ax.legend([handles[i] for i in order], [labels[i] for i in order], fontsize=7,
                  loc="lower right", ncol=4, framealpha=0.8, bbox_to_anchor=(1.0, 1.0),
                  borderaxespad=0.2)
    ax.tick_params(labelsize=8)
