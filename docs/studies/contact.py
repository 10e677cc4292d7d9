"""The worked cases of docs/contact.md, with their figures and numbers:

(a) the paper's robot released bent (the free fall) onto a plane below it, damped, coming to
    rest on it: the time-lapse with the plane and the contact forces, and the plane's total
    normal force against time settling at the share of the weight the base does not carry;
(b) a tendon-driven robot pressing its tip on a frictionless wall: statics over a sweep of
    tensions, the wall's normal force against the tension, beside an independent
    virtual-work balance (the robot's own statics under the tension and a tip force normal
    to the wall, whose size a scalar root-find makes the tip's penetration k d^p's);
(c) a robot bent by a tendon inside a straight tube, whose wall stops it: the backbone inside
    the tube's outline and the wall's forces, along a slow actuated run.

The cases run on the public API: the robot carries its obstacles (Robot(...,
obstacles=[...], contact=Contact(...))), robot.simulate integrates it with whatever integrator
simulate chooses by default for it (recorded in the results with its real-time factor) and
records the contact per sample (traj.contact_s, contact_forces, contact_touching, ...), and
robot.static_equilibrium balances the statics with the contact forces.

    python -m ccdyn_studies.contact docs/figures [--quick]

writes contact_fall.png, contact_fall_force.png, contact_wall.png, contact_tube.png and
contact_results.json (the numbers the page quotes) into the directory. --quick: shorter runs
and sweeps (a smoke test of a few seconds; its numbers are not the page's).
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy import optimize

from ccdyn_gen import Robot, Segment, Tendon, plots
from ccdyn_gen.model.contact import Contact, ContactModel, Plane, Tube
from ccdyn_gen.simulation.cases import paper_case

G = 9.8067
RHO = 0.0325                     # the paper's segment radius (m)
#: (a) the plane's height below the base (m): the free fall's tip sags through it
FALL_PLANE_Y = -0.075
#: (b) the tensions (N) and the wall's height y (m), parallel to the rest axis: the free tip's
#: sphere reaches it from about 70 N
WALL_TENSIONS = np.linspace(60.0, 160.0, 11)
WALL_Y = 0.18
#: (c) the tube's inner radius (m): the tendon would bend the robot far beyond it
TUBE_RADIUS = 0.06
TUBE_TENSION = 120.0


def simulate_with_contact(robot, q0, qd0, duration, actuation, samples_per_second=200):
    """robot.simulate on the robot's own obstacles, sampled samples_per_second, on simulate's
    default integrator; the trajectory and what ran it (integrator, method, tolerances,
    Jacobian, wall time, real time factor, right-hand sides, steps)."""
    t_eval = np.linspace(0.0, duration, int(round(duration * samples_per_second)) + 1)
    traj = robot.simulate(q0, qd0, duration, actuation=actuation, t_eval=t_eval,
                          progress=False)
    if traj.status != 0:
        raise RuntimeError(f"simulate did not reach the end: {traj.message}")
    run = dict(integrator=traj.solver.get("integrator"), method=traj.solver.get("method"),
               rtol=traj.solver.get("rtol"), atol=traj.solver.get("atol"),
               jacobian=traj.solver.get("jacobian"), wall_time=traj.wall_time, real_time_factor=duration / traj.wall_time,
               rhs_calls=traj.n_rhs, steps=traj.n_steps)
    return traj, run


def contact_at(robot, q):
    """The ContactForces of the robot's obstacles at the static state q (at rest)."""
    model = ContactModel(robot, robot.obstacles, robot.contact, robot.contact_stations,
                         robot.contact_radius)
    return model, model.evaluate(q, np.zeros(robot.n_dof))


# ---- (a) falling onto a plane ----------------------------------------------------------------
def falling_case(out, backend="c", quick=False):
    robot, q0, qd0, tau = paper_case("free-fall", backend=backend, coordinates="bending")
    plane = Plane([0.0, FALL_PLANE_Y, 0.0], [0.0, 1.0, 0.0])
    robot = robot.with_options(obstacles=[plane], contact=Contact())
    duration = 0.3 if quick else 2.0
    traj, run = simulate_with_contact(robot, q0, qd0, duration, np.asarray(tau, float))
    # the balance at rest, static_equilibrium with the robot's plane from the run's end: the
    # plane's share of the weight
    rest = robot.static_equilibrium(np.asarray(tau, float), q0=traj.q[-1])
    model, at_rest = contact_at(robot, rest)
    weight = sum(seg.mass for seg in robot.segments) * G
    plots.timelapse(traj, robot, Path(out) / "contact_fall.png", interval=0.1,
                    variant=["falling onto a plane, contact defaults"])
    normal = traj.contact_forces[..., 1].sum(axis=-1)   # the plane's normal is +y
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 3.4), layout="constrained")
    ax.plot(traj.t, normal, "k", lw=1.2, label="plane's normal force (simulate)")
    ax.axhline(at_rest.total[1], color="tab:red", ls="--", lw=1,
               label=f"at rest (static_equilibrium): {at_rest.total[1]:.3f} N")
    ax.axhline(weight, color="0.5", ls=":", lw=1, label=f"weight {weight:.3f} N")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("total normal force (N)")
    plots.set_title(ax, "the paper's robot falling onto a plane: the plane's force")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    plots._save(fig, Path(out) / "contact_fall_force.png")
    return dict(duration=duration, **run, stations=len(model.stations), weight=weight,
                plane_force_end=float(normal[-1]), plane_force_at_rest=float(at_rest.total[1]),
                max_penetration_run=float(traj.contact_penetration.max()),
                max_penetration_at_rest=float(at_rest.penetration.max()),
                touching_end=int(traj.contact_touching[-1].sum()),
                touching_at_rest=int(at_rest.touching.sum()))


# ---- (b) a tendon pressing the tip on a wall ---------------------------------------------------
def tendon_robot(backend="c"):
    """The paper's two sections, one tendon from the base to section 2's tip, no gravity."""
    return Robot([Segment.paper()] * 2, coordinates="bending", gravity=(0.0, 0.0, 0.0),
                 backend=backend, tendons=[Tendon(end_section=1, angle=np.pi / 2, offset=0.02)])


def wall_force_by_tip_force(robot, contact, tension, wall_y, q0, upper):
    """The independent balance: the robot's statics under the tension and a tip force
    (0, -F, 0) (Robot.static_equilibrium, the tip wrench's virtual work -J_tip^T w), F found
    by brentq such that F = k d^p with d the tip sphere's penetration of the wall y = wall_y.
    0 where the free tip does not reach the wall; upper (N): a force above the root (the
    bracket's end, doubled until it is)."""
    def mismatch(F):
        q = robot.static_equilibrium([tension], tip_wrench=[0.0, -F, 0.0, 0.0, 0.0, 0.0],
                                     q0=q0)
        depth = robot.tip_position(q)[1] + RHO - wall_y
        return F - contact.stiffness * max(depth, 0.0) ** contact.exponent
    if mismatch(0.0) >= 0.0:
        return 0.0
    while mismatch(upper) <= 0.0:
        upper *= 2.0
    return optimize.brentq(mismatch, 0.0, upper, xtol=1e-14, rtol=1e-13)


def wall_case(out, backend="c", quick=False):
    contact = Contact(friction=0.0)
    wall = Plane([0.0, WALL_Y, 0.0], [0.0, -1.0, 0.0])
    robot = tendon_robot(backend).with_options(obstacles=[wall], contact=contact)
    tensions = WALL_TENSIONS[::4] if quick else WALL_TENSIONS
    q = robot.static_equilibrium([tensions[0]], obstacles=[])
    contact_force, independent, shapes, touching = [], [], [], []
    start = time.perf_counter()
    for T in tensions:   # each from the last shape
        q = robot.static_equilibrium([T], q0=q)
        contact_force.append(-contact_at(robot, q)[1].total[1])
        shapes.append(q)
    solve_time = time.perf_counter() - start
    free = robot.with_options(obstacles=[])   # the independent balance: no contact in it
    for T, q, F in zip(tensions, shapes, contact_force):
        touching.append(int(contact_at(robot, q)[1].touching.sum()))
        independent.append(wall_force_by_tip_force(free, contact, T, WALL_Y, q,
                                                   upper=2.0 * F + 1e-3))
    contact_force, independent = np.array(contact_force), np.array(independent)
    pressed = independent > 0
    rel = np.abs(contact_force - independent)[pressed] / independent[pressed]
    import matplotlib.pyplot as plt
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4.2), layout="constrained")
    colors = plt.get_cmap("viridis")(np.linspace(0, 0.9, len(tensions)))
    box = (-0.05, 0.5, -0.05, WALL_Y + 0.08)
    plots.draw_obstacles(ax, [wall], "side", box)
    for q, T, c in zip(shapes, tensions, colors):
        p = robot.backbone(q, 31).reshape(-1, 3)
        ax.plot(p[:, 2], p[:, 1], color=c, lw=1.5, label=f"T = {T:g} N")
    ax.plot([0], [0], "ks", ms=6)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("z (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("static shapes against the wall (grey), no gravity", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right", ncol=2)
    bx.plot(tensions, contact_force, "o-", color="tab:blue", label="contact statics (wall)")
    bx.plot(tensions, independent, "k+", ms=10, label="tip-force balance (independent)")
    bx.set_xlabel("tendon tension T (N)")
    bx.set_ylabel("wall's normal force on the tip (N)")
    bx.set_title("the wall's force against the tension", fontsize=10)
    bx.grid(alpha=0.3)
    bx.legend(fontsize=8)
    plots._save(fig, Path(out) / "contact_wall.png")
    return dict(tensions=tensions.tolist(), wall_force=contact_force.tolist(),
                independent=independent.tolist(), touching=touching,
                max_relative_difference=float(rel.max()) if rel.size else None,
                solve_time=solve_time, wall_y=WALL_Y)


# ---- (c) bent inside a tube ------------------------------------------------------------------
def tube_case(out, backend="c", quick=False):
    """The tendon robot with gravity inside a straight tube along its base axis; the tension
    ramps from 0 to TUBE_TENSION over the first half of the run and holds, bending it until
    the wall stops it."""
    tube = Tube([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], TUBE_RADIUS)
    robot = Robot([Segment.paper()] * 2, coordinates="bending", backend=backend,
                  tendons=[Tendon(end_section=1, angle=np.pi / 2, offset=0.02)],
                  obstacles=[tube], contact=Contact())
    duration = 0.2 if quick else 2.0

    def tension(t, q, qd):
        return [TUBE_TENSION * min(1.0, 2.0 * t / duration)]
    q0 = robot.static_equilibrium([0.0])   # at rest on the tube's floor
    traj, run = simulate_with_contact(robot, q0, np.zeros(robot.n_dof), duration, tension)
    plots.timelapse(traj, robot, Path(out) / "contact_tube.png", interval=duration / 10,
                    variant=[f"inside a tube of radius {1e3 * TUBE_RADIUS:g} mm, "
                             f"tension ramped to {TUBE_TENSION:g} N"])
    free = robot.static_equilibrium([TUBE_TENSION], obstacles=[])
    radial = np.hypot(*robot.backbone(free, 31).reshape(-1, 3)[:, :2].T).max()
    return dict(duration=duration, **run, tube_radius=TUBE_RADIUS, tension=TUBE_TENSION,
                free_radial_excursion=float(radial),
                max_penetration=float(traj.contact_penetration.max()),
                max_penetration_fraction=float(traj.contact_penetration.max() / RHO),
                touching_end=int(traj.contact_touching[-1].sum()),
                wall_force_end=float(np.linalg.norm(traj.contact_forces[-1], axis=-1).sum()))


def contact_study(out="docs/figures", backend="c", quick=False):
    """The three cases; writes their figures and contact_results.json into out and returns
    the results."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = dict(quick=quick, fall=falling_case(out, backend, quick),
                   wall=wall_case(out, backend, quick), tube=tube_case(out, backend, quick))
    (out / "contact_results.json").write_text(json.dumps(results, indent=1) + "\n")
    return results


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m ccdyn_studies.contact",
                                     description="the worked cases of docs/contact.md")
    parser.add_argument("out", nargs="?", default="docs/figures")
    parser.add_argument("--quick", action="store_true", help="short runs, a smoke test")
    parser.add_argument("--backend", choices=("c", "numpy"), default="c")
    args = parser.parse_args(argv)
    print(json.dumps(contact_study(args.out, args.backend, args.quick), indent=1))


if __name__ == "__main__":
    sys.exit(main())
