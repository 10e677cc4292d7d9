"""Analytic derivatives of the dynamics in NumPy: the recursion of Algorithm 1 with
tangents, the same algorithm as ``ccdyn_gen/backends/c/csrc/ccdyn_recursion_derivatives.c``
(and ``ccdyn_forward_dynamics_derivatives.c``).

The per-segment derivative kernels are generated from the SymPy derivation
(``derive/derivatives.py``): the Jacobians of the extended inertia force, of the tip motion, of
the tip frame, of the elastic loads and of the actuator Jacobian, with the chain rule through
the integrals Q_v(theta) (paper chart) or Q_v(sigma) (bending chart). This module combines them
over the chain: a forward pass carries the frames' motion and its derivatives by the
coordinates and rates of every segment before, a backward pass the wrenches and theirs, so
each column costs O(N) (every function takes leading batch axes, (..., n), n = 3 N).

* :func:`inverse_dynamics_derivatives`: d tau_load / d (q, qd, qdd) of tau_load =
  ID(q, qd, qdd), stacked (..., 3, n, n); the last block is H(q) (``recursion.mass_matrix``).
* :func:`forward_dynamics_derivatives`: d qdd / d (q, qd, tau) of qdd = FD(q, qd, tau), stacked
  (..., 3, n, n), from H dqdd/dq = d(J_act^T tau)/dq - dID/dq, H dqdd/dqd = -dID/dqd,
  H dqdd/dtau = J_act^T with ID's derivatives at qdd = FD (Carpentier & Mansard, RSS 2018).
* :func:`linearization`: (A, B) of x' = f(x, u), x = [q, qd], u = tau.

Loads: ``ext`` (..., 15) as in ``recursion`` (base motion, tip wrench w, world frame) is held
fixed; ``wrench=True`` adds the derivative by w (d tau/d w = -J_tip^T, d qdd/d w =
H^-1 J_tip^T, (..., n, 6)). The tip payload and the slices' rotation (slice inertia model
"disk") are included. The "paper" damping model in
the bending chart has no derivative by tx, ty at theta = 0 exactly; there the kernels return 0
for every derivative of its force (exact for the rates and L, see ccdyn_derivatives.h).
"""
from types import SimpleNamespace

import numpy

from ccdyn_kernels import kernels as k

from . import recursion as rec

__all__ = ["inverse_dynamics_derivatives", "forward_dynamics_derivatives", "linearization",
           "directions"]


def _paper_dintegrals(qi):
    theta = qi[..., 0:1]
    sw = k.PAPER_SERIES_SWITCH
    return rec._switched(k.segment_integrals_series_derivative,
                         k.segment_integrals_closed_derivative, theta < sw,
                         numpy.minimum(theta, sw), numpy.maximum(theta, sw))


def _bending_dintegrals(qi):
    sigma = (qi[..., 0] ** 2 + qi[..., 1] ** 2)[..., None]
    sw = k.BENDING_SERIES_SWITCH
    return rec._switched(k.bending_segment_integrals_series_derivative,
                         k.bending_segment_integrals_closed_derivative, sigma < sw * sw,
                         numpy.minimum(sigma, sw * sw), numpy.sqrt(numpy.maximum(sigma, sw * sw)))


def _paper_length_gradient(qi):
    """dL/dq / L for L = theta r."""
    zero = numpy.zeros_like(qi[..., 0])
    return numpy.stack([1.0 / qi[..., 0], 1.0 / qi[..., 1], zero], axis=-1)


def _bending_length_gradient(qi):
    zero = numpy.zeros_like(qi[..., 0])
    return numpy.stack([zero, zero, 1.0 / qi[..., 2]], axis=-1)


def _chart_derivatives(prefix, dintegrals, length_gradient):
    names = ("inertia", "tip_motion", "frame", "elastic", "actuation", "disk_inertia")
    return SimpleNamespace(dintegrals=dintegrals, length_gradient=length_gradient,
                           **{n: getattr(k, f"{prefix}segment_{n}_derivatives") for n in names})


CHARTS = (_chart_derivatives("", _paper_dintegrals, _paper_length_gradient),
          _chart_derivatives("bending_", _bending_dintegrals, _bending_length_gradient))


def _charts(p):
    index = int(p[rec.P_CHART] != 0.0)
    return rec.CHARTS[index], CHARTS[index]


def directions(n_segments):
    """Column indices of q and qd among the 6 N directions e = 6 j + c (q_j[c]) and
    e = 6 j + 3 + c (qd_j[c]) of the tangent recursion."""
    j, c = numpy.divmod(numpy.arange(3 * n_segments), 3)
    return 6 * j + c, 6 * j + 3 + c


def _mat(a, rows, cols):
    return a.reshape(a.shape[:-1] + (rows, cols))


def _prepare(q, p):
    """The q-dependent kernels of every segment."""
    chart, deriv = _charts(p)
    N = q.shape[-1] // 3
    segments = []
    for i in range(N):
        qi = q[..., 3 * i:3 * i + 3]
        Qv, dQv = chart.integrals(qi), deriv.dintegrals(qi)
        rotation, offset, jac = chart.frame(qi, Qv)
        drot, doff, djac = deriv.frame(qi, Qv, dQv)
        m = rec._slice_mass(p, i, qi)
        K = rec._segment_mass_matrix(chart, p, i, qi, Qv, m)
        dlogm = (-deriv.length_gradient(qi) if p[rec.P_MASS_MODEL] != 0.0
                 else numpy.zeros(qi.shape))
        segments.append(SimpleNamespace(
            Qv=Qv, dQv=dQv, m=m, dlogm=dlogm, K=_mat(K, 9, 9), R=_mat(rotation, 3, 3),
            d=offset, J=_mat(jac, 6, 3), Rq=drot.reshape(drot.shape[:-1] + (3, 3, 3)),
            dq=_mat(doff, 3, 3), Jq=djac.reshape(djac.shape[:-1] + (6, 3, 3))))
    return segments


def _rotation_chain(p, segments, shape):
    """R_w^T of the tip frame (tip frame <- world), (..., 3, 3)."""
    Rt = numpy.broadcast_to(p[3:12].reshape(3, 3).T, shape + (3, 3))
    for s in segments:
        Rt = numpy.swapaxes(s.R, -1, -2) @ Rt
    return Rt


def _tip_wrench_tangents(p, segments, w, shape, ne):
    """(R_w^T w (..., 6), its tangents (..., 6, ne) by the q directions): the tip wrench in
    the tip frame, carried forward along the chain (as ccdyn_recursion_derivatives.c)."""
    g = numpy.concatenate([rec._rotate(p[3:12], w[..., 0:3], transpose=True),
                           rec._rotate(p[3:12], w[..., 3:6], transpose=True)], axis=-1)
    g = numpy.broadcast_to(g, shape + (6,))
    G = numpy.zeros(shape + (6, ne))
    for i, s in enumerate(segments):
        Rt = numpy.swapaxes(s.R, -1, -2)
        G[..., 0:3, :6 * i] = Rt @ G[..., 0:3, :6 * i]
        G[..., 3:6, :6 * i] = Rt @ G[..., 3:6, :6 * i]
        G[..., 0:3, 6 * i:6 * i + 3] = numpy.einsum("...abc,...a->...bc", s.Rq, g[..., 0:3])
        G[..., 3:6, 6 * i:6 * i + 3] = numpy.einsum("...abc,...a->...bc", s.Rq, g[..., 3:6])
        g = numpy.concatenate([numpy.einsum("...ab,...a->...b", s.R, g[..., 0:3]),
                               numpy.einsum("...ab,...a->...b", s.R, g[..., 3:6])], axis=-1)
    return g, G


def _skew(v):
    z = numpy.zeros_like(v[..., 0])
    return numpy.stack([numpy.stack([z, -v[..., 2], v[..., 1]], -1),
                        numpy.stack([v[..., 2], z, -v[..., 0]], -1),
                        numpy.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def _derivative_pass(q, qd, qdd, p, segments, base_motion=None, tip_wrench=None,
                     wrench=False):
    """(d tau_load/d q, d tau_load/d qd), each (..., n, n), at (q, qd, qdd) with the base
    motion (..., 9) and the tip wrench (..., 6) (world frame, None: none); wrench=True adds
    d tau_load / d w = -J_tip^T (..., n, 6)."""
    chart, deriv = _charts(p)
    N, n = q.shape[-1] // 3, q.shape[-1]
    ne = 6 * N
    shapes = [q.shape[:-1], qd.shape[:-1], qdd.shape[:-1]]
    shapes += [a.shape[:-1] for a in (base_motion, tip_wrench) if a is not None]
    shape = numpy.broadcast_shapes(*shapes)
    payload = rec._payload(p)
    base = numpy.zeros(shape + (9,))
    if base_motion is not None:
        for j in range(3):
            base[..., 3 * j:3 * j + 3] = rec._rotate(p[3:12], base_motion[..., 3 * j:3 * j + 3],
                                                     transpose=True)
    base[..., 6:9] += rec._rotate(p[3:12], -p[0:3], transpose=True)
    Db = numpy.zeros(shape + (9, ne))
    forces = []
    for i, s in enumerate(segments):
        sl = slice(3 * i, 3 * i + 3)
        qi, qdi, qddi = q[..., sl], qd[..., sl], qdd[..., sl]
        inh = 6 * i
        F, Fq, Fqd, Fw = deriv.inertia(qi, qdi, qddi, base, s.Qv, s.dQv, s.m)
        if rec._rotating_slices(p):   # the slices' rotation, from its own derivative kernel
            rot = deriv.disk_inertia(qi, qdi, qddi, base, s.Qv, s.dQv, s.m, rec._segment(p, i))
            F, Fq, Fqd, Fw = (a + b for a, b in zip((F, Fq, Fqd, Fw), rot))
        DF = numpy.zeros(shape + (9, ne))
        DF[..., :, inh:inh + 3] = _mat(Fq, 9, 3) + F[..., :, None] * s.dlogm[..., None, :]
        DF[..., :, inh + 3:inh + 6] = _mat(Fqd, 9, 3)
        if i:
            DF[..., :, :inh] = (_mat(Fw, 9, 3) @ Db[..., 0:3, :inh]
                                + s.K[..., :, 3:6] @ Db[..., 3:6, :inh]
                                + s.K[..., :, 0:3] @ Db[..., 6:9, :inh])
        forces.append((F, DF))
        if i == N - 1 and payload[0] == 0.0:
            break
        # the tip motion by the base's: the kernel gives d/d omega; d alpha' = R^T d alpha,
        # d a' = R^T (d a + d alpha x d) (derive/derivatives.py)
        motion, Tq, Tqd, Tw = deriv.tip_motion(qi, qdi, qddi, base, s.Qv, s.dQv)
        Dn = numpy.zeros(shape + (9, ne))
        if i:
            Rt = numpy.swapaxes(s.R, -1, -2)
            v = Db[..., :, :inh]
            Dn[..., :, :inh] = _mat(Tw, 9, 3) @ v[..., 0:3, :]
            Dn[..., 3:6, :inh] += Rt @ v[..., 3:6, :]
            Dn[..., 6:9, :inh] += Rt @ (v[..., 6:9, :] - _skew(s.d) @ v[..., 3:6, :])
        Dn[..., :, inh:inh + 3] = _mat(Tq, 9, 3)
        Dn[..., :, inh + 3:inh + 6] = _mat(Tqd, 9, 3)
        Db, base = Dn, motion
    f = numpy.zeros(shape + (3,))
    nm = numpy.zeros(shape + (3,))
    Df = numpy.zeros(shape + (3, ne))
    Dm = numpy.zeros(shape + (3, ne))
    if payload[0] != 0.0:
        W, dW = k.payload_inertia_derivatives(base, payload)
        DW = _mat(dW, 6, 9) @ Db
        f, nm, Df, Dm = W[..., 0:3], W[..., 3:6], DW[..., 0:3, :], DW[..., 3:6, :]
    if tip_wrench is not None:
        g, G = _tip_wrench_tangents(p, segments, tip_wrench, shape, ne)
        f, nm = f - g[..., 0:3], nm - g[..., 3:6]
        Df, Dm = Df - G[..., 0:3, :], Dm - G[..., 3:6, :]
    if wrench:   # the 6 unit tip wrenches (columns), in the tip frame: -R_w^T
        Rt = _rotation_chain(p, segments, shape)
        Uf = numpy.concatenate([-Rt, numpy.zeros(shape + (3, 3))], axis=-1)
        Um = numpy.concatenate([numpy.zeros(shape + (3, 3)), -Rt], axis=-1)
        Dw = numpy.zeros(shape + (n, 6))
    D = numpy.zeros(shape + (n, ne))
    rows = [0, 1, 3 if p[rec.P_DAMPING_MODEL] != 0.0 else 2]
    for i in range(N - 1, -1, -1):
        s = segments[i]
        F, DF = forces[i]
        own = slice(6 * i, 6 * i + 3)
        known = 6 * i + 6
        R = s.R
        fi = numpy.einsum("...ab,...b->...a", R, f)
        ni = numpy.einsum("...ab,...b->...a", R, nm)
        dfi = R @ Df
        dni = R @ Dm
        dfi[..., :, own] += numpy.einsum("...abc,...b->...ac", s.Rq, f)
        dni[..., :, own] += numpy.einsum("...abc,...b->...ac", s.Rq, nm)
        J = s.J
        JvT, JwT = numpy.swapaxes(J[..., 0:3, :], -1, -2), numpy.swapaxes(J[..., 3:6, :], -1, -2)
        dt = JvT @ dfi + JwT @ dni
        dt[..., :, :known] += DF[..., 6:9, :known]
        dt[..., :, own] += (numpy.einsum("...kac,...k->...ac", s.Jq[..., 0:3, :, :], fi)
                            + numpy.einsum("...kac,...k->...ac", s.Jq[..., 3:6, :, :], ni))
        Dm = dni + numpy.cross(s.d[..., :, None], dfi, axis=-2)
        Dm[..., :, own] += numpy.cross(s.dq, fi[..., :, None], axis=-2)
        Dm[..., :, :known] += DF[..., 3:6, :known]
        Df = dfi
        Df[..., :, :known] += DF[..., 0:3, :known]
        if wrench:
            uf, um = R @ Uf, R @ Um
            Dw[..., 3 * i:3 * i + 3, :] = JvT @ uf + JwT @ um
            Um = um + numpy.cross(s.d[..., :, None], uf, axis=-2)
            Uf = uf
        sl = slice(3 * i, 3 * i + 3)
        _, dlq, dlqd = deriv.elastic(q[..., sl], qd[..., sl], rec._segment(p, i))
        dt[..., :, own] += _mat(dlq, 4, 9)[..., rows, :].reshape(dlq.shape[:-1] + (3, 3, 3)).sum(-3)
        dt[..., :, 6 * i + 3:6 * i + 6] += _mat(dlqd, 4, 9)[..., rows, :].reshape(
            dlqd.shape[:-1] + (3, 3, 3)).sum(-3)
        D[..., sl, :] = dt
        nm = ni + numpy.cross(s.d, fi) + F[..., 3:6]
        f = fi + F[..., 0:3]
    cq, cqd = directions(N)
    if wrench:
        return D[..., cq], D[..., cqd], Dw
    return D[..., cq], D[..., cqd]


def inverse_dynamics_derivatives(q, qd, qdd, p, ext=None, wrench=False):
    """[d tau_load/d q, d tau_load/d qd, d tau_load/d qdd = H], stacked (..., 3, n, n), of
    tau_load = recursion.generalized_forces(q, qd, qdd, p, ext=ext); wrench=True: also
    d tau_load / d w = -J_tip^T (..., n, 6), w = ext[..., 9:15] the tip wrench (world)."""
    q, qd, qdd, p = rec._as_arrays(q, qd, qdd, p)
    base_motion, tip_wrench = rec._split_ext(ext)
    out = _derivative_pass(q, qd, qdd, p, _prepare(q, p), base_motion, tip_wrench, wrench)
    dq, dqd = out[0], out[1]
    H = rec.mass_matrix(q, p)
    shape = numpy.broadcast_shapes(dq.shape, H.shape)
    stacked = numpy.stack([dq, dqd, numpy.broadcast_to(H, shape)], axis=-3)
    return (stacked, out[2]) if wrench else stacked


def forward_dynamics_derivatives(q, qd, tau, p, ext=None, wrench=False):
    """[d qdd/d q, d qdd/d qd, d qdd/d tau] of qdd = FD(q, qd, tau) (with ext as
    recursion.forward_dynamics), stacked (..., 3, n, n); wrench=True: also
    d qdd / d w = H^-1 J_tip^T (..., n, 6)."""
    q, qd, tau, p = rec._as_arrays(q, qd, tau, p)
    _, deriv = _charts(p)
    N, n = q.shape[-1] // 3, q.shape[-1]
    base_motion, tip_wrench = rec._split_ext(ext)
    qdd = rec.forward_dynamics(q, qd, tau, p, ext=ext)
    H = rec.mass_matrix(q, p)
    out = _derivative_pass(q, qd, qdd, p, _prepare(q, p), base_motion, tip_wrench, wrench)
    dq, dqd = out[0], out[1]
    shape = dq.shape[:-2]
    tau = numpy.broadcast_to(tau, shape + (n,))
    Jt = numpy.zeros(shape + (n, n))
    for i in range(N):
        sl = slice(3 * i, 3 * i + 3)
        J, dJ = deriv.actuation(q[..., sl], rec._segment(p, i))
        Jt[..., sl, sl] = numpy.swapaxes(_mat(J, 3, 3), -1, -2)
        # d (J^T tau)_c / d q_k = sum_a dJ[a, c, k] tau_a
        dq[..., sl, sl] -= numpy.einsum("...ack,...a->...ck",
                                        dJ.reshape(dJ.shape[:-1] + (3, 3, 3)), tau[..., sl])
    L = numpy.linalg.cholesky(numpy.broadcast_to(H, shape + (n, n)))
    parts = [-dq, -dqd, Jt] + ([-out[2]] if wrench else [])
    rhs = numpy.concatenate(parts, axis=-1)
    y = numpy.linalg.solve(L, rhs)
    x = numpy.linalg.solve(numpy.swapaxes(L, -1, -2), y)
    stacked = numpy.stack([x[..., :n], x[..., n:2 * n], x[..., 2 * n:3 * n]], axis=-3)
    return (stacked, x[..., 3 * n:]) if wrench else stacked


def linearization(dqdd_dq, dqdd_dqd, dqdd_dtau):
    """(A, B) of x' = f(x, u), x = [q, qd], u = tau: A = [[0, I], [dqdd/dq, dqdd/dqd]],
    B = [[0], [dqdd/dtau]]."""
    n, m = dqdd_dq.shape[-1], dqdd_dtau.shape[-1]
    shape = dqdd_dq.shape[:-2]
    A = numpy.zeros(shape + (2 * n, 2 * n))
    # the identity block: entries (i, n + i), at n + i (2n + 1) of each state's flat A
    A.reshape(shape + (4 * n * n,))[..., n:n + n * (2 * n + 1):2 * n + 1] = 1.0
    A[..., n:, :n] = dqdd_dq
    A[..., n:, n:] = dqdd_dqd
    B = numpy.zeros(shape + (2 * n, m))
    B[..., n:, :] = dqdd_dtau
    return A, B
