"""The loop's ESDIRKs pinned as methods, apart from step control: their tableaux are
ESDIRK3(2)4L[2]SA and ESDIRK4(3)6L[2]SA of Kennedy and Carpenter (order 3 with an embedded
solution of order 2, and order 4 with one of order 3; stiffly accurate, L-stable), and the
integrator in csrc/ccdyn_esdirk.c, run at a fixed step on a linear oscillator, converges at
the method's order and damps a mode with lambda h = -1e6 to nothing in one step. The driver
tests/c/esdirk_driver.c includes ccdyn_esdirk.c, so the tableaux are read from the code that
runs."""
import ctypes
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from ccdyn_gen.backends.c.build import CSRC

from . import sanitized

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
    handle.esdirk_run_fixed.argtypes = [ctypes.c_int] + [ctypes.c_double] * 3 + [
        ctypes.POINTER(ctypes.c_double), ctypes.c_double, ctypes.c_double,
        ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_long)]
    handle.esdirk_run_fixed_calls.restype = ctypes.c_int
    handle.esdirk_run_fixed_calls.argtypes = [ctypes.c_int] + [ctypes.c_double] * 3 + [
        ctypes.POINTER(ctypes.c_double), ctypes.c_double, ctypes.c_double, ctypes.c_int,
        ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_long),
        ctypes.POINTER(ctypes.c_long)]
    handle.esdirk_tableau.restype = ctypes.c_int
    handle.esdirk_run_pair.restype = ctypes.c_int
    handle.esdirk_run_pair.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_double,
                                       ctypes.POINTER(ctypes.c_double),
                                       ctypes.POINTER(ctypes.c_int)]
    return handle


#: the methods: order -> stages
ORDERS = {3: 4, 4: 6}


@pytest.fixture(scope="module", params=sorted(ORDERS))
def order(request):
    return request.param


@pytest.fixture(scope="module")
def tableau(esdirk, order):
    size = 6
    a, b, bhat, c = (np.zeros(size * size), np.zeros(size), np.zeros(size), np.zeros(size))
    gamma = ctypes.c_double()
    ptr = lambda x: x.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731
    s = esdirk.esdirk_tableau(order, ptr(a), ptr(b), ptr(bhat), ptr(c), ctypes.byref(gamma))
    assert s == ORDERS[order]
    return a[:s * s].reshape(s, s), b[:s], bhat[:s], c[:s], gamma.value


def run_fixed(esdirk, k, c, h, y0, t_end, step, order=3):
    y0 = (ctypes.c_double * 2)(*y0)
    out = (ctypes.c_double * 2)()
    steps = ctypes.c_long()
    status = esdirk.esdirk_run_fixed(order, k, c, h, y0, t_end, step, out,
                                     ctypes.byref(steps))
    return status, np.array(out[:]), steps.value


def stability(a, b, z):
    """R(z), the growth of one step on y' = lambda y (z = lambda h). The method is stiffly
    accurate (b is the last row of A), so R(z) = e_s^T (I - z A)^-1 1: the last stage, with no
    cancellation of 1 + z b^T (...) at large |z|."""
    assert np.array_equal(b, a[-1])
    return np.linalg.solve(np.eye(len(b)) - z * a, np.ones(len(b)))[-1]


def conditions(weights, a, c, order):
    """The order conditions (Butcher's, up to order 4) of these weights: their residuals."""
    out = [weights.sum() - 1, weights @ c - 1 / 2]
    if order >= 3:
        out += [weights @ c**2 - 1 / 3, weights @ a @ c - 1 / 6]
    if order >= 4:
        out += [weights @ c**3 - 1 / 4, weights @ (c * (a @ c)) - 1 / 8,
                weights @ a @ c**2 - 1 / 12, weights @ a @ a @ c - 1 / 24]
    return np.array(out)


def test_the_tableau_has_its_order_and_its_embedded_solution_one_less(tableau, order):
    a, b, bhat, c, gamma = tableau
    assert np.allclose(a.sum(axis=1), c, atol=1e-15)          # row sums are the nodes
    assert np.allclose(np.diag(a)[1:], gamma, rtol=0, atol=0)  # one diagonal (ESDIRK)
    assert a[0, 0] == 0.0 and np.all(np.triu(a, 1) == 0)      # explicit first stage
    assert c[-1] == 1.0                                        # stiffly accurate: b = last row
    assert np.abs(conditions(b, a, c, order)).max() < 1e-14
    assert np.abs(conditions(bhat, a, c, order - 1)).max() < 1e-14
    # the embedded solution is not of the method's order (else the error estimate would be
    # zero)
    assert np.abs(conditions(bhat, a, c, order)).max() > 1e-4
    if order == 3:   # nor is ESDIRK3 of order 4: its error constant is what the step control
        # assumes (err ~ h^4); ESDIRK4's fifth-order conditions are not written out here
        assert np.abs(conditions(b, a, c, 4)).max() > 1e-4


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


def test_fixed_step_convergence_of_the_method_order(esdirk, order):
    """Halving the step divides the error at t = 1 by 2^p: the observed order is the method's
    within 0.2 (the integrator's own stages, Newton solve by blocks and step bookkeeping)."""
    k, c, h, y0 = 40.0, 0.4, 1.0, (1.0, 0.0)
    exact = _exact(k, c, h, y0, 1.0)
    errors = []
    for steps in (80, 160, 320, 640):
        status, y, taken = run_fixed(esdirk, k, c, h, y0, 1.0, 1.0 / steps, order)
        assert status == 0 and abs(taken - steps) <= 1, (status, taken, steps)
        errors.append(np.abs(y - exact).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - order) < 0.2), (errors, orders)


def test_the_order_is_set_before_the_first_step_only(esdirk):
    """ccdyn_esdirk_set_order refuses an order it has no method of, and any order once the
    run has started (the driver counts the calls that did not behave)."""
    assert esdirk.esdirk_set_order_refusals() == 0


def test_a_mode_with_lambda_h_of_minus_1e6_is_gone_after_one_step(esdirk, tableau, order):
    """h q'' + c q' + k q = 0 with roots -1 and -a (a = 1e6 / step): started on the stiff mode,
    one step leaves |R(-1e6)| of it, as the tableau says; the slow mode is kept."""
    a_, b, *_ = tableau
    step = 1e-2
    a = 1e6 / step
    k, c, h = a, 1 + a, 1.0            # (s + 1)(s + a)
    y0 = np.array([1.0, -a])
    status, y, _ = run_fixed(esdirk, k, c, h, y0, step, step, order)   # the stiff mode
    growth = stability(a_, b, -1e6)
    assert status == 0 and abs(growth) < 1e-5              # |R(-1e6)|: 2.9e-6 (order 3)
    # the state after the step: R(-1e6) times the start (the velocity carries the mode; the
    # position, 1e-8 of the state's size, is at rounding level)
    assert abs(y[1] / y0[1] - growth) < 1e-3 * abs(growth), (y, growth)
    assert np.linalg.norm(y) / np.linalg.norm(y0) < 1e-5, y
    status, y, _ = run_fixed(esdirk, k, c, h, (1.0, -1.0), step, step, order)  # slow mode
    assert status == 0 and abs(y[0] - math.exp(-step)) < 1e-8, y


def run_fixed_calls(esdirk, k, c, h, y0, t_end, step, residual, order=3):
    y0 = (ctypes.c_double * 2)(*y0)
    out = (ctypes.c_double * 2)()
    steps, calls = ctypes.c_long(), (ctypes.c_long * 2)()
    status = esdirk.esdirk_run_fixed_calls(order, k, c, h, y0, t_end, step, residual, out,
                                           ctypes.byref(steps), calls)
    return status, np.array(out[:]), steps.value, tuple(calls)


def test_newton_on_the_residual_of_the_equations_of_motion(esdirk, order):
    """ccdyn_esdirk_set_residual (the compiled loop's: inverse dynamics in place of forward
    dynamics in Newton's iteration): on h q'' + c q' + k q = 0 the steps are those of Newton
    on f to rounding, still of the method's order, and f is evaluated only once, for the
    first stage of the first step; the residual once per iteration."""
    implicit = ORDERS[order] - 1
    k, c, h, y0 = 40.0, 0.4, 2.0, (1.0, 0.3)
    exact = _exact(k, c, h, y0, 1.0)
    errors = []
    for steps in (80, 160, 320):
        status, on_f, taken, (f_calls, r_calls) = run_fixed_calls(esdirk, k, c, h, y0, 1.0,
                                                                  1.0 / steps, 0, order)
        assert status == 0 and r_calls == 0 and f_calls >= implicit * taken
        status, on_r, taken_r, (f_calls, r_calls) = run_fixed_calls(esdirk, k, c, h, y0, 1.0,
                                                                    1.0 / steps, 1, order)
        assert status == 0 and taken_r == taken
        assert f_calls == 1 and r_calls >= implicit * taken, (f_calls, r_calls, taken)
        np.testing.assert_allclose(on_r, on_f, rtol=1e-12, atol=1e-14)
        errors.append(np.abs(on_r - exact).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - order) < 0.2), (errors, orders)


def _pair_exact(t, kick):
    """The two oscillators of the driver's esdirk_run_pair at t (k = 40, c = 0.4, F = 5 on
    the second from t = kick; kick < 0: never): (q1, q2, qd1, qd2)."""
    k, c, force = 40.0, 0.4, 5.0
    wd = math.sqrt(k - c * c / 4)

    def free(t, q0, v0):   # q'' + c q' + k q = 0
        a = q0
        b = (v0 + c / 2 * q0) / wd
        e = math.exp(-c / 2 * t)
        q = e * (a * math.cos(wd * t) + b * math.sin(wd * t))
        v = e * (-c / 2 * (a * math.cos(wd * t) + b * math.sin(wd * t))
                 + wd * (-a * math.sin(wd * t) + b * math.cos(wd * t)))
        return q, v
    q1, v1 = free(t, 1.0, 0.3)
    q2 = v2 = 0.0
    if kick >= 0 and t > kick:   # q2 = F/k + the free motion from (-F/k, 0)
        q2, v2 = free(t - kick, -force / k, 0.0)
        q2 += force / k
    return np.array([q1, q2, v1, v2])


@pytest.mark.parametrize("residual", [0, 1])
@pytest.mark.parametrize("kick", [-1.0, 0.5])
def test_newton_leaves_out_a_coordinate_at_rest_and_takes_it_back(esdirk, order, residual,
                                                                  kick):
    """Two uncoupled oscillators, the second at rest at zero: Newton's systems solve on the
    first alone (ccdyn_newton_subspace.h) and the second stays exactly zero; with a force on
    the second from t = 0.5, the right-hand sides are no longer zero there and the run goes
    back to both coordinates. Both end at the exact solution to the tolerances."""
    y = np.zeros(4)
    size = ctypes.c_int()
    status = esdirk.esdirk_run_pair(order, residual, kick,
                                    y.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                                    ctypes.byref(size))
    assert status == 0
    assert size.value == (1 if kick < 0 else 2)
    if kick < 0:
        assert y[1] == 0.0 and y[3] == 0.0
    np.testing.assert_allclose(y, _pair_exact(2.0, kick), atol=2e-6)


@pytest.mark.slow  # a sanitizer build
def test_both_methods_under_address_and_undefined_behaviour_sanitizers(tmp_path):
    """The driver's runs (both orders, Newton on f and on the residual, the order's
    refusals) built with -fsanitize=address,undefined: no error, no leak."""
    main = Path(__file__).with_name("c") / "esdirk_sanitize_main.c"
    run = sanitized.build_and_run(tmp_path / "esdirk_sanitize", [main], [CSRC, DRIVER.parent],
                                  300)
    assert run.stdout == "ok\n", run.stdout
