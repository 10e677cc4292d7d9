"""The options of a run are described once (ccdyn_gen/files/options.py, RunOptions): the flags
of `ccdyn simulate`, the robot file's keys, what to_file writes and the run-folder name all
come from its fields, so a new option or key is one new field. The command's top level
turns Ctrl-C into one line and exit status 130."""
import argparse
import dataclasses
import importlib
import sys
import tomllib
from pathlib import Path

import pytest

from ccdyn_gen import Robot, Segment, Tendon
from ccdyn_gen.cli import simulate as simulate_command
from ccdyn_gen.cli.simulate_case import run_name
from ccdyn_gen.files import options, robotfile
from ccdyn_gen.simulation.cases import PAPER_CASES

cli_main = importlib.import_module("ccdyn_gen.cli.main")   # (ccdyn_gen.cli.main is also a function)
ROOT = Path(__file__).resolve().parent.parent

#: A value other than the default for every field that appears in the run-folder name, and
#: the folder part it gives.
NON_DEFAULT = dict(robot_file=("robots/mine.toml", "mine"), backend=("numpy", "numpy"),
                   arcs=(3, "arcs3"), coordinates=("bending", "bending"),
                   damping_model=("isotropic", "isotropic"), mass_model=("paper", "paper-mass"),
                   slice_inertia=("disk", "disk-slices"), damping=(0.1, "damping0.1"),
                   tip_mass=(0.2, "tip0.2kg"), tip_force=([0.0, 0.0, -1.0], "force0,0,-1"),
                   point_load=([[0.2, 0.0, 0.0, -1.0]], "load0.2,0,0,-1"),
                   obstacle=([("plane", (0.0, -0.1, 0.0, 0.0, 1.0, 0.0))], "obstaclesplane"),
                   tension=([1.0, 2.5], "tension1,2.5"), duration=(0.5, "0.5s"))


def simulate_parser(parser=None):
    parser = parser or cli_main.parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["simulate"]


def flags_of(parser):
    """{dest: option strings} of a parser's flags (not --help, not --debug, which every
    command takes)."""
    return {a.dest: a.option_strings for a in parser._actions
            if a.option_strings and a.dest not in ("help", "debug")}


def a_robot():
    return Robot([Segment.paper()] * 2, backend="numpy", coordinates="bending", arcs=[2, 3],
                 tip_mass=0.1, tip_offset=(0, 0, 0.01), slice_inertia="disk",
                 damping_model="isotropic", mass_model="paper",
                 tendons=[Tendon(end_section=1, angle=1.5, offset=0.02)])


# ---- the flags -----------------------------------------------------------------------------
def test_every_flag_of_simulate_is_a_field_and_every_flag_field_a_flag():
    flags = flags_of(simulate_parser())
    described = {f.name: [f.metadata["flag"]] for f in options.flag_fields()}
    assert flags == described


def test_each_flag_takes_its_fields_default_and_parser():
    parsed = simulate_parser().parse_args([])
    for f in options.flag_fields():
        assert getattr(parsed, f.name) == f.default, f.name
    parsed = simulate_parser().parse_args(["--tip-mass", "0.5", "--no-figures", "--arcs", "2"])
    assert (parsed.tip_mass, parsed.figures, parsed.arcs) == (0.5, False, 2)


def test_the_command_hands_every_flag_to_run_case_by_its_field_name(monkeypatch, tmp_path):
    seen = {}
    simulate_case = importlib.import_module("ccdyn_gen.cli.simulate_case")
    monkeypatch.setattr(simulate_case, "run_case",
                        lambda case, **values: seen.update(values, case=case) or 0)
    assert cli_main.main(["simulate", "in-plane", "--tension", "1,2", "--no-progress"]) == 0
    assert seen.pop("case") == "in-plane"
    assert set(seen) == {f.name for f in options.flag_fields()}
    assert seen["tension"] == [1.0, 2.0] and seen["progress"] is False
    assert cli_main.main(["simulate"]) == 0
    assert seen["progress"] == options.PROGRESS_AFTER   # shown for runs longer than that


def test_the_cases_the_parser_takes_are_the_paper_cases():
    assert set(simulate_command.CASES) == set(PAPER_CASES)


# ---- the robot file ---------------------------------------------------------------------------
def test_every_robot_file_key_is_allowed_written_and_read_back(tmp_path):
    keys = options.robot_keys()
    assert {"coordinates", "mass_model", "damping_model", "slice_inertia", "gravity",
            "base_position", "base_rotation", "arcs", "tip_mass", "tip_offset"} == set(keys)
    path = a_robot().to_file(tmp_path / "robot.toml")
    data = tomllib.loads(path.read_text())
    for name, key in keys.items():
        table, _, inner = key.rpartition(".")
        assert inner in (data[table] if table else data), key          # written
        top = key.split(".")[0]
        assert top in options.top_level_keys(), key                     # allowed
        if table:
            assert inner in options.table_keys(table), key
    _, read, _ = robotfile.read(path)
    assert set(keys) <= set(read) and set(read) - set(keys) == {"tendons"}   # read back
    again = Robot.from_file(path, backend="numpy")
    for name in keys:
        assert str(getattr(again, name)) == str(getattr(a_robot(), name)), name


def test_an_unknown_key_lists_the_keys_the_description_allows(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text("spin = 1\n" + robotfile.PAPER_FILE.read_text())
    with pytest.raises(ValueError) as error:
        Robot.from_file(path)
    assert str(error.value) == (f"{path}: spin: unknown key (allowed: "
                                + ", ".join(options.top_level_keys()) + ")")
    path.write_text(robotfile.PAPER_FILE.read_text().replace("mass = 0.0", "mas = 0.0"))
    with pytest.raises(ValueError, match=r"tip\.mas: unknown key \(allowed: mass, offset\)"):
        Robot.from_file(path)


@pytest.mark.parametrize("line, key", [("mass = -1.0", "tip.mass"),
                                       ('offset = "up"', "tip.offset"),
                                       ('coordinates = "polar"', "coordinates"),
                                       ("arcs = 0", "arcs")])
def test_a_bad_value_names_its_key(line, key, tmp_path):
    text = robotfile.PAPER_FILE.read_text()
    name = line.split(" =")[0]
    lines = text.splitlines()
    start = lines.index("[tip]") if key.startswith("tip.") else 0
    k = next(i for i in range(start, len(lines)) if lines[i].startswith(name + " ="))
    lines[k] = line
    path = tmp_path / "robot.toml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError) as error:
        Robot.from_file(path, backend="numpy")
    assert str(error.value).startswith(f"{path}: {key}: ")


# ---- the run-folder name -------------------------------------------------------------------
def test_every_field_with_a_folder_part_names_the_run():
    folded = {f.name for f in options.fields() if f.metadata["folder"]}
    assert folded == set(NON_DEFAULT)
    for name, (value, part) in NON_DEFAULT.items():
        robot = {"coordinates", "damping_model", "mass_model", "arcs"}
        if name in robot:
            assert run_name("free-fall", options={name: value}) == f"free-fall_{part}", name
        elif name == "backend":
            assert run_name("free-fall", value) == f"free-fall_{part}"
        else:
            assert run_name("free-fall", **{name: value}) == f"free-fall_{part}", name
        default = next(f.default for f in options.fields() if f.name == name)
        if default is not None:
            assert run_name("free-fall", **({"options": {name: default}} if name in robot
                                            else {name: default})) == "free-fall", name


def test_the_folder_parts_come_in_the_fields_order():
    values = {name: value for name, (value, _) in NON_DEFAULT.items()}
    parts = [part for part, _ in options.run_parts(PAPER_CASES["free-fall"], values)]
    assert parts == [NON_DEFAULT[f.name][1] for f in options.fields() if f.name in NON_DEFAULT]


# ---- one change: a new field is a flag, a key and a folder part ---------------------------------
def test_a_new_field_is_a_flag_a_robot_file_key_and_a_folder_part(monkeypatch, tmp_path):
    extended = dataclasses.make_dataclass(
        "RunOptions", [("stiffness_scale", object, options.option(
            flag="--stiffness-scale", parse=options.number(float, 0, False), metavar="S",
            key="stiffness_scale", help="scale every section's K (> 0, default 1)",
            folder=lambda v, case: (f"stiff{v:g}", f"K x {v:g}")))],
        bases=(options.RunOptions,), frozen=True)
    monkeypatch.setattr(options, "RunOptions", extended)
    assert flags_of(simulate_parser())["stiffness_scale"] == ["--stiffness-scale"]
    assert simulate_parser().parse_args(["--stiffness-scale", "2"]).stiffness_scale == 2.0
    assert "stiffness_scale" in options.top_level_keys()
    path = tmp_path / "robot.toml"
    path.write_text("stiffness_scale = 2.0\n" + robotfile.PAPER_FILE.read_text())
    assert robotfile.read(path)[1]["stiffness_scale"] == 2.0
    assert run_name("free-fall", stiffness_scale=2.0) == "free-fall_stiff2"


# ---- the top level: each command's parser in its own module, Ctrl-C -----------------------
def test_main_only_assembles_the_commands_parsers():
    source = (ROOT / "ccdyn_gen/cli/main.py").read_text()
    assert "add_argument(" not in source
    sub = next(a for a in cli_main.parser()._actions
               if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == ["simulate", "latex", "check-appendix", "bench", "identify",
                                 "build"]


def interrupted(*args, **kwargs):
    raise KeyboardInterrupt


@pytest.mark.parametrize("argv", [["latex", "Q_v"], ["simulate", "--no-figures"],
                                  ["check-appendix"]])
def test_ctrl_c_is_one_line_and_exit_status_130(argv, monkeypatch, capsys):
    import ccdyn_gen.model.latex as latex_module
    simulate_case = importlib.import_module("ccdyn_gen.cli.simulate_case")
    check_appendix = importlib.import_module("ccdyn_gen.cli.check_appendix")
    monkeypatch.setattr(latex_module, "latex", interrupted)
    monkeypatch.setattr(simulate_case, "run_case", interrupted)
    monkeypatch.setattr(check_appendix, "run", interrupted)
    assert cli_main.main(argv) == 130
    captured = capsys.readouterr()
    assert captured.err == f"ccdyn {argv[0]}: interrupted\n" and not captured.out
    assert cli_main.main(argv + ["--debug"]) == 130   # not an error: no traceback either


def test_the_entry_point_exits_130_on_ctrl_c(monkeypatch, capsys):
    import ccdyn_gen.model.latex as latex_module
    monkeypatch.setattr(latex_module, "latex", interrupted)
    monkeypatch.setattr(sys, "argv", ["ccdyn", "latex", "Q_v"])
    with pytest.raises(SystemExit) as exit_:
        cli_main.entry_point()
    assert exit_.value.code == 130
    assert capsys.readouterr().err == "ccdyn latex: interrupted\n"
    monkeypatch.setattr(cli_main, "parser", interrupted)   # Ctrl-C before a command runs
    with pytest.raises(SystemExit) as exit_:
        cli_main.entry_point()
    assert exit_.value.code == 130 and capsys.readouterr().err == "ccdyn: interrupted\n"
