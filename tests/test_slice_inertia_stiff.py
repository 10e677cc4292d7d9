"""Rotating slices (slice_inertia="disk") on the compiled loop's stiff path: the loop's
iteration matrix H + gamma C + gamma^2 K takes the disks (H, and their share of K and C from
the disks' own derivative kernels), so sections of several arcs with disks take the ESDIRK
(or BDF) with Newton on it, and agree with Adams on the difference Jacobian; the public
derivatives and solve_ivp's analytic Jacobian take them too."""
import warnings

import numpy as np
import pytest

from ccdyn_gen import Robot, Segment, simulate
from ccdyn_gen.simulation import simulate as simulate_module


def _arcs_robot(arcs=2, damping=0.05, **options):
    options = {"coordinates": "bending", **options}
    return Robot([Segment.paper(damping=damping)] * 2, arcs=arcs, damping_model="isotropic",
                 slice_inertia="disk", **options)


def _state(robot, seed=7):
    rng = np.random.default_rng(seed)
    n = robot.n_dof
    q = robot.state_from_curvature(0.13, 0.4) + 1e-3 * rng.standard_normal(n)
    return q, 0.3 * rng.standard_normal(n), 5.0 * rng.standard_normal(robot.n_actuators)


def _c_call(name, robot, q, qd, tau):
    from ccdyn_gen.backends.c.build import load_c_library
    ffi, lib = load_c_library()
    n, N = robot.n_dof, robot.n_segments
    p = np.ascontiguousarray(robot.params, dtype=float)
    out = np.full(3 * n * n, np.nan)
    work = np.empty(lib.ccdyn_derivatives_work_size(N))
    ptr = ffi.from_buffer
    args = [N, 1, ptr("double[]", np.ascontiguousarray(q)),
            ptr("double[]", np.ascontiguousarray(qd)), ptr("double[]", tau), ffi.NULL,
            ptr("double[]", p), ptr("double[]", work), ptr("double[]", out)]
    if name == "ccdyn_forward_dynamics_derivatives_ext":
        args += [ffi.NULL, ffi.NULL]
    return getattr(lib, name)(*args), out.reshape(3, n, n)


@pytest.mark.parametrize("coordinates,mass_model", [("bending", "consistent"),
                                                    ("bending", "paper"),
                                                    ("paper", "consistent")])
def test_the_loop_terms_take_the_disks_with_their_derivatives(coordinates, mass_model):
    """ccdyn_forward_dynamics_terms_ext (the loop's block Newton solve reads it) with disks:
    H is the disks' mass matrix, and -H^-1 K, -H^-1 C are the disk robot's forward-dynamics
    derivatives (against central differences of its forward dynamics: by the rates with a
    large step, exact for its quadratic dependence; by the coordinates to the differences'
    accuracy, coarser in the paper chart near straight), not the plain slices'."""
    robot = _arcs_robot(coordinates=coordinates, mass_model=mass_model, tip_mass=0.05)
    chain = robot.with_options(segments=robot.segments, arcs=1)   # the per-arc forces
    q, qd, tau_act = _state(robot)
    tau = robot._actuation(tau_act)
    status, (K, C, H) = _c_call("ccdyn_forward_dynamics_terms_ext", robot, q, qd, tau)
    assert status == 0
    np.testing.assert_allclose(H, chain.mass_matrix(q), rtol=1e-12, atol=1e-15)
    n = robot.n_dof
    A, B = np.empty((n, n)), np.empty((n, n))
    for c in range(n):
        e = np.zeros(n)
        e[c] = 1e-5
        A[:, c] = (chain.forward_dynamics(q + e, qd, tau)
                   - chain.forward_dynamics(q - e, qd, tau)) / 2e-5
        e[c] = 0.1
        B[:, c] = (chain.forward_dynamics(q, qd + e, tau)
                   - chain.forward_dynamics(q, qd - e, tau)) / 0.2
    by_q, by_qd = (1e-8, 1e-10) if coordinates == "bending" else (1e-6, 1e-7)
    assert np.abs(-np.linalg.solve(H, K) - A).max() < by_q * np.abs(A).max()
    assert np.abs(-np.linalg.solve(H, C) - B).max() < by_qd * np.abs(B).max()
    # the plain slices' derivatives are far off: the disks' own terms are in
    dq, dqd, _ = chain.with_options(slice_inertia="none").forward_dynamics_derivatives(
        q, qd, tau)
    assert np.abs(dqd - B).max() > 1e-2 * np.abs(B).max()


def test_the_public_derivatives_are_the_loop_terms_solved_in_c():
    """ccdyn_forward_dynamics_derivatives_ext with disks (it refused them before their
    derivative kernels): -H^-1 K and -H^-1 C of the loop's terms, the same numbers."""
    robot = _arcs_robot()
    q, qd, tau_act = _state(robot)
    tau = robot._actuation(tau_act)
    status, (dq, dqd, dtau) = _c_call("ccdyn_forward_dynamics_derivatives_ext", robot, q, qd,
                                      tau)
    assert status == 0
    status, (K, C, H) = _c_call("ccdyn_forward_dynamics_terms_ext", robot, q, qd, tau)
    assert status == 0
    for got, want in ((dq, -np.linalg.solve(H, K)), (dqd, -np.linalg.solve(H, C))):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-10 * np.abs(want).max())


def test_the_policy_takes_the_stiff_path_for_disks():
    """Sections of several arcs with disks are stiff (at rest the disks add to H only) and
    take the ESDIRK on the analytic iteration matrix, with the rest of the stiff default."""
    robot = _arcs_robot(arcs=4)
    stiff, reason = simulate_module.stiffness(robot._arc_chain if hasattr(robot, "_arc_chain")
                                              else robot)
    assert stiff and reason.startswith("stiff: the fastest decay")
    plain = simulate_module.stiffness(robot.with_options(slice_inertia="none"))[1]
    assert reason != plain   # the disks' H moves the fastest oscillation
    q0 = robot.state_from_curvature(0.13, 0.0)
    traj = simulate(robot, q0, None, 0.01, progress=False)
    assert traj.status == 0
    assert traj.solver["method"] == "esdirk3" and traj.solver["jacobian"] == "analytic"
    assert traj.solver["rtol"] == simulate_module.STIFF_SOLVER["rtol"]
    assert traj.stats["derivative_calls"] >= 1 and traj.stats["nonlinear_failures"] == 0


def test_disks_on_the_esdirk_and_bdf_agree_with_adams_on_differences():
    """A bent, actuated robot with disks, 0.1 s: the ESDIRK and BDF with Newton on the
    analytic iteration matrix and Adams on the difference Jacobian (what disks ran on before)
    agree to 1e-7 of the tip's motion at tight tolerances, and the defaults (the ESDIRK) to
    half the stiff default's 0.1 mm."""
    robot = _arcs_robot(arcs=2, damping=0.01)
    q0 = robot.state_from_curvature(0.13, 0.4)
    tau = np.array([2.0, -1.0, 0.5, 0.0, 1.0, -0.5])
    runs = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, solver in {
                "esdirk": dict(method="esdirk3", rtol=1e-7, atol=1e-9),
                "bdf": dict(method="bdf", rtol=1e-9, atol=1e-11, jacobian="analytic"),
                "bdf-dense": dict(method="bdf", rtol=1e-9, atol=1e-11, jacobian="analytic",
                                  linear_solver="dense"),
                "adams": dict(method="adams", rtol=1e-10, atol=1e-12,
                              jacobian="difference"),
                "default": {}}.items():
            runs[name] = simulate(robot, q0, None, 0.1, actuation=tau, progress=False,
                                  **solver)
    assert runs["default"].solver["method"] == "esdirk3"
    for name in ("esdirk", "bdf", "bdf-dense"):
        assert runs[name].solver["jacobian"] == "analytic" and runs[name].status == 0
    assert runs["adams"].solver["jacobian"] == "difference"
    tips = {k: robot.tip_position(v.q) for k, v in runs.items()}
    scale = np.abs(tips["adams"] - tips["adams"][0]).max()
    for name in ("esdirk", "bdf", "bdf-dense"):
        assert np.abs(tips[name] - tips["adams"]).max() < 1e-7 * scale + 1e-9, name
    assert np.abs(tips["default"] - tips["adams"]).max() < 5e-5   # 0.05 mm


def test_solve_ivp_takes_the_analytic_jacobian_with_disks():
    """Radau on robot.linearize (exact with the disks' derivative kernels; refused before)
    agrees with Radau on its own differences."""
    robot = _arcs_robot()
    q0 = robot.state_from_curvature(0.13, 0.0)
    runs = {jac: simulate(robot, q0, None, 0.01, integrator="solve_ivp", method="Radau",
                          jacobian=jac, rtol=1e-9, atol=1e-11, progress=False)
            for jac in ("analytic", "difference")}
    assert runs["analytic"].status == 0 and runs["analytic"].solver["jacobian"] == "analytic"
    tips = {k: robot.tip_position(v.q) for k, v in runs.items()}
    scale = np.abs(tips["difference"] - tips["difference"][0]).max()
    assert scale > 1e-4
    assert np.abs(tips["analytic"] - tips["difference"]).max() < 1e-6 * scale


def _release_against_a_tight_run(arcs, slice_inertia, gravity=None):
    """The Cosserat comparison's light-damping release (two sections of `arcs` arcs,
    c = 0.002, straight and horizontal at rest; gravity: the paper's, along -y, unless
    given), 1 s on the defaults and on the ESDIRK at rtol 1e-9: (the defaults' trajectory,
    the tip's Euclidean distance between the two at every 0.01 s)."""
    options = {} if gravity is None else dict(gravity=np.array(gravity, float))
    robot = Robot([Segment.paper(damping=0.002)] * 2, arcs=arcs, coordinates="bending",
                  damping_model="isotropic", slice_inertia=slice_inertia, **options)
    q0 = robot.state_from_curvature(0.0, 0.0)
    t_eval = np.linspace(0.0, 1.0, 101)
    traj = simulate(robot, q0, None, 1.0, t_eval=t_eval, progress=False)
    tight = simulate(robot, q0, None, 1.0, t_eval=t_eval, method="esdirk3", rtol=1e-9,
                     atol=1e-12, progress=False)
    assert traj.solver["method"] == "esdirk3" and traj.status == 0 and tight.status == 0
    distance = np.linalg.norm(robot.tip_position(traj.q) - robot.tip_position(tight.q), axis=1)
    return traj, distance


@pytest.mark.parametrize("slice_inertia", ["none", "disk"])
def test_a_release_towards_minus_y_keeps_the_tip_within_a_tenth_of_a_millimetre(slice_inertia):
    """The Cosserat comparison's light-damping release (ccdyn_studies.cosserat: two sections
    of 8 arcs, c = 0.002, straight and horizontal at rest, gravity along -y), 1 s on the
    defaults: the stiff default (the ESDIRK, also with rotating slices) keeps the tip's
    Euclidean distance from a tight run under 0.1 mm at every output (rtol 3e-5 ended 0.108 mm
    away without the disks, 0.104 mm with them)."""
    traj, distance = _release_against_a_tight_run(8, slice_inertia)
    assert distance.max() < 1e-4
    # Newton keeps its convergence rate over a refactorization for the drift of h: one
    # iteration per stage where the rate allows (3.8 per step with disks; 4.5 when the rate
    # started from 1 at every factorization)
    assert traj.stats["nonlinear_iterations"] <= 4 * traj.stats["steps"]


@pytest.mark.parametrize("arcs,slice_inertia,rtol", [(2, "none", 2e-5), (4, "disk", 3e-5),
                                                     (4, "disk", None)])
def test_the_esdirk_runs_through_the_table1_release(monkeypatch, arcs, slice_inertia, rtol):
    """The Cosserat comparison's release with Table 1's damping (two sections of k arcs,
    c = 0.05, straight at rest, 1 s) on the stiff default. Newton's convergence rate carried
    over from an older factorization let one iteration from a poor predictor pass after a
    rejection, and the run gave up (flag -3: 2 arcs at rtol 2e-5 at t = 0.58 s, 4 arcs with
    disks at the earlier default rtol 3e-5 at t = 0.39 s, 17 error test failures in about 40
    steps); the rate starts from 1 at every new factorization now, as CVODE's does."""
    if rtol is not None:
        monkeypatch.setitem(simulate_module.STIFF_SOLVER, "rtol", rtol)
    robot = Robot([Segment.paper()] * 2, arcs=arcs, coordinates="bending",
                  damping_model="isotropic", slice_inertia=slice_inertia)
    q0 = np.zeros(robot.n_dof)
    q0[2::3] = robot.rest_lengths()
    traj = simulate(robot, q0, None, 1.0, progress=False)
    assert traj.solver["method"] == "esdirk3"
    assert traj.solver["rtol"] == (rtol or simulate_module.STIFF_SOLVER["rtol"])
    assert traj.status == 0 and traj.t[-1] == 1.0
    assert traj.stats["error_test_failures"] < 10


def test_the_loop_jacobian_with_disks_against_differences_of_its_rhs():
    """compiled.evaluate: the dense Jacobian the compiled loop hands CVODE for a disk robot
    (an actuated, moving state) against central differences of the loop's own right-hand
    side."""
    from ccdyn_gen.simulation.solvers import compiled
    robot = _arcs_robot(damping=0.01)
    q, qd, tau_act = _state(robot, seed=11)
    chain, tau = robot.with_options(segments=robot.segments, arcs=1), robot._actuation(tau_act)
    n = robot.n_dof
    ydot, J = compiled.evaluate(chain, 0.0, q, qd, tau)
    assert np.allclose(ydot[n:], robot.forward_dynamics(q, qd, tau_act), rtol=1e-12,
                       atol=1e-12 * np.abs(ydot).max())
    D = np.empty((2 * n, 2 * n))
    y = np.concatenate([q, qd])
    for c in range(2 * n):
        h = 1e-5 if c < n else 0.1   # the rates: quadratic, a large step is exact
        e = np.zeros(2 * n)
        e[c] = h
        D[:, c] = (compiled.evaluate(chain, 0.0, *np.split(y + e, 2), tau)[0]
                   - compiled.evaluate(chain, 0.0, *np.split(y - e, 2), tau)[0]) / (2 * h)
    assert np.abs(J - D).max() < 1e-7 * np.abs(D).max()


@pytest.mark.parametrize("arcs", [8, 16])
@pytest.mark.parametrize("gravity", [(9.81, 0.0, 0.0), (6.9367, -6.9367, 0.0)],
                         ids=["towards +x", "diagonal"])
def test_releases_in_other_bending_planes_keep_the_tip_within_a_tenth_of_a_millimetre(
        arcs, gravity):
    """The same light-damping release with rotating slices, gravity towards +x and along the
    diagonal (the bending plane turned by 90 and 45 degrees from the -y release above), 1 s
    on the defaults: the tip within 0.1 mm (Euclidean) of a tight run at every output, as
    README says for +x, -y and the diagonal (0.055 and 0.044 mm at 8 arcs, 0.070 and
    0.056 mm at 16 when this test was written)."""
    _, distance = _release_against_a_tight_run(arcs, "disk", gravity)
    assert 1e-6 < distance.max() < 1e-4
