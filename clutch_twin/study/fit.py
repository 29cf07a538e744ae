"""``clutch-twin fit``: fit free parameters so that the twin's run matches a measured bag.

The residual vector measures the misfit in units of the compare spec's
tolerances, so that "fitted" and "within tolerance" mean the same thing: per
compared signal, the twin minus the measurement on the measured bag's grid
(after the compare's time base and alignment, exactly as ``clutch-twin compare``
sees them) divided by the signal's tolerance scale (NRMSE limit x measured
range, else its RMSE or max-abs limit, else the range) and by
``sqrt(samples)``; per checked clutch metric (lock-up time, slip duration,
friction work, ...) its difference over its limit.  The cost is half the sum of
squares of those ratios.  :func:`scipy.optimize.least_squares` (dogbox:
rectangular trust regions, which step off a bound freely) moves the free parameters, normalised to ``[0, 1]`` over their ``LO:HI`` bounds; the
Jacobian is by forward differences (``--fd-step``, a fraction of each range)
whose columns run in parallel on the sweep backend (process pool or Dask).

A free key is any numeric override: ``NODE.PARAM`` (bench params file) or
``program.PATH`` (program value).  Outputs in ``--out DIR``:

* ``fit.json``: fitted values, 1-sigma uncertainty from the Jacobian
  (``s^2 (J^T J)^-1``, ``s^2`` = residual variance; samples of a trace are
  correlated, so treat it as a lower bound), correlations, runs used, NRMSE per
  signal before and after;
* ``fitted_params.yaml``: the ``--config`` file with the fixed ``--set`` and the
  fitted values written in: a complete params file to pass as ``--config``;
* ``fitted.args``: the fitted values as ``--set KEY=VALUE`` lines;
* ``twin_before``/``twin_after`` bags and ``report_before``/``report_after``
  compare reports; ``fit.md`` the before/after table.

Exit codes: 0 the fitted twin is within the compare tolerances, 1 it is not
(or a run failed), 2 bad input (bounds, keys, bags, spec).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..bag.writer import BagError
from ..config import ConfigError, LocatedError, parse_yaml_scalar
from ..physics.params import ParamError
from ..progress import progress
from .backends import Backend, ProcessBackend, forks, open_backend
from .designs import fmt_value, parse_axis
from .task import (CompareTask, RunSpec, clutch_checks, compare_point, prepare, resolve_paths, warm,
                   signal_arrays)


class FitError(RuntimeError):
    """A run the fit needed failed (the message names the point and its error)."""


@dataclass(frozen=True)
class Free:
    """A free parameter: override ``key``, bounds ``lo`` < ``hi``, start value ``x0``."""

    key: str
    lo: float
    hi: float
    x0: float

    def to_unit(self, x: float) -> float:
        return (x - self.lo) / (self.hi - self.lo)

    def from_unit(self, u: float) -> float:
        return self.lo + u * (self.hi - self.lo)


def _start_value(spec: RunSpec, key: str) -> Any:
    """The value ``key`` has in the study before fitting (fixed --set, file, or declared default)."""
    for item in reversed(spec.fixed):
        k, _, v = item.partition("=")
        if k.strip() == key:
            return parse_yaml_scalar(v.strip())
    if key.startswith("program."):
        from ..programs.overrides import read_program_value
        return read_program_value(spec.program, key)
    from ..bench.config_model import load_bench_config, schema_default
    from ..programs.overrides import split_overrides
    cfg = load_bench_config(spec.config, split_overrides(spec.fixed)[0])
    node, _, name = key.partition(".")
    own = cfg.params.get(node)
    if name in own:
        return own[name]
    known, default = schema_default(node, name, cfg.packs)
    if not known:
        raise ConfigError(spec.config, key, "unknown parameter")
    return default


def parse_frees(spec: RunSpec, items: Sequence[str]) -> list[Free]:
    """Validate ``--free KEY=LO:HI`` items: syntax, known numeric key, both bounds valid."""
    frees: list[Free] = []
    seen: set[str] = set()
    for item in items:
        a = parse_axis(item, "--free", ranges_only=True)
        if a.key in seen:
            raise ConfigError("--free", item, "the same key is free twice")
        seen.add(a.key)
        assert a.lo is not None and a.hi is not None
        for bound in (a.lo, a.hi):
            try:
                prepare(spec, [f"{a.key}={fmt_value(bound)}"], with_drive=False)
            except (LocatedError, ParamError) as exc:
                raise ConfigError("--free", item, f"bound {bound:g} is not a valid value: {exc}") from None
        try:
            v = _start_value(spec, a.key)
        except LocatedError as exc:
            raise ConfigError("--free", item, str(exc)) from None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError("--free", item, f"{a.key} is not numeric (its value is {v!r})")
        x0 = min(max(float(v), a.lo), a.hi)
        frees.append(Free(a.key, a.lo, a.hi, x0))
    return frees


#: residual of a clutch metric the twin lacks (e.g. no lock-up) while the measurement has it [tolerances]
MISSING_METRIC = 10.0


@dataclass
class _Signal:
    t: np.ndarray
    ref: np.ndarray
    weight: float  # 1 / (tolerance scale * sqrt(samples))


def tolerance_scale(ref: np.ndarray, tol: dict[str, Any]) -> float:
    """The error that counts as one tolerance for a signal: NRMSE limit x range, else RMSE, else
    max-abs limit, else the measured range (then the residual is the plain NRMSE)."""
    rng = float(np.ptp(ref)) if ref.size else 0.0
    rng = rng if rng > 0.0 else float(np.max(np.abs(ref), initial=0.0)) or 1.0
    if tol.get("nrmse"):
        return rng * float(tol["nrmse"])
    for k in ("rmse", "max_abs"):
        if tol.get(k):
            return float(tol[k])
    return rng


@dataclass
class Objective:
    """Residuals of the twin against the measured bag, evaluated on a backend (with a cache)."""

    spec: RunSpec
    frees: list[Free]
    cmp: CompareTask
    backend: Backend
    max_runs: int
    bar: Any = None
    only: tuple[str, ...] | None = None  # fit on these compare signals (None: all)
    runs: int = 0
    signals: dict[str, _Signal] = field(default_factory=dict)
    metrics: list[str] = field(default_factory=list)
    cache: dict[tuple[float, ...], np.ndarray] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)

    def overrides(self, u: Sequence[float]) -> list[str]:
        return [f"{f.key}={fmt_value(f.from_unit(float(x)))}" for f, x in zip(self.frees, u)]

    def set_reference(self, result: dict[str, Any]) -> None:
        """Fix the residual grid and weights from one compare result (the start run's)."""
        names = list(result["signals"])
        for name in self.only or ():
            if name not in names:
                raise ConfigError("--fit-signals", name, f"not a compared signal ({', '.join(names)})")
        for name, s in result["signals"].items():
            if self.only is not None and name not in self.only:
                continue
            t, ref = np.asarray(s["t"], float), np.asarray(s["ref"], float)
            ok = np.isfinite(ref)
            t, ref = t[ok], ref[ok]
            scale = tolerance_scale(ref, s.get("tolerance", {}))
            self.signals[name] = _Signal(t, ref, 1.0 / (scale * math.sqrt(max(1, ref.size))))
        self.metrics = sorted(k for k, m in result.get("clutch", {}).items() if not m["both_missing"])

    def residual(self, result: dict[str, Any]) -> np.ndarray:
        parts = []
        for name, s in self.signals.items():
            got = result["signals"].get(name)
            if got is None:
                raise FitError(f"signal {name!r} missing from a run's comparison")
            t, c = np.asarray(got["t"], float), np.asarray(got["cand"], float)
            ok = np.isfinite(c)
            cand = np.interp(s.t, t[ok], c[ok]) if np.any(ok) else np.full_like(s.ref, np.nan)
            r = (cand - s.ref) * s.weight
            parts.append(np.where(np.isfinite(r), r, 0.0))
        clutch = result.get("clutch", {})
        metric = []
        for key in self.metrics:
            m = clutch.get(key)
            d = None if m is None else m["diff"]
            metric.append(MISSING_METRIC if d is None or not math.isfinite(d) else d / m["limit"])
        return np.concatenate(parts + [np.asarray(metric, float)])

    def record(self, u: Sequence[float], result: dict[str, Any]) -> np.ndarray:
        if isinstance(result, BaseException) or result.get("status") == "error":
            err = result if isinstance(result, BaseException) else result.get("error")
            raise FitError(f"run at {', '.join(self.overrides(u))} failed: {err}")
        r = self.residual(result)
        self.cache[tuple(float(x) for x in u)] = r
        self.history.append({"values": {f.key: f.from_unit(float(x)) for f, x in zip(self.frees, u)},
                             "cost": 0.5 * float(r @ r)})
        return r

    def evaluate(self, us: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Residuals at each unit point; points not cached run in parallel."""
        need = [u for u in us if tuple(float(x) for x in u) not in self.cache]
        if need:
            if self.runs + len(need) > self.max_runs:
                raise FitError(f"the fit needs more than --max-runs {self.max_runs} runs")
            tasks = [(self.spec, self.runs + j, self.overrides(u), self.cmp) for j, u in enumerate(need)]
            for u, res in zip(need, self.backend.map(compare_point, tasks)):
                self.record(u, res)
            self.runs += len(need)
            if self.bar is not None:
                self.bar.update(len(need))
        return [self.cache[tuple(float(x) for x in u)] for u in us]


def _steps(u: np.ndarray, h: float) -> list[tuple[np.ndarray, float]]:
    out = []
    for j in range(u.size):
        step = h if u[j] + h <= 1.0 else -h
        v = u.copy()
        v[j] += step
        out.append((v, step))
    return out


def fit(obj: Objective, fd_step: float = 0.05, tol: float = 1e-3) -> dict[str, Any]:
    """Run least_squares; the fitted values, their uncertainty and the optimiser's figures."""
    from scipy.optimize import least_squares
    frees = obj.frees
    u0 = np.array([min(max(f.to_unit(f.x0), 1e-9), 1.0 - 1e-9) for f in frees])

    # the optimiser works on z = u - u0 (z0 = 0): its first trust region is then the whole range
    def fun(z: np.ndarray) -> np.ndarray:
        return obj.evaluate([u0 + z])[0]

    def jac(z: np.ndarray, *_: Any) -> np.ndarray:
        u = u0 + np.asarray(z, float)
        steps = _steps(u, fd_step)
        base, *cols = obj.evaluate([u] + [v for v, _ in steps])
        return np.column_stack([(c - base) / s for c, (_, s) in zip(cols, steps)])

    max_nfev = max(1, obj.max_runs // (len(frees) + 1))
    sol = least_squares(fun, np.zeros_like(u0), jac=jac, bounds=(-u0, 1.0 - u0), method="dogbox",
                        x_scale=1.0, ftol=tol, xtol=tol, gtol=1e-8, max_nfev=max_nfev)
    u_fit = np.clip(u0 + sol.x, 0.0, 1.0)
    x = np.array([f.from_unit(float(v)) for f, v in zip(frees, u_fit)])
    span = np.array([f.hi - f.lo for f in frees])
    jx = sol.jac / span  # d r / d x
    m, n = jx.shape
    dof = max(1, m - n)
    s2 = float(sol.fun @ sol.fun) / dof
    cov = s2 * np.linalg.pinv(jx.T @ jx)
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(sigma, sigma)
    return {
        "values": {f.key: float(v) for f, v in zip(frees, x)},
        "sigma": {f.key: float(s) for f, s in zip(frees, sigma)},
        "start": {f.key: f.x0 for f in frees},
        "bounds": {f.key: [f.lo, f.hi] for f in frees},
        "at_bound": {f.key: bool(a != 0) for f, a in zip(frees, sol.active_mask)},
        "correlation": [[float(c) if math.isfinite(c) else None for c in row] for row in corr],
        "cost_start": 0.5 * float(obj.cache[tuple(float(v) for v in u0)] @ obj.cache[tuple(float(v) for v in u0)])
        if tuple(float(v) for v in u0) in obj.cache else None,
        "cost": float(sol.cost), "success": bool(sol.success), "message": str(sol.message),
        "iterations": int(sol.nfev), "runs": obj.runs, "residuals": m,
    }


def _write_outputs(out: Path, spec: RunSpec, frees: Sequence[Free], res: dict[str, Any]) -> None:
    from ..bench.config_model import load_bench_config
    from ..programs.overrides import split_overrides
    fitted = [f"{f.key}={fmt_value(res['values'][f.key])}" for f in frees]
    params, _ = split_overrides(list(spec.fixed) + fitted)
    cfg = load_bench_config(spec.config, params)
    header = (f"# {spec.config} with the values fitted by `clutch-twin fit` (see fit.json):\n"
              + "".join(f"#   {f.key} = {res['values'][f.key]:.6g} ± {res['sigma'][f.key]:.2g}\n"
                        for f in frees)
              + ("# and the fixed overrides: " + " ".join(spec.fixed) + "\n" if spec.fixed else ""))
    (out / "fitted_params.yaml").write_text(header + cfg.params.to_yaml())
    (out / "fitted.args").write_text("".join(f"--set {s}\n" for s in fitted))


def _table(before: Any, after: Any) -> list[str]:
    lines = ["| signal | NRMSE before | NRMSE after | pass before | pass after |", "|---|---|---|---|---|"]
    for b, a in zip(before.signals, after.signals):
        lines.append(f"| {b.spec.name} | {b.metrics.nrmse:.4g} | {a.metrics.nrmse:.4g} | "
                     f"{'yes' if b.passed else 'no'} | {'yes' if a.passed else 'no'} |")
    for pb, pa in zip(before.packs, after.packs):
        for mb, ma in zip(pb.metrics, pa.metrics):
            def f(v: Any) -> str:
                return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g}"
            lines.append(f"| {pb.pack} {mb.name} (diff) | {f(mb.diff)} | {f(ma.diff)} | "
                         f"{'yes' if mb.passed else 'no'} | {'yes' if ma.passed else 'no'} |")
    return lines


def run_fit(args: argparse.Namespace) -> int:
    from ..bag.compare import CompareError, SpecError, compare_bags, load_spec
    from ..bag.reader import BagReadError
    from ..bag.report import write_report
    from ..bench.runner import run_program
    out = Path(args.out)
    if out.exists() and not args.force:
        raise BagError(f"{out}: output exists; refusing to overwrite it (use --force)")
    spec = RunSpec(args.config, args.program, tuple(args.set or []), args.seed, args.max_duration,
                   args.drive_from, tuple(s for s in (args.drive_topics or "").split(",") if s.strip()))
    frees = parse_frees(spec, args.free)
    if not 0.0 < args.fd_step < 0.5:
        raise ConfigError("--fd-step", str(args.fd_step), "must be in (0, 0.5) (a fraction of each range)")
    if args.max_runs < len(frees) + 2:
        raise ConfigError("--max-runs", str(args.max_runs), f"needs at least {len(frees) + 2} runs")
    if not Path(args.measured).exists():
        raise BagError(f"{args.measured}: measured bag not found")
    if args.scheduler:  # workers elsewhere: absolute paths (on a filesystem they share)
        spec = resolve_paths(spec)
    cmp = CompareTask(str(Path(args.measured).resolve()),
                      str(Path(args.signals).resolve()) if args.signals else None, args.align)
    start = [f"{f.key}={fmt_value(f.x0)}" for f in frees]
    try:
        cspec = load_spec(args.signals) if args.signals else None
        cfg, prog, drive = prepare(spec, start)
        out.mkdir(parents=True, exist_ok=True)
        before_bag = out / "twin_before"
        run_program(cfg, prog, before_bag, seed=spec.seed, max_duration=spec.max_duration, drive=drive,
                    force=args.force)
        before = compare_bags(cmp.measured, before_bag, cspec, align=cmp.align)
    except (SpecError, CompareError, BagReadError) as exc:
        raise ConfigError(args.signals or args.measured, "compare", " ".join(str(exc).split())) from None
    start_result = {"status": "done", "signals": signal_arrays(before), "clutch": clutch_checks(before)}
    with open_backend(args.scheduler, args.jobs, warm, (spec,)) as backend, \
            progress(total=args.max_runs, desc="fit runs", unit="run", quiet=args.quiet) as bar:
        if isinstance(backend, ProcessBackend) and forks():
            warm(spec)              # once here: the forked workers start warm
        only = tuple(n.strip() for n in args.fit_signals.split(",") if n.strip()) if args.fit_signals else None
        obj = Objective(spec, frees, cmp, backend, args.max_runs, bar, only)
        obj.set_reference(start_result)
        u0 = np.array([min(max(f.to_unit(f.x0), 1e-9), 1.0 - 1e-9) for f in frees])
        obj.record(u0, start_result)
        obj.runs = 1
        try:
            res = fit(obj, args.fd_step, args.tol)
        except FitError as exc:
            print(f"clutch-twin fit: {exc}", file=sys.stderr)
            (out / "fit_history.json").write_text(json.dumps(obj.history, indent=2) + "\n")
            return 1
    res["history"] = obj.history
    _write_outputs(out, spec, frees, res)
    fitted = [f"{f.key}={fmt_value(res['values'][f.key])}" for f in frees]
    cfg, prog, drive = prepare(spec, fitted)
    after_bag = out / "twin_after"
    run_program(cfg, prog, after_bag, seed=spec.seed, max_duration=spec.max_duration, drive=drive,
                force=args.force)
    after = compare_bags(cmp.measured, after_bag, cspec, align=cmp.align)
    write_report(before, out / "report_before")
    write_report(after, out / "report_after")
    res["nrmse_before"] = {s.spec.name: s.metrics.nrmse for s in before.signals}
    res["nrmse_after"] = {s.spec.name: s.metrics.nrmse for s in after.signals}
    res["passed_before"], res["passed_after"] = before.passed, after.passed
    (out / "fit.json").write_text(json.dumps(res, indent=2, default=str) + "\n")
    lines = [f"# fit of {', '.join(f.key for f in frees)}", "",
             f"measured: {args.measured}; config: {args.config}; program: {args.program}; "
             f"{res['runs']} runs, {res['iterations']} iterations ({res['message']})", "",
             "| parameter | start | fitted | ± 1 sigma | bounds |", "|---|---|---|---|---|"]
    for f in frees:
        lines.append(f"| {f.key} | {f.x0:.6g} | {res['values'][f.key]:.6g} | {res['sigma'][f.key]:.2g} | "
                     f"{f.lo:g}..{f.hi:g}{' (at bound)' if res['at_bound'][f.key] else ''} |")
    lines += ["", *_table(before, after), "",
              f"compare before: {'PASS' if before.passed else 'FAIL'}, after: "
              f"{'PASS' if after.passed else 'FAIL'} (reports: report_before/index.md, report_after/index.md)"]
    (out / "fit.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {out}/fit.json, fitted_params.yaml (use as --config), fitted.args (--set lines)")
    return 0 if after.passed else 1


def add_fit_parser(sub: argparse._SubParsersAction) -> None:
    from ..bag.compare import ALIGN_METHODS
    p = sub.add_parser("fit", help="fit free parameters so the twin matches a measured bag")
    p.add_argument("--config", required=True, help="bench params file")
    p.add_argument("--program", required=True, help="shift program YAML of the measured test")
    p.add_argument("--measured", required=True, metavar="BAG", help="the measured bag (e.g. from import-csv)")
    p.add_argument("--free", action="append", required=True, metavar="KEY=LO:HI",
                   help="a free parameter and its bounds (repeatable): NODE.PARAM or program.PATH; "
                        "the fit starts from its current value")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="fixed override (repeatable)")
    p.add_argument("--signals", metavar="SPEC.yaml", help="compare spec: signals fitted, tolerances, "
                   "alignment (default: compare's defaults)")
    p.add_argument("--fit-signals", metavar="NAME[,NAME]", help="fit on these of the compared signals "
                   "only (default: all); the before/after report shows all")
    p.add_argument("--align", choices=ALIGN_METHODS, default=None, help="alignment (default: the spec's)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--force", action="store_true", help="write into an existing --out")
    p.add_argument("--seed", type=int, default=0, help="the twin's sensor-noise seed")
    p.add_argument("--max-duration", type=float, default=3600.0)
    p.add_argument("--drive-from", metavar="BAG", help="as for run: traces replacing device outputs")
    p.add_argument("--drive-topics", metavar="SPEC[,SPEC]", help="as for run")
    p.add_argument("--max-runs", type=int, default=60, help="bound on the twin runs (default 60)")
    p.add_argument("--tol", type=float, default=1e-3, help="stop when a step or the relative cost "
                   "change is below this (default 1e-3)")
    p.add_argument("--fd-step", type=float, default=0.05,
                   help="finite-difference step, fraction of each range (default 0.05)")
    p.add_argument("--jobs", type=int, default=None, help="parallel processes (default: cores)")
    p.add_argument("--scheduler", metavar="local[:N]|tcp://HOST:PORT", help="run on Dask (as for sweep)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_fit)


def main(argv: Sequence[str] | None = None) -> int:  # pragma: no cover - via clutch_twin.cli
    from ..cli import main as cli_main
    return cli_main(["fit", *(argv if argv is not None else sys.argv[1:])])


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
