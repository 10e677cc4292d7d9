"""Bad input gets a clear exception naming the argument and the rule, before any C code runs;
nothing segfaults, reads out of bounds or returns silent NaN."""
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import ccdyn_kernels
from ccdyn_gen.backends.c.build import CONTACT_SOURCE, c_include_dirs, c_sources
from ccdyn_gen import Robot, Segment

from . import sanitized

BACKENDS = ["c", "numpy"]
GOOD_Q = np.array([0.5, 0.5, 0.1, 0.6, 0.4, -0.2])
Z = np.zeros(6)


@pytest.fixture(params=BACKENDS)
def robot(request):
    return Robot.paper(backend=request.param)


class _Tripwire:
    """Stands in for the backend: any call means validation let bad input through."""
    name = "tripwire"

    def __getattr__(self, name):
        raise AssertionError(f"backend.{name} reached with bad input")


def calls(robot):
    return {
        "generalized_forces": lambda q, qd, x: robot.generalized_forces(q, qd, x),
        "load_terms": lambda q, qd, x: robot.load_terms(q, qd, x),
        "inverse_dynamics": lambda q, qd, x: robot.inverse_dynamics(q, qd, x),
        "forward_dynamics": lambda q, qd, x: robot.forward_dynamics(q, qd, x),
        "mass_matrix": lambda q, qd, x: robot.mass_matrix(q),
        "actuator_jacobian": lambda q, qd, x: robot.actuator_jacobian(q),
        "energy": lambda q, qd, x: robot.energy(q, qd),
    }


@pytest.mark.parametrize("index,label", [(0, "theta_1"), (1, "r_1"), (3, "theta_2"), (4, "r_2")])
@pytest.mark.parametrize("value", [0.0, -0.3])
def test_nonpositive_theta_or_r_is_rejected_before_the_backend(robot, index, label, value):
    robot._backend = _Tripwire()
    q = GOOD_Q.copy()
    q[index] = value
    for name, f in calls(robot).items():
        with pytest.raises(ValueError, match=rf"{label} .*must be > 0"):
            f(q, Z, Z)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("arg", ["q", "qd", "third"])
def test_non_finite_values_are_rejected(robot, bad, arg):
    robot._backend = _Tripwire()
    q, qd, x = GOOD_Q.copy(), Z.copy(), Z.copy()
    {"q": q, "qd": qd, "third": x}[arg][2] = bad
    name = {"q": "q", "qd": "qd"}.get(arg)
    for fname, f in calls(robot).items():
        if arg == "third" and fname in ("mass_matrix", "actuator_jacobian", "energy"):
            continue
        if arg == "qd" and fname in ("mass_matrix", "actuator_jacobian"):
            continue
        expected = name or ("tau_act" if fname == "forward_dynamics" else "qdd")
        with pytest.raises(ValueError, match=rf"{expected} must be finite"):
            f(q, qd, x)


@pytest.mark.parametrize("shape", [(5,), (7,), (2, 5), (), (6, 0)])
def test_wrong_shapes_are_rejected(robot, shape):
    robot._backend = _Tripwire()
    bad = np.full(shape, 0.5)
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 6\)"):
        robot.mass_matrix(bad)
    with pytest.raises(ValueError, match=r"qd must have shape"):
        robot.generalized_forces(GOOD_Q, bad, Z)


def test_batch_shapes_that_cannot_broadcast_are_rejected(robot):
    robot._backend = _Tripwire()
    with pytest.raises(ValueError, match="cannot broadcast"):
        robot.generalized_forces(np.tile(GOOD_Q, (3, 1)), np.zeros((2, 6)), Z)


@pytest.mark.parametrize("value,error", [
    ("0.5", TypeError), (["a"] * 6, TypeError), (GOOD_Q + 0j, TypeError),
    ([object()] * 6, TypeError), ([[0.5] * 6, [0.5] * 5], ValueError), (None, TypeError),
])
def test_values_that_are_not_real_numbers_are_rejected(robot, value, error):
    robot._backend = _Tripwire()
    with pytest.raises(error, match="q"):
        robot.mass_matrix(value)


def test_integer_and_non_contiguous_arrays_are_converted(robot):
    q_int = np.array([1, 1, 0, 1, 1, 0])
    assert np.array_equal(robot.mass_matrix(q_int), robot.mass_matrix(q_int.astype(float)))
    wide = np.zeros((4, 12))
    wide[:, ::2] = GOOD_Q
    strided = wide[:, ::2]
    assert not strided.flags.c_contiguous
    assert np.array_equal(robot.generalized_forces(strided, np.zeros((4, 6)), np.zeros((4, 6))),
                          robot.generalized_forces(np.ascontiguousarray(strided),
                                                   np.zeros((4, 6)), np.zeros((4, 6))))
    assert robot.generalized_forces(list(GOOD_Q), [0] * 6, (0,) * 6).shape == (6,)


def test_overflow_raises_instead_of_returning_nan(robot):
    with pytest.raises(FloatingPointError, match="not finite"):
        robot.generalized_forces(GOOD_Q, np.full(6, 1e200), Z)


@pytest.mark.parametrize("field", ["radius", "rest_length", "youngs_modulus",
                                   "bending_stiffness", "mass"])
@pytest.mark.parametrize("value", [0.0, -1.0, np.nan, np.inf])
def test_segment_parameters_out_of_range(field, value):
    params = dict(radius=0.0325, rest_length=0.24, youngs_modulus=15e6,
                  bending_stiffness=0.25, mass=0.255, damping=0.05)
    params[field] = value
    with pytest.raises(ValueError, match=rf"Segment\.{field} must be"):
        Segment(**params)


def test_segment_damping_may_be_zero_but_not_negative_or_other_types():
    assert Segment.paper(damping=0.0).damping == 0.0
    with pytest.raises(ValueError, match=r"Segment\.damping must be >= 0"):
        Segment.paper(damping=-0.01)
    with pytest.raises(TypeError, match=r"Segment\.mass must be a real number"):
        Segment.paper(mass="0.2")
    with pytest.raises(TypeError, match=r"Segment\.mass"):
        Segment.paper(mass=True)


def test_unknown_backend_mass_model_and_bad_robot_options():
    with pytest.raises(ValueError, match="backend must be 'c' or 'numpy'"):
        Robot.paper(backend="fortran")
    with pytest.raises(ValueError, match="mass_model must be one of"):
        Robot.paper(mass_model="lumped")
    with pytest.raises(ValueError, match="method must be 'direct', 'paper', 'aba' or 'cholesky'"):
        Robot.paper(backend="numpy").forward_dynamics(GOOD_Q, Z, Z, method="lu")
    with pytest.raises(ValueError, match="base_rotation must be a rotation"):
        Robot.paper(base_rotation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="gravity must have shape"):
        Robot.paper(gravity=(0, -9.8))
    with pytest.raises(ValueError, match="gravity must be finite"):
        Robot.paper(gravity=(0, np.nan, 0))
    with pytest.raises(TypeError, match=r"segments\[1\] must be a Segment"):
        Robot([Segment.paper(), "segment"])


def _state_strategy():
    shapes = hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=7)
    dtypes = st.sampled_from([np.float64, np.float32, np.int64, np.int8, np.complex128, np.bool_])
    return st.one_of(
        hnp.arrays(dtypes, shapes, elements=None),
        hnp.arrays(np.float64, st.tuples(st.integers(1, 3), st.just(6)),
                   elements=st.floats(allow_nan=True, allow_infinity=True, width=64)),
        hnp.arrays(np.float64, st.just((6,)), elements=st.floats(-1e6, 1e6)),
        st.lists(st.floats(-10, 10), min_size=0, max_size=8),
        st.text(max_size=3), st.none())


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
@given(q=_state_strategy(), qd=_state_strategy(), x=_state_strategy(),
       backend=st.sampled_from(BACKENDS), which=st.sampled_from(sorted(calls(None).keys())))
def test_fuzz_public_api_never_crashes_or_returns_nan(q, qd, x, backend, which):
    robot = _ROBOTS[backend]
    try:
        result = calls(robot)[which](q, qd, x)
    except (ValueError, TypeError, FloatingPointError, np.linalg.LinAlgError):
        return
    results = result if isinstance(result, tuple) else (
        tuple(result.values()) if isinstance(result, dict) else (result,))
    for r in results:
        assert np.all(np.isfinite(r))


_ROBOTS = {b: Robot.paper(backend=b) for b in BACKENDS}


@pytest.mark.slow  # a sanitizer build
@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_c_library_under_address_and_undefined_behaviour_sanitizers(tmp_path):
    driver = Path(__file__).with_name("c") / "sanitize_driver.c"
    run = sanitized.build_and_run(tmp_path / "sanitize_driver",
                                  [driver, *c_sources(), CONTACT_SOURCE], c_include_dirs(), 600)
    assert run.stdout.startswith("calls ")


def test_robot_sizes_and_parameters_cannot_be_changed_under_the_kernels(robot):
    with pytest.raises(AttributeError):
        robot.n_dof = 3
    with pytest.raises(AttributeError):
        robot.params = np.zeros(3)
    with pytest.raises(ValueError):
        robot.params[0] = 1.0
    assert robot.mass_matrix(GOOD_Q).shape == (6, 6)
