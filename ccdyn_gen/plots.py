"""Figures of simulated trajectories (matplotlib, Agg backend; no display needed).

    from ccdyn_gen import plots
    plots.curvatures(traj, "curvature.png")          # kappa_i(t), like the paper's Fig. 5
    plots.curvature_and_phi(traj, "kappa_phi.png")   # kappa_i(t) and phi_i(t), Fig. 7
    plots.timelapse(traj, robot, "timelapse.png")    # backbone frames coloured by time, Figs. 4, 6
    plots.energy(traj, "energy.png")
    plots.animation(traj, robot, "animation.gif")    # needs pillow

Pass robot= to the curvature figures of a robot whose sections have several arcs: the
legends then say "section s, arc a".

``python -m ccdyn_studies.figures DIR`` regenerates the figures that the docs show.
"""
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DPI = 100
#: Below this bending angle theta (rad) a segment counts as straight: its bending-plane angle
#: phi is undefined and the phi panel leaves a gap there.
STRAIGHT_THETA = 1e-9
#: The colormap of the time-lapse's frames (early: dark, late: light).
TIME_COLORMAP = "viridis"


def segment_colors(n):
    """n distinct colours, one per arc: tab10 up to 10, tab20 up to 20, else samples of a
    continuous colormap (no colour repeats)."""
    if n <= 10:
        return [plt.get_cmap("tab10")(k) for k in range(n)]
    if n <= 20:
        return [plt.get_cmap("tab20")(k) for k in range(n)]
    return [plt.get_cmap("turbo")(x) for x in np.linspace(0.05, 0.95, n)]


def segment_labels(n, arcs=None):
    """Legend names of the n arcs: "section s" when every section is one arc, else
    "section s, arc a" (arcs: the arcs per section, e.g. robot.arcs)."""
    arcs = tuple(arcs) if arcs is not None else (1,) * n
    if sum(arcs) != n:
        raise ValueError(f"arcs {arcs} do not add up to the trajectory's {n} segments")
    if all(k == 1 for k in arcs):
        return [f"section {s + 1}" for s in range(n)]
    return [f"section {s + 1}, arc {a + 1}" for s, k in enumerate(arcs) for a in range(k)]


def _title(traj, what):
    parts = [what]
    if traj.case:
        parts.append(traj.case)
    mm = traj.robot.get("mass_model") if traj.robot else None
    if mm:
        parts.append(f"{mm} mass")
    return " - ".join(parts)


def _wrapped(text, width_inches, fontsize):
    """text wrapped to a width (about 0.55 fontsize points per character)."""
    return textwrap.fill(text, max(int(width_inches * 72 / (0.55 * fontsize)), 20))


def set_title(ax, text, fontsize=11):
    """An axes title that wraps instead of running off the figure (centred on the axes,
    it gets 80 % of the figure's width)."""
    return ax.set_title(_wrapped(text, 0.8 * ax.figure.get_figwidth(), fontsize),
                        fontsize=fontsize)


def set_suptitle(fig, text, fontsize=10):
    """A figure title that wraps instead of running off the figure."""
    return fig.suptitle(_wrapped(text, 0.9 * fig.get_figwidth(), fontsize), fontsize=fontsize)


def chart_curvature_and_phi(traj):
    """(kappa, phi), each (K, N): the curvature and the bending-plane angle of every segment
    computed from the trajectory's chart (docs/model.md, Generalized coordinates and charts).
    Bending chart (tx, ty, L): theta = hypot(tx, ty), kappa = theta / L, phi = atan2(ty, tx);
    paper chart (theta, r, phi): kappa = 1 / r. phi is NaN where a segment is straight
    (theta <= STRAIGHT_THETA: undefined) and unwrapped (no 2 pi jumps) over the rest."""
    q = np.asarray(traj.q, dtype=float)
    a, b, c = q[:, 0::3], q[:, 1::3], q[:, 2::3]
    if traj.coordinates == "bending":
        theta = np.hypot(a, b)
        kappa = theta / c
        phi = np.arctan2(b, a)
    else:
        theta, kappa, phi = a, 1.0 / b, c.copy()
    phi[~(theta > STRAIGHT_THETA)] = np.nan
    for column in phi.T:   # unwrap each segment over its defined samples
        defined = np.isfinite(column)
        column[defined] = np.unwrap(column[defined])
    return kappa, phi


def through_straight_between(phi):
    """(K - 1, N) booleans: between samples k and k + 1 the segment passed through straight
    (its bending direction turned by more than pi / 2, phi jumping by about pi), so a line of
    phi must break there."""
    return np.abs(np.diff(phi, axis=0)) > np.pi / 2


def _with_gaps(t, y, breaks):
    """t and y with a NaN sample inserted between k and k + 1 wherever breaks[k]."""
    at = np.flatnonzero(breaks) + 1
    return np.insert(np.asarray(t, float), at, np.nan), np.insert(y, at, np.nan)


def _save(fig, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _legend(ax, n):
    ax.legend(loc="best", fontsize=9 if n <= 4 else 7, ncol=1 if n <= 4 else 2)


def curvatures(traj, path, robot=None):
    """kappa_i over time (paper Fig. 5), one line per arc."""
    kappa, _ = chart_curvature_and_phi(traj)
    n = traj.n_segments
    fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    for i, (color, label) in enumerate(zip(segment_colors(n), segment_labels(n, getattr(robot, "arcs", None)))):
        ax.plot(traj.t, kappa[:, i], color=color, label=label)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("curvature $\\kappa$ (1/m)")
    set_title(ax, _title(traj, "curvature"))
    ax.grid(alpha=0.3)
    _legend(ax, n)
    return _save(fig, path)


def curvature_and_phi(traj, path, robot=None):
    """kappa_i(t) above, phi_i(t) below (paper Fig. 7), from the trajectory's chart
    (chart_curvature_and_phi); the phi lines have gaps where a segment is or passes through
    straight (phi undefined)."""
    kappa, phi = chart_curvature_and_phi(traj)
    breaks = through_straight_between(phi)
    n = traj.n_segments
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True, layout="constrained")
    for i, (color, label) in enumerate(zip(segment_colors(n), segment_labels(n, getattr(robot, "arcs", None)))):
        ax1.plot(traj.t, kappa[:, i], color=color, label=label)
        ax2.plot(*_with_gaps(traj.t, phi[:, i], breaks[:, i]), color=color, label=label)
    ax1.set_ylabel("curvature $\\kappa$ (1/m)")
    ax2.set_ylabel("bending-plane angle $\\varphi$ (rad)")
    ax2.set_xlabel("t (s)")
    set_title(ax1, _title(traj, "curvature and bending-plane rotation"))
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    _legend(ax1, n)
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


def _draw_frames(ax, pts, view, colors):
    """Every frame's backbone in its time's colour; dots at the ends of the arcs."""
    h, v, xl, yl, title = VIEWS[view]
    for f in range(pts.shape[0]):
        backbone = pts[f].reshape(-1, 3)
        ax.plot(backbone[:, h], backbone[:, v], color=colors[f], lw=2.0 if f == 0 else 1.3)
        ax.plot(pts[f, :, -1, h], pts[f, :, -1, v], "o", ms=2.5, color=colors[f])
    ax.plot([0], [0], "ks", ms=6)
    ax.set_xlabel(xl)
    ax.set_ylabel(yl)
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)


def timelapse(traj, robot, path, interval=None):
    """Backbone shapes every `interval` s (default: the case's: 0.05 s free fall, 0.067 s
    bending) coloured by time (the colour bar; paper Figs. 4 and 6), dots at the ends of the
    arcs; side view (y up, z along the base) and top view (x-z plane, shows out-of-plane
    motion)."""
    if interval is None:
        from .simulation.cases import PAPER_CASES
        interval = PAPER_CASES.get(traj.case, {}).get("frame_interval", 0.05)
    idx = frame_indices(traj.t, interval)
    pts = _views(robot, traj.q[idx], traj=traj, idx=idx)
    times = traj.t[idx]
    t_end = float(times[-1]) if times[-1] > times[0] else float(times[0]) + interval
    norm = matplotlib.colors.Normalize(vmin=float(times[0]), vmax=t_end)
    cmap = plt.get_cmap(TIME_COLORMAP)
    colors = cmap(norm(times))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), layout="constrained")
    for ax, view in zip(axes, ("side", "top")):
        _draw_frames(ax, pts, view, colors)
    bar = fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=list(axes),
                       shrink=0.85, pad=0.02)
    bar.set_label("t (s)")
    set_suptitle(fig, _title(traj, f"time-lapse, {len(idx)} frames {interval:g} s apart "
                                   f"(t = 0 .. {traj.t[idx[-1]]:.2f} s)"))
    return _save(fig, path)


def energy(traj, path):
    """Total energy T + V over time; when the trajectory carries T and V, V with it and the
    kinetic energy T below on axes of its own (T is often small next to V)."""
    parts = traj.kinetic is not None and len(traj.kinetic) == len(traj.t)
    if not parts:
        fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
        axes = [ax]
    else:
        fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True, layout="constrained",
                                 gridspec_kw={"height_ratios": [3, 2]})
    axes[0].plot(traj.t, traj.energy, "k", label="T + V")
    if parts:
        axes[0].plot(traj.t, traj.potential, color="tab:blue", lw=1, label="V")
        axes[1].plot(traj.t, traj.kinetic, color="tab:red", lw=1, label="T")
        axes[1].set_ylabel("kinetic T (J)")
    axes[0].set_ylabel("energy (J)")
    axes[-1].set_xlabel("t (s)")
    set_title(axes[0], _title(traj, "energy"))
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="best")
    return _save(fig, path)


def animation(traj, robot, path, fps=25, speed=0.25, trail=True, progress=False):
    """A GIF of the backbone (side and top view) via PillowWriter; `speed` is the playback
    rate relative to real time (0.25: four times slower); progress: a progress line per
    frame on stderr. Returns the path, or None if pillow is not installed."""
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
        lines[view] = [ax.plot([], [], color=color, lw=2.5)[0]
                       for color in segment_colors(pts.shape[1])]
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
    from .simulation.progress import Progress
    bar = Progress(progress, len(idx))
    anim.save(path, writer=PillowWriter(fps=fps), dpi=72,
              progress_callback=lambda frame, total: bar.update_count(frame + 1, total,
                                                                        "animation frames"))
    bar.close()
    plt.close(fig)
    return path


def case_figures(traj, robot, out, prefix="", animate=False, progress=False):
    """All figures of one run into directory `out`; returns the list of paths written.
    progress: a progress line per frame of the animation on stderr."""
    out = Path(out)
    paths = [curvatures(traj, out / f"{prefix}curvature.png", robot=robot),
             curvature_and_phi(traj, out / f"{prefix}curvature_phi.png", robot=robot),
             timelapse(traj, robot, out / f"{prefix}timelapse.png"),
             energy(traj, out / f"{prefix}energy.png")]
    if animate:
        gif = animation(traj, robot, out / f"{prefix}animation.gif", progress=progress)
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
    set_title(a1, _title(traj, "through straight (bending chart)"))
    scale = float(np.max(np.abs(traj.kinetic))) if traj.kinetic is not None else 1.0
    a2.plot(traj.t, (traj.energy - traj.energy[0]) / scale, color="k", lw=1)
    a2.set_ylabel("(E - E(0)) / max T")
    a2.set_xlabel("t (s)")
    a2.ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    return _save(fig, path)
