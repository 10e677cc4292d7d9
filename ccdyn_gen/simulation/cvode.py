"""The compiled simulation loop: SUNDIALS CVODE driving the C forward dynamics, no Python in
the loop.

    from ccdyn_gen.simulation.cvode import integrate, integrate_batch
    res = integrate(robot, q0, qd0, 2.0, actuation=tau)        # res.t, res.q, res.qd, ...
    results = integrate_batch(robot, q0s, qd0s, 2.0, actuation=tau)   # one per state
    res = integrate(robot, q0, qd0, 2.0, tip_wrench=w, base_motion=f)  # loads, moving base

A tip wrench and a moving base (constant, or callables through a cffi callback; conventions
in :mod:`ccdyn_gen.simulation.loads`) make the right-hand side ccdyn_forward_dynamics_ext, the base pose
updated at each evaluation. Newton's method takes the analytic Jacobian of the right-hand
side (``jacobian="analytic"``, from ccdyn_forward_dynamics_derivatives) or CVODE's
difference quotients (``"difference"``); the default (DEFAULT_JACOBIAN, chosen by
measurement) applies where the analytic one is exact: constant actuation, no loads.

The C loop is ``ccdyn_gen/backends/c/csrc/ccdyn_cvode.c`` (entry points in ``ccdyn_cvode.h``). Building and loading the loop (SUNDIALS from the scikit-sundae wheel) is the C backend's
(``ccdyn_gen/backends/c/integrator.py``); when it is unavailable, ``simulate`` falls back to
``solve_ivp`` with a warning.

Threads: each run owns its CVODE memory and kernel scratch, and cffi releases the GIL during
every C call, so :func:`integrate_batch` runs the states on all cores with Python threads.

Ctrl-C: Python runs its SIGINT handler on the main thread only, and only between bytecodes,
never inside a long C call. So a run started on the main thread goes to a helper thread while
the main thread waits (:func:`interruptible`); KeyboardInterrupt there sets the run's
:class:`Interrupt` flag, which the C loop reads at every evaluation of the right-hand side and
of its derivatives (ccdyn_cvode_set_interrupt): the run stops at once, and the main thread
re-raises KeyboardInterrupt. A batch shares one flag among its threads.
"""
import contextvars
import math
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..backends import errors
from ..backends.c.integrator import (IntegratorUnavailable, available,  # noqa: F401
                                     load_integrator)
from ..core.layout import FD_METHODS
from .loads import Loads
from .results import (RUN_ACTUATION_FAILED, RUN_BAD_ARGUMENT, RUN_DYNAMICS_FAILED,  # noqa: F401
                      RUN_EVENT, RUN_INTERRUPTED, RUN_LOADS_FAILED, RUN_OK, RUN_SOLVER_FAILED,
                      CallableReturnError, Event, IntegrationResult, callable_failure,
                      edge_events, is_bad_return)

#: CVODE's Adams and BDF, and the loop's own L-stable third-order ESDIRK (csrc/ccdyn_esdirk.h:
#: Newton by blocks with the analytic Jacobian only); CCDYN_CVODE_ADAMS, _BDF, _ESDIRK.
METHODS = {"adams": 1, "bdf": 2, "esdirk3": 3}
NONLINEAR = {"newton": 0, "fixed-point": 1}
#: The Jacobian of the right-hand side for Newton's method (CCDYN_JACOBIAN_*).
JACOBIANS = {"difference": 0, "analytic": 1}
#: How Newton's linear systems are solved: "block" reduces the 2n x 2n Newton matrix
#: I - gamma [[0, I], [A, B]] to the n x n H + gamma C + gamma^2 K (with the analytic
#: Jacobian's terms before H^-1; ccdyn_cvode.c), "dense" factors it whole with SUNDIALS' dense
#: solver. The stiff
#: default (simulate.STIFF_SOLVER) takes "block"; "dense" stays the default elsewhere so that
#: the paper's cases keep their results bit for bit.
LINEAR_SOLVERS = ("block", "dense")
DEFAULT_LINEAR_SOLVER = "dense"
#: Names of the entries of ccdyn_cvode_stats, in order (CCDYN_STAT_* in ccdyn_cvode.h).
STAT_NAMES = ("steps", "rhs", "rhs_jacobian", "error_test_failures", "nonlinear_iterations",
              "nonlinear_failures", "jacobian_evaluations", "linear_setups", "root_evaluations",
              "last_order", "last_step", "t_reached", "dynamics_calls", "derivative_calls")
#: Defaults of the compiled loop, chosen by measurement (docs/speed.md).
DEFAULT_METHOD = "adams"
DEFAULT_NONLINEAR = "newton"
DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-8
#: The Jacobian Newton's method uses where the analytic one applies (constant actuation, no
#: tip wrench or moving base; elsewhere always "difference"), chosen by measurement
#: (docs/simulation.md; ccdyn bench measures it).
DEFAULT_JACOBIAN = "analytic"
#: Fixed chunk count: each run is integrated in this many equal spans of time (for progress
#: and so that the GIL is free between calls); fixed, so the result never depends on it.
CHUNKS = 64
_ERRORS = errors.ERRORS


class Interrupt:
    """A flag that stops the compiled runs it is given (integrate(..., interrupt=...)) at their
    next evaluation: set() from any thread; the runs then raise KeyboardInterrupt. One flag may
    serve a whole batch."""

    def __init__(self):
        self.flag = np.zeros(1, dtype=np.intc)   # read by C (ccdyn_cvode_set_interrupt)

    def set(self):
        self.flag[0] = 1

    def is_set(self):
        return bool(self.flag[0])


def interruptible(fn, interrupt):
    """fn() on a helper thread while this thread waits, so that a KeyboardInterrupt (Ctrl-C)
    reaches this thread at once although fn spends its time in C: it then sets `interrupt`
    (which stops the compiled runs given it), waits for fn to return and re-raises. fn runs in
    a copy of this thread's context (contextvars: numpy.errstate, decimal, ...)."""
    outcome = {}
    context = contextvars.copy_context()

    def target():
        try:
            outcome["value"] = context.run(fn)
        except BaseException as exc:  # noqa: BLE001 - re-raised on the calling thread
            outcome["error"] = exc

    helper = threading.Thread(target=target, name="ccdyn-run", daemon=True)
    helper.start()
    try:
        helper.join()
    except BaseException:
        interrupt.set()
        helper.join()
        raise
    if "error" in outcome:
        error = outcome.pop("error")
        try:
            raise error
        finally:
            del error
    return outcome["value"]


def _on_main_thread():
    return threading.current_thread() is threading.main_thread()


class _Actuation:
    """The Python side of the actuation callback (one per run)."""
    name = "actuation"

    def __init__(self, ffi, fn, n):
        self.ffi, self.fn, self.n, self.error = ffi, fn, n, None

    def call(self, t, q, qd, tau):
        n, memmove = self.n, self.ffi.memmove
        q_arr, qd_arr = np.empty(n), np.empty(n)  # fresh arrays: the caller may keep them
        memmove(q_arr, q, 8 * n)
        memmove(qd_arr, qd, 8 * n)
        value = np.ascontiguousarray(self.fn(t, q_arr, qd_arr), dtype=float)
        if value.shape != (n,):
            raise CallableReturnError(f"actuation(t, q, qd) must return shape ({n},), got "
                                      f"{value.shape}")
        memmove(tau, value, 8 * n)


class _LoadsCallback:
    """The Python side of the loads callback (one per run): writes the callable tip wrench
    into ext[9:15] and a callable base motion's pose and rates into pose[0:12], ext[0:9]."""

    def __init__(self, ffi, loads, n):
        self.ffi, self.loads, self.n, self.error = ffi, loads, n, None
        self.name = "loads"

    def call(self, t, q, qd, pose, ext):
        memmove, loads = self.ffi.memmove, self.loads
        if loads.wrench_callable:
            self.name = "tip_wrench"
            n = self.n
            q_arr, qd_arr = np.empty(n), np.empty(n)
            memmove(q_arr, q, 8 * n)
            memmove(qd_arr, qd, 8 * n)
            memmove(ext + 9, np.ascontiguousarray(loads.wrench(t, q_arr, qd_arr)), 48)
        if loads.base_callable:
            self.name = "base_motion"
            R, p, rates, moving = loads.base(t)
            if moving:
                memmove(pose, np.ascontiguousarray(np.concatenate([R.ravel(), p])), 96)
            memmove(ext, np.ascontiguousarray(rates), 72)


def choose_jacobian(jacobian, actuation, loads, nonlinear="newton", robot=None):
    """The Jacobian a run uses: jacobian None picks DEFAULT_JACOBIAN where the analytic one is
    exact (constant actuation, no loads or constant ones, Newton, a robot whose derivatives
    exist: not slice_inertia="disk"), else "difference"; an explicit "analytic" elsewhere
    raises ValueError. Returns None for the fixed-point solver (it uses none)."""
    if jacobian is not None and jacobian not in JACOBIANS:
        raise ValueError(f"jacobian must be one of {sorted(JACOBIANS)} or None (default), got "
                         f"{jacobian!r}")
    if nonlinear == "fixed-point":
        if jacobian == "analytic":
            raise ValueError("jacobian='analytic' needs nonlinear='newton' (the fixed-point "
                             "iteration uses no Jacobian)")
        return None
    if robot is not None and getattr(robot, "slice_inertia", "none") != "none":
        if jacobian == "analytic":
            raise ValueError("jacobian='analytic' needs the analytic derivatives, which "
                             "slice_inertia='disk' does not have (use jacobian='difference')")
        return "difference"
    applies = not callable(actuation) and (loads is None or not loads.any or loads.constant)
    if jacobian == "analytic" and not applies:
        raise ValueError("jacobian='analytic' needs a constant actuation and a constant (or "
                         "no) tip_wrench and base_motion: the analytic derivatives are those of "
                         "the forward dynamics at constant tau_act and loads (use "
                         "jacobian='difference')")
    if jacobian is None:
        return DEFAULT_JACOBIAN if applies else "difference"
    return jacobian


def _tolerance(atol, m):
    atol = np.broadcast_to(np.asarray(atol, dtype=float), (m,)).copy()
    if not (np.isfinite(atol).all() and (atol > 0).all()):
        raise ValueError("atol must be positive and finite")
    return atol


def integrate(robot, q0, qd0, duration, actuation=None, t_eval=None, *, method=DEFAULT_METHOD,
              nonlinear=DEFAULT_NONLINEAR, rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL,
              max_steps=None, first_step=0.0, max_step=0.0, max_order=0,
              dynamics_method="direct", events=None, chart=None, theta_min=1e-4, r_min=1e-6,
              on_chunk=None, chunks=CHUNKS, tip_wrench=None, base_motion=None, jacobian=None,
              linear_solver=None, interrupt=None):
    """Integrate y = [q, qd] with qdd = forward dynamics (in C) from t = 0 to duration.

    actuation: None (zero), a constant vector tau_act (3N,), or a callable f(t, q, qd) ->
      tau_act called from C through a cffi callback at every rhs evaluation (slower: the
      GIL and a Python call per evaluation; in a batch the threads then take turns in
      Python).
    t_eval: increasing output times in [0, duration] (default: 0 and duration).
    method "adams" | "bdf" (CVODE) | "esdirk3" (the loop's own ESDIRK3(2)4L[2]SA: Newton by
      blocks, the analytic Jacobian), nonlinear "newton" | "fixed-point", rtol, atol (scalar
      or 2n), max_steps (whole run; None: no limit), first_step, max_step, max_order (0:
      CVODE's; Adams and BDF only).
    linear_solver: "block" | "dense" (LINEAR_SOLVERS; None: DEFAULT_LINEAR_SOLVER, and
      "block" for "esdirk3", which has no dense solve).
    events: a list of Event (default: edge_events(robot, chart, theta_min, r_min)).
    on_chunk(t, dynamics_calls): called after each of the `chunks` equal spans of time.
    tip_wrench, base_motion: constant or callable (ccdyn_gen.loads; a callable through a cffi
      callback at every rhs evaluation, the callable wrench seeing the robot's chart).
    jacobian: "analytic", "difference" or None (choose_jacobian: DEFAULT_JACOBIAN where the
      analytic one is exact, else "difference").
    interrupt: an Interrupt that stops the run (KeyboardInterrupt) once set. On the main
      thread the run goes to a helper thread (interruptible), so that Ctrl-C stops it at
      once; elsewhere it runs on the calling thread.
    Returns an IntegrationResult. Raises IntegratorUnavailable when the loop cannot be
    built, ValueError on bad arguments, KeyboardInterrupt when interrupted. An Exception
    raised by a callable (actuation, tip_wrench, base_motion) ends the run like a failure of
    the dynamics: status -1, the callable, the time and the error in the message, the
    trajectory up to the last accepted step (the error in the result's `error`); anything
    else it raises (KeyboardInterrupt, SystemExit) propagates after the C call returns.
    """
    options = dict(method=method, nonlinear=nonlinear, rtol=rtol, atol=atol,
                   max_steps=max_steps, first_step=first_step, max_step=max_step,
                   max_order=max_order, dynamics_method=dynamics_method, events=events,
                   chart=chart, theta_min=theta_min, r_min=r_min, on_chunk=on_chunk,
                   chunks=chunks, tip_wrench=tip_wrench, base_motion=base_motion,
                   jacobian=jacobian, linear_solver=linear_solver)
    if _on_main_thread():
        interrupt = Interrupt() if interrupt is None else interrupt
        return interruptible(lambda: _integrate(robot, q0, qd0, duration, actuation, t_eval,
                                                interrupt=interrupt, **options), interrupt)
    return _integrate(robot, q0, qd0, duration, actuation, t_eval, interrupt=interrupt,
                      **options)


def _integrate(robot, q0, qd0, duration, actuation, t_eval, *, method, nonlinear, rtol, atol,
               max_steps, first_step, max_step, max_order, dynamics_method, events, chart,
               theta_min, r_min, on_chunk, chunks, tip_wrench, base_motion, jacobian,
               linear_solver, interrupt):
    """integrate() on the calling thread."""
    loaded = load_integrator()
    ffi, lib = loaded.ffi, loaded.lib
    n = robot.n_dof
    m = 2 * n
    duration = float(duration)
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be a positive finite number of seconds, got {duration}")
    q0 = np.asarray(q0, dtype=float)
    qd0 = np.zeros(n) if qd0 is None else np.asarray(qd0, dtype=float)
    if q0.shape != (n,) or qd0.shape != (n,):
        raise ValueError(f"q0 and qd0 must have shape ({n},); got {q0.shape}, {qd0.shape}")
    y0 = np.ascontiguousarray(np.concatenate([q0, qd0]))
    if not np.isfinite(y0).all():
        raise ValueError("q0 and qd0 must be finite")
    if t_eval is None:
        t_eval = np.array([0.0, duration])
    t_eval = np.ascontiguousarray(t_eval, dtype=float)
    if t_eval.ndim != 1 or (len(t_eval) and (t_eval[0] < 0 or t_eval[-1] > duration
                                             or np.any(np.diff(t_eval) <= 0))):
        raise ValueError("t_eval must be increasing times within [0, duration]")
    if method not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")
    if nonlinear not in NONLINEAR:
        raise ValueError(f"nonlinear must be one of {sorted(NONLINEAR)}, got {nonlinear!r}")
    if dynamics_method not in FD_METHODS:
        raise ValueError(f"dynamics_method must be 'direct', 'paper', 'aba' or 'cholesky', "
                         f"got {dynamics_method!r}")
    if not (rtol > 0 and math.isfinite(rtol)):
        raise ValueError("rtol must be positive and finite")
    atol = _tolerance(atol, m)
    esdirk = method == "esdirk3"
    if linear_solver is None:
        linear_solver = "block" if esdirk else DEFAULT_LINEAR_SOLVER
    if linear_solver not in LINEAR_SOLVERS:
        raise ValueError(f"linear_solver must be one of {LINEAR_SOLVERS}, got {linear_solver!r}")
    if esdirk and (linear_solver != "block" or nonlinear != "newton" or max_order):
        raise ValueError("method='esdirk3' takes nonlinear='newton', linear_solver='block' and "
                         "no max_order (a one-step method of order 3)")
    loads = Loads(robot, tip_wrench, base_motion)
    jacobian = choose_jacobian(jacobian, actuation, loads, nonlinear, robot)
    if esdirk and jacobian != "analytic":
        raise ValueError("method='esdirk3' needs the analytic Jacobian, which applies only with "
                         "a constant actuation, constant (or no) loads and no slice_inertia="
                         "'disk' (use method='bdf' there)")
    events = edge_events(robot, chart, theta_min, r_min) if events is None else list(events)
    wall0 = time.perf_counter()
    handle = _Run(loaded, robot, y0, duration, actuation, loads, jacobian, method=method,
                  nonlinear=nonlinear, rtol=rtol, atol=atol, max_steps=max_steps,
                  first_step=first_step, max_step=max_step, max_order=max_order, events=events,
                  dynamics_method=dynamics_method, linear_solver=linear_solver)
    run, ptr = handle.run, ffi.from_buffer
    try:
        if interrupt is not None:
            lib.ccdyn_cvode_set_interrupt(run, ptr("int[]", interrupt.flag))
        K = len(t_eval)
        y_out = np.empty((K, m))
        written = ffi.new("int *")
        done = 0
        status = RUN_OK
        callback_error = None
        targets = np.linspace(0.0, duration, max(int(chunks), 1) + 1)[1:]
        targets[-1] = duration
        for target in targets:
            stop = int(np.searchsorted(t_eval, target, side="right"))
            count = stop - done
            status = lib.ccdyn_cvode_advance(
                run, float(target), count,
                ptr("double[]", t_eval[done:stop]) if count else ffi.NULL,
                ptr("double[]", y_out[done:stop]) if count else ffi.NULL, written)
            done += written[0]
            callback_error = handle.callback_error()
            if status == RUN_INTERRUPTED:
                raise KeyboardInterrupt("the simulation was interrupted")
            if on_chunk is not None:
                on_chunk(float(t_eval[done - 1]) if status != RUN_OK and done else float(target),
                         _dynamics_calls(lib, ffi, run))
            if status != RUN_OK:
                break
        wall = time.perf_counter() - wall0
        stats = _stats(lib, ffi, run)
        stats["linear_solver"] = "block" if lib.ccdyn_cvode_block_newton(run) else (
            "dense" if nonlinear == "newton" else "none")
        t, y = t_eval[:done], y_out[:done]
        event = None
        dynamics_status = 0
        t_failure = None
        result_status, text = 0, "reached the end of the requested duration"
        if status != RUN_OK:
            t_end, y_end = ffi.new("double *"), np.empty(m)
            ev, dyn, t_fail = ffi.new("int *"), ffi.new("int *"), ffi.new("double *")
            lib.ccdyn_cvode_stop(run, t_end, ptr("double[]", y_end), ev, dyn, t_fail)
            detail = ffi.string(lib.ccdyn_cvode_message(run)).decode(errors="replace")
            if not len(t) or t[-1] < t_end[0]:
                t, y = np.append(t, t_end[0]), np.vstack([y, y_end])
            if status == RUN_EVENT:
                event = int(ev[0])
                result_status = 1
                text = (f"stopped at t = {t_end[0]:.6g} s at the edge of the valid region: "
                        f"{events[event].name}")
            elif callback_error is not None:
                name, error = callback_error
                result_status = -1
                text = (callable_failure(name, error, float(t_fail[0])) +
                        f"; returning the trajectory up to the last accepted step "
                        f"(t = {t_end[0]:.6g} s)")
            elif status == RUN_DYNAMICS_FAILED:
                dynamics_status, t_failure = int(dyn[0]), float(t_fail[0])
                result_status = -1
                text = (f"the dynamics failed at t = {t_failure:.6g} s ({_describe(dyn[0])}); "
                        f"returning the trajectory up to the last accepted step "
                        f"(t = {t_end[0]:.6g} s)")
            else:
                result_status = -1
                text = f"solver failed at t = {t_end[0]:.6g} s: {detail}"
        return IntegrationResult(t=np.array(t), q=np.array(y[:, :n]), qd=np.array(y[:, n:]),
                                 status=result_status, message=text, stats=stats, event=event,
                                 run_status=int(status), dynamics_status=dynamics_status,
                                 t_failure=t_failure, wall_time=wall, jacobian=jacobian,
                                 error=None if callback_error is None else callback_error[1])
    finally:
        handle.close()


class _Run:
    """One handle of the C loop (ccdyn_cvode_create, then its loads and Jacobian), with the
    callbacks it calls kept alive; close() frees it. Arguments checked by the caller."""

    def __init__(self, loaded, robot, y0, duration, actuation, loads, jacobian, *, method,
                 nonlinear, rtol, atol, max_steps, first_step, max_step, max_order, events,
                 dynamics_method, linear_solver=DEFAULT_LINEAR_SOLVER):
        ffi, lib = self.ffi, self.lib = loaded.ffi, loaded.lib
        n = robot.n_dof
        self.actuation = self.loads = None
        if callable(actuation):
            self.actuation = _Actuation(ffi, actuation, n)
            tau = np.zeros(n)
        else:
            tau = np.zeros(n) if actuation is None else np.ascontiguousarray(actuation,
                                                                             dtype=float)
            if tau.shape != (n,) or not np.isfinite(tau).all():
                raise ValueError(f"actuation must be None, a callable or a finite vector of "
                                 f"length {n}; got shape {tau.shape}")
        root_index = np.array([e.index for e in events], dtype=np.intc)
        root_threshold = np.array([e.threshold for e in events], dtype=float)
        params = np.ascontiguousarray(robot.params, dtype=float)
        ptr = ffi.from_buffer
        message = ffi.new("char[]", 512)
        self._handles = []
        handle = ffi.NULL
        if self.actuation is not None:
            handle = ffi.new_handle(self.actuation)
            self._handles.append(handle)
        self.run = lib.ccdyn_cvode_create(
            robot.n_segments, FD_METHODS[dynamics_method], ptr("double[]", params), params.size,
            METHODS[method], NONLINEAR[nonlinear], float(rtol), ptr("double[]", atol),
            int(max_steps) if max_steps else 0, float(first_step or 0.0),
            float(max_step or 0.0), int(max_order or 0), len(events),
            ptr("int[]", root_index) if len(events) else ffi.NULL,
            ptr("double[]", root_threshold) if len(events) else ffi.NULL, 0.0,
            ptr("double[]", y0), duration, ptr("double[]", tau),
            lib._ccdyn_actuation if self.actuation is not None else ffi.NULL, handle,
            message, 512)
        if self.run == ffi.NULL:
            raise ValueError(f"the CVODE loop rejected its arguments: "
                             f"{ffi.string(message).decode(errors='replace')}")
        try:
            if loads.any:
                ext = np.ascontiguousarray(loads.ext)
                handle = ffi.NULL
                if not loads.constant:
                    self.loads = _LoadsCallback(ffi, loads, n)
                    handle = ffi.new_handle(self.loads)
                    self._handles.append(handle)
                if lib.ccdyn_cvode_set_loads(
                        self.run, ptr("double[]", ext),
                        lib._ccdyn_loads if self.loads is not None else ffi.NULL, handle) != 0:
                    raise ValueError("the CVODE loop rejected the loads: " + self.message())
            if lib.ccdyn_cvode_set_block_newton(self.run, linear_solver == "block") != 0:
                raise ValueError("the CVODE loop rejected linear_solver: " + self.message())
            if jacobian is not None and lib.ccdyn_cvode_set_jacobian(
                    self.run, JACOBIANS[jacobian]) != 0:
                raise ValueError(f"the CVODE loop rejected jacobian={jacobian!r}: "
                                 + self.message())
        except BaseException:
            self.close()
            raise

    def message(self):
        return self.ffi.string(self.lib.ccdyn_cvode_message(self.run)).decode(errors="replace")

    def callback_error(self):
        """(name, error) of what a Python callback raised during the last C call, or None;
        re-raises it when it is no Exception (KeyboardInterrupt, SystemExit) or a return
        value of the wrong shape (CallableReturnError: bad input)."""
        for callback in (self.actuation, self.loads):
            if callback is not None and callback.error is not None:
                error, callback.error = callback.error, None
                if not isinstance(error, Exception) or is_bad_return(error):
                    raise error
                return callback.name, error
        return None

    def raise_callback_error(self):
        """Re-raise what a Python callback raised during the last C call."""
        failure = self.callback_error()
        if failure is not None:
            raise failure[1]

    def close(self):
        if self.run is not None and self.run != self.ffi.NULL:
            self.lib.ccdyn_cvode_free(self.run)
        self.run = None


def evaluate(robot, t, q, qd, actuation=None, *, tip_wrench=None, base_motion=None,
             jacobian="analytic", dynamics_method="direct"):
    """The compiled loop's right-hand side at (t, q, qd), ydot = [qd, qdd] (2n,), and the
    Jacobian Newton's method uses there, (2n, 2n), J[r, c] = d ydot_r / d y_c, computed by
    the same C functions CVODE calls (jacobian "analytic"; "difference": None, CVODE's
    difference quotients are internal). Returns (ydot, J); for checks and linearization.
    Raises ValueError when the dynamics fails there (with the C status)."""
    loaded = load_integrator()
    n = robot.n_dof
    y = np.ascontiguousarray(np.concatenate([np.asarray(q, float), np.asarray(qd, float)]))
    if y.shape != (2 * n,) or not np.isfinite(y).all():
        raise ValueError(f"q and qd must be finite vectors of length {n}")
    t = float(t)
    loads = Loads(robot, tip_wrench, base_motion)
    jacobian = choose_jacobian(jacobian, actuation, loads, robot=robot)
    handle = _Run(loaded, robot, y, t + 1.0, actuation, loads, jacobian, method="bdf",
                  nonlinear="newton", rtol=DEFAULT_RTOL, atol=_tolerance(DEFAULT_ATOL, 2 * n),
                  max_steps=0, first_step=0.0, max_step=0.0, max_order=0, events=[],
                  dynamics_method=dynamics_method)
    ffi, ptr = handle.ffi, handle.ffi.from_buffer
    try:
        ydot = np.empty(2 * n)
        J = np.empty((2 * n, 2 * n)) if jacobian == "analytic" else None
        status = handle.lib.ccdyn_cvode_evaluate(
            handle.run, t, ptr("double[]", y), ptr("double[]", ydot),
            ptr("double[]", J) if J is not None else ffi.NULL)
        handle.raise_callback_error()
        if status != 0:
            raise ValueError(f"the compiled right-hand side failed at t = {t}: "
                             f"{handle.message()}")
        return ydot, J
    finally:
        handle.close()


def _describe(code):
    code = int(code)
    if code == -3:
        return "LinAlgError: mass matrix not positive definite to working precision"
    if code == -5:
        return f"FloatingPointError: {errors.OVERFLOW_MESSAGE}"
    return f"ValueError: {_ERRORS.get(code, code)}"


def _stats(lib, ffi, run):
    buf = np.zeros(len(STAT_NAMES))
    lib.ccdyn_cvode_stats(run, ffi.from_buffer("double[]", buf))
    stats = {name: (float(v) if name in ("last_step", "t_reached") else int(v))
             for name, v in zip(STAT_NAMES, buf)}
    return stats


def _dynamics_calls(lib, ffi, run):
    return _stats(lib, ffi, run)["dynamics_calls"]


def integrate_batch(robot, q0s, qd0s=None, duration=None, actuation=None, t_eval=None, *,
                    threads=None, **options):
    """integrate() for each of B initial states, on `threads` threads (default: all CPUs).

    q0s: (B, 3N); qd0s: None (zero), (3N,) or (B, 3N); actuation: None, (3N,) for the whole
    batch, (B, 3N) one per state, or a callable (shared; called under the GIL). Returns a
    list of B IntegrationResult, each equal to the single run of the same state. Ctrl-C (a
    KeyboardInterrupt on this thread) stops every run of the batch and propagates."""
    n = robot.n_dof
    q0s = np.asarray(q0s, dtype=float)
    if q0s.ndim != 2 or q0s.shape[1] != n:
        raise ValueError(f"q0s must have shape (B, {n}), got {q0s.shape}")
    B = q0s.shape[0]
    qd0s = np.broadcast_to(np.zeros(n) if qd0s is None else np.asarray(qd0s, dtype=float),
                           (B, n))
    if callable(actuation) or actuation is None:
        taus = [actuation] * B
    else:
        taus = list(np.broadcast_to(np.asarray(actuation, dtype=float), (B, n)))
    load_integrator()  # build once, before the threads start
    threads = (os.cpu_count() or 1) if threads is None else max(int(threads), 1)
    interrupt = options.pop("interrupt", None) or Interrupt()

    def one(b):
        return integrate(robot, q0s[b], qd0s[b], duration, taus[b], t_eval,
                         interrupt=interrupt, **options)

    return map_interruptibly(one, range(B), threads, interrupt)


def map_interruptibly(fn, items, threads, interrupt):
    """[fn(item) for item in items] on up to `threads` threads (in order). A KeyboardInterrupt
    (or any other exception) on the calling thread while it waits sets `interrupt`, which the
    compiled runs of fn read, waits for the threads to return and propagates: Ctrl-C stops a
    batch on threads as it stops a single run."""
    items = list(items)
    if threads == 1 or len(items) <= 1:
        return [fn(item) for item in items]
    pool = ThreadPoolExecutor(max_workers=min(threads, len(items)))
    try:
        futures = [pool.submit(fn, item) for item in items]
        return [future.result() for future in futures]
    except BaseException:
        interrupt.set()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
