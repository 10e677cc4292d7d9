"""The ``ccdyn`` command (main.py) and its ``simulate`` subcommand (simulate_case.py)."""
from .main import entry_point, main  # noqa: F401
