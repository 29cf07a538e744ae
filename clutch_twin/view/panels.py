"""What the view shows, without ROS: panels from the topics present, series buffers, bench state.

A *signal* is one number of one topic, named by a field key:

* sensor_msgs/JointState: ``position/<joint>``, ``velocity/<joint>``, ``effort/<joint>``;
* FluidPressure ``fluid_pressure``, Temperature ``temperature``, Float64/Bool ``data``;
* other types: dotted attribute names (``wrench.force.z``, ``linear_acceleration.x``).

:func:`signal_spec` puts a signal on a panel (a strip chart) by its topic and type, so
every bench gets its charts from the topics it has (DESIGN §3: ``truth/plates/<k>``,
``sensors/clamp_load/<k>``, ``sensors/acceleration/<name>``, ``load_motor/*`` ...).
``estop``, ``controller/status`` and ``/diagnostics`` are state, not charts
(:class:`BenchState`).  :class:`ViewModel` holds both for the live view: the recent
history per series (``window`` [s], at most ``rate`` [Hz] per series) and what is new
since the last :meth:`ViewModel.take_update_locked`.
"""
from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from clutch_twin.bag.topics import (
    BOOL_TYPE, CLOCK_TYPE, FLOAT64_TYPE, FLUID_PRESSURE_TYPE, JOINT_STATE_TYPE, STATUS_TYPE,
    TEMPERATURE_TYPE)

__all__ = ["BenchState", "DIAGNOSTICS", "DIAGNOSTIC_ARRAY_TYPE", "Panel", "SignalSpec",
           "ViewModel", "panel_list", "panel_order", "relative", "signal_spec"]

DIAGNOSTICS = "/diagnostics"
DIAGNOSTIC_ARRAY_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
IMU_TYPE = "sensor_msgs/msg/Imu"
STATE_TOPICS = ("estop", "controller/status")
#: types never charted (state, clock, the twin's internal wiring info)
NOT_CHARTED = {STATUS_TYPE, DIAGNOSTIC_ARRAY_TYPE, CLOCK_TYPE}
#: at most this many signals of a topic of a type the view does not know
MAX_GENERIC_FIELDS = 8

COMMAND_UNITS = {
    "motor/speed_command": "rad/s", "motor/torque_limit": "N·m",
    "brake/current_command": "A", "load_motor/speed_command": "rad/s",
    "load_motor/torque_command": "N·m",
}
_JOINT_QUANTITY = {"position": ("angle", "rad"), "velocity": ("speed", "rad/s"),
                   "effort": ("torque", "N·m")}
_PLATE_QUANTITY = {"position": ("position", "m"), "velocity": ("velocity", "m/s"),
                   "effort": ("axial force", "N")}


@dataclass(frozen=True)
class Panel:
    """One strip chart: ``id`` (stable key), ``title``, ``unit`` of its y axis, sort ``rank``."""

    id: str
    title: str
    unit: str
    rank: int


@dataclass(frozen=True)
class SignalSpec:
    """Where a signal is drawn: its ``panel`` and ``label`` (the legend)."""

    panel: Panel
    label: str


def relative(topic: str, namespace: str = "/bench") -> str:
    """``topic`` without the bench namespace (``/bench/estop`` → ``estop``); others unchanged."""
    prefix = namespace.rstrip("/") + "/"
    return topic[len(prefix):] if prefix != "/" and topic.startswith(prefix) else topic


def panel_order(panel: Panel) -> tuple[int, str]:
    return panel.rank, panel.title


def signal_spec(rel: str, msgtype: str, field: str) -> SignalSpec | None:
    """The panel and legend of signal ``field`` of topic ``rel`` (namespace-relative), or None.

    None for what is not charted: state topics, the clock, the internal wiring,
    JointState positions of rotating joints (angles grow without bound), unknown
    fields of known types.
    """
    if msgtype in NOT_CHARTED or rel in STATE_TOPICS or rel.startswith("internal/"):
        return None
    if msgtype == JOINT_STATE_TYPE:
        quantity, _, joint = field.partition("/")
        if rel.startswith("truth/plates/"):
            name, unit = _PLATE_QUANTITY.get(quantity, (None, ""))
            rank = 60
        else:
            if quantity == "position":
                return None
            name, unit = _JOINT_QUANTITY.get(quantity, (None, ""))
            rank = 10 if quantity == "velocity" else 20
        if name is None or not joint:
            return None
        if rel.startswith("sensors/"):
            group, _, _ = rel.rpartition("/")
            return SignalSpec(Panel(f"{group}#{quantity}", f"measured {name}", unit, rank),
                              joint)
        return SignalSpec(Panel(f"{rel}#{quantity}", f"{rel} {name}", unit, rank + 1), joint)
    if msgtype == FLUID_PRESSURE_TYPE:
        if field != "fluid_pressure":
            return None
        return SignalSpec(Panel("pressure", "piston pressure", "Pa", 30), rel)
    if msgtype == TEMPERATURE_TYPE:
        if field != "temperature":
            return None
        return SignalSpec(Panel("temperature", "plate temperature", "°C", 40), rel)
    if msgtype in (FLOAT64_TYPE, BOOL_TYPE):
        if field != "data":
            return None
        parts = rel.split("/")
        if len(parts) == 3 and parts[0] in ("valve", "actuator") and parts[2] == "command":
            return SignalSpec(Panel(f"{parts[0]}_commands", f"{parts[0]} commands", "-", 50),
                              parts[1])
        unit = COMMAND_UNITS.get(rel, "-" if msgtype == BOOL_TYPE else "")
        return SignalSpec(Panel(rel, rel, unit, 55), "value")
    if msgtype == WRENCH_TYPE:
        if rel.startswith("sensors/clamp_load/"):
            if field != "wrench.force.z":
                return None
            return SignalSpec(Panel("clamp_load", "clamp load", "N", 35), rel.rsplit("/", 1)[1])
        if not field.startswith("wrench."):
            return None
        return SignalSpec(Panel(rel, rel, "", 70), field[len("wrench."):])
    if msgtype == IMU_TYPE:
        if not field.startswith("linear_acceleration."):
            return None
        return SignalSpec(Panel(rel, f"{rel} acceleration", "m/s²", 65), field.rsplit(".", 1)[1])
    return SignalSpec(Panel(rel, rel, "", 80), field)


def panel_list(items: Iterable[tuple[str, SignalSpec, bool]]) -> list[dict[str, Any]]:
    """The page's panel list from ``(series id, spec, stamped)``: panels sorted, series by label.

    ``stamped`` marks series whose times are header stamps (the page measures its
    update latency on those).
    """
    panels: dict[str, tuple[Panel, list[dict[str, Any]]]] = {}
    for sid, spec, stamped in items:
        p = spec.panel
        panels.setdefault(p.id, (p, []))[1].append(
            {"id": sid, "label": spec.label, "stamped": stamped})
    out = []
    for p, series in sorted(panels.values(), key=lambda ps: panel_order(ps[0])):
        series.sort(key=lambda s: s["label"])
        out.append({"id": p.id, "title": p.title, "unit": p.unit, "series": series})
    return out


def finite(value: Any) -> float | None:
    """``value`` as a float, or None if it is not a finite number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


# ------------------------------------------------------------------ state


def status_entry(status: Mapping[str, Any], t: float) -> dict[str, Any]:
    """A decoded DiagnosticStatus (:func:`clutch_twin.bag.messages.decode_status`) for the page."""
    return {"name": status.get("name", ""), "level": int(status.get("level", 0)),
            "message": status.get("message", ""), "hardware_id": status.get("hardware_id", ""),
            "values": dict(status.get("values", {})), "t": t}


class BenchState:
    """Program state, device trips, estop and ``/diagnostics``, as the page shows them.

    ``controller/status`` carries two kinds of message: the controller's program
    status (it has a ``step`` value) and the trip of a device node (interlock or
    watchdog: ``hardware_id`` = the node, state aborted, ``reason``).
    """

    def __init__(self) -> None:
        self.program: dict[str, Any] | None = None
        self.trips: dict[str, dict[str, Any]] = {}
        self.estop: dict[str, Any] | None = None
        self.diagnostics: dict[str, dict[str, Any]] = {}

    def on_status(self, status: Mapping[str, Any], t: float) -> None:
        entry = status_entry(status, t)
        values = entry["values"]
        if "step" in values or entry["hardware_id"] in ("controller", ""):
            entry["state"] = values.get("state") or entry["message"]
            entry["step"] = values.get("step", "")
            entry["step_name"] = values.get("step_name", "")
            entry["reason"] = values.get("reason", "")
            self.program = entry
        else:
            self.trips[entry["hardware_id"]] = {"reason": values.get("reason", entry["message"]),
                                                "state": values.get("state", entry["message"]),
                                                "t": t}

    def on_estop(self, active: bool, t: float) -> None:
        self.estop = {"active": bool(active), "t": t}
        if not active:
            self.trips.clear()   # an estop release resets the bench (DESIGN §3, wiring.py)

    def on_diagnostics(self, statuses: Iterable[Mapping[str, Any]], t: float) -> None:
        for status in statuses:
            entry = status_entry(status, t)
            self.diagnostics[entry["name"] or entry["hardware_id"]] = entry

    def as_dict(self) -> dict[str, Any]:
        return {"program": self.program, "trips": dict(self.trips), "estop": self.estop,
                "diagnostics": dict(sorted(self.diagnostics.items()))}


# ------------------------------------------------------------------ live model


class _Series:
    __slots__ = ("sid", "spec", "stamped", "points", "pending", "last_t")

    def __init__(self, sid: str, spec: SignalSpec, stamped: bool, maxlen: int) -> None:
        self.sid = sid
        self.spec = spec
        self.stamped = stamped
        self.points: deque[tuple[float, float]] = deque(maxlen=maxlen)
        self.pending: list[tuple[float, float]] = []
        self.last_t = -math.inf


class ViewModel:
    """Thread-safe series history and bench state of the live view.

    :meth:`add` (from the subscriber node) appends a sample of a topic; a series
    keeps at most one sample per ``1/rate`` s and the last ``window`` s.
    :meth:`take_update_locked` (from the server's broadcaster) returns what changed,
    :meth:`snapshot_locked` everything for a new page; the server calls both with
    :attr:`lock` held and registers a new page under it, so a page neither misses
    nor doubles a sample.
    """

    def __init__(self, window: float = 30.0, rate: float = 50.0,
                 namespace: str = "/bench") -> None:
        if not window > 0 or not rate > 0:
            raise ValueError(f"window and rate must be > 0, got {window} s and {rate} Hz")
        self.window = window
        self.rate = rate
        self.namespace = namespace
        self.lock = threading.Lock()
        self.state = BenchState()
        self.topics: dict[str, str] = {}
        self._series: dict[str, _Series] = {}
        self._specs: dict[tuple[str, str], _Series | None] = {}
        self._min_dt = 0.999 / rate
        self._maxlen = int(math.ceil(window * rate)) + 1
        self._panels_changed = False
        self._state_changed = False
        self._transitions: list[str] = []
        self.samples = 0

    # ---- feeding
    def add(self, topic: str, msgtype: str, t: float, fields: Mapping[str, float],
            stamped: bool) -> None:
        """One message of ``topic``: ``fields`` (field key → value) at ``t`` [s]."""
        with self.lock:
            self.topics.setdefault(topic, msgtype)
            for key, value in fields.items():
                series = self._specs.get((topic, key), False)
                if series is False:
                    series = self._new_series(topic, msgtype, key, stamped)
                if series is None:
                    continue
                if t - series.last_t < self._min_dt and t >= series.last_t:
                    continue
                x = finite(value)
                if x is None:
                    continue
                series.last_t = t
                series.points.append((t, x))
                series.pending.append((t, x))
                self.samples += 1

    def _new_series(self, topic: str, msgtype: str, key: str, stamped: bool) -> _Series | None:
        rel = relative(topic, self.namespace)
        spec = signal_spec(rel, msgtype, key)
        if spec is not None and spec.panel.rank >= 80:
            generic = sum(1 for (tp, _), s in self._specs.items() if tp == topic and s)
            if generic >= MAX_GENERIC_FIELDS:
                spec = None
        series = None if spec is None else _Series(f"{topic}:{key}", spec, stamped,
                                                   self._maxlen)
        self._specs[(topic, key)] = series
        if series is not None:
            self._series[series.sid] = series
            self._panels_changed = True
        return series

    def on_status(self, status: Mapping[str, Any], t: float) -> None:
        with self.lock:
            before = self.state.program
            self.state.on_status(status, t)
            after = self.state.program
            if after is not before and (before is None or after["state"] != before["state"]):
                # every program state reaches the page, even two within one push period
                self._transitions.append(after["state"])
            self._state_changed = True

    def on_estop(self, active: bool, t: float) -> None:
        with self.lock:
            self.state.on_estop(active, t)
            self._state_changed = True

    def on_diagnostics(self, statuses: Iterable[Mapping[str, Any]], t: float) -> None:
        with self.lock:
            self.state.on_diagnostics(statuses, t)
            self._state_changed = True

    # ---- reading (call with the lock held for the *_locked variants)
    def panels_locked(self) -> list[dict[str, Any]]:
        return panel_list((s.sid, s.spec, s.stamped) for s in self._series.values())

    def take_update_locked(self, now: float) -> dict[str, Any] | None:
        """What changed since the last call, or None if nothing did (lock held)."""
        points = {}
        for s in self._series.values():
            if s.pending:
                points[s.sid] = _columns(s.pending)
                s.pending = []
        update: dict[str, Any] = {"now": now}
        if points:
            update["points"] = points
        if self._panels_changed:
            update["panels"] = self.panels_locked()
            self._panels_changed = False
        if self._state_changed:
            update["state"] = self.state.as_dict()
            self._state_changed = False
        if self._transitions:
            update["transitions"] = self._transitions
            self._transitions = []
        return update if len(update) > 1 else None

    def drop_update_locked(self) -> None:
        """Forget what changed since the last update (no page to send it to; lock held)."""
        for s in self._series.values():
            if s.pending:
                s.pending = []
        self._panels_changed = self._state_changed = False
        self._transitions = []

    def snapshot_locked(self, now: float) -> dict[str, Any]:
        """Everything a new page needs: panels, the history, the state (lock held)."""
        points = {}
        for s in self._series.values():
            # the history without what is pending: the next update sends that
            n = len(s.points) - len(s.pending)
            if n > 0:
                points[s.sid] = _columns(list(s.points)[:n])
        return {"now": now, "snapshot": True, "panels": self.panels_locked(), "points": points,
                "state": self.state.as_dict()}


def _columns(points: list[tuple[float, float]]) -> list[list[float]]:
    return [[round(t, 4) for t, _ in points], [v for _, v in points]]
