"""The friction-element base: the stick/slip machine's interface, written once.

A friction element sits between flange ``a`` (an inertia, or the ground for a
brake) and flange ``b`` (an inertia, reached through an ideal gear ``ratio``:
``w_flange_b = ratio * w_b``).  Its slip is ``wr = ratio*w_b - w_a`` (MSL sign).
The driveline (:mod:`clutch_twin.physics.modes`) runs the stick/slip machine for
every element alike -- modes forward ``+1``, backward ``-1``, stuck ``0``, free
``2`` (MSL codes) -- and asks the element only for these expressions (Python
source, :mod:`clutch_twin.physics.expr`), each written once as a class attribute:

``FN``       normal force [N] from ``u`` (the bound device input), ``wa``, ``wb``
             (flange speeds [rad/s]), ``wr`` and ``t`` [s]; ``fn <= 0`` frees it;
``MU``       coefficient from ``wr`` and ``fn``; default: the element's friction law;
``TORQUE``   sliding torque magnitude [N·m] from ``fn`` and ``mu``;
``CAPACITY`` static capacity [N·m] from ``fn`` and ``mu0`` (``MU`` at ``wr = 0``);
``DRAG``     extra torque [N·m] from ``wr`` while not stuck (``None``: none), with
             the sign of the slip (acts like the friction torque).

Names in the expressions other than the symbols are the element's
:meth:`FrictionElement.constants` (its parameters).  The code generator inlines
them into the per-mode stepper; :meth:`FrictionElement.slow` evaluates the same
text.  Sliding torque: ``tau = sign(wr) * TORQUE + DRAG``; it acts on ``b`` with
``-ratio*tau`` and on ``a`` with ``+tau``.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable, ClassVar, Mapping

from ..expr import compile_expr, names_in
from ..friction import FrictionLaw

#: symbols of each expression (the slow path's argument order)
SYMBOLS: dict[str, tuple[str, ...]] = {
    "FN": ("u", "wa", "wb", "wr", "t"),
    "MU": ("wr", "fn"),
    "TORQUE": ("fn", "mu"),
    "CAPACITY": ("fn", "mu0"),
    "DRAG": ("wr",),
}


class ElementError(ValueError):
    """An element's parameters or connections are wrong: ``key`` is relative to the element."""

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason


@dataclasses.dataclass
class SlowPath:
    """The element's expressions compiled for the interpreted path."""
    fn: Callable[[float, float, float, float, float], float]
    mu: Callable[[float, float], float]
    torque: Callable[[float, float], float]
    capacity: Callable[[float, float], float]
    drag: Callable[[float], float] | None


class FrictionElement:
    """Base of every friction element type (one module per type, registered by ``type:``).

    Subclasses set ``type_name`` (the params file's ``type:``), ``Params`` (a
    :func:`~clutch_twin.physics.params.param` dataclass of the element's keys),
    ``grounded`` (True: one flange ``at:`` to ground, a brake), ``input`` (the
    device input channel it takes by default, or None: no input, e.g. a
    centrifugal clutch whose ``FN`` uses its own speed), the expressions above,
    and :meth:`constants` / :meth:`law`.
    """

    type_name: ClassVar[str] = ""
    Params: ClassVar[type]
    grounded: ClassVar[bool] = False
    input: ClassVar[str | None] = "clamp_force"
    truth_joint: ClassVar[bool] = True
    #: nested parameter sections (params-file ``<name>.<section>.*``) -> param dataclass;
    #: passed to the constructor as keyword arguments
    Sections: ClassVar[dict[str, type]] = {}

    FN: ClassVar[str] = "u"
    MU: ClassVar[str | None] = None
    TORQUE: ClassVar[str] = "cgeo * fn * mu"
    CAPACITY: ClassVar[str] = "peak * cgeo * fn * mu0"
    DRAG: ClassVar[str | None] = None

    def __init__(self, name: str, params: Any, a: str | None, b: str, ratio: float = 1.0) -> None:
        self.name = name
        self.params = params
        self.flange_a = a            # inertia name of flange a (None: ground)
        self.flange_b = b            # inertia name of flange b
        self.rb = float(ratio)       # w_flange_b = rb * w_b
        if self.rb == 0.0:
            raise ElementError("ratio", "must be non-zero")
        # set by the netlist:
        self.a = -1                  # node index of flange a (-1: ground)
        self.b = -1                  # node index of flange b
        self.input_index: int | None = None
        self.mode = 2                # FREE
        self._law = self.law()
        self._consts = self._collect_constants()
        self._slow: SlowPath | None = None

    # ------------------------------------------------------------ to provide
    def constants(self) -> dict[str, Any]:
        """Names the expressions use (floats are inlined as literals; callables called)."""
        return {}

    def law(self) -> FrictionLaw | None:
        """The friction law behind the default ``MU`` (None if ``MU`` is given)."""
        return None

    # ------------------------------------------------------------ derived
    def _collect_constants(self) -> dict[str, Any]:
        consts = dict(self.constants())
        reserved = set().union(*SYMBOLS.values()) | {"mu0"}
        if reserved & set(consts):
            raise TypeError(f"{type(self).__name__}: constants {sorted(reserved & set(consts))} "
                            "use symbol names")
        if self.MU is None:
            if self._law is None:
                raise TypeError(f"{type(self).__name__}: give MU or a law()")
            _, law_consts = self._law.expr()
            clash = set(law_consts) & set(consts)
            if clash:
                raise TypeError(f"{type(self).__name__}: law constants {sorted(clash)} clash")
            consts.update(law_consts)
        return consts

    def expression(self, which: str) -> str | None:
        """Source text of ``FN``, ``MU``, ``TORQUE``, ``CAPACITY`` or ``DRAG``."""
        if which == "MU" and self.MU is None:
            return self._law.expr()[0]
        return getattr(self, which)

    @property
    def consts(self) -> dict[str, Any]:
        return self._consts

    def uses(self, which: str, *symbols: str) -> bool:
        """Whether expression ``which`` uses any of ``symbols``."""
        src = self.expression(which)
        return src is not None and bool(names_in(src) & set(symbols))

    @property
    def fn_is_state(self) -> bool:
        """True if the normal force depends on the element's state (speed, slip) or time."""
        return self.uses("FN", "wa", "wb", "wr", "t")

    @property
    def slow(self) -> SlowPath:
        """The same expressions compiled for the interpreted path."""
        if self._slow is None:
            c = self._consts
            drag = self.expression("DRAG")
            self._slow = SlowPath(
                compile_expr(self.expression("FN"), SYMBOLS["FN"], c),
                compile_expr(self.expression("MU"), SYMBOLS["MU"], c),
                compile_expr(self.expression("TORQUE"), SYMBOLS["TORQUE"], c),
                compile_expr(self.expression("CAPACITY"), SYMBOLS["CAPACITY"], c),
                compile_expr(drag, SYMBOLS["DRAG"], c) if drag else None)
        return self._slow

    # ------------------------------------------------------------ evaluation
    def fn_value(self, u: float, wa: float, wb: float, t: float) -> float:
        """Normal force [N] (slow path)."""
        return self.slow.fn(u, wa, wb, wb - wa, t)

    def sliding_torque(self, fn: float, wr: float) -> float:
        """Friction torque magnitude [N·m] while sliding at slip ``wr`` (slow path)."""
        s = self.slow
        return s.torque(fn, s.mu(wr, fn))

    def capacity(self, fn: float) -> float:
        """Static capacity [N·m] at normal force ``fn`` (slow path)."""
        s = self.slow
        return s.capacity(fn, s.mu(0.0, fn))

    def drag(self, wr: float) -> float:
        """Drag torque [N·m] while not stuck (slow path)."""
        d = self.slow.drag
        return d(wr) if d is not None else 0.0

    def after_period(self, period: float, friction_power: float) -> None:
        """Hook after each device period [s] with the mean friction power [W] (e.g. plate
        temperatures); default: nothing."""

    def describe(self) -> str:
        """One line for ``clutch-twin info`` (parameters)."""
        if dataclasses.is_dataclass(self.params):
            return ", ".join(f"{f.name}={getattr(self.params, f.name)!r}"
                             for f in dataclasses.fields(self.params) if f.metadata)
        return ""


def params_mapping(obj: Any) -> Mapping[str, Any]:
    """A dataclass as a plain mapping of its fields."""
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
