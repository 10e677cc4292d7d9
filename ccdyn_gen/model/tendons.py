"""Tendons: routing, lengths, the Jacobian and the map from tensions to per-arc actuator forces
(docs/model.md, Tendons).

A tendon is fixed at the tip of section ``end_section`` and runs parallel to the backbone from
the base of ``start_section``, at the angle ``angle`` (rad, in each section's base frame from x
towards y, as the paper's actuator angles beta_j) and the radial offset ``offset`` (m). In the
bending chart its length is linear in the coordinates,

    l_k = sum over the arcs a it passes of  L_a - d_a (tx_a cos b_a + ty_a sin b_a),

so dl/du is a constant matrix G (n_t, 3N). On every arc the row (-d cos b, -d sin b, 1) is a
fixed linear combination of the arc's three paper-actuator rows (-R cos beta_j, -R sin beta_j, 1),
an invertible 3 x 3 for R > 0 (Segment requires R > 0): G = C^T J_arc with a constant C
(3N, n_t). Tendon lengths and paper-actuator lengths are both linear in (tx, ty, L), so
l_t = C^T l_arc holds in the paper chart too, and with it J_t = C^T J_arc(q) in both charts.
A tension T >= 0 pulls: the generalized force -J_t^T T equals J_arc^T tau_arc with the per-arc
actuator forces tau_arc = -C T, which every backend and the compiled loop already take.
"""
import numbers
from dataclasses import dataclass

import numpy as np

#: the paper's actuator angles beta_j = 2 pi j / 3 - pi / 6 (docs/model.md, Actuators)
PAPER_ANGLES = 2 * np.pi * np.arange(1, 4) / 3 - np.pi / 6


def _per_section(name, value, n_passed, allow_zero):
    """One finite number, or one per section the tendon passes -> tuple of n_passed floats."""
    values = value if isinstance(value, (list, tuple, np.ndarray)) else [value] * n_passed
    values = list(values)
    if len(values) != n_passed:
        raise ValueError(f"Tendon.{name} must be one number or one per section the tendon "
                         f"passes ({n_passed}); got {len(values)} values")
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not np.isfinite(v):
            raise ValueError(f"Tendon.{name} must be finite real numbers, got {v!r}")
        if name == "offset" and not (v > 0 or (allow_zero and v == 0)):
            raise ValueError(f"Tendon.offset must be >= 0 (m), got {v!r}")
        out.append(float(v))
    return tuple(out)


@dataclass(frozen=True)
class Tendon:
    """A tendon fixed at the tip of section ``end_section`` (0-based), running parallel to the
    backbone from the base of ``start_section`` (default 0) at ``angle`` (rad, around the
    backbone from the section base frame's x axis towards y) and radial ``offset`` (m, >= 0);
    angle and offset are one value or one per section passed (start_section..end_section).

    ``stiffness`` (N/m, optional): the tendon's axial stiffness k_t for a displacement-controlled
    drive (Robot.tendon_tensions): T = k_t max(0, l(q) - slack_length + u) for a commanded motor
    displacement u (m, > 0 hauls the tendon in). ``slack_length`` (m): the path length at which
    the tendon is just taut with u = 0 (default: its length with the sections straight at rest
    length, sum of L0 over the sections it passes).
    """
    end_section: int
    angle: object
    offset: object
    start_section: int = 0
    stiffness: object = None
    slack_length: object = None

    def __post_init__(self):
        for name in ("end_section", "start_section"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 0:
                raise ValueError(f"Tendon.{name} must be an integer >= 0 (0-based section "
                                 f"index), got {v!r}")
            object.__setattr__(self, name, int(v))
        if self.start_section > self.end_section:
            raise ValueError(f"Tendon.start_section must be <= end_section (the tendon runs from "
                             f"the base of start_section to the tip of end_section), got "
                             f"start_section={self.start_section}, end_section={self.end_section}")
        n = self.end_section - self.start_section + 1
        object.__setattr__(self, "angle", _per_section("angle", self.angle, n, True))
        object.__setattr__(self, "offset", _per_section("offset", self.offset, n, True))
        for name in ("stiffness", "slack_length"):
            v = getattr(self, name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not (
                    np.isfinite(v) and v > 0):
                raise ValueError(f"Tendon.{name} must be a finite number > 0 or None, got {v!r}")
            object.__setattr__(self, name, float(v))

    @property
    def sections(self):
        """The 0-based indices of the sections the tendon passes."""
        return tuple(range(self.start_section, self.end_section + 1))

    @classmethod
    def paper_actuators(cls, section, radius):
        """The paper's three actuators of one section as tendons (start = end = section, offset
        R, angles beta_j); the tendons only pull, the paper's actuators also push."""
        return [cls(section, float(b), float(radius), start_section=section)
                for b in PAPER_ANGLES]


class TendonMap:
    """The constant matrices of a robot's tendons: G (n_t, 3N), the bending-chart Jacobian of
    the tendon lengths, and C (3N, n_t), per-arc paper-actuator weights with G = C^T J_arc."""

    def __init__(self, tendons, sections, arcs):
        tendons = list(tendons)
        if not tendons:
            raise ValueError("tendons must contain at least one Tendon (or be None)")
        S = len(sections)
        for k, t in enumerate(tendons):
            if not isinstance(t, Tendon):
                raise TypeError(f"tendons[{k}] must be a Tendon, got {type(t).__name__}")
            if t.end_section >= S:
                raise ValueError(f"tendons[{k}].end_section = {t.end_section} must be < the "
                                 f"number of sections ({S})")
        self.tendons = tuple(tendons)
        first_arc = np.concatenate([[0], np.cumsum(arcs)])
        n_arcs = int(first_arc[-1])
        G = np.zeros((len(tendons), 3 * n_arcs))
        C = np.zeros((3 * n_arcs, len(tendons)))
        slack = np.zeros(len(tendons))
        #: per tendon, the arcs it passes in order from the base (the capstan friction's path)
        self.path_arcs = tuple(
            tuple(a for s in t.sections for a in range(first_arc[s], first_arc[s + 1]))
            for t in tendons)
        self.n_arcs = n_arcs
        for k, t in enumerate(tendons):
            for s, b, d in zip(t.sections, t.angle, t.offset):
                R = sections[s].radius
                row = np.array([-d * np.cos(b), -d * np.sin(b), 1.0])
                P = np.stack([-R * np.cos(PAPER_ANGLES), -R * np.sin(PAPER_ANGLES),
                              np.ones(3)], axis=1)           # rows: the paper actuators
                weights = np.linalg.solve(P.T, row)         # row = sum_j weights_j P_j
                for a in range(first_arc[s], first_arc[s + 1]):
                    G[k, 3 * a:3 * a + 3] = row
                    C[3 * a:3 * a + 3, k] = weights
                slack[k] += sections[s].rest_length
            if t.slack_length is not None:
                slack[k] = t.slack_length
        for M in (G, C):
            M.flags.writeable = False
        self.G, self.C = G, C
        self.stiffness = np.array([np.nan if t.stiffness is None else t.stiffness
                                   for t in tendons])
        self.slack_length = slack

    @property
    def n_tendons(self):
        return len(self.tendons)

    def check_tensions(self, name, T):
        """T (..., n_t) finite, >= 0; ValueError naming the tendon and the rule."""
        if not T.shape or T.shape[-1] != self.n_tendons:
            raise ValueError(f"{name} must have shape (..., {self.n_tendons}) (one tension per "
                             f"tendon); got shape {T.shape}")
        bad = np.argwhere(~(T >= 0))
        if bad.size:
            idx = tuple(int(i) for i in bad[0])
            raise ValueError(f"{name}: the tension of tendon {idx[-1]} (tendons[{idx[-1]}]) "
                             f"must be >= 0 (tension >= 0: a tendon can only pull); got "
                             f"{float(T[idx])!r}" + (f" at batch index {idx[:-1]}" if idx[:-1] else ""))
        return T

    def per_arc(self, T):
        """Per-arc paper-actuator forces tau_arc = -C T (..., 3N) from tensions T (..., n_t),
        summed tendon by tendon in their order, as the thin C entry sums them (bit for bit;
        csrc/ccdyn_python.c)."""
        T = np.asarray(T)
        total = T[..., 0, None] * self.C[:, 0]
        for k in range(1, self.n_tendons):
            total = total + T[..., k, None] * self.C[:, k]
        return np.ascontiguousarray(-total)

    def tensions(self, lengths, displacement):
        """T = k_t max(0, l - slack_length + u) of a displacement-controlled drive."""
        if np.isnan(self.stiffness).any():
            k = int(np.argwhere(np.isnan(self.stiffness))[0, 0])
            raise ValueError(f"displacement: tendons[{k}] has no stiffness (Tendon(..., "
                             f"stiffness=k_t) is needed for a displacement-controlled drive)")
        stretch = lengths - self.slack_length + displacement
        return self.stiffness * np.maximum(stretch, 0.0)


#: the smoothing of an arc's bend angle theta = |(tx, ty)| at straight in the capstan friction
#: (rad): theta^2 / sqrt(theta^2 + eps^2), differentiable through straight, within
#: eps^2 / (2 theta) of theta (1e-13 rad at 0.005 rad)
CAPSTAN_EPS = 1e-6


def capstan_factors(tmap, u, friction, motion):
    """The capstan friction along the tendons' routing (docs/tendons.md, Friction along the
    routing): per tendon k and arc a, the tension on arc a over the tension at the base,

        f_ka = exp(-m_k mu_k Theta_ka),   Theta_ka = sum of the bend angles theta_b of the
        arcs b before a on the tendon's path + theta_a / 2 (the angle wrapped up to the
        arc's middle; theta_b = |(tx_b, ty_b)|, smoothed by CAPSTAN_EPS),

    m_k = +1 for a tendon being hauled in (the tension falls from the base towards its end),
    -1 for one being let out (it rises), 0 for none. u: the bending-chart state (3N,).
    Returns f (n_t, n_arcs; 0 on the arcs a tendon does not pass) and its derivative
    df/du (n_t, n_arcs, 3N)."""
    tx, ty = u[0::3], u[1::3]
    squared = tx * tx + ty * ty
    r = np.sqrt(squared + CAPSTAN_EPS ** 2)
    theta = squared / r
    dtheta = np.zeros((tmap.n_arcs, u.size))            # d theta_a / du
    slope = (squared + 2 * CAPSTAN_EPS ** 2) / r ** 3     # d theta / d(tx, ty) = slope (tx, ty)
    idx = np.arange(tmap.n_arcs)
    dtheta[idx, 3 * idx] = slope * tx
    dtheta[idx, 3 * idx + 1] = slope * ty
    f = np.zeros((tmap.n_tendons, tmap.n_arcs))
    df = np.zeros((tmap.n_tendons, tmap.n_arcs, u.size))
    for k, path in enumerate(tmap.path_arcs):
        c = float(motion[k]) * float(friction[k])
        wrapped, dwrapped = 0.0, np.zeros(u.size)
        for a in path:
            Theta = wrapped + 0.5 * theta[a]
            f[k, a] = np.exp(-c * Theta)
            df[k, a] = -c * f[k, a] * (dwrapped + 0.5 * dtheta[a])
            wrapped += theta[a]
            dwrapped = dwrapped + dtheta[a]
    return f, df


def nonnegative_fit(load, J, H):
    """Tensions T >= 0 minimizing |load + J^T T|_{H^-1} per state (the kinetic-energy metric of
    Robot.actuator_fit): scipy.optimize.nnls on the Cholesky-weighted problem.

    load (..., n), J (..., n_t, n), H (..., n, n) -> T (..., n_t)."""
    from scipy.linalg import solve_triangular
    from scipy.optimize import nnls
    shape = np.broadcast_shapes(load.shape[:-1], J.shape[:-2], H.shape[:-2])
    load = np.broadcast_to(load, shape + load.shape[-1:]).reshape(-1, load.shape[-1])
    J = np.broadcast_to(J, shape + J.shape[-2:]).reshape((-1,) + J.shape[-2:])
    H = np.broadcast_to(H, shape + H.shape[-2:]).reshape((-1,) + H.shape[-2:])
    out = np.empty((load.shape[0], J.shape[-2]))
    for b in range(load.shape[0]):
        Lc = np.linalg.cholesky(H[b])                         # H = Lc Lc^T
        A = -solve_triangular(Lc, J[b].T, lower=True)          # |Lc^-1 load - A T|
        rhs = solve_triangular(Lc, load[b], lower=True)
        out[b] = nnls(A, rhs, maxiter=50 * A.shape[1] + 100)[0]
    return out.reshape(shape + (J.shape[-2],))


__all__ = ["Tendon", "TendonMap", "PAPER_ANGLES", "CAPSTAN_EPS", "capstan_factors",
           "nonnegative_fit"]
