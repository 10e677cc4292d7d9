"""Independent, slow, high-precision reference for ccdyn.

Built only from the slice positions and load formulas of MODEL.md; it shares no code with
the project (no ccdyn_gen / ccdyn_derive / ccdyn_kernels imports).  Everything is evaluated
with mpmath:

* positions p_i(x) follow MODEL.md literally (frames, bhat, a, b, c, Rot(s, theta)),
  with 1 - cos(t) written as the versine 2 sin^2(t/2);
* slice Jacobians J_i(x) = dp_i(x)/dq are central differences in q, slice accelerations
  are second central differences in time along q(t) = q + qd t + qdd t^2 / 2, both at a
  working precision of about 3*dps + 20 digits with step h = 10^-(dps/2 + 5), so that
  truncation (~h^2) and round-off (~10^-wp / h^k, k <= 3 for the nested Lagrange route)
  are both far below 10^-dps;
* integrals over x in [0, 1] use Gauss-Legendre nodes computed here by Newton iteration
  (the integrands are polynomials in x times trigonometric functions of theta_i x, so
  ~0.8*dps + 4 nodes integrate them to ~dps digits for theta_i <= 3).

Results are returned as numpy float64 arrays (the high-precision values are rounded once at
the end), so a comparison at 1e-9 relative is dominated entirely by the code under test.
"""

from __future__ import annotations

import copy
import math

import mpmath
import numpy as np
from mpmath import mp, mpf

DEFAULT_DPS = 30

PAPER_SEGMENT = dict(
    radius=0.0325,
    rest_length=0.24,
    youngs_modulus=15e6,
    bending_stiffness=0.25,
    mass=0.255,
    damping=0.05,
)
SEGMENT_KEYS = tuple(PAPER_SEGMENT)
PAPER_GRAVITY = (0.0, -9.8067, 0.0)


# --------------------------------------------------------------------------------------
# model description
# --------------------------------------------------------------------------------------

def make_model(segments, gravity=PAPER_GRAVITY, base_rotation=None, base_position=None,
               mass_model="consistent"):
    """A plain dict describing the robot (all numbers are kept as Python floats)."""
    segs = []
    for s in segments:
        missing = set(SEGMENT_KEYS) - set(s)
        if missing:
            raise ValueError(f"segment lacks {sorted(missing)}")
        segs.append({k: float(s[k]) for k in SEGMENT_KEYS})
    if base_rotation is None:
        base_rotation = np.eye(3)
    if base_position is None:
        base_position = np.zeros(3)
    if mass_model not in ("consistent", "paper"):
        raise ValueError(f"unknown mass model {mass_model!r}")
    return dict(
        segments=segs,
        gravity=np.asarray(gravity, dtype=float).reshape(3).copy(),
        base_rotation=np.asarray(base_rotation, dtype=float).reshape(3, 3).copy(),
        base_position=np.asarray(base_position, dtype=float).reshape(3).copy(),
        mass_model=mass_model,
    )


def paper_model(n_segments=2, **overrides):
    """Table 1 of the paper (identity base, zero base position, consistent mass by default).

    Overrides may be segment keys (applied to every segment) or model keys
    (gravity, base_rotation, base_position, mass_model, segments)."""
    seg = dict(PAPER_SEGMENT)
    model_kw = {}
    for k, v in overrides.items():
        if k in SEGMENT_KEYS:
            seg[k] = v
        elif k in ("gravity", "base_rotation", "base_position", "mass_model", "segments"):
            model_kw[k] = v
        else:
            raise TypeError(f"unknown override {k!r}")
    segments = model_kw.pop("segments", [dict(seg) for _ in range(n_segments)])
    return make_model(segments, **model_kw)


def n_dof(model):
    return 3 * len(model["segments"])


# --------------------------------------------------------------------------------------
# small mp vector helpers (3-vectors as tuples of mpf)
# --------------------------------------------------------------------------------------

def _add(*vs):
    return tuple(sum(c) for c in zip(*vs))


def _scale(s, v):
    return (s * v[0], s * v[1], s * v[2])


def _sub(u, v):
    return (u[0] - v[0], u[1] - v[1], u[2] - v[2])


def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _cross(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _vers(t):
    """1 - cos(t) without cancellation."""
    s = mp.sin(t / 2)
    return 2 * s * s


def _rot_apply(s, t, v):
    """Rot(s, t) v with Rot = I + sin(t) S + (1 - cos t) S^2, S = skew(s)."""
    sv = _cross(s, v)
    ssv = _cross(s, sv)
    return _add(v, _scale(mp.sin(t), sv), _scale(_vers(t), ssv))


def _mpvec(a):
    return tuple(mpf(float(c)) for c in np.asarray(a, dtype=float).reshape(-1))


# --------------------------------------------------------------------------------------
# quadrature
# --------------------------------------------------------------------------------------

_GL_CACHE = {}


def gauss_legendre_01(m, wp):
    """m-point Gauss-Legendre nodes and weights on [0, 1] at wp decimal digits."""
    key = (m, wp)
    if key in _GL_CACHE:
        return _GL_CACHE[key]
    with mp.workdps(wp + 10):
        xs, ws = [], []
        for k in range(1, m + 1):
            x = mp.cos(mp.pi * (k - mpf(1) / 4) / (m + mpf(1) / 2))
            for _ in range(100):
                p0, p1 = mpf(1), x
                for j in range(2, m + 1):
                    p0, p1 = p1, ((2 * j - 1) * x * p1 - (j - 1) * p0) / j
                dp = m * (x * p1 - p0) / (x * x - 1)
                dx = p1 / dp
                x -= dx
                if abs(dx) < mpf(10) ** (-(wp + 8)):
                    break
            p0, p1 = mpf(1), x
            for j in range(2, m + 1):
                p0, p1 = p1, ((2 * j - 1) * x * p1 - (j - 1) * p0) / j
            dp = m * (x * p1 - p0) / (x * x - 1)
            w = 2 / ((1 - x * x) * dp * dp)
            xs.append((1 + x) / 2)
            ws.append(w / 2)
    with mp.workdps(wp):
        out = ([+x for x in xs], [+w for w in ws])   # rounded to wp digits (not mp.dps!)
    _GL_CACHE[key] = out
    return out


def default_nodes(dps):
    return max(12, int(0.8 * dps) + 4)


# --------------------------------------------------------------------------------------
# kinematics (MODEL.md "Frames and positions")
# --------------------------------------------------------------------------------------

def _chain(model, q, xs):
    """Positions of the slices xs (list of mpf in [0, 1]) of every segment.

    q: sequence of mpf, length 3N.  Returns (pts, frames) with pts[i][m] the world position
    of slice xs[m] of segment i, frames[i] = (x_i, y_i, z_i, p_i)."""
    Rb = np.asarray(model["base_rotation"], dtype=float)
    cx = _mpvec(Rb[:, 0])
    cy = _mpvec(Rb[:, 1])
    cz = _mpvec(Rb[:, 2])
    p = _mpvec(model["base_position"])
    pts, frames = [], []
    for i in range(len(model["segments"])):
        th, r, ph = q[3 * i], q[3 * i + 1], q[3 * i + 2]
        frames.append((cx, cy, cz, p))
        cph, sph = mp.cos(ph), mp.sin(ph)
        bh = _add(_scale(cph, cx), _scale(sph, cy))
        s = _add(_scale(-sph, cx), _scale(cph, cy))
        a = _scale(r, cz)
        b = _scale(r, bh)
        # p_i(x) = c_i + sin(theta x) a_i - cos(theta x) b_i  with c_i = p_i + b_i,
        # i.e. p_i + sin(theta x) a_i + (1 - cos(theta x)) b_i
        seg_pts = []
        for x in xs:
            t = th * x
            seg_pts.append(_add(p, _scale(mp.sin(t), a), _scale(_vers(t), b)))
        pts.append(seg_pts)
        # R_{i+1} = Rot(s_i, theta_i) R_i ; p_{i+1} = p_i(1)
        cx, cy, cz = (_rot_apply(s, th, cx), _rot_apply(s, th, cy), _rot_apply(s, th, cz))
        p = _add(p, _scale(mp.sin(th), a), _scale(_vers(th), b))
    frames.append((cx, cy, cz, p))   # tip frame of the last segment
    return pts, frames


def slice_position(q, i, x, model, dps=DEFAULT_DPS):
    """World position (numpy float array (3,)) of slice x in [0, 1] of segment i (0-based)."""
    return np.array([float(c) for c in _slice_position_mp(q, i, x, model, dps)])


def _slice_position_mp(q, i, x, model, dps=DEFAULT_DPS):
    with mp.workdps(max(mp.dps, dps + 10)):   # never below a caller's (e.g. mpmath.diff's)
        qm = [q_ if isinstance(q_, mpf) else mpf(float(q_)) for q_ in q]
        xm = x if isinstance(x, mpf) else mpf(x)
        pts, _ = _chain(model, qm, [xm])
        return pts[i][0]


def frames(model, q, dps=DEFAULT_DPS):
    """[(R_i as 3x3 float array, p_i float (3,))] for i = 1..N+1 (the last is the tip frame)."""
    with mp.workdps(dps + 10):
        qm = [mpf(float(c)) for c in q]
        _, fr = _chain(model, qm, [])
        return [(np.array([[float(c) for c in col] for col in (cx, cy, cz)]).T,
                 np.array([float(c) for c in p])) for (cx, cy, cz, p) in fr]


# --------------------------------------------------------------------------------------
# the core high-precision evaluation
# --------------------------------------------------------------------------------------

class _Ctx:
    """Working precision, finite-difference step and quadrature for one target dps."""

    def __init__(self, dps=DEFAULT_DPS, nodes=None):
        self.dps = dps
        self.wp = 3 * dps + 20
        self.nodes = nodes or default_nodes(dps)
        with mp.workdps(self.wp):
            self.h = mpf(10) ** (-(dps // 2 + 5))
        self.xs, self.ws = gauss_legendre_01(self.nodes, self.wp)


def _dm_weights(model, q):
    """Per segment, the factor f_i with dm_i = f_i dx."""
    out = []
    for i, seg in enumerate(model["segments"]):
        M = mpf(seg["mass"])
        if model["mass_model"] == "consistent":
            out.append(M)
        else:  # "paper": dm = M / (theta r) dx
            out.append(M / (q[3 * i] * q[3 * i + 1]))
    return out


def _to_mp(v):
    return [mpf(float(c)) for c in np.asarray(v, dtype=float).reshape(-1)]


def _kinematic_data(model, q, qd, qdd, ctx, need_acc=True):
    """Slice positions P, Jacobians J (J[i][m][k] 3-vector), velocities V and accelerations A
    at the quadrature nodes, all at working precision (caller sets mp.dps)."""
    n = len(q)
    h = ctx.h
    xs = ctx.xs
    P0, _ = _chain(model, q, xs)
    N = len(P0)
    # Jacobian by central differences in each coordinate
    J = [[[None] * n for _ in xs] for _ in range(N)]
    zero = (mpf(0), mpf(0), mpf(0))
    for k in range(n):
        seg_k = k // 3
        qp = list(q)
        qm = list(q)
        qp[k] += h
        qm[k] -= h
        Pp, _ = _chain(model, qp, xs)
        Pm, _ = _chain(model, qm, xs)
        for i in range(N):
            for m in range(len(xs)):
                if i < seg_k:
                    J[i][m][k] = zero   # (exactly; also true numerically)
                else:
                    J[i][m][k] = _scale(1 / (2 * h), _sub(Pp[i][m], Pm[i][m]))
    A = V = None
    if need_acc:
        qt_p = [q[k] + qd[k] * h + qdd[k] * h * h / 2 for k in range(n)]
        qt_m = [q[k] - qd[k] * h + qdd[k] * h * h / 2 for k in range(n)]
        Pp, _ = _chain(model, qt_p, xs)
        Pm, _ = _chain(model, qt_m, xs)
        A = [[_scale(1 / (h * h), _add(Pp[i][m], Pm[i][m], _scale(-2, P0[i][m])))
              for m in range(len(xs))] for i in range(N)]
        V = [[_scale(1 / (2 * h), _sub(Pp[i][m], Pm[i][m]))
              for m in range(len(xs))] for i in range(N)]
    return P0, J, V, A


def _closed_form_loads(model, q, qd):
    n = len(q)
    ext = [mpf(0)] * n
    bnd = [mpf(0)] * n
    dmp = [mpf(0)] * n
    for i, seg in enumerate(model["segments"]):
        th, r = q[3 * i], q[3 * i + 1]
        rd = qd[3 * i + 1]
        Rr = mpf(seg["radius"])
        L0 = mpf(seg["rest_length"])
        E = mpf(seg["youngs_modulus"])
        K = mpf(seg["bending_stiffness"])
        c = mpf(seg["damping"])
        A = mp.pi * Rr * Rr
        f = E * A * (th * r - L0) / L0
        ext[3 * i] = f * r
        ext[3 * i + 1] = f * th
        bnd[3 * i + 1] = -K / r ** 3
        dmp[3 * i + 1] = c * rd / r ** 4
    return ext, bnd, dmp


def _actuator_lengths(model, q):
    out = []
    for i, seg in enumerate(model["segments"]):
        th, r, ph = q[3 * i], q[3 * i + 1], q[3 * i + 2]
        Rr = mpf(seg["radius"])
        for j in (1, 2, 3):
            out.append(th * (r - Rr * mp.cos(2 * mp.pi * j / 3 - ph - mp.pi / 6)))
    return out


def _actuator_jacobian_mp(model, q, ctx):
    n = len(q)
    h = ctx.h
    Jact = mp.matrix(n, n)
    for k in range(n):
        qp = list(q)
        qm = list(q)
        qp[k] += h
        qm[k] -= h
        lp = _actuator_lengths(model, qp)
        lm = _actuator_lengths(model, qm)
        for row in range(n):
            Jact[row, k] = (lp[row] - lm[row]) / (2 * h)
    return Jact


def _mat_to_np(Mx):
    return np.array([[float(Mx[i, j]) for j in range(Mx.cols)] for i in range(Mx.rows)])


def _vec_to_np(v):
    return np.array([float(c) for c in v])


def reference_all(model, q, qd, qdd, tau_act=None, dps=DEFAULT_DPS, nodes=None, raw=False):
    """Everything at one state, in one pass (numpy float arrays):

    inertia, gravity, extension, bending, damping, tau_load, H, J_act, tau_act
    (= J_act^{-T} tau_load), kinetic, potential, and, if tau_act is given,
    qdd_fd = H^{-1} (J_act^T tau_act - ID(q, qd, 0)).

    raw=True returns the unrounded mpmath values of inertia, gravity, tau_load, H, tau_act,
    kinetic and potential instead (for checking the reference's own accuracy)."""
    ctx = _Ctx(dps, nodes)
    with mp.workdps(ctx.wp):
        q = _to_mp(q)
        qd = _to_mp(qd)
        qdd = _to_mp(qdd)
        n = len(q)
        if n != n_dof(model):
            raise ValueError("q has the wrong length")
        N = n // 3
        P, J, V, A = _kinematic_data(model, q, qd, qdd, ctx)
        dmw = _dm_weights(model, q)
        g = _mpvec(model["gravity"])
        inr = [mpf(0)] * n
        gvt = [mpf(0)] * n
        H = mp.matrix(n, n)
        kin = mpf(0)
        vg = mpf(0)
        for i in range(N):
            for m, w in enumerate(ctx.ws):
                wd = w * dmw[i]
                Jm = J[i][m]
                a = A[i][m]
                for k in range(n):
                    inr[k] += wd * _dot(Jm[k], a)
                    gvt[k] -= wd * _dot(Jm[k], g)
                    for l in range(k, n):
                        H[k, l] += wd * _dot(Jm[k], Jm[l])
                kin += wd * _dot(V[i][m], V[i][m]) / 2
                vg -= wd * _dot(g, P[i][m])
        for k in range(n):
            for l in range(k):
                H[k, l] = H[l, k]
        ext, bnd, dmp = _closed_form_loads(model, q, qd)
        vext = mpf(0)
        vbnd = mpf(0)
        for i, seg in enumerate(model["segments"]):
            th, r = q[3 * i], q[3 * i + 1]
            Rr = mpf(seg["radius"])
            L0 = mpf(seg["rest_length"])
            E = mpf(seg["youngs_modulus"])
            K = mpf(seg["bending_stiffness"])
            vext += E * mp.pi * Rr * Rr * (th * r - L0) ** 2 / (2 * L0)
            vbnd += K / (2 * r * r)
        load = [inr[k] + gvt[k] + ext[k] + bnd[k] + dmp[k] for k in range(n)]
        Jact = _actuator_jacobian_mp(model, q, ctx)
        tact = mp.lu_solve(Jact.T, mp.matrix(load))
        if raw:
            return dict(inertia=mp.matrix(inr), gravity=mp.matrix(gvt), tau_load=mp.matrix(load),
                        H=H, tau_act=tact, kinetic=kin, potential=vg + vext + vbnd)
        out = dict(
            inertia=_vec_to_np(inr), gravity=_vec_to_np(gvt), extension=_vec_to_np(ext),
            bending=_vec_to_np(bnd), damping=_vec_to_np(dmp), tau_load=_vec_to_np(load),
            H=_mat_to_np(H), J_act=_mat_to_np(Jact), tau_act=_vec_to_np(tact),
            kinetic=float(kin), potential=float(vg + vext + vbnd),
            potential_gravity=float(vg), potential_extension=float(vext),
            potential_bending=float(vbnd),
        )
        if tau_act is not None:
            # ID(q, qd, 0) = load - inertia(qdd) + inertia(0); inertia is affine in qdd:
            # inertia(qdd) = H qdd + inertia(0)  ->  ID(q,qd,0) = load - H qdd
            tq = _to_mp(tau_act)
            rhs = Jact.T * mp.matrix(tq) - (mp.matrix(load) - H * mp.matrix(qdd))
            out["qdd_fd"] = _vec_to_np(mp.lu_solve(H, rhs))
        return out


# --------------------------------------------------------------------------------------
# public convenience API (thin wrappers around reference_all / the kinematics)
# --------------------------------------------------------------------------------------

LOAD_KEYS = ("inertia", "gravity", "extension", "bending", "damping")


def reference_load_terms(model, q, qd, qdd, dps=DEFAULT_DPS, nodes=None):
    r = reference_all(model, q, qd, qdd, dps=dps, nodes=nodes)
    return {k: r[k] for k in LOAD_KEYS}


def reference_generalized_forces(model, q, qd, qdd, dps=DEFAULT_DPS, nodes=None):
    return reference_all(model, q, qd, qdd, dps=dps, nodes=nodes)["tau_load"]


def reference_mass_matrix(model, q, dps=DEFAULT_DPS, nodes=None):
    n = n_dof(model)
    return reference_all(model, q, np.zeros(n), np.zeros(n), dps=dps, nodes=nodes)["H"]


def reference_inverse_dynamics(model, q, qd, qdd, dps=DEFAULT_DPS, nodes=None):
    return reference_all(model, q, qd, qdd, dps=dps, nodes=nodes)["tau_act"]


def reference_actuator_jacobian(model, q, dps=DEFAULT_DPS):
    ctx = _Ctx(dps, nodes=12)
    with mp.workdps(ctx.wp):
        return _mat_to_np(_actuator_jacobian_mp(model, _to_mp(q), ctx))


def reference_energy(model, q, qd, dps=DEFAULT_DPS, nodes=None):
    """(kinetic, potential) as floats."""
    n = n_dof(model)
    r = reference_all(model, q, qd, np.zeros(n), dps=dps, nodes=nodes)
    return r["kinetic"], r["potential"]


def reference_forward_dynamics(model, q, qd, tau_act, dps=DEFAULT_DPS, nodes=None):
    n = n_dof(model)
    return reference_all(model, q, qd, np.zeros(n), tau_act=tau_act, dps=dps,
                         nodes=nodes)["qdd_fd"]


def reference_slice_jacobian(model, q, i, x, dps=DEFAULT_DPS):
    """J_i(x) (3 x n float array) by mpmath.diff (an independent differentiation route)."""
    n = n_dof(model)
    with mp.workdps(2 * dps + 10):
        qm = _to_mp(q)
        xm = mpf(x)
        cols = []
        for k in range(n):
            def f(t, k=k):
                qq = list(qm)
                qq[k] = t
                pts, _ = _chain(model, qq, [xm])
                return pts[i][0]
            col = [mpmath.diff(lambda t, c=c: f(t)[c], qm[k]) for c in range(3)]
            cols.append(col)
        return np.array([[float(cols[k][c]) for k in range(n)] for c in range(3)])


def _kinetic_mp(model, q, qd, ctx):
    """T(q, qd) = 1/2 sum_i int |dp_i/dt|^2 dm_i, velocity by a central difference in time."""
    h = ctx.h
    n = len(q)
    Pp, _ = _chain(model, [q[k] + qd[k] * h for k in range(n)], ctx.xs)
    Pm, _ = _chain(model, [q[k] - qd[k] * h for k in range(n)], ctx.xs)
    dmw = _dm_weights(model, q)
    T = mpf(0)
    inv = 1 / (2 * h)
    for i in range(len(Pp)):
        for m, w in enumerate(ctx.ws):
            v = _scale(inv, _sub(Pp[i][m], Pm[i][m]))
            T += w * dmw[i] * _dot(v, v)
    return T / 2


def reference_kinetic_energy(model, q, qd, dps=DEFAULT_DPS, nodes=None):
    ctx = _Ctx(dps, nodes)
    with mp.workdps(ctx.wp):
        return float(_kinetic_mp(model, _to_mp(q), _to_mp(qd), ctx))


def reference_lagrange_inertia(model, q, qd, qdd, dps=DEFAULT_DPS, nodes=None):
    """d/dt dT/dqd - dT/dq along q(t) = q + qd t + qdd t^2/2, qd(t) = qd + qdd t, by nested
    numerical differentiation of T (consistent mass model: the Lagrangian inertia term)."""
    ctx = _Ctx(dps, nodes)
    with mp.workdps(ctx.wp):
        h = ctx.h
        q = _to_mp(q)
        qd = _to_mp(qd)
        qdd = _to_mp(qdd)
        n = len(q)

        def dT_dqd(qq, vv, k):
            vp = list(vv)
            vm = list(vv)
            vp[k] += h
            vm[k] -= h
            return (_kinetic_mp(model, qq, vp, ctx) - _kinetic_mp(model, qq, vm, ctx)) / (2 * h)

        def dT_dq(qq, vv, k):
            qp = list(qq)
            qm = list(qq)
            qp[k] += h
            qm[k] -= h
            return (_kinetic_mp(model, qp, vv, ctx) - _kinetic_mp(model, qm, vv, ctx)) / (2 * h)

        q_p = [q[k] + qd[k] * h + qdd[k] * h * h / 2 for k in range(n)]
        q_m = [q[k] - qd[k] * h + qdd[k] * h * h / 2 for k in range(n)]
        v_p = [qd[k] + qdd[k] * h for k in range(n)]
        v_m = [qd[k] - qdd[k] * h for k in range(n)]
        out = []
        for k in range(n):
            ddt = (dT_dqd(q_p, v_p, k) - dT_dqd(q_m, v_m, k)) / (2 * h)
            out.append(ddt - dT_dq(q, qd, k))
        return _vec_to_np(out)


def random_rotation(rng):
    """A random proper rotation matrix (float64; orthonormal to ~1e-16)."""
    A = rng.normal(size=(3, 3))
    Q, R = np.linalg.qr(A)
    Q = Q * np.sign(np.diag(R))
    if np.linalg.det(Q) < 0:
        Q[:, 0] = -Q[:, 0]
    return Q


def random_state(rng, model, theta_range=(0.2, 2.5), length_range=(0.6, 1.6), vel_scale=1.0):
    """q, qd, qdd in the non-singular range of MODEL.md / the brief."""
    qs = []
    for seg in model["segments"]:
        th = rng.uniform(*theta_range)
        L = rng.uniform(*length_range) * seg["rest_length"]
        qs += [th, L / th, rng.uniform(-math.pi, math.pi)]
    n = len(qs)
    q = np.array(qs)
    qd = vel_scale * rng.uniform(-1, 1, n)
    qdd = vel_scale * rng.uniform(-1, 1, n)
    # r-rates of order 1 in relative terms: scale rdot / rddot by r (so kappadot ~ 1/r * O(1))
    for i in range(n // 3):
        qd[3 * i + 1] *= q[3 * i + 1] * 0.5
        qdd[3 * i + 1] *= q[3 * i + 1] * 0.5
    return q, qd, qdd


def random_model(rng, n_segments, mass_model="consistent", random_base=False, scale=(0.5, 2.0)):
    segs = []
    for _ in range(n_segments):
        segs.append({k: v * rng.uniform(*scale) for k, v in PAPER_SEGMENT.items()})
    kw = {}
    if random_base:
        kw["base_rotation"] = random_rotation(rng)
        kw["base_position"] = rng.normal(scale=0.3, size=3)
        gdir = rng.normal(size=3)
        kw["gravity"] = 9.8067 * gdir / np.linalg.norm(gdir)
    return make_model(segs, mass_model=mass_model, **kw)


def copy_model(model, **changes):
    m = copy.deepcopy(model)
    m.update(changes)
    return m
