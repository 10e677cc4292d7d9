"""Time integration of the forward dynamics: ``simulate`` (also ``robot.simulate``).

    from ccdyn_gen import paper_case
    from ccdyn_gen.simulation import simulate
    robot, q0, qd0, tau = paper_case("out-of-plane")
    traj = simulate(robot, q0, qd0, 2.0, actuation=tau)          # a Trajectory
    trajs = simulate(robot, q0s, None, 2.0, actuation=tau)       # q0s (B, 3N): B Trajectory
    traj.save("out.npz")

The state y = [q, qd] is integrated with qdd = forward dynamics(q, qd, tau_act) by one of
two integrators:

- ``integrator="compiled"`` (default on the C backend; ``"cvode"`` is its old name, still
  taken): the compiled loop (:mod:`ccdyn_gen.simulation.solvers.compiled`), one C driver
  running the C forward dynamics with no Python in the loop, by SUNDIALS CVODE's Adams or BDF
  or the loop's own ESDIRKs ("esdirk3", the stiff default, and "esdirk4"); root finding stops
  the run at the
  edge of the valid region; batches run on all cores. A callable actuation is called from C
  through a cffi callback.
- ``integrator="solve_ivp"`` (default on the NumPy backend, or when ``method`` names a SciPy
  solver): :mod:`ccdyn_gen.simulation.solvers.ivp`, ``scipy.integrate.solve_ivp`` over the
  public ``robot.forward_dynamics``.

When the compiled loop is unavailable (scikit-sundae missing, no compiler, link failure),
``simulate`` falls back to solve_ivp with an :class:`IntegratorFallbackWarning` naming the
reason, as the C backend falls back to NumPy.

Module layout (data flows one way): robot -> solvers (policy, compiled, ivp) -> plan, batch
-> simulate -> trajectory -> plots / command. This module re-exports the names that used to live here (paper_case,
PAPER_CASES, Trajectory, relative_error, robot_description, ...) from cases, trajectory and
description; ``run_case`` and ``summary`` live in :mod:`ccdyn_gen.cli.simulate_case`.
"""
import numbers
import warnings

import numpy as np

from .cases import PAPER_CASES, PAPER_DURATION, PAPER_KAPPA, paper_case  # noqa: F401
from ..files.description import robot_description, robot_from_description  # noqa: F401
from .arcs import arc_chain as _arc_chain, per_arc as _per_arc
from .batch import _per_state_loads, _run_state, _simulate_batch  # noqa: F401
from .plan import (DEFAULT_CHART, DEFAULT_OUTPUT_STEP, LENGTH_MARGIN,  # noqa: F401
                   MAX_DEFAULT_DURATION, R_MIN, THETA_MIN, _actuation_function, _batch_free,
                   _Plan)
from .progress import Progress as _Progress
from .records import PROGRESS_DELAY  # noqa: F401
from .results import (CallableError, CallableReturnError, IntegrationResult,  # noqa: F401
                      IntegratorFallbackWarning, SimulationStopped, callable_failure,
                      is_bad_return)
from .solvers import compiled as _cvode, ivp as _ivp  # noqa: F401
from .solvers.compiled import BlockSolverFallbackWarning  # noqa: F401
from .solvers.policy import (CVODE_METHODS, CVODE_OPTIONS, COMPILED_METHODS,  # noqa: F401
                             COMPILED_OPTIONS, DEFAULT_SOLVER, DEFAULT_SOLVERS,
                             INTEGRATOR_ALIASES, INTEGRATORS, JACOBIAN_METHODS,
                             SOLVE_IVP_DEFAULT_JACOBIAN, SOLVE_IVP_DEFAULTS, STIFF_SOLVER,
                             STIFF_SOLVER_BDF, STIFFNESS_RATIO, extension_rate_atol, stiffness,
                             stiff_tolerances)
from ..core import validation
from ..core.conditioning import IllConditionedWarning
from .trajectory import (Trajectory, actuator_lengths, column_names,  # noqa: F401
                         energy_drift, relative_error)


def simulate(robot, q0, qd0, duration, actuation=None, t_eval=None, progress=None, *,
             integrator=None, method=None, rtol=None, atol=None, dynamics_method="direct",
             theta_min=THETA_MIN, r_min=R_MIN, case=None, chart=None, threads=None,
             tip_wrench=None, base_motion=None, jacobian=None, executor=None, chunk_size=None,
             loads=None, obstacles=None, **solver_options):
    """Integrate qdd = forward dynamics(q, qd, tau_act) from (q0, qd0) for `duration` s.

    q0, qd0: the initial state (3N,) or a batch (B, 3N) (qd0 None: at rest; (3N,) is shared
      by the batch); a batch returns a list of B Trajectory, each equal to the single run
      of its state, integrated on `threads` threads (an integer >= 1; default: all CPUs) by
      the compiled loop. A batch of 0 states, (0, 3N), returns an empty list.
    actuation: None (zero), a constant vector tau_act (3N,) (in a batch also (B, 3N), one per
      state), or a callable f(t, q, qd) -> tau_act. With the compiled loop a callable is
      called from C through a cffi callback at every rhs evaluation: it costs the GIL and a
      Python call per evaluation, more than the C evaluation itself (docs/simulation.md).
    t_eval: output times, finite and increasing within [0, duration], at most MAX_SAMPLES
      of them (default: every 1 ms from 0 to duration, for runs of at most
      MAX_DEFAULT_DURATION s, plus the stop time when the run stops early); the solver's
      steps are independent of it (dense output).
    progress: a progress line on stderr: True (at once), False (never), a number (once the
      run has taken that many seconds) or None (default: when stderr is a terminal, after
      PROGRESS_DELAY s).
    integrator: "compiled" (default on the C backend: the compiled loop, whatever its
      method; "cvode" is its old name, still taken) or "solve_ivp" (default on the NumPy
      backend, and when `method` is a SciPy solver name). Trajectories record "compiled".
    method, rtol, atol: compiled: "adams" (default), "bdf", "esdirk3" (the loop's own
      L-stable ESDIRK; the stiff default, STIFF_SOLVER, chosen by stiffness()) or "esdirk4"
      (its fourth-order sibling: fewer steps for lightly damped sections of several arcs;
      with the stiff default's tolerances: **stiff_tolerances(robot)); solve_ivp: "RK45", "DOP853",
      "Radau", "BDF", "LSODA" or an OdeSolver subclass. Defaults: DEFAULT_SOLVERS (cvode
      Adams rtol 1e-6 atol 1e-8; NumPy backend Radau rtol 1e-4 atol 1e-6) and
      SOLVE_IVP_DEFAULTS (C backend LSODA rtol 1e-6 atol 1e-8), chosen by measurement
      (docs/simulation.md). Without a method, a given rtol or atol replaces only that
      tolerance of the method chosen (a stiff robot stays on STIFF_SOLVER). Other keywords: for the compiled loop nonlinear ("newton" | "fixed-point"),
      max_steps (whole run), first_step, max_step, max_order, linear_solver ("block" |
      "dense"; BlockSolverFallbackWarning once when this SUNDIALS build cannot take the block
      solver, recorded in traj.solver["block_fallback"]); for solve_ivp, its options
      (max_step, first_step, vectorized, ...; Radau and BDF default to vectorized=True).
    dynamics_method: forward_dynamics method, "direct" (default), "paper" (Eq. 40),
      "aba" or "cholesky" (Robot.forward_dynamics).
    theta_min, r_min: the edge of the valid region of the paper chart (defaults THETA_MIN =
      1e-4, R_MIN = 1e-6): terminal events stop the run when any theta_i or r_i falls to
      these values (theta -> 0 at finite length sends r and rdot ~ 1/theta^2 to infinity);
      in the bending chart when any L_i falls to LENGTH_MARGIN * L0_i. The trajectory then
      ends at the event, status 1, with a message and a SimulationStopped warning. A failure
      of the dynamics (a ValueError, LinAlgError or FloatingPointError of the Python API, a
      nonzero status of the C kernels) also stops the run (status -1, the failure's time and
      error in the message, a SimulationStopped warning) and returns the part computed up to
      the last accepted step before it. So does an Exception raised by a callable actuation,
      tip_wrench or base_motion (the message names the callable, the time and the error);
      KeyboardInterrupt and other BaseExceptions propagate, and a value of the wrong shape
      or not finite that a callable returns is bad input (ValueError).
    chart: integrate in this chart ("paper" or "bending"; default DEFAULT_CHART, the bending
      chart). A paper-chart robot integrated in the bending chart passes through straight;
      its trajectory is converted back to the paper chart (NaN at exactly straight samples).
      A robot whose sections have several arcs is integrated as its chain of arcs (the
      trajectory's q and tau are per arc, each arc seeing its section's actuator forces).
      A robot with tendons takes tensions T >= 0 (n_t,) as actuation and is integrated the
      same way, its arcs driven by the per-arc actuator forces -C T (docs/tendons.md).
    case: a name stored in the trajectory's metadata.
    tip_wrench: a constant (6,) [force, moment] (world frame) on the robot at the tip, or a
      callable f(t, q, qd) -> (6,) (seeing the robot's own chart). base_motion: a constant
      (9,) [angular velocity, angular acceleration, linear acceleration of the base point]
      (world frame) acting at the robot's own base pose, or a callable f(t) returning those
      rates (9,) (the pose stays the robot's), or a moving base: (R_base (3, 3), p_base (3,),
      rates (9,)) or one flat (21,) [R_base row-major, p_base, rates]; the pose then replaces
      base_rotation / base_position at every evaluation (gravity in the base frame follows
      it) and the Trajectory records it per sample (traj.base_rotation (K, 3, 3),
      traj.base_position (K, 3); robot.at_base_pose(R, p).backbone(q) draws a sample).
      Conventions: ccdyn_gen/simulation/loads.py. Both integrators take both (the compiled loop calls
      a callable through a cffi callback at every rhs evaluation). In a batch a callable or
      a (6,) / (9,) constant is shared, a (B, 6) / (B, 9) array gives one per state.
    loads: PointLoad / LineLoad along the backbone (ccdyn_gen/model/point_loads.py; None: the
      robot's own robot.loads, [] none), shared by a batch; their functions of t see the
      run's time. The compiled loop takes the constant ones as its station loads (in C, the
      analytic Jacobian kept) and the functions as one generalized_force callback (the
      Jacobian then "difference"); solve_ivp's right-hand side adds H^-1 tau_ext.
    obstacles: what the robot touches (a Plane, Sphere, Cylinder, Tube or a list; None: the
      robot's own robot.obstacles, [] none; docs/contact.md), shared by a batch: the
      contact's generalized force Q_c(q, qd) acts like a load along the backbone. solve_ivp's
      right-hand side adds H^-1 Q_c (with the contact's derivatives in its analytic
      Jacobian); the compiled loop takes it as its generalized_force callback, evaluated in
      Python (the Jacobian then "difference"). The trajectory records the contact at each
      sample: traj.contact_s (m,) the stations' rest arc lengths, traj.contact_forces
      (K, m, 3) (world, N), traj.contact_touching (K, m), traj.contact_gap (K, m) (the
      nearest obstacle's gap, m), traj.contact_penetration (K, m) and traj.contact_potential
      (K,) (J; with traj.energy the energy of the robot and its contact).
    jacobian: the Jacobian of the right-hand side for Newton's method (compiled) and the
      implicit solve_ivp methods (Radau, BDF, LSODA): "analytic" (J = [[0, I], [dqdd/dq,
      dqdd/dqd]] from the analytic forward-dynamics derivatives), "difference" (the solver's
      own finite differences) or None: DEFAULT_JACOBIAN / SOLVE_IVP_DEFAULT_JACOBIAN where the
      analytic Jacobian is exact (a constant actuation, no tip_wrench or base_motion), else
      "difference" (rotating slices, slice_inertia="disk", included).
      Trajectory.solver["jacobian"] says which was used.
    executor: for a batch, any concurrent.futures.Executor (ProcessPoolExecutor, Dask's
      client.get_executor(), mpi4py's MPIPoolExecutor): the batch is cut into chunks of
      chunk_size consecutive states (default: one chunk per worker), each run by the batch
      loop in a worker, and the trajectories come back in input order, equal bit for bit to
      the local batch's (docs/distributed.md). Callables must then be picklable.

    Faults in a batch: a state whose callable raises or whose run fails (or raises) gets its
    own status -1 and message, and the other states' trajectories are returned; a chunk an
    executor loses with its worker is not retried: its states get empty trajectories of
    status -2 (distributed.LOST) naming the executor's error, and the other chunks are
    returned. Bad input is refused for the whole batch before any run.
    Ctrl-C (KeyboardInterrupt) stops a run or a whole batch at once, in the compiled loop
    too (cvode.interruptible), and propagates; the process stays usable.

    Returns a Trajectory (t, q, qd, tau, energy = T + V, and metadata), or a list of them
    (an empty list for a batch of 0 states, q0 of shape (0, 3N), once the options are
    checked).
    """
    q0_arr = validation.as_float_array("q0", q0)
    if obstacles is not None:
        # the run's obstacles become the robot's: the solver's choice (policy.py), the
        # records and the trajectory's robot description all see them
        robot = robot.with_options(obstacles=obstacles)
        obstacles = None
    if threads is not None:
        rule = f"threads must be None (all CPUs) or an integer >= 1, got {threads!r}"
        if isinstance(threads, bool) or not isinstance(threads, numbers.Integral):
            raise TypeError(rule)
        if threads < 1:
            raise ValueError(rule)
    if executor is not None and q0_arr.ndim == 2 and not q0_arr.shape[0]:
        executor = None   # a batch of 0 states: checked and answered here, as without one
    if executor is not None:
        q0s = np.asarray(q0, dtype=float)
        if q0s.ndim != 2 or not q0s.shape[0]:
            raise ValueError(f"executor: runs a batch of initial states q0 (B, n); got q0 of "
                             f"shape {q0s.shape}")
        from .distributed import simulate_on
        options = dict(t_eval=t_eval, integrator=integrator, method=method, rtol=rtol,
                       atol=atol, dynamics_method=dynamics_method, theta_min=theta_min,
                       r_min=r_min, case=case, chart=chart, threads=threads, jacobian=jacobian,
                       loads=loads, obstacles=obstacles, **solver_options)
        return simulate_on(executor, robot, q0s, qd0, duration, actuation, tip_wrench,
                           base_motion, chunk_size, options)
    if chunk_size is not None:
        raise ValueError("chunk_size: only with an executor")
    if getattr(robot, "_arc_map", None) is not None:
        # sections of several arcs, tendons: integrate the chain of arcs, each arc driven by
        # its per-arc actuator forces (its section's, or -C T of the tendon tensions T; see
        # Robot.forward_dynamics)
        chain = _arc_chain(robot)
        return simulate(chain, q0, qd0, duration, _per_arc(robot, actuation), t_eval, progress,
                        integrator=integrator, method=method, rtol=rtol, atol=atol,
                        dynamics_method=dynamics_method, theta_min=theta_min, r_min=r_min,
                        case=case, chart=chart, threads=threads, tip_wrench=tip_wrench,
                        base_motion=base_motion, jacobian=jacobian, loads=loads,
                        obstacles=obstacles, **solver_options)
    plan = _Plan(robot, duration, t_eval, progress, integrator, method, rtol, atol,
                 dynamics_method, theta_min, r_min, chart, case, solver_options,
                 tip_wrench=tip_wrench, base_motion=base_motion, jacobian=jacobian,
                 actuation=actuation, loads=loads, obstacles=obstacles)
    if q0_arr.ndim == 2 and not q0_arr.shape[0]:
        if q0_arr.shape[1] != plan.n:
            raise ValueError(f"a batch of initial states must have shape (B, {plan.n}), got "
                             f"{q0_arr.shape}")
        return []
    if q0_arr.ndim == 2:
        return _simulate_batch(plan, q0_arr, qd0, actuation, threads, tip_wrench, base_motion)
    q0, qd0 = plan.check_state(q0, qd0)
    _actuation_function(actuation, plan.n)  # checks a constant actuation
    if any(a is not b for a, b in zip(_batch_free(tip_wrench, base_motion),
                                      (tip_wrench, base_motion))):
        plan.make_loads(tip_wrench, base_motion)   # per-state loads, one state: raises
    bar = _Progress(plan.progress, plan.duration, delay=plan.progress_delay)
    result = plan.run(q0, qd0, actuation, bar)
    bar.close(float(result.t[-1]) if len(result.t) else 0.0,
              result.stats.get("dynamics_calls", 0))
    traj = plan.trajectory(result, actuation)
    if traj.status != 0:
        warnings.warn(traj.message, SimulationStopped, stacklevel=2)
    for note in traj.notes:
        warnings.warn(note, IllConditionedWarning, stacklevel=2)
    return traj


__all__ = ["simulate", "SimulationStopped", "IntegratorFallbackWarning", "DEFAULT_SOLVERS",
           "DEFAULT_SOLVER", "SOLVE_IVP_DEFAULTS", "BlockSolverFallbackWarning", "THETA_MIN", "R_MIN", "LENGTH_MARGIN",
           # re-exported from cases, trajectory, description (their home since the split)
           "PAPER_CASES", "PAPER_DURATION", "PAPER_KAPPA", "paper_case", "Trajectory",
           "relative_error", "column_names", "actuator_lengths", "energy_drift",
           "robot_description", "robot_from_description"]
