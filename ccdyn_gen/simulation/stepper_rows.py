"""The paper-chart rows (theta, r, phi) of the stepper's bending-chart states, without the
checks of core/charts.to_paper (the loop's states are checked), for a step's few
microseconds (simulation/stepper.py)."""
import math

import numpy as np


def paper_rows(u, ud):
    """(q, qd) in the paper chart (theta, r, phi) of bending-chart states u = (tx, ty, L), ud
    ((B, n) each); rows with a straight segment (theta = 0) are NaN, as simulate's trajectory
    has them. core/charts.to_paper without its checks (the loop's states are checked), for
    a step's few microseconds."""
    tx, ty, L = u[:, 0::3], u[:, 1::3], u[:, 2::3]
    dtx, dty, dL = ud[:, 0::3], ud[:, 1::3], ud[:, 2::3]
    with np.errstate(divide="ignore", invalid="ignore"):
        theta = np.hypot(tx, ty)
        dtheta = (tx * dtx + ty * dty) / theta
        q, qd = np.empty_like(u), np.empty_like(ud)
        q[:, 0::3], q[:, 1::3], q[:, 2::3] = theta, L / theta, np.arctan2(ty, tx)
        qd[:, 0::3] = dtheta
        qd[:, 1::3] = (dL * theta - L * dtheta) / theta ** 2
        qd[:, 2::3] = (tx * dty - ty * dtx) / theta ** 2
    straight = ~(theta > 0).all(axis=1)
    q[straight] = np.nan
    qd[straight] = np.nan
    return q, qd


def _paper_one(y, n):
    """paper_rows of one state y = [u, ud] (a list of 2n floats) in scalar arithmetic (a few
    microseconds: NumPy's per-call cost dominates for one small state); (1, n) arrays."""
    q, qd = [0.0] * n, [0.0] * n
    for i in range(0, n, 3):
        tx, ty, L = y[i], y[i + 1], y[i + 2]
        dtx, dty, dL = y[n + i], y[n + i + 1], y[n + i + 2]
        theta2 = tx * tx + ty * ty
        if not theta2 > 0.0:
            nan = np.full((1, n), np.nan)
            return nan, nan.copy()
        theta = math.sqrt(theta2)
        dtheta = (tx * dtx + ty * dty) / theta
        q[i], q[i + 1], q[i + 2] = theta, L / theta, math.atan2(ty, tx)
        qd[i], qd[i + 1] = dtheta, (dL * theta - L * dtheta) / theta2
        qd[i + 2] = (tx * dty - ty * dtx) / theta2
    return np.array([q]), np.array([qd])
