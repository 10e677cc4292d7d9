"""One :class:`~.spec_types.KernelSpec` per generated kernel: name, ordered inputs, outputs,
docstring.

Templates read only these objects (the types are in :mod:`.spec_types`). The kernels of a
chart are built the same way for every chart (:func:`chart_specs`), from what its
:class:`~.charts.Chart` says: its prefix, coordinates, series settings and separated form.
:func:`all_specs` appends the derivative kernels of :mod:`.derivatives` to the value kernels,
and the in-plane kernels of :mod:`.planes` after them.
"""
import sympy as sp

from . import bodies, charts, derivatives, integrals, loads, planes, rotation
from .series import truncate
from .spec_types import ArrayArg, KernelSpec, flat, fused_spec, matrix_meanings
from .symbols import (accel, alpha, gvec, m, omega, q, qd, qdd, segment_parameters,
                      SEGMENT_PARAMETER_NAMES, theta, x)

PAPER = charts.CHARTS["paper"]
Q_SYMBOLS = charts.q_v_symbols("paper")
VEC = ["x", "y", "z"]

ARG_Q = ArrayArg("q", list(q), ["theta (bending angle, rad)", "r (curvature radius, m)",
                                "phi (bending-plane angle, rad)"])
ARG_QD = ArrayArg("qd", list(qd), ["theta rate", "r rate", "phi rate"])
ARG_QDD = ArrayArg("qdd", list(qdd), ["theta acceleration", "r acceleration",
                                      "phi acceleration"])
ARG_BASE = ArrayArg("base", list(omega) + list(alpha) + list(accel),
                    [f"base angular velocity {c}" for c in VEC]
                    + [f"base angular acceleration {c}" for c in VEC]
                    + [f"base-point linear acceleration {c} (gravity enters as -g)" for c in VEC])
ARG_MASS = ArrayArg("m", [m], ["slice mass per unit x: M (consistent) or M/(theta r) (paper)"])
ARG_PARAMS = ArrayArg("p", list(segment_parameters), SEGMENT_PARAMETER_NAMES)
ARG_GRAVITY = ArrayArg("g", list(gvec), [f"gravity {c} (base-frame components)" for c in VEC])
ARG_X = ArrayArg("x", [x], ["slice parameter x in [0, 1]"])
EXT = ["force on the base point", "moment about the base point", "own generalized force"]
EXT_MEANINGS = [f"{EXT[k // 3]} {['x', 'y', 'z'][k % 3] if k < 6 else ['theta', 'r', 'phi'][k % 3]}"
                for k in range(9)]
XI = ([f"base velocity {c}" for c in VEC] + [f"base angular velocity {c}" for c in VEC]
      + ["theta rate", "r rate", "phi rate"])


def integrals_arg(chart):
    """The integrals array Qv that a chart's kernels take: its symbols, what each slot holds."""
    inputs = charts.integral_inputs(chart.name)
    if chart.literal is not None:   # the paper chart: Q_v of the regularized basis, 5x9
        return ArrayArg("Qv", inputs, matrix_meanings("Q_v (regularized basis)", 5, 9))
    sep = charts.separation(chart.name)
    fv, fa = _basis_names(sep.f_v), _basis_names(sep.f_a)
    return ArrayArg("Qv", inputs,
                    [f"Q_v[{i}][{j}] = int {fv[i]} * {fa[j]} dx" for i in range(len(fv))
                     for j in range(len(fa))]
                    + [f"{v} (d^k/dsigma^k of S1 or C1 at sigma = theta^2)"
                       for v in charts.END_VALUES])


def _basis_names(basis):
    return ["1" if b == 1 else str(b) for b in basis]


def _integrals_text(chart):
    """(docstring, equations, closed-form input, series input) of a chart's integrals kernels."""
    if chart.literal is not None:   # the paper chart
        doc = ("Q_v(theta) = int_0^1 f_v f_a^T dx in the regularized basis (f_v = [1, s_x, "
               "x c_x, 1 - c_x, x s_x]), row-major 5x9. G = column 0, Q_vv = columns {0, 1, "
               "3, 5, 7}.")
        arg = ArrayArg("q", [theta], ["theta (bending angle, rad)"])
        return doc, "Eq. 18, 29", arg, arg
    sep = charts.separation(chart.name)
    doc = (f"Bending chart: Q_v(sigma) = int_0^1 f_v f_a^T dx with f_v = "
           f"[{', '.join(_basis_names(sep.f_v))}], f_a = [{', '.join(_basis_names(sep.f_a))}] "
           "(A_k, B_k: d^k/dsigma^k of sin(theta x)/theta and (1 - cos(theta x))/theta^2), "
           "row-major, then the tip values S_k, C_k.")
    return (doc, "Eq. 18 in the bending chart",
            ArrayArg("q", [theta], ["theta = sqrt(tx^2 + ty^2)"]),
            ArrayArg("q", [chart.series.variable], ["sigma = theta^2 = tx^2 + ty^2"]))


def integrals_specs(chart):
    """The integrals kernels of a chart: closed form, full series, the shorter series."""
    settings, v = chart.series, chart.series.variable
    doc, equations, closed_in, series_in = _integrals_text(chart)
    arg_qv = integrals_arg(chart)
    name = chart.prefix + "segment_integrals"
    polynomials = charts.integrals_series(chart.name)
    series = [sp.horner(e, wrt=v) if e.has(v) else e for e in polynomials]
    return [
        KernelSpec(name + "_closed", doc + f" Closed form: use for theta >= {settings.switch}.",
                   [closed_in], [ArrayArg("Qv", charts.integrals_closed(chart.name),
                                          arg_qv.meanings)], equations, ["integrals"]),
        KernelSpec(name + "_series", doc + f" Taylor series to {v}^{settings.order}: use for "
                   f"theta < {settings.switch}.", [series_in],
                   [ArrayArg("Qv", series, arg_qv.meanings)], equations, ["integrals"]),
    ] + [KernelSpec(f"{name}_series_{k}", doc + f" Taylor series to {v}^{order}: use for "
                    f"theta < {switch} (the order that reaches the last bit there).",
                    [series_in], [ArrayArg("Qv", _truncated(polynomials, v, order),
                                           arg_qv.meanings)], equations, ["integrals"])
         for k, (switch, order) in enumerate(charts.series_levels(chart.name))]


def _truncated(polynomials, variable, order):
    return [sp.horner(t, wrt=variable) if t.has(variable) else t
            for t in (truncate(sp.expand(e), variable, order)
                      for e in polynomials)]


def chart_kinematics_specs(chart):
    """Tip frame and its motion, derived from the chart's tip rotation and offset."""
    q, qd, qdd = chart_args(chart)
    arg_qv = integrals_arg(chart)
    Rrel = chart.tip_rotation
    w_tip, alpha_tip, acc_tip = charts.tip_motion(chart)
    motion = [Rrel.T * v for v in (w_tip, alpha_tip, acc_tip)]
    return [
        KernelSpec(
            chart.prefix + "segment_frame",
            "Tip frame of a segment: rotation R_i^T R_{i+1} (row-major), offset p_{i+1} - p_i and "
            "the 6x3 tip Jacobian [d offset/dq; d omega_rel/dqd], all in the base frame.",
            [q, arg_qv],
            [ArrayArg("rotation", flat(Rrel), matrix_meanings("R_rel", 3, 3)),
             ArrayArg("offset", list(chart.tip_offset), [f"p_tip - p_base {c}" for c in VEC]),
             ArrayArg("jacobian", flat(charts.tip_jacobian(chart)),
                      matrix_meanings("J_tip", 6, 3))],
            "Eqs. 36-37", ["chain"]),
        KernelSpec(
            chart.prefix + "segment_tip_motion",
            "Motion (omega, alpha, a) of the tip frame i+1 in tip-frame components, from the "
            "base frame's motion and the segment's own rates (derived by differentiation).",
            [q, qd, qdd, ARG_BASE, arg_qv],
            [ArrayArg("motion", [e for v in motion for e in v],
                      [f"tip {s}" for s in ARG_BASE.meanings])],
            "Eqs. 36-38 differentiated", ["chain"]),
        station_spec(chart),
    ]


def station_spec(chart):
    """The frame of slice x: the tip frame of the sub-arc q'(q, x) from the base to x."""
    q = chart_args(chart)[0]
    arg_qv = integrals_arg(chart)
    sub = ", ".join(f"{n}' = {e}" for n, e in zip(chart.coordinate_names,
                                                   chart.station_coordinates))
    arg_qv = ArrayArg("Qv", arg_qv.entries,
                      [f"{m}, of the sub-arc q'(q, x)" for m in arg_qv.meanings])
    rotation, offset, jacobian = charts.station_frame(chart)
    return KernelSpec(
        chart.prefix + "segment_station",
        "Frame of slice x (a station along the backbone): rotation R_i^T R(x) (row-major), "
        "offset p_i(x) - p_i and the 6x3 Jacobian [d offset/dq; d omega(x)/dqd], all in the "
        f"base frame. It is the tip frame of the sub-arc from the base to x ({sub}), so Qv "
        "is the integrals array at q' (of which it uses the end values); x = 1 is the tip "
        "frame.",
        [q, ARG_X, arg_qv],
        [ArrayArg("rotation", flat(rotation), matrix_meanings("R(x)", 3, 3)),
         ArrayArg("offset", list(offset), [f"p(x) - p_base {c}" for c in VEC]),
         ArrayArg("jacobian", flat(jacobian), matrix_meanings("J(x)", 6, 3))],
        "Eqs. 36-37 of the sub-arc (docs/model.md, Stations along the backbone)",
        ["kinematics"])


def chart_args(chart):
    """The q, qd, qdd arrays of one segment in a chart."""
    names = chart.coordinate_names
    return (ArrayArg("q", list(chart.q), list(chart.coordinate_meanings)),
            ArrayArg("qd", list(chart.qd), [f"{c} rate" for c in names]),
            ArrayArg("qdd", list(chart.qdd), [f"{c} acceleration" for c in names]))


ELASTIC_TERMS = ("extension", "bending", "damping (paper model + axial)",
                 "damping (isotropic model + axial)")


def chart_load_specs(chart):
    """Inertia, mass, elastic, actuation and potential kernels of one chart, from its separated
    form (Eq. 18): extended inertia force, extended mass matrix and centroid offset, written
    with the integral symbols of its Qv."""
    q, qd, qdd = chart_args(chart)
    arg_qv = integrals_arg(chart)
    Q = charts.q_v_symbols(chart.name)
    F = charts.inertia_extended_force(chart.name, Q)
    K = charts.extended_mass_matrix(chart.name, Q)
    centroid = charts.centroid_offset(chart.name, Q)
    elastic = [e for term in charts.elastic_loads(chart) for e in term]
    coords = chart.coordinate_names
    xi = XI[:6] + [f"{c} rate" for c in coords]
    ext = EXT_MEANINGS[:6] + [f"own generalized force {c}" for c in coords]
    return [
        KernelSpec(chart.prefix + "segment_inertia",
                   "Extended inertia(+gravity) force m J_v^T o Q_v o h_v of one segment: force and "
                   "moment about the base point (base frame) and the own generalized force.",
                   [q, qd, qdd, ARG_BASE, arg_qv, ARG_MASS],
                   [ArrayArg("force", list(F), ext)], "Eq. 18 (with Eq. 16 corrected)",
                   ["inertia"]),
        KernelSpec(chart.prefix + "segment_mass",
                   "Extended mass matrix K = m sum Q_vv[k,l] A_k^T A_l (row-major 9x9) over "
                   "xi = [v_base, omega_base, qd]: T_i = 1/2 xi^T K xi.",
                   [q, arg_qv, ARG_MASS],
                   [ArrayArg("mass", flat(K), [f"K[{xi[i // 9]}][{xi[i % 9]}]" for i in range(81)])],
                   "J_v^T o Q_vv o J_v", ["mass"]),
        KernelSpec(chart.prefix + "segment_elastic",
                   "Extension, bending and damping loads of one segment (own coordinates): "
                   "gradients of V_ext, V_bnd and of the dissipation D of each damping model "
                   "(each D includes the axial damping D_ax = c_a Ldot^2 / (2 L0)).",
                   [q, qd, ARG_PARAMS],
                   [ArrayArg("load", elastic, [f"{n} {c}" for n in ELASTIC_TERMS for c in coords])],
                   "Eqs. 24, 28, 30 (docs/model.md, Damping models)", ["elastic"]),
        KernelSpec(chart.prefix + "segment_actuation",
                   "Actuator Jacobian J_act,i = d l_i / d q_i (row j: actuator j), row-major 3x3.",
                   [q, ARG_PARAMS],
                   [ArrayArg("jacobian", flat(charts.actuator_jacobian(chart)),
                             matrix_meanings("J_act (actuator, coordinate)", 3, 3))],
                   "Eqs. 31-35", ["actuation"]),
        KernelSpec(chart.prefix + "segment_potential",
                   "Potential energy of one segment: gravity relative to the base point "
                   "(-g . int (p(x) - p_i) dm), extension and bending.",
                   [q, arg_qv, ARG_MASS, ARG_GRAVITY, ARG_PARAMS],
                   [ArrayArg("energy", [-(gvec.T * centroid)[0] * m, chart.extension_energy,
                                        chart.bending_energy],
                             ["gravity potential relative to the base point",
                              "extension energy", "bending energy"])],
                   "docs/model.md, Energies", ["energy"]),
    ]


def slice_spec(chart):
    """The slice position p_i(x) - p_i (NumPy only, for drawing)."""
    if chart.literal is not None:   # the paper chart
        doc, equations = "regularized form", "Eq. 6"
    else:
        doc = "bending chart, entire functions written with sinc"
        equations = "docs/model.md, Generalized coordinates and charts"
    return KernelSpec(chart.prefix + "segment_slice",
                      f"Slice position p_i(x) - p_i in the base frame ({doc}).",
                      [chart_args(chart)[0], ARG_X],
                      [ArrayArg("offset", list(charts.drawn_slice_offset(chart)),
                                [f"offset {c}" for c in VEC])], equations, ["shape"])


def chart_specs(chart):
    """Every value kernel of one chart: integrals, tip frame and motion, loads, slice; a chart
    written out literally (the paper chart) also gets the paper's own form after them."""
    out = (integrals_specs(chart) + chart_kinematics_specs(chart) + chart_load_specs(chart)
           + [slice_spec(chart)])
    return out + (paper_form_specs() if chart.literal is not None else [])


def paper_form_specs():
    """The paper's own form (c + s_x a - c_x b, closed-form Q_v without series), NumPy only:
    kept to show how much accuracy it loses near straight (README, tests). Written with the
    literal paper-basis forms of :mod:`.integrals` and :mod:`.loads` on purpose."""
    Qp = flat(integrals.q_v("paper"))
    F = loads.inertia_extended_force(Q_SYMBOLS, "paper")
    K = loads.extended_mass_matrix(Q_SYMBOLS, "paper")
    qv_paper = ArrayArg("Qv", flat(Q_SYMBOLS), matrix_meanings("Q_v (paper basis)", 5, 9))
    return [
        KernelSpec("paper_integrals", "Q_v(theta) in the paper's basis, closed form only "
                   "(Appendix), row-major 5x9.", [ArrayArg("q", [theta], [ARG_Q.meanings[0]])],
                   [ArrayArg("Qv", Qp, qv_paper.meanings)], "Eq. 18, Appendix", ["paper-form"]),
        KernelSpec("paper_inertia", "segment_inertia in the paper's form (basis "
                   "[c, a, a J_theta, b, b J_theta]).",
                   [ARG_Q, ARG_QD, ARG_QDD, ARG_BASE, qv_paper, ARG_MASS],
                   [ArrayArg("force", list(F), EXT_MEANINGS)], "Eq. 18", ["paper-form"]),
        KernelSpec("paper_mass", "segment_mass in the paper's form.", [ARG_Q, qv_paper, ARG_MASS],
                   [ArrayArg("mass", flat(K), [f"K[{XI[i // 9]}][{XI[i % 9]}]"
                                                for i in range(81)])],
                   "J_v^T o Q_vv o J_v", ["paper-form"]),
    ]


def payload_specs():
    """The tip payload's wrench, extended mass matrix and potential (chart-independent)."""
    arg_payload = ArrayArg("payload", bodies.PAYLOAD,
                           ["payload mass m_p (kg)"] + [f"payload offset {c} (tip frame, m)"
                                                        for c in VEC])
    tip = ArrayArg("tip", ARG_BASE.entries, [m.replace("base", "tip frame") for m in
                                            ARG_BASE.meanings])
    twist = [f"tip velocity {c}" for c in VEC] + [f"tip angular velocity {c}" for c in VEC]
    return [
        KernelSpec("payload_inertia", "Inertia(+gravity) wrench of a point payload rigidly at "
                   "offset o in the tip frame: force and moment about the tip point (tip frame).",
                   [tip, arg_payload],
                   [ArrayArg("wrench", list(bodies.payload_wrench()),
                             [f"force {c}" for c in VEC] + [f"moment {c}" for c in VEC])],
                   "payload at the tip (docs/model.md, Loads)", ["payload"]),
        KernelSpec("payload_mass", "Extended mass matrix of the payload over the tip twist "
                   "(row-major 6x6): T_p = 1/2 xi^T K_p xi.", [arg_payload],
                   [ArrayArg("mass", flat(bodies.payload_mass_matrix()),
                             [f"K_p[{twist[i // 6]}][{twist[i % 6]}]" for i in range(36)])],
                   "payload", ["payload"]),
        KernelSpec("payload_potential", "Gravity potential of the payload relative to the tip "
                   "point, -m_p g . o (g in tip-frame components).", [arg_payload, ARG_GRAVITY],
                   [ArrayArg("energy", [bodies.payload_potential()], ["payload potential"])],
                   "payload", ["payload"]),
    ]


FORWARD_PARTS = ("segment_inertia", "segment_frame", "segment_tip_motion")


def forward_specs(value_specs):
    """Per chart, the forward pass of one segment in one kernel (what ccdyn.c calls)."""
    by_name = {s.name: s for s in value_specs}
    out = []
    for prefix in (chart.prefix for chart in charts.CHARTS.values()):
        forward = [by_name[prefix + part] for part in FORWARD_PARTS]
        out += [fused_spec(prefix + "segment_forward",
                           "Forward pass of Algorithm 1 for one segment: its extended inertia "
                           "force, its tip frame and the tip frame's motion.", forward,
                           ["forward"]),
                fused_spec(prefix + "segment_forward_mass",
                           "Forward pass of Algorithm 1 for one segment and its extended mass "
                           "matrix (what forward dynamics needs).",
                           forward + [by_name[prefix + "segment_mass"]], ["forward"])]
    return out


def disk_specs():
    """Rotating slices (thin disks of radius R, lifting A5; :mod:`.rotation`): the disks'
    extended inertia force and extended mass matrix in each chart, from the same integrals
    array Qv as the translational kernels (no new integrals)."""
    out = []
    for chart in charts.CHARTS.values():
        arg_qv, Q = integrals_arg(chart), charts.q_v_symbols(chart.name)
        q, qd, qdd = chart_args(chart)
        coords = chart.coordinate_names
        xi = XI[:6] + [f"{c} rate" for c in coords]
        ext = EXT_MEANINGS[:6] + [f"own generalized force {c}" for c in coords]
        F = rotation.rotary_extended_force(chart.name, Q)
        K = rotation.rotary_extended_mass_matrix(chart.name, Q)
        out += [
            KernelSpec(chart.prefix + "segment_disk_inertia",
                       "Inertia load of the slices' rotation (thin disks of radius R: R^2/4 about "
                       "the diameters, R^2/2 about the backbone, per unit mass): extended force "
                       "(zero), moment about the base point (base frame) and own generalized "
                       "force, m sum_k c_k J_k^T o Q_v o h_k over the frame vectors e_1, e_2.",
                       [q, qd, qdd, ARG_BASE, arg_qv, ARG_MASS, ARG_PARAMS],
                       [ArrayArg("force", list(F), ext)], "rotating slices (lifts A5)",
                       ["disk"]),
            KernelSpec(chart.prefix + "segment_disk_mass",
                       "Extended mass matrix of the slices' rotation (row-major 9x9) over "
                       "xi = [v_base, omega_base, qd]: T_rot = 1/2 xi^T K_rot xi.",
                       [q, arg_qv, ARG_MASS, ARG_PARAMS],
                       [ArrayArg("mass", flat(K),
                                 [f"K_rot[{xi[i // 9]}][{xi[i % 9]}]" for i in range(81)])],
                       "rotating slices (lifts A5)", ["disk"]),
        ]
    return out


def value_specs():
    """Every value kernel: each chart's, then the payload's and the disks'."""
    values = [s for chart in charts.CHARTS.values() for s in chart_specs(chart)]
    values += payload_specs() + disk_specs()
    return values + forward_specs(values)


def all_specs():
    """The value kernels followed by their derivative kernels and the in-plane twins of the
    forward pass (:mod:`.planes`)."""
    values = value_specs()
    return values + derivatives.derivative_specs(values) + planes.plane_specs(values)
