"""Axial dynamics of a wet plate stack: piston, plates, contacts, oil films (PHYSICS 2.2, 2.10, 3.2).

Bodies, numbered along the stack toward the reaction plate: ``0`` the piston,
``1..N`` the plates, steel and friction alternating and starting and ending
with steel (``N = steel_plates + friction_plates``, ``steel_plates =
friction_plates + 1``).  Every body's coordinate ``x_i`` [m] is its
displacement from its rest position (positive toward the reaction plate).
Interfaces ``k = 0..N+1`` sit between neighbours (two fixed walls added at the
ends)::

    k = 0        housing stop | piston            gap x_0                   contact only
    k = 1        piston | steel plate 1           piston_clearance + x_1 - x_0
    k = 2..N     plate k-1 | plate k              nominal_gap + x_k - x_(k-1)  contact + film + torque
    k = N+1      last steel plate | reaction      end_clearance - x_N       contact only

so the ``z = 2*friction_plates`` friction interfaces are ``k = 2..N`` (12 for
the 7 + 6 pack) and the gap of friction interface ``k`` is the study's
``delta_i = x_(i+1) - x_i - H`` with the plate thickness folded into the rest
position (PHYSICS 2.10).  An interface force ``f_k > 0`` pushes its two bodies
apart.

Forces [N]:

* piston: ``p*A - B*(y0 + x_0) - c_piston*v_0`` (pressure from the valve,
  return spring with preload ``y0``, PHYSICS 2.2);
* plate i: ``-k_plate*x_i - c_i*v_i - F_spline,i`` -- each plate sits on an
  axial restoring stiffness ``k_plate`` (lining elasticity / separator springs
  that return it to its initial position; ``[ASSUMED]``) with the damping of
  the study's damping ratio ``c_i = 2*zeta*sqrt(k_plate*m_i)`` (PHYSICS 2.10);
  spline friction ``F_spline = mu_spline*|T_i|/r_spline*tanh(v_i/v_spline)``
  from the torque ``T_i`` the plate passes to its spline (taken from the
  previous step);
* contact, ADAMS IMPACT: penetration ``d = -g > 0``:
  ``f_c = max(0, K*d**e + c_max*step(d; 0, d_max)*d')`` with ADAMS's cubic
  ``step``.  The study's N-mm-s values convert to SI as ``K_SI = K_Nmm *
  1000**e`` (1.0e5 N/mm^2.2 -> 1.0e5*1000**2.2 = 3.981e11 N/m^2.2), ``c_SI =
  1000*c_Nmm`` (20 N*s/mm -> 2.0e4 N*s/m), ``d_max,SI = 1e-3*d_max,mm``
  (0.1 mm -> 1.0e-4 m);
* oil film on the friction interfaces: squeeze scaled by ``s(g)`` (0 in
  contact, cubic ramp to 1 at ``g = min_film``, the film needs an open gap),
  lift scaled by ``1 - step(-g; 0, d_max)`` (full while the gap is open,
  fading out over the first ``d_max`` of penetration as the asperities take
  the load, so a lightly touching pair is still pushed apart):
  squeeze ``f_sq = -squeeze_factor*(3*pi*eta/(2*h**3))*G*g'`` with
  ``G = ro**4 - ri**4 - (ro**2 - ri**2)**2/ln(ro/ri)`` and ``h = max(g,
  min_film)`` [STD]; while the gap opens (``g' > 0``) the suction it can pull
  is capped by cavitation at ``cavitation_pressure*A`` (smoothly, ``-F_cav*
  tanh(K*g'/F_cav)``); hydrodynamic lift ``f_lift = C_L*eta*dV*A/h``
  ``[ASSUMED form]`` with the sliding speed at the mean radius ``dV =
  r_m*|dw|``.  ``C_L`` is calibrated only so that higher viscosity separates
  faster (the study's finding): with the lift pushing, the squeeze film and
  the viscosity-independent plate damping share the resistance, so more
  viscosity gives more push per unit resistance.

Torque of friction interface k (PHYSICS 2.3, 2.10): ``T_k = mu*f_c,k*r_m*sign(dw)``
from its own contact force, plus the viscous drag of its film
``T_drag,k = s(g)*pi*eta*dw*(ro**4 - ri**4)/(2*h)`` (one surface).  The
stack accumulates ``contact_work`` and ``drag_work`` [J] so the drag heat enters
the energy balance.

Integration: BDF2 (backward Euler for the first step and after any step-size
change) with a Newton solve on the tridiagonal Jacobian; ``substeps`` per call
(default 2 per 1 ms device period).  A step whose Newton iteration does not
converge is halved (up to 6 times).  The Newton iterate whose update is below the
tolerance is taken as the solution, so its force evaluation also gives the step's
outputs (no extra evaluation); the tridiagonal system goes to LAPACK ``gtsv``, and the
force evaluation skips the contact terms while no interface penetrates and the
squeeze film while no friction gap is open.  BDF2 is A-stable and damps the
sub-millisecond contact modes (k_lin ~ 4e7 N/m on 0.3 kg, with c_max = 2e4 N*s/m)
instead of ringing with them; ``test_plate_stack`` shows the step-size
convergence of separation time and peak speed.

The same step runs compiled (numba) when available
(:mod:`clutch_twin.physics.plate_stack_kernel`: numpy's per-call overhead on these
15-element arrays, not the arithmetic, dominated); this module's numpy step is kept
(``kernel="numpy"``, ``CLUTCH_TWIN_JIT=0``), takes over from a compiled step whose
Newton iteration fails (it halves the step) and is tested equal to it.  The
parameters (:class:`StackParams`, the ADAMS unit conversion) live in
:mod:`clutch_twin.physics.stack_params`.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
from scipy.linalg.lapack import dgtsv as _gtsv

from clutch_twin.physics.params import ParamError, check_bounds
from clutch_twin.physics.plate_stack_kernel import PAR_NAMES, compiled_step
from clutch_twin.physics.stack_params import (ADAMS_DAMPING_SI, ADAMS_PENETRATION_SI,
                                              ADAMS_STIFFNESS_SI, StackParams, adams_to_si)

__all__ = ["StackParams", "PlateStack", "ADAMS_STIFFNESS_SI", "ADAMS_DAMPING_SI",
           "ADAMS_PENETRATION_SI", "adams_to_si", "StackConvergenceError"]


class StackConvergenceError(RuntimeError):
    """The implicit solve of the stack did not converge even with the smallest step."""


class PlateStack:
    """Piston and plates of one wet pack; ``step(dt, pressure, dw, mu)`` advances ``dt``.

    A stack at rest (every speed below ``QUIET_SPEED``, every net force below
    ``QUIET_FORCE``) whose inputs have not moved since its last integrated
    step by more than the equivalent of ``QUIET_FORCE`` (piston force, lift at
    ``min_film``, torque change of 1e-6 N*m) is not integrated: the step only
    advances the time and the work counters.

    State: ``x``, ``v`` [m, m/s] of bodies 0..N (see the module docstring).
    After each step: ``gap`` [m] and ``gap_rate`` [m/s] of the friction
    interfaces (``z`` values), ``contact_force`` and ``film_force`` [N] of
    them, ``interface_torque`` [N*m] (contact part, sign of dw),
    ``drag_torque_k`` [N*m] (drag per surface), ``torque`` [N*m] (pack total),
    ``net_force`` [N] per body, ``clamp_force`` [N] (mean friction-interface
    contact force), ``contact_work``, ``drag_work`` [J] (cumulative),
    ``time`` [s].
    """

    QUIET_SPEED = 1.0e-7      # m/s
    QUIET_FORCE = 1.0e-3      # N

    def __init__(self, params: StackParams, kernel: str = "auto") -> None:
        """``kernel``: ``"numba"`` (the compiled step of :mod:`plate_stack_kernel`),
        ``"numpy"`` (this module's), ``"auto"`` (numba when installed and not disabled
        by ``CLUTCH_TWIN_JIT=0``)."""
        check_bounds(params)
        if kernel not in ("auto", "numba", "numpy"):
            raise ValueError(f"kernel must be 'auto', 'numba' or 'numpy', got {kernel!r}")
        p = self.params = params
        nf = int(p.friction_plates)
        self.n_plates = 2 * nf + 1
        n = self.n_bodies = self.n_plates + 1
        self.z = 2 * nf
        steel = np.array([i % 2 == 0 for i in range(self.n_plates)])
        self.is_steel = steel
        m = np.empty(n)
        m[0] = p.piston_mass
        m[1:] = np.where(steel, p.steel_plate_mass, p.friction_plate_mass)
        self.mass = m
        self._c_body = np.empty(n)
        self._c_body[0] = p.piston_damping
        self._c_body[1:] = 2.0 * p.damping_ratio * np.sqrt(p.plate_stiffness * m[1:])
        self._k_body = np.zeros(n)
        self._k_body[1:] = p.plate_stiffness
        self._r_spline = np.where(steel, p.steel_spline_radius, p.friction_spline_radius)
        self._spline_k = p.spline_friction / self._r_spline
        # rest gaps of the N+2 interfaces
        g0 = np.full(n + 1, p.nominal_gap)
        g0[0] = 0.0
        g0[1] = p.piston_clearance
        g0[-1] = p.end_clearance
        self._g0 = g0
        self._film = np.zeros(n + 1, dtype=bool)
        self._film[2:n] = True
        self._area = p.face_area
        self._r_m = p.mean_radius
        self._sq = 1.5 * math.pi * p.squeeze_factor * p.squeeze_geometry
        self._f_cav = p.cavitation_pressure * self._area
        self._drag_geo = p.drag_geometry
        e = float(p.contact_exponent)
        self._c = SimpleNamespace(   # constants of the force evaluation
            k=float(p.contact_stiffness), e1=e - 1.0, ke=float(p.contact_stiffness) * e,
            cmax=float(p.contact_damping), inv_dmax=1.0 / p.contact_penetration,
            film=slice(2, n), min_film=float(p.min_film), inv_min_film=1.0 / p.min_film,
            f_cav=self._f_cav, inv_f_cav=1.0 / self._f_cav, lift=p.lift_coefficient * self._area,
            inv_vs=1.0 / p.spline_velocity, area_p=float(p.piston_area),
            spring=float(p.spring_stiffness), preload=float(p.spring_preload))
        self._zeros = np.zeros(n + 1)
        self._zeros_f = np.zeros(self.z)
        self._xe = np.zeros(n + 2)
        self._ve = np.zeros(n + 2)
        self._names: list[str] | None = None
        self._ev: tuple | None = None       # force evaluation at the accepted state
        self._joint_values: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._joint_lists: tuple[list[float], list[float], list[float]] | None = None
        self.x = np.zeros(n)
        self.v = np.zeros(n)
        # start at rest: the piston pressed onto its stop by the spring preload
        preload = p.spring_stiffness * p.spring_preload
        if preload > 0.0:
            self.x[0] = -(preload / p.contact_stiffness) ** (1.0 / p.contact_exponent)
        self._hist: tuple[np.ndarray, np.ndarray, float] | None = None
        self._spline_cap = np.zeros(n)
        self.time = 0.0
        self.contact_work = 0.0
        self.drag_work = 0.0
        self.pressure = 0.0
        self._eta = float(p.viscosity)
        self._dv = 0.0
        self.newton_failures = 0
        self.skipped_steps = 0
        self._quiet = False
        self._last_inputs = (0.0, 0.0, 0.0)
        self._update_outputs(0.0, 0.0)
        self._kernel = compiled_step() if kernel != "numpy" else None
        if kernel == "numba" and self._kernel is None:
            raise RuntimeError("plate stack: kernel 'numba' asked for, but numba is not "
                               "installed or CLUTCH_TWIN_JIT=0")
        if self._kernel is not None:
            c = self._c
            vals = dict(vars(c), sq=self._sq, r_m=self._r_m, drag_geo=self._drag_geo)
            self._par = np.array([float(vals[k]) for k in PAR_NAMES])
            self._spline_k1 = np.ascontiguousarray(self._spline_k, dtype=float)
            z = self.z
            self._kbuf = tuple(np.zeros(k) for k in (n, n, n, n, n, z, z, z, z, z, z))

    @property
    def kernel(self) -> str:
        """The step in use: ``"numba"`` or ``"numpy"``."""
        return "numba" if self._kernel is not None else "numpy"

    # ------------------------------------------------------------------ forces
    @property
    def viscosity(self) -> float:
        """Oil viscosity [Pa*s] (may be changed between steps, e.g. with temperature)."""
        return self._eta

    @viscosity.setter
    def viscosity(self, value: float) -> None:
        if not value >= 0.0:
            raise ParamError("viscosity", f"must be >= 0 Pa*s, got {value!r}")
        self._eta = float(value)

    def _gaps(self, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xe, ve = self._xe, self._ve
        xe[1:-1] = x
        ve[1:-1] = v
        return self._g0 + (xe[1:] - xe[:-1]), ve[1:] - ve[:-1]

    def _interface(self, g: np.ndarray, gd: np.ndarray):
        """Interface forces (all N+2) and their parts: ``(f, df/dg, df/dg', f_contact,
        f_film, s, h)``; ``f_film``, ``s`` (film ramp) and ``h`` (film thickness) on the
        friction interfaces only.  Written for few numpy calls (the stack is small)."""
        c = self._c
        # contact, ADAMS IMPACT (every interface); zero where not penetrating
        dpos = np.maximum(-g, 0.0)
        if dpos.any():
            dpe = dpos ** c.e1
            u = np.minimum(dpos * c.inv_dmax, 1.0)
            s_c = u * u * (3.0 - 2.0 * u)
            ds_c = (6.0 * c.inv_dmax) * (u * (1.0 - u))
            cd = c.cmax * s_c
            fc = c.k * dpe * dpos - cd * gd               # d' = -g'
            on = fc > 0.0
            f_contact = np.where(on, fc, 0.0)
            a = np.where(on, c.cmax * ds_c * gd - c.ke * dpe, 0.0)     # d/dg
            b = np.where(on, -cd, 0.0)                                  # d/dg'
            s_cf = s_c[c.film]
            ds_cf = ds_c[c.film]
        else:
            f_contact = a = b = self._zeros
            s_cf = ds_cf = 0.0
        # film on the friction interfaces
        fm = c.film
        gf, gdf = g[fm], gd[fm]
        h = np.maximum(gf, c.min_film)
        inv_h = 1.0 / h
        dh = gf > c.min_film
        fl = (c.lift * self._eta * self._dv) * inv_h         # lift, full while open,
        sl = 1.0 - s_cf                                      # fading over d_max of penetration
        dfl = np.where(dh, -fl * inv_h, 0.0)
        f_film = sl * fl
        da = ds_cf * fl + sl * dfl                           # d(sl)/dg = +ds_c
        f = f_contact.copy()
        a = a.copy()
        if (gf > 0.0).any():
            # squeeze (ramped in over 0..min_film), suction capped by cavitation
            uf = np.minimum(np.maximum(gf * c.inv_min_film, 0.0), 1.0)
            s = uf * uf * (3.0 - 2.0 * uf)
            ds = (6.0 * c.inv_min_film) * (uf * (1.0 - uf))
            kq = (self._sq * self._eta) * (inv_h * inv_h * inv_h)
            dkq = np.where(dh, -3.0 * kq * inv_h, 0.0)
            opening = gdf > 0.0
            th = np.tanh(np.where(opening, kq * gdf * c.inv_f_cav, 0.0))
            sech2 = 1.0 - th * th
            fsq = np.where(opening, -c.f_cav * th, -kq * gdf)
            f_film = f_film + s * fsq
            da = da + ds * fsq - s * sech2 * dkq * gdf
            b = b.copy()
            b[fm] -= s * kq * sech2
        else:
            s = self._zeros_f                                # no open gap: no squeeze film
        f[fm] += f_film
        a[fm] += da
        return f, a, b, f_contact, f_film, s, h

    def _body_forces(self, x: np.ndarray, v: np.ndarray):
        """Net force on each body and the diagonal/off-diagonal Jacobian terms."""
        g, gd = self._gaps(x, v)
        f, a, b, fc, ff, s, h = self._interface(g, gd)
        c = self._c
        th = np.tanh(v * c.inv_vs)
        force = f[:-1] - f[1:] - self._k_body * x - self._c_body * v - self._spline_cap * th
        force[0] += self.pressure * c.area_p - c.spring * (c.preload + x[0])
        # Jacobian of force wrt x (kx) and v (kv): tridiagonal, symmetric off-diagonals
        kx_d = a[:-1] + a[1:] - self._k_body
        kx_d[0] -= c.spring
        kv_d = b[:-1] + b[1:] - self._c_body - self._spline_cap * (1.0 - th * th) * c.inv_vs
        return force, kx_d, -a[1:-1], kv_d, -b[1:-1], (force, g, gd, fc, ff, s, h)

    # ------------------------------------------------------------------ integration
    def _solve(self, h: float, ax: np.ndarray, av: np.ndarray, beta: float,
               v_guess: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple] | None:
        """Solve ``x = ax + beta*h*v``, ``M*(v - av) = beta*h*F(x, v)`` by Newton.

        Converged at the iterate whose Newton update is below ``1e-7 + 1e-6*max|v|``
        [m/s] (a position error below ``beta*h*1e-7`` ~ 3e-11 m per step): that iterate
        (the point the forces were evaluated at, so the outputs come with it, no
        further evaluation) is the solution.  The tridiagonal system is solved by
        LAPACK ``gtsv``.  Returns ``(x, v, evaluation)`` or None."""
        m = self.mass
        bh = beta * h
        mbh = m / bh
        v = v_guess.copy()
        for _ in range(12):
            x = ax + bh * v
            force, kx_d, kx_o, kv_d, kv_o, ev = self._body_forces(x, v)
            off = -bh * kx_o - kv_o
            _, _, _, dv, info = _gtsv(off, mbh - bh * kx_d - kv_d, off.copy(),
                                      force - mbh * (v - av), overwrite_b=True)
            if info != 0:
                return None
            if np.abs(dv).max() <= 1e-7 + 1e-6 * np.abs(v).max():
                return x, v, ev
            v = v + dv
        return None

    def _advance(self, h: float, depth: int = 0) -> None:
        x0, v0 = self.x, self.v
        hist = self._hist
        if hist is not None and abs(hist[2] - h) <= 1e-12 * h:
            xm, vm, _ = hist
            ax = (4.0 * x0 - xm) / 3.0
            av = (4.0 * v0 - vm) / 3.0
            beta = 2.0 / 3.0
        else:
            ax, av, beta = x0, v0, 1.0
        out = self._solve(h, ax, av, beta, v0)
        if out is None:
            if depth >= 6:
                raise StackConvergenceError(f"plate stack: Newton did not converge at t = "
                                            f"{self.time:.6f} s with step {h:g} s")
            self.newton_failures += 1
            self._hist = None
            self._advance(h / 2.0, depth + 1)
            self._hist = None
            self._advance(h / 2.0, depth + 1)
            self._hist = None
            return
        self._hist = (x0, v0, h)
        self.x, self.v, self._ev = out
        self.time += h

    def step(self, dt: float, pressure: float, dw: float, mu: float) -> float:
        """Advance ``dt`` [s] with piston ``pressure`` [Pa], slip ``dw`` [rad/s] and ``mu`` [-].

        ``dw`` and ``mu`` are held over the step.  Returns the pack torque [N*m]
        (contact friction of every interface plus drag, sign of ``dw``).
        """
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if not math.isfinite(pressure) or not math.isfinite(dw) or not mu >= 0.0:
            raise ValueError(f"pressure, dw must be finite and mu >= 0, got "
                             f"{pressure!r}, {dw!r}, {mu!r}")
        pressure = max(0.0, float(pressure))
        if self._quiet and self._skip_ok(pressure, dw, mu):
            # at rest and the inputs (within QUIET_FORCE) as at the last integrated step
            self.time += dt
            self.contact_work += abs(self.contact_torque * dw) * dt
            self.drag_work += abs(self.drag_torque * dw) * dt
            self.skipped_steps += 1
            return self.torque
        self.pressure = pressure
        self._dv = self._r_m * abs(dw)
        self._last_inputs = (pressure, abs(dw), mu)
        n_sub = int(self.params.substeps)
        h = dt / n_sub
        t_start = self.time
        done = self._step_compiled(n_sub, h, dw, mu) if self._kernel is not None else 0
        if done == n_sub:
            self.time = t_start + dt
            self._quiet = self._kmax[0] < self.QUIET_SPEED and self._kmax[1] < self.QUIET_FORCE
            return self.torque
        for _ in range(done, n_sub):
            self._advance(h)
            self._update_outputs(dw, mu)
            self.contact_work += abs(self.contact_torque * dw) * h
            self.drag_work += abs(self.drag_torque * dw) * h
            cap = np.empty(self.n_bodies)
            cap[0] = 0.0
            np.multiply(np.abs(self._plate_torque), self._spline_k, out=cap[1:])
            self._spline_cap = cap
        self.time = t_start + dt
        self._quiet = (float(np.max(np.abs(self.v))) < self.QUIET_SPEED
                       and float(np.max(np.abs(self.net_force))) < self.QUIET_FORCE)
        return self.torque

    def _step_compiled(self, n_sub: int, h: float, dw: float, mu: float) -> int:
        """The first substeps by the compiled kernel; returns how many it did (the rest,
        from a step whose Newton iteration failed, go to :meth:`_advance`)."""
        x, v, xm, vm, net, gap, gap_rate, fc, ff, itq, dtk = self._kbuf
        x[:] = self.x
        v[:] = self.v
        hist = self._hist
        if hist is not None:
            xm[:] = hist[0]
            vm[:] = hist[1]
            hist_h = hist[2]
        else:
            hist_h = 0.0
        cap = self._spline_cap.copy()
        (done, hist_h, c_work, d_work, ct, dt_, drag_coef, h_min, clamp, max_v, max_net,
         _) = self._kernel(
            n_sub, h, hist_h, x, v, xm, vm, self._par, self.mass, self._k_body,
            self._c_body, self._spline_k1, self._g0, cap, self.pressure, self._eta,
            self._dv, float(dw), float(mu), self.contact_work, self.drag_work,
            net, gap, gap_rate, fc, ff, itq, dtk)
        if done == 0:
            return 0
        self.contact_work, self.drag_work = c_work, d_work
        self._drag_coef, self.clamp_force = drag_coef, clamp
        self._kmax = (max_v, max_net)
        self.time += done * h
        self.x, self.v = x.copy(), v.copy()
        self._hist = (xm.copy(), vm.copy(), hist_h)
        self._ev = None
        self._spline_cap = cap
        self.net_force = net.copy()
        self.gap, self.gap_rate = gap.copy(), gap_rate.copy()
        self.contact_force, self.film_force = fc.copy(), ff.copy()
        self.interface_torque, self.drag_torque_k = itq.copy(), dtk.copy()
        self._h_min_now = h_min
        self._joint_values = None
        self.contact_torque, self.drag_torque = ct, dt_
        self.torque = ct + dt_
        return done

    def _skip_ok(self, pressure: float, dw: float, mu: float) -> bool:
        p0, w0, mu0 = self._last_inputs
        f = self.QUIET_FORCE
        if abs(pressure - p0) * self.params.piston_area > f:
            return False
        lift = self.params.lift_coefficient * self._eta * self._r_m * self._area / self._h_min_now
        if abs(abs(dw) - w0) * lift > f:
            return False
        return abs(mu - mu0) * float(np.max(self.contact_force, initial=0.0)) * self._r_m <= 1e-6

    def _update_outputs(self, dw: float, mu: float) -> None:
        ev, self._ev = self._ev, None
        if ev is None:
            ev = self._body_forces(self.x, self.v)[5]
        self.net_force, g, gd, fc, ff, s, h = ev
        sl = slice(2, self.n_bodies)
        self.gap = g[sl].copy()
        self.gap_rate = gd[sl].copy()
        self.contact_force = fc[sl].copy()
        self.film_force = ff
        sign = 1.0 if dw > 0.0 else (-1.0 if dw < 0.0 else 0.0)
        self.interface_torque = mu * self.contact_force * self._r_m * sign
        coef_k = s * self._drag_geo * self._eta / h
        self._drag_coef = float(coef_k.sum())
        self._h_min_now = float(h.min())
        self._joint_values = None
        self.drag_torque_k = coef_k * dw
        self.contact_torque = float(self.interface_torque.sum())
        self.drag_torque = float(self.drag_torque_k.sum())
        self.torque = self.contact_torque + self.drag_torque
        self.clamp_force = float(self.contact_force.sum()) / self.z
        # torque through each plate's spline: both neighbouring interfaces
        t_if = self.interface_torque + self.drag_torque_k
        tp = np.zeros(self.n_plates)
        tp[:-1] += t_if
        tp[1:] += t_if
        self._plate_torque = tp

    # ------------------------------------------------------------------ helpers
    @property
    def drag_coefficient(self) -> float:
        """Drag torque per rad/s of slip of the whole pack now, ``sum s*G_d*eta/h`` [N*m*s/rad]."""
        return self._drag_coef

    def joint_names(self) -> list[str]:
        """Names of the ``truth/plates/<k>`` joints: bodies, gaps, contacts."""
        if self._names is not None:
            return list(self._names)
        names = ["piston"]
        si = fi = 0
        for steel in self.is_steel:
            if steel:
                si += 1
                names.append(f"steel_{si}")
            else:
                fi += 1
                names.append(f"friction_{fi}")
        names += [f"gap_{k + 1}" for k in range(self.z)]
        names += [f"contact_{k + 1}" for k in range(self.z)]
        self._names = names
        return list(names)

    def joint_values(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(position, velocity, effort)`` of :meth:`joint_names` for ``truth/plates/<k>``.

        Bodies: displacement from rest [m], velocity [m/s], net axial force [N];
        gaps: gap [m], gap rate [m/s], film force [N]; contacts: penetration
        [m], penetration rate [m/s], contact force [N].
        """
        pos, vel, eff = self._joint_arrays()
        return pos.copy(), vel.copy(), eff.copy()

    def _joint_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._joint_values is None:       # unchanged while the stack is not integrated
            pos = np.concatenate((self.x, self.gap, np.maximum(-self.gap, 0.0)))
            vel = np.concatenate((self.v, self.gap_rate, -self.gap_rate))
            eff = np.concatenate((self.net_force, self.film_force, self.contact_force))
            self._joint_values = (pos, vel, eff)
            self._joint_lists = None
        return self._joint_values

    def joint_lists(self) -> tuple[list[float], list[float], list[float]]:
        """:meth:`joint_values` as lists, built once per integrated step (a publisher's
        fast path: the same lists are returned until the stack moves; do not modify)."""
        arrays = self._joint_arrays()
        if self._joint_lists is None:
            self._joint_lists = tuple(a.tolist() for a in arrays)
        return self._joint_lists
