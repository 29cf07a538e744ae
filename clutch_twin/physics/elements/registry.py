"""Element types by their params-file ``type:`` name."""
from __future__ import annotations

from typing import TypeVar

T = TypeVar("T", bound=type)

#: friction element classes by ``type_name``
FRICTION_TYPES: dict[str, type] = {}


def register(cls: T) -> T:
    """Class decorator: make a friction element type available as ``type: <type_name>``."""
    name = getattr(cls, "type_name", "")
    if not name:
        raise TypeError(f"{cls.__name__}: set type_name")
    if name in FRICTION_TYPES and FRICTION_TYPES[name] is not cls:
        raise TypeError(f"element type {name!r} registered twice")
    FRICTION_TYPES[name] = cls
    return cls
