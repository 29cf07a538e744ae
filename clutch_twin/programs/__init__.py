"""Shift programs: YAML schema, validation and the executor shared by runner and controller node.

Pure Python (no ROS, no physics): the executor sees measured values and
returns commands.  See :mod:`.schema` for the file format and
:mod:`.executor` for the run-time semantics.
"""
from __future__ import annotations

from clutch_twin.programs.executor import (
    ABORTED,
    DONE,
    IDLE,
    RUNNING,
    Commands,
    Measurements,
    ProgramExecutor,
    ProgramStatus,
    safe_commands,
)
from clutch_twin.programs.schema import (
    CONDITIONS,
    Condition,
    Limits,
    Program,
    ProgramError,
    Ramp,
    Step,
    StepCommands,
    Wait,
    load_program,
    parse_program,
)

__all__ = [
    "ABORTED", "DONE", "IDLE", "RUNNING", "CONDITIONS",
    "Commands", "Measurements", "ProgramExecutor", "ProgramStatus", "safe_commands",
    "Condition", "Limits", "Program", "ProgramError", "Ramp", "Step", "StepCommands", "Wait",
    "load_program", "parse_program",
]
