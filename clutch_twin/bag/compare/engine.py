"""The comparison itself: bag access, default signals, time base, alignment, metrics.

See :mod:`clutch_twin.bag.compare` for what :func:`compare_bags` does.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from clutch_twin.bag import metrics as mx
from clutch_twin.bag.compare.bags import (
    Bag,
    SENSOR_PRESSURE_PREFIX,
    SENSOR_TEMPERATURE_PREFIX,
    TRUTH_PRESSURE_PREFIX,
    TRUTH_TEMPERATURE_PREFIX,
)
from clutch_twin.bag.compare.results import (
    Check,
    ClutchMetric,
    CompareResult,
    PackResult,
    SignalResult,
)
from clutch_twin.bag.compare.spec import (
    ALIGN_METHODS,
    BOOL_TYPE,
    FLOAT64_TYPE,
    ClutchSpec,
    CompareError,
    CompareSpec,
    EventSpec,
    SignalSpec,
    SpecError,
    Tolerance,
    default_unit,
    topic_type,
)
from clutch_twin.bag.topics import (
    FIXED_JOINTS,
    SHAFT_JOINTS,
    SOURCES,
    TORQUE_SPEED_PREFIX,
    TRUTH_JOINTS,
    VALVE_COMMAND_RE,
    full_name,
    packs_from_topics,
    pressure_topic,
    temperature_topic,
    torque_speed_topic,
)
from clutch_twin.progress import progress


# --------------------------------------------------------------------------- defaults

def _packs_of(bag: Bag) -> list[str]:
    found: list[str] = []
    if bag.has(TRUTH_JOINTS):
        found += [j for j in bag.joints(TRUTH_JOINTS) if j not in FIXED_JOINTS]
    found += packs_from_topics(list(bag.topics))
    return list(dict.fromkeys(found))


def default_signals(ref: Bag, cand: Bag) -> tuple[list[SignalSpec], list[str]]:
    """The default signals both bags carry, and notes on those skipped."""
    notes: list[str] = []
    packs = [k for k in _packs_of(ref) if k in set(_packs_of(cand))]
    both_truth = ref.has(TRUTH_JOINTS) and cand.has(TRUTH_JOINTS)
    rj = set(ref.joints(TRUTH_JOINTS)) if both_truth else set()
    cj = set(cand.joints(TRUTH_JOINTS)) if both_truth else set()

    def truth(joint: str, fld: str) -> bool:
        # joints a CSV import left unfilled are all NaN: treat them as absent
        return joint in rj and joint in cj and ref.finite(TRUTH_JOINTS, fld, joint) \
            and cand.finite(TRUTH_JOINTS, fld, joint)

    out: list[SignalSpec] = []

    def add(name: str, topic: str, fld: str, joint: str | None) -> None:
        out.append(SignalSpec(name=name, topic=topic, field=fld, joint=joint,
                              unit=default_unit(topic, fld)))

    for k in packs:
        if truth(k, "effort"):
            add(f"torque_{k}", TRUTH_JOINTS, "effort", k)
        else:
            notes.append(f"torque_{k}: skipped, {TRUTH_JOINTS} joint {k} not in both bags")
    for side in ("input", "output"):
        joint = SHAFT_JOINTS[side]
        sensor = torque_speed_topic(side)
        if truth(joint, "velocity"):
            add(f"speed_{side}", TRUTH_JOINTS, "velocity", joint)
        elif ref.has(sensor) and cand.has(sensor):
            add(f"speed_{side}", sensor, "velocity", None)
        else:
            notes.append(f"speed_{side}: skipped, neither truth joint {joint} nor {sensor} "
                         "in both bags")
    for k in packs:
        for kind, fld in (("pressure", "fluid_pressure"), ("temperature", "temperature")):
            topic_of = pressure_topic if kind == "pressure" else temperature_topic
            for source in SOURCES:
                topic = topic_of(k, source)
                if ref.has(topic) and cand.has(topic):
                    add(f"{kind}_{k}", topic, fld, None)
                    break
            else:
                notes.append(f"{kind}_{k}: skipped, neither {topic_of(k, 'truth')} nor "
                             f"{topic_of(k, 'sensors')} in both bags")
    return out, notes


# --------------------------------------------------------------------------- comparison

def _check(metric: str, value: float | None, limit: float) -> Check:
    ok = value is not None and math.isfinite(value) and value <= limit
    return Check(metric, value, limit, bool(ok))


def _signal_checks(m: mx.SignalMetrics, tol: Tolerance) -> list[Check]:
    values = {"nrmse": m.nrmse, "rmse": m.rmse, "max_abs": m.max_abs, "wrms": m.wrms,
              "peak": abs(m.peak_error), "peak_time": abs(m.peak_time_error),
              "gain": abs(m.gain - 1.0) if math.isfinite(m.gain) else math.inf}
    return [_check(k, values[k], lim) for k, lim in tol.limits().items()]


def _spans(series: list[tuple[np.ndarray, np.ndarray]]) -> tuple[float, float]:
    return min(float(t[0]) for t, _ in series), max(float(t[-1]) for t, _ in series)


def _event_time(t: np.ndarray, y: np.ndarray, ev: EventSpec) -> float | None:
    if ev.kind == "lockup":
        return mx.lockup_time(t, y, ev.threshold)
    step = topic_type(ev.topic or "") in (FLOAT64_TYPE, BOOL_TYPE)
    return mx.first_crossing(t, y, ev.threshold, direction=ev.kind, interpolate_time=not step)


def _default_event(ref: Bag, cand: Bag) -> EventSpec:
    """The earliest valve-command rising edge (through 0.5) of the reference, on a valve
    topic both bags have."""
    topics = [t for t in sorted(ref.topics)
              if VALVE_COMMAND_RE.match(t) and cand.has(t)]
    if not topics:
        raise CompareError(f"{ref.path}: --align event: no valve/<k>/command in both bags to take "
                           "the rising edge of; give alignment.event in a spec")
    ref.load(topics)
    best: tuple[float, str] | None = None
    for topic in topics:
        ev = EventSpec(topic=topic, field="data", kind="rising", threshold=0.5)
        t, y = ref.series(topic, "data", None, "alignment event")
        te = _event_time(t, y, ev)
        if te is not None and (best is None or te < best[0]):
            best = (te, topic)
    if best is None:
        raise CompareError(f"{ref.path}: --align event: no valve command rises through 0.5 "
                           f"({', '.join(topics)}); give alignment.event in a spec")
    return EventSpec(topic=best[1], field="data", kind="rising", threshold=0.5)


def _prefetch(spec: CompareSpec, ref: Bag, cand: Bag) -> list[str]:
    """Topics both bags have that the comparison will probably read."""
    both = [t for t in sorted(ref.topics) if cand.has(t)]
    want: set[str] = set()
    if spec.signals is None:
        truth = TRUTH_JOINTS in both
        for t in both:
            if t == TRUTH_JOINTS or t.startswith((TRUTH_PRESSURE_PREFIX, TRUTH_TEMPERATURE_PREFIX)):
                want.add(t)
            elif t.startswith((SENSOR_PRESSURE_PREFIX, SENSOR_TEMPERATURE_PREFIX)):
                if t.replace("sensors/", "truth/", 1) not in both:
                    want.add(t)
            elif t.startswith(TORQUE_SPEED_PREFIX) and not truth:
                want.add(t)
    else:
        want.update(s.topic for s in spec.signals if s.topic in both)
    if spec.clutch is not None and TRUTH_JOINTS in both:
        want.add(TRUTH_JOINTS)
        want.update(t for t in both if t.startswith((TRUTH_TEMPERATURE_PREFIX, SENSOR_TEMPERATURE_PREFIX)))
    ev = spec.align.event
    if ev is not None and ev.topic is not None and ev.topic in both:
        want.add(ev.topic)
    return sorted(want)


def _present_signals(spec: CompareSpec, ref: Bag, cand: Bag, topics: Sequence[str] | None,
                     notes: list[str]) -> list[SignalSpec]:
    """The signals to compare: the spec's (or the defaults), those on ``topics``, in both bags."""
    if spec.signals is None:
        signals, skipped = default_signals(ref, cand)
        notes += skipped
    else:
        signals = list(spec.signals)
    if topics is not None:
        wanted = {t.strip().removeprefix("/" + spec.namespace.strip("/") + "/") for t in topics}
        signals = [s for s in signals if s.topic in wanted]
    present: list[SignalSpec] = []
    for s in signals:
        missing = [b for b in (ref, cand) if not b.has(s.topic)]
        if missing:
            msg = (f"{missing[0].path}: signal {s.name!r}: topic "
                   f"{full_name(s.topic, spec.namespace)} is not in the bag")
            if s.optional:
                notes.append(f"{s.name}: skipped (optional), {msg}")
                continue
            raise CompareError(msg)
        present.append(s)
    if not present:
        raise CompareError(f"{cand.path}: no signal to compare: none of the "
                           f"{'default ' if spec.signals is None else ''}signals is in both bags "
                           f"({ref.path} has {', '.join(sorted(ref.topics)) or 'no bench topics'})")
    return present


def _clutch_packs(spec: CompareSpec, ref: Bag, cand: Bag, notes: list[str]) -> list[str]:
    """The packs that get clutch metrics (those whose joint both truth topics carry)."""
    clutch = spec.clutch
    packs: list[str] = []
    if clutch is None:
        return packs
    both = ref.has(TRUTH_JOINTS) and cand.has(TRUTH_JOINTS)
    rj = ref.joints(TRUTH_JOINTS) if ref.has(TRUTH_JOINTS) else []
    cj = cand.joints(TRUTH_JOINTS) if cand.has(TRUTH_JOINTS) else []
    if clutch.packs is not None:
        want = list(clutch.packs)
    else:
        want = [j for j in rj if j not in FIXED_JOINTS and j in cj]
        lacking = [b.path for b in (ref, cand) if not b.has(TRUTH_JOINTS)]
        if lacking:
            notes.append(f"clutch metrics: skipped, {lacking[0]} has no "
                         f"{full_name(TRUTH_JOINTS, spec.namespace)}")
        for j in rj:
            if j not in FIXED_JOINTS and j not in cj and cand.has(TRUTH_JOINTS):
                notes.append(f"clutch metrics of pack {j!r}: skipped, not a joint of "
                             f"{TRUTH_JOINTS} in {cand.path}")
    for k in want:
        bad = [(b, js) for b, js in ((ref, rj), (cand, cj)) if k not in js]
        if bad or not both:
            b = bad[0][0] if bad else (ref if not ref.has(TRUTH_JOINTS) else cand)
            msg = (f"{b.path}: clutch metrics of pack {k!r}: {TRUTH_JOINTS} joint {k} "
                   "is not in the bag")
            if clutch.optional:
                notes.append(msg + " (skipped)")
                continue
            raise CompareError(msg)
        packs.append(k)
    return packs


Series = dict[str, tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]]


def _time_base(spec: CompareSpec, series: Series, notes: list[str]) -> tuple[str, float, float]:
    """``(time_base, ref_shift, cand_shift)``: absolute stamps, or each bag relative to its start."""
    r0, r1 = _spans([v[0] for v in series.values()])
    c0, c1 = _spans([v[1] for v in series.values()])
    if spec.time_base == "relative" or (spec.time_base == "auto" and (r1 < c0 or c1 < r0)):
        if spec.time_base == "auto":
            notes.append(f"time bases do not overlap (reference {r0:.9g}–{r1:.9g} s, candidate "
                         f"{c0:.9g}–{c1:.9g} s): stamps taken relative to each bag's first "
                         "message")
        return "relative", -r0, -c0
    return "absolute", 0.0, 0.0


def _alignment(spec: CompareSpec, method: str, event: EventSpec | None, present: list[SignalSpec],
               series: Series, ref: Bag, cand: Bag, shifts: tuple[float, float],
               align_signal: str | None, max_lag: float | None, notes: list[str]
               ) -> tuple[float, float | None, bool, str | None]:
    """``(offset, score, at_limit, signal name)`` of the candidate's time alignment."""
    ref_shift, cand_shift = shifts
    offset = 0.0
    score: float | None = None
    at_limit = False
    align_name: str | None = None
    lag = max_lag if max_lag is not None else spec.align.max_lag
    if method == "xcorr":
        align_name = align_signal or spec.align.signal or present[0].name
        if align_name not in series:
            raise SpecError(spec.path, "alignment.signal",
                            f"{align_name!r} is not a compared signal ({', '.join(series)})")
        (tr, yr), (tc, yc) = series[align_name]
        sig = next(s for s in present if s.name == align_name)
        try:
            xc = mx.xcorr_offset(tr + ref_shift, yr, tc + cand_shift, yc, max_lag=lag,
                                 dt=spec.grid_step, kind=sig.interp)
        except mx.MetricsError as exc:
            raise CompareError(f"{cand.path}: alignment on {align_name!r}: {exc}") from None
        offset, score, at_limit = xc.offset, xc.score, xc.at_limit
        if at_limit:
            notes.append(f"xcorr offset {offset:+.6f} s is at the ±{lag:g} s search limit; "
                         "the true offset may be larger (raise alignment.max_lag)")
    elif method == "event":
        assert event is not None
        if event.signal is not None:
            if event.signal not in series:
                raise SpecError(spec.path, "alignment.event.signal",
                                f"{event.signal!r} is not a compared signal ({', '.join(series)})")
            (tr, yr), (tc, yc) = series[event.signal]
            align_name = event.signal
        else:
            assert event.topic is not None and event.field is not None
            align_name = f"{event.topic}.{event.field}"
            tr, yr = ref.series(event.topic, event.field, event.joint, "alignment event")
            tc, yc = cand.series(event.topic, event.field, event.joint, "alignment event")
        er = _event_time(tr + ref_shift, yr, event)
        ec = _event_time(tc + cand_shift, yc, event)
        for b, e in ((ref, er), (cand, ec)):
            if e is None:
                raise CompareError(f"{b.path}: alignment event on {align_name}: no {event.kind} "
                                   f"event at threshold {event.threshold:g}")
        assert er is not None and ec is not None
        offset = er - ec
    return offset, score, at_limit, align_name


def _signal_result(s: SignalSpec, series: Series, spec: CompareSpec, cand: Bag,
                   shifts: tuple[float, float], offset: float) -> SignalResult:
    (tr, yr), (tc, yc) = series[s.name]
    try:
        rs = mx.resample_pair(tr + shifts[0], yr, tc + shifts[1], yc, dt=spec.grid_step,
                              offset=offset, kind=s.interp)
        m = mx.signal_metrics(rs.t, rs.ref, rs.cand, abs_tol=s.tolerance.abs_tol,
                              rel_tol=s.tolerance.rel_tol)
    except mx.MetricsError as exc:
        raise CompareError(f"{cand.path}: signal {s.name!r} ({s.label()}): {exc}") from None
    return SignalResult(spec=s, metrics=m, checks=_signal_checks(m, s.tolerance),
                        t=rs.t, ref=rs.ref, cand=rs.cand)


def compare_bags(reference: str | Path, candidate: str | Path, spec: CompareSpec | None = None,
                 align: str | None = None, *, align_signal: str | None = None,
                 topics: Sequence[str] | None = None,
                 max_lag: float | None = None) -> CompareResult:
    """Compare ``candidate`` against ``reference`` (see :mod:`clutch_twin.bag.compare`).

    ``align``, ``align_signal`` and ``max_lag`` override the spec's alignment;
    ``topics`` (relative names) restricts the signals compared.  Raises
    :class:`CompareError` for bags that cannot be compared as asked and
    :class:`SpecError` if an override names an unknown signal.
    """
    spec = spec or CompareSpec()
    method = align or spec.align.method
    if method not in ALIGN_METHODS:
        raise SpecError(spec.path, "align",
                        f"must be one of {', '.join(ALIGN_METHODS)}, got {method!r}")
    ref = Bag(reference, spec.namespace)
    cand = Bag(candidate, spec.namespace)
    notes: list[str] = []
    # One read per bag for the usual case: every topic the comparison may need.
    for b in (ref, cand):
        b.load(_prefetch(spec, ref, cand))
    present = _present_signals(spec, ref, cand, topics, notes)
    packs = _clutch_packs(spec, ref, cand, notes)

    # Load every needed topic at once per bag.
    needed = {s.topic for s in present}
    if packs:
        needed.add(TRUTH_JOINTS)
        for k in packs:
            for src in SOURCES:
                needed.add(temperature_topic(k, src))
    event = spec.align.event
    if method == "event":
        event = event or _default_event(ref, cand)
        if event.topic is not None:
            needed.add(event.topic)
    for b in (ref, cand):
        b.load(sorted(needed))

    series: Series = {s.name: (ref.series(s.topic, s.field, s.joint, f"signal {s.name!r}"),
                               cand.series(s.topic, s.field, s.joint, f"signal {s.name!r}"))
                      for s in present}
    time_base, ref_shift, cand_shift = _time_base(spec, series, notes)
    offset, score, at_limit, align_name = _alignment(
        spec, method, event, present, series, ref, cand, (ref_shift, cand_shift), align_signal,
        max_lag, notes)
    bar = progress(total=len(present) + len(packs), desc="compare", unit="signal",
                   quiet=len(series) == 0 or _samples(series) < PROGRESS_SAMPLES)
    results: list[SignalResult] = []
    for s in present:
        results.append(_signal_result(s, series, spec, cand, (ref_shift, cand_shift), offset))
        bar.update()
    pack_results: list[PackResult] = []
    if spec.clutch is not None:
        for k in packs:
            pack_results.append(_pack_result(k, spec.clutch, ref, cand, ref_shift,
                                             cand_shift + offset))
            bar.update()
    bar.close()
    return CompareResult(
        reference=ref.path, candidate=cand.path, spec_path=spec.path, time_base=time_base,
        align_method=method, align_signal=align_name, offset=float(offset), align_score=score,
        align_at_limit=at_limit, signals=results, packs=pack_results, notes=notes)


PROGRESS_SAMPLES = 2_000_000
"""Compares of fewer reference+candidate samples than this draw no progress bar (they are quick)."""


def _samples(series: Series) -> int:
    return sum(len(a[0]) + len(b[0]) for a, b in series.values())


def _pack_result(k: str, clutch: ClutchSpec, ref: Bag, cand: Bag, ref_shift: float,
                 cand_shift: float) -> PackResult:
    what = f"clutch metrics of pack {k!r}"
    tr, wr = ref.series(TRUTH_JOINTS, "velocity", k, what)
    _, qr = ref.series(TRUTH_JOINTS, "effort", k, what)
    tc, wc = cand.series(TRUTH_JOINTS, "velocity", k, what)
    _, qc = cand.series(TRUTH_JOINTS, "effort", k, what)
    tr, tc = tr + ref_shift, tc + cand_shift
    lo, hi = max(tr[0], tc[0]), min(tr[-1], tc[-1])
    if not hi > lo:
        raise CompareError(f"{cand.path}: {what}: {TRUTH_JOINTS} of the two bags do not "
                           "overlap in time")
    mr = (tr >= lo) & (tr <= hi)
    mc = (tc >= lo) & (tc <= hi)
    temp: dict[str, tuple[np.ndarray, np.ndarray] | None] = {"ref": None, "cand": None}
    for src in SOURCES:
        topic = temperature_topic(k, src)
        if ref.has(topic) and cand.has(topic):
            a = ref.series(topic, "temperature", None, what)
            b = cand.series(topic, "temperature", None, what)
            temp["ref"] = (a[0] + ref_shift, a[1])
            temp["cand"] = (b[0] + cand_shift, b[1])
            break
    peak = float(np.nanmax(np.abs(qr[mr]))) if np.any(mr) else 0.0
    tthr = clutch.torque_threshold if clutch.torque_threshold is not None else \
        (0.05 * peak if peak > 0.0 else 1.0)

    def events(t: np.ndarray, w: np.ndarray, q: np.ndarray, m: np.ndarray,
               tt: tuple[np.ndarray, np.ndarray] | None) -> mx.ClutchEvents:
        if tt is not None:
            tm = (tt[0] >= lo) & (tt[0] <= hi)
            ttt, ttv = tt[0][tm], tt[1][tm]
        else:
            ttt = ttv = None
        return mx.clutch_events(t[m], w[m], q[m], lock_threshold=clutch.lock_threshold,
                                torque_threshold=tthr, t_temp=ttt,
                                temperature=ttv if ttv is not None and ttv.size else None)

    try:
        er = events(tr, wr, qr, mr, temp["ref"])
        ec = events(tc, wc, qc, mc, temp["cand"])
    except mx.MetricsError as exc:
        raise CompareError(f"{cand.path}: {what}: {exc}") from None
    tol = clutch.tolerance
    rows = [("t_onset", "s", None, False), ("lockup_time", "s", tol.lockup_time, False),
            ("slip_duration", "s", tol.slip_duration, False),
            ("friction_work", "J", tol.friction_work, True),
            ("peak_power", "W", tol.peak_power, True),
            ("max_temperature", "°C", tol.max_temperature, False)]
    attr = {"lockup_time": "t_lockup"}
    out: list[ClutchMetric] = []
    for name, unit, limit, relative in rows:
        a = getattr(er, attr.get(name, name))
        b = getattr(ec, attr.get(name, name))
        diff = None if a is None or b is None else b - a
        rel = None if diff is None or a == 0 else diff / abs(a)
        check = None
        if limit is not None:
            if a is None and b is None:
                check = Check(name, None, limit, True)
            elif diff is None:
                check = Check(name, None, limit, False)
            elif relative:
                value = abs(rel) if rel is not None else (0.0 if diff == 0 else math.inf)
                check = _check(name, value, limit)
            else:
                check = _check(name, abs(diff), limit)
        out.append(ClutchMetric(name, unit, a, b, diff, rel, check))
    return PackResult(pack=k, lock_threshold=clutch.lock_threshold, torque_threshold=tthr,
                      ref=er, cand=ec, metrics=out)
