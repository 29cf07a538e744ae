"""A stand-alone separation test: press, slip, release (PHYSICS 1.1, 2.10), no driveline.

The speed difference ``dw`` is held (brake held, motor speed-controlled, as in
the study); the piston pressure rises to ``pressure`` with ``rise_time``
(first order), is held for ``hold`` and then declines as ``exp(-t/drain_time)``
(the study's gradual release).  The plate stack (:mod:`plate_stack`) gives the
torque; the temperature field (:mod:`plate_field`) of the steel plate next to
the hottest interface is driven by that interface pair's contact pressures.
Returns arrays at the device period, ready for :mod:`clutch_twin.analysis.separation`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from clutch_twin.physics.plate_field import FieldParams, PlateField
from clutch_twin.physics.plate_stack import PlateStack, StackParams

__all__ = ["SeparationRun", "simulate_separation", "field_plate_faces"]


@dataclass
class SeparationRun:
    """Time series of one run (SI; temperatures degC; ``field`` at ``field_t``)."""

    t: np.ndarray
    pressure: np.ndarray
    slip: np.ndarray
    torque: np.ndarray
    drag_torque: np.ndarray
    x: np.ndarray                 # (N, bodies) displacement from rest
    v: np.ndarray                 # (N, bodies)
    gap: np.ndarray               # (N, z)
    contact_force: np.ndarray     # (N, z)
    field_t: np.ndarray
    field: np.ndarray             # (M, nr, nz)
    ir: np.ndarray                # (N,) IR reading
    energy: dict = field(default_factory=dict)
    nominal_gap: float = 0.0
    face_area: float = 0.0


def field_plate_faces(stack: PlateStack) -> tuple[int, int]:
    """Friction-interface indices (a, b) on either side of the steel plate next to the
    hottest interface: the interface with the largest contact force now, and its
    steel neighbour's other interface."""
    k = int(np.argmax(stack.contact_force))
    # interface k lies between plate k and k+1 (plates 0-based, steel at even index)
    steel = k if k % 2 == 0 else k + 1          # steel plate index (0-based, even)
    a = steel - 1                               # interface below that steel plate
    b = steel                                   # interface above it
    if a < 0:
        a = b
    if b >= stack.z:
        b = a
    return a, b


def simulate_separation(stack_params: StackParams | None = None,
                        field_params: FieldParams | None = None, *,
                        dw: float = 75.4, mu: float = 0.25, pressure: float = 1.0e6,
                        t_press: float = 0.2, rise_time: float = 0.01, hold: float = 0.4,
                        drain_time: float = 0.05, duration: float = 1.5, dt: float = 1e-3,
                        field_every: int = 10) -> SeparationRun:
    """Run one separation test; see the module docstring.  ``field_every`` device periods
    per field snapshot (10 = 10 Hz at dt = 1 ms); the field itself steps every period."""
    stack = PlateStack(stack_params or StackParams())
    fieldm = PlateField(field_params or FieldParams())
    n = int(round(duration / dt))
    t_rel = t_press + hold
    p_hold = pressure * (1.0 - math.exp(-hold / rise_time))
    cols: dict[str, list] = {k: [] for k in ("p", "T", "Td", "x", "v", "g", "fc", "ir")}
    ft, fs = [], []
    faces: tuple[int, int] | None = None
    area = stack.params.face_area
    for i in range(n):
        t = (i + 1) * dt
        if t < t_press:
            p = 0.0
        elif t < t_rel:
            p = pressure * (1.0 - math.exp(-(t - t_press) / rise_time))
        else:
            p = p_hold * math.exp(-(t - t_rel) / drain_time)
        torque = stack.step(dt, p, dw, mu)
        if faces is None and stack.contact_force.max() > 0.0:
            faces = field_plate_faces(stack)
        fa, fb = faces if faces is not None else (0, 0)
        pa = stack.contact_force[fa] / area
        pb = stack.contact_force[fb] / area
        fieldm.step(dt, dw, mu, pa, pb)
        cols["p"].append(p)
        cols["T"].append(torque)
        cols["Td"].append(stack.drag_torque)
        cols["x"].append(stack.x.copy())
        cols["v"].append(stack.v.copy())
        cols["g"].append(stack.gap.copy())
        cols["fc"].append(stack.contact_force.copy())
        cols["ir"].append(fieldm.ir_reading)
        if (i + 1) % field_every == 0:
            ft.append(t)
            fs.append(fieldm.temperature)
    energy = {"contact_work": stack.contact_work, "drag_work": stack.drag_work,
              "field_heat_in": fieldm.heat_in, "field_heat_stored": fieldm.heat_stored,
              "field_heat_to_oil": fieldm.heat_to_oil}
    return SeparationRun(
        t=np.arange(1, n + 1) * dt, pressure=np.array(cols["p"]), slip=np.full(n, float(dw)),
        torque=np.array(cols["T"]), drag_torque=np.array(cols["Td"]), x=np.array(cols["x"]),
        v=np.array(cols["v"]), gap=np.array(cols["g"]), contact_force=np.array(cols["fc"]),
        field_t=np.array(ft), field=np.array(fs), ir=np.array(cols["ir"]), energy=energy,
        nominal_gap=stack.params.nominal_gap, face_area=area)
