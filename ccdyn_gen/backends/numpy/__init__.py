"""The NumPy backend: the NumPy recursion (recursion.py, derivatives.py) over the generated
NumPy kernels; needs no compiler, takes any leading batch axes."""
import numpy as np

from ...core.validation import check_result
from . import recursion as numpy_kernels


def _quiet(method):
    """NumPy's overflow warnings become one FloatingPointError, as on the C backend."""
    def wrapper(*args, **kwargs):
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            result = method(*args, **kwargs)
        what = method.__name__.replace("_", " ")
        if isinstance(result, tuple):   # the derivatives with their wrench columns
            return tuple(check_result(what, r) for r in result)
        return check_result(what, result)
    wrapper.__name__, wrapper.__doc__ = method.__name__, method.__doc__
    return wrapper


class NumpyBackend:
    """Calls the NumPy recursion over the generated NumPy kernels (batch axes native)."""
    name = "numpy"

    def __init__(self, n_segments):
        self.n_segments = n_segments

    @_quiet
    def generalized_forces(self, q, qd, qdd, p, ext=None):
        return numpy_kernels.generalized_forces(q, qd, qdd, p, ext=ext)

    @_quiet
    def load_terms(self, q, qd, qdd, p, ext=None):
        return numpy_kernels.load_terms(q, qd, qdd, p, ext=ext)

    @_quiet
    def mass_matrix(self, q, p):
        return numpy_kernels.mass_matrix(q, p)

    @_quiet
    def actuator_jacobian(self, q, p):
        return numpy_kernels.actuator_jacobian(q, p)

    @_quiet
    def inverse_dynamics(self, q, qd, qdd, p, ext=None):
        return numpy_kernels.inverse_dynamics(q, qd, qdd, p, ext=ext)

    @_quiet
    def forward_dynamics(self, q, qd, tau, p, method, ext=None):
        try:
            return numpy_kernels.forward_dynamics(q, qd, tau, p, method=method, ext=ext)
        except np.linalg.LinAlgError as exc:
            raise np.linalg.LinAlgError(f"forward dynamics: {exc} (mass matrix not positive "
                                        "definite to working precision)") from None

    @_quiet
    def energy(self, q, qd, p):
        return numpy_kernels.energy(q, qd, p)

    # ---- analytic derivatives: stacked (..., 3, n, n), see derivatives.py ----
    # ext: None or (..., 15) as for the dynamics; wrench=True: (stacked, d/d tip wrench)
    @_quiet
    def inverse_dynamics_derivatives(self, q, qd, qdd, p, ext=None, wrench=False):
        from . import derivatives
        return derivatives.inverse_dynamics_derivatives(q, qd, qdd, p, ext, wrench)

    @_quiet
    def forward_dynamics_derivatives(self, q, qd, tau, p, ext=None, wrench=False):
        from . import derivatives
        try:
            return derivatives.forward_dynamics_derivatives(q, qd, tau, p, ext, wrench)
        except np.linalg.LinAlgError as exc:
            raise np.linalg.LinAlgError(f"forward dynamics derivatives: {exc} (mass matrix not "
                                        "positive definite to working precision)") from None

    # ---- geometry and the state-space form ----
    @_quiet
    def stations(self, q, p, index, x, with_jacobian=False):
        from . import kinematics
        return kinematics.stations(q, p, index, x, with_jacobian)

    @_quiet
    def payload_position(self, q, p):
        return numpy_kernels.payload_position(q, p)

    @staticmethod
    def linearization(dqdd_dq, dqdd_dqd, dqdd_dtau):
        from .derivatives import linearization
        return linearization(dqdd_dq, dqdd_dqd, dqdd_dtau)
