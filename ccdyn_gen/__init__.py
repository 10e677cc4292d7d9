"""ccdyn_gen: the thin runtime of ccdyn (no SymPy; the kernels are generated ahead of time).

    from ccdyn_gen import Robot, Segment
    robot = Robot.paper(backend="c")
    robot.inverse_dynamics(q, qd, qdd)
"""
from .core.conditioning import IllConditionedWarning, SingularityWarning
from .model.robot import Robot, curvature
from .model.segment import Segment
from .model.tendons import Tendon
from .model.statics import StaticsError
from .model.inverse_kinematics import InverseKinematicsResult, UnreachableTargetError
from .core.charts import to_bending, to_paper
from .model.latex import latex, latex_names

__all__ = ["Robot", "Segment", "Tendon", "StaticsError", "UnreachableTargetError",
           "InverseKinematicsResult", "SingularityWarning",
           "IllConditionedWarning", "curvature", "to_bending", "to_paper", "latex", "latex_names",
           "paper_case", "Trajectory", "simulate", "identify", "Identification"]


def __getattr__(name):  # simulation pulls in SciPy: load it only when asked for
    if name in ("paper_case", "Trajectory", "PAPER_CASES", "simulate"):
        from .simulation import simulate
        return getattr(simulate, name)
    if name in ("identify", "Identification"):   # identification pulls in SciPy too
        from . import identification
        return getattr(identification, name)
    raise AttributeError(f"module 'ccdyn_gen' has no attribute {name!r}")
