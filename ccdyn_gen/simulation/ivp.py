"""The solve_ivp loop's old home: it lives in :mod:`ccdyn_gen.simulation.solvers.ivp`;
re-exported so that ``ccdyn_gen.simulation.ivp`` keeps working."""
from .solvers.ivp import *  # noqa: F401,F403
from .solvers.ivp import integrate, solve, solver_class, summarize_warnings, valid_states  # noqa: F401
