"""Axial damping (docs/model.md, Damping models): Segment(axial_damping=c_a), a Kelvin-Voigt
damper on the axial strain, D_ax = c_a Ldot^2 / (2 L0), added to either damping model in
either chart.

Against the independent reference (tests/reference.py, its own formula), both charts, both
damping models, both backends; the power balance dE/dt = -2 D_ax along a simulation of the
compiled loop; the analytic derivatives against finite differences; sections of several arcs;
robot files, descriptions, validation, the quadrature baseline; and that the default 0 leaves
every result bit for bit what it was before the term existed (tests/data/zero_axial_damping.npz,
recorded at the commit before it).
"""
import dataclasses
import functools
import platform
import warnings
from pathlib import Path

import numpy as np
import pytest

from ccdyn_gen import Robot, Segment
from ccdyn_gen.files.description import robot_description, robot_from_description

from . import reference as ref

CHARTS = ("paper", "bending")
DAMPING_MODELS = ("paper", "isotropic")
BACKENDS = ("c", "numpy")
TOL = 1e-9
RECORDED = Path(__file__).with_name("data") / "zero_axial_damping.npz"


def make_robot(model, backend, **options):
    return Robot([Segment(**s) for s in model["segments"]],
                 gravity=tuple(float(c) for c in model["gravity"]),
                 base_rotation=np.array(model["base_rotation"]),
                 base_position=np.array(model["base_position"]),
                 mass_model=model["mass_model"], backend=backend,
                 coordinates=model["coordinates"], damping_model=model["damping_model"],
                 **options)


def arc_lengths(chart, q):
    """L_i (..., N) in a chart: theta r (paper) or L (bending)."""
    q = np.asarray(q)
    return q[..., 2::3] if chart == "bending" else q[..., 0::3] * q[..., 1::3]


def arc_length_rates(chart, q, qd):
    q, qd = np.asarray(q), np.asarray(qd)
    if chart == "bending":
        return qd[..., 2::3]
    return qd[..., 0::3] * q[..., 1::3] + q[..., 0::3] * qd[..., 1::3]


def axial_dissipation(robot, q, qd):
    """sum_i c_a Ldot_i^2 / (2 L0_i), from the definition."""
    ca = np.array([s.axial_damping for s in robot.segments])
    L0 = np.array([s.rest_length for s in robot.segments])
    Ld = arc_length_rates(robot.coordinates, q, qd)
    return (ca * Ld ** 2 / (2 * L0)).sum(axis=-1)


# ------------------------------------------------------------------ against the reference

@functools.lru_cache(maxsize=None)
def reference_case(chart, damping_model, j):
    rng = np.random.default_rng([CHARTS.index(chart), DAMPING_MODELS.index(damping_model), j, 77])
    model = ref.random_model(rng, 2, random_base=j == 1, coordinates=chart,
                             damping_model=damping_model)
    for seg in model["segments"]:
        seg["axial_damping"] = float(rng.uniform(0.5, 5.0))
    q, qd, qdd = ref.random_state(rng, model)
    tau = rng.uniform(-20, 20, q.shape)
    return model, q, qd, qdd, tau, ref.reference_all(model, q, qd, qdd, tau_act=tau)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("damping_model", DAMPING_MODELS)
@pytest.mark.parametrize("chart", CHARTS)
@pytest.mark.parametrize("j", [0, 1])
def test_against_the_reference(chart, damping_model, backend, j):
    model, q, qd, qdd, tau, R = reference_case(chart, damping_model, j)
    robot = make_robot(model, backend)
    terms = robot.load_terms(q, qd, qdd)
    # the axial part by its own formula, for the size of the damping entries
    ca = np.array([s["axial_damping"] for s in model["segments"]])
    L0 = np.array([s["rest_length"] for s in model["segments"]])
    force = ca * arc_length_rates(chart, q, qd) / L0
    axial = np.zeros_like(q)
    if chart == "bending":
        axial[2::3] = force
    else:
        axial[0::3], axial[1::3] = force * q[1::3], force * q[0::3]
    size = np.abs(R["damping"]) + 2 * np.abs(axial) + 1e-20 * np.abs(R["damping"]).max()
    assert np.all(np.abs(terms["damping"] - R["damping"]) <= TOL * size), (
        terms["damping"], R["damping"])
    # the damping load is dD/dqd, and qd . tau_dmp = 2 D with the reference's D
    assert abs(qd @ terms["damping"] - 2 * R["dissipation"]) <= TOL * abs(qd) @ size
    scale = sum(np.abs(R[k]) for k in ("inertia", "gravity", "extension", "bending", "damping"))
    assert np.all(np.abs(robot.generalized_forces(q, qd, qdd) - R["tau_load"]) <= TOL * scale)
    # forward dynamics: the accelerations, in the metric of H (as test_reference_agreement)
    d = np.sqrt(np.diag(R["H"]))
    got = robot.forward_dynamics(q, qd, tau)
    err = np.linalg.norm((got - R["qdd_fd"]) * d) / np.linalg.norm(R["qdd_fd"] * d)
    assert err < 1e-8


def test_reference_axial_dissipation_is_its_definition():
    """The reference's D includes c_a Ldot^2 / (2 L0) (and nothing else with c = 0)."""
    model, q, qd, qdd, tau, _ = reference_case("bending", "isotropic", 0)
    model = ref.copy_model(model, segments=[{**s, "damping": 0.0} for s in model["segments"]])
    R = ref.reference_all(model, q, qd, qdd)
    robot = make_robot(model, "numpy")
    want = axial_dissipation(robot, q, qd)
    assert abs(R["dissipation"] - want) <= 1e-12 * want


# ------------------------------------------------------------------ power balance

def _released(chart, backend="c", damping=0.0, axial_damping=3.0, arcs=1):
    robot = Robot([Segment.paper(damping=damping, axial_damping=axial_damping)] * 2,
                  coordinates=chart, damping_model="isotropic", backend=backend, arcs=arcs)
    # bent and stretched by 1 %: the axial mode rings (period ~ 4 ms) and decays
    n = robot.n_segments
    L = np.full(n, 1.01 * robot.segments[0].rest_length)
    th = np.full(n, 0.4 / arcs)
    ph = np.full(n, 0.3)
    if chart == "paper":
        q = np.ravel(np.stack([th, L / th, ph], -1))
    else:
        q = np.ravel(np.stack([th * np.cos(ph), th * np.sin(ph), L], -1))
    return robot, q


@pytest.mark.parametrize("chart", CHARTS)
def test_energy_decreases_at_the_axial_dissipation_rate(chart):
    """No other damping, no actuation: E(t) + int_0^t 2 D_ax dt = E(0) along a simulation
    (compiled loop, tight tolerances), and dE/dt = -2 D_ax along it."""
    robot, q0 = _released(chart)
    t = np.linspace(0.0, 0.02, 4001)
    traj = robot.simulate(q0, np.zeros_like(q0), 0.02, t_eval=t, rtol=1e-11, atol=1e-13,
                          chart=chart)
    assert traj.success and traj.solver["integrator"] == "compiled", (traj.status, traj.solver)
    T, V = robot.energy(traj.q, traj.qd)
    E = T + V
    D = axial_dissipation(robot, traj.q, traj.qd)
    # the dissipated power is what the damping load does: qd . tau_dmp = 2 D_ax
    tau_dmp = robot.load_terms(traj.q, traj.qd, np.zeros_like(traj.q))["damping"]
    power = np.einsum("ki,ki->k", traj.qd, tau_dmp)
    assert np.allclose(power, 2 * D, rtol=1e-12, atol=1e-12 * (2 * D).max())
    # integrated: Simpson's rule on the 5 us grid (pairs of steps)
    h = t[1] - t[0]
    P = 2 * D
    lost = np.concatenate([[0.0], np.cumsum(h / 3 * (P[:-2:2] + 4 * P[1:-1:2] + P[2::2]))])
    dissipated = lost[-1]
    assert dissipated > 0.05 * (E[0] - E.min())      # the damper does take energy out
    balance = E[::2] + lost - E[0]
    assert np.abs(balance).max() < 1e-5 * dissipated, np.abs(balance).max() / dissipated
    # pointwise: central differences of E against -2 D_ax
    rate = (E[2:] - E[:-2]) / (2 * h)
    assert np.abs(rate + 2 * D[1:-1]).max() < 1e-3 * (2 * D).max()


@pytest.mark.parametrize("ca", [2.0, 7.0])
def test_damping_ratio_of_the_axial_mode(ca):
    """One straight segment, no gravity, stretched and released: it rings at
    omega = sqrt(k / m_eff), k = E A / L0, m_eff = M / 3, and decays with the damping ratio
    zeta = c_a / (2 L0 sqrt(k m_eff)) = c_a omega / (2 E A) (docs/model.md, Damping models),
    measured by the logarithmic decrement over the simulated peaks."""
    seg = Segment.paper(damping=0.0, axial_damping=ca)
    robot = Robot([seg], coordinates="bending", gravity=(0.0, 0.0, 0.0), backend="c")
    EA = seg.youngs_modulus * np.pi * seg.radius ** 2
    k, m_eff = EA / seg.rest_length, seg.mass / 3
    omega = np.sqrt(k / m_eff)
    zeta = ca / (2 * seg.rest_length * np.sqrt(k * m_eff))
    assert np.isclose(zeta, ca * omega / (2 * EA), rtol=1e-14)
    t = np.linspace(0.0, 0.04, 40001)
    traj = robot.simulate([0.0, 0.0, 1.01 * seg.rest_length], None, 0.04, t_eval=t,
                          rtol=1e-11, atol=1e-14)
    assert traj.success and np.abs(traj.q[:, :2]).max() < 1e-12    # stays straight
    x = traj.q[:, 2] - seg.rest_length
    peaks = [i for i in range(1, len(x) - 1) if x[i] > x[i - 1] and x[i] >= x[i + 1]]
    delta = np.log(x[peaks[0]] / x[peaks[-1]]) / (len(peaks) - 1)
    measured = delta / np.sqrt(4 * np.pi ** 2 + delta ** 2)
    period = (t[peaks[-1]] - t[peaks[0]]) / (len(peaks) - 1)
    assert np.isclose(measured, zeta, rtol=2e-3), (measured, zeta)
    assert np.isclose(period, 2 * np.pi / (omega * np.sqrt(1 - zeta ** 2)), rtol=1e-3)


@pytest.mark.parametrize("chart", CHARTS)
def test_compiled_loop_runs_with_axial_damping(chart):
    """simulate's compiled loop (CVODE) with axial damping on top of the isotropic model, arcs
    = 2, both charts (a paper-chart robot is integrated in the bending chart by default)."""
    robot, q0 = _released(chart, damping=0.05, arcs=2)
    traj = robot.simulate(q0, None, 0.05)
    assert traj.success and traj.solver["integrator"] == "compiled" and traj.n_steps > 0
    assert np.isfinite(traj.q).all() and traj.robot["segments"][0]["axial_damping"] == 3.0


# ------------------------------------------------------------------ derivatives

@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("damping_model", DAMPING_MODELS)
@pytest.mark.parametrize("chart", CHARTS)
def test_forward_dynamics_derivatives_against_finite_differences(chart, damping_model, backend):
    """With c_a > 0 (and bending angles on both sides of the bending chart's series switch at
    theta = 2), against the 6th-order differences of tests/test_derivatives.py, column by
    column."""
    from .test_derivatives import check_forward_dynamics, check_inverse_dynamics
    rng = np.random.default_rng([CHARTS.index(chart), DAMPING_MODELS.index(damping_model), 5])
    model = ref.random_model(rng, 2, coordinates=chart, damping_model=damping_model)
    for seg in model["segments"]:
        seg["axial_damping"] = float(rng.uniform(2.0, 8.0))
    q, qd, _ = ref.random_state(rng, model)
    tau = rng.uniform(-20, 20, q.shape)
    robot = make_robot(model, backend)
    # the axial damping must show in d qdd / d qd (it is linear in qd)
    off = make_robot(ref.copy_model(model, segments=[{**s, "axial_damping": 0.0}
                                                     for s in model["segments"]]), backend)
    dqd, dqd_off = (r.forward_dynamics_derivatives(q, qd, tau)[1] for r in (robot, off))
    assert np.abs(dqd - dqd_off).max() > 1e-3 * np.abs(dqd).max()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_inverse_dynamics(robot, q, qd, robot.forward_dynamics(q, qd, tau))
        check_forward_dynamics(robot, q, qd, tau)


@pytest.mark.parametrize("damping_model", DAMPING_MODELS)
@pytest.mark.parametrize("chart", CHARTS)
def test_inverse_dynamics_derivative_by_qd_has_the_axial_term(chart, damping_model):
    """d tau_load / d qd gains exactly d^2 D_ax / d qd^2 (both backends agree)."""
    rng = np.random.default_rng([CHARTS.index(chart), DAMPING_MODELS.index(damping_model), 6])
    model = ref.random_model(rng, 2, coordinates=chart, damping_model=damping_model)
    q, qd, qdd = ref.random_state(rng, model)
    on = ref.copy_model(model, segments=[{**s, "axial_damping": 4.0} for s in model["segments"]])
    for backend in BACKENDS:
        d_on = make_robot(on, backend).inverse_dynamics_derivatives(q, qd, qdd)[1]
        d_off = make_robot(model, backend).inverse_dynamics_derivatives(q, qd, qdd)[1]
        want = np.zeros((6, 6))
        for i, seg in enumerate(on["segments"]):
            s = slice(3 * i, 3 * i + 3)
            grad = (np.array([0.0, 0.0, 1.0]) if chart == "bending"
                    else np.array([q[3 * i + 1], q[3 * i], 0.0]))     # dLdot / dqd_i
            want[s, s] = 4.0 / seg["rest_length"] * np.outer(grad, grad)
        assert np.allclose(d_on - d_off, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())


# ------------------------------------------------------------------ sections of several arcs

@pytest.mark.parametrize("k", [2, 3])
def test_split_keeps_the_axial_damping_of_the_section(k):
    """Segment.split gives every arc the section's c_a, so that a section stretched uniformly
    (each arc's Ldot = Ldot/k) dissipates c_a Ldot^2 / (2 L0) and carries c_a Ldot / L0."""
    seg = Segment.paper(axial_damping=2.5)
    assert all(a.axial_damping == 2.5 for a in seg.split(k))
    one = Robot([seg], coordinates="bending", damping_model="isotropic", backend="numpy")
    many = Robot([seg], coordinates="bending", damping_model="isotropic", backend="numpy",
                 arcs=k)
    L, Ld = 0.25, 0.7
    q1, qd1 = np.array([0.0, 0.0, L]), np.array([0.0, 0.0, Ld])
    qk, qdk = np.tile([0.0, 0.0, L / k], k), np.tile([0.0, 0.0, Ld / k], k)
    p1 = qd1 @ one.load_terms(q1, qd1, 0 * q1)["damping"]
    pk = qdk @ many.load_terms(qk, qdk, 0 * qk)["damping"]
    want = 2 * 2.5 * Ld ** 2 / (2 * seg.rest_length) + 2 * 0.05 * 0.0   # straight: kdot = 0
    assert np.isclose(p1, want, rtol=1e-14) and np.isclose(pk, want, rtol=1e-14)
    force = many.load_terms(qk, qdk, 0 * qk)["damping"][2::3]
    assert np.allclose(force, 2.5 * Ld / seg.rest_length, rtol=1e-14)


# ------------------------------------------------------------------ files, validation, baseline

def test_robot_file_round_trip(tmp_path):
    robot = Robot([Segment.paper(axial_damping=1.25), Segment.paper()], coordinates="bending",
                  damping_model="isotropic", backend="numpy")
    path = robot.to_file(tmp_path / "r.toml")
    assert "axial_damping = 1.25" in path.read_text()
    back = Robot.from_file(path, backend="numpy")
    assert [s.axial_damping for s in back.segments] == [1.25, 0.0]
    assert np.array_equal(back.params, robot.params)
    # the key is optional: a file without it (the paper's robot) has none
    assert all(s.axial_damping == 0.0 for s in Robot.from_file(
        Path(__file__).parents[1] / "ccdyn_gen" / "files" / "robots" / "paper.toml").segments)
    bad = tmp_path / "bad.toml"
    bad.write_text(path.read_text().replace("axial_damping = 1.25", "axial_damping = -1.0"))
    with pytest.raises(ValueError, match=r"sections\[0\]\.axial_damping"):
        Robot.from_file(bad)


def test_description_round_trip():
    robot = Robot([Segment.paper(axial_damping=0.75)] * 2, backend="numpy")
    desc = robot_description(robot)
    assert desc["segments"][0]["axial_damping"] == 0.75
    assert np.array_equal(robot_from_description(desc).params, robot.params)
    # descriptions written before the term existed have no key: 0
    old = {**desc, "segments": [{k: v for k, v in s.items() if k != "axial_damping"}
                                for s in desc["segments"]]}
    assert robot_from_description(old).segments[0].axial_damping == 0.0


@pytest.mark.parametrize("value", [-1, -1e-300, float("nan"), float("inf")])
def test_invalid_axial_damping_is_rejected(value):
    with pytest.raises(ValueError, match="axial_damping"):
        Segment.paper(axial_damping=value)
    with pytest.raises(TypeError, match="axial_damping"):
        Segment.paper(axial_damping="1")


def test_parameter_layout():
    """axial_damping is the last per-segment parameter (the paper's keep their indices)."""
    from ccdyn_gen.core import layout
    from ccdyn_kernels import kernels
    assert kernels.SEGMENT_PARAMETER_NAMES[-1] == "axial_damping"
    assert layout.SEGMENT_PARAMS == 7
    seg = Segment.paper(axial_damping=0.5)
    assert seg.as_vector() == [getattr(seg, name) for name in kernels.SEGMENT_PARAMETER_NAMES]
    assert [f.name for f in dataclasses.fields(Segment)] == list(kernels.SEGMENT_PARAMETER_NAMES)
    robot = Robot([Segment.paper(axial_damping=0.5), Segment.paper(axial_damping=0.25)])
    assert robot.params[layout.GLOBAL_PARAMS + 6] == 0.5
    assert robot.params[layout.GLOBAL_PARAMS + layout.SEGMENT_PARAMS + 6] == 0.25


def test_quadrature_baseline_has_the_axial_term():
    from ccdyn_gen.bench.baseline import QuadratureBaseline
    rng = np.random.default_rng(3)
    robot = Robot([Segment.paper(axial_damping=3.0), Segment.paper(axial_damping=1.0)],
                  backend="numpy")
    model = ref.paper_model(2)
    q, qd, qdd = ref.random_state(rng, model)
    base = QuadratureBaseline(robot)
    scale = np.abs(robot.load_terms(q, qd, qdd)["extension"]).max()
    assert np.allclose(base.generalized_forces(q, qd, qdd), robot.generalized_forces(q, qd, qdd),
                       rtol=0, atol=1e-12 * scale)


# ------------------------------------------------------------------ the default changes nothing

def _recorded_robot(name):
    chart, dmodel, mmodel, slices, backend, arcs = name.split("_")
    return Robot([Segment.paper(), Segment.paper(damping=0.03, mass=0.2)], coordinates=chart,
                 damping_model=dmodel, mass_model=mmodel, slice_inertia=slices, backend=backend,
                 arcs=int(arcs), tip_mass=0.05, tip_offset=[0.01, 0, 0.02])


def test_zero_axial_damping_is_bit_for_bit_the_model_without_it():
    """With the default c_a = 0 every output is what the commit before axial damping computed
    (recorded on the machine that made the change: bit for bit there, np.array_equal; on
    another platform libm and the compiler may round differently, so 1e-12 there). The
    forward dynamics' derivatives of the C backend are held to 1e-12 of each matrix's largest
    entry: their pass has since taken the segments' base motions from the value kernel
    rather than from the derivative kernel's own output (to run that kernel on vectors of
    segments), which rounds differently."""
    data = np.load(RECORDED)
    same_platform = platform.machine() == "x86_64" and platform.system() == "Linux"
    names = sorted({k.split("/")[0] for k in data.files})
    assert len(names) == 24
    for name in names:
        robot = _recorded_robot(name)
        get = lambda key: data[f"{name}/{key}"]  # noqa: E731
        q, qd, qdd, tau = get("q"), get("qd"), get("qdd"), get("tau")
        out = {"gf": robot.generalized_forces(q, qd, qdd),
               "gf_ext": robot.generalized_forces(q, qd, qdd, tip_wrench=get("wrench"),
                                                  base_motion=get("base")),
               "fd": robot.forward_dynamics(q, qd, tau),
               "energy": np.array(robot.energy(q, qd)),
               "terms_damping": robot.load_terms(q, qd, qdd)["damping"]}
        if f"{name}/fdd0" in data.files:
            fdd = robot.forward_dynamics_derivatives(q, qd, tau)[:2]
            if robot.backend == "c":
                for key, got in zip(("fdd0", "fdd1"), fdd):
                    want = get(key)
                    assert np.allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
            else:
                out["fdd0"], out["fdd1"] = fdd
        for key, got in out.items():
            want = get(key)
            if same_platform:
                assert np.array_equal(got, want), (name, key, np.abs(got - want).max())
            else:
                assert np.allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
