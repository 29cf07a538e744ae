"""Program overrides: ``program.KEY.PATH=VALUE`` applied to a program's YAML before validation.

The key path is spelled as :class:`~clutch_twin.programs.schema.ProgramError`
messages spell it: mapping keys joined by dots, list entries by ``[i]``::

    program.steps[0].set.motor_speed=37.70
    program.steps[1].set.valve.k1={ramp_to: 1.0, duration: 0.3}
    program.steps[1].wait.until.slip_below.value=0.8
    program.limits.max_slip_time=5

``clutch-twin run --set`` and ``sweep``/``fit`` (``--vary``/``--free``) take
such keys beside the bench's ``NODE.PARAM`` ones.  The value is one YAML value
(a number, a string, a flow mapping).  A missing final (or intermediate) mapping
key is created, so the schema's validation then names an unknown key; list
indices must exist.  The overridden data is validated exactly like a file.
"""
from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any, Sequence

from clutch_twin.config import YamlError, load_yaml, read_yaml_file
from clutch_twin.programs.schema import Program, ProgramError, parse_program

PREFIX = "program."

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def is_program_key(key: str) -> bool:
    """True for ``program.<path>`` keys."""
    return key.strip().startswith(PREFIX)


def split_overrides(items: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``KEY=VALUE`` items into (bench parameter ones, ``program.`` ones)."""
    params, program = [], []
    for item in items:
        (program if is_program_key(item.split("=", 1)[0]) else params).append(item)
    return params, program


def parse_key_path(path: str, file: str = "--set") -> list[str | int]:
    """``"steps[0].set.motor_speed"`` -> ``["steps", 0, "set", "motor_speed"]``."""
    if not path:
        raise ProgramError(file, PREFIX, "empty key path after 'program.' (e.g. program.steps[0].set.motor_speed)")
    out: list[str | int] = []
    for part in path.split("."):
        m = _TOKEN.match(part)
        if not m:
            raise ProgramError(file, path, f"malformed key path at {part!r} (expected names joined by "
                               "dots, list entries as [i], e.g. steps[0].set.motor_speed)")
        out.append(m.group(1))
        out.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return out


def _spell(tokens: Sequence[str | int]) -> str:
    text = ""
    for t in tokens:
        text += f"[{t}]" if isinstance(t, int) else (f".{t}" if text else t)
    return text


def apply_program_overrides(data: Any, overrides: Sequence[str], file: str = "<program>") -> Any:
    """A deep copy of program ``data`` with every ``program.PATH=VALUE`` override applied."""
    data = copy.deepcopy(data)
    for item in overrides:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not is_program_key(key):
            raise ProgramError(file, key or item, "expected program.PATH=VALUE, e.g. "
                               "program.steps[0].set.motor_speed=37.7")
        path = key[len(PREFIX):]
        tokens = parse_key_path(path, file)
        try:
            value = load_yaml(raw.strip(), nulls=True)
        except YamlError as exc:
            raise ProgramError(file, path, f"value {raw.strip()!r} is not YAML: {exc.reason}") from None
        if data is None:
            data = {}
        node = data
        for depth, tok in enumerate(tokens):
            last = depth == len(tokens) - 1
            where = _spell(tokens[:depth]) or "<top level>"
            if isinstance(tok, int):
                if not isinstance(node, list):
                    raise ProgramError(file, path, f"{where} is not a list, cannot take [{tok}]")
                if tok >= len(node):
                    raise ProgramError(file, path, f"{where} has {len(node)} entries "
                                       f"(0..{len(node) - 1}), no [{tok}]")
                if last:
                    node[tok] = value
                else:
                    node = node[tok]
                continue
            if not isinstance(node, dict):
                raise ProgramError(file, path, f"{where} is not a mapping, cannot take key {tok!r}")
            if last:
                node[tok] = value
            else:
                if node.get(tok) is None:
                    node[tok] = [] if isinstance(tokens[depth + 1], int) else {}
                node = node[tok]
    return data


def load_program_overridden(path: str | Path, packs: Sequence[str],
                            overrides: Sequence[str] = ()) -> Program:
    """Read the program at ``path``, apply ``program.`` overrides, validate for ``packs``."""
    data = read_yaml_file(path, ProgramError, nulls=True)
    return parse_program(apply_program_overrides(data, overrides, str(path)), packs, str(path))


def read_program_value(path: str | Path, key: str) -> Any:
    """The value at ``program.PATH`` in the program file (ProgramError if absent)."""
    node: Any = read_yaml_file(path, ProgramError, nulls=True)
    sub = key[len(PREFIX):] if is_program_key(key) else key
    for tok in parse_key_path(sub, str(path)):
        try:
            node = node[tok]
        except (KeyError, IndexError, TypeError):
            raise ProgramError(str(path), sub, "not in the program") from None
    return node
