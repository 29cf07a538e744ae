"""Comparing a candidate bag against a reference bag: aligned per-signal and clutch metrics.

``compare_bags(reference, candidate, spec)`` reads the signals a
:class:`CompareSpec` names (or the defaults below), puts both bags on one time
base, optionally aligns the candidate in time, and computes the metrics of
:mod:`clutch_twin.bag.metrics` with pass/fail against each signal's tolerance.

Defaults (no spec, or a spec without ``signals``), each taken only where both
bags have it:

* ``torque_<k>``: friction torque of pack ``k`` (``truth/joint_states`` effort);
* ``speed_input`` / ``speed_output``: shaft speeds, from the truth joints
  ``input_shaft``/``output_shaft`` if both bags have them, else from
  ``sensors/torque_speed/input``/``output``;
* ``pressure_<k>``: ``truth/pressure/<k>``, else ``sensors/pressure/<k>``;
* ``temperature_<k>``: ``truth/temperature/<k>``, else ``sensors/temperature/<k>``;

all with tolerance ``wrms <= 1`` (weights ``abs_tol = rel_tol = 1e-3``), and
clutch metrics for every pack whose joint both ``truth/joint_states`` carry.
A signal named in a spec must be in both bags unless it is ``optional``.

Time base: every signal is compared on header stamps.  With ``time_base:
auto`` (the default) the absolute stamps are used when the two bags' time spans
overlap; when they do not (a recorder bag stamped with wall time against a
``clutch-twin run`` bag starting at 0 s), each bag's stamps are taken relative
to its own first message among the compared topics.  ``absolute`` and
``relative`` force either choice.  Alignment (``xcorr`` or ``event``) then adds
one offset to the candidate: ``candidate_time + offset ≈ reference_time``.
(Stamps arrive as float64 seconds, so wall-time stamps near 1.7e9 s carry a
rounding of about 0.24 µs; that is the resolution of such comparisons.)
"""
from __future__ import annotations

from clutch_twin.bag.compare.engine import compare_bags, default_signals
from clutch_twin.bag.compare.results import (
    Check,
    ClutchMetric,
    CompareResult,
    PackResult,
    SignalResult,
)
from clutch_twin.bag.compare.spec import (
    ALIGN_METHODS,
    DEFAULT_TOLERANCE,
    EVENT_KINDS,
    TIME_BASES,
    TYPE_FIELDS,
    AlignSpec,
    ClutchSpec,
    ClutchTolerance,
    CompareError,
    CompareSpec,
    EventSpec,
    SignalSpec,
    SpecError,
    Tolerance,
    default_unit,
    load_spec,
    parse_spec,
    topic_type,
)

__all__ = [
    "ALIGN_METHODS", "DEFAULT_TOLERANCE", "EVENT_KINDS", "TIME_BASES", "TYPE_FIELDS", "AlignSpec",
    "Check", "ClutchMetric", "ClutchSpec", "ClutchTolerance", "CompareError", "CompareResult",
    "CompareSpec", "EventSpec", "PackResult", "SignalResult", "SignalSpec", "SpecError",
    "Tolerance", "compare_bags", "default_signals", "default_unit", "load_spec", "parse_spec",
    "topic_type",
]
