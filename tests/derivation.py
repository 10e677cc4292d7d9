"""The SymPy derivation, run once per test process: every kernel's spec (specs.all_specs(),
about a minute) for the tests that compare the generated code with it (test_kernels.py,
test_derive.py). Those tests share one xdist worker (xdist_group("derivation")), so a run
derives once."""
import functools
import os
import sys


@functools.lru_cache(maxsize=None)
def derived_specs():
    """{name: KernelSpec} of every generated kernel."""
    from ccdyn_derive import specs
    return {s.name: s for s in specs.all_specs()}


def hash_seed_is_pinned():
    """Whether this process hashes strings as `make derive` does (PYTHONHASHSEED=0, which the
    suite's conftest gives its xdist workers): then rendering the derived specs here gives
    make derive's bytes, and the drift test need not derive again in a subprocess."""
    return os.environ.get("PYTHONHASHSEED") == "0" and not sys.flags.hash_randomization
