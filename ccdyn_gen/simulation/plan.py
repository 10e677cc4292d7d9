"""simulate's plan: everything a run needs, checked once (shared by the states of a batch),
and what turns an integrator's IntegrationResult into a Trajectory. The choice of integrator,
method and tolerances is :mod:`.solvers.policy`'s; the integrators take the checked inputs
(:func:`.solvers.compiled.run_checked`, :func:`.solvers.ivp.solve`)."""
import math
import numbers
import sys
import warnings

import numpy as np

from ..core import validation
from ..core.conditioning import MASS_CONDITION_WARNING, near_straight_states
from ..core.validation import MAX_SAMPLES
from ..files.description import robot_description
from .loads import Loads, along_backbone, compiled_station_loads, without_contact
from .results import (CallableError, CallableReturnError, IntegratorFallbackWarning,
                      callable_failure, edge_events)
from .solvers import compiled as _compiled, ivp as _ivp, policy as _policy
from .solvers.interrupts import on_main_thread as _on_main_thread
from .solvers.policy import (COMPILED_OPTIONS, JACOBIAN_METHODS,  # noqa: F401
                             SOLVE_IVP_DEFAULT_JACOBIAN, STIFF_SOLVER)
from .records import (PROGRESS_DELAY, _conditioning_notes, _loads_info,  # noqa: F401
                      _progress_setting, _scalar, _to_paper_rows, record_contact)
from .trajectory import Trajectory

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
#: The chart simulate integrates in when not told (chart=None): the bending chart, for
#: bending-chart robots and paper-chart robots alike, so that a run passes through straight
#: (a paper-chart robot's trajectory is converted back to (theta, r, phi); a sample at exactly
#: straight has no paper coordinates and becomes NaN). chart="paper" integrates in
#: (theta, r, phi) and stops at the edge of its valid region (THETA_MIN, R_MIN).
DEFAULT_CHART = "bending"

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


class _Plan:
    """Everything a run needs, checked once (shared by the states of a batch)."""

    def __init__(self, robot, duration, t_eval, progress, integrator, method, rtol, atol,
                 dynamics_method, theta_min, r_min, chart, case, solver_options,
                 tip_wrench=None, base_motion=None, jacobian=None, actuation=None, loads=None,
                 obstacles=None):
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
            if not (t_eval[1:] > t_eval[:-1]).all() \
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
        self.events = edge_events(self.run_robot, self.chart, theta_min, r_min,
                                         LENGTH_MARGIN)
        # loads, checked once (a batch's per-state loads: make_loads per state); the loads along
        # the backbone (None: the robot's own) and the obstacles (None: the robot's own) are
        # shared by a batch (with obstacles: one contact.loads.ContactLoads)
        self.station = along_backbone(self.run_robot, loads, obstacles)
        self.loads = self.make_loads(*_batch_free(tip_wrench, base_motion))
        if jacobian is not None and jacobian not in _compiled.JACOBIANS:
            raise ValueError(f"jacobian must be one of {sorted(_compiled.JACOBIANS)} or None "
                             f"(default), got {jacobian!r}")
        if jacobian is not None and "jac" in solver_options:
            raise ValueError("give jacobian= or solve_ivp's own jac=, not both")
        self.jacobian = jacobian
        self.integrator = _policy.choose_integrator(robot, integrator, method)
        self.solver_options = dict(solver_options)
        self.cvode = None
        if self.integrator == "compiled":
            unknown = set(self.solver_options) - set(COMPILED_OPTIONS)
            if unknown:
                raise TypeError(f"unknown option(s) for integrator {integrator or 'compiled'!r}: "
                                f"{sorted(unknown)} (it takes {COMPILED_OPTIONS})")
            try:
                self.cvode = _compiled.load_integrator()
            except _compiled.IntegratorUnavailable as exc:
                warnings.warn(f"ccdyn: the compiled loop is unavailable, using solve_ivp "
                              f"instead: {exc}", IntegratorFallbackWarning, stacklevel=4)
                self.integrator = "solve_ivp"
                method = None
                for name in _compiled.COMPILED_ONLY_OPTIONS:
                    self.solver_options.pop(name, None)
        _policy.choose_solver(self, method, rtol, atol, actuation)
        if self.integrator == "compiled":   # checked once here; each run takes them as they are
            self.checked = self.check_compiled(self.method, self.rtol, self.solver_options)
            if self.stiff_fallback is not None:
                self.checked_fallback = self.check_compiled(
                    self.stiff_fallback["method"], self.stiff_fallback["rtol"],
                    dict(self.solver_options, max_order=self.stiff_fallback["max_order"]))
        if self.integrator == "solve_ivp":
            name = getattr(_ivp.solver_class(self.method), "__name__", str(self.method))
            if jacobian == "analytic" and name not in JACOBIAN_METHODS:
                raise ValueError(f"jacobian='analytic' needs an implicit solve_ivp method "
                                 f"{JACOBIAN_METHODS}; {name} uses no Jacobian")
            self.takes_jacobian = name in JACOBIAN_METHODS

    def check_compiled(self, method, rtol, options):
        """The compiled loop's options of a run, checked (compiled.check_options) and
        complete (run_checked's keywords but the state, the loads and the interrupt)."""
        checked = _compiled.check_options(
            2 * self.n, method=method, rtol=rtol, atol=self.atol,
            dynamics_method=self.dynamics_method, options=options)
        return dict(checked, t_eval=np.ascontiguousarray(self.t_eval, dtype=float),
                    dynamics_method=self.dynamics_method, events=self.events,
                    jacobian=self.jacobian, chunks=_compiled.CHUNKS, loaded=self.cvode)

    def analytic_jacobian(self, actuation, loads):
        """Whether the compiled loop's analytic Jacobian applies to a run with this actuation
        and these loads (the stiff default's ESDIRK needs it)."""
        try:
            return _compiled.choose_jacobian(self.jacobian, actuation,
                                             without_contact(loads)) == "analytic"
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
        return Loads(self.run_robot, self.actuation_in_run_chart(tip_wrench), base_motion,
                     self.station)

    def run(self, q0, qd0, actuation, bar=None, loads=None, interrupt=None):
        """Integrate one (checked) state; returns the integrator's IntegrationResult, in the
        integration chart. loads: this run's (default: the plan's). interrupt: a batch's
        shared cvode.Interrupt (the compiled loop)."""
        y0 = self._to_run_chart(q0, qd0)
        loads = self.loads if loads is None else loads
        if self.integrator == "compiled":
            on_chunk = bar.update if bar is not None and bar.enabled else None
            method, rtol = self.run_method(actuation, loads)
            checked = self.checked if method == self.method else self.checked_fallback
            y0 = np.ascontiguousarray(np.concatenate([y0[0], y0[1]]), dtype=float)
            run_actuation = self.actuation_in_run_chart(actuation)
            along = compiled_station_loads(self.run_robot, loads.station)   # along the backbone

            def run(interrupt=interrupt):
                return _compiled.run_checked(self.run_robot, self.duration, run_actuation,
                                             without_contact(loads), y0=y0, on_chunk=on_chunk,
                                             interrupt=interrupt, **checked, **along)
            if _on_main_thread():
                interrupt = _compiled.Interrupt() if interrupt is None else interrupt
                return _compiled.interruptible(lambda: run(interrupt), interrupt,
                                               _compiled.sigint_catcher())
            return run()
        tau_fn, constant = _actuation_function(self.actuation_in_run_chart(actuation), self.n)
        jacobian, jac = self.ivp_jacobian(actuation, tau_fn, loads)
        result = _ivp.solve(self.run_robot, y0[0], y0[1], self.duration, tau_fn, constant,
                            self.t_eval, method=self.method, rtol=self.rtol, atol=self.atol,
                            dynamics_method=self.dynamics_method, events=self.events, bar=bar,
                            loads_fn=_ivp.loads_function(loads), jac=jac, **self.solver_options)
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
        # the contact's derivatives are analytic (exact on the active set): the Jacobian is
        # chosen as for the run's other loads
        name = _compiled.choose_jacobian(option, actuation, without_contact(loads))
        if option is None:
            name = SOLVE_IVP_DEFAULT_JACOBIAN if name == "analytic" else "difference"
        if name != "analytic":
            return "difference", None
        robot, n = self.run_robot, self.n
        tau = tau_fn(0.0, None, None)
        fixed = {} if loads is None or not loads.any else {   # constant loads (choose_jacobian)
            "base_motion": loads.ext[:9], "tip_wrench": loads.ext[9:], "loads": loads.station}

        def jac(t, y):
            return robot.linearize(y[:n], y[n:], tau, **fixed)[0]
        return "analytic", jac

    def solver_info(self, loads=None, actuation=None):
        loads = self.loads if loads is None else loads
        if self.integrator == "compiled":
            method, rtol = self.run_method(actuation, loads)
            info = dict(integrator="compiled", method=method,
                        nonlinear=self.solver_options.get("nonlinear",
                                                          _compiled.DEFAULT_NONLINEAR),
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
                info["choice"] = self.choice.replace(_policy.stiff_name(STIFF_SOLVER),
                                                     _policy.stiff_name(self.stiff_fallback), 1)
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
            tau = np.empty((len(t), n))
            tau[:] = tau_fn(0.0, None, None)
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
        if self.integrator == "compiled":
            notes += _conditioning_notes(robot, q, self.chart)
            stats = dict(result.stats)
            n_rhs = n_calls = stats["dynamics_calls"]
            n_steps = stats["steps"]
        else:
            stats = dict(result.stats)
            n_rhs, n_calls, n_steps = (stats.pop("dynamics_calls"), stats.pop("rhs_calls"),
                                       stats["steps"])
        solver = self.solver_info(loads, actuation)
        if stats.get("block_fallback"):   # this SUNDIALS build: compiled.BLOCK_FALLBACK
            solver["linear_solver"] = "dense"
            solver["block_fallback"] = stats["block_fallback"]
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
        record_contact(traj, self.run_robot, loads.station, result.q, result.qd,
                       getattr(result, "contact", None))
        return traj


def _batch_free(tip_wrench, base_motion):
    """The loads shared by a batch: per-state (B, 6) / (B, 9) arrays become None here (each
    run gets its own, _simulate_batch)."""
    def shared(value):
        return None if value is not None and not callable(value) and np.ndim(value) == 2 \
            else value
    return shared(tip_wrench), shared(base_motion)
