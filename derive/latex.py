"""LaTeX of every derived term, written to generated/latex.json by `make derive`.

Names: ``Q_v`` (and ``Q_v[row,col]``, 1-based as in the paper), ``G``, ``Q_vv``, ``f_v``,
``f_a``, the regularized ``Q_v^reg``, the Jacobian blocks ``J_v`` (Eq. 13), ``h_v`` (Eq. 16),
the loads ``tau_inr``, ``tau_ext``, ``tau_bnd``, ``tau_dmp``, ``tau_axial`` (axial damping, added
to either damping model's load), ``tau_gvt``, ``J_act`` and more.
"""
import sympy as sp

from . import bodies, charts, integrals, kinematics, loads, rotation

_SETTINGS = dict(mat_delim="(", mat_str="matrix")


def tex(expr):
    return sp.latex(expr, **_SETTINGS)


def _tidy(expr):
    """A readable equivalent form (for display only; the kernels print the derived form)."""
    tidy = sp.trigsimp(sp.together(expr))
    return min([expr, tidy], key=sp.count_ops)


def _entry(expr, equation, description):
    return {"latex": tex(expr), "equation": equation, "description": description}


def latex_terms():
    terms = {}
    Qp = integrals.q_v("paper").applyfunc(_tidy)
    terms["Q_v"] = _entry(Qp, "Eq. 18, Appendix",
                          "Q_v(theta) = int_0^1 f_v f_a^T dx, paper basis (5x9)")
    for i in range(5):
        for j in range(9):
            terms[f"Q_v[{i + 1},{j + 1}]"] = _entry(Qp[i, j], "Appendix",
                                                   f"entry ({i + 1},{j + 1}) of Q_v, derived")
    terms["G"] = _entry(Qp[:, 0], "Eq. 29", "G(theta) = int_0^1 f_v dx = Q_v(:,1)")
    terms["Q_vv"] = _entry(integrals.q_vv("paper").applyfunc(_tidy), "H = J^T o Q_vv o J",
                           "Q_vv(theta) = int_0^1 f_v f_v^T dx, paper basis (5x5)")
    terms["Q_v^reg"] = _entry(integrals.q_v("regularized").applyfunc(_tidy), "kernels",
                              "Q_v in the regularized basis f_v = [1, s_x, x c_x, 1 - c_x, x s_x]")
    terms["f_v"] = _entry(sp.Matrix(integrals.f_v("paper")), "Eq. 14", "f_v(x)")
    terms["f_a"] = _entry(sp.Matrix(integrals.f_a("paper")).T, "Eq. 17", "f_a(x)")
    names = ["J_c", "J_a", "a J_theta", "J_b", "b J_theta"]
    blocks = kinematics.jacobian_blocks("paper")
    for name, block in zip(names, blocks):
        terms[f"J_v:{name}"] = _entry(block, "Eq. 13",
                                      f"{name}: 3x9 block over [dp_i, dpsi_i, dtheta, dr, dphi]")
    terms["J_v"] = _entry(sp.Matrix.hstack(*blocks), "Eq. 13",
                          "J_v = [J_c, J_a, a J_theta, J_b, b J_theta] (each 3x9, base frame)")
    h = kinematics.h_v("paper")
    hn = ["c''", "a''", "a' theta'", "a theta''", "a theta'^2", "b''", "b' theta'",
          "b theta''", "b theta'^2"]
    for k, (name, vec) in enumerate(zip(hn, h)):
        terms[f"h_v[{k + 1}]"] = _entry(vec, "Eq. 16 (block 6 corrected to b'')",
                                        f"h_v block {k + 1}: {name}, base-frame components")
    terms["h_v"] = _entry(sp.Matrix.vstack(*h), "Eq. 16 (corrected)", "h_v, 27 entries")
    Q = integrals.q_v_symbols("Q")
    terms["tau_inr"] = {"latex": r"\tau_{i,inr} = m_i\, \mathbf{J}_{i,v}^T \circ \mathbf{Q}_{i,v}"
                        r" \circ \mathbf{h}_{i,v} = m_i \sum_{k=1}^{5}\sum_{l=1}^{9} Q_{kl}\,"
                        r" \mathbf{J}_k^T \mathbf{h}_l",
                        "equation": "Eq. 18",
                        "description": "inertia load; m_i = M_i (consistent) or M_i/(theta r)"}
    terms["tau_inr:own"] = _entry(loads.inertia_extended_force(Q, "paper")[6:, 0],
                                  "Eq. 18", "own-coordinate part of tau_inr, Q_kl symbolic")
    terms["tau_ext"] = _entry(loads.extension_load(), "Eq. 24", "extension load")
    terms["tau_bnd"] = _entry(loads.bending_load(), "Eq. 28", "bending load")
    terms["tau_dmp"] = _entry(loads.damping_load(), "Eq. 30",
                              "damping load (paper model; the kernels add tau_axial)")
    terms["tau_axial"] = _entry(loads.axial_damping_load(), "docs/model.md, Damping models",
                                "axial damping load dD_ax/dq-dot (Kelvin-Voigt on the axial "
                                "strain, c_a = eta A), added to either damping model's load")
    terms["D_axial"] = _entry(loads.axial_dissipation(), "docs/model.md, Damping models",
                              "axial Rayleigh dissipation D_ax = c_a Ldot^2 / (2 L0)")
    G = sp.Matrix(5, 1, lambda k, _: sp.Symbol(f"G_{k + 1}"))
    tau_g = -sum((G[k] * blocks[k][:, 6:].T for k in range(5)), sp.zeros(3, 3)) * sp.Matrix(
        sp.symbols("g_x g_y g_z"))
    terms["tau_gvt"] = _entry(sp.Symbol("m") * tau_g, "Eq. 29",
                              "gravity load of a fixed-base segment, -m (J^T o G) g")
    terms["J_act"] = _entry(loads.actuator_jacobian(), "Eqs. 34-35", "actuator Jacobian")
    terms["l_act"] = _entry(loads.actuator_lengths(), "Eqs. 31-32", "actuator lengths")
    terms["R_tip"] = _entry(kinematics.tip_rotation(), "Eq. 36", "R_i^T R_{i+1}")
    terms["p_tip"] = _entry(kinematics.tip_offset(), "Eq. 37", "p_{i+1} - p_i (base frame)")
    terms["omega_rel"] = _entry(kinematics.relative_angular_velocity(), "Eq. 38",
                                "omega_{i+1} - omega_i (base frame)")
    terms["p_slice"] = _entry(kinematics.slice_offset("paper"), "Eq. 6",
                              "p_i(x) - p_i (base frame)")
    terms["V_elastic"] = _entry(loads.elastic_energy(), "docs/model.md, Energies", "V_ext + V_bnd")
    terms.update(bending_latex_terms())
    terms["payload:wrench"] = _entry(bodies.payload_wrench(), "tip payload",
                                     "[m_p a_p; o x m_p a_p], tip frame, a_p = a + alpha x o + "
                                     "omega x (omega x o)")
    terms["payload:K_p"] = _entry(bodies.payload_mass_matrix(), "tip payload",
                                  "m_p J^T J over the tip twist, J = [I, -skew(o)]")
    terms.update(disk_latex_terms())
    return terms


def disk_latex_terms():
    """Rotating slices (thin disks, lifts A5; :mod:`.rotation`), named "disk:<name>"."""
    return {
        "disk:I": _entry(sp.diag(*rotation.DISK_INERTIA), "rotating slices",
                         "thin disk's inertia per unit mass in the slice frame (diameters, "
                         "backbone)"),
        "disk:c": _entry(sp.Matrix(rotation.frame_vector_weights()), "rotating slices",
                         "weights c_k: w^T I w = sum_k c_k |de_k/dt|^2 (e_k: slice frame columns)"),
        "disk:R_slice": _entry(rotation.slice_rotation("paper"), "rotating slices",
                               "R_i^T R(x) = Rot(s, theta x) (paper chart, base frame)"),
        "bending:disk:R_slice": _entry(rotation.slice_rotation("bending"), "rotating slices",
                                       "R_i^T R(x) = I + A skew(w) + B skew(w)^2 (bending chart)"),
        "disk:T_rot": {"latex": r"T_{i,rot} = \frac{1}{2}\int_0^1 \boldsymbol{\omega}(x)^T "
                                r"\mathbf{R}(x) \mathbf{I} \mathbf{R}(x)^T \boldsymbol{\omega}(x)"
                                r"\, dm_i = \frac{1}{2}\int_0^1 \sum_k c_k \left|\dot{\mathbf{e}}_k"
                                r"(x)\right|^2 dm_i",
                       "equation": "rotating slices",
                       "description": "rotational kinetic energy of the slices, w = vee(dR/dt R^T)"},
        "disk:tau_rot": {"latex": r"\tau_{i,rot} = m_i \sum_k c_k \sum_{a,b} Q_{ab}\, "
                                  r"\mathbf{J}_{k,a}^T \mathbf{h}_{k,b}",
                         "equation": "rotating slices",
                         "description": "the disks' inertia load over the same integrals Q_v "
                                        "(J_{k,a}, h_{k,b}: parts of de_k/dq and d2e_k/dt2)"},
    }


def bending_latex_terms():
    """The bending-vector chart's terms (docs/model.md, Generalized coordinates and charts),
    named "bending:<name>"."""
    chart, sep = charts.CHARTS["bending"], charts.separation("bending")
    closed_forms = charts.entire_closed_forms()
    rows, cols = len(sep.f_v), len(sep.f_a)
    closed = charts.integrals_closed("bending")
    series = charts.integrals_series("bending", order=2)
    Qs = sp.Matrix(rows, cols, series[:rows * cols])
    ext, bnd, dmp, dmp_iso = charts.elastic_loads(chart)
    terms = {
        "bending:u": _entry(chart.q, "docs/model.md, Generalized coordinates and charts", "u_i = (tx, ty, L) = (theta cos phi, theta "
                            "sin phi, theta r)"),
        "bending:to_paper": _entry(chart.to_paper, "docs/model.md, Generalized coordinates and charts", "(theta, r, phi) from u"),
        "bending:p_slice": _entry(chart.slice_offset, "docs/model.md, Frames and positions",
                                  "p_i(x) - p_i = L (A z + B (tx x + ty y)), base frame"),
        "bending:A_B": _entry(sp.Matrix([closed_forms[charts.A_FUNCTIONS[0]],
                                         closed_forms[charts.B_FUNCTIONS[0]]]),
                             "docs/model.md, Near-straight segments",
                              "A = sin(theta x)/theta = x S1(sigma x^2), B = (1 - cos theta x)"
                              "/theta^2 = x^2 C1(sigma x^2): entire in sigma = theta^2"),
        "bending:f_v": _entry(sp.Matrix(sep.f_v), "Eq. 14 (bending chart)",
                              "f_v: basis of the slice Jacobian (A_k = d^k A/d sigma^k)"),
        "bending:f_a": _entry(sp.Matrix(sep.f_a).T, "Eq. 17 (bending chart)",
                              "f_a: basis of the slice acceleration"),
        "bending:Q_v": _entry(Qs, "Eq. 18 (bending chart)",
                              "Q_v(sigma) = int f_v f_a^T dx, Taylor series to sigma^2 (the "
                              "kernels use sigma^15 below theta = 2 and the closed form above)"),
        "bending:R_tip": _entry(chart.tip_rotation, "Eq. 36 (bending chart)",
                                "R_i^T R_{i+1} = I + S1 skew(w) + C1 skew(w)^2, w = (-ty, tx, 0)"),
        "bending:p_tip": _entry(chart.tip_offset, "Eq. 37 (bending chart)",
                                "p_{i+1} - p_i = L (S1 z + C1 (tx, ty, 0))"),
        "bending:tau_ext": _entry(ext, "Eq. 24 (bending chart)", "extension load dV_ext/du"),
        "bending:tau_bnd": _entry(bnd, "Eq. 28 (bending chart)", "bending load dV_bnd/du"),
        "bending:tau_dmp": _entry(dmp, "Eq. 30 (bending chart)",
                                  "paper damping dD/du-dot, axial damping included; "
                                  "UnitDirection(t, sigma) = t/theta (0 at straight)"),
        "bending:tau_dmp_iso": _entry(dmp_iso, "docs/model.md, Damping models",
                                      "isotropic damping dD/du-dot, axial damping included"),
        "bending:tau_axial": _entry(sp.Matrix([sp.diff(chart.axial_dissipation, v)
                                               for v in chart.qd]),
                                    "docs/model.md, Damping models",
                                    "axial damping load dD_ax/du-dot (in both damping models)"),
        "bending:D": _entry(sp.Matrix([chart.dissipation["paper"],
                                       chart.dissipation["isotropic"]]),
                            "docs/model.md, Damping models",
                            "Rayleigh dissipation: paper model, isotropic model (each with "
                            "D_ax)"),
        "bending:D_axial": _entry(chart.axial_dissipation, "docs/model.md, Damping models",
                                  "axial Rayleigh dissipation D_ax = c_a Ldot^2 / (2 L0)"),
        "bending:V_elastic": _entry(chart.extension_energy + chart.bending_energy,
                                    "docs/model.md, Energies",
                                    "V_ext + V_bnd"),
        "bending:l_act": _entry(chart.actuator_lengths, "Eqs. 31-32 (bending chart)",
                                "actuator lengths: linear in u"),
        "bending:J_act": _entry(charts.actuator_jacobian(chart), "Eqs. 34-35 (bending chart)",
                                "actuator Jacobian: constant"),
    }
    for i in range(rows):
        for j in range(cols):
            terms[f"bending:Q_v[{i + 1},{j + 1}]"] = _entry(
                closed[i * cols + j], "Eq. 18 (bending chart)",
                f"entry ({i + 1},{j + 1}) of Q_v = int {sep.f_v[i]} {sep.f_a[j]} dx, closed "
                "form in theta")
    paper = charts.CHARTS["paper"]
    terms["tau_dmp_iso"] = _entry(charts.elastic_loads(paper)[3],
                                  "docs/model.md, Damping models",
                                  "isotropic damping load (paper chart), axial damping "
                                  "included")
    return terms
