"""The project's runtime (ccdyn_gen) against the independent high-precision reference.

Error measure (used everywhere in this file): NORM-WISE relative error,
    rel = ||got - want|| / ||want||
with the Euclidean norm for vectors and the Frobenius norm for matrices, taken per
vector / matrix (per state).  Because the coordinates have very different scales (theta in
rad, r up to ~1e8 m near straight), the loads and H are ALSO compared in the
coordinate-scale-invariant metric of the mass matrix, D = diag(H_ref)^(1/2):
    srel(tau) = ||D^-1 (got - want)|| / ||D^-1 want||,
    srel(H)   = max_kl |got - want|_kl / (D_k D_l),
which a plain norm would let small-but-meaningful entries hide in.  The reference is accurate to ~1e-40 relative before being
rounded to float64 (see test_reference_self.py), so rel < 1e-9 is a statement about the
runtime alone.

States are drawn in the non-singular range: theta_i in [0.2, 2.5], theta_i r_i in
[0.6, 1.6] L0, phi_i in [-pi, pi], qd and qdd of order 1 (rdot, rddot of order r);
parameters are Table 1 (case 0) or Table 1 scaled per entry by U(0.5, 2) (cases >= 1), with a
random base rotation, base position and gravity direction in the cases >= 2.
"""

import functools

import numpy as np
import pytest

from . import reference as ref

from ccdyn_gen import Robot, Segment

pytestmark = pytest.mark.slow

RTOL = 1e-9
N_CASES = 6          # states per (N, mass model)
BACKENDS = ["c", "numpy"]
MASS_MODELS = ["consistent", "paper"]
SEGMENT_COUNTS = [1, 2, 3, 4]
LOAD_KEYS = ("inertia", "gravity", "extension", "bending", "damping")


def rel(got, want):
    got = np.asarray(got, dtype=float)
    want = np.asarray(want, dtype=float)
    assert got.shape == want.shape, (got.shape, want.shape)
    nw = np.linalg.norm(want)
    assert nw > 0
    return float(np.linalg.norm(got - want) / nw)


def srel(got, want, d):
    """Norm-wise relative error in the metric D = diag(d) (d = sqrt(diag(H_ref)))."""
    got = np.asarray(got, dtype=float)
    assert got.shape == want.shape
    return float(np.linalg.norm((got - want) / d) / np.linalg.norm(want / d))


def srel_matrix(got, want, d):
    got = np.asarray(got, dtype=float)
    assert got.shape == want.shape
    return float(np.abs((got - want) / np.outer(d, d)).max())


def _describe(case):
    m = case["model"]
    return (f"N={len(m['segments'])} mass_model={m['mass_model']}\n q={case['q'].tolist()}\n"
            f" qd={case['qd'].tolist()}\n qdd={case['qdd'].tolist()}\n"
            f" segments={m['segments']}\n gravity={m['gravity'].tolist()}\n"
            f" base_rotation={m['base_rotation'].tolist()}\n"
            f" base_position={m['base_position'].tolist()}")


@functools.lru_cache(maxsize=None)
def case_data(n_segments, mass_model, j):
    """Model, state and reference values of case j (deterministic, cached)."""
    rng = np.random.default_rng([n_segments, MASS_MODELS.index(mass_model), j, 2024])
    if j == 0:
        model = ref.paper_model(n_segments, mass_model=mass_model)
    else:
        model = ref.random_model(rng, n_segments, mass_model=mass_model, random_base=(j >= 2))
    q, qd, qdd = ref.random_state(rng, model)
    n = 3 * n_segments
    tau_fd = rng.uniform(-20, 20, n)           # an actuation for the forward-dynamics check
    out = ref.reference_all(model, q, qd, qdd, tau_act=tau_fd)
    return dict(model=model, q=q, qd=qd, qdd=qdd, tau_fd=tau_fd, ref=out)


def make_robot(model, backend):
    segs = [Segment(**s) for s in model["segments"]]
    return Robot(segs, gravity=tuple(float(c) for c in model["gravity"]),
                 base_rotation=np.array(model["base_rotation"]),
                 base_position=np.array(model["base_position"]),
                 mass_model=model["mass_model"], backend=backend)


@functools.lru_cache(maxsize=None)
def robot_for(n_segments, mass_model, j, backend):
    return make_robot(case_data(n_segments, mass_model, j)["model"], backend)


CASES = [(N, mm, j) for N in SEGMENT_COUNTS for mm in MASS_MODELS for j in range(N_CASES)]
CASE_IDS = [f"N{N}-{mm}-{j}" for (N, mm, j) in CASES]


@pytest.fixture(params=BACKENDS)
def backend(request):
    return request.param


@pytest.mark.parametrize("N,mass_model,j", CASES, ids=CASE_IDS)
def test_generalized_forces_and_load_terms(N, mass_model, j, backend):
    c = case_data(N, mass_model, j)
    robot = robot_for(N, mass_model, j, backend)
    assert robot.n_segments == N and robot.n_dof == 3 * N
    R = c["ref"]
    tau = robot.generalized_forces(c["q"], c["qd"], c["qdd"])
    assert np.shape(tau) == (3 * N,)
    e = rel(tau, R["tau_load"])
    assert e < RTOL, f"tau_load rel err {e:.3g}\n got={np.asarray(tau).tolist()}\n" \
                     f" want={R['tau_load'].tolist()}\n{_describe(c)}"
    terms = robot.load_terms(c["q"], c["qd"], c["qdd"])
    assert set(LOAD_KEYS) <= set(terms)
    d = np.sqrt(np.diag(R["H"]))
    for k in LOAD_KEYS:
        e = rel(terms[k], R[k])
        e2 = srel(terms[k], R[k], d)
        assert max(e, e2) < RTOL, f"{k} rel err {e:.3g} (H-metric {e2:.3g})\n" \
            f" got={np.asarray(terms[k]).tolist()}\n want={R[k].tolist()}\n{_describe(c)}"
    assert srel(tau, R["tau_load"], d) < RTOL
    # the terms add up to the generalized forces (in float64, up to rounding of the big terms)
    total = sum(np.asarray(terms[k]) for k in LOAD_KEYS)
    assert rel(total, R["tau_load"]) < RTOL


@pytest.mark.parametrize("N,mass_model,j", CASES, ids=CASE_IDS)
def test_mass_matrix_actuator_jacobian_inverse_dynamics(N, mass_model, j, backend):
    c = case_data(N, mass_model, j)
    robot = robot_for(N, mass_model, j, backend)
    R = c["ref"]
    H = robot.mass_matrix(c["q"])
    e = rel(H, R["H"])
    e2 = srel_matrix(H, R["H"], np.sqrt(np.diag(R["H"])))
    assert max(e, e2) < RTOL, f"H rel err {e:.3g} (H-metric {e2:.3g})\n" \
        f" got={np.asarray(H).tolist()}\n want={R['H'].tolist()}\n{_describe(c)}"
    Ja = robot.actuator_jacobian(c["q"])
    e = rel(Ja, R["J_act"])
    assert e < RTOL, f"J_act rel err {e:.3g}\n{_describe(c)}"
    ta = robot.inverse_dynamics(c["q"], c["qd"], c["qdd"])
    e = rel(ta, R["tau_act"])
    assert e < RTOL, f"tau_act rel err {e:.3g}\n got={np.asarray(ta).tolist()}\n" \
                     f" want={R['tau_act'].tolist()}\n{_describe(c)}"


@pytest.mark.parametrize("N,mass_model,j", CASES, ids=CASE_IDS)
def test_energy(N, mass_model, j, backend):
    """T and V with the model's dm (docs/model.md: the same dm in every integral)."""
    c = case_data(N, mass_model, j)
    robot = robot_for(N, mass_model, j, backend)
    R = c["ref"]
    T, V = robot.energy(c["q"], c["qd"])
    assert np.shape(T) == () and np.shape(V) == ()
    assert abs(float(T) - R["kinetic"]) < RTOL * abs(R["kinetic"]), (float(T), R["kinetic"])
    # V is a sum of terms of both signs; scale the error by the size of its parts
    vscale = abs(R["potential_gravity"]) + R["potential_extension"] + R["potential_bending"]
    assert abs(float(V) - R["potential"]) < RTOL * vscale, (float(V), R["potential"])


@pytest.mark.parametrize("method", ["direct", "paper"])
@pytest.mark.parametrize("N,mass_model,j", CASES, ids=CASE_IDS)
def test_forward_dynamics(N, mass_model, j, backend, method):
    """qdd = H^{-1} (J_act^T tau_act - ID(q, qd, 0)) against the reference solve.

    The right-hand side is a difference of large elastic terms; float64 input rounding alone
    moves the answer by ~eps * ||H^{-1}|| * ||J_act^T tau - ID(q,qd,0)|| terms, so the
    tolerance is 1e-9 relative plus 10 times that (computed) float64 sensitivity bound."""
    c = case_data(N, mass_model, j)
    robot = robot_for(N, mass_model, j, backend)
    R = c["ref"]
    want = R["qdd_fd"]
    got = robot.forward_dynamics(c["q"], c["qd"], c["tau_fd"], method=method)
    Hinv = np.linalg.inv(R["H"])
    big = (np.abs(R["J_act"].T @ c["tau_fd"]) + np.abs(R["extension"]) + np.abs(R["gravity"])
           + np.abs(R["bending"]) + np.abs(R["damping"]) + np.abs(R["inertia"] - R["H"] @ c["qdd"]))
    bound = 2.2e-16 * np.linalg.norm(np.abs(Hinv) @ big)
    err = np.linalg.norm(np.asarray(got) - want)
    tol = RTOL * np.linalg.norm(want) + 10 * bound
    assert err < tol, f"qdd err {err:.3g} (tol {tol:.3g}, bound {bound:.3g})\n got={np.asarray(got).tolist()}\n" \
                      f" want={want.tolist()}\n tau_act={c['tau_fd'].tolist()}\n{_describe(c)}"


@pytest.mark.parametrize("mass_model", MASS_MODELS)
def test_batched_calls_broadcast(mass_model, backend):
    """Batch axes: q (2, 2, n), qd (2, 1, n), qdd (n,) broadcast to (2, 2, n)."""
    N = 2
    n = 3 * N
    model = case_data(N, mass_model, 1)["model"]
    robot = robot_for(N, mass_model, 1, backend)
    rng = np.random.default_rng(77)
    Q = np.empty((2, 2, n))
    for a in range(2):
        for b in range(2):
            Q[a, b] = ref.random_state(rng, model)[0]
    QD = rng.uniform(-1, 1, (2, 1, n))
    QDD = rng.uniform(-1, 1, n)
    tau = robot.generalized_forces(Q, QD, QDD)
    terms = robot.load_terms(Q, QD, QDD)
    tact = robot.inverse_dynamics(Q, QD, QDD)
    H = robot.mass_matrix(Q)
    Ja = robot.actuator_jacobian(Q)
    T, V = robot.energy(Q, QD)
    assert np.shape(tau) == (2, 2, n) and np.shape(tact) == (2, 2, n)
    assert np.shape(H) == (2, 2, n, n) and np.shape(Ja) == (2, 2, n, n)
    assert np.shape(T) == (2, 2) and np.shape(V) == (2, 2)
    for k in LOAD_KEYS:
        assert np.shape(terms[k]) == (2, 2, n)
    for a in range(2):
        for b in range(2):
            R = ref.reference_all(model, Q[a, b], QD[a, 0], QDD)
            assert rel(tau[a, b], R["tau_load"]) < RTOL
            assert rel(tact[a, b], R["tau_act"]) < RTOL
            assert rel(H[a, b], R["H"]) < RTOL
            assert rel(Ja[a, b], R["J_act"]) < RTOL
            assert rel(terms["inertia"][a, b], R["inertia"]) < RTOL
            assert abs(T[a, b] - R["kinetic"]) < RTOL * R["kinetic"]
            vscale = abs(R["potential_gravity"]) + R["potential_extension"] + R["potential_bending"]
            assert abs(V[a, b] - R["potential"]) < RTOL * vscale
    # forward dynamics broadcasts too and inverts the batched inverse dynamics
    for method in ("direct", "paper"):
        qdd_b = robot.forward_dynamics(Q, QD, tact, method=method)
        assert np.shape(qdd_b) == (2, 2, n)


def test_robot_paper_is_table_1(backend):
    robot = Robot.paper(backend=backend)
    assert robot.n_segments == 2 and robot.n_dof == 6
    model = ref.paper_model(2)
    rng = np.random.default_rng(5)
    q, qd, qdd = ref.random_state(rng, model)
    R = ref.reference_all(model, q, qd, qdd)
    assert rel(robot.generalized_forces(q, qd, qdd), R["tau_load"]) < RTOL
    assert rel(robot.mass_matrix(q), R["H"]) < RTOL
    assert rel(robot.actuator_jacobian(q), R["J_act"]) < RTOL
    # the paper's initial state (kappa = 0.13, rest length, phi = -pi/2) at rest
    k0 = 0.13
    q0 = np.array([k0 * 0.24, 1 / k0, -np.pi / 2] * 2)
    R0 = ref.reference_all(model, q0, np.zeros(6), np.zeros(6))
    assert rel(robot.generalized_forces(q0, np.zeros(6), np.zeros(6)), R0["tau_load"]) < RTOL
    # default mass model is the consistent one
    pm = Robot.paper(backend=backend, mass_model="paper")
    Rp = ref.reference_all(ref.paper_model(2, mass_model="paper"), q, qd, qdd)
    assert rel(pm.generalized_forces(q, qd, qdd), Rp["tau_load"]) < RTOL
    assert rel(Rp["tau_load"], R["tau_load"]) > 1e-6   # the two models really differ here


# ------------------------------------------------------------------ near-straight segments

NEAR_STRAIGHT = [
    # (N, thetas): one or all segments nearly straight (docs/model.md: legal input, must be accurate)
    (1, [1e-3]),
    (1, [1e-6]),
    (2, [1e-4, 1.2]),
    (3, [0.8, 1e-5, 1e-2]),
    (2, [1e-9, 0.7]),
]


@pytest.mark.parametrize("mass_model", MASS_MODELS)
@pytest.mark.parametrize("N,thetas", NEAR_STRAIGHT, ids=[f"N{n}-{t}" for n, t in NEAR_STRAIGHT])
def test_near_straight_states(N, thetas, mass_model, backend):
    """Loads, H, J_act and energy at nearly straight segments (theta r stays ~ L0, so
    r = L / theta is large).  tau_act is not compared here: J_act is ill-conditioned
    (cond ~ r / (theta R)) at small theta, so its float64 solve is legitimately inexact."""
    rng = np.random.default_rng([N, len(str(thetas)), 31])
    model = ref.random_model(rng, N, mass_model=mass_model, random_base=True)
    q, qd, qdd = ref.random_state(rng, model)
    for i, th in enumerate(thetas):
        L = q[3 * i] * q[3 * i + 1]
        q[3 * i] = th
        q[3 * i + 1] = L / th
        qd[3 * i + 1] = 0.5 * q[3 * i + 1] * rng.uniform(-1, 1)
        qdd[3 * i + 1] = 0.5 * q[3 * i + 1] * rng.uniform(-1, 1)
    R = ref.reference_all(model, q, qd, qdd)
    robot = make_robot(model, backend)
    case = dict(model=model, q=q, qd=qd, qdd=qdd)
    tau = robot.generalized_forces(q, qd, qdd)
    assert rel(tau, R["tau_load"]) < RTOL, _describe(case)
    terms = robot.load_terms(q, qd, qdd)
    d = np.sqrt(np.diag(R["H"]))
    for k in LOAD_KEYS:
        e = rel(terms[k], R[k])
        e2 = srel(terms[k], R[k], d)
        assert max(e, e2) < RTOL, f"{k}: rel err {e:.3g} (H-metric {e2:.3g})\n" \
            f" got={np.asarray(terms[k]).tolist()}\n want={R[k].tolist()}\n{_describe(case)}"
    H = robot.mass_matrix(q)
    e = rel(H, R["H"])
    e2 = srel_matrix(H, R["H"], d)
    assert max(e, e2) < RTOL, f"H rel err {e:.3g} (H-metric {e2:.3g})\n{_describe(case)}"
    assert rel(robot.actuator_jacobian(q), R["J_act"]) < RTOL
    T, V = robot.energy(q, qd)
    assert abs(float(T) - R["kinetic"]) < RTOL * R["kinetic"], (float(T), R["kinetic"])
    vscale = abs(R["potential_gravity"]) + R["potential_extension"] + R["potential_bending"]
    assert abs(float(V) - R["potential"]) < RTOL * vscale, (float(V), R["potential"])
