"""Contact everywhere the loads go (docs/contact.md): Robot(obstacles=...) and per-call
obstacles= on the dynamics, statics, linearize and simulate; the trajectory's contact
records; robot files ([[obstacles]], [contact]) and `ccdyn simulate --obstacle`."""
import dataclasses
import math
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import optimize

from ccdyn_gen import Robot, Segment
from ccdyn_gen.model.contact import Contact, ContactModel, Cylinder, Plane, Sphere, Tube
from ccdyn_gen.model.tendons import Tendon
from ccdyn_gen.simulation.trajectory import Trajectory

G, RHO = 9.8067, 0.0325
DOWN = np.diag([1.0, -1.0, -1.0])          # the backbone along -z
ROOT = Path(__file__).resolve().parent.parent


def _hanging(**options):
    """The paper's robot hanging down (gravity -z) over a plane 0.5 mm above its rest tip's
    sphere; the plane and the height."""
    height = 0.48 + RHO - 5e-4
    plane = Plane([0.0, 0.0, -height], [0.0, 0.0, 1.0])
    robot = Robot.paper(2, coordinates="bending", gravity=(0.0, 0.0, -G), base_rotation=DOWN,
                        **options)
    return robot, plane, height


# ---- statics --------------------------------------------------------------------------------
def test_hanging_onto_a_plane_the_plane_carries_the_weight_the_base_does_not():
    """static_equilibrium with the robot's obstacle: the plane's force equals an independent
    balance of the two axial springs (1e-8), and plane + base reaction = weight (1e-6)."""
    robot, plane, height = _hanging()
    robot = robot.with_options(obstacles=[plane])
    q = robot.static_equilibrium()
    zero = np.zeros(6)
    record = ContactModel(robot, plane).evaluate(q, zero)
    assert record.touching.sum() == 1 and record.touching[0, -1]
    EA, L0, m, c = 15e6 * math.pi * RHO ** 2, 0.24, 0.255, Contact()

    def mismatch(F):
        L1 = L0 * (1 + ((m / 2 + m) * G - F) / EA)
        L2 = L0 * (1 + (m * G / 2 - F) / EA)
        return F - c.stiffness * max(L1 + L2 + RHO - height, 0.0) ** c.exponent

    expected = optimize.brentq(mismatch, 0.0, 2 * m * G, xtol=1e-15, rtol=1e-15)
    plane_force = record.total[2]
    assert np.isclose(plane_force, expected, rtol=1e-8, atol=0)
    base = robot.load_terms(q, zero, zero, obstacles=[])["extension"][2] + m * G / 2
    weight = 2 * m * G
    assert abs(plane_force + base - weight) < 1e-6 * weight
    assert 0.2 * weight < plane_force < 0.8 * weight
    # and the balance itself: generalized_forces with the contact vanish there
    assert np.abs(robot.generalized_forces(q, zero, zero)).max() < 1e-9


def test_a_tendon_presses_the_tip_on_a_frictionless_wall_as_virtual_work_says():
    """static_equilibrium(tension, obstacles=[wall]): the wall force at the tip equals the
    force F that balances, by virtual work, the robot's own loads and the tendon at the
    solved shape: J_tip,v^T F = generalized_forces(q, 0, 0) + J_t^T T (least squares in F
    over every coordinate; no contact code), to 1e-8 relative."""
    robot = Robot([Segment.paper()] * 2, coordinates="bending", gravity=(0.0, 0.0, 0.0),
                  tendons=[Tendon(end_section=1, angle=np.pi / 2, offset=0.02)],
                  contact=Contact(friction=0.0))
    tension = np.array([100.0])
    free = robot.static_equilibrium(tension)
    wall = Plane([0.0, robot.tip_position(free)[1] + RHO - 5e-3, 0.0], [0.0, -1.0, 0.0])
    q = robot.static_equilibrium(tension, obstacles=[wall])
    zero = np.zeros(6)
    record = ContactModel(robot, wall, Contact(friction=0.0)).evaluate(q, zero)
    assert record.touching.sum() == 1 and record.touching[0, -1]
    balance = (robot.generalized_forces(q, zero, zero, obstacles=[])
               + robot.actuator_jacobian(q).T @ tension)
    J = robot.jacobian(q, robot.rest_lengths().sum())[:3]       # (3, n): the tip point
    F, *_ = np.linalg.lstsq(J.T, balance, rcond=None)
    assert np.abs(J.T @ F - balance).max() < 1e-9 * np.abs(balance).max()
    assert F[1] < -0.1
    assert np.isclose(record.total[1], F[1], rtol=1e-8, atol=0)
    assert np.allclose(record.total[[0, 2]], 0.0, atol=1e-8 * abs(F[1]))


def test_the_paper_robot_comes_to_rest_on_a_plane_within_one_percent_of_its_radius():
    robot = Robot.paper(2, coordinates="bending",
                        obstacles=[Plane([0.0, -RHO, 0.0], [0.0, 1.0, 0.0])])
    q = robot.static_equilibrium()
    zero = np.zeros(6)
    assert np.abs(robot.generalized_forces(q, zero, zero)).max() < 1e-9
    record = robot.linearize(q, zero, np.zeros(6)).contact
    assert record.touching.all() and record.penetration.max() < 0.01 * RHO
    assert 0.0 < record.total[1] < 2 * 0.255 * G


# ---- the robot and per-call obstacles ---------------------------------------------------------
def _touching_state():
    robot = Robot.paper(2, coordinates="bending")
    q = robot.state_from_curvature([2.0, 1.5], [0.3, -0.2])
    qd = np.linspace(-0.3, 0.4, 6)
    tip = robot.tip_position(q)
    obstacles = [Plane(tip + [0.0, 0.0, RHO - 2e-3], [0.0, 0.0, -1.0]),
                 Sphere(robot.pose(q, 0.24)[0] + [RHO + 0.01 - 1e-3, 0.0, 0.0], 0.01)]
    return robot, q, qd, obstacles


def test_per_call_obstacles_equal_the_robots_and_enter_as_a_load():
    robot, q, qd, obstacles = _touching_state()
    own = robot.with_options(obstacles=obstacles)
    tau = np.array([0.5, -0.2, 0.1, 0.0, 0.3, -0.1])
    model = ContactModel(robot, obstacles)
    Q = model.generalized_force(q, qd)
    assert np.abs(Q).max() > 0.01
    zero = np.zeros(6)
    assert np.array_equal(own.generalized_forces(q, qd, zero),
                          robot.generalized_forces(q, qd, zero, obstacles=obstacles))
    assert np.allclose(own.generalized_forces(q, qd, zero),
                       robot.generalized_forces(q, qd, zero) - Q, rtol=0, atol=1e-12)
    qdd = own.forward_dynamics(q, qd, tau)
    assert np.array_equal(qdd, robot.forward_dynamics(q, qd, tau, obstacles=obstacles))
    assert np.allclose(qdd, robot.forward_dynamics(q, qd, tau)
                       + np.linalg.solve(robot.mass_matrix(q), Q), rtol=0, atol=1e-10)
    assert np.allclose(own.inverse_dynamics(q, qd, qdd), tau, rtol=0, atol=1e-9)
    for a, b in zip(own.forward_dynamics_derivatives(q, qd, tau),
                    robot.forward_dynamics_derivatives(q, qd, tau, obstacles=obstacles)):
        assert np.array_equal(a, b)
    # obstacles=[] switches the robot's off
    assert np.array_equal(own.forward_dynamics(q, qd, tau, obstacles=[]),
                          robot.forward_dynamics(q, qd, tau))


def test_the_forward_dynamics_derivatives_with_contact_against_differences():
    robot, q, qd, obstacles = _touching_state()
    robot = robot.with_options(obstacles=obstacles)
    tau = np.zeros(6)
    dq, dqd, _ = robot.forward_dynamics_derivatives(q, qd, tau)
    h = 1e-7
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        fq = (robot.forward_dynamics(q + e, qd, tau) - robot.forward_dynamics(q - e, qd, tau))
        fv = (robot.forward_dynamics(q, qd + e, tau) - robot.forward_dynamics(q, qd - e, tau))
        assert np.allclose(dq[:, k], fq / (2 * h), rtol=1e-5, atol=1e-4)
        assert np.allclose(dqd[:, k], fv / (2 * h), rtol=1e-5, atol=1e-4)


def test_linearize_states_the_active_set():
    robot, q, qd, obstacles = _touching_state()
    tau = np.zeros(6)
    plain = robot.linearize(q, qd, tau)
    assert type(plain) is tuple
    out = robot.linearize(q, qd, tau, obstacles=obstacles)
    A, B = out
    record = ContactModel(robot, obstacles).evaluate(q, qd)
    assert np.array_equal(out.touching, record.touching.any(axis=0))
    assert out.touching.any() and not out.touching.all()
    assert np.array_equal(out.s, record.s)
    assert not np.array_equal(A, plain[0]) and np.array_equal(B, plain[1])
    assert len(robot.linearize(q, qd, tau, wrench_derivative=True, obstacles=obstacles)) == 3


def test_no_obstacles_is_bit_for_bit_the_robot_without_contact():
    robot, q, qd, obstacles = _touching_state()
    other = robot.with_options(obstacles=[])
    tau = np.array([0.5, -0.2, 0.1, 0.0, 0.3, -0.1])
    assert np.array_equal(robot.forward_dynamics(q, qd, tau),
                          other.forward_dynamics(q, qd, tau))
    own = robot.with_options(obstacles=obstacles)
    assert np.array_equal(own.forward_dynamics(q, qd, tau, obstacles=()),
                          robot.forward_dynamics(q, qd, tau))
    q0 = robot.state_from_curvature(1.0, 0.0)
    for integrator in ("compiled", "solve_ivp"):
        a = robot.simulate(q0, None, 0.05, integrator=integrator)
        b = own.simulate(q0, None, 0.05, integrator=integrator, obstacles=[])
        assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd)
        assert a.solver == b.solver and a.contact_forces is None


def test_the_robot_keeps_its_contact_through_copies_pickles_and_descriptions():
    obstacles = [Plane([0, -0.1, 0], [0, 1, 0]), Tube([0, 0, 0], [0, 0, 1], 0.05)]
    robot = Robot.paper(2, arcs=2, coordinates="bending", obstacles=obstacles,
                        contact=Contact(stiffness=1e5, friction=0.0), contact_stations=3,
                        contact_radius=0.03)
    assert "obstacles=2" in repr(robot)
    for copy in (robot.with_options(tip_mass=0.01), pickle.loads(pickle.dumps(robot))):
        assert [repr(o) for o in copy.obstacles] == [repr(o) for o in obstacles]
        assert copy.contact == robot.contact
        assert (copy.contact_stations, copy.contact_radius) == (3, 0.03)


@pytest.mark.parametrize("options, error, words", [
    (dict(obstacles=5), TypeError, "obstacles"),
    (dict(obstacles=[Plane([0, 0, 0], [0, 0, 1]), "wall"]), TypeError, "obstacles[1]"),
    (dict(contact="soft"), TypeError, "contact must be a Contact"),
    (dict(contact_stations=0), ValueError, "contact_stations"),
    (dict(contact_stations=[2, 2, 2]), ValueError, "contact_stations"),
    (dict(contact_radius=-1.0), ValueError, "contact_radius"),
    (dict(contact_radius="big"), TypeError, "contact_radius"),
])
def test_bad_contact_options_are_named(options, error, words):
    with pytest.raises(error) as info:
        Robot.paper(2, **options)
    assert words in str(info.value)


def test_bad_per_call_obstacles_are_named():
    robot = Robot.paper(2)
    q = robot.state_from_curvature(1.0, 0.0)
    with pytest.raises(TypeError, match=r"obstacles\[0\]"):
        robot.forward_dynamics(q, np.zeros(6), np.zeros(6), obstacles=[1.0])
    with pytest.raises(TypeError, match="obstacles"):
        robot.static_equilibrium(obstacles=3)
    with pytest.raises(TypeError, match="obstacles"):
        robot.simulate(q, None, 0.01, obstacles="plane")


# ---- simulate ----------------------------------------------------------------------------------
def _undamped(**options):
    seg = dataclasses.replace(Segment.paper(), damping=0.0)
    return Robot([seg, seg], coordinates="bending", **options)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_an_undamped_unactuated_run_with_frictionless_contact_never_gains_energy():
    """The robot (no damping, gravity -y) falls onto a plane just below it; with friction 0
    and the contact's damping 0 the energy robot.energy + ContactModel.potential stays
    within the integration tolerance of its start (it is conserved: the contact is then
    elastic), and the robot did touch."""
    plane = Plane([0.0, -RHO - 2e-3, 0.0], [0.0, 1.0, 0.0])
    law = Contact(friction=0.0, damping=0.0)
    robot = _undamped(obstacles=[plane], contact=law)
    q0 = robot.state_from_curvature(0.0, 0.0)
    traj = robot.simulate(q0, None, 0.1, integrator="solve_ivp", method="DOP853",
                          rtol=1e-10, atol=1e-12)
    assert traj.status == 0 and traj.contact_touching.any()
    energy = traj.energy + traj.contact_potential
    model = ContactModel(robot, plane, law)
    assert np.allclose(traj.contact_potential, model.potential(traj.q), rtol=1e-12, atol=0)
    scale = np.abs(traj.kinetic).max() + np.abs(traj.contact_potential).max()
    assert np.max(energy - energy[0]) < 1e-6 * scale
    # friction 0: no tangential force (the plane's normal is y)
    assert np.all(traj.contact_forces[..., [0, 2]] == 0.0)


def test_a_robot_inside_a_tube_stays_inside_over_an_actuated_run():
    """The paper's robot in a tube of 1.5 radii about its rest axis, bent by its actuators
    (free, its tip would go 0.66 R off the axis: 0.16 R into the wall) into the wall, which
    it hits at about 0.1 m/s: it stays inside, the penetration below the bound this test
    states, 2% of its radius (the impact's; 0.5% at rest)."""
    tube = Tube([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 1.5 * RHO)
    robot = Robot.paper(2, coordinates="bending", gravity=(0.0, 0.0, 0.0), obstacles=[tube])
    q0 = robot.state_from_curvature(0.0, 0.0)
    tau = np.array([-6.0, 3.0, 3.0, -6.0, 3.0, 3.0])
    traj = robot.simulate(q0, None, 0.5, actuation=tau, t_eval=np.linspace(0, 0.5, 101))
    assert traj.status == 0
    assert traj.contact_touching[-1].any()
    assert traj.contact_penetration.max() < 0.02 * RHO
    # no station's centre leaves the tube
    s = traj.contact_s
    for q in traj.q[::10]:
        radial = np.hypot(*robot.pose(q, s)[0][:, :2].T)
        assert radial.max() < 1.5 * RHO


#: docs/contact.md's bound for a robot pressed into an obstacle by its actuation (the defaults'
#: 1% is for the paper's robot at rest under its own weight): 5% of its radius
ACTUATED_PENETRATION_BOUND = 0.05


def test_a_tendon_robot_bent_inside_a_tube_stays_inside_for_two_seconds():
    """docs/contact.md's case (c) for the whole 2 s: the paper's two sections with gravity and
    a tendon to section 2's tip, inside a tube of inner radius 60 mm about the base axis,
    from rest on the tube's floor; the tension ramps to 120 N over 1 s and holds (free, it
    would swing the backbone 195 mm off the axis). The robot stays inside: the deepest
    penetration over the run is below docs/contact.md's bound (5% of the radius), every
    station's centre stays within the tube's radius less the robot's, to that bound, and at
    the end the tip rests on the wall, pressed there by the tendon."""
    tube_radius, duration = 0.06, 2.0
    tube = Tube([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], tube_radius)
    robot = Robot([Segment.paper()] * 2, coordinates="bending",
                  tendons=[Tendon(end_section=1, angle=np.pi / 2, offset=0.02)],
                  obstacles=[tube], contact=Contact())

    def tension(t, q, qd):
        return [120.0 * min(1.0, 2.0 * t / duration)]
    q0 = robot.static_equilibrium([0.0])                      # at rest on the tube's floor
    t_eval = np.linspace(0.0, duration, 401)
    traj = robot.simulate(q0, np.zeros(robot.n_dof), duration, actuation=tension,
                          t_eval=t_eval, progress=False)
    assert traj.status == 0, traj.message
    assert traj.t[-1] == duration
    bound = ACTUATED_PENETRATION_BOUND * RHO
    assert traj.contact_touching[0].any()                     # on the floor at the start
    assert traj.contact_touching[-1, -1]                      # the tip on the wall at the end
    assert 0.0 < traj.contact_penetration.max() < bound
    s = traj.contact_s
    for q in traj.q:
        radial = np.hypot(*robot.pose(q, s)[0][:, :2].T)
        assert radial.max() < tube_radius - RHO + bound
    # the tendon drives it into the wall: free, the backbone would leave the tube
    free = robot.static_equilibrium([120.0], obstacles=[])
    assert np.hypot(*robot.backbone(free, 31).reshape(-1, 3)[:, :2].T).max() > 3 * tube_radius


def test_the_records_are_the_contact_at_the_samples_and_save():
    plane = Plane([0.0, -RHO - 1e-3, 0.0], [0.0, 1.0, 0.0])
    robot = Robot.paper(2, coordinates="bending")
    q0 = robot.state_from_curvature(0.0, 0.0)
    per_call = robot.simulate(q0, None, 0.1, obstacles=[plane], t_eval=np.linspace(0, .1, 21))
    own = robot.with_options(obstacles=[plane]).simulate(q0, None, 0.1,
                                                         t_eval=np.linspace(0, .1, 21))
    assert np.array_equal(per_call.q, own.q)
    record = ContactModel(robot, plane).evaluate(own.q, own.qd)
    m = len(record.s)
    assert own.contact_forces.shape == (21, m, 3) and own.contact_touching.shape == (21, m)
    assert own.contact_gap.shape == own.contact_penetration.shape == (21, m)
    # a compiled run records C's evaluation (the next test), the NumPy model's to 1e-12
    np.testing.assert_allclose(own.contact_forces, record.force, rtol=0,
                               atol=1e-12 * np.abs(record.force).max())
    assert np.array_equal(own.contact_touching, record.touching[:, 0])
    np.testing.assert_allclose(own.contact_gap, record.gap[:, 0], rtol=0, atol=1e-15)
    assert own.contact_touching[-1].any() and np.array_equal(own.contact_s, record.s)
    assert own.solver["loads"]["contact"]["obstacles"][0]["type"] == "plane"
    back = Trajectory.load(own.save(Path(os.environ.get("TMPDIR", "/tmp")) /
                                    f"contact-{os.getpid()}.npz"))
    assert np.array_equal(back.contact_forces, own.contact_forces)
    assert np.array_equal(back.contact_touching, own.contact_touching)


def test_a_compiled_run_records_the_contact_from_c_and_solve_ivp_from_numpy(monkeypatch):
    """The compiled loop's record at the samples (ccdyn_contact_forces, IntegrationResult's
    contact) goes onto the trajectory as it is, not evaluated again in NumPy (which took
    longer than the loop itself for a fast run); a solve_ivp run records the NumPy model's
    evaluation."""
    from ccdyn_gen.backends.c.integrator import load_integrator
    from ccdyn_gen.simulation.solvers import contact as c_contact
    plane = Plane([0.0, -RHO - 1e-3, 0.0], [0.0, 1.0, 0.0])
    robot = Robot.paper(2, coordinates="bending", obstacles=[plane])
    q0 = robot.state_from_curvature(0.0, 0.0)
    t_eval = np.linspace(0, 0.1, 21)
    evaluations = []
    evaluate = ContactModel.evaluate
    monkeypatch.setattr(ContactModel, "evaluate",
                        lambda self, q, qd: evaluations.append(len(q)) or evaluate(self, q, qd))
    traj = robot.simulate(q0, None, 0.1, t_eval=t_eval)
    assert evaluations == []                       # nothing evaluated in NumPy
    assert traj.solver["integrator"] == "compiled" and traj.contact_touching.any()
    model = ContactModel(robot, plane)
    c = c_contact.contact_forces(load_integrator(), robot, traj.q, traj.qd,
                                 c_contact.check_contact(robot, model))
    assert np.array_equal(traj.contact_forces, c["force"])
    assert np.array_equal(traj.contact_gap, c["gap"][:, 0])
    assert np.array_equal(traj.contact_touching, c["touching"][:, 0])
    assert np.array_equal(traj.contact_potential, model.contact.potential(c["gap"]).sum(
        axis=(-2, -1)))
    ivp = robot.simulate(q0, None, 0.1, t_eval=t_eval, integrator="solve_ivp")
    assert evaluations[-1] == len(t_eval)          # the samples, in NumPy
    record = model.evaluate(ivp.q, ivp.qd)
    assert ivp.contact_touching.any()
    assert np.array_equal(ivp.contact_forces, record.force)
    assert np.array_equal(ivp.contact_gap, record.gap[:, 0])


def test_a_batch_shares_the_obstacles():
    plane = Plane([0.0, -RHO - 1e-3, 0.0], [0.0, 1.0, 0.0])
    robot = Robot.paper(2, coordinates="bending", obstacles=[plane])
    q0 = np.stack([robot.state_from_curvature(0.0, 0.0), robot.state_from_curvature(0.5, 0)])
    batch = robot.simulate(q0, None, 0.05, t_eval=np.linspace(0, 0.05, 6))
    single = robot.simulate(q0[1], None, 0.05, t_eval=np.linspace(0, 0.05, 6))
    assert np.array_equal(batch[1].q, single.q)
    assert np.array_equal(batch[1].contact_forces, single.contact_forces)


# ---- robot files and the command line -----------------------------------------------------------
def test_a_robot_file_round_trips_its_obstacles_and_contact(tmp_path):
    obstacles = [Plane([0, -0.1, 0], [0, 1, 0]), Tube([0, 0, 0], [0, 0, 1], 0.05),
                 Cylinder([0.1, 0, 0], [0, 1, 0], 0.01, length=0.2), Sphere([0, 0, 0.6], 0.02)]
    robot = Robot.paper(2, arcs=2, coordinates="bending", obstacles=obstacles,
                        contact=Contact(stiffness=1e5, friction=0.0), contact_stations=3,
                        contact_radius=0.03)
    back = Robot.from_file(robot.to_file(tmp_path / "r.toml"))
    assert [repr(o) for o in back.obstacles] == [repr(o) for o in obstacles]
    assert back.contact == robot.contact
    assert (back.contact_stations, back.contact_radius) == (3, 0.03)
    plain = Robot.paper(2).to_file(tmp_path / "plain.toml").read_text()
    assert "[contact]" not in plain and "obstacles" not in plain


@pytest.mark.parametrize("replace, words", [
    (('type = "plane"', 'type = "cone"'), "obstacles[0].type: must be one of"),
    (("stiffness = 100000.0", "stiffness = -1.0"), "contact.stiffness: must be > 0"),
    (("stations_per_arc = 3", "stations_per_arc = 0"), "contact.stations_per_arc:"),
    (("stations_per_arc = 3", "stations_per_arc = 3\nspeed = 1"), "contact.speed: unknown key"),
    (('normal = [0.0, 1.0, 0.0]', 'normal = [0.0, 0.0, 0.0]'), "obstacles[0].normal"),
])
def test_bad_robot_file_contact_keys_are_named(tmp_path, replace, words):
    robot = Robot.paper(2, obstacles=[Plane([0, -0.1, 0], [0, 1, 0])],
                        contact=Contact(stiffness=1e5), contact_stations=3, contact_radius=0.03)
    path = robot.to_file(tmp_path / "r.toml")
    path.write_text(path.read_text().replace(*replace))
    with pytest.raises(ValueError) as info:
        Robot.from_file(path)
    assert words in str(info.value)


def _ccdyn(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "ccdyn_gen", *args], capture_output=True,
                          text=True, env=env)


def test_the_obstacle_flag_adds_obstacles_to_the_run(tmp_path):
    from ccdyn_gen.cli.simulate_case import run_case
    out = run_case("straight-sag", out=str(tmp_path), figures=False, progress=False,
                   duration=0.05, obstacle=[("plane", (0, -RHO - 1e-3, 0, 0, 1, 0))])
    runs = list(tmp_path.iterdir())
    assert len(runs) == 1 and "obstaclesplane" in runs[0].name
    traj = Trajectory.load(next(runs[0].glob("*.npz")))
    assert traj.contact_forces is not None and traj.contact_touching.any()
    del out


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_bad_obstacle_flags_are_refused_by_name():
    for text in ("plane:0,0,0,0,0", "cone:1,2,3", "sphere:0,0,0,-1", "plane:0,0,0,0,0,0"):
        result = _ccdyn("simulate", "straight-sag", "--obstacle", text, "--no-figures")
        assert result.returncode != 0
        assert "--obstacle" in result.stderr, result.stderr


# the final state's sha256 (q, then qd) of the paper's free fall, 2 s on simulate's defaults,
# without obstacles: computed before the contact's speed work on the loop (its restricted
# differences, the ESDIRK's Newton iterations with contact), which must not move it by a bit.
# A different compiler or libm may round differently: rerun and re-pin there, after checking
# the run against the model's tests. The ESDIRK's digests re-pinned after deliberate changes:
# the stiff default's rtol 1.5e-5 and the ESDIRK's convergence-rate reset at a new
# factorization, and its Newton iteration on the residual of the equations of motion
# (ccdyn_esdirk_set_residual; on its own: the same 62 steps, the tip within 0.009 mm of the
# old run's and 0.004 mm of an rtol = 1e-10 run's, the old run's 0.013 mm; all three
# together: 67 steps, the tip within 0.003 mm of a BDF run at rtol = 1e-10), and the
# convergence rate kept over a refactorization for the drift of h (67 steps, 375 Newton
# iterations instead of 443, the tip still within 0.003 mm of that BDF run), and the first
# step taken as after a jump of the input (a repeated error test failure there cuts it to a
# fifth: 69 steps, 382 Newton iterations, 3 error test failures instead of 4, the final tip
# 0.00016 mm from a BDF run at rtol = 1e-10, the old run's 0.00024 mm), and the last stage
# predicted from the cubic Hermite through stages 2 and 1 (the same 69 steps, 329 Newton
# iterations instead of 382, the tip 0.00014 mm from that BDF run). ESDIRK4 (method="esdirk4"
# under the stiff default's tolerances) pinned when it came: 38 steps, 308 Newton iterations,
# the tip 0.00009 mm from that BDF run. All three re-pinned when the derivative pass took the
# segments' base motions from the value kernel (tip_motion) rather than from the derivative
# kernel's own output, to run that kernel on vectors of segments (the Jacobians' last bits):
# the ESDIRKs the same 69 and 38 steps, their tips within 1e-15 m of before; Adams 8975 steps
# instead of 8080, its tip 4e-9 m from before (its step history follows the last bits either
# way: at 0.7, 1.0 and 1.5 s the new pass's run took 3252, 4958
# and 6609 steps, the old pass's 3688, 4694 and 6942).
PINNED_FREE_FALL = {
    "adams, 1 arc per section": (
        dict(), "859025addf209cdb274c28deae5fdb5bffdf2451e527b19a3a84746c8c751025",
        "b7797f709e37c5dc692b632116ca1916b2a2d5d399e0905bbf9563d5ead50ddc"),
    "esdirk3, 4 arcs per section": (
        dict(coordinates="bending", arcs=4),
        "2959d849263175b516eace3e7c907dce88f1971fe1843d7147fa30181770aa38",
        "57b5b038057df974a7ef128b2efb72887ffd8f6f7f956d212f10c522fd5f77cd"),
    "esdirk4, 4 arcs per section": (
        dict(coordinates="bending", arcs=4),
        "73e9561708f1b3a0d2d11b6ad5b7c4cd11076d1752671dd9de33cf4ec8bdf339",
        "0cf64a76610346af4260e843d16c8cc27f9b5ede1c81cd8cd6afd5e2bd2ab495"),
}


@pytest.mark.parametrize("name", sorted(PINNED_FREE_FALL))
def test_the_paper_free_fall_without_obstacles_is_pinned_bit_for_bit(name):
    import hashlib
    from ccdyn_gen.simulation.cases import paper_case
    from ccdyn_gen.simulation.simulate import stiff_tolerances
    options, q_digest, qd_digest = PINNED_FREE_FALL[name]
    robot, q0, qd0, _ = paper_case("free-fall", **options)
    method = name.split(",")[0]
    run = dict(stiff_tolerances(robot), method=method) if method == "esdirk4" else {}
    traj = robot.simulate(q0, qd0, 2.0, progress=False, **run)
    empty = robot.simulate(q0, qd0, 2.0, progress=False, obstacles=[], **run)
    assert traj.solver["method"] == method

    def digest(a):
        return hashlib.sha256(np.ascontiguousarray(a, dtype=float).tobytes()).hexdigest()
    assert (digest(traj.q[-1]), digest(traj.qd[-1])) == (q_digest, qd_digest)
    assert np.array_equal(traj.q, empty.q) and np.array_equal(traj.qd, empty.qd)
