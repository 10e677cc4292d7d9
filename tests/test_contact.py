"""Contact (ccdyn_gen/model/contact, docs/contact.md): the obstacles' gaps and normals against
brute force over their sampled surfaces, the force law's cases, the generalized force against
virtual work (positions only), its derivatives against differences, bad input by name, and
two quasi-static balances solved without integration (a robot hanging onto a plane, the
paper's robot lying on one)."""
import math

import numpy as np
import pytest
from scipy import optimize

from ccdyn_gen import Robot, Segment, Tendon
from ccdyn_gen.model.contact import (Contact, ContactModel, Cylinder, Plane, Sphere, Tube,
                                     contact_stations)

RNG = np.random.default_rng(30)
RHO = 0.0325                                   # the paper's segment radius (m)
G = 9.8067


# ---- obstacles: brute force over the sampled surface ---------------------------------------
def _fibonacci_sphere(n):
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    a = np.pi * (1.0 + 5 ** 0.5) * k
    s = np.sqrt(1.0 - z * z)
    return np.stack([s * np.cos(a), s * np.sin(a), z], axis=-1)


def _frame(axis):
    """Two unit vectors completing the unit axis to an orthonormal frame."""
    e1 = np.cross(axis, [0.3, 0.5, 0.8])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


def _side_samples(point, axis, radius, t0, t1, n_angle=1440, n_t=800):
    e1, e2 = _frame(axis)
    ang = np.linspace(0.0, 2 * np.pi, n_angle, endpoint=False)
    t = np.linspace(t0, t1, n_t)
    ring = radius * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2)
    return (point + t[None, :, None] * axis + ring[:, None, :]).reshape(-1, 3)


def _disk_samples(center, axis, radius, n_angle=1440, n_r=300):
    e1, e2 = _frame(axis)
    ang = np.linspace(0.0, 2 * np.pi, n_angle, endpoint=False)
    r = np.linspace(0.0, radius, n_r)
    dirs = np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2
    return (center + r[None, :, None] * dirs[:, None, :]).reshape(-1, 3)


def _brute(points, samples_of, inside_of):
    """Signed distance (negative inside) and the unit vector from the nearest sample."""
    dist, direction = [], []
    for x in points:
        samples = samples_of(x)
        rel = x - samples
        d = np.linalg.norm(rel, axis=-1)
        k = int(np.argmin(d))
        sign = -1.0 if inside_of(x) else 1.0
        dist.append(sign * d[k])
        direction.append(sign * rel[k] / d[k])
    return np.array(dist), np.array(direction)


AXIS = np.array([0.2, -0.4, 0.9]) / np.linalg.norm([0.2, -0.4, 0.9])
BASE = np.array([0.05, -0.1, 0.02])


def _radial(x, point, axis):
    rel = x - point
    t = rel @ axis
    return t, np.linalg.norm(rel - t * axis)


def _cases():
    """(obstacle, points, samples_of(x), inside_of(x), on_surface(y)) of each obstacle kind."""
    R, h = 0.08, 0.25
    sphere = Sphere(BASE, R)
    dirs = _fibonacci_sphere(400)
    yield ("sphere", sphere,
           BASE + dirs[RNG.choice(400, 14)] * R * RNG.uniform(0.3, 2.0, (14, 1)),
           lambda x: BASE + R * _fibonacci_sphere(400_000),
           lambda x: np.linalg.norm(x - BASE) < R,
           lambda y: abs(np.linalg.norm(y - BASE) - R))
    e1, e2 = _frame(AXIS)

    def around(n, r0, r1, t0, t1):
        ang, r, t = (RNG.uniform(0, 2 * np.pi, n), RNG.uniform(r0, r1, n),
                     RNG.uniform(t0, t1, n))
        return (BASE + t[:, None] * AXIS + r[:, None] * (np.cos(ang)[:, None] * e1
                                                       + np.sin(ang)[:, None] * e2))

    peg = Cylinder(BASE, 3 * AXIS, R)            # the axis is normalized
    yield ("peg", peg, around(12, 0.3 * R, 2.5 * R, -0.2, 0.2),
           lambda x: _side_samples(BASE, AXIS, R, _radial(x, BASE, AXIS)[0] - 0.25,
                                   _radial(x, BASE, AXIS)[0] + 0.25),
           lambda x: _radial(x, BASE, AXIS)[1] < R,
           lambda y: abs(_radial(y, BASE, AXIS)[1] - R))
    capped = Cylinder(BASE, AXIS, R, length=h)

    # spacings below 0.7 mm along the rims, 0.5 mm across: the nearest sample within 0.45 mm
    capped_surface = np.concatenate([_side_samples(BASE, AXIS, R, 0.0, h, 720, 500),
                                     _disk_samples(BASE, AXIS, R, 720, 160),
                                     _disk_samples(BASE + h * AXIS, AXIS, R, 720, 160)])

    def capped_inside(x):
        t, r = _radial(x, BASE, AXIS)
        return 0.0 <= t <= h and r <= R

    def capped_on(y):
        t, r = _radial(y, BASE, AXIS)
        side = abs(r - R) + max(0.0, -t, t - h)
        ends = min(abs(t), abs(t - h)) + max(0.0, r - R)
        return min(side, ends)

    yield ("capped", capped, np.concatenate([around(8, 1.05 * R, 2 * R, 0.02, h - 0.02),
                                             around(6, 0.0, 0.9 * R, -0.1, -0.01),
                                             around(6, 1.1 * R, 2 * R, h + 0.01, h + 0.1),
                                             around(8, 0.1 * R, 0.95 * R, 0.01, h - 0.01)]),
           lambda x: capped_surface, capped_inside, capped_on)
    tube = Tube(BASE, -AXIS, R)
    yield ("tube", tube, around(12, 0.1 * R, 1.8 * R, -0.2, 0.2),
           lambda x: _side_samples(BASE, AXIS, R, _radial(x, BASE, AXIS)[0] - 0.25,
                                   _radial(x, BASE, AXIS)[0] + 0.25),
           lambda x: _radial(x, BASE, AXIS)[1] > R,     # inside the wall: beyond the radius
           lambda y: abs(_radial(y, BASE, AXIS)[1] - R))


CASES = list(_cases())


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_gap_and_normal_against_the_sampled_surface(case):
    _, obstacle, points, samples_of, inside_of, on_surface = case
    gap, normal, _ = obstacle.geometry(points)
    brute, direction = _brute(points, samples_of, inside_of)
    # the samples lie on the surface at a spacing of at most 0.5 mm: the nearest is within it
    assert np.allclose(gap, brute, atol=5e-4), np.abs(gap - brute).max()
    assert np.all(np.abs(gap) <= np.abs(brute) + 1e-12)   # no sample is nearer than the surface
    assert np.allclose(np.linalg.norm(normal, axis=-1), 1.0)
    # the closest point x - gap n is on the surface, and the normal points at it (the
    # nearest sample's direction is good to a spacing over the distance: 0.06 rad at 10 mm)
    closest = points - gap[:, None] * normal
    assert max(on_surface(y) for y in closest) < 1e-12
    far = np.abs(brute) > 0.01
    assert far.sum() >= len(points) // 2
    assert np.all(np.einsum("ka,ka->k", normal[far], direction[far]) > 0.99)
    # with a robot radius rho, the gap is the sphere's: rho less
    rho = np.full(len(points), 0.01)
    assert np.allclose(obstacle.geometry(points, rho)[0], gap - 0.01)


def test_plane_gap_is_the_height_above_it():
    normal = np.array([1.0, 2.0, -2.0])          # |normal| = 3, normalized by Plane
    plane = Plane([0.1, 0.0, 0.3], normal)
    points = RNG.normal(size=(5, 4, 3))
    gap, n, dn = plane.geometry(points, 0.02)
    assert np.allclose(gap, (points - [0.1, 0.0, 0.3]) @ normal / 3.0 - 0.02)
    assert np.allclose(n, normal / 3.0) and np.all(dn == 0.0)


def _smooth_points():
    """Points of each obstacle away from its edges and axes: gap gradient and normal smooth."""
    R, h = 0.08, 0.25
    e1, e2 = _frame(AXIS)
    out = {"sphere": (Sphere(BASE, R), BASE + np.array([[0.05, 0.02, -0.03], [0.1, 0.1, 0.0]])),
           "peg": (Cylinder(BASE, AXIS, R), BASE + 0.1 * AXIS + np.array([0.04, 1.5 * R]).reshape(
               2, 1) * e1 + 0.01 * e2),
           "tube": (Tube(BASE, AXIS, R), BASE - 0.1 * AXIS + np.array([0.04, 1.5 * R]).reshape(
               2, 1) * e2)}
    capped = Cylinder(BASE, AXIS, R, length=h)
    out["capped"] = (capped, np.stack([
        BASE + 0.1 * AXIS + 1.3 * R * e1,                 # the side, outside
        BASE + 0.12 * AXIS + 0.9 * R * e2,                # the side, inside
        BASE - 0.05 * AXIS + 0.4 * R * e1,                # below the bottom face
        BASE + (h - 0.01) * AXIS + 0.2 * R * e2,          # inside, nearest the top face
        BASE + (h + 0.03) * AXIS + 1.4 * R * e1 + 0.2 * R * e2,   # beyond the rim
        BASE - 0.02 * AXIS - 1.2 * R * e2]))             # beyond the bottom rim
    return out


@pytest.mark.parametrize("kind", ["sphere", "peg", "capped", "tube"])
def test_normal_is_the_gap_gradient_and_its_derivative_is_exact(kind):
    obstacle, points = _smooth_points()[kind]
    gap, normal, dnormal = obstacle.geometry(points)
    h = 1e-6
    for b in range(3):
        step = np.zeros(3)
        step[b] = h
        g_plus, n_plus, _ = obstacle.geometry(points + step)
        g_minus, n_minus, _ = obstacle.geometry(points - step)
        assert np.allclose((g_plus - g_minus) / (2 * h), normal[:, b], atol=1e-8)
        assert np.allclose((n_plus - n_minus) / (2 * h), dnormal[:, :, b], atol=1e-6)


def test_normal_is_finite_on_a_centre_or_an_axis():
    for obstacle in (Sphere(BASE, 0.1), Cylinder(BASE, AXIS, 0.1), Tube(BASE, AXIS, 0.1)):
        gap, normal, dnormal = obstacle.geometry(BASE + 0.0 * AXIS)
        assert np.isfinite(gap) and np.isclose(np.linalg.norm(normal), 1.0)
        assert np.all(dnormal == 0.0)
        assert np.isclose(abs(float(gap)), 0.1)


# ---- the force law ---------------------------------------------------------------------------
N_UP = np.array([0.0, 0.0, 1.0])


def _law(contact, gap, velocity):
    return contact.forces(np.asarray(gap, float), N_UP, np.zeros((3, 3)),
                          np.asarray(velocity, float))


def test_normal_force_is_hunt_crossley():
    c = Contact(stiffness=1e4, exponent=1.5, damping=2.0, friction=0.0)
    d, ddot = 1e-3, 0.1
    f, fn, active = _law(c, -d, [0.0, 0.0, -ddot])
    assert active and np.isclose(fn, 1e4 * d ** 1.5 * (1 + 2.0 * ddot), rtol=1e-14)
    assert np.allclose(f, fn * N_UP, rtol=1e-14, atol=0)


def test_default_stiffness_calculation():
    """Contact's docstring: a station of the paper's robot carries 0.255 * 9.8067 / 8 N,
    which the default law holds at 1.35e-4 m, 0.41% of the radius."""
    d = Contact().penetration_under(0.255 * G / 8)
    assert np.isclose(d, 1.35e-4, rtol=5e-3) and d < 0.0042 * RHO


def test_no_force_outside_and_no_pull():
    c = Contact()
    f, fn, active = _law(c, 1e-4, [0.3, 0.0, -2.0])           # apart, approaching fast
    assert not active and fn == 0.0 and np.all(f == 0.0)
    f, fn, active = _law(c, -1e-3, [0.3, 0.0, 1.5])          # in, separating faster than 1/b
    assert not active and fn == 0.0 and np.all(f == 0.0)
    f, fn, active = _law(c, -1e-3, [0.3, 0.0, 0.9])          # in, separating slower: pushes
    assert active and fn > 0.0


def test_friction_zero_means_no_tangential_force():
    c = Contact(friction=0.0)
    velocity = RNG.normal(size=(50, 3))
    f, fn, _ = c.forces(np.full(50, -2e-4), np.broadcast_to(N_UP, (50, 3)),
                        np.zeros((50, 3, 3)), velocity)
    assert np.all(f[:, :2] == 0.0) and np.all(fn >= 0.0)


def test_friction_is_bounded_by_mu_fn_and_reaches_its_stated_share_at_the_slip_speed():
    c = Contact(friction=0.4, slip_velocity=0.02)
    speeds = np.array([0.0, 1e-4, 0.02, 0.2, 20.0])
    velocity = speeds[:, None] * np.array([0.6, 0.8, 0.0])
    f, fn, _ = c.forces(np.full(5, -1e-4), np.broadcast_to(N_UP, (5, 3)),
                        np.zeros((5, 3, 3)), velocity)
    tangential = np.linalg.norm(f[:, :2], axis=-1)
    assert np.all(tangential < 0.4 * fn)
    assert np.isclose(tangential[2], 0.4 * fn[2] / math.sqrt(2), rtol=1e-14)
    assert tangential[0] == 0.0 and tangential[-1] > 0.99 * 0.4 * fn[-1]
    assert np.all(np.einsum("ka,ka->k", f[1:, :2], velocity[1:, :2]) < 0)   # opposes slip


# ---- the robot: stations, J^T f, derivatives ------------------------------------------------
def test_default_stations_overlap_and_end_at_the_tip():
    robot = Robot.paper(2)
    st = contact_stations(robot)
    assert st.per_arc == (8, 8) and len(st) == 16          # ceil(0.24 / 0.0325)
    assert np.isclose(st.s[-1], 0.48) and st.s[0] > 0.0
    assert np.all(np.diff(np.concatenate([[0.0], st.s])) <= RHO)
    assert np.all(st.radius == RHO)
    four = contact_stations(Robot.paper(2, coordinates="bending", arcs=4))
    assert four.per_arc == (2,) * 8 and np.all(np.diff(four.s) <= RHO)
    assert contact_stations(robot, stations_per_arc=[3, 5], radius=0.01).per_arc == (3, 5)
    assert np.all(contact_stations(robot, radius=0.01).radius == 0.01)
    assert contact_stations(robot, radius=0.01).per_arc == (24, 24)


def _touching_model(robot, q, friction=0.5):
    """Obstacles placed about the stations at q: a sphere pressing station 5 by 6 mm, a plane
    cutting under the tip, a capped peg at station 11's side, all with clear gaps."""
    st = contact_stations(robot)
    x = robot.pose(q, st.s)[0]
    side = np.cross(x[6] - x[4], [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    sphere = Sphere(x[5] + side * (0.05 + RHO - 0.006), 0.05)
    plane = Plane(x[-1] + np.array([0.0, 0.004, 0.0]) - [0.0, RHO, 0.0], [0.1, 1.0, 0.05])
    tangent = (x[12] - x[10]) / np.linalg.norm(x[12] - x[10])
    peg = Cylinder(x[11] - side * (0.02 + RHO - 0.003) - 0.05 * np.cross(side, tangent),
                   np.cross(side, tangent), 0.02, length=0.1)
    return ContactModel(robot, [sphere, plane, peg], Contact(friction=friction))


STATE = np.array([0.8, 0.4, 0.3, 0.6, 0.5, 1.2])            # paper chart (theta, r, phi)
RATE = np.array([0.4, -0.05, 0.3, -0.6, 0.02, 0.5])


def test_some_stations_touch_with_clear_margins():
    model = _touching_model(Robot.paper(2), STATE)
    record = model.evaluate(STATE, RATE)
    assert record.touching.any(axis=-1).all()              # every obstacle touches
    assert np.abs(record.gap).min() > 1e-4                  # away from the switching points
    assert record.force.shape == (16, 3) and record.touching.shape == (3, 16)
    assert np.allclose(record.wrench[:, 3:], 0.0)


def test_generalized_force_is_the_virtual_work_of_the_station_forces():
    robot = Robot.paper(2)
    model = _touching_model(robot, STATE)
    Q = model.generalized_force(STATE, RATE)
    f = model.evaluate(STATE, RATE).force                  # frozen at the state
    s = model.stations.s
    h = 1e-7
    for dq in np.eye(6):
        moved = (robot.pose(STATE + h * dq, s)[0] - robot.pose(STATE - h * dq, s)[0]) / (2 * h)
        assert np.isclose(Q @ dq, np.sum(f * moved), rtol=1e-7, atol=1e-8)


def test_frictionless_undamped_force_is_minus_the_potential_gradient():
    robot = Robot.paper(2, coordinates="bending")
    u = np.array([0.3, -0.5, 0.25, 0.4, 0.2, 0.23])
    base = _touching_model(robot, u)
    model = ContactModel(robot, base.obstacles, Contact(damping=0.0, friction=0.0))
    Q = model.generalized_force(u, RATE)                   # no rate dependence left
    assert np.allclose(Q, model.generalized_force(u, np.zeros(6)), rtol=1e-14, atol=0)
    h = 1e-7
    grad = np.array([(model.potential(u + h * e) - model.potential(u - h * e)) / (2 * h)
                     for e in np.eye(6)])
    assert np.allclose(Q, -grad, rtol=1e-6, atol=1e-6 * np.abs(Q).max())


@pytest.mark.parametrize("coordinates, obstacles, arcs", [
    ("paper", "three", 1), ("bending", "three", 1), ("paper", "tube", 1),
    ("bending", "tube", 2)])
def test_derivatives_against_central_differences(coordinates, obstacles, arcs):
    robot = Robot.paper(2, coordinates=coordinates, arcs=arcs)
    q = STATE if coordinates == "paper" else np.array([0.3, -0.5, 0.25, 0.4, 0.2, 0.23])
    if arcs > 1:                                # each arc a share of its section (bending)
        q = np.repeat(q.reshape(2, 1, 3) / arcs, arcs, axis=0).ravel()
    rate = np.repeat(RATE.reshape(2, 1, 3), arcs, axis=0).ravel()
    model = _touching_model(robot, q) if obstacles == "three" else None
    if obstacles == "tube":                     # the bent robot's outer half presses the wall
        model = ContactModel(robot, Tube([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], RHO + 0.12),
                             Contact(friction=0.5))
    assert np.abs(model.evaluate(q, rate).gap).min() > 1e-5   # steps of h move < 1e-7 m
    Q, dQ_dq, dQ_dqd, record = model.derivatives(q, rate)
    assert np.allclose(Q, model.generalized_force(q, rate), rtol=1e-14, atol=0)
    assert record.touching.sum() >= 3
    h = 1e-7
    steps = np.eye(robot.n_dof)
    num_q = np.stack([(model.generalized_force(q + h * e, rate)
                       - model.generalized_force(q - h * e, rate)) / (2 * h)
                      for e in steps], axis=-1)
    num_qd = np.stack([(model.generalized_force(q, rate + h * e)
                        - model.generalized_force(q, rate - h * e)) / (2 * h)
                       for e in steps], axis=-1)
    scale = np.abs(num_q).max()
    assert np.abs(dQ_dq - num_q).max() < 1e-6 * scale
    assert np.abs(dQ_dqd - num_qd).max() < 1e-6 * np.abs(num_qd).max()


def test_batches_match_single_states():
    robot = Robot.paper(2)
    model = _touching_model(robot, STATE)
    q = STATE + 0.02 * RNG.normal(size=(2, 3, 6))
    qd = RATE + 0.1 * RNG.normal(size=(2, 3, 6))
    Q, dq, dqd, record = model.derivatives(q, qd)
    assert Q.shape == (2, 3, 6) and dq.shape == (2, 3, 6, 6) and record.gap.shape == (2, 3, 3, 16)
    for i in range(2):
        for j in range(3):
            one = model.derivatives(q[i, j], qd[i, j])
            assert np.allclose(one[0], Q[i, j], rtol=1e-13, atol=1e-12)
            assert np.allclose(one[1], dq[i, j], rtol=1e-12, atol=1e-9)
            assert np.allclose(one[2], dqd[i, j], rtol=1e-12, atol=1e-9)


def test_no_contact_gives_zeros():
    robot = Robot.paper(2)
    model = ContactModel(robot, Plane([0.0, -5.0, 0.0], [0.0, 1.0, 0.0]))
    Q, dq, dqd, record = model.derivatives(STATE, RATE)
    assert np.all(Q == 0.0) and np.all(dq == 0.0) and np.all(dqd == 0.0)
    assert not record.touching.any() and model.potential(STATE) == 0.0


def test_no_obstacles_gives_zeros():
    model = ContactModel(Robot.paper(2), [])
    Q, dq, dqd, record = model.derivatives(STATE, RATE)
    assert np.all(Q == 0.0) and np.all(dq == 0.0) and record.gap.shape == (0, 16)
    assert record.force.shape == (16, 3) and np.all(record.force == 0.0)


def test_the_contact_never_adds_energy():
    """The power Q_c . qd of the contact forces plus the rate of their elastic energy: zero
    without damping and friction, and never positive with them (also where the normal force
    is cut off at zero for a fast separation): an undamped robot's energy plus the contact's
    potential cannot grow."""
    robot = Robot.paper(2)
    obstacles = _touching_model(robot, STATE).obstacles
    h = 1e-7
    for contact, sign in ((Contact(damping=0.0, friction=0.0), 0), (Contact(), -1),
                          (Contact(damping=30.0, friction=0.8), -1)):
        model = ContactModel(robot, obstacles, contact)
        if contact.damping == 30.0:                          # some in, but cut off at zero
            cut = model.evaluate(STATE, RATE)
            assert ((cut.gap < 0) & ~cut.touching).any()
        for qd in (RATE, -RATE, 3.0 * RNG.normal(size=6)):
            power = model.generalized_force(STATE, qd) @ qd
            rate = (model.potential(STATE + h * qd) - model.potential(STATE - h * qd)) / (2 * h)
            scale = abs(power) + abs(rate)
            if sign == 0:
                assert abs(power + rate) < 1e-6 * scale
            else:
                assert power + rate < 1e-6 * scale


# ---- bad input by name ------------------------------------------------------------------------
@pytest.mark.parametrize("make, error, words", [
    (lambda: Plane([0, 0, 0], [0, 0, 0]), ValueError, "Plane.normal must be a nonzero"),
    (lambda: Plane([0, np.nan, 0], [0, 0, 1]), ValueError, "Plane.point must be finite"),
    (lambda: Plane([0, 0], [0, 0, 1]), ValueError, "Plane.point must have shape (3,)"),
    (lambda: Sphere([0, 0, 0], -1.0), ValueError, "Sphere.radius must be > 0"),
    (lambda: Sphere([0, 0, 0], "1"), TypeError, "Sphere.radius must be a real number"),
    (lambda: Cylinder([0, 0, 0], [0, 0, 1], 0.1, length=0.0), ValueError,
     "Cylinder.length must be > 0"),
    (lambda: Cylinder([0, 0, 0], [0, 0, 1], 0.1, length="2"), TypeError, "Cylinder.length"),
    (lambda: Cylinder([0, 0, 0], [np.inf, 0, 1], 0.1), ValueError, "Cylinder.axis"),
    (lambda: Tube([0, 0, 0], [0, 0, 0], 0.1), ValueError, "Tube.axis must be a nonzero"),
    (lambda: Tube([0, 0, 0], [0, 0, 1], math.inf), ValueError, "Tube.radius must be finite"),
    (lambda: Contact(exponent=0.5), ValueError, "Contact.exponent must be >= 1"),
    (lambda: Contact(stiffness=0.0), ValueError, "Contact.stiffness must be > 0"),
    (lambda: Contact(friction=-0.1), ValueError, "Contact.friction must be >= 0"),
    (lambda: Contact(damping=np.nan), ValueError, "Contact.damping must be finite"),
    (lambda: Contact(slip_velocity=0.0), ValueError, "Contact.slip_velocity must be > 0"),
    (lambda: ContactModel(Robot.paper(2), [Plane([0, 0, 0], [0, 0, 1]), 3]), TypeError,
     "obstacles[1] must be a Plane"),
    (lambda: ContactModel(Robot.paper(2), 3), TypeError, "obstacles must be an obstacle"),
    (lambda: ContactModel(Robot.paper(2), [], contact=1.0), TypeError,
     "contact must be a Contact"),
    (lambda: ContactModel("robot", []), TypeError, "robot must be a Robot"),
    (lambda: ContactModel(Robot.paper(2), [], stations_per_arc=0), ValueError,
     "stations_per_arc must be an integer in 1..1000"),
    (lambda: ContactModel(Robot.paper(2), [], stations_per_arc=[3]), ValueError,
     "sequence of 2 such integers"),
    (lambda: ContactModel(Robot.paper(2), [], radius=-0.01), ValueError,
     "radius must be finite and > 0"),
    (lambda: ContactModel(Robot.paper(2), [], radius="big"), TypeError,
     "radius must be a real number"),
    (lambda: ContactModel(Robot.paper(2), []).generalized_force(np.ones(5), np.zeros(6)),
     ValueError, "q must have shape (..., 6)"),
    (lambda: ContactModel(Robot.paper(2), []).derivatives(STATE, [0, 0, np.nan, 0, 0, 0]),
     ValueError, "qd must be finite"),
    (lambda: ContactModel(Robot.paper(2), []).evaluate(-STATE, RATE), ValueError,
     "theta_1 = q[..., 0] must be > 0"),
    (lambda: Sphere([0, 0, 0], 1.0).geometry(np.ones((4, 2))), ValueError,
     "points must have shape (..., 3)"),
    (lambda: Sphere([0, 0, 0], 1.0).geometry(np.ones(3), -0.1), ValueError,
     "radius must be >= 0"),
])
def test_bad_input_is_named(make, error, words):
    with pytest.raises(error) as info:
        make()
    assert words in str(info.value)


# ---- quasi-static balances (no integration) --------------------------------------------------
def _static_balance(robot, model, q0, tensions=None, tol=1e-10):
    """Newton on generalized_forces(q, 0, 0) = Q_c(q, 0) - J_t^T T (tendon tensions T, whose
    J_t is constant in the bending chart), with both analytic Jacobians."""
    zero = np.zeros(robot.n_dof)
    pull = 0.0 if tensions is None else robot.actuator_jacobian(q0).T @ tensions
    q = np.array(q0, dtype=float)
    for _ in range(60):
        Q, dQ_dq, _, _ = model.derivatives(q, zero)
        residual = robot.generalized_forces(q, zero, zero) + pull - Q
        if np.abs(residual).max() < tol:
            return q
        jac = robot.inverse_dynamics_derivatives(q, zero, zero)[0] - dQ_dq
        q = q - np.linalg.solve(jac, residual)
    raise AssertionError(f"no static balance: residual {np.abs(residual).max():.3g}")


def test_a_hanging_robot_puts_on_the_plane_the_weight_its_base_does_not_carry():
    """Base at the top, gravity -z, the plane 0.5 mm above the unloaded rest tip's sphere:
    the tip presses it. The plane's force against an independent balance of the two
    segments' axial springs (virtual work in their lengths L1, L2 alone: the robot stays
    straight), and the plane's force plus the base's reaction equals the weight."""
    down = np.diag([1.0, -1.0, -1.0])                      # the backbone along -z
    robot = Robot.paper(2, coordinates="bending", gravity=(0.0, 0.0, -G), base_rotation=down)
    height = 0.48 + RHO - 5e-4
    model = ContactModel(robot, Plane([0.0, 0.0, -height], [0.0, 0.0, 1.0]))
    q = _static_balance(robot, model, robot.state_from_curvature(0.0, 0.0))
    assert np.abs(q[[0, 1, 3, 4]]).max() < 1e-12            # straight
    record = model.evaluate(q, np.zeros(6))
    assert record.touching.sum() == 1 and record.touching[0, -1]   # the tip only
    plane = record.total[2]
    # independent: f_i = EA (L_i - L0) / L0, dV/dL2: f2 - m2 g / 2 + F = 0,
    # dV/dL1: f1 - (m1 / 2 + m2) g + F = 0, and F = k d^p at the tip's depth L1 + L2
    seg, c = robot.segments[0], model.contact
    EA, L0, m = 15e6 * math.pi * RHO ** 2, 0.24, 0.255

    def mismatch(F):
        L1 = L0 * (1 + ((m / 2 + m) * G - F) / EA)
        L2 = L0 * (1 + (m * G / 2 - F) / EA)
        return F - c.stiffness * max(L1 + L2 + RHO - height, 0.0) ** c.exponent

    expected = optimize.brentq(mismatch, 0.0, 2 * m * G, xtol=1e-15, rtol=1e-15)
    assert seg.radius == RHO and np.isclose(plane, expected, rtol=1e-8, atol=0)
    # the base carries the top of segment 1: its spring force and the half of its weight
    # above its centre; with the plane's force that is the weight
    loads = robot.load_terms(q, np.zeros(6), np.zeros(6))
    base = loads["extension"][2] + m * G / 2
    weight = 2 * m * G
    assert 0.2 * weight < plane < 0.8 * weight
    assert abs(plane + base - weight) < 1e-6 * weight
    assert np.allclose(record.total[:2], 0.0)


def test_default_contact_keeps_the_paper_robot_on_a_plane_within_one_percent_of_its_radius():
    """The paper's robot (gravity -y) straight out over a plane touching its underside at
    rest: under its own weight it settles with every station pressing, the deepest less than
    1% of the radius (the defaults' claim, Contact's docstring)."""
    robot = Robot.paper(2, coordinates="bending")
    model = ContactModel(robot, Plane([0.0, -RHO, 0.0], [0.0, 1.0, 0.0]))
    q = _static_balance(robot, model, robot.state_from_curvature(0.0, 0.0))
    record = model.evaluate(q, np.zeros(6))
    assert record.touching.all()
    assert record.penetration.max() < 0.01 * RHO
    assert 0.0 < record.total[1] < 2 * 0.255 * G           # the base carries the rest


def test_a_tendon_presses_the_tip_on_a_frictionless_wall_as_a_tip_force_would():
    """A tendon bends the robot (no gravity) towards a wall parallel to its rest axis, placed
    5 mm inside the tip's sphere of the free shape: the contact's balance gives the wall
    force F at the tip; the robot's own statics under the same tension and the tip force F
    (Robot.static_equilibrium's tip wrench, -J_tip^T w: another code path) from straight
    reaches the same shape, and there the wall gives F back."""
    robot = Robot([Segment.paper()] * 2, coordinates="bending", gravity=(0.0, 0.0, 0.0),
                  tendons=[Tendon(end_section=1, angle=np.pi / 2, offset=0.02)])
    tension = [100.0]
    free = robot.static_equilibrium(tension)
    wall = Plane([0.0, robot.tip_position(free)[1] + RHO - 5e-3, 0.0], [0.0, -1.0, 0.0])
    model = ContactModel(robot, wall, Contact(friction=0.0))
    q = _static_balance(robot, model, free, tensions=tension, tol=1e-11)
    record = model.evaluate(q, np.zeros(6))
    assert record.touching.sum() == 1 and record.touching[0, -1]   # the tip only
    force = record.total
    assert force[1] < -0.1 and np.all(force[[0, 2]] == 0.0)        # normal to the wall
    pressed = robot.static_equilibrium(tension, tip_wrench=np.concatenate([force, np.zeros(3)]))
    assert np.allclose(pressed, q, rtol=0, atol=1e-10)
    again = model.evaluate(pressed, np.zeros(6)).total
    assert np.isclose(again[1], force[1], rtol=1e-8, atol=0)
