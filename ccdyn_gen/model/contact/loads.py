"""Contact as a load: what the Robot methods run when obstacles act (docs/contact.md).

A robot's obstacles (``Robot(..., obstacles=[...], contact=Contact(...),
contact_stations=None, contact_radius=None)``), or those a call names (``obstacles=``: None
the robot's, [] none), make a :class:`ContactModel`. Its generalized force Q_c = sum J_v^T f
acts on the robot like the loads along the backbone (model/point_loads.py): it enters
generalized_forces as -Q_c, forward_dynamics as +H^-1 Q_c, with its (piecewise) derivatives
by q and qd. :func:`resolve` gives the Robot methods one object for both, a
:class:`ContactLoads` (the interface of point_loads.StationLoads), so that the methods'
load paths (point_loads.inverse_dynamics, forward_dynamics, ... and statics, simulate) carry
the contact unchanged.
"""
import copy

import numpy as np

from .. import point_loads
from .law import Contact
from .model import ContactModel, contact_stations
from .obstacles import check_obstacles


def check_robot_contact(robot, obstacles, contact, stations_per_arc, radius):
    """The Robot constructor's contact options, checked: (obstacles tuple, Contact,
    stations_per_arc, radius) (the stations are checked by building them)."""
    obstacles = tuple(check_obstacles(() if obstacles is None else obstacles))
    if contact is None:
        contact = Contact()
    if not isinstance(contact, Contact):
        raise TypeError(f"contact must be a Contact (the contact law's parameters), got "
                        f"{type(contact).__name__}")
    try:
        contact_stations(robot, stations_per_arc, radius)
    except (TypeError, ValueError) as exc:
        message = str(exc)
        for name, keyword in (("stations_per_arc", "contact_stations"),
                              ("radius", "contact_radius")):
            if message.startswith(name):
                message = keyword + message[len(name):]
        raise type(exc)(message) from None
    if stations_per_arc is not None and not isinstance(stations_per_arc, (int, np.integer)):
        stations_per_arc = tuple(int(n) for n in stations_per_arc)
    elif stations_per_arc is not None:
        stations_per_arc = int(stations_per_arc)
    return obstacles, contact, stations_per_arc, None if radius is None else float(radius)


def contact_model(robot, obstacles=None):
    """The ContactModel of a call on ``robot`` (obstacles None: the robot's own, kept on the
    robot once made; a list: those), or None when no obstacle acts."""
    own = obstacles is None
    obstacles = robot.obstacles if own else tuple(check_obstacles(obstacles))
    if not obstacles:
        return None
    if own:
        cached = robot.__dict__.get("_contact_model")
        if cached is not None and cached.robot is robot:
            return cached
    model = ContactModel(robot, obstacles, robot.contact, robot.contact_stations,
                         robot.contact_radius)
    if own:
        robot.__dict__["_contact_model"] = model
    return model


class ContactLoads:
    """Loads along the backbone (a point_loads.StationLoads, or None) and a ContactModel,
    acting on a robot together; the interface of StationLoads (generalized_force,
    derivatives, guarded, matches, ...). The contact is a function of the state, so the
    whole is never ``constant``."""

    constant = False
    position_dependent = True

    def __init__(self, station, model):
        self.station = station if station is not None and len(station) else None
        self.model = model

    @property
    def loads(self):
        return () if self.station is None else self.station.loads

    @property
    def groups(self):
        return () if self.station is None else self.station.groups

    @property
    def obstacles(self):
        return self.model.obstacles

    @property
    def _on_bad_return(self):
        return None if self.station is None else self.station._on_bad_return

    def __len__(self):
        return (0 if self.station is None else len(self.station)) + len(self.model.stations)

    def guarded(self, on_call_error, on_bad_return):
        out = copy.copy(self)
        if self.station is not None:
            out.station = self.station.guarded(on_call_error, on_bad_return)
        return out

    def matches(self, robot):
        return self.model.robot is robot and (self.station is None
                                              or self.station.matches(robot))

    def on(self, robot):
        """The same loads and obstacles on another robot (its chart, its arcs' chain)."""
        if self.matches(robot):
            return self
        station = None if self.station is None else point_loads.prepare(robot, self.station)
        m = self.model
        per_arc = m.stations.per_arc
        if len(per_arc) != robot.n_segments:
            raise ValueError(f"obstacles: contact stations made for {len(per_arc)} arcs, the "
                             f"robot has {robot.n_segments}")
        own = np.repeat([seg.radius for seg in robot.segments], per_arc)
        radius = None if np.array_equal(own, m.stations.radius) else float(m.stations.radius[0])
        model = ContactModel(robot, m.obstacles, m.contact, per_arc, radius)
        return ContactLoads(station, model)

    def _velocity(self, q, qd):
        return np.zeros(np.shape(q)) if qd is None else qd

    def generalized_force(self, robot, t, q, qd=None):
        """tau_ext of the loads plus Q_c of the contact (..., n), acting on the robot."""
        Q = self.model.generalized_force(q, self._velocity(q, qd))
        if self.station is None:
            return Q
        return self.station.generalized_force(robot, t, q, qd) + Q

    def derivatives(self, robot, t, q, qd=None):
        """(d/dq, d/dqd) of generalized_force, each (..., n, n): the loads' and the
        contact's (exact on the active set at the state)."""
        _, dq, dqd, _ = self.model.derivatives(q, self._velocity(q, qd))
        if self.station is None:
            return dq, dqd
        sq, sqd = self.station.derivatives(robot, t, q, qd)
        return sq + dq, sqd + dqd

    def describe(self):
        """JSON-able description of the obstacles and the law (a trajectory's solver record)."""
        return describe(self.model)


def describe(model):
    """The obstacles, the law and the stations of a ContactModel as JSON-able dicts."""
    from dataclasses import asdict
    return {"obstacles": [obstacle_table(o) for o in model.obstacles],
            "contact": asdict(model.contact),
            "stations_per_arc": list(model.stations.per_arc)}


def obstacle_table(obstacle):
    """An obstacle as a robot file's [[obstacles]] table: {"type": kind, key: value...}."""
    from dataclasses import fields
    table = {"type": obstacle.kind}
    for f in fields(obstacle):
        value = getattr(obstacle, f.name)
        if value is not None:
            table[f.name] = (np.asarray(value, dtype=float).tolist() if np.ndim(value)
                             else float(value))
    return table


def resolve(robot, loads, obstacles=None):
    """What a Robot method applies: None (no load, no obstacle), a StationLoads (loads
    only; point_loads.resolve) or a ContactLoads (obstacles, with the loads if any).
    A ContactLoads given as loads is taken as it is (on this robot)."""
    if isinstance(loads, ContactLoads):
        return loads.on(robot)
    station = point_loads.resolve(robot, loads)
    model = contact_model(robot, obstacles)
    if model is None:
        return station
    return ContactLoads(station, model)




class Linearization(tuple):
    """Robot.linearize's (A, B) or (A, B, E) with contact: the same tuple, and the active set
    it holds: ``touching`` (..., m) bool (a station touches some obstacle at the point),
    ``s`` (m,) the stations' rest arc lengths, ``contact`` the ContactForces record. The
    linearization is valid while no station touches or leaves (the law is piecewise)."""

    def __new__(cls, parts, record):
        out = super().__new__(cls, parts)
        out.contact = record
        out.touching = record.touching.any(axis=-2)
        out.s = record.s
        return out

    def __reduce__(self):
        return (Linearization, (tuple(self), self.contact))


def linearization(robot, parts, q, qd, loads, obstacles):
    """parts as they are without contact, else a Linearization with the active set at
    (q, qd)."""
    if obstacles is None and not robot.obstacles and not isinstance(loads, ContactLoads):
        return parts
    acting = resolve(robot, loads, obstacles)
    if not isinstance(acting, ContactLoads):
        return parts
    return Linearization(parts, acting.model.evaluate(q, qd))


__all__ = ["ContactLoads", "Linearization", "check_robot_contact", "contact_model",
           "describe", "linearization", "obstacle_table", "resolve"]
