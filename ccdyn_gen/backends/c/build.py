"""The one build-and-cache path of the compiled code: the C library (cffi), the thin CPython
entry (csrc/ccdyn_python.c) and the compiled simulation loop (integrator.py, SUNDIALS).

Each is compiled on first use (or ahead of time with ``ccdyn build``) into a cache directory
(``CCDYN_CACHE_DIR``, else ``~/.cache/ccdyn``), in a folder named by a hash of everything that
goes into it (sources, headers, compiler flags, the Python and cffi versions); later imports
load the cached file without compiling. A build announces itself on stderr (it takes about
half a minute). A missing or failing compiler raises the caller's error class with the
compiler's output; the callers fall back (NumPy backend, cffi calls, solve_ivp), never crash.
"""
import contextlib
import hashlib
import importlib.machinery
import importlib.util
import os
import re
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import ccdyn_kernels

from ..errors import BackendUnavailable

COMPILE_ARGS = ["-O3", "-std=c99", "-fno-math-errno"]
CSRC = Path(__file__).resolve().parent / "csrc"
FAST_SOURCE = CSRC / "ccdyn_python.c"


# ---- what goes into the library ------------------------------------------------------------
def c_sources():
    """The C files that make up the ccdyn library: the hand-written ones in csrc/, by
    algorithm family with each algorithm's derivatives beside it (the chart table; the
    recursion of Algorithm 1, the mass matrix with Cholesky, the articulated bodies and the
    forward dynamics; the public entry points over batches: docs/architecture.md, "The C
    library"), and the generated per-segment kernels."""
    names = ("ccdyn_charts.c", "ccdyn_recursion.c", "ccdyn_recursion_derivatives.c",
             "ccdyn_mass_matrix.c", "ccdyn_articulated.c", "ccdyn_forward_dynamics.c",
             "ccdyn_forward_dynamics_derivatives.c", "ccdyn_batch.c", "ccdyn_batch_derivatives.c")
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
    return [CSRC / "ccdyn_internal.h"]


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
    """A 16-hex-digit hash of the files' bytes, the compiler flags, the Python version, the
    versions of `distributions` and any `extra` strings: the name of a cache folder."""
    from importlib import metadata
    h = hashlib.sha256()
    for path in paths:
        h.update(Path(path).read_bytes())
    h.update(" ".join(COMPILE_ARGS).encode())
    h.update(sys.version.encode())
    for dist in distributions:
        try:
            h.update(metadata.version(dist).encode())
        except metadata.PackageNotFoundError:  # missing: the build will say so
            pass
    for item in extra:
        h.update(str(item).encode())
    return h.hexdigest()[:16]


def source_hash():
    """The cache key of the C library."""
    return source_key(c_headers() + c_private_headers() + c_sources())


# ---- the shared build steps ------------------------------------------------------------------
def find_extension(directory, module_name):
    """The built extension module `module_name` in `directory`, or None."""
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        candidate = Path(directory) / (module_name + suffix)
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


def announce(what):
    """Say on stderr that a compile starts (it takes long enough to look like a hang)."""
    print(f"ccdyn: compiling {what} (once; about half a minute) ...", file=sys.stderr,
          flush=True)
    return time.perf_counter()


#: Seconds this process spent compiling, per thing compiled (what `ccdyn simulate` reports
#: apart from the run time).
COMPILE_SECONDS = {}


def done(what, started):
    seconds = time.perf_counter() - started
    COMPILE_SECONDS[what] = COMPILE_SECONDS.get(what, 0.0) + seconds
    print(f"ccdyn: compiled {what} in {seconds:.1f} s (cached in {cache_dir()})",
          file=sys.stderr, flush=True)


def _flush_std():
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, ValueError):
            pass


@contextlib.contextmanager
def captured_output(path):
    """Send this process's stdout and stderr (file descriptors 1 and 2, where the compiler
    subprocess writes) and Python's sys.stdout/sys.stderr to path while compiling, so that
    the compiler's messages can go into the error raised on failure."""
    _flush_std()
    with open(path, "w") as sink:
        saved = []
        try:
            for fd in (1, 2):
                try:
                    copy = os.dup(fd)
                except OSError:  # no such descriptor (embedded interpreter): leave it
                    continue
                saved.append((fd, copy))
                os.dup2(sink.fileno(), fd)
            with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
                yield
        finally:
            _flush_std()
            sink.flush()
            for fd, copy in saved:
                os.dup2(copy, fd)
                os.close(copy)


def have_compiler():
    return shutil.which(os.environ.get("CC", "cc")) is not None or shutil.which("gcc") is not None


def build_cffi_module(module_name, what, cdef, source, sources, error=BackendUnavailable,
                      include_dirs=(), extra_objects=(), extra_link_args=(), verbose=False):
    """Compile (unless cached) the cffi extension `module_name` and return its path.

    cdef: the declarations; source: the C text of the module (its #includes); sources: the C
    files compiled into it. Failures raise `error` with the compiler's output."""
    target = cache_dir() / module_name
    found = find_extension(target, module_name)
    if found:
        return found
    try:
        import cffi
    except ImportError as exc:
        raise error(f"cffi is not installed ({exc})") from None
    if not have_compiler():
        raise error("no C compiler found (set CC or install gcc)")
    ffi = cffi.FFI()
    ffi.cdef(cdef)
    ffi.set_source(module_name, source, sources=[str(s) for s in sources],
                   include_dirs=[str(d) for d in include_dirs],
                   extra_compile_args=list(COMPILE_ARGS), libraries=["m"],
                   extra_objects=list(extra_objects), extra_link_args=list(extra_link_args))
    target.parent.mkdir(parents=True, exist_ok=True)
    build = Path(tempfile.mkdtemp(prefix=module_name + "-", dir=target.parent))
    started = announce(what)
    try:
        log = build / "compiler.log"
        try:
            with captured_output(log):
                built = Path(ffi.compile(tmpdir=str(build), verbose=verbose))
        except Exception as exc:  # CompileError, LinkError, ...
            output = log.read_text(errors="replace") if log.exists() else ""
            raise error(f"compiling {what} failed: {exc}\n{output}") from None
        if verbose and log.exists():
            sys.stderr.write(log.read_text(errors="replace"))
        install_build(built, build, target)
    finally:
        shutil.rmtree(build, ignore_errors=True)
    found = find_extension(target, module_name)
    if not found:
        raise error(f"the compiled extension is missing from {target}")
    done(what, started)
    return found


def import_extension(module_name, path):
    """Import the extension module at `path` under `module_name`."""
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ---- the C library ---------------------------------------------------------------------------
def build_c_extension(verbose=False):
    """Compile (if not cached) the C library's cffi module; (module name, path)."""
    module_name = f"_ccdyn_c_{source_hash()}"
    path = build_cffi_module(
        module_name, "the C library",
        "\n".join(cdef_from_header(h.read_text()) for h in c_headers()),
        "".join(f'#include "{h.name}"\n' for h in c_headers()), c_sources(),
        include_dirs=c_include_dirs(), verbose=verbose)
    return module_name, path


_LOADED = {}


def load_c_library():
    """(ffi, lib) of the compiled kernels, compiling on first use; cached per process."""
    module_name, path = build_c_extension()
    if module_name not in _LOADED:
        module = import_extension(module_name, path)
        _LOADED[module_name] = (module.ffi, module.lib)
    return _LOADED[module_name]


# ---- the thin CPython entry ------------------------------------------------------------------
def build_fast_extension():
    """Compile (if not cached) the thin CPython entry _ccdyn_fast; return its path.

    It is an ordinary extension module (Python's and NumPy's C API, vectorcall) built with the
    C compiler against this interpreter's and NumPy's headers, cached like the cffi module by a
    hash of the sources, the flags and the Python and NumPy versions. Raises
    BackendUnavailable (with the compiler's stderr) when it cannot be built; the cffi path
    then serves every call.
    """
    import subprocess
    import sysconfig
    suffix = sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    key = source_key(c_headers() + c_private_headers() + c_sources() + [FAST_SOURCE],
                     extra=(np.__version__,))
    target = cache_dir() / f"_ccdyn_fast_{key}"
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
    started = announce("the thin Python entry")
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
    done("the thin Python entry", started)
    return path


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
