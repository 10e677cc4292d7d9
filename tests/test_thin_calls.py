"""The thin C entry (ccdyn_gen/backends/c/csrc/ccdyn_python.c): same results as the validated cffi path,
and every input it cannot take as it is goes through the full path (conversion, broadcasting,
errors, warnings)."""
import warnings

import numpy as np
import pytest

from ccdyn_gen import IllConditionedWarning, Robot, SingularityWarning
from ccdyn_gen.backends.c import build as backends

pytestmark = pytest.mark.skipif(backends.load_fast_extension() is None,
                                reason="thin C entry unavailable")

FUNCS = ("generalized_forces", "inverse_dynamics", "forward_dynamics", "mass_matrix")


def _call(robot, name, q, qd, x):
    return getattr(robot, name)(q) if name == "mass_matrix" else getattr(robot, name)(q, qd, x)


def _slow(robot, name, q, qd, x):
    """The validated cffi path, as without the thin entry."""
    fast, robot._fast = robot._fast, None
    try:
        return _call(robot, name, q, qd, x)
    finally:
        robot._fast = fast


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
@pytest.mark.parametrize("name", FUNCS)
def test_thin_entry_equals_the_validated_path(name, coordinates):
    robot = Robot.paper(3, backend="c", coordinates=coordinates)
    assert robot._fast is not None
    rng = np.random.default_rng(2)
    for batch in ((), (4,), (2, 3)):
        q = np.empty(batch + (9,))
        q[..., 0::3] = rng.uniform(0.1, 2, batch + (3,))
        q[..., 1::3] = rng.uniform(0.1, 2, batch + (3,)) * (coordinates == "paper") + (
            rng.uniform(-1, 1, batch + (3,)) * (coordinates == "bending"))
        q[..., 2::3] = rng.uniform(0.1, 0.5, batch + (3,))
        qd, x = rng.normal(size=q.shape), rng.normal(size=q.shape)
        got = _call(robot, name, q, qd, x)
        assert type(got) is np.ndarray and np.array_equal(got, _slow(robot, name, q, qd, x))


def test_inputs_the_thin_entry_declines_take_the_full_path():
    robot = Robot.paper(backend="c")
    q = np.array([0.5, 0.4, 0.3, 0.8, 0.3, -1.0])
    qd, x = np.full(6, 0.1), np.full(6, 0.2)
    want = robot.generalized_forces(q, qd, x)
    for args in ((q.tolist(), qd, x), (q, qd.astype(np.float32), x), (q, qd[None, :], x),
                 (np.asfortranarray(np.stack([q, q]))[:, :], qd, x), (q, qd, x.astype(int)),
                 (np.stack([q, q])[:, ::1], qd, x)):
        got = robot.generalized_forces(*args)
        assert np.allclose(np.reshape(got, (-1, 6))[0],
                           robot.generalized_forces(q, qd, np.asarray(args[2], float)))
    assert np.array_equal(robot.generalized_forces(q, qd, x), want)
    with pytest.raises(TypeError, match="must be real"):
        robot.generalized_forces(q.astype(complex), qd, x)
    with pytest.raises(ValueError, match=r"theta_2 = q\[\.\.\., 3\] must be > 0"):
        robot.forward_dynamics(np.array([0.5, 0.4, 0.3, -0.8, 0.3, -1.0]), qd, x)
    with pytest.raises(ValueError, match="qd must be finite"):
        robot.inverse_dynamics(q, np.array([np.nan] + [0.0] * 5), x)
    with pytest.raises(FloatingPointError, match="overflow"):
        robot.generalized_forces(q, np.full(6, 1e200), x)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 6\)"):
        robot.mass_matrix(q[:3])


def test_near_straight_paper_states_still_warn():
    robot = Robot.paper(backend="c")
    q = robot.state_from_curvature(1e-5 / 0.24, 0.3)
    with pytest.warns(IllConditionedWarning):
        robot.forward_dynamics(q, np.zeros(6), np.zeros(6))
    with pytest.warns(SingularityWarning):
        robot.inverse_dynamics(q, np.zeros(6), np.zeros(6))
    bending = robot.with_options(coordinates="bending")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bending.forward_dynamics(np.zeros(6) + [0, 0, 0.24] * 2, np.zeros(6), np.zeros(6))


def test_thin_entry_is_thread_safe():
    from concurrent.futures import ThreadPoolExecutor
    robot = Robot.paper(4, backend="c")
    rng = np.random.default_rng(5)
    states = []
    for _ in range(48):
        q = np.empty(12)
        q[0::3], q[1::3], q[2::3] = rng.uniform(0.2, 2, 4), rng.uniform(0.1, 1, 4), rng.normal(size=4)
        states.append((q, rng.normal(size=12), rng.normal(size=12)))
    serial = [robot.forward_dynamics(*s) for s in states]
    with ThreadPoolExecutor(max_workers=4) as pool:
        threaded = list(pool.map(lambda s: robot.forward_dynamics(*s), states))
    assert all(np.array_equal(a, b) for a, b in zip(serial, threaded))


def test_thin_entry_object_checks_its_robot_and_declines_bad_calls():
    """Kernels(n_segments, p) is made once per robot; it refuses a bad robot at construction
    and declines (None) any call it cannot take, so the full path explains it."""
    fast = backends.load_fast_extension()
    robot = Robot.paper(2, backend="c")
    with pytest.raises(ValueError, match="n_segments must be >= 1"):
        fast.Kernels(0, robot.params)
    with pytest.raises(ValueError, match="ccdyn_param_size"):
        fast.Kernels(3, robot.params)
    k = fast.Kernels(2, robot.params)
    q, qd = np.array([0.5, 0.4, 0.3, 0.8, 0.3, -1.0]), np.full(6, 0.1)
    assert np.array_equal(k.forward_dynamics(q, qd, qd, "direct"),
                          robot.forward_dynamics(q, qd, qd))
    assert k.forward_dynamics(q, qd, qd, "exact") is None
    assert k.generalized_forces(q, qd) is None and k.mass_matrix(q[:3]) is None
    assert k.generalized_forces(np.r_[-0.5, q[1:]], qd, qd) is None   # outside the chart
    with pytest.raises(ValueError, match="method must be"):
        robot.forward_dynamics(q, qd, qd, method="exact")
