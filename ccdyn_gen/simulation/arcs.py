"""Robots whose sections have several arcs, or that have tendons, are integrated as their
chain of arcs (one plain segment per arc), each arc driven by its per-arc actuator forces
(its section's, or -C T of the tendon tensions T; Robot.forward_dynamics). Shared by
simulate and the executors' chunks."""


def arc_chain(robot):
    """The chain of arcs of a robot whose sections have several arcs or that has tendons,
    built once per robot (so that its compiled library handle and its stiffness analysis are
    kept between runs)."""
    chain = getattr(robot, "_arc_chain", None)
    if chain is None:
        chain = robot.with_options(segments=robot.segments, arcs=1, tendons=None)
        try:
            robot._arc_chain = chain
            chain._arcs_per_section = tuple(robot.arcs)   # for stiffness()
        except AttributeError:
            pass
    return chain


def per_arc(robot, actuation):
    """Per-section actuation (3S,), (B, 3S) or f(t, q, qd) -> (3S,) as the arcs see it."""
    if actuation is None:
        return None
    if callable(actuation):
        return lambda t, q, qd: robot._actuation(actuation(t, q, qd))
    return robot._actuation(actuation)
