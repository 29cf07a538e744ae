"""Conformance of the driveline solver with the Modelica Standard Library.

Reference results (Dymola, DASSL, tol 1e-6) are read from ../shared/reference/msl/
(never copied into the project).  Pass criteria (issue 2): every mode switch
within 1 ms of the reference's, every compared speed within 0.1 % of that
signal's range (max abs error at the reference's sample times).
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.physics.driveline import Driveline
from networks.msl_networks import coupled_clutches, simple_gear_shift

MSL = Path(__file__).resolve().parents[2] / "shared" / "reference" / "msl"

pytestmark = pytest.mark.skipif(not MSL.is_dir(), reason=f"MSL reference data not found at {MSL}")


def load_reference(name: str) -> dict[str, np.ndarray]:
    path = MSL / name / f"{name}.csv"
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    return {col: data[:, i] for i, col in enumerate(header)}


def mode_switches(t: np.ndarray, mode: np.ndarray) -> list[tuple[float, int]]:
    """(time, new mode) of every change of a mode column."""
    out = []
    for i in range(1, len(t)):
        if mode[i] != mode[i - 1]:
            out.append((float(t[i]), int(mode[i])))
    return out


def simulate(spec: dict, times: np.ndarray, signals: dict[str, callable]) -> dict[str, np.ndarray]:
    d = Driveline(spec, dt=1e-4)
    out = {name: np.empty(len(times)) for name in signals}
    for i, t in enumerate(times):
        d.advance_to(t)
        for name, fn in signals.items():
            out[name][i] = fn(d)
    return out, d


def ours_switches(d: Driveline, element: str) -> list[tuple[float, int]]:
    return [(t, new) for t, name, old, new in d.events if name == element and t > 0.0]


CASES = {
    "CoupledClutches": (
        coupled_clutches,
        {"J1.w": lambda d: d.node("J1")[1],
         "clutch1.w_rel": lambda d: d.friction_state("clutch1").w_rel,
         "clutch2.w_rel": lambda d: d.friction_state("clutch2").w_rel,
         "clutch3.w_rel": lambda d: d.friction_state("clutch3").w_rel},
        ["clutch1", "clutch2", "clutch3"],
    ),
    "SimpleGearShift": (
        simple_gear_shift,
        {"engine.w": lambda d: d.node("engine")[1],
         "load.w": lambda d: d.node("load")[1],
         "clutch.w_rel": lambda d: d.friction_state("clutch").w_rel},
        ["brake", "clutch"],
    ),
}


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    name = request.param
    build, signals, elements = CASES[name]
    ref = load_reference(name)
    # the reference repeats event instants; simulate at the unique sample times
    times, first = np.unique(ref["time"], return_index=True)
    ours, d = simulate(build(), times, signals)
    return name, ref, times, first, ours, d, elements


def test_speeds_within_a_thousandth_of_range(case):
    name, ref, times, first, ours, _, _ = case
    for sig, values in ours.items():
        r = ref[sig][first]
        err = np.abs(values - r).max()
        span = r.max() - r.min()
        assert err <= 1e-3 * span, f"{name} {sig}: max error {err:.3g} > 0.1 % of range {span:.3g}"


def test_mode_switches_within_one_millisecond(case):
    name, ref, _, _, _, d, elements = case
    for el in elements:
        expected = mode_switches(ref["time"], ref[f"{el}.mode"])
        got = ours_switches(d, el)
        assert expected, f"{name} {el}: the reference has no mode switch"
        assert [m for _, m in got] == [m for _, m in expected], f"{name} {el}: modes {got} vs {expected}"
        for (tg, _), (te, _) in zip(got, expected):
            assert abs(tg - te) <= 1e-3, f"{name} {el}: switch at {tg:.5f} s, reference {te:.5f} s"


def test_final_modes_match_reference(case):
    name, ref, _, _, _, d, elements = case
    for el in elements:
        assert d.friction_state(el).mode == int(ref[f"{el}.mode"][-1])
