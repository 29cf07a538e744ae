"""Code generation: one compiled Heun stepper per mode combination of the driveline.

For a mode ``key`` the accelerations are ``a = P tq`` and the constraint torques
``lam = L tq`` (:mod:`.modes`); this module writes them, and every element's
expressions (:mod:`.elements`, inlined with :func:`~.expr.inline`), into plain
float arithmetic.  ``advance(t0, h, nmax, check, detect) -> (steps_done, event)``:
event 0 none, 1 boundary event at a step start (state not advanced: an element's
normal force crossed zero, or a stuck element's torque exceeds its capacity), 2
zero crossing of a sliding element's slip inside the candidate step (candidate in
``_scratch``).  ``sample(t) -> (accelerations, element torques)``.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from . import jit
from .expr import BUILTINS, inline
from .modes import BACKWARD, FORWARD, FREE, STUCK

if TYPE_CHECKING:
    from .driveline import Driveline

#: compiled per-mode steppers by source text (identical networks share them)
_COMPILED: dict[str, Any] = {}

#: relative margin of the break-away check (a stuck torque at exactly its capacity holds)
CAPACITY_MARGIN = "(1.0 + 1e-9)"


def generate(dl: "Driveline", key: tuple[int, ...], P: np.ndarray, L: np.ndarray,
             rows: list[tuple[str, str]]) -> tuple[str, dict[str, Callable[..., Any]]]:
    """Source and compiled ``advance`` / ``sample`` of mode ``key``."""
    n = len(dl.nodes)
    ns: dict[str, Any] = {"math": math}
    ns.update(BUILTINS)
    lines: list[str] = []
    emit = lines.append
    frictions = dl.frictions
    nf = len(frictions)
    const = [not callable(u) for u in dl._inputs]
    const_fn = [(f.input_index is None or const[f.input_index]) and not f.fn_is_state
                for f in frictions]

    def u_of(f: Any, tvar: str) -> str:
        if f.input_index is None:
            return "0.0"
        idx = f.input_index
        if const[idx]:
            return f"U{idx}"
        ns[f"f{idx}"] = dl._inputs[idx]
        return f"f{idx}({tvar})"

    def fn_expr(k: int, f: Any, sfx: str, wv: str, tvar: str) -> str:
        wb = f"{wv}{f.b}" if f.rb == 1.0 else f"{f.rb!r} * {wv}{f.b}"
        wa = f"{wv}{f.a}" if f.a >= 0 else "0.0"
        sym = {"u": u_of(f, tvar), "wa": f"({wa})", "wb": f"({wb})", "wr": f"wr{k}{sfx}", "t": tvar}
        return inline(f.expression("FN"), sym, f.consts, f"e{k}_", ns)

    def mu_expr(k: int, f: Any, wr: str, fn: str) -> str:
        return inline(f.expression("MU"), {"wr": wr, "fn": fn}, f.consts, f"e{k}_", ns)

    def cap_expr(k: int, f: Any, fn: str) -> str:
        return (inline(f.expression("CAPACITY"), {"fn": fn, "mu0": mu_expr(k, f, "0.0", fn)},
                       f.consts, f"e{k}_", ns) + f" * {CAPACITY_MARGIN}")

    def prologue() -> None:
        """Read the state, and the inputs, which are constant during one call."""
        emit("    phi = self.phi; w = self.w; work = self.work; u = self._inputs; out = self._scratch")
        for i in range(n):
            emit(f"    p{i} = phi[{i}]; w{i} = w[{i}]")
        for idx, c in enumerate(const):
            if c:
                emit(f"    U{idx} = u[{idx}]")
        for k, (f, mode) in enumerate(zip(frictions, key)):
            if const_fn[k]:
                emit(f"    fn{k}c = {fn_expr(k, f, 'c', 'w', 't0')}")
                if mode == STUCK:
                    emit(f"    cap{k} = {cap_expr(k, f, f'fn{k}c')}")

    emit("def advance(t0, h, nmax, check, detect):")
    prologue()
    for k in range(nf):
        emit(f"    W{k} = work[{k}]")
    conds0 = [f"fn{k}c > 0.0" if mode == FREE else f"fn{k}c <= 0.0"
              for k, mode in enumerate(key) if const_fn[k]]
    if conds0:
        emit("    if check and (" + " or ".join(conds0) + "):")
        emit("        return 0, 1")

    def store(indent: str) -> None:
        for i in range(n):
            emit(f"{indent}phi[{i}] = p{i}; w[{i}] = w{i}")
        for k in range(nf):
            emit(f"{indent}work[{k}] = W{k}")

    def inp(idx: int, tvar: str) -> str:
        if callable(dl._inputs[idx]):
            ns[f"f{idx}"] = dl._inputs[idx]
            return f"f{idx}({tvar})"
        return f"U{idx}"

    def torques(sfx: str, pv: str, wv: str, tvar: str, stage1: bool) -> None:
        """Emit node torques tq{i}{sfx} and friction powers P{k}{sfx}."""
        acc: list[list[str]] = [[] for _ in range(n)]
        for s in dl.sources:
            emit(f"        T{s.input_index}{sfx} = {inp(s.input_index, tvar)}")
            acc[s.at].append(f"+ T{s.input_index}{sfx}")
        for j, ld in enumerate(dl.loads):
            c = ld.tau_nominal / ld.w_nominal ** 2
            emit(f"        Q{j}{sfx} = {c!r} * {wv}{ld.at} * {wv}{ld.at}")
            acc[ld.at].append(f"+ Q{j}{sfx}")
        for j, sp in enumerate(dl.springs):
            emit(f"        S{j}{sfx} = {sp.c!r} * ({pv}{sp.b} - {pv}{sp.a} - {sp.phi_rel0!r})"
                 f" + {sp.d!r} * ({wv}{sp.b} - {wv}{sp.a})")
            acc[sp.b].append(f"- S{j}{sfx}")
            acc[sp.a].append(f"+ S{j}{sfx}")
        for k, (f, mode) in enumerate(zip(frictions, key)):
            wb = f"{wv}{f.b}" if f.rb == 1.0 else f"{f.rb!r} * {wv}{f.b}"
            emit(f"        wr{k}{sfx} = {wb} - {wv}{f.a}" if f.a >= 0 else f"        wr{k}{sfx} = {wb}")
            sliding = mode in (FORWARD, BACKWARD)
            if not const_fn[k] and (stage1 or sliding):
                emit(f"        fn{k}{sfx} = {fn_expr(k, f, sfx, wv, tvar)}")
            if sliding:
                fnv = f"fn{k}c" if const_fn[k] else f"fn{k}{sfx}"
                body = inline(f.expression("TORQUE"), {"fn": fnv, "mu": mu_expr(k, f, f"wr{k}{sfx}", fnv)},
                              f.consts, f"e{k}_", ns)
                emit(f"        tau{k}{sfx} = {'' if mode == FORWARD else '-'}{body}")
                emit(f"        P{k}{sfx} = tau{k}{sfx} * wr{k}{sfx}")
                acc[f.b].append(f"- tau{k}{sfx}" if f.rb == 1.0 else f"- {f.rb!r} * tau{k}{sfx}")
                if f.a >= 0:
                    acc[f.a].append(f"+ tau{k}{sfx}")
            else:
                emit(f"        P{k}{sfx} = 0.0")
            drag = f.expression("DRAG")
            if drag and mode != STUCK:
                emit(f"        dr{k}{sfx} = {inline(drag, {'wr': f'wr{k}{sfx}'}, f.consts, f'e{k}_', ns)}")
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
    emit("        if check:")
    conds = []
    row_of = {name: r for r, (_, name) in enumerate(rows)}
    for k, (f, mode) in enumerate(zip(frictions, key)):
        if not const_fn[k]:
            conds.append(f"fn{k}a > 0.0" if mode == FREE else f"fn{k}a <= 0.0")
        if mode == STUCK:
            r = row_of[f.name]
            terms = [f"{float(L[r, j])!r} * tq{j}a" for j in range(n) if L[r, j] != 0.0]
            emit(f"            lam{k} = " + (" + ".join(terms) if terms else "0.0"))
            cap = f"cap{k}" if const_fn[k] else cap_expr(k, f, f"fn{k}a")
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
    sliding = [(k, f, mode) for k, (f, mode) in enumerate(zip(frictions, key))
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
    emit("    t0 = t")
    prologue()
    emit("    if True:")
    torques("a", "p", "w", "t", True)
    accel("a", "a")
    taus = []
    for k, (f, mode) in enumerate(zip(frictions, key)):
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
    plain = len(ns) == len(BUILTINS) + 1           # no element object or callable referenced
    ns["self"] = dl
    code = _COMPILED.get(src)
    if code is None:
        if len(_COMPILED) > 512:
            _COMPILED.clear()
        code = _COMPILED[src] = compile(src, f"<driveline mode {dl.describe_modes(key)}>", "exec")
    if plain:
        PLAIN.add(src)
    return src, bind(dl, src, code, ns)


#: generated sources that reference nothing but ``math``, the builtins and ``self``
PLAIN: set[str] = set()


def bind(dl: "Driveline", src: str, code: Any, ns: dict[str, Any] | None = None) -> dict[str, Callable[..., Any]]:
    """``advance`` / ``sample`` of compiled mode source ``src`` bound to driveline ``dl``
    (``ns``: the namespace :func:`generate` built; None: a :data:`PLAIN` source's)."""
    if ns is None:
        ns = {"math": math, **BUILTINS, "self": dl}
    exec(code, ns)  # noqa: S102 - generated from the checked netlist
    advance = ns["advance"]
    if jit.enabled() and not dl.__dict__.get("bench_loop") and not any(callable(u) for u in dl._inputs):
        advance = jit.compiled_advance(dl, src) or advance
    return {"advance": advance, "sample": ns["sample"]}
