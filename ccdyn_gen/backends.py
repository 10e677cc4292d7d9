"""Backends: the generated NumPy module, and the generated C library loaded through cffi.

The C library is compiled on first use (or ahead of time with ``ccdyn build``) into a cache
directory, keyed by a hash of the C source, header and compiler flags; later imports load
the cached extension without compiling. A missing or failing compiler gives a warning (with
the compiler's stderr) and the NumPy backend instead; it never crashes.
"""
import hashlib
import importlib.machinery
import importlib.util
import math
import os
import re
import shutil
import sys
import tempfile
import threading
import warnings
from pathlib import Path

import numpy as np

import ccdyn_kernels

from . import recursion as numpy_kernels
from .validation import check_result

COMPILE_ARGS = ["-O3", "-std=c99", "-fno-math-errno"]
ERRORS = {-1: "bad size argument", -2: "state outside the valid region or non-finite",
          -3: "mass matrix not positive definite", -4: "actuator Jacobian singular",
          -5: "the result is not finite (overflow)", -6: "invalid model flag in the parameters"}
OVERFLOW_MESSAGE = ("the result is not finite (overflow: the inputs are finite but too large "
                    "for float64 arithmetic)")


def _raise_for(status, what):
    if status == -3:
        raise np.linalg.LinAlgError(f"{what}: mass matrix not positive definite to working "
                                    "precision")
    if status == -5:
        raise FloatingPointError(f"{what}: {OVERFLOW_MESSAGE}")
    raise ValueError(f"{what}: {ERRORS.get(status, status)}")


class BackendUnavailable(RuntimeError):
    """The C backend could not be built (no compiler, or the compiler failed)."""


def _quiet(method):
    """NumPy's overflow warnings become one FloatingPointError, as on the C backend."""
    def wrapper(*args, **kwargs):
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            result = method(*args, **kwargs)
        what = method.__name__.replace("_", " ")
        if isinstance(result, tuple):   # the derivatives with their wrench columns
            return tuple(check_result(what, r) for r in result)
        return check_result(what, result)
    wrapper.__name__, wrapper.__doc__ = method.__name__, method.__doc__
    return wrapper


class NumpyBackend:
    """Calls the NumPy recursion over the generated NumPy kernels (batch axes native)."""
    name = "numpy"

    def __init__(self, n_segments):
        self.n_segments = n_segments

    @_quiet
    def generalized_forces(self, q, qd, qdd, p, ext=None):
        return numpy_kernels.generalized_forces(q, qd, qdd, p, ext=ext)

    @_quiet
    def load_terms(self, q, qd, qdd, p, ext=None):
        return numpy_kernels.load_terms(q, qd, qdd, p, ext=ext)

    @_quiet
    def mass_matrix(self, q, p):
        return numpy_kernels.mass_matrix(q, p)

    @_quiet
    def actuator_jacobian(self, q, p):
        return numpy_kernels.actuator_jacobian(q, p)

    @_quiet
    def inverse_dynamics(self, q, qd, qdd, p, ext=None):
        return numpy_kernels.inverse_dynamics(q, qd, qdd, p, ext=ext)

    @_quiet
    def forward_dynamics(self, q, qd, tau, p, method, ext=None):
        try:
            return numpy_kernels.forward_dynamics(q, qd, tau, p, method=method, ext=ext)
        except np.linalg.LinAlgError as exc:
            raise np.linalg.LinAlgError(f"forward dynamics: {exc} (mass matrix not positive "
                                        "definite to working precision)") from None

    @_quiet
    def energy(self, q, qd, p):
        return numpy_kernels.energy(q, qd, p)

    # ---- analytic derivatives (issue 10): stacked (..., 3, n, n), see derivatives.py ----
    # ext: None or (..., 15) as for the dynamics; wrench=True: (stacked, d/d tip wrench)
    @_quiet
    def inverse_dynamics_derivatives(self, q, qd, qdd, p, ext=None, wrench=False):
        from . import derivatives
        return derivatives.inverse_dynamics_derivatives(q, qd, qdd, p, ext, wrench)

    @_quiet
    def forward_dynamics_derivatives(self, q, qd, tau, p, ext=None, wrench=False):
        from . import derivatives
        try:
            return derivatives.forward_dynamics_derivatives(q, qd, tau, p, ext, wrench)
        except np.linalg.LinAlgError as exc:
            raise np.linalg.LinAlgError(f"forward dynamics derivatives: {exc} (mass matrix not "
                                        "positive definite to working precision)") from None


CSRC = Path(__file__).resolve().parent / "csrc"


def c_sources():
    """The C files that make up the ccdyn library: the hand-written recursion and solvers
    (ccdyn_gen/csrc/ccdyn.c), their derivatives (ccdyn_derivatives.c) and the generated
    per-segment kernels."""
    return [CSRC / "ccdyn.c", CSRC / "ccdyn_derivatives.c", ccdyn_kernels.C_SOURCE]


def c_include_dirs():
    """Directories holding the headers those sources (and users of ccdyn.h) include."""
    return [CSRC, ccdyn_kernels.HERE]


def c_headers():
    """The headers of the library, the public API ccdyn.h first (hashed into the cache key;
    the cffi module declares and includes every one)."""
    return [CSRC / "ccdyn.h", CSRC / "ccdyn_derivatives.h", ccdyn_kernels.C_HEADER]


def c_private_headers():
    """Headers the library's C files share among themselves (hashed, not declared to cffi)."""
    return [CSRC / "ccdyn_internal.h"]


def cache_dir():
    root = os.environ.get("CCDYN_CACHE_DIR")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "ccdyn"


def _cdef_from_header(text):
    """The header's declarations for cffi: drop comments and preprocessor lines."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))


def source_hash():
    h = hashlib.sha256()
    for path in c_headers() + c_private_headers() + c_sources():
        h.update(path.read_bytes())
    h.update(" ".join(COMPILE_ARGS).encode())
    h.update(sys.version.encode())
    try:
        from importlib.metadata import version
        h.update(version("cffi").encode())
    except Exception:  # cffi missing: the build will say so
        pass
    return h.hexdigest()[:16]


def _find_extension(directory, module_name):
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        candidate = directory / (module_name + suffix)
        if candidate.exists():
            return candidate
    return None


def install_build(built, build_dir, target):
    """Move the built file into the cache directory `target` atomically: stage it in
    build_dir/final, then one rename (another process may have won the race: keep its)."""
    staging = Path(build_dir) / "final"
    staging.mkdir()
    shutil.copy2(built, staging / Path(built).name)
    try:
        os.rename(staging, target)
    except OSError:  # another process won the race: use its build
        pass


def build_c_extension(verbose=False):
    """Compile (if not cached) and return the path of the cffi extension module."""
    module_name = f"_ccdyn_c_{source_hash()}"
    target = cache_dir() / module_name
    found = _find_extension(target, module_name)
    if found:
        return module_name, found
    try:
        import cffi
    except ImportError as exc:
        raise BackendUnavailable(f"cffi is not installed ({exc})") from None
    if shutil.which(os.environ.get("CC", "cc")) is None and shutil.which("gcc") is None:
        raise BackendUnavailable("no C compiler found (set CC or install gcc)")
    ffi = cffi.FFI()
    ffi.cdef("\n".join(_cdef_from_header(h.read_text()) for h in c_headers()))
    ffi.set_source(module_name, "".join(f'#include "{h.name}"\n' for h in c_headers()),
                   sources=[str(s) for s in c_sources()],
                   include_dirs=[str(d) for d in c_include_dirs()], extra_compile_args=COMPILE_ARGS,
                   libraries=["m"])
    target.parent.mkdir(parents=True, exist_ok=True)
    build = Path(tempfile.mkdtemp(prefix=module_name + "-", dir=target.parent))
    try:
        import io
        import contextlib
        log = io.StringIO()
        try:
            with contextlib.redirect_stdout(log):
                built = Path(ffi.compile(tmpdir=str(build), verbose=verbose))
        except Exception as exc:  # distutils CompileError, LinkError, ...
            raise BackendUnavailable(f"compiling the C kernels failed: {exc}\n{log.getvalue()}"
                                     ) from None
        install_build(built, build, target)
    finally:
        shutil.rmtree(build, ignore_errors=True)
    found = _find_extension(target, module_name)
    if not found:
        raise BackendUnavailable(f"the compiled extension is missing from {target}")
    return module_name, found


FAST_SOURCE = CSRC / "ccdyn_python.c"


def build_fast_extension():
    """Compile (if not cached) the thin CPython entry _ccdyn_fast; return its path.

    It is an ordinary extension module (Python's and NumPy's C API, vectorcall) built with the
    C compiler against this interpreter's and NumPy's headers, cached like the cffi module by a
    hash of the sources, the flags and the Python and NumPy versions. Raises BackendUnavailable (with the compiler's stderr)
    when it cannot be built; the cffi path then serves every call.
    """
    import subprocess
    import sysconfig
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    h = hashlib.sha256(source_hash().encode())
    h.update(FAST_SOURCE.read_bytes() + np.__version__.encode())
    target = cache_dir() / f"_ccdyn_fast_{h.hexdigest()[:16]}"
    path = target / ("_ccdyn_fast" + suffix)
    if path.exists():
        return path
    cc = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    cc = cc.split()[0]
    if shutil.which(cc) is None:
        raise BackendUnavailable(f"no C compiler {cc!r} for the fast entry")
    include = sysconfig.get_paths()["include"]
    if not (Path(include) / "Python.h").exists():
        raise BackendUnavailable(f"Python.h not found in {include} (install the Python headers)")
    target.parent.mkdir(parents=True, exist_ok=True)
    build = Path(tempfile.mkdtemp(prefix=target.name + "-", dir=target.parent))
    try:
        out = build / path.name
        cmd = [cc, *COMPILE_ARGS, "-fPIC", "-shared", f"-I{include}", f"-I{np.get_include()}",
               *[f"-I{d}" for d in c_include_dirs()], str(FAST_SOURCE),
               *map(str, c_sources()), "-lm", "-o", str(out)]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            raise BackendUnavailable(f"compiling the fast entry failed:\n{run.stderr}")
        install_build(out, build, target)
    finally:
        shutil.rmtree(build, ignore_errors=True)
    return path


def load_fast_extension():
    """The _ccdyn_fast module, or None (with a warning) if it cannot be built or loaded."""
    if "fast" in _LOADED:
        return _LOADED["fast"]
    module = None
    try:
        path = build_fast_extension()
        spec = importlib.util.spec_from_file_location("_ccdyn_fast", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except (BackendUnavailable, ImportError, OSError) as exc:
        warnings.warn(f"ccdyn: thin C entry unavailable, calls go through cffi: {exc}",
                      RuntimeWarning, stacklevel=3)
        module = None
    _LOADED["fast"] = module
    return module


_LOADED = {}


def load_c_library():
    """(ffi, lib) of the compiled kernels, compiling on first use; cached per process."""
    module_name, path = build_c_extension()
    if module_name not in _LOADED:
        spec = importlib.util.spec_from_file_location(module_name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _LOADED[module_name] = (module.ffi, module.lib)
    return _LOADED[module_name]


class CBackend:
    """Calls the generated C library; loops over the batch in C."""
    name = "c"

    def __init__(self, n_segments):
        self.ffi, self.lib = load_c_library()
        self.n_segments = n_segments
        self.n = self.lib.ccdyn_n_dof(n_segments)
        self.work_size = self.lib.ccdyn_work_size(n_segments)
        self.param_size = self.lib.ccdyn_param_size(n_segments)
        if self.n != 3 * n_segments or self.work_size <= 0:
            raise BackendUnavailable("the C library reports unexpected sizes")
        # scratch per thread: the C calls release the GIL, so threads may call concurrently
        self._local = threading.local()

    def _work(self):
        try:
            return self._local.work
        except AttributeError:
            buffer = np.empty(self.work_size)
            self._local.work = (buffer, self.ffi.from_buffer("double[]", buffer))
            return self._local.work

    def _run(self, func, what, out, *head_and_arrays):
        ptr = self.ffi.from_buffer
        args = [a if type(a) is int else ptr("double[]", a) for a in head_and_arrays]
        status = func(*args, self._work()[1], ptr("double[]", out))
        if status != 0:
            _raise_for(status, what)
        return out

    def _states_call(self, name, what, q, qd, qdd, p, ext=None):
        """(q, qd, qdd[, ext]) -> (..., n): the shape of the generalized-force functions;
        ext (..., 15) selects the ccdyn_*_ext entry point."""
        out = np.empty(q.shape)
        ptr = self.ffi.from_buffer
        head = (self.n_segments, math.prod(q.shape[:-1]), ptr("double[]", q),
                ptr("double[]", qd), ptr("double[]", qdd))
        if ext is None:
            status = getattr(self.lib, name)(*head, ptr("double[]", p), self._work()[1],
                                             ptr("double[]", out))
        else:
            status = getattr(self.lib, name + "_ext")(*head, ptr("double[]", ext),
                                                      ptr("double[]", p), self._work()[1],
                                                      ptr("double[]", out))
        if status != 0:
            _raise_for(status, what)
        return out

    def generalized_forces(self, q, qd, qdd, p, ext=None):
        return self._states_call("ccdyn_generalized_forces", "generalized forces", q, qd, qdd,
                                 p, ext)

    def load_terms(self, q, qd, qdd, p, ext=None):
        if ext is None:
            out = np.empty(q.shape[:-1] + (5, self.n))
            return self._run(self.lib.ccdyn_load_terms, "load terms", out, self.n_segments,
                             math.prod(q.shape[:-1]), q, qd, qdd, p)
        out = np.empty(q.shape[:-1] + (6, self.n))
        return self._run(self.lib.ccdyn_load_terms_ext, "load terms", out, self.n_segments,
                         math.prod(q.shape[:-1]), q, qd, qdd, ext, p)

    def mass_matrix(self, q, p):
        out = np.empty(q.shape + (self.n,))
        ptr = self.ffi.from_buffer
        status = self.lib.ccdyn_mass_matrix(self.n_segments, math.prod(q.shape[:-1]),
                                            ptr("double[]", q), ptr("double[]", p),
                                            self._work()[1], ptr("double[]", out))
        if status != 0:
            _raise_for(status, "mass matrix")
        return out

    def actuator_jacobian(self, q, p):
        out = np.empty(q.shape + (self.n,))
        ptr = self.ffi.from_buffer
        status = self.lib.ccdyn_actuator_jacobian(self.n_segments, math.prod(q.shape[:-1]),
                                                  ptr("double[]", q), ptr("double[]", p),
                                                  ptr("double[]", out))
        if status != 0:
            _raise_for(status, "actuator Jacobian")
        return out

    def inverse_dynamics(self, q, qd, qdd, p, ext=None):
        return self._states_call("ccdyn_inverse_dynamics", "inverse dynamics", q, qd, qdd, p,
                                 ext)

    def forward_dynamics(self, q, qd, tau, p, method, ext=None):
        out = np.empty(q.shape)
        ptr = self.ffi.from_buffer
        head = (self.n_segments, math.prod(q.shape[:-1]), FD_METHODS[method],
                ptr("double[]", q), ptr("double[]", qd), ptr("double[]", tau))
        tail = (ptr("double[]", p), self._work()[1], ptr("double[]", out))
        if ext is None:
            status = self.lib.ccdyn_forward_dynamics(*head, *tail)
        else:
            status = self.lib.ccdyn_forward_dynamics_ext(*head, ptr("double[]", ext), *tail)
        if status != 0:
            _raise_for(status, "forward dynamics")
        return out

    def energy(self, q, qd, p):
        out = np.empty(q.shape[:-1] + (2,))
        return self._run(self.lib.ccdyn_energy, "energy", out, self.n_segments, math.prod(q.shape[:-1]),
                         q, qd, p)

    # ---- analytic derivatives (issue 10): stacked (..., 3, n, n), ccdyn_derivatives.h ----
    def _derivatives_work(self):
        try:
            return self._local.derivatives_work
        except AttributeError:
            buffer = np.empty(self.lib.ccdyn_derivatives_work_size(self.n_segments))
            self._local.derivatives_work = (buffer, self.ffi.from_buffer("double[]", buffer))
            return self._local.derivatives_work

    def _derivatives_call(self, forward, what, q, a, b, p, ext, wrench):
        """(..., 3, n, n) (and (..., n, 6), the derivatives by the tip wrench, if wrench) from
        the _ext entry points of ccdyn_derivatives.h; ext None or (..., 15)."""
        out = np.empty(q.shape[:-1] + (3, self.n, self.n))
        dw = np.empty(q.shape[:-1] + (self.n, 6)) if wrench else None
        ptr, null = self.ffi.from_buffer, self.ffi.NULL
        head = (self.n_segments, math.prod(q.shape[:-1]), ptr("double[]", q),
                ptr("double[]", a), ptr("double[]", b),
                null if ext is None else ptr("double[]", ext), ptr("double[]", p),
                self._derivatives_work()[1], ptr("double[]", out))
        tail = null if dw is None else ptr("double[]", dw)
        if forward:
            status = self.lib.ccdyn_forward_dynamics_derivatives_ext(*head, null, tail)
        else:
            status = self.lib.ccdyn_inverse_dynamics_derivatives_ext(*head, tail)
        if status != 0:
            _raise_for(status, what)
        return (out, dw) if wrench else out

    def inverse_dynamics_derivatives(self, q, qd, qdd, p, ext=None, wrench=False):
        return self._derivatives_call(False, "inverse dynamics derivatives", q, qd, qdd, p,
                                      ext, wrench)

    def forward_dynamics_derivatives(self, q, qd, tau, p, ext=None, wrench=False):
        return self._derivatives_call(True, "forward dynamics derivatives", q, qd, tau, p,
                                      ext, wrench)

    _FLOAT64 = np.dtype(np.float64)

    def derivatives_if_good(self, forward, q, a, b, p):
        """The fast path of Robot's derivative methods for one good state: (3, n, n), or None
        for anything else (other types, shapes, batches) and on any C error, after which the
        Robot method validates the input and reports as usual. forward: 0 inverse, 1 forward
        dynamics derivatives; the forward ones also decline paper-chart states with a theta
        below NEAR_STRAIGHT, where Robot checks H's conditioning (as for forward_dynamics)."""
        n = self.n
        for x in (q, a, b):
            if (type(x) is not np.ndarray or x.dtype is not self._FLOAT64 or x.shape != (n,)
                    or x.strides != (8,)):
                return None
        if forward and p[16] == 0.0 and min(q.tolist()[0::3]) < NEAR_STRAIGHT:
            return None   # paper chart near straight: the Robot method checks the conditioning
        cached = getattr(self._local, "derivatives_p", None)
        if cached is None or cached[0] is not p:
            cached = self._local.derivatives_p = (p, self.ffi.from_buffer("double[]", p))
        out = np.empty((3, n, n))
        ptr = self.ffi.from_buffer
        args = (self.n_segments, 1, ptr("double[]", q), ptr("double[]", a), ptr("double[]", b),
                cached[1], self._derivatives_work()[1], ptr("double[]", out))
        status = (self.lib.ccdyn_forward_dynamics_derivatives(*args, self.ffi.NULL) if forward
                  else self.lib.ccdyn_inverse_dynamics_derivatives(*args))
        return out if status == 0 else None


FD_METHODS = {"direct": 0, "paper": 1}
NEAR_STRAIGHT = 1e-3   # theta below which the paper chart's H is checked (ccdyn_python.c)


def make_backend(name, n_segments):
    if name == "numpy":
        return NumpyBackend(n_segments)
    if name == "c":
        try:
            return CBackend(n_segments)
        except BackendUnavailable as exc:
            warnings.warn(f"ccdyn: C backend unavailable, using the NumPy backend instead: {exc}",
                          RuntimeWarning, stacklevel=3)
            return NumpyBackend(n_segments)
    raise ValueError(f"backend must be 'c' or 'numpy', got {name!r}")
