"""`ccdyn bench --only comparison` (ccdyn_gen/bench/comparison.py, mujoco_chain.py): the table's
assembly on a tiny case, with and without MuJoCo, the criterion's verdict, the MuJoCo chain's
model against the converged rod, and the stored reference against the study's results."""
import io
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from ccdyn_gen.bench import comparison
import importlib

cli_main = importlib.import_module("ccdyn_gen.cli.main")   # (ccdyn_gen.cli.main is also a function)
ROOT = Path(__file__).resolve().parents[1]
#: a tiny case: 1 arc per section, a chain of 4 elements, 20 ms
TINY = dict(arcs=(1,), slice_inertia=("none",), settings=("defaults",),
            chains=((4, 2.5e-3, "xy"),), rods=(), duration=0.02, repeat=1)


def run_cli(argv):
    """The command's exit status, whether it returns it or argparse exits."""
    try:
        return cli_main.main(argv)
    except SystemExit as exit_:
        return exit_.code


def _no_mujoco(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)   # `import mujoco` raises ImportError


def test_the_table_skips_the_mujoco_rows_with_a_note_when_mujoco_is_absent(monkeypatch):
    _no_mujoco(monkeypatch)
    out = io.StringIO()
    result = comparison.main(config=TINY, file=out)
    text = out.getvalue()
    assert "| ccdyn, 1 arc per section, defaults |" in text
    assert "MuJoCo hinge chain" not in text.split("(mujoco is not installed")[0]
    assert "(mujoco is not installed" in text and "pip install 'ccdyn[mujoco]'" in text
    assert result["met"] is None and "(no MuJoCo row under these errors)" in text
    ccdyn, chain = result["rows"]
    assert chain["skipped"].startswith("mujoco is not installed")
    for name in comparison.DAMPINGS:
        assert 0 < ccdyn[name]["error"] < 0.01 and ccdyn[name]["real_time"] > 0


def test_the_table_has_the_mujoco_rows_when_mujoco_is_installed():
    pytest.importorskip("mujoco")
    out = io.StringIO()
    result = comparison.main(config=TINY, file=out)
    chain = result["rows"][1]
    assert "| MuJoCo hinge chain (2 hinges per joint), N = 4, dt 2.5 ms |" in out.getvalue()
    for name in comparison.DAMPINGS:
        assert chain[name]["steps"] == 8 and 0 < chain[name]["error"] < 0.01


def _row(kind, label, light, table1):
    return dict(kind=kind, label=label,
                light=dict(real_time=light[0], error=light[1] * 1e-3),
                table1=dict(real_time=table1[0], error=table1[1] * 1e-3))


def test_the_verdict_takes_the_fastest_ccdyn_row_at_an_equal_or_smaller_error():
    rows = [_row("ccdyn", "fast, coarse", (300, 2.0), (400, 0.15)),
            _row("ccdyn", "slow, fine", (60, 0.4), (50, 0.05)),
            _row("mujoco", "chain A", (20, 0.5), (20, 0.1)),
            _row("mujoco", "chain B", (370, 1.6), (52, 0.3))]      # over the limits: no line
    lines, met = comparison.verdict(rows)
    assert len(lines) == 2 and met is False
    assert lines[0].startswith("light: chain A (0.50 mm, 20x real time)")
    assert "slow, fine (0.40 mm, 60x): 3 times as fast (met" in lines[0]
    assert "slow, fine (0.05 mm, 50x): 2.5 times as fast (not met" in lines[1]
    rows[1]["table1"]["real_time"] = 61.0
    lines, met = comparison.verdict(rows)
    assert met is True and "3.05 times as fast (met" in lines[1]
    rows[1]["table1"]["real_time"] = 20 * 2.9994                # shown as under 3, not "3"
    lines, met = comparison.verdict(rows)
    assert met is False and "2.9994 times as fast (not met" in lines[1]
    rows[2]["light"]["error"] = 0.3e-3                         # no ccdyn row is as accurate
    lines, met = comparison.verdict(rows)
    assert met is False and lines[0].endswith("no ccdyn row is as accurate: not met")


def test_the_paired_verdict_takes_the_best_paired_ratio_of_the_fastest_candidates():
    """With paired timing the ratio is the pairing's, not the table's: of the table's
    CANDIDATES fastest rows as accurate as the chain, the one whose paired ratio is largest
    (here the table's second fastest); a row slower than those is not re-timed."""
    rows = [_row("ccdyn", f"row {k}", (300 - 10 * k, 0.4), (300, 0.05)) for k in range(5)]
    rows.append(_row("mujoco", "chain A", (20, 0.5), (20, 0.1)))
    paired_ratios = {"row 0": 2.5, "row 1": 3.2, "row 2": 1.0, "row 3": 9.0, "row 4": 9.0}
    asked = []

    def paired(chain, ccdyn, name):
        assert chain["label"] == "chain A"
        asked.append((ccdyn["label"], name))
        return paired_ratios[ccdyn["label"]]
    lines, met = comparison.verdict(rows, paired=paired)
    assert met is True and len(lines) == 2
    assert sorted(label for label, name in asked if name == "light") == [
        "row 0", "row 1", "row 2"][:comparison.CANDIDATES]
    assert ("row 1 (0.40 mm, 290x in the table): 3.2 times as fast, paired (the median of 7 "
            "rounds") in lines[0]
    assert "(met: 3 asked)" in lines[0]


def test_paired_ratio_is_the_median_of_rounds_of_blocks():
    """Each round: a block of the chain's runs, then one of ccdyn's; a block's time is the
    median of its runs after the first (cold) one."""
    order = []
    walls = iter([9.0, 2.0, 2.0, 9.0, 1.0, 1.0,      # round 1: chain 2, ccdyn 1 -> 2
                  9.0, 4.0, 4.0, 9.0, 1.0, 1.0,      # round 2: 4
                  9.0, 3.0, 3.0, 9.0, 2.0, 2.0])     # round 3: 1.5

    def chain():
        order.append("chain")
        return next(walls), None

    def ccdyn():
        order.append("ccdyn")
        return next(walls), None
    assert comparison.paired_ratio(chain, ccdyn, rounds=3, block=3) == 2.0
    assert order == (["chain"] * 3 + ["ccdyn"] * 3) * 3


def test_a_setting_that_does_not_apply_is_a_note_not_a_crash(monkeypatch):
    def refuses(*args, **kwargs):
        raise ValueError("method='esdirk3' needs the analytic Jacobian\nmore")
    monkeypatch.setattr(comparison, "ccdyn_row", refuses)
    _no_mujoco(monkeypatch)
    out = io.StringIO()
    comparison.main(config=dict(TINY, chains=()), file=out)
    assert ("| ccdyn, 1 arc per section, defaults | n/a | n/a | n/a | n/a | - / - | - |"
            in out.getvalue())
    assert ("(n/a: method='esdirk3' needs the analytic Jacobian: ccdyn, 1 arc per section, "
            "defaults (light); ccdyn, 1 arc per section, defaults (table1))") in out.getvalue()


def test_tip_error_is_the_largest_euclidean_distance():
    ref = np.zeros((3, 3))
    tip = np.array([[0, 0, 0], [3e-3, 4e-3, 0], [0, 1e-3, 0]])
    assert comparison.tip_error(tip, ref) == pytest.approx(5e-3)
    with pytest.raises(ValueError, match="tip: shape"):
        comparison.tip_error(tip[:2], ref)


def test_the_stored_reference_is_the_studys_converged_rod():
    """rod_reference.json's tip y is docs/cosserat_results.json's rod_limit transients (the
    same extrapolation of the same rods, made again with z and x), over 1 s every 5 ms."""
    tips, statics = comparison.reference()
    stored = json.loads((ROOT / "docs" / "cosserat_results.json").read_text())
    limit = stored["variants"]["paper"]["rod_limit"]
    for name in comparison.DAMPINGS:
        t, tip = tips[name]
        assert t[0] == 0 and t[-1] == pytest.approx(1.0) and tip.shape == (201, 3)
        np.testing.assert_allclose(tip[:, 1], limit["transients"][name]["tip_y"], atol=1e-9)
        assert np.all(tip[:, 0] == 0) and np.all(tip[:, 2] > 0.45)
    assert statics["tip_y"] == limit["tip_y"] and statics["f_bend"] == limit["f_bend"][:2]


def test_the_mujoco_chain_sags_and_vibrates_like_the_converged_rod():
    """The chain's model (element masses, rotary inertia, EI / l joints): at N = 20 its sag
    and first two bending frequencies are within 0.3% of the converged rod's (measured:
    -0.13%, +0.06%, +0.20%)."""
    pytest.importorskip("mujoco")
    from ccdyn_gen.bench import mujoco_chain
    _, rod = comparison.reference()
    chain = mujoco_chain.statics_and_modes(20)
    assert mujoco_chain.statics_and_modes(20, "x")["f_bend"] == pytest.approx(chain["f_bend"])
    assert chain["tip_y"] / rod["tip_y"] - 1 == pytest.approx(0, abs=3e-3)
    for f, f_rod in zip(chain["f_bend"], rod["f_bend"]):
        assert f / f_rod - 1 == pytest.approx(0, abs=3e-3)


def test_the_mujoco_chain_starts_from_the_arcs_shape():
    """joint_angles: a chain set from a constant curvature ends where the arc does, to
    second order in the element length, in any bending plane."""
    pytest.importorskip("mujoco")
    import mujoco
    from ccdyn_gen.bench import mujoco_chain
    kappa, length = 2.0, mujoco_chain.ROD_LENGTH
    for phi in (0.0, np.pi / 2, -2.0):
        model, data = mujoco_chain.build(40, 1e-3, 0.0)
        data.qpos[:] = mujoco_chain.joint_angles(40, kappa, phi).ravel()
        mujoco.mj_forward(model, data)
        off = (1 - np.cos(kappa * length)) / kappa
        arc = [off * np.cos(phi), off * np.sin(phi), np.sin(kappa * length) / kappa]
        np.testing.assert_allclose(data.site_xpos[0], arc, atol=5e-5)   # 2.2e-5 measured


@pytest.mark.parametrize("args, named", [((0, 1e-3, 0.0), "n (the chain's elements)"),
                                         ((2.5, 1e-3, 0.0), "n (the chain's elements)"),
                                         ((4, 0.0, 0.0), "dt must be"),
                                         ((4, float("nan"), 0.0), "dt must be"),
                                         ((4, 1e-3, -1.0), "damping must be"),
                                         ((4, 1e-3, 0.0, (0, 0, -9.8), "z"), "hinges must be")])
def test_the_chain_rejects_bad_input(args, named):
    from ccdyn_gen.bench import mujoco_chain
    with pytest.raises(ValueError, match=named.replace("(", r"\(").replace(")", r"\)")):
        mujoco_chain.chain_xml(*args)


def test_bench_only_runs_the_named_sections(monkeypatch):
    from ccdyn_gen.bench import api
    seen = {}

    def tables(segments, repeat, quick, sections, out, md, full=False):
        seen.update(sections=list(sections), full=full)
        return 0
    monkeypatch.setattr(api, "_tables", tables)
    assert run_cli(["bench", "--only", "comparison", "--full"]) == 0
    assert seen == dict(sections=["comparison"], full=True)
    assert run_cli(["bench", "--skip", "comparison", "envs"]) == 0
    assert seen["sections"] == ["dynamics", "simulation", "derivatives"]
    assert seen["full"] is False


def test_bench_only_and_skip_do_not_go_together(capsys):
    assert run_cli(["bench", "--only", "comparison", "--skip", "envs"]) == 2
    assert capsys.readouterr().err.strip() == ("ccdyn bench: error: argument --skip: not "
                                               "allowed with argument --only")


def test_a_ccdyn_run_that_stops_early_is_a_note(monkeypatch):
    from types import SimpleNamespace

    class Stops:
        n_dof = 6

        def state_from_curvature(self, *kappas):
            return np.array([0.0, 0.0, 0.24] * 2)

        def simulate(self, q0, qd0, duration, t_eval=None, **options):
            return SimpleNamespace(status=-1, message="the arc went straight", solver={},
                                   t=np.array([0.0, 0.005]), n_steps=3)
    monkeypatch.setattr(comparison, "ccdyn_robot", lambda *args: Stops())
    _no_mujoco(monkeypatch)
    out = io.StringIO()
    comparison.main(config=dict(TINY, chains=()), file=out)
    assert ("(n/a: the run stopped at t = 0.005 s (status -1: the arc went straight): "
            "ccdyn, 1 arc per section, defaults (light);") in out.getvalue()


def test_mujoco_is_imported_only_when_a_chain_runs():
    """The runtime never imports mujoco, and the bench's modules only inside functions."""
    import subprocess
    code = ("import sys, ccdyn_gen, ccdyn_gen.bench.comparison, ccdyn_gen.bench.mujoco_chain\n"
            "assert 'mujoco' not in sys.modules, 'mujoco imported'\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_a_setting_with_an_atol_factor_scales_the_stiff_defaults_absolute_tolerances():
    """"esdirk4, rtol 3e-4, atol x10": the fourth-order ESDIRK at rtol 3e-4 under the stiff
    default's absolute tolerances times 10 (stiff_tolerances), the settings' dict untouched."""
    from ccdyn_gen.simulation.solvers.policy import stiff_tolerances
    robot = comparison.ccdyn_robot(2, comparison.DAMPINGS["light"], "disk")
    options = comparison.setting_options(robot, "esdirk4, rtol 3e-4, atol x10")
    base = stiff_tolerances(robot, 3e-4)
    assert options["method"] == "esdirk4" and options["rtol"] == 3e-4
    np.testing.assert_array_equal(options["atol"], 10.0 * np.asarray(base["atol"]))
    assert "atol_factor" not in options
    assert comparison.SETTINGS["esdirk4, rtol 3e-4, atol x10"]["atol_factor"] == 10.0
    plain = comparison.setting_options(robot, "esdirk4, rtol 3e-4")
    np.testing.assert_array_equal(plain["atol"], np.asarray(base["atol"]))
