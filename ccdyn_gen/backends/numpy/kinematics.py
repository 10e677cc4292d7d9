"""Poses and geometric Jacobians of stations along the backbone, in NumPy (any batch axes).

A station is segment i's slice x (core/stations.py). Its frame in segment i's base frame is
the generated ``{prefix}segment_station`` kernel: the tip frame of the sub-arc from the base
to x, of coordinates q'(q, x) = (x theta, r, phi) (paper chart) or x u (bending chart), with
the integrals array at q' (docs/model.md, Stations along the backbone). The world pose
composes the base pose with the segments' tip frames before it.

The geometric Jacobian J (..., m, 6, n) gives [v; w] = J qd, the station's linear velocity and
its frame's angular velocity (world frame) for a resting base: segment j < i moves the tip
frame j+1 with (R_j J_tip,j qd_j) and everything beyond it rigidly, so its columns are
[R_j Jv_j + (R_j Jw_j) x (p - p_{j+1}); R_j Jw_j]; segment i's own columns are R_i J(x); the
segments after i do not move the station. The same composition is in C
(csrc/ccdyn_kinematics.c).
"""
import numpy

from ccdyn_kernels import kernels as k

from .recursion import _chart, CHARTS  # noqa: F401  (the chart table of the recursion)


def _sub_arc(p, qi, x):
    """q'(q, x): the coordinates of the arc from the base to slice x (same curvature)."""
    if _chart(p) is CHARTS[0]:     # paper chart: (x theta, r, phi)
        return numpy.concatenate([qi[..., 0:1] * x, qi[..., 1:3]], axis=-1)
    return qi * x                   # bending chart: x (tx, ty, L)


def chain(q, p):
    """World rotations (..., N + 1, 3, 3) and positions (..., N + 1, 3) of the segments' base
    frames (the last: the tip frame), and the tip Jacobians (..., N, 6, 3), base frame."""
    chart = _chart(p)
    N = q.shape[-1] // 3
    shape = q.shape[:-1]
    R = numpy.empty(shape + (N + 1, 3, 3))
    P = numpy.empty(shape + (N + 1, 3))
    J = numpy.empty(shape + (N, 6, 3))
    R[..., 0, :, :] = p[3:12].reshape(3, 3)
    P[..., 0, :] = p[12:15]
    for i in range(N):
        qi = q[..., 3 * i:3 * i + 3]
        rotation, offset, jac = chart.frame(qi, chart.integrals(qi))
        P[..., i + 1, :] = P[..., i, :] + numpy.einsum("...ab,...b->...a", R[..., i, :, :],
                                                       offset)
        R[..., i + 1, :, :] = R[..., i, :, :] @ rotation.reshape(shape + (3, 3))
        J[..., i, :, :] = jac.reshape(shape + (6, 3))
    return R, P, J


def stations(q, p, index, x, with_jacobian=False):
    """Positions (..., m, 3) and rotations (..., m, 3, 3) of the stations (segment index[k],
    slice x[k]), world frame; with_jacobian: also J (..., m, 6, n)."""
    q = numpy.asarray(q, dtype=float)
    chart = _chart(p)
    N = q.shape[-1] // 3
    shape = q.shape[:-1]
    m = len(index)
    R, P, Jtip = chain(q, p)
    qi = q.reshape(shape + (N, 3))[..., index, :]                        # (..., m, 3)
    xs = numpy.broadcast_to(x[:, None], shape + (m, 1))
    Qv = chart.integrals(_sub_arc(p, qi, xs))
    Rl, dl, Jl = chart.station(qi, xs, Qv)
    Rb, Pb = R[..., index, :, :], P[..., index, :]
    position = Pb + numpy.einsum("...ab,...b->...a", Rb, dl)
    rotation = Rb @ Rl.reshape(shape + (m, 3, 3))
    if not with_jacobian:
        return position, rotation
    W = R[..., :N, :, :] @ Jtip[..., 3:, :]                              # (..., N, 3, 3)
    V = R[..., :N, :, :] @ Jtip[..., :3, :]
    lever = position[..., :, None, :] - P[..., None, 1:, :]             # (..., m, N, 3)
    # column c of W x lever, for each (station, segment)
    Wc = numpy.swapaxes(W, -1, -2)[..., None, :, :, :]                   # (..., 1, N, c, 3)
    v = V[..., None, :, :, :] + numpy.swapaxes(
        numpy.cross(Wc, lever[..., :, :, None, :]), -1, -2)              # (..., m, N, 3, c)
    before = (numpy.arange(N)[None, :] < index[:, None])[..., None, None]  # (m, N, 1, 1)
    J = numpy.zeros(shape + (m, N, 6, 3))
    J[..., :3, :] = numpy.where(before, v, 0.0)
    J[..., 3:, :] = numpy.where(before, W[..., None, :, :, :], 0.0)
    Jl = Jl.reshape(shape + (m, 6, 3))
    own = numpy.concatenate([Rb @ Jl[..., :3, :], Rb @ Jl[..., 3:, :]], axis=-2)
    J[..., numpy.arange(m), index, :, :] = own
    J = numpy.moveaxis(J, -3, -2).reshape(shape + (m, 6, 3 * N))
    return position, rotation, J


def _cross_columns(A, v):
    """Each column of A (..., 3, k) crossed with v (..., 3) (A's columns first)."""
    return numpy.cross(A, v[..., :, None], axisa=-2, axisb=-2, axisc=-2)


def _rotate_columns(w, A):
    """w x each column of A (..., 3, k)."""
    return numpy.cross(w[..., :, None], A, axisa=-2, axisb=-2, axisc=-2)


def jacobian_derivative(q, p, index, x):
    """dJ/dq of the stations' geometric Jacobians: (..., m, 6, n, n), the last axis the
    coordinate differentiated by (docs/kinematics.md, The Jacobian's derivative).

    Analytic, from the tip frames' and the station frame's derivative kernels
    (``{prefix}segment_frame_derivatives``; the station's at the sub-arc q', times dq'/dq
    twice). A coordinate a of segment A moves every frame beyond A rigidly with the twist
    (v_A, w_A) of its column of frame A+1, so for the station in segment i > A: the columns of
    segments j in (A, i] turn, d col = w_A x col; segment A's own columns change with its tip
    Jacobian and its lever arm, d col_v = dV + dW x (p - p_A+1) + W x (v_p - v_A); the columns
    of segments j < A change only with the station's velocity column v_p,
    d col_v = W_j x v_p. For A = i the columns of j < i are those last, and the own columns
    change with the station kernel's derivative. Segments beyond i move nothing.
    """
    from .derivatives import _charts
    q = numpy.asarray(q, dtype=float)
    chart, deriv = _charts(p)
    N = q.shape[-1] // 3
    n = 3 * N
    shape = q.shape[:-1]
    m = len(index)
    R, P, Jtip = chain(q, p)
    position, _, J = stations(q, p, index, x, True)
    V = R[..., :N, :, :] @ Jtip[..., :3, :]                              # (..., N, 3, 3)
    W = R[..., :N, :, :] @ Jtip[..., 3:, :]
    # the tip Jacobians' derivatives (..., N, 6, 3 columns, 3 coordinates)
    dJtip = numpy.empty(shape + (N, 6, 3, 3))
    for a in range(N):
        qa = q[..., 3 * a:3 * a + 3]
        djac = deriv.frame(qa, chart.integrals(qa), deriv.dintegrals(qa))[2]
        dJtip[..., a, :, :, :] = djac.reshape(shape + (6, 3, 3))
    # the station kernels' derivatives by q: d(J_f(q') D)/dq_b = dJ_f/dq'_b D D_b
    qi = q.reshape(shape + (N, 3))[..., index, :]
    xs = numpy.broadcast_to(x[:, None], shape + (m, 1))
    qs = _sub_arc(p, qi, xs)
    D = _sub_arc(p, numpy.ones_like(qi), xs)                             # diag of dq'/dq
    djac = deriv.frame(qs, chart.integrals(qs), deriv.dintegrals(qs))[2]
    dJown = djac.reshape(shape + (m, 6, 3, 3)) * D[..., None, :, None] * D[..., None, None, :]
    Rb = R[..., index, :, :]                                             # (..., m, 3, 3)
    dJ = numpy.zeros(shape + (m, 6, n, n))
    for a in range(N):
        at_or_before = (a <= index)[:, None, None]                      # (m, 1, 1)
        before = (a < index)[:, None, None]
        at = (a == index)[:, None, None]
        for c in range(3):
            col = 3 * a + c
            vp = J[..., :3, col]                                         # (..., m, 3)
            out = dJ[..., col]                                           # (..., m, 6, n)
            # segments j < a: d col_v = W_j x v_p
            if a > 0:
                Wj = numpy.moveaxis(W[..., :a, :, :], -3, -2).reshape(shape + (3, 3 * a))
                out[..., :3, :3 * a] = numpy.where(
                    at_or_before, _cross_columns(Wj[..., None, :, :], vp), 0.0)
            # segment a itself, for a station beyond it
            Ra = R[..., a, None, :, :]
            dV = Ra @ dJtip[..., a, None, :3, :, c]
            dW = Ra @ dJtip[..., a, None, 3:, :, c]
            lever = position - P[..., a + 1, None, :]
            dlever = vp - V[..., a, None, :, c]
            own_v = dV + _cross_columns(dW, lever) + _cross_columns(W[..., a, None, :, :],
                                                                      dlever)
            out[..., :3, 3 * a:3 * a + 3] = numpy.where(before, own_v, 0.0)
            out[..., 3:, 3 * a:3 * a + 3] = numpy.where(before, dW, 0.0)
            # the segments beyond a up to the station's (its own columns included) turn
            w = W[..., a, None, :, c]
            beyond = J[..., :, 3 * a + 3:]
            turned = numpy.concatenate([_rotate_columns(w, beyond[..., :3, :]),
                                        _rotate_columns(w, beyond[..., 3:, :])], axis=-2)
            out[..., :, 3 * a + 3:] = numpy.where(before, turned, 0.0)
            # the station's own segment: its kernel's derivative
            own = numpy.concatenate([Rb @ dJown[..., :3, :, c], Rb @ dJown[..., 3:, :, c]],
                                    axis=-2)
            out[..., :, 3 * a:3 * a + 3] = numpy.where(at, own, out[..., :, 3 * a:3 * a + 3])
    return dJ
