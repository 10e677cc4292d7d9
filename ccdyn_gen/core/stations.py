"""Stations along the backbone: a rest arc length s from the base, as (segment, slice x).

A station is a material point of the backbone, named by its arc length s in the rest
configuration, measured from the base (0 <= s <= the sum of the rest lengths). Each segment
stretches uniformly, so the station lies in segment i at the slice x = (s - s_i) / L0_i, with
s_i the rest length of the segments before it (docs/model.md, Stations along the backbone).
A station on the joint of two segments belongs to the first (x = 1), which has the same
pose; s = 0 is segment 0 at x = 0.
"""
import numpy as np

from .layout import GLOBAL_PARAMS, SEGMENT_PARAMS
from .validation import as_float_array, check_finite

#: how far beyond the ends (relative to the total rest length) a station is accepted and
#: clipped, so that sums of rest lengths computed another way still name the tip
END_TOLERANCE = 1e-12


def rest_lengths(p, n_segments):
    """The segments' rest lengths L0_i from the parameter vector (core/layout.py)."""
    return np.asarray(p[GLOBAL_PARAMS + 1:GLOBAL_PARAMS + SEGMENT_PARAMS * n_segments:
                        SEGMENT_PARAMS], dtype=float)


def locate(s, lengths, name="s"):
    """(segment index (m,), slice x (m,), was_scalar) of the stations s (a number or a 1-D
    array) along segments of the rest lengths ``lengths``; ValueError naming ``name`` for
    anything outside [0, total rest length]."""
    arr = as_float_array(name, s)
    check_finite(name, arr)
    if arr.ndim > 1:
        raise ValueError(f"{name} must be a number or a 1-D array of rest arc lengths (m), got "
                         f"shape {arr.shape}")
    scalar = arr.ndim == 0
    arr = np.atleast_1d(arr)
    if arr.size == 0:
        raise ValueError(f"{name} must name at least one station")
    ends = np.cumsum(lengths)
    total = float(ends[-1])
    slack = END_TOLERANCE * total
    bad = (arr < -slack) | (arr > total + slack)
    if bad.any():
        raise ValueError(f"{name} must lie in [0, {total:.6g}] m (the rest arc length from the "
                         f"base to the tip), got {arr[bad][0]!r}")
    arr = np.clip(arr, 0.0, total)
    index = np.minimum(np.searchsorted(ends, arr, side="left"), len(lengths) - 1)
    starts = ends - lengths
    x = np.clip((arr - starts[index]) / lengths[index], 0.0, 1.0)
    return index.astype(np.intp), x, scalar
