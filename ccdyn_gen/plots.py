"""Figures of simulated trajectories (matplotlib, Agg backend; no display needed).

    from ccdyn_gen import plots
    plots.curvatures(traj, "curvature.png")          # kappa_i(t), like the paper's Fig. 5
    plots.curvature_and_phi(traj, "kappa_phi.png")   # kappa_i(t) and phi_i(t), Fig. 7
    plots.timelapse(traj, robot, "timelapse.png")    # fading backbone frames, Figs. 4 and 6
    plots.energy(traj, "energy.png")
    plots.animation(traj, robot, "animation.gif")    # needs pillow

``python -m ccdyn_studies.figures DIR`` regenerates the figures that the docs show.
"""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DPI = 100
SEGMENT_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _title(traj, what):
    parts = [what]
    if traj.case:
        parts.append(traj.case)
    mm = traj.robot.get("mass_model") if traj.robot else None
    if mm:
        parts.append(f"{mm} mass")
    return " - ".join(parts)


def _save(fig, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def curvatures(traj, path):
    """kappa_i = 1/r_i over time (paper Fig. 5)."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    for i in range(traj.n_segments):
        ax.plot(traj.t, traj.kappa[:, i], color=SEGMENT_COLORS[i % 6], label=f"$\\kappa_{i + 1}$")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("curvature (1/m)")
    ax.set_title(_title(traj, "curvature"))
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def curvature_and_phi(traj, path):
    """kappa_i(t) above, phi_i(t) below (paper Fig. 7)."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True, layout="constrained")
    for i in range(traj.n_segments):
        c = SEGMENT_COLORS[i % 6]
        ax1.plot(traj.t, traj.kappa[:, i], color=c, label=f"$\\kappa_{i + 1}$")
        ax2.plot(traj.t, traj.q[:, 3 * i + 2], color=c, label=f"$\\varphi_{i + 1}$")
    ax1.set_ylabel("curvature (1/m)")
    ax2.set_ylabel("bending-plane angle (rad)")
    ax2.set_xlabel("t (s)")
    ax1.set_title(_title(traj, "curvature and bending-plane rotation"))
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(loc="best")
    return _save(fig, path)


def frame_indices(t, interval):
    """Indices of the samples nearest to 0, interval, 2 interval, ... <= t[-1]."""
    t = np.asarray(t)
    if len(t) == 0:
        return np.array([], dtype=int)
    times = np.arange(t[0], t[-1] + 1e-9, interval)
    idx = np.clip(np.searchsorted(t, times), 0, len(t) - 1)
    prev = np.clip(idx - 1, 0, len(t) - 1)
    idx = np.where(np.abs(t[prev] - times) <= np.abs(t[idx] - times), prev, idx)
    return np.unique(idx)


def _views(robot, q, n_points=31, traj=None, idx=None):
    """Backbone points (F, N, P, 3) of the states q (F, 3N); with traj and idx of a
    trajectory whose base moved, each frame at its sample's base pose."""
    if traj is not None and getattr(traj, "base_rotation", None) is not None:
        return np.stack([robot.at_base_pose(traj.base_rotation[k], traj.base_position[k])
                         .backbone(traj.q[k], n_points=n_points) for k in idx])
    return robot.backbone(np.atleast_2d(q), n_points=n_points)


# world axes: x = 0, y = 1 (up), z = 2 (along the base)
VIEWS = {"side": (2, 1, "z (m)", "y (m)", "side view (y-z plane)"),
         "top": (2, 0, "z (m)", "x (m)", "top view (x-z plane)")}


def _draw_frames(ax, pts, view, alphas):
    h, v, xl, yl, title = VIEWS[view]
    for f in range(pts.shape[0]):
        for i in range(pts.shape[1]):
            ax.plot(pts[f, i, :, h], pts[f, i, :, v], color=SEGMENT_COLORS[i % 6],
                    alpha=alphas[f], lw=2.0 if f == 0 else 1.4)
            ax.plot(pts[f, i, -1, h], pts[f, i, -1, v], "o", ms=2.5,
                    color=SEGMENT_COLORS[i % 6], alpha=alphas[f])
    ax.plot([0], [0], "ks", ms=6)
    ax.set_xlabel(xl)
    ax.set_ylabel(yl)
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)


def timelapse(traj, robot, path, interval=None):
    """Backbone shapes every `interval` s (default: the case's: 0.05 s free fall, 0.067 s
    bending), fading as time goes on (paper Figs. 4 and 6); side view (y up, z along the
    base) and top view (x-z plane, shows out-of-plane motion)."""
    if interval is None:
        from .simulation.cases import PAPER_CASES
        interval = PAPER_CASES.get(traj.case, {}).get("frame_interval", 0.05)
    idx = frame_indices(traj.t, interval)
    pts = _views(robot, traj.q[idx], traj=traj, idx=idx)
    alphas = np.linspace(1.0, 0.12, len(idx)) if len(idx) > 1 else np.ones(1)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), layout="constrained")
    for ax, view in zip(axes, ("side", "top")):
        _draw_frames(ax, pts, view, alphas)
    fig.suptitle(_title(traj, f"time-lapse, {len(idx)} frames {interval:g} s apart "
                              f"(t = 0 .. {traj.t[idx[-1]]:.2f} s; fading with time)"),
                 fontsize=10)
    return _save(fig, path)


def energy(traj, path):
    """Total energy T + V over time (and T, V when the trajectory carries them)."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    ax.plot(traj.t, traj.energy, "k", label="T + V")
    if traj.kinetic is not None and len(traj.kinetic) == len(traj.t):
        ax.plot(traj.t, traj.kinetic, color="tab:red", lw=1, label="T")
        ax.plot(traj.t, traj.potential, color="tab:blue", lw=1, label="V")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("energy (J)")
    ax.set_title(_title(traj, "energy"))
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def animation(traj, robot, path, fps=25, speed=0.25, trail=True):
    """A GIF of the backbone (side and top view) via PillowWriter; `speed` is the playback
    rate relative to real time (0.25: four times slower). Returns the path, or None if
    pillow is not installed."""
    try:
        import PIL  # noqa: F401
    except ImportError:
        return None
    from matplotlib.animation import FuncAnimation, PillowWriter
    dt = speed / fps
    idx = frame_indices(traj.t, dt)
    pts = _views(robot, traj.q[idx], traj=traj, idx=idx)
    lim = {}
    for view, (h, v, *_rest) in VIEWS.items():
        lim[view] = [(pts[..., k].min(), pts[..., k].max()) for k in (h, v)]
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.6), layout="constrained")
    lines = {}
    for ax, view in zip(axes, ("side", "top")):
        h, v, xl, yl, title = VIEWS[view]
        (x0, x1), (y0, y1) = lim[view]
        pad = 0.05 * max(x1 - x0, y1 - y0, 0.05)
        ax.set_xlim(x0 - pad, x1 + pad)
        ax.set_ylim(y0 - pad, y1 + pad)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.plot([0], [0], "ks", ms=6)
        if trail:
            ax.plot(pts[0, :, :, h].ravel(), pts[0, :, :, v].ravel(), color="0.7", lw=1)
        lines[view] = [ax.plot([], [], color=SEGMENT_COLORS[i % 6], lw=2.5)[0]
                       for i in range(pts.shape[1])]
    label = fig.suptitle("", fontsize=10)

    def draw(f):
        for view, (h, v, *_rest) in VIEWS.items():
            for i, line in enumerate(lines[view]):
                line.set_data(pts[f, i, :, h], pts[f, i, :, v])
        label.set_text(_title(traj, f"t = {traj.t[idx[f]]:.3f} s"))
        return [ln for ls in lines.values() for ln in ls] + [label]

    anim = FuncAnimation(fig, draw, frames=len(idx), blit=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(path, writer=PillowWriter(fps=fps), dpi=72)
    plt.close(fig)
    return path


def case_figures(traj, robot, out, prefix="", animate=False):
    """All figures of one run into directory `out`; returns the list of paths written."""
    out = Path(out)
    paths = [curvatures(traj, out / f"{prefix}curvature.png"),
             curvature_and_phi(traj, out / f"{prefix}curvature_phi.png"),
             timelapse(traj, robot, out / f"{prefix}timelapse.png"),
             energy(traj, out / f"{prefix}energy.png")]
    if animate:
        gif = animation(traj, robot, out / f"{prefix}animation.gif")
        if gif is not None:
            paths.append(gif)
    return paths


def through_straight(traj, path):
    """Bending chart: tx, ty of every segment over time (crossing zero: through straight)
    and the relative change of T + V (flat when undamped)."""
    q = np.asarray(traj.q)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), dpi=100, sharex=True,
                                 gridspec_kw={"height_ratios": [2.2, 1]})
    for i in range(q.shape[1] // 3):
        a1.plot(traj.t, q[:, 3 * i], lw=1, label=f"tx_{i + 1}")
        a1.plot(traj.t, q[:, 3 * i + 1], lw=1, label=f"ty_{i + 1}")
    a1.axhline(0.0, color="gray", lw=0.6)
    a1.set_ylabel("bending vector (rad)")
    a1.legend(fontsize=8, ncol=4)
    a1.set_title(_title(traj, "through straight (bending chart)"))
    scale = float(np.max(np.abs(traj.kinetic))) if traj.kinetic is not None else 1.0
    a2.plot(traj.t, (traj.energy - traj.energy[0]) / scale, color="k", lw=1)
    a2.set_ylabel("(E - E(0)) / max T")
    a2.set_xlabel("t (s)")
    a2.ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    return _save(fig, path)
