"""Bad input to the Python API: one clear ValueError or TypeError naming the argument and the
rule (size limits, t_eval, duration, threads, booleans), and batches of 0 states answered the
same way by both backends."""
import numpy as np
import pytest

from ccdyn_gen import Robot, Segment
from ccdyn_gen.core import validation
from ccdyn_gen.simulation.simulate import simulate

BACKENDS = ["numpy", "c"]
PAPER_FILE = validation.__file__.replace("core/validation.py", "files/robots/paper.toml")


@pytest.fixture(scope="module")
def paper():
    return Robot.paper(backend="numpy")


def paper_file_with(key, value):
    """The paper's robot file with the top-level `key` set to `value` (TOML text)."""
    lines = [line for line in open(PAPER_FILE).read().splitlines()
             if not line.startswith(f"{key} =")]
    return f"{key} = {value}\n" + "\n".join(lines) + "\n"


def paper_state(robot):
    return robot.state_from_curvature(kappa=0.13, phi=-np.pi / 2)


# ---- size limits ------------------------------------------------------------------------
def test_arcs_per_section_have_a_stated_limit():
    with pytest.raises(ValueError, match=f"arcs must be at most {validation.MAX_ARCS} per "
                                         "section, got 1000000"):
        Robot([Segment.paper()], arcs=1000000, backend="numpy")
    with pytest.raises(ValueError, match="at most 64 per section, got 65"):
        Robot([Segment.paper()] * 2, arcs=[1, 65], backend="numpy")


def test_arcs_in_all_and_sections_have_a_stated_limit():
    limit = validation.MAX_SEGMENTS
    with pytest.raises(ValueError, match=f"at most {limit} arcs in all sections together, got "
                                         f"{5 * 64}"):
        Robot([Segment.paper()] * 5, arcs=64, backend="numpy")
    with pytest.raises(ValueError, match=f"segments: at most {limit} sections"):
        Robot([Segment.paper()] * (limit + 1), backend="numpy")


def test_a_robot_file_with_a_million_arcs_is_refused_naming_the_key(tmp_path):
    path = tmp_path / "arcs.toml"
    path.write_text(paper_file_with("arcs", "1000000"))
    with pytest.raises(ValueError, match=r"arcs\.toml: arcs: .*at most 64 per section"):
        Robot.from_file(path)


def test_a_robot_file_nested_too_deeply_is_a_value_error(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text(paper_file_with("gravity", "[" * 5000 + "]" * 5000))
    with pytest.raises(ValueError, match=r"deep\.toml: .*nested too deeply"):
        Robot.from_file(path)


# ---- simulate's arguments ----------------------------------------------------------------
def test_t_eval_must_be_finite(paper):
    q0 = paper_state(paper)
    with pytest.raises(ValueError, match=r"t_eval must be finite .*t_eval\[1\] = nan"):
        simulate(paper, q0, None, 0.01, t_eval=[0.0, np.nan])


def test_the_samples_have_a_stated_limit(paper):
    q0 = paper_state(paper)
    with pytest.raises(ValueError, match=f"t_eval: at most {validation.MAX_SAMPLES} samples"):
        simulate(paper, q0, None, 1.0, t_eval=np.linspace(0, 1, validation.MAX_SAMPLES + 1))
    with pytest.raises(ValueError, match="a run longer than 1000 s needs t_eval"):
        simulate(paper, q0, None, 1e4)


@pytest.mark.parametrize("duration", ["1", b"1", True, None, [1.0]])
def test_duration_must_be_a_number(paper, duration):
    with pytest.raises(TypeError, match="duration must be a number of seconds"):
        simulate(paper, paper_state(paper), None, duration)


@pytest.mark.parametrize("threads, error", [(0, ValueError), (-3, ValueError),
                                            (1.5, TypeError), ("2", TypeError),
                                            (True, TypeError)])
def test_threads_must_be_a_positive_integer(paper, threads, error):
    q0s = np.stack([paper_state(paper)] * 2)
    with pytest.raises(error, match="threads must be None .* or an integer >= 1"):
        simulate(paper, q0s, None, 0.01, threads=threads)


@pytest.mark.parametrize("backend", BACKENDS)
def test_boolean_arrays_are_refused(backend):
    robot = Robot.paper(backend=backend)
    q = paper_state(robot)
    flags = np.ones(robot.n_dof, dtype=bool)
    zero = np.zeros(robot.n_dof)
    with pytest.raises(TypeError, match="q must be an array of real numbers, not booleans"):
        robot.mass_matrix(flags)
    with pytest.raises(TypeError, match="qd must be an array of real numbers, not booleans"):
        robot.forward_dynamics(q, flags, zero)
    with pytest.raises(TypeError, match="q0 must be an array of real numbers, not booleans"):
        simulate(robot, flags, None, 0.01)
    with pytest.raises(TypeError, match="qd0 must be an array of real numbers, not booleans"):
        simulate(robot, q, flags, 0.01)


# ---- a batch of 0 states -------------------------------------------------------------------
def zero_batch_calls(robot):
    n = robot.n_dof
    Z = np.zeros((0, n))
    return dict(
        generalized_forces=lambda: robot.generalized_forces(Z, Z, Z),
        generalized_forces_wrench=lambda: robot.generalized_forces(Z, Z, Z,
                                                                   tip_wrench=np.ones(6)),
        inverse_dynamics=lambda: robot.inverse_dynamics(Z, Z, Z),
        mass_matrix=lambda: robot.mass_matrix(Z),
        forward_dynamics=lambda: robot.forward_dynamics(Z, Z, Z),
        forward_dynamics_aba=lambda: robot.forward_dynamics(Z, Z, Z, method="aba"),
        forward_dynamics_wrench=lambda: robot.forward_dynamics(Z, Z, Z, tip_wrench=np.ones(6)),
        energy=lambda: robot.energy(Z, Z),
        inverse_dynamics_derivatives=lambda: robot.inverse_dynamics_derivatives(Z, Z, Z),
        forward_dynamics_derivatives=lambda: robot.forward_dynamics_derivatives(Z, Z, Z),
        linearize=lambda: robot.linearize(Z, Z, Z),
        actuator_jacobian=lambda: robot.actuator_jacobian(Z),
        tip_position=lambda: robot.tip_position(Z),
        simulate=lambda: simulate(robot, Z, None, 0.01),
        simulate_at_rest=lambda: simulate(robot, Z, Z, 0.01),
    )


def shapes(value):
    if isinstance(value, (tuple, list)) and not isinstance(value, np.ndarray):
        return type(value).__name__, [shapes(v) for v in value]
    return np.shape(value)


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_a_batch_of_0_states_gets_empty_results_of_the_same_shape_on_both_backends(
        coordinates):
    answers = {}
    for backend in BACKENDS:
        robot = Robot.paper(backend=backend, coordinates=coordinates)
        answers[backend] = {name: shapes(call())
                            for name, call in zero_batch_calls(robot).items()}
    assert answers["numpy"] == answers["c"]
    n = 6
    got = answers["c"]
    assert got["mass_matrix"] == (0, n, n) and got["forward_dynamics"] == (0, n)
    assert got["linearize"] == ("tuple", [(0, 2 * n, 2 * n), (0, 2 * n, n)])
    assert got["simulate"] == ("list", [])


def test_a_batch_of_0_states_on_an_executor_is_an_empty_list(paper):
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(1) as pool:
        assert simulate(paper, np.zeros((0, 6)), None, 0.01, executor=pool) == []


def test_a_batch_of_0_states_of_the_wrong_width_is_refused(paper):
    with pytest.raises(ValueError, match=r"must have shape \(\.\.\., 6\)"):
        paper.mass_matrix(np.zeros((0, 5)))
    with pytest.raises(ValueError, match=r"shape \(B, 6\), got \(0, 5\)"):
        simulate(paper, np.zeros((0, 5)), None, 0.01)
