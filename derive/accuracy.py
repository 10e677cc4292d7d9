"""Accuracy near straight: float64 kernels (paper's form and ccdyn's regularized form) against
the same expressions evaluated with mpmath at 60 digits. Writes docs/figures/accuracy.png.

    python -m ccdyn_derive.accuracy [--out docs/figures/accuracy.png]

For one segment at arc length L = theta r = L0, over theta from 1e-8 to 3 rad, it plots the
norm-wise relative error max|x - x_ref| / max|x_ref| of the own-coordinate inertia force and of
the segment's 9x9 extended mass matrix, and prints the worst values.
"""
import argparse
from pathlib import Path

import mpmath
import numpy as np
import sympy as sp

from . import integrals, loads
from .specs import ARG_BASE
from .symbols import m, q, qd, qdd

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
        ours_f = k.segment_inertia(qi, qdi, qddi, base, k.integrals(th), mass)[0]
        ours_k = k.segment_mass(qi, k.integrals(th), mass)[0]
        Qp = k.paper_integrals(np.array([th]))[0]
        paper_f = k.paper_inertia(qi, qdi, qddi, base, Qp, mass)[0]
        paper_k = k.paper_mass(qi, Qp, mass)[0]
        rel = lambda a, b: float(np.abs(a - b).max() / np.abs(b).max())  # noqa: E731
        rows.append((th, rel(ours_f, f_ref), rel(paper_f, f_ref), rel(ours_k, k_ref),
                     rel(paper_k, k_ref)))
    return np.array(rows)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m ccdyn_derive.accuracy")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "accuracy.png")
    parser.add_argument("--points", type=int, default=33)
    args = parser.parse_args(argv)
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
