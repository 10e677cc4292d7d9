"""Time integration of the forward dynamics: ``simulate`` (also ``robot.simulate``).

    from ccdyn_gen import paper_case
    from ccdyn_gen.simulation import simulate
    robot, q0, qd0, tau = paper_case("out-of-plane")
    traj = simulate(robot, q0, qd0, 2.0, actuation=tau)          # a Trajectory
    trajs = simulate(robot, q0s, None, 2.0, actuation=tau)       # q0s (B, 3N): B Trajectory
    traj.save("out.npz")

The state y = [q, qd] is integrated with qdd = forward dynamics(q, qd, tau_act) by one of
two integrators:

- ``integrator="cvode"`` (default on the C backend): the compiled loop
  (:mod:`ccdyn_gen.simulation.cvode`), SUNDIALS CVODE driving the C forward dynamics with no Python
  in the loop; root finding stops the run at the edge of the valid region; batches run on
  all cores. A callable actuation is called from C through a cffi callback.
- ``integrator="solve_ivp"`` (default on the NumPy backend, or when ``method`` names a SciPy
  solver): :mod:`ccdyn_gen.ivp`, ``scipy.integrate.solve_ivp`` over the public
  ``robot.forward_dynamics``.

When the compiled loop is unavailable (scikit-sundae missing, no compiler, link failure),
``simulate`` falls back to solve_ivp with an :class:`IntegratorFallbackWarning` naming the
reason, as the C backend falls back to NumPy.

Module layout (data flows one way): robot -> integrator, ivp -> simulate -> trajectory ->
plots / command. This module re-exports the names that used to live here (paper_case,
PAPER_CASES, Trajectory, relative_error, robot_description, ...) from cases, trajectory and
description; ``run_case`` and ``summary`` live in :mod:`ccdyn_gen.cli.simulate_case`.
"""
import math
import numbers
import sys
import warnings

import numpy as np

from . import cvode as _cvode
from . import ivp as _ivp
from .cases import PAPER_CASES, PAPER_DURATION, PAPER_KAPPA, paper_case  # noqa: F401
from ..files.description import robot_description, robot_from_description  # noqa: F401
from .arcs import arc_chain as _arc_chain, per_arc as _per_arc
from .loads import Loads
from .progress import Progress as _Progress
from .results import (CallableError, CallableReturnError, IntegrationResult,  # noqa: F401
                      IntegratorFallbackWarning, SimulationStopped, callable_failure,
                      is_bad_return)
from ..core import validation
from ..core.validation import MAX_SAMPLES
from ..core.conditioning import (IllConditionedWarning, MASS_CONDITION_WARNING,
                                  near_straight_states)
from .trajectory import (Trajectory, actuator_lengths, column_names,  # noqa: F401
                         energy_drift, relative_error)

# ---- solver defaults ---------------------------------------------------------------------
#: The default integrator per backend, chosen by measurement (docs/simulation.md,
#: ccdyn bench). C backend: the compiled CVODE loop, Adams (variable order) with
#: Newton iteration and a dense Jacobian (analytic where exact: cvode.DEFAULT_JACOBIAN),
#: rtol 1e-6, atol 1e-8: the fastest of Adams/BDF x Newton/fixed-point at the paper cases'
#: accuracy (fixed point fails on the stiff axial modes). NumPy backend: solve_ivp Radau,
#: where each rhs call is expensive, so the fewest calls win.
DEFAULT_SOLVERS = {"c": dict(integrator="cvode", method="adams", rtol=1e-6, atol=1e-8),
                   "numpy": dict(integrator="solve_ivp", method="Radau", rtol=1e-4, atol=1e-6)}
DEFAULT_SOLVER = DEFAULT_SOLVERS["c"]
#: The compiled loop's method for a stiff robot (see stiffness): the loop's own ESDIRK3(2)4L[2]SA
#: (csrc/ccdyn_esdirk.h), L-stable, so that the fast decays of short arcs are damped at steps
#: far longer than their time constants, and of third order with a small phase error on the
#: lightly damped oscillatory modes (axial, bending), where BDF is limited to order 2; with
#: the analytic Jacobian and Newton by blocks. rtol 3e-5 keeps the tip within a small
#: fraction of the model's own error (docs/simulation.md). Where the analytic Jacobian does
#: not apply (an actuation or loads given as functions of time), or with an option only
#: CVODE's methods take (max_order, linear_solver="dense", nonlinear="fixed-point"),
#: STIFF_SOLVER_BDF instead: CVODE's BDF limited to order 2, the highest A-stable order,
#: rtol 1e-5.
#: atol is the coordinates' absolute tolerance (rad, m) and rate_atol the rates' (rad/s,
#: m/s): rate errors far below the coordinates' scale times the slowest bending frequency
#: do not move the tip, and a tight rate tolerance makes BDF resolve the lightly damped
#: axial ringing it would otherwise step over (docs/simulation.md has the measurement).
#: The rates of the extensions (L_i in the bending chart, the chart of the integration by
#: default) take the coordinates' atol times the robot's fastest oscillation omega (see
#: stiffness), when that is looser: the extension is that oscillation, and a rate error
#: delta there moves L by about delta / omega, the coordinates' atol (extension_rate_atol).
STIFF_SOLVER = dict(integrator="cvode", method="esdirk3", rtol=3e-5, atol=1e-8, rate_atol=1e-6,
                    linear_solver="block")
STIFF_SOLVER_BDF = dict(integrator="cvode", method="bdf", rtol=1e-5, atol=1e-8, rate_atol=1e-6,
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
    symmetric there (qd = 0). The fastest decay is the largest eigenvalue of H^-1 D (the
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
        K, D, H = bent.inverse_dynamics_derivatives(q, zero, zero)
        L_inv = np.linalg.inv(np.linalg.cholesky(H))
        decay, oscillation = (float(np.linalg.eigvalsh(_symmetric(L_inv @ M @ L_inv.T))[-1])
                              for M in (D, K))
        oscillation = np.sqrt(max(oscillation, 0.0))
    except (ValueError, NotImplementedError, np.linalg.LinAlgError):
        # no analytic derivatives (rotating slices): keep the non-stiff default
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


def _symmetric(M):
    return 0.5 * (M + M.T)


#: solve_ivp's defaults per backend (integrator="solve_ivp" and the fallback). On the C
#: backend the solver's own overhead per step dominates, so LSODA (Adams, few rhs calls per
#: step) wins; on the NumPy backend Radau (fewest calls; batched finite-difference Jacobian).
SOLVE_IVP_DEFAULTS = {"c": dict(method="LSODA", rtol=1e-6, atol=1e-8),
                      "numpy": dict(method="Radau", rtol=1e-4, atol=1e-6)}
INTEGRATORS = ("cvode", "solve_ivp")
CVODE_METHODS = tuple(_cvode.METHODS)
#: Options of simulate that only the cvode integrator takes (others go to solve_ivp).
CVODE_OPTIONS = ("nonlinear", "max_steps", "first_step", "max_step", "max_order",
                 "linear_solver")
#: The edge of the valid region: stop when theta_i or r_i falls to these values. theta_i ->
#: 0 at a finite length drives r_i = L_i / theta_i and rdot_i ~ 1 / theta_i^2 to infinity;
#: below theta ~ 1e-5 the step size collapses (DOP853 needs ~1e6 rhs calls to go from
#: theta = 1e-5 to 1e-6), so the default stops at 1e-4 (kappa L ~ 1e-4: straight).
THETA_MIN = 1e-4
R_MIN = 1e-6
#: Bending chart (tx, ty, L): stop when L_i falls to LENGTH_MARGIN * L0_i.
LENGTH_MARGIN = 1e-6
DEFAULT_OUTPUT_STEP = 1e-3
#: the longest run on the default output grid (MAX_SAMPLES samples; longer runs give t_eval)
MAX_DEFAULT_DURATION = MAX_SAMPLES * DEFAULT_OUTPUT_STEP
#: progress=None shows the progress line (on a terminal) once a run has taken this long (s).
PROGRESS_DELAY = 1.0
#: The chart simulate integrates in when not told (chart=None): the bending chart, for
#: bending-chart robots and paper-chart robots alike, so that a run passes through straight
#: (a paper-chart robot's trajectory is converted back to (theta, r, phi); a sample at exactly
#: straight has no paper coordinates and becomes NaN). chart="paper" integrates in
#: (theta, r, phi) and stops at the edge of its valid region (THETA_MIN, R_MIN).
DEFAULT_CHART = "bending"
#: solve_ivp methods that take a Jacobian (jac=), and the one they use by default where the
#: analytic Jacobian is exact (constant actuation, no tip wrench or moving base), chosen by
#: measurement (docs/simulation.md): solve_ivp reuses a Jacobian over tens to hundreds of
#: steps, so the analytic one saved no measurable wall time there: its own finite
#: differences stay the default; jacobian="analytic" asks for the analytic one.
JACOBIAN_METHODS = ("Radau", "BDF", "LSODA")
SOLVE_IVP_DEFAULT_JACOBIAN = "difference"


def _actuation_function(actuation, n_dof):
    """Normalise actuation to f(t, q, qd) -> tau (n_dof,); also return whether it is constant."""
    if actuation is None:
        zero = np.zeros(n_dof)
        return (lambda t, q, qd: zero), True
    if callable(actuation):
        def f(t, q, qd):
            try:
                tau = np.asarray(actuation(t, q, qd), dtype=float)
            except Exception as exc:  # noqa: BLE001 - the run's status (CallableError)
                raise CallableError("actuation", exc) from exc
            if tau.shape != (n_dof,):
                raise CallableReturnError(f"actuation(t, q, qd) must return shape ({n_dof},), "
                                          f"got {tau.shape}")
            return tau
        return f, False
    tau = np.array(actuation, dtype=float)
    if tau.shape != (n_dof,):
        raise ValueError(f"actuation must be None, a callable or a vector of length {n_dof}; "
                         f"got shape {tau.shape}")
    if not np.isfinite(tau).all():
        raise ValueError("actuation must be finite")
    return (lambda t, q, qd: tau), True


def _stiff_name(solver):
    """How a stiff default names itself in traj.solver["choice"]."""
    order = solver.get("max_order")
    return solver["method"] + (f" (order <= {order})" if order else "")


def _choose_integrator(robot, integrator, method):
    if integrator is None:
        if method is not None and method not in CVODE_METHODS:
            return "solve_ivp"
        return DEFAULT_SOLVERS.get(robot.backend, DEFAULT_SOLVER)["integrator"]
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    if integrator == "cvode" and method is not None and method not in CVODE_METHODS:
        raise ValueError(f"method {method!r} is not a CVODE method: integrator='cvode' takes "
                         f"{CVODE_METHODS}; solve_ivp methods need integrator='solve_ivp'")
    return integrator


class _Plan:
    """Everything a run needs, checked once (shared by the states of a batch)."""

    def __init__(self, robot, duration, t_eval, progress, integrator, method, rtol, atol,
                 dynamics_method, theta_min, r_min, chart, case, solver_options,
                 tip_wrench=None, base_motion=None, jacobian=None, actuation=None):
        self.robot = robot
        self.case = case
        if isinstance(duration, (bool, np.bool_)) or not isinstance(duration, numbers.Real):
            raise TypeError(f"duration must be a number of seconds, got "
                            f"{type(duration).__name__} {duration!r}")
        self.duration = float(duration)
        if not (self.duration > 0 and math.isfinite(self.duration)):
            raise ValueError(f"duration must be a positive finite number of seconds, got "
                             f"{duration}")
        self.n = robot.n_dof
        if t_eval is None:
            if self.duration > MAX_DEFAULT_DURATION:
                raise ValueError(f"duration: a run longer than {MAX_DEFAULT_DURATION:g} s needs "
                                 f"t_eval (the default output, one sample every "
                                 f"{DEFAULT_OUTPUT_STEP:g} s, is limited to {MAX_SAMPLES} "
                                 f"samples); got {self.duration:g} s")
            steps = max(int(round(self.duration / DEFAULT_OUTPUT_STEP)), 1)
            t_eval = np.linspace(0.0, self.duration, steps + 1)
        else:
            t_eval = validation.as_float_array("t_eval", t_eval)
            if t_eval.ndim != 1 or not len(t_eval):
                raise ValueError(f"t_eval must be a 1-d array of at least one time, got shape "
                                 f"{t_eval.shape}")
            if len(t_eval) > MAX_SAMPLES:
                raise ValueError(f"t_eval: at most {MAX_SAMPLES} samples, got {len(t_eval)}")
            validation.check_finite("t_eval", t_eval)
            if np.any(np.diff(t_eval) <= 0) \
                    or t_eval[0] < 0 or t_eval[-1] > self.duration * (1 + 1e-12):
                raise ValueError("t_eval must be increasing times within [0, duration]")
            t_eval = np.minimum(t_eval, self.duration)
        self.t_eval = t_eval
        self.progress, self.progress_delay = _progress_setting(progress)
        self.dynamics_method = dynamics_method
        self.theta_min, self.r_min = theta_min, r_min
        # the chart of the integration: the robot's own unless told otherwise
        own = getattr(robot, "coordinates", "paper")
        self.chart = chart or DEFAULT_CHART or own
        if self.chart not in ("paper", "bending"):
            raise ValueError(f"chart must be 'paper' or 'bending', got {self.chart!r}")
        if self.chart != own and not (own == "paper" and self.chart == "bending"):
            raise ValueError(f"cannot integrate a {own!r}-chart robot in the {self.chart!r} chart")
        self.run_robot = robot if self.chart == own else robot.with_options(
            coordinates=self.chart)
        self.events = _cvode.edge_events(self.run_robot, self.chart, theta_min, r_min,
                                         LENGTH_MARGIN)
        # loads, checked once (a batch's per-state loads: make_loads per state)
        self.loads = self.make_loads(*_batch_free(tip_wrench, base_motion))
        if jacobian is not None and jacobian not in _cvode.JACOBIANS:
            raise ValueError(f"jacobian must be one of {sorted(_cvode.JACOBIANS)} or None "
                             f"(default), got {jacobian!r}")
        if jacobian is not None and "jac" in solver_options:
            raise ValueError("give jacobian= or solve_ivp's own jac=, not both")
        self.jacobian = jacobian
        self.integrator = _choose_integrator(robot, integrator, method)
        self.solver_options = dict(solver_options)
        self.cvode = None
        if self.integrator == "cvode":
            unknown = set(self.solver_options) - set(CVODE_OPTIONS)
            if unknown:
                raise TypeError(f"unknown option(s) for integrator 'cvode': {sorted(unknown)} "
                                f"(it takes {CVODE_OPTIONS})")
            try:
                self.cvode = _cvode.load_integrator()
            except _cvode.IntegratorUnavailable as exc:
                warnings.warn(f"ccdyn: the compiled CVODE loop is unavailable, using solve_ivp "
                              f"instead: {exc}", IntegratorFallbackWarning, stacklevel=4)
                self.integrator = "solve_ivp"
                method = None
                for name in ("nonlinear", "max_steps", "max_order", "linear_solver"):
                    self.solver_options.pop(name, None)
        self.choice = None
        self.stiff_fallback = None
        if self.integrator == "cvode":
            defaults = DEFAULT_SOLVERS["c"]
            if method is None and rtol is None and atol is None:
                stiff, self.choice = stiffness(self.run_robot)
                if stiff:
                    defaults = STIFF_SOLVER
                    if not self.analytic_jacobian(actuation, self.loads) or any(
                            self.solver_options.get(name, value) != value for name, value in
                            (("linear_solver", "block"), ("nonlinear", "newton"),
                             ("max_order", None))):
                        defaults = STIFF_SOLVER_BDF   # what only CVODE's methods take
                    else:
                        self.stiff_fallback = STIFF_SOLVER_BDF   # for a run that needs it
                    for name in ("max_order", "linear_solver"):
                        if name in defaults:
                            self.solver_options.setdefault(name, defaults[name])
                    self.choice = self.choice.replace("stiff", _stiff_name(defaults), 1)
        else:
            defaults = SOLVE_IVP_DEFAULTS.get(robot.backend, SOLVE_IVP_DEFAULTS["c"])
        self.method = defaults["method"] if method is None else method
        same = self.method == defaults["method"]
        self.rtol = (defaults["rtol"] if same else 1e-6) if rtol is None else rtol
        self.atol = (defaults["atol"] if same else 1e-8) if atol is None else atol
        if atol is None and same and "rate_atol" in defaults:
            self.atol = np.repeat([defaults["atol"], defaults["rate_atol"]], self.n)
            if self.chart == "bending":   # the extension rates (L_i): extension_rate_atol
                self.atol[self.n + 2::3] = extension_rate_atol(
                    self.run_robot, defaults["atol"], defaults["rate_atol"])
        if self.integrator == "solve_ivp":
            name = getattr(_ivp.solver_class(self.method), "__name__", str(self.method))
            if jacobian == "analytic" and name not in JACOBIAN_METHODS:
                raise ValueError(f"jacobian='analytic' needs an implicit solve_ivp method "
                                 f"{JACOBIAN_METHODS}; {name} uses no Jacobian")
            self.takes_jacobian = name in JACOBIAN_METHODS

    def analytic_jacobian(self, actuation, loads):
        """Whether the compiled loop's analytic Jacobian applies to a run with this actuation
        and these loads (the stiff default's ESDIRK needs it)."""
        try:
            return _cvode.choose_jacobian(self.jacobian, actuation, loads,
                                          robot=self.run_robot) == "analytic"
        except ValueError:
            return False

    # ---- one state -------------------------------------------------------------------------
    def check_state(self, q0, qd0, where=""):
        n = self.n
        q0 = np.array(validation.as_float_array(f"q0{where}", q0))
        qd0 = (np.array(validation.as_float_array(f"qd0{where}", qd0)) if qd0 is not None
               else np.zeros(n))
        if q0.shape != (n,) or qd0.shape != (n,):
            raise ValueError(f"q0{where} and qd0{where} must have shape ({n},); got {q0.shape}, "
                             f"{qd0.shape}")
        self.robot.forward_dynamics(q0, qd0, np.zeros(n))  # validates q0 (chart, finite)
        own = getattr(self.robot, "coordinates", "paper")
        if own == "paper" and self.chart == "paper" and (
                np.min(q0[0::3]) <= self.theta_min or np.min(q0[1::3]) <= self.r_min):
            raise ValueError(f"q0{where} is at or beyond the edge of the valid region "
                             f"(theta_i <= {self.theta_min} or r_i <= {self.r_min})")
        if own == "bending" and np.any(q0[2::3] <= LENGTH_MARGIN * self.robot.rest_lengths()):
            raise ValueError(f"q0{where} is at or beyond the edge of the valid region "
                             f"(L_i <= {LENGTH_MARGIN:g} L0_i)")
        return q0, qd0

    def _to_run_chart(self, q0, qd0):
        if self.run_robot is self.robot:
            return q0, qd0
        from ..core.charts import to_bending
        return to_bending(q0, qd0)

    def actuation_in_run_chart(self, actuation):
        """Callable actuation sees the robot's own chart even when integrating in another."""
        if not callable(actuation) or self.run_robot is self.robot:
            return actuation
        from ..core.charts import to_paper

        def in_own_chart(t, u, ud):
            q, qd = to_paper(u, ud)
            return actuation(t, q, qd)
        return in_own_chart

    def make_loads(self, tip_wrench, base_motion):
        """Checked Loads of one run, in the run chart (a callable wrench sees the robot's own
        chart, like a callable actuation)."""
        return Loads(self.run_robot, self.actuation_in_run_chart(tip_wrench), base_motion)

    def run(self, q0, qd0, actuation, bar=None, loads=None, interrupt=None):
        """Integrate one (checked) state; returns the integrator's IntegrationResult, in the
        integration chart. loads: this run's (default: the plan's). interrupt: a batch's
        shared cvode.Interrupt (the compiled loop)."""
        y0 = self._to_run_chart(q0, qd0)
        loads = self.loads if loads is None else loads
        if self.integrator == "cvode":
            options = dict(self.solver_options)
            on_chunk = bar.update if bar is not None and bar.enabled else None
            method, rtol = self.run_method(actuation, loads)
            if method != self.method:   # the stiff default without the analytic Jacobian
                options["max_order"] = self.stiff_fallback["max_order"]
            return _cvode.integrate(self.run_robot, y0[0], y0[1], self.duration,
                                    self.actuation_in_run_chart(actuation), self.t_eval,
                                    method=method, rtol=rtol, atol=self.atol,
                                    dynamics_method=self.dynamics_method, events=self.events,
                                    on_chunk=on_chunk, tip_wrench=loads.tip_wrench,
                                    base_motion=loads.base_motion, jacobian=self.jacobian,
                                    interrupt=interrupt, **options)
        tau_fn, constant = _actuation_function(self.actuation_in_run_chart(actuation), self.n)
        jacobian, jac = self.ivp_jacobian(actuation, tau_fn, loads)
        result = _ivp.solve(self.run_robot, y0[0], y0[1], self.duration, tau_fn, constant,
                            self.t_eval, method=self.method, rtol=self.rtol, atol=self.atol,
                            dynamics_method=self.dynamics_method, events=self.events, bar=bar,
                            loads_fn=_loads_function(loads), jac=jac, **self.solver_options)
        result.jacobian = jacobian
        return result

    def run_method(self, actuation, loads):
        """(method, rtol) of one compiled run: the plan's, or STIFF_SOLVER_BDF's when the plan
        is on the stiff default and this run's actuation or loads rule out the analytic
        Jacobian (a batch's per-state loads)."""
        if self.stiff_fallback is not None and not self.analytic_jacobian(actuation, loads):
            return self.stiff_fallback["method"], self.stiff_fallback["rtol"]
        return self.method, self.rtol

    def ivp_jacobian(self, actuation, tau_fn, loads):
        """(name, jac) for solve_ivp: the analytic Jacobian [[0, I], [dqdd/dq, dqdd/dqd]]
        (robot.linearize at the constant tau_act) where it is exact and the method takes one,
        else solve_ivp's own finite differences (jac None)."""
        if not self.takes_jacobian:
            return None, None
        option = self.jacobian
        if "jac" in self.solver_options:
            return "user", None
        name = _cvode.choose_jacobian(option, actuation, loads, robot=self.run_robot)
        if option is None:
            name = SOLVE_IVP_DEFAULT_JACOBIAN if name == "analytic" else "difference"
        if name != "analytic":
            return "difference", None
        robot, n = self.run_robot, self.n
        tau = tau_fn(0.0, None, None)
        fixed = {} if loads is None or not loads.any else {   # constant loads (choose_jacobian)
            "base_motion": loads.ext[:9], "tip_wrench": loads.ext[9:]}

        def jac(t, y):
            return robot.linearize(y[:n], y[n:], tau, **fixed)[0]
        return "analytic", jac

    def solver_info(self, loads=None, actuation=None):
        loads = self.loads if loads is None else loads
        if self.integrator == "cvode":
            method, rtol = self.run_method(actuation, loads)
            info = dict(integrator="cvode", method=method,
                        nonlinear=self.solver_options.get("nonlinear",
                                                          _cvode.DEFAULT_NONLINEAR),
                        rtol=rtol, atol=_scalar(self.atol),
                        dynamics_method=self.dynamics_method,
                        sundials=self.cvode.sundials_version)
            if loads.any:
                info["loads"] = _loads_info(loads)
            info.update({k: v for k, v in self.solver_options.items()
                         if isinstance(v, (int, float, str, bool)) and k != "nonlinear"})
            if self.choice:
                info["choice"] = self.choice
            if method != self.method:   # this run's fallback (run_method)
                info["max_order"] = self.stiff_fallback["max_order"]
                info["choice"] = self.choice.replace(_stiff_name(STIFF_SOLVER),
                                                     _stiff_name(self.stiff_fallback), 1)
        else:
            solver_cls = _ivp.solver_class(self.method)
            options = dict(self.solver_options)
            if isinstance(solver_cls, type) and issubclass(solver_cls, (
                    _ivp.integrate.Radau, _ivp.integrate.BDF)):
                options.setdefault("vectorized", True)
            info = dict(integrator="solve_ivp",
                        method=getattr(solver_cls, "__name__", str(solver_cls)),
                        rtol=self.rtol, atol=_scalar(self.atol),
                        dynamics_method=self.dynamics_method,
                        **{k: v for k, v in options.items()
                           if isinstance(v, (int, float, str, bool))})
            if loads.any:
                info["loads"] = _loads_info(loads)
        if self.chart != getattr(self.robot, "coordinates", "paper"):
            info["chart"] = self.chart
        return info

    def trajectory(self, result, actuation, loads=None):
        """The Trajectory of one run (in the robot's own chart), and its notes."""
        loads = self.loads if loads is None else loads
        robot, n = self.robot, self.n
        t, q, qd = result.t, result.q, result.qd
        notes = list(result.notes)
        energy_robot = self.run_robot
        poses = loads.poses(t)   # a moving base: its pose at each sample (else None)

        def energy(q=q, qd=qd):   # evaluated when the trajectory's energy is first read
            if len(t) and poses is None:
                return energy_robot.energy(q, qd)
            if len(t):   # V at each sample's base pose (T is relative to the base frame)
                return np.array([energy_robot.at_base_pose(R, p).energy(qk, qdk)
                                 for R, p, qk, qdk in zip(*poses, q, qd)]).T
            return np.empty(0), np.empty(0)
        if self.run_robot is not robot and len(t):
            q, qd, straight = _to_paper_rows(q, qd)
            if straight:
                notes.append(f"{straight} output sample(s) with a straight segment (theta = 0) "
                             "have no paper coordinates: NaN there")
        tau_fn, constant = _actuation_function(actuation, n)
        status, message = result.status, result.message
        if constant:
            tau = np.tile(tau_fn(0.0, None, None), (len(t), 1))
        else:
            tau = np.full((len(t), n), np.nan)
            for k, (tk, qk, qdk) in enumerate(zip(t, q, qd)):
                try:
                    tau[k] = tau_fn(tk, qk, qdk)
                except CallableError as exc:   # NaN where it raises; the run's status says so
                    if status == 0:
                        status = -1
                        message = (callable_failure(exc.name, exc.error, float(tk))
                                   + " when the trajectory's tau was recorded (NaN there)")
        if self.integrator == "cvode":
            notes += _conditioning_notes(robot, q, self.chart)
            stats = dict(result.stats)
            n_rhs = n_calls = stats["dynamics_calls"]
            n_steps = stats["steps"]
        else:
            stats = dict(result.stats)
            n_rhs, n_calls, n_steps = (stats.pop("dynamics_calls"), stats.pop("rhs_calls"),
                                       stats["steps"])
        solver = self.solver_info(loads, actuation)
        if result.jacobian is not None:
            solver["jacobian"] = result.jacobian
        traj = Trajectory(t=t, q=q, qd=qd, tau=tau, case=self.case,
                          robot=robot_description(robot), n_rhs=int(n_rhs),
                          n_calls=int(n_calls), n_steps=int(n_steps),
                          wall_time=result.wall_time, status=status,
                          message=message, solver=solver,
                          duration=self.duration, notes=notes, stats=stats,
                          base_rotation=None if poses is None else poses[0],
                          base_position=None if poses is None else poses[1])
        traj.__dict__["_energy_source"] = energy
        return traj


def _progress_setting(progress):
    """(shown, delay in s) of simulate's progress option."""
    if progress is None:
        return bool(getattr(sys.stderr, "isatty", lambda: False)()), PROGRESS_DELAY
    if isinstance(progress, bool):
        return progress, 0.0
    delay = float(progress)
    if not (delay >= 0 and math.isfinite(delay)):
        raise ValueError(f"progress must be True, False, None or a number of seconds >= 0, "
                         f"got {progress!r}")
    return True, delay


def _scalar(value):
    """A tolerance for the solver record: a number, [coordinates, rates] when each half of
    the state has one value, [coordinates, rates, extension rates] when the rates of every
    third coordinate (L_i in the bending chart) have their own, else the list."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return float(arr)
    half = arr.size // 2
    if arr.ndim == 1 and arr.size % 2 == 0 and (arr[:half] == arr[0]).all():
        rates = arr[half:]
        if (rates == rates[0]).all():
            return [float(arr[0]), float(rates[0])]
        bending = np.delete(rates, np.s_[2::3])
        if half % 3 == 0 and (bending == rates[0]).all() and (rates[2::3] == rates[2]).all():
            return [float(arr[0]), float(rates[0]), float(rates[2])]
    return arr.tolist()


def _to_paper_rows(u, ud):
    """Paper coordinates of bending-chart states; rows with a straight segment become NaN."""
    from ..core.charts import to_paper
    theta = np.hypot(u[:, 0::3], u[:, 1::3])
    ok = (theta > 0).all(axis=1)
    q = np.full(u.shape, np.nan)
    qd = np.full(ud.shape, np.nan)
    if ok.any():
        q[ok], qd[ok] = to_paper(u[ok], ud[ok])
    return q, qd, int((~ok).sum())


def _conditioning_notes(robot, q, chart):
    """The compiled loop does not warn per evaluation: check the output samples near
    straight (paper chart) for an ill-conditioned mass matrix, as the Python API would."""
    if chart != "paper" or not len(q):
        return []
    near = near_straight_states(q)
    if not near.any():
        return []
    cond = robot.mass_matrix_condition(q[near])
    bad = cond > MASS_CONDITION_WARNING
    if not bad.any():
        return []
    worst = float(np.max(cond))
    return [f"{int(bad.sum())} output sample(s) near straight have an ill-conditioned mass "
            f"matrix (scaled condition number up to {worst:.3g}): qdd there is accurate only "
            f"to about {worst * 2.2e-16:.1g} relative"]


def simulate(robot, q0, qd0, duration, actuation=None, t_eval=None, progress=None, *,
             integrator=None, method=None, rtol=None, atol=None, dynamics_method="direct",
             theta_min=THETA_MIN, r_min=R_MIN, case=None, chart=None, threads=None,
             tip_wrench=None, base_motion=None, jacobian=None, executor=None, chunk_size=None,
             **solver_options):
    """Integrate qdd = forward dynamics(q, qd, tau_act) from (q0, qd0) for `duration` s.

    q0, qd0: the initial state (3N,) or a batch (B, 3N) (qd0 None: at rest; (3N,) is shared
      by the batch); a batch returns a list of B Trajectory, each equal to the single run
      of its state, integrated on `threads` threads (an integer >= 1; default: all CPUs) by
      the compiled loop. A batch of 0 states, (0, 3N), returns an empty list.
    actuation: None (zero), a constant vector tau_act (3N,) (in a batch also (B, 3N), one per
      state), or a callable f(t, q, qd) -> tau_act. With integrator="cvode" a callable is
      called from C through a cffi callback at every rhs evaluation: it costs the GIL and a
      Python call per evaluation, more than the C evaluation itself (docs/simulation.md).
    t_eval: output times, finite and increasing within [0, duration], at most MAX_SAMPLES
      of them (default: every 1 ms from 0 to duration, for runs of at most
      MAX_DEFAULT_DURATION s, plus the stop time when the run stops early); the solver's
      steps are independent of it (dense output).
    progress: a progress line on stderr: True (at once), False (never), a number (once the
      run has taken that many seconds) or None (default: when stderr is a terminal, after
      PROGRESS_DELAY s).
    integrator: "cvode" (default on the C backend: the compiled loop) or "solve_ivp"
      (default on the NumPy backend, and when `method` is a SciPy solver name).
    method, rtol, atol: cvode: "adams" (default) or "bdf"; solve_ivp: "RK45", "DOP853",
      "Radau", "BDF", "LSODA" or an OdeSolver subclass. Defaults: DEFAULT_SOLVERS (cvode
      Adams rtol 1e-6 atol 1e-8; NumPy backend Radau rtol 1e-4 atol 1e-6) and
      SOLVE_IVP_DEFAULTS (C backend LSODA rtol 1e-6 atol 1e-8), chosen by measurement
      (docs/simulation.md). Other keywords: for cvode nonlinear ("newton" | "fixed-point"),
      max_steps (whole run), first_step, max_step, max_order; for solve_ivp, its options
      (max_step, first_step, vectorized, ...; Radau and BDF default to vectorized=True).
    dynamics_method: forward_dynamics method, "direct" (default), "paper" (Eq. 40),
      "aba" or "cholesky" (Robot.forward_dynamics).
    theta_min, r_min: the edge of the valid region of the paper chart (defaults THETA_MIN =
      1e-4, R_MIN = 1e-6): terminal events stop the run when any theta_i or r_i falls to
      these values (theta -> 0 at finite length sends r and rdot ~ 1/theta^2 to infinity);
      in the bending chart when any L_i falls to LENGTH_MARGIN * L0_i. The trajectory then
      ends at the event, status 1, with a message and a SimulationStopped warning. A failure
      of the dynamics (a ValueError, LinAlgError or FloatingPointError of the Python API, a
      nonzero status of the C kernels) also stops the run (status -1, the failure's time and
      error in the message, a SimulationStopped warning) and returns the part computed up to
      the last accepted step before it. So does an Exception raised by a callable actuation,
      tip_wrench or base_motion (the message names the callable, the time and the error);
      KeyboardInterrupt and other BaseExceptions propagate, and a value of the wrong shape
      or not finite that a callable returns is bad input (ValueError).
    chart: integrate in this chart ("paper" or "bending"; default DEFAULT_CHART, the bending
      chart). A paper-chart robot integrated in the bending chart passes through straight;
      its trajectory is converted back to the paper chart (NaN at exactly straight samples).
      A robot whose sections have several arcs is integrated as its chain of arcs (the
      trajectory's q and tau are per arc, each arc seeing its section's actuator forces).
      A robot with tendons takes tensions T >= 0 (n_t,) as actuation and is integrated the
      same way, its arcs driven by the per-arc actuator forces -C T (docs/tendons.md).
    case: a name stored in the trajectory's metadata.
    tip_wrench: a constant (6,) [force, moment] (world frame) on the robot at the tip, or a
      callable f(t, q, qd) -> (6,) (seeing the robot's own chart). base_motion: a constant
      (9,) [angular velocity, angular acceleration, linear acceleration of the base point]
      (world frame) acting at the robot's own base pose, or a callable f(t) returning those
      rates (9,) (the pose stays the robot's), or a moving base: (R_base (3, 3), p_base (3,),
      rates (9,)) or one flat (21,) [R_base row-major, p_base, rates]; the pose then replaces
      base_rotation / base_position at every evaluation (gravity in the base frame follows
      it) and the Trajectory records it per sample (traj.base_rotation (K, 3, 3),
      traj.base_position (K, 3); robot.at_base_pose(R, p).backbone(q) draws a sample).
      Conventions: ccdyn_gen/loads.py. Both integrators take both (the compiled loop calls
      a callable through a cffi callback at every rhs evaluation). In a batch a callable or
      a (6,) / (9,) constant is shared, a (B, 6) / (B, 9) array gives one per state.
    jacobian: the Jacobian of the right-hand side for Newton's method (cvode) and the
      implicit solve_ivp methods (Radau, BDF, LSODA): "analytic" (J = [[0, I], [dqdd/dq,
      dqdd/dqd]] from the analytic forward-dynamics derivatives), "difference" (the solver's
      own finite differences) or None: DEFAULT_JACOBIAN / SOLVE_IVP_DEFAULT_JACOBIAN where the
      analytic Jacobian is exact (a constant actuation, no tip_wrench or base_motion), else
      "difference". Trajectory.solver["jacobian"] says which was used.
    executor: for a batch, any concurrent.futures.Executor (ProcessPoolExecutor, Dask's
      client.get_executor(), mpi4py's MPIPoolExecutor): the batch is cut into chunks of
      chunk_size consecutive states (default: one chunk per worker), each run by the batch
      loop in a worker, and the trajectories come back in input order, equal bit for bit to
      the local batch's (docs/distributed.md). Callables must then be picklable.

    Faults in a batch: a state whose callable raises or whose run fails (or raises) gets its
    own status -1 and message, and the other states' trajectories are returned; a chunk an
    executor loses with its worker is not retried: its states get empty trajectories of
    status -2 (distributed.LOST) naming the executor's error, and the other chunks are
    returned. Bad input is refused for the whole batch before any run.
    Ctrl-C (KeyboardInterrupt) stops a run or a whole batch at once, in the compiled loop
    too (cvode.interruptible), and propagates; the process stays usable.

    Returns a Trajectory (t, q, qd, tau, energy = T + V, and metadata), or a list of them
    (an empty list for a batch of 0 states, q0 of shape (0, 3N), once the options are
    checked).
    """
    q0_arr = validation.as_float_array("q0", q0)
    if threads is not None:
        rule = f"threads must be None (all CPUs) or an integer >= 1, got {threads!r}"
        if isinstance(threads, bool) or not isinstance(threads, numbers.Integral):
            raise TypeError(rule)
        if threads < 1:
            raise ValueError(rule)
    if executor is not None and q0_arr.ndim == 2 and not q0_arr.shape[0]:
        executor = None   # a batch of 0 states: checked and answered here, as without one
    if executor is not None:
        q0s = np.asarray(q0, dtype=float)
        if q0s.ndim != 2 or not q0s.shape[0]:
            raise ValueError(f"executor: runs a batch of initial states q0 (B, n); got q0 of "
                             f"shape {q0s.shape}")
        from .distributed import simulate_on
        options = dict(t_eval=t_eval, integrator=integrator, method=method, rtol=rtol,
                       atol=atol, dynamics_method=dynamics_method, theta_min=theta_min,
                       r_min=r_min, case=case, chart=chart, threads=threads, jacobian=jacobian,
                       **solver_options)
        return simulate_on(executor, robot, q0s, qd0, duration, actuation, tip_wrench,
                           base_motion, chunk_size, options)
    if chunk_size is not None:
        raise ValueError("chunk_size: only with an executor")
    if getattr(robot, "_arc_map", None) is not None:
        # sections of several arcs, tendons: integrate the chain of arcs, each arc driven by
        # its per-arc actuator forces (its section's, or -C T of the tendon tensions T; see
        # Robot.forward_dynamics)
        chain = _arc_chain(robot)
        return simulate(chain, q0, qd0, duration, _per_arc(robot, actuation), t_eval, progress,
                        integrator=integrator, method=method, rtol=rtol, atol=atol,
                        dynamics_method=dynamics_method, theta_min=theta_min, r_min=r_min,
                        case=case, chart=chart, threads=threads, tip_wrench=tip_wrench,
                        base_motion=base_motion, jacobian=jacobian, **solver_options)
    plan = _Plan(robot, duration, t_eval, progress, integrator, method, rtol, atol,
                 dynamics_method, theta_min, r_min, chart, case, solver_options,
                 tip_wrench=tip_wrench, base_motion=base_motion, jacobian=jacobian,
                 actuation=actuation)
    if q0_arr.ndim == 2 and not q0_arr.shape[0]:
        if q0_arr.shape[1] != plan.n:
            raise ValueError(f"a batch of initial states must have shape (B, {plan.n}), got "
                             f"{q0_arr.shape}")
        return []
    if q0_arr.ndim == 2:
        return _simulate_batch(plan, q0_arr, qd0, actuation, threads, tip_wrench, base_motion)
    q0, qd0 = plan.check_state(q0, qd0)
    _actuation_function(actuation, plan.n)  # checks a constant actuation
    if any(a is not b for a, b in zip(_batch_free(tip_wrench, base_motion),
                                      (tip_wrench, base_motion))):
        plan.make_loads(tip_wrench, base_motion)   # per-state loads, one state: raises
    bar = _Progress(plan.progress, plan.duration, delay=plan.progress_delay)
    result = plan.run(q0, qd0, actuation, bar)
    bar.close(float(result.t[-1]) if len(result.t) else 0.0,
              result.stats.get("dynamics_calls", 0))
    traj = plan.trajectory(result, actuation)
    if traj.status != 0:
        warnings.warn(traj.message, SimulationStopped, stacklevel=2)
    for note in traj.notes:
        warnings.warn(note, IllConditionedWarning, stacklevel=2)
    return traj


def _loads_function(loads):
    """f(t, q, qd) -> the tip wrench and base rates (forward_dynamics keywords) and a moving
    base's pose ("base_pose": (R_base, p_base)) for ivp.solve, or None without loads."""
    if not loads.any:
        return None

    def at(t, q, qd):
        out = {}
        try:
            w = loads.wrench(t, q, qd)
        except Exception as exc:  # noqa: BLE001 - the run's status (CallableError)
            if is_bad_return(exc):
                raise
            raise CallableError("tip_wrench", exc) from exc
        if w is not None:
            out["tip_wrench"] = w
        try:
            base = loads.base(t)
        except Exception as exc:  # noqa: BLE001
            if is_bad_return(exc):
                raise
            raise CallableError("base_motion", exc) from exc
        if base is not None:
            out["base_motion"] = base[2]
            if base[3]:
                out["base_pose"] = (base[0], base[1])
        return out
    return at


def _loads_info(loads):
    """What solver_info records of the loads (JSON-able)."""
    info = {}
    if loads.tip_wrench is not None:
        info["tip_wrench"] = "callable" if loads.wrench_callable else loads.ext[9:].tolist()
    if loads.base_motion is not None:
        info["base_motion"] = "callable" if loads.base_callable else loads.ext[:9].tolist()
    return info


def _batch_free(tip_wrench, base_motion):
    """The loads shared by a batch: per-state (B, 6) / (B, 9) arrays become None here (each
    run gets its own, _simulate_batch)."""
    def shared(value):
        return None if value is not None and not callable(value) and np.ndim(value) == 2 \
            else value
    return shared(tip_wrench), shared(base_motion)


def _per_state_loads(plan, B, tip_wrench, base_motion):
    """One Loads per state of a batch of B: tip_wrench (6,) or (B, 6), base_motion (9,) or
    (B, 9) (callables are shared)."""
    values = []
    for name, value, size in (("tip_wrench", tip_wrench, 6), ("base_motion", base_motion, 9)):
        if value is None or callable(value) or np.ndim(value) != 2:
            values.append([value] * B)
            continue
        arr = np.asarray(value, dtype=float)
        if arr.shape != (B, size):
            raise ValueError(f"{name} must have shape ({size},) or ({B}, {size}) for a batch of "
                             f"{B} states, or be a callable; got shape {arr.shape}")
        values.append(list(arr))
    return [plan.make_loads(w, b) for w, b in zip(*values)]


def _run_state(plan, state, actuation, loads, interrupt=None):
    """One state of a batch: plan.run, or, when the run raises an Exception, a result of
    status -1 at the initial state with the error in its message (the batch keeps the other
    states' results). KeyboardInterrupt and other BaseExceptions propagate, and so does a
    callable's return value of the wrong shape (CallableReturnError: bad input)."""
    try:
        return plan.run(state[0], state[1], actuation, loads=loads, interrupt=interrupt)
    except Exception as exc:  # noqa: BLE001 - any failure of one run is that run's status
        if is_bad_return(exc):
            raise
        q0, qd0 = plan._to_run_chart(*state)
        return IntegrationResult(
            t=np.zeros(1), q=np.array(q0, dtype=float)[None], qd=np.array(qd0, dtype=float)[None],
            status=-1, message=f"the run raised {type(exc).__name__}: {exc}; only its initial "
                               f"state is returned",
            stats=dict(dynamics_calls=0, rhs_calls=0, steps=0),
            error=exc)


def _simulate_batch(plan, q0s, qd0s, actuation, threads, tip_wrench=None, base_motion=None):
    n = plan.n
    if q0s.shape[1] != n or not q0s.shape[0]:
        raise ValueError(f"a batch of initial states must have shape (B, {n}), got "
                         f"{q0s.shape}")
    B = q0s.shape[0]
    qd0s = np.zeros((B, n)) if qd0s is None else np.asarray(qd0s, dtype=float)
    try:
        qd0s = np.broadcast_to(qd0s, (B, n))
    except ValueError:
        raise ValueError(f"qd0 must have shape ({n},) or ({B}, {n}) for a batch of {B} "
                         f"states, got {qd0s.shape}") from None
    if actuation is None or callable(actuation):
        actuations = [actuation] * B
    else:
        tau = np.asarray(actuation, dtype=float)
        if tau.shape not in ((n,), (B, n)):
            raise ValueError(f"actuation must be None, a callable, ({n},) or ({B}, {n}) for a "
                             f"batch of {B} states; got shape {tau.shape}")
        if not np.isfinite(tau).all():
            raise ValueError("actuation must be finite")
        actuations = list(np.broadcast_to(tau, (B, n)))
    states = [plan.check_state(q0s[b], qd0s[b], where=f"[{b}]") for b in range(B)]
    loads = _per_state_loads(plan, B, tip_wrench, base_motion)
    bar = _Progress(plan.progress, plan.duration, delay=plan.progress_delay)
    if plan.integrator == "cvode":
        import os
        threads = (os.cpu_count() or 1) if threads is None else max(int(threads), 1)
        done = [0, 0]
        interrupt = _cvode.Interrupt()

        def one(b):
            result = _run_state(plan, states[b], actuations[b], loads[b], interrupt)
            done[0] += 1
            done[1] += result.stats.get("dynamics_calls", 0)
            bar.update_batch(done[0], B, done[1])
            return result

        results = _cvode.map_interruptibly(one, range(B), threads, interrupt)
    else:
        results = []
        for b in range(B):
            results.append(_run_state(plan, states[b], actuations[b], loads[b]))
            bar.update_batch(b + 1, B, sum(r.stats.get("dynamics_calls", 0) for r in results))
    bar.close()
    trajectories = [plan.trajectory(r, a, ld) for r, a, ld in zip(results, actuations, loads)]
    stopped = [k for k, tr in enumerate(trajectories) if tr.status != 0]
    if stopped:
        warnings.warn(f"{len(stopped)} of {B} runs stopped early (the first, state {stopped[0]}: "
                      f"{trajectories[stopped[0]].message})", SimulationStopped, stacklevel=3)
    notes = sorted({note for tr in trajectories for note in tr.notes})
    for note in notes[:3]:
        warnings.warn(note, IllConditionedWarning, stacklevel=3)
    return trajectories


__all__ = ["simulate", "SimulationStopped", "IntegratorFallbackWarning", "DEFAULT_SOLVERS",
           "DEFAULT_SOLVER", "SOLVE_IVP_DEFAULTS", "THETA_MIN", "R_MIN", "LENGTH_MARGIN",
           # re-exported from cases, trajectory, description (their home since the split)
           "PAPER_CASES", "PAPER_DURATION", "PAPER_KAPPA", "paper_case", "Trajectory",
           "relative_error", "column_names", "actuator_lengths", "energy_drift",
           "robot_description", "robot_from_description"]
