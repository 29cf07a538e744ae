"""Driveline element types, one module each (``type:`` names in the params file).

Friction elements derive from :class:`~.base.FrictionElement` and register with
:func:`~.registry.register`; importing this package imports every type module.
"""
from __future__ import annotations

from .base import ElementError, FrictionElement
from .registry import FRICTION_TYPES, register
import importlib as _importlib
import pkgutil as _pkgutil

for _mod in _pkgutil.iter_modules(__path__):   # every type module registers itself
    if _mod.name not in ("base", "registry"):
        _importlib.import_module(f"{__name__}.{_mod.name}")

__all__ = ["ElementError", "FrictionElement", "FRICTION_TYPES", "register"]
