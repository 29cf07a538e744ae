"""Programs: the dry-clutch actuator channel and the exponential engagement profile."""
from __future__ import annotations

import math

import pytest

from clutch_twin.programs import Commands, Measurements, ProgramError, ProgramExecutor, parse_program
from clutch_twin.programs.profiles import exponential_profile
from clutch_twin.programs.schema import Profile

CLUTCHES = ("c1",)


def program(steps: list, limits: dict | None = None):
    data: dict = {"name": "dry", "steps": steps}
    if limits:
        data["limits"] = limits
    return parse_program(data, CLUTCHES, "dry.yaml")


def run(ex: ProgramExecutor, t_end: float, dt: float = 1e-3, slip: float = 0.0):
    out = []
    for i in range(int(round(t_end / dt)) + 1):
        t = i * dt
        out.append((t, ex.update(Measurements(t, slip, 0.0))))
    return out


def test_profile_formula_matches_the_study_form() -> None:
    # W(t) = W_kp + (W_max - W_kp)(1 - exp(-t/tau))/(1 - exp(-t_cl/tau))
    w_kp, w_max, tau, t_cl = 70.0, 4200.0, 0.4, 1.2
    for t in (0.0, 0.3, 0.9, 1.2, 2.0):
        tt = min(t, t_cl)
        expected = w_kp + (w_max - w_kp) * (1 - math.exp(-tt / tau)) / (1 - math.exp(-t_cl / tau))
        assert exponential_profile(t, w_kp, w_max, t_cl, tau) == pytest.approx(expected)


def test_actuator_profile_parses_with_defaults() -> None:
    prog = program([{"set": {"actuator": {"c1": {"profile": "exponential", "closure": 1.2}}}}])
    prof = prog.steps[0].set.actuator["c1"]
    assert isinstance(prof, Profile) and prof.kind == "exponential" and prof.to == 1.0
    assert (prof.closure, prof.tau) == pytest.approx((1.2, 0.4))
    assert prog.packs_used == {"c1"}


@pytest.mark.parametrize("value, key, match", [
    ({"profile": "linear", "closure": 1.2}, "actuator.c1.profile", "must be one of exponential"),
    ({"profile": "exponential"}, "actuator.c1.closure", "missing"),
    ({"profile": "exponential", "closure": 0}, "actuator.c1.closure", "must be > 0"),
    ({"profile": "exponential", "closure": 1.2, "tau": -1}, "actuator.c1.tau", "must be > 0"),
    ({"profile": "exponential", "closure": 1.2, "to": 1.5}, "actuator.c1.to", "must be <= 1"),
    ({"profile": "exponential", "closure": 1.2, "taw": 1}, "actuator.c1.taw", "did you mean tau"),
    (1.2, "actuator.c1", "must be <= 1"),
])
def test_bad_actuator_commands_name_the_key(value, key: str, match: str) -> None:
    with pytest.raises(ProgramError, match=rf"steps\[0\]\.set\.{key}.*{match}"):
        program([{"set": {"actuator": {"c1": value}}}])


def test_unknown_clutch_is_rejected() -> None:
    with pytest.raises(ProgramError, match=r"actuator\.k9: unknown pack 'k9'"):
        program([{"set": {"actuator": {"k9": 1.0}}}])


def test_executor_runs_the_profile_from_the_kiss_point_value() -> None:
    c_kp = 70.0 / 4200.0
    prog = program([
        {"name": "kiss", "set": {"actuator": {"c1": c_kp}}, "wait": {"time": 0.5}},
        {"name": "engage", "set": {"actuator": {"c1": {"profile": "exponential", "closure": 1.2,
                                                        "tau": 0.4}}},
         "wait": {"time": 2.0}},
    ])
    ex = ProgramExecutor(prog, CLUTCHES, {"c1": 1.0})
    assert ex.commands.actuator == {"c1": 0.0}
    ex.start(0.0)
    trace = dict((round(t, 3), c.actuator["c1"]) for t, c in run(ex, 2.5))
    assert trace[0.25] == pytest.approx(c_kp)
    for t in (0.5, 0.8, 1.3, 1.7, 2.2):
        assert trace[t] == pytest.approx(exponential_profile(t - 0.5, c_kp, 1.0, 1.2, 0.4))
    assert trace[1.7] == pytest.approx(1.0)
    assert ex.status.state == "done"


def test_abort_releases_the_actuator() -> None:
    prog = program([{"set": {"actuator": {"c1": 1.0}}, "wait": {"time": 5.0}}],
                   limits={"max_slip_time": 0.1, "lock_threshold": 1.0})
    ex = ProgramExecutor(prog, CLUTCHES, {"c1": 1.0})
    ex.start(0.0)
    trace = run(ex, 0.3, slip=50.0)
    assert ex.status.state == "aborted"
    assert "max_slip_time" in ex.status.reason
    assert trace[-1][1].actuator == {"c1": 0.0}


def test_initial_actuator_for_unknown_clutch_is_rejected() -> None:
    prog = program([{"wait": {"time": 1.0}}])
    with pytest.raises(ProgramError, match="actuator command for unknown clutch"):
        ProgramExecutor(prog, CLUTCHES, {"c1": 1.0}, initial=Commands({}, actuator={"c2": 0.0}))
