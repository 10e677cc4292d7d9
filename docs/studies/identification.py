"""The studies behind docs/identification.md.

    python -m ccdyn_studies.identification rod        # the rod's release data (PyElastica)
    python -m ccdyn_studies.identification synthetic  # the noise table (ccdyn only)
    python -m ccdyn_studies.identification windows    # the equation error's smoothing window
    python -m ccdyn_studies.identification example    # the worked example on the rod data

rod: a PyElastica Cosserat rod with the paper robot's matched properties (the rod of
docs/studies/cosserat.py: EI = K/L0, EA, mass per length, 100 elements, light Kelvin-Voigt
bending damping c = 0.002 per section) released from straight at rest under gravity for 1 s,
twice: with the base horizontal (the motion to fit) and with the base tilted 45 degrees up
(the motion to predict). Its shape is read every 2 ms (500 Hz) as the coordinates of a
robot of 2 sections of ARCS arcs each in the bending chart: for the arc between rest arc
lengths s_a and s_b, ty = the rod's tangent angle change from s_a to s_b (in the vertical
plane; tx = 0) and L = the rod's length between them. Written to docs/data/rod_release.npz.

synthetic: the paper's robot in the bending chart with isotropic damping and other K and c
per section, driven by a time-varying actuation for 3 s, sampled at 500 Hz, Gaussian noise on
q; identify started from the paper's values, equation error against output error. Written to
docs/identification_results.json (and printed as the table of docs/identification.md).
"""
import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

from ccdyn_gen import Robot, Segment

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "data" / "rod_release.npz"
RESULTS = ROOT / "docs" / "identification_results.json"

# ---- the rod data --------------------------------------------------------------------------
ARCS = 2                 # arcs per section of the robot the rod's shape is read as
ROD_ELEMENTS = 100
ROD_DAMPING = 0.002      # c per section, the "light" damping of docs/cosserat.md
DURATION = 1.0
SAMPLE = 2e-3            # 500 Hz
TILT = math.radians(45)  # the second motion: base tangent 45 degrees above horizontal


def gravity_for_tilt(tilt, g=9.8067):
    """Gravity in the base frame (y up at tilt 0, z the base tangent) of a base pitched up by
    `tilt` about x."""
    return (0.0, -g * math.cos(tilt), -g * math.sin(tilt))


def arc_coordinates(positions, arcs_total):
    """Bending-chart coordinates (3 per arc) of a planar rod's node positions (3, n + 1)
    (the rod along z at rest, bending in the y-z plane): ty = tangent angle change over the
    arc, tx = 0, L = the arc's length; the arcs split the rod's nodes equally."""
    d = np.diff(positions, axis=1)
    lengths = np.linalg.norm(d, axis=0)
    angle = np.arctan2(d[1], d[2])                  # element tangent angle, up positive
    n = d.shape[1]
    edges = np.linspace(0, n, arcs_total + 1).round().astype(int)
    node_angle = np.empty(n + 1)
    node_angle[0] = 0.0                             # the clamp
    node_angle[1:-1] = 0.5 * (angle[1:] + angle[:-1])
    node_angle[-1] = angle[-1]
    u = np.zeros(3 * arcs_total)
    for j in range(arcs_total):
        a, b = edges[j], edges[j + 1]
        u[3 * j + 1] = node_angle[b] - node_angle[a]
        u[3 * j + 2] = lengths[a:b].sum()
    return u


def rod_release(tilt, n_elements=ROD_ELEMENTS, duration=DURATION):
    """(t, q (K, 3 * 2 * ARCS), tip (K, 3)) of the rod's release at this tilt."""
    from ccdyn_studies import cosserat as cs
    ea = cs._elastica()

    class Simulator(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
        pass

    EI = cs.VARIANTS["paper"]["EI"]
    dt = cs._time_step(cs.rod_stable_step(n_elements, EI))
    dt = SAMPLE / math.ceil(SAMPLE / dt)
    sim = Simulator()
    rod = cs.make_rod(n_elements, EI, cs.TRANSIENT_SHEAR_MODULUS)
    sim.append(rod)
    sim.constrain(rod).using(ea.OneEndFixedBC, constrained_position_idx=(0,),
                             constrained_director_idx=(0,))
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array(gravity_for_tilt(tilt)))
    sim.dampen(rod).using(cs.kelvin_voigt_damper(), time_step=dt,
                          damping_per_length=ROD_DAMPING / cs.REST_LENGTH, fixed_elements=1)
    sim.finalize()
    stepper = ea.PositionVerlet()
    per_sample = int(round(SAMPLE / dt))
    samples = int(round(duration / SAMPLE))
    qs, tips = [arc_coordinates(rod.position_collection, 2 * ARCS)], \
        [rod.position_collection[:, -1].copy()]
    t = np.float64(0.0)
    for _ in range(samples):
        for _ in range(per_sample):
            t = stepper.step(sim, t, np.float64(dt))
        qs.append(arc_coordinates(rod.position_collection, 2 * ARCS))
        tips.append(rod.position_collection[:, -1].copy())
    q, tips = np.array(qs), np.array(tips)
    if not np.isfinite(q).all():
        raise FloatingPointError("PyElastica run diverged")
    return np.arange(samples + 1) * SAMPLE, q, tips, dt


def write_rod_data(path=DATA, log=print):
    from ccdyn_studies import cosserat as cs
    out = {}
    for name, tilt in (("release", 0.0), ("tilted", TILT)):
        t0 = time.perf_counter()
        t, q, tip, dt = rod_release(tilt)
        log(f"rod {name}: {len(t)} samples, dt {dt:.3g} s, {time.perf_counter() - t0:.1f} s")
        out[f"q_{name}"], out[f"tip_{name}"] = q, tip[:, 1:]
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, t=t, **out, arcs=ARCS, rod_elements=ROD_ELEMENTS,
                        damping=ROD_DAMPING, tilt=TILT, rod_dt=dt,
                        pyelastica=str(cs.pyelastica_version()))
    log(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB)")


# ---- the worked example --------------------------------------------------------------------
def rod_robot(tilt=0.0, arcs=ARCS, **values):
    """The paper's robot as the rod's k-arc model (docs/cosserat.md): bending chart,
    isotropic damping, c = ROD_DAMPING per section, gravity for the base's tilt."""
    section = Segment.paper(damping=ROD_DAMPING, **values)
    return Robot([section] * 2, arcs=arcs, coordinates="bending", damping_model="isotropic",
                 gravity=gravity_for_tilt(tilt))


def rod_data(arcs=ARCS, path=DATA):
    """(t, {motion: q}, {motion: tip (K, 2)}) of the stored rod data, read as sections of
    `arcs` arcs (a divisor of ARCS: neighbouring arcs merged, ty and L added)."""
    data = np.load(path)
    if ARCS % arcs:
        raise ValueError(f"arcs must divide {ARCS}")
    merge = ARCS // arcs
    qs = {}
    for motion in ("release", "tilted"):
        q = data[f"q_{motion}"]
        q = q.reshape(len(q), -1, merge, 3).sum(axis=2).reshape(len(q), -1)
        qs[motion] = q
    return data["t"], qs, {m: data[f"tip_{m}"] for m in qs}


#: the example weights every coordinate alike (rad and m): the default noise estimate would
#: weight the rod's barely stretching lengths most, which the arcs' axial model does not match
EXAMPLE_NOISE = 1e-4


def example(arcs_list=(1, 2), log=print):
    """Fit K and c per section to the horizontal release, predict the tilted one."""
    from ccdyn_gen import identify
    out = {}
    for arcs in arcs_list:
        t, qs, tips = rod_data(arcs)
        start = rod_robot(arcs=arcs)
        t0 = time.perf_counter()
        fit = identify(start, t, qs["release"], parameters=("bending_stiffness", "damping"),
                       qd0=np.zeros(start.n_dof), noise=EXAMPLE_NOISE)
        wall = time.perf_counter() - t0
        log(f"k = {arcs}:\n" + fit.report())
        res = dict(values=fit.values, std=fit.std, start=fit.start, wall=wall,
                   residual_fit=fit.residual.tolist())
        for label, robot in (("paper values", start), ("fitted", fit.robot)):
            for motion, tilt in (("release", 0.0), ("tilted", TILT)):
                res[f"{label}/{motion}"] = prediction_error(robot, tilt, t, qs[motion],
                                                            tips[motion])
                log(f"k = {arcs}, {label:12s}, {motion:8s}: largest tip distance from the rod "
                    f"{1e3 * res[f'{label}/{motion}']['tip_max']:.2f} mm, rms "
                    f"{1e3 * res[f'{label}/{motion}']['tip_rms']:.2f} mm")
        out[str(arcs)] = res
    return out


def prediction_error(robot, tilt, t, q, tip):
    """The robot released like the rod (same start, at rest, gravity for the tilt): its tip's
    largest and rms distance from the rod's (m)."""
    model = robot.with_options(gravity=gravity_for_tilt(tilt))
    traj = model.simulate(q[0], np.zeros(model.n_dof), t[-1], t_eval=t)
    d = np.linalg.norm(model.tip_position(traj.q)[:, 1:] - tip, axis=1)
    return dict(tip_max=float(d.max()), tip_rms=float(np.sqrt(np.mean(d ** 2))))


# ---- the synthetic table -------------------------------------------------------------------
TRUTH = ((0.30, 0.040), (0.20, 0.065))    # (K, c) of the two sections
NOISE_LEVELS = (0.0, 2e-5, 1e-4, 5e-4)
RATES = (100, 500, 1000)


def synthetic_case(duration=3.0):
    paper = Robot.paper(coordinates="bending", damping_model="isotropic")
    truth = paper.with_options(segments=[Segment.paper(bending_stiffness=K, damping=c)
                                         for K, c in TRUTH])
    q0 = truth.state_from_curvature([2.0, 1.0], [0.3, -0.5])
    qd0 = np.array([0.5, -0.3, 0.0, 0.2, 0.4, 0.0])
    return paper, truth, q0, qd0, duration


def actuation(t, q, qd):
    """The time-varying actuation of the synthetic motion (N, three per section)."""
    return np.array([np.sin(3 * t), 0.5 * np.cos(5 * t), -0.7 * np.sin(2 * t + 1),
                     0.4 * np.sin(7 * t), 0.3, -0.3 * np.cos(4 * t)])


def synthetic(log=print, levels=NOISE_LEVELS, rates=RATES, seed=1):
    from ccdyn_gen import identify
    paper, truth, q0, qd0, duration = synthetic_case()
    true_values = np.array([K for K, _ in TRUTH] + [c for _, c in TRUTH])
    rows = []
    for rate in rates:
        t = np.arange(int(round(duration * rate)) + 1) / rate
        traj = truth.simulate(q0, qd0, duration, actuation=actuation, t_eval=t, rtol=1e-10,
                              atol=1e-12)
        for noise in levels:
            rng = np.random.default_rng(seed)
            q = traj.q + noise * rng.standard_normal(traj.q.shape)
            row = dict(rate=rate, noise=noise)
            for method in ("equation", "output"):
                t0 = time.perf_counter()
                try:
                    fit = identify(paper, t, q, actuation=actuation, method=method)
                except ValueError as exc:
                    row[method] = dict(error=str(exc))
                    continue
                values = np.array(list(fit.values.values()))
                std = np.array(list(fit.std.values()))
                rel = values / true_values - 1
                row[method] = dict(max_error=float(np.max(np.abs(rel))),
                                   errors=rel.tolist(),
                                   max_std=float(np.max(std / true_values)),
                                   wall=time.perf_counter() - t0)
            rows.append(row)
            log(table_row(row))
    return rows


WINDOWS = (0.01, 0.02, 0.04, 0.08, 0.16)


def smoothing_windows(log=print, windows=WINDOWS, levels=(0.0, 2e-5, 1e-4), rate=500, seed=1):
    """The equation error's largest parameter error against the Savitzky-Golay window."""
    from ccdyn_gen import identify
    paper, truth, q0, qd0, duration = synthetic_case()
    true_values = np.array([K for K, _ in TRUTH] + [c for _, c in TRUTH])
    t = np.arange(int(round(duration * rate)) + 1) / rate
    traj = truth.simulate(q0, qd0, duration, actuation=actuation, t_eval=t, rtol=1e-10,
                          atol=1e-12)
    rows = []
    for noise in levels:
        q = traj.q + noise * np.random.default_rng(seed).standard_normal(traj.q.shape)
        row = dict(noise=noise, rate=rate, errors={})
        for w in windows:
            fit = identify(paper, t, q, actuation=actuation, method="equation", smoothing=w)
            values = np.array(list(fit.values.values()))
            row["errors"][str(w)] = float(np.max(np.abs(values / true_values - 1)))
        rows.append(row)
        log(f"| {noise:g} | " + " | ".join(f"{100 * e:.3g}%" for e in row["errors"].values())
            + " |")
    return rows


def table_row(row):
    def cell(r):
        if "error" in r:
            return "refused", "-"
        return f"{100 * r['max_error']:.3g}%", f"{100 * r['max_std']:.2g}%"
    ee, oe = cell(row["equation"]), cell(row["output"])
    return (f"| {row['rate']} | {row['noise']:g} | {ee[0]} | {oe[0]} | {oe[1]} | "
            f"{row['output'].get('wall', float('nan')):.0f} |")


TABLE_HEADER = ("| sampling (Hz) | noise on q | equation error: largest parameter error | "
                "output error: largest parameter error | output error: largest std | "
                "output error wall (s) |\n|---|---|---|---|---|---|")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m ccdyn_studies.identification")
    parser.add_argument("what", choices=("rod", "synthetic", "windows", "example"))
    args = parser.parse_args(argv)
    if args.what == "rod":
        write_rod_data()
        return 0
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    results["meta"] = dict(machine=f"{platform.machine()}, {__import__('os').cpu_count()} CPUs",
                           python=platform.python_version())
    if args.what == "synthetic":
        print(TABLE_HEADER)
        results["synthetic"] = synthetic()
    elif args.what == "windows":
        print("| noise on q | " + " | ".join(f"{w:g} s" for w in WINDOWS) + " |")
        results["windows"] = smoothing_windows()
    else:
        results["example"] = example()
    RESULTS.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
