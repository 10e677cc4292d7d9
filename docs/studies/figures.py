"""The figures the docs show: every paper case with both mass models, and the undamped free
fall through straight in the bending chart.

    python -m ccdyn_studies.figures docs/figures
"""
import sys
from pathlib import Path

from ccdyn_gen import Segment, plots
from ccdyn_gen.simulation.cases import paper_case
from ccdyn_gen.simulation.simulate import simulate


def through_straight_figure(out="docs/figures", backend="c", duration=2.0):
    """The undamped free fall of the paper's robot in the bending chart (README figure)."""
    robot, q0, qd0, tau = paper_case("free-fall", backend=backend, coordinates="bending")
    robot = robot.with_options(segments=[Segment.paper(damping=0.0)] * 2)
    traj = simulate(robot, q0, qd0, duration, actuation=tau, case="free-fall", progress=False)
    return plots.through_straight(traj, Path(out) / "through_straight.png"), traj


def documentation_figures(out="docs/figures", backend="c", duration=2.0):
    """The figures docs/simulation.md shows: every paper case with both mass models.

    Writes <case>_<mass model>_{timelapse,curvature_phi}.png (and the free-fall curvature
    and energy plots) into `out`; flat names so the directory can be committed as is."""
    out = Path(out)
    written = []
    for case in ("free-fall", "in-plane", "out-of-plane"):
        for mm in ("consistent", "paper"):
            robot, q0, qd0, tau = paper_case(case, backend=backend, mass_model=mm)
            traj = simulate(robot, q0, qd0, duration, actuation=tau, case=case, progress=False)
            stem = f"{case}_{mm}_"
            written.append(plots.timelapse(traj, robot, out / f"{stem}timelapse.png"))
            if case == "free-fall":
                written.append(plots.curvatures(traj, out / f"{stem}curvature.png"))
                written.append(plots.energy(traj, out / f"{stem}energy.png"))
            else:
                written.append(plots.curvature_and_phi(traj, out / f"{stem}curvature_phi.png"))
    written.append(through_straight_figure(out, backend, duration)[0])
    return written


if __name__ == "__main__":
    for p in documentation_figures(sys.argv[1] if len(sys.argv) > 1 else "docs/figures"):
        print(p)
