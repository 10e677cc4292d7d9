"""What a motion in a plane saves, measured (docs/simulation.md, "Motion in a plane").

    python -m ccdyn_studies.in_plane            # the table of docs/simulation.md
    python -m ccdyn_studies.in_plane --quick    # one release, one run each

The release of `ccdyn bench --only comparison` (two sections of k arcs, bending chart,
isotropic damping, straight and horizontal at rest, 1 s, the tip every 5 ms) moves in the
y-z plane under the paper's gravity (-y), and the x-z plane under gravity along -x: there the
C recursion takes the in-plane twins of its kernels and the ESDIRK solves Newton's systems on
the coordinates in the plane (docs/model.md, "Motion in a plane"). The same release with the
first arc's out-of-plane bending component 1e-60 rad off the plane (OFF) takes the
general kernels and all coordinates throughout, in the same build and process, and lands
on the same trajectory to rounding. Each row: both runs alternating (the median wall
time of `repeat` runs each), their ratio, the largest distance between their tips (mm) and
the size of the ESDIRK's Newton systems in each (stats["newton_coordinates"], of 6k
coordinates).
"""
import argparse
import sys
import time

import numpy as np

from ccdyn_gen.bench import comparison
from ccdyn_gen.model.robot import PAPER_GRAVITY
from ccdyn_gen.simulation.simulate import stiff_tolerances

#: (arcs per section, slice inertia, damping name, setting name of comparison.SETTINGS, plane)
ROWS = [(k, si, d, s, "yz") for d in ("light", "table1") for k in (4, 6, 8, 16)
        for si in ("disk", "none") for s in ("esdirk4, rtol 3e-4", "defaults")]
ROWS += [(8, "disk", "light", "esdirk4, rtol 3e-4", "xz"), (8, "disk", "light", "defaults", "xz")]
QUICK = [(2, "disk", "light", "defaults", "yz")]
GRAVITY = {"yz": tuple(PAPER_GRAVITY), "xz": (PAPER_GRAVITY[1], 0.0, 0.0)}
#: the first arc's bending off the plane (rad): small enough to leave the trajectory the same
#: to rounding, large enough that the kernels' products of it (up to its fifth power) stay
#: normal numbers. A denormal such as 5e-324 would also take the general kernels, but x86
#: computes on denormals in microcode: its runs took a third longer again (182 against 136 ms)
OFF = 1e-60


def _run(robot, u0, options, t):
    start = time.perf_counter()
    traj = robot.simulate(u0, None, float(t[-1]), t_eval=t, progress=False, **options)
    return time.perf_counter() - start, traj


def measure(rows=ROWS, repeat=7, duration=1.0):
    """One dict per row: its settings, ms in and off the plane, their ratio, the tips'
    largest distance (mm) and the Newton systems' sizes."""
    t = np.linspace(0.0, duration, int(round(duration / 5e-3)) + 1)
    out = []
    for arcs, slice_inertia, damping, setting, plane in rows:
        robot = comparison.ccdyn_robot(arcs, comparison.DAMPINGS[damping], slice_inertia)
        robot = robot.with_options(gravity=GRAVITY[plane])
        options = comparison.setting_options(robot, setting)
        u0 = robot.state_from_curvature(0.0, 0.0)
        off = u0.copy()
        off[0 if plane == "yz" else 1] = OFF   # the first arc's out-of-plane component
        _run(robot, u0, options, t[:2])   # warm-up: built and loaded
        walls = {"in": [], "off": []}
        runs = {}
        for _ in range(repeat):
            for name, state in (("in", u0), ("off", off)):
                wall, runs[name] = _run(robot, state, options, t)
                walls[name].append(wall)
        for traj in runs.values():
            if traj.status != 0:
                raise FloatingPointError(f"{arcs} arcs, {setting}: {traj.message}")
        tips = [robot.tip_position(runs[name].q) for name in ("in", "off")]
        ms = {name: 1e3 * float(np.median(w)) for name, w in walls.items()}
        out.append(dict(arcs=arcs, slice_inertia=slice_inertia, damping=damping,
                        setting=setting, plane=plane, ms_in=ms["in"], ms_off=ms["off"],
                        ratio=ms["off"] / ms["in"],
                        tip_mm=1e3 * float(np.max(np.linalg.norm(tips[0] - tips[1], axis=1))),
                        newton_in=runs["in"].stats["newton_coordinates"],
                        newton_off=runs["off"].stats["newton_coordinates"]))
    return out


def print_table(rows, file=sys.stdout):
    print("| plane | damping | arcs | slices | setting | in the plane: ms | off it: ms | ratio "
          "| tips apart (mm) | Newton's coordinates, in / off |", file=file)
    print("| --- | --- | ---: | --- | --- | ---: | ---: | ---: | ---: | --- |", file=file)
    for r in rows:
        print(f"| {r['plane']} | {r['damping']} | {r['arcs']} | {r['slice_inertia']} | "
              f"{r['setting']} | {r['ms_in']:.2f} | {r['ms_off']:.2f} | {r['ratio']:.2f} | "
              f"{r['tip_mm']:.1e} | {r['newton_in']} / {r['newton_off']} |", file=file)
    ins = sum(r["ms_in"] for r in rows)
    offs = sum(r["ms_off"] for r in rows)
    print(f"\nin all: {ins:.1f} ms in the plane, {offs:.1f} ms off it ({offs / ins:.2f} times); "
          f"ratios {min(r['ratio'] for r in rows):.2f} to {max(r['ratio'] for r in rows):.2f}",
          file=file)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m ccdyn_studies.in_plane",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one release, one run each")
    args = parser.parse_args(argv)
    rows = measure(QUICK, repeat=1, duration=0.1) if args.quick else measure()
    print_table(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
