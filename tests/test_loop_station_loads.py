"""Loads at stations in the compiled loop (csrc/ccdyn_loop_stations.c, ccdyn_cvode.h's
ccdyn_cvode_set_station_loads / ccdyn_cvode_set_generalized_force; handle.py's keywords
station_loads= and generalized_force=): the right-hand side adds sum_k J(s_k)^T [F_k; M_k],
the analytic Jacobian their stiffness, and a run equals solve_ivp of the same right-hand side
written in Python with robot.jacobian."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ccdyn_gen import Robot
from ccdyn_gen.core import stations
from ccdyn_gen.simulation.solvers import compiled

pytestmark = pytest.mark.skipif(not compiled.available()[0], reason="compiled loop unavailable")

WRENCH = np.array([0.4, -0.3, 0.2, 0.01, 0.02, -0.015])


@pytest.fixture(scope="module")
def robot():
    return Robot.paper(2, backend="c", coordinates="bending")


def state(robot):
    q = np.array([0.2, -0.1, 0.245, 0.3, 0.15, 0.235])
    qd = np.array([0.1, 0.2, 0.01, -0.3, 0.1, -0.02])
    return q, qd


def mid(robot, s_fraction=0.37):
    s = s_fraction * robot.rest_lengths().sum()
    index, x, _ = stations.locate(s, robot.rest_lengths())
    return s, index, x


def python_rhs(robot, s, wrench, body=False):
    """ydot of the same loads through the Python API: qdd = FD + H^-1 J(s)^T w."""
    def f(t, y):
        n = robot.n_dof
        q, qd = y[:n], y[n:]
        w = np.array(wrench, dtype=float)
        if body:
            R = robot.pose(q, s)[1]
            w = np.concatenate([R @ w[:3], R @ w[3:]])
        gen = robot.jacobian(q, s).T @ w
        qdd = robot.forward_dynamics(q, qd, np.zeros(n)) + np.linalg.solve(
            robot.mass_matrix(q), gen)
        return np.concatenate([qd, qdd])
    return f


@pytest.mark.parametrize("body", [False, True])
def test_the_loop_right_hand_side_adds_the_station_wrench(robot, body):
    s, index, x = mid(robot)
    q, qd = state(robot)
    loads = (index, x, WRENCH[None, :], np.array([body]))
    ydot, _ = compiled.evaluate(robot, 0.0, q, qd, station_loads=loads, jacobian="difference")
    expected = python_rhs(robot, s, WRENCH, body)(0.0, np.concatenate([q, qd]))
    np.testing.assert_allclose(ydot, expected, rtol=1e-11, atol=1e-11)
    plain, _ = compiled.evaluate(robot, 0.0, q, qd, jacobian="difference")
    assert np.abs(ydot - plain).max() > 1e-3   # the load matters


def test_the_analytic_jacobian_has_the_station_loads_stiffness(robot):
    s, index, x = mid(robot)
    q, qd = state(robot)
    loads = (index, x, 20 * WRENCH[None, :], np.array([False]))
    y = np.concatenate([q, qd])
    ydot, J = compiled.evaluate(robot, 0.0, q, qd, station_loads=loads)
    h = 1e-6
    numeric = np.empty_like(J)
    for c in range(y.size):
        e = np.zeros_like(y)
        e[c] = h
        plus = compiled.evaluate(robot, 0.0, (y + e)[:6], (y + e)[6:], station_loads=loads,
                                 jacobian="difference")[0]
        minus = compiled.evaluate(robot, 0.0, (y - e)[:6], (y - e)[6:], station_loads=loads,
                                  jacobian="difference")[0]
        numeric[:, c] = (plus - minus) / (2 * h)
    without = compiled.evaluate(robot, 0.0, q, qd)[1]
    assert np.abs(numeric - without)[6:].max() > 100   # the loads change the Jacobian
    # exact: the inverse dynamics' derivatives at the qdd with the loads, their stiffness by
    # central differences in C
    np.testing.assert_allclose(J, numeric, rtol=0, atol=1e-6 * np.abs(numeric).max())


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("method", ["esdirk3", "bdf"])
def test_a_run_with_a_mid_length_station_load_equals_solve_ivp_of_the_same_loads(robot, method):
    s, index, x = mid(robot)
    q, qd = state(robot)
    loads = (index, x, WRENCH[None, :], np.array([False]))
    t_eval = np.linspace(0, 0.1, 6)
    result = compiled.integrate(robot, q, qd, 0.1, t_eval=t_eval, method=method, rtol=1e-10,
                                atol=1e-12, station_loads=loads)
    assert result.status == 0, result.message
    assert result.jacobian == "analytic"
    reference = solve_ivp(python_rhs(robot, s, WRENCH), (0, 0.1), np.concatenate([q, qd]),
                          method="DOP853", t_eval=t_eval, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(result.q, reference.y[:6].T, atol=2e-7)
    free = compiled.integrate(robot, q, qd, 0.1, t_eval=t_eval, method=method, rtol=1e-10,
                              atol=1e-12)
    assert np.abs(free.q - result.q).max() > 1e-4   # the load matters


def test_a_generalized_force_callable_equals_the_station_loads(robot):
    s, index, x = mid(robot)
    q, qd = state(robot)
    calls = []

    def gen(t, q, qd):
        calls.append(t)
        return robot.jacobian(q, s).T @ WRENCH

    t_eval = np.linspace(0, 0.05, 3)
    loads = (index, x, WRENCH[None, :], np.array([False]))
    by_callable = compiled.integrate(robot, q, qd, 0.05, t_eval=t_eval, method="bdf",
                                     rtol=1e-10, atol=1e-12, generalized_force=gen)
    assert by_callable.status == 0, by_callable.message
    assert by_callable.jacobian == "difference" and calls
    by_stations = compiled.integrate(robot, q, qd, 0.05, t_eval=t_eval, method="bdf",
                                     rtol=1e-10, atol=1e-12, station_loads=loads)
    np.testing.assert_allclose(by_callable.q, by_stations.q, atol=1e-8)


def test_a_generalized_force_callable_refuses_the_analytic_jacobian(robot):
    q, qd = state(robot)
    gen = lambda t, q, qd: np.zeros(6)   # noqa: E731
    with pytest.raises(ValueError, match="generalized_force"):
        compiled.integrate(robot, q, qd, 0.01, method="bdf", jacobian="analytic",
                           generalized_force=gen)
    with pytest.raises(ValueError, match="esdirk3"):
        compiled.integrate(robot, q, qd, 0.01, method="esdirk3", generalized_force=gen)
    with pytest.raises(TypeError, match="generalized_force"):
        compiled.integrate(robot, q, qd, 0.01, method="bdf", generalized_force=np.zeros(6))


def test_a_generalized_force_callable_that_fails_ends_the_run(robot):
    q, qd = state(robot)

    def gen(t, q, qd):
        if t > 0.01:
            raise RuntimeError("sensor lost")
        return np.zeros(6)

    result = compiled.integrate(robot, q, qd, 0.05, method="bdf", generalized_force=gen)
    assert result.status == -1
    assert "generalized_force" in result.message and "sensor lost" in result.message
    with pytest.raises(Exception, match="shape"):
        compiled.integrate(robot, q, qd, 0.05, method="bdf",
                           generalized_force=lambda t, q, qd: np.zeros(3))


@pytest.mark.parametrize("loads, error, match", [
    (([2], [0.5], [WRENCH], [False]), ValueError, "index must lie"),
    (([0], [1.5], [WRENCH], [False]), ValueError, "x must lie"),
    (([0], [np.nan], [WRENCH], [False]), ValueError, "x must lie"),
    (([0], [0.5], [WRENCH[:3]], [False]), ValueError, "wrench"),
    (([0], [0.5], [WRENCH * np.inf], [False]), ValueError, "wrench must be finite"),
    (([0], [0.5], [WRENCH], [1]), TypeError, "body must be booleans"),
    (([0.5], [0.5], [WRENCH], [False]), TypeError, "index"),
    (([0], [0.5], [WRENCH]), TypeError, "station_loads must be a tuple"),
])
def test_bad_station_loads_are_refused_by_name(robot, loads, error, match):
    q, qd = state(robot)
    with pytest.raises(error, match=match):
        compiled.integrate(robot, q, qd, 0.01, method="bdf", station_loads=loads)


def test_the_c_setter_refuses_bad_stations(robot):
    """The C checks behind the Python ones (ccdyn_cvode_set_station_loads)."""
    from ccdyn_gen.backends.c.integrator import load_integrator
    from ccdyn_gen.simulation.solvers.handle import Run
    from ccdyn_gen.simulation.loads import Loads
    loaded = load_integrator()
    q, qd = state(robot)
    from ccdyn_gen.simulation.solvers.compiled import check_options
    checked = check_options(12, method="bdf", rtol=1e-6, atol=1e-8, dynamics_method="direct",
                            options={})
    run = Run(loaded, robot, np.concatenate([q, qd]), 1.0, None, Loads(robot, None, None),
              None, method="bdf", rtol=checked["rtol"], atol=checked["atol"],
              entries=checked["entries"], events=[], dynamics_method="direct")
    ffi, lib, ptr = loaded.ffi, loaded.lib, loaded.ffi.from_buffer
    try:
        index, x = np.array([5], dtype=np.intc), np.array([0.5])
        w, body = np.zeros(6), np.zeros(1, dtype=np.intc)
        assert lib.ccdyn_cvode_set_station_loads(run.run, 1, ptr("int[]", index),
                                                 ptr("double[]", x), ptr("double[]", w),
                                                 ptr("int[]", body)) == -4
        assert "index" in run.message()
        index[0], x[0] = 1, 2.0
        assert lib.ccdyn_cvode_set_station_loads(run.run, 1, ptr("int[]", index),
                                                 ptr("double[]", x), ptr("double[]", w),
                                                 ffi.NULL) == -4
        assert lib.ccdyn_cvode_set_station_loads(run.run, -1, ffi.NULL, ffi.NULL, ffi.NULL,
                                                 ffi.NULL) == -4
        assert lib.ccdyn_cvode_set_station_loads(run.run, 0, ffi.NULL, ffi.NULL, ffi.NULL,
                                                 ffi.NULL) == 0
    finally:
        run.close()


def test_station_loads_add_to_a_constant_tip_wrench(robot):
    s, index, x = mid(robot, 0.8)
    q, qd = state(robot)
    tip = np.array([0.0, 0.1, -0.2, 0.0, 0.01, 0.0])
    loads = (index, x, WRENCH[None, :], np.array([False]))
    ydot, J = compiled.evaluate(robot, 0.0, q, qd, station_loads=loads, tip_wrench=tip)
    n = robot.n_dof
    gen = robot.jacobian(q, s).T @ WRENCH
    qdd = robot.forward_dynamics(q, qd, np.zeros(n), tip_wrench=tip) + np.linalg.solve(
        robot.mass_matrix(q), gen)
    np.testing.assert_allclose(ydot, np.concatenate([qd, qdd]), rtol=1e-11, atol=1e-11)
    assert J is not None and np.isfinite(J).all()
