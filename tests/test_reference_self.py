"""Self-tests of the independent reference (tests/reference.py) against closed forms.

These need nothing from the project.  They pin down the reference itself, so that a
disagreement between reference and runtime can be blamed on the runtime.
"""

import math

import mpmath
import numpy as np
import pytest
from mpmath import mp, mpf

from . import reference as ref

# Modest precision for the checks whose tolerances are float64's (1e-12 to 1e-14; the
# reference at 20 digits is ~1e-20 and better, see test_reference_agrees_with_itself...):
# the checks of the precision itself run at the default 30 digits and at 45.
BDPS = 20


def _rel(got, want):
    """Norm-wise relative error (Frobenius / Euclidean norm of the difference over the
    norm of the expected value)."""
    got = np.asarray(got, dtype=float)
    want = np.asarray(want, dtype=float)
    return np.linalg.norm(got - want) / np.linalg.norm(want)


# ---------------------------------------------------------------------------- quadrature

def test_gauss_legendre_exact_on_polynomials_and_accurate_on_trig():
    xs, ws = ref.gauss_legendre_01(20, 60)
    with mp.workdps(60):
        assert abs(sum(ws) - 1) < mpf(10) ** -55
        for k in range(0, 40):
            s = sum(w * x ** k for x, w in zip(xs, ws))
            assert abs(s - mpf(1) / (k + 1)) < mpf(10) ** -50, k
    # a trigonometric integrand of the kind the loads produce, theta = 3
    xs, ws = ref.gauss_legendre_01(ref.default_nodes(30), 110)
    with mp.workdps(110):
        th = mpf(3)
        f = lambda x: x ** 2 * mp.sin(th * x) * (1 - mp.cos(th * x)) + mp.cos(2 * th * x) * x
        s = sum(w * f(x) for x, w in zip(xs, ws))
        exact = mp.quad(f, [0, 1])
        assert abs(s - exact) < mpf(10) ** -32


# ---------------------------------------------------------------------------- kinematics

@pytest.mark.parametrize("seed", range(4))
def test_one_segment_tip_closed_form(seed):
    rng = np.random.default_rng(seed)
    th = rng.uniform(0.2, 2.5)
    r = rng.uniform(0.6, 1.6) * 0.24 / th
    ph = rng.uniform(-math.pi, math.pi)
    p0 = rng.normal(size=3) if seed % 2 else np.zeros(3)
    model = ref.paper_model(1, base_position=p0)
    tip = ref.slice_position([th, r, ph], 0, 1.0, model)
    bhat = np.array([math.cos(ph), math.sin(ph), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    want = p0 + r * (1 - math.cos(th)) * bhat + r * math.sin(th) * z
    assert np.allclose(tip, want, rtol=0, atol=1e-15 * max(1.0, np.abs(want).max()))
    # base slice is the base position
    assert np.allclose(ref.slice_position([th, r, ph], 0, 0.0, model), p0, atol=1e-16)


@pytest.mark.parametrize("seed", range(3))
def test_frames_are_orthonormal_continuous_and_arcs_are_circles(seed):
    rng = np.random.default_rng(100 + seed)
    model = ref.random_model(rng, 3, random_base=True)
    q, _, _ = ref.random_state(rng, model)
    fr = ref.frames(model, q)
    assert len(fr) == 4
    for R, _p in fr:
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert abs(np.linalg.det(R) - 1) < 1e-14
    for i in range(3):
        th, r, ph = q[3 * i: 3 * i + 3]
        R, p = fr[i]
        # p_{i+1} = p_i(1)
        assert np.allclose(fr[i + 1][1], ref.slice_position(q, i, 1.0, model), atol=1e-15)
        # every slice lies on the circle of radius r around c_i = p_i + r bhat_i,
        # in the plane spanned by z_i and bhat_i
        bhat = math.cos(ph) * R[:, 0] + math.sin(ph) * R[:, 1]
        c = p + r * bhat
        s_axis = np.cross(R[:, 2], bhat)
        for x in (0.0, 0.3, 0.77, 1.0):
            px = ref.slice_position(q, i, x, model)
            assert abs(np.linalg.norm(px - c) - r) < 1e-14 * r
            assert abs(np.dot(px - p, s_axis)) < 1e-14
        # tangent continuity: dp_i/dx at x = 1 is along z_{i+1}; at x = 0 along z_i
        with mp.workdps(50):
            for x, zz in ((1, fr[i + 1][0][:, 2]), (0, R[:, 2])):
                d = [mpmath.diff(lambda t, c=c: ref._slice_position_mp(q, i, t, model, 40)[c],
                                 mpf(x)) for c in range(3)]
                d = np.array([float(v) for v in d])
                assert np.allclose(d / np.linalg.norm(d), zz, atol=1e-14)
                assert abs(np.linalg.norm(d) - th * r) < 1e-13 * th * r   # |dp/dx| = L


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_central_difference_jacobian_matches_mpmath_diff():
    rng = np.random.default_rng(7)
    model = ref.random_model(rng, 3, random_base=True)
    q, qd, qdd = ref.random_state(rng, model)
    ctx = ref._Ctx(30)
    with mp.workdps(ctx.wp):
        _, J, _, _ = ref._kinematic_data(model, ref._to_mp(q), ref._to_mp(qd),
                                         ref._to_mp(qdd), ctx, need_acc=False)
        for i, m in ((0, 3), (1, 11), (2, 20)):
            Jfd = np.array([[float(J[i][m][k][c]) for k in range(9)] for c in range(3)])
            Jd = ref.reference_slice_jacobian(model, q, i, ctx.xs[m])
            assert _rel(Jfd, Jd) < 1e-15
            # segments below i do not depend on later coordinates
            assert np.all(Jd[:, 3 * (i + 1):] == 0)


# ---------------------------------------------------------------------------- mass

@pytest.mark.parametrize("mass_model", ["consistent", "paper"])
@pytest.mark.parametrize("seed", range(3))
def test_one_segment_mass_matrix_closed_form(mass_model, seed):
    rng = np.random.default_rng(200 + seed)
    th = rng.uniform(0.2, 2.5)
    r = rng.uniform(0.6, 1.6) * 0.24 / th
    ph = rng.uniform(-math.pi, math.pi)
    M = rng.uniform(0.1, 0.5)
    model = ref.paper_model(1, mass=M, mass_model=mass_model)
    H = ref.reference_mass_matrix(model, [th, r, ph])
    f = M if mass_model == "consistent" else M / (th * r)
    sin, cos = math.sin, math.cos
    want = np.zeros((3, 3))
    want[0, 0] = f * r * r / 3                                    # int r^2 x^2
    want[1, 1] = f * (2 - 2 * sin(th) / th)                       # int |s_x z + (1-c_x) bhat|^2
    want[2, 2] = f * r * r * (1.5 - 2 * sin(th) / th + sin(2 * th) / (4 * th))
    want[0, 1] = want[1, 0] = f * r * (sin(th) - th * cos(th)) / th ** 2   # int r x sin(th x)
    assert np.allclose(H, want, rtol=1e-13, atol=1e-15 * np.abs(want).max())
    # and numerically, the r-r entry as the brief states it, by mpmath.quad
    with mp.workdps(30):
        thm = mpf(th)
        g = lambda x: mp.sin(thm * x) ** 2 + (1 - mp.cos(thm * x)) ** 2
        assert abs(H[1, 1] - float(f * mp.quad(g, [0, 1]))) < 1e-14 * H[1, 1]


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("mass_model", ["consistent", "paper"])
def test_total_mass_via_uniform_translation(mass_model):
    """Gravity load along r when the whole robot ... simpler: a pure translation of the base
    is not a coordinate, so check total mass through V_gvt with a shifted base position:
    V_gvt(p_base + d) - V_gvt(p_base) = -g.d * total mass."""
    rng = np.random.default_rng(3)
    model = ref.random_model(rng, 3, mass_model=mass_model, random_base=True)
    q, qd, _ = ref.random_state(rng, model)
    d = np.array([0.3, -0.2, 0.5])
    _, V0 = ref.reference_energy(model, q, qd, dps=BDPS)
    m2 = ref.copy_model(model, base_position=model["base_position"] + d)
    _, V1 = ref.reference_energy(m2, q, qd, dps=BDPS)
    if mass_model == "consistent":
        mtot = sum(s["mass"] for s in model["segments"])
    else:
        mtot = sum(s["mass"] / (q[3 * i] * q[3 * i + 1]) for i, s in enumerate(model["segments"]))
    want = -np.dot(model["gravity"], d) * mtot
    assert abs((V1 - V0) - want) < 1e-12 * abs(want) + 1e-12 * abs(V0)


# ---------------------------------------------------------------------------- loads

@pytest.mark.parametrize("seed", range(3))
def test_one_segment_gravity_closed_form(seed):
    rng = np.random.default_rng(300 + seed)
    th = rng.uniform(0.2, 2.5)
    r = rng.uniform(0.6, 1.6) * 0.24 / th
    ph = rng.uniform(-math.pi, math.pi)
    gdir = rng.normal(size=3)
    g = 9.8067 * gdir / np.linalg.norm(gdir)
    p0 = rng.normal(size=3)
    model = ref.paper_model(1, gravity=g, base_position=p0)
    M = model["segments"][0]["mass"]
    gm = [mpf(float(c)) for c in g]

    def Vg(t, rr, pp):
        # int_0^1 p dx = p0 + r (1 - cos t)/t z + r (1 - sin t / t) bhat
        bh = [mp.cos(pp), mp.sin(pp), 0]
        z = [0, 0, 1]
        P = [mpf(float(p0[c])) + rr * (1 - mp.cos(t)) / t * z[c] + rr * (1 - mp.sin(t) / t) * bh[c]
             for c in range(3)]
        return -M * sum(gm[c] * P[c] for c in range(3))

    with mp.workdps(40):
        args = [mpf(th), mpf(r), mpf(ph)]
        want = []
        for k in range(3):
            def f(t, k=k):
                a = list(args)
                a[k] = t
                return Vg(*a)
            want.append(float(mpmath.diff(f, args[k])))
        V_want = float(Vg(*args))
    out = ref.reference_all(model, [th, r, ph], np.zeros(3), np.zeros(3))
    assert _rel(out["gravity"], want) < 1e-14
    assert abs(out["potential_gravity"] - V_want) < 1e-14 * abs(V_want)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_closed_form_loads_are_gradients_of_the_potentials():
    rng = np.random.default_rng(11)
    model = ref.random_model(rng, 2)
    q, qd, qdd = ref.random_state(rng, model)
    out = ref.reference_all(model, q, qd, qdd, dps=BDPS)
    grad = np.zeros(6)
    for k in range(6):
        h = 1e-6 * max(1.0, abs(q[k]))
        qp, qm = q.copy(), q.copy()
        qp[k] += h
        qm[k] -= h
        a = ref.reference_all(model, qp, qd, qdd, dps=BDPS)
        b = ref.reference_all(model, qm, qd, qdd, dps=BDPS)
        Vp = a["potential_extension"] + a["potential_bending"] + a["potential_gravity"]
        Vm = b["potential_extension"] + b["potential_bending"] + b["potential_gravity"]
        grad[k] = (Vp - Vm) / (2 * h)
    want = out["extension"] + out["bending"] + out["gravity"]
    assert _rel(grad, want) < 1e-6
    # damping from the Rayleigh function D = 1/2 c (d kappa/dt)^2
    for i, s in enumerate(model["segments"]):
        r, rd = q[3 * i + 1], qd[3 * i + 1]
        assert abs(out["damping"][3 * i + 1] - s["damping"] * rd / r ** 4) < 1e-14 * abs(
            s["damping"] * rd / r ** 4)
        assert out["damping"][3 * i] == 0 and out["damping"][3 * i + 2] == 0


# ---------------------------------------------------------------------------- dynamics

@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("n_segments", [1, 2, 3])
def test_lagrange_route_equals_virtual_work_inertia(n_segments):
    rng = np.random.default_rng(400 + n_segments)
    model = ref.random_model(rng, n_segments, random_base=True)
    q, qd, qdd = ref.random_state(rng, model)
    vw = ref.reference_all(model, q, qd, qdd, dps=BDPS)["inertia"]
    lg = ref.reference_lagrange_inertia(model, q, qd, qdd, dps=BDPS)
    assert _rel(lg, vw) < 1e-14
    # and the paper mass model does NOT satisfy it (dm depends on q): the check can fail
    pm = ref.copy_model(model, mass_model="paper")
    vw_p = ref.reference_all(pm, q, qd, qdd, dps=BDPS)["inertia"]
    lg_p = ref.reference_lagrange_inertia(pm, q, qd, qdd, dps=BDPS)
    assert _rel(lg_p, vw_p) > 1e-6


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("mass_model", ["consistent", "paper"])
def test_mass_matrix_columns_kinetic_energy_and_forward_dynamics(mass_model):
    rng = np.random.default_rng(500)
    model = ref.random_model(rng, 2, mass_model=mass_model, random_base=True)
    q, qd, qdd = ref.random_state(rng, model)
    n = 6
    base = ref.reference_all(model, q, qd, np.zeros(n), dps=BDPS)
    H = base["H"]
    assert np.allclose(H, H.T, rtol=0, atol=0)
    assert np.linalg.eigvalsh(H).min() > 0
    # Eq. 40: column k of H = ID(q, qd, e_k) - ID(q, qd, 0)
    for k in range(n):
        ek = np.zeros(n)
        ek[k] = 1
        col = ref.reference_all(model, q, qd, ek, dps=BDPS)["tau_load"] - base["tau_load"]
        # difference of two large numbers in float64: compare at the float level
        assert np.allclose(col, H[:, k], rtol=0,
                           atol=1e-12 * np.abs(base["tau_load"]).max() + 1e-13 * np.abs(H).max())
    # T = 1/2 qd^T H qd
    assert abs(base["kinetic"] - 0.5 * qd @ H @ qd) < 1e-14 * base["kinetic"]
    T = ref.reference_kinetic_energy(model, q, qd, dps=BDPS)
    assert abs(T - base["kinetic"]) < 1e-14 * base["kinetic"]
    # forward dynamics inverts inverse dynamics
    full = ref.reference_all(model, q, qd, qdd, dps=BDPS)
    qdd_back = ref.reference_forward_dynamics(model, q, qd, full["tau_act"], dps=BDPS)
    # tau_act was rounded to float64; its rounding error (of the size of the large
    # extension forces) propagates through H^{-1} J_act^T: allow a few times that bound
    Ja = full["J_act"]
    bound = 1.2e-16 * np.linalg.norm(np.linalg.solve(H, Ja.T), 2) * np.linalg.norm(full["tau_act"])
    err = np.linalg.norm(qdd_back - qdd)
    assert err < 10 * bound + 1e-15 * np.linalg.norm(qdd), (err, bound)


def test_actuator_jacobian_closed_form():
    rng = np.random.default_rng(9)
    model = ref.random_model(rng, 2)
    q, _, _ = ref.random_state(rng, model)
    J = ref.reference_actuator_jacobian(model, q)
    want = np.zeros((6, 6))
    for i, s in enumerate(model["segments"]):
        th, r, ph = q[3 * i: 3 * i + 3]
        R = s["radius"]
        for j in (1, 2, 3):
            b = 2 * math.pi * j / 3 - ph - math.pi / 6
            row = 3 * i + j - 1
            want[row, 3 * i] = r - R * math.cos(b)
            want[row, 3 * i + 1] = th
            want[row, 3 * i + 2] = -th * R * math.sin(b)
    assert _rel(J, want) < 1e-14


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_reference_converges_in_precision_and_nodes():
    """dps 30 / default nodes against dps 45 / more nodes: the float64-rounded results agree
    to rounding, i.e. the reference is accurate far beyond the 1e-9 of the comparisons."""
    rng = np.random.default_rng(12)
    model = ref.random_model(rng, 3, random_base=True)
    q, qd, qdd = ref.random_state(rng, model)
    q[0] = 3.0          # the largest bending angle we ever use
    a = ref.reference_all(model, q, qd, qdd)
    b = ref.reference_all(model, q, qd, qdd, dps=45, nodes=48)
    for k in ("inertia", "gravity", "tau_load", "H", "tau_act"):
        assert _rel(a[k], b[k]) < 1e-15, k
    assert abs(a["kinetic"] - b["kinetic"]) <= 1e-15 * abs(b["kinetic"])
    assert abs(a["potential"] - b["potential"]) <= 1e-15 * abs(b["potential"])


def test_reference_agrees_with_itself_far_beyond_double():
    """Unrounded values at dps 30 (default nodes, h = 1e-20) against dps 45 (48 nodes,
    h = 1e-27): relative agreement better than 1e-25, so the 1e-9 comparisons measure only
    the code under test."""
    rng = np.random.default_rng(13)
    model = ref.random_model(rng, 2, random_base=True)
    q, qd, qdd = ref.random_state(rng, model)
    q[3] = 3.0
    a = ref.reference_all(model, q, qd, qdd, raw=True)
    b = ref.reference_all(model, q, qd, qdd, dps=45, nodes=48, raw=True)
    with mp.workdps(60):
        for k in ("inertia", "gravity", "tau_load", "H", "tau_act"):
            assert mp.mnorm(a[k] - b[k], 1) < mpf(10) ** -25 * mp.mnorm(b[k], 1), k
        for k in ("kinetic", "potential"):
            assert abs(a[k] - b[k]) < mpf(10) ** -25 * abs(b[k]), k


@pytest.mark.parametrize("th", [1e-6, 1e-3, 3e-2])
def test_one_segment_mass_matrix_near_straight(th):
    """Near-straight segment (r = L / theta large): the reference keeps full accuracy."""
    L = 0.27
    r = L / th
    model = ref.paper_model(1)
    M = model["segments"][0]["mass"]
    H = ref.reference_mass_matrix(model, [th, r, 0.4])
    with mp.workdps(50):
        t = mpf(th)
        rr = mpf(r)
        want = np.zeros((3, 3))
        want[0, 0] = float(M * rr * rr / 3)
        want[1, 1] = float(M * (2 - 2 * mp.sin(t) / t))
        want[2, 2] = float(M * rr * rr * (mpf(3) / 2 - 2 * mp.sin(t) / t + mp.sin(2 * t) / (4 * t)))
        want[0, 1] = want[1, 0] = float(M * rr * (mp.sin(t) - t * mp.cos(t)) / t ** 2)
    for k in range(3):
        for l in range(3):
            if want[k, l] == 0:
                assert abs(H[k, l]) < 1e-25 * np.abs(want).max()
            else:
                assert abs(H[k, l] - want[k, l]) < 1e-14 * abs(want[k, l]), (k, l)


# ============================================================================ bending chart,
# damping models, chart conversions (docs/model.md, "Generalized coordinates and charts")


def _mrel(a, b):
    """Relative difference of two mpmath matrices (1-norm) or scalars."""
    with mp.workdps(120):
        if isinstance(b, mp.matrix):
            nb = mp.mnorm(b, 1)
            return mp.mnorm(a - b, 1) / nb if nb else mp.mnorm(a - b, 1)
        return abs(a - b) / abs(b) if b else abs(a - b)


def _bending_pair(seed, n_segments=2, **kw):
    """A random model in both charts and a generic bending-chart state."""
    rng = np.random.default_rng(seed)
    mq = ref.random_model(rng, n_segments, random_base=True, **kw)
    mu = ref.copy_model(mq, coordinates="bending")
    return rng, mq, mu


def test_S1_C1_are_accurate_everywhere_and_exact_at_zero():
    with mp.workdps(60):
        assert ref._S1C1(mpf(0)) == (1, mpf(1) / 2)
        for s in ("1e-40", "1e-24", "1e-8", "0.01", "0.2499999", "0.25", "0.2500001", "1", "9"):
            s = mpf(s)
            S, C = ref._S1C1(s)
            with mp.workdps(150):
                t = mp.sqrt(s)
                S_want = mp.sin(t) / t
                C_want = (1 - mp.cos(t)) / s
            assert abs(S - S_want) < mpf(10) ** -58 and abs(C - C_want) < mpf(10) ** -58, s


@pytest.mark.parametrize("seed", range(2))
def test_bending_chart_positions_and_frames_equal_the_paper_chart(seed):
    rng, mq, mu = _bending_pair(600 + seed, 3)
    u, _, _ = ref.random_state(rng, mu)
    q = ref.to_paper(u)
    for i in range(3):
        for x in (0.0, 0.25, 0.9, 1.0):
            pu = ref.slice_position(u, i, x, mu)
            pq = ref.slice_position(q, i, x, mq)
            assert np.allclose(pu, pq, rtol=0, atol=1e-15)
    for (Ru, pu), (Rq, pq) in zip(ref.frames(mu, u), ref.frames(mq, q)):
        assert np.allclose(Ru, Rq, rtol=0, atol=1e-15) and np.allclose(pu, pq, rtol=0, atol=1e-15)


def test_bending_chart_straight_segment_is_a_straight_line():
    model = ref.paper_model(2, coordinates="bending", base_rotation=ref.random_rotation(
        np.random.default_rng(1)))
    u = [0.0, 0.0, 0.3, 0.0, 0.0, 0.2]
    R0 = model["base_rotation"]
    for i, off in ((0, 0.0), (1, 0.3)):
        for x in (0.0, 0.4, 1.0):
            want = (off + x * u[3 * i + 2]) * R0[:, 2]
            assert np.allclose(ref.slice_position(u, i, x, model), want, rtol=0, atol=1e-16)
    for R, _p in ref.frames(model, u):
        assert np.array_equal(R, R0)


def test_chart_conversions_round_trip_and_jacobian_closed_form():
    rng = np.random.default_rng(610)
    mu = ref.paper_model(3, coordinates="bending")
    u, ud, udd = ref.random_state(rng, mu, thetas=[1e-6, None, 3.0])
    # round trip at the mp level (in floats, the paper chart's rdot ~ L thetadot / theta^2
    # cancels against theta rdot in Ldot near straight: floats lose ~1e-10 at theta = 1e-6)
    qm = ref.to_paper(u, ud, udd, dps=BDPS, raw=True)
    um = ref.to_bending(*qm, dps=BDPS, raw=True)
    with mp.workdps(3 * BDPS + 20):
        for got, want in zip(um, (u, ud, udd)):
            assert _mrel(mp.matrix(got), mp.matrix(ref._to_mp(want))) < mpf(10) ** -26
    q, qd, qdd = ref.to_paper(u, ud, udd, dps=BDPS)
    assert all(_rel(a, [float(c) for c in b]) == 0 for a, b in zip((q, qd, qdd), qm))
    u2, ud2, udd2 = ref.to_bending(q[3:], qd[3:], qdd[3:], dps=BDPS)
    assert _rel(u2, u[3:]) < 1e-15 and _rel(ud2, ud[3:]) < 1e-15 and _rel(udd2, udd[3:]) < 1e-15
    assert _rel(ref.to_paper(u), q) == 0 and _rel(ref.to_bending(q[3:]), u2) == 0
    # q as docs/model.md writes it
    for i in range(3):
        tx, ty, L = u[3 * i: 3 * i + 3]
        th = math.hypot(tx, ty)
        assert _rel(q[3 * i: 3 * i + 3], [th, L / th, math.atan2(ty, tx)]) < 1e-15
    # dq/du by central differences against its closed form, and qd = J ud
    J = ref.reference_chart_jacobian(u, dps=BDPS)
    want = np.zeros((9, 9))
    for i in range(3):
        tx, ty, L = u[3 * i: 3 * i + 3]
        t2 = tx * tx + ty * ty
        th = math.sqrt(t2)
        want[3 * i: 3 * i + 3, 3 * i: 3 * i + 3] = [
            [tx / th, ty / th, 0],
            [-L * tx / th ** 3, -L * ty / th ** 3, 1 / th],
            [-ty / t2, tx / t2, 0]]
    for i in range(3):
        blk = np.s_[3 * i: 3 * i + 3, 3 * i: 3 * i + 3]
        assert _rel(J[blk], want[blk]) < 1e-15
    assert np.array_equal(J != 0, want != 0)
    assert _rel(qd, J @ ud) < 1e-14
    # the phi path across the branch cut of atan2 (tx < 0, ty ~ 0) is unwrapped
    qq, qqd = ref.to_paper([-0.5, 0.0, 0.3], [0.0, 1.0, 0.0])
    assert abs(qq[2] - math.pi) < 1e-15 and abs(qqd[2] - (-2.0)) < 1e-14
    with pytest.raises(ValueError):
        ref.to_paper([0.0, 0.0, 0.3])


def test_random_state_options():
    rng = np.random.default_rng(620)
    mu = ref.paper_model(4, coordinates="bending")
    u, ud, udd = ref.random_state(rng, mu, thetas=[1e-12, None, 3.0, None], straight=[3])
    th = np.hypot(u[0::3], u[1::3])
    assert abs(th[0] - 1e-12) < 1e-27 and abs(th[2] - 3.0) < 1e-15 and 0.2 < th[1] < 2.5
    assert u[9] == 0 and u[10] == 0 and u[11] > 0
    # the same rng draws with and without the options
    a = ref.random_state(np.random.default_rng(5), mu)
    b = ref.random_state(np.random.default_rng(5), mu, straight=[0])
    assert np.array_equal(a[0][3:], b[0][3:]) and np.array_equal(a[1], b[1])
    # the paper chart: same angles, no straight segments
    mq = ref.paper_model(4)
    q = ref.random_state(np.random.default_rng(5), mq)[0]
    assert _rel(ref.to_bending(q), a[0]) < 1e-15
    with pytest.raises(ValueError):
        ref.random_state(rng, mq, straight=[0])
    assert ref.paper_model(1)["coordinates"] == "paper"
    assert ref.paper_model(1)["damping_model"] == "paper"
    with pytest.raises(ValueError):
        ref.paper_model(1, coordinates="polar")
    with pytest.raises(ValueError):
        ref.paper_model(1, damping_model="viscous")


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("damping_model,mass_model,seed", [
    ("paper", "consistent", 0), ("isotropic", "paper", 1)])
def test_covariance_between_the_charts(damping_model, mass_model, seed):
    """H_u = J^T H_q J, tau_u = J^T tau_q (every load term), J_act,u = J_act,q J, and the
    chart-free quantities (tau_act, T, V, D) equal, at the unrounded mp level."""
    rng, mq, mu = _bending_pair(630 + seed, damping_model=damping_model, mass_model=mass_model)
    u, ud, udd = ref.random_state(rng, mu)
    q, qd, qdd = ref.to_paper(u, ud, udd, dps=BDPS, raw=True)
    J = ref.reference_chart_jacobian(u, dps=BDPS, raw=True)
    a = ref.reference_all(mu, u, ud, udd, dps=BDPS, raw=True)
    b = ref.reference_all(mq, q, qd, qdd, dps=BDPS, raw=True)
    with mp.workdps(3 * BDPS + 20):
        for k in ("inertia", "gravity", "extension", "bending", "damping", "tau_load"):
            assert _mrel(a[k], J.T * b[k]) < mpf(10) ** -24, k
        assert _mrel(a["H"], J.T * b["H"] * J) < mpf(10) ** -24
        assert _mrel(a["J_act"], b["J_act"] * J) < mpf(10) ** -24
        for k in ("tau_act", "kinetic", "potential", "dissipation"):
            assert _mrel(a[k], b[k]) < mpf(10) ** -24, k
    # the float API gives the same (H at float rounding); forward dynamics with the exact
    # tau_act returns udd; the damping power is 2 D
    fa = ref.reference_all(mu, u, ud, udd, tau_act=a["tau_act"], dps=BDPS)
    assert _rel(fa["qdd_fd"], udd) < 1e-15
    assert abs(ud @ fa["damping"] - 2 * fa["dissipation"]) < 1e-14 * fa["dissipation"]
    Jf = ref.reference_chart_jacobian(u)
    Hq = ref.reference_mass_matrix(mq, ref.to_paper(u), dps=BDPS)
    assert _rel(fa["H"], Jf.T @ Hq @ Jf) < 1e-14
    # T = 1/2 ud^T H ud in the bending chart too
    assert abs(fa["kinetic"] - 0.5 * ud @ fa["H"] @ ud) < 1e-14 * fa["kinetic"]


@pytest.mark.parametrize("mass_model,random_base", [("consistent", False), ("paper", True)])
def test_straight_one_segment_mass_matrix(mass_model, random_base):
    """docs/model.md: at tx = ty = 0, dp/dtx = L x^2/2 x_1, dp/dty = L x^2/2 y_1, dp/dL = x z_1, so
    H = M diag(L^2/20, L^2/20, 1/3) (consistent) or (M/L) diag(...) (paper mass model)."""
    M, L = 0.37, 0.29
    R0 = ref.random_rotation(np.random.default_rng(2)) if random_base else np.eye(3)
    model = ref.paper_model(1, mass=M, mass_model=mass_model, coordinates="bending",
                            base_rotation=R0)
    H = ref.reference_all(model, [0.0, 0.0, L], np.zeros(3), np.zeros(3), dps=BDPS,
                          raw=True)["H"]
    f = M if mass_model == "consistent" else M / L
    want = [f * L * L / 20, f * L * L / 20, f / 3]
    with mp.workdps(3 * BDPS + 20):
        for k in range(3):
            assert abs(H[k, k] - mpf(want[k])) < 1e-15 * want[k]
            for l in range(3):
                if l != k:   # exactly 0 but for a float base rotation's x.z ~ 1e-16
                    assert abs(H[k, l]) < (1e-15 * f * L if random_base else mpf(10) ** -40)
    # and the slice Jacobian itself, by mpmath.diff (independent of the central differences)
    for x in (0.3, 1.0):
        Js = ref.reference_slice_jacobian(model, [0.0, 0.0, L], 0, x, dps=BDPS)
        want_J = np.column_stack([L * x * x / 2 * R0[:, 0], L * x * x / 2 * R0[:, 1], x * R0[:, 2]])
        assert np.allclose(Js, want_J, rtol=0, atol=1e-16)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_bending_chart_lagrange_route_equals_virtual_work_inertia_through_straight():
    rng = np.random.default_rng(640)
    model = ref.random_model(rng, 2, random_base=True, coordinates="bending")
    u, ud, udd = ref.random_state(rng, model, straight=[0])
    out = ref.reference_all(model, u, ud, udd, dps=BDPS)
    lg = ref.reference_lagrange_inertia(model, u, ud, udd, dps=BDPS)
    assert _rel(lg, out["inertia"]) < 1e-14
    # paper damping (the default) at exactly straight: taken as 0
    assert model["damping_model"] == "paper" and not out["damping"][:3].any()
    assert out["damping"][3:].any()


def test_bending_chart_actuator_jacobian_is_constant_closed_form():
    rng = np.random.default_rng(650)
    model = ref.random_model(rng, 2, coordinates="bending")
    want = np.zeros((6, 6))
    for i, s in enumerate(model["segments"]):
        for j in (1, 2, 3):
            b = 2 * math.pi * j / 3 - math.pi / 6
            want[3 * i + j - 1, 3 * i: 3 * i + 3] = [-s["radius"] * math.cos(b),
                                                      -s["radius"] * math.sin(b), 1.0]
    for kw in (dict(), dict(straight=[0, 1]), dict(thetas=[1e-12, 3.0])):
        u, _, _ = ref.random_state(rng, model, **kw)
        J = ref.reference_actuator_jacobian(model, u, dps=BDPS)
        assert np.allclose(J, want, rtol=0, atol=1e-16)
        assert np.linalg.cond(J) < 100


def _local_loads(model, q, qd, dps=BDPS):
    """The reference's numerically differentiated ext, bnd, dmp and D (floats)."""
    ctx = ref._Ctx(dps)
    with mp.workdps(ctx.wp):
        ext, bnd, dmp, D = ref._numeric_loads(model, ref._to_mp(q), ref._to_mp(qd), ctx)
        return (np.array([float(v) for v in ext]), np.array([float(v) for v in bnd]),
                np.array([float(v) for v in dmp]), float(D))


@pytest.mark.parametrize("damping_model", ["paper", "isotropic"])
def test_paper_chart_numeric_loads_equal_the_closed_forms(damping_model):
    """The numerically differentiated V_ext, V_bnd and D reproduce Eqs. 24, 28, 30 (and
    c phidot / r^2 for the isotropic model) in the paper chart."""
    rng = np.random.default_rng(660)
    model = ref.random_model(rng, 3, damping_model=damping_model)
    for kw in (dict(), dict(thetas=[1e-6, 1e-3, 3.0])):
        q, qd, _ = ref.random_state(rng, model, **kw)
        ext, bnd, dmp, D = _local_loads(model, q, qd)
        with mp.workdps(40):
            ce, cb, cd = ref._closed_form_loads(model, ref._to_mp(q), ref._to_mp(qd))
        assert _rel(ext, [float(v) for v in ce]) < 1e-15
        assert _rel(bnd, [float(v) for v in cb]) < 1e-15
        assert _rel(dmp, [float(v) for v in cd]) < 1e-15
        iso = damping_model == "isotropic"
        D_want = sum(0.5 * s["damping"] * ((qd[3 * i + 1] / q[3 * i + 1] ** 2) ** 2
                                           + iso * (qd[3 * i + 2] / q[3 * i + 1]) ** 2)
                     for i, s in enumerate(model["segments"]))
        assert abs(D - D_want) < 1e-14 * D_want
        assert abs(qd @ dmp - 2 * D) < 1e-14 * D          # Rayleigh: qd . dD/dqd = 2 D
    # reference_all keeps the closed form for (paper chart, paper damping) exactly
    if damping_model == "paper":
        out = ref.reference_all(model, q, qd, np.zeros(9), dps=BDPS)
        r, rd = q[1::3], qd[1::3]
        c = np.array([s["damping"] for s in model["segments"]])
        with mp.workdps(100):
            want = [float(mpf(ci) * mpf(rdi) / mpf(ri) ** 4) for ci, rdi, ri in zip(c, rd, r)]
        assert np.array_equal(out["damping"][1::3], np.array(want))
        assert not out["damping"][0::3].any() and not out["damping"][2::3].any()


@pytest.mark.parametrize("theta", [0.0, 1e-12, 1e-8, 1e-4, 0.1, 1.0, 3.0])
def test_bending_chart_loads_closed_forms(theta):
    """Checks of the numerically differentiated bending-chart loads against the gradients
    worked out by hand:  V_ext -> E A (L - L0)/L0 e_L;  V_bnd -> K (tx, ty, -theta^2/L) / L^2;
    paper damping, kappa = theta/L:  c kappadot (tx/theta, ty/theta, -theta/L) / L (0 at
    theta = 0, bounded by c |kappadot| / L near it);  isotropic, k = (tx, ty)/L:
    c (kd_x, kd_y, -(kd . (tx, ty))/L) / L with kd = (txd, tyd)/L - (tx, ty) Ld/L^2.
    Damping power: ud . tau_dmp = 2 D for both models."""
    rng = np.random.default_rng(670)
    for dm in ("paper", "isotropic"):
        model = ref.random_model(rng, 1, coordinates="bending", damping_model=dm)
        s = model["segments"][0]
        u, ud, _ = ref.random_state(rng, model, thetas=[theta])
        ext, bnd, dmp, D = _local_loads(model, u, ud)
        tx, ty, L = u
        txd, tyd, Ld = ud
        EA = s["youngs_modulus"] * math.pi * s["radius"] ** 2
        assert _rel(ext, [0, 0, EA * (L - s["rest_length"]) / s["rest_length"]]) < 1e-15
        K, c = s["bending_stiffness"], s["damping"]
        bnd_want = np.array([K * tx / L ** 2, K * ty / L ** 2, -K * (tx * tx + ty * ty) / L ** 3])
        assert np.allclose(bnd, bnd_want, rtol=1e-15, atol=1e-16 * K / L ** 2)
        th = math.hypot(tx, ty)
        if dm == "paper":
            if theta == 0:
                assert np.array_equal(dmp, np.zeros(3)) and D == 0
                continue
            kd = (tx * txd + ty * tyd) / (th * L) - th * Ld / L ** 2
            want = c * kd / L * np.array([tx / th, ty / th, -th / L])
            # bounded as theta -> 0 (by a bound that does not depend on the direction)
            bound = c / L * (math.hypot(txd, tyd) / L + th * abs(Ld) / L ** 2) * math.hypot(
                1, th / L)
            assert np.linalg.norm(dmp) <= bound * (1 + 1e-14)
            D_want = c * kd * kd / 2
        else:
            kx = txd / L - tx * Ld / L ** 2
            ky = tyd / L - ty * Ld / L ** 2
            want = c / L * np.array([kx, ky, -(kx * tx + ky * ty) / L])
            D_want = c * (kx * kx + ky * ky) / 2
        assert np.allclose(dmp, want, rtol=1e-14, atol=1e-15 * np.abs(want).max())
        assert abs(D - D_want) < 1e-14 * D_want
        assert abs(ud @ dmp - 2 * D) < 1e-14 * D


def test_bending_chart_reference_accuracy_near_straight():
    """Unrounded dps 20 against dps 30: ~1e-28 relative (and the gravity / inertia integrals
    ~1e-31), also with one segment exactly straight and one at theta = 1e-12."""
    rng = np.random.default_rng(680)
    model = ref.random_model(rng, 2, random_base=True, coordinates="bending",
                             damping_model="isotropic")
    u, ud, udd = ref.random_state(rng, model, thetas=[0.0, 1e-12])
    a = ref.reference_all(model, u, ud, udd, dps=BDPS, raw=True)
    b = ref.reference_all(model, u, ud, udd, dps=30, raw=True)
    with mp.workdps(60):
        for k in ("inertia", "gravity", "extension", "bending", "damping", "tau_load", "H",
                  "tau_act", "J_act", "kinetic", "potential", "dissipation"):
            assert _mrel(a[k], b[k]) < mpf(10) ** -26, k
