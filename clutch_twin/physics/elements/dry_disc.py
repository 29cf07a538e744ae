"""Dry single-plate clutch disc (PHYSICS 2.4c, 2.11): ``type: dry_disc``.

Two friction faces (``faces``) at the effective radius ``r_eff`` from ``r_outer`` /
``r_inner``; the sliding torque is ``T = n * mu_k(v, W) * W * r_eff`` with the
clamp load ``W`` its ``clamp_force`` input (from the ``clutch_actuator`` of the
same name) and ``mu_k`` the bilinear table over sliding speed ``v = |wr| * r_eff``
[m/s] and clamp load [N] of :mod:`clutch_twin.physics.dry_friction` (clamped
at its edges).  Lock-up, stick and break-away are the driveline's stick/slip
machine (no smoothing of the sign); the static capacity is
``n * mu_static * W * r_eff``.  Flange ``a`` is the flywheel / pressure plate,
flange ``b`` the disc; no gear.
"""
from __future__ import annotations

from typing import Any

from ..dry_friction import DryDiscParams, DryFrictionTable
from .base import FrictionElement
from .registry import register

__all__ = ["DryDisc", "DryDiscParams"]


@register
class DryDisc(FrictionElement):
    """Dry disc between the flywheel/pressure plate ``a`` and the disc ``b``."""

    type_name = "dry_disc"
    Params = DryDiscParams
    input = "clamp_force"
    FN = "u"
    MU = "mu_k(wr, fn)"
    TORQUE = "cgeo * fn * mu"
    CAPACITY = "cgeo * fn * mu_static"

    def __init__(self, name: str, params: DryDiscParams, a: str | None, b: str) -> None:
        self.table: DryFrictionTable = params.table()
        self.r_eff = params.r_eff
        super().__init__(name, params, a, b, 1.0)

    def mu_k(self, wr: float, fn: float) -> float:
        """Kinetic coefficient at slip ``wr`` [rad/s] and clamp load ``fn`` [N]."""
        return self.table(abs(wr) * self.r_eff, fn)

    def constants(self) -> dict[str, Any]:
        p = self.params
        # one closure per element (the driveline calls it twice per substep while sliding)
        return {"mu_k": self.table.of_slip(self.r_eff), "cgeo": p.cgeo,
                "mu_static": float(p.mu_static)}
