"""Benchmarks of the analytic derivatives, side by side in one run.

For the inverse dynamics (d tau_load / d(q, qd, qdd), with H) and the forward dynamics
(d qdd / d(q, qd, tau)), at each N, microseconds per call (medians of rounds in which the
columns alternate, so a drift of the shared machine's speed hits every column alike):

  C level         the dynamics and their derivatives called from C in a loop
                  (derivatives_harness.c, thread CPU time, so that the other users of
                  a shared machine do not count); ratio = derivatives / dynamics, the median
                  of the per-round ratios (for the
                  inverse dynamics ccdyn_inverse_dynamics, tau_act = J_act^-T tau_load;
                  "ratio to tau_load": to ccdyn_generalized_forces, the function whose
                  derivatives these are, without the actuator solve)
  through Python  robot.generalized_forces / forward_dynamics and the analytic
                  robot.inverse_dynamics_derivatives / forward_dynamics_derivatives (C backend,
                  one state per call, input checks included); ratio = derivatives / dynamics
  central FD      the same matrices by central differences over the public API, one state per
                  call (2 x 2n, or 2 x 3n, calls; plus H for the inverse dynamics), and batched
                  (one call on all the perturbed states); speed-up = FD (one state per call) /
                  analytic, as the median of per-round ratios
  FD error        the central differences' largest column-relative error against the analytic
                  matrices (step eps^(1/3) times each coordinate's scale), which the tests verify
                  against 6th-order differences to 1e-7 (they agree much better, see the tests)

Baseline (a second table): Pinocchio's analytical derivatives (computeABADerivatives,
computeRNEADerivatives; bench/pinocchio_chain.py) on rigid chains of the robot's 3 N
coordinates, timed through Python in the same alternating rounds as ccdyn's own calls through
Python; skipped with a note when pinocchio is not installed (optional extra ``pinocchio``).

``main()`` prints the tables (docs/speed.md has one run of them);
``python -m ccdyn_gen.bench.derivatives [--bending] [--segments 8,16]`` at other N.
"""
import sys
from pathlib import Path

import numpy as np

from . import pinocchio_chain
from .harness import run_harness, state   # state: the benchmark state of bench.py
from ..model.robot import Robot

HARNESS = Path(__file__).with_name("derivatives_harness.c")
FUNCTIONS = ("inverse_dynamics", "forward_dynamics")
#: alternating rounds per measurement with quick=True (`ccdyn bench --quick`)
QUICK_ROUNDS = 5


def c_from_c(segments, calls, rounds=15, chart=0):
    """{N: {name: us}} from the C harness (None without a compiler)."""
    results = run_harness(HARNESS, [[N, calls, rounds, chart] for N in segments],
                          "C-level columns")
    return None if results is None else dict(zip(segments, results))


def coordinate_scales(robot, q):
    N = robot.n_segments
    if robot.coordinates == "paper":
        return np.ravel([[min(q[3 * i], 1.0), q[3 * i + 1], 1.0] for i in range(N)])
    return np.ravel([[1.0, 1.0, q[3 * i + 2]] for i in range(N)])


def central_differences(f, x, h, batched=False):
    """d f / d x by central differences: one state per call, or one batched call."""
    n = x.size
    E = np.eye(n) * h[:, None]
    if batched:
        F = f(np.concatenate([x + E, x - E]))
        return ((F[:n] - F[n:]) / (2 * h[:, None])).T
    return np.stack([(f(x + E[k]) - f(x - E[k])) / (2 * h[k]) for k in range(n)], axis=-1)


def fd_inverse_dynamics(robot, q, qd, qdd, batched=False):
    """(dtau/dq, dtau/dqd, H) by central differences over the public API."""
    eps3 = np.finfo(float).eps ** (1 / 3)
    hq, hqd = eps3 * coordinate_scales(robot, q), np.full(q.size, eps3)
    gf = robot.generalized_forces
    return (central_differences(lambda X: gf(X, qd, qdd), q, hq, batched),
            central_differences(lambda X: gf(q, X, qdd), qd, hqd, batched),
            robot.mass_matrix(q))


def fd_forward_dynamics(robot, q, qd, tau, batched=False):
    eps3 = np.finfo(float).eps ** (1 / 3)
    hq, hqd = eps3 * coordinate_scales(robot, q), np.full(q.size, eps3)
    fd = robot.forward_dynamics
    return (central_differences(lambda X: fd(X, qd, tau), q, hq, batched),
            central_differences(lambda X: fd(q, X, tau), qd, hqd, batched),
            central_differences(lambda X: fd(q, qd, X), tau, 1e3 * hqd, batched))


def column_error(approx, exact):
    """Largest column-relative error over the matrices of a derivative tuple."""
    worst = 0.0
    for a, b in zip(approx, exact):
        scale = np.maximum(np.abs(b).max(axis=0), 1e-300)
        worst = max(worst, float((np.abs(a - b).max(axis=0) / scale).max()))
    return worst


def _interleaved(fns, calls, rounds=15):
    """Microseconds per call of each fn (CPU time of the calling thread, like the C
    harness), timed in alternating rounds: (..., rounds) arrays."""
    import time
    for fn in fns:
        fn()
    samples = [[] for _ in fns]
    for _ in range(rounds):
        for k, (fn, count) in enumerate(zip(fns, calls)):
            t0 = time.thread_time()
            for _ in range(count):
                fn()
            samples[k].append((time.thread_time() - t0) / count * 1e6)
    return [np.array(s) for s in samples]


def measure(segments=(1, 2, 4), repeat=2000, coordinates="paper", rounds=15):
    rows = []
    harness = c_from_c(segments, repeat, rounds, chart=0 if coordinates == "paper" else 1)
    nan = float("nan")
    for N in segments:
        robot = Robot.paper(N, backend="c", coordinates=coordinates)
        q, qd, x = state(robot)
        if robot.backend != "c":
            raise RuntimeError("the C backend is not available")
        cases = {
            "inverse_dynamics": (
                lambda: robot.generalized_forces(q, qd, x),
                lambda: robot.inverse_dynamics_derivatives(q, qd, x),
                lambda: fd_inverse_dynamics(robot, q, qd, x),
                lambda: fd_inverse_dynamics(robot, q, qd, x, batched=True)),
            "forward_dynamics": (
                lambda: robot.forward_dynamics(q, qd, x),
                lambda: robot.forward_dynamics_derivatives(q, qd, x),
                lambda: fd_forward_dynamics(robot, q, qd, x),
                lambda: fd_forward_dynamics(robot, q, qd, x, batched=True)),
        }
        slow = max(20, repeat // (20 * N))
        for name, (dyn, deriv, fd_loop, fd_batch) in cases.items():
            t = _interleaved([dyn, deriv, fd_loop, fd_batch], [repeat, repeat, slow, slow],
                             rounds)
            exact = deriv()
            c = harness[N] if harness else None
            c_dyn = c[name] if c else nan
            c_der = c[name + "_derivatives"] if c else nan
            ratio = (lambda dyn: c[f"ratio:{name}_derivatives/{dyn}"] if c else nan)
            rows.append({
                "N": N, "function": name,
                "c_dynamics": c_dyn, "c_derivatives": c_der, "c_ratio": ratio(name),
                "c_ratio_gf": (ratio("generalized_forces") if name == "inverse_dynamics"
                               else nan),
                "py_dynamics": float(np.median(t[0])), "py_derivatives": float(np.median(t[1])),
                "py_ratio": float(np.median(t[1] / t[0])),
                "fd_loop": float(np.median(t[2])), "fd_batched": float(np.median(t[3])),
                "speedup": float(np.median(t[2] / t[1])),
                "speedup_batched": float(np.median(t[3] / t[1])),
                "fd_error": column_error(fd_loop(), exact),
            })
    return rows


def measure_baseline(segments=(1, 2, 4), repeat=2000, coordinates="paper", rounds=15):
    """Rows of ccdyn (through Python) beside Pinocchio's chains (pinocchio_chain.KINDS) of the
    same number of coordinates, each function's six callables timed in alternating rounds;
    None without pinocchio."""
    if pinocchio_chain.have_pinocchio() is not None:
        return None
    rows = []
    for N in segments:
        robot = Robot.paper(N, backend="c", coordinates=coordinates)
        q, qd, x = state(robot)
        ours = {"inverse_dynamics": (lambda: robot.generalized_forces(q, qd, x),
                                     lambda: robot.inverse_dynamics_derivatives(q, qd, x)),
                "forward_dynamics": (lambda: robot.forward_dynamics(q, qd, x),
                                     lambda: robot.forward_dynamics_derivatives(q, qd, x))}
        theirs = {kind: pinocchio_chain.cases(N, kind) for kind in pinocchio_chain.KINDS}
        for name in FUNCTIONS:
            models = [(f"ccdyn, {coordinates} chart", ours[name])]
            for kind, (fns, nv) in theirs.items():
                assert nv == robot.n_dof
                models.append((f"Pinocchio, rigid {kind} chain", fns[name]))
            fns = [f for _, pair in models for f in pair]
            t = _interleaved(fns, [repeat] * len(fns), rounds)
            for k, (model, _) in enumerate(models):
                dyn, der = t[2 * k], t[2 * k + 1]
                rows.append({"N": N, "n_dof": robot.n_dof, "function": name, "model": model,
                             "dynamics": float(np.median(dyn)),
                             "derivatives": float(np.median(der)),
                             "ratio": float(np.median(der / dyn)),
                             "to_ccdyn": float(np.median(der / t[1]))})
    return rows


BASELINE_COLUMNS = [("N", "N"), ("n_dof", "coordinates"), ("function", "function"),
                    ("model", "model"), ("dynamics", "dynamics (us)"),
                    ("derivatives", "derivatives (us)"), ("ratio", "ratio"),
                    ("to_ccdyn", "derivatives / ccdyn's")]

COLUMNS = [("N", "N"), ("function", "function"), ("c_dynamics", "C: dynamics"),
           ("c_derivatives", "C: derivatives"), ("c_ratio", "ratio"),
           ("c_ratio_gf", "ratio to tau_load"),
           ("py_dynamics", "Python: dynamics"), ("py_derivatives", "Python: derivatives"),
           ("py_ratio", "ratio"), ("fd_loop", "central FD"), ("fd_batched", "central FD, batched"),
           ("speedup", "speed-up"), ("speedup_batched", "speed-up (batched FD)"),
           ("fd_error", "FD error")]


def table(rows, columns=COLUMNS):
    lines = ["| " + " | ".join(label for _, label in columns) + " |",
             "|" + "---|" * len(columns)]
    for r in rows:
        cells = []
        for key, _ in columns:
            v = r[key]
            if isinstance(v, str) or key in ("N", "n_dof"):
                cells.append(str(v))
            elif np.isnan(v):
                cells.append("-")
            elif key in ("c_ratio", "c_ratio_gf", "py_ratio", "speedup", "speedup_batched",
                         "ratio", "to_ccdyn"):
                cells.append(f"{v:.1f}x")
            elif key == "fd_error":
                cells.append(f"{v:.1e}")
            else:
                cells.append(f"{v:.3g}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(segments=(1, 2, 4), repeat=2000, quick=False, coordinates="paper", file=None):
    file = sys.stdout if file is None else file
    rounds = QUICK_ROUNDS if quick else 15
    if quick:
        repeat = 50
    print(f"microseconds per call ({coordinates} chart; medians of {rounds} alternating "
          "rounds); "
          "ratio = derivatives / the dynamics they differentiate; speed-up = central finite "
          "differences over the public API / analytic derivatives (median of per-round ratios)",
          file=file)
    rows = measure(segments, repeat, coordinates, rounds)
    print(file=file)
    print(table(rows), file=file)
    print(file=file)
    missing = pinocchio_chain.have_pinocchio()
    if missing:
        print(f"Baseline skipped: {missing}", file=file)
        return 0
    print("Baseline: Pinocchio's analytical derivatives (computeRNEADerivatives, "
          "computeABADerivatives) on rigid chains of the same number of coordinates "
          "(bench/pinocchio_chain.py), beside ccdyn's, all through Python, in alternating "
          f"rounds (medians of {rounds}); ratio = derivatives / dynamics (rnea, aba; ccdyn's "
          "generalized_forces, forward_dynamics); the last column: the derivatives' time / "
          "ccdyn's", file=file)
    print(file=file)
    print(table(measure_baseline(segments, repeat, coordinates, rounds), BASELINE_COLUMNS),
          file=file)
    return 0


def segments_option(argv, default=(1, 2, 4)):
    """The N of `--segments 8,16` in argv (default: the bench's), each a positive integer."""
    if "--segments" not in argv:
        return default
    k = argv.index("--segments")
    try:
        values = tuple(int(v) for v in argv[k + 1].split(","))
    except (IndexError, ValueError):
        raise SystemExit("--segments: give the numbers of segments as N[,N...], e.g. 8,16")
    if not values or min(values) < 1:
        raise SystemExit("--segments: every N must be a positive integer")
    return values


if __name__ == "__main__":
    sys.exit(main(segments=segments_option(sys.argv), quick="--quick" in sys.argv,
                  coordinates="bending" if "--bending" in sys.argv else "paper"))
