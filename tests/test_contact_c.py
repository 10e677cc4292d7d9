"""Contact in C (csrc/ccdyn_contact.c: ccdyn_contact_forces, the loop's
ccdyn_cvode_set_contact; handle.py's and compiled.integrate's contact=) against the NumPy
contact model (ccdyn_gen/model/contact): the generalized force, the per-station record, the
loop's right-hand side and its analytic Jacobian, a run against solve_ivp of the Python
right-hand side, and the energy of a frictionless, undamped run."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ccdyn_gen import Robot, Segment
from ccdyn_gen.model.contact import (Contact, ContactModel, Cylinder, Plane, Sphere, Tube,
                                     contact_stations)
from ccdyn_gen.simulation.solvers import compiled
from ccdyn_gen.simulation.solvers import contact as c_contact

pytestmark = pytest.mark.skipif(not compiled.available()[0], reason="compiled loop unavailable")

RHO = 0.0325
Q = np.array([0.2, -0.1, 0.245, 0.3, 0.15, 0.235])
QD = np.array([0.1, 0.2, 0.01, -0.3, 0.1, -0.02])


@pytest.fixture(scope="module")
def robot():
    return Robot.paper(2, backend="c", coordinates="bending")


@pytest.fixture(scope="module")
def loaded():
    from ccdyn_gen.backends.c.integrator import load_integrator
    return load_integrator()


def _obstacles(robot):
    """Each kind placed so that some stations touch at Q (and the capped peg's rim and end
    face are both reached)."""
    tip = robot.pose(Q, robot.rest_lengths().sum())[0]
    return {
        "plane": Plane([0.0, 0.0, tip[2]], [0.1, 0.2, -1.0]),
        "sphere": Sphere(tip + [0.03, 0.0, 0.0], 0.02),
        "cylinder": Cylinder(tip, [0.0, 1.0, 0.0], 0.02),
        "capped": Cylinder(tip - [0.0, 0.01, 0.0], [0.0, 1.0, 0.1], 0.02, length=0.05),
        "tube": Tube([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.05),
    }


def _states(robot, B=6, seed=3):
    rng = np.random.default_rng(seed)
    q = Q + 0.02 * rng.normal(size=(B, 6)) * np.array([1, 1, 0.05] * 2)
    qd = QD + 0.5 * rng.normal(size=(B, 6))
    return q, qd


@pytest.mark.parametrize("kind", ["plane", "sphere", "cylinder", "capped", "tube"])
@pytest.mark.parametrize("friction", [0.0, 0.3])
def test_c_generalized_force_equals_the_numpy_model(robot, loaded, kind, friction):
    model = ContactModel(robot, _obstacles(robot)[kind], Contact(friction=friction))
    q, qd = _states(robot)
    arrays = c_contact.check_contact(robot, model)
    out = c_contact.contact_forces(loaded, robot, q, qd, arrays)
    record = model.evaluate(q, qd)
    expected = model.generalized_force(q, qd)
    assert record.touching.any() and not record.touching.all()   # touching and clear stations
    scale = np.abs(expected).max()
    np.testing.assert_allclose(out["gen"], expected, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(out["force"], record.force, rtol=0,
                               atol=1e-12 * np.abs(record.force).max())
    np.testing.assert_allclose(out["normal_force"], record.normal_force, rtol=0,
                               atol=1e-12 * np.abs(record.normal_force).max())
    np.testing.assert_allclose(out["gap"], record.gap, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out["touching"], record.touching)


def test_a_state_clear_of_every_obstacle_gives_zero(robot, loaded):
    model = ContactModel(robot, [Plane([0, 0, -1.0], [0, 0, 1]), Sphere([1.0, 1.0, 1.0], 0.1)])
    q, qd = _states(robot)
    out = c_contact.contact_forces(loaded, robot, q, qd, c_contact.check_contact(robot, model))
    assert not out["gen"].any() and not out["force"].any() and not out["touching"].any()
    np.testing.assert_allclose(out["gap"], model.evaluate(q, qd).gap, rtol=0, atol=1e-15)


def test_several_obstacles_and_stations_of_their_own(robot, loaded):
    obstacles = list(_obstacles(robot).values())
    stations = contact_stations(robot, stations_per_arc=[3, 11], radius=0.03)
    model = ContactModel(robot, obstacles, Contact(damping=3.0), stations_per_arc=[3, 11],
                         radius=0.03)
    q, qd = _states(robot)
    out = c_contact.contact_forces(loaded, robot, q, qd,
                                   c_contact.check_contact(robot, (obstacles, Contact(damping=3.0),
                                                                   stations)))
    expected = model.generalized_force(q, qd)
    np.testing.assert_allclose(out["gen"], expected, rtol=0, atol=1e-12 * np.abs(expected).max())


@pytest.fixture(scope="module")
def paper_chart():
    return Robot.paper(2, backend="c", coordinates="paper")


def _chart_case(request, chart):
    """(robot, q, qd, obstacles) in the bending chart (about Q, QD) or the paper chart."""
    if chart == "bending":
        robot = request.getfixturevalue("robot")
        q, qd = _states(robot)
        return robot, q, qd, _obstacles(robot)
    robot = request.getfixturevalue("paper_chart")
    base = robot.state_from_curvature([0.8, 1.2], [0.4, -0.6])
    rng = np.random.default_rng(5)
    q = base + 0.02 * rng.normal(size=(6, 6)) * np.array([1, 1, 0.05] * 2)
    qd = QD + 0.5 * rng.normal(size=(6, 6))
    tip = robot.pose(base, robot.rest_lengths().sum())[0]
    return robot, q, qd, {
        "plane": Plane([0.0, 0.0, tip[2]], [0.1, 0.2, -1.0]),
        "sphere": Sphere(tip + [0.03, 0.0, 0.0], 0.02),
        "cylinder": Cylinder(tip, [0.0, 1.0, 0.0], 0.02),
        "capped": Cylinder(tip - [0.0, 0.01, 0.0], [0.0, 1.0, 0.1], 0.02, length=0.05),
        "tube": Tube([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.05)}


@pytest.mark.parametrize("chart", ["bending", "paper"])
@pytest.mark.parametrize("kind", ["plane", "sphere", "cylinder", "capped", "tube"])
def test_the_c_derivatives_equal_the_numpy_model(request, loaded, chart, kind):
    """ccdyn_contact_derivatives (what the loop's analytic Jacobian adds): Q_c, dQ_c/dq (the
    law's derivatives analytic, dJ_v/dq from the frames' derivative kernels) and
    dQ_c/dqd against the NumPy model's analytic derivatives (model.derivatives, dJ_v/dq from
    the derived frame derivatives), with damping and friction, at touching and clear
    stations; and dQ_c/dq against central differences of C's own Q_c."""
    robot, q, qd, obstacles = _chart_case(request, chart)
    model = ContactModel(robot, obstacles[kind], Contact(damping=5.0, friction=0.5))
    arrays = c_contact.check_contact(robot, model)
    out = c_contact.contact_derivatives(loaded, robot, q, qd, arrays)
    gen, dq, dqd, record = model.derivatives(q, qd)
    assert record.touching.any() and not record.touching.all()
    for got, expected in ((out["gen"], gen), (out["dq"], dq), (out["dqd"], dqd)):
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10 * np.abs(expected).max())
    h = 1e-7
    numeric = np.empty_like(out["dq"])
    for c in range(q.shape[-1]):
        e = np.zeros(q.shape[-1])
        e[c] = h
        plus = c_contact.contact_forces(loaded, robot, q + e, qd, arrays)["gen"]
        minus = c_contact.contact_forces(loaded, robot, q - e, qd, arrays)["gen"]
        numeric[..., c] = (plus - minus) / (2 * h)
    np.testing.assert_allclose(out["dq"], numeric, rtol=0, atol=1e-6 * np.abs(numeric).max())


def test_the_stiffness_is_exact_at_a_grazing_touch(robot, loaded):
    """The tip penetrating a plane by 1e-8 m, far less than a difference step moves it: the
    normal stiffness k p d^(p-1) there is the law's (NumPy's analytic derivative to 1e-10),
    where central differences of Q_c over that step (the loop's former dQ_c/dq) straddle the
    touch and miss it by more than half."""
    law = Contact(friction=0.0, damping=0.0)
    tip = robot.pose(Q, robot.rest_lengths().sum())[0]
    normal = -tip / np.linalg.norm(tip)           # a plane across the tip's direction
    qd = np.zeros(6)
    gap = ContactModel(robot, Plane([0.0, 0.0, 0.0], normal), law).evaluate(Q, qd).gap[0]
    model = ContactModel(robot, Plane((gap.min() + 1e-8) * normal, normal), law)
    record = model.evaluate(Q, qd)
    assert record.touching[0, -1] and record.touching.sum() == 1
    assert abs(record.penetration.max() - 1e-8) < 1e-12
    out = c_contact.contact_derivatives(loaded, robot, Q, qd,
                                        c_contact.check_contact(robot, model))
    expected = model.derivatives(Q, qd)[1]
    np.testing.assert_allclose(out["dq"][0], expected, rtol=0,
                               atol=1e-10 * np.abs(expected).max())
    h = 6.0554544523933395e-06   # the loop's former difference step
    differenced = np.empty((6, 6))
    for c in range(6):
        e = np.zeros(6)
        e[c] = h
        differenced[:, c] = (model.generalized_force(Q + e, qd)
                             - model.generalized_force(Q - e, qd)) / (2 * h)
    assert np.abs(differenced - expected).max() > 0.5 * np.abs(expected).max()


def _python_rhs(robot, model):
    """ydot of the NumPy model: qdd = FD(q, qd, 0) + H^-1 Q_c(q, qd)."""
    n, tau = robot.n_dof, np.zeros(3 * len(robot.sections))

    def f(t, y):
        q, qd = y[:n], y[n:]
        qdd = robot.forward_dynamics(q, qd, tau) + np.linalg.solve(
            robot.mass_matrix(q), model.generalized_force(q, qd))
        return np.concatenate([qd, qdd])
    return f


@pytest.mark.parametrize("kind", ["plane", "tube", "capped"])
def test_the_loop_right_hand_side_adds_the_contact(robot, kind):
    model = ContactModel(robot, _obstacles(robot)[kind])
    ydot, _ = compiled.evaluate(robot, 0.0, Q, QD, contact=model, jacobian="difference")
    expected = _python_rhs(robot, model)(0.0, np.concatenate([Q, QD]))
    np.testing.assert_allclose(ydot, expected, rtol=1e-11, atol=1e-9)
    plain, _ = compiled.evaluate(robot, 0.0, Q, QD, jacobian="difference")
    assert np.abs(ydot - plain).max() > 1.0   # the contact matters


@pytest.mark.parametrize("kind", ["plane", "sphere", "tube"])
def test_the_analytic_jacobian_has_the_contact_derivatives(robot, kind):
    """dQ_c/dq (central differences in C) and dQ_c/dqd (analytic: the damping and the
    friction) in the loop's Jacobian, against central differences of its right-hand side."""
    model = ContactModel(robot, _obstacles(robot)[kind], Contact(damping=5.0, friction=0.5))
    y = np.concatenate([Q, QD])
    ydot, J = compiled.evaluate(robot, 0.0, Q, QD, contact=model)
    h = 1e-7
    numeric = np.empty_like(J)
    for c in range(y.size):
        e = np.zeros_like(y)
        e[c] = h
        plus = compiled.evaluate(robot, 0.0, (y + e)[:6], (y + e)[6:], contact=model,
                                 jacobian="difference")[0]
        minus = compiled.evaluate(robot, 0.0, (y - e)[:6], (y - e)[6:], contact=model,
                                  jacobian="difference")[0]
        numeric[:, c] = (plus - minus) / (2 * h)
    without = compiled.evaluate(robot, 0.0, Q, QD)[1]
    assert np.abs(numeric - without)[6:, 6:].max() > 1.0   # the contact's dqd block matters
    np.testing.assert_allclose(J, numeric, rtol=0, atol=1e-6 * np.abs(numeric).max())


def test_the_analytic_jacobian_with_contact_on_the_first_section_only(robot):
    """The loop differences dQ_c/dq only at the touching stations and only in the columns of
    the segments up to the last of them: a sphere touching the first section alone, whose
    columns of the second section are then zero, against central differences of the
    right-hand side (friction and damping on)."""
    middle = robot.pose(Q, 0.5 * robot.rest_lengths()[0])[0]
    model = ContactModel(robot, Sphere(middle + [0.04, 0.0, 0.0], 0.015),
                         Contact(damping=5.0, friction=0.5))
    force = model.evaluate(Q, QD)
    touching = np.asarray(force.touching).any(axis=0)
    segments = set(np.asarray(model.stations.index)[touching].tolist())
    y = np.concatenate([Q, QD])
    ydot, J = compiled.evaluate(robot, 0.0, Q, QD, contact=model)
    h = 1e-7
    numeric = np.empty_like(J)
    for c in range(y.size):
        e = np.zeros_like(y)
        e[c] = h
        plus = compiled.evaluate(robot, 0.0, (y + e)[:6], (y + e)[6:], contact=model,
                                 jacobian="difference")[0]
        minus = compiled.evaluate(robot, 0.0, (y - e)[:6], (y - e)[6:], contact=model,
                                  jacobian="difference")[0]
        numeric[:, c] = (plus - minus) / (2 * h)
    without = compiled.evaluate(robot, 0.0, Q, QD)[1]
    assert touching.any() and segments == {0}
    assert np.abs(J - without)[6:, :3].max() > 1.0    # the contact's stiffness is there
    np.testing.assert_allclose(J, numeric, rtol=0, atol=1e-6 * np.abs(numeric).max())


def test_the_c_setter_refuses_bad_contact(robot, loaded):
    from ccdyn_gen.simulation.loads import Loads
    from ccdyn_gen.simulation.solvers.handle import Run
    checked = compiled.check_options(12, method="bdf", rtol=1e-6, atol=1e-8,
                                     dynamics_method="direct", options={})
    run = Run(loaded, robot, np.concatenate([Q, QD]), 1.0, None, Loads(robot, None, None),
              None, method="bdf", rtol=checked["rtol"], atol=checked["atol"],
              entries=checked["entries"], events=[], dynamics_method="direct")
    arrays = c_contact.check_contact(robot, ContactModel(robot, _obstacles(robot)["capped"]))
    ffi, lib, ptr = loaded.ffi, loaded.lib, loaded.ffi.from_buffer

    def set_with(obstacles=arrays.obstacles, law=arrays.law, index=arrays.index):
        return lib.ccdyn_cvode_set_contact(
            run.run, len(obstacles), ptr("double[]", np.ascontiguousarray(obstacles)),
            ptr("double[]", np.ascontiguousarray(law)), len(index),
            ptr("int[]", np.ascontiguousarray(index, dtype=np.intc)),
            ptr("double[]", arrays.x), ptr("double[]", arrays.radius))
    try:
        for change, words in ((lambda o, w: o.__setitem__((0, 0), 7), "kind"),
                              (lambda o, w: o.__setitem__((0, 4), 2.0), "unit vector"),
                              (lambda o, w: o.__setitem__((0, 7), -1.0), "radius"),
                              (lambda o, w: o.__setitem__((0, 8), np.nan), "not finite"),
                              (lambda o, w: w.__setitem__(1, 0.5), "exponent >= 1"),
                              (lambda o, w: w.__setitem__(4, 0.0), "slip_velocity > 0")):
            obstacles, law = arrays.obstacles.copy(), arrays.law.copy()
            change(obstacles, law)
            assert set_with(obstacles, law) == -4
            assert words in run.message()
        assert set_with(index=np.full(arrays.n_stations, 2)) == -4
        assert "index" in run.message()
        assert set_with() == 0
    finally:
        run.close()


def test_bad_contact_arguments_are_named(robot):
    with pytest.raises(TypeError, match="contact must be None, a ContactModel or a tuple"):
        compiled.integrate(robot, Q, QD, 0.01, contact=Plane([0, 0, 0], [0, 0, 1]))
    with pytest.raises(TypeError, match="law must be a Contact"):
        compiled.integrate(robot, Q, QD, 0.01, contact=([Plane([0, 0, 0], [0, 0, 1])], 3, None))
    with pytest.raises(TypeError, match="obstacles"):
        compiled.integrate(robot, Q, QD, 0.01, contact=(["plane"], None, None))
    other = ContactModel(Robot.paper(3), Plane([0, 0, 0], [0, 0, 1]))
    with pytest.raises(ValueError, match="3 segments"):
        compiled.integrate(robot, Q, QD, 0.01, contact=other)


# ---- runs -------------------------------------------------------------------------------
def _falling(arcs=4, drop=0.002, **segment):
    """The paper's robot (gravity -y) straight out at rest over a plane `drop` below the
    underside of its stations' spheres."""
    robot = Robot([Segment.paper(**segment)] * 2, arcs=arcs, coordinates="bending",
                  backend="c")
    plane = Plane([0.0, -RHO - drop, 0.0], [0.0, 1.0, 0.0])
    return robot, robot.state_from_curvature(0.0, 0.0), plane


def _stiff_defaults(robot):
    from ccdyn_gen.simulation.solvers.policy import STIFF_SOLVER, extension_rate_atol
    n = robot.n_dof
    atol = np.repeat([STIFF_SOLVER["atol"], STIFF_SOLVER["rate_atol"]], n)
    atol[n + 2::3] = extension_rate_atol(robot)
    return dict(method=STIFF_SOLVER["method"], rtol=STIFF_SOLVER["rtol"], atol=atol,
                linear_solver=STIFF_SOLVER["linear_solver"])


@pytest.mark.slow
def test_a_run_falling_onto_a_plane_equals_solve_ivp_of_the_numpy_model():
    """4 arcs per section, the default contact and stations, the stiff default's method
    (ESDIRK, block solver, analytic Jacobian with the contact's derivatives) at a tight
    tolerance, against Radau of the NumPy right-hand side (the axial modes of 4 arcs are
    too stiff for an explicit method), through the touch-down."""
    robot, q0, plane = _falling(drop=2e-4)
    model = ContactModel(robot, plane)
    duration = 0.03
    t_eval = np.linspace(0.0, duration, 4)
    options = dict(_stiff_defaults(robot), rtol=1e-9, atol=1e-11)
    result = compiled.integrate(robot, q0, None, duration, t_eval=t_eval, contact=model,
                                **options)
    assert result.status == 0, result.message
    assert result.jacobian == "analytic"
    assert result.contact["touching"][-1].any()           # it touched down
    n = robot.n_dof
    # Radau's Newton matrix from the loop's Jacobian (it only speeds the reference up: the
    # solution is the NumPy right-hand side's)
    jac = lambda t, y: compiled.evaluate(robot, t, y[:n], y[n:], contact=model)[1]  # noqa: E731
    reference = solve_ivp(_python_rhs(robot, model), (0.0, duration),
                          np.concatenate([q0, np.zeros(n)]), method="Radau", t_eval=t_eval,
                          rtol=1e-10, atol=1e-12, jac=jac)
    assert reference.success
    np.testing.assert_allclose(result.q, reference.y[:n].T, rtol=0, atol=1e-9)
    # the record at the output states is the NumPy model's there
    record = model.evaluate(result.q, result.qd)
    np.testing.assert_allclose(result.contact["force"], record.force, rtol=0,
                               atol=1e-12 * max(np.abs(record.force).max(), 1.0))
    np.testing.assert_allclose(result.contact["gap"], record.gap, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(result.contact["s"], model.stations.s)


def test_the_stiff_default_keeps_its_fast_path_with_contact():
    """On the stiff default (ESDIRK, block solver) a fall onto a plane runs on the analytic
    Jacobian and the block solve, comes to rest touching, the deepest penetration of the
    impact below 5% of the radius."""
    robot, q0, plane = _falling(drop=0.005)
    result = compiled.integrate(robot, q0, None, 0.5, t_eval=np.linspace(0, 0.5, 51),
                                contact=ContactModel(robot, plane), **_stiff_defaults(robot))
    assert result.status == 0, result.message
    assert result.jacobian == "analytic" and result.stats["linear_solver"] == "block"
    assert result.contact["touching"][-1].any() and not result.contact["touching"][0].any()
    assert -result.contact["gap"].min() < 0.05 * RHO


def test_frictionless_undamped_contact_never_adds_energy():
    """No damping anywhere (robot and contact) and no friction: the robot's energy plus the
    contact's potential stays put (within the integration's tolerance) through a bounce on
    the plane; it never grows beyond it."""
    robot, q0, plane = _falling(arcs=1, drop=0.002, damping=0.0)
    model = ContactModel(robot, plane, Contact(damping=0.0, friction=0.0))
    t_eval = np.linspace(0.0, 0.3, 121)
    result = compiled.integrate(robot, q0, None, 0.3, t_eval=t_eval, contact=model,
                                method="bdf", rtol=1e-10, atol=1e-12)
    assert result.status == 0, result.message
    assert result.contact["touching"].any(axis=(1, 2)).sum() > 5     # it touched
    kinetic, potential = robot.energy(result.q, result.qd)
    total = kinetic + potential + model.potential(result.q)
    swing = np.ptp(kinetic)
    assert swing > 1e-3                                            # it moved
    assert np.abs(total - total[0]).max() < 1e-6 * swing
