"""The compiled loop's default method follows the robot: Adams for the paper's robot (one arc
per section, unchanged), the loop's ESDIRK for stiff robots (sections of several arcs), BDF of
order <= 2 where that needs a Jacobian the loop does not have, and a method the user names is
kept."""
import warnings

import numpy as np
import pytest

from ccdyn_gen import Robot, Segment, paper_case, simulate
from ccdyn_gen.simulation import simulate as simulate_module


def test_the_paper_cases_keep_adams():
    for case in ("free-fall", "in-plane", "out-of-plane"):
        robot, q0, qd0, tau = paper_case(case)
        stiff, reason = simulate_module.stiffness(robot)
        assert not stiff and reason.startswith("adams")
        traj = simulate(robot, q0, qd0, 0.01, actuation=tau, progress=False)
        assert traj.solver["method"] == "adams" and traj.solver["rtol"] == 1e-6
        assert "max_order" not in traj.solver


@pytest.mark.parametrize("damping", [0.05, 0.002])
def test_sections_of_four_arcs_take_the_esdirk(damping):
    robot = Robot([Segment.paper(damping=damping)] * 2, arcs=4, coordinates="bending",
                  damping_model="isotropic")
    stiff, reason = simulate_module.stiffness(robot)
    assert stiff and reason.startswith("stiff")
    q0 = robot.state_from_curvature(0.13, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traj = simulate(robot, q0, None, 0.2, progress=False)
        tight = simulate(robot, q0, None, 0.2, method="bdf", rtol=1e-9, atol=1e-11,
                         progress=False)
    assert traj.solver["method"] == "esdirk3" and "max_order" not in traj.solver
    assert traj.solver["rtol"] == simulate_module.STIFF_SOLVER["rtol"]
    assert traj.solver["choice"].startswith("esdirk3: the fastest decay")
    assert traj.stats["linear_solver"] == "block" and traj.stats["last_order"] == 3
    tip = np.array([robot.tip_position(q) for q in traj.q[::10]])
    tip_tight = np.array([robot.tip_position(q) for q in tight.q[::10]])
    assert np.abs(tip - tip_tight).max() < 1e-4     # 0.1 mm at every 0.01 s


def test_a_named_method_is_kept_and_a_tolerance_keeps_the_chosen_method():
    """A named method is the user's; a tolerance alone replaces only that tolerance of the
    method stiffness() chooses (a looser rtol on a stiff robot must not fall back to Adams,
    which takes thousands of steps there), and the stiff default's other tolerances stay."""
    robot = Robot([Segment.paper()] * 2, arcs=4, coordinates="bending",
                  damping_model="isotropic")
    q0 = robot.state_from_curvature(0.13, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        named = simulate(robot, q0, None, 0.002, method="adams", progress=False)
        tol = simulate(robot, q0, None, 0.002, rtol=1e-7, progress=False)
        default = simulate(robot, q0, None, 0.002, progress=False)
        given_atol = simulate(robot, q0, None, 0.002, atol=1e-9, progress=False)
        plain = simulate(Robot.paper(), Robot.paper().state_from_curvature(0.13, 0.0), None,
                         0.002, rtol=1e-7, progress=False)
    assert named.solver["method"] == "adams" and "choice" not in named.solver
    assert tol.solver["method"] == "esdirk3" and tol.solver["rtol"] == 1e-7
    assert tol.solver["atol"] == default.solver["atol"] and "choice" in tol.solver
    assert given_atol.solver["method"] == "esdirk3" and given_atol.solver["atol"] == 1e-9
    assert given_atol.solver["rtol"] == simulate_module.STIFF_SOLVER["rtol"]
    assert plain.solver["method"] == "adams" and plain.solver["rtol"] == 1e-7   # not stiff


def test_the_stiff_default_tolerates_rates_more_loosely_than_coordinates():
    robot = Robot([Segment.paper()] * 2, arcs=2, coordinates="bending",
                  damping_model="isotropic")
    q0 = robot.state_from_curvature(0.13, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traj = simulate(robot, q0, None, 0.002, progress=False)
    stiff = simulate_module.STIFF_SOLVER
    assert traj.solver["method"] == "esdirk3"
    assert stiff["rate_atol"] > stiff["atol"]
    # the extension rates: atol times the fastest oscillation (the axial one)
    omega = float(traj.solver["choice"].split("fastest oscillation ")[1].split(" rad/s")[0])
    coordinates, rates, extension = traj.solver["atol"]
    assert (coordinates, rates) == (stiff["atol"], stiff["rate_atol"])
    assert abs(extension - omega * stiff["atol"]) < 1e-3 * extension
    assert extension == simulate_module.extension_rate_atol(robot)
    assert extension > rates


def test_the_extension_rate_tolerance_steps_over_axial_ringing_not_the_tip():
    """The paper's out-of-plane actuation, applied at once to sections of four arcs, rings the
    undamped axial modes (well under a micrometre). The default follows the tip to 0.1 mm of a
    tight run with far fewer steps than one rate tolerance for every coordinate takes."""
    robot = Robot([Segment.paper()] * 2, arcs=4, coordinates="bending",
                  damping_model="isotropic")
    q0 = robot.state_from_curvature(0.13, 0.0)
    tau = paper_case("out-of-plane")[3]
    stiff = simulate_module.STIFF_SOLVER
    uniform = np.repeat([stiff["atol"], stiff["rate_atol"]], robot.n_dof)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traj = simulate(robot, q0, None, 0.1, actuation=tau, progress=False)
        one_rate = simulate(robot, q0, None, 0.1, actuation=tau, progress=False,
                            method="bdf", rtol=stiff["rtol"], atol=uniform, max_order=2,
                            linear_solver="block")
        tight = simulate(robot, q0, None, 0.1, actuation=tau, method="bdf", rtol=1e-9,
                         atol=1e-11, progress=False)
    assert len(traj.solver["atol"]) == 3
    assert traj.n_steps * 3 < one_rate.n_steps
    tip = np.array([robot.tip_position(q) for q in traj.q[::10]])
    tip_tight = np.array([robot.tip_position(q) for q in tight.q[::10]])
    assert np.abs(tip - tip_tight).max() < 1e-4     # 0.1 mm at every 0.01 s


def test_stiffness_from_symmetric_eigenproblems_matches_the_linearization():
    """The fastest decay (largest eigenvalue of H^-1 D) and the fastest oscillation (square
    root of the largest of H^-1 K) against the eigenvalues of the full linearization."""
    for arcs, damping in ((4, 0.05), (4, 0.002), (2, 0.05)):
        robot = Robot([Segment.paper(damping=damping)] * 2, arcs=arcs,
                      coordinates="bending", damping_model="isotropic")
        chain = robot.with_options(segments=robot.segments, arcs=1)
        q = np.zeros(chain.n_dof)
        q[2::3] = chain.rest_lengths()
        A, _ = chain.linearize(q, np.zeros(chain.n_dof), np.zeros(chain.n_actuators))
        eig = np.linalg.eigvals(A)
        ratio = np.max(-eig.real) / np.max(np.abs(eig.imag))
        stiff, reason = simulate_module.stiffness(chain)
        assert stiff == (ratio > simulate_module.STIFFNESS_RATIO)
        quoted = float(reason.split(" is ")[1].split(" times")[0])
        assert abs(quoted - ratio) < 0.01 * ratio


def _release(arcs=4, duration=0.2, **options):
    robot = Robot([Segment.paper(damping=0.002)] * 2, arcs=arcs, coordinates="bending",
                  damping_model="isotropic")
    q0 = robot.state_from_curvature(0.13, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(robot, q0, None, duration, progress=False, **options)


def test_the_block_newton_solve_agrees_with_the_dense_one():
    """The Newton matrix solved by blocks (an n x n Schur complement) against SUNDIALS' dense
    LU of the whole 2n x 2n matrix: the same steps to rounding, the same trajectory (CVODE's
    BDF, which a max_order or linear_solver given keeps as the stiff default)."""
    block, dense = _release(max_order=2), _release(max_order=2, linear_solver="dense")
    assert block.solver["method"] == dense.solver["method"] == "bdf"
    assert block.stats["linear_solver"] == "block" and block.solver["linear_solver"] == "block"
    assert dense.stats["linear_solver"] == "dense"
    assert abs(block.n_steps - dense.n_steps) <= max(3, dense.n_steps // 100)
    assert np.abs(block.q - dense.q).max() < 1e-7


def test_the_block_solve_needs_the_analytic_jacobian():
    traj = _release(duration=0.01, jacobian="difference")
    assert traj.stats["linear_solver"] == "dense"


def test_the_paper_cases_keep_the_dense_solve_bit_for_bit():
    robot, q0, qd0, tau = paper_case("out-of-plane")
    default = simulate(robot, q0, qd0, 0.05, actuation=tau, progress=False)
    dense = simulate(robot, q0, qd0, 0.05, actuation=tau, progress=False,
                     linear_solver="dense")
    assert default.stats["linear_solver"] == "dense"
    assert np.array_equal(default.q, dense.q)


def test_an_unknown_linear_solver_is_refused_by_name():
    with pytest.raises(ValueError, match="linear_solver"):
        _release(duration=0.01, linear_solver="lapack")


def test_sections_of_two_arcs_are_stiff_below_the_ratio():
    """k = 2 with light damping has a ratio near 1 (Adams by the ratio alone), yet the stiff
    default takes far fewer steps there; sections of several arcs always take it."""
    robot = Robot([Segment.paper(damping=0.002)] * 2, arcs=2, coordinates="bending",
                  damping_model="isotropic")
    q0 = robot.state_from_curvature(0.13, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traj = simulate(robot, q0, None, 0.2, progress=False)
        adams = simulate(robot, q0, None, 0.2, method="adams", progress=False)
    assert traj.solver["method"] == "esdirk3" and "sections of 2 arcs" in traj.solver["choice"]
    assert traj.n_steps < adams.n_steps
    tip = np.array([robot.tip_position(q) for q in traj.q[::10]])
    tip_adams = np.array([robot.tip_position(q) for q in adams.q[::10]])
    assert np.abs(tip - tip_adams).max() < 1e-4


def test_without_the_analytic_jacobian_the_stiff_default_is_bdf_of_order_two():
    """An actuation given as a function of time rules out the analytic Jacobian, which the
    ESDIRK needs: the stiff default is then CVODE's BDF of order <= 2 (STIFF_SOLVER_BDF), and
    with the same constant actuation as a function it follows the ESDIRK's run."""
    robot = Robot([Segment.paper()] * 2, arcs=4, coordinates="bending",
                  damping_model="isotropic")
    q0 = robot.state_from_curvature(0.13, 0.0)
    tau = paper_case("out-of-plane")[3]
    fallback = simulate_module.STIFF_SOLVER_BDF
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        constant = simulate(robot, q0, None, 0.05, actuation=tau, progress=False)
        called = simulate(robot, q0, None, 0.05, actuation=lambda t, q, qd: tau,
                          progress=False)
    assert constant.solver["method"] == "esdirk3"
    assert called.solver["method"] == "bdf" and called.solver["max_order"] == 2
    assert called.solver["rtol"] == fallback["rtol"] and called.stats["last_order"] <= 2
    assert called.solver["choice"].startswith("bdf (order <= 2): the fastest decay")
    assert called.solver["jacobian"] == "difference"
    tips = [np.array([robot.tip_position(q) for q in traj.q]) for traj in (constant, called)]
    assert np.abs(tips[0] - tips[1]).max() < 1e-4


def test_the_esdirk_needs_the_analytic_jacobian_and_says_so():
    robot = Robot([Segment.paper()] * 2, arcs=2, coordinates="bending",
                  damping_model="isotropic")
    q0 = robot.state_from_curvature(0.13, 0.0)
    with pytest.raises(ValueError, match="esdirk3.*analytic Jacobian"):
        simulate(robot, q0, None, 0.01, method="esdirk3", jacobian="difference",
                 progress=False)
    with pytest.raises(ValueError, match="esdirk3.*analytic Jacobian"):
        simulate(robot, q0, None, 0.01, method="esdirk3", progress=False,
                 actuation=lambda t, q, qd: np.zeros(robot.n_dof))
    with pytest.raises(ValueError, match="max_order"):
        simulate(robot, q0, None, 0.01, method="esdirk3", max_order=2, progress=False)
    with pytest.raises(ValueError, match="linear_solver='block'"):
        simulate(robot, q0, None, 0.01, method="esdirk3", linear_solver="dense",
                 progress=False)


def test_the_residual_the_esdirk_iterates_on_is_h_times_the_acceleration_error():
    """ccdyn_dynamics_residual_gen (the ESDIRK's Newton iteration in the compiled loop, in
    place of forward dynamics): ID(q, qd, qdd) - J_act^T tau - gen = H (qdd - FD(q, qd,
    tau)), with a moving base, a tip wrench and generalized forces gen as in
    ccdyn_forward_dynamics_gen; a state outside the chart is refused."""
    robot = Robot([Segment.paper(damping=0.01)] * 2, arcs=3, coordinates="bending",
                  damping_model="isotropic", tip_mass=0.02, slice_inertia="disk")
    lib, ffi = robot._backend.lib, robot._backend.ffi
    N, n = robot.n_segments, robot.n_dof
    rng = np.random.default_rng(11)
    q = robot.state_from_curvature([2.0, 3.0], [0.4, -1.0]) + 0.01 * rng.normal(size=n)
    qd, tau, gen = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    ext = np.concatenate([rng.normal(size=9), rng.normal(size=6)])
    ptr = lambda a: ffi.from_buffer("double[]", a)  # noqa: E731
    work = np.empty(lib.ccdyn_work_size(N))
    fd, H = np.empty(n), robot.mass_matrix(q)
    assert lib.ccdyn_forward_dynamics_gen(N, 1, 0, ptr(q), ptr(qd), ptr(tau), ptr(ext),
                                          ptr(gen), ptr(robot.params), ptr(work), ptr(fd)) == 0
    for qdd in (fd, fd + rng.normal(size=n)):
        res = np.empty(n)
        assert lib.ccdyn_dynamics_residual_gen(N, 1, ptr(q), ptr(qd), ptr(qdd), ptr(tau),
                                               ptr(ext), ptr(gen), ptr(robot.params),
                                               ptr(work), ptr(res)) == 0
        np.testing.assert_allclose(res, H @ (qdd - fd), rtol=0,
                                   atol=1e-11 * np.abs(H @ np.abs(qdd)).max())
    bad = q.copy()
    bad[2] = -0.1   # L < 0: outside the bending chart
    assert lib.ccdyn_dynamics_residual_gen(N, 1, ptr(bad), ptr(qd), ptr(fd), ptr(tau),
                                           ffi.NULL, ffi.NULL, ptr(robot.params), ptr(work),
                                           ptr(res)) != 0


@pytest.mark.parametrize("slice_inertia", ["none", "disk"])
def test_a_bent_robot_released_at_rest_starts_as_after_a_jump(slice_inertia):
    """A state off the slow manifold: 16 arcs per section with Table 1's damping, bent out of
    plane by 1.25e-3 rad per arc, at rest. Its short arcs' fast damped modes start a stiff
    transient whose error estimate barely shrinks with the step, so the first step used to
    fail 11 error tests from h = 1.7e-7 s down to 6e-9 s and the run stopped at t = 0; the
    first step now cuts a repeated failure to a fifth, as after a jump of the input."""
    robot = Robot([Segment.paper(damping=0.05)] * 2, arcs=16, coordinates="bending",
                  damping_model="isotropic", slice_inertia=slice_inertia)
    q0 = robot.state_from_curvature(0.0, 0.0)
    q0[1::3] = 1.25e-3
    t = np.linspace(0.0, 0.2, 41)
    traj = simulate(robot, q0, None, 0.2, t_eval=t, progress=False)
    assert traj.status == 0 and traj.solver["method"] == "esdirk3"
    assert traj.stats["t_reached"] == 0.2
    tight = simulate(robot, q0, None, 0.2, t_eval=t, rtol=1e-10, progress=False)
    gap = np.linalg.norm(robot.tip_position(traj.q) - robot.tip_position(tight.q), axis=1)
    assert gap.max() < 1e-5   # m


def test_a_failure_at_a_straight_arc_with_the_paper_damping_says_why():
    """The "paper" damping force has no limit at a straight arc (docs/model.md, "Damping
    models"): arcs leaving straight in alternating directions, heavily damped, stop the
    ESDIRK at t = 0, and the message names the arc and the smooth alternative, which runs."""
    robot = Robot([Segment.paper(damping=0.2)] * 2, arcs=12, coordinates="bending",
                  damping_model="paper")
    q0, qd0 = robot.state_from_curvature(0.0, 0.0), np.zeros(robot.n_dof)
    qd0[0::3] = np.resize([1.0, -1.0], robot.n_segments)
    with pytest.warns(simulate_module.SimulationStopped):
        traj = simulate(robot, q0, qd0, 0.05, progress=False)
    assert traj.status == -1
    assert "arc 0 of 24 is 0 rad from straight" in traj.message
    assert 'damping_model="isotropic"' in traj.message
    smooth = simulate(robot.with_options(damping_model="isotropic"), q0, qd0, 0.05,
                      progress=False)
    assert smooth.status == 0 and "straight" not in smooth.message


@pytest.mark.parametrize("method", [None, "esdirk4"])
def test_the_stiff_default_runs_from_random_states_of_smooth_robots(method):
    """Robustness: 40 robots of 1 to 3 sections of 2 to 16 arcs (isotropic damping, the
    model that is smooth at straight; light to heavy damping; with and without rotating
    slices), half of them bent alike out of plane at rest, half from a random bent, moving
    state, with and without constant actuator forces, 0.1 s on the defaults (and on ESDIRK4
    under the defaults' tolerances): every run reaches the end (a sweep like this found the
    first-step failure of test_a_bent_robot_released_at_rest_starts_as_after_a_jump)."""
    from ccdyn_gen.simulation.simulate import stiff_tolerances
    rng = np.random.default_rng(20261224)
    stopped = []
    for trial in range(40):
        sections, arcs = int(rng.integers(1, 4)), int(rng.choice([2, 4, 8, 16]))
        damping = float(rng.choice([0.0005, 0.002, 0.05, 0.2]))
        slices = str(rng.choice(["none", "disk"]))
        robot = Robot([Segment.paper(damping=damping)] * sections, arcs=arcs,
                      coordinates="bending", damping_model="isotropic", slice_inertia=slices)
        n = robot.n_dof
        bend = min(1.0, 8 * float(rng.choice([1e-4, 1e-3, 1e-2, 0.1, 0.5])) / arcs)   # rad
        q0 = robot.state_from_curvature(0.0, 0.0)
        qd0 = rng.normal(0.0, float(rng.choice([0.0, 0.01, 1.0])), n)
        if trial % 4 < 2:   # bent alike at rest (off the slow manifold, as a release)
            q0[1::3], qd0[:] = bend, 0.0
        else:
            q0[0::3], q0[1::3] = rng.normal(0.0, bend, n // 3), rng.normal(0.0, bend, n // 3)
        qd0[2::3] *= 0.01
        tau = rng.normal(0.0, 0.05, 3 * sections) if trial % 2 else None
        options = {} if method is None else dict(stiff_tolerances(robot), method=method)
        traj = simulate(robot, q0, qd0, 0.1, actuation=tau, progress=False, **options)
        if traj.status != 0:
            stopped.append((sections, arcs, damping, slices, bend, traj.message))
    assert stopped == []


def test_stiff_tolerances_are_the_stiff_defaults_own():
    """simulate.stiff_tolerances(robot): the stiff default's rtol and per-state atol, so that
    naming its method with them is the default run bit for bit (and method="esdirk4" with them
    is the fourth-order ESDIRK under the same error test)."""
    from ccdyn_gen.simulation.simulate import STIFF_SOLVER, stiff_tolerances
    robot = Robot([Segment.paper(damping=0.002)] * 2, arcs=4, coordinates="bending",
                  damping_model="isotropic", slice_inertia="disk")
    q0 = robot.state_from_curvature(0.13, 0.0)
    default = robot.simulate(q0, None, 0.05, progress=False)
    tolerances = stiff_tolerances(robot)
    named = robot.simulate(q0, None, 0.05, progress=False, method=STIFF_SOLVER["method"],
                           **tolerances)
    assert default.solver["method"] == named.solver["method"] == "esdirk3"
    np.testing.assert_array_equal(named.q, default.q)
    assert named.n_steps == default.n_steps
    assert tolerances["rtol"] == STIFF_SOLVER["rtol"] and tolerances["atol"].shape == (48,)
    assert stiff_tolerances(robot, 1e-4)["rtol"] == 1e-4
    fourth = robot.simulate(q0, None, 0.05, progress=False, method="esdirk4", **tolerances)
    assert fourth.status == 0 and fourth.solver["method"] == "esdirk4"
    assert fourth.n_steps < default.n_steps
    assert np.abs(robot.tip_position(fourth.q) - robot.tip_position(default.q)).max() < 1e-4
