"""``clutch-twin``: the user's command (DESIGN §4).

Sub-commands: ``run`` (in-process, simulated time), ``launch`` (every device
as its own ROS process), ``replay``, ``compare``, ``import-csv``, ``info``.
Exit codes: 0 success, 1 a check failed (compare outside tolerance, program
aborted), 2 bad input (the message names file, key and reason).
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path
from typing import Sequence

from .bag.writer import BagError
from .config import ConfigError
from .physics.params import ParamError
from .programs.schema import ProgramError


def _run(args: argparse.Namespace) -> int:
    from .bench.config_model import load_bench_config
    from .bench.runner import run_program
    from .programs.overrides import load_program_overridden, split_overrides
    from .bench.centrifugal_config import is_centrifugal
    if is_centrifugal(args.config):
        from .bench.centrifugal import run_cli as run_centrifugal
        return run_centrifugal(args)

    if isinstance(args.plot, str):
        from .plot.cli import SUFFIXES

        if Path(args.plot).suffix.lower() not in SUFFIXES:
            raise ConfigError("--plot", args.plot, f"unknown format; use one of {', '.join(SUFFIXES)}")
    params, program_overrides = split_overrides(args.set or [])  # program.PATH=VALUE: the program
    cfg = load_bench_config(args.config, params)
    program = load_program_overridden(args.program, cfg.packs, program_overrides)
    out = Path(args.out)
    if out.exists() and not args.force:
        raise BagError(f"{out}: output exists; refusing to overwrite it (use --force to replace it)")
    drive = None
    if args.drive_from:
        from .bench.drive import load_drive
        specs = [s for s in (args.drive_topics or "").split(",") if s.strip()]
        drive = load_drive(args.drive_from, specs, cfg.packs)
    elif args.drive_topics:
        raise ConfigError("--drive-topics", "--drive-from", "--drive-topics needs --drive-from BAG")
    result = run_program(cfg, program, out, storage=args.storage, seed=args.seed, force=args.force,
                         max_duration=args.max_duration, drive=drive, progress_bar=not args.quiet)
    (out / "clutch_twin_config.yaml").write_text(cfg.params.to_yaml())
    (out / "clutch_twin_summary.json").write_text(json.dumps(result.as_dict(), indent=2, default=str) + "\n")
    print(result.format())
    if args.plot:
        from .plot.cli import plot_bag

        print(f"plot: {plot_bag(out, args.plot if isinstance(args.plot, str) else None)}")
    return 0 if result.status == "done" else 1


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a shift program in-process (simulated time) into a bag")
    p.add_argument("--config", required=True, help="bench params file (ROS params-file format)")
    p.add_argument("--program", required=True, help="shift program YAML")
    p.add_argument("--out", required=True, help="output bag directory (must not exist unless --force)")
    p.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE",
                   help="override a parameter, e.g. solenoid_valve.k1.line_pressure=3e6, or a program "
                   "value, e.g. program.steps[0].set.motor_speed=37.7 (repeatable)")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    p.add_argument("--force", action="store_true", help="replace an existing --out bag once the new one is complete")
    p.add_argument("--max-duration", type=float, default=3600.0, help="stop after this simulated time [s]")
    p.add_argument("--drive-from", metavar="BAG", help="bag (recorded or imported) whose traces replace "
                   "device outputs, see --drive-topics")
    p.add_argument("--drive-topics", metavar="SPEC[,SPEC]", help="truth|sensors/pressure/<k> (piston "
                   "pressure), sensors/torque_speed/input or truth/joint_states:motor (drive speed), "
                   "truth/joint_states:brake (brake torque)")
    p.add_argument("--plot", nargs="?", const=True, default=None, metavar="FILE",
                   help="after the run, draw the bag (`clutch-twin plot`) into FILE "
                        "(.png/.svg/.html; default OUT/plot.png) and print its path")
    p.add_argument("--quiet", action="store_true", help="no progress bar (it shows on a terminal "
                   "only, once a run has taken 2 s)")
    p.set_defaults(func=_run)


#: sub-commands contributed by other modules: (module, function adding the parser)
_EXTERNAL = [
    ("clutch_twin.launcher", "add_launch_parser"),
    ("clutch_twin.nodes.replayer", "add_replay_parser"),
    ("clutch_twin.bag.cli_validation", "add_compare_parser"),
    ("clutch_twin.bag.cli_validation", "add_import_csv_parser"),
    ("clutch_twin.bag.info", "add_info_parser"),
    ("clutch_twin.bench.sweep", "add_sweep_parser"),
    ("clutch_twin.study.fit", "add_fit_parser"),
    ("clutch_twin.analysis.cli", "add_analyze_parser"),
    ("clutch_twin.bench.describe", "add_describe_parser"),
    ("clutch_twin.plot.cli", "add_plot_parser"),
    ("clutch_twin.bag.export", "add_import_mdf_parser"),
    ("clutch_twin.bag.export", "add_export_parser"),
    ("clutch_twin.bag.repair", "add_repair_parser"),
    ("clutch_twin.view.server", "add_view_parser"),
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="clutch-twin", description="clutch_twin: digital twin of a wet-clutch test bench (ROS 2 Jazzy).")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_run(sub)
    for module, fn in _EXTERNAL:
        try:
            mod = importlib.import_module(module)
        except ImportError as exc:
            # e.g. the ROS client libraries are not installed: the command is not offered
            name = getattr(exc, "name", "") or ""
            if name.startswith(("rclpy", "std_msgs", "sensor_msgs", "rosgraph", "std_srvs")) or name == module:
                continue
            raise
        getattr(mod, fn)(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, ProgramError, BagError, ParamError) as exc:
        print(f"clutch-twin {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
