"""Build and run a C program under AddressSanitizer and UndefinedBehaviorSanitizer, for the
tests of the C library (tests/test_validation.py) and of the loop's ESDIRKs
(tests/test_esdirk_method.py): skip where gcc has no sanitizer runtime, fail on any report."""
import os
import subprocess

import pytest

SANITIZE = ["-std=c99", "-O0", "-g", "-fsanitize=address,undefined",
            "-fno-sanitize-recover=all", "-fno-omit-frame-pointer"]


def build_and_run(exe, sources, include_dirs, timeout):
    """Compile `sources` (paths) into `exe` with the sanitizers and run it; the finished run
    (its stdout), after asserting it exited 0 with no sanitizer report."""
    build = subprocess.run(
        ["gcc", *SANITIZE, *[f"-I{d}" for d in include_dirs], *map(str, sources), "-lm",
         "-o", str(exe)],
        capture_output=True, text=True)
    if build.returncode != 0 and "asan" in build.stderr.lower():
        pytest.skip(f"sanitizer runtime not available: {build.stderr[-300:]}")
    assert build.returncode == 0, build.stderr
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=1",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
    run = subprocess.run([str(exe)], capture_output=True, text=True, env=env, timeout=timeout)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "runtime error" not in run.stderr and "AddressSanitizer" not in run.stderr
    return run
