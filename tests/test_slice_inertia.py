"""Rotating slices (lifting A5): Robot(..., slice_inertia="disk"), both charts, both mass
models, both backends, checked against the mpmath reference, whose disk terms come from the
slice frames R(x) = Rot(s, theta x) R_i only (angular velocity vee(dR/dt R^T) by central
differences, I = R diag(R^2/4, R^2/4, R^2/2) R^T), not from the frame-vector form the
derivation uses."""
import numpy as np
import pytest

from ccdyn_gen import Robot, Segment

from . import reference as ref

BACKENDS = ("c", "numpy")
CHARTS = ("paper", "bending")
MASS_MODELS = ("consistent", "paper")


def _robot(model, backend, slice_inertia):
    return Robot([Segment(**s) for s in model["segments"]],
                 gravity=tuple(float(c) for c in model["gravity"]),
                 base_rotation=np.array(model["base_rotation"]),
                 base_position=np.array(model["base_position"]),
                 mass_model=model["mass_model"], backend=backend,
                 coordinates=model["coordinates"], damping_model=model["damping_model"],
                 slice_inertia=slice_inertia)


def _near_straight_state(rng, model, theta):
    """Bending-chart state with every theta_i = theta (0: straight), random rates."""
    N = len(model["segments"])
    ang = rng.uniform(-np.pi, np.pi, N)
    L = np.array([s["rest_length"] for s in model["segments"]]) * rng.uniform(0.8, 1.2, N)
    u = np.column_stack([theta * np.cos(ang), theta * np.sin(ang), L]).ravel()
    return u, rng.normal(size=u.size), rng.normal(size=u.size)


def _close(got, want, scale, tol=1e-9):
    return np.abs(np.asarray(got) - np.asarray(want)).max() <= tol * scale


CASES = [(c, m, b) for c in CHARTS for m in MASS_MODELS for b in BACKENDS]


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("chart, mass_model, backend", CASES)
def test_disk_terms_against_the_reference(chart, mass_model, backend):
    """Each new term (disk minus none: inertia load, H, kinetic energy) within 1e-9 of the
    reference's, scaled by the size of that new term, at random states (random base)."""
    rng = np.random.default_rng([21, CHARTS.index(chart), MASS_MODELS.index(mass_model)])
    model = ref.random_model(rng, 2, mass_model=mass_model, random_base=True, coordinates=chart)
    disk_model = ref.copy_model(model, slice_inertia="disk")
    none, disk = _robot(model, backend, "none"), _robot(model, backend, "disk")
    q, qd, qdd = ref.random_state(rng, model)
    r0 = ref.reference_all(model, q, qd, qdd, dps=20)
    r1 = ref.reference_all(disk_model, q, qd, qdd, dps=20)
    new_inertia = r1["inertia"] - r0["inertia"]
    got_inertia = disk.load_terms(q, qd, qdd)["inertia"] - none.load_terms(q, qd, qdd)["inertia"]
    assert _close(got_inertia, new_inertia, np.abs(new_inertia).max())
    new_H = r1["H"] - r0["H"]
    assert _close(disk.mass_matrix(q) - none.mass_matrix(q), new_H, np.abs(new_H).max())
    new_T = r1["kinetic"] - r0["kinetic"]
    assert abs((disk.energy(q, qd)[0] - none.energy(q, qd)[0]) - new_T) <= 1e-9 * abs(new_T)
    # gravity, elastic terms and the potential do not change; the new terms are not small
    for key in ("gravity", "extension", "bending", "damping"):
        assert np.array_equal(disk.load_terms(q, qd, qdd)[key], none.load_terms(q, qd, qdd)[key])
    assert disk.energy(q, qd)[1] == none.energy(q, qd)[1]
    assert np.abs(new_inertia).max() > 1e-4 * np.abs(r1["inertia"]).max()


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("theta", [0.0, 1e-4, 0.05])
@pytest.mark.parametrize("backend", BACKENDS)
def test_disk_terms_near_straight_bending_chart(backend, theta):
    """At and near straight in the bending chart (series branch, nothing divides by theta)."""
    rng = np.random.default_rng([22, int(theta * 1e4)])
    model = ref.random_model(rng, 2, coordinates="bending")
    disk_model = ref.copy_model(model, slice_inertia="disk")
    none, disk = _robot(model, backend, "none"), _robot(model, backend, "disk")
    u, ud, udd = _near_straight_state(rng, model, theta)
    r0 = ref.reference_all(model, u, ud, udd, dps=20)
    r1 = ref.reference_all(disk_model, u, ud, udd, dps=20)
    new_inertia = r1["inertia"] - r0["inertia"]
    got = disk.load_terms(u, ud, udd)["inertia"] - none.load_terms(u, ud, udd)["inertia"]
    assert _close(got, new_inertia, np.abs(new_inertia).max())
    new_H = r1["H"] - r0["H"]
    assert _close(disk.mass_matrix(u) - none.mass_matrix(u), new_H, np.abs(new_H).max())
    assert np.isfinite(disk.forward_dynamics(u, ud, np.zeros(disk.n_actuators))).all()


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_reference_disk_virtual_work_equals_its_lagrangian():
    """The reference's own two routes agree with disks (consistent mass, fixed base): its
    virtual-work inertia (J_w^T (I alpha + w x I w)) and the nested numerical
    d/dt dT/dqd - dT/dq of its kinetic energy with the rotational part."""
    rng = np.random.default_rng(23)
    model = ref.random_model(rng, 2, slice_inertia="disk")
    q, qd, qdd = ref.random_state(rng, model)
    vw = ref.reference_all(model, q, qd, qdd, dps=16)["inertia"]
    lag = ref.reference_lagrange_inertia(model, q, qd, qdd, dps=16)
    assert np.abs(vw - lag).max() <= 1e-9 * np.abs(vw).max()
    plain = ref.reference_lagrange_inertia(ref.copy_model(model, slice_inertia="none"), q, qd,
                                           qdd, dps=16)
    assert np.abs(plain - lag).max() > 1e-6 * np.abs(vw).max()   # the disks are seen


@pytest.mark.parametrize("chart", CHARTS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_mass_matrix_spd_and_the_disks_add_a_psd_term(chart, backend):
    rng = np.random.default_rng([24, CHARTS.index(chart)])
    none = Robot.paper(4, coordinates=chart, backend=backend)
    disk = none.with_options(slice_inertia="disk")
    for _ in range(3):
        th = rng.uniform(0.05, 2.5, 4)
        q = none.state_from_curvature(th / 0.24, rng.uniform(-3, 3, 4))
        H, H0 = disk.mass_matrix(q), none.mass_matrix(q)
        assert np.array_equal(H, H.T) or np.abs(H - H.T).max() <= 1e-15 * np.abs(H).max()
        assert np.linalg.eigvalsh(H).min() > 0
        assert np.linalg.eigvalsh(H - H0).min() > -1e-12 * np.abs(H - H0).max()
        assert np.abs(H - H0).max() > 0


@pytest.mark.parametrize("chart", CHARTS)
def test_backends_agree_and_batch_axes(chart):
    rng = np.random.default_rng([25, CHARTS.index(chart)])
    c = Robot.paper(3, coordinates=chart, slice_inertia="disk", mass_model="paper")
    n = c.with_options(backend="numpy")
    q = np.array([[c.state_from_curvature(rng.uniform(0.1, 2.0, 3) / 0.24,
                                          rng.uniform(-3, 3, 3)) for _ in range(2)]
                  for _ in range(4)])
    qd, tau = rng.normal(size=q.shape), rng.normal(size=q.shape) * 5
    a, b = c.forward_dynamics(q, qd, tau), n.forward_dynamics(q, qd, tau)
    assert a.shape == q.shape and np.abs(a - b).max() <= 1e-9 * np.abs(a).max()
    single = c.forward_dynamics(q[1, 0], qd[1, 0], tau[1, 0])
    assert np.abs(single - a[1, 0]).max() <= 1e-12 * np.abs(a).max()
    Ec, En = c.energy(q, qd), n.energy(q, qd)
    assert np.allclose(Ec, En, rtol=1e-12)
    # Eq. 40 (columns of ID) gives the same H as the direct mass matrix
    p = c.forward_dynamics(q[0, 0], qd[0, 0], tau[0, 0], method="paper")
    assert np.abs(p - a[0, 0]).max() <= 1e-7 * np.abs(a[0, 0]).max()


@pytest.mark.parametrize("chart", CHARTS)
def test_energy_conserved_with_disks_undamped(chart):
    """Undamped and unactuated, the disks' energy T + V is conserved along the motion
    (integrated by the compiled loop in the robot's own chart, Adams at rtol 1e-11: drift
    4e-9 of max T in the paper chart, 8e-12 in the bending chart); without the disks'
    rotational energy the same trajectory does not conserve it."""
    robot = Robot([Segment.paper(damping=0.0)] * 2, coordinates=chart, backend="c",
                  slice_inertia="disk")
    q0 = robot.state_from_curvature([0.13, 0.5], [-np.pi / 2, 0.3])
    zero = np.zeros(robot.n_dof)
    traj = robot.simulate(q0, zero, 0.05, method="adams", rtol=1e-11, atol=1e-13, chart=chart,
                          t_eval=np.linspace(0, 0.05, 101), progress=False)
    assert traj.status == 0, traj.message
    T, V = robot.energy(traj.q, traj.qd)
    assert np.abs(T + V - (T + V)[0]).max() < 1e-6 * T.max()
    # without the disks' kinetic energy the same trajectory does not conserve energy
    T0, _ = robot.with_options(slice_inertia="none").energy(traj.q, traj.qd)
    assert np.abs(T0 + V - (T0 + V)[0]).max() > 1e-4 * T.max()


def test_power_balance_with_disks_and_damping():
    """dE/dt = qd . (J_act^T tau - tau_dmp) with disks, actuation and damping (bending chart)."""
    robot = Robot.paper(3, coordinates="bending", slice_inertia="disk")
    rng = np.random.default_rng(26)
    for _ in range(3):
        u = robot.state_from_curvature(rng.uniform(0.3, 8, 3), rng.uniform(-3, 3, 3))
        ud, tau = rng.normal(size=u.size) * 0.5, rng.uniform(-10, 10, robot.n_actuators)
        udd = robot.forward_dynamics(u, ud, tau)
        terms = robot.load_terms(u, ud, udd)
        power = ud @ (robot.actuator_jacobian(u).T @ tau - terms["damping"])
        h = 1e-4 / max(1.0, np.abs(ud).max(), np.sqrt(np.abs(udd).max()))
        E = lambda s: sum(robot.energy(u + ud * s + udd * s * s / 2, ud + udd * s))  # noqa
        rate = (8 * (E(h) - E(-h)) - (E(2 * h) - E(-2 * h))) / (12 * h)
        flows = sum(abs(ud @ t) for t in terms.values())
        assert abs(rate - power) < 1e-6 * flows


def test_default_is_none_and_bad_values_raise():
    robot = Robot.paper()
    assert robot.slice_inertia == "none" and robot.params[18] == 0.0
    assert Robot.paper(slice_inertia="disk").params[18] == 1.0
    for bad in ("Disk", "rod", None, 1):
        with pytest.raises(ValueError, match="slice_inertia must be one of"):
            Robot.paper(slice_inertia=bad)


def test_robot_file_and_description_keep_slice_inertia(tmp_path):
    from ccdyn_gen.files.description import robot_description, robot_from_description
    robot = Robot.paper(coordinates="bending", slice_inertia="disk")
    back = Robot.from_file(robot.to_file(tmp_path / "r.toml"))
    assert back.slice_inertia == "disk" and np.array_equal(back.params, robot.params)
    assert robot_from_description(robot_description(robot)).slice_inertia == "disk"
    text = (tmp_path / "r.toml").read_text().replace('slice_inertia = "disk"',
                                                      'slice_inertia = "rod"')
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(ValueError, match=r"bad\.toml: slice_inertia: slice_inertia must be one of"):
        Robot.from_file(tmp_path / "bad.toml")


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_cli_simulate_with_disks(tmp_path):
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-m", "ccdyn_gen", "simulate", "free-fall",
                          "--slice-inertia", "disk", "--duration", "0.02", "--no-figures",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "slice inertia disk" in out.stdout and "status 0" in out.stdout


def _rotating_base_disk_reference(model, q, qd, qdd, omega, alpha, dps=20):
    """The disks' generalized inertia force seen from a base frame rotating with angular
    velocity omega and acceleration alpha (world frame): the reference's slice frames,
    rotated by R(t) (second order in t), differentiated numerically; J_w^T (I alpha + w x I w)
    with w = vee(dR/dt R^T), alpha = vee(d2R/dt2 R^T)."""
    from mpmath import mp, mpf
    ctx = ref._Ctx(dps)
    with mp.workdps(ctx.wp):
        h = ctx.h
        qm, qdm, qddm = ref._to_mp(q), ref._to_mp(qd), ref._to_mp(qdd)
        w, a = [mpf(float(c)) for c in omega], [mpf(float(c)) for c in alpha]
        n = len(qm)

        def world(qq, t):
            phi = [w[k] * t + a[k] * t * t / 2 for k in range(3)]
            rot = lambda v: ref._add(v, ref._cross(phi, v), ref._scale(  # noqa: E731
                mpf(1) / 2, ref._cross(phi, ref._cross(phi, v))))
            return [[tuple(rot(c) for c in fr) for fr in seg]
                    for seg in ref._slice_frames(model, qq, ctx.xs)]
        path = lambda t: [qm[k] + qdm[k] * t + qddm[k] * t * t / 2 for k in range(n)]  # noqa
        Fp, F0, Fm = world(path(h), h), world(qm, 0), world(path(-h), -h)
        dmw = ref._dm_weights(model, qm)
        out = [mpf(0)] * n
        cols = []
        for k in range(n):
            qp, qn = list(qm), list(qm)
            qp[k] += h
            qn[k] -= h
            cols.append((world(qp, 0), world(qn, 0)))
        for i in range(n // 3):
            Rd = mpf(model["segments"][i]["radius"])
            for m_, wt in enumerate(ctx.ws):
                fr = F0[i][m_]
                Rdot = [ref._scale(1 / (2 * h), ref._sub(Fp[i][m_][c], Fm[i][m_][c]))
                        for c in range(3)]
                Rdd = [ref._scale(1 / (h * h), ref._add(Fp[i][m_][c], Fm[i][m_][c],
                                                         ref._scale(-2, fr[c])))
                       for c in range(3)]
                om, al = ref._vee_skew(Rdot, fr), ref._vee_skew(Rdd, fr)
                Iw = ref._disk_inertia_apply(fr, Rd, om)
                torque = ref._add(ref._disk_inertia_apply(fr, Rd, al), ref._cross(om, Iw))
                for k in range(n):
                    Wp, Wn = cols[k]
                    dR = [ref._scale(1 / (2 * h), ref._sub(Wp[i][m_][c], Wn[i][m_][c]))
                          for c in range(3)]
                    out[k] += wt * dmw[i] * ref._dot(ref._vee_skew(dR, fr), torque)
        return np.array([float(v) for v in out])


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("chart", CHARTS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_disks_on_a_rotating_base_against_the_reference(backend, chart):
    """Centrifugal, Coriolis and Euler loads of the disks (base_motion), against the
    reference's slice frames in the rotating frame."""
    rng = np.random.default_rng([27, CHARTS.index(chart)])
    model = ref.random_model(rng, 2, random_base=True, coordinates=chart)
    none, disk = _robot(model, backend, "none"), _robot(model, backend, "disk")
    q, qd, qdd = ref.random_state(rng, model)
    omega, alpha = rng.normal(size=3) * 2, rng.normal(size=3) * 3
    motion = np.r_[omega, alpha, 0, 0, 0]
    want = _rotating_base_disk_reference(ref.copy_model(model, slice_inertia="disk"), q, qd, qdd,
                                         omega, alpha)
    got = (disk.load_terms(q, qd, qdd, base_motion=motion)["inertia"]
           - none.load_terms(q, qd, qdd, base_motion=motion)["inertia"])
    assert _close(got, want, np.abs(want).max())
    fixed = disk.load_terms(q, qd, qdd)["inertia"] - none.load_terms(q, qd, qdd)["inertia"]
    assert np.abs(fixed - want).max() > 1e-3 * np.abs(want).max()
