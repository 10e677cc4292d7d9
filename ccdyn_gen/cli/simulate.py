"""`ccdyn simulate [CASE]`: the parser, from the description of the options
(files/options.py, RunOptions), and the command, which hands them to
simulate_case.run_case by name."""
import sys

from ..files import options
from .common import add_debug

#: The cases `ccdyn simulate` runs (simulation/cases.py, PAPER_CASES).
CASES = ("free-fall", "in-plane", "out-of-plane", "straight-sag")


def add_parser(sub):
    p = sub.add_parser("simulate", help="simulate one of the paper's cases (default: free-fall)",
                       description="Simulate one of the paper's cases and write out/RUN/: "
                                   "trajectory.npz, trajectory.csv and figures (RUN: the case "
                                   "followed by every option that differs from the "
                                   "defaults, the duration included; a rerun into the same "
                                   "RUN removes the files of it that it does not write "
                                   "again).")
    p.add_argument("case", nargs="?", default="free-fall", choices=list(CASES), metavar="CASE",
                   help="free-fall (default), in-plane, out-of-plane (the paper's cases) or "
                        "straight-sag (released straight; bending chart)")
    options.add_flags(p)
    add_debug(p)
    p.set_defaults(func=run)
    return p


def run(args):
    """Run the case with every flag's value (RunOptions' fields by name); without
    --no-progress, progress lines for runs longer than options.PROGRESS_AFTER."""
    from . import simulate_case
    values = options.flag_values(args)
    if values["progress"] is None:
        values["progress"] = options.PROGRESS_AFTER
    try:
        return simulate_case.run_case(args.case, **values)
    except (ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"ccdyn simulate: error: {exc}", file=sys.stderr)
        return 2
