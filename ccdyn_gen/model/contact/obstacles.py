"""Obstacles for contact: a plane, a sphere, a peg (a cylinder, infinite or capped) and a tube.

Each obstacle is a fixed rigid solid in the world frame. ``geometry(points, radius)`` gives,
for stations at ``points`` (..., m, 3) carrying spheres of the robot's cross-section radius
``radius`` (a number or (m,)), vectorized over every axis:

- ``gap`` (..., m): the signed distance from the station's sphere to the obstacle's surface,
  the distance from the station to the surface minus the radius (negative inside the solid);
  the penetration is d = -gap where gap < 0;
- ``normal`` (..., m, 3): the unit contact normal, pointing from the obstacle into the robot
  (the direction in which the normal force pushes the robot); it is the gradient of the gap
  by the station's position, d gap / dx = normal^T;
- ``normal_derivative`` (..., m, 3, 3): d normal / dx (entry [a, b] = d n_a / d x_b), for the
  contact's stiffness; exact wherever the surface's closest point is unique and smooth.

Where the normal is undefined (a station exactly at a sphere's centre, or on the axis of a
peg or a tube) it is a fixed unit vector (``FALLBACK``, made perpendicular to the axis) and
its derivative is zero: never NaN. On a tube's axis the station is at the largest distance
from the wall, so it is in contact only when the tube is narrower than the robot.
"""
import math
import numbers
from dataclasses import dataclass

import numpy as np

from ...core import validation

#: the normal where the closest point is not unique (a sphere's centre, an axis)
FALLBACK = np.array([1.0, 0.0, 0.0])
_EYE = np.eye(3)


def _unit(owner, name, value):
    """A finite, nonzero 3-vector, normalized."""
    arr = validation.vector3(f"{owner}.{name}", value)
    norm = float(np.linalg.norm(arr))
    if not norm > 0.0 or not math.isfinite(norm):
        raise ValueError(f"{owner}.{name} must be a nonzero vector (it is normalized), got "
                         f"{arr.tolist()}")
    return arr / norm


def _point(owner, name, value):
    return validation.vector3(f"{owner}.{name}", value)


def _radius_of(owner, name, value):
    return validation.positive_parameter(owner, name, value)


def _outer(a, b):
    return a[..., :, None] * b[..., None, :]


def _fallback_perpendicular(axis):
    """A fixed unit vector perpendicular to axis (FALLBACK unless they are parallel)."""
    for candidate in (FALLBACK, np.array([0.0, 1.0, 0.0])):
        w = candidate - axis * (axis @ candidate)
        if np.linalg.norm(w) > 0.5:
            return w / np.linalg.norm(w)
    raise AssertionError("unreachable")  # pragma: no cover


def _radial(points, point, axis):
    """Along-axis coordinate t (...), radial distance r (...), unit radial direction e (..., 3)
    (fallback where r = 0) and d e / dx (..., 3, 3) = (P - e e^T) / r, P = I - a a^T."""
    rel = points - point
    t = rel @ axis
    w = rel - t[..., None] * axis
    r = np.linalg.norm(w, axis=-1)
    safe = np.where(r > 0.0, r, 1.0)
    e = np.where((r > 0.0)[..., None], w / safe[..., None], _fallback_perpendicular(axis))
    P = _EYE - np.outer(axis, axis)
    de = np.where((r > 0.0)[..., None, None], (P - _outer(e, e)) / safe[..., None, None], 0.0)
    return t, r, e, de


def _check_points(points, radius):
    points = validation.as_float_array("points", points)
    if points.ndim < 1 or points.shape[-1] != 3:
        raise ValueError(f"points must have shape (..., 3) (station positions, world frame), "
                         f"got shape {points.shape}")
    validation.check_finite("points", points)
    radius = validation.as_float_array("radius", radius)
    validation.check_finite("radius", radius)
    if (radius < 0).any():
        raise ValueError(f"radius must be >= 0 (the robot's cross-section radius, m), got "
                         f"{radius[radius < 0].ravel()[0]!r}")
    return points, radius


class Obstacle:
    """What every obstacle offers (see the module's docstring)."""

    kind = "obstacle"

    def geometry(self, points, radius=0.0):
        """(gap (..., m), normal (..., m, 3), normal_derivative (..., m, 3, 3)) of spheres of
        radius ``radius`` centred at ``points`` (..., m, 3)."""
        points, radius = _check_points(points, radius)
        distance, normal, dnormal = self._surface(points)
        return distance - radius, normal, dnormal

    def signed_distance(self, points):
        """The signed distance of points (..., 3) to the surface (negative inside)."""
        return self.geometry(points)[0]

    def _surface(self, points):
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class Plane(Obstacle):
    """The half-space below a plane through ``point`` (m) with the unit ``normal`` (any
    nonzero vector, normalized) pointing out of the solid: the robot stays on the normal's
    side."""
    point: np.ndarray
    normal: np.ndarray
    kind = "plane"

    def __post_init__(self):
        object.__setattr__(self, "point", _point("Plane", "point", self.point))
        object.__setattr__(self, "normal", _unit("Plane", "normal", self.normal))

    def _surface(self, points):
        distance = (points - self.point) @ self.normal
        normal = np.broadcast_to(self.normal, points.shape).copy()
        return distance, normal, np.zeros(points.shape + (3,))

    def __repr__(self):
        return f"Plane(point={self.point.tolist()}, normal={self.normal.tolist()})"


@dataclass(frozen=True, eq=False)
class Sphere(Obstacle):
    """A solid ball of ``radius`` (m, > 0) centred at ``center`` (m)."""
    center: np.ndarray
    radius: float
    kind = "sphere"

    def __post_init__(self):
        object.__setattr__(self, "center", _point("Sphere", "center", self.center))
        object.__setattr__(self, "radius", _radius_of("Sphere", "radius", self.radius))

    def _surface(self, points):
        rel = points - self.center
        r = np.linalg.norm(rel, axis=-1)
        safe = np.where(r > 0.0, r, 1.0)
        inside = (r > 0.0)[..., None]
        normal = np.where(inside, rel / safe[..., None], FALLBACK)
        dnormal = np.where(inside[..., None], (_EYE - _outer(normal, normal))
                           / safe[..., None, None], 0.0)
        return r - self.radius, normal, dnormal

    def __repr__(self):
        return f"Sphere(center={self.center.tolist()}, radius={self.radius!r})"


@dataclass(frozen=True, eq=False)
class Cylinder(Obstacle):
    """A solid peg of ``radius`` (m, > 0) about the line through ``point`` along ``axis`` (any
    nonzero vector, normalized): infinite when ``length`` is None, else the capped cylinder
    from ``point`` to ``point + length * axis`` (flat end faces, sharp rims)."""
    point: np.ndarray
    axis: np.ndarray
    radius: float
    length: float = None
    kind = "cylinder"

    def __post_init__(self):
        object.__setattr__(self, "point", _point("Cylinder", "point", self.point))
        object.__setattr__(self, "axis", _unit("Cylinder", "axis", self.axis))
        object.__setattr__(self, "radius", _radius_of("Cylinder", "radius", self.radius))
        if self.length is not None:
            if isinstance(self.length, bool) or not isinstance(self.length, numbers.Real):
                raise TypeError(f"Cylinder.length must be a real number or None (infinite), "
                                f"got {type(self.length).__name__}")
            object.__setattr__(self, "length", _radius_of("Cylinder", "length", self.length))

    def _surface(self, points):
        t, r, e, de = _radial(points, self.point, self.axis)
        side = r - self.radius
        if self.length is None:
            return side, e, de
        a, h, R = self.axis, self.length, self.radius
        below, above = t < 0.0, t > h
        beyond = below | above
        # outside the side beyond an end: the closest point is on the rim circle
        rim = (r > R) & beyond
        c_t = np.clip(t, 0.0, h)
        d_vec = (r - R)[..., None] * e + (t - c_t)[..., None] * a
        d_rim = np.linalg.norm(d_vec, axis=-1)
        safe = np.where(d_rim > 0.0, d_rim, 1.0)
        n_rim = d_vec / safe[..., None]
        # d n / dx = (I - n n^T)(I - R de) / |d| (the rim's closest point moves with e)
        dn_rim = ((_EYE - _outer(n_rim, n_rim)) @ (_EYE - R * de)) / safe[..., None, None]
        # an end face: below or above, within the radius (outside) or the nearest face (inside)
        face_dist = np.where(below, -t, t - h)
        inside = ~beyond & (r <= R)
        to_bottom, to_top, to_side = t, h - t, R - r
        nearest_end = np.minimum(to_bottom, to_top) < to_side
        end = (beyond & ~rim) | (inside & nearest_end)
        end_normal = np.where((below | (inside & (to_bottom < to_top)))[..., None], -a, a)
        end_dist = np.where(inside, -np.minimum(to_bottom, to_top), face_dist)
        distance = np.where(rim, d_rim, np.where(end, end_dist, side))
        normal = np.where(rim[..., None], n_rim, np.where(end[..., None], end_normal, e))
        dnormal = np.where(rim[..., None, None], dn_rim,
                           np.where(end[..., None, None], 0.0, de))
        return distance, normal, dnormal

    def __repr__(self):
        length = "" if self.length is None else f", length={self.length!r}"
        return (f"Cylinder(point={self.point.tolist()}, axis={self.axis.tolist()}, "
                f"radius={self.radius!r}{length})")


@dataclass(frozen=True, eq=False)
class Tube(Obstacle):
    """The wall of an infinite tube of inner ``radius`` (m, > 0) about the line through
    ``point`` along ``axis`` (any nonzero vector, normalized): the robot inside it. The gap is
    the distance to the wall (radius - radial distance) minus the robot's radius, and the
    normal points from the wall towards the axis."""
    point: np.ndarray
    axis: np.ndarray
    radius: float
    kind = "tube"

    def __post_init__(self):
        object.__setattr__(self, "point", _point("Tube", "point", self.point))
        object.__setattr__(self, "axis", _unit("Tube", "axis", self.axis))
        object.__setattr__(self, "radius", _radius_of("Tube", "radius", self.radius))

    def _surface(self, points):
        _, r, e, de = _radial(points, self.point, self.axis)
        return self.radius - r, -e, -de

    def __repr__(self):
        return (f"Tube(point={self.point.tolist()}, axis={self.axis.tolist()}, "
                f"radius={self.radius!r})")


OBSTACLES = {cls.kind: cls for cls in (Plane, Sphere, Cylinder, Tube)}


def check_obstacles(obstacles):
    """A list of obstacles from an obstacle or a sequence of them (TypeError naming the
    index otherwise)."""
    if isinstance(obstacles, Obstacle):
        return [obstacles]
    try:
        items = list(obstacles)
    except TypeError:
        raise TypeError(f"obstacles must be an obstacle (Plane, Sphere, Cylinder, Tube) or a "
                        f"sequence of them, got {type(obstacles).__name__}") from None
    for k, item in enumerate(items):
        if not isinstance(item, Obstacle):
            raise TypeError(f"obstacles[{k}] must be a Plane, Sphere, Cylinder or Tube, got "
                            f"{type(item).__name__}")
    return items
