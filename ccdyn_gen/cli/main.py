"""The `ccdyn` command (also `python -m ccdyn_gen`)."""
import argparse
import sys


def _simulate(args):
    from .simulate_case import run_case
    return run_case(args.case, backend=args.backend, duration=args.duration, out=args.out,
                    mass_model=args.mass_model, figures=not args.no_figures,
                    animation=args.animation, damping=args.damping,
                    coordinates=args.coordinates, damping_model=args.damping_model,
                    arcs=args.arcs, robot_file=args.robot, tip_mass=args.tip_mass,
                    tip_force=args.tip_force, slice_inertia=args.slice_inertia)


def _vector3(text):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected FX,FY,FZ (three numbers), got {text!r}")
    return values


def _latex(args):
    from ..model.latex import latex, latex_names
    if args.list or not args.name:
        print("\n".join(latex_names()))
        return 0
    try:
        term = latex(args.name)
    except KeyError as exc:
        print(f"ccdyn latex: {exc.args[0]}", file=sys.stderr)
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
    from ..backends.c.build import build_c_extension, build_fast_extension
    name, path = build_c_extension(verbose=args.verbose)
    print(f"C kernels: {path}")
    print(f"thin Python entry: {build_fast_extension()}")
    return 0


def parser():
    p = argparse.ArgumentParser(prog="ccdyn", description=(
        "Dynamics of constant-curvature continuum robots (Liu & Ben-Tzvi), derived with SymPy "
        "and generated as C and NumPy kernels."))
    sub = p.add_subparsers(dest="command")
    s = sub.add_parser("simulate", help="simulate one of the paper's cases (default: free-fall)")
    s.add_argument("case", nargs="?", default="free-fall",
                   choices=["free-fall", "in-plane", "out-of-plane", "straight-sag"])
    s.add_argument("--backend", default="c", choices=["c", "numpy"])
    s.add_argument("--duration", type=float, default=2.0, help="seconds (default 2)")
    s.add_argument("--out", default="out", help="output directory (default ./out)")
    s.add_argument("--mass-model", default="consistent", choices=["consistent", "paper"])
    s.add_argument("--coordinates", default="paper", choices=["paper", "bending"],
                   help="the robot's chart (simulate integrates in the bending chart either way)")
    s.add_argument("--damping-model", default="paper", choices=["paper", "isotropic"])
    s.add_argument("--arcs", type=int, default=1, metavar="K",
                   help="constant-curvature arcs per actuated section (default 1)")
    s.add_argument("--robot", metavar="FILE", default=None,
                   help="a TOML robot file instead of the paper's robot (see "
                        "ccdyn_gen/robots/paper.toml)")
    s.add_argument("--slice-inertia", default=None, choices=["none", "disk"],
                   help="slices' rotational inertia: none (the paper's A5; the default) or "
                        "disk (thin disks of the segment radius)")
    s.add_argument("--tip-mass", type=float, default=None, metavar="KG",
                   help="a point payload at the tip")
    s.add_argument("--tip-force", type=_vector3, default=None, metavar="FX,FY,FZ",
                   help="a constant force at the tip, world frame (N)")
    s.add_argument("--no-figures", action="store_true", help="write the trajectory only")
    s.add_argument("--animation", action="store_true", help="also write an animation (GIF)")
    s.add_argument("--damping", type=float, default=None, metavar="C",
                   help="override every segment's damping c (0: undamped; the summary then "
                        "prints the energy error)")
    s.set_defaults(func=_simulate)
    la = sub.add_parser("latex", help="print the LaTeX of a derived term")
    la.add_argument("name", nargs="?", help='e.g. Q_v, "Q_v[4,2]", G, Q_vv, h_v, tau_ext, J_act')
    la.add_argument("--list", action="store_true", help="list the names")
    la.add_argument("-v", "--verbose", action="store_true", help="also print what it is")
    la.set_defaults(func=_latex)
    sub.add_parser("check-appendix", add_help=False,
                   help="compare the paper's Appendix with the derived Q_v [--json] [--strict]")
    b = sub.add_parser("bench", help="benchmarks (C from C, C via Python, NumPy, quadrature)")
    b.add_argument("--segments", type=int, nargs="+", default=[1, 2, 4, 8])
    b.add_argument("--repeat", type=int, default=2000, help="calls per measurement")
    b.add_argument("--quick", action="store_true", help="fewer calls (for a smoke test)")
    b.add_argument("--skip", nargs="+", choices=["simulation", "derivatives"],
                   help="leave these sections out")
    b.add_argument("--markdown", metavar="PATH", default=None,
                   help="also write the tables to PATH as a markdown page (docs/speed.md)")
    b.set_defaults(func=_bench)
    bu = sub.add_parser("build", help="compile (or find in the cache) the C kernels")
    bu.add_argument("-v", "--verbose", action="store_true")
    bu.set_defaults(func=_build)
    return p


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "check-appendix":
        return _check_appendix(argv[1:])
    args = parser().parse_args(argv)
    if not getattr(args, "func", None):
        parser().print_help()
        return 0
    return args.func(args) or 0


def entry_point():
    try:
        sys.exit(main())
    except BrokenPipeError:  # e.g. `ccdyn latex --list | head`
        sys.stderr.close()
        sys.exit(0)
