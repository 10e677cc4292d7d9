"""Trajectory as a user prints it: a short one-line repr, not the arrays."""
import numpy as np

from ccdyn_gen.simulation.trajectory import Trajectory


def trajectory(samples=2001, status=0, case="free-fall"):
    t = np.linspace(0.0, 2.0, samples)
    q = np.ones((samples, 6))
    return Trajectory(t=t, q=q, qd=q, tau=q, energy=np.zeros(samples), case=case,
                      robot={"coordinates": "paper"}, status=status)


def test_repr_is_one_short_line_with_size_samples_span_and_status():
    text = repr(trajectory())
    assert text == ("Trajectory('free-fall', 2 segment(s), paper chart, 2001 samples, "
                    "t = 0 to 2 s, status 0: reached the end)")
    assert str(trajectory()) == text


def test_repr_of_a_stopped_run_and_of_no_samples():
    assert "status 1: stopped at the edge of the valid region" in repr(trajectory(status=1))
    empty = repr(trajectory(samples=0, case=None))
    assert empty.startswith("Trajectory(2 segment(s)") and "0 samples, no times" in empty
    assert "\n" not in repr(trajectory(samples=100000)) and len(repr(trajectory())) < 120
