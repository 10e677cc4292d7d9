"""How simulate records a run: the progress option, the tolerances and loads in
traj.solver, the conversion of bending-chart samples back to the paper chart and the
conditioning notes of the compiled loop's samples."""
import math
import sys

import numpy as np

from ..core.conditioning import MASS_CONDITION_WARNING, near_straight_states

#: progress=None shows the progress line (on a terminal) once a run has taken this long (s).
PROGRESS_DELAY = 1.0


def _progress_setting(progress):
    """(shown, delay in s) of simulate's progress option."""
    if progress is None:
        return bool(getattr(sys.stderr, "isatty", lambda: False)()), PROGRESS_DELAY
    if isinstance(progress, bool):
        return progress, 0.0
    delay = float(progress)
    if not (delay >= 0 and math.isfinite(delay)):
        raise ValueError(f"progress must be True, False, None or a number of seconds >= 0, "
                         f"got {progress!r}")
    return True, delay


def _scalar(value):
    """A tolerance for the solver record: a number, [coordinates, rates] when each half of
    the state has one value, [coordinates, rates, extension rates] when the rates of every
    third coordinate (L_i in the bending chart) have their own, else the list."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return float(arr)
    half = arr.size // 2
    if arr.ndim == 1 and arr.size % 2 == 0:
        # on Python lists: a few element comparisons of a 2n-vector cost less than NumPy's
        # calls (np.delete and four reductions were a tenth of a millisecond a run)
        values = arr.tolist()
        coordinates, rates = values[:half], values[half:]
        if coordinates.count(values[0]) == half:
            if rates.count(rates[0]) == half:
                return [values[0], rates[0]]
            if (half % 3 == 0 and rates[0::3].count(rates[0]) == half // 3
                    and rates[1::3].count(rates[0]) == half // 3
                    and rates[2::3].count(rates[2]) == half // 3):
                return [values[0], rates[0], rates[2]]
    return arr.tolist()


def _to_paper_rows(u, ud):
    """Paper coordinates of bending-chart states; rows with a straight segment become NaN."""
    from ..core.charts import to_paper
    theta = np.hypot(u[:, 0::3], u[:, 1::3])
    ok = (theta > 0).all(axis=1)
    q = np.full(u.shape, np.nan)
    qd = np.full(ud.shape, np.nan)
    if ok.any():
        q[ok], qd[ok] = to_paper(u[ok], ud[ok])
    return q, qd, int((~ok).sum())


def _conditioning_notes(robot, q, chart):
    """The compiled loop does not warn per evaluation: check the output samples near
    straight (paper chart) for an ill-conditioned mass matrix, as the Python API would."""
    if chart != "paper" or not len(q):
        return []
    near = near_straight_states(q)
    if not near.any():
        return []
    cond = robot.mass_matrix_condition(q[near])
    bad = cond > MASS_CONDITION_WARNING
    if not bad.any():
        return []
    worst = float(np.max(cond))
    return [f"{int(bad.sum())} output sample(s) near straight have an ill-conditioned mass "
            f"matrix (scaled condition number up to {worst:.3g}): qdd there is accurate only "
            f"to about {worst * 2.2e-16:.1g} relative"]


def _loads_info(loads):
    """What solver_info records of the loads (JSON-able)."""
    info = {}
    if loads.tip_wrench is not None:
        info["tip_wrench"] = "callable" if loads.wrench_callable else loads.ext[9:].tolist()
    if loads.base_motion is not None:
        info["base_motion"] = "callable" if loads.base_callable else loads.ext[:9].tolist()
    if loads.station is not None and loads.station.groups:
        info["along_backbone"] = [load.describe() for load, _ in loads.station.groups]
    if hasattr(loads.station, "model"):   # contact.loads.ContactLoads
        info["contact"] = loads.station.describe()
    return info


def record_contact(traj, run_robot, station, q, qd, computed=None):
    """Put the contact at each output sample on the trajectory (q, qd (K, n) in the run
    chart; nothing without contact): contact_s (m,), contact_forces (K, m, 3) (world, N),
    contact_touching (K, m), contact_gap (K, m) (the nearest obstacle's), contact_penetration
    (K, m) and contact_potential (K,) (J). computed: the compiled loop's record at those
    samples (IntegrationResult.contact, from C: solvers/contact.py's contact_forces), taken
    as it is; None: the NumPy model evaluates them (ContactModel.evaluate, equal to C's to
    1e-12)."""
    model = getattr(station, "model", None)
    if model is None:
        return
    m = len(model.stations)
    traj.contact_s = model.stations.s.copy()
    if not len(q):
        traj.contact_forces = np.zeros((0, m, 3))
        traj.contact_touching = np.zeros((0, m), dtype=bool)
        traj.contact_gap = np.zeros((0, m))
        traj.contact_penetration = np.zeros((0, m))
        traj.contact_potential = np.zeros(0)
        return
    if (computed is not None and computed["gap"].shape[0] == len(q)
            and np.array_equal(computed["s"], model.stations.s)):
        force, touching, gap = computed["force"], computed["touching"], computed["gap"]
    else:
        record = model.evaluate(q, qd)
        force, touching, gap = record.force, record.touching, record.gap
    traj.contact_forces = force
    traj.contact_touching = touching.any(axis=-2)
    traj.contact_gap = gap.min(axis=-2)
    traj.contact_penetration = np.maximum(-gap, 0.0).max(axis=-2)
    traj.contact_potential = model.contact.potential(gap).sum(axis=(-2, -1))
