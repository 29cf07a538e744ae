"""Wet pack with a resolved plate stack (separation bench): ``type: stacked_wet_pack``.

The pack's torque follows its plate stack (:mod:`clutch_twin.physics.plate_stack`):
every friction interface transmits ``mu*F_c,i*r_m`` from its own contact force,
so the element's normal force is the stack's mean interface contact force
``fn = sum(F_c,i)/z`` and ``TORQUE = cgeo*fn*mu + T_drag`` (``cgeo = z*r_m``)
is their sum plus the film drag of the open interfaces ``T_drag =
sum(pi*eta*(ro^4 - ri^4)/(2*h_i))*|wr|`` (it replaces the wet pack's constant
``drag_coefficient``, which must be 0 here).  The drag is part of the sliding
torque, so it is in the truth joint's effort and in the pack's friction work
(its heat is counted); an open pack keeps ``fn = FN_OPEN`` (1e-9 N), so it
slides instead of going free.  The input ``u`` is the *hydraulic piston force* ``p*A`` -- the
valve must be configured with ``force_output: piston`` -- because the stack
resolves the piston, the return spring and the plates itself.

Per device period the driveline sees the stack's contact forces as constants
(``FN`` is hoisted once per period); after the period the stack advances with
the period's piston force, the last slip and ``mu(slip)``, and the temperature
field of the steel plate next to the most loaded interface
(:mod:`clutch_twin.physics.plate_field`) advances every ``FIELD_PERIODS``
periods with the mean local friction power of that plate's two faces.  ``temperature`` is the true tab temperature at the outer radius
(what the IR sensor reads through its lag).

Params-file sections: the pack's keys (``PackParams``), ``stack.*``
(``StackParams``; its radii follow the pack's ``r_outer``/``r_inner``) and
``field.*`` (``FieldParams``).
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..friction import FrictionLaw, TemperatureFriction
from ..plate_field import FieldParams, PlateField
from ..plate_stack import PlateStack, StackParams
from ..separation_run import field_plate_faces
from .base import ElementError, FrictionElement
from .registry import register
from .wet_pack import PackParams


@register
class StackedWetPack(FrictionElement):
    """Wet pack whose torque follows its plate stack; see the module docstring."""

    type_name = "stacked_wet_pack"
    Params = PackParams
    input = "clamp_force"
    Sections = {"stack": StackParams, "field": FieldParams}
    FN = "stack_fn(u, wr)"
    TORQUE = "cgeo * fn * mu + stack_drag()"
    CAPACITY = "peak * cgeo * fn * mu0"
    DRAG = None
    FN_OPEN = 1.0e-9            # N: normal force of the open pack (keeps it sliding, never free)
    FIELD_PERIODS = 5           # temperature field step = 5 device periods (5 ms)

    def __init__(self, name: str, params: PackParams, a: str | None, b: str,
                 stack: StackParams | None = None, field: FieldParams | None = None) -> None:
        self.pack = params
        stack = stack or StackParams()
        self.check_sections(params, {"stack": stack})
        stack = dataclasses.replace(stack, r_outer=params.r_outer, r_inner=params.r_inner)
        self.stack = PlateStack(stack)
        field = field or FieldParams()
        self.field = PlateField(dataclasses.replace(field, r_outer=params.r_outer,
                                                    r_inner=params.r_inner))
        self._u = 0.0
        self._wr = 0.0
        self._fn = self.FN_OPEN
        self._drag = self.stack.drag_coefficient
        self._faces: tuple[int, int] | None = None
        self._qa = self._qb = 0.0
        self._n_acc = 0
        law = params.make_law()
        if type(law) is TemperatureFriction:
            # mu_T(T) is constant over a period (the field steps after it): the driveline
            # evaluates the Stribeck shape only, with mu_T of the last field temperature
            # (the same operations as TemperatureFriction.mu, so the same values)
            shape = "(abs(wr) / mu_ws)" if law.sigma == 1.0 else "(abs(wr) / mu_ws) ** mu_sigma"
            self.MU = f"mut() * (mu_ratio + (1.0 - mu_ratio) * exp(-({shape})))"
        self._mut = law.mu_t(law.temperature)
        super().__init__(name, params, a, b, params.ratio)

    @staticmethod
    def check_sections(params: PackParams, sections: dict[str, Any]) -> None:
        """Cross-section rules (ElementError naming the key relative to the element)."""
        stack = sections.get("stack") or StackParams()
        if params.drag_coefficient != 0.0:
            raise ElementError("drag_coefficient", "must be 0 for a stacked_wet_pack (the "
                               "stack's film drag replaces it)")
        if params.friction_surfaces != 2 * stack.friction_plates:
            raise ElementError("stack.friction_plates", f"{stack.friction_plates} friction "
                               f"plates give {2 * stack.friction_plates} friction surfaces, "
                               f"but friction_surfaces is {params.friction_surfaces}")

    def law(self) -> FrictionLaw:
        return self.pack.make_law()

    def constants(self) -> dict[str, Any]:
        p = self.pack
        consts = {"cgeo": p.cgeo, "peak": p.peak, "stack_fn": self._stack_fn,
                  "stack_drag": self._stack_drag}
        if self.MU is not None:
            law = self._law
            consts.update(mut=self._mu_t, mu_ratio=law.ratio, mu_ws=law.w_s, mu_sigma=law.sigma)
        return consts

    def _mu_t(self) -> float:
        return self._mut

    # called by the driveline -------------------------------------------------------
    def _stack_fn(self, u: float, wr: float) -> float:
        self._u = u
        self._wr = wr
        return self._fn

    def _stack_drag(self) -> float:
        return self._drag * abs(self._wr)

    # after every device period ---------------------------------------------------------
    def after_period(self, period: float, friction_power: float) -> None:
        """Advance the stack and the field over the period just solved."""
        wr = 0.0 if self.mode == 0 else self._wr
        mu = self._law.mu(wr)
        st = self.stack
        st.step(period, self._u / st.params.piston_area, wr, mu)
        self._fn = max(st.clamp_force, self.FN_OPEN)       # sum(F_c,i)/z
        self._drag = st.drag_coefficient
        if self._faces is None and st.contact_force.max() > 0.0:
            self._faces = field_plate_faces(st)
        fa, fb = self._faces if self._faces is not None else (0, 0)
        area = st.params.face_area
        pa, pb = st.contact_force[fa] / area, st.contact_force[fb] / area
        # the field steps every FIELD_PERIODS periods with the mean local friction power
        # mu*p*|w| of each face (energy-exact; contact state of the last period)
        self._qa += mu * pa * abs(wr)
        self._qb += mu * pb * abs(wr)
        self._n_acc += 1
        if self._n_acc >= self.FIELD_PERIODS:
            n = self._n_acc
            self.field.step(n * period, 1.0, 1.0, self._qa / n, self._qb / n,
                            contact_a=pa > 0.0, contact_b=pb > 0.0)
            self._qa = self._qb = 0.0
            self._n_acc = 0
        if isinstance(self._law, TemperatureFriction):
            self._law.temperature = self.field.tab_temperature
            self._mut = self._law.mu_t(self._law.temperature)

    @property
    def temperature(self) -> float:
        """True steel-plate tab temperature at the outer radius [degC]."""
        return self.field.tab_temperature

    # truth -------------------------------------------------------------------------------
    def plate_joints(self) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
        """``truth/plates/<k>``: names, position, velocity, effort (see PlateStack.joint_values)."""
        pos, vel, eff = self.stack.joint_values()
        return self.stack.joint_names(), pos, vel, eff

    def plate_joint_lists(self) -> tuple[list[float], list[float], list[float]]:
        """Position, velocity, effort of :meth:`plate_joints` as lists (shared, read-only)."""
        return self.stack.joint_lists()

    def temperature_field(self) -> np.ndarray:
        """Steel-plate field (nr, nz) [degC], rows from the inner radius."""
        return self.field.temperature
