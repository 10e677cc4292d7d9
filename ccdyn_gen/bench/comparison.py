"""ccdyn beside a MuJoCo hinge chain and PyElastica rods, at equal accuracy, in one run
(``ccdyn bench --only comparison``; the section ``comparison`` of ``ccdyn bench``).

The case is the release of the Cosserat comparison (docs/cosserat.md): the paper's robot
(Table 1, two sections, EI = K / L0) clamped at the base with its tangent horizontal along
+z, straight and at rest, released under gravity (-y) for 1 s, with Kelvin-Voigt bending
damping c = 0.002 ("light") and Table 1's c = 0.05 N m^3 s per section ("table1"). Rows:

- ccdyn, k arcs per section (the study's robot: bending chart, isotropic damping, c/k per
  arc), with slice_inertia "none" (the paper's assumption A5) and "disk" (rotating slices),
  on simulate's defaults and with the defaults' rtol (1.5e-5) loosened to 4e-5 and 1e-4 or
  tightened to 5e-6, 5e-7 and 1e-8 (SETTINGS: simulate(..., rtol=...) keeps the method and
  the absolute tolerances that the defaults choose; at 1e-8 the absolute tolerances set the
  steps): a factor of about 3 between neighbours, as the chains' time steps below; and the
  fourth-order ESDIRK (method="esdirk4", the defaults' tolerances at rtol 3e-4, 1e-4, 1.5e-5,
  5e-6 and 5e-7, and at rtol 3e-4 with the absolute tolerances times 10);
- a MuJoCo hinge chain of N elements at time step dt (bench/mujoco_chain.py; the ``mujoco``
  extra; skipped with a note when it is absent), planar (one hinge per joint, in the plane
  of the release: the cheapest chain for this case, so the strictest comparison) and with
  two hinges per joint (bending in any plane, as ccdyn's arcs);
- PyElastica rods of n elements (the study's rod, docs/studies/cosserat.py; the
  ``cosserat`` extra and the studies of an editable install; skipped with a note otherwise).

Each row: x real time (1 s over the median wall time of several runs; ccdyn's simulate call,
MuJoCo's mj_step loop, PyElastica's stepping) and the tip error: the largest Euclidean
distance over the run, every 5 ms, of the tip from the converged rod's (rod_reference.json,
made once by bench/comparison_reference.py). Then the criterion of the issue: for every
MuJoCo row with an error under 1 mm (light) or 0.2 mm (table1), ccdyn's fastest row with an
equal or smaller error, and how many times faster it is (the aim: 3x).
"""
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from ..model.robot import Robot
from ..model.segment import Segment
from ..simulation.solvers.policy import stiff_tolerances

REFERENCE = Path(__file__).with_name("rod_reference.json")
DAMPINGS = {"light": 0.002, "table1": 0.05}   # N m^3 s per section
#: MuJoCo rows under these tip errors (m) are the ones ccdyn must beat by SPEEDUP
ERROR_LIMITS = {"light": 1e-3, "table1": 0.2e-3}
SPEEDUP = 3.0
#: the ccdyn rows' settings: simulate(..., **SETTINGS[name]); a looser rtol is faster where
#: the arcs' own error dominates, a tighter one reaches the model's error at 12 and 16 arcs
#: (at 1e-8 the defaults' absolute tolerances, 1e-8 m or rad and 1e-6 per s, set the steps)
#: A setting that names a method runs it under the stiff default's tolerances at its rtol
#: (simulate.stiff_tolerances; "esdirk4": the fourth-order ESDIRK at the default's 1.5e-5),
#: their absolute tolerances times atol_factor where it has one ("atol x10": 1e-7 on the
#: coordinates, 1e-5 on the rates; at rtol 3e-4 the rates' atol sets the steps of the
#: release's first 0.03 s, a bending wave running from the clamp to the tip).
SETTINGS = {"rtol 1e-4": dict(rtol=1e-4), "rtol 4e-5": dict(rtol=4e-5), "defaults": {},
            "rtol 5e-6": dict(rtol=5e-6), "rtol 5e-7": dict(rtol=5e-7),
            "rtol 1e-8": dict(rtol=1e-8),
            "esdirk4, rtol 3e-4": dict(method="esdirk4", rtol=3e-4),
            "esdirk4, rtol 3e-4, atol x10": dict(method="esdirk4", rtol=3e-4, atol_factor=10.0),
            "esdirk4, rtol 1e-4": dict(method="esdirk4", rtol=1e-4),
            "esdirk4": dict(method="esdirk4"),
            "esdirk4, rtol 5e-6": dict(method="esdirk4", rtol=5e-6),
            "esdirk4, rtol 5e-7": dict(method="esdirk4", rtol=5e-7)}


def setting_options(robot, setting):
    """simulate's keywords of a setting for this robot: SETTINGS[setting], with the stiff
    default's tolerances where it names a method (times its atol_factor, if any)."""
    options = dict(SETTINGS[setting])
    factor = options.pop("atol_factor", None)
    if "method" in options:
        options.update(stiff_tolerances(robot, options.get("rtol")))
    if factor is not None:
        options["atol"] = factor * np.asarray(options["atol"], dtype=float)
    return options


FULL = dict(arcs=(4, 6, 8, 12, 16), slice_inertia=("none", "disk"), settings=tuple(SETTINGS),
            chains=((10, 2.5e-3, "x"), (10, 1e-3, "x"), (20, 2.5e-3, "x"), (20, 1e-3, "x"),
                    (40, 1e-3, "x"), (40, 5e-4, "x"), (40, 2.5e-4, "x"), (80, 2.5e-4, "x"),
                    (20, 1e-3, "xy"), (40, 1e-3, "xy"), (40, 5e-4, "xy")),
            rods=(50,), duration=1.0, repeat=3)
#: --full: also the finer rods (a minute or more each)
FULL_RODS = (50, 100, 200)
QUICK = dict(arcs=(2,), slice_inertia=("none", "disk"), settings=("defaults",),
             chains=((10, 2.5e-3, "x"),), rods=(), duration=0.1, repeat=1)
#: the runs of one row stop early once they have taken this long (s; at least one run)
TIME_BUDGET = 15.0


def reference(path=REFERENCE):
    """The converged rod: {damping name: (t (K,), tip (K, 3))} and the stored statics."""
    data = json.loads(Path(path).read_text())
    tips = {name: (np.asarray(d["t"], float), np.asarray(d["tip"], float))
            for name, d in data["dampings"].items()}
    return tips, data.get("statics")


def tip_error(tip, ref_tip):
    """The largest Euclidean distance (m) between two tip tracks at the same times."""
    tip = np.asarray(tip, float)
    if tip.shape != ref_tip.shape:
        raise ValueError(f"tip: shape {tip.shape} does not match the reference's "
                         f"{ref_tip.shape}")
    return float(np.max(np.linalg.norm(tip - ref_tip, axis=1)))


def _timed(run, repeat):
    """Median wall time of up to `repeat` calls of run() -> (wall, result), fewer once they
    have taken TIME_BUDGET s; returns (median wall, last result, runs)."""
    walls = []
    result = None
    spent = 0.0
    while len(walls) < repeat and (not walls or spent < TIME_BUDGET):
        wall, result = run()
        walls.append(wall)
        spent += wall
    return float(np.median(walls)), result, len(walls)


# ---- ccdyn -----------------------------------------------------------------------------------
def ccdyn_robot(arcs, damping, slice_inertia="none"):
    """The study's robot (docs/studies/cosserat.py, ccdyn_robot) with k arcs per section."""
    return Robot([Segment.paper(damping=damping)] * 2, arcs=arcs, coordinates="bending",
                 damping_model="isotropic",
                 slice_inertia=slice_inertia, backend="c")


def ccdyn_runner(arcs, slice_inertia, setting, damping, t_ref):
    """(run, robot): run() -> (wall s, Trajectory) of one ccdyn row's release on that robot,
    warmed up (built, loaded)."""
    robot = ccdyn_robot(arcs, damping, slice_inertia)
    u0 = robot.state_from_curvature(0.0, 0.0)   # straight, rest lengths
    options = setting_options(robot, setting)
    robot.simulate(u0, None, 2e-3, progress=False, **options)   # warm-up (build, load)

    def run():
        start = time.perf_counter()
        traj = robot.simulate(u0, None, float(t_ref[-1]), t_eval=t_ref, progress=False,
                              **options)
        return time.perf_counter() - start, traj
    return run, robot


def ccdyn_row(arcs, slice_inertia, setting, damping, t_ref, repeat):
    run, robot = ccdyn_runner(arcs, slice_inertia, setting, damping, t_ref)
    wall, traj, runs = _timed(run, repeat)
    if traj.status != 0 or traj.t.size != t_ref.size:
        raise FloatingPointError(f"the run stopped at t = {traj.t[-1]:.4g} s (status "
                                 f"{traj.status}: {traj.message})")
    method = traj.solver.get("method") if isinstance(traj.solver, dict) else None
    return dict(wall=wall, runs=runs, steps=traj.n_steps, tip=robot.tip_position(traj.q),
                note=method)


# ---- MuJoCo ----------------------------------------------------------------------------------
def chain_runner(n, dt, hinges, damping, t_ref):
    """run() -> (wall s of the stepping, tip (K, 3)) of one chain row's release, warmed up."""
    from . import mujoco_chain
    duration = float(t_ref[-1])
    sample = float(t_ref[1] - t_ref[0])

    def run():
        t, tip, wall = mujoco_chain.release(n, dt, damping, duration, sample, hinges=hinges)
        return wall, tip

    mujoco_chain.release(n, dt, damping, sample, sample, hinges=hinges)   # warm-up
    return run


def chain_row(n, dt, hinges, damping, t_ref, repeat):
    duration = float(t_ref[-1])
    run = chain_runner(n, dt, hinges, damping, t_ref)
    wall, tip, runs = _timed(run, repeat)
    return dict(wall=wall, runs=runs, steps=int(round(duration / dt)), tip=tip,
                note="implicitfast")


def have_mujoco():
    """None when mujoco imports, else the reason it does not (one line)."""
    try:
        import mujoco  # noqa: F401
    except ImportError as exc:
        return f"mujoco is not installed ({exc}): pip install 'ccdyn[mujoco]'"
    return None


# ---- PyElastica ------------------------------------------------------------------------------
def have_rod():
    """None when the study's PyElastica rod can run, else why not (one line)."""
    try:
        import elastica  # noqa: F401
    except ImportError as exc:
        return f"PyElastica is not installed ({exc}): pip install 'ccdyn[cosserat]'"
    try:
        from ccdyn_studies import cosserat  # noqa: F401
    except ImportError as exc:
        return f"the studies (docs/studies) are not installed ({exc}): an editable install"
    return None


def rod_row(n, damping, t_ref):
    from ccdyn_studies import cosserat as study
    EI = study.VARIANTS["paper"]["EI"]
    dt = study._time_step(study.rod_stable_step(n, EI))
    sim, rod = study.rod_simulation(n, EI, dt, damping,
                                    shear_modulus=study.TRANSIENT_SHEAR_MODULUS)
    duration = float(t_ref[-1])
    t, tip, wall = study.run_rod(sim, rod, duration, dt)
    every = int(round((t_ref[1] - t_ref[0]) / study.SAMPLE))
    return dict(wall=wall, runs=1, steps=int(round(duration / dt)), tip=tip[::every],
                note=f"PositionVerlet, dt {dt:.3g} s")


# ---- the table -------------------------------------------------------------------------------
def configurations(config, full=False):
    """The rows to run: (kind, label, parameters)."""
    rows = []
    for k in config["arcs"]:
        for si in config["slice_inertia"]:
            for setting in config["settings"]:
                label = f"ccdyn, {k} arc{'s' if k != 1 else ''} per section" + (
                    ', slice_inertia="disk"' if si == "disk" else "") + f", {setting}"
                rows.append(("ccdyn", label, dict(arcs=k, slice_inertia=si, setting=setting)))
    for n, dt, hinges in config["chains"]:
        kind = "planar" if hinges == "x" else "2 hinges per joint"
        rows.append(("mujoco", f"MuJoCo hinge chain ({kind}), N = {n}, dt {dt * 1e3:g} ms",
                     dict(n=n, dt=dt, hinges=hinges)))
    for n in (FULL_RODS if full and config["rods"] else config["rods"]):
        rows.append(("rod", f"PyElastica rod, {n} elements", dict(n=n)))
    return rows


def measure(config, full=False, path=REFERENCE, log=None):
    """Every row of the comparison at both dampings: a list of dicts (kind, label, and per
    damping name: real_time, error (m), steps, runs, note; or skipped: the reason)."""
    tips, _ = reference(path)
    duration = config["duration"]
    missing = {"mujoco": have_mujoco(), "rod": have_rod(), "ccdyn": None}
    rows = []
    for kind, label, params in configurations(config, full):
        row = dict(kind=kind, label=label, **params)
        rows.append(row)
        if missing[kind]:
            row["skipped"] = missing[kind]
            continue
        for name, c in DAMPINGS.items():
            t_all, tip_all = tips[name]
            keep = t_all <= duration + 1e-9
            t_ref, ref = t_all[keep], tip_all[keep]
            try:
                if kind == "ccdyn":
                    out = ccdyn_row(params["arcs"], params["slice_inertia"], params["setting"],
                                    c, t_ref, config["repeat"])
                elif kind == "mujoco":
                    out = chain_row(params["n"], params["dt"], params["hinges"], c, t_ref,
                                    config["repeat"])
                else:
                    out = rod_row(params["n"], c, t_ref)
            except (ValueError, FloatingPointError) as exc:   # a setting that does not apply
                row[name] = dict(failed=str(exc).split("\n")[0])
                continue
            tip = out.pop("tip")
            row[name] = dict(real_time=duration / out["wall"], error=tip_error(tip, ref),
                             **out)
            if log:
                log(f"{label}, {name}: {row[name]['real_time']:.3g}x real time, "
                    f"{row[name]['error'] * 1e3:.3f} mm")
    return rows


def _cell(entry):
    if entry is None:
        return "-", "-"
    if "failed" in entry:
        return "n/a", "n/a"
    return f"{entry['real_time']:.3g}x", f"{entry['error'] * 1e3:.2f}"


def table(rows):
    """The markdown table of measure()'s rows and the notes of the skipped or failed ones."""
    lines = ["| model | light: x real time | light: tip error (mm) | table1: x real time | "
             "table1: tip error (mm) | steps, light / table1 | method |",
             "|---|---:|---:|---:|---:|---:|---|"]
    notes = {}   # a note: the rows it applies to
    for row in rows:
        if "skipped" in row:
            notes.setdefault(row["skipped"], [])
            continue
        cells = [c for name in DAMPINGS for c in _cell(row.get(name))]
        steps = " / ".join(str(row[name].get("steps", "-")) if name in row else "-"
                           for name in DAMPINGS)
        methods = list(dict.fromkeys(str(row[name].get("note")) for name in DAMPINGS
                                     if "note" in row.get(name, {})))
        lines.append(f"| {row['label']} | " + " | ".join(cells) + f" | {steps} | "
                     + (" / ".join(methods) or "-") + " |")
        for name in DAMPINGS:
            if "failed" in row.get(name, {}):
                notes.setdefault(f"n/a: {row[name]['failed']}", []).append(
                    f"{row['label']} ({name})")
    return "\n".join(lines), [note + (": " + "; ".join(labels) if labels else "")
                               for note, labels in notes.items()]


#: the verdict's paired timing: the table's CANDIDATES fastest ccdyn rows as accurate as a
#: chain, each timed against the chain in PAIRED_ROUNDS rounds of a block of BLOCK runs of
#: the chain then a block of BLOCK runs of the ccdyn row; a block's time is the median of its
#: runs after the first (which refills the caches the other's block emptied), a round's ratio
#: chain block / ccdyn block, and the pair's ratio the median of its rounds. The table's rows
#: run one after another, minutes apart on a whole `ccdyn bench`, so a change of the
#: machine's load between them moves their ratio (a row by 1.6 times between two runs of the
#: bench on this 2-CPU machine); the rounds see the same load. Single runs alternating
#: instead cost ccdyn 8 to 23 % (cold
#: caches after each chain run: its generated kernels are the larger code).
CANDIDATES = 3
PAIRED_ROUNDS = 7
BLOCK = 3


def paired_ratio(chain_run, ccdyn_run, rounds=PAIRED_ROUNDS, block=BLOCK):
    """The median over `rounds` of (chain block time / ccdyn block time), each block `block`
    runs in a row and its time the median of all but its first run."""
    def block_time(run):
        walls = [run()[0] for _ in range(block)]
        return float(np.median(walls[1:] if block > 1 else walls))
    ratios = []
    for _ in range(rounds):
        chain_wall = block_time(chain_run)
        ratios.append(chain_wall / block_time(ccdyn_run))
    return float(np.median(ratios))


def verdict(rows, paired=None):
    """For every MuJoCo row under ERROR_LIMITS: ccdyn's fastest row with an equal or smaller
    error and the speed ratio: the table's, or with paired(chain_row, ccdyn_row, damping) ->
    ratio (paired_ratio of their runs) the largest paired ratio of the CANDIDATES fastest such
    rows. Returns (lines, met: whether every ratio >= SPEEDUP, or None when there was no
    MuJoCo row to compare with)."""
    lines = []
    met = None
    for name, limit in ERROR_LIMITS.items():
        chains = [r for r in rows if r["kind"] == "mujoco" and "real_time" in r.get(name, {})
                  and r[name]["error"] < limit]
        ccdyn = [r for r in rows if r["kind"] == "ccdyn" and "real_time" in r.get(name, {})]
        for chain in chains:
            err = chain[name]["error"]
            better = [r for r in ccdyn if r[name]["error"] <= err]
            head = (f"{name}: {chain['label']} ({err * 1e3:.2f} mm, "
                    f"{chain[name]['real_time']:.3g}x real time)")
            if not better:
                lines.append(f"{head}: no ccdyn row is as accurate: not met")
                met = False
                continue
            how = ""
            if paired is None:
                best = max(better, key=lambda r: r[name]["real_time"])
                ratio = best[name]["real_time"] / chain[name]["real_time"]
            else:
                fastest = sorted(better, key=lambda r: -r[name]["real_time"])[:CANDIDATES]
                ratio, best = max(((paired(chain, r, name), r) for r in fastest),
                                  key=lambda pair: pair[0])
                how = (f", paired (the median of {PAIRED_ROUNDS} rounds of {BLOCK} runs of "
                       f"each in turn, the best of the table's {len(fastest)} fastest as "
                       "accurate)")
            ok = ratio >= SPEEDUP
            met = ok if met is None else (met and ok)
            shown = f"{ratio:.3g}"
            if not ok and float(shown) >= SPEEDUP:   # 2.997 is not "3 times" when unmet
                shown = f"{ratio:.4f}".rstrip("0")
            table_speed = f"{best[name]['real_time']:.3g}x" + (" in the table" if how else "")
            lines.append(f"{head}: fastest ccdyn at an equal or smaller error is "
                         f"{best['label']} ({best[name]['error'] * 1e3:.2f} mm, "
                         f"{table_speed}): {shown} times as fast{how} "
                         f"({'met' if ok else 'not met'}: {SPEEDUP:g} asked)")
    return lines, met


def chain_check(ns=(10, 20, 40), path=REFERENCE, hinges="x"):
    """The MuJoCo chain's static sag and first two bending frequencies beside the converged
    rod's: (lines, results); lines empty when mujoco is absent."""
    if have_mujoco():
        return [], []
    from . import mujoco_chain
    _, statics = reference(path)
    results = [mujoco_chain.statics_and_modes(n, hinges) for n in ns]
    lines = []
    if statics:
        lines.append(f"converged rod: tip sag {statics['tip_y'] * 1e3:.2f} mm, f1 "
                     f"{statics['f_bend'][0]:.4f} Hz, f2 {statics['f_bend'][1]:.3f} Hz")
    for r in results:
        rel = ""
        if statics:
            rel = (f" ({r['tip_y'] / statics['tip_y'] - 1:+.2%}, "
                   f"{r['f_bend'][0] / statics['f_bend'][0] - 1:+.2%}, "
                   f"{r['f_bend'][1] / statics['f_bend'][1] - 1:+.2%})")
        lines.append(f"MuJoCo chain ({'planar' if hinges == 'x' else '2 hinges per joint'}), "
                     f"N = {r['n']}: tip sag {r['tip_y'] * 1e3:.2f} mm, f1 "
                     f"{r['f_bend'][0]:.4f} Hz, f2 {r['f_bend'][1]:.3f} Hz{rel}")
    return lines, results


def _load():
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None


def _progress(line):
    print(f"ccdyn bench: {line}", file=sys.stderr, flush=True)


def _pairing(config, path):
    """paired(chain_row, ccdyn_row, damping) for verdict: paired_ratio of the two rows' runs
    (each row's runner made once)."""
    tips, _ = reference(path)
    runners = {}

    def runner(row, name):
        key = (row["label"], name)
        if key not in runners:
            t_all, _ = tips[name]
            t_ref = t_all[t_all <= config["duration"] + 1e-9]
            if row["kind"] == "ccdyn":
                runners[key] = ccdyn_runner(row["arcs"], row["slice_inertia"], row["setting"],
                                            DAMPINGS[name], t_ref)[0]
            else:
                runners[key] = chain_runner(row["n"], row["dt"], row["hinges"],
                                            DAMPINGS[name], t_ref)
        return runners[key]

    def paired(chain, ccdyn, name):
        return paired_ratio(runner(chain, name), runner(ccdyn, name))
    return paired


def main(quick=False, full=False, file=sys.stdout, config=None, path=REFERENCE,
         progress=_progress):
    """Print the comparison: the table, its notes, the MuJoCo chain's check and the
    verdict; each row's result also as a line to `progress` (default: stderr) as it comes.
    Returns {"rows", "verdict", "met", "check"}."""
    config = dict(QUICK if quick else FULL) if config is None else config
    load_before = _load()
    print(f"The release of docs/cosserat.md ({config['duration']:g} s, straight and "
          "horizontal, at rest, under gravity); x real time = simulated over wall seconds "
          f"(median of up to {config['repeat']} runs); tip error = the largest distance of "
          "the tip from the converged Cosserat rod's, every 5 ms "
          "(ccdyn_gen/bench/rod_reference.json):\n", file=file)
    rows = measure(config, full, path, log=progress)
    text, notes = table(rows)
    print(text, file=file)
    for note in notes:
        print(f"\n({note})", file=file)
    check_lines, check = ([], []) if quick else chain_check(path=path)
    if check_lines:
        print("\nThe MuJoCo chain's statics and in-plane bending frequencies (linearized at "
              "the sag) against the converged rod's:\n", file=file)
        for line in check_lines:
            print(f"- {line}", file=file)
    lines, met = verdict(rows, paired=_pairing(config, path))
    print(f"\nFor every MuJoCo row under {ERROR_LIMITS['light'] * 1e3:g} mm (light) or "
          f"{ERROR_LIMITS['table1'] * 1e3:g} mm (table1), ccdyn's fastest row with an equal "
          "or smaller error:\n", file=file)
    for line in lines or ["(no MuJoCo row under these errors)"]:
        print(f"- {line}", file=file)
    if met is not None:
        print(f"\ncriterion ({SPEEDUP:g} times as fast at equal accuracy): "
              f"{'met' if met else 'not met'}", file=file)
    if load_before is not None:
        print(f"\n(load average {load_before:.1f} at the start of the comparison, "
              f"{_load():.1f} at its end, on {os.cpu_count()} CPUs: the speeds are wall "
              "time and scale with the machine's load)", file=file)
    file.flush()
    return dict(rows=rows, verdict=lines, met=met, check=check)


if __name__ == "__main__":
    main(quick="--quick" in sys.argv[1:], full="--full" in sys.argv[1:])
