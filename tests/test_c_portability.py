"""The C library builds as plain C99 with no warnings, also where the compiler is not GCC:
ccdyn_internal.h keeps a GNU branch (always_inline) and a portable one, and a slip in the
portable one (say, a helper defined twice) would go unseen by gcc alone. CCDYN_PORTABLE makes
any compiler take the portable branch; tcc and clang, when installed, build it as well. Each
build is linked with tests/c/sanitize_driver.c and run once."""
import shutil
import subprocess
from pathlib import Path

import pytest

from ccdyn_gen.backends.c.build import CONTACT_SOURCE, c_include_dirs, c_sources, cvode_sources

DRIVER = Path(__file__).with_name("c") / "sanitize_driver.c"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic-errors"]

# (compiler, flags): gcc through the portable branch (the one that must always run), gcc
# through its own branch, and the other compilers where present
BUILDS = {
    "gcc-portable": ("gcc", [*STRICT, "-DCCDYN_PORTABLE"]),
    "gcc": ("gcc", STRICT),
    "clang-portable": ("clang", [*STRICT, "-DCCDYN_PORTABLE"]),
    "tcc": ("tcc", ["-std=c99", "-Wall", "-Werror"]),   # no __GNUC__: the portable branch
}


def _run(cmd):
    result = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    assert result.returncode == 0, (
        f"$ {' '.join(map(str, cmd))}\n(exit {result.returncode})\n{result.stderr}{result.stdout}")
    return result


def _includes():
    return [f"-I{d}" for d in c_include_dirs()]


@pytest.mark.slow  # a strict build per compiler
@pytest.mark.parametrize("build", list(BUILDS))
def test_the_c_library_compiles_cleanly_and_runs(build, tmp_path):
    cc, flags = BUILDS[build]
    if shutil.which(cc) is None:
        if build == "gcc-portable":
            pytest.skip("needs gcc")
        pytest.skip(f"{cc} is not installed")
    objects = []
    for source in [*c_sources(), CONTACT_SOURCE, DRIVER]:   # the driver calls the contact's
        obj = tmp_path / (Path(source).stem + ".o")
        _run([cc, *flags, "-O0", *_includes(), "-c", source, "-o", obj])
        objects.append(obj)
    exe = tmp_path / "driver"
    _run([cc, *objects, "-lm", "-o", exe])
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.startswith("calls ")


@pytest.mark.slow  # a strict compile of each of the loop's files
@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("build", ["gcc-portable", "gcc"])
def test_the_loops_sources_compile_cleanly(build):
    """The compiled loop's own files (the driver, its stations, the contact, CVODE, the
    ESDIRK) under the same strict flags: a function called without its declaration in view
    (an implicit declaration, which C99 does not allow) is an error here, where the loop's
    cffi build only warns."""
    cc, flags = BUILDS[build]
    for source in cvode_sources():
        _run([cc, *flags, "-fsyntax-only", *_includes(), source])


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_ccdyn_portable_takes_the_branch_without_gnu_extensions():
    """The macro really switches the branch (else the portable build above proves nothing)."""
    source = Path(c_sources()[0])
    gnu = _run(["gcc", "-std=c99", *_includes(), "-E", "-P", source]).stdout
    portable = _run(["gcc", "-std=c99", "-DCCDYN_PORTABLE", *_includes(), "-E", "-P",
                     source]).stdout
    assert "always_inline" in gnu
    assert "always_inline" not in portable
