"""The fixed-rate stepper (ccdyn_gen/simulation/stepper.py, Robot.stepper): stepping dt at a
time reproduces simulate of the same duration and method to the integrator's tolerance, with
a constant and with a piecewise-constant actuation (the zero-order hold, steps aligned with
its jumps); a batch equals its single runs; reset starts again; events and bad input."""
import numpy as np
import pytest

from ccdyn_gen import Robot
from ccdyn_gen.simulation.simulate import SimulationStopped, simulate
from ccdyn_gen.simulation.stepper import Stepper, StepperStopped, _paper_one, paper_rows

DT = 1e-3
STEPS = 200
TAU = np.array([0.02, -0.01, 0.0, -0.015, 0.01, 0.0])


@pytest.fixture(scope="module")
def robot():
    return Robot.paper(2, coordinates="bending")


def bent(robot, kappa=0.13):
    """A state at rest bent in x by curvature kappa (bending chart)."""
    q = np.zeros(robot.n_dof)
    q[2::3] = robot.rest_lengths()
    q[0::3] = kappa * q[2::3]
    return q


def stepped(robot, q0, actuation, steps=STEPS, dt=DT, **options):
    """(q, qd) after `steps` steps of a stepper; actuation(k) the step's."""
    stepper = robot.stepper(dt, **options)
    stepper.reset(q0)
    for k in range(steps):
        q, qd = stepper.step(actuation(k))
    assert stepper.status == 0 and stepper.t == pytest.approx(steps * dt, abs=1e-15)
    return q, qd, stepper


def close_within(a, b, scale):
    """max |a - b| relative to scale (the tolerance's error budget of the run)."""
    return float(np.max(np.abs(a - b)) / scale)


@pytest.mark.parametrize("method", ["adams", "bdf", "esdirk3"])
def test_constant_actuation_reproduces_simulate(robot, method):
    q0 = bent(robot)
    q, qd, stepper = stepped(robot, q0, lambda k: TAU, method=method)
    traj = simulate(robot, q0, None, STEPS * DT, TAU, t_eval=[0.0, STEPS * DT], method=method)
    rtol = stepper.rtol
    # both runs err by about rtol per unit of the state; their difference likewise
    assert close_within(q, traj.q[-1], rtol * np.max(np.abs(q0)) + 1e-8) < 20
    assert close_within(qd, traj.qd[-1], rtol * np.max(np.abs(traj.qd)) + 1e-6) < 20
    # the integrator's state is kept: about as many steps as one simulate call, not a cold
    # start per step (a restart costs ~20 steps, docs/control.md)
    assert stepper.stats["steps"] < 2 * traj.stats["steps"] + STEPS


def _piecewise(k):
    """The actuation of step k: a new value every 10 steps (the zero-order hold's jumps)."""
    phase = (k // 10) % 4
    return TAU * (1.0, -0.5, 1.5, 0.0)[phase]


def _piecewise_reference(robot, q0, steps, method, rtol):
    """The zero-order hold exactly: simulate of each 10-step hold, restarted from where the
    one before ended, at a tight tolerance."""
    q, qd = q0, np.zeros(robot.n_dof)
    for k in range(0, steps, 10):
        traj = simulate(robot, q, qd, 10 * DT, _piecewise(k), t_eval=[0.0, 10 * DT],
                        method=method, rtol=rtol, atol=1e-12)
        q, qd = traj.q[-1], traj.qd[-1]
    return q, qd


@pytest.mark.parametrize("method", ["adams", "esdirk3"])
def test_piecewise_constant_actuation_matches_simulate(robot, method):
    """The input jumps every 10 steps: the stepper (CVODE continues at a jump, the ESDIRK
    evaluates its first stage again) agrees with simulate of the equivalent actuation
    function to the tolerance, and with the exact zero-order hold."""
    q0 = bent(robot)
    q, qd, stepper = stepped(robot, q0, _piecewise, method=method)

    def actuation(t, q, qd):
        return _piecewise(int(np.floor(t / DT + 1e-9)))
    # an actuation function rules out the ESDIRK's analytic Jacobian: simulate takes BDF
    # there (policy.py), at the stepper's tolerance
    traj = simulate(robot, q0, None, STEPS * DT, actuation, t_eval=[0.0, STEPS * DT],
                    method="bdf" if method == "esdirk3" else method, rtol=stepper.rtol)
    exact_q, exact_qd = _piecewise_reference(robot, q0, STEPS, "bdf", 1e-10)
    scale_q = stepper.rtol * np.max(np.abs(q0)) + 1e-8
    scale_qd = stepper.rtol * np.max(np.abs(exact_qd)) + 1e-6
    assert close_within(q, traj.q[-1], scale_q) < 20
    # as close to the exact hold as simulate's own run (the global error of both is some
    # times rtol here: measured 1.2x simulate's for the rates)
    for mine, theirs, exact, floor in ((q, traj.q[-1], exact_q, scale_q),
                                       (qd, traj.qd[-1], exact_qd, scale_qd)):
        budget = max(float(np.max(np.abs(theirs - exact))), floor)
        assert close_within(mine, exact, budget) < 5


def test_esdirk_first_stage_follows_the_jump(robot):
    """The ESDIRK takes its first stage from the step before; at a jump of the input it must
    evaluate it again. With a jump at every step the stepper stays on the exact hold."""
    q0 = bent(robot)

    def flip(k):
        return TAU * (1.0 if k % 2 else -1.0)
    q, qd, _ = stepped(robot, q0, flip, steps=40, method="esdirk3")
    exact_q, exact_qd = q0, np.zeros(robot.n_dof)
    for k in range(40):
        traj = simulate(robot, exact_q, exact_qd, DT, flip(k), t_eval=[0.0, DT],
                        method="bdf", rtol=1e-10, atol=1e-12)
        exact_q, exact_qd = traj.q[-1], traj.qd[-1]
    # measured 0.04 (and 49 with the first stage left from the step before the jump)
    assert close_within(qd, exact_qd, 3e-5 * np.max(np.abs(exact_qd)) + 1e-6) < 2


def test_tip_wrench_per_step_matches_simulate(robot):
    q0 = bent(robot)
    wrench = np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.002])
    stepper = robot.stepper(DT, method="adams")
    stepper.reset(q0)
    for _ in range(100):
        q, qd = stepper.step(TAU, loads=wrench)
    traj = simulate(robot, q0, None, 0.1, TAU, t_eval=[0.0, 0.1], method="adams",
                    tip_wrench=wrench)
    assert close_within(q, traj.q[-1], 1e-6 * np.max(np.abs(q0)) + 1e-8) < 20


def test_batch_equals_single_runs(robot):
    q0s = np.stack([bent(robot, kappa) for kappa in (0.05, 0.13, 0.2)])
    taus = np.stack([TAU, -TAU, 0.5 * TAU])
    batch = robot.stepper(DT, batch=3)
    batch.reset(q0s)
    singles = [robot.stepper(DT) for _ in range(3)]
    for b, single in enumerate(singles):
        single.reset(q0s[b])
    for k in range(30):
        qb, qdb = batch.step(taus * (1 + 0.1 * k))
        for b, single in enumerate(singles):
            q, qd = single.step(taus[b] * (1 + 0.1 * k))
            np.testing.assert_array_equal(qb[b], q)
            np.testing.assert_array_equal(qdb[b], qd)
    assert batch.q.shape == (3, robot.n_dof) and batch.t.shape == (3,)
    assert list(batch.status) == [0, 0, 0]
    assert [s["steps"] for s in batch.stats] == [s.stats["steps"] for s in singles]


def test_threads_step_shares_of_the_batch(robot):
    """threads=T steps the batch in T calls on T threads, each on its share of the robots:
    the same numbers as one call."""
    B = 5
    q0s = np.stack([bent(robot, kappa) for kappa in np.linspace(0.05, 0.25, B)])
    taus = TAU * np.linspace(-1.0, 1.0, B)[:, None]
    one, three = robot.stepper(DT, batch=B, threads=1), robot.stepper(DT, batch=B, threads=3)
    assert (one.threads, three.threads) == (1, 3)
    assert robot.stepper(DT, batch=2, threads=8).threads == 2   # at most one per robot
    one.reset(q0s)
    three.reset(q0s)
    for k in range(20):
        q1, qd1 = one.step(taus * (1 + 0.1 * k))
        q3, qd3 = three.step(taus * (1 + 0.1 * k))
        np.testing.assert_array_equal(q1, q3)
        np.testing.assert_array_equal(qd1, qd3)
    assert [s["steps"] for s in one.stats] == [s["steps"] for s in three.stats]
    three.close()
    with pytest.raises(ValueError, match="threads"):
        robot.stepper(DT, batch=2, threads=0)
    with pytest.raises(TypeError, match="threads"):
        robot.stepper(DT, batch=2, threads=1.5)


def test_reset_starts_again(robot):
    q0 = bent(robot)
    stepper = robot.stepper(DT)
    stepper.reset(q0)
    first = [stepper.step(_piecewise(k)) for k in range(30)]
    q_back, qd_back = stepper.reset(q0)
    np.testing.assert_array_equal(q_back, q0)
    assert stepper.t == 0.0 and not qd_back.any()
    again = [stepper.step(_piecewise(k)) for k in range(30)]
    for (a, ad), (b, bd) in zip(first, again):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(ad, bd)
    # one robot of a batch on its own (index); the other goes on
    batch = robot.stepper(DT, batch=2)
    batch.reset(np.stack([q0, q0]))
    for k in range(5):
        batch.step(TAU)
    batch.reset(q0, index=1)
    assert list(batch.t) == pytest.approx([5 * DT, 0.0])
    np.testing.assert_array_equal(batch.q[1], q0)
    stepper.close()
    with pytest.raises(StepperStopped, match="reset"):
        stepper.step(TAU)


def test_returns_copies(robot):
    stepper = robot.stepper(DT)
    q, qd = stepper.reset(bent(robot))
    q[:] = 7.0
    q2, _ = stepper.step(TAU)
    q2[:] = 9.0
    assert not (stepper.q == 9.0).any() and np.isfinite(stepper.q).all()


def test_stiff_default_on_four_arcs():
    """A robot of 4 arcs per section takes simulate's stiff default (the ESDIRK) and steps
    like simulate; its actuation is per section."""
    robot = Robot.paper(2, arcs=4, coordinates="bending")
    stepper = robot.stepper(DT)
    assert stepper.method == "esdirk3" and stepper.n == 24 and stepper.n_act == 6
    q0 = bent(robot)
    stepper.reset(q0)
    for _ in range(50):
        q, qd = stepper.step(TAU)
    traj = simulate(robot, q0, None, 0.05, TAU, t_eval=[0.0, 0.05])
    assert traj.solver["method"] == "esdirk3"
    assert close_within(q, traj.q[-1], stepper.rtol * np.max(np.abs(q0)) + 1e-8) < 20


def test_paper_chart_robot_in_its_own_chart():
    """A paper-chart robot is integrated in the bending chart (simulate's default); its
    states come back in the paper chart, like simulate's trajectory."""
    from ccdyn_gen.core.charts import to_paper
    robot = Robot.paper(2)
    u0 = bent(robot.with_options(coordinates="bending"))
    u0[1::3] = 0.5 * u0[0::3]   # bent out of the xz plane too: phi != 0
    q0 = to_paper(u0)
    stepper = robot.stepper(DT)
    stepper.reset(q0)
    for _ in range(50):
        q, qd = stepper.step(TAU)
    traj = simulate(robot, q0, None, 0.05, TAU, t_eval=[0.0, 0.05], method=stepper.method)
    assert close_within(q, traj.q[-1], 1e-6 * np.max(np.abs(q0)) + 1e-8) < 20


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_one_robot_steps_as_a_batch_of_one(coordinates):
    """One robot steps through ccdyn_cvode_step_one (its paper-chart rows written in C), a
    batch through ccdyn_cvode_step_batch (the rows in NumPy): the same states, the paper
    chart's to rounding (arctan2 and the divisions in another order of evaluation at most),
    and the same integrator steps; bad input refused alike, nothing stepped."""
    from ccdyn_gen.core.charts import to_paper
    robot = Robot.paper(2, coordinates=coordinates)
    u0 = bent(robot.with_options(coordinates="bending"))
    u0[1::3] = 0.5 * u0[0::3]
    q0 = to_paper(u0) if coordinates == "paper" else u0
    one, batch = robot.stepper(DT), robot.stepper(DT, batch=1)
    one.reset(q0)
    batch.reset(q0[None])
    for k in range(30):
        q, qd = one.step(TAU * np.cos(0.3 * k))
        qb, qdb = batch.step((TAU * np.cos(0.3 * k))[None])
        np.testing.assert_allclose(q, qb[0], rtol=1e-15, atol=0)
        np.testing.assert_allclose(qd, qdb[0], rtol=1e-14, atol=1e-300)
    assert one.stats["steps"] == batch.stats[0]["steps"] and one.t == batch.t[0]
    with pytest.raises(ValueError, match="actuation must be finite"):
        one.step(np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]))
    assert one.t == batch.t[0] and one.status == 0
    np.testing.assert_array_equal(one.q, q)
    q, _ = one.step(TAU)
    qb, _ = batch.step(TAU[None])
    np.testing.assert_allclose(q, qb[0], rtol=1e-15, atol=0)


def test_step_one_entry_refuses_a_non_finite_input_untouched():
    """ccdyn_cvode_step_one: a tau that is not finite returns CCDYN_RUN_BAD_ARGUMENT with
    nothing stepped and y_out untouched; a good one steps to t_target and writes the state's
    paper-chart rows (NaN for a straight segment)."""
    from ccdyn_gen.core.charts import to_paper
    from ccdyn_gen.simulation.results import RUN_BAD_ARGUMENT
    robot = Robot.paper(2)
    stepper = robot.stepper(DT)
    stepper.reset(to_paper(bent(robot.with_options(coordinates="bending"))))
    ffi, lib, run = stepper._ffi, stepper._lib, stepper._run_ptrs[0]
    y, rows = np.full(12, 7.0), np.zeros(12)
    bad = np.array([np.inf, 0.0, 0.0, 0.0, 0.0, 0.0])
    status = lib.ccdyn_cvode_step_one(run, DT, ffi.from_buffer("double[]", bad),
                                      ffi.from_buffer("double[]", y),
                                      ffi.from_buffer("double[]", rows))
    assert status == RUN_BAD_ARGUMENT and (y == 7.0).all() and (rows == 0.0).all()
    status = lib.ccdyn_cvode_step_one(run, DT, ffi.from_buffer("double[]", TAU),
                                      ffi.from_buffer("double[]", y),
                                      ffi.from_buffer("double[]", rows))
    assert status == 0
    want_q, want_qd = to_paper(y[:6], y[6:])
    np.testing.assert_allclose(rows[:6], want_q, rtol=1e-14)
    np.testing.assert_allclose(rows[6:], want_qd, rtol=1e-13)


def test_paper_rows_match_to_paper():
    from ccdyn_gen.core.charts import to_bending, to_paper
    q = np.array([[0.3, 2.0, 0.4, 0.2, 3.0, -2.5]])
    qd = np.array([[0.1, -0.3, 0.7, 1.0, 2.0, 3.0]])
    u, ud = to_bending(q, qd)
    got_q, got_qd = paper_rows(u, ud)
    want_q, want_qd = to_paper(u, ud)
    np.testing.assert_allclose(got_q, want_q, rtol=1e-13)
    np.testing.assert_allclose(got_qd, want_qd, rtol=1e-13)
    one_q, one_qd = _paper_one(np.concatenate([u[0], ud[0]]).tolist(), 6)
    np.testing.assert_allclose(one_q, want_q, rtol=1e-13)
    np.testing.assert_allclose(one_qd, want_qd, rtol=1e-13)
    u[0, :2] = 0.0   # straight: NaN, as simulate's trajectory has it
    assert np.isnan(paper_rows(u, ud)[0]).all()
    assert np.isnan(_paper_one(np.concatenate([u[0], ud[0]]).tolist(), 6)[1]).all()


def test_event_stops_the_run_and_says_why():
    """Integrated in the paper chart, theta falling through theta_min stops the run where
    simulate's stops (status 1, the message names the edge); a further step raises until
    reset."""
    robot = Robot.paper(1)
    q0, qd0 = np.array([0.02, 0.24 / 0.02, 0.0]), np.array([-10.0, 0.0, 0.0])
    stepper = robot.stepper(DT, chart="paper", theta_min=0.01, method="adams")
    stepper.reset(q0, qd0)
    for _ in range(10):
        q, _ = stepper.step(np.zeros(3))
        if stepper.status:
            break
    assert stepper.status == 1
    assert "edge of the valid region: theta_1 reached 0.01" in stepper.message
    with pytest.warns(SimulationStopped):
        traj = simulate(robot, q0, qd0, 10 * DT, chart="paper", theta_min=0.01, method="adams")
    assert traj.status == 1
    assert stepper.t == pytest.approx(traj.t[-1], rel=1e-5)
    np.testing.assert_allclose(q, traj.q[-1], rtol=1e-4)
    with pytest.raises(StepperStopped, match="reset it first"):
        stepper.step(np.zeros(3))
    stepper.reset(q0)
    stepper.step(np.zeros(3))
    assert stepper.status == 0


@pytest.mark.parametrize("dt, error", [(0.0, ValueError), (-1e-3, ValueError),
                                       (float("nan"), ValueError), ("1ms", TypeError),
                                       (True, TypeError)])
def test_bad_dt(robot, dt, error):
    with pytest.raises(error, match="dt"):
        Stepper(robot, dt)


@pytest.mark.parametrize("batch, error", [(0, ValueError), (2.5, TypeError), (True, TypeError)])
def test_bad_batch(robot, batch, error):
    with pytest.raises(error, match="batch"):
        robot.stepper(DT, batch=batch)


def test_bad_input_by_name(robot):
    with pytest.raises(ValueError, match="method"):
        robot.stepper(DT, method="rk4")
    with pytest.raises(TypeError, match="unknown option"):
        robot.stepper(DT, tolerance=1e-3)
    stepper = robot.stepper(DT)
    with pytest.raises(StepperStopped, match="reset"):
        stepper.step(TAU)
    with pytest.raises(ValueError, match="q and qd must have shape"):
        stepper.reset(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        stepper.reset(np.full(robot.n_dof, np.nan))
    stepper.reset(bent(robot))
    with pytest.raises(ValueError, match=r"actuation must have shape \(6,\)"):
        stepper.step(np.zeros(5))
    with pytest.raises(ValueError, match="actuation must be finite"):
        stepper.step(np.full(6, np.inf))
    with pytest.raises(ValueError, match="loads"):
        stepper.step(TAU, loads=np.zeros(3))
    with pytest.raises(ValueError, match="loads.*finite"):
        stepper.step(TAU, loads=np.full(6, np.nan))
    with pytest.raises(ValueError, match="index"):
        stepper.reset(bent(robot), index=0)
    assert stepper.status == 0 and stepper.t == 0.0   # nothing stepped on bad input
    batch = robot.stepper(DT, batch=2)
    with pytest.raises(ValueError, match=r"\(2, 6\)"):
        batch.reset(np.zeros((3, 6)))
    batch.reset(np.stack([bent(robot)] * 2))
    with pytest.raises(ValueError, match=r"actuation must have shape \(2, 6\)"):
        batch.step(np.zeros((3, 6)))
    with pytest.raises(ValueError, match="index"):
        batch.reset(bent(robot), index=5)


def test_tendon_tensions_are_checked():
    """A tendon robot takes tensions T >= 0 (n_act of them): a negative one is refused by
    name, a good one steps."""
    from ccdyn_gen.model.tendons import Tendon
    robot = Robot.paper(2, coordinates="bending",
                        tendons=[Tendon(end_section=1, angle=a, offset=0.02)
                                 for a in (0.0, 2 * np.pi / 3, 4 * np.pi / 3)])
    stepper = robot.stepper(DT)
    assert stepper.n_act == 3
    stepper.reset(bent(robot))
    with pytest.raises(ValueError, match="tension"):
        stepper.step(np.array([1.0, -1.0, 0.0]))
    q, _ = stepper.step(np.array([1.0, 0.0, 0.0]))
    assert stepper.status == 0 and np.isfinite(q).all()


def _tendon_plant(axial_damping):
    """The paper's robot with its actuators as tendons, Kelvin-Voigt (isotropic) bending
    damping and an axial damper: the robot of a controller that pulls hard and often."""
    from ccdyn_gen import Segment, Tendon
    segment = Segment.paper(axial_damping=axial_damping)
    tendons = [t for s in (0, 1) for t in Tendon.paper_actuators(s, segment.radius)]
    return Robot([segment] * 2, coordinates="bending", tendons=tendons,
                 damping_model="isotropic")


def test_esdirk_steps_through_large_jumps_of_the_tensions():
    """Tensions jumping by tens of newtons every 10 ms: after each jump the ESDIRK's step
    must come down to the stiff transient's time scale (its error grows as the step shrinks
    towards it) and its stages' predictor must not extrapolate the interpolant of the old
    input. Measured on this run: 240 steps and 246 failed attempts (error test or Newton)
    before both fixes, 172 and 71 after (a run of the same kind, other tensions, stopped at
    t = 0.04 s before: "error test or Newton failures at the smallest step")."""
    robot = _tendon_plant(100.0)
    stepper = robot.stepper(0.01, method="esdirk3", rtol=1e-4, atol=np.repeat([1e-6, 1e-3], 6),
                            linear_solver="block")
    stepper.reset(robot.static_equilibrium(np.zeros(6)))
    tensions = np.random.default_rng(0).uniform(0.0, 30.0, (3, 60, 6))[2]
    for T in tensions:
        stepper.step(T)
        assert stepper.status == 0, stepper.message
    stats = stepper.stats
    assert stats["steps"] < 4 * len(tensions)
    assert stats["error_test_failures"] + stats["nonlinear_failures"] < 2 * len(tensions)
