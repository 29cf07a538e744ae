"""A recorded bag for the view: every charted signal decimated, the state as events.

:func:`load_bag` reads the bag once (:func:`clutch_twin.bag.reader.read_topics`) and
returns what the page plays with its time slider: the panels (the same
:func:`~clutch_twin.view.panels.signal_spec` as live), each series decimated to at
most ``rate`` samples per second (the last sample of each ``1/rate`` bin, then
every n-th if a series still has more than ``max_points``) and the state changes
(``controller/status``, ``estop``, ``/diagnostics``) as time-ordered events.  Times
are seconds from the bag's first stamp.  No ROS import.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from clutch_twin.bag.reader import TopicData, read_topics
from clutch_twin.bag.topics import BOOL_TYPE, JOINT_STATE_TYPE, STATUS_TYPE
from clutch_twin.view.panels import (
    DIAGNOSTIC_ARRAY_TYPE, MAX_GENERIC_FIELDS, panel_list, relative, signal_spec)

__all__ = ["load_bag"]


def _signals(td: TopicData) -> dict[str, np.ndarray]:
    """Field key → 1-D column of a topic (JointState split per joint)."""
    if td.msgtype == JOINT_STATE_TYPE:
        out = {}
        for field in ("position", "velocity", "effort"):
            arr = td.fields.get(field)
            if arr is None or arr.ndim != 2:
                continue
            for i, name in enumerate(td.names or []):
                out[f"{field}/{name}"] = arr[:, i]
        return out
    return {k: v for k, v in td.fields.items()
            if isinstance(v, np.ndarray) and v.ndim == 1 and v.dtype.kind in "biuf"}


def decimate(t: np.ndarray, v: np.ndarray, rate: float, max_points: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """The last finite sample of every ``1/rate`` s bin, then at most ``max_points`` of them."""
    v = np.asarray(v, dtype=np.float64)
    ok = np.isfinite(v) & np.isfinite(t)
    t, v = t[ok], v[ok]
    if len(t) > 1:
        bins = np.floor(t * rate).astype(np.int64)
        last = np.r_[bins[1:] != bins[:-1], True]
        t, v = t[last], v[last]
    if len(t) > max_points:
        step = int(np.ceil(len(t) / max_points))
        keep = np.r_[np.arange(0, len(t) - 1, step), len(t) - 1]
        t, v = t[keep], v[keep]
    return t, v


def _diagnostic_events(path: Path, topics: list[str], t0: float) -> list[dict[str, Any]]:
    from clutch_twin.bag.reader import _open

    events: list[dict[str, Any]] = []
    reader = _open(path)
    try:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, log_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            statuses = [{"level": int(s.level), "name": s.name, "message": s.message,
                         "hardware_id": s.hardware_id,
                         "values": {kv.key: kv.value for kv in s.values}} for s in msg.status]
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            t = (stamp if stamp > 0 else log_ns * 1e-9) - t0
            events.append({"t": round(t, 4), "kind": "diagnostics", "data": statuses})
    finally:
        reader.close()
    return events


def load_bag(path: str | Path, namespace: str = "/bench", rate: float = 50.0,
             max_points: int = 20_000) -> dict[str, Any]:
    """The page's data of the bag at ``path`` (see module doc); BagReadError if unreadable."""
    path = Path(path)
    data = read_topics(path)
    starts = [float(td.t[0]) for td in data.values() if len(td)]
    ends = [float(td.t[-1]) for td in data.values() if len(td)]
    t0 = min(starts) if starts else 0.0
    items = []
    points: dict[str, list[list[float]]] = {}
    events: list[dict[str, Any]] = []
    diagnostics: list[str] = []
    for topic, td in sorted(data.items()):
        rel = relative(topic, namespace)
        if td.msgtype == DIAGNOSTIC_ARRAY_TYPE:
            diagnostics.append(topic)
            continue
        if td.msgtype == STATUS_TYPE and rel == "controller/status":
            for t, status in zip(td.t, td.fields["messages"]):
                events.append({"t": round(float(t) - t0, 4), "kind": "status", "data": status})
            continue
        if td.msgtype == BOOL_TYPE and rel == "estop":
            for t, value in zip(td.t, td.fields["data"]):
                events.append({"t": round(float(t) - t0, 4), "kind": "estop",
                               "data": bool(value)})
            continue
        stamped = bool(np.any(td.t != td.log_t))
        generic = 0
        for key, column in _signals(td).items():
            spec = signal_spec(rel, td.msgtype, key)
            if spec is None:
                continue
            if spec.panel.rank >= 80:
                generic += 1
                if generic > MAX_GENERIC_FIELDS:
                    continue
            t, v = decimate(td.t - t0, column, rate, max_points)
            if not len(t):
                continue
            sid = f"{topic}:{key}"
            items.append((sid, spec, stamped))
            points[sid] = [np.round(t, 4).tolist(), v.tolist()]
    if diagnostics:
        events += _diagnostic_events(path, diagnostics, t0)
    events.sort(key=lambda e: e["t"])
    return {"mode": "bag", "bag": str(path), "t0": t0,
            "duration": (max(ends) - t0) if ends else 0.0, "panels": panel_list(items),
            "points": points, "events": events}
