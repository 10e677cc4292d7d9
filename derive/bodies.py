"""Bodies and loads at the tip of the last segment (docs/model.md, Loads): a point payload
rigidly attached to the tip frame at an offset, in any chart (it only sees the tip frame).

The payload of mass m_p sits at o (tip-frame components) from the tip point. With the tip
frame's motion (omega, alpha, a) in tip-frame components (gravity enters as a = -g, as for the
segments), its acceleration is obtained by differentiating o twice in the moving frame, and

    wrench = [m_p a_p ; o x m_p a_p]     (force, and moment about the tip point)
    K_p    = m_p J^T J, J = [I, -skew(o)]  (6x6 over the tip twist [v_tip, omega_tip])

so T_p = 1/2 xi^T K_p xi. The recursion adds the wrench to the backward pass at the tip and
E_tip^T K_p E_tip to H, exactly as it does for a segment's extended force and mass.
"""
import sympy as sp

from . import kinematics
from .symbols import accel, alpha, gvec, omega

payload_mass = sp.Symbol("m_p", nonnegative=True)
payload_offset = sp.Matrix(sp.symbols("o_x o_y o_z", real=True))
PAYLOAD = [payload_mass] + list(payload_offset)
_RATES = {omega[k]: alpha[k] for k in range(3)}   # o is constant in the tip frame


def _vector_rate(v):
    return omega.cross(v) + v.applyfunc(
        lambda e: sum((sp.diff(e, s) * r for s, r in _RATES.items()), sp.S.Zero))


def payload_acceleration():
    """a_p = a + alpha x o + omega x (omega x o), by differentiating o twice."""
    return accel + _vector_rate(_vector_rate(payload_offset))


def payload_jacobian():
    """3x6 Jacobian of the payload's position w.r.t. the tip frame's [dp, dpsi]."""
    return sp.Matrix.hstack(sp.eye(3), -kinematics.skew(payload_offset))


def payload_wrench():
    force = payload_mass * payload_acceleration()
    return sp.Matrix.vstack(force, payload_offset.cross(force))


def payload_mass_matrix():
    J = payload_jacobian()
    return payload_mass * J.T * J


def payload_potential():
    """-m_p g . o (relative to the tip point; g in tip-frame components)."""
    return -payload_mass * (gvec.T * payload_offset)[0]


def check_payload_virtual_work():
    """J^T (m_p a_p) is the wrench, and the wrench at zero velocity is K_p times the tip
    frame's acceleration [a; alpha] (virtual work and kinetic energy agree)."""
    J = payload_jacobian()
    res = list(sp.expand(J.T * (payload_mass * payload_acceleration()) - payload_wrench()))
    still = {s: 0 for s in omega}
    acc = sp.Matrix(list(accel) + list(alpha))
    res += list(sp.expand(payload_wrench().subs(still) - payload_mass_matrix() * acc))
    return [e for e in res if e != 0]
