"""One handle of the compiled loop (ccdyn_cvode_create, then its loads and Jacobian) and the
Python side of its callbacks (actuation, loads), kept alive while the handle runs."""
import warnings

import numpy as np

from ...backends import errors

from ...core.layout import FD_METHODS
from ..results import CallableReturnError, is_bad_return

#: the loop's method codes (compiled.METHODS), the family of each (its module: OPTIONS, ...),
#: the Jacobians
from . import cvode as _cvode_methods, esdirk as _esdirk
FAMILIES = {method: family for family in (_cvode_methods, _esdirk) for method in family.METHODS}
METHODS = {method: code for family in (_cvode_methods, _esdirk)
           for method, code in family.METHODS.items()}
JACOBIANS = {"difference": 0, "analytic": 1}
#: Names of the entries of ccdyn_cvode_stats, in order (CCDYN_STAT_* in ccdyn_cvode.h).
STAT_NAMES = ("steps", "rhs", "rhs_jacobian", "error_test_failures", "nonlinear_iterations",
              "nonlinear_failures", "jacobian_evaluations", "linear_setups", "root_evaluations",
              "last_order", "last_step", "t_reached", "dynamics_calls", "derivative_calls")


class BlockSolverFallbackWarning(RuntimeWarning):
    """The block linear solver could not be installed in this SUNDIALS build (its linear
    solver table is not one ccdyn_cvode.c knows): the run solved Newton's systems with the
    dense solver instead (same results to rounding, slower). Warned once per process."""


_block_fallback_warned = []
#: What a run's statistics (stats["block_fallback"]) and traj.solver record of the fallback.
BLOCK_FALLBACK = "the block linear solver cannot be installed in this SUNDIALS build: dense"


def block_solver_fallback():
    """Warn (once per process) that a run asked for the block solver and got the dense one."""
    if not _block_fallback_warned:
        _block_fallback_warned.append(True)
        warnings.warn(f"ccdyn: {BLOCK_FALLBACK} solver instead (same results, slower)",
                      BlockSolverFallbackWarning, stacklevel=2)


def block_installed(lib, run):
    """Whether the run solves Newton's systems by blocks (ccdyn_cvode_block_newton)."""
    return bool(lib.ccdyn_cvode_block_newton(run))




def c_option_names(loaded, method):
    """The names of a method's options as its C integrator declares them
    (ccdyn_cvode_options), in the order of the entries of ccdyn_cvode_create's options."""
    ffi, lib = loaded.ffi, loaded.lib
    count = lib.ccdyn_cvode_options(METHODS[method], ffi.NULL, 0)
    names = ffi.new("const char *[]", max(count, 1))
    lib.ccdyn_cvode_options(METHODS[method], names, count)
    return tuple(ffi.string(names[k]).decode() for k in range(count))


def option_entries(loaded, method, entries):
    """The flat array of a method's options for ccdyn_cvode_create from entries (name -> its
    C value, options.resolve), in the order its C integrator names them; RuntimeError when
    the names of the C integrator and of the family's OPTIONS differ."""
    names = c_option_names(loaded, method)
    if set(names) != set(entries):
        family = FAMILIES[method].__name__
        raise RuntimeError(
            f"the options of method {method!r} differ between its C integrator {names} and "
            f"{family}.OPTIONS {tuple(entries)}: the names must be the same")
    return np.array([entries[name] for name in names], dtype=float)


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


class Run:
    """One handle of the C loop (ccdyn_cvode_create, then its loads and Jacobian), with the
    callbacks it calls kept alive; close() frees it. Arguments checked by the caller."""

    def __init__(self, loaded, robot, y0, duration, actuation, loads, jacobian, *, method,
                 rtol, atol, entries, events, dynamics_method):
        """entries: the method's options, name -> C value (options.resolve; the C
        integrator checks them again)."""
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
        options = option_entries(loaded, method, entries)
        ptr = ffi.from_buffer
        message = ffi.new("char[]", 512)
        self._handles = []
        handle = ffi.NULL
        if self.actuation is not None:
            handle = ffi.new_handle(self.actuation)
            self._handles.append(handle)
        self.run = lib.ccdyn_cvode_create(
            robot.n_segments, FD_METHODS[dynamics_method], ptr("double[]", params), params.size,
            METHODS[method], float(rtol), ptr("double[]", atol), len(options),
            ptr("double[]", options) if len(options) else ffi.NULL, len(events),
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


def describe(code):
    code = int(code)
    if code == -3:
        return "LinAlgError: mass matrix not positive definite to working precision"
    if code == -5:
        return f"FloatingPointError: {errors.OVERFLOW_MESSAGE}"
    return f"ValueError: {errors.ERRORS.get(code, code)}"


def stats(lib, ffi, run):
    buf = np.zeros(len(STAT_NAMES))
    lib.ccdyn_cvode_stats(run, ffi.from_buffer("double[]", buf))
    stats = {name: (float(v) if name in ("last_step", "t_reached") else int(v))
             for name, v in zip(STAT_NAMES, buf)}
    return stats


def dynamics_calls(lib, ffi, run):
    return stats(lib, ffi, run)["dynamics_calls"]
