"""Near-straight segments: exact where the math allows.

Every load term, H, J_act and the energy are compared entry by entry with the independent
40-digit reference (tests/reference.py) for theta_i from 1e-8 to 3 rad and theta_i r_i from
0.5 to 2 L0:  |x - x_ref| <= 1e-9 * (sum of |terms| that make up that entry), where the terms
of an integral entry are the integrand's products |J_kj a_j|, |J_kj g_j|, |J_kj J_lj|, ... and
those of a closed-form entry its summands.
"""
import numpy as np
import pytest
from mpmath import mp, mpf

from ccdyn_gen import Robot, Segment

from . import reference as ref

DPS = 40
TOL = 1e-9
SEG = dict(radius=0.0325, rest_length=0.24, youngs_modulus=15e6, bending_stiffness=0.25,
           mass=0.255, damping=0.05)


def _state(N, rng, theta=None):
    q = np.empty(3 * N)
    q[0::3] = 10 ** rng.uniform(-8, np.log10(3), N) if theta is None else theta
    q[1::3] = SEG["rest_length"] * rng.uniform(0.5, 2.0, N) / q[0::3]
    q[2::3] = rng.uniform(-np.pi, np.pi, N)
    return q, rng.normal(size=3 * N), rng.normal(size=3 * N)


def reference_with_terms(model, q, qd, qdd):
    """Reference values and, per entry, the sum of the magnitudes of the terms."""
    ctx = ref._Ctx(DPS)
    n = len(q)
    with mp.workdps(ctx.wp):
        qm, qdm, qddm = ref._to_mp(q), ref._to_mp(qd), ref._to_mp(qdd)
        P, J, V, A = ref._kinematic_data(model, qm, qdm, qddm, ctx)
        dmw = ref._dm_weights(model, qm)
        g = ref._mpvec(model["gravity"])
        val = {k: [mpf(0)] * n for k in ("inertia", "gravity")}
        mag = {k: [mpf(0)] * n for k in ("inertia", "gravity")}
        H, Hmag = mp.matrix(n, n), mp.matrix(n, n)
        T = Vg = Vg_mag = mpf(0)
        for i in range(n // 3):
            for m_, w in enumerate(ctx.ws):
                wd = w * dmw[i]
                Jm, a = J[i][m_], A[i][m_]
                for k in range(n):
                    val["inertia"][k] += wd * ref._dot(Jm[k], a)
                    mag["inertia"][k] += wd * sum(abs(Jm[k][j] * a[j]) for j in range(3))
                    val["gravity"][k] -= wd * ref._dot(Jm[k], g)
                    mag["gravity"][k] += wd * sum(abs(Jm[k][j] * g[j]) for j in range(3))
                    for l in range(n):
                        H[k, l] += wd * ref._dot(Jm[k], Jm[l])
                        Hmag[k, l] += wd * sum(abs(Jm[k][j] * Jm[l][j]) for j in range(3))
                T += wd * ref._dot(V[i][m_], V[i][m_]) / 2
                Vg -= wd * ref._dot(g, P[i][m_])
                Vg_mag += wd * sum(abs(g[j] * P[i][m_][j]) for j in range(3))
        ext, bnd, dmp = ref._closed_form_loads(model, qm, qdm)
        ext_mag, Jact, Jact_mag = [mpf(0)] * n, mp.matrix(n, n), mp.matrix(n, n)
        Vel = Vel_mag = mpf(0)
        for i, seg in enumerate(model["segments"]):
            th, r, ph = qm[3 * i:3 * i + 3]
            EA_L = mpf(seg["youngs_modulus"]) * mp.pi * mpf(seg["radius"]) ** 2 / mpf(
                seg["rest_length"])
            spread = abs(th * r) + mpf(seg["rest_length"])
            ext_mag[3 * i], ext_mag[3 * i + 1] = EA_L * spread * r, EA_L * spread * th
            Vel += EA_L * (th * r - mpf(seg["rest_length"])) ** 2 / 2 + mpf(
                seg["bending_stiffness"]) / (2 * r * r)
            Vel_mag += EA_L * spread ** 2 / 2 + mpf(seg["bending_stiffness"]) / (2 * r * r)
            R = mpf(seg["radius"])
            for j in (1, 2, 3):
                beta = 2 * mp.pi * j / 3 - mp.pi / 6 - ph
                row = 3 * i + j - 1
                entries = [r - R * mp.cos(beta), th, -R * th * mp.sin(beta)]
                sizes = [abs(r) + abs(R * mp.cos(beta)), abs(th), abs(R * th * mp.sin(beta))]
                for c in range(3):
                    Jact[row, 3 * i + c], Jact_mag[row, 3 * i + c] = entries[c], sizes[c]
        f = lambda v: np.array([float(x) for x in v])  # noqa: E731
        F = lambda M: np.array([[float(M[a, b]) for b in range(n)] for a in range(n)])  # noqa
        out = {
            "inertia": (f(val["inertia"]), f(mag["inertia"])),
            "gravity": (f(val["gravity"]), f(mag["gravity"])),
            "extension": (f(ext), f(ext_mag)),
            "bending": (f(bnd), np.abs(f(bnd))),
            "damping": (f(dmp), np.abs(f(dmp))),
            "H": (F(H), F(Hmag)),
            "J_act": (F(Jact), F(Jact_mag)),
            "kinetic": (float(T), float(T)),
            "potential": (float(Vg + Vel), float(Vg_mag + Vel_mag)),
        }
    return out


def _check(name, got, want, terms):
    got, want, terms = np.asarray(got), np.asarray(want), np.asarray(terms)
    excess = np.abs(got - want) - TOL * terms
    worst = np.unravel_index(np.argmax(excess), excess.shape) if excess.ndim else ()
    assert np.all(excess <= 0), (
        f"{name}{list(worst)}: got {got[worst]!r}, reference {want[worst]!r}, "
        f"terms {terms[worst]!r}, error/terms {abs(got[worst] - want[worst]) / terms[worst]:.3g}")


CASES = [(N, seed) for N in (1, 2, 3) for seed in range(5)] + [(2, 100 + k) for k in range(4)]


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["c", "numpy"])
@pytest.mark.parametrize("N,seed", CASES)
def test_entrywise_accuracy_against_40_digit_reference(backend, N, seed):
    rng = np.random.default_rng(seed)
    theta = None
    if seed >= 100:  # pin the extremes: every segment nearly straight, or one very bent
        theta = [[1e-8, 1e-8], [1e-8, 3.0], [3.0, 1e-6], [1e-4, 1e-7]][seed - 100]
    q, qd, qdd = _state(N, rng, theta)
    mass_model = "consistent" if seed % 2 == 0 else "paper"
    segments = [Segment(**SEG)] * N
    robot = Robot(segments, backend=backend, mass_model=mass_model)
    model = ref.make_model([SEG] * N, mass_model=mass_model)
    want = reference_with_terms(model, q, qd, qdd)
    terms = robot.load_terms(q, qd, qdd)
    for name in ("inertia", "gravity", "extension", "bending", "damping"):
        _check(name, terms[name], *want[name])
    _check("H", robot.mass_matrix(q), *want["H"])
    _check("J_act", robot.actuator_jacobian(q), *want["J_act"])
    kinetic, potential = robot.energy(q, qd)
    _check("kinetic", kinetic, *want["kinetic"])
    _check("potential", potential, *want["potential"])


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_forward_dynamics_near_straight_is_backward_stable(backend):
    """Cholesky on H: the residual is at rounding level relative to |H| |qdd| + |rhs|,
    whatever the conditioning; the condition number is reported, with a warning above 1e10."""
    import warnings

    from ccdyn_gen import IllConditionedWarning
    robot = Robot.paper(backend=backend)
    rng = np.random.default_rng(1)
    for theta in (1e-6, 1e-4, 1e-2, 0.5):
        q = np.array([theta, 0.24 / theta, 0.3, 0.2, 1.2, -1.0])
        qd, tau = rng.normal(size=6), rng.normal(size=6)
        cond = robot.mass_matrix_condition(q)
        assert np.isfinite(cond) and cond > 1.0
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            qdd = robot.forward_dynamics(q, qd, tau)
        warned = any(issubclass(w.category, IllConditionedWarning) for w in caught)
        assert warned == (cond > 1e10), (theta, cond)
        H = robot.mass_matrix(q)
        rhs = robot.actuator_jacobian(q).T @ tau - robot.generalized_forces(q, qd, np.zeros(6))
        residual = np.abs(H @ qdd - rhs)
        scale = np.abs(H) @ np.abs(qdd) + np.abs(rhs)
        assert np.all(residual <= 1e-12 * scale), theta


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_inverse_dynamics_warns_when_actuator_jacobian_is_nearly_singular(backend):
    from ccdyn_gen import SingularityWarning
    robot = Robot.paper(backend=backend)
    q = np.array([1e-7, 0.24 / 1e-7, 0.3, 0.2, 1.2, -1.0])
    with pytest.warns(SingularityWarning, match="nearly singular"):
        tau = robot.inverse_dynamics(q, np.zeros(6), np.zeros(6))
    assert np.all(np.isfinite(tau))
    assert robot.actuator_condition(q).max() > 1e10
    fine = np.array([0.3, 0.8, 0.3, 0.2, 1.2, -1.0])
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        robot.inverse_dynamics(fine, np.zeros(6), np.zeros(6))


def test_forward_dynamics_too_close_to_straight_raises_a_clear_error():
    robot = Robot.paper(backend="numpy")
    q = np.array([1e-8, 0.24 / 1e-8, 0.3, 0.2, 1.2, -1.0])
    with pytest.warns(Warning):
        with pytest.raises(np.linalg.LinAlgError, match="singular at zero curvature"):
            robot.forward_dynamics(q, np.zeros(6), np.zeros(6))


@pytest.mark.slow
def test_the_paper_form_fails_this_criterion_so_the_check_has_teeth():
    """The same check applied to the paper's form (c + s_x a - c_x b, closed-form Q_v)."""
    from ccdyn_kernels import kernels as k
    rng = np.random.default_rng(7)
    q, qd, qdd = _state(1, rng, theta=[1e-5])
    model = ref.make_model([SEG], mass_model="consistent")
    want, terms = reference_with_terms(model, q, qd, qdd)["inertia"]
    Qp = k.paper_integrals(q[:1])[0]
    paper = k.paper_inertia(q, qd, qdd, np.zeros(9), Qp, np.array([SEG["mass"]]))[0][6:9]
    ours = Robot([Segment(**SEG)], backend="numpy").load_terms(q, qd, qdd)["inertia"]
    _check("inertia (ours)", ours, want, terms)
    with pytest.raises(AssertionError):
        _check("inertia (paper's form)", paper, want, terms)
