"""The command `ccdyn simulate`: run one of the paper's cases, write its files and figures,
print a summary."""
import dataclasses
import warnings
from pathlib import Path

import numpy as np

from .cases import PAPER_CASES, paper_case
from .robot import Segment
from .simulate import SimulationStopped, simulate
from .trajectory import actuator_lengths, energy_drift


def run_case(case, backend="c", duration=2.0, out="out", mass_model="consistent",
             figures=True, animation=False, damping=None, quiet=False, **simulate_options):
    """Simulate one of the paper's cases and write out/<case>/: trajectory.npz,
    trajectory.csv and (figures=True) curvature.png, curvature_phi.png, timelapse.png,
    energy.png (animation=True: animation.gif). Prints a summary and returns 0 (an early stop
    at the edge of the valid region is reported in the summary, not as an error).
    damping: override c of every segment (0 turns damping off; the summary then reports the
    energy drift). simulate_options go to simulate (integrator, method, rtol, ...)."""
    robot, q0, qd0, tau = paper_case(case, backend=backend, mass_model=mass_model)
    if damping is not None:
        robot = robot.with_options(segments=[Segment(**{**dataclasses.asdict(s),
                                                        "damping": float(damping)})
                                             for s in robot.segments])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SimulationStopped)  # reported in the summary
        traj = simulate(robot, q0, qd0, duration, actuation=tau, case=case, **simulate_options)
    directory = Path(out) / case
    directory.mkdir(parents=True, exist_ok=True)
    written = [traj.save(directory / "trajectory.npz"), traj.save(directory / "trajectory.csv")]
    if figures:
        from . import plots
        written += plots.case_figures(traj, robot, directory, animate=animation)
    if not quiet:
        print(summary(traj, robot, tau, written))
    return 0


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
             f"mass model:    {robot.mass_model}",
             f"solver:        {solver.get('method')} rtol={_tolerance(solver.get('rtol'))} "
             f"atol={_tolerance(solver.get('atol'))} ({integrator}"
             + (f", SUNDIALS {solver['sundials']}" if solver.get("sundials") else "") + ")",
             f"simulated:     {t_end:.4g} s of {traj.duration:g} s requested; "
             f"status {traj.status}: {traj.message}",
             f"wall time:     {traj.wall_time:.3f} s  ({traj.n_rhs} rhs evaluations, "
             f"{traj.n_steps} steps)",
             f"real time:     {traj.real_time_factor:.3g} x real time"
             + ("  (faster than real time)" if traj.real_time_factor > 1
                else "  (slower than real time)")]
    if len(traj.t):
        qf = traj.q[-1]
        for i in range(n):
            lines.append(f"final seg {i + 1}:   theta = {qf[3 * i]:.6g} rad, r = {qf[3 * i + 1]:.6g} m"
                         f" (kappa = {1 / qf[3 * i + 1]:.6g} 1/m), phi = {qf[3 * i + 2]:.6g} rad,"
                         f" length = {qf[3 * i] * qf[3 * i + 1]:.6g} m")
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
