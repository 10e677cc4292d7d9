"""The plant the environments drive: the paper's robot with its actuators as tendons, and
the fixed-rate stepper that advances it (``robot.stepper``).

Two choices make it cheap to step under a policy's jumps of the tensions (docs/control.md,
Gymnasium): the damping and the tolerances. The paper's dissipation damps the size of the
curvature only, so the turning of the bending plane and the extension are undamped: the
backbone's axial modes (116 and 404 Hz, EA = 49.8 kN) ring for ever after every jump of the
tensions, and near straight (where the environments start, the robot sagging under gravity
with slack tendons) the paper model's damping force turns within a tiny time
(docs/charts.md, "Which damping model"). The plant therefore has Kelvin-Voigt bending damping
in every direction (``damping_model="isotropic"``, the same c) and an axial damper
(AXIAL_DAMPING, the damping ratio 0.05 of the lowest axial mode, docs/model.md, "Axial
damping"), as a real material has; and it is stepped by the L-stable ESDIRK at the
tolerances of STEPPER_OPTIONS, which keep the tip within a fraction of a millimetre of a
tight integration (0.13 mm RMS, 0.35 mm at most over 2 s of random tensions, against the
task's 5 mm) at about one integrator step per 10 ms step.
"""
import numpy as np

from ..model.robot import Robot
from ..model.segment import Segment
from ..model.tendons import Tendon

#: The environments' control period (s).
DEFAULT_DT = 0.01
#: The largest tension of a tendon (N): the action 1 pulls with it, -1 leaves it slack.
DEFAULT_MAX_TENSION = 30.0
#: The sections' axial damping c_a (N s): c_a = 2 zeta EA / omega_1 with zeta = 0.05 and the
#: lowest axial mode omega_1 = 727 rad/s of the paper's robot (docs/model.md, Axial damping).
AXIAL_DAMPING = 7.0
#: The stepper's method and tolerances: the ESDIRK with Newton by blocks, rtol 1e-3, atol
#: 1e-6 on the coordinates (rad, m) and 1e-2 on the rates (rad/s, m/s).
STEPPER_OPTIONS = dict(method="esdirk3", rtol=1e-3, atol=np.repeat([1e-6, 1e-2], 6),
                       linear_solver="block")


def tendon_robot():
    """The paper's robot (Table 1, two sections) in the bending chart (tx, ty, L), each
    section driven by its three paper actuators as tendons (offset R, angles 90, 210 and 330
    degrees, from the section's base to its tip): six tensions T >= 0. Kelvin-Voigt bending
    damping in every direction (damping_model="isotropic", Table 1's c) and the axial damping
    AXIAL_DAMPING (see the module's docstring)."""
    segment = Segment.paper(axial_damping=AXIAL_DAMPING)
    tendons = [t for section in (0, 1) for t in Tendon.paper_actuators(section, segment.radius)]
    return Robot([segment] * 2, coordinates="bending", tendons=tendons,
                 damping_model="isotropic")


def make_stepper(robot, dt, batch=None):
    """The fixed-rate stepper of the environments: ``robot.stepper(dt, batch=batch,
    **STEPPER_OPTIONS)``, a batch on as many threads as CPUs (ccdyn_gen/simulation/stepper.py)."""
    return robot.stepper(dt, batch=batch, **STEPPER_OPTIONS)
