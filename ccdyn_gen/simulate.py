"""Time integration of the forward dynamics, the paper's three simulation cases, trajectories.

    from ccdyn_gen import paper_case
    from ccdyn_gen.simulate import simulate
    robot, q0, qd0, tau = paper_case("out-of-plane")
    traj = simulate(robot, q0, qd0, 2.0, actuation=tau)
    traj.save("out.npz")

The state y = [q, qd] is integrated with ``qdd = robot.forward_dynamics(q, qd, tau_act)``
by ``scipy.integrate.solve_ivp`` (RK45, DOP853, Radau, BDF, LSODA, ...), sampled on
``t_eval``. Terminal ``solve_ivp`` events stop the run at the edge of the valid region
(theta_i -> 0, r_i -> 0). A failure of the dynamics (a stage outside the valid region, a
non-positive-definite mass matrix) does not raise out of ``solve_ivp``: the right-hand side
records it and returns NaN (a finite value for Radau/BDF), and a terminal event ends the
run, so that the valid part of the trajectory is still returned. The right-hand side also
drives the progress line of long runs.

Default solvers (chosen by measurement, docs/simulation.md): see :data:`DEFAULT_SOLVERS`.
"""
import dataclasses
import json
import math
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import integrate

from .robot import IllConditionedWarning, Robot, SingularityWarning

# ---- the paper's cases (MODEL.md, "The paper's three simulation cases") ---------------------
PAPER_KAPPA = 0.13
PAPER_DURATION = 2.0
PAPER_CASES = {
    "free-fall": dict(phi=-math.pi / 2, tau=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                      frame_interval=0.05,
                      description="zero actuation, released at rest (paper Figs. 4, 5)"),
    "in-plane": dict(phi=math.pi / 2, tau=[-180.0, 0.0, 0.0, -60.0, 0.0, 0.0],
                     frame_interval=0.067,
                     description="in-plane bending, tau_act,ip of Eq. 42 (paper Fig. 6)"),
    "out-of-plane": dict(phi=-math.pi / 2, tau=[0.0, -60.0, 60.0, 0.0, 60.0, -60.0],
                         frame_interval=0.067,
                         description="out-of-plane bending, tau_act,op of Eq. 43 "
                                     "(paper Figs. 6, 7)"),
}


def paper_case(name, **robot_options):
    """(robot, q0, qd0, tau_act) of one of the paper's cases: "free-fall", "in-plane",
    "out-of-plane" (MODEL.md's table). Both segments start at rest with kappa = 0.13 1/m at
    their rest length (theta_i = 0.13 L0, r_i = 1/0.13). robot_options go to Robot.paper
    (backend, mass_model, gravity, ...)."""
    if name not in PAPER_CASES:
        raise ValueError(f"unknown case {name!r}; choose one of {sorted(PAPER_CASES)}")
    case = PAPER_CASES[name]
    robot = Robot.paper(**robot_options)
    if robot.n_segments != 2:
        raise ValueError("the paper's cases are for two segments")
    q0 = robot.state_from_curvature([PAPER_KAPPA] * 2, [case["phi"]] * 2)
    return robot, q0, np.zeros(robot.n_dof), np.array(case["tau"], dtype=float)


# ---- solver defaults ---------------------------------------------------------------------
#: Chosen by measurement (docs/simulation.md, "Choosing the solver"): per backend, the
#: cheapest setting (wall time) that keeps all three paper cases, with both mass models,
#: within 1e-5 (the required 1e-4 with a safety factor of 10) of a DOP853 rtol=1e-12
#: reference, in the metric of :func:`relative_error`. On the C backend the solver's own
#: overhead per step dominates, so LSODA (Adams, few rhs calls per step) wins; on the NumPy
#: backend each rhs call costs ~1 ms, so Radau wins with the fewest calls (its
#: finite-difference Jacobian is one batched call).
DEFAULT_SOLVERS = {"c": dict(method="LSODA", rtol=1e-6, atol=1e-8),
                   "numpy": dict(method="Radau", rtol=1e-4, atol=1e-6)}
DEFAULT_SOLVER = DEFAULT_SOLVERS["c"]
#: The edge of the valid region: stop when theta_i or r_i falls to these values. theta_i ->
#: 0 at a finite length drives r_i = L_i / theta_i and rdot_i ~ 1 / theta_i^2 to infinity;
#: below theta ~ 1e-5 the step size collapses (DOP853 needs ~1e6 rhs calls to go from
#: theta = 1e-5 to 1e-6), so the default stops at 1e-4 (kappa L ~ 1e-4: straight).
THETA_MIN = 1e-4
R_MIN = 1e-6
DEFAULT_OUTPUT_STEP = 1e-3


class SimulationStopped(RuntimeWarning):
    """The simulation stopped before the requested duration (see Trajectory.message)."""


def relative_error(t, q, t_ref, q_ref):
    """Error of a trajectory q(t) against a reference, as used to choose the solver:

        max over coordinates k of  max_t |q_k(t) - q_ref,k(t)| / max_t |q_ref,k(t)|

    (q_ref interpolated linearly onto t when the grids differ; both are normally on the
    same output grid). Coordinates only (theta, r, phi), not velocities.
    """
    q, q_ref = np.asarray(q), np.asarray(q_ref)
    if len(t) != len(t_ref) or not np.allclose(t, t_ref, rtol=0, atol=1e-12):
        q_ref = np.stack([np.interp(t, t_ref, q_ref[:, k]) for k in range(q_ref.shape[1])],
                         axis=1)
    scale = np.max(np.abs(q_ref), axis=0)
    return float(np.max(np.max(np.abs(q - q_ref), axis=0) / scale))


# ---- trajectories --------------------------------------------------------------------------
def robot_description(robot):
    """A JSON-able description of a Robot (what Trajectory.robot holds)."""
    return dict(n_segments=robot.n_segments, backend=robot.backend,
                mass_model=robot.mass_model, gravity=[float(g) for g in robot.gravity],
                base_rotation=robot.base_rotation.tolist(),
                base_position=[float(p) for p in robot.base_position],
                segments=[dataclasses.asdict(seg) for seg in robot.segments])


def robot_from_description(desc, **overrides):
    """Rebuild the Robot that a Trajectory was computed with (backend etc. may be changed)."""
    from .robot import Segment
    options = dict(gravity=desc["gravity"], base_rotation=desc["base_rotation"],
                   base_position=desc["base_position"], mass_model=desc["mass_model"],
                   backend=desc.get("backend", "c"))
    options.update(overrides)
    return Robot([Segment(**s) for s in desc["segments"]], **options)


def column_names(n_segments):
    """The CSV columns: t, theta_1, r_1, phi_1, ..., thetadot_1, ..., tau_1, ..., energy."""
    coords = [f"{c}_{i}" for i in range(1, n_segments + 1) for c in ("theta", "r", "phi")]
    rates = [f"{c}dot_{i}" for i in range(1, n_segments + 1) for c in ("theta", "r", "phi")]
    taus = [f"tau_{k}" for k in range(1, 3 * n_segments + 1)]
    return ["t"] + coords + rates + taus + ["energy"]


_META_FIELDS = ("case", "robot", "n_rhs", "n_calls", "n_steps", "wall_time", "status", "message",
                "solver", "duration", "notes")


@dataclass
class Trajectory:
    """A simulated trajectory sampled at K times.

    t (K,); q, qd, tau (K, 3N): coordinates, rates and actuator forces tau_act(t, q, qd);
    energy (K,): total energy T + V (kinetic, potential separately in .kinetic, .potential).
    Metadata: case (name or None), robot (robot_description dict), n_rhs (number of states
    at which the forward dynamics was evaluated), n_calls (number of calls of the right-hand
    side; smaller than n_rhs when an implicit method evaluates its finite-difference Jacobian
    in one batched call), n_steps (accepted solver steps, counted by an event function,
    which solve_ivp evaluates once per accepted step), wall_time
    (s), status (0: reached the end; 1: stopped at the edge of the valid region; -1: the
    solver or the dynamics failed), message, solver (method and options), duration
    (requested, s), notes (summaries of the warnings the dynamics issued, e.g. an
    ill-conditioned mass matrix near straight).
    """
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    energy: np.ndarray
    kinetic: np.ndarray = None
    potential: np.ndarray = None
    case: str = None
    robot: dict = field(default_factory=dict)
    n_rhs: int = 0
    n_calls: int = 0
    n_steps: int = 0
    wall_time: float = 0.0
    status: int = 0
    message: str = ""
    solver: dict = field(default_factory=dict)
    duration: float = None
    notes: list = field(default_factory=list)

    @property
    def success(self):
        return self.status == 0

    @property
    def n_segments(self):
        return self.q.shape[1] // 3

    @property
    def kappa(self):
        """Curvatures kappa_i = 1 / r_i, shape (K, N)."""
        return 1.0 / self.q[:, 1::3]

    @property
    def real_time_factor(self):
        """Simulated time per wall-clock second (> 1: faster than real time)."""
        span = float(self.t[-1] - self.t[0]) if len(self.t) else 0.0
        return span / self.wall_time if self.wall_time > 0 else math.inf

    def save(self, path):
        """Write .npz (exact, with metadata) or .csv (header row + %.17g floats) by suffix."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".npz":
            meta = {name: getattr(self, name) for name in _META_FIELDS}
            arrays = dict(t=self.t, q=self.q, qd=self.qd, tau=self.tau, energy=self.energy)
            for name in ("kinetic", "potential"):
                if getattr(self, name) is not None:
                    arrays[name] = getattr(self, name)
            np.savez(path, metadata=np.array(json.dumps(meta, default=_json_default)), **arrays)
        elif suffix == ".csv":
            data = np.column_stack([self.t, self.q, self.qd, self.tau, self.energy])
            header = ",".join(column_names(self.n_segments))
            np.savetxt(path, data, delimiter=",", fmt="%.17g", header=header, comments="")
        else:
            raise ValueError(f"unknown trajectory format {path.suffix!r}: use .npz or .csv")
        return path

    @classmethod
    def load(cls, path):
        """Read a trajectory written by :meth:`save` (.npz or .csv)."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["metadata"]))
                arrays = {k: data[k] for k in data.files if k != "metadata"}
            return cls(**arrays, **{k: v for k, v in meta.items() if k in _META_FIELDS})
        if suffix == ".csv":
            with open(path) as fh:
                header = fh.readline().strip().split(",")
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
            n = (len(header) - 2) // 3
            if len(header) != 3 * n + 2 or n % 3 or header != column_names(n // 3):
                raise ValueError(f"{path}: not a ccdyn trajectory CSV (header {header[:4]}...)")
            return cls(t=data[:, 0], q=data[:, 1:1 + n], qd=data[:, 1 + n:1 + 2 * n],
                       tau=data[:, 1 + 2 * n:1 + 3 * n], energy=data[:, -1])
        raise ValueError(f"unknown trajectory format {path.suffix!r}: use .npz or .csv")


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, type):
        return obj.__name__
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


# ---- the integrator ------------------------------------------------------------------------
class _Progress:
    """A cheap one-line progress display on stderr (redrawn at most every 0.2 s)."""

    def __init__(self, enabled, duration, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.duration = duration
        self.start = time.perf_counter()
        self.last = -math.inf
        self.shown = False

    def update(self, t, n_rhs, force=False):
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self.last < 0.2:
            return
        self.last = now
        frac = min(max(t / self.duration, 0.0), 1.0) if self.duration > 0 else 1.0
        bar = "#" * int(20 * frac)
        self.stream.write(f"\r[ccdyn] [{bar:<20}] t = {t:.3f}/{self.duration:g} s "
                          f"({100 * frac:5.1f}%), {n_rhs} rhs calls, {now - self.start:.1f} s")
        self.stream.flush()
        self.shown = True

    def close(self, t, n_rhs):
        if self.enabled:
            self.update(t, n_rhs, force=True)
            if self.shown:
                self.stream.write("\n")
                self.stream.flush()


_FAILURES = (ValueError, np.linalg.LinAlgError, FloatingPointError)


def _actuation_function(actuation, n_dof):
    """Normalise actuation to f(t, q, qd) -> tau (n_dof,); also return a description."""
    if actuation is None:
        zero = np.zeros(n_dof)
        return (lambda t, q, qd: zero), True
    if callable(actuation):
        def f(t, q, qd):
            tau = np.asarray(actuation(t, q, qd), dtype=float)
            if tau.shape != (n_dof,):
                raise ValueError(f"actuation(t, q, qd) must return shape ({n_dof},), "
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


def _summarize_warnings(caught):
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


def simulate(robot, q0, qd0, duration, actuation=None, t_eval=None, progress=None, *,
             method=None, rtol=None, atol=None, dynamics_method="direct",
             theta_min=THETA_MIN, r_min=R_MIN, case=None, **solver_options):
    """Integrate qdd = robot.forward_dynamics(q, qd, tau_act) from (q0, qd0) for `duration` s.

    actuation: None (zero), a constant vector tau_act (length 3N), or a callable
      f(t, q, qd) -> tau_act.
    t_eval: output times (default: every 1 ms from 0 to duration, plus the stop time when the
      run stops early), passed to solve_ivp; the solver's own steps are independent of it
      (solve_ivp interpolates each step's dense output onto it).
    progress: show a progress line on stderr (default: when stderr is a terminal).
    method, rtol, atol: the SciPy solver ("RK45", "DOP853", "Radau", "BDF", "LSODA" or an
      OdeSolver subclass) and its tolerances. Defaults (DEFAULT_SOLVERS), chosen by
      measurement: C backend LSODA rtol 1e-6 atol 1e-8; NumPy backend Radau rtol 1e-4
      atol 1e-6 (finite-difference Jacobian, one batched call per Jacobian). Error metric
      (relative_error): max over coordinates k of max_t |q_k - q_ref,k| / max_t |q_ref,k|
      on the 1 ms output grid, against DOP853 rtol 1e-12 atol 1e-14 (which agrees with
      Radau rtol 1e-11 to 3e-13). Requirement: <= 1e-4 for all three paper cases with both
      mass models over 2 s; chosen with a 10x margin (<= 1e-5). Totals over the six runs
      (C backend, 2-CPU machine; docs/simulation.md has every case):

        method  rtol   atol   max error  rhs evals  wall (C)
        LSODA   1e-6   1e-8   5.0e-6     115k       2.2 s    <- default, C
        LSODA   1e-5   1e-7   3.2e-5     110k       2.0 s
        Radau   1e-4   1e-6   8.3e-6      72k       3.2 s    <- default, NumPy (fewest calls)
        Radau   3e-4   3e-6   3.3e-5      49k       3.1 s
        DOP853  1e-5   1e-7   5.1e-6     144k       3.0 s
        DOP853  1e-4   1e-6   6.4e-5     117k       2.3 s
        RK45    1e-5   1e-7   1.2e-5     143k       3.0 s
        RK23    1e-5   1e-7   1.2e-4     108k       2.8 s    (fails)
        BDF     1e-6   1e-8   8.7e-6     170k      12.6 s

      Explicit methods are held near their stability limit by the extension mode
      (E A / L0 ~ 2e5 N/m), so loosening their tolerances buys little; the NumPy backend's
      ~1 ms per call makes the number of calls what counts there. Other keywords go to
      solve_ivp and the solver (max_step, first_step, vectorized, ...; Radau and BDF default
      to vectorized=True: one batched call per finite-difference Jacobian).
    dynamics_method: forward_dynamics method, "direct" (default) or "paper" (Eq. 40).
    theta_min, r_min: the edge of the valid region (defaults THETA_MIN = 1e-4, R_MIN = 1e-6).
      Terminal events stop the run when any theta_i or r_i falls to these values (theta ->
      0 at finite length sends r and rdot ~ 1/theta^2 to infinity: from theta = 1e-5 to
      1e-6 DOP853 needs ~1e6 rhs calls, hence 1e-4); the trajectory then ends at the event, status 1,
      with a message and a SimulationStopped warning (solve_ivp events: one per theta_i and
      r_i, terminal, direction -1). A ValueError, LinAlgError or FloatingPointError raised
      by the dynamics also stops the run (status -1, the first failure's time and error in
      the message, a SimulationStopped warning) and returns the part computed up to the last
      accepted step before it.
    case: a name stored in the trajectory's metadata.

    Returns a Trajectory (t, q, qd, tau, energy = T + V, and metadata).
    """
    defaults = DEFAULT_SOLVERS.get(robot.backend, DEFAULT_SOLVER)
    if method is None:
        method = defaults["method"]
    same = method == defaults["method"]
    if rtol is None:
        rtol = defaults["rtol"] if same else 1e-6
    if atol is None:
        atol = defaults["atol"] if same else 1e-8
    duration = float(duration)
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be a positive finite number of seconds, got {duration}")
    n = robot.n_dof
    q0 = np.array(q0, dtype=float)
    qd0 = np.array(qd0, dtype=float) if qd0 is not None else np.zeros(n)
    if q0.shape != (n,) or qd0.shape != (n,):
        raise ValueError(f"q0 and qd0 must have shape ({n},); got {q0.shape}, {qd0.shape}")
    robot.forward_dynamics(q0, qd0, np.zeros(n))  # validates q0 (theta, r > 0, finite)
    if np.min(q0[0::3]) <= theta_min or np.min(q0[1::3]) <= r_min:
        raise ValueError(f"q0 is at or beyond the edge of the valid region "
                         f"(theta_i <= {theta_min} or r_i <= {r_min})")
    tau_fn, tau_constant = _actuation_function(actuation, n)
    if t_eval is None:
        steps = max(int(round(duration / DEFAULT_OUTPUT_STEP)), 1)
        t_eval = np.linspace(0.0, duration, steps + 1)
    else:
        t_eval = np.asarray(t_eval, dtype=float)
        if t_eval.ndim != 1 or np.any(np.diff(t_eval) <= 0) or t_eval[0] < 0 \
                or t_eval[-1] > duration * (1 + 1e-12):
            raise ValueError("t_eval must be increasing times within [0, duration]")
    if progress is None:
        progress = bool(getattr(sys.stderr, "isatty", lambda: False)())

    solver_cls = integrate._ivp.ivp.METHODS.get(method, method) if isinstance(method, str) \
        else method
    if isinstance(solver_cls, str):
        raise ValueError(f"unknown method {method!r}")
    implicit = isinstance(solver_cls, type) and issubclass(solver_cls,
                                                           (integrate.Radau, integrate.BDF))
    counter = [0, 0]  # states evaluated, function calls
    failure = []  # [(t, exception)]: the FIRST failure of the dynamics
    ok = [0.0, None]  # the last accepted step that no failure precedes: t, y (None: y0)
    stepping = [0.0, 0]  # largest accepted step time seen by the step event, accepted steps
    bar = _Progress(progress, duration)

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
        if y.ndim == 1 or y.shape[1] > 1:
            counter[1] += 1
            if bar.enabled:
                bar.update(t, counter[0])
        if y.ndim == 2 and y.shape[1] == 1:  # vectorized solver, one state: the 1-D path
            return rhs(t, y[:, 0])[:, None]
        if y.ndim == 2:  # vectorized call (finite-difference Jacobians of implicit methods)
            q, qd = y[:n].T, y[n:].T
            if tau_constant:
                tau = np.broadcast_to(tau_fn(t, q[0], qd[0]), q.shape)
            else:
                tau = np.stack([tau_fn(t, q[k], qd[k]) for k in range(q.shape[0])])
            counter[0] += q.shape[0]
            try:
                qdd = robot.forward_dynamics(np.ascontiguousarray(q), np.ascontiguousarray(qd),
                                             np.ascontiguousarray(tau), method=dynamics_method)
            except _FAILURES as exc:
                failed(t, exc)
                return failure_value(qd.T)
            return np.concatenate([qd.T, qdd.T])
        q, qd = y[:n], y[n:]
        counter[0] += 1
        tau = tau_fn(t, q, qd)  # errors of a user's actuation function propagate
        try:
            qdd = robot.forward_dynamics(q, qd, tau, method=dynamics_method)
        except _FAILURES as exc:
            failed(t, exc)
            return failure_value(qd)
        return np.concatenate([qd, qdd])

    # Terminal events (solve_ivp): the edge of the valid region, one function per theta_i
    # and r_i, positive inside, fired when falling through zero.
    def edge_event(k, threshold):
        def event(t, y):
            return y[k] - threshold
        event.terminal, event.direction = True, -1
        return event

    N = robot.n_segments
    edge_events = [edge_event(3 * i, theta_min) for i in range(N)] \
        + [edge_event(3 * i + 1, r_min) for i in range(N)]
    edge_names = [f"theta_{i + 1} reached {theta_min:g}" for i in range(N)] \
        + [f"r_{i + 1} reached {r_min:g}" for i in range(N)]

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

    options = dict(solver_options)
    if implicit:
        options.setdefault("vectorized", True)
    vectorized = bool(options.get("vectorized", False))
    y0 = np.concatenate([q0, qd0])

    wall0 = time.perf_counter()
    status, message = 0, "reached the end of the requested duration"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IllConditionedWarning)
        warnings.simplefilter("always", SingularityWarning)
        sol = integrate.solve_ivp(rhs, (0.0, max(duration, float(t_eval[-1]))), y0,
                                  method=solver_cls, t_eval=t_eval, dense_output=False,
                                  events=[failure_event] + edge_events,
                                  vectorized=vectorized, rtol=rtol, atol=atol,
                                  **{k: v for k, v in options.items() if k != "vectorized"})
    wall = time.perf_counter() - wall0
    notes = _summarize_warnings(caught)

    t = np.asarray(sol.t, dtype=float)
    y = np.asarray(sol.y, dtype=float).T.reshape(-1, 2 * n)
    if len(t) and t[0] == 0.0:
        y[0] = y0  # the initial state exactly (LSODA's interpolant is not exact at t0)
    if failure:
        # status -1 from the solver (steps rejected down to the minimal step) or the
        # failure event: keep the outputs up to the last accepted step before the failure,
        # and that step's state
        t_fail, err = failure[0]
        status = -1
        message = (f"the dynamics failed at t = {t_fail:.6g} s ({type(err).__name__}: {err}); "
                   f"returning the trajectory up to the last accepted step")
        keep = t <= ok[0]
        t, y = t[keep], y[keep]
        if ok[1] is not None and (not len(t) or t[-1] < ok[0]):
            t, y = np.append(t, ok[0]), np.vstack([y, ok[1]])
    elif sol.status == 1:
        hits = [(float(te[0]), k) for k, te in enumerate(sol.t_events[1:]) if len(te)]
        t_stop, k_stop = min(hits)
        if not len(t) or t[-1] < t_stop:
            t, y = np.append(t, t_stop), np.vstack([y, sol.y_events[k_stop + 1][0]])
        status = 1
        message = (f"stopped at t = {t_stop:.6g} s at the edge of the valid region: "
                   f"{edge_names[k_stop]}")
    elif sol.status != 0:
        status = -1
        message = f"solver failed at t = {(t[-1] if len(t) else 0.0):.6g} s: {sol.message}"
    t_last = t[-1] if len(t) else 0.0
    bar.close(t_last, counter[0])

    # keep only valid, finite states (interpolants may not be trusted past a failure)
    good = np.isfinite(y).all(axis=1) & (y[:, 0:n:3] > 0).all(axis=1) \
        & (y[:, 1:n:3] > 0).all(axis=1)
    if not good.all():
        first_bad = int(np.argmin(good))
        t, y = t[:first_bad], y[:first_bad]
        if status == 0:
            status, message = -1, "non-finite or invalid interpolated state; truncated"
    n_steps = stepping[1]
    q, qd = y[:, :n], y[:, n:]
    tau = np.array([tau_fn(tk, qk, qdk) for tk, qk, qdk in zip(t, q, qd)]).reshape(-1, n)
    if len(t):
        kinetic, potential = robot.energy(q, qd)
    else:
        kinetic = potential = np.empty(0)
    if status != 0:
        warnings.warn(message, SimulationStopped, stacklevel=2)
    for note in notes:
        warnings.warn(note, IllConditionedWarning, stacklevel=2)
    solver_info = dict(method=getattr(solver_cls, "__name__", str(solver_cls)), rtol=rtol,
                       atol=atol, dynamics_method=dynamics_method,
                       **{k: v for k, v in options.items()
                          if isinstance(v, (int, float, str, bool))})
    return Trajectory(t=t, q=q, qd=qd, tau=tau, energy=kinetic + potential, kinetic=kinetic,
                      potential=potential, case=case, robot=robot_description(robot),
                      n_rhs=counter[0], n_calls=counter[1], n_steps=n_steps, wall_time=wall, status=status,
                      message=message, solver=solver_info, duration=duration, notes=notes)


# ---- energy bookkeeping --------------------------------------------------------------------
def actuator_lengths(robot, q):
    """l_ij = theta_i (r_i - R_i cos(2 pi j / 3 - phi_i - pi / 6)) (MODEL.md), shape (..., 3N)."""
    q = np.asarray(q, dtype=float)
    R = np.array([seg.radius for seg in robot.segments])
    theta, r, phi = q[..., 0::3], q[..., 1::3], q[..., 2::3]
    j = np.arange(1, 4)
    lengths = theta[..., None] * (r[..., None] - R[:, None] * np.cos(
        2 * np.pi * j / 3 - phi[..., None] - np.pi / 6))
    return lengths.reshape(q.shape)


def energy_drift(robot, traj, tau_act=None):
    """max_t |E'(t) - E'(0)| with E' = T + V - tau_act . l(q): conserved when the damping is
    zero and tau_act is constant (J_act^T tau_act is then the gradient of tau_act . l)."""
    e = np.asarray(traj.energy, dtype=float)
    if tau_act is not None:
        e = e - actuator_lengths(robot, traj.q) @ np.asarray(tau_act, dtype=float)
    return float(np.max(np.abs(e - e[0]))) if len(e) else 0.0


# ---- the command `ccdyn simulate` ----------------------------------------------------------
def run_case(case, backend="c", duration=2.0, out="out", mass_model="consistent",
             figures=True, animation=False, damping=None, quiet=False):
    """Simulate one of the paper's cases and write out/<case>/: trajectory.npz,
    trajectory.csv and (figures=True) curvature.png, curvature_phi.png, timelapse.png,
    energy.png (animation=True: animation.gif). Prints a summary and returns 0 (an early stop
    at the edge of the valid region is reported in the summary, not as an error).
    damping: override c of every segment (0 turns damping off; the summary then reports the
    energy drift)."""
    from .robot import Segment
    robot, q0, qd0, tau = paper_case(case, backend=backend, mass_model=mass_model)
    if damping is not None:
        robot = robot.with_options(segments=[Segment(**{**dataclasses.asdict(s),
                                                        "damping": float(damping)})
                                             for s in robot.segments])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SimulationStopped)  # reported in the summary
        traj = simulate(robot, q0, qd0, duration, actuation=tau, case=case)
    directory = Path(out) / case
    directory.mkdir(parents=True, exist_ok=True)
    written = [traj.save(directory / "trajectory.npz"), traj.save(directory / "trajectory.csv")]
    if figures:
        from . import plots
        written += plots.case_figures(traj, robot, directory, animate=animation)
    if not quiet:
        print(summary(traj, robot, tau, written))
    return 0


def summary(traj, robot, tau_act, written=()):
    """The text `ccdyn simulate` prints."""
    n = robot.n_segments
    t_end = float(traj.t[-1]) if len(traj.t) else 0.0
    lines = [f"case:          {traj.case}  ({PAPER_CASES.get(traj.case, {}).get('description', '')})",
             f"backend:       {robot.backend}",
             f"mass model:    {robot.mass_model}",
             f"solver:        {traj.solver.get('method')} rtol={traj.solver.get('rtol'):g} "
             f"atol={traj.solver.get('atol'):g}",
             f"simulated:     {t_end:.4g} s of {traj.duration:g} s requested; "
             f"status {traj.status}: {traj.message}",
             f"wall time:     {traj.wall_time:.3f} s  ({traj.n_rhs} rhs evaluations, "
             f"{traj.n_steps} steps)",
             f"real time:     {traj.real_time_factor:.3g} x real time"
             + ("  (faster than real time)" if traj.real_time_factor > 1
                else "  (slower than real time)")]
    if len(traj.t):
        qf = traj.q[-1]
        for i in range(n):
            lines.append(f"final seg {i + 1}:   theta = {qf[3 * i]:.6g} rad, r = {qf[3 * i + 1]:.6g} m"
                         f" (kappa = {1 / qf[3 * i + 1]:.6g} 1/m), phi = {qf[3 * i + 2]:.6g} rad,"
                         f" length = {qf[3 * i] * qf[3 * i + 1]:.6g} m")
        lines.append(f"final speed:   |qdot| = {np.linalg.norm(traj.qd[-1]):.3g}")
        lines.append(f"energy T+V:    start {traj.energy[0]:.6g} J, end {traj.energy[-1]:.6g} J"
                     f" (change {traj.energy[-1] - traj.energy[0]:+.4g} J)")
        if np.any(tau_act):
            work = float((actuator_lengths(robot, traj.q[-1]) - actuator_lengths(robot, traj.q[0]))
                         @ np.asarray(tau_act, dtype=float))
            lines.append(f"actuator work: tau_act . (l(end) - l(0)) = {work:.6g} J")
        if all(seg.damping == 0 for seg in robot.segments):
            drift = energy_drift(robot, traj, tau_act)
            scale = max(float(np.max(np.abs(traj.kinetic))), 1e-300) \
                if traj.kinetic is not None else 1.0
            what = "T + V" if not np.any(tau_act) else "T + V - tau_act . l(q)"
            lines.append(f"energy error:  damping off: max |E - E(0)| = {drift:.3g} J "
                         f"({drift / scale:.3g} of max T), E = {what}")
        else:
            lines.append("energy:        damped (c > 0): T + V is not conserved")
    for note in traj.notes or ():
        lines.append(f"note:          {note}")
    if written:
        lines.append("wrote:         " + "\n               ".join(str(p) for p in written))
    return "\n".join(lines)
