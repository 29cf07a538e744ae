"""Program steps and shift phases as time bands (for shading a plot).

Program steps come from ``controller/status`` (values ``step``/``step_name``):
one band per step from the first message naming it to the next step's first
message (the last step ends with the last status message).

Shift phases of one pack, per engagement (an interval in which its valve or
actuator command is above :data:`COMMAND_ON`; the whole record for a pack
without a command topic, e.g. a centrifugal clutch), from its slip speed and
friction torque in ``truth/joint_states``:

* ``fill``: command on until ``|T|`` first reaches the torque threshold
  (5 % of the pack's peak ``|T|``, at least 1 N·m): the piston strokes, no torque;
* ``torque phase``: torque rises while the slip speed has not yet moved: until
  ``|slip|`` first falls 5 % below its value at the torque onset (speed change begins);
* ``inertia phase``: the speeds change until lock-up (``|slip|`` below the lock
  threshold, :func:`clutch_twin.bag.metrics.lockup_time`);
* ``locked``: from lock-up until the command drops or ``|slip|`` rises above the threshold.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from clutch_twin.bag.metrics import lockup_time

COMMAND_ON = 0.05
"""Valve/actuator command [0..1] above which a pack counts as commanded on."""

PHASES: tuple[str, ...] = ("fill", "torque phase", "inertia phase", "locked")


@dataclass(frozen=True)
class Band:
    """A shaded interval ``[t0, t1)`` [s from the bag start] with its label."""

    t0: float
    t1: float
    label: str


def program_steps(t: np.ndarray, messages: Sequence[dict[str, Any]]) -> list[Band]:
    """One band per program step seen on ``controller/status`` (``t`` [s] per message)."""
    bands: list[Band] = []
    current: tuple[str, float] | None = None
    for ti, msg in zip(t, messages):
        values = msg.get("values", {}) if isinstance(msg, dict) else {}
        state = values.get("state", msg.get("message", "") if isinstance(msg, dict) else "")
        step = values.get("step", "")
        name = values.get("step_name", "") or (f"step {step}" if step not in ("", None) else "")
        if state != "running" or not name:
            if current is not None:
                bands.append(Band(current[1], float(ti), current[0]))
                current = None
            continue
        key = f"{step}: {name}" if step not in ("", None) else name
        if current is None or current[0] != key:
            if current is not None:
                bands.append(Band(current[1], float(ti), current[0]))
            current = (key, float(ti))
    if current is not None and len(t):
        bands.append(Band(current[1], float(t[-1]), current[0]))
    return [b for b in bands if b.t1 > b.t0]


def _on_intervals(t: np.ndarray, cmd: tuple[np.ndarray, np.ndarray] | None
                  ) -> list[tuple[float, float]]:
    if cmd is None:
        return [(float(t[0]), float(t[-1]))] if len(t) else []
    ct, cv = (np.asarray(a, dtype=np.float64) for a in cmd)
    on = np.nan_to_num(cv) > COMMAND_ON
    out = []
    start = None
    for ti, o in zip(ct, on):
        if o and start is None:
            start = float(ti)
        elif not o and start is not None:
            out.append((start, float(ti)))
            start = None
    if start is not None:
        out.append((start, float(max(t[-1], ct[-1]))))
    return out


def shift_phases(t: np.ndarray, slip: np.ndarray, torque: np.ndarray,
                 cmd: tuple[np.ndarray, np.ndarray] | None, lock_threshold: float = 1.0
                 ) -> list[Band]:
    """Fill / torque / inertia / locked bands of one pack (see the module docstring).

    ``t`` [s], ``slip`` [rad/s], ``torque`` [N·m] share stamps; ``cmd`` is the
    (t, value) of its command topic or None.
    """
    t = np.asarray(t, dtype=np.float64)
    w = np.abs(np.nan_to_num(np.asarray(slip, dtype=np.float64)))
    tq = np.abs(np.nan_to_num(np.asarray(torque, dtype=np.float64)))
    if t.size < 2:
        return []
    thr = max(0.05 * float(np.max(tq)), 1.0)
    bands: list[Band] = []
    for a, b in _on_intervals(t, cmd):
        i0, i1 = np.searchsorted(t, [a, b])
        if i1 - i0 < 2:
            continue
        seg_t, seg_w, seg_tq = t[i0:i1], w[i0:i1], tq[i0:i1]
        hit = np.flatnonzero(seg_tq >= thr)
        if hit.size == 0:
            bands.append(Band(a, b, "fill"))
            continue
        k = int(hit[0])
        t_torque = float(seg_t[k])
        if t_torque > a:
            bands.append(Band(a, t_torque, "fill"))
        if seg_w[k] <= lock_threshold:
            t_lock: float | None = t_torque
        else:
            moving = np.flatnonzero(seg_w[k:] < 0.95 * seg_w[k])
            t_inertia = float(seg_t[k + int(moving[0])]) if moving.size else b
            bands.append(Band(t_torque, t_inertia, "torque phase"))
            t_lock = lockup_time(seg_t, seg_w, lock_threshold, after=t_inertia) \
                if moving.size else None
            bands.append(Band(t_inertia, t_lock if t_lock is not None else b, "inertia phase"))
        if t_lock is not None:
            j = int(np.searchsorted(seg_t, t_lock))
            slipping = np.flatnonzero(seg_w[j:] > lock_threshold)
            t_end = float(seg_t[j + int(slipping[0])]) if slipping.size else b
            bands.append(Band(t_lock, t_end, "locked"))
    return [bnd for bnd in bands if bnd.t1 > bnd.t0]
