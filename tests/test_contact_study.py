"""The worked cases of docs/contact.md (ccdyn_studies.contact) run in their --quick mode, and
what they report holds: the figures and the results file are written, the wall's force from
the contact statics equals the independent tip-force balance, the resting robot's
penetration stays below 1% of its radius."""
import json
import subprocess
import sys

import pytest

FIGURES = ("contact_fall.png", "contact_fall_force.png", "contact_wall.png", "contact_tube.png")


@pytest.mark.slow
def test_the_contact_study_runs_quickly_and_its_numbers_hold(tmp_path):
    run = subprocess.run([sys.executable, "-m", "ccdyn_studies.contact", str(tmp_path),
                          "--quick"], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    for name in FIGURES:
        assert (tmp_path / name).stat().st_size > 10_000, name
    results = json.loads((tmp_path / "contact_results.json").read_text())
    assert results == json.loads(run.stdout) and results["quick"] is True
    wall = results["wall"]
    assert any(wall["touching"]) and wall["max_relative_difference"] < 1e-8
    fall = results["fall"]
    assert 0.0 < fall["plane_force_at_rest"] < fall["weight"]
    assert fall["max_penetration_at_rest"] < 0.01 * 0.0325
