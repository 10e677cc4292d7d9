"""The compiled simulation loop (``integrator="compiled"``; "cvode" is its old name): one C
driver (csrc/ccdyn_loop.c) running the C forward dynamics with no Python in the loop, whatever
its method: SUNDIALS CVODE's Adams and BDF (:mod:`.cvode`, csrc/ccdyn_cvode.c) or the loop's
own ESDIRK3(2)4L[2]SA and ESDIRK4(3)6L[2]SA (:mod:`.esdirk`, csrc/ccdyn_esdirk.c).

    from ccdyn_gen.simulation.cvode import integrate, integrate_batch   # or .solvers.compiled
    res = integrate(robot, q0, qd0, 2.0, actuation=tau)        # res.t, res.q, res.qd, ...
    results = integrate_batch(robot, q0s, qd0s, 2.0, actuation=tau)   # one per state
    res = integrate(robot, q0, qd0, 2.0, tip_wrench=w, base_motion=f)  # loads, moving base

A tip wrench and a moving base (constant, or callables through a cffi callback; conventions
in :mod:`ccdyn_gen.simulation.loads`) make the right-hand side ccdyn_forward_dynamics_ext, the
base pose updated at each evaluation. Newton's method takes the analytic Jacobian of the
right-hand side (``jacobian="analytic"``, from ccdyn_forward_dynamics_derivatives) or CVODE's
difference quotients (``"difference"``); the default (DEFAULT_JACOBIAN, chosen by
measurement) applies where the analytic one is exact: constant actuation, no loads.

The entry points are in ``csrc/ccdyn_cvode.h``. Building and loading the loop (SUNDIALS from
the scikit-sundae wheel) is the C backend's (``ccdyn_gen/backends/c/integrator.py``); when it
is unavailable, ``simulate`` falls back to ``solve_ivp`` with a warning.

Inputs are checked once: :func:`integrate` checks its arguments (check_run) and runs
:func:`run_checked`; simulate's plan checks its own once and calls run_checked per state.

Threads: each run owns its integrator memory and kernel scratch, and cffi releases the GIL
during every C call, so :func:`integrate_batch` runs the states on all cores with Python
threads. Ctrl-C: :mod:`.interrupts`.
"""
import math
import os
import time
import warnings

import numpy as np

from ...backends import errors
from ...backends.c.integrator import (IntegratorUnavailable, available,  # noqa: F401
                                      load_integrator)
from ...core.layout import FD_METHODS
from ..loads import Loads
from ..results import (RUN_ACTUATION_FAILED, RUN_BAD_ARGUMENT, RUN_DYNAMICS_FAILED,  # noqa: F401
                      RUN_EVENT, RUN_INTERRUPTED, RUN_LOADS_FAILED, RUN_OK, RUN_SOLVER_FAILED,
                      CallableReturnError, Event, IntegrationResult, callable_failure,
                      edge_events, is_bad_return, paper_damping_hint)
from . import cvode as _cvode_methods, esdirk as _esdirk
from .cvode import (DEFAULT_ATOL, DEFAULT_LINEAR_SOLVER, DEFAULT_METHOD,  # noqa: F401
                    DEFAULT_NONLINEAR, DEFAULT_RTOL, LINEAR_SOLVERS, NONLINEAR)
from . import contact as _contact, handle as _handle, options as _options
from .handle import (BLOCK_FALLBACK, FAMILIES, JACOBIANS, METHODS, STAT_NAMES,  # noqa: F401
                     BlockSolverFallbackWarning,
                     Run as _Run, block_solver_fallback, describe as _describe,
                     dynamics_calls as _dynamics_calls, stats as _stats)
from .jacobian import DEFAULT_JACOBIAN, choose_jacobian  # noqa: F401
from .interrupts import (Interrupt, interruptible, map_interruptibly,  # noqa: F401
                         on_main_thread as _on_main_thread)

#: METHODS: the loop's methods, CVODE's Adams and BDF (cvode.METHODS) and its own L-stable
#: ESDIRKs of third and fourth order (esdirk.METHODS); CCDYN_CVODE_ADAMS, _BDF, _ESDIRK,
#: _ESDIRK4. FAMILIES: each
#: method's module (its OPTIONS). JACOBIANS: the Jacobian of the right-hand side for
#: Newton's method (CCDYN_JACOBIAN_*). All in handle.


#: Fixed chunk count: each run is integrated in this many equal spans of time (for progress
#: and so that the GIL is free between calls); fixed, so the result never depends on it.
CHUNKS = 64
#: The options of simulate that the compiled loop takes (every name of its families'
#: OPTIONS; others go to solve_ivp), and of them those solve_ivp does not take.
COMPILED_OPTIONS = tuple(dict.fromkeys(name for family in (_cvode_methods, _esdirk)
                                       for name in family.OPTIONS))
COMPILED_ONLY_OPTIONS = tuple(name for name in COMPILED_OPTIONS if not any(
    family.OPTIONS[name].solve_ivp for family in (_cvode_methods, _esdirk)
    if name in family.OPTIONS))


def _tolerance(atol, m):
    atol = np.array(atol, dtype=float)   # a copy
    if atol.shape != (m,):
        atol = np.broadcast_to(atol, (m,)).copy()
    if not ((atol > 0) & (atol < np.inf)).all():   # NaN fails both
        raise ValueError("atol must be positive and finite")
    return atol


def integrate(robot, q0, qd0, duration, actuation=None, t_eval=None, *, method=DEFAULT_METHOD,
              rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL, dynamics_method="direct", events=None,
              chart=None, theta_min=1e-4, r_min=1e-6, on_chunk=None, chunks=CHUNKS,
              tip_wrench=None, base_motion=None, jacobian=None, interrupt=None,
              station_loads=None, generalized_force=None, contact=None, **options):
    """Integrate y = [q, qd] with qdd = forward dynamics (in C) from t = 0 to duration.

    actuation: None (zero), a constant vector tau_act (3N,), or a callable f(t, q, qd) ->
      tau_act called from C through a cffi callback at every rhs evaluation (slower: the
      GIL and a Python call per evaluation; in a batch the threads then take turns in
      Python).
    t_eval: increasing output times in [0, duration] (default: 0 and duration).
    method "adams" | "bdf" (CVODE) | "esdirk3" | "esdirk4" (the loop's own ESDIRK3(2)4L[2]SA
      and ESDIRK4(3)6L[2]SA: Newton by blocks, the analytic Jacobian), rtol, atol (scalar or
      2n).
    options: the method's own, by name (its family's OPTIONS, cvode.OPTIONS or
      esdirk.OPTIONS; None or left out: the default): nonlinear "newton" | "fixed-point",
      max_steps (whole run; None: no limit), first_step, max_step (None: the integrator's),
      max_order (None: CVODE's; Adams and BDF only), linear_solver "block" | "dense"
      (LINEAR_SOLVERS; default DEFAULT_LINEAR_SOLVER, and "block" for the ESDIRKs, which
      have no dense solve). An unknown name raises TypeError.
    events: a list of Event (default: edge_events(robot, chart, theta_min, r_min)).
    on_chunk(t, dynamics_calls): called after each of the `chunks` equal spans of time
      (without on_chunk the run is one span: one C call, the same steps).
    tip_wrench, base_motion: constant or callable (ccdyn_gen.simulation.loads; a callable through a cffi
      callback at every rhs evaluation, the callable wrench seeing the robot's chart).
    jacobian: "analytic", "difference" or None (choose_jacobian: DEFAULT_JACOBIAN where the
      analytic one is exact, else "difference").
    station_loads: None or (index, x, wrench, body), constant wrenches at stations along the
      backbone (handle.py's docstring: shapes and frames); they keep the analytic Jacobian
      (their stiffness added by differences in C).
    generalized_force: None or gen(t, q, qd) -> n generalized forces added to the right-hand
      side at every evaluation (through a cffi callback); the Jacobian is then "difference",
      so the ESDIRKs are refused (use "bdf").
    contact: None, a ContactModel or (obstacles, law, stations): contact with obstacles at
      stations, evaluated in C (handle.py's docstring); it keeps the analytic Jacobian. The
      result's `contact` then holds the contact at the returned states (result.t), from C
      (ccdyn_contact_forces): dict(s (m,) the stations' rest arc lengths, gen (K, n) Q_c,
      force (K, m, 3) each station's total contact force (world frame, N), normal_force
      (K, k, m) f_n of each obstacle on each station (N), gap (K, k, m) the signed gaps (m),
      touching (K, k, m) where f_n > 0); None without contact.
    interrupt: an Interrupt that stops the run (KeyboardInterrupt) once set. On the main
      thread SIGINT sets it from C during the run, or the run goes to a helper thread
      (interruptible), so that Ctrl-C stops it at
      once; elsewhere it runs on the calling thread.
    Returns an IntegrationResult. Raises IntegratorUnavailable when the loop cannot be
    built, ValueError on bad arguments, KeyboardInterrupt when interrupted. An Exception
    raised by a callable (actuation, tip_wrench, base_motion) ends the run like a failure of
    the dynamics: status -1, the callable, the time and the error in the message, the
    trajectory up to the last accepted step (the error in the result's `error`); anything
    else it raises (KeyboardInterrupt, SystemExit) propagates after the C call returns.
    """
    loaded = load_integrator()
    checked = check_run(robot, q0, qd0, duration, t_eval, method=method, rtol=rtol, atol=atol,
                        dynamics_method=dynamics_method, options=options)
    loads = Loads(robot, tip_wrench, base_motion)
    events = edge_events(robot, chart, theta_min, r_min) if events is None else list(events)
    options = dict(checked, dynamics_method=dynamics_method, events=events,
                   on_chunk=on_chunk, chunks=chunks, jacobian=jacobian, loaded=loaded,
                   station_loads=station_loads, generalized_force=generalized_force,
                   contact=contact)
    if _on_main_thread():
        interrupt = Interrupt() if interrupt is None else interrupt
        return interruptible(lambda: run_checked(robot, duration, actuation, loads,
                                                 interrupt=interrupt, **options), interrupt,
                             sigint_catcher(loaded))
    return run_checked(robot, duration, actuation, loads, interrupt=interrupt, **options)


def sigint_catcher(loaded=None):
    """interruptible's catch_sigint for the loaded compiled loop (ccdyn_cvode_catch_sigint):
    catch(flag) makes SIGINT set the Interrupt's flag array from C (True when it did),
    catch(None) puts the process's handler back."""
    loaded = load_integrator() if loaded is None else loaded
    ffi, lib = loaded.ffi, loaded.lib
    held = []   # the flag's buffer, alive while C holds a pointer into it

    def catch(flag):
        if flag is None:
            held.clear()
            return bool(lib.ccdyn_cvode_catch_sigint(ffi.NULL))
        held.append(ffi.from_buffer("int[]", flag))
        return bool(lib.ccdyn_cvode_catch_sigint(held[-1]))
    return catch


def check_run(robot, q0, qd0, duration, t_eval, *, method, rtol, atol, dynamics_method,
              options):
    """integrate()'s checks: ValueError on a bad argument, else the checked y0, t_eval,
    method, rtol, atol (2n) and the method's options for run_checked."""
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
    checked = check_options(m, method=method, rtol=rtol, atol=atol,
                            dynamics_method=dynamics_method, options=options)
    return dict(checked, y0=y0, t_eval=t_eval)


def check_options(m, *, method, rtol, atol, dynamics_method, options):
    """The checks of a run's integrator options (m = 2n states; options: the method's own by
    name, its family's OPTIONS): TypeError on an unknown name, ValueError on a bad value, else
    dict(method, rtol, atol (m,), options (every option of the method's family at its value
    or default), entries (their C values by name)) for run_checked."""
    unknown = set(options) - set(COMPILED_OPTIONS)
    if unknown:
        raise TypeError(f"unknown option(s) of the compiled loop: {sorted(unknown)} (it takes "
                        f"{COMPILED_OPTIONS})")
    if method not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")
    family = FAMILIES[method]
    family.check_options(method, options)
    for name, value in options.items():
        if name not in family.OPTIONS and value is not None and value != 0:
            raise ValueError(f"method={method!r} takes no {name} (its options: "
                             f"{tuple(family.OPTIONS)})")
    values, entries = _options.resolve(family.OPTIONS, options)
    if dynamics_method not in FD_METHODS:
        raise ValueError(f"dynamics_method must be 'direct', 'paper', 'aba' or 'cholesky', "
                         f"got {dynamics_method!r}")
    if not (rtol > 0 and math.isfinite(rtol)):
        raise ValueError("rtol must be positive and finite")
    atol = _tolerance(atol, m)
    return dict(method=method, rtol=rtol, atol=atol, options=values, entries=entries)


def run_checked(robot, duration, actuation, loads, *, y0, t_eval, method, rtol, atol, options,
                entries, dynamics_method, events, on_chunk, chunks, jacobian, interrupt,
                loaded=None, station_loads=None, generalized_force=None, contact=None):
    """One run of the loop on the calling thread, from checked inputs (check_run, or
    simulate's plan): y0 (2n), t_eval, atol (2n) arrays, loads a Loads, options and entries
    as check_options gives them. Resolves the run's Jacobian (choose_jacobian: it depends on
    the actuation and loads of this run)."""
    loaded = load_integrator() if loaded is None else loaded
    ffi, lib = loaded.ffi, loaded.lib
    n = robot.n_dof
    m = 2 * n
    duration = float(duration)
    nonlinear, linear_solver = options["nonlinear"], options["linear_solver"]
    jacobian = choose_jacobian(jacobian, actuation, loads, nonlinear, generalized_force)
    _esdirk.check_jacobian(method, jacobian)
    wall0 = time.perf_counter()
    handle = _Run(loaded, robot, y0, duration, actuation, loads, jacobian, method=method,
                  rtol=rtol, atol=atol, entries=entries, events=events,
                  dynamics_method=dynamics_method, station_loads=station_loads,
                  generalized_force=generalized_force, contact=contact)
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
        # the spans are for on_chunk only: the steps depend on neither the spans nor the
        # output times, and each span costs a C call and its Python (64 of them: 0.4 ms)
        spans = max(int(chunks), 1) if on_chunk is not None else 1
        targets = (np.linspace(0.0, duration, spans + 1)[1:] if spans > 1
                   else np.empty(1))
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
        block = _handle.block_installed(lib, run)
        stats["linear_solver"] = "block" if block else (
            "dense" if nonlinear == "newton" else "none")
        if (not block and linear_solver == "block" and jacobian == "analytic"
                and method not in _esdirk.METHODS):
            stats["block_fallback"] = BLOCK_FALLBACK
            _handle.block_solver_fallback()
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
                text = (f"solver failed at t = {t_end[0]:.6g} s: {detail}"
                        + paper_damping_hint(robot, y_end[:n]))
        contact_record = None
        if handle.contact is not None and len(t):
            contact_record = _contact.contact_forces(loaded, robot, y[:, :n], y[:, n:],
                                                     handle.contact)
        return IntegrationResult(t=np.array(t), q=np.array(y[:, :n]), qd=np.array(y[:, n:]),
                                 status=result_status, message=text, stats=stats, event=event,
                                 run_status=int(status), dynamics_status=dynamics_status,
                                 t_failure=t_failure, wall_time=wall, jacobian=jacobian,
                                 error=None if callback_error is None else callback_error[1],
                                 contact=contact_record)
    finally:
        handle.close()


def evaluate(robot, t, q, qd, actuation=None, *, tip_wrench=None, base_motion=None,
             jacobian="analytic", dynamics_method="direct", station_loads=None,
             generalized_force=None, contact=None):
    """The compiled loop's right-hand side at (t, q, qd), ydot = [qd, qdd] (2n,), and the
    Jacobian Newton's method uses there, (2n, 2n), J[r, c] = d ydot_r / d y_c, computed by
    the same C functions CVODE calls (jacobian "analytic"; "difference": None, CVODE's
    difference quotients are internal). Returns (ydot, J); for checks and linearization.
    station_loads, generalized_force, contact: as for integrate.
    Raises ValueError when the dynamics fails there (with the C status)."""
    loaded = load_integrator()
    n = robot.n_dof
    y = np.ascontiguousarray(np.concatenate([np.asarray(q, float), np.asarray(qd, float)]))
    if y.shape != (2 * n,) or not np.isfinite(y).all():
        raise ValueError(f"q and qd must be finite vectors of length {n}")
    t = float(t)
    loads = Loads(robot, tip_wrench, base_motion)
    jacobian = choose_jacobian(jacobian, actuation, loads,
                               generalized_force=generalized_force)
    checked = check_options(2 * n, method="bdf", rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL,
                            dynamics_method=dynamics_method, options={})
    handle = _Run(loaded, robot, y, t + 1.0, actuation, loads, jacobian, method="bdf",
                  rtol=checked["rtol"], atol=checked["atol"], entries=checked["entries"],
                  events=[], dynamics_method=dynamics_method, station_loads=station_loads,
                  generalized_force=generalized_force, contact=contact)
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
