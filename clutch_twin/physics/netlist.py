"""The driveline's netlist: rigid inertias ("nodes") and the elements between them.

:func:`build_netlist` checks a driveline spec (see :class:`~.driveline.Driveline`)
and resolves every connection to node indices.  Friction elements are instances of
the types in :mod:`clutch_twin.physics.elements`; the spec's ``clutches:`` /
``brakes:`` mappings (MSL form) become :class:`~.elements.msl.MslClutch` /
``MslBrake``, and ``frictions:`` takes ready element instances (the params-file
network, :mod:`clutch_twin.physics.network`), in declaration order.
Units: rad, rad/s, N·m, kg·m², N.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .elements import ElementError, FrictionElement
from .elements.msl import MslBrake, MslClutch, MslClutchParams
from .friction import ConstantFriction, FrictionLaw, TableFriction


class DrivelineError(ValueError):
    """The network description is invalid or its constraints are indeterminate."""


@dataclass
class Node:
    name: str
    J: float
    index: int


@dataclass
class Spring:
    name: str
    a: int
    b: int
    c: float
    d: float
    phi_rel0: float


@dataclass
class Source:
    name: str
    at: int
    input_index: int


@dataclass
class QuadraticLoad:
    name: str
    at: int
    tau_nominal: float
    w_nominal: float


@dataclass
class Gear:
    name: str
    a: int
    b: int
    ratio: float


@dataclass
class Planetary:
    name: str
    sun: int
    ring: int
    carrier: int
    ratio: float


@dataclass
class Netlist:
    """Checked network: nodes, elements and the input vector's slots."""
    nodes: list[Node] = field(default_factory=list)
    node_index: dict[str, int] = field(default_factory=dict)
    gears: list[Gear] = field(default_factory=list)
    planetaries: list[Planetary] = field(default_factory=list)
    springs: list[Spring] = field(default_factory=list)
    sources: list[Source] = field(default_factory=list)
    loads: list[QuadraticLoad] = field(default_factory=list)
    frictions: list[FrictionElement] = field(default_factory=list)
    inputs: list[Any] = field(default_factory=list)
    input_index: dict[str, int] = field(default_factory=dict)
    names: set[str] = field(default_factory=set)
    w0: list[float] = field(default_factory=list)
    phi0: list[float] = field(default_factory=list)

    def static_rows(self) -> list[tuple[str, str, np.ndarray]]:
        """Constraint rows of gears and planetaries."""
        n = len(self.nodes)
        rows = []
        for g in self.gears:
            r = np.zeros(n)
            r[g.a] += 1.0
            r[g.b] -= g.ratio
            rows.append(("gear", g.name, r))
        for p in self.planetaries:
            r = np.zeros(n)
            r[p.sun] += 1.0
            r[p.ring] += p.ratio
            r[p.carrier] -= 1.0 + p.ratio
            rows.append(("planetary", p.name, r))
        return rows


def law_from_spec(name: str, spec: Any) -> FrictionLaw:
    """A friction law from a spec value: a law, a number, ``{mu: x}`` or ``{table: ...}``."""
    if isinstance(spec, FrictionLaw):
        return spec
    if spec is None:
        return ConstantFriction(0.5)
    if isinstance(spec, (int, float)):
        return ConstantFriction(float(spec))
    if isinstance(spec, Mapping):
        if "mu" in spec:
            return ConstantFriction(float(spec["mu"]))
        if "table" in spec:
            return TableFriction(spec["table"])
    raise DrivelineError(f"{name}.friction: expected a FrictionLaw, a number, "
                         f"{{mu: x}} or {{table: [[w, mu], ...]}}, got {spec!r}")


def num(elem: str, key: str, value: Any, *, positive: bool = False,
        nonneg: bool = False) -> float:
    """``value`` as a finite float; DrivelineError naming ``elem.key`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DrivelineError(f"{elem}.{key}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise DrivelineError(f"{elem}.{key}: must be finite, got {v!r}")
    if positive and not v > 0.0:
        raise DrivelineError(f"{elem}.{key}: must be > 0, got {v:g}")
    if nonneg and not v >= 0.0:
        raise DrivelineError(f"{elem}.{key}: must be >= 0, got {v:g}")
    return v


def check_input(name: str, value: Any) -> Any:
    """A constant input (finite float) or a callable of time."""
    if callable(value):
        return value
    return num(name, "input", value)


def _fields(elem: str, p: Any, allowed: set[str], required: set[str]) -> None:
    if not isinstance(p, Mapping):
        raise DrivelineError(f"{elem}: expected a mapping of parameters, got {p!r}")
    extra = set(p) - allowed
    if extra:
        raise DrivelineError(f"{elem}.{sorted(extra)[0]}: unknown key (known: {sorted(allowed)})")
    missing = required - set(p)
    if missing:
        raise DrivelineError(f"{elem}.{sorted(missing)[0]}: missing")


SPEC_KEYS = {"inertias", "gears", "planetaries", "springs", "torques",
             "quadratic_loads", "clutches", "brakes", "frictions"}


def build_netlist(spec: Mapping[str, Any]) -> Netlist:
    """Check ``spec`` and resolve it (DrivelineError naming the element and key)."""
    nl = Netlist()
    unknown = set(spec) - SPEC_KEYS
    if unknown:
        raise DrivelineError(f"unknown network keys {sorted(unknown)} (known: {sorted(SPEC_KEYS)})")
    inertias = spec.get("inertias") or {}
    if not inertias:
        raise DrivelineError("inertias: the network needs at least one inertia")

    def claim(name: Any) -> None:
        if not isinstance(name, str) or not name:
            raise DrivelineError(f"element names must be non-empty strings, got {name!r}")
        if name in nl.names:
            raise DrivelineError(f"{name}: duplicate element name")
        nl.names.add(name)

    def node(elem: str, key: str, ref: Any) -> int:
        if ref not in nl.node_index:
            known = ", ".join(sorted(nl.node_index)) or "none"
            raise DrivelineError(f"{elem}.{key}: unknown inertia {ref!r} (known: {known})")
        return nl.node_index[ref]

    def add_input(name: str, value: Any) -> int:
        nl.input_index[name] = len(nl.inputs)
        nl.inputs.append(check_input(name, value))
        return nl.input_index[name]

    for name, p in inertias.items():
        claim(name)
        _fields(name, p, {"J", "w0", "phi0"}, {"J"})
        J = num(name, "J", p["J"], nonneg=True)
        nl.w0.append(num(name, "w0", p.get("w0", 0.0)))
        nl.phi0.append(num(name, "phi0", p.get("phi0", 0.0)))
        nl.node_index[name] = len(nl.nodes)
        nl.nodes.append(Node(name, J, len(nl.nodes)))
    for name, p in (spec.get("gears") or {}).items():
        claim(name)
        _fields(name, p, {"a", "b", "ratio"}, {"a", "b", "ratio"})
        r = num(name, "ratio", p["ratio"])
        if r == 0.0:
            raise DrivelineError(f"{name}.ratio: must be non-zero")
        nl.gears.append(Gear(name, node(name, "a", p["a"]), node(name, "b", p["b"]), r))
    for name, p in (spec.get("planetaries") or {}).items():
        claim(name)
        _fields(name, p, {"sun", "ring", "carrier", "ratio"}, {"sun", "ring", "carrier", "ratio"})
        k = num(name, "ratio", p["ratio"], positive=True)
        nl.planetaries.append(Planetary(name, node(name, "sun", p["sun"]), node(name, "ring", p["ring"]),
                                        node(name, "carrier", p["carrier"]), k))
    for name, p in (spec.get("springs") or {}).items():
        claim(name)
        _fields(name, p, {"a", "b", "c", "d", "phi_rel0"}, {"a", "b"})
        nl.springs.append(Spring(name, node(name, "a", p["a"]), node(name, "b", p["b"]),
                                 num(name, "c", p.get("c", 0.0), nonneg=True),
                                 num(name, "d", p.get("d", 0.0), nonneg=True),
                                 num(name, "phi_rel0", p.get("phi_rel0", 0.0))))
    for name, p in (spec.get("torques") or {}).items():
        claim(name)
        _fields(name, p, {"at", "torque"}, {"at"})
        nl.sources.append(Source(name, node(name, "at", p["at"]), add_input(name, p.get("torque", 0.0))))
    for name, p in (spec.get("quadratic_loads") or {}).items():
        claim(name)
        _fields(name, p, {"at", "tau_nominal", "w_nominal"}, {"at", "tau_nominal", "w_nominal"})
        nl.loads.append(QuadraticLoad(name, node(name, "at", p["at"]), num(name, "tau_nominal", p["tau_nominal"]),
                                      num(name, "w_nominal", p["w_nominal"], positive=True)))
    elements: list[tuple[FrictionElement, Any]] = []
    for kind, key in (("clutch", "clutches"), ("brake", "brakes")):
        for name, p in (spec.get(key) or {}).items():
            claim(name)
            flanges = {"a", "b"} if kind == "clutch" else {"at"}
            _fields(name, p, flanges | {"cgeo", "fn_max", "peak", "friction", "fn", "ratio_b", "drag"}, flanges)
            peak = num(name, "peak", p.get("peak", 1.0), positive=True)
            if peak < 1.0:
                raise DrivelineError(f"{name}.peak: must be >= 1 (static/sliding ratio), got {peak:g}")
            rb = num(name, "ratio_b", p.get("ratio_b", 1.0))
            if rb == 0.0:
                raise DrivelineError(f"{name}.ratio_b: must be non-zero")
            params = MslClutchParams(cgeo=num(name, "cgeo", p.get("cgeo", 1.0), positive=True),
                                     fn_max=num(name, "fn_max", p.get("fn_max", 1.0), positive=True),
                                     peak=peak, drag=num(name, "drag", p.get("drag", 0.0), nonneg=True),
                                     ratio=rb)
            law = law_from_spec(name, p.get("friction"))
            if kind == "clutch":
                el: FrictionElement = MslClutch(name, params, p["a"], p["b"], law)
            else:
                el = MslBrake(name, params, p["at"], law)
            elements.append((el, p.get("fn", 0.0)))
    for name, el in (spec.get("frictions") or {}).items():
        claim(name)
        if not isinstance(el, FrictionElement):
            raise DrivelineError(f"{name}: expected a friction element instance, got {el!r}")
        elements.append((el, 0.0))
    for el, u0 in elements:
        name = el.name
        b_key = "at" if el.grounded else "b"
        if el.flange_a is not None:
            el.a = node(name, "a", el.flange_a)
        el.b = node(name, b_key, el.flange_b)
        if el.a == el.b:
            raise DrivelineError(f"{name}: flanges a and b are the same inertia")
        el.mode = 2
        el.input_index = add_input(name, u0) if el.input is not None or el.uses("FN", "u") else None
        nl.frictions.append(el)
    return nl


def wrap_element_error(name: str, exc: ElementError) -> DrivelineError:
    return DrivelineError(f"{name}.{exc.key}: {exc.reason}")

