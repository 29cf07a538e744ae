"""Comparison reports: one PNG per signal, an index.md with the metrics, JSON and text tables.

``write_report(result, dir)`` draws, for every compared signal, the reference
and the (aligned) candidate over each other and their residual below, on the
reference time base, with the signal's unit; ``index.md`` holds the metrics
table with pass/fail per signal, the clutch metrics per pack and the notes.
``write_json(result, file)`` dumps :meth:`CompareResult.to_dict`.
Matplotlib runs on the Agg backend (no display needed).
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

from clutch_twin.bag.compare import CompareResult, SignalResult


class ReportError(OSError):
    """A report or JSON file cannot be written; names the path."""


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return f"{v:.{digits}g}"
    return str(v)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "signal"


def alignment_line(result: CompareResult) -> str:
    """One line describing the alignment offset found."""
    if result.align_method == "none":
        return f"alignment: none (offset 0 s, {result.time_base} time base)"
    extra = f", score {result.align_score:.4f}" if result.align_score is not None else ""
    limit = " [at search limit]" if result.align_at_limit else ""
    return (f"alignment: {result.align_method} on {result.align_signal}: offset "
            f"{result.offset:+.6f} s (candidate_time + offset = reference_time{extra}, "
            f"{result.time_base} time base){limit}")


_COLUMNS = ("signal", "unit", "rmse", "nrmse", "max_abs", "wrms", "gain", "peak_ref", "peak_cand",
            "peak_dt[s]", "result")


def _signal_row(s: SignalResult) -> list[str]:
    m = s.metrics
    failed = [c.metric for c in s.checks if not c.passed]
    verdict = "pass" if s.passed else "FAIL (" + ", ".join(failed) + ")"
    if not s.checks:
        verdict = "(no limits)"
    return [s.spec.name, s.spec.unit, _fmt(m.rmse), _fmt(m.nrmse), _fmt(m.max_abs), _fmt(m.wrms),
            _fmt(m.gain, 5), _fmt(m.peak_ref), _fmt(m.peak_cand), _fmt(m.peak_time_error), verdict]


def _clutch_rows(result: CompareResult) -> list[list[str]]:
    rows = []
    for p in result.packs:
        for m in p.metrics:
            verdict = "–" if m.check is None else ("pass" if m.check.passed else "FAIL")
            limit = "" if m.check is None else _fmt(m.check.limit)
            rows.append([p.pack, m.name, m.unit, _fmt(m.ref), _fmt(m.cand), _fmt(m.diff),
                         _fmt(m.rel_diff), limit, verdict])
    return rows


_CLUTCH_COLUMNS = ("pack", "metric", "unit", "reference", "candidate", "difference", "relative",
                   "limit", "result")


def text_table(result: CompareResult) -> str:
    """Plain-text metrics tables for the terminal."""
    def table(head: tuple[str, ...], rows: list[list[str]]) -> list[str]:
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
        line = "  ".join(h.ljust(w) for h, w in zip(head, widths))
        out = [line, "  ".join("-" * w for w in widths)]
        out += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
        return out

    lines = table(_COLUMNS, [_signal_row(s) for s in result.signals])
    crows = _clutch_rows(result)
    if crows:
        lines += [""] + table(_CLUTCH_COLUMNS, crows)
    for note in result.notes:
        lines.append(f"note: {note}")
    lines.append("result: " + ("PASS" if result.passed else "FAIL"))
    return "\n".join(lines)


def _md_table(head: tuple[str, ...], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    out += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows]
    return out


def _plot(s: SignalResult, path: Path, offset: float) -> None:
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, (ax, axr) = plt.subplots(2, 1, sharex=True, figsize=(9.0, 6.0),
                                  gridspec_kw={"height_ratios": [2.0, 1.0]})
    try:
        unit = f" [{s.spec.unit}]" if s.spec.unit and s.spec.unit != "-" else ""
        ax.plot(s.t, s.ref, label="reference", linewidth=1.2)
        ax.plot(s.t, s.cand, label=f"candidate (offset {offset:+.4f} s)", linewidth=1.0,
                linestyle="--")
        ax.set_ylabel(f"{s.spec.name}{unit}")
        ax.legend(loc="best")
        ax.grid(True, alpha=0.3)
        verdict = "pass" if s.passed else "FAIL"
        plain = f" {s.spec.unit}" if s.spec.unit and s.spec.unit != "-" else ""
        ax.set_title(f"{s.spec.name}: {s.spec.label()} — NRMSE {_fmt(s.metrics.nrmse, 3)}, "
                     f"max |e| {_fmt(s.metrics.max_abs, 3)}{plain} ({verdict})", fontsize=10)
        axr.plot(s.t, s.cand - s.ref, color="tab:red", linewidth=0.8)
        axr.axhline(0.0, color="black", linewidth=0.5)
        axr.set_ylabel(f"candidate − reference{unit}")
        axr.set_xlabel("time [s] (reference time base)")
        axr.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)


def write_report(result: CompareResult, directory: str | Path) -> Path:
    """Write ``<name>.png`` per signal and ``index.md`` into ``directory``; returns index.md."""
    d = Path(directory)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"{d}: cannot create report directory: {exc.strerror or exc}") from None
    lines = ["# Comparison report", "",
             f"- reference: `{result.reference}`", f"- candidate: `{result.candidate}`",
             f"- spec: `{result.spec_path}`" if result.spec_path else "- spec: defaults",
             f"- {alignment_line(result)}",
             f"- result: **{'PASS' if result.passed else 'FAIL'}**", "",
             "## Signals", ""]
    lines += _md_table(_COLUMNS, [_signal_row(s) for s in result.signals])
    lines += ["", "Limits checked per signal (value ≤ limit):", ""]
    for s in result.signals:
        checks = ", ".join(f"{c.metric} {_fmt(c.value)} ≤ {_fmt(c.limit)} "
                           f"{'✓' if c.passed else '✗'}" for c in s.checks) or "none"
        tol = s.spec.tolerance
        lines.append(f"- **{s.spec.name}** (`{s.spec.label()}`, wrms weights abs_tol "
                     f"{_fmt(tol.abs_tol)}, rel_tol {_fmt(tol.rel_tol)}): {checks}")
    crows = _clutch_rows(result)
    if crows:
        lines += ["", "## Clutch metrics", ""]
        lines += [f"- pack {p.pack}: lock threshold {_fmt(p.lock_threshold)} rad/s, "
                  f"torque threshold {_fmt(p.torque_threshold)} N·m" for p in result.packs]
        lines += [""] + _md_table(_CLUTCH_COLUMNS, crows)
    if result.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in result.notes]
    lines += ["", "## Plots", ""]
    used: set[str] = set()
    try:
        for s in result.signals:
            base = _slug(s.spec.name)
            name, i = base, 1
            while name in used:
                i += 1
                name = f"{base}_{i}"
            used.add(name)
            _plot(s, d / f"{name}.png", result.offset)
            lines += [f"### {s.spec.name}", "", f"![{s.spec.name}]({name}.png)", ""]
        index = d / "index.md"
        index.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise ReportError(f"{d}: cannot write report: {exc.strerror or exc}") from None
    return index


def write_json(result: CompareResult, path: str | Path) -> None:
    """Write every metric of ``result`` as JSON to ``path``."""
    try:
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(result.to_dict(), fh, indent=2, allow_nan=False)
            fh.write("\n")
    except OSError as exc:
        raise ReportError(f"{path}: cannot write JSON: {exc.strerror or exc}") from None
