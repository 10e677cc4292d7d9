"""One unit per parameter, the one docs/model.md derives (Energies, Damping models): K in
N m^3, c in N m^3 s, c_a in N s, E in Pa, M in kg, R and L0 in m; a rod's flexural rigidity
EI (N m^2) enters as K = EI L0. Every doc, help text, docstring, robot-file comment and the
identify report say so; Table 1's printed units appear only where docs/model.md and
docs/errata.md explain the difference."""
import re
from pathlib import Path

import numpy as np
import pytest

from ccdyn_gen import Robot, Segment
from ccdyn_gen.cli.main import parser
from ccdyn_gen.files import robotfile
from ccdyn_gen.identification.parameters import Parameter
from ccdyn_gen.identification.result import Identification

ROOT = Path(__file__).resolve().parent.parent

#: the unit of each parameter (docs/model.md); EI and c' (per unit length) are the rod's
UNITS = {"K": "N m^3", "c": "N m^3 s", "c_a": "N s", "EI": "N m^2", "c'": "N m^2 s"}
#: how a text names each parameter
NAMES = {"K": r"\bK(?=\b|_)|bending[_ ]stiffness",
         "EI": r"EI\b|flexural[_ ]rigidity",
         "c'": r"\bc'|per unit (?:rest )?length",
         "c_a": r"\bc_a\b|c_\{a|axial[_ ]damping",
         "c": r"\bc(?=\b|_i|_\{i)(?!')|(?<![_\w])damping\b(?![_ ]model)"}
#: the units these parameters could be given in, however spelt (^3, ³, $^3$; rad^2, rad²)
UNIT = re.compile(r"N\s?m\s?s\s?/\s?rad(?:\^2|²|\$\^2\$)"
                  r"|N m(?:\^(?P<e1>[23])|(?P<e2>[²³])|\$\^(?P<e3>[23])\$)(?P<s> s(?![\w/]))?"
                  r"|N s(?![\w/])")
#: where Table 1's printed units may stand: the two pages that explain them
EXPLAINED = ("docs/model.md", "docs/errata.md")


def normalized(match):
    text = match.group(0)
    if "rad" in text:
        return "N m s/rad^2"
    if text.startswith("N s"):
        return "N s"
    power = match.group("e1") or match.group("e3") or {"²": "2", "³": "3"}[match.group("e2")]
    return f"N m^{power}" + (" s" if match.group("s") else "")


def named(before):
    """The parameters a text names (of NAMES)."""
    return {name for name, pattern in NAMES.items() if re.search(pattern, before)}


def unit_errors(where, text):
    """Every unit of K, c, c_a, EI or c' in text that does not belong to a parameter named
    between it and the previous unit (at most 100 characters back, across line breaks):
    a unit a named parameter does not have, or (but N s) one of no named parameter."""
    errors = []
    flat = text.replace("\n", " ")
    previous = 0
    for match in UNIT.finditer(flat):
        unit = normalized(match)
        before = flat[max(previous, match.start() - 100):match.start()]
        previous = match.end()
        line = flat[max(0, match.start() - 60):match.end() + 20].strip()
        if where in EXPLAINED and re.search(r"[Pp]rint", flat[max(0, match.start() - 100):match.start()]):
            continue   # Table 1's printed unit, where the difference is explained
        names = named(before)
        if not names:
            if unit != "N s":
                errors.append(f"{where}: {unit} of no parameter: ...{line}...")
        elif unit not in {UNITS[name] for name in names}:
            errors.append(f"{where}: {unit} for {', '.join(sorted(names))} (units "
                          f"{', '.join(UNITS[n] for n in sorted(names))}): ...{line}...")
    return errors


def help_texts():
    p = parser()
    commands = next(a for a in p._actions if hasattr(a, "choices") and isinstance(a.choices, dict))
    return {f"ccdyn {name} --help": sub.format_help() for name, sub in commands.choices.items()}


def identify_report():
    params = [Parameter(name, 0) for name in ("bending_stiffness", "damping", "axial_damping",
                                               "youngs_modulus", "mass")]
    units = [p.describe()[1] for p in params]
    result = Identification(Robot.paper(backend="numpy"), params, [1.0] * 5, [0.1] * 5,
                            [1.0] * 5, np.zeros(6), "equation", units)
    return result.report(), dict(zip([p.name for p in params], units))


def texts():
    out = {str(p.relative_to(ROOT)): p.read_text()
           for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
                     *sorted((ROOT / "docs/studies").glob("*.py")),
                     ROOT / "ccdyn_gen/files/robots/paper.toml"]}
    out.update(help_texts())
    out["Segment docstring"] = Segment.__doc__
    out["Segment.from_rod docstring"] = Segment.from_rod.__doc__
    out["robotfile docstring"] = robotfile.__doc__
    out["identify report"] = identify_report()[0]
    return out


def test_the_unit_check_catches_a_second_unit():
    assert unit_errors("x.md", "bending_stiffness = 0.25       # K, N m^2") != []
    assert unit_errors("x.md", "damping c (N m s/rad^2, >= 0)") != []
    assert unit_errors("x.md", "K = 0.25 N m²; c = 0.05 N m³ s") != []
    assert unit_errors("x.md", "rod of EI (N m²): K = EI L0 in N m³, c in N m³ s") == []
    assert unit_errors("docs/model.md", "K = 0.25 N m³ (Table 1 prints N m²)") == []
    assert unit_errors("docs/cosserat.md", "K = 0.25 N m³ (Table 1 prints N m²)") != []


@pytest.mark.parametrize("where", sorted(texts()))
def test_every_text_states_the_units_docs_model_derives(where):
    assert unit_errors(where, texts()[where]) == []


def test_the_structured_places_state_every_parameters_unit():
    doc = " ".join(Segment.__doc__.split())
    for piece in ("radius: R, actuator circle and cross-section radius (m)", "L_0 (m)",
                  "E (Pa)", "K (N m^3)", "M (kg)", "c (N m^3 s", "c_a (N s"):
        assert piece in doc
    assert robotfile.SECTION_UNITS == dict(
        radius="R, m", rest_length="L0, m", youngs_modulus="E, Pa",
        bending_stiffness="K, N m^3 (K = EI L0)", mass="M, kg", damping="c, N m^3 s",
        axial_damping="c_a, N s")
    report, units = identify_report()
    assert units == dict(bending_stiffness="N m^3", damping="N m^3 s", axial_damping="N s",
                         youngs_modulus="Pa", mass="kg")
    assert "| bending_stiffness[0] | N m^3 |" in report
    help_ = " ".join(help_texts()["ccdyn simulate --help"].split())
    assert "damping c (N m^3 s" in help_


def test_a_written_robot_file_comments_each_value_with_its_unit(tmp_path):
    path = robotfile.to_file(Robot.paper(backend="numpy"), tmp_path / "r.toml")
    text = path.read_text()
    assert "bending_stiffness = 0.25       # K, N m^3 (K = EI L0)" in text
    assert "damping = 0.05                 # c, N m^3 s" in text
    assert unit_errors("written robot file", text) == []
    again = Robot.from_file(path, backend="numpy")
    assert again.sections == Robot.paper(backend="numpy").sections


def test_segment_from_rod_takes_the_flexural_rigidity():
    rod = Segment.from_rod(radius=0.0325, rest_length=0.24, youngs_modulus=15e6, mass=0.255,
                           flexural_rigidity=0.25 / 0.24, damping=0.05)
    assert rod == Segment.paper()
    assert rod.flexural_rigidity == pytest.approx(0.25 / 0.24)
    solid = Segment.from_rod(0.0325, 0.24, 15e6, 0.255)     # EI = E pi R^4 / 4
    assert solid.bending_stiffness == pytest.approx(15e6 * np.pi * 0.0325 ** 4 / 4 * 0.24)
    assert solid.bending_stiffness == pytest.approx(3.15, abs=0.01)
    with pytest.raises(ValueError, match="Segment.from_rod.flexural_rigidity must be > 0"):
        Segment.from_rod(0.0325, 0.24, 15e6, 0.255, flexural_rigidity=-1.0)
    with pytest.raises(TypeError, match="Segment.from_rod.flexural_rigidity"):
        Segment.from_rod(0.0325, 0.24, 15e6, 0.255, flexural_rigidity="1")


def test_a_robot_file_may_give_the_flexural_rigidity(tmp_path):
    text = robotfile.PAPER_FILE.read_text().replace("bending_stiffness = 0.25",
                                                     "flexural_rigidity = 1.25", 1)
    path = tmp_path / "rod.toml"
    path.write_text(text)
    robot = Robot.from_file(path, backend="numpy")
    assert robot.sections[0].bending_stiffness == pytest.approx(1.25 * 0.24)
    assert robot.sections[1].bending_stiffness == 0.25
    both = tmp_path / "both.toml"
    both.write_text(text.replace("flexural_rigidity = 1.25",
                                 "flexural_rigidity = 1.25\nbending_stiffness = 0.3", 1))
    with pytest.raises(ValueError, match=r"both.toml: sections\[0\].flexural_rigidity: give "
                                         r"bending_stiffness .* not both"):
        Robot.from_file(both, backend="numpy")
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("flexural_rigidity = 1.25", "flexural_rigidity = -1.0", 1))
    with pytest.raises(ValueError, match=r"sections\[0\].flexural_rigidity: must be > 0"):
        Robot.from_file(bad, backend="numpy")
