"""Poses and geometric Jacobians of stations along the backbone (docs/kinematics.md).

Positions and rotations are checked against the slow reference built only from slice
positions and the slices' rotations (tests/reference.py, mpmath, docs/model.md literally),
at random states of both charts and at straight in the bending chart; the Jacobian against
central differences of the pose and against the time derivative along a simulated
trajectory; its analytic derivative against differences of the Jacobian.
"""
import numpy as np
import pytest
from mpmath import mp, mpf

from ccdyn_gen import Robot, to_bending
from ccdyn_gen.backends.numpy import kinematics
from ccdyn_gen.core.stations import locate

from . import reference as ref

BACKENDS = ("c", "numpy")
BASE_ROTATION = np.array([[0.0, -1.0, 0.0], [0.6, 0.0, 0.8], [-0.8, 0.0, 0.6]])
BASE_POSITION = np.array([0.1, -0.2, 0.3])


def _random_q(rng, N, chart, straight=False):
    q = np.concatenate([[rng.uniform(0.2, 2.5), rng.uniform(0.1, 0.6), rng.uniform(-3, 3)]
                        for _ in range(N)])
    u = to_bending(q)
    if straight:
        u[0::3] = u[1::3] = 0.0
    return u if chart == "bending" else q


def _robot(N, chart, backend="numpy"):
    return Robot.paper(N, coordinates=chart, backend=backend, base_rotation=BASE_ROTATION,
                       base_position=BASE_POSITION)


def _reference_pose(robot, q, s):
    """Positions and rotations from the reference's slice positions and slice frames."""
    model = ref.paper_model(robot.n_segments, coordinates=robot.coordinates,
                            base_rotation=BASE_ROTATION, base_position=BASE_POSITION)
    index, x, _ = locate(s, robot.rest_lengths())
    positions, rotations = [], []
    with mp.workdps(40):
        qm = [mpf(float(c)) for c in q]
        for i, xi in zip(index, x):
            positions.append(ref.slice_position(q, int(i), float(xi), model))
            (cols,) = ref._slice_frames(model, qm, [mpf(float(xi))])[int(i)]
            rotations.append(np.array([[float(c) for c in col] for col in cols]).T)
    return np.array(positions), np.array(rotations)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("chart,straight", [("paper", False), ("bending", False),
                                            ("bending", True)])
@pytest.mark.parametrize("N", [1, 3])
def test_pose_matches_the_reference(backend, chart, straight, N):
    rng = np.random.default_rng(7 + N)
    robot = _robot(N, chart, backend)
    total = robot.rest_lengths().sum()
    s = np.concatenate([[0.0, total], rng.uniform(0, total, 6), robot.rest_lengths().cumsum()])
    for _ in range(2):
        q = _random_q(rng, N, chart, straight)
        position, rotation = robot.pose(q, s)
        expected_p, expected_R = _reference_pose(robot, q, s)
        np.testing.assert_allclose(position, expected_p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rotation, expected_R, rtol=0, atol=1e-12)


def _vee(A):
    return np.stack([A[..., 2, 1], A[..., 0, 2], A[..., 1, 0]], axis=-1)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("chart,straight", [("paper", False), ("bending", False),
                                            ("bending", True)])
def test_jacobian_matches_differences_of_the_pose(backend, chart, straight):
    rng = np.random.default_rng(3)
    robot = _robot(3, chart, backend)
    total = robot.rest_lengths().sum()
    s = np.array([0.0, 0.05, 0.24, 0.3, 0.5, total])
    q = _random_q(rng, 3, chart, straight)
    J = robot.jacobian(q, s)
    h = 1e-6
    numeric = np.zeros_like(J)
    _, R = robot.pose(q, s)
    for a in range(q.size):
        e = np.zeros(q.size)
        e[a] = h
        (pp, Rp), (pm, Rm) = robot.pose(q + e, s), robot.pose(q - e, s)
        numeric[..., :3, a] = (pp - pm) / (2 * h)
        numeric[..., 3:, a] = _vee((Rp - Rm) / (2 * h) @ np.swapaxes(R, -1, -2))
    np.testing.assert_allclose(J, numeric, rtol=0, atol=1e-7)
    # stations beyond a segment do not move with the segments after them
    assert np.all(J[0] == 0.0)


def test_velocity_from_the_jacobian_along_a_simulated_motion():
    """[v; w] = J qd equals the time derivative of the pose along a trajectory."""
    robot = Robot.paper(2, coordinates="bending", base_rotation=BASE_ROTATION)
    t = np.linspace(0.0, 0.01, 2001)   # fine: the extension oscillates at several hundred Hz
    traj = robot.simulate(np.array([0.3, -0.2, 0.24, 0.1, 0.4, 0.25]), np.zeros(6), 0.01,
                          actuation=np.array([2.0, -1.0, 0.5, 1.0, 0.0, -2.0]), t_eval=t,
                          rtol=1e-10)
    s = np.array([0.1, 0.3, robot.rest_lengths().sum()])
    p, R = robot.pose(traj.q, s)
    dt = t[1] - t[0]
    v_numeric = (p[2:] - p[:-2]) / (2 * dt)
    w_numeric = _vee((R[2:] - R[:-2]) / (2 * dt) @ np.swapaxes(R[1:-1], -1, -2))
    twist = np.einsum("kmab,kb->kma", robot.jacobian(traj.q[1:-1], s), traj.qd[1:-1])
    scale = np.abs(twist).max()
    np.testing.assert_allclose(twist[..., :3], v_numeric, rtol=0, atol=2e-4 * scale)
    np.testing.assert_allclose(twist[..., 3:], w_numeric, rtol=0, atol=2e-4 * scale)


@pytest.mark.parametrize("chart,straight", [("paper", False), ("bending", False),
                                            ("bending", True)])
def test_jacobian_derivative_matches_differences(chart, straight):
    rng = np.random.default_rng(11)
    robot = _robot(3, chart)
    q = _random_q(rng, 3, chart, straight)
    s = np.array([0.0, 0.1, 0.24, 0.4, 0.72])
    index, x, _ = locate(s, robot.rest_lengths())
    dJ = kinematics.jacobian_derivative(q, robot.params, index, x)
    h = 1e-6
    for a in range(q.size):
        e = np.zeros(q.size)
        e[a] = h
        diff = (robot.jacobian(q + e, s) - robot.jacobian(q - e, s)) / (2 * h)
        np.testing.assert_allclose(dJ[..., a], diff, rtol=0, atol=1e-7)


@pytest.mark.parametrize("backend", BACKENDS)
def test_batches_backbone_and_tip(backend):
    rng = np.random.default_rng(5)
    robot = _robot(2, "paper", backend)
    q = np.stack([_random_q(rng, 2, "paper") for _ in range(4)]).reshape(2, 2, 6)
    s = np.array([0.1, 0.3])
    p, R = robot.pose(q, s)
    J = robot.jacobian(q, s)
    assert p.shape == (2, 2, 2, 3) and R.shape == (2, 2, 2, 3, 3) and J.shape == (2, 2, 2, 6, 6)
    for k in np.ndindex(2, 2):
        np.testing.assert_array_equal(robot.pose(q[k], s)[0], p[k])
        np.testing.assert_array_equal(robot.jacobian(q[k], s), J[k])
    p_tip, R_tip = robot.pose(q, robot.rest_lengths().sum())
    assert p_tip.shape == (2, 2, 3) and R_tip.shape == (2, 2, 3, 3)
    np.testing.assert_array_equal(robot.tip_position(q), p_tip)
    bb = robot.backbone(q, 5)
    np.testing.assert_allclose(bb[..., -1, -1, :], p_tip, rtol=0, atol=1e-15)
    np.testing.assert_allclose(bb[..., 0, 2, :], robot.pose(q, 0.12)[0], rtol=0, atol=1e-15)


def test_moving_base_pose():
    robot = Robot.paper(2)
    q = np.array([0.5, 0.4, 0.1, 0.7, 0.3, -1.0])
    moved = robot.at_base_pose(BASE_ROTATION, BASE_POSITION)
    p, R = robot.pose(q, [0.1, 0.48])
    pm, Rm = moved.pose(q, [0.1, 0.48])
    np.testing.assert_allclose(pm, p @ BASE_ROTATION.T + BASE_POSITION, atol=1e-15)
    np.testing.assert_allclose(Rm, BASE_ROTATION @ R, atol=1e-15)


@pytest.mark.parametrize("s,message", [
    (-0.01, "s must lie in"), (0.49, "s must lie in"), ([[0.1]], "1-D array"),
    (float("nan"), "finite"), ([], "at least one station"), ("tip", "array of real numbers")])
def test_bad_stations_are_refused_by_name(s, message):
    robot = Robot.paper(2)
    with pytest.raises((ValueError, TypeError), match=message):
        robot.pose(np.array([0.5, 0.4, 0.1, 0.7, 0.3, -1.0]), s)


def test_backbone_refuses_bad_n_points():
    robot = Robot.paper(1)
    with pytest.raises(ValueError, match="n_points must be >= 2"):
        robot.backbone([0.5, 0.4, 0.1], 1)
    with pytest.raises(TypeError, match="n_points must be an integer"):
        robot.backbone([0.5, 0.4, 0.1], 2.5)
