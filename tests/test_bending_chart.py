"""The bending-vector chart (docs/model.md): exact at and around straight, against the reference.

Every kernel (load terms, generalized forces, H, J_act, tau_act, energy, forward dynamics) is
compared entry by entry with the independent 20-digit reference (tests/reference.py, built
from slice positions only) at bending angles theta = 0 exactly, 1e-12, 1e-8, 1e-4, 0.1, 1, 3,
N = 1..4, both mass models, both damping models, both backends:
|x - x_ref| <= 1e-9 * (sum of |terms| that make up that entry), the terms of an integral
entry being the integrand's products |J_kj a_j|, |J_kj g_j|, |J_kj J_lj|, ...
Then covariance with the paper chart, and the physics at straight.
"""
import functools

import numpy as np
import pytest
from mpmath import mp, mpf

from ccdyn_gen import Robot, Segment, to_bending, to_paper

from . import reference as ref

TOL = 1e-9
THETAS = [0.0, 1e-12, 1e-8, 1e-4, 0.1, 1.0, 3.0]
MASS_MODELS = ("consistent", "paper")
DAMPING_MODELS = ("paper", "isotropic")
BACKENDS = ("c", "numpy")
LOAD_KEYS = ("inertia", "gravity", "extension", "bending", "damping")
# The reference's digits: 20 (its error ~1e-20, eleven orders below TOL; the float64-rounded
# values are the same as at 30 digits for every case of the grid), and the scales' digits.
REFERENCE_DPS = 20
MAGNITUDE_DPS = 10


def make_robot(model, backend):
    return Robot([Segment(**s) for s in model["segments"]],
                 gravity=tuple(float(c) for c in model["gravity"]),
                 base_rotation=np.array(model["base_rotation"]),
                 base_position=np.array(model["base_position"]),
                 mass_model=model["mass_model"], backend=backend,
                 coordinates=model.get("coordinates", "paper"),
                 damping_model=model.get("damping_model", "paper"))


def _magnitudes(model, q, qd, qdd, dps=MAGNITUDE_DPS):
    """Per entry, the sum of the sizes of the integrand's terms, |J_k(x)| |a(x)| dm and the
    like (norms: the size of a dot product's terms in any frame), for inertia, gravity, H,
    T and V_gvt. These are the tolerances' scales, not values compared: 10 digits are
    plenty (they agree with 30-digit scales to 1e-6 relative or better)."""
    ctx = ref._Ctx(dps)
    n = len(q)
    with mp.workdps(ctx.wp):
        qm, qdm, qddm = ref._to_mp(q), ref._to_mp(qd), ref._to_mp(qdd)
        P, J, V, A = ref._kinematic_data(model, qm, qdm, qddm, ctx)
        dmw = ref._dm_weights(model, qm)
        g = ref._mpvec(model["gravity"])
        inr, gvt = [mpf(0)] * n, [mpf(0)] * n
        H = mp.matrix(n, n)
        T = Vg = mpf(0)
        for i in range(n // 3):
            for m_, w in enumerate(ctx.ws):
                wd = w * dmw[i]
                Jm, a = J[i][m_], A[i][m_]
                norm = lambda v: mp.sqrt(ref._dot(v, v))  # noqa: E731
                Jn = [norm(Jm[k]) for k in range(n)]
                for k in range(n):
                    inr[k] += wd * Jn[k] * norm(a)
                    gvt[k] += wd * Jn[k] * norm(g)
                    for l in range(n):
                        H[k, l] += wd * Jn[k] * Jn[l]
                T += wd * ref._dot(V[i][m_], V[i][m_]) / 2
                Vg += wd * norm(g) * norm(P[i][m_])
        f = lambda v: np.array([float(x) for x in v])  # noqa: E731
        return dict(inertia=f(inr), gravity=f(gvt),
                    H=np.array([[float(H[a, b]) for b in range(n)] for a in range(n)]),
                    kinetic=float(T), potential_gravity=float(Vg))


def _elastic_magnitudes(model, R):
    """Extension: E A (|L| + L0) / L0 on the length entry (a difference of L and L0); the
    others are products, whose size is their value (with a floor of 1e-20 of the term's
    largest entry, for entries that vanish exactly, like the paper damping's L entry at
    straight, where the reference's finite differences leave ~1e-42)."""
    ext = np.abs(R["extension"]).copy()
    for i, s in enumerate(model["segments"]):
        EA_L0 = s["youngs_modulus"] * np.pi * s["radius"] ** 2 / s["rest_length"]
        ext[3 * i + 2] += EA_L0 * 2 * s["rest_length"]
    floor = lambda v: np.abs(v) + 1e-20 * np.abs(v).max()  # noqa: E731
    return dict(extension=ext, bending=floor(R["bending"]), damping=floor(R["damping"]))


CASES = [(N, j) for N in (1, 2, 3, 4) for j in range(len(THETAS))]


@functools.lru_cache(maxsize=None)
def case_data(N, j):
    """Segment i sits at theta = THETAS[(j + i) % 7]: every angle of the grid on every
    segment position; the mass and damping models alternate over the cases."""
    rng = np.random.default_rng([N, j, 808])
    model = ref.random_model(rng, N, mass_model=MASS_MODELS[(N + j) % 2], random_base=j % 2 == 1)
    model = ref.copy_model(model, coordinates="bending",
                           damping_model=DAMPING_MODELS[(N + j // 2) % 2])
    thetas = [THETAS[(j + i) % len(THETAS)] for i in range(N)]
    q, qd, qdd = ref.random_state(rng, model, thetas=thetas)
    tau = rng.uniform(-20, 20, 3 * N)
    R = ref.reference_all(model, q, qd, qdd, tau_act=tau, dps=REFERENCE_DPS)
    mags = {**_magnitudes(model, q, qd, qdd), **_elastic_magnitudes(model, R)}
    return model, q, qd, qdd, tau, R, mags


def _check(name, got, want, terms):
    got, want, terms = np.asarray(got), np.asarray(want), np.asarray(terms)
    assert got.shape == want.shape, (name, got.shape, want.shape)
    excess = np.abs(got - want) - TOL * terms
    worst = np.unravel_index(np.argmax(excess), excess.shape) if excess.ndim else ()
    assert np.all(excess <= 0) and np.all(np.isfinite(got)), (
        f"{name}{list(worst)}: got {got[worst]!r}, reference {want[worst]!r}, terms "
        f"{terms[worst]!r}, error/terms {abs(got[worst] - want[worst]) / terms[worst]:.3g}")


# both backends of a case on one worker, so that its reference is computed once per run
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("N,j", [
    pytest.param(N, j, marks=[pytest.mark.xdist_group(f"bending-{N}-{j}")]
                 + ([pytest.mark.slow] if N > 2 else []),   # N = 3, 4: 1 to 3 s each
                 id=f"N{N}-theta{THETAS[j]:g}")
    for N, j in CASES])
def test_every_kernel_against_the_reference(N, j, backend):
    model, q, qd, qdd, tau, R, mags = case_data(N, j)
    robot = make_robot(model, backend)
    terms = robot.load_terms(q, qd, qdd)
    for k in LOAD_KEYS:
        _check(k, terms[k], R[k], mags[k])
    total = sum(mags[k] for k in LOAD_KEYS)
    _check("tau_load", robot.generalized_forces(q, qd, qdd), R["tau_load"], total)
    _check("H", robot.mass_matrix(q), R["H"], mags["H"])
    _check("J_act", robot.actuator_jacobian(q), R["J_act"], np.abs(R["J_act"]) + 1e-300)
    Jinv_t = np.abs(np.linalg.inv(R["J_act"].T))
    _check("tau_act", robot.inverse_dynamics(q, qd, qdd), R["tau_act"], Jinv_t @ total)
    T, V = robot.energy(q, qd)
    _check("kinetic", T, R["kinetic"], mags["kinetic"])
    vscale = mags["potential_gravity"] + R["potential_extension"] + R["potential_bending"]
    _check("potential", V, R["potential"], vscale)
    # forward dynamics: 1e-9 of the size of the answer plus the float64 sensitivity of the solve
    got = robot.forward_dynamics(q, qd, tau)
    want = R["qdd_fd"]
    big = np.abs(R["J_act"].T @ tau) + total
    bound = 2.2e-16 * np.linalg.norm(np.abs(np.linalg.inv(R["H"])) @ big)
    assert np.linalg.norm(got - want) <= TOL * np.linalg.norm(want) + 10 * bound


@pytest.mark.parametrize("backend", BACKENDS)
def test_batches_mix_straight_and_bent_states(backend):
    """Series and closed-form branches in one batch, broadcast against qd and qdd."""
    model, q, qd, qdd, tau, R, mags = case_data(2, 3)
    robot = make_robot(model, backend)
    other = case_data(2, 0)
    Q = np.stack([q, other[1]])
    got = robot.generalized_forces(Q, qd, qdd)
    _check("batch tau_load 0", got[0], R["tau_load"], sum(mags[k] for k in LOAD_KEYS))
    assert np.array_equal(got[1], robot.generalized_forces(other[1], qd, qdd))
    H = robot.mass_matrix(Q)
    assert np.array_equal(H[0], robot.mass_matrix(q))


# ------------------------------------------------------------------ covariance with the paper chart

def _chart_jacobian(u):
    """J = dq/du and dJ/dt-free pieces from the reference (mpmath-accurate)."""
    return ref.reference_chart_jacobian(u)


@pytest.mark.parametrize("damping_model", DAMPING_MODELS)
@pytest.mark.parametrize("mass_model", MASS_MODELS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_covariance_with_the_paper_chart(backend, mass_model, damping_model):
    """H_u = J^T H_q J and tau_u(u, ud, udd) = J^T tau_q(q, qd, qdd), J = dq/du, at generic
    states (qd = J ud, qdd = J udd + Jdot ud), kernel against kernel."""
    rng = np.random.default_rng([7, MASS_MODELS.index(mass_model),
                                 DAMPING_MODELS.index(damping_model)])
    model = ref.random_model(rng, 3, mass_model=mass_model, random_base=True)
    model = ref.copy_model(model, damping_model=damping_model)
    paper = make_robot(model, backend)
    bending = paper.with_options(coordinates="bending")
    q, qd, qdd = ref.random_state(rng, model)
    u, ud, udd = ref.to_bending(q, qd, qdd)
    J = _chart_jacobian(u)
    Hq, Hu = paper.mass_matrix(q), bending.mass_matrix(u)
    assert np.abs(J.T @ Hq @ J - Hu).max() <= 1e-12 * np.abs(Hu).max()
    tq = paper.generalized_forces(q, qd, qdd)
    tu = bending.generalized_forces(u, ud, udd)
    assert np.abs(J.T @ tq - tu).max() <= 1e-11 * np.abs(J.T) @ np.abs(tq) @ np.ones(9) / 9 + 1e-12
    for name in LOAD_KEYS:
        a = J.T @ paper.load_terms(q, qd, qdd)[name]
        b = bending.load_terms(u, ud, udd)[name]
        assert np.abs(a - b).max() <= 1e-10 * (np.abs(a).max() + 1e-12), name
    for x, y in zip(paper.energy(q, qd), bending.energy(u, ud)):
        assert abs(x - y) <= 1e-12 * (abs(x) + 1.0)


def test_conversions_round_trip_and_reject_straight():
    rng = np.random.default_rng(3)
    model = ref.paper_model(3)
    q, qd, _ = ref.random_state(rng, model)
    u, ud = to_bending(q, qd)
    q2, qd2 = to_paper(u, ud)
    assert np.allclose(q2, q, rtol=1e-14, atol=1e-14) and np.allclose(qd2, qd, rtol=1e-12)
    want_u, want_ud = ref.to_bending(q, qd)
    assert np.allclose(u, want_u, rtol=1e-14) and np.allclose(ud, want_ud, rtol=1e-13, atol=1e-15)
    batch = to_bending(np.stack([q, q]))
    assert batch.shape == (2, 9) and np.array_equal(batch[1], u)
    u[3:5] = 0.0
    with pytest.raises(ValueError, match="segment 2 is straight"):
        to_paper(u)
    with pytest.raises(ValueError, match="L_1"):
        to_paper(np.array([0.1, 0.2, -1.0]))
    with pytest.raises(ValueError, match="theta_1"):
        to_bending(np.array([-0.1, 0.2, 1.0]))


# ------------------------------------------------------------------ straight: the done-when checks

@pytest.mark.parametrize("backend", BACKENDS)
def test_straight_paper_robot(backend):
    """At exactly straight: H finite, SPD, scaled condition number < 100; J_act constant and
    equal to its closed form; inverse dynamics finite with no warning; FD(ID) round trip."""
    import warnings
    robot = Robot.paper(backend=backend, coordinates="bending")
    u = robot.state_from_curvature(0.0, 0.0)
    assert np.array_equal(u, [0, 0, 0.24, 0, 0, 0.24])
    H = robot.mass_matrix(u)
    assert np.all(np.isfinite(H)) and np.array_equal(H, H.T)
    assert np.linalg.eigvalsh(H).min() > 0
    assert robot.mass_matrix_condition(u) < 100
    one = Robot.paper(1, backend=backend, coordinates="bending")
    M, L = 0.255, 0.24
    assert np.allclose(one.mass_matrix(u[:3]), np.diag([M * L * L / 20, M * L * L / 20, M / 3]),
                       rtol=1e-14, atol=1e-18)
    R = 0.0325
    b = 2 * np.pi * np.arange(1, 4) / 3 - np.pi / 6
    block = np.column_stack([-R * np.cos(b), -R * np.sin(b), np.ones(3)])
    rng = np.random.default_rng(1)
    for state in (u, u + rng.normal(scale=0.3, size=6) * np.tile([1, 1, 0.1], 2)):
        Ja = robot.actuator_jacobian(state)
        assert np.allclose(Ja[:3, :3], block, rtol=1e-15) and np.allclose(Ja[3:, 3:], block)
        assert np.all(Ja[:3, 3:] == 0) and np.all(Ja[3:, :3] == 0)
    qd, qdd = rng.normal(size=6), rng.normal(size=6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tau = robot.inverse_dynamics(u, qd, qdd)
        assert np.all(np.isfinite(tau))
        back = robot.forward_dynamics(u, qd, tau)
    assert np.allclose(back, qdd, rtol=1e-9, atol=1e-9)


def test_paper_chart_condition_grows_bending_chart_does_not():
    paper = Robot.paper(backend="numpy")
    bending = paper.with_options(coordinates="bending")
    """Jacobi-scaled condition numbers: paper chart ~ 2.3e2 / theta^2, bending chart ~ 15."""
    for theta in (0.1, 1e-3):
        q = paper.state_from_curvature(theta / 0.24, 0.3)
        assert paper.mass_matrix_condition(q) > 1e2 / theta ** 2
        assert bending.mass_matrix_condition(to_bending(q)) < 100
    assert bending.mass_matrix_condition(bending.state_from_curvature(0.0, 0.0)) < 100


@pytest.mark.parametrize("backend", BACKENDS)
def test_bending_chart_validation(backend):
    robot = Robot.paper(backend=backend, coordinates="bending")
    with pytest.raises(ValueError, match=r"L_2 = q\[\.\.\., 5\] must be > 0"):
        robot.mass_matrix([0.1, 0.0, 0.24, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="must be finite"):
        robot.generalized_forces([np.nan, 0, 0.24] * 2, [0] * 6, [0] * 6)
    with pytest.raises(ValueError, match=r"\(tx, ty, L\)"):
        robot.mass_matrix([0.0, 0.0, 0.24])
    with pytest.raises(ValueError, match="coordinates must be one of"):
        Robot.paper(coordinates="curvature")
    with pytest.raises(ValueError, match="damping_model must be one of"):
        Robot.paper(damping_model="viscous")
    with pytest.raises(ValueError, match="coordinates='bending'"):
        Robot.paper().state_from_curvature(0.0, 0.0)
    assert robot.with_options(damping_model="isotropic").coordinates == "bending"


# ------------------------------------------------------------------ physics through straight

def _energy(robot, y):
    n = robot.n_dof
    T, V = robot.energy(y[:n].T, y[n:].T)
    return np.asarray(T) + np.asarray(V), np.asarray(T)


@pytest.mark.slow
def test_energy_is_conserved_through_repeated_straight_crossings():
    """Undamped, unactuated paper robot released from the paper's free-fall state: the
    second segment passes through exactly straight (the motion is planar, tx = 0, so ty
    crosses 0) again and again; T + V stays constant to the solver tolerance."""
    from scipy.integrate import solve_ivp
    seg = Segment.paper(damping=0.0)
    robot = Robot([seg, seg], backend="c", coordinates="bending")
    u0 = robot.state_from_curvature(0.13, -np.pi / 2)
    n = robot.n_dof
    zero = np.zeros(n)

    def rhs(t, y):
        return np.concatenate([y[n:], robot.forward_dynamics(y[:n], y[n:], zero)])
    t_end = 0.2
    sol = solve_ivp(rhs, (0.0, t_end), np.concatenate([u0, zero]), method="DOP853", rtol=1e-10,
                    atol=1e-12, t_eval=np.linspace(0.0, t_end, 2001))
    assert sol.success, sol.message
    ty2 = sol.y[4]
    crossings = int(np.sum(np.sign(ty2[1:]) != np.sign(ty2[:-1])))
    assert crossings >= 4, crossings
    assert np.abs(sol.y[0]).max() < 1e-12 and np.abs(sol.y[3]).max() < 1e-12   # planar
    E, T = _energy(robot, sol.y)
    drift = np.abs(E - E[0]).max() / T.max()
    print(f"\nstraight crossings {crossings}, energy drift / max T = {drift:.2e}")
    assert drift < 1e-6


def _energy_rate(robot, q, qd, qdd, rel_step=2e-3):
    """dE/dt along q + qd s + qdd s^2/2 (5-point central difference, step per state)."""
    scale = np.where(np.arange(q.shape[-1]) % 3 == 2, np.abs(q), 1.0)
    rate = np.maximum(np.abs(qd) / scale, np.sqrt(np.abs(qdd) / scale)).max(axis=-1)
    h = (rel_step / np.maximum(rate, 1.0))[..., None]

    def E(s):
        T, V = robot.energy(q + qd * s + qdd * s * s / 2, qd + qdd * s)
        return np.asarray(T) + np.asarray(V)
    return (8 * (E(h) - E(-h)) - (E(2 * h) - E(-2 * h))) / (12 * h[..., 0]), h[..., 0]


@pytest.mark.parametrize("damping_model", DAMPING_MODELS)
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("N", [1, 2, 3])
def test_power_balance_at_and_near_straight(N, backend, damping_model):
    """dE/dt = qd . (J_act^T tau_act - tau_dmp), consistent mass, at states whose segments sit
    at theta in {0, 1e-8, 1e-4, 0.1, 1} (the paper damping force is 0 at exactly straight,
    and its dissipation is then 0 too, so the balance holds there as well)."""
    rng = np.random.default_rng([N, 4, DAMPING_MODELS.index(damping_model)])
    model = ref.copy_model(ref.random_model(rng, N, random_base=True), coordinates="bending",
                           damping_model=damping_model)
    robot = make_robot(model, backend)
    grid = [0.0, 1e-8, 1e-4, 0.1, 1.0]
    states = [ref.random_state(rng, model, thetas=[grid[(k + i) % 5] for i in range(N)])
              for k in range(10)]
    q = np.array([s[0] for s in states])
    qd = np.array([s[1] for s in states])
    tau = rng.uniform(-30, 30, q.shape)
    qdd = robot.forward_dynamics(q, qd, tau)
    terms = robot.load_terms(q, qd, qdd)
    JT_tau = np.einsum("...ji,...j->...i", robot.actuator_jacobian(q), tau)
    power = np.einsum("...i,...i->...", qd, JT_tau - terms["damping"])
    flows = sum(np.abs(np.einsum("...i,...i->...", qd, terms[k])) for k in LOAD_KEYS)
    flows = flows + np.abs(np.einsum("...i,...i->...", qd, JT_tau))
    T, V = robot.energy(q, qd)
    rate, h = _energy_rate(robot, q, qd, qdd)
    err = np.abs(rate - power)
    assert (err < 1e-7 * flows + 1e-14 * (np.abs(T) + np.abs(V)) / h).all(), err / flows
    # the dissipated power is 2 D >= 0 for both models (D is quadratic in the rates)
    assert (np.einsum("...i,...i->...", qd, terms["damping"]) >= -1e-12 * flows).all()


# ------------------------------------------------------------------ simulation through straight

@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_undamped_free_fall_runs_two_seconds_through_straight(coordinates):
    """simulate integrates in the bending chart by default: the undamped free fall (the
    second segment crosses straight within ~10 ms) runs to the end in either robot chart,
    energy conserved to the solver's tolerance; the paper-chart robot's trajectory is in
    (theta, r, phi), NaN only at samples that are exactly straight."""
    from ccdyn_gen import paper_case
    from ccdyn_gen.simulation.trajectory import energy_drift
    robot, q0, qd0, tau = paper_case("free-fall", coordinates=coordinates)
    robot = robot.with_options(segments=[Segment.paper(damping=0.0)] * 2)
    traj = robot.simulate(q0, qd0, 2.0, actuation=tau, progress=False)
    assert traj.status == 0 and traj.t[-1] == pytest.approx(2.0)
    assert traj.coordinates == coordinates
    drift = energy_drift(robot, traj, tau) / np.max(traj.kinetic)
    assert drift < 1e-4, drift
    if coordinates == "bending":
        ty2 = traj.q[:, 4]
        assert np.sum(np.sign(ty2[1:]) != np.sign(ty2[:-1])) >= 10   # many crossings
    else:
        assert np.isfinite(traj.q).all(axis=1).mean() > 0.99


@pytest.mark.parametrize("damping_model", DAMPING_MODELS)
def test_straight_sag_case(damping_model):
    from ccdyn_gen import paper_case
    robot, u0, ud0, tau = paper_case("straight-sag", damping_model=damping_model)
    assert robot.coordinates == "bending" and np.all(u0[0::3] == 0) and np.all(u0[1::3] == 0)
    traj = robot.simulate(u0, ud0, 2.0, actuation=tau, progress=False)
    assert traj.status == 0 and traj.t[-1] == pytest.approx(2.0)
    # it sags (bends towards -y: ty < 0) and comes (nearly) to rest
    assert traj.q[-1, 1] < -0.1 and np.abs(traj.qd[-1]).max() < 0.05
    with pytest.raises(ValueError, match="needs coordinates='bending'"):
        paper_case("straight-sag", coordinates="paper")
