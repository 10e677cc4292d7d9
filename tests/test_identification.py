"""identify: the regressor's exactness, the done-when recovery (3 s of the paper's robot,
500 Hz, other K and c per section), the refusal of unidentifiable parameters, both charts,
sections of several arcs and the CLI (docs/identification.md)."""
import importlib
import json

import numpy as np
import pytest

from ccdyn_gen import Robot, Segment, identify
from ccdyn_gen.identification.parameters import Parameter, parameter_list, with_values
from ccdyn_gen.identification.regressor import Regressor

#: one worker runs the module: its module fixtures (the expensive runs) once per run
pytestmark = pytest.mark.xdist_group("identification")

cli_main = importlib.import_module("ccdyn_gen.cli.main")
TRUTH = ((0.30, 0.040), (0.20, 0.065))   # (K, c) per section, the paper's are (0.25, 0.05)


def actuation(t, q, qd):
    return np.array([np.sin(3 * t), 0.5 * np.cos(5 * t), -0.7 * np.sin(2 * t + 1),
                     0.4 * np.sin(7 * t), 0.3, -0.3 * np.cos(4 * t)])


@pytest.fixture(scope="module")
def done_when_motion():
    """3 s of the paper's robot (bending chart, isotropic damping) with other K and c per
    section, excited by a time-varying actuation, sampled at 500 Hz; not at rest at t = 0."""
    paper = Robot.paper(coordinates="bending", damping_model="isotropic")
    truth = paper.with_options(segments=[Segment.paper(bending_stiffness=K, damping=c)
                                         for K, c in TRUTH])
    t = np.arange(1501) / 500.0
    q0 = truth.state_from_curvature([2.0, 1.0], [0.3, -0.5])
    qd0 = np.array([0.5, -0.3, 0.0, 0.2, 0.4, 0.0])
    traj = truth.simulate(q0, qd0, 3.0, actuation=actuation, t_eval=t, rtol=1e-10, atol=1e-12)
    return paper, t, traj.q


def relative_errors(fit):
    true = {f"bending_stiffness[{s}]": K for s, (K, _) in enumerate(TRUTH)}
    true.update({f"damping[{s}]": c for s, (_, c) in enumerate(TRUTH)})
    assert set(fit.values) == set(true)
    return {k: fit.values[k] / true[k] - 1 for k in true}


# ---- the regressor: the forces are affine in every parameter ------------------------------
ALL = ("bending_stiffness", "damping", "youngs_modulus", "mass", "axial_damping", "tip_mass")


@pytest.mark.parametrize("coordinates,mass_model,damping_model,backend,arcs", [
    ("bending", "consistent", "isotropic", "c", 1),
    ("paper", "consistent", "paper", "c", 1),
    ("paper", "paper", "isotropic", "numpy", 1),
    ("bending", "paper", "paper", "numpy", 1),
    ("bending", "consistent", "isotropic", "c", 2),
])
def test_generalized_forces_are_affine_in_the_parameters(coordinates, mass_model,
                                                         damping_model, backend, arcs):
    """Y theta + y0 from the regressor at one set of values equals generalized_forces
    evaluated directly at another, far away, for every identifiable parameter at once."""
    rng = np.random.default_rng(3)
    robot = Robot([Segment.paper(axial_damping=2.0), Segment.paper(mass=0.3)], arcs=arcs,
                  coordinates=coordinates, mass_model=mass_model, damping_model=damping_model,
                  backend=backend, tip_mass=0.05, tip_offset=[0.0, 0.01, 0.02])
    params = parameter_list(robot, ALL)
    assert len(params) == 11
    values = np.array([p.value(robot) for p in params])
    q = np.array([robot.state_from_curvature([2.0 + k, 1.5 - 0.4 * k], [0.3 * k, -0.5])
                  for k in range(3)])
    qd, qdd = rng.normal(size=q.shape), rng.normal(size=q.shape)
    wrench = rng.normal(size=(3, 6))
    reg = Regressor(robot, params, values)
    Y, y0 = reg.columns(q, qd, qdd, tip_wrench=wrench)
    other = values * rng.uniform(0.3, 3.0, size=values.shape)
    direct = with_values(robot, params, other).generalized_forces(q, qd, qdd, tip_wrench=wrench)
    predicted = Y @ other + y0
    assert np.allclose(predicted, direct, rtol=1e-9, atol=1e-9 * np.abs(direct).max())
    # a column is the force's change per unit of its parameter (central difference)
    j = 2   # damping of section 0
    h = 1e-3
    plus = with_values(robot, [params[j]], [values[j] + h]).generalized_forces(q, qd, qdd)
    minus = with_values(robot, [params[j]], [values[j] - h]).generalized_forces(q, qd, qdd)
    assert np.allclose(Y[..., j], (plus - minus) / (2 * h), rtol=1e-7, atol=1e-9)


def test_parameter_lists_per_section_shared_and_tip():
    robot = Robot.paper(tip_mass=0.1)
    params = parameter_list(robot, ("damping", "mass", "tip_mass"), shared="mass")
    assert [p.label for p in params] == ["damping[0]", "damping[1]", "mass", "tip_mass"]
    assert params[2] == Parameter("mass", "shared")
    moved = with_values(robot, params, [0.01, 0.02, 0.4, 0.2])
    assert [s.damping for s in moved.sections] == [0.01, 0.02]
    assert [s.mass for s in moved.sections] == [0.4, 0.4] and moved.tip_mass == 0.2


# ---- the done-when ------------------------------------------------------------------------
@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_recovers_K_and_c_within_0_1_percent_without_noise(done_when_motion):
    paper, t, q = done_when_motion
    fit = identify(paper, t, q, actuation=actuation)   # started from the paper's values
    assert fit.method == "output"
    errors = relative_errors(fit)
    assert max(abs(e) for e in errors.values()) < 1e-3, errors
    assert fit.start["bending_stiffness[0]"] == 0.25
    assert [s.bending_stiffness for s in fit.robot.sections] == pytest.approx(
        [K for K, _ in TRUTH], rel=1e-3)
    assert np.all(fit.residual < 1e-5)
    ee = fit.equation_error["values"]
    assert max(abs(ee[k] / fit.values[k] - 1) for k in ee) < 1e-2
    text = fit.report()
    assert "damping[1]" in text and "output error" in text


@pytest.mark.slow
def test_recovers_K_and_c_within_2_percent_with_noise(done_when_motion):
    """Gaussian noise of 2e-5 on q; the initial velocity is not given (fitted)."""
    paper, t, q = done_when_motion
    rng = np.random.default_rng(7)
    noisy = q + 2e-5 * rng.standard_normal(q.shape)
    fit = identify(paper, t, noisy, actuation=actuation)
    errors = relative_errors(fit)
    assert max(abs(e) for e in errors.values()) < 0.02, errors
    # the standard errors are honest: the errors are within a few of them
    for k, e in errors.items():
        assert abs(e * fit.values[k]) < 5 * fit.std[k] + 1e-4 * fit.values[k], (k, e, fit.std)
    # the residual is the noise
    assert np.allclose(fit.residual, 2e-5, rtol=0.1)


def test_equation_error_alone_is_close_without_noise(done_when_motion):
    paper, t, q = done_when_motion
    fit = identify(paper, t, q, actuation=actuation, method="equation")
    assert fit.method == "equation"
    assert max(abs(e) for e in relative_errors(fit).values()) < 1e-3


# ---- refusals -------------------------------------------------------------------------------
@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_damping_from_a_motion_at_rest_is_refused_by_name():
    """Held still by a constant actuation: the damping never acts."""
    robot = Robot.paper(coordinates="bending", damping_model="isotropic")
    q = robot.state_from_curvature([2.0, 1.0], [0.3, -0.5])
    tau = robot.inverse_dynamics(q, np.zeros(6), np.zeros(6))
    t = np.arange(200) / 100.0
    with pytest.raises(ValueError, match=r"cannot identify damping\[0\].*rank-deficient in "
                                         r"damping\[0\], damping\[1\]"):
        identify(robot, t, np.tile(q, (len(t), 1)), actuation=tau)


def test_parameters_that_enter_together_are_refused():
    """Free of gravity and actuation, a free vibration only sees the ratio of stiffness to
    mass: scaling K, E and M together changes nothing."""
    robot = Robot([Segment.paper()], coordinates="bending", damping_model="isotropic",
                  gravity=(0.0, 0.0, 0.0))
    q0 = robot.state_from_curvature(1.5, 0.2)
    t = np.arange(301) / 500.0
    q = robot.simulate(q0, np.zeros(3), t[-1], t_eval=t, rtol=1e-10, atol=1e-12).q
    with pytest.raises(ValueError, match="rank-deficient in"):
        identify(robot, t, q, parameters=("bending_stiffness", "youngs_modulus", "mass",
                                          "damping"), qd0=np.zeros(3))


@pytest.mark.parametrize("kwargs,match", [
    (dict(parameters=("stiffness",)), "unknown parameter 'stiffness'"),
    (dict(parameters=("damping",), shared="mass"), "shared: 'mass' is not among"),
    (dict(method="both"), "method must be one of"),
    (dict(smoothing=-1.0), "smoothing must be > 0"),
    (dict(actuation=np.zeros(5)), "actuation must be None, a callable"),
    (dict(qd0=np.zeros(5)), r"qd0 must have shape \(6,\)"),
    (dict(noise=-1.0), "noise must be a positive"),
])
def test_bad_input_names_the_argument(kwargs, match):
    robot = Robot.paper(coordinates="bending")
    t = np.arange(50) / 100.0
    q = np.tile(robot.state_from_curvature([2.0, 1.0], 0.0), (50, 1))
    with pytest.raises((ValueError, TypeError), match=match):
        identify(robot, t, q, **kwargs)


def test_bad_samples_are_refused():
    robot = Robot.paper(coordinates="bending")
    q = np.tile(robot.state_from_curvature([2.0, 1.0], 0.0), (50, 1))
    t = np.arange(50) / 100.0
    with pytest.raises(ValueError, match="uniformly spaced"):
        identify(robot, t ** 2, q)
    with pytest.raises(ValueError, match=r"q must have shape \(50, 6\)"):
        identify(robot, t, q[:, :5])
    bad = q.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match="q must be finite"):
        identify(robot, t, bad)


# ---- other charts, arcs, shared values, sampled actuation ----------------------------------
def _short_motion(robot, seconds=1.0, rate=250):
    t = np.arange(int(seconds * rate) + 1) / rate
    q0 = robot.state_from_curvature([2.0, 1.2], [0.4, -0.6])
    traj = robot.simulate(q0, None, seconds, actuation=actuation, t_eval=t, rtol=1e-10,
                          atol=1e-12)
    return t, traj.q


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_paper_chart_and_paper_damping_with_a_shared_value():
    """The paper chart (theta, r, phi), the paper's damping model: a motion about a bent
    state held by the paper's robot's actuation, away from straight."""
    truth = Robot([Segment.paper(bending_stiffness=0.3, damping=0.06),
                   Segment.paper(bending_stiffness=0.2, damping=0.06)])
    held = truth.state_from_curvature([4.0, 3.0], [0.4, -0.6])
    hold = Robot.paper().inverse_dynamics(held, np.zeros(6), np.zeros(6))

    def wobble(t, q, qd):
        return hold + 0.3 * actuation(t, q, qd)
    t = np.arange(251) / 250.0
    q = truth.simulate(held, None, 1.0, actuation=wobble, t_eval=t, rtol=1e-10, atol=1e-12).q
    assert q[:, 0::3].min() > 0.3   # bent throughout
    fit = identify(Robot.paper(), t, q, actuation=wobble, shared="damping", qd0=np.zeros(6))
    assert list(fit.values) == ["bending_stiffness[0]", "bending_stiffness[1]", "damping"]
    assert fit.values["damping"] == pytest.approx(0.06, rel=1e-3)
    assert fit.values["bending_stiffness[1]"] == pytest.approx(0.2, rel=1e-3)
    assert fit.robot.coordinates == "paper"


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_sections_of_two_arcs_with_sampled_actuation_on_the_equation_error():
    """Sampled actuator forces (K, 3S), two arcs per section: each section's parameters."""
    truth = Robot([Segment.paper(bending_stiffness=0.3, damping=0.04),
                   Segment.paper(bending_stiffness=0.2, damping=0.065)], arcs=2,
                  coordinates="bending", damping_model="isotropic")
    t, q = _short_motion(truth, rate=1000)
    tau = np.array([actuation(tk, None, None) for tk in t])
    start = truth.with_options(segments=[Segment.paper()] * 2)
    fit = identify(start, t, q, actuation=tau, method="equation")
    for s, (K, c) in enumerate(TRUTH):
        assert fit.values[f"bending_stiffness[{s}]"] == pytest.approx(K, rel=1e-2)
        assert fit.values[f"damping[{s}]"] == pytest.approx(c, rel=2e-2)
    assert fit.robot.arcs == (2, 2)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_sections_of_two_arcs_on_the_output_error_with_the_rod_data():
    """The worked example's rod data read as sections of two arcs: the fit stays close to
    the rod's own K = EI L0 and c, and predicts the tilted release no worse than they do."""
    from ccdyn_studies.identification import TILT, prediction_error, rod_data, rod_robot
    t, q, tip = rod_data(arcs=2)
    start = rod_robot(arcs=2)
    fit = identify(start, t, q["release"], qd0=np.zeros(start.n_dof), noise=1e-4)
    assert fit.robot.arcs == (2, 2)
    for s in range(2):
        assert fit.values[f"bending_stiffness[{s}]"] == pytest.approx(0.25, rel=0.05)
        assert fit.values[f"damping[{s}]"] == pytest.approx(0.002, rel=0.1)
    before = prediction_error(start, TILT, t, q["tilted"], tip["tilted"])
    after = prediction_error(fit.robot, TILT, t, q["tilted"], tip["tilted"])
    assert after["tip_rms"] <= before["tip_rms"]


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_the_output_error_takes_rotating_slices():
    """slice_inertia="disk" on the output error (it needs robot.linearize, which took no disks
    before their derivative kernels): a noise-free motion gives back K and c per section."""
    truth = Robot([Segment.paper(bending_stiffness=0.3, damping=0.04),
                   Segment.paper(bending_stiffness=0.2, damping=0.065)],
                  coordinates="bending", damping_model="isotropic", slice_inertia="disk")
    t = np.arange(301) / 300.0
    tau = np.array([0.5, -0.2, 0.1, 0.3, 0.0, -0.1])
    traj = truth.simulate(truth.state_from_curvature([2.0, 1.0], [0.3, -0.5]), None, 1.0,
                          actuation=tau, t_eval=t, rtol=1e-10, atol=1e-12, progress=False)
    start = truth.with_options(segments=[Segment.paper()] * 2)
    fit = identify(start, t, traj.q, actuation=tau, method="output", qd0=np.zeros(6),
                   noise=1e-6)
    assert fit.robot.slice_inertia == "disk"
    for name, value in (("bending_stiffness[0]", 0.3), ("bending_stiffness[1]", 0.2),
                        ("damping[0]", 0.04), ("damping[1]", 0.065)):
        assert fit.values[name] == pytest.approx(value, rel=1e-4)


# ---- the CLI --------------------------------------------------------------------------------
@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_cli_writes_the_fitted_robot_and_the_report(tmp_path, capsys):
    truth = Robot([Segment.paper(bending_stiffness=0.3, damping=0.04),
                   Segment.paper(bending_stiffness=0.2, damping=0.065)],
                  coordinates="bending", damping_model="isotropic")
    t = np.arange(301) / 300.0
    tau = np.array([0.5, -0.2, 0.1, 0.3, 0.0, -0.1])
    traj = truth.simulate(truth.state_from_curvature([2.0, 1.0], [0.3, -0.5]), None, 1.0,
                          actuation=tau, t_eval=t, rtol=1e-10, atol=1e-12)
    traj.save(tmp_path / "motion.npz")            # a Trajectory file: t, q, tau (and more)
    start = truth.with_options(segments=[Segment.paper()] * 2)
    start.to_file(tmp_path / "start.toml")
    out = tmp_path / "fit"
    status = cli_main.main(["identify", str(tmp_path / "motion.npz"), "--robot",
                            str(tmp_path / "start.toml"), "--parameters",
                            "bending_stiffness,damping", "--at-rest", "--out", str(out)])
    assert status == 0
    fitted = Robot.from_file(out / "robot.toml")
    assert [s.bending_stiffness for s in fitted.sections] == pytest.approx([0.3, 0.2], rel=1e-3)
    assert [s.damping for s in fitted.sections] == pytest.approx([0.04, 0.065], rel=1e-3)
    summary = json.loads((out / "identification.json").read_text())
    assert summary["method"] == "output"
    assert "bending_stiffness[0]" in (out / "report.txt").read_text()
    assert "wrote" in capsys.readouterr().out
    status = cli_main.main(["identify", str(tmp_path / "motion.npz"), "--parameters",
                            "stiffness", "--out", str(out)])
    assert status == 2
    assert "unknown parameter 'stiffness'" in capsys.readouterr().err


@pytest.mark.slow  # an output-error fit of a tendon robot
def test_tendon_robots_are_identified_from_their_tensions():
    """With tendons the actuators' generalized force is -J_t^T T (pulling): the equation error
    must take that sign, and then it lands on the true values before the output error."""
    import dataclasses
    from ccdyn_gen import Tendon
    true = [dataclasses.replace(Segment.paper(), bending_stiffness=0.3, damping=0.04),
            dataclasses.replace(Segment.paper(), bending_stiffness=0.2, damping=0.065)]
    tendons = [Tendon(end_section=1, angle=np.pi / 2, offset=0.02),
               Tendon(end_section=0, angle=0.0, offset=0.02)]
    robot_true = Robot(true, coordinates="bending", damping_model="isotropic", tendons=tendons)
    guess = Robot([Segment.paper()] * 2, coordinates="bending", damping_model="isotropic",
                  tendons=tendons)
    # half a second: the output error's sensitivities over 1 s cost nine times as much (74 s
    # of CPU against 8) for the same check of the sign
    t = np.arange(0, 0.5 + 1e-12, 0.002)

    def tensions(tk, q, qd):
        return np.array([20 + 15 * np.sin(5 * tk), 10 + 8 * np.sin(3 * tk + 1)])

    q0 = robot_true.state_from_curvature(0.05, 0.0)
    traj = robot_true.simulate(q0, None, 0.5, actuation=tensions, t_eval=t, progress=False)
    equation = identify(guess, traj.t, traj.q, actuation=tensions, method="equation")
    fit = identify(guess, traj.t, traj.q, actuation=tensions)
    want = {"bending_stiffness[0]": 0.3, "bending_stiffness[1]": 0.2, "damping[0]": 0.04,
            "damping[1]": 0.065}
    for name, value in want.items():
        assert abs(equation.values[name] / value - 1) < 1e-2, (name, equation.values[name])
        assert abs(fit.values[name] / value - 1) < 1e-3, (name, fit.values[name])


# ---- progress and the iteration limit ----------------------------------------------------
@pytest.fixture(scope="module")
def short_fit_data():
    """1 s of two sections with other K and c than the paper's, at 300 Hz, from rest."""
    truth = Robot([Segment.paper(bending_stiffness=0.3, damping=0.04),
                   Segment.paper(bending_stiffness=0.2, damping=0.065)],
                  coordinates="bending", damping_model="isotropic")
    t = np.arange(301) / 300.0
    tau = np.array([0.5, -0.2, 0.1, 0.3, 0.0, -0.1])
    traj = truth.simulate(truth.state_from_curvature([2.0, 1.0], [0.3, -0.5]), None, 1.0,
                          actuation=tau, t_eval=t, rtol=1e-10, atol=1e-12)
    return truth.with_options(segments=[Segment.paper()] * 2), t, traj.q, tau


def test_identify_shows_its_progress_and_warns_at_the_iteration_limit(short_fit_data, capsys):
    from ccdyn_gen.identification import IterationLimitWarning
    start, t, q, tau = short_fit_data
    with pytest.warns(IterationLimitWarning, match=r"iteration limit \(max_iterations = 1\)"):
        fit = identify(start, t, q, actuation=tau, qd0=np.zeros(6), max_iterations=1,
                       progress=True)
    err = capsys.readouterr().err
    assert "0/1 output-error iterations" in err and "1/1 output-error iterations" in err
    assert "residual" in err and err.strip().splitlines()[-1].endswith(" s")
    assert "note: the output error stopped at its iteration limit" in fit.report()


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_identify_is_quiet_when_told_and_does_not_warn_when_converged(short_fit_data, capsys):
    import warnings
    start, t, q, tau = short_fit_data
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit = identify(start, t, q, actuation=tau, qd0=np.zeros(6), progress=False)
    assert not capsys.readouterr().err
    assert "iteration limit" not in fit.report()
    with pytest.raises(ValueError, match="max_iterations must be an integer >= 1"):
        identify(start, t, q, actuation=tau, max_iterations=0)
