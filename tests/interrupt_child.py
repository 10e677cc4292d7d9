"""The child process of tests/test_interrupts.py: `python interrupt_child.py CASE`.

Prints "ready" when the run of CASE is about to start, "interrupted T" (T = time.monotonic()
when KeyboardInterrupt reached it), then "after STATUS SAMPLES" of a short simulate run in
the same process afterwards. Not a test module (no test_ prefix)."""
import dataclasses
import sys
import time

import numpy as np

from ccdyn_gen import Robot, Segment, identify, paper_case


def main(case):
    robot, q0, qd0, tau = paper_case("free-fall")
    robot.simulate(q0, qd0, 0.01, progress=False)   # load the compiled loop first
    run = None
    if case == "long":
        def run():
            robot.simulate(q0, qd0, 1e6, t_eval=[0.0, 1e6], progress=False)
    elif case == "stiff":
        stiff = Robot([dataclasses.replace(Segment.paper(), youngs_modulus=1e30)] * 2)

        def run():
            stiff.simulate(q0, qd0, 1e-3, progress=False)
    elif case == "esdirk":
        arcs = Robot([Segment.paper()] * 2, coordinates="bending", arcs=4)
        straight = arcs.state_from_curvature(0.13, -np.pi / 2)

        def run():   # max_step: no long steps once the motion has settled
            arcs.simulate(straight, None, 1e5, t_eval=[0.0, 1e5], max_step=1e-3,
                          progress=False)
    elif case == "batch":
        q0s = q0 * (1 + 0.01 * np.arange(4))[:, None]

        def run():
            robot.simulate(q0s, None, 1e6, t_eval=[0.0, 1e6], threads=2, progress=False)
    elif case == "solve_ivp":
        def run():
            robot.simulate(q0, qd0, 1e6, t_eval=[0.0, 1e6], integrator="solve_ivp",
                           progress=False)
    elif case == "identify":
        # identify's first call imports SciPy's signal and optimize (179 modules: 1.3 s
        # here, 2.2 s beside two CPU-bound processes); a SIGINT that lands in an import raises KeyboardInterrupt
        # inside an exec() of a string (dataclasses, scipy.stats), and CPython (3.11) then
        # exits by SIGINT at the end although the exception was caught (its
        # _Py_UnhandledKeyboardInterrupt; tests/test_interrupts.py): import them first, so the
        # signal lands in the run this case is about
        import scipy.optimize  # noqa: F401
        import scipy.signal  # noqa: F401
        t = np.linspace(0.0, 1.0, 1001)
        motion = robot.simulate(q0, qd0, 1.0, t_eval=t, progress=False)
        start = robot.with_options(segments=[dataclasses.replace(
            s, bending_stiffness=0.5 * s.bending_stiffness, damping=2 * s.damping)
            for s in robot.segments])

        def run():
            identify(start, t, motion.q, max_iterations=10 ** 6,
                     simulate_options=dict(rtol=1e-12, atol=1e-14))
    print("ready", flush=True)
    try:
        run()
    except KeyboardInterrupt:
        print("interrupted", time.monotonic(), flush=True)
    else:
        print("finished", flush=True)
    after = robot.simulate(q0, qd0, 0.05, progress=False)
    print("after", after.status, len(after.t), flush=True)


if __name__ == "__main__":
    main(sys.argv[1])
