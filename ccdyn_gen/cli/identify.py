"""`ccdyn identify DATA.npz --robot FILE --parameters ...`: fit a robot file's parameters to a
recorded motion and write the fitted robot file and the report (docs/identification.md)."""
import json
import sys
import warnings
from pathlib import Path

import numpy as np

from ..files.options import number
from .common import add_debug

#: the arrays DATA.npz may hold (a Trajectory.save file has t, q and tau)
DATA_KEYS = dict(t="sample times (K,), uniformly spaced, s",
                 q="the recorded coordinates (K, 3N), in the robot file's chart",
                 tau="optional: the actuator forces, (K, 3S) per sample or (3S,) constant",
                 tip_wrench="optional: the tip wrench, (K, 6) or (6,), world frame",
                 qd0="optional: the initial velocity (3N,), held fixed (else fitted)")


def add_parser(sub):
    from ..identification.parameters import PARAMETERS
    p = sub.add_parser(
        "identify", help="fit stiffness, damping, mass to a recorded motion",
        description="Fit parameters of a robot file to a recorded motion (DATA.npz with "
                    + "; ".join(f"{k}: {v}" for k, v in DATA_KEYS.items())
                    + ") and write DIR/robot.toml (the fitted robot), DIR/report.txt and "
                      "DIR/identification.json.")
    p.add_argument("data", metavar="DATA.npz", help="the recorded motion")
    p.add_argument("--robot", metavar="FILE", default=None,
                   help="the TOML robot file whose values start the fit (default: the "
                        "paper's robot)")
    p.add_argument("--parameters", default="bending_stiffness,damping", metavar="NAMES",
                   help="comma-separated, from " + ", ".join(PARAMETERS)
                        + " (default bending_stiffness,damping); one value per section")
    p.add_argument("--shared", default="", metavar="NAMES",
                   help="comma-separated names fitted as one value for every section")
    p.add_argument("--method", default="output", choices=["output", "equation"],
                   help="output (default: equation error, then output error) or equation "
                        "(equation error only: fast, biased by noise)")
    p.add_argument("--smoothing", type=number(float, 0, False, " s"), default=None,
                   metavar="S", help="the equation error's smoothing window in s "
                                     "(default 0.04)")
    p.add_argument("--noise", type=number(float, 0, False), default=None, metavar="SIGMA",
                   help="the std of q's measurement noise (default: estimated)")
    p.add_argument("--at-rest", action="store_true",
                   help="the motion starts at rest (qd0 = 0 held; default: qd0 is fitted)")
    p.add_argument("--out", default="out/identify", metavar="DIR",
                   help="output directory (default ./out/identify)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress lines on stderr (default: one per output-error "
                        "iteration, with the residual and the time elapsed)")
    add_debug(p)
    p.set_defaults(func=run)
    return p


def _names(text):
    return tuple(name.strip() for name in text.split(",") if name.strip())


def _load(path):
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot be read as .npz ({exc})") from None
    for key in ("t", "q"):
        if key not in arrays:
            raise ValueError(f"{path}: no array {key!r} ({key}: {DATA_KEYS[key]})")
    return arrays


def run(args):
    from ..identification import identify
    from ..model.robot import Robot
    try:
        data = _load(args.data)
        robot = Robot.from_file(args.robot) if args.robot else Robot.paper()
        qd0 = data.get("qd0")
        if args.at_rest:
            qd0 = np.zeros(robot.n_dof)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fit = identify(robot, data["t"], data["q"], actuation=data.get("tau"),
                           parameters=_names(args.parameters), shared=_names(args.shared),
                           tip_wrench=data.get("tip_wrench"), method=args.method, qd0=qd0,
                           smoothing=args.smoothing, noise=args.noise,
                           progress=not args.no_progress)
        for message in dict.fromkeys(str(w.message) for w in caught):   # once each, one line
            print(f"ccdyn identify: warning: {' '.join(message.split())}", file=sys.stderr)
    except (ValueError, TypeError, OSError, NotImplementedError) as exc:
        if args.debug:
            raise
        print(f"ccdyn identify: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fit.robot.to_file(out / "robot.toml")
    report = fit.report()
    (out / "report.txt").write_text(report + "\n")
    (out / "identification.json").write_text(json.dumps(fit.to_dict(), indent=1) + "\n")
    print(report)
    print(f"\nwrote {out / 'robot.toml'}, {out / 'report.txt'}, {out / 'identification.json'}")
    return 0
