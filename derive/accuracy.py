"""Accuracy near straight: float64 kernels (paper's form and ccdyn's regularized form) against
the same expressions evaluated with mpmath at 60 digits. Writes docs/figures/accuracy.png and
docs/figures/charts.png.

    python -m ccdyn_derive.accuracy [--out docs/figures/accuracy.png]

For one segment at arc length L = theta r = L0, over theta from 1e-8 to 3 rad, it plots the
norm-wise relative error max|x - x_ref| / max|x_ref| of the own-coordinate inertia force and of
the segment's 9x9 extended mass matrix, and prints the worst values. charts.png compares the
two charts: the same errors for the bending chart's kernels (theta = 0 included; reference:
the chart's closed forms integrated by mpmath.quad at 90 digits), and the Jacobi-scaled
condition number of the paper robot's H in both charts.
"""
import argparse
from pathlib import Path

import mpmath
import numpy as np
import sympy as sp

from . import charts, integrals, loads
from .specs import ARG_BASE
from .symbols import m, q, qd, qdd, theta, x

ROOT = Path(__file__).resolve().parent.parent


def _reference_functions():
    """mpmath callables of the exact (closed-form) inertia force and mass matrix."""
    Q = integrals.q_v("paper")
    args = list(q) + list(qd) + list(qdd) + ARG_BASE.entries + [m]
    force = loads.inertia_extended_force(Q, "paper")
    mass = loads.extended_mass_matrix(Q, "paper")
    return (sp.lambdify(args, list(force), modules="mpmath"),
            sp.lambdify(args[:3] + [m], list(mass), modules="mpmath"))


def errors(thetas, rest_length=0.24, seed=0):
    from ccdyn_gen.backends.numpy import recursion
    from ccdyn_kernels import kernels as k
    rng = np.random.default_rng(seed)
    ref_force, ref_mass = _reference_functions()
    rows = []
    mpmath.mp.dps = 60
    for th in thetas:
        qi = np.array([th, rest_length / th, rng.uniform(-3, 3)])
        qdi, qddi, base = rng.normal(size=3), rng.normal(size=3), rng.normal(size=9)
        mass = np.array([0.255])
        exact_args = [mpmath.mpf(float(v)) for v in (*qi, *qdi, *qddi, *base, *mass)]
        f_ref = np.array([float(v) for v in ref_force(*exact_args)])
        k_ref = np.array([float(v) for v in ref_mass(*exact_args[:3], exact_args[-1])])
        Qv = recursion.integrals(qi, np.zeros(recursion.param_size(1)))
        ours_f = k.segment_inertia(qi, qdi, qddi, base, Qv, mass)[0]
        ours_k = k.segment_mass(qi, Qv, mass)[0]
        Qp = k.paper_integrals(np.array([th]))[0]
        paper_f = k.paper_inertia(qi, qdi, qddi, base, Qp, mass)[0]
        paper_k = k.paper_mass(qi, Qp, mass)[0]
        rel = lambda a, b: float(np.abs(a - b).max() / np.abs(b).max())  # noqa: E731
        rows.append((th, rel(ours_f, f_ref), rel(paper_f, f_ref), rel(ours_k, k_ref),
                     rel(paper_k, k_ref)))
    return np.array(rows)


def bending_errors(thetas, rest_length=0.24, seed=0):
    """Rows (theta, force error, mass error) of the bending chart's float64 kernels."""
    from ccdyn_gen.backends.numpy import recursion
    from ccdyn_kernels import kernels as k
    rng = np.random.default_rng(seed)
    sep = charts.separation("bending")
    chart = charts.CHARTS["bending"]
    Q = charts.q_v_symbols("bending")
    inputs = charts.integral_inputs("bending")
    args = list(chart.q) + list(chart.qd) + list(chart.qdd) + ARG_BASE.entries + [m] + inputs
    force = sp.lambdify(args, list(charts.inertia_extended_force("bending", Q)), "mpmath")
    mass = sp.lambdify(list(chart.q) + [m] + inputs,
                       list(charts.extended_mass_matrix("bending", Q)), "mpmath")
    closed = charts.entire_closed_forms()
    products = [sp.lambdify((theta, x), (fv * fa).subs(closed), "mpmath")
                for fv in sep.f_v for fa in sep.f_a]
    ends = [sp.lambdify(theta, closed[v], "mpmath") for v in charts.END_VALUES]
    series = [sp.lambdify(charts.S.sigma, e, "mpmath") for e in charts.integrals_series("bending")]
    p = np.zeros(recursion.param_size(1))
    p[recursion.P_CHART] = 1
    rows = []
    for th in thetas:
        phi = rng.uniform(-3, 3)
        qi = np.array([th * np.cos(phi), th * np.sin(phi), rest_length])
        qdi, qddi, base = rng.normal(size=3), rng.normal(size=3), rng.normal(size=9)
        with mpmath.workdps(90):
            t = mpmath.sqrt(mpmath.mpf(float(qi[0])) ** 2 + mpmath.mpf(float(qi[1])) ** 2)
            if t == 0:
                values = [f(mpmath.mpf(0)) for f in series]
            else:
                values = [mpmath.quad(lambda xx, f=f: f(t, xx), [0, 1]) for f in products]
                values += [f(t) for f in ends]
            exact = [mpmath.mpf(float(v)) for v in (*qi, *qdi, *qddi, *base, 0.255)]
            f_ref = np.array([float(v) for v in force(*exact, *values)])
            k_ref = np.array([float(v) for v in mass(*exact[:3], exact[-1], *values)])
        Qv = recursion.integrals(qi, p)
        ours_f = k.bending_segment_inertia(qi, qdi, qddi, base, Qv, np.array([0.255]))[0]
        ours_k = k.bending_segment_mass(qi, Qv, np.array([0.255]))[0]
        rel = lambda a, b: float(np.abs(a - b).max() / np.abs(b).max())  # noqa: E731
        rows.append((th, rel(ours_f, f_ref), rel(ours_k, k_ref)))
    return np.array(rows)


def conditioning(thetas):
    """Rows (theta, scaled cond H paper chart, scaled cond H bending chart): paper robot,
    both segments at bending angle theta and rest length."""
    from ccdyn_gen import Robot, to_bending
    paper = Robot.paper(backend="numpy")
    bending = paper.with_options(coordinates="bending")
    rows = []
    for th in thetas:
        u = bending.state_from_curvature(th / 0.24, 0.3)
        cond_q = (float(paper.mass_matrix_condition(paper.state_from_curvature(th / 0.24, 0.3)))
                  if th > 0 else np.inf)
        rows.append((th, cond_q, float(bending.mass_matrix_condition(u))))
    del to_bending
    return np.array(rows)


def chart_figure(out, points):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    thetas = np.concatenate([[0.0], np.logspace(-12, np.log10(3.0), points)])
    err = bending_errors(thetas)
    paper = errors(thetas[thetas >= 1e-8])
    cond = conditioning(thetas)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=100)
    floor, x0 = 1e-17, 1e-13    # theta = 0 is drawn at x0
    xs = np.where(err[:, 0] > 0, err[:, 0], x0)
    a1.loglog(paper[:, 0], np.maximum(paper[:, 1], floor), "o-", color="tab:blue", ms=3,
              label="paper chart (regularized): inertia force")
    a1.loglog(paper[:, 0], np.maximum(paper[:, 3], floor), "s--", color="tab:green", ms=3,
              label="paper chart (regularized): mass matrix")
    a1.loglog(xs, np.maximum(err[:, 1], floor), "o-", color="tab:purple", ms=3,
              label="bending chart: inertia force")
    a1.loglog(xs, np.maximum(err[:, 2], floor), "s--", color="tab:pink", ms=3,
              label="bending chart: mass matrix")
    a1.axhline(1e-9, color="gray", lw=0.8, ls=":")
    a1.set_xlabel(f"bending angle theta (rad); theta = 0 drawn at {x0:g}")
    a1.set_ylabel("relative error vs exact evaluation")
    a1.set_title("One segment, float64 kernels")
    a1.legend(fontsize=7)
    a1.grid(True, alpha=0.3)
    xc = np.where(cond[:, 0] > 0, cond[:, 0], x0)
    shown = cond[:, 0] >= 1e-7   # below, H is not positive definite in float64 (paper chart)
    a2.loglog(xc[shown], cond[shown, 1], "o-", color="tab:red", ms=3,
              label="paper chart (theta, r, phi)")
    a2.loglog(xc, cond[:, 2], "s-", color="tab:purple", ms=3, label="bending chart (tx, ty, L)")
    a2.set_xlabel(f"bending angle theta of both segments (rad); theta = 0 drawn at {x0:g}")
    a2.set_ylabel("condition number of D^-1/2 H D^-1/2")
    a2.set_title("Paper robot (Table 1): conditioning of H")
    a2.legend(fontsize=8)
    a2.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out)
    print(f"wrote {out}")
    print(f"bending chart worst: force {err[:, 1].max():.2e}, mass {err[:, 2].max():.2e} "
          f"(theta = 0: {err[0, 1]:.2e}, {err[0, 2]:.2e})")
    for row in cond[[0, 1, len(cond) // 2, -1]]:
        print(f"theta {row[0]:.3g}: scaled cond H paper chart {row[1]:.3g}, bending chart "
              f"{row[2]:.3g}")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m ccdyn_derive.accuracy")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "accuracy.png")
    parser.add_argument("--charts-out", type=Path,
                        default=ROOT / "docs" / "figures" / "charts.png")
    parser.add_argument("--points", type=int, default=33)
    args = parser.parse_args(argv)
    chart_figure(args.charts_out, args.points)
    thetas = np.logspace(-8, np.log10(3.0), args.points)
    rows = errors(thetas)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=100)
    floor = 1e-17
    ax.loglog(rows[:, 0], np.maximum(rows[:, 2], floor), "o-", color="tab:red",
              label="paper's form: inertia force")
    ax.loglog(rows[:, 0], np.maximum(rows[:, 4], floor), "s--", color="tab:orange",
              label="paper's form: mass matrix")
    ax.loglog(rows[:, 0], np.maximum(rows[:, 1], floor), "o-", color="tab:blue",
              label="ccdyn (regularized): inertia force")
    ax.loglog(rows[:, 0], np.maximum(rows[:, 3], floor), "s--", color="tab:green",
              label="ccdyn (regularized): mass matrix")
    ax.axhline(1e-9, color="gray", lw=0.8, ls=":")
    ax.set_xlabel("bending angle theta (rad), arc length theta r = L0")
    ax.set_ylabel("relative error vs 60-digit evaluation")
    ax.set_title("One segment, float64 kernels near straight")
    ax.legend(fontsize=8)
    ax.grid(True, which="major", alpha=0.3)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out)
    print(f"wrote {args.out}")
    print("theta        ours(force)  paper(force)  ours(mass)  paper(mass)")
    for row in rows[::4]:
        print("  ".join(f"{v:.3e}" for v in row))
    print(f"worst ours: force {rows[:, 1].max():.2e}, mass {rows[:, 3].max():.2e}; "
          f"worst paper: force {rows[:, 2].max():.2e}, mass {rows[:, 4].max():.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
