"""Inverse kinematics (ccdyn_gen/model/inverse_kinematics.py): random reachable targets reached,
positions and orientations, the bounds, unreachable targets, bad input, tendon lengths."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ccdyn_gen import Robot, Segment, Tendon
from ccdyn_gen.model.inverse_kinematics import (UnreachableTargetError,
                                                _inverse_right_jacobian)

CHARTS = ("paper", "bending")
TOTAL = 0.48   # the paper's robot: two segments of 0.24 m


def random_states(robot, n, seed, length_range=(0.6, 1.4), max_theta=2.5):
    """n valid states of the robot's chart: every arc bent by 0.05..max_theta rad in a random
    plane, at 0.6..1.4 times its rest length."""
    rng = np.random.default_rng(seed)
    N = robot.n_segments
    theta = rng.uniform(0.05, max_theta, (n, N))
    phi = rng.uniform(-np.pi, np.pi, (n, N))
    L = rng.uniform(*length_range, (n, N)) * robot.rest_lengths()
    q = np.empty((n, 3 * N))
    if robot.coordinates == "paper":
        q[:, 0::3], q[:, 1::3], q[:, 2::3] = theta, L / theta, phi
    else:
        q[:, 0::3], q[:, 1::3], q[:, 2::3] = theta * np.cos(phi), theta * np.sin(phi), L
    return q


def arc_lengths(robot, q):
    return q[..., 2::3] if robot.coordinates == "bending" else q[..., 0::3] * q[..., 1::3]


@pytest.mark.parametrize("chart", CHARTS)
def test_hundred_random_reachable_tip_targets(chart):
    robot = Robot.paper(backend="numpy", coordinates=chart)
    targets = robot.pose(random_states(robot, 100, seed=1), TOTAL)[0]
    result = robot.inverse_kinematics(targets)
    assert result.q.shape == (100, 6) and result.success.all()
    reached = robot.pose(result.q, TOTAL)[0]   # the answer put back through the robot
    assert np.linalg.norm(reached - targets, axis=-1).max() <= 1e-9
    assert result.position_error.max() <= 1e-9 and result.orientation_error is None
    L = arc_lengths(robot, result.q) / robot.rest_lengths()
    assert L.min() >= 0.5 - 1e-12 and L.max() <= 1.5 + 1e-12


@pytest.mark.parametrize("chart", CHARTS)
def test_position_and_orientation_targets(chart):
    robot = Robot.paper(backend="numpy", coordinates=chart)
    position, rotation = robot.pose(random_states(robot, 12, seed=2), TOTAL)
    result = robot.inverse_kinematics(position, rotation)
    assert result.success.all()
    p, R = robot.pose(result.q, TOTAL)
    assert np.linalg.norm(p - position, axis=-1).max() <= 1e-9
    angle = np.linalg.norm(Rotation.from_matrix(rotation @ np.swapaxes(R, -1, -2)).as_rotvec(),
                           axis=-1)
    assert angle.max() <= 1e-9 and result.orientation_error.max() <= 1e-9


def test_single_target_at_a_mid_length_station_from_q0():
    robot = Robot.paper(backend="numpy", coordinates="bending")
    q = random_states(robot, 1, seed=3)[0]
    for s in (0.1, 0.3):   # in the first segment (the second's coordinates are free), the second
        target = robot.pose(q, s)[0]
        result = robot.inverse_kinematics(target, s=s, q0=q + 0.05)
        assert result.q.shape == (6,) and result.position_error.shape == ()
        assert bool(result.success) and result.s == s
        assert np.linalg.norm(robot.pose(result.q, s)[0] - target) <= 1e-9


def test_unreachable_target_raises_with_the_closest_distance():
    robot = Robot.paper(backend="numpy", coordinates="bending")
    far = [0.0, 0.0, 1.0]   # straight up along the base axis, at most 1.5 * 0.48 = 0.72 m away
    with pytest.raises(UnreachableTargetError) as info:
        robot.inverse_kinematics(far, starts=2)
    exc = info.value
    assert isinstance(exc, ValueError)
    assert "[0.0, 0.0, 1.0]" in str(exc) and "out of reach" in str(exc)
    assert exc.distance == pytest.approx(1.0 - 0.72, abs=1e-3)
    assert f"{exc.distance:.6g}" in str(exc)
    result = robot.inverse_kinematics(far, starts=2, raise_unreachable=False)
    assert not result.success and result.starts == 2


def test_extension_limits_are_enforced_and_settable():
    robot = Robot.paper(backend="numpy", coordinates="bending")
    target = [0.0, 0.0, 0.6]   # needs the backbone stretched to 1.25 L0
    result = robot.inverse_kinematics(target)
    assert result.success and arc_lengths(robot, result.q).max() <= 1.5 * 0.24 * (1 + 1e-12)
    with pytest.raises(UnreachableTargetError):
        robot.inverse_kinematics(target, length_range=(0.5, 1.2), starts=2)
    # inextensible: the lengths held at the rest length
    q = random_states(robot, 5, seed=4, length_range=(1.0, 1.0))
    result = robot.inverse_kinematics(robot.pose(q, TOTAL)[0], length_range=(1.0, 1.0))
    assert result.success.all()
    assert np.allclose(arc_lengths(robot, result.q), 0.24, rtol=0, atol=1e-15)


def test_bending_bound_and_the_paper_chart_minimum():
    robot = Robot.paper(backend="numpy", coordinates="paper")
    q = random_states(robot, 20, seed=5, max_theta=1.0)
    result = robot.inverse_kinematics(robot.pose(q, TOTAL)[0], max_bending=1.2)
    assert result.success.all() and result.q[:, 0::3].max() <= 1.2 * (1 + 1e-12)
    assert result.q[:, 0::3].min() > 0
    straight_up = robot.inverse_kinematics([0.0, 0.0, TOTAL])   # straight: a paper-chart theta > 0
    assert straight_up.success and straight_up.q[0::3].min() > 0


def test_equal_arcs_keeps_one_curvature_per_section():
    robot = Robot.paper(backend="numpy", coordinates="bending", arcs=2)
    q = robot.state_from_curvature([3.0, 5.0], [0.4, -1.9], length=[0.27, 0.22])
    target = robot.pose(q, TOTAL)
    result = robot.inverse_kinematics(*target, equal_arcs=True)
    assert result.success
    arcs = result.q.reshape(2, 2, 3)   # (section, arc, coordinate)
    assert np.allclose(arcs[:, 0], arcs[:, 1], rtol=0, atol=1e-15)
    free = robot.inverse_kinematics(target[0])   # all four arcs free
    assert free.success and free.q.shape == (12,)


def test_tendon_lengths_realize_the_shape():
    tendons = [Tendon(1, 0.3, 0.02), Tendon(1, 2.4, 0.02), Tendon(0, -1.8, 0.025)]
    robot = Robot([Segment.paper()] * 2, coordinates="bending", backend="numpy",
                  tendons=tendons)
    targets = robot.pose(random_states(robot, 4, seed=6), TOTAL)[0]
    result = robot.inverse_kinematics(targets)
    assert result.success.all() and result.actuator_lengths.shape == (4, 3)
    assert np.array_equal(result.actuator_lengths, robot.actuator_lengths(result.q))
    u = result.q.reshape(4, 2, 3)
    expected = np.zeros((4, 3))   # l_k = sum over the sections it passes of L - d t.(cos b, sin b)
    for k, t in enumerate(tendons):
        for i, sec in enumerate(t.sections):
            b, d = t.angle[i], t.offset[i]
            bend = u[:, sec, 0] * np.cos(b) + u[:, sec, 1] * np.sin(b)
            expected[:, k] += u[:, sec, 2] - d * bend
    assert np.allclose(result.actuator_lengths, expected, rtol=0, atol=1e-15)


def test_inverse_right_jacobian_of_the_rotation_vector():
    rng = np.random.default_rng(7)
    for angle in (1e-6, 0.3, 2.0, 3.0):
        e = rng.normal(size=3)
        e *= angle / np.linalg.norm(e)
        d = 1e-7 * rng.normal(size=3)
        E = Rotation.from_rotvec(e).as_matrix()
        moved = Rotation.from_matrix(E @ Rotation.from_rotvec(d).as_matrix()).as_rotvec()
        assert np.allclose(moved - e, _inverse_right_jacobian(e) @ d, rtol=0, atol=1e-12)


@pytest.mark.parametrize("options, name", [
    (dict(position=[0.1, 0.2]), "position"),
    (dict(position=[0.1, np.nan, 0.2]), "position"),
    (dict(position="top"), "position"),
    (dict(orientation=np.diag([1.0, 1.0, -1.0])), "orientation"),
    (dict(orientation=np.eye(2)), "orientation"),
    (dict(s=0.5), "s"),
    (dict(s=[0.1, 0.2]), "s"),
    (dict(weights=[1.0, -1.0]), "weights"),
    (dict(weights=[1.0, 1.0, 1.0]), "weights"),
    (dict(tol=0.0), "tol"),
    (dict(orientation_tol=-1.0), "orientation_tol"),
    (dict(max_iter=0), "max_iter"),
    (dict(max_iter=2.5), "max_iter"),
    (dict(starts=0), "starts"),
    (dict(length_range=(1.5, 0.5)), "length_range"),
    (dict(length_range=(0.0, 1.5)), "length_range"),
    (dict(max_bending=-1.0), "max_bending"),
    (dict(max_bending=7.0), "max_bending"),
    (dict(equal_arcs="yes"), "equal_arcs"),
    (dict(q0=np.ones(5)), "q0"),
    (dict(q0=[0.1, 0.0, -0.2, 0.0, 0.0, 0.24]), "q0"),              # L_1 <= 0
    (dict(q0=[0.1, 0.0, 0.5, 0.0, 0.0, 0.24]), "q0"),               # L_1 > 1.5 L0
    (dict(q0=[3.5, 0.0, 0.24, 0.0, 0.0, 0.24]), "q0"),              # theta_1 > max_bending
])
def test_bad_input_is_refused_by_name(options, name):
    robot = Robot.paper(backend="numpy", coordinates="bending")
    options = {"position": [0.05, 0.0, 0.4], **options}
    with pytest.raises((ValueError, TypeError), match=rf"\b{name}\b") as info:
        robot.inverse_kinematics(**options)
    assert not isinstance(info.value, UnreachableTargetError)
