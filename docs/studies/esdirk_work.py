"""The ESDIRK's work and its first steps, measured (docs/simulation.md, "The loop's own
ESDIRK").

    python -m ccdyn_studies.esdirk_work            # both parts
    python -m ccdyn_studies.esdirk_work --work     # evaluations on the comparison's releases
    python -m ccdyn_studies.esdirk_work --starts   # releases from bent states at rest
    python -m ccdyn_studies.esdirk_work --orders   # ESDIRK3 beside ESDIRK4, timed
    python -m ccdyn_studies.esdirk_work --planes   # both against a tight run, three planes

--work: the release of `ccdyn bench --only comparison` (ccdyn_gen.bench.comparison: two
sections of k arcs with rotating slices, bending chart, isotropic damping, straight and
horizontal at rest under gravity, 1 s, the tip every 5 ms) for k = 4, 8, 16, light
(c = 0.002) and Table 1's damping (c = 0.05), at rtol 1e-4, 4e-5, the defaults (1.5e-5) and
5e-6 (24 runs): the integrator's counters (steps, right-hand-side and residual evaluations,
error test failures, factorizations of the Newton matrix) and the tip's error against the
converged Cosserat rod, then the evaluations summed per damping.

--starts: 120 releases at rest from a bent state (every arc bent out of plane by ty, some
also in plane by tx; 4, 8 and 16 arcs, both dampings, with and without rotating slices,
0.2 s on the defaults), each run's status; the failures are listed (with --method esdirk4:
the fourth-order ESDIRK under the defaults' tolerances, simulate.stiff_tolerances).

--orders: the --work releases (4, 8 and 16 arcs, both dampings) at rtol 1e-4, 4e-5, the
defaults' 1.5e-5, 5e-6 and 5e-7, each with the stiff default's tolerances on ESDIRK3 (the
default) and on ESDIRK4 (method="esdirk4"): the median wall time of 5 runs, steps,
evaluations and the tip's error against the rod, side by side, then the wall times summed
per damping and method.

--planes: the stiff default's own criterion (README, tests/test_slice_inertia_stiff.py) for
both ESDIRKs at rtol 1.5e-5, 3e-5, 5e-5 and 1e-4 under the stiff default's tolerances: the
light-damping release (c = 0.002, 1 s, straight at rest) towards -y, +x and the diagonal,
2, 4, 8 and 16 arcs, with and without rotating slices (24 releases), every 0.01 s against
the ESDIRK3 run at rtol 1e-9 (atol 1e-12): the largest Euclidean distance of the tip over all
releases, where it is, and the summed wall time.
"""
import argparse
import itertools
import sys
import warnings

import time

import numpy as np

from ccdyn_gen.bench import comparison
from ccdyn_gen.model.robot import PAPER_GRAVITY
from ccdyn_gen.simulation.simulate import stiff_tolerances

WORK_ARCS = (4, 8, 16)
WORK_SETTINGS = {"rtol 1e-4": dict(rtol=1e-4), "rtol 4e-5": dict(rtol=4e-5),
                 "defaults": {}, "rtol 5e-6": dict(rtol=5e-6)}
START_ARCS = (4, 8, 16)
START_BENDS = (1e-4, 1.25e-3, 5e-3, 2e-2, 0.1)   # rad out of plane per arc
START_IN_PLANE = (0.0, 0.01)                      # rad in plane per arc


def _releases(arcs, dampings):
    """(damping name, k, robot, straight state at rest, output times, the rod's tip there) of
    the comparison's release with rotating slices, per damping and arcs."""
    tips, _ = comparison.reference()
    for name in dampings:
        t_ref, ref = tips[name]
        for k in arcs:
            robot = comparison.ccdyn_robot(k, comparison.DAMPINGS[name], "disk")
            yield name, k, robot, robot.state_from_curvature(0.0, 0.0), t_ref, ref


def work(arcs=WORK_ARCS, settings=WORK_SETTINGS, dampings=tuple(comparison.DAMPINGS)):
    """One dict per run (damping, arcs, setting, steps, evaluations, error_test_failures,
    setups, error_mm) of the comparison's release with rotating slices."""
    rows = []
    for name, k, robot, q0, t_ref, ref in _releases(arcs, dampings):
        for setting, options in settings.items():
            traj = robot.simulate(q0, None, 1.0, t_eval=t_ref, progress=False, **options)
            s = traj.stats
            rows.append(dict(damping=name, arcs=k, setting=setting, status=traj.status,
                             steps=s["steps"], evaluations=s["rhs"],
                             error_test_failures=s["error_test_failures"],
                             setups=s["linear_setups"],
                             error_mm=1e3 * comparison.tip_error(
                                 robot.tip_position(traj.q), ref)))
    return rows


_G = float(np.linalg.norm(PAPER_GRAVITY))
#: the release's gravity per plane: None the paper's (along -y), else (3,) in the base frame
PLANE_GRAVITIES = {"-y": None, "+x": (_G, 0.0, 0.0),
                   "diagonal": (_G / np.sqrt(2), -_G / np.sqrt(2), 0.0)}
PLANE_ARCS = (2, 4, 8, 16)
PLANE_RTOLS = (1.5e-5, 3e-5, 5e-5, 1e-4)


def planes(arcs=PLANE_ARCS, gravities=PLANE_GRAVITIES, rtols=PLANE_RTOLS,
           slice_inertias=("none", "disk")):
    """One dict per (method, rtol): worst_mm (the largest tip distance from the tight run
    over every release and output), where (arcs, slice_inertia, plane), wall_s (summed)."""
    t_eval = np.linspace(0.0, 1.0, 101)
    out = {(m, r): dict(method=m, rtol=r, worst_mm=0.0, where=None, wall_s=0.0)
           for m in ORDER_METHODS for r in rtols}
    for k, si, (plane, g) in itertools.product(arcs, slice_inertias, gravities.items()):
        robot = comparison.ccdyn_robot(k, comparison.DAMPINGS["light"], si)
        if g is not None:
            robot = robot.with_options(gravity=np.array(g, float))
        q0 = robot.state_from_curvature(0.0, 0.0)
        tight = robot.simulate(q0, None, 1.0, t_eval=t_eval, method="esdirk3", rtol=1e-9,
                               atol=1e-12, progress=False)
        tip = robot.tip_position(tight.q)
        for (method, rtol), row in out.items():
            start = time.perf_counter()
            traj = robot.simulate(q0, None, 1.0, t_eval=t_eval, progress=False,
                                  method=method, **stiff_tolerances(robot, rtol))
            row["wall_s"] += time.perf_counter() - start
            if traj.status != 0:
                raise RuntimeError(f"{method} at rtol {rtol:g} stopped: {traj.message}")
            worst = 1e3 * float(np.linalg.norm(robot.tip_position(traj.q) - tip, axis=1).max())
            if worst > row["worst_mm"]:
                row["worst_mm"], row["where"] = worst, (k, si, plane)
    return list(out.values())


def print_planes(rows, file=sys.stdout):
    print("| method | rtol | worst tip distance from the tight run (mm) | where (arcs, slices, "
          "towards) | wall, all releases (s) |", file=file)
    print("| --- | --- | ---: | --- | ---: |", file=file)
    for r in rows:
        k, si, plane = r["where"]
        print(f"| {r['method']} | {r['rtol']:g} | {r['worst_mm']:.4f} | {k}, {si}, {plane} | "
              f"{r['wall_s']:.3f} |", file=file)


ORDER_RTOLS = {"rtol 1e-4": 1e-4, "rtol 4e-5": 4e-5, "defaults": None, "rtol 5e-6": 5e-6,
               "rtol 5e-7": 5e-7}
ORDER_METHODS = ("esdirk3", "esdirk4")


def orders(arcs=WORK_ARCS, rtols=ORDER_RTOLS, dampings=tuple(comparison.DAMPINGS), repeat=5):
    """One dict per run (damping, arcs, setting, method, wall_ms (median of repeat), steps,
    evaluations, error_mm) of the --work releases on both ESDIRKs, the stiff default's
    tolerances at each rtol."""
    rows = []
    for name, k, robot, q0, t_ref, ref in _releases(arcs, dampings):
        for setting, rtol in rtols.items():
            for method in ORDER_METHODS:
                options = dict(stiff_tolerances(robot, rtol), method=method)
                walls = []
                for _ in range(repeat):
                    start = time.perf_counter()
                    traj = robot.simulate(q0, None, 1.0, t_eval=t_ref, progress=False,
                                          **options)
                    walls.append(time.perf_counter() - start)
                rows.append(dict(damping=name, arcs=k, setting=setting, method=method,
                                 status=traj.status, wall_ms=1e3 * float(np.median(walls)),
                                 steps=traj.stats["steps"], evaluations=traj.stats["rhs"],
                                 error_mm=1e3 * comparison.tip_error(
                                     robot.tip_position(traj.q), ref)))
    return rows


def starts(arcs=START_ARCS, bends=START_BENDS, in_plane=START_IN_PLANE, duration=0.2,
           dampings=tuple(comparison.DAMPINGS), slice_inertias=("none", "disk"),
           method=None):
    """One dict per release from a bent state at rest (damping, arcs, slice_inertia, ty, tx,
    status, steps, error_test_failures, message); method "esdirk4": on the fourth-order
    ESDIRK under the defaults' tolerances (None: the defaults)."""
    rows = []
    for name, k, si in itertools.product(dampings, arcs, slice_inertias):
        robot = comparison.ccdyn_robot(k, comparison.DAMPINGS[name], si)
        for ty, tx in itertools.product(bends, in_plane):
            q0 = robot.state_from_curvature(0.0, 0.0)
            q0[1::3], q0[0::3] = ty, tx
            options = {} if method is None else dict(stiff_tolerances(robot), method=method)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")   # a stopped run is a row, not a warning
                traj = robot.simulate(q0, None, duration, progress=False, **options)
            rows.append(dict(damping=name, arcs=k, slice_inertia=si, ty=ty, tx=tx,
                             status=traj.status, steps=traj.stats["steps"],
                             error_test_failures=traj.stats["error_test_failures"],
                             message=traj.message))
    return rows


def print_work(rows, file=sys.stdout):
    print("| damping | arcs | setting | steps | evaluations | error test failures | "
          "factorizations | tip error (mm) |", file=file)
    print("| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: |", file=file)
    for r in rows:
        print(f"| {r['damping']} | {r['arcs']} | {r['setting']} | {r['steps']} | "
              f"{r['evaluations']} | {r['error_test_failures']} | {r['setups']} | "
              f"{r['error_mm']:.4f} |", file=file)
    for name in dict.fromkeys(r["damping"] for r in rows):
        total = sum(r["evaluations"] for r in rows if r["damping"] == name)
        print(f"\n{name}: {total} evaluations in all", file=file)


def print_orders(rows, file=sys.stdout):
    print("| damping | arcs | rtol | ESDIRK3: ms | steps | evaluations | tip error (mm) | "
          "ESDIRK4: ms | steps | evaluations | tip error (mm) |", file=file)
    print("| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
          file=file)
    keyed = {(r["damping"], r["arcs"], r["setting"], r["method"]): r for r in rows}
    for key in dict.fromkeys((r["damping"], r["arcs"], r["setting"]) for r in rows):
        cells = []
        for method in ORDER_METHODS:
            r = keyed[key + (method,)]
            flag = "" if r["status"] == 0 else f" (status {r['status']})"
            cells += [f"{r['wall_ms']:.2f}{flag}", str(r["steps"]), str(r["evaluations"]),
                      f"{r['error_mm']:.3f}"]
        print(f"| {key[0]} | {key[1]} | {key[2]} | " + " | ".join(cells) + " |", file=file)
    for name in dict.fromkeys(r["damping"] for r in rows):
        totals = {m: sum(r["wall_ms"] for r in rows if r["damping"] == name
                         and r["method"] == m) for m in ORDER_METHODS}
        print(f"\n{name}: " + ", ".join(f"{m} {v:.1f} ms" for m, v in totals.items())
              + f" in all ({totals['esdirk3'] / totals['esdirk4']:.2f} times)", file=file)


def print_starts(rows, file=sys.stdout):
    failed = [r for r in rows if r["status"] < 0]
    for r in failed:
        print(f"failed: {r['damping']}, {r['arcs']} arcs, slice_inertia={r['slice_inertia']}, "
              f"ty {r['ty']:g}, tx {r['tx']:g}: {r['message']}", file=file)
    print(f"{len(failed)} of {len(rows)} releases from a bent state stopped early", file=file)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m ccdyn_studies.esdirk_work",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--work", action="store_true", help="only the evaluations")
    parser.add_argument("--starts", action="store_true", help="only the bent starts")
    parser.add_argument("--orders", action="store_true",
                        help="only ESDIRK3 beside ESDIRK4, timed")
    parser.add_argument("--planes", action="store_true",
                        help="only both ESDIRKs against a tight run in three planes")
    parser.add_argument("--method", choices=("esdirk4",), default=None,
                        help="the bent starts on this method (default: the defaults')")
    args = parser.parse_args(argv)
    both = not (args.work or args.starts or args.orders or args.planes)
    if args.work or both:
        print_work(work())
    if args.starts or both:
        if both:
            print()
        print_starts(starts(method=args.method))
    if args.orders:
        print_orders(orders())
    if args.planes:
        print_planes(planes())


if __name__ == "__main__":
    main()
