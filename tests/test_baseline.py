"""The benchmark's baseline (ccdyn_gen/baseline.py: RNEA-style recursion with Gauss-Legendre
quadrature, written without the derivation) against the project's NumPy backend."""
import ast
import types
from pathlib import Path

import numpy as np
import pytest

from ccdyn_gen import Robot, Segment
from ccdyn_gen.bench.baseline import QuadratureBaseline

TOL = 1e-9
MASS_MODELS = ("consistent", "paper")


def random_rotation(rng):
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q if np.linalg.det(Q) > 0 else -Q


def random_robot(rng, N, mass_model, soft=False):
    """Random segments, base rotation and gravity. soft: negligible elastic parameters, so
    that the inertia and gravity terms are checked at their own scale."""
    segments = [Segment(radius=rng.uniform(0.01, 0.05), rest_length=rng.uniform(0.1, 0.4),
                        youngs_modulus=1e-9 if soft else rng.uniform(1e6, 3e7),
                        bending_stiffness=1e-12 if soft else rng.uniform(0.05, 1.0),
                        mass=rng.uniform(0.1, 0.5), damping=0.0 if soft else rng.uniform(0, 0.1))
                for _ in range(N)]
    return Robot(segments, gravity=rng.normal(size=3) * 6.0, base_rotation=random_rotation(rng),
                 base_position=rng.normal(size=3), mass_model=mass_model, backend="numpy")


def random_state(rng, robot, theta=(0.05, 3.0)):
    N = robot.n_segments
    theta = rng.uniform(*theta, N)
    length = robot.rest_lengths() * rng.uniform(0.5, 2.0, N)
    q = np.empty(3 * N)
    q[0::3], q[1::3], q[2::3] = theta, length / theta, rng.uniform(-np.pi, np.pi, N)
    qd, qdd, tau = rng.normal(size=(3, 3 * N)) * rng.uniform(0.1, 5.0)
    return q, qd, qdd, 50.0 * tau


def term_scale(robot, q, qd, qdd):
    """Per entry: the sum of |terms| (inertia, gravity, elastic) of the reference."""
    return sum(np.abs(v) for v in robot.load_terms(q, qd, qdd).values())


def cases(seed, soft=False, theta=(0.05, 3.0), states=6):
    rng = np.random.default_rng(seed)
    for N in (1, 2, 3, 4):
        for mass_model in MASS_MODELS:
            robot = random_robot(rng, N, mass_model, soft)
            for _ in range(states):
                yield robot, QuadratureBaseline(robot), random_state(rng, robot, theta)


@pytest.mark.parametrize("soft", [False, True], ids=["table1-like", "soft"])
def test_generalized_forces(soft):
    for robot, base, (q, qd, qdd, _) in cases(1 + soft, soft):
        got, ref = base.generalized_forces(q, qd, qdd), robot.generalized_forces(q, qd, qdd)
        err = np.abs(got - ref) / term_scale(robot, q, qd, qdd)
        assert err.max() < TOL, (robot, q, err)


def test_mass_matrix():
    for robot, base, (q, _, _, _) in cases(3):
        H, ref = base.mass_matrix(q), robot.mass_matrix(q)
        d = np.sqrt(np.diag(ref))
        assert np.all(np.abs(H - ref) <= TOL * np.outer(d, d)), (robot, q)
        assert np.array_equal(H, H.T) or np.allclose(H, H.T, rtol=0, atol=1e-15 * d.max() ** 2)


def test_forward_dynamics():
    for robot, base, (q, qd, _, tau) in cases(4):
        qdd = base.forward_dynamics(q, qd, tau)
        # residual of Eq. 41 with the reference's H and bias, at the scale of its terms
        H = robot.mass_matrix(q)
        zero = np.zeros_like(q)
        drive = robot.actuator_jacobian(q).T @ tau
        residual = H @ qdd + robot.generalized_forces(q, qd, zero) - drive
        scale = (np.abs(H) @ np.abs(qdd) + np.abs(drive) + term_scale(robot, q, qd, zero))
        assert np.all(np.abs(residual) <= TOL * scale), (robot, q)
        if q[0::3].min() > 0.3:          # well conditioned: the solutions themselves agree
            ref = robot.forward_dynamics(q, qd, tau)
            assert np.abs(qdd - ref).max() <= TOL * np.abs(ref).max(), (robot, q)


def test_near_straight():
    """1 - cos is evaluated without cancellation: near-straight states keep full accuracy in
    generalized forces and H (forward dynamics is then limited by cond(H) ~ 1/theta^2)."""
    for robot, base, (q, qd, qdd, _) in cases(5, theta=(1e-7, 1e-3), states=3):
        got, ref = base.generalized_forces(q, qd, qdd), robot.generalized_forces(q, qd, qdd)
        assert np.all(np.abs(got - ref) <= TOL * term_scale(robot, q, qd, qdd)), (robot, q)
        H, Href = base.mass_matrix(q), robot.mass_matrix(q)
        d = np.sqrt(np.diag(Href))
        assert np.all(np.abs(H - Href) <= TOL * np.outer(d, d)), (robot, q)


def test_paper_robot_bench_state():
    """The benchmark's state on the paper's robot, N = 1, 2, 4, 8."""
    from ccdyn_gen.bench.harness import state
    for N in (1, 2, 4, 8):
        robot = Robot.paper(N, backend="numpy")
        base = QuadratureBaseline(robot)
        q, qd, qdd = state(robot)
        np.testing.assert_allclose(base.generalized_forces(q, qd, qdd),
                                   robot.generalized_forces(q, qd, qdd), rtol=TOL,
                                   atol=TOL * np.abs(term_scale(robot, q, qd, qdd)).max())
        H = robot.mass_matrix(q)
        np.testing.assert_allclose(base.mass_matrix(q), H, rtol=0, atol=TOL * np.abs(H).max())
        ref = robot.forward_dynamics(q, qd, qdd)
        np.testing.assert_allclose(base.forward_dynamics(q, qd, qdd), ref, rtol=0,
                                   atol=TOL * np.abs(ref).max())


def test_batch_axes():
    rng = np.random.default_rng(6)
    robot = random_robot(rng, 2, "consistent")
    base = QuadratureBaseline(robot)
    states = [random_state(rng, robot) for _ in range(6)]
    q, qd, qdd, tau = (np.array([s[k] for s in states]).reshape(2, 3, -1) for k in range(4))
    assert base.generalized_forces(q, qd, qdd).shape == (2, 3, 6)
    assert base.mass_matrix(q).shape == (2, 3, 6, 6)
    np.testing.assert_array_equal(base.generalized_forces(q, qd, qdd)[1, 2],
                                  base.generalized_forces(q[1, 2], qd[1, 2], qdd[1, 2]))
    np.testing.assert_array_equal(base.mass_matrix(q)[0, 1], base.mass_matrix(q[0, 1]))
    np.testing.assert_array_equal(base.forward_dynamics(q, qd[0, 0], tau)[1, 0],
                                  base.forward_dynamics(q[1, 0], qd[0, 0], tau[1, 0]))
    # lists work too
    np.testing.assert_array_equal(base.generalized_forces(list(q[0, 0]), qd[0, 0], qdd[0, 0]),
                                  base.generalized_forces(q[0, 0], qd[0, 0], qdd[0, 0]))
    with pytest.raises(ValueError):
        base.generalized_forces(q[..., :5], qd[..., :5], qdd[..., :5])


def _robot_like(**changes):
    robot = Robot.paper(2, backend="numpy")
    attrs = dict(segments=robot.segments, gravity=robot.gravity,
                 base_rotation=robot.base_rotation, base_position=robot.base_position,
                 mass_model=robot.mass_model)
    return types.SimpleNamespace(**{**attrs, **changes})


def test_only_paper_chart_and_damping():
    QuadratureBaseline(_robot_like())                                 # attributes absent
    QuadratureBaseline(_robot_like(coordinates="paper", damping_model="paper"))
    with pytest.raises(NotImplementedError, match="chart"):
        QuadratureBaseline(_robot_like(coordinates="bending"))
    with pytest.raises(NotImplementedError, match="damping"):
        QuadratureBaseline(_robot_like(damping_model="isotropic"))
    with pytest.raises(NotImplementedError, match="slice_inertia='disk'"):
        QuadratureBaseline(_robot_like(slice_inertia="disk"))


def test_independent_of_the_derivation():
    """The baseline must not use the generated kernels or the derivation."""
    import ccdyn_gen.bench.baseline as module
    tree = ast.parse(Path(module.__file__).read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            names.add((node.module or "").split(".")[0] if node.level == 0 else "<relative>")
    assert names <= {"math", "numpy", "scipy"}, names
