"""The figure of docs/kinematics.md: the paper's robot (Table 1, two segments, bending
chart) at rest, bent by its actuators under gravity, with and without a force at
mid-length, the station frames drawn along the loaded backbone.

    python -m ccdyn_studies.kinematics docs/figures
"""
import sys
from pathlib import Path

import numpy as np

from ccdyn_gen import PointLoad, Robot

GRAVITY = (0.0, -9.8067, 0.0)
ACTUATION = (0.0, -60.0, 60.0, 60.0, -60.0, 0.0)   # N: section 1 bends one way, section 2 another
FORCE = (0.0, 3.0, 0.0)                           # N, world frame, at mid-length


def loaded_shapes(backend="c"):
    """(robot, shape under the actuation and gravity, the same with the mid-length force, the
    load): static equilibria of the paper's robot (Table 1, bending chart)."""
    robot = Robot.paper(2, coordinates="bending", gravity=GRAVITY, backend=backend)
    load = PointLoad(robot.rest_lengths().sum() / 2, force=FORCE)
    bent = robot.static_equilibrium(actuation=ACTUATION)
    return robot, bent, robot.static_equilibrium(actuation=ACTUATION, loads=[load]), load


def kinematics_figure(out="docs/figures", backend="c"):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    robot, bent, loaded, load = loaded_shapes(backend)
    total = robot.rest_lengths().sum()
    fig = plt.figure(figsize=(7.0, 6.0))
    ax = fig.add_subplot(projection="3d")
    s_line = np.linspace(0.0, total, 101)
    for q, style, label in ((bent, ":", "actuated, under gravity"),
                            (loaded, "-", f"with F = {load.force} N at s = {load.s:g} m")):
        p = robot.pose(q, s_line)[0]
        ax.plot(p[:, 0], p[:, 2], p[:, 1], style, color="k", lw=2, label=label)
    stations = np.linspace(0.0, total, 9)
    p, R = robot.pose(loaded, stations)
    length = 0.04
    for k in range(len(stations)):   # the station frames' axes
        for axis, color in zip(range(3), ("tab:red", "tab:green", "tab:blue")):
            tip = p[k] + length * R[k][:, axis]
            ax.plot([p[k, 0], tip[0]], [p[k, 2], tip[2]], [p[k, 1], tip[1]], color=color,
                    lw=1.2)
    p_load = robot.pose(loaded, load.s)[0]
    f = 0.03 * np.asarray(load.force)
    ax.quiver(p_load[0] - f[0], p_load[2] - f[2], p_load[1] - f[1], f[0], f[2], f[1],
              color="tab:orange", lw=2)
    ax.text(p_load[0], p_load[2], p_load[1] - 0.1, "F", color="tab:orange")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m, base tangent)")
    ax.set_zlabel("y (m, up)")
    shape = np.concatenate([robot.pose(q, s_line)[0] for q in (bent, loaded)])[:, [0, 2, 1]]
    centre = (shape.max(axis=0) + shape.min(axis=0)) / 2
    half = (shape.max(axis=0) - shape.min(axis=0)).max() / 2 + 0.03
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=20, azim=-60)
    ax.set_title("station frames (red x, green y, blue tangent)\nand a mid-length load")
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    path = Path(out) / "kinematics.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


if __name__ == "__main__":
    print(kinematics_figure(sys.argv[1] if len(sys.argv) > 1 else "docs/figures"))
