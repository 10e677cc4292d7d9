"""The SUNDIALS libraries of the scikit-sundae wheel, which the compiled simulation loop links
against (build.py's CVODE loop, integrator.py's loader): where they are and whether they are
of the kind ``csrc/ccdyn_cvode.c``'s own prototypes are written for (SUNDIALS 7, double reals,
32-bit indices). Imports nothing of ccdyn, so that the build path and the loader can both use
it."""
import importlib.util
import re
from pathlib import Path


class IntegratorUnavailable(RuntimeError):
    """The compiled loop cannot be used (scikit-sundae missing, no compiler, link failure...)."""


#: The SUNDIALS libraries the loop needs, in link order (CVODE first, the core last).
SUNDIALS_LIBRARIES = ("cvode", "nvecserial", "sunmatrixdense", "sunlinsoldense", "core")
#: The SUNDIALS major version the prototypes in ccdyn_cvode.c are written for.
SUNDIALS_MAJOR = 7
SUNDIALS_DISTRIBUTION = "scikit-sundae"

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
