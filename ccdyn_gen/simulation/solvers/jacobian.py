"""Which Jacobian of the right-hand side a compiled run's Newton method uses (the policy
behind simulate's and compiled.integrate's `jacobian=`); re-exported by compiled.py."""
from .handle import JACOBIANS

#: The Jacobian Newton's method uses where the analytic one applies (constant actuation, no
#: tip wrench or moving base; elsewhere always "difference"), chosen by measurement
#: (docs/simulation.md; ccdyn bench measures it).
DEFAULT_JACOBIAN = "analytic"


def choose_jacobian(jacobian, actuation, loads, nonlinear="newton", generalized_force=None):
    """The Jacobian a run uses: jacobian None picks DEFAULT_JACOBIAN where the analytic one
    applies (constant actuation, no loads or constant ones, no generalized_force callable,
    Newton; constant station loads keep it, with their stiffness by differences: handle.py),
    else "difference"; an explicit "analytic" elsewhere raises ValueError. Returns None for
    the fixed-point solver (it uses none). The same for the compiled loop and solve_ivp
    (robot.linearize), rotating slices (slice_inertia="disk") included: their derivatives
    have kernels of their own."""
    if jacobian is not None and jacobian not in JACOBIANS:
        raise ValueError(f"jacobian must be one of {sorted(JACOBIANS)} or None (default), got "
                         f"{jacobian!r}")
    if nonlinear == "fixed-point":
        if jacobian == "analytic":
            raise ValueError("jacobian='analytic' needs nonlinear='newton' (the fixed-point "
                             "iteration uses no Jacobian)")
        return None
    applies = not callable(actuation) and (loads is None or not loads.any or loads.constant)
    if jacobian == "analytic" and not applies:
        raise ValueError("jacobian='analytic' needs a constant actuation and a constant (or "
                         "no) tip_wrench and base_motion: the analytic derivatives are those of "
                         "the forward dynamics at constant tau_act and loads (use "
                         "jacobian='difference')")
    if generalized_force is not None:
        if jacobian == "analytic":
            raise ValueError("jacobian='analytic' takes no generalized_force callable (its "
                             "derivatives are unknown; use jacobian='difference')")
        applies = False
    if jacobian is None:
        return DEFAULT_JACOBIAN if applies else "difference"
    return jacobian
