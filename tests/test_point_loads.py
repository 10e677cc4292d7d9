"""Loads anywhere along the backbone (ccdyn_gen/model/point_loads.py): PointLoad and LineLoad
through the dynamics, the derivatives, statics, simulate, robot files and the CLI, checked
against the tip wrench, positions only (robot.pose), gravity, the beam formula and central
differences."""
import sys

import numpy as np
import pytest

from ccdyn_gen import LineLoad, PointLoad, Robot, Segment, simulate
from ccdyn_gen.model import point_loads

BACKENDS = ("c", "numpy")
CHARTS = ("paper", "bending")


def _robot(backend="numpy", coordinates="bending", **options):
    return Robot.paper(backend=backend, coordinates=coordinates, **options)


def _state(robot, seed=0):
    rng = np.random.default_rng(seed)
    q = robot.state_from_curvature(rng.uniform(1.0, 4.0, robot.n_segments),
                                   rng.uniform(-3, 3, robot.n_segments))
    q[2::3] *= rng.uniform(0.97, 1.03, robot.n_segments) if robot.coordinates == "bending" \
        else 1.0
    return q, 0.5 * rng.normal(size=q.size), 0.5 * rng.normal(size=q.size)


def _close(a, b, rtol):
    scale = max(np.max(np.abs(a)), np.max(np.abs(b)), 1e-300)
    assert np.max(np.abs(a - b)) <= rtol * scale, (np.max(np.abs(a - b)) / scale, a, b)


def _tip(robot):
    return float(robot.rest_lengths().sum())


# ---- the tip wrench is the special case s = tip -----------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("coordinates", CHARTS)
def test_a_point_load_at_the_tip_is_the_tip_wrench(backend, coordinates):
    robot = _robot(backend, coordinates)
    q, qd, qdd = _state(robot, 1)
    w = np.array([0.7, -0.4, 1.1, 0.05, -0.02, 0.03])
    loads = [PointLoad(_tip(robot), w[:3], w[3:])]
    tau = np.array([1.0, -2.0, 0.5, 0.3, 0.2, -0.1])
    _close(robot.generalized_forces(q, qd, qdd, loads=loads),
           robot.generalized_forces(q, qd, qdd, tip_wrench=w), 1e-13)
    _close(robot.load_terms(q, qd, qdd, loads=loads)["external"],
           robot.load_terms(q, qd, qdd, tip_wrench=w)["external"], 1e-13)
    _close(robot.forward_dynamics(q, qd, tau, loads=loads),
           robot.forward_dynamics(q, qd, tau, tip_wrench=w), 1e-13)
    _close(robot.inverse_dynamics(q, qd, qdd, loads=loads),
           robot.inverse_dynamics(q, qd, qdd, tip_wrench=w), 1e-13)
    # without loads nothing changes: the loads' sum is then exactly absent
    assert np.array_equal(robot.generalized_forces(q, qd, qdd, loads=[]),
                          robot.generalized_forces(q, qd, qdd))


def test_a_point_load_at_the_tip_is_the_tip_wrench_with_several_arcs_batched():
    robot = Robot.paper(backend="numpy", coordinates="bending", arcs=2)
    rng = np.random.default_rng(4)
    q = np.stack([robot.state_from_curvature(rng.uniform(1, 4, 2), rng.uniform(-3, 3, 2))
                  for _ in range(3)])
    qd, qdd = rng.normal(size=q.shape), rng.normal(size=q.shape)
    w = np.array([0.2, 0.1, -0.5, 0.0, 0.01, 0.0])
    loads = [PointLoad(_tip(robot), w[:3], w[3:])]
    _close(robot.inverse_dynamics(q, qd, qdd, loads=loads),
           robot.inverse_dynamics(q, qd, qdd, tip_wrench=w), 1e-12)
    _close(robot.forward_dynamics(q, qd, np.ones(6), loads=loads),
           robot.forward_dynamics(q, qd, np.ones(6), tip_wrench=w), 1e-12)


# ---- against positions only ---------------------------------------------------------------------
@pytest.mark.parametrize("coordinates", CHARTS)
def test_a_mid_length_load_is_the_derivative_of_its_work(coordinates):
    """tau_ext,a = F . dp(s)/dq_a + M . w_a, w_a = vee(dR/dq_a R^T): central differences of
    robot.pose, no Jacobian."""
    robot = _robot("numpy", coordinates)
    q, qd, _ = _state(robot, 2)
    s = 0.37 * _tip(robot)
    F, M = np.array([0.3, -1.2, 0.8]), np.array([0.02, 0.05, -0.04])
    tau = point_loads.prepare(robot, [PointLoad(s, F, M)]).generalized_force(robot, 0.0, q)
    h = 1e-6
    expected = np.empty(q.size)
    R0 = robot.pose(q, s)[1]
    for a in range(q.size):
        e = np.zeros(q.size)
        e[a] = h
        (pp, Rp), (pm, Rm) = robot.pose(q + e, s), robot.pose(q - e, s)
        W = (Rp - Rm) / (2 * h) @ R0.T
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        expected[a] = F @ (pp - pm) / (2 * h) + M @ w
    _close(tau, expected, 1e-8)
    # and it enters the load side with the minus sign of a load acting on the robot
    qdd = np.zeros(q.size)
    _close(robot.generalized_forces(q, qd, qdd) - robot.generalized_forces(
        q, qd, qdd, loads=[PointLoad(s, F, M)]), tau, 1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("coordinates", CHARTS)
def test_a_body_frame_load_is_the_world_load_rotated(backend, coordinates):
    robot = _robot(backend, coordinates)
    q, qd, qdd = _state(robot, 3)
    s = 0.61 * _tip(robot)
    Fb, Mb = np.array([0.1, 0.4, -0.9]), np.array([0.03, -0.01, 0.02])
    R = robot.pose(q, s)[1]
    _close(robot.generalized_forces(q, qd, qdd, loads=[PointLoad(s, Fb, Mb, frame="body")]),
           robot.generalized_forces(q, qd, qdd, loads=[PointLoad(s, R @ Fb, R @ Mb)]), 1e-13)


def test_a_uniform_line_load_is_the_limit_of_point_loads():
    robot = _robot("numpy", "bending")
    q, _, _ = _state(robot, 5)
    s0, s1, f = 0.05, 0.41, np.array([0.4, -0.3, 0.9])   # across the joint at 0.24
    line = point_loads.prepare(robot, [LineLoad(s0, s1, f, (0.01, 0.0, -0.02))])
    K = 4000
    edges = np.linspace(s0, s1, K + 1)
    mid, ds = 0.5 * (edges[1:] + edges[:-1]), (s1 - s0) / K
    J = robot.jacobian(q, mid)
    many = np.einsum("kin,i->n", J, np.r_[f, 0.01, 0.0, -0.02]) * ds
    _close(line.generalized_force(robot, 0.0, q), many, 1e-7)


def test_a_line_load_on_the_whole_backbone_is_gravity_on_its_mass():
    """A constant world force per metre f on [0, L] is the gravity load of a robot whose
    mass per rest metre M/L0 sees the gravity g = f L0 / M (the closed-form integrals)."""
    robot = _robot("numpy", "bending", gravity=(0.0, 0.0, 0.0))
    q, qd, qdd = _state(robot, 6)
    seg = robot.segments[0]
    f = np.array([0.8, -2.0, 1.5])
    line = point_loads.prepare(robot, [LineLoad(0.0, _tip(robot), f, points_per_arc=8)])
    heavy = robot.with_options(gravity=f * seg.rest_length / seg.mass)
    _close(line.generalized_force(robot, 0.0, q),
           -heavy.load_terms(q, qd, qdd)["gravity"], 1e-10)


# ---- statics: the cantilever ------------------------------------------------------------------
@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_static_equilibrium_under_a_mid_length_force_is_the_cantilever_formula():
    """A straight cantilever of 8 arcs (flexural rigidity EI, length L, gravity off) under a
    small force F across it at a = L/2: the tip deflects F a^2 (3 L - a) / (6 EI). The arcs'
    piecewise-constant curvature is the L2 projection of the beam's linear one, whose tip
    deflection is lower by exactly h^2 / (2 a (3 L - a)) relative (h the arc length; 0.6 %
    here; the model's error): checked to 1e-4 of that, and the formula itself to 1 %."""
    L, EI, k = 0.48, 0.5, 8
    seg = Segment(radius=0.0325, rest_length=L, youngs_modulus=15e6, bending_stiffness=EI * L,
                  mass=0.1)
    robot = Robot([seg], arcs=k, coordinates="bending", damping_model="isotropic",
                  gravity=(0.0, 0.0, 0.0), backend="numpy")
    a, F = L / 2, 1e-3
    q = robot.static_equilibrium(loads=[PointLoad(a, (F, 0.0, 0.0))])
    deflection = robot.tip_position(q)[0]
    beam = F * a ** 2 * (3 * L - a) / (6 * EI)
    h = L / k
    assert abs(deflection / (beam * (1 - h ** 2 / (2 * a * (3 * L - a)))) - 1) < 1e-4
    assert abs(deflection / beam - 1) < 1e-2
    # the same force at the tip is the tip wrench's equilibrium
    tip = robot.static_equilibrium(loads=[PointLoad(L, (F, 0.0, 0.0))])
    assert np.allclose(tip, robot.static_equilibrium(tip_wrench=[F, 0, 0, 0, 0, 0]),
                       rtol=0, atol=1e-12)


# ---- derivatives ---------------------------------------------------------------------------------
def _drag(t, position, velocity):
    return -0.4 * velocity + 0.1 * np.sin(3 * t) * position


def _derivative_loads(robot):
    L = _tip(robot)
    return [PointLoad(0.3 * L, (0.5, -0.2, 0.7), (0.01, 0.02, 0.0)),
            PointLoad(0.8 * L, (0.1, 0.3, -0.4), (0.0, -0.01, 0.03), frame="body"),
            LineLoad(0.1 * L, 0.9 * L, _drag, lambda t: (0.0, 0.01 * t, 0.0))]


def _diff(f, x, h=1e-6):
    return np.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)], axis=-1)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("coordinates", CHARTS)
def test_the_derivatives_with_loads_are_the_differences(coordinates):
    robot = _robot("numpy", coordinates)
    q, qd, qdd = _state(robot, 7)
    tau, t = np.array([0.5, -1.0, 2.0, 0.1, 0.3, -0.2]), 0.7
    loads = _derivative_loads(robot)
    dq, dqd, dqdd = robot.inverse_dynamics_derivatives(q, qd, qdd, loads=loads, t=t)
    _close(dq, _diff(lambda x: robot.generalized_forces(x, qd, qdd, loads=loads, t=t), q), 1e-6)
    _close(dqd, _diff(lambda x: robot.generalized_forces(q, x, qdd, loads=loads, t=t), qd),
           1e-6)
    assert np.array_equal(dqdd, robot.mass_matrix(q))
    fq, fqd, ftau = robot.forward_dynamics_derivatives(q, qd, tau, loads=loads, t=t)
    _close(fq, _diff(lambda x: robot.forward_dynamics(x, qd, tau, loads=loads, t=t), q), 1e-6)
    _close(fqd, _diff(lambda x: robot.forward_dynamics(q, x, tau, loads=loads, t=t), qd), 1e-6)
    _close(ftau, _diff(lambda x: robot.forward_dynamics(q, qd, x, loads=loads, t=t), tau, 1.0),
           1e-9)   # linear in tau: a large step, no rounding
    A, B = robot.linearize(q, qd, tau, loads=loads, t=t)
    assert np.array_equal(A[6:, :6], fq) and np.array_equal(A[6:, 6:], fqd)


# ---- simulate ---------------------------------------------------------------------------------
def test_simulate_with_a_mid_length_load_follows_an_independent_right_hand_side():
    from scipy.integrate import solve_ivp
    robot = _robot("c", "bending")
    q0 = robot.state_from_curvature([2.0, 3.0], [0.3, 1.2])
    s, F = 0.3, np.array([0.5, 0.0, 0.2])
    loads = [PointLoad(s, F), PointLoad(0.1, lambda t: (0.0, 2.0 * t, 0.0))]
    duration = 0.004
    options = dict(method="LSODA", rtol=1e-9, atol=1e-11)
    traj = simulate(robot, q0, None, duration, loads=loads, t_eval=[duration],
                    integrator="solve_ivp", **options)

    def rhs(t, y):   # the unloaded dynamics plus H^-1 J^T F, from robot.jacobian
        q, qd = y[:6], y[6:]
        ext = robot.jacobian(q, s)[:3].T @ F + robot.jacobian(q, 0.1)[:3].T @ [0, 2 * t, 0]
        return np.r_[qd, robot.forward_dynamics(q, qd, np.zeros(6)) +
                     np.linalg.solve(robot.mass_matrix(q), ext)]
    ref = solve_ivp(rhs, (0, duration), np.r_[q0, np.zeros(6)], t_eval=[duration], **options)
    unloaded = simulate(robot, q0, None, duration, t_eval=[duration], integrator="solve_ivp",
                        **options)
    moved = np.max(np.abs(traj.q[-1] - unloaded.q[-1]))
    assert moved > 1e-6   # the loads do move it
    assert np.max(np.abs(traj.q[-1] - ref.y[:6, -1])) < 1e-4 * moved


@pytest.mark.parametrize("varying", [False, True], ids=["constant", "functions"])
def test_the_compiled_loop_with_loads_equals_solve_ivp(varying):
    """Constant loads (world and body frame) reach the loop as its station loads, functions
    of t or of (t, position, velocity) as its generalized_force callback."""
    robot = _robot("c", "bending")
    q0 = robot.state_from_curvature([2.0, 3.0], [0.3, 1.2])
    loads = [PointLoad(0.3, (0.5, 0.0, 0.2)),
             PointLoad(0.4, (0.0, 0.3, 0.1), (0.0, 0.0, 0.01), frame="body")]
    if varying:
        loads.append(LineLoad(0.1, 0.4, lambda t, p, v: -0.3 * v + np.array([0.0, t, 0.0])))
    options = dict(t_eval=[0.002, 0.004], rtol=1e-9, atol=1e-11)
    compiled = simulate(robot, q0, None, 0.004, loads=loads, **options)
    assert compiled.solver["integrator"] == "compiled"
    assert compiled.solver["jacobian"] == ("difference" if varying else "analytic")
    ivp = simulate(robot, q0, None, 0.004, loads=loads, integrator="solve_ivp", **options)
    unloaded = simulate(robot, q0, None, 0.004, **options)
    moved = np.max(np.abs(compiled.q - unloaded.q))
    assert moved > 1e-5
    assert np.max(np.abs(compiled.q - ivp.q)) < 1e-6 * moved


@pytest.mark.parametrize("integrator", ["compiled", "solve_ivp"])
def test_simulate_with_loads_reports_a_raising_load_and_refuses_a_bad_value(integrator):
    robot = _robot("c", "bending")
    q0 = robot.state_from_curvature([2.0, 3.0], [0.3, 1.2])

    def breaks(t):
        if t > 2e-4:
            raise RuntimeError("sensor lost")
        return (0.0, 0.0, 1.0)
    with pytest.warns(Warning, match="sensor lost"):
        traj = simulate(robot, q0, None, 1e-3, loads=[PointLoad(0.2, breaks)],
                        integrator=integrator)
    name = "generalized_force" if integrator == "compiled" else "loads"
    assert traj.status == -1 and f"the {name} callable raised RuntimeError" in traj.message
    assert 0 < traj.t[-1] <= 2e-4 + 1e-12
    with pytest.raises(ValueError, match=r"PointLoad\.force\(t\) at t = .* must return a finite "
                                         r"3-vector, got shape \(2,\)"):
        simulate(robot, q0, None, 1e-3, loads=[PointLoad(0.2, lambda t: (0.0, 1.0))],
                 integrator=integrator)


def test_a_batch_shares_its_loads():
    robot = _robot("c", "bending")
    q0 = np.stack([robot.state_from_curvature([2.0, 3.0], [0.3, 1.2]),
                   robot.state_from_curvature([1.0, 2.0], [0.0, 0.5])])
    loads = [PointLoad(0.3, (0.5, 0.0, 0.2))]
    batch = simulate(robot, q0, None, 1e-3, loads=loads, t_eval=[1e-3])
    for q, traj in zip(q0, batch):
        assert np.array_equal(traj.q, simulate(robot, q, None, 1e-3, loads=loads,
                                               t_eval=[1e-3]).q)


# ---- robot files and the CLI --------------------------------------------------------------------
def test_robot_file_loads_round_trip(tmp_path):
    robot = Robot.paper(coordinates="bending", backend="numpy",
                        loads=[PointLoad(0.2, (0, 0, -1.0), (0.0, 0.01, 0.0), frame="body"),
                               LineLoad(0.0, 0.48, (0.1, 0.0, 0.0), points_per_arc=3)])
    back = Robot.from_file(robot.to_file(tmp_path / "r.toml"), backend="numpy")
    assert [load.describe() for load in back.loads] == [load.describe() for load in robot.loads]
    q, qd, qdd = _state(robot, 8)
    # the robot's own loads are every method's loads=None
    assert np.array_equal(back.generalized_forces(q, qd, qdd),
                          robot.generalized_forces(q, qd, qdd, loads=robot.loads))
    assert not np.allclose(robot.generalized_forces(q, qd, qdd),
                           robot.generalized_forces(q, qd, qdd, loads=[]))
    with pytest.raises(ValueError, match=r"loads\[0\].*function"):
        Robot.paper(loads=[PointLoad(0.1, lambda t: (0, 0, t))]).to_file(tmp_path / "f.toml")


@pytest.mark.parametrize("table, message", [
    ('type = "blob"\ns = 0.1', r"loads\[0\]\.type: must be one of 'point', 'line'"),
    ('type = "point"\ns = 0.1\nforce = [1, 2]', r"loads\[0\]\.force: .*3-vector"),
    ('type = "point"\nforce = [1, 2, 3]', r"loads\[0\]\.s: missing"),
    ('type = "line"\ns0 = 0.3\ns1 = 0.1', r"loads\[0\]\.: .*s0 must be < s1"),
    ('type = "point"\ns = 2.0', r"bad.toml: loads: loads\[0\]: PointLoad.s must lie in "
                               r"\[0, 0.48\]"),
    ('type = "point"\ns = 0.1\nspeed = 3', r"loads\[0\]\.speed: unknown key"),
])
def test_bad_robot_file_loads_name_the_key(tmp_path, table, message):
    from ccdyn_gen.files.robotfile import PAPER_FILE
    path = tmp_path / "bad.toml"
    path.write_text(PAPER_FILE.read_text() + "\n[[loads]]\n" + table + "\n")
    with pytest.raises(ValueError, match=message):
        Robot.from_file(path, backend="numpy")


def test_the_point_load_flag(tmp_path):
    import importlib
    cli_main = importlib.import_module("ccdyn_gen.cli.main")
    out = tmp_path / "out"
    assert cli_main.main(["simulate", "free-fall", "--duration", "0.002", "--no-figures",
                          "--no-progress", "--point-load", "0.3,0,0,-1",
                          "--point-load", "0.48,1,0,0,0,0,0.01", "--out", str(out)]) == 0
    (run,) = out.iterdir()
    assert run.name == "free-fall_load0.3,0,0,-1_0.48,1,0,0,0,0,0.01_0.002s"
    from ccdyn_gen import Trajectory
    traj = Trajectory.load(run / "trajectory.npz")
    assert [d["s"] for d in traj.solver["loads"]["along_backbone"]] == [0.3, 0.48]


def test_a_bad_point_load_flag_is_one_line():
    import subprocess
    out = subprocess.run([sys.executable, "-m", "ccdyn_gen", "simulate", "--point-load",
                          "0.3,1,2"], capture_output=True, text=True)
    assert out.returncode == 2
    assert "--point-load: expected S,FX,FY,FZ" in out.stderr


# ---- bad input by name ------------------------------------------------------------------------
@pytest.mark.parametrize("make, error, message", [
    (lambda: PointLoad(-0.1), ValueError, r"PointLoad\.s must be a finite rest arc length"),
    (lambda: PointLoad("0.1"), TypeError, r"PointLoad\.s must be a number"),
    (lambda: PointLoad(0.1, (1, 2)), ValueError, r"PointLoad\.force must be a 3-vector"),
    (lambda: PointLoad(0.1, (1, 2, np.nan)), ValueError, r"PointLoad\.force"),
    (lambda: PointLoad(0.1, moment=lambda a, b: a), TypeError, r"PointLoad\.moment must be"),
    (lambda: PointLoad(0.1, frame="local"), ValueError, r"PointLoad\.frame must be 'world'"),
    (lambda: LineLoad(0.2, 0.2), ValueError, r"s0 must be < s1"),
    (lambda: LineLoad(0.0, 0.2, points_per_arc=0), ValueError, r"points_per_arc must be"),
])
def test_bad_loads_name_the_argument(make, error, message):
    with pytest.raises(error, match=message):
        make()


def test_bad_loads_on_a_robot_name_the_argument():
    robot = _robot("numpy", "bending")
    q, qd, qdd = _state(robot, 9)
    with pytest.raises(ValueError, match=r"loads\[1\]: PointLoad\.s must lie in \[0, 0.48\]"):
        robot.generalized_forces(q, qd, qdd, loads=[PointLoad(0.1), PointLoad(0.5)])
    with pytest.raises(TypeError, match=r"loads\[0\] must be a PointLoad or a LineLoad"):
        robot.generalized_forces(q, qd, qdd, loads=[(0.1, 1, 2, 3)])
    with pytest.raises(TypeError, match="wrap it in a list"):
        robot.forward_dynamics(q, qd, np.zeros(6), loads=PointLoad(0.1))
    with pytest.raises(ValueError, match=r"PointLoad\.force\(t\) at t = 0\.0 must return a "
                                         r"finite 3-vector, got shape \(2,\)"):
        robot.generalized_forces(q, qd, qdd, loads=[PointLoad(0.1, lambda t: (1, 2))])
    with pytest.raises(ValueError, match=r"LineLoad\.force_per_length\(t, position, velocity\) "
                                         r"at t = 0\.0 must return a finite 3-vector"):
        robot.generalized_forces(q, qd, qdd, loads=[
            LineLoad(0.0, 0.1, lambda t, p, v: (np.nan, 0, 0))])
    with pytest.raises(ValueError, match="t must be a finite number"):
        robot.generalized_forces(q, qd, qdd, loads=[PointLoad(0.1)], t=np.inf)
