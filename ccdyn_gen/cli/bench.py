"""`ccdyn bench`: everything timed side by side in one run (ccdyn_gen/bench/)."""
from ..files.options import number
from .common import add_debug

#: The sections of a run, in the order they run (bench/api.py, ALL_SECTIONS): the per-call
#: tables, the simulation loop, the derivatives, the vector environment, the comparison with
#: MuJoCo and PyElastica at equal accuracy (bench/comparison.py).
SECTIONS = ("dynamics", "simulation", "derivatives", "envs", "comparison")


def add_parser(sub):
    p = sub.add_parser("bench", help="benchmarks (C from C, C via Python, NumPy, quadrature; "
                                     "beside MuJoCo and PyElastica)")
    p.add_argument("--segments", type=number(int, 1, True), nargs="+", default=None,
                   metavar="N", help="robot sizes in segments (integers >= 1, default 1 2 4 8; "
                                     "with --quick 1 2)")
    p.add_argument("--repeat", type=number(int, 1, True), default=2000, metavar="CALLS",
                   help="calls per measurement (integer >= 1, default 2000)")
    p.add_argument("--quick", action="store_true",
                   help="a smoke test of about a minute: few calls, sizes 1 and 2, short "
                        "simulations, unoptimized C harnesses (rough figures)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--skip", nargs="+", choices=list(SECTIONS),
                       help="leave these sections out")
    which.add_argument("--only", nargs="+", choices=list(SECTIONS),
                       help="run only these sections (e.g. --only comparison)")
    p.add_argument("--full", action="store_true",
                   help="the comparison also with PyElastica rods of 100 and 200 elements "
                        "(default 50 only; a minute or more each)")
    p.add_argument("--markdown", metavar="PATH", default=None,
                   help="also write the tables to PATH as a markdown page (docs/speed.md)")
    add_debug(p)
    p.set_defaults(func=run)
    return p


def run(args):
    from ..bench.api import main as bench_main
    if args.only:
        sections = [s for s in SECTIONS if s in args.only]
    else:
        sections = [s for s in SECTIONS if s not in (args.skip or [])]
    return bench_main(segments=args.segments, repeat=args.repeat, quick=args.quick,
                      sections=sections, markdown=args.markdown, full=args.full)
