"""Safety mechanics of the DDS bench: the command watchdog and the e-stop latch (no ROS import).

Watchdog (``solenoid_valve``, ``drive_motor``; :class:`Watchdog`): armed by an
accepted command or a ``controller/status`` running; fed by every accepted
command and by the controller's ``internal/heartbeat`` (published at its own
rate from a timer of its own, whatever the program does).  Once armed, a
silence longer than ``watchdog_timeout`` trips it -- when the controller is
*dead*: gone from the ROS graph (no publisher left on the heartbeat and
command topics) or silent for more than :data:`STARVED_FACTOR` (10) timeouts.  A
controller still in the graph that falls silent for less than that is taken
as *starved* (a loaded machine, a ros2 CLI tool starting up): no trip, the
stall is counted (``starved``) and reported on ``/diagnostics``.  A node that
was itself not running for more than half the timeout first takes what was
queued meanwhile (the check is deferred once).

E-stop latch (:class:`EstopLatch`, hosted by ``clutch_plant``, present in
every bench): subscribes the public ``estop`` (reliable, volatile: what
``ros2 topic pub --once`` offers) and republishes every change on
``internal/estop`` (reliable, transient-local, depth 1): every device, and a
device that (re)joins late, gets the current stop state from there.  The
devices also take the public ``estop`` directly (no extra hop), and a device
that received a stop directly publishes it once more on ``estop``: a one-shot
publisher sends as soon as ONE subscription matched, which may have been a
device and not the latch; the repeated stop reaches the latch, which relays
it to every device.  A release is never repeated (a late repeat must not
undo a new stop); a release the latch missed leaves the latched state at
stop (the safe side) until the next release.
"""
from __future__ import annotations

from clutch_twin.programs.executor import ABORTED, DONE, RUNNING

__all__ = ["EstopLatch", "STARVED_FACTOR", "Watchdog"]

#: A controller in the graph but silent for less than this many watchdog timeouts is starved.
STARVED_FACTOR = 10

_NS = 1_000_000_000


class Watchdog:
    """Command/heartbeat watchdog; times in ns of the node clock (module doc).

    ``armed``: watching; ``held``: disarmed by a status done/aborted (or a
    trip) until a status running or an estop release; nothing arms it while
    an estop is active.  ``starved`` counts silences longer than the timeout
    that did not trip (the controller was still in the graph).
    """

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self._timeout_ns = int(round(timeout * _NS))
        self.armed = False
        self.held = False
        self.estopped = False
        self.last_ns = 0
        self.trips = 0
        self.starved = 0
        self._in_stall = False
        self._last_check = 0

    @property
    def state(self) -> str:
        """off, armed, held, estop or tripped (for ``/diagnostics``)."""
        if self.estopped:
            return "estop"
        if self.armed:
            return "armed"
        if self.trips:
            return "tripped"
        return "held" if self.held else "off"

    def command(self, now_ns: int) -> None:
        """An accepted command arrived."""
        self.last_ns = now_ns
        self._in_stall = False
        if not (self.held or self.estopped):
            self.armed = True

    def heartbeat(self, now_ns: int) -> None:
        """A controller heartbeat arrived: the controller lives (it does not arm)."""
        self.last_ns = now_ns
        self._in_stall = False

    def status(self, state: str, now_ns: int) -> None:
        """A ``controller/status`` in ``state`` arrived."""
        if state == RUNNING:
            self.held = False
            if not (self.armed or self.estopped):
                self.armed = True
                self.last_ns = now_ns
        elif state in (DONE, ABORTED):
            self.armed = False
            self.held = True

    def estop(self, active: bool) -> None:
        """No watching during an estop; its release clears the hold."""
        self.estopped = active
        self.armed = False
        if not active:
            self.held = False

    def check(self, now_ns: int, controller_present: bool = False) -> float | None:
        """Seconds of silence when the watchdog trips now, else None.

        ``controller_present``: a heartbeat or command publisher is still in
        the ROS graph (the caller asks the graph only when this matters, see
        :meth:`silent`).
        """
        gap = now_ns - self._last_check if self._last_check else 0
        self._last_check = now_ns
        silence = now_ns - self.last_ns
        if not (self.armed and silence > self._timeout_ns):
            return None
        if gap > self._timeout_ns // 2 and silence <= 2 * self._timeout_ns:
            return None                 # we were starved ourselves: take the queue first
        if controller_present and silence <= STARVED_FACTOR * self._timeout_ns:
            if not self._in_stall:
                self._in_stall = True
                self.starved += 1
            return None
        self.armed = False
        self.held = True
        self.trips += 1
        return silence / _NS

    def silent(self, now_ns: int) -> bool:
        """True when armed and silent beyond the timeout (then :meth:`check` needs the graph)."""
        return self.armed and now_ns - self.last_ns > self._timeout_ns


class EstopLatch:
    """The stop state relayed from ``estop`` to ``internal/estop`` (module doc).

    :meth:`update` returns the state to republish, or None when unchanged.
    """

    def __init__(self) -> None:
        self.active: bool | None = None
        self.changes = 0

    def update(self, active: bool) -> bool | None:
        if active == self.active:
            return None
        self.active = active
        self.changes += 1
        return active
