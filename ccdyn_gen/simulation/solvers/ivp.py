"""The solve_ivp loop: qdd = robot.forward_dynamics(q, qd, tau_act) through the public Python
API, integrated by ``scipy.integrate.solve_ivp`` (RK45, DOP853, Radau, BDF, LSODA, ...).

The slower, pure-Python path of ``simulate`` (``integrator="solve_ivp"``, the NumPy backend,
and the fallback when the compiled loop is unavailable). Terminal ``solve_ivp`` events
stop the run at the edge of the valid region (results.edge_events). A failure of the
dynamics (a stage outside the valid region, a non-positive-definite mass matrix) does not
raise out of ``solve_ivp``: the right-hand side records it and returns NaN (a finite value
for Radau/BDF), and a terminal event ends the run, so that the valid part of the trajectory
is still returned. The right-hand side also drives the progress line of long runs.
"""
import time
import warnings

import numpy as np
from scipy import integrate

from ...core.conditioning import IllConditionedWarning, SingularityWarning
from ..results import (CallableError, IntegrationResult, callable_failure, edge_events,
                       is_bad_return, paper_damping_hint)

_FAILURES = (ValueError, np.linalg.LinAlgError, FloatingPointError)


def solver_class(method):
    """The SciPy OdeSolver class of a method name (or the class itself)."""
    solver_cls = integrate._ivp.ivp.METHODS.get(method, method) if isinstance(method, str) \
        else method
    if isinstance(solver_cls, str):
        raise ValueError(f"unknown method {method!r}")
    return solver_cls


def summarize_warnings(caught):
    """Re-issue the warnings recorded during the integration, except that the (possibly
    thousands of) per-call ill-conditioning warnings become one note each per category."""
    notes, groups = [], {}
    for w in caught:
        if issubclass(w.category, (IllConditionedWarning, SingularityWarning)):
            groups.setdefault(w.category, []).append(str(w.message))
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    for category, messages in groups.items():
        notes.append(f"{len(messages)} right-hand-side evaluation(s) warned "
                     f"{category.__name__}; the last: {messages[-1]}")
    return notes


def valid_states(robot, y):
    """Rows of y = [q, qd] that are finite and inside the robot's chart."""
    n = robot.n_dof
    good = np.isfinite(y).all(axis=1)
    if getattr(robot, "coordinates", "paper") == "bending":
        return good & (y[:, 2:n:3] > 0).all(axis=1)
    return good & (y[:, 0:n:3] > 0).all(axis=1) & (y[:, 1:n:3] > 0).all(axis=1)


def solve(robot, q0, qd0, duration, tau_fn, tau_constant, t_eval, *, method, rtol, atol,
          dynamics_method="direct", events=None, bar=None, loads_fn=None, jac=None,
          **solver_options):
    """Run solve_ivp; returns an IntegrationResult (t, q, qd, status, message, stats, notes).

    loads_fn: None or f(t, q, qd) -> {"tip_wrench": ..., "base_motion": ..., "base_pose":
    (R_base, p_base), "loads": StationLoads, "t": t} (each key optional): all but the pose are
    passed on to robot.forward_dynamics (external loads, the base's rates, the loads along the
    backbone at time t), the pose replaces the robot's base pose for that evaluation
    (robot.at_base_pose; a moving base).
    jac: None, or jac(t, y) -> (2n, 2n), the Jacobian of the right-hand side for the implicit
    methods (Radau, BDF, LSODA); solve_ivp's finite differences when None.
    stats: dynamics_calls (states evaluated), rhs_calls (calls of the right-hand side),
    steps (accepted steps, counted by an event function, which solve_ivp evaluates once per
    accepted step), nfev, njev, nlu (solve_ivp's)."""
    n = robot.n_dof
    solver_cls = solver_class(method)
    implicit = isinstance(solver_cls, type) and issubclass(solver_cls,
                                                           (integrate.Radau, integrate.BDF))
    counter = [0, 0]  # states evaluated, function calls
    failure = []  # [(t, exception)]: the FIRST failure of the dynamics
    ok = [0.0, None]  # the last accepted step that no failure precedes: t, y (None: y0)
    stepping = [0.0, 0]  # largest accepted step time seen by the step event, accepted steps

    def failed(t, exc):
        if not failure:
            failure.append((t, exc))

    def failure_value(qd):
        """What rhs returns where the dynamics failed. NaN: the explicit methods then reject
        the step (NaN error estimate) and shrink it until solve_ivp gives up (status -1).
        Radau and BDF, however, put the derivative at the current point into their
        finite-difference Jacobian, and scipy.linalg.lu_factor raises on NaN, which would
        lose the part already computed; for them a finite value (qd, qdd = 0). Whatever
        the solver does with it, the failure event below ends the run at the end of the
        step, and everything after the last accepted step before the failure is dropped,
        so no value computed from it is returned."""
        if implicit:
            return np.concatenate([qd, np.zeros_like(qd)])
        return np.full((2 * n,) + qd.shape[1:], np.nan)

    def rhs(t, y):
        """rhs_of, but an exception of a user's callable (CallableError) ends the run like a
        failure of the dynamics."""
        try:
            return rhs_of(t, y)
        except CallableError as exc:
            failed(t, exc)
            return failure_value(y[n:])

    def rhs_of(t, y):
        if y.ndim == 1 or y.shape[1] > 1:
            counter[1] += 1
            if bar is not None and bar.enabled:
                bar.update(t, counter[0])
        if y.ndim == 2 and y.shape[1] == 1:  # vectorized solver, one state: the 1-D path
            return rhs_of(t, y[:, 0])[:, None]
        if y.ndim == 2:  # vectorized call (finite-difference Jacobians of implicit methods)
            q, qd = y[:n].T, y[n:].T
            if tau_constant:
                tau = np.broadcast_to(tau_fn(t, q[0], qd[0]), q.shape)
            else:
                tau = np.stack([tau_fn(t, q[k], qd[k]) for k in range(q.shape[0])])
            counter[0] += q.shape[0]
            extra, at = {}, robot
            if loads_fn is not None:
                per_state = [loads_fn(t, q[k], qd[k]) for k in range(q.shape[0])]
                pose = per_state[0].get("base_pose")   # a function of t only
                at = robot if pose is None else robot.at_base_pose(*pose)
                extra = {key: np.stack([d[key] for d in per_state]) for key in per_state[0]
                         if key not in ("base_pose", "loads", "t")}
                extra.update({key: per_state[0][key] for key in ("loads", "t")
                              if key in per_state[0]})   # shared by the states
            try:
                qdd = at.forward_dynamics(np.ascontiguousarray(q), np.ascontiguousarray(qd),
                                             np.ascontiguousarray(tau), method=dynamics_method,
                                             **extra)
            except _FAILURES as exc:
                if is_bad_return(exc):
                    raise
                failed(t, exc)
                return failure_value(qd.T)
            return np.concatenate([qd.T, qdd.T])
        q, qd = y[:n], y[n:]
        counter[0] += 1
        tau = tau_fn(t, q, qd)  # a user's callable raises CallableError (rhs)
        extra = {} if loads_fn is None else dict(loads_fn(t, q, qd))
        pose = extra.pop("base_pose", None)
        at = robot if pose is None else robot.at_base_pose(*pose)
        try:
            qdd = at.forward_dynamics(q, qd, tau, method=dynamics_method, **extra)
        except _FAILURES as exc:
            if is_bad_return(exc):   # a load's function returned a bad value: bad input
                raise
            failed(t, exc)
            return failure_value(qd)
        return np.concatenate([qd, qdd])

    # Terminal events (solve_ivp): the edge of the valid region, one function per bounded
    # coordinate, positive inside, fired when falling through zero.
    def edge_event(k, threshold):
        def event(t, y):
            return y[k] - threshold
        event.terminal, event.direction = True, -1
        return event

    edges = edge_events(robot) if events is None else list(events)
    solver_events = [edge_event(e.index, e.threshold) for e in edges]

    def failure_event(t, y):
        """+1 while the dynamics has not failed, then -1 after the last good step.

        solve_ivp evaluates the events once at t0 and once after every accepted step (and,
        in the step where an event changes sign, at interpolated times inside that step to
        locate it). A failure of the dynamics (recorded by rhs) makes explicit methods
        reject the step (NaN error estimate) until the step size underflows (status -1),
        but an implicit method or LSODA may accept a step whose error estimate or end
        derivative is NaN, or that its Jacobian evaluation saw failing. This event stops
        solve_ivp at the end of the first accepted step after a failure: it returns +1 up
        to the last accepted step that no failure precedes (ok[0]) and -1 after it, so the
        root bracket [t_old, t] of that step has a sign change and brentq returns ~ok[0].
        It also counts the accepted steps (calls at a new, later time)."""
        if t > stepping[0]:
            stepping[0] = t
            stepping[1] += 1
            if not failure:
                ok[0], ok[1] = t, np.array(y, dtype=float)
        return 1.0 if not failure or t <= ok[0] else -1.0

    failure_event.terminal, failure_event.direction = True, -1

    jacobian = None
    if jac is not None:
        def jacobian(t, y):
            """jac, but a failure of the dynamics there is recorded like one of rhs (the
            failure event ends the run) and answered by the Jacobian of qdd = 0."""
            try:
                return jac(t, y)
            except _FAILURES as exc:
                failed(t, exc)
                return np.eye(2 * n, k=n)

    options = dict(solver_options)
    if implicit:
        options.setdefault("vectorized", True)
    vectorized = bool(options.pop("vectorized", False))
    y0 = np.concatenate([q0, qd0])

    wall0 = time.perf_counter()
    status, message = 0, "reached the end of the requested duration"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IllConditionedWarning)
        warnings.simplefilter("always", SingularityWarning)
        sol = integrate.solve_ivp(rhs, (0.0, max(duration, float(t_eval[-1]))), y0,
                                  method=solver_cls, t_eval=t_eval, dense_output=False,
                                  events=[failure_event] + solver_events,
                                  vectorized=vectorized, rtol=rtol, atol=atol,
                                  **({} if jacobian is None else {"jac": jacobian}), **options)
    wall = time.perf_counter() - wall0
    notes = summarize_warnings(caught)

    t = np.asarray(sol.t, dtype=float)
    y = np.asarray(sol.y, dtype=float).T.reshape(-1, 2 * n)
    if len(t) and t[0] == 0.0:
        y[0] = y0  # the initial state exactly (LSODA's interpolant is not exact at t0)
    event = None
    error = None
    if failure:
        # status -1 from the solver (steps rejected down to the minimal step) or the
        # failure event: keep the outputs up to the last accepted step before the failure,
        # and that step's state
        t_fail, err = failure[0]
        status = -1
        if isinstance(err, CallableError):
            error = err.error
            message = (callable_failure(err.name, err.error, t_fail)
                       + "; returning the trajectory up to the last accepted step")
        else:
            message = (f"the dynamics failed at t = {t_fail:.6g} s ({type(err).__name__}: "
                       f"{err}); returning the trajectory up to the last accepted step")
        keep = t <= ok[0]
        t, y = t[keep], y[keep]
        if ok[1] is not None and (not len(t) or t[-1] < ok[0]):
            t, y = np.append(t, ok[0]), np.vstack([y, ok[1]])
    elif sol.status == 1:
        hits = [(float(te[0]), k) for k, te in enumerate(sol.t_events[1:]) if len(te)]
        t_stop, event = min(hits)
        if not len(t) or t[-1] < t_stop:
            t, y = np.append(t, t_stop), np.vstack([y, sol.y_events[event + 1][0]])
        status = 1
        message = (f"stopped at t = {t_stop:.6g} s at the edge of the valid region: "
                   f"{edges[event].name}")
    elif sol.status != 0:
        status = -1
        message = (f"solver failed at t = {(t[-1] if len(t) else 0.0):.6g} s: {sol.message}"
                   + (paper_damping_hint(robot, y[-1, :robot.n_dof]) if len(t) else ""))

    # keep only valid, finite states (interpolants may not be trusted past a failure)
    good = valid_states(robot, y)
    if not good.all():
        first_bad = int(np.argmin(good))
        t, y = t[:first_bad], y[:first_bad]
        if status == 0:
            status, message = -1, "non-finite or invalid interpolated state; truncated"
    stats = dict(dynamics_calls=counter[0], rhs_calls=counter[1], steps=stepping[1],
                 nfev=int(sol.nfev), njev=int(sol.njev), nlu=int(sol.nlu))
    return IntegrationResult(t=t, q=y[:, :n], qd=y[:, n:], status=status, message=message,
                             stats=stats, event=event, wall_time=wall, notes=notes,
                             error=error)


def loads_function(loads):
    """f(t, q, qd) -> the tip wrench, base rates and loads along the backbone at t
    (forward_dynamics keywords) and a moving base's pose ("base_pose": (R_base, p_base)) for
    ivp.solve, or None without loads."""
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
        if loads.station is not None:   # H^-1 tau_ext in forward_dynamics
            out["loads"], out["t"] = loads.station, t
        return out
    return at
