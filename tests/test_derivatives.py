"""Analytic derivatives of the dynamics against the verified dynamics.

Complex steps cannot pass through the C library, so the reference is a 6th-order central
difference of the public API (robot.generalized_forces, robot.forward_dynamics), evaluated in
one batched call per matrix. Agreement: for every column c,
    max_r |analytic[r, c] - fd[r, c]| <= 1e-7 * scale_c,
scale_c = the column's magnitude max_r |fd[r, c]| (or the difference quotient's rounding
level, 1e3 eps max|f| / h_c, if that is larger: a column that is zero to rounding).
States: random (theta 0.05..2 rad, L within 20 % of L0, random rates), N = 1..4, both
charts, both mass models, both damping models, both backends; the bending chart also at and
near straight (theta = 0, 1e-8, 1e-4). Then the identities: dtau/dqdd = H exactly, the
Hessian of the potential, sym(dtau/dqd) = dH/dt, C = NumPy, batch axes, bad input.
"""
import numpy as np
import pytest

from ccdyn_gen import Robot, Segment

BACKENDS = ("c", "numpy")
CHARTS = ("paper", "bending")
MASS_MODELS = ("consistent", "paper")
DAMPING_MODELS = ("paper", "isotropic")
TOL = 1e-7
STENCIL = ((1, 3 / 4), (2, -3 / 20), (3, 1 / 60))   # 6th-order central first derivative


def fd_jacobian(f, x, h):
    """(J, noise): d f / d x by the 6th-order stencil, one batched call of f; noise[c] the
    rounding level of column c."""
    n = x.size
    eye = np.eye(n)
    X = np.array([x + s * j * h[k] * eye[k] for k in range(n) for j, _ in STENCIL
                  for s in (1, -1)])
    F = np.asarray(f(X)).reshape(n, len(STENCIL), 2, -1)
    J = sum(w * (F[:, a, 0] - F[:, a, 1]) for a, (_, w) in enumerate(STENCIL)) / h[:, None]
    return J.T, 1e3 * np.finfo(float).eps * np.abs(F).max() / h


def column_errors(analytic, fd, noise, floor=0.0):
    scale = np.maximum(np.maximum(np.abs(fd).max(axis=0), noise), floor)
    return np.abs(analytic - fd).max(axis=0) / scale


def assert_columns(analytic, fd_and_noise, what, tol=TOL, floor=0.0):
    err = column_errors(analytic, *fd_and_noise, floor)
    assert err.max() <= tol, f"{what}: column errors {np.array2string(err, precision=2)}"


def steps(robot, q):
    """FD steps: ~2e-3 of each coordinate's scale (tau is quadratic in qd, linear in tau)."""
    N = robot.n_segments
    if robot.coordinates == "paper":
        scale = np.ravel([[min(q[3 * i], 1.0), q[3 * i + 1], 1.0] for i in range(N)])
    else:
        scale = np.ravel([[1.0, 1.0, q[3 * i + 2]] for i in range(N)])
    return 2e-3 * scale, np.ones(robot.n_dof)


def random_state(robot, rng, theta=None):
    N = robot.n_segments
    L = 0.24 * rng.uniform(0.8, 1.2, N)
    th = rng.uniform(0.05, 2.0, N) if theta is None else np.full(N, float(theta))
    ph = rng.uniform(-np.pi, np.pi, N)
    if robot.coordinates == "paper":
        q = np.ravel(np.stack([th, L / th, ph], axis=-1))
    else:
        q = np.ravel(np.stack([th * np.cos(ph), th * np.sin(ph), L], axis=-1))
    return q, rng.normal(size=3 * N), 5.0 * rng.normal(size=3 * N)


def make_robot(N, chart, mass_model, damping_model, backend, **options):
    return Robot.paper(N, coordinates=chart, mass_model=mass_model, damping_model=damping_model,
                       backend=backend, **options)


def check_inverse_dynamics(robot, q, qd, qdd, tol=TOL):
    dq, dqd, dqdd = robot.inverse_dynamics_derivatives(q, qd, qdd)
    hq, hqd = steps(robot, q)
    assert_columns(dq, fd_jacobian(lambda X: robot.generalized_forces(X, qd, qdd), q, hq),
                   "dtau/dq", tol)
    assert_columns(dqd, fd_jacobian(lambda X: robot.generalized_forces(q, X, qdd), qd, hqd),
                   "dtau/dqd", tol)
    np.testing.assert_array_equal(dqdd, robot.mass_matrix(q))


def check_forward_dynamics(robot, q, qd, tau, tol=TOL):
    dq, dqd, dtau = robot.forward_dynamics_derivatives(q, qd, tau)
    hq, hqd = steps(robot, q)
    assert_columns(dq, fd_jacobian(lambda X: robot.forward_dynamics(X, qd, tau), q, hq),
                   "dqdd/dq", tol)
    assert_columns(dqd, fd_jacobian(lambda X: robot.forward_dynamics(q, X, tau), qd, hqd),
                   "dqdd/dqd", tol)
    assert_columns(dtau, fd_jacobian(lambda X: robot.forward_dynamics(q, qd, X), tau,
                                     10.0 * hqd), "dqdd/dtau", tol)


CASES = [(N, chart, mm, dm) for chart in CHARTS for mm in MASS_MODELS for dm in DAMPING_MODELS
         for N in (1, 2, 3, 4)]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("N, chart, mass_model, damping_model", CASES)
def test_derivatives_match_high_order_differences_at_random_states(
        N, chart, mass_model, damping_model, backend):
    rng = np.random.default_rng([N, len(chart), len(mass_model), len(damping_model)])
    payload = dict(tip_mass=0.05, tip_offset=(0.01, -0.02, 0.03)) if N == 2 else {}
    robot = make_robot(N, chart, mass_model, damping_model, backend, **payload)
    q, qd, tau = random_state(robot, rng)
    check_inverse_dynamics(robot, q, qd, robot.forward_dynamics(q, qd, tau))
    check_forward_dynamics(robot, q, qd, tau)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("theta", [0.0, 1e-8, 1e-4])
@pytest.mark.parametrize("mass_model", MASS_MODELS)
def test_bending_chart_at_and_near_straight(theta, mass_model, backend):
    """Isotropic damping (smooth everywhere); every segment at bending angle theta; the
    difference quotients cross straight (tx = +-h)."""
    rng = np.random.default_rng(7)
    for N in (1, 2, 3):
        robot = make_robot(N, "bending", mass_model, "isotropic", backend)
        q, qd, tau = random_state(robot, rng, theta)
        check_inverse_dynamics(robot, q, qd, robot.forward_dynamics(q, qd, tau))
        check_forward_dynamics(robot, q, qd, tau)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("damping_model", DAMPING_MODELS)
@pytest.mark.parametrize("theta", [1.99, 2.01, 2.5, 3.0])
def test_bending_chart_on_both_sides_of_the_series_switch(theta, damping_model, backend):
    """The bending chart's integrals switch from the series in sigma to the closed form in
    theta at theta = 2: the closed form's derivative must be d/dsigma = (d/dtheta) / (2 theta)
    like the series' (the random states above stay below theta = 2)."""
    rng = np.random.default_rng(13)
    robot = make_robot(2, "bending", "consistent", damping_model, backend)
    q, qd, tau = random_state(robot, rng, theta)
    check_inverse_dynamics(robot, q, qd, robot.forward_dynamics(q, qd, tau))
    check_forward_dynamics(robot, q, qd, tau)


@pytest.mark.parametrize("backend", BACKENDS)
def test_paper_damping_at_straight_returns_the_documented_convention(backend):
    """The bending chart's "paper" damping force contains (tx, ty)/theta: at theta = 0 it is
    0 for every rate and L, and all its derivatives are returned as 0. So at a straight state
    the derivatives equal those of the same robot without damping; the columns of the rates
    and of L are exact derivatives (checked against differences), the tx, ty ones a
    convention (the force jumps there)."""
    rng = np.random.default_rng(11)
    robot = make_robot(2, "bending", "consistent", "paper", backend)
    undamped = Robot([Segment.paper(damping=0.0)] * 2, coordinates="bending", backend=backend)
    q, qd, qdd = random_state(robot, rng, 0.0)
    damped, plain = (r.inverse_dynamics_derivatives(q, qd, qdd) for r in (robot, undamped))
    for a, b in zip(damped, plain):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14 * np.abs(b).max())
    dq, dqd, _ = damped
    hq, hqd = steps(robot, q)
    assert_columns(dqd, fd_jacobian(lambda X: robot.generalized_forces(q, X, qdd), qd, hqd),
                   "dtau/dqd at straight")
    length = np.arange(2, robot.n_dof, 3)
    J, noise = fd_jacobian(lambda X: robot.generalized_forces(X, qd, qdd), q, hq)
    assert column_errors(dq[:, length], J[:, length], noise[length]).max() <= TOL
    assert np.all(np.isfinite(robot.forward_dynamics_derivatives(q, qd, qdd)[0]))


@pytest.mark.parametrize("backend", BACKENDS)
def test_paper_damping_close_to_straight(backend):
    """theta > 0 small: the exact derivatives of the force that turns with (tx, ty)/theta
    (steps well below theta)."""
    rng = np.random.default_rng(5)
    robot = make_robot(2, "bending", "consistent", "paper", backend)
    q, qd, qdd = random_state(robot, rng, 0.05)
    dq, _, _ = robot.inverse_dynamics_derivatives(q, qd, qdd)
    hq = 2e-3 * np.ravel([[0.05, 0.05, q[3 * i + 2]] for i in range(2)])
    assert_columns(dq, fd_jacobian(lambda X: robot.generalized_forces(X, qd, qdd), q, hq),
                   "dtau/dq, paper damping, theta = 0.05")


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("chart", CHARTS)
def test_static_derivative_is_the_hessian_of_the_potential(chart, backend):
    """Consistent mass, qd = qdd = 0: tau = dV/dq (V from robot.energy), so dtau/dq is the
    Hessian of V: symmetric, and the gradient itself matches the energy's differences."""
    rng = np.random.default_rng(3)
    robot = make_robot(3, chart, "consistent", "paper", backend,
                       tip_mass=0.1, tip_offset=(0.0, 0.02, 0.01))
    q, _, _ = random_state(robot, rng)
    zero = np.zeros(robot.n_dof)
    dq, _, _ = robot.inverse_dynamics_derivatives(q, zero, zero)
    scale = np.abs(dq).max(axis=0)
    asym = np.abs(dq - dq.T) / np.maximum(scale[:, None], scale[None, :])
    assert asym.max() <= 1e-10
    hq, _ = steps(robot, q)
    grad = fd_jacobian(lambda X: robot.energy(X, np.zeros_like(X))[1][..., None], q, hq)
    assert_columns(robot.generalized_forces(q, zero, zero)[None, :], grad, "dV/dq = tau(q, 0, 0)")


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("chart", CHARTS)
def test_rate_derivative_is_consistent_with_the_kinetic_energy(chart, backend):
    """Lagrange, no damping: dtau/dqd + dtau/dqd^T = 2 dH/dt = 2 sum_k dH/dq_k qd_k (the other
    terms of dtau/dqd are antisymmetric), and dtau/dqdd = H."""
    rng = np.random.default_rng(4)
    robot = Robot([Segment.paper(damping=0.0)] * 2, coordinates=chart, backend=backend)
    q, qd, qdd = random_state(robot, rng)
    _, dqd, H = robot.inverse_dynamics_derivatives(q, qd, qdd)
    Hdot, noise = fd_jacobian(lambda s: robot.mass_matrix(q + s[:, :1] * qd).reshape(len(s), -1),
                              np.zeros(1), np.array([1e-3]))
    Hdot = Hdot.reshape(H.shape)
    np.testing.assert_allclose(dqd + dqd.T, 2 * Hdot, rtol=0, atol=1e-8 * np.abs(Hdot).max())
    np.testing.assert_array_equal(H, robot.mass_matrix(q))


def assert_backends_agree(rc, rng, what):
    """The C robot rc's derivatives and its NumPy copy's at 4 random states, to 1e-10."""
    rn = rc.with_options(backend="numpy")
    states = [random_state(rc, rng) for _ in range(4)]
    q, qd, x = (np.array([s[k] for s in states]) for k in range(3))
    for name in ("inverse_dynamics_derivatives", "forward_dynamics_derivatives"):
        for a, b in zip(getattr(rc, name)(q, qd, x), getattr(rn, name)(q, qd, x)):
            scale = np.abs(a).max(axis=-2, keepdims=True)
            assert (np.abs(a - b) / scale).max() <= 1e-10, (what, name)


@pytest.mark.parametrize("chart", CHARTS)
def test_c_and_numpy_agree(chart):
    rng = np.random.default_rng(9)
    for mm in MASS_MODELS:
        for dm in DAMPING_MODELS:
            rc = make_robot(3, chart, mm, dm, "c", tip_mass=0.02, tip_offset=(0.01, 0, 0))
            assert_backends_agree(rc, rng, (mm, dm))


@pytest.mark.parametrize("backend", BACKENDS)
def test_batch_axes_broadcast_like_the_dynamics(backend):
    rng = np.random.default_rng(2)
    robot = make_robot(2, "bending", "consistent", "isotropic", backend)
    q = np.array([random_state(robot, rng)[0] for _ in range(3)]).reshape(3, 1, 6)
    qd = rng.normal(size=(2, 6))
    x = rng.normal(size=6)
    for name in ("inverse_dynamics_derivatives", "forward_dynamics_derivatives"):
        out = getattr(robot, name)(q, qd, x)
        assert [o.shape for o in out] == [(3, 2, 6, 6)] * 3
        for a in range(3):
            for b in range(2):
                one = getattr(robot, name)(q[a, 0], qd[b], x)
                for o, ref in zip(out, one):
                    np.testing.assert_allclose(o[a, b], ref, rtol=1e-14, atol=1e-14 *
                                               np.abs(ref).max())
    A, B = robot.linearize(q, qd, x)
    assert A.shape == (3, 2, 12, 12) and B.shape == (3, 2, 12, 6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_linearize_is_the_jacobian_of_the_state_equation(backend):
    rng = np.random.default_rng(8)
    robot = make_robot(2, "paper", "consistent", "paper", backend)
    q, qd, tau = random_state(robot, rng)
    n = robot.n_dof
    A, B = robot.linearize(q, qd, tau)

    def f(x, u):
        return np.concatenate([x[..., n:], robot.forward_dynamics(x[..., :n], x[..., n:], u)],
                              axis=-1)
    x = np.concatenate([q, qd])
    hq, hqd = steps(robot, q)
    assert_columns(A, fd_jacobian(lambda X: f(X, tau), x, np.concatenate([hq, hqd])), "A")
    assert_columns(B, fd_jacobian(lambda U: f(np.broadcast_to(x, U.shape[:-1] + x.shape), U),
                                  tau, 10.0 * hqd), "B")
    np.testing.assert_array_equal(A[:n, :n], 0.0)
    np.testing.assert_array_equal(A[:n, n:], np.eye(n))
    np.testing.assert_array_equal(B[:n], 0.0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_sections_of_several_arcs(backend):
    """A section of k arcs has 3 actuators for 3k coordinates: d qdd / d tau_act is 3N x 3S."""
    rng = np.random.default_rng(6)
    robot = Robot([Segment.paper()] * 2, arcs=(2, 1), coordinates="bending", backend=backend)
    q, qd, _ = random_state(robot, rng)
    tau = rng.normal(size=robot.n_actuators)
    dq, dqd, dtau = robot.forward_dynamics_derivatives(q, qd, tau)
    assert dq.shape == (9, 9) and dtau.shape == (9, 6)
    assert_columns(dtau, fd_jacobian(lambda X: robot.forward_dynamics(q, qd, X), tau,
                                     np.full(6, 10.0)), "dqdd/dtau_act")
    hq, _ = steps(robot, q)
    assert_columns(dq, fd_jacobian(lambda X: robot.forward_dynamics(X, qd, tau), q, hq),
                   "dqdd/dq")
    A, B = robot.linearize(q, qd, tau)
    assert A.shape == (18, 18) and B.shape == (18, 6)
    # with the loads: the tip wrench drives the arcs as for one-arc sections
    w, b = random_loads(rng)
    Dq, _, Dtau, Dw = robot.forward_dynamics_derivatives(q, qd, tau, tip_wrench=w, base_motion=b,
                                                         wrench_derivative=True)
    assert Dtau.shape == (9, 6) and Dw.shape == (9, 6)
    fd = robot.forward_dynamics
    assert_columns(Dq, fd_jacobian(lambda X: fd(X, qd, tau, tip_wrench=w, base_motion=b), q, hq),
                   "dqdd/dq, sections, loads")
    assert_columns(Dw, fd_jacobian(lambda X: fd(q, qd, tau, tip_wrench=X, base_motion=b), w,
                                   np.ones(6)), "dqdd/dw, sections", floor=1e-6 * np.abs(Dw).max())


BAD_INPUTS = [
    ("theta <= 0", lambda q: q * np.array([0.0, 1, 1, 1, 1, 1])),
    ("r < 0", lambda q: q * np.array([1, -1.0, 1, 1, 1, 1])),
    ("nan", lambda q: q + np.array([0, 0, np.nan, 0, 0, 0])),
    ("inf", lambda q: q + np.array([0, 0, 0, np.inf, 0, 0])),
    ("wrong shape", lambda q: q[:5]),
    ("complex", lambda q: q.astype(complex)),
    ("string", lambda q: "q"),
    ("ragged", lambda q: [[1.0, 2.0], [3.0]]),
]


def _error(fn, *args, **kwargs):
    try:
        fn(*args, **kwargs)
    except Exception as exc:  # noqa: BLE001 - the exception itself is what is compared
        return type(exc), str(exc)
    return None


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("label, corrupt", BAD_INPUTS, ids=[b[0] for b in BAD_INPUTS])
def test_bad_input_raises_the_same_errors_as_the_dynamics(label, corrupt, backend):
    robot = Robot.paper(backend=backend)
    q = robot.state_from_curvature(0.13, -np.pi / 2)
    ok = np.zeros(6)
    for argument in range(1 if label in ("theta <= 0", "r < 0") else 3):
        args = [q, ok, ok]
        args[argument] = corrupt(args[argument])
        want = _error(robot.generalized_forces, *args)
        assert want is not None and want[0] in (ValueError, TypeError), label
        assert _error(robot.inverse_dynamics_derivatives, *args) == want, (label, argument)
        fd = _error(robot.forward_dynamics, *args)
        for fn in (robot.forward_dynamics_derivatives, robot.linearize):
            got = _error(fn, *args)
            assert got is not None and got[0] is fd[0], (label, argument, got, fd)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_mass_matrix_that_is_not_positive_definite_raises_linalgerror(backend):
    robot = Robot.paper(backend=backend)
    q = np.array([1e-9, 0.24e9, 0.3, 0.0312, 7.7, -1.5])
    with pytest.raises(np.linalg.LinAlgError), pytest.warns(RuntimeWarning):
        robot.forward_dynamics(q, np.zeros(6), np.zeros(6))
    with pytest.raises(np.linalg.LinAlgError, match="forward dynamics derivatives"), \
            pytest.warns(RuntimeWarning):   # the forward dynamics' IllConditionedWarning
        robot.forward_dynamics_derivatives(q, np.zeros(6), np.zeros(6))


def test_c_entry_points_check_sizes_flags_and_states():
    from ccdyn_gen.backends.c.build import load_c_library
    ffi, lib = load_c_library()
    robot = Robot.paper(backend="c")
    p = robot.params.copy()
    n, N = 6, 2
    work = ffi.new("double[]", lib.ccdyn_derivatives_work_size(N))
    out = ffi.new("double[]", 3 * n * n)
    q = ffi.new("double[]", list(robot.state_from_curvature(0.13, -np.pi / 2)))
    z = ffi.new("double[]", n)

    def call(fn, p_, n_segments=N, n_batch=1, q_=q, tail=()):
        pp = ffi.new("double[]", list(p_))
        return fn(n_segments, n_batch, q_, z, z, pp, work, out, *tail)

    OK, SIZE, STATE, PARAM = 0, -1, -2, -6   # ccdyn.h's status codes
    assert lib.ccdyn_derivatives_work_size(0) == SIZE
    for fn, tail in ((lib.ccdyn_inverse_dynamics_derivatives, ()),
                     (lib.ccdyn_forward_dynamics_derivatives, (ffi.NULL,))):
        assert call(fn, p, tail=tail) == OK
        assert call(fn, p, n_batch=0, tail=tail) == OK
        assert call(fn, p, n_segments=0, tail=tail) == SIZE
        assert call(fn, p, n_batch=-1, tail=tail) == SIZE
        bad = p.copy()
        bad[16] = 2.0
        assert call(fn, bad, tail=tail) == PARAM
        bad = p.copy()
        bad[0] = np.nan
        assert call(fn, bad, tail=tail) == STATE
        straight = ffi.new("double[]", [0.0, 1, 0, 0.1, 1, 0])
        assert call(fn, p, q_=straight, tail=tail) == STATE


REFERENCE_CASES = [(1, "paper", "consistent", "paper", None),
                   (1, "paper", "paper", "isotropic", None),
                   (1, "bending", "consistent", "paper", None),
                   (1, "bending", "paper", "isotropic", 0.0),
                   (2, "paper", "consistent", "isotropic", None)]


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("N, chart, mass_model, damping_model, theta", REFERENCE_CASES)
def test_derivatives_match_the_independent_high_precision_reference(
        N, chart, mass_model, damping_model, theta):
    """The 20-digit mpmath reference (tests/reference.py: slice positions only, no code
    shared with ccdyn; its unrounded values carry 80 working digits, and its quadrature and
    inner differences are smooth in the state), differentiated by central differences at
    60-digit working precision (h = 1e-12, truncation ~1e-24): d tau/dq and d tau/dqd agree
    to 1e-12 per column, well beyond what float64 differences of the dynamics can resolve.
    (The float64 columns are the same as from the 30-digit reference, at half the cost.)"""
    from mpmath import mp, mpf

    from . import reference as ref
    rng = np.random.default_rng([N, len(chart), len(mass_model)])
    robot = make_robot(N, chart, mass_model, damping_model, "c")
    model = ref.paper_model(N, coordinates=chart, mass_model=mass_model,
                            damping_model=damping_model)
    q, qd, tau = random_state(robot, rng, theta)
    qdd = robot.forward_dynamics(q, qd, tau)
    dq, dqd, _ = robot.inverse_dynamics_derivatives(q, qd, qdd)
    n = robot.n_dof
    with mp.workdps(60):
        h = mpf("1e-12")
        x = [[mpf(float(v)) for v in a] for a in (q, qd, qdd)]
        for which, analytic in ((0, dq), (1, dqd)):
            J = np.empty((n, n))
            for k in range(n):
                plus, minus = [list(a) for a in x], [list(a) for a in x]
                plus[which][k] += h
                minus[which][k] -= h
                fp = ref.reference_all(model, *plus, dps=20, raw=True)["tau_load"]
                fm = ref.reference_all(model, *minus, dps=20, raw=True)["tau_load"]
                J[:, k] = [float((fp[r] - fm[r]) / (2 * h)) for r in range(n)]
            err = column_errors(analytic, J, np.full(n, 1e-300))
            assert err.max() <= 1e-12, (which, err)


# ---- loads: a tip wrench and a moving base (the _ext inputs), and d/d tip wrench ----------

def random_loads(rng):
    """A tip wrench (N, N m) and a base motion (rad/s, rad/s^2, m/s^2), world frame."""
    wrench = np.concatenate([3.0 * rng.normal(size=3), 0.3 * rng.normal(size=3)])
    base = np.concatenate([rng.normal(size=3), 5.0 * rng.normal(size=3), 5.0 * rng.normal(size=3)])
    return wrench, base


def check_with_loads(robot, q, qd, tau, w, b, tol=TOL):
    """Every derivative, with the loads held fixed, against 6th-order differences of the
    verified dynamics with the same loads; the wrench columns against differences in w."""
    gf = robot.generalized_forces
    fd = robot.forward_dynamics
    qdd = fd(q, qd, tau, tip_wrench=w, base_motion=b)
    hq, hqd = steps(robot, q)
    hw = np.ones(6)
    dq, dqd, H, dw = robot.inverse_dynamics_derivatives(q, qd, qdd, tip_wrench=w, base_motion=b,
                                                        wrench_derivative=True)
    assert_columns(dq, fd_jacobian(lambda X: gf(X, qd, qdd, w, b), q, hq),
                   "dtau/dq, loads", tol)
    assert_columns(dqd, fd_jacobian(lambda X: gf(q, X, qdd, w, b), qd, hqd), "dtau/dqd, loads",
                   tol)
    assert_columns(dw, fd_jacobian(lambda X: gf(q, qd, qdd, X, b), w, hw), "dtau/dw", tol)
    np.testing.assert_array_equal(H, robot.mass_matrix(q))
    # the loads are held fixed: the same matrices as from the plain call with ext
    plain = robot.inverse_dynamics_derivatives(q, qd, qdd, tip_wrench=w, base_motion=b)
    for a, c in zip(plain, (dq, dqd, H)):
        np.testing.assert_array_equal(a, c)
    Dq, Dqd, Dtau, Dw = robot.forward_dynamics_derivatives(q, qd, tau, tip_wrench=w,
                                                           base_motion=b, wrench_derivative=True)
    assert_columns(Dq, fd_jacobian(lambda X: fd(X, qd, tau, tip_wrench=w, base_motion=b), q, hq),
                   "dqdd/dq, loads", tol)
    assert_columns(Dqd, fd_jacobian(lambda X: fd(q, X, tau, tip_wrench=w, base_motion=b), qd,
                                    hqd), "dqdd/dqd, loads", tol)
    assert_columns(Dtau, fd_jacobian(lambda X: fd(q, qd, X, tip_wrench=w, base_motion=b), tau,
                                     10.0 * hqd), "dqdd/dtau, loads", tol)
    # the moment about the backbone's axis has no twist to drive: near straight its column
    # vanishes like theta, below the rounding of the solve H^-1 J_tip^T (eps cond(H) times the
    # matrix's largest entries), so columns are scaled at least by 1e-6 of the matrix max
    assert_columns(Dw, fd_jacobian(lambda X: fd(q, qd, tau, tip_wrench=X, base_motion=b), w,
                                   hw), "dqdd/dw", tol, floor=1e-6 * np.abs(Dw).max())
    # the identities of the documentation: d tau/dw = -J_tip^T, d qdd/dw = -H^-1 d tau/dw
    np.testing.assert_allclose(Dw, -np.linalg.solve(H, dw), rtol=0,
                               atol=1e-12 * np.abs(Dw).max())


LOAD_CASES = [(N, chart, mm, dm) for chart in CHARTS for N in (1, 2, 3)
              for mm, dm in (("consistent", "paper"), ("paper", "isotropic"))]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("N, chart, mass_model, damping_model", LOAD_CASES)
def test_derivatives_with_a_tip_wrench_and_a_moving_base(N, chart, mass_model, damping_model,
                                                         backend):
    rng = np.random.default_rng([N, len(chart), len(mass_model), 17])
    payload = dict(tip_mass=0.05, tip_offset=(0.01, -0.02, 0.03)) if N != 1 else {}
    robot = make_robot(N, chart, mass_model, damping_model, backend, **payload)
    q, qd, tau = random_state(robot, rng)
    check_with_loads(robot, q, qd, tau, *random_loads(rng))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("theta", [0.0, 1e-8, 1e-4])
def test_derivatives_with_loads_at_and_near_straight(theta, backend):
    """Bending chart, isotropic damping, every segment at bending angle theta (the
    differences cross straight), the paper mass model at N = 2."""
    rng = np.random.default_rng(23)
    for N in (1, 2, 3):
        robot = make_robot(N, "bending", "paper" if N == 2 else "consistent", "isotropic",
                           backend, tip_mass=0.03)
        q, qd, tau = random_state(robot, rng, theta)
        check_with_loads(robot, q, qd, tau, *random_loads(rng))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("chart", CHARTS)
def test_wrench_derivative_is_minus_the_tip_jacobian_transposed(chart, backend):
    """Independent of the recursion: qd^T (d tau/d w) w = -(f . v_tip + m . omega_tip), the
    power of the wrench, with the tip point's velocity and the tip frame's angular velocity
    from differences of the tip frame's pose (recursion.tip_frame: positions only)."""
    from ccdyn_gen.backends.numpy import recursion
    rng = np.random.default_rng(29)
    robot = make_robot(3, chart, "consistent", "paper", backend,
                       base_rotation=[[0, 0, 1], [1, 0, 0], [0, 1, 0]])
    q, qd, qdd = random_state(robot, rng)
    w, _ = random_loads(rng)
    *_, dw = robot.inverse_dynamics_derivatives(q, qd, qdd, wrench_derivative=True)
    h = 1e-5
    (Pp, Rp), (Pm, Rm) = (recursion.tip_frame(q + s * h * qd, robot.params) for s in (1, -1))
    _, R0 = recursion.tip_frame(q, robot.params)
    v = (Pp - Pm) / (2 * h)
    W = (Rp - Rm) / (2 * h) @ R0.T   # skew(omega), world frame
    omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
    power = w[:3] @ v + w[3:] @ omega
    assert abs(qd @ dw @ w + power) <= 1e-8 * (np.abs(w[:3] @ v) + np.abs(w[3:] @ omega))
    # and it does not depend on the wrench or the base motion given
    *_, dw2 = robot.inverse_dynamics_derivatives(q, qd, qdd, *random_loads(rng),
                                                 wrench_derivative=True)
    np.testing.assert_allclose(dw2, dw, rtol=0, atol=1e-13 * np.abs(dw).max())


@pytest.mark.parametrize("chart", CHARTS)
def test_c_and_numpy_agree_with_loads_and_batch_axes(chart):
    rng = np.random.default_rng(31)
    rc = make_robot(2, chart, "consistent", "isotropic", "c", tip_mass=0.02)
    rn = rc.with_options(backend="numpy")
    q = np.array([random_state(rc, rng)[0] for _ in range(3)]).reshape(3, 1, 6)
    qd = rng.normal(size=(2, 6))
    x = rng.normal(size=6)
    w = np.array([random_loads(rng)[0] for _ in range(2)])          # (2, 6)
    b = random_loads(rng)[1]                                         # (9,)
    for name in ("inverse_dynamics_derivatives", "forward_dynamics_derivatives"):
        got_c = getattr(rc, name)(q, qd, x, tip_wrench=w, base_motion=b, wrench_derivative=True)
        got_n = getattr(rn, name)(q, qd, x, tip_wrench=w, base_motion=b, wrench_derivative=True)
        assert [o.shape for o in got_c] == [(3, 2, 6, 6)] * 3 + [(3, 2, 6, 6)]
        for a, c in zip(got_c, got_n):
            scale = np.abs(a).max(axis=-2, keepdims=True)
            assert (np.abs(a - c) / scale).max() <= 1e-10, name
        one = getattr(rc, name)(q[2, 0], qd[1], x, tip_wrench=w[1], base_motion=b,
                                wrench_derivative=True)
        for o, ref in zip(got_c, one):
            np.testing.assert_allclose(o[2, 1], ref, rtol=1e-14, atol=1e-14 * np.abs(ref).max())
    A, B, E = rc.linearize(q, qd, x, tip_wrench=w, base_motion=b, wrench_derivative=True)
    assert A.shape == (3, 2, 12, 12) and B.shape == (3, 2, 12, 6) and E.shape == (3, 2, 12, 6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_linearize_with_loads_and_the_wrench_as_an_input(backend):
    rng = np.random.default_rng(37)
    robot = make_robot(2, "bending", "consistent", "isotropic", backend)
    q, qd, tau = random_state(robot, rng)
    w, b = random_loads(rng)
    n = robot.n_dof
    A, B, E = robot.linearize(q, qd, tau, tip_wrench=w, base_motion=b, wrench_derivative=True)

    def f(x, u, wr):
        return np.concatenate([x[..., n:], robot.forward_dynamics(
            x[..., :n], x[..., n:], u, tip_wrench=wr, base_motion=b)], axis=-1)
    x = np.concatenate([q, qd])
    hq, hqd = steps(robot, q)
    assert_columns(A, fd_jacobian(lambda X: f(X, tau, w), x, np.concatenate([hq, hqd])), "A")
    assert_columns(B, fd_jacobian(lambda U: f(np.broadcast_to(x, U.shape[:-1] + x.shape), U, w),
                                  tau, 10.0 * hqd), "B")
    assert_columns(E, fd_jacobian(lambda W: f(np.broadcast_to(x, W.shape[:-1] + x.shape), tau, W),
                                  w, np.ones(6)), "E")
    np.testing.assert_array_equal(E[:n], 0.0)
    A0, B0 = robot.linearize(q, qd, tau, tip_wrench=w, base_motion=b)
    np.testing.assert_array_equal(A0, A)
    np.testing.assert_array_equal(B0, B)


def test_tip_motion_is_linear_in_the_base_accelerations():
    """The recursion applies d(tip motion)/d(alpha, a) from R and d itself (the kernels give
    only d/d omega): check that structure on the value kernel, both charts."""
    from ccdyn_kernels import kernels as k

    from ccdyn_gen.backends.numpy import recursion as rec
    rng = np.random.default_rng(41)
    for chart, qi in ((0, np.array([0.7, 0.35, 0.4])), (1, np.array([0.7, 0.3, 0.25])),
                      (1, np.array([0.0, 0.0, 0.25]))):
        kern = rec.CHARTS[chart]
        Qv = kern.integrals(qi)
        R, d, _ = kern.frame(qi, Qv)
        R = R.reshape(3, 3)
        qd, qdd, base = rng.normal(size=3), rng.normal(size=3), rng.normal(size=9)
        (m0,) = kern.tip_motion(qi, qd, qdd, base, Qv)
        da, dl = rng.normal(size=3), rng.normal(size=3)
        moved = base + np.concatenate([np.zeros(3), da, dl])
        (m1,) = kern.tip_motion(qi, qd, qdd, moved, Qv)
        want = np.concatenate([np.zeros(3), R.T @ da, R.T @ (dl + np.cross(da, d))])
        np.testing.assert_allclose(m1 - m0, want, rtol=0, atol=1e-13 * np.abs(m0).max())
        assert k is not None


# ---- conditioning: the derivatives warn where the forward dynamics does --------------------

@pytest.mark.parametrize("backend", BACKENDS)
def test_forward_derivatives_warn_where_forward_dynamics_warns(backend):
    import warnings

    from ccdyn_gen import IllConditionedWarning
    robot = Robot.paper(backend=backend)
    zero = np.zeros(6)
    near = np.array([2e-6, 0.24 / 2e-6, 0.3, 0.0312, 7.7, -1.5])   # theta_1 = 2e-6: warns
    with pytest.warns(IllConditionedWarning) as fd_record:
        robot.forward_dynamics(near, zero, zero)
    for fn in (robot.forward_dynamics_derivatives, robot.linearize):
        with pytest.warns(IllConditionedWarning) as record:
            fn(near, zero, zero)
        assert [str(r.message).split(":")[0] for r in record] == \
            [str(r.message).split(":")[0] for r in fd_record]
        assert record[0].filename == __file__   # points at the caller
    ok = robot.state_from_curvature(0.13, -np.pi / 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        robot.forward_dynamics(ok, zero, zero)
        robot.forward_dynamics_derivatives(ok, zero, zero)
        robot.linearize(ok, zero, zero)
        robot.inverse_dynamics_derivatives(near, zero, zero)   # ID: no solve, no warning
        robot.with_options(coordinates="bending").forward_dynamics_derivatives(
            np.array([0.0, 0.0, 0.24, 0.0, 0.0, 0.24]), zero, zero)   # straight: fine there


def test_bad_loads_raise_like_the_dynamics():
    robot = Robot.paper()
    q = robot.state_from_curvature(0.13, -np.pi / 2)
    zero = np.zeros(6)
    for kwargs in (dict(tip_wrench=np.zeros(5)), dict(base_motion=[0.0] * 8),
                   dict(tip_wrench=[np.nan] + [0.0] * 5), dict(base_motion="b")):
        want = _error(robot.generalized_forces, q, zero, zero, **kwargs)
        assert want is not None
        assert _error(robot.inverse_dynamics_derivatives, q, zero, zero, **kwargs) == want
        fd = _error(robot.forward_dynamics, q, zero, zero, **kwargs)
        for fn in (robot.forward_dynamics_derivatives, robot.linearize):
            assert _error(fn, q, zero, zero, **kwargs) == fd, kwargs


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_the_terms_before_the_solves_give_the_forward_dynamics_derivatives(coordinates):
    """ccdyn_forward_dynamics_terms_ext (what the compiled loop's block Newton solve reads):
    K, C and H with dqdd/dq = -H^-1 K, dqdd/dqd = -H^-1 C, against the full derivatives and
    the mass matrix, at an actuated, moving state of sections of two arcs with a payload."""
    from ccdyn_gen.backends.c.build import load_c_library
    ffi, lib = load_c_library()
    robot = Robot([Segment.paper()] * 2, arcs=2, coordinates=coordinates,
                  damping_model="isotropic", tip_mass=0.05)
    rng = np.random.default_rng(7)
    n, N = robot.n_dof, robot.n_segments
    q = robot.state_from_curvature(0.13, 0.4)
    q = q + 1e-3 * rng.standard_normal(n)
    qd = 0.3 * rng.standard_normal(n)
    tau_act = 5.0 * rng.standard_normal(robot.n_actuators)
    dq, dqd, _ = robot.forward_dynamics_derivatives(q, qd, tau_act)
    tau = robot._actuation(tau_act)   # the per-arc forces the C library takes
    p = np.ascontiguousarray(robot.params, dtype=float)
    out = np.empty(3 * n * n)
    work = np.empty(lib.ccdyn_derivatives_work_size(N))
    ptr = ffi.from_buffer
    status = lib.ccdyn_forward_dynamics_terms_ext(
        N, 1, ptr("double[]", np.ascontiguousarray(q)), ptr("double[]", np.ascontiguousarray(qd)),
        ptr("double[]", tau), ffi.NULL, ptr("double[]", p), ptr("double[]", work),
        ptr("double[]", out))
    assert status == 0
    K, C, H = out.reshape(3, n, n)
    np.testing.assert_allclose(H, robot.mass_matrix(q), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(-np.linalg.solve(H, K), dq, rtol=1e-9,
                               atol=1e-9 * np.abs(dq).max())
    np.testing.assert_allclose(-np.linalg.solve(H, C), dqd, rtol=1e-9,
                               atol=1e-9 * np.abs(dqd).max())


@pytest.mark.parametrize("n, m", [(15, 8), (20, 13), (48, 48), (48, 6), (9, 9), (30, 50)])
def test_the_solve_of_many_right_hand_sides_is_the_solve_of_each_bit_for_bit(n, m):
    """ccdyn_cholesky_solve on m right-hand sides at once (the derivatives' H^-1 K, H^-1 C,
    H^-1 J_act^T: tiles of columns held in registers from m = 8 on) gives each column exactly
    what the solve of that column alone gives, and H^-1 M to rounding."""
    import ctypes
    from ccdyn_gen.backends.c import build
    lib = ctypes.CDLL(str(build.build_c_extension()[1]))
    pointer = ctypes.POINTER(ctypes.c_double)
    lib.ccdyn_cholesky.argtypes = [ctypes.c_int, pointer, pointer]
    lib.ccdyn_cholesky_solve.argtypes = [ctypes.c_int, pointer, pointer, ctypes.c_double,
                                         ctypes.c_int, pointer]
    lib.ccdyn_cholesky_solve.restype = None

    def ptr(a):
        return a.ctypes.data_as(pointer)
    rng = np.random.default_rng(n + m)
    A = rng.normal(size=(n, n))
    H = A @ A.T + n * np.eye(n)
    L, inv_diag = H.copy(), np.empty(n)
    assert lib.ccdyn_cholesky(n, ptr(L), ptr(inv_diag)) == 0
    rhs = rng.normal(size=(n, m))
    for scale in (1.0, -1.0, 0.5):
        many = rhs.copy()
        lib.ccdyn_cholesky_solve(n, ptr(L), ptr(inv_diag), scale, m, ptr(many))
        for c in range(m):
            one = np.ascontiguousarray(rhs[:, c])
            lib.ccdyn_cholesky_solve(n, ptr(L), ptr(inv_diag), scale, 1, ptr(one))
            assert np.array_equal(many[:, c], one), (scale, c)
        np.testing.assert_allclose(many, scale * np.linalg.solve(H, rhs), rtol=1e-12,
                                   atol=1e-14)


def _left_looking_cholesky(H):
    """The factor of ccdyn_internal.h's cholesky, in its operations and their order (Python
    floats are IEEE doubles): each entry's products subtracted in the order k = 0, 1, ...,
    then scaled by 1 / L[j][j]."""
    import math
    n = H.shape[0]
    L = [[float(v) for v in row] for row in H]
    inv = [0.0] * n
    for j in range(n):
        d = L[j][j]
        for k in range(j):
            d -= L[j][k] * L[j][k]
        d = math.sqrt(d)
        L[j][j] = d
        inv[j] = 1.0 / d
        for i in range(j + 1, n):
            s = L[i][j]
            for k in range(j):
                s -= L[i][k] * L[j][k]
            L[i][j] = s * inv[j]
    return np.tril(np.array(L)), np.array(inv)


@pytest.mark.parametrize("n", [12, 13, 16, 48, 51])
def test_the_cholesky_factor_is_the_left_looking_sums_bit_for_bit(n):
    """ccdyn_cholesky (unrolled for n = 3, 6, 9, 12; four rows at a time) gives the lower factor
    and 1 / diag bit for bit as the plain left-looking sums, and says CCDYN_ERR_NOT_PD for an
    indefinite matrix."""
    import ctypes
    from ccdyn_gen.backends.c import build
    lib = ctypes.CDLL(str(build.build_c_extension()[1]))
    pointer = ctypes.POINTER(ctypes.c_double)
    lib.ccdyn_cholesky.argtypes = [ctypes.c_int, pointer, pointer]

    def ptr(a):
        return a.ctypes.data_as(pointer)
    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n))
    H = A @ A.T + n * np.eye(n)
    L, inv_diag = H.copy(), np.empty(n)
    assert lib.ccdyn_cholesky(n, ptr(L), ptr(inv_diag)) == 0
    want, want_inv = _left_looking_cholesky(H)
    assert np.array_equal(np.tril(L), want)
    assert np.array_equal(inv_diag, want_inv)
    np.testing.assert_allclose(want @ want.T, H, rtol=1e-13, atol=1e-12)
    indefinite = H - (np.linalg.eigvalsh(H)[n // 2]) * np.eye(n)   # half its eigenvalues < 0
    assert lib.ccdyn_cholesky(n, ptr(indefinite), ptr(inv_diag)) == -3   # CCDYN_ERR_NOT_PD


def _derivatives_at_build_level(robot, level, seed):
    """Every derivative matrix (forward with the wrench derivative, inverse) of robot at a
    random state with a tip wrench and a moving base, first with
    ccdyn_use_baseline_builds(level) in the C library module the robot loaded, then with the
    default (0): (those matrices, these)."""
    import ctypes
    from ccdyn_gen.backends.c import build
    lib = ctypes.CDLL(str(build.build_c_extension()[1]))
    N = robot.n_segments
    rng = np.random.default_rng(seed)
    q = robot.state_from_curvature(kappa=rng.uniform(0.5, 3.0, N), phi=rng.uniform(-3, 3, N))
    qd, tau = 0.3 * rng.normal(size=robot.n_dof), 0.05 * rng.normal(size=robot.n_actuators)
    loads = dict(tip_wrench=[0.1, -0.2, 0.05, 0.01, 0.0, -0.02],
                 base_motion=[0.1, 0.0, -0.2, 0.3, 0.1, 0.0, 0.2, -0.1, 0.4])

    def everything():
        fd = robot.forward_dynamics_derivatives(q, qd, tau, wrench_derivative=True, **loads)
        idd = robot.inverse_dynamics_derivatives(q, qd, 0.1 * qd, **loads)
        return [np.array(m) for m in (*fd, *idd)]
    try:
        lib.ccdyn_use_baseline_builds(level)
        forced = everything()
    finally:
        lib.ccdyn_use_baseline_builds(0)
    return forced, everything()


@pytest.mark.parametrize("chart", CHARTS)
def test_the_baseline_and_avx2_builds_give_the_same_bits(chart):
    """The derivatives' tangent pass, tiled solves and H assembly are built twice on x86-64
    (baseline and AVX2, ccdyn_internal.h's CCDYN_AVX2_DISPATCH); the CPU picks. Forced to the
    baseline builds, every matrix is bit for bit what this CPU's choice gives (with a payload,
    a tip wrench and a moving base, which every part of the pass reads), so a result does not
    depend on the CPU it ran on."""
    robot = Robot.paper(8, backend="c", coordinates=chart, tip_mass=0.05)
    baseline, chosen = _derivatives_at_build_level(robot, 1, 3)
    for a, b in zip(baseline, chosen):
        assert np.all(np.isfinite(a)) and np.array_equal(a, b)


@pytest.mark.parametrize("chart", CHARTS)
def test_the_kernels_on_vectors_of_segments_are_the_scalar_kernels_bit_for_bit(chart):
    """ccdyn_forward_d_lanes (the derivative pass's forward_d for up to 4 segments at once, on
    the generated copies of ccdyn_kernels_lanes.h, where the CPU has AVX2) gives every
    instance exactly the scalar kernel's 180 outputs, for 1 to 4 instances at random
    inputs."""
    import ctypes
    from ccdyn_gen.backends.c import build
    lib = ctypes.CDLL(str(build.build_c_extension()[1]))
    pointer = ctypes.POINTER(ctypes.c_double)
    scalar = getattr(lib, {"paper": "ccdyn_segment_forward_derivatives",
                           "bending": "ccdyn_bending_segment_forward_derivatives"}[chart])
    integrals = {"paper": 45, "bending": 41}[chart]
    sizes = [3, 3, 3, 9, integrals, integrals, 1]
    rng = np.random.default_rng(11)
    for count in (1, 2, 3, 4):
        inputs = [[rng.uniform(-1, 1, size) for size in sizes] for _ in range(count)]
        for inp in inputs:
            inp[0][1] = abs(inp[0][1]) + 0.5   # the paper chart's r > 0
            inp[6][0] = 0.3
        want = []
        for inp in inputs:
            o = np.zeros(180)
            outs = [o[a:b] for a, b in ((0, 9), (9, 36), (36, 63), (63, 90), (90, 99),
                                        (99, 126), (126, 153), (153, 180))]
            scalar(*[x.ctypes.data_as(pointer) for x in inp],
                   *[x.ctypes.data_as(pointer) for x in outs])
            want.append(o)
        args = (pointer * (7 * 4))(*[x.ctypes.data_as(pointer) for inp in inputs for x in inp])
        got = [np.full(180, np.nan) for _ in range(count)]
        out = (pointer * 4)(*[g.ctypes.data_as(pointer) for g in got])
        lib.ccdyn_forward_d_lanes.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_void_p,
                                              ctypes.c_void_p]
        if lib.ccdyn_forward_d_lanes(CHARTS.index(chart), count, args, out) == 0:
            pytest.skip("no kernels on vectors in this build (they need AVX2)")
        for g, w in zip(got, want):
            assert np.all(np.isfinite(w)) and np.array_equal(g, w), count
    lib.ccdyn_use_baseline_builds(2)   # the scalar kernels' pass: none on vectors
    try:
        assert lib.ccdyn_forward_d_lanes(CHARTS.index(chart), 1, args, out) == 0
    finally:
        lib.ccdyn_use_baseline_builds(0)


@pytest.mark.parametrize("N, chart, slices", [(5, "bending", "none"), (6, "paper", "disk"),
                                              (3, "bending", "disk"), (9, "paper", "none")])
def test_the_pass_on_vectors_of_segments_is_the_scalar_pass_bit_for_bit(N, chart, slices):
    """The derivative pass with its per-segment kernel on vectors of segments (where the CPU
    has AVX2) against the same pass one segment at a time (ccdyn_use_baseline_builds(2), as on
    a CPU without), at N not a multiple of the 4 lanes, with a payload, a tip wrench and a
    moving base: every matrix bit for bit (so the derivatives do not depend on the CPU)."""
    robot = Robot.paper(N, backend="c", coordinates=chart, tip_mass=0.05, slice_inertia=slices)
    scalar, vectors = _derivatives_at_build_level(robot, 2, N)
    for a, b in zip(vectors, scalar):
        assert np.all(np.isfinite(a)) and np.array_equal(a, b)


DISK_CASES = [(N, chart, mm) for chart in CHARTS for mm in MASS_MODELS for N in (1, 3)]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("N, chart, mass_model", DISK_CASES)
def test_derivatives_with_rotating_slices(N, chart, mass_model, backend):
    """slice_inertia="disk": the disks' own derivative kernels (derive/derivatives.py), with a
    tip wrench, a moving base and a payload, against differences of the verified dynamics
    (tests/test_slice_inertia.py holds those against the reference); and the disks' share is
    not small: the derivatives without it miss by far more than the tolerance."""
    rng = np.random.default_rng([N, len(chart), len(mass_model), 31])
    robot = make_robot(N, chart, mass_model, "isotropic", backend, slice_inertia="disk",
                       tip_mass=0.05, tip_offset=(0.01, -0.02, 0.03))
    q, qd, tau = random_state(robot, rng)
    w, b = random_loads(rng)
    check_with_loads(robot, q, qd, tau, w, b)
    check_inverse_dynamics(robot, q, qd, robot.forward_dynamics(q, qd, tau))
    check_forward_dynamics(robot, q, qd, tau)
    plain = robot.with_options(slice_inertia="none")
    hq, _ = steps(robot, q)
    fd = fd_jacobian(lambda X: robot.forward_dynamics(X, qd, tau), q, hq)
    assert column_errors(plain.forward_dynamics_derivatives(q, qd, tau)[0], *fd).max() > 1e3 * TOL


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("theta", [0.0, 1e-4])
def test_derivatives_with_rotating_slices_at_and_near_straight(theta, backend):
    rng = np.random.default_rng(37)
    robot = make_robot(2, "bending", "consistent", "isotropic", backend, slice_inertia="disk",
                       tip_mass=0.03)
    q, qd, tau = random_state(robot, rng, theta)
    check_with_loads(robot, q, qd, tau, *random_loads(rng))


def test_c_and_numpy_agree_with_rotating_slices():
    rng = np.random.default_rng(41)
    for chart in CHARTS:
        rc = make_robot(3, chart, "paper", "isotropic", "c", slice_inertia="disk",
                        tip_mass=0.02, tip_offset=(0.01, 0, 0))
        assert_backends_agree(rc, rng, chart)


@pytest.mark.parametrize("N", [6, 8, 16])
def test_the_forward_dynamics_derivatives_solve_with_the_mass_matrix_at_larger_N(N):
    """The solves of many right-hand sides (tiles of 16 and 8 columns and the rest) and the
    Cholesky factor's four-row blocks (n >= 5) at sizes the finite-difference checks above
    (N <= 4) do not reach: H dqdd/dqd = -dtau/dqd and H dqdd/dq = -(dtau/dq - d(J^T tau)/dq)
    at qdd = FD, and H dqdd/dtau = J_act^T, with H, dtau/dq, dtau/dqd from the inverse
    dynamics' derivatives, to rounding."""
    rng = np.random.default_rng(100 + N)
    for chart in CHARTS:
        robot = make_robot(N, chart, "consistent", "paper", "c")
        q, qd, tau = random_state(robot, rng)
        dq, dqd, dtau = robot.forward_dynamics_derivatives(q, qd, tau)
        qdd = robot.forward_dynamics(q, qd, tau, method="cholesky")
        idq, idqd, H = robot.inverse_dynamics_derivatives(q, qd, qdd)
        J = robot.actuator_jacobian(q)
        h = 1e-6 * np.maximum(np.abs(q), 1.0)   # d(J^T tau)/dq by central differences
        dact = np.stack([(robot.actuator_jacobian(q + h[k] * e).T @ tau
                          - robot.actuator_jacobian(q - h[k] * e).T @ tau) / (2 * h[k])
                         for k, e in enumerate(np.eye(q.size))], axis=-1)
        scale = np.abs(H).max()
        np.testing.assert_allclose(H @ dtau, J.T, atol=1e-10 * np.abs(J).max())
        np.testing.assert_allclose(H @ dqd, -idqd, atol=1e-10 * scale * np.abs(dqd).max())
        np.testing.assert_allclose(H @ dq, dact - idq,
                                   atol=1e-6 * np.abs(idq).max() + 1e-10 * scale * np.abs(dq).max())


@pytest.mark.slow  # compiles the C harness (at -O0)
def test_derivatives_harness_times_every_function_or_only_the_one_named():
    """bench_derivatives_harness (python -m ccdyn_gen.bench.derivatives' C columns): every
    function and the three ratios, or with a fifth argument only that function (for a
    profiler), and a clear refusal of a name it does not know."""
    import subprocess
    from ccdyn_gen.bench import derivatives as bench, harness
    names = {"inverse_dynamics", "generalized_forces", "inverse_dynamics_derivatives",
             "forward_dynamics", "forward_dynamics_derivatives"}
    with harness.quick_compile():
        every = bench.c_from_c([2], calls=3, rounds=3, chart=1)[2]
        only = harness.run_harness(bench.HARNESS, [[2, 3, 3, 1, "forward_dynamics"]], "x")[0]
        exe = harness._executable("cc", bench.HARNESS)   # the one just built (cached)
    assert set(every) == names | {"ratio:inverse_dynamics_derivatives/inverse_dynamics",
                                  "ratio:inverse_dynamics_derivatives/generalized_forces",
                                  "ratio:forward_dynamics_derivatives/forward_dynamics"}
    assert all(np.isfinite(v) and v > 0 for v in every.values())
    assert list(only) == ["forward_dynamics"] and only["forward_dynamics"] > 0
    refused = subprocess.run([str(exe), "2", "3", "3", "1", "mass_matrix"],
                             capture_output=True, text=True)
    assert refused.returncode == 2 and "no function mass_matrix" in refused.stderr
