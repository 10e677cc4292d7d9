"""Inverse kinematics: the coordinates that put a backbone station at a target pose
(docs/kinematics.md, Inverse kinematics).

The solver is a projected Levenberg-Marquardt (damped least squares) on the analytic geometric
Jacobian of :meth:`Robot.jacobian`, vectorized over a batch of targets, with restarts:

- Variables. Whatever the robot's chart, it iterates on the bending-chart coordinates
  u = (tx, ty, L) of every arc (docs/model.md), which are regular at straight, through a twin
  of the robot in the bending chart (same sections, base pose and backend); the answer is
  converted back to the robot's chart at the end (core/charts.py) and checked on the robot
  itself. With ``equal_arcs`` the variables are one (tx, ty, L) per section, shared equally by
  its arcs (u_arc = u_section / k: one constant curvature per section).
- Residual. e = [p_target - p(u); log(R_target R(u)^T)] (the orientation error as a rotation
  vector, world frame), rows weighted by ``weights``. Its Jacobian is -[Jv; Jr^-1(e) Jw], with
  Jr^-1 the inverse right Jacobian of SO(3), so that the Gauss-Newton model is exact to first
  order and converges quadratically near the solution.
- Bounds that keep the model valid (docs/charts.md): every arc's length L within
  ``length_range`` times its rest length, its bending angle theta = |(tx, ty)| at most
  ``max_bending`` (3 rad by default, the largest angle at which the tests check the kernels
  against the reference), and in the paper chart theta >= PAPER_MIN_BENDING (the chart has no
  straight state). A trial step is projected onto these bounds (L clipped, (tx, ty) scaled
  radially) and accepted when it lowers the weighted cost; the damping follows Nielsen's rule.
- Restarts. A target not reached from the first start (q0, or every arc straight at rest
  length) is tried again from ``starts - 1`` seeded random starts inside the bounds, all at
  once; the best is kept. A target not reached from any start raises
  :class:`UnreachableTargetError`.

The own projected solver rather than scipy.optimize.least_squares: least_squares takes box
bounds only, whereas the bending angle's bound is a disc in (tx, ty), and it solves one target
at a time, whereas the pose and Jacobian kernels cost about the same for one state as for a
hundred (NumPy), so a batch of targets is solved in about the time of one.
"""
from dataclasses import dataclass

import numpy as np

from ..core import charts, stations, validation

#: the smallest bending angle (rad) of a paper-chart answer: that chart has no straight state
PAPER_MIN_BENDING = 1e-6
#: the default bending-angle bound (rad): the largest angle the tests check the kernels at
MAX_BENDING = 3.0
#: the smallest damping (relative to the Marquardt scaling diag(A^T A)): keeps the normal
#: equations of a redundant robot (more coordinates than rows) regular
MIN_DAMPING = 1e-10
#: a start stops after STALLED iterations in a row lowering its cost by less than PROGRESS
STALLED, PROGRESS = 15, 1e-4
#: the default extension limits, factors of each arc's rest length
LENGTH_RANGE = (0.5, 1.5)


class UnreachableTargetError(ValueError):
    """A target the solver did not reach within tolerance from any of its starts.

    Attributes: ``target`` (the position, (3,)), ``distance`` (the closest position error
    reached, m), ``orientation_error`` (rad, None for a position-only target), ``index`` (the
    target's batch index) and ``result`` (the :class:`InverseKinematicsResult` of every
    target, the closest found for the failed ones)."""

    def __init__(self, message, target, distance, orientation_error, index, result):
        super().__init__(message)
        self.target, self.distance = target, distance
        self.orientation_error, self.index, self.result = orientation_error, index, result


@dataclass
class InverseKinematicsResult:
    """What :func:`inverse_kinematics` found, per target (leading batch axes of the targets).

    q: the coordinates in the robot's chart (..., n); position (..., 3) and rotation
    (..., 3, 3): the station's pose at q; position_error (...): |p_target - p| (m);
    orientation_error (...): the angle of R_target R^T (rad), None for position-only targets;
    success (...): both errors within tolerance; iterations (...): LM iterations over all the
    starts tried; starts (...): the starts tried; actuator_lengths (..., n_a): the robot's
    actuator lengths at q (Robot.actuator_lengths: the tendon lengths that realize the shape
    for a robot with tendons, else the three actuator lengths of every section); s: the
    station (m of rest arc length from the base)."""
    q: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    position_error: np.ndarray
    orientation_error: object
    success: np.ndarray
    iterations: np.ndarray
    starts: np.ndarray
    actuator_lengths: np.ndarray
    s: float


def _positive(name, value, allow_zero=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise ValueError(f"{name} must be a finite number {'>=' if allow_zero else '>'} 0, got "
                         f"{value!r}")
    return value


def _weights(weights, total_length):
    """Row weights (6,): default 1 on the position rows and the total rest length (m) on the
    orientation rows (an angle times a length of the robot's size is a distance)."""
    if weights is None:
        return np.r_[np.ones(3), np.full(3, total_length)]
    w = validation.as_float_array("weights", weights)
    validation.check_finite("weights", w)
    if w.shape == (2,):
        w = np.repeat(w, 3)
    if w.shape != (6,):
        raise ValueError(f"weights must have shape (2,) (position, orientation) or (6,) (one "
                         f"per row of [position; orientation]), got shape {w.shape}")
    if not (w > 0).all():
        raise ValueError(f"weights must be > 0, got {w.tolist()}")
    return w


def _inverse_right_jacobian(e):
    """Jr^-1(e) (..., 3, 3) of rotation vectors e (..., 3): d log(E exp(d)) = Jr^-1(e) d."""
    theta = np.linalg.norm(e, axis=-1)
    K = np.zeros(e.shape + (3,))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -e[..., 2], e[..., 1], -e[..., 0]
    K = K - np.swapaxes(K, -1, -2)
    small = theta < 1e-4
    t = np.where(small | (theta > 3.1), 1.0, theta)
    coef = 1 / t**2 - (1 + np.cos(t)) / (2 * t * np.sin(t))
    coef = np.where(small, 1 / 12 + theta**2 / 720, np.where(theta > 3.1, 0.0, coef))
    half = np.where(theta > 3.1, 0.0, 0.5)
    return np.eye(3) + half[..., None, None] * K + coef[..., None, None] * (K @ K)


class _Problem:
    """The variables, their bounds and the map to the arcs' bending coordinates."""

    def __init__(self, robot, equal_arcs, length_range, max_bending):
        self.twin = robot if robot.coordinates == "bending" else robot.with_options(
            coordinates="bending")
        n_arcs = robot.n_segments
        if equal_arcs:
            groups = np.repeat(np.arange(len(robot.sections)), robot.arcs)
            share = 1.0 / np.asarray(robot.arcs, float)[groups]
        else:
            groups, share = np.arange(n_arcs), np.ones(n_arcs)
        n_groups = int(groups.max()) + 1
        E = np.zeros((3 * n_arcs, 3 * n_groups))
        for a in range(n_arcs):
            E[3 * a:3 * a + 3, 3 * groups[a]:3 * groups[a] + 3] = share[a] * np.eye(3)
        self.E, self.groups, self.n_var = E, groups, 3 * n_groups
        lengths = np.bincount(groups, robot.rest_lengths(), n_groups)
        self.rest = lengths
        self.L_lo, self.L_hi = length_range[0] * lengths, length_range[1] * lengths
        arcs_per = np.bincount(groups, minlength=n_groups)
        self.bend_max = max_bending * arcs_per
        self.bend_min = (PAPER_MIN_BENDING * arcs_per if robot.coordinates == "paper"
                         else np.zeros(n_groups))

    def project(self, v):
        v = v.copy()
        v[..., 2::3] = np.clip(v[..., 2::3], self.L_lo, self.L_hi)
        t = np.hypot(v[..., 0::3], v[..., 1::3])
        bounded = np.clip(t, self.bend_min, self.bend_max)
        scale = np.where(t > 0, bounded / np.where(t > 0, t, 1.0), 1.0)
        v[..., 0::3] = np.where(t > 0, v[..., 0::3] * scale, bounded)
        v[..., 1::3] *= scale
        return v

    def held(self, v, step):
        """I - sum of n n^T (B, n_var, n_var) over the bounds at which v (B, n_var) lies with
        the step pointing out of them (n: the bound's unit normal, the L axis or the radial
        direction of (tx, ty)), or None when no step does."""
        B, G = v.shape[0], self.n_var // 3
        L, dL = v[:, 2::3], step[:, 2::3]
        t = np.stack([v[:, 0::3], v[:, 1::3]], axis=-1)             # (B, G, 2)
        bend = np.linalg.norm(t, axis=-1)
        radial = t / np.where(bend > 0, bend, 1.0)[..., None]
        outward = np.einsum("bgk,bgk->bg", radial, np.stack([step[:, 0::3], step[:, 1::3]], -1))
        near = 1e-12
        hold_L = ((L >= self.L_hi * (1 - near)) & (dL > 0)) | ((L <= self.L_lo * (1 + near))
                                                              & (dL < 0))
        hold_t = (((bend >= self.bend_max * (1 - near)) & (outward > 0))
                  | ((bend > 0) & (bend <= self.bend_min * (1 + near)) & (outward < 0)))
        if not (hold_L.any() or hold_t.any()):
            return None
        n = np.zeros((B, G, 3, 3))                                   # (.., group, dim, normal)
        n[:, :, 2, 0] = hold_L
        n[:, :, 0, 1] = radial[..., 0] * hold_t
        n[:, :, 1, 1] = radial[..., 1] * hold_t
        P = np.broadcast_to(np.eye(self.n_var), (B, self.n_var, self.n_var)).copy()
        for g in range(G):
            block = n[:, g, :, :2]
            P[:, 3 * g:3 * g + 3, 3 * g:3 * g + 3] -= block @ np.swapaxes(block, -1, -2)
        return P

    def outside(self, v):
        """A message naming the first variable of v (n,) outside the bounds, or None."""
        L, t = v[2::3], np.hypot(v[0::3], v[1::3])
        for g in range(len(L)):
            if not self.L_lo[g] * (1 - 1e-12) <= L[g] <= self.L_hi[g] * (1 + 1e-12):
                return (f"the arc length {float(L[g]):.6g} m of {self._name(g)} is outside the "
                        f"extension limits [{self.L_lo[g]:.6g}, {self.L_hi[g]:.6g}] m "
                        "(length_range times the rest length)")
            if t[g] > self.bend_max[g] * (1 + 1e-12):
                return (f"the bending angle {float(t[g]):.6g} rad of {self._name(g)} exceeds "
                        f"{self.bend_max[g]:.6g} rad (max_bending per arc)")
        return None

    def _name(self, g):
        return f"{'section' if self.n_var // 3 != len(self.groups) else 'arc'} {g + 1}"

    def start(self):
        """Every group straight (or barely bent) at rest length."""
        v = np.zeros(self.n_var)
        v[2::3] = self.rest
        return self.project(v)

    def random_starts(self, rng, count):
        g = self.n_var // 3
        theta = rng.uniform(0.0, 0.9, (count, g)) * self.bend_max
        phi = rng.uniform(-np.pi, np.pi, (count, g))
        v = np.empty((count, self.n_var))
        v[:, 0::3], v[:, 1::3] = theta * np.cos(phi), theta * np.sin(phi)
        v[:, 2::3] = rng.uniform(self.L_lo, self.L_hi, (count, g))
        return self.project(v)


def _evaluate(problem, v, s, R_target, p_target, w):
    """Weighted residuals (B, k), their Jacobian (B, k, n_var) and the position and orientation
    errors (B,) at the variables v (B, n_var); s: the station as (segment index (1,), slice x
    (1,))."""
    u = v @ problem.E.T   # valid by construction (L > 0): the backend's stations directly,
    twin = problem.twin   # pose and Jacobian in one call (what Robot.pose / jacobian call)
    position, rotation, J = twin._backend.stations(u, twin.params, *s, True)
    position, rotation, J = position[:, 0], rotation[:, 0], J[:, 0] @ problem.E
    e_p = p_target - position
    residual, A = [e_p], [J[..., :3, :]]
    ori = None
    if R_target is not None:
        from scipy.spatial.transform import Rotation   # (SciPy only when asked for)
        e_r = Rotation.from_matrix(R_target @ np.swapaxes(rotation, -1, -2)).as_rotvec()
        residual.append(e_r)
        A.append(_inverse_right_jacobian(e_r) @ J[..., 3:, :])
        ori = np.linalg.norm(e_r, axis=-1)
    k = 3 * len(residual)
    r = np.concatenate(residual, axis=-1) * w[:k]
    A = np.concatenate(A, axis=-2) * w[:k, None]
    return r, A, np.linalg.norm(e_p, axis=-1), ori


def _solve(problem, v, s, R_target, p_target, w, tol, orientation_tol, max_iter, owner=None):
    """Projected LM from the starts v (B, n_var) for the targets (B, ...): the variables, the
    position and orientation errors, the iterations and the convergence flags, each (B, ...).
    owner (B,): the target each start belongs to; once one start of a target reaches it, its
    other starts stop. A start also stops after STALLED iterations in a row that lower the
    cost by less than PROGRESS of it (a local minimum or the closest point within bounds)."""
    B = len(v)
    slow = np.zeros(B, int)
    r, A, pos, ori = _evaluate(problem, v, s, R_target, p_target, w)
    cost = np.einsum("bk,bk->b", r, r)
    AtA = np.einsum("bki,bkj->bij", A, A)
    lam = np.full(B, 1e-3)
    nu = np.full(B, 2.0)
    iterations = np.zeros(B, int)

    def reached(pos, ori):
        return (pos <= tol) & (True if ori is None else ori <= orientation_tol)

    done = reached(pos, ori)
    ok = done.copy()
    eye = np.eye(problem.n_var)
    for _ in range(max_iter):
        active = np.flatnonzero(~done)
        if not active.size:
            break
        iterations[active] += 1
        Aa, ra = A[active], r[active]
        N = AtA[active]
        D = np.einsum("bii->bi", N)
        D = np.maximum(D, 1e-12 * D.max(axis=-1, keepdims=True) + 1e-300)
        g = np.einsum("bki,bk->bi", Aa, ra)
        M = N + lam[active, None, None] * D[:, :, None] * eye
        step = np.linalg.solve(M, g[..., None])[..., 0]
        # bounds the step pushes against: solve again with those directions held (otherwise
        # the projection cuts every step short and the iteration converges only linearly)
        P = problem.held(v[active], step)
        if P is not None:
            step = np.linalg.solve(P @ M @ P + (eye - P), (P @ g[..., None]))[..., 0]
        trial = problem.project(v[active] + step)
        taken = trial - v[active]
        linear = ra - np.einsum("bki,bi->bk", Aa, taken)
        predicted = cost[active] - np.einsum("bk,bk->b", linear, linear)
        r_new, A_new, pos_new, ori_new = _evaluate(problem, trial, s, R_target[active]
                                                   if R_target is not None else None,
                                                   p_target[active], w)
        cost_new = np.einsum("bk,bk->b", r_new, r_new)
        cost_before = cost[active]
        better = cost_new < cost_before
        rho = (cost[active] - cost_new) / np.maximum(predicted, 1e-300)
        idx = active[better]
        v[idx], r[idx], A[idx], cost[idx], pos[idx] = (trial[better], r_new[better],
                                                       A_new[better], cost_new[better],
                                                       pos_new[better])
        if ori is not None:
            ori[idx] = ori_new[better]
        AtA[idx] = np.einsum("bki,bkj->bij", A_new[better], A_new[better])
        lam[idx] = np.maximum(lam[idx] * np.maximum(
            1 / 3, 1 - (2 * np.clip(rho[better], 0, 1) - 1) ** 3), MIN_DAMPING)
        nu[idx] = 2.0
        worse = active[~better]
        lam[worse] *= nu[worse]
        nu[worse] *= 2
        # a stationary point that is not the target, or no progress left: stop that start
        slow[active] = np.where(cost_new > (1 - PROGRESS) * cost_before, slow[active] + 1, 0)
        ok[active] = reached(pos[active], None if ori is None else ori[active])
        done[active] = ok[active] | (slow[active] >= STALLED) | (nu[active] > 2.0**40)
        if owner is not None and ok[active].any():
            done |= np.isin(owner, owner[ok])
    return v, pos, ori, iterations, ok


def inverse_kinematics(robot, position, orientation=None, s=None, q0=None, weights=None,
                       tol=1e-10, orientation_tol=1e-9, max_iter=100, starts=16,
                       length_range=LENGTH_RANGE, max_bending=MAX_BENDING, equal_arcs=False,
                       seed=0, raise_unreachable=True):
    """The coordinates q that put the backbone station s at a target position (and
    orientation); see :meth:`Robot.inverse_kinematics` and this module's docstring."""
    p_target = validation.as_float_array("position", position)
    if not p_target.shape or p_target.shape[-1] != 3:
        raise ValueError(f"position must have shape (..., 3) (the target point, world frame, "
                         f"m); got shape {p_target.shape}")
    validation.check_finite("position", p_target)
    batch = p_target.shape[:-1]
    R_target = None
    if orientation is not None:
        R_target = validation.as_float_array("orientation", orientation)
        if R_target.shape[-2:] != (3, 3):
            raise ValueError(f"orientation must have shape (..., 3, 3) (a rotation matrix, world "
                             f"frame), got shape {R_target.shape}")
        validation.check_finite("orientation", R_target)
        eye = np.swapaxes(R_target, -1, -2) @ R_target
        if not np.allclose(eye, np.eye(3), atol=1e-9) or not (np.linalg.det(R_target) > 0).all():
            raise ValueError("orientation must be a rotation matrix (orthonormal, det +1)")
        try:
            batch = np.broadcast_shapes(batch, R_target.shape[:-2])
        except ValueError:
            raise ValueError(f"batch shapes cannot broadcast together: position "
                             f"{p_target.shape}, orientation {R_target.shape}") from None
        R_target = np.broadcast_to(R_target, batch + (3, 3)).reshape(-1, 3, 3)
    p_target = np.broadcast_to(p_target, batch + (3,)).reshape(-1, 3)
    total = float(robot.rest_lengths().sum())
    s = total if s is None else s
    scalar = stations.locate(s, robot.rest_lengths())[2]
    if not scalar:
        raise ValueError(f"s must be one station (a number, the rest arc length from the base "
                         f"in m), got an array of shape {np.shape(s)}")
    s = float(s)
    w = _weights(weights, total)
    tol = _positive("tol", tol)
    orientation_tol = _positive("orientation_tol", orientation_tol)
    max_iter = validation.count("max_iter", max_iter)
    starts = validation.count("starts", starts)
    seed = validation.count("seed", seed, minimum=0)
    lo_hi = validation.as_float_array("length_range", length_range)
    if lo_hi.shape != (2,) or not np.isfinite(lo_hi).all() or not 0 < lo_hi[0] <= lo_hi[1]:
        raise ValueError(f"length_range must be two finite factors 0 < low <= high of the rest "
                         f"length (the extension limits), got {length_range!r}")
    max_bending = _positive("max_bending", max_bending)
    if max_bending > 2 * np.pi:
        raise ValueError(f"max_bending must be at most 2 pi rad (a full turn per arc), got "
                         f"{max_bending!r}")
    if not isinstance(equal_arcs, bool):
        raise TypeError(f"equal_arcs must be True or False, got {equal_arcs!r}")
    problem = _Problem(robot, equal_arcs, lo_hi, max_bending)

    B = p_target.shape[0]
    if q0 is None:
        v0 = np.broadcast_to(problem.start(), (B, problem.n_var)).copy()
    else:
        (q0,) = robot._states(("q0",), q0)
        u0 = q0 if robot.coordinates == "bending" else charts.to_bending(q0)
        v0 = u0 @ (problem.E > 0)   # (equal_arcs: a section's arcs summed into its variables)
        try:
            v0 = np.broadcast_to(v0, batch + (problem.n_var,)).reshape(B, problem.n_var).copy()
        except ValueError:
            raise ValueError(f"batch shapes cannot broadcast together: position "
                             f"{batch + (3,)}, q0 {q0.shape}") from None
        for b in range(B):
            why = problem.outside(v0[b])
            if why is not None:
                raise ValueError(f"q0 lies outside the inverse kinematics' bounds: {why}")
        v0 = problem.project(v0)

    where = stations.locate(s, robot.rest_lengths())[:2]
    v, pos, ori, iterations, ok = _solve(problem, v0, where, R_target, p_target, w, tol,
                                         orientation_tol, max_iter)
    tried = np.ones(B, int)
    failed = np.flatnonzero(~ok)
    if failed.size and starts > 1:
        rng = np.random.default_rng(seed)
        extra = starts - 1
        vr = problem.random_starts(rng, failed.size * extra)
        rep = np.repeat(failed, extra)
        vr, pr, orr, itr, okr = _solve(problem, vr, where, None if R_target is None
                                       else R_target[rep], p_target[rep], w, tol,
                                       orientation_tol, max_iter, owner=rep)
        score = pr + (0 if orr is None else orr * w[3])
        for n, b in enumerate(failed):
            pick = n * extra + np.argmin(np.where(okr[n * extra:(n + 1) * extra], -1,
                                                  score[n * extra:(n + 1) * extra]))
            iterations[b] += itr[n * extra:(n + 1) * extra].sum()
            tried[b] = starts
            if okr[pick] or score[pick] < pos[b] + (0 if ori is None else ori[b] * w[3]):
                v[b], pos[b], ok[b] = vr[pick], pr[pick], okr[pick]
                if ori is not None:
                    ori[b] = orr[pick]

    u = v @ problem.E.T
    q = u if robot.coordinates == "bending" else charts.to_paper(u)
    position, rotation = robot.pose(q, s)   # the answer checked on the robot itself
    pos = np.linalg.norm(p_target - position, axis=-1)
    if R_target is not None:
        from scipy.spatial.transform import Rotation
        ori = np.linalg.norm(Rotation.from_matrix(
            R_target @ np.swapaxes(rotation, -1, -2)).as_rotvec(), axis=-1)
    success = (pos <= tol) & (True if ori is None else ori <= orientation_tol)
    n = robot.n_dof
    result = InverseKinematicsResult(
        q=q.reshape(batch + (n,)), position=position.reshape(batch + (3,)),
        rotation=rotation.reshape(batch + (3, 3)), position_error=pos.reshape(batch),
        orientation_error=None if ori is None else ori.reshape(batch),
        success=np.asarray(success).reshape(batch), iterations=iterations.reshape(batch),
        starts=tried.reshape(batch),
        actuator_lengths=robot.actuator_lengths(q).reshape(batch + (-1,)), s=s)
    if raise_unreachable and not success.all():
        b = int(np.flatnonzero(~success)[0])
        where = f" (batch index {np.unravel_index(b, batch)})" if batch else ""
        target = p_target[b]
        orient = ("" if ori is None else f" and orientation error {ori[b]:.3g} rad "
                  f"(orientation_tol {orientation_tol:g})")
        raise UnreachableTargetError(
            f"inverse_kinematics: the target position {np.round(target, 6).tolist()} m"
            f"{'' if ori is None else ' with its orientation'}{where} is out of reach of the "
            f"station s = {s:.6g} m within the bounds (length_range {lo_hi.tolist()}, "
            f"max_bending {max_bending:g} rad): the closest reached from {tried[b]} start(s) "
            f"is {pos[b]:.6g} m from it (tol {tol:g} m){orient}",
            target, float(pos[b]), None if ori is None else float(ori[b]), b, result)
    return result


__all__ = ["inverse_kinematics", "InverseKinematicsResult", "UnreachableTargetError",
           "PAPER_MIN_BENDING", "MAX_BENDING", "LENGTH_RANGE"]
