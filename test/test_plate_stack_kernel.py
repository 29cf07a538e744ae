"""The compiled (numba) plate-stack step equals the numpy step (plate_stack_kernel)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg.lapack import dgtsv

from clutch_twin.physics import plate_stack_kernel as K
from clutch_twin.physics import separation_run
from clutch_twin.physics.plate_stack import PlateStack, StackParams

W720 = 720.0 * math.pi / 30.0


def _run(kernel: str, monkeypatch, stack: StackParams, **kw):
    made = []

    def make(p):
        made.append(PlateStack(p, kernel=kernel))
        return made[-1]

    with monkeypatch.context() as m:
        m.setattr(separation_run, "PlateStack", make)
        run = separation_run.simulate_separation(stack, **kw)
    return run, made[0]


@pytest.mark.parametrize("stack, dw", [
    (StackParams(), W720),
    (StackParams(damping_ratio=0.729, viscosity=0.09), W720),
    (StackParams(damping_ratio=2.297, viscosity=0.05, substeps=1), 18.85),
])
def test_compiled_step_equals_the_numpy_step(stack, dw, monkeypatch):
    a, sa = _run("numpy", monkeypatch, stack, dw=dw, duration=1.0)
    b, sb = _run("numba", monkeypatch, stack, dw=dw, duration=1.0)
    assert sa.kernel == "numpy" and sb.kernel == "numba"
    # rounding only (libm tanh/pow vs numpy's): 1e-9 of each quantity's range
    for key in ("torque", "drag_torque", "x", "v", "gap", "contact_force", "ir"):
        va, vb = getattr(a, key), getattr(b, key)
        scale = float(np.max(np.abs(va)))
        assert scale > 0.0
        np.testing.assert_allclose(vb, va, rtol=0.0, atol=1e-9 * scale, err_msg=key)
    np.testing.assert_allclose(b.field, a.field, rtol=0.0, atol=1e-9)
    for key, value in a.energy.items():
        assert b.energy[key] == pytest.approx(value, rel=1e-9, abs=1e-9), key
    assert sb.newton_failures == sa.newton_failures
    assert sb.skipped_steps == sa.skipped_steps


def test_newton_failure_in_the_compiled_step_falls_back_to_the_halving_numpy_step(monkeypatch):
    # the press at 1 MPa closes the gaps hard: some 0.5 ms steps need halving
    a, sa = _run("numpy", monkeypatch, StackParams(), duration=0.7)
    b, sb = _run("numba", monkeypatch, StackParams(), duration=0.7)
    assert sa.newton_failures > 0
    assert sb.newton_failures == sa.newton_failures
    np.testing.assert_allclose(b.x, a.x, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(b.contact_force, a.contact_force, rtol=0.0,
                               atol=1e-9 * float(np.max(a.contact_force)))


def test_compiled_outputs_are_the_numpy_outputs_after_each_call():
    p = StackParams()
    sa, sb = PlateStack(p, kernel="numpy"), PlateStack(p, kernel="numba")
    for i in range(400):
        pressure = 1.0e6 if 50 <= i < 250 else 0.0
        ta, tb = sa.step(1e-3, pressure, W720, 0.25), sb.step(1e-3, pressure, W720, 0.25)
        assert tb == pytest.approx(ta, rel=1e-9, abs=1e-9)
    for key in ("x", "v", "gap", "gap_rate", "contact_force", "film_force", "net_force",
                "interface_torque", "drag_torque_k"):
        va, vb = getattr(sa, key), getattr(sb, key)
        np.testing.assert_allclose(vb, va, rtol=1e-9, atol=1e-12, err_msg=key)
    for key in ("contact_torque", "drag_torque", "clamp_force", "drag_coefficient",
                "contact_work", "drag_work", "time"):
        assert getattr(sb, key) == pytest.approx(getattr(sa, key), rel=1e-9, abs=1e-12), key
    for va, vb in zip(sa.joint_values(), sb.joint_values()):
        np.testing.assert_allclose(vb, va, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_tridiagonal_solve_is_lapack_dgtsv(seed):
    rng = np.random.default_rng(seed)
    n = 15
    dl, d, du, b = (rng.normal(size=k) for k in (n - 1, n, n - 1, n))
    d *= 0.3                       # weak diagonal: row interchanges happen
    _, _, _, x_ref, info = dgtsv(dl.copy(), d.copy(), du.copy(), b.copy())
    assert info == 0
    assert K.compiled_step() is not None
    for solve in (K._gtsv.py_func, K._gtsv):
        x = b.copy()
        assert solve(dl.copy(), d.copy(), du.copy(), x) == 0
        np.testing.assert_allclose(x, x_ref, rtol=1e-12, atol=1e-12)


def test_tridiagonal_solve_reports_a_zero_pivot():
    assert K.compiled_step() is not None
    for fn in (K._gtsv.py_func, K._gtsv):
        assert fn(np.zeros(2), np.zeros(3), np.zeros(2), np.ones(3)) == 1


@pytest.mark.parametrize("n", [1, 5, 7, 8, 12, 15, 16, 23, 40])
def test_sums_are_numpys_pairwise_sums_bit_for_bit(n):
    a = np.random.default_rng(n).normal(size=n) * 10.0 ** (np.arange(n) % 7)
    assert K.compiled_step() is not None
    for fn in (K._npsum.py_func, K._npsum):
        assert fn(a, 0, n) == float(a.sum())


def test_numba_can_be_switched_off_by_the_environment(monkeypatch):
    monkeypatch.setenv("CLUTCH_TWIN_JIT", "0")
    assert PlateStack(StackParams()).kernel == "numpy"
    with pytest.raises(RuntimeError, match="CLUTCH_TWIN_JIT=0"):
        PlateStack(StackParams(), kernel="numba")
    # unset (auto) and 1 (all kernels) both compile the stack's step
    for value in (None, "1"):
        if value is None:
            monkeypatch.delenv("CLUTCH_TWIN_JIT")
        else:
            monkeypatch.setenv("CLUTCH_TWIN_JIT", value)
        assert PlateStack(StackParams()).kernel == "numba"


def test_unknown_kernel_is_rejected():
    with pytest.raises(ValueError, match="kernel must be"):
        PlateStack(StackParams(), kernel="fortran")
