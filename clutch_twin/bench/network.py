"""The params file's driveline network (elements in ``clutch_plant``) -> NetworkSpec.

Form (nested mappings keyed by element name, which rcl parses; order = declaration),
beside the plant's scalar parameters in ``clutch_plant``'s ``ros__parameters``::

    motor:       {type: inertia, J: 0.3, w0: 230.383}
    input_shaft: {type: inertia, J: 0.2, torque: coupling}
    coupling:    {type: rigid, a: motor, b: input_shaft}
    drive:       {type: torque, at: motor, input: motor_torque}
    k1:          {type: wet_pack, a: input_shaft, b: output_shaft, ratio: 2.0, ...}

Element types: ``inertia`` (J > 0 [kg·m²], w0 [rad/s], phi0 [rad], torque: the
coupling/spring whose torque is its joint's effort), ``rigid`` (a, b), ``spring``
(a, b, c [N·m/rad], d [N·m·s/rad], phi_rel0 [rad]), ``gear`` (a, b, ratio:
w_a = ratio*w_b), ``planetary`` (sun, ring, carrier, ratio = z_ring/z_sun),
``torque`` (at, input: channel), ``quadratic_load`` (at, tau_nominal [N·m],
w_nominal [rad/s]) and every registered friction type
(:data:`~clutch_twin.physics.elements.FRICTION_TYPES`: a, b -- or at for a brake --,
input, initial_slip [rad/s], its Params keys and Sections).  Errors:
:class:`~clutch_twin.config.ConfigError` naming the file, the key path and the reason.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from ..config import ConfigError, build
from ..physics.elements import FRICTION_TYPES
from ..physics.network import (INPUT_CHANNELS, ConnectionSpec, FrictionSpec, InertiaSpec, NetworkError,
                               NetworkSpec, rigid_clusters)

#: connection types: (required keys, optional keys with defaults); node-reference keys below
CONNECTIONS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    "inertia": (("J",), {"w0": None, "phi0": 0.0, "torque": ""}),
    "rigid": (("a", "b"), {}),
    "spring": (("a", "b", "c"), {"d": 0.0, "phi_rel0": 0.0}),
    "gear": (("a", "b", "ratio"), {}),
    "planetary": (("sun", "ring", "carrier", "ratio"), {}),
    "torque": (("at", "input"), {}),
    "quadratic_load": (("at", "tau_nominal", "w_nominal"), {}),
}
NODE_KEYS = ("a", "b", "at", "sun", "ring", "carrier")
TEXT_KEYS = ("torque", "input")


def element_types() -> list[str]:
    """Every ``type:`` the network section accepts."""
    return list(CONNECTIONS) + sorted(FRICTION_TYPES)


def group_elements(values: Mapping[str, Any], file: str, prefix: str) -> dict[str, dict[str, Any]]:
    """Flat ``NAME.KEY`` parameters -> ``{NAME: {KEY: value}}`` in order of appearance."""
    groups: dict[str, dict[str, Any]] = {}
    for key, value in values.items():
        name, _, rest = key.partition(".")
        if not rest:
            raise ConfigError(file, f"{prefix}.{name}", "expected a mapping with a 'type:' key "
                              f"(types: {', '.join(element_types())})")
        groups.setdefault(name, {})[rest] = value
    return groups


def _number(file: str, key: str, value: Any, positive: bool = False, nonzero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(file, key, f"expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(file, key, f"must be finite, got {v!r}")
    if positive and not v > 0.0:
        raise ConfigError(file, key, f"must be > 0, got {v:g}")
    if nonzero and v == 0.0:
        raise ConfigError(file, key, "must be non-zero")
    return v


def parse_network(values: Mapping[str, Any], *, file: str, prefix: str = "clutch_plant") -> NetworkSpec:
    """Check the network section (flat ``NAME.KEY`` values, relative to ``prefix``)."""
    groups = group_elements(values, file, prefix)
    if not groups:
        raise ConfigError(file, prefix, "empty network")
    inertias: list[InertiaSpec] = []
    conns: list[ConnectionSpec] = []
    frictions: list[FrictionSpec] = []
    refs: list[tuple[str, str, str]] = []          # (key path, inertia name, element)
    for name, g in groups.items():
        where = f"{prefix}.{name}"
        kind = g.pop("type", None)
        if kind is None:
            raise ConfigError(file, f"{where}.type", f"missing (types: {', '.join(element_types())})")
        if kind in CONNECTIONS:
            required, optional = CONNECTIONS[kind]
            for k in g:
                if k not in required and k not in optional:
                    raise ConfigError(file, f"{where}.{k}", f"unknown key of a {kind} (known: "
                                      f"{', '.join(list(required) + list(optional))})")
            for k in required:
                if k not in g:
                    raise ConfigError(file, f"{where}.{k}", f"missing (a {kind} needs {', '.join(required)})")
            p: dict[str, Any] = dict(optional)
            for k, v in g.items():
                if k in NODE_KEYS or k in TEXT_KEYS:
                    if not isinstance(v, str):
                        raise ConfigError(file, f"{where}.{k}", f"expected a name, got {v!r}")
                    if k in NODE_KEYS:
                        refs.append((f"{where}.{k}", v, name))
                    p[k] = v
                else:
                    p[k] = _number(file, f"{where}.{k}", v, positive=(k in ("J", "w_nominal")),
                                   nonzero=(k == "ratio"))
            for k in ("c", "d"):
                if k in p and p[k] < 0.0:
                    raise ConfigError(file, f"{where}.{k}", f"must be >= 0, got {p[k]:g}")
            if kind == "planetary" and p["ratio"] <= 0.0:
                raise ConfigError(file, f"{where}.ratio", f"must be > 0, got {p['ratio']:g}")
            if kind == "torque" and p["input"] not in INPUT_CHANNELS:
                raise ConfigError(file, f"{where}.input", f"unknown input channel {p['input']!r} "
                                  f"(channels: {', '.join(INPUT_CHANNELS)})")
            if kind == "inertia":
                inertias.append(InertiaSpec(name, p["J"], p["w0"], p["phi0"], p["torque"]))
            else:
                conns.append(ConnectionSpec(name, kind, p))
            continue
        cls = FRICTION_TYPES.get(kind)
        if cls is None:
            raise ConfigError(file, f"{where}.type", f"unknown element type {kind!r} "
                              f"(types: {', '.join(element_types())})")
        flanges = ("at",) if cls.grounded else ("a", "b")
        for k in flanges:
            if k not in g:
                raise ConfigError(file, f"{where}.{k}", f"missing (a {kind} connects {', '.join(flanges)})")
            if not isinstance(g[k], str):
                raise ConfigError(file, f"{where}.{k}", f"expected an inertia name, got {g[k]!r}")
            refs.append((f"{where}.{k}", g[k], name))
        channel = g.get("input", cls.input)
        if channel == "none":
            channel = None
        if channel is not None and channel not in INPUT_CHANNELS:
            raise ConfigError(file, f"{where}.input", f"unknown input channel {channel!r} "
                              f"(channels: {', '.join(INPUT_CHANNELS)}, or none)")
        slip = g.get("initial_slip")
        if slip is not None:
            slip = _number(file, f"{where}.initial_slip", slip)
        sections = {}
        for sec, sec_cls in cls.Sections.items():
            sub = {k[len(sec) + 1:]: v for k, v in g.items() if k.startswith(sec + ".")}
            sections[sec] = build(sec_cls, sub, file=file, prefix=f"{where}.{sec}")
        own = {k: v for k, v in g.items() if k not in flanges and k not in ("input", "initial_slip")
               and k.split(".", 1)[0] not in cls.Sections}
        params = build(cls.Params, own, file=file, prefix=where)
        a = None if cls.grounded else g["a"]
        b = g["at"] if cls.grounded else g["b"]
        frictions.append(FrictionSpec(name, cls, params, a, b, sections, channel, slip))
    names = {i.name for i in inertias}
    if not inertias:
        raise ConfigError(file, prefix, "the network needs at least one inertia (type: inertia)")
    for key, ref, elem in refs:
        if ref not in names:
            raise ConfigError(file, key, f"unknown inertia {ref!r} (inertias: {', '.join(i.name for i in inertias)})")
    for f in frictions:
        if f.a is not None and f.a == f.b:
            raise ConfigError(file, f"{prefix}.{f.name}.b", f"flanges a and b are the same inertia {f.b!r}")
    by_conn = {c.name: c for c in conns}
    for i in inertias:
        if i.torque:
            c = by_conn.get(i.torque)
            if c is None or c.type not in ("rigid", "spring") or i.name not in (c.params["a"], c.params["b"]):
                raise ConfigError(file, f"{prefix}.{i.name}.torque", f"{i.torque!r} is not a rigid "
                                  f"coupling or spring attached to {i.name}")
    spec = NetworkSpec(inertias, conns, frictions, list(groups))
    try:
        rigid_clusters(spec)
    except NetworkError as exc:
        raise ConfigError(file, f"{prefix}.{exc.key}", exc.reason) from None
    return spec


def check_bindings(spec: NetworkSpec, *, file: str, devices: Mapping[str, str] | None, clamp: Sequence[str],
                   clamp_key: str = "/**.packs", prefix: str = "clutch_plant") -> None:
    """Every device input bound to an element, every element input fed by a device.

    ``devices``: scalar channels the bench's devices produce -> device name
    (e.g. ``{"motor_torque": "drive_motor", "brake_torque": "powder_brake"}``);
    ``clamp``: friction elements that have a clamp-force actuator (``/**.packs``).
    ``devices=None``: the devices are not known (a DDS node sees only its own section):
    only the clamp forces are checked.
    """
    bound = spec.bindings()
    if devices is None:
        devices = {ch: "a device" for ch in bound if ch != "clamp_force"}
    for ch, device in devices.items():
        names = bound.get(ch, [])
        if not names:
            raise ConfigError(file, prefix, f"the {device} input {ch!r} is bound to no element "
                              f"(add an element with 'input: {ch}')")
        if len(names) > 1:
            raise ConfigError(file, f"{prefix}.{names[1]}.input", f"{ch!r} is already bound to {names[0]}")
    for ch, names in bound.items():
        if ch == "clamp_force":
            continue
        if ch not in devices:
            raise ConfigError(file, f"{prefix}.{names[0]}.input", f"no device of this bench produces "
                              f"{ch!r} (devices: {', '.join(f'{c} ({d})' for c, d in devices.items())})")
    takes = bound.get("clamp_force", [])
    for k in clamp:
        if k not in takes:
            raise ConfigError(file, clamp_key, f"the clamp force of {k!r} is bound to no element "
                              f"(add a friction element named {k} to {prefix})")
    for k in takes:
        if k not in clamp:
            raise ConfigError(file, f"{prefix}.{k}.input", f"no actuator feeds the clamp force of {k} "
                              f"(actuated: {', '.join(clamp) or 'none'})")
