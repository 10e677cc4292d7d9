"""The LQR example of the docs: robot.linearize() -> scipy's continuous-time
algebraic Riccati equation -> a state feedback that holds the paper's robot at a bent pose;
the closed loop, simulated over robot.forward_dynamics from a perturbed state (LSODA with the
analytic Jacobian of the closed loop), converges; the open loop is hardly damped."""
import numpy as np

EXAMPLE = '''
import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are
from ccdyn_gen import Robot

robot = Robot.paper(coordinates="bending")          # Table 1, two segments, u = (tx, ty, L)
n = robot.n_dof
q_star = robot.state_from_curvature(kappa=[2.0, 3.0], phi=[np.pi / 2, np.pi / 4])  # bent pose
zero = np.zeros(n)
tau_star = robot.inverse_dynamics(q_star, zero, zero)   # the actuator forces that hold it
A, B = robot.linearize(q_star, zero, tau_star)        # x' = f(x, u) near x* = [q*, 0], u* = tau*
Q = np.diag(np.r_[np.full(n, 1e3), np.ones(n)])       # weights on [q - q*, qd] and on u - u*
R = 1e-4 * np.eye(n)
K = np.linalg.solve(R, B.T @ solve_continuous_are(A, B, Q, R))   # u = tau* - K (x - x*)
x_star = np.r_[q_star, zero]

def control(x):
    return tau_star - K @ (x - x_star)

def closed_loop(t, x):
    return np.r_[x[n:], robot.forward_dynamics(x[:n], x[n:], control(x))]

def closed_loop_jacobian(t, x):   # analytic: d/dx f(x, u(x)) = A(x) - B(x) K
    A_x, B_x = robot.linearize(x[:n], x[n:], control(x))
    return A_x - B_x @ K

x0 = x_star + np.r_[0.05, -0.05, 0.01, 0.1, 0.05, -0.01, zero]   # perturbed pose, at rest
sol = solve_ivp(closed_loop, (0.0, 2.0), x0, method="LSODA", jac=closed_loop_jacobian,
                rtol=1e-6, atol=1e-9)
print("closed-loop poles: max real part", np.linalg.eigvals(A - B @ K).real.max())
print("|x - x*| at t = 0, 2 s:", np.abs(x0 - x_star).max(), np.abs(sol.y[:, -1] - x_star).max())
'''


def test_lqr_holds_the_paper_robot_at_a_bent_pose():
    ns = {}
    exec(compile(EXAMPLE, "lqr_example", "exec"), ns)
    sol, x_star, n, A, B, K = (ns[k] for k in ("sol", "x_star", "n", "A", "B", "K"))
    assert sol.status == 0
    assert np.linalg.eigvals(A - B @ K).real.max() < -1.0
    error = np.abs(sol.y - x_star[:, None]).max(axis=0)
    assert error[0] > 0.09
    assert error[-1] < 1e-8                        # converged
    late = sol.t > 1.0
    assert error[late].max() < 1e-5                # and stays there
    # the holding forces alone (open loop) would not do it: the slowest mode of A decays at
    # less than 0.1 1/s (the "paper" damping acts on the size of the curvature only)
    assert np.linalg.eigvals(A).real.max() > -0.1
