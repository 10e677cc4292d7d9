"""Sections made of several constant-curvature arcs driven by the same actuators."""
import numpy as np
import pytest

from ccdyn_gen import Robot, Segment

BACKENDS = ("c", "numpy")


def _sections(rng, S):
    return [Segment(radius=0.0325 * rng.uniform(0.7, 1.3), rest_length=0.24 * rng.uniform(0.7, 1.3),
                    youngs_modulus=15e6 * rng.uniform(0.5, 2), bending_stiffness=0.25 * rng.uniform(0.5, 2),
                    mass=0.255 * rng.uniform(0.5, 2), damping=0.05 * rng.uniform(0.5, 2))
            for _ in range(S)]


def _state(rng, robot, scale=1.0):
    n = robot.n_dof
    u = np.empty(n)
    u[0::3], u[1::3] = rng.uniform(-1, 1, n // 3), rng.uniform(-1, 1, n // 3)
    u[2::3] = robot.rest_lengths() * rng.uniform(0.8, 1.2, n // 3)
    return u, scale * rng.normal(size=n), scale * rng.normal(size=n)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_section_of_k_arcs_is_a_chain_of_split_segments(backend):
    """Same generalized forces, H and energy as a plain chain with the split parameters
    (L0/k, M/k, K/k, c/k, same R and E); only the actuation differs."""
    rng = np.random.default_rng(1)
    secs = _sections(rng, 2)
    robot = Robot(secs, arcs=[3, 2], coordinates="bending", backend=backend)
    chain = Robot([a for s, k in zip(secs, (3, 2)) for a in s.split(k)], coordinates="bending",
                  backend=backend)
    assert robot.n_segments == 5 and robot.n_dof == 15 and robot.n_actuators == 6
    a = chain.segments[0]
    assert (a.rest_length, a.mass, a.bending_stiffness, a.damping) == (
        secs[0].rest_length / 3, secs[0].mass / 3, secs[0].bending_stiffness / 3,
        secs[0].damping / 3) and (a.radius, a.youngs_modulus) == (secs[0].radius,
                                                                  secs[0].youngs_modulus)
    u, ud, udd = _state(rng, robot)
    assert np.array_equal(robot.params, chain.params)
    assert np.array_equal(robot.generalized_forces(u, ud, udd), chain.generalized_forces(u, ud, udd))
    assert np.array_equal(robot.mass_matrix(u), chain.mass_matrix(u))
    assert np.array_equal(np.array(robot.energy(u, ud)), np.array(chain.energy(u, ud)))
    # the actuation: each section's three forces act on every one of its arcs
    tau = rng.uniform(-20, 20, 6)
    per_arc = np.concatenate([np.tile(tau[:3], 3), np.tile(tau[3:], 2)])
    assert np.array_equal(robot.forward_dynamics(u, ud, tau), chain.forward_dynamics(u, ud, per_arc))


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_one_arc_per_section_is_todays_robot_bit_for_bit(coordinates):
    rng = np.random.default_rng(2)
    secs = _sections(rng, 3)
    a, b = Robot(secs, coordinates=coordinates), Robot(secs, arcs=1, coordinates=coordinates)
    assert a.segments == b.segments == tuple(secs) and np.array_equal(a.params, b.params)
    q = a.state_from_curvature(rng.uniform(1, 3, 3), rng.uniform(-3, 3, 3))
    qd, qdd = rng.normal(size=9), rng.normal(size=9)
    for f in ("generalized_forces", "inverse_dynamics", "forward_dynamics"):
        assert np.array_equal(getattr(a, f)(q, qd, qdd), getattr(b, f)(q, qd, qdd))
    assert np.array_equal(a.actuator_jacobian(q), b.actuator_jacobian(q))
    assert a.actuator_jacobian(q).shape == (9, 9)


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_actuator_lengths_add_up_and_their_jacobian_is_J_act(coordinates):
    rng = np.random.default_rng(3)
    secs = _sections(rng, 2)
    robot = Robot(secs, arcs=4, coordinates=coordinates, backend="numpy")
    chain = Robot([a for s in secs for a in s.split(4)], coordinates=coordinates, backend="numpy")
    q = robot.state_from_curvature(rng.uniform(1, 3, 2), rng.uniform(-3, 3, 2))
    q = q * rng.uniform(0.9, 1.1, q.size)            # arcs of one section now differ
    per_arc = chain.actuator_lengths(q)
    sums = per_arc.reshape(2, 4, 3).sum(axis=1).ravel()
    assert np.allclose(robot.actuator_lengths(q), sums, rtol=1e-15)
    J = robot.actuator_jacobian(q)
    assert J.shape == (6, 24)
    h = 1e-6
    num = np.stack([(robot.actuator_lengths(q + h * e) - robot.actuator_lengths(q - h * e)) / (2 * h)
                    for e in np.eye(24)], axis=-1)
    assert np.allclose(J, num, rtol=1e-7, atol=1e-9)
    # a constant-curvature section of k arcs has the lengths of the same section as one arc
    one = Robot(secs, coordinates=coordinates, backend="numpy")
    assert np.allclose(robot.actuator_lengths(robot.state_from_curvature([2.0, 1.5], [0.3, -1])),
                       one.actuator_lengths(one.state_from_curvature([2.0, 1.5], [0.3, -1])),
                       rtol=1e-14)


@pytest.mark.parametrize("backend", BACKENDS)
def test_actuator_fit_is_least_squares_in_the_metric_of_the_motion(backend):
    rng = np.random.default_rng(4)
    robot = Robot(_sections(rng, 2), arcs=3, coordinates="bending", backend=backend)
    u, ud, udd = _state(rng, robot)
    tau = rng.uniform(-20, 20, 6)
    # an achievable motion: the fit returns its actuation and no residual
    achievable = robot.forward_dynamics(u, ud, tau)
    fit = robot.actuator_fit(u, ud, achievable)
    assert np.allclose(fit["tau_act"], tau, rtol=1e-8, atol=1e-8)
    assert np.abs(fit["residual"]).max() < 1e-8 * np.abs(robot.generalized_forces(u, ud, achievable)).max()
    assert np.array_equal(robot.inverse_dynamics(u, ud, achievable), fit["tau_act"])
    # any motion: the achieved acceleration is FD of the fitted forces, and no other forces
    # come closer in the H-norm
    fit = robot.actuator_fit(u, ud, udd)
    assert np.allclose(fit["qdd"], robot.forward_dynamics(u, ud, fit["tau_act"]), rtol=1e-8, atol=1e-8)
    H = robot.mass_matrix(u)

    def miss(t):
        e = udd - robot.forward_dynamics(u, ud, t)
        return e @ H @ e
    best = miss(fit["tau_act"])
    assert best > 0
    for _ in range(20):
        assert miss(fit["tau_act"] + rng.normal(scale=0.5, size=6)) > best


@pytest.mark.parametrize("backend", BACKENDS)
def test_power_balance_with_section_actuation(backend):
    """dE/dt = qd . (J_act^T tau_act - tau_dmp) with J_act of shape (3S, 3N)."""
    rng = np.random.default_rng(5)
    robot = Robot(_sections(rng, 2), arcs=[2, 3], coordinates="bending", damping_model="isotropic",
                  backend=backend)
    for _ in range(5):
        u, ud, _ = _state(rng, robot)
        tau = rng.uniform(-20, 20, 6)
        udd = robot.forward_dynamics(u, ud, tau)
        terms = robot.load_terms(u, ud, udd)
        power = ud @ (robot.actuator_jacobian(u).T @ tau - terms["damping"])
        flows = sum(abs(ud @ terms[k]) for k in terms) + abs(ud @ (robot.actuator_jacobian(u).T @ tau))
        h = 1e-4 / max(1.0, np.abs(ud).max(), np.sqrt(np.abs(udd).max()))

        def E(s):
            return sum(robot.energy(u + ud * s + udd * s * s / 2, ud + udd * s))
        rate = (8 * (E(h) - E(-h)) - (E(2 * h) - E(-2 * h))) / (12 * h)
        assert abs(rate - power) < 1e-6 * flows


def test_energy_conserved_undamped_with_arcs():
    from scipy.integrate import solve_ivp
    seg = Segment.paper(damping=0.0)
    robot = Robot([seg, seg], arcs=2, coordinates="bending", backend="c")
    u0 = robot.state_from_curvature(0.13, -np.pi / 2)
    n = robot.n_dof
    zero = np.zeros(robot.n_actuators)
    sol = solve_ivp(lambda t, y: np.concatenate([y[n:], robot.forward_dynamics(y[:n], y[n:], zero)]),
                    (0, 0.05), np.concatenate([u0, np.zeros(n)]), method="DOP853", rtol=1e-10,
                    atol=1e-12, t_eval=np.linspace(0, 0.05, 101))
    T, V = robot.energy(sol.y[:n].T, sol.y[n:].T)
    assert np.abs(T + V - (T + V)[0]).max() < 1e-6 * T.max()


@pytest.mark.parametrize("arcs", [0, -1, 1.5, True, "2", [2], [2, 0], None])
def test_bad_arc_counts_are_rejected(arcs):
    with pytest.raises(ValueError, match="arcs must be an integer >= 1"):
        Robot.paper(arcs=arcs)


def test_actuation_shape_is_per_section():
    robot = Robot.paper(arcs=2, coordinates="bending", backend="numpy")
    u = robot.state_from_curvature(0.0, 0.0)
    with pytest.raises(ValueError, match=r"tau_act must have shape \(\.\.\., 6\)"):
        robot.forward_dynamics(u, np.zeros(12), np.zeros(12))
    with pytest.raises(ValueError, match="tau_act must be finite"):
        robot.forward_dynamics(u, np.zeros(12), [np.nan] * 6)
    assert robot.forward_dynamics(np.stack([u, u]), np.zeros(12), np.zeros(6)).shape == (2, 12)
    assert robot.with_options(damping_model="isotropic").arcs == (2, 2)
