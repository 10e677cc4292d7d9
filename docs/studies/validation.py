"""ccdyn against references no one here wrote (docs/validation.md): SoRoSim's Cosserat rods
(statics and tip releases) and a real three-section tendon-driven robot with motion capture.

    python -m ccdyn_studies.validation docs/figures             # the full run (the page's numbers)
    python -m ccdyn_studies.validation docs/figures --quick     # CI's: a subset of everything

The data are not in the repository: they are read at run time from ``../shared/ref`` beside
the repository's root (``sorosim/`` and ``tdcr/opencr-mujoco-ftdcr_v6/``, whose READMEs give
the source, commit and license), or from ``--ref DIR``. Without them the study prints why it
skips and exits with status 0. It writes validation_results.json (every number the page
quotes) and the figures into the output directory and prints the results as JSON.

1. SoRoSim statics: each rod (spring steel, TPU) is one section of k constant-curvature arcs
   (k = 1, 2, 4, 8, 16), clamped at the origin with its tangent along the file's x axis,
   under the shape's gravity vector and its mid-length and tip wrenches as point loads
   (world frame, [moment; force] as the file stores them), solved by
   robot.static_equilibrium; the position error at the file's 14 stations.
2. SoRoSim releases: the rod held by its mid and tip wrenches under gravity (the static shape
   above) is released at t = 0 and swings under gravity; the tip error over time.
3. The real robot (FTDCR v6): three sections with three tendons each, driven by displacement
   (tendons of a stiffness that go slack), gravity-free as the source models it; the
   unknowns (TDCRModel: per-section tendon stiffness, per-tendon slack offset and angle, the
   motion-capture frame's tilt, the marker's offset beyond the tip, the drives' backlash,
   the sections' lengths, the passing tendons' share, friction, the sections' axial
   stiffness, the turn of each section's tendon holes and of the passing tendons, the
   sections' bending stiffness against section 1's and a stiffness factor per tendon)
   fitted by quasi-static replay (static_equilibrium with displacement drives) of every
   8th sample of train.csv (whose first 225 rows are tendon_pull.csv), and val.csv
   predicted.
"""
import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ccdyn_gen import PointLoad, Robot, Segment, Tendon
from ccdyn_gen.model.statics import StaticsError

ROOT = Path(__file__).resolve().parents[2]
ARCS = (1, 2, 4, 8, 16)
#: the SoRoSim files' frame -> ccdyn's rod: the base frame's columns in the file's frame; the
#: third (the backbone's tangent at the clamp) is the file's x axis, along which the rods lie
BASE_ROTATION = np.array([[0.0, 0.0, 1.0],
                          [1.0, 0.0, 0.0],
                          [0.0, 1.0, 0.0]])
#: the rods of configs/*_statics.json (solid circular cross-sections)
MATERIALS = {
    "spring steel": dict(file="SpringSteelRodMuJoCo", config="spring_steel_statics.json",
                         dynamics="sorosim_dynamics_steel.json"),
    "TPU": dict(file="TPURodMuJoCo", config="tpu_statics.json",
                dynamics="sorosim_dynamics_tpu.json"),
}


# ---- where the data are -------------------------------------------------------------------
def reference_dir(explicit=None):
    """The folder of the reference data: explicit, else ``../shared/ref`` beside the
    repository's root (for a git worktree, also beside the main checkout's root); None when
    absent."""
    if explicit is not None:
        path = Path(explicit)
        return path if path.is_dir() else None
    candidates = [ROOT.parent / "shared" / "ref"]
    git = ROOT / ".git"
    if git.is_file():            # a worktree: "gitdir: <main>/.git/worktrees/<name>"
        text = git.read_text().strip()
        if text.startswith("gitdir:"):
            main_git = Path(text.split(":", 1)[1].strip()).resolve().parents[1]
            candidates.append(main_git.parent.parent / "shared" / "ref")
    return next((c for c in candidates if c.is_dir()), None)


# ---- SoRoSim: the rods and their data -------------------------------------------------------
def rod_properties(ref, material):
    """Radius, length, Young's modulus, density, Poisson ratio of the statics config."""
    config = json.loads((ref / "sorosim" / "configs" / MATERIALS[material]["config"])
                        .read_text())
    gen = config["generator_config"]
    props = gen["material_properties"]
    return dict(radius=float(props["outer_radius"]), length=float(gen["total_length"]),
                youngs_modulus=float(props["youngs_modulus"]), density=float(props["density"]),
                poisson_ratio=float(props["poisson_ratio"]))


def load_statics(ref, material):
    """The statics file: stations s (14, m of arc length), gravity (n, 3), the mid and tip
    wrenches (n, 6: moment, force, as stored) and the station positions (n, 14, 3), file frame.

    The file: a row of labels, a row of normalized arc lengths (7 stations on each half of
    the rod: SoRoSim's two divisions, the mid-length wrench at the end of the first), then
    6 rows per shape (EulX, EulY, EulZ, Px, Py, Pz); the columns gravity, mid_wrench and
    tip_wrench hold the shape's gravity vector (rows Px..Pz) and wrenches (6 rows)."""
    with open(ref / "sorosim" / "statics"
              / f"{MATERIALS[material]['file']}_dataStatics.csv", newline="") as f:
        rows = list(csv.reader(f))
    length = rod_properties(ref, material)["length"]
    x = np.array(rows[1][4:], float)
    s = length * np.concatenate([0.5 * x[:7], 0.5 + 0.5 * x[7:]])
    data = np.array([[float(v) for v in r[1:]] for r in rows[2:]]).reshape(-1, 6, 3 + 14)
    return dict(s=s, gravity=data[:, 3:, 0], mid=data[:, :, 1], tip=data[:, :, 2],
                positions=np.swapaxes(data[:, 3:, 3:], 1, 2))


def rod_robot(props, k, gravity):
    """The rod as one section of k arcs: EI = E pi r^4 / 4 (K = EI L), EA = E pi r^2, the
    mass rho pi r^2 L, clamped at the origin along the file's x axis."""
    r, L = props["radius"], props["length"]
    section = Segment.from_rod(radius=r, rest_length=L, youngs_modulus=props["youngs_modulus"],
                               mass=props["density"] * math.pi * r * r * L)
    return Robot([section], gravity=gravity, base_rotation=BASE_ROTATION,
                 coordinates="bending", damping_model="isotropic", arcs=k)


def wrench_loads(mid, tip, length, convention="moment-force", frame="world"):
    """The two wrenches as point loads at L/2 and L. convention: how the file's 6 numbers are
    read ([moment; force] is SoRoSim's); frame: world or body (for the convention check)."""
    loads = []
    for w, s in ((mid, 0.5 * length), (tip, length)):
        moment, force = (w[:3], w[3:]) if convention == "moment-force" else (w[3:], w[:3])
        if frame == "body":          # the file's body axes (tangent x) as ccdyn's (tangent z)
            moment, force = BASE_ROTATION.T @ moment, BASE_ROTATION.T @ force
        loads.append(PointLoad(s, force=force, moment=moment, frame=frame))
    return loads


def refine(q, factor):
    """A chain of k arcs (tx, ty, L each) as k * factor arcs of the same shape: every arc split
    into `factor` equal arcs (a constant-curvature arc's pieces share its bending plane)."""
    arcs = q.reshape(-1, 3) / factor
    return np.repeat(arcs, factor, axis=0).ravel()


class RodStaticsError(RuntimeError):
    """rod_equilibrium did not converge."""


def rod_equilibrium(robot, loads, q0=None, tol=1e-10, max_iter=60):
    """The static state (bending chart) of a rod under gravity and point loads: damped Newton
    on the exact load balance robot.generalized_forces(q, 0, 0, loads) = 0 (what
    static_equilibrium solves), with the Jacobian the analytic derivatives without the loads
    (C) plus the loads' stiffness d(J^T W)/dq by forward differences. static_equilibrium takes
    the loads' stiffness from their analytic derivatives, which run in NumPy: 0.9 s per
    Jacobian at 16 arcs against 4 ms without the loads, too slow for 5000 solves. The
    tolerance is on the residual itself (relative to the loads in play), so the differences
    change the path, not the solution."""
    from ccdyn_gen.model import point_loads
    n = robot.n_dof
    zeros = np.zeros(n)
    station = point_loads.prepare(robot, loads)
    if q0 is None:
        q = zeros.copy()
        q[2::3] = robot.rest_lengths()
    else:
        q = np.array(q0, float)

    def residual(q):
        return robot.generalized_forces(q, zeros, zeros, loads=station)

    def external(q):
        return (robot.generalized_forces(q, zeros, zeros, loads=station)
                - robot.generalized_forces(q, zeros, zeros, loads=[]))

    F = residual(q)
    scale = max(float(np.max(np.abs(F))), float(np.max(np.abs(external(q)))), 1e-300)
    for _ in range(max_iter):
        size = float(np.max(np.abs(F)))
        if size <= tol * scale:
            return q
        A = robot.inverse_dynamics_derivatives(q, zeros, zeros, loads=[])[0]
        base = external(q)
        h = 1e-7 * (1.0 + np.abs(q))
        for j in range(n):
            dq = zeros.copy()
            dq[j] = h[j]
            A[:, j] += (external(q + dq) - base) / h[j]
        step = -np.linalg.solve(A, F)
        alpha = 1.0
        while alpha > 1e-6:
            trial = q + alpha * step
            if np.all(trial[2::3] > 0):
                F_trial = residual(trial)
                if float(np.max(np.abs(F_trial))) < (1 - 1e-4 * alpha) * size:
                    break
            alpha *= 0.5
        else:
            break
        q, F = trial, F_trial
    if float(np.max(np.abs(F))) <= 1e-7 * scale:      # at the rounding floor
        return q
    raise RodStaticsError(f"rod_equilibrium did not converge (residual "
                          f"{float(np.max(np.abs(F))):.3g} of {scale:.3g})")


def rod_statics(props, gravity, loads, k, q0=None):
    robot = rod_robot(props, k, gravity)
    return robot, rod_equilibrium(robot, loads, q0)


def statics_errors(ref, material, shapes, progress=None):
    """Per k: the position errors (n_shapes, 14) in m, and the solution states (refined from
    the previous k as the next start)."""
    data = load_statics(ref, material)
    props = rod_properties(ref, material)
    errors = {k: [] for k in ARCS}
    tip_twist = []
    for n, i in enumerate(shapes):
        loads = wrench_loads(data["mid"][i], data["tip"][i], props["length"])
        q = None
        for k_prev, k in zip((None,) + ARCS[:-1], ARCS):
            start = None if q is None else refine(q, k // k_prev)
            robot, q = rod_statics(props, data["gravity"][i], loads, k, start)
            p = robot.pose(q, data["s"])[0]
            errors[k].append(np.linalg.norm(p - data["positions"][i], axis=1))
        tip_twist.append(twist_angle(robot, q, props, data["gravity"][i],
                                     data["mid"][i], data["tip"][i]))
        if progress:
            progress(f"{material}: shape {n + 1}/{len(shapes)}")
    return {k: np.array(v) for k, v in errors.items()}, np.array(tip_twist)


def twist_angle(robot, q, props, gravity, mid, tip, n=400):
    """The twist a rod of torsional rigidity GJ (G = E / (2 (1 + nu)), J = pi r^4 / 2) takes
    in the shape q under these loads: the integral of m(s) . t(s) / GJ over the rod, m the
    internal moment (of the loads and the weight beyond s) and t the tangent. What the arcs,
    which have no twist, leave out (rad)."""
    r, L = props["radius"], props["length"]
    E, nu = props["youngs_modulus"], props["poisson_ratio"]
    GJ = E / (2 * (1 + nu)) * math.pi * r ** 4 / 2
    s = np.linspace(0.0, L, n + 1)
    p, R = robot.pose(q, s)
    t = R[:, :, 2]
    weight = props["density"] * math.pi * r * r * np.asarray(gravity)   # N/m
    ds = L / n
    mids = 0.5 * (p[:-1] + p[1:])                    # the n pieces' centres, each weight w ds
    at = np.array([0.5 * L, L])
    p_at = robot.pose(q, at)[0]
    twist = 0.0
    for j in range(n):                               # the moment at s_j of what lies beyond
        m = np.cross(mids[j:] - p[j], weight * ds).sum(axis=0)
        for w, s_at, pa in zip((mid, tip), at, p_at):
            if s_at > s[j]:
                m += w[:3] + np.cross(pa - p[j], w[3:])
        twist += float(m @ t[j]) / GJ * ds
    return twist


def statics_summary(errors, twist, length):
    """Per k: the max and RMS over all shapes and stations (mm, % of L), the median of the
    shapes' max, the tip's max; and how the k = 16 error goes with the twist."""
    rows = []
    for k, e in errors.items():
        rows.append(dict(arcs=k, max_mm=1e3 * float(e.max()),
                         rms_mm=1e3 * float(np.sqrt(np.mean(e ** 2))),
                         median_shape_max_mm=1e3 * float(np.median(e.max(axis=1))),
                         tip_max_mm=1e3 * float(e[:, -1].max()),
                         max_pct=100 * float(e.max()) / length,
                         rms_pct=100 * float(np.sqrt(np.mean(e ** 2))) / length))
    finest = errors[max(errors)].max(axis=1)
    order = np.argsort(np.abs(twist))
    low, high = order[:len(order) // 2], order[len(order) // 2:]
    twist_rows = dict(
        max_abs_twist_deg=float(np.degrees(np.abs(twist).max())),
        median_abs_twist_deg=float(np.degrees(np.median(np.abs(twist)))),
        correlation=(float(np.corrcoef(np.abs(twist), finest)[0, 1])
                     if len(twist) > 2 else float("nan")),
        rms_of_max_mm_less_twisted_half=1e3 * float(np.sqrt(np.mean(finest[low] ** 2))),
        rms_of_max_mm_more_twisted_half=1e3 * float(np.sqrt(np.mean(finest[high] ** 2))))
    return rows, twist_rows


def convention_check(ref, material, shapes, k=8):
    """The max station error (mm) of the first shapes under the four readings of the file's
    wrenches ([moment; force] or [force; moment], world or body frame): the frame check."""
    data, props = load_statics(ref, material), rod_properties(ref, material)
    out = {}
    for convention in ("moment-force", "force-moment"):
        for frame in ("world", "body"):
            worst = 0.0
            for i in shapes:
                loads = wrench_loads(data["mid"][i], data["tip"][i], props["length"],
                                     convention, frame)
                try:
                    robot, q = rod_statics(props, data["gravity"][i], loads, k)
                    e = np.linalg.norm(robot.pose(q, data["s"])[0] - data["positions"][i], axis=1)
                    worst = max(worst, 1e3 * float(e.max()))
                except RodStaticsError:
                    worst = float("inf")
            out[f"{convention}, {frame}"] = worst
    return out


# ---- SoRoSim: tip releases -----------------------------------------------------------------
def load_release(ref, material, n):
    """Release test n (1-based): the damping (the Kelvin-Voigt retardation time, s: the
    material's viscosity over E), gravity (3,), the mid and tip holding wrenches (6 each,
    [moment; force], world), and the samples t (m,), mid (m, 3) and tip (m, 3) positions."""
    path = ref / "sorosim" / "dynamics" / f"{MATERIALS[material]['file']}_{n}.txt"
    data = np.loadtxt(path)
    return dict(damping=float(data[0, 0]), gravity=data[0, 10:13], mid_wrench=data[1, 1:7],
                tip_wrench=data[1, 7:13], t=data[2:, 0], mid=data[2:, 4:7], tip=data[2:, 10:13])


def release_robot(props, k, gravity, retardation):
    """The rod of k arcs with Kelvin-Voigt damping of retardation time tau = eta / E: bending
    c = tau K (K = EI L), axial c_a = tau E A; the isotropic damping model."""
    r, L, E = props["radius"], props["length"], props["youngs_modulus"]
    section = Segment.from_rod(radius=r, rest_length=L, youngs_modulus=E,
                               mass=props["density"] * math.pi * r * r * L)
    section = Segment(radius=r, rest_length=L, youngs_modulus=E,
                      bending_stiffness=section.bending_stiffness, mass=section.mass,
                      damping=retardation * section.bending_stiffness,
                      axial_damping=retardation * E * math.pi * r * r)
    return Robot([section], gravity=gravity, base_rotation=BASE_ROTATION,
                 coordinates="bending", damping_model="isotropic", arcs=k)


def release_errors(ref, material, n, k, duration):
    """The tip error (m) over the release's samples up to `duration` s, and its positions."""
    test = load_release(ref, material, n)
    props = rod_properties(ref, material)
    robot = release_robot(props, k, test["gravity"], test["damping"])
    loads = wrench_loads(test["mid_wrench"], test["tip_wrench"], props["length"])
    q0 = rod_equilibrium(robot, loads)
    keep = test["t"] <= duration + 1e-9
    t = test["t"][keep]
    traj = robot.simulate(q0, np.zeros(robot.n_dof), float(t[-1]), t_eval=t)
    tip = robot.tip_position(traj.q)
    return dict(t=t, error=np.linalg.norm(tip - test["tip"][keep], axis=1), tip=tip,
                reference=test["tip"][keep])


# ---- the real robot: FTDCR v6 --------------------------------------------------------------
TDCR = "tdcr/opencr-mujoco-ftdcr_v6"
#: the servo columns in the files' order: three tendons per section, base section first
SERVOS = ("1", "20", "23", "9", "6", "11", "24", "2", "3")


def load_tdcr_config(ref):
    """Geometry of ftdcr_v6_sysid.json: section lengths (m), the tendons' distance to the
    backbone (m), the sections' tendon angle offsets (rad), the backbone's E (Pa) and radius
    (m), the robot's mass (kg), and the marker translation of ftdcr_v6_pipeline.json (m)."""
    base = ref / TDCR
    gen = json.loads((base / "ftdcr_v6_sysid.json").read_text())
    pipe = json.loads((base / "ftdcr_v6_pipeline.json").read_text())
    n = int(gen["num_segments"])
    props = gen["material_properties"]
    return dict(lengths=[float(gen["segment_lengths"][str(i + 1)]) for i in range(n)],
                offset=[float(s["distance_to_backbone"])
                        for s in gen["actuation_details"]["segments"]],
                angle_offsets=[float(a) for a in gen["seg_offsets"]],
                tendons_per_section=[int(s["number_of_tendons"])
                                     for s in gen["actuation_details"]["segments"]],
                youngs_modulus=float(props["youngs_modulus"]),
                backbone_radius=float(props["outer_radius"]), mass=float(gen["mass"]),
                marker=[float(v) for v in pipe["data"]["marker_transform"]["translation"]])


def load_tdcr(ref, split):
    """split: tendon_pull, train or val. Returns labels, the motor displacements u (m, n x 9,
    > 0 hauls the tendon in: the tip moves towards a tendon as its servo value grows) and
    the tip marker positions (m, n x 3, motion-capture frame), in the files' (time) order."""
    path = next((ref / TDCR).glob(f"*_{split}.csv"))
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    u = np.array([[float(r[f"servo_{s}_mm"]) for s in SERVOS] for r in rows]) * 1e-3
    tip = np.array([[float(r[f"tip_{a}"]) for a in "xyz"] for r in rows]) * 1e-3
    return [r["pattern_label"] for r in rows], u, tip


def load_tdcr_times(ref, split):
    """The samples' timestamps (s, n) of split, in the files' (time) order."""
    path = next((ref / TDCR).glob(f"*_{split}.csv"))
    with open(path, newline="") as f:
        return np.array([float(r["timestamp"]) for r in csv.DictReader(f)])


def rotation(rotvec):
    """The rotation matrix of a rotation vector (rad)."""
    rotvec = np.asarray(rotvec, float)
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-15:
        return np.eye(3)
    a = rotvec / angle
    A = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * A + (1 - math.cos(angle)) * A @ A


class TDCRModel:
    """The robot built from its configs, with the unknowns as one parameter vector x:

    - log(k_s / 1000 N/m), s = 1..3: the tendons' stiffness per section;
    - delta_j (mm), j = 1..9: each tendon's slack offset (a straight robot's tendon j is just
      taut at the servo reading -delta_j: its pretension and the servo's zero);
    - psi_j (rad), j = 1..9: each tendon's angle around the backbone turned from the config's
      (pi + the section's offset + 120 deg j: the files' servo order, measured from the
      motion-capture frame's x axis);
    - the tilt (rad, rotation vector in x, y) of the motion-capture frame against the
      robot's base (a turn about the base's axis is the same as turning every tendon);
    - the marker's distance beyond the tip along the tip tangent (mm);
    - b_s (mm), s = 1..3: the backlash of the section's drives (backlash(), applied to the
      servo readings in time order: play in the drive);
    - log(L_s / L_s,config), s = 1..3: the sections' lengths;
    - log(c), three: the offset of a tendon in the sections it passes before its own (section
      2's in section 1, section 3's in sections 1 and 2) times c, how much of its moment those
      sections carry;
    - mu_s, s = 1..3: friction in the guides, as a tension scaled by 1 - mu_s while the
      tendon is hauled in and 1 + mu_s while it is let out (directions(): the sign of the
      servo reading's last change), so loading and unloading follow different branches.

    Gravity is left out as in the source's model (its configs set gravity 0), so only the
    ratio of the tendons' stiffness to the backbone's EI is identifiable: EI stays the config's
    E pi r^4 / 4 and k_s carries the ratio. Each section is one constant-curvature arc (exact
    for a gravity-free section bent by parallel tendons: its bending moment is constant).
    gravity=True adds three parameters: gravity's direction in the base frame (two angles)
    and a factor on EI (then identifiable apart from k_s); gravity_start() builds them onto
    a gravity-free fit. Under gravity a section's curvature is not constant, so use arcs=2
    or more (at docs/validation.md's gravity fit the RMSE on train's every 8th sample is
    within 0.002 mm of 6 arcs' with 2, 0.025 mm off with 1).

    The options below append their parameters in this order (gravity, viscous, axial,
    hardening, twist, precurvature, passing_angles, time_shift, section_stiffness,
    marker_lateral, tendon_stiffness; the indices _g, _v, _a, _h, _t, _c, _p, _d, _e, _m,
    _k); the page's run uses ROBOT_MODEL (axial, twist, passing_angles, section_stiffness
    and tendon_stiffness), the others are the alternatives docs/validation.md measured:

    - axial=True: log(EA_s / 1000 N), s = 1..3, the sections' axial stiffness (the
      structure's, backbone, spacers and mount, against the tendons' pull; default the
      config's E pi R^2 at the tendons' radius R, 6.4e5 N): the tendons' sum compresses a
      section, which slackens every tendon through it, so the tendons' tensions are coupled;
      axial_stiffness=[EA_1, EA_2, EA_3] fixes it instead;
    - twist=True: the turn (rad) of section 2's and of section 3's tendon holes about the
      backbone against the section below (a tendon's angle in section s is its own psi_j
      plus the turns of sections 2..s): the sections' sets are not turned by exactly their
      nominal 30 and 60 deg where the tendons of the sections above pass;
    - capstan=True (with arcs=k arcs per section): mu_s is instead the capstan coefficient
      of friction along the routing (static_equilibrium's friction and motion: the tension
      falls or rises along the tendon with the wrapped angle; directions() the signs);
    - viscous=True: per section the share r_s of the tendons' stiffness that relaxes and one
      relaxation time (log s): T = k (s - r z), z the relaxing part's stretch, which follows
      the stretch with that time constant; the replay runs every sample in time order
      (predict's times);
    - hardening=True: per section log(k'_s / k_s) and a stretch s'_s (mm): each tendon has a
      twin on its route, taut beyond that stretch with the stiffness k'_s (a tendon that
      stiffens once its slack is taken up);
    - precurvature=True: per section the moment (N mm, x and y of its base frame) that a rest
      curvature kappa_0 holds, EI kappa_0: a constant moment in the section, applied as a
      tendon within it at 1 m from the backbone under a constant tension (a stiffness of
      1e-8 N/m stretched far beyond its slack);
    - passing_angles=True: per tendon and section it passes below its own (section 2's three
      in section 1, section 3's three in sections 1 and 2: nine) a further turn of its angle
      there (rad): the holes a tendon passes are not where the sections' turns put them;
    - time_shift=True: one time offset (s) between the files' servo columns and their tip
      columns (index _d): the tip of the sample at time t is predicted
      at the servo values of t + shift (servo_at(): interpolated in time within the
      sample's pattern, clamped at the pattern's ends), so a shift > 0 is servo values
      recorded late against the tip; residual(), keep() and fit_tdcr() then need the
      samples' times and pattern labels;
    - section_stiffness=True (index _e): log(EI_2 / EI_1) and log(EI_3 / EI_1), a bending
      stiffness per section (spacers, a different backbone or a glued joint); not the same
      as k_s, since the tendons of sections 2 and 3 also bend section 1 (only one global
      scale of EI against the k_s is not identifiable without gravity);
    - marker_lateral=True (index _m): the marker's offset (mm) along the tip frame's x and y
      axes, beside its distance along the tangent: a marker body off the backbone's axis,
      so the error depends on the tip's orientation about the backbone;
    - tendon_stiffness=True (index _k): per tendon a log-factor on its section's k_s (nine
      stiffnesses instead of three);
    - lead=True (no parameters of its own): b_s may be negative, a lead instead of a play
      (drive(): the tendon ahead of its servo reading by |b_s| in the direction of the last
      motion; at the same reading, less bent on the way back than on the way out, the loop
      of the data's single pulls, the opposite of a play's and of friction's).

    Every option's parameters at 0 (their neutral values; initial()) give the model without
    that option."""

    N_PARAMETERS = 3 + 9 + 9 + 2 + 1 + 3 + 3 + 3 + 3
    GRAVITY_PARAMETERS = 3

    VISCOUS_PARAMETERS = 4

    AXIAL_PARAMETERS = 3
    HARDENING_PARAMETERS = 6
    TWIST_PARAMETERS = 2
    PRECURVATURE_PARAMETERS = 6
    PASSING_ANGLE_PARAMETERS = 9
    TIME_SHIFT_PARAMETERS = 1
    SECTION_STIFFNESS_PARAMETERS = 2
    MARKER_LATERAL_PARAMETERS = 2
    TENDON_STIFFNESS_PARAMETERS = 9
    #: (option, the attribute holding its first index, its parameter count) in x's order
    OPTION_BLOCKS = (("gravity", "_g", "GRAVITY_PARAMETERS"),
                     ("viscous", "_v", "VISCOUS_PARAMETERS"),
                     ("axial", "_a", "AXIAL_PARAMETERS"),
                     ("hardening", "_h", "HARDENING_PARAMETERS"),
                     ("twist", "_t", "TWIST_PARAMETERS"),
                     ("precurvature", "_c", "PRECURVATURE_PARAMETERS"),
                     ("passing_angles", "_p", "PASSING_ANGLE_PARAMETERS"),
                     ("time_shift", "_d", "TIME_SHIFT_PARAMETERS"),
                     ("section_stiffness", "_e", "SECTION_STIFFNESS_PARAMETERS"),
                     ("marker_lateral", "_m", "MARKER_LATERAL_PARAMETERS"),
                     ("tendon_stiffness", "_k", "TENDON_STIFFNESS_PARAMETERS"))
    #: the precurvature's virtual tendons: radius (m), stiffness (N/m) and pre-stretch scale
    _REST_OFFSET, _REST_STIFFNESS = 1.0, 1e-8

    def __init__(self, config, gravity=False, arcs=1, capstan=False, viscous=False,
                 axial_stiffness=None, axial=False, hardening=False, twist=False,
                 precurvature=False, passing_angles=False, time_shift=False,
                 section_stiffness=False, marker_lateral=False, tendon_stiffness=False,
                 lead=False):
        self.config = config
        self.lead = lead
        self.arcs = arcs
        self.capstan = capstan
        self.axial_stiffness = axial_stiffness
        flags = dict(gravity=gravity, viscous=viscous, axial=axial, hardening=hardening,
                     twist=twist, precurvature=precurvature, passing_angles=passing_angles,
                     time_shift=time_shift, section_stiffness=section_stiffness,
                     marker_lateral=marker_lateral, tendon_stiffness=tendon_stiffness)
        # each option's first index (self._g, ...), appended in OPTION_BLOCKS' order
        start = self.N_PARAMETERS
        for option, index, count in self.OPTION_BLOCKS:
            setattr(self, option, flags[option])
            setattr(self, index, start)
            start += getattr(self, count) if flags[option] else 0
        self.n_parameters = start
        self.EI = config["youngs_modulus"] * math.pi * config["backbone_radius"] ** 4 / 4
        self.length = float(sum(config["lengths"]))
        self._robots = {}
        self.states = {}
        self.tolerate_unconverged = False
        self.unconverged = []

    def initial(self):
        x = np.zeros(self.n_parameters)
        x[:3] = math.log(3.0)                       # the config's tendon_kp, 3000 N/m
        x[23] = 1e3 * self.config["marker"][2]      # the pipeline's marker translation
        if self.viscous:
            x[self._v + 3] = 0.0                    # 1 s
        if self.hardening:
            x[self._h + 3:self._h + 6] = 1.0        # mm
        return x

    def gravity_start(self, x_free, polar, azimuth, log_scale):
        """This gravity model's parameters from x_free, those of the same model without
        gravity: gravity's polar angle from the base's -z axis and azimuth (rad) and the
        log-factor on EI inserted, and the tendons' stiffness k_s (with axial=True also the
        sections' EA, with precurvature=True the rest moments) scaled by the same factor,
        so that every force of the gravity-free model scales with EI and only the weight is
        new: at a negligible mass the prediction is x_free's (with any number of arcs: a
        gravity-free section bent by parallel tendons is one arc)."""
        if not self.gravity:
            raise ValueError("gravity_start: needs a TDCRModel(gravity=True)")
        x_free = np.asarray(x_free, float)
        size = self.n_parameters - self.GRAVITY_PARAMETERS
        if x_free.shape != (size,):
            raise ValueError(f"x_free: needs the gravity-free model's {size} parameters "
                             f"(got shape {x_free.shape})")
        if not all(math.isfinite(v) for v in (polar, azimuth, log_scale)):
            raise ValueError(f"polar, azimuth, log_scale: must be finite (got {polar}, "
                             f"{azimuth}, {log_scale})")
        x = np.insert(x_free, self._g, [polar, azimuth, log_scale])
        x[0:3] += log_scale
        if self.axial:
            x[self._a:self._a + 3] += log_scale
        if self.precurvature:
            x[self._c:self._c + 6] *= math.exp(log_scale)
        return x

    def unpack(self, x):
        out = dict(stiffness=1e3 * np.exp(x[0:3]), delta=1e-3 * x[3:12], psi=x[12:21],
                   rotvec=np.array([x[21], x[22], 0.0]), marker=1e-3 * x[23],
                   backlash=1e-3 * x[24:27],
                   lengths=np.asarray(self.config["lengths"]) * np.exp(x[27:30]),
                   passing=np.exp(x[30:33]), friction=x[33:36],
                   gravity=np.zeros(3), stiffness_scale=1.0)
        if self.gravity:
            # gravity in the base frame: 9.81 m/s^2 at the polar angle x[_g] from the base's
            # -z axis (0: the robot points up, pi: it hangs), azimuth x[_g + 1] from the
            # base's x axis; the backbone's EI times e^x[_g + 2]
            a, b = x[self._g], x[self._g + 1]
            out["gravity"] = 9.81 * np.array([math.sin(a) * math.cos(b),
                                              math.sin(a) * math.sin(b), -math.cos(a)])
            out["stiffness_scale"] = math.exp(x[self._g + 2])
        if self.viscous:
            # per section the share of the tendons' stiffness that relaxes, and its time (s)
            out["relaxing"] = np.asarray(x[self._v:self._v + 3], float)
            out["relaxation_time"] = math.exp(x[self._v + 3])
        out["axial_stiffness"] = (None if not self.axial else
                                  1e3 * np.exp(np.asarray(x[self._a:self._a + 3], float)))
        if self.axial_stiffness is not None:
            out["axial_stiffness"] = np.asarray(self.axial_stiffness, float)
        if self.hardening:
            # per section: a second stiffness (N/m) that takes hold beyond a stretch (m)
            out["hardening_stiffness"] = out["stiffness"] * np.exp(x[self._h:self._h + 3])
            out["hardening_stretch"] = 1e-3 * np.asarray(x[self._h + 3:self._h + 6], float)
        # the turn (rad) of each section's tendon holes about the backbone against the section
        # below: a tendon's angle in section s is its own plus the turns of sections 2..s
        out["section_turn"] = (np.concatenate([[0.0], np.asarray(x[self._t:self._t + 2], float)])
                               if self.twist else np.zeros(3))
        # per section the moment (N m, x and y of the section's base frame) a rest curvature
        # EI kappa_0 holds without load
        out["rest_moment"] = (1e-3 * np.asarray(x[self._c:self._c + 6], float).reshape(3, 2)
                              if self.precurvature else np.zeros((3, 2)))
        # per tendon and section it passes below its own (3 tendons of section 2 in section
        # 1, 3 of section 3 in sections 1 and 2): its angle there turned by this (rad)
        out["passing_angle"] = (np.asarray(x[self._p:self._p + 9], float)
                                if self.passing_angles else np.zeros(9))
        # the time (s) by which the servo columns lag the tip columns
        out["time_shift"] = float(x[self._d]) if self.time_shift else 0.0
        # the sections' EI against section 1's
        out["section_stiffness_ratio"] = (
            np.concatenate([[1.0], np.exp(np.asarray(x[self._e:self._e + 2], float))])
            if self.section_stiffness else np.ones(3))
        # the marker's offset (m) along the tip frame's x and y axes
        out["marker_lateral"] = (1e-3 * np.asarray(x[self._m:self._m + 2], float)
                                 if self.marker_lateral else np.zeros(2))
        # per tendon (the files' servo order) a factor on its section's stiffness
        out["tendon_stiffness_factor"] = (np.exp(np.asarray(x[self._k:self._k + 9], float))
                                          if self.tendon_stiffness else np.ones(9))
        return out

    def robot(self, x, direction=None):
        """The robot at x; direction (9 signs, +1 hauling in, -1 letting out, 0 neither):
        the tendons' friction state."""
        p = self.unpack(x)
        direction = (0,) * 9 if direction is None else tuple(int(d) for d in direction)
        params = (tuple(p["stiffness"]), tuple(p["psi"]), tuple(p["gravity"]),
                  p["stiffness_scale"], tuple(p["lengths"]), tuple(p["passing"]),
                  () if self.capstan else tuple(p["friction"]),
                  None if p["axial_stiffness"] is None else tuple(p["axial_stiffness"]),
                  tuple(p.get("hardening_stiffness", ())), tuple(p.get("hardening_stretch", ())),
                  tuple(p["section_turn"]), tuple(p["rest_moment"].ravel()),
                  tuple(p["passing_angle"]), tuple(p["section_stiffness_ratio"]),
                  tuple(p["tendon_stiffness_factor"]))
        if self._robots.get("params") != params:
            self._robots = {"params": params}
        key = (0,) * 9 if self.capstan else direction
        if key not in self._robots:
            c = self.config
            E = [c["youngs_modulus"]] * 3 if p["axial_stiffness"] is None else [
                EA / (math.pi * c["offset"][s] ** 2) for s, EA in enumerate(p["axial_stiffness"])]
            sections = [Segment.from_rod(radius=c["offset"][s], rest_length=L,
                                         youngs_modulus=E[s],
                                         mass=c["mass"] * L / self.length,
                                         flexural_rigidity=self.EI * p["stiffness_scale"]
                                         * p["section_stiffness_ratio"][s])
                        for s, L in enumerate(p["lengths"])]
            tendons, j = [], 0
            for s in range(len(sections)):
                n = c["tendons_per_section"][s]
                # the offset in the sections the tendon passes on its way (1 -> 0, 2 -> 0,
                # 2 -> 1: passing[0], [1], [2]) scaled: how much of its moment they carry
                scale = {1: [p["passing"][0], 1.0],
                         2: [p["passing"][1], p["passing"][2], 1.0]}.get(s, [1.0])
                for i in range(n):
                    gain = 1.0 if self.capstan else 1.0 - p["friction"][s] * direction[j]
                    turns = np.cumsum(p["section_turn"])[:s + 1].copy()
                    if s == 1:
                        turns[0] += p["passing_angle"][i]
                    elif s == 2:
                        turns[:2] += p["passing_angle"][3 + 2 * i:5 + 2 * i]
                    tendons.append(Tendon(end_section=s,
                                          offset=[c["offset"][s] * f for f in scale],
                                          stiffness=p["stiffness"][s] * gain
                                          * p["tendon_stiffness_factor"][j],
                                          angle=[math.pi + c["angle_offsets"][s]
                                                 + 2 * math.pi * i / n + p["psi"][j]
                                                 + float(t) for t in turns]))
                    j += 1
            if self.hardening:
                # each tendon's twin on its route: taut beyond the stretch, the second stiffness
                tendons += [Tendon(end_section=t.end_section, offset=list(t.offset),
                                   angle=list(t.angle),
                                   stiffness=p["hardening_stiffness"][t.end_section],
                                   slack_length=sum(p["lengths"][:t.end_section + 1])
                                   + max(p["hardening_stretch"][t.end_section], 0.0))
                            for t in list(tendons)]
            if self.precurvature:
                # a rest curvature kappa_0 of section s is a constant moment EI kappa_0 in it:
                # a tendon within the section at a large radius under a constant tension
                # (a tiny stiffness far beyond its slack; predict drives it)
                for s_, (mx, my) in enumerate(p["rest_moment"]):
                    tendons.append(Tendon(end_section=s_, start_section=s_,
                                          offset=self._REST_OFFSET,
                                          angle=math.atan2(my, mx) if mx or my else 0.0,
                                          stiffness=self._REST_STIFFNESS))
            self._robots[key] = Robot(sections, gravity=p["gravity"], coordinates="bending",
                                      tendons=tendons, arcs=self.arcs)
        return self._robots[key]

    def drive(self, x, u):
        """The tendons' displacements (n, 9, m) for the servo readings u (time order): the
        play of width |b_s| (lead=True and b_s < 0: the lead, 2 u - play, the tendon ahead of
        its reading by |b_s| in the direction of its last motion)."""
        p = self.unpack(x)
        width = np.repeat(p["backlash"] if self.lead else np.abs(p["backlash"]),
                          self.config["tendons_per_section"])
        played = backlash(u, np.abs(width))
        return np.where(width < 0, 2 * u - played, played) + p["delta"]

    def servo(self, x, u, times=None, labels=None):
        """The servo readings u (n x 9, time order) at the tips' times: u itself, or with
        time_shift the readings at t + shift (servo_at; times in s and labels, n each)."""
        if not self.time_shift:
            return u
        if times is None or labels is None:
            raise ValueError("times, labels: the time_shift model interpolates the servo "
                             "readings in time within each pattern")
        return servo_at(u, times, labels, self.unpack(x)["time_shift"])

    @staticmethod
    def directions(u):
        """Per sample and tendon, the sign of the servo reading's last change (time order;
        +1 hauling in, -1 letting out, 0 before any change); changes below 0.05 mm keep
        the previous sign (the readings' noise)."""
        out = np.zeros(u.shape, dtype=int)
        state = np.zeros(u.shape[1], dtype=int)
        for i in range(1, len(u)):
            change = u[i] - u[i - 1]
            state = np.where(np.abs(change) > 5e-5, np.sign(change).astype(int), state)
            out[i] = state
        return out

    def _solve(self, robot, u, q0, friction=None):
        starts = [] if q0 is None else [q0]
        straight = np.zeros(robot.n_dof)
        straight[2::3] = robot.rest_lengths()
        rng = np.random.default_rng(0)
        # from straight every tendon's stretch is exactly its offset: a start on the kink of
        # max(0, .) can stall the line search, so the fallbacks start just off it
        starts += [straight * np.tile([1.0, 1.0, 1 - 1e-6], robot.n_dof // 3)]
        starts += [straight + 1e-3 * np.tile([1.0, 1.0, 0.0], robot.n_dof // 3)
                   * rng.standard_normal(robot.n_dof) for _ in range(4)]
        error = None
        for start in starts:
            try:
                return robot.static_equilibrium(displacement=u, q0=start, tol=1e-9,
                                                **(friction or {}))
            except StaticsError as exc:
                if error is None or exc.residual < error.residual:
                    error = exc
        if error.residual <= 1e-6:
            # at the rounding floor of a soft axis (|F| in N and N m): balanced to a micronewton
            return error.state
        if self.tolerate_unconverged:
            # on the kinks of max(0, .) Newton can stall next to the solution: the best
            # iterate, counted (the study reports how many)
            self.unconverged.append(float(error.residual))
            return error.state
        raise error

    def predict(self, x, u, key=None, directions=None, times=None):
        """The marker positions (n, 3), motion-capture frame up to a constant offset, for the
        tendons' displacements u (n, 9, from drive); key: where the solutions are kept as the
        next call's starts. times (s, n; the viscous model only): the samples' times, every
        sample of the sequence in order."""
        p = self.unpack(x)
        previous = self.states.get(key)
        states, out = [], np.empty((len(u), 3))
        tip_s = float(self.robot(x).rest_lengths().sum())
        mu = np.repeat(np.abs(p["friction"]), self.config["tendons_per_section"])
        if self.viscous:
            if times is None:
                raise ValueError("times: the viscous model replays the samples in time order")
            share = np.repeat(p["relaxing"], self.config["tendons_per_section"])
            creep = None                 # the relaxing part's stretch z (m), per tendon
        if self.hardening:
            u = np.concatenate([u, u], axis=1)
            mu = np.concatenate([mu, mu])
            if directions is not None:
                directions = np.concatenate([directions, directions], axis=1)
        if self.precurvature:
            # T = |M| / offset: the displacement that stretches the virtual tendon so far
            T = np.linalg.norm(p["rest_moment"], axis=1) / self._REST_OFFSET
            u = np.concatenate([u, np.tile(T / self._REST_STIFFNESS, (len(u), 1))], axis=1)
            mu = np.concatenate([mu, np.zeros(3)])
            if directions is not None:
                directions = np.concatenate([directions, np.zeros((len(u), 3), int)], axis=1)
        for i, ui in enumerate(u):
            robot = self.robot(x, None if directions is None else directions[i][:9])
            friction = None
            if self.capstan and directions is not None:
                friction = dict(friction=mu, motion=directions[i])
            start = None if previous is None else previous[i]
            if self.viscous:
                # T = k (s - share z): the relaxed part's stretch z shifts the drive
                if creep is None:
                    creep = np.zeros(9)
                    q = self._solve(robot, ui, start, friction)
                    creep = np.maximum(robot.actuator_lengths(q) - robot._tendon_map.slack_length
                                       + ui, 0.0)
                q = self._solve(robot, ui - share * creep, start, friction)
                stretch = robot.actuator_lengths(q) - robot._tendon_map.slack_length + ui
                # slack (T = 0): the tendon's own stretch is share z, which relaxes
                stretch = np.maximum(stretch, share * creep)
                if i + 1 < len(u):
                    decay = math.exp(-max(times[i + 1] - times[i], 0.0) / p["relaxation_time"])
                    creep = stretch + (creep - stretch) * decay
            else:
                q = self._solve(robot, ui, start, friction)
            states.append(q)
            position, R = robot.pose(q, tip_s)
            if self.marker_lateral:
                out[i] = position + R @ np.array([*p["marker_lateral"], p["marker"]])
            else:
                out[i] = position + R[:, 2] * p["marker"]
        if key is not None and key not in self.states:
            self.states[key] = states
        return out @ rotation(p["rotvec"]).T

    def keep(self, x, u, key, every=1, times=None, labels=None):
        """Store the solutions at x as the starts of later calls with this key."""
        self.states.pop(key, None)
        u = self.servo(x, u, times, labels)
        self.predict(x, self.drive(x, u)[::every], key, self.directions(u)[::every])

    def residual(self, x, u, tip, key=None, every=1, times=None, labels=None):
        """Predicted minus measured, the mean offset subtracted (the source's convention), at
        every `every`-th sample of the servo readings u (time order, n x 9). The viscous
        model replays every sample (times, s) and compares every `every`-th; the
        time_shift model needs the samples' times and pattern labels (servo())."""
        u = self.servo(x, u, times, labels)
        if self.viscous:
            e = self.predict(x, self.drive(x, u), key, self.directions(u),
                             times=times)[::every] - tip[::every]
        else:
            e = self.predict(x, self.drive(x, u)[::every], key,
                             self.directions(u)[::every]) - tip[::every]
        return (e - e.mean(axis=0)).ravel()


def predict_samples(model, x, u, times=None, labels=None, every=1):
    """The predicted marker positions (n / every, 3) of the servo readings u (n, 9, time
    order) at x: the readings at the tips' times (servo()), their drive and directions
    replayed in order, then every `every`-th sample predicted (predict())."""
    servo = model.servo(x, u, times, labels)
    return model.predict(x, model.drive(x, servo)[::every],
                         directions=model.directions(servo)[::every])


def tip_rmse(e):
    """RMS of the Euclidean tip error (m), e (n, 3) or flat."""
    e = np.asarray(e).reshape(-1, 3)
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))


def fit_tdcr(model, u, tip, every=1, max_nfev=60, progress=None, x0=None, times=None,
             labels=None):
    """Least squares (scipy, trust region reflective, forward differences) of the residual at
    every `every`-th sample (times and labels: the samples', for the time_shift model)."""
    from scipy.optimize import least_squares
    x0 = model.initial() if x0 is None else np.array(x0, float)
    lower = np.full(x0.size, -np.inf)
    upper = np.full(x0.size, np.inf)
    lower[:3], upper[:3] = math.log(0.02), math.log(50.0)      # 20 N/m .. 50 kN/m
    lower[12:21], upper[12:21] = -0.5, 0.5                       # rad
    lower[23], upper[23] = 0.0, 50.0                             # mm
    lower[24:27], upper[24:27] = 0.0, 3.0                        # mm
    lower[27:30], upper[27:30] = -0.7, 0.7                       # log of the lengths' scale
    lower[30:33], upper[30:33] = -3.0, 0.7                       # log of the passing scale
    lower[33:36], upper[33:36] = -0.8, 0.8                       # friction
    if model.capstan:
        lower[33:36] = 0.0                                       # capstan coefficients
    if model.gravity:
        # the factor on EI: e^-3 .. e^9; the tendons' stiffness scales with it (20 N/m ..
        # 10 MN/m), since only their ratio to EI is what the gravity-free part sees
        lower[model._g + 2], upper[model._g + 2] = -3.0, 9.0
        upper[:3] = math.log(1e4)
    if model.viscous:
        lower[model._v:model._v + 3], upper[model._v:model._v + 3] = 0.0, 0.95
        lower[model._v + 3], upper[model._v + 3] = math.log(0.01), math.log(500.0)
    if model.axial:                                              # EA: 30 N .. 1 MN
        lower[model._a:model._a + 3], upper[model._a:model._a + 3] = math.log(0.03), math.log(1e3)
    if model.twist:                                              # rad
        lower[model._t:model._t + 2], upper[model._t:model._t + 2] = -0.6, 0.6
    if model.passing_angles:                                     # rad
        lower[model._p:model._p + 9], upper[model._p:model._p + 9] = -0.6, 0.6
    if model.time_shift:                                         # s: within two samples
        lower[model._d], upper[model._d] = -1.0, 1.0
    if model.section_stiffness:                                  # EI_s / EI_1: 1/20 .. 20
        lower[model._e:model._e + 2], upper[model._e:model._e + 2] = -3.0, 3.0
    if model.marker_lateral:                                     # mm
        lower[model._m:model._m + 2], upper[model._m:model._m + 2] = -50.0, 50.0
    if model.tendon_stiffness:                                   # k_j / k_s: 1/7 .. 7
        lower[model._k:model._k + 9], upper[model._k:model._k + 9] = -2.0, 2.0
    if model.gravity and model.axial:                            # EA scales with EI too
        upper[model._a:model._a + 3] = math.log(1e5)
    if model.lead:                                               # mm: < 0 a lead
        lower[24:27] = -3.0
    else:
        x0[24:27] = np.maximum(x0[24:27], 0.1)
    calls = [0]

    def fun(x):
        calls[0] += 1
        r = model.residual(x, u, tip, key="fit", every=every, times=times, labels=labels)
        if progress and calls[0] % 25 == 0:
            progress(f"robot fit: evaluation {calls[0]}, RMSE {1e3 * tip_rmse(r):.2f} mm")
        return r

    model.keep(x0, u, "fit", every, times, labels)
    return least_squares(fun, x0, bounds=(lower, upper), diff_step=1e-4, x_scale="jac",
                         max_nfev=max_nfev)


def servo_at(u, times, labels, shift):
    """The readings u (n x k, time order) at the times t + shift (s), per pattern: linear in
    time between the samples of the same label, held at the pattern's first and last sample
    beyond its ends (a pattern's samples only, never its neighbours')."""
    u = np.asarray(u, float)
    times = np.asarray(times, float)
    labels = np.asarray(labels)
    if u.ndim != 2 or times.shape != (len(u),) or labels.shape != (len(u),):
        raise ValueError(f"u, times, labels: need n x k, n and n (got {u.shape}, "
                         f"{times.shape}, {labels.shape})")
    if not math.isfinite(shift):
        raise ValueError(f"shift: must be finite (got {shift})")
    out = u.copy()
    for label in dict.fromkeys(labels.tolist()):
        rows = np.flatnonzero(labels == label)
        t = times[rows]
        if np.any(np.diff(t) <= 0):
            raise ValueError(f"times: must increase within pattern {label!r}")
        for j in range(u.shape[1]):
            out[rows, j] = np.interp(t + shift, t, u[rows, j])
    return out


def backlash(u, width):
    """The play operator, per column: the output follows u only once u has moved `width`
    (m, >= 0, per column) beyond it in either direction; the samples in time order."""
    out = np.empty_like(u)
    state = u[0].copy()
    for i, ui in enumerate(u):
        state = np.clip(state, ui - width, ui + width)
        out[i] = state
    return out


# ---- the study -----------------------------------------------------------------------------
PARTS = ("statics", "releases", "robot")
FIGURES = dict(statics="validation_statics.png", releases="validation_releases.png",
               robot="validation_robot.png")
QUICK_SHAPES = 2                    # static shapes per material in --quick
QUICK_RELEASE_SECONDS = 0.5         # the one release per material in --quick


def run_statics(ref, quick, progress):
    out = {}
    for material in MATERIALS:
        props = rod_properties(ref, material)
        n_shapes = len(load_statics(ref, material)["gravity"])
        shapes = range(QUICK_SHAPES) if quick else range(n_shapes)
        start = time.perf_counter()
        errors, twist = statics_errors(ref, material, shapes, progress)
        rows, twist_rows = statics_summary(errors, twist, props["length"])
        out[material] = dict(
            shapes=len(shapes), of=n_shapes, length_m=props["length"], table=rows,
            twist=twist_rows, seconds=time.perf_counter() - start,
            conventions=convention_check(ref, material, range(1 if quick else 3)),
            shape_max_mm={str(k): (1e3 * e.max(axis=1)).tolist() for k, e in errors.items()},
            twist_rad=twist.tolist())
    return out


def run_releases(ref, quick, progress):
    arcs = (8,) if quick else (4, 8, 16)
    tests = (1,) if quick else range(1, 11)
    duration = QUICK_RELEASE_SECONDS if quick else 10.0
    out = {}
    for material in MATERIALS:
        rows = []
        for n in tests:
            for k in arcs:
                start = time.perf_counter()
                r = release_errors(ref, material, n, k, duration)
                e = r["error"]
                rows.append(dict(test=n, arcs=k, initial_mm=1e3 * float(e[0]),
                                 max_mm=1e3 * float(e.max()),
                                 rms_mm=1e3 * float(np.sqrt(np.mean(e ** 2))),
                                 first_second_max_mm=1e3 * float(e[r["t"] <= 1.0].max()),
                                 final_mm=1e3 * float(e[-1]),
                                 seconds=time.perf_counter() - start,
                                 t=r["t"][::4].tolist(), error_mm=(1e3 * e[::4]).tolist()))
                if progress:
                    progress(f"{material} release {n}, {k} arcs: max {rows[-1]['max_mm']:.2f} mm")
        out[material] = dict(duration_s=duration, arcs=list(arcs), tests=rows)
    return out


#: the robot model of the page's run: TDCRModel's options beyond the base model
ROBOT_MODEL = dict(axial=True, twist=True, passing_angles=True, section_stiffness=True,
                   tendon_stiffness=True)


def run_robot(ref, quick, progress):
    config = load_tdcr_config(ref)
    model = TDCRModel(config, **ROBOT_MODEL)
    data = {split: load_tdcr(ref, split) for split in ("tendon_pull", "train", "val")}
    times = {split: load_tdcr_times(ref, split) for split in data}
    labels, u, tip = data["train"]
    # --quick: every 40th sample (26, 78 residuals: more than ROBOT_MODEL's 61 numbers; with
    # every 60th, fewer, its two steps left a state at which a val sample did not converge)
    every, max_nfev = (40, 2) if quick else (8, 20)
    start = time.perf_counter()
    fit = fit_tdcr(model, u, tip, every=every, max_nfev=max_nfev, progress=progress,
                   times=times["train"], labels=labels)
    seconds = time.perf_counter() - start
    x = fit.x
    out = dict(model=ROBOT_MODEL, fit_every=every, fit_samples=int(len(u[::every])),
               evaluations=int(fit.nfev), fit_seconds=seconds, parameters={
                   k: (v.tolist() if isinstance(v, np.ndarray) else float(v))
                   for k, v in model.unpack(x).items() if v is not None}, x=x.tolist(),
               splits={})
    stride = 5 if quick else 1          # --quick: every 5th sample of each split
    out["evaluated_every"] = stride
    for split, (labels, u_s, tip_s) in data.items():
        # the tendon pulls are the first rows of train.csv: replayed in their own order
        pred = predict_samples(model, x, u_s, times[split], labels, every=stride)
        labels, u_s, tip_s = labels[::stride], u_s[::stride], tip_s[::stride]
        e = pred - tip_s
        offset = e.mean(axis=0)
        e = e - offset
        out["splits"][split] = dict(
            samples=len(u_s), rmse_mm=1e3 * tip_rmse(e),
            max_mm=1e3 * float(np.linalg.norm(e, axis=1).max()),
            offset_mm=(1e3 * offset).tolist(),
            predicted_mm=(1e3 * (pred - offset)).tolist(), measured_mm=(1e3 * tip_s).tolist(),
            labels=labels)
    # without the friction: the same fit's other parameters, mu = 0
    x0 = x.copy()
    x0[33:36] = 0.0
    out["without_friction_rmse_mm"] = {
        split: 1e3 * tip_rmse(model.residual(x0, u_s, tip_s, every=stride, times=times[split],
                                             labels=labels))
        for split, (labels, u_s, tip_s) in data.items()}
    return out


def figures(results, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    if "statics" in results:
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for material, r in results["statics"].items():
            k = [row["arcs"] for row in r["table"]]
            ax.loglog(k, [row["max_mm"] for row in r["table"]], "o-", label=f"{material}: max")
            ax.loglog(k, [row["rms_mm"] for row in r["table"]], "s--", label=f"{material}: RMS")
        ax.set_xlabel("arcs k (one section)")
        ax.set_ylabel("position error at the 14 stations (mm)")
        ax.set_title("ccdyn against SoRoSim's static shapes")
        ax.set_xticks(ARCS, [str(a) for a in ARCS])
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / FIGURES["statics"], dpi=120)
        plt.close(fig)
    if "releases" in results:
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
        for ax, (material, r) in zip(axes, results["releases"].items()):
            k = max(r["arcs"])
            for row in r["tests"]:
                if row["arcs"] == k:
                    ax.plot(row["t"], row["error_mm"], lw=0.8, label=f"test {row['test']}")
            ax.set_title(f"{material}: tip error, {k} arcs")
            ax.set_xlabel("t (s)")
            ax.grid(True, alpha=0.3)
        axes[0].set_ylabel("tip error (mm)")
        axes[0].legend(fontsize=6, ncol=2)
        fig.tight_layout()
        fig.savefig(out / FIGURES["releases"], dpi=120)
        plt.close(fig)
    if "robot" in results:
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
        for ax, split in zip(axes, ("train", "val")):
            r = results["robot"]["splits"][split]
            meas = np.array(r["measured_mm"])
            meas = meas - meas.mean(axis=0)
            pred = np.array(r["predicted_mm"]) - np.array(r["measured_mm"]).mean(axis=0)
            ax.plot(meas[:, 0], meas[:, 1], ".", ms=2.5, color="k", label="measured")
            ax.plot(pred[:, 0], pred[:, 1], ".", ms=2.5, color="tab:red", label="ccdyn")
            for a, b in zip(meas[::3], pred[::3]):
                ax.plot([a[0], b[0]], [a[1], b[1]], lw=0.4, color="tab:gray")
            ax.set_title(f"{split}: tip RMSE {r['rmse_mm']:.2f} mm ({r['samples']} samples)")
            ax.set_xlabel("x (mm, mean removed)")
            ax.set_ylabel("y (mm)")
            ax.set_aspect("equal")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / FIGURES["robot"], dpi=120)
        plt.close(fig)


def tables(results):
    """The page's tables (markdown) from a results file's contents."""
    lines = []
    if "statics" in results:
        for material, r in results["statics"].items():
            lines += [f"**{material}** (L = {r['length_m']} m, {r['shapes']} of {r['of']} "
                      f"shapes, {14 * r['shapes']} station positions)", "",
                      "| arcs k | max (mm) | RMS (mm) | median of the shapes' max (mm) | "
                      "tip max (mm) | max (% of L) | RMS (% of L) |",
                      "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
            for row in r["table"]:
                lines.append(f"| {row['arcs']} | {row['max_mm']:.3g} | {row['rms_mm']:.3g} | "
                             f"{row['median_shape_max_mm']:.3g} | {row['tip_max_mm']:.3g} | "
                             f"{row['max_pct']:.3g} | {row['rms_pct']:.3g} |")
            lines.append("")
        lines += ["| material | the rod's twist, max (deg) | median (deg) | correlation of "
                  "the twist with the 16-arc error | RMS of the max error, less twisted half "
                  "(mm) | more twisted half (mm) |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
        for material, r in results["statics"].items():
            t = r["twist"]
            lines.append(f"| {material} | {t['max_abs_twist_deg']:.3g} | "
                         f"{t['median_abs_twist_deg']:.3g} | {t['correlation']:.2f} | "
                         f"{t['rms_of_max_mm_less_twisted_half']:.3g} | "
                         f"{t['rms_of_max_mm_more_twisted_half']:.3g} |")
        lines += ["", "| reading of the wrenches (8 arcs) | "
                  + " | ".join(results["statics"]) + " |",
                  "| --- |" + " ---: |" * len(results["statics"])]
        first = next(iter(results["statics"].values()))
        for reading in first["conventions"]:
            lines.append(f"| {reading} | " + " | ".join(
                f"{r['conventions'][reading]:.3g} mm" for r in results["statics"].values())
                + " |")
        lines.append("")
    if "releases" in results:
        lines += ["| material | arcs k | tests | initial tip error, max (mm) | first second, "
                  "max (mm) | whole run, max (mm) | whole run, RMS (mm) | at the end, max (mm) "
                  "| s per run |", "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for material, r in results["releases"].items():
            for k in r["arcs"]:
                rows = [row for row in r["tests"] if row["arcs"] == k]
                rms = math.sqrt(np.mean([row["rms_mm"] ** 2 for row in rows]))
                lines.append(
                    f"| {material} | {k} | {len(rows)} | "
                    f"{max(row['initial_mm'] for row in rows):.3g} | "
                    f"{max(row['first_second_max_mm'] for row in rows):.3g} | "
                    f"{max(row['max_mm'] for row in rows):.3g} | {rms:.3g} | "
                    f"{max(row['final_mm'] for row in rows):.3g} | "
                    f"{np.mean([row['seconds'] for row in rows]):.2g} |")
        lines.append("")
    if "robot" in results:
        r = results["robot"]
        lines += ["| split | samples | tip RMSE (mm) | max (mm) | RMSE with the fitted friction "
                  "set to 0 (mm) |", "| --- | ---: | ---: | ---: | ---: |"]
        for split, row in r["splits"].items():
            lines.append(f"| {split} | {row['samples']} | {row['rmse_mm']:.2f} | "
                         f"{row['max_mm']:.2f} | {r['without_friction_rmse_mm'][split]:.2f} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m ccdyn_studies.validation",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("out", nargs="?", default="docs/figures",
                        help="where the figures and validation_results.json go")
    parser.add_argument("--quick", action="store_true",
                        help="a subset: 2 shapes per material, one 0.5 s release per material, "
                             "a short robot fit (CI's smoke test; not the page's numbers)")
    parser.add_argument("--ref", default=None,
                        help="the reference data's folder (default ../shared/ref beside the "
                             "repository)")
    parser.add_argument("--parts", default=",".join(PARTS),
                        help="comma-separated parts to run (statics, releases, robot; default "
                             "all); the others' results in an existing results file are kept")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--tables", metavar="RESULTS",
                        help="print the page's tables from a results file and exit")
    args = parser.parse_args(argv)
    if args.tables:
        print(tables(json.loads(Path(args.tables).read_text())))
        return 0
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    bad = [p for p in parts if p not in PARTS]
    if bad or not parts:
        parser.error(f"--parts: each must be one of {', '.join(PARTS)}; got {args.parts!r}")
    ref = reference_dir(args.ref)
    if ref is None:
        print("validation study skipped: the reference data (../shared/ref beside the "
              "repository, or --ref DIR) are absent", file=sys.stderr)
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress = None if args.no_progress else (
        lambda text: print(f"validation: {text}", file=sys.stderr, flush=True))
    path = out / "validation_results.json"
    results = {}
    if path.exists() and set(parts) != set(PARTS):
        results = json.loads(path.read_text())
        if results.get("quick") != args.quick:
            results = {}
    results["quick"] = args.quick
    runners = dict(statics=run_statics, releases=run_releases, robot=run_robot)
    ran = {}
    for part in parts:
        start = time.perf_counter()
        ran[part] = runners[part](ref, args.quick, progress)
        results.setdefault("wall_seconds", {})[part] = time.perf_counter() - start
    figures(ran, out)                       # the figures of the parts run now
    results.update(summary(ran))            # the file keeps no per-sample lists
    results["figures"] = sorted(FIGURES[p] for p in PARTS if p in results)
    path.write_text(json.dumps(results, indent=1) + "\n")
    print(json.dumps(results, indent=1))
    return 0


def summary(results):
    """The results without the long per-sample lists."""
    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items()
                    if k not in ("predicted_mm", "measured_mm", "labels", "t", "error_mm",
                                 "shape_max_mm", "twist_rad")}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value
    return strip(results)


if __name__ == "__main__":
    sys.exit(main())
