"""The figures of `ccdyn simulate` and of ccdyn_gen.plots: the phi panel after a pass through
straight, curves that lie on each other, legends that cover no data, titles and run folders
that name what differs from the defaults, and a rerun that removes its earlier files. The
plots are called in-process (Agg) on small synthetic trajectories."""
from pathlib import Path

import numpy as np
import pytest

from ccdyn_gen import paper_case, plots
from ccdyn_gen.cli import simulate_case
from ccdyn_gen.cli.simulate_case import run_case, run_name
from ccdyn_gen.simulation.trajectory import Trajectory


@pytest.fixture(autouse=True)
def close_figures():
    yield
    import matplotlib.pyplot as plt
    plt.close("all")


def captured_figures(monkeypatch):
    """The figures the plots module saves (instead of closing them)."""
    figures = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: figures.append(fig) or Path(path))
    return figures


def synthetic(coordinates, q, case="straight-sag", **robot):
    t = np.linspace(0.0, 1.0, len(q))
    zeros = np.zeros_like(q)
    return Trajectory(t=t, q=q, qd=zeros, tau=zeros, energy=np.zeros(len(t)), case=case,
                      robot={"coordinates": coordinates, "mass_model": "consistent", **robot})


def through_straight_trajectory():
    """Two sections in the bending chart, 101 samples on t in [0, 1]. Section 1 starts
    straight up to numerical noise (theta = 1e-7 at t = 0, pointing at phi = 3 rad), bends
    towards phi = -pi/2, passes through straight at t = 0.3 (theta = 0 exactly) and bends on
    towards +pi/2 (the straight-sag case with a tendon). Section 2 starts exactly straight
    and then turns its bending plane through +-pi (phi = pi - 0.5 + t)."""
    t = np.linspace(0.0, 1.0, 101)
    ty1 = 0.2 * (t - 0.3)
    tx1 = np.zeros_like(t)
    tx1[0], ty1[0] = 1e-7 * np.cos(3.0), 1e-7 * np.sin(3.0)
    theta2, phi2 = 0.1 * t, np.pi - 0.5 + t
    q = np.column_stack([tx1, ty1, np.full_like(t, 0.24),
                         theta2 * np.cos(phi2), theta2 * np.sin(phi2), np.full_like(t, 0.24)])
    return synthetic("bending", q)


def phi_lines(monkeypatch, traj, **options):
    figures = captured_figures(monkeypatch)
    plots.curvature_and_phi(traj, "unused.png", **options)
    kappa_ax, phi_ax = figures[0].axes
    return figures[0], phi_ax.get_lines()


def test_phi_after_a_pass_through_straight_is_wrapped_with_gaps_at_straight(monkeypatch):
    traj = through_straight_trajectory()
    _, lines = phi_lines(monkeypatch, traj)
    q = traj.q
    for i, line in enumerate(lines):
        x, y = (np.asarray(v, float) for v in line.get_data())
        drawn = np.isfinite(y)
        assert np.all((y[drawn] > -np.pi) & (y[drawn] <= np.pi)), "phi not in (-pi, pi]"
        rows = np.searchsorted(traj.t, x[drawn])
        np.testing.assert_array_equal(traj.t[rows], x[drawn])
        expected = np.arctan2(q[rows, 3 * i + 1], q[rows, 3 * i])
        np.testing.assert_allclose(y[drawn], expected, atol=1e-12)   # the data's phi itself
        theta = np.hypot(q[rows, 3 * i], q[rows, 3 * i + 1])
        assert np.all(theta > 1e-6), "a phi point where the section is straight"
        assert 0.0 not in x[drawn], "a phi point at t = 0 (kappa = 0 there)"
        # no line runs across a jump: between drawn neighbours phi changes little
        pairs = drawn[:-1] & drawn[1:]
        assert np.all(np.abs(np.diff(y)[pairs]) < 0.1)
    x1, y1 = (np.asarray(v, float) for v in lines[0].get_data())
    after = np.isfinite(y1) & (x1 > 0.3)
    assert after.any()
    np.testing.assert_allclose(y1[after], np.pi / 2, atol=1e-12)   # not -3 pi / 2
    before = np.isfinite(y1) & (x1 < 0.3)
    np.testing.assert_allclose(y1[before], -np.pi / 2, atol=1e-12)
    assert 0.3 not in x1[np.isfinite(y1)]
    x2, y2 = (np.asarray(v, float) for v in lines[1].get_data())
    finite = np.isfinite(y2)
    assert y2[finite].max() > 3.0 and y2[finite].min() < -3.0   # wrapped at +-pi, not unwrapped


def test_chart_phi_is_nan_where_kappa_is_near_zero():
    traj = through_straight_trajectory()
    kappa, phi = plots.chart_curvature_and_phi(traj)
    assert np.isnan(phi[0]).all()                        # t = 0: both straight
    assert np.isnan(phi[30, 0])                          # t = 0.3: section 1 straight
    assert np.all(np.isfinite(phi[np.abs(kappa) > 1e-3]))


def free_fall_like(n):
    """n arcs all bent alike, phi = -pi/2 for all (their curves lie on each other)."""
    t = np.linspace(0.0, 1.0, 41)
    theta = 0.03 + 0.01 * t
    q = np.column_stack([np.zeros_like(t), -theta, np.full_like(t, 0.24)] * n)
    return synthetic("bending", q, case="free-fall")


def test_curves_on_top_of_each_other_stay_distinguishable_and_have_a_legend(monkeypatch):
    traj = free_fall_like(2)
    fig, lines = phi_lines(monkeypatch, traj)
    np.testing.assert_allclose(lines[0].get_ydata(), lines[1].get_ydata())   # the same data
    styles = {(str(line.get_linestyle()), line.get_linewidth()) for line in lines}
    assert len(styles) == 2, "two curves on one another drawn alike"
    legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    labels = [t.get_text() for legend in legends for t in legend.get_texts()]
    assert labels == ["section 1", "section 2"]


def boxes_overlap(a, b):
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("n", [2, 8])
def test_the_legends_lie_outside_every_axes(monkeypatch, n):
    traj = free_fall_like(n)
    robot = type("R", (), {"arcs": (n // 2, n // 2)})() if n > 2 else None
    figures = captured_figures(monkeypatch)
    plots.curvatures(traj, "unused.png", robot=robot)
    plots.curvature_and_phi(traj, "unused.png", robot=robot)
    plots.energy(traj, "unused.png")
    for fig in figures:
        fig.canvas.draw()
        legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
        assert legends
        for legend in legends:
            box = legend.get_window_extent()
            assert box.x0 >= 0 and box.x1 <= fig.bbox.width and box.y0 >= 0
            for ax in fig.axes:
                assert not boxes_overlap(box, ax.get_window_extent()), legend
    if n == 8:   # many entries: right of the axes
        fig = figures[0]
        assert fig.legends[0].get_window_extent().x0 >= fig.axes[0].get_window_extent().x1


def titles(figures):
    return [t.get_text().replace("\n", " ") for fig in figures
            for t in [fig._suptitle] + [ax.title for ax in fig.axes]
            if t is not None and t.get_text()]


def test_titles_name_what_differs_from_the_defaults(monkeypatch):
    figures = captured_figures(monkeypatch)
    q = np.tile([0.0312, 1 / 0.13, -np.pi / 2], (5, 2))
    plots.curvatures(synthetic("paper", q, case="free-fall"), "unused.png")
    assert titles(figures) == ["curvature - free-fall - defaults"]
    figures.clear()
    plots.curvatures(free_fall_like(2), "unused.png")
    assert titles(figures) == ["curvature - free-fall - bending chart"]
    figures.clear()
    traj = free_fall_like(2)
    traj.robot.update(mass_model="paper", damping_model="isotropic", tip_mass=0.1)
    plots.curvatures(traj, "unused.png")
    assert titles(figures) == ["curvature - free-fall - bending chart, isotropic damping, "
                               "paper mass, tip mass 0.1 kg"]
    figures.clear()
    plots.curvatures(traj, "unused.png", variant=["4 arcs per section", "0.7 s"])
    assert titles(figures) == ["curvature - free-fall - 4 arcs per section, 0.7 s"]
    assert "consistent mass" not in " ".join(titles(figures))


def test_run_folder_names_every_non_default_option_the_duration_included():
    assert run_name("free-fall") == "free-fall"
    assert run_name("free-fall", duration=2.0) == "free-fall"
    assert run_name("free-fall", duration=0.7) == "free-fall_0.7s"
    assert run_name("out-of-plane", options=dict(arcs=4, coordinates="bending",
                                                 damping_model="isotropic"),
                    duration=0.01) == "out-of-plane_arcs4_bending_isotropic_0.01s"
    assert run_name("free-fall", simulate_options=dict(rtol=1e-6)) == "free-fall_rtol1e-06"
    assert [text for _, text in simulate_case.run_options("free-fall", "numpy", damping=0.0,
                                            duration=0.5)] == [
        "numpy backend", "c = 0 N m^3 s", "0.5 s"]


def run(tmp_path, **options):
    return run_case("free-fall", backend="numpy", duration=0.01, out=tmp_path, quiet=True,
                    progress=False, **options)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_the_run_titles_and_folder_name_its_options(tmp_path, monkeypatch):
    figures = captured_figures(monkeypatch)
    run(tmp_path, damping=0.0)
    assert (tmp_path / "free-fall_numpy_damping0_0.01s" / "trajectory.npz").is_file()
    assert len(figures) == 4
    for title in titles(figures):
        if " - free-fall - " in title:
            assert title.endswith("free-fall - numpy backend, c = 0 N m^3 s, 0.01 s"), title


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_a_rerun_removes_the_files_it_does_not_rewrite_and_no_others(tmp_path, capsys):
    run(tmp_path)
    folder = tmp_path / "free-fall_numpy_0.01s"
    assert (folder / "curvature_phi.png").is_file()
    (folder / "animation.gif").write_bytes(b"an earlier run's")
    (folder / "notes.txt").write_text("the user's own")
    run_case("free-fall", backend="numpy", duration=0.01, out=tmp_path, progress=False,
             figures=False)
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt", "trajectory.csv",
                                                        "trajectory.npz"]
    out = capsys.readouterr().out
    assert ("removed an earlier run's curvature.png, curvature_phi.png, timelapse.png, "
            "energy.png, animation.gif (this run does not write them)") in out


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_the_summary_is_printed_before_the_animation_starts(tmp_path, monkeypatch, capsys):
    seen = {}

    def animation(traj, robot, path, progress=False, variant=None):
        seen["stdout"] = capsys.readouterr().out
        seen["variant"] = variant
        Path(path).write_bytes(b"GIF89a")
        return Path(path)

    monkeypatch.setattr(plots, "animation", animation)
    monkeypatch.setattr(plots, "_save", lambda fig, path: Path(path))
    run_case("free-fall", backend="numpy", duration=0.01, out=tmp_path, progress=False,
             animation=True)
    assert "case:          free-fall" in seen["stdout"]
    assert "writing animation.gif next" in seen["stdout"]
    assert seen["variant"] == ["numpy backend", "0.01 s"]
    assert "animation.gif" in capsys.readouterr().out


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_the_animation_redraws_only_what_moves(tmp_path, monkeypatch):
    """The animation blits: the whole figure is drawn once, and each frame redraws only its
    moving artists (the backbone lines and the time), which is what keeps the 2 s free fall's
    200 frames within seconds (docs/simulation.md has the measured time; counted, not timed,
    so a loaded machine cannot fail it)."""
    pytest.importorskip("PIL")
    from PIL import Image
    import matplotlib.figure
    robot, q0, qd0, tau = paper_case("free-fall", backend="numpy")
    traj = robot.simulate(q0, qd0, 0.1, actuation=tau, progress=False, t_eval=np.linspace(0, 0.1, 101))
    full_draws, artist_draws = [], []
    draw, draw_artist = matplotlib.figure.Figure.draw, matplotlib.figure.Figure.draw_artist
    monkeypatch.setattr(matplotlib.figure.Figure, "draw",
                        lambda self, *a, **k: (full_draws.append(1), draw(self, *a, **k))[1])
    monkeypatch.setattr(matplotlib.figure.Figure, "draw_artist",
                        lambda self, a: (artist_draws.append(a), draw_artist(self, a))[1])
    path = plots.animation(traj, robot, tmp_path / "a.gif")
    frames = len(plots.frame_indices(traj.t, 0.01))
    with Image.open(path) as gif:
        assert gif.n_frames == frames == 11
        assert gif.size == (576, 259)
    assert len(full_draws) == 1, f"{len(full_draws)} full draws for {frames} frames"
    moving = len(artist_draws) / frames
    assert 1 <= moving <= 2 * robot.n_segments + 1, moving   # lines (+ trails) and the time


def test_only_the_files_of_a_run_are_ever_removed(tmp_path):
    for name in ("energy.png", "energy.png.bak", "other.gif"):
        (tmp_path / name).write_text("x")
    assert simulate_case.remove_stale_files(tmp_path, {"trajectory.npz"}) == ["energy.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["energy.png.bak", "other.gif"]


# ---- obstacles and contact forces -------------------------------------------------------------
def contact_trajectory(obstacles, samples=5):
    """The paper's robot (NumPy backend) bending down onto the obstacles over 1 s, with the
    station forces ContactModel gives, recorded as simulate records them."""
    from ccdyn_gen import Robot
    from ccdyn_gen.model.contact import ContactModel
    robot = Robot.paper(2, coordinates="bending", backend="numpy")
    q = np.array([robot.state_from_curvature(-0.5 * k, np.pi / 2)
                  for k in np.linspace(0.0, 1.0, samples)])
    traj = synthetic("bending", q, case=None)
    record = ContactModel(robot, obstacles).evaluate(q, np.zeros_like(q))
    traj.contact_s, traj.contact_forces = record.s, record.force
    traj.contact_touching = record.touching.any(axis=-2)
    return robot, traj


def gids(fig):
    return [artist.get_gid() for ax in fig.axes for artist in ax.get_children()
            if artist.get_gid() is not None]


def test_timelapse_draws_the_obstacles_and_the_contact_forces(monkeypatch):
    from ccdyn_gen.model.contact import Plane, Sphere
    obstacles = [Plane([0.0, -0.05, 0.0], [0.0, 1.0, 0.0]), Sphere([0.0, -0.06, 0.45], 0.02)]
    robot, traj = contact_trajectory(obstacles)
    assert traj.contact_touching[-1].any() and not traj.contact_touching[0].any()
    figures = captured_figures(monkeypatch)
    plots.timelapse(traj, robot, "unused.png", interval=0.25, obstacles=obstacles)
    side, top = figures[0].axes[:2]
    # side view: the plane's solid side and the sphere; top view: the sphere only (the plane
    # is parallel to it); the forces' arrows in both views, and one legend with the scale
    assert [a.get_gid() for a in side.patches] == ["obstacle", "obstacle"]
    assert [a.get_gid() for a in top.patches] == ["obstacle"]
    for ax in (side, top):
        assert sum(c.get_gid() == "contact force" for c in ax.collections) >= 1
    texts = [t.get_text() for legend in figures[0].legends for t in legend.get_texts()]
    assert texts[0] == "obstacles" and texts[1].startswith("contact force, 1 N = ")


def test_timelapse_draws_a_simulated_run_onto_a_plane(monkeypatch):
    """A real simulate run with the robot's plane: the time-lapse draws the plane from the
    robot and, from the trajectory's records, one arrow per touching station of each frame
    that touches, at the station, pushing the robot up off the plane."""
    from ccdyn_gen.model.contact import Plane
    robot, q0, qd0, tau = paper_case("free-fall", coordinates="bending")
    plane = Plane([0.0, -0.075, 0.0], [0.0, 1.0, 0.0])
    robot = robot.with_options(obstacles=[plane])
    traj = robot.simulate(q0, qd0, 0.3, actuation=tau, t_eval=np.linspace(0.0, 0.3, 31),
                          progress=False)
    assert traj.status == 0 and traj.contact_forces.shape == (31, len(traj.contact_s), 3)
    assert traj.contact_touching[-1].any() and not traj.contact_touching[0].any()
    figures = captured_figures(monkeypatch)
    plots.timelapse(traj, robot, "unused.png", interval=0.1)    # frames 0, 0.1, 0.2, 0.3 s
    frames = [0, 10, 20, 30]
    side, top = figures[0].axes[:2]
    assert [a.get_gid() for a in side.patches] == ["obstacle"]  # the plane, below the robot
    assert len(top.patches) == 0                                # parallel to the top view
    arrows = [c for c in side.collections if c.get_gid() == "contact force"]
    touching = [k for k in frames if traj.contact_touching[k].any()]
    assert touching and len(arrows) == len(touching)
    for quiver, k in zip(arrows, touching):
        on = traj.contact_touching[k]
        station = robot.pose(traj.q[k], traj.contact_s[on])[0]          # (S, 3)
        np.testing.assert_allclose(quiver.get_offsets(), station[:, [2, 1]], atol=1e-12)
        # the arrow is the station's force (z, y) on one scale: up, off the plane
        force = traj.contact_forces[k, on][:, [2, 1]]
        ratio = np.column_stack([quiver.U, quiver.V]) / force
        assert np.all(quiver.V > 0) and np.allclose(ratio, ratio.flat[-1], rtol=1e-9)
    texts = [t.get_text() for legend in figures[0].legends for t in legend.get_texts()]
    assert texts[0] == "obstacles" and texts[1].startswith("contact force, 1 N = ")


def test_a_robot_without_obstacles_draws_as_before(monkeypatch):
    robot, traj = contact_trajectory([])
    del traj.contact_s, traj.contact_forces, traj.contact_touching
    figures = captured_figures(monkeypatch)
    plots.timelapse(traj, robot, "unused.png", interval=0.25)
    assert gids(figures[0]) == [] and figures[0].legends == []
    assert [len(ax.patches) for ax in figures[0].axes[:2]] == [0, 0]


def test_plane_outline_is_its_solid_side_in_the_views_it_crosses():
    from ccdyn_gen.model.contact import Plane
    box = (-1.0, 1.0, -1.0, 1.0)
    plane = Plane([0.0, -0.25, 0.0], [0.0, 1.0, 0.0])          # solid below y = -0.25
    (kind, polygon), = plots.obstacle_outline(plane, "side", box)
    assert kind == "solid"
    assert np.isclose(polygon[:, 1].max(), -0.25) and np.isclose(polygon[:, 1].min(), -1.0)
    assert plots.obstacle_outline(plane, "top", box) == []      # parallel to the top view
    # an oblique plane's trace moves with the depth (the projected-out coordinate)
    oblique = Plane([0.0, 0.0, 0.0], [1.0, 1.0, 0.0])
    (_, at0), = plots.obstacle_outline(oblique, "side", box, depth=0.0)
    (_, at1), = plots.obstacle_outline(oblique, "side", box, depth=0.5)
    assert np.isclose(at0[:, 1].max(), 0.0) and np.isclose(at1[:, 1].max(), -0.5)


def test_tube_and_peg_outlines():
    from ccdyn_gen.model.contact import Cylinder, Tube
    box = (-1.0, 1.0, -1.0, 1.0)
    walls = plots.obstacle_outline(Tube([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.5), "side", box)
    assert [kind for kind, _ in walls] == ["wall", "wall"]
    assert sorted(line[0, 1] for _, line in walls) == pytest.approx([-0.5, 0.5])
    assert all(np.allclose(np.sort(line[:, 0]), [-1.0, 1.0]) for _, line in walls)
    end_on = plots.obstacle_outline(Tube([0.0, 0.1, 0.2], [1.0, 0.0, 0.0], 0.3), "side", box)
    assert end_on == [("wall_circle", (0.2, 0.1, 0.3))]       # along x: seen end-on
    peg = Cylinder([0.0, 0.0, 0.2], [0.0, 1.0, 0.0], 0.1, length=0.4)   # z 0.1..0.3, y 0..0.4
    (kind, hull), = plots.obstacle_outline(peg, "side", box)
    assert kind == "solid"
    assert np.allclose([hull[:, 0].min(), hull[:, 0].max(), hull[:, 1].min(),
                        hull[:, 1].max()], [0.1, 0.3, 0.0, 0.4])


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_animation_draws_the_obstacles_and_the_forces(tmp_path):
    pytest.importorskip("PIL")
    from ccdyn_gen.model.contact import Plane
    plane = Plane([0.0, -0.05, 0.0], [0.0, 1.0, 0.0])
    robot, traj = contact_trajectory([plane])
    plain = plots.animation(traj, robot, tmp_path / "plain.gif", speed=2.0)
    drawn = plots.animation(traj, robot, tmp_path / "contact.gif", speed=2.0, obstacles=[plane])
    from PIL import Image
    a, b = Image.open(plain), Image.open(drawn)
    a.seek(a.n_frames - 1)
    b.seek(b.n_frames - 1)
    red = np.array(b.convert("RGB")).astype(int)
    reddish = (red[..., 0] > 180) & (red[..., 1] < 90) & (red[..., 2] < 90)
    assert reddish.sum() > 20                                  # the arrows (tab:red)
    assert not np.array_equal(np.array(a.convert("RGB")), np.array(b.convert("RGB")))
