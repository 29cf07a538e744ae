"""The optional numba kernels of the driveline steppers give the pure-Python results bit for bit."""
from __future__ import annotations

from pathlib import Path

import pytest

from clutch_twin.bench.config_model import load_bench_config
from clutch_twin.bench.runner import run_program
from clutch_twin.physics import jit
from clutch_twin.physics.driveline import Driveline
from clutch_twin.physics.friction import StribeckFriction
from clutch_twin.programs.schema import load_program

ROOT = Path(__file__).resolve().parents[1]
CASES = [("hmcvt.yaml", "hm1_to_hm2.yaml"), ("dry_clutch_rig.yaml", "dry_fast.yaml")]


@pytest.fixture(scope="module")
def jit_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("jit_cache")


def _run(config: str, program: str, out: Path):
    from rosbags.highlevel import AnyReader
    cfg = load_bench_config(ROOT / "config" / config)
    prog = load_program(ROOT / "config" / "programs" / program, cfg.packs)
    res = run_program(cfg, prog, out)
    with AnyReader([out]) as reader:
        msgs = [(c.topic, t, raw) for c, t, raw in reader.messages()]
    return res.as_dict() | {"bag": None}, msgs


@pytest.mark.parametrize("config,program", CASES)
def test_compiled_run_gives_the_pure_python_run_bit_for_bit(tmp_path, monkeypatch, jit_cache,
                                                            config, program):
    monkeypatch.delenv("CLUTCH_TWIN_JIT", raising=False)
    plain = _run(config, program, tmp_path / "plain")
    monkeypatch.setenv("CLUTCH_TWIN_JIT", "1")
    monkeypatch.setenv("CLUTCH_TWIN_JIT_CACHE", str(jit_cache))
    assert jit.enabled()
    before = jit.COMPILED_MODES
    compiled = _run(config, program, tmp_path / "jit")
    assert jit.COMPILED_MODES > before, "the run's modes used the kernels"
    assert len(plain[1]) > 5000
    assert compiled[0] == plain[0]
    assert compiled[1] == plain[1]


def _two_inertias(fn):
    return {"inertias": {"a": {"J": 0.05, "w0": 10.0}, "b": {"J": 0.1, "w0": 0.0}},
            "torques": {"drive": {"at": "a", "torque": 2.0}},
            "clutches": {"c": {"a": "a", "b": "b", "cgeo": 0.1, "fn_max": 1000.0, "fn": fn,
                               "friction": StribeckFriction(0.4, 0.3, 5.0)}}}


def test_modes_of_a_network_use_the_kernel_when_enabled(monkeypatch, jit_cache):
    monkeypatch.setenv("CLUTCH_TWIN_JIT", "1")
    monkeypatch.setenv("CLUTCH_TWIN_JIT_CACHE", str(jit_cache))
    dl = Driveline(_two_inertias(1.0))
    assert dl._current().advance.__module__ == jit.__name__
    dl.step(2000)
    monkeypatch.setenv("CLUTCH_TWIN_JIT", "0")
    ref = Driveline(_two_inertias(1.0))
    assert ref._current().advance.__module__ != jit.__name__
    ref.step(2000)
    assert (dl.phi, dl.w, dl.work, dl.events) == (ref.phi, ref.w, ref.work, ref.events)
    assert dl.events, "the clutch locked up: the event path was exercised"


def test_a_callable_input_keeps_the_pure_python_stepper(monkeypatch, jit_cache):
    monkeypatch.setenv("CLUTCH_TWIN_JIT", "1")
    monkeypatch.setenv("CLUTCH_TWIN_JIT_CACHE", str(jit_cache))
    dl = Driveline(_two_inertias(lambda t: min(1.0, 10.0 * t)))
    assert dl._current().advance.__module__ != jit.__name__


@pytest.mark.parametrize(("value", "setting"), [("0", "off"), ("", "auto"), ("no", "off"),
                                               ("auto", "auto"), ("1", "all")])
def test_driveline_kernels_are_off_unless_asked_for(monkeypatch, value, setting):
    monkeypatch.setenv("CLUTCH_TWIN_JIT", value)
    assert jit.setting() == setting
    assert jit.enabled() == (setting == "all")


def test_skeleton_turns_every_float_literal_into_a_constant_and_keeps_its_value():
    src = ("def advance(t0, h, nmax, check, detect):\n" + jit._PROLOGUE + "\n"
           "    p0 = phi[0]; w0 = w[0]; U0 = u[0]\n"
           "    x = 0.16666666666666666 * w0 + (-2.5) * p0 - 1e-09 * U0 + 3.0e+20 + w0 ** 3\n"
           "    work[0] = x\n"
           "    return 1, 0\n"
           "def sample(t):\n    return [], []")
    body, consts = jit.skeleton(src, 1, 1)
    assert consts == [0.16666666666666666, 2.5, 1e-09, 3.0e+20, 3.0]   # ** 3: a float exponent
    assert "S[0]" in body and "S[1]" in body and "S[2]" in body and "S[3]" in body
    assert "phi" not in body and "u[" not in body
    assert "return 1, 0" in body


def test_a_cache_that_cannot_be_written_keeps_the_pure_python_stepper_with_a_warning(
        tmp_path, monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("CLUTCH_TWIN_JIT", "1")
    monkeypatch.setenv("CLUTCH_TWIN_JIT_CACHE", str(blocker / "jit"))
    monkeypatch.setattr(jit, "_KERNELS", {})
    monkeypatch.setattr(jit, "LAST_ERROR", None)
    with pytest.warns(UserWarning, match="stays pure Python"):
        dl = Driveline(_two_inertias(1.0))
    assert dl._current().advance.__module__ != jit.__name__
    assert jit.LAST_ERROR is not None
    dl.step(100)
