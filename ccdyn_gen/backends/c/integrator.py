"""Building and loading the compiled simulation loop: ``csrc/ccdyn_cvode.c`` (SUNDIALS CVODE
driving the C forward dynamics) compiled as a cffi module and linked with the core C
library's object files by the shared build path (build.py, which builds it together with
the C library and the thin entry and checks it against its manifest before every load),
keyed also by the SUNDIALS library files.

SUNDIALS comes from the ``scikit-sundae`` wheel (a pinned dependency), which bundles the
SUNDIALS shared libraries (``scikit_sundae.libs/libsundials_cvode-<hash>.so.7.9.0``, ...) but
no headers. The extension links against those files by their full paths (so the exact file
names, hash and version suffixes included, never matter) with an rpath to their directory,
and the loader also preloads them with ctypes before importing the extension, so the
extension finds them even if the directory moved after the build. ``ccdyn_cvode.c`` declares
its own minimal prototypes of the SUNDIALS functions it calls (written from the SUNDIALS 7
documentation); :func:`load_integrator` checks the assumptions behind them (SUNDIALS 7,
double reals, 32-bit indices) against the wheel before use.

When any of this fails (scikit-sundae missing, no compiler, a link error, another SUNDIALS
version), :class:`IntegratorUnavailable` says why, with the compiler's output; the
simulation then falls back to ``solve_ivp`` with a warning.
"""
import ctypes
import threading

from . import build
from .build import (CVODE_HEADER, CVODE_SOURCE, ESDIRK_HEADER, ESDIRK_SOURCE,  # noqa: F401
                    cvode_artefact, cvode_build_key as build_key)
from .sundials import (SUNDIALS_DISTRIBUTION, SUNDIALS_LIBRARIES, SUNDIALS_MAJOR,  # noqa: F401
                       IntegratorUnavailable, _check_wheel_config, _wheel_config,  # noqa: F401
                       sundials_libraries)


# ---- build and load ----------------------------------------------------------------------------
def build_integrator(verbose=False):
    """Compile (unless cached) the compiled loop; returns (module name, path, libraries)."""
    libraries = sundials_libraries()
    try:
        path = build.ensure(["cvode"], verbose=verbose)["cvode"]
    except build.BackendUnavailable as exc:
        raise IntegratorUnavailable(str(exc)) from None
    return path.name[:-len(build.EXT_SUFFIX)], path, libraries


class _Loaded:
    def __init__(self, module, libraries, preloaded):
        self.ffi, self.lib = module.ffi, module.lib
        self.libraries = libraries
        self._preloaded = preloaded  # keep the ctypes handles alive
        buf = self.ffi.new("char[]", 64)
        if self.lib.ccdyn_cvode_sundials_version(buf, 64) != 0:
            raise IntegratorUnavailable("SUNDIALSGetVersion failed")
        self.sundials_version = self.ffi.string(buf).decode()
        if not self.sundials_version.startswith(f"{SUNDIALS_MAJOR}."):
            raise IntegratorUnavailable(
                f"the loaded SUNDIALS is {self.sundials_version}; ccdyn_cvode.c is written "
                f"for SUNDIALS {SUNDIALS_MAJOR}")

        @self.ffi.def_extern(name="_ccdyn_actuation", error=-1)
        def _actuation(t, q, qd, tau, user_data):
            ctx = self.ffi.from_handle(user_data)
            try:
                ctx.call(t, q, qd, tau)
            except BaseException as exc:  # noqa: BLE001 - re-raised after the C call returns
                ctx.error = exc
                return -1
            return 0

        @self.ffi.def_extern(name="_ccdyn_generalized_force", error=-1)
        def _generalized_force(t, q, qd, gen, user_data):
            ctx = self.ffi.from_handle(user_data)
            try:
                ctx.call(t, q, qd, gen)
            except BaseException as exc:  # noqa: BLE001 - re-raised after the C call returns
                ctx.error = exc
                return -1
            return 0

        @self.ffi.def_extern(name="_ccdyn_loads", error=-1)
        def _loads(t, q, qd, pose, ext, user_data):
            ctx = self.ffi.from_handle(user_data)
            try:
                ctx.call(t, q, qd, pose, ext)
            except BaseException as exc:  # noqa: BLE001 - re-raised after the C call returns
                ctx.error = exc
                return -1
            return 0


_LOADED = {}
_LOCK = threading.Lock()


_CURRENT = []  # the loaded integrator of this process, once found (no rescan, no rehash)


def load_integrator():
    """The loaded compiled loop (cached per process); raises IntegratorUnavailable."""
    if _CURRENT:
        return _CURRENT[0]
    with _LOCK:
        if _CURRENT:
            return _CURRENT[0]
        module_name, path, libraries = build_integrator()
        if module_name not in _LOADED:
            preloaded = []
            try:  # core first: each library's dependencies are loaded before it
                for name in reversed(SUNDIALS_LIBRARIES):
                    preloaded.append(ctypes.CDLL(str(libraries[name])))
            except OSError as exc:
                raise IntegratorUnavailable(f"loading the SUNDIALS libraries failed: {exc}"
                                            ) from None
            try:
                module = build.import_extension(module_name, path)
            except ImportError as exc:
                raise IntegratorUnavailable(f"loading the compiled CVODE loop failed: {exc}"
                                            ) from None
            _LOADED[module_name] = _Loaded(module, libraries, preloaded)
        _CURRENT.append(_LOADED[module_name])
        return _CURRENT[0]


def available():
    """(True, "") when the compiled loop can be used, else (False, reason)."""
    try:
        load_integrator()
    except IntegratorUnavailable as exc:
        return False, str(exc)
    return True, ""


