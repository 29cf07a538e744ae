"""Foxglove and PlotJuggler layouts for the bench topics, generated from the topic table.

:func:`foxglove_layout` and :func:`plotjuggler_layout` lay out the same panels
as ``clutch-twin plot`` (speeds, slip, torque, pressure, temperature, friction
power inputs, controller status) for a bench with ``packs``; the shipped files
``config/foxglove/bench_layout.json`` and ``config/plotjuggler/bench.xml`` are
their output for the two-pack wet bench (``packs = [k1, k2]``)::

    python -m clutch_twin.bag.layouts config   # rewrites both shipped files

Joint names: Foxglove addresses array elements by index, so ``truth/joint_states``
paths use the joint order of :func:`~clutch_twin.bag.topics.truth_joint_names`
(fixed joints, then packs); PlotJuggler names JointState series by joint
(``…/joint_states/<joint>/velocity``).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Sequence
from xml.sax.saxutils import quoteattr

from clutch_twin.bag import topics as T

SHIPPED_PACKS = ("k1", "k2")
_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")


def _panels(packs: Sequence[str], namespace: str) -> list[tuple[str, list[tuple[str, str, str, str | None, str]]]]:
    """(title, [(label, topic, field, joint, kind)]) per panel; ``kind`` ``js``|``plain``."""
    n = lambda rel: T.full_name(rel, namespace)  # noqa: E731
    truth = n(T.TRUTH_JOINTS)
    fixed = [j for j in T.FIXED_JOINTS]
    speeds = [(j, truth, "velocity", j, "js") for j in fixed]
    speeds += [(f"{side} (measured)", n(T.torque_speed_topic(side)), "velocity", j, "js")
               for side, j in T.SHAFT_JOINTS.items()]
    return [
        ("shaft speeds [rad/s]", speeds),
        ("slip speed per pack [rad/s]", [(k, truth, "velocity", k, "js") for k in packs]),
        ("friction torque per pack, shaft torques [N·m]",
         [(f"{k} friction", truth, "effort", k, "js") for k in packs]
         + [(f"{side} shaft (measured)", n(T.torque_speed_topic(side)), "effort", j, "js")
            for side, j in T.SHAFT_JOINTS.items()]),
        ("piston pressure [Pa]",
         [(f"{k}{' (measured)' if src == 'sensors' else ''}", n(T.pressure_topic(k, src)),
           "fluid_pressure", None, "plain") for k in packs for src in T.SOURCES]),
        ("valve command [0..1]", [(k, n(T.valve_command_topic(k)), "data", None, "plain")
                                  for k in packs]),
        ("plate temperature [°C]",
         [(f"{k}{' (IR sensor)' if src == 'sensors' else ''}", n(T.temperature_topic(k, src)),
           "temperature", None, "plain") for k in packs for src in T.SOURCES]),
    ]


def foxglove_layout(packs: Sequence[str] = SHIPPED_PACKS, namespace: str = T.NAMESPACE
                    ) -> dict[str, Any]:
    """A Foxglove layout (import it with *Layouts → Import from file*)."""
    joints = T.truth_joint_names(packs)
    config: dict[str, Any] = {}
    ids = []
    for i, (title, series) in enumerate(_panels(packs, namespace)):
        paths = []
        for label, topic, fld, joint, kind in series:
            if kind == "js":
                index = joints.index(joint) if topic.endswith(T.TRUTH_JOINTS) else 0
                value = f"{topic}.{fld}[{index}]"
            else:
                value = f"{topic}.{fld}"
            paths.append({"value": value, "enabled": True, "timestampMethod": "headerStamp",
                          "label": label})
        pid = f"Plot!clutch{i}"
        ids.append(pid)
        config[pid] = {"title": title, "paths": paths, "showLegend": True,
                       "legendDisplay": "floating", "showXAxisLabels": True,
                       "showYAxisLabels": True, "isSynced": True, "xAxisVal": "timestamp"}
    status = "RawMessages!clutchstatus"
    config[status] = {"topicPath": T.full_name(T.STATUS_TOPIC, namespace), "diffEnabled": False,
                      "expansion": "all"}
    diag = "DiagnosticSummary!clutchdiag"
    config[diag] = {"topicToRender": "/diagnostics", "sortByLevel": True}

    def split(items: list[Any], direction: str) -> Any:
        if len(items) == 1:
            return items[0]
        half = len(items) // 2
        return {"first": split(items[:half], direction), "second": split(items[half:], direction),
                "direction": direction, "splitPercentage": 100.0 * half / len(items)}

    plots = split(ids, "column")
    side = {"first": status, "second": diag, "direction": "column", "splitPercentage": 60}
    return {"configById": config, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0},
            "layout": {"first": plots, "second": side, "direction": "row",
                       "splitPercentage": 75}}


def plotjuggler_series(topic: str, fld: str, joint: str | None) -> str:
    """PlotJuggler's name of a series (its ROS 2 parser's convention)."""
    return f"{topic}/{joint}/{fld}" if joint is not None else f"{topic}/{fld}"


def plotjuggler_layout(packs: Sequence[str] = SHIPPED_PACKS, namespace: str = T.NAMESPACE) -> str:
    """A PlotJuggler layout (*File → Load layout*), one tab, one plot per panel."""
    panels = _panels(packs, namespace)
    sizes = ";".join([f"{1.0 / len(panels):.6f}"] * len(panels))
    lines = ["<?xml version='1.0' encoding='UTF-8'?>", "<root>",
             ' <tabbed_widget name="Main Window" parent="main_window">',
             ' <Tab containers="1" tab_name="clutch bench">', "  <Container>",
             f'   <DockSplitter orientation="-" sizes="{sizes}" count="{len(panels)}">']
    for title, series in panels:
        lines.append(f"    <DockArea name={quoteattr(title)}>")
        lines.append('     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">')
        lines.append('      <range right="1" left="0" bottom="0" top="1"/>')
        lines.append('      <limitY/>')
        for i, (label, topic, fld, joint, _) in enumerate(series):
            name = plotjuggler_series(topic, fld, joint)
            lines.append(f"      <curve name={quoteattr(name)} color="
                         f"{quoteattr(_COLOURS[i % len(_COLOURS)])}/>")
        lines += ["     </plot>", "    </DockArea>"]
    lines += ["   </DockSplitter>", "  </Container>", " </Tab>",
              ' <currentTabIndex index="0"/>', " </tabbed_widget>",
              ' <use_relative_time_offset enabled="1"/>',
              " <previouslyLoaded_Datafiles/>",
              ' <previouslyLoaded_Streamer name="ROS2 Topic Subscriber"/>',
              " <customMathEquations/>", " <snippets/>", "</root>", ""]
    return "\n".join(lines)


def write_shipped(config_dir: str | Path) -> list[Path]:
    """Write ``config/foxglove/bench_layout.json`` and ``config/plotjuggler/bench.xml``."""
    config_dir = Path(config_dir)
    fox = config_dir / "foxglove" / "bench_layout.json"
    pj = config_dir / "plotjuggler" / "bench.xml"
    fox.parent.mkdir(parents=True, exist_ok=True)
    pj.parent.mkdir(parents=True, exist_ok=True)
    fox.write_text(json.dumps(foxglove_layout(), indent=2, ensure_ascii=False) + "\n",
                   encoding="utf-8")
    pj.write_text(plotjuggler_layout(), encoding="utf-8")
    return [fox, pj]


if __name__ == "__main__":
    for written in write_shipped(sys.argv[1] if len(sys.argv) > 1 else "config"):
        print(written)
