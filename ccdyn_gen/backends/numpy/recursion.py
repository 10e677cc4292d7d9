"""The recursion of Algorithm 1 in NumPy, over any number of segments, for every chart.

Hand-written; it combines the generated per-segment kernels (``ccdyn_kernels.kernels``)
exactly as the C library does (``ccdyn_gen/backends/c/csrc/``: ``ccdyn_recursion.c``,
``ccdyn_mass_matrix.c``, ``ccdyn_forward_dynamics.c``): a forward pass for the frames' motion, a
backward pass for the wrenches, H = sum_i E_i^T K_i E_i, Cholesky forward dynamics. Needs
only NumPy (no SymPy, no compiler). Every function takes leading batch axes, (..., n) with
n = 3 N for N segments, three coordinates per segment in the chart that p names.

The parameter vector ``p`` (shared by the batch) and the ``ext`` array are laid out as
ccdyn_gen/core/layout.py says.
"""
from types import SimpleNamespace

import numpy

from ccdyn_kernels import kernels as k

from ...core.layout import (EXT_SIZE, GLOBAL_PARAMS, P_CHART, P_DAMPING_MODEL,  # noqa: F401
                             P_MASS_MODEL, P_SLICE_INERTIA, SEGMENT_PARAMS, TIP_PARAMS,
                             param_size)

LOAD_TERMS = ("inertia", "gravity", "extension", "bending", "damping")

__all__ = ["param_size", "generalized_forces", "load_terms", "mass_matrix", "actuator_jacobian",
           "inverse_dynamics", "forward_dynamics", "energy", "backbone", "tip_frame",
           "payload_position"]


def _switched(series, closed, small, arg_series, arg_closed):
    """Series where small, closed form elsewhere (evaluating only the branch needed)."""
    if small.all():
        return series(arg_series)[0]
    if not small.any():
        return closed(arg_closed)[0]
    return numpy.where(small, series(arg_series)[0], closed(arg_closed)[0])


def _paper_integrals(qi):
    """Regularized Q_v (..., 45): Taylor series below the switch, closed form above."""
    theta = qi[..., 0:1]
    sw = k.PAPER_SERIES_SWITCH
    return _switched(k.segment_integrals_series, k.segment_integrals_closed, theta < sw,
                     numpy.minimum(theta, sw), numpy.maximum(theta, sw))


def _bending_integrals(qi):
    """Bending-chart Q_v and tip values (..., 41): series in sigma near straight."""
    sigma = (qi[..., 0] ** 2 + qi[..., 1] ** 2)[..., None]
    sw = k.BENDING_SERIES_SWITCH
    return _switched(k.bending_segment_integrals_series, k.bending_segment_integrals_closed,
                     sigma < sw * sw, numpy.minimum(sigma, sw * sw),
                     numpy.sqrt(numpy.maximum(sigma, sw * sw)))


def _chart_kernels(prefix, integrals, arc_length):
    names = ("inertia", "mass", "frame", "tip_motion", "elastic", "actuation", "potential",
             "slice", "disk_inertia", "disk_mass", "station")
    return SimpleNamespace(integrals=integrals, arc_length=arc_length,
                           **{n: getattr(k, f"{prefix}segment_{n}") for n in names})


CHARTS = (_chart_kernels("", _paper_integrals, lambda qi: qi[..., 0] * qi[..., 1]),
          _chart_kernels("bending_", _bending_integrals, lambda qi: qi[..., 2]))


def _chart(p):
    return CHARTS[int(p[P_CHART] != 0.0)]


def _rotating_slices(p):
    """Slice inertia model "disk": the slices' rotational inertia is added."""
    return p[P_SLICE_INERTIA] != 0.0


def _segment_mass_matrix(chart, p, i, qi, Qv, mass):
    """The extended mass matrix K_i (..., 81), with the slices' rotation if p says so."""
    (K,) = chart.mass(qi, Qv, mass)
    if _rotating_slices(p):
        (K_rot,) = chart.disk_mass(qi, Qv, mass, _segment(p, i))
        K = K + K_rot
    return K


def _payload(p):
    return p[len(p) - TIP_PARAMS:]


def integrals(qi, p):
    """The integrals array of one segment's coordinates qi (..., 3) in p's chart."""
    return _chart(p).integrals(numpy.asarray(qi, dtype=float))


def _segment(p, i):
    return p[GLOBAL_PARAMS + SEGMENT_PARAMS * i:GLOBAL_PARAMS + SEGMENT_PARAMS * (i + 1)]


def _slice_mass(p, i, qi):
    mass = _segment(p, i)[4]
    if p[P_MASS_MODEL] != 0.0:
        return (mass / _chart(p).arc_length(qi))[..., None]
    return numpy.full(qi.shape[:-1] + (1,), mass)


def _rotate(R, v, transpose=False):
    R = R.reshape(R.shape[:-1] + (3, 3))
    return numpy.einsum("...ba,...b->...a" if transpose else "...ab,...b->...a", R, v)


def _inertial_forces(q, qd, qdd, p, with_gravity, integrals_fn=None, base_motion=None,
                     tip_wrench=None):
    chart = _chart(p)
    N = q.shape[-1] // 3
    shapes = [q.shape[:-1], qd.shape[:-1], qdd.shape[:-1]]
    shapes += [a.shape[:-1] for a in (base_motion, tip_wrench) if a is not None]
    shape = numpy.broadcast_shapes(*shapes)
    base = numpy.zeros(shape + (9,))
    if base_motion is not None:
        for j in range(3):
            base[..., 3 * j:3 * j + 3] = _rotate(p[3:12], base_motion[..., 3 * j:3 * j + 3],
                                                 transpose=True)
    if with_gravity:
        base[..., 6:9] += _rotate(p[3:12], -p[0:3], transpose=True)
    Rw = numpy.broadcast_to(p[3:12].reshape(3, 3), shape + (3, 3))
    segments = []
    for i in range(N):
        s = slice(3 * i, 3 * i + 3)
        qi, qdi, qddi = q[..., s], qd[..., s], qdd[..., s]
        Qv = (integrals_fn or chart.integrals)(qi)
        mass = _slice_mass(p, i, qi)
        (force,) = chart.inertia(qi, qdi, qddi, base, Qv, mass)
        if _rotating_slices(p):
            (rot,) = chart.disk_inertia(qi, qdi, qddi, base, Qv, mass, _segment(p, i))
            force = force + rot
        segments.append((force,) + chart.frame(qi, Qv))
        (base,) = chart.tip_motion(qi, qdi, qddi, base, Qv)
        if tip_wrench is not None:
            Rw = Rw @ segments[-1][1].reshape(segments[-1][1].shape[:-1] + (3, 3))
    tau = numpy.zeros(shape + (3 * N,))
    f = numpy.zeros(shape + (3,))
    n = numpy.zeros(shape + (3,))
    payload = _payload(p)
    if payload[0] != 0.0:      # the payload rides on the tip frame's motion
        (wrench,) = k.payload_inertia(base, payload)
        f, n = f + wrench[..., 0:3], n + wrench[..., 3:6]
    if tip_wrench is not None:
        f = f - numpy.einsum("...ba,...b->...a", Rw, tip_wrench[..., 0:3])
        n = n - numpy.einsum("...ba,...b->...a", Rw, tip_wrench[..., 3:6])
    for i in range(N - 1, -1, -1):
        force, rotation, offset, jac = segments[i]
        fi, ni = _rotate(rotation, f), _rotate(rotation, n)
        jac = jac.reshape(jac.shape[:-1] + (6, 3))
        tau[..., 3 * i:3 * i + 3] = (force[..., 6:9]
                                     + numpy.einsum("...ka,...k->...a", jac[..., :3, :], fi)
                                     + numpy.einsum("...ka,...k->...a", jac[..., 3:, :], ni))
        n = ni + numpy.cross(offset, fi) + force[..., 3:6]
        f = fi + force[..., 0:3]
    return tau


def _elastic(q, qd, p):
    """(..., 3, n): extension, bending and damping (of p's damping model)."""
    N = q.shape[-1] // 3
    shape = numpy.broadcast_shapes(q.shape[:-1], qd.shape[:-1])
    out = numpy.zeros(shape + (3, 3 * N))
    rows = [0, 1, 3 if p[P_DAMPING_MODEL] != 0.0 else 2]
    for i in range(N):
        s = slice(3 * i, 3 * i + 3)
        (load,) = _chart(p).elastic(q[..., s], qd[..., s], _segment(p, i))
        out[..., s] = load.reshape(load.shape[:-1] + (4, 3))[..., rows, :]
    return out


def _as_arrays(*arrays):
    return [numpy.asarray(a, dtype=float) for a in arrays]


def _split_ext(ext):
    if ext is None:
        return None, None
    ext = numpy.asarray(ext, dtype=float)
    return ext[..., 0:9], ext[..., 9:15]


def generalized_forces(q, qd, qdd, p, integrals_fn=None, ext=None):
    """tau_load = ID(q, qd, qdd) (Eq. 3 right-hand side), shape (..., n).

    integrals_fn: optional replacement for the chart's integrals (qi (..., 3) -> (..., size)),
    e.g. a numerical quadrature for comparisons; the default is the derived closed form.
    ext: optional (..., 15) moving base and tip wrench (module docstring).
    """
    q, qd, qdd, p = _as_arrays(q, qd, qdd, p)
    base_motion, tip_wrench = _split_ext(ext)
    return (_inertial_forces(q, qd, qdd, p, True, integrals_fn, base_motion, tip_wrench)
            + _elastic(q, qd, p).sum(axis=-2))


def load_terms(q, qd, qdd, p, ext=None):
    """Each load term separately, shape (..., 5, n), in the order of LOAD_TERMS; with ext
    (..., 6, n), the sixth the external term -J_tip^T w."""
    q, qd, qdd, p = _as_arrays(q, qd, qdd, p)
    base_motion, tip_wrench = _split_ext(ext)
    zero = numpy.zeros(q.shape[-1])
    inertia = _inertial_forces(q, qd, qdd, p, False, base_motion=base_motion)
    gravity = _inertial_forces(q, zero, zero, p, True)
    elastic = _elastic(q, qd, p)
    parts = [inertia, gravity]
    if ext is not None:
        parts.append(_inertial_forces(q, zero, zero, p, False, tip_wrench=tip_wrench))
    shape = numpy.broadcast_shapes(*[a.shape for a in parts],
                                   elastic.shape[:-2] + elastic.shape[-1:])
    out = [numpy.broadcast_to(inertia, shape)[..., None, :],
           numpy.broadcast_to(gravity, shape)[..., None, :],
           numpy.broadcast_to(elastic, shape[:-1] + (3, shape[-1]))]
    if ext is not None:
        out.append(numpy.broadcast_to(parts[2], shape)[..., None, :])
    return numpy.concatenate(out, axis=-2)


def mass_matrix(q, p, integrals_fn=None):
    """H(q) = sum_i E_i^T K_i E_i (J_v^T o Q_vv o J_v per segment), shape (..., n, n).

    integrals_fn: as for :func:`generalized_forces`.
    """
    q, p = _as_arrays(q, p)
    chart = _chart(p)
    N, n = q.shape[-1] // 3, q.shape[-1]
    shape = q.shape[:-1]
    H = numpy.zeros(shape + (n, n))
    B = numpy.zeros(shape + (6, n))
    for i in range(N):
        s = slice(3 * i, 3 * i + 3)
        qi = q[..., s]
        Qv = (integrals_fn or chart.integrals)(qi)
        K = _segment_mass_matrix(chart, p, i, qi, Qv, _slice_mass(p, i, qi))
        K = K.reshape(shape + (9, 9))
        E = numpy.concatenate([B, numpy.zeros(shape + (3, n))], axis=-2)
        E[..., 6:9, s] = numpy.eye(3)
        H += numpy.swapaxes(E, -1, -2) @ (K @ E)
        rotation, offset, jac = chart.frame(qi, Qv)
        jac = jac.reshape(shape + (6, 3))
        dp = B[..., 0:3, :] + numpy.cross(B[..., 3:6, :], offset[..., :, None], axis=-2)
        dpsi = B[..., 3:6, :].copy()
        dp[..., s] += jac[..., 0:3, :]
        dpsi[..., s] += jac[..., 3:6, :]
        R = rotation.reshape(shape + (3, 3))
        B = numpy.concatenate([numpy.einsum("...ba,...bc->...ac", R, dp),
                               numpy.einsum("...ba,...bc->...ac", R, dpsi)], axis=-2)
    payload = _payload(p)
    if payload[0] != 0.0:      # B is now the tip twist map: H += B^T K_p B
        (Kp,) = k.payload_mass(payload)
        H += numpy.swapaxes(B, -1, -2) @ (Kp.reshape(6, 6) @ B)
    return H


def actuator_jacobian(q, p):
    """J_act(q) = dl/dq (Eqs. 31-35), block diagonal, shape (..., n, n)."""
    q, p = _as_arrays(q, p)
    N, n = q.shape[-1] // 3, q.shape[-1]
    J = numpy.zeros(q.shape[:-1] + (n, n))
    for i in range(N):
        s = slice(3 * i, 3 * i + 3)
        (block,) = _chart(p).actuation(q[..., s], _segment(p, i))
        J[..., s, s] = block.reshape(block.shape[:-1] + (3, 3))
    return J


def inverse_dynamics(q, qd, qdd, p, ext=None):
    """tau_act = J_act^{-T} tau_load (Algorithm 1 with the solve Eq. 3 asks for)."""
    load = generalized_forces(q, qd, qdd, p, ext=ext)
    J = actuator_jacobian(q, p)
    shape = numpy.broadcast_shapes(load.shape[:-1], J.shape[:-2])
    return numpy.linalg.solve(numpy.broadcast_to(numpy.swapaxes(J, -1, -2), shape + J.shape[-2:]),
                              numpy.broadcast_to(load, shape + load.shape[-1:])[..., None])[..., 0]


def _cholesky_solve(H, rhs):
    L = numpy.linalg.cholesky(H)
    y = numpy.linalg.solve(L, rhs[..., None])
    return numpy.linalg.solve(numpy.swapaxes(L, -1, -2), y)[..., 0]


def forward_dynamics(q, qd, tau, p, method="direct", integrals_fn=None, ext=None):
    """qdd from H qdd = J_act^T tau - ID(q, qd, 0) (Eq. 41).

    method "direct": H from Q_vv; "paper": H column by column from Eq. 40; "aba", "cholesky":
    the C library's other solves, here the same H solve as "direct".
    integrals_fn: as for :func:`generalized_forces`; ext: moving base and tip wrench.
    """
    q, qd, tau, p = _as_arrays(q, qd, tau, p)
    n = q.shape[-1]
    zero = numpy.zeros(n)
    J = actuator_jacobian(q, p)
    rhs = numpy.einsum("...ka,...k->...a", J, tau) - generalized_forces(q, qd, zero, p,
                                                                        integrals_fn, ext)
    if method in ("direct", "aba", "cholesky"):
        H = mass_matrix(q, p, integrals_fn)
    elif method == "paper":
        base_motion = _split_ext(ext)[0]
        bias = _inertial_forces(q, qd, zero, p, True, integrals_fn, base_motion)
        cols = [_inertial_forces(q, qd, numpy.eye(n)[a], p, True, integrals_fn, base_motion)
                - bias for a in range(n)]
        H = numpy.stack(cols, axis=-1)
        H = 0.5 * (H + numpy.swapaxes(H, -1, -2))
    else:
        raise ValueError(f"method must be 'direct', 'paper', 'aba' or 'cholesky', got {method!r}")
    shape = numpy.broadcast_shapes(H.shape[:-2], rhs.shape[:-1])
    return _cholesky_solve(numpy.broadcast_to(H, shape + (n, n)),
                           numpy.broadcast_to(rhs, shape + (n,)))


def energy(q, qd, p):
    """[kinetic, potential] (..., 2): T = 1/2 sum_i xi_i^T K_i xi_i, V = V_gvt + V_ext + V_bnd."""
    q, qd, p = _as_arrays(q, qd, p)
    chart = _chart(p)
    N = q.shape[-1] // 3
    shape = numpy.broadcast_shapes(q.shape[:-1], qd.shape[:-1])
    v = numpy.zeros(shape + (3,))
    w = numpy.zeros(shape + (3,))
    P = numpy.broadcast_to(p[12:15], shape + (3,)).copy()
    Rw = numpy.broadcast_to(p[3:12].reshape(3, 3), shape + (3, 3)).copy()
    kinetic = numpy.zeros(shape)
    potential = numpy.zeros(shape)
    for i in range(N):
        s = slice(3 * i, 3 * i + 3)
        qi, qdi = q[..., s], qd[..., s]
        Qv, mass = chart.integrals(qi), _slice_mass(p, i, qi)
        K = _segment_mass_matrix(chart, p, i, qi, Qv, mass)
        xi = numpy.concatenate(numpy.broadcast_arrays(v, w, qdi), axis=-1)
        kinetic = kinetic + 0.5 * numpy.einsum("...a,...ab,...b->...", xi,
                                               K.reshape(K.shape[:-1] + (9, 9)), xi)
        g_loc = numpy.einsum("...ba,b->...a", Rw, p[0:3])
        (pot,) = chart.potential(qi, Qv, mass, g_loc, _segment(p, i))
        potential = potential + pot.sum(axis=-1) - mass[..., 0] * (P @ p[0:3])
        rotation, offset, jac = chart.frame(qi, Qv)
        jac = jac.reshape(jac.shape[:-1] + (6, 3))
        vt = v + numpy.cross(w, offset) + numpy.einsum("...ab,...b->...a", jac[..., :3, :], qdi)
        wt = w + numpy.einsum("...ab,...b->...a", jac[..., 3:, :], qdi)
        v, w = _rotate(rotation, vt, True), _rotate(rotation, wt, True)
        P = P + numpy.einsum("...ab,...b->...a", Rw, offset)
        Rw = Rw @ rotation.reshape(rotation.shape[:-1] + (3, 3))
    payload = _payload(p)
    if payload[0] != 0.0:      # (v, w), P, Rw: the tip frame's twist and pose
        (Kp,) = k.payload_mass(payload)
        xi = numpy.concatenate([v, w], axis=-1)
        kinetic = kinetic + 0.5 * numpy.einsum("...a,ab,...b->...", xi, Kp.reshape(6, 6), xi)
        g_tip = numpy.einsum("...ba,b->...a", Rw, p[0:3])
        (pot,) = k.payload_potential(numpy.broadcast_to(payload, shape + (4,)), g_tip)
        potential = potential + pot[..., 0] - payload[0] * (P @ p[0:3])
    return numpy.stack([kinetic, potential], axis=-1)


def backbone(q, p, n_points=21):
    """World positions of n_points slices per segment, shape (..., N, n_points, 3)."""
    q, p = _as_arrays(q, p)
    chart = _chart(p)
    N = q.shape[-1] // 3
    xs = numpy.linspace(0.0, 1.0, n_points)
    P = numpy.broadcast_to(p[12:15], q.shape[:-1] + (3,)).copy()
    Rw = numpy.broadcast_to(p[3:12].reshape(3, 3), q.shape[:-1] + (3, 3)).copy()
    out = numpy.zeros(q.shape[:-1] + (N, n_points, 3))
    for i in range(N):
        qi = q[..., None, 3 * i:3 * i + 3]
        (offsets,) = chart.slice(qi, xs[:, None])
        out[..., i, :, :] = P[..., None, :] + numpy.einsum("...ab,...kb->...ka", Rw, offsets)
        qi = q[..., 3 * i:3 * i + 3]
        rotation, offset, _ = chart.frame(qi, chart.integrals(qi))
        P = P + numpy.einsum("...ab,...b->...a", Rw, offset)
        Rw = Rw @ rotation.reshape(rotation.shape[:-1] + (3, 3))
    return out


def tip_frame(q, p):
    """World position (..., 3) and rotation (..., 3, 3) of the tip frame of the last segment."""
    q, p = _as_arrays(q, p)
    chart = _chart(p)
    P = numpy.broadcast_to(p[12:15], q.shape[:-1] + (3,)).copy()
    Rw = numpy.broadcast_to(p[3:12].reshape(3, 3), q.shape[:-1] + (3, 3)).copy()
    for i in range(q.shape[-1] // 3):
        qi = q[..., 3 * i:3 * i + 3]
        rotation, offset, _ = chart.frame(qi, chart.integrals(qi))
        P = P + numpy.einsum("...ab,...b->...a", Rw, offset)
        Rw = Rw @ rotation.reshape(rotation.shape[:-1] + (3, 3))
    return P, Rw


def payload_position(q, p):
    """World position of the tip payload (the tip point when there is none), (..., 3)."""
    P, Rw = tip_frame(q, p)
    return P + numpy.einsum("...ab,b->...a", Rw, _payload(p)[1:4])
