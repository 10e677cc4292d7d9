"""The stations in C (csrc/ccdyn_kinematics.c): poses and geometric Jacobians equal the NumPy
composition (backends/numpy/kinematics.py) in both charts, batches and at straight; the
generalized force of station wrenches equals J^T [F; M]; bad input is refused by status."""
import numpy as np
import pytest

from ccdyn_gen import Robot
from ccdyn_gen.backends.c import CBackend
from ccdyn_gen.backends.numpy import kinematics

TOL = 1e-14


def random_states(coordinates, shape, rng, n_segments=3):
    q = np.empty(shape + (3 * n_segments,))
    if coordinates == "paper":
        q[..., 0::3] = rng.uniform(0.05, 2.5, shape + (n_segments,))
        q[..., 1::3] = rng.uniform(0.05, 2.0, shape + (n_segments,))
        q[..., 2::3] = rng.uniform(-3.0, 3.0, shape + (n_segments,))
    else:
        q[..., 0::3] = rng.uniform(-1.5, 1.5, shape + (n_segments,))
        q[..., 1::3] = rng.uniform(-1.5, 1.5, shape + (n_segments,))
        q[..., 2::3] = rng.uniform(0.1, 0.4, shape + (n_segments,))
    return q


def some_stations(robot, rng, m=9):
    """Random stations with the ends and the joints among them."""
    total = robot.rest_lengths().sum()
    joints = np.cumsum(robot.rest_lengths())
    return np.concatenate([[0.0, total], joints[:-1], rng.uniform(0, total, m)])


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
@pytest.mark.parametrize("shape", [(), (5,), (2, 3)])
def test_c_stations_equal_numpy(coordinates, shape):
    rng = np.random.default_rng(11)
    robot = Robot.paper(3, backend="c", coordinates=coordinates)
    reference = Robot.paper(3, backend="numpy", coordinates=coordinates)
    q = random_states(coordinates, shape, rng)
    s = some_stations(robot, rng)
    for a, b in zip(robot.pose(q, s), reference.pose(q, s)):
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=0, atol=TOL)
    np.testing.assert_allclose(robot.jacobian(q, s), reference.jacobian(q, s), rtol=0,
                               atol=TOL)


def test_c_stations_at_straight_in_the_bending_chart_equal_numpy():
    robot = Robot.paper(2, backend="c", coordinates="bending")
    reference = Robot.paper(2, backend="numpy", coordinates="bending")
    q = np.array([0.0, 0.0, 0.24, 0.0, 0.0, 0.3])
    s = np.linspace(0, robot.rest_lengths().sum(), 11)
    J = robot.jacobian(q, s)
    assert np.isfinite(J).all()
    np.testing.assert_allclose(J, reference.jacobian(q, s), rtol=0, atol=TOL)
    position, rotation = robot.pose(q, s)
    np.testing.assert_allclose(position, reference.pose(q, s)[0], rtol=0, atol=TOL)
    np.testing.assert_allclose(rotation, np.broadcast_to(np.eye(3), rotation.shape), atol=TOL)


def test_c_stations_include_the_base_pose():
    rng = np.random.default_rng(3)
    c, s_ = np.cos(0.7), np.sin(0.7)
    base = dict(base_rotation=np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]]),
                base_position=np.array([0.1, -0.2, 0.3]))
    robot = Robot.paper(2, backend="c", coordinates="bending", **base)
    reference = Robot.paper(2, backend="numpy", coordinates="bending", **base)
    q = random_states("bending", (4,), rng, 2)
    s = some_stations(robot, rng)
    np.testing.assert_allclose(robot.pose(q, s)[0], reference.pose(q, s)[0], atol=TOL)
    np.testing.assert_allclose(robot.jacobian(q, s), reference.jacobian(q, s), atol=TOL)


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_c_station_forces_equal_the_jacobian_transposed_times_the_wrenches(coordinates):
    rng = np.random.default_rng(5)
    robot = Robot.paper(3, backend="c", coordinates=coordinates)
    backend, p = robot._backend, robot.params
    q = random_states(coordinates, (4,), rng)
    index = np.array([0, 2, 1, 2, 0], dtype=np.intp)
    x = np.array([0.3, 1.0, 0.0, 0.55, 1.0])
    wrench = rng.normal(size=(4, 5, 6))
    body = np.array([0, 1, 0, 1, 1])
    _, rotation, J = kinematics.stations(q, p, index, x, True)
    world = wrench.copy()
    for k in np.flatnonzero(body):   # body-frame wrenches turned to world by the rotation
        world[:, k, :3] = np.einsum("bij,bj->bi", rotation[:, k], wrench[:, k, :3])
        world[:, k, 3:] = np.einsum("bij,bj->bi", rotation[:, k], wrench[:, k, 3:])
    expected = np.einsum("bkrn,bkr->bn", J, world)
    got = backend.station_forces(q, p, index, x, wrench, body)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13 * np.abs(expected).max())
    world_only = backend.station_forces(q, p, index, x, world)
    np.testing.assert_allclose(world_only, expected, rtol=0,
                               atol=1e-13 * np.abs(expected).max())


def test_c_station_force_at_the_tip_equals_the_tip_wrench_term():
    """A wrench at s = tip is the external term -J_tip^T w of the load terms."""
    rng = np.random.default_rng(8)
    robot = Robot.paper(2, backend="c", coordinates="bending")
    q = random_states("bending", (), rng, 2)
    w = rng.normal(size=6)
    got = robot._backend.station_forces(q, robot.params, [1], [1.0], w[None, :])
    ext = np.zeros(15)
    ext[9:] = w
    zero = np.zeros(6)
    terms = robot._backend.load_terms(q, zero, zero, robot.params, ext)
    np.testing.assert_allclose(got, -terms[5], rtol=0, atol=1e-13 * np.abs(got).max())


def _lib(n_segments=2, coordinates="bending"):
    robot = Robot.paper(n_segments, backend="c", coordinates=coordinates)
    backend = CBackend(n_segments)
    return robot, backend


@pytest.mark.parametrize("index, x, status", [
    ([2], [0.5], -1),        # index out of range
    ([-1], [0.5], -1),
    ([0], [1.5], -2),        # x outside [0, 1]
    ([0], [-0.1], -2),
    ([0], [np.nan], -2),
])
def test_c_stations_refuse_bad_stations_by_status(index, x, status):
    robot, backend = _lib()
    ffi, lib = backend.ffi, backend.lib
    q = np.array([0.1, 0.2, 0.24, 0.0, 0.0, 0.24])
    index, x = np.array(index, dtype=np.intc), np.array(x, dtype=float)
    out = np.empty(12)
    ptr = ffi.from_buffer
    work = np.empty(lib.ccdyn_stations_work_size(2))
    got = lib.ccdyn_stations(2, 1, 1, ptr("double[]", q), ptr("int[]", index),
                             ptr("double[]", x), ptr("double[]", robot.params),
                             ptr("double[]", out), ptr("double[]", out), ffi.NULL,
                             ptr("double[]", work))
    assert got == status
    wrench = np.zeros(6)
    got = lib.ccdyn_station_forces(2, 1, 1, ptr("double[]", q), ptr("int[]", index),
                                   ptr("double[]", x), ptr("double[]", wrench), ffi.NULL,
                                   ptr("double[]", robot.params), ptr("double[]", out),
                                   ptr("double[]", work))
    assert got == status


def test_c_stations_refuse_states_outside_the_chart_and_bad_wrenches():
    robot, backend = _lib()
    with pytest.raises(ValueError, match="station poses: state outside"):
        backend.stations(np.array([0.1, 0.2, -0.24, 0.0, 0.0, 0.24]), robot.params,
                         [0], [0.5])
    with pytest.raises(ValueError, match="station forces: state outside"):
        backend.station_forces(np.array([0.1, 0.2, 0.24, 0.0, 0.0, 0.24]), robot.params,
                               [0], [0.5], np.array([[np.inf, 0, 0, 0, 0, 0]]))
    assert backend.lib.ccdyn_stations_work_size(0) == -1


def test_robot_pose_refuses_a_station_beyond_the_tip_on_the_c_backend():
    robot = Robot.paper(2, backend="c")
    with pytest.raises(ValueError, match="s must lie in"):
        robot.pose(np.array([0.5, 0.4, 0.1, 0.5, 0.4, 0.1]), 1.0)


def test_c_backend_stations_run_in_c_not_numpy(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the C backend delegated the stations to NumPy")
    monkeypatch.setattr(kinematics, "stations", refuse)
    robot = Robot.paper(2, backend="c")
    q = np.array([0.5, 0.4, 0.1, 0.5, 0.4, 0.1])
    assert robot.jacobian(q, robot.rest_lengths().sum()).shape == (6, 6)
    assert robot.backbone(q, 5).shape == (2, 5, 3)


def test_c_stations_near_straight_in_the_paper_chart_equal_numpy():
    robot = Robot.paper(2, backend="c")
    reference = Robot.paper(2, backend="numpy")
    q = np.array([1e-7, 2.4e6, 0.3, 1e-3, 240.0, -1.0])
    s = np.linspace(0, robot.rest_lengths().sum(), 9)
    np.testing.assert_allclose(robot.pose(q, s)[0], reference.pose(q, s)[0], atol=TOL)
    np.testing.assert_allclose(robot.jacobian(q, s), reference.jacobian(q, s), atol=1e-12)


def _full_path(robot, name, q, s):
    fast, robot._fast = robot._fast, None
    try:
        return getattr(robot, name)(q, s)
    finally:
        robot._fast = fast


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_the_thin_entry_pose_and_jacobian_equal_the_full_path(coordinates):
    rng = np.random.default_rng(4)
    robot = Robot.paper(3, backend="c", coordinates=coordinates)
    if robot._fast is None:
        pytest.skip("thin C entry unavailable")
    lengths = robot.rest_lengths()
    for shape in ((), (3,), (2, 2)):
        q = random_states(coordinates, shape, rng)
        for s in (0.0, float(lengths[0]), float(lengths[:2].sum()), float(lengths.sum()),
                  0.1234, 0, float(rng.uniform(0, lengths.sum())), lengths.sum()):
            fast = robot._fast.pose(q, s)
            assert fast is not None, (shape, s)
            slow = _full_path(robot, "pose", q, s)
            for a, b in zip(fast, slow):
                assert a.shape == b.shape
                np.testing.assert_array_equal(a, b)
            J = robot._fast.jacobian(q, s)
            assert J is not None
            np.testing.assert_array_equal(J, _full_path(robot, "jacobian", q, s))


@pytest.mark.parametrize("s", [-0.1, 10.0, float("nan"), True, "0.1", [0.1]])
def test_the_thin_entry_declines_what_it_cannot_take(s):
    robot = Robot.paper(2, backend="c")
    if robot._fast is None:
        pytest.skip("thin C entry unavailable")
    q = np.array([0.5, 0.4, 0.1, 0.5, 0.4, 0.1])
    assert robot._fast.pose(q, s) is None
    assert robot._fast.jacobian(q, s) is None
    assert robot._fast.jacobian(q.tolist(), 0.1) is None
    assert robot._fast.jacobian(np.array([0.5, -0.4, 0.1, 0.5, 0.4, 0.1]), 0.1) is None


@pytest.mark.parametrize("s, error", [(-0.1, ValueError), (10.0, ValueError),
                                      (float("nan"), ValueError), ("x", (TypeError, ValueError))])
def test_robot_pose_and_jacobian_refuse_bad_stations_by_name(s, error):
    robot = Robot.paper(2, backend="c")
    q = np.array([0.5, 0.4, 0.1, 0.5, 0.4, 0.1])
    with pytest.raises(error, match="s"):
        robot.jacobian(q, s)
    with pytest.raises(error, match="s"):
        robot.pose(q, s)


def test_bench_times_the_tip_frame_beside_forward_dynamics():
    from ccdyn_gen.bench import api
    harness = {1: {"forward_dynamics": 1.0, "tip_pose": 0.5, "tip_jacobian": 0.6}}
    rows = api.measure_kinematics((1,), repeat=20, harness=harness)
    assert [r["function"] for r in rows] == ["forward_dynamics", "tip_pose", "tip_jacobian"]
    for row in rows:
        assert row["c_python"] > 0 and np.isfinite(row["vs_fd"])
        assert row["overhead"] == row["c_python"] - row["c_from_c"]
    text = api.table(rows, ("N", "function", "c_from_c", "c_python", "overhead", "vs_fd"))
    assert "tip_jacobian" in text and "1.00x" in text
