"""Device periods on a node clock (real time or sim time): catch-up and overrun counts.

No ROS import here.  A device node runs every whole device period that has
become due on its clock since it started, as many in one timer tick as have
elapsed, up to :data:`MAX_CATCH_UP`: physics never freezes while the stamps
run on (DESIGN §6), and no period is ever skipped.  A node further behind
runs the rest of its backlog on the following ticks (at most MAX_CATCH_UP per
tick, so one tick never integrates a second of held inputs at once, which
raced the shafts): meanwhile its model time, and its stamps, lag its clock --
the node's clock is slowed until it has caught up.  Every tick that had to
catch up is an *overrun*, counted in :class:`Overruns` with the worst lag.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

__all__ = ["MAX_CATCH_UP", "Overruns", "PeriodSchedule", "StampClock"]

#: Periods a late tick integrates at most; the rest waits for the next ticks (module doc).
MAX_CATCH_UP = 20

_NS = 1_000_000_000


@dataclass
class Overruns:
    """How often a node fell behind its clock.

    ``late_ticks``: timer ticks that ran more than one period;
    ``caught_up``: periods run late (beyond the first of such a tick), each
    integrated with the inputs held at that tick; ``max_lag`` [s]: the worst
    delay of a period behind its due time; ``backlog_ticks``: ticks that left a
    backlog for the next ones (more than MAX_CATCH_UP periods due).
    """

    late_ticks: int = 0
    caught_up: int = 0
    max_lag: float = 0.0
    backlog_ticks: int = 0

    def add(self, periods: int, lag_ns: int) -> None:
        self.late_ticks += 1
        self.caught_up += periods
        self.max_lag = max(self.max_lag, lag_ns / _NS)

    def text(self) -> str:
        if not self.late_ticks:
            return "no overrun"
        return (f"{self.late_ticks} late tick(s), {self.caught_up} period(s) caught up, "
                f"max lag {self.max_lag * 1e3:.1f} ms, {self.backlog_ticks} tick(s) left a backlog")


class PeriodSchedule:
    """Whole device periods due on a node clock since the first :meth:`due` call.

    ``index`` counts the periods run; the model time of period ``index`` is
    ``start_ns + index * period_ns``.  A clock at 0 (sim time before the
    first ``/clock``) starts nothing.  Nothing is ever skipped: a late tick
    returns every elapsed period up to ``max_catch_up``; the rest stays due
    for the next ticks (``first_ns`` = ``start_ns``, kept for reports).
    """

    def __init__(self, period: float, gate: Callable[[int], bool] | None = None,
                 max_catch_up: int = MAX_CATCH_UP) -> None:
        self.period_ns = int(round(period * _NS))
        self.max_catch_up = max_catch_up
        self.first_ns: int | None = None
        self.start_ns: int | None = None
        self.index = 0
        self.overruns = Overruns()
        #: lockstep: ``gate(stamp_ns)`` says whether the next period may run (one at a time)
        self.gate = gate

    @property
    def late_ticks(self) -> int:
        return self.overruns.late_ticks

    def due(self, now_ns: int) -> int:
        """Number of periods to run now (every elapsed one)."""
        if self.start_ns is None:
            if now_ns <= 0:
                return 0
            self.start_ns = self.first_ns = now_ns
            return 0
        if self.gate is not None:
            nxt = self.start_ns + (self.index + 1) * self.period_ns
            return 1 if now_ns >= nxt and self.gate(nxt) else 0
        n = (now_ns - self.start_ns) // self.period_ns - self.index
        if n <= 0:
            return 0
        if n > 1:
            first_due = self.start_ns + (self.index + 1) * self.period_ns
            self.overruns.add(min(n, self.max_catch_up) - 1, now_ns - first_due)
            if n > self.max_catch_up:
                self.overruns.backlog_ticks += 1
                n = self.max_catch_up
        return n

    def next_stamp(self) -> int:
        """Advance one period; the model time at its end [ns]."""
        self.index += 1
        assert self.start_ns is not None
        return self.start_ns + self.index * self.period_ns

    @property
    def stamp_ns(self) -> int:
        """Model time of the last period run [ns] (0 before the start)."""
        return 0 if self.start_ns is None else self.start_ns + self.index * self.period_ns


class StampClock:
    """Time between the stamps of one truth stream, and the publish slots of a rate.

    :meth:`dt` is the time [s] since the previous stamp (``first_dt`` for the
    first one), None when the stamp is not after it (rejected);
    :meth:`due` is True when the stamp lies in a new period of ``rate`` [Hz]
    (``stamp // (1/rate)`` changed), i.e. when a sensor reading is published.
    """

    def __init__(self, rate: float, first_dt: float) -> None:
        self._slot_ns = max(1, int(round(_NS / rate)))
        self._first_dt = first_dt
        self._last: int | None = None
        self._slot: int | None = None

    def dt(self, stamp_ns: int) -> float | None:
        last = self._last
        if last is None:
            self._last = stamp_ns
            return self._first_dt
        if stamp_ns <= last:
            return None
        self._last = stamp_ns
        return (stamp_ns - last) / _NS

    def due(self, stamp_ns: int) -> bool:
        slot = stamp_ns // self._slot_ns
        if slot == self._slot:
            return False
        self._slot = slot
        return True
