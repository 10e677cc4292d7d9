"""The build for this machine's CPU (CCDYN_NATIVE=1: -march=native without fused
multiply-adds, x86-64) against the default baseline build (CCDYN_NATIVE=0), side by side:

    python -m ccdyn_gen.bench.native [--rounds R]

Each round runs both builds, one after the other in fresh processes (alternating, so a drift
of the machine's speed hits both alike), and times, in each: the 8-arc release with rotating
slices of `ccdyn bench --only comparison` (light damping, 1 s, wall time, median of 5 runs),
and the forward dynamics and their derivatives at N = 4 and 16 from C (the derivatives'
harness, thread CPU time). Prints the medians over the rounds, and whether the two builds
give the same numbers bit for bit (the release's trajectory, the dynamics and their
derivatives at a bent state; elsewhere they may differ in the last bit, README). The first round compiles each build once if it is missing.
"""
import json
import os
import subprocess
import sys

import numpy as np

CHILD = r"""
import hashlib, json, time, numpy as np
from ccdyn_gen.bench import comparison as C, derivatives as D
tips, _ = C.reference()
t_ref, ref = tips["light"]
robot = C.ccdyn_robot(8, C.DAMPINGS["light"], "disk")
u0 = robot.state_from_curvature(0.0, 0.0)   # straight, rest lengths
robot.simulate(u0, None, 2e-3, progress=False)
walls = []
for _ in range(5):
    start = time.perf_counter()
    traj = robot.simulate(u0, None, 1.0, t_eval=t_ref, progress=False)
    walls.append(time.perf_counter() - start)
rng = np.random.default_rng(0)
q = u0.copy()
q[0::3] += 0.3 * rng.normal(size=q[0::3].size)
q[1::3] += 0.3 * rng.normal(size=q[1::3].size)
qd = rng.normal(size=q.size)
values = [traj.q, robot.forward_dynamics(q, qd, np.zeros(6)),
          *robot.forward_dynamics_derivatives(q, qd, np.zeros(6))]
harness = D.c_from_c((4, 16), 300, rounds=9, chart=1)
out = dict(release_ms=1e3 * float(np.median(walls)),
           digest=hashlib.sha256(b"".join(np.ascontiguousarray(v).tobytes()
                                          for v in values)).hexdigest())
for N, r in harness.items():
    out[f"fd_{N}"] = r["forward_dynamics"]
    out[f"fdd_{N}"] = r["forward_dynamics_derivatives"]
print(json.dumps(out))
"""

ROWS = (("release_ms", "8-arc release with rotating slices, light damping, 1 s (ms, wall)"),
        ("fd_4", "forward dynamics, N = 4 (us)"), ("fd_16", "forward dynamics, N = 16 (us)"),
        ("fdd_4", "their derivatives, N = 4 (us)"), ("fdd_16", "their derivatives, N = 16 (us)"))


def run(native):
    env = {**os.environ, "CCDYN_NATIVE": "1" if native else "0"}
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                         env=env, timeout=1800)
    if out.returncode != 0:
        raise RuntimeError(out.stderr)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(rounds=4, file=sys.stdout):
    results = {True: [], False: []}
    for _ in range(rounds):
        for native in (False, True):
            results[native].append(run(native))
    print(f"the build for this CPU (-march=native -ffp-contract=off) against the baseline "
          f"x86-64 build (CCDYN_NATIVE=0), medians of {rounds} alternating rounds\n", file=file)
    print("| quantity | baseline | native | native / baseline |", file=file)
    print("|---|---:|---:|---:|", file=file)
    for key, label in ROWS:
        base = float(np.median([r[key] for r in results[False]]))
        native = float(np.median([r[key] for r in results[True]]))
        print(f"| {label} | {base:.3g} | {native:.3g} | {native / base:.2f} |", file=file)
    digests = {r["digest"] for rs in results.values() for r in rs}
    print(f"\nthe same numbers bit for bit (trajectory, dynamics, derivatives): "
          f"{'yes' if len(digests) == 1 else 'no'}", file=file)
    return 0


def rounds_option(argv, default=4):
    """R of `--rounds R` in argv (default 4), a positive integer."""
    if "--rounds" not in argv:
        return default
    k = argv.index("--rounds")
    try:
        rounds = int(argv[k + 1])
    except (IndexError, ValueError):
        raise SystemExit("--rounds: give the number of alternating rounds, e.g. --rounds 4")
    if rounds < 1:
        raise SystemExit(f"--rounds: must be a positive integer (got {rounds})")
    return rounds


if __name__ == "__main__":
    sys.exit(main(rounds_option(sys.argv)))
