"""A scripted policy for the environments (docs/control.md, Gymnasium): tension-space
Jacobian transpose with a static feed-forward, from the observation alone.

S = d tip / d T (3, n_t) is the sensitivity of the static tip to the tensions, by central
differences of the statics at the shape under the mid tensions T_mid = max_tension / 2 (once).
The tensions are T = T_mid + S^+ (target - tip_mid) (the linearized inverse statics: the
tensions whose static tip is the target, to first order, the least-norm change) +
gain * S^T (target - tip) - damping * S^T v_tip (Jacobian transpose on the error and the tip
velocity), clipped to [0, max_tension] and scaled to the action in [-1, 1]."""
import numpy as np

from .tasks import Task


class JacobianTransposePolicy:
    """policy(observation) -> action, for one observation (21,) or a batch (B, 21)."""

    def __init__(self, task="reach", gain=1.0e7, damping=1.5e5, **options):
        self.task = task if isinstance(task, Task) else Task(task, **options)
        robot, Tmax = self.task.robot, self.task.max_tension
        self.T_mid = np.full(self.task.n_tendons, Tmax / 2.0)
        q_mid = robot.static_equilibrium(self.T_mid, q0=self.task.q_rest)
        self.tip_mid = robot.tip_position(q_mid)
        h = 1e-3 * Tmax
        S = np.empty((3, self.task.n_tendons))
        for j in range(self.task.n_tendons):
            dT = np.zeros(self.task.n_tendons)
            dT[j] = h
            plus = robot.static_equilibrium(self.T_mid + dT, q0=q_mid)
            minus = robot.static_equilibrium(self.T_mid - dT, q0=q_mid)
            S[:, j] = (robot.tip_position(plus) - robot.tip_position(minus)) / (2 * h)
        self.S, self.S_pinv = S, np.linalg.pinv(S)
        self.gain, self.damping = float(gain), float(damping)
        self._tip_s = float(robot.rest_lengths().sum())

    def __call__(self, observation):
        obs = np.asarray(observation, float)
        q, qd, tip, target = obs[..., :6], obs[..., 6:12], obs[..., 12:15], obs[..., 15:18]
        J = self.task.robot.jacobian(q, self._tip_s)[..., :3, :]
        v = np.einsum("...ij,...j->...i", J, qd)
        T = (self.T_mid + (target - self.tip_mid) @ self.S_pinv.T
             + self.gain * (target - tip) @ self.S - self.damping * v @ self.S)
        T = np.clip(T, 0.0, self.task.max_tension)
        return (2.0 * T / self.task.max_tension - 1.0).astype(np.float32)
