"""The compiled simulation loop's old home: everything here lives in
:mod:`ccdyn_gen.simulation.solvers.compiled` (the driver of every method), with CVODE's
methods in :mod:`.solvers.cvode`, the ESDIRK's in :mod:`.solvers.esdirk` and Ctrl-C in
:mod:`.solvers.interrupts`; re-exported so that ``ccdyn_gen.simulation.cvode`` keeps working."""
from .solvers.compiled import *  # noqa: F401,F403
from .solvers.compiled import (BLOCK_FALLBACK, CHUNKS, DEFAULT_ATOL,  # noqa: F401
                               DEFAULT_JACOBIAN, DEFAULT_LINEAR_SOLVER, DEFAULT_METHOD,
                               DEFAULT_NONLINEAR, DEFAULT_RTOL, JACOBIANS, LINEAR_SOLVERS,
                               METHODS, NONLINEAR, RUN_ACTUATION_FAILED, RUN_BAD_ARGUMENT,
                               RUN_DYNAMICS_FAILED, RUN_EVENT, RUN_INTERRUPTED,
                               RUN_LOADS_FAILED, RUN_OK, RUN_SOLVER_FAILED, STAT_NAMES,
                               BlockSolverFallbackWarning, CallableReturnError, Event,
                               IntegrationResult, Interrupt, IntegratorUnavailable, available,
                               callable_failure, check_options, check_run, choose_jacobian,
                               edge_events, evaluate, integrate, integrate_batch,
                               interruptible, is_bad_return, load_integrator,
                               map_interruptibly, run_checked)
