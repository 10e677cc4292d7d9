"""The `ccdyn` command (also `python -m ccdyn_gen`)."""
import argparse
import difflib
import math
import sys

#: How long a run must take before `ccdyn simulate` shows its progress line (s).
PROGRESS_AFTER = 1.0
#: The longest `ccdyn simulate --duration` (s): its output, one sample per ms, is limited to
#: a million samples (simulate's MAX_DEFAULT_DURATION; core/validation.py, MAX_SAMPLES).
MAX_DURATION = 1000.0


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (`ccdyn simulate: error: ...`, exit status 2) and a
    suggestion for a mistyped --option (before the positional arguments can swallow it)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")

    def parse_known_args(self, args=None, namespace=None):
        self._check_long_options(sys.argv[1:] if args is None else list(args))
        return super().parse_known_args(args, namespace)

    def _check_long_options(self, args):
        options = sorted({name for action in self._actions for name in action.option_strings
                          if name.startswith("--")})
        commands = {name for action in self._actions
                    if isinstance(action, argparse._SubParsersAction) for name in action.choices}
        for token in args:
            if token == "--" or token in commands:
                return   # positional arguments, or a subcommand's options (its parser checks)
            if not token.startswith("--"):
                continue
            name = token.split("=", 1)[0]
            if any(option.startswith(name) for option in options):
                continue   # an option or an abbreviation of one (argparse resolves it)
            close = difflib.get_close_matches(name, options, n=1, cutoff=0.6)
            self.error(f"{name} is not an option"
                       + (f"; did you mean {close[0]}?" if close
                          else f" (`{self.prog} --help` lists them)"))


def _number(kind, minimum, inclusive, unit="", maximum=None):
    """An argparse type: a finite float (or int) >= minimum (> minimum when not inclusive)
    and, if given, <= maximum."""
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            value = None
        ok = value is not None and math.isfinite(value) and (
            value >= minimum if inclusive else value > minimum) and (
            maximum is None or value <= maximum)
        if not ok:
            bound = f">= {minimum:g}" if inclusive else f"> {minimum:g}"
            bound += f" and <= {maximum:g}" if maximum is not None else ""
            what = "an integer" if kind is int else "a finite number"
            raise argparse.ArgumentTypeError(f"must be {what} {bound}{unit}, got {text!r}")
        return value
    return parse


def _vector3(text):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected FX,FY,FZ (three finite numbers, N), got "
                                         f"{text!r}")
    return values


def _tensions(text):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected T1,T2,... (finite numbers, N, one per "
                                         f"tendon), got {text!r}")
    return values


def _simulate(args):
    from .simulate_case import run_case
    try:
        return run_case(args.case, backend=args.backend, duration=args.duration, out=args.out,
                        mass_model=args.mass_model, figures=not args.no_figures,
                        animation=args.animation, damping=args.damping,
                        coordinates=args.coordinates, damping_model=args.damping_model,
                        arcs=args.arcs, robot_file=args.robot, tip_mass=args.tip_mass,
                        tip_force=args.tip_force, slice_inertia=args.slice_inertia,
                        tension=args.tension,
                        progress=False if args.no_progress else PROGRESS_AFTER)
    except (ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"ccdyn simulate: error: {exc}", file=sys.stderr)
        return 2


def _latex(args):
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


def _check_appendix(rest):
    try:
        from ccdyn_derive import appendix
    except ImportError as exc:
        print(f"ccdyn check-appendix needs SymPy (pip install 'ccdyn[derive]'): {exc}",
              file=sys.stderr)
        return 2
    return appendix.main(rest)


def _bench(args):
    from ..bench.api import main as bench_main
    sections = [s for s in ("simulation", "derivatives") if s not in (args.skip or [])]
    return bench_main(segments=args.segments, repeat=args.repeat, quick=args.quick,
                      sections=sections, markdown=args.markdown)


def _build(args):
    """ccdyn build: everything ccdyn simulate compiles (the C library, the thin Python entry,
    the CVODE loop), built together or found in the cache; stale staging folders removed."""
    from ..backends.c import build
    labels = {"library": "C kernels", "fast": "thin Python entry", "cvode": "CVODE loop"}
    try:   # builds all that is missing; each is reported below
        build.ensure(["library"], verbose=args.verbose, clean=True)
    except build.BackendUnavailable:
        pass
    status = 0
    for name in build.ARTEFACTS:
        try:
            path = build.ensure([name], verbose=args.verbose)[name]
        except (build.BackendUnavailable, RuntimeError) as exc:
            message = str(exc).strip() or type(exc).__name__
            if name == "library":   # nothing compiled runs without it
                print(f"{labels[name]}: unavailable: {message}")
                status = 1
                continue
            fallback = "solve_ivp" if name == "cvode" else "the cffi calls"
            print(f"{labels[name]}: unavailable ({message.splitlines()[0]}); simulate uses "
                  f"{fallback}")
        else:
            print(f"{labels[name]}: {path}")
    return status


def _add_debug(p):
    p.add_argument("--debug", action="store_true",
                   help="on an error, show the Python traceback (default: the message only)")


def parser():
    p = _Parser(prog="ccdyn", description=(
        "Dynamics of constant-curvature continuum robots (Liu & Ben-Tzvi), derived with SymPy "
        "and generated as C and NumPy kernels."))
    sub = p.add_subparsers(dest="command")
    s = sub.add_parser("simulate", help="simulate one of the paper's cases (default: free-fall)",
                       description="Simulate one of the paper's cases and write out/RUN/: "
                                   "trajectory.npz, trajectory.csv and figures (RUN: the case "
                                   "followed by every option that differs from the "
                                   "defaults, the duration included; a rerun into the same "
                                   "RUN removes the files of it that it does not write "
                                   "again).")
    s.add_argument("case", nargs="?", default="free-fall",
                   choices=["free-fall", "in-plane", "out-of-plane", "straight-sag"],
                   metavar="CASE",
                   help="free-fall (default), in-plane, out-of-plane (the paper's cases) or "
                        "straight-sag (released straight; bending chart)")
    s.add_argument("--backend", default="c", choices=["c", "numpy"],
                   help="c (default: compiled kernels, CVODE) or numpy (no compiler; slower)")
    s.add_argument("--duration", type=_number(float, 0, False, " s", MAX_DURATION),
                   default=2.0, metavar="SECONDS",
                   help=f"simulated time in s (at most {MAX_DURATION:g}: one sample per ms; "
                        f"default 2)")
    s.add_argument("--out", default="out", metavar="DIR",
                   help="output directory (default ./out); the run goes into DIR/RUN/")
    s.add_argument("--mass-model", default=None, choices=["consistent", "paper"],
                   help="consistent (default: each segment keeps its mass M) or paper "
                        "(m = M/L, Eq. 5 as printed; for comparison only)")
    s.add_argument("--coordinates", default=None, choices=["paper", "bending"],
                   help="the robot's chart: paper (theta, r, phi) or bending (tx, ty, L) "
                        "(default: paper; bending for straight-sag and with --arcs > 1)")
    s.add_argument("--damping-model", default=None, choices=["paper", "isotropic"],
                   help="paper (damps the curvature's magnitude, Eq. 30; the default) or "
                        "isotropic (damps the curvature vector; the default with --arcs > 1)")
    s.add_argument("--arcs", type=_number(int, 1, True), default=None, metavar="K",
                   help="constant-curvature arcs per actuated section (integer >= 1, "
                        "default 1)")
    s.add_argument("--robot", metavar="FILE", default=None,
                   help="a TOML robot file (default: the paper's robot, which "
                        "ccdyn_gen/files/robots/paper.toml describes)")
    s.add_argument("--slice-inertia", default=None, choices=["none", "disk"],
                   help="slices' rotational inertia: none (the paper's A5; the default) or "
                        "disk (thin disks of the segment radius)")
    s.add_argument("--tip-mass", type=_number(float, 0, True, " kg"), default=None,
                   metavar="KG", help="a point payload at the tip in kg (default: none)")
    s.add_argument("--tip-force", type=_vector3, default=None, metavar="FX,FY,FZ",
                   help="a constant force at the tip in N, world frame (default: none)")
    s.add_argument("--tension", type=_tensions, default=None, metavar="T1,T2,...",
                   help="constant tendon tensions in N (>= 0, one per [[tendons]] table of "
                        "the --robot file; default: zero)")
    s.add_argument("--damping", type=_number(float, 0, True), default=None, metavar="C",
                   help="override every section's damping c (N m^3 s, >= 0; default: the "
                        "robot's, 0.05 for the paper's; 0: undamped, the summary then prints "
                        "the energy error)")
    s.add_argument("--no-figures", action="store_true",
                   help="write the trajectory only (default: also curvature.png, "
                        "curvature_phi.png, timelapse.png, energy.png)")
    s.add_argument("--animation", action="store_true",
                   help="also write animation.gif (needs pillow; after the summary, 4x slower "
                        "than real time at 25 frames/s, about 200 frames for 2 s)")
    s.add_argument("--no-progress", action="store_true",
                   help=f"no progress lines on stderr (default: shown for runs longer than "
                        f"{PROGRESS_AFTER:g} s and for the animation)")
    s.add_argument("--debug", action="store_true",
                   help="on an error, show the Python traceback (default: the message only)")
    s.set_defaults(func=_simulate)
    la = sub.add_parser("latex", help="print the LaTeX of a derived term")
    la.add_argument("name", nargs="?", help='e.g. Q_v, "Q_v[4,2]", G, Q_vv, h_v, tau_ext, J_act')
    la.add_argument("--list", action="store_true", help="list the names")
    la.add_argument("-v", "--verbose", action="store_true", help="also print what it is")
    _add_debug(la)
    la.set_defaults(func=_latex)
    sub.add_parser("check-appendix", add_help=False,
                   help="compare the paper's Appendix with the derived Q_v [--json] [--strict]")
    b = sub.add_parser("bench", help="benchmarks (C from C, C via Python, NumPy, quadrature)")
    b.add_argument("--segments", type=_number(int, 1, True), nargs="+", default=None,
                   metavar="N", help="robot sizes in segments (integers >= 1, default 1 2 4 8; "
                                     "with --quick 1 2)")
    b.add_argument("--repeat", type=_number(int, 1, True), default=2000, metavar="CALLS",
                   help="calls per measurement (integer >= 1, default 2000)")
    b.add_argument("--quick", action="store_true",
                   help="a smoke test of about a minute: few calls, sizes 1 and 2, short "
                        "simulations, unoptimized C harnesses (rough figures)")
    b.add_argument("--skip", nargs="+", choices=["simulation", "derivatives"],
                   help="leave these sections out")
    b.add_argument("--markdown", metavar="PATH", default=None,
                   help="also write the tables to PATH as a markdown page (docs/speed.md)")
    _add_debug(b)
    b.set_defaults(func=_bench)
    from .identify import add_parser as add_identify
    add_identify(sub, _number)
    bu = sub.add_parser("build", help="compile (or find in the cache) everything simulate "
                        "needs: the C library, the thin Python entry and the CVODE loop")
    bu.add_argument("-v", "--verbose", action="store_true", help="show the compiler's output")
    _add_debug(bu)
    bu.set_defaults(func=_build)
    return p


#: the exceptions whose message says it all (anything else also names its type)
_USER_ERRORS = (ValueError, TypeError, OSError, FloatingPointError)


def error_line(exc):
    """One line for an exception: its message with the lines joined, and its type unless it
    is an input error or an overflow (ValueError, TypeError, OSError, FloatingPointError)."""
    message = " ".join(str(exc).split()) or type(exc).__name__
    if not isinstance(exc, _USER_ERRORS):
        message = f"{type(exc).__name__}: {message} (--debug shows the traceback)"
    return message


def main(argv=None):
    """Run the command `argv` (default sys.argv[1:]) and return its exit status. An error is
    one line `ccdyn COMMAND: error: ...` on stderr and status 2 (with --debug: the
    traceback); argparse's errors exit with status 2 the same way."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "check-appendix":
        return _check_appendix(argv[1:])
    args = parser().parse_args(argv)
    if not getattr(args, "func", None):
        parser().print_help()
        return 0
    try:
        return args.func(args) or 0
    except Exception as exc:   # noqa: BLE001 (KeyboardInterrupt and SystemExit pass)
        if isinstance(exc, BrokenPipeError) or getattr(args, "debug", False):
            raise   # BrokenPipeError: entry_point ends quietly (`ccdyn latex --list | head`)
            raise
        print(f"ccdyn {args.command}: error: {error_line(exc)}", file=sys.stderr)
        return 2


def entry_point():
    try:
        sys.exit(main())
    except BrokenPipeError:  # e.g. `ccdyn latex --list | head`
        sys.stderr.close()
        sys.exit(0)
