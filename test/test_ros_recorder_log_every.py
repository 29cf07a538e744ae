"""The recorder node's ``program`` parameter (log_every over DDS): which programs arm its gate,
and a bad one refused naming the parameter and the file, with no bag left behind."""
from __future__ import annotations

from pathlib import Path

import pytest

from rosutil import ros_context

ROOT = Path(__file__).resolve().parents[1]


def recorder(context, tmp_path: Path, program: Path):
    from clutch_twin.nodes.recorder import create_node
    return create_node(context=context, namespace="/bench", cli_args=[
        "--ros-args", "-p", f"output:={tmp_path / 'bag'}", "-p", f"program:={program}"])


@pytest.mark.parametrize("program, gated", [("judder_100_study.yaml", True),
                                            ("judder_3.yaml", False)])
def test_the_recorder_gates_only_a_program_with_unlogged_cycles(tmp_path, ros_domain, program,
                                                                gated) -> None:
    with ros_context(ros_domain) as context:
        node = recorder(context, tmp_path, ROOT / "config" / "programs" / program)
        try:
            assert (node.gate is not None) is gated
            if gated:
                assert node.gate.program.name == "judder_100_study"
        finally:
            node.destroy_node()
    assert (tmp_path / "bag" / "metadata.yaml").exists()


def test_a_bad_program_is_refused_naming_the_parameter_and_file(tmp_path, ros_domain) -> None:
    from clutch_twin.nodes.common import NodeParamError
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nsteps:\n  - repeat: 2\n    log_every: 0\n    steps:\n"
                   "      - name: a\n        wait: {time: 1.0}\n")
    with ros_context(ros_domain) as context:
        with pytest.raises(NodeParamError, match=r"program.*bad\.yaml.*log_every"):
            recorder(context, tmp_path, bad)
    assert not (tmp_path / "bag").exists() and not list(tmp_path.glob("*partial*"))
