"""The baseline a user would write without the symbolic derivation: the same integrals
(Q_v, G, Q_vv) by Gauss-Legendre quadrature at every call, in NumPy. For benchmarks and
cross-checks only."""
import numpy as np

from ccdyn_kernels import kernels

NODES = 16
_X, _W = np.polynomial.legendre.leggauss(NODES)
_X, _W = 0.5 * (_X + 1.0), 0.5 * _W


def quadrature_integrals(theta):
    """Regularized Q_v(theta) (..., 45) by NODES-point Gauss-Legendre quadrature over x."""
    theta = np.asarray(theta, dtype=float)[..., None]
    s, c, x = np.sin(theta * _X), np.cos(theta * _X), np.broadcast_to(_X, theta.shape[:-1] + _X.shape)
    one = np.ones_like(s)
    f_v = np.stack([one, s, x * c, 1 - c, x * s], axis=-2)
    f_a = np.stack([one, s, 2 * x * c, x * c, -x * x * s, 1 - c, 2 * x * s, x * s, x * x * c],
                   axis=-2)
    Q = np.einsum("...kg,...lg,g->...kl", f_v, f_a, _W)
    return Q.reshape(Q.shape[:-2] + (45,))


class QuadratureBaseline:
    """generalized_forces / mass_matrix / forward_dynamics with quadrature integrals."""

    def __init__(self, robot):
        self.params = robot.params

    def generalized_forces(self, q, qd, qdd):
        return kernels.generalized_forces(q, qd, qdd, self.params,
                                          integrals_fn=quadrature_integrals)

    def mass_matrix(self, q):
        return kernels.mass_matrix(q, self.params, integrals_fn=quadrature_integrals)

    def forward_dynamics(self, q, qd, tau):
        return kernels.forward_dynamics(q, qd, tau, self.params,
                                        integrals_fn=quadrature_integrals)
