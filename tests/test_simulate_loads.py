"""simulate with a tip wrench and a moving base in the compiled loop (CVODE) and in solve_ivp
(in simulate), and the analytic Jacobian of the right-hand side that
Newton's method uses.

The compiled loop is checked against the independent solve_ivp path (the public Python API,
robot.forward_dynamics with tip_wrench / base_motion, robot.at_base_pose), and both against
physics: a base at constant velocity moves the robot like a fixed one (Galilean), a base
turning about the gravity axis is stationary in the base frame, and the work of the actuators,
the tip wrench and the damping equals the change of energy along a trajectory. The Jacobian
each integrator uses is compared with central differences of its own right-hand side."""
import warnings

import numpy as np
import pytest

from ccdyn_gen import Robot, Segment, paper_case
from ccdyn_gen.simulation import cvode
from ccdyn_gen.simulation.solvers import ivp
from ccdyn_gen.simulation.results import SimulationStopped
from ccdyn_gen.simulation.simulate import simulate
from ccdyn_gen.simulation.trajectory import Trajectory, relative_error


@pytest.fixture(scope="module", autouse=True)
def loaded():
    # no skip: scikit-sundae is a pinned dependency, and a link failure of the new SUNDIALS
    # prototypes (CVodeSetJacFn, SUNDenseMatrix_Data) must fail here, not hide
    return cvode.load_integrator()


TIGHT = dict(rtol=1e-9, atol=1e-11)
G_AXIS = np.array([0.0, 1.0, 0.0])   # the paper's gravity is -9.8067 along y


def _rot(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


R0 = _rot([0.3, 0.2, 1.0], 0.4)
P0 = np.array([0.1, -0.2, 0.3])


def _robot(**options):
    robot, q0, qd0, tau = paper_case("out-of-plane", **options)
    return robot.with_options(base_rotation=R0, base_position=P0), q0, qd0, tau


def _tilting_base(t):
    """A moving base, pose and rates consistent: turning about the world x axis with angle
    1.5 t + t^2 (omega = 1.5 + 2 t, alpha = 2), the base point accelerating uniformly."""
    x = np.array([1.0, 0.0, 0.0])
    a_lin, v0 = np.array([0.3, 0.5, 0.0]), np.array([0.2, 0.0, -0.1])
    R = _rot(x, 1.5 * t + t * t) @ R0
    p = P0 + v0 * t + a_lin * t * t / 2
    return R, p, np.r_[(1.5 + 2 * t) * x, 2 * x, a_lin]


WRENCH = np.array([0.4, -1.0, 0.3, 0.02, 0.05, -0.03])
LOADS = {
    "constant wrench": dict(tip_wrench=WRENCH),
    "callable wrench": dict(tip_wrench=lambda t, q, qd: WRENCH * np.cos(8 * t)
                            + np.r_[0.0, -0.5 * qd[0], 0.0, 0.0, 0.0, 0.0]),
    "constant base motion": dict(base_motion=np.r_[0.0, 1.0, 0.5, 0.0, 0.0, 0.3, 0.5, 0.0,
                                                   -0.2]),
    "moving base": dict(base_motion=_tilting_base),
}


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return fn(*args, **kwargs)


#: The span of the comparisons with solve_ivp (its right-hand side is Python: a tight LSODA
#: run costs about 0.3 s of CPU per 10 ms simulated, and with a moving base, which builds the
#: robot at its pose in every evaluation, 3 to 7 s per 10 ms: that one runs 15 ms, where the
#: load still changes the motion by 2e-3)
SPAN = 0.04
SPAN_MOVING_BASE = 0.015


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("chart", ["bending", "paper"])
@pytest.mark.parametrize("name", list(LOADS))
def test_compiled_loop_equals_solve_ivp_with_loads(name, chart):
    robot, q0, qd0, tau = _robot()
    kw = dict(actuation=tau, progress=False, chart=chart, **TIGHT, **LOADS[name])
    span = SPAN_MOVING_BASE if name == "moving base" else SPAN
    a = simulate(robot, q0, qd0, span, integrator="cvode", **kw)
    b = simulate(robot, q0, qd0, span, integrator="solve_ivp", method="LSODA", **kw)
    assert a.status == 0 and b.status == 0
    assert a.solver["integrator"] == "compiled" and b.solver["integrator"] == "solve_ivp"
    # the analytic Jacobian covers constant loads, not callables
    assert a.solver["jacobian"] == ("difference" if "callable" in name or name == "moving base"
                                    else "analytic")
    assert relative_error(a.t, a.q, b.t, b.q) < 2e-6
    free = simulate(robot, q0, qd0, span, integrator="cvode", actuation=tau, progress=False,
                    chart=chart, **TIGHT)
    assert relative_error(free.t, free.q, b.t, b.q) > 1e-3   # the load matters
    if name == "moving base":
        for traj in (a, b):
            assert traj.moving_base and traj.base_rotation.shape == (len(traj.t), 3, 3)
            k = len(traj.t) // 2
            R, p, _ = _tilting_base(traj.t[k])
            assert np.allclose(traj.base_rotation[k], R, atol=1e-15)
            assert np.allclose(traj.base_position[k], p, atol=1e-15)
            # the potential at each sample's pose (T is relative to the base frame)
            at = robot.at_base_pose(R, p)
            assert np.isclose(traj.potential[k], at.energy(traj.q[k], traj.qd[k])[1],
                              rtol=1e-12)
    else:
        assert a.base_rotation is None and b.base_rotation is None


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_moving_base_on_the_numpy_backend():
    """The solve_ivp path of the NumPy backend (robot.at_base_pose per evaluation) against
    the compiled loop."""
    robot, q0, qd0, tau = _robot(backend="numpy")
    kw = dict(actuation=tau, progress=False, base_motion=_tilting_base,
              tip_wrench=LOADS["callable wrench"]["tip_wrench"], **TIGHT)
    a = simulate(robot, q0, qd0, 0.005, integrator="cvode", **kw)
    b = simulate(robot, q0, qd0, 0.005, integrator="solve_ivp", method="LSODA", **kw)
    assert a.status == 0 and b.status == 0 and robot.backend == "numpy"
    assert relative_error(a.t, a.q, b.t, b.q) < 2e-6


@pytest.mark.parametrize("integrator", ["cvode", "solve_ivp"])
def test_base_at_constant_velocity_moves_like_a_fixed_one(integrator):
    """Galilean invariance: a base translating at constant velocity (pose moving linearly,
    zero acceleration and rotation) gives the motion of a fixed base; the drawn backbone is
    the fixed one shifted by v t."""
    robot, q0, qd0, tau = _robot()
    v = np.array([0.4, -0.2, 1.0])
    options = dict(actuation=tau, progress=False, integrator=integrator,
                   jacobian="difference", duration=0.1)
    if integrator == "solve_ivp":
        options.update(method="LSODA", duration=SPAN_MOVING_BASE)
    d = options.pop("duration")
    moving = simulate(robot, q0, qd0, d, base_motion=lambda t: (R0, P0 + v * t, np.zeros(9)),
                      **options)
    fixed = simulate(robot, q0, qd0, d, **options)
    assert moving.status == 0 and moving.moving_base and not fixed.moving_base
    np.testing.assert_allclose(moving.q, fixed.q, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(moving.base_position, P0 + np.outer(moving.t, v), atol=1e-15)
    k = len(moving.t) - 1
    shape = robot.at_base_pose(moving.base_rotation[k], moving.base_position[k]).backbone(
        moving.q[k])
    np.testing.assert_allclose(shape, robot.backbone(fixed.q[k]) + v * moving.t[k],
                               atol=1e-14)
    # a constant velocity adds nothing to the energy of the relative motion; V follows p
    np.testing.assert_allclose(moving.kinetic, fixed.kinetic, rtol=1e-11)
    mass = sum(seg.mass for seg in robot.segments)
    np.testing.assert_allclose(moving.potential - fixed.potential,
                               -mass * robot.gravity @ np.outer(v, moving.t), rtol=1e-9,
                               atol=1e-12)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("integrator", ["cvode", "solve_ivp"])
def test_base_turning_about_the_gravity_axis_is_stationary_in_the_base_frame(integrator):
    """A base whose pose turns at a constant rate about the vertical (gravity) axis sees the
    same gravity and rotation in its own frame at every instant: the same motion as the
    constant rates at the fixed pose. About a horizontal axis the pose matters (shown in the
    compiled loop; solve_ivp's moving base is the costly one, SPAN_MOVING_BASE)."""
    robot, q0, qd0, tau = _robot()
    rate, d = 2.0, 0.1 if integrator == "cvode" else SPAN_MOVING_BASE
    extra = dict(method="LSODA") if integrator == "solve_ivp" else {}
    kw = dict(actuation=tau, progress=False, integrator=integrator, **TIGHT, **extra)
    turning = simulate(robot, q0, qd0, d, base_motion=lambda t: (
        _rot(G_AXIS, rate * t) @ R0, P0, np.r_[rate * G_AXIS, 0, 0, 0, 0, 0, 0]), **kw)
    steady = simulate(robot, q0, qd0, d, base_motion=np.r_[rate * G_AXIS, np.zeros(6)],
                      **kw)
    assert turning.moving_base and not steady.moving_base
    assert relative_error(turning.t, turning.q, steady.t, steady.q) < 1e-7
    if integrator == "solve_ivp":
        return
    x = np.array([1.0, 0.0, 0.0])
    tilting = simulate(robot, q0, qd0, d, base_motion=lambda t: (
        _rot(x, rate * t) @ R0, P0, np.r_[rate * x, 0, 0, 0, 0, 0, 0]), **kw)
    steady_x = simulate(robot, q0, qd0, d, base_motion=np.r_[rate * x, np.zeros(6)], **kw)
    assert relative_error(tilting.t, tilting.q, steady_x.t, steady_x.q) > 1e-4


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_power_balance_with_a_tip_wrench_along_the_trajectory():
    """E(t) - E(0) = integral of qd . (J_act^T tau + J_tip^T w - tau_dmp) dt along a run of
    the compiled loop with a state-dependent tip wrench, a payload and damping."""
    from scipy.integrate import cumulative_simpson
    robot, q0, qd0, tau = paper_case("out-of-plane", tip_mass=0.05,
                                     tip_offset=[0.0, 0.01, 0.02])
    wrench = LOADS["callable wrench"]["tip_wrench"]
    t_eval = np.linspace(0.0, 0.3, 3001)
    traj = simulate(robot, q0, qd0, 0.3, actuation=tau, tip_wrench=wrench, t_eval=t_eval,
                    progress=False, rtol=1e-10, atol=1e-12)
    assert traj.status == 0 and traj.solver["integrator"] == "compiled"
    q, qd = traj.q, traj.qd
    w = np.array([wrench(t, qk, qdk) for t, qk, qdk in zip(traj.t, q, qd)])
    terms = robot.load_terms(q, qd, np.zeros_like(q), tip_wrench=w)   # no qdd in these two
    forces = (np.einsum("kji,kj->ki", robot.actuator_jacobian(q), traj.tau)
              - terms["external"] - terms["damping"])
    power = np.einsum("ki,ki->k", qd, forces)
    work = cumulative_simpson(power, x=traj.t, initial=0.0)
    flows = cumulative_simpson(np.abs(power), x=traj.t, initial=0.0)[-1]
    external = cumulative_simpson(np.abs(np.einsum("ki,ki->k", qd, terms["external"])),
                                  x=traj.t, initial=0.0)[-1]
    assert external > 0.05 * flows   # the wrench does a good part of the work
    assert np.abs(traj.energy - traj.energy[0] - work).max() < 1e-5 * flows


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_loads_in_a_batch_and_in_files(tmp_path):
    robot, q0, qd0, tau = _robot()
    q0s = np.stack([q0, robot.state_from_curvature([0.12, 0.14], [-1.5, -1.6])])
    batch = simulate(robot, q0s, None, 0.05, actuation=tau, progress=False,
                     base_motion=_tilting_base, tip_wrench=WRENCH, threads=2)
    for b in range(2):
        single = simulate(robot, q0s[b], None, 0.05, actuation=tau, progress=False,
                          base_motion=_tilting_base, tip_wrench=WRENCH)
        np.testing.assert_array_equal(batch[b].q, single.q)
        np.testing.assert_array_equal(batch[b].base_rotation, single.base_rotation)
    back = Trajectory.load(batch[0].save(tmp_path / "moving.npz"))
    np.testing.assert_array_equal(back.base_rotation, batch[0].base_rotation)
    np.testing.assert_array_equal(back.base_position, batch[0].base_position)
    assert back.solver["loads"] == {"tip_wrench": WRENCH.tolist(), "base_motion": "callable"}


@pytest.mark.parametrize("integrator", ["cvode", "solve_ivp"])
def test_bad_loads_raise_clear_errors(integrator):
    robot, q0, qd0, tau = _robot()
    kw = dict(actuation=tau, progress=False, integrator=integrator)
    with pytest.raises(ValueError, match=r"tip_wrench must have shape \(6,\)"):
        simulate(robot, q0, qd0, 0.01, tip_wrench=np.zeros(3), **kw)
    with pytest.raises(ValueError, match="base_motion must be finite"):
        simulate(robot, q0, qd0, 0.01, base_motion=[np.nan] + [0.0] * 8, **kw)
    with pytest.raises(ValueError, match=r"tip_wrench\(t, q, qd\) at t = .* shape \(6,\)"):
        simulate(robot, q0, qd0, 0.01, tip_wrench=lambda t, q, qd: np.zeros(5), **kw)
    with pytest.raises(ValueError, match="R_base must be a rotation matrix"):
        simulate(robot, q0, qd0, 0.01, base_motion=lambda t: (2 * np.eye(3), P0, np.zeros(9)),
                 **kw)
    with pytest.raises(ValueError, match=r"must return \(9,\) rates"):
        simulate(robot, q0, qd0, 0.01, base_motion=lambda t: np.zeros(4), **kw)

    def boom(t, q, qd):
        if t > 0.005:
            raise KeyError("boom")
        return WRENCH
    # an exception the callable raises ends the run with a status (its return values above
    # are bad input and raise)
    with pytest.warns(SimulationStopped, match="the tip_wrench callable raised KeyError"):
        stopped = simulate(robot, q0, qd0, 0.01, tip_wrench=boom, **kw)
    assert stopped.status == -1 and "'boom'" in stopped.message
    assert 0 < stopped.t[-1] <= 0.0051


# ---- the analytic Jacobian ------------------------------------------------------------------
def _central(f, y, h=1e-6):
    return np.stack([(f(y + h * max(1.0, abs(y[c])) * e) - f(y - h * max(1.0, abs(y[c])) * e))
                     / (2 * h * max(1.0, abs(y[c]))) for c, e in enumerate(np.eye(y.size))],
                    axis=1)


def _assert_jacobian(J, Jfd, n):
    # [[0, I], [dqdd/dq, dqdd/dqd]]: the kinematic half exactly, the dynamic half per row
    np.testing.assert_array_equal(J[:n], np.eye(n, 2 * n, k=n))
    scale = np.abs(J[n:]).max(axis=1, keepdims=True)
    assert np.all(np.abs(J[n:] - Jfd[n:]) <= 1e-6 * scale), np.abs(J[n:] - Jfd[n:]).max()


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_compiled_jacobian_with_constant_loads_equals_differences_of_its_rhs(coordinates):
    """A constant tip wrench and base motion: the analytic Jacobian (the _ext derivatives)
    against central differences of the compiled right-hand side with the same loads."""
    robot, q0, qd0, tau = paper_case("out-of-plane", coordinates=coordinates)
    rng = np.random.default_rng(9)
    n = robot.n_dof
    q = robot.state_from_curvature(rng.uniform(0.5, 3.0, 2), rng.uniform(-3, 3, 2))
    qd = rng.normal(size=n) * 0.3
    loads = dict(tip_wrench=WRENCH, base_motion=LOADS["constant base motion"]["base_motion"])
    ydot, J = cvode.evaluate(robot, 0.0, q, qd, tau, **loads)
    np.testing.assert_allclose(ydot[n:], robot.forward_dynamics(q, qd, tau, **loads),
                               rtol=1e-12)
    Jfd = _central(lambda z: cvode.evaluate(robot, 0.0, z[:n], z[n:], tau,
                                            jacobian="difference", **loads)[0], np.r_[q, qd])
    _assert_jacobian(J, Jfd, n)
    free = cvode.evaluate(robot, 0.0, q, qd, tau)[1]
    # the loads change it, by far more than the analytic Jacobian differs from differences
    assert np.abs(J - free).max() > 100 * np.abs(J - Jfd)[n:].max()


ROBOTS = [dict(coordinates="paper"), dict(coordinates="bending"),
          dict(coordinates="bending", mass_model="paper", damping_model="isotropic"),
          dict(coordinates="paper", tip_mass=0.1, tip_offset=[0.01, 0.0, 0.02])]


@pytest.mark.parametrize("options", ROBOTS, ids=lambda o: "-".join(map(str, o.values())))
def test_compiled_jacobian_equals_differences_of_its_rhs(options):
    """The matrix CVODE gets (the same C functions, ccdyn_cvode_evaluate) against central
    differences of the compiled right-hand side, and against robot.linearize."""
    robot, q0, qd0, tau = paper_case("out-of-plane", **options)
    rng = np.random.default_rng(5)
    n = robot.n_dof
    q = robot.state_from_curvature(rng.uniform(0.5, 3.0, 2), rng.uniform(-3, 3, 2))
    qd = rng.normal(size=n) * 0.3
    y = np.r_[q, qd]
    ydot, J = cvode.evaluate(robot, 0.0, q, qd, tau)
    np.testing.assert_allclose(ydot[n:], robot.forward_dynamics(q, qd, tau), rtol=1e-13)
    Jfd = _central(lambda z: cvode.evaluate(robot, 0.0, z[:n], z[n:], tau,
                                            jacobian="difference")[0], y)
    _assert_jacobian(J, Jfd, n)
    np.testing.assert_allclose(J, robot.linearize(q, qd, tau)[0], rtol=1e-12,
                               atol=1e-12 * np.abs(J).max())


@pytest.mark.parametrize("method", ["Radau", "BDF", "LSODA"])
def test_solve_ivp_gets_the_analytic_jacobian(monkeypatch, method):
    """The jac simulate hands to solve_ivp (a paper-chart robot integrated in the bending
    chart) against central differences of the rhs it integrates."""
    seen = {}
    real = ivp.solve

    def spy(robot, *args, jac=None, **kwargs):
        seen.update(robot=robot, jac=jac)
        return real(robot, *args, jac=jac, **kwargs)

    monkeypatch.setattr(ivp, "solve", spy)
    robot, q0, qd0, tau = paper_case("out-of-plane")
    traj = simulate(robot, q0, qd0, 0.01, actuation=tau, progress=False,
                    integrator="solve_ivp", method=method, jacobian="analytic")
    assert traj.solver["jacobian"] == "analytic" and seen["jac"] is not None
    run_robot, n = seen["robot"], robot.n_dof
    assert run_robot.coordinates == "bending"
    rng = np.random.default_rng(6)
    u = run_robot.state_from_curvature(rng.uniform(0.5, 3.0, 2), rng.uniform(-3, 3, 2))
    y = np.r_[u, rng.normal(size=n) * 0.3]
    Jfd = _central(lambda z: np.r_[z[n:], run_robot.forward_dynamics(z[:n], z[n:], tau)], y)
    _assert_jacobian(seen["jac"](0.0, y), Jfd, n)


@pytest.mark.parametrize("case", ["free-fall", "in-plane", "out-of-plane", "straight-sag"])
@pytest.mark.parametrize("method", ["adams", "bdf"])
def test_compiled_loop_with_and_without_the_analytic_jacobian(case, method):
    robot, q0, qd0, tau = paper_case(case)
    runs = {jac: simulate(robot, q0, qd0, 0.3, actuation=tau, progress=False, method=method,
                          jacobian=jac, rtol=1e-8, atol=1e-10)
            for jac in ("analytic", "difference")}
    a, d = runs["analytic"], runs["difference"]
    assert a.status == 0 and d.status == 0
    assert a.solver["jacobian"] == "analytic" and d.solver["jacobian"] == "difference"
    assert a.stats["rhs_jacobian"] == 0 and d.stats["rhs_jacobian"] > 0
    assert a.stats["derivative_calls"] == a.stats["jacobian_evaluations"] > 0
    assert d.stats["derivative_calls"] == 0
    # (absolute, on the scale of q: straight-sag is planar, tx ~ 0, and the difference
    # quotients' noise drives tx to ~1e-8 where the analytic Jacobian keeps it at 0)
    assert np.abs(a.q - d.q).max() < 1e-6 * np.abs(d.q).max()


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("method", ["Radau", "BDF", "LSODA"])
def test_solve_ivp_with_and_without_the_analytic_jacobian(method):
    robot, q0, qd0, tau = paper_case("in-plane")
    runs = {jac: simulate(robot, q0, qd0, 0.03, actuation=tau, progress=False,
                          integrator="solve_ivp", method=method, jacobian=jac, rtol=1e-8,
                          atol=1e-10) for jac in ("analytic", "difference")}
    a, d = runs["analytic"], runs["difference"]
    assert a.status == 0 and d.status == 0 and a.stats["njev"] > 0
    assert relative_error(a.t, a.q, d.t, d.q) < 1e-6


def test_jacobian_defaults_and_errors():
    robot, q0, qd0, tau = paper_case("in-plane")
    run = lambda **kw: _quiet(simulate, robot, q0, qd0, 0.005, progress=False, **kw)  # noqa
    assert run(actuation=tau).solver["jacobian"] == cvode.DEFAULT_JACOBIAN
    assert run(actuation=lambda t, q, qd: tau).solver["jacobian"] == "difference"
    assert run(actuation=tau, tip_wrench=WRENCH).solver["jacobian"] == cvode.DEFAULT_JACOBIAN
    assert run(actuation=tau, tip_wrench=lambda t, q, qd: WRENCH).solver["jacobian"] == \
        "difference"
    assert run(actuation=tau, nonlinear="fixed-point", max_steps=50).solver.get(
        "jacobian") is None
    assert "jacobian" not in run(actuation=tau, integrator="solve_ivp",
                                 method="RK45").solver
    from ccdyn_gen.simulation.simulate import SOLVE_IVP_DEFAULT_JACOBIAN
    assert run(actuation=tau, integrator="solve_ivp").solver["jacobian"] == \
        SOLVE_IVP_DEFAULT_JACOBIAN
    with pytest.raises(ValueError, match="jacobian must be one of"):
        run(actuation=tau, jacobian="exact")
    with pytest.raises(ValueError, match="needs a constant actuation and a constant"):
        run(actuation=lambda t, q, qd: tau, jacobian="analytic")
    with pytest.raises(ValueError, match="needs a constant actuation and a constant"):
        run(actuation=tau, base_motion=lambda t: np.zeros(9), jacobian="analytic")
    with pytest.raises(ValueError, match="needs nonlinear='newton'"):
        run(actuation=tau, nonlinear="fixed-point", jacobian="analytic")
    with pytest.raises(ValueError, match="needs an implicit solve_ivp method"):
        run(actuation=tau, integrator="solve_ivp", method="RK45", jacobian="analytic")
    with pytest.raises(ValueError, match="not both"):
        run(actuation=tau, integrator="solve_ivp", method="Radau", jacobian="analytic",
            jac=lambda t, y: np.eye(12))


def test_analytic_jacobian_at_the_edge_of_the_valid_region():
    """No edge events: the undamped free fall in the paper chart runs towards straight until
    the dynamics (or its derivatives) fail; the run ends there with the valid part, as with
    difference quotients (tests/test_integrator.py), never an exception or NaN."""
    _, q0, qd0, _ = paper_case("free-fall")
    robot = Robot([Segment.paper(damping=0.0)] * 2)
    res = cvode.integrate(robot, q0, qd0, 0.1, None, np.linspace(0, 0.1, 1001), events=[],
                          jacobian="analytic")
    assert res.jacobian == "analytic" and res.stats["derivative_calls"] > 0
    assert res.status == -1 and res.run_status == cvode.RUN_DYNAMICS_FAILED
    assert "dynamics failed" in res.message and 0.009 < res.t[-1] < 0.0105
    assert np.isfinite(res.q).all() and (res.q[:, 0::3] > 0).all()


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_at_base_pose_is_the_robot_built_at_that_pose(backend):
    robot, q0, qd0, tau = _robot(backend=backend)
    R, p = _rot([0.0, 1.0, 1.0], 0.7), np.array([1.0, 2.0, -0.5])
    moved, built = robot.at_base_pose(R, p), robot.with_options(base_rotation=R, base_position=p)
    np.testing.assert_array_equal(moved.params, built.params)
    assert not moved.params.flags.writeable and robot.params[3:12].tolist() == R0.ravel().tolist()
    qd = np.full(robot.n_dof, 0.1)
    np.testing.assert_array_equal(moved.forward_dynamics(q0, qd, tau),
                                  built.forward_dynamics(q0, qd, tau))
    np.testing.assert_array_equal(moved.backbone(q0), built.backbone(q0))
    with pytest.raises(ValueError, match="base_rotation must be a rotation matrix"):
        robot.at_base_pose(2 * R, p)
    with pytest.raises(ValueError, match=r"base_position must have shape \(3,\)"):
        robot.at_base_pose(R, p[:2])


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("integrator", ["cvode", "solve_ivp"])
def test_per_state_loads_in_a_batch(integrator):
    """tip_wrench (B, 6) and base_motion (B, 9): each state its own, equal to its single run."""
    robot, q0, qd0, tau = _robot()
    q0s = np.stack([q0, robot.state_from_curvature([0.12, 0.14], [-1.5, -1.6])])
    wrenches = np.stack([WRENCH, -2 * WRENCH])
    rates = np.stack([np.r_[0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0], np.zeros(9)])
    extra = dict(method="LSODA") if integrator == "solve_ivp" else {}
    kw = dict(actuation=tau, progress=False, integrator=integrator, **extra)
    batch = simulate(robot, q0s, None, 0.02, tip_wrench=wrenches, base_motion=rates, **kw)
    for b in range(2):
        single = simulate(robot, q0s[b], None, 0.02, tip_wrench=wrenches[b],
                          base_motion=rates[b], **kw)
        np.testing.assert_array_equal(batch[b].q, single.q)
        assert batch[b].solver["loads"]["tip_wrench"] == wrenches[b].tolist()
    assert np.abs(batch[0].q[-1] - simulate(robot, q0s[0], None, 0.02, tip_wrench=wrenches[1],
                                            base_motion=rates[1], **kw).q[-1]).max() > 1e-6
    with pytest.raises(ValueError, match=r"tip_wrench must have shape \(6,\) or \(2, 6\)"):
        simulate(robot, q0s, None, 0.02, tip_wrench=np.zeros((3, 6)), **kw)
    with pytest.raises(ValueError, match=r"tip_wrench must have shape \(6,\)"):
        simulate(robot, q0, None, 0.02, tip_wrench=wrenches, **kw)
