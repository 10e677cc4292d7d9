"""What the environments share, written over a batch of B episodes so that one environment
(B = 1) and the vector environment compute the same numbers: the options and their checks,
the action's scaling to tensions, the targets, the observation and the reward.

The plant is :func:`~ccdyn_gen.envs.plant.tendon_robot` (the paper's robot, its actuators as
six tendons). Actions are in [-1, 1] per tendon, T = max_tension (a + 1) / 2: -1 leaves the
tendon slack, 1 pulls with max_tension. Observation (float32): q (6, bending chart tx, ty, L
per section: rad, rad, m), qd (6), the tip position (3, m, world frame), the target position
(3) and the target velocity (3, m/s; zero in Reach). Reward per step:
-distance / DISTANCE_SCALE - effort_weight * mean((T / max_tension)^2), the distance in cm
by default.
"""
import math
import numbers
from functools import lru_cache

import numpy as np

from .plant import DEFAULT_DT, DEFAULT_MAX_TENSION, tendon_robot

#: The distance (m) that costs 1 per step.
DISTANCE_SCALE = 0.01
#: The observation's length: q, qd, tip, target, target velocity.
OBSERVATION_SIZE = 6 + 6 + 3 + 3 + 3
#: The Track target's loop: points, period (s).
TRACK_POINTS = 96
DEFAULT_TRACK_PERIOD = 4.0

TASKS = ("reach", "track")
DEFAULTS = {
    "reach": dict(dt=DEFAULT_DT, max_tension=DEFAULT_MAX_TENSION, max_episode_steps=200,
                  tolerance=0.005, effort_weight=0.1),
    "track": dict(dt=DEFAULT_DT, max_tension=DEFAULT_MAX_TENSION, max_episode_steps=500,
                  tolerance=None, effort_weight=0.1, period=DEFAULT_TRACK_PERIOD),
}


def _positive(name, value, integer=False, allow_none=False):
    if value is None and allow_none:
        return None
    kind = numbers.Integral if integer else numbers.Real
    if isinstance(value, bool) or not isinstance(value, kind):
        raise TypeError(f"{name} must be {'an integer' if integer else 'a number'} > 0, got "
                        f"{value!r}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return int(value) if integer else float(value)


def check_options(task, options):
    """The task's options, defaults filled in, each checked by name (TypeError/ValueError)."""
    if task not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {task!r}")
    unknown = set(options) - set(DEFAULTS[task])
    if unknown:
        raise TypeError(f"unknown option(s) for {task}: {sorted(unknown)}; the options are "
                        f"{sorted(DEFAULTS[task])}")
    opts = {**DEFAULTS[task], **options}
    opts["dt"] = _positive("dt", opts["dt"])
    if opts["dt"] > 0.1:
        raise ValueError(f"dt must be <= 0.1 s (a control period), got {opts['dt']!r}")
    opts["max_tension"] = _positive("max_tension", opts["max_tension"])
    opts["max_episode_steps"] = _positive("max_episode_steps", opts["max_episode_steps"],
                                          integer=True)
    opts["tolerance"] = _positive("tolerance", opts["tolerance"], allow_none=task == "track")
    w = opts["effort_weight"]
    if isinstance(w, bool) or not isinstance(w, numbers.Real) or not (math.isfinite(w)
                                                                       and w >= 0):
        raise ValueError(f"effort_weight must be a finite number >= 0, got {w!r}")
    opts["effort_weight"] = float(w)
    if task == "track":
        opts["period"] = _positive("period", opts["period"])
    return opts


class Task:
    """One task's episodes, B at a time (the single environment is B = 1)."""

    def __init__(self, task, **options):
        self.name = task
        self.options = check_options(task, options)
        self.robot = tendon_robot()
        self.n_dof, self.n_tendons = self.robot.n_dof, self.robot.n_actuators
        self.max_tension = self.options["max_tension"]
        self.q_rest = _rest_state(self.robot)
        if task == "track":
            self.loop = _track_loop(self.max_tension)

    # ---- actions ---------------------------------------------------------------------------
    def tensions(self, action, batch=None):
        """The tensions (N) of actions in [-1, 1], shape (n_t,) or (B, n_t); ValueError for
        a wrong shape, a value not finite or outside [-1, 1]."""
        shape = (self.n_tendons,) if batch is None else (batch, self.n_tendons)
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise TypeError(f"action must be an array of numbers of shape {shape}, got "
                            f"{type(action).__name__}") from None
        if a.shape != shape:
            raise ValueError(f"action must have shape {shape} (one value in [-1, 1] per "
                             f"tendon), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("action must be finite (got NaN or inf)")
        if np.any(np.abs(a) > 1.0 + 1e-6):
            raise ValueError(f"action must be in [-1, 1] (-1: slack, 1: max_tension = "
                             f"{self.max_tension} N), got values up to {np.abs(a).max():.6g}")
        return self.max_tension * (np.clip(a, -1.0, 1.0) + 1.0) / 2.0

    # ---- episodes --------------------------------------------------------------------------
    def sample(self, rng):
        """A new episode's (q0, qd0, goal) from the generator rng. Reach: the target is the
        tip of the static shape under tensions drawn uniformly in [0, max_tension] (so it is
        reachable with bounded tensions), the robot starts at rest in its shape under gravity
        with slack tendons. Track: the robot starts the same way, the target starts at a
        uniform phase of the loop, in a direction (+1 or -1) drawn with equal odds."""
        q0, qd0 = self.q_rest.copy(), np.zeros(self.n_dof)
        if self.name == "reach":
            tensions = rng.uniform(0.0, self.max_tension, self.n_tendons)
            shape = self.robot.static_equilibrium(tensions, q0=self.q_rest)
            goal = np.concatenate([self.robot.tip_position(shape), [0.0, 0.0]])
        else:
            goal = np.array([rng.uniform(0.0, 1.0), 1.0 if rng.uniform() < 0.5 else -1.0, 0.0,
                             0.0, 0.0])
        return q0, qd0, goal

    def target(self, goal, t):
        """The targets' positions and velocities (B, 3) at times t (B,) of goals (B, 5)."""
        goal, t = np.atleast_2d(goal), np.atleast_1d(t)
        if self.name == "reach":
            return goal[:, :3].copy(), np.zeros((len(goal), 3))
        period = self.options["period"]
        phase = goal[:, 0] + goal[:, 1] * t / period
        return _loop_at(self.loop, phase, goal[:, 1] / period)

    def observe(self, q, qd, tip, target, velocity):
        return np.concatenate([q, qd, tip, target, velocity], axis=-1).astype(np.float32)

    def reward(self, tip, target, tensions):
        distance = np.linalg.norm(tip - target, axis=-1)
        effort = np.mean((tensions / self.max_tension) ** 2, axis=-1)
        return -distance / DISTANCE_SCALE - self.options["effort_weight"] * effort, distance

    def reached(self, distance):
        tol = self.options["tolerance"]
        return np.zeros(distance.shape, bool) if tol is None else distance < tol


@lru_cache(maxsize=None)
def _rest_state_cached():
    robot = tendon_robot()
    return robot.static_equilibrium(np.zeros(robot.n_actuators))


def _rest_state(robot):
    return _rest_state_cached().copy()


@lru_cache(maxsize=8)
def _track_loop(max_tension):
    """The Track target's loop, TRACK_POINTS tips (TRACK_POINTS, 3): the static shapes under
    tensions that bend both sections towards a direction psi going once round, tendon j of
    each section pulling with max_tension (1 + cos(psi - beta_j)) / 4 (at most half the
    bound), so every point of the loop is a reachable static tip."""
    robot = tendon_robot()
    beta = np.array([t.angle[0] for t in robot.tendons])
    q = _rest_state_cached()
    tips = []
    for psi in np.linspace(0.0, 2 * np.pi, TRACK_POINTS, endpoint=False):
        tensions = max_tension * (1.0 + np.cos(psi - beta)) / 4.0
        q = robot.static_equilibrium(tensions, q0=q)
        tips.append(robot.tip_position(q))
    return np.array(tips)


def _loop_at(loop, phase, rate):
    """Positions and velocities on the closed loop (points evenly spaced in phase [0, 1)) at
    phases (B,) moving at rate (B,) loops per second: periodic linear interpolation of the
    positions, the velocity from the loop's periodic central differences, interpolated."""
    m = len(loop)
    s = (np.asarray(phase) % 1.0) * m
    i = np.floor(s).astype(int) % m
    f = (s - np.floor(s))[:, None]
    j = (i + 1) % m
    position = (1 - f) * loop[i] + f * loop[j]
    slope = (np.roll(loop, -1, axis=0) - np.roll(loop, 1, axis=0)) * (m / 2.0)
    velocity = ((1 - f) * slope[i] + f * slope[j]) * np.asarray(rate)[:, None]
    return position, velocity
