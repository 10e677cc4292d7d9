"""The fixed-rate stepper's C calls (simulation/stepper.py, whose Stepper they take as
`self`): one robot's step (ccdyn_cvode_step_one), a batch's (ccdyn_cvode_step_batch, on
threads), and why a run stopped (its status and message)."""
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..core.layout import EXT_SIZE
from .results import RUN_BAD_ARGUMENT, RUN_EVENT, RUN_OK
from .solvers import compiled as _compiled
from .solvers.handle import describe as _describe


def step_one(self, actuation):
    """step() of one running robot without a tip wrench, in one C call
    (ccdyn_cvode_step_one, which also writes the paper-chart rows of a paper-chart
    robot's state): the same checks and the same numbers as the batch's path, without
    its NumPy calls (each a few microseconds, most of a step's Python side)."""
    n_act = self.n_act
    if not (type(actuation) is np.ndarray and actuation.dtype == np.float64
            and actuation.shape == (n_act,)):
        actuation = np.asarray(actuation, dtype=float)
        if actuation.shape != (n_act,):
            raise ValueError(f"step: actuation must have shape ({n_act},), got "
                             f"{actuation.shape}")
    self._tau[0] = self.robot._actuation(actuation) if self._mapped else actuation
    count = self._count + 1
    status = self._lib.ccdyn_cvode_step_one(self._run_ptrs[0], count * self.dt,
                                            self._p_tau, self._p_y, self._p_rows)
    if status == RUN_OK:
        self._count = count
        self._steps[0] = count
        if self._convert:
            rows = self._paper
            self._q, self._qd = rows[:, :self.n], rows[:, self.n:]
            return rows[0, :self.n].copy(), rows[0, self.n:].copy()
        y, n = self._y[0], self.n
        return y[:n].copy(), y[n:].copy()
    if status == RUN_BAD_ARGUMENT and not np.isfinite(self._tau[0]).all():
        raise ValueError("step: actuation must be finite")   # refused, nothing stepped
    self._cstatus[0] = status
    stopped(self, [0])
    self._update_state()
    return self.q, self.qd


def step_batch(self, ext):
    """ccdyn_cvode_step_batch over the B runs (one call, or one per thread on its share):
    the number of runs that stopped."""
    lib, NULL, n = self._lib, self._ffi.NULL, self.n

    def share(bounds):
        start, count = bounds
        return lib.ccdyn_cvode_step_batch(
            self._run_ptrs + start, count, self._p_t_target + start,
            self._p_tau + start * n, self._p_ext + start * EXT_SIZE if ext else NULL,
            self._p_y + start * 2 * n, self._p_cstatus + start)

    if self.threads == 1:
        return share((0, self._B))
    if self._pool is None:
        self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="ccdyn-stepper")
    return sum(self._pool.map(share, self._shares))


def stopped(self, rows):
    """The status (1: an edge of the valid region, -1: a failure) and message of the runs
    `rows` that stopped in the last C call, and the time each stopped at."""
    ffi, lib = self._ffi, self._lib
    for b in rows:
        run = self._runs[b]
        status = int(self._cstatus[b])
        detail = run.message()
        error = run.callback_error()
        if status == RUN_EVENT:
            t_end = ffi.new("double *")
            ev, dyn, t_fail = ffi.new("int *"), ffi.new("int *"), ffi.new("double *")
            y = np.empty(2 * self.n)
            lib.ccdyn_cvode_stop(run.run, t_end, ffi.from_buffer("double[]", y), ev, dyn,
                                 t_fail)
            self._messages[b] = (f"stopped at t = {t_end[0]:.6g} s at the edge of the "
                                 f"valid region: {self._checked['events'][ev[0]].name}")
            self._status[b] = 1
        else:
            t_end = ffi.new("double *")
            ev, dyn, t_fail = ffi.new("int *"), ffi.new("int *"), ffi.new("double *")
            y = np.empty(2 * self.n)
            lib.ccdyn_cvode_stop(run.run, t_end, ffi.from_buffer("double[]", y), ev, dyn,
                                 t_fail)
            if error is not None:
                why = f"{error[0]} raised {error[1]!r}"
            elif status == _compiled.RUN_DYNAMICS_FAILED:
                why = f"the dynamics failed at t = {t_fail[0]:.6g} s ({_describe(dyn[0])})"
            else:
                why = f"solver failed: {detail}"
            self._messages[b] = (f"{why}; the state is the last accepted step's "
                                 f"(t = {t_end[0]:.6g} s)")
            self._status[b] = -1
        self._stop_time = getattr(self, "_stop_time", {})
        self._stop_time[b] = float(t_end[0])
    self._n_stopped = int(np.count_nonzero(self._status != RUN_OK))
