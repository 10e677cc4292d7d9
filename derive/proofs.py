"""SymPy-level checks of the derivation. Each returns a list of residuals that must be zero.

* the slice acceleration obtained by differentiating the position twice equals f_a o h_v
  (Eq. 15, with h_v of Eq. 16 corrected), in both bases;
* the slice Jacobian equals J_v^T o f_v (Eqs. 11-14), in both bases;
* G is the first column of Q_v and Q_vv = Q_v[:, (0, 1, 3, 5, 7)];
* the relative angular velocity of the tip frame satisfies skew(w) = dR/dt R^T;
* separation of variables vs Lagrange: for one segment with a fixed base, the virtual-work
  integrand J(x)^T d2p/dt2 written as sum_kl f_v,k f_a,l J_k^T h_l equals the Lagrange
  integrand d/dt d(1/2|v(x)|^2)/dqd - d(1/2|v(x)|^2)/dq at every x, so after integrating,
  Eq. 18 with dm = M dx equals d/dt dT/dqd - dT/dq with T of the consistent mass model;
  and the integrated forms (closed-form Q_v against the Lagrangian built from closed-form
  Q_vv) agree numerically to 30 digits.
"""
import random

import sympy as sp

from . import integrals, kinematics, loads
from .symbols import accel, alpha, ddphi, ddr, ddtheta, dphi, dr, dtheta, m, omega, phi, q, qd, r
from .symbols import theta

FIXED_BASE = {s: 0 for s in list(omega) + list(alpha) + list(accel)}


def is_zero(expr):
    """Exact zero test for trigonometric polynomials: rewrite in exponentials and expand."""
    expr = sp.expand(expr)
    if expr == 0:
        return True
    return sp.expand(sp.powsimp(sp.expand(expr.rewrite(sp.exp)))) == 0


def _nonzero(residuals):
    return [e for e in residuals if not is_zero(e)]


def check_slice_acceleration(form):
    fa, h = integrals.f_a(form), kinematics.h_v(form)
    separated = sum((fa[l] * h[l] for l in range(9)), sp.zeros(3, 1))
    direct = kinematics.slice_acceleration(form)
    return _nonzero(list(direct - separated))


def check_slice_jacobian(form):
    fv, blocks = integrals.f_v(form), kinematics.jacobian_blocks(form)
    separated = sum((fv[k] * blocks[k] for k in range(5)), sp.zeros(3, 9))
    direct = kinematics.slice_extended_jacobian(form)
    return _nonzero(list(direct - separated))


def check_forms_agree():
    """The paper's slice position and the regularized one are the same vector."""
    return _nonzero(list(kinematics.slice_offset("paper") - kinematics.slice_offset("regularized")))


def check_g_and_q_vv(form):
    Q = integrals.q_v(form)
    res = list(integrals.g_vector(form) - Q[:, 0])
    res += list(integrals.q_vv(form) - Q[:, list(integrals.VV_COLUMNS)])
    res += list(Q[:, 2] - 2 * Q[:, 3]) + list(Q[:, 6] - 2 * Q[:, 7])
    return _nonzero(res)


def check_relative_angular_velocity():
    R = kinematics.tip_rotation()
    W = R.applyfunc(kinematics.rate) * R.T
    return _nonzero(list(W - kinematics.skew(kinematics.relative_angular_velocity())))


def check_lagrange_pointwise(form="paper"):
    """Integrand of Eq. 18 (separated) == Lagrange integrand, at every x (fixed base, m = 1)."""
    fv, fa = integrals.f_v(form), integrals.f_a(form)
    blocks, h = kinematics.jacobian_blocks(form), kinematics.h_v(form)
    separated = sp.zeros(3, 1)
    for k in range(5):
        for l in range(9):
            separated += fv[k] * fa[l] * blocks[k][:, 6:].T * h[l]
    separated = separated.subs(FIXED_BASE)
    velocity = kinematics.slice_offset(form).jacobian(q) * qd
    kinetic = (velocity.T * velocity)[0] / 2
    lagrange = sp.Matrix([kinematics.rate(sp.diff(kinetic, v)) - sp.diff(kinetic, c)
                          for c, v in zip(q, qd)]).subs(FIXED_BASE)
    return _nonzero(list(lagrange - separated))


def check_lagrange_integrated(samples=3, digits=30, seed=1, q_v=None, q_vv_source=None):
    """Closed-form Eq. 18 vs d/dt dT/dqd - dT/dq with T = 1/2 M qd^T K(Q_vv) qd; max residual.

    ``q_v`` (used in Eq. 18) and ``q_vv_source`` (whose columns give Q_vv for T) default to the
    derived regularized Q_v; tests pass a corrupted one to show the check can fail.
    """
    Q = integrals.q_v("regularized") if q_v is None else q_v
    Qt = integrals.q_v("regularized") if q_vv_source is None else q_vv_source
    inertia = loads.inertia_extended_force(Q, "regularized")[6:, 0].subs(FIXED_BASE)
    K = loads.extended_mass_matrix(Qt, "regularized")[6:, 6:]
    kinetic = (qd.T * K * qd)[0] / 2
    lagrange = sp.Matrix([kinematics.rate(sp.diff(kinetic, v)) - sp.diff(kinetic, c)
                          for c, v in zip(q, qd)]).subs(FIXED_BASE)
    rng = random.Random(seed)
    worst = 0.0
    for _ in range(samples):
        point = {theta: rng.uniform(0.2, 2.8), r: rng.uniform(0.1, 1.0), phi: rng.uniform(-3, 3),
                 dtheta: rng.uniform(-2, 2), dr: rng.uniform(-2, 2), dphi: rng.uniform(-2, 2),
                 ddtheta: rng.uniform(-2, 2), ddr: rng.uniform(-2, 2), ddphi: rng.uniform(-2, 2),
                 m: rng.uniform(0.1, 1.0)}
        point = {k: sp.Rational(v).limit_denominator(10 ** 6) for k, v in point.items()}
        a = inertia.subs(point).evalf(digits)
        b = lagrange.subs(point).evalf(digits)
        scale = max(abs(v) for v in b) + 1
        worst = max(worst, float(max(abs(u - v) for u, v in zip(a, b)) / scale))
    return worst


def run_all(verbose=True):
    results = {
        "slice acceleration = f_a o h_v (paper basis)": check_slice_acceleration("paper"),
        "slice acceleration = f_a o h_v (regularized)": check_slice_acceleration("regularized"),
        "slice Jacobian = J_v^T o f_v (paper basis)": check_slice_jacobian("paper"),
        "slice Jacobian = J_v^T o f_v (regularized)": check_slice_jacobian("regularized"),
        "paper and regularized positions agree": check_forms_agree(),
        "G = Q_v(:,1), Q_vv = Q_v(:,[1,2,4,6,8]), Q(:,3) = 2Q(:,4), Q(:,7) = 2Q(:,8) (paper)":
            check_g_and_q_vv("paper"),
        "same relations (regularized)": check_g_and_q_vv("regularized"),
        "skew(omega_rel) = dR/dt R^T": check_relative_angular_velocity(),
        "Eq. 18 integrand = Lagrange integrand (paper basis)": check_lagrange_pointwise("paper"),
        "Eq. 18 integrand = Lagrange integrand (regularized)":
            check_lagrange_pointwise("regularized"),
    }
    if verbose:
        for name, residual in results.items():
            print(f"{'ok ' if not residual else 'FAIL'}  {name}")
    return results
