"""Command profiles of shift programs (pure math, no physics).

``exponential``: the dry-clutch study's driver engagement profile (PHYSICS 2.11)
in command units.  From the value ``start`` in force at step start (the kiss
point, t = 0) to ``end`` at the closure time ``t_cl`` [s], with time constant
``tau`` [s]::

    c(t) = start + (end - start) * (1 - exp(-t/tau)) / (1 - exp(-t_cl/tau)),  0 <= t <= t_cl
    c(t) = end                                                                 t > t_cl

With a load-mapped actuator (command = W / W_max) this is the study's
``W(t) = W_kp + (W_max - W_kp)(1 - exp(-t/tau_w))/(1 - exp(-t_cl/tau_w))``.
"""
from __future__ import annotations

import math

__all__ = ["PROFILES", "exponential_profile"]

PROFILES: tuple[str, ...] = ("exponential",)
"""Profile names a program may give."""


def exponential_profile(t: float, start: float, end: float, closure: float, tau: float) -> float:
    """Value of the exponential profile at ``t`` [s] after its start (module doc)."""
    if t <= 0.0:
        return start
    if t >= closure:
        return end
    return start + (end - start) * (-math.expm1(-t / tau)) / (-math.expm1(-closure / tau))
