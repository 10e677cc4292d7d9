"""The status codes of the C library and the Python exceptions they become."""
import numpy as np

ERRORS = {-1: "bad size argument", -2: "state outside the valid region or non-finite",
          -3: "mass matrix not positive definite", -4: "actuator Jacobian singular",
          -5: "the result is not finite (overflow)", -6: "invalid model flag in the parameters"}
OVERFLOW_MESSAGE = ("the result is not finite (overflow: the inputs are finite but too large "
                    "for float64 arithmetic)")


class BackendUnavailable(RuntimeError):
    """The C backend could not be built (no compiler, or the compiler failed)."""


def raise_for(status, what):
    """Raise the exception a nonzero C status means, naming `what` was computed."""
    if status == -3:
        raise np.linalg.LinAlgError(f"{what}: mass matrix not positive definite to working "
                                    "precision")
    if status == -5:
        raise FloatingPointError(f"{what}: {OVERFLOW_MESSAGE}")
    raise ValueError(f"{what}: {ERRORS.get(status, status)}")
