"""What the benchmarks share: the C harness runner and the benchmark states."""
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

import numpy as np

from ..backends.c.build import COMPILE_ARGS, c_include_dirs, c_sources


def run_harness(source, runs, label):
    """Compile the C harness `source` with the library and run it once per argument list in
    runs; [{name: float}] from each run's "name value" lines, or None without a compiler (or
    when it fails to compile: its stderr is shown)."""
    cc = (os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(cc) is None:
        print(f"(no C compiler {cc!r}: skipping the {label})", file=sys.stderr)
        return None
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / Path(source).stem
        includes = [Path(__file__).resolve().parent, *c_include_dirs()]   # harness.h first
        cmd = [cc, *COMPILE_ARGS, *[f"-I{d}" for d in includes], str(source),
               *map(str, c_sources()), "-lm", "-o", str(exe)]
        build = subprocess.run(cmd, capture_output=True, text=True)
        if build.returncode != 0:
            print(f"compiling {Path(source).name} failed:\n{build.stderr}", file=sys.stderr)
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
