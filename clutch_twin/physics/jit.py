"""Optional numba kernels of the driveline's per-mode steppers (issue 14 item 4).

:mod:`.codegen` writes one plain-Python Heun stepper per mode combination.  When
the environment variable ``CLUTCH_TWIN_JIT`` is ``1`` (or ``numba``) and numba is
installed, :func:`compiled_advance` turns that same source into a numba
``@njit(cache=True)`` kernel:

* the state lists (``self.phi``, ``self.w``, ``self.work``, the inputs) are packed
  into one float64 array ``S`` (the candidate step of an event into ``out``); the
  wrapper copies them in and writes them back in place, so the driveline's lists
  stay the one state every other caller reads;
* integer exponents become float ones (libm ``pow``, as CPython evaluates them);
* every float literal becomes ``C[i]`` of a constants array, so networks that
  differ only in parameter values (a sweep) share one kernel skeleton, compiled
  once and cached on disk (``CLUTCH_TWIN_JIT_CACHE``, default
  ``~/.cache/clutch_twin/jit``; a file per skeleton, named by its hash).

The arithmetic is the generated Python's, operation for operation (IEEE float64,
no fast-math), so results are identical to the pure-Python path
(test/test_jit_driveline.py compares whole runs bit for bit).  A mode whose
source calls Python objects (a callable input, a table-valued constant) keeps the
pure-Python stepper.  The same skeletons, as numba ``cfunc`` pointers, are the
driveline part of the in-process bench's compiled period loop
(:mod:`clutch_twin.bench.compiled`), which runs with ``CLUTCH_TWIN_JIT=1`` and, when
the variable is unset, in the points of a study (:func:`loop_enabled`); where it runs,
the periods it leaves to Python use the pure-Python steppers.  ``0``: pure Python,
numba never imported.
"""
from __future__ import annotations

import hashlib
import importlib.util
import keyword
import os
import re
import sys
import warnings
from pathlib import Path
from typing import Any, Callable

#: float literals of the generated source (``2.0``, ``0.0166``, ``1e-09``; not ``p0``, ``phi[0]``)
_FLOAT = re.compile(r"(?<![\w.])(\d+\.\d*(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)")
#: ``** 2``-style integer exponents
_INT_POWER = re.compile(r"\*\*\s*(\d+)(?![\w.])")
#: names the kernel may use besides its own variables
_ALLOWED = {"abs", "min", "max", "exp", "sqrt", "tanh", "copysign", "math"}
_PROLOGUE = "    phi = self.phi; w = self.w; work = self.work; u = self._inputs; out = self._scratch"
_HEADER = ("import math\nfrom math import exp, sqrt, tanh, copysign\nimport numba\n\n\n"
           "@numba.njit(cache=True, nogil=True)\n")

#: the one signature compiled: (t0, h, nmax, check, detect, S, out, C)
SIGNATURE = ("UniTuple(int64, 2)(float64, float64, int64, boolean, boolean, "
             "float64[::1], float64[::1], float64[::1])")

_KERNELS: dict[str, Any] = {}
#: why the last mode could not be compiled (kept on the pure-Python stepper), or None
LAST_ERROR: str | None = None
#: modes given a compiled stepper in this process (for tests and benchmarks)
COMPILED_MODES = 0


#: ``CLUTCH_TWIN_JIT`` values that switch every compiled kernel off
OFF = ("0", "no", "false", "off")
#: values that switch the driveline's kernels on too
ALL = ("1", "numba", "true", "yes", "all")


def setting() -> str:
    """``CLUTCH_TWIN_JIT``, the one switch of the compiled kernels: ``off`` (``0``: pure
    Python and numpy, numba never imported), ``auto`` (unset: the kernels that pay for their
    compile: the plate stack's step, and the compiled period loop in the points of a study),
    ``all`` (``1``: the compiled period loop in every run, and the driveline modes' steppers
    where it does not apply)."""
    value = os.environ.get("CLUTCH_TWIN_JIT", "").strip().lower()
    if value in OFF:
        return "off"
    return "all" if value in ALL else "auto"


def enabled() -> bool:
    """True when ``CLUTCH_TWIN_JIT`` asks for the driveline's kernels and numba imports."""
    if setting() != "all":
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def loop_enabled(study: bool = False) -> bool:
    """True when the in-process bench's compiled period loop (:mod:`clutch_twin.bench.compiled`)
    may run: ``CLUTCH_TWIN_JIT=1``, or unset for the points of a study (sweep, fit: their
    runs share the kernels, so the one-off compile pays) -- and numba imports."""
    s = setting()
    if s == "off" or (s == "auto" and not study):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def cache_dir() -> Path:
    d = os.environ.get("CLUTCH_TWIN_JIT_CACHE")
    return Path(d) if d else Path.home() / ".cache" / "clutch_twin" / "jit"


_SKELETONS: dict[tuple[str, int, int], tuple[str, list[float]] | None] = {}


def skeleton(src: str, n: int, nf: int) -> tuple[str, list[float]] | None:
    """:func:`_skeleton`, remembered per source (a study's runs regenerate the same modes)."""
    k = (src, n, nf)
    if k not in _SKELETONS:
        if len(_SKELETONS) > 512:
            _SKELETONS.clear()
        _SKELETONS[k] = _skeleton(src, n, nf)
    return _SKELETONS[k]


def _skeleton(src: str, n: int, nf: int) -> tuple[str, list[float]] | None:
    """The ``advance`` function of a generated mode source (``n`` nodes, ``nf``
    friction elements) as a kernel skeleton and its constants; None when the source
    needs Python objects.  The kernel reads and writes one packed state array
    ``S = phi + w + work + inputs`` (float literals become ``C[i]``)."""
    head, sep, _ = src.partition("\ndef sample(")
    if not sep or _PROLOGUE not in head:
        return None
    body = head.replace("def advance(t0, h, nmax, check, detect):",
                        "def advance(t0, h, nmax, check, detect, S, out, C):", 1)
    body = body.replace(_PROLOGUE + "\n", "", 1)
    # an integer exponent as CPython evaluates it: libm pow with a float exponent (numba
    # would multiply out ``x ** 3``, rounding differently)
    body = _INT_POWER.sub(lambda m: f"** {m.group(1)}.0", body)
    consts: list[float] = []

    def lit(m: re.Match[str]) -> str:
        consts.append(float(m.group(1)))
        return f"C[{len(consts) - 1}]"
    body = _FLOAT.sub(lit, body)
    offset = {"phi": 0, "w": n, "work": 2 * n, "u": 2 * n + nf}
    body = re.sub(r"(?<![\w.])(phi|w|work|u)\[(\d+)\]",
                  lambda m: f"S[{offset[m.group(1)] + int(m.group(2))}]", body)
    names = set(re.findall(r"(?<![\w.])([A-Za-z_]\w*)\s*\(", body)) - {"advance"} - set(keyword.kwlist)
    if names - _ALLOWED or re.search(r"(?<![\w.])(?:f\d+|e\d+_\w+|self|phi|w|work|u)\b", body):
        return None
    return body, consts


def load_module(text: str, prefix: str) -> Any:
    """Import numba module source ``text`` from the kernel cache (one file per text, named
    ``<prefix>_<hash>.py``; numba's disk cache beside it)."""
    digest = hashlib.sha1(text.encode()).hexdigest()[:20]
    d = cache_dir()
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{prefix}_{digest}.py"
    if not path.exists() or path.read_text() != text:
        tmp = d / f".{path.name}.{os.getpid()}.tmp"
        tmp.write_text(text)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(f"clutch_twin_jit_{digest}", path)  # (the name numba's cache records)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    sys.modules[spec.name] = mod          # numba's disk cache re-imports the module by name
    spec.loader.exec_module(mod)
    return mod


def _load(body: str) -> Any:
    """The compiled kernel of ``body`` (one module file per skeleton, numba's disk cache beside it)."""
    kern = _KERNELS.get(body)
    if kern is not None:
        return kern
    kern = load_module(_HEADER + body + "\n", "mode").advance
    kern.compile(SIGNATURE)               # now (or from the cache), not at the first step
    _KERNELS[body] = kern
    return kern


def compiled_advance(dl: Any, src: str) -> Callable[..., tuple[int, int]] | None:
    """A drop-in ``advance(t0, h, nmax, check, detect)`` for driveline ``dl`` running the
    numba kernel of mode source ``src``; None when the mode cannot be compiled."""
    n, nf = len(dl.phi), len(dl.work)
    sk = skeleton(src, n, nf)
    if sk is None:
        return None
    body, consts = sk
    global COMPILED_MODES, LAST_ERROR
    import numpy as np
    try:
        kern = _load(body)
    except Exception as exc:  # noqa: BLE001 - any numba or cache failure: the Python stepper
        if LAST_ERROR is None:
            warnings.warn(f"CLUTCH_TWIN_JIT: a driveline mode stays pure Python ({exc})", stacklevel=2)
        LAST_ERROR = f"{type(exc).__name__}: {exc}"
        return None
    COMPILED_MODES += 1
    C = np.array(consts, dtype=np.float64)
    array = np.array
    f64 = np.float64
    n2, n3 = 2 * n, 2 * n + nf
    a_out = np.zeros(len(dl._scratch))

    def advance(t0: float, h: float, nmax: int, check: bool, detect: bool) -> tuple[int, int]:
        phi, w, work = dl.phi, dl.w, dl.work
        S = array(phi + w + work + dl._inputs, f64)
        k, event = kern(t0, h, nmax, check, detect, S, a_out, C)
        v = S.tolist()
        phi[:] = v[:n]
        w[:] = v[n:n2]
        work[:] = v[n2:n3]
        if event == 2:
            dl._scratch[:] = a_out.tolist()
        return k, event
    return advance
