"""Input checking: every bad input gets a ValueError or TypeError naming the argument and rule.

The checks run in Python before any C code is called, on both backends.
"""
import math
import numbers

import numpy as np

COORDINATE_NAMES = ("theta", "r", "phi")

#: Size limits (docs/python.md, Input checks): arcs per actuated section, arcs in all
#: sections together (the segments the kernels see, so also the sections of a Robot), and
#: samples of a simulation's output (t_eval, or the default grid of one sample per ms).
MAX_ARCS = 64
MAX_SEGMENTS = 256
MAX_SAMPLES = 1_000_000
_FLOAT64 = np.dtype(np.float64)


def as_float_array(name, value):
    """Convert to a float64 ndarray, rejecting what cannot become finite real float64 numbers."""
    if type(value) is np.ndarray and value.dtype is _FLOAT64:
        return value
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be an array of real numbers, got a {type(value).__name__}")
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged sequences and the like
        raise ValueError(f"{name} must be a rectangular array of real numbers ({exc})") from None
    if arr.dtype.kind == "c":
        raise TypeError(f"{name} must be real; got a complex array (dtype {arr.dtype})")
    if arr.dtype.kind == "b":
        raise TypeError(f"{name} must be an array of real numbers, not booleans (dtype bool)")
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be an array of real numbers; got dtype {arr.dtype}")
    return arr.astype(np.float64)


def check_finite(name, arr):
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        where = tuple(int(k) for k in bad)
        raise ValueError(f"{name} must be finite (no NaN or inf); {name}{list(where)} = "
                         f"{float(arr[tuple(bad)])!r}")


POSITIVE_COORDINATES = {"paper": ((0, "theta"), (1, "r")), "bending": ((2, "L"),)}
CHART_NAMES = {"paper": "(theta, r, phi)", "bending": "(tx, ty, L)"}


def check_coordinates(name, q, chart="paper"):
    """The chart's valid region: theta_i > 0 and r_i > 0 (paper), L_i > 0 (bending)."""
    check_finite(name, q)
    for k, label in POSITIVE_COORDINATES[chart]:
        col = q[..., k::3]
        if not (col > 0).all():
            idx = np.argwhere(~(col > 0))[0]
            seg = int(idx[-1])
            value = col[tuple(idx)]
            raise ValueError(f"{name}: {label}_{seg + 1} = {name}[..., {3 * seg + k}] must be > 0 "
                             f"(got {value!r}); {label} <= 0 is outside the model's valid region")


def _quick_ok(arrays, chart):
    """True if every value is finite and the chart's positive coordinates are > 0 (cheap; False
    may be spurious, e.g. when a sum of huge finite values overflows; the caller then checks
    value by value)."""
    q = arrays[0]
    if not q.size:   # a batch of 0 states: nothing to check
        return True
    positive = POSITIVE_COORDINATES[chart]
    if q.size <= 96 and all(a.ndim == 1 for a in arrays):  # one state: Python floats win
        values = q.tolist()
        total = sum(values)
        for a in arrays[1:]:
            total += sum(a.tolist())
        return math.isfinite(total) and all(min(values[k::3]) > 0 for k, _ in positive)
    total = sum(float(np.add.reduce(a, axis=None)) for a in arrays)
    return math.isfinite(total) and all(bool(q[..., k::3].min() > 0) for k, _ in positive)


def states(n_dof, n_segments, names, values, chart="paper"):
    """Validate and broadcast state arrays of shape (..., n_dof).

    ``names``/``values``: the arguments, ``q`` first (in the paper chart its theta_i and r_i
    must be > 0, in the bending chart its L_i).
    Returns a list of C-contiguous float64 arrays of one common shape.
    """
    out = []
    for name, value in zip(names, values):
        if type(value) is not np.ndarray or value.dtype is not _FLOAT64:
            value = as_float_array(name, value)
        shape = value.shape
        if not shape or shape[-1] != n_dof:
            what = (f"3 actuator forces for each of {n_segments} section(s)"
                    if name == "tau_act" else
                    f"3 coordinates {CHART_NAMES[chart]} for each of {n_segments} segment(s)")
            raise ValueError(f"{name} must have shape (..., {n_dof}) ({what}); got shape "
                             f"{shape}")
        if not value.flags.c_contiguous:
            value = np.ascontiguousarray(value)
        out.append(value)
    if not _quick_ok(out, chart):  # find the culprit and say so (or it was only an overflow)
        for name, arr in zip(names, out):
            if name == "q":
                check_coordinates(name, arr, chart)
            else:
                check_finite(name, arr)
    shape = out[0].shape
    for a in out:
        if a.shape != shape:
            try:
                return [np.ascontiguousarray(b) for b in np.broadcast_arrays(*out)]
            except ValueError:
                raise ValueError("batch shapes cannot broadcast together: " + ", ".join(
                    f"{name} {b.shape}" for name, b in zip(names, out))) from None
    return out


def check_result(what, out):
    """Finite input can still overflow (e.g. |qd| ~ 1e200): never hand back silent NaN/inf."""
    if out.size <= 256:
        ok = math.isfinite(sum(out.ravel().tolist()))
    else:
        ok = math.isfinite(float(np.add.reduce(out, axis=None)))
    if not ok and not np.isfinite(out).all():
        raise FloatingPointError(f"{what}: the result is not finite (overflow: the inputs are "
                                 "finite but too large for float64 arithmetic)")
    return out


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


def trailing_vector(name, value, size, meaning):
    """A finite float array of shape (..., size) (batch axes allowed)."""
    arr = as_float_array(name, value)
    if not arr.shape or arr.shape[-1] != size:
        raise ValueError(f"{name} must have shape (..., {size}) ({meaning}); got shape "
                         f"{arr.shape}")
    check_finite(name, arr)
    return arr


def count(name, value, minimum=1):
    """An integer >= minimum (a bool or a float is refused): ValueError/TypeError by name."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)
