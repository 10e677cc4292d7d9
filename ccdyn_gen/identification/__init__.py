"""Identification: fit stiffness, damping and mass parameters to a recorded motion
(docs/identification.md; the model's linearity in them: docs/model.md, Identification).

    from ccdyn_gen import identify
    fit = identify(robot, t, q, actuation=tau, parameters=("bending_stiffness", "damping"))
    fit.robot, fit.values, fit.std, fit.residual; print(fit.report())

Method (chosen by measurement, docs/identification.md): an equation-error fit (the exact
regressor of the generalized forces at Savitzky-Golay-smoothed q, qd, qdd; weighted least
squares) gives the start of an output-error fit (simulate and match q, Levenberg-Marquardt
over the parameters and the initial state, sensitivities from the analytic derivatives).
"""
import numbers
import sys
import warnings

import numpy as np

from ..core import validation
from ..simulation.progress import Progress
from . import equation_error, output_error
from .inputs import Signal
from .parameters import PARAMETERS, check_values, parameter_list, with_values
from .regressor import Regressor, check_identifiable
from .result import Identification

METHODS = ("output", "equation")


class IterationLimitWarning(RuntimeWarning):
    """identify's output error stopped at max_iterations while it was still improving."""


#: the least number of samples identify takes
MIN_SAMPLES = 20


def _times(t):
    t = validation.as_float_array("t", t)
    if t.ndim != 1 or len(t) < MIN_SAMPLES:
        raise ValueError(f"t must be a 1-D array of at least {MIN_SAMPLES} sample times, got "
                         f"shape {t.shape}")
    validation.check_finite("t", t)
    dt = np.diff(t)
    if not np.all(dt > 0):
        raise ValueError("t must be strictly increasing")
    if np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean():
        raise ValueError("t must be uniformly spaced (constant sampling interval; the "
                         "smoothing filters assume it): resample the data first")
    return t


def identify(robot, t, q, actuation=None, parameters=("bending_stiffness", "damping"),
             tip_wrench=None, *, shared=(), method="output", qd0=None, smoothing=None,
             noise=None, max_iterations=output_error.MAX_ITERATIONS, simulate_options=None,
             log=None, progress=None):
    """Fit parameters of `robot` to a recorded motion; returns an :class:`Identification`.

    robot: the Robot whose values start the fit (and fix everything not fitted).
    t (K,): uniformly spaced sample times (s); q (K, 3N): the recorded coordinates in the
      robot's chart (per arc for sections of several arcs).
    actuation: as simulate takes it (None, a constant (3S,), a callable f(t, q, qd)), or the
      recorded actuator forces, one row per sample (K, 3S) (linear in between).
    parameters: names from PARAMETERS (bending_stiffness, damping, youngs_modulus, mass,
      axial_damping: one value per section; tip_mass: one value); shared: names (or True for
      all) fitted as one value common to every section.
    tip_wrench: None, a constant (6,), samples (K, 6) or a callable f(t, q, qd) (world frame).
    method: "output" (default: equation error, then output error) or "equation" (equation
      error only: fast, biased by noise).
    qd0: the initial velocity if known (held fixed); None (default): fitted.
    smoothing: the Savitzky-Golay window of the equation error (s; default
      equation_error.DEFAULT_SMOOTHING). noise: the std of q's measurement noise, a number or
      one per coordinate (default: estimated from the data), which weights the output error.
    simulate_options: passed to simulate (default output_error.SIMULATION_TOLERANCES).
    log: a callable taking progress lines (e.g. print), or None.
    progress: a progress line on stderr for the output error (iteration, weighted rms
      residual, time elapsed): True, False, or None (default: when stderr is a terminal).
    max_iterations: the output error's limit (default output_error.MAX_ITERATIONS); a fit
      that reaches it still improving warns (IterationLimitWarning) and says so in its
      report.

    A parameter the data cannot identify (a rank-deficient regressor, or a sensitivity that
    the other fitted quantities reproduce) raises ValueError naming it.
    """
    from ..model.robot import Robot
    if not isinstance(robot, Robot):
        raise TypeError(f"robot must be a ccdyn_gen.Robot, got {type(robot).__name__}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if progress is not None and not isinstance(progress, bool):
        raise TypeError(f"progress must be True, False or None, got {progress!r}")
    if (isinstance(max_iterations, bool) or not isinstance(max_iterations, numbers.Integral)
            or max_iterations < 1):
        raise ValueError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
    params = parameter_list(robot, parameters, shared)
    t = _times(t)
    n, S = robot.n_dof, len(robot.sections)
    q = validation.as_float_array("q", q)
    if q.shape != (len(t), n):
        raise ValueError(f"q must have shape ({len(t)}, {n}) (one row of the robot's {n} "
                         f"coordinates per sample time), got {q.shape}")
    validation.check_coordinates("q", q, robot.coordinates)
    if robot.coordinates == "paper":
        q = output_error.unwrap_phi(q)   # phi modulo 2 pi would break the smoothing
    if qd0 is not None:
        qd0 = validation.as_float_array("qd0", qd0)
        if qd0.shape != (n,):
            raise ValueError(f"qd0 must have shape ({n},) or be None (fitted), got {qd0.shape}")
        validation.check_finite("qd0", qd0)
    if noise is not None:
        try:
            sigma = np.broadcast_to(validation.as_float_array("noise", noise), (n,)).copy()
        except ValueError:
            sigma = np.array([np.nan])
        if not (np.isfinite(sigma).all() and (sigma > 0).all()):
            raise ValueError(f"noise must be a positive finite number or one per coordinate "
                             f"({n}) (the std of q's measurement noise), got {noise!r}")
    smoothing = equation_error.DEFAULT_SMOOTHING if smoothing is None else smoothing
    smoothing = validation.positive_parameter("identify", "smoothing", smoothing)
    act = Signal("actuation", actuation, robot.n_actuators, t,
                 "three actuator forces per section", zero=True)
    wrench = Signal("tip_wrench", tip_wrench, 6, t, "force and moment at the tip, world frame")
    start = np.array([p.value(robot) for p in params])
    say = log or (lambda line: None)

    ee = equation_error.fit(robot, params, start, t, q, act, wrench, smoothing)
    notes = []
    say("equation error: " + ", ".join(f"{p.label} = {v:.6g}" for p, v in
                                       zip(params, ee["values"])))
    units = [p.describe()[1] for p in params]
    descriptions = [p.describe()[0] for p in params]
    ee_summary = dict(values={p.label: float(v) for p, v in zip(params, ee["values"])},
                      std={p.label: float(s) for p, s in zip(params, ee["std"])},
                      smoothing=float(smoothing))
    if method == "equation":
        check_values(params, ee["values"], "the equation-error fit")
        return Identification(with_values(robot, params, ee["values"]), params, ee["values"],
                              ee["std"], start, ee["residual"], "equation", units,
                              equation_error=ee_summary, samples=ee["samples"],
                              descriptions=descriptions,
                              notes=["equation-error standard errors assume white residuals; "
                                     "the smoothing correlates them, so they are optimistic"])

    # output error, started at the equation error's values where they are physical
    first = np.array(ee["values"], float)
    unphysical = (first < 0) | ((first <= 0) & np.array(
        [p.name in ("bending_stiffness", "youngs_modulus", "mass") for p in params]))
    if unphysical.any():
        notes.append("the equation error gave unphysical " + ", ".join(
            p.label for p, u in zip(params, unphysical) if u) + "; the output error started "
            "there from the robot's values")
        first[unphysical] = start[unphysical]
    qs, qds, _ = ee["states"]
    q0 = qs[0].copy()
    fit_qd0 = qd0 is None
    qd0_start = qds[0].copy() if fit_qd0 else qd0
    if noise is None:
        keep = slice(len(t) // 10, len(t) - len(t) // 10)
        sigma = np.sqrt(np.mean((q[keep] - qs[keep]) ** 2, axis=0))
        spread = np.sqrt(np.mean((q - q.mean(axis=0)) ** 2, axis=0))
        sigma = np.maximum(sigma, 1e-9 * spread)
        # a coordinate that never moves (planar data): the smallest spread of the others
        sigma[sigma == 0] = np.min(sigma[sigma > 0]) if np.any(sigma > 0) else 1.0
    weights = 1.0 / sigma
    simulator = output_error.Simulator(t, act, wrench, False, simulate_options)
    # start where the output error is lower: the equation-error estimate, or the robot's own
    # values (the equation error can be far off when the model does not fit every equation
    # of motion, e.g. an axial coordinate a shape sensor reads poorly)
    runs = []
    for label, values in (("the equation-error estimate", first), ("the robot's values", start)):
        run = simulator.run(with_values(robot, params, values), q0, qd0_start)
        if run is not None:
            cost = float(np.sum(((run[0][::simulator.sub] - q) * weights) ** 2))
            runs.append((cost, label, values, run))
        if values is start or np.array_equal(first, start):
            break
    if not runs:
        raise ValueError("identify: the simulation from the equation-error estimate and the "
                         "smoothed initial state failed (outside the model's valid region)")
    _, label, first, run = min(runs, key=lambda r: r[0])
    if label != "the equation-error estimate":
        notes.append(f"the output error started from {label} (a lower output error than the "
                     f"equation-error estimate's)")
    say(f"output error: starting from {label}")
    simulator.feedback = act.depends_on_state(simulator.grid + simulator.t0, *run)
    regressor = Regressor(robot, params, first)

    def check(columns, extra):
        check_identifiable(columns, params, np.ones(len(params)), extra=extra,
                           what="the data (output error)")

    if progress is None:
        progress = bool(getattr(sys.stderr, "isatty", lambda: False)())
    bar = Progress(progress, max_iterations) if progress else None
    oe = output_error.fit(robot, params, first, regressor, t, q, weights, q0, qd0_start,
                          fit_qd0, simulator, max_iterations=max_iterations, log=say,
                          check=check, bar=bar)
    if bar is not None:
        bar.close()
    if oe["at_limit"]:
        limit = (f"the output error stopped at its iteration limit (max_iterations = "
                 f"{max_iterations}) while still improving: the values may not be converged "
                 f"(a larger max_iterations continues)")
        notes.append(limit)
        warnings.warn(f"identify: {limit}", IterationLimitWarning, stacklevel=2)
    check_values(params, oe["values"], "the output-error fit")
    return Identification(oe["robot"], params, oe["values"], oe["std"], start, oe["residual"],
                          "output", units, equation_error=ee_summary, q0=oe["q0"],
                          qd0=oe["qd0"], iterations=oe["iterations"], samples=len(t),
                          descriptions=descriptions, notes=notes)


__all__ = ["identify", "Identification", "IterationLimitWarning", "PARAMETERS", "METHODS"]
