"""Result types of a comparison: per-signal checks, clutch metrics per pack, the whole."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clutch_twin.bag import metrics as mx
from clutch_twin.bag.compare.spec import SignalSpec

# --------------------------------------------------------------------------- results

@dataclass
class Check:
    """One tolerance check: ``value`` against ``limit`` (pass if ``value <= limit``)."""

    metric: str
    value: float | None
    limit: float
    passed: bool


@dataclass
class SignalResult:
    """Metrics of one signal.  ``t``/``ref``/``cand``: the common grid (reference time base)."""

    spec: SignalSpec
    metrics: mx.SignalMetrics
    checks: list[Check]
    t: np.ndarray = field(repr=False)
    ref: np.ndarray = field(repr=False)
    cand: np.ndarray = field(repr=False)
    ref_topic: str = ""
    cand_topic: str = ""

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


@dataclass
class ClutchMetric:
    """One clutch figure: reference, candidate, difference (cand - ref) and its check."""

    name: str
    unit: str
    ref: float | None
    cand: float | None
    diff: float | None
    rel_diff: float | None
    check: Check | None

    @property
    def passed(self) -> bool:
        return self.check is None or self.check.passed


@dataclass
class PackResult:
    """Clutch metrics of one pack."""

    pack: str
    lock_threshold: float
    torque_threshold: float
    ref: mx.ClutchEvents
    cand: mx.ClutchEvents
    metrics: list[ClutchMetric]

    @property
    def passed(self) -> bool:
        return all(m.passed for m in self.metrics)


@dataclass
class CompareResult:
    """Everything :func:`compare_bags` found."""

    reference: str
    candidate: str
    spec_path: str | None
    time_base: str
    align_method: str
    align_signal: str | None
    offset: float
    align_score: float | None
    align_at_limit: bool
    signals: list[SignalResult]
    packs: list[PackResult]
    notes: list[str]

    @property
    def passed(self) -> bool:
        return all(s.passed for s in self.signals) and all(p.passed for p in self.packs)

    def to_dict(self) -> dict[str, Any]:
        """Every metric as a plain JSON-serialisable dict (NaN/inf become None)."""
        def clean(v: Any) -> Any:
            if isinstance(v, float) and not math.isfinite(v):
                return None
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            if isinstance(v, (list, tuple)):
                return [clean(x) for x in v]
            return v

        def checks(cs: list[Check]) -> list[dict[str, Any]]:
            return [{"metric": c.metric, "value": c.value, "limit": c.limit, "passed": c.passed}
                    for c in cs]

        out = {
            "reference": self.reference, "candidate": self.candidate, "spec": self.spec_path,
            "passed": self.passed, "time_base": self.time_base,
            "alignment": {"method": self.align_method, "signal": self.align_signal,
                          "offset_s": self.offset, "score": self.align_score,
                          "at_limit": self.align_at_limit},
            "signals": [{
                "name": s.spec.name, "topic": s.spec.topic, "field": s.spec.field,
                "joint": s.spec.joint, "unit": s.spec.unit, "passed": s.passed,
                "grid_step_s": float(s.t[1] - s.t[0]) if s.t.size > 1 else None,
                "t_start_s": float(s.t[0]), "t_end_s": float(s.t[-1]),
                "metrics": s.metrics.as_dict(), "checks": checks(s.checks)} for s in self.signals],
            "clutch": [{
                "pack": p.pack, "passed": p.passed, "lock_threshold": p.lock_threshold,
                "torque_threshold": p.torque_threshold,
                "reference": p.ref.as_dict(), "candidate": p.cand.as_dict(),
                "metrics": [{"name": m.name, "unit": m.unit, "reference": m.ref,
                             "candidate": m.cand, "difference": m.diff,
                             "relative_difference": m.rel_diff, "passed": m.passed,
                             "limit": None if m.check is None else m.check.limit}
                            for m in p.metrics]}
                for p in self.packs],
            "notes": list(self.notes),
        }
        return clean(out)
