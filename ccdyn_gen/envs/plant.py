"""The plant the environments drive: the paper's robot with its actuators as tendons, and
the fixed-rate stepper that advances it (``robot.stepper``)."""
from ..model.robot import Robot
from ..model.segment import Segment
from ..model.tendons import Tendon

#: The environments' control period (s).
DEFAULT_DT = 0.01
#: The largest tension of a tendon (N): the action 1 pulls with it, -1 leaves it slack.
DEFAULT_MAX_TENSION = 30.0


def tendon_robot():
    """The paper's robot (Table 1, two sections) in the bending chart (tx, ty, L), each
    section driven by its three paper actuators as tendons (offset R, angles 90, 210 and 330
    degrees, from the section's base to its tip): six tensions T >= 0."""
    segment = Segment.paper()
    tendons = [t for section in (0, 1) for t in Tendon.paper_actuators(section, segment.radius)]
    return Robot([segment] * 2, coordinates="bending", tendons=tendons)


def make_stepper(robot, dt, batch=None):
    """The fixed-rate stepper of the environments: ``robot.stepper(dt, batch=batch)`` with
    simulate's method and tolerances for this robot (ccdyn_gen/simulation/stepper.py)."""
    return robot.stepper(dt, batch=batch)
