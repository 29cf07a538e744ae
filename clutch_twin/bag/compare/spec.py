"""Comparison specs: the YAML of ``clutch-twin compare --signals`` parsed and checked.

:func:`load_spec`/:func:`parse_spec` give a :class:`CompareSpec` (signals,
tolerances, alignment, clutch metrics); bad specs raise :class:`SpecError`
naming the file and key.  :class:`CompareError` is the error of comparing bags.
All keys: ``config/compare/default_spec.yaml``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import yaml

from clutch_twin.bag import metrics as mx

from clutch_twin.bag.topics import (
    BOOL_TYPE,
    FIXED_JOINTS,
    FLOAT64_TYPE,
    FLUID_PRESSURE_TYPE,
    JOINT_STATE_TYPE,
    NAMESPACE,
    TEMPERATURE_TYPE,
    TRUTH_JOINTS,
    bench_topics,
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
        if topic == TRUTH_JOINTS:
            raise SpecError(path, key, f"missing: {TRUTH_JOINTS} needs a joint "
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
