"""Output error: simulate and match the recorded q, by Levenberg-Marquardt over the
parameters and the initial state (docs/identification.md, "Method").

The unknowns are theta (scaled by its start), q0 and, unless given, qd0. Each iteration runs
one simulation (the compiled loop, tight tolerances) on a grid of at most MAX_GRID_STEP
between samples, and integrates the forward sensitivity equations along it,

    d/dt [dx/dx0, dx/dtheta] = A(t) [dx/dx0, dx/dtheta] + [0, F(t)],   x = [q, qd],

with A = Robot.linearize (the analytic derivatives; a callable actuation that depends on the
state adds B dtau/dx by finite differences) and the parameter forcing F_j = [0; -H^-1 Y_j],
Y_j the regressor column (the forces are affine in theta). The sensitivities are integrated
with the trapezoidal rule (A-stable: the axial modes are far faster than the sampling). They
are a second-order approximation of the exact derivatives of the simulated q: they set the
step, not the answer, which is where the simulated q matches the data.
"""
import warnings

import numpy as np

from .parameters import POSITIVE, with_values

#: the sensitivity grid's largest step (s); samples further apart are subdivided
MAX_GRID_STEP = 5e-4
#: the simulations' tolerances (tighter than simulate's defaults: the fit differentiates them)
SIMULATION_TOLERANCES = dict(rtol=1e-8, atol=1e-10)
MAX_ITERATIONS = 30
#: converged when a step changes no parameter by more than TOLERANCE (relative to its start)
#: or lowers the cost (the weighted sum of squares) by less than GAIN_TOLERANCE of it: the
#: poorly observed directions of the initial state (a fast, overdamped mode's velocity) can
#: otherwise creep on for many iterations without moving the parameters
TOLERANCE = 1e-6
GAIN_TOLERANCE = 1e-5
#: Levenberg-Marquardt: rejected steps (each a simulation) before an iteration gives up
MAX_REJECTIONS = 8


def unwrap_phi(q, reference=None):
    """Paper chart: the bending-plane angles phi_i made continuous in time (simulate and
    measurements may return them modulo 2 pi), on the branch of `reference` at the start."""
    q = np.array(q, float)
    phi = np.unwrap(q[:, 2::3], axis=0)
    if reference is not None:
        phi += 2 * np.pi * np.round((np.asarray(reference)[2::3] - phi[0]) / (2 * np.pi))
    q[:, 2::3] = phi
    return q


class Simulator:
    """Runs the robot from (q0, qd0) over the data's time span on the fine grid, and gives the
    sensitivities there."""

    def __init__(self, t, actuation, wrench, feedback, simulate_options):
        self.t0 = float(t[0])
        dt = float(t[1] - t[0])
        self.sub = max(int(np.ceil(dt / MAX_GRID_STEP - 1e-9)), 1)
        self.h = dt / self.sub
        self.grid = np.arange((len(t) - 1) * self.sub + 1) * self.h
        self.actuation = actuation        # Actuation (identification/__init__.py)
        self.wrench = wrench
        self.feedback = feedback
        self.options = {**SIMULATION_TOLERANCES, **(simulate_options or {})}

    def run(self, robot, q0, qd0):
        """(q, qd) on the grid, or None if the run failed or stopped early."""
        from ..simulation.simulate import simulate
        from ..simulation.results import SimulationStopped
        with warnings.catch_warnings():
            warnings.simplefilter("error", SimulationStopped)
            try:
                traj = simulate(robot, q0, qd0, self.grid[-1], t_eval=self.grid,
                                actuation=self.actuation.for_simulate(self.t0),
                                tip_wrench=self.wrench.for_simulate(self.t0),
                                progress=False, **self.options)
            except (SimulationStopped, ValueError, np.linalg.LinAlgError, FloatingPointError):
                return None
        if traj.status != 0 or len(traj.t) != len(self.grid) or not np.isfinite(traj.q).all():
            return None
        q = traj.q
        if robot.coordinates == "paper":   # phi continuous, on the branch of q0's
            q = unwrap_phi(q, q0)
        return q, traj.qd

    def sensitivities(self, robot, regressor, q, qd, scales, fit_qd0):
        """dq/du at the samples, (K, 3N, P + 3N [+ 3N]) for u = [theta / scales, q0, qd0]."""
        n = robot.n_dof
        t = self.grid + self.t0
        tau = self.actuation(t, q, qd)
        w = self.wrench(t, q, qd)
        A, B = robot.linearize(q, qd, tau, tip_wrench=w)
        if self.feedback:
            A = A + B @ self.actuation.state_derivative(t, q, qd)
        qdd = robot.forward_dynamics(q, qd, tau, tip_wrench=w)
        Y, _ = regressor.columns(q, qd, qdd, tip_wrench=w)
        H = robot.mass_matrix(q)
        P = Y.shape[-1]
        F = np.zeros((len(t), 2 * n, P))
        F[:, n:, :] = -np.linalg.solve(H, Y) * scales
        eye = np.eye(2 * n)
        half = 0.5 * self.h
        left = eye - half * A[1:]
        step = np.linalg.solve(left, eye + half * A[:-1])
        force = np.linalg.solve(left, half * (F[1:] + F[:-1]))
        Z = np.zeros((2 * n, 2 * n + P))
        Z[:, :2 * n] = eye
        out = np.empty((len(self.grid) // self.sub + 1, n, 2 * n + P))
        out[0] = Z[:n]
        for k in range(len(step)):
            Z = step[k] @ Z
            Z[:, 2 * n:] += force[k]
            if (k + 1) % self.sub == 0:
                out[(k + 1) // self.sub] = Z[:n]
        # columns: theta, q0, qd0
        cols = [out[..., 2 * n:], out[..., :n]] + ([out[..., n:2 * n]] if fit_qd0 else [])
        return np.concatenate(cols, axis=-1)


def fit(robot, params, start, regressor, t, q_data, weights, q0, qd0, fit_qd0, simulator,
        max_iterations=MAX_ITERATIONS, tol=TOLERANCE, log=None, check=None, bar=None):
    """Levenberg-Marquardt on the weighted output error. Returns a dict: values, std, q0,
    qd0, residual (rms per coordinate, in q's units), iterations, jacobian, history, and
    at_limit (True when it stopped at max_iterations still improving). bar: a Progress that
    shows each iteration, its residual and the time elapsed (None: nothing)."""
    P, n = len(params), robot.n_dof
    scales = np.where(np.asarray(start) > 0, start, regressor.steps)
    x = np.concatenate([np.asarray(start) / scales, q0] + ([qd0] if fit_qd0 else []))
    positive = np.array([p.name in POSITIVE for p in params])

    def unpack(x):
        theta = x[:P] * scales
        return theta, x[P:P + n], (x[P + n:] if fit_qd0 else qd0)

    def evaluate(x):
        theta, q0_, qd0_ = unpack(x)
        if np.any(theta < 0) or np.any(theta[positive] <= 0):
            return None
        try:
            rob = with_values(robot, params, theta)
        except ValueError:
            return None
        run = simulator.run(rob, q0_, qd0_)
        if run is None:
            return None
        qg, qdg = run
        r = ((qg[::simulator.sub] - q_data) * weights).ravel()
        return dict(robot=rob, q=qg, qd=qdg, r=r, cost=float(r @ r))

    current = evaluate(x)
    if current is None:
        raise ValueError("identify: the simulation from the start values failed (the start "
                         "values or the initial state are outside the model's valid region)")
    lam = 1e-3
    history = [current["cost"]]
    iterations = 0
    J = None
    at_limit = False

    def show(done, force=True):
        if bar is not None:
            rms = np.sqrt(current["cost"] / max(len(current["r"]), 1))
            bar.update_count(done, max_iterations, "output-error iterations",
                             f", residual {rms:.4g} (weighted rms)", force=force)

    show(0)
    for iterations in range(1, max_iterations + 1):
        S = simulator.sensitivities(current["robot"], regressor, current["q"], current["qd"],
                                    scales, fit_qd0)
        J = (S * weights[None, :, None]).reshape(-1, S.shape[-1])
        if iterations == 1 and check is not None:
            check(J[:, :P], J[:, P:])
        g = J.T @ current["r"]
        N = J.T @ J
        d = np.sqrt(np.maximum(np.diag(N), 1e-300))
        Ns = N / np.outer(d, d)
        gs = g / d
        accepted = converged = False
        for _ in range(MAX_REJECTIONS):
            try:
                step = -np.linalg.solve(Ns + lam * np.eye(len(d)), gs) / d
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            predicted = -(2.0 * g @ step + step @ N @ step)   # the Gauss-Newton model's gain
            if predicted <= GAIN_TOLERANCE * current["cost"] or np.max(np.abs(step[:P])) < tol:
                converged = True   # nothing left to gain: do not spend a simulation on it
                break
            trial = evaluate(x + step)
            if trial is not None and trial["cost"] <= current["cost"]:
                accepted = True
                break
            lam *= 10
        if converged or not accepted:
            break
        gain = current["cost"] - trial["cost"]
        x = x + step
        current = trial
        history.append(current["cost"])
        lam = max(lam / 10, 1e-9)
        show(iterations)
        if log:
            log(f"  output error iteration {iterations}: cost {current['cost']:.6g}, "
                f"step {np.max(np.abs(step[:P])):.3g} (relative in theta)")
        if np.max(np.abs(step[:P])) < tol or gain <= GAIN_TOLERANCE * current["cost"]:
            break
    else:
        at_limit = max_iterations > 0   # every iteration still improved: not converged
    # standard errors at the solution
    S = simulator.sensitivities(current["robot"], regressor, current["q"], current["qd"],
                                scales, fit_qd0)
    J = (S * weights[None, :, None]).reshape(-1, S.shape[-1])
    r = current["r"]
    dof = max(J.shape[0] - J.shape[1], 1)
    s2 = float(r @ r) / dof
    cov = s2 * np.linalg.pinv(J.T @ J)
    theta, q0_, qd0_ = unpack(x)
    res = (current["q"][::simulator.sub] - q_data)
    return dict(values=theta, std=np.sqrt(np.diag(cov)[:P]) * scales, q0=q0_, qd0=qd0_,
                residual=np.sqrt(np.mean(res ** 2, axis=0)), iterations=iterations,
                history=history, at_limit=at_limit, robot=current["robot"],
                q_fit=current["q"][::simulator.sub])
