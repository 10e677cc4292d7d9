"""Simulation benchmarks, side by side in one run (``python -m ccdyn_gen.bench.simulation``).

For each of the paper's cases (2 s): the compiled loop (``simulate``'s default: CVODE Adams,
rtol 1e-6, in C) against ``solve_ivp`` (LSODA, rtol 1e-6, atol 1e-8) over the public
``robot.forward_dynamics``: wall time (median of several runs), rhs evaluations, steps,
x real time, and the max relative error of q (``relative_error``) against a tight reference
(DOP853 rtol 1e-12 atol 1e-14 over the Python API, or CVODE at rtol 1e-12); then the batch
throughput of the compiled loop, robot-seconds per wall second, for B perturbed free falls
(curvatures +-5 %, bending planes +-0.05 rad), with the process CPU time (CPU / wall is the
number of cores the threads kept busy) and a check that the batch results equal the single
runs.

``python -m ccdyn_gen.bench.simulation --jacobian``: the analytic Jacobian of the right-hand
side against difference quotients, side by side per case and solver (CVODE Adams and BDF;
solve_ivp Radau, BDF, LSODA on the C backend; Radau on the NumPy backend): wall time (median),
steps, forward-dynamics evaluations, Jacobian evaluations and the error of q against a CVODE
rtol 1e-12 reference.
"""
import os
import sys
import time
import warnings

import numpy as np

from ..simulation.cases import PAPER_CASES, paper_case
from ..simulation.simulate import DEFAULT_OUTPUT_STEP, simulate
from ..simulation.trajectory import relative_error

SOLVE_IVP = dict(integrator="solve_ivp", method="LSODA", rtol=1e-6, atol=1e-8)


def _reference(robot, q0, qd0, tau, duration, t_eval, reference):
    if reference == "dop853":
        options = dict(integrator="solve_ivp", method="DOP853", rtol=1e-12, atol=1e-14)
    elif reference == "cvode":
        options = dict(integrator="cvode", method="bdf", rtol=1e-12, atol=1e-14)
    else:
        raise ValueError(f"reference must be 'dop853' or 'cvode', got {reference!r}")
    return simulate(robot, q0, qd0, duration, actuation=tau, t_eval=t_eval, progress=False,
                    **options)


def _timed(robot, q0, qd0, tau, duration, t_eval, repeat, **options):
    runs = [simulate(robot, q0, qd0, duration, actuation=tau, t_eval=t_eval, progress=False,
                     **options) for _ in range(repeat)]
    return runs[-1], float(np.median([r.wall_time for r in runs]))


def perturbed_states(robot, q0, B, seed=0):
    """B initial states near q0: curvatures x (1 +- 5 %) at the same arc lengths, bending
    planes +- 0.05 rad (uniform)."""
    rng = np.random.default_rng(seed)
    kappa = 1.0 / q0[1::3]
    length = q0[0::3] * q0[1::3]
    out = np.empty((B, robot.n_dof))
    for b in range(B):
        k = kappa * (1 + 0.05 * rng.uniform(-1, 1, kappa.shape))
        phi = q0[2::3] + 0.05 * rng.uniform(-1, 1, kappa.shape)
        out[b] = robot.state_from_curvature(k, phi, length)
    return out


def cases_table(cases=tuple(PAPER_CASES), duration=2.0, repeat=5, repeat_ivp=3,
                reference="dop853", file=sys.stdout):
    """The per-case comparison; returns a list of dicts (one per case)."""
    rows = []
    print(f"| case | integrator | wall (ms, median) | rhs evals | steps | x real time | "
          f"max rel. error of q vs {reference} 1e-12 | speed-up |", file=file)
    print("| --- | --- | --- | --- | --- | --- | --- | --- |", file=file)
    for case in cases:
        robot, q0, qd0, tau = paper_case(case)
        t_eval = np.linspace(0.0, duration, int(round(duration / 1e-3)) + 1)
        ref = _reference(robot, q0, qd0, tau, duration, t_eval, reference)
        cv, cv_wall = _timed(robot, q0, qd0, tau, duration, t_eval, repeat)
        ivp, ivp_wall = _timed(robot, q0, qd0, tau, duration, t_eval, repeat_ivp, **SOLVE_IVP)
        row = dict(case=case, reference_status=ref.status)
        for name, traj, wall in (("cvode", cv, cv_wall), ("solve_ivp", ivp, ivp_wall)):
            err = (relative_error(traj.t, traj.q, ref.t, ref.q, robot.coordinates)
                   if traj.status == 0 else np.nan)
            row[name] = dict(wall=wall, n_rhs=traj.n_rhs, n_steps=traj.n_steps,
                             real_time=duration / wall, error=err, status=traj.status,
                             solver=traj.solver)
        row["speedup"] = ivp_wall / cv_wall
        rows.append(row)
        for name in ("cvode", "solve_ivp"):
            r = row[name]
            label = (f"compiled loop (CVODE {r['solver']['method']} rtol {r['solver']['rtol']:g})"
                     if name == "cvode" and r["solver"]["integrator"] == "compiled"
                     else f"solve_ivp {r['solver']['method']} rtol {r['solver']['rtol']:g}")
            speed = f"{row['speedup']:.1f}x" if name == "cvode" else "1x"
            print(f"| {case} | {label} | {1e3 * r['wall']:.1f} | {r['n_rhs']} | {r['n_steps']} | "
                  f"{r['real_time']:.1f} | {r['error']:.2g} | {speed} |", file=file)
    return rows


def batch_table(batch_sizes=(1, 16, 256), duration=2.0, threads=None, check=4, seed=0,
                file=sys.stdout):
    """Batch throughput of the compiled loop on perturbed free falls; returns a list of dicts."""
    robot, q0, qd0, tau = paper_case("free-fall")
    threads = threads or os.cpu_count() or 1
    t_eval = np.linspace(0.0, duration, int(round(duration / 1e-3)) + 1)
    q0s = perturbed_states(robot, q0, max(batch_sizes), seed)
    simulate(robot, q0s[0], None, 0.01, actuation=tau, progress=False)  # build, warm up
    rows = []
    print(f"| B | threads | wall (s) | CPU (s) | robot-seconds per wall second | "
          f"steps per state (median) | equal to single runs |", file=file)
    print("| --- | --- | --- | --- | --- | --- | --- |", file=file)
    for B in batch_sizes:
        t0, c0 = time.perf_counter(), time.process_time()
        trajs = simulate(robot, q0s[:B], None, duration, actuation=tau, t_eval=t_eval,
                         progress=False, threads=threads)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        same = True
        for b in range(min(check, B)):
            single = simulate(robot, q0s[b], None, duration, actuation=tau, t_eval=t_eval,
                              progress=False)
            same &= bool(np.array_equal(single.q, trajs[b].q)
                         and np.array_equal(single.qd, trajs[b].qd))
        row = dict(B=B, threads=min(threads, B), wall=wall, cpu=cpu, throughput=B * duration / wall,
                   steps=float(np.median([t.n_steps for t in trajs])), equal=same,
                   statuses=sorted({t.status for t in trajs}),
                   integrator=trajs[0].solver.get("integrator"))
        rows.append(row)
        print(f"| {B} | {row['threads']} | {wall:.2f} | {cpu:.2f} | {row['throughput']:.1f} | "
              f"{row['steps']:.0f} | {'yes' if same else 'NO'} (first {min(check, B)}) |",
              file=file)
    return rows


#: (label, backend, simulate options) of the Jacobian comparison.
JACOBIAN_SOLVERS = (
    ("CVODE Adams rtol 1e-6", "c", dict(integrator="cvode", method="adams")),
    ("CVODE BDF rtol 1e-6", "c", dict(integrator="cvode", method="bdf")),
    ("solve_ivp LSODA rtol 1e-6", "c", dict(integrator="solve_ivp", method="LSODA",
                                             rtol=1e-6, atol=1e-8)),
    ("solve_ivp BDF rtol 1e-6", "c", dict(integrator="solve_ivp", method="BDF", rtol=1e-6,
                                           atol=1e-8)),
    ("solve_ivp Radau rtol 1e-6", "c", dict(integrator="solve_ivp", method="Radau",
                                             rtol=1e-6, atol=1e-8)),
)
#: The NumPy backend's default (Radau rtol 1e-4): slow per step, so not in the
#: default table; jacobian_table(solvers=JACOBIAN_SOLVERS + (NUMPY_RADAU,), duration=0.1).
NUMPY_RADAU = ("NumPy backend, solve_ivp Radau rtol 1e-4", "numpy",
               dict(integrator="solve_ivp", method="Radau", rtol=1e-4, atol=1e-6))


def jacobian_table(cases=tuple(PAPER_CASES), duration=2.0, repeat=5, repeat_ivp=1,
                   solvers=JACOBIAN_SOLVERS, file=sys.stdout):
    """Analytic Jacobian vs difference quotients, per case and solver; a list of dicts."""
    rows = []
    print("| case | solver | Jacobian | wall (ms, median) | steps | dynamics evals | "
          "Jacobian evals | max rel. error of q vs CVODE 1e-12 | wall analytic / difference "
          "(median of pairs) |", file=file)
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |", file=file)
    t_eval = np.linspace(0.0, duration, int(round(duration / 1e-3)) + 1)
    for case in cases:
        robot, q0, qd0, tau = paper_case(case)
        ref = _reference(robot, q0, qd0, tau, duration, t_eval, "cvode")
        for label, backend, options in solvers:
            robot, q0, qd0, tau = paper_case(case, backend=backend)
            # the two Jacobians run alternately, so that both see the same load of a shared
            # machine; the ratio is the median of the per-pair ratios
            n_runs = repeat if options["integrator"] == "cvode" else repeat_ivp
            runs = {"difference": [], "analytic": []}
            for _ in range(n_runs):
                for jacobian in runs:
                    runs[jacobian].append(simulate(robot, q0, qd0, duration, actuation=tau,
                                                   t_eval=t_eval, progress=False,
                                                   jacobian=jacobian, **options))
            ratio = float(np.median([a.wall_time / d.wall_time for a, d in
                                     zip(runs["analytic"], runs["difference"])]))
            for jacobian, trajs in runs.items():
                traj, wall = trajs[-1], float(np.median([r.wall_time for r in trajs]))
                err = (relative_error(traj.t, traj.q, ref.t, ref.q, robot.coordinates)
                       if traj.status == 0 else np.nan)
                stats = traj.stats
                jac_evals = stats.get("jacobian_evaluations", stats.get("njev", 0))
                row = dict(case=case, solver=label, jacobian=traj.solver.get("jacobian"),
                           wall=wall, steps=traj.n_steps, dynamics=traj.n_rhs,
                           jacobian_evaluations=int(jac_evals), error=err, status=traj.status,
                           ratio=ratio if jacobian == "analytic" else None, runs=n_runs)
                rows.append(row)
                shown = f"{ratio:.2f}" if jacobian == "analytic" else ""
                print(f"| {case} | {label} | {row['jacobian']} | {1e3 * wall:.1f} | "
                      f"{row['steps']} | {row['dynamics']} | {row['jacobian_evaluations']} | "
                      f"{err:.2g} | {shown} |", file=file, flush=True)
    return rows


def _tips(robot, traj, every):
    return np.array([robot.tip_position(q) for q in traj.q[::every]])


def _atol(traj, n):
    """The 2n absolute tolerances a trajectory of the stiff default ran with (coordinates,
    rates, extension rates: traj.solver["atol"])."""
    coordinates, rates, extension = traj.solver["atol"]
    atol = np.repeat([coordinates, rates], n)
    atol[n + 2::3] = extension
    return atol


def arcs_table(arcs=(1, 2, 4, 8), dampings=(0.05, 0.002), duration=2.0, kappa=0.13,
               actuated_arcs=(4,), repeat=5, file=sys.stdout):
    """Sections of k arcs on simulate's defaults: the paper's two sections (Table 1), bending
    chart, isotropic damping, released at rest from kappa (and the out-of-plane actuation for
    `actuated_arcs`). Per row: the method simulate chose, steps, dynamics and Jacobian
    evaluations, wall time (the median of `repeat` runs of the same robot, so the one-time
    stiffness analysis is not in it), times real time, and the largest tip distance from a
    tight run (CVODE BDF rtol 1e-9) at every 0.01 s. Beside each stiff row, the baseline in
    the same run: CVODE's BDF of order <= 2 with the same Jacobian, block solve and absolute
    tolerances at rtol 1e-5 (simulate.STIFF_SOLVER_BDF, the stiff default before the ESDIRK),
    the runs alternating."""
    from ..simulation.simulate import STIFF_SOLVER_BDF
    from ..model.robot import Robot
    from ..model.segment import Segment
    from ..simulation.cases import PAPER_CASES
    out_of_plane = np.asarray(PAPER_CASES["out-of-plane"]["tau"], dtype=float)
    runs = [(k, c, None) for c in dampings for k in arcs]
    runs += [(k, Segment.paper().damping, "out-of-plane") for k in actuated_arcs]
    print("| arcs per section | dof | c | actuation | method | steps | dynamics | Jacobians | "
          "wall (s) | x real time | tip vs rtol 1e-9 (mm) | BDF2 baseline: steps | x real time "
          "| tip (mm) |", file=file)
    print("|---:|---:|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|", file=file)
    rows = []
    for k, c, case in runs:
        robot = Robot([Segment.paper(damping=c)] * 2, arcs=k, coordinates="bending",
                      damping_model="isotropic")
        q0 = robot.state_from_curvature(kappa, 0.0)
        tau = out_of_plane if case else None
        every = max(int(round(0.01 / DEFAULT_OUTPUT_STEP)), 1)
        walls, base_walls, base = [], [], None
        for _ in range(max(int(repeat), 1)):
            t0 = time.perf_counter()
            traj = simulate(robot, q0, None, duration, actuation=tau, progress=False)
            walls.append(time.perf_counter() - t0)
            if traj.solver["method"] == "esdirk3":
                t0 = time.perf_counter()
                base = simulate(robot, q0, None, duration, actuation=tau, progress=False,
                                method=STIFF_SOLVER_BDF["method"], rtol=STIFF_SOLVER_BDF["rtol"],
                                atol=_atol(traj, robot.n_dof),
                                max_order=STIFF_SOLVER_BDF["max_order"],
                                linear_solver=STIFF_SOLVER_BDF["linear_solver"])
                base_walls.append(time.perf_counter() - t0)
        wall = float(np.median(walls))
        tight = simulate(robot, q0, None, duration, actuation=tau, method="bdf", rtol=1e-9,
                         atol=1e-11, progress=False)
        tight_tips = _tips(robot, tight, every)
        err = float(np.abs(_tips(robot, traj, every) - tight_tips).max())
        stats = traj.stats or {}
        row = dict(arcs=k, dof=robot.n_dof, damping=c, actuation=case or "none",
                   method=traj.solver["method"] + (f" (order <= {traj.solver['max_order']})"
                                                   if "max_order" in traj.solver else ""),
                   steps=traj.n_steps, dynamics=traj.n_rhs,
                   jacobians=stats.get("jacobian_evaluations", "-"), wall=wall,
                   real_time=duration / wall, tip_error_mm=err * 1e3)
        baseline = "| - | - | - |"
        if base is not None:
            base_wall = float(np.median(base_walls))
            base_err = float(np.abs(_tips(robot, base, every) - tight_tips).max())
            row.update(baseline_steps=base.n_steps, baseline_wall=base_wall,
                       baseline_real_time=duration / base_wall,
                       baseline_tip_error_mm=base_err * 1e3)
            baseline = (f"| {base.n_steps} | {duration / base_wall:.1f} | "
                        f"{base_err * 1e3:.4f} |")
        rows.append(row)
        print(f"| {k} | {row['dof']} | {c:g} | {row['actuation']} | {row['method']} | "
              f"{row['steps']} | {row['dynamics']} | {row['jacobians']} | {wall:.3f} | "
              f"{row['real_time']:.1f} | {row['tip_error_mm']:.4f} {baseline}", file=file,
              flush=True)
    return rows


#: contact_table's paper free fall: the plane y = FALL_PLANE_Y (m) under the base, normal +y
#: (docs/contact.md's case (a))
FALL_PLANE_Y = -0.075


def contact_table(arcs=4, drop=0.01, duration=2.0, repeat=5, file=sys.stdout):
    """The paper's robot (Table 1, gravity -y, `arcs` per section, bending chart) on the stiff
    default (STIFF_SOLVER: ESDIRK, Newton by blocks, the analytic Jacobian with the contact's
    derivatives in C) with the default Contact and stations, through
    compiled.integrate(contact=...) with simulate's output step, in three releases, each onto
    a plane and without it (the runs alternating, median of `repeat`): released straight and
    at rest `drop` above a plane under it; and the paper's free fall (released at rest bent at
    kappa = 0.13 1/m, paper_case("free-fall")) over the plane y = FALL_PLANE_Y, which its tip
    sags through (docs/contact.md's case (a), the issue's target of 50x real time), with the
    paper's damping (Robot.paper's default) and with isotropic damping (`ccdyn simulate`'s
    default with --arcs > 1). Wall time is the loop's (IntegrationResult.wall_time), the
    contact record at the outputs after it."""
    from ..model.contact import ContactModel, Plane
    from ..simulation.solvers import compiled
    from ..simulation.solvers.policy import STIFF_SOLVER, extension_rate_atol
    robot, fall_q0, _, _ = paper_case("free-fall", backend="c", coordinates="bending", arcs=arcs)
    isotropic = paper_case("free-fall", backend="c", coordinates="bending", arcs=arcs,
                           damping_model="isotropic")[0]
    n, radius = robot.n_dof, robot.segments[0].radius
    fall = Plane([0.0, FALL_PLANE_Y, 0.0], [0.0, 1.0, 0.0])
    releases = {   # robot, q0, its plane
        "drop": (robot, robot.state_from_curvature(0.0, 0.0),
                 Plane([0.0, -radius - drop, 0.0], [0.0, 1.0, 0.0])),
        "fall": (robot, fall_q0, fall),
        "fall, isotropic": (isotropic, fall_q0, fall),
    }
    below = f"{-1e3 * FALL_PLANE_Y:g} mm below the base"
    labels = {("drop", "plane"): f"falling {1e3 * drop:g} mm onto a plane",
              ("drop", "free"): "the same release, no plane",
              ("fall", "plane"): f"the paper's free fall onto a plane {below}",
              ("fall", "free"): "the paper's free fall, no plane",
              ("fall, isotropic", "plane"): f"the paper's free fall onto a plane {below}, "
                                            f"isotropic damping (`ccdyn simulate --arcs {arcs}`)",
              ("fall, isotropic", "free"): "the same, no plane"}
    atol = np.repeat([STIFF_SOLVER["atol"], STIFF_SOLVER["rate_atol"]], n)
    atol[n + 2::3] = extension_rate_atol(robot)
    t_eval = np.linspace(0.0, duration, int(round(duration / DEFAULT_OUTPUT_STEP)) + 1)
    options = dict(t_eval=t_eval, method=STIFF_SOLVER["method"], rtol=STIFF_SOLVER["rtol"],
                   linear_solver=STIFF_SOLVER["linear_solver"])
    print("| run | dof | stations | steps | dynamics | Jacobians | wall (ms, median) | "
          "x real time | deepest penetration (% of R) | touching at the end |", file=file)
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|", file=file)
    walls = {key: [] for key in labels}
    last, models = {}, {}
    for _ in range(max(int(repeat), 1)):
        for release, name in labels:
            run_robot, q0, plane = releases[release]
            model = models.setdefault(release, ContactModel(run_robot, plane))
            run_atol = atol.copy()
            run_atol[n + 2::3] = extension_rate_atol(run_robot)
            result = compiled.integrate(run_robot, q0, None, duration, atol=run_atol,
                                        contact=model if name == "plane" else None, **options)
            walls[release, name].append(result.wall_time)
            last[release, name] = result
    rows = []
    for (release, name), label in labels.items():
        result, wall = last[release, name], float(np.median(walls[release, name]))
        record = result.contact
        stations = len(models[release].stations) if record else 0
        depth = 100 * float(-record["gap"].min()) / radius if record else float("nan")
        touching = int(record["touching"][-1].any(axis=0).sum()) if record else 0
        row = dict(run=name, release=release, dof=n, stations=stations, status=result.status,
                   steps=result.stats["steps"], dynamics=result.stats["dynamics_calls"],
                   jacobians=result.stats["jacobian_evaluations"], wall=wall,
                   real_time=duration / wall, penetration_percent=depth, touching=touching)
        rows.append(row)
        print(f"| {label} | {n} | {stations} | {row['steps']} | {row['dynamics']} | "
              f"{row['jacobians']} | {1e3 * wall:.1f} | {row['real_time']:.1f} | "
              f"{depth:.2f} | {touching} |", file=file, flush=True)
    return rows


def block_solve_table(arcs=(4, 8), damping=0.002, duration=2.0, kappa=0.13, repeat=5,
                      calls=64, rounds=41, file=sys.stdout):
    """Newton's systems of the stiff default by blocks against SUNDIALS' dense LU of the whole
    2n x 2n matrix (linear_solver="block" / "dense", the runs alternating, median of `repeat`),
    on the release of arcs_table with light damping; and the Jacobian each needs, per state
    (median of `rounds` batched calls of `calls` states, alternating): the dense solve needs
    dqdd/d(q, qd) (ccdyn_forward_dynamics_derivatives_ext, H^-1 applied), the block solve
    only K, C and H before H^-1 (ccdyn_forward_dynamics_terms_ext)."""
    from ..backends.c.build import load_c_library
    from ..model.robot import Robot
    from ..model.segment import Segment
    ffi, lib = load_c_library()
    ptr = ffi.from_buffer
    print("| arcs per section | dof | dense LU: wall (ms) | block: wall (ms) | steps (dense / "
          "block) | max abs q difference | Jacobian for dense (us) | for block (us) |",
          file=file)
    print("|---:|---:|---:|---:|---|---:|---:|---:|", file=file)
    rows = []
    for k in arcs:
        robot = Robot([Segment.paper(damping=damping)] * 2, arcs=k, coordinates="bending",
                      damping_model="isotropic")
        q0 = robot.state_from_curvature(kappa, 0.0)
        walls = {"dense": [], "block": []}
        trajs = {}
        for _ in range(max(int(repeat), 1)):
            for solver in walls:
                t0 = time.perf_counter()
                trajs[solver] = simulate(robot, q0, None, duration, progress=False,
                                         linear_solver=solver, max_order=2)
                walls[solver].append(time.perf_counter() - t0)
        n, N = robot.n_dof, robot.n_segments
        q = np.ascontiguousarray(np.tile(q0, (calls, 1)))
        zero = np.zeros((calls, n))
        p = np.ascontiguousarray(robot.params, dtype=float)
        out = np.empty(calls * 3 * n * n)
        work = np.empty(lib.ccdyn_derivatives_work_size(N))
        args = [ptr("double[]", a) for a in (q, zero, zero)] + [ffi.NULL] + [
            ptr("double[]", a) for a in (p, work, out)]
        jac = {"dense": [], "block": []}
        for _ in range(rounds):
            t0 = time.perf_counter()
            lib.ccdyn_forward_dynamics_derivatives_ext(N, calls, *args, ffi.NULL, ffi.NULL)
            jac["dense"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            lib.ccdyn_forward_dynamics_terms_ext(N, calls, *args)
            jac["block"].append(time.perf_counter() - t0)
        row = dict(arcs=k, dof=n, **{f"wall_{s}": float(np.median(w)) for s, w in walls.items()},
                   steps_dense=trajs["dense"].n_steps, steps_block=trajs["block"].n_steps,
                   q_difference=float(np.abs(trajs["dense"].q - trajs["block"].q).max()),
                   **{f"jacobian_{s}_us": float(np.median(w)) / calls * 1e6
                      for s, w in jac.items()})
        rows.append(row)
        print(f"| {k} | {n} | {1e3 * row['wall_dense']:.1f} | {1e3 * row['wall_block']:.1f} | "
              f"{row['steps_dense']} / {row['steps_block']} | {row['q_difference']:.2g} | "
              f"{row['jacobian_dense_us']:.1f} | {row['jacobian_block_us']:.1f} |", file=file,
              flush=True)
    return rows


def main(cases=tuple(PAPER_CASES), duration=2.0, repeat=5, repeat_ivp=3, reference="dop853",
         batch_sizes=(1, 16, 256), threads=None, quick=False, file=sys.stdout):
    """Print both tables (markdown); quick=True: 0.1 s, one repeat, small batches (a smoke
    test). Returns {"cases": [...], "batch": [...]}."""
    if quick:
        duration, repeat, repeat_ivp, batch_sizes, reference = 0.1, 1, 1, (1, 4), "cvode"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # early stops are in the tables
        print(f"Simulation of the paper's cases, {duration:g} s, in one run (wall time: "
              f"medians of {repeat} compiled-loop and {repeat_ivp} solve_ivp runs; "
              f"{os.cpu_count()} CPUs):\n", file=file)
        rows = cases_table(cases, duration, repeat, repeat_ivp, reference, file)
        print(f"\nBatch throughput of the compiled loop, perturbed free falls of {duration:g} "
              f"s:\n", file=file)
        batch = batch_table(batch_sizes, duration, threads, file=file)
        print(f"\nSections of several arcs on the defaults, released from kappa = 0.13 1/m, "
              f"{duration:g} s:\n", file=file)
        arcs = arcs_table(arcs=(1, 2) if quick else (1, 2, 4, 8),
                          dampings=(0.05,) if quick else (0.05, 0.002), duration=duration,
                          actuated_arcs=() if quick else (4,), file=file)
        print(f"\nContact: the paper's robot with 4 arcs per section falling onto a plane, "
              f"{duration:g} s on the stiff default (target: 50x real time or more for the "
              f"paper's free fall):\n", file=file)
        contact = contact_table(duration=duration, repeat=repeat, file=file)
        print("\nThe fixed-rate stepper (robot.stepper): one 1 ms step with a constant input "
              "and with a new input at every step, beside one forward-dynamics call and one "
              "1 ms simulate call (a cold start); target: at most 10x one forward-dynamics "
              "call for the paper's robot. Then the batched stepper at dt = 10 ms:\n",
              file=file)
        stepper = stepper_table(steps=200 if quick else 2000, simulate_calls=5 if quick else 50,
                                batch_sizes=(1, 4) if quick else (1, 16, 64),
                                batch_seconds=0.2 if quick else 1.0, file=file)
        block = None
        if not quick:
            print(f"\nNewton's systems by blocks against the dense LU, the same release with "
                  f"c = 0.002 (median of 5 alternating runs), and the Jacobian each needs per "
                  f"state:\n", file=file)
            block = block_solve_table(duration=duration, file=file)
        rod = None if quick else rod_table(file)
    return {"cases": rows, "batch": batch, "arcs": arcs, "contact": contact, "block": block,
            "rod": rod, "stepper": stepper}


def _median_call(fn, count):
    """The median wall time (s) of `count` calls of fn(k), each timed alone."""
    walls = np.empty(count)
    clock = time.perf_counter
    for k in range(count):
        start = clock()
        fn(k)
        walls[k] = clock() - start
    return float(np.median(walls))


def stepper_table(steps=2000, simulate_calls=50, fd_calls=2000, batch_sizes=(1, 16, 64),
                  batch_seconds=1.0, file=sys.stdout):
    """The fixed-rate stepper (simulation/stepper.py): the cost of one 1 ms step (the median
    of `steps` steps from the paper's in-plane case) of the paper's robot, with a constant
    actuation (stepping a simulate run) and with the actuation changing at every step (as a
    controller's does), and of a robot of 4 arcs per section (changing), beside one
    forward-dynamics call (robot.forward_dynamics, median of fd_calls) and one 1 ms simulate
    call from the same state (median of simulate_calls; a cold start each); the target is at
    most 10x one forward-dynamics call per step for the paper's robot. Then the batched
    stepper's environment steps per second at dt = 10 ms for each batch size B (B robots
    stepped by one C call per thread, as many threads as CPUs, for `batch_seconds` of wall
    time each). Returns {"step": [...], "batch": [...]}."""
    from ..simulation.stepper import Stepper
    print("| robot | input | dof | method | step 1 ms (us) | steps / step | forward dynamics "
          "(us) | step / fd | simulate 1 ms (us) | simulate / step |", file=file)
    print("| --- | --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |", file=file)
    step_rows = []
    for label, options, changing in (("paper", {}, False), ("paper", {}, True),
                                     ("4 arcs per section", dict(arcs=4, coordinates="bending"),
                                      True)):
        robot, q0, qd0, tau = paper_case("in-plane", **options)
        stepper = Stepper(robot, 1e-3)
        stepper.reset(q0, qd0)
        scale = 1.0 + 0.05 * np.sin(np.arange(steps) * 0.05) * changing   # a new input each step
        for k in range(20):   # past the first steps
            stepper.step(tau * scale[k])
        before = stepper.stats["steps"]
        step = _median_call(lambda k: stepper.step(tau * scale[k]), steps)
        per_step = (stepper.stats["steps"] - before) / steps
        q, qd = stepper.q, stepper.qd
        fd = _median_call(lambda k: robot.forward_dynamics(q, qd, tau), fd_calls)
        sim = _median_call(lambda k: simulate(robot, q, qd, 1e-3, tau, t_eval=[0.0, 1e-3],
                                              method=stepper.method), simulate_calls)
        row = dict(robot=label, input="changing" if changing else "constant", dof=stepper.n,
                   method=stepper.method, step=step, integrator_steps=per_step, fd=fd,
                   simulate=sim)
        step_rows.append(row)
        print(f"| {label} | {row['input']} | {stepper.n} | {stepper.method} | {step * 1e6:.1f} | "
              f"{per_step:.2f} | {fd * 1e6:.2f} | {step / fd:.1f} | {sim * 1e6:.0f} | "
              f"{sim / step:.0f} |", file=file)
        stepper.close()
    print("\n| B (dt = 10 ms) | env steps / s | wall per batch step (us) |", file=file)
    print("| ---: | ---: | ---: |", file=file)
    batch_rows = []
    robot, q0, qd0, tau = paper_case("in-plane")
    for B in batch_sizes:
        stepper = Stepper(robot, 1e-2, batch=B)
        q0s = np.repeat(q0[None], B, axis=0)
        stepper.reset(q0s)
        taus = np.repeat(tau[None], B, axis=0)
        rng = np.random.default_rng(0)
        count, start = 0, time.perf_counter()
        while time.perf_counter() - start < batch_seconds:
            stepper.step(taus * (1.0 + 0.05 * rng.standard_normal((B, 1))))
            count += 1
            if count % 100 == 0:   # 1 s of robot time: start again (an episode)
                stepper.reset(q0s)
        wall = time.perf_counter() - start
        batch_rows.append(dict(B=B, steps_per_second=B * count / wall, wall=wall / count))
        print(f"| {B} | {B * count / wall:,.0f} | {wall / count * 1e6:.0f} |", file=file)
        stepper.close()
    return {"step": step_rows, "batch": batch_rows}


def rod_table(file=sys.stdout):
    """ccdyn's k-arc sections beside PyElastica rods of 50, 100 and 200 elements on the
    release of the Cosserat comparison, each against the converged rod
    (ccdyn_studies.cosserat.speed_table; the rod rows where PyElastica is installed). None
    when the studies or their stored results are not installed (a non-editable install)."""
    try:
        from ccdyn_studies import cosserat
    except ImportError:
        cosserat = None
    if cosserat is None or not cosserat.RESULTS.exists():
        print("\n(the Cosserat-rod rows need the studies of an editable install: "
              "docs/studies and docs/cosserat_results.json)", file=file)
        return None
    print("\nSections of several arcs beside a Cosserat rod (PyElastica), the release of "
          "docs/cosserat.md (straight and horizontal, at rest, 1 s); the tip against the "
          "converged rod:\n", file=file)
    return cosserat.speed_table(file=file)


if __name__ == "__main__":
    if "--jacobian" in sys.argv[1:]:
        quick = "--quick" in sys.argv[1:]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            print(f"Analytic Jacobian vs difference quotients, the paper's cases, "
                  f"{0.1 if quick else 2.0:g} s, one run of `python -m ccdyn_gen.bench.simulation "
                  f"--jacobian` ({os.cpu_count()} CPUs):\n")
            jacobian_table(duration=0.1 if quick else 2.0, repeat=1 if quick else 5)
    else:
        main(quick="--quick" in sys.argv[1:])
