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
