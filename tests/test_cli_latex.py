"""The LaTeX of derived terms (without SymPy) and the CLI around it."""
import json
import subprocess
import sys

import pytest

import ccdyn_gen
import ccdyn_kernels


def run(*args):
    return subprocess.run([sys.executable, "-m", "ccdyn_gen", *args], capture_output=True,
                          text=True)


def test_latex_of_q_v_and_its_entries_without_sympy():
    code = ("import sys; sys.modules['sympy'] = None\n"
            "import ccdyn_gen\n"
            "t = ccdyn_gen.latex('Q_v[4,2]')\n"
            "print(t._repr_latex_())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    # derived, not the printed misprint (s_2theta - 1)/(4 theta)
    assert "\\cos{\\left(2 \\theta \\right)} - 1" in out.stdout
    assert out.stdout.startswith("$\\displaystyle")


def test_every_required_term_is_available():
    names = set(ccdyn_gen.latex_names())
    required = {"Q_v", "G", "Q_vv", "h_v", "J_v", "tau_inr", "tau_ext", "tau_bnd", "tau_dmp",
                "tau_gvt", "J_act"}
    assert required <= names
    assert {f"Q_v[{i},{j}]" for i in range(1, 6) for j in range(1, 10)} <= names
    assert ccdyn_gen.latex("Q_v(1,1)") == "1"
    with pytest.raises(KeyError, match="unknown term"):
        ccdyn_gen.latex("Q_w")


def test_an_unknown_term_is_a_value_error_naming_the_valid_range():
    with pytest.raises(ValueError, match=r"latex\(name\): unknown term 'Q_v\[9,9\]'; "
                                         r"Q_v\[row,col\] takes row,col in 1\.\.5 and 1\.\.9"):
        ccdyn_gen.latex("Q_v[9,9]")
    with pytest.raises(ValueError, match=r"h_v\[i\] takes i in 1\.\.9"):
        ccdyn_gen.latex("h_v[0]")
    with pytest.raises(ValueError, match="close names: Q_v"):
        ccdyn_gen.latex("Q_w")


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_cli_latex_and_list():
    out = run("latex", "Q_v[2,1]")
    assert out.returncode == 0 and "\\cos" in out.stdout
    listing = run("latex", "--list")
    assert "Q_v[5,9]" in listing.stdout.split()
    bad = run("latex", "nope")
    assert bad.returncode == 2 and "unknown term" in bad.stderr
    out_of_range = run("latex", "Q_v[9,9]")
    assert out_of_range.returncode == 2 and "Traceback" not in out_of_range.stderr
    assert out_of_range.stderr.startswith("ccdyn latex: error: latex(name): unknown term")


def test_latex_json_matches_the_derivation():
    """G in latex.json is the first column of the derived Q_v (same strings)."""
    terms = json.loads(ccdyn_kernels.LATEX.read_text())
    for i in range(1, 6):
        assert terms[f"Q_v[{i},1]"]["latex"] in terms["G"]["latex"]


@pytest.mark.xdist_group("appendix")   # with tests/test_appendix.py: one comparison per run
def test_cli_check_appendix_json_and_strict_exit_status(capsys):
    """In-process (the comparison is SymPy's, about 12 s of CPU: once per process)."""
    from ccdyn_gen.cli.main import main
    assert main(["check-appendix", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 45
    assert {tuple(r["entry"]) for r in rows if r["status"] == "mismatch"} == {(4, 2), (2, 6)}
    assert main(["check-appendix", "--strict"]) != 0


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_cli_simulate_undamped_prints_the_energy_error(tmp_path):
    out = run("simulate", "free-fall", "--damping", "0", "--duration", "0.005", "--no-figures",
              "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert "energy error:" in out.stdout and "damping off" in out.stdout
    assert (tmp_path / "free-fall_damping0_0.005s" / "trajectory.npz").exists()
