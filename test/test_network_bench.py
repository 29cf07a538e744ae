"""Benches as driveline networks: the network form reproduces the old plant, rcl parses it,
both wirings build the same plant from it."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from clutch_twin.bench.config_model import load_bench_config
from clutch_twin.bench.devices import BenchDevices
from clutch_twin.config import load_params_file

ROOT = Path(__file__).resolve().parents[1]
CFG = ROOT / "config"
sys.path.insert(0, str(ROOT / "test" / "fixtures"))
from make_plant_truth import truth_of  # noqa: E402

# The old plant's results are a fixture generated once from the pre-network code (commit
# 5d48cbe, test/fixtures/make_plant_truth.py, truth topics every 25 ms plus the exact run
# summaries), not a run from git history: CI need not have the history.
FIXTURE = json.loads((ROOT / "test" / "fixtures" / "plant_truth_5d48cbe.json").read_text())
HMCVT_AS_BEFORE: list[str] = []      # overrides that restore the old plant's initial state


def _close(old: float, new: float, scale: float) -> bool:
    if isinstance(old, float) and math.isnan(old):
        return math.isnan(new)
    return abs(new - old) <= 1e-9 * max(abs(old), scale)


@pytest.mark.parametrize("case", sorted(FIXTURE["cases"]))
def test_network_form_reproduces_the_old_plant_truth_within_1e_9(case):
    config, program = case.split(":")
    overrides = HMCVT_AS_BEFORE if config == "hmcvt.yaml" else []
    new = truth_of(CFG / config, CFG / "programs" / program, overrides)
    old = FIXTURE["cases"][case]
    assert set(new["topics"]) == set(old["topics"])
    for topic, rec in old["topics"].items():
        got = new["topics"][topic]
        assert got.get("names") == rec.get("names"), topic
        assert len(got["t"]) == len(rec["t"]), topic
        for f, values in rec.items():
            if f == "names":
                continue
            a, b = np.asarray(values, float), np.asarray(got[f], float)
            scale = max(float(np.nanmax(np.abs(a))), 1e-12)      # relative to the signal's range
            assert np.allclose(b, a, rtol=1e-9, atol=1e-9 * scale, equal_nan=True), (topic, f)
    for pack, summary in old["summary"].items():
        for key, value in summary.items():
            assert _close(value, new["summary"][pack][key], 0.0), (pack, key)


@pytest.mark.parametrize("config, joints", [
    ("hmcvt.yaml", ["motor", "input_shaft", "output_shaft", "brake", "k1", "k2"]),
    ("single_clutch.yaml", ["motor", "input_shaft", "output_shaft", "brake", "k1"]),
])
def test_truth_names_one_joint_per_inertia_then_one_per_clutch_in_declared_order(config, joints):
    dev = BenchDevices(load_bench_config(CFG / config))
    assert dev.truth.names == joints


def test_rcl_parses_the_network_section_and_the_dds_plant_builds_the_same_network(ros_domain):
    from rosutil import ros_context
    from clutch_twin.nodes.clutch_plant import create_node

    path = CFG / "hmcvt.yaml"
    cfg = load_bench_config(path)
    flat = load_params_file(path).get("clutch_plant")
    with ros_context(ros_domain) as context:
        node = create_node(context=context, namespace="/bench",
                           cli_args=["--ros-args", "--params-file", str(path)])
        try:
            params = {name: node.get_parameter(name).value for name in flat}
            net = node.network
            names = node.truth.names
            period = node.period
        finally:
            node.destroy_node()
    assert params == flat                          # every element key, typed as our loader reads it
    assert net.order == cfg.network.order          # declaration order survives rcl
    assert [(i.name, i.J, i.w0) for i in net.inertias] == [(i.name, i.J, i.w0) for i in cfg.network.inertias]
    assert [(f.name, f.params, f.a, f.b, f.input) for f in net.frictions] == \
        [(f.name, f.params, f.a, f.b, f.input) for f in cfg.network.frictions]
    assert names == BenchDevices(cfg).truth.names and period == cfg.common.device_period
