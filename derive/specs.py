"""One :class:`KernelSpec` per generated kernel: name, ordered inputs, outputs, docstring.

Templates read only these objects. Every input and output is a flat array of doubles; the
``meanings`` say what each index holds and end up as comments in the generated files.
"""
from dataclasses import dataclass, field
from typing import List

import sympy as sp

from . import integrals, kinematics, loads
from .symbols import (accel, alpha, gvec, m, omega, q, qd, qdd, segment_parameters,
                      SEGMENT_PARAMETER_NAMES, theta, x)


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
    ]


def kinematics_specs():
    Rrel = kinematics.tip_rotation()
    w_tip, alpha_tip, acc_tip = kinematics.tip_motion()
    motion = [Rrel.T * v for v in (w_tip, alpha_tip, acc_tip)]
    return [
        KernelSpec(
            "segment_frame",
            "Tip frame of a segment: rotation R_i^T R_{i+1} (row-major), offset p_{i+1} - p_i and "
            "the 6x3 tip Jacobian [d offset/dq; d omega_rel/dqd], all in the base frame.",
            [ARG_Q],
            [ArrayArg("rotation", _flat(Rrel), _matrix_meanings("R_rel", 3, 3)),
             ArrayArg("offset", list(kinematics.tip_offset()),
                      [f"p_tip - p_base {c}" for c in VEC]),
             ArrayArg("jacobian", _flat(kinematics.tip_jacobian()),
                      _matrix_meanings("J_tip", 6, 3))],
            "Eqs. 36-37", ["chain"]),
        KernelSpec(
            "segment_tip_motion",
            "Motion (omega, alpha, a) of the tip frame i+1 in tip-frame components, from the "
            "base frame's motion and the segment's own rates (derived by differentiation).",
            [ARG_Q, ARG_QD, ARG_QDD, ARG_BASE],
            [ArrayArg("motion", [e for v in motion for e in v],
                      [f"tip {s}" for s in ARG_BASE.meanings])],
            "Eqs. 36-38 differentiated", ["chain"]),
    ]


def load_specs():
    F = loads.inertia_extended_force(Q_SYMBOLS)
    K = loads.extended_mass_matrix(Q_SYMBOLS)
    elastic = list(loads.extension_load()) + list(loads.bending_load()) + list(
        loads.damping_load())
    centroid = loads.centroid_offset(Q_SYMBOLS)
    return [
        KernelSpec("segment_inertia",
                   "Extended inertia(+gravity) force m J_v^T o Q_v o h_v of one segment: force and "
                   "moment about the base point (base frame) and the own generalized force.",
                   [ARG_Q, ARG_QD, ARG_QDD, ARG_BASE, ARG_QV, ARG_MASS],
                   [ArrayArg("force", list(F), EXT_MEANINGS)], "Eq. 18 (with Eq. 16 corrected)",
                   ["inertia"]),
        KernelSpec("segment_mass",
                   "Extended mass matrix K = m sum Q_vv[k,l] A_k^T A_l (row-major 9x9) over "
                   "xi = [v_base, omega_base, qd]: T_i = 1/2 xi^T K xi.",
                   [ARG_Q, ARG_QV, ARG_MASS],
                   [ArrayArg("mass", _flat(K), [f"K[{XI[i // 9]}][{XI[i % 9]}]" for i in range(81)])],
                   "J_v^T o Q_vv o J_v", ["mass"]),
        KernelSpec("segment_elastic",
                   "Extension, bending and damping loads of one segment (own coordinates).",
                   [ARG_Q, ARG_QD, ARG_PARAMS],
                   [ArrayArg("load", elastic, [f"{n} {c}" for n in ("extension", "bending",
                                                                    "damping")
                                               for c in ("theta", "r", "phi")])],
                   "Eqs. 24, 28, 30", ["elastic"]),
        KernelSpec("segment_actuation",
                   "Actuator Jacobian J_act,i = d l_i / d q_i (row j: actuator j), row-major 3x3.",
                   [ARG_Q, ARG_PARAMS],
                   [ArrayArg("jacobian", _flat(loads.actuator_jacobian()),
                             _matrix_meanings("J_act (actuator, coordinate)", 3, 3))],
                   "Eqs. 31-35", ["actuation"]),
        KernelSpec("segment_potential",
                   "Potential energy of one segment: gravity relative to the base point "
                   "(-g . int (p(x) - p_i) dm), extension and bending.",
                   [ARG_Q, ARG_QV, ARG_MASS, ARG_GRAVITY, ARG_PARAMS],
                   [ArrayArg("energy", [-(gvec.T * centroid)[0] * m,
                                        loads.elastic_energy() - loads.bending_stiffness_energy(),
                                        loads.bending_stiffness_energy()],
                             ["gravity potential relative to the base point",
                              "extension energy", "bending energy"])],
                   "MODEL.md energies", ["energy"]),
        KernelSpec("segment_slice",
                   "Slice position p_i(x) - p_i in the base frame (regularized form).",
                   [ARG_Q, ARG_X],
                   [ArrayArg("offset", list(kinematics.slice_offset("regularized")),
                             [f"offset {c}" for c in VEC])], "Eq. 6", ["shape"]),
    ]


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


def all_specs():
    return integrals_specs() + kinematics_specs() + load_specs() + paper_form_specs()
