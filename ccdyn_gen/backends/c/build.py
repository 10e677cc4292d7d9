"""The one build-and-cache path of the compiled code: the C library (cffi), the thin CPython
entry (csrc/ccdyn_python.c) and the compiled simulation loop (integrator.py, SUNDIALS).

Each is compiled on first use (or ahead of time with ``ccdyn build``) into a cache directory
(``CCDYN_CACHE_DIR``, else ``~/.cache/ccdyn``), in a folder named by a hash of everything that
goes into it (sources, headers, compiler flags, this file's build recipe, the Python and cffi
versions, and with CCDYN_NATIVE=1 on x86-64 the CPU, which it is then built for:
-march=native); later imports load the cached file without compiling.

How a build goes. The library's C files (the recursion, the derivatives, the generated
kernels) are compiled once into object files (a cache folder of their own) and linked into
all three; a build compiles everything that is missing of the three together, one compiler
process per C file, as many at once as there are cores, and says so in one line on stderr
(with the time it usually takes, TYPICAL_BUILD_SECONDS). Builds in one cache directory take
a file lock (fcntl, POSIX), so processes that start together on an empty cache build once and
all use that build; a build works in a ``.staging-*`` folder and moves it into place with one
rename, and staging folders that killed builds left behind are removed by the next build.

What is loaded is checked first. Every cache folder holds a ``manifest.json`` (the size and
sha256 of each file), written into the staging folder before the rename, so a folder and its
manifest appear together. A folder whose files do not match it (truncated by a full disk or
a killed copy, overwritten, or without a manifest) is never loaded: one line on stderr says
so and it is rebuilt. A cache directory that cannot be written gives one warning line (naming
CCDYN_CACHE_DIR) and a private temporary cache for the process, removed at exit.

A missing or failing compiler raises the caller's error class with the compiler's output;
the callers fall back (NumPy backend, cffi calls, solve_ivp), never crash.
"""
import atexit
import contextlib
import functools
import hashlib
import importlib.util
import json
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import threading
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

import ccdyn_kernels

from ..errors import BackendUnavailable
from . import sundials


def _native():
    """Whether the build targets this machine's CPU (-march=native): on x86-64 with
    CCDYN_NATIVE=1 (opt-in: about 11 % faster at N = 16, 5 % slower at N = 4, and not always
    the same last bit as the baseline build, README). Its cache key holds the CPU
    (cpu_identity()), so a cache shared by machines of other CPUs never loads another's."""
    return (platform.machine().lower() in ("x86_64", "amd64")
            and os.environ.get("CCDYN_NATIVE", "0") == "1")


#: -ffp-contract=off with -march=native: no fused multiply-adds, so most results round as
#: the baseline x86-64 build's (the 8-arc release and its derivatives bit for bit; a
#: generalized force of the paper chart with rotating slices differed by 2.8e-17)
NATIVE_ARGS = ["-march=native", "-ffp-contract=off"]
COMPILE_ARGS = ["-O3", "-std=c99", "-fno-math-errno", *(NATIVE_ARGS if _native() else [])]
#: Part of every cache key: how the cache folders are laid out and built (object files linked
#: into the three modules, manifests). A change here gives new folders, never mixed ones.
BUILD_FORMAT = "objects+manifest-1"
#: The build recipe (this file), also part of every key: a change to how a module is built (its
#: emitted C, its flags, its link) gives new folders, so a cache that outlives a checkout (a
#: CI runner's home) never serves a module the current recipe would not build.
BUILD_RECIPE = Path(__file__).resolve()
CSRC = Path(__file__).resolve().parent / "csrc"
FAST_SOURCE = CSRC / "ccdyn_python.c"


# ---- what goes into the library ------------------------------------------------------------
def c_sources():
    """The C files that make up the ccdyn library: the hand-written ones in csrc/, by
    algorithm family with each algorithm's derivatives beside it (the chart table; the
    recursion of Algorithm 1, the mass matrix with Cholesky, the articulated bodies and the
    forward dynamics; the stations along the backbone; the public entry points over
    batches: docs/architecture.md, "The C library"), and the generated per-segment
    kernels."""
    names = ("ccdyn_charts.c", "ccdyn_recursion.c", "ccdyn_recursion_derivatives.c",
             "ccdyn_mass_matrix.c", "ccdyn_articulated.c", "ccdyn_forward_dynamics.c",
             "ccdyn_forward_dynamics_derivatives.c", "ccdyn_kinematics.c", "ccdyn_batch.c",
             "ccdyn_batch_derivatives.c", "ccdyn_kernels_lanes.c")
    return [CSRC / name for name in names] + [ccdyn_kernels.C_SOURCE]


def c_include_dirs():
    """Directories holding the headers those sources (and users of ccdyn.h) include."""
    return [CSRC, ccdyn_kernels.HERE]


def c_headers():
    """The headers of the library, the public API ccdyn.h first (hashed into the cache key;
    the cffi module declares and includes every one)."""
    return [CSRC / "ccdyn.h", CSRC / "ccdyn_derivatives.h", ccdyn_kernels.C_HEADER]


def c_private_headers():
    """Headers the library's C files share among themselves (hashed, not declared to cffi)."""
    return [CSRC / "ccdyn_internal.h", CSRC / "ccdyn_lanes.h", ccdyn_kernels.C_LANES_HEADER]


def cache_dir():
    """Where compiled modules are kept (CCDYN_CACHE_DIR, else the user's cache folder)."""
    root = os.environ.get("CCDYN_CACHE_DIR")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "ccdyn"


def cdef_from_header(text):
    """A header's declarations for cffi: drop comments and preprocessor lines."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))


def source_key(paths, extra=(), distributions=("cffi",)):
    """A 16-hex-digit hash of the files' bytes, the compiler flags, the build recipe, the
    Python version, the versions of `distributions` and any `extra` strings: the name of a
    cache folder."""
    from importlib import metadata
    h = hashlib.sha256()
    for path in paths:
        h.update(Path(path).read_bytes())
    h.update(BUILD_RECIPE.read_bytes())
    h.update(" ".join(COMPILE_ARGS).encode())
    h.update(BUILD_FORMAT.encode())
    h.update(sys.version.encode())
    for dist in distributions:
        try:
            h.update(metadata.version(dist).encode())
        except metadata.PackageNotFoundError:  # missing: the build will say so
            pass
    if NATIVE_ARGS[0] in COMPILE_ARGS:
        h.update(cpu_identity().encode())
    for item in extra:
        h.update(str(item).encode())
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=None)
def cpu_identity():
    """The CPU that -march=native builds for, as text: its model and feature flags
    (/proc/cpuinfo's first processor on Linux, else platform.processor())."""
    text = ""
    with contextlib.suppress(OSError):
        with open("/proc/cpuinfo") as f:
            first = f.read().split("\n\n")[0]
        text = "\n".join(line for line in first.splitlines()
                         if line.split(":")[0].strip() in ("vendor_id", "model name", "flags"))
    return text or f"{platform.machine()} {platform.processor()}"


def source_hash():
    """The cache key of the C library."""
    return source_key(c_headers() + c_private_headers() + c_sources())



# ---- the cache folders: manifests, damage, an unwritable cache, locks, stale staging --------
MANIFEST = "manifest.json"
#: Folders a build works in (moved into place with one rename once complete).
STAGING_PREFIX = ".staging-"
#: Staging folders older than this are stale even without a lock to tell (seconds).
STALE_SECONDS = 600
LOCK_FILE = ".build.lock"
#: What a cold build of all three takes on a quiet 2-core machine (measured; said when a
#: build starts). More on a loaded machine.
TYPICAL_BUILD_SECONDS = 20
#: The folders of an earlier layout's builds (mkdtemp next to the target): cleaned when stale.
_LEGACY_STAGING = re.compile(r"_ccdyn_(c|fast|cvode)_[0-9a-f]{16}-[A-Za-z0-9_]{8}")

EXT_SUFFIX = sysconfig.get_config_var("EXT_SUFFIX") or ".so"


def _say(message):
    print(f"ccdyn: {message}", file=sys.stderr, flush=True)


def _sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_manifest(folder, files):
    """Record the size and sha256 of `files` (names in `folder`) in folder/manifest.json, the
    files and the manifest flushed to disk (the folder is then moved into place)."""
    folder = Path(folder)
    entries = {}
    for name in files:
        path = folder / name
        with open(path, "rb") as f:
            os.fsync(f.fileno())
        entries[name] = {"size": path.stat().st_size, "sha256": _sha256(path)}
    with open(folder / MANIFEST, "w") as f:
        json.dump({"format": BUILD_FORMAT, "files": entries}, f, indent=1)
        f.flush()
        os.fsync(f.fileno())


def check_folder(folder, files):
    """None when every file of `files` in `folder` matches the folder's manifest, else why not
    (a sentence): a file missing, truncated or changed, the manifest missing or unreadable."""
    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
        entries = manifest["files"]
    except FileNotFoundError:
        return "it has no manifest"
    except (OSError, ValueError, KeyError, TypeError):
        return "its manifest is unreadable"
    for name in files:
        path = folder / name
        entry = entries.get(name) if isinstance(entries, dict) else None
        if not isinstance(entry, dict):
            return f"the manifest does not list {name}"
        try:
            size = path.stat().st_size
        except OSError:
            return f"{name} is missing"
        if size != entry.get("size"):
            return f"{name} has {size} bytes, the manifest records {entry.get('size')}"
        try:
            digest = _sha256(path)
        except OSError as exc:
            return f"{name} cannot be read ({exc.strerror or exc})"
        if digest != entry.get("sha256"):
            return f"{name} differs from the sha256 its manifest records"
    return None


def _discard(folder):
    """Move a damaged folder out of the way (another process may be doing the same), then
    remove it; False if it cannot be moved (a read-only cache)."""
    folder = Path(folder)
    aside = folder.parent / f"{STAGING_PREFIX}discarded-{folder.name}-{os.getpid()}"
    try:
        os.rename(folder, aside)
    except FileNotFoundError:
        return True   # already moved by another process
    except OSError:
        return False
    shutil.rmtree(aside, ignore_errors=True)
    return True


_FALLBACK = {}       # {configured cache dir: the private temporary cache used instead}
_VERIFIED = set()    # folders checked against their manifest in this process
_REPORTED = set()    # damaged folders said on stderr (one that cannot be moved: said once)
_FAILED = {}         # {folder name: the error of its failed build} (not retried per process)
_BUILD_LOCK = threading.RLock()


def search_dirs():
    """The cache directories looked in: the private fallback of this process first, if any."""
    configured = cache_dir()
    fallback = _FALLBACK.get(str(configured))
    return [fallback, configured] if fallback else [configured]


def _probe_writable(directory):
    directory.mkdir(parents=True, exist_ok=True)
    with open(directory / LOCK_FILE, "a"):
        pass
    Path(tempfile.mkdtemp(prefix=STAGING_PREFIX + "probe-", dir=directory)).rmdir()


def writable_cache_dir():
    """The directory builds go into: the cache directory, or (with one warning line naming
    CCDYN_CACHE_DIR) a private temporary one when it cannot be written."""
    configured = cache_dir()
    fallback = _FALLBACK.get(str(configured))
    if fallback:
        return fallback
    try:
        _probe_writable(configured)
        return configured
    except OSError as exc:
        reason = exc.strerror or str(exc)
    fallback = Path(tempfile.mkdtemp(prefix="ccdyn-cache-"))
    owner = os.getpid()
    atexit.register(lambda: os.getpid() == owner and shutil.rmtree(fallback, ignore_errors=True))
    _FALLBACK[str(configured)] = fallback
    _say(f"warning: the cache directory {configured} cannot be written ({reason}); compiling "
         f"into a private temporary cache {fallback}, removed at exit (set CCDYN_CACHE_DIR to "
         "a writable directory to keep the build)")
    return fallback


@contextlib.contextmanager
def build_lock(directory):
    """Hold the cache directory's build lock (fcntl.flock on .build.lock; released by the
    system if the process dies). Yields True when locked, False where there is no fcntl."""
    try:
        import fcntl
    except ImportError:   # not POSIX: the renames alone settle races
        yield False
        return
    with open(Path(directory) / LOCK_FILE, "a") as handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            _say(f"waiting for another process compiling into {directory} ...")
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield True
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def clean_stale_staging(directory, locked):
    """Remove what killed builds left in `directory`: every staging folder when we hold the
    build lock (no build of this layout is then running), else only those older than
    STALE_SECONDS, and an earlier layout's build folders older than that. Returns the names."""
    removed = []
    now = time.time()
    try:
        entries = list(Path(directory).iterdir())
    except OSError:
        return removed
    for entry in entries:
        name = entry.name
        ours = name.startswith(STAGING_PREFIX)
        if not (ours or _LEGACY_STAGING.fullmatch(name)) or not entry.is_dir():
            continue
        try:
            old = now - entry.stat().st_mtime > STALE_SECONDS
        except OSError:
            continue
        if old or (ours and locked):
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(name)
    return removed


#: The cache folders of the builds (the object files and the three modules), each named by
#: its key: what prune() may remove.
_BUILD_FOLDER = re.compile(r"_ccdyn_(c|fast|cvode|objects)_[0-9a-f]{16}")


def _folder_bytes(folder):
    total = 0
    for path in folder.rglob("*"):
        with contextlib.suppress(OSError):
            total += path.stat().st_size if path.is_file() else 0
    return total


def prune(directory=None):
    """Remove the build folders in `directory` (default: the cache directory) that the current
    sources, flags and recipe do not name: earlier versions' and other checkouts' builds (one
    of those rebuilds on its next use, with one line saying so). Under the build lock, so no
    build runs meanwhile; a module another process has loaded stays mapped (POSIX). Folders
    of another kind, and the CVODE loop's when its key cannot be computed here (no SUNDIALS),
    are kept. Returns [(folder name, bytes)] removed, in name order."""
    directory = Path(cache_dir() if directory is None else directory)
    if not directory.is_dir():
        return []
    keep = {objects_artefact().folder}
    kinds = {"objects"}
    for name, kind in (("library", "c"), ("fast", "fast"), ("cvode", "cvode")):
        try:
            keep.add(_artefact(name).folder)
        except Exception:  # noqa: BLE001 - its key needs what is missing here: keep its kind
            continue
        kinds.add(kind)
    removed = []
    with build_lock(directory):
        for entry in sorted(directory.iterdir()):
            match = _BUILD_FOLDER.fullmatch(entry.name)
            if (not match or match.group(1) not in kinds or entry.name in keep
                    or not entry.is_dir()):
                continue
            size = _folder_bytes(entry)
            shutil.rmtree(entry, ignore_errors=True)
            if not entry.exists():
                removed.append((entry.name, size))
                _VERIFIED.discard(str(entry))
    return removed


# ---- the three compiled artefacts and the object files they share ------------------------------
class Artefact:
    """One cache folder and how to build it.

    name: "objects", "library", "fast" or "cvode"; what: its name in messages; folder: the
    cache folder (named by its key); files: what the folder holds; error: the exception
    class of its failures; compiles(staging): the compiler commands (argument lists) that
    can run in parallel; link(staging, objects): the link command or None; prepare(staging):
    writes generated sources first (cffi's module C)."""

    def __init__(self, name, what, folder, files, error, compiles, link=None, prepare=None):
        self.name, self.what, self.folder, self.files = name, what, folder, list(files)
        self.error, self.compiles, self.link, self.prepare = error, compiles, link, prepare

    def find(self):
        """The checked folder of this artefact in the cache, or None (a damaged folder is said
        on stderr and moved away)."""
        for directory in search_dirs():
            folder = directory / self.folder
            if str(folder) in _VERIFIED and folder.exists():
                return folder
            if not folder.exists():
                continue
            problem = check_folder(folder, self.files)
            if problem is None:
                _VERIFIED.add(str(folder))
                return folder
            if str(folder) not in _REPORTED:
                _REPORTED.add(str(folder))
                _say(f"the cached {self.what} in {folder} is damaged ({problem}); rebuilding it")
            if _discard(folder):
                _REPORTED.discard(str(folder))
        return None

    def path(self, folder):
        """The main file (the module, or the folder for the objects)."""
        return Path(folder) / self.files[0] if self.name != "objects" else Path(folder)


def compiler():
    """The C compiler command (a list): $CC, else Python's compiler, else cc or gcc; raises
    BackendUnavailable when there is none."""
    configured = os.environ.get("CC")
    candidates = [configured] if configured else [sysconfig.get_config_var("CC"), "cc", "gcc"]
    for candidate in candidates:
        words = shlex.split(candidate or "")
        if words and shutil.which(words[0]):
            return words
    raise BackendUnavailable("no C compiler found (set CC or install gcc); tried "
                             + ", ".join(repr(c) for c in candidates if c))


def _compile(source, output, includes=()):
    return [*compiler(), *COMPILE_ARGS, "-fPIC", *[f"-I{d}" for d in includes], "-c",
            str(source), "-o", str(output)]


def _link(inputs, output, extra=()):
    shared = ["-shared"] + (["-undefined", "dynamic_lookup"] if sys.platform == "darwin" else [])
    return [*compiler(), *shared, *map(str, inputs), *extra, "-lm", "-o", str(output)]


def python_include():
    include = sysconfig.get_paths()["include"]
    if not (Path(include) / "Python.h").exists():
        raise BackendUnavailable(f"Python.h not found in {include} (install the Python headers)")
    return include


def objects_artefact():
    """The object files of the library's C files, compiled once, linked into the three."""
    sources = c_sources()
    key = source_key(c_headers() + c_private_headers() + sources, extra=("objects",),
                     distributions=())
    names = [Path(s).stem + ".o" for s in sources]
    return Artefact(
        "objects", "the C object files", f"_ccdyn_objects_{key}", names, BackendUnavailable,
        lambda staging: [_compile(s, staging / "final" / n, c_include_dirs())
                         for s, n in zip(sources, names)])


def object_files(folder):
    return [Path(folder) / (Path(s).stem + ".o") for s in c_sources()]


def cffi_artefact(name, what, module_name, cdef, source, own_sources=(), error=BackendUnavailable,
                  link_objects=(), link_args=()):
    """A cffi module: its C (written by cffi) and `own_sources` compiled, then linked with the
    shared objects (and `link_objects`, `link_args`)."""
    try:
        import cffi
    except ImportError as exc:
        raise error(f"cffi is not installed ({exc})") from None
    file = module_name + EXT_SUFFIX
    own = [Path(s) for s in own_sources]

    def prepare(staging):
        ffi = cffi.FFI()
        ffi.cdef(cdef)
        ffi.set_source(module_name, source)
        c_file = staging / (module_name + ".c")
        with contextlib.redirect_stdout(open(os.devnull, "w")):   # "generating ..."
            ffi.emit_c_code(str(c_file))
        # the module's own name for __FILE__, not the staging folder's path: a build is then
        # the same bytes wherever the cache is (its manifest, a rebuild, another machine's)
        c_file.write_text(f'#line 1 "{c_file.name}"\n' + c_file.read_text())

    def compiles(staging):
        return [_compile(s, staging / (s.stem + ".o"), [python_include(), *c_include_dirs()])
                for s in [staging / (module_name + ".c"), *own]]

    def link(staging, objects):
        inputs = [staging / (module_name + ".o"), *[staging / (s.stem + ".o") for s in own],
                  *object_files(objects), *link_objects]
        return _link(inputs, staging / "final" / file, link_args)

    return Artefact(name, what, f"{module_name}", [file], error, compiles, link, prepare)


def library_artefact():
    return cffi_artefact(
        "library", "the C library", f"_ccdyn_c_{source_hash()}",
        "\n".join(cdef_from_header(h.read_text()) for h in c_headers()),
        "".join(f'#include "{h.name}"\n' for h in c_headers()))


def fast_artefact():
    """The thin CPython entry _ccdyn_fast: an ordinary extension module (Python's and NumPy's
    C API, vectorcall), keyed also by the NumPy version."""
    key = source_key(c_headers() + c_private_headers() + c_sources() + [FAST_SOURCE],
                     extra=(np.__version__,))
    file = "_ccdyn_fast" + EXT_SUFFIX
    return Artefact(
        "fast", "the thin Python entry", f"_ccdyn_fast_{key}", [file], BackendUnavailable,
        lambda staging: [_compile(FAST_SOURCE, staging / "ccdyn_python.o",
                                  [python_include(), np.get_include(), *c_include_dirs()])],
        lambda staging, objects: _link([staging / "ccdyn_python.o", *object_files(objects)],
                                       staging / "final" / file))


# ---- the compiled simulation loop (integrator.py loads it) ------------------------------------
#: The loop's driver (whatever integrator runs) and its interface to the integrators.
LOOP_SOURCE = CSRC / "ccdyn_loop.c"
LOOP_HEADER = CSRC / "ccdyn_loop.h"
#: The loop's generalized forces at stations and from a callback (beside the driver).
LOOP_STATIONS_SOURCE = CSRC / "ccdyn_loop_stations.c"
#: The contact with obstacles at stations (the loop's, and ccdyn_contact_forces).
CONTACT_SOURCE = CSRC / "ccdyn_contact.c"
#: SUNDIALS CVODE as an integrator of the loop; the loop's public interface (cffi).
CVODE_SOURCE = CSRC / "ccdyn_cvode.c"
CVODE_HEADER = CSRC / "ccdyn_cvode.h"
#: The loop's own integrator (the ESDIRK method) and the block Newton solve both share, and
#: the ESDIRK as an integrator of the loop.
ESDIRK_SOURCE = CSRC / "ccdyn_esdirk.c"
ESDIRK_HEADER = CSRC / "ccdyn_esdirk.h"
#: the headers ccdyn_esdirk.c alone includes (its tableaux, the dense LU, Newton's subspace):
#: hashed into the loop's key like the other sources, so that a change to one rebuilds it
ESDIRK_PRIVATE_HEADERS = [CSRC / "ccdyn_esdirk_methods.h", CSRC / "ccdyn_dense_lu.h",
                          CSRC / "ccdyn_newton_subspace.h"]
ESDIRK_LOOP_SOURCE = CSRC / "ccdyn_loop_esdirk.c"


def cvode_sources():
    """The loop's C sources (read at call time, so that a test may replace one)."""
    return [LOOP_SOURCE, LOOP_STATIONS_SOURCE, CONTACT_SOURCE, CVODE_SOURCE, ESDIRK_LOOP_SOURCE,
            ESDIRK_SOURCE]

_CALLBACK = ('extern "Python" int _ccdyn_actuation(double, const double *, const double *, '
             'double *, void *);\n'
             'extern "Python" int _ccdyn_loads(double, const double *, const double *, '
             'double *, double *, void *);\n'
             'extern "Python" int _ccdyn_generalized_force(double, const double *, '
             'const double *, double *, void *);')


def _link_args(libraries):
    directories = sorted({str(p.parent) for p in libraries.values()})
    objects = [str(libraries[name]) for name in sundials.SUNDIALS_LIBRARIES]
    args = [f"-Wl,-rpath,{d}" for d in directories]
    return objects, args


def cvode_build_key(libraries=None):
    """The cache key: sources, flags, Python, cffi and the SUNDIALS library files."""
    libraries = sundials.sundials_libraries() if libraries is None else libraries
    return source_key(
        c_headers() + c_private_headers() + c_sources()
        + [CVODE_HEADER, LOOP_HEADER, ESDIRK_HEADER, *ESDIRK_PRIVATE_HEADERS] + cvode_sources(),
        extra=[f"{name}={libraries[name]}:{libraries[name].stat().st_size}"
               for name in sundials.SUNDIALS_LIBRARIES],
        distributions=("cffi", sundials.SUNDIALS_DISTRIBUTION))


def cvode_artefact():
    """The compiled loop as an Artefact: its cffi module and cvode_sources() (the driver
    ccdyn_loop.c with its station loads ccdyn_loop_stations.c and its contact
    ccdyn_contact.c, CVODE's ccdyn_cvode.c, the ESDIRK's ccdyn_loop_esdirk.c and
    ccdyn_esdirk.c), linked with the library's object files and the wheel's SUNDIALS
    libraries. Raises IntegratorUnavailable when SUNDIALS is missing or of another kind."""
    libraries = sundials.sundials_libraries()
    sundials._check_wheel_config(sundials._wheel_config())
    objects, link_args = _link_args(libraries)
    return cffi_artefact(
        "cvode", "the CVODE loop", f"_ccdyn_cvode_{cvode_build_key(libraries)}",
        cdef_from_header(CVODE_HEADER.read_text()) + "\n" + _CALLBACK,
        '#include "ccdyn.h"\n#include "ccdyn_cvode.h"', cvode_sources(),
        error=sundials.IntegratorUnavailable, link_objects=objects, link_args=link_args)


def _artefact(name):
    return {"library": library_artefact, "fast": fast_artefact, "cvode": cvode_artefact}[name]()


#: What `ccdyn simulate` needs, built together when any of them is missing.
ARTEFACTS = ("library", "fast", "cvode")

#: Seconds this process spent compiling, per build (what `ccdyn simulate` reports apart from
#: the run time).
COMPILE_SECONDS = {}


def _workers():
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def _run(command):
    run = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return run.returncode, run.stdout


def _install(artefact, staging, directory):
    """Write the manifest into the staging folder's final/ and move it into place with one
    rename (if another process won the race, keep its folder)."""
    final = staging / "final"
    write_manifest(final, artefact.files)
    try:
        os.rename(final, directory / artefact.folder)
    except OSError:
        if check_folder(directory / artefact.folder, artefact.files) is not None:
            raise
    _VERIFIED.add(str(directory / artefact.folder))


def _build(artefacts, objects, directory, verbose):
    """Build `artefacts` (and `objects` first, unless None) into `directory`: every compile at
    once over the cores, then the links. Returns {name: exception} of those that failed."""
    failed = {}
    staging = {}
    jobs = []    # (size of the source, artefact, command)
    plan = ([objects] if objects else []) + list(artefacts)
    for artefact in plan:
        folder = Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{artefact.folder}-",
                                       dir=directory))
        (folder / "final").mkdir()
        staging[artefact.name] = folder
        try:
            if artefact.prepare:
                artefact.prepare(folder)
            for command in artefact.compiles(folder):
                source = Path(command[command.index("-c") + 1])
                jobs.append((source.stat().st_size, artefact, command))
        except Exception as exc:  # noqa: BLE001 - cffi's parser, a missing file: that artefact fails
            failed[artefact.name] = artefact.error(f"preparing {artefact.what} failed: {exc}")
    jobs.sort(key=lambda job: -job[0])   # the generated kernels first: the longest compile
    try:
        with ThreadPoolExecutor(max_workers=_workers()) as pool:
            results = list(pool.map(lambda job: _run(job[2]), jobs))
            for (_, artefact, command), (status, output) in zip(jobs, results):
                if verbose and output:
                    sys.stderr.write(output)
                if status != 0 and artefact.name not in failed:
                    failed[artefact.name] = artefact.error(
                        f"compiling {artefact.what} failed ({shlex.join(command)} exited with "
                        f"status {status}):\n{output}")
            if objects:
                if "objects" in failed:
                    for artefact in artefacts:
                        failed.setdefault(artefact.name, artefact.error(str(failed["objects"])))
                else:
                    _install(objects, staging["objects"], directory)
            links = [a for a in artefacts if a.name not in failed]
            objects_folder = _objects_folder() if links else None
            commands = [a.link(staging[a.name], objects_folder) for a in links]
            for artefact, (status, output) in zip(links, pool.map(_run, commands)):
                if verbose and output:
                    sys.stderr.write(output)
                if status != 0:
                    failed[artefact.name] = artefact.error(
                        f"compiling {artefact.what} failed (linking):\n{output}")
                else:
                    _install(artefact, staging[artefact.name], directory)
    finally:
        for folder in staging.values():
            shutil.rmtree(folder, ignore_errors=True)
    return failed


def _objects_folder():
    found = objects_artefact().find()
    if found is None:
        raise BackendUnavailable("the C object files are missing from the cache")
    return found


def _listing(whats):
    return whats[0] if len(whats) == 1 else ", ".join(whats[:-1]) + " and " + whats[-1]


def ensure(requested, verbose=False, clean=False):
    """{name: path} of the requested artefacts ("library", "fast", "cvode"), built if missing.

    A build builds everything of ARTEFACTS that is missing (they share the object files) and
    says so once; an artefact that cannot be built raises its error class when it is
    requested (the others' failures wait until they are). clean: also remove stale staging
    folders when nothing is built (``ccdyn build``)."""
    artefacts = {name: _artefact(name) for name in requested}
    found = {name: a.find() for name, a in artefacts.items()}
    if all(found.values()):
        if clean:
            with contextlib.suppress(OSError):
                _probe_writable(cache_dir())
                with build_lock(cache_dir()) as locked:
                    clean_stale_staging(cache_dir(), locked)
        return {name: artefacts[name].path(folder) for name, folder in found.items()}
    for name, artefact in artefacts.items():
        if found[name] is None and artefact.folder in _FAILED:
            raise _FAILED[artefact.folder]
    try:
        compiler()   # no compiler: the caller's fallback, before any folder is made
    except BackendUnavailable as exc:
        first = next(a for name, a in artefacts.items() if found[name] is None)
        raise first.error(str(exc)) from None
    with _BUILD_LOCK:
        directory = writable_cache_dir()
        with build_lock(directory) as locked:
            clean_stale_staging(directory, locked)
            wanted = dict(artefacts)
            for name in ARTEFACTS:   # what else simulate needs, when it can be built here
                if name not in wanted:
                    try:
                        wanted[name] = _artefact(name)
                    except Exception:  # noqa: BLE001 - unavailable here: said when requested
                        continue
            missing = [a for a in wanted.values()
                       if a.find() is None and a.folder not in _FAILED]
            if missing:
                objects = objects_artefact()
                objects = None if objects.find() else objects
                whats = [a.what for a in missing]
                _say(f"compiling {_listing(whats)} into {directory} (once; usually about "
                     f"{TYPICAL_BUILD_SECONDS} s on 2 cores, longer on a busy machine) ...")
                started = time.perf_counter()
                failed = _build(missing, objects, directory, verbose)
                seconds = time.perf_counter() - started
                COMPILE_SECONDS["build"] = COMPILE_SECONDS.get("build", 0.0) + seconds
                built = [a.what for a in missing if a.name not in failed]
                if built:
                    _say(f"compiled {_listing(built)} in {seconds:.1f} s")
                for artefact in missing:
                    if artefact.name in failed:
                        _FAILED[artefact.folder] = failed[artefact.name]
    paths = {}
    for name, artefact in artefacts.items():
        folder = artefact.find()
        if folder is None:
            raise _FAILED.get(artefact.folder) or artefact.error(
                f"{artefact.what} is missing from the cache after its build")
        paths[name] = artefact.path(folder)
    return paths


def import_extension(module_name, path):
    """Import the extension module at `path` under `module_name`."""
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ---- the C library ---------------------------------------------------------------------------
def build_c_extension(verbose=False):
    """Compile (if not cached) the C library's cffi module; (module name, path)."""
    path = ensure(["library"], verbose=verbose)["library"]
    return path.name[:-len(EXT_SUFFIX)], path


_LOADED = {}
_CURRENT_LIBRARY = []   # the loaded (ffi, lib): later calls skip the cache's source hash


def load_c_library():
    """(ffi, lib) of the compiled kernels, compiling on first use; cached per process (every
    Robot on the C backend asks for it: the first call hashes the sources and checks the
    cache, later calls return the loaded module, as the compiled loop's loader does)."""
    if _CURRENT_LIBRARY:
        return _CURRENT_LIBRARY[0]
    with _BUILD_LOCK:
        if not _CURRENT_LIBRARY:
            module_name, path = build_c_extension()
            if module_name not in _LOADED:
                module = import_extension(module_name, path)
                _LOADED[module_name] = (module.ffi, module.lib)
            _CURRENT_LIBRARY.append(_LOADED[module_name])
    return _CURRENT_LIBRARY[0]


# ---- the thin CPython entry ------------------------------------------------------------------
def build_fast_extension(verbose=False):
    """Compile (if not cached) the thin CPython entry _ccdyn_fast; return its path.

    Raises BackendUnavailable (with the compiler's output) when it cannot be built; the cffi
    path then serves every call."""
    return ensure(["fast"], verbose=verbose)["fast"]


def load_fast_extension():
    """The _ccdyn_fast module, or None (with a warning) if it cannot be built or loaded."""
    if "fast" in _LOADED:
        return _LOADED["fast"]
    module = None
    try:
        module = import_extension("_ccdyn_fast", build_fast_extension())
    except (BackendUnavailable, ImportError, OSError) as exc:
        warnings.warn(f"ccdyn: thin C entry unavailable, calls go through cffi: {exc}",
                      RuntimeWarning, stacklevel=3)
        module = None
    _LOADED["fast"] = module
    return module
