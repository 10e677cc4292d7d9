"""Trajectories: the Trajectory a simulation returns, its files (.npz, .csv), comparisons and
energy bookkeeping. Works on arrays only (no solver, no plotting).

    traj.save("run.npz"); Trajectory.load("run.npz")
    relative_error(traj.t, traj.q, ref.t, ref.q)
"""
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


def relative_error(t, q, t_ref, q_ref, coordinates="paper"):
    """Error of a trajectory q(t) against a reference, as used to choose the solver:

        max over coordinates k of  max_t |q_k(t) - q_ref,k(t)| / max_t |q_ref,k(t)|

    (q_ref interpolated linearly onto t when the grids differ; both are normally on the
    same output grid). Coordinates only, not velocities. A coordinate that stays below 1 %
    of the largest of its kind in the reference (tx of a planar motion in the bending chart)
    is measured against that 1 % (kinds: angles theta, phi or tx, ty; lengths r or L).
    """
    q, q_ref = np.asarray(q), np.asarray(q_ref)
    if len(t) != len(t_ref) or not np.allclose(t, t_ref, rtol=0, atol=1e-12):
        q_ref = np.stack([np.interp(t, t_ref, q_ref[:, k]) for k in range(q_ref.shape[1])],
                         axis=1)
    scale = np.max(np.abs(q_ref), axis=0)
    kinds = ((0, 1), (2,)) if coordinates == "bending" else ((0, 2), (1,))
    floor = np.zeros_like(scale)
    for kind in kinds:
        cols = np.concatenate([np.arange(k, scale.size, 3) for k in kind])
        floor[cols] = scale[cols].max()
    scale = np.maximum(scale, 1e-2 * floor)
    return float(np.max(np.max(np.abs(q - q_ref), axis=0) / scale))


CHART_COORDINATES = {"paper": ("theta", "r", "phi"), "bending": ("tx", "ty", "L")}


def column_names(n_segments, coordinates="paper"):
    """The CSV columns: t, theta_1, r_1, phi_1, ..., thetadot_1, ..., tau_1, ..., energy
    (coordinates "bending": tx_1, ty_1, L_1, ..., txdot_1, ...)."""
    names = CHART_COORDINATES[coordinates]
    coords = [f"{c}_{i}" for i in range(1, n_segments + 1) for c in names]
    rates = [f"{c}dot_{i}" for i in range(1, n_segments + 1) for c in names]
    taus = [f"tau_{k}" for k in range(1, 3 * n_segments + 1)]
    return ["t"] + coords + rates + taus + ["energy"]


#: the contact records a trajectory with obstacles has (None without)
CONTACT = ("contact_s", "contact_forces", "contact_touching", "contact_gap",
           "contact_penetration", "contact_potential")

_META_FIELDS = ("case", "robot", "n_rhs", "n_calls", "n_steps", "wall_time", "status", "message",
                "solver", "duration", "notes", "stats")


class _EnergyArray:
    """A Trajectory's energy, kinetic or potential array. simulate hands a trajectory an energy
    source (a function returning (kinetic, potential) at the samples) instead of the arrays,
    so that a run whose energy is never looked at does not pay for it; the first access of
    any of the three evaluates the source once and keeps the arrays."""

    def __set_name__(self, owner, name):
        self.slot = "_" + name

    def __get__(self, obj, objtype=None):
        if obj is None:
            return None   # the dataclass default
        values = obj.__dict__
        source = values.get("_energy_source")
        if source is not None:
            kinetic, potential = source()
            values["_kinetic"], values["_potential"] = kinetic, potential
            values["_energy"] = kinetic + potential
            del values["_energy_source"]
        return values.get(self.slot)

    def __set__(self, obj, value):
        obj.__dict__[self.slot] = value


@dataclass
class Trajectory:
    """A simulated trajectory sampled at K times.

    t (K,); q, qd, tau (K, 3N): coordinates, rates and actuator forces tau_act(t, q, qd);
    energy (K,): total energy T + V (kinetic, potential separately in .kinetic, .potential).
    Metadata: case (name or None), robot (robot_description dict), n_rhs (number of states
    at which the forward dynamics was evaluated), n_calls (number of calls of the right-hand
    side; smaller than n_rhs when an implicit method of solve_ivp evaluates its
    finite-difference Jacobian in one batched call), n_steps (accepted solver steps), wall_time
    (s), status (0: reached the end; 1: stopped at the edge of the valid region; -1: the
    solver, the dynamics or a callable failed; -2: not run, its chunk lost by an executor),
    message, solver (integrator, method and options), duration
    (requested, s), notes (summaries of the warnings the dynamics issued, e.g. an
    ill-conditioned mass matrix near straight), stats (the integrator's own counters: CVODE's
    steps, rhs evaluations, error test failures, ...; solve_ivp's nfev, njev, nlu).
    base_rotation (K, 3, 3), base_position (K, 3): the base pose at each sample when the base
    moved (simulate's base_motion returning a pose; ccdyn_gen/simulation/loads.py), else None (the pose
    is robot["base_rotation"], robot["base_position"]); robot.at_base_pose(R, p) is the robot
    at one sample (its backbone, energy). Saved in .npz, not in .csv.
    With obstacles (docs/contact.md), else None: contact_s (m,) the contact stations' rest
    arc lengths; per sample contact_forces (K, m, 3) each station's contact force (world, N),
    contact_touching (K, m) which stations touch, contact_gap (K, m) the gap to the nearest
    obstacle (m, negative inside), contact_penetration (K, m) (m) and contact_potential (K,)
    the contact's elastic energy (J; energy + contact_potential is the energy of the robot
    with its contact). Saved in .npz, not in .csv.
    """
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    energy: np.ndarray = _EnergyArray()
    kinetic: np.ndarray = _EnergyArray()
    potential: np.ndarray = _EnergyArray()
    case: str = None
    robot: dict = field(default_factory=dict)
    n_rhs: int = 0
    n_calls: int = 0
    n_steps: int = 0
    wall_time: float = 0.0
    status: int = 0
    message: str = ""
    solver: dict = field(default_factory=dict)
    duration: float = None
    notes: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    base_rotation: np.ndarray = None
    base_position: np.ndarray = None
    contact_s: np.ndarray = None
    contact_forces: np.ndarray = None
    contact_touching: np.ndarray = None
    contact_gap: np.ndarray = None
    contact_penetration: np.ndarray = None
    contact_potential: np.ndarray = None

    #: what each status means, for repr
    STATUS = {0: "reached the end", 1: "stopped at the edge of the valid region",
              -1: "the solver or the dynamics failed"}

    def __repr__(self):
        """One line: the case, the robot's size and chart, the samples, the time span and
        the status (not the arrays)."""
        q = np.asarray(self.q)
        t = np.asarray(self.t)
        segments = q.shape[1] // 3 if q.ndim == 2 else 0
        chart = self.robot.get("coordinates") if isinstance(self.robot, dict) else None
        size = f"{segments} segment(s)" + (f", {chart} chart" if chart else "")
        span = f"t = {t[0]:g} to {t[-1]:g} s" if t.size else "no times"
        meaning = self.STATUS.get(self.status, "unknown status")
        case = f"{self.case!r}, " if self.case else ""
        return (f"Trajectory({case}{size}, {t.size} samples, {span}, status {self.status}: "
                f"{meaning})")

    def __getstate__(self):   # a pickled trajectory carries its energy, not its source
        self.energy
        return self.__dict__

    @property
    def moving_base(self):
        """True when the base pose changes along the trajectory (base_rotation is per sample)."""
        return self.base_rotation is not None

    @property
    def success(self):
        return self.status == 0

    @property
    def n_segments(self):
        return self.q.shape[1] // 3

    @property
    def coordinates(self):
        """The chart of q: "paper" (theta, r, phi) or "bending" (tx, ty, L)."""
        return (self.robot or {}).get("coordinates", "paper")

    @property
    def kappa(self):
        """Curvatures kappa_i = 1 / r_i (bending chart: hypot(tx, ty) / L), shape (K, N)."""
        if self.coordinates == "bending":
            return np.hypot(self.q[:, 0::3], self.q[:, 1::3]) / self.q[:, 2::3]
        return 1.0 / self.q[:, 1::3]

    @property
    def real_time_factor(self):
        """Simulated time per wall-clock second (> 1: faster than real time)."""
        span = float(self.t[-1] - self.t[0]) if len(self.t) else 0.0
        return span / self.wall_time if self.wall_time > 0 else math.inf

    def save(self, path):
        """Write .npz (exact, with metadata) or .csv (header row + %.17g floats) by suffix."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".npz":
            meta = {name: getattr(self, name) for name in _META_FIELDS}
            arrays = dict(t=self.t, q=self.q, qd=self.qd, tau=self.tau, energy=self.energy)
            for name in ("kinetic", "potential", "base_rotation", "base_position") + CONTACT:
                if getattr(self, name) is not None:
                    arrays[name] = getattr(self, name)
            np.savez(path, metadata=np.array(json.dumps(meta, default=_json_default)), **arrays)
        elif suffix == ".csv":
            data = np.column_stack([self.t, self.q, self.qd, self.tau, self.energy])
            header = ",".join(column_names(self.n_segments, self.coordinates))
            np.savetxt(path, data, delimiter=",", fmt="%.17g", header=header, comments="")
        else:
            raise ValueError(f"unknown trajectory format {path.suffix!r}: use .npz or .csv")
        return path

    @classmethod
    def load(cls, path):
        """Read a trajectory written by :meth:`save` (.npz or .csv)."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["metadata"]))
                arrays = {k: data[k] for k in data.files if k != "metadata"}
            return cls(**arrays, **{k: v for k, v in meta.items() if k in _META_FIELDS})
        if suffix == ".csv":
            with open(path) as fh:
                header = fh.readline().strip().split(",")
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
            n = (len(header) - 2) // 3
            chart = next((c for c in CHART_COORDINATES if len(header) == 3 * n + 2
                          and not n % 3 and header == column_names(n // 3, c)), None)
            if chart is None:
                raise ValueError(f"{path}: not a ccdyn trajectory CSV (header {header[:4]}...)")
            return cls(t=data[:, 0], q=data[:, 1:1 + n], qd=data[:, 1 + n:1 + 2 * n],
                       tau=data[:, 1 + 2 * n:1 + 3 * n], energy=data[:, -1],
                       robot={} if chart == "paper" else {"coordinates": chart})
        raise ValueError(f"unknown trajectory format {path.suffix!r}: use .npz or .csv")


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, type):
        return obj.__name__
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


# ---- energy bookkeeping --------------------------------------------------------------------
def actuator_lengths(robot, q):
    """The actuators' lengths, shape (..., 3S) for S sections: per section the sum over its
    arcs of l_ij = theta_i (r_i - R_i cos(2 pi j / 3 - phi_i - pi / 6)) (docs/model.md); in
    the bending chart (robot.coordinates == "bending") l_ij = L_i - R_i (tx_i cos b_j +
    ty_i sin b_j), b_j = 2 pi j / 3 - pi / 6 (the same lengths). Unlike
    robot.actuator_lengths it takes any q (NaN rows give NaN). A robot with tendons: the
    tendon lengths (..., n_t) (docs/model.md, Tendons)."""
    q = np.asarray(q, dtype=float)
    if getattr(robot, "tendons", None) is not None:
        a, b, c = q[..., 0::3], q[..., 1::3], q[..., 2::3]
        if getattr(robot, "coordinates", "paper") != "bending":   # (theta, r, phi) -> u
            a, b, c = a * np.cos(c), a * np.sin(c), a * b
        u = np.stack([a, b, c], axis=-1).reshape(q.shape)
        return u @ robot._tendon_map.G.T
    R = np.array([seg.radius for seg in robot.segments])
    j = np.arange(1, 4)
    if getattr(robot, "coordinates", "paper") == "bending":
        tx, ty, L = q[..., 0::3, None], q[..., 1::3, None], q[..., 2::3, None]
        b = 2 * np.pi * j / 3 - np.pi / 6
        lengths = L - R[:, None] * (tx * np.cos(b) + ty * np.sin(b))
    else:
        theta, r, phi = q[..., 0::3], q[..., 1::3], q[..., 2::3]
        lengths = theta[..., None] * (r[..., None] - R[:, None] * np.cos(
            2 * np.pi * j / 3 - phi[..., None] - np.pi / 6))
    arcs = tuple(getattr(robot, "arcs", None) or (1,) * lengths.shape[-2])
    if len(arcs) != lengths.shape[-2]:   # sum each section's arcs
        lengths = np.add.reduceat(lengths, np.cumsum((0,) + arcs[:-1]), axis=-2)
    return lengths.reshape(q.shape[:-1] + (3 * len(arcs),))


def energy_drift(robot, traj, tau_act=None):
    """max_t |E'(t) - E'(0)| with E' = T + V - tau_act . l(q): conserved when the damping is
    zero and tau_act is constant (J_act^T tau_act is then the gradient of tau_act . l)."""
    e = np.asarray(traj.energy, dtype=float)
    if tau_act is not None:
        e = e - actuator_lengths(robot, traj.q) @ np.asarray(tau_act, dtype=float)
    return float(np.max(np.abs(e - e[0]))) if len(e) else 0.0
