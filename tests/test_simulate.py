"""Time integration (ccdyn_gen.simulation), trajectories, the paper's cases, figures."""
import math

import numpy as np
import pytest

from ccdyn_gen import Segment
from ccdyn_gen.simulation import simulate as sim
from ccdyn_gen.cli.simulate_case import run_case
from ccdyn_gen.simulation.simulate import (PAPER_CASES, SimulationStopped, Trajectory, paper_case,
                                relative_error, simulate)

BACKENDS = ["c", "numpy"]



@pytest.fixture(autouse=True)
def integrate_in_the_robots_own_chart(monkeypatch):
    """These tests are about the integrators' mechanics (events, failures, t_eval, batches,
    files) in the robot's own chart; simulate's default chart (the bending chart, through
    straight) is tested in tests/test_bending_chart.py."""
    from ccdyn_gen.simulation import plan
    monkeypatch.setattr(plan, "DEFAULT_CHART", None)

def undamped(robot):
    return robot.with_options(segments=[Segment.paper(damping=0.0)] * robot.n_segments)


# ---- the paper's cases -------------------------------------------------------------------
TABLE = {  # docs/model.md, "The paper's cases"
    "free-fall": (-math.pi / 2, [0, 0, 0, 0, 0, 0]),
    "in-plane": (math.pi / 2, [-180, 0, 0, -60, 0, 0]),
    "out-of-plane": (-math.pi / 2, [0, -60, 60, 0, 60, -60]),
}


@pytest.mark.parametrize("name", sorted(TABLE))
def test_paper_case_matches_model_table(name):
    robot, q0, qd0, tau = paper_case(name)
    phi, tau_expected = TABLE[name]
    assert robot.n_segments == 2 and robot.mass_model == "consistent"
    np.testing.assert_array_equal(tau, np.array(tau_expected, float))
    np.testing.assert_array_equal(qd0, np.zeros(6))
    for i in range(2):
        assert q0[3 * i] == pytest.approx(0.13 * 0.24, rel=1e-15)
        assert q0[3 * i + 1] == pytest.approx(1 / 0.13, rel=1e-15)
        assert q0[3 * i + 2] == phi
        assert q0[3 * i] * q0[3 * i + 1] == pytest.approx(0.24, rel=1e-14)  # rest length
    for seg in robot.segments:  # Table 1
        assert (seg.radius, seg.rest_length, seg.youngs_modulus, seg.bending_stiffness,
                seg.mass, seg.damping) == (0.0325, 0.24, 15e6, 0.25, 0.255, 0.05)
    np.testing.assert_array_equal(robot.gravity, [0, -9.8067, 0])


def test_paper_case_options_and_errors():
    robot, *_ = paper_case("free-fall", backend="numpy", mass_model="paper")
    assert (robot.backend, robot.mass_model) == ("numpy", "paper")
    with pytest.raises(ValueError, match="unknown case"):
        paper_case("sideways")
    import ccdyn_gen
    assert ccdyn_gen.paper_case is paper_case and ccdyn_gen.Trajectory is Trajectory
    assert ccdyn_gen.PAPER_CASES is PAPER_CASES


# ---- integration ---------------------------------------------------------------------------
@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("backend", BACKENDS)
def test_short_simulation_both_backends(backend):
    robot, q0, qd0, tau = paper_case("out-of-plane", backend=backend)
    traj = simulate(robot, q0, qd0, 0.05, actuation=tau, case="out-of-plane")
    assert traj.status == 0 and traj.success, traj.message
    K = len(traj.t)
    assert K == 51 and traj.t[0] == 0 and traj.t[-1] == pytest.approx(0.05)
    assert traj.q.shape == traj.qd.shape == traj.tau.shape == (K, 6)
    assert traj.energy.shape == (K,)
    np.testing.assert_array_equal(traj.q[0], q0)
    np.testing.assert_array_equal(traj.tau, np.tile(tau, (K, 1)))
    T, V = robot.energy(traj.q, traj.qd)
    np.testing.assert_allclose(traj.energy, T + V, rtol=1e-12, atol=1e-15)
    # qd is the derivative of q along the trajectory (central differences on a 10 us grid)
    fine = simulate(robot, q0, qd0, 0.01, actuation=tau, t_eval=np.linspace(0, 0.01, 1001))
    dq = np.gradient(fine.q, fine.t, axis=0)[2:-2]
    scale = np.abs(fine.qd).max(axis=0)
    assert np.max(np.abs(dq - fine.qd[2:-2]) / scale) < 1e-3
    # something happens: the bending-plane angles move away from -pi/2
    assert abs(traj.q[-1, 5] + math.pi / 2) > 0.1
    assert traj.n_rhs > 0 and traj.n_steps > 0 and traj.wall_time > 0
    assert traj.solver["method"] == sim.DEFAULT_SOLVERS[backend]["method"]


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_backends_agree():
    """The same explicit solver on both backends' kernels: the same trajectory. 10 ms (the
    state moves by O(1) in that time; the explicit steps, limited by the axial mode, cost
    in proportion to the span, and the agreement is ~1e-15 over 10 ms as over 30)."""
    runs = []
    for backend in BACKENDS:
        robot, q0, qd0, tau = paper_case("in-plane", backend=backend)
        runs.append(simulate(robot, q0, qd0, 0.01, actuation=tau, method="RK45", rtol=1e-8,
                             atol=1e-10))
    assert relative_error(runs[0].t, runs[0].q, runs[1].t, runs[1].q) < 1e-7


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_default_solver_accuracy_against_tight_run():
    robot, q0, qd0, tau = paper_case("out-of-plane")
    traj = simulate(robot, q0, qd0, 0.3, actuation=tau)
    ref = simulate(robot, q0, qd0, 0.3, actuation=tau, method="DOP853", rtol=1e-11,
                   atol=1e-13)
    err = relative_error(traj.t, traj.q, ref.t, ref.q)
    assert err < 1e-4
    assert err > 0  # a different solver: not the same numbers


def test_constant_and_callable_actuation():
    robot, q0, qd0, tau = paper_case("in-plane")
    # difference quotients, as for the callable (whose dtau/dq is unknown): the same steps
    const = simulate(robot, q0, qd0, 0.03, actuation=tau, jacobian="difference")
    seen = []

    def same(t, q, qd):
        seen.append((np.shape(q), np.shape(qd)))
        return tau

    call = simulate(robot, q0, qd0, 0.03, actuation=same)
    np.testing.assert_array_equal(call.q, const.q)
    assert set(seen) == {((6,), (6,))}

    def ramp(t, q, qd):  # ramp the forces in over 20 ms
        return tau * min(t / 0.02, 1.0)

    ramped = simulate(robot, q0, qd0, 0.03, actuation=ramp)
    np.testing.assert_allclose(ramped.tau, [ramp(t, None, None) for t in ramped.t], rtol=1e-15)
    assert np.max(np.abs(ramped.q - const.q)) > 1e-3
    free = simulate(robot, q0, qd0, 0.03)  # actuation None: zero
    np.testing.assert_array_equal(free.tau, 0.0)
    assert np.max(np.abs(free.q - const.q)) > 1e-3
    with pytest.raises(ValueError, match="length 6"):
        simulate(robot, q0, qd0, 0.01, actuation=[1.0, 2.0])
    with pytest.raises(ValueError, match="must return shape"):
        simulate(robot, q0, qd0, 0.01, actuation=lambda t, q, qd: np.zeros(3))


def test_bad_inputs():
    robot, q0, qd0, tau = paper_case("free-fall")
    with pytest.raises(ValueError):
        simulate(robot, q0, qd0, -1.0)
    bad = q0.copy()
    bad[3] = -0.1
    with pytest.raises(ValueError, match="theta_2"):
        simulate(robot, bad, qd0, 0.01)
    with pytest.raises(ValueError, match="t_eval"):
        simulate(robot, q0, qd0, 0.01, t_eval=[0.0, 0.02])


def test_t_eval_and_method_options():
    robot, q0, qd0, tau = paper_case("in-plane")
    t_eval = np.linspace(0, 0.02, 7)
    for method in ("RK45", "DOP853", "Radau", "BDF", "LSODA"):
        traj = simulate(robot, q0, qd0, 0.02, actuation=tau, t_eval=t_eval, method=method)
        np.testing.assert_array_equal(traj.t, t_eval)
        assert traj.solver["method"] == method and traj.status == 0


def test_energy_conserved_without_damping():
    """c = 0, constant actuation: E' = T + V - tau . l(q) is conserved (docs/model.md). Start near
    an equilibrium (the damped out-of-plane run's end state, perturbed)."""
    robot, q0, qd0, tau = paper_case("out-of-plane")
    settled = simulate(robot, q0, qd0, 1.0, actuation=tau, t_eval=[0.0, 1.0])
    q1 = settled.q[-1] * (1 + np.array([0.02, -0.01, 0.0, -0.02, 0.01, 0.0])) + [0, 0, .05, 0, 0, -.05]
    free = undamped(robot)
    traj = simulate(free, q1, np.zeros(6), 0.2, actuation=tau, method="DOP853", rtol=1e-10,
                    atol=1e-12)
    assert traj.status == 0
    drift = sim.energy_drift(free, traj, tau)
    swing = np.ptp(traj.kinetic)
    assert swing > 1e-3  # it moves
    assert drift < 1e-7 * swing
    # and T + V alone is not conserved: the actuators do work
    assert np.ptp(traj.energy) > 1e3 * drift
    # the actuator lengths are consistent with the actuator Jacobian: d l / d q = J_act
    h = 1e-7
    J = np.stack([(sim.actuator_lengths(free, q1 + h * e) - sim.actuator_lengths(free, q1 - h * e))
                  / (2 * h) for e in np.eye(6)], axis=1)
    np.testing.assert_allclose(J, free.actuator_jacobian(q1), atol=1e-7)


# ---- the edge of the valid region -------------------------------------------------------
@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("backend,method", [("c", None), ("c", "DOP853"), ("c", "Radau"),
                                            ("numpy", "RK45")])
def test_stops_at_edge_of_valid_region(backend, method):
    """Free fall without damping: the second segment straightens (theta_2 -> 0) in ~10 ms."""
    robot = undamped(paper_case("free-fall", backend=backend)[0])
    _, q0, qd0, _ = paper_case("free-fall")
    with pytest.warns(SimulationStopped, match="edge of the valid region"):
        traj = simulate(robot, q0, qd0, 0.1, method=method, chart="paper")
    assert traj.status == 1 and not traj.success
    assert "theta_2" in traj.message and "stopped at t =" in traj.message
    assert 0.005 < traj.t[-1] < 0.015
    assert np.all(np.diff(traj.t) > 0)
    assert np.isfinite(traj.q).all() and np.isfinite(traj.qd).all()
    assert np.isfinite(traj.energy).all()
    assert (traj.q[:, 0::3] > 0).all() and (traj.q[:, 1::3] > 0).all()
    assert traj.q[-1, 3] == pytest.approx(sim.THETA_MIN, rel=1e-6)
    assert traj.q[:-1, 3].min() > sim.THETA_MIN
    # the returned states are all legal input of the dynamics
    robot.forward_dynamics(traj.q, traj.qd, traj.tau)


def test_custom_threshold():
    robot = undamped(paper_case("free-fall")[0])
    _, q0, qd0, _ = paper_case("free-fall")
    with pytest.warns(SimulationStopped):
        traj = simulate(robot, q0, qd0, 0.1, theta_min=0.01, chart="paper")
    assert traj.q[-1, 3] == pytest.approx(0.01, rel=1e-8) and traj.status == 1


@pytest.mark.parametrize("method", ["LSODA", "DOP853", "Radau"])
def test_dynamics_error_stops_with_valid_part(method):
    robot, q0, qd0, tau = paper_case("out-of-plane")
    real = robot.forward_dynamics
    calls = [0]

    def failing(q, qd, tau_act, method="direct"):
        calls[0] += 1
        if calls[0] > 200:
            raise np.linalg.LinAlgError("mass matrix not positive definite (test)")
        return real(q, qd, tau_act, method=method)

    robot.forward_dynamics = failing
    with pytest.warns(SimulationStopped, match="dynamics failed"):
        traj = simulate(robot, q0, qd0, 0.1, actuation=tau, method=method)
    assert traj.status == -1 and "LinAlgError" in traj.message
    assert 0 < traj.t[-1] < 0.1 and len(traj.t) >= 2
    assert np.isfinite(traj.q).all() and (traj.q[:, 0::3] > 0).all()


def test_progress_line(capsys):
    robot, q0, qd0, tau = paper_case("in-plane")
    simulate(robot, q0, qd0, 0.01, actuation=tau, progress=True)
    err = capsys.readouterr().err
    assert "[ccdyn]" in err and "rhs calls" in err and err.endswith("\n")
    simulate(robot, q0, qd0, 0.01, actuation=tau, progress=False)
    assert capsys.readouterr().err == ""


# ---- trajectories on disk ---------------------------------------------------------------
@pytest.fixture(scope="module")
def short_traj():
    robot, q0, qd0, tau = paper_case("out-of-plane")
    return simulate(robot, q0, qd0, 0.02, actuation=tau, case="out-of-plane")


def test_npz_round_trip_exact(short_traj, tmp_path):
    path = short_traj.save(tmp_path / "traj.npz")
    back = Trajectory.load(path)
    for name in ("t", "q", "qd", "tau", "energy", "kinetic", "potential"):
        np.testing.assert_array_equal(getattr(back, name), getattr(short_traj, name))
    for name in ("case", "robot", "n_rhs", "n_calls", "n_steps", "wall_time", "status",
                 "message", "solver", "duration", "notes"):
        assert getattr(back, name) == getattr(short_traj, name), name
    assert back.robot["segments"][0]["mass"] == 0.255
    again = sim.robot_from_description(back.robot)
    np.testing.assert_array_equal(again.params, paper_case("out-of-plane")[0].params)


def test_csv_round_trip(short_traj, tmp_path):
    path = short_traj.save(tmp_path / "traj.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header == (["t", "theta_1", "r_1", "phi_1", "theta_2", "r_2", "phi_2",
                       "thetadot_1", "rdot_1", "phidot_1", "thetadot_2", "rdot_2", "phidot_2"]
                      + [f"tau_{k}" for k in range(1, 7)] + ["energy"])
    back = Trajectory.load(path)
    for name in ("t", "q", "qd", "tau", "energy"):
        a, b = getattr(back, name), getattr(short_traj, name)
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=1e-15, atol=0)
    with pytest.raises(ValueError, match="format"):
        short_traj.save(tmp_path / "traj.txt")
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a ccdyn trajectory"):
        Trajectory.load(bad)


# ---- the command -------------------------------------------------------------------------
@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_run_case_writes_files_and_summary(tmp_path, capsys):
    assert run_case("out-of-plane", duration=0.05, out=tmp_path) == 0
    out = capsys.readouterr().out
    for word in ("out-of-plane", "backend:", "mass model:", "wall time:", "rhs evaluations",
                 "real time", "final section 2", "tip speed:", "energy T+V:"):
        assert word in out, word
    d = tmp_path / "out-of-plane_0.05s"
    for name in ("curvature.png", "curvature_phi.png", "timelapse.png", "energy.png"):
        p = d / name
        assert p.exists() and p.stat().st_size > 5000, name
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    traj = Trajectory.load(d / "trajectory.npz")
    assert traj.case == "out-of-plane" and traj.t[-1] == pytest.approx(0.05)
    assert Trajectory.load(d / "trajectory.csv").q.shape == traj.q.shape


def test_run_case_undamped_reports_energy_error(tmp_path, capsys):
    assert run_case("free-fall", duration=0.005, out=tmp_path, figures=False,
                    damping=0.0) == 0
    out = capsys.readouterr().out
    assert "energy error:" in out and "damping off" in out
    assert (tmp_path / "free-fall_damping0_0.005s" / "trajectory.npz").exists()
    assert not list((tmp_path / "free-fall_damping0_0.005s").glob("*.png"))


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_cli_simulate_numpy_paper_mass(tmp_path, capsys):
    from ccdyn_gen.cli.main import main
    assert main(["simulate", "in-plane", "--backend", "numpy", "--duration", "0.01",
                 "--out", str(tmp_path), "--mass-model", "paper", "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "numpy" in out and "paper" in out
    traj = Trajectory.load(tmp_path / "in-plane_numpy_paper-mass_0.01s" / "trajectory.npz")
    assert traj.robot["mass_model"] == "paper" and traj.robot["backend"] == "numpy"


def test_animation(tmp_path):
    pytest.importorskip("PIL")
    from ccdyn_gen import plots
    robot, q0, qd0, tau = paper_case("in-plane")
    traj = simulate(robot, q0, qd0, 0.04, actuation=tau, case="in-plane")
    path = plots.animation(traj, robot, tmp_path / "a.gif", fps=10, speed=1.0)
    assert path.read_bytes()[:6] in (b"GIF89a", b"GIF87a")


def test_timelapse_frames():
    from ccdyn_gen.plots import frame_indices
    t = np.linspace(0, 2, 2001)
    idx = frame_indices(t, 0.067)
    assert len(idx) == 30 and t[idx[1]] == pytest.approx(0.067)
    assert len(frame_indices(t, 0.05)) == 41
