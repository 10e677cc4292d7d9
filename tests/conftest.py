"""The suite's shared setup.

- One build of the compiled code per run: the controller (or a run without pytest-xdist)
  builds the C library, the thin entry and the compiled loop before any test starts, so that
  the workers load the cached modules instead of racing to compile them (the cache's lock
  would serialize them anyway, docs/testing.md).
- The xdist workers hash strings as `make derive` does (PYTHONHASHSEED=0, set here before
  they start), so that the drift test can render the specs the derivation worker already
  derived instead of deriving again in a subprocess (tests/derivation.py).
- The `slow` tier: the cold compiles, the sanitizers, the proofs and the high-precision
  reference. `make test` (CI) runs every test, `make test-fast` leaves the slow tier out.
"""
import os


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "slow: seconds to minutes per test (cold compiles, sanitizers, SymPy "
        "proofs, the mpmath reference); `make test-fast` leaves them out, CI runs them")
    if hasattr(config, "workerinput"):
        return   # an xdist worker: the controller has built
    if getattr(config.option, "numprocesses", None):
        os.environ.setdefault("PYTHONHASHSEED", "0")   # inherited by the workers
    if os.environ.get("CCDYN_TEST_NO_PREBUILD"):
        return
    if config.option.collectonly:
        return
    from ccdyn_gen.backends.c import build
    try:
        build.ensure(list(build.ARTEFACTS))
    except Exception as exc:  # noqa: BLE001 - the tests that need it report it themselves
        print(f"conftest: the compiled code could not be built ahead of the tests: {exc}")
