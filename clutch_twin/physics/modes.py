"""The stick/slip machine of the driveline, the same for every friction element.

Modes (MSL codes): sliding forward ``+1``, backward ``-1``, stuck ``0``, free ``2``.
For a combination of modes the network is ``M dw/dt = tau + G^T lam, G w = 0``
with ``G`` the rows of gears, planetaries and stuck elements; :func:`mode_matrices`
gives ``P`` (accelerations ``a = P tau``) and ``L`` (constraint torques ``lam = L tau``).
:class:`ModeMachine` (mixed into :class:`~.driveline.Driveline`) switches modes:

* ``fn <= 0`` frees an element, ``fn > 0`` engages it (stuck at zero slip, else sliding);
* a sliding element reaching zero slip sticks if the stuck torques (all stuck elements
  solved jointly) are within capacity, else slides on the other way;
* a stuck element whose torque exceeds its capacity breaks away in its direction.

Elements provide only normal force, coefficient, torque and capacity
(:class:`~.elements.base.FrictionElement`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .netlist import DrivelineError

FORWARD, STUCK, BACKWARD, FREE = 1, 0, -1, 2
MODE_NAMES = {FORWARD: "forward", STUCK: "stuck", BACKWARD: "backward", FREE: "free"}


@dataclass
class Mode:
    """Matrices and compiled stepper of one mode combination."""
    P: np.ndarray
    L: np.ndarray
    rows: list[tuple[str, str]]          # (kind, name) per constraint row
    advance: Callable[..., tuple[int, int]]
    sample: Callable[[float], tuple[list[float], list[float]]]
    source: str = field(repr=False, default="")


def mode_matrices(J: np.ndarray, rows: list[tuple[str, str, np.ndarray]], node_names: list[str],
                  describe: str) -> tuple[np.ndarray, np.ndarray]:
    """``(P, L)`` of constraint ``rows``; DrivelineError for a rigid loop or a massless DoF."""
    n = len(J)
    M = np.diag(J)
    if rows:
        G = np.array([r for _, _, r in rows])
        u, s, vt = np.linalg.svd(G)
        tol = max(G.shape) * np.finfo(float).eps * (s[0] if s.size else 1.0) * 10
        rank = int((s > tol).sum())
        if rank < len(rows):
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
            zero = [node_names[i] for i in range(n) if J[i] == 0.0]
            raise DrivelineError("a degree of freedom has no inertia in mode " + describe
                                 + f" (massless inertias: {', '.join(zero) or 'none'})")
        P = N @ np.linalg.solve(Mr, N.T)
    if len(rows):
        L = np.linalg.solve(G @ G.T, G @ (M @ P - np.eye(n)))
    else:
        L = np.zeros((0, n))
    P[np.abs(P) < 1e-15 * max(1.0, np.abs(P).max())] = 0.0
    return P, L


#: (network fingerprint, mode key) -> (P, L, constraint rows, generated source)
_BUILT: dict[tuple[str, tuple[int, ...]], tuple[Any, Any, list[tuple[str, str]], str]] = {}


class ModeMachine:
    """Mode bookkeeping and switching of :class:`~.driveline.Driveline` (a mixin)."""

    def _mode_key(self) -> tuple[int, ...]:
        return tuple(f.mode for f in self.frictions)

    def _current(self) -> Mode:
        """The mode object of the present modes (cached until a mode changes)."""
        m = self._cur
        if m is None:
            m = self._cur = self._mode()
        return m

    def _mode(self, key: tuple[int, ...] | None = None) -> Mode:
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
                rows.append(("brake" if f.grounded else "clutch", f.name, r))
        return rows

    def _build_mode(self, key: tuple[int, ...]) -> Mode:
        from .codegen import PLAIN, _COMPILED, bind, generate
        fp = self._fingerprint()
        hit = _BUILT.get((fp, key)) if fp is not None else None
        if hit is not None:
            P, L, named, src = hit
            code = _COMPILED.get(src)
            if code is not None:
                fns = bind(self, src, code)
                return Mode(P, L, named, fns["advance"], fns["sample"], src)
        rows = self._constraint_rows(key)
        P, L = mode_matrices(self._J, rows, [nd.name for nd in self.nodes], self.describe_modes(key))
        named = [(k, nm) for k, nm, _ in rows]
        src, fns = generate(self, key, P, L, named)
        if fp is not None and src in PLAIN:
            if len(_BUILT) > 512:
                _BUILT.clear()
            _BUILT[(fp, key)] = (P, L, named, src)
        return Mode(P, L, named, fns["advance"], fns["sample"], src)

    def _fingerprint(self) -> str | None:
        """Everything a mode's matrices and generated source depend on, as text (computed
        once); None when an element constant or an input is not a plain value.  Networks with
        equal fingerprints (the runs of a study point, repeated runs) share their modes'
        matrices and sources (:data:`_BUILT`)."""
        fp = self.__dict__.get("_fp", False)
        if fp is not False:
            return fp
        fp = None
        parts: list[Any] = [[nd.J for nd in self.nodes], [(k, nm, r.tolist()) for k, nm, r in self._gear_rows],
                            [(s.a, s.b, s.c, s.d, s.phi_rel0) for s in self.springs],
                            [(s.at, s.input_index) for s in self.sources],
                            [(ld.at, ld.tau_nominal, ld.w_nominal) for ld in self.loads]]
        plain = not any(callable(u) for u in self._inputs)
        for f in self.frictions:
            consts = f.consts
            if not all(type(v) in (int, float, str, bool) for v in consts.values()):
                plain = False
                break
            parts.append((type(f).__module__, type(f).__qualname__, f.name, f.a, f.b, f.rb, f.grounded,
                          f.input_index, f.fn_is_state, sorted(consts.items()),
                          [f.expression(x) for x in ("FN", "MU", "TORQUE", "CAPACITY", "DRAG")]))
        if plain:
            fp = repr(parts)
        self._fp = fp
        return fp

    def describe_modes(self, key: tuple[int, ...] | None = None) -> str:
        key = self._mode_key() if key is None else key
        return ", ".join(f"{f.name}={MODE_NAMES[m]}" for f, m in zip(self.frictions, key))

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
            fn = self._fn(f, t, self.w)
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
                    cap = self._capacity(self.frictions[k], t, self.w)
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
        cap = self._capacity(f, t, self.w)
        if abs(stuck[k]) <= cap * (1.0 + 1e-12):
            f.mode = old
            self._set_mode(k, STUCK, t)
            self._resolve_modes()         # other stuck elements may now break away
            return
        f.mode = old
        self.w = saved
        self._set_mode(k, -old, t)
        self._resolve_modes()
