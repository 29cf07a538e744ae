"""Solenoid valve, hydraulic line, piston and return spring of one clutch pack (PHYSICS 2.1, 2.2).

The supply is a charge pump (flow ``charge_flow``) whose pressure a relief valve
caps at ``line_pressure``.  The solenoid valve connects the piston chamber to the
supply or to tank.  Its *outlet pressure* ``p_v`` follows the set-point with a
first-order lag: ``valve_time_constant`` when rising (solenoid lag),
``drain_time_constant`` when falling (the gradual release the separation study
reports).  The set-point is ``line_pressure`` for an open on/off valve
(command >= 0.5) and ``command * line_pressure`` for a proportional valve.

Between valve and chamber the valve ports and the line have the conductance
``G = charge_flow / valve_pressure_drop``; the pump cannot deliver more than
``charge_flow``, so the flow into the chamber is ``Q = min(charge_flow,
G*(p_v - p))`` (negative: back to tank).  Leakage ``Q_leak = leak_coefficient*p``
flows out of the chamber, so the steady pressure is ``p_v*G/(G + k_leak)``,
slightly below the set-point, as on the HMCVT bench.

The chamber pressure obeys ``C(p)*dp/dt = Q - Q_leak`` with the chamber
capacitance ``C = V/beta`` (oil compressibility) plus ``A**2/B`` while the piston
strokes against the spring.  The piston is quasi-static (no mass, PHYSICS 2.2):

* ``p <= B*y0/A``: piston at rest on its stop, ``y = 0``;
* ``B*y0/A < p < B*(stroke + y0)/A``: fill, ``p = B*(y + y0)/A`` (pressure
  just enough to move the spring), no clamp force;
* ``p >= B*(stroke + y0)/A``: plates in contact, ``y = stroke``, clamp force
  ``Fn = p*A - B*(stroke + y0)``.

With ``p_v`` held over a step the right-hand side is piecewise linear in ``p``,
so each step is integrated *exactly* (exponential within each piece, events at
the piece boundaries): unconditionally stable and accurate at dt = 1e-3 s even
though the contact-phase time constant ``V/(beta*G)`` is a fraction of a
millisecond.  ``p_v`` itself is updated exactly, and the chamber is driven by
the constant equivalent of the lagging ``p_v`` over the step (exact within the
piece the step starts in).  The fill takes ``~ A*stroke/charge_flow`` (0.19 s
with the defaults).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from clutch_twin.physics.params import ParamError, check_bounds, param

__all__ = ["HydraulicParams", "ClutchHydraulics"]


@dataclass
class HydraulicParams:
    """Parameters of one pack's valve, line, piston and spring (config section ``solenoid_valve.<k>``)."""

    valve_type: str = param("on_off", "-", "on_off (command >= 0.5 opens) or proportional "
                            "(set-point = command * line_pressure)",
                            choices=("on_off", "proportional"))
    line_pressure: float = param(4.0e6, "Pa", "relief-valve setting of the supply",
                                 min=0.0, min_exclusive=True)
    max_pressure: float = param(6.0e6, "Pa", "pressure limit of the pack (HMCVT study: 6 MPa)",
                                min=0.0, min_exclusive=True)
    charge_flow: float = param(8.333e-5, "m^3/s", "charge-pump flow (HMCVT study: 5 L/min)",
                               min=0.0, min_exclusive=True)
    piston_area: float = param(4.0e-3, "m^2", "equivalent piston area A [ASSUMED; calibrate]",
                               min=0.0, min_exclusive=True)
    spring_stiffness: float = param(1.25e5, "N/m", "return-spring stiffness B [ASSUMED; calibrate]",
                                    min=0.0, min_exclusive=True)
    spring_preload: float = param(0.012, "m", "return-spring preload displacement y0 "
                                  "[ASSUMED; calibrate]", min=0.0)
    stroke: float = param(4.0e-3, "m", "piston travel from rest to the kiss point "
                          "[ASSUMED; calibrate]", min=0.0)
    chamber_volume: float = param(3.0e-5, "m^3", "oil volume between valve and piston at the "
                                  "kiss point, for compressibility [ASSUMED]",
                                  min=0.0, min_exclusive=True)
    bulk_modulus: float = param(1.2e9, "Pa", "effective oil bulk modulus beta_e (PHYSICS 3.5)",
                                min=0.0, min_exclusive=True)
    leak_coefficient: float = param(1.5e-12, "m^3/(s*Pa)", "chamber leakage Q_leak = k*p "
                                    "[ASSUMED; default: steady pressure ~0.9 % below set-point]",
                                    min=0.0)
    valve_pressure_drop: float = param(0.5e6, "Pa", "pressure drop over valve and line at "
                                       "charge_flow (sets the conductance G) [ASSUMED]",
                                       min=0.0, min_exclusive=True)
    drain_time_constant: float = param(0.05, "s", "time constant of the valve outlet pressure "
                                       "when it falls (gradual release) [ASSUMED; calibrate]",
                                       min=0.0)
    valve_time_constant: float = param(0.005, "s", "solenoid lag of the valve outlet pressure "
                                       "when it rises [ASSUMED]", min=0.0)
    force_output: str = param("clamp", "-", "what normal_force reports: clamp (plate clamp force "
                              "of the quasi-static piston) or piston (hydraulic piston force p*A, "
                              "for a pack that resolves its plate stack)",
                              choices=("clamp", "piston"))

    def check(self) -> None:
        """Cross-field rules: supply within the pack limit, a reachable kiss point."""
        if self.line_pressure > self.max_pressure:
            raise ParamError("line_pressure", f"{self.line_pressure:g} Pa exceeds the pack limit "
                             f"max_pressure {self.max_pressure:g} Pa")
        if self.chamber_volume < self.piston_area * self.stroke:
            raise ParamError("chamber_volume", f"{self.chamber_volume:g} m^3 is smaller than the "
                             f"swept volume piston_area*stroke "
                             f"{self.piston_area * self.stroke:g} m^3")
        kiss = self.spring_stiffness * (self.stroke + self.spring_preload) / self.piston_area
        if kiss >= self.line_pressure:
            raise ParamError("line_pressure", f"{self.line_pressure:g} Pa does not reach the "
                             f"kiss-point spring pressure {kiss:g} Pa, the pack can never engage")


class ClutchHydraulics:
    """Valve + line + piston + return spring of one pack; ``step`` at any dt.

    Attributes after each step: ``pressure`` [Pa], ``position`` [m],
    ``normal_force`` [N], ``in_contact``, ``flow`` [m^3/s] (valve flow into the
    chamber, negative when draining), ``leak_flow`` [m^3/s], ``valve_pressure``
    [Pa] (outlet pressure of the valve), ``command`` (last command, clipped to
    [0, 1]), ``estopped``; constants ``rest_pressure`` and ``kiss_pressure``
    [Pa] (spring pressure at rest and at the kiss point).  Commands are clipped
    to [0, 1]; NaN counts as 0 (drained).
    """

    def __init__(self, params: HydraulicParams) -> None:
        check_bounds(params)
        self.params = params
        p = params
        self._proportional = p.valve_type == "proportional"
        self._piston_output = p.force_output == "piston"
        self._line = float(p.line_pressure)
        self._qc = float(p.charge_flow)
        self._g = p.charge_flow / p.valve_pressure_drop
        self._k = float(p.leak_coefficient)
        self._dpv = float(p.valve_pressure_drop)
        self._area = float(p.piston_area)
        self._b = float(p.spring_stiffness)
        self._y0 = float(p.spring_preload)
        self._stroke = float(p.stroke)
        self._c_oil = p.chamber_volume / p.bulk_modulus
        self._c_fill = self._c_oil + p.piston_area ** 2 / p.spring_stiffness
        self.rest_pressure = p.spring_stiffness * p.spring_preload / p.piston_area
        self.kiss_pressure = p.spring_stiffness * (p.stroke + p.spring_preload) / p.piston_area
        self._tv = float(p.valve_time_constant)
        self._td = float(p.drain_time_constant)
        self._lam_oil = (self._g + self._k) / self._c_oil
        self._lam_fill = (self._g + self._k) / self._c_fill
        self._dt = -1.0
        self._ev = self._ed = 0.0
        self._wv_oil = self._wv_fill = self._wd_oil = self._wd_fill = 0.0
        self.pressure = 0.0
        self.valve_pressure = 0.0
        self.command = 0.0
        self.estopped = False
        self.flow = 0.0
        self.leak_flow = 0.0

    # ----------------------------------------------------------------- outputs
    @property
    def position(self) -> float:
        """Piston displacement from rest [m], 0 .. stroke."""
        y = self._area * self.pressure / self._b - self._y0
        if y <= 0.0:
            return 0.0
        return self._stroke if y >= self._stroke else y

    @property
    def in_contact(self) -> bool:
        """True once the piston has reached the kiss point and presses the plates."""
        return self.pressure > self.kiss_pressure

    @property
    def normal_force(self) -> float:
        """Clamp force on the plates ``p*A - B*(stroke + y0)`` [N]; 0 before the kiss point.

        With ``force_output: piston``: the hydraulic piston force ``p*A`` [N].
        """
        if self._piston_output:
            return self.pressure * self._area
        f = (self.pressure - self.kiss_pressure) * self._area
        return f if f > 0.0 else 0.0

    def setpoint(self, command: float) -> float:
        """Valve set-point [Pa] for ``command`` (0..1; NaN and values below 0 count as 0)."""
        c = min(1.0, max(0.0, command))
        if self._proportional:
            return c * self._line
        return self._line if c >= 0.5 else 0.0

    def steady_pressure(self, command: float) -> float:
        """Chamber pressure [Pa] the pack settles at for a held ``command``."""
        return self._advance(0.0, self.setpoint(command), 1.0e9)

    # ------------------------------------------------------------------ control
    def drain_now(self) -> None:
        """E-stop: valve to tank at once (outlet pressure 0), commands ignored until :meth:`reset`.

        The chamber then empties through the valve conductance: the clamp force
        collapses within about a millisecond, the spring returns the piston.
        """
        self.estopped = True
        self.valve_pressure = 0.0

    estop = drain_now

    def reset(self) -> None:
        """Clear the e-stop latch; the next command acts again."""
        self.estopped = False

    def settle(self, command: float) -> None:
        """Jump to the steady state of a held ``command`` (e.g. a pack engaged at t = 0)."""
        self.command = min(1.0, max(0.0, command))
        pv = 0.0 if self.estopped else self.setpoint(command)
        self.valve_pressure = pv
        self.pressure = self._advance(0.0, pv, 1.0e9)
        self._update_flows(pv)

    def impose_pressure(self, pressure: float) -> None:
        """Override the chamber pressure [Pa] (e.g. to replay a measured trace).

        Position, clamp force and contact follow from it as in a normal step;
        the valve state is kept, so the next ``step`` continues from here.
        Negative values count as 0.
        """
        if not math.isfinite(pressure):
            raise ValueError(f"imposed pressure must be finite, got {pressure!r}")
        self.pressure = pressure if pressure > 0.0 else 0.0
        self._update_flows(self.valve_pressure)

    # --------------------------------------------------------------------- step
    def step(self, dt: float, command: float) -> float:
        """Advance by ``dt`` [s] with valve ``command`` (0..1) held; returns ``normal_force`` [N]."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if dt != self._dt:
            self._set_dt(dt)
        c = min(1.0, max(0.0, command))
        self.command = c
        if self.estopped:
            target = 0.0
        elif self._proportional:
            target = c * self._line
        else:
            target = self._line if c >= 0.5 else 0.0
        pv = self.valve_pressure
        if pv == target:
            pv_mean = pv
        else:
            # the outlet pressure the chamber responds to over this step (exact for the
            # linear piece the step starts in): the chamber's own lag weights it
            fill = self.rest_pressure <= self.pressure < self.kiss_pressure
            if pv < target:
                w = self._wv_fill if fill else self._wv_oil
                self.valve_pressure = target + (pv - target) * self._ev
            else:
                w = self._wd_fill if fill else self._wd_oil
                self.valve_pressure = target + (pv - target) * self._ed
            pv_mean = target + (pv - target) * w
        self.pressure = self._advance(self.pressure, pv_mean, dt)
        self._update_flows(pv_mean)
        f = (self.pressure - self.kiss_pressure) * self._area
        return f if f > 0.0 else 0.0

    # ---------------------------------------------------------------- internals
    def _set_dt(self, dt: float) -> None:
        self._dt = dt
        self._ev = math.exp(-dt / self._tv) if self._tv > 0.0 else 0.0
        self._ed = math.exp(-dt / self._td) if self._td > 0.0 else 0.0
        self._wv_oil = _response_weight(dt, self._tv, self._lam_oil)
        self._wv_fill = _response_weight(dt, self._tv, self._lam_fill)
        self._wd_oil = _response_weight(dt, self._td, self._lam_oil)
        self._wd_fill = _response_weight(dt, self._td, self._lam_fill)

    def _update_flows(self, pv: float) -> None:
        # valve flow at the end of the step with the outlet pressure the step used
        p = self.pressure
        q = self._g * (pv - p)
        self.flow = q if q < self._qc else self._qc
        self.leak_flow = self._k * p

    def _advance(self, p: float, pv: float, h: float) -> float:
        """Exact solution of ``C(p) dp/dt = min(Qc, G(pv - p)) - k*p`` over ``h`` with ``pv`` held."""
        qc, g, k = self._qc, self._g, self._k
        p_rest, p_kiss = self.rest_pressure, self.kiss_pressure
        p_sw = pv - self._dpv          # below p_sw the pump flow limits the valve flow
        for _ in range(8):             # at most one crossing of each of the 3 boundaries
            if p < p_sw:
                a, b = qc, k
            else:
                a, b = g * pv, g + k
            f = a - b * p
            if f > 0.0:
                c = self._c_fill if p_rest <= p < p_kiss else self._c_oil
                nb = math.inf
                for x in (p_rest, p_kiss, p_sw):
                    if p < x < nb:
                        nb = x
            elif f < 0.0:
                if p == p_sw:          # leaving the unlimited piece downwards
                    a, b = qc, k
                c = self._c_fill if p_rest < p <= p_kiss else self._c_oil
                nb = -math.inf
                for x in (p_rest, p_kiss, p_sw):
                    if nb < x < p:
                        nb = x
            else:
                return p
            if b > 0.0:
                p_inf = a / b
                if (f > 0.0 and nb < p_inf) or (f < 0.0 and nb > p_inf):
                    tc = c / b * math.log((p - p_inf) / (nb - p_inf))
                else:
                    tc = math.inf
                if tc >= h:
                    return p_inf + (p - p_inf) * math.exp(-b * h / c)
            else:                      # no leakage, flow-limited: constant rate a/c
                tc = (nb - p) * c / a
                if tc >= h:
                    return p + a * h / c
            p = nb
            h -= tc
        return p


def _response_weight(h: float, tau: float, lam: float) -> float:
    """Weight ``w`` of the constant input equivalent to a lagging valve pressure.

    A first-order chamber ``dp/dt = lam*(pv(t) - p)`` driven over ``h`` by
    ``pv(t) = T + D*exp(-t/tau)`` ends exactly where it would with the constant
    input ``T + D*w``.  ``w -> exp(-h/tau)`` (the end value) for a fast chamber and
    ``-> tau/h*(1 - exp(-h/tau))`` (the mean) for a slow one; ``tau = 0``: 0.
    """
    if tau <= 0.0:
        return 0.0
    mu = 1.0 / tau
    el = math.exp(-lam * h)
    if abs(lam - mu) <= 1e-9 * lam:
        return lam * h * el / (1.0 - el)
    return lam * (math.exp(-mu * h) - el) / ((lam - mu) * (1.0 - el))
