"""One :class:`KernelSpec` per generated kernel: name, ordered inputs, outputs, docstring.

Templates read only these objects. Every input and output is a flat array of doubles; the
``meanings`` say what each index holds and end up as comments in the generated files.
"""
from dataclasses import dataclass, field
from functools import lru_cache
from typing import List

import sympy as sp

from . import charts, integrals, kinematics, loads
from . import series as series_levels
from . import symbols as S
from .symbols import (accel, alpha, gvec, m, omega, q, qd, qdd, segment_parameters,
                      SEGMENT_PARAMETER_NAMES, sigma, theta, x)


@dataclass(frozen=True)
class ArrayArg:
    """A flat double array: its C/NumPy name, one SymPy entry per slot, what each slot means."""
    name: str
    entries: List[sp.Expr]
    meanings: List[str]

    @property
    def size(self):
        return len(self.entries)


@dataclass(frozen=True)
class KernelSpec:
    name: str
    doc: str
    inputs: List[ArrayArg]
    outputs: List[ArrayArg]
    equations: str = ""
    tags: List[str] = field(default_factory=list)


def _flat(matrix):
    return [matrix[i, j] for i in range(matrix.rows) for j in range(matrix.cols)]


def _matrix_meanings(label, rows, cols):
    return [f"{label}[{i}][{j}]" for i in range(rows) for j in range(cols)]


Q_SYMBOLS = integrals.q_v_symbols("Q")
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
ARG_QV = ArrayArg("Qv", _flat(Q_SYMBOLS), _matrix_meanings("Q_v (regularized basis)", 5, 9))
ARG_MASS = ArrayArg("m", [m], ["slice mass per unit x: M (consistent) or M/(theta r) (paper)"])
ARG_PARAMS = ArrayArg("p", list(segment_parameters), SEGMENT_PARAMETER_NAMES)
ARG_GRAVITY = ArrayArg("g", list(gvec), [f"gravity {c} (base-frame components)" for c in VEC])
ARG_THETA = ArrayArg("q", [theta], ["theta (bending angle, rad)"])
ARG_X = ArrayArg("x", [x], ["slice parameter x in [0, 1]"])
EXT = ["force on the base point", "moment about the base point", "own generalized force"]
EXT_MEANINGS = [f"{EXT[k // 3]} {['x', 'y', 'z'][k % 3] if k < 6 else ['theta', 'r', 'phi'][k % 3]}"
                for k in range(9)]
XI = ([f"base velocity {c}" for c in VEC] + [f"base angular velocity {c}" for c in VEC]
      + ["theta rate", "r rate", "phi rate"])


def integrals_specs():
    closed = _flat(integrals.q_v("regularized"))
    series = [sp.horner(e, wrt=theta) if e != 0 else e
              for e in _flat(integrals.q_v_series("regularized"))]
    doc = ("Q_v(theta) = int_0^1 f_v f_a^T dx in the regularized basis (f_v = [1, s_x, x c_x, "
           "1 - c_x, x s_x]), row-major 5x9. G = column 0, Q_vv = columns {0, 1, 3, 5, 7}.")
    return [
        KernelSpec("segment_integrals_closed", doc + " Closed form: use for theta >= "
                   f"{integrals.SERIES_SWITCH}.", [ARG_THETA],
                   [ArrayArg("Qv", closed, ARG_QV.meanings)], "Eq. 18, 29", ["integrals"]),
        KernelSpec("segment_integrals_series", doc + " Taylor series to theta^"
                   f"{integrals.SERIES_ORDER}: use for theta < {integrals.SERIES_SWITCH}.",
                   [ARG_THETA], [ArrayArg("Qv", series, ARG_QV.meanings)], "Eq. 18, 29",
                   ["integrals"]),
    ] + [KernelSpec(f"segment_integrals_series_{k}", doc + f" Taylor series to theta^{order}: "
                    f"use for theta < {switch} (the order that reaches the last bit there).",
                    [ARG_THETA], [ArrayArg("Qv", _truncated(_flat(integrals.q_v_series("regularized")),
                                                         theta, order),
                                           ARG_QV.meanings)], "Eq. 18, 29", ["integrals"])
         for k, (switch, order) in enumerate(paper_series_levels())]


def _truncated(polynomials, variable, order):
    return [sp.horner(t, wrt=variable) if t.has(variable) else t
            for t in (series_levels.truncate(sp.expand(e), variable, order)
                      for e in polynomials)]


@lru_cache(maxsize=None)
def paper_series_levels():
    """[(switch, order)]: the paper chart's shorter series kernels, theta < switch."""
    assert integrals.SERIES_LEVELS[-1] == integrals.SERIES_SWITCH
    return series_levels.levels(_flat(integrals.q_v_series("regularized")), theta,
                                integrals.SERIES_LEVELS)


@lru_cache(maxsize=None)
def bending_series_levels():
    """[(switch, order)]: the bending chart's shorter series kernels, theta < switch."""
    assert charts.SERIES_LEVELS[-1] == charts.SERIES_SWITCH
    return series_levels.levels(charts.integrals_series("bending"), sigma,
                                charts.SERIES_LEVELS, lambda t: t ** 2)


def kinematics_specs():
    return chart_kinematics_specs(charts.CHARTS["paper"], ARG_QV)


def chart_kinematics_specs(chart, arg_qv):
    """Tip frame and its motion, derived from the chart's tip rotation and offset."""
    q, qd, qdd = chart_args(chart)
    Rrel = chart.tip_rotation
    w_tip, alpha_tip, acc_tip = charts.tip_motion(chart)
    motion = [Rrel.T * v for v in (w_tip, alpha_tip, acc_tip)]
    return [
        KernelSpec(
            chart.prefix + "segment_frame",
            "Tip frame of a segment: rotation R_i^T R_{i+1} (row-major), offset p_{i+1} - p_i and "
            "the 6x3 tip Jacobian [d offset/dq; d omega_rel/dqd], all in the base frame.",
            [q, arg_qv],
            [ArrayArg("rotation", _flat(Rrel), _matrix_meanings("R_rel", 3, 3)),
             ArrayArg("offset", list(chart.tip_offset), [f"p_tip - p_base {c}" for c in VEC]),
             ArrayArg("jacobian", _flat(charts.tip_jacobian(chart)),
                      _matrix_meanings("J_tip", 6, 3))],
            "Eqs. 36-37", ["chain"]),
        KernelSpec(
            chart.prefix + "segment_tip_motion",
            "Motion (omega, alpha, a) of the tip frame i+1 in tip-frame components, from the "
            "base frame's motion and the segment's own rates (derived by differentiation).",
            [q, qd, qdd, ARG_BASE, arg_qv],
            [ArrayArg("motion", [e for v in motion for e in v],
                      [f"tip {s}" for s in ARG_BASE.meanings])],
            "Eqs. 36-38 differentiated", ["chain"]),
    ]


def chart_args(chart):
    """The q, qd, qdd arrays of one segment in a chart."""
    names = chart.coordinate_names
    return (ArrayArg("q", list(chart.q), list(chart.coordinate_meanings)),
            ArrayArg("qd", list(chart.qd), [f"{c} rate" for c in names]),
            ArrayArg("qdd", list(chart.qdd), [f"{c} acceleration" for c in names]))


ELASTIC_TERMS = ("extension", "bending", "damping (paper model)", "damping (isotropic model)")


def chart_load_specs(chart, arg_qv, F, K, centroid):
    """Inertia, mass, elastic, actuation and potential kernels of one chart.

    F, K, centroid: the chart's extended inertia force, extended mass matrix and centroid
    offset, written with the integral symbols of arg_qv (the separated form, Eq. 18).
    """
    q, qd, qdd = chart_args(chart)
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
                   [ArrayArg("mass", _flat(K), [f"K[{xi[i // 9]}][{xi[i % 9]}]" for i in range(81)])],
                   "J_v^T o Q_vv o J_v", ["mass"]),
        KernelSpec(chart.prefix + "segment_elastic",
                   "Extension, bending and damping loads of one segment (own coordinates): "
                   "gradients of V_ext, V_bnd and of the dissipation D of each damping model.",
                   [q, qd, ARG_PARAMS],
                   [ArrayArg("load", elastic, [f"{n} {c}" for n in ELASTIC_TERMS for c in coords])],
                   "Eqs. 24, 28, 30 (MODEL.md damping models)", ["elastic"]),
        KernelSpec(chart.prefix + "segment_actuation",
                   "Actuator Jacobian J_act,i = d l_i / d q_i (row j: actuator j), row-major 3x3.",
                   [q, ARG_PARAMS],
                   [ArrayArg("jacobian", _flat(charts.actuator_jacobian(chart)),
                             _matrix_meanings("J_act (actuator, coordinate)", 3, 3))],
                   "Eqs. 31-35", ["actuation"]),
        KernelSpec(chart.prefix + "segment_potential",
                   "Potential energy of one segment: gravity relative to the base point "
                   "(-g . int (p(x) - p_i) dm), extension and bending.",
                   [q, arg_qv, ARG_MASS, ARG_GRAVITY, ARG_PARAMS],
                   [ArrayArg("energy", [-(gvec.T * centroid)[0] * m, chart.extension_energy,
                                        chart.bending_energy],
                             ["gravity potential relative to the base point",
                              "extension energy", "bending energy"])],
                   "MODEL.md energies", ["energy"]),
    ]


def load_specs():
    chart = charts.CHARTS["paper"]
    specs = chart_load_specs(chart, ARG_QV, loads.inertia_extended_force(Q_SYMBOLS),
                             loads.extended_mass_matrix(Q_SYMBOLS),
                             loads.centroid_offset(Q_SYMBOLS))
    specs.append(KernelSpec("segment_slice",
                            "Slice position p_i(x) - p_i in the base frame (regularized form).",
                            [chart_args(chart)[0], ARG_X],
                            [ArrayArg("offset", list(kinematics.slice_offset("regularized")),
                                      [f"offset {c}" for c in VEC])], "Eq. 6", ["shape"]))
    return specs


def bending_specs():
    """Every kernel of the bending-vector chart (MODEL.md), same roles and signatures."""
    chart = charts.CHARTS["bending"]
    sep = charts.separation("bending")
    Q = charts.q_v_symbols("bending")
    names = lambda basis: ["1" if b == 1 else str(b) for b in basis]
    fv, fa = names(sep.f_v), names(sep.f_a)
    arg_qv = ArrayArg("Qv", charts.integral_inputs("bending"),
                      [f"Q_v[{i}][{j}] = int {fv[i]} * {fa[j]} dx" for i in range(len(fv))
                       for j in range(len(fa))]
                      + [f"{v} (d^k/dsigma^k of S1 or C1 at sigma = theta^2)"
                         for v in charts.END_VALUES])
    series_in = ArrayArg("q", [sigma], ["sigma = theta^2 = tx^2 + ty^2"])
    closed_in = ArrayArg("q", [theta], ["theta = sqrt(tx^2 + ty^2)"])
    closed = charts.integrals_closed("bending")
    series = [sp.horner(e, wrt=sigma) if e.has(sigma) else e
              for e in charts.integrals_series("bending")]
    doc = (f"Bending chart: Q_v(sigma) = int_0^1 f_v f_a^T dx with f_v = [{', '.join(fv)}], "
           f"f_a = [{', '.join(fa)}] (A_k, B_k: d^k/dsigma^k of sin(theta x)/theta and "
           "(1 - cos(theta x))/theta^2), row-major, then the tip values S_k, C_k.")
    theta_of_u = sp.sqrt(chart.q[0] ** 2 + chart.q[1] ** 2)
    A0 = S.x * sp.sinc(theta_of_u * S.x)
    B0 = S.x ** 2 * sp.sinc(theta_of_u * S.x / 2) ** 2 / 2
    offset = chart.slice_offset.subs({charts.A_FUNCTIONS[0]: A0, charts.B_FUNCTIONS[0]: B0})
    return ([
        KernelSpec("bending_segment_integrals_closed", doc + " Closed form: use for theta >= "
                   f"{charts.SERIES_SWITCH}.", [closed_in], [ArrayArg("Qv", closed, arg_qv.meanings)],
                   "Eq. 18 in the bending chart", ["integrals"]),
        KernelSpec("bending_segment_integrals_series", doc + " Taylor series to sigma^"
                   f"{charts.SERIES_ORDER}: use for theta < {charts.SERIES_SWITCH}.", [series_in],
                   [ArrayArg("Qv", series, arg_qv.meanings)], "Eq. 18 in the bending chart",
                   ["integrals"]),
    ] + [KernelSpec(f"bending_segment_integrals_series_{k}", doc + f" Taylor series to sigma^"
                    f"{order}: use for theta < {switch} (the order that reaches the last bit "
                    "there).", [series_in],
                    [ArrayArg("Qv", _truncated(charts.integrals_series("bending"), sigma, order),
                              arg_qv.meanings)], "Eq. 18 in the bending chart", ["integrals"])
         for k, (switch, order) in enumerate(bending_series_levels())]
      + chart_kinematics_specs(chart, arg_qv)
      + chart_load_specs(chart, arg_qv, charts.inertia_extended_force("bending", Q),
                         charts.extended_mass_matrix("bending", Q),
                         charts.centroid_offset("bending", Q))
      + [KernelSpec("bending_segment_slice",
                    "Slice position p_i(x) - p_i in the base frame (bending chart, entire "
                    "functions written with sinc).", [chart_args(chart)[0], ARG_X],
                    [ArrayArg("offset", list(offset), [f"offset {c}" for c in VEC])],
                    "MODEL.md bending chart", ["shape"])])


def paper_form_specs():
    """The paper's own form (c + s_x a - c_x b, closed-form Q_v without series), NumPy only:
    kept to show how much accuracy it loses near straight (README, tests)."""
    Qp = _flat(integrals.q_v("paper"))
    F = loads.inertia_extended_force(Q_SYMBOLS, "paper")
    K = loads.extended_mass_matrix(Q_SYMBOLS, "paper")
    qv_paper = ArrayArg("Qv", _flat(Q_SYMBOLS), _matrix_meanings("Q_v (paper basis)", 5, 9))
    return [
        KernelSpec("paper_integrals", "Q_v(theta) in the paper's basis, closed form only "
                   "(Appendix), row-major 5x9.", [ARG_THETA],
                   [ArrayArg("Qv", Qp, qv_paper.meanings)], "Eq. 18, Appendix", ["paper-form"]),
        KernelSpec("paper_inertia", "segment_inertia in the paper's form (basis "
                   "[c, a, a J_theta, b, b J_theta]).",
                   [ARG_Q, ARG_QD, ARG_QDD, ARG_BASE, qv_paper, ARG_MASS],
                   [ArrayArg("force", list(F), EXT_MEANINGS)], "Eq. 18", ["paper-form"]),
        KernelSpec("paper_mass", "segment_mass in the paper's form.", [ARG_Q, qv_paper, ARG_MASS],
                   [ArrayArg("mass", _flat(K), [f"K[{XI[i // 9]}][{XI[i % 9]}]"
                                                for i in range(81)])],
                   "J_v^T o Q_vv o J_v", ["paper-form"]),
    ]


def payload_specs():
    """The tip payload's wrench, extended mass matrix and potential (chart-independent)."""
    from . import bodies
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
                   "payload (issue: loads and bodies)", ["payload"]),
        KernelSpec("payload_mass", "Extended mass matrix of the payload over the tip twist "
                   "(row-major 6x6): T_p = 1/2 xi^T K_p xi.", [arg_payload],
                   [ArrayArg("mass", _flat(bodies.payload_mass_matrix()),
                             [f"K_p[{twist[i // 6]}][{twist[i % 6]}]" for i in range(36)])],
                   "payload", ["payload"]),
        KernelSpec("payload_potential", "Gravity potential of the payload relative to the tip "
                   "point, -m_p g . o (g in tip-frame components).", [arg_payload, ARG_GRAVITY],
                   [ArrayArg("energy", [bodies.payload_potential()], ["payload potential"])],
                   "payload", ["payload"]),
    ]


def fused_spec(name, doc, parts, tags):
    """One kernel computing the outputs of several (same inputs where they share a name), so
    that one common-subexpression pass shares their trigonometry and products."""
    inputs, by_name = [], {}
    for part in parts:
        for arg in part.inputs:
            if arg.name in by_name:
                assert by_name[arg.name].entries == arg.entries, (name, arg.name)
                continue
            by_name[arg.name] = arg
            inputs.append(arg)
    outputs = [out for part in parts for out in part.outputs]
    assert len({out.name for out in outputs}) == len(outputs), name
    return KernelSpec(name, doc + " Fuses " + ", ".join(p.name for p in parts) + ".", inputs,
                      outputs, "; ".join(p.equations for p in parts), tags)


FORWARD_PARTS = ("segment_inertia", "segment_frame", "segment_tip_motion")


def forward_specs(value_specs):
    """Per chart, the forward pass of one segment in one kernel (what ccdyn.c calls)."""
    by_name = {s.name: s for s in value_specs}
    out = []
    for prefix in ("", "bending_"):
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
    from . import rotation
    out = []
    for chart_name, Q, arg_qv in (("paper", Q_SYMBOLS, ARG_QV),
                                  ("bending", charts.q_v_symbols("bending"), None)):
        chart = charts.CHARTS[chart_name]
        if arg_qv is None:
            arg_qv = ArrayArg("Qv", charts.integral_inputs("bending"),
                              [f"integrals array of {chart.prefix}segment_integrals_*[{k}]"
                               for k in range(len(charts.integral_inputs("bending")))])
        q, qd, qdd = chart_args(chart)
        coords = chart.coordinate_names
        xi = XI[:6] + [f"{c} rate" for c in coords]
        ext = EXT_MEANINGS[:6] + [f"own generalized force {c}" for c in coords]
        F = rotation.rotary_extended_force(chart_name, Q)
        K = rotation.rotary_extended_mass_matrix(chart_name, Q)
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
                       [ArrayArg("mass", _flat(K),
                                 [f"K_rot[{xi[i // 9]}][{xi[i % 9]}]" for i in range(81)])],
                       "rotating slices (lifts A5)", ["disk"]),
        ]
    return out


def all_specs():
    from .derivatives import with_derivatives   # issue 10: the derivative kernels, appended
    values = (integrals_specs() + kinematics_specs() + load_specs() + paper_form_specs()
              + bending_specs() + payload_specs() + disk_specs())
    return with_derivatives(values + forward_specs(values))
