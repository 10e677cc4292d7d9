"""The contact force law: Hunt-Crossley normal force and regularized Coulomb friction.

At a station of penetration d = -gap > 0 (obstacles.py), moving with the velocity v (world
frame), with the unit normal n pointing into the robot:

    d_dot = -n . v                                       (the penetration rate)
    f_n   = max(0, k d^p (1 + b d_dot))                  (never pulls)
    v_t   = v - (n . v) n                                (the slip velocity)
    f_t   = -mu f_n v_t / sqrt(|v_t|^2 + v_s^2)          (|f_t| < mu f_n always)
    f     = f_n n + f_t

and f = 0 where d <= 0. The friction is Coulomb's law made smooth: at the slip speed
|v_t| = v_s it is mu f_n / sqrt(2), and it tends to mu f_n as |v_t| / v_s grows; below v_s it
acts as a viscous damper of rate mu f_n / v_s, so a station at rest under a tangential load
creeps at about v_s times the load's share of mu f_n (there is no stiction).

:meth:`Contact.forces` evaluates the law and, on request, its derivatives by the station's
position x and velocity v (the normal's derivative dn/dx included), piecewise: zero outside
the active set (d > 0 and k d^p (1 + b d_dot) > 0).
"""
from dataclasses import dataclass

import numpy as np

from ...core import validation


@dataclass(frozen=True)
class Contact:
    """The contact law's parameters (the module's docstring has the law).

    stiffness: k (N / m^p, > 0); exponent: p (>= 1; 1.5 is Hertz's for a sphere on a plane);
    damping: b (s/m, >= 0), Hunt-Crossley's: the normal force is k d^p (1 + b d_dot), so the
    damping vanishes with the penetration and the force is continuous at touch-down (a
    coefficient of restitution of about 1 - 2 b v / 3 at the impact speed v); friction: mu
    (>= 0), Coulomb's coefficient; slip_velocity: v_s (m/s, > 0), the friction's
    regularization (it reaches mu f_n / sqrt(2) at the slip speed v_s).

    The defaults keep the paper's robot (Robot.paper(2), gravity on) lying on a plane under its
    own weight to a penetration below 1% of its radius R = 32.5 mm with the default stations
    (ceil(L0 / R) = 8 per 0.24 m arc): each station carries about the weight of its 30 mm,
    w = M g / 8 = 0.255 * 9.8067 / 8 = 0.313 N, and k d^p = w gives
    d = (w / k)^(1 / p) = (0.313 / 2e5)^(2 / 3) = 1.35e-4 m = 0.41% of R (the base carries
    part of the weight, so the true penetration is lower: tests/test_contact.py solves it).
    b = 1 s/m restitutes about a third of a 1 m/s impact speed; mu = 0.3 and v_s = 0.01 m/s.
    """
    stiffness: float = 2e5
    exponent: float = 1.5
    damping: float = 1.0
    friction: float = 0.3
    slip_velocity: float = 0.01

    def __post_init__(self):
        check = validation.positive_parameter
        object.__setattr__(self, "stiffness", check("Contact", "stiffness", self.stiffness))
        exponent = check("Contact", "exponent", self.exponent)
        if exponent < 1.0:
            raise ValueError(f"Contact.exponent must be >= 1 (the normal force's stiffness "
                             f"p k d^(p-1) must stay finite at touch), got {exponent!r}")
        object.__setattr__(self, "exponent", exponent)
        object.__setattr__(self, "damping", check("Contact", "damping", self.damping,
                                                  allow_zero=True))
        object.__setattr__(self, "friction", check("Contact", "friction", self.friction,
                                                   allow_zero=True))
        object.__setattr__(self, "slip_velocity", check("Contact", "slip_velocity",
                                                        self.slip_velocity))

    def penetration_under(self, load):
        """The penetration d (m) at which the elastic normal force k d^p equals load (N)."""
        load = validation.positive_parameter("Contact.penetration_under", "load", load,
                                             allow_zero=True)
        return (load / self.stiffness) ** (1.0 / self.exponent)

    def potential(self, gap):
        """The normal force's elastic energy k d^(p+1) / (p+1) per station (J), d = -gap > 0."""
        d = np.maximum(-np.asarray(gap, dtype=float), 0.0)
        return self.stiffness * d ** (self.exponent + 1.0) / (self.exponent + 1.0)

    def forces(self, gap, normal, dnormal, velocity, derivatives=False):
        """The contact forces f (..., 3) at stations of gap (...), normal (..., 3), dnormal
        (..., 3, 3) moving with velocity (..., 3); also (f_n (...), active (...) bool).

        derivatives=True also returns df/dx and df/dv, (..., 3, 3) each ([a, b] = d f_a / d x_b),
        exact where the law is smooth (inside or outside the active set, away from d = 0 and
        from the normal force's zero).
        """
        k, p, b = self.stiffness, self.exponent, self.damping
        mu, vs = self.friction, self.slip_velocity
        d = np.maximum(-gap, 0.0)
        vn = np.einsum("...a,...a->...", normal, velocity)
        elastic = k * d ** p
        factor = 1.0 - b * vn                                   # 1 + b d_dot
        active = (gap < 0.0) & (factor > 0.0)
        fn = np.where(active, elastic * factor, 0.0)
        vt = velocity - vn[..., None] * normal
        slip = np.sqrt(np.einsum("...a,...a->...", vt, vt) + vs * vs)
        u = vt / slip[..., None]
        f = fn[..., None] * normal - mu * fn[..., None] * u
        if not derivatives:
            return f, fn, active
        # d vn / dx = v^T N, d vn / dv = n^T
        dvn_dx = np.einsum("...a,...ab->...b", velocity, dnormal)
        dd_dx = -normal                                          # d d / dx = -n^T (active)
        stiff = np.where(active, k * p * d ** (p - 1.0) * factor, 0.0)
        visc = np.where(active, k * b * d ** p, 0.0)
        dfn_dx = stiff[..., None] * dd_dx - visc[..., None] * dvn_dx
        dfn_dv = -visc[..., None] * normal
        # v_t = v - vn n: dv_t/dv = I - n n^T, dv_t/dx = -n (v^T N) - vn N
        nn = normal[..., :, None] * normal[..., None, :]
        dvt_dv = np.eye(3) - nn
        dvt_dx = -normal[..., :, None] * dvn_dx[..., None, :] - vn[..., None, None] * dnormal
        du_dvt = (np.eye(3) - u[..., :, None] * u[..., None, :]) / slip[..., None, None]
        grad_u_x = du_dvt @ dvt_dx
        grad_u_v = du_dvt @ dvt_dv
        df_dx = (normal[..., :, None] * dfn_dx[..., None, :] + fn[..., None, None] * dnormal
                 - mu * (u[..., :, None] * dfn_dx[..., None, :] + fn[..., None, None] * grad_u_x))
        df_dv = (normal[..., :, None] * dfn_dv[..., None, :]
                 - mu * (u[..., :, None] * dfn_dv[..., None, :] + fn[..., None, None] * grad_u_v))
        return f, fn, active, df_dx, df_dv

