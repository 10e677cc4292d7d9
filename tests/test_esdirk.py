"""The compiled loop's own integrators, ESDIRK3(2)4L[2]SA and ESDIRK4(3)6L[2]SA
(csrc/ccdyn_esdirk.c, method="esdirk3" and "esdirk4"): their order, agreement with a tight
CVODE run, output times that do not change the steps, events, failures, max_steps, energy,
and the statistics they report."""
import warnings

import numpy as np
import pytest

from ccdyn_gen import Robot, Segment
from ccdyn_gen.backends.c import integrator as cvode_build
from ccdyn_gen.simulation import cvode
from ccdyn_gen.simulation.cvode import Event, integrate
from ccdyn_gen.simulation.simulate import paper_case, simulate


#: the loop's ESDIRKs: method -> (order, implicit stages)
ESDIRKS = {"esdirk3": (3, 3), "esdirk4": (4, 5)}
each_esdirk = pytest.mark.parametrize("method", sorted(ESDIRKS))


@pytest.fixture(scope="module")
def loaded():
    return cvode_build.load_integrator()


def undamped(robot):
    return robot.with_options(segments=[Segment.paper(damping=0.0)] * robot.n_segments)


@pytest.fixture(scope="module")
def arcs():
    """Sections of two arcs, light damping, released from kappa = 0.13 (the stiff default's
    case), and a tight CVODE run of it."""
    robot = Robot([Segment.paper(damping=0.002)] * 2, arcs=2, coordinates="bending",
                  damping_model="isotropic")
    chain = robot.with_options(segments=robot.segments, arcs=1)
    q0 = robot.state_from_curvature(0.13, 0.0)
    t = np.linspace(0, 0.3, 31)
    tight = integrate(chain, q0, None, 0.3, None, t, method="bdf", rtol=1e-10, atol=1e-12)
    return chain, q0, t, tight


def _tolerances(chain, scale):
    """The stiff default's tolerances (coordinates, rates, extension rates) times scale."""
    from ccdyn_gen.simulation import simulate as simulate_module
    stiff, n = simulate_module.STIFF_SOLVER, chain.n_dof
    atol = np.repeat([stiff["atol"], stiff["rate_atol"]], n)
    atol[n + 2::3] = simulate_module.extension_rate_atol(chain)
    return stiff["rtol"] * scale, atol * scale


def test_third_order_convergence_to_a_tight_cvode_run(loaded, arcs):
    """Tightening every tolerance tenfold cuts the error against the rtol 1e-10 BDF run at
    least threefold and takes about 10^(1/3) = 2.15 times the steps (a method of order 3 under
    error control), down to 1e-7 at a thousandth of the stiff default's tolerances."""
    chain, q0, t, tight = arcs
    errors, steps = [], []
    for scale in (1.0, 0.1, 0.01, 0.001):
        rtol, atol = _tolerances(chain, scale)
        res = integrate(chain, q0, None, 0.3, None, t, method="esdirk3", rtol=rtol, atol=atol)
        assert res.status == 0 and res.jacobian == "analytic"
        errors.append(np.abs(res.q - tight.q).max())
        steps.append(res.stats["steps"])
    assert all(b < a / 3 for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 1e-7, errors
    assert all(1.5 < b / a < 3.5 for a, b in zip(steps, steps[1:])), steps


def test_the_fourth_order_method_converges_in_fewer_steps(loaded, arcs):
    """ESDIRK4 against the same tight run: its error falls with the tolerances (at least
    threefold per decade down to a hundredth of the stiff default's, 3e-8 there), and it takes
    fewer steps than ESDIRK3 at every tolerance (48 against 109 at the defaults' tolerances,
    385 against 735 at a hundredth). Not at the pace of a fourth-order method: its steps grow
    2.6 to 3.8 times per decade, not 10^(1/4) = 1.8, and at a thousandth the error only
    halves (1.7e-8), as a DIRK's order falls to its stage order plus one on the stiff
    components (the short arcs' damped modes), so the gain shrinks at tight tolerances."""
    chain, q0, t, tight = arcs
    errors, steps, third = [], [], []
    for scale in (1.0, 0.1, 0.01, 0.001):
        rtol, atol = _tolerances(chain, scale)
        res = integrate(chain, q0, None, 0.3, None, t, method="esdirk4", rtol=rtol, atol=atol)
        other = integrate(chain, q0, None, 0.3, None, t, method="esdirk3", rtol=rtol,
                          atol=atol)
        assert res.status == 0 and res.jacobian == "analytic" and other.status == 0
        errors.append(np.abs(res.q - tight.q).max())
        steps.append(res.stats["steps"])
        third.append(other.stats["steps"])
    assert all(b < a / 3 for a, b in zip(errors[:3], errors[1:3])), errors
    assert errors[2] < 1e-7 and errors[3] < errors[2] / 1.5, errors
    assert all(a < b for a, b in zip(steps, third)), (steps, third)
    assert steps[0] < 0.6 * third[0], (steps, third)


@each_esdirk
def test_output_times_and_chunks_do_not_change_the_steps(loaded, arcs, method):
    chain, q0, t, _ = arcs
    dense = integrate(chain, q0, None, 0.3, None, np.linspace(0, 0.3, 301), method=method)
    sparse_t = np.array([0.0, 0.0123, 0.1, 0.3])
    sparse = integrate(chain, q0, None, 0.3, None, sparse_t, method=method)
    one_chunk = integrate(chain, q0, None, 0.3, None, sparse_t, method=method, chunks=1)
    assert sparse.stats["steps"] == dense.stats["steps"] == one_chunk.stats["steps"]
    np.testing.assert_array_equal(sparse.t, sparse_t)
    np.testing.assert_array_equal(sparse.q[[0, 2, 3]], dense.q[[0, 100, 300]])
    np.testing.assert_array_equal(one_chunk.q, sparse.q)
    np.testing.assert_array_equal(sparse.q[0], q0)


@each_esdirk
def test_the_interpolated_outputs_are_as_accurate_as_the_steps(loaded, arcs, method):
    """Output times between the steps come from the cubic Hermite interpolant, for ESDIRK4
    too: as close to the tight run as the step ends are (runs that stop at 0.1, 0.2 and
    0.3 s, their last step cut to land there)."""
    chain, q0, t, tight = arcs
    rtol, atol = _tolerances(chain, 0.01)
    res = integrate(chain, q0, None, 0.3, None, t, method=method, rtol=rtol, atol=atol)
    assert res.stats["steps"] > len(t)   # so that most outputs fall inside steps
    ends = []
    for k in (10, 20, 30):
        end = integrate(chain, q0, None, float(t[k]), None, [0.0, float(t[k])], method=method,
                        rtol=rtol, atol=atol)
        ends.append(np.abs(end.q[-1] - tight.q[k]).max())
    error = np.abs(res.q - tight.q).max()
    assert error < 3 * max(ends) + 1e-9, (error, ends)


@each_esdirk
def test_events_stop_at_the_edge(loaded, method):
    """Undamped free fall: theta_2 -> 0 in ~10 ms; the run stops at theta_2 = 1e-4, located on
    the step's interpolant; in the bending chart the generic root interface (L_1)."""
    robot = undamped(paper_case("free-fall")[0])
    _, q0, qd0, _ = paper_case("free-fall")
    t_eval = np.linspace(0, 0.1, 101)
    res = integrate(robot, q0, qd0, 0.1, None, t_eval, method=method)
    ref = integrate(robot, q0, qd0, 0.1, None, t_eval, method="bdf", rtol=1e-10, atol=1e-12)
    assert res.status == 1 and res.event == 1 and "theta_2 reached 0.0001" in res.message
    assert res.q[-1, 3] == pytest.approx(1e-4, rel=1e-9)
    assert res.t[-1] == pytest.approx(ref.t[-1], rel=1e-3)
    assert (res.q[:-1, 3] > 1e-4).all() and np.all(np.diff(res.t) > 0)
    bent, u0, ud0, tau = paper_case("in-plane", coordinates="bending")
    stop = integrate(bent, u0, ud0, 0.2, tau, np.linspace(0, 0.2, 201), method=method,
                     events=[Event(2, 0.2390, "L_1 reached 0.239 m")])
    assert stop.status == 1 and stop.q[-1, 2] == pytest.approx(0.2390, rel=1e-9)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_a_failure_keeps_the_valid_part(loaded):
    """No edge events: the undamped free fall goes on towards straight, where the mass matrix
    of the paper chart becomes singular. The ESDIRK's steps shrink there until it gives up
    (CVODE's BDF instead evaluates past it and stops at the failing dynamics); the run ends
    with the part computed so far."""
    robot = undamped(paper_case("free-fall")[0])
    _, q0, qd0, _ = paper_case("free-fall")
    res = integrate(robot, q0, qd0, 0.1, None, np.linspace(0, 0.1, 1001), events=[],
                    method="esdirk3")
    assert res.status == -1 and res.run_status in (cvode.RUN_DYNAMICS_FAILED,
                                                   cvode.RUN_SOLVER_FAILED)
    assert "failed at t = " in res.message
    assert 0.009 < res.t[-1] < 0.0105 and np.isfinite(res.q).all()
    robot.forward_dynamics(res.q, res.qd, np.zeros_like(res.q))   # all valid states


@each_esdirk
def test_max_steps(loaded, method):
    robot, q0, qd0, tau = paper_case("free-fall")
    res = integrate(robot, q0, qd0, 1.0, tau, np.linspace(0, 1, 11), max_steps=20,
                    method=method)
    assert res.status == -1 and "max_steps = 20" in res.message and res.stats["steps"] == 20
    assert 0 < res.t[-1] < 1.0


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@each_esdirk
def test_energy_is_conserved_without_damping(loaded, method):
    """Undamped sections of two arcs swinging under gravity: the total energy stays put to the
    tolerance (the method's numerical damping acts on the unresolved fast modes only)."""
    robot = Robot([Segment.paper(damping=0.0)] * 2, arcs=2, coordinates="bending",
                  damping_model="isotropic")
    q0 = robot.state_from_curvature(0.13, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traj = simulate(robot, q0, None, 0.5, method=method, rtol=1e-8, atol=1e-10,
                        progress=False)
    total = np.asarray(traj.energy)
    assert np.abs(total - total[0]).max() < 1e-6 * np.abs(np.asarray(traj.kinetic)).max()


@each_esdirk
def test_the_statistics_are_the_integrators(loaded, arcs, method):
    chain, q0, t, _ = arcs
    order, implicit = ESDIRKS[method]
    res = integrate(chain, q0, None, 0.3, None, t, method=method)
    s = res.stats
    assert s["last_order"] == order and s["t_reached"] == pytest.approx(0.3)
    assert s["rhs"] == s["dynamics_calls"] and s["rhs_jacobian"] == 0
    # three (five) implicit stages of at least one Newton iteration per attempted step, the
    # first step's size from one more evaluation
    attempts = s["steps"] + s["error_test_failures"]
    assert implicit * attempts <= s["nonlinear_iterations"] <= s["rhs"] - 1
    assert s["jacobian_evaluations"] == s["derivative_calls"] >= 1
    assert 1 <= s["linear_setups"] <= attempts + s["nonlinear_failures"]
    assert s["linear_solver"] == "block"


@each_esdirk
def test_bad_arguments_are_refused_by_name(loaded, arcs, method):
    chain, q0, t, _ = arcs
    with pytest.raises(ValueError, match=f"method='{method}' needs the analytic Jacobian"):
        integrate(chain, q0, None, 0.1, None, t[:5], method=method, jacobian="difference")
    with pytest.raises(ValueError, match="nonlinear='newton'"):
        integrate(chain, q0, None, 0.1, None, t[:5], method=method, nonlinear="fixed-point")
    with pytest.raises(ValueError, match=f"order {ESDIRKS[method][0]}"):
        integrate(chain, q0, None, 0.1, None, t[:5], method=method, max_order=3)
