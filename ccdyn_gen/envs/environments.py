"""The Gymnasium environments ``ccdyn/Reach-v0`` and ``ccdyn/Track-v0`` (docs/control.md,
Gymnasium): the paper's robot with its actuators as six tendons, driven at dt = 10 ms by the
fixed-rate stepper with the tensions held over each step.

- Reach: bring the tip within ``tolerance`` (5 mm) of a random reachable target (the tip of
  the static shape under random tensions in [0, max_tension]); terminated when it is there,
  truncated after ``max_episode_steps`` (200 steps, 2 s).
- Track: follow a target going round a closed loop of reachable static tips (period 4 s,
  random start and direction); never terminated by success, truncated after 500 steps (5 s).

Both are also terminated when the stepper stops before dt (the state left the model's valid
region or the dynamics failed: ``info["status"]`` is the stepper's nonzero status); that step's
reward is the ordinary one. Action, observation and reward: :mod:`ccdyn_gen.envs.tasks`.
"""
import numpy as np
import gymnasium as gym
from gymnasium import spaces

from .plant import make_stepper
from .tasks import OBSERVATION_SIZE, Task


def action_space(task):
    return spaces.Box(-1.0, 1.0, (task.n_tendons,), np.float32)


def observation_space():
    return spaces.Box(-np.inf, np.inf, (OBSERVATION_SIZE,), np.float32)


class TendonEnv(gym.Env):
    """One episode at a time of a task ("reach" or "track"); options: see tasks.DEFAULTS."""

    metadata = {"render_modes": []}
    task_name = None

    def __init__(self, render_mode=None, **options):
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (these environments do not render), "
                             f"got {render_mode!r}")
        self.task = Task(self.task_name, **options)
        self.dt = self.task.options["dt"]
        self.max_episode_steps = self.task.options["max_episode_steps"]
        self.action_space = action_space(self.task)
        self.observation_space = observation_space()
        self.robot = self.task.robot
        self._stepper = make_stepper(self.robot, self.dt)
        self._goal = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.q, self.qd, self._goal = self.task.sample(self.np_random)
        self._stepper.reset(self.q, self.qd)
        self.t, self.steps = 0.0, 0
        return self._observation(), {}

    def _observation(self):
        tip = self.robot.tip_position(self.q)
        target, velocity = self.task.target(self._goal, self.t)
        self._tip, self._target = tip, target[0]
        return self.task.observe(self.q, self.qd, tip, target[0], velocity[0])

    def step(self, action):
        if self._goal is None:
            raise RuntimeError("step: call reset() first")
        tensions = self.task.tensions(action)
        self.q, self.qd = self._stepper.step(tensions)
        self.t += self.dt
        self.steps += 1
        status = int(np.asarray(self._stepper.status))
        obs = self._observation()
        reward, distance = self.task.reward(self._tip, self._target, tensions)
        terminated = bool(self.task.reached(distance)) or status != 0
        truncated = self.steps >= self.max_episode_steps and not terminated
        return obs, float(reward), terminated, truncated, {"distance": float(distance),
                                                           "status": status}


class ReachEnv(TendonEnv):
    """``ccdyn/Reach-v0``: bring the tip to a random reachable target."""
    task_name = "reach"


class TrackEnv(TendonEnv):
    """``ccdyn/Track-v0``: follow a target going round a loop of reachable tips."""
    task_name = "track"
