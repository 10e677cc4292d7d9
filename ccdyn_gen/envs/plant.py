"""The plant the environments drive: the paper's robot with its actuators as tendons, and
the fixed-rate stepper that advances it (``robot.stepper`` when the runtime has it, else a
stand-in over ``robot.simulate`` with the same interface)."""
import numpy as np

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
    """``robot.stepper(dt, batch=batch)``, or the stand-in when the runtime has none."""
    if hasattr(robot, "stepper"):
        return robot.stepper(dt, batch=batch)
    return SimulateStepper(robot, dt, batch)


class SimulateStepper:
    """A stand-in for ``robot.stepper(dt, batch=B)``: each step is a ``robot.simulate`` call
    of duration dt with the actuation held (a batch of B states in one call), so the
    integrator restarts every step. Same interface: reset(q, qd), step(actuation) -> (q, qd),
    status (0 when the last step reached dt, per robot in a batch)."""

    def __init__(self, robot, dt, batch=None):
        self.robot, self.dt, self.batch = robot, float(dt), batch
        self.q = self.qd = None
        self.status = None

    def reset(self, q, qd):
        shape = (self.robot.n_dof,) if self.batch is None else (self.batch, self.robot.n_dof)
        self.q = np.array(np.broadcast_to(np.asarray(q, float), shape))
        self.qd = np.array(np.broadcast_to(np.asarray(qd, float), shape))
        self.status = 0 if self.batch is None else np.zeros(self.batch, int)

    def step(self, actuation):
        if self.q is None:
            raise RuntimeError("step: call reset(q, qd) first")
        runs = self.robot.simulate(self.q, self.qd, self.dt, actuation=actuation,
                                   t_eval=[0.0, self.dt], progress=False)
        if self.batch is None:
            runs = [runs]
        status = np.array([r.status for r in runs])
        q = np.stack([r.q[-1] for r in runs])
        qd = np.stack([r.qd[-1] for r in runs])
        if self.batch is None:
            self.q, self.qd, self.status = q[0], qd[0], int(status[0])
        else:
            self.q, self.qd, self.status = q, qd, status
        return self.q.copy(), self.qd.copy()
