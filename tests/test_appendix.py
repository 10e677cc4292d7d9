"""The paper's Appendix (Q_v), transcribed as printed, against the SymPy derivation."""
import json
import pathlib
import re

import mpmath
import pytest
import sympy as sp

from ccdyn_derive import appendix as A
from ccdyn_derive.integrals import f_v, g_vector, q_v
from ccdyn_derive.symbols import theta, x

ROOT = pathlib.Path(__file__).resolve().parents[1]
ERRATA = ROOT / "docs" / "errata.md"
# the paper's text, where a copy lies beside the checkout (not part of the repository;
# the test that reads it skips without it)
PAPER = (pathlib.Path(__file__).resolve().parents[2] / "shared" / "paper"
         / "liu-bentzvi-constant-curvature-dynamics.md")

# mirrors the "## Appendix (Q_v) misprints" section of docs/errata.md (1-based)
EXPECTED_MISMATCHES = {(4, 2), (2, 6)}
ALL_ENTRIES = [(r, c) for r in range(1, 6) for c in range(1, 10)]

#: with the check-appendix command's test (tests/test_cli_latex.py): one comparison per run
pytestmark = pytest.mark.xdist_group("appendix")


@pytest.fixture(scope="module")
def derived():
    return q_v("paper")


@pytest.fixture(scope="module")
def rows():
    return A.compare()


def _errata_appendix_section():
    text = ERRATA.read_text()
    start = text.index("## Appendix (Q_v) misprints")
    end = text.index("## Other departures from the printed paper")
    return text[start:end]


def _errata_entries():
    return {(int(r), int(c))
            for r, c in re.findall(r"^### Q_v\((\d),(\d)\)", _errata_appendix_section(), re.M)}


# ---------------------------------------------------------------- (a) transcription / coverage
def test_printed_lines_are_verbatim_from_the_paper():
    if not PAPER.exists():
        pytest.skip("paper text not available")
    src = PAPER.read_text()
    appendix = src[src.index("## APPENDIX"):src.index("## REFERENCES")]
    for line in A.PRINTED_LINES:
        assert line in appendix, line
    # every printed line is transcribed, none twice
    assert len(A.PRINTED_LINES) == len(set(A.PRINTED_LINES)) == appendix.count("&=")
    assert {s.line for s in A.STATEMENTS} == set(A.PRINTED_LINES)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_all_45_entries_covered_or_flagged(rows):
    values, prov, conflicts = A.printed_q_v()
    flagged = set(A.not_printed())
    assert set(values) | flagged == set(ALL_ENTRIES)
    assert not set(values) & flagged
    assert [tuple(r["entry"]) for r in rows] == ALL_ENTRIES
    for r in rows:
        key = tuple(r["entry"])
        assert (r["status"] == "not printed") == (key in flagged)
        if key in values:
            assert r["source"] in A.PRINTED_LINES
            assert r["source"] in r["sources"]
    # what the run found: the Appendix determines everything, without conflicts
    assert flagged == set()
    assert conflicts == {}


def test_q32_printed_twice_and_consistent():
    _, prov, conflicts = A.printed_q_v()
    assert len(prov[(3, 2)]["sources"]) == 2
    assert (3, 2) not in conflicts


def test_entries_given_through_relations():
    values, prov, _ = A.printed_q_v()
    assert A.equal(values[(4, 6)], 1 - values[(2, 2)])
    assert A.equal(values[(4, 6)], sp.Rational(1, 2) + sp.sin(2 * theta) / (4 * theta))
    for key, sign in (((2, 4), 1), ((5, 6), -1), ((4, 8), -1)):
        assert A.equal(values[key], sign * values[(3, 2)])
        assert prov[key]["source"] == A.PRINTED_LINES[7]
    for r in range(1, 6):
        assert A.equal(values[(r, 3)], 2 * values[(r, 4)])
        assert A.equal(values[(r, 7)], 2 * values[(r, 8)])
    assert A.equal(values[(2, 5)], values[(3, 4)] - sp.Rational(1, 3))
    assert A.equal(values[(5, 8)], -values[(2, 5)])
    assert A.equal(values[(3, 9)], values[(5, 5)] + sp.Rational(1, 4))


def test_conflict_detection():
    one, two = A._T(1, 1), A._T(1, 2)
    stmts = (A.Statement("a", (one,), sp.S.One),
             A.Statement("b", (one, A._T(1, 2, 2))),       # Q(1,1) = 2 Q(1,2) -> Q(1,2) = 1/2
             A.Statement("c", (two,), sp.S(3)))            # ... but printed Q(1,2) = 3
    values, _, conflicts = A.printed_q_v(stmts)
    assert set(conflicts) == {(1, 2)}
    assert {c["source"] for c in conflicts[(1, 2)]} == {"b", "c"}
    assert (1, 3) in A.not_printed(stmts)


# ---------------------------------------------------------------- (b) matches / mismatches
def test_mismatches_are_exactly_the_errata(rows):
    found = {tuple(r["entry"]) for r in rows if r["status"] == "mismatch"}
    assert found == EXPECTED_MISMATCHES
    assert found == _errata_entries()
    assert set(A.mismatches()) == found


def test_matching_entries_match(rows, derived):
    values, _, _ = A.printed_q_v()
    for r in rows:
        key = tuple(r["entry"])
        if r["status"] != "match":
            continue
        assert r["symbolic_match"] and r["numeric_match"]
        assert r["max_abs_diff"] < 1e-30
        assert A.is_zero(values[key] - derived[key[0] - 1, key[1] - 1])


def test_mismatching_entries_differ_and_errata_gives_correction(rows, derived):
    section = _errata_appendix_section()
    for r in rows:
        if r["status"] != "mismatch":
            continue
        row, col = r["entry"]
        assert not r["symbolic_match"] and not r["numeric_match"]
        assert r["max_abs_diff"] > 1e-3
        fixed = A.corrected(row, col)
        back = fixed.subs({A.S_TH: sp.sin(theta), A.C_TH: sp.cos(theta),
                           A.S_2TH: sp.sin(2 * theta), A.C_2TH: sp.cos(2 * theta)})
        assert A.is_zero(back - derived[row - 1, col - 1])
        assert r["derived"] == A.corrected_latex(row, col)
        assert A.corrected_latex(row, col) in section


def test_printed_vs_independent_quadrature():
    """Printed entries against mpmath.quad of f_v f_a (does not use the SymPy integrals)."""
    values, _, _ = A.printed_q_v()
    with mpmath.workdps(30):
        th = mpmath.mpf(9) / 10
        s, c = (lambda u: mpmath.sin(th * u)), (lambda u: mpmath.cos(th * u))
        fv = [lambda u: 1, s, lambda u: u * c(u), lambda u: -c(u), lambda u: u * s(u)]
        fa = [lambda u: 1, s, lambda u: 2 * u * c(u), lambda u: u * c(u),
              lambda u: -u ** 2 * s(u), lambda u: -c(u), lambda u: 2 * u * s(u),
              lambda u: u * s(u), lambda u: u ** 2 * c(u)]
        bad = set()
        for (r, col) in ALL_ENTRIES:
            quad = mpmath.quad(lambda u: fv[r - 1](u) * fa[col - 1](u), [0, 1])
            printed = mpmath.mpf(str(values[(r, col)].evalf(30, subs={theta: sp.Rational(9, 10)})))
            if abs(quad - printed) > mpmath.mpf("1e-20"):
                bad.add((r, col))
    assert bad == EXPECTED_MISMATCHES


def test_statement_checks():
    failing = [s for s in A.check_statements() if not s["holds"]]
    assert [s["line"] for s in failing] == [A.PRINTED_LINES[8]]
    assert failing[0]["closed_form_ok"] is False and failing[0]["relation_ok"] is True


# ---------------------------------------------------------------- (c), (d) command line
def test_main_json(capsys):
    assert A.main(["--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert isinstance(data, list) and len(data) == 45
    for obj, key in zip(data, ALL_ENTRIES):
        assert {"entry", "status", "printed", "derived"} <= set(obj)
        assert obj["entry"] == list(key)
        assert obj["status"] in {"match", "mismatch", "not printed"}
        assert isinstance(obj["printed"], str) and isinstance(obj["derived"], str)
        assert obj["derived"]


def test_main_table(capsys):
    assert A.main([]) == 0     # a mismatch does not make the command fail
    out = capsys.readouterr().out
    assert "(4,2)" in out and "mismatch" in out and "45 entries" in out


def test_strict_nonzero_iff_mismatch(capsys, monkeypatch, rows):
    has_mismatch = any(r["status"] == "mismatch" for r in rows)
    assert (A.main(["--strict"]) != 0) == has_mismatch
    assert A.main(["--strict", "--json"]) != 0
    all_match = [dict(r, status="match") for r in rows]
    monkeypatch.setattr(A, "compare", lambda derived=None: all_match)
    assert A.main(["--strict"]) == 0
    capsys.readouterr()


def test_argparse_prog():
    with pytest.raises(SystemExit):
        A.main(["--help"])


# ---------------------------------------------------------------- (e) structure of derived Q_v
def test_g_is_first_column(derived):
    direct = [sp.integrate(e, (x, 0, 1)) for e in f_v("paper")]
    for k in range(5):
        assert A.is_zero(derived[k, 0] - direct[k])
        assert A.is_zero(derived[k, 0] - g_vector("paper")[k])


def test_column_relations_hold_for_derived(derived):
    for k in range(5):
        assert A.is_zero(derived[k, 2] - 2 * derived[k, 3])
        assert A.is_zero(derived[k, 6] - 2 * derived[k, 7])
