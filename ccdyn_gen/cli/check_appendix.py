"""`ccdyn check-appendix [--json] [--strict]`: the paper's Appendix against the derived Q_v
(ccdyn_derive.appendix parses its own options, so main passes the rest of the line here)."""
import sys

#: The command's name; main hands everything after it to run.
NAME = "check-appendix"


def add_parser(sub):
    return sub.add_parser(NAME, add_help=False,
                          help="compare the paper's Appendix with the derived Q_v "
                               "[--json] [--strict]")


def run(rest):
    """Run ccdyn_derive.appendix.main on the options after the command's name."""
    try:
        from ccdyn_derive import appendix
    except ImportError as exc:
        print(f"ccdyn check-appendix needs SymPy (pip install 'ccdyn[derive]'): {exc}",
              file=sys.stderr)
        return 2
    return appendix.main(rest)
