"""SUNDIALS CVODE's methods in the compiled loop (csrc/ccdyn_cvode.c): Adams (variable
order, non-stiff) and BDF (stiff), their options and defaults. :mod:`.compiled` runs them.
"""
#: CCDYN_CVODE_ADAMS, CCDYN_CVODE_BDF (ccdyn_cvode.h)
METHODS = {"adams": 1, "bdf": 2}
NONLINEAR = {"newton": 0, "fixed-point": 1}
#: How Newton's linear systems are solved: "block" reduces the 2n x 2n Newton matrix
#: I - gamma [[0, I], [A, B]] to the n x n H + gamma C + gamma^2 K (with the analytic
#: Jacobian's terms before H^-1; the block SUNLinearSolver in ccdyn_cvode.c), "dense" factors
#: it whole with SUNDIALS' dense solver. The stiff defaults (policy.STIFF_SOLVER_BDF) take
#: "block"; "dense" stays the default elsewhere so that the paper's cases keep their results
#: bit for bit.
LINEAR_SOLVERS = ("block", "dense")
DEFAULT_LINEAR_SOLVER = "dense"
#: Defaults of the compiled loop, chosen by measurement (docs/speed.md).
DEFAULT_METHOD = "adams"
DEFAULT_NONLINEAR = "newton"
DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-8
#: Options of simulate that only the compiled loop takes (others go to solve_ivp); of them,
#: those only CVODE's methods take (not the ESDIRK: esdirk.check_options).
OPTIONS = ("nonlinear", "max_steps", "first_step", "max_step", "max_order", "linear_solver")
