"""One study point: a deterministic in-process run with overrides, executed in a worker.

A point's overrides are ``KEY=VALUE`` strings: ``NODE.PARAM`` keys override the
bench params file (:func:`~clutch_twin.bench.config_model.load_bench_config`),
``program.PATH`` keys the program (:mod:`clutch_twin.programs.overrides`).
Workers get file *paths*: on a cluster, config, program, drive and measured
bags must be readable at the same path on every worker (a shared filesystem).
The worker functions never raise: a failed point comes back as
``{"status": "error", "error": "..."}`` so the others go on.
"""
from __future__ import annotations

import shutil
import tempfile
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np


@dataclass(frozen=True)
class RunSpec:
    """What every point of a study shares (paths, fixed overrides, seed, drive traces)."""

    config: str
    program: str
    fixed: tuple[str, ...] = ()
    seed: int = 0
    max_duration: float = 3600.0
    drive_from: str | None = None
    drive_topics: tuple[str, ...] = ()


@dataclass(frozen=True)
class CompareTask:
    """What a fit point compares its run with: the measured bag, a spec file, an alignment."""

    measured: str
    spec: str | None = None
    align: str | None = None
    topics: tuple[str, ...] | None = field(default=None)


def resolve_paths(spec: RunSpec) -> RunSpec:
    """``spec`` with absolute paths, for workers whose working directory is not ours."""
    from dataclasses import replace

    def absolute(p: str | None) -> str | None:
        return str(Path(p).resolve()) if p else p
    return replace(spec, config=absolute(spec.config), program=absolute(spec.program),
                   drive_from=absolute(spec.drive_from))


def prepare(spec: RunSpec, overrides: Sequence[str] = (), *, with_drive: bool = True) -> tuple[Any, Any, Any]:
    """Validated ``(BenchConfig, Program, DriveTraces | None)`` of one point.

    Raises ConfigError / ProgramError / ParamError / BagError naming file, key and reason.
    """
    from ..bench.config_model import load_bench_config
    from ..programs.overrides import load_program_overridden, split_overrides
    params, program = split_overrides(list(spec.fixed) + list(overrides))
    cfg = load_bench_config(spec.config, params)
    prog = load_program_overridden(spec.program, cfg.packs, program)
    drive = None
    if spec.drive_from and with_drive:
        from ..bench.drive import load_drive
        drive = load_drive(spec.drive_from, list(spec.drive_topics), cfg.packs)
    return cfg, prog, drive


#: simulated seconds of the warm-up run at most (s); a longer program stops there
WARM_DURATION = 10.0
#: (config, program) pairs this process has already run once (see :func:`warm`)
_WARM: set[tuple[str, str]] = set()


def warm(spec: RunSpec) -> None:
    """Run ``spec``'s program once without overrides, so this process is ready for points.

    The first run of a process imports the runner and numba, initialises numba's
    targets and loads the compiled kernels from the disk cache (about 0.5 s on
    this machine, against ~25 ms for a warm point).  Done once per process and
    ``(config, program)``, at most :data:`WARM_DURATION` simulated; a process forked
    after it inherits the warm state.
    Never raises: a bad spec is reported by the validation and the points.
    """
    key = (spec.config, spec.program)
    if key in _WARM:
        return
    _WARM.add(key)
    try:
        from ..bench.runner import run_program
        cfg, prog, drive = prepare(spec)
        run_program(cfg, prog, None, seed=spec.seed, max_duration=min(spec.max_duration, WARM_DURATION),
                    drive=drive, study=True)
    except Exception:  # noqa: BLE001 - the points report what is wrong
        pass


def _error(index: int, exc: BaseException) -> dict[str, Any]:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return {"index": index, "status": "error", "error": f"{type(exc).__name__}: {text}",
            "traceback": traceback.format_exc(limit=8)}


def run_point(spec: RunSpec, index: int, overrides: Sequence[str], bag: str | None = None) -> dict[str, Any]:
    """Run one point (optionally into ``bag``); the runner's summary dict, or an error dict."""
    try:
        from ..bench.runner import run_program
        cfg, prog, drive = prepare(spec, overrides)
        res = run_program(cfg, prog, bag, seed=spec.seed, max_duration=spec.max_duration, drive=drive,
                          study=True)
        out = res.as_dict()
        out["index"] = index
        return out
    except Exception as exc:  # noqa: BLE001 - a failed point is recorded, the study goes on
        return _error(index, exc)


def compare_point(spec: RunSpec, index: int, overrides: Sequence[str], cmp: CompareTask,
                  keep: str | None = None) -> dict[str, Any]:
    """Run one point into a temporary bag and compare it with the measured bag.

    Returns, per compared signal, the common grid ``t`` (reference time base),
    the measured values ``ref`` and the twin's ``cand`` (float lists), the
    compare verdict, and the run's status; ``keep``: move the bag there.
    Only these arrays travel back to the client, never the bag.
    """
    try:
        from ..bag.compare import compare_bags, load_spec
        from ..bench.runner import run_program
        cfg, prog, drive = prepare(spec, overrides)
        cspec = load_spec(cmp.spec) if cmp.spec else None
        tmp = Path(tempfile.mkdtemp(prefix="clutch_twin_fit_"))
        try:
            bag = tmp / "twin"
            res = run_program(cfg, prog, bag, seed=spec.seed, max_duration=spec.max_duration, drive=drive,
                              study=True)
            result = compare_bags(cmp.measured, bag, cspec, align=cmp.align, topics=cmp.topics)
            if keep is not None:
                shutil.move(str(bag), keep)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return {"index": index, "status": res.status, "reason": res.reason, "passed": result.passed,
                "offset": result.offset,
                "signals": signal_arrays(result), "clutch": clutch_checks(result)}
    except Exception as exc:  # noqa: BLE001 - the fit decides what a failed run means
        return _error(index, exc)


def signal_arrays(result: Any) -> dict[str, dict[str, Any]]:
    """Per compared signal of a CompareResult: grid, measured and twin values, tolerance scale."""
    out = {}
    for s in result.signals:
        tol = s.spec.tolerance
        out[s.spec.name] = {"t": np.asarray(s.t).tolist(), "ref": np.asarray(s.ref).tolist(),
                            "cand": np.asarray(s.cand).tolist(), "nrmse": s.metrics.nrmse,
                            "passed": s.passed,
                            "tolerance": {"nrmse": tol.nrmse, "rmse": tol.rmse, "max_abs": tol.max_abs}}
    return out


def clutch_checks(result: Any) -> dict[str, dict[str, Any]]:
    """The checked clutch metrics of a CompareResult: ``pack.metric`` -> difference and limit."""
    out = {}
    for p in result.packs:
        for m in p.metrics:
            if m.check is None:
                continue
            relative = m.name in ("friction_work", "peak_power")
            out[f"{p.pack}.{m.name}"] = {"diff": m.rel_diff if relative else m.diff,
                                         "limit": m.check.limit, "both_missing": m.ref is None and m.cand is None,
                                         "passed": m.passed}
    return out
