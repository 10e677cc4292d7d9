"""The command `ccdyn simulate`: run one of the paper's cases, write its files and figures,
print a summary."""
import dataclasses
import os
import sys
import warnings
from pathlib import Path

import numpy as np

from ..files import options as run_options_description
from ..files.options import DEFAULT_DURATION
from ..simulation.cases import PAPER_CASES, PAPER_KAPPA, paper_case
from ..model.point_loads import PointLoad
from ..model.segment import Segment
from ..simulation.simulate import SimulationStopped, simulate
from ..simulation.trajectory import actuator_lengths, energy_drift

#: The files `ccdyn simulate` writes into a run's folder: a rerun into the same folder
#: removes those of them it does not write again (and no other file).
RUN_FILES = ("trajectory.npz", "trajectory.csv", "curvature.png", "curvature_phi.png",
             "timelapse.png", "energy.png", "animation.gif")
#: The robot options of a run when the command line names none (paper_case's robot).
ROBOT_DEFAULTS = dict(coordinates="paper", damping_model="paper", mass_model="consistent",
                      arcs=1, slice_inertia="none")
#: With several arcs per section the paper chart is ill-conditioned (arcs near straight),
#: so those runs default to the bending chart and isotropic damping; and sections of several
#: arcs stand for a rod, whose slices' rotary inertia cuts the tip error of a lightly damped
#: release against a Cosserat rod from 1.41 to 0.45 mm at 8 arcs (docs/loads.md, Rotating
#: slices; ccdyn bench --only comparison): rotating slices.
SEVERAL_ARCS_DEFAULTS = dict(coordinates="bending", damping_model="isotropic",
                             slice_inertia="disk")
SEVERAL_ARCS_NOTES = dict(coordinates="the bending chart", damping_model="isotropic damping",
                          slice_inertia="rotating slices")


class OptionError(ValueError):
    """A bad option of `ccdyn simulate` (the message names the option)."""


def run_case(case, quiet=False, **options):
    """Simulate one of the paper's cases and write out/<run>/: trajectory.npz,
    trajectory.csv and (figures=True) curvature.png, curvature_phi.png, timelapse.png,
    energy.png (animation=True: animation.gif). <run> is the case's name followed by the
    options that differ from the defaults (run_name, e.g. out-of-plane_arcs4_bending_isotropic
    or free-fall_0.7s); the figures' titles name the same options. A rerun into the same
    folder replaces its files and removes those of RUN_FILES it does not write again (the
    summary says so); other files stay. Prints a summary (before the animation, which comes
    last) and returns 0 (an early stop at the edge of the valid region is reported in the
    summary, not as an error). Bad options raise OptionError (a ValueError) naming the
    option.

    options: the flags of `ccdyn simulate` by their RunOptions field names (files/options.py;
    a flag not given takes the field's default: backend "c", duration DEFAULT_DURATION, out
    "out", figures True, the others off or the robot's), and simulate's own options.
    mass_model, coordinates, damping_model, arcs, slice_inertia: the robot's options (None:
    the defaults, ROBOT_DEFAULTS; with several arcs per section the bending chart, isotropic
    damping and rotating slices, SEVERAL_ARCS_DEFAULTS, which the summary notes; straight-sag
    needs the bending chart; slice_inertia "none" or "disk", the slices' rotation).
    damping: override c of every segment (0 turns damping off; the summary then reports the
    energy drift). simulate_options go to simulate (integrator, method, rtol, ...).
    robot_file: a TOML robot file (Robot.from_file) instead of the paper's robot: the case's
    initial curvatures and planes apply to its sections; an actuated case needs two sections;
    its own options hold unless named here.
    tip_mass: a payload (kg) at the tip; tip_force: a constant force (N, world frame) at the tip.
    point_load: [S, FX, FY, FZ(, MX, MY, MZ)] per load: constant point loads (N, N m, world
    frame) at the stations S (m of rest arc length), added to the robot file's [[loads]].
    obstacle: (kind, numbers) per obstacle (files/options.py, obstacle: "plane", [PX, PY, PZ,
    NX, NY, NZ], ...) the robot touches, added to the robot file's [[obstacles]].
    tension: constant tendon tensions (N, >= 0, one per tendon) for a robot file with
    [[tendons]] (the paper's cases' actuator forces do not apply to tendons).
    progress: simulate's progress option (None: on a terminal after a second; a number: after
    that many seconds); when not False the animation also shows a line per frame.
    """
    from ..backends.c import build
    compiled_before = sum(build.COMPILE_SECONDS.values())
    flags = {f.name for f in run_options_description.flag_fields()}
    run = run_options_description.RunOptions(
        **{name: options.pop(name) for name in list(options) if name in flags})
    simulate_options = options
    named = {key: getattr(run, key) for key in ROBOT_DEFAULTS if getattr(run, key) is not None}
    options, notes = robot_options(case, named, run.robot_file)
    robot, q0, qd0, tau = _case_robot(case, run.backend, options, run.robot_file, run.tension)
    if run.tip_mass is not None:
        robot = robot.with_options(tip_mass=run.tip_mass)
    if run.tip_force is not None:
        simulate_options["tip_wrench"] = np.concatenate([np.asarray(run.tip_force, float),
                                                         np.zeros(3)])
    if run.point_load is not None:   # added to the robot file's [[loads]]
        simulate_options["loads"] = list(robot.loads) + [
            PointLoad(v[0], v[1:4], v[4:7] if len(v) == 7 else (0.0, 0.0, 0.0))
            for v in run.point_load]
    if run.obstacle is not None:   # added to the robot file's [[obstacles]]
        robot = robot.with_options(obstacles=list(robot.obstacles) + [
            run_options_description.make_obstacle(kind, values) for kind, values in run.obstacle])
    if run.damping is not None:
        robot = robot.with_options(segments=[Segment(**{**dataclasses.asdict(s),
                                                        "damping": float(run.damping)})
                                             for s in robot.sections])
    changed = run_options(case, options=options, simulate_options=simulate_options,
                          **dataclasses.asdict(run))
    directory = Path(run.out) / "_".join([case] + [folder for folder, _ in changed])
    replaced = _output_directory(directory, run.out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SimulationStopped)  # reported in the summary
        traj = simulate(robot, q0, qd0, run.duration, actuation=tau, case=case,
                        progress=run.progress, **simulate_options)
    variant = [text for _, text in changed]
    try:
        written = [traj.save(directory / "trajectory.npz"),
                   traj.save(directory / "trajectory.csv")]
        if run.figures:
            from .. import plots
            written += plots.case_figures(traj, robot, directory, variant=variant)
        kept = {Path(p).name for p in written} | (
            {"animation.gif"} if run.figures and run.animation else set())
        removed = remove_stale_files(directory, kept)
    except OSError as exc:
        raise OptionError(f"--out {run.out}: cannot write {directory} "
                          f"({exc.strerror or exc})") from None
    if replaced:
        notes.append(f"replaced the files of an earlier run in {directory}")
    if removed:
        notes.append("removed an earlier run's " + ", ".join(removed)
                     + " (this run does not write them)")
    if run.figures and run.animation:
        notes.append("writing animation.gif next (the last step)")
    if robot.tendons is not None:   # the summary's actuator work and energy: tau_act = -T
        notes.append("tendons: tensions T = " + ",".join(f"{t:g}" for t in tau)
                     + " N; tau_act = -T in the lines above")
        tau = -tau
    if not quiet:
        print(summary(traj, robot, tau, written, notes=notes,
                      compile_seconds=sum(build.COMPILE_SECONDS.values()) - compiled_before),
              flush=True)
    if run.figures and run.animation:
        from .. import plots
        frames_progress = run.progress is not False and (
            run.progress is not None or sys.stderr.isatty())
        try:
            gif = plots.animation(traj, robot, directory / plots.ANIMATION,
                                  progress=frames_progress, variant=variant)
        except OSError as exc:
            raise OptionError(f"--out {run.out}: cannot write {directory} "
                              f"({exc.strerror or exc})") from None
        if not quiet:
            print("wrote:         " + (str(gif) if gif is not None else
                                       "no animation.gif (it needs pillow)"))
    return 0


def remove_stale_files(directory, kept):
    """Remove the files of RUN_FILES in directory that are not in kept (names): what an
    earlier run wrote and this one does not. Returns the names removed; no other file is
    touched."""
    removed = []
    for name in RUN_FILES:
        stale = Path(directory) / name
        if name not in kept and stale.is_file():
            stale.unlink()
            removed.append(name)
    return removed


def robot_options(case, named, robot_file=None):
    """(options, notes): the robot options of a run (for a robot file: those that override
    the file's) from the options named on the command line (named), the case's needs, the
    defaults of several arcs per section (SEVERAL_ARCS_DEFAULTS: with --arcs K > 1, or a
    file of several arcs that does not name them) and ROBOT_DEFAULTS (a robot file's own
    options hold where nothing is named); notes say which defaults several arcs per section
    chose. An option the case cannot use: OptionError."""
    own = {}
    if robot_file is not None:
        from ..files import robotfile
        try:
            own = robotfile.read(robot_file)[1]
        except ValueError as exc:
            raise OptionError(f"--robot {exc}") from None
    required = PAPER_CASES[case].get("coordinates")
    if required and named.get("coordinates", required) != required:
        raise OptionError(f"--coordinates {named['coordinates']}: case {case!r} needs the "
                          f"{required} chart (it starts straight)")
    options = {**named, **({"coordinates": required} if required else {})}
    notes = []
    if np.max({**own, **options}.get("arcs", 1)) > 1:
        # a file written for several arcs keeps its chart and damping; --arcs overrides them
        kept = options if "arcs" in named else {**own, **options}
        chosen = [key for key in SEVERAL_ARCS_DEFAULTS if key not in kept]
        options.update({key: SEVERAL_ARCS_DEFAULTS[key] for key in chosen})
        if chosen:
            said = [SEVERAL_ARCS_NOTES[key] for key in chosen]
            notes.append("several arcs per section: "
                         + (", ".join(said[:-1]) + " and " if len(said) > 1 else "") + said[-1]
                         + " (" + ", ".join(f"--{key.replace('_', '-')}" for key in chosen)
                         + " choose others)")
    if robot_file is None:
        options = {**ROBOT_DEFAULTS, **options}
    return options, notes


def run_options(case, backend="c", options=None, simulate_options=None, **named):
    """Every option of a run that differs from the defaults, in RunOptions' order
    (files/options.py: each field's `folder`), then simulate's own options, as pairs
    (folder part, title phrase): ("arcs4", "4 arcs per section"), ("0.7s", "0.7 s"), ...
    run_name joins the folder parts; the figures' titles list the phrases. options: the
    robot options (robot_options' result); named: the other options by field name
    (robot_file, damping, tip_mass, tip_force, tension, duration, ...);
    simulate_options: simulate's own options (integrator, rtol, ...; tip_wrench is
    tip_force's)."""
    values = {**named, "backend": backend, **(options or {})}
    parts = run_options_description.run_parts(PAPER_CASES[case], values)
    for key, value in sorted((simulate_options or {}).items()):
        if key not in ("tip_wrench", "loads") and value is not None and np.ndim(value) == 0:
            parts.append((f"{key}{value:g}" if isinstance(value, float) else f"{key}{value}",
                          f"{key} {value}"))
    return parts


def run_name(case, backend="c", options=None, simulate_options=None, **named):
    """The output folder of a run: the case followed by every option that differs from the
    defaults (run_options, with the same arguments), e.g.
    "out-of-plane_arcs4_bending_isotropic", "free-fall_numpy_damping0" or "free-fall_0.7s"."""
    return "_".join([case] + [folder for folder, _ in run_options(
        case, backend, options, simulate_options, **named)])


def _output_directory(directory, out):
    """Create the output folder before the run (so that a bad --out fails at once); True
    when it already held a run's files."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OptionError(f"--out {out}: cannot create {directory} ({exc.strerror or exc})") \
            from None
    if not os.access(directory, os.W_OK):
        raise OptionError(f"--out {out}: cannot write to {directory} (permission denied)")
    return (directory / "trajectory.npz").exists()


def _case_robot(case, backend, options, robot_file, tension=None):
    """(robot, q0, qd0, tau_act) of the case for the paper's robot or a robot file; with
    tendons tau_act is the tensions (--tension, default zero)."""
    if tension is not None and robot_file is None:
        raise OptionError("--tension: needs a robot file with [[tendons]] (--robot FILE)")
    if robot_file is None:
        return paper_case(case, backend=backend, **options)
    from ..model.robot import Robot
    spec = PAPER_CASES[case]
    try:
        robot = Robot.from_file(robot_file, backend=backend, **options)
    except ValueError as exc:
        raise OptionError(f"--robot {exc}") from None
    S = len(robot.sections)
    q0 = robot.state_from_curvature([spec.get("kappa", PAPER_KAPPA)] * S, [spec["phi"]] * S)
    tau = np.asarray(spec["tau"], dtype=float)
    if robot.tendons is not None or tension is not None:
        if robot.tendons is None:
            raise OptionError(f"--tension: the robot file {robot_file} has no [[tendons]]")
        if np.any(tau):
            raise OptionError(f"--robot {robot_file}: case {case!r} drives the paper's "
                              f"actuators, which tendons replace; use free-fall or "
                              f"straight-sag with --tension")
        tau = np.zeros(robot.n_actuators) if tension is None else np.asarray(tension, float)
        if tau.shape != (robot.n_actuators,):
            raise OptionError(f"--tension: expected {robot.n_actuators} tensions (one per "
                              f"tendon of {robot_file}), got {tau.size}")
        bad = np.flatnonzero(~(tau >= 0))
        if bad.size:
            raise OptionError(f"--tension: the tension of tendon {bad[0]} must be >= 0 "
                              f"(tension >= 0: a tendon can only pull), got {tau[bad[0]]:g}")
        return robot, q0, np.zeros(robot.n_dof), tau
    if S != 2:
        if np.any(tau):
            raise OptionError(f"--robot {robot_file}: case {case!r} actuates two sections; "
                              f"the file has {S}")
        tau = np.zeros(robot.n_actuators)
    return robot, q0, np.zeros(robot.n_dof), tau


def _tolerance(value):
    return f"{value:g}" if isinstance(value, (int, float)) else "per-component"


def tip_speed(robot, q, qd):
    """|d/dt tip position| (m/s) at the state (q, qd): a central difference along qd."""
    q, qd = np.asarray(q, float), np.asarray(qd, float)
    if not (np.isfinite(q).all() and np.isfinite(qd).all()):
        return float("nan")
    norm = float(np.linalg.norm(qd))
    if norm == 0:
        return 0.0
    h = 1e-6 / norm
    return float(np.linalg.norm(robot.tip_position(q + h * qd)
                                - robot.tip_position(q - h * qd)) / (2 * h))


def _final_segment_lines(robot, qf):
    """One line per arc of the final state, named "section s" or "section s, arc a"."""
    from ..plots import segment_labels
    labels = segment_labels(robot.n_segments, robot.arcs)
    width = max(len(label) for label in labels) + 8
    lines = []
    bending = getattr(robot, "coordinates", "paper") == "bending"
    for i, label in enumerate(labels):
        a, b, c = qf[3 * i:3 * i + 3]
        head = f"final {label}:".ljust(width)
        if bending:   # (tx, ty, L): straight is an ordinary state
            theta = float(np.hypot(a, b))
            lines.append(f"{head}tx = {a:.6g} rad, ty = {b:.6g} rad, L = {c:.6g} m "
                         f"(theta = {theta:.6g} rad, kappa = {theta / c:.6g} 1/m)")
        else:
            lines.append(f"{head}theta = {a:.6g} rad, r = {b:.6g} m (kappa = {1 / b:.6g} 1/m),"
                         f" phi = {c:.6g} rad, length = {a * b:.6g} m")
    return lines


def summary(traj, robot, tau_act, written=(), notes=(), compile_seconds=0.0):
    """The text `ccdyn simulate` prints. robot: the robot simulated (its sections and arcs);
    notes: lines about the run's options; compile_seconds: time spent compiling."""
    t_end = float(traj.t[-1]) if len(traj.t) else 0.0
    solver = traj.solver or {}
    integrator = solver.get("integrator", "solve_ivp")
    several = max(robot.arcs) > 1
    compile_text = f"compile (once): {compile_seconds:.1f} s; " if compile_seconds > 0 else ""
    lines = [f"case:          {traj.case}  ({PAPER_CASES.get(traj.case, {}).get('description', '')})",
             f"backend:       {robot.backend}",
             f"coordinates:   {getattr(robot, 'coordinates', 'paper')} chart, damping model "
             f"{getattr(robot, 'damping_model', 'paper')}"
             + (f", {list(robot.arcs)} arcs per section" if several else ""),
             f"mass model:    {robot.mass_model}"
             + (f", slice inertia {robot.slice_inertia}"
                if getattr(robot, "slice_inertia", "none") != "none" else ""),
             f"solver:        {solver.get('method')} rtol={_tolerance(solver.get('rtol'))} "
             f"atol={_tolerance(solver.get('atol'))} ({integrator}"
             + (f", SUNDIALS {solver['sundials']}" if solver.get("sundials") else "")
             + (f", {solver['jacobian']} Jacobian" if solver.get("jacobian") else "") + ")",
             f"simulated:     {t_end:.4g} s of {traj.duration:g} s requested; "
             f"status {traj.status}: {traj.message}",
             f"wall time:     {compile_text}run: {traj.wall_time:.3f} s  ({traj.n_rhs} rhs "
             f"evaluations, {traj.n_steps} steps)",
             f"real time:     {traj.real_time_factor:.3g} x real time"
             + ("  (faster than real time)" if traj.real_time_factor > 1
                else "  (slower than real time)")]
    if len(traj.t):
        lines += _final_segment_lines(robot, traj.q[-1])
        speed = tip_speed(robot, traj.q[-1], traj.qd[-1])
        lines.append(f"tip speed:     {speed:.3g} m/s at the end")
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
    for note in list(notes) + list(traj.notes or ()):
        lines.append(f"note:          {note}")
    if written:
        lines.append("wrote:         " + "\n               ".join(str(p) for p in written))
    return "\n".join(lines)
