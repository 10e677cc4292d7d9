"""The command `ccdyn simulate`: run one of the paper's cases, write its files and figures,
print a summary."""
import dataclasses
import warnings
from pathlib import Path

import numpy as np

from ..simulation.cases import PAPER_CASES, paper_case
from ..model.segment import Segment
from ..simulation.simulate import SimulationStopped, simulate
from ..simulation.trajectory import actuator_lengths, energy_drift


def run_case(case, backend="c", duration=2.0, out="out", mass_model="consistent",
             figures=True, animation=False, damping=None, quiet=False, coordinates="paper",
             damping_model="paper", arcs=1, robot_file=None, tip_mass=None, tip_force=None,
             slice_inertia=None, **simulate_options):
    """Simulate one of the paper's cases and write out/<case>/: trajectory.npz,
    trajectory.csv and (figures=True) curvature.png, curvature_phi.png, timelapse.png,
    energy.png (animation=True: animation.gif). Prints a summary and returns 0 (an early stop
    at the edge of the valid region is reported in the summary, not as an error).
    damping: override c of every segment (0 turns damping off; the summary then reports the
    energy drift). coordinates, damping_model, arcs: the robot's options (straight-sag uses
    the bending chart). simulate_options go to simulate (integrator, method, rtol, ...).
    robot_file: a TOML robot file (Robot.from_file) instead of the paper's robot: the case's
    initial curvatures and planes apply to its sections; an actuated case needs two sections.
    tip_mass: a payload (kg) at the tip; tip_force: a constant force (N, world frame) at the tip.
    slice_inertia: "none" or "disk" (the slices' rotation), overriding the robot's.
    """
    if robot_file is not None:
        robot, q0, qd0, tau = _case_for_file(case, robot_file, backend)
    else:
        options = dict(backend=backend, mass_model=mass_model, damping_model=damping_model,
                       arcs=arcs)
        if PAPER_CASES.get(case, {}).get("coordinates", coordinates) == coordinates:
            options["coordinates"] = coordinates
        robot, q0, qd0, tau = paper_case(case, **options)
    if tip_mass is not None:
        robot = robot.with_options(tip_mass=tip_mass)
    if slice_inertia is not None:
        robot = robot.with_options(slice_inertia=slice_inertia)
    if tip_force is not None:
        simulate_options["tip_wrench"] = np.concatenate([np.asarray(tip_force, float),
                                                         np.zeros(3)])
    if damping is not None:
        robot = robot.with_options(segments=[Segment(**{**dataclasses.asdict(s),
                                                        "damping": float(damping)})
                                             for s in robot.sections])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SimulationStopped)  # reported in the summary
        traj = simulate(robot, q0, qd0, duration, actuation=tau, case=case, **simulate_options)
    directory = Path(out) / case
    directory.mkdir(parents=True, exist_ok=True)
    written = [traj.save(directory / "trajectory.npz"), traj.save(directory / "trajectory.csv")]
    if figures:
        from .. import plots
        written += plots.case_figures(traj, robot, directory, animate=animation)
    if not quiet:
        print(summary(traj, robot, tau, written))
    return 0


def _case_for_file(case, robot_file, backend):
    from ..simulation.cases import PAPER_KAPPA
    from ..model.robot import Robot
    spec = PAPER_CASES[case]
    extra = {"coordinates": spec["coordinates"]} if "coordinates" in spec else {}
    robot = Robot.from_file(robot_file, backend=backend, **extra)
    S = len(robot.sections)
    q0 = robot.state_from_curvature([spec.get("kappa", PAPER_KAPPA)] * S, [spec["phi"]] * S)
    tau = np.asarray(spec["tau"], dtype=float)
    if S != 2:
        if np.any(tau):
            raise ValueError(f"case {case!r} actuates two sections; {robot_file} has {S}")
        tau = np.zeros(robot.n_actuators)
    return robot, q0, np.zeros(robot.n_dof), tau


def _tolerance(value):
    return f"{value:g}" if isinstance(value, (int, float)) else "per-component"


def summary(traj, robot, tau_act, written=()):
    """The text `ccdyn simulate` prints."""
    n = robot.n_segments
    t_end = float(traj.t[-1]) if len(traj.t) else 0.0
    solver = traj.solver or {}
    integrator = solver.get("integrator", "solve_ivp")
    lines = [f"case:          {traj.case}  ({PAPER_CASES.get(traj.case, {}).get('description', '')})",
             f"backend:       {robot.backend}",
             f"coordinates:   {getattr(robot, 'coordinates', 'paper')} chart, damping model "
             f"{getattr(robot, 'damping_model', 'paper')}"
             + (f", {list(robot.arcs)} arcs per section" if max(robot.arcs) > 1 else ""),
             f"mass model:    {robot.mass_model}"
             + (f", slice inertia {robot.slice_inertia}"
                if getattr(robot, "slice_inertia", "none") != "none" else ""),
             f"solver:        {solver.get('method')} rtol={_tolerance(solver.get('rtol'))} "
             f"atol={_tolerance(solver.get('atol'))} ({integrator}"
             + (f", SUNDIALS {solver['sundials']}" if solver.get("sundials") else "")
             + (f", {solver['jacobian']} Jacobian" if solver.get("jacobian") else "") + ")",
             f"simulated:     {t_end:.4g} s of {traj.duration:g} s requested; "
             f"status {traj.status}: {traj.message}",
             f"wall time:     {traj.wall_time:.3f} s  ({traj.n_rhs} rhs evaluations, "
             f"{traj.n_steps} steps)",
             f"real time:     {traj.real_time_factor:.3g} x real time"
             + ("  (faster than real time)" if traj.real_time_factor > 1
                else "  (slower than real time)")]
    if len(traj.t):
        qf = traj.q[-1]
        bending = getattr(robot, "coordinates", "paper") == "bending"
        for i in range(n):
            a, b, c = qf[3 * i:3 * i + 3]
            if bending:   # (tx, ty, L): straight is an ordinary state
                theta = float(np.hypot(a, b))
                lines.append(f"final seg {i + 1}:   tx = {a:.6g} rad, ty = {b:.6g} rad, L = {c:.6g}"
                             f" m (theta = {theta:.6g} rad, kappa = {theta / c:.6g} 1/m)")
            else:
                lines.append(f"final seg {i + 1}:   theta = {a:.6g} rad, r = {b:.6g} m"
                             f" (kappa = {1 / b:.6g} 1/m), phi = {c:.6g} rad,"
                             f" length = {a * b:.6g} m")
        lines.append(f"final speed:   |qdot| = {np.linalg.norm(traj.qd[-1]):.3g}")
        lines.append(f"energy T+V:    start {traj.energy[0]:.6g} J, end {traj.energy[-1]:.6g} J"
                     f" (change {traj.energy[-1] - traj.energy[0]:+.4g} J)")
        if np.any(tau_act):
            work = float((actuator_lengths(robot, traj.q[-1]) - actuator_lengths(robot, traj.q[0]))
                         @ np.asarray(tau_act, dtype=float))
            lines.append(f"actuator work: tau_act . (l(end) - l(0)) = {work:.6g} J")
        if all(seg.damping == 0 for seg in robot.segments):
            drift = energy_drift(robot, traj, tau_act)
            scale = max(float(np.max(np.abs(traj.kinetic))), 1e-300) \
                if traj.kinetic is not None else 1.0
            what = "T + V" if not np.any(tau_act) else "T + V - tau_act . l(q)"
            lines.append(f"energy error:  damping off: max |E - E(0)| = {drift:.3g} J "
                         f"({drift / scale:.3g} of max T), E = {what}")
        else:
            lines.append("energy:        damped (c > 0): T + V is not conserved")
    for note in traj.notes or ():
        lines.append(f"note:          {note}")
    if written:
        lines.append("wrote:         " + "\n               ".join(str(p) for p in written))
    return "\n".join(lines)
