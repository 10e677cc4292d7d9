"""Batch simulation on any ``concurrent.futures.Executor``: a process pool, Dask's
``client.get_executor()``, mpi4py's ``MPIPoolExecutor`` (docs/distributed.md).

The batch is cut into chunks of consecutive states (one per worker by default); each chunk
travels to a worker with the robot (a Robot pickles as its description and rebuilds its
backend there, compiled once per machine by the cache) and runs the ordinary batch loop
there; the trajectories come back in input order. Every state is integrated on its own, so
the result is the local batch's, bit for bit.

Faults: a state whose run fails (its callable raises, the dynamics fails, the run raises) has
its own status and message, as in the local batch. A chunk whose future fails without its
chunk having raised (the executor lost the worker: a ProcessPoolExecutor's BrokenProcessPool,
Dask's KilledWorker, a result that did not come back) is not retried: each of its states gets
an empty trajectory of status LOST with the executor's error in its message, and the other
chunks' trajectories are returned (a ProcessPoolExecutor whose worker died fails every chunk
that had not finished by then, and accepts no more work). An exception the chunk itself
raised (bad input, refused for the whole batch as locally) propagates, and so does
KeyboardInterrupt (the chunks not yet started are cancelled).
"""
import math
import pickle
import warnings

import numpy as np

from ..core.conditioning import IllConditionedWarning
from .results import SimulationStopped

#: The status of the trajectories of a chunk that the executor lost (no sample computed).
LOST = -2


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


class _ChunkRaised:
    """What a chunk raised, returned as a value: so that an exception out of future.result()
    is always the executor's own (a lost worker)."""

    def __init__(self, error):
        self.error = error


def _run_chunk(robot, q0, qd0, duration, actuation, tip_wrench, base_motion, options):
    """One chunk in a worker: the ordinary local batch, through Robot.simulate (its warnings
    return with it); an Exception it raises comes back as a _ChunkRaised."""
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            trajectories = robot.simulate(q0, qd0, duration, actuation, tip_wrench=tip_wrench,
                                          base_motion=base_motion, **options)
    except Exception as exc:  # noqa: BLE001 - re-raised by simulate_on
        return _ChunkRaised(exc)
    return trajectories, [(str(w.message), w.category.__name__) for w in caught]


def _lost_trajectories(robot, count, duration, case, message):
    """`count` empty trajectories of status LOST (a chunk the executor lost)."""
    from ..files.description import robot_description
    from .trajectory import Trajectory
    n = robot.n_dof
    if getattr(robot, "_arc_map", None) is not None:   # the trajectory's q is per arc
        from .arcs import arc_chain
        n = arc_chain(robot).n_dof
    description = robot_description(robot)
    lost = []
    for _ in range(count):
        empty = np.empty((0, n))
        traj = Trajectory(t=np.empty(0), q=empty, qd=empty.copy(), tau=empty.copy(),
                          case=case, robot=description, status=LOST, message=message,
                          duration=float(duration))
        traj.energy, traj.kinetic, traj.potential = np.empty(0), np.empty(0), np.empty(0)
        lost.append(traj)
    return lost


def simulate_on(executor, robot, q0s, qd0, duration, actuation, tip_wrench, base_motion,
                chunk_size, options):
    """The batch q0s (B, 3N) on `executor`: a list of B Trajectory in input order; the
    states of a chunk the executor lost get status LOST (see the module's docstring)."""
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
    trajectories, messages, lost = [], [], []
    try:
        for index, future in enumerate(futures):   # input order
            start = index * chunk_size
            count = min(chunk_size, B - start)
            try:
                outcome = future.result()
            except Exception as exc:  # noqa: BLE001 - the executor lost this chunk
                states = f"{start}" if count == 1 else f"{start} to {start + count - 1}"
                lost.append(states)
                trajectories.extend(_lost_trajectories(
                    robot, count, duration, options.get("case"),
                    f"not run: the executor lost the chunk of states {states} "
                    f"({type(exc).__name__}: {exc})"))
                continue
            if isinstance(outcome, _ChunkRaised):
                raise outcome.error
            trajectories.extend(outcome[0])
            messages.extend(outcome[1])
    except BaseException:
        for future in futures:
            future.cancel()
        raise
    if lost:
        warnings.warn(f"the executor lost {len(lost)} chunk(s) (states {', '.join(lost)}): "
                      f"their trajectories are empty, status {LOST}; the other chunks' are "
                      f"returned", SimulationStopped, stacklevel=3)
    stopped = [k for k, tr in enumerate(trajectories) if tr.status not in (0, LOST)]
    if stopped:
        warnings.warn(f"{len(stopped)} of {B} runs stopped early (the first, state "
                      f"{stopped[0]}: {trajectories[stopped[0]].message})", SimulationStopped,
                      stacklevel=3)
    for note in sorted({m for m, category in messages
                        if category == IllConditionedWarning.__name__})[:3]:
        warnings.warn(note, IllConditionedWarning, stacklevel=3)
    return trajectories
