"""Independent, slow, high-precision reference for ccdyn.

Built only from the slice positions and load formulas of docs/model.md; it shares no code with
the project (no ccdyn_gen / ccdyn_derive / ccdyn_kernels imports).  Everything is evaluated
with mpmath:

* positions p_i(x) follow docs/model.md literally (frames, bhat, a, b, c, Rot(s, theta)),
  with 1 - cos(t) written as the versine 2 sin^2(t/2);
* slice Jacobians J_i(x) = dp_i(x)/dq are central differences in q, slice accelerations
  are second central differences in time along q(t) = q + qd t + qdd t^2 / 2, both at a
  working precision of about 3*dps + 20 digits with step h = 10^-(dps/2 + 5), so that
  truncation (~h^2) and round-off (~10^-wp / h^k, k <= 3 for the nested Lagrange route)
  are both far below 10^-dps;
* integrals over x in [0, 1] use Gauss-Legendre nodes computed here by Newton iteration
  (the integrands are polynomials in x times trigonometric functions of theta_i x, so
  ~0.8*dps + 4 nodes integrate them to ~dps digits for theta_i <= 3).

Two charts (model key ``coordinates``):

* "paper" (default): q = [theta_i, r_i, phi_i], positions as above, extension / bending /
  damping loads from docs/model.md's closed forms (Eqs. 24, 28, 30);
* "bending": u = [tx_i, ty_i, L_i] (tx = theta cos phi, ty = theta sin phi, L = theta r),
  positions from docs/model.md's entire-function formulas with S1(s) = sin(sqrt s)/sqrt s and
  C1(s) = (1 - cos sqrt s)/s evaluated by their Taylor series for small s (exact at
  theta = 0); extension, bending and damping loads are numerical derivatives dV/du and
  dD/du-dot of the energies and the dissipation function.

Two damping models (model key ``damping_model``): "paper" (D = 1/2 c kappadot^2, default)
and "isotropic" (D = 1/2 c |d/dt (curvature vector)|^2); in the paper chart the paper model
keeps the closed form c rdot / r^4, otherwise the load is a numerical dD/dqd. Either model
adds the axial damping of the optional segment key ``axial_damping`` (c_a, default 0):
D_ax = c_a Ldot^2 / (2 L0) with L the arc length (Kelvin-Voigt on the strain (L - L0)/L0),
in the paper chart with the paper model in closed form, c_a Ldot / L0 (r, theta, 0) with
Ldot = thetadot r + theta rdot, otherwise from a central difference of L in time, like D.
to_bending / to_paper / reference_chart_jacobian convert states between the charts.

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
# optional segment keys and their defaults (not in the paper)
OPTIONAL_SEGMENT_KEYS = dict(axial_damping=0.0)
SEGMENT_KEYS = tuple(PAPER_SEGMENT) + tuple(OPTIONAL_SEGMENT_KEYS)
PAPER_GRAVITY = (0.0, -9.8067, 0.0)


# --------------------------------------------------------------------------------------
# model description
# --------------------------------------------------------------------------------------

COORDINATES = ("paper", "bending")
DAMPING_MODELS = ("paper", "isotropic")
MODEL_KEYS = ("gravity", "base_rotation", "base_position", "mass_model", "coordinates",
              "damping_model", "slice_inertia", "segments")
SLICE_INERTIA = ("none", "disk")


def make_model(segments, gravity=PAPER_GRAVITY, base_rotation=None, base_position=None,
               mass_model="consistent", coordinates="paper", damping_model="paper",
               slice_inertia="none"):
    """A plain dict describing the robot (all numbers are kept as Python floats).

    slice_inertia: "none" (translational slice inertia only) or "disk": every slice is also a
    thin disk of radius R (the segment's radius) whose frame is the slice frame R(x) =
    Rot(s_i, theta_i x) R_i (docs/model.md), inertia per unit mass R^2/4 about the frame's x and y
    axes and R^2/2 about its z axis (the backbone); T gains 1/2 int w^T I w dm with w the
    slice frame's angular velocity, vee(dR/dt R^T), by central differences of the frames.

    coordinates: "paper" (q = [theta, r, phi] per segment) or "bending"
    (u = [tx, ty, L] per segment, docs/model.md, "Generalized coordinates and charts"); every reference
    function takes and returns states, forces, H, J_act ... in the model's chart.
    damping_model: "paper" (D = 1/2 c kappadot^2) or "isotropic"
    (D = 1/2 c |d/dt (curvature vector)|^2)."""
    segs = []
    for s in segments:
        missing = set(PAPER_SEGMENT) - set(s)
        if missing:
            raise ValueError(f"segment lacks {sorted(missing)}")
        s = {**OPTIONAL_SEGMENT_KEYS, **s}
        segs.append({k: float(s[k]) for k in SEGMENT_KEYS})
    if base_rotation is None:
        base_rotation = np.eye(3)
    if base_position is None:
        base_position = np.zeros(3)
    if mass_model not in ("consistent", "paper"):
        raise ValueError(f"unknown mass model {mass_model!r}")
    if coordinates not in COORDINATES:
        raise ValueError(f"unknown coordinates {coordinates!r}")
    if damping_model not in DAMPING_MODELS:
        raise ValueError(f"unknown damping model {damping_model!r}")
    if slice_inertia not in SLICE_INERTIA:
        raise ValueError(f"unknown slice inertia model {slice_inertia!r}")
    return dict(
        segments=segs,
        gravity=np.asarray(gravity, dtype=float).reshape(3).copy(),
        base_rotation=np.asarray(base_rotation, dtype=float).reshape(3, 3).copy(),
        base_position=np.asarray(base_position, dtype=float).reshape(3).copy(),
        mass_model=mass_model,
        coordinates=coordinates,
        damping_model=damping_model,
        slice_inertia=slice_inertia,
    )


def paper_model(n_segments=2, **overrides):
    """Table 1 of the paper (identity base, zero base position, consistent mass by default).

    Overrides may be segment keys (applied to every segment) or model keys
    (gravity, base_rotation, base_position, mass_model, coordinates, damping_model,
    segments)."""
    seg = {**PAPER_SEGMENT, **OPTIONAL_SEGMENT_KEYS}
    model_kw = {}
    for k, v in overrides.items():
        if k in SEGMENT_KEYS:
            seg[k] = v
        elif k in MODEL_KEYS:
            model_kw[k] = v
        else:
            raise TypeError(f"unknown override {k!r}")
    segments = model_kw.pop("segments", [dict(seg) for _ in range(n_segments)])
    return make_model(segments, **model_kw)


def _chart(model):
    return model.get("coordinates", "paper")


def _damping_model(model):
    return model.get("damping_model", "paper")


def _disks(model):
    return model.get("slice_inertia", "none") == "disk"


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
# kinematics (docs/model.md, "Frames and positions")
# --------------------------------------------------------------------------------------

def _chain(model, q, xs):
    """Positions of the slices xs (list of mpf in [0, 1]) of every segment.

    q: sequence of mpf, length 3N, in the model's chart.  Returns (pts, frames) with
    pts[i][m] the world position of slice xs[m] of segment i, frames[i] = (x_i, y_i, z_i, p_i)."""
    if _chart(model) == "bending":
        return _chain_bending(model, q, xs)
    return _chain_paper(model, q, xs)


def _S1C1(s):
    """(S1(s), C1(s)) = (sin(sqrt s)/sqrt s, (1 - cos sqrt s)/s) for s >= 0, both entire in s,
    at the current mp precision: Taylor series in s for s < 1/4 (exact at s = 0), otherwise
    sin(t)/t and 2 sin^2(t/2)/t^2 (no cancellation), t = sqrt(s)."""
    if s < mpf(1) / 4:
        eps = mpf(2) ** (-mp.prec - 8)
        S = C = mpf(0)
        ts, tc = mpf(1), mpf(1) / 2          # (-s)^k/(2k+1)!, (-s)^k/(2k+2)! at k = 0
        k = 0
        while True:
            S += ts
            C += tc
            if abs(ts) < eps and abs(tc) < eps:
                break
            ts *= -s / ((2 * k + 2) * (2 * k + 3))
            tc *= -s / ((2 * k + 3) * (2 * k + 4))
            k += 1
        return S, C
    t = mp.sqrt(s)
    h = mp.sin(t / 2)
    return mp.sin(t) / t, 2 * h * h / s


def _chain_bending(model, u, xs):
    """docs/model.md, "Generalized coordinates and charts": u = [tx, ty, L] per segment,
    p_i(x) = p_i + L_i [x S1(theta^2 x^2) z_i + x^2 C1(theta^2 x^2) (tx_i x_i + ty_i y_i)],
    R_{i+1} = Rot(w_i) R_i, w_i = tx_i y_i - ty_i x_i, Rot(w) = I + S1 skew(w) + C1 skew(w)^2."""
    Rb = np.asarray(model["base_rotation"], dtype=float)
    cx = _mpvec(Rb[:, 0])
    cy = _mpvec(Rb[:, 1])
    cz = _mpvec(Rb[:, 2])
    p = _mpvec(model["base_position"])
    pts, frames = [], []
    for i in range(len(model["segments"])):
        tx, ty, L = u[3 * i], u[3 * i + 1], u[3 * i + 2]
        frames.append((cx, cy, cz, p))
        th2 = tx * tx + ty * ty
        bv = _add(_scale(tx, cx), _scale(ty, cy))          # theta * bhat_i
        seg_pts = []
        for x in xs:
            S, C = _S1C1(th2 * x * x)
            seg_pts.append(_add(p, _scale(L * x * S, cz), _scale(L * x * x * C, bv)))
        pts.append(seg_pts)
        w = _sub(_scale(tx, cy), _scale(ty, cx))           # theta * s_i
        S, C = _S1C1(th2)

        def rot(v):
            wv = _cross(w, v)
            return _add(v, _scale(S, wv), _scale(C, _cross(w, wv)))

        cx, cy, cz = rot(cx), rot(cy), rot(cz)
        p = _add(p, _scale(L * S, frames[-1][2]), _scale(L * C, bv))
    frames.append((cx, cy, cz, p))   # tip frame of the last segment
    return pts, frames


def _chain_paper(model, q, xs):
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


def _slice_frames(model, q, xs):
    """World columns (e_x, e_y, e_z) of the slice frames R(x) = Rot(s_i, theta_i x) R_i at xs:
    frames[i][m] = (ex, ey, ez). Paper chart: Rot(s, theta x) literally; bending chart: the
    rotation by x w_i, Rot(x w) = I + S1(theta^2 x^2) skew(x w) + C1(theta^2 x^2) skew(x w)^2."""
    _, base = _chain(model, q, [])
    out = []
    bending = _chart(model) == "bending"
    for i in range(len(model["segments"])):
        cx, cy, cz, _p = base[i]
        seg = []
        if bending:
            tx, ty = q[3 * i], q[3 * i + 1]
            w = _sub(_scale(tx, cy), _scale(ty, cx))
            th2 = tx * tx + ty * ty
            for x in xs:
                S, C = _S1C1(th2 * x * x)
                wx = _scale(x, w)

                def rot(v, wx=wx, S=S, C=C):
                    wv = _cross(wx, v)
                    return _add(v, _scale(S, wv), _scale(C, _cross(wx, wv)))

                seg.append((rot(cx), rot(cy), rot(cz)))
        else:
            th, ph = q[3 * i], q[3 * i + 2]
            s = _add(_scale(-mp.sin(ph), cx), _scale(mp.cos(ph), cy))
            for x in xs:
                seg.append(tuple(_rot_apply(s, th * x, c) for c in (cx, cy, cz)))
        out.append(seg)
    return out


def _vee_skew(A, B):
    """vee of the antisymmetric part of sum_c A_c B_c^T (A, B: lists of 3 column vectors),
    e.g. dR/dt R^T -> the angular velocity."""
    M = [[sum(A[c][a] * B[c][b] for c in range(3)) for b in range(3)] for a in range(3)]
    return ((M[2][1] - M[1][2]) / 2, (M[0][2] - M[2][0]) / 2, (M[1][0] - M[0][1]) / 2)


def _disk_inertia_apply(frame, radius, w):
    """I w for the thin disk in slice frame (ex, ey, ez): R^2/4 (w.ex) ex + R^2/4 (w.ey) ey +
    R^2/2 (w.ez) ez, per unit mass."""
    ex, ey, ez = frame
    q4 = radius * radius / 4
    return _add(_scale(q4 * _dot(w, ex), ex), _scale(q4 * _dot(w, ey), ey),
                _scale(2 * q4 * _dot(w, ez), ez))


def _disk_data(model, q, qd, qdd, ctx):
    """At the quadrature nodes: the slice frames F, the angular-velocity Jacobians Jw
    (Jw[i][m][k] = vee(dR/dq_k R^T)), w = vee(dR/dt R^T) and alpha = vee(d2R/dt2 R^T) (the
    symmetric part dR/dt dR/dt^T drops out), by central differences of the frames."""
    n = len(q)
    h = ctx.h
    xs = ctx.xs
    F0 = _slice_frames(model, q, xs)
    N = len(F0)
    Jw = [[[None] * n for _ in xs] for _ in range(N)]
    for k in range(n):
        qp = list(q)
        qm = list(q)
        qp[k] += h
        qm[k] -= h
        Fp, Fm = _slice_frames(model, qp, xs), _slice_frames(model, qm, xs)
        for i in range(N):
            for m in range(len(xs)):
                dR = [_scale(1 / (2 * h), _sub(Fp[i][m][c], Fm[i][m][c])) for c in range(3)]
                Jw[i][m][k] = _vee_skew(dR, F0[i][m])
    qt_p = [q[k] + qd[k] * h + qdd[k] * h * h / 2 for k in range(n)]
    qt_m = [q[k] - qd[k] * h + qdd[k] * h * h / 2 for k in range(n)]
    Fp, Fm = _slice_frames(model, qt_p, xs), _slice_frames(model, qt_m, xs)
    W, AL = [], []
    for i in range(N):
        W.append([])
        AL.append([])
        for m in range(len(xs)):
            Rd = [_scale(1 / (2 * h), _sub(Fp[i][m][c], Fm[i][m][c])) for c in range(3)]
            Rdd = [_scale(1 / (h * h), _add(Fp[i][m][c], Fm[i][m][c],
                                             _scale(-2, F0[i][m][c]))) for c in range(3)]
            W[i].append(_vee_skew(Rd, F0[i][m]))
            AL[i].append(_vee_skew(Rdd, F0[i][m]))
    return F0, Jw, W, AL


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
    bending = _chart(model) == "bending"
    for i, seg in enumerate(model["segments"]):
        M = mpf(seg["mass"])
        if model["mass_model"] == "consistent":
            out.append(M)
        elif bending:  # "paper": dm = M / L dx
            out.append(M / q[3 * i + 2])
        else:  # "paper": dm = M / (theta r) dx
            out.append(M / (q[3 * i] * q[3 * i + 1]))
    return out


def _to_mp(v):
    """A list of mpf.  Floats (and numpy arrays) are taken exactly; mpf entries (e.g. from the
    raw=True conversions) are kept as they are."""
    if isinstance(v, mp.matrix):
        v = [v[k] for k in range(v.rows * v.cols)]
    if isinstance(v, (list, tuple)) and any(isinstance(c, mpf) for c in v):
        return [c if isinstance(c, mpf) else mpf(float(c)) for c in v]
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
    """Paper chart only: docs/model.md's closed forms (Eqs. 24, 28, 30) of the extension, bending
    and damping loads.  With the "isotropic" damping model the damping entry is the gradient
    of D = 1/2 c (rdot^2/r^4 + phidot^2/r^2) (used by the self-tests only)."""
    if _chart(model) != "paper":
        raise ValueError("closed-form loads exist in the paper chart only")
    iso = _damping_model(model) == "isotropic"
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
        if iso:
            dmp[3 * i + 2] = c * qd[3 * i + 2] / r ** 2
        # axial damping: D_ax = c_a Ldot^2 / (2 L0), L = theta r, Ldot = thetadot r + theta rdot
        fa = mpf(seg["axial_damping"]) * (qd[3 * i] * r + th * rd) / L0
        dmp[3 * i] += fa * r
        dmp[3 * i + 1] += fa * th
    return ext, bnd, dmp


def _closed_form_axial_dissipation(model, q, qd):
    """sum_i c_a Ldot_i^2 / (2 L0_i) in the paper chart (Ldot = thetadot r + theta rdot)."""
    return sum(mpf(s["axial_damping"]) * (qd[3 * i] * q[3 * i + 1] + q[3 * i] * qd[3 * i + 1])
               ** 2 / (2 * mpf(s["rest_length"])) for i, s in enumerate(model["segments"]))


def _seg_potentials(chart, seg, qi):
    """(V_ext, V_bnd) of one segment from its three coordinates in the given chart."""
    Rr = mpf(seg["radius"])
    L0 = mpf(seg["rest_length"])
    E = mpf(seg["youngs_modulus"])
    K = mpf(seg["bending_stiffness"])
    if chart == "bending":
        tx, ty, L = qi
        vbnd = K * (tx * tx + ty * ty) / (2 * L * L)
    else:
        th, r, _ph = qi
        L = th * r
        vbnd = K / (2 * r * r)
    vext = E * mp.pi * Rr * Rr * (L - L0) ** 2 / (2 * L0)
    return vext, vbnd


def _seg_curvature(chart, qi):
    """(kappa, (kx, ky)): curvature and curvature vector (in the x_i-y_i plane) of a segment.
    paper chart: (1/r, (cos phi, sin phi)/r);  bending chart: (theta/L, (tx, ty)/L)."""
    if chart == "bending":
        tx, ty, L = qi
        return mp.sqrt(tx * tx + ty * ty) / L, (tx / L, ty / L)
    _th, r, ph = qi
    return 1 / r, (mp.cos(ph) / r, mp.sin(ph) / r)


def _seg_dissipation_fd(chart, damping_model, c, qi, qdi, ht):
    """D_i(q_i, qd_i) with the rate of the curvature (vector) a central difference in time
    along q_i + qd_i t, step ht."""
    qp = [qi[k] + qdi[k] * ht for k in range(3)]
    qm = [qi[k] - qdi[k] * ht for k in range(3)]
    kp, vp = _seg_curvature(chart, qp)
    km, vm = _seg_curvature(chart, qm)
    if damping_model == "paper":
        rate = (kp - km) / (2 * ht)
        return c * rate * rate / 2
    rx = (vp[0] - vm[0]) / (2 * ht)
    ry = (vp[1] - vm[1]) / (2 * ht)
    return c * (rx * rx + ry * ry) / 2


def _seg_arc_length(chart, qi):
    """L_i: theta r (paper chart) or the coordinate L (bending chart)."""
    return qi[2] if chart == "bending" else qi[0] * qi[1]


def _seg_axial_dissipation_fd(chart, ca, L0, qi, qdi, ht):
    """D_ax,i = c_a Ldot^2 / (2 L0), Ldot a central difference in time along q_i + qd_i t."""
    if ca == 0:
        return mpf(0)
    Lp = _seg_arc_length(chart, [qi[k] + qdi[k] * ht for k in range(3)])
    Lm = _seg_arc_length(chart, [qi[k] - qdi[k] * ht for k in range(3)])
    rate = (Lp - Lm) / (2 * ht)
    return ca * rate * rate / (2 * L0)


def _numeric_loads(model, q, qd, ctx):
    """(ext, bnd, dmp, D) in the model's chart by numerical differentiation:
    ext_k = dV_ext/dq_k, bnd_k = dV_bnd/dq_k (central differences, step h max(1, |q_k|)),
    dmp_k = dD/dqd_k (D itself from a central difference in time, then a central difference
    in qd_k; D is quadratic in qd, so the latter is exact up to O(ht^2) terms and round-off).

    Paper damping in the bending chart: kappa = theta / L is not differentiable at
    theta = 0, where docs/model.md takes the force (and here D) as 0; near 0 the time step is
    scaled by theta so the difference never straddles the cone point."""
    chart = _chart(model)
    dmodel = _damping_model(model)
    h = ctx.h
    n = len(q)
    ext = [mpf(0)] * n
    bnd = [mpf(0)] * n
    dmp = [mpf(0)] * n
    D = mpf(0)
    for i, seg in enumerate(model["segments"]):
        qi = list(q[3 * i: 3 * i + 3])
        qdi = list(qd[3 * i: 3 * i + 3])
        for k in range(3):
            st = h * max(1, abs(qi[k]))
            qp = list(qi)
            qm = list(qi)
            qp[k] += st
            qm[k] -= st
            ep, bp = _seg_potentials(chart, seg, qp)
            em, bm = _seg_potentials(chart, seg, qm)
            ext[3 * i + k] = (ep - em) / (2 * st)
            bnd[3 * i + k] = (bp - bm) / (2 * st)
        c = mpf(seg["damping"])
        vscale = max(1, max(abs(v) for v in qdi))
        ht = h / vscale
        eta = vscale / 1000
        ca, L0 = mpf(seg["axial_damping"]), mpf(seg["rest_length"])
        D += _seg_axial_dissipation_fd(chart, ca, L0, qi, qdi, ht)
        for k in range(3):
            vp = list(qdi)
            vm = list(qdi)
            vp[k] += eta
            vm[k] -= eta
            dmp[3 * i + k] += (_seg_axial_dissipation_fd(chart, ca, L0, qi, vp, ht)
                               - _seg_axial_dissipation_fd(chart, ca, L0, qi, vm, ht)) / (2 * eta)
        if chart == "bending" and dmodel == "paper":
            th = mp.sqrt(qi[0] ** 2 + qi[1] ** 2)
            if th == 0:
                continue            # the curvature part of the force (and of D) is 0 here
            ht *= min(1, th)
        D += _seg_dissipation_fd(chart, dmodel, c, qi, qdi, ht)
        for k in range(3):
            vp = list(qdi)
            vm = list(qdi)
            vp[k] += eta
            vm[k] -= eta
            dmp[3 * i + k] += (_seg_dissipation_fd(chart, dmodel, c, qi, vp, ht)
                               - _seg_dissipation_fd(chart, dmodel, c, qi, vm, ht)) / (2 * eta)
    return ext, bnd, dmp, D


def _actuator_lengths(model, q):
    out = []
    bending = _chart(model) == "bending"
    for i, seg in enumerate(model["segments"]):
        Rr = mpf(seg["radius"])
        if bending:
            tx, ty, L = q[3 * i], q[3 * i + 1], q[3 * i + 2]
            for j in (1, 2, 3):
                b = 2 * mp.pi * j / 3 - mp.pi / 6
                out.append(L - Rr * (tx * mp.cos(b) + ty * mp.sin(b)))
            continue
        th, r, ph = q[3 * i], q[3 * i + 1], q[3 * i + 2]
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
    (= J_act^{-T} tau_load), kinetic, potential (and its parts potential_gravity,
    potential_extension, potential_bending), dissipation (the Rayleigh function D), and, if
    tau_act is given, qdd_fd = H^{-1} (J_act^T tau_act - ID(q, qd, 0)).

    q, qd, qdd are in the model's chart (model["coordinates"]), and so is every result.

    raw=True returns the unrounded mpmath values of inertia, gravity, extension, bending,
    damping, tau_load, H, J_act, tau_act, kinetic, potential and dissipation instead (for
    checking the reference's own accuracy); q, qd, qdd may then also be lists of mpf."""
    ctx = _Ctx(dps, nodes)
    with mp.workdps(ctx.wp):
        q = _to_mp(q)
        qd = _to_mp(qd)
        qdd = _to_mp(qdd)
        n = len(q)
        if n != n_dof(model):
            raise ValueError("q has the wrong length")
        if _chart(model) == "bending" and any(q[3 * i + 2] <= 0 for i in range(n // 3)):
            raise ValueError("the bending chart needs L_i > 0")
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
        if _disks(model):
            # the disks: virtual work J_w^T (I alpha + w x I w), H += J_w^T I J_w, T += w.Iw/2
            F, Jw, W, AL = _disk_data(model, q, qd, qdd, ctx)
            for i in range(N):
                Rd = mpf(model["segments"][i]["radius"])
                for m, w in enumerate(ctx.ws):
                    wd = w * dmw[i]
                    fr, om = F[i][m], W[i][m]
                    Iw = _disk_inertia_apply(fr, Rd, om)
                    torque = _add(_disk_inertia_apply(fr, Rd, AL[i][m]), _cross(om, Iw))
                    for k in range(n):
                        inr[k] += wd * _dot(Jw[i][m][k], torque)
                        IJ = _disk_inertia_apply(fr, Rd, Jw[i][m][k])
                        for l in range(k, n):
                            H[k, l] += wd * _dot(Jw[i][m][l], IJ)
                    kin += wd * _dot(om, Iw) / 2
        for k in range(n):
            for l in range(k):
                H[k, l] = H[l, k]
        chart = _chart(model)
        ext, bnd, dmp, diss = _numeric_loads(model, q, qd, ctx)
        if chart == "paper":
            # docs/model.md's closed forms (Eqs. 24, 28; Eq. 30 with the paper damping model)
            ext_c, bnd_c, dmp_c = _closed_form_loads(model, q, qd)
            ext, bnd = ext_c, bnd_c
            if _damping_model(model) == "paper":
                dmp = dmp_c
                diss = sum(mpf(s["damping"]) * (qd[3 * i + 1] / q[3 * i + 1] ** 2) ** 2 / 2
                           for i, s in enumerate(model["segments"]))
                diss += _closed_form_axial_dissipation(model, q, qd)
        vext = mpf(0)
        vbnd = mpf(0)
        for i, seg in enumerate(model["segments"]):
            ve, vb = _seg_potentials(chart, seg, q[3 * i: 3 * i + 3])
            vext += ve
            vbnd += vb
        load = [inr[k] + gvt[k] + ext[k] + bnd[k] + dmp[k] for k in range(n)]
        Jact = _actuator_jacobian_mp(model, q, ctx)
        tact = mp.lu_solve(Jact.T, mp.matrix(load))
        if raw:
            return dict(inertia=mp.matrix(inr), gravity=mp.matrix(gvt), tau_load=mp.matrix(load),
                        H=H, tau_act=tact, kinetic=kin, potential=vg + vext + vbnd,
                        extension=mp.matrix(ext), bending=mp.matrix(bnd),
                        damping=mp.matrix(dmp), dissipation=diss, J_act=Jact)
        out = dict(
            inertia=_vec_to_np(inr), gravity=_vec_to_np(gvt), extension=_vec_to_np(ext),
            bending=_vec_to_np(bnd), damping=_vec_to_np(dmp), tau_load=_vec_to_np(load),
            H=_mat_to_np(H), J_act=_mat_to_np(Jact), tau_act=_vec_to_np(tact),
            kinetic=float(kin), potential=float(vg + vext + vbnd),
            potential_gravity=float(vg), potential_extension=float(vext),
            potential_bending=float(vbnd), dissipation=float(diss),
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
    if _disks(model):   # + int w^T I w dm, w = vee(dR/dt R^T) from the slice frames
        F0 = _slice_frames(model, q, ctx.xs)
        Fp = _slice_frames(model, [q[k] + qd[k] * h for k in range(n)], ctx.xs)
        Fm = _slice_frames(model, [q[k] - qd[k] * h for k in range(n)], ctx.xs)
        for i in range(len(F0)):
            Rd = mpf(model["segments"][i]["radius"])
            for m, w in enumerate(ctx.ws):
                Rdot = [_scale(inv, _sub(Fp[i][m][c], Fm[i][m][c])) for c in range(3)]
                om = _vee_skew(Rdot, F0[i][m])
                T += w * dmw[i] * _dot(om, _disk_inertia_apply(F0[i][m], Rd, om))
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


def random_state(rng, model, theta_range=(0.2, 2.5), length_range=(0.6, 1.6), vel_scale=1.0,
                 thetas=None, straight=()):
    """q, qd, qdd in the non-singular range of docs/model.md, in the model's chart.

    Per segment theta ~ U(theta_range), L = theta r ~ U(length_range) * L0, phi ~ U(-pi, pi);
    in the bending chart the state is u = (theta cos phi, theta sin phi, L).
    thetas: optional sequence (one entry per segment, None = random) of exact bending angles,
    e.g. 0, 1e-12, 1e-8, 1e-4, 0.1, 1, 3; straight: indices of segments made exactly straight
    (tx = ty = 0).  theta = 0 is only possible in the bending chart.
    The random draws do not depend on thetas / straight (same rng sequence as without)."""
    N = len(model["segments"])
    fixed = [None] * N if thetas is None else list(thetas)
    if len(fixed) != N:
        raise ValueError("thetas needs one entry per segment")
    for i in straight:
        fixed[i] = 0.0
    bending = _chart(model) == "bending"
    qs = []
    for i, seg in enumerate(model["segments"]):
        th = rng.uniform(*theta_range)
        L = rng.uniform(*length_range) * seg["rest_length"]
        ph = rng.uniform(-math.pi, math.pi)
        if fixed[i] is not None:
            th = float(fixed[i])
        if bending:
            qs += [th * math.cos(ph), th * math.sin(ph), L]
        else:
            if th <= 0:
                raise ValueError("theta = 0 has no paper-chart coordinates")
            qs += [th, L / th, ph]
    n = len(qs)
    q = np.array(qs)
    qd = vel_scale * rng.uniform(-1, 1, n)
    qdd = vel_scale * rng.uniform(-1, 1, n)
    for i in range(n // 3):
        if bending:
            # length rates of order 1 in relative terms
            qd[3 * i + 2] *= q[3 * i + 2] * 0.5
            qdd[3 * i + 2] *= q[3 * i + 2] * 0.5
        else:
            # r-rates of order 1 in relative terms: scale rdot / rddot by r
            # (so kappadot ~ 1/r * O(1))
            qd[3 * i + 1] *= q[3 * i + 1] * 0.5
            qdd[3 * i + 1] *= q[3 * i + 1] * 0.5
    return q, qd, qdd


def random_model(rng, n_segments, mass_model="consistent", random_base=False, scale=(0.5, 2.0),
                 coordinates="paper", damping_model="paper", slice_inertia="none"):
    segs = []
    for _ in range(n_segments):
        segs.append({k: v * rng.uniform(*scale) for k, v in PAPER_SEGMENT.items()})
    kw = {}
    if random_base:
        kw["base_rotation"] = random_rotation(rng)
        kw["base_position"] = rng.normal(scale=0.3, size=3)
        gdir = rng.normal(size=3)
        kw["gravity"] = 9.8067 * gdir / np.linalg.norm(gdir)
    return make_model(segs, mass_model=mass_model, coordinates=coordinates,
                      damping_model=damping_model, slice_inertia=slice_inertia, **kw)


def copy_model(model, **changes):
    m = copy.deepcopy(model)
    m.update(changes)
    return m


# --------------------------------------------------------------------------------------
# chart conversions (docs/model.md, "Generalized coordinates and charts")
# --------------------------------------------------------------------------------------

def _seg_to_bending(qi):
    th, r, ph = qi
    return [th * mp.cos(ph), th * mp.sin(ph), th * r]


def _seg_to_paper(ui):
    tx, ty, L = ui
    th = mp.sqrt(tx * tx + ty * ty)
    if th == 0:
        raise ValueError("a straight segment (tx = ty = 0) has no paper-chart coordinates")
    return [th, L / th, mp.atan2(ty, tx)]


def _unwrap(val, near, periodic):
    """Shift the periodic entries of val by multiples of 2 pi to lie near `near`."""
    out = list(val)
    for k in periodic:
        out[k] += 2 * mp.pi * mp.nint((near[k] - out[k]) / (2 * mp.pi))
    return out


def _conversion_precision(dps):
    """(working digits, step) of the chart conversions: step 10^-(dps+10), so the truncation
    error (~step^2 relative to each term) is ~10^-(2 dps + 20) and survives the cancellations
    of the paper chart near straight (e.g. Ldot = thetadot r + theta rdot with
    rdot ~ L thetadot / theta^2); 5 dps + 40 digits keep the round-off of the second
    difference (~10^-wp / step^2) as small.  These are cheap, so precision is free here."""
    with mp.workdps(5 * dps + 40):
        return 5 * dps + 40, mpf(10) ** (-(dps + 10))


def _convert(seg_map, periodic, scale_of, x, xd, xdd, dps, raw):
    """Map a state (x, xd, xdd) segment by segment: y = F(x), yd = F'(x) xd,
    ydd = F'(x) xdd + F''(x)[xd, xd], the derivatives as first / second central differences
    in t of F(x + xd t + xdd t^2 / 2) (see _conversion_precision)."""
    wpc, hc = _conversion_precision(dps)
    with mp.workdps(wpc):
        x = _to_mp(x)
        n = len(x)
        if n % 3:
            raise ValueError("state length must be a multiple of 3")
        xd_ = _to_mp(xd) if xd is not None else None
        xdd_ = _to_mp(xdd) if xdd is not None else [mpf(0)] * n
        y, yd, ydd = [], [], []
        for i in range(n // 3):
            xi = x[3 * i: 3 * i + 3]
            y0 = seg_map(xi)
            y += y0
            if xd_ is None:
                continue
            vi = xd_[3 * i: 3 * i + 3]
            ai = xdd_[3 * i: 3 * i + 3]
            hs = hc * scale_of(xi) / max(1, max(abs(c) for c in vi + ai))
            yp = _unwrap(seg_map([xi[k] + vi[k] * hs + ai[k] * hs * hs / 2 for k in range(3)]),
                         y0, periodic)
            ym = _unwrap(seg_map([xi[k] - vi[k] * hs + ai[k] * hs * hs / 2 for k in range(3)]),
                         y0, periodic)
            yd += [(yp[k] - ym[k]) / (2 * hs) for k in range(3)]
            ydd += [(yp[k] - 2 * y0[k] + ym[k]) / (hs * hs) for k in range(3)]
        out = [y]
        if xd is not None:
            out.append(yd)
            if xdd is not None:
                out.append(ydd)
        if not raw:
            out = [_vec_to_np(v) for v in out]
        return out[0] if len(out) == 1 else tuple(out)


def _theta_scale(ui):
    return min(1, mp.sqrt(ui[0] ** 2 + ui[1] ** 2))


def to_bending(q, qd=None, qdd=None, dps=DEFAULT_DPS, raw=False):
    """Paper chart -> bending chart: u = (theta cos phi, theta sin phi, theta r) per segment.

    Returns u, or (u, ud) if qd is given, or (u, ud, udd) if qd and qdd are given, with
    ud = (du/dq) qd and udd = (du/dq) qdd + d2u/dq2 [qd, qd] (float arrays; lists of mpf at
    working precision with raw=True)."""
    return _convert(_seg_to_bending, (), lambda qi: 1, q, qd, qdd, dps, raw)


def to_paper(u, ud=None, udd=None, dps=DEFAULT_DPS, raw=False):
    """Bending chart -> paper chart: theta = |(tx, ty)|, r = L / theta, phi = atan2(ty, tx)
    (needs theta_i > 0).  Returns q, (q, qd) or (q, qd, qdd) as to_bending does, with
    qd = J ud and qdd = J udd + Jdot ud, J = dq/du."""
    return _convert(_seg_to_paper, (2,), _theta_scale, u, ud, udd, dps, raw)


def reference_chart_jacobian(u, dps=DEFAULT_DPS, raw=False):
    """J = dq/du (n x n, block diagonal) at a bending-chart state u with every theta_i > 0,
    by central differences at high precision (step scaled by min(1, theta_i)).
    Its inverse is du/dq at q = to_paper(u)."""
    wpc, hc = _conversion_precision(dps)
    with mp.workdps(wpc):
        u = _to_mp(u)
        n = len(u)
        J = mp.matrix(n, n)
        for i in range(n // 3):
            ui = u[3 * i: 3 * i + 3]
            y0 = _seg_to_paper(ui)
            st = hc * _theta_scale(ui)
            for k in range(3):
                up = list(ui)
                um = list(ui)
                up[k] += st
                um[k] -= st
                yp = _unwrap(_seg_to_paper(up), y0, (2,))
                ym = _unwrap(_seg_to_paper(um), y0, (2,))
                for l in range(3):
                    J[3 * i + l, 3 * i + k] = (yp[l] - ym[l]) / (2 * st)
        return J if raw else _mat_to_np(J)
