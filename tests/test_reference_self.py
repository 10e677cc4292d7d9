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


@pytest.mark.parametrize("mass_model", ["consistent", "paper"])
def test_total_mass_via_uniform_translation(mass_model):
    """Gravity load along r when the whole robot ... simpler: a pure translation of the base
    is not a coordinate, so check total mass through V_gvt with a shifted base position:
    V_gvt(p_base + d) - V_gvt(p_base) = -g.d * total mass."""
    rng = np.random.default_rng(3)
    model = ref.random_model(rng, 3, mass_model=mass_model, random_base=True)
    q, qd, _ = ref.random_state(rng, model)
    d = np.array([0.3, -0.2, 0.5])
    _, V0 = ref.reference_energy(model, q, qd)
    m2 = ref.copy_model(model, base_position=model["base_position"] + d)
    _, V1 = ref.reference_energy(m2, q, qd)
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


def test_closed_form_loads_are_gradients_of_the_potentials():
    rng = np.random.default_rng(11)
    model = ref.random_model(rng, 2)
    q, qd, qdd = ref.random_state(rng, model)
    out = ref.reference_all(model, q, qd, qdd)
    grad = np.zeros(6)
    for k in range(6):
        h = 1e-6 * max(1.0, abs(q[k]))
        qp, qm = q.copy(), q.copy()
        qp[k] += h
        qm[k] -= h
        a = ref.reference_all(model, qp, qd, qdd)
        b = ref.reference_all(model, qm, qd, qdd)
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

@pytest.mark.parametrize("n_segments", [1, 2, 3])
def test_lagrange_route_equals_virtual_work_inertia(n_segments):
    rng = np.random.default_rng(400 + n_segments)
    model = ref.random_model(rng, n_segments, random_base=True)
    q, qd, qdd = ref.random_state(rng, model)
    vw = ref.reference_all(model, q, qd, qdd)["inertia"]
    lg = ref.reference_lagrange_inertia(model, q, qd, qdd)
    assert _rel(lg, vw) < 1e-14
    # and the paper mass model does NOT satisfy it (dm depends on q): the check can fail
    pm = ref.copy_model(model, mass_model="paper")
    vw_p = ref.reference_all(pm, q, qd, qdd)["inertia"]
    lg_p = ref.reference_lagrange_inertia(pm, q, qd, qdd)
    assert _rel(lg_p, vw_p) > 1e-6


@pytest.mark.parametrize("mass_model", ["consistent", "paper"])
def test_mass_matrix_columns_kinetic_energy_and_forward_dynamics(mass_model):
    rng = np.random.default_rng(500)
    model = ref.random_model(rng, 2, mass_model=mass_model, random_base=True)
    q, qd, qdd = ref.random_state(rng, model)
    n = 6
    base = ref.reference_all(model, q, qd, np.zeros(n))
    H = base["H"]
    assert np.allclose(H, H.T, rtol=0, atol=0)
    assert np.linalg.eigvalsh(H).min() > 0
    # Eq. 40: column k of H = ID(q, qd, e_k) - ID(q, qd, 0)
    for k in range(n):
        ek = np.zeros(n)
        ek[k] = 1
        col = ref.reference_all(model, q, qd, ek)["tau_load"] - base["tau_load"]
        # difference of two large numbers in float64: compare at the float level
        assert np.allclose(col, H[:, k], rtol=0,
                           atol=1e-12 * np.abs(base["tau_load"]).max() + 1e-13 * np.abs(H).max())
    # T = 1/2 qd^T H qd
    assert abs(base["kinetic"] - 0.5 * qd @ H @ qd) < 1e-14 * base["kinetic"]
    assert abs(ref.reference_kinetic_energy(model, q, qd) - base["kinetic"]) < 1e-14 * base["kinetic"]
    # forward dynamics inverts inverse dynamics
    full = ref.reference_all(model, q, qd, qdd)
    qdd_back = ref.reference_forward_dynamics(model, q, qd, full["tau_act"])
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
