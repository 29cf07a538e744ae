"""A bench's driveline network (DESIGN §1), checked, and the plant built from it.

:class:`NetworkSpec` is the network section of a params file after parsing
(:func:`clutch_twin.bench.network.parse_network`): named inertias, connections
(rigid couplings, springs/dampers, gears, planetaries), torque inputs and loads,
and friction elements (types from :mod:`.elements`), each device input bound to
an element by channel name (:data:`INPUT_CHANNELS`).  Rigidly coupled inertias
are merged into one solver node; everything else becomes a
:class:`~.driveline.Driveline` element.  No ROS here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: device input channels a network element can be bound to (``input:``)
INPUT_CHANNELS: dict[str, str] = {
    "motor_torque": "drive-motor torque [N·m] on the element's inertia (drive_motor)",
    "brake_torque": "powder-brake torque magnitude [N·m], >= 0 (powder_brake)",
    "load_torque": "load-motor torque [N·m] on the element's inertia (load_motor)",
    "clamp_force": "clamp (normal) force [N] of the friction element of the same name, "
                   "from its actuator (solenoid_valve <k> / clutch_actuator <k>), >= 0",
}

#: channels whose value is clipped to >= 0 before it reaches the element
NONNEGATIVE_CHANNELS = frozenset({"brake_torque", "clamp_force"})


class NetworkError(ValueError):
    """The network is inconsistent: ``key`` is the element-relative key path."""

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason


@dataclass
class InertiaSpec:
    """``type: inertia``: a rigid rotating part; one truth joint."""
    name: str
    J: float                          # kg·m², > 0
    w0: float | None = None           # rad/s (None: from a rigid neighbour or an initial slip)
    phi0: float = 0.0                 # rad
    torque: str = ""                  # coupling/spring whose torque is the joint's effort ('' = applied sum)


@dataclass
class ConnectionSpec:
    """Connections and sources: ``rigid``, ``spring``, ``gear``, ``planetary``, ``torque``,
    ``quadratic_load`` (keys as the driveline spec; ``input`` for a torque)."""
    name: str
    type: str
    params: dict[str, Any]


@dataclass
class FrictionSpec:
    """A friction element: its class, params dataclass, flanges, sections, binding."""
    name: str
    cls: type
    params: Any
    a: str | None                     # None: ground (a brake)
    b: str
    sections: dict[str, Any] = field(default_factory=dict)
    input: str | None = None          # channel (None: no input)
    initial_slip: float | None = None  # rad/s, w_a - ratio*w_b at t = 0

    def create(self, a: str | None = None, b: str | None = None) -> Any:
        """A fresh element instance (elements carry state: mode, temperatures); ``a``/``b``
        override the flange inertias (the plant passes the solver nodes)."""
        b = b or self.b
        if self.cls.grounded:
            return self.cls(self.name, self.params, b, **self.sections)
        return self.cls(self.name, self.params, a or self.a, b, **self.sections)


@dataclass
class NetworkSpec:
    """The checked network, in declaration order."""
    inertias: list[InertiaSpec]
    connections: list[ConnectionSpec]
    frictions: list[FrictionSpec]
    order: list[str]                  # every element name, as declared

    def inertia(self, name: str) -> InertiaSpec | None:
        return next((i for i in self.inertias if i.name == name), None)

    def friction(self, name: str) -> FrictionSpec | None:
        return next((f for f in self.frictions if f.name == name), None)

    def bindings(self) -> dict[str, list[str]]:
        """Channel -> element names bound to it (``clamp_force`` per element)."""
        out: dict[str, list[str]] = {}
        for c in self.connections:
            if c.type == "torque":
                out.setdefault(c.params["input"], []).append(c.name)
        for f in self.frictions:
            if f.input is not None:
                out.setdefault(f.input, []).append(f.name)
        return out

    def joint_names(self) -> list[str]:
        """truth/joint_states names: inertias, then friction elements with a joint."""
        return [i.name for i in self.inertias] + [f.name for f in self.frictions if f.cls.truth_joint]


def rigid_clusters(spec: NetworkSpec) -> tuple[dict[str, str], dict[str, list[str]]]:
    """Union of rigidly coupled inertias: (inertia -> cluster root, root -> members in order).

    A rigid coupling that closes a loop raises NetworkError (a rigid loop)."""
    parent = {i.name: i.name for i in spec.inertias}

    def find(x: str) -> str:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for c in spec.connections:
        if c.type != "rigid":
            continue
        ra, rb = find(c.params["a"]), find(c.params["b"])
        if ra == rb:
            raise NetworkError(c.name, f"rigid loop: {c.params['a']} and {c.params['b']} are "
                                       "already rigidly joined")
        first, second = sorted((ra, rb), key=[i.name for i in spec.inertias].index)
        parent[second] = first
    root = {i.name: find(i.name) for i in spec.inertias}
    members: dict[str, list[str]] = {}
    for i in spec.inertias:
        members.setdefault(root[i.name], []).append(i.name)
    return root, members
