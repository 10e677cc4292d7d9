"""What a simulation run returns before it becomes a Trajectory, and the terminal events at the
edge of a chart's valid region; shared by the compiled loop (cvode.py) and solve_ivp (ivp.py)."""
import functools
from dataclasses import dataclass, field

import numpy as np


class SimulationStopped(RuntimeWarning):
    """The simulation stopped before the requested duration (see Trajectory.message)."""


class IntegratorFallbackWarning(RuntimeWarning):
    """The compiled CVODE loop is unavailable; simulate used solve_ivp instead."""

#: run statuses of the compiled loop (CCDYN_RUN_* in ccdyn_cvode.h)
RUN_OK, RUN_EVENT, RUN_DYNAMICS_FAILED, RUN_SOLVER_FAILED, RUN_ACTUATION_FAILED, \
    RUN_BAD_ARGUMENT, RUN_LOADS_FAILED, RUN_INTERRUPTED = 0, 1, -1, -2, -3, -4, -5, -6
RUN_GENERALIZED_FORCE_FAILED = -7


class CallableReturnError(ValueError):
    """A user's callable returned a value of the wrong shape: bad input, raised out of simulate
    (also from a batch), unlike an exception the callable raises (CallableError)."""


def bad_return(error):
    """Mark `error` (raised checking what a user's callable returned) as bad input, and return
    it."""
    error.callable_return = True
    return error


def is_bad_return(error):
    """Whether `error` is about what a user's callable returned (bad input, raised out of
    simulate) rather than an exception the callable raised (the run's status)."""
    return isinstance(error, CallableReturnError) or getattr(error, "callable_return", False)


class CallableError(Exception):
    """A user's callable (name: "actuation", "tip_wrench", "base_motion") raised `error`
    inside a run; the solve_ivp path turns it into the run's status (as the compiled loop
    does), never out of simulate."""

    def __init__(self, name, error):
        super().__init__(f"{name}: {type(error).__name__}: {error}")
        self.name, self.error = name, error


def callable_failure(name, error, t):
    """The message of a run ended by an exception of the user's callable `name` ("actuation",
    "tip_wrench", "base_motion") at time t."""
    return (f"the {name} callable raised {type(error).__name__} at t = {t:.6g} s: {error}")


@dataclass(frozen=True)
class Event:
    """A terminal event: the run stops where y[index] falls through threshold."""
    index: int
    threshold: float
    name: str


def edge_events(robot, chart=None, theta_min=1e-4, r_min=1e-6, length_margin=1e-6):
    """The terminal events at the edge of the valid region of the robot's chart.

    chart "paper" (theta, r, phi): theta_i falls to theta_min or r_i to r_min;
    chart "bending" (tx, ty, L): L_i falls to length_margin * L0_i."""
    chart = chart or getattr(robot, "coordinates", "paper")
    lengths = tuple(seg.rest_length for seg in robot.segments) if chart == "bending" else ()
    return list(_edge_events(chart, robot.n_segments, theta_min, r_min, length_margin, lengths))


@functools.lru_cache(maxsize=256)
def _edge_events(chart, N, theta_min, r_min, length_margin, rest_lengths):
    """edge_events' (frozen) events as a tuple, made once per chart, sizes and thresholds
    (formatting their names was a tenth of a run's Python at 12 arcs)."""
    if chart == "paper":
        return tuple([Event(3 * i, float(theta_min), f"theta_{i + 1} reached {theta_min:g}")
                      for i in range(N)]
                     + [Event(3 * i + 1, float(r_min), f"r_{i + 1} reached {r_min:g}")
                        for i in range(N)])
    if chart == "bending":
        return tuple(Event(3 * i + 2, float(length_margin * L0),
                           f"L_{i + 1} reached {length_margin * L0:g} m")
                     for i, L0 in enumerate(rest_lengths))
    raise ValueError(f"chart must be 'paper' or 'bending', got {chart!r}")


@dataclass
class IntegrationResult:
    """One run of the compiled loop.

    t (K,), q, qd (K, 3N): the states at the output times reached, then (when the run stopped
    early) the state where it stopped: at the event, or at the last accepted step before a
    failure. status: 0 reached the end, 1 stopped by an event, -1 failed (message says why).
    stats: CVODE's counters (STAT_NAMES) and wall_time (s). jacobian: the Jacobian Newton's
    method used ("analytic", "difference"; None: no Jacobian). error: the exception of a
    user's callable (actuation, tip_wrench, base_motion) that ended the run (status -1).
    contact: with contact (compiled.integrate's contact=), the contact at the states t (dict:
    s, gen, force, normal_force, gap, touching; compiled.integrate's docstring), else None."""
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    status: int
    message: str
    stats: dict = field(default_factory=dict)
    event: int = None
    run_status: int = RUN_OK
    dynamics_status: int = 0
    t_failure: float = None
    wall_time: float = 0.0
    notes: list = field(default_factory=list)
    jacobian: str = None
    error: BaseException = None   # what a user's callable raised when it ended the run
    contact: dict = None


#: an arc this close to straight (rad) is where the "paper" damping force has no limit
STRAIGHT_ARC = 1e-3


def paper_damping_hint(robot, q):
    """Why a failed run may have failed, for the message: a damped arc of a bending-chart
    robot with the "paper" damping model within STRAIGHT_ARC of straight at the last accepted
    state q (n,); else "". That force's direction is the bending direction, which jumps as an
    arc passes straight (docs/model.md, "Damping models"), and the implicit methods' Newton
    iteration and error test do not get across the jump."""
    if robot.damping_model != "paper" or robot.coordinates != "bending":
        return ""
    theta = np.hypot(np.asarray(q[0::3], float), np.asarray(q[1::3], float))
    damped = np.array([seg.damping > 0 for seg in robot.segments])
    near = np.flatnonzero(damped & (theta < STRAIGHT_ARC))
    if not near.size:
        return ""
    return (f"; arc {int(near[0])} of {robot.n_segments} is {theta[near[0]]:.3g} rad from "
            "straight there, where the \"paper\" damping force has no limit (its direction "
            "jumps as an arc passes straight: docs/model.md, \"Damping models\"): "
            "damping_model=\"isotropic\" damps bending in every direction and is smooth "
            "there, or method=\"bdf\" steps across the jump with many small steps")
