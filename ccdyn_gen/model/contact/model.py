"""Contact of a robot with obstacles: the stations, the forces per station, the generalized
force J^T f and its derivatives by q and qd (docs/contact.md).

The robot's surface is swept by spheres of its cross-section radius rho centred at stations
along the backbone (a fixed number per arc, :func:`contact_stations`). Each station k and
obstacle j make one contact with the force f_jk of Contact.forces (law.py): a world force at
the station, no moment (a sphere touches at one point on the line of its centre). The
station's force f_k = sum_j f_jk enters the equations of motion as the generalized force

    Q_c(q, qd) = sum_k J_v(s_k)^T f_k,   generalized_forces(q, qd, qdd) = J_act^T tau + Q_c

(J_v: rows 0-2 of the geometric Jacobian, Robot.jacobian; the base at rest). Its derivatives,
piecewise on the active set at the state (law.py), are

    dQ_c/dqd = sum_k J_v^T (df/dv) J_v
    dQ_c/dq  = sum_k J_v^T (df/dx) J_v + J_v^T (df/dv) (dJ_v/dq qd) + (dJ_v/dq)^T f

with dJ_v/dq from backends/numpy/kinematics.jacobian_derivative (for the touching stations
only).
"""
import math
import numbers
from dataclasses import dataclass

import numpy as np

from ...backends.numpy.kinematics import jacobian_derivative
from ...core import stations as core_stations
from ...core import validation
from .law import Contact
from .obstacles import check_obstacles

#: the most stations per arc accepted
MAX_STATIONS_PER_ARC = 1000


def default_stations_per_arc(rest_length, radius):
    """ceil(L0 / rho): enough that neighbouring stations' spheres overlap (spacing <= rho)."""
    return max(1, math.ceil(rest_length / radius - 1e-9))


@dataclass(frozen=True, eq=False)
class Stations:
    """The contact stations of a robot: rest arc lengths s (m,) from the base (m), each arc's
    stations at x = 1/n, 2/n, ..., 1 (its end, not its start: the base does not move and the
    start of an arc is the end of the one before), their segment index and slice x (m,), the
    spheres' radii (m,) and the number per arc."""
    s: np.ndarray
    index: np.ndarray
    x: np.ndarray
    radius: np.ndarray
    per_arc: tuple

    def __len__(self):
        return len(self.s)


def _radius(value):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"radius must be a real number (the robot's cross-section radius for "
                        f"contact, m) or None (each arc's segment radius), got "
                        f"{type(value).__name__}")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"radius must be finite and > 0 (the robot's cross-section radius for "
                         f"contact, m), got {value!r}")
    return float(value)


def contact_stations(robot, stations_per_arc=None, radius=None):
    """The contact stations of ``robot``: ``stations_per_arc`` on each arc (None: the default
    ceil(L0 / rho) of each arc; an integer for every arc; or one integer per arc, 1 to
    MAX_STATIONS_PER_ARC), with spheres of ``radius`` (None: each arc's segment radius; else
    a number > 0 for all, in m)."""
    arcs = robot.segments
    lengths = robot.rest_lengths()
    rho = (np.array([seg.radius for seg in arcs]) if radius is None
           else np.full(len(arcs), _radius(radius)))
    per_arc = stations_per_arc
    if per_arc is None:
        counts = [default_stations_per_arc(L0, r) for L0, r in zip(lengths, rho)]
    else:
        values = [per_arc] * len(arcs) if isinstance(per_arc, numbers.Integral) else per_arc
        try:
            values = list(values)
        except TypeError:
            values = None
        if (values is None or len(values) != len(arcs)
                or not all(isinstance(n, numbers.Integral) and not isinstance(n, bool)
                           and 1 <= n <= MAX_STATIONS_PER_ARC for n in values)):
            raise ValueError(f"stations_per_arc must be an integer in 1..{MAX_STATIONS_PER_ARC} "
                             f"or a sequence of {len(arcs)} such integers (one per arc), got "
                             f"{per_arc!r}")
        counts = [int(n) for n in values]
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    s = np.concatenate([start + L0 * np.arange(1, n + 1) / n
                        for start, L0, n in zip(starts, lengths, counts)])
    index, x, _ = core_stations.locate(s, lengths, "stations")
    return Stations(s=s, index=index, x=x, radius=np.repeat(rho, counts),
                    per_arc=tuple(counts))


@dataclass(frozen=True, eq=False)
class ContactForces:
    """What the contact does at a state: per station (m stations) and obstacle (k).

    s (m,): the stations' rest arc lengths; force (..., m, 3): each station's total contact
    force (world frame, N), acting at the station (no moment); normal_force (..., k, m): f_n
    of each obstacle on each station (N, >= 0); gap (..., k, m): the signed gap (m);
    penetration (..., k, m): max(0, -gap) (m); touching (..., k, m): the active set (gap < 0
    and f_n > 0)."""
    s: np.ndarray
    force: np.ndarray
    normal_force: np.ndarray
    gap: np.ndarray
    penetration: np.ndarray
    touching: np.ndarray

    @property
    def wrench(self):
        """(..., m, 6): [force, moment] per station, world frame (the moment is zero)."""
        return np.concatenate([self.force, np.zeros_like(self.force)], axis=-1)

    @property
    def total(self):
        """(..., 3): the sum of the contact forces on the robot."""
        return self.force.sum(axis=-2)


class ContactModel:
    """The contact of ``robot`` with ``obstacles`` (a Plane, Sphere, Cylinder, Tube or a
    sequence of them) under the law ``contact`` (a Contact; None: the defaults), at
    ``stations_per_arc`` stations per arc with spheres of ``radius`` (contact_stations).

    Every method takes states with optional leading batch axes, (..., n) (checked as the
    robot's own methods check them). The base is at rest (a moving base's velocity is not in
    J qd).
    """

    def __init__(self, robot, obstacles, contact=None, stations_per_arc=None, radius=None):
        # a Robot by its interface (robot.py imports this package: no import of it here)
        if not all(hasattr(robot, name) for name in ("_backend", "params", "segments",
                                                     "rest_lengths", "coordinates")):
            raise TypeError(f"robot must be a Robot, got {type(robot).__name__}")
        if contact is None:
            contact = Contact()
        if not isinstance(contact, Contact):
            raise TypeError(f"contact must be a Contact, got {type(contact).__name__}")
        self.robot = robot
        self.obstacles = tuple(check_obstacles(obstacles))
        self.contact = contact
        self.stations = contact_stations(robot, stations_per_arc, radius)

    def __repr__(self):
        return (f"ContactModel({len(self.obstacles)} obstacle(s), {len(self.stations)} "
                f"stations, {self.contact})")

    def _states(self, q, qd):
        r = self.robot
        return validation.states(r.n_dof, r.n_segments, ("q", "qd"), (q, qd), r.coordinates)

    def _kinematics(self, q, qd):
        """Station positions (..., m, 3), J_v (..., m, 3, n) and velocities (..., m, 3), from
        one pass of the robot's backend over the stations (what Robot.pose and
        Robot.jacobian each evaluate)."""
        st = self.stations
        position, _, J = self.robot._backend.stations(q, self.robot.params, st.index, st.x,
                                                      True)
        Jv = J[..., :3, :]
        velocity = np.einsum("...mrn,...n->...mr", Jv, qd)
        return position, Jv, velocity

    def _contacts(self, position, velocity, derivatives):
        """Per obstacle (axis -2 of the station axis): gap, f_n, active (..., k, m) and the
        station forces summed over the obstacles, (..., m, 3); with derivatives also the
        summed df/dx and df/dv (..., m, 3, 3)."""
        batch = position.shape[:-1]                                 # (..., m)
        gap = np.empty(batch[:-1] + (len(self.obstacles),) + batch[-1:])
        fn, active = np.zeros_like(gap), np.zeros(gap.shape, dtype=bool)
        force = np.zeros(position.shape)
        df_dx, df_dv = np.zeros(position.shape + (3,)), np.zeros(position.shape + (3,))
        for j, obstacle in enumerate(self.obstacles):
            gap[..., j, :], normal, dnormal = obstacle.geometry(position, self.stations.radius)
            out = self.contact.forces(gap[..., j, :], normal, dnormal, velocity, derivatives)
            force += out[0]
            fn[..., j, :], active[..., j, :] = out[1], out[2]
            if derivatives:
                df_dx += out[3]
                df_dv += out[4]
        validation.check_result("contact forces", force)
        record = ContactForces(s=self.stations.s, force=force, normal_force=fn, gap=gap,
                               penetration=np.maximum(-gap, 0.0), touching=active)
        return (record, df_dx, df_dv) if derivatives else record

    def evaluate(self, q, qd):
        """The contact at (q, qd): a ContactForces record."""
        q, qd = self._states(q, qd)
        position, _, velocity = self._kinematics(q, qd)
        return self._contacts(position, velocity, False)

    def generalized_force(self, q, qd):
        """Q_c = sum_k J_v(s_k)^T f_k (..., n): the contact's generalized force, on the
        actuators' side of the equation of motion (it adds to J_act^T tau_act)."""
        q, qd = self._states(q, qd)
        position, Jv, velocity = self._kinematics(q, qd)
        force = self._contacts(position, velocity, False).force
        return validation.check_result("contact generalized force",
                                       np.einsum("...mrn,...mr->...n", Jv, force))

    def potential(self, q):
        """The normal forces' elastic energy sum k d^(p+1) / (p+1) (J), (...): its gradient
        is -Q_c when the damping and the friction are zero."""
        (q,) = validation.states(self.robot.n_dof, self.robot.n_segments, ("q",), (q,),
                                 self.robot.coordinates)
        position = self.robot.pose(q, self.stations.s)[0]
        total = np.zeros(q.shape[:-1])
        for obstacle in self.obstacles:
            gap = obstacle.geometry(position, self.stations.radius)[0]
            total = total + self.contact.potential(gap).sum(axis=-1)
        return total

    def derivatives(self, q, qd):
        """(Q_c (..., n), dQ_c/dq (..., n, n), dQ_c/dqd (..., n, n), record): entry [r, c] =
        d Q_r / d x_c, exact on the active set at the state (record.touching), which the
        derivatives take as fixed (piecewise: the law switches where a station touches or
        leaves, or its normal force reaches zero)."""
        q, qd = self._states(q, qd)
        position, Jv, velocity = self._kinematics(q, qd)
        record, df_dx, df_dv = self._contacts(position, velocity, True)
        force = record.force
        Q = np.einsum("...mrn,...mr->...n", Jv, force)
        dQ_dqd = np.einsum("...mra,...mrs,...msb->...ab", Jv, df_dv, Jv)
        dQ_dq = np.einsum("...mra,...mrs,...msb->...ab", Jv, df_dx, Jv)
        touching = record.touching.any(axis=-2)                      # (..., m)
        busy = np.nonzero(touching.reshape(-1, touching.shape[-1]).any(axis=0))[0]
        if busy.size:
            dJ = jacobian_derivative(q, self.robot.params, self.stations.index[busy],
                                     self.stations.x[busy])[..., :3, :, :]   # (..., b, 3, n, n)
            dv_dq = np.einsum("...brac,...a->...brc", dJ, qd)      # (dJ_v/dq) qd
            dQ_dq = dQ_dq + np.einsum("...bra,...brs,...bsc->...ac", Jv[..., busy, :, :],
                                      df_dv[..., busy, :, :], dv_dq)
            dQ_dq = dQ_dq + np.einsum("...brac,...br->...ac", dJ, force[..., busy, :])
        for name, value in (("Q_c", Q), ("dQ_c/dq", dQ_dq), ("dQ_c/dqd", dQ_dqd)):
            validation.check_result(f"contact derivatives ({name})", value)
        return Q, dQ_dq, dQ_dqd, record
