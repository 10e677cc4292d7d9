"""Input checking: every bad input gets a ValueError or TypeError naming the argument and rule.

The checks run in Python before any C code is called, on both backends.
"""
import math
import numbers

import numpy as np

COORDINATE_NAMES = ("theta", "r", "phi")


def as_float_array(name, value):
    """Convert to a float64 ndarray, rejecting what cannot become finite real float64 numbers."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        return value
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be an array of real numbers, got a {type(value).__name__}")
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged sequences and the like
        raise ValueError(f"{name} must be a rectangular array of real numbers ({exc})") from None
    if arr.dtype.kind == "c":
        raise TypeError(f"{name} must be real; got a complex array (dtype {arr.dtype})")
    if arr.dtype.kind not in "fiub":
        raise TypeError(f"{name} must be an array of real numbers; got dtype {arr.dtype}")
    return arr.astype(np.float64)


def check_finite(name, arr):
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        where = tuple(int(k) for k in bad)
        raise ValueError(f"{name} must be finite (no NaN or inf); {name}{list(where)} = "
                         f"{arr[tuple(bad)]!r}")


def check_coordinates(name, q):
    """theta_i > 0 and r_i > 0 for every segment (and finiteness)."""
    check_finite(name, q)
    for k, label in ((0, "theta"), (1, "r")):
        col = q[..., k::3]
        if not (col > 0).all():
            idx = np.argwhere(~(col > 0))[0]
            seg = int(idx[-1])
            value = col[tuple(idx)]
            raise ValueError(f"{name}: {label}_{seg + 1} = {name}[..., {3 * seg + k}] must be > 0 "
                             f"(got {value!r}); {label} <= 0 is outside the model's valid region")


def states(n_dof, n_segments, **arrays):
    """Validate and broadcast state arrays of shape (..., n_dof).

    Returns (list of C-contiguous float64 arrays with a common shape, batch shape).
    The first keyword must be ``q`` when coordinates are checked.
    """
    out = []
    for name, value in arrays.items():
        arr = as_float_array(name, value)
        if arr.ndim == 0 or arr.shape[-1] != n_dof:
            raise ValueError(f"{name} must have shape (..., {n_dof}) (3 coordinates for each of "
                             f"{n_segments} segment(s)); got shape {arr.shape}")
        out.append(arr)
    # fast path: everything finite and q in range; otherwise find the culprit and say so
    total = math.fsum(float(a.sum()) for a in out) if len(out) > 1 else float(out[0].sum())
    q = out[0]
    qv = q.reshape(-1, 3)[:, :2]
    if not (math.isfinite(total) and qv.size and qv.min() > 0):
        for name, arr in zip(arrays, out):
            if name == "q":
                check_coordinates(name, arr)
            else:
                check_finite(name, arr)
    shapes = [a.shape for a in out]
    if any(s != shapes[0] for s in shapes):
        try:
            out = np.broadcast_arrays(*out)
        except ValueError:
            raise ValueError("batch shapes cannot broadcast together: " + ", ".join(
                f"{name} {shape}" for name, shape in zip(arrays, shapes))) from None
    out = [np.ascontiguousarray(a) for a in out]
    return out, out[0].shape[:-1]


def positive_parameter(owner, name, value, allow_zero=False):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{owner}.{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    if allow_zero and value < 0:
        raise ValueError(f"{owner}.{name} must be >= 0, got {value!r}")
    if not allow_zero and value <= 0:
        raise ValueError(f"{owner}.{name} must be > 0, got {value!r}")
    return value


def vector3(name, value):
    arr = as_float_array(name, value)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    check_finite(name, arr)
    return arr


def rotation_matrix(name, value):
    arr = as_float_array(name, value)
    if arr.shape != (3, 3):
        raise ValueError(f"{name} must have shape (3, 3), got {arr.shape}")
    check_finite(name, arr)
    if not np.allclose(arr.T @ arr, np.eye(3), atol=1e-9) or np.linalg.det(arr) <= 0:
        raise ValueError(f"{name} must be a rotation matrix (orthonormal, det +1)")
    return arr
