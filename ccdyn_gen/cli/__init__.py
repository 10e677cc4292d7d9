"""The ``ccdyn`` command (main.py, which assembles the subcommands) and one module per
subcommand with its parser: simulate.py (running simulate_case.py's run_case), latex.py,
check_appendix.py, bench.py, identify.py, build.py."""
from .main import entry_point, main  # noqa: F401
