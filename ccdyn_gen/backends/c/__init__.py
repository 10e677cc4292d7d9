"""The C backend: the generated C kernels and the hand-written recursion (csrc/) compiled into
one library, loaded through cffi, with the thin CPython entry (csrc/ccdyn_python.c) for single
calls. Building and caching are in build.py."""
import math
import threading

import numpy as np

from ...core.conditioning import NEAR_STRAIGHT
from ...core.layout import FD_METHODS, P_CHART
from ..errors import BackendUnavailable, raise_for as _raise_for
from .build import load_c_library, load_fast_extension  # noqa: F401


class CBackend:
    """Calls the generated C library; loops over the batch in C."""
    name = "c"

    def __init__(self, n_segments):
        self.ffi, self.lib = load_c_library()
        self.n_segments = n_segments
        self.n = self.lib.ccdyn_n_dof(n_segments)
        self.work_size = self.lib.ccdyn_work_size(n_segments)
        self.param_size = self.lib.ccdyn_param_size(n_segments)
        if self.n != 3 * n_segments or self.work_size <= 0:
            raise BackendUnavailable("the C library reports unexpected sizes")
        # scratch per thread: the C calls release the GIL, so threads may call concurrently
        self._local = threading.local()

    def _work(self):
        try:
            return self._local.work
        except AttributeError:
            buffer = np.empty(self.work_size)
            self._local.work = (buffer, self.ffi.from_buffer("double[]", buffer))
            return self._local.work

    def _run(self, func, what, out, *head_and_arrays):
        ptr = self.ffi.from_buffer
        args = [a if type(a) is int else ptr("double[]", a) for a in head_and_arrays]
        status = func(*args, self._work()[1], ptr("double[]", out))
        if status != 0:
            _raise_for(status, what)
        return out

    def _states_call(self, name, what, q, qd, qdd, p, ext=None):
        """(q, qd, qdd[, ext]) -> (..., n): the shape of the generalized-force functions;
        ext (..., 15) selects the ccdyn_*_ext entry point."""
        out = np.empty(q.shape)
        ptr = self.ffi.from_buffer
        head = (self.n_segments, math.prod(q.shape[:-1]), ptr("double[]", q),
                ptr("double[]", qd), ptr("double[]", qdd))
        if ext is None:
            status = getattr(self.lib, name)(*head, ptr("double[]", p), self._work()[1],
                                             ptr("double[]", out))
        else:
            status = getattr(self.lib, name + "_ext")(*head, ptr("double[]", ext),
                                                      ptr("double[]", p), self._work()[1],
                                                      ptr("double[]", out))
        if status != 0:
            _raise_for(status, what)
        return out

    def generalized_forces(self, q, qd, qdd, p, ext=None):
        return self._states_call("ccdyn_generalized_forces", "generalized forces", q, qd, qdd,
                                 p, ext)

    def load_terms(self, q, qd, qdd, p, ext=None):
        if ext is None:
            out = np.empty(q.shape[:-1] + (5, self.n))
            return self._run(self.lib.ccdyn_load_terms, "load terms", out, self.n_segments,
                             math.prod(q.shape[:-1]), q, qd, qdd, p)
        out = np.empty(q.shape[:-1] + (6, self.n))
        return self._run(self.lib.ccdyn_load_terms_ext, "load terms", out, self.n_segments,
                         math.prod(q.shape[:-1]), q, qd, qdd, ext, p)

    def mass_matrix(self, q, p):
        out = np.empty(q.shape + (self.n,))
        ptr = self.ffi.from_buffer
        status = self.lib.ccdyn_mass_matrix(self.n_segments, math.prod(q.shape[:-1]),
                                            ptr("double[]", q), ptr("double[]", p),
                                            self._work()[1], ptr("double[]", out))
        if status != 0:
            _raise_for(status, "mass matrix")
        return out

    def actuator_jacobian(self, q, p):
        out = np.empty(q.shape + (self.n,))
        ptr = self.ffi.from_buffer
        status = self.lib.ccdyn_actuator_jacobian(self.n_segments, math.prod(q.shape[:-1]),
                                                  ptr("double[]", q), ptr("double[]", p),
                                                  ptr("double[]", out))
        if status != 0:
            _raise_for(status, "actuator Jacobian")
        return out

    def inverse_dynamics(self, q, qd, qdd, p, ext=None):
        return self._states_call("ccdyn_inverse_dynamics", "inverse dynamics", q, qd, qdd, p,
                                 ext)

    def forward_dynamics(self, q, qd, tau, p, method, ext=None):
        out = np.empty(q.shape)
        ptr = self.ffi.from_buffer
        head = (self.n_segments, math.prod(q.shape[:-1]), FD_METHODS[method],
                ptr("double[]", q), ptr("double[]", qd), ptr("double[]", tau))
        tail = (ptr("double[]", p), self._work()[1], ptr("double[]", out))
        if ext is None:
            status = self.lib.ccdyn_forward_dynamics(*head, *tail)
        else:
            status = self.lib.ccdyn_forward_dynamics_ext(*head, ptr("double[]", ext), *tail)
        if status != 0:
            _raise_for(status, "forward dynamics")
        return out

    def energy(self, q, qd, p):
        out = np.empty(q.shape[:-1] + (2,))
        return self._run(self.lib.ccdyn_energy, "energy", out, self.n_segments, math.prod(q.shape[:-1]),
                         q, qd, p)

    # ---- analytic derivatives: stacked (..., 3, n, n), ccdyn_derivatives.h ----
    def _derivatives_work(self):
        try:
            return self._local.derivatives_work
        except AttributeError:
            buffer = np.empty(self.lib.ccdyn_derivatives_work_size(self.n_segments))
            self._local.derivatives_work = (buffer, self.ffi.from_buffer("double[]", buffer))
            return self._local.derivatives_work

    def _derivatives_call(self, forward, what, q, a, b, p, ext, wrench):
        """(..., 3, n, n) (and (..., n, 6), the derivatives by the tip wrench, if wrench) from
        the _ext entry points of ccdyn_derivatives.h; ext None or (..., 15)."""
        out = np.empty(q.shape[:-1] + (3, self.n, self.n))
        dw = np.empty(q.shape[:-1] + (self.n, 6)) if wrench else None
        ptr, null = self.ffi.from_buffer, self.ffi.NULL
        head = (self.n_segments, math.prod(q.shape[:-1]), ptr("double[]", q),
                ptr("double[]", a), ptr("double[]", b),
                null if ext is None else ptr("double[]", ext), ptr("double[]", p),
                self._derivatives_work()[1], ptr("double[]", out))
        tail = null if dw is None else ptr("double[]", dw)
        if forward:
            status = self.lib.ccdyn_forward_dynamics_derivatives_ext(*head, null, tail)
        else:
            status = self.lib.ccdyn_inverse_dynamics_derivatives_ext(*head, tail)
        if status != 0:
            _raise_for(status, what)
        return (out, dw) if wrench else out

    def inverse_dynamics_derivatives(self, q, qd, qdd, p, ext=None, wrench=False):
        return self._derivatives_call(False, "inverse dynamics derivatives", q, qd, qdd, p,
                                      ext, wrench)

    def forward_dynamics_derivatives(self, q, qd, tau, p, ext=None, wrench=False):
        return self._derivatives_call(True, "forward dynamics derivatives", q, qd, tau, p,
                                      ext, wrench)

    _FLOAT64 = np.dtype(np.float64)

    def derivatives_if_good(self, forward, q, a, b, p):
        """The fast path of Robot's derivative methods for one good state: (3, n, n), or None
        for anything else (other types, shapes, batches) and on any C error, after which the
        Robot method validates the input and reports as usual. forward: 0 inverse, 1 forward
        dynamics derivatives; the forward ones also decline paper-chart states with a theta
        below NEAR_STRAIGHT, where Robot checks H's conditioning (as for forward_dynamics)."""
        n = self.n
        for x in (q, a, b):
            if (type(x) is not np.ndarray or x.dtype is not self._FLOAT64 or x.shape != (n,)
                    or x.strides != (8,)):
                return None
        if forward and p[P_CHART] == 0.0 and min(q.tolist()[0::3]) < NEAR_STRAIGHT:
            return None   # paper chart near straight: the Robot method checks the conditioning
        cached = getattr(self._local, "derivatives_p", None)
        if cached is None or cached[0] is not p:
            cached = self._local.derivatives_p = (p, self.ffi.from_buffer("double[]", p))
        out = np.empty((3, n, n))
        ptr = self.ffi.from_buffer
        args = (self.n_segments, 1, ptr("double[]", q), ptr("double[]", a), ptr("double[]", b),
                cached[1], self._derivatives_work()[1], ptr("double[]", out))
        status = (self.lib.ccdyn_forward_dynamics_derivatives(*args, self.ffi.NULL) if forward
                  else self.lib.ccdyn_inverse_dynamics_derivatives(*args))
        return out if status == 0 else None

    # ---- geometry and the state-space form ----
    # The stations' poses and Jacobians, and the generalized force of wrenches at stations,
    # come from csrc/ccdyn_kinematics.c; the payload's position from the generated NumPy
    # kernels (the same derivation), and the state-space form is an assembly of the
    # derivatives above.
    def _stations_work(self):
        try:
            return self._local.stations_work
        except AttributeError:
            buffer = np.empty(self.lib.ccdyn_stations_work_size(self.n_segments))
            self._local.stations_work = (buffer, self.ffi.from_buffer("double[]", buffer))
            return self._local.stations_work

    def _station_arrays(self, index, x):
        index = np.ascontiguousarray(index, dtype=np.intc)
        x = np.ascontiguousarray(x, dtype=float)
        return index, x, len(index)

    def stations(self, q, p, index, x, with_jacobian=False):
        """Positions (..., m, 3), rotations (..., m, 3, 3) and, with_jacobian, the geometric
        Jacobians (..., m, 6, n) of the stations (segment index[k], slice x[k]) from
        ccdyn_stations."""
        q = np.ascontiguousarray(q, dtype=float)
        index, x, m = self._station_arrays(index, x)
        shape = q.shape[:-1]
        positions = np.empty(shape + (m, 3))
        rotations = np.empty(shape + (m, 3, 3))
        jacobians = np.empty(shape + (m, 6, self.n)) if with_jacobian else None
        ptr = self.ffi.from_buffer
        status = self.lib.ccdyn_stations(
            self.n_segments, math.prod(shape), m, ptr("double[]", q), ptr("int[]", index),
            ptr("double[]", x), ptr("double[]", p), ptr("double[]", positions),
            ptr("double[]", rotations),
            self.ffi.NULL if jacobians is None else ptr("double[]", jacobians),
            self._stations_work()[1])
        if status != 0:
            _raise_for(status, "station poses")
        return (positions, rotations, jacobians) if with_jacobian else (positions, rotations)

    def station_forces(self, q, p, index, x, wrench, body=None):
        """sum_k J(s_k)^T [F_k; M_k] (..., n) of the wrenches (..., m, 6) at the stations
        (index, x), world frame or, where body[k], the station's frame (ccdyn_station_forces)."""
        q = np.ascontiguousarray(q, dtype=float)
        index, x, m = self._station_arrays(index, x)
        shape = q.shape[:-1]
        wrench = np.ascontiguousarray(np.broadcast_to(wrench, shape + (m, 6)), dtype=float)
        body = None if body is None else np.ascontiguousarray(body, dtype=np.intc)
        out = np.empty(q.shape)
        ptr = self.ffi.from_buffer
        status = self.lib.ccdyn_station_forces(
            self.n_segments, math.prod(shape), m, ptr("double[]", q), ptr("int[]", index),
            ptr("double[]", x), ptr("double[]", wrench),
            self.ffi.NULL if body is None else ptr("int[]", body), ptr("double[]", p),
            ptr("double[]", out), self._stations_work()[1])
        if status != 0:
            _raise_for(status, "station forces")
        return out

    def payload_position(self, q, p):
        from ..numpy import recursion
        return recursion.payload_position(q, p)

    @staticmethod
    def linearization(dqdd_dq, dqdd_dqd, dqdd_dtau):
        from ..numpy.derivatives import linearization
        return linearization(dqdd_dq, dqdd_dqd, dqdd_dtau)
