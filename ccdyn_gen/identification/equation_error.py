"""Equation error: the regressor at smoothed states, weighted least squares
(docs/identification.md, "Method").

From the samples q_k, Savitzky-Golay filters give q, qd and qdd (a local polynomial of
degree SMOOTHING_ORDER over a window of `smoothing` seconds); at each sample the equation of
motion Y(q, qd, qdd) theta + y0 = J_act^T tau_act (+ the tip wrench's part, inside Y and y0)
is linear in theta. The rows of each coordinate are weighted by the inverse of their residual's
spread (their units differ: N m for bending, N for length), estimated from a first fit.
"""
import numpy as np

from .regressor import Regressor, check_identifiable

#: the Savitzky-Golay polynomial degree and the default window (s), chosen by measurement
#: (docs/identification.md, "Method")
SMOOTHING_ORDER = 4
DEFAULT_SMOOTHING = 0.04


def smooth(t, q, smoothing):
    """(q, qd, qdd, keep): Savitzky-Golay estimates at uniformly spaced samples, and the mask
    of samples at least half a window from either end (the others are extrapolated)."""
    from scipy.signal import savgol_filter
    dt = float(t[1] - t[0])
    window = int(round(smoothing / dt)) | 1
    window = max(window, SMOOTHING_ORDER + 3 | 1)
    if window > len(t):
        raise ValueError(f"smoothing: a window of {smoothing:g} s ({window} samples) is longer "
                         f"than the data ({len(t)} samples); give a shorter smoothing or more "
                         f"samples")
    kw = dict(window_length=window, polyorder=SMOOTHING_ORDER, axis=0, mode="interp")
    qs = savgol_filter(q, **kw)
    qd = savgol_filter(q, deriv=1, delta=dt, **kw)
    qdd = savgol_filter(q, deriv=2, delta=dt, **kw)
    keep = np.zeros(len(t), bool)
    half = window // 2
    keep[half:len(t) - half] = True
    return qs, qd, qdd, keep


def fit(robot, params, start, t, q, tau_act, tip_wrench, smoothing):
    """The equation-error estimate: dict values, std, residual (rms per coordinate of the
    weighted fit, in generalized-force units), states (q, qd, qdd smoothed, all samples),
    weights."""
    qs, qd, qdd, keep = smooth(t, q, smoothing)
    reg = Regressor(robot, params, start)
    tau = tau_act(t, qs, qd)                       # (K, 3S)
    wrench = tip_wrench(t, qs, qd)                 # None or (K, 6)
    sel = np.flatnonzero(keep)
    w = None if wrench is None else wrench[sel]
    Y, y0 = reg.columns(qs[sel], qd[sel], qdd[sel], tip_wrench=w)
    J = reg.robot.actuator_jacobian(qs[sel])       # (m, 3S, 3N)
    # the actuators' generalized force: J_act^T tau_act, or -J_t^T T for tendon tensions
    # (docs/model.md, Tendons)
    sign = -1.0 if getattr(reg.robot, "tendons", None) is not None else 1.0
    rhs = sign * np.einsum("kan,ka->kn", J, tau[sel]) - y0
    scale = np.where(reg.values > 0, reg.values, reg.steps)
    n = Y.shape[1]
    # first pass: each coordinate's rows scaled by its force's spread; second: by the
    # spread of its residual
    spread = np.sqrt(np.mean((rhs - rhs.mean(axis=0)) ** 2, axis=0))
    weights = 1.0 / np.where(spread > 0, spread, 1.0)
    for _ in range(2):
        A = (Y * weights[None, :, None]).reshape(-1, len(params)) * scale
        b = (rhs * weights).ravel()
        check_identifiable(A, params, np.ones(len(params)), what="the data (equation error)")
        x = np.linalg.lstsq(A, b, rcond=None)[0]
        res = (b - A @ x).reshape(-1, n) / weights
        rms = np.sqrt(np.mean(res ** 2, axis=0))
        floor = 1e-12 * max(float(np.max(rms)), 1e-300)
        weights = 1.0 / np.maximum(rms, floor)
    A = (Y * weights[None, :, None]).reshape(-1, len(params)) * scale
    b = (rhs * weights).ravel()
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    r = b - A @ x
    dof = max(A.shape[0] - A.shape[1], 1)
    s2 = float(r @ r) / dof
    cov = s2 * np.linalg.pinv(A.T @ A)
    values = x * scale
    return dict(values=values, std=np.sqrt(np.diag(cov)) * scale,
                residual=np.sqrt(np.mean((r.reshape(-1, n) / weights) ** 2, axis=0)),
                states=(qs, qd, qdd), weights=weights, samples=int(len(sel)))
