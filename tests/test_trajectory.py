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


def test_robot_description_lists_the_segments_fields_without_asdict(monkeypatch):
    """A trajectory's robot description holds each segment's fields as dataclasses.asdict
    gives them, built without asdict's recursion and deep copies (a per-run cost of the
    simulations of many arcs)."""
    import dataclasses
    from ccdyn_gen import Robot, Segment
    from ccdyn_gen.files import description
    robot = Robot([Segment.paper(damping=0.01, axial_damping=0.002), Segment.paper()], arcs=3,
                  backend="numpy")
    want = [dataclasses.asdict(seg) for seg in robot.segments]

    def refused(*args, **kwargs):
        raise AssertionError("dataclasses.asdict called")
    monkeypatch.setattr(dataclasses, "asdict", refused)
    got = description.robot_description(robot)["segments"]
    assert got == want and all(type(v) is float for d in got for v in d.values())
    assert [list(d) for d in got] == [list(d) for d in want]
    assert description.robot_from_description(
        description.robot_description(robot)).segments == robot.segments
