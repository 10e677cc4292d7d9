"""Static equilibrium: the shape under actuation, gravity, payload, tip wrench and loads along
the backbone (docs/model.md, Statics; docs/tendons.md).

The equilibrium is a zero of the static load balance, in the bending chart of the chain of
arcs (regular at straight, the actuator Jacobian constant there):

    F(u) = ID(u, 0, 0; w) - J_arc^T tau_arc = 0,      dF/du = d ID / du (u, 0, 0; w),

with tau_arc the per-arc actuator forces (paper actuators, or -C T of tendons) and
d ID / du from the analytic derivatives. A displacement-controlled drive has tensions
T(u) = k_t max(0, G u - l_slack + u_cmd), which adds G^T diag(k_t [taut]) G to dF/du.
Capstan friction along the routing (friction, motion) scales tendon k's tension on arc a by
f_ka(u) (model/tendons.py, capstan_factors): the term becomes G_f^T T with G_f = G scaled
arc by arc, and dF/du gains sum_k T_k sum_a G_ka^T df_ka/du.
Damped Newton (backtracking on |F|) from straight by default. Equilibrium is chart invariant
(F_q = (du/dq)^T F_u with du/dq invertible where the paper chart exists), so a paper-chart
robot gets the bending-chart solution converted.
"""
import numpy as np

from ..core import validation
from ..core.charts import to_bending, to_paper
from . import point_loads
from .contact import loads as contact_loads
from .tendons import capstan_factors


class StaticsError(RuntimeError):
    """static_equilibrium did not converge: .residual (the norm of the load balance, N and
    N m mixed, max norm), .iterations, .state (the last iterate, bending chart)."""

    def __init__(self, message, residual, iterations, state):
        super().__init__(message)
        self.residual, self.iterations, self.state = residual, iterations, state


def _statics_chain(robot):
    """The chain of arcs in the bending chart, with what cannot act at rest made neutral:
    paper actuators per arc (no tendons), no rotating slices, isotropic damping (both
    damping models give zero force at rest; the paper model has no limit at straight).
    Kept on the robot for its parameter vector (a copy at another base pose builds its own)."""
    key = robot.params.tobytes()
    cached = robot.__dict__.get("_statics_chain_cache")
    if cached is not None and cached[0] == key:
        return cached[1]
    chain = robot.with_options(segments=robot.segments, arcs=1, tendons=None,
                               coordinates="bending", slice_inertia="none",
                               damping_model="isotropic")
    robot.__dict__["_statics_chain_cache"] = (key, chain)
    return chain


def static_equilibrium(robot, actuation=None, tip_wrench=None, q0=None, displacement=None,
                       tol=1e-12, max_iter=100, loads=None, t=0.0, obstacles=None,
                       friction=None, motion=None):
    """The static state q (robot's chart, (3N,)) where the actuation, gravity, payload and a
    constant tip wrench (world frame) balance the elastic loads.

    actuation: the robot's actuator input (tensions T >= 0 with tendons, else the paper's
    actuator forces tau_act), None for none. displacement (tendons with a stiffness only;
    instead of actuation): commanded motor displacements u (m, n_t), T = k_t max(0, l - l_slack
    + u). q0: the starting state in the robot's chart (default straight at rest length;
    a paper-chart robot's start is converted). Raises StaticsError when Newton does not
    converge, ValueError for bad input and for a paper-chart robot whose solution has a
    straight arc (the paper chart cannot represent it). loads: PointLoad / LineLoad along the
    backbone (model/point_loads.py; None: robot.loads), evaluated at time t (s) and at rest
    (velocity 0), with their derivatives in Newton's matrix. obstacles: the robot's contact
    (model/contact/; None: robot.obstacles, [] none) at rest, its forces k d^p in the balance
    and their piecewise derivatives (on the active set of each iterate) in Newton's matrix;
    the line search on |F| keeps the iterates where the residual falls, also across the
    switches of the active set. friction (tendons only, with motion): the capstan
    coefficients mu >= 0, one per tendon (or one for all), of friction along the routing:
    the tension the drive gives (actuation, or the displacement drive's) is the tension at
    the base, and on every arc it passes it is that times exp(-m mu Theta), Theta the bend
    angle wrapped up to the arc's middle (docs/tendons.md, Friction along the routing);
    motion: one sign per tendon, +1 hauled in (the tension falls towards the tendon's end),
    -1 let out (it rises), 0 no friction."""
    n = robot.n_dof
    if displacement is not None and actuation is not None:
        raise ValueError("static_equilibrium: give actuation or displacement, not both")
    drive = None
    if displacement is not None:
        tmap = robot._tendon_map
        if tmap is None:
            raise ValueError("displacement: only for a robot with tendons (Robot(..., "
                             "tendons=[Tendon(..., stiffness=k_t)]))")
        disp = validation.as_float_array("displacement", displacement)
        if disp.shape != (tmap.n_tendons,):
            raise ValueError(f"displacement must have shape ({tmap.n_tendons},) (one motor "
                             f"displacement per tendon, m); got shape {disp.shape}")
        validation.check_finite("displacement", disp)
        tmap.tensions(np.zeros(tmap.n_tendons), disp)   # every tendon needs a stiffness
        drive = (tmap, disp)
        tau_arc = np.zeros(n)
    elif actuation is None:
        tau_arc = np.zeros(n)
    else:
        tau = validation.as_float_array("actuation", actuation)
        if tau.shape != (robot.n_actuators,):
            raise ValueError(f"actuation must have shape ({robot.n_actuators},) ("
                             + ("one tension per tendon" if robot.tendons is not None else
                                "three actuator forces per section") + f"); got {tau.shape}")
        tau_arc = robot._actuation(tau) if robot._arc_map is not None else tau
        validation.check_finite("actuation", tau_arc)
    if tip_wrench is not None:
        tip_wrench = validation.trailing_vector("tip_wrench", tip_wrench, 6,
                                                "force and moment at the tip, world frame")
        if tip_wrench.shape != (6,):
            raise ValueError(f"tip_wrench must have shape (6,), got {tip_wrench.shape}")
    for name, value in (("tol", tol), ("max_iter", max_iter)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be > 0, got {value!r}")

    capstan = _check_friction(robot, friction, motion)
    fixed_tensions = None
    if capstan is not None and drive is None:
        # the tensions act through the friction's state-dependent factors, not as tau_arc
        fixed_tensions = (np.zeros(robot._tendon_map.n_tendons) if actuation is None else
                          robot._tendon_map.check_tensions("actuation", tau))
        tau_arc = np.zeros(n)

    chain = _statics_chain(robot)
    t = point_loads.check_time(t)
    station = point_loads.prepare(chain, robot.loads if loads is None else
                                  loads.loads if isinstance(loads, point_loads.StationLoads)
                                  else point_loads.check_loads(loads))
    # the loads with the contact, if any (one object; the calls below then add nothing)
    station = contact_loads.resolve(chain, station, obstacles)
    station = () if station is None else station
    if q0 is None:
        u = np.zeros(n)
        u[2::3] = robot.rest_lengths()
    else:
        (q0,) = robot._states(("q0",), q0)
        if q0.shape != (n,):
            raise ValueError(f"q0 must have shape ({n},), got {q0.shape}")
        u = q0.copy() if robot.coordinates == "bending" else to_bending(q0)
    zeros = np.zeros(n)
    J_arc = chain.actuator_jacobian(u)            # constant in the bending chart
    f_act = J_arc.T @ tau_arc

    tmap_all = robot._tendon_map

    def tendon_tensions(u):
        if drive is not None:
            return drive[0].tensions(drive[0].G @ u, drive[1])
        return fixed_tensions

    def residual(u):
        F = chain.generalized_forces(u, zeros, zeros, tip_wrench=tip_wrench, loads=station,
                                     t=t, obstacles=()) - f_act
        if capstan is not None:
            f = capstan_factors(tmap_all, u, *capstan)[0]
            F += (tmap_all.G * np.repeat(f, 3, axis=1)).T @ tendon_tensions(u)
        elif drive is not None:
            tmap, disp = drive
            F += tmap.G.T @ tmap.tensions(tmap.G @ u, disp)
        return F

    def jacobian(u):
        dF = chain.inverse_dynamics_derivatives(u, zeros, zeros, tip_wrench=tip_wrench,
                                                loads=station, t=t, obstacles=())[0]
        G = tmap_all.G if tmap_all is not None else None
        if capstan is not None:
            f, df = capstan_factors(tmap_all, u, *capstan)
            Gf = G * np.repeat(f, 3, axis=1)
            T = tendon_tensions(u)
            G3 = G.reshape(G.shape[0], -1, 3)
            dF = dF + np.einsum("k,kac,kaj->acj", T, G3, df).reshape(n, n)
        else:
            Gf = G
        if drive is not None:
            tmap, disp = drive
            taut = (tmap.G @ u - tmap.slack_length + disp) > 0
            dF = dF + Gf.T @ ((tmap.stiffness * taut)[:, None] * tmap.G)
        return dF

    def size(F):
        return float(np.max(np.abs(F)))

    F = residual(u)
    # the size of the loads in play, for a relative tolerance
    scale = max(size(F), size(f_act), size(residual(u) + f_act), 1e-300)
    if drive is not None:
        tmap, disp = drive
        scale = max(scale, size(tmap.G.T @ tmap.tensions(tmap.G @ u, disp)))
    if fixed_tensions is not None:
        scale = max(scale, size(tmap_all.G.T @ fixed_tensions))
    it = 0
    for it in range(1, int(max_iter) + 1):
        if size(F) <= tol * scale:
            break
        try:
            step = -np.linalg.solve(jacobian(u), F)
        except np.linalg.LinAlgError:
            raise StaticsError(f"static_equilibrium: singular stiffness matrix after {it - 1} "
                               f"iterations (residual {size(F):.3g})", size(F), it - 1, u)
        alpha, accepted = 1.0, False
        while alpha >= 2.0 ** -30:
            trial = u + alpha * step
            if np.all(trial[2::3] > 0):
                F_trial = residual(trial)
                if np.all(np.isfinite(F_trial)) and size(F_trial) <= (1 - 1e-4 * alpha) * size(F):
                    accepted = True
                    break
            alpha *= 0.5
        if not accepted:
            # at the rounding floor a full step no longer lowers |F|: accept a converged state
            if size(step) <= 1e-13 * (1 + size(u)) and size(F) <= 1e-7 * scale:
                break
            raise StaticsError(f"static_equilibrium did not converge: no step lowers the "
                               f"residual after {it - 1} iterations (residual {size(F):.3g}, "
                               f"max norm of the load balance)", size(F), it - 1, u)
        u, F = trial, F_trial
    else:
        if size(F) > tol * scale:
            raise StaticsError(f"static_equilibrium did not converge in {int(max_iter)} "
                               f"iterations (residual {size(F):.3g}, max norm of the load "
                               f"balance; relative tolerance {tol:g} of {scale:.3g})",
                               size(F), int(max_iter), u)
    if robot.coordinates == "bending":
        return u
    try:
        return to_paper(u)
    except ValueError as exc:
        raise ValueError(f"static_equilibrium: the equilibrium has a straight arc, which the "
                         f"paper chart cannot represent ({exc}); use coordinates='bending'"
                         ) from None


def _check_friction(robot, friction, motion):
    """(mu (n_t,), motion (n_t,)) of the capstan friction, or None without it."""
    if friction is None and motion is None:
        return None
    tmap = robot._tendon_map
    if tmap is None:
        raise ValueError("friction: only for a robot with tendons (friction along a tendon's "
                         "routing)")
    if friction is None or motion is None:
        raise ValueError("friction and motion go together: friction the capstan coefficients "
                         "(one per tendon), motion the tendons' signs (+1 hauled in, -1 let "
                         "out, 0 none)")
    mu = validation.as_float_array("friction", friction)
    if mu.ndim == 0:
        mu = np.full(tmap.n_tendons, float(mu))
    if mu.shape != (tmap.n_tendons,):
        raise ValueError(f"friction must be one number or have shape ({tmap.n_tendons},) (one "
                         f"capstan coefficient per tendon); got shape {mu.shape}")
    if not np.all(np.isfinite(mu) & (mu >= 0)):
        raise ValueError(f"friction: every capstan coefficient must be finite and >= 0; got "
                         f"{mu.tolist()}")
    m = validation.as_float_array("motion", motion)
    if m.shape != (tmap.n_tendons,):
        raise ValueError(f"motion must have shape ({tmap.n_tendons},) (one sign per tendon); "
                         f"got shape {m.shape}")
    if not np.all(np.isin(m, (-1.0, 0.0, 1.0))):
        raise ValueError(f"motion: each tendon's sign must be +1 (hauled in), -1 (let out) or 0 "
                         f"(no friction); got {m.tolist()}")
    return mu, m


__all__ = ["StaticsError", "static_equilibrium"]
