"""Loads on a simulated robot: a tip wrench, a moving base and loads along the backbone, as
``simulate`` takes them
(shared by the compiled loop, :mod:`ccdyn_gen.simulation.cvode`, and the solve_ivp path,
:mod:`ccdyn_gen.simulation.solvers.ivp`).

tip_wrench: a constant (6,) [force (N), moment (N m)], world frame, on the robot at the tip
  point, or a callable f(t, q, qd) -> (6,).
base_motion: a constant (9,) [angular velocity, angular acceleration, linear acceleration of
  the base point], world frame, at the robot's own base pose (base_rotation, base_position),
  or a callable f(t) returning either
    - (9,) those rates, the pose staying the robot's own, or
    - a moving base: a tuple (R_base (3, 3), p_base (3,), rates (9,)), or one flat (21,)
      vector [R_base row-major (9), p_base (3), rates (9)]: the base pose at t and its rates.
  A moving base's pose replaces base_rotation / base_position at every evaluation of the
  right-hand side (gravity in the base frame and the drawn backbone follow it). The caller
  keeps the pose and the rates consistent (dR/dt = [omega]x R, d^2 p/dt^2 = the linear
  acceleration); the base's linear velocity does not enter the dynamics (Galilean
  invariance), only the pose does, for drawing and the potential energy.
loads: PointLoad / LineLoad along the backbone (ccdyn_gen/model/point_loads.py), shared by a
  batch, prepared once per run robot (a point_loads.StationLoads); their functions of t see
  the run's time, those of (t, position, velocity) the station's world position and velocity.
"""
import numpy as np

from ..core import validation
from ..model import point_loads
from ..model.contact import loads as contact_loads
from .results import CallableError, bad_return

WRENCH_MEANING = "force (N) and moment (N m) at the tip, world frame"
RATES_MEANING = ("base angular velocity, angular acceleration and linear acceleration of the "
                 "base point, world frame")


def constant_wrench(value, name="tip_wrench"):
    """A checked constant tip wrench (6,)."""
    w = validation.as_float_array(name, value)
    if w.shape != (6,):
        raise ValueError(f"{name} must have shape (6,) ({WRENCH_MEANING}) or be a callable "
                         f"f(t, q, qd) -> (6,); got shape {w.shape}")
    validation.check_finite(name, w)
    return w


def wrench_value(fn, t, q, qd):
    """fn(t, q, qd), checked: a finite (6,) array (a bad value raises marked bad_return)."""
    value = fn(t, q, qd)
    try:
        return constant_wrench(value, name=f"tip_wrench(t, q, qd) at t = {t!r}")
    except (TypeError, ValueError) as exc:
        raise bad_return(exc) from None


def along_backbone(robot, loads, obstacles=None):
    """The StationLoads of a run's loads along the backbone on its run robot (None: the
    robot's own), or None when none act; with obstacles (None: the robot's own) a
    contact.loads.ContactLoads of both. A load function's exception becomes the run's
    status (CallableError "loads"), a bad value bad input."""
    station = contact_loads.resolve(robot, loads, obstacles)
    if station is None:
        return None
    return station.guarded(lambda exc: CallableError("loads", exc), bad_return)


def compiled_station_loads(robot, station):
    """The compiled loop's keywords for the loads along the backbone (solvers/handle.py):
    station_loads=(index, x, wrench, body) of the constant loads (their weighted vectors in
    their own frame; C rotates the body-frame ones), generalized_force=gen(t, q, qd), the
    generalized force of the loads given by functions (None without), both in the run
    robot's chart, and contact= the run's ContactModel (evaluated in C)."""
    if station is None:
        return {}
    contact = station.model if isinstance(station, contact_loads.ContactLoads) else None
    constant = [load for load, _ in station.groups if load.constant]
    varying = [load for load, _ in station.groups if not load.constant]
    out = {}
    if constant:
        fixed = point_loads.prepare(robot, constant)
        out["station_loads"] = (fixed.index, fixed.x, fixed.constant_wrenches(), fixed.body)
    if varying:
        # an exception of a function: the loop names its generalized_force callback; a bad
        # value: bad input
        moving = point_loads.prepare(robot, varying).guarded(None, station._on_bad_return)
        out["generalized_force"] = lambda t, q, qd: moving.generalized_force(robot, t, q, qd)
    if contact is not None:   # the contact in C (csrc/ccdyn_contact.c, handle.py's contact=)
        out["contact"] = contact
    return out


def without_contact(loads):
    """loads (a Loads) as they are, or, when they carry contact, the same Loads without it
    (what chooses a Jacobian: the contact's derivatives are analytic)."""
    if loads is None or not isinstance(loads.station, contact_loads.ContactLoads):
        return loads
    return Loads(loads.robot, loads.tip_wrench, loads.base_motion, loads.station.station)


def constant_rates(value, name="base_motion"):
    rates = validation.as_float_array(name, value)
    if rates.shape != (9,):
        raise ValueError(f"{name} must have shape (9,) ({RATES_MEANING}) or be a callable "
                         f"f(t) -> (9,), (21,) or (R_base, p_base, rates); got shape "
                         f"{rates.shape}")
    validation.check_finite(name, rates)
    return rates


def base_value(value, robot, t):
    """Normalise what base_motion(t) returned to (R_base (3, 3), p_base (3,), rates (9,),
    moving), checked; moving: the value carried a pose."""
    if isinstance(value, tuple):
        if len(value) != 3:
            raise ValueError(f"base_motion(t) at t = {t!r} returned a tuple of {len(value)}; a "
                             "moving base returns (R_base (3, 3), p_base (3,), rates (9,))")
        try:   # the usual case in one cheap conversion, checked below
            arr = np.concatenate([np.asarray(v, dtype=float).ravel() for v in value])
            shapes = tuple(np.shape(v) for v in value)
        except (TypeError, ValueError):
            arr, shapes = None, None
        if shapes != ((3, 3), (3,), (9,)) or not np.isfinite(arr).all() \
                or not _is_rotation(arr[:9].reshape(3, 3)):
            name = f"base_motion(t) at t = {t!r}"
            R = validation.rotation_matrix(f"{name}: R_base", value[0])
            p = validation.vector3(f"{name}: p_base", value[1])
            return R, p, constant_rates(value[2], f"{name}: rates"), True
        return arr[:9].reshape(3, 3), arr[9:12], arr[12:], True
    name = f"base_motion(t) at t = {t!r}"
    arr = validation.as_float_array(name, value)
    if arr.shape == (21,):
        validation.check_finite(name, arr)
        R = arr[:9].reshape(3, 3)
        if not _is_rotation(R):
            validation.rotation_matrix(f"{name}: R_base (entries 0..8)", R)  # raises
        return R, arr[9:12], arr[12:], True
    if arr.shape != (9,):
        raise ValueError(f"{name} must return (9,) rates ({RATES_MEANING}), (21,) [R_base "
                         f"row-major, p_base, rates] or a tuple (R_base, p_base, rates); got "
                         f"shape {arr.shape}")
    validation.check_finite(name, arr)
    return robot.base_rotation, robot.base_position, arr, False


def _is_rotation(R):
    """Orthonormal to 1e-9 with det +1 (validation.rotation_matrix's rule, cheaply: this runs
    at every evaluation of the right-hand side)."""
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    cols = ((a, d, g), (b, e, h), (c, f, i))
    for j in range(3):
        for k in range(j, 3):
            dot = sum(x * y for x, y in zip(cols[j], cols[k]))
            if abs(dot - (j == k)) > 1e-9:
                return False
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) > 0


class Loads:
    """A run's tip wrench, base motion and loads along the backbone (any may be None),
    checked once.

    wrench(t, q, qd) -> (6,) or None; base(t) -> (R_base, p_base, rates, moving) or None;
    station: the point_loads.StationLoads of the loads along the backbone, or None (no load);
    constant: nothing is a callable (then .ext is the constant (15,) ext of the C kernels and
    the station loads are constant)."""

    def __init__(self, robot, tip_wrench=None, base_motion=None, station=None):
        self.robot = robot
        self.station = station if station is not None and len(station) else None
        self.tip_wrench, self.base_motion = tip_wrench, base_motion
        self.wrench_callable = callable(tip_wrench)
        self.base_callable = callable(base_motion)
        self._w = None if tip_wrench is None or self.wrench_callable \
            else constant_wrench(tip_wrench)
        self._rates = None if base_motion is None or self.base_callable \
            else constant_rates(base_motion)

    @property
    def any(self):
        return (self.tip_wrench is not None or self.base_motion is not None
                or self.station is not None)

    @property
    def constant(self):
        return not (self.wrench_callable or self.base_callable) and (
            self.station is None or self.station.constant)

    @property
    def ext(self):
        """The constant part (15,): [rates (9), wrench (6)] (zeros where callable or none)."""
        ext = np.zeros(15)
        if self._rates is not None:
            ext[:9] = self._rates
        if self._w is not None:
            ext[9:] = self._w
        return ext

    def wrench(self, t, q, qd):
        if self.tip_wrench is None:
            return None
        return wrench_value(self.tip_wrench, t, q, qd) if self.wrench_callable else self._w

    def base(self, t):
        if self.base_motion is None:
            return None
        if self.base_callable:
            value = self.base_motion(t)
            try:
                return base_value(value, self.robot, t)
            except (TypeError, ValueError) as exc:
                raise bad_return(exc) from None
        return self.robot.base_rotation, self.robot.base_position, self._rates, False

    def poses(self, t):
        """(R (K, 3, 3), p (K, 3)) of the base at the times t, or None when the base never
        leaves the robot's own pose (no base_motion, constant rates, or rates only)."""
        if not self.base_callable or not len(t):
            return None
        values = [self.base(float(tk)) for tk in t]
        if not any(v[3] for v in values):
            return None
        return np.stack([v[0] for v in values]), np.stack([v[1] for v in values])
