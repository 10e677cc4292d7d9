"""Batch throughput on an executor against the local batch, side by side in one run:
robot-seconds simulated per wall second for B states of the paper's out-of-plane case on the
local threads, on a ProcessPoolExecutor and (with Dask installed) on a LocalCluster.

    python -m ccdyn_gen.bench.distributed [--batch 256] [--duration 1.0] [--workers 2]
"""
import argparse
import os
import platform
import sys
import time

import numpy as np

from ..simulation.cases import paper_case
from ..simulation.simulate import simulate


def _states(B, seed=0):
    robot, q0, qd0, tau = paper_case("out-of-plane")
    rng = np.random.default_rng(seed)
    Q0 = np.tile(q0, (B, 1))
    Q0[:, 0::3] *= rng.uniform(0.7, 1.3, (B, robot.n_segments))
    return robot, Q0, tau


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main(batch=256, duration=1.0, workers=2, file=sys.stdout):
    robot, Q0, tau = _states(batch)
    rows = []
    simulate(robot, Q0[:2], None, 0.01, actuation=tau, progress=False)   # build, warm up
    local, wall = _timed(lambda: simulate(robot, Q0, None, duration, actuation=tau,
                                          progress=False))
    rows.append(("local batch (threads of one process)", wall, True))
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(workers) as pool:
        simulate(robot, Q0[:workers], None, 0.01, actuation=tau, executor=pool,
                 progress=False)   # start the workers, load the compiled code
        remote, wall = _timed(lambda: simulate(robot, Q0, None, duration, actuation=tau,
                                               executor=pool, threads=1, progress=False))
    rows.append((f"ProcessPoolExecutor, {workers} workers", wall, _equal(local, remote)))
    try:
        import distributed
    except ImportError:
        distributed = None
    if distributed is not None:
        with distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as cluster, \
                distributed.Client(cluster) as client:
            ex = client.get_executor()
            simulate(robot, Q0[:workers], None, 0.01, actuation=tau, executor=ex,
                     progress=False)
            remote, wall = _timed(lambda: simulate(robot, Q0, None, duration, actuation=tau,
                                                   executor=ex, threads=1, progress=False))
        rows.append((f"Dask LocalCluster, {workers} worker processes", wall,
                     _equal(local, remote)))
    print(f"B = {batch} states of the out-of-plane case, {duration:g} s each; "
          f"{os.cpu_count()} CPUs, {platform.machine()}, Python {platform.python_version()}",
          file=file)
    print(f"| {'where':<44} | wall (s) | robot-s per wall s | equal to local |", file=file)
    print(f"|{'-' * 46}|---------:|-------------------:|:--------------:|", file=file)
    for name, wall, same in rows:
        print(f"| {name:<44} | {wall:8.2f} | {batch * duration / wall:18.1f} | "
              f"{'yes' if same else 'NO':^14} |", file=file)
    return rows


def _equal(a, b):
    return len(a) == len(b) and all(np.array_equal(x.q, y.q) and np.array_equal(x.t, y.t)
                                    for x, y in zip(a, b))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="python -m ccdyn_gen.bench.distributed")
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    main(args.batch, args.duration, args.workers)
