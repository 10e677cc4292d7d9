"""Robot and Segment: the public API of ccdyn (see README)."""
import numbers
import warnings

import numpy as np

from .. import backends
from ..core import stations, validation
from . import point_loads
from .contact import loads as contact_loads
from ..core.conditioning import (ACTUATOR_CONDITION_WARNING, MASS_CONDITION_WARNING,
                           IllConditionedWarning, SingularityWarning, near_straight)
from .segment import PAPER_SEGMENT, Segment  # noqa: F401
from ..core.layout import COORDINATES, DAMPING_MODELS, FD_METHODS, MASS_MODELS, SLICE_INERTIA
PAPER_GRAVITY = (0.0, -9.8067, 0.0)
_Q, _Q_QD, _Q_QD_QDD, _Q_QD_TAU = ("q",), ("q", "qd"), ("q", "qd", "qdd"), ("q", "qd", "tau_act")


def _arc_counts(arcs, n_sections):
    """arcs: an integer in 1..MAX_ARCS for every section, or one per section; at most
    MAX_SEGMENTS arcs in all."""
    values = [arcs] * n_sections if isinstance(arcs, numbers.Integral) else arcs
    try:
        values = list(values)
    except TypeError:
        values = None
    if (values is None or len(values) != n_sections
            or not all(isinstance(k, numbers.Integral) and not isinstance(k, bool) and k >= 1
                       for k in values)):
        shown = repr(arcs) if len(repr(arcs)) <= 80 else repr(arcs)[:77] + "..."
        raise ValueError(f"arcs must be an integer >= 1 or a sequence of {n_sections} such "
                         f"integers (arcs per section), got {shown}")
    if max(values) > validation.MAX_ARCS:
        raise ValueError(f"arcs must be at most {validation.MAX_ARCS} per section, got "
                         f"{max(values)}")
    if sum(values) > validation.MAX_SEGMENTS:
        raise ValueError(f"arcs: at most {validation.MAX_SEGMENTS} arcs in all sections "
                         f"together, got {sum(values)} ({n_sections} sections)")
    return tuple(int(k) for k in values)


class Robot:
    """An N-segment constant-curvature continuum robot.

    Coordinates (docs/model.md), three per segment, in the chart ``coordinates`` names:
    "paper": q = [theta_1, r_1, phi_1, ..., theta_N, r_N, phi_N] (theta, r > 0);
    "bending": u = [tx_1, ty_1, L_1, ...], tx = theta cos phi, ty = theta sin phi, L = theta r
    (L > 0; straight, tx = ty = 0, is an ordinary state). ``damping_model``: "paper" (Eq. 30,
    damps the size of the curvature) or "isotropic" (damps the curvature vector's rate; smooth
    through straight). ``slice_inertia``: "none" (the paper's assumption A5: the slices carry
    translational inertia only) or "disk" (each slice is also a thin disk of radius R, the
    segment's radius, rotating with the slice frame: R^2/4 about the diameters and R^2/2
    about the backbone per unit mass; derive/rotation.py). Every method takes arrays with
    optional leading batch axes, shape (..., 3N), on both backends. ``loads``: standing
    PointLoad / LineLoad along the backbone (model/point_loads.py), what every method's
    ``loads=None`` applies (a robot file's [[loads]]; robot.loads). ``obstacles``: a Plane,
    Sphere, Cylinder, Tube or a list of them (model/contact/, docs/contact.md) that the robot
    touches through penalty forces at ``contact_stations`` stations per arc (None: ceil(L0 /
    rho) each; an integer, or one per arc) with spheres of ``contact_radius`` (None: each
    arc's segment radius), under the law ``contact`` (a Contact; None: its defaults): what
    every method's ``obstacles=None`` applies (robot.obstacles; a call's ``obstacles=[]``
    none). The contact acts like a load along the backbone (model/contact/loads.py).
    """

    def __init__(self, segments, gravity=PAPER_GRAVITY, base_rotation=None, base_position=None,
                 mass_model="consistent", backend="c", coordinates="paper",
                 damping_model="paper", arcs=1, tip_mass=0.0, tip_offset=None,
                 slice_inertia="none", tendons=None, loads=None, obstacles=None, contact=None,
                 contact_stations=None, contact_radius=None):
        segments = list(segments) if not isinstance(segments, Segment) else [segments]
        if not segments:
            raise ValueError("segments must contain at least one Segment")
        if len(segments) > validation.MAX_SEGMENTS:
            raise ValueError(f"segments: at most {validation.MAX_SEGMENTS} sections (arcs in "
                             f"all), got {len(segments)}")
        for k, seg in enumerate(segments):
            if not isinstance(seg, Segment):
                raise TypeError(f"segments[{k}] must be a Segment, got {type(seg).__name__}")
        # actuated sections, each a chain of k constant-curvature arcs driven by its actuators
        self.sections = tuple(segments)
        self.arcs = _arc_counts(arcs, len(segments))
        segments = [arc for seg, k in zip(segments, self.arcs) for arc in seg.split(k)]
        if mass_model not in MASS_MODELS:
            raise ValueError(f"mass_model must be one of {sorted(MASS_MODELS)}, got {mass_model!r}")
        if coordinates not in COORDINATES:
            raise ValueError(f"coordinates must be one of {sorted(COORDINATES)}, got "
                             f"{coordinates!r}")
        if damping_model not in DAMPING_MODELS:
            raise ValueError(f"damping_model must be one of {sorted(DAMPING_MODELS)}, got "
                             f"{damping_model!r}")
        if not isinstance(slice_inertia, str) or slice_inertia not in SLICE_INERTIA:
            raise ValueError(f"slice_inertia must be one of {sorted(SLICE_INERTIA)}, got "
                             f"{slice_inertia!r}")
        if backend not in ("c", "numpy"):
            raise ValueError(f"backend must be 'c' or 'numpy', got {backend!r}")
        self.segments = tuple(segments)
        self.gravity = validation.vector3("gravity", gravity)
        self.base_rotation = (np.eye(3) if base_rotation is None
                              else validation.rotation_matrix("base_rotation", base_rotation))
        self.base_position = (np.zeros(3) if base_position is None
                              else validation.vector3("base_position", base_position))
        self.mass_model = mass_model
        self.tip_mass = validation.positive_parameter("Robot", "tip_mass", tip_mass,
                                                      allow_zero=True)
        self.tip_offset = (np.zeros(3) if tip_offset is None
                           else validation.vector3("tip_offset", tip_offset))
        self.coordinates = coordinates
        self.damping_model = damping_model
        self.slice_inertia = slice_inertia
        self._n_segments = len(segments)
        params = np.ascontiguousarray(np.concatenate(
            [self.gravity, self.base_rotation.ravel(), self.base_position,
             [MASS_MODELS[mass_model], COORDINATES[coordinates], DAMPING_MODELS[damping_model],
              SLICE_INERTIA[slice_inertia]]]
            + [seg.as_vector() for seg in segments] + [[self.tip_mass], self.tip_offset]))
        params.flags.writeable = False   # the C kernels rely on its size and contents
        self._params = params
        self._backend = backends.make_backend(backend, self.n_segments)
        self.backend = self._backend.name
        # the thin C entry for calls on good input (None: every call is validated); made
        # below, once the actuation map is known
        self._fast = None
        # sections of several arcs: row sums of the per-arc actuator Jacobian (None: 1 arc each)
        per_arc = np.repeat(np.arange(len(self.sections)), self.arcs)
        self._arc_actuators = (3 * per_arc[:, None] + np.arange(3)).ravel()
        self._section_rows = None
        if len(per_arc) != len(self.sections):
            rows = np.zeros((3 * len(self.sections), self.n_dof))
            rows[self._arc_actuators, np.arange(self.n_dof)] = 1.0
            self._section_rows = rows
        # tendons replace the paper's actuators (model/tendons.py): tau_arc = -C T
        # standing loads along the backbone (model/point_loads.py): every method's loads=None
        self.loads = point_loads.prepare(self, () if loads is None else loads).loads
        self.obstacles, self.contact, self.contact_stations, self.contact_radius = \
            contact_loads.check_robot_contact(self, obstacles, contact, contact_stations,
                                              contact_radius)
        self.tendons, self._tendon_map = None, None
        if tendons is not None:
            from .tendons import TendonMap
            self._tendon_map = TendonMap(tendons, self.sections, self.arcs)
            self.tendons = self._tendon_map.tendons
        # tau_arc = _arc_map @ tau_act (None: the arcs take tau_act itself)
        self._arc_map = (-self._tendon_map.C if self._tendon_map is not None
                         else None if self._section_rows is None
                         else np.ascontiguousarray(self._section_rows.T))
        if self._arc_map is not None:
            self._arc_map.flags.writeable = False
        self._fast = self._thin_entry(params)
        expected = getattr(self._backend, "param_size", self.params.size)
        if expected != self.params.size:
            raise RuntimeError(f"the compiled kernels expect {expected} parameters for "
                               f"{self.n_segments} segment(s), the runtime built "
                               f"{self.params.size}: rebuild them (`ccdyn build`)")

    def _thin_entry(self, params):
        """The thin C entry's calls of this robot with the parameter vector params, the
        actuation map (_arc_map: a section's forces to its arcs, or tensions to the arcs'
        forces) applied in C, or None (the NumPy backend, or no thin entry)."""
        fast = backends.thin_entry() if self.backend == "c" else None
        if fast is None:
            return None
        if self._arc_map is None:
            return fast.Kernels(self.n_segments, params)
        return fast.Kernels(self.n_segments, params, self._arc_map,
                            self._tendon_map is not None)

    def _thin_derivatives(self, name, q, a, b, tip_wrench, base_motion, wrench_derivative):
        """The thin entry's derivatives `name` of good arrays, with the loads of ccdyn.h built
        here for one state (a tip wrench and a base motion of finite floats, of sizes 6 and
        9); None for anything else (the validated path then converts and explains).
        wrench_derivative: a pair, the second the derivatives by the tip wrench."""
        if self._fast is None:
            return None
        call = getattr(self._fast, name)
        if tip_wrench is None and base_motion is None and not wrench_derivative:
            return call(q, a, b)
        ext = None
        if tip_wrench is not None or base_motion is not None:
            if type(q) is not np.ndarray or q.ndim != 1:
                return None
            ext = np.zeros(15)
            for value, start, size in ((base_motion, 0, 9), (tip_wrench, 9, 6)):
                if value is None:
                    continue
                try:
                    v = np.asarray(value, dtype=float)
                except (TypeError, ValueError):
                    return None
                if v.shape != (size,) or not np.isfinite(v).all():
                    return None
                ext[start:start + size] = v
        return call(q, a, b, ext, wrench_derivative)

    @staticmethod
    def _blocks(d):
        """The three n x n blocks of a (..., 3, n, n) result."""
        return (d[0], d[1], d[2]) if d.ndim == 3 else (d[..., 0, :, :], d[..., 1, :, :],
                                                        d[..., 2, :, :])

    def _acting(self, loads, obstacles):
        """What a call's loads and obstacles apply (contact_loads.resolve), None at once when
        neither the call nor the robot has any (the common case, on the per-call path)."""
        if loads is None and obstacles is None and not self.loads and not self.obstacles:
            return None
        return contact_loads.resolve(self, loads, obstacles)

    @property
    def n_segments(self):
        return self._n_segments

    @property
    def n_dof(self):
        return 3 * self._n_segments

    @property
    def params(self):
        """The flat parameter vector the kernels take (read-only; layout in ccdyn.h)."""
        return self._params

    @classmethod
    def from_file(cls, path, **overrides):
        """The robot a TOML robot file describes (ccdyn_gen/files/robotfile.py; errors name the
        file, the key and the rule); overrides: constructor options (backend, ...)."""
        from ..files import robotfile
        segments, options, path = robotfile.read(path)
        options.update(overrides)
        try:
            return cls(segments, **options)
        except (TypeError, ValueError) as exc:
            raise robotfile.error_in(path, exc) from None

    def to_file(self, path):
        """Write this robot as a TOML robot file (Robot.from_file reads it back)."""
        from ..files import robotfile
        return robotfile.to_file(self, path)

    @classmethod
    def paper(cls, n_segments=2, **options):
        """The paper's robot (Table 1): two identical segments unless n_segments says otherwise."""
        return cls([Segment.paper()] * n_segments, **options)

    def __repr__(self):
        arcs = f", arcs={list(self.arcs)}" if self.n_segments != len(self.sections) else ""
        disk = ", slice_inertia='disk'" if self.slice_inertia != "none" else ""
        disk += f", tendons={len(self.tendons)}" if self.tendons is not None else ""
        disk += f", loads={len(self.loads)}" if self.loads else ""
        disk += f", obstacles={len(self.obstacles)}" if self.obstacles else ""
        return (f"Robot(n_segments={self.n_segments}{arcs}, coordinates={self.coordinates!r}, "
                f"mass_model={self.mass_model!r}, damping_model={self.damping_model!r}{disk}, "
                f"backend={self.backend!r})")

    def _options(self):
        """The constructor options that rebuild this robot (with its sections)."""
        return dict(gravity=self.gravity, base_rotation=self.base_rotation,
                    base_position=self.base_position, mass_model=self.mass_model,
                    backend=self.backend, coordinates=self.coordinates,
                    damping_model=self.damping_model, arcs=self.arcs,
                    tip_mass=self.tip_mass, tip_offset=self.tip_offset,
                    slice_inertia=self.slice_inertia,
                    tendons=None if self.tendons is None else list(self.tendons),
                    loads=list(self.loads), obstacles=list(self.obstacles),
                    contact=self.contact, contact_stations=self.contact_stations,
                    contact_radius=self.contact_radius)

    def with_options(self, **options):
        """A copy of this robot with some constructor options changed."""
        segments = options.pop("segments", self.sections)
        return Robot(segments, **{**self._options(), **options})

    def __reduce__(self):
        """A Robot pickles as its description (sections and options) and rebuilds its backend
        where it is unpickled (another process or machine; the compile cache makes that a
        one-time cost per machine)."""
        return (_rebuild_robot, (list(self.sections), self._options()))

    def at_base_pose(self, base_rotation, base_position):
        """This robot with its base at another pose (a moving base at one instant): a light
        copy sharing the compiled kernels, only base_rotation, base_position and the
        parameter vector p[3..14] differ (checked: a rotation matrix, a finite 3-vector)."""
        import copy
        R = validation.rotation_matrix("base_rotation", base_rotation)
        p = validation.vector3("base_position", base_position)
        moved = copy.copy(self)
        moved.base_rotation, moved.base_position = R, p
        params = self._params.copy()
        params[3:12], params[12:15] = R.ravel(), p
        params.flags.writeable = False
        moved._params = params
        if self._fast is not None:   # the thin entry holds the parameter vector it was made with
            moved._fast = self._thin_entry(params)
        return moved

    # ---- checked inputs -------------------------------------------------------------------
    def _states(self, names, *values):
        return validation.states(self.n_dof, self.n_segments, names, values, self.coordinates)

    def _with_ext(self, states, tip_wrench, base_motion):
        """The states broadcast with the ext array (..., 15) of a moving base and a tip wrench
        (world frame), or (states, None) when neither is given."""
        if tip_wrench is None and base_motion is None:
            return states, None
        parts = [np.zeros(9) if base_motion is None else validation.trailing_vector(
                     "base_motion", base_motion, 9, "base angular velocity, angular "
                     "acceleration and linear acceleration, world frame"),
                 np.zeros(6) if tip_wrench is None else validation.trailing_vector(
                     "tip_wrench", tip_wrench, 6, "force and moment at the tip, world frame")]
        try:
            batch = np.broadcast_shapes(*[a.shape[:-1] for a in list(states) + parts])
        except ValueError:
            raise ValueError("batch shapes cannot broadcast together: " + ", ".join(
                str(a.shape) for a in list(states) + parts)) from None
        ext = np.concatenate([np.broadcast_to(a, batch + a.shape[-1:]) for a in parts], axis=-1)
        return ([np.ascontiguousarray(np.broadcast_to(a, batch + a.shape[-1:])) for a in states],
                np.ascontiguousarray(ext))

    # ---- dynamics -------------------------------------------------------------------------
    def generalized_forces(self, q, qd, qdd, tip_wrench=None, base_motion=None, loads=None,
                           t=0.0, obstacles=None):
        """tau_load = ID(q, qd, qdd): the load side of Eq. 3, shape (..., 3N).

        tip_wrench (..., 6): [force (N), moment (N m)] in the world frame, acting on the robot
        at the tip point; it enters as -J_tip^T w, so that the equation of motion stays
        generalized_forces(q, qd, qdd, tip_wrench=w) = J_act^T tau_act. base_motion (..., 9):
        the base frame's angular velocity, angular acceleration and the base point's linear
        acceleration, world frame, at the pose base_rotation / base_position (a moving base).
        loads: PointLoad / LineLoad along the backbone (model/point_loads.py; None: the robot's
        own robot.loads, () none), acting on the robot: they enter as -tau_ext, evaluated at
        time t (s, default 0; for loads that are functions of time). obstacles: what the
        robot touches (model/contact/; None: robot.obstacles, [] none): their contact force
        Q_c(q, qd) enters like a load, as -Q_c.
        """
        if (station := self._acting(loads, obstacles)) is not None:
            return (self.generalized_forces(q, qd, qdd, tip_wrench, base_motion, loads=(),
                                            obstacles=())
                    - station.generalized_force(self, point_loads.check_time(t), q, qd))
        if tip_wrench is None and base_motion is None:
            if self._fast is not None:   # good input: C checks it; anything else: full path
                out = self._fast.generalized_forces(q, qd, qdd)
                if out is not None:
                    return out
        else:
            states, ext = self._with_ext(self._states(_Q_QD_QDD, q, qd, qdd), tip_wrench,
                                         base_motion)
            return self._backend.generalized_forces(*states, self.params, ext)
        q, qd, qdd = self._states(_Q_QD_QDD, q, qd, qdd)
        return self._backend.generalized_forces(q, qd, qdd, self.params)

    def load_terms(self, q, qd, qdd, tip_wrench=None, base_motion=None, loads=None, t=0.0,
                   obstacles=None):
        """Each load term: dict inertia (with the base's motion), gravity, extension, bending,
        damping, external (-J_tip^T w - tau_ext of the loads; zero without either) -> (..., 3N).
        They add up to generalized_forces(q, qd, qdd, tip_wrench, base_motion, loads, t,
        obstacles) (the contact's -Q_c in external)."""
        states, ext = self._with_ext(self._states(_Q_QD_QDD, q, qd, qdd), tip_wrench,
                                     base_motion)
        terms = self._backend.load_terms(*states, self.params, ext)
        names = ("inertia", "gravity", "extension", "bending", "damping", "external")
        out = {name: terms[..., k, :] for k, name in enumerate(names[:terms.shape[-2]])}
        out.setdefault("external", np.zeros_like(out["inertia"]))
        if (station := self._acting(loads, obstacles)) is not None:
            out["external"] = out["external"] - station.generalized_force(
                self, point_loads.check_time(t), q, qd)
        return out

    def mass_matrix(self, q):
        """H(q) = sum_i J_v^T o Q_vv o J_v (symmetric positive definite), shape (..., 3N, 3N)."""
        if self._fast is not None:
            out = self._fast.mass_matrix(q)
            if out is not None:
                return out
        (q,) = self._states(_Q, q)
        return self._backend.mass_matrix(q, self.params)

    def actuator_jacobian(self, q):
        """J_act = dl/dq (Eqs. 31-35), shape (..., 3S, 3N) for S sections of N arcs in all:
        block diagonal (3 x 3 blocks) when every section is one arc; a section of k arcs has
        a 3 x 3k block, its actuators' lengths being the sums over its arcs."""
        (q,) = self._states(_Q, q)
        J = self._backend.actuator_jacobian(q, self.params)
        if self._tendon_map is not None:   # tendons: J_t = C^T J_arc (model/tendons.py)
            return np.einsum("ak,...ab->...kb", self._tendon_map.C, J)
        return J if self._section_rows is None else self._section_rows @ J

    def actuator_lengths(self, q):
        """Actuator lengths l (docs/model.md, Actuators; Eqs. 31-32), shape (..., 3S): per section, the sum of
        l_ij over its arcs. With tendons: the tendon lengths (..., n_t), l_k = sum over the
        arcs it passes of L - d (tx cos b + ty sin b) (docs/model.md, Tendons)."""
        (q,) = self._states(_Q, q)
        if self._tendon_map is not None:
            from ..core.charts import to_bending
            u = q if self.coordinates == "bending" else to_bending(q)
            return u @ self._tendon_map.G.T
        R = np.array([seg.radius for seg in self.segments])[:, None]
        beta = 2 * np.pi * np.arange(1, 4) / 3 - np.pi / 6
        a, b, c = q[..., 0::3, None], q[..., 1::3, None], q[..., 2::3, None]
        if self.coordinates == "bending":
            arc = c - R * (a * np.cos(beta) + b * np.sin(beta))
        else:
            arc = a * (b - R * np.cos(beta - c))
        arc = arc.reshape(q.shape)
        return arc if self._section_rows is None else arc @ self._section_rows.T

    @property
    def n_actuators(self):
        """3 per actuated section, or the number of tendons."""
        return 3 * len(self.sections) if self.tendons is None else len(self.tendons)

    def actuator_condition(self, q):
        """2-norm condition number of each section's actuator Jacobian (3 x 3k), shape (..., S)."""
        if self.tendons is not None:
            raise ValueError("actuator_condition: a robot with tendons has no per-section "
                             "actuator blocks; use np.linalg.cond(robot.actuator_jacobian(q))")
        J = self.actuator_jacobian(q)
        cols = np.cumsum((0,) + self.arcs) * 3
        return np.stack([np.linalg.cond(J[..., 3 * s:3 * s + 3, cols[s]:cols[s + 1]])
                         for s in range(len(self.sections))], axis=-1)

    def _actuation(self, tau_act):
        """Per-arc actuation (..., 3N) from per-section tau_act (..., 3S): every arc of a
        section sees its section's three actuator forces, so J_act^T tau_act is exactly the
        per-arc J_arc^T tau_section."""
        if self._fast is not None:   # good input: mapped in C (the same sums); else checked
            out = self._fast.actuation(tau_act)
            if out is not None:
                return out
        tau = validation.as_float_array("tau_act", tau_act)
        if self._tendon_map is not None:   # tensions T >= 0 -> tau_arc = -C T
            validation.check_finite("tensions", tau)
            return self._tendon_map.per_arc(self._tendon_map.check_tensions("tensions", tau))
        if not tau.shape or tau.shape[-1] != self.n_actuators:
            raise ValueError(f"tau_act must have shape (..., {self.n_actuators}) (3 actuator "
                             f"forces for each of {len(self.sections)} section(s)); got shape "
                             f"{tau.shape}")
        validation.check_finite("tau_act", tau)
        return np.ascontiguousarray(tau[..., self._arc_actuators])

    def actuator_fit(self, q, qd, qdd, tip_wrench=None, base_motion=None, loads=None, t=0.0,
                     obstacles=None):
        """Actuator forces for a motion when a section has more arcs (3k coordinates) than
        actuators (3): the least-squares problem of inverse dynamics, in the metric of the
        motion. tau_act minimizes |qdd - FD(q, qd, tau_act)|_H, i.e. the accelerations the
        actuators can produce that are closest, in kinetic-energy norm, to the requested qdd:
        tau_act = (J H^-1 J^T)^-1 J H^-1 tau_load. Returns a dict: tau_act (..., 3S);
        residual = tau_load - J^T tau_act (..., 3N), the generalized force no actuation can
        supply (0 when the motion is achievable); qdd, the achieved acceleration
        FD(q, qd, tau_act). With one arc per section this is tau_act = J^-T tau_load exactly.
        With tendons: the tensions T >= 0 minimizing the same norm of qdd - FD(q, qd, T)
        (nonnegative least squares); residual = tau_load + J_t^T T. loads, t, obstacles: as
        for :meth:`generalized_forces`.
        """
        q, qd, qdd = self._states(_Q_QD_QDD, q, qd, qdd)
        load = self.generalized_forces(q, qd, qdd, tip_wrench, base_motion, loads, t, obstacles)
        J = self.actuator_jacobian(q)
        H = self.mass_matrix(q)
        if self._tendon_map is not None:
            from .tendons import nonnegative_fit
            T = nonnegative_fit(load, J, H)
            residual = load + np.einsum("...ka,...k->...a", J, T)
            achieved = qdd - np.linalg.solve(H, residual[..., None])[..., 0]
            return {"tau_act": T, "residual": residual, "qdd": achieved}
        Hinv_Jt = np.linalg.solve(H, np.swapaxes(J, -1, -2))
        A = J @ Hinv_Jt
        shape = np.broadcast_shapes(A.shape[:-2], load.shape[:-1])
        rhs = np.einsum("...ka,...k->...a", np.broadcast_to(Hinv_Jt, shape + Hinv_Jt.shape[-2:]),
                        np.broadcast_to(load, shape + load.shape[-1:]))
        tau = np.linalg.solve(np.broadcast_to(A, shape + A.shape[-2:]), rhs[..., None])[..., 0]
        residual = load - np.einsum("...ka,...k->...a", J, tau)
        achieved = qdd - np.linalg.solve(H, residual[..., None])[..., 0]
        return {"tau_act": tau, "residual": residual, "qdd": achieved}

    def inverse_dynamics(self, q, qd, qdd, tip_wrench=None, base_motion=None, loads=None,
                         t=0.0, obstacles=None):
        """Actuator forces tau_act = J_act^{-T} tau_load, shape (..., 3S).

        J_act is singular at theta = 0 in the paper chart; when a segment's actuator Jacobian
        has a condition number above 1e10 a :class:`SingularityWarning` is issued (see
        actuator_condition). A section of k > 1 arcs has more coordinates than actuators:
        then this is the least-squares solution of :meth:`actuator_fit` (see its residual).
        loads, t, obstacles: as for :meth:`generalized_forces`.
        """
        if (station := self._acting(loads, obstacles)) is not None:
            return point_loads.inverse_dynamics(self, station, q, qd, qdd, tip_wrench,
                                                base_motion, t)
        if tip_wrench is None and base_motion is None and self._fast is not None and (
                self._arc_map is None):   # (the C entry declines near-straight paper-chart states)
            out = self._fast.inverse_dynamics(q, qd, qdd)
            if out is not None:
                return out
        if self._arc_map is not None:   # several arcs or tendons: (nonnegative) least squares
            return self.actuator_fit(q, qd, qdd, tip_wrench, base_motion)["tau_act"]
        q, qd, qdd = self._states(_Q_QD_QDD, q, qd, qdd)
        if near_straight(self.coordinates, q):
            cond = self.actuator_condition(q)
            if not np.all(cond < ACTUATOR_CONDITION_WARNING):
                warnings.warn(f"actuator Jacobian nearly singular (condition number up to "
                              f"{np.max(cond):.3g}; theta -> 0): tau_act is ill-determined",
                              SingularityWarning, stacklevel=2)
        (q, qd, qdd), ext = self._with_ext((q, qd, qdd), tip_wrench, base_motion)
        return self._backend.inverse_dynamics(q, qd, qdd, self.params, ext)

    def forward_dynamics(self, q, qd, tau_act, method="direct", tip_wrench=None,
                         base_motion=None, loads=None, t=0.0, obstacles=None):
        """qdd from H qdd = J_act^T tau_act - ID(q, qd, 0) (Eq. 41), shape (..., 3N).

        method "direct" (default): H from Q_vv and a Cholesky solve; "paper": H column by
        column by Eq. 40 (n + 1 inverse-dynamics calls), then the same solve; "aba": the
        articulated-body recursion, O(N) without forming H; "cholesky": H and Cholesky at
        every N. The C library's "direct" is "cholesky" for short chains and "aba" from
        CCDYN_FD_ABA_FROM segments on (csrc/ccdyn.h), where it is faster; the results of
        the methods differ only by rounding.
        tau_act: (..., 3S), three actuator forces per section; with tendons the tensions
        (..., n_t), T >= 0, entering as -J_t^T T. tip_wrench, base_motion, loads, t: as for
        :meth:`generalized_forces` (the loads add H^-1 tau_ext). obstacles: as for
        :meth:`generalized_forces` (the contact adds H^-1 Q_c).
        """
        if (station := self._acting(loads, obstacles)) is not None:
            return point_loads.forward_dynamics(self, station, q, qd, tau_act, method,
                                                tip_wrench, base_motion, t)
        if tip_wrench is None and base_motion is None and self._fast is not None:
            # good input: C checks it and maps the sections' actuation (or the tensions) onto
            # the arcs; anything else: the full path
            out = self._fast.forward_dynamics(q, qd, tau_act, method)
            if out is not None:
                return out
        if self._arc_map is not None:
            tau_act = self._actuation(tau_act)
        if method not in FD_METHODS:
            raise ValueError(f"method must be 'direct', 'paper', 'aba' or 'cholesky', got {method!r}")
        q, qd, tau = self._states(_Q_QD_TAU, q, qd, tau_act)
        self._warn_if_ill_conditioned(q, stacklevel=2, what="qdd")
        (q, qd, tau), ext = self._with_ext((q, qd, tau), tip_wrench, base_motion)
        try:
            result = self._backend.forward_dynamics(q, qd, tau, self.params, method, ext)
        except np.linalg.LinAlgError:
            cond = np.max(self.mass_matrix_condition(q))
            hint = ("; the coordinates (theta, r, phi) are singular at zero curvature, so a state "
                    "this close to straight cannot be solved in them (use coordinates='bending')"
                    if self.coordinates == "paper" else "")
            raise np.linalg.LinAlgError(
                f"forward dynamics: the mass matrix is not positive definite to working "
                f"precision (scaled condition number {cond:.3g}){hint}") from None
        return result

    def energy(self, q, qd):
        """(kinetic, potential): T and V = V_gvt + V_ext + V_bnd, each of shape (...)."""
        q, qd = self._states(_Q_QD, q, qd)
        e = self._backend.energy(q, qd, self.params)
        return e[..., 0], e[..., 1]

    def mass_matrix_condition(self, q):
        """Condition number of the Jacobi-scaled H (D^-1/2 H D^-1/2), shape (...).

        The coordinates (theta, r, phi) are singular at zero curvature, so H itself becomes
        ill-conditioned near straight; this is the number that governs the solve's accuracy.
        """
        H = self.mass_matrix(q)
        d = 1.0 / np.sqrt(np.einsum("...ii->...i", H))
        eig = np.linalg.eigvalsh(H * d[..., :, None] * d[..., None, :])
        with np.errstate(divide="ignore"):
            return np.where(eig[..., 0] > 0, eig[..., -1] / eig[..., 0], np.inf)

    # ---- geometry -------------------------------------------------------------------------
    def backbone(self, q, n_points=21):
        """World positions of n_points slices per segment, shape (..., N, n_points, 3): the
        stations at x = 0, 1/(n_points - 1), ..., 1 of each segment (:meth:`pose`)."""
        (q,) = self._states(_Q, q)
        n_points = validation.count("n_points", n_points, minimum=2)
        x = np.tile(np.linspace(0.0, 1.0, n_points), self.n_segments)
        index = np.repeat(np.arange(self.n_segments), n_points)
        position = self._backend.stations(q, self.params, index, x)[0]
        return position.reshape(q.shape[:-1] + (self.n_segments, n_points, 3))

    def tip_position(self, q):
        """World position of the tip point (the last segment's end), (..., 3)."""
        return self.pose(q, self._total_rest_length)[0]

    @property
    def _total_rest_length(self):
        total = self.__dict__.get("_total_rest_length_cache")
        if total is None:   # segments are immutable (a tuple of frozen Segments)
            total = self.__dict__["_total_rest_length_cache"] = float(self.rest_lengths().sum())
        return total

    def pose(self, q, s):
        """World positions and rotations of backbone stations (docs/kinematics.md).

        s: the rest arc length from the base (m), 0 <= s <= rest_lengths().sum(); a number or
        a 1-D array of m stations. Returns (position, rotation): (..., 3) and (..., 3, 3) for a
        number, (..., m, 3) and (..., m, 3, 3) for an array, world frame (the base pose
        base_rotation / base_position included). The rotation's columns are the station
        frame's axes: the third is the backbone's tangent. The tip frame is
        pose(q, rest_lengths().sum()).
        """
        if self._fast is not None:   # one station, good input: C checks it; else full path
            out = self._fast.pose(q, s)
            if out is not None:
                return out
        (q,) = self._states(_Q, q)
        index, x, scalar = stations.locate(s, self.rest_lengths())
        position, rotation = self._backend.stations(q, self.params, index, x)
        return (position[..., 0, :], rotation[..., 0, :, :]) if scalar else (position, rotation)

    def jacobian(self, q, s):
        """The geometric Jacobian of backbone stations: [v; w] = J qd (docs/kinematics.md).

        s: as for :meth:`pose`. Returns J of shape (..., 6, n) for a number, (..., m, 6, n) for
        an array: rows 0-2 the station's linear velocity, rows 3-5 its frame's angular
        velocity, both world frame, for the base at rest (a moving base adds its own motion).
        Analytic in both charts (exact at straight in the bending chart).
        """
        if self._fast is not None:   # one station, good input: C checks it; else full path
            out = self._fast.jacobian(q, s)
            if out is not None:
                return out
        (q,) = self._states(_Q, q)
        index, x, scalar = stations.locate(s, self.rest_lengths())
        J = self._backend.stations(q, self.params, index, x, True)[2]
        return J[..., 0, :, :] if scalar else J

    def inverse_kinematics(self, position, orientation=None, s=None, q0=None, weights=None,
                           **options):
        """The coordinates (all arcs') that put station s (default the tip) at position (...,
        3) and, if given, orientation (..., 3, 3), world frame: projected Levenberg-Marquardt on
        the analytic Jacobian within bounds that keep the model valid, with restarts; an
        InverseKinematicsResult (q, errors, success, actuator_lengths, ...), or
        UnreachableTargetError (a ValueError). Options (tol, max_iter, length_range,
        max_bending, equal_arcs, ...): docs/kinematics.md and
        :func:`ccdyn_gen.model.inverse_kinematics.inverse_kinematics`."""
        from .inverse_kinematics import inverse_kinematics
        return inverse_kinematics(self, position, orientation, s, q0, weights, **options)

    def payload_position(self, q):
        """World position of the tip payload (tip_mass at tip_offset in the tip frame), (..., 3)."""
        (q,) = self._states(_Q, q)
        return self._backend.payload_position(q, self.params)

    def rest_lengths(self):
        return np.array([seg.rest_length for seg in self.segments])

    def state_from_curvature(self, kappa, phi, length=None):
        """The state, in this robot's chart, of curvatures kappa_i, plane angles phi_i and arc
        lengths (default: rest lengths) of the sections (each of its arcs gets the section's
        curvature and plane, and its share of the length). kappa = 0 (straight) needs
        coordinates="bending"."""
        S, per_arc = len(self.sections), np.repeat(np.arange(len(self.sections)), self.arcs)
        kappa = np.broadcast_to(np.asarray(kappa, float), (S,))[per_arc]
        phi = np.broadcast_to(np.asarray(phi, float), (S,))[per_arc]
        length = self.rest_lengths() if length is None else (np.broadcast_to(
            np.asarray(length, float), (S,)) / np.asarray(self.arcs))[per_arc]
        q = np.empty(self.n_dof)
        if self.coordinates == "bending":
            theta = kappa * length
            q[0::3], q[1::3], q[2::3] = theta * np.cos(phi), theta * np.sin(phi), length
            return q
        if not np.all(kappa > 0):
            raise ValueError("kappa must be > 0 in the paper chart (theta, r, phi), which cannot "
                             f"represent a straight segment (got {kappa.tolist()}); use a robot "
                             "with coordinates='bending'")
        q[0::3], q[1::3], q[2::3] = kappa * length, 1.0 / kappa, phi
        return q

    def simulate(self, q0, qd0, duration, actuation=None, t_eval=None, **solver_options):
        """Integrate the forward dynamics; see :func:`ccdyn_gen.simulation.simulate.simulate`."""
        from ..simulation.simulate import simulate
        return simulate(self, q0, qd0, duration, actuation=actuation, t_eval=t_eval,
                        **solver_options)

    def stepper(self, dt, method=None, batch=None, **integrator_options):
        """A fixed-rate stepper of this robot (or of `batch` copies of it): reset(q, qd), then
        step(actuation, loads=None) advances exactly dt with the integrator's state kept
        between the steps; see :class:`ccdyn_gen.simulation.stepper.Stepper`."""
        from ..simulation.stepper import Stepper
        return Stepper(self, dt, method=method, batch=batch, **integrator_options)

    # ---- statics and tendon drives (model/statics.py, model/tendons.py) --------------------
    def static_equilibrium(self, actuation=None, tip_wrench=None, q0=None, displacement=None,
                           tol=1e-12, max_iter=100, loads=None, t=0.0, obstacles=None,
                           friction=None, motion=None):
        """The static shape (3N,) under actuation (tensions, or the paper's actuator forces),
        gravity, payload and a constant tip wrench, by damped Newton on the analytic
        derivatives, from straight by default; see :func:`ccdyn_gen.model.statics.static_equilibrium`
        (StaticsError, a RuntimeError, when it does not converge). loads: along the backbone
        (None: robot.loads), evaluated at time t and at rest. obstacles: what the robot rests
        on or is pushed against (None: robot.obstacles, [] none), their contact forces at
        rest in the balance. friction, motion: capstan friction along the tendons' routing
        (per-tendon coefficients mu >= 0 and signs, +1 hauled in, -1 let out, 0 none;
        docs/tendons.md, Friction along the routing)."""
        from .statics import static_equilibrium
        return static_equilibrium(self, actuation, tip_wrench, q0, displacement, tol, max_iter,
                                  loads, t, obstacles, friction, motion)

    def tendon_tensions(self, q, displacement):
        """Tensions (..., n_t) of displacement-controlled tendons (Tendon(..., stiffness=k_t)):
        T = k_t max(0, l(q) - slack_length + u), u the commanded motor displacements (m, > 0
        hauls in); a slack tendon carries 0 (docs/model.md, Tendons)."""
        if self._tendon_map is None:
            raise ValueError("tendon_tensions: this robot has no tendons")
        u = validation.as_float_array("displacement", displacement)
        validation.check_finite("displacement", u)
        if not u.shape or u.shape[-1] != len(self.tendons):
            raise ValueError(f"displacement must have shape (..., {len(self.tendons)}); got "
                             f"{u.shape}")
        return self._tendon_map.tensions(self.actuator_lengths(q), u)

    def displacement_drive(self, displacement):
        """actuation(t, q, qd) -> tensions for simulate, of motor displacements u (n_t,) or a
        function u(t) (see :meth:`tendon_tensions`)."""
        if self._tendon_map is None:
            raise ValueError("displacement_drive: this robot has no tendons")
        if not callable(displacement):
            self.tendon_tensions(self.state_from_curvature(0.1, 0.0), displacement)   # checks
        return _DisplacementDrive(self, displacement)

    # ---- analytic derivatives (backends/numpy/derivatives.py, ccdyn_derivatives.h) ----
    def inverse_dynamics_derivatives(self, q, qd, qdd, tip_wrench=None, base_motion=None,
                                     wrench_derivative=False, loads=None, t=0.0,
                                     obstacles=None):
        """(d tau_load/dq, d tau_load/dqd, d tau_load/dqdd = H) of tau_load = ID(q, qd, qdd)
        (:meth:`generalized_forces`, with the same tip_wrench and base_motion, held fixed),
        each (..., 3N, 3N): entry [r, c] = d tau_r / d x_c. wrench_derivative=True appends
        d tau_load / d tip_wrench = -J_tip^T, (..., 3N, 6) (J_tip: qd -> the tip point's
        velocity and the tip frame's angular velocity, world frame; tau_load is linear in the
        wrench). The payload is included. Bending chart, "paper" damping, theta_i = 0
        exactly: that force's derivatives are returned as 0 (see ccdyn_gen/backends/numpy/derivatives.py).
        With slice_inertia="disk" the slices' rotation is included. loads, t: as for
        :meth:`generalized_forces`, their derivatives by q and qd included
        (point_loads.StationLoads.derivatives); obstacles: the contact's, exact on the active
        set at the state (ContactModel.derivatives)."""
        if (station := self._acting(loads, obstacles)) is not None:
            return point_loads.inverse_dynamics_derivatives(
                self, station, q, qd, qdd, tip_wrench, base_motion, wrench_derivative, t)
        plain = tip_wrench is None and base_motion is None and not wrench_derivative
        # good arrays: the thin entry, checked in C
        d = self._thin_derivatives("inverse_dynamics_derivatives", q, qd, qdd, tip_wrench,
                                   base_motion, wrench_derivative)
        if d is not None:
            return (*self._blocks(d[0]), d[1]) if wrench_derivative else self._blocks(d)
        if plain:
            fast = getattr(self._backend, "derivatives_if_good", None)
            d = fast(0, q, qd, qdd, self._params) if fast is not None else None
            if d is not None:   # one good state: the C code checks it
                return self._blocks(d)
        states, ext = self._with_ext(self._states(_Q_QD_QDD, q, qd, qdd), tip_wrench,
                                     base_motion)
        d = self._backend.inverse_dynamics_derivatives(*states, self.params, ext,
                                                       wrench_derivative)
        d, dw = d if wrench_derivative else (d, None)
        out = (d[..., 0, :, :], d[..., 1, :, :], d[..., 2, :, :])
        return out + (dw,) if wrench_derivative else out

    def _warn_if_ill_conditioned(self, q, stacklevel, what="qdd and its derivatives"):
        """Paper chart, some theta below NEAR_STRAIGHT, and H's scaled condition number above
        MASS_CONDITION_WARNING -> IllConditionedWarning (nothing is computed otherwise)."""
        if not near_straight(self.coordinates, q):
            return
        cond = np.max(self.mass_matrix_condition(q))
        if cond > MASS_CONDITION_WARNING:
            warnings.warn(f"mass matrix ill-conditioned near straight (scaled condition number "
                          f"{cond:.3g}): {what} {'is' if what == 'qdd' else 'are'} accurate "
                          f"only to about {cond * 2.2e-16:.1g} relative", IllConditionedWarning,
                          stacklevel=stacklevel + 1)

    def _forward_dynamics_derivatives(self, q, qd, tau_act, tip_wrench, base_motion,
                                      wrench_derivative, stacklevel, loads=None, t=0.0,
                                      obstacles=None):
        if (station := self._acting(loads, obstacles)) is not None:
            return point_loads.forward_dynamics_derivatives(
                self, station, q, qd, tau_act, tip_wrench, base_motion, wrench_derivative, t,
                stacklevel)
        rows = self._arc_map   # sections of k arcs, tendons: tau_arc = _arc_map tau_act
        plain = tip_wrench is None and base_motion is None and not wrench_derivative
        dw = None
        # good arrays: the thin entry (it maps tau in C)
        d = self._thin_derivatives("forward_dynamics_derivatives", q, qd, tau_act, tip_wrench,
                                   base_motion, wrench_derivative)
        if d is not None and wrench_derivative:
            d, dw = d
        if d is None:
            tau_act = tau_act if rows is None else self._actuation(tau_act)
            fast = getattr(self._backend, "derivatives_if_good", None) if plain else None
            d = fast(1, q, qd, tau_act, self._params) if fast is not None else None
        if d is None:
            q, qd, tau = self._states(_Q_QD_TAU, q, qd, tau_act)
            self._warn_if_ill_conditioned(q, stacklevel + 1)
            (q, qd, tau), ext = self._with_ext((q, qd, tau), tip_wrench, base_motion)
            try:
                d = self._backend.forward_dynamics_derivatives(q, qd, tau, self.params, ext,
                                                               wrench_derivative)
            except np.linalg.LinAlgError:
                cond = np.max(self.mass_matrix_condition(q))
                hint = ("; the coordinates (theta, r, phi) are singular at zero curvature, so a "
                        "state this close to straight cannot be solved in them (use "
                        "coordinates='bending')" if self.coordinates == "paper" else "")
                raise np.linalg.LinAlgError(
                    f"forward dynamics derivatives: the mass matrix is not positive definite "
                    f"to working precision (scaled condition number {cond:.3g}){hint}"
                ) from None
            if wrench_derivative:
                d, dw = d
        dq, dqd, dtau = self._blocks(d)
        out = (dq, dqd, dtau if rows is None else dtau @ rows)
        return out + (dw,) if wrench_derivative else out

    def forward_dynamics_derivatives(self, q, qd, tau_act, tip_wrench=None, base_motion=None,
                                     wrench_derivative=False, loads=None, t=0.0,
                                     obstacles=None):
        """(d qdd/dq, d qdd/dqd, d qdd/d tau_act) of qdd = :meth:`forward_dynamics` (with the
        same tip_wrench and base_motion, held fixed), shapes (..., 3N, 3N), (..., 3N, 3N),
        (..., 3N, 3S): analytic, H^-1 times the derivatives of the inverse dynamics at qdd (and
        of J_act^T tau_act). wrench_derivative=True appends d qdd / d tip_wrench =
        H^-1 J_tip^T, (..., 3N, 6). Near straight in the paper chart it warns
        (IllConditionedWarning) exactly where forward_dynamics does; a mass matrix that is not
        positive definite raises numpy.linalg.LinAlgError. With slice_inertia="disk" the
        slices' rotation is included. loads, t, obstacles: as for :meth:`forward_dynamics`, their
        derivatives included (the contact's on its active set at the state)."""
        return self._forward_dynamics_derivatives(q, qd, tau_act, tip_wrench, base_motion,
                                                  wrench_derivative, 2, loads, t, obstacles)

    def linearize(self, q, qd, tau_act, tip_wrench=None, base_motion=None,
                  wrench_derivative=False, loads=None, t=0.0, obstacles=None):
        """(A, B) of x' = f(x, u) at (q, qd, tau_act), x = [q, qd], u = tau_act:
        A = [[0, I], [dqdd/dq, dqdd/dqd]] (..., 6N, 6N), B = [[0], [dqdd/dtau_act]]
        (..., 6N, 3S; with tendons u = T and (..., 6N, n_t)), with the tip_wrench and
        base_motion of :meth:`forward_dynamics` held
        fixed. wrench_derivative=True: (A, B, E), E = [[0], [dqdd/d tip_wrench]] (..., 6N, 6),
        the tip wrench as a further input (a disturbance, or a contact force to plan).
        Warns and raises as :meth:`forward_dynamics_derivatives`. See the LQR example in the
        README. loads, t: as for :meth:`forward_dynamics`, held as they are (their dependence on
        the state in A). obstacles (None: robot.obstacles): with contact the linearization is
        piecewise, valid while the active set stays: the result is then a
        contact.loads.Linearization, the same tuple with .touching (..., m) (which stations
        touch at the point), .s (their rest arc lengths) and .contact (the ContactForces)."""
        d = self._forward_dynamics_derivatives(q, qd, tau_act, tip_wrench, base_motion,
                                               wrench_derivative, 2, loads, t, obstacles)
        A, B = self._backend.linearization(*d[:3])
        out = (A, B)
        if wrench_derivative:
            E = np.zeros(B.shape[:-1] + (6,))
            E[..., self.n_dof:, :] = d[3]
            out = (A, B, E)
        return contact_loads.linearization(self, out, q, qd, loads, obstacles)


class _DisplacementDrive:
    """Tensions of displacement-controlled tendons as a simulate actuation (picklable)."""

    def __init__(self, robot, displacement):
        self.robot, self.displacement = robot, displacement

    def __call__(self, t, q, qd):
        u = self.displacement(t) if callable(self.displacement) else self.displacement
        return self.robot.tendon_tensions(q, u)


def _rebuild_robot(sections, options):
    return Robot(sections, **options)


def curvature(q):
    """kappa_i = 1 / r_i, shape (..., N)."""
    return 1.0 / np.asarray(q)[..., 1::3]


__all__ = ["Robot", "Segment", "SingularityWarning", "IllConditionedWarning", "curvature"]
