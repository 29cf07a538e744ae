"""Parsing the same YAML text again gives an independent copy of the first parse (sweeps)."""
from __future__ import annotations

import pytest

from clutch_twin.config import YamlError, load_yaml

TEXT = "a:\n  b: [1, 2.5, x]\n  c: &ref {d: 3e6}\n  e: *ref\n"


@pytest.mark.parametrize("nulls", [False, True])
def test_a_second_parse_equals_the_first_and_mutating_it_changes_nothing(nulls):
    first = load_yaml(TEXT, nulls)
    first["a"]["b"].append("mutated")
    first["a"]["c"]["d"] = 0.0
    second = load_yaml(TEXT, nulls)
    assert second == {"a": {"b": [1, 2.5, "x"], "c": {"d": 3e6}, "e": {"d": 3e6}}}
    assert second["a"]["c"] is second["a"]["e"]          # the alias stays one object, as parsed
    assert second is not load_yaml(TEXT, nulls)


def test_nulls_and_rcl_parses_of_one_text_stay_apart():
    assert load_yaml("x: null\n") == {"x": "null"}
    assert load_yaml("x: null\n", nulls=True) == {"x": None}
    assert load_yaml("x: null\n") == {"x": "null"}


def test_a_bad_text_raises_every_time():
    for _ in range(2):
        with pytest.raises(YamlError, match="duplicate key"):
            load_yaml("a: 1\na: 2\n")
