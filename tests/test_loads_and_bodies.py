"""Tip payload, tip wrench and a moving base, both charts, both
backends, checked against positions only: numerical differentiation of the payload's and the
tip frame's world pose (the robot's own kinematics, no dynamics) and of the slice positions
of the independent mpmath reference in a moving base frame."""
import numpy as np
import pytest
from mpmath import mp, mpf

from ccdyn_gen import Robot, Segment

from . import reference as ref

BACKENDS = ("c", "numpy")
CHARTS = ("paper", "bending")


def _robot(backend, coordinates, **options):
    rng = np.random.default_rng(3)
    segs = [Segment(radius=0.03, rest_length=0.24 * rng.uniform(0.8, 1.2), youngs_modulus=15e6,
                    bending_stiffness=0.25, mass=0.255 * rng.uniform(0.5, 2), damping=0.05)
            for _ in range(3)]
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Robot(segs, backend=backend, coordinates=coordinates, mass_model="consistent",
                 base_rotation=Q * np.sign(np.linalg.det(Q)), base_position=rng.normal(size=3),
                 **options)


def _state(robot, rng, theta=None):
    N = robot.n_segments
    th = rng.uniform(0.3, 2.0, N) if theta is None else np.full(N, theta)
    q = robot.state_from_curvature(th / 0.24, rng.uniform(-3, 3, N))
    return q, rng.normal(size=q.size) * 0.5, rng.normal(size=q.size) * 0.5


def _d(f, q, h=1e-6):
    """Central-difference Jacobian of f (array-valued) at q."""
    cols = [(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(q.size)]
    return np.stack(cols, axis=-1)


def _path_acceleration(f, q, qd, qdd, h=1e-4):
    """d^2/dt^2 f(q + qd t + qdd t^2/2) at t = 0 (second central difference)."""
    at = lambda t: f(q + qd * t + qdd * t * t / 2)  # noqa: E731
    return (at(h) - 2 * at(0.0) + at(-h)) / (h * h)


def _vee(W):
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


@pytest.mark.parametrize("theta", [None, 1e-4])
@pytest.mark.parametrize("coordinates", CHARTS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_tip_payload_is_a_point_mass_at_the_tip(backend, coordinates, theta):
    """GF, H, T and V with a payload minus without = those of a point mass m_p moving with the
    payload's position p(q) (finite differences of Robot.payload_position)."""
    if coordinates == "paper" and theta == 1e-4:
        pytest.skip("near straight: the paper chart's H is ill-conditioned for differences")
    m_p, o = 0.15, np.array([0.01, -0.02, 0.04])
    bare, loaded = _robot(backend, coordinates), _robot(backend, coordinates, tip_mass=m_p,
                                                        tip_offset=o)
    rng = np.random.default_rng(7)
    q, qd, qdd = _state(bare, rng, theta)
    pos = loaded.payload_position
    J = _d(pos, q)
    a = _path_acceleration(pos, q, qd, qdd)
    g = np.asarray(bare.gravity)
    want = m_p * J.T @ (a - g)
    got = loaded.generalized_forces(q, qd, qdd) - bare.generalized_forces(q, qd, qdd)
    scale = m_p * np.abs(J.T) @ (np.abs(a) + np.abs(g))
    assert np.all(np.abs(got - want) <= 1e-5 * scale + 1e-12), (got, want)
    dH = loaded.mass_matrix(q) - bare.mass_matrix(q)
    assert np.allclose(dH, m_p * J.T @ J, rtol=1e-6, atol=1e-9 * np.abs(dH).max())
    (T1, V1), (T0, V0) = loaded.energy(q, qd), bare.energy(q, qd)
    v = J @ qd
    assert T1 - T0 == pytest.approx(0.5 * m_p * v @ v, rel=1e-6)
    assert V1 - V0 == pytest.approx(-m_p * g @ pos(q), rel=1e-10, abs=1e-12)
    # the load terms add up, and the payload's weight is in the gravity term
    terms = loaded.load_terms(q, qd, qdd)
    assert np.allclose(sum(terms.values()), loaded.generalized_forces(q, qd, qdd), rtol=1e-12,
                       atol=1e-10)
    assert np.allclose(terms["gravity"] - bare.load_terms(q, qd, qdd)["gravity"],
                       -m_p * J.T @ g, rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("coordinates", CHARTS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_tip_wrench_enters_as_minus_J_tip_transpose_w(backend, coordinates):
    robot = _robot(backend, coordinates, tip_mass=0.1)
    rng = np.random.default_rng(8)
    q, qd, qdd = _state(robot, rng)
    w = rng.normal(size=6) * [2, 2, 2, 0.2, 0.2, 0.2]
    from ccdyn_gen.backends.numpy import recursion

    def tip(qq):
        return recursion.tip_frame(qq, robot.params)
    Jp = _d(lambda qq: tip(qq)[0], q)
    R0 = tip(q)[1]
    dR = _d(lambda qq: tip(qq)[1].ravel(), q).reshape(3, 3, -1)
    Jw = np.stack([_vee(dR[:, :, k] @ R0.T) for k in range(q.size)], axis=-1)
    J_tip = np.vstack([Jp, Jw])
    got = robot.generalized_forces(q, qd, qdd, tip_wrench=w) - robot.generalized_forces(q, qd, qdd)
    assert np.allclose(got, -J_tip.T @ w, rtol=1e-6, atol=1e-8)
    terms = robot.load_terms(q, qd, qdd, tip_wrench=w)
    assert np.allclose(terms["external"], got, rtol=1e-10, atol=1e-12)
    assert np.allclose(sum(terms.values()), robot.generalized_forces(q, qd, qdd, tip_wrench=w))
    # the equation of motion: FD and ID with the same wrench are inverse
    tau = rng.uniform(-10, 10, robot.n_actuators)
    acc = robot.forward_dynamics(q, qd, tau, tip_wrench=w)
    assert np.allclose(robot.inverse_dynamics(q, qd, acc, tip_wrench=w), tau, rtol=1e-8,
                       atol=1e-8)
    # a static check: a horizontal straight segment with a tip mass feels its weight
    one = Robot([Segment.paper()], coordinates="bending", backend=backend, tip_mass=0.2)
    u = np.array([0.0, 0.0, 0.24])
    gf = one.load_terms(u, np.zeros(3), np.zeros(3))["gravity"]
    g = 9.8067
    # dp_tip/dty at straight = L/2 (-y direction bends with ty): weight of the segment (M L / 6
    # moment arm of the distributed mass) and of the tip mass (m L / 2)
    assert gf[1] == pytest.approx(g * (0.255 * 0.24 / 6 + 0.2 * 0.24 / 2), rel=1e-12)


@pytest.mark.parametrize("coordinates", CHARTS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_uniformly_accelerated_base_is_gravity(backend, coordinates):
    """Equivalence principle: a base accelerating at a0 (no rotation) is gravity g - a0."""
    robot = _robot(backend, coordinates, tip_mass=0.1, tip_offset=[0, 0.01, 0.02])
    rng = np.random.default_rng(9)
    q, qd, qdd = _state(robot, rng)
    a0 = np.array([1.0, -2.0, 3.0])
    moving = robot.generalized_forces(q, qd, qdd, base_motion=np.r_[0, 0, 0, 0, 0, 0, a0])
    heavy = robot.with_options(gravity=tuple(np.asarray(robot.gravity) - a0))
    assert np.allclose(moving, heavy.generalized_forces(q, qd, qdd), rtol=1e-12, atol=1e-10)
    tau = rng.uniform(-10, 10, robot.n_actuators)
    assert np.allclose(robot.forward_dynamics(q, qd, tau, base_motion=np.r_[np.zeros(6), a0]),
                       heavy.forward_dynamics(q, qd, tau), rtol=1e-10, atol=1e-10)


def _moving_base_reference(model, q, qd, qdd, omega, alpha, dps=20):
    """Inertia + gravity generalized forces of the reference's slices seen from a base frame
    rotating with angular velocity omega and acceleration alpha (world frame, base point
    fixed): world positions R(t) R_0^T (p(x; q(t)) - p_0) + p_0, differentiated numerically."""
    ctx = ref._Ctx(dps)
    with mp.workdps(ctx.wp):
        h = ctx.h
        qm, qdm, qddm = ref._to_mp(q), ref._to_mp(qd), ref._to_mp(qdd)
        p0 = ref._mpvec(model["base_position"])
        w, a = [mpf(float(c)) for c in omega], [mpf(float(c)) for c in alpha]
        n = len(qm)

        def rot(t):   # I + [phi]x + 1/2 [phi]x^2 with phi = w t + a t^2 / 2 (to second order)
            phi = [w[k] * t + a[k] * t * t / 2 for k in range(3)]
            return lambda v: ref._add(v, ref._cross(phi, v),
                                      ref._scale(mpf(1) / 2, ref._cross(phi, ref._cross(phi, v))))

        def world(qq, t):
            pts, _ = ref._chain(model, qq, ctx.xs)
            R = rot(t)
            return [[ref._add(p0, R(ref._sub(pt, p0))) for pt in seg] for seg in pts]
        path = lambda t: [qm[k] + qdm[k] * t + qddm[k] * t * t / 2 for k in range(n)]  # noqa
        Pp, P0, Pm = world(path(h), h), world(qm, 0), world(path(-h), -h)
        g = ref._mpvec(model["gravity"])
        out = [mpf(0)] * n
        dmw = ref._dm_weights(model, qm)
        for k in range(n):
            qp, qn = list(qm), list(qm)
            qp[k] += h
            qn[k] -= h
            Wp, Wn = world(qp, 0), world(qn, 0)
            for i in range(n // 3):
                for m_, wt in enumerate(ctx.ws):
                    Jk = ref._scale(1 / (2 * h), ref._sub(Wp[i][m_], Wn[i][m_]))
                    acc = ref._scale(1 / (h * h), ref._add(Pp[i][m_], Pm[i][m_],
                                                           ref._scale(-2, P0[i][m_])))
                    out[k] += wt * dmw[i] * ref._dot(Jk, ref._sub(acc, g))
        return np.array([float(v) for v in out])


@pytest.mark.parametrize("coordinates", CHARTS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_rotating_base_against_the_reference(backend, coordinates):
    """A base rotating about its base point (centrifugal, Coriolis and Euler loads), against
    the mpmath reference's slice positions in the rotating frame."""
    rng = np.random.default_rng([10, CHARTS.index(coordinates)])
    model = ref.copy_model(ref.random_model(rng, 2, random_base=True), coordinates=coordinates)
    robot = Robot([Segment(**s) for s in model["segments"]], backend=backend,
                  coordinates=coordinates, gravity=tuple(model["gravity"]),
                  base_rotation=model["base_rotation"], base_position=model["base_position"])
    q, qd, qdd = ref.random_state(rng, model)
    omega, alpha = rng.normal(size=3) * 2, rng.normal(size=3) * 3
    want = _moving_base_reference(model, q, qd, qdd, omega, alpha)
    inertial = robot.load_terms(q, qd, qdd, base_motion=np.r_[omega, alpha, 0, 0, 0])
    got = inertial["inertia"] + inertial["gravity"]
    assert np.allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    # and it is not the fixed-base answer
    fixed = robot.load_terms(q, qd, qdd)
    assert np.abs(fixed["inertia"] + fixed["gravity"] - want).max() > 1e-3 * np.abs(want).max()


def test_power_balance_with_a_tip_wrench():
    """dE/dt = qd . (J_act^T tau + J_tip^T w - tau_dmp) (payload on, bending chart)."""
    robot = _robot("c", "bending", tip_mass=0.2, tip_offset=[0.0, 0.0, 0.03])
    rng = np.random.default_rng(11)
    for _ in range(5):
        q, qd, _ = _state(robot, rng)
        tau, w = rng.uniform(-10, 10, robot.n_actuators), rng.normal(size=6)
        qdd = robot.forward_dynamics(q, qd, tau, tip_wrench=w)
        terms = robot.load_terms(q, qd, qdd, tip_wrench=w)
        power = qd @ (robot.actuator_jacobian(q).T @ tau - terms["external"] - terms["damping"])
        h = 1e-4 / max(1.0, np.abs(qd).max(), np.sqrt(np.abs(qdd).max()))
        E = lambda s: sum(robot.energy(q + qd * s + qdd * s * s / 2, qd + qdd * s))  # noqa
        rate = (8 * (E(h) - E(-h)) - (E(2 * h) - E(-2 * h))) / (12 * h)
        flows = sum(abs(qd @ t) for t in terms.values())
        assert abs(rate - power) < 1e-6 * flows


def test_energy_conserved_with_a_payload_undamped():
    from scipy.integrate import solve_ivp
    robot = Robot([Segment.paper(damping=0.0)] * 2, coordinates="bending", backend="c",
                  tip_mass=0.1, tip_offset=[0.02, 0.0, 0.03])
    u0 = robot.state_from_curvature(0.13, -np.pi / 2)
    n = robot.n_dof
    zero = np.zeros(n)
    sol = solve_ivp(lambda t, y: np.r_[y[n:], robot.forward_dynamics(y[:n], y[n:], zero)],
                    (0, 0.1), np.r_[u0, zero], method="DOP853", rtol=1e-10, atol=1e-12,
                    t_eval=np.linspace(0, 0.1, 201))
    T, V = robot.energy(sol.y[:n].T, sol.y[n:].T)
    assert np.abs(T + V - (T + V)[0]).max() < 1e-6 * T.max()


@pytest.mark.parametrize("bad,match", [
    (dict(tip_mass=-0.1), "tip_mass must be >= 0"), (dict(tip_mass=np.nan), "tip_mass must be finite"),
    (dict(tip_offset=[0, 1]), r"tip_offset must have shape \(3,\)")])
def test_bad_payload_is_rejected(bad, match):
    with pytest.raises(ValueError, match=match):
        Robot.paper(**bad)


@pytest.mark.parametrize("backend", BACKENDS)
def test_bad_wrench_and_base_motion_are_rejected(backend):
    robot = Robot.paper(backend=backend)
    q = robot.state_from_curvature(0.5, 0.0)
    z = np.zeros(6)
    with pytest.raises(ValueError, match=r"tip_wrench must have shape \(\.\.\., 6\)"):
        robot.generalized_forces(q, z, z, tip_wrench=np.zeros(3))
    with pytest.raises(ValueError, match="base_motion must be finite"):
        robot.forward_dynamics(q, z, z, base_motion=[np.nan] + [0] * 8)
    with pytest.raises(ValueError, match="cannot broadcast"):
        robot.generalized_forces(q, z, z, tip_wrench=np.zeros((2, 6)), base_motion=np.zeros((3, 9)))
    batch = robot.generalized_forces(q, z, z, tip_wrench=np.zeros((4, 6)))
    assert batch.shape == (4, 6) and np.allclose(batch, robot.generalized_forces(q, z, z))


# ------------------------------------------------------------------ robot files, simulate, CLI

def test_robot_files_round_trip_and_the_paper_file(tmp_path):
    from ccdyn_gen.files.robotfile import PAPER_FILE
    assert np.array_equal(Robot.from_file(PAPER_FILE, backend="numpy").params,
                          Robot.paper(backend="numpy").params)
    robot = Robot.paper(arcs=[2, 3], tip_mass=0.1, tip_offset=[0, 0, 0.01], coordinates="bending",
                        damping_model="isotropic", backend="numpy")
    back = Robot.from_file(robot.to_file(tmp_path / "r.toml"), backend="numpy")
    assert np.array_equal(back.params, robot.params) and back.arcs == (2, 3)
    assert (back.coordinates, back.damping_model) == ("bending", "isotropic")


@pytest.mark.parametrize("edit,match", [
    (("mass = 0.255", "mass = -1"), r"sections\[0\]\.mass: must be > 0"),
    (("[tip]\nmass = 0.0", "[tip]\nmass = -2.0"), r"tip\.mass: .*must be >= 0"),
    (("arcs = 1", "arcs = 0"), r"arcs: arcs must be an integer >= 1"),
    (("arcs = 1", "arcz = 1"), r"arcz: unknown key"),
    (("damping = 0.05", "dumping = 0.05"), r"sections\[0\]\.dumping: unknown key"),
    (("radius = 0.0325", ""), r"sections\[0\]\.radius: missing"),
    (('coordinates = "paper"', 'coordinates = "polar"'), r"coordinates: coordinates must be"),
    (("gravity = [0.0, -9.8067, 0.0]", "gravity = [0.0, -9.8067"), "not valid TOML")])
def test_robot_file_errors_name_the_file_the_key_and_the_rule(tmp_path, edit, match):
    from ccdyn_gen.files.robotfile import PAPER_FILE
    path = tmp_path / "bad.toml"
    path.write_text(PAPER_FILE.read_text().replace(*edit, 1))
    with pytest.raises(ValueError, match=match) as info:
        Robot.from_file(path)
    assert str(path) in str(info.value)


def test_simulate_with_a_tip_wrench():
    """A constant downward tip force sags the robot further; a callable one too (both in the
    compiled loop; tests/test_simulate_loads.py compares it with solve_ivp)."""
    from ccdyn_gen import paper_case
    robot, u0, ud0, tau = paper_case("straight-sag")
    free = robot.simulate(u0, ud0, 0.3, actuation=tau, progress=False)
    pushed = robot.simulate(u0, ud0, 0.3, actuation=tau, tip_wrench=[0, -1.0, 0, 0, 0, 0],
                            progress=False)
    assert pushed.status == 0 and pushed.solver["integrator"] == "compiled"
    assert pushed.q[-1, 1] < free.q[-1, 1] - 0.01
    ramp = robot.simulate(u0, ud0, 0.05, actuation=tau, progress=False,
                          tip_wrench=lambda t, q, qd: [0, -t, 0, 0, 0, 0])
    assert ramp.status == 0 and ramp.solver["loads"] == {"tip_wrench": "callable"}


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_cli_simulate_with_a_robot_file_and_a_tip_load(tmp_path):
    import subprocess
    import sys
    from ccdyn_gen.files.robotfile import PAPER_FILE
    out = subprocess.run([sys.executable, "-m", "ccdyn_gen", "simulate", "straight-sag",
                          "--robot", str(PAPER_FILE), "--tip-mass", "0.05", "--tip-force",
                          "0,-0.2,0", "--duration", "0.05", "--no-figures", "--out",
                          str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "bending chart" in out.stdout and "status 0" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "ccdyn_gen", "simulate", "--tip-force", "1,2",
                          "--out", str(tmp_path)], capture_output=True, text=True)
    assert bad.returncode != 0 and "FX,FY,FZ" in bad.stderr
