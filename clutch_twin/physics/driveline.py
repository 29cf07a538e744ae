"""Rotational driveline solver with event-exact stick-slip (MSL semantics).

A network of rigid inertias ("nodes") joined by ideal gears, ideal planetary
sets, spring-dampers and friction elements (clutch between two nodes, brake
from a node to ground), driven by torque sources and speed-dependent loads.

Method
------
For a given *mode* of every friction element (sliding forward ``+1``, sliding
backward ``-1``, stuck ``0``, free ``2`` -- the codes of the Modelica Standard
Library) the network is a linear constrained system::

    M dw/dt = tau(t, phi, w) + G^T lam,      G w = 0

with ``G`` the rows of gears, planetaries and stuck elements.  With ``N`` a
basis of ``null(G)`` the accelerations are ``a = P tau``, ``P = N (N^T M N)^-1
N^T``, and the constraint torques ``lam = L tau``.  ``P`` and ``L`` are
computed once per mode (cached) and compiled into a small generated Python
function that advances the state with Heun's method (2nd order) at a fixed
step, so the hot loop is plain float arithmetic.

Events are handled inside a step:

* a sliding element whose ``w_rel`` crosses zero: the crossing is located by
  interpolation, the step is split there, and the element sticks if the torque
  the stuck constraint needs is within ``peak*cgeo*mu(0)*fn`` (all stuck
  elements solved jointly), otherwise it keeps sliding the other way;
* a stuck element whose constraint torque exceeds its capacity breaks away in
  the direction of that torque (checked at every step start);
* ``fn <= 0`` makes an element free, ``fn > 0`` engages it again.

Redundant constraints (e.g. a rigid loop of stuck elements) make the stuck
torques indeterminate; that raises :class:`DrivelineError` naming them.

Sign conventions (as MSL): a clutch between flanges ``a`` and ``b`` has
``w_rel = w_b - w_a`` and torque ``tau``; it acts on node ``b`` with ``-tau``
and on ``a`` with ``+tau``; sliding ``tau = cgeo*mu(|w_rel|)*fn*sign(w_rel)``.
A brake is a clutch whose flange ``a`` is the ground.  A gear with ``ratio``
imposes ``w_a = ratio * w_b``; a planetary ``(1 + k) w_carrier = w_sun + k w_ring``.
Units: rad, rad/s, N·m, kg·m², N, W, J.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .friction import ConstantFriction, FrictionLaw, StribeckFriction, TableFriction

FORWARD, STUCK, BACKWARD, FREE = 1, 0, -1, 2
MODE_NAMES = {FORWARD: "forward", STUCK: "stuck", BACKWARD: "backward", FREE: "free"}

Input = "float | Callable[[float], float]"


#: compiled per-mode steppers by source text (identical networks share them)
_COMPILED: dict[str, Any] = {}


class DrivelineError(ValueError):
    """The network description is invalid or its constraints are indeterminate."""


@dataclass
class Node:
    name: str
    J: float
    index: int


@dataclass
class FrictionElement:
    name: str
    kind: str               # "clutch" | "brake"
    a: int                  # node index of flange a (-1 = ground for a brake)
    b: int                  # node index of flange b
    cgeo: float
    fn_max: float
    peak: float
    law: FrictionLaw
    input_index: int        # index into the input vector (normalised force)
    rb: float = 1.0         # flange b drives node b through an ideal gear: w_flange_b = rb * w_b
    drag: float = 0.0       # viscous drag when not stuck [N·m·s/rad]
    mode: int = FREE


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
class _Mode:
    """Matrices and compiled stepper of one mode combination."""
    P: np.ndarray
    L: np.ndarray
    rows: list[tuple[str, str]]          # (kind, name) per constraint row
    advance: Callable[..., tuple[int, int]]
    sample: Callable[[float], tuple[list[float], list[float]]]
    source: str = field(repr=False, default="")


def _law_from_spec(name: str, spec: Any) -> FrictionLaw:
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


def _num(elem: str, key: str, value: Any, *, positive: bool = False,
         nonneg: bool = False) -> float:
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


class Driveline:
    """A rotational network integrated at a fixed step with exact stick-slip.

    ``spec`` is a plain mapping (see ``from_spec`` keys below); ``dt`` is the
    physics step [s] (default 0.1 ms).  Inputs (torque of a source,
    normalised normal force of a friction element) are floats or callables of
    time [s]; change them between steps with :meth:`set_input`.

    Spec keys (each a mapping name -> parameters):
      ``inertias``: ``J`` [kg·m²] (0 allowed where constraints fix the speed),
      ``w0`` [rad/s], ``phi0`` [rad];
      ``gears``: ``a``, ``b``, ``ratio`` (``w_a = ratio*w_b``);
      ``planetaries``: ``sun``, ``ring``, ``carrier``, ``ratio`` (= z_ring/z_sun);
      ``springs``: ``a``, ``b``, ``c`` [N·m/rad], ``d`` [N·m·s/rad], ``phi_rel0`` [rad];
      ``torques``: ``at``, ``torque`` [N·m] (accelerating the node);
      ``quadratic_loads``: ``at``, ``tau_nominal`` [N·m], ``w_nominal`` [rad/s];
      ``clutches``: ``a``, ``b``, ``cgeo`` [m], ``fn_max`` [N], ``peak`` [-],
      ``friction`` (law), ``fn`` (normalised force input, default 0);
      ``brakes``: as clutches with ``at`` instead of ``a``/``b``.
    """

    def __init__(self, spec: Mapping[str, Any], dt: float = 1e-4) -> None:
        self.dt = _num("driveline", "dt", dt, positive=True)
        self.nodes: list[Node] = []
        self._node_index: dict[str, int] = {}
        self.gears: list[Gear] = []
        self.planetaries: list[Planetary] = []
        self.springs: list[Spring] = []
        self.sources: list[Source] = []
        self.loads: list[QuadraticLoad] = []
        self.frictions: list[FrictionElement] = []
        self._inputs: list[Any] = []
        self._input_index: dict[str, int] = {}
        self._names: set[str] = set()
        self._build(spec)
        n = len(self.nodes)
        self._J = np.array([nd.J for nd in self.nodes])
        self.phi = [float(spec["inertias"][nd.name].get("phi0", 0.0)) for nd in self.nodes]
        self.w = [float(spec["inertias"][nd.name].get("w0", 0.0)) for nd in self.nodes]
        self.work = [0.0] * len(self.frictions)
        self.t = 0.0
        self._k = 0                 # whole steps since t0 (t = t0 + k*dt off events)
        self._t0 = 0.0
        self._modes: dict[tuple, _Mode] = {}
        self._cur: _Mode | None = None
        self._gear_rows = self._static_rows()
        self._scratch = [0.0] * (2 * n + len(self.frictions))
        self.events: list[tuple[float, str, int, int]] = []   # (t, element, old, new)
        self._project_initial()
        self._resolve_modes()

    # ------------------------------------------------------------------ build
    def _claim(self, name: str) -> None:
        if not isinstance(name, str) or not name:
            raise DrivelineError(f"element names must be non-empty strings, got {name!r}")
        if name in self._names:
            raise DrivelineError(f"{name}: duplicate element name")
        self._names.add(name)

    def _node(self, elem: str, key: str, ref: Any) -> int:
        if ref not in self._node_index:
            known = ", ".join(sorted(self._node_index)) or "none"
            raise DrivelineError(f"{elem}.{key}: unknown inertia {ref!r} (known: {known})")
        return self._node_index[ref]

    def _add_input(self, name: str, value: Any) -> int:
        self._input_index[name] = len(self._inputs)
        self._inputs.append(self._check_input(name, value))
        return self._input_index[name]

    @staticmethod
    def _check_input(name: str, value: Any) -> Any:
        if callable(value):
            return value
        return _num(name, "input", value)

    def _build(self, spec: Mapping[str, Any]) -> None:
        known = {"inertias", "gears", "planetaries", "springs", "torques",
                 "quadratic_loads", "clutches", "brakes"}
        unknown = set(spec) - known
        if unknown:
            raise DrivelineError(f"unknown network keys {sorted(unknown)} (known: {sorted(known)})")
        inertias = spec.get("inertias") or {}
        if not inertias:
            raise DrivelineError("inertias: the network needs at least one inertia")

        def fields(elem: str, p: Mapping[str, Any], allowed: set[str], required: set[str]) -> None:
            if not isinstance(p, Mapping):
                raise DrivelineError(f"{elem}: expected a mapping of parameters, got {p!r}")
            extra = set(p) - allowed
            if extra:
                raise DrivelineError(f"{elem}.{sorted(extra)[0]}: unknown key (known: {sorted(allowed)})")
            missing = required - set(p)
            if missing:
                raise DrivelineError(f"{elem}.{sorted(missing)[0]}: missing")

        for name, p in inertias.items():
            self._claim(name)
            fields(name, p, {"J", "w0", "phi0"}, {"J"})
            J = _num(name, "J", p["J"], nonneg=True)
            for key in ("w0", "phi0"):
                _num(name, key, p.get(key, 0.0))
            self._node_index[name] = len(self.nodes)
            self.nodes.append(Node(name, J, len(self.nodes)))
        for name, p in (spec.get("gears") or {}).items():
            self._claim(name)
            fields(name, p, {"a", "b", "ratio"}, {"a", "b", "ratio"})
            r = _num(name, "ratio", p["ratio"])
            if r == 0.0:
                raise DrivelineError(f"{name}.ratio: must be non-zero")
            self.gears.append(Gear(name, self._node(name, "a", p["a"]), self._node(name, "b", p["b"]), r))
        for name, p in (spec.get("planetaries") or {}).items():
            self._claim(name)
            fields(name, p, {"sun", "ring", "carrier", "ratio"}, {"sun", "ring", "carrier", "ratio"})
            k = _num(name, "ratio", p["ratio"], positive=True)
            self.planetaries.append(Planetary(name, self._node(name, "sun", p["sun"]),
                                              self._node(name, "ring", p["ring"]),
                                              self._node(name, "carrier", p["carrier"]), k))
        for name, p in (spec.get("springs") or {}).items():
            self._claim(name)
            fields(name, p, {"a", "b", "c", "d", "phi_rel0"}, {"a", "b"})
            self.springs.append(Spring(name, self._node(name, "a", p["a"]), self._node(name, "b", p["b"]),
                                       _num(name, "c", p.get("c", 0.0), nonneg=True),
                                       _num(name, "d", p.get("d", 0.0), nonneg=True),
                                       _num(name, "phi_rel0", p.get("phi_rel0", 0.0))))
        for name, p in (spec.get("torques") or {}).items():
            self._claim(name)
            fields(name, p, {"at", "torque"}, {"at"})
            self.sources.append(Source(name, self._node(name, "at", p["at"]),
                                       self._add_input(name, p.get("torque", 0.0))))
        for name, p in (spec.get("quadratic_loads") or {}).items():
            self._claim(name)
            fields(name, p, {"at", "tau_nominal", "w_nominal"}, {"at", "tau_nominal", "w_nominal"})
            self.loads.append(QuadraticLoad(name, self._node(name, "at", p["at"]),
                                            _num(name, "tau_nominal", p["tau_nominal"]),
                                            _num(name, "w_nominal", p["w_nominal"], positive=True)))
        for kind, key in (("clutch", "clutches"), ("brake", "brakes")):
            for name, p in (spec.get(key) or {}).items():
                self._claim(name)
                flanges = {"a", "b"} if kind == "clutch" else {"at"}
                fields(name, p, flanges | {"cgeo", "fn_max", "peak", "friction", "fn", "ratio_b", "drag"},
                       flanges)
                if kind == "clutch":
                    a, b = self._node(name, "a", p["a"]), self._node(name, "b", p["b"])
                    if a == b:
                        raise DrivelineError(f"{name}: flanges a and b are the same inertia")
                else:
                    a, b = -1, self._node(name, "at", p["at"])
                peak = _num(name, "peak", p.get("peak", 1.0), positive=True)
                if peak < 1.0:
                    raise DrivelineError(f"{name}.peak: must be >= 1 (static/sliding ratio), got {peak:g}")
                self.frictions.append(FrictionElement(
                    name, kind, a, b, _num(name, "cgeo", p.get("cgeo", 1.0), positive=True),
                    _num(name, "fn_max", p.get("fn_max", 1.0), positive=True), peak,
                    _law_from_spec(name, p.get("friction")), self._add_input(name, p.get("fn", 0.0)),
                    rb=_num(name, "ratio_b", p.get("ratio_b", 1.0)),
                    drag=_num(name, "drag", p.get("drag", 0.0), nonneg=True)))
                if self.frictions[-1].rb == 0.0:
                    raise DrivelineError(f"{name}.ratio_b: must be non-zero")

    def _static_rows(self) -> list[tuple[str, str, np.ndarray]]:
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

    # ----------------------------------------------------------------- inputs
    def input_slot(self, name: str) -> int:
        """Index of input ``name`` in :meth:`inputs_for_step`."""
        try:
            return self._input_index[name]
        except KeyError:
            raise DrivelineError(f"{name}: no such input (known: {sorted(self._input_index)})") from None

    def inputs_for_step(self) -> list[Any]:
        """The input vector to fill in place (constants only) before :meth:`commit_inputs`."""
        return self._inputs

    def commit_inputs(self) -> None:
        """Validate inputs written in place by :meth:`inputs_for_step`'s caller (finite floats)."""
        for i, u in enumerate(self._inputs):
            if not callable(u) and not -math.inf < u < math.inf:
                name = next(n for n, j in self._input_index.items() if j == i)
                raise DrivelineError(f"{name}.input: must be finite, got {u!r}")

    def set_input(self, name: str, value: "float | Callable[[float], float]") -> None:
        """Set a source torque [N·m] or a friction element's normalised force."""
        try:
            i = self._input_index[name]
        except KeyError:
            raise DrivelineError(f"{name}: no such input (known: {sorted(self._input_index)})") from None
        old = self._inputs[i]
        value = self._check_input(name, value)
        if callable(old) != callable(value):
            self._modes.clear()          # generated code reads constants and callables differently
            self._cur = None
        self._inputs[i] = value

    def _input_value(self, i: int, t: float) -> float:
        u = self._inputs[i]
        return float(u(t)) if callable(u) else u

    # ----------------------------------------------------------------- modes
    def _mode_key(self) -> tuple[int, ...]:
        return tuple(f.mode for f in self.frictions)

    def _current(self) -> _Mode:
        """The mode object of the present modes (cached until a mode changes)."""
        m = self._cur
        if m is None:
            m = self._cur = self._mode()
        return m

    def _mode(self, key: tuple[int, ...] | None = None) -> _Mode:
        if key is None:
            self._cur = None
            key = self._mode_key()
        m = self._modes.get(key)
        if m is None:
            m = self._build_mode(key)
            self._modes[key] = m
        return m

    def _constraint_rows(self, key: tuple[int, ...]) -> list[tuple[str, str, np.ndarray]]:
        n = len(self.nodes)
        rows = list(self._gear_rows)
        for f, mode in zip(self.frictions, key):
            if mode == STUCK:
                r = np.zeros(n)
                r[f.b] += f.rb
                if f.a >= 0:
                    r[f.a] -= 1.0
                rows.append((f.kind, f.name, r))
        return rows

    def _build_mode(self, key: tuple[int, ...]) -> _Mode:
        n = len(self.nodes)
        rows = self._constraint_rows(key)
        M = np.diag(self._J)
        if rows:
            G = np.array([r for _, _, r in rows])
            u, s, vt = np.linalg.svd(G)
            tol = max(G.shape) * np.finfo(float).eps * (s[0] if s.size else 1.0) * 10
            rank = int((s > tol).sum())
            if rank < len(rows):
                # left null vectors name the rows that form a redundant loop
                left = u[:, rank:]
                involved = [f"{kind} {name}" for (kind, name, _), c in zip(rows, np.abs(left).max(axis=1))
                            if c > 1e-9]
                raise DrivelineError(
                    "indeterminate constraint torques: redundant rigid constraints (a rigid loop) among "
                    + ", ".join(involved))
            N = vt[rank:].T
        else:
            G = np.zeros((0, n))
            N = np.eye(n)
        if N.shape[1] == 0:
            P = np.zeros((n, n))
        else:
            Mr = N.T @ M @ N
            ev = np.linalg.eigvalsh(Mr)
            if ev.min() <= 1e-12 * max(1.0, ev.max()):
                zero = [self.nodes[i].name for i in range(n) if self._J[i] == 0.0]
                raise DrivelineError(
                    "a degree of freedom has no inertia in mode "
                    + self.describe_modes(key) + f" (massless inertias: {', '.join(zero) or 'none'})")
            P = N @ np.linalg.solve(Mr, N.T)
        if len(rows):
            L = np.linalg.solve(G @ G.T, G @ (M @ P - np.eye(n)))
        else:
            L = np.zeros((0, n))
        P[np.abs(P) < 1e-15 * max(1.0, np.abs(P).max())] = 0.0
        src, fns = self._generate(key, P, L, [(k, nm) for k, nm, _ in rows])
        return _Mode(P, L, [(k, nm) for k, nm, _ in rows], fns["advance"], fns["sample"], src)

    def describe_modes(self, key: tuple[int, ...] | None = None) -> str:
        key = self._mode_key() if key is None else key
        return ", ".join(f"{f.name}={MODE_NAMES[m]}" for f, m in zip(self.frictions, key))

    # ------------------------------------------------------------- codegen
    def _generate(self, key: tuple[int, ...], P: np.ndarray, L: np.ndarray,
                  rows: list[tuple[str, str]]) -> tuple[str, Callable[..., tuple[int, int]]]:
        """Compile the stepper of one mode: Heun steps with in-loop event checks.

        Signature ``advance(t0, h, nmax, check, detect) -> (steps_done, event)``;
        event 0 none, 1 boundary event at a step start (state not advanced),
        2 zero crossing inside the candidate step (candidate in ``_scratch``).
        """
        n = len(self.nodes)
        ns: dict[str, Any] = {"math": math, "exp": math.exp}
        lines: list[str] = []
        emit = lines.append
        nf = len(self.frictions)
        const = [not callable(u) for u in self._inputs]

        def prologue() -> None:
            """Read the state, and the inputs, which are constant during one call."""
            emit("    phi = self.phi; w = self.w; work = self.work; u = self._inputs; out = self._scratch")
            for i in range(n):
                emit(f"    p{i} = phi[{i}]; w{i} = w[{i}]")
            for idx, c in enumerate(const):
                if c:
                    emit(f"    U{idx} = u[{idx}]")
            for k, (f, mode) in enumerate(zip(self.frictions, key)):
                if const[f.input_index]:
                    emit(f"    fn{k}c = {f.fn_max!r} * U{f.input_index}")
                    if mode in (FORWARD, BACKWARD):
                        emit(f"    cf{k} = {float(mode) * f.cgeo!r} * fn{k}c")
                    if mode == STUCK:
                        ns[f"mu0_{k}"] = f.law.mu
                        emit(f"    cap{k} = {f.peak * f.cgeo!r} * fn{k}c * mu0_{k}(0.0) * (1.0 + 1e-9)")

        def mu_expr(k: int, f: FrictionElement, wr: str) -> str:
            """Inline the coefficient of immutable laws; call the law otherwise."""
            law = f.law
            if type(law) is ConstantFriction:
                return repr(law.value)
            if type(law) is StribeckFriction:
                dmu, inv = law.mu_static - law.mu_slip, 1.0 / law.w_s
                if law.sigma == 1.0:
                    return f"({law.mu_slip!r} + {dmu!r} * exp(-abs({wr}) * {inv!r}))"
                if law.sigma == 2.0:
                    return f"({law.mu_slip!r} + {dmu!r} * exp(-({wr} * {inv!r}) ** 2))"
                return f"({law.mu_slip!r} + {dmu!r} * exp(-(abs({wr}) * {inv!r}) ** {law.sigma!r}))"
            ns[f"mu{k}"] = law.mu
            return f"mu{k}({wr})"

        emit("def advance(t0, h, nmax, check, detect):")
        prologue()
        for k in range(nf):
            emit(f"    W{k} = work[{k}]")
        # engagement changes of constant inputs: checked once per call
        conds0 = []
        for k, (f, mode) in enumerate(zip(self.frictions, key)):
            if const[f.input_index]:
                conds0.append(f"fn{k}c > 0.0" if mode == FREE else f"fn{k}c <= 0.0")
        if conds0:
            emit("    if check and (" + " or ".join(conds0) + "):")
            emit("        return 0, 1")

        def store(indent: str) -> None:
            for i in range(n):
                emit(f"{indent}phi[{i}] = p{i}; w[{i}] = w{i}")
            for k in range(nf):
                emit(f"{indent}work[{k}] = W{k}")

        def inp(idx: int, tvar: str) -> str:
            if callable(self._inputs[idx]):
                ns[f"f{idx}"] = self._inputs[idx]
                return f"f{idx}({tvar})"
            return f"U{idx}"

        def torques(sfx: str, pv: str, wv: str, tvar: str, stage1: bool) -> None:
            """Emit node torques tq{i}{sfx} and friction powers P{k}{sfx}."""
            acc: list[list[str]] = [[] for _ in range(n)]
            for s in self.sources:
                emit(f"        T{s.input_index}{sfx} = {inp(s.input_index, tvar)}")
                acc[s.at].append(f"+ T{s.input_index}{sfx}")
            for j, ld in enumerate(self.loads):
                c = ld.tau_nominal / ld.w_nominal ** 2
                emit(f"        Q{j}{sfx} = {c!r} * {wv}{ld.at} * {wv}{ld.at}")
                acc[ld.at].append(f"+ Q{j}{sfx}")
            for j, sp in enumerate(self.springs):
                emit(f"        S{j}{sfx} = {sp.c!r} * ({pv}{sp.b} - {pv}{sp.a} - {sp.phi_rel0!r})"
                     f" + {sp.d!r} * ({wv}{sp.b} - {wv}{sp.a})")
                acc[sp.b].append(f"- S{j}{sfx}")
                acc[sp.a].append(f"+ S{j}{sfx}")
            for k, (f, mode) in enumerate(zip(self.frictions, key)):
                wb = f"{wv}{f.b}" if f.rb == 1.0 else f"{f.rb!r} * {wv}{f.b}"
                emit(f"        wr{k}{sfx} = {wb} - {wv}{f.a}" if f.a >= 0 else f"        wr{k}{sfx} = {wb}")
                c = const[f.input_index]
                if not c and (stage1 or mode in (FORWARD, BACKWARD)):
                    emit(f"        fn{k}{sfx} = {f.fn_max!r} * {inp(f.input_index, tvar)}")
                if mode in (FORWARD, BACKWARD):
                    factor = f"cf{k}" if c else f"{float(mode) * f.cgeo!r} * fn{k}{sfx}"
                    emit(f"        tau{k}{sfx} = {factor} * {mu_expr(k, f, f'wr{k}{sfx}')}")
                    emit(f"        P{k}{sfx} = tau{k}{sfx} * wr{k}{sfx}")
                    acc[f.b].append(f"- tau{k}{sfx}" if f.rb == 1.0 else f"- {f.rb!r} * tau{k}{sfx}")
                    if f.a >= 0:
                        acc[f.a].append(f"+ tau{k}{sfx}")
                else:
                    emit(f"        P{k}{sfx} = 0.0")
                if f.drag > 0.0 and mode != STUCK:
                    emit(f"        dr{k}{sfx} = {f.drag!r} * wr{k}{sfx}")
                    acc[f.b].append(f"- {f.rb!r} * dr{k}{sfx}")
                    if f.a >= 0:
                        acc[f.a].append(f"+ dr{k}{sfx}")
            for i in range(n):
                expr = " ".join(acc[i]) if acc[i] else "+ 0.0"
                emit(f"        tq{i}{sfx} = 0.0 {expr}")

        def accel(sfx: str, out_name: str) -> None:
            for i in range(n):
                terms = [f"{float(P[i, j])!r} * tq{j}{sfx}" for j in range(n) if P[i, j] != 0.0]
                emit(f"        {out_name}{i} = " + (" + ".join(terms) if terms else "0.0"))

        emit("    k = 0")
        emit("    while k < nmax:")
        emit("        t = t0 + k * h")
        torques("a", "p", "w", "t", True)
        # boundary events at the step start: engagement changes and break-away
        emit("        if check:")
        conds = []
        row_of = {name: r for r, (_, name) in enumerate(rows)}
        for k, (f, mode) in enumerate(zip(self.frictions, key)):
            c = const[f.input_index]
            if not c:
                conds.append(f"fn{k}a > 0.0" if mode == FREE else f"fn{k}a <= 0.0")
            if mode == STUCK:
                r = row_of[f.name]
                terms = [f"{float(L[r, j])!r} * tq{j}a" for j in range(n) if L[r, j] != 0.0]
                ns[f"mu0_{k}"] = f.law.mu
                emit(f"            lam{k} = " + (" + ".join(terms) if terms else "0.0"))
                cap = f"cap{k}" if c else f"{f.peak * f.cgeo!r} * fn{k}a * mu0_{k}(0.0) * (1.0 + 1e-9)"
                conds.append(f"abs(lam{k}) > {cap}")
        if conds:
            emit("            if " + " or ".join(conds) + ":")
            store("                ")
            emit("                return k, 1")
        else:
            emit("            pass")
        accel("a", "a")
        for i in range(n):
            emit(f"        q{i} = p{i} + h * w{i}; v{i} = w{i} + h * a{i}")
        emit("        t1 = t + h")
        torques("b", "q", "v", "t1", False)
        accel("b", "b")
        for i in range(n):
            emit(f"        np{i} = p{i} + 0.5 * h * (w{i} + v{i}); nw{i} = w{i} + 0.5 * h * (a{i} + b{i})")
        for k in range(nf):
            emit(f"        nW{k} = W{k} + 0.5 * h * (P{k}a + P{k}b)")
        sliding = [(k, f, mode) for k, (f, mode) in enumerate(zip(self.frictions, key))
                   if mode in (FORWARD, BACKWARD)]
        if sliding:
            checks = []
            for k, f, mode in sliding:
                wb = f"nw{f.b}" if f.rb == 1.0 else f"{f.rb!r} * nw{f.b}"
                wr = f"({wb} - nw{f.a})" if f.a >= 0 else wb
                checks.append(f"{float(mode)!r} * {wr} <= 0.0")
            emit("        if detect and (" + " or ".join(checks) + "):")
            for i in range(n):
                emit(f"            out[{i}] = np{i}; out[{n + i}] = nw{i}")
            for k in range(nf):
                emit(f"            out[{2 * n + k}] = nW{k}")
            store("            ")
            emit("            return k, 2")
        for i in range(n):
            emit(f"        p{i} = np{i}; w{i} = nw{i}")
        for k in range(nf):
            emit(f"        W{k} = nW{k}")
        emit("        k += 1")
        store("    ")
        emit("    return k, 0")
        # sampler: accelerations and element torques at the current state
        emit("def sample(t):")
        prologue()
        emit("    if True:")
        torques("a", "p", "w", "t", True)
        accel("a", "a")
        taus = []
        for k, (f, mode) in enumerate(zip(self.frictions, key)):
            if mode == STUCK:
                r = row_of[f.name]
                terms = [f"{float(L[r, j])!r} * tq{j}a" for j in range(n) if L[r, j] != 0.0]
                taus.append("-(" + (" + ".join(terms) if terms else "0.0") + ")")
            elif mode in (FORWARD, BACKWARD):
                taus.append(f"tau{k}a")
            else:
                taus.append("0.0")
        emit("        return [" + ", ".join(f"a{i}" for i in range(n)) + "], [" + ", ".join(taus) + "]")
        src = "\n".join(lines)
        ns["self"] = self
        code = _COMPILED.get(src)
        if code is None:
            if len(_COMPILED) > 512:
                _COMPILED.clear()
            code = _COMPILED[src] = compile(src, f"<driveline mode {self.describe_modes(key)}>", "exec")
        exec(code, ns)
        return src, {"advance": ns["advance"], "sample": ns["sample"]}

    # ------------------------------------------------------------- physics
    def _node_torques(self, t: float, phi: Sequence[float], w: Sequence[float],
                      key: tuple[int, ...]) -> np.ndarray:
        """Applied (non-constraint) torques on every node [N·m]."""
        tq = np.zeros(len(self.nodes))
        for s in self.sources:
            tq[s.at] += self._input_value(s.input_index, t)
        for ld in self.loads:
            tq[ld.at] += ld.tau_nominal * (w[ld.at] / ld.w_nominal) ** 2
        for sp in self.springs:
            f = sp.c * (phi[sp.b] - phi[sp.a] - sp.phi_rel0) + sp.d * (w[sp.b] - w[sp.a])
            tq[sp.b] -= f
            tq[sp.a] += f
        for f, mode in zip(self.frictions, key):
            if mode in (FORWARD, BACKWARD):
                tau = mode * self._sliding_torque(f, t, w)
                tq[f.b] -= f.rb * tau
                if f.a >= 0:
                    tq[f.a] += tau
            if f.drag > 0.0 and mode != STUCK:
                td = f.drag * self._w_rel(f, w)
                tq[f.b] -= f.rb * td
                if f.a >= 0:
                    tq[f.a] += td
        return tq

    def _w_rel(self, f: FrictionElement, w: Sequence[float]) -> float:
        return f.rb * w[f.b] - (w[f.a] if f.a >= 0 else 0.0)

    def _fn(self, f: FrictionElement, t: float) -> float:
        return f.fn_max * self._input_value(f.input_index, t)

    def _sliding_torque(self, f: FrictionElement, t: float, w: Sequence[float]) -> float:
        return f.cgeo * self._fn(f, t) * f.law.mu(self._w_rel(f, w))

    def _capacity(self, f: FrictionElement, t: float) -> float:
        return f.peak * f.cgeo * f.law.mu(0.0) * self._fn(f, t)

    def _stuck_torques(self, t: float, key: tuple[int, ...]) -> dict[int, float]:
        """Element torque ``tau`` of every stuck element (MSL sign) in mode ``key``."""
        m = self._mode(key)
        lam = m.L @ self._node_torques(t, self.phi, self.w, key)
        out = {}
        names = {f.name: i for i, f in enumerate(self.frictions)}
        for (kind, name), value in zip(m.rows, lam):
            if kind in ("clutch", "brake"):
                out[names[name]] = -float(value)
        return out

    def _project(self, key: tuple[int, ...]) -> None:
        """Momentum-conserving projection of the speeds onto mode ``key``'s constraints."""
        m = self._mode(key)
        w = m.P @ (self._J * np.array(self.w))
        self.w = [float(x) for x in w]   # massless nodes carry no momentum: P sets their speed

    def _project_initial(self) -> None:
        rows = self._gear_rows
        if rows:
            G = np.array([r for _, _, r in rows])
            if np.abs(G @ np.array(self.w)).max() > 1e-9 * max(1.0, np.abs(self.w).max()):
                key = tuple(FREE for _ in self.frictions)
                for f in self.frictions:
                    f.mode = FREE
                self._project(key)

    def _set_mode(self, k: int, mode: int, t: float) -> None:
        self._cur = None
        f = self.frictions[k]
        if f.mode != mode:
            self.events.append((t, f.name, f.mode, mode))
            f.mode = mode

    def _resolve_modes(self) -> None:
        """Make every element's mode consistent with fn, slip and stuck torques at ``self.t``."""
        t = self.t
        eps = 1e-9
        for k, f in enumerate(self.frictions):
            fn = self._fn(f, t)
            wr = self._w_rel(f, self.w)
            if fn <= 0.0:
                self._set_mode(k, FREE, t)
            elif f.mode == FREE:
                if abs(wr) > eps * max(1.0, max(abs(x) for x in self.w)):
                    self._set_mode(k, FORWARD if wr > 0 else BACKWARD, t)
                else:
                    self._set_mode(k, STUCK, t)
        for _ in range(4 * len(self.frictions) + 4):
            key = self._mode_key()
            if STUCK in key:
                saved = list(self.w)
                self._project(key)
                stuck = self._stuck_torques(t, key)
                worst, worst_ratio = -1, 1.0 + 1e-12
                for k, tau in stuck.items():
                    cap = self._capacity(self.frictions[k], t)
                    ratio = abs(tau) / cap if cap > 0.0 else math.inf
                    if ratio > worst_ratio:
                        worst, worst_ratio = k, ratio
                if worst >= 0:
                    self.w = saved
                    self._set_mode(worst, FORWARD if stuck[worst] > 0 else BACKWARD, t)
                    continue
            self._mode(key)      # build (and check determinacy) now
            return
        raise DrivelineError(f"no consistent mode found at t = {t:g} s ({self.describe_modes()})")

    def _try_stick(self, k: int) -> None:
        """Element ``k`` reached zero slip: stick if the stuck torques allow it, else reverse."""
        f = self.frictions[k]
        t = self.t
        old = f.mode
        saved = list(self.w)
        self._cur = None
        f.mode = STUCK
        key = self._mode_key()
        try:
            self._project(key)
        except DrivelineError:
            f.mode = old
            self.w = saved
            raise
        stuck = self._stuck_torques(t, key)
        cap = self._capacity(f, t)
        if abs(stuck[k]) <= cap * (1.0 + 1e-12):
            f.mode = old
            self._set_mode(k, STUCK, t)
            self._resolve_modes()         # other stuck elements may now break away
            return
        # cannot hold: slide on through zero in the other direction
        f.mode = old
        self.w = saved
        self._set_mode(k, -old, t)
        self._resolve_modes()

    # -------------------------------------------------------------- stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps of ``dt``."""
        self._advance_steps(n)

    def advance_to(self, t_end: float) -> None:
        """Advance to time ``t_end`` [s] on the step grid (rounded to whole steps)."""
        n = int(round((t_end - self._t0) / self.dt)) - self._k
        if n > 0:
            self._advance_steps(n)

    def _advance_steps(self, n: int) -> None:
        h = self.dt
        while n > 0:
            m = self._current()
            t0 = self._t0 + self._k * h
            done, event = m.advance(t0, h, n, True, True)
            self._k += done
            n -= done
            self.t = self._t0 + self._k * h
            if event == 0:
                continue
            if event == 1:
                self._resolve_modes()
                m2 = self._mode()
                self._cur = m2
                if m2 is m:
                    raise DrivelineError(f"mode event at t = {self.t:g} s did not change the mode "
                                         f"({self.describe_modes()})")
                continue
            # zero crossing inside the candidate step: split the step there
            self._split_step(h)
            self._k += 1
            n -= 1
            self.t = self._t0 + self._k * h

    def _split_step(self, h: float) -> None:
        """Finish one step of size ``h`` whose candidate crossed zero slip."""
        t_start = self.t
        remaining = h
        for _ in range(4 * len(self.frictions) + 8):
            nn = len(self.nodes)
            cand_w = self._scratch[nn:2 * nn]
            theta, which = 1.0, -1
            for k, f in enumerate(self.frictions):
                if f.mode not in (FORWARD, BACKWARD):
                    continue
                w0 = self._w_rel(f, self.w)
                w1 = self._w_rel(f, cand_w)
                if f.mode * w1 <= 0.0:
                    th = w0 / (w0 - w1) if w0 != w1 else 0.0
                    if th < theta or which < 0:
                        theta, which = min(max(th, 0.0), 1.0), k
            hs = theta * remaining
            if hs > 0.0:
                self._mode().advance(t_start, hs, 1, False, False)
            t_start += hs
            remaining -= hs
            self.t = t_start
            self._try_stick(which)
            if remaining <= 1e-12 * h:
                return
            done, event = self._mode().advance(t_start, remaining, 1, False, True)
            if event == 0:
                return
        raise DrivelineError(f"too many mode events within one step at t = {self.t:g} s")

    # --------------------------------------------------------------- outputs
    def sample(self) -> tuple[list[float], list[float]]:
        """Fast outputs at the current time: (node accelerations [rad/s²] in node
        order, torque ``tau`` [N·m] of every friction element in declaration order)."""
        return self._current().sample(self.t)

    def node(self, name: str) -> tuple[float, float]:
        """``(phi [rad], w [rad/s])`` of inertia ``name``."""
        i = self._node(name, "node", name)
        return self.phi[i], self.w[i]

    def friction_index(self, name: str) -> int:
        for k, f in enumerate(self.frictions):
            if f.name == name:
                return k
        raise DrivelineError(f"{name}: no such clutch or brake")

    def friction_state(self, name: str) -> "FrictionState":
        """Mode, slip, torque, friction power and work of clutch/brake ``name``."""
        k = self.friction_index(name)
        f = self.frictions[k]
        wr = self._w_rel(f, self.w)
        if f.mode in (FORWARD, BACKWARD):
            tau = f.mode * self._sliding_torque(f, self.t, self.w)
        elif f.mode == STUCK:
            tau = self._stuck_torques(self.t, self._mode_key())[k]
        else:
            tau = 0.0
        return FrictionState(f.mode, wr, tau, tau * wr, self.work[k],
                             self._capacity(f, self.t) if f.mode != FREE else 0.0)

    def constraint_torque(self, name: str) -> float:
        """Constraint torque [N·m] of a gear/planetary row or stuck element ``name``.

        For a gear the value is the torque acting on flange ``a`` from the gear;
        for a planetary it is the sun torque (the ring and carrier carry ``ratio`` and
        ``-(1 + ratio)`` times it).
        """
        key = self._mode_key()
        m = self._mode(key)
        lam = m.L @ self._node_torques(self.t, self.phi, self.w, key)
        for (kind, nm), value in zip(m.rows, lam):
            if nm == name:
                return float(value)
        raise DrivelineError(f"{name}: not a constraint in mode {self.describe_modes(key)}")

    def kinetic_energy(self) -> float:
        """Sum of ``J w²/2`` [J]."""
        return 0.5 * float(np.dot(self._J, np.square(self.w)))

    def modes(self) -> dict[str, int]:
        return {f.name: f.mode for f in self.frictions}


@dataclass(frozen=True)
class FrictionState:
    """Outputs of a friction element at the current time (MSL signs)."""
    mode: int          # +1 forward, 0 stuck, -1 backward, 2 free
    w_rel: float       # w_b - w_a [rad/s]
    tau: float         # element torque [N·m]: acts on b with -tau, on a with +tau
    power: float       # friction (loss) power tau*w_rel [W], >= 0
    work: float        # cumulative friction work [J]
    capacity: float    # static capacity peak*cgeo*mu(0)*fn [N·m]
