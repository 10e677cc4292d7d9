"""Analytic derivatives of the per-segment kernels, as more KernelSpecs.

Every derivative kernel is the symbolic Jacobian of a value kernel of :mod:`.specs`,
differentiated by SymPy and printed through the same CSE and templates. The recursion that
propagates them over the chain (forward pass for the frames' motion and its tangents,
backward pass for the wrenches and theirs) is hand-written: ``ccdyn_gen/csrc/
ccdyn_derivatives.c`` (C) and ``ccdyn_gen/derivatives.py`` (NumPy).

Kernels, per chart (``{prefix}``: the chart's prefix, "" for the paper chart, "bending_" for
the bending chart):

* ``{prefix}segment_integrals_{series,closed}_derivative``: d Qv / d v of the integrals array,
  v = theta (paper chart) or v = sigma = theta^2 (bending chart; the tip values S_k, C_k
  included), from the same Taylor series (below the switch) and closed forms (above it).
* ``{prefix}segment_{inertia,tip_motion,frame,elastic,actuation}_derivatives``: the value
  kernel's outputs (same names and layout, so one call gives both; not for the frame, whose
  value kernel the recursion calls itself so that H is bit for bit the mass matrix's) and,
  for each input it is differentiated by, ``d<output>_d<input>``: row-major
  (output size) x (input size), ``d<output>_d<input>[a * n_in + b] = d output[a] / d input[b]``.
* ``payload_inertia_derivatives``: the tip payload's wrench and its derivative by the tip
  frame's motion (chart-independent).

Chain rule through the integrals. The value kernels take the integrals array Qv as an input;
the derivative kernels take Qv and its derivative dQv = d Qv / d v, and their d/dq is the total
derivative  d/dq_k = partial/partial q_k + sum_j (partial/partial Qv_j) dQv_j dv/dq_k  with
v the chart's series variable: dv/dq = (1, 0, 0) (paper) or (2 tx, 2 ty, 0) (bending). The
slice mass m is an input: the recursion adds the "paper" mass model's m(q) = M / L(q)
(everything is linear in m).

Which inputs: inertia by q, qd and the base angular velocity (its derivatives by the base's
linear and angular acceleration and by qdd are columns of the extended mass matrix K, which
the recursion has anyway); tip motion by q, qd and the base angular velocity (it is linear in
the base's angular and linear acceleration, with the tip frame's R and d as coefficients:
d omega'/d(alpha, a) = 0, d alpha'/d alpha = R^T, d alpha'/d a = 0, d a'/d a = R^T,
d a'/d alpha = -R^T skew(d), which the recursion applies itself; checked in
tests/test_derivatives.py); frame and actuation by q; elastic loads by q and qd.

The "paper" damping model in the bending chart contains the unit bending direction
n = (tx, ty)/theta (charts.UnitDirection, taken as 0 at theta = 0). For theta > 0 the kernels
give its exact derivatives (dn_x/dtx = ty^2/theta^3, ..., d theta/dtx = n_x: entries grow like
1/theta near straight, as the force turns with n). At theta = 0 exactly every derivative of
n and of theta is returned as 0: there the force is 0 for every rate and every L
(docs/model.md, Damping models),
so its derivatives by qd and L (= 0) are exact, while the derivatives by tx, ty do not exist
(the force jumps) and are returned as 0 too. The isotropic model is smooth everywhere.
"""
import random

import sympy as sp

from . import charts, symbols as S
from .series import truncate
from .spec_types import ArrayArg, KernelSpec, fused_spec

# value kernel role -> the inputs it is differentiated by: (input name, slots or None = all)
DIFFERENTIATE = {
    "segment_inertia": (("q", None), ("qd", None), ("base", (0, 1, 2))),
    "segment_tip_motion": (("q", None), ("qd", None), ("base", (0, 1, 2))),
    "segment_frame": (("q", None),),
    "segment_elastic": (("q", None), ("qd", None)),
    "segment_actuation": (("q", None),),
    # the slices' rotation (slice inertia model "disk"): like segment_inertia (its
    # derivatives by alpha, a and qdd are the columns of K_rot, the disk mass kernel's)
    "segment_disk_inertia": (("q", None), ("qd", None), ("base", (0, 1, 2))),
}
# value kernels linear in the integrals array (no term free of it): d/dQv_j is the coefficient
# of Qv_j, read off by setting Qv to the j-th unit vector (checked: _linear_in)
LINEAR_IN_INTEGRALS = {"segment_disk_inertia"}
# value kernels whose derivative kernel leaves the values out (the recursion calls the value
# kernel itself, so that e.g. H from these frames is bit for bit the mass matrix's)
WITHOUT_VALUES = {"segment_frame"}
# chart-independent kernels: the tip payload's wrench, by the tip frame's motion
PAYLOAD_DIFFERENTIATE = {"payload_inertia": (("tip", None),)}


def _derivative_symbol(sym):
    return sp.Symbol("d" + sym.name, real=True)


def _remove_unit_direction(expr, chart):
    """Replace UnitDirection(t, sigma) and sqrt(sigma) by symbols, with their gradients.

    Returns (expr with symbols, {symbol: (value, [d value / d q_k for each k])}). With
    (tx, ty) the chart's first two coordinates; only the bending chart's "paper" damping has
    these forms (its unit bending direction), every other expression is returned as it is.
    """
    tx, ty = chart.q[0], chart.q[1]
    sigma = tx ** 2 + ty ** 2
    U = charts.UnitDirection

    def forms(e):   # the unit direction, or theta = sqrt(sigma) to an odd power
        return [t for t in sp.preorder_traversal(e) if isinstance(t, U)
                or (t.is_Pow and t.base == sigma and not t.exp.is_Integer)]

    if not forms(expr):
        return expr, {}
    nx, ny, th = sp.symbols("n_x n_y theta_b", real=True)

    def cubed(a):   # a / theta^3, printed with the guard: 0 at straight
        return U(a, sigma ** 3)

    replacements = {U(tx, sigma): nx, U(ty, sigma): ny, sp.sqrt(sigma): th}
    out = expr.xreplace(replacements)
    left = forms(out)
    if left:
        raise ValueError(f"unexpected forms of the unit direction left: {left}")
    grads = {nx: (U(tx, sigma), [cubed(ty ** 2), -cubed(tx * ty), sp.S.Zero]),
             ny: (U(ty, sigma), [-cubed(tx * ty), cubed(tx ** 2), sp.S.Zero]),
             th: (sp.sqrt(sigma), [U(tx, sigma), U(ty, sigma), sp.S.Zero])}
    return out, grads


def _linear_in(expr, symbols, coefficients, seed=0):
    """Whether expr = sum_j coefficients[j] symbols[j] at two random points, to rounding (a
    term free of the symbols, or one of higher degree, fails at almost every point)."""
    rng = random.Random(seed)
    for _ in range(2):
        point = {s: sp.Float(rng.uniform(0.5, 1.5)) for s in expr.free_symbols}
        value = complex(expr.xreplace(point))
        terms = [complex((c * s).xreplace(point)) for s, c in zip(symbols, coefficients)]
        if abs(value - sum(terms)) > 1e-12 * (1.0 + sum(abs(t) for t in terms)):
            return False
    return True


def _integrals_partials(body, qv_entries, linear):
    """[(d body / d Qv_j, j)] for the Qv_j that body has; linear: body is linear in Qv
    (LINEAR_IN_INTEGRALS), so each partial is body at Qv = e_j (checked)."""
    present = [j for j, s in enumerate(qv_entries) if body.has(s)]
    if not linear:
        return [(sp.diff(body, qv_entries[j]), j) for j in present]
    zero = {s: sp.S.Zero for s in qv_entries}
    out = [(body.xreplace({**zero, qv_entries[j]: sp.S.One}), j) for j in present]
    if not _linear_in(body, [qv_entries[j] for j in present], [c for c, _ in out]):
        raise ValueError("a kernel of LINEAR_IN_INTEGRALS is not linear in Qv")
    return out


def _gradient(expr, arg, slots, chart, qv_entries, dqv_entries, linear=False):
    """d expr / d arg[b] for b in slots; for arg q the total derivative (chain rules)."""
    if arg.name != "q":
        return [sp.diff(expr, arg.entries[b]) for b in slots]
    body, hidden = _remove_unit_direction(expr, chart)
    through_qv = sum((d * dqv_entries[j] for d, j in _integrals_partials(body, qv_entries,
                                                                         linear)), sp.S.Zero)
    dv = chart.series.gradient(chart.q)
    back = {sym: value for sym, (value, _) in hidden.items()}
    out = []
    for b in slots:
        d = sp.diff(body, arg.entries[b]) + through_qv * dv[b]
        for sym, (_, grad) in hidden.items():
            if body.has(sym) and grad[b] != 0:
                d += sp.diff(body, sym) * grad[b]
        out.append(d.xreplace(back) if hidden else d)
    return out


def derivative_spec(spec, chart, wrt=None):
    """The derivative kernel of a value kernel: its outputs (unless the role is in
    WITHOUT_VALUES) and their Jacobians. chart is None for chart-independent kernels."""
    role = spec.name[len(chart.prefix):] if chart is not None else spec.name
    wrt = DIFFERENTIATE[role] if wrt is None else wrt
    by_name = {a.name: a for a in spec.inputs}
    inputs = list(spec.inputs)
    qv_entries, dqv_entries = [], []
    if "Qv" in by_name:
        qv = by_name["Qv"]
        qv_entries = qv.entries
        dqv_entries = [_derivative_symbol(s) for s in qv_entries]
        variable = chart.series.variable
        dqv = ArrayArg("dQv", dqv_entries, [f"d/d{variable} of Qv[{k}]"
                                            for k in range(qv.size)])
        inputs.insert(inputs.index(qv) + 1, dqv)
    outputs = [] if role in WITHOUT_VALUES else list(spec.outputs)
    for out in spec.outputs:
        for name, slots in wrt:
            arg = by_name[name]
            slots = tuple(range(arg.size)) if slots is None else slots
            entries, meanings = [], []
            for a, e in enumerate(out.entries):
                grads = _gradient(e, arg, slots, chart, qv_entries, dqv_entries,
                                  role in LINEAR_IN_INTEGRALS)
                for b, g in zip(slots, grads):
                    entries.append(g)
                    meanings.append(f"d {out.name}[{a}] / d {arg.name}[{b}]")
            outputs.append(ArrayArg(f"d{out.name}_d{name}", entries, meanings))
    wrt_text = ", ".join(name if slots is None else f"{name}[{slots[0]}:{slots[-1] + 1}]"
                         for name, slots in wrt)
    doc = (f"Derivatives of {spec.name} by {wrt_text}"
           + ("" if role in WITHOUT_VALUES else ", with the values")
           + (f" (total derivatives: d/dq includes the chain rule through the integrals, "
              f"dQv = d Qv / d {chart.series.variable})"
              if qv_entries else "")
           + f". d<out>_d<in>[a * n_in + b] = d out[a] / d in[b]. Value kernel: {spec.doc}")
    return KernelSpec(spec.name + "_derivatives", doc, inputs, outputs,
                      spec.equations + ", differentiated", ["derivatives"] + list(spec.tags))


def integrals_derivative_spec(spec, chart):
    """d Qv / d v of an integrals kernel (series or closed form), v its own input.

    The series is differentiated term by term (from the expanded polynomial, then printed in
    Horner form like the value kernel), the closed form as it is. The closed form's input is
    theta whatever the chart's series variable v; its derivative is d/dv = (d/dtheta) /
    (dv/dtheta) (bending chart: v = sigma = theta^2, 1 / (2 theta); paper chart: v = theta).
    """
    (arg,) = spec.inputs
    (out,) = spec.outputs
    (v,) = arg.entries
    series = "series" in spec.name
    sources = charts.integrals_series(chart.name) if series else out.entries
    dv_dtheta = sp.diff(chart.series.in_theta, S.theta)
    if not series and v != S.theta:
        raise ValueError(f"{spec.name}: the closed form's input must be theta, got {v}")
    entries = []
    for e in sources:
        if series:   # term by term (sp.diff on these long polynomials is slow)
            d = sp.Poly(e, v).diff(v).as_expr()
            entries.append(sp.horner(d, wrt=v) if d.has(v) else d)
        else:
            entries.append(sp.diff(e, v) / dv_dtheta)
    variable = chart.series.variable
    doc = (f"d/d{variable} of {spec.name} (same input): the derivative of every entry of the "
           f"integrals array. Value kernel: {spec.doc}")
    return KernelSpec(spec.name + "_derivative", doc, [arg],
                      [ArrayArg("dQv", entries, [f"d/d{variable} of {m}" for m in out.meanings])],
                      spec.equations + ", differentiated", ["derivatives", "integrals"])


def series_derivative_levels(chart):
    """[(switch, order, polynomials)]: d Qv / d v as series truncated per range of theta (the
    value kernels' switches), each order computed on the derivative polynomials themselves
    (derive/series.py), so that each reaches the last bit on its range."""
    v = chart.series.variable
    polys = [sp.Poly(e, v).diff(v).as_expr() if e.has(v) else sp.S.Zero
             for e in charts.integrals_series(chart.name)]
    return [(switch, order, [truncate(e, v, order) for e in polys])
            for switch, order in charts.series_levels_of(polys, chart.series)]


def level_derivative_specs(value_specs, chart):
    """d Qv / d v kernels by range, beside the value kernels of the same ranges."""
    variable = chart.series.variable
    out = []
    for k, (switch, order, polys) in enumerate(series_derivative_levels(chart)):
        spec = {s.name: s for s in value_specs}[f"{chart.prefix}segment_integrals_series_{k}"]
        (arg,), (values,) = spec.inputs, spec.outputs
        (v,) = arg.entries
        entries = [sp.horner(e, wrt=v) if e.has(v) else e for e in polys]
        out.append(KernelSpec(
            spec.name + "_derivative",
            f"d/d{variable} of the integrals array as a Taylor series to {variable}^{order}: "
            f"use for theta < {switch}. Value kernel: {spec.doc}", [arg],
            [ArrayArg("dQv", entries, [f"d/d{variable} of {m}" for m in values.meanings])],
            spec.equations + ", differentiated", ["derivatives", "integrals"]))
    return out


FORWARD_DERIVATIVE_PARTS = ("segment_inertia_derivatives", "segment_tip_motion_derivatives")


def derivative_specs(value_specs):
    """The derivative kernels of both charts, from the value kernels' specs."""
    by_name = {s.name: s for s in value_specs}
    out = []
    for chart in charts.CHARTS.values():
        prefix = chart.prefix
        for kind in ("series", "closed"):
            out.append(integrals_derivative_spec(
                by_name[f"{prefix}segment_integrals_{kind}"], chart))
        out += level_derivative_specs(value_specs, chart)
        for role in DIFFERENTIATE:
            out.append(derivative_spec(by_name[prefix + role], chart))
        mine = {s.name: s for s in out}
        out.append(fused_spec(prefix + "segment_forward_derivatives",
                              "Forward pass of the derivative recursion for one segment: the "
                              "inertia force and the tip motion with their derivatives.",
                              [mine[prefix + part] for part in FORWARD_DERIVATIVE_PARTS],
                              ["derivatives", "forward"]))
    for name, wrt in PAYLOAD_DIFFERENTIATE.items():
        out.append(derivative_spec(by_name[name], None, wrt))
    return out
