"""The loop's ESDIRK pinned as a method, apart from step control: its tableau is the
ESDIRK3(2)4L[2]SA of Kennedy and Carpenter (order 3, the embedded solution order 2, stiffly
accurate, L-stable), and the integrator in csrc/ccdyn_esdirk.c, run at a fixed step on a
linear oscillator, converges at order 3 and damps a mode with lambda h = -1e6 to nothing in
one step. The driver tests/c/esdirk_driver.c includes ccdyn_esdirk.c, so the tableau is read
from the code that runs."""
import ctypes
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from ccdyn_gen.backends.c.build import CSRC

DRIVER = Path(__file__).with_name("c") / "esdirk_driver.c"
pytestmark = [pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc"),
              pytest.mark.xdist_group("esdirk-method")]   # its module fixtures once per run


@pytest.fixture(scope="module")
def esdirk(tmp_path_factory):
    lib = tmp_path_factory.mktemp("esdirk") / "esdirk_driver.so"
    cmd = ["gcc", "-O2", "-std=c99", "-fPIC", "-shared", f"-I{CSRC}", str(DRIVER), "-lm",
           "-o", str(lib)]
    run = subprocess.run(cmd, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    handle = ctypes.CDLL(str(lib))
    handle.esdirk_run_fixed.restype = ctypes.c_int
    handle.esdirk_run_fixed.argtypes = [ctypes.c_double] * 3 + [
        ctypes.POINTER(ctypes.c_double), ctypes.c_double, ctypes.c_double,
        ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_long)]
    handle.esdirk_run_fixed_calls.restype = ctypes.c_int
    handle.esdirk_run_fixed_calls.argtypes = [ctypes.c_double] * 3 + [
        ctypes.POINTER(ctypes.c_double), ctypes.c_double, ctypes.c_double, ctypes.c_int,
        ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_long),
        ctypes.POINTER(ctypes.c_long)]
    return handle


@pytest.fixture(scope="module")
def tableau(esdirk):
    a, b, bhat, c = (np.zeros(16), np.zeros(4), np.zeros(4), np.zeros(4))
    gamma = ctypes.c_double()
    ptr = lambda x: x.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731
    esdirk.esdirk_tableau(ptr(a), ptr(b), ptr(bhat), ptr(c), ctypes.byref(gamma))
    return a.reshape(4, 4), b, bhat, c, gamma.value


def run_fixed(esdirk, k, c, h, y0, t_end, step):
    y0 = (ctypes.c_double * 2)(*y0)
    out = (ctypes.c_double * 2)()
    steps = ctypes.c_long()
    status = esdirk.esdirk_run_fixed(k, c, h, y0, t_end, step, out, ctypes.byref(steps))
    return status, np.array(out[:]), steps.value


def stability(a, b, z):
    """R(z), the growth of one step on y' = lambda y (z = lambda h). The method is stiffly
    accurate (b is the last row of A), so R(z) = e_s^T (I - z A)^-1 1: the last stage, with no
    cancellation of 1 + z b^T (...) at large |z|."""
    assert np.array_equal(b, a[-1])
    return np.linalg.solve(np.eye(len(b)) - z * a, np.ones(len(b)))[-1]


def test_the_tableau_has_order_3_and_its_embedded_solution_order_2(tableau):
    a, b, bhat, c, gamma = tableau
    assert np.allclose(a.sum(axis=1), c, atol=1e-15)          # row sums are the nodes
    assert np.allclose(np.diag(a)[1:], gamma, rtol=0, atol=0)  # one diagonal (ESDIRK)
    assert a[0, 0] == 0.0 and np.all(np.triu(a, 1) == 0)      # explicit first stage
    assert c[-1] == 1.0                                        # stiffly accurate: b = last row
    for weights, order in ((b, 3), (bhat, 2)):
        conditions = [weights.sum() - 1, weights @ c - 1 / 2]
        if order >= 3:
            conditions += [weights @ c**2 - 1 / 3, weights @ a @ c - 1 / 6]
        assert np.abs(conditions).max() < 1e-14, (order, conditions)
    # the embedded solution is not third order (else the error estimate would be zero)
    assert abs(bhat @ c**2 - 1 / 3) + abs(bhat @ a @ c - 1 / 6) > 1e-3
    # the method is not fourth order either: its error constant is what the step control
    # assumes (err ~ h^(order + 1) with order 3)
    assert abs(b @ c**3 - 1 / 4) > 1e-3 or abs(b @ a @ a @ c - 1 / 24) > 1e-3


def test_the_tableau_is_l_stable(tableau):
    a, b, *_ = tableau
    # A-stable: |R(iy)| <= 1 on the imaginary axis, and no pole in the left half plane
    assert max(abs(stability(a, b, 1j * y)) for y in np.logspace(-3, 6, 400)) <= 1 + 1e-12
    assert np.all(np.diag(a) >= 0)                             # the poles 1/gamma > 0
    # L-stable: R(z) -> 0 as z -> -infinity
    assert abs(stability(a, b, -1e6)) < 1e-5
    assert abs(stability(a, b, -1e12)) < 1e-11


def _exact(k, c, h, y0, t):
    """The solution of h q'' + c q' + k q = 0 (underdamped) at t."""
    w0, zeta = math.sqrt(k / h), c / (2 * math.sqrt(k * h))
    wd = w0 * math.sqrt(1 - zeta**2)
    q0, v0 = y0
    decay = math.exp(-zeta * w0 * t)
    B = (v0 + zeta * w0 * q0) / wd
    q = decay * (q0 * math.cos(wd * t) + B * math.sin(wd * t))
    v = decay * ((-zeta * w0) * (q0 * math.cos(wd * t) + B * math.sin(wd * t))
                 + wd * (-q0 * math.sin(wd * t) + B * math.cos(wd * t)))
    return np.array([q, v])


def test_fixed_step_convergence_of_order_3(esdirk):
    """Halving the step divides the error at t = 1 by 2^3: the observed order is 3 within 0.2
    (the integrator's own stages, Newton solve by blocks and step bookkeeping)."""
    k, c, h, y0 = 40.0, 0.4, 1.0, (1.0, 0.0)
    exact = _exact(k, c, h, y0, 1.0)
    errors = []
    for steps in (80, 160, 320, 640):
        status, y, taken = run_fixed(esdirk, k, c, h, y0, 1.0, 1.0 / steps)
        assert status == 0 and abs(taken - steps) <= 1, (status, taken, steps)
        errors.append(np.abs(y - exact).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 3) < 0.2), (errors, orders)


def test_a_mode_with_lambda_h_of_minus_1e6_is_gone_after_one_step(esdirk, tableau):
    """h q'' + c q' + k q = 0 with roots -1 and -a (a = 1e6 / step): started on the stiff mode,
    one step leaves |R(-1e6)| of it, as the tableau says; the slow mode is kept."""
    a_, b, *_ = tableau
    step = 1e-2
    a = 1e6 / step
    k, c, h = a, 1 + a, 1.0            # (s + 1)(s + a)
    y0 = np.array([1.0, -a])
    status, y, _ = run_fixed(esdirk, k, c, h, y0, step, step)   # the stiff mode
    growth = stability(a_, b, -1e6)
    assert status == 0 and abs(growth) < 1e-5              # |R(-1e6)| = 2.9e-6
    # the state after the step: R(-1e6) times the start (the velocity carries the mode; the
    # position, 1e-8 of the state's size, is at rounding level)
    assert abs(y[1] / y0[1] - growth) < 1e-3 * abs(growth), (y, growth)
    assert np.linalg.norm(y) / np.linalg.norm(y0) < 1e-5, y
    status, y, _ = run_fixed(esdirk, k, c, h, (1.0, -1.0), step, step)  # the slow mode
    assert status == 0 and abs(y[0] - math.exp(-step)) < 1e-8, y


def run_fixed_calls(esdirk, k, c, h, y0, t_end, step, residual):
    y0 = (ctypes.c_double * 2)(*y0)
    out = (ctypes.c_double * 2)()
    steps, calls = ctypes.c_long(), (ctypes.c_long * 2)()
    status = esdirk.esdirk_run_fixed_calls(k, c, h, y0, t_end, step, residual, out,
                                           ctypes.byref(steps), calls)
    return status, np.array(out[:]), steps.value, tuple(calls)


def test_newton_on_the_residual_of_the_equations_of_motion(esdirk):
    """ccdyn_esdirk_set_residual (the compiled loop's: inverse dynamics in place of forward
    dynamics in Newton's iteration): on h q'' + c q' + k q = 0 the steps are those of Newton
    on f to rounding, still of order 3, and f is evaluated only once, for the first stage of
    the first step; the residual once per iteration."""
    k, c, h, y0 = 40.0, 0.4, 2.0, (1.0, 0.3)
    exact = _exact(k, c, h, y0, 1.0)
    errors = []
    for steps in (80, 160, 320):
        status, on_f, taken, (f_calls, r_calls) = run_fixed_calls(esdirk, k, c, h, y0, 1.0,
                                                                  1.0 / steps, 0)
        assert status == 0 and r_calls == 0 and f_calls >= 3 * taken
        status, on_r, taken_r, (f_calls, r_calls) = run_fixed_calls(esdirk, k, c, h, y0, 1.0,
                                                                    1.0 / steps, 1)
        assert status == 0 and taken_r == taken
        assert f_calls == 1 and r_calls >= 3 * taken, (f_calls, r_calls, taken)
        np.testing.assert_allclose(on_r, on_f, rtol=1e-12, atol=1e-14)
        errors.append(np.abs(on_r - exact).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 3) < 0.2), (errors, orders)
