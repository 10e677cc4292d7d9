"""Conversions between the two coordinate charts (docs/model.md), for arrays of shape (..., 3N).

paper:   q = [theta_i, r_i, phi_i, ...]   (theta, r > 0)
bending: u = [tx_i, ty_i, L_i, ...],  tx = theta cos phi, ty = theta sin phi, L = theta r

The bending chart covers straight segments (tx = ty = 0); the paper chart does not, so
:func:`to_paper` raises for them. phi is returned in (-pi, pi].
"""
import numpy as np

from . import validation


def _split(name, value):
    arr = validation.as_float_array(name, value)
    if arr.ndim == 0 or arr.shape[-1] % 3 != 0 or arr.shape[-1] == 0:
        raise ValueError(f"{name} must have shape (..., 3N), three coordinates per segment; "
                         f"got shape {arr.shape}")
    validation.check_finite(name, arr)
    return arr, arr[..., 0::3], arr[..., 1::3], arr[..., 2::3]


def _join(a, b, c):
    out = np.empty(a.shape[:-1] + (3 * a.shape[-1],))
    out[..., 0::3], out[..., 1::3], out[..., 2::3] = a, b, c
    return out


def to_bending(q, qd=None):
    """u = (tx, ty, L) per segment from q = (theta, r, phi); with qd also u-dot.

    Returns u, or (u, ud) when qd is given.
    """
    q, theta, r, phi = _split("q", q)
    validation.check_coordinates("q", q, "paper")
    c, s = np.cos(phi), np.sin(phi)
    u = _join(theta * c, theta * s, theta * r)
    if qd is None:
        return u
    qd, dtheta, dr, dphi = _split("qd", qd)
    ud = _join(dtheta * c - theta * s * dphi, dtheta * s + theta * c * dphi,
               dtheta * r + theta * dr)
    return u, ud


def to_paper(u, ud=None):
    """q = (theta, r, phi) per segment from u = (tx, ty, L); with ud also q-dot.

    A straight segment (tx = ty = 0) has no paper coordinates: ValueError naming it.
    Returns q, or (q, qd) when ud is given.
    """
    u, tx, ty, L = _split("u", u)
    validation.check_coordinates("u", u, "bending")
    theta = np.hypot(tx, ty)
    if not np.all(theta > 0):
        idx = np.argwhere(~(theta > 0))[0]
        seg = int(idx[-1])
        raise ValueError(f"u: segment {seg + 1} is straight (tx_{seg + 1} = ty_{seg + 1} = 0 at "
                         f"batch index {tuple(int(i) for i in idx[:-1])}): the paper chart "
                         "(theta, r, phi) cannot represent it (r = inf, phi undefined)")
    q = _join(theta, L / theta, np.arctan2(ty, tx))
    if ud is None:
        return q
    ud, dtx, dty, dL = _split("ud", ud)
    dtheta = (tx * dtx + ty * dty) / theta
    dphi = (tx * dty - ty * dtx) / theta ** 2
    dr = (dL * theta - L * dtheta) / theta ** 2
    return q, _join(dtheta, dr, dphi)


__all__ = ["to_bending", "to_paper"]
