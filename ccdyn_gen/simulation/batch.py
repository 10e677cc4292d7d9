"""simulate's batches: B initial states (one plan, per-state actuation and loads), on
threads in the compiled loop, each state's failure its own."""
import os
import warnings

import numpy as np

from ..core.conditioning import IllConditionedWarning
from .plan import _batch_free  # noqa: F401
from .progress import Progress as _Progress
from .results import IntegrationResult, SimulationStopped, is_bad_return
from .solvers import compiled as _compiled


def _per_state_loads(plan, B, tip_wrench, base_motion):
    """One Loads per state of a batch of B: tip_wrench (6,) or (B, 6), base_motion (9,) or
    (B, 9) (callables are shared)."""
    values = []
    for name, value, size in (("tip_wrench", tip_wrench, 6), ("base_motion", base_motion, 9)):
        if value is None or callable(value) or np.ndim(value) != 2:
            values.append([value] * B)
            continue
        arr = np.asarray(value, dtype=float)
        if arr.shape != (B, size):
            raise ValueError(f"{name} must have shape ({size},) or ({B}, {size}) for a batch of "
                             f"{B} states, or be a callable; got shape {arr.shape}")
        values.append(list(arr))
    return [plan.make_loads(w, b) for w, b in zip(*values)]


def _run_state(plan, state, actuation, loads, interrupt=None):
    """One state of a batch: plan.run, or, when the run raises an Exception, a result of
    status -1 at the initial state with the error in its message (the batch keeps the other
    states' results). KeyboardInterrupt and other BaseExceptions propagate, and so does a
    callable's return value of the wrong shape (CallableReturnError: bad input)."""
    try:
        return plan.run(state[0], state[1], actuation, loads=loads, interrupt=interrupt)
    except Exception as exc:  # noqa: BLE001 - any failure of one run is that run's status
        if is_bad_return(exc):
            raise
        q0, qd0 = plan._to_run_chart(*state)
        return IntegrationResult(
            t=np.zeros(1), q=np.array(q0, dtype=float)[None], qd=np.array(qd0, dtype=float)[None],
            status=-1, message=f"the run raised {type(exc).__name__}: {exc}; only its initial "
                               f"state is returned",
            stats=dict(dynamics_calls=0, rhs_calls=0, steps=0),
            error=exc)


def _simulate_batch(plan, q0s, qd0s, actuation, threads, tip_wrench=None, base_motion=None):
    n = plan.n
    if q0s.shape[1] != n or not q0s.shape[0]:
        raise ValueError(f"a batch of initial states must have shape (B, {n}), got "
                         f"{q0s.shape}")
    B = q0s.shape[0]
    qd0s = np.zeros((B, n)) if qd0s is None else np.asarray(qd0s, dtype=float)
    try:
        qd0s = np.broadcast_to(qd0s, (B, n))
    except ValueError:
        raise ValueError(f"qd0 must have shape ({n},) or ({B}, {n}) for a batch of {B} "
                         f"states, got {qd0s.shape}") from None
    if actuation is None or callable(actuation):
        actuations = [actuation] * B
    else:
        tau = np.asarray(actuation, dtype=float)
        if tau.shape not in ((n,), (B, n)):
            raise ValueError(f"actuation must be None, a callable, ({n},) or ({B}, {n}) for a "
                             f"batch of {B} states; got shape {tau.shape}")
        if not np.isfinite(tau).all():
            raise ValueError("actuation must be finite")
        actuations = list(np.broadcast_to(tau, (B, n)))
    states = [plan.check_state(q0s[b], qd0s[b], where=f"[{b}]") for b in range(B)]
    loads = _per_state_loads(plan, B, tip_wrench, base_motion)
    bar = _Progress(plan.progress, plan.duration, delay=plan.progress_delay)
    if plan.integrator == "compiled":
        threads = (os.cpu_count() or 1) if threads is None else max(int(threads), 1)
        done = [0, 0]
        interrupt = _compiled.Interrupt()

        def one(b):
            result = _run_state(plan, states[b], actuations[b], loads[b], interrupt)
            done[0] += 1
            done[1] += result.stats.get("dynamics_calls", 0)
            bar.update_batch(done[0], B, done[1])
            return result

        results = _compiled.map_interruptibly(one, range(B), threads, interrupt)
    else:
        results = []
        for b in range(B):
            results.append(_run_state(plan, states[b], actuations[b], loads[b]))
            bar.update_batch(b + 1, B, sum(r.stats.get("dynamics_calls", 0) for r in results))
    bar.close()
    trajectories = [plan.trajectory(r, a, ld) for r, a, ld in zip(results, actuations, loads)]
    stopped = [k for k, tr in enumerate(trajectories) if tr.status != 0]
    if stopped:
        warnings.warn(f"{len(stopped)} of {B} runs stopped early (the first, state {stopped[0]}: "
                      f"{trajectories[stopped[0]].message})", SimulationStopped, stacklevel=3)
    notes = sorted({note for tr in trajectories for note in tr.notes})
    for note in notes[:3]:
        warnings.warn(note, IllConditionedWarning, stacklevel=3)
    return trajectories
