"""Loading and validating bench configuration (ROS 2 params-file YAML).

One file format serves both wirings of the twin: ``clutch-twin run`` reads it
in-process and every ROS node takes it with ``--ros-args --params-file``.
The top-level keys name nodes, each mapping to ``{ros__parameters: {...}}``::

    /**:                          # every node: common parameters
      ros__parameters:
        packs: [k1]
    /**/solenoid_valve:           # the portable form (any namespace)
      ros__parameters:
        k1:
          line_pressure: 3.0e+6   # -> parameter "k1.line_pressure"

Accepted node keys: ``/**``, ``/**/NAME``, ``/bench/NAME`` and ``NAME``, with
``NAME`` one of :data:`NODE_NAMES`.  Under ROS (rcl, checked on Jazzy) a bare
``NAME`` reaches only a node in the root namespace, not ``/bench/NAME``; here
every form addresses the node, and :meth:`ParamsFile.to_yaml` writes the
portable ``/**/NAME``, so pass that file to nodes for identical results.  A
node's own parameters override ``/**`` (ROS does so only when ``/**`` comes
first, so a ``/**`` section that would override an earlier node section is an
error).  Nested mappings flatten to dotted names as
ROS 2 does.  Values must be ROS parameter types: bool, int, float, str, or a
non-empty homogeneous list of one of those (rcl rejects ``[1, 2.5]``; it reads
an empty list as unset, so an empty value and ``[]`` are errors).  Plain scalars are typed
exactly as the rcl parser types them (:func:`rcl_scalar`): ``3e6`` is the float 3e6, while
``1_000``, ``1:30``, ``0b101`` and ``~`` are strings (YAML 1.1 / PyYAML would read numbers
or null).  Duplicate
keys are errors (PyYAML would silently keep the last one).

Every problem raises :class:`ConfigError` naming the file, the key and the
reason.  :func:`build` turns a node's flat parameters into a parameter
dataclass (see :mod:`clutch_twin.physics.params`), checking types and bounds.
"""
from __future__ import annotations

import builtins
import copy
import dataclasses
import difflib
import math
import re
import sys
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence, TypeVar, Union

import yaml

from clutch_twin.physics.params import ParamError, check_bounds

__all__ = [
    "ConfigError", "NODE_NAMES", "ParamsFile", "load_params_file", "parse_params",
    "apply_overrides", "build", "split_prefixed", "pack_names", "load_yaml",
    "parse_yaml_scalar", "YamlError",
]

NODE_NAMES: tuple[str, ...] = (
    "solenoid_valve", "clutch_actuator", "drive_motor", "clutch_plant", "powder_brake",
    "torque_speed_sensor", "pressure_sensor", "temperature_sensor", "clamp_load_sensor",
    "controller", "recorder", "replayer", "bench_clock",
    "load_motor", "accelerometer",
)
"""Node names a params file may address (DESIGN §4)."""

SECTION_NAMES: tuple[str, ...] = NODE_NAMES
"""Sections a params file may have: the nodes (every device section, the dry-clutch rig's
``clutch_actuator`` and ``clamp_load_sensor`` included, has its node executable)."""

COMMON_KEY = "/**"
PARAMS_KEY = "ros__parameters"
NAMESPACE = "/bench"

_PACK_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_PARAM_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

T = TypeVar("T")


class LocatedError(Exception):
    """Bad input located by file and key: ``str()`` is ``"{file}: {key}: {reason}"``."""

    def __init__(self, file: str | Path, key: str, reason: str) -> None:
        super().__init__(str(file), key, reason)
        self.file = str(file)
        self.key = key
        self.reason = reason

    def __str__(self) -> str:
        return f"{self.file}: {self.key}: {self.reason}"


class ConfigError(LocatedError):
    """A configuration file (or override) is wrong.

    ``file`` names the file, ``key`` the offending key (dotted parameter path,
    ``line N`` for syntax errors, ``--set`` for malformed overrides) and
    ``reason`` says what is wrong.
    """


# --------------------------------------------------------------------------- YAML

class YamlError(Exception):
    """YAML text could not be read: ``key`` is ``"line N"``, ``reason`` the problem."""

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(key, reason)
        self.key = key
        self.reason = reason


# Plain (unquoted) scalars are typed as rcl_yaml_param_parser types them (checked on
# Jazzy), not as YAML 1.1 (PyYAML) does: bool from y/Y/yes/.../on/off only; int when C
# strtol(value, 0) consumes all of it without overflow (decimal, 0x hex, 0 octal; no '_',
# no 0b, no 1:30); else double when strtod consumes it all without a range error (3e6, .5,
# inf, nan, hex floats, .inf/.nan); everything else -- 1_000, 1:30, 0b101, 2026-01-01,
# ~, null -- is a string.  An empty value stays null (an error: no ROS type).
_RCL_TRUE = frozenset("Y y yes Yes YES true True TRUE on On ON".split())
_RCL_FALSE = frozenset("N n no No NO false False FALSE off Off OFF".split())
_STRTOL = re.compile(r"^\s*[-+]?(?:0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)$")
_STRTOD = re.compile(r"^\s*[-+]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"
                     r"|0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][-+]?[0-9]+)?"
                     r"|(?i:inf|infinity|nan))$")
_YAML_SPECIAL = {".nan": math.nan, ".NaN": math.nan, ".NAN": math.nan, ".inf": math.inf,
                 ".Inf": math.inf, ".INF": math.inf, "-.inf": -math.inf, "-.Inf": -math.inf,
                 "-.INF": -math.inf}
_INT64 = 2 ** 63


def rcl_scalar(text: str) -> Any:
    """The value rcl gives the plain (unquoted) YAML scalar ``text``."""
    if text in _RCL_TRUE:
        return True
    if text in _RCL_FALSE:
        return False
    if _STRTOL.match(text):
        t = text.strip()
        sign = -1 if t.startswith("-") else 1
        digits = t.lstrip("+-")
        if digits[:2] in ("0x", "0X"):
            v = int(digits[2:], 16)
        elif len(digits) > 1 and digits.startswith("0"):
            v = int(digits[1:], 8)
        else:
            v = int(digits)
        v *= sign
        if -_INT64 <= v < _INT64:
            return v
    if text in _YAML_SPECIAL:
        return _YAML_SPECIAL[text]
    if _STRTOD.match(text):
        t = text.strip()
        body = t.lstrip("+-")
        if body[:2] in ("0x", "0X"):
            v = float.fromhex(t)
        else:
            v = float(t)
        finite_text = body.lower() not in ("inf", "infinity", "nan")
        mantissa = re.split(r"[eEpP]", body)[0]
        if finite_text and (math.isinf(v) or (v == 0.0 and mantissa.strip("0.xX") != "")):
            return text                  # strtod range error: rcl keeps the string
        return v
    return text


class _Loader(yaml.SafeLoader):
    """Safe loader typing plain scalars as rcl does (keys stay strings) and rejecting
    duplicate keys."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if isinstance(key_node, yaml.ScalarNode) and key_node.tag == _RCL_TAG:
                key_node.tag = "tag:yaml.org,2002:str"      # rcl: parameter names are strings
        for key_node, _ in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node)
            line = key_node.start_mark.line + 1
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first at line {seen[key]})",
                    key_node.start_mark)
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


_RCL_TAG = "tag:clutch-twin,2026:rcl-plain"
_Loader.yaml_implicit_resolvers = {}
_Loader.add_implicit_resolver("tag:yaml.org,2002:null", re.compile(r"^$"), [""])
_Loader.add_implicit_resolver(_RCL_TAG, re.compile(r"^.+$", re.S), None)
_Loader.add_constructor(_RCL_TAG, lambda loader, node: rcl_scalar(loader.construct_scalar(node)))


class _DataLoader(_Loader):
    """Loader for data files that are not ROS params files (shift programs): as
    :class:`_Loader`, but ``null``/``~`` read as null (a program's "no limit")."""


_DataLoader.yaml_implicit_resolvers = {}
_DataLoader.add_implicit_resolver("tag:yaml.org,2002:null", re.compile(r"^(?:~|null|Null|NULL|)$"),
                                  ["", "~", "n", "N"])
_DataLoader.add_implicit_resolver(_RCL_TAG, re.compile(r"^.+$", re.S), None)


def _rcl_reads_as_non_string(text: str) -> bool:
    return not isinstance(rcl_scalar(text), str) or text == ""


class _Dumper(yaml.SafeDumper):
    """Safe dumper: quotes strings rcl would read as another type, lists in flow style."""

    def represent_list(self, data: list) -> yaml.SequenceNode:
        return self.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=True)

    def represent_str(self, data: str) -> yaml.ScalarNode:
        if _rcl_reads_as_non_string(data):
            return self.represent_scalar("tag:yaml.org,2002:str", data, style="'")
        return super().represent_str(data)


_Dumper.add_representer(list, _Dumper.represent_list)
_Dumper.add_representer(str, _Dumper.represent_str)


def _mark_key(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    return f"line {mark.line + 1}" if mark is not None else "<yaml>"


def _yaml_reason(exc: yaml.YAMLError) -> str:
    problem = getattr(exc, "problem", None)
    context = getattr(exc, "context", None)
    mark = getattr(exc, "problem_mark", None)
    text = problem or str(exc).splitlines()[0]
    if context and not isinstance(exc, yaml.constructor.ConstructorError):
        text = f"{text} ({context})"
    if mark is not None:
        text = f"{text}, column {mark.column + 1}"
    return text


#: parsed documents by (text, nulls): a sweep reads the same params file for every point
_PARSED: dict[tuple[str, bool], Any] = {}


def load_yaml(text: str, nulls: bool = False) -> Any:
    """Parse YAML text with the project's rules (``3e6`` float, no duplicate keys).

    ``nulls``: read ``null``/``~`` as null (shift programs) instead of as strings (rcl).
    Raises :class:`YamlError` with ``key="line N"``.  The same text parsed again is a
    deep copy of the first parse (PyYAML's pure-Python parser takes ~30 ms for a
    params file; a copy ~1 ms).
    """
    key = (text, nulls)
    hit = _PARSED.get(key)
    if hit is not None:
        return copy.deepcopy(hit)
    try:
        data = yaml.load(text, Loader=_DataLoader if nulls else _Loader)  # noqa: S506 - SafeLoaders
    except yaml.YAMLError as exc:
        prefix = "" if isinstance(exc, yaml.constructor.ConstructorError) else "YAML syntax error: "
        raise YamlError(_mark_key(exc), prefix + _yaml_reason(exc)) from None
    if isinstance(data, (dict, list)):
        if len(_PARSED) >= 64:
            _PARSED.clear()
        _PARSED[key] = copy.deepcopy(data)
    return data


def read_yaml_file(path: str | Path, error: type[Exception] = ConfigError, nulls: bool = False) -> Any:
    """Read and parse a YAML file; problems raise ``error(file, key, reason)``.

    ``nulls`` as in :func:`load_yaml`."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(str(path), "<file>", "file not found") from None
    except IsADirectoryError:
        raise error(str(path), "<file>", "is a directory, not a file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(str(path), "<file>", f"cannot read: {exc}") from None
    try:
        return load_yaml(text, nulls)
    except YamlError as exc:
        raise error(str(path), exc.key, exc.reason) from None


def parse_yaml_scalar(text: str) -> Any:
    """Parse one YAML value (as written after ``--set KEY=``); ``"3e6"`` -> ``3e6``."""
    return load_yaml(text)


# --------------------------------------------------------------------------- values

def _kind(value: Any) -> str | None:
    """ROS type name of a scalar, or None if it is not a ROS scalar."""
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    return None


def _ros_value_problem(value: Any) -> str | None:
    """Why ``value`` is not a ROS parameter value, or None if it is one."""
    if _kind(value) is not None:
        return None
    if value is None:
        return "empty value (null) is not a ROS parameter type"
    if isinstance(value, list):
        if not value:
            return "empty list: ROS cannot tell its element type"
        kinds = [_kind(v) for v in value]
        if None in kinds:
            bad = value[kinds.index(None)]
            return (f"list element {kinds.index(None)} is {type(bad).__name__} {bad!r}; "
                    "ROS lists hold only bool, int, float or str")
        if len(set(kinds)) > 1:
            hint = " (write 1.0, not 1, in a float list)" if set(kinds) == {"int", "float"} else ""
            return f"mixed list of {' and '.join(sorted(set(kinds)))}: ROS lists are homogeneous{hint}"
        return None
    return (f"{type(value).__name__} is not a ROS parameter type "
            "(bool, int, float, str or a homogeneous list of those)")


def _flatten(file: str, where: str, data: Mapping[Any, Any], prefix: str,
             out: dict[str, Any]) -> None:
    for key, value in data.items():
        if not isinstance(key, str):
            raise ConfigError(file, f"{where}.{prefix}{key}",
                              f"parameter names must be strings, got {type(key).__name__} {key!r}")
        name = prefix + key
        tokens = key.split(".")
        bad = next((t for t in tokens if not _PARAM_TOKEN.match(t)), None)
        if bad is not None:
            raise ConfigError(file, f"{where}.{name}",
                              "invalid parameter name (letters, digits, '_' and '.' separators)")
        if isinstance(value, dict):
            if not value:
                raise ConfigError(file, f"{where}.{name}", "empty mapping (rcl rejects it)")
            _flatten(file, where, value, name + ".", out)
            continue
        problem = _ros_value_problem(value)
        if problem is not None:
            raise ConfigError(file, f"{where}.{name}", problem)
        if name in out:
            raise ConfigError(file, f"{where}.{name}", "parameter given twice")
        out[name] = value


def _node_of(key: str) -> str | None:
    """Node name addressed by a top-level key, ``COMMON_KEY`` or None if not a known form."""
    if key == COMMON_KEY:
        return COMMON_KEY
    for lead in ("/**/", NAMESPACE + "/", ""):
        if key.startswith(lead) and key[len(lead):] in SECTION_NAMES:
            return key[len(lead):]
    return None


# --------------------------------------------------------------------------- ParamsFile

@dataclass
class ParamsFile:
    """Parameters of a params file, flattened to dotted names.

    ``common`` holds the ``/**`` parameters, ``nodes`` each node's own
    (merged from every form of its key).  :meth:`get` gives a node's effective
    parameters: its own override the common ones, which is what ROS does with
    the file :meth:`to_yaml` writes (``/**`` first).
    """

    path: str
    common: dict[str, Any] = field(default_factory=dict)
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)

    def get(self, node: str) -> dict[str, Any]:
        """Effective parameters of ``node`` (common merged under its own)."""
        if node not in SECTION_NAMES:
            raise ConfigError(self.path, node, f"unknown node (known: {', '.join(SECTION_NAMES)})")
        merged = dict(self.common)
        merged.update(self.nodes.get(node, {}))
        return merged

    def to_yaml(self) -> str:
        """An equivalent params file (``/**`` then ``/**/NAME`` sections)."""
        doc: dict[str, Any] = {}
        if self.common:
            doc[COMMON_KEY] = {PARAMS_KEY: _nest(self.common)}
        for node in SECTION_NAMES:
            if node in self.nodes:
                doc[f"/**/{node}"] = {PARAMS_KEY: _nest(self.nodes[node])}
        header = f"# Effective clutch_twin configuration (from {self.path})\n"
        body = yaml.dump(doc, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                         allow_unicode=True, width=100)
        return header + body

    def copy(self) -> ParamsFile:
        """A deep enough copy (values are immutable scalars or lists)."""
        def dup(d: Mapping[str, Any]) -> dict[str, Any]:
            return {k: list(v) if isinstance(v, list) else v for k, v in d.items()}
        return ParamsFile(self.path, dup(self.common), {n: dup(p) for n, p in self.nodes.items()})


def _nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted names back to nested mappings; flat if names clash ("a" and "a.b")."""
    tree: dict[str, Any] = {}
    for name, value in flat.items():
        parts = name.split(".")
        node = tree
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                return dict(flat)
            node = child
        if parts[-1] in node:
            return dict(flat)
        node[parts[-1]] = value
    return tree


def parse_params(data: Any, file: str = "<params>") -> ParamsFile:
    """Validate parsed params-file YAML ``data`` (see module doc)."""
    if data is None:
        raise ConfigError(file, "<top level>", "empty file; expected a mapping of node names")
    if not isinstance(data, dict):
        raise ConfigError(file, "<top level>",
                          f"expected a mapping of node names, got {type(data).__name__}")
    pf = ParamsFile(file)
    origin: dict[tuple[str, str], str] = {}
    for key, section in data.items():
        if not isinstance(key, str):
            raise ConfigError(file, str(key), "node names must be strings")
        node = _node_of(key)
        if node is None:
            raise ConfigError(file, key, (
                f"unknown node name (known: {', '.join(SECTION_NAMES)}; "
                f"written as NAME, /**/NAME, {NAMESPACE}/NAME, or /** for every node)"))
        if not isinstance(section, dict) or PARAMS_KEY not in section:
            raise ConfigError(file, key, f"missing {PARAMS_KEY} (expected '{key}: {{{PARAMS_KEY}: {{...}}}}')")
        extra = [k for k in section if k != PARAMS_KEY]
        if extra:
            raise ConfigError(file, f"{key}.{extra[0]}", f"unknown key; a node section holds only {PARAMS_KEY}")
        params = section[PARAMS_KEY]
        if not isinstance(params, dict):
            raise ConfigError(file, f"{key}.{PARAMS_KEY}",
                              f"expected a mapping of parameters, got {type(params).__name__}")
        flat: dict[str, Any] = {}
        _flatten(file, key, params, "", flat)
        target = pf.common if node == COMMON_KEY else pf.nodes.setdefault(node, {})
        for name, value in flat.items():
            first = origin.get((node, name))
            if first is not None:
                raise ConfigError(file, f"{key}.{name}", f"parameter already set under '{first}'")
            if node == COMMON_KEY:
                earlier = [origin[(n, name)] for n in pf.nodes if (n, name) in origin]
                if earlier:
                    raise ConfigError(file, f"{key}.{name}", (
                        f"also set in the earlier section '{earlier[0]}'; ROS lets a later "
                        f"{COMMON_KEY} win, so put the {COMMON_KEY} section first"))
            origin[(node, name)] = key
            target[name] = value
    return pf


def load_params_file(path: str | Path) -> ParamsFile:
    """Read and validate the ROS params file at ``path``."""
    return parse_params(read_yaml_file(path), str(path))


# --------------------------------------------------------------------------- --set

def _close(name: str, known: Sequence[str], n: int = 5) -> list[str]:
    close = difflib.get_close_matches(name, known, n=n, cutoff=0.6)
    if close:
        return close
    parts = name.rsplit(".", 1)
    same_section = [k for k in known if len(parts) == 2 and k.startswith(parts[0] + ".")]
    return sorted(same_section or known)[:n]


_TYPE_WORDS = {"bool": "true or false", "int": "an integer", "float": "a number", "str": "a string"}
_PLURAL = {"bool": "booleans", "int": "integers", "float": "numbers", "str": "strings"}


def _retype(value: Any, old: Any, raw: str) -> Any:
    """``value`` converted to the type of ``old``, or raise ValueError(reason)."""
    old_kind, new_kind = _kind(old), _kind(value)
    if old_kind == "str":
        return value if new_kind == "str" else raw
    if old_kind is not None:
        if old_kind == new_kind:
            return value
        if old_kind == "float" and new_kind == "int":
            return float(value)
        raise ValueError(f"expected {_TYPE_WORDS[old_kind]} (as in the file), got {value!r}")
    # list
    elem = _kind(old[0])
    if isinstance(value, list) and value:
        if elem == "float" and all(_kind(v) in ("int", "float") for v in value):
            return [float(v) for v in value]
        if all(_kind(v) == elem for v in value):
            return value
    raise ValueError(f"expected a list of {_PLURAL[elem]} (as in the file), got {value!r}")


def apply_overrides(pf: ParamsFile, overrides: Sequence[str]) -> ParamsFile:
    """Apply ``--set NODE.PARAM=VALUE`` overrides; returns a new :class:`ParamsFile`.

    ``VALUE`` is parsed as YAML (``3e6`` is a float; ``[1.0, 2.0]`` a list).
    The parameter must already exist for that node (own or common) and keep
    its type; an int is accepted for a float, and any text for a string.
    The override is stored as the node's own parameter.
    """
    out = pf.copy()
    for item in overrides:
        if "=" not in item:
            raise ConfigError(pf.path, "--set", f"expected NODE.PARAM=VALUE, got {item!r} (no '=')")
        target, raw = item.split("=", 1)
        target = target.strip()
        if "." not in target:
            raise ConfigError(pf.path, "--set", f"expected NODE.PARAM=VALUE, got {item!r} (no '.')")
        node, name = target.split(".", 1)
        if not node or not name or any(not _PARAM_TOKEN.match(t) for t in name.split(".")):
            raise ConfigError(pf.path, "--set", f"expected NODE.PARAM=VALUE, got {item!r}")
        if node not in SECTION_NAMES:
            raise ConfigError(pf.path, "--set", (
                f"unknown node {node!r} in {item!r} (known: {', '.join(SECTION_NAMES)})"))
        try:
            value = parse_yaml_scalar(raw.strip())
        except YamlError as exc:
            raise ConfigError(pf.path, target, f"cannot parse value {raw!r}: {exc.reason}") from None
        current = out.get(node)
        if name not in current:
            known = sorted(current)
            if not known:
                raise ConfigError(pf.path, target, f"unknown parameter: node {node} has no parameters in this file")
            raise ConfigError(pf.path, target,
                              f"unknown parameter {name!r} of {node}, known: {', '.join(_close(name, known))}")
        try:
            value = _retype(value, current[name], raw.strip())
        except ValueError as exc:
            raise ConfigError(pf.path, target, str(exc)) from None
        out.nodes.setdefault(node, {})[name] = value
    return out


# --------------------------------------------------------------------------- build

class _Mismatch(Exception):
    pass


def _describe(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin in (list, tuple, Sequence):
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        plural = {float: "numbers", int: "integers", bool: "booleans", str: "strings"}
        return f"a list of {plural.get(args[0], 'values')}" if args else "a list"
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any) -> Any:
    """``value`` checked against annotation ``tp`` (int -> float allowed)."""
    if tp is Any or tp is object:
        return value
    origin = typing.get_origin(tp)
    if origin is Union or origin is types.UnionType:
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        errors = []
        for arg in inner:
            try:
                return _coerce(value, arg)
            except _Mismatch as exc:
                errors.append(str(exc))
        raise _Mismatch(errors[0] if len(errors) == 1 else
                        f"expected {' or '.join(_describe(a) for a in inner)}, got {value!r}")
    if origin is typing.Literal:
        if value in typing.get_args(tp):
            return value
        raise _Mismatch(f"expected one of {', '.join(map(repr, typing.get_args(tp)))}, got {value!r}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise _Mismatch(f"expected a number, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _Mismatch(f"expected an integer, got {value!r}")
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise _Mismatch(f"expected true or false, got {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise _Mismatch(f"expected a string, got {value!r}")
    if origin in (list, tuple, Sequence) or tp in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise _Mismatch(f"expected {_describe(tp)}, got {value!r}")
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        if not args:
            return list(value)
        out = []
        for i, v in enumerate(value):
            try:
                out.append(_coerce(v, args[0]))
            except _Mismatch as exc:
                raise _Mismatch(f"element {i}: {exc}") from None
        return tuple(out) if origin is tuple or tp is tuple else out
    if isinstance(tp, type):
        if isinstance(value, tp):
            return value
        raise _Mismatch(f"expected {_describe(tp)}, got {value!r}")
    return value


#: resolved annotations per dataclass (typing.get_type_hints evaluates every annotation string
#: again on each call: ~0.2 ms per class, ~3.5 ms of a bench config's 10 ms)
_FIELD_TYPES: dict[type, dict[str, Any]] = {}


def _field_types(cls: type) -> dict[str, Any]:
    """Resolved annotations of dataclass ``cls`` (cached per class; do not modify the result)."""
    hit = _FIELD_TYPES.get(cls)
    if hit is None:
        hit = _FIELD_TYPES[cls] = _resolve_field_types(cls)
    return hit


def _resolve_field_types(cls: type) -> dict[str, Any]:
    """Resolved annotations of dataclass ``cls``; unresolvable ones fall back to the default's type."""
    try:
        return typing.get_type_hints(cls)
    except Exception:  # noqa: BLE001 - local names in string annotations
        pass
    module = sys.modules.get(cls.__module__)
    env = dict(vars(builtins))
    env.update(vars(module) if module else {})
    env.update({"typing": typing, "Any": Any})
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        tp = f.type
        if isinstance(tp, str):
            try:
                tp = eval(tp, env)  # noqa: S307 - annotations of our own dataclasses
            except Exception:  # noqa: BLE001
                default = _default_of(f)
                tp = Any if default is dataclasses.MISSING or default is None else type(default)
        out[f.name] = tp
    return out


def _default_of(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def build(cls: type[T], values: Mapping[str, Any], *, file: str | Path, prefix: str,
          allow_unknown: bool = False) -> T:
    """Build parameter dataclass ``cls`` from flat ``values`` and validate it.

    Keys map to fields by exact name; a field whose type is itself a dataclass
    takes every ``FIELD.*`` key (built recursively).  Missing keys take the
    field defaults.  Types are checked (an int is accepted for a float, a bool
    is not a number), then :func:`~clutch_twin.physics.params.check_bounds`.
    Errors raise :class:`ConfigError` with key ``"{prefix}.{key}"``; unknown
    keys are errors unless ``allow_unknown``.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"build() needs a dataclass, got {cls!r}")
    file = str(file)
    fields = [f for f in dataclasses.fields(cls) if f.init]
    hints = _field_types(cls)
    names = [f.name for f in fields]
    nested = {f.name for f in fields
              if isinstance(hints.get(f.name), type) and dataclasses.is_dataclass(hints[f.name])}
    kwargs: dict[str, Any] = {}
    for key in values:
        head = key.split(".", 1)[0]
        if key in names and head not in nested:
            continue
        if head in nested and "." in key:
            continue
        if not allow_unknown:
            close = difflib.get_close_matches(key, names, n=3, cutoff=0.6)
            known = ", ".join(close if close else names)
            raise ConfigError(file, _join(prefix, key),
                              f"unknown parameter ({'did you mean' if close else 'known'}: {known})")
    for f in fields:
        key = _join(prefix, f.name)
        if f.name in nested:
            kwargs[f.name] = build(hints[f.name], split_prefixed(values, f.name), file=file,
                                   prefix=key, allow_unknown=allow_unknown)
            continue
        if f.name not in values:
            if _default_of(f) is dataclasses.MISSING:
                raise ConfigError(file, key, "required parameter is missing")
            continue
        try:
            kwargs[f.name] = _coerce(values[f.name], hints.get(f.name, Any))
        except _Mismatch as exc:
            raise ConfigError(file, key, str(exc)) from None
    try:
        obj = cls(**kwargs)
        check_bounds(obj)
    except ParamError as exc:
        raise ConfigError(file, _join(prefix, exc.key), exc.reason) from None
    return obj


def split_prefixed(values: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """Every ``"{prefix}.NAME"`` entry of ``values`` as ``{NAME: value}``.

    ``split_prefixed({"k1.mu": 0.1, "k2.mu": 0.2}, "k1") == {"mu": 0.1}``.
    """
    lead = prefix.rstrip(".") + "."
    return {k[len(lead):]: v for k, v in values.items() if k.startswith(lead)}


def pack_names(pf: ParamsFile) -> list[str]:
    """The clutch packs, from the common parameter ``packs`` (``/**``)."""
    key = f"{COMMON_KEY}.packs"
    if "packs" not in pf.common:
        raise ConfigError(pf.path, key, (
            "missing: list the clutch packs as a common parameter "
            f"('{COMMON_KEY}: {{{PARAMS_KEY}: {{packs: [k1, ...]}}}}')"))
    packs = pf.common["packs"]
    if not isinstance(packs, list) or not all(isinstance(p, str) for p in packs):
        raise ConfigError(pf.path, key, f"expected a list of pack names, got {packs!r}")
    if not packs:
        raise ConfigError(pf.path, key, "needs at least one pack")
    for name in packs:
        if not _PACK_NAME.match(name):
            raise ConfigError(pf.path, key,
                              f"invalid pack name {name!r} (lower case letter, then [a-z0-9_])")
    dup = sorted({p for p in packs if packs.count(p) > 1})
    if dup:
        raise ConfigError(pf.path, key, f"pack listed twice: {', '.join(dup)}")
    return list(packs)
