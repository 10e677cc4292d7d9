"""The compiled loop's own integrators, the ESDIRKs of Kennedy and Carpenter
(csrc/ccdyn_esdirk.c; csrc/ccdyn_loop_esdirk.c runs them in the loop), both L-stable and
stiffly accurate, with Newton by blocks on the analytic Jacobian only: "esdirk3",
ESDIRK3(2)4L[2]SA (third order, an embedded second-order error estimate; the stiff default,
policy.STIFF_SOLVER, takes it), and "esdirk4", ESDIRK4(3)6L[2]SA (fourth order, a
third-order estimate, six stages: fewer steps at tight tolerances, docs/simulation.md).
:mod:`.compiled` runs them.
"""
from .options import choice, step, whole

#: CCDYN_CVODE_ESDIRK, CCDYN_CVODE_ESDIRK4 (ccdyn_cvode.h)
METHODS = {"esdirk3": 3, "esdirk4": 4}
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
        raise ValueError(f"method={method!r} takes nonlinear='newton', linear_solver='block' "
                         f"and no max_order (a one-step method of order {method[-1]})")


def check_jacobian(method, jacobian):
    """ValueError unless the run's Jacobian is the analytic one the ESDIRK needs."""
    if method in METHODS and jacobian != "analytic":
        raise ValueError(f"method={method!r} needs the analytic Jacobian, which applies only "
                         "with a constant actuation, constant (or no) loads and no "
                         "generalized_force callable (use method='bdf' there)")
