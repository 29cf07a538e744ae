"""A repeat block's ``log_every`` for the DDS recorder (no ROS import).

The in-process dyno (:func:`clutch_twin.bench.centrifugal.run_dyno`) writes no truth,
sensor or accelerometer sample while the program runs a step whose ``Step.log`` is false
(the unlogged cycles of ``log_every``); the commands and ``controller/status`` stay whole.
:class:`LogGate` makes the recorder do the same from what it receives:

* the step in force comes from ``controller/status`` (values ``step``, ``state``; only the
  controller's own status of the program the recorder was given, by name); a step is
  unlogged only while the program is ``running`` (after ``done`` or ``aborted`` everything
  is recorded, so a bag shows the safe state after an abort);
* the time of a switch [ns] is the header stamp of the last ``truth/joint_states`` sample
  the recorder received (RMW reception time) before that status: the bench time at which
  the controller changed step, to about one device period (the status has no stamp);
* a gated message (a ``truth/``, ``sensors/`` or ``internal/`` topic of a stamped type:
  JointState, Temperature, Imu, FluidPressure, Image, WrenchStamped) is kept iff its
  header stamp lies in a logged window ``(start, end]``, as the in-process runner keeps
  the periods and the accelerometers' batched samples; every other message is kept.

Decisions are made a poll at a time (:meth:`LogGate.keep`: every message the recorder
took in one poll, in any topic order), so a status is applied before the samples it
governs however the topics were polled.
"""
from __future__ import annotations

import bisect
import struct
from typing import Sequence

from clutch_twin.bag.messages import CdrError, decode_status
from clutch_twin.bag.topics import (FLUID_PRESSURE_TYPE, IMAGE_TYPE, IMU_TYPE, JOINT_STATE_TYPE,
                                    TEMPERATURE_TYPE, WRENCH_STAMPED_TYPE)
from clutch_twin.programs.executor import RUNNING
from clutch_twin.programs.schema import Program

__all__ = ["GATED_PREFIXES", "STAMPED_TYPES", "LogGate", "header_stamp"]

#: Relative topic prefixes whose stamped samples are left out during unlogged steps.
GATED_PREFIXES = ("truth/", "sensors/", "internal/")

#: Message types whose CDR starts with a std_msgs/Header (stamp at bytes 4..12).
STAMPED_TYPES = frozenset({JOINT_STATE_TYPE, TEMPERATURE_TYPE, IMU_TYPE, IMAGE_TYPE,
                           FLUID_PRESSURE_TYPE, WRENCH_STAMPED_TYPE})

_NS = 1_000_000_000
_LE = struct.Struct("<iI")
_BE = struct.Struct(">iI")
_EPS = 1000          # ns: a sample on a window edge counts as inside (the runner's 1e-9 s)


def header_stamp(data: bytes | memoryview) -> int | None:
    """Header stamp [ns] of a serialized stamped message; None if too short."""
    if len(data) < 12:
        return None
    sec, nsec = (_BE if data[1] == 0 else _LE).unpack_from(data, 4)
    return sec * _NS + nsec


class LogGate:
    """Which received samples a recorder keeps for ``program`` (see the module doc).

    ``namespace`` is the recorder's (``/bench``).  ``windows`` lists the logged spans
    ``[start, end]`` [ns] so far (``end`` None: open).
    """

    def __init__(self, program: Program, namespace: str = "/bench") -> None:
        self.program = program
        self.log = [s.log for s in program.steps]
        pre = namespace.rstrip("/") + "/"
        self.status_topic = pre + "controller/status"
        self.truth_topic = pre + "truth/joint_states"
        self._gated_prefixes = tuple(pre + p for p in GATED_PREFIXES)
        self._gated: dict[str, bool] = {}
        self.logging = True
        self.windows: list[list[int | None]] = [[-1, None]]
        self._starts = [-1]
        self._truth_stamp: int | None = None
        self.foreign = 0              # statuses of another program (not applied)
        self.dropped = 0

    def gated(self, topic: str, msgtype: str) -> bool:
        """True if ``topic`` samples are left out while unlogged."""
        got = self._gated.get(topic)
        if got is None:
            got = self._gated[topic] = (msgtype in STAMPED_TYPES
                                        and topic.startswith(self._gated_prefixes))
        return got

    def keep(self, batch: Sequence[tuple[str, str, bytes, int, int]]) -> list[bool]:
        """Keep flags for one poll's messages ``(topic, msgtype, data, received_ns,
        log_ns)``: ``received_ns`` the RMW reception time (0: unknown, taken as the order
        given), ``log_ns`` the recorder's log stamp (the switch time when no truth sample
        came before a status)."""
        recv = [m[3] for m in batch]
        if any(r <= 0 for r in recv):
            recv = list(range(len(batch)))      # no reception times: the order given
        truth = sorted((recv[i], i) for i, m in enumerate(batch) if m[0] == self.truth_topic)
        status = sorted((recv[i], i) for i, m in enumerate(batch) if m[0] == self.status_topic)
        k = 0
        for r, i in status:
            while k < len(truth) and truth[k][0] <= r:
                self._apply_truth(batch[truth[k][1]][2])
                k += 1
            self._apply_status(batch[i][2], batch[i][4])
        for _, i in truth[k:]:
            self._apply_truth(batch[i][2])
        out = []
        for topic, msgtype, data, _, _ in batch:
            ok = True
            if self.gated(topic, msgtype):
                s = header_stamp(data)
                ok = s is None or self.logged_at(s)
                self.dropped += not ok
            out.append(ok)
        return out

    def logged_at(self, stamp: int) -> bool:
        """True if a sample stamped ``stamp`` [ns] falls in a logged window."""
        j = bisect.bisect_left(self._starts, stamp - _EPS) - 1
        if j < 0:
            return False
        end = self.windows[j][1]
        return end is None or stamp <= end + _EPS

    def _apply_truth(self, data: bytes) -> None:
        s = header_stamp(data)
        if s is not None:
            self._truth_stamp = s

    def _apply_status(self, data: bytes, log_ns: int) -> None:
        try:
            st = decode_status(data)
        except CdrError:
            return
        if st["hardware_id"] != "controller":
            return                      # a device's trip report: no step
        if st["name"] != self.program.name:
            self.foreign += 1
            now = True
        else:
            values = st["values"]
            try:
                step = int(values.get("step", "-1"))
            except ValueError:
                step = -1
            running = values.get("state", st["message"]) == RUNNING
            now = not running or not 0 <= step < len(self.log) or self.log[step]
        if now == self.logging:
            return
        t = self._truth_stamp if self._truth_stamp is not None else int(log_ns)
        if now:
            self.windows.append([t, None])
            self._starts.append(t)
        else:
            self.windows[-1][1] = t
        self.logging = now
