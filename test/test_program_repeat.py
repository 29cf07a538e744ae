"""``repeat`` blocks of a shift program (clutch_twin.programs.schema)."""
from __future__ import annotations

import pytest

from clutch_twin.programs.schema import ProgramError, parse_program


def program(steps):
    return {"name": "cycles", "steps": steps}


def test_repeat_expands_in_place_with_numbered_names() -> None:
    prog = parse_program(program([
        {"name": "idle", "set": {"motor_speed": 10.0}, "wait": {"time": 1.0}},
        {"repeat": 3, "name": "cycle", "steps": [
            {"name": "ramp", "set": {"motor_speed": {"ramp_to": 50.0, "duration": 1.0}},
             "wait": {"time": 2.0}},
            {"name": "release", "set": {"motor_speed": 10.0}, "wait": {"time": 1.0}}]},
        {"name": "stop", "set": {"motor_speed": 0.0}},
    ]), ["k1"])
    assert [s.name for s in prog.steps] == [
        "idle", "ramp [cycle 1/3]", "release [cycle 1/3]", "ramp [cycle 2/3]",
        "release [cycle 2/3]", "ramp [cycle 3/3]", "release [cycle 3/3]", "stop"]
    assert prog.steps[3].set.motor_speed.ramp_to == 50.0


def test_repeat_blocks_nest() -> None:
    prog = parse_program(program([
        {"repeat": 2, "name": "unit", "steps": [
            {"repeat": 3, "name": "cycle", "steps": [{"name": "c", "wait": {"time": 1.0}}]}]}]),
        ["k1"])
    assert len(prog.steps) == 6
    assert prog.steps[-1].name == "c [unit 2/2] [cycle 3/3]"


@pytest.mark.parametrize("block,key,reason", [
    ({"repeat": 0, "steps": [{"name": "a"}]}, r"steps\[0\]\.repeat", "whole number >= 1"),
    ({"repeat": 2.5, "steps": [{"name": "a"}]}, r"steps\[0\]\.repeat", "whole number >= 1"),
    ({"repeat": 2, "steps": []}, r"steps\[0\]\.steps", "non-empty list"),
    ({"repeat": 2}, r"steps\[0\]\.steps", "missing"),
    ({"repeat": 2, "steps": [{"name": "a", "wait": {"time": -1}}]},
     r"steps\[0\]\.steps\[0\]\.wait\.time", ">= 0"),
    ({"repeat": 2, "steps": [{"name": "a"}], "colour": 1}, r"steps\[0\]\.colour", "unknown key"),
])
def test_bad_repeat_names_the_key(block, key: str, reason: str) -> None:
    with pytest.raises(ProgramError, match=key) as info:
        parse_program(program([block]), ["k1"], "p.yaml")
    assert reason in str(info.value) and "p.yaml" in str(info.value)
