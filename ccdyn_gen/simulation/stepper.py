"""A fixed-rate stepper: the compiled loop advanced dt at a time with its integrator's state
kept between the steps, for closing a loop around the robot (controllers, environments).

    stepper = robot.stepper(0.001)                 # or Stepper(robot, 0.001)
    stepper.reset(q0, qd0)                         # t = 0
    for k in range(200):
        q, qd = stepper.step(tau)                  # advances exactly dt, tau held over it
    stepper.t, stepper.status, stepper.stats       # 0.2, 0, the integrator's counters

One run handle of the compiled loop per robot, made at reset and never remade by a step
(csrc/ccdyn_cvode.h, "The stepper"): each step sets the new input
(ccdyn_cvode_set_actuation), moves the integrator's stop time to t + dt
(ccdyn_cvode_set_stop_time: no step straddles a jump of the input, the zero-order hold is
exact) and advances to it; a batch of B robots steps in one C call
(ccdyn_cvode_step_batch), or in one call per thread on contiguous shares of the batch
(threads: each run owns its integrator, and cffi releases the GIL in the call); one robot
steps through ccdyn_cvode_step_one (stepper_calls.py has the calls). At a jump of the
input the ESDIRK (a one-step method) evaluates the right-hand side again at the current
state, predicts its stages afresh and keeps its step size; CVODE's Adams and
BDF continue without a restart (their history still holds the derivative before the jump;
the local error test cuts the step where that matters): tests/test_stepper.py checks both
against simulate with the equivalent actuation function.

The method, tolerances, chart, events (the edges of the valid region) and loads along the
backbone are simulate's for the same robot and options (the plan of simulate.py, the policy
of solvers/policy.py: the stiff default for a stiff robot). A robot whose sections have
several arcs, or that has tendons, is stepped as its chain of arcs (as simulate integrates
it): the state is per arc (robot.arc_chain's coordinates), the actuation per section (or the
tendon tensions). A paper-chart robot is integrated in the bending chart (simulate's
default): its returned state is in the paper chart, NaN at a state with a straight segment.
"""
import math
import numbers
import os

import numpy as np

from ..core.layout import EXT_SIZE
from .arcs import arc_chain
from .loads import compiled_station_loads, without_contact
from .plan import THETA_MIN, R_MIN, _Plan
from .results import RUN_EVENT, RUN_OK, edge_events  # noqa: F401
from .solvers import compiled as _compiled, esdirk as _esdirk
from .solvers.handle import Run as _Run, stats as _stats
from . import stepper_calls as _calls
from .stepper_rows import _paper_one, paper_rows  # noqa: F401  (the states a step returns)


class StepperStopped(RuntimeError):
    """step() on a robot whose run stopped (an edge of the valid region, a failure): reset it
    first. The message says why it stopped."""


class Stepper:
    """A fixed-rate stepper of one robot (batch=None) or of B copies of it (batch=B).

    robot: a Robot (C backend). dt: the step (s), finite and > 0. method: the compiled loop's
    "adams", "bdf", "esdirk3" or "esdirk4", or None for simulate's choice (the stiff default
    for a stiff robot). batch: None for one robot (states (n,), actuation (n_act,)), or B >= 1 (states
    (B, n), actuation (B, n_act); each robot its own run, all stepped by one C call).
    threads (a batch only): the threads that step it, each a contiguous share of the B robots
    in one C call; None: as many as CPUs, at most one per robot (1: the calling thread only).
    The results do not depend on it.
    rtol, atol, jacobian, dynamics_method, chart, theta_min, r_min and the integrator's own
    options (max_step, first_step, max_order, linear_solver, nonlinear, max_steps: the steps
    of a run from its reset on): as simulate takes them.

    Attributes: n (coordinates), n_act (actuator forces or tendon tensions), dt, batch, t
    (float; (B,) with a batch), q and qd (copies of the current state), status (0 running, 1
    stopped at an edge of the valid region, -1 failed; (B,) ints with a batch), message (or
    a list), stats (the integrator's counters, a dict; a list of dicts with a batch), method,
    rtol, jacobian, threads.
    """

    def __init__(self, robot, dt, method=None, batch=None, *, rtol=None, atol=None,
                 jacobian=None, dynamics_method="direct", chart=None, theta_min=THETA_MIN,
                 r_min=R_MIN, threads=None, **integrator_options):
        if isinstance(dt, (bool, np.bool_)) or not isinstance(dt, numbers.Real):
            raise TypeError(f"dt must be a number of seconds, got {type(dt).__name__} {dt!r}")
        self.dt = float(dt)
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
        if batch is not None:
            if isinstance(batch, (bool, np.bool_)) or not isinstance(batch, numbers.Integral):
                raise TypeError(f"batch must be None or an integer >= 1, got {batch!r}")
            if batch < 1:
                raise ValueError(f"batch must be None or an integer >= 1, got {batch}")
        self.batch = None if batch is None else int(batch)
        self._B = 1 if batch is None else int(batch)
        if threads is not None and (isinstance(threads, (bool, np.bool_))
                                    or not isinstance(threads, numbers.Integral)):
            raise TypeError(f"threads must be None or an integer >= 1, got {threads!r}")
        if threads is not None and threads < 1:
            raise ValueError(f"threads must be None or an integer >= 1, got {threads}")
        self.threads = min(int(threads) if threads is not None else (os.cpu_count() or 1),
                           self._B)
        self._pool = None
        if getattr(robot, "backend", "c") != "c":
            raise ValueError(f"the stepper runs the compiled loop: it needs a robot on the C "
                             f"backend, got backend={robot.backend!r}")
        self.robot = robot
        self._mapped = getattr(robot, "_arc_map", None) is not None
        self._chain = arc_chain(robot) if self._mapped else robot
        self.n = self._chain.n_dof
        self.n_act = robot.n_actuators if self._mapped else self.n
        zero = np.zeros(self.n)
        plan = _Plan(self._chain, self.dt, None, False, "compiled", method, rtol, atol,
                     dynamics_method, theta_min, r_min, chart, None, integrator_options,
                     jacobian=jacobian, actuation=zero)
        if plan.integrator != "compiled":
            raise _compiled.IntegratorUnavailable("the stepper needs the compiled loop, which "
                                                  "is unavailable (see the warning)")
        self._plan = plan
        loads = plan.loads
        self.method, self.rtol = plan.run_method(zero, loads)
        checked = plan.checked if self.method == plan.method else plan.checked_fallback
        self._checked = checked
        self._along = compiled_station_loads(plan.run_robot, loads.station)
        self.jacobian = _compiled.choose_jacobian(
            checked["jacobian"], zero, without_contact(loads), checked["options"]["nonlinear"],
            self._along.get("generalized_force"))
        _esdirk.check_jacobian(self.method, self.jacobian)
        self._loads = without_contact(loads)
        self._loaded = checked["loaded"]
        self._ffi, self._lib = self._loaded.ffi, self._loaded.lib
        self._convert = plan.run_robot is not self._chain   # paper chart <-> bending
        B, n = self._B, self.n
        self._runs = [None] * B
        self._run_ptrs = self._ffi.new("ccdyn_cvode *[]", B)
        self._steps = np.zeros(B, dtype=np.int64)
        self._status = np.zeros(B, dtype=np.intc)    # 0, 1 (an edge), -1 (a failure)
        self._cstatus = np.zeros(B, dtype=np.intc)   # the C runs' (CCDYN_RUN_*)
        self._messages = ["not reset"] * B
        self._y = np.full((B, 2 * n), np.nan)
        self._update_state()
        self._tau = np.zeros((B, n))
        self._ext = np.zeros((B, EXT_SIZE))
        self._ext_set = False
        self._reset_done = False
        self._n_stopped = 0
        self._next = np.zeros(B, dtype=np.int64)
        self._t_target = np.zeros(B)
        ptr = self._ffi.from_buffer   # the buffers stay: their pointers once
        self._p_t_target, self._p_tau = ptr("double[]", self._t_target), ptr("double[]",
                                                                            self._tau)
        self._p_ext, self._p_y = ptr("double[]", self._ext), ptr("double[]", self._y)
        self._p_cstatus = ptr("int[]", self._cstatus)
        self._count = 0   # self._steps[0] as an int (step_one's path)
        self._paper = np.full((1, 2 * n), np.nan)   # step_one's paper-chart rows
        self._p_rows = ptr("double[]", self._paper) if self._convert else self._ffi.NULL
        bounds = np.linspace(0, B, self.threads + 1).astype(int)
        self._shares = [(int(a), int(b - a)) for a, b in zip(bounds[:-1], bounds[1:])]

    # ---- state -------------------------------------------------------------------------------
    def reset(self, q, qd=None, index=None):
        """Start again at t = 0 from (q, qd) ((n,) each, or (B, n) with a batch; qd None: at
        rest), with zero actuation until the first step: a new run handle per robot.
        index (a batch only): reset only these robots (an int or a sequence; q, qd then
        (len, n) or (n,)), the others go on. Returns (q, qd) (copies)."""
        B, n = self._B, self.n
        rows = self._rows(index)
        q = np.asarray(q, dtype=float) if not isinstance(q, np.ndarray) else q
        shape = (len(rows), n) if self.batch is not None else (n,)
        q = np.broadcast_to(np.asarray(q, dtype=float), shape) if np.ndim(q) == 1 and \
            self.batch is not None else np.asarray(q, dtype=float)
        qd = np.zeros(shape) if qd is None else np.asarray(qd, dtype=float)
        if self.batch is not None and qd.ndim == 1:
            qd = np.broadcast_to(qd, shape)
        if q.shape != shape or qd.shape != shape:
            raise ValueError(f"reset: q and qd must have shape {shape}; got {q.shape}, "
                             f"{qd.shape}")
        q2, qd2 = q.reshape(-1, n), qd.reshape(-1, n)
        states = [self._plan.check_state(q2[k], qd2[k],
                                         f"[{rows[k]}]" if self.batch is not None else "")
                  for k in range(len(rows))]
        for k, b in enumerate(rows):
            u, ud = self._plan._to_run_chart(*states[k])
            y0 = np.ascontiguousarray(np.concatenate([u, ud]), dtype=float)
            self._close_one(b)
            self._runs[b] = self._new_run(y0)
            self._run_ptrs[b] = self._runs[b].run
            self._steps[b] = 0
            self._count = 0
            self._status[b] = RUN_OK
            self._messages[b] = "running"
            self._y[b] = y0
            self._tau[b] = 0.0
            self._ext[b] = 0.0
        self._reset_done = all(run is not None for run in self._runs)
        self._n_stopped = int(np.count_nonzero(self._status != RUN_OK))
        self._update_state()
        return self.q, self.qd

    def _new_run(self, y0):
        checked = self._checked
        return _Run(self._loaded, self._plan.run_robot, y0, self.dt, np.zeros(self.n),
                    self._loads, self.jacobian, method=self.method, rtol=checked["rtol"],
                    atol=checked["atol"], entries=checked["entries"], events=checked["events"],
                    dynamics_method=checked["dynamics_method"], **self._along)

    def _rows(self, index):
        if index is None:
            return list(range(self._B))
        if self.batch is None:
            raise ValueError("reset: index is only for a batched stepper (batch=B)")
        rows = np.atleast_1d(np.asarray(index))
        if rows.ndim != 1 or (rows.size and rows.dtype.kind not in "iu"):
            raise TypeError(f"reset: index must be an integer or a 1-d sequence of integers, "
                            f"got {index!r}")
        if rows.size and (rows.min() < 0 or rows.max() >= self._B):
            raise ValueError(f"reset: index must lie in [0, {self._B - 1}], got {index!r}")
        return [int(b) for b in rows]

    def step(self, actuation, loads=None):
        """Advance exactly dt with actuation held constant over the step (zero-order hold):
        (n_act,) actuator forces (or tendon tensions, >= 0), (B, n_act) with a batch (or
        (n_act,) for all). loads: None (no tip wrench), or a tip wrench [force (N), moment
        (N m)] in the world frame held over the step, (6,) or (B, 6). Returns (q, qd)
        (copies) at the new time. A robot whose run stops in the step (an edge of the valid
        region: status 1; a failure: status -1, both with the message) returns its state
        where it stopped; stepping it again raises StepperStopped (reset it first). With a
        batch the other robots go on (their status stays 0)."""
        if self.batch is None and loads is None and not self._ext_set and self._reset_done \
                and not self._n_stopped:
            return self._step_one(actuation)
        if not self._reset_done:
            raise StepperStopped("step: call reset(q, qd) first")
        stopped = None
        if self._n_stopped:
            stopped = self._status != RUN_OK
            if self.batch is None or stopped.all():
                b = int(np.argmax(stopped))
                raise StepperStopped(f"step: the run stopped at t = {self._t_of(b):.6g} s "
                                     f"({self._messages[b]}); reset it first")
        self._set_actuation(actuation)
        ext = self._set_loads(loads)
        np.add(self._steps, 1, out=self._next)
        np.multiply(self._next, self.dt, out=self._t_target)
        failed = self._step_batch(ext)
        if failed == 0:
            self._steps += 1
        else:
            running = self._cstatus == RUN_OK
            self._steps[running] += 1
            new = ~running if stopped is None else ~running & ~stopped
            self._stopped(np.flatnonzero(new))
        self._count = int(self._steps[0])
        self._update_state()
        return self.q, self.qd

    def _step_one(self, actuation):
        return _calls.step_one(self, actuation)

    def _step_batch(self, ext):
        return _calls.step_batch(self, ext)

    def _set_actuation(self, actuation):
        B, n = self._B, self.n
        value = np.asarray(actuation, dtype=float) if not (
            isinstance(actuation, np.ndarray) and actuation.dtype == float) else actuation
        expect = (self.n_act,) if self.batch is None else (B, self.n_act)
        if value.shape != expect and not (self.batch is not None
                                          and value.shape == (self.n_act,)):
            raise ValueError(f"step: actuation must have shape {expect}"
                             + (f" or ({self.n_act},)" if self.batch is not None else "")
                             + f", got {value.shape}")
        if not math.isfinite(float(np.add.reduce(value, axis=None))) \
                and not np.isfinite(value).all():   # the sum: one pass where all is well
            raise ValueError("step: actuation must be finite")
        if self._mapped:   # per section or tendon tensions -> per arc (checks T >= 0)
            value = self.robot._actuation(value)
        self._tau[:] = value

    def _set_loads(self, loads):
        if loads is None:
            if not self._ext_set:
                return False
            self._ext[:, 9:15] = 0.0
            return True
        wrench = np.asarray(loads, dtype=float)
        if wrench.shape != (6,) and wrench.shape != (self._B, 6) or (
                self.batch is None and wrench.shape != (6,)):
            expect = "(6,)" if self.batch is None else f"(6,) or ({self._B}, 6)"
            raise ValueError(f"step: loads (the tip wrench [force, moment]) must have shape "
                             f"{expect}, got {wrench.shape}")
        if not np.isfinite(wrench).all():
            raise ValueError("step: loads (the tip wrench) must be finite")
        self._ext[:, 9:15] = wrench
        self._ext_set = True
        return True

    def _stopped(self, rows):
        _calls.stopped(self, rows)

    def _t_of(self, b):
        if self._status[b] != RUN_OK and b in getattr(self, "_stop_time", {}):
            return self._stop_time[b]
        return float(self._steps[b] * self.dt)

    def _update_state(self):
        """self._q, self._qd (B, n) from the runs' states self._y, in the robot's chart."""
        n = self.n
        u, ud = self._y[:, :n], self._y[:, n:]
        if not self._convert:
            self._q, self._qd = u, ud
        elif self._B == 1:
            self._q, self._qd = _paper_one(self._y[0].tolist(), n)
        else:
            self._q, self._qd = paper_rows(u, ud)

    # ---- read-outs ---------------------------------------------------------------------------
    @property
    def q(self):
        """The current coordinates (a copy), (n,) or (B, n)."""
        return (self._q[0] if self.batch is None else self._q).copy()

    @property
    def qd(self):
        """The current rates (a copy), (n,) or (B, n)."""
        return (self._qd[0] if self.batch is None else self._qd).copy()

    @property
    def t(self):
        t = np.array([self._t_of(b) for b in range(self._B)])
        return float(t[0]) if self.batch is None else t

    @property
    def status(self):
        status = self._status.astype(int)
        return int(status[0]) if self.batch is None else status

    @property
    def message(self):
        return self._messages[0] if self.batch is None else list(self._messages)

    @property
    def stats(self):
        out = [(_stats(self._lib, self._ffi, run.run) if run is not None else None)
               for run in self._runs]
        return out[0] if self.batch is None else out

    def close(self):
        """Free the run handles (reset makes new ones)."""
        for b in range(self._B):
            self._close_one(b)
        self._reset_done = False
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def _close_one(self, b):
        run = self._runs[b]
        if run is not None:
            run.close()
            self._runs[b] = None
            self._run_ptrs[b] = self._ffi.NULL

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass
