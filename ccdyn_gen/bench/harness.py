"""What the benchmarks share: the C harness runner and the benchmark states."""
import contextlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import numpy as np

from ..backends.c.build import COMPILE_ARGS, c_include_dirs, c_sources

#: the optimization of `ccdyn bench --quick`'s harnesses: -O3 of the generated kernels takes
#: a minute or more per harness on a loaded machine, -O0 seconds (the C-from-C figures are
#: then rough, as quick mode says)
QUICK_COMPILE_ARGS = ["-O0" if arg.startswith("-O") else arg for arg in COMPILE_ARGS]
_compile_args = list(COMPILE_ARGS)
#: compiled harnesses of this process, by (source, compile arguments): each compiles once
_compiled = {}
_folder = None


@contextlib.contextmanager
def quick_compile(enabled=True):
    """Within it, the harnesses compile with QUICK_COMPILE_ARGS (ccdyn bench --quick)."""
    global _compile_args
    saved, _compile_args = _compile_args, list(QUICK_COMPILE_ARGS if enabled else _compile_args)
    try:
        yield
    finally:
        _compile_args = saved


def _executable(cc, source):
    """The harness `source` compiled with the library (once per process and compile
    arguments), or None when it fails to compile (its stderr is shown)."""
    global _folder
    key = (str(source), tuple(_compile_args))
    if key not in _compiled:
        if _folder is None:
            _folder = tempfile.TemporaryDirectory(prefix="ccdyn-bench-")   # removed at exit
        exe = Path(_folder.name) / f"{Path(source).stem}_{len(_compiled)}"
        includes = [Path(__file__).resolve().parent, *c_include_dirs()]   # harness.h first
        cmd = [cc, *_compile_args, *[f"-I{d}" for d in includes], str(source),
               *map(str, c_sources()), "-lm", "-o", str(exe)]
        build = subprocess.run(cmd, capture_output=True, text=True)
        if build.returncode != 0:
            print(f"compiling {Path(source).name} failed:\n{build.stderr}", file=sys.stderr)
            exe = None
        _compiled[key] = exe
    return _compiled[key]


def run_harness(source, runs, label):
    """Compile the C harness `source` with the library (once per process) and run it once
    per argument list in runs; [{name: float}] from each run's "name value" lines, or None
    without a compiler (or when it fails to compile: its stderr is shown)."""
    cc = (os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(cc) is None:
        print(f"(no C compiler {cc!r}: skipping the {label})", file=sys.stderr)
        return None
    exe = _executable(cc, source)
    if exe is None:
        return None
    results = []
    for args in runs:
        run = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True,
                             check=True)
        results.append({name: float(value) for name, value in
                        (line.split() for line in run.stdout.splitlines())})
    return results


BENT = 3.5   # rad/m: theta = 0.85 per segment, the second bench state


def state(robot, kappa=0.13):
    """The bench state: every segment at curvature kappa (default nearly straight, theta =
    0.041), plane angle -pi/2, all coordinates + 0.01 (the C harness uses the same)."""
    q = robot.state_from_curvature(kappa, -np.pi / 2) + 0.01
    rng = np.random.default_rng(0)
    return q, 0.1 * rng.normal(size=robot.n_dof), 0.1 * rng.normal(size=robot.n_dof)
