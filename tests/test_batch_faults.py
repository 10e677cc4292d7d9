"""A batch keeps what it computed: a state whose callable raises gets its own status and
message and the other states' trajectories are returned (locally on threads, with solve_ivp
and on a process pool); a process-pool worker killed on one chunk costs only that chunk;
KeyboardInterrupt from a callable still propagates."""
import os
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from ccdyn_gen import paper_case, simulate
from ccdyn_gen.simulation.distributed import LOST
from ccdyn_gen.simulation.results import SimulationStopped

B = 8
BAD = 3       # the state whose callable raises
KILLED = 2    # the state whose worker dies
DURATION = 0.02
ROBOT, Q0, _QD0, TAU = paper_case("out-of-plane")
Q0S = Q0 * (1 + 0.01 * np.arange(B))[:, None]


def _is_state(q, k):
    """Whether q is state k's initial coordinates (the callables below see the robot's chart,
    converted from the run chart, hence a tolerance; the states are 1 % apart)."""
    return abs(q[0] - Q0S[k, 0]) < 1e-9 and abs(q[1] - Q0S[k, 1]) < 1e-9


def good_actuation(t, q, qd):   # module level: picklable
    return TAU * (1.0 + 0.5 * np.sin(20.0 * t))


def raising_actuation(t, q, qd):
    if _is_state(q, BAD):
        raise ValueError("no actuation for this state")
    return good_actuation(t, q, qd)


def raising_wrench(t, q, qd):
    if _is_state(q, BAD):
        raise RuntimeError("no wrench for this state")
    return np.zeros(6)


def killing_actuation(t, q, qd):
    if _is_state(q, KILLED):
        time.sleep(4.0)   # the other worker finishes every other chunk meanwhile
        os._exit(1)       # the worker dies
    return good_actuation(t, q, qd)


def interrupting_actuation(t, q, qd):
    if _is_state(q, BAD):
        raise KeyboardInterrupt
    return good_actuation(t, q, qd)


_GOOD = {}


def _good(**options):
    """The batch with good_actuation (each state's reference), once per set of options."""
    key = tuple(sorted(options.items()))
    if key not in _GOOD:
        _GOOD[key] = _batch(good_actuation, **options)[0]
    return _GOOD[key]


def _batch(actuation, **options):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        trajectories = simulate(ROBOT, Q0S, None, DURATION, actuation=actuation,
                                progress=False, **options)
    return trajectories, [str(w.message) for w in caught if w.category is SimulationStopped]


def _same(a, b):
    assert a.status == b.status == 0
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("options", [dict(threads=2), dict(threads=1),
                                     dict(integrator="solve_ivp")],
                         ids=["cvode-threads", "cvode-one-thread", "solve_ivp"])
def test_a_raising_callable_costs_only_its_state(options):
    good = _good(**options)
    trajectories, stopped = _batch(raising_actuation, **options)
    assert len(trajectories) == B
    for k, (traj, ref) in enumerate(zip(trajectories, good)):
        if k != BAD:
            _same(traj, ref)
    bad = trajectories[BAD]
    assert bad.status == -1
    assert "actuation callable raised ValueError" in bad.message
    assert "no actuation for this state" in bad.message
    assert len(bad.t) >= 1 and bad.t[-1] < DURATION   # the part computed before it raised
    assert stopped and "1 of 8 runs stopped early" in stopped[0]


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_a_raising_wrench_callable_is_named_in_its_state():
    trajectories, _ = _batch(good_actuation, tip_wrench=raising_wrench, threads=2)
    assert [tr.status for tr in trajectories].count(0) == B - 1
    assert trajectories[BAD].status == -1
    assert "tip_wrench callable raised RuntimeError" in trajectories[BAD].message


@pytest.mark.parametrize("integrator", ["cvode", "solve_ivp"])
def test_a_single_run_whose_callable_raises_ends_with_a_status(integrator):
    with pytest.warns(SimulationStopped, match="actuation callable raised ValueError"):
        traj = simulate(ROBOT, Q0S[BAD], None, DURATION, actuation=raising_actuation,
                        integrator=integrator, progress=False)
    assert traj.status == -1 and "no actuation for this state" in traj.message


@pytest.mark.parametrize("threads", [1, 2])
def test_keyboard_interrupt_from_a_callable_propagates(threads):
    with pytest.raises(KeyboardInterrupt):
        simulate(ROBOT, Q0S, None, DURATION, actuation=interrupting_actuation,
                 threads=threads, progress=False)
    again = simulate(ROBOT, Q0S[:2], None, DURATION, actuation=good_actuation, threads=threads,
                     progress=False)
    assert [tr.status for tr in again] == [0, 0]


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_a_raising_callable_on_a_process_pool_costs_only_its_state():
    good = _good()
    with ProcessPoolExecutor(2) as pool:
        trajectories, _ = _batch(raising_actuation, executor=pool, chunk_size=2)
    for k, (traj, ref) in enumerate(zip(trajectories, good)):
        if k != BAD:
            _same(traj, ref)
    assert trajectories[BAD].status == -1
    assert "actuation callable raised ValueError" in trajectories[BAD].message


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_a_killed_worker_costs_only_its_chunk():
    good = _good()
    with ProcessPoolExecutor(2) as pool:
        trajectories, stopped = _batch(killing_actuation, executor=pool, chunk_size=1)
    assert len(trajectories) == B
    lost = trajectories[KILLED]
    assert lost.status == LOST and len(lost.t) == 0 and lost.q.shape == (0, ROBOT.n_dof)
    assert "not run: the executor lost the chunk of states 2" in lost.message
    assert "BrokenProcessPool" in lost.message
    for k, (traj, ref) in enumerate(zip(trajectories, good)):
        if k != KILLED:
            _same(traj, ref)
    assert any("the executor lost 1 chunk(s) (states 2)" in m for m in stopped)
