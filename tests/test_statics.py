"""Static equilibrium under tendon tensions, actuator forces, gravity and a tip wrench."""
import numpy as np
import pytest

from ccdyn_gen import Robot, Segment, StaticsError, Tendon, to_bending

BACKENDS = ("c", "numpy")
CHARTS = ("bending", "paper")
SECTIONS = [Segment.paper(), Segment(radius=0.028, rest_length=0.2, youngs_modulus=10e6,
                                     bending_stiffness=0.15, mass=0.2, damping=0.05)]
TENDONS = [Tendon(1, 0.4, 0.02), Tendon(1, [1.2, 2.9], [0.018, 0.026]), Tendon(0, 3.5, 0.03),
           Tendon(1, -1.0, 0.01, start_section=1)]
TENSIONS = np.array([6.0, 4.0, 9.0, 3.0])


def closed_form(sections, arcs, tendons, T):
    """Parallel routing without gravity: on each arc a constant moment. With the arc's K, L0 and
    M = sum T d (cos b, sin b), S = sum T over the tendons that pass it:
    K tx / L^2 = Mx, K ty / L^2 = My, EA (L - L0) / L0 - K theta^2 / L^3 + S = 0, and with
    theta^2 = L^4 |M|^2 / K^2 the last is linear in L: L = (EA - S) / (EA / L0 - |M|^2 / K)."""
    u = []
    for s, (sec, k) in enumerate(zip(sections, arcs)):
        Mx = My = S = 0.0
        for Tk, t in zip(T, tendons):
            if s in t.sections:
                i = t.sections.index(s)
                Mx += Tk * t.offset[i] * np.cos(t.angle[i])
                My += Tk * t.offset[i] * np.sin(t.angle[i])
                S += Tk
        K, L0 = sec.bending_stiffness / k, sec.rest_length / k
        EA = sec.youngs_modulus * np.pi * sec.radius ** 2
        L = (EA - S) / (EA / L0 - (Mx * Mx + My * My) / K)
        u += [L * L * Mx / K, L * L * My / K, L] * k
    return np.array(u)


@pytest.mark.parametrize("chart", CHARTS)
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("arcs", [1, [2, 3]])
def test_closed_form_statics_of_parallel_routing(chart, backend, arcs):
    robot = Robot(SECTIONS, gravity=(0, 0, 0), coordinates=chart, backend=backend, arcs=arcs,
                  tendons=TENDONS)
    q = robot.static_equilibrium(TENSIONS)
    u = q if chart == "bending" else to_bending(q)
    expected = closed_form(SECTIONS, robot.arcs, TENDONS, TENSIONS)
    assert np.allclose(u, expected, rtol=1e-9, atol=1e-9 * np.abs(expected[0::3]).max())
    # and it is an equilibrium of the robot's own equations
    zero = np.zeros(robot.n_dof)
    pull = -robot.actuator_jacobian(q).T @ TENSIONS
    assert np.allclose(robot.generalized_forces(q, zero, zero), pull, rtol=0,
                       atol=1e-9 * np.abs(pull).max())


@pytest.mark.parametrize("backend", BACKENDS)
def test_closed_form_statics_of_the_paper_actuators(backend):
    """The paper's actuators (which may push): tau_act = -T of the equivalent tendons."""
    robot = Robot(SECTIONS, gravity=(0, 0, 0), coordinates="bending", backend=backend)
    tau = np.array([-30.0, 10.0, 5.0, 8.0, -12.0, 0.0])
    tendons = [t for s, seg in enumerate(SECTIONS) for t in Tendon.paper_actuators(s, seg.radius)]
    u = robot.static_equilibrium(tau)
    expected = closed_form(SECTIONS, robot.arcs, tendons, -tau)
    assert np.allclose(u, expected, rtol=1e-9, atol=1e-9 * np.abs(expected[0::3]).max())


@pytest.mark.parametrize("chart", CHARTS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_equilibrium_with_gravity_payload_and_tip_wrench(chart, backend):
    """The load balance ID(q, 0, 0; w) = -J_t^T T holds, in either chart, from straight."""
    robot = Robot(SECTIONS, coordinates=chart, backend=backend, arcs=[1, 2], tip_mass=0.05,
                  tendons=TENDONS, slice_inertia="disk" if backend == "numpy" else "none")
    w = np.array([0.3, -0.2, 0.1, 0.01, 0.0, -0.02])
    q = robot.static_equilibrium(TENSIONS, tip_wrench=w)
    zero = np.zeros(robot.n_dof)
    load = robot.generalized_forces(q, zero, zero, tip_wrench=w)
    pull = -robot.actuator_jacobian(q).T @ TENSIONS
    assert np.allclose(load, pull, rtol=0, atol=1e-9 * np.abs(pull).max())
    if chart == "paper":
        bending = robot.with_options(coordinates="bending").static_equilibrium(TENSIONS,
                                                                              tip_wrench=w)
        assert np.allclose(to_bending(q), bending, rtol=1e-10, atol=1e-12)


def test_simulate_settles_at_the_equilibrium():
    """Released straight under constant tensions and gravity, the damped robot comes to rest
    at static_equilibrium (the compiled loop)."""
    sections = [s.__class__(**{**s.__dict__, "axial_damping": 50.0}) for s in SECTIONS]
    robot = Robot(sections, coordinates="bending", damping_model="isotropic", backend="c",
                  tendons=TENDONS)
    target = robot.static_equilibrium(TENSIONS)
    traj = robot.simulate(robot.state_from_curvature(0.0, 0.0), np.zeros(6), 7.0,
                          actuation=TENSIONS, t_eval=[0.0, 7.0], rtol=1e-9, atol=1e-11)
    assert np.abs(traj.q[0] - target).max() > 0.1
    assert np.allclose(traj.q[-1], target, rtol=0, atol=1e-8)
    assert np.abs(traj.qd[-1]).max() < 1e-7


def test_displacement_controlled_tendons():
    """T = k_t max(0, l - l_slack + u): the equilibrium under displacements is the equilibrium
    under the tensions it produces; a tendon that would push goes slack (T = 0)."""
    tendons = [Tendon(1, 0.4, 0.02, stiffness=2000.0), Tendon(1, 0.4 + np.pi, 0.02, stiffness=2000.0),
               Tendon(0, 2.0, 0.03, stiffness=5000.0, slack_length=0.2395)]
    robot = Robot(SECTIONS, coordinates="bending", backend="c", tendons=tendons)
    disp = np.array([0.004, -0.002, 0.0])
    q = robot.static_equilibrium(displacement=disp)
    T = robot.tendon_tensions(q, disp)
    l = robot.actuator_lengths(q)
    assert T[1] == 0 and l[1] - 0.44 + disp[1] < 0           # slack
    assert np.isclose(T[0], 2000.0 * (l[0] - 0.44 + disp[0]), rtol=1e-14)
    assert np.isclose(T[2], 5000.0 * (l[2] - 0.2395), rtol=1e-14) and T[2] > 0
    assert np.allclose(robot.static_equilibrium(T), q, rtol=1e-9, atol=1e-12)
    drive = robot.displacement_drive(disp)
    assert np.array_equal(drive(0.0, q, np.zeros(6)), T)
    with pytest.raises(ValueError, match=r"tendons\[0\] has no stiffness"):
        Robot(SECTIONS, coordinates="bending", tendons=TENDONS).static_equilibrium(
            displacement=np.zeros(4))


def test_not_converging_is_a_clear_error():
    robot = Robot(SECTIONS, coordinates="bending", backend="c", tendons=TENDONS)
    with pytest.raises(StaticsError, match=r"did not converge in 1 iterations \(residual") as err:
        robot.static_equilibrium(TENSIONS * 10, max_iter=1)
    assert isinstance(err.value, RuntimeError) and err.value.iterations == 1
    assert err.value.residual > 0 and err.value.state.shape == (6,)


def test_paper_chart_straight_solution_and_bad_input():
    robot = Robot(SECTIONS, coordinates="paper", backend="c", gravity=(0, 0, 0), tendons=TENDONS)
    with pytest.raises(ValueError, match="straight arc, which the paper chart cannot represent"):
        robot.static_equilibrium(np.zeros(4))
    with pytest.raises(ValueError, match=r"actuation must have shape \(4,\)"):
        robot.static_equilibrium(np.ones(3))
    with pytest.raises(ValueError, match="give actuation or displacement, not both"):
        robot.static_equilibrium(np.ones(4), displacement=np.zeros(4))


@pytest.mark.parametrize("backend", BACKENDS)
def test_hanging_robot_stretches_by_its_weight(backend):
    """Base turned so that the backbone hangs along gravity: straight, and each section
    stretched by the weight below its middle, EA (L_s - L0) / L0 = g (M_s / 2 + masses
    beyond it) (consistent mass model). Also checks that a copy at another base pose solves
    its own statics (not the cached one of the original)."""
    robot = Robot(SECTIONS, coordinates="bending", backend=backend, tip_mass=0.05)
    robot.static_equilibrium()
    down = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])      # base z along world -y
    u = robot.at_base_pose(down, np.zeros(3)).static_equilibrium()
    g = 9.8067
    beyond = [SECTIONS[1].mass + 0.05, 0.05]
    for s, sec in enumerate(SECTIONS):
        EA = sec.youngs_modulus * np.pi * sec.radius ** 2
        L = sec.rest_length * (1 + g * (sec.mass / 2 + beyond[s]) / EA)
        assert abs(u[3 * s]) < 1e-14 and abs(u[3 * s + 1]) < 1e-14
        assert np.isclose(u[3 * s + 2], L, rtol=1e-12)


@pytest.mark.parametrize("drive", ["tension", "displacement"])
def test_capstan_friction_along_the_routing(drive):
    """friction, motion: the tension on each arc is the base tension times
    exp(-m mu Theta), Theta the bend angle wrapped up to the arc's middle. Without gravity each
    arc then carries the moment of its own tensions (K tx / L^2 = sum T f d cos b): the
    curvature falls along a tendon being hauled in and rises along one being let out; mu = 0
    or motion 0 is the frictionless equilibrium; Newton converges in a few iterations (the
    factors' derivatives in its matrix)."""
    tendons = [Tendon(1, 0.3, 0.02, stiffness=3000.0), Tendon(0, 2.0, 0.025, stiffness=3000.0)]
    robot = Robot(SECTIONS, gravity=(0, 0, 0), coordinates="bending", backend="c", arcs=[3, 2],
                  tendons=tendons)
    mu = np.array([0.3, 0.2])
    disp = np.array([0.006, 0.003])

    def solve(**kw):
        if drive == "tension":
            return robot.static_equilibrium([9.0, 6.0], max_iter=15, **kw)
        return robot.static_equilibrium(displacement=disp, max_iter=15, **kw)

    plain = solve()
    assert np.allclose(solve(friction=0.0, motion=[1, -1]), plain, rtol=0, atol=1e-14)
    assert np.allclose(solve(friction=mu, motion=[0, 0]), plain, rtol=0, atol=1e-14)
    for sign in (1, -1):
        u = solve(friction=mu, motion=[sign, sign])
        T = [9.0, 6.0] if drive == "tension" else robot.tendon_tensions(u, disp)
        arcs = u.reshape(-1, 3)
        theta = np.hypot(arcs[:, 0], arcs[:, 1])
        section_of = [0, 0, 0, 1, 1]
        moment = np.zeros((5, 2))
        for Tk, t, m in zip(T, tendons, mu):
            wrapped = 0.0
            for a in range(5):
                if section_of[a] not in t.sections:
                    continue
                f = np.exp(-sign * m * (wrapped + theta[a] / 2))
                wrapped += theta[a]
                moment[a] += Tk * f * t.offset[0] * np.array([np.cos(t.angle[0]),
                                                              np.sin(t.angle[0])])
        K = np.array([SECTIONS[s].bending_stiffness / robot.arcs[s] for s in section_of])
        assert np.allclose(K[:, None] * arcs[:, :2] / arcs[:, 2:] ** 2, moment, rtol=1e-8)
        steps = np.diff(theta[:3])         # section 1's arcs, passed by both tendons
        assert np.all(sign * steps < 0)
    # no drive: nothing pulls, the friction changes nothing
    assert np.allclose(robot.static_equilibrium(friction=mu, motion=[1, 1]),
                       robot.static_equilibrium(), rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="friction and motion go together"):
        robot.static_equilibrium(displacement=disp, friction=0.1)
    with pytest.raises(ValueError, match=r"friction: every capstan coefficient must be finite "
                                         r"and >= 0"):
        robot.static_equilibrium(displacement=disp, friction=[0.1, -0.1], motion=[1, 1])
    with pytest.raises(ValueError, match=r"motion: each tendon's sign must be \+1"):
        robot.static_equilibrium(displacement=disp, friction=0.1, motion=[1, 0.5])
    with pytest.raises(ValueError, match=r"motion must have shape \(2,\)"):
        robot.static_equilibrium(displacement=disp, friction=0.1, motion=[1])
    with pytest.raises(ValueError, match="friction: only for a robot with tendons"):
        Robot(SECTIONS, coordinates="bending").static_equilibrium(friction=0.1, motion=[1])
