"""`ccdyn latex [NAME]`: the LaTeX of a derived term (generated/latex.json)."""
import sys

from .common import add_debug


def add_parser(sub):
    p = sub.add_parser("latex", help="print the LaTeX of a derived term")
    p.add_argument("name", nargs="?", help='e.g. Q_v, "Q_v[4,2]", G, Q_vv, h_v, tau_ext, J_act')
    p.add_argument("--list", action="store_true", help="list the names")
    p.add_argument("-v", "--verbose", action="store_true", help="also print what it is")
    add_debug(p)
    p.set_defaults(func=run)
    return p


def run(args):
    from ..model.latex import latex, latex_names
    if args.list or not args.name:
        print("\n".join(latex_names()))
        return 0
    try:
        term = latex(args.name)
    except ValueError as exc:
        print(f"ccdyn latex: error: {exc}", file=sys.stderr)
        return 2
    if args.verbose:
        print(f"% {term.name}: {term.description} ({term.equation})")
    print(term)
    return 0
