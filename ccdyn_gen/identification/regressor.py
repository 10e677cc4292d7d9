"""The regressor of the generalized forces in the fitted parameters, and the check that the
data can identify them (docs/identification.md).

tau_load(q, qd, qdd; theta) = Y(q, qd, qdd) theta + y0(q, qd, qdd) holds exactly for the
parameters of parameters.py (docs/model.md, Identification): column j of Y is the difference
of two evaluations of Robot.generalized_forces at robots whose theta_j differ, divided by the
difference, with no new derivation.
"""
import numpy as np

from .parameters import ZERO_STEP, with_values

#: a parameter is refused when the part of its effect that no other fitted quantity can
#: reproduce is below RANK_TOLERANCE times the largest single parameter's effect
RANK_TOLERANCE = 1e-6


class Regressor:
    """Y and y0 of a robot for a list of Parameters, at the values `values` (the robot is
    rebuilt with them first, so that shared parameters start equal in every section)."""

    def __init__(self, robot, params, values):
        self.params = list(params)
        self.values = np.asarray(values, float)
        self.robot = with_values(robot, self.params, self.values)
        self.steps = np.array([v if v > 0 else ZERO_STEP.get(p.name, 1.0)
                               for p, v in zip(self.params, self.values)])
        self.stepped = [with_values(self.robot, [p], [v + h])
                        for p, v, h in zip(self.params, self.values, self.steps)]

    def columns(self, q, qd, qdd, tip_wrench=None):
        """(Y (..., 3N, P), y0 (..., 3N)): generalized_forces = Y theta + y0."""
        base = self.robot.generalized_forces(q, qd, qdd, tip_wrench=tip_wrench)
        Y = np.stack([(r.generalized_forces(q, qd, qdd, tip_wrench=tip_wrench) - base) / h
                      for r, h in zip(self.stepped, self.steps)], axis=-1)
        return Y, base - Y @ self.values


def check_identifiable(columns, params, scales, extra=None, what="the data"):
    """Refuse parameters the data cannot identify, by name.

    columns (m, P): the effect of each parameter on the fitted residual per unit of the
    parameter; scales (P,): the parameters' sizes (a column times its scale is the effect of
    a 100% change); extra (m, E): further fitted quantities (the initial state) that a
    parameter's effect may hide in. A parameter whose effect, less what the other columns
    can reproduce, is below RANK_TOLERANCE of the largest effect raises ValueError."""
    C = np.asarray(columns, float) * np.asarray(scales, float)
    effect = np.linalg.norm(C, axis=0)
    reference = float(np.max(effect)) if effect.size else 0.0
    others_all = C if extra is None else np.concatenate([C, extra], axis=1)
    bad = []
    for j, p in enumerate(params):
        if reference == 0.0 or effect[j] <= RANK_TOLERANCE * reference:
            bad.append((0.0, p, "does not enter it"))
            continue
        others = np.delete(others_all, j, axis=1)
        if others.shape[1]:
            norms = np.linalg.norm(others, axis=0)
            keep = norms > 0
            others = others[:, keep] / norms[keep]
            coef = np.linalg.lstsq(others, C[:, j], rcond=None)[0]
            unique = np.linalg.norm(C[:, j] - others @ coef)
        else:
            unique = effect[j]
        if unique <= RANK_TOLERANCE * reference:
            bad.append((unique / reference, p, "its effect is reproduced by the other fitted "
                        "quantities (" + ", ".join(q.label for q in params if q != p)
                        + (", the initial state" if extra is not None else "") + ")"))
    if bad:
        ratio, p, why = min(bad, key=lambda b: b[0])
        names = ", ".join(b[1].label for b in bad)
        raise ValueError(f"identify: {what} cannot identify {p.label} ({p.describe()[0]}): "
                         f"{why}; the regressor is rank-deficient in {names}. Remove it "
                         f"from parameters (or share it), or record a motion that excites it")
