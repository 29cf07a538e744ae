"""Comparing a candidate bag against a reference bag: aligned per-signal and clutch metrics.

``compare_bags(reference, candidate, spec)`` reads the signals a
:class:`CompareSpec` names (or the defaults below), puts both bags on one time
base, optionally aligns the candidate in time, and computes the metrics of
:mod:`clutch_twin.bag.metrics` with pass/fail against each signal's tolerance.

Defaults (no spec, or a spec without ``signals``), each taken only where both
bags have it:

* ``torque_<k>``: friction torque of pack ``k`` (``truth/joint_states`` effort);
* ``speed_input`` / ``speed_output``: shaft speeds, from the truth joints
  ``input_shaft``/``output_shaft`` if both bags have them, else from
  ``sensors/torque_speed/input``/``output``;
* ``pressure_<k>``: ``truth/pressure/<k>``, else ``sensors/pressure/<k>``;
* ``temperature_<k>``: ``truth/temperature/<k>``, else ``sensors/temperature/<k>``;

all with tolerance ``wrms <= 1`` (weights ``abs_tol = rel_tol = 1e-3``), and
clutch metrics for every pack whose joint both ``truth/joint_states`` carry.
A signal named in a spec must be in both bags unless it is ``optional``.

Time base: every signal is compared on header stamps.  With ``time_base:
auto`` (the default) the absolute stamps are used when the two bags' time spans
overlap; when they do not (a recorder bag stamped with wall time against a
``clutch-twin run`` bag starting at 0 s), each bag's stamps are taken relative
to its own first message among the compared topics.  ``absolute`` and
``relative`` force either choice.  Alignment (``xcorr`` or ``event``) then adds
one offset to the candidate: ``candidate_time + offset ≈ reference_time``.
(Stamps arrive as float64 seconds, so wall-time stamps near 1.7e9 s carry a
rounding of about 0.24 µs; that is the resolution of such comparisons.)
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from clutch_twin.bag import metrics as mx
from clutch_twin.bag.reader import BagReadError, TopicData, read_topics
from clutch_twin.bag.topics import (
    BOOL_TYPE,
    FIXED_JOINTS,
    FLOAT64_TYPE,
    FLUID_PRESSURE_TYPE,
    JOINT_STATE_TYPE,
    NAMESPACE,
    TEMPERATURE_TYPE,
    bench_topics,
    full_name,
)

ALIGN_METHODS: tuple[str, ...] = ("none", "xcorr", "event")
EVENT_KINDS: tuple[str, ...] = ("rising", "falling", "lockup")
TIME_BASES: tuple[str, ...] = ("auto", "absolute", "relative")

#: Fields readable per message type (names of ``TopicData.fields``).
TYPE_FIELDS: dict[str, tuple[str, ...]] = {
    JOINT_STATE_TYPE: ("position", "velocity", "effort"),
    FLUID_PRESSURE_TYPE: ("fluid_pressure", "variance"),
    TEMPERATURE_TYPE: ("temperature", "variance"),
    FLOAT64_TYPE: ("data",),
    BOOL_TYPE: ("data",),
}

_FIELD_UNITS = {"position": "rad", "velocity": "rad/s", "effort": "N·m",
                "fluid_pressure": "Pa", "temperature": "°C"}
_DATA_UNITS = {"motor/speed_command": "rad/s", "motor/torque_limit": "N·m",
               "brake/current_command": "A"}


def _topic_patterns() -> list[tuple[re.Pattern[str], str]]:
    pats = []
    for spec in bench_topics(["zzpack"]):
        if spec.name.startswith("/"):
            continue
        rx = re.escape(spec.name).replace("zzpack", "[a-z][a-z0-9_]*")
        pats.append((re.compile(f"^{rx}$"), spec.msgtype))
    return pats


_PATTERNS = _topic_patterns()


def topic_type(topic: str) -> str | None:
    """Message type of the relative bench topic ``topic`` (any pack name), or None."""
    for rx, msgtype in _PATTERNS:
        if rx.match(topic):
            return msgtype
    return None


def default_unit(topic: str, fld: str) -> str:
    """SI unit of ``field`` on ``topic`` (DESIGN §3)."""
    if fld in _FIELD_UNITS:
        return _FIELD_UNITS[fld]
    if fld == "variance":
        return "Pa²" if "pressure" in topic else "K²"
    return _DATA_UNITS.get(topic, "-")


class SpecError(ValueError):
    """A comparison spec is invalid; names the file, the key and the reason."""

    def __init__(self, path: str | Path | None, key: str, reason: str) -> None:
        where = f"{path}: " if path is not None else ""
        super().__init__(f"{where}{key}: {reason}")
        self.path = None if path is None else str(path)
        self.key = key
        self.reason = reason


class CompareError(ValueError):
    """The bags cannot be compared as asked (missing topic or joint, no overlap, …).

    The message names the bag file, the topic or signal and the reason.
    """


# --------------------------------------------------------------------------- spec

@dataclass(frozen=True)
class Tolerance:
    """Pass limits of one signal; None = not checked.

    ``nrmse`` [-], ``rmse`` and ``max_abs`` [signal unit], ``wrms`` (limit on
    the weighted RMS norm, normally 1), ``peak`` (relative peak error [-]),
    ``peak_time`` [s], ``gain`` (limit on ``|gain - 1|``).  ``abs_tol`` and
    ``rel_tol`` are the weights of the norm (see :mod:`~clutch_twin.bag.metrics`).
    """

    nrmse: float | None = None
    rmse: float | None = None
    max_abs: float | None = None
    wrms: float | None = None
    peak: float | None = None
    peak_time: float | None = None
    gain: float | None = None
    abs_tol: float = mx.DEFAULT_ABS_TOL
    rel_tol: float = mx.DEFAULT_REL_TOL

    def limits(self) -> dict[str, float]:
        names = ("nrmse", "rmse", "max_abs", "wrms", "peak", "peak_time", "gain")
        return {k: getattr(self, k) for k in names if getattr(self, k) is not None}


DEFAULT_TOLERANCE = Tolerance(wrms=1.0)


@dataclass(frozen=True)
class SignalSpec:
    """One compared signal: ``field`` of relative ``topic`` (``joint`` for JointState)."""

    name: str
    topic: str
    field: str
    joint: str | None = None
    unit: str = ""
    tolerance: Tolerance = DEFAULT_TOLERANCE
    optional: bool = False
    interp: str = "linear"

    def label(self) -> str:
        j = f"[{self.joint}]" if self.joint else ""
        return f"{self.topic}{j}.{self.field}"


@dataclass(frozen=True)
class EventSpec:
    """An alignment event: a signal (by name, or topic/field/joint) and how it triggers.

    ``rising``/``falling``: first crossing of ``threshold``; ``lockup``: first
    time ``|value|`` falls below ``threshold`` after having been above it.
    """

    signal: str | None = None
    topic: str | None = None
    field: str | None = None
    joint: str | None = None
    kind: str = "rising"
    threshold: float = 0.5


@dataclass(frozen=True)
class AlignSpec:
    """How to align the candidate in time.  ``max_lag`` [s] bounds the xcorr search."""

    method: str = "none"
    signal: str | None = None
    max_lag: float = 1.0
    event: EventSpec | None = None


@dataclass(frozen=True)
class ClutchTolerance:
    """Pass limits of the clutch metrics; None = not checked.

    ``lockup_time``, ``slip_duration`` [s] absolute; ``friction_work``,
    ``peak_power`` relative to the reference [-]; ``max_temperature`` [K].
    """

    lockup_time: float | None = 0.005
    slip_duration: float | None = 0.005
    friction_work: float | None = 0.01
    peak_power: float | None = 0.01
    max_temperature: float | None = 0.5


@dataclass(frozen=True)
class ClutchSpec:
    """Clutch metrics.  ``packs=None``: every pack both bags' truth joints carry.

    ``lock_threshold`` [rad/s]: ``|slip|`` below it is locked.  ``torque_threshold``
    [N·m]: engagement onset; None = 5 % of the reference's peak ``|T|`` of the pack.
    ``optional``: skip (with a note) instead of failing when a bag lacks the data.
    """

    packs: tuple[str, ...] | None = None
    lock_threshold: float = 1.0
    torque_threshold: float | None = None
    tolerance: ClutchTolerance = ClutchTolerance()
    optional: bool = True


@dataclass(frozen=True)
class CompareSpec:
    """What to compare and how.  ``signals=None`` means the defaults (module docstring)."""

    signals: tuple[SignalSpec, ...] | None = None
    align: AlignSpec = AlignSpec()
    clutch: ClutchSpec | None = ClutchSpec()
    grid_step: float | None = None
    time_base: str = "auto"
    namespace: str = NAMESPACE
    path: str | None = None


def _check_keys(path: str, prefix: str, data: dict, allowed: Sequence[str]) -> None:
    for k in data:
        if k not in allowed:
            raise SpecError(path, f"{prefix}{k}", f"unknown key (allowed: {', '.join(allowed)})")


def _num(path: str, key: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    # PyYAML (YAML 1.1) reads 1.0e-3 as a float but 1e-3 as a string: accept numeric strings.
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SpecError(path, key, f"must be a finite number, got {value!r}")
    if positive and not value > 0:
        raise SpecError(path, key, f"must be > 0, got {value!r}")
    if nonneg and not value >= 0:
        raise SpecError(path, key, f"must be >= 0, got {value!r}")
    return float(value)


def _str(path: str, key: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise SpecError(path, key, f"must be a non-empty string, got {value!r}")
    return value


def _rel_topic(path: str, key: str, value: Any, namespace: str) -> str:
    topic = _str(path, key, value).strip()
    ns = "/" + namespace.strip("/") + "/"
    if topic.startswith(ns):
        topic = topic[len(ns):]
    if topic_type(topic) is None:
        raise SpecError(path, key,
                        f"unknown topic {topic!r} (DESIGN §3 topics, relative to {namespace})")
    return topic


def _field(path: str, key: str, topic: str, value: Any) -> str:
    msgtype = topic_type(topic)
    allowed = TYPE_FIELDS.get(msgtype or "", ())
    if not allowed:
        raise SpecError(path, key, f"{topic} ({msgtype}) has no numeric field to compare")
    if value is None:
        if msgtype == JOINT_STATE_TYPE:
            raise SpecError(path, key, f"missing: one of {', '.join(allowed)} for {topic}")
        return allowed[0]
    fld = _str(path, key, value)
    if fld not in allowed:
        raise SpecError(path, key, f"unknown field {fld!r} for {topic} ({msgtype}); "
                                   f"one of {', '.join(allowed)}")
    return fld


def _joint(path: str, key: str, topic: str, value: Any) -> str | None:
    if topic_type(topic) != JOINT_STATE_TYPE:
        if value is not None:
            raise SpecError(path, key, f"{topic} has no joints")
        return None
    if value is None:
        if topic == "truth/joint_states":
            raise SpecError(path, key, f"missing: truth/joint_states needs a joint "
                                       f"({', '.join(FIXED_JOINTS)} or a pack name)")
        return None
    return _str(path, key, value)


def _tolerance(path: str, key: str, data: Any) -> Tolerance:
    if data is None:
        return DEFAULT_TOLERANCE
    if not isinstance(data, dict):
        raise SpecError(path, key, "must be a mapping of limits")
    names = ("nrmse", "rmse", "max_abs", "wrms", "peak", "peak_time", "gain", "abs_tol", "rel_tol")
    _check_keys(path, f"{key}.", data, names)
    vals = {k: _num(path, f"{key}.{k}", v, nonneg=True) for k, v in data.items()}
    if ("abs_tol" in vals or "rel_tol" in vals) and "wrms" not in vals:
        vals["wrms"] = 1.0
    if vals.get("abs_tol", 1.0) == 0.0 and vals.get("rel_tol", 1.0) == 0.0:
        raise SpecError(path, f"{key}.abs_tol", "abs_tol and rel_tol cannot both be 0")
    return Tolerance(**vals)


def _event(path: str, key: str, data: Any, namespace: str) -> EventSpec:
    if not isinstance(data, dict):
        raise SpecError(path, key,
                        "must be a mapping {signal | topic/field/joint, kind, threshold}")
    _check_keys(path, f"{key}.", data, ("signal", "topic", "field", "joint", "kind", "threshold"))
    kind = data.get("kind", "rising")
    if kind not in EVENT_KINDS:
        raise SpecError(path, f"{key}.kind",
                        f"must be one of {', '.join(EVENT_KINDS)}, got {kind!r}")
    if "threshold" not in data:
        raise SpecError(path, f"{key}.threshold", "missing")
    thr = _num(path, f"{key}.threshold", data["threshold"])
    if "signal" in data:
        if "topic" in data:
            raise SpecError(path, f"{key}.topic", "give either signal or topic, not both")
        return EventSpec(signal=_str(path, f"{key}.signal", data["signal"]), kind=kind,
                         threshold=thr)
    if "topic" not in data:
        raise SpecError(path, key, "needs signal (a compared signal's name) or topic")
    topic = _rel_topic(path, f"{key}.topic", data["topic"], namespace)
    return EventSpec(topic=topic, field=_field(path, f"{key}.field", topic, data.get("field")),
                     joint=_joint(path, f"{key}.joint", topic, data.get("joint")),
                     kind=kind, threshold=thr)


def parse_spec(data: Any, path: str = "<spec>") -> CompareSpec:
    """A :class:`CompareSpec` from the parsed YAML ``data``; raises :class:`SpecError`."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise SpecError(path, "(top level)", "must be a mapping (signals, alignment, clutch, …)")
    _check_keys(path, "", data,
                ("signals", "alignment", "clutch", "grid_step", "time_base", "namespace"))
    namespace = _str(path, "namespace", data.get("namespace", NAMESPACE))
    time_base = data.get("time_base", "auto")
    if time_base not in TIME_BASES:
        raise SpecError(path, "time_base",
                        f"must be one of {', '.join(TIME_BASES)}, got {time_base!r}")
    grid = data.get("grid_step")
    grid_step = None if grid is None else _num(path, "grid_step", grid, positive=True)

    signals: tuple[SignalSpec, ...] | None = None
    if "signals" in data:
        raw = data["signals"]
        if not isinstance(raw, list) or not raw:
            raise SpecError(path, "signals",
                            "must be a non-empty list of {name, topic, field, …}")
        out: list[SignalSpec] = []
        seen: set[str] = set()
        for i, item in enumerate(raw):
            key = f"signals[{i}]"
            if not isinstance(item, dict):
                raise SpecError(path, key,
                                "must be a mapping {name, topic, field, joint?, tolerance?}")
            _check_keys(path, f"{key}.", item, ("name", "topic", "field", "joint", "unit",
                                                 "tolerance", "optional", "interp"))
            if "name" not in item:
                raise SpecError(path, f"{key}.name", "missing")
            name = _str(path, f"{key}.name", item["name"])
            if name in seen:
                raise SpecError(path, f"{key}.name", f"signal {name!r} is defined twice")
            seen.add(name)
            if "topic" not in item:
                raise SpecError(path, f"{key}.topic", "missing")
            topic = _rel_topic(path, f"{key}.topic", item["topic"], namespace)
            fld = _field(path, f"{key}.field", topic, item.get("field"))
            joint = _joint(path, f"{key}.joint", topic, item.get("joint"))
            optional = item.get("optional", False)
            if not isinstance(optional, bool):
                raise SpecError(path, f"{key}.optional", f"must be true or false, got {optional!r}")
            interp = item.get("interp", "previous" if topic_type(topic) in (FLOAT64_TYPE, BOOL_TYPE)
                              else "linear")
            if interp not in ("linear", "previous"):
                raise SpecError(path, f"{key}.interp",
                                f"must be linear or previous, got {interp!r}")
            unit = item.get("unit", default_unit(topic, fld))
            if not isinstance(unit, str):
                raise SpecError(path, f"{key}.unit", f"must be a string, got {unit!r}")
            tol = _tolerance(path, f"{key}.tolerance", item.get("tolerance"))
            out.append(SignalSpec(name=name, topic=topic, field=fld, joint=joint, unit=unit,
                                  tolerance=tol, optional=optional, interp=interp))
        signals = tuple(out)

    align = AlignSpec()
    if "alignment" in data:
        a = data["alignment"]
        if not isinstance(a, dict):
            raise SpecError(path, "alignment", "must be a mapping {method, signal, max_lag, event}")
        _check_keys(path, "alignment.", a, ("method", "signal", "max_lag", "event"))
        method = a.get("method", "none")
        if method not in ALIGN_METHODS:
            raise SpecError(path, "alignment.method",
                            f"must be one of {', '.join(ALIGN_METHODS)}, got {method!r}")
        sig = a.get("signal")
        if sig is not None:
            sig = _str(path, "alignment.signal", sig)
            if signals is not None and sig not in {s.name for s in signals}:
                raise SpecError(path, "alignment.signal", f"{sig!r} is not one of the signals")
        max_lag = _num(path, "alignment.max_lag", a.get("max_lag", 1.0), positive=True)
        event = _event(path, "alignment.event", a["event"], namespace) if "event" in a else None
        if event is not None and event.signal is not None and signals is not None \
                and event.signal not in {s.name for s in signals}:
            raise SpecError(path, "alignment.event.signal",
                            f"{event.signal!r} is not one of the signals")
        if method == "event" and event is None:
            raise SpecError(path, "alignment.event", "missing: method event needs an event")
        align = AlignSpec(method=method, signal=sig, max_lag=max_lag, event=event)

    clutch: ClutchSpec | None = ClutchSpec()
    if "clutch" in data:
        c = data["clutch"]
        if c is None or c is False:
            clutch = None
        else:
            if not isinstance(c, dict):
                raise SpecError(path, "clutch",
                                "must be a mapping {packs, lock_threshold, …} or false")
            _check_keys(path, "clutch.", c, ("packs", "lock_threshold", "torque_threshold",
                                             "tolerance", "optional"))
            packs = c.get("packs")
            if packs is not None:
                if not isinstance(packs, list) or not packs \
                        or not all(isinstance(p, str) and p for p in packs):
                    raise SpecError(path, "clutch.packs",
                                    f"must be a non-empty list of pack names, got {packs!r}")
                packs = tuple(packs)
            lock = _num(path, "clutch.lock_threshold", c.get("lock_threshold", 1.0), positive=True)
            tthr = c.get("torque_threshold")
            if tthr is not None:
                tthr = _num(path, "clutch.torque_threshold", tthr, positive=True)
            tol = ClutchTolerance()
            if "tolerance" in c:
                t = c["tolerance"]
                if not isinstance(t, dict):
                    raise SpecError(path, "clutch.tolerance", "must be a mapping of limits")
                names = ("lockup_time", "slip_duration", "friction_work", "peak_power",
                         "max_temperature")
                _check_keys(path, "clutch.tolerance.", t, names)
                vals = {k: (None if v is None else
                            _num(path, f"clutch.tolerance.{k}", v, nonneg=True))
                        for k, v in t.items()}
                tol = replace(tol, **vals)
            optional = c.get("optional", packs is None)
            if not isinstance(optional, bool):
                raise SpecError(path, "clutch.optional", f"must be true or false, got {optional!r}")
            clutch = ClutchSpec(packs=packs, lock_threshold=lock, torque_threshold=tthr,
                                tolerance=tol, optional=optional)
    return CompareSpec(signals=signals, align=align, clutch=clutch, grid_step=grid_step,
                       time_base=time_base, namespace=namespace, path=path)


def load_spec(path: str | Path) -> CompareSpec:
    """Read a comparison spec YAML; raises :class:`SpecError` naming file and key."""
    p = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(p, "(file)", f"cannot read: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "(file)"
        raise SpecError(p, where, f"not valid YAML: {getattr(exc, 'problem', exc)}") from None
    return parse_spec(data, p)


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


# --------------------------------------------------------------------------- bag access

class _Bag:
    """Lazy access to one bag's topics (relative names)."""

    def __init__(self, path: str | Path, namespace: str) -> None:
        self.path = str(path)
        self.namespace = namespace
        if not Path(path).exists():
            raise CompareError(f"{self.path}: bag not found")
        self.topics = _list_topics(self.path, namespace)
        self.data: dict[str, TopicData] = {}

    def has(self, topic: str) -> bool:
        return topic in self.topics

    def load(self, topics: Sequence[str]) -> None:
        want = [t for t in dict.fromkeys(topics) if t not in self.data and t in self.topics]
        if not want:
            return
        full = {full_name(t, self.namespace): t for t in want}
        try:
            got = read_topics(self.path, topics=list(full))
        except BagReadError as exc:
            raise CompareError(f"{self.path}: cannot read bag: {exc}") from None
        for name, td in got.items():
            self.data[full.get(name, name)] = td

    def joints(self, topic: str) -> list[str]:
        """Joint names of a JointState topic (loads it)."""
        self.load([topic])
        td = self.data.get(topic)
        return list(td.names) if td is not None and td.names is not None else []

    def finite(self, topic: str, fld: str, joint: str | None) -> bool:
        """Whether ``fld`` (of ``joint``) has any finite sample in the bag."""
        if topic not in self.topics:
            return False
        self.load([topic])
        td = self.data[topic]
        y = td.fields.get(fld)
        if y is None:
            return False
        if y.ndim == 2:
            names = list(td.names or [])
            if joint not in names:
                return False
            y = y[:, names.index(joint)]
        return bool(np.any(np.isfinite(y)))

    def series(self, topic: str, fld: str, joint: str | None,
               what: str) -> tuple[np.ndarray, np.ndarray]:
        """``(t, y)`` of one field, sorted by header stamp; raises :class:`CompareError`."""
        if topic not in self.topics:
            raise CompareError(f"{self.path}: {what}: topic {full_name(topic, self.namespace)} "
                               "is not in the bag")
        self.load([topic])
        td = self.data[topic]
        if fld not in td.fields:
            raise CompareError(f"{self.path}: {what}: {topic} has no field {fld!r} "
                               f"(fields: {', '.join(td.fields)})")
        y = np.asarray(td.fields[fld], dtype=np.float64)
        if y.ndim == 2:
            names = list(td.names or [])
            if joint is None:
                if y.shape[1] != 1:
                    raise CompareError(f"{self.path}: {what}: {topic} has joints {names}; name one")
                col = 0
            elif joint in names:
                col = names.index(joint)
            else:
                raise CompareError(f"{self.path}: {what}: joint {joint!r} not in {topic} "
                                   f"(joints: {', '.join(names)})")
            y = y[:, col]
        t = np.asarray(td.t, dtype=np.float64)
        if t.size < 2:
            raise CompareError(f"{self.path}: {what}: {topic} has {t.size} message(s); need >= 2")
        if np.any(np.diff(t) < 0.0):
            order = np.argsort(t, kind="stable")
            t, y = t[order], y[order]
        return t, y


def _metadata_topics(meta: Path) -> dict[str, str] | None:
    """Topic → type from a bag's metadata.yaml (fast C YAML loader), None if not usable."""
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    try:
        data = yaml.load(meta.read_text(encoding="utf-8"), Loader=loader)
        entries = data["rosbag2_bagfile_information"]["topics_with_message_count"]
        return {str(e["topic_metadata"]["name"]): str(e["topic_metadata"]["type"])
                for e in entries or []}
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError):
        return None


def _list_topics(path: str, namespace: str) -> dict[str, str]:
    """Relative topic name → message type of every topic under ``namespace``.

    Read from metadata.yaml for bag directories (cheap); single files and
    metadata this cannot parse go through rosbags.
    """
    p = Path(path)
    raw = None
    if p.is_dir():
        if not (p / "metadata.yaml").exists():
            raise CompareError(f"{path}: not a readable rosbag2 bag: metadata.yaml is missing")
        raw = _metadata_topics(p / "metadata.yaml")
    if raw is None:
        from rosbags.highlevel import AnyReader

        from clutch_twin.bag.writer import default_typestore
        try:
            with AnyReader([p], default_typestore=default_typestore()) as r:
                raw = {c.topic: c.msgtype for c in r.connections}
        except Exception as exc:  # rosbags raises several unrelated types for bad bags
            raise CompareError(f"{path}: cannot open bag: {' '.join(str(exc).split())}") from None
    ns = "/" + namespace.strip("/") + "/"
    return {name[len(ns):]: msgtype for name, msgtype in raw.items() if name.startswith(ns)}


# --------------------------------------------------------------------------- defaults

def _packs_of(bag: _Bag) -> list[str]:
    found: list[str] = []
    if bag.has("truth/joint_states"):
        found += [j for j in bag.joints("truth/joint_states") if j not in FIXED_JOINTS]
    for topic in bag.topics:
        for prefix in ("truth/pressure/", "sensors/pressure/", "truth/temperature/",
                       "sensors/temperature/"):
            if topic.startswith(prefix):
                found.append(topic[len(prefix):])
        m = re.match(r"^valve/([^/]+)/command$", topic)
        if m:
            found.append(m.group(1))
    return list(dict.fromkeys(found))


def default_signals(ref: _Bag, cand: _Bag) -> tuple[list[SignalSpec], list[str]]:
    """The default signals both bags carry, and notes on those skipped."""
    notes: list[str] = []
    packs = [k for k in _packs_of(ref) if k in set(_packs_of(cand))]
    both_truth = ref.has("truth/joint_states") and cand.has("truth/joint_states")
    rj = set(ref.joints("truth/joint_states")) if both_truth else set()
    cj = set(cand.joints("truth/joint_states")) if both_truth else set()

    def truth(joint: str, fld: str) -> bool:
        # joints a CSV import left unfilled are all NaN: treat them as absent
        return joint in rj and joint in cj and ref.finite("truth/joint_states", fld, joint) \
            and cand.finite("truth/joint_states", fld, joint)

    out: list[SignalSpec] = []

    def add(name: str, topic: str, fld: str, joint: str | None) -> None:
        out.append(SignalSpec(name=name, topic=topic, field=fld, joint=joint,
                              unit=default_unit(topic, fld)))

    for k in packs:
        if truth(k, "effort"):
            add(f"torque_{k}", "truth/joint_states", "effort", k)
        else:
            notes.append(f"torque_{k}: skipped, truth/joint_states joint {k} not in both bags")
    for side in ("input", "output"):
        joint = f"{side}_shaft"
        sensor = f"sensors/torque_speed/{side}"
        if truth(joint, "velocity"):
            add(f"speed_{side}", "truth/joint_states", "velocity", joint)
        elif ref.has(sensor) and cand.has(sensor):
            add(f"speed_{side}", sensor, "velocity", None)
        else:
            notes.append(f"speed_{side}: skipped, neither truth joint {joint} nor {sensor} "
                         "in both bags")
    for k in packs:
        for kind, fld in (("pressure", "fluid_pressure"), ("temperature", "temperature")):
            for source in ("truth", "sensors"):
                topic = f"{source}/{kind}/{k}"
                if ref.has(topic) and cand.has(topic):
                    add(f"{kind}_{k}", topic, fld, None)
                    break
            else:
                notes.append(f"{kind}_{k}: skipped, neither truth/{kind}/{k} nor "
                             f"sensors/{kind}/{k} in both bags")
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


def _default_event(ref: _Bag, cand: _Bag) -> EventSpec:
    """The earliest valve-command rising edge (through 0.5) of the reference, on a valve
    topic both bags have."""
    topics = [t for t in sorted(ref.topics)
              if re.match(r"^valve/[^/]+/command$", t) and cand.has(t)]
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


def _prefetch(spec: CompareSpec, ref: _Bag, cand: _Bag) -> list[str]:
    """Topics both bags have that the comparison will probably read."""
    both = [t for t in sorted(ref.topics) if cand.has(t)]
    want: set[str] = set()
    if spec.signals is None:
        truth = "truth/joint_states" in both
        for t in both:
            if t == "truth/joint_states" or t.startswith(("truth/pressure/", "truth/temperature/")):
                want.add(t)
            elif t.startswith(("sensors/pressure/", "sensors/temperature/")):
                if "truth/" + t[len("sensors/"):] not in both:
                    want.add(t)
            elif t.startswith("sensors/torque_speed/") and not truth:
                want.add(t)
    else:
        want.update(s.topic for s in spec.signals if s.topic in both)
    if spec.clutch is not None and "truth/joint_states" in both:
        want.add("truth/joint_states")
        want.update(t for t in both if t.startswith(("truth/temperature/", "sensors/temperature/")))
    ev = spec.align.event
    if ev is not None and ev.topic is not None and ev.topic in both:
        want.add(ev.topic)
    return sorted(want)


def compare_bags(reference: str | Path, candidate: str | Path, spec: CompareSpec | None = None,
                 align: str | None = None, *, align_signal: str | None = None,
                 topics: Sequence[str] | None = None,
                 max_lag: float | None = None) -> CompareResult:
    """Compare ``candidate`` against ``reference`` (see module docstring).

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
    ref = _Bag(reference, spec.namespace)
    cand = _Bag(candidate, spec.namespace)
    notes: list[str] = []
    # One read per bag for the usual case: every topic the comparison may need.
    for b in (ref, cand):
        b.load(_prefetch(spec, ref, cand))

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

    # Which packs get clutch metrics.
    clutch = spec.clutch
    packs: list[str] = []
    if clutch is not None:
        both = ref.has("truth/joint_states") and cand.has("truth/joint_states")
        rj = ref.joints("truth/joint_states") if ref.has("truth/joint_states") else []
        cj = cand.joints("truth/joint_states") if cand.has("truth/joint_states") else []
        if clutch.packs is not None:
            want = list(clutch.packs)
        else:
            want = [j for j in rj if j not in FIXED_JOINTS and j in cj]
            lacking = [b.path for b in (ref, cand) if not b.has("truth/joint_states")]
            if lacking:
                notes.append(f"clutch metrics: skipped, {lacking[0]} has no "
                             f"{full_name('truth/joint_states', spec.namespace)}")
            for j in rj:
                if j not in FIXED_JOINTS and j not in cj and cand.has("truth/joint_states"):
                    notes.append(f"clutch metrics of pack {j!r}: skipped, not a joint of "
                                 f"truth/joint_states in {cand.path}")
        for k in want:
            bad = [(b, js) for b, js in ((ref, rj), (cand, cj)) if k not in js]
            if bad or not both:
                b = bad[0][0] if bad else (ref if not ref.has("truth/joint_states") else cand)
                msg = (f"{b.path}: clutch metrics of pack {k!r}: truth/joint_states joint {k} "
                       "is not in the bag")
                if clutch.optional:
                    notes.append(msg + " (skipped)")
                    continue
                raise CompareError(msg)
            packs.append(k)

    # Load every needed topic at once per bag.
    needed = {s.topic for s in present}
    if packs:
        needed.add("truth/joint_states")
        for k in packs:
            for src in ("truth", "sensors"):
                needed.add(f"{src}/temperature/{k}")
    event = spec.align.event
    if method == "event":
        event = event or _default_event(ref, cand)
        if event.topic is not None:
            needed.add(event.topic)
    for b in (ref, cand):
        b.load(sorted(needed))

    series = {s.name: (ref.series(s.topic, s.field, s.joint, f"signal {s.name!r}"),
                       cand.series(s.topic, s.field, s.joint, f"signal {s.name!r}"))
              for s in present}

    # Time base.
    r0, r1 = _spans([v[0] for v in series.values()])
    c0, c1 = _spans([v[1] for v in series.values()])
    if spec.time_base == "relative" or (spec.time_base == "auto" and (r1 < c0 or c1 < r0)):
        time_base, ref_shift, cand_shift = "relative", -r0, -c0
        if spec.time_base == "auto":
            notes.append(f"time bases do not overlap (reference {r0:.9g}–{r1:.9g} s, candidate "
                         f"{c0:.9g}–{c1:.9g} s): stamps taken relative to each bag's first "
                         "message")
    else:
        time_base, ref_shift, cand_shift = "absolute", 0.0, 0.0

    # Alignment.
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

    # Per-signal metrics.
    results: list[SignalResult] = []
    for s in present:
        (tr, yr), (tc, yc) = series[s.name]
        try:
            rs = mx.resample_pair(tr + ref_shift, yr, tc + cand_shift, yc, dt=spec.grid_step,
                                  offset=offset, kind=s.interp)
            m = mx.signal_metrics(rs.t, rs.ref, rs.cand, abs_tol=s.tolerance.abs_tol,
                                  rel_tol=s.tolerance.rel_tol)
        except mx.MetricsError as exc:
            raise CompareError(f"{cand.path}: signal {s.name!r} ({s.label()}): {exc}") from None
        results.append(SignalResult(spec=s, metrics=m, checks=_signal_checks(m, s.tolerance),
                                    t=rs.t, ref=rs.ref, cand=rs.cand))

    # Clutch metrics.
    pack_results: list[PackResult] = []
    if clutch is not None:
        for k in packs:
            pack_results.append(_pack_result(k, clutch, ref, cand, ref_shift, cand_shift + offset))

    return CompareResult(
        reference=ref.path, candidate=cand.path, spec_path=spec.path, time_base=time_base,
        align_method=method, align_signal=align_name, offset=float(offset), align_score=score,
        align_at_limit=at_limit, signals=results, packs=pack_results, notes=notes)


def _pack_result(k: str, clutch: ClutchSpec, ref: _Bag, cand: _Bag, ref_shift: float,
                 cand_shift: float) -> PackResult:
    what = f"clutch metrics of pack {k!r}"
    tr, wr = ref.series("truth/joint_states", "velocity", k, what)
    _, qr = ref.series("truth/joint_states", "effort", k, what)
    tc, wc = cand.series("truth/joint_states", "velocity", k, what)
    _, qc = cand.series("truth/joint_states", "effort", k, what)
    tr, tc = tr + ref_shift, tc + cand_shift
    lo, hi = max(tr[0], tc[0]), min(tr[-1], tc[-1])
    if not hi > lo:
        raise CompareError(f"{cand.path}: {what}: truth/joint_states of the two bags do not "
                           "overlap in time")
    mr = (tr >= lo) & (tr <= hi)
    mc = (tc >= lo) & (tc <= hi)
    temp: dict[str, tuple[np.ndarray, np.ndarray] | None] = {"ref": None, "cand": None}
    for src in ("truth", "sensors"):
        topic = f"{src}/temperature/{k}"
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
