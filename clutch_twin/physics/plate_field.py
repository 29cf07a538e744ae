"""2-D axisymmetric (r, z) temperature field of one steel plate (PHYSICS 2.7, 2.8, 3.2).

The steel annulus ``steel_r_inner <= r <= steel_r_outer``, ``0 <= z <= H`` is cut
into ``nr x nz`` finite volumes.  Both faces (``z = 0``: face a, ``z = H``:
face b) meet a friction plate over the friction annulus ``r_inner..r_outer``;
outside it (the diameter mismatch) and on the rims they are open to the oil.
On each contact face the local friction flux ``q(r) = mu*p*w*r`` (uniform
contact pressure ``p``, slip ``w``; PHYSICS 2.7 [STD]) is split by effusivity,
``gamma = e_G/(e_G + e_m)``, ``e = sqrt(k*rho*c)``: ``gamma*q`` enters the steel
cell, ``(1 - gamma)*q`` a friction-plate surface node (half the friction
plate's thickness, the other half belongs to its other neighbour: adiabatic
mid-plane).  Cell fluxes are the exact integrals of ``q`` over the overlap of the
cell with the friction annulus, ``2*pi/3*(r2**3 - r1**3)*mu*p*w``, so the field
receives exactly the interface's friction power ``P = mu*p*w*2*pi/3*(ro**3 - ri**3)``.
While a face is in contact the steel face and its friction node are joined by
the contact conductance ``h_c``; while it is open both convect to the oil with
``h_oil``.  Rims: ``h_oil`` in series with the half-cell conduction.

Integration: backward Euler (L-stable, any dt); the LU factors are cached per
(dt, contact state).  Energy bookkeeping comes from the same discrete update,
so ``heat_in == heat_stored + heat_to_oil`` to rounding; the tests check the
input against the independently integrated interface friction power and the
grid convergence of the field.

The IR sensor (PHYSICS 1.1, 1.4) reads the tab at the outer radius: the
z-mean of the outer rim cells, through a first-order lag ``tau = 0.1 s`` (the
300 ms response read as a 95 % rise), clipped to -60..380 degC.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.linalg import splu

from clutch_twin.physics.params import ParamError, check_bounds, param

__all__ = ["FieldParams", "PlateField"]


@dataclass
class FieldParams:
    """Temperature-field parameters (config section ``clutch_plant.<k>.field``)."""

    steel_r_inner: float = param(0.0492, "m", "steel plate inner radius (ID 98.4 mm)", min=0.0,
                                 min_exclusive=True)
    steel_r_outer: float = param(0.0664, "m", "steel plate outer radius (OD 132.8 mm)", min=0.0,
                                 min_exclusive=True)
    steel_thickness: float = param(1.6e-3, "m", "steel plate thickness H", min=0.0,
                                   min_exclusive=True)
    r_inner: float = param(0.0505, "m", "inner radius of the friction annulus", min=0.0,
                           min_exclusive=True)
    r_outer: float = param(0.06545, "m", "outer radius of the friction annulus", min=0.0,
                           min_exclusive=True)
    friction_thickness: float = param(2.0e-3, "m", "friction plate thickness [ASSUMED]", min=0.0,
                                      min_exclusive=True)
    steel_conductivity: float = param(50.0, "W/(m*K)", "steel thermal conductivity", min=0.0,
                                      min_exclusive=True)
    steel_density: float = param(7850.0, "kg/m^3", "steel density", min=0.0, min_exclusive=True)
    steel_specific_heat: float = param(450.0, "J/(kg*K)", "steel specific heat", min=0.0,
                                       min_exclusive=True)
    friction_conductivity: float = param(0.9, "W/(m*K)", "friction-material conductivity", min=0.0,
                                         min_exclusive=True)
    friction_density: float = param(2500.0, "kg/m^3", "friction-material density", min=0.0,
                                    min_exclusive=True)
    friction_specific_heat: float = param(1500.0, "J/(kg*K)", "friction-material specific heat "
                                          "[ASSUMED]", min=0.0, min_exclusive=True)
    contact_conductance: float = param(5.0e7, "W/(m^2*K)", "contact thermal conductance h_c",
                                       min=0.0)
    oil_heat_transfer: float = param(1000.0, "W/(m^2*K)", "convection to the oil on open faces "
                                     "and rims [ASSUMED; 500-2000]", min=0.0)
    oil_temperature: float = param(20.0, "degC", "oil temperature T_e", min=-273.15)
    initial_temperature: float = param(20.0, "degC", "plate temperature at t = 0", min=-273.15)
    radial_cells: int = param(24, "-", "number of radial cells nr", min=2)
    axial_cells: int = param(6, "-", "number of axial cells nz", min=1)
    ir_time_constant: float = param(0.1, "s", "IR sensor lag (300 ms as 95 % rise)", min=0.0)

    def check(self) -> None:
        """Cross-field rules: ordered radii, friction annulus inside the steel plate."""
        if not self.steel_r_outer > self.steel_r_inner:
            raise ParamError("steel_r_inner", f"must be smaller than steel_r_outer "
                             f"({self.steel_r_outer:g} m), got {self.steel_r_inner:g} m")
        if not self.r_outer > self.r_inner:
            raise ParamError("r_inner", f"must be smaller than r_outer ({self.r_outer:g} m), "
                             f"got {self.r_inner:g} m")
        if self.r_inner < self.steel_r_inner or self.r_outer > self.steel_r_outer:
            raise ParamError("r_outer", "the friction annulus must lie on the steel plate "
                             f"({self.steel_r_inner:g}..{self.steel_r_outer:g} m)")
        for key in ("radial_cells", "axial_cells"):
            value = getattr(self, key)
            if isinstance(value, bool) or value != int(value):
                raise ParamError(key, f"must be a whole number, got {value!r}")


class PlateField:
    """Temperature field ``T[nr, nz]`` [degC] of one steel plate; ``step`` advances it.

    Attributes: ``temperature`` (nr, nz) [degC] (``r_centers``, ``z_centers``
    [m]), ``friction_temperature`` (2, nr) [degC] (friction surface nodes of
    face a/b; NaN where no friction annulus), ``gamma``, ``heat_in``,
    ``heat_to_oil`` [J] (cumulative), ``heat_stored`` [J], ``tab_temperature``
    (true, degC), ``ir_reading`` (degC, lagged and clipped), ``time`` [s].
    """

    IR_RANGE = (-60.0, 380.0)

    def __init__(self, params: FieldParams) -> None:
        check_bounds(params)
        p = self.params = params
        nr, nz = int(p.radial_cells), int(p.axial_cells)
        self.nr, self.nz = nr, nz
        edges = np.linspace(p.steel_r_inner, p.steel_r_outer, nr + 1)
        self.r_edges = edges
        self.r_centers = 0.5 * (edges[1:] + edges[:-1])
        dz = p.steel_thickness / nz
        self.z_centers = (np.arange(nz) + 0.5) * dz
        dr = edges[1] - edges[0]
        ann = math.pi * (edges[1:] ** 2 - edges[:-1] ** 2)          # face area of a ring
        k = p.steel_conductivity
        self.gamma = _effusivity_split(p)
        # overlap of each ring with the friction annulus, and the exact integral of r over it
        lo = np.clip(edges[:-1], p.r_inner, p.r_outer)
        hi = np.clip(edges[1:], p.r_inner, p.r_outer)
        self._a_contact = math.pi * (hi ** 2 - lo ** 2)
        self._r_int = 2.0 * math.pi / 3.0 * (hi ** 3 - lo ** 3)    # integral of r dA
        self._a_open = ann - self._a_contact
        fr = np.nonzero(self._a_contact > 0.0)[0]
        self._fr = fr
        nf = len(fr)
        self._n_steel = nr * nz
        n = self._n_steel + 2 * nf
        cap = np.empty(n)
        cap[:self._n_steel] = (p.steel_density * p.steel_specific_heat * dz
                               * np.repeat(ann, nz))
        cap_f = (p.friction_density * p.friction_specific_heat * 0.5 * p.friction_thickness
                 * self._a_contact[fr])
        cap[self._n_steel:] = np.concatenate((cap_f, cap_f))
        self._cap = cap
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []

        def link(i: int, j: int, g: float) -> None:
            rows.extend((i, j, i, j))
            cols.extend((i, j, j, i))
            vals.extend((g, g, -g, -g))

        idx = lambda i, j: i * nz + j  # noqa: E731
        for i in range(nr):
            for j in range(nz):
                if i + 1 < nr:
                    link(idx(i, j), idx(i + 1, j), k * 2.0 * math.pi * edges[i + 1] * dz / dr)
                if j + 1 < nz:
                    link(idx(i, j), idx(i, j + 1), k * ann[i] / dz)
        self._g_cond = coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsc()
        # conductances to the oil (diagonal) for the permanent boundaries: rims, open face parts
        h = p.oil_heat_transfer
        g_oil_fixed = np.zeros(n)

        def series(h_a: float, area: float, half: float) -> float:
            if h_a <= 0.0 or area <= 0.0:
                return 0.0
            return 1.0 / (1.0 / (h_a * area) + half / (k * area))

        for j in range(nz):
            g_oil_fixed[idx(0, j)] += series(h, 2.0 * math.pi * edges[0] * dz, dr / 2.0)
            g_oil_fixed[idx(nr - 1, j)] += series(h, 2.0 * math.pi * edges[-1] * dz, dr / 2.0)
        for i in range(nr):
            g_oil_fixed[idx(i, 0)] += series(h, self._a_open[i], dz / 2.0)
            g_oil_fixed[idx(i, nz - 1)] += series(h, self._a_open[i], dz / 2.0)
        self._g_oil_fixed = g_oil_fixed
        # face links steel face cell <-> friction node, contact or open
        self._face_cells = (np.array([idx(i, 0) for i in fr], dtype=int),
                            np.array([idx(i, nz - 1) for i in fr], dtype=int))
        self._fnodes = (self._n_steel + np.arange(nf), self._n_steel + nf + np.arange(nf))
        a_c = self._a_contact[fr]
        hc = p.contact_conductance
        self._g_contact = np.array([series(hc, a, dz / 2.0) for a in a_c])
        self._g_open_steel = np.array([series(h, a, dz / 2.0) for a in a_c])
        self._g_open_fric = np.array([series(h, a, 0.0) for a in a_c])
        self._lu: dict[tuple[float, bool, bool], tuple[object, np.ndarray]] = {}
        self._t0 = float(p.initial_temperature)
        self.oil_temperature = float(p.oil_temperature)
        self._T = np.full(n, self._t0)
        self._tab = self._t0
        self.heat_in = 0.0
        self.heat_to_oil = 0.0
        self.time = 0.0
        self._ir_state = self._t0
        self.ir_reading = self._t0

    # ------------------------------------------------------------------ state
    @property
    def temperature(self) -> np.ndarray:
        """Steel temperature field (nr, nz) [degC] (a copy)."""
        return self._T[:self._n_steel].reshape(self.nr, self.nz).copy()

    @property
    def friction_temperature(self) -> np.ndarray:
        """Friction-plate surface nodes (2, nr) [degC]; NaN off the friction annulus."""
        out = np.full((2, self.nr), np.nan)
        for f in range(2):
            out[f, self._fr] = self._T[self._fnodes[f]]
        return out

    @property
    def heat_stored(self) -> float:
        """Heat stored in steel and friction nodes relative to t = 0 [J]."""
        return float(np.dot(self._cap, self._T - self._t0))

    @property
    def tab_temperature(self) -> float:
        """True temperature of the tab at the outer radius (z-mean of the rim cells) [degC]."""
        return self._tab

    def face_power(self, pressure: float, mu: float, w: float) -> float:
        """Friction power of one face [W] for contact ``pressure`` [Pa], ``mu``, slip ``w`` [rad/s]."""
        return float(mu * pressure * abs(w) * self._r_int.sum())

    # ------------------------------------------------------------------ step
    def _factor(self, dt: float, ca: bool, cb: bool) -> tuple[object, np.ndarray]:
        key = (dt, ca, cb)
        hit = self._lu.get(key)
        if hit is not None:
            return hit
        n = len(self._cap)
        g_oil = self._g_oil_fixed.copy()
        rows: list[np.ndarray] = []
        cols: list[np.ndarray] = []
        vals: list[np.ndarray] = []
        for f, closed in enumerate((ca, cb)):
            cells, nodes = self._face_cells[f], self._fnodes[f]
            if closed:
                g = self._g_contact
                rows += [cells, nodes, cells, nodes]
                cols += [cells, nodes, nodes, cells]
                vals += [g, g, -g, -g]
            else:
                g_oil[cells] += self._g_open_steel
                g_oil[nodes] += self._g_open_fric
        if rows:
            g_face = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                shape=(n, n)).tocsc()
        else:
            g_face = coo_matrix((n, n)).tocsc()
        diag = coo_matrix((self._cap / dt + g_oil, (np.arange(n), np.arange(n))), shape=(n, n))
        mat = (self._g_cond + g_face + diag).tocsc()
        hit = (splu(mat), g_oil)
        if len(self._lu) > 16:
            self._lu.clear()
        self._lu[key] = hit
        return hit

    def step(self, dt: float, w: float, mu: float, pressure_a: float, pressure_b: float,
             contact_a: bool | None = None, contact_b: bool | None = None) -> None:
        """Advance ``dt`` [s]: slip ``w`` [rad/s], ``mu``, face contact pressures [Pa].

        A face is in contact (conductance ``h_c``) when its pressure is > 0,
        unless ``contact_a``/``contact_b`` say otherwise.
        """
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        ca = pressure_a > 0.0 if contact_a is None else bool(contact_a)
        cb = pressure_b > 0.0 if contact_b is None else bool(contact_b)
        lu, g_oil = self._factor(float(dt), ca, cb)
        q = np.zeros(len(self._cap))
        fr = self._fr
        for f, pr in enumerate((pressure_a, pressure_b)):
            if pr <= 0.0:
                continue
            face_w = mu * max(pr, 0.0) * abs(w) * self._r_int[fr]      # W per ring
            np.add.at(q, self._face_cells[f], self.gamma * face_w)
            q[self._fnodes[f]] += (1.0 - self.gamma) * face_w
        t_oil = self.oil_temperature
        rhs = self._cap / dt * self._T + q + g_oil * t_oil
        self._T = lu.solve(rhs)
        i = self.nr - 1
        self._tab = float(self._T[i * self.nz:(i + 1) * self.nz].mean())
        self.heat_in += float(q.sum()) * dt
        self.heat_to_oil += float(np.dot(g_oil, self._T - t_oil)) * dt
        self.time += dt
        tau = self.params.ir_time_constant
        target = self.tab_temperature
        if tau > 0.0:
            self._ir_state = target + (self._ir_state - target) * math.exp(-dt / tau)
        else:
            self._ir_state = target
        lo, hi = self.IR_RANGE
        self.ir_reading = min(max(self._ir_state, lo), hi)


def _effusivity_split(p: FieldParams) -> float:
    e_g = math.sqrt(p.steel_conductivity * p.steel_density * p.steel_specific_heat)
    e_m = math.sqrt(p.friction_conductivity * p.friction_density * p.friction_specific_heat)
    return e_g / (e_g + e_m)
