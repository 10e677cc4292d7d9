"""The contact of a compiled run: handle.py's ``contact=`` as the flat arrays of
ccdyn_cvode_set_contact and ccdyn_contact_forces (csrc/ccdyn_contact.c, the C evaluation of
ccdyn_gen/model/contact/), and the contact forces at a run's output states.

``contact`` is a ContactModel (its obstacles, law and stations), or a tuple
``(obstacles, law, stations)``: obstacles a Plane, Sphere, Cylinder, Tube or a sequence of
them; law a Contact (None: the defaults); stations a Stations of contact_stations(robot, ...)
(None: the default stations of the robot). None, or no obstacle: no contact.
"""
from dataclasses import dataclass

import numpy as np

from ...model.contact import Contact, ContactModel, Stations, contact_stations
from ...model.contact.obstacles import check_obstacles

#: the obstacle kinds of the C table (CCDYN_OBSTACLE_* in ccdyn_cvode.h)
KINDS = {"plane": 0, "sphere": 1, "cylinder": 2, "tube": 3}
#: doubles per obstacle: [kind, point or centre (3), normal or axis (3), radius, length]
STRIDE = 9


@dataclass(frozen=True, eq=False)
class ContactArrays:
    """The C arrays of a run's contact: obstacles (k, STRIDE), law (5,) [k, p, b, mu, v_s],
    the stations' segment index (m,) intc, slice x (m,), radius (m,) and rest arc length s."""
    obstacles: np.ndarray
    law: np.ndarray
    index: np.ndarray
    x: np.ndarray
    radius: np.ndarray
    s: np.ndarray

    @property
    def n_obstacles(self):
        return len(self.obstacles)

    @property
    def n_stations(self):
        return len(self.index)


def obstacle_row(obstacle):
    """One obstacle's row of the C table."""
    row = np.zeros(STRIDE)
    row[0] = KINDS[obstacle.kind]
    if obstacle.kind == "plane":
        row[1:4], row[4:7] = obstacle.point, obstacle.normal
    elif obstacle.kind == "sphere":
        row[1:4], row[7] = obstacle.center, obstacle.radius
    else:
        row[1:4], row[4:7], row[7] = obstacle.point, obstacle.axis, obstacle.radius
        if obstacle.kind == "cylinder" and obstacle.length is not None:
            row[8] = obstacle.length
    return row


def law_array(law):
    return np.array([law.stiffness, law.exponent, law.damping, law.friction,
                     law.slip_velocity], dtype=float)


def check_contact(robot, contact):
    """contact (the module's docstring) as ContactArrays, or None for no contact;
    TypeError/ValueError naming what is wrong."""
    if contact is None:
        return None
    if isinstance(contact, ContactModel):
        if contact.robot.n_segments != robot.n_segments:
            raise ValueError(f"contact: the ContactModel is of a robot of "
                             f"{contact.robot.n_segments} segments, the run's has "
                             f"{robot.n_segments}")
        obstacles, law, stations = contact.obstacles, contact.contact, contact.stations
    else:
        try:
            obstacles, law, stations = contact
        except (TypeError, ValueError):
            raise TypeError(f"contact must be None, a ContactModel or a tuple (obstacles, "
                            f"law, stations), got {type(contact).__name__}") from None
        obstacles = check_obstacles(obstacles)
        law = Contact() if law is None else law
        if not isinstance(law, Contact):
            raise TypeError(f"contact: law must be a Contact or None, got "
                            f"{type(law).__name__}")
        stations = contact_stations(robot) if stations is None else stations
        if not isinstance(stations, Stations):
            raise TypeError(f"contact: stations must be a Stations (contact_stations) or None, "
                            f"got {type(stations).__name__}")
        if len(stations) and int(np.max(stations.index)) >= robot.n_segments:
            raise ValueError(f"contact: the stations' segment index must lie in "
                             f"[0, {robot.n_segments - 1}], got {stations.index.tolist()}")
    if not obstacles or not len(stations):
        return None
    return ContactArrays(
        obstacles=np.ascontiguousarray([obstacle_row(o) for o in obstacles], dtype=float),
        law=law_array(law), index=np.ascontiguousarray(stations.index, dtype=np.intc),
        x=np.ascontiguousarray(stations.x, dtype=float),
        radius=np.ascontiguousarray(stations.radius, dtype=float),
        s=np.array(stations.s, dtype=float))


def set_contact(lib, ffi, run, arrays):
    """ccdyn_cvode_set_contact of ContactArrays: its status."""
    ptr = ffi.from_buffer
    return lib.ccdyn_cvode_set_contact(
        run, arrays.n_obstacles, ptr("double[]", arrays.obstacles), ptr("double[]", arrays.law),
        arrays.n_stations, ptr("int[]", arrays.index), ptr("double[]", arrays.x),
        ptr("double[]", arrays.radius))


def _call_head(loaded, robot, q, qd, arrays):
    """What ccdyn_contact_forces and ccdyn_contact_derivatives take first (the robot, the
    states, the obstacles and the stations): (lib, ptr, (B, n, k, m), arguments; each
    from_buffer pointer keeps its array alive)."""
    ffi, lib = loaded.ffi, loaded.lib
    ptr = ffi.from_buffer
    q = np.ascontiguousarray(np.atleast_2d(q), dtype=float)
    qd = np.ascontiguousarray(np.atleast_2d(qd), dtype=float)
    params = np.ascontiguousarray(robot.params, dtype=float)
    B, n = q.shape
    k, m = arrays.n_obstacles, arrays.n_stations
    head = (robot.n_segments, B, ptr("double[]", q), ptr("double[]", qd),
            ptr("double[]", params), k, ptr("double[]", arrays.obstacles),
            ptr("double[]", arrays.law), m, ptr("int[]", arrays.index),
            ptr("double[]", arrays.x), ptr("double[]", arrays.radius))
    return lib, ptr, (B, n, k, m), head


def contact_forces(loaded, robot, q, qd, arrays):
    """ccdyn_contact_forces at the states q, qd (B, n): dict(s (m,), gen (B, n), force
    (B, m, 3), normal_force (B, k, m), gap (B, k, m), touching (B, k, m) bool (f_n > 0):
    ContactForces' fields, from C). ValueError with the C status when it fails."""
    lib, ptr, (B, n, k, m), head = _call_head(loaded, robot, q, qd, arrays)
    gen, force = np.empty((B, n)), np.empty((B, m, 3))
    normal_force, gap = np.empty((B, k, m)), np.empty((B, k, m))
    work = np.empty(max(lib.ccdyn_contact_work_size(robot.n_segments, k, m), 1))
    status = lib.ccdyn_contact_forces(
        *head, ptr("double[]", gen), ptr("double[]", force), ptr("double[]", normal_force),
        ptr("double[]", gap), ptr("double[]", work))
    if status != 0:
        from ...backends import errors
        raise ValueError(f"the contact forces failed (ccdyn_contact_forces): "
                         f"{errors.ERRORS.get(status, status)}")
    return dict(s=arrays.s, gen=gen, force=force, normal_force=normal_force, gap=gap,
                touching=normal_force > 0.0)


def contact_derivatives(loaded, robot, q, qd, arrays):
    """ccdyn_contact_derivatives at the states q, qd (B, n): dict(gen (B, n), dq (B, n, n),
    dqd (B, n, n)), Q_c and its derivatives as the loop's analytic Jacobian takes them (the
    law's and the station Jacobians' derivatives analytic). ValueError with the C
    status when it fails."""
    lib, ptr, (B, n, k, m), head = _call_head(loaded, robot, q, qd, arrays)
    gen, dq, dqd = np.empty((B, n)), np.empty((B, n, n)), np.empty((B, n, n))
    work = np.empty(max(lib.ccdyn_contact_work_size(robot.n_segments, k, m), 1))
    status = lib.ccdyn_contact_derivatives(
        *head, ptr("double[]", gen), ptr("double[]", dq), ptr("double[]", dqd), ptr("double[]", work))
    if status != 0:
        from ...backends import errors
        raise ValueError(f"the contact's derivatives failed (ccdyn_contact_derivatives): "
                         f"{errors.ERRORS.get(status, status)}")
    return dict(gen=gen, dq=dq, dqd=dqd)
