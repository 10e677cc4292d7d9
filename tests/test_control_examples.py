"""The control examples of docs/control.md (docs/studies/control.py) run in their --quick mode
and meet the page's bounds: the figure-8's tip tracking within 2 mm RMS with tensions >= 0,
and the MPC's control step (the QP and its bookkeeping, not the plant) at 1 kHz or faster.

The timing bound is the requirement itself, a median below 1 ms; the page's run measures a
median of about a third of that on this project's 2-core machine under load (the margin)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

#: one worker runs the module: its module fixtures (the expensive runs) once per run
pytestmark = pytest.mark.xdist_group("control-examples")

STUDY = Path(__file__).resolve().parents[1] / "docs" / "studies" / "control.py"


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    pytest.importorskip("osqp")
    out = tmp_path_factory.mktemp("control")
    run = subprocess.run([sys.executable, str(STUDY), str(out), "--quick"],
                         capture_output=True, text=True, timeout=900,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert run.returncode == 0, run.stderr
    return out, json.loads(run.stdout)


@pytest.mark.slow
def test_the_figures_and_results_are_written(quick_run):
    out, results = quick_run
    for name in ("control_figure8.png", "control_mpc.png", "control_mpc_timing.png"):
        assert (out / name).stat().st_size > 10_000, name
    assert json.loads((out / "control_results.json").read_text()) == results
    assert results["quick"] is True and results["dt"] == 1e-3


@pytest.mark.slow
def test_the_figure8_is_tracked_within_2_mm_rms_with_nonnegative_tensions(quick_run):
    eight = quick_run[1]["figure8"]
    assert eight["rms_mm"] < 2.0
    assert eight["min_tension"] >= 0.0


@pytest.mark.slow
def test_the_mpc_step_runs_at_1_khz_and_tracks(quick_run):
    mpc = quick_run[1]["mpc"]
    assert mpc["median_control_ms"] < 1.0
    assert mpc["solved_fraction"] == 1.0
    assert mpc["rms_mm"] < 2.0
    assert 0.0 <= mpc["min_tension"] and mpc["max_tension"] <= 100.0 + 1e-3


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_the_mpc_says_how_to_install_osqp_when_it_is_absent(tmp_path):
    # a stand-in module named osqp that fails to import, first on the path of a subprocess
    (tmp_path / "osqp.py").write_text("raise ImportError('absent')\n")
    code = ("import importlib.util\n"
            f"spec = importlib.util.spec_from_file_location('control', {str(STUDY)!r})\n"
            "control = importlib.util.module_from_spec(spec); spec.loader.exec_module(control)\n"
            "try:\n    control._import_osqp()\nexcept ImportError as e:\n    print(e)\n")
    env = {**os.environ,
           "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=120)
    assert run.returncode == 0, run.stderr
    assert 'pip install "ccdyn[control]"' in run.stdout
