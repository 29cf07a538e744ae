"""Model expressions written once as Python source, inlined or evaluated.

An element or friction law states each of its equations once, as a short Python
expression over *symbols* (``u``, ``wr``, ``fn`` ...) and *constants* (its
parameters).  The driveline's code generator inlines the text into its per-mode
stepper (constants become literals, symbols become the stepper's variables); the
interpreted slow path compiles the same text into a function.  Names available in
every expression: ``abs``, ``min``, ``max``, ``exp``, ``sqrt``, ``tanh``, ``copysign``.
"""
from __future__ import annotations

import math
import re
from typing import Any, Callable, Mapping, Sequence

#: functions every expression may call (also in the generated stepper's namespace)
BUILTINS: dict[str, Any] = {"abs": abs, "min": min, "max": max, "exp": math.exp,
                            "sqrt": math.sqrt, "tanh": math.tanh, "copysign": math.copysign}

_IDENT = re.compile(r"(?<![\w.])([A-Za-z_][A-Za-z0-9_]*)")


def names_in(expr: str) -> set[str]:
    """Identifiers an expression uses (attribute names after a dot excluded)."""
    return set(_IDENT.findall(expr))


def substitute(expr: str, mapping: Mapping[str, str]) -> str:
    """``expr`` with every identifier in ``mapping`` replaced by its text."""
    return _IDENT.sub(lambda m: mapping.get(m.group(1), m.group(1)), expr)


def literal(value: float) -> str:
    """A float as source text that reads back to the same value (parenthesised if negative)."""
    text = repr(float(value))
    return f"({text})" if text.startswith("-") or "inf" in text or "nan" in text else text


def compile_expr(expr: str, symbols: Sequence[str], constants: Mapping[str, Any]) -> Callable[..., float]:
    """``expr`` as a function of ``symbols`` (positional), constants bound (the slow path)."""
    ns = dict(BUILTINS)
    ns.update(constants)
    text = f"lambda {', '.join(symbols)}: ({expr})"
    code = _CODE.get(text)
    if code is None:
        if len(_CODE) > 1024:
            _CODE.clear()
        code = _CODE[text] = compile(text, "<expr>", "eval")
    return eval(code, ns)  # noqa: S307 - our own model text


#: compiled lambda texts of :func:`compile_expr`
_CODE: dict[str, Any] = {}


def inline(expr: str, symbols: Mapping[str, str], constants: Mapping[str, Any], prefix: str,
           ns: dict[str, Any]) -> str:
    """``expr`` for the generated code: symbols renamed, float constants as literals,
    other constants (callables) put into ``ns`` as ``{prefix}{name}``."""
    mapping = dict(symbols)
    for name, value in constants.items():
        if name in mapping:
            continue
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            mapping[name] = literal(value)
        else:
            ns[prefix + name] = value
            mapping[name] = prefix + name
    return "(" + substitute(expr, mapping) + ")"
