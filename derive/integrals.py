"""The slice integrals, evaluated analytically by separating the integral variable (Sec. 3.1).

    Q_v(theta)  = int_0^1 f_v(x) f_a(x)^T dx     5x9   (Eq. 18)
    G(theta)    = int_0^1 f_v(x) dx              5     (Eq. 29) = first column of Q_v
    Q_vv(theta) = int_0^1 f_v(x) f_v(x)^T dx     5x5   (mass matrix; not in the paper)

Two bases are kept:

* ``"paper"``: f_v = [1, s_x, x c_x, -c_x, x s_x] (Eq. 14) and f_a (Eq. 17), paired with
  [c, a, a J_theta, b, b J_theta]; this is what the Appendix prints and what the LaTeX shows.
* ``"regularized"``: -c_x paired with b becomes 1 - c_x, and c = p + b becomes p, so nothing
  of size r = L/theta cancels when the segment is nearly straight. The kernels use this one.

Every entry has removable singularities at theta = 0 (divisions by theta^k whose numerators
cancel). The kernels evaluate the closed form above a switch and the Taylor series (exact
rational coefficients) below it; the switch and the order are the paper chart's series
settings (``charts.CHARTS["paper"].series``).

This is the paper chart's separated form written out literally, as the Appendix prints it:
:mod:`.charts` hands it to the kernels through the paper chart's :class:`~.charts.LiteralForm`,
and :mod:`.appendix` compares it with the printed paper entry by entry.
"""
from functools import lru_cache

import sympy as sp

from .symbols import theta, x

s_x, c_x = sp.sin(theta * x), sp.cos(theta * x)


def f_v(form="regularized"):
    """f_v(x) (Eq. 14): J_{i,x,v}^T = J_{i,v}^T o f_v(x)."""
    fourth = -c_x if form == "paper" else 1 - c_x
    return [sp.S.One, s_x, x * c_x, fourth, x * s_x]


def f_a(form="regularized"):
    """f_a(x) (Eq. 17): slice acceleration = f_a o h_v."""
    sixth = -c_x if form == "paper" else 1 - c_x
    return [sp.S.One, s_x, 2 * x * c_x, x * c_x, -x ** 2 * s_x, sixth, 2 * x * s_x, x * s_x,
            x ** 2 * c_x]


_E = sp.Symbol("E_")   # stands for exp(i theta x) while integrating


def integrate(expr):
    """int_0^1 expr dx in closed form, for expr a polynomial in x, s_x and c_x.

    Deterministic by construction (SymPy's general ``integrate`` is not, run to run): write
    s_x, c_x with E = exp(i theta x), expand into terms x^n E^k and use
    int_0^1 x^n e^{a x} dx = e^a sum_j (-1)^j n!/(n-j)! a^-(j+1) - (-1)^n n! a^-(n+1), a = i k theta.
    """
    I = sp.I
    body = sp.expand(expr.subs({s_x: (_E - 1 / _E) / (2 * I), c_x: (_E + 1 / _E) / 2}))
    shift = 8
    poly = sp.Poly(sp.expand(body * _E ** shift), x, _E)
    total = sp.S.Zero
    for (n, k), coeff in poly.terms():
        k -= shift
        if k == 0:
            total += coeff / (n + 1)
            continue
        a = I * k * theta
        e_a = sp.cos(k * theta) + I * sp.sin(k * theta)
        part = e_a * sum((-1) ** j * sp.factorial(n) / sp.factorial(n - j) / a ** (j + 1)
                         for j in range(n + 1))
        total += coeff * (part - (-1) ** n * sp.factorial(n) / a ** (n + 1))
    total = sp.expand(total)
    real = sp.expand((total + total.xreplace({I: -I})) / 2)
    return sp.collect(real, theta)


def _taylor(expr, order):
    """Taylor polynomial of expr in theta, up to theta^order (expr: polynomial in x, s_x, c_x)."""
    k = sp.Symbol("k_")
    sin_poly = sum(((-1) ** n * (k * x) ** (2 * n + 1) / sp.factorial(2 * n + 1)
                    for n in range(order // 2 + 1)), sp.S.Zero)
    cos_poly = sum(((-1) ** n * (k * x) ** (2 * n) / sp.factorial(2 * n)
                    for n in range(order // 2 + 1)), sp.S.Zero)
    poly = sp.Poly(sp.expand(expr.subs({s_x: sin_poly, c_x: cos_poly}).subs(k, theta)), theta, x)
    out = sp.S.Zero
    for (p_theta, p_x), coeff in poly.terms():
        if p_theta <= order:
            out += coeff * theta ** p_theta / (p_x + 1)
    return out


def _entries(form, columns):
    fv = f_v(form)
    return [[fv[i] * fa for fa in columns] for i in range(5)]


@lru_cache(maxsize=None)
def q_v(form="regularized"):
    """Q_v(theta), closed form, 5x9."""
    return sp.Matrix([[integrate(e) for e in row] for row in _entries(form, f_a(form))])


@lru_cache(maxsize=None)
def q_v_series(form, order):
    """Q_v(theta) as a Taylor polynomial up to theta^order, 5x9 (exact near theta = 0)."""
    return sp.Matrix([[_taylor(e, order) for e in row] for row in _entries(form, f_a(form))])


def g_vector(form="regularized"):
    """G(theta) = int f_v dx (Eq. 29); it is the first column of Q_v since f_a[0] = 1."""
    return sp.Matrix([integrate(e) for e in f_v(form)])


# f_v is a sub-vector of f_a: f_v = f_a[VV_COLUMNS], so Q_vv = Q_v[:, VV_COLUMNS]
VV_COLUMNS = (0, 1, 3, 5, 7)


@lru_cache(maxsize=None)
def q_vv(form="regularized"):
    """Q_vv(theta) = int f_v f_v^T dx, closed form, 5x5 (symmetric)."""
    fv = f_v(form)
    return sp.Matrix([[integrate(fv[i] * fv[j]) for j in range(5)] for i in range(5)])


def q_v_symbols(name="Q"):
    """A 5x9 matrix of placeholder symbols Q_{k,l} (0-based) that kernels take as input."""
    return sp.Matrix(5, 9, lambda k, l: sp.Symbol(f"{name}_{k}_{l}", real=True))
