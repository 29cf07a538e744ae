"""The JSON Schema of shift programs, generated from programs/schema.py (issue 13, item 8)."""
from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from clutch_twin.config import load_yaml, read_yaml_file
from clutch_twin.programs.json_schema import program_schema
from clutch_twin.programs.schema import SECTIONS, ProgramError, StepCommands, parse_program

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "config" / "programs" / "program.schema.json"
PROGRAMS = sorted((ROOT / "config" / "programs").glob("*.yaml"))


@pytest.fixture(scope="module")
def validator() -> jsonschema.Draft202012Validator:
    schema = program_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_shipped_schema_file_is_the_generated_one() -> None:
    assert json.loads(SHIPPED.read_text(encoding="utf-8")) == program_schema(), (
        "regenerate: python -m clutch_twin.programs.json_schema > config/programs/program.schema.json")


@pytest.mark.parametrize("path", PROGRAMS, ids=lambda p: p.name)
def test_every_shipped_program_validates(validator: jsonschema.Draft202012Validator,
                                         path: Path) -> None:
    errors = [e.message for e in validator.iter_errors(read_yaml_file(path, nulls=True))]
    assert errors == []


GOOD = """\
name: p
limits: {max_plate_temperature: null, lock_threshold: 0.5}
steps:
  - name: a
    set: {motor_speed: {ramp_to: 100, duration: 1}, valve: {k1: 0.5}, brake_current: 0.1}
    wait: {until: {speed_above: {shaft: input, value: 50}, hold: 0.1}, timeout: 3,
           on_timeout: continue}
  - wait: {time: 1}
"""


@pytest.mark.parametrize("text, where", [
    ("name: p\nsteps: []\n", "steps"),
    ("steps: [{wait: {time: 1}}]\n", "name"),
    ("name: p\ncolour: red\nsteps: [{wait: {time: 1}}]\n", "colour"),
    ("name: p\nsteps: [{set: {valve: {k1: 1.5}}}]\n", "valve"),
    ("name: p\nsteps: [{set: {motor_torque_limit: -1}}]\n", "motor_torque_limit"),
    ("name: p\nsteps: [{set: {motor_sped: 3}}]\n", "motor_sped"),
    ("name: p\nsteps: [{wait: {time: 1, until: {slip_below: {pack: k1, value: 1}}}}]\n", "wait"),
    ("name: p\nsteps: [{wait: {time: 1, timeout: 2}}]\n", "wait"),
    ("name: p\nsteps: [{wait: {until: {slip_below: {pack: k1, value: 1}}, on_timeout: abort}}]\n",
     "on_timeout"),
    ("name: p\nsteps: [{wait: {until: {slip_below: {pack: k1, value: 1}, "
     "slip_above: {pack: k1, value: 2}}}}]\n", "until"),
    ("name: p\nsteps: [{wait: {until: {speed_below: {shaft: middle, value: 1}}}}]\n", "shaft"),
    ("name: p\nlimits: {max_slip_time: 0}\nsteps: [{wait: {time: 1}}]\n", "max_slip_time"),
    ("name: p\nsteps: [{set: {brake_current: {ramp_to: 1}}}]\n", "brake_current"),
])
def test_schema_and_parser_reject_the_same_programs(validator: jsonschema.Draft202012Validator,
                                                    text: str, where: str) -> None:
    data = load_yaml(text, nulls=True)
    assert list(validator.iter_errors(data)), f"schema accepts: {text}"
    with pytest.raises(ProgramError, match=where):
        parse_program(data, ["k1"])


def test_schema_and_parser_accept_the_same_program(validator: jsonschema.Draft202012Validator
                                                   ) -> None:
    data = load_yaml(GOOD, nulls=True)
    assert [e.message for e in validator.iter_errors(data)] == []
    assert parse_program(data, ["k1"]).steps[0].set.brake_current == 0.1


def test_every_step_command_field_is_in_the_schema() -> None:
    """A command added to StepCommands (one field with its key metadata) reaches the schema."""
    import dataclasses

    names = [f.name for f in dataclasses.fields(StepCommands)]
    assert list(SECTIONS["set"]) == names
    assert list(program_schema()["$defs"]["set"]["properties"]) == names
