"""The compiled loop's own integrator, ESDIRK3(2)4L[2]SA of Kennedy and Carpenter
(csrc/ccdyn_esdirk.c; csrc/ccdyn_loop_esdirk.c runs it in the loop): L-stable, third order
with an embedded second-order error estimate, Newton by blocks with the analytic Jacobian
only. :mod:`.compiled` runs it; the stiff default (policy.STIFF_SOLVER) takes it.
"""
#: CCDYN_CVODE_ESDIRK (ccdyn_cvode.h)
METHODS = {"esdirk3": 3}
#: The only linear solver it has (the Newton matrix by blocks)
LINEAR_SOLVER = "block"


def check_options(method, nonlinear, linear_solver, max_order):
    """ValueError unless the options are ones the ESDIRK takes."""
    if method in METHODS and (linear_solver != LINEAR_SOLVER or nonlinear != "newton"
                              or max_order):
        raise ValueError("method='esdirk3' takes nonlinear='newton', linear_solver='block' and "
                         "no max_order (a one-step method of order 3)")


def check_jacobian(method, jacobian):
    """ValueError unless the run's Jacobian is the analytic one the ESDIRK needs."""
    if method in METHODS and jacobian != "analytic":
        raise ValueError("method='esdirk3' needs the analytic Jacobian, which applies only with "
                         "a constant actuation, constant (or no) loads and no slice_inertia="
                         "'disk' (use method='bdf' there)")
