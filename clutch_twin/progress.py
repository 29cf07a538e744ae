"""Progress bars for long work (sweeps, imports, exports, long runs).

:func:`progress` wraps an iterable (or counts ``total`` units by hand) with a
tqdm bar on standard error when that is a terminal; it is silent when
``quiet`` is true, when standard error is not a terminal (CI logs, pipes) or
when ``CI`` is set in the environment.  Without tqdm installed it is silent too.
"""
from __future__ import annotations

import os
import sys
from typing import Any, Iterable, Iterator, TypeVar

T = TypeVar("T")


def enabled(quiet: bool = False) -> bool:
    """True when a bar should be drawn: a terminal, not ``--quiet``, not CI."""
    if quiet or os.environ.get("CI"):
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class _Silent:
    """The no-op stand-in for a tqdm bar (same methods used here)."""

    def __init__(self, iterable: Iterable[Any] | None = None, **_: Any) -> None:
        self._it = iterable

    def __iter__(self) -> Iterator[Any]:
        return iter(self._it if self._it is not None else ())

    def update(self, n: float = 1) -> None:
        pass

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> "_Silent":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def progress(iterable: Iterable[T] | None = None, *, total: float | None = None, desc: str = "",
             unit: str = "it", quiet: bool = False, delay: float = 0.0) -> Any:
    """A tqdm bar over ``iterable`` (or a manual one of ``total`` units), or a silent stand-in.

    ``delay`` [s]: the bar appears only once the work has taken that long
    (short work stays silent).
    """
    if enabled(quiet):
        try:
            from tqdm import tqdm
        except ImportError:
            return _Silent(iterable)
        return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr,
                    dynamic_ncols=True, leave=False, delay=delay)
    return _Silent(iterable)
