"""What ``clutch-twin plot`` draws: panels chosen from the topics a bag holds.

:func:`build_figure` reads a bag (in-process, DDS or imported) and returns a
:class:`FigureData` — aligned panels of traces, the program steps and the
shift phases per pack — that :mod:`clutch_twin.plot.static` (PNG/SVG) and
:mod:`clutch_twin.plot.html` (interactive HTML) render.  No rendering here.

Panels, each only when the bag has its topics (truth preferred, sensors shown
beside it dashed):

* ``speed`` shaft speeds [r/min]: every non-pack joint of ``truth/joint_states``
  and the ``sensors/torque_speed/*`` joints;
* ``slip`` slip speed per pack [r/min] (the pack joint's velocity);
* ``torque`` friction torque per pack and measured shaft torques [N·m];
* ``pressure`` piston pressure per pack [MPa] (truth solid, measured dashed) with
  the valve/actuator command [0..1] on the right axis;
* ``temperature`` plate temperatures [°C];
* ``power`` friction power per pack [kW] = |effort × velocity| of its joint;
* one panel per other topic family (``sensors/clamp_load/<k>``,
  ``sensors/acceleration/<name>``, ``truth/plates/<k>``, …) with its numeric fields.

Packs are the names found in the per-pack topics (``valve/<k>/command``,
``truth|sensors/pressure/<k>``, ``…/temperature/<k>``, ``actuator/<k>/command``,
``truth/plates/<k>``, ``sensors/clamp_load/<k>``) or given with ``packs``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from clutch_twin.bag import topics as T
from clutch_twin.bag.reader import TopicData, read_topics
from clutch_twin.plot.phases import Band, program_steps, shift_phases

RPM = 30.0 / np.pi
"""r/min per rad/s."""

PANELS: tuple[str, ...] = ("speed", "slip", "torque", "pressure", "temperature", "power")
"""The standard panel names, in drawing order (``--signals`` picks from these)."""

_SKIP_TYPES = ("sensor_msgs/msg/Image", "std_msgs/msg/Float32MultiArray",
               "std_msgs/msg/Float64MultiArray", "rosgraph_msgs/msg/Clock",
               "diagnostic_msgs/msg/DiagnosticArray", "std_msgs/msg/Bool")
"""Types never drawn as a line (fields, arrays, clock, diagnostics, e-stop)."""

_EXTRA_UNITS = {"sensors/clamp_load": ("clamp load", "N"),
                "sensors/acceleration": ("acceleration", "m/s²"),
                "truth/plates": ("plate stack", "SI")}


class PlotError(ValueError):
    """A bag cannot be plotted (no drawable topic, unknown panel or pack)."""


@dataclass
class Trace:
    """One line: ``t`` [s from the bag start], ``y`` in the panel's unit."""

    label: str
    t: np.ndarray
    y: np.ndarray
    dashed: bool = False
    right: bool = False
    key: str = ""
    """Traces of one panel with the same key share a colour (truth and its sensor)."""


@dataclass
class Panel:
    """One subplot; ``right_unit`` labels a secondary axis used by traces with ``right``."""

    key: str
    title: str
    unit: str
    traces: list[Trace] = field(default_factory=list)
    right_unit: str | None = None


@dataclass
class FigureData:
    """Everything a renderer needs."""

    title: str
    panels: list[Panel]
    steps: list[Band]
    phases: dict[str, list[Band]]
    t0: float
    notes: list[str] = field(default_factory=list)


def _rel(topic: str) -> str:
    ns = T.NAMESPACE.strip("/") + "/"
    return topic[len(ns) + 1:] if topic.startswith("/" + ns) else topic.lstrip("/")


def _list_topics(bag: Path) -> dict[str, str]:
    from clutch_twin.bag.info import bag_info

    return {_rel(s.name): s.msgtype for s in bag_info(bag).topics if s.count > 0}


def _joint_col(td: TopicData, name: str, fld: str) -> np.ndarray:
    return td.fields[fld][:, td.names.index(name)]  # type: ignore[union-attr]


def _finite(y: np.ndarray) -> bool:
    return bool(np.any(np.isfinite(y)))


def _bag_program_name(bag: Path, status: TopicData | None) -> str:
    if status is not None and len(status):
        name = status.fields["messages"][-1].get("name") or ""
        if name:
            return str(name)
    return ""


def _bench_name(bag: Path) -> str:
    """The bench params file the run was made from (first line of the saved config)."""
    cfg = (bag if bag.is_dir() else bag.parent) / "clutch_twin_config.yaml"
    if cfg.is_file():
        head = cfg.read_text(encoding="utf-8").splitlines()[:1]
        m = re.search(r"\(from (.+)\)", head[0]) if head else None
        if m:
            return Path(m.group(1)).stem
    return ""


def build_figure(bag: str | Path, signals: Sequence[str] | None = None,
                 packs: Sequence[str] | None = None, lock_threshold: float = 1.0) -> FigureData:
    """Read ``bag`` and lay out its panels (see the module docstring).

    ``signals`` restricts the standard panels (names of :data:`PANELS`) and/or
    adds topics (relative names) as panels of their own; ``packs`` restricts
    the per-pack traces; ``lock_threshold`` [rad/s] is the |slip| at or below
    which a pack counts as locked for the shaded phases.
    """
    path = Path(bag)
    types = _list_topics(path)
    found = T.packs_from_topics(types)
    if packs:
        unknown = [k for k in packs if k not in found]
        if unknown:
            raise PlotError(f"{path}: pack(s) {', '.join(unknown)} not in the bag; it has "
                            f"{', '.join(found) or 'none'}")
        found = list(packs)
    wanted_panels = list(PANELS)
    extra_topics: list[str] = []
    if signals:
        wanted_panels = []
        for s in signals:
            if s in PANELS:
                wanted_panels.append(s)
            elif _rel(s) in types:
                extra_topics.append(_rel(s))
            else:
                raise PlotError(f"--signals: {s!r} is neither a panel ({', '.join(PANELS)}) "
                                f"nor a topic of {path}")
    drawable = [t for t, ty in types.items() if ty not in _SKIP_TYPES or t == T.STATUS_TOPIC]
    data = read_topics(path, drawable)
    t0 = min((float(td.t[0]) for td in data.values() if len(td)), default=0.0)
    pack_set = set(T.packs_from_topics(types))

    def tt(td: TopicData) -> np.ndarray:
        return td.t - t0

    truth = data.get(T.TRUTH_JOINTS)
    pack_joints = [k for k in found if truth is not None and truth.names and k in truth.names]
    panels: dict[str, Panel] = {}

    speed = Panel("speed", "shaft speeds", "r/min")
    slip = Panel("slip", "slip speed", "r/min")
    torque = Panel("torque", "torque", "N·m")
    power = Panel("power", "friction power", "kW")
    if truth is not None and truth.names:
        for j in truth.names:
            v = _joint_col(truth, j, "velocity")
            if j in pack_set:
                if j not in pack_joints:
                    continue
                e = _joint_col(truth, j, "effort")
                if _finite(v):
                    slip.traces.append(Trace(j, tt(truth), v * RPM))
                if _finite(e):
                    torque.traces.append(Trace(f"{j} friction", tt(truth), e))
                if _finite(v) and _finite(e):
                    power.traces.append(Trace(j, tt(truth), np.abs(v * e) * 1e-3))
            elif _finite(v):
                speed.traces.append(Trace(j, tt(truth), v * RPM))
    for topic in sorted(t for t in data if t.startswith(T.TORQUE_SPEED_PREFIX)):
        td = data[topic]
        for j in td.names or []:
            v, e = _joint_col(td, j, "velocity"), _joint_col(td, j, "effort")
            where = topic[len(T.TORQUE_SPEED_PREFIX):]
            if _finite(v):
                speed.traces.append(Trace(f"{where} (measured)", tt(td), v * RPM, dashed=True,
                                           key=j))
            if _finite(e):
                torque.traces.append(Trace(f"{where} shaft (measured)", tt(td), e, dashed=True,
                                            key=j))

    cmd = data.get(T.MOTOR_SPEED_COMMAND)
    if cmd is not None and len(cmd) and speed.traces:
        speed.traces.append(Trace("motor set-point", *_steps(tt(cmd), cmd.fields["data"] * RPM),
                                  dashed=True))
    pressure = Panel("pressure", "piston pressure", "MPa",
                     right_unit="command [0..1]")
    temperature = Panel("temperature", "plate temperature", "°C")
    for k in found:
        for topic, dashed, label in ((f"truth/pressure/{k}", False, k),
                                     (f"sensors/pressure/{k}", True, f"{k} (measured)")):
            td = data.get(topic)
            if td is not None and len(td):
                pressure.traces.append(Trace(label, tt(td), td.fields["fluid_pressure"] * 1e-6,
                                             dashed=dashed, key=k))
        for topic in (T.valve_command_topic(k), T.actuator_command_topic(k)):
            td = data.get(topic)
            if td is not None and len(td):
                pressure.traces.append(Trace(f"{k} command", *_steps(tt(td), td.fields["data"]),
                                             right=True, key=k))
        for topic, dashed, label in ((f"truth/temperature/{k}", False, k),
                                     (f"sensors/temperature/{k}", True, f"{k} (IR sensor)")):
            td = data.get(topic)
            if td is not None and len(td):
                temperature.traces.append(Trace(label, tt(td), td.fields["temperature"],
                                                dashed=dashed, key=k))
    for p in (speed, slip, torque, pressure, temperature, power):
        if p.key in wanted_panels and p.traces:
            panels[p.key] = p

    standard = {T.TRUTH_JOINTS, T.STATUS_TOPIC, T.MOTOR_SPEED_COMMAND}
    consumed = {t for t in data if t.startswith(T.TORQUE_SPEED_PREFIX)} | standard
    for k in pack_set:
        consumed |= {f"truth/pressure/{k}", f"sensors/pressure/{k}", f"truth/temperature/{k}",
                     f"sensors/temperature/{k}", T.valve_command_topic(k),
                     T.actuator_command_topic(k)}
    # internal/* is the wiring between device nodes (README), not a bench signal
    others = ([t for t in data if t not in consumed and not t.startswith(T.INTERNAL_PREFIX)]
              if not signals else extra_topics)
    for topic in others:
        if topic in standard and topic not in extra_topics:
            continue
        p = _generic_panel(topic, data[topic], t0, pack_set, found)
        if p is not None:
            if p.key in panels:
                panels[p.key].traces += p.traces
            else:
                panels[p.key] = p
    if not panels:
        raise PlotError(f"{path}: nothing to plot (topics: {', '.join(sorted(types)) or 'none'})")

    status = data.get(T.STATUS_TOPIC)
    steps = program_steps(tt(status), status.fields["messages"]) if status is not None else []
    phases = {}
    for k in pack_joints:
        cmd = None
        for topic in (T.valve_command_topic(k), T.actuator_command_topic(k)):
            td = data.get(topic)
            if td is not None and len(td):
                cmd = (tt(td), td.fields["data"])
                break
        bands = shift_phases(tt(truth), _joint_col(truth, k, "velocity"),
                             _joint_col(truth, k, "effort"), cmd, lock_threshold)
        if bands:
            phases[k] = bands
    bench = _bench_name(path)
    program = _bag_program_name(path, status)
    title = " — ".join(x for x in (f"bench {bench}" if bench else "",
                                   f"program {program}" if program else "",
                                   path.name) if x)
    order = {k: i for i, k in enumerate(PANELS)}
    ordered = sorted(panels.values(), key=lambda p: order.get(p.key, len(order)))
    return FigureData(title=title, panels=ordered, steps=steps, phases=phases, t0=t0)


def _steps(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A command (held between messages) as a staircase."""
    y = np.asarray(y, dtype=np.float64)
    if len(t) < 2:
        return t, y
    return np.repeat(t, 2)[1:], np.repeat(y, 2)[:-1]


def _family(topic: str, packs: set[str]) -> tuple[str, str]:
    """(family, member) of a topic: ``sensors/clamp_load/k1`` → (``sensors/clamp_load``, ``k1``)."""
    head, _, tail = topic.rpartition("/")
    return (head, tail) if head else (topic, "")


def _generic_panel(topic: str, td: TopicData, t0: float, pack_set: set[str],
                   packs: Sequence[str]) -> Panel | None:
    """A panel for a topic the standard panels do not use (new benches' topics)."""
    if not len(td):
        return None
    family, member = _family(topic, pack_set)
    if member in pack_set and member not in packs:
        return None
    if td.msgtype == T.FLOAT64_TYPE:
        from clutch_twin.bag.compare import default_unit

        title, unit = topic, default_unit(topic, "data")
        family = topic
    else:
        title, unit = _EXTRA_UNITS.get(family, (family, td.msgtype.rsplit("/", 1)[-1]))
    t = td.t - t0
    traces = []
    if td.names is not None:
        for fld in ("position", "velocity", "effort"):
            arr = td.fields[fld]
            for i, j in enumerate(td.names):
                if _finite(arr[:, i]):
                    traces.append(Trace(f"{member} {j}.{fld}".strip(), t, arr[:, i]))
    else:
        for name, arr in td.fields.items():
            if name == "variance" or not isinstance(arr, np.ndarray) or arr.dtype.kind not in "fiu" \
                    or arr.ndim != 1 or name.endswith("covariance") or name.startswith("orientation."):
                continue
            values = arr.astype(np.float64)
            if not _finite(values) or (np.nanmax(values) == np.nanmin(values) == 0.0):
                continue
            label = topic if td.msgtype == T.FLOAT64_TYPE else (
                f"{member} {name}".strip() if member else name)
            traces.append(Trace(label, *(_steps(t, values) if td.msgtype == T.FLOAT64_TYPE
                                         else (t, values))))
    if not traces:
        return None
    return Panel(family, title, unit, traces[:12])
