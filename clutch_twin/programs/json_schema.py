"""JSON Schema (draft 2020-12) of shift programs, generated from :data:`~clutch_twin.programs.schema.SECTIONS`.

The parser (:mod:`clutch_twin.programs.schema`) and this schema read the same
key table, so a key added there is offered and checked by editors too.  What
only the bench can tell (which packs exist) is a name pattern here; the
parser checks the names against the bench.

Write the shipped file with::

    python -m clutch_twin.programs.json_schema > config/programs/program.schema.json

(``test/test_program_schema.py`` fails when the shipped file is out of date.)
"""
from __future__ import annotations

import json
import sys
from typing import Any

from clutch_twin.programs.schema import CONDITIONS, SECTIONS, SHAFTS, Key

SCHEMA_ID = "https://clutch-twin.invalid/program.schema.json"
PACK_PATTERN = "^[a-z][a-z0-9_]*$"


def _title(spec: Key) -> str:
    unit = "" if spec.unit == "-" and spec.kind != "time" else f" [{'s' if spec.kind == 'time' else spec.unit}]"
    return f"{spec.doc}{unit}" if spec.doc else unit.strip()


def _number(spec: Key) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "number"}
    lo = 0.0 if spec.kind == "time" else spec.lo
    if lo is not None:
        out["exclusiveMinimum" if spec.lo_exclusive else "minimum"] = lo
    if spec.hi is not None:
        out["maximum"] = spec.hi
    return out


def _setpoint(spec: Key) -> dict[str, Any]:
    ramp = _section("ramp")
    ramp["properties"]["ramp_to"] = {**_number(spec), "description": "value at the end of the ramp"}
    return {"oneOf": [_number(spec), ramp]}


def _value(spec: Key) -> dict[str, Any]:
    if spec.kind in ("number", "time"):
        out = _number(spec)
    elif spec.kind == "count":
        out = {**_number(spec), "type": "integer"}
    elif spec.kind == "string":
        out = {"type": "string", **({"minLength": 1} if spec.required else {})}
    elif spec.kind == "choice":
        out = {"enum": list(spec.choices)}
    elif spec.kind == "setpoint":
        out = _setpoint(spec)
    elif spec.kind == "per_pack":
        out = {"type": "object", "propertyNames": {"pattern": PACK_PATTERN},
               "additionalProperties": _setpoint(spec)}
    elif spec.kind == "per_pack_profile":
        one = _setpoint(spec)
        one["oneOf"].append({"$ref": "#/$defs/profile"})
        out = {"type": "object", "propertyNames": {"pattern": PACK_PATTERN},
               "additionalProperties": one}
    elif spec.kind == "section":
        out = {"$ref": f"#/$defs/{spec.section}"}
    elif spec.kind == "list":
        out = {"type": "array", "minItems": 1, "items": {"$ref": f"#/$defs/{spec.section}"}}
    else:
        raise ValueError(f"no JSON Schema for key kind {spec.kind!r}")
    if spec.nullable:
        out = {"anyOf": [out, {"type": "null"}]}
    out["description"] = _title(spec)
    if spec.default is not None:
        out["default"] = spec.default
    return out


def _section(name: str) -> dict[str, Any]:
    keys = SECTIONS[name]
    out: dict[str, Any] = {"type": "object", "additionalProperties": False,
                           "properties": {k: _value(v) for k, v in keys.items()}}
    required = [k for k, v in keys.items() if v.required]
    if required:
        out["required"] = required
    return out


def _until() -> dict[str, Any]:
    props: dict[str, Any] = {}
    for kind, (quantity, above, subject, unit) in CONDITIONS.items():
        subj = ({"type": "string", "pattern": PACK_PATTERN, "description": "pack name"}
                if subject == "pack" else {"enum": list(SHAFTS)})
        value: dict[str, Any] = {"type": "number",
                                 "description": f"{quantity} {'>' if above else '<'} value [{unit}]"
                                                + (" (magnitude)" if quantity in ("slip", "speed")
                                                   else "")}
        if quantity in ("slip", "speed"):
            value["minimum"] = 0.0
        props[kind] = {"type": "object", "additionalProperties": False,
                       "properties": {subject: subj, "value": value},
                       "required": [subject, "value"]}
    props["hold"] = {"type": "number", "minimum": 0.0,
                     "description": "the condition must hold this long without interruption [s]"}
    return {"type": "object", "additionalProperties": False, "properties": props,
            "oneOf": [{"required": [kind]} for kind in CONDITIONS],
            "description": "exactly one condition, optionally with hold"}


def program_schema() -> dict[str, Any]:
    """The JSON Schema of a shift program file (YAML is a superset of JSON)."""
    defs = {name: _section(name) for name in SECTIONS if name not in ("program", "ramp")}
    defs["until"] = _until()
    wait = defs["wait"]
    wait["oneOf"] = [
        {"required": ["time"], "not": {"anyOf": [{"required": ["until"]},
                                                 {"required": ["timeout"]},
                                                 {"required": ["on_timeout"]}]}},
        {"required": ["until"], "not": {"required": ["time"]}},
    ]
    wait["dependentRequired"] = {"on_timeout": ["timeout"]}
    top = _section("program")
    # a list of steps may hold repeat blocks (expanded when the program is read)
    step_or_repeat = {"oneOf": [{"$ref": "#/$defs/step"}, {"$ref": "#/$defs/repeat"}]}
    for owner in (top, defs["repeat"]):
        owner["properties"]["steps"]["items"] = step_or_repeat
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": SCHEMA_ID,
            "title": "clutch_twin shift program",
            "description": "A named sequence of steps run by clutch_twin's program executor "
                           "(SI units; temperatures in °C). Generated from "
                           "clutch_twin/programs/schema.py.",
            **top, "$defs": defs}


def main() -> int:
    json.dump(program_schema(), sys.stdout, indent=2, ensure_ascii=False)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
