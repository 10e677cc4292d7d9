"""Physical consistency of the runtime (no reference needed): mass matrix, forward/inverse
dynamics round trip, energy conservation and power balance (docs/model.md)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ccdyn_gen import Robot, Segment

TABLE1 = dict(radius=0.0325, rest_length=0.24, youngs_modulus=15e6, bending_stiffness=0.25,
              mass=0.255, damping=0.05)
BACKENDS = ["c", "numpy"]


def random_rotation(rng):
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    if np.linalg.det(Q) < 0:
        Q[:, 0] = -Q[:, 0]
    return Q


def random_robot(rng, N, backend, mass_model="consistent", random_base=True, **seg_over):
    segs = []
    for _ in range(N):
        kw = {k: v * rng.uniform(0.5, 2.0) for k, v in TABLE1.items()}
        kw.update(seg_over)
        segs.append(Segment(**kw))
    extra = {}
    if random_base:
        g = rng.normal(size=3)
        extra = dict(gravity=tuple(9.8067 * g / np.linalg.norm(g)),
                     base_rotation=random_rotation(rng), base_position=rng.normal(scale=0.3, size=3))
    return Robot(segs, mass_model=mass_model, backend=backend, **extra), segs


def random_states(rng, segs, batch):
    """(batch, 3N) arrays q, qd, qdd in the non-singular range."""
    N = len(segs)
    q = np.empty((batch, 3 * N))
    for i in range(N):
        th = rng.uniform(0.2, 2.5, batch)
        L = rng.uniform(0.6, 1.6, batch) * segs[i].rest_length
        q[:, 3 * i] = th
        q[:, 3 * i + 1] = L / th
        q[:, 3 * i + 2] = rng.uniform(-math.pi, math.pi, batch)
    qd = rng.uniform(-1, 1, q.shape)
    qdd = rng.uniform(-1, 1, q.shape)
    qd[:, 1::3] *= 0.5 * q[:, 1::3]
    qdd[:, 1::3] *= 0.5 * q[:, 1::3]
    return q, qd, qdd


# ------------------------------------------------------------------------- mass matrix

@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("mass_model", ["consistent", "paper"])
@pytest.mark.parametrize("N", [1, 2, 3, 4])
def test_mass_matrix_symmetric_positive_definite(N, mass_model, backend):
    rng = np.random.default_rng([N, len(mass_model), 1])
    robot, segs = random_robot(rng, N, backend, mass_model)
    q, qd, _ = random_states(rng, segs, 20)
    H = np.asarray(robot.mass_matrix(q))
    assert H.shape == (20, 3 * N, 3 * N)
    asym = np.abs(H - np.swapaxes(H, -1, -2)).max(axis=(-1, -2)) / np.abs(H).max(axis=(-1, -2))
    assert asym.max() < 1e-13
    ev = np.linalg.eigvalsh(H)
    assert (ev[:, 0] > 0).all(), ev[:, 0]
    # T = 1/2 qd^T H qd (the runtime's energy and its mass matrix agree)
    T, _ = robot.energy(q, qd)
    T2 = 0.5 * np.einsum("bi,bij,bj->b", qd, H, qd)
    assert np.allclose(T, T2, rtol=1e-11, atol=0)
    # Eq. 40: column k of H = ID(q, qd, e_k) - ID(q, qd, 0) (generalized, load side)
    q1, qd1 = q[0], qd[0]
    n = 3 * N
    tau0 = np.asarray(robot.generalized_forces(q1, qd1, np.zeros(n)))
    scale = np.abs(tau0).max()
    for k in range(n):
        e = np.zeros(n)
        e[k] = 1.0
        col = np.asarray(robot.generalized_forces(q1, qd1, e)) - tau0
        assert np.allclose(col, H[0][:, k], rtol=0, atol=1e-12 * scale + 1e-12 * np.abs(H[0]).max())


# ------------------------------------------------------------- FD / ID round trip

def _fd_sensitivity(robot, q, qd, tau_act):
    """float64 sensitivity of qdd = H^{-1} (J^T tau - ID(q,qd,0)) to rounding of its
    (large, cancelling) right-hand-side terms: eps * || |H^{-1}| (sum of |terms|) ||."""
    n = q.shape[-1]
    H = np.asarray(robot.mass_matrix(q))
    Ja = np.asarray(robot.actuator_jacobian(q))
    terms = robot.load_terms(q, qd, np.zeros(n))
    big = np.abs(np.einsum("...ji,...j->...i", Ja, tau_act))
    for v in terms.values():
        big = big + np.abs(np.asarray(v))
    Hinv = np.abs(np.linalg.inv(H))
    return 2.2e-16 * np.linalg.norm(np.einsum("...ij,...j->...i", Hinv, big), axis=-1)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("mass_model", ["consistent", "paper"])
@pytest.mark.parametrize("N", [1, 2, 3, 4])
def test_forward_inverse_round_trip(N, mass_model, backend):
    rng = np.random.default_rng([N, len(mass_model), 2])
    robot, segs = random_robot(rng, N, backend, mass_model)
    q, qd, qdd = random_states(rng, segs, 16)
    tau = np.asarray(robot.inverse_dynamics(q, qd, qdd))
    sens = _fd_sensitivity(robot, q, qd, tau)
    nq = np.linalg.norm(qdd, axis=-1)
    res = {}
    for method in ("direct", "paper"):
        back = np.asarray(robot.forward_dynamics(q, qd, tau, method=method))
        assert back.shape == qdd.shape
        err = np.linalg.norm(back - qdd, axis=-1)
        # measured: err <= 0.44 sens (the float64 sensitivity of the cancelling rhs)
        tol = 1e-8 * nq + 5 * sens
        assert (err < tol).all(), (method, err / nq, sens / nq)
        res[method] = back
    err = np.linalg.norm(res["direct"] - res["paper"], axis=-1)
    assert (err < 1e-8 * nq + 5 * sens).all(), err / nq
    # tau_act really is J_act^{-T} tau_load
    Ja = np.asarray(robot.actuator_jacobian(q))
    tl = np.asarray(robot.generalized_forces(q, qd, qdd))
    JT_tau = np.einsum("...ji,...j->...i", Ja, tau)
    assert np.allclose(JT_tau, tl, rtol=0, atol=1e-11 * np.abs(tl).max())


# ---------------------------------------------------------------- energy behaviour

def _rhs(robot, tau):
    n = robot.n_dof

    def f(t, y):
        q, qd = y[:n], y[n:]
        return np.concatenate([qd, np.asarray(robot.forward_dynamics(q, qd, tau))])
    return f


def _total_energy(robot, Y):
    n = robot.n_dof
    T, V = robot.energy(Y[:n].T, Y[n:].T)
    return np.asarray(T), np.asarray(V)


@pytest.fixture(scope="module")
def settled_free_fall_state():
    """The paper's damped free fall (Table 1, phi = -pi/2, kappa = 0.13, at rest), 1.5 s."""
    robot = Robot.paper(backend="c")
    k0 = 0.13
    q0 = np.array([k0 * 0.24, 1 / k0, -math.pi / 2] * 2)
    y0 = np.concatenate([q0, np.zeros(6)])
    # (LSODA: ~1 s; the extension mode makes this stiff for explicit methods)
    sol = solve_ivp(_rhs(robot, np.zeros(6)), (0.0, 1.5), y0, method="LSODA", rtol=1e-7,
                    atol=1e-9)
    assert sol.success, sol.message
    y = sol.y[:, -1]
    # settled: theta_1 ~ 0.160, theta_2 ~ 0.0227 (segment 2 almost straight), nearly at rest
    assert (y[0:6:3] > 0.01).all()
    assert np.abs(y[6:]).max() < 0.1
    return y


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("backend,t_end", [("c", 0.3)])
def test_energy_conserved_without_damping_and_actuation(settled_free_fall_state, backend, t_end):
    """Consistent mass, c = 0, tau_act = 0, started near the settled free-fall equilibrium
    (perturbed, small velocity), SciPy's DOP853 (an integrator that is not ccdyn's) with rtol
    1e-10 / atol 1e-12.  Measured drift: 1.2e-8 of max T over 0.3 s; the threshold 2e-7
    leaves ~15x headroom. The C backend stands for both: the NumPy kernels agree with the C
    kernels to 1e-12 at random states (test_kernels.py), and a NumPy run of this length costs
    minutes (about 1 ms a call)."""
    rng = np.random.default_rng(42)
    seg0 = Segment(**{**TABLE1, "damping": 0.0})
    robot = Robot([seg0, seg0], mass_model="consistent", backend=backend)
    y0 = settled_free_fall_state.copy()
    n = 6
    y0[:n] *= 1 + 1e-3 * rng.uniform(-1, 1, n)   # small perturbation of the settled shape
    # and a small velocity: relative rates of theta and r up to 0.5 /s, phi rates 0.5 rad/s
    y0[n:] = 0.5 * rng.uniform(-1, 1, n) * np.where(np.arange(n) % 3 == 2, 1.0, np.abs(y0[:n]))
    sol = solve_ivp(_rhs(robot, np.zeros(n)), (0.0, t_end), y0, method="DOP853", rtol=1e-10,
                    atol=1e-12, t_eval=np.linspace(0.0, t_end, 101))
    assert sol.success, sol.message
    T, V = _total_energy(robot, sol.y)
    E = T + V
    scale = T.max()                          # the energy exchanged between T and V
    drift = np.abs(E - E[0]).max() / scale
    print(f"\n[{backend}] energy drift / max T = {drift:.3e} (max T {scale:.3e}, "
          f"V range {np.ptp(V):.3e}, nfev {sol.nfev})")
    assert np.ptp(V) > 0.1 * scale           # the motion really moves energy around
    assert drift < 2e-7
    # with damping back on, the same motion must lose energy (the check can fail)
    seg1 = Segment(**{**TABLE1, "damping": 0.5})
    robot_d = Robot([seg1, seg1], mass_model="consistent", backend=backend)
    sol_d = solve_ivp(_rhs(robot_d, np.zeros(n)), (0.0, t_end), y0, method="DOP853",
                      rtol=1e-10, atol=1e-12, t_eval=[0.0, t_end])
    Td, Vd = _total_energy(robot_d, sol_d.y)
    assert (Td + Vd)[-1] < (Td + Vd)[0] - 1e3 * drift * scale


def _energy_rate_fd(robot, q, qd, qdd, rel_step=2e-3):
    """dE/dt at s = 0 along q + qd s + qdd s^2/2, qd + qdd s (5-point central difference).

    The step is chosen per state as rel_step times the time scale on which the path moves
    by its own size (random states far from rest have |qdd| up to ~1e6)."""
    scale = np.where(np.arange(q.shape[-1]) % 3 == 2, 1.0, np.abs(q))
    rate = np.maximum(np.abs(qd) / scale, np.sqrt(np.abs(qdd) / scale)).max(axis=-1)
    h = (rel_step / np.maximum(rate, 1.0))[..., None]

    def E(s):
        T, V = robot.energy(q + qd * s + qdd * s * s / 2, qd + qdd * s)
        return np.asarray(T) + np.asarray(V)
    return (8 * (E(h) - E(-h)) - (E(2 * h) - E(-2 * h))) / (12 * h[..., 0]), h[..., 0]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("N", [1, 2, 3, 4])
def test_power_balance(N, backend):
    """dE/dt = qd . (J_act^T tau_act - tau_dmp) for the consistent model with damping on
    and nonzero actuation, pointwise at random states (qdd = FD(q, qd, tau_act))."""
    rng = np.random.default_rng([N, 3])
    robot, segs = random_robot(rng, N, backend, "consistent")
    q, qd, _ = random_states(rng, segs, 12)
    n = 3 * N
    tau = rng.uniform(-30, 30, (12, n))
    qdd = np.asarray(robot.forward_dynamics(q, qd, tau))
    Ja = np.asarray(robot.actuator_jacobian(q))
    terms = robot.load_terms(q, qd, qdd)
    JT_tau = np.einsum("...ji,...j->...i", Ja, tau)
    power = np.einsum("...i,...i->...", qd, JT_tau - np.asarray(terms["damping"]))
    # scale: the size of the individual power flows that must cancel
    flows = sum(np.abs(np.einsum("...i,...i->...", qd, np.asarray(terms[k])))
                for k in ("inertia", "gravity", "extension", "bending", "damping"))
    flows = flows + np.abs(np.einsum("...i,...i->...", qd, JT_tau))
    T, V = robot.energy(q, qd)
    rate, h = _energy_rate_fd(robot, q, qd, qdd)
    err = np.abs(rate - power)
    # finite-difference error: ~ (rel_step)^4 of the flows plus round-off ~ eps |E| / h;
    # measured max |dE/dt - P| / flows ~ 1e-8 (N = 1..4) with rel_step 2e-3
    tol = 1e-7 * flows + 1e-14 * (np.abs(T) + np.abs(V)) / h
    print(f"\n[N={N} {backend}] max |dE/dt - P| / flows = {(err / flows).max():.3e}")
    assert (err < tol).all(), (err / flows)


@pytest.mark.parametrize("backend", BACKENDS)
def test_power_balance_detects_a_non_lagrangian_model(backend):
    """The power-balance check is sensitive: the 'paper' mass model (dm depends on q) is not
    Lagrangian and violates it by far more than the tolerance used above."""
    rng = np.random.default_rng(8)
    robot, segs = random_robot(rng, 2, backend, "paper", random_base=False)
    q, qd, _ = random_states(rng, segs, 12)
    tau = rng.uniform(-30, 30, (12, 6))
    qdd = np.asarray(robot.forward_dynamics(q, qd, tau))
    Ja = np.asarray(robot.actuator_jacobian(q))
    terms = robot.load_terms(q, qd, qdd)
    JT_tau = np.einsum("...ji,...j->...i", Ja, tau)
    power = np.einsum("...i,...i->...", qd, JT_tau - np.asarray(terms["damping"]))
    flows = sum(np.abs(np.einsum("...i,...i->...", qd, np.asarray(terms[k])))
                for k in ("inertia", "gravity", "extension", "bending", "damping"))
    rate, _ = _energy_rate_fd(robot, q, qd, qdd)
    assert (np.abs(rate - power) > 1e-5 * flows).mean() > 0.5
