"""Rotating slices (lifting the paper's assumption A5): each slice a thin disk of radius R.

The slice at x has the frame R(x) = R_i Rot(s_i, theta_i x) (world), so in the segment's base
frame its orientation is Rot(x) = Rot(s, theta x) (paper chart) = I + A W + B W^2 (bending
chart, W = skew(tx y - ty x), A, B the entire basis functions of :mod:`.charts`). Per unit
mass a thin disk has the inertia D = diag(R^2/4, R^2/4, R^2/2) in the slice frame (two
diameters, then the backbone), and

    T_rot = 1/2 int w(x)^T Rot(x) D Rot(x)^T w(x) dm,   w(x) = omega_i + vee(dRot/dt Rot^T).

Frame vectors instead of angular velocities. With e_k(x) = Rot(x) e_k the slice frame's
columns, de_k/dt = w x e_k, so |de_1/dt|^2 = w_2^2 + w_3^2 etc. (slice-frame components) and

    w^T D w = sum_k c_k |de_k/dt|^2,   c_2 + c_3 = D_1, c_1 + c_3 = D_2, c_1 + c_2 = D_3,

which for the disk (D_3 = D_1 + D_2, the perpendicular-axis theorem) gives c = (R^2/4,
R^2/4, 0). So the disk's rotational energy is the translational energy of two unit
direction vectors e_1(x), e_2(x) carrying the "mass" c_k dm each: vectors that rotate with the
slice but do not translate. Their Jacobian over [delta p_i, delta psi_i, delta q_i] is
[0, -skew(e_k), d e_k/dq], their acceleration d^2 e_k/dt^2 is obtained by differentiating twice
in the moving base frame (gravity and the base point's acceleration do not enter), and both are
linear in the same basis functions as the slice position: e_k(x) = e_k + s_x (s x e_k) +
(1 - c_x) s x (s x e_k) has the x-dependence of p_i(x) - p_i = s_x a + (1 - c_x) b. Hence

    F_rot = m sum_k c_k sum_{a,b} Q_v[a,b] J_{k,a}^T h_{k,b}      (extended 9-vector)
    K_rot = m sum_k c_k sum_{a,b} Q_vv[a,b] J_{k,a}^T J_{k,b}      (extended 9x9)

with the *same* integrals Q_v (and Q_vv = its columns) that the translational terms use, in
both charts: no new integrals, so the series/closed-form switch of each chart carries over
unchanged and nothing divides by theta in the bending chart. The separation is checked, not
assumed (:func:`separation` rebuilds each vector from its parts), and
:func:`check_rotation_lagrange_pointwise` proves that the separated integrand equals the
Lagrange integrand of 1/2 w^T Rot D Rot^T w with w from dRot/dt Rot^T, in each chart.
"""
import random
from functools import lru_cache

import sympy as sp

from . import charts, integrals, kinematics
from . import symbols as S

# the disk's inertia per unit mass in the slice frame: two diameters, then the backbone
DISK_INERTIA = (S.radius ** 2 / 4, S.radius ** 2 / 4, S.radius ** 2 / 2)
SLICE_INERTIA_MODELS = ("none", "disk")


def frame_vector_weights(inertia=DISK_INERTIA):
    """c_k with w^T diag(inertia) w = sum_k c_k |w x e_k|^2 (solved, not typed in)."""
    c = sp.symbols("c_1:4")
    D1, D2, D3 = inertia
    sol = sp.solve([c[1] + c[2] - D1, c[0] + c[2] - D2, c[0] + c[1] - D3], c, dict=True)[0]
    return [sp.simplify(sol[ck]) for ck in c]


def slice_rotation(chart_name):
    """Rot(x) = R_i^T R(x), the slice frame in the base frame, linear in the chart's basis."""
    if chart_name == "paper":
        Sm = kinematics.skew(kinematics.bend_axis)
        sx, cx = sp.sin(S.theta * S.x), sp.cos(S.theta * S.x)
        return sp.eye(3) + sx * Sm + (1 - cx) * Sm * Sm
    W = kinematics.skew(sp.Matrix([-S.ty, S.tx, 0]))
    return sp.eye(3) + charts.A_FUNCTIONS[0] * W + charts.B_FUNCTIONS[0] * W * W


def _jacobian(chart_name, vec):
    return charts.jacobian(charts.CHARTS[chart_name], vec)


def _vector_rate(chart_name, vec):
    return charts.vector_rate(charts.CHARTS[chart_name], vec)


def frame_vector_jacobian(chart_name, vec):
    """3x9 Jacobian of a direction carried by the slice over [dp_i, dpsi_i, dq_i]."""
    return sp.Matrix.hstack(sp.zeros(3), -kinematics.skew(vec), _jacobian(chart_name, vec))


def frame_vector_acceleration(chart_name, vec):
    """d^2 vec/dt^2 (base-frame components; a direction: no translation, no gravity)."""
    return _vector_rate(chart_name, _vector_rate(chart_name, vec))


# the paper chart's regularized basis as monomials x^n sin(theta x)^a cos(theta x)^b:
# f_v = [1, s_x, x c_x, 1 - c_x, x s_x], f_a = [1, s_x, 2x c_x, x c_x, -x^2 s_x, 1 - c_x,
# 2x s_x, x s_x, x^2 c_x] (integrals.f_v, f_a); cos(theta x) alone is 1 - (1 - c_x)
_PAPER_V = {(0, 0, 0): [(0, 1)], (0, 1, 0): [(1, 1)], (0, 0, 1): [(0, 1), (3, -1)],
            (1, 0, 1): [(2, 1)], (1, 1, 0): [(4, 1)]}
_PAPER_A = {(0, 0, 0): [(0, 1)], (0, 1, 0): [(1, 1)], (0, 0, 1): [(0, 1), (5, -1)],
            (1, 0, 1): [(3, 1)], (2, 1, 0): [(4, -1)], (1, 1, 0): [(7, 1)], (2, 0, 1): [(8, 1)]}


def _paper_parts(mat, table, size):
    """mat (entries linear in the paper basis) = sum_k basis[k] parts[k]; checked."""
    sx, cx = sp.Symbol("s_x_"), sp.Symbol("c_x_")
    trig = {sp.sin(S.theta * S.x): sx, sp.cos(S.theta * S.x): cx}
    parts = [sp.zeros(*mat.shape) for _ in range(size)]
    for i in range(mat.rows):
        for j in range(mat.cols):
            entry = sp.expand(sp.expand(mat[i, j]).xreplace(trig))
            if entry == 0:
                continue
            for (n, a, b), coeff in sp.Poly(entry, S.x, sx, cx).terms():
                if (n, a, b) not in table:
                    raise ValueError(f"x^{n} s_x^{a} c_x^{b} is not in the paper basis")
                for k, sign in table[(n, a, b)]:
                    parts[k][i, j] += sign * coeff
    basis = integrals.f_v() if size == 5 else integrals.f_a()
    rebuilt = sum((b * p for b, p in zip(basis, parts)), sp.zeros(*mat.shape))
    assert all(sp.expand(e) == 0 for e in (rebuilt - mat)), "paper-basis separation failed"
    return parts


@lru_cache(maxsize=None)
def separation(chart_name):
    """[(c_k, J parts (over f_v), acceleration parts (over f_a))] for the weighted frame
    vectors e_k (c_k != 0), in the chart's integral basis (the same as the slice position's)."""
    out = []
    Rot = slice_rotation(chart_name)
    for ck, col in zip(frame_vector_weights(), range(3)):
        if ck == 0:
            continue
        e = Rot[:, col]
        J, a = frame_vector_jacobian(chart_name, e), frame_vector_acceleration(chart_name, e)
        if chart_name == "paper":
            out.append((ck, _paper_parts(J, _PAPER_V, 5), _paper_parts(a, _PAPER_A, 9)))
        else:
            sep = charts.separation(chart_name)
            out.append((ck, charts.linear_parts(J, sep.f_v), charts.linear_parts(a, sep.f_a)))
    return tuple(out)


def _vv_columns(chart_name):
    return list(integrals.VV_COLUMNS) if chart_name == "paper" else charts.vv_columns(chart_name)


def rotary_extended_force(chart_name, Q):
    """m sum_k c_k sum_ab Q_v[a,b] J_a^T h_b: the disks' inertia load (extended 9-vector:
    force (zero), moment about the base point, own generalized force)."""
    out = sp.zeros(9, 1)
    for ck, Jp, hp in separation(chart_name):
        for a in range(len(Jp)):
            w = sum((Q[a, b] * hp[b] for b in range(len(hp))), sp.zeros(3, 1))
            out += ck * Jp[a].T * w
    return S.m * out


def rotary_extended_mass_matrix(chart_name, Q):
    """m sum_k c_k sum_ab Q_vv[a,b] J_a^T J_b (9x9): T_rot = 1/2 xi^T K_rot xi."""
    cols = _vv_columns(chart_name)
    out = sp.zeros(9, 9)
    for ck, Jp, _ in separation(chart_name):
        for a in range(len(Jp)):
            for b in range(len(Jp)):
                out += ck * Q[a, cols[b]] * Jp[a].T * Jp[b]
    return S.m * out


# ---- proofs ---------------------------------------------------------------------------------

def slice_angular_velocity(chart_name):
    """w(x) = omega_i + vee(dRot/dt Rot^T), base-frame components (by differentiation)."""
    chart = charts.CHARTS[chart_name]
    Rot = slice_rotation(chart_name)
    W = Rot.applyfunc(lambda e: charts.rate(chart, e)) * Rot.T
    return S.omega + sp.Matrix([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / 2


def rotational_kinetic_density(chart_name):
    """1/2 w^T Rot D Rot^T w per unit mass (the definition, before any rewriting)."""
    Rot = slice_rotation(chart_name)
    w = slice_angular_velocity(chart_name)
    return (w.T * Rot * sp.diag(*DISK_INERTIA) * Rot.T * w)[0] / 2


def _closed(chart_name, expr):
    if chart_name == "paper":
        return expr
    theta = sp.sqrt(S.tx ** 2 + S.ty ** 2)   # symbols replaced: xreplace (subs is far slower)
    return expr.xreplace(charts.entire_closed_forms()).xreplace({S.theta: theta})


def _random_point(chart_name, rng, digits=40):
    """A random state as high-precision Floats (so that sin, cos evaluate at once)."""
    chart = charts.CHARTS[chart_name]
    pt = {}
    for sym in list(chart.q) + list(chart.qd) + list(chart.qdd) + list(S.omega) + list(S.alpha):
        lo, hi = (0.1, 1.0) if sym in (S.r, S.L) else (-1.5, 1.5)
        if sym == S.theta:
            lo, hi = 0.2, 2.5
        pt[sym] = sp.Float(rng.uniform(lo, hi), digits)
    pt[S.x] = sp.Float(rng.uniform(0.05, 1.0), digits)
    pt[S.radius] = sp.Float(rng.uniform(0.01, 0.1), digits)
    pt[S.m] = sp.Float(1, digits)
    if chart_name != "paper":
        pt[S.theta] = sp.sqrt(pt[S.tx] ** 2 + pt[S.ty] ** 2)
    return pt


def numeric_residuals(chart_name, exprs, samples, seed, tol=1e-20):
    """|expr| (30 digits) at random states, those above tol: the residuals of an identity."""
    rng = random.Random(seed)
    out = []
    closed = [_closed(chart_name, e) for e in exprs]
    for _ in range(samples):
        pt = _random_point(chart_name, rng)
        values = [abs(sp.N(e.xreplace(pt), 30)) for e in closed]
        out += [v for v in values if v > tol]
    return out


def check_frame_vector_energy(chart_name, samples=3, seed=11):
    """1/2 w^T Rot D Rot^T w = 1/2 sum_k c_k |de_k/dt|^2 with w from dRot/dt Rot^T and a
    rotating base (omega != 0), at random states (30 digits; residuals above 1e-20)."""
    Rot = slice_rotation(chart_name)
    frame = sum((ck * (lambda v: (v.T * v)[0])(_vector_rate(chart_name, Rot[:, k]))
                 for k, ck in enumerate(frame_vector_weights())), sp.S.Zero) / 2
    return numeric_residuals(chart_name, [rotational_kinetic_density(chart_name) - frame],
                              samples, seed)


def check_rotation_lagrange_pointwise(chart_name, samples=3, seed=12, digits=30):
    """Fixed base, m = 1: the separated integrand sum_k c_k sum_ab f_v,a f_a,b J_a^T h_b (own
    rows) equals d/dt dT/dqd - dT/dq of T = 1/2 w^T Rot D Rot^T w (w from dRot/dt Rot^T, the
    definition) at every x. At random states: the separated side from the derived parts, the
    Lagrange side by mpmath's numerical differentiation of T at 50 digits along
    q(t) = q + qd t + qdd t^2/2 (the bending chart through the closed forms of its basis
    functions). Residuals above 1e-20 (relative) are returned."""
    import mpmath
    chart = charts.CHARTS[chart_name]
    if chart_name == "paper":
        fv, fa = integrals.f_v(), integrals.f_a()
    else:
        sep = charts.separation(chart_name)
        fv, fa = sep.f_v, sep.f_a
    fixed = {s: 0 for s in list(S.omega) + list(S.alpha) + list(S.accel)}
    separated = []
    for ck, Jp, hp in separation(chart_name):
        separated.append((ck, [J[:, 6:].T for J in Jp], [h.subs(fixed) for h in hp]))
    T = _closed(chart_name, rotational_kinetic_density(chart_name).subs(fixed))
    args = list(chart.q) + list(chart.qd) + [S.x, S.radius]
    T_fn = sp.lambdify(args, T, modules="mpmath", cse=True)
    total = sp.zeros(3, 1)
    for ck, Jt, hp in separated:
        for a, Ja in enumerate(Jt):
            for b, hb in enumerate(hp):
                total += ck * fv[a] * fa[b] * Ja * hb
    total = [_closed(chart_name, e) for e in total]
    rng = random.Random(seed)
    out = []
    with mpmath.workdps(50):
        for _ in range(samples):
            pt = _random_point(chart_name, rng)
            q0 = [mpmath.mpf(str(pt[c])) for c in chart.q]
            v0 = [mpmath.mpf(str(pt[c])) for c in chart.qd]
            a0 = [mpmath.mpf(str(pt[c])) for c in chart.qdd]
            xr = [mpmath.mpf(str(pt[S.x])), mpmath.mpf(str(pt[S.radius]))]

            def T_at(q, v):
                return T_fn(*q, *v, *xr)

            def momentum(j, t):
                q = [q0[k] + v0[k] * t + a0[k] * t ** 2 / 2 for k in range(3)]
                v = [v0[k] + a0[k] * t for k in range(3)]
                return mpmath.diff(lambda s: T_at(q, [v[k] + (s if k == j else 0)
                                                      for k in range(3)]), 0)

            lagrange = []
            for j in range(3):
                dpdt = mpmath.diff(lambda t: momentum(j, t), 0)
                dTdq = mpmath.diff(lambda s: T_at([q0[k] + (s if k == j else 0)
                                                   for k in range(3)], v0), 0)
                lagrange.append(dpdt - dTdq)
            sep_values = [mpmath.mpf(str(sp.N(e.xreplace(pt), digits))) for e in total]
            scale = max(abs(v) for v in lagrange) + mpmath.mpf(10) ** -30
            out += [float(abs(u - v) / scale) for u, v in zip(sep_values, lagrange)
                    if abs(u - v) / scale > 1e-20]
    return out


def check_rotation_lagrange_integrated(samples=2, digits=30, seed=13, q_v=None):
    """Paper chart, fixed base: closed-form F_rot (own rows) vs d/dt dT/dqd - dT/dq with
    T = 1/2 qd^T K_rot qd, K_rot from the derived closed-form Q_vv; max relative residual
    (30 digits). ``q_v`` (used in F_rot) defaults to the derived Q_v; tests corrupt it."""
    Qc = integrals.q_v("regularized")
    Qf = Qc if q_v is None else q_v
    fixed = {s: 0 for s in list(S.omega) + list(S.alpha) + list(S.accel)}
    force = rotary_extended_force("paper", Qf)[6:, 0].subs(fixed)
    K = rotary_extended_mass_matrix("paper", Qc)[6:, 6:]
    T = (S.qd.T * K * S.qd)[0] / 2
    lagrange = sp.Matrix([kinematics.rate(sp.diff(T, v)) - sp.diff(T, c)
                          for c, v in zip(S.q, S.qd)]).subs(fixed)
    rng = random.Random(seed)
    worst = 0.0
    for _ in range(samples):
        pt = _random_point("paper", rng)
        a = force.xreplace(pt).evalf(digits)
        b = lagrange.xreplace(pt).evalf(digits)
        scale = max(abs(v) for v in b) + 1e-30
        worst = max(worst, float(max(abs(u - v) for u, v in zip(a, b)) / scale))
    return worst


def run_checks():
    return {
        "disk: w^T D w = sum c_k |de_k/dt|^2, moving base (paper chart)":
            check_frame_vector_energy("paper"),
        "disk: w^T D w = sum c_k |de_k/dt|^2, moving base (bending chart)":
            check_frame_vector_energy("bending"),
        "disk: separated integrand = Lagrange integrand of 1/2 w^T I w (paper chart)":
            check_rotation_lagrange_pointwise("paper"),
        "disk: separated integrand = Lagrange integrand of 1/2 w^T I w (bending chart)":
            check_rotation_lagrange_pointwise("bending"),
    }
