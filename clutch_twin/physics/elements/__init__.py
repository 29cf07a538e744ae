"""Driveline element types, one module each (``type:`` names in the params file).

Friction elements derive from :class:`~.base.FrictionElement` and register with
:func:`~.registry.register`; importing this package imports every type module.
"""
from __future__ import annotations

from .base import ElementError, FrictionElement
from .registry import FRICTION_TYPES, register
from . import brake, msl, wet_pack  # noqa: F401,E402 - registers the types

__all__ = ["ElementError", "FrictionElement", "FRICTION_TYPES", "register"]
