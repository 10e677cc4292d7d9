"""The figure of docs/tendons.md: the paper's two-section robot bent by one tendon that runs
through both sections, statics under gravity for several tensions, and the bending angles
against the tension with and without gravity (the closed form of parallel routing).

    python -m ccdyn_studies.tendons docs/figures
"""
import sys
from pathlib import Path

import numpy as np

from ccdyn_gen import Robot, Segment, Tendon

TENSIONS = (0.0, 25.0, 50.0, 100.0, 150.0)
OFFSET = 0.02          # m, the tendon's radial offset
ANGLE = np.pi / 2      # on the upper side (y of the base frame is up)


def tendon_robot(gravity=(0.0, -9.8067, 0.0), backend="c"):
    """The paper's robot (Table 1) with one tendon from the base to the tip of section 2."""
    return Robot([Segment.paper()] * 2, coordinates="bending", gravity=gravity, backend=backend,
                 tendons=[Tendon(end_section=1, angle=ANGLE, offset=OFFSET)])


def tendon_path(robot, u, n_points=41):
    """The backbone (z, y) and the tendon's path in the vertical plane (the motion stays there:
    the tendon and gravity act in it)."""
    p = robot.backbone(u, n_points).reshape(-1, 3)
    t = np.gradient(p, axis=0)
    t /= np.linalg.norm(t, axis=1)[:, None]
    y_slice = np.stack([-t[:, 1], t[:, 2]], axis=1)            # (z, y) components
    backbone = p[:, [2, 1]]
    return backbone, backbone + OFFSET * y_slice


def tendon_figure(out="docs/figures", backend="c"):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    robot = tendon_robot(backend=backend)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4.2))
    for T in TENSIONS:
        u = robot.static_equilibrium([T])
        backbone, path = tendon_path(robot, u)
        line, = ax.plot(backbone[:, 0], backbone[:, 1], lw=2, label=f"T = {T:g} N")
        ax.plot(path[:, 0], path[:, 1], lw=0.8, ls="--", color=line.get_color())
    ax.set_aspect("equal")
    ax.set_xlabel("z (m, base tangent)")
    ax.set_ylabel("y (m, up)")
    ax.set_title("static shapes under gravity (dashed: the tendon)")
    ax.legend(fontsize=8, loc="upper left")
    sweep = np.linspace(0, 150, 16)
    weightless = tendon_robot(gravity=(0.0, 0.0, 0.0), backend=backend)
    for rob, style, what in ((robot, "-", "gravity"), (weightless, ":", "no gravity")):
        theta = np.array([rob.static_equilibrium([T])[1::3] for T in sweep])   # ty = theta
        for s in range(2):
            bx.plot(sweep, theta[:, s], style, color=f"C{s}",
                    label=f"section {s + 1}, {what}")
    seg = Segment.paper()
    EA = seg.youngs_modulus * np.pi * seg.radius ** 2
    M = sweep * OFFSET
    L = (EA - sweep) / (EA / seg.rest_length - M * M / seg.bending_stiffness)
    bx.plot(sweep, L * L * M / seg.bending_stiffness, "k+", ms=5,
            label="closed form (no gravity)")
    bx.set_xlabel("tension T (N)")
    bx.set_ylabel("bending angle ty (rad)")
    bx.set_title("bending against tension")
    bx.legend(fontsize=8)
    fig.tight_layout()
    path = Path(out) / "tendons.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


if __name__ == "__main__":
    print(tendon_figure(sys.argv[1] if len(sys.argv) > 1 else "docs/figures"))
