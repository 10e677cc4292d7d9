"""The compiled loop's own integrator, ESDIRK3(2)4L[2]SA of Kennedy and Carpenter
(csrc/ccdyn_esdirk.c; csrc/ccdyn_loop_esdirk.c runs it in the loop): L-stable, third order
with an embedded second-order error estimate, Newton by blocks with the analytic Jacobian
only. :mod:`.compiled` runs it; the stiff default (policy.STIFF_SOLVER) takes it.
"""
from .options import choice, step, whole

#: CCDYN_CVODE_ESDIRK (ccdyn_cvode.h)
METHODS = {"esdirk3": 3}
#: The only linear solver it has (the Newton matrix by blocks)
LINEAR_SOLVER = "block"
#: Its options (keywords of simulate and compiled.integrate): name -> default, check and C
#: entry (options.Option). ccdyn_loop_esdirk.c names the same entries (option_names there;
#: tests/test_integrator_options.py compares them) and reads them. nonlinear and
#: linear_solver take one value each (its Newton solver by blocks).
OPTIONS = {
    "nonlinear": choice({"newton": 0}, "newton"),
    "max_steps": whole("no limit"),          # steps for the whole run
    "first_step": step("its own estimate"),
    "max_step": step("no limit"),
    "linear_solver": choice({"block": 1}, LINEAR_SOLVER),
}


def check_options(method, options):
    """ValueError unless the given options (a dict) are ones the ESDIRK takes."""
    if options.get("linear_solver") not in (None, LINEAR_SOLVER) \
            or options.get("nonlinear") not in (None, "newton") or options.get("max_order"):
        raise ValueError("method='esdirk3' takes nonlinear='newton', linear_solver='block' and "
                         "no max_order (a one-step method of order 3)")


def check_jacobian(method, jacobian):
    """ValueError unless the run's Jacobian is the analytic one the ESDIRK needs."""
    if method in METHODS and jacobian != "analytic":
        raise ValueError("method='esdirk3' needs the analytic Jacobian, which applies only with "
                         "a constant actuation, constant (or no) loads and no generalized_force "
                         "callable (use method='bdf' there)")
