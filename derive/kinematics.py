"""Kinematics of one segment in its base frame (paper Sec. 3.1 and 4.1; docs/model.md, Frames and
positions).

Vectors are the base-frame components of world vectors. The base frame rotates with angular
velocity ``omega`` (components in the base frame), so the world-frame time derivative of a
vector with components ``u`` has components ``omega x u + du/dt`` (:func:`vector_rate`).
Velocities and accelerations are obtained this way, by differentiating positions; the
paper's Eqs. 10, 15 and 16 are *checked* against the result, not transcribed.

These are the paper chart's own forms, in both bases (``"paper"`` and ``"regularized"``): the
blocks J_k and h_v that :mod:`.loads` pairs with the Appendix's integrals, and the paper
chart's slice position, tip frame and relative angular velocity that :mod:`.charts` puts into
its :class:`~.charts.Chart` (the tip frame's motion and Jacobian are then derived there, the
same way for every chart).
"""
import sympy as sp

from .symbols import TIME_RATES, accel, ddtheta, dphi, dtheta, omega, phi, q, r, theta, x

# unit vectors of the base frame and the bending plane (docs/model.md, Frames and positions)
z_axis = sp.Matrix([0, 0, 1])                              # z_i: backbone tangent at the base
bend_direction = sp.Matrix([sp.cos(phi), sp.sin(phi), 0])  # bhat_i: base -> curvature centre
bend_axis = sp.Matrix([-sp.sin(phi), sp.cos(phi), 0])      # s_i = z_i x bhat_i

a_vec = r * z_axis              # a_i = r_i z_i                     (Eq. 8)
b_vec = r * bend_direction      # b_i = r_i (cos phi x_i + sin phi y_i)  (Eq. 9)

sin_x = sp.sin(theta * x)       # s_x
cos_x = sp.cos(theta * x)       # c_x


def versine(u):
    """1 - cos(u), written as 2 sin(u/2)^2 so that it does not cancel for small u."""
    return 2 * sp.sin(u / 2) ** 2


def skew(u):
    """Cross-product matrix: skew(u) v = u x v."""
    return sp.Matrix([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])


def rate(expr):
    """Time derivative of a scalar (chain rule over :data:`TIME_RATES`)."""
    return sum((sp.diff(expr, s) * ds for s, ds in TIME_RATES.items()), sp.S.Zero)


def vector_rate(u):
    """Base-frame components of d/dt of the world vector whose components are ``u``."""
    return omega.cross(u) + u.applyfunc(rate)


def slice_offset(form="regularized"):
    """p_i(x) - p_i in the base frame.

    ``"paper"``: b + s_x a - c_x b  (Eq. 6 with c_i = p_i + b_i, Eq. 7);
    ``"regularized"``: s_x a + (1 - c_x) b, the same vector without the cancellation of b - c_x b.
    """
    if form == "paper":
        return b_vec + sin_x * a_vec - cos_x * b_vec
    return sin_x * a_vec + versine(theta * x) * b_vec


def slice_acceleration(form="regularized"):
    """d^2 p_i(x)/dt^2 (base-frame components), by differentiating the position twice."""
    return accel + vector_rate(vector_rate(slice_offset(form)))


def slice_extended_jacobian(form="regularized"):
    """3x9 Jacobian of p_i(x) w.r.t. [delta p_i (3), delta psi_i (3), delta q_i (3)].

    delta p_i is a displacement of the base point, delta psi_i a small rotation of the base frame
    (both in base-frame components), delta q_i = (delta theta, delta r, delta phi).
    """
    d = slice_offset(form)
    return sp.Matrix.hstack(sp.eye(3), -skew(d), d.jacobian(q))


def extended_jacobian(vec, translates):
    """3x9 Jacobian of a point/vector rigidly carried by the base frame plus its own q-dependence."""
    return sp.Matrix.hstack(sp.eye(3) if translates else sp.zeros(3), -skew(vec), vec.jacobian(q))


def theta_column(vec):
    """vec * J_theta as a 3x9 block (the paper's J_theta^T a^T, J_theta^T b^T)."""
    return sp.Matrix.hstack(sp.zeros(3, 6), vec, sp.zeros(3, 2))


def jacobian_blocks(form="regularized"):
    """The five 3x9 blocks of J_v (Eq. 13), paired with f_v (Eq. 14).

    paper:       [J_c, J_a, a J_theta, J_b, b J_theta]  with f_v = [1, s_x, x c_x, -c_x, x s_x]
    regularized: [J_p, J_a, a J_theta, J_b, b J_theta]  with f_v = [1, s_x, x c_x, 1 - c_x, x s_x]
    """
    first = extended_jacobian(b_vec, True) if form == "paper" else extended_jacobian(
        sp.zeros(3, 1), True)
    return [first, extended_jacobian(a_vec, False), theta_column(a_vec),
            extended_jacobian(b_vec, False), theta_column(b_vec)]


def h_v(form="regularized"):
    """The nine 3-vectors of h_v (Eq. 16, with the misprint b-dot -> b-ddot in block 6 corrected).

    paper:       [c'', a'', a' th', a th'', a th'^2, b'', b' th', b th'', b th'^2]
    regularized: the first block is p'' (the base-point acceleration) instead of c''.
    """
    a_d, b_d = vector_rate(a_vec), vector_rate(b_vec)
    a_dd, b_dd = vector_rate(a_d), vector_rate(b_d)
    first = accel + b_dd if form == "paper" else accel
    return [first, a_dd, a_d * dtheta, a_vec * ddtheta, a_vec * dtheta ** 2,
            b_dd, b_d * dtheta, b_vec * ddtheta, b_vec * dtheta ** 2]


def axis_angle_rotation(axis, angle):
    """Rot(s, t) = I + sin t S + (1 - cos t) S^2 (docs/model.md, Frames and positions),
    with 1 - cos t as a versine."""
    S = skew(axis)
    return sp.eye(3) + sp.sin(angle) * S + versine(angle) * S * S


def tip_rotation():
    """R_i^T R_{i+1} = Rot(s_i, theta_i) in base-frame components (Eq. 36)."""
    return axis_angle_rotation(bend_axis, theta)


def tip_offset():
    """p_{i+1} - p_i = sin(theta) a + (1 - cos theta) b  (Eq. 37)."""
    return slice_offset("regularized").subs(x, 1)


def relative_angular_velocity():
    """omega_{i+1} - omega_i in base-frame components.

    Rot(s, theta) = Rz(phi) Ry(theta) Rz(-phi), whose angular velocity is
    theta' s + phi' (z - Rot z) = theta' s + phi' ((1 - cos theta) z - sin theta bhat).
    :func:`ccdyn_derive.proofs.check_relative_angular_velocity` proves skew(w) = dR/dt R^T.
    """
    return dtheta * bend_axis + dphi * (versine(theta) * z_axis - sp.sin(theta) * bend_direction)

