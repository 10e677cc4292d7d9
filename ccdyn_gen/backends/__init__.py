"""The backends that evaluate the generated kernels: ``numpy`` (needs no compiler) and ``c``
(compiled once, cached by a hash of its source). The Robot picks one by name."""
import warnings

from .errors import BackendUnavailable, ERRORS, OVERFLOW_MESSAGE  # noqa: F401


def make_backend(name, n_segments):
    """The backend object for `name` ('c' or 'numpy'); 'c' falls back to NumPy with a warning
    when it cannot be built."""
    from .numpy import NumpyBackend
    if name == "numpy":
        return NumpyBackend(n_segments)
    if name == "c":
        from .c import CBackend
        try:
            return CBackend(n_segments)
        except BackendUnavailable as exc:
            warnings.warn(f"ccdyn: C backend unavailable, using the NumPy backend instead: {exc}",
                          RuntimeWarning, stacklevel=3)
            return NumpyBackend(n_segments)
    raise ValueError(f"backend must be 'c' or 'numpy', got {name!r}")


def thin_entry():
    """The thin CPython entry of the C backend (the module _ccdyn_fast), or None (with a
    warning) when it cannot be built."""
    from .c.build import load_fast_extension
    return load_fast_extension()
