"""Tendons through several sections: lengths, Jacobian, tensions as generalized forces."""
import pickle
import re

import numpy as np
import pytest

from ccdyn_gen import Robot, Segment, Tendon, to_bending
from ccdyn_gen.model.tendons import PAPER_ANGLES

BACKENDS = ("c", "numpy")
CHARTS = ("bending", "paper")


def _sections(rng, S):
    return [Segment(radius=0.0325 * rng.uniform(0.7, 1.3), rest_length=0.24 * rng.uniform(0.7, 1.3),
                    youngs_modulus=15e6 * rng.uniform(0.5, 2),
                    bending_stiffness=0.25 * rng.uniform(0.5, 2), mass=0.255 * rng.uniform(0.5, 2),
                    damping=0.05 * rng.uniform(0.5, 2)) for _ in range(S)]


def _tendons():
    """Through both sections (one routing, and routing that changes at the joint), through
    section 1 only, from section 2's base only, and one at offset 0."""
    return [Tendon(1, 0.4, 0.02), Tendon(1, [1.2, 2.9], [0.018, 0.026]), Tendon(0, 3.5, 0.03),
            Tendon(1, -1.0, 0.01, start_section=1), Tendon(1, 0.0, 0.0)]


def _robot(rng, chart, backend, arcs=1, **options):
    return Robot(_sections(rng, 2), coordinates=chart, backend=backend, arcs=arcs,
                 tendons=_tendons(), **options)


def _state(rng, robot):
    """A bent state in the robot's chart (no arc straight), with velocities."""
    n = robot.n_dof
    u = np.empty(n)
    u[0::3], u[1::3] = rng.uniform(-0.8, 0.8, n // 3), rng.uniform(-0.8, 0.8, n // 3)
    u[2::3] = robot.rest_lengths() * rng.uniform(0.9, 1.1, n // 3)
    ud = rng.normal(size=n)
    if robot.coordinates == "paper":
        from ccdyn_gen import to_paper
        return to_paper(u, ud)
    return u, ud


def _lengths_reference(robot, q):
    """Tendon lengths straight from the routing: per arc theta (r - d cos(b - phi)) in the paper
    chart, L - d (tx cos b + ty sin b) in the bending chart."""
    first = np.concatenate([[0], np.cumsum(robot.arcs)])
    out = []
    for t in robot.tendons:
        total = 0.0
        for s, b, d in zip(t.sections, t.angle, t.offset):
            for a in range(first[s], first[s + 1]):
                x, y, z = q[3 * a:3 * a + 3]
                total += (z - d * (x * np.cos(b) + y * np.sin(b)) if robot.coordinates == "bending"
                          else x * (y - d * np.cos(b - z)))
        out.append(total)
    return np.array(out)


@pytest.mark.parametrize("chart", CHARTS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_lengths_and_their_jacobian(chart, backend):
    """actuator_lengths against the routing; actuator_jacobian = dl/dq by central differences;
    in the bending chart J_t is constant."""
    rng = np.random.default_rng(1)
    robot = _robot(rng, chart, backend, arcs=[2, 1])
    assert robot.n_actuators == 5
    q, _ = _state(rng, robot)
    l = robot.actuator_lengths(q)
    assert l.shape == (5,)
    assert np.allclose(l, _lengths_reference(robot, q), rtol=1e-14, atol=1e-15)
    J = robot.actuator_jacobian(q)
    assert J.shape == (5, robot.n_dof)
    h = 1e-6
    fd = np.stack([(robot.actuator_lengths(q + h * e) - robot.actuator_lengths(q - h * e)) / (2 * h)
                   for e in np.eye(robot.n_dof)], axis=-1)
    assert np.allclose(J, fd, rtol=1e-7, atol=1e-9)
    if chart == "bending":
        q2, _ = _state(rng, robot)
        assert np.allclose(robot.actuator_jacobian(q2), J, rtol=0, atol=1e-15)
    # batches
    assert robot.actuator_lengths(np.stack([q, q])).shape == (2, 5)


@pytest.mark.parametrize("chart", CHARTS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_tensions_pull_generalized_forces_are_minus_Jt_T(chart, backend):
    """H qdd + ID(q, qd, 0) = -J_t^T T, with gravity; inverse_dynamics recovers T exactly."""
    rng = np.random.default_rng(2)
    robot = _robot(rng, chart, backend, tip_mass=0.03)
    for _ in range(3):
        q, qd = _state(rng, robot)
        T = rng.uniform(0, 30, 5)
        qdd = robot.forward_dynamics(q, qd, T)
        load = robot.generalized_forces(q, qd, qdd)
        J = robot.actuator_jacobian(q)
        assert np.allclose(load, -J.T @ T, rtol=1e-9, atol=1e-9 * np.abs(J.T @ T).max())
        assert np.allclose(robot.inverse_dynamics(q, qd, qdd), T, rtol=1e-8, atol=1e-8)
        fit = robot.actuator_fit(q, qd, qdd)
        assert np.abs(fit["residual"]).max() < 1e-8 * np.abs(load).max()
        assert np.allclose(fit["qdd"], qdd, rtol=1e-7, atol=1e-7)
    H = robot.mass_matrix(q)
    assert np.allclose(H, H.T) and np.linalg.eigvalsh(H)[0] > 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_paper_actuators_are_a_special_case(backend):
    """A section's own three tendons (start = end = section, offset R, angles beta_j) pulling T
    are the paper's actuators with tau_act = -T (which may also push), in both charts."""
    secs = _sections(np.random.default_rng(3), 2)
    tendons = [t for s, seg in enumerate(secs) for t in Tendon.paper_actuators(s, seg.radius)]
    rng = np.random.default_rng(4)
    for chart in CHARTS:
        paper = Robot(secs, coordinates=chart, backend=backend)
        tendon = Robot(secs, coordinates=chart, backend=backend, tendons=tendons)
        q, qd = _state(rng, paper)
        T = rng.uniform(0, 40, 6)
        assert np.allclose(tendon.actuator_lengths(q), paper.actuator_lengths(q), rtol=1e-14)
        assert np.allclose(tendon.actuator_jacobian(q), paper.actuator_jacobian(q),
                           rtol=1e-12, atol=1e-14)
        assert np.allclose(tendon.forward_dynamics(q, qd, T), paper.forward_dynamics(q, qd, -T),
                           rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
def test_power_balance_with_tendons(backend):
    """dE/dt = qd . (-J_t^T T - tau_dmp), arcs and routing through both sections."""
    rng = np.random.default_rng(5)
    robot = _robot(rng, "bending", backend, arcs=[2, 1], damping_model="isotropic")
    for _ in range(4):
        u, ud = _state(rng, robot)
        T = rng.uniform(0, 30, 5)
        udd = robot.forward_dynamics(u, ud, T)
        terms = robot.load_terms(u, ud, udd)
        actuation = -robot.actuator_jacobian(u).T @ T
        power = ud @ (actuation - terms["damping"])
        flows = sum(abs(ud @ terms[k]) for k in terms) + abs(ud @ actuation)
        h = 1e-4 / max(1.0, np.abs(ud).max(), np.sqrt(np.abs(udd).max()))

        def E(s):
            return sum(robot.energy(u + ud * s + udd * s * s / 2, ud + udd * s))
        rate = (8 * (E(h) - E(-h)) - (E(2 * h) - E(-2 * h))) / (12 * h)
        assert abs(rate - power) < 1e-6 * flows


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_charts_are_covariant_with_tendons(backend):
    """At rest the same tensions give u'' = (du/dq) q'' and J_t,q = J_t,u du/dq."""
    rng = np.random.default_rng(6)
    secs = _sections(rng, 2)
    paper = Robot(secs, coordinates="paper", backend=backend, tendons=_tendons())
    bending = Robot(secs, coordinates="bending", backend=backend, tendons=_tendons())
    q, _ = _state(rng, paper)
    u = to_bending(q)
    h = 1e-6
    dudq = np.stack([(to_bending(q + h * e) - to_bending(q - h * e)) / (2 * h)
                     for e in np.eye(6)], axis=-1)
    assert np.allclose(paper.actuator_jacobian(q), bending.actuator_jacobian(u) @ dudq,
                       rtol=1e-8, atol=1e-10)
    T = rng.uniform(0, 30, 5)
    zero = np.zeros(6)
    assert np.allclose(bending.forward_dynamics(u, zero, T),
                       dudq @ paper.forward_dynamics(q, zero, T), rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("backend", BACKENDS)
def test_derivatives_and_linearize_take_tensions(backend):
    rng = np.random.default_rng(7)
    robot = _robot(rng, "bending", backend, arcs=[1, 2])
    u, ud = _state(rng, robot)
    T = rng.uniform(1, 30, 5)
    dq, dqd, dT = robot.forward_dynamics_derivatives(u, ud, T)
    assert dT.shape == (robot.n_dof, 5)
    h = 1e-4
    fd = np.stack([(robot.forward_dynamics(u, ud, T + h * e) - robot.forward_dynamics(u, ud, T - h * e))
                   / (2 * h) for e in np.eye(5)], axis=-1)
    assert np.allclose(dT, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    fdq = np.stack([(robot.forward_dynamics(u + 1e-6 * e, ud, T)
                     - robot.forward_dynamics(u - 1e-6 * e, ud, T)) / 2e-6
                    for e in np.eye(robot.n_dof)], axis=-1)
    assert np.allclose(dq, fdq, rtol=1e-5, atol=1e-5 * np.abs(fdq).max())
    A, B = robot.linearize(u, ud, T)
    assert A.shape == (18, 18) and B.shape == (18, 5)
    assert np.array_equal(B[robot.n_dof:], dT)


def test_inverse_dynamics_is_nonnegative_least_squares():
    """When the motion needs a push, the tensions stay >= 0 and no nonnegative perturbation
    does better in the kinetic-energy metric."""
    rng = np.random.default_rng(8)
    robot = _robot(rng, "bending", "c")
    u, ud = _state(rng, robot)
    T_push = np.array([-20.0, 10, 5, 3, -8])        # not achievable with tendons
    paper_equivalent = Robot(robot.sections, coordinates="bending", backend="c")
    J = robot.actuator_jacobian(u)
    H = robot.mass_matrix(u)
    # the acceleration of that (forbidden) actuation
    qdd = np.linalg.solve(H, -J.T @ T_push - robot.generalized_forces(u, ud, np.zeros(6)))
    fit = robot.actuator_fit(u, ud, qdd)
    T = fit["tau_act"]
    assert np.all(T >= 0) and np.abs(fit["residual"]).max() > 1e-3

    def miss(T):
        r = robot.generalized_forces(u, ud, qdd) + J.T @ T
        return r @ np.linalg.solve(H, r)
    best = miss(T)
    for _ in range(50):
        trial = np.maximum(T + rng.normal(scale=0.5, size=5), 0)
        assert miss(trial) >= best * (1 - 1e-12)
    assert np.array_equal(robot.inverse_dynamics(u, ud, qdd), T)
    del paper_equivalent


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_negative_tension_is_refused_by_name(backend):
    rng = np.random.default_rng(9)
    robot = _robot(rng, "bending", backend)
    u, ud = _state(rng, robot)
    T = np.array([1.0, -2.0, 0, 0, 0])
    rule = r"tendon 1 \(tendons\[1\]\) must be >= 0 \(tension >= 0"
    with pytest.raises(ValueError, match=rule):
        robot.forward_dynamics(u, ud, T)
    with pytest.raises(ValueError, match=rule):
        robot.linearize(u, ud, T)
    with pytest.raises(ValueError, match=rule):
        robot.forward_dynamics_derivatives(u, ud, T)
    with pytest.raises(ValueError, match=rule):
        robot.simulate(u, ud, 0.01, actuation=T)
    with pytest.raises(ValueError, match=rule):
        robot.static_equilibrium(T)
    with pytest.raises(ValueError, match="one tension per tendon"):
        robot.forward_dynamics(u, ud, np.ones(4))
    with pytest.raises(ValueError, match="finite"):
        robot.forward_dynamics(u, ud, [np.nan, 0, 0, 0, 0])


@pytest.mark.parametrize("kwargs, rule", [
    (dict(end_section=-1, angle=0, offset=0.01), "end_section must be an integer >= 0"),
    (dict(end_section=0, angle=0, offset=0.01, start_section=1), "start_section must be <= end_section"),
    (dict(end_section=1, angle=[0, 1, 2], offset=0.01), r"angle must be one number or one per section the tendon passes \(2\)"),
    (dict(end_section=0, angle=0, offset=-0.01), "offset must be >= 0"),
    (dict(end_section=0, angle=np.inf, offset=0.01), "angle must be finite"),
    (dict(end_section=0, angle=0, offset=0.01, stiffness=-5), "stiffness must be a finite number > 0"),
])
def test_bad_tendons_are_rejected(kwargs, rule):
    with pytest.raises(ValueError, match=rule):
        Tendon(**kwargs)


def test_tendon_beyond_the_last_section_is_rejected():
    with pytest.raises(ValueError, match=r"tendons\[0\].end_section = 2 must be < the number of sections \(2\)"):
        Robot.paper(tendons=[Tendon(2, 0, 0.01)])
    with pytest.raises(TypeError, match=r"tendons\[0\] must be a Tendon"):
        Robot.paper(tendons=[(1, 0, 0.01)])


def test_a_tendon_robot_pickles_and_copies():
    robot = Robot.paper(coordinates="bending", backend="numpy", tendons=_tendons())
    again = pickle.loads(pickle.dumps(robot))
    assert again.tendons == robot.tendons and again.n_actuators == 5
    assert robot.with_options(damping_model="isotropic").tendons == robot.tendons
    assert "tendons=5" in repr(robot)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_simulate_with_tensions_matches_forward_dynamics():
    """The compiled loop (c) and solve_ivp (numpy) integrate -J_t^T T; a callable works too."""
    rng = np.random.default_rng(10)
    robot = _robot(rng, "bending", "c")
    u0 = robot.state_from_curvature(0.0, 0.0)
    T = np.array([5.0, 3, 8, 2, 1])
    t_eval = [0.0, 0.01]
    traj = robot.simulate(u0, np.zeros(6), 0.01, actuation=T, t_eval=t_eval, rtol=1e-10, atol=1e-12)
    from scipy.integrate import solve_ivp
    sol = solve_ivp(lambda t, y: np.concatenate([y[6:], robot.forward_dynamics(y[:6], y[6:], T)]),
                    (0, 0.01), np.concatenate([u0, np.zeros(6)]), method="LSODA", rtol=1e-11,
                    atol=1e-13)
    assert np.allclose(traj.q[-1], sol.y[:6, -1], rtol=1e-6, atol=1e-9)
    called = robot.simulate(u0, np.zeros(6), 0.01, actuation=lambda t, q, qd: T, t_eval=t_eval,
                            rtol=1e-10, atol=1e-12)
    assert np.allclose(called.q[-1], traj.q[-1], rtol=1e-6, atol=1e-9)
    slow = robot.with_options(backend="numpy").simulate(u0, np.zeros(6), 0.01, actuation=T,
                                                        t_eval=t_eval)
    assert np.allclose(slow.q[-1], traj.q[-1], rtol=1e-3, atol=1e-6)


ROBOT_FILE = """coordinates = "bending"
damping_model = "isotropic"
[[sections]]
radius = 0.0325
rest_length = 0.24
youngs_modulus = 15e6
bending_stiffness = 0.25
mass = 0.255
damping = 0.05
[[sections]]
radius = 0.0325
rest_length = 0.24
youngs_modulus = 15e6
bending_stiffness = 0.25
mass = 0.255
damping = 0.05
[[tendons]]
end_section = 1
angle = 1.5708
offset = 0.02
[[tendons]]
end_section = 1
start_section = 0
angle = [4.0, 4.5]
offset = [0.025, 0.02]
stiffness = 3000.0
"""


def test_robot_files_with_tendons(tmp_path):
    path = tmp_path / "tendons.toml"
    path.write_text(ROBOT_FILE)
    robot = Robot.from_file(path, backend="numpy")
    assert robot.tendons == (Tendon(1, 1.5708, 0.02), Tendon(1, [4.0, 4.5], [0.025, 0.02],
                                                             stiffness=3000.0))
    robot.to_file(tmp_path / "again.toml")
    assert Robot.from_file(tmp_path / "again.toml").tendons == robot.tendons
    for bad, rule in [("offset = 0.02", "tendons[0].offset: missing"),
                      ("offset = -0.02", "tendons[0].offset: must be >= 0"),
                      ("offset = 0.02\ncolour = 1", "tendons[0].colour: unknown key"),
                      ("end_section = 1", "end_section = 5")]:
        text = ROBOT_FILE.replace("offset = 0.02\n[[tendons]]", bad + "\n[[tendons]]", 1)
        if bad == "offset = 0.02":
            text = ROBOT_FILE.replace("angle = 1.5708\noffset = 0.02\n", "angle = 1.5708\n")
        if bad == "end_section = 1":
            text = ROBOT_FILE.replace("end_section = 1", "end_section = 5", 1)
            rule = "tendons: tendons[0].end_section = 5 must be < the number of sections"
        path.write_text(text)
        with pytest.raises(ValueError, match=re.escape(f"{path}: {rule}")):
            Robot.from_file(path)


def test_cli_simulate_with_tensions(tmp_path, capsys):
    import importlib
    cli_main = importlib.import_module("ccdyn_gen.cli.main")
    path = tmp_path / "tendons.toml"
    path.write_text(ROBOT_FILE)
    args = ["simulate", "straight-sag", "--robot", str(path), "--duration", "0.05",
            "--no-figures", "--no-progress", "--out", str(tmp_path)]
    assert cli_main.main(args + ["--tension", "20,5"]) == 0
    out = capsys.readouterr().out
    assert "tendons: tensions T = 20,5 N" in out
    traj = np.load(tmp_path / "straight-sag_tendons_tension20,5_0.05s" / "trajectory.npz")
    assert traj["q"].shape[-1] == 6
    assert cli_main.main(args + ["--tension", "20,-5"]) == 2
    assert "--tension: the tension of tendon 1 must be >= 0" in capsys.readouterr().err
    assert cli_main.main(args + ["--tension", "1,2,3"]) == 2
    assert "expected 2 tensions" in capsys.readouterr().err


def test_paper_chart_robot_simulates_and_batches_take_tensions():
    """A paper-chart tendon robot simulates (in the bending chart) to the bending robot's
    trajectory; batches of tensions (B, n_t) work in forward_dynamics and simulate."""
    rng = np.random.default_rng(11)
    secs = _sections(rng, 2)
    paper = Robot(secs, coordinates="paper", backend="c", tendons=_tendons())
    bending = paper.with_options(coordinates="bending")
    q0 = paper.state_from_curvature(0.5, 0.3)
    T = np.array([5.0, 3, 8, 2, 1])
    a = paper.simulate(q0, np.zeros(6), 0.05, actuation=T, t_eval=[0.0, 0.05], rtol=1e-10,
                       atol=1e-12)
    b = bending.simulate(to_bending(q0), np.zeros(6), 0.05, actuation=T, t_eval=[0.0, 0.05],
                         rtol=1e-10, atol=1e-12)
    assert np.allclose(to_bending(a.q[-1]), b.q[-1], rtol=1e-7, atol=1e-9)
    Ts = np.stack([T, 2 * T, np.zeros(5)])
    u = to_bending(q0)
    batch = bending.forward_dynamics(u, np.zeros(6), Ts)
    assert batch.shape == (3, 6)
    assert np.allclose(batch[1], bending.forward_dynamics(u, np.zeros(6), 2 * T))
    runs = bending.simulate(np.stack([u] * 3), None, 0.02, actuation=Ts, t_eval=[0.0, 0.02])
    single = bending.simulate(u, np.zeros(6), 0.02, actuation=2 * T, t_eval=[0.0, 0.02])
    assert np.array_equal(runs[1].q, single.q)
    with pytest.raises(ValueError, match=r"tendon 3 \(tendons\[3\]\) must be >= 0.*batch index \(3,\)"):
        bending.forward_dynamics(u, np.zeros(6), np.concatenate([Ts, [[0, 0, 0, -1.0, 0]]]))


def test_a_copy_at_another_base_pose_simulates_at_its_pose():
    """simulate keeps the chain of arcs of a tendon robot; a copy at another base pose
    (at_base_pose) must not reuse the original's."""
    robot = Robot.paper(coordinates="bending", backend="c", tendons=_tendons())
    u0 = robot.state_from_curvature(0.0, 0.0)
    T = np.array([5.0, 3, 8, 2, 1])
    robot.simulate(u0, None, 0.01, actuation=T, t_eval=[0.0, 0.01])
    down = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    moved = robot.at_base_pose(down, np.zeros(3)).simulate(u0, None, 0.01, actuation=T,
                                                           t_eval=[0.0, 0.01])
    fresh = robot.with_options(base_rotation=down).simulate(u0, None, 0.01, actuation=T,
                                                            t_eval=[0.0, 0.01])
    assert np.allclose(moved.q[-1], fresh.q[-1], rtol=1e-12, atol=1e-15)
