"""Wet multi-plate clutch pack parameters (moved to :mod:`.elements.wet_pack`)."""
from __future__ import annotations

from .elements.wet_pack import PackParams, WetPack

__all__ = ["PackParams", "WetPack"]
