"""`ccdyn build`: compile (or find in the cache) everything `ccdyn simulate` needs."""
from .common import add_debug


def add_parser(sub):
    p = sub.add_parser("build", help="compile (or find in the cache) everything simulate "
                       "needs: the C library, the thin Python entry and the CVODE loop")
    p.add_argument("-v", "--verbose", action="store_true", help="show the compiler's output")
    p.add_argument("--prune", action="store_true",
                   help="then remove the cache's builds that these sources do not use "
                        "(earlier versions', other checkouts'; they rebuild on next use)")
    add_debug(p)
    p.set_defaults(func=run)
    return p


def run(args):
    """ccdyn build: everything ccdyn simulate compiles (the C library, the thin Python entry,
    the CVODE loop), built together or found in the cache; stale staging folders removed;
    --prune: then the builds these sources do not use."""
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
    if args.prune:
        removed = build.prune()
        freed = sum(size for _, size in removed)
        print(f"pruned {len(removed)} earlier build folder{'s' if len(removed) != 1 else ''} "
              f"from {build.cache_dir()} ({freed / 1e6:.1f} MB)")
    return status
