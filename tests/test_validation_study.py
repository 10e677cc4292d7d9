"""The validation study of docs/validation.md (docs/studies/validation.py) against SoRoSim's
Cosserat rods and the real tendon-driven robot: its --quick form runs and what it reports
holds; without the reference data it skips with a message. The data are read from
../shared/ref beside the repository at run time (never copied into it): the tests that need
them skip when they are absent."""
import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

#: one worker runs the module: its module fixtures (the expensive runs) once per run
pytestmark = pytest.mark.xdist_group("validation-study")

STUDY = Path(__file__).resolve().parents[1] / "docs" / "studies" / "validation.py"


def _load_study():
    spec = importlib.util.spec_from_file_location("validation_study", STUDY)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


study = _load_study()
REF = study.reference_dir()
needs_data = pytest.mark.skipif(REF is None, reason="the reference data (../shared/ref beside "
                                "the repository) are absent")


def _run(*args):
    return subprocess.run([sys.executable, str(STUDY), *args], capture_output=True, text=True,
                          timeout=900, env={**os.environ, "MPLBACKEND": "Agg"})


def test_without_the_data_the_study_skips_with_a_message(tmp_path):
    run = _run(str(tmp_path / "out"), "--quick", "--ref", str(tmp_path / "absent"))
    assert run.returncode == 0, run.stderr
    assert "validation study skipped" in run.stderr and "absent" in run.stderr
    assert not (tmp_path / "out").exists()


def test_a_bad_part_is_refused_by_name(tmp_path):
    run = _run(str(tmp_path), "--parts", "statics,twist")
    assert run.returncode == 2 and "--parts" in run.stderr and "twist" in run.stderr


def test_refining_a_chain_of_arcs_keeps_its_shape():
    """refine (the start of k arcs from the solution of k/2) splits every arc into equal arcs
    of the same bending plane: the backbone is the same curve."""
    props = dict(radius=0.005, length=0.4, youngs_modulus=70e6, density=1200.0,
                 poisson_ratio=0.4)
    coarse = study.rod_robot(props, 2, [0.0, 0.0, -9.81])
    fine = study.rod_robot(props, 8, [0.0, 0.0, -9.81])
    q = np.array([0.4, -0.2, 0.21, -0.3, 0.5, 0.19])
    s = np.linspace(0.0, 0.4, 17)
    assert np.allclose(fine.pose(study.refine(q, 4), s)[0], coarse.pose(q, s)[0], atol=1e-12)


def test_a_lead_is_the_play_mirrored_about_the_reading():
    """TDCRModel(lead=True): a negative b_s drives the tendon ahead of its reading by |b_s|
    in the direction of its last motion (2 u - play), the opposite loop of a play's; b_s >= 0
    is the play as without the option, and b_s = 0 the reading itself."""
    lead, play = study.TDCRModel(TDCR_CONFIG, lead=True), study.TDCRModel(TDCR_CONFIG)
    u = np.zeros((5, 9))
    u[:, 0] = [0.0, 1.0, 0.5, -1.0, -0.5]
    u *= 1e-3
    x = lead.initial()
    delta = lead.unpack(x)["delta"]
    assert np.array_equal(lead.drive(x, u), play.drive(x, u))
    x[24:27] = [-0.25, 0.0, 0.0]
    ahead = lead.drive(x, u) - delta
    assert np.allclose(1e3 * ahead[:, 0], [0.0, 1.25, 0.25, -1.25, -0.25])
    assert np.array_equal(ahead[:, 3:], u[:, 3:])
    x[24:27] = [0.25, 0.0, 0.0]
    assert np.array_equal(lead.drive(x, u), play.drive(x, u))


def test_backlash_follows_only_beyond_its_width():
    u = np.array([[0.0], [1.0], [0.5], [-1.0], [0.0]])
    assert study.backlash(u, np.array([0.25]))[:, 0].tolist() == [0.0, 0.75, 0.75, -0.75, -0.25]
    assert np.array_equal(study.backlash(u, np.array([0.0])), u)


@needs_data
def test_sixteen_arcs_reproduce_a_sorosim_shape_within_half_a_millimetre():
    """The first TPU shape (gravity, mid and tip wrenches as world-frame point loads, the
    file's [moment; force]) at the 14 stations."""
    data = study.load_statics(REF, "TPU")
    props = study.rod_properties(REF, "TPU")
    loads = study.wrench_loads(data["mid"][0], data["tip"][0], props["length"])
    robot, q = study.rod_statics(props, data["gravity"][0], loads, 16)
    error = np.linalg.norm(robot.pose(q, data["s"])[0] - data["positions"][0], axis=1)
    assert error.max() < 0.5e-3
    assert error[0] == 0.0 and error[-1] > 0.0


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    if REF is None:
        pytest.skip("the reference data (../shared/ref beside the repository) are absent")
    out = tmp_path_factory.mktemp("validation")
    run = _run(str(out), "--quick", "--no-progress")
    assert run.returncode == 0, run.stderr
    return out, json.loads(run.stdout)


@pytest.mark.slow
def test_the_quick_run_writes_its_figures_and_results(quick_run):
    out, results = quick_run
    assert results["quick"] is True
    assert json.loads((out / "validation_results.json").read_text()) == results
    for name in results["figures"]:
        assert (out / name).stat().st_size > 10_000, name
    assert len(results["figures"]) == 3


@pytest.mark.slow
def test_the_quick_statics_converge_with_the_arcs_under_the_files_conventions(quick_run):
    statics = quick_run[1]["statics"]
    assert set(statics) == {"spring steel", "TPU"}
    for material, r in statics.items():
        table = {row["arcs"]: row for row in r["table"]}
        assert sorted(table) == [1, 2, 4, 8, 16]
        maxima = [table[k]["max_mm"] for k in sorted(table)]
        assert all(a > b for a, b in zip(maxima, maxima[1:])), (material, maxima)
        assert table[16]["max_mm"] < 1.0 and table[1]["max_mm"] > 10.0
        best = min(r["conventions"], key=r["conventions"].get)
        assert best == "moment-force, world"
        assert r["conventions"][best] < 0.05 * min(
            v for k, v in r["conventions"].items() if k != best)


@pytest.mark.slow
def test_the_quick_releases_and_robot_report_their_errors(quick_run):
    results = quick_run[1]
    for material, r in results["releases"].items():
        (test,) = r["tests"]
        assert test["initial_mm"] < 2.0 and 0.0 < test["max_mm"] < 20.0, material
    robot = results["robot"]["splits"]
    for split in ("tendon_pull", "train", "val"):
        assert np.isfinite(robot[split]["rmse_mm"]) and robot[split]["rmse_mm"] < 30.0


#: the real robot's geometry as load_tdcr_config reads it (no data needed)
TDCR_CONFIG = dict(lengths=[0.1, 0.1, 0.022], offset=[0.0045] * 3,
                   angle_offsets=[0.0, 0.5236, 1.0472], tendons_per_section=[3, 3, 3],
                   youngs_modulus=10e9, backbone_radius=0.0005, mass=0.05,
                   marker=[0.0, 0.0, 0.008])


def test_the_robots_axial_compliance_shortens_it_under_the_pretension():
    """TDCRModel(axial=True): the sections' axial stiffness EA is identified. Every tendon
    taut by 1 mm at u = 0 keeps the robot straight and compresses each section by the
    tensions that pass it: EA (L_s - L0_s) / L0_s = -sum T, T_j = k_j (stretch), a linear
    system solved here; the marker lies that much closer to the base."""
    model = study.TDCRModel(TDCR_CONFIG, axial=True)
    x = model.initial()
    x[3:12] = 1.0                                   # slack offsets: 1 mm of stretch each
    EA = np.array([300.0, 500.0, 800.0])
    x[model._a:model._a + 3] = np.log(EA / 1e3)
    k = 1e3 * np.exp(x[:3])
    L0 = np.array(TDCR_CONFIG["lengths"])
    # unknowns: the sections' changes of length dL (3); tendon j of section s stretches by
    # 1 mm + dL_1 + ... + dL_s, and section s carries the tendons of sections s..3
    A = np.zeros((3, 3))
    b = np.zeros(3)
    for s in range(3):
        A[s, s] += EA[s] / L0[s]
        for t in range(s, 3):                       # the 3 tendons of section t pass s
            A[s, :t + 1] += 3 * k[t]
            b[s] -= 3 * k[t] * 1e-3
    dL = np.linalg.solve(A, b)
    tip = model.predict(x, model.drive(x, np.zeros((1, 9))))[0]
    assert np.allclose(tip[:2], 0.0, atol=1e-9)
    assert np.isclose(tip[2], L0.sum() + dL.sum() + 0.008, rtol=0, atol=1e-8)
    assert dL.sum() < -1e-4                         # a tenth of a millimetre and more
    # a stiff axis: the rigid model's EA (E pi R^2 of the config) within a micrometre
    rigid = study.TDCRModel(TDCR_CONFIG)
    x_rigid = x[:rigid.n_parameters]
    x[model._a:model._a + 3] = np.log(10e9 * np.pi * 0.0045 ** 2 / 1e3)
    u = np.zeros((2, 9))
    u[1, 0] = 2e-3
    assert np.allclose(model.predict(x, model.drive(x, u)),
                       rigid.predict(x_rigid, rigid.drive(x_rigid, u)), rtol=0, atol=1e-9)


def test_a_passing_angle_turns_a_tendon_only_where_it_passes():
    """TDCRModel(passing_angles=True): a turn of section 2's first tendon in section 1 turns
    the bending plane that tendon gives section 1 by as much, and leaves section 2's."""
    model = study.TDCRModel(TDCR_CONFIG, passing_angles=True)
    x = model.initial()
    u = np.full(9, -5e-3)
    u[3] = 2e-3                                      # only section 2's first tendon is taut

    def planes(turn):
        x[model._p] = turn
        robot = model.robot(x)
        q = model._solve(robot, model.drive(x, u[None])[0], None)
        arcs = q.reshape(-1, 3)
        return np.arctan2(arcs[:, 1], arcs[:, 0])

    straight, turned = planes(0.0), planes(0.3)
    assert np.isclose(turned[0] - straight[0], 0.3, atol=1e-9)
    assert np.isclose(turned[1], straight[1], atol=1e-9)


def test_servo_at_interpolates_in_time_within_each_pattern_and_clamps_at_its_ends():
    """servo_at (the time_shift model's readings at t + shift): linear in time between a
    pattern's samples, held at its first and last sample beyond them, never reading the
    neighbouring pattern's samples."""
    times = np.array([0.0, 0.5, 1.5, 2.0, 2.5])
    labels = ["a", "a", "a", "b", "b"]
    u = np.array([[0.0, 1.0], [1.0, 1.0], [3.0, 0.0], [10.0, 5.0], [20.0, 6.0]])
    assert np.array_equal(study.servo_at(u, times, labels, 0.0), u)
    late = study.servo_at(u, times, labels, 0.25)
    # a: 0.25 -> 0.5, 0.75 -> 1.5, 1.75 -> past its end (held at 3.0, not b's 10.0)
    assert np.allclose(late[:3, 0], [0.5, 1.5, 3.0])
    assert np.allclose(late[:3, 1], [1.0, 0.75, 0.0])
    assert np.allclose(late[3:], [[15.0, 5.5], [20.0, 6.0]])
    early = study.servo_at(u, times, labels, -0.25)
    # a's first sample and b's first are held (not read from before the pattern's start)
    assert np.allclose(early[:, 0], [0.0, 0.5, 2.5, 10.0, 15.0])
    assert np.allclose(study.servo_at(u, times, labels, 10.0)[:, 0], [3.0, 3.0, 3.0, 20.0, 20.0])
    with pytest.raises(ValueError, match="times: must increase within pattern 'b'"):
        study.servo_at(u, np.array([0.0, 0.5, 1.5, 2.0, 2.0]), labels, 0.1)
    with pytest.raises(ValueError, match="shift"):
        study.servo_at(u, times, labels, float("nan"))
    with pytest.raises(ValueError, match="u, times, labels"):
        study.servo_at(u, times[:4], labels, 0.1)


def test_the_time_shift_model_predicts_the_tip_at_the_shifted_servo_readings():
    """TDCRModel(time_shift=True): its last parameter is the shift (s); the residual at
    shift s is the plain model's at the readings servo_at(..., s); without the samples'
    times it refuses by name."""
    plain = study.TDCRModel(TDCR_CONFIG)
    model = study.TDCRModel(TDCR_CONFIG, time_shift=True)
    assert model.n_parameters == plain.n_parameters + 1 and model._d == plain.n_parameters
    times = np.array([0.0, 0.5, 1.0, 1.5])
    labels = ["pull"] * 4
    u = np.zeros((4, 9))
    u[:, 0] = [0.0, 1e-3, 2e-3, 1e-3]
    tip = np.zeros((4, 3))
    x = model.initial()
    x[model._d] = 0.2
    shifted = study.servo_at(u, times, labels, 0.2)
    assert np.allclose(model.residual(x, u, tip, times=times, labels=labels),
                       plain.residual(x[:-1], shifted, tip), rtol=0, atol=1e-12)
    assert not np.allclose(shifted, u)
    with pytest.raises(ValueError, match="times, labels"):
        model.residual(x, u, tip)


#: the page's robot model before section_stiffness and tendon_stiffness were added to it
EARLIER_ROBOT_MODEL = dict(axial=True, twist=True, passing_angles=True)


def _robot_model_state(model):
    """EARLIER_ROBOT_MODEL's parameters away from their start (the tendons taut by 1 mm, turned,
    softer and the axial stiffness finite) at the new options' neutral values, and three
    drives that bend all three sections."""
    x = model.initial()
    x[3:12] = 1.0
    x[12:21] = np.linspace(-0.2, 0.2, 9)
    x[21:23] = [0.01, -0.02]
    x[27:30] = [-0.2, -0.1, 0.5]
    x[model._a:model._a + 3] = np.log([0.8, 0.5, 1e3])
    x[model._t:model._t + 2] = [0.2, 0.25]
    x[model._p:model._p + 9] = np.linspace(0.3, -0.3, 9)
    u = np.zeros((3, 9))
    u[0, [0, 3, 6]] = [3e-3, 2e-3, 1e-3]
    u[1, [1, 5, 7]] = [1e-3, 4e-3, 2e-3]
    u[2, [2, 4, 8]] = [2e-3, 1e-3, 3e-3]
    return x, u


@pytest.mark.parametrize("option, size", [("section_stiffness", 2), ("marker_lateral", 2),
                                          ("tendon_stiffness", 9)])
def test_a_new_option_at_its_neutral_start_is_the_earlier_model(option, size):
    """section_stiffness, marker_lateral, tendon_stiffness: appended parameters whose start
    (0) reproduces the earlier page model's prediction to 1e-12 m, and which change it when
    moved."""
    page = study.TDCRModel(TDCR_CONFIG, **EARLIER_ROBOT_MODEL)
    model = study.TDCRModel(TDCR_CONFIG, **EARLIER_ROBOT_MODEL, **{option: True})
    assert model.n_parameters == page.n_parameters + size
    x_page, u = _robot_model_state(page)
    x = np.concatenate([x_page, model.initial()[page.n_parameters:]])
    assert np.array_equal(x[page.n_parameters:], np.zeros(size))
    expected = page.predict(x_page, page.drive(x_page, u))
    assert np.allclose(model.predict(x, model.drive(x, u)), expected, rtol=0, atol=1e-12)
    x[page.n_parameters:] = 0.5
    assert np.abs(model.predict(x, model.drive(x, u)) - expected).max() > 1e-4


def test_a_section_stiffness_divides_the_curvature_a_passing_tendon_gives_each_section():
    """TDCRModel(section_stiffness=True): a tendon of section 2 alone puts the same moment
    T r on sections 1 and 2 (it passes section 1 at its own offset), so EI_1 kappa_1 =
    EI_2 kappa_2: with EI_2 = 3 EI_1 section 2 bends a third as much; section 1's tendons
    never reach section 2."""
    model = study.TDCRModel(TDCR_CONFIG, section_stiffness=True)
    x = model.initial()
    x[model._e:model._e + 2] = [math.log(3.0), math.log(0.5)]
    robot = model.robot(x)

    def curvatures(u):
        q = model._solve(robot, model.drive(x, u[None])[0], None)
        arcs = q.reshape(-1, 3)
        return np.hypot(arcs[:, 0], arcs[:, 1]) / arcs[:, 2]

    u = np.full(9, -5e-3)
    u[3] = 2e-3                                      # section 2's first tendon only
    kappa = curvatures(u)
    assert kappa[0] > 1.0 and np.isclose(kappa[0] / kappa[1], 3.0, rtol=1e-5)
    u = np.full(9, -5e-3)
    u[0] = 2e-3                                      # section 1's first tendon only
    kappa = curvatures(u)
    assert kappa[0] > 1.0 and kappa[1] < 1e-6 and kappa[2] < 1e-6


def test_a_lateral_marker_sits_off_the_straight_robots_axis():
    """TDCRModel(marker_lateral=True): the marker at (a, b, c) in the tip frame; on the
    straight robot (every tendon slack) that is (a, b, L + c) in the base frame."""
    model = study.TDCRModel(TDCR_CONFIG, marker_lateral=True)
    x = model.initial()
    x[model._m:model._m + 2] = [3.0, -4.0]           # mm
    tip = model.predict(x, model.drive(x, np.full((1, 9), -5e-3)))[0]
    length = sum(TDCR_CONFIG["lengths"])
    assert np.allclose(tip, [3e-3, -4e-3, length + TDCR_CONFIG["marker"][2]], rtol=0,
                       atol=1e-12)


def test_a_tendons_own_stiffness_factor_is_its_sections_stiffness_for_that_tendon():
    """TDCRModel(tendon_stiffness=True): with tendon 1 the only taut one, its factor e^f is
    the same as its section's stiffness k_1 times e^f."""
    model = study.TDCRModel(TDCR_CONFIG, tendon_stiffness=True)
    plain = study.TDCRModel(TDCR_CONFIG)
    x = model.initial()
    x[model._k] = 0.7
    x_plain = x[:plain.n_parameters].copy()
    x_plain[0] += 0.7
    u = np.full((1, 9), -5e-3)
    u[0, 0] = 3e-3
    assert np.allclose(model.predict(x, model.drive(x, u)),
                       plain.predict(x_plain, plain.drive(x_plain, u)), rtol=0, atol=1e-12)
    x[model._k] = 0.0
    assert not np.allclose(model.predict(x, model.drive(x, u)),
                           plain.predict(x_plain, plain.drive(x_plain, u)), rtol=0, atol=1e-6)


def test_the_gravity_start_keeps_the_gravity_free_prediction_at_a_negligible_mass():
    """TDCRModel(gravity=True, arcs=2).gravity_start(x, ...): gravity's three numbers inserted
    into a gravity-free model's x, the tendons' stiffness and EA scaled with EI. At a
    negligible mass its prediction is the one-arc gravity-free model's, whatever the
    direction and the factor on EI; at the config's mass, gravity along the base's +x
    moves the straight-ish robot's tip towards +x, more for a softer backbone."""
    free = study.TDCRModel(TDCR_CONFIG, **study.ROBOT_MODEL)
    x_free, u = _robot_model_state(free)
    expected = free.predict(x_free, free.drive(x_free, u))
    light = study.TDCRModel(dict(TDCR_CONFIG, mass=1e-12), gravity=True, arcs=2,
                            **study.ROBOT_MODEL)
    for polar, azimuth, log_scale in [(0.0, 0.0, 0.0), (math.pi / 2, 1.0, 3.0),
                                      (math.pi, 0.0, 6.0)]:
        x = light.gravity_start(x_free, polar, azimuth, log_scale)
        assert x.shape == (light.n_parameters,)
        assert np.allclose(light.predict(x, light.drive(x, u)), expected, rtol=0, atol=1e-9)
    heavy = study.TDCRModel(TDCR_CONFIG, gravity=True, arcs=2, **study.ROBOT_MODEL)
    sag = [heavy.predict(x, heavy.drive(x, u))[:, 0] - expected[:, 0]
           for x in (heavy.gravity_start(x_free, math.pi / 2, 0.0, math.log(f))
                     for f in (1e3, 1e2))]
    assert np.all(sag[0] > 1e-5) and np.all(sag[1] > 5 * sag[0])
    with pytest.raises(ValueError, match="x_free"):
        heavy.gravity_start(x_free[:-1], 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="gravity=True"):
        free.gravity_start(x_free, 0.0, 0.0, 0.0)


# ---- where val's error comes from (docs/studies/validation_residuals.py) ----------------------
def test_a_correction_on_the_servo_values_recovers_a_polynomial_error():
    """The diagnostic's ridge fit: an error exactly linear (quadratic) in the nine servo values
    is removed to rounding by the correction of that degree, not by the lower one; the
    features are 1 + 9 (+ 45) columns."""
    from ccdyn_studies import validation_residuals as vr
    rng = np.random.default_rng(3)
    u = rng.uniform(-10.0, 10.0, (400, 9))
    assert vr.servo_features(u, 1).shape == (400, 10)
    assert vr.servo_features(u, 2).shape == (400, 55)
    for degree in (1, 2):
        error = vr.servo_features(u, degree) @ rng.normal(size=(vr.servo_features(u, degree)
                                                                .shape[1], 3))
        w = vr.ridge_correction(u, error, degree, 0.0)
        assert vr.rmse(error - vr.servo_features(u, degree) @ w) < 1e-9 * vr.rmse(error)
    w = vr.ridge_correction(u, error, 1, 0.0)
    assert vr.rmse(error - vr.servo_features(u, 1) @ w) > 0.1 * vr.rmse(error)


def test_the_diagnostic_groups_with_the_splits_offset():
    """by_group's RMS is over the split's mean offset, so a group that is all offset keeps it."""
    from ccdyn_studies import validation_residuals as vr
    labels = ["rep1_a_x"] * 2 + ["rep1_b_y"] * 2
    error = np.array([[1.0, 0, 0], [1.0, 0, 0], [-1.0, 0, 0], [-1.0, 0, 0]])
    groups = vr.by_group(labels, error)
    assert groups == {"a_x": (2, 1.0), "b_y": (2, 1.0)}


def test_the_diagnostic_skips_without_the_data(monkeypatch, capsys):
    from ccdyn_studies import validation, validation_residuals as vr
    monkeypatch.setattr(validation, "reference_dir", lambda explicit=None: None)
    assert vr.main([]) == 0 and "skipped" in capsys.readouterr().out


@needs_data
@pytest.mark.slow  # 1293 static solves, about 4 s
def test_the_diagnostic_replays_the_pages_fit_to_its_figures():
    """The replay the diagnostic starts from gives the page's train and val RMSE (the stored
    fit in docs/figures/validation_results.json) to 0.01 mm."""
    from ccdyn_studies import validation_residuals as vr
    results = json.loads(vr.RESULTS.read_text())["robot"]
    data = vr.replay(REF, results)
    for split in ("train", "val"):
        assert math.isclose(vr.rmse(data[split][2]), results["splits"][split]["rmse_mm"],
                            abs_tol=0.01), split


def test_same_drive_pairs_finds_the_samples_at_one_drive():
    from ccdyn_studies import validation_residuals as vr
    u = np.array([[0.0] * 9, [0.01] + [0.0] * 8, [1.0] * 9, [0.0] * 8 + [0.04]])
    tip = np.array([[0.0, 0, 0], [3.0, 4.0, 0], [9.0, 9, 9], [0.0, 0, 1.0]])
    pairs = vr.same_drive_pairs(u, tip, delta=0.05)
    assert [(i, j) for i, j, _ in pairs] == [(0, 1), (0, 3), (1, 3)]
    assert pairs[0][2] == 5.0 and pairs[1][2] == 1.0


# ---- what the model can do on val (docs/studies/validation_capacity.py) ----------------------
def test_the_capacity_diagnostic_skips_without_the_data(monkeypatch, capsys):
    from ccdyn_studies import validation, validation_capacity as vc
    monkeypatch.setattr(validation, "reference_dir", lambda explicit=None: None)
    assert vc.main([]) == 0 and "skipped" in capsys.readouterr().out


@needs_data
def test_the_splits_model_fits_the_residuals_of_its_splits_side_by_side():
    """SplitsModel's residual is each split's own residual (its own mean offset, every k-th
    sample), concatenated, whatever u and tip fit_tdcr hands it."""
    from ccdyn_studies import validation_capacity as vc
    results = json.loads(vc.RESULTS.read_text())["robot"]
    config = study.load_tdcr_config(REF)
    data = {s: (*study.load_tdcr(REF, s), study.load_tdcr_times(REF, s))
            for s in ("tendon_pull", "val")}
    splits = {"tendon_pull": tuple(a[:12] for a in data["tendon_pull"]),
              "val": tuple(a[:8] for a in data["val"])}
    every = {"tendon_pull": 3, "val": 2}
    model = vc.SplitsModel(config, splits, every, **results["model"])
    plain = study.TDCRModel(config, **results["model"])
    x = np.asarray(results["x"], float)
    r = model.residual(x, None, None)
    parts = [plain.residual(x, u, tip, every=every[s], times=t, labels=labels)
             for s, (labels, u, tip, t) in splits.items()]
    assert r.shape == (3 * (4 + 4),)
    np.testing.assert_allclose(r, np.concatenate(parts), atol=1e-12)
    for part in parts:   # each split's offset subtracted on its own
        np.testing.assert_allclose(part.reshape(-1, 3).mean(axis=0), 0.0, atol=1e-15)


def test_last_motion_keeps_each_tendons_direction_within_its_pattern():
    from ccdyn_studies import validation_residuals as vr
    labels = ["rep1_a_x"] * 4 + ["rep1_b_y"] * 2
    u = np.array([[0.0, 0.0], [1.0, 0.0], [1.01, -1.0], [0.5, -1.0], [0.0, 0.0], [0.0, 1.0]])
    s = vr.last_motion(labels, u)
    np.testing.assert_array_equal(s, [[0, 0], [1, 0], [1, -1], [-1, -1], [0, 0], [0, 1]])
    a = vr.history_features(labels, u)
    assert a.shape == (6, 1 + 2 + 2 + 2)
    np.testing.assert_array_equal(a[3], [1.0, 0.5, -1.0, -1.0, -1.0, -0.5, 1.0])


def test_the_capacity_diagnostic_refuses_an_unknown_part():
    from ccdyn_studies import validation_capacity as vc
    with pytest.raises(SystemExit, match="--parts: choose from val,joint,train"):
        vc.main(["--parts", "val,everything"])
