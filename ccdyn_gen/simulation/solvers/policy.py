"""Which integrator, method and tolerances a run of ``simulate`` takes: the defaults per
backend (DEFAULT_SOLVERS), the stiff default of the compiled loop (STIFF_SOLVER, the ESDIRK;
STIFF_SOLVER_BDF where the ESDIRK does not apply), the stiffness test (stiffness,
extension_rate_atol) and solve_ivp's defaults, all chosen by measurement (docs/simulation.md).
"""
import math

import numpy as np

from . import compiled as _compiled

# ---- solver defaults ---------------------------------------------------------------------
#: The default integrator per backend, chosen by measurement (docs/simulation.md,
#: ccdyn bench). C backend: the compiled CVODE loop, Adams (variable order) with
#: Newton iteration and a dense Jacobian (analytic where exact: cvode.DEFAULT_JACOBIAN),
#: rtol 1e-6, atol 1e-8: the fastest of Adams/BDF x Newton/fixed-point at the paper cases'
#: accuracy (fixed point fails on the stiff axial modes). NumPy backend: solve_ivp Radau,
#: where each rhs call is expensive, so the fewest calls win.
DEFAULT_SOLVERS = {"c": dict(integrator="compiled", method="adams", rtol=1e-6, atol=1e-8),
                   "numpy": dict(integrator="solve_ivp", method="Radau", rtol=1e-4, atol=1e-6)}
DEFAULT_SOLVER = DEFAULT_SOLVERS["c"]
#: The compiled loop's method for a stiff robot (see stiffness): the loop's own ESDIRK3(2)4L[2]SA
#: (csrc/ccdyn_esdirk.h), L-stable, so that the fast decays of short arcs are damped at steps
#: far longer than their time constants, and of third order with a small phase error on the
#: lightly damped oscillatory modes (axial, bending), where BDF is limited to order 2; with
#: the analytic Jacobian and Newton by blocks. rtol 1.5e-5 keeps the tip within 0.1 mm
#: (Euclidean) of a tight run for a release in any bending plane, sections of 2 to 16 arcs,
#: with rotating slices or without, a small fraction of the model's own error
#: (docs/simulation.md; 3e-5 broke 0.1 mm at 8 and 16 arcs with light damping). Where the
#: analytic Jacobian does not apply (an actuation or loads given as functions of time), or
#: with an option only CVODE's methods take (max_order, linear_solver="dense",
#: nonlinear="fixed-point"), STIFF_SOLVER_BDF instead: CVODE's BDF limited to order 2, the highest A-stable order,
#: rtol 1e-5.
#: atol is the coordinates' absolute tolerance (rad, m) and rate_atol the rates' (rad/s,
#: m/s): rate errors far below the coordinates' scale times the slowest bending frequency
#: do not move the tip, and a tight rate tolerance makes BDF resolve the lightly damped
#: axial ringing it would otherwise step over (docs/simulation.md has the measurement).
#: The rates of the extensions (L_i in the bending chart, the chart of the integration by
#: default) take the coordinates' atol times the robot's fastest oscillation omega (see
#: stiffness), when that is looser: the extension is that oscillation, and a rate error
#: delta there moves L by about delta / omega, the coordinates' atol (extension_rate_atol).
STIFF_SOLVER = dict(integrator="compiled", method="esdirk3", rtol=1.5e-5, atol=1e-8,
                    rate_atol=1e-6, linear_solver="block")
STIFF_SOLVER_BDF = dict(integrator="compiled", method="bdf", rtol=1e-5, atol=1e-8, rate_atol=1e-6,
                        max_order=2, linear_solver="block")
#: A robot is stiff when its fastest decay rate exceeds STIFFNESS_RATIO times its fastest
#: oscillation (the linearization at rest, straight; see stiffness). The paper's robot (one
#: arc per section) sits near 2 and stays on Adams, where BDF takes more steps; sections of
#: several arcs reach 8 to 1700 (docs/simulation.md has the measurement).
STIFFNESS_RATIO = 4.0


def stiffness(robot):
    """(stiff, reason): whether the compiled loop should take STIFF_SOLVER for this robot.

    Decided from the robot, at rest and straight in the bending chart (gravity included):
    the mass matrix H, the stiffness K = d tau/dq and the damping D = d tau/dqd, all three
    symmetric there (qd = 0); with rotating slices, K and D of the plain slices (the disks'
    load and its derivatives vanish at rest) and H with the disks. The fastest decay is the largest eigenvalue of H^-1 D (the
    overdamped limit of the modes of H x'' + D x' + K x = 0), the fastest oscillation the
    square root of the largest eigenvalue of H^-1 K; both from symmetric eigenproblems after
    a Cholesky factor of H, which agree with the eigenvalues of the linearization
    d(qd, qdd)/d(q, qd) wherever the decision is close (docs/simulation.md). The decay comes
    from the bending damping of the lightest arcs, the oscillation from the undamped axial
    modes; an explicit-like method (Adams) must resolve the former, BDF steps over it.
    Sections of several arcs take STIFF_SOLVER whatever the ratio: their fastest oscillation
    grows with the arcs, and BDF with the rate tolerance took fewer steps than Adams on every
    such robot measured (docs/simulation.md). Cached on the robot."""
    cached = getattr(robot, "_stiffness", None)
    if cached is not None:
        return cached
    bent = robot if robot.coordinates == "bending" else robot.with_options(
        coordinates="bending")
    q = np.zeros(bent.n_dof)
    q[2::3] = bent.rest_lengths()
    try:
        zero = np.zeros(bent.n_dof)
        # rotating slices: at rest (qd = qdd = 0, a fixed base) the disks' load and its
        # derivatives by q and qd vanish (it is quadratic in the rates and does not feel
        # gravity), so K and D are the plain slices'; H takes the disks' mass
        plain = bent if getattr(bent, "slice_inertia", "none") == "none" else \
            bent.with_options(slice_inertia="none")
        K, D, H = plain.inverse_dynamics_derivatives(q, zero, zero)
        if plain is not bent:
            H = bent.mass_matrix(q)
        L_inv = np.linalg.inv(np.linalg.cholesky(H))
        decay, oscillation = (float(np.linalg.eigvalsh(_symmetric(L_inv @ M @ L_inv.T))[-1])
                              for M in (D, K))
        oscillation = np.sqrt(max(oscillation, 0.0))
    except (ValueError, NotImplementedError, np.linalg.LinAlgError):
        # no linearization for this robot: keep the non-stiff default
        result = (False, "the default method (no linearization for this robot)")
        oscillation = None
    else:
        ratio = decay / max(oscillation, 1e-300)
        arcs = max(getattr(robot, "_arcs_per_section", None) or (1,))
        stiff = ratio > STIFFNESS_RATIO or arcs > 1
        why = (f"stiff above {STIFFNESS_RATIO:g}" if ratio > STIFFNESS_RATIO or arcs == 1 else
               f"below {STIFFNESS_RATIO:g}, but sections of {arcs} arcs are stiff")
        result = (stiff, f"{'stiff' if stiff else 'adams'}: the fastest decay "
                         f"{decay:.3g} 1/s is {ratio:.3g} times the fastest oscillation "
                         f"{oscillation:.3g} rad/s ({why})")
    try:
        robot._stiffness = result
        robot._fastest_oscillation = oscillation
    except AttributeError:
        pass
    return result


def extension_rate_atol(robot, atol=STIFF_SOLVER["atol"], rate_atol=STIFF_SOLVER["rate_atol"]):
    """The stiff default's absolute tolerance on the extension rates dL_i/dt (m/s): atol times
    the robot's fastest oscillation omega (rad/s, from stiffness), or rate_atol where that is
    tighter or omega is unknown. The fastest oscillation is the extension's, undamped or
    lightly damped; its rate swings omega times its amplitude, so a rate error delta moves L
    by about delta / omega: omega * atol keeps that at the coordinates' atol, where a
    tolerance of rate_atol would make BDF follow axial ringing of well under a micrometre
    (docs/simulation.md)."""
    stiffness(robot)
    omega = getattr(robot, "_fastest_oscillation", None)
    if omega is None or not math.isfinite(omega):
        return float(rate_atol)
    return float(max(rate_atol, omega * atol))


def _state_atol(robot, defaults, n, bending):
    """Per-state absolute tolerances (2n,) of a stiff default (STIFF_SOLVER or
    STIFF_SOLVER_BDF): its atol on the coordinates, rate_atol on the rates, and in the bending
    chart extension_rate_atol on the extension rates dL_i/dt."""
    atol = np.repeat([defaults["atol"], defaults["rate_atol"]], n)
    if bending:
        atol[n + 2::3] = extension_rate_atol(robot, defaults["atol"], defaults["rate_atol"])
    return atol


def stiff_tolerances(robot, rtol=None):
    """The stiff default's tolerances for a robot, as simulate's keywords: dict(rtol=
    STIFF_SOLVER's rtol (or the given one), atol=(2n,) the coordinates' atol, the rates'
    rate_atol and the extension rates' extension_rate_atol), for the state of the bending
    chart that simulate integrates in by default (a robot with several arcs per section: its
    chain of arcs). With another method of the loop, e.g. simulate(robot, q0, None, T,
    method="esdirk4", **stiff_tolerances(robot)): the stiff default's error test on a method
    named explicitly, whose own defaults are rtol 1e-6 and atol 1e-8."""
    from ..arcs import arc_chain
    chain = arc_chain(robot) if getattr(robot, "_arc_map", None) is not None else robot
    return dict(rtol=STIFF_SOLVER["rtol"] if rtol is None else rtol,
                atol=_state_atol(chain, STIFF_SOLVER, chain.n_dof, bending=True))


def _symmetric(M):
    return 0.5 * (M + M.T)


#: solve_ivp's defaults per backend (integrator="solve_ivp" and the fallback). On the C
#: backend the solver's own overhead per step dominates, so LSODA (Adams, few rhs calls per
#: step) wins; on the NumPy backend Radau (fewest calls; batched finite-difference Jacobian).
SOLVE_IVP_DEFAULTS = {"c": dict(method="LSODA", rtol=1e-6, atol=1e-8),
                      "numpy": dict(method="Radau", rtol=1e-4, atol=1e-6)}
#: simulate's integrators: "compiled" (the compiled loop, whatever its method: CVODE's Adams
#: and BDF or the ESDIRK) and "solve_ivp". "cvode" is the compiled loop's old name, still
#: taken (INTEGRATOR_ALIASES); trajectories record "compiled".
INTEGRATORS = ("compiled", "solve_ivp")
INTEGRATOR_ALIASES = {"cvode": "compiled"}
#: The compiled loop's methods (CVODE's "adams", "bdf" and its own ESDIRKs "esdirk3" and
#: "esdirk4").
CVODE_METHODS = COMPILED_METHODS = tuple(_compiled.METHODS)
#: Options of simulate that only the compiled loop takes (others go to solve_ivp).
CVODE_OPTIONS = COMPILED_OPTIONS = _compiled.COMPILED_OPTIONS
#: solve_ivp methods that take a Jacobian (jac=), and the one they use by default where the
#: analytic Jacobian is exact (constant actuation, no tip wrench or moving base), chosen by
#: measurement (docs/simulation.md): solve_ivp reuses a Jacobian over tens to hundreds of
#: steps, so the analytic one saved no measurable wall time there: its own finite
#: differences stay the default; jacobian="analytic" asks for the analytic one.
JACOBIAN_METHODS = ("Radau", "BDF", "LSODA")
SOLVE_IVP_DEFAULT_JACOBIAN = "difference"


def stiff_name(solver):
    """How a stiff default names itself in traj.solver["choice"]."""
    order = solver.get("max_order")
    return solver["method"] + (f" (order <= {order})" if order else "")


def choose_integrator(robot, integrator, method):
    """The integrator of a run: "compiled" or "solve_ivp" ("cvode" taken as "compiled");
    ValueError on an unknown one or a method it does not take."""
    if integrator is None:
        if method is not None and method not in COMPILED_METHODS:
            return "solve_ivp"
        return DEFAULT_SOLVERS.get(robot.backend, DEFAULT_SOLVER)["integrator"]
    named = INTEGRATOR_ALIASES.get(integrator, integrator) if isinstance(integrator, str) \
        else integrator
    if named not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS} (or 'cvode', the old name of "
                         f"'compiled'), got {integrator!r}")
    if named == "compiled" and method is not None and method not in COMPILED_METHODS:
        raise ValueError(f"method {method!r} is not a method of the compiled loop: "
                         f"integrator={integrator!r} takes {COMPILED_METHODS}; solve_ivp methods "
                         f"need integrator='solve_ivp'")
    return named


def choose_solver(plan, method, rtol, atol, actuation):
    """The compiled loop's or solve_ivp's defaults for a plan (what _Plan decides): sets
    plan.choice, plan.stiff_fallback, plan.method, plan.rtol, plan.atol and the stiff
    default's options in plan.solver_options."""
    plan.choice = None
    plan.stiff_fallback = None
    if plan.integrator == "compiled":
        defaults = DEFAULT_SOLVERS["c"]
        if method is None:   # a given rtol or atol replaces only the chosen method's own
            stiff, plan.choice = stiffness(plan.run_robot)
            if stiff:
                defaults = STIFF_SOLVER
                if not plan.analytic_jacobian(actuation, plan.loads) or any(
                        plan.solver_options.get(name, value) != value for name, value in
                        (("linear_solver", "block"), ("nonlinear", "newton"),
                         ("max_order", None))):
                    defaults = STIFF_SOLVER_BDF   # what only CVODE's methods take
                else:
                    plan.stiff_fallback = (   # for a run that needs it (a given rtol kept)
                        STIFF_SOLVER_BDF if rtol is None else dict(STIFF_SOLVER_BDF, rtol=rtol))
                for name in ("max_order", "linear_solver"):
                    if name in defaults:
                        plan.solver_options.setdefault(name, defaults[name])
                plan.choice = plan.choice.replace("stiff", stiff_name(defaults), 1)
    else:
        defaults = SOLVE_IVP_DEFAULTS.get(plan.robot.backend, SOLVE_IVP_DEFAULTS["c"])
    plan.method = defaults["method"] if method is None else method
    same = plan.method == defaults["method"]
    plan.rtol = (defaults["rtol"] if same else 1e-6) if rtol is None else rtol
    plan.atol = (defaults["atol"] if same else 1e-8) if atol is None else atol
    if atol is None and same and "rate_atol" in defaults:
        plan.atol = _state_atol(plan.run_robot, defaults, plan.n, plan.chart == "bending")
