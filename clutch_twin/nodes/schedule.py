"""Device periods on a node clock (real time or sim time): catch-up and overrun counts.

No ROS import here.  A device node runs every whole device period that has
become due on its clock since it started, as many in one timer tick as have
elapsed, up to :data:`MAX_CATCH_UP`: physics never freezes while the stamps
run on (DESIGN §6).  A node further behind than that does not integrate the
excess with the inputs it held (a drive torque held for a second would race
the shafts): its clock *slips* -- the schedule's start moves on by the excess,
so its model time (and its stamps) fall behind the node clock by that much,
and every stamped period is still an integrated one.  Every tick that had to
catch up, and every slip, is an *overrun*, counted in :class:`Overruns`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

__all__ = ["MAX_CATCH_UP", "Overruns", "PeriodSchedule", "StampClock"]

#: Periods a late tick integrates at most; beyond, the node's clock slips (module doc).
MAX_CATCH_UP = 20

_NS = 1_000_000_000


@dataclass
class Overruns:
    """How often a node fell behind its clock.

    ``late_ticks``: timer ticks that ran more than one period;
    ``caught_up``: periods run late (beyond the first of such a tick), each
    integrated with the inputs held at that tick; ``max_lag`` [s]: the worst
    delay of a period behind its due time; ``slipped``: periods by which the
    node's model time fell behind its clock (never integrated, never stamped).
    """

    late_ticks: int = 0
    caught_up: int = 0
    max_lag: float = 0.0
    slipped: int = 0

    def add(self, periods: int, lag_ns: int) -> None:
        self.late_ticks += 1
        self.caught_up += periods
        self.max_lag = max(self.max_lag, lag_ns / _NS)

    def text(self) -> str:
        if not self.late_ticks:
            return "no overrun"
        return (f"{self.late_ticks} late tick(s), {self.caught_up} period(s) caught up, "
                f"max lag {self.max_lag * 1e3:.1f} ms, {self.slipped} period(s) slipped")


class PeriodSchedule:
    """Whole device periods due on a node clock since the first :meth:`due` call.

    ``index`` counts the periods run; the model time of period ``index`` is
    ``start_ns + index * period_ns``.  A clock at 0 (sim time before the
    first ``/clock``) starts nothing.  Nothing is ever skipped: a late tick
    returns every elapsed period up to ``max_catch_up``; beyond, the clock
    slips (``start_ns`` moves on, ``first_ns`` keeps the first start).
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
            if n > self.max_catch_up:
                slip = n - self.max_catch_up
                self.start_ns += slip * self.period_ns
                self.overruns.slipped += slip
                n = self.max_catch_up
            self.overruns.add(n - 1, now_ns - first_due)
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
