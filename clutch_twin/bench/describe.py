"""``clutch-twin describe --config C``: the bench's driveline network as a table.

Elements (type, what they connect, parameters), the device input bound to each, the
rigid groups the solver merges, the initial speeds, the truth joints and where each sensor
sits -- so a user can check what the params file says.
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from ..physics.drivetrain import Drivetrain
from ..physics.network import rigid_clusters
from .config_model import BenchConfig, DEVICE_CHANNELS, load_bench_config

_DEVICE_OF = {ch: node for node, ch in DEVICE_CHANNELS.items()}


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _changed(params: Any) -> str:
    """Parameters that differ from their defaults, ``name=value``."""
    out = []
    for f in dataclasses.fields(params):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        value = getattr(params, f.name)
        if value != default:
            out.append(f"{f.name}={_fmt(value)}")
    return ", ".join(out) or "(defaults)"


def network_table(cfg: BenchConfig) -> str:
    """The text ``describe`` prints."""
    net = cfg.network
    root, members = rigid_clusters(net)
    plant = Drivetrain(cfg.plant, net, cfg.common.device_period)
    actuators = {k: "clutch_actuator" if k in cfg.actuators else "solenoid_valve"
                 for k in cfg.packs}
    rows: list[tuple[str, str, str, str, str]] = []
    for i in net.inertias:
        group = root[i.name]
        where = "rigid group " + "+".join(members[group]) if len(members[group]) > 1 else "-"
        effort = f"effort = torque of {i.torque}" if i.torque else "effort = applied torques"
        rows.append((i.name, "inertia", where, "-", f"J={_fmt(i.J)} kg·m², "
                     f"w(0)={_fmt(plant.speed(i.name))} rad/s, {effort}"))
    for c in net.connections:
        p = c.params
        if c.type == "torque":
            conn, inp = f"on {p['at']}", f"{p['input']} <- {_DEVICE_OF.get(p['input'], '?')}"
            par = ""
        else:
            nodes = [p[k] for k in ("a", "b", "at", "sun", "ring", "carrier") if k in p]
            conn = " -> ".join(nodes) if c.type in ("rigid", "spring", "gear") else ", ".join(
                f"{k}={p[k]}" for k in ("at", "sun", "ring", "carrier") if k in p)
            inp = "-"
            par = ", ".join(f"{k}={_fmt(v)}" for k, v in p.items()
                            if k not in ("a", "b", "at", "sun", "ring", "carrier"))
        rows.append((c.name, c.type, conn, inp, par))
    for f in net.frictions:
        ratio = getattr(f.params, "ratio", 1.0)
        conn = f"{f.a or 'ground'} -> {f.b}" + (f" (ratio {_fmt(ratio)})" if ratio != 1.0 else "")
        if f.input == "clamp_force":
            inp = f"clamp_force <- {actuators.get(f.name, 'none')} {f.name}"
        elif f.input is None:
            inp = "none"
        else:
            inp = f"{f.input} <- {_DEVICE_OF.get(f.input, '?')}"
        par = _changed(f.params)
        if f.initial_slip is not None:
            par = f"initial_slip={_fmt(f.initial_slip)} rad/s, " + par
        rows.append((f.name, f.cls.type_name, conn, inp, par))
    heads = ("element", "type", "connects", "input", "parameters")
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(heads[:4])]
    lines = [f"{cfg.path}: clutch_plant network -- {len(net.inertias)} inertias "
             f"({len(members)} solver nodes), {len(net.connections)} connections, "
             f"{len(net.frictions)} friction elements", ""]
    lines.append("  ".join(h.ljust(w) for h, w in zip(heads, widths)) + "  " + heads[4])
    lines.append("  ".join("-" * w for w in widths) + "  " + "-" * len(heads[4]))
    for r in rows:
        lines.append("  ".join(x.ljust(w) for x, w in zip(r, widths)) + "  " + r[4])
    held = [h for h in cfg.plant.hold if h]
    if held:
        lines.append(f"\nheld at their initial speed until {cfg.plant.hold_release} carries a "
                     f"clamp force: {', '.join(held)}")
    truth = plant.truth()
    lines.append(f"\ntruth/joint_states: {', '.join(truth.names)}")
    ts = cfg.torque_speed_sensor
    lines.append("sensors:")
    for side, at in (("input", ts.input_at), ("output", ts.output_at)):
        inertia = net.inertia(at)
        how = f"torque of {inertia.torque}" if inertia.torque else "applied torques"
        lines.append(f"  sensors/torque_speed/{side}: speed of {at}, torque = {how}")
    for k in cfg.packs:
        if k in cfg.actuators:
            lines.append(f"  sensors/clamp_load/{k}: clamp load of clutch_actuator {k}")
            continue
        lines.append(f"  sensors/pressure/{k}: piston pressure of solenoid_valve {k}")
        if k in truth.temperature:
            lines.append(f"  sensors/temperature/{k}: steel-plate temperature of {k}")
    return "\n".join(lines)


def run_describe(args: argparse.Namespace) -> int:
    cfg = load_bench_config(args.config, args.set or [])
    print(network_table(cfg))
    return 0


def add_describe_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``describe`` on an argparse ``subparsers`` object."""
    p = subparsers.add_parser("describe", help="print a bench's driveline network as a table",
                              description="The driveline network of a bench params file: elements, "
                              "connections, device inputs, rigid groups, initial speeds, truth joints "
                              "and sensor placement.")
    p.add_argument("--config", required=True, type=Path, help="bench params file")
    p.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE", help="override a parameter")
    p.set_defaults(func=run_describe)
    return p
