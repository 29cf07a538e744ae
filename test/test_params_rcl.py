"""The in-process params loader types every scalar form as rcl does (a real node, --params-file)."""
from __future__ import annotations

import math

import pytest

from clutch_twin.config import load_params_file

#: plain and quoted scalar forms where YAML 1.1 (PyYAML) and rcl may disagree
FORMS = ["1_000", "1:30", "12:30:00", "0.1_0", "0b101", "0o17", "2026-01-01", "~", "null", "'~'",
         "3e6", "1e3", "1E+3", "+.5e-3", "1.", ".5", "1.5e", "1e999", "1e-400", "inf", "infinity",
         "-nan", "NaN", ".inf", "-.inf", ".NaN", "0x1p3", "010", "00", "0", "-3", "+5", "0x1A",
         "-0x10", "99999999999999999999", "y", "n", "yes", "on", "Off", "True", "'5'", "'y'",
         "[1, 2]", "[y, n]", "[1_000, 2_0]", "[0x10, 010]"]


def _same(a, b) -> bool:
    if isinstance(b, (list, tuple)) or type(b).__name__ == "array":
        b = list(b)
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return type(a) is type(b) and a == b


def test_loader_reads_every_scalar_form_as_a_node_started_with_params_file(tmp_path, ros_domain):
    from rclpy.node import Node
    from rosutil import ros_context

    path = tmp_path / "forms.yaml"
    path.write_text("/**/controller:\n  ros__parameters:\n"
                    + "".join(f"    p{i}: {f}\n" for i, f in enumerate(FORMS)))
    ours = load_params_file(path).get("controller")
    with ros_context(ros_domain) as context:
        node = Node("controller", namespace="/bench", context=context,
                    cli_args=["--ros-args", "--params-file", str(path)],
                    automatically_declare_parameters_from_overrides=True)
        try:
            theirs = {name: node.get_parameter(name).value for name in ours}
        finally:
            node.destroy_node()
    wrong = {FORMS[int(k[1:])]: (ours[k], theirs[k]) for k in ours if not _same(ours[k], theirs[k])}
    assert wrong == {}
    assert len(ours) == len(FORMS)


@pytest.mark.parametrize("text, value", [("1_000", "1_000"), ("1:30", "1:30"), ("0b101", "0b101"),
                                         ("010", 8), ("y", True), ("inf", math.inf), ("~", "~")])
def test_yaml_1_1_forms_that_rcl_reads_differently(write_params, text, value):
    got = load_params_file(write_params(f"/**/controller:\n  ros__parameters:\n    x: {text}\n")).get("controller")["x"]
    assert _same(value, got)


@pytest.fixture
def write_params(tmp_path):
    def write(text: str):
        p = tmp_path / "p.yaml"
        p.write_text(text)
        return p
    return write


@pytest.mark.parametrize("key", ["y", "n", "on", "Off", "yes", "True", "null", "inf", "nan"])
def test_parameter_names_stay_strings_where_the_same_text_as_a_value_would_not(write_params, key):
    text = f"/**/clutch_plant:\n  ros__parameters:\n    shaft:\n      {key}: 2.5\n"
    got = load_params_file(write_params(text)).get("clutch_plant")
    assert got == {f"shaft.{key}": 2.5}
