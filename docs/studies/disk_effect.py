"""How much the slices' rotation (slice_inertia="disk") changes the paper's cases.

    python -m ccdyn_studies.disk_effect [--duration 2.0]

For each of the paper's three cases (ccdyn_gen/cases.py): the accelerations at t = 0 with
slice_inertia="none" (the paper's A5) and "disk", their relative difference per coordinate
and in norm, and the 2 s trajectories of both (the default compiled integrator) compared with
trajectory.relative_error (max over coordinates of max_t |q - q_none| / max_t |q_none|) and at
the final time.
"""
import argparse

import numpy as np

from ccdyn_gen.simulation.cases import PAPER_CASES, PAPER_DURATION, paper_case
from ccdyn_gen.simulation.trajectory import relative_error

CASES = ("free-fall", "in-plane", "out-of-plane")


def accelerations_at_start(name, **options):
    """(qdd_none, qdd_disk) at t = 0 of a paper case."""
    robot, q0, qd0, tau = paper_case(name, **options)
    disk = robot.with_options(slice_inertia="disk")
    return robot.forward_dynamics(q0, qd0, tau), disk.forward_dynamics(q0, qd0, tau)


def trajectories(name, duration=PAPER_DURATION, **options):
    """(trajectory_none, trajectory_disk) of a paper case."""
    robot, q0, qd0, tau = paper_case(name, **options)
    disk = robot.with_options(slice_inertia="disk")
    return (robot.simulate(q0, qd0, duration, actuation=tau, progress=False),
            disk.simulate(q0, qd0, duration, actuation=tau, progress=False))


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m ccdyn_studies.disk_effect",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=PAPER_DURATION)
    args = parser.parse_args(argv)
    names = ("theta1", "r1", "phi1", "theta2", "r2", "phi2")
    np.set_printoptions(precision=4, suppress=False, linewidth=110)
    for name in CASES:
        a0, a1 = accelerations_at_start(name)
        rel = np.abs(a1 - a0) / np.maximum(np.abs(a0), 1e-300)
        print(f"{name}: {PAPER_CASES[name]['description']}")
        print("  qdd(0), none:", a0)
        print("  qdd(0), disk:", a1)
        print("  relative change per coordinate:",
              ", ".join(f"{n} {100 * r:.2f}%" for n, r in zip(names, rel)))
        print(f"  |qdd_disk - qdd_none| / |qdd_none| = "
              f"{100 * np.linalg.norm(a1 - a0) / np.linalg.norm(a0):.2f}%")
        t0, t1 = trajectories(name, args.duration)
        err = relative_error(t1.t, t1.q, t0.t, t0.q)
        print(f"  {args.duration:g} s trajectories: relative_error(disk vs none) = {err:.3g}; "
              f"final q none {np.array2string(t0.q[-1], precision=4)}, "
              f"disk {np.array2string(t1.q[-1], precision=4)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
