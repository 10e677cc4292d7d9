"""One printer subclass per target. Every printing tweak lives here.

Symbols are mapped to array slots (``q[0]`` in C, ``q[..., 0]`` in NumPy) inside the printer,
from the :class:`~.specs.KernelSpec` inputs; nothing is string-replaced afterwards.
"""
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


class _SlotMixin:
    """Prints input symbols as array slots; small integer powers as products."""

    def __init__(self, slots, settings=None):
        super().__init__(settings or {})
        self._slots = slots

    def _print_Symbol(self, expr):
        if expr in self._slots:
            return self._slots[expr]
        return super()._print_Symbol(expr)

    def _print_Pow(self, expr):
        base, exponent = expr.as_base_exp()
        if exponent.is_Integer and 2 <= exponent <= 4:
            factor = self.parenthesize(base, precedence(expr))
            return "(" + "*".join([factor] * int(exponent)) + ")"
        if exponent.is_Integer and -4 <= exponent <= -1:
            return f"({self._one}/{self._print(base ** -exponent)})"
        return super()._print_Pow(expr)


class KernelCPrinter(_SlotMixin, C99CodePrinter):
    """C99 with array slots, no M_PI (not ISO C), and products for small powers."""
    _one = "1.0"

    def _print_UnitDirection(self, expr):
        t, s = (self._print(a) for a in expr.args)
        return f"(({s}) > 0.0 ? ({t})/sqrt({s}) : 0.0)"

    def _print_Pi(self, expr):
        return PI_LITERAL

    def _print_Exp1(self, expr):
        return "2.71828182845904523536"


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
    raise ValueError(f"unknown target {target!r}")

