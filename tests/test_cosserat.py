"""The Cosserat-rod comparison (ccdyn_studies.cosserat).

docs/cosserat_results.json is the full run (`python -m ccdyn_studies.cosserat --out docs`).
Always: the ccdyn side of the stored results is reproduced by a fresh computation (no
PyElastica needed). With PyElastica installed (the `cosserat` extra): the quick comparison
runs and its rod reproduces the stored rod, and k = 4 arcs per section meets the
acceptance against the stored converged rod.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from ccdyn_studies import cosserat

RESULTS = Path(__file__).resolve().parent.parent / "docs" / "cosserat_results.json"


@pytest.fixture(scope="module")
def stored():
    return json.loads(RESULTS.read_text())


def rel(a, b):
    return abs(a / b - 1.0)


@pytest.mark.parametrize("variant", ["paper", "material"])
@pytest.mark.parametrize("arcs", [1, 2])
def test_ccdyn_side_reproduces_stored_results(stored, variant, arcs):
    """Statics and frequencies of k = 1, 2 arcs per section, to 1e-6 relative."""
    ref = stored["variants"][variant]["ccdyn"][str(arcs)]
    fresh = cosserat.ccdyn_case(arcs, variant)
    assert rel(fresh["tip_y"], ref["tip_y"]) < 1e-6
    assert rel(fresh["tip_z"], ref["tip_z"]) < 1e-6
    for f, f_ref in zip(fresh["f_bend"][:2], ref["f_bend"][:2]):
        assert rel(f, f_ref) < 1e-6
    assert rel(fresh["f_axial"], ref["f_axial"]) < 1e-6
    np.testing.assert_allclose(fresh["kappa"], ref["kappa"], rtol=1e-6)
    np.testing.assert_allclose(fresh["zeta_bend"], ref["zeta_bend"], rtol=1e-6)
    assert fresh["coupling"] < 1e-12   # tx (out of plane) decouples at the planar sag


def test_ccdyn_transient_reproduces_stored_results(stored):
    """The first 0.1 s of the stored k = 1 release transients (both dampings)."""
    for name, c in cosserat.TRANSIENT_DAMPING.items():
        ref = stored["variants"]["paper"]["ccdyn"]["1"]["transients"][name]
        fresh = cosserat.ccdyn_transient(1, "paper", 0.1, c)
        t = fresh["t"][::cosserat.STORED_EVERY]   # the stored samples: every 5 ms
        y = fresh["tip_y"][::cosserat.STORED_EVERY]
        np.testing.assert_allclose(t, ref["t"][:len(t)], atol=1e-12)
        np.testing.assert_allclose(y, ref["tip_y"][:len(t)], rtol=0, atol=1e-7)


def test_one_arc_per_section_is_the_paper_robot():
    """k = 1 is the paper's robot (Table 1) itself, parameter for parameter."""
    from ccdyn_gen import Robot
    robot = cosserat.ccdyn_robot(1, "paper", damping=cosserat.DAMPING)
    paper = Robot.paper(coordinates="bending", damping_model="isotropic")
    assert np.array_equal(robot.params, paper.params)


def test_split_parameters():
    """A section of k arcs: L0/k, M/k, K/k, c/k, the same E and R."""
    robot = cosserat.ccdyn_robot(4, "material", damping=0.05)
    assert robot.n_segments == 8
    for seg in robot.segments:
        assert math.isclose(seg.rest_length, 0.06)
        assert math.isclose(seg.mass, 0.255 / 4)
        assert math.isclose(seg.bending_stiffness, cosserat.MATERIAL_EI * 0.24 / 4)
        assert math.isclose(seg.damping, 0.05 / 4)
        assert seg.youngs_modulus == 15e6 and seg.radius == 0.0325


def test_elastica_reference_reproduces_stored_results(stored):
    for variant in ("paper", "material"):
        ref = stored["variants"][variant]["elastica_bvp"]
        fresh = cosserat.elastica_sag(cosserat.VARIANTS[variant]["EI"])
        assert rel(fresh["tip_y"], ref["tip_y"]) < 1e-6


def test_stored_results_meet_issue_12(stored):
    """The stored full run: k = 4 against the converged rod (sag 1%, f1 1%, f2 5%), the rod
    converged (extrapolations from two resolution pairs and the elastica BVP agree)."""
    var = stored["variants"]["paper"]
    assert all(check["passed"] for check in var["done_when"].values())
    lim = var["rod_limit"]
    assert rel(lim["tip_y"], var["elastica_bvp"]["tip_y"]) < 2e-3
    prev = lim["previous_pair"]
    assert rel(lim["tip_y"], prev["tip_y"]) < 1e-3
    assert rel(lim["f_bend"][0], prev["f_bend"][0]) < 1e-3
    assert rel(lim["f_bend"][1], prev["f_bend"][1]) < 1e-3
    # ccdyn converges to the rod from the stiff side as k grows
    sags = [-var["ccdyn"][str(k)]["tip_y"] for k in cosserat.ARCS]
    f2 = [var["ccdyn"][str(k)]["f_bend"][1] for k in cosserat.ARCS]
    assert sags == sorted(sags) and sags[-1] < -lim["tip_y"]
    assert f2 == sorted(f2, reverse=True) and f2[-1] > lim["f_bend"][1]


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    pytest.importorskip("elastica", reason="PyElastica (the cosserat extra) is not installed")
    out = tmp_path_factory.mktemp("cosserat")
    return cosserat.run(quick=True, out=out, log=lambda *a: None), out


def test_quick_rod_reproduces_stored_rod(stored, quick):
    results, out = quick
    assert (out / "cosserat_results.json").exists()
    assert (out / "figures" / "cosserat.png").exists()
    rod = results["variants"]["paper"]["rod"]["100"]
    ref = stored["variants"]["paper"]["rod"]["100"]
    assert rel(rod["tip_y"], ref["tip_y"]) < 1e-6
    for f, f_ref in zip(rod["f_bend"][:2], ref["f_bend"][:2]):
        assert rel(f, f_ref) < 1e-6
    assert rel(rod["f_axial"], ref["f_axial"]) < 1e-6
    for name in cosserat.TRANSIENT_DAMPING:   # the same PositionVerlet run, first 0.1 s
        tr = results["variants"]["paper"]["rod_transients"]["100"][name]
        tr_ref = stored["variants"]["paper"]["rod_transients"]["100"][name]
        n = len(tr["t"])
        assert tr["dt"] == tr_ref["dt"]
        np.testing.assert_allclose(tr["tip_y"], tr_ref["tip_y"][:n], rtol=0, atol=1e-9)
    # the coarse extrapolation (50, 100 elements) is already close to the converged rod
    lim, lim_ref = results["variants"]["paper"]["rod_limit"], stored["variants"]["paper"]["rod_limit"]
    assert rel(lim["tip_y"], lim_ref["tip_y"]) < 2e-3
    assert rel(lim["f_bend"][0], lim_ref["f_bend"][0]) < 2e-3


def test_quick_comparison_meets_issue_12(stored, quick):
    """k = 4 arcs per section against the stored converged rod: sag within 1%, f1 within
    1%, f2 within 5%; the Kelvin-Voigt damping matches (first mode's damping ratio)."""
    results, _ = quick
    cc = results["variants"]["paper"]["ccdyn"]["4"]
    lim = stored["variants"]["paper"]["rod_limit"]
    assert rel(cc["tip_y"], lim["tip_y"]) < 0.01
    assert rel(cc["f_bend"][0], lim["f_bend"][0]) < 0.01
    assert rel(cc["f_bend"][1], lim["f_bend"][1]) < 0.05
    assert rel(cc["zeta_bend"][0], lim["zeta_bend"][0]) < 0.02
    # and the short transients of k = 2 follow the rod's (n = 100) to a fraction of the sag
    for name in cosserat.TRANSIENT_DAMPING:
        err = results["variants"]["paper"]["ccdyn"]["2"]["errors"]["transient_" + name]
        assert err["max_abs"] < 0.02 * abs(lim["tip_y"])
