"""The thin C entry (ccdyn_gen/backends/c/csrc/ccdyn_python.c): same results as the validated cffi path,
and every input it cannot take as it is goes through the full path (conversion, broadcasting,
errors, warnings)."""
import warnings

import numpy as np
import pytest

from ccdyn_gen import IllConditionedWarning, Robot, SingularityWarning
from ccdyn_gen.backends.c import build as backends

pytestmark = pytest.mark.skipif(backends.load_fast_extension() is None,
                                reason="thin C entry unavailable")

FUNCS = ("generalized_forces", "inverse_dynamics", "forward_dynamics", "mass_matrix")


def _call(robot, name, q, qd, x):
    return getattr(robot, name)(q) if name == "mass_matrix" else getattr(robot, name)(q, qd, x)


def _slow(robot, name, q, qd, x):
    """The validated cffi path, as without the thin entry."""
    fast, robot._fast = robot._fast, None
    try:
        return _call(robot, name, q, qd, x)
    finally:
        robot._fast = fast


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
@pytest.mark.parametrize("name", FUNCS)
def test_thin_entry_equals_the_validated_path(name, coordinates):
    robot = Robot.paper(3, backend="c", coordinates=coordinates)
    assert robot._fast is not None
    rng = np.random.default_rng(2)
    for batch in ((), (4,), (2, 3)):
        q = np.empty(batch + (9,))
        q[..., 0::3] = rng.uniform(0.1, 2, batch + (3,))
        q[..., 1::3] = rng.uniform(0.1, 2, batch + (3,)) * (coordinates == "paper") + (
            rng.uniform(-1, 1, batch + (3,)) * (coordinates == "bending"))
        q[..., 2::3] = rng.uniform(0.1, 0.5, batch + (3,))
        qd, x = rng.normal(size=q.shape), rng.normal(size=q.shape)
        got = _call(robot, name, q, qd, x)
        assert type(got) is np.ndarray and np.array_equal(got, _slow(robot, name, q, qd, x))


def test_inputs_the_thin_entry_declines_take_the_full_path():
    robot = Robot.paper(backend="c")
    q = np.array([0.5, 0.4, 0.3, 0.8, 0.3, -1.0])
    qd, x = np.full(6, 0.1), np.full(6, 0.2)
    want = robot.generalized_forces(q, qd, x)
    for args in ((q.tolist(), qd, x), (q, qd.astype(np.float32), x), (q, qd[None, :], x),
                 (np.asfortranarray(np.stack([q, q]))[:, :], qd, x), (q, qd, x.astype(int)),
                 (np.stack([q, q])[:, ::1], qd, x)):
        got = robot.generalized_forces(*args)
        assert np.allclose(np.reshape(got, (-1, 6))[0],
                           robot.generalized_forces(q, qd, np.asarray(args[2], float)))
    assert np.array_equal(robot.generalized_forces(q, qd, x), want)
    with pytest.raises(TypeError, match="must be real"):
        robot.generalized_forces(q.astype(complex), qd, x)
    with pytest.raises(ValueError, match=r"theta_2 = q\[\.\.\., 3\] must be > 0"):
        robot.forward_dynamics(np.array([0.5, 0.4, 0.3, -0.8, 0.3, -1.0]), qd, x)
    with pytest.raises(ValueError, match="qd must be finite"):
        robot.inverse_dynamics(q, np.array([np.nan] + [0.0] * 5), x)
    with pytest.raises(FloatingPointError, match="overflow"):
        robot.generalized_forces(q, np.full(6, 1e200), x)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 6\)"):
        robot.mass_matrix(q[:3])


def test_near_straight_paper_states_still_warn():
    robot = Robot.paper(backend="c")
    q = robot.state_from_curvature(1e-5 / 0.24, 0.3)
    with pytest.warns(IllConditionedWarning):
        robot.forward_dynamics(q, np.zeros(6), np.zeros(6))
    with pytest.warns(SingularityWarning):
        robot.inverse_dynamics(q, np.zeros(6), np.zeros(6))
    bending = robot.with_options(coordinates="bending")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bending.forward_dynamics(np.zeros(6) + [0, 0, 0.24] * 2, np.zeros(6), np.zeros(6))


def test_thin_entry_is_thread_safe():
    from concurrent.futures import ThreadPoolExecutor
    robot = Robot.paper(4, backend="c")
    rng = np.random.default_rng(5)
    states = []
    for _ in range(48):
        q = np.empty(12)
        q[0::3], q[1::3], q[2::3] = rng.uniform(0.2, 2, 4), rng.uniform(0.1, 1, 4), rng.normal(size=4)
        states.append((q, rng.normal(size=12), rng.normal(size=12)))
    serial = [robot.forward_dynamics(*s) for s in states]
    with ThreadPoolExecutor(max_workers=4) as pool:
        threaded = list(pool.map(lambda s: robot.forward_dynamics(*s), states))
    assert all(np.array_equal(a, b) for a, b in zip(serial, threaded))


def test_thin_entry_object_checks_its_robot_and_declines_bad_calls():
    """Kernels(n_segments, p) is made once per robot; it refuses a bad robot at construction
    and declines (None) any call it cannot take, so the full path explains it."""
    fast = backends.load_fast_extension()
    robot = Robot.paper(2, backend="c")
    with pytest.raises(ValueError, match="n_segments must be >= 1"):
        fast.Kernels(0, robot.params)
    with pytest.raises(ValueError, match="ccdyn_param_size"):
        fast.Kernels(3, robot.params)
    k = fast.Kernels(2, robot.params)
    q, qd = np.array([0.5, 0.4, 0.3, 0.8, 0.3, -1.0]), np.full(6, 0.1)
    assert np.array_equal(k.forward_dynamics(q, qd, qd, "direct"),
                          robot.forward_dynamics(q, qd, qd))
    assert k.forward_dynamics(q, qd, qd, "exact") is None
    assert k.generalized_forces(q, qd) is None and k.mass_matrix(q[:3]) is None
    assert k.generalized_forces(np.r_[-0.5, q[1:]], qd, qd) is None   # outside the chart
    with pytest.raises(ValueError, match="method must be"):
        robot.forward_dynamics(q, qd, qd, method="exact")


def _mapped_robots(coordinates):
    """A robot of two sections of 4 and 3 arcs, and the same with three tendons (one through
    both sections): both have an actuation map (_arc_map)."""
    from ccdyn_gen import Segment, Tendon
    sections = [Segment.paper()] * 2
    arcs = Robot(sections, backend="c", coordinates=coordinates, arcs=(4, 3))
    tendons = arcs.with_options(tendons=[Tendon(1, 0.3, 0.02), Tendon(0, 2.4, 0.015),
                                         Tendon(1, [4.5, 1.0], [0.02, 0.01])])
    return arcs, tendons


def _mapped_states(robot, batch, rng):
    kappa = rng.uniform(0.5, 3.0, batch + (2,))
    q = np.stack([robot.state_from_curvature(k, p) for k, p in zip(
        kappa.reshape(-1, 2), rng.uniform(-3, 3, (kappa.size // 2, 2)))])
    q = q.reshape(batch + (robot.n_dof,))
    return q, rng.normal(size=q.shape)


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_the_thin_entry_maps_the_actuation_of_arcs_and_tendons_as_python_does(coordinates):
    """Sections of several arcs and tendons: the thin entry takes the robot's own actuation
    (three forces per section, or the tensions) and maps it onto the arcs in C, with the
    result of the validated path (Python's map, then the arcs' forward dynamics), bit for
    bit."""
    rng = np.random.default_rng(7)
    for robot in _mapped_robots(coordinates):
        m = robot.n_actuators
        for batch in ((), (3,), (2, 2)):
            q, qd = _mapped_states(robot, batch, rng)
            tau = rng.uniform(0.0, 2.0, batch + (m,))
            direct = robot._fast.forward_dynamics(q, qd, tau, "direct")
            assert direct is not None and direct.shape == q.shape
            mapped = robot._fast.actuation(tau)
            assert mapped is not None and mapped.shape == q.shape
            fast, robot._fast = robot._fast, None
            try:
                want_tau = robot._actuation(tau)
                want = robot.forward_dynamics(q, qd, tau)
                want_aba = robot.forward_dynamics(q, qd, tau, method="aba")
            finally:
                robot._fast = fast
            # the same sums in the same order (TendonMap.per_arc): bit for bit
            assert np.array_equal(mapped, want_tau) and np.array_equal(direct, want)
            assert np.array_equal(robot.forward_dynamics(q, qd, tau, method="aba"), want_aba)


def test_a_call_on_arcs_or_tendons_runs_no_python_map(monkeypatch):
    """The per-call path of a robot with an actuation map does not go through Robot._actuation
    (the Python map and its checks) on good input, only on input the thin entry declines."""
    arcs, tendons = _mapped_robots("bending")
    calls = []
    original = Robot._actuation
    monkeypatch.setattr(Robot, "_actuation",
                        lambda self, tau: calls.append(1) or original(self, tau))
    for robot in (arcs, tendons):
        q, qd = _mapped_states(robot, (), np.random.default_rng(3))
        tau = np.full(robot.n_actuators, 0.5)
        robot.forward_dynamics(q, qd, tau)
        assert calls == []
        robot.forward_dynamics(q, qd, tau.tolist())   # a list: the validated path
        assert calls == [1]
        calls.clear()


def test_bad_actuation_of_arcs_and_tendons_still_raises_by_name():
    """What the thin entry declines (not finite, negative tensions, wrong shape) reaches the
    validated path and its errors."""
    arcs, tendons = _mapped_robots("bending")
    q, qd = _mapped_states(arcs, (), np.random.default_rng(4))
    bad = np.array([0.1, np.nan, 0.2, 0.1, 0.1, 0.1])
    with pytest.raises(ValueError, match="tau_act must be finite"):
        arcs.forward_dynamics(q, qd, bad)
    with pytest.raises(ValueError, match=r"tau_act must have shape \(\.\.\., 6\)"):
        arcs.forward_dynamics(q, qd, np.zeros(5))
    with pytest.raises(ValueError, match=r"tension of tendon 1 \(tendons\[1\]\) must be >= 0"):
        tendons.forward_dynamics(q, qd, np.array([1.0, -0.5, 2.0]))
    with pytest.raises(ValueError, match="tensions must be finite"):
        tendons.forward_dynamics(q, qd, np.array([1.0, np.inf, 2.0]))
    with pytest.raises(ValueError, match=r"tensions must have shape \(\.\.\., 3\)"):
        tendons.forward_dynamics(q, qd, np.zeros(4))
    assert tendons._fast.actuation(np.array([1.0, -0.5, 2.0])) is None
    assert tendons._fast.actuation(np.zeros((2, 4))) is None
    with pytest.raises(ValueError, match="tensions must be finite"):
        tendons._actuation(np.array([1.0, np.nan, 2.0]))


def test_the_thin_entry_refuses_a_bad_actuation_map():
    fast = backends.load_fast_extension()
    robot = Robot.paper(2, backend="c")
    for bad in (np.ones((5, 2)), np.ones(6), np.ones((6, 2), dtype=np.float32),
                np.full((6, 2), np.nan), np.ones((6, 0))):
        with pytest.raises(ValueError, match="actuation_map"):
            fast.Kernels(2, robot.params, bad)
    plain = fast.Kernels(2, robot.params)
    assert plain.actuation(np.ones(6)) is None   # no map


def test_bench_table_of_the_actuation_maps():
    """`ccdyn bench` times forward dynamics of arcs and tendons beside plain segments."""
    from ccdyn_gen.bench import api
    rows = api.actuation_maps(((1, 2),), repeat=3)
    assert [r["robot"] for r in rows] == ["plain segments", "arcs", "tendons"]
    assert all(r["n"] == 6 and r["c_python"] > 0 for r in rows)
    assert rows[0]["vs_plain"] == 1.0
    table = api.actuation_maps_table(rows)
    assert "| 1 | 2 | 6 | tendons |" in table and table.count("\n") == 4


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_the_derivatives_through_the_thin_entry_equal_the_validated_path(coordinates):
    """inverse_dynamics_derivatives and forward_dynamics_derivatives (and linearize) of good
    arrays go through the thin entry, single states and batches, plain segments, sections of
    several arcs and tendons (the actuation mapped in C): bit for bit the validated path's;
    what it declines (a list, a paper-chart state near straight, a negative tension) takes
    that path, with its warnings and errors."""
    rng = np.random.default_rng(17)
    plain = Robot.paper(3, backend="c", coordinates=coordinates)
    for robot in (plain, *_mapped_robots(coordinates)):
        for batch in ((), (3,), (2, 2)):
            if robot is plain:
                count = int(np.prod(batch, dtype=int))
                q = np.stack([plain.state_from_curvature(rng.uniform(0.5, 3.0, 3),
                                                         rng.uniform(-3, 3, 3))
                              for _ in range(count)]).reshape(batch + (9,))
                qd = rng.normal(size=q.shape)
            else:
                q, qd = _mapped_states(robot, batch, rng)
            tau = rng.uniform(0.0, 2.0, batch + (robot.n_actuators,))
            qdd = rng.normal(size=q.shape)
            assert robot._fast.forward_dynamics_derivatives(q, qd, tau) is not None
            got = (robot.forward_dynamics_derivatives(q, qd, tau),
                   robot.inverse_dynamics_derivatives(q, qd, qdd), robot.linearize(q, qd, tau))
            fast, robot._fast = robot._fast, None
            try:
                want = (robot.forward_dynamics_derivatives(q, qd, tau),
                        robot.inverse_dynamics_derivatives(q, qd, qdd),
                        robot.linearize(q, qd, tau))
            finally:
                robot._fast = fast
            for g, w in zip(got, want):
                assert all(np.array_equal(a, b) for a, b in zip(g, w))
    q, qd = plain.state_from_curvature([2.0, 3.0, 1.0], [0.5, 1.0, 2.0]), np.zeros(9)
    tau = np.zeros(9)
    assert np.array_equal(plain.forward_dynamics_derivatives(q.tolist(), qd, tau)[0],
                          plain.forward_dynamics_derivatives(q, qd, tau)[0])
    with pytest.raises(ValueError, match="qd must be finite"):
        plain.forward_dynamics_derivatives(q, np.full(9, np.nan), tau)
    if coordinates == "paper":
        straight = plain.state_from_curvature([1e-5 / 0.24] * 3, [0.3] * 3)
        assert plain._fast.forward_dynamics_derivatives(straight, qd, tau) is None
        with pytest.warns(IllConditionedWarning):
            plain.forward_dynamics_derivatives(straight, qd, tau)
    tendons = _mapped_robots(coordinates)[1]
    q, qd = _mapped_states(tendons, (), rng)
    negative = -np.ones(tendons.n_actuators)
    assert tendons._fast.forward_dynamics_derivatives(q, qd, negative) is None
    with pytest.raises(ValueError):
        tendons.forward_dynamics_derivatives(q, qd, negative)


@pytest.mark.parametrize("coordinates", ["paper", "bending"])
def test_the_derivatives_with_loads_through_the_thin_entry_equal_the_validated_path(
        coordinates):
    """With a tip wrench, a moving base and the derivative by the tip wrench, one state goes
    through the thin entry too (the loads of ccdyn.h built in Robot): every matrix, and
    linearize's E, bit for bit the validated path's; a wrench that is not finite or of the
    wrong size takes that path and its error."""
    rng = np.random.default_rng(23)
    arcs = _mapped_robots(coordinates)[0]
    for robot in (Robot.paper(3, backend="c", coordinates=coordinates), arcs):
        q = robot.state_from_curvature(rng.uniform(0.5, 3.0, len(robot.sections)),
                                       rng.uniform(-3, 3, len(robot.sections)))
        qd, qdd = rng.normal(size=q.shape), rng.normal(size=q.shape)
        tau = rng.uniform(0.0, 2.0, robot.n_actuators)
        w = [0.1, -0.2, 0.05, 0.01, 0.0, -0.02]
        base = [0.1, 0.0, -0.2, 0.3, 0.1, 0.0, 0.2, -0.1, 0.4]
        for loads in (dict(tip_wrench=w), dict(base_motion=base),
                      dict(tip_wrench=np.array(w), base_motion=base), {}):
            for wd in (False, True):
                assert robot._thin_derivatives("forward_dynamics_derivatives", q, qd, tau,
                                               loads.get("tip_wrench"),
                                               loads.get("base_motion"), wd) is not None

                def calls():
                    return (robot.forward_dynamics_derivatives(q, qd, tau, wrench_derivative=wd,
                                                               **loads),
                            robot.inverse_dynamics_derivatives(q, qd, qdd, wrench_derivative=wd,
                                                               **loads),
                            robot.linearize(q, qd, tau, wrench_derivative=wd, **loads))
                got = calls()
                fast, robot._fast = robot._fast, None
                try:
                    want = calls()
                finally:
                    robot._fast = fast
                for g, v in zip(got, want):
                    assert len(g) == len(v) and all(np.array_equal(a, b) for a, b in zip(g, v))
    plain = Robot.paper(3, backend="c", coordinates=coordinates)
    q = plain.state_from_curvature([2.0, 3.0, 1.0], [0.5, 1.0, 2.0])
    zeros = np.zeros(9)
    for bad in ([np.nan] + [0.0] * 5, [0.0] * 5):
        assert plain._thin_derivatives("forward_dynamics_derivatives", q, zeros, zeros, bad,
                                       None, False) is None
        with pytest.raises(ValueError, match="tip_wrench"):
            plain.forward_dynamics_derivatives(q, zeros, zeros, tip_wrench=bad)
