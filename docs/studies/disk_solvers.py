"""Rotating slices (slice_inertia="disk") on the compiled loop's stiff path, measured.

    python -m ccdyn_studies.disk_solvers                  # 4 and 8 arcs, both dampings, 1 s
    python -m ccdyn_studies.disk_solvers --arcs 8 --damping light --repeat 3
    python -m ccdyn_studies.disk_solvers --planes         # the tip against a tight run, by plane
    python -m ccdyn_studies.disk_solvers --rtols 3e-5 1.5e-5   # the default's rtol, scanned

The Cosserat comparison's release (ccdyn_studies.cosserat: the paper's robot as two sections
of k arcs, bending chart, isotropic damping, released straight and horizontal at rest under
gravity for 1 s; light damping c = 0.002 or Table 1's c = 0.05 N m^3 s per section), with
rotating slices, on:

- ``default``: simulate's defaults (for sections of several arcs the stiff default, the
  ESDIRK with Newton on the analytic iteration matrix H + gamma C + gamma^2 K, rtol 3e-5);
- ``esdirk3 difference`` is not offered (the ESDIRK needs the analytic terms), so the
  difference-quotient Jacobian is measured on CVODE's BDF (order <= 2, rtol 1e-5, the stiff
  default's fallback), beside the same BDF on the analytic Jacobian;
- ``adams``: what rotating slices ran on before (CVODE's Adams, rtol 1e-6, atol 1e-8, the
  difference Jacobian);

each against a tight run (the ESDIRK at rtol 1e-9, atol 1e-12; checked against CVODE's BDF
at the same tolerances): the tip's Euclidean distance from it, the largest over the run and
at its end (mm), and the largest distance of the tip's y from the converged Cosserat rod's
(rod_mm, docs/cosserat_results.json, as in ccdyn_studies.cosserat's speed table). Wall and
CPU times (the process's) are the median of --repeat runs after a warm-up; x real time is
the simulated time over the wall time (cpu_real_time: over the CPU time, steadier on a shared
machine). Steps, Newton iterations and Newton failures (convergence
failures) are the integrator's own counters.

--planes releases the robot in several bending planes (gravity along +x, -y and the
diagonal (+x, -y) / sqrt 2, the base tangent along z as before) and prints the tip's
distance from the tight run on the defaults. --rtols R ... scans the ESDIRK's rtol at the
defaults' absolute tolerances (with --planes, in every plane):

    python -m ccdyn_studies.disk_solvers --arcs 2 4 8 16 --slice-inertia none \
        --rtols 3e-5 2e-5 1.5e-5 1e-5
"""
import argparse
import statistics
import time

import numpy as np

from . import cosserat

TIGHT = dict(method="esdirk3", rtol=1e-9, atol=1e-12)
TIGHT_BDF = dict(method="bdf", rtol=1e-9, atol=1e-12, max_order=5)
#: name -> simulate's solver keywords ({}: the defaults)
SOLVERS = {
    "default": {},
    "bdf analytic": dict(method="bdf", rtol=1e-5, atol=1e-8, max_order=2, jacobian="analytic"),
    "bdf difference": dict(method="bdf", rtol=1e-5, atol=1e-8, max_order=2,
                           jacobian="difference"),
    "adams": dict(method="adams", rtol=1e-6, atol=1e-8, jacobian="difference"),
}
#: the bending planes of --planes: the gravity's direction in the base's (x, y) plane
PLANES = {"+x": (1.0, 0.0), "-y": (0.0, -1.0), "diagonal": (2 ** -0.5, -2 ** -0.5)}
SAMPLE = cosserat.SAMPLE


def robot(arcs, damping, slice_inertia="disk", plane="-y"):
    """The Cosserat comparison's robot (cosserat.ccdyn_robot) with rotating slices, gravity
    (|g| of the paper's) in the given bending plane."""
    g = float(np.linalg.norm(cosserat.GRAVITY))
    gx, gy = PLANES[plane]
    base = cosserat.ccdyn_robot(arcs, damping=damping, gravity=(g * gx, g * gy, 0.0))
    return base if slice_inertia == "none" else base.with_options(slice_inertia=slice_inertia)


def release(robot_, duration, repeat=1, cpu=None, **solver):
    """(traj, median wall time) of the release from straight at rest, tip every 1 ms; cpu (a
    list, if given) gets the median CPU time of the process over the same runs."""
    u0 = np.zeros(robot_.n_dof)
    u0[2::3] = robot_.rest_lengths()
    t_eval = np.linspace(0.0, duration, int(round(duration / SAMPLE)) + 1)
    robot_.simulate(u0, None, 2 * SAMPLE, progress=False, **solver)   # warm-up (build, load)
    walls, cpus, traj = [], [], None
    for _ in range(max(1, repeat)):
        t0, c0 = time.perf_counter(), time.process_time()
        traj = robot_.simulate(u0, None, duration, t_eval=t_eval, progress=False, **solver)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    if cpu is not None:
        cpu.append(statistics.median(cpus))
    return traj, statistics.median(walls)


def tip_distance(robot_, traj, reference):
    """(largest, final) Euclidean distance of the tip from the reference run's (m)."""
    d = np.linalg.norm(robot_.tip_position(traj.q) - robot_.tip_position(reference.q), axis=1)
    return float(d.max()), float(d[-1])


def rod_error(robot_, traj, damping):
    """The largest distance (m) of the tip's y from the converged Cosserat rod's
    (docs/cosserat_results.json, as cosserat.speed_table), or None where it is not stored."""
    import json
    try:
        limit = json.loads(cosserat.RESULTS.read_text())["variants"]["paper"]["rod_limit"]
        rod = limit["transients"][damping]
    except (OSError, KeyError, ValueError):
        return None
    t_rod, y_rod = np.asarray(rod["t"], dtype=float), np.asarray(rod["tip_y"], dtype=float)
    inside = traj.t <= t_rod[-1] + 1e-12
    y = robot_.tip_position(traj.q[inside])[:, 1]
    return float(np.abs(y - np.interp(traj.t[inside], t_rod, y_rod)).max())


def _row(name, robot_, traj, wall, cpu, reference, duration, damping=None):
    s = traj.stats
    worst, final = tip_distance(robot_, traj, reference)
    rod = rod_error(robot_, traj, damping) if damping else None
    return dict(solver=name, method=traj.solver.get("method"),
                jacobian=traj.solver.get("jacobian"), steps=int(s.get("steps", traj.n_steps)),
                newton=int(s.get("nonlinear_iterations", 0)),
                newton_failures=int(s.get("nonlinear_failures", 0)),
                error_failures=int(s.get("error_test_failures", 0)),
                jacobians=int(s.get("jacobian_evaluations", 0)), wall=wall, cpu=cpu,
                real_time=duration / wall, cpu_real_time=duration / cpu,
                tip_max_mm=1e3 * worst, tip_end_mm=1e3 * final,
                rod_mm=float("nan") if rod is None else 1e3 * rod, status=int(traj.status))


def solvers_table(arcs, damping, duration=1.0, repeat=3, solvers=SOLVERS,
                  slice_inertia="disk", plane="-y"):
    """The rows of one robot: every solver of `solvers` against the tight run."""
    r = robot(arcs, cosserat.TRANSIENT_DAMPING[damping], slice_inertia, plane)
    reference, _ = release(r, duration, **TIGHT)
    rows = []
    for name, solver in solvers.items():
        cpu = []
        traj, wall = release(r, duration, repeat=repeat, cpu=cpu, **solver)
        rows.append(_row(name, r, traj, wall, cpu[0], reference, duration,
                         damping if plane == "-y" else None))
    return reference, rows


def planes_table(arcs, damping, duration=1.0, planes=tuple(PLANES), slice_inertia="disk"):
    """The defaults' tip against the tight run (max, end; mm) per bending plane."""
    rows = []
    for plane in planes:
        r = robot(arcs, cosserat.TRANSIENT_DAMPING[damping], slice_inertia, plane)
        reference, _ = release(r, duration, **TIGHT)
        traj, wall = release(r, duration)
        worst, final = tip_distance(r, traj, reference)
        rows.append(dict(plane=plane, tip_max_mm=1e3 * worst, tip_end_mm=1e3 * final,
                         steps=int(traj.n_steps), real_time=duration / wall,
                         method=traj.solver.get("method")))
    return rows


def default_atol(robot_, traj):
    """The stiff default's absolute tolerances of a run on the defaults (traj.solver["atol"]:
    coordinates, rates, extension rates) as the 2n vector simulate takes."""
    coordinates, rates, extension = traj.solver["atol"]
    n = robot_.n_dof
    atol = np.repeat([coordinates, rates], n)
    atol[n + 2::3] = extension
    return atol


def rtol_table(arcs, damping, rtols, duration=1.0, planes=("-y",), slice_inertia="disk"):
    """The ESDIRK at the stiff default's absolute tolerances and each rtol of `rtols`: steps
    and the tip's largest distance from the tight run (mm), per bending plane (the scan behind
    the stiff default's rtol, docs/simulation.md)."""
    rows = []
    for plane in planes:
        r = robot(arcs, cosserat.TRANSIENT_DAMPING[damping], slice_inertia, plane)
        reference, _ = release(r, duration, **TIGHT)
        default, _ = release(r, duration)
        atol = default_atol(r, default)
        for rtol in rtols:
            traj, _ = release(r, duration, method="esdirk3", rtol=rtol, atol=atol)
            worst, _ = tip_distance(r, traj, reference)
            rows.append(dict(plane=plane, rtol=rtol, steps=int(traj.n_steps),
                             tip_max_mm=1e3 * worst))
    return rows


def _print(rows, keys, formats):
    print("  ".join(f"{k:>{len(f.format(0)) if not f.endswith('s}') else 14}}"
                    for k, f in zip(keys, formats)))
    for row in rows:
        print("  ".join(f.format(row[k]) if not f.endswith("s}") else f"{row[k]!s:>14}"
                        for k, f in zip(keys, formats)))


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m ccdyn_studies.disk_solvers",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--arcs", type=int, nargs="+", default=[4, 8])
    parser.add_argument("--damping", nargs="+", choices=sorted(cosserat.TRANSIENT_DAMPING),
                        default=["light", "table1"])
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--repeat", type=int, default=3, help="runs per wall time (median)")
    parser.add_argument("--solvers", nargs="+", choices=list(SOLVERS), default=list(SOLVERS))
    parser.add_argument("--slice-inertia", choices=("none", "disk"), default="disk")
    parser.add_argument("--planes", action="store_true",
                        help="the defaults' tip against a tight run per bending plane")
    parser.add_argument("--rtols", type=float, nargs="+",
                        help="the scan of the ESDIRK's rtol at the defaults' atol instead")
    parser.add_argument("--check-reference", action="store_true",
                        help="also the tight ESDIRK run against a tight BDF run")
    args = parser.parse_args(argv)
    for arcs in args.arcs:
        for damping in args.damping:
            head = (f"{arcs} arcs per section, {damping} damping, slice_inertia="
                    f"{args.slice_inertia}, {args.duration:g} s")
            if args.rtols:
                print(head + ": the ESDIRK's tip against the tight run by rtol")
                planes = tuple(PLANES) if args.planes else ("-y",)
                rows = rtol_table(arcs, damping, args.rtols, args.duration, planes,
                                  args.slice_inertia)
                _print(rows, ("plane", "rtol", "steps", "tip_max_mm"),
                       ("{!s}", "{:8.2g}", "{:6d}", "{:10.4f}"))
                print()
                continue
            if args.planes:
                print(head + ": the defaults' tip against the tight run, by bending plane")
                rows = planes_table(arcs, damping, args.duration,
                                    slice_inertia=args.slice_inertia)
                _print(rows, ("plane", "method", "steps", "real_time", "tip_max_mm",
                              "tip_end_mm"),
                       ("{!s}", "{!s}", "{:6d}", "{:9.1f}", "{:10.4f}", "{:10.4f}"))
                print()
                continue
            print(head + f" (wall: median of {args.repeat})")
            reference, rows = solvers_table(arcs, damping, args.duration, args.repeat,
                                            {k: SOLVERS[k] for k in args.solvers},
                                            args.slice_inertia)
            print(f"  tight run: {TIGHT}, {reference.n_steps} steps")
            if args.check_reference:
                r = robot(arcs, cosserat.TRANSIENT_DAMPING[damping], args.slice_inertia)
                other, _ = release(r, args.duration, **TIGHT_BDF)
                worst, final = tip_distance(r, other, reference)
                print(f"  tight BDF ({TIGHT_BDF}) against it: {1e3 * worst:.2e} mm max, "
                      f"{1e3 * final:.2e} mm at the end")
            _print(rows, ("solver", "method", "steps", "newton", "newton_failures",
                          "error_failures", "jacobians", "wall", "real_time", "cpu",
                          "cpu_real_time", "tip_max_mm", "tip_end_mm", "rod_mm"),
                   ("{!s}", "{!s}", "{:6d}", "{:6d}", "{:15d}", "{:14d}", "{:9d}", "{:7.3f}",
                    "{:9.1f}", "{:7.3f}", "{:13.1f}", "{:10.4f}", "{:10.4f}", "{:6.3f}"))
            print()


if __name__ == "__main__":
    main()
