"""One handle of the compiled loop (ccdyn_cvode_create, then its loads and Jacobian) and the
Python side of its callbacks (actuation, loads, generalized force), kept alive while the
handle runs.

Loads along the backbone reach the loop through two keywords of :class:`Run` (and of
compiled.integrate / run_checked, which pass them on):

- ``station_loads=(index, x, wrench, body)``: constant wrenches at m stations for the whole
  run, ccdyn_cvode_set_station_loads. index (m,) ints, the segment of each station
  (0 <= index < n_segments; core/stations.py's locate gives it from a rest arc length s); x
  (m,) floats in [0, 1], the slice; wrench (m, 6) [force (N), moment (N m) about the
  station]; body (m,) bools, True where the wrench is in the station's own frame (rotated to
  world by the station's rotation at each evaluation), False for the world frame. None or
  m = 0: none. The right-hand side adds sum_k J(s_k)^T [F_k; M_k]. They keep the analytic
  Jacobian (and so the ESDIRKs): the loop takes the inverse dynamics' derivatives at the
  qdd with the loads and adds the loads' stiffness d gen / dq by central differences in C.
- ``generalized_force=None | callable``: gen(t, q, qd) -> n floats (the robot's chart), added
  to the right-hand side at every evaluation (time- or state-dependent loads, e.g. drag:
  J(q, s)^T [F(t, p, v); M]); its derivatives are unknown, so a run with it takes the
  difference-quotient Jacobian (choose_jacobian picks "difference"; "analytic" and
  the ESDIRKs are refused with a ValueError: use "bdf"). An exception it raises ends the
  run like a failing actuation callable (the name "generalized_force" in the message).
- ``contact=None | ContactModel | (obstacles, law, stations)``: contact with obstacles at
  stations (ccdyn_cvode_set_contact, evaluated in C by csrc/ccdyn_contact.c as
  ccdyn_gen/model/contact/ does in NumPy). obstacles: a Plane, Sphere, Cylinder, Tube or a
  sequence of them; law: a Contact (None: the defaults); stations: a Stations of
  contact_stations(robot, ...) (None: the robot's default stations); a ContactModel gives all
  three (contact.py's check_contact turns them into the C arrays). The right-hand side adds
  Q_c(q, qd) = sum_k J_v(s_k)^T f_k. It keeps the analytic Jacobian (and the ESDIRKs):
  dQ_c/dq and dQ_c/dqd in C with the law's derivatives analytic (the normal stiffness, the
  damping, the friction; csrc/ccdyn_contact.c's ccdyn_contact_derivatives), and the touching
  stations' Jacobians' derivative dJ_v/dq analytic too.
"""
import warnings

import numpy as np

from ...backends import errors

from ...core.layout import FD_METHODS
from ..results import CallableReturnError, is_bad_return
from . import contact as _contact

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
              "last_order", "last_step", "t_reached", "dynamics_calls", "derivative_calls",
              "newton_coordinates")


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




#: c_option_names by (the loaded library's id, method), the library kept beside its names so
#: that its id is not reused: a library's names never change (keyed by id: a test's stand-in
#: for the loaded library need not be hashable)
_OPTION_NAMES = {}


def c_option_names(loaded, method):
    """The names of a method's options as its C integrator declares them
    (ccdyn_cvode_options), in the order of the entries of ccdyn_cvode_create's options."""
    key = (id(loaded.lib), method)
    if key not in _OPTION_NAMES:
        _OPTION_NAMES[key] = (loaded.lib, _declared_option_names(loaded, method))
    return _OPTION_NAMES[key][1]


def _declared_option_names(loaded, method):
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


class _GeneralizedForce(_Actuation):
    """The Python side of the generalized-force callback (one per run): gen(t, q, qd) -> n."""
    name = "generalized_force"

    def call(self, t, q, qd, gen):
        n, memmove = self.n, self.ffi.memmove
        q_arr, qd_arr = np.empty(n), np.empty(n)
        memmove(q_arr, q, 8 * n)
        memmove(qd_arr, qd, 8 * n)
        value = np.ascontiguousarray(self.fn(t, q_arr, qd_arr), dtype=float)
        if value.shape != (n,):
            raise CallableReturnError(f"generalized_force(t, q, qd) must return shape ({n},), "
                                      f"got {value.shape}")
        if not np.isfinite(value).all():
            raise CallableReturnError("generalized_force(t, q, qd) returned a non-finite value")
        memmove(gen, value, 8 * n)


def check_station_loads(robot, station_loads):
    """station_loads (see the module docstring) as C arrays (index intc, x, wrench (m, 6),
    body intc), or None for none; ValueError/TypeError naming what is wrong."""
    if station_loads is None:
        return None
    try:
        index, x, wrench, body = station_loads
    except (TypeError, ValueError):
        raise TypeError("station_loads must be a tuple (index, x, wrench, body)") from None
    index_arr = np.asarray(index)
    if index_arr.ndim != 1 or (index_arr.size and index_arr.dtype.kind not in "iu"):
        raise TypeError(f"station_loads: index must be a 1-D array of segment indices "
                        f"(integers), got {index_arr.dtype} of shape {index_arr.shape}")
    m = index_arr.size
    x = np.ascontiguousarray(x, dtype=float)
    wrench = np.ascontiguousarray(wrench, dtype=float)
    body_arr = np.asarray(body)
    if x.shape != (m,) or wrench.shape != (m, 6) or body_arr.shape != (m,):
        raise ValueError(f"station_loads: x must have shape ({m},), wrench ({m}, 6) and body "
                         f"({m},) for {m} station(s); got {x.shape}, {wrench.shape}, "
                         f"{body_arr.shape}")
    if m and body_arr.dtype.kind != "b":
        raise TypeError(f"station_loads: body must be booleans, got {body_arr.dtype}")
    if m and ((index_arr < 0).any() or (index_arr >= robot.n_segments).any()):
        raise ValueError(f"station_loads: index must lie in [0, {robot.n_segments - 1}] (the "
                         f"segments), got {index_arr.tolist()}")
    if not (np.isfinite(x).all() and ((x >= 0) & (x <= 1)).all()):
        raise ValueError(f"station_loads: x must lie in [0, 1] (the slice), got {x.tolist()}")
    if not np.isfinite(wrench).all():
        raise ValueError("station_loads: wrench must be finite")
    if m == 0:
        return None
    return (np.ascontiguousarray(index_arr, dtype=np.intc), x, wrench,
            np.ascontiguousarray(body_arr, dtype=np.intc))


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
                 rtol, atol, entries, events, dynamics_method, station_loads=None,
                 generalized_force=None, contact=None):
        """entries: the method's options, name -> C value (options.resolve; the C
        integrator checks them again); station_loads, generalized_force, contact: see the
        module docstring (self.contact: the contact's C arrays, or None)."""
        ffi, lib = self.ffi, self.lib = loaded.ffi, loaded.lib
        n = robot.n_dof
        self.actuation = self.loads = self.generalized_force = None
        stations = check_station_loads(robot, station_loads)
        self.contact = _contact.check_contact(robot, contact)
        if generalized_force is not None and not callable(generalized_force):
            raise TypeError(f"generalized_force must be None or a callable gen(t, q, qd) -> "
                            f"{n} floats, got {type(generalized_force).__name__}")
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
            if stations is not None and lib.ccdyn_cvode_set_station_loads(
                    self.run, len(stations[0]), ptr("int[]", stations[0]),
                    ptr("double[]", stations[1]), ptr("double[]", stations[2]),
                    ptr("int[]", stations[3])) != 0:
                raise ValueError("the CVODE loop rejected station_loads: " + self.message())
            if self.contact is not None and _contact.set_contact(lib, ffi, self.run,
                                                                 self.contact) != 0:
                raise ValueError("the CVODE loop rejected contact: " + self.message())
            if generalized_force is not None:
                self.generalized_force = _GeneralizedForce(ffi, generalized_force, n)
                handle = ffi.new_handle(self.generalized_force)
                self._handles.append(handle)
                if lib.ccdyn_cvode_set_generalized_force(
                        self.run, lib._ccdyn_generalized_force, handle) != 0:
                    raise ValueError("the CVODE loop rejected generalized_force: "
                                     + self.message())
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
        for callback in (self.actuation, self.loads, self.generalized_force):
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
    stats = {name: (v if name in ("last_step", "t_reached") else int(v))
             for name, v in zip(STAT_NAMES, buf.tolist())}
    return stats


def dynamics_calls(lib, ffi, run):
    return stats(lib, ffi, run)["dynamics_calls"]
