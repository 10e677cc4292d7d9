"""Forward dynamics by articulated bodies (csrc/ccdyn_articulated.c, CCDYN_FD_ABA,
method="aba"): the same qdd as the H route up to rounding, for both charts, with a payload, a
moving base and a tip wrench, in batches; the C library's "direct" takes it for longer
chains."""
import re
from pathlib import Path

import numpy as np
import pytest

from ccdyn_gen import Robot
from ccdyn_gen.backends.c import build as backends
from ccdyn_gen.core.layout import GLOBAL_PARAMS, SEGMENT_PARAMS

HEADER = Path(backends.__file__).with_name("csrc") / "ccdyn.h"
ABA_FROM = int(re.search(r"#define CCDYN_FD_ABA_FROM (\d+)", HEADER.read_text()).group(1))


def _states(rng, n_segments, coordinates, shape=()):
    shape = shape + (n_segments,)
    q = np.empty(shape[:-1] + (3 * n_segments,))
    q[..., 0::3] = rng.uniform(0.1, 1.5, shape)
    if coordinates == "paper":
        q[..., 1::3] = rng.uniform(0.1, 2.0, shape)
        q[..., 2::3] = rng.uniform(-3.0, 3.0, shape)
    else:
        q[..., 1::3] = rng.uniform(-1.0, 1.0, shape)
        q[..., 2::3] = rng.uniform(0.1, 0.5, shape)
    return q, rng.normal(size=q.shape), rng.normal(size=q.shape)


def _h_route(robot, q, qd, tau, **loads):
    """qdd from C's H and the right-hand side, solved by LAPACK; and H, rhs."""
    rhs = (np.einsum("...ka,...k->...a", robot.actuator_jacobian(q), tau)
           - robot.generalized_forces(q, qd, np.zeros_like(q), **loads))
    H = robot.mass_matrix(q)
    return np.linalg.solve(H, rhs[..., None])[..., 0], H, rhs


def _assert_same_solution(qdd, want, H, rhs):
    # backward error: qdd solves H qdd = rhs to rounding ...
    residual = np.linalg.norm(np.einsum("...ij,...j->...i", H, qdd) - rhs, axis=-1)
    scale = np.linalg.norm(H, axis=(-2, -1)) * np.linalg.norm(qdd, axis=-1)
    assert np.all(residual <= 1e-14 * scale)
    # ... so it differs from the H route by no more than the conditioning allows
    rel = np.linalg.norm(qdd - want, axis=-1) / np.linalg.norm(want, axis=-1)
    assert np.all(rel <= 1e-13 + 1e-15 * np.linalg.cond(H))


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
@pytest.mark.parametrize("n_segments", [1, 2, 3, 8, 16, 32])
@pytest.mark.parametrize("tip_mass", [0.0, 0.3])
def test_aba_equals_the_h_route(n_segments, coordinates, tip_mass):
    rng = np.random.default_rng(n_segments)
    robot = Robot.paper(n_segments, coordinates=coordinates, tip_mass=tip_mass,
                        tip_offset=[0.01, -0.02, 0.03])
    q, qd, tau = _states(rng, n_segments, coordinates, (6,))
    qdd = robot.forward_dynamics(q, qd, tau, method="aba")
    want, H, rhs = _h_route(robot, q, qd, tau)
    _assert_same_solution(qdd, want, H, rhs)
    cholesky = robot.forward_dynamics(q, qd, tau, method="cholesky")   # C's own H route
    _assert_same_solution(cholesky, want, H, rhs)
    direct = robot.forward_dynamics(q, qd, tau, method="direct")
    assert np.array_equal(direct, qdd if n_segments >= ABA_FROM else cholesky)


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
@pytest.mark.parametrize("n_segments", [1, 3, 8])
def test_aba_with_a_moving_base_a_tip_wrench_and_rotating_slices(n_segments, coordinates):
    rng = np.random.default_rng(10 + n_segments)
    robot = Robot.paper(n_segments, coordinates=coordinates, tip_mass=0.2,
                        tip_offset=[0.0, 0.01, 0.02], slice_inertia="disk")
    q, qd, tau = _states(rng, n_segments, coordinates, (4,))
    loads = dict(tip_wrench=rng.normal(size=6), base_motion=rng.normal(size=9))
    qdd = robot.forward_dynamics(q, qd, tau, method="aba", **loads)
    want, H, rhs = _h_route(robot, q, qd, tau, **loads)
    _assert_same_solution(qdd, want, H, rhs)
    paper = robot.forward_dynamics(q, qd, tau, method="paper", **loads)
    _assert_same_solution(paper, want, H, rhs)


def test_aba_batches_equal_single_calls_and_direct_takes_it_from_the_crossover():
    rng = np.random.default_rng(3)
    n_segments = max(ABA_FROM, 2)
    robot = Robot.paper(n_segments, coordinates="bending", tip_mass=0.1)
    q, qd, tau = _states(rng, n_segments, "bending", (2, 3))
    batch = robot.forward_dynamics(q, qd, tau, method="aba")
    singles = np.array([[robot.forward_dynamics(q[a, b], qd[a, b], tau[a, b], method="aba")
                         for b in range(3)] for a in range(2)])
    assert np.array_equal(batch, singles)
    assert np.array_equal(robot.forward_dynamics(q, qd, tau), batch)   # "direct"
    fast, robot._fast = robot._fast, None   # the validated cffi path: the same C
    try:
        assert np.array_equal(robot.forward_dynamics(q, qd, tau, method="aba"), batch)
    finally:
        robot._fast = fast


def test_the_thin_entry_takes_aba_and_a_bad_method_is_a_value_error():
    robot = Robot.paper(3, backend="c")
    q, qd, tau = _states(np.random.default_rng(4), 3, "paper")
    if robot._fast is not None:
        assert robot._fast.forward_dynamics(q, qd, tau, "aba") is not None
        assert robot._fast.forward_dynamics(q, qd, tau, "bogus") is None
    for method in ("bogus", "ABA", None):
        with pytest.raises(ValueError, match="method must be 'direct', 'paper', 'aba' or 'cholesky'"):
            robot.forward_dynamics(q, qd, tau, method=method)
    numpy_robot = Robot.paper(3, backend="numpy")
    assert np.allclose(numpy_robot.forward_dynamics(q, qd, tau, method="aba"),
                       robot.forward_dynamics(q, qd, tau, method="aba"), rtol=1e-9, atol=1e-9)


def test_aba_reports_not_positive_definite_and_unknown_methods():
    n_segments = 4
    robot = Robot.paper(n_segments, backend="c")
    backend = robot._backend
    ffi, lib = backend.ffi, backend.lib
    p = np.array(robot.params)
    for i in range(n_segments):   # massless segments: K = 0
        p[GLOBAL_PARAMS + SEGMENT_PARAMS * i + 4] = 0.0   # the segment's mass
    q, qd, tau = _states(np.random.default_rng(5), n_segments, "paper")
    out, work = np.empty(3 * n_segments), np.empty(backend.work_size)
    ptr = ffi.from_buffer

    def call(method, params):
        return lib.ccdyn_forward_dynamics(n_segments, 1, method, ptr("double[]", q),
                                          ptr("double[]", qd), ptr("double[]", tau),
                                          ptr("double[]", params), ptr("double[]", work),
                                          ptr("double[]", out))

    assert call(2, p) == -3 and call(0, p) == -3 and call(3, p) == -3   # CCDYN_ERR_NOT_PD
    assert call(4, np.array(robot.params)) == -1 and call(-1, np.array(robot.params)) == -1
    assert call(2, np.array(robot.params)) == 0
