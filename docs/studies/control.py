"""The task-space control examples of docs/control.md, with their figures and numbers:

(a) closed-loop tip tracking of a figure-8 on a tendon-driven robot (the paper's two sections,
    three tendons ending at the tip of each, pretensioned): operational-space control on the
    tip Jacobian (the tip acceleration's PD law through J^+, a posture law in its null space),
    whose generalized force is turned into tensions >= 0 by nonnegative least squares through
    the tendons' map J_t^T, with the plant stepped at 1 ms;
(b) a linear MPC on robot.linearize about the figure's centre (the same robot, tensions as the
    inputs, bounded 0 <= T <= T_MAX), a condensed QP over a 0.136 s horizon solved by OSQP at
    every 1 ms plant step, warm-started, with the measured tip carried along the linear
    prediction; the control step (QP and bookkeeping, not the plant) is timed wall-clock.

The plant is robot.stepper(DT) (the integrator's state kept between the steps).

    python -m ccdyn_studies.control docs/figures [--quick]

writes control_figure8.png, control_mpc.png and control_results.json (the numbers the page
quotes) into the directory, and prints the results. --quick: shorter runs (a smoke test; its
numbers are not the page's). (b) needs OSQP (pip install "ccdyn[control]").
"""
import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy import linalg, optimize

from ccdyn_gen import Robot, Segment, Tendon

DT = 1e-3                          # s, the plant's step and the control period
PRETENSION = 40.0                  # N, every tendon's tension at the operating point
T_MAX = 100.0                      # N, the MPC's upper tension bound
TENDON_ANGLES = np.deg2rad([90.0, 210.0, 330.0])
TENDON_OFFSET = 0.02               # m
PERIOD = 4.0                       # s, one figure-8
RAMP = 0.5                         # s, the reference's speed ramps up from rest over this
MODEL_ERROR = 0.2                  # the mismatched controller's mass and stiffness: 1.2 x


def tendon_robot(backend="c", error=0.0):
    """The paper's two sections (Table 1, horizontal, gravity down) with three tendons ending
    at the tip of each section (six tendons for six coordinates), bending chart. error: a
    model error, every section's mass and bending stiffness scaled by 1 + error (a
    controller's model of the robot, not the robot)."""
    tendons = [Tendon(end_section=s, angle=a, offset=TENDON_OFFSET)
               for s in (0, 1) for a in TENDON_ANGLES]
    paper = Segment.paper()
    section = dataclasses.replace(paper, mass=paper.mass * (1 + error),
                                  bending_stiffness=paper.bending_stiffness * (1 + error))
    return Robot([section] * 2, coordinates="bending", tendons=tendons, backend=backend)


def figure8(t, centre, size):
    """A lemniscate of Gerono in the plane normal to the base tangent (x, y), its speed ramped
    up from rest over RAMP: position, velocity and acceleration at the times t."""
    t = np.asarray(t, float)
    w = 2 * np.pi / PERIOD
    ramp = t < RAMP
    phase = np.where(ramp, w * t * t / (2 * RAMP), w * (t - RAMP / 2))
    dphase = np.where(ramp, w * t / RAMP, w)
    ddphase = np.where(ramp, w / RAMP, 0.0)
    s, c = np.sin(phase), np.cos(phase)
    s2, c2 = np.sin(2 * phase), np.cos(2 * phase)
    a, b = size, size / 2
    zero = np.zeros_like(t)
    p = np.stack([a * s, b * s2, zero], -1) + centre
    dp_dphase = np.stack([a * c, 2 * b * c2, zero], -1)
    d2p_dphase2 = np.stack([-a * s, -4 * b * s2, zero], -1)
    v = dp_dphase * dphase[..., None]
    acc = d2p_dphase2 * (dphase ** 2)[..., None] + dp_dphase * ddphase[..., None]
    return p, v, acc


def operating_point(robot):
    """The robot at rest under the pretension: (q, tensions, tip position)."""
    T0 = np.full(robot.n_actuators, PRETENSION)
    q0 = robot.static_equilibrium(T0)
    return q0, T0, robot.tip_position(q0)


class OperationalSpaceController:
    """The tip's motion in the figure's plane (x, y, normal to the base tangent; the tip's z,
    along the nearly inextensible backbone, is left to the posture law): the acceleration
    a = a_ref + Kd (v_ref - v) + Kp (p_ref - p) + Ki * integral of (p_ref - p) dt of (x, y)
    (Kp = 3 w^2, Kd = 3 w, Ki = w^3: a triple pole at -w, w = 2 pi frequency; the integral
    action takes up the model's errors), through those two rows J of the tip Jacobian. The
    arcs' lengths L follow the posture law qdd_L = Kn (q_nom - q) - Dn qd (held near the
    pretensioned lengths: changing them takes the backbone's axial stiffness); the bending
    coordinates b = (tx, ty) get qdd_b = J_b^+ (a - Jdot qd - J_L qdd_L)
    + N_b (Kn (q_nom - q) - Dn qd)_b (N_b = I - J_b^+ J_b, the bending posture), and the
    tensions T >= 0 whose generalized force -J_t^T T is closest to what that qdd needs,
    ID(q, qd, qdd), by nonnegative least squares."""

    def __init__(self, robot, q_nom, dt=DT, frequency=12.0, posture_frequency=5.0):
        self.robot, self.q_nom = robot, np.asarray(q_nom, float)
        self.tip = float(robot.rest_lengths().sum())
        w = 2 * np.pi * frequency
        self.kp, self.kd, self.ki = 3 * w * w, 3 * w, w ** 3   # a triple pole at -w
        self.dt, self.integral = float(dt), np.zeros(2)
        wn = 2 * np.pi * posture_frequency
        self.kn, self.dn = wn * wn, 2 * wn
        self.lengths = np.arange(2, robot.n_dof, 3)            # L of every arc (bending chart)
        self.bending = np.setdiff1d(np.arange(robot.n_dof), self.lengths)   # (tx, ty)

    def __call__(self, q, qd, p_ref, v_ref, a_ref):
        robot = self.robot
        J = robot.jacobian(q, self.tip)[:2]
        h = 1e-6
        Jdot_qd = (robot.jacobian(q + h * qd, self.tip)[:2] - J) @ qd / h
        p = robot.tip_position(q)[:2]
        error = p_ref[:2] - p
        self.integral += error * self.dt
        a = a_ref[:2] + self.kd * (v_ref[:2] - J @ qd) + self.kp * error + self.ki * self.integral
        posture = self.kn * (self.q_nom - q) - self.dn * qd
        qdd = np.empty(robot.n_dof)
        L, bend = self.lengths, self.bending
        qdd[L] = posture[L]                                   # the lengths: held at q_nom's
        J_b = J[:, bend]
        J_pinv = np.linalg.pinv(J_b)
        null = np.eye(len(bend)) - J_pinv @ J_b
        qdd[bend] = J_pinv @ (a - Jdot_qd - J[:, L] @ qdd[L]) + null @ posture[bend]
        needed = robot.generalized_forces(q, qd, qdd)          # = -J_t^T T
        tensions, _ = optimize.nnls(robot.actuator_jacobian(q).T, -needed)
        return tensions


def run_figure8(robot, duration, size=0.04, model=None):
    """(a): the closed loop over `duration` s; returns the record and the error summary (the
    error in the figure's plane; z_range_mm: how far the tip's z moves along the run).
    model: the controller's robot (default the robot itself; the plant is always `robot`)."""
    q0, T0, centre = operating_point(robot)
    controller = OperationalSpaceController(robot if model is None else model, q0)
    plant = robot.stepper(DT)
    plant.reset(q0, np.zeros(robot.n_dof))
    q, qd = q0, np.zeros(robot.n_dof)
    n = int(round(duration / DT))
    t = np.arange(n + 1) * DT
    p_ref, v_ref, a_ref = figure8(t, centre, size)
    tips, tensions = [robot.tip_position(q)], []
    for k in range(n):
        T = controller(q, qd, p_ref[k], v_ref[k], a_ref[k])
        q, qd = plant.step(T)
        tips.append(robot.tip_position(q))
        tensions.append(T)
    tips = np.array(tips)
    error = np.linalg.norm(tips[:, :2] - p_ref[:, :2], axis=1)      # in the figure's plane
    return dict(t=t, tip=tips, reference=p_ref, error=error, tensions=np.array(tensions),
                rms_mm=float(np.sqrt(np.mean(error ** 2)) * 1e3),
                max_mm=float(error.max() * 1e3),
                z_range_mm=float(np.ptp(tips[:, 2]) * 1e3), min_tension=float(np.min(tensions)),
                max_tension=float(np.max(tensions)), size=size, duration=duration)


def _import_osqp():
    try:
        import osqp
    except ImportError:
        raise ImportError("the MPC example needs OSQP: pip install \"ccdyn[control]\" "
                          "(or pip install osqp)") from None
    return osqp


def discretize(A, B, h):
    """The zero-order-hold discretization of x' = A x + B u over h (exact, by expm)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * h, B * h
    E = linalg.expm(M)
    return E[:n, :n], E[:n, n:]


class LinearMPC:
    """A condensed linear MPC on x' = A dx + B du about (q0, 0, T0): prediction steps h_0 = DT
    (the control period) then horizon - 1 steps of `step`, each the exact zero-order hold;
    the input held over `blocks` of prediction steps (move blocking: len(blocks) x n_t
    variables); cost sum w_tip ||p_k - r_k||^2 + w_state ||dx_k||^2 + w_input ||du_k||^2 over
    the horizon, 0 <= T <= T_MAX; p_k the tip's (x, y), the figure's plane, predicted as
    p_meas + C (x_k - x_meas) (C those rows of the tip Jacobian at q0: the measured nonlinear
    tip carried along the linear prediction). One OSQP problem, set up once; each control step
    updates only its linear term and solves warm-started from the previous solution."""

    def __init__(self, robot, q0, T0, horizon=10, step=0.015, blocks=(1, 1, 2, 6), w_tip=1e6,
                 w_state=10.0, w_input=1e-4):
        osqp = _import_osqp()
        from scipy import sparse
        if sum(blocks) != horizon:
            raise ValueError(f"blocks: the input blocks must cover the horizon ({horizon} "
                             f"steps); got {blocks}, {sum(blocks)} steps")
        n, m = 2 * robot.n_dof, robot.n_actuators
        self.n, self.m, self.N = n, m, horizon
        self.x0 = np.r_[q0, np.zeros(robot.n_dof)]
        self.T0 = np.asarray(T0, float)
        A, B = robot.linearize(q0, np.zeros(robot.n_dof), T0)
        steps = [DT] + [step] * (horizon - 1)
        self.times = np.cumsum(steps)                       # the prediction's times ahead
        Phi = np.zeros((horizon, n, n))                     # x_k = Phi_k x_0 + Gamma_k U
        Gamma = np.zeros((horizon, n, horizon * m))
        x_phi, x_gamma = np.eye(n), np.zeros((n, horizon * m))
        for k, h in enumerate(steps):
            Ad, Bd = discretize(A, B, h)
            x_phi = Ad @ x_phi
            x_gamma = Ad @ x_gamma
            x_gamma[:, k * m:(k + 1) * m] += Bd
            Phi[k], Gamma[k] = x_phi, x_gamma
        # move blocking: the input is one value over each block of prediction steps
        hold = np.kron(np.repeat(np.eye(len(blocks)), blocks, axis=0), np.eye(m))
        Gamma = Gamma @ hold
        self.n_var = len(blocks) * m
        C = np.zeros((2, n))                                   # the tip's (x, y)
        C[:, :robot.n_dof] = robot.jacobian(q0, float(robot.rest_lengths().sum()))[:2]
        Y_phi = np.einsum("in,knj->kij", C, Phi).reshape(horizon * 2, n)    # stacked
        Y_gamma = np.einsum("in,knj->kij", C, Gamma).reshape(horizon * 2, self.n_var)
        X_phi, X_gamma = Phi.reshape(horizon * n, n), Gamma.reshape(horizon * n, self.n_var)
        P = (w_tip * Y_gamma.T @ Y_gamma + w_state * X_gamma.T @ X_gamma
             + w_input * hold.T @ hold)
        # the QP's linear term at a control step, w_state X_gamma' X_phi dx + w_tip Y_gamma'
        # (the predicted tip's offset from the reference: p_meas + (Y_phi - C) dx - r, stacked),
        # as one matrix on z = [dx, p_meas (x, y), r (x, y) stacked]
        F_y = w_tip * Y_gamma.T
        self.linear_term = np.hstack([w_state * X_gamma.T @ X_phi
                                      + F_y @ (Y_phi - np.tile(C, (horizon, 1))),
                                      F_y @ np.tile(np.eye(2), (horizon, 1)), -F_y])
        lower = np.tile(-self.T0, len(blocks))
        upper = np.tile(T_MAX - self.T0, len(blocks))
        self.solver = osqp.OSQP()
        self.solver.setup(sparse.csc_matrix(np.triu(P)), np.zeros(self.n_var),
                          sparse.identity(self.n_var, format="csc"), lower, upper,
                          warm_starting=True, verbose=False, polishing=False,
                          eps_abs=1e-4, eps_rel=1e-4, check_termination=5,
                          max_iter=400)
        self.status = []

    def __call__(self, x, p_meas, r):
        """The tensions at the measured state x = [q, qd], tip p_meas, for the reference r
        (horizon, 3) at self.times ahead."""
        z = np.concatenate([x - self.x0, p_meas[:2], r[:, :2].ravel()])
        self.solver.update(q=self.linear_term @ z)
        result = self.solver.solve(raise_error=False)
        self.status.append(result.info.status_val)
        # OSQP meets the bounds to its tolerance (1e-4): clipped onto them exactly
        return np.clip(self.T0 + result.x[:self.m], 0.0, T_MAX)


def run_mpc(robot, duration, size=0.02, **mpc_options):
    """(b): the MPC's closed loop over `duration` s; returns the record, the error summary and
    the control step's wall-clock times. mpc_options: LinearMPC's."""
    q0, T0, centre = operating_point(robot)
    mpc = LinearMPC(robot, q0, T0, **mpc_options)
    plant = robot.stepper(DT)
    plant.reset(q0, np.zeros(robot.n_dof))
    q, qd = q0, np.zeros(robot.n_dof)
    n = int(round(duration / DT))
    t = np.arange(n + 1) * DT
    ahead = np.rint(mpc.times / DT).astype(int)              # the prediction's times, in steps
    p_ref = figure8(np.arange(n + ahead[-1] + 1) * DT, centre, size)[0]
    tips, tensions, control_time = [robot.tip_position(q)], [], []
    for k in range(n):
        start = time.perf_counter()
        p_meas = robot.tip_position(q)
        r = p_ref[k + ahead]
        T = mpc(np.r_[q, qd], p_meas, r)
        control_time.append(time.perf_counter() - start)
        q, qd = plant.step(T)
        tips.append(robot.tip_position(q))
        tensions.append(T)
    tips, control_time = np.array(tips), np.array(control_time)
    p_ref = p_ref[:n + 1]
    error = np.linalg.norm(tips[:, :2] - p_ref[:, :2], axis=1)      # in the figure's plane
    solved = sum(1 for s in mpc.status if s == 1)
    return dict(t=t, tip=tips, reference=p_ref, error=error, tensions=np.array(tensions),
                control_time=control_time,
                rms_mm=float(np.sqrt(np.mean(error ** 2)) * 1e3),
                max_mm=float(error.max() * 1e3),
                z_range_mm=float(np.ptp(tips[:, 2]) * 1e3),
                median_control_ms=float(np.median(control_time) * 1e3),
                worst_control_ms=float(control_time.max() * 1e3),
                p99_control_ms=float(np.percentile(control_time, 99) * 1e3),
                solved_fraction=solved / len(mpc.status),
                min_tension=float(np.min(tensions)), max_tension=float(np.max(tensions)),
                size=size, duration=duration, horizon=mpc.N, variables=mpc.n_var,
                horizon_s=float(mpc.times[-1]))


def tracking_figure(record, path, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4.2))
    ref, tip = record["reference"] * 1e3, record["tip"] * 1e3
    ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1, label="reference")
    ax.plot(tip[:, 0], tip[:, 1], "C0", lw=1.5, label="tip")
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm, up)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    bx.plot(record["t"], record["error"] * 1e3, "C3")
    bx.set_xlabel("t (s)")
    bx.set_ylabel("tip error (mm)")
    bx.set_title(f"error: RMS {record['rms_mm']:.2f} mm, max {record['max_mm']:.2f} mm")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def mpc_timing_figure(record, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 3.4))
    ms = record["control_time"] * 1e3
    ax.hist(ms, bins=60, color="C2")
    ax.axvline(1.0, color="k", ls="--", lw=1, label="1 ms (1 kHz)")
    ax.set_xlabel("control step, wall-clock (ms)")
    ax.set_ylabel("steps")
    ax.set_title(f"MPC step: median {record['median_control_ms']:.3f} ms, "
                 f"worst {record['worst_control_ms']:.2f} ms")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary(record):
    return {k: v for k, v in record.items() if not isinstance(v, np.ndarray)}


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m ccdyn_studies.control",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("out", nargs="?", default="docs/figures")
    parser.add_argument("--quick", action="store_true",
                        help="shorter runs (a smoke test; not the page's numbers)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    robot = tendon_robot()
    duration = 1.5 if args.quick else RAMP + PERIOD
    start = time.perf_counter()
    eight = run_figure8(robot, duration)
    eight["wall_s"] = time.perf_counter() - start
    tracking_figure(eight, out / "control_figure8.png",
                    "figure-8, operational-space control")
    start = time.perf_counter()
    mismatched = run_figure8(robot, duration, model=tendon_robot(error=MODEL_ERROR))
    mismatched["wall_s"] = time.perf_counter() - start
    mismatched["model_error"] = MODEL_ERROR
    start = time.perf_counter()
    mpc = run_mpc(robot, 1.0 if args.quick else RAMP + PERIOD)
    mpc["wall_s"] = time.perf_counter() - start
    tracking_figure(mpc, out / "control_mpc.png", "figure-8, linear MPC (OSQP)")
    mpc_timing_figure(mpc, out / "control_mpc_timing.png")
    results = dict(quick=args.quick, dt=DT, figure8=summary(eight),
                   figure8_model_error=summary(mismatched), mpc=summary(mpc))
    text = json.dumps(results, indent=1)
    (out / "control_results.json").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
