"""Study axes (``--vary``) and designs: full-factorial grids, Latin hypercube and Sobol samples.

``--vary KEY=V1,V2,...`` is a list axis (full factorial, ``--design grid``, the
default); ``--vary KEY=LO:HI`` a range axis, sampled by ``--design lhs:N`` or
``sobol:N`` (``scipy.stats.qmc``, scrambled, seeded by ``--design-seed``).  KEY
is a bench parameter (``NODE.PARAM``) or a program value (``program.PATH``).
"""
from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass
from typing import Sequence

from ..config import ConfigError

DESIGNS = ("grid", "lhs", "sobol")
_DESIGN = re.compile(r"^(grid|lhs|sobol)(?::(\d+))?$")


@dataclass(frozen=True)
class Axis:
    """One varied key: ``values`` (list axis) or ``lo``..``hi`` (range axis)."""

    key: str
    values: tuple[str, ...] | None = None
    lo: float | None = None
    hi: float | None = None

    @property
    def is_range(self) -> bool:
        return self.values is None


def _float(text: str, opt: str, item: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ConfigError(opt, item, f"range bound {text.strip()!r} is not a number") from None
    if not math.isfinite(v):
        raise ConfigError(opt, item, f"range bound {text.strip()!r} must be finite")
    return v


def parse_axis(item: str, opt: str = "--vary", *, ranges_only: bool = False) -> Axis:
    """``"a.b=1,2"`` -> list axis; ``"a.b=1:2"`` -> range axis; ConfigError on bad syntax."""
    key, sep, values = item.partition("=")
    key = key.strip()
    example = ("NODE.PARAM=LO:HI (e.g. clutch_plant.k1.mu_slip=0.02:0.2)" if ranges_only else
               "NODE.PARAM=V1,V2,... or NODE.PARAM=LO:HI (e.g. solenoid_valve.k1.line_pressure=3e6,4e6)")
    if not sep or "." not in key or not values.strip():
        raise ConfigError(opt, item, f"expected {example}")
    if ":" in values and "," not in values and not values.strip().startswith("{"):
        lo_s, _, hi_s = values.partition(":")
        lo, hi = _float(lo_s, opt, item), _float(hi_s, opt, item)
        if not lo < hi:
            raise ConfigError(opt, item, f"empty range: LO ({lo:g}) must be < HI ({hi:g})")
        return Axis(key, None, lo, hi)
    if ranges_only:
        raise ConfigError(opt, item, f"expected {example}")
    vals = tuple(v.strip() for v in values.split(",") if v.strip())
    if not vals:
        raise ConfigError(opt, item, f"expected {example}")
    return Axis(key, vals)


def parse_axes(items: Sequence[str], opt: str = "--vary") -> list[Axis]:
    axes = [parse_axis(i, opt) for i in items]
    seen: set[str] = set()
    for a in axes:
        if a.key in seen:
            raise ConfigError(opt, a.key, "varied twice")
        seen.add(a.key)
    return axes


def parse_design(text: str) -> tuple[str, int | None]:
    """``"grid"`` -> ("grid", None); ``"lhs:20"`` -> ("lhs", 20)."""
    m = _DESIGN.match(text.strip())
    if not m or (m.group(1) != "grid" and not m.group(2)) or (m.group(1) == "grid" and m.group(2)):
        raise ConfigError("--design", text, "expected grid, lhs:N or sobol:N")
    n = int(m.group(2)) if m.group(2) else None
    if n is not None and n < 1:
        raise ConfigError("--design", text, "N must be >= 1")
    return m.group(1), n


def fmt_value(v: float) -> str:
    """A sampled value as an override string (round trip exact)."""
    return repr(float(v))


def design_points(axes: Sequence[Axis], design: str = "grid", n: int | None = None,
                  seed: int = 0) -> list[list[tuple[str, str]]]:
    """The study's points, each a list of ``(key, value text)``."""
    if design == "grid":
        for a in axes:
            if a.is_range:
                raise ConfigError("--vary", f"{a.key}={a.lo:g}:{a.hi:g}",
                                  "a range axis needs --design lhs:N or sobol:N (grid takes V1,V2,...)")
        return [list(zip([a.key for a in axes], combo))
                for combo in itertools.product(*[a.values for a in axes])]
    for a in axes:
        if not a.is_range:
            raise ConfigError("--vary", f"{a.key}={','.join(a.values or ())}",
                              f"--design {design} samples ranges: give {a.key}=LO:HI")
    import warnings

    from scipy.stats import qmc
    d = len(axes)
    if design == "lhs":
        sampler = qmc.LatinHypercube(d=d, seed=seed)
        unit = sampler.random(n)
    else:
        sampler = qmc.Sobol(d=d, scramble=True, seed=seed)
        with warnings.catch_warnings():
            # N need not be a power of two (the balance properties are then approximate)
            warnings.simplefilter("ignore", UserWarning)
            unit = sampler.random(n)
    lo = [a.lo for a in axes]
    hi = [a.hi for a in axes]
    scaled = qmc.scale(unit, lo, hi)
    return [[(a.key, fmt_value(row[j])) for j, a in enumerate(axes)] for row in scaled]
