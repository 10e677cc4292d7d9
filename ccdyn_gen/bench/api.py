"""`ccdyn bench` / `make bench`: microseconds per call, median of many, side by side.

Every column is CPU time of the calling thread (time.thread_time, CLOCK_THREAD_CPUTIME_ID in
the C harness), so other processes on a shared machine do not inflate it; every function
timed is single-threaded (one state per call, small dense NumPy/LAPACK operations).

Columns, for generalized forces (inverse dynamics in generalized coordinates), the mass
matrix and forward dynamics, at each N:
  c_from_c    the generated C called from C in a loop (api_harness.c)
  c_python    the same C through the Python API (Robot(backend="c")), one state per call
              (input checks included: the thin C entry checks good input in C)
  overhead    c_python - c_from_c: what the Python call adds
  numpy       the NumPy backend, one state per call
  numpy_batch the NumPy backend on a batch of 1000 states, per state
  quadrature  the baseline a competent user would write without the symbolic derivation
              (ccdyn_gen/baseline.py): a hand-written O(N) recursion (RNEA-style, local
              frames) with 16-node Gauss-Legendre quadrature over the slices vectorized in
              NumPy, composite mass matrix, LAPACK Cholesky; one state per call
  speedup     quadrature / c_python, the median of per-round ratios (the columns are timed
              in alternating rounds, so a drift of the machine's speed cancels)
The bending-chart table gives c_from_c and c_python of the same functions in the
bending-vector chart (tx, ty, L) at a nearly straight state. The actuation-map table gives
forward dynamics of sections of several arcs and of tendons beside the same arcs as plain
segments (vs_plain: their ratio). The kinematics table gives the tip frame's pose and
geometric Jacobian beside forward dynamics (vs_fd: their ratio).
"""
import sys
import time
from pathlib import Path

import numpy as np


from .baseline import QuadratureBaseline
from ..core.charts import to_bending
from ..model.robot import Robot
from .harness import BENT, quick_compile, run_harness, state  # noqa: F401

FUNCTIONS = ("generalized_forces", "mass_matrix", "forward_dynamics")
#: the robot sizes (segments) of `ccdyn bench`, and of `ccdyn bench --quick` (a smoke test)
SEGMENTS, QUICK_SEGMENTS = (1, 2, 4, 8), (1, 2)
#: calls per measurement of `ccdyn bench --quick`
QUICK_REPEAT = 50
#: the sections of `ccdyn bench`, in the order they run: the per-call tables, the
#: simulation loop, the derivatives, the vector environment, the comparison with MuJoCo and
#: PyElastica (comparison.py)
ALL_SECTIONS = ("dynamics", "simulation", "derivatives", "envs", "comparison")


def _median_us(fn, calls, repeats=15):
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.thread_time()
        for _ in range(calls):
            fn()
        times.append((time.thread_time() - t0) / calls * 1e6)
    return float(np.median(times))


def c_from_c(segments, calls, repeats=15, kappa=None):
    """{N: {function: us}} (paper chart) and {(N, chart): {function: us}} from the C harness,
    or None if no compiler."""
    keys = [(N, chart) for N in segments for chart in (0, 1)]
    runs = [[N, calls * 5, repeats, chart] + ([repr(kappa)] if kappa else [])
            for N, chart in keys]
    results = run_harness(Path(__file__).with_name("api_harness.c"), runs,
                          "C-from-C column")
    if results is None:
        return None
    out = dict(zip(keys, results))
    out.update({N: out[(N, 0)] for N in segments})
    return out


def _interleaved(fns, calls, rounds=15):
    """Median microseconds per call of each fn, measured in alternating rounds (so that a
    drift of the machine's speed hits every column alike), and the per-round ratios."""
    for fn, _ in zip(fns, calls):
        fn()
    samples = [[] for _ in fns]
    for _ in range(rounds):
        for k, (fn, n) in enumerate(zip(fns, calls)):
            t0 = time.thread_time()
            for _ in range(n):
                fn()
            samples[k].append((time.thread_time() - t0) / n * 1e6)
    return [np.array(s) for s in samples]


def measure(segments=(1, 2, 4, 8), repeat=2000, harness=None):
    rows = []
    harness = harness or c_from_c(segments, repeat)
    nan = float("nan")
    for N in segments:
        rc = Robot.paper(N, backend="c")
        rn = Robot.paper(N, backend="numpy")
        base = QuadratureBaseline(rn)
        q, qd, qdd = state(rn)
        B = 1000
        qb, qdb, qddb = (np.broadcast_to(a, (B, a.size)).copy() for a in (q, qd, qdd))
        calls = {
            "generalized_forces": lambda r: (lambda: r.generalized_forces(q, qd, qdd)),
            "mass_matrix": lambda r: (lambda: r.mass_matrix(q)),
            "forward_dynamics": lambda r: (lambda: r.forward_dynamics(q, qd, qdd)),
        }
        batch = {
            "generalized_forces": lambda: rn.generalized_forces(qb, qdb, qddb),
            "mass_matrix": lambda: rn.mass_matrix(qb),
            "forward_dynamics": lambda: rn.forward_dynamics(qb, qdb, qddb),
        }
        slow = max(5, repeat // (100 * N))
        have_c = rc.backend == "c"
        for name in FUNCTIONS:
            fns = [calls[name](rn), batch[name], calls[name](base)]
            counts = [slow, 1, slow]
            if have_c:
                fns.append(calls[name](rc))
                counts.append(repeat)
            t = _interleaved(fns, counts)
            row = {"N": N, "function": name,
                   "c_from_c": harness[N][name] if harness else nan,
                   "numpy": float(np.median(t[0])), "numpy_batch": float(np.median(t[1])) / B,
                   "quadrature": float(np.median(t[2])),
                   "c_python": float(np.median(t[3])) if have_c else nan,
                   "speedup": float(np.median(t[2] / t[3])) if have_c else nan}
            rows.append(row)
        if harness and have_c:
            rows.append({"N": N, "function": "inverse_dynamics", "c_from_c":
                         harness[N]["inverse_dynamics"], "c_python": _median_us(
                             lambda: rc.inverse_dynamics(q, qd, qdd), repeat),
                         "numpy": nan, "numpy_batch": nan, "quadrature": nan, "speedup": nan})
        for row in rows:
            if row["N"] == N:
                row["overhead"] = row["c_python"] - row["c_from_c"]
    return rows


FD_SEGMENTS = (1, 2, 4, 8, 16, 32)
QUICK_FD_SEGMENTS = (1, 2, 4)


def forward_dynamics_methods(segments=FD_SEGMENTS, repeat=2000):
    """Inverse dynamics beside the forward-dynamics methods ("cholesky": H and Cholesky;
    "aba": articulated bodies; "direct": the default, which picks one by N), microseconds per
    call through the Python API (thin entry, alternating rounds) and from C (fd_harness.c),
    paper chart at the bench state; fd/id = the default's forward over inverse dynamics."""
    methods = ("cholesky", "aba", "direct")
    calls = {N: max(20, repeat // N) for N in segments}
    harness = run_harness(Path(__file__).with_name("fd_harness.c"),
                          [[N, max(20, 5 * repeat // N), 15] for N in segments],
                          "C-from-C forward dynamics") or [{} for _ in segments]
    rows = []
    for N, from_c in zip(segments, harness):
        robot = Robot.paper(N, backend="c")
        q, qd, tau = state(robot)
        fns = [lambda: robot.inverse_dynamics(q, qd, tau)] + [
            (lambda m: lambda: robot.forward_dynamics(q, qd, tau, method=m))(m) for m in methods]
        t = [float(np.median(x)) for x in _interleaved(fns, [calls[N]] * len(fns))]
        row = {"N": N, "id_python": t[0]}
        row.update({f"fd_{m}_python": v for m, v in zip(methods, t[1:])})
        row.update({"id_c": from_c.get("inverse_dynamics", float("nan"))})
        row.update({f"fd_{m}_c": from_c.get(f"fd_{m}", float("nan")) for m in methods})
        row["fd/id_python"] = row["fd_direct_python"] / row["id_python"]
        row["fd/id_c"] = row["fd_direct_c"] / row["id_c"]
        rows.append(row)
    return rows


#: sections x arcs per section of the actuation-map table, and of `ccdyn bench --quick`
MAPPED_SIZES, QUICK_MAPPED_SIZES = ((1, 4), (2, 4), (2, 8)), ((1, 4),)


def mapped_robots(sections, arcs):
    """The paper's segment as `sections` sections of `arcs` arcs each (bending chart), the
    same with three tendons per section, and the same arcs as plain segments: the three
    robots of the actuation-map table."""
    from ..model.segment import Segment
    from ..model.tendons import Tendon
    arc_robot = Robot([Segment.paper()] * sections, backend="c", coordinates="bending",
                      arcs=arcs)
    tendon_robot = arc_robot.with_options(tendons=[
        Tendon(s, angle, 0.02) for s in range(sections) for angle in (0.3, 2.4, 4.5)])
    plain = Robot(arc_robot.segments, backend="c", coordinates="bending")
    return plain, arc_robot, tendon_robot


def actuation_maps(sizes=MAPPED_SIZES, repeat=2000):
    """Forward dynamics through the Python API of sections of several arcs (three actuator
    forces per section) and of tendons (the tensions) beside the same arcs as plain segments
    (the arcs' own forces), microseconds per call (alternating rounds), and vs_plain: the
    call's time over the plain robot's (median of per-round ratios). The thin entry maps the
    actuation onto the arcs in C, so vs_plain is about 1."""
    rows = []
    for sections, arcs in sizes:
        plain, arc_robot, tendon_robot = mapped_robots(sections, arcs)
        q = arc_robot.state_from_curvature(2.0, 0.4)
        qd = np.full(arc_robot.n_dof, 0.1)
        tau = np.tile([0.3, -0.2, 0.1], sections)
        tensions = np.tile([1.0, 2.0, 0.5], sections)
        tau_arc = arc_robot._actuation(tau)
        fns = {"plain segments": lambda: plain.forward_dynamics(q, qd, tau_arc),
               "arcs": lambda: arc_robot.forward_dynamics(q, qd, tau),
               "tendons": lambda: tendon_robot.forward_dynamics(q, qd, tensions)}
        t = dict(zip(fns, _interleaved(list(fns.values()), [repeat] * len(fns))))
        for name in fns:
            rows.append({"sections": sections, "arcs": arcs, "n": arc_robot.n_dof,
                         "robot": name, "c_python": float(np.median(t[name])),
                         "vs_plain": float(np.median(t[name] / t["plain segments"]))})
    return rows


def actuation_maps_table(rows):
    lines = ["| sections | arcs | n | robot | c_python | vs_plain |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['sections']} | {r['arcs']} | {r['n']} | {r['robot']} | "
                     f"{r['c_python']:.3g} | {r['vs_plain']:.2f}x |")
    return "\n".join(lines)


def forward_dynamics_table(rows):
    cols = list(rows[0])
    width = [max(len(c), 7) for c in cols]
    lines = [" ".join(f"{c:>{w}}" for c, w in zip(cols, width))]
    for row in rows:
        lines.append(" ".join(f"{row[c]:>{w}.2f}" if k else f"{row[c]:>{w}d}"
                              for k, (c, w) in enumerate(zip(cols, width))))
    return "\n".join(lines)


def measure_bending(segments=(1, 2, 4, 8), repeat=2000, harness=None):
    """c_from_c and c_python in the bending chart, at the bench state converted (nearly
    straight: the series branch of the integrals)."""
    rows = []
    harness = harness or c_from_c(segments, repeat)
    for N in segments:
        rb = Robot.paper(N, backend="c", coordinates="bending")
        if rb.backend != "c":
            return rows
        q, qd, qdd = state(Robot.paper(N, backend="numpy"))
        u, ud = to_bending(q, qd)
        calls = {"generalized_forces": lambda: rb.generalized_forces(u, ud, qdd),
                 "inverse_dynamics": lambda: rb.inverse_dynamics(u, ud, qdd),
                 "mass_matrix": lambda: rb.mass_matrix(u),
                 "forward_dynamics": lambda: rb.forward_dynamics(u, ud, qdd)}
        for name, fn in calls.items():
            py = _median_us(fn, repeat)
            cc = harness[(N, 1)][name] if harness else float("nan")
            rows.append({"N": N, "function": name, "c_from_c": cc, "c_python": py,
                         "overhead": py - cc})
    return rows


def measure_bent(segments=(1, 2, 4, 8), repeat=2000, kappa=BENT):
    """c_from_c, c_python and the quadrature baseline in both charts at a bent state (theta =
    0.85 per segment: the longer series of the integrals), one state per call."""
    rows = []
    harness = c_from_c(segments, repeat, kappa=kappa)
    for N in segments:
        rn = Robot.paper(N, backend="numpy")
        q, qd, qdd = state(rn, kappa)
        base = QuadratureBaseline(rn)
        for chart, coordinates in enumerate(("paper", "bending")):
            rb = Robot.paper(N, backend="c", coordinates=coordinates)
            if rb.backend != "c":
                return rows
            u, ud = (q, qd) if chart == 0 else to_bending(q, qd)
            calls = {"generalized_forces": (lambda: rb.generalized_forces(u, ud, qdd),
                                            lambda: base.generalized_forces(q, qd, qdd)),
                     "inverse_dynamics": (lambda: rb.inverse_dynamics(u, ud, qdd), None),
                     "mass_matrix": (lambda: rb.mass_matrix(u), lambda: base.mass_matrix(q)),
                     "forward_dynamics": (lambda: rb.forward_dynamics(u, ud, qdd),
                                          lambda: base.forward_dynamics(q, qd, qdd))}
            for name, (fn, slow) in calls.items():
                nan = float("nan")
                if slow is None:
                    py, quad, ratio = _median_us(fn, repeat), nan, nan
                else:
                    t = _interleaved([slow, fn], [max(5, repeat // (100 * N)), repeat])
                    py, quad = float(np.median(t[1])), float(np.median(t[0]))
                    ratio = float(np.median(t[0] / t[1]))
                cc = harness[(N, chart)][name] if harness else nan
                rows.append({"N": N, "function": f"{name} ({coordinates})", "c_from_c": cc,
                             "c_python": py, "overhead": py - cc, "quadrature": quad,
                             "speedup": ratio})
    return rows


def measure_kinematics(segments=(1, 2, 4, 8), repeat=2000, harness=None):
    """The tip frame's pose and geometric Jacobian (robot.pose / robot.jacobian at s = the
    total rest length) beside forward dynamics, paper chart at the bench state: c_from_c
    (ccdyn_stations from the C harness) and c_python (alternating rounds), and vs_fd = the
    call's c_python over forward dynamics' (median of per-round ratios)."""
    rows = []
    harness = harness or c_from_c(segments, repeat)
    nan = float("nan")
    for N in segments:
        robot = Robot.paper(N, backend="c")
        if robot.backend != "c":
            return rows
        q, qd, tau = state(robot)
        tip = robot.rest_lengths().sum()
        fns = {"forward_dynamics": lambda: robot.forward_dynamics(q, qd, tau),
               "tip_pose": lambda: robot.pose(q, tip),
               "tip_jacobian": lambda: robot.jacobian(q, tip)}
        t = dict(zip(fns, _interleaved(list(fns.values()), [repeat] * len(fns))))
        for name in fns:
            cc = harness[N].get(name, nan) if harness else nan
            py = float(np.median(t[name]))
            rows.append({"N": N, "function": name, "c_from_c": cc, "c_python": py,
                         "overhead": py - cc,
                         "vs_fd": float(np.median(t[name] / t["forward_dynamics"]))})
    return rows


def table(rows, cols=("N", "function", "c_from_c", "c_python", "overhead", "numpy",
                     "numpy_batch", "quadrature", "speedup")):
    cols = list(cols)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        cells = [str(r["N"]), r["function"]] + [
            "-" if np.isnan(r[c]) else (f"{r[c]:.0f}x" if c == "speedup" else
                                        f"{r[c]:.2f}x" if c == "vs_fd" else f"{r[c]:.3g}")
            for c in cols[2:]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def growth(rows):
    """Fitted exponent a of cost ~ N^a per function and column (log-log least squares)."""
    out = []
    for name in FUNCTIONS + ("inverse_dynamics",):
        for col in ("c_from_c", "c_python", "numpy"):
            pts = [(r["N"], r[col]) for r in rows if r["function"] == name and
                   not np.isnan(r[col])]
            if len(pts) >= 2:
                n, t = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
                out.append(f"{name} {col}: ~N^{np.polyfit(n, t, 1)[0]:.2f}")
    return out


COLUMN_LEGEND = """\
- `c_from_c`: the generated C called from C in a loop (`ccdyn_gen/bench/api_harness.c`), at
  the same state as the Python columns;
- `c_python`: the same C through the Python API (`Robot(backend="c")`), one state per call,
  input checks included; `overhead` = c_python - c_from_c, what the Python call adds;
- `numpy`: the NumPy backend, one state per call; `numpy_batch`: per state of a batch of 1000;
- `quadrature`: the baseline a competent user would write without the symbolic derivation
  (`ccdyn_gen/bench/baseline.py`): a hand-written O(N) recursion in local frames
  (RNEA-style) with 16-node Gauss-Legendre quadrature over the slices vectorized in NumPy,
  the composite mass matrix and a LAPACK Cholesky solve, one state per call;
- `speedup` = quadrature / c_python, the median of per-round ratios (the columns are timed
  in alternating rounds, so a drift of the machine's speed hits every column alike).

Every column of the per-call tables (dynamics and derivatives) is CPU time of the calling
thread (`time.thread_time`, `CLOCK_THREAD_CPUTIME_ID` in the C harnesses), so other processes
on a shared machine do not inflate it; every function timed is single-threaded. The
simulation tables are wall time (and the batch's process CPU time)."""


class _Tee:
    """Writes to several streams (stdout and the --markdown file)."""

    def __init__(self, *streams):
        self.streams = streams

    def write(self, text):
        for s in self.streams:
            s.write(text)

    def flush(self):
        for s in self.streams:
            s.flush()


def _command(segments, repeat, quick, sections, markdown, full=False):
    parts = ["ccdyn bench"]
    if tuple(segments) != (QUICK_SEGMENTS if quick else SEGMENTS):
        parts.append("--segments " + " ".join(map(str, segments)))
    if repeat != 2000 and not quick:
        parts.append(f"--repeat {repeat}")
    if quick:
        parts.append("--quick")
    if full:
        parts.append("--full")
    skipped = [s for s in ALL_SECTIONS if s not in sections]
    if len(sections) == 1:
        parts.append("--only " + sections[0])
    elif skipped:
        parts.append("--skip " + " ".join(skipped))
    parts.append(f"--markdown {markdown}")
    return " ".join(parts)


def machine():
    """One line on the machine: platform, CPU model and count, Python."""
    import os
    import platform
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = ", load average {:.1f} at the start".format(os.getloadavg()[0])
    except (AttributeError, OSError):
        load = ""
    return (f"{platform.platform()}, {cpu + ', ' if cpu else ''}{os.cpu_count()} CPUs, "
            f"Python {platform.python_version()} ({platform.python_implementation()}){load}")


def main(segments=None, repeat=2000, quick=False, sections=ALL_SECTIONS, markdown=None,
         full=False):
    """All benchmarks in one run: each of `sections` (ALL_SECTIONS: the dynamics tables,
    the simulation, the derivatives, the vector environment and the comparison with MuJoCo
    and PyElastica), in that order. With markdown=PATH the same output, with headings, the
    command and the machine, is also written to PATH as a markdown page. segments: the robot
    sizes (default SEGMENTS, with quick QUICK_SEGMENTS). quick: a smoke test (QUICK_REPEAT
    calls per measurement, the harnesses compiled without optimization, short simulations,
    fewer sizes). full: the comparison's finer PyElastica rods too (comparison.FULL_RODS)."""
    if segments is None:
        segments = QUICK_SEGMENTS if quick else SEGMENTS
    sections = [name for name in ALL_SECTIONS if name in sections]
    if markdown is None:
        return _main(segments, repeat, quick, sections, sys.stdout, md=False, full=full)
    with open(markdown, "w", encoding="utf-8") as page:
        out = _Tee(sys.stdout, page)
        print("# Speed\n", file=out)
        print(f"Written by `{_command(segments, repeat, quick, sections, markdown, full)}` in one "
              f"run on {machine()}."
              + (" Quick mode: few calls per measurement and short simulations, so the "
                 "figures are rough." if quick else "")
              + " Timings depend on the machine and its load; rerun the command to get "
              "yours.\n", file=out)
        if "dynamics" in sections:
            print(COLUMN_LEGEND + "\n", file=out)
        return _main(segments, repeat, quick, sections, out, md=True, full=full)


def _main(segments, repeat, quick, sections, out, md, full=False):
    with quick_compile(quick):
        return _tables(segments, QUICK_REPEAT if quick else repeat, quick, sections, out, md,
                       full=full)


def _tables(segments, repeat, quick, sections, out, md, full=False):

    def heading(text):
        if md:
            print(f"## {text}\n", file=out)

    def gap():
        if md:
            print(file=out)

    if "dynamics" in sections:
        _dynamics(segments, repeat, quick, out, md, heading, gap)
    for k, name in enumerate(n for n in sections if n in SECTIONS):
        if k or "dynamics" in sections:
            print(file=out)   # (a markdown heading needs a blank line after a table)
        heading(SECTION_TITLES[name])
        if name == "comparison":
            _comparison(quick, out, full)
        else:
            SECTIONS[name](quick, out)
    out.flush()
    return 0


def _dynamics(segments, repeat, quick, out, md, heading, gap):
    """The per-call tables (the section "dynamics")."""
    heading("Dynamics, paper chart")
    print("microseconds per call (median of 15 rounds); numpy_batch is per state of a batch "
          "of 1000; speedup = median of per-round quadrature / c_python", file=out)
    gap()
    harness = c_from_c(segments, repeat)
    rows = measure(segments, repeat, harness)
    print(table(rows), file=out)
    gap()
    print("cost growth with N:", "; ".join(growth(rows)), file=out)
    gap()
    heading("Dynamics, bending chart")
    print(("" if md else "\n") + "bending chart (tx, ty, L), microseconds per call:", file=out)
    gap()
    print(table(measure_bending(segments, repeat, harness),
                ("N", "function", "c_from_c", "c_python", "overhead")), file=out)
    gap()
    heading("Forward dynamics methods")
    print(("" if md else "\n") + "inverse dynamics and forward dynamics by method, paper chart, "
          "microseconds per call through the Python API and from C:", file=out)
    gap()
    print(forward_dynamics_table(forward_dynamics_methods(
        QUICK_FD_SEGMENTS if quick else FD_SEGMENTS, repeat=repeat)), file=out)
    gap()
    heading("Sections of several arcs and tendons")
    print(("" if md else "\n") + "forward dynamics of sections of several arcs (three actuator "
          "forces per section) and of tendons (the tensions) beside the same arcs as plain "
          "segments, bending chart, microseconds per call through the Python API; vs_plain = "
          "over the plain segments' (median of per-round ratios):", file=out)
    gap()
    print(actuation_maps_table(actuation_maps(QUICK_MAPPED_SIZES if quick else MAPPED_SIZES,
                                              repeat)), file=out)
    gap()
    heading("Kinematics: the tip frame")
    print(("" if md else "\n") + "the tip frame's pose and geometric Jacobian (robot.pose, "
          "robot.jacobian at s = the tip) beside forward dynamics, paper chart, microseconds "
          "per call; vs_fd = c_python over forward dynamics' (median of per-round ratios):",
          file=out)
    gap()
    print(table(measure_kinematics(segments, repeat, harness),
                ("N", "function", "c_from_c", "c_python", "overhead", "vs_fd")), file=out)
    gap()
    heading("Both charts at a bent state")
    print(("" if md else "\n") + f"both charts at a bent state (curvature {BENT} rad/m, theta = "
          f"{0.24 * BENT + 0.01:.2f} per segment), microseconds per call; quadrature: the "
          "baseline at the same state (paper chart coordinates):", file=out)
    gap()
    print(table(measure_bent(segments, repeat),
                ("N", "function", "c_from_c", "c_python", "overhead", "quadrature", "speedup")),
          file=out)
    gap()


def _simulation(quick, out):
    from . import simulation as bench_simulate
    bench_simulate.main(quick=quick, file=out)


def _derivatives(quick, out):
    try:
        from . import derivatives as bench_derivatives
    except ImportError as exc:   # the module is optional while it is being written
        print(f"(derivative benchmarks unavailable: {exc})", file=out)
        return
    segments = (1, 2) if quick else (1, 2, 4)
    for chart in ("paper", "bending"):
        bench_derivatives.main(segments=segments, quick=quick, coordinates=chart, file=out)
        print(file=out)


def _envs(quick, out):
    from . import envs as bench_envs
    bench_envs.main(quick=quick, file=out)


def _comparison(quick, out, full=False):
    from . import comparison
    comparison.main(quick=quick, full=full, file=out)


SECTIONS = {"simulation": _simulation, "derivatives": _derivatives, "envs": _envs,
            "comparison": _comparison}
SECTION_TITLES = {"simulation": "Simulation", "derivatives": "Derivatives",
                  "envs": "Vector environment",
                  "comparison": "Side by side with MuJoCo and PyElastica, at equal accuracy"}
