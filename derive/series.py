"""Truncated Taylor series of the integrals, one per range of the bending angle.

The series kernels near straight carry every term that matters up to their switch (theta^30 in
the paper chart, sigma^15 in the bending chart), but closer to straight far fewer terms reach
the last bit. Each range below the switch gets a kernel truncated to the lowest order whose
dropped terms stay below a quarter of an ulp of every entry on the whole range; the order is
computed here from the exact rational coefficients, not chosen by hand. The ranges and the full
series' order are each chart's settings (:class:`~.charts.Series`); :func:`~.charts.series_levels`
applies this module to a chart.
"""
import sympy as sp

#: the dropped terms' bound, relative to the entry's smallest magnitude on the range
TAIL_BOUND = sp.Rational(1, 2 ** 55)


def _smallest_magnitude(poly, top):
    """Lower bound of |p(v)| on 0 <= v <= top for a series that alternates and decreases from
    its lowest term (every integral here): the lowest term at v = top minus what follows,
    or the value at the top, whichever is smaller."""
    coeffs = poly.all_coeffs()[::-1]
    low = next(k for k, c in enumerate(coeffs) if c != 0)
    return min(abs(poly.eval(top)), abs(coeffs[low]) * top ** low)


def truncation_order(polynomials, variable, top):
    """The lowest order K such that, for every polynomial, the terms above v^K sum (in
    magnitude, at v = top) to less than TAIL_BOUND times the entry's smallest magnitude."""
    top = sp.nsimplify(top)
    order = 0
    for expr in polynomials:
        if not expr.has(variable):
            continue
        poly = sp.Poly(expr, variable)
        coeffs = poly.all_coeffs()[::-1]
        floor = TAIL_BOUND * _smallest_magnitude(poly, top)
        tail = sp.S.Zero
        k = len(coeffs) - 1
        while k > 0 and tail + abs(coeffs[k]) * top ** k < floor:
            tail += abs(coeffs[k]) * top ** k
            k -= 1
        order = max(order, k)
    return order


def truncate(expr, variable, order):
    """expr with the powers of variable above order dropped."""
    if not expr.has(variable):
        return expr
    return sum((c * variable ** k for (k,), c in sp.Poly(expr, variable).terms() if k <= order),
               sp.S.Zero)


def levels(polynomials, variable, switches, to_variable=lambda theta: theta):
    """[(switch, order)] for each range theta < switch (switches increasing); to_variable maps
    theta to the series variable (theta itself, or sigma = theta^2)."""
    return [(s, truncation_order(polynomials, variable, to_variable(sp.nsimplify(s))))
            for s in switches]
