"""Compiled step of the plate stack (numba): BDF2 + Newton, forces and outputs in one call.

:class:`clutch_twin.physics.plate_stack.PlateStack` integrates with numpy on
15-element arrays, where the numpy call overhead (not the arithmetic) dominates.
This module writes the same step -- the force evaluation of the ADAMS-IMPACT
contacts and the oil films, the BDF2/backward-Euler Newton solve on the
tridiagonal Jacobian, and the step's outputs (interface torques, drag, spline
friction of the next step, work counters) -- as scalar loops compiled by numba
(``cache=True``).  The operations are those of the numpy path in the same order
(LAPACK ``dgtsv``'s partial-pivoting elimination written out, numpy's pairwise
summation for the sums), so both give equal results to rounding;
``test_plate_stack_kernel`` checks it.

The kernel does every substep of one ``PlateStack.step`` call whose Newton
iteration converges; at the first that does not it stops and returns that
substep's index, and the numpy path (which halves the step) takes over.

numba is optional: :func:`compiled_step` returns None when it is not installed
or when the environment variable ``CLUTCH_TWIN_JIT`` is ``0`` (:func:`clutch_twin.physics.jit.setting`).
"""
from __future__ import annotations

import numpy as np

from clutch_twin.physics.jit import setting as jit_setting

__all__ = ["compiled_step", "PAR_NAMES", "step_kernel"]

#: order of the constants in the ``par`` vector of :func:`step_kernel`
PAR_NAMES = ("k", "e1", "ke", "cmax", "inv_dmax", "min_film", "inv_min_film", "f_cav",
             "inv_f_cav", "lift", "inv_vs", "area_p", "spring", "preload", "sq", "r_m",
             "drag_geo")


def _npsum(a, n0, n1):
    """Sum of ``a[n0:n1]`` as numpy adds it (pairwise: 8 accumulators from 8 values on,
    sequential below; exact for lengths below 128)."""
    n = n1 - n0
    if n < 8:
        res = 0.0
        for i in range(n0, n1):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[n0], a[n0 + 1], a[n0 + 2], a[n0 + 3]
    r4, r5, r6, r7 = a[n0 + 4], a[n0 + 5], a[n0 + 6], a[n0 + 7]
    m = n - n % 8
    i = 8
    while i < m:
        r0 += a[n0 + i]
        r1 += a[n0 + i + 1]
        r2 += a[n0 + i + 2]
        r3 += a[n0 + i + 3]
        r4 += a[n0 + i + 4]
        r5 += a[n0 + i + 5]
        r6 += a[n0 + i + 6]
        r7 += a[n0 + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[n0 + i]
        i += 1
    return res


def _gtsv(dl, d, du, b):
    """LAPACK ``dgtsv`` (one right-hand side, partial pivoting), in place on ``b``;
    returns ``info`` (0, or the 1-based index of a zero pivot)."""
    n = d.shape[0]
    for i in range(n - 2):
        if abs(d[i]) >= abs(dl[i]):
            if d[i] != 0.0:
                fact = dl[i] / d[i]
                d[i + 1] = d[i + 1] - fact * du[i]
                b[i + 1] = b[i + 1] - fact * b[i]
            else:
                return i + 1
            dl[i] = 0.0
        else:
            fact = d[i] / dl[i]
            d[i] = dl[i]
            temp = d[i + 1]
            d[i + 1] = du[i] - fact * temp
            dl[i] = du[i + 1]
            du[i + 1] = -fact * dl[i]
            du[i] = temp
            temp = b[i]
            b[i] = b[i + 1]
            b[i + 1] = temp - fact * b[i + 1]
    if n > 1:
        i = n - 2
        if abs(d[i]) >= abs(dl[i]):
            if d[i] != 0.0:
                fact = dl[i] / d[i]
                d[i + 1] = d[i + 1] - fact * du[i]
                b[i + 1] = b[i + 1] - fact * b[i]
            else:
                return i + 1
        else:
            fact = d[i] / dl[i]
            d[i] = dl[i]
            temp = d[i + 1]
            d[i + 1] = du[i] - fact * temp
            du[i] = temp
            temp = b[i]
            b[i] = b[i + 1]
            b[i + 1] = temp - fact * b[i + 1]
    if d[n - 1] == 0.0:
        return n
    b[n - 1] = b[n - 1] / d[n - 1]
    if n > 1:
        b[n - 2] = (b[n - 2] - du[n - 2] * b[n - 1]) / d[n - 2]
    for i in range(n - 3, -1, -1):
        b[i] = (b[i] - du[i] * b[i + 1] - dl[i] * b[i + 2]) / d[i]
    return 0


def _evaluate(x, v, par, g0, k_body, c_body, cap, pressure, eta, dv,
              force, kx_d, kv_d, fi, a, b, g, gd, fc, ff, s, hf):
    """Forces and Jacobian at ``(x, v)`` (PlateStack._body_forces): fills ``force``,
    ``kx_d``, ``kv_d`` (diagonals), the interface forces ``fi`` and their
    derivatives ``a`` (d/dg), ``b`` (d/dg'; the off-diagonals are ``-a[1:-1]``,
    ``-b[1:-1]``), the gaps ``g``, ``gd`` and, on the friction interfaces
    (index ``k - 2``), ``fc``, ``ff``, ``s``, ``hf``."""
    n = x.shape[0]
    kc, e1, ke, cmax, inv_dmax = par[0], par[1], par[2], par[3], par[4]
    min_film, inv_min_film, f_cav, inv_f_cav = par[5], par[6], par[7], par[8]
    lift, inv_vs, area_p, spring, preload, sq = par[9], par[10], par[11], par[12], par[13], par[14]
    lift_c = (lift * eta) * dv
    sq_c = sq * eta
    for k in range(n + 1):
        xa = x[k] if k < n else 0.0
        xb = x[k - 1] if k > 0 else 0.0
        va = v[k] if k < n else 0.0
        vb = v[k - 1] if k > 0 else 0.0
        gk = g0[k] + (xa - xb)
        gdk = va - vb
        g[k] = gk
        gd[k] = gdk
        # contact, ADAMS IMPACT
        dpos = -gk if gk < 0.0 else 0.0
        f_k = 0.0
        a_k = 0.0
        b_k = 0.0
        s_c = 0.0
        ds_c = 0.0
        if dpos > 0.0:
            dpe = dpos ** e1
            u = dpos * inv_dmax
            if u > 1.0:
                u = 1.0
            s_c = u * u * (3.0 - 2.0 * u)
            ds_c = (6.0 * inv_dmax) * (u * (1.0 - u))
            cd = cmax * s_c
            fck = kc * dpe * dpos - cd * gdk
            if fck > 0.0:
                f_k = fck
                a_k = cmax * ds_c * gdk - ke * dpe
                b_k = -cd
        if 2 <= k < n:
            # oil film of friction interface j: lift (fading over d_max of penetration)
            # and squeeze (ramped in over 0..min_film, suction capped by cavitation)
            j = k - 2
            fc[j] = f_k
            h = gk if gk > min_film else min_film
            inv_h = 1.0 / h
            fl = lift_c * inv_h
            sl = 1.0 - s_c
            dfl = -fl * inv_h if gk > min_film else 0.0
            f_film = sl * fl
            da = ds_c * fl + sl * dfl
            sk = 0.0
            if gk > 0.0:
                uf = gk * inv_min_film
                if uf > 1.0:
                    uf = 1.0
                sk = uf * uf * (3.0 - 2.0 * uf)
                dsk = (6.0 * inv_min_film) * (uf * (1.0 - uf))
                kq = sq_c * (inv_h * inv_h * inv_h)
                dkq = -3.0 * kq * inv_h if gk > min_film else 0.0
                if gdk > 0.0:
                    th = np.tanh(kq * gdk * inv_f_cav)
                    fsq = -f_cav * th
                else:
                    th = 0.0
                    fsq = -kq * gdk
                sech2 = 1.0 - th * th
                f_film = f_film + sk * fsq
                da = da + dsk * fsq - sk * sech2 * dkq * gdk
                b_k -= sk * kq * sech2
            ff[j] = f_film
            s[j] = sk
            hf[j] = h
            f_k += f_film
            a_k += da
        fi[k] = f_k
        a[k] = a_k
        b[k] = b_k
    for i in range(n):
        th = np.tanh(v[i] * inv_vs)
        force[i] = fi[i] - fi[i + 1] - k_body[i] * x[i] - c_body[i] * v[i] - cap[i] * th
        kx_d[i] = a[i] + a[i + 1] - k_body[i]
        kv_d[i] = b[i] + b[i + 1] - c_body[i] - cap[i] * (1.0 - th * th) * inv_vs
    force[0] += pressure * area_p - spring * (preload + x[0])
    kx_d[0] -= spring


def step_kernel(n_sub, h, hist_h, x, v, xm, vm, par, mass, k_body, c_body, spline_k, g0, cap,
                pressure, eta, dv, dw, mu, contact_work, drag_work,
                net, gap, gap_rate, fc_out, ff_out, itq, dtk):
    """Advance ``n_sub`` steps of ``h`` [s] in place (see the module docstring).

    State (in/out): ``x``, ``v`` and the previous step ``xm``, ``vm`` of BDF2
    (used when ``hist_h`` equals ``h``), ``cap`` (spline friction of each body).
    Outputs of the last step: ``net`` (net force per body), ``gap``,
    ``gap_rate``, ``fc_out``, ``ff_out``, ``itq`` (contact torque) and ``dtk``
    (drag torque) per friction interface.  Returns ``(done, hist_h, contact_work,
    drag_work, contact_torque, drag_torque, drag_coef, h_min, clamp_force,
    max_v, max_net, max_fc)``; ``done < n_sub`` is the step whose Newton
    iteration failed (its state and the following ones are not advanced)."""
    n = x.shape[0]
    z = n - 2
    n_pl = n - 1
    r_m, drag_geo = par[15], par[16]
    sign = 1.0 if dw > 0.0 else (-1.0 if dw < 0.0 else 0.0)
    force = np.empty(n)
    kx_d = np.empty(n)
    kv_d = np.empty(n)
    fi = np.empty(n + 1)
    fce = np.empty(z)
    ffe = np.empty(z)
    a = np.empty(n + 1)
    b = np.empty(n + 1)
    g = np.empty(n + 1)
    gd = np.empty(n + 1)
    s = np.empty(z)
    hf = np.empty(z)
    ax = np.empty(n)
    av = np.empty(n)
    xn = np.empty(n)
    vn = np.empty(n)
    dl = np.empty(n - 1)
    du = np.empty(n - 1)
    dd = np.empty(n)
    rhs = np.empty(n)
    tmp = np.empty(z)
    tp = np.empty(n_pl)
    contact_torque = drag_torque = drag_coef = h_min = clamp = 0.0
    done = 0
    for step in range(n_sub):
        if hist_h > 0.0 and abs(hist_h - h) <= 1e-12 * h:
            for i in range(n):
                ax[i] = (4.0 * x[i] - xm[i]) / 3.0
                av[i] = (4.0 * v[i] - vm[i]) / 3.0
            beta = 2.0 / 3.0
        else:
            for i in range(n):
                ax[i] = x[i]
                av[i] = v[i]
            beta = 1.0
        bh = beta * h
        for i in range(n):
            vn[i] = v[i]
        ok = False
        for _ in range(12):
            for i in range(n):
                xn[i] = ax[i] + bh * vn[i]
            _evaluate(xn, vn, par, g0, k_body, c_body, cap, pressure, eta, dv,
                      force, kx_d, kv_d, fi, a, b, g, gd, fce, ffe, s, hf)
            for i in range(n):
                mbh = mass[i] / bh
                dd[i] = mbh - bh * kx_d[i] - kv_d[i]
                rhs[i] = force[i] - mbh * (vn[i] - av[i])
            for i in range(n - 1):
                off = -bh * (-a[i + 1]) - (-b[i + 1])
                dl[i] = off
                du[i] = off
            if _gtsv(dl, dd, du, rhs) != 0:
                break
            dmax = 0.0
            vmax = 0.0
            finite = True
            for i in range(n):
                if abs(rhs[i]) > dmax:
                    dmax = abs(rhs[i])
                if abs(vn[i]) > vmax:
                    vmax = abs(vn[i])
                if rhs[i] != rhs[i] or vn[i] != vn[i]:
                    finite = False      # NaN: not converged (as numpy's max and <= give)
            if finite and dmax <= 1e-7 + 1e-6 * vmax:
                ok = True
                break
            for i in range(n):
                vn[i] = vn[i] + rhs[i]
        if not ok:
            break
        # accept: history <- current, current <- solution
        for i in range(n):
            xm[i] = x[i]
            vm[i] = v[i]
            x[i] = xn[i]
            v[i] = vn[i]
            net[i] = force[i]
        hist_h = h
        # outputs (PlateStack._update_outputs)
        for j in range(z):
            fc_out[j] = fce[j]
            ff_out[j] = ffe[j]
            gap[j] = g[j + 2]
            gap_rate[j] = gd[j + 2]
            itq[j] = mu * fc_out[j] * r_m * sign
            tmp[j] = s[j] * drag_geo * eta / hf[j]
        drag_coef = _npsum(tmp, 0, z)
        h_min = hf[0]
        for j in range(z):
            if hf[j] < h_min:
                h_min = hf[j]
            dtk[j] = tmp[j] * dw
        contact_torque = _npsum(itq, 0, z)
        drag_torque = _npsum(dtk, 0, z)
        clamp = _npsum(fc_out, 0, z) / z
        contact_work += abs(contact_torque * dw) * h
        drag_work += abs(drag_torque * dw) * h
        for j in range(n_pl):
            tp[j] = 0.0
        for j in range(z):
            tp[j] += itq[j] + dtk[j]
        for j in range(z):
            tp[j + 1] += itq[j] + dtk[j]
        cap[0] = 0.0
        for j in range(n_pl):
            cap[j + 1] = abs(tp[j]) * spline_k[j]
        done = step + 1
    max_v = 0.0
    max_net = 0.0
    for i in range(n):
        if abs(v[i]) > max_v:
            max_v = abs(v[i])
        if abs(net[i]) > max_net:
            max_net = abs(net[i])
    max_fc = 0.0
    for j in range(z):
        if fc_out[j] > max_fc:
            max_fc = fc_out[j]
    return (done, hist_h, contact_work, drag_work, contact_torque, drag_torque, drag_coef,
            h_min, clamp, max_v, max_net, max_fc)


_COMPILED = None


def compiled_step():
    """The numba-compiled :func:`step_kernel` (compiled on first use, cached on disk),
    or None without numba or with ``CLUTCH_TWIN_JIT=0``."""
    global _COMPILED
    if jit_setting() == "off":
        return None
    if _COMPILED is None:
        try:
            import numba
        except ImportError:
            _COMPILED = False
            return None
        jit = numba.njit(cache=True, nogil=True)
        g = globals()
        g["_npsum"] = jit(_npsum)
        g["_gtsv"] = jit(_gtsv)
        g["_evaluate"] = jit(_evaluate)
        _COMPILED = jit(step_kernel)
        _warm_up(_COMPILED)
    return _COMPILED or None


def _warm_up(kernel) -> None:
    """Compile (or load from the cache) now, with zero steps on a dummy stack, so the
    first integrated step of a bench running in real time does not wait for it."""
    n, z = 4, 2
    f = np.zeros
    kernel(0, 1e-3, 0.0, f(n), f(n), f(n), f(n), f(len(PAR_NAMES)) + 1.0, np.ones(n), f(n),
           f(n), f(n - 1), f(n + 1), f(n), 0.0, 0.07, 0.0, 0.0, 0.25, 0.0, 0.0,
           f(n), f(z), f(z), f(z), f(z), f(z), f(z))
