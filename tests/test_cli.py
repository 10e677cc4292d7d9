"""`ccdyn simulate` as a new user meets it: its options and errors, its summary, its output
folders, its progress lines and its figures."""
import importlib
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from ccdyn_gen import paper_case, plots
from ccdyn_gen.cli.simulate_case import run_case, run_name
from ccdyn_gen.core.charts import to_paper
from ccdyn_gen.files import options
from ccdyn_gen.simulation.progress import Progress
from ccdyn_gen.simulation.trajectory import Trajectory

ROOT = Path(__file__).resolve().parent.parent
cli_main = importlib.import_module("ccdyn_gen.cli.main")   # (ccdyn_gen.cli.main is also a function)


def ccdyn(*args, env=None):
    return subprocess.run([sys.executable, "-m", "ccdyn_gen", *args], capture_output=True,
                          text=True, env=env)


def captured_figures(monkeypatch):
    """The figures the plots module saves (instead of closing them)."""
    figures = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: figures.append(fig) or Path(path))
    return figures


def synthetic(coordinates, q, case="out-of-plane"):
    t = np.linspace(0.0, 1.0, len(q))
    zeros = np.zeros_like(q)
    return Trajectory(t=t, q=q, qd=zeros, tau=zeros, energy=np.zeros(len(t)), case=case,
                      robot={"coordinates": coordinates, "mass_model": "consistent"})


def line_runs(line):
    """The pieces of a line between its NaN gaps, as (x, y) arrays."""
    x, y = (np.asarray(v, float) for v in line.get_data())
    gap = np.isnan(y)
    pieces, start = [], 0
    for k in list(np.flatnonzero(gap)) + [len(y)]:
        if k > start:
            pieces.append((x[start:k], y[start:k]))
        start = k + 1
    return pieces


# ---- 1. the curvature and bending-plane figure, from the chart ---------------------------
def bending_trajectory():
    """Segment 1 turns its bending plane through +-pi (a wrap of atan2); segment 2 bends
    through straight (theta = 0 exactly at one sample, phi flipping by pi)."""
    s = np.linspace(0.0, 1.0, 101)
    theta1, phi1 = 0.2 + 0.1 * s, 2.0 + 3.0 * s
    tx2 = 0.3 * (s - 0.5)
    q = np.column_stack([theta1 * np.cos(phi1), theta1 * np.sin(phi1), 0.24 + 0.01 * s,
                         tx2, 0.4 * tx2, np.full_like(s, 0.25)])
    return synthetic("bending", q)


def test_curvature_phi_figure_plots_kappa_and_phi_of_the_bending_chart(monkeypatch):
    traj = bending_trajectory()
    figures = captured_figures(monkeypatch)
    plots.curvature_and_phi(traj, "unused.png")
    kappa_ax, phi_ax = figures[0].axes
    u = traj.q
    theta = np.hypot(u[:, 0::3], u[:, 1::3])
    for i in range(2):
        k_x, k_y = kappa_ax.get_lines()[i].get_data()
        np.testing.assert_allclose(k_y, theta[:, i] / u[:, 3 * i + 2], rtol=1e-14)
    defined = theta > 0
    straight = np.flatnonzero(~defined[:, 1])
    assert len(straight) == 1
    for i in range(2):
        runs = line_runs(phi_ax.get_lines()[i])
        for x, y in runs:
            rows = np.searchsorted(traj.t, x)
            expected = to_paper(u[rows][:, 3 * i:3 * i + 3])[:, 2]   # the chart's phi
            np.testing.assert_allclose(np.cos(y), np.cos(expected), atol=1e-12)
            np.testing.assert_allclose(np.sin(y), np.sin(expected), atol=1e-12)
            assert np.all(np.abs(np.diff(y)) < 0.1), "a jump in the phi line"
            assert np.all((y > -np.pi) & (y <= np.pi))   # wrapped to (-pi, pi]
        drawn = np.concatenate([x for x, _ in runs])
        assert len(runs) == 2    # section 1: a break where phi wraps at pi; 2: at straight
        assert i == 0 or traj.t[straight[0]] not in drawn   # a gap at straight


def test_curvature_phi_figure_in_the_paper_chart_wraps_phi(monkeypatch):
    s = np.linspace(0.0, 1.0, 51)
    phi = np.angle(np.exp(1j * (2.5 + 2.0 * s)))    # wraps from pi to -pi
    q = np.column_stack([0.03 + 0.01 * s, 1 / (0.13 + s), phi] * 2)
    traj = synthetic("paper", q)
    figures = captured_figures(monkeypatch)
    plots.curvature_and_phi(traj, "unused.png")
    kappa_ax, phi_ax = figures[0].axes
    np.testing.assert_allclose(kappa_ax.get_lines()[0].get_data()[1], 0.13 + s, rtol=1e-14)
    runs = line_runs(phi_ax.get_lines()[0])
    assert len(runs) == 2                      # broken where phi wraps from pi to -pi
    y = np.concatenate([y for _, y in runs])
    np.testing.assert_allclose(y, plots.wrap_angle(2.5 + 2.0 * s), atol=1e-12)


def test_chart_curvature_and_phi_agree_between_the_charts():
    paper = bending_trajectory()
    paper.q[:, 3:] = paper.q[:, :3]     # both segments bent (the paper chart has no straight)
    kappa_b, phi_b = plots.chart_curvature_and_phi(paper)
    q = to_paper(paper.q)
    kappa_p, phi_p = plots.chart_curvature_and_phi(synthetic("paper", q))
    np.testing.assert_allclose(kappa_b, kappa_p, rtol=1e-13)
    np.testing.assert_allclose(phi_b, phi_p, atol=1e-12)


# ---- 2. and 5. several arcs per section ----------------------------------------------------
@pytest.fixture(scope="module")
def four_arcs(tmp_path_factory):
    out = tmp_path_factory.mktemp("arcs")
    run = ccdyn("simulate", "out-of-plane", "--arcs", "4", "--duration", "0.01",
                "--out", str(out))
    return run, out


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.xdist_group("cli-four-arcs")   # one run of the four_arcs fixture
def test_an_actuated_run_of_several_arcs_reports_the_actuator_work(four_arcs):
    run, out = four_arcs
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    folder = out / "out-of-plane_arcs4_bending_isotropic_disk-slices_0.01s"
    traj = Trajectory.load(folder / "trajectory.npz")
    robot, _, _, tau = paper_case("out-of-plane", arcs=4, coordinates="bending",
                                  damping_model="isotropic", slice_inertia="disk")
    work = (robot.actuator_lengths(traj.q[-1]) - robot.actuator_lengths(traj.q[0])) @ tau
    line = next(ln for ln in run.stdout.splitlines() if ln.startswith("actuator work:"))
    assert float(line.rsplit("=", 1)[1].split()[0]) == pytest.approx(work, rel=1e-5)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.xdist_group("cli-four-arcs")   # one run of the four_arcs fixture
def test_several_arcs_use_the_bending_chart_and_say_so(four_arcs):
    run, out = four_arcs
    out_text = run.stdout
    assert "coordinates:   bending chart, damping model isotropic" in out_text
    assert "mass model:    consistent, slice inertia disk" in out_text
    assert ("note:          several arcs per section: the bending chart, isotropic damping and "
            "rotating slices (--coordinates, --damping-model, --slice-inertia choose others)"
            ) in out_text
    assert "final section 2, arc 4:" in out_text and "final seg" not in out_text
    assert "|qdot|" not in out_text
    speed = next(ln for ln in out_text.splitlines() if ln.startswith("tip speed:"))
    assert speed.endswith("m/s at the end")
    assert 0 <= float(speed.split()[2]) < 5.0


def test_named_options_win_over_the_defaults_of_several_arcs(tmp_path, capsys):
    assert run_case("free-fall", duration=0.005, out=tmp_path, figures=False, arcs=2,
                    coordinates="paper", damping_model="paper", slice_inertia="none",
                    damping=0.0) == 0
    out = capsys.readouterr().out
    assert "paper chart, damping model paper, [2, 2] arcs" in out
    assert "slice inertia" not in out
    assert "several arcs" not in out and "energy error:" in out
    assert (tmp_path / "free-fall_arcs2_damping0_0.005s").is_dir()
    # one named, the others the defaults of several arcs (and the note names only those)
    assert run_case("free-fall", duration=0.005, out=tmp_path, figures=False, arcs=2,
                    slice_inertia="none") == 0
    out = capsys.readouterr().out
    assert "slice inertia" not in out
    assert ("several arcs per section: the bending chart and isotropic damping "
            "(--coordinates, --damping-model choose others)") in out


def test_an_undamped_actuated_run_of_several_arcs(tmp_path, capsys):
    assert run_case("in-plane", duration=0.005, out=tmp_path, figures=False, arcs=2,
                    damping=0.0) == 0
    assert "energy error:  damping off" in capsys.readouterr().out


def test_run_folders_are_named_after_the_options_and_replacing_is_said(tmp_path, capsys):
    assert run_name("out-of-plane", options=dict(arcs=4, coordinates="bending",
                                                 damping_model="isotropic")) \
        == "out-of-plane_arcs4_bending_isotropic"
    assert run_name("straight-sag", options=dict(coordinates="bending")) == "straight-sag"
    assert run_name("free-fall", "numpy", dict(mass_model="paper"), tip_mass=0.1,
                    tip_force=(0, 0, -1)) == "free-fall_numpy_paper-mass_tip0.1kg_force0,0,-1"
    for _ in range(2):
        run_case("free-fall", duration=0.002, out=tmp_path, figures=False)
    assert capsys.readouterr().out.count("replaced the files of an earlier run") == 1
    run_case("free-fall", duration=0.002, out=tmp_path, figures=False, damping=0.0)
    assert "replaced" not in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["free-fall_0.002s",
                                                          "free-fall_damping0_0.002s"]


def test_arc_labels_and_colours():
    assert plots.segment_labels(2) == ["section 1", "section 2"]
    assert plots.segment_labels(8, (4, 4))[5] == "section 2, arc 2"
    for n in (2, 8, 16, 24):
        colors = [tuple(c) for c in plots.segment_colors(n)]
        assert len(set(colors)) == n


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.xdist_group("cli-four-arcs")   # one run of the four_arcs fixture
def test_figures_of_several_arcs_name_section_and_arc(four_arcs, monkeypatch):
    _, out = four_arcs
    traj = Trajectory.load(out / "out-of-plane_arcs4_bending_isotropic_disk-slices_0.01s"
                           / "trajectory.npz")
    robot = paper_case("out-of-plane", arcs=4, coordinates="bending",
                       damping_model="isotropic", slice_inertia="disk")[0]
    figures = captured_figures(monkeypatch)
    plots.curvatures(traj, "unused.png", robot=robot)
    legend = [t.get_text() for t in figures[0].legends[0].get_texts()]
    assert legend[0] == "section 1, arc 1" and legend[-1] == "section 2, arc 4"
    colors = {tuple(line.get_color()) for line in figures[0].axes[0].get_lines()}
    assert len(colors) == 8


# ---- 3. mistakes on the command line --------------------------------------------------------
BAD_OPTIONS = [(["--duration", "-1"], "--duration"), (["--arcs", "0"], "--arcs"),
               (["--damping", "nan"], "--damping"), (["--tip-mass", "-1"], "--tip-mass"),
               (["--tip-force", "1,2"], "--tip-force"),
               (["--robot", "no-such-robot.toml"], "no-such-robot.toml"),
               (["--durration", "1"], "--durration")]


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("options, named", BAD_OPTIONS, ids=[o[0] for o, _ in BAD_OPTIONS])
def test_a_bad_option_is_one_line_naming_it(options, named, tmp_path):
    run = ccdyn("simulate", "free-fall", *options, "--no-figures", "--out", str(tmp_path))
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith("ccdyn simulate: error: ") and named in lines[0]
    assert not run.stdout


def test_a_mistyped_option_gets_a_suggestion(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli_main.main(["simulate", "free-fall", "--durration", "1"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.strip() == (
        "ccdyn simulate: error: --durration is not an option; did you mean --duration?")


def test_a_mistyped_robot_file_names_the_file_and_key(tmp_path, capsys):
    robot = tmp_path / "robot.toml"
    robot.write_text((ROOT / "ccdyn_gen/files/robots/paper.toml").read_text()
                     .replace("rest_length", "rest_lenght", 1))
    assert cli_main.main(["simulate", "--robot", str(robot), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"ccdyn simulate: error: --robot {robot}: sections[0].rest_lenght")
    assert len(err.splitlines()) == 1


def test_an_unwritable_out_fails_before_the_run(tmp_path, capsys):
    not_a_folder = tmp_path / "file"
    not_a_folder.write_text("")
    assert cli_main.main(["simulate", "--out", str(not_a_folder)]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith(f"ccdyn simulate: error: --out {not_a_folder}: cannot")
    assert not captured.out


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_debug_shows_the_traceback(tmp_path):
    run = ccdyn("simulate", "--robot", str(tmp_path / "missing.toml"), "--debug")
    assert run.returncode != 0 and "Traceback" in run.stderr


def test_every_option_of_simulate_is_documented():
    parser = cli_main.parser()
    simulate = next(a for a in parser._actions if a.dest == "command").choices["simulate"]
    for action in simulate._actions:
        assert action.help, action.dest
        if action.option_strings and action.nargs != 0 and action.dest != "help":
            assert "default" in action.help, action.dest
    text = simulate.format_help()
    for unit in ("in s", "kg", "in N"):
        assert unit in text


# ---- 4. long waits -----------------------------------------------------------------------
@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_the_command_shows_progress_for_long_runs(backend, tmp_path, capsys, monkeypatch):
    args = ["simulate", "free-fall", "--backend", backend, "--duration", "0.002",
            "--no-figures", "--out", str(tmp_path)]
    if backend == "c":
        assert cli_main.main(args) == 0
        assert "[ccdyn]" not in capsys.readouterr().err    # short: quiet
    monkeypatch.setattr(options, "PROGRESS_AFTER", 0.0)   # as if it took long
    assert cli_main.main(args) == 0
    err = capsys.readouterr().err
    assert "[ccdyn]" in err and "rhs calls" in err
    assert cli_main.main(args + ["--no-progress"]) == 0
    assert "[ccdyn]" not in capsys.readouterr().err


def test_progress_waits_for_its_delay():
    import io
    stream = io.StringIO()
    late = Progress(True, 1.0, stream=stream, delay=60.0)
    late.update(0.5, 10)
    late.close(1.0, 20)
    assert stream.getvalue() == ""
    Progress(True, 1.0, stream=stream).update_count(3, 4, "animation frames")
    assert "3/4 animation frames" in stream.getvalue()


def test_the_animation_shows_progress_per_frame(tmp_path, capsys):
    pytest.importorskip("PIL")
    robot, q0, qd0, tau = paper_case("in-plane")
    traj = robot.simulate(q0, qd0, 0.02, actuation=tau, progress=False)
    plots.animation(traj, robot, tmp_path / "a.gif", fps=10, speed=0.1, progress=True)
    frames = len(plots.frame_indices(traj.t, 0.01))
    assert frames > 1
    assert f"{frames}/{frames} animation frames" in capsys.readouterr().err


# the first run's compile line, its wall-time line and a rerun without compiling:
# tests/test_cache_faults.py::test_four_first_simulates_on_an_empty_cache_build_once_say_so_once_and_agree


# ---- 6. the figures' smaller things, Python version ---------------------------------------
def test_the_timelapse_has_a_time_colour_bar(monkeypatch):
    robot, q0, qd0, tau = paper_case("in-plane")
    traj = robot.simulate(q0, qd0, 0.2, actuation=tau, progress=False)
    traj.case = "in-plane"
    figures = captured_figures(monkeypatch)
    plots.timelapse(traj, robot, "unused.png")
    bars = [ax for ax in figures[0].axes if ax.get_ylabel() == "t (s)"]
    assert len(bars) == 1
    assert bars[0].get_ylim() == pytest.approx((0.0, traj.t[plots.frame_indices(traj.t,
                                                                                 0.067)[-1]]))


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_titles_stay_inside_the_figures(monkeypatch):
    robot, q0, qd0, tau = paper_case("straight-sag")
    traj = robot.simulate(q0, qd0, 0.05, actuation=tau, progress=False)
    traj.case = "straight-sag"
    figures = captured_figures(monkeypatch)
    plots.case_figures(traj, robot, "unused")
    for fig in figures:
        fig.canvas.draw()
        titles = [fig._suptitle] + [ax.title for ax in fig.axes]
        for title in titles:
            if title is not None and title.get_text():
                box = title.get_window_extent()
                assert box.x0 >= 0 and box.x1 <= fig.bbox.width, title.get_text()


def test_the_energy_figure_gives_T_its_own_scale(monkeypatch):
    robot, q0, qd0, tau = paper_case("straight-sag")
    traj = robot.simulate(q0, qd0, 0.05, actuation=tau, progress=False)
    figures = captured_figures(monkeypatch)
    plots.energy(traj, "unused.png")
    ax = next(ax for ax in figures[0].axes for line in ax.get_lines()
              if line.get_label() == "T")
    low, high = ax.get_ylim()
    assert high - low < 1.5 * np.ptp(traj.kinetic)


def test_python_version_requirement():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["requires-python"] == ">=3.11"


def test_the_tau_act_shape_error_names_actuator_forces():
    robot, q0, qd0, _ = paper_case("in-plane", backend="numpy")
    with pytest.raises(ValueError, match=r"3 actuator forces for each of 2 section\(s\)"):
        robot.forward_dynamics(q0, qd0, np.zeros(5))


def test_a_robot_file_takes_the_arcs_option(tmp_path, capsys):
    from ccdyn_gen.files.robotfile import PAPER_FILE
    assert run_case("free-fall", duration=0.002, out=tmp_path, figures=False,
                    robot_file=PAPER_FILE, arcs=2) == 0
    out = capsys.readouterr().out
    assert "bending chart, damping model isotropic, [2, 2] arcs per section" in out
    assert (tmp_path / "free-fall_paper_arcs2_bending_isotropic_disk-slices_0.002s").is_dir()


# ---- every command's errors: one line, exit 2, --debug for the traceback --------------------
def robot_file_with(tmp_path, key, value):
    """The paper's robot file with its top-level `key` set to `value` (TOML text)."""
    lines = [line for line in (ROOT / "ccdyn_gen/files/robots/paper.toml").read_text()
             .splitlines() if not line.startswith(f"{key} =")]
    path = tmp_path / f"{key}.toml"
    path.write_text(f"{key} = {value}\n" + "\n".join(lines) + "\n")
    return path


def one_error_line(capsys, command):
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"ccdyn {command}: error: ")
    assert "Traceback" not in captured.err
    return lines[0]


def run_cli(argv):
    """The command's exit status, whether it returns it or argparse exits."""
    try:
        return cli_main.main(argv)
    except SystemExit as exit_:
        return exit_.code


def test_a_robot_file_whose_numbers_overflow_is_one_line(tmp_path, capsys):
    robot = tmp_path / "huge.toml"
    robot.write_text((ROOT / "ccdyn_gen/files/robots/paper.toml").read_text()
                     .replace("youngs_modulus = 15e6", "youngs_modulus = 1e308"))
    assert run_cli(["simulate", "--robot", str(robot), "--no-figures",
                    "--out", str(tmp_path)]) == 2
    assert "not finite (overflow" in one_error_line(capsys, "simulate")


def test_a_robot_file_nested_5000_deep_is_one_line(tmp_path, capsys):
    robot = robot_file_with(tmp_path, "gravity", "[" * 5000 + "]" * 5000)
    assert run_cli(["simulate", "--robot", str(robot), "--out", str(tmp_path)]) == 2
    assert "nested too deeply" in one_error_line(capsys, "simulate")


@pytest.mark.parametrize("where", ["file", "option"])
def test_a_million_arcs_are_refused_with_the_limit(where, tmp_path, capsys):
    argv = (["--robot", str(robot_file_with(tmp_path, "arcs", "1000000"))] if where == "file"
            else ["--arcs", "1000000"])
    assert run_cli(["simulate", *argv, "--no-figures", "--out", str(tmp_path)]) == 2
    assert "at most 64 per section, got 1000000" in one_error_line(capsys, "simulate")


def test_the_duration_has_a_stated_limit(tmp_path, capsys):
    assert run_cli(["simulate", "--duration", "2000", "--out", str(tmp_path)]) == 2
    assert "--duration: must be a finite number > 0 and <= 1000 s, got '2000'" in (
        one_error_line(capsys, "simulate"))


def test_an_unexpected_error_is_one_line_naming_its_type(tmp_path, capsys, monkeypatch):
    import ccdyn_gen.cli.simulate_case as simulate_case

    def broken(*args, **kwargs):
        raise RecursionError("maximum recursion depth exceeded\nwhile doing something")
    monkeypatch.setattr(simulate_case, "run_case", broken)
    assert run_cli(["simulate", "--out", str(tmp_path)]) == 2
    line = one_error_line(capsys, "simulate")
    assert line == ("ccdyn simulate: error: RecursionError: maximum recursion depth exceeded "
                    "while doing something (--debug shows the traceback)")
    with pytest.raises(RecursionError):
        run_cli(["simulate", "--out", str(tmp_path), "--debug"])


@pytest.mark.parametrize("command, debug", [("latex", ["Q_v"]), ("bench", ["--quick"]),
                                            ("build", []), ("identify", ["data.npz"])])
def test_every_command_catches_any_error_and_has_debug(command, debug, capsys, monkeypatch):
    from ccdyn_gen.bench import api
    from ccdyn_gen.backends.c import build
    import ccdyn_gen.identification as identification
    import ccdyn_gen.model.latex as latex_module

    def broken(*args, **kwargs):
        raise KeyError("injected")
    monkeypatch.setattr(latex_module, "latex", broken)
    monkeypatch.setattr(api, "main", broken)
    monkeypatch.setattr(build, "build_c_extension", broken)
    monkeypatch.setattr(build, "ensure", broken)
    monkeypatch.setattr(identification, "identify", broken)
    if command == "identify":
        monkeypatch.setattr(importlib.import_module("ccdyn_gen.cli.identify"), "_load",
                            lambda path: {"t": None, "q": None})
    assert run_cli([command, *debug]) == 2
    assert one_error_line(capsys, command).endswith("KeyError: 'injected' (--debug shows the "
                                                    "traceback)")
    with pytest.raises(KeyError):
        run_cli([command, *debug, "--debug"])


@pytest.mark.parametrize("options, named", [(["--segments", "0"], "--segments"),
                                            (["--segments", "2", "-1"], "--segments"),
                                            (["--repeat", "-5"], "--repeat"),
                                            (["--repeat", "many"], "--repeat")])
def test_bench_sizes_are_checked_by_argparse(options, named, capsys):
    assert run_cli(["bench", *options]) == 2
    line = one_error_line(capsys, "bench")
    assert named in line and "must be an integer >= 1" in line


def test_every_name_latex_lists_is_accepted(capsys):
    assert run_cli(["latex", "--list"]) == 0
    names = capsys.readouterr().out.splitlines()
    assert "J_v:a J_theta" in names
    for name in names:
        assert run_cli(["latex", name]) == 0, name
        assert capsys.readouterr().out.strip()
    assert run_cli(["latex", "J_v:aJ_theta"]) == 0   # whitespace does not matter


def test_bench_quick_takes_the_small_sizes_and_unoptimized_harnesses(monkeypatch):
    from ccdyn_gen.bench import api, harness
    seen = {}

    def tables(segments, repeat, quick, sections, out, md, full=False):
        seen.update(segments=tuple(segments), repeat=repeat, args=list(harness._compile_args))
        return 0
    monkeypatch.setattr(api, "_tables", tables)
    assert run_cli(["bench", "--quick"]) == 0
    assert seen["segments"] == api.QUICK_SEGMENTS == (1, 2)
    assert seen["repeat"] == api.QUICK_REPEAT and "-O0" in seen["args"]
    assert harness._compile_args == list(harness.COMPILE_ARGS)   # restored after the run
    assert run_cli(["bench"]) == 0
    assert seen["segments"] == (1, 2, 4, 8) and "-O3" in seen["args"]


def test_identify_warnings_are_one_line_each(tmp_path, capsys, monkeypatch):
    import warnings
    import ccdyn_gen.identification as identification
    from ccdyn_gen import Robot

    class Fit:
        robot = Robot.paper(backend="numpy")

        def report(self):
            return "the report"

        def to_dict(self):
            return {}

    def fit_with_a_warning(*args, **kwargs):
        assert kwargs["progress"] is False
        warnings.warn("stopped at its iteration limit\n(a larger max_iterations continues)",
                      identification.IterationLimitWarning)
        return Fit()
    monkeypatch.setattr(identification, "identify", fit_with_a_warning)
    monkeypatch.setattr(importlib.import_module("ccdyn_gen.cli.identify"), "_load",
                        lambda path: {"t": None, "q": None})
    assert run_cli(["identify", "data.npz", "--no-progress", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err.strip()
    assert err == ("ccdyn identify: warning: stopped at its iteration limit (a larger "
                   "max_iterations continues)")
