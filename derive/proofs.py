"""SymPy-level checks of the derivation. Each returns a list of residuals that must be zero.

* the slice acceleration obtained by differentiating the position twice equals f_a o h_v
  (Eq. 15, with h_v of Eq. 16 corrected), in both bases;
* the slice Jacobian equals J_v^T o f_v (Eqs. 11-14), in both bases;
* G is the first column of Q_v and Q_vv = Q_v[:, (0, 1, 3, 5, 7)];
* the relative angular velocity of the tip frame satisfies skew(w) = dR/dt R^T;
* the bending chart (docs/model.md, Generalized coordinates and charts): its positions and tip frame equal the paper chart's, the
  series of its entire basis functions are their Taylor series, dR/dt R^T is antisymmetric,
  its separated integrand equals the Lagrange integrand, and (30 digits, random states) its
  H and inertia force are covariant with the paper chart's, H_u = J^T H_q J, tau_u = J^T tau_q;
* the paper chart's Eqs. 24, 28, 30 are the gradients of V_ext, V_bnd and D (docs/model.md,
  Energies; Damping models);
* separation of variables vs Lagrange: for one segment with a fixed base, the virtual-work
  integrand J(x)^T d2p/dt2 written as sum_kl f_v,k f_a,l J_k^T h_l equals the Lagrange
  integrand d/dt d(1/2|v(x)|^2)/dqd - d(1/2|v(x)|^2)/dq at every x, so after integrating,
  Eq. 18 with dm = M dx equals d/dt dT/dqd - dT/dq with T of the consistent mass model;
  and the integrated forms (closed-form Q_v against the Lagrangian built from closed-form
  Q_vv) agree numerically to 30 digits;
* rotating slices (thin disks, :mod:`.rotation`), in both charts: the disk's w^T I w equals the
  frame vectors' sum c_k |de_k/dt|^2 (moving base), and the separated integrand equals the
  Lagrange integrand of 1/2 w^T I w with w from dR/dt R^T (virtual work = Lagrange).
"""
import random

import sympy as sp

from . import bodies, charts, integrals, kinematics, loads, rotation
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
        "Eqs. 24, 28, 30 = gradients of V_ext, V_bnd, D": check_paper_loads_are_gradients(),
        "bending chart: positions and tip frame = the paper chart's": check_bending_positions(),
        "station frames = slice positions, rotations and their derivatives (both charts)":
            check_station_frames(),
        "bending chart: series of the basis functions = their closed forms":
            check_bending_series(),
        "bending chart: dR/dt R^T antisymmetric (omega_rel)": check_bending_rotation_rate(),
        "bending chart: separated integrand = Lagrange integrand":
            check_bending_lagrange_pointwise(),
        "tip payload: wrench = J^T m a_p = K_p [a; alpha] at rest": _payload_check(),
    }
    results.update(rotation.run_checks())   # rotating slices (thin disks, lifts A5)
    if verbose:
        for name, residual in results.items():
            print(f"{'ok ' if not residual else 'FAIL'}  {name}")
    return results


# ---- the bending-vector chart ----------------------------------------------------------------

def _bending_closed(expr):
    """Substitute the closed forms of the basis functions (functions of theta, x)."""
    return expr.subs(charts.entire_closed_forms())


def _paper_to_bending_subs():
    """u(q): tx = theta cos phi, ty = theta sin phi, L = theta r (and sqrt(tx^2+ty^2) = theta)."""
    from .symbols import L, tx, ty
    return {tx: theta * sp.cos(phi), ty: theta * sp.sin(phi), L: theta * r}


def _in_paper_coordinates(expr):
    from .symbols import sigma
    out = expr.subs(_paper_to_bending_subs())
    return _bending_closed(out).subs(sigma, theta ** 2)


def check_bending_positions():
    """The bending chart's slice position, tip offset and tip rotation are the paper chart's
    (docs/model.md, Frames and positions), once u = u(q) and the basis functions' closed forms are substituted."""
    paper, bending = charts.CHARTS["paper"], charts.CHARTS["bending"]
    res = list(_in_paper_coordinates(bending.slice_offset) - paper.slice_offset)
    res += list(_in_paper_coordinates(bending.tip_offset) - paper.tip_offset)
    res += list(_in_paper_coordinates(bending.tip_rotation) - paper.tip_rotation)
    return _nonzero(res)


def check_station_frames(samples=3, digits=30, seed=5):
    """The frame of slice x (charts.station_frame, the tip frame of the sub-arc q'(q, x)) is
    the slice's: its offset is the slice position p_i(x) - p_i, its rotation the slices'
    rotation R_i^T R(x) (:mod:`.rotation`), its Jacobian the derivative of that position by q
    and of the slices' angular velocity by qd; exact in the paper chart, with the closed forms
    of the basis functions (the sub-arc's S_k, C_k at theta x) at 30 digits in the bending
    chart."""
    out = []
    for name, chart in charts.CHARTS.items():
        R, d, J = charts.station_frame(chart)
        slice_offset, slice_rotation = chart.slice_offset, rotation.slice_rotation(name)
        w = rotation.slice_angular_velocity(name)
        direct = [slice_offset, slice_rotation, charts.jacobian(chart, slice_offset),
                  w.jacobian(chart.qd)]
        station = [d, R, J[:3, :], J[3:, :]]
        if name == "paper":
            out += _nonzero([e for a, b in zip(station, direct) for e in a - b])
            continue
        closed = charts.entire_closed_forms()
        sub_arc = {sym: closed[sym].subs(theta, theta * charts.S.x)
                   for family in (charts.S_VALUES, charts.C_VALUES) for sym in family
                   if sym in closed}
        residual = [e for a, b in zip(station, direct)
                    for e in a.applyfunc(lambda v: v.xreplace(sub_arc)) - b]
        out += rotation.numeric_residuals(name, residual, samples, seed)
    return out


def check_bending_series():
    """The Taylor series of the basis functions are those of their closed forms (to sigma^4)."""
    from .symbols import sigma
    closed = charts.entire_closed_forms()
    res = []
    for family in charts.ENTIRE_FAMILIES:
        for sym in family[:3]:
            series = charts.entire_series(sym, 4)
            taylor = sp.series(closed[sym].subs(theta, sp.sqrt(sigma)), sigma, 0, 5).removeO()
            res.append(sp.expand(series - taylor))
    return [e for e in res if e != 0]


def check_bending_rotation_rate():
    """dR/dt R^T is antisymmetric with the closed-form S_k, C_k, so its vee is omega_rel."""
    chart = charts.CHARTS["bending"]
    R = chart.tip_rotation
    W = R.applyfunc(lambda e: charts.rate(chart, e)) * R.T
    sym = _in_paper_coordinates(W + W.T)
    return _nonzero(list(sym))


def check_bending_lagrange_pointwise():
    """Bending chart, fixed base: the separated virtual-work integrand sum_kl f_v,k f_a,l
    J_k^T h_l equals the Lagrange integrand d/dt d(1/2|v|^2)/dud - d(1/2|v|^2)/du at every
    x, as an identity in the basis functions (chain rule through sigma)."""
    chart, sep = charts.CHARTS["bending"], charts.separation("bending")
    separated = sp.zeros(3, 1)
    for k, fv in enumerate(sep.f_v):
        for l, fa in enumerate(sep.f_a):
            separated += fv * fa * sep.blocks[k][:, 6:].T * sep.h[l]
    separated = separated.subs(FIXED_BASE)
    velocity = charts.jacobian(chart, chart.slice_offset) * chart.qd
    kinetic = (velocity.T * velocity)[0] / 2
    lagrange = sp.Matrix([charts.rate(chart, sp.diff(kinetic, v)) - charts.diff(chart, kinetic, c)
                          for c, v in zip(chart.q, chart.qd)]).subs(FIXED_BASE)
    return [e for e in (sp.expand(e) for e in lagrange - separated) if e != 0]


def _payload_check():
    return bodies.check_payload_virtual_work()


def check_paper_loads_are_gradients():
    """Eqs. 24, 28, 30 are the gradients of V_ext, V_bnd and D (docs/model.md,
    Energies; Damping models) that the kernels use; the damping load is Eq. 30 plus the axial
    damping load, and the chart's D_ax is loads.axial_dissipation()."""
    paper = charts.CHARTS["paper"]
    ext, bnd, dmp, _ = charts.elastic_loads(paper)
    return [e for e in sp.expand(sp.Matrix.vstack(
        ext - loads.extension_load(), bnd - loads.bending_load(),
        dmp - loads.damping_load() - loads.axial_damping_load(),
        sp.Matrix([paper.axial_dissipation - loads.axial_dissipation()]))) if e != 0]


def check_bending_covariance(samples=2, digits=30, seed=3):
    """H_u = J^T H_q J and tau_u = J^T tau_q (one segment, fixed base, consistent mass), with
    J = dq/du, qd = J ud, qdd = J udd + Jdot ud, at random generic states; max residual,
    relative. Both sides from the closed-form integrals of their own chart (Q_v, 30 digits)."""
    from .symbols import L, dL, ddL, dtx, dty, ddtx, ddty, tx, ty
    bending = charts.CHARTS["bending"]
    Qq = integrals.q_v("regularized")
    Hq = loads.extended_mass_matrix(Qq)[6:, 6:]
    tq = loads.inertia_extended_force(Qq)[6:, 0].subs(FIXED_BASE)
    Qb = charts.q_v_symbols("bending")
    Hu = charts.extended_mass_matrix("bending", Qb)[6:, 6:]
    tu = charts.inertia_extended_force("bending", Qb)[6:, 0].subs(FIXED_BASE)
    inputs = charts.integral_inputs("bending")
    closed = charts.integrals_closed("bending")
    qmap = bending.to_paper                         # q(u)
    J = qmap.jacobian(bending.q)
    qd_u = J * bending.qd
    qdd_u = J * bending.qdd + J.applyfunc(lambda e: charts.rate(bending, e)) * bending.qd
    rng = random.Random(seed)
    worst = 0.0
    for _ in range(samples):
        point = {tx: rng.uniform(-2, 2), ty: rng.uniform(-2, 2), L: rng.uniform(0.1, 1.0),
                 dtx: rng.uniform(-2, 2), dty: rng.uniform(-2, 2), dL: rng.uniform(-1, 1),
                 ddtx: rng.uniform(-2, 2), ddty: rng.uniform(-2, 2), ddL: rng.uniform(-1, 1),
                 m: 1}
        point = {k: sp.Rational(v).limit_denominator(10 ** 6) for k, v in point.items()}
        th = sp.sqrt(point[tx] ** 2 + point[ty] ** 2)
        values = {s: e.subs(theta, th) for s, e in zip(inputs, closed)}
        qpoint = dict(zip([theta, r, phi], [e.subs(point) for e in qmap]))
        qpoint.update(zip(qd, [e.subs(point) for e in qd_u]))
        qpoint.update(zip([ddtheta, ddr, ddphi], [e.subs(point) for e in qdd_u]))
        qpoint[m] = 1
        Jn = J.subs(point).evalf(digits)
        H1, H2 = Hu.subs(values).subs(point).evalf(digits), Jn.T * Hq.subs(qpoint).evalf(digits) * Jn
        t1, t2 = tu.subs(values).subs(point).evalf(digits), Jn.T * tq.subs(qpoint).evalf(digits)
        for a, b in ((H1, H2), (t1, t2)):
            scale = max(abs(v) for v in b) + 1
            worst = max(worst, float(max(abs(u - v) for u, v in zip(a, b)) / scale))
    return worst
