"""Declaring model parameters once: value, unit, bounds and description.

Every device model takes a dataclass of parameters whose fields are built with
:func:`param`.  The field name is the parameter's name in the ROS params file
(DESIGN §4), the metadata carries its unit, bounds and description, and the
config loader (``clutch_twin.config``) and the nodes read that metadata to
validate and to declare ROS parameters, so nothing is declared twice.

Cross-field rules live in the dataclass's ``check()`` method, which raises
:class:`ParamError` naming the offending field.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence


class ParamError(ValueError):
    """A parameter value is out of its physical range.

    ``key`` is the field name (relative to the model's section), ``reason`` a
    short human sentence.
    """

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason


def param(default: Any, unit: str, doc: str, *, min: float | None = None,
          max: float | None = None, min_exclusive: bool = False,
          choices: Sequence[str] | None = None) -> Any:
    """A dataclass field with unit, bounds and description in its metadata.

    ``min``/``max`` are inclusive unless ``min_exclusive`` (then ``value > min``).
    ``choices`` restricts a string parameter.  Use ``unit="-"`` for dimensionless.
    """
    meta = {"unit": unit, "doc": doc, "min": min, "max": max,
            "min_exclusive": min_exclusive, "choices": tuple(choices) if choices else None}
    if isinstance(default, (list, dict)):
        value = default
        return dataclasses.field(default_factory=lambda: type(value)(value), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


#: per dataclass: (name, choices, min, max, min_exclusive, unit suffix) of every parameter
_PLANS: dict[type, list[tuple[str, Any, Any, Any, bool, str]]] = {}


def _plan(cls: type) -> list[tuple[str, Any, Any, Any, bool, str]]:
    plan = _PLANS.get(cls)
    if plan is None:
        plan = []
        for f in dataclasses.fields(cls):
            meta = f.metadata
            if not meta:
                continue
            unit = meta.get("unit", "")
            plan.append((f.name, meta.get("choices"), meta.get("min"), meta.get("max"),
                         bool(meta.get("min_exclusive")), f" {unit}" if unit and unit != "-" else ""))
        _PLANS[cls] = plan
    return plan


def check_bounds(obj: Any) -> None:
    """Check every field of dataclass ``obj`` against its declared bounds.

    Raises :class:`ParamError` for the first violation, then runs ``obj.check()``
    if the dataclass defines one.
    """
    for name, choices, lo, hi, exclusive, suffix in _plan(type(obj)):
        value = getattr(obj, name)
        if choices is not None:
            if value not in choices:
                raise ParamError(name, f"must be one of {', '.join(choices)}, got {value!r}")
            continue
        values = value if isinstance(value, (list, tuple)) else (value,)
        for v in values:
            if not isinstance(v, (int, float)) or isinstance(v, bool):
                continue
            if isinstance(v, float) and not math.isfinite(v):
                raise ParamError(name, f"must be finite, got {v!r}")
            if lo is not None:
                if exclusive and not v > lo:
                    raise ParamError(name, f"must be > {lo:g}{suffix}, got {v:g}")
                if not exclusive and not v >= lo:
                    raise ParamError(name, f"must be >= {lo:g}{suffix}, got {v:g}")
            if hi is not None and not v <= hi:
                raise ParamError(name, f"must be <= {hi:g}{suffix}, got {v:g}")
    check = getattr(obj, "check", None)
    if callable(check):
        check()


def describe(cls: type) -> list[tuple[str, Any, str, str]]:
    """``(name, default, unit, doc)`` of every parameter of dataclass ``cls``."""
    out = []
    for f in dataclasses.fields(cls):
        if not f.metadata:
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        out.append((f.name, default, f.metadata["unit"], f.metadata["doc"]))
    return out
