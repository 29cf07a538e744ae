"""Render a :class:`~clutch_twin.plot.panels.FigureData` as one interactive HTML page (plotly).

Why plotly: its subplots share one time axis, so a box zoom or pan on any
panel moves all of them (what a test engineer does to look at a 50 ms torque
phase in a 60 s record), hovering shows the values of every trace at that
instant, and ``include_plotlyjs=True`` writes the whole plotly.js bundle into
the page (about 4.7 MB): the file opens offline, from a USB stick or a mail,
with no CDN and no server.  Traces are reduced to the same min/max envelope
as the PNG (:func:`clutch_twin.plot.static.envelope`), so peaks survive and
the page stays responsive.
"""
from __future__ import annotations

from pathlib import Path

from clutch_twin.plot.panels import FigureData
from clutch_twin.plot.phases import PHASES
from clutch_twin.plot.static import PHASE_COLOURS, envelope

_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
            "#7f7f7f", "#bcbd22", "#17becf")


def render_html(fig_data: FigureData, out: str | Path) -> Path:
    """Write the self-contained page to ``out`` and return its path."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    out = Path(out)
    panels = fig_data.panels
    has_strip = bool(fig_data.steps or fig_data.phases)
    n_rows = len(panels) + (1 if has_strip else 0)
    strip_rows = (1 if fig_data.steps else 0) + len(fig_data.phases)
    heights = ([0.25 + 0.15 * strip_rows] if has_strip else []) + [1.0] * len(panels)
    specs = [[{"secondary_y": False}]] * (1 if has_strip else 0) + [
        [{"secondary_y": any(tr.right for tr in p.traces)}] for p in panels]
    fig = make_subplots(rows=n_rows, cols=1, shared_xaxes=True, vertical_spacing=0.012,
                        row_heights=heights, specs=specs)
    first = 2 if has_strip else 1
    if has_strip:
        rows = (["program"] if fig_data.steps else []) + [f"{k} phases" for k in fig_data.phases]
        for i, band in enumerate(fig_data.steps):
            fig.add_trace(go.Bar(x=[band.t1 - band.t0], base=[band.t0], y=["program"],
                                 orientation="h", marker_color=("#d9d9d9", "#bdbdbd")[i % 2],
                                 text=[band.label], textposition="inside", insidetextanchor="middle",
                                 hovertemplate=f"{band.label}<br>%{{base:.3f}} s … "
                                               f"{band.t1:.3f} s<extra></extra>",
                                 showlegend=False), row=1, col=1)
        seen: set[str] = set()
        for k, bands in fig_data.phases.items():
            for band in bands:
                fig.add_trace(go.Bar(
                    x=[band.t1 - band.t0], base=[band.t0], y=[f"{k} phases"], orientation="h",
                    marker_color=PHASE_COLOURS.get(band.label, "#cccccc"), name=band.label,
                    legendgroup=band.label, showlegend=band.label not in seen,
                    hovertemplate=f"{k} {band.label}<br>{band.t0:.3f} s … {band.t1:.3f} s"
                                  "<extra></extra>"), row=1, col=1)
                seen.add(band.label)
        fig.update_yaxes(categoryorder="array", categoryarray=list(reversed(rows)), row=1, col=1)
    for i, band in enumerate(fig_data.steps):
        if i % 2 == 0:
            fig.add_vrect(x0=band.t0, x1=band.t1, fillcolor="#eeeeee", opacity=0.6, line_width=0,
                          layer="below", row="all", col=1)
    for r, panel in enumerate(panels, start=first):
        keys: dict[str, str] = {}
        for tr in panel.traces:
            colour = keys.setdefault(tr.key or tr.label, _PALETTE[len(keys) % len(_PALETTE)])
            t, y = envelope(tr.t, tr.y)
            dash = "dash" if tr.dashed else ("dashdot" if tr.right else "solid")
            fig.add_trace(go.Scatter(x=t, y=y, mode="lines", name=f"{panel.title}: {tr.label}",
                                     line={"color": colour, "width": 1.2, "dash": dash},
                                     legendgroup=panel.key),
                          row=r, col=1, secondary_y=tr.right if specs[r - 1][0]["secondary_y"]
                          else None)
        fig.update_yaxes(title_text=f"{panel.title} [{panel.unit}]", row=r, col=1,
                         title_font={"size": 11}, secondary_y=False)
        if specs[r - 1][0]["secondary_y"]:
            fig.update_yaxes(title_text=panel.right_unit or "", range=[-0.05, 1.15], tickvals=[0, 0.5, 1], row=r,
                             col=1, secondary_y=True, title_font={"size": 11})
    fig.update_xaxes(title_text="time from bag start [s]", row=n_rows, col=1)
    fig.update_layout(title={"text": fig_data.title, "x": 0.01}, height=220 * len(panels) + 250,
                      barmode="overlay", hovermode="x unified", template="plotly_white",
                      legend={"font": {"size": 10}, "groupclick": "toggleitem",
                              "traceorder": "grouped"},
                      margin={"l": 70, "r": 40, "t": 50, "b": 40})
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.write_html(str(out), include_plotlyjs=True, full_html=True,
                   config={"displaylogo": False, "scrollZoom": True})
    return out


__all__ = ["render_html", "PHASES"]
