"""A vector environment of B episodes of Reach or Track over one batched stepper: the B
robots advance in one stepper call per step, and an episode that restarts resets its robot
alone (``stepper.reset(q, qd, index=...)``), the others' integrators going on. Next-step autoreset (Gymnasium's default, as
``gymnasium.vector.SyncVectorEnv``): the step after an episode ends resets that episode and
returns its first observation, reward 0, not terminated nor truncated. Seeding as
SyncVectorEnv: reset(seed=s) seeds episode i with s + i, so the vector environment gives the
numbers of B single environments (to the integrator's tolerance)."""
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .environments import action_space, observation_space
from .plant import make_stepper
from .tasks import Task, _positive


class TendonVectorEnv(VectorEnv):
    """num_envs episodes of task ("reach" or "track"), options as the single environment's."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, task="reach", num_envs=16, render_mode=None, **options):
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (these environments do not render), "
                             f"got {render_mode!r}")
        self.num_envs = _positive("num_envs", num_envs, integer=True)
        self.task = Task(task, **options)
        self.robot = self.task.robot
        self.dt = self.task.options["dt"]
        self.max_episode_steps = self.task.options["max_episode_steps"]
        self.single_action_space = action_space(self.task)
        self.single_observation_space = observation_space()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        B, n = self.num_envs, self.robot.n_dof
        self._stepper = make_stepper(self.robot, self.dt, batch=B)
        self._rngs = [None] * B
        self.q, self.qd = np.zeros((B, n)), np.zeros((B, n))
        self._goal = None
        self._t, self._steps = np.zeros(B), np.zeros(B, int)
        self._autoreset = np.zeros(B, bool)

    def _seed(self, seed):
        B = self.num_envs
        if seed is None:
            seeds = [None] * B
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(B)]
        else:
            seeds = list(seed)
            if len(seeds) != B:
                raise ValueError(f"seed must be None, an integer or a list of num_envs = {B} "
                                 f"seeds, got a list of {len(seeds)}")
        for i, s in enumerate(seeds):
            if s is not None or self._rngs[i] is None:
                self._rngs[i] = seeding.np_random(s)[0]

    def _new_episodes(self, which):
        for i in which:
            q0, qd0, goal = self.task.sample(self._rngs[i])
            self.q[i], self.qd[i], self._goal[i] = q0, qd0, goal
            self._t[i], self._steps[i] = 0.0, 0

    def reset(self, *, seed=None, options=None):
        self._seed(seed)
        if self._goal is None:
            self._goal = np.zeros((self.num_envs, 5))
        self._new_episodes(range(self.num_envs))
        self._stepper.reset(self.q, self.qd)
        self._autoreset[:] = False
        obs, _ = self._observe()
        return obs, {}

    def _observe(self):
        tip = self.robot.tip_position(self.q)
        target, velocity = self.task.target(self._goal, self._t)
        return self.task.observe(self.q, self.qd, tip, target, velocity), (tip, target)

    def step(self, actions):
        if self._goal is None:
            raise RuntimeError("step: call reset() first")
        B = self.num_envs
        tensions = self.task.tensions(actions, batch=B)
        restart = np.flatnonzero(self._autoreset)
        held = tensions.copy()
        held[restart] = 0.0                   # these episodes restart after this step
        self.q, self.qd = self._stepper.step(held)
        self._t += self.dt
        self._steps += 1
        status = np.array(self._stepper.status, dtype=int).reshape(B)
        if restart.size:                      # next-step autoreset: the new episodes
            self._new_episodes(restart)
            self._stepper.reset(self.q[restart], self.qd[restart], index=restart)
            status[restart] = 0
        obs, (tip, target) = self._observe()
        reward, distance = self.task.reward(tip, target, tensions)
        terminated = self.task.reached(distance) | (status != 0)
        truncated = (self._steps >= self.max_episode_steps) & ~terminated
        reward[restart], terminated[restart], truncated[restart] = 0.0, False, False
        stopped = np.flatnonzero(status != 0)
        if stopped.size:   # a stopped run cannot step: hold it at rest until its autoreset
            self._stepper.reset(np.broadcast_to(self.task.q_rest, (stopped.size, self.robot.n_dof)),
                                np.zeros((stopped.size, self.robot.n_dof)), index=stopped)
        self._autoreset = terminated | truncated
        return obs, reward, terminated, truncated, {"distance": distance, "status": status}

class ReachVectorEnv(TendonVectorEnv):
    """The vector environment of ``ccdyn/Reach-v0``."""

    def __init__(self, num_envs=16, render_mode=None, **options):
        super().__init__("reach", num_envs, render_mode, **options)


class TrackVectorEnv(TendonVectorEnv):
    """The vector environment of ``ccdyn/Track-v0``."""

    def __init__(self, num_envs=16, render_mode=None, **options):
        super().__init__("track", num_envs, render_mode, **options)
