"""One printer subclass per target. Every printing tweak lives here.

Symbols are mapped to array slots (``q[0]`` in C, ``q[..., 0]`` in NumPy) inside the printer,
from the :class:`~.spec_types.KernelSpec` inputs; nothing is string-replaced afterwards.
"""
import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.numpy import NumPyPrinter
from sympy.printing.precedence import precedence

PI_LITERAL = "3.14159265358979323846"


def slot_map(spec, style):
    """{input symbol: printed array slot} for a spec; style 'c' -> q[0], 'numpy' -> q[..., 0]."""
    slots = {}
    for arg in spec.inputs:
        for k, sym in enumerate(arg.entries):
            slots[sym] = f"{arg.name}[{k}]" if style == "c" else f"{arg.name}[..., {k}]"
    return slots


def _expand_shifted_trig(expr):
    """sin(u + c), cos(u + c) with c a number -> angle addition: sin u, cos u times constants."""
    def shifted(e):
        return (isinstance(e, (sp.sin, sp.cos)) and e.args[0].is_Add
                and any(t.is_number for t in e.args[0].args))

    def expand(e):
        arg = e.args[0]
        const = sp.Add(*[t for t in arg.args if t.is_number])
        s, c = sp.sin(arg - const), sp.cos(arg - const)
        if isinstance(e, sp.sin):
            return s * sp.cos(const) + c * sp.sin(const)
        return c * sp.cos(const) - s * sp.sin(const)

    return expr.replace(shifted, expand)


def _half_angles(exprs):
    """Where both u and u/2 are trigonometric arguments: sin u = 2 sin(u/2) cos(u/2) and
    cos u = 1 - 2 sin(u/2)^2 (no cancellation), so u/2 is the only angle evaluated."""
    args = {e.args[0] for x in exprs for e in x.atoms(sp.sin, sp.cos)}
    rules = {}
    for u in args:
        if u / 2 in args:
            half = u / 2
            rules[sp.sin(u)] = 2 * sp.sin(half) * sp.cos(half)
            rules[sp.cos(u)] = 1 - 2 * sp.sin(half) ** 2
    return [x.xreplace(rules) if rules else x for x in exprs]


class _SlotMixin:
    """Prints input symbols as array slots; small integer powers as products."""

    def prepared_form(self, tags):
        """A name for the form :meth:`prepare` gives the expressions of a kernel with these
        tags: targets that give the same form share one common-subexpression pass."""
        return "as derived"

    def prepare(self, exprs, tags):
        """The expressions as this target prints them best (before common subexpressions)."""
        return list(exprs)

    def __init__(self, slots, settings=None):
        super().__init__(settings or {})
        self._slots = slots

    def _print_Symbol(self, expr):
        if expr in self._slots:
            return self._slots[expr]
        return super()._print_Symbol(expr)

    _product_powers = 4

    def _print_Pow(self, expr):
        base, exponent = expr.as_base_exp()
        if exponent.is_Integer and 2 <= exponent <= self._product_powers:
            factor = self.parenthesize(base, precedence(expr))
            return "(" + "*".join([factor] * int(exponent)) + ")"
        if exponent.is_Integer and -self._product_powers <= exponent <= -1:
            return f"({self._one}/{self._print(base ** -exponent)})"
        return super()._print_Pow(expr)


class KernelCPrinter(_SlotMixin, C99CodePrinter):
    """C99 with array slots, no M_PI (not ISO C), and products for integer powers up to 16
    (a libm pow call costs more than the multiplications)."""
    _one = "1.0"
    _product_powers = 16

    def prepared_form(self, tags):
        if "integrals" in tags:
            return "as derived"
        return "fewer libm calls"

    def prepare(self, exprs, tags):
        """Fewer libm calls in the kinematic kernels: shifted angles by angle addition, whole
        angles from half angles. The integrals (closed forms that cancel) stay as derived."""
        if self.prepared_form(tags) == "as derived":
            return list(exprs)
        return _half_angles([_expand_shifted_trig(e) for e in exprs])

    def _print_UnitDirection(self, expr):
        t, s = (self._print(a) for a in expr.args)
        return f"(({s}) > 0.0 ? ({t})/sqrt({s}) : 0.0)"

    def _print_Pi(self, expr):
        return PI_LITERAL

    def _print_Exp1(self, expr):
        return "2.71828182845904523536"


class KernelLanesPrinter(KernelCPrinter):
    """The C kernels on vectors of CCDYN_LANES instances (ccdyn_lanes.h): the same prepared
    expressions and common subexpressions as KernelCPrinter (so each lane computes bit for
    bit what the scalar kernel does), libm's functions lane by lane (ccdyn_lanes_sin, ...:
    the math namespace prefix), and the unit direction's test lane by lane."""
    _ns = "ccdyn_lanes_"

    def _print_UnitDirection(self, expr):
        t, s = (self._print(a) for a in expr.args)
        return f"ccdyn_lanes_unit_direction({t}, {s})"


class KernelNumPyPrinter(_SlotMixin, NumPyPrinter):
    """NumPy with ``arr[..., k]`` slots so every kernel takes leading batch axes."""
    _one = "1.0"

    def __init__(self, slots, settings=None):
        super().__init__(slots, {"fully_qualified_modules": True, **(settings or {})})

    def _print_UnitDirection(self, expr):
        t, s = (self._print(a) for a in expr.args)
        return (f"numpy.where(({s}) > 0.0, ({t})/numpy.sqrt(numpy.where(({s}) > 0.0, {s}, 1.0)),"
                " 0.0)")

    def _print_Pi(self, expr):
        return PI_LITERAL


def printer_for(spec, target):
    if target == "c":
        return KernelCPrinter(slot_map(spec, "c"))
    if target == "numpy":
        return KernelNumPyPrinter(slot_map(spec, "numpy"))
    if target == "lanes":
        return KernelLanesPrinter(slot_map(spec, "c"))
    raise ValueError(f"unknown target {target!r}")

