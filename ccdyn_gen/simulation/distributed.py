"""Batch simulation on any ``concurrent.futures.Executor``: a process pool, Dask's
``client.get_executor()``, mpi4py's ``MPIPoolExecutor`` (docs/distributed.md).

The batch is cut into chunks of consecutive states (one per worker by default); each chunk
travels to a worker with the robot (a Robot pickles as its description and rebuilds its
backend there, compiled once per machine by the cache) and runs the ordinary batch loop
there; the trajectories come back in input order. Every state is integrated on its own, so
the result is the local batch's, bit for bit.
"""
import math
import pickle
import warnings

import numpy as np

from ..model.conditioning import IllConditionedWarning
from .results import SimulationStopped


def _is_per_state(value, B):
    """Whether an actuation / load value is one row per state of a batch of B (else shared)."""
    if value is None or callable(value):
        return False
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):   # a moving base given as (R, p, rates): shared
        return False
    return arr.ndim == 2 and arr.shape[0] == B


def workers_of(executor):
    """How many workers an executor has, as far as it says (else the CPUs of this machine)."""
    for attribute in ("_max_workers", "max_workers"):
        n = getattr(executor, attribute, None)
        if isinstance(n, int) and n > 0:
            return n
    client = getattr(executor, "_client", None)   # dask.distributed's ClientExecutor
    if client is not None:
        try:
            return max(len(client.scheduler_info()["workers"]), 1)
        except Exception:  # noqa: BLE001 - any failure: fall back to the CPU count
            pass
    import os
    return os.cpu_count() or 1


def _check_picklable(name, value, executor):
    """A value sent to the workers must pickle; a callable that cannot gets a clear error."""
    if value is None or not callable(value):
        return
    try:
        pickle.dumps(value)
        return
    except Exception as exc:  # noqa: BLE001 - pickle raises several types
        reason = exc
    if type(executor).__module__.startswith("distributed"):
        try:   # Dask sends functions with cloudpickle, which takes lambdas and closures
            import cloudpickle
            cloudpickle.dumps(value)
            return
        except Exception as exc:  # noqa: BLE001
            reason = exc
    raise TypeError(f"{name}: a callable sent to an executor's workers must be picklable (a "
                    f"function defined at module level, not a lambda or a closure); "
                    f"pickling it failed: {reason}")


def _run_chunk(robot, q0, qd0, duration, actuation, tip_wrench, base_motion, options):
    """One chunk in a worker: the ordinary local batch, through Robot.simulate (its warnings
    return with it)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        trajectories = robot.simulate(q0, qd0, duration, actuation, tip_wrench=tip_wrench,
                                      base_motion=base_motion, **options)
    return trajectories, [(str(w.message), w.category.__name__) for w in caught]


def simulate_on(executor, robot, q0s, qd0, duration, actuation, tip_wrench, base_motion,
                chunk_size, options):
    """The batch q0s (B, 3N) on `executor`: a list of B Trajectory in input order."""
    B = q0s.shape[0]
    if chunk_size is None:
        chunk_size = math.ceil(B / workers_of(executor))
    elif not isinstance(chunk_size, int) or isinstance(chunk_size, bool) or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    for name, value in (("actuation", actuation), ("tip_wrench", tip_wrench),
                        ("base_motion", base_motion)):
        _check_picklable(name, value, executor)
    per_state = {name: _is_per_state(value, B) for name, value in
                 (("qd0", qd0), ("actuation", actuation), ("tip_wrench", tip_wrench),
                  ("base_motion", base_motion))}

    def part(name, value, chunk):
        return np.asarray(value, dtype=float)[chunk] if per_state[name] else value

    options = dict(options, progress=False)
    futures = []
    for start in range(0, B, chunk_size):
        chunk = slice(start, min(start + chunk_size, B))
        futures.append(executor.submit(
            _run_chunk, robot, q0s[chunk], part("qd0", qd0, chunk), duration,
            part("actuation", actuation, chunk), part("tip_wrench", tip_wrench, chunk),
            part("base_motion", base_motion, chunk), options))
    trajectories, messages = [], []
    for future in futures:   # input order
        chunk_trajectories, chunk_messages = future.result()
        trajectories.extend(chunk_trajectories)
        messages.extend(chunk_messages)
    stopped = [k for k, tr in enumerate(trajectories) if tr.status != 0]
    if stopped:
        warnings.warn(f"{len(stopped)} of {B} runs stopped early (the first, state "
                      f"{stopped[0]}: {trajectories[stopped[0]].message})", SimulationStopped,
                      stacklevel=3)
    for note in sorted({m for m, category in messages
                        if category == IllConditionedWarning.__name__})[:3]:
        warnings.warn(note, IllConditionedWarning, stacklevel=3)
    return trajectories
