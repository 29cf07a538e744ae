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


def check_bounds(obj: Any) -> None:
    """Check every field of dataclass ``obj`` against its declared bounds.

    Raises :class:`ParamError` for the first violation, then runs ``obj.check()``
    if the dataclass defines one.
    """
    for f in dataclasses.fields(obj):
        meta = f.metadata
        if not meta:
            continue
        value = getattr(obj, f.name)
        choices = meta.get("choices")
        if choices is not None:
            if value not in choices:
                raise ParamError(f.name, f"must be one of {', '.join(choices)}, got {value!r}")
            continue
        values = value if isinstance(value, (list, tuple)) else [value]
        for v in values:
            if not isinstance(v, (int, float)) or isinstance(v, bool):
                continue
            if v != v or v in (float("inf"), float("-inf")):
                raise ParamError(f.name, f"must be finite, got {v!r}")
            lo, hi = meta.get("min"), meta.get("max")
            unit = meta.get("unit", "")
            suffix = f" {unit}" if unit and unit != "-" else ""
            if lo is not None:
                if meta.get("min_exclusive") and not v > lo:
                    raise ParamError(f.name, f"must be > {lo:g}{suffix}, got {v:g}")
                if not meta.get("min_exclusive") and not v >= lo:
                    raise ParamError(f.name, f"must be >= {lo:g}{suffix}, got {v:g}")
            if hi is not None and not v <= hi:
                raise ParamError(f.name, f"must be <= {hi:g}{suffix}, got {v:g}")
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
