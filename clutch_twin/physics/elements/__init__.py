"""Driveline element types, one module each (``type:`` names in the params file).

Friction elements derive from :class:`~.base.FrictionElement` and register with
:func:`~.registry.register`.  Importing this package imports every module in it,
so a new type is one new file here (no list to edit).
"""
from __future__ import annotations

import importlib
import pkgutil

from .base import ElementError, FrictionElement
from .registry import FRICTION_TYPES, register

for _mod in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    if _mod not in ("base", "registry"):
        importlib.import_module(f"{__name__}.{_mod}")

__all__ = ["ElementError", "FrictionElement", "FRICTION_TYPES", "register"]
