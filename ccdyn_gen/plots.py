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
import math
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DPI = 100
#: A segment counts as straight, its bending-plane angle phi undefined and the phi panel
#: leaving a gap, where its bending angle theta (rad) is at most STRAIGHT_THETA or at most
#: STRAIGHT_FRACTION of the largest theta it reaches in the trajectory (near straight phi is
#: the direction of a vanishing vector: noise, not a bending plane).
STRAIGHT_THETA = 1e-6
STRAIGHT_FRACTION = 1e-3
#: Legends with more entries than this go outside the axes (right of them); smaller ones sit
#: below the axes. Neither covers data.
LEGEND_INSIDE_MAX = 4
#: Line styles (dash patterns) and widths, cycled per arc, so that curves lying on top of
#: each other (all phi at -pi/2 in the free fall) stay distinguishable: wide solid lines
#: below, narrower dashed and dotted ones above.
LINE_STYLES = ("-", (0, (5, 2)), (0, (1, 1.5)), (0, (6, 2, 1, 2)))
LINE_WIDTHS = (2.6, 1.9, 1.5, 1.2)
#: The animation's resolution (dots per inch of its 8 x 3.6 inch frames).
ANIMATION_DPI = 72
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


def segment_styles(n):
    """n dicts of line style keywords (linestyle, linewidth, zorder), one per arc: LINE_STYLES
    and LINE_WIDTHS cycled, later arcs drawn above earlier ones."""
    return [dict(linestyle=LINE_STYLES[k % len(LINE_STYLES)],
                 linewidth=LINE_WIDTHS[k % len(LINE_WIDTHS)], zorder=2 + 0.01 * k)
            for k in range(n)]


def segment_labels(n, arcs=None):
    """Legend names of the n arcs: "section s" when every section is one arc, else
    "section s, arc a" (arcs: the arcs per section, e.g. robot.arcs)."""
    arcs = tuple(arcs) if arcs is not None else (1,) * n
    if sum(arcs) != n:
        raise ValueError(f"arcs {arcs} do not add up to the trajectory's {n} segments")
    if all(k == 1 for k in arcs):
        return [f"section {s + 1}" for s in range(n)]
    return [f"section {s + 1}, arc {a + 1}" for s, k in enumerate(arcs) for a in range(k)]


#: The robot options of the paper's cases (docs/model.md, The paper's cases); a title names
#: those a trajectory's robot has otherwise.
DEFAULT_OPTIONS = dict(coordinates="paper", damping_model="paper", mass_model="consistent",
                       slice_inertia="none")


def differences(traj):
    """What a trajectory's run changed from the defaults, as short phrases ("bending chart",
    "paper mass", "tip mass 0.1 kg", ...), from the robot description it keeps. A title names
    them; `ccdyn simulate` passes its own list (every non-default option) instead."""
    desc = traj.robot or {}
    from .simulation.cases import PAPER_CASES
    defaults = {**DEFAULT_OPTIONS, **{key: value for key, value
                                       in PAPER_CASES.get(traj.case, {}).items()
                                       if key in DEFAULT_OPTIONS}}
    words = dict(coordinates="{} chart", damping_model="{} damping", mass_model="{} mass",
                 slice_inertia="{} slices")
    found = [words[key].format(desc[key]) for key in DEFAULT_OPTIONS
             if key in desc and desc[key] != defaults[key]]
    if desc.get("tip_mass"):
        found.append(f"tip mass {desc['tip_mass']:g} kg")
    return found


def _title(traj, what, variant=None):
    """what, the case, and what differs from the defaults (variant: a list of phrases, by
    default differences(traj)), or "defaults" when nothing does."""
    parts = [what]
    if traj.case:
        parts.append(traj.case)
    variant = differences(traj) if variant is None else list(variant)
    if traj.case:
        parts.append(", ".join(variant) if variant else "defaults")
    elif variant:
        parts.append(", ".join(variant))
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
    paper chart (theta, r, phi): kappa = 1 / r. phi is wrapped to (-pi, pi] and NaN where a
    segment is straight or nearly so (is_straight: undefined there)."""
    q = np.asarray(traj.q, dtype=float)
    a, b, c = q[:, 0::3], q[:, 1::3], q[:, 2::3]
    if traj.coordinates == "bending":
        theta = np.hypot(a, b)
        kappa = theta / c
        phi = np.arctan2(b, a)
    else:
        theta, kappa, phi = a, 1.0 / b, c.copy()
    phi = wrap_angle(phi)
    phi[is_straight(theta)] = np.nan
    return kappa, phi


def wrap_angle(phi):
    """phi wrapped to (-pi, pi] (NaN stays NaN)."""
    phi = np.asarray(phi, dtype=float)
    return np.pi - np.mod(np.pi - phi, 2 * np.pi)


def is_straight(theta):
    """(K, N) booleans: the samples at which a segment counts as straight (bending angle
    |theta| <= STRAIGHT_THETA, or <= STRAIGHT_FRACTION of the segment's largest |theta| in the
    trajectory; NaN counts as straight)."""
    theta = np.abs(np.asarray(theta, dtype=float))
    finite = np.where(np.isfinite(theta), theta, 0.0)
    largest = finite.max(axis=0, initial=0.0)
    return ~(theta > np.maximum(STRAIGHT_THETA, STRAIGHT_FRACTION * largest))


def through_straight_between(phi):
    """(K - 1, N) booleans: between samples k and k + 1 the line of phi must break: the
    segment passed through straight (its bending direction turned by more than pi / 2, phi
    jumping by about pi) or phi wrapped at +-pi (a jump of about 2 pi)."""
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


def _legend(fig, axes):
    """One legend for the figure, of the labelled lines of `axes` (a list), outside the axes
    so that it covers no data: below them for up to LEGEND_INSIDE_MAX entries (one row),
    right of them for more (one column up to 12, else two)."""
    handles = [line for ax in axes for line in ax.get_lines()
               if not line.get_label().startswith("_")]
    n = len(handles)
    if n <= LEGEND_INSIDE_MAX:
        return fig.legend(handles=handles, loc="outside lower center", ncol=n, fontsize=9,
                          frameon=False)
    return fig.legend(handles=handles, loc="outside right upper", ncol=1 if n <= 12 else 2,
                      fontsize=7)


def _curves(n, robot):
    """(colour, label, style keywords) of each of n arcs."""
    return zip(segment_colors(n), segment_labels(n, getattr(robot, "arcs", None)),
               segment_styles(n))


def curvatures(traj, path, robot=None, variant=None):
    """kappa_i over time (paper Fig. 5), one line per arc. variant: the title's list of what
    differs from the defaults (default: differences(traj))."""
    kappa, _ = chart_curvature_and_phi(traj)
    n = traj.n_segments
    fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    for i, (color, label, style) in enumerate(_curves(n, robot)):
        ax.plot(traj.t, kappa[:, i], color=color, label=label, **style)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("curvature $\\kappa$ (1/m)")
    set_title(ax, _title(traj, "curvature", variant))
    ax.grid(alpha=0.3)
    _legend(fig, [ax])
    return _save(fig, path)


def curvature_and_phi(traj, path, robot=None, variant=None):
    """kappa_i(t) above, phi_i(t) below (paper Fig. 7), from the trajectory's chart
    (chart_curvature_and_phi): phi in (-pi, pi], its lines with gaps where a segment is
    (nearly) straight, passes through straight or wraps at +-pi; one legend for both panels,
    outside them. variant: the title's list of what differs from the defaults."""
    kappa, phi = chart_curvature_and_phi(traj)
    breaks = through_straight_between(phi)
    n = traj.n_segments
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True, layout="constrained")
    for i, (color, label, style) in enumerate(_curves(n, robot)):
        ax1.plot(traj.t, kappa[:, i], color=color, label=label, **style)
        ax2.plot(*_with_gaps(traj.t, phi[:, i], breaks[:, i]), color=color, label=label,
                 **style)
    ax1.set_ylabel("curvature $\\kappa$ (1/m)")
    ax2.set_ylabel("bending-plane angle $\\varphi$ (rad)")
    ax2.set_xlabel("t (s)")
    ax2.set_ylim(-np.pi * 1.06, np.pi * 1.06)
    ax2.set_yticks([-np.pi, -np.pi / 2, 0, np.pi / 2, np.pi],
                   ["$-\\pi$", "$-\\pi/2$", "0", "$\\pi/2$", "$\\pi$"])
    set_title(ax1, _title(traj, "curvature and bending-plane rotation", variant))
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    _legend(fig, [ax1])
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


# ---- obstacles and contact forces ------------------------------------------------------------
#: How obstacles are drawn: the solid's colour and transparency, a tube's wall colour.
OBSTACLE_COLOR = "0.55"
OBSTACLE_ALPHA = 0.35
#: The contact forces' arrows: their colour, and the longest arrow as a fraction of the
#: larger side of the box the backbone spans.
FORCE_COLOR = "tab:red"
FORCE_ARROW_FRACTION = 0.2
#: Points on each end circle of a capped peg (its outline is their projections' hull).
_CIRCLE_POINTS = 72


def _depth_axis(view):
    """The world axis a view projects out (the one neither of its two axes)."""
    h, v = VIEWS[view][:2]
    return ({0, 1, 2} - {h, v}).pop()


def _box(pts, margin):
    """(h0, h1, v0, v1): the box of the 2-D points pts (..., 2) widened by margin."""
    flat = pts.reshape(-1, 2)
    (h0, v0), (h1, v1) = flat.min(axis=0), flat.max(axis=0)
    return h0 - margin, h1 + margin, v0 - margin, v1 + margin


def _clip(polygon, normal, offset):
    """The part of a convex polygon (P, 2) where normal . x <= offset (Sutherland-Hodgman)."""
    out = []
    n = len(polygon)
    for k in range(n):
        a, b = polygon[k], polygon[(k + 1) % n]
        fa, fb = a @ normal - offset, b @ normal - offset
        if fa <= 0:
            out.append(a)
        if fa * fb < 0:
            out.append(a + (b - a) * (fa / (fa - fb)))
    return np.array(out).reshape(-1, 2)


def _hull(points):
    """The convex hull (P, 2) of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(set(map(tuple, np.round(points, 15))))
    if len(pts) < 3:
        return np.array(pts)

    def half(seq):
        chain = []
        for p in seq:
            while len(chain) >= 2 and ((chain[-1][0] - chain[-2][0]) * (p[1] - chain[-2][1])
                                       - (chain[-1][1] - chain[-2][1]) * (p[0] - chain[-2][0])
                                       ) <= 0:
                chain.pop()
            chain.append(p)
        return chain[:-1]
    return np.array(half(pts) + half(pts[::-1]))


def _box_polygon(box):
    h0, h1, v0, v1 = box
    return np.array([[h0, v0], [h1, v0], [h1, v1], [h0, v1]])


def _circle_points(center, axis, radius, n=_CIRCLE_POINTS):
    """n points (n, 3) on the circle of radius about center in the plane normal to axis."""
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    angle = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return center + radius * (np.cos(angle)[:, None] * u + np.sin(angle)[:, None] * w)


def obstacle_outline(obstacle, view, box, depth=0.0):
    """How an obstacle looks in a view (VIEWS) within the 2-D box (h0, h1, v0, v1), as a list
    of (kind, points): ("solid", (P, 2)) a filled polygon, ("circle", (h, v, r)) a filled
    circle, ("wall", (P, 2)) a line (a tube's wall, the robot inside). Orthographic
    projections: a sphere is a circle; a peg the hull of its end circles (infinite: a band
    of its radius about its projected axis); a tube two lines at its radius from its axis (a
    circle when the axis points out of the view); a plane the trace of its solid side in the
    view's plane at `depth` (the projected-out coordinate; nothing when the plane is parallel
    to the view). Empty when the obstacle misses the box."""
    h, v = VIEWS[view][:2]
    d = _depth_axis(view)
    kind = type(obstacle).__name__
    polygon = _box_polygon(box)
    if kind == "Plane":
        n, p = obstacle.normal, obstacle.point
        n2 = np.array([n[h], n[v]])
        if np.linalg.norm(n2) < 1e-9:
            return []
        solid = _clip(polygon, n2, n @ p - n[d] * depth)   # the solid: n.x <= n.p
        return [("solid", solid)] if len(solid) >= 3 else []
    if kind == "Sphere":
        c = obstacle.center
        return [("circle", (c[h], c[v], obstacle.radius))]
    a, p, r = obstacle.axis, obstacle.point, obstacle.radius
    a2 = np.array([a[h], a[v]])
    p2 = np.array([p[h], p[v]])
    along = np.linalg.norm(a2)
    capped = kind == "Cylinder" and obstacle.length is not None
    if capped:
        ends = np.concatenate([_circle_points(p, a, r),
                               _circle_points(p + obstacle.length * a, a, r)])
        return [("solid", _hull(ends[:, [h, v]]))]
    if along < 1e-9:
        return [("circle" if kind == "Cylinder" else "wall_circle", (p2[0], p2[1], r))]
    e = a2 / along
    side = np.array([-e[1], e[0]])
    offset = side @ p2
    if kind == "Cylinder":
        band = _clip(_clip(polygon, side, offset + r), -side, -(offset - r))
        return [("solid", band)] if len(band) >= 3 else []
    walls = []
    for sign in (1.0, -1.0):           # the lines side . x = offset +- r within the box
        corners = polygon @ side - (offset + sign * r)
        if corners.min() > 0 or corners.max() < 0:
            continue
        centre = p2 + sign * r * side
        span = np.linalg.norm(polygon.max(axis=0) - polygon.min(axis=0))
        t = (polygon - centre) @ e
        line = centre + np.linspace(t.min() - span, t.max() + span, 2)[:, None] * e
        walls.append(("wall", _clip_line(line, polygon)))
    return walls


def _clip_line(line, polygon):
    """The segment line (2, 2) clipped to the convex polygon (counter-clockwise)."""
    (a, b), lo, hi = line, 0.0, 1.0
    n = len(polygon)
    for k in range(n):
        p, q = polygon[k], polygon[(k + 1) % n]
        outward = np.array([q[1] - p[1], p[0] - q[0]])      # right of the edge: outside
        fa, fb = (a - p) @ outward, (b - p) @ outward
        if fa > 0 and fb > 0:
            return np.empty((0, 2))
        if fa > 0:
            lo = max(lo, fa / (fa - fb))
        elif fb > 0:
            hi = min(hi, fa / (fa - fb))
    return np.array([a + lo * (b - a), a + hi * (b - a)])


def draw_obstacles(ax, obstacles, view, box, depth=0.0):
    """Draw the obstacles in one view of an axes (obstacle_outline), below the backbone;
    returns the artists. Each artist's gid is "obstacle"."""
    artists = []
    for obstacle in obstacles:
        for kind, shape in obstacle_outline(obstacle, view, box, depth):
            if kind == "solid":
                artist = matplotlib.patches.Polygon(shape, closed=True, color=OBSTACLE_COLOR,
                                                    alpha=OBSTACLE_ALPHA, lw=0, zorder=0.5)
            elif kind in ("circle", "wall_circle"):
                solid = kind == "circle"
                artist = matplotlib.patches.Circle(
                    shape[:2], shape[2], fill=solid, color=OBSTACLE_COLOR,
                    alpha=OBSTACLE_ALPHA if solid else 1.0, lw=0 if solid else 2.0, zorder=0.5)
            else:
                if len(shape) < 2:
                    continue
                artist, = ax.plot(shape[:, 0], shape[:, 1], color=OBSTACLE_COLOR, lw=2.5,
                                  zorder=0.5)
            if not isinstance(artist, matplotlib.lines.Line2D):
                ax.add_patch(artist)
            artist.set_gid("obstacle")
            artists.append(artist)
    return artists


def trajectory_contact(traj, robot, obstacles=None):
    """What a trajectory shows of its contact: (obstacles, s, force, touching) with the
    obstacles (a tuple; from the argument, else the robot's or the trajectory's
    ``obstacles``), the stations' rest arc lengths s (m,) and, per sample, the station
    forces (K, m, 3) and whether a station touches (K, m), from the trajectory's
    contact_s / contact_forces / contact_touching (None when it has none). All empty or None
    for a robot without obstacles and a trajectory without contact."""
    if obstacles is None:
        obstacles = getattr(robot, "obstacles", None)
    if obstacles is None:
        obstacles = getattr(traj, "obstacles", None)
    obstacles = tuple(obstacles or ())
    force = getattr(traj, "contact_forces", None)
    s = getattr(traj, "contact_s", None)
    if force is None or s is None:
        return obstacles, None, None, None
    force = np.asarray(force, dtype=float)
    touching = getattr(traj, "contact_touching", None)
    touching = (np.linalg.norm(force, axis=-1) > 0 if touching is None
                else np.asarray(touching, dtype=bool))
    if touching.ndim == 3:                         # per obstacle: touching any
        touching = touching.any(axis=-2)
    return obstacles, np.asarray(s, dtype=float), force, touching


def _force_scale(force, touching, span):
    """Metres of arrow per newton: the largest touching force drawn FORCE_ARROW_FRACTION of
    span long (None when no station touches)."""
    if force is None or not touching.any():
        return None
    largest = float(np.linalg.norm(force, axis=-1)[touching].max())
    return FORCE_ARROW_FRACTION * span / largest if largest > 0 else None


def _round_length(value):
    """A round arrow length (m) near value, for the legend: 1, 2 or 5 times a power of ten."""
    exponent = math.floor(math.log10(value))
    for step in (5, 2, 1):
        if step * 10.0 ** exponent <= value:
            return step * 10.0 ** exponent
    return 10.0 ** exponent  # pragma: no cover


def force_legend_label(scale):
    """The legend's entry for arrows of `scale` m/N: "contact force, 1 N = 12.3 mm"."""
    return f"contact force, 1 N = {1e3 * scale:.3g} mm"


def _draw_forces(ax, points, force, view, scale, color, animated=False):
    """Arrows of the station forces (S, 3) at points (S, 3) in a view, scale m/N."""
    h, v = VIEWS[view][:2]
    quiver = ax.quiver(points[:, h], points[:, v], force[:, h] * scale, force[:, v] * scale,
                       color=color, angles="xy", scale_units="xy", scale=1.0, width=0.004,
                       minlength=0, zorder=4, animated=animated)
    quiver.set_gid("contact force")
    return quiver


def timelapse(traj, robot, path, interval=None, variant=None, obstacles=None):
    """Backbone shapes every `interval` s (default: the case's: 0.05 s free fall, 0.067 s
    bending) coloured by time (the colour bar; paper Figs. 4 and 6), dots at the ends of the
    arcs; side view (y up, z along the base) and top view (x-z plane, shows out-of-plane
    motion). variant: the title's list of what differs from the defaults.

    With contact (trajectory_contact: the obstacles of the argument, the robot or the
    trajectory, and the station forces the trajectory records) the obstacles are drawn in
    grey (obstacle_outline) and each frame's contact forces as arrows at its touching
    stations, in the frame's colour, on one scale that the legend states."""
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
    obstacles, s, force, touching = trajectory_contact(traj, robot, obstacles)
    if obstacles or force is not None:
        _draw_contact(fig, axes, robot, traj.q[idx], pts, obstacles, s,
                      None if force is None else force[idx],
                      None if touching is None else touching[idx], colors)
    bar = fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=list(axes),
                       shrink=0.85, pad=0.02)
    bar.set_label("t (s)")
    set_suptitle(fig, _title(traj, f"time-lapse, {len(idx)} frames {interval:g} s apart "
                                   f"(t = 0 .. {traj.t[idx[-1]]:.2f} s)", variant))
    return _save(fig, path)


def _contact_box(pts, view, radius):
    """The box of a view that the obstacles are drawn in: the backbone's with a margin."""
    h, v = VIEWS[view][:2]
    flat = pts[..., [h, v]]
    span = float(np.ptp(flat.reshape(-1, 2), axis=0).max())
    return _box(flat, max(0.15 * span, 3 * radius, 0.02)), span


def _draw_contact(fig, axes, robot, q, pts, obstacles, s, force, touching, colors,
                  force_color="0.2", arrows=True):
    """The obstacles and the contact forces of the frames q (F, n) in the two views (each
    frame's arrows in its colour; none with arrows=False), and a legend naming them below
    the axes (the arrows' entry in force_color); returns the arrows' scale (m/N) or None."""
    radius = max(seg.radius for seg in robot.segments)
    handles = []
    scale = None
    for ax, view in zip(axes, ("side", "top")):
        box, span = _contact_box(pts, view, radius)
        depth = float(pts[..., _depth_axis(view)].mean())
        drawn = draw_obstacles(ax, obstacles, view, box, depth)
        if force is not None:
            scale = scale or _force_scale(force, touching, span)
            if scale is not None and arrows:
                points = robot.pose(q, s)[0]                     # (F, m, 3)
                for f in range(len(q)):
                    on = touching[f]
                    if on.any():
                        _draw_forces(ax, points[f, on], force[f, on], view, scale, colors[f])
        if drawn and not handles:
            handles.append(matplotlib.patches.Patch(color=OBSTACLE_COLOR, alpha=OBSTACLE_ALPHA,
                                                    label="obstacles"))
    if scale is not None:
        handles.append(matplotlib.lines.Line2D([], [], color=force_color, lw=2, marker=">",
                                               label=force_legend_label(scale)))
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=len(handles),
                   fontsize=9, frameon=False)
    return scale


def energy(traj, path, variant=None):
    """Total energy T + V over time; when the trajectory carries T and V, V with it and the
    kinetic energy T below on axes of its own (T is often small next to V); the legend
    outside the axes. variant: the title's list of what differs from the defaults."""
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
    set_title(axes[0], _title(traj, "energy", variant))
    for ax in axes:
        ax.grid(alpha=0.3)
    _legend(fig, axes)
    return _save(fig, path)


def animation(traj, robot, path, fps=25, speed=0.25, trail=True, progress=False,
              variant=None, obstacles=None):
    """A GIF of the backbone (side and top view), written with pillow; `speed` is the playback
    rate relative to real time (0.25: four times slower), so a run of d s has about
    d fps / speed frames (200 for the 2 s free fall); progress: a progress line per frame on
    stderr; variant: the title's list of what differs from the defaults. The axes are drawn
    once and each frame redraws only the backbone lines and the time (blitting), a few
    hundredths of a second per frame. With contact (trajectory_contact) the obstacles are
    drawn in grey and the contact forces as red arrows at the touching stations, on the
    scale the legend states. Returns the path, or None if pillow is not installed."""
    try:
        from PIL import Image
    except ImportError:
        return None
    dt = speed / fps
    idx = frame_indices(traj.t, dt)
    pts = _views(robot, traj.q[idx], traj=traj, idx=idx)
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.6), dpi=ANIMATION_DPI, layout="constrained")
    obstacles, s, force, touching = trajectory_contact(traj, robot, obstacles)
    lines = []
    for ax, view in zip(axes, ("side", "top")):
        h, v, xl, yl, title = VIEWS[view]
        (x0, x1), (y0, y1) = [(pts[..., k].min(), pts[..., k].max()) for k in (h, v)]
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
        for i, color in enumerate(segment_colors(pts.shape[1])):
            line, = ax.plot(pts[0, i, :, h], pts[0, i, :, v], color=color, lw=2.5,
                            animated=True)
            lines.append((line, i, h, v))
    arrows = []
    if obstacles or force is not None:
        scale = _draw_contact(fig, axes, robot, traj.q[idx], pts, obstacles, s,
                              None if force is None else force[idx],
                              None if touching is None else touching[idx], None,
                              force_color=FORCE_COLOR, arrows=False)
        if scale is not None:
            stations = robot.pose(traj.q[idx], s)[0]                 # (F, m, 3)
            on = touching[idx]
            for ax, view in zip(axes, ("side", "top")):
                h, v = VIEWS[view][:2]
                arrows.append((_draw_forces(ax, stations[0], force[idx[0]], view, scale,
                                            FORCE_COLOR, animated=True), h, v))
    label = set_suptitle(fig, _title(traj, f"t = {traj.t[idx[-1]]:.3f} s", variant))
    label.set_animated(True)
    fig.canvas.draw()                    # the layout and everything that does not move, once
    fig.set_layout_engine("none")
    background = fig.canvas.copy_from_bbox(fig.bbox)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    from .simulation.progress import Progress
    bar = Progress(progress, len(idx))
    frames, palette = [], None
    for f in range(len(idx)):
        fig.canvas.restore_region(background)
        for line, i, h, v in lines:
            line.set_data(pts[f, i, :, h], pts[f, i, :, v])
            fig.draw_artist(line)
        for quiver, h, v in arrows:
            quiver.set_offsets(stations[f][:, [h, v]])
            shown = force[idx[f]] * scale
            quiver.set_UVC(np.ma.masked_where(~on[f], shown[:, h]),
                           np.ma.masked_where(~on[f], shown[:, v]))
            fig.draw_artist(quiver)
        label.set_text(_title(traj, f"t = {traj.t[idx[f]]:.3f} s", variant))
        fig.draw_artist(label)
        image = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])
        if palette is None:              # one palette for all frames, from the first
            palette = image.quantize(colors=255)
        frames.append(image.quantize(palette=palette, dither=Image.Dither.NONE))
        bar.update_count(f + 1, len(idx), "animation frames")
    plt.close(fig)
    if frames:
        frames[0].save(path, save_all=True, append_images=frames[1:], loop=0,
                       duration=max(int(round(1000 / fps)), 20))
    bar.close()
    return path


#: The figures case_figures writes, and the animation.
CASE_FIGURES = ("curvature.png", "curvature_phi.png", "timelapse.png", "energy.png")
ANIMATION = "animation.gif"


def case_figures(traj, robot, out, prefix="", animate=False, progress=False, variant=None):
    """All figures of one run into directory `out` (CASE_FIGURES; with animate=True also
    ANIMATION); returns the list of paths written. progress: a progress line per frame of
    the animation on stderr; variant: the titles' list of what differs from the defaults
    (default: differences(traj))."""
    out = Path(out)
    paths = [curvatures(traj, out / f"{prefix}curvature.png", robot=robot, variant=variant),
             curvature_and_phi(traj, out / f"{prefix}curvature_phi.png", robot=robot,
                               variant=variant),
             timelapse(traj, robot, out / f"{prefix}timelapse.png", variant=variant),
             energy(traj, out / f"{prefix}energy.png", variant=variant)]
    if animate:
        gif = animation(traj, robot, out / f"{prefix}{ANIMATION}", progress=progress,
                        variant=variant)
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
