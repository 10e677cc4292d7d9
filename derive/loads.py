"""Generalized loads of one segment (paper Sec. 3, docs/model.md, Loads).

All loads are on the load side of Eq. 3:  J_act^T tau_act = sum_i tau_load,i.

The inertia (+ gravity) load of a segment is computed as an *extended* generalized force, the
9-vector dual to [delta p_i, delta psi_i, delta q_i] (base-point displacement, small rotation
of the base frame, own coordinates), all in base-frame components:

    F_ext = m * sum_{k,l} Q_v[k,l] A_k^T h_l          (Eq. 18, J_v^T o Q_v o h_v)

Its first three entries are the inertia force int a(x) dm, the next three its moment about p_i,
the last three the segment's own tau_inr. The recursion (Algorithm 1) passes the first six to
the segments before it. Gravity enters as a base acceleration of -g, exactly like Eq. 29.

These are the paper chart's closed forms, written with the Appendix's basis (kept literal so
that :mod:`.appendix` and the proofs compare them with the printed paper): the paper chart's
separated form (:class:`~.charts.LiteralForm`) and its actuator lengths come from here, while
its elastic and damping loads are derived as gradients in :mod:`.charts`; Eqs. 24, 28, 30
below are the paper's printed loads, which :mod:`.proofs` checks against those gradients
(with the axial damping load, which the paper does not have, added to Eq. 30).
"""
import sympy as sp

from . import integrals, kinematics
from .symbols import (axial_damping, bending_stiffness, damping, dr, dtheta, gvec, m, phi, q,
                      r, radius, rest_length, theta, youngs_modulus)


def inertia_extended_force(Q, form="regularized"):
    """m * J_v^T o Q_v o h_v as the extended 9-vector (Q: 5x9 matrix of symbols or expressions)."""
    blocks, h = kinematics.jacobian_blocks(form), kinematics.h_v(form)
    w = [sum((Q[k, l] * h[l] for l in range(9)), sp.zeros(3, 1)) for k in range(5)]
    return m * sum((blocks[k].T * w[k] for k in range(5)), sp.zeros(9, 1))


def extended_mass_matrix(Q, form="regularized"):
    """K = m * sum_{k,l} Q_vv[k,l] A_k^T A_l (9x9): the segment's T = 1/2 xi^T K xi.

    Q is the 5x9 Q_v; Q_vv = Q_v[:, VV_COLUMNS]. xi = [v_i, omega_i, qd_i] (base frame).
    """
    blocks = kinematics.jacobian_blocks(form)
    Qvv = Q[:, list(integrals.VV_COLUMNS)]
    out = sp.zeros(9, 9)
    for k in range(5):
        for l in range(5):
            out += Qvv[k, l] * blocks[k].T * blocks[l]
    return m * out


def centroid_offset(Q, form="regularized"):
    """int_0^1 (p_i(x) - p_i) dx = sum_k G[k] (vector_k), with G = Q_v[:, 0]."""
    a, b = kinematics.a_vec, kinematics.b_vec
    if form == "paper":
        return Q[0, 0] * b + Q[1, 0] * a + Q[3, 0] * b
    return Q[1, 0] * a + Q[3, 0] * b


def cross_section_area():
    return sp.pi * radius ** 2   # A = pi R^2 (Eq. 20)


def extension_load():
    """tau_ext (Eq. 24): E A (theta r - L0) / L0 * (r e_theta + theta e_r)."""
    strain_force = youngs_modulus * cross_section_area() * (theta * r - rest_length) / rest_length
    return sp.Matrix([strain_force * r, strain_force * theta, 0])


def bending_load():
    """tau_bnd (Eq. 28): -K / r^3 e_r."""
    return sp.Matrix([0, -bending_stiffness / r ** 3, 0])


def damping_load():
    """tau_dmp (Eq. 30): c rdot / r^4 e_r."""
    return sp.Matrix([0, damping * dr / r ** 4, 0])


def axial_damping_load():
    """tau_ax (not in the paper): c_a Ldot / L0 * (r e_theta + theta e_r), Ldot = thetadot r +
    theta rdot, the gradient of D_ax = c_a Ldot^2 / (2 L0) by the rates (docs/model.md,
    Damping models: axial damping); it has the direction of tau_ext (Eq. 24)."""
    strain_rate_force = axial_damping * (dtheta * r + theta * dr) / rest_length
    return sp.Matrix([strain_rate_force * r, strain_rate_force * theta, 0])


def gravity_load_fixed_base(form="regularized"):
    """tau_gvt (Eq. 29) of one segment whose base is fixed: -int J(x)^T g dm, own columns only.

    The kernels do not use this (gravity rides on the base acceleration); it is here for the
    LaTeX and for the proofs. It equals the paper's  M g (J^T o G) z_0  with dm = m dx.
    """
    G = integrals.g_vector(form)
    blocks = kinematics.jacobian_blocks(form)
    return -m * sum((G[k] * blocks[k][:, 6:].T * gvec for k in range(5)), sp.zeros(3, 1))


def actuator_angles():
    """beta_j = 2 pi j / 3 - pi / 6, j = 1, 2, 3 (Eq. 32)."""
    return [2 * sp.pi * j / 3 - sp.pi / 6 for j in (1, 2, 3)]


def actuator_lengths():
    """l_ij = theta (r - R cos(beta_j - phi))  (Eqs. 31-32)."""
    return sp.Matrix([theta * (r - radius * sp.cos(beta - phi)) for beta in actuator_angles()])


def actuator_jacobian():
    """J_act,i = d l_i / d q_i (3x3), Eqs. 34-35 derived (the last term of Eq. 33 is phi-dot)."""
    return actuator_lengths().jacobian(q)


def elastic_energy():
    """V_ext + V_bnd of one segment (docs/model.md, Energies): 1/2 E A (theta r - L0)^2 / L0 + 1/2 K / r^2."""
    return (youngs_modulus * cross_section_area() * (theta * r - rest_length) ** 2
            / (2 * rest_length) + bending_stiffness / (2 * r ** 2))


def bending_stiffness_energy():
    """V_bnd = 1/2 K / r^2 (docs/model.md, Energies)."""
    return bending_stiffness / (2 * r ** 2)


def dissipation():
    """Rayleigh dissipation D = 1/2 c (d kappa/dt)^2 (docs/model.md, Damping models)."""
    return damping * (dr / r ** 2) ** 2 / 2


def axial_dissipation():
    """D_ax = 1/2 c_a Ldot^2 / L0, Ldot = thetadot r + theta rdot (docs/model.md, Damping
    models: axial damping)."""
    return axial_damping * (dtheta * r + theta * dr) ** 2 / (2 * rest_length)


__all__ = ["inertia_extended_force", "extended_mass_matrix", "centroid_offset",
           "extension_load", "bending_load", "damping_load", "axial_damping_load",
           "gravity_load_fixed_base",
           "actuator_jacobian", "actuator_lengths", "elastic_energy", "bending_stiffness_energy",
           "dissipation", "axial_dissipation"]
