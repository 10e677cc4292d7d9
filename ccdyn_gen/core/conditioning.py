"""Warnings and thresholds of the model's near-straight handling, each defined once.

The paper chart (theta, r, phi) is singular at straight (theta = 0): the mass matrix H grows
ill-conditioned like 1/theta^2 and the actuator Jacobian loses rank (docs/model.md,
Near-straight segments). Below NEAR_STRAIGHT the Python API checks the condition numbers and
warns; the compiled entry (ccdyn_python.c) declines such states to the checked path.
"""
import numpy as np

#: theta (rad) below which a paper-chart state is checked (the same value as ccdyn_python.c)
NEAR_STRAIGHT = 1e-3
#: condition numbers above which the Python API warns
ACTUATOR_CONDITION_WARNING = 1e10
MASS_CONDITION_WARNING = 1e10


class IllConditionedWarning(RuntimeWarning):
    """The mass matrix is ill-conditioned (near-straight segment): qdd loses accuracy."""


class SingularityWarning(RuntimeWarning):
    """The actuator Jacobian is (nearly) singular: tau_act is ill-determined (theta -> 0)."""


def min_theta(q):
    """The smallest bending angle theta among the segments of q (..., 3N), paper chart (inf
    for a batch of 0 states)."""
    q = np.asarray(q)
    if not q.size:
        return float("inf")
    return min(q.tolist()[0::3]) if q.ndim == 1 else float(q[..., 0::3].min())


def near_straight(coordinates, q):
    """Whether q (paper chart) has a segment with theta below NEAR_STRAIGHT."""
    return coordinates == "paper" and min_theta(q) < NEAR_STRAIGHT


def near_straight_states(q):
    """Per state of a batch q (B, 3N), paper chart: finite and some theta below NEAR_STRAIGHT."""
    return np.isfinite(q).all(axis=1) & (q[:, 0::3].min(axis=1) < NEAR_STRAIGHT)
