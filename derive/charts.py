"""Coordinate charts: the per-segment coordinates are a parameter of one pipeline.

Two charts (docs/model.md, Generalized coordinates and charts):

* ``paper``:   q_i = (theta_i, r_i, phi_i), the paper's coordinates (singular at straight);
* ``bending``: u_i = (tx_i, ty_i, L_i) = (theta cos phi, theta sin phi, theta r), the
  bending-vector chart, in which a straight segment (tx = ty = 0) is an ordinary state.

A :class:`Chart` says only what differs between them: its kernel-name prefix, the coordinate
symbols and their rates, the slice position p_i(x) - p_i and the tip frame (R_i^T R_{i+1}, p_{i+1} - p_i) in the
segment's base frame, the energies and dissipation functions, the actuator lengths, the
conversion to the paper chart. Everything else is derived from that by the functions below,
the same way for every chart: Jacobians, accelerations (by differentiating positions twice
with a moving base frame), the tip frame's motion and Jacobian, and the loads as gradients
of the energies (extension, bending) and of the dissipation (damping). Each chart also owns
its :class:`Series` settings: the variable of its integrals' Taylor series, the switch to the
closed form, the order and the shorter series kernels near straight.

Entire basis functions (bending chart). With sigma = theta^2 = tx^2 + ty^2,

    A(sigma, x) = sin(theta x) / theta         = x S1(sigma x^2)
    B(sigma, x) = (1 - cos(theta x)) / theta^2 = x^2 C1(sigma x^2)

are entire in sigma, and p_i(x) - p_i = L [A z + B (tx x + ty y)]. Their sigma-derivatives
A_k = d^k A / d sigma^k enter the Jacobians (k <= 1) and the accelerations (k <= 2); the chain
rule through sigma is applied by :func:`diff` and :func:`rate`. The values at x = 1,
S_k = A_k(sigma, 1) and C_k = B_k(sigma, 1) (S1, C1 of docs/model.md, Near-straight segments,
and their derivatives), give the tip frame. Nothing divides by theta: the kernels take the A/B
integrals and the S/C values as inputs, evaluated as Taylor series in sigma near straight and
in closed form elsewhere (:func:`integrals_series`, :func:`integrals_closed`).

The paper chart's separated form is not derived from basis symbols here: it is the literal
closed form of :mod:`.integrals` and :mod:`.loads` (the basis s_x, x c_x, ... of Eqs. 14, 17),
which :mod:`.appendix` compares with the paper's printed Appendix and which the paper chart's
kernels have always printed. Deriving it here instead would need s_x, c_x as basis symbols
and would print mathematically equal but differently arranged kernels, which round
differently; so the paper chart hands its literal form over as its :class:`LiteralForm`, and
every caller still asks a chart the same questions (prefix, series settings, integrals array,
separated loads).
"""
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, Dict, List, Optional, Tuple

import sympy as sp

from . import integrals, kinematics, loads, symbols as S
from .series import levels as truncation_levels
from .spec_types import flat

ENTIRE_ORDERS = 4   # sigma-derivatives 0..3 of each basis function get a symbol


class UnitDirection(sp.Function):
    """t / sqrt(sigma), taken as 0 at sigma = 0: a component of the unit bending direction
    (tx, ty)/theta, bounded but undefined at straight (docs/model.md, Damping models:
    the "paper" model). The
    printers emit it with the guard; it is a function of the coordinates only."""
    nargs = 2

    def fdiff(self, argindex=1):   # only ever differentiated w.r.t. rates, never coordinates
        raise NotImplementedError("UnitDirection is not differentiated by the derivation")

    def _latex(self, printer):
        return r"\frac{%s}{\theta}" % printer._print(self.args[0])


def _entire_symbols(letter):
    return [sp.Symbol(f"{letter}_{k}", real=True) for k in range(ENTIRE_ORDERS)]


# slice basis functions (integrated over x) and their values at the tip (x = 1)
A_FUNCTIONS, B_FUNCTIONS = _entire_symbols("A"), _entire_symbols("B")
S_VALUES, C_VALUES = _entire_symbols("S"), _entire_symbols("C")
ENTIRE_FAMILIES = (A_FUNCTIONS, B_FUNCTIONS, S_VALUES, C_VALUES)


@dataclass(frozen=True)
class Series:
    """How a chart's integrals kernels are evaluated: a Taylor series in ``variable`` for
    theta < switch, the closed form in theta above; shorter series for theta < each level."""
    variable: sp.Symbol               # the series variable: theta, or sigma = theta^2
    in_theta: sp.Expr                 # that variable as a function of S.theta
    in_coordinates: sp.Expr           # that variable as a function of the chart's coordinates
    switch: float                     # theta below which the Taylor series is used
    order: int                        # highest power of the variable kept
    levels: Tuple[float, ...]         # shorter series kernels for theta below these (series.py);
                                      # increasing, the last one is the switch

    def of_theta(self, value):
        """The series variable at theta = value."""
        return self.in_theta.subs(S.theta, value)

    def gradient(self, q):
        """d variable / d q for the chart's coordinates q (the chain rule through Qv)."""
        return [sp.diff(self.in_coordinates, c) for c in q]


@dataclass(frozen=True)
class LiteralForm:
    """A chart's separated form written out in closed form, instead of derived from basis
    symbols by :func:`separation` (the paper chart: :mod:`.integrals` and :mod:`.loads`)."""
    q_v_symbols: sp.Matrix                      # the integrals array's input symbols
    closed: Callable[[], sp.Matrix]             # Q_v in closed form
    series: Callable[[int], sp.Matrix]          # Q_v as Taylor polynomials to an order
    inertia_extended_force: Callable            # Q -> extended inertia force (9-vector)
    extended_mass_matrix: Callable              # Q -> extended mass matrix (9x9)
    centroid_offset: Callable                   # Q -> int (p(x) - p_i) dx


@dataclass(frozen=True)
class Chart:
    name: str
    prefix: str                       # kernel-name prefix: "" (paper) or "bending_"
    series: Series                    # how the integrals kernels are evaluated
    q: sp.Matrix                      # coordinates of one segment
    qd: sp.Matrix
    qdd: sp.Matrix
    coordinate_names: Tuple[str, ...]
    coordinate_meanings: Tuple[str, ...]
    time_rates: Dict                  # symbol -> its time derivative (incl. basis functions)
    partials: Dict                    # basis symbol -> {coordinate: d symbol / d coordinate}
    slice_offset: sp.Matrix           # p_i(x) - p_i, base frame
    tip_offset: sp.Matrix             # p_{i+1} - p_i, base frame
    tip_rotation: sp.Matrix           # R_i^T R_{i+1}
    station_coordinates: sp.Matrix    # the coordinates of the arc from the base to slice x
    arc_length: sp.Expr               # L_i
    extension_energy: sp.Expr         # V_ext
    bending_energy: sp.Expr           # V_bnd
    dissipation: Dict                 # damping model -> D(q, qd), axial damping D_ax included
    axial_dissipation: sp.Expr        # D_ax(q, qd), the part of every D that damps extension
    actuator_lengths: sp.Matrix       # l_i1, l_i2, l_i3
    to_paper: sp.Matrix               # (theta, r, phi) in this chart's coordinates
    angular_velocity: Optional[sp.Matrix] = None   # omega_rel in closed form, if proved elsewhere
    literal: Optional[LiteralForm] = None          # the separated form, if written out elsewhere

    @property
    def slice_basis(self):
        """The basis symbols that depend on x (integrated over the slices)."""
        return [s for s in self.partials if s in A_FUNCTIONS or s in B_FUNCTIONS]


def diff(chart, expr, var):
    """d expr / d var for a coordinate var, with the chain rule through the basis functions."""
    out = sp.diff(expr, var)
    for sym, parts in chart.partials.items():
        if var in parts and expr.has(sym):
            out += sp.diff(expr, sym) * parts[var]
    return out


def jacobian(chart, vec):
    """d vec / d q (chart coordinates), chain rule included."""
    return sp.Matrix(len(vec), 3, lambda i, j: diff(chart, vec[i], chart.q[j]))


def rate(chart, expr):
    """Time derivative of a scalar (chain rule over the chart's time rates)."""
    return sum((sp.diff(expr, s) * ds for s, ds in chart.time_rates.items() if expr.has(s)),
               sp.S.Zero)


def vector_rate(chart, vec):
    """Base-frame components of d/dt of the world vector with base-frame components vec."""
    return S.omega.cross(vec) + vec.applyfunc(lambda e: rate(chart, e))


def relative_angular_velocity(chart):
    """omega_{i+1} - omega_i in base-frame components: vee of dR/dt R^T (R = R_i^T R_{i+1}).

    The paper chart supplies the closed form theta' s + phi' (z - Rot z) instead, which
    :func:`ccdyn_derive.proofs.check_relative_angular_velocity` proves equal to it.
    """
    if chart.angular_velocity is not None:
        return chart.angular_velocity
    R = chart.tip_rotation
    W = R.applyfunc(lambda e: rate(chart, e)) * R.T
    W = (W - W.T) / 2
    return sp.Matrix([W[2, 1], W[0, 2], W[1, 0]])


def tip_jacobian(chart):
    """6x3 Jacobian of the tip frame motion [d(p_{i+1} - p_i); omega_rel] w.r.t. qd_i."""
    w = relative_angular_velocity(chart)
    return sp.Matrix.vstack(jacobian(chart, chart.tip_offset), w.jacobian(chart.qd))


def station_frame(chart):
    """The frame of slice x (docs/model.md, Stations along the backbone): rotation R_i^T R(x),
    offset p_i(x) - p_i and the 6x3 Jacobian [d offset/dq; d omega(x)/dqd], base frame.

    A constant-curvature arc from its base to slice x is itself an arc, of the same curvature
    and x times the arc length, with the coordinates ``chart.station_coordinates`` q'(q, x):
    (x theta, r, phi) in the paper chart, x u in the bending chart. So the slice's frame is
    the tip frame at q' (:func:`ccdyn_derive.proofs.check_station_frames` proves the offset
    equal to the slice position, and the rotation to the slices' rotation), and its Jacobian is
    the tip Jacobian at q' times dq'/dq. The basis values (S_k, C_k) in the result are those
    of the sub-arc: the kernels take the integrals array evaluated at q'.
    """
    sub = dict(zip(chart.q, chart.station_coordinates))
    chain = chart.station_coordinates.jacobian(chart.q)
    at = lambda e: e.xreplace(sub)
    return (chart.tip_rotation.applyfunc(at), chart.tip_offset.applyfunc(at),
            tip_jacobian(chart).applyfunc(at) * chain)


def tip_motion(chart):
    """(omega, alpha, a) of the tip frame i+1 in base-frame-i components, by differentiation."""
    w_tip = S.omega + relative_angular_velocity(chart)
    alpha_tip = vector_rate(chart, w_tip)
    acc_tip = S.accel + vector_rate(chart, vector_rate(chart, chart.tip_offset))
    return w_tip, alpha_tip, acc_tip


def slice_extended_jacobian(chart):
    """3x9 Jacobian of p_i(x) w.r.t. [delta p_i, delta psi_i, delta q_i] (base frame)."""
    d = chart.slice_offset
    return sp.Matrix.hstack(sp.eye(3), -kinematics.skew(d), jacobian(chart, d))


def slice_acceleration(chart):
    """d^2 p_i(x)/dt^2 (base-frame components), by differentiating the position twice."""
    return S.accel + vector_rate(chart, vector_rate(chart, chart.slice_offset))


def axial_dissipation(arc_length_rate):
    """D_ax = c_a Ldot^2 / (2 L0): Kelvin-Voigt damping of the axial strain eps = (L - L0)/L0,
    stress eta eps-dot over the area A, c_a = eta A (docs/model.md, Damping models). It is added
    to the dissipation of either damping model, in every chart."""
    return S.axial_damping * arc_length_rate ** 2 / (2 * S.rest_length)


def elastic_loads(chart):
    """[extension, bending, damping ("paper"), damping ("isotropic")] generalized forces:
    dV_ext/dq, dV_bnd/dq, dD/dqd (docs/model.md, Loads: the loads are gradients). Each damping
    model's D includes the axial damping D_ax (:func:`axial_dissipation`)."""
    grad = lambda V: sp.Matrix([diff(chart, V, c) for c in chart.q])
    return [grad(chart.extension_energy), grad(chart.bending_energy),
            sp.Matrix([sp.diff(chart.dissipation["paper"], v) for v in chart.qd]),
            sp.Matrix([sp.diff(chart.dissipation["isotropic"], v) for v in chart.qd])]


def actuator_jacobian(chart):
    return jacobian(chart, chart.actuator_lengths)


def drawn_slice_offset(chart):
    """p_i(x) - p_i with the slice basis functions in closed form (sinc of theta x, theta from
    the chart's coordinates), for drawing; nothing to replace in a chart without them."""
    th = chart.to_paper[0]
    return chart.slice_offset.subs({A_FUNCTIONS[0]: S.x * sp.sinc(th * S.x),
                                    B_FUNCTIONS[0]: S.x ** 2 * sp.sinc(th * S.x / 2) ** 2 / 2})


# ---- the separated form in a chart: Q_v = int f_v f_a^T dx -----------------------------------

def linear_parts(mat, basis):
    """mat = sum_k basis[k] M_k with basis[0] = 1: the list of coefficient matrices M_k."""
    zero = {b: 0 for b in basis[1:]}
    parts = [mat.subs(zero)]
    for b in basis[1:]:
        coeff = mat.applyfunc(lambda e: sp.diff(e, b))
        if any(e.has(*basis[1:]) for e in coeff):
            raise ValueError(f"{mat} is not linear in the basis functions")
        parts.append(coeff)
    rebuilt = sum((p * b for p, b in zip(parts, [sp.S.One] + list(basis[1:]))), sp.zeros(*mat.shape))
    assert (sp.expand(rebuilt - mat)).is_zero_matrix
    return parts


@dataclass(frozen=True)
class Separation:
    """J(x) = sum_k f_v[k] J_k and a(x) = sum_l f_a[l] h_l (Eqs. 13-17 in any chart)."""
    f_v: List[sp.Expr]          # basis symbols of the Jacobian (f_v[0] = 1)
    f_a: List[sp.Expr]          # basis symbols of the acceleration (f_a[0] = 1)
    blocks: List[sp.Matrix]     # J_k, 3x9 each
    h: List[sp.Matrix]          # h_l, 3-vectors


@lru_cache(maxsize=None)
def separation(chart_name):
    chart = CHARTS[chart_name]
    J = slice_extended_jacobian(chart)
    a = slice_acceleration(chart)
    used = lambda expr: [b for b in chart.slice_basis if expr.has(b)]
    f_v = [sp.S.One] + used(J)
    f_a = [sp.S.One] + used(a)
    return Separation(f_v, f_a, linear_parts(J, f_v), linear_parts(a, f_a))


def q_v_symbols(chart_name):
    literal = CHARTS[chart_name].literal
    if literal is not None:
        return literal.q_v_symbols
    sep = separation(chart_name)
    return sp.Matrix(len(sep.f_v), len(sep.f_a),
                     lambda k, l: sp.Symbol(f"Q_{k}_{l}", real=True))


def inertia_extended_force(chart_name, Q):
    """m * sum_{k,l} Q_v[k,l] J_k^T h_l (Eq. 18 in the chart), the extended 9-vector."""
    literal = CHARTS[chart_name].literal
    if literal is not None:
        return literal.inertia_extended_force(Q)
    sep = separation(chart_name)
    w = [sum((Q[k, l] * sep.h[l] for l in range(len(sep.f_a))), sp.zeros(3, 1))
         for k in range(len(sep.f_v))]
    return S.m * sum((sep.blocks[k].T * w[k] for k in range(len(sep.f_v))), sp.zeros(9, 1))


def vv_columns(chart_name):
    """Columns of Q_v that form Q_vv = int f_v f_v^T dx (f_v is a sub-vector of f_a)."""
    sep = separation(chart_name)
    return [sep.f_a.index(b) for b in sep.f_v]


def extended_mass_matrix(chart_name, Q):
    """K = m sum_{k,l} Q_vv[k,l] J_k^T J_l (9x9) over xi = [v_i, omega_i, qd_i]."""
    literal = CHARTS[chart_name].literal
    if literal is not None:
        return literal.extended_mass_matrix(Q)
    sep, cols = separation(chart_name), vv_columns(chart_name)
    out = sp.zeros(9, 9)
    for k in range(len(sep.f_v)):
        for l in range(len(sep.f_v)):
            out += Q[k, cols[l]] * sep.blocks[k].T * sep.blocks[l]
    return S.m * out


def centroid_offset(chart_name, Q):
    """int_0^1 (p_i(x) - p_i) dx = sum_k G[k] d_k with G = Q_v[:, 0]."""
    literal = CHARTS[chart_name].literal
    if literal is not None:
        return literal.centroid_offset(Q)
    chart, sep = CHARTS[chart_name], separation(chart_name)
    parts = linear_parts(chart.slice_offset, sep.f_v)
    return sum((Q[k, 0] * parts[k] for k in range(len(sep.f_v))), sp.zeros(3, 1))


# ---- the charts --------------------------------------------------------------------------------

def _entire_rates(sigma_rate):
    """d/dt of each basis symbol: F_k -> F_{k+1} sigma-dot (highest order: not differentiable)."""
    out = {}
    for family in ENTIRE_FAMILIES:
        for k in range(ENTIRE_ORDERS - 1):
            out[family[k]] = family[k + 1] * sigma_rate
    return out


def _paper_chart():
    th, r, ph = S.theta, S.r, S.phi
    A = sp.pi * S.radius ** 2
    kappa_rate = -S.dr / r ** 2
    axial = axial_dissipation(S.dtheta * r + th * S.dr)      # Ldot = thetadot r + theta rdot
    return Chart(
        name="paper", prefix="",
        series=Series(variable=th, in_theta=th, in_coordinates=th, switch=1.0, order=30,
                      levels=(0.25, 0.5, 1.0)),
        q=S.q, qd=S.qd, qdd=S.qdd,
        coordinate_names=("theta", "r", "phi"),
        coordinate_meanings=("theta (bending angle, rad)", "r (curvature radius, m)",
                             "phi (bending-plane angle, rad)"),
        time_rates=dict(S.TIME_RATES), partials={},
        slice_offset=kinematics.slice_offset("regularized"),
        tip_offset=kinematics.tip_offset(), tip_rotation=kinematics.tip_rotation(),
        station_coordinates=sp.Matrix([S.x * th, r, ph]),
        arc_length=th * r,
        extension_energy=S.youngs_modulus * A * (th * r - S.rest_length) ** 2 / (2 * S.rest_length),
        bending_energy=S.bending_stiffness / (2 * r ** 2),
        dissipation={"paper": S.damping * kappa_rate ** 2 / 2 + axial,
                     "isotropic": S.damping * (kappa_rate ** 2 + (S.dphi / r) ** 2) / 2 + axial},
        axial_dissipation=axial,
        actuator_lengths=loads.actuator_lengths(),
        to_paper=sp.Matrix([th, r, ph]),
        angular_velocity=kinematics.relative_angular_velocity(),
        # the Appendix's basis, regularized (integrals.py, loads.py): see the module docstring
        literal=LiteralForm(
            q_v_symbols=integrals.q_v_symbols("Q"),
            closed=lambda: integrals.q_v("regularized"),
            series=lambda order: integrals.q_v_series("regularized", order),
            inertia_extended_force=loads.inertia_extended_force,
            extended_mass_matrix=loads.extended_mass_matrix,
            centroid_offset=loads.centroid_offset),
    )


def _bending_chart():
    tx, ty, L = S.tx, S.ty, S.L
    sigma = tx ** 2 + ty ** 2
    sigma_rate = 2 * (tx * S.dtx + ty * S.dty)
    bend = sp.Matrix([tx, ty, 0])                 # theta bhat (base frame)
    w = sp.Matrix([-ty, tx, 0])                   # rotation vector theta s_i
    Sk, Ck = S_VALUES, C_VALUES
    A0, B0 = A_FUNCTIONS[0], B_FUNCTIONS[0]
    partials = {}
    for family in ENTIRE_FAMILIES:
        for k in range(ENTIRE_ORDERS - 1):
            partials[family[k]] = {tx: family[k + 1] * 2 * tx, ty: family[k + 1] * 2 * ty}
    W = kinematics.skew(w)
    area = sp.pi * S.radius ** 2
    theta = sp.sqrt(sigma)
    nx, ny = UnitDirection(tx, sigma), UnitDirection(ty, sigma)
    kappa_rate = (nx * S.dtx + ny * S.dty) / L - theta * S.dL / L ** 2      # d/dt (theta / L)
    curvature_rate = (S.ud[:2, 0] - bend[:2, 0] * S.dL / L) / L              # d/dt ((tx, ty)/L)
    axial = axial_dissipation(S.dL)
    betas = loads.actuator_angles()
    return Chart(
        name="bending", prefix="bending_",
        # sigma < 4; order 15 in sigma is theta^30, as in the paper chart
        series=Series(variable=S.sigma, in_theta=S.theta ** 2, in_coordinates=sigma, switch=2.0,
                      order=15, levels=(0.25, 0.5, 1.0, 2.0)),
        q=S.u, qd=S.ud, qdd=S.udd,
        coordinate_names=("tx", "ty", "L"),
        coordinate_meanings=("tx = theta cos(phi) (rad)", "ty = theta sin(phi) (rad)",
                             "L = theta r (arc length, m)"),
        time_rates={**S.BENDING_TIME_RATES, **_entire_rates(sigma_rate)}, partials=partials,
        slice_offset=L * (A0 * kinematics.z_axis + B0 * bend),
        tip_offset=L * (Sk[0] * kinematics.z_axis + Ck[0] * bend),
        tip_rotation=sp.eye(3) + Sk[0] * W + Ck[0] * W * W,
        station_coordinates=S.x * S.u,
        arc_length=L,
        extension_energy=S.youngs_modulus * area * (L - S.rest_length) ** 2 / (2 * S.rest_length),
        bending_energy=S.bending_stiffness * sigma / (2 * L ** 2),
        dissipation={"paper": S.damping * kappa_rate ** 2 / 2 + axial,
                     "isotropic": S.damping * (curvature_rate.T * curvature_rate)[0] / 2 + axial},
        axial_dissipation=axial,
        actuator_lengths=sp.Matrix([L - S.radius * (tx * sp.cos(b) + ty * sp.sin(b))
                                    for b in betas]),
        to_paper=sp.Matrix([theta, L / theta, sp.atan2(ty, tx)]),
    )


CHARTS = {"paper": _paper_chart(), "bending": _bending_chart()}


# ---- closed forms of the basis functions (for proofs and the integrals) ----------------------

def entire_closed_forms():
    """{basis symbol: closed form in theta (and x)}: A_0 = sin(theta x)/theta, B_0 =
    (1 - cos(theta x))/theta^2, F_{k+1} = dF_k/d sigma = (1/(2 theta)) dF_k/d theta."""
    th, x = S.theta, S.x
    out = {}
    for family, value in ((A_FUNCTIONS, sp.sin(th * x) / th),
                          (B_FUNCTIONS, (1 - sp.cos(th * x)) / th ** 2)):
        for k in range(ENTIRE_ORDERS):
            out[family[k]] = value
            value = sp.diff(value, th) / (2 * th)
    for values, family in ((S_VALUES, A_FUNCTIONS), (C_VALUES, B_FUNCTIONS)):
        for k in range(ENTIRE_ORDERS):
            out[values[k]] = out[family[k]].subs(x, 1)
    return out


def entire_series(symbol, order):
    """Taylor polynomial in sigma (exact rationals), up to sigma^order, of a basis symbol."""
    x, sigma = S.x, S.sigma
    family = next(f for f in ENTIRE_FAMILIES if symbol in f)
    k = family.index(symbol)
    shift = 1 if family in (A_FUNCTIONS, S_VALUES) else 2   # A: x^(2n+1)/(2n+1)!, B: x^(2n+2)/(2n+2)!
    at_tip = family in (S_VALUES, C_VALUES)
    out = sp.S.Zero
    for n in range(k, order + k + 1):
        coeff = sp.Integer(-1) ** n / sp.factorial(2 * n + shift)
        coeff *= sp.factorial(n) / sp.factorial(n - k)           # d^k/dsigma^k sigma^n
        out += coeff * sigma ** (n - k) * (1 if at_tip else x ** (2 * n + shift))
    return out


# ---- the integrals array of a chart -----------------------------------------------------------

END_VALUES = S_VALUES[:3] + C_VALUES[:3]   # S_k, C_k (k <= 2) at the tip, after Q_v


def integral_inputs(chart_name):
    """Symbols of the kernels' integral input: Q_v row-major, then (charts with entire basis
    functions) the tip values S_k, C_k."""
    ends = [] if CHARTS[chart_name].literal is not None else END_VALUES
    return flat(q_v_symbols(chart_name)) + ends


@lru_cache(maxsize=None)
def integrals_closed(chart_name):
    """The integrals array (row-major Q_v, then the tip values) in closed form, in theta."""
    literal = CHARTS[chart_name].literal
    if literal is not None:
        return flat(literal.closed())
    sep, closed = separation(chart_name), entire_closed_forms()
    entries = [integrals.integrate(sp.expand((fv * fa).subs(closed)))
               for fv in sep.f_v for fa in sep.f_a]
    return entries + [closed[v] for v in END_VALUES]


def integrals_series(chart_name, order=None):
    """The integrals array as Taylor polynomials in the chart's series variable (exact
    rationals), up to order (default: the chart's series order)."""
    return _integrals_series(chart_name, CHARTS[chart_name].series.order if order is None
                             else order)


@lru_cache(maxsize=None)
def _integrals_series(chart_name, order):
    literal = CHARTS[chart_name].literal
    if literal is not None:
        return flat(literal.series(order))
    x, sigma = S.x, S.sigma
    sep = separation(chart_name)

    def series(b):
        return sp.Poly(sp.S.One if b == 1 else entire_series(b, order), sigma, x)

    entries = []
    for fv in sep.f_v:
        for fa in sep.f_a:
            product = series(fv) * series(fa)
            entries.append(sum((c * sigma ** i / (j + 1) for (i, j), c in product.terms()
                                if i <= order), sp.S.Zero))
    return entries + [entire_series(v, order) for v in END_VALUES]


@lru_cache(maxsize=None)
def series_levels(chart_name):
    """[(switch, order)]: the chart's shorter series kernels, for theta < switch."""
    settings = CHARTS[chart_name].series
    assert settings.levels[-1] == settings.switch
    return series_levels_of(integrals_series(chart_name), settings)


def series_levels_of(polynomials, settings):
    """[(switch, order)] for polynomials in the series variable of settings (a :class:`Series`),
    each order the lowest that reaches the last bit on theta < switch (:mod:`.series`)."""
    return truncation_levels(polynomials, settings.variable, settings.levels, settings.of_theta)
