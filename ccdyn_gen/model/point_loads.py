"""Loads anywhere along the backbone: point loads and line loads at stations (docs/loads.md,
"Loads anywhere along the backbone"; docs/model.md, Stations along the backbone).

A station is a material point of the backbone named by its rest arc length s from the base
(core/stations.py). A load acts ON the robot at its stations with the world wrench
W_k = [F_k; M_k]; its generalized force is

    tau_ext = sum_k w_k J(s_k)^T W_k,

J the stations' geometric Jacobian ([v; w] = J qd, world frame) and w_k a quadrature weight
(1 for a point load; Gauss-Legendre weights, in metres of rest arc length, for a line load).
It enters the load side of the equation of motion as -tau_ext, like a tip wrench:
generalized_forces(q, qd, qdd, loads=L) = J_act^T tau_act. A PointLoad at the tip is the tip
wrench.

- :class:`PointLoad` (s, force, moment, frame) and :class:`LineLoad` (s0, s1, force and moment
  per metre of rest arc length, frame, points_per_arc) describe the loads; each force or
  moment is a constant 3-vector, a function f(t) -> (3,), or a function
  f(t, position, velocity) -> (3,) of the station's world position and velocity (for drag;
  the velocity is J_v qd, the base at rest). frame="body": the vector is in the station's
  frame (columns of its rotation; the third axis the backbone's tangent) and is rotated into
  the world frame at every evaluation.
- :func:`prepare` turns a list of loads into the stations of one robot, once:
  :class:`StationLoads` (index, x, s, weight, body per station).
- :meth:`StationLoads.wrenches` evaluates the world wrenches (..., m, 6) at (t, q, qd),
  :meth:`StationLoads.generalized_force` tau_ext, :meth:`StationLoads.derivatives` its
  derivatives by q and qd.

The Robot methods take ``loads=`` (a list of loads, or a StationLoads made for this robot)
through :func:`resolve`; the functions at the end of this module are what they run when loads
act (``loads=None`` means the robot's own ``robot.loads``, () or [] none).
"""
import inspect
import numbers

import numpy as np

from ..core import stations as _stations
from ..core import validation

#: The frames a load's vectors may be given in.
FRAMES = ("world", "body")
#: Gauss-Legendre points on each arc's part of a LineLoad's [s0, s1] when not told: exact for
#: integrands polynomial of degree 7 in the arc's slice coordinate x.
POINTS_PER_ARC = 4
#: The most Gauss-Legendre points per arc.
MAX_POINTS_PER_ARC = 64
#: The step of the central differences of a (t, position, velocity) function, relative to
#: 1 + |position| (m) or 1 + |velocity| (m/s).
DIFFERENCE_STEP = 1e-6


class LoadReturnError(ValueError):
    """A load's function returned something other than a finite 3-vector (bad input)."""


def _signature_kind(owner, name, fn):
    """'t' for f(t), 'tpv' for f(t, position, velocity): by the number of positional
    parameters without a default (1 or 3)."""
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        raise TypeError(f"{owner}.{name}: cannot read the parameters of {fn!r}; give a "
                        "function f(t) or f(t, position, velocity)") from None
    kinds = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    required = sum(1 for p in params if p.kind in kinds and p.default is p.empty)
    if required == 1:
        return "t"
    if required == 3:
        return "tpv"
    raise TypeError(f"{owner}.{name} must be a 3-vector or a function f(t) or f(t, position, "
                    f"velocity) returning (3,); {fn!r} takes {required} required arguments")


def _vector(name, value):
    arr = validation.as_float_array(name, value)
    if arr.shape != (3,):
        raise ValueError(f"{name} must be a 3-vector (or a function returning one), got shape "
                         f"{arr.shape}")
    validation.check_finite(name, arr)
    arr.flags.writeable = False
    return arr


class _Vector:
    """A load's force or moment: a constant, f(t) or f(t, position, velocity)."""

    def __init__(self, owner, name, value):
        self.name = f"{owner}.{name}"
        self.value = value
        if callable(value):
            self.kind, self.fn, self.constant = _signature_kind(owner, name, value), value, None
        else:
            self.kind, self.fn, self.constant = "constant", None, _vector(self.name, value)

    def _checked(self, value, where):
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.shape != (3,) or not np.isfinite(arr).all():
            shape = "not a number array" if arr is None else f"shape {arr.shape}" + (
                "" if arr.shape != (3,) else ", not finite")
            raise LoadReturnError(f"{self.name}{where} must return a finite 3-vector, got "
                                  f"{shape}")
        return arr

    def at(self, t, position, velocity):
        """The vectors (..., k, 3) at the stations' positions and velocities (..., k, 3)."""
        shape = position.shape
        if self.kind == "constant":
            return np.broadcast_to(self.constant, shape)
        if self.kind == "t":
            return np.broadcast_to(self._checked(self.fn(t), f"(t) at t = {t!r}"), shape)
        out = np.empty(shape)
        for idx in np.ndindex(shape[:-1]):
            out[idx] = self.point(t, position[idx], velocity[idx])
        return out

    def point(self, t, p, v):
        return self._checked(self.fn(t, p.copy(), v.copy()),
                             f"(t, position, velocity) at t = {t!r}")

    def slopes(self, t, p, v):
        """(d f/d position, d f/d velocity), (3, 3) each, by central differences of f."""
        out = []
        for which, base in ((0, p), (1, v)):
            h = DIFFERENCE_STEP * (1.0 + float(np.max(np.abs(base))))
            cols = []
            for c in range(3):
                e = np.zeros(3)
                e[c] = h
                args_p = [p + e, v] if which == 0 else [p, v + e]
                args_m = [p - e, v] if which == 0 else [p, v - e]
                cols.append((self.point(t, *args_p) - self.point(t, *args_m)) / (2 * h))
            out.append(np.stack(cols, axis=-1))
        return out


def _station_value(owner, name, value):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{owner}.{name} must be a number of metres (rest arc length from the "
                        f"base), got {type(value).__name__} {value!r}")
    value = float(value)
    if not (np.isfinite(value) and value >= 0):
        raise ValueError(f"{owner}.{name} must be a finite rest arc length >= 0 (m), got "
                         f"{value!r}")
    return value


def _frame(owner, frame):
    if not isinstance(frame, str) or frame not in FRAMES:
        raise ValueError(f"{owner}.frame must be 'world' or 'body', got {frame!r}")
    return frame


class PointLoad:
    """A force (N) and a moment (N m) acting on the robot at the station s (rest arc length
    from the base, m; 0 <= s <= the total rest length, checked on the robot).

    force, moment: a 3-vector, a function f(t) or a function f(t, position, velocity) of the
    station's world position (m) and velocity (m/s), returning (3,). frame: "world" (default)
    or "body", the station's frame (Robot.pose's rotation; its third axis the tangent)."""

    def __init__(self, s, force=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.0), frame="world"):
        self.s = _station_value("PointLoad", "s", s)
        self.frame = _frame("PointLoad", frame)
        self._force = _Vector("PointLoad", "force", force)
        self._moment = _Vector("PointLoad", "moment", moment)

    @property
    def force(self):
        return self._force.value

    @property
    def moment(self):
        return self._moment.value

    @property
    def constant(self):
        return self._force.kind == self._moment.kind == "constant"

    def _rule(self, lengths):
        """(stations s (k,), weights (k,)) of this load on arcs of rest lengths ``lengths``."""
        return np.array([self.s]), np.ones(1)

    def _check_on(self, total):
        if self.s > total * (1 + _stations.END_TOLERANCE):
            raise ValueError(f"PointLoad.s must lie in [0, {total:.6g}] m (the rest arc length "
                             f"from the base to the tip), got {self.s!r}")

    def describe(self):
        """A JSON-able dict of this load (a robot file's [[loads]] table for a constant one;
        a function is "callable")."""
        return dict(type="point", s=self.s, force=_described(self.force),
                    moment=_described(self.moment), frame=self.frame)

    def __repr__(self):
        return (f"PointLoad(s={self.s!r}, force={_shown(self.force)}, "
                f"moment={_shown(self.moment)}, frame={self.frame!r})")


class LineLoad:
    """A force (N/m) and a moment (N m / m) per metre of REST arc length, acting on the
    robot uniformly (or as the functions say) over the stations s0 < s1 (m).

    force_per_length, moment_per_length: as PointLoad's force and moment (a function is
    evaluated at each Gauss point). The integral over [s0, s1] is taken by Gauss-Legendre
    quadrature with points_per_arc points (default POINTS_PER_ARC) on each arc's part of
    [s0, s1], so a load across arcs is integrated piece by smooth piece."""

    def __init__(self, s0, s1, force_per_length=(0.0, 0.0, 0.0),
                 moment_per_length=(0.0, 0.0, 0.0), frame="world", points_per_arc=None):
        self.s0 = _station_value("LineLoad", "s0", s0)
        self.s1 = _station_value("LineLoad", "s1", s1)
        if not self.s0 < self.s1:
            raise ValueError(f"LineLoad: s0 must be < s1 (rest arc lengths from the base, m), "
                             f"got s0 = {self.s0!r}, s1 = {self.s1!r}")
        self.frame = _frame("LineLoad", frame)
        self._force = _Vector("LineLoad", "force_per_length", force_per_length)
        self._moment = _Vector("LineLoad", "moment_per_length", moment_per_length)
        if points_per_arc is None:
            points_per_arc = POINTS_PER_ARC
        if (isinstance(points_per_arc, bool) or not isinstance(points_per_arc, numbers.Integral)
                or not 1 <= points_per_arc <= MAX_POINTS_PER_ARC):
            raise ValueError(f"LineLoad.points_per_arc must be an integer in 1.."
                             f"{MAX_POINTS_PER_ARC} or None (default {POINTS_PER_ARC}), got "
                             f"{points_per_arc!r}")
        self.points_per_arc = int(points_per_arc)

    @property
    def force_per_length(self):
        return self._force.value

    @property
    def moment_per_length(self):
        return self._moment.value

    @property
    def constant(self):
        return self._force.kind == self._moment.kind == "constant"

    def _rule(self, lengths):
        ends = np.cumsum(lengths)
        starts = ends - lengths
        nodes, weights = np.polynomial.legendre.leggauss(self.points_per_arc)
        s, w = [], []
        for a, b in zip(np.maximum(starts, self.s0), np.minimum(ends, self.s1)):
            if b > a:
                s.append(0.5 * (a + b) + 0.5 * (b - a) * nodes)
                w.append(0.5 * (b - a) * weights)
        return np.concatenate(s), np.concatenate(w)

    def _check_on(self, total):
        if self.s1 > total * (1 + _stations.END_TOLERANCE):
            raise ValueError(f"LineLoad.s1 must lie in [0, {total:.6g}] m (the rest arc length "
                             f"from the base to the tip), got {self.s1!r}")

    def describe(self):
        """As PointLoad.describe."""
        return dict(type="line", s0=self.s0, s1=self.s1,
                    force_per_length=_described(self.force_per_length),
                    moment_per_length=_described(self.moment_per_length), frame=self.frame,
                    points_per_arc=self.points_per_arc)

    def __repr__(self):
        return (f"LineLoad(s0={self.s0!r}, s1={self.s1!r}, "
                f"force_per_length={_shown(self.force_per_length)}, "
                f"moment_per_length={_shown(self.moment_per_length)}, frame={self.frame!r}, "
                f"points_per_arc={self.points_per_arc})")


def _shown(value):
    return getattr(value, "__name__", repr(value)) if callable(value) else \
        repr(np.asarray(value, dtype=float).tolist())


def _described(value):
    return "callable" if callable(value) else np.asarray(value, dtype=float).tolist()


LOAD_TYPES = (PointLoad, LineLoad)
#: A robot file's [[loads]] table: its type and the keys of that type (the first required).
TABLE_TYPES = {"point": (PointLoad, ("s", "force", "moment", "frame")),
               "line": (LineLoad, ("s0", "s1", "force_per_length", "moment_per_length", "frame",
                                   "points_per_arc"))}


def check_loads(loads, name="loads"):
    """The loads as a tuple, each a PointLoad or a LineLoad (TypeError naming the entry)."""
    if isinstance(loads, LOAD_TYPES):
        raise TypeError(f"{name} must be a list of PointLoad / LineLoad, got one "
                        f"{type(loads).__name__} (wrap it in a list)")
    if isinstance(loads, (str, bytes)):
        raise TypeError(f"{name} must be a list of PointLoad / LineLoad, got {loads!r}")
    try:
        loads = tuple(loads)
    except TypeError:
        raise TypeError(f"{name} must be a list of PointLoad / LineLoad, got "
                        f"{type(loads).__name__}") from None
    for k, load in enumerate(loads):
        if not isinstance(load, LOAD_TYPES):
            raise TypeError(f"{name}[{k}] must be a PointLoad or a LineLoad, got "
                            f"{type(load).__name__} {load!r}"[:200])
    return loads


class StationLoads:
    """A list of loads turned into the stations of one robot (:func:`prepare`).

    loads: the loads (tuple); lengths: the arcs' rest lengths they were made for; index (m,),
    x (m,): the stations' arcs and slices; s (m,): their rest arc lengths; weight (m,): the
    quadrature weights (1 for point loads); body (m,): whether the station's vectors are in
    the body frame; groups: (load, slice of its stations) per load."""

    #: None, or f(exception) -> the exception to raise when a load's function raises (not
    #: when it returns a bad value): simulate's runs make it their CallableError (guarded)
    _on_call_error = None
    #: None, or f(LoadReturnError) -> the exception to raise for a bad returned value
    _on_bad_return = None

    def __init__(self, lengths, loads):
        self.lengths = np.array(lengths, dtype=float)
        self.loads = check_loads(loads)
        total = float(self.lengths.sum())
        s, w, body, groups, start = [], [], [], [], 0
        for k, load in enumerate(self.loads):
            try:
                load._check_on(total)
            except ValueError as exc:
                raise ValueError(f"loads[{k}]: {exc}") from None
            sk, wk = load._rule(self.lengths)
            s.append(sk)
            w.append(wk)
            body.append(np.full(len(sk), load.frame == "body"))
            groups.append((load, slice(start, start + len(sk))))
            start += len(sk)
        self.groups = tuple(groups)
        self.position_dependent = any(
            v.kind == "tpv" for load, _ in groups for v in (load._force, load._moment))
        if not groups:
            self.s = self.weight = self.x = np.zeros(0)
            self.index = np.zeros(0, dtype=np.intp)
            self.body = np.zeros(0, dtype=bool)
            return
        self.s, self.weight, self.body = np.concatenate(s), np.concatenate(w), np.concatenate(body)
        self.index, self.x, _ = _stations.locate(self.s, self.lengths, name="loads: s")

    def __len__(self):
        return len(self.s)

    @property
    def constant(self):
        """Every load constant (no function of t, position or velocity)."""
        return all(load.constant for load, _ in self.groups)

    def _fixed(self):
        fixed = self.__dict__.get("_fixed_wrenches")
        if fixed is None:
            fixed = self.__dict__["_fixed_wrenches"] = self.constant_wrenches()
        return fixed

    def guarded(self, on_call_error, on_bad_return):
        """A copy whose loads' functions' exceptions become on_call_error(exc) and their bad
        values on_bad_return(exc) (what a simulation run reports)."""
        import copy
        out = copy.copy(self)
        out._on_call_error, out._on_bad_return = on_call_error, on_bad_return
        return out

    def matches(self, robot):
        lengths = robot.rest_lengths()
        return lengths.shape == self.lengths.shape and np.array_equal(lengths, self.lengths)

    # ---- evaluation --------------------------------------------------------------------------
    def _geometry(self, robot, q, qd):
        (q,) = robot._states(("q",), q)
        qd = np.zeros_like(q) if qd is None else validation.as_float_array("qd", qd)
        shape = np.broadcast_shapes(q.shape, qd.shape)
        q, qd = np.broadcast_to(q, shape), np.broadcast_to(qd, shape)
        position, rotation, J = robot._backend.stations(q, robot.params, self.index, self.x,
                                                        True)
        return q, qd, position, rotation, J

    def _user_vectors(self, t, position, velocity):
        """(force (..., m, 3), moment (..., m, 3)) as the loads give them (world or body)."""
        F = np.empty(position.shape)
        M = np.empty(position.shape)
        try:
            for load, sl in self.groups:
                F[..., sl, :] = load._force.at(t, position[..., sl, :], velocity[..., sl, :])
                M[..., sl, :] = load._moment.at(t, position[..., sl, :], velocity[..., sl, :])
        except LoadReturnError as exc:
            if self._on_bad_return is None:
                raise
            raise self._on_bad_return(exc) from None
        except Exception as exc:   # noqa: BLE001 - the user's function raised
            if self._on_call_error is None:
                raise
            raise self._on_call_error(exc) from exc
        return F, M

    def _wrenches(self, t, qd, position, rotation, J):
        velocity = np.einsum("...kin,...n->...ki", J[..., :3, :], qd) \
            if self.position_dependent else position
        F, M = self._user_vectors(t, position, velocity)
        body = self.body[:, None]
        F = np.where(body, np.einsum("...ab,...b->...a", rotation, F), F)
        M = np.where(body, np.einsum("...ab,...b->...a", rotation, M), M)
        return np.concatenate([F, M], axis=-1) * self.weight[:, None], velocity

    def wrenches(self, robot, t, q, qd=None):
        """The world wrenches [F; M] (..., m, 6) at the stations, weighted (a line load's per
        metre times its Gauss weight): what J^T sums into tau_ext."""
        q, qd, position, rotation, J = self._geometry(robot, q, qd)
        return self._wrenches(t, qd, position, rotation, J)[0]

    def constant_wrenches(self):
        """The weighted vectors [F; M] (m, 6) of constant loads, each in its own frame (world,
        or the station's where body), as the compiled kernels take them (ccdyn_station_forces,
        the loop's station loads); ValueError when a load is a function."""
        if not self.constant:
            raise ValueError("constant_wrenches: some loads are functions of t or of the state")
        zeros = np.zeros((len(self), 3))
        return np.concatenate(self._user_vectors(0.0, zeros, zeros), axis=-1) * \
            self.weight[:, None]

    def generalized_force(self, robot, t, q, qd=None):
        """tau_ext = sum_k J(s_k)^T W_k (..., n): the generalized force of the loads acting on
        the robot (it enters generalized_forces as -tau_ext). Constant loads on the C backend:
        one ccdyn_station_forces call."""
        forces = getattr(robot._backend, "station_forces", None)
        if forces is not None and self.constant:
            (q,) = robot._states(("q",), q)
            out = forces(q, robot.params, self.index, self.x, self._fixed(), self.body)
            return out if qd is None else np.broadcast_to(
                out, np.broadcast_shapes(out.shape, np.shape(qd))).copy()
        q, qd, position, rotation, J = self._geometry(robot, q, qd)
        W = self._wrenches(t, qd, position, rotation, J)[0]
        return np.einsum("...kin,...ki->...n", J, W)

    def derivatives(self, robot, t, q, qd=None):
        """(d tau_ext/dq, d tau_ext/dqd), each (..., n, n), entry [r, c] = d tau_r / d x_c.

        Analytic in the geometry: d(J^T W)/dq = (dJ/dq)^T W (the Jacobian's analytic
        derivative) + J^T dW/dq, with a body-frame vector's rotation dW/dq_a = w_a x W (w_a
        the angular column a of J). A function of (t, position, velocity) adds J^T R
        (df/dp J_v + df/dv (dJ_v/dq) qd) by q and J^T R df/dv J_v by qd, with df/dp and df/dv
        by central differences of the function (step DIFFERENCE_STEP relative)."""
        from ..backends.numpy.kinematics import jacobian_derivative
        q, qd, position, rotation, J = self._geometry(robot, q, qd)
        W, velocity = self._wrenches(t, qd, position, rotation, J)
        dJ = jacobian_derivative(q, robot.params, self.index, self.x)   # (..., m, 6, n, n)
        dq = np.einsum("...kira,...ki->...ra", dJ, W)
        # dW/dq (..., m, 6, n): a body-frame vector turns with the station's frame
        Jw = J[..., 3:, :]
        dW = np.zeros(J.shape)
        body = self.body[:, None, None]
        dW[..., :3, :] = np.where(body, np.cross(Jw, W[..., :3, None], axisa=-2, axisb=-2,
                                                 axisc=-2), 0.0)
        dW[..., 3:, :] = np.where(body, np.cross(Jw, W[..., 3:, None], axisa=-2, axisb=-2,
                                                 axisc=-2), 0.0)
        dWd = np.zeros(J.shape)
        if self.position_dependent:
            dv_dq = np.einsum("...kirn,...r->...kin", dJ[..., :3, :, :], qd)   # (..., m, 3, n)
            Jv = J[..., :3, :]
            for load, sl in self.groups:
                for vec, rows in ((load._force, slice(0, 3)), (load._moment, slice(3, 6))):
                    if vec.kind != "tpv":
                        continue
                    for idx in np.ndindex(position.shape[:-2]):
                        for k in range(sl.start, sl.stop):
                            at = idx + (k,)
                            Dp, Dv = vec.slopes(t, position[at], velocity[at])
                            R = rotation[at] if self.body[k] else np.eye(3)
                            scale = self.weight[k]
                            dW[at + (rows,)] += scale * R @ (Dp @ Jv[at] + Dv @ dv_dq[at])
                            dWd[at + (rows,)] += scale * R @ (Dv @ Jv[at])
        dq = dq + np.einsum("...kir,...kia->...ra", J, dW)
        dqd = np.einsum("...kir,...kia->...ra", J, dWd)
        return dq, dqd


def prepare(robot, loads):
    """The StationLoads of a list of loads on this robot (checked: types, stations in
    [0, total rest length]); a StationLoads made for another chain of arcs is made again."""
    if isinstance(loads, StationLoads):
        return loads if loads.matches(robot) else StationLoads(robot.rest_lengths(), loads.loads)
    return StationLoads(robot.rest_lengths(), loads)


def resolve(robot, loads):
    """The StationLoads a Robot method applies, or None when no load acts: loads None is the
    robot's own robot.loads; a list (or a StationLoads) replaces them; () none."""
    if loads is None:
        loads = robot.loads
    if isinstance(loads, StationLoads):
        prepared = prepare(robot, loads)
    else:
        loads = check_loads(loads)
        if not loads:
            return None
        prepared = prepare(robot, loads)
    return prepared if len(prepared) else None


def check_time(t):
    if isinstance(t, (bool, np.bool_)) or not isinstance(t, numbers.Real) \
            or not np.isfinite(t):
        raise ValueError(f"t must be a finite number of seconds (the time the loads are "
                         f"evaluated at), got {t!r}")
    return float(t)


# ---- what the Robot methods run when loads act ------------------------------------------------
# (loads: a StationLoads, or a contact.loads.ContactLoads with the contact: the same interface;
# the unloaded calls pass loads=() and obstacles=())
def inverse_dynamics(robot, loads, q, qd, qdd, tip_wrench, base_motion, t):
    """tau_act with the loads: J_act^-T (tau_load - tau_ext), or the least-squares fit."""
    if robot._arc_map is not None:
        return robot.actuator_fit(q, qd, qdd, tip_wrench, base_motion, loads=loads,
                                  t=t, obstacles=())["tau_act"]
    tau = robot.inverse_dynamics(q, qd, qdd, tip_wrench, base_motion, loads=(),
                                 obstacles=())
    ext = loads.generalized_force(robot, check_time(t), q, qd)
    J = robot.actuator_jacobian(q)
    shape = np.broadcast_shapes(J.shape[:-2], ext.shape[:-1])
    J = np.broadcast_to(np.swapaxes(J, -1, -2), shape + J.shape[-2:])
    return tau - np.linalg.solve(J, np.broadcast_to(ext, shape + ext.shape[-1:])[..., None])[
        ..., 0]


def forward_dynamics(robot, loads, q, qd, tau_act, method, tip_wrench, base_motion, t):
    """qdd with the loads: FD(q, qd, tau_act) + H^-1 tau_ext."""
    qdd = robot.forward_dynamics(q, qd, tau_act, method, tip_wrench, base_motion, loads=(),
                                 obstacles=())
    ext = loads.generalized_force(robot, check_time(t), q, qd)
    return qdd + _solve(robot.mass_matrix(q), ext)


def _solve(H, b):
    shape = np.broadcast_shapes(H.shape[:-2], b.shape[:-1])
    H = np.broadcast_to(H, shape + H.shape[-2:])
    return np.linalg.solve(H, np.broadcast_to(b, shape + b.shape[-1:])[..., None])[..., 0]


def inverse_dynamics_derivatives(robot, loads, q, qd, qdd, tip_wrench, base_motion,
                                 wrench_derivative, t):
    """The unloaded derivatives minus those of tau_ext (by q and qd)."""
    d = robot.inverse_dynamics_derivatives(q, qd, qdd, tip_wrench, base_motion,
                                           wrench_derivative, loads=(), obstacles=())
    dq, dqd = loads.derivatives(robot, check_time(t), q, qd)
    return (d[0] - dq, d[1] - dqd) + tuple(d[2:])


def forward_dynamics_derivatives(robot, loads, q, qd, tau_act, tip_wrench, base_motion,
                                 wrench_derivative, t, stacklevel):
    """qdd = FD0 + delta, delta = H^-1 tau_ext: d qdd/dq = d FD0/dq + H^-1 (d tau_ext/dq -
    d(H delta)/dq at fixed delta), d qdd/dqd = d FD0/dqd + H^-1 d tau_ext/dqd; d(H delta)/dq
    = dID/dq(q, 0, delta) - dID/dq(q, 0, 0) (the inverse dynamics is affine in qdd)."""
    t = check_time(t)
    d = robot._forward_dynamics_derivatives(q, qd, tau_act, tip_wrench, base_motion,
                                            wrench_derivative, stacklevel + 1, loads=(),
                                            obstacles=())
    H = robot.mass_matrix(q)
    ext = loads.generalized_force(robot, t, q, qd)
    dq, dqd = loads.derivatives(robot, t, q, qd)
    delta = _solve(H, ext)
    (qb,) = robot._states(("q",), q)
    qb = np.broadcast_to(qb, delta.shape)
    zeros = np.zeros_like(delta)
    dH = (robot.inverse_dynamics_derivatives(qb, zeros, delta, loads=(), obstacles=())[0]
          - robot.inverse_dynamics_derivatives(qb, zeros, zeros, loads=(), obstacles=())[0])
    shape = np.broadcast_shapes(H.shape[:-2], dq.shape[:-2])
    Hb = np.broadcast_to(H, shape + H.shape[-2:])
    out = (d[0] + np.linalg.solve(Hb, np.broadcast_to(dq - dH, shape + dq.shape[-2:])),
           d[1] + np.linalg.solve(Hb, np.broadcast_to(dqd, shape + dqd.shape[-2:])))
    return out + tuple(d[2:])


__all__ = ["PointLoad", "LineLoad", "StationLoads", "prepare", "resolve", "POINTS_PER_ARC",
           "FRAMES"]
