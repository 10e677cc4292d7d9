"""The symbolic derivation: proofs, and that generated/ is what the derivation produces."""
import difflib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import sympy as sp

from ccdyn_derive import codegen, integrals, proofs
from ccdyn_derive.symbols import theta

from .derivation import derived_specs, hash_seed_is_pinned

ROOT = Path(__file__).resolve().parent.parent

#: the whole module on the derivation's worker: the proofs and checks reuse the integrals
#: the specs derived there (the proofs take 86 s of CPU after the specs, 111 s alone)
pytestmark = pytest.mark.xdist_group("derivation")


@pytest.fixture(scope="module")
def proof_results():
    return proofs.run_all(verbose=False)


@pytest.mark.slow  # a SymPy proof
def test_every_proof_has_zero_residual(proof_results):
    failing = {k: v for k, v in proof_results.items() if v}
    assert not failing, f"non-zero residuals: {failing}"
    assert len(proof_results) == 21


def test_zero_test_detects_a_nonzero_trig_identity():
    x = sp.Symbol("x")
    assert proofs.is_zero(sp.sin(2 * x) - 2 * sp.sin(x) * sp.cos(x))
    assert not proofs.is_zero(sp.sin(2 * x) - 2 * sp.sin(x) * sp.cos(x) + sp.Rational(1, 10**12))


@pytest.mark.slow  # a SymPy proof
def test_lagrange_integrated_forms_agree_and_the_check_can_fail():
    assert proofs.check_lagrange_integrated() < 1e-25
    corrupted = integrals.q_v("regularized").copy()
    corrupted[1, 3] = corrupted[1, 3] * (1 + sp.Rational(1, 10**6))  # one Q_vv entry off
    assert proofs.check_lagrange_integrated(q_vv_source=corrupted) > 1e-9


@pytest.mark.slow  # a SymPy proof
def test_bending_chart_is_covariant_with_the_paper_chart():
    """H_u = J^T H_q J and tau_u = J^T tau_q at random states, 30 digits (charts' own Q_v)."""
    assert proofs.check_bending_covariance() < 1e-25


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_bending_series_matches_closed_form_in_float64():
    """The generated bending-chart integrals: series below theta = 2, closed form above,
    against a 40-digit evaluation of the closed forms, relative to the entry's size."""
    import mpmath
    from ccdyn_derive import charts
    from ccdyn_kernels import kernels as k
    import numpy as np
    closed = charts.integrals_closed("bending")
    f = sp.lambdify(theta, closed, modules="mpmath")
    mpmath.mp.dps = 40
    worst = 0.0
    for th in [1e-9, 1e-3, 0.3, 1.0, 1.7, 1.999, 2.0, 2.5, 3.0, 4.5, 6.0]:
        want = [mpmath.mpf(v) for v in f(mpmath.mpf(th))] if th > 0.2 else None
        if want is None:   # below 0.2 the 40-digit closed form itself cancels; use the series
            series = charts.integrals_series("bending")
            want = [mpmath.mpf(sp.N(e.subs(charts.S.sigma, sp.Float(th, 60) ** 2), 40))
                    for e in series]
        got = (k.bending_segment_integrals_series(np.array([th * th]))[0] if th < 2.0
               else k.bending_segment_integrals_closed(np.array([th]))[0])
        for g, w in zip(got, want):
            worst = max(worst, float(abs(g - w) / (abs(w) + 1e-300)))
    assert worst < 1e-12, worst


@pytest.mark.slow  # a SymPy proof
@pytest.mark.parametrize("form", ["paper", "regularized"])
def test_series_matches_closed_form_and_high_precision(form):
    """Series below the switch and closed form above agree with 40-digit evaluation."""
    import mpmath
    from ccdyn_derive import charts
    closed = integrals.q_v(form)
    series = integrals.q_v_series(form, charts.CHARTS["paper"].series.order)
    for value in (0.05, 0.5, 0.999):
        exact = closed.subs(theta, sp.Rational(value).limit_denominator(10**6)).evalf(40)
        approx = series.subs(theta, sp.Rational(value).limit_denominator(10**6)).evalf(40)
        for a, b in zip(exact, approx):
            assert abs(a - b) <= 1e-17 * max(abs(a), mpmath.mpf("1e-30")) + 1e-30


def _derive_into(path):
    return subprocess.Popen([sys.executable, "-m", "ccdyn_derive", "--out", str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def fresh_derivation(tmp_path_factory):
    """A fresh derivation written into a temporary folder: the specs this process derived for
    the other tests rendered here, where the process hashes as `make derive` does (an xdist
    worker: conftest pins its PYTHONHASHSEED), else `python -m ccdyn_derive` in a
    subprocess."""
    path = tmp_path_factory.mktemp("derive") / "g"
    if hash_seed_is_pinned():
        from ccdyn_derive import latex
        codegen.write_generated(codegen.render_all(list(derived_specs().values()),
                                                   latex.latex_terms()), path)
        return path
    proc = _derive_into(path)
    out, err = proc.communicate(timeout=900)
    assert proc.returncode == 0, err
    return path


def _diff(path_a, path_b):
    return "".join(difflib.unified_diff(path_a.read_text().splitlines(True),
                                        path_b.read_text().splitlines(True),
                                        str(path_a), str(path_b), n=2))[:20000]


@pytest.mark.slow
def test_committed_generated_is_what_a_fresh_derivation_writes(fresh_derivation):
    """Fails with a diff when generated/ differs from a fresh derivation: run `make derive`.
    The committed files were written by an earlier run of `make derive` (another process,
    another day), so this is also the check that `make derive` twice gives identical bytes."""
    committed = ROOT / "generated"
    names = sorted(p.name for p in fresh_derivation.iterdir())
    assert names == sorted(p.name for p in committed.iterdir() if p.name != "__pycache__")
    for name in names:
        assert (committed / name).read_bytes() == (fresh_derivation / name).read_bytes(), (
            "generated/ is out of date; run `make derive`\n" + _diff(committed / name,
                                                                     fresh_derivation / name))


def test_manifest_records_the_input_hash():
    manifest = json.loads((ROOT / "generated" / "manifest.json").read_text())
    assert manifest["inputs_sha256"] == codegen.input_hash()


def test_generated_files_have_banner_and_no_dates():
    import re
    for name in ("ccdyn_kernels.c", "ccdyn_kernels.h", "kernels.py", "__init__.py"):
        text = (ROOT / "generated" / name).read_text()
        head = text[:400]
        assert "do not edit" in head and "templates/" in head, name
        assert not re.search(r"20\d\d-\d\d-\d\d", text), name
        assert sp.__version__ not in head


def test_interrupted_write_never_leaves_half_written_directory(tmp_path, monkeypatch):
    target = tmp_path / "generated"
    codegen.write_generated({"a.txt": "old\n", "b.txt": "old\n"}, target)
    calls = []
    real_rename = os.rename

    def failing_rename(src, dst):
        calls.append((src, dst))
        if Path(dst) == target:
            raise KeyboardInterrupt  # interrupted between the two renames
        return real_rename(src, dst)

    monkeypatch.setattr(os, "rename", failing_rename)
    with pytest.raises(KeyboardInterrupt):
        codegen.write_generated({"a.txt": "new\n", "b.txt": "new\n"}, target)
    monkeypatch.setattr(os, "rename", real_rename)
    # the next run restores and completes; contents are never a mix
    codegen.write_generated({"a.txt": "new\n", "b.txt": "new\n"}, target)
    assert {p.read_text() for p in target.iterdir()} == {"new\n"}
    assert not list(tmp_path.glob(".generated-*"))


@pytest.mark.slow  # a SymPy proof
def test_disk_lagrange_integrated_forms_agree_and_the_check_can_fail():
    """Rotating slices: closed-form F_rot = d/dt dT/dqd - dT/dq of T = 1/2 qd^T K_rot qd
    (paper chart, 30 digits); an entry of Q_v off by 1e-3 is caught."""
    from ccdyn_derive import rotation
    assert rotation.check_rotation_lagrange_integrated() < 1e-25
    corrupted = integrals.q_v("regularized").copy()
    corrupted[1, 1] = corrupted[1, 1] * (1 + sp.Rational(1, 1000))
    assert rotation.check_rotation_lagrange_integrated(q_v=corrupted) > 1e-9


def test_the_integrals_partials_of_a_linear_kernel_are_checked():
    """LINEAR_IN_INTEGRALS reads d/dQv_j off as the coefficient of Qv_j: right for a linear
    form, refused for a term of higher degree or one free of Qv."""
    from ccdyn_derive import derivatives
    a, b, x = sp.symbols("a b x", real=True)
    linear = a * sp.sin(x) + 3 * b * x
    got = derivatives._integrals_partials(linear, [a, b], True)
    assert [sp.simplify(d - sp.diff(linear, s)) for (d, _), s in zip(got, (a, b))] == [0, 0]
    for bad in (a ** 2 + b, a * b, a + sp.cos(x)):
        with pytest.raises(ValueError, match="not linear in Qv"):
            derivatives._integrals_partials(bad, [a, b], True)
