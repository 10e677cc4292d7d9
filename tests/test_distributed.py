"""Batch runs on an executor: a process pool and a Dask LocalCluster give the local batch's
trajectories bit for bit; a Robot pickles on both backends; bad input is refused by name."""
import pickle
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

from ccdyn_gen import Robot, Segment, paper_case, simulate


def _batch(B=6, seed=0):
    robot, q0, qd0, tau = paper_case("out-of-plane")
    rng = np.random.default_rng(seed)
    Q0 = np.tile(q0, (B, 1))
    Q0[:, 0::3] *= rng.uniform(0.7, 1.3, (B, robot.n_segments))
    Q0[:, 2::3] += rng.uniform(-0.5, 0.5, (B, robot.n_segments))
    taus = tau * rng.uniform(0.5, 1.5, (B, 1))
    return robot, Q0, taus


def _same(local, remote):
    assert len(local) == len(remote)
    for a, b in zip(local, remote):
        assert np.array_equal(a.t, b.t) and np.array_equal(a.q, b.q)
        assert np.array_equal(a.qd, b.qd) and np.array_equal(a.tau, b.tau)
        assert a.status == b.status


def tension_free_actuation(t, q, qd):   # module level: picklable
    return np.full(6, 0.1 * np.sin(10.0 * t))


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_a_robot_round_trips_through_pickle(backend):
    robot = Robot([Segment.paper(damping=0.02), Segment.paper()], arcs=[1, 2],
                  coordinates="bending", damping_model="isotropic", tip_mass=0.05,
                  tip_offset=(0.0, 0.0, 0.01), backend=backend)
    moved = robot.at_base_pose(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
                               (0.1, 0.2, 0.3))
    for r in (robot, moved):
        back = pickle.loads(pickle.dumps(r))
        assert back.backend == r.backend and back.arcs == r.arcs
        assert np.array_equal(back.params, r.params)
        q = r.state_from_curvature(0.5, 0.3)
        qd = np.linspace(-0.1, 0.1, r.n_dof)
        tau = np.linspace(0.0, 1.0, r.n_actuators)
        assert np.array_equal(back.forward_dynamics(q, qd, tau), r.forward_dynamics(q, qd, tau))


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_process_pool_equals_the_local_batch():
    robot, Q0, taus = _batch()
    local = simulate(robot, Q0, None, 0.1, actuation=taus, progress=False)
    with ProcessPoolExecutor(2) as pool:
        remote = simulate(robot, Q0, None, 0.1, actuation=taus, executor=pool, progress=False)
        small = simulate(robot, Q0, None, 0.1, actuation=taus, executor=pool, chunk_size=1,
                         progress=False)
        wrench = np.zeros((len(Q0), 6))
        wrench[:, 1] = np.linspace(-0.5, 0.5, len(Q0))
        loaded_local = simulate(robot, Q0, None, 0.05, actuation=tension_free_actuation,
                                tip_wrench=wrench, progress=False)
        loaded = simulate(robot, Q0, None, 0.05, actuation=tension_free_actuation,
                          tip_wrench=wrench, executor=pool, chunk_size=4, progress=False)
    _same(local, remote)
    _same(local, small)
    _same(loaded_local, loaded)


def test_bad_executor_input_is_refused_by_name():
    robot, Q0, taus = _batch(B=2)
    with ThreadPoolExecutor(1) as pool:
        with pytest.raises(TypeError, match="actuation: a callable sent to an executor"):
            simulate(robot, Q0, None, 0.01, actuation=lambda t, q, qd: np.zeros(6),
                     executor=pool)
        with pytest.raises(ValueError, match="chunk_size must be a positive integer"):
            simulate(robot, Q0, None, 0.01, executor=pool, chunk_size=0)
        with pytest.raises(ValueError, match="executor: runs a batch"):
            simulate(robot, Q0[0], None, 0.01, executor=pool)
    with pytest.raises(ValueError, match="chunk_size: only with an executor"):
        simulate(robot, Q0, None, 0.01, chunk_size=2)


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_dask_local_cluster_equals_the_local_batch():
    distributed = pytest.importorskip("distributed")
    robot, Q0, taus = _batch(B=5, seed=1)
    local = simulate(robot, Q0, None, 0.1, actuation=taus, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = simulate(robot, Q0, None, 0.1, actuation=taus,
                          executor=client.get_executor(), progress=False)
        # Dask sends callables with cloudpickle: a lambda travels
        lam = simulate(robot, Q0[:2], None, 0.02, actuation=lambda t, q, qd: np.zeros(6),
                       executor=client.get_executor(), progress=False)
    _same(local, remote)
    assert len(lam) == 2 and all(tr.status == 0 for tr in lam)
