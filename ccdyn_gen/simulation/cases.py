"""The paper's three simulation cases (docs/model.md, "The paper's cases").

    from ccdyn_gen import paper_case
    robot, q0, qd0, tau = paper_case("out-of-plane")
"""
import math

import numpy as np

from ..model.robot import Robot

PAPER_KAPPA = 0.13
PAPER_DURATION = 2.0
PAPER_CASES = {
    "free-fall": dict(phi=-math.pi / 2, tau=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                      frame_interval=0.05,
                      description="zero actuation, released at rest (paper Figs. 4, 5)"),
    "in-plane": dict(phi=math.pi / 2, tau=[-180.0, 0.0, 0.0, -60.0, 0.0, 0.0],
                     frame_interval=0.067,
                     description="in-plane bending, tau_act,ip of Eq. 42 (paper Fig. 6)"),
    "out-of-plane": dict(phi=-math.pi / 2, tau=[0.0, -60.0, 60.0, 0.0, 60.0, -60.0],
                         frame_interval=0.067,
                         description="out-of-plane bending, tau_act,op of Eq. 43 "
                                     "(paper Figs. 6, 7)"),
    "straight-sag": dict(phi=0.0, kappa=0.0, tau=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                         frame_interval=0.05, coordinates="bending",
                         description="released straight (horizontal) at rest, sags under "
                                     "gravity; bending chart (not in the paper)"),
}


def paper_case(name, **robot_options):
    """(robot, q0, qd0, tau_act) of one of the paper's cases: "free-fall", "in-plane",
    "out-of-plane" (docs/model.md, The paper's cases). Both segments start at rest with kappa = 0.13 1/m at
    their rest length (theta_i = 0.13 L0, r_i = 1/0.13). robot_options go to Robot.paper
    (backend, mass_model, gravity, coordinates, damping_model, arcs, ...). "straight-sag"
    (released straight at rest, zero actuation) needs the bending chart and uses it."""
    if name not in PAPER_CASES:
        raise ValueError(f"unknown case {name!r}; choose one of {sorted(PAPER_CASES)}")
    case = PAPER_CASES[name]
    if "coordinates" in case:
        if robot_options.get("coordinates", case["coordinates"]) != case["coordinates"]:
            raise ValueError(f"case {name!r} needs coordinates={case['coordinates']!r}")
        robot_options = {**robot_options, "coordinates": case["coordinates"]}
    robot = Robot.paper(**robot_options)
    if len(robot.sections) != 2:
        raise ValueError("the paper's cases are for two sections")
    kappa = case.get("kappa", PAPER_KAPPA)
    q0 = robot.state_from_curvature([kappa] * 2, [case["phi"]] * 2)
    return robot, q0, np.zeros(robot.n_dof), np.array(case["tau"], dtype=float)
