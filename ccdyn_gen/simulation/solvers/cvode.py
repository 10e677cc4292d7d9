"""SUNDIALS CVODE's methods in the compiled loop (csrc/ccdyn_cvode.c): Adams (variable
order, non-stiff) and BDF (stiff), their options and defaults. :mod:`.compiled` runs them.
"""
from .options import choice, step, whole

#: CCDYN_CVODE_ADAMS, CCDYN_CVODE_BDF (ccdyn_cvode.h)
METHODS = {"adams": 1, "bdf": 2}
#: CCDYN_CVODE_NEWTON, CCDYN_CVODE_FIXED_POINT (ccdyn_cvode.h)
NONLINEAR = {"newton": 0, "fixed-point": 1}
#: How Newton's linear systems are solved: "block" reduces the 2n x 2n Newton matrix
#: I - gamma [[0, I], [A, B]] to the n x n H + gamma C + gamma^2 K (with the analytic
#: Jacobian's terms before H^-1; the block SUNLinearSolver in ccdyn_cvode.c), "dense" factors
#: it whole with SUNDIALS' dense solver. The stiff defaults (policy.STIFF_SOLVER_BDF) take
#: "block"; "dense" stays the default elsewhere so that the paper's cases keep their results
#: bit for bit. CCDYN_LINEAR_DENSE, CCDYN_LINEAR_BLOCK (ccdyn_cvode.h).
LINEAR_SOLVER_CODES = {"dense": 0, "block": 1}
LINEAR_SOLVERS = ("block", "dense")
DEFAULT_LINEAR_SOLVER = "dense"
#: Defaults of the compiled loop, chosen by measurement (docs/speed.md).
DEFAULT_METHOD = "adams"
DEFAULT_NONLINEAR = "newton"
DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-8
#: The options of CVODE's methods (keywords of simulate and compiled.integrate): name ->
#: default, check and C entry (options.Option). ccdyn_cvode.c names the same entries
#: (option_names there; tests/test_integrator_options.py compares them) and reads them.
OPTIONS = {
    "nonlinear": choice(NONLINEAR, DEFAULT_NONLINEAR),
    "max_steps": whole("no limit"),          # steps for the whole run
    "first_step": step("CVODE's estimate"),
    "max_step": step("no limit"),
    "max_order": whole("the method's: 12 for Adams, 5 for BDF"),
    "linear_solver": choice(LINEAR_SOLVER_CODES, DEFAULT_LINEAR_SOLVER),
}
#: The highest order of each method (CVODE's), the limit of max_order
MAX_ORDER = {"adams": 12, "bdf": 5}


def check_options(method, options):
    """ValueError unless the given options (a dict) suit the method beyond each one's own
    check: max_order at most the method's highest order."""
    order = options.get("max_order")
    if order and isinstance(order, int) and order > MAX_ORDER[method]:
        raise ValueError(f"max_order must be at most {MAX_ORDER[method]} for method={method!r}, "
                         f"got {order}")
