"""The compiled loop's own integrator, ESDIRK3(2)4L[2]SA (csrc/ccdyn_esdirk.c, method="esdirk3"):
its order, agreement with a tight CVODE run, output times that do not change the steps,
events, failures, max_steps, energy, and the statistics it reports."""
import warnings

import numpy as np
import pytest

from ccdyn_gen import Robot, Segment
from ccdyn_gen.backends.c import integrator as cvode_build
from ccdyn_gen.simulation import cvode
from ccdyn_gen.simulation.cvode import Event, integrate
from ccdyn_gen.simulation.simulate import paper_case, simulate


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


def test_output_times_and_chunks_do_not_change_the_steps(loaded, arcs):
    chain, q0, t, _ = arcs
    dense = integrate(chain, q0, None, 0.3, None, np.linspace(0, 0.3, 301), method="esdirk3")
    sparse_t = np.array([0.0, 0.0123, 0.1, 0.3])
    sparse = integrate(chain, q0, None, 0.3, None, sparse_t, method="esdirk3")
    one_chunk = integrate(chain, q0, None, 0.3, None, sparse_t, method="esdirk3", chunks=1)
    assert sparse.stats["steps"] == dense.stats["steps"] == one_chunk.stats["steps"]
    np.testing.assert_array_equal(sparse.t, sparse_t)
    np.testing.assert_array_equal(sparse.q[[0, 2, 3]], dense.q[[0, 100, 300]])
    np.testing.assert_array_equal(one_chunk.q, sparse.q)
    np.testing.assert_array_equal(sparse.q[0], q0)


def test_the_interpolated_outputs_are_third_order_accurate(loaded, arcs):
    """Output times between the steps come from the cubic Hermite interpolant: as close to
    the tight run as the step ends are."""
    chain, q0, t, tight = arcs
    rtol, atol = _tolerances(chain, 0.01)
    res = integrate(chain, q0, None, 0.3, None, t, method="esdirk3", rtol=rtol, atol=atol)
    ends = integrate(chain, q0, None, 0.3, None, [0.0, 0.3], method="esdirk3", rtol=rtol,
                     atol=atol)
    assert res.stats["steps"] > len(t)   # so that most outputs fall inside steps
    error = np.abs(res.q - tight.q).max()
    assert error < 3 * np.abs(ends.q[-1] - tight.q[-1]).max() + 1e-9, error


def test_events_stop_at_the_edge(loaded):
    """Undamped free fall: theta_2 -> 0 in ~10 ms; the run stops at theta_2 = 1e-4, located on
    the step's interpolant; in the bending chart the generic root interface (L_1)."""
    robot = undamped(paper_case("free-fall")[0])
    _, q0, qd0, _ = paper_case("free-fall")
    t_eval = np.linspace(0, 0.1, 101)
    res = integrate(robot, q0, qd0, 0.1, None, t_eval, method="esdirk3")
    ref = integrate(robot, q0, qd0, 0.1, None, t_eval, method="bdf", rtol=1e-10, atol=1e-12)
    assert res.status == 1 and res.event == 1 and "theta_2 reached 0.0001" in res.message
    assert res.q[-1, 3] == pytest.approx(1e-4, rel=1e-9)
    assert res.t[-1] == pytest.approx(ref.t[-1], rel=1e-3)
    assert (res.q[:-1, 3] > 1e-4).all() and np.all(np.diff(res.t) > 0)
    bent, u0, ud0, tau = paper_case("in-plane", coordinates="bending")
    stop = integrate(bent, u0, ud0, 0.2, tau, np.linspace(0, 0.2, 201), method="esdirk3",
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


def test_max_steps(loaded):
    robot, q0, qd0, tau = paper_case("free-fall")
    res = integrate(robot, q0, qd0, 1.0, tau, np.linspace(0, 1, 11), max_steps=20,
                    method="esdirk3")
    assert res.status == -1 and "max_steps = 20" in res.message and res.stats["steps"] == 20
    assert 0 < res.t[-1] < 1.0


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_energy_is_conserved_without_damping(loaded):
    """Undamped sections of two arcs swinging under gravity: the total energy stays put to the
    tolerance (the method's numerical damping acts on the unresolved fast modes only)."""
    robot = Robot([Segment.paper(damping=0.0)] * 2, arcs=2, coordinates="bending",
                  damping_model="isotropic")
    q0 = robot.state_from_curvature(0.13, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traj = simulate(robot, q0, None, 0.5, method="esdirk3", rtol=1e-8, atol=1e-10,
                        progress=False)
    total = np.asarray(traj.energy)
    assert np.abs(total - total[0]).max() < 1e-6 * np.abs(np.asarray(traj.kinetic)).max()


def test_the_statistics_are_the_integrators(loaded, arcs):
    chain, q0, t, _ = arcs
    res = integrate(chain, q0, None, 0.3, None, t, method="esdirk3")
    s = res.stats
    assert s["last_order"] == 3 and s["t_reached"] == pytest.approx(0.3)
    assert s["rhs"] == s["dynamics_calls"] and s["rhs_jacobian"] == 0
    # three implicit stages of at least one Newton iteration per attempted step, the first
    # step's size from one more evaluation
    attempts = s["steps"] + s["error_test_failures"]
    assert 3 * attempts <= s["nonlinear_iterations"] <= s["rhs"] - 1
    assert s["jacobian_evaluations"] == s["derivative_calls"] >= 1
    assert 1 <= s["linear_setups"] <= attempts + s["nonlinear_failures"]
    assert s["linear_solver"] == "block"


def test_bad_arguments_are_refused_by_name(loaded, arcs):
    chain, q0, t, _ = arcs
    with pytest.raises(ValueError, match="analytic Jacobian"):
        integrate(chain, q0, None, 0.1, None, t[:5], method="esdirk3", jacobian="difference")
    with pytest.raises(ValueError, match="nonlinear='newton'"):
        integrate(chain, q0, None, 0.1, None, t[:5], method="esdirk3", nonlinear="fixed-point")
    with pytest.raises(ValueError, match="max_order"):
        integrate(chain, q0, None, 0.1, None, t[:5], method="esdirk3", max_order=3)
