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

Layout: :mod:`.netlist` (checking the spec, resolving connections),
:mod:`.modes` (mode matrices and the stick/slip machine), :mod:`.codegen` (the
per-mode steppers); friction element types in :mod:`.elements`.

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
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .codegen import _COMPILED  # noqa: F401 - re-exported (cache of compiled steppers)
from .elements import FrictionElement
from .modes import BACKWARD, FORWARD, FREE, MODE_NAMES, STUCK, Mode, ModeMachine
from .netlist import (DrivelineError, Gear, Netlist, Node, Planetary, QuadraticLoad, Source,
                      Spring, build_netlist, check_input, num)

__all__ = ["Driveline", "DrivelineError", "FrictionState", "FORWARD", "STUCK", "BACKWARD", "FREE",
           "MODE_NAMES", "FrictionElement", "Node", "Gear", "Planetary", "Spring", "Source",
           "QuadraticLoad", "Netlist", "Mode"]


class Driveline(ModeMachine):
    """A rotational network integrated at a fixed step with exact stick-slip.

    ``spec`` is a plain mapping (keys below); ``dt`` is the physics step [s]
    (default 0.1 ms).  Inputs (torque of a source, the input ``u`` of a friction
    element) are floats or callables of time [s]; change them between steps with
    :meth:`set_input` or :meth:`inputs_for_step` + :meth:`commit_inputs`.

    Spec keys (each a mapping name -> parameters):
      ``inertias``: ``J`` [kg·m²] (0 allowed where constraints fix the speed),
      ``w0`` [rad/s], ``phi0`` [rad];
      ``gears``: ``a``, ``b``, ``ratio`` (``w_a = ratio*w_b``);
      ``planetaries``: ``sun``, ``ring``, ``carrier``, ``ratio`` (= z_ring/z_sun);
      ``springs``: ``a``, ``b``, ``c`` [N·m/rad], ``d`` [N·m·s/rad], ``phi_rel0`` [rad];
      ``torques``: ``at``, ``torque`` [N·m] (accelerating the node);
      ``quadratic_loads``: ``at``, ``tau_nominal`` [N·m], ``w_nominal`` [rad/s];
      ``clutches``: ``a``, ``b``, ``cgeo`` [m], ``fn_max`` [N], ``peak`` [-],
      ``friction`` (law), ``fn`` (normalised force input, default 0), ``ratio_b``, ``drag``;
      ``brakes``: as clutches with ``at`` instead of ``a``/``b``;
      ``frictions``: name -> :class:`~.elements.base.FrictionElement` instance (any type).
    Friction elements are ordered clutches, brakes, frictions.
    """

    def __init__(self, spec: Mapping[str, Any], dt: float = 1e-4) -> None:
        self.dt = num("driveline", "dt", dt, positive=True)
        nl = build_netlist(spec)
        self.netlist = nl
        self.nodes: list[Node] = nl.nodes
        self._node_index = nl.node_index
        self.gears = nl.gears
        self.planetaries = nl.planetaries
        self.springs = nl.springs
        self.sources = nl.sources
        self.loads = nl.loads
        self.frictions: list[FrictionElement] = nl.frictions
        self._inputs: list[Any] = nl.inputs
        self._input_index = nl.input_index
        n = len(self.nodes)
        self._J = np.array([nd.J for nd in self.nodes])
        self.phi = list(nl.phi0)
        self.w = list(nl.w0)
        self.work = [0.0] * len(self.frictions)
        self.t = 0.0
        self._k = 0                 # whole steps since t0 (t = t0 + k*dt off events)
        self._t0 = 0.0
        self._modes: dict[tuple, Mode] = {}
        self._cur: Mode | None = None
        self._gear_rows = nl.static_rows()
        self._scratch = [0.0] * (2 * n + len(self.frictions))
        self.events: list[tuple[float, str, int, int]] = []   # (t, element, old, new)
        self._project_initial()
        self._resolve_modes()

    def _node(self, elem: str, key: str, ref: Any) -> int:
        if ref not in self._node_index:
            known = ", ".join(sorted(self._node_index)) or "none"
            raise DrivelineError(f"{elem}.{key}: unknown inertia {ref!r} (known: {known})")
        return self._node_index[ref]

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
        value = check_input(name, value)
        if callable(old) != callable(value):
            self._modes.clear()          # generated code reads constants and callables differently
            self._cur = None
            self.__dict__.pop("_fp", None)
        self._inputs[i] = value

    def _input_value(self, i: int, t: float) -> float:
        u = self._inputs[i]
        return float(u(t)) if callable(u) else u

    # ------------------------------------------------------ physics (slow path)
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
            if mode != STUCK:
                td = f.drag(self._w_rel(f, w))
                if td != 0.0:
                    tq[f.b] -= f.rb * td
                    if f.a >= 0:
                        tq[f.a] += td
        return tq

    def _w_rel(self, f: FrictionElement, w: Sequence[float]) -> float:
        return f.rb * w[f.b] - (w[f.a] if f.a >= 0 else 0.0)

    def _fn(self, f: FrictionElement, t: float, w: Sequence[float]) -> float:
        """Normal force [N] of element ``f`` (its ``FN`` expression)."""
        u = self._input_value(f.input_index, t) if f.input_index is not None else 0.0
        return f.fn_value(u, w[f.a] if f.a >= 0 else 0.0, f.rb * w[f.b], t)

    def _sliding_torque(self, f: FrictionElement, t: float, w: Sequence[float]) -> float:
        return f.sliding_torque(self._fn(f, t, w), self._w_rel(f, w))

    def _capacity(self, f: FrictionElement, t: float, w: Sequence[float]) -> float:
        return f.capacity(self._fn(f, t, w))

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
        """Mode, slip, torque, friction power and work of friction element ``name``."""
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
                             self._capacity(f, self.t, self.w) if f.mode != FREE else 0.0)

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
