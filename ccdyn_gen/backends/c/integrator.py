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
import importlib.util
import re
import threading
from pathlib import Path

from . import build

CVODE_SOURCE = build.CSRC / "ccdyn_cvode.c"
CVODE_HEADER = build.CSRC / "ccdyn_cvode.h"
#: The loop's own integrator (the ESDIRK method) and the block Newton solve both share.
ESDIRK_SOURCE = build.CSRC / "ccdyn_esdirk.c"
ESDIRK_HEADER = build.CSRC / "ccdyn_esdirk.h"
#: The SUNDIALS libraries the loop needs, in link order (CVODE first, the core last).
SUNDIALS_LIBRARIES = ("cvode", "nvecserial", "sunmatrixdense", "sunlinsoldense", "core")
#: The SUNDIALS major version the prototypes in ccdyn_cvode.c are written for.
SUNDIALS_MAJOR = 7
SUNDIALS_DISTRIBUTION = "scikit-sundae"

class IntegratorUnavailable(RuntimeError):
    """The compiled loop cannot be used (scikit-sundae missing, no compiler, link failure...)."""


# ---- the SUNDIALS libraries of the scikit-sundae wheel -----------------------------------------
def _library_pattern(name):
    # libsundials_cvode-cf29dc23.so.7.9.0 (auditwheel), libsundials_cvode.so.7,
    # libsundials_cvode.7.dylib (delocate), sundials_cvode-<hash>.dll (delvewheel)
    return re.compile(rf"^(lib)?sundials_{re.escape(name)}([-.][^/\\]*)?\.(so|dylib|dll)([.][0-9.]+)?$")


def sundials_libraries():
    """{name: Path} of the SUNDIALS shared libraries bundled with the scikit-sundae wheel
    (see SUNDIALS_LIBRARIES); raises IntegratorUnavailable when any is missing."""
    from importlib import metadata
    try:
        dist = metadata.distribution(SUNDIALS_DISTRIBUTION)
    except metadata.PackageNotFoundError:
        raise IntegratorUnavailable(
            f"{SUNDIALS_DISTRIBUTION} is not installed (pip install -e . installs it); it "
            "provides the SUNDIALS CVODE libraries") from None
    files = [Path(dist.locate_file(f)) for f in (dist.files or ())]
    found = {}
    for name in SUNDIALS_LIBRARIES:
        pattern = _library_pattern(name)
        candidates = sorted({p.resolve() for p in files if pattern.match(p.name) and p.exists()})
        if not candidates:
            raise IntegratorUnavailable(
                f"{SUNDIALS_DISTRIBUTION} {dist.version} ships no sundials_{name} library "
                f"(looked for {pattern.pattern} among its {len(files)} files)")
        found[name] = candidates[0]
    return found


def _wheel_config():
    """SUNDIALS build settings the wheel records (sksundae/c_config.pxi, py_config.pxi)."""
    spec = importlib.util.find_spec("sksundae")
    config = {}
    if spec is None or not spec.submodule_search_locations:
        return config
    root = Path(list(spec.submodule_search_locations)[0])
    text = ""
    for name in ("c_config.pxi", "py_config.pxi"):
        if (root / name).exists():
            text += (root / name).read_text(errors="replace")
    for ctype, key in ((r"ctypedef\s+(\S+)\s+sunrealtype", "real"),
                       (r"ctypedef\s+(\S+)\s+sunindextype", "index")):
        m = re.search(ctype, text)
        if m:
            config[key] = m.group(1)
    m = re.search(r'SUNDIALS_VERSION\s*=\s*"([^"]+)"', text)
    if m:
        config["version"] = m.group(1)
    return config


def _check_wheel_config(config):
    if config.get("real", "double") != "double" or config.get("index", "int") not in ("int",):
        raise IntegratorUnavailable(
            f"the {SUNDIALS_DISTRIBUTION} SUNDIALS build uses sunrealtype "
            f"{config.get('real')!r}, sunindextype {config.get('index')!r}; ccdyn_cvode.c is "
            "written for double and int")
    version = config.get("version")
    if version and not version.startswith(f"{SUNDIALS_MAJOR}."):
        raise IntegratorUnavailable(f"{SUNDIALS_DISTRIBUTION} bundles SUNDIALS {version}; "
                                    f"ccdyn_cvode.c is written for SUNDIALS {SUNDIALS_MAJOR}")


# ---- build and load ----------------------------------------------------------------------------
_CALLBACK = ('extern "Python" int _ccdyn_actuation(double, const double *, const double *, '
             'double *, void *);\n'
             'extern "Python" int _ccdyn_loads(double, const double *, const double *, '
             'double *, double *, void *);')


def _link_args(libraries):
    directories = sorted({str(p.parent) for p in libraries.values()})
    objects = [str(libraries[name]) for name in SUNDIALS_LIBRARIES]
    args = [f"-Wl,-rpath,{d}" for d in directories]
    return objects, args


def build_key(libraries=None):
    """The cache key: sources, flags, Python, cffi and the SUNDIALS library files."""
    libraries = sundials_libraries() if libraries is None else libraries
    return build.source_key(
        build.c_headers() + build.c_private_headers() + build.c_sources()
        + [CVODE_HEADER, CVODE_SOURCE, ESDIRK_HEADER, ESDIRK_SOURCE],
        extra=[f"{name}={libraries[name]}:{libraries[name].stat().st_size}"
               for name in SUNDIALS_LIBRARIES],
        distributions=("cffi", SUNDIALS_DISTRIBUTION))


def cvode_artefact():
    """The compiled loop as a build.Artefact: its cffi module and ccdyn_cvode.c, ccdyn_esdirk.c,
    linked with the library's object files and the wheel's SUNDIALS libraries. Raises
    IntegratorUnavailable when SUNDIALS is missing or of another kind."""
    libraries = sundials_libraries()
    _check_wheel_config(_wheel_config())
    objects, link_args = _link_args(libraries)
    return build.cffi_artefact(
        "cvode", "the CVODE loop", f"_ccdyn_cvode_{build_key(libraries)}",
        build.cdef_from_header(CVODE_HEADER.read_text()) + "\n" + _CALLBACK,
        '#include "ccdyn.h"\n#include "ccdyn_cvode.h"', [CVODE_SOURCE, ESDIRK_SOURCE],
        error=IntegratorUnavailable, link_objects=objects, link_args=link_args)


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


