"""``clutch-twin analyze NAME BAG ...``: the analyses of this package, found by name.

Every module of :mod:`clutch_twin.analysis` that defines ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int`` becomes a sub-verb, so a new
analysis is a new module and nothing else.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
from types import ModuleType

from . import __path__ as _PKG_PATH

_SKIP = {"cli"}


def analyses() -> dict[str, ModuleType]:
    """``{NAME: module}`` of every analysis module, sorted by name."""
    found: dict[str, ModuleType] = {}
    for info in pkgutil.iter_modules(_PKG_PATH):
        if info.name in _SKIP or info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{__package__}.{info.name}")
        name = getattr(mod, "NAME", None)
        if isinstance(name, str) and callable(getattr(mod, "run", None)) \
                and callable(getattr(mod, "add_arguments", None)):
            found[name] = mod
    return dict(sorted(found.items()))


def add_analyze_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``clutch-twin analyze`` with one sub-verb per analysis module."""
    p = sub.add_parser("analyze", help="offline analyses of a bag (" + ", ".join(analyses()) + ")")
    verbs = p.add_subparsers(dest="analysis", required=True)
    for name, mod in analyses().items():
        q = verbs.add_parser(name, help=getattr(mod, "HELP", ""))
        mod.add_arguments(q)
        q.set_defaults(func=mod.run)
