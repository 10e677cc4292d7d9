"""ccdyn side by side with a Cosserat rod (PyElastica): how good is constant curvature?

    python -m ccdyn_studies.cosserat --out docs     # the full run (a few minutes on 2 cores)
    python -m ccdyn_studies.cosserat --quick        # the short version CI runs (coarse rod)

The paper's robot (Table 1: two sections, R = 0.0325 m, L0 = 0.24 m, E = 15 MPa,
K = 0.25 N m^3, M = 0.255 kg, c = 0.05 N m^3 s each; g = 9.8067 m/s^2 along -y; clamped
at the base with the base tangent horizontal along z) is modelled two ways:

- ccdyn, each section as a chain of k constant-curvature arcs (k = 1, 2, 4, 8) with the split
  parameters of a section of k arcs (rest length L0/k, mass M/k, K/k, c/k, the same E and R),
  in the bending chart (tx, ty, L) with the isotropic damping model;
- a PyElastica Cosserat rod of length 2 L0 with the matched continuum properties: EI = K/L0
  (docs/model.md's bending energy 1/2 K kappa^2 carries no length factor, so K is EI times the
  section length), EA = E pi R^2, mass per length M/L0, the rotary inertia of the solid
  disk (PyElastica's, from R), the PyElastica clamp (OneEndFixedBC: first node and first
  element's directors fixed) and PyElastica's gravity on the nodes. Shear modulus: G = 100 E
  (nearly unshearable) for the statics and frequencies, G = E for the transients (the
  explicit time step shrinks like 1/sqrt(G); what G = E changes is reported).

What is compared (both models, the same way where possible):

- static sag: the equilibrium under gravity, by Newton's method on the static generalized
  forces (ccdyn: robot.generalized_forces(u, 0, 0) = 0; the rod: the nodal forces and element
  torques of PyElastica's own internal force routines, CosseratRod.compute_internal_forces_
  and_torques, plus gravity = 0), with central-difference Jacobians, from straight. The tip
  position and the curvature profile along the arc length. An independent check of the rod's
  limit: the inextensible elastica boundary-value problem (SciPy solve_bvp).
- frequencies: the eigenvalues of H^-1 K at that equilibrium, K the central-difference
  Jacobian of the static generalized forces (ccdyn) or of PyElastica's forces and torques
  (the rod, in the planar coordinates y, z of the nodes and the rotation about x of the
  elements; mass: the nodal masses and the elements' rotary inertia J/e; banded LAPACK,
  central differences Richardson-extrapolated in the step). That is a linearization, not a
  fit of a transient; the full run checks it against an undamped small free vibration of
  the rod (PositionVerlet, least-squares fit of two sinusoids). The rod's
  frequencies are also reported without rotary inertia (J -> 1e-4 J), which ccdyn neglects
  (the paper's assumption A5). Modes are classified as axial when most of their strain
  energy is extension (ccdyn) or most of their kinetic energy is tangential (the rod).
- release transients: from straight and horizontal, at rest, released under gravity for 1 s
  with Kelvin-Voigt bending damping, c = 0.002 (light: zeta_1 ~ 0.06) and Table 1's
  c = 0.05 N m^3 s per section (which overdamps the first mode: zeta_1 ~ 1.5); the tip
  trajectories are compared. ccdyn: the isotropic damping model, c/k per arc, which
  dissipates 1/2 (c/k) |d kappa/dt|^2 per arc. The rod: PyElastica has no internal
  (Kelvin-Voigt) damping (its AnalyticalLinearDamper damps absolute velocities, which would
  also damp the rigid motion of the rod and gravity's fall), so this module adds one
  (:func:`kelvin_voigt_damper`): the dissipation 1/2 (c/L0) |kappa_dot_bend|^2 per unit length,
  discretized as 1/2 (c / L0) / l_v |P_v (w_{v+1} - w_v)|^2 per Voronoi node v (w: the
  elements' angular velocities in the world frame, P_v: projection onto the bending
  directions, l_v: rest Voronoi length), which is ccdyn's per-arc dissipation in the limit
  of many arcs (for an arc of uniform curvature, integral of 1/2 (c/L0) kappadot^2 over L0/k
  = 1/2 (c/k) kappadot^2). It is applied as a backward-Euler step on the angular velocities
  after every PositionVerlet step (PyElastica's damper hook), so that the stiff high modes it
  damps (damping rate ~ c/(L0 l_v J) ~ 1e8 1/s) do not limit the time step. The match is
  checked by the modal damping ratios of both models at the equilibrium (projected on the
  undamped modes).

The rod's error is first order in the element length (its clamp), so the converged values
("rod n -> inf") are Richardson extrapolations, 2 X(2n) - X(n), of the two finest
resolutions; the elastica BVP checks the sag's limit.

PyElastica is an optional extra (``pip install -e ".[cosserat]"``); it is imported only by
the functions that need it. The ccdyn side (:func:`ccdyn_case`) needs only ccdyn.
"""
import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from ccdyn_gen import Robot, Segment

# ---- the paper's robot (Table 1; docs/model.md, The paper's cases) -------------------------
_TABLE1 = Segment.paper()
RADIUS = _TABLE1.radius                        # m
REST_LENGTH = _TABLE1.rest_length              # m, per section
YOUNGS_MODULUS = _TABLE1.youngs_modulus        # Pa
BENDING_STIFFNESS = _TABLE1.bending_stiffness  # N m^3 (K: EI times the section length)
MASS = _TABLE1.mass                            # kg, per section
DAMPING = _TABLE1.damping                      # N m^3 s (c), per section
#: The release transients' Kelvin-Voigt damping per section: Table 1's c, which overdamps the
#: first bending mode of the paper's robot (zeta_1 ~ 1.5: c/K = 0.2 s), and a light damping
#: (zeta_1 ~ 0.06) that shows the oscillation, its frequency and its phase drift.
TRANSIENT_DAMPING = {"light": 0.002, "table1": DAMPING}
GRAVITY = tuple(Robot.paper(backend="numpy").gravity)
N_SECTIONS = 2
AREA = math.pi * RADIUS ** 2
ROD_LENGTH = N_SECTIONS * REST_LENGTH
DENSITY = MASS / (REST_LENGTH * AREA)            # kg/m^3 (320.2)
MASS_PER_LENGTH = MASS / REST_LENGTH              # kg/m
AXIAL_STIFFNESS = YOUNGS_MODULUS * AREA           # EA, N
MATERIAL_EI = YOUNGS_MODULUS * math.pi * RADIUS ** 4 / 4   # E pi R^4 / 4 = 13.1 N m^2

#: The two stiffness variants: the paper's K (EI = K / L0 = 1.042 N m^2) and the material
#: bending stiffness of a solid cylinder (EI = E pi R^4 / 4 = 13.1 N m^2, K = EI L0).
VARIANTS = {
    "paper": dict(K=BENDING_STIFFNESS, EI=BENDING_STIFFNESS / REST_LENGTH,
                  label="EI = K/L0 = 1.042 N m^2 (Table 1's K = 0.25 N m^3)"),
    "material": dict(K=MATERIAL_EI * REST_LENGTH, EI=MATERIAL_EI,
                     label="EI = E pi R^4/4 = 13.1 N m^2 (K = EI L0 = 3.15 N m^3)"),
}
#: The rod's shear modulus for the statics and the frequencies: G = 100 E, nearly
#: unshearable like ccdyn (G = 10 E would still lower the material variant's f2 by 0.2%).
SHEAR_MODULUS = 100 * YOUNGS_MODULUS
#: ... and for the transients, G = E: PositionVerlet is explicit and its stable step shrinks
#: like 1/sqrt(G) once shear waves are the fastest (G = 100 E: 10x the cost). G = E instead
#: of 100 E moves f1 by 0.06% (paper) / 0.27% (material), f2 by 0.16% / 1.8%, the sag by
#: 0.04% / 0.5% (linearization; stored as rod_G_E in the results). PyElastica's own default
#: is G = E/3 (Poisson ratio 0.5).
TRANSIENT_SHEAR_MODULUS = YOUNGS_MODULUS
ARCS = (1, 2, 4, 8)
FULL = dict(arcs=ARCS, rod_elements=(100, 200, 400), transient_elements=(100, 200),
            duration=1.0, free_vibration=(100, 1.0), variants=("paper", "material"))
QUICK = dict(arcs=(1, 2, 4), transient_arcs=(1, 2), rod_elements=(50, 100),
             transient_elements=(100,), duration=0.1, free_vibration=None,
             variants=("paper",))
SAMPLE = 1e-3            # output step of the transients, s
STORED_EVERY = 5         # the stored results keep every 5th sample (5 ms); errors use all
ROTARY_INERTIA_OFF = 1e-4   # factor on J for "the rod without rotary inertia"
FIGURE_ARCS = (1, 4, 8)
DONE_WHEN = dict(arcs=4, sag=0.01, f1=0.01, f2=0.05)   # the accuracy asked of k = 4 arcs


# ==== ccdyn ================================================================================
def ccdyn_robot(arcs, variant="paper", damping=0.0, gravity=GRAVITY):
    """The paper's robot as a chain of 2 * arcs segments with a section's split parameters.

    K per section = EI * L0 (docs/model.md, Sections of several arcs): Robot(arcs=k)
    splits each section into k arcs of L0/k with K/k, M/k and c/k (Segment.split); bending chart, isotropic
    damping (the arcs near the tip are nearly straight). variant: a name of VARIANTS."""
    k = int(arcs)
    section = Segment(radius=RADIUS, rest_length=REST_LENGTH, youngs_modulus=YOUNGS_MODULUS,
                      bending_stiffness=VARIANTS[variant]["K"], mass=MASS, damping=damping)
    return Robot([section] * N_SECTIONS, arcs=k, gravity=gravity, coordinates="bending",
                 damping_model="isotropic", backend="c")


def _central_jacobian(f, x, h):
    n = x.size
    out = np.empty((f(x).size, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = h[i]
        out[:, i] = (f(x + e) - f(x - e)) / (2.0 * h[i])
    return out


def _steps(robot):
    h = np.full(robot.n_dof, 1e-6)   # tx, ty (rad)
    h[2::3] = 1e-8                   # L (m)
    return h


def ccdyn_equilibrium(robot, tol=1e-14, max_iter=50):
    """Newton on generalized_forces(u, 0, 0) = 0 from straight; returns (u, iterations)."""
    n = robot.n_dof
    zero = np.zeros(n)
    u = np.zeros(n)
    u[2::3] = robot.rest_lengths()

    def static(v):
        return robot.generalized_forces(v, zero, zero)

    h = _steps(robot)
    for it in range(1, max_iter + 1):
        du = np.linalg.solve(_central_jacobian(static, u, h), -static(u))
        u = u + du
        if np.max(np.abs(du)) < tol:
            return u, it
    raise RuntimeError(f"ccdyn equilibrium: Newton did not converge in {max_iter} iterations")


def ccdyn_modes(robot, u):
    """In-plane modes at the equilibrium u: frequencies (Hz), axial flags, damping ratios.

    K = d tau_static / du (central differences), H the mass matrix; the in-plane
    coordinates are (ty, L) of every arc (the sag bends about the world x axis, so tx is
    out of plane; the coupling blocks vanish by symmetry and are checked). A mode is axial
    when most of its strain energy vT K v is extension (EA/L0_arc on the L coordinates).
    Damping ratios: zeta = vT C v / (2 omega vT H v), C = d tau / d u-dot."""
    from scipy.linalg import eigh
    n = robot.n_dof
    zero = np.zeros(n)
    K = _central_jacobian(lambda v: robot.generalized_forces(v, zero, zero), u, _steps(robot))
    C = _central_jacobian(lambda v: robot.generalized_forces(u, v, zero), zero,
                          np.full(n, 1e-3))
    H = robot.mass_matrix(u)
    inplane = np.sort(np.r_[np.arange(1, n, 3), np.arange(2, n, 3)])
    out = np.arange(0, n, 3)
    coupling = float(np.max(np.abs(K[np.ix_(out, inplane)])) / np.max(np.abs(K)))
    Ki, Hi, Ci = (A[np.ix_(inplane, inplane)] for A in (K, H, C))
    asym = float(np.max(np.abs(Ki - Ki.T)) / np.max(np.abs(Ki)))
    w2, V = eigh(0.5 * (Ki + Ki.T), Hi)
    ext = np.zeros(inplane.size)
    ext[inplane % 3 == 2] = [AXIAL_STIFFNESS / seg.rest_length for seg in robot.segments]
    energy = np.einsum("ij,ik,kj->j", V, 0.5 * (Ki + Ki.T), V)
    axial = (ext[:, None] * V ** 2).sum(axis=0) / energy > 0.5
    omega = np.sqrt(np.abs(w2))
    zeta = np.einsum("ij,ik,kj->j", V, Ci, V) / (2.0 * omega)
    return dict(freq=omega / (2 * math.pi), axial=axial, zeta=zeta, coupling=coupling,
                asymmetry=asym)


def _mode_summary(freq, axial, zeta=None):
    bend = np.flatnonzero(~axial)
    ax = np.flatnonzero(axial)
    out = dict(f_bend=[float(freq[i]) for i in bend[:4]], f_axial=float(freq[ax[0]]))
    if zeta is not None:
        out["zeta_bend"] = [float(zeta[i]) for i in bend[:2]]
        out["zeta_axial"] = float(zeta[ax[0]])
    return out


def ccdyn_case(arcs, variant="paper", duration=None, dampings=TRANSIENT_DAMPING):
    """The ccdyn side for k = arcs per section: statics, modes (damping ratios for Table 1's
    c; they scale with c) and, with a duration, the release transients."""
    robot = ccdyn_robot(arcs, variant, damping=DAMPING)
    t0 = time.perf_counter()
    u, iterations = ccdyn_equilibrium(robot)
    tip = robot.tip_position(u)
    shape = robot.backbone(u, 9).reshape(-1, 3)
    theta = np.hypot(u[0::3], u[1::3])
    lengths = u[2::3]
    edges = np.concatenate([[0.0], np.cumsum(robot.rest_lengths())])
    modes = ccdyn_modes(robot, u)
    result = dict(arcs=int(arcs), n_segments=robot.n_segments, newton_iterations=iterations,
                  tip_y=float(tip[1]), tip_z=float(tip[2]),
                  kappa=[float(x) for x in theta / lengths],
                  arc_edges=[float(x) for x in edges],
                  shape_yz=[[float(p[1]), float(p[2])] for p in shape],
                  u=[float(x) for x in u],
                  coupling=modes["coupling"], asymmetry=modes["asymmetry"],
                  static_time=time.perf_counter() - t0,
                  **_mode_summary(modes["freq"], modes["axial"], modes["zeta"]))
    if duration:
        result["transients"] = {name: ccdyn_transient(arcs, variant, duration, c)
                                for name, c in dampings.items()}
    return result


def ccdyn_transient(arcs, variant, duration, damping=DAMPING):
    """Release from straight and horizontal, at rest, under gravity: tip y(t) every 1 ms."""
    robot = ccdyn_robot(arcs, variant, damping=damping)
    u0 = np.zeros(robot.n_dof)
    u0[2::3] = robot.rest_lengths()
    robot.simulate(u0, None, 2 * SAMPLE, progress=False)   # warm-up (build, load)
    t_eval = np.linspace(0.0, duration, int(round(duration / SAMPLE)) + 1)
    t0 = time.perf_counter()
    traj = robot.simulate(u0, None, duration, t_eval=t_eval, progress=False)
    wall = time.perf_counter() - t0
    tip = robot.tip_position(traj.q)
    return dict(damping_section=float(damping), t=[float(x) for x in traj.t],
                tip_y=[float(x) for x in tip[:, 1]], tip_z=[float(x) for x in tip[:, 2]],
                wall_time=wall, wall_per_second=wall / duration, status=int(traj.status),
                n_steps=None if traj.n_steps is None else int(traj.n_steps),
                solver=str(traj.solver))


# ==== independent continuum checks (SciPy only) ============================================
def elastica_sag(EI, length=ROD_LENGTH, w=MASS_PER_LENGTH * -GRAVITY[1]):
    """Tip of the inextensible, unshearable elastica clamped horizontally under its weight:
    EI theta'' = -w (L - s) cos(theta), theta(0) = 0, theta'(L) = 0 (solve_bvp)."""
    from scipy.integrate import cumulative_trapezoid, solve_bvp

    def rhs(s, Y):
        return np.vstack([Y[1], -w * (length - s) * np.cos(Y[0]) / EI])

    s = np.linspace(0.0, length, 401)
    sol = solve_bvp(rhs, lambda a, b: np.array([a[0], b[1]]), s, np.zeros((2, s.size)),
                    tol=1e-10, max_nodes=200000)
    if sol.status != 0:
        raise RuntimeError(f"elastica BVP: {sol.message}")
    ss = np.linspace(0.0, length, 40001)
    theta, dtheta = sol.sol(ss)
    y = -cumulative_trapezoid(np.sin(theta), ss, initial=0.0)
    z = cumulative_trapezoid(np.cos(theta), ss, initial=0.0)
    every = (ss.size - 1) // 96
    return dict(tip_y=float(y[-1]), tip_z=float(z[-1]), s=ss[::every].tolist(),
                kappa=np.abs(dtheta[::every]).tolist())


EULER_BERNOULLI_ROOTS = (1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349)


def euler_bernoulli(EI, length=ROD_LENGTH):
    """Clamped-free beam without gravity, rotary inertia or shear, and the axial bar."""
    scale = math.sqrt(EI / (MASS_PER_LENGTH * length ** 4)) / (2 * math.pi)
    return dict(f_bend=[b ** 2 * scale for b in EULER_BERNOULLI_ROOTS],
                f_axial=math.sqrt(AXIAL_STIFFNESS / MASS_PER_LENGTH) / (4 * length))


# ==== the Cosserat rod (PyElastica) ========================================================
def _elastica():
    try:
        import elastica
    except ImportError as exc:   # pragma: no cover - depends on the environment
        raise ImportError("the Cosserat comparison needs PyElastica: pip install -e "
                          "'.[cosserat]' (pyelastica==1.0.0)") from exc
    return elastica


def pyelastica_version():
    try:
        from importlib.metadata import version
        return version("pyelastica")
    except Exception:   # pragma: no cover
        return None


def make_rod(n_elements, EI, shear_modulus=SHEAR_MODULUS):
    """A straight PyElastica rod along z from the origin, normal y, with the matched
    properties; the bending entries of its bend matrix are set to EI (PyElastica would use
    E pi R^4 / 4 from the radius; the rotary inertia stays that of the solid disk)."""
    ea = _elastica()
    rod = ea.CosseratRod.straight_rod(
        int(n_elements), np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]),
        ROD_LENGTH, RADIUS, DENSITY, youngs_modulus=YOUNGS_MODULUS,
        shear_modulus=shear_modulus)
    rod.bend_matrix[0, 0, :] = EI
    rod.bend_matrix[1, 1, :] = EI
    return rod


class PlanarRod:
    """A PyElastica rod's statics in the plane of the sag, through PyElastica's own force
    routines: coordinates x = [dy of nodes 1..n, dz of nodes 1..n, rotation about world x of
    elements 1..n-1] from the straight rod (node 0 and element 0 are clamped). residual(x)
    is the generalized force (nodal forces y, z; element torques about x), gravity included.
    """
    STRIDE = 7   # column groups of the colored Jacobian (the stencil reaches 2 indices)

    def __init__(self, n_elements, EI, shear_modulus=SHEAR_MODULUS):
        self.rod = make_rod(n_elements, EI, shear_modulus)
        self.n = n = int(n_elements)
        self.EI = EI
        self.pos0 = self.rod.position_collection.copy()
        self.dir0 = self.rod.director_collection.copy()
        self.ndof = 3 * n - 1
        # the index (node or element number) and type of every coordinate and residual row
        self.index = np.r_[np.arange(1, n + 1), np.arange(1, n + 1), np.arange(1, n)]
        self.kind = np.r_[np.zeros(n, int), np.ones(n, int), np.full(n - 1, 2)]
        # ordered by index, the Jacobian is banded: the linear algebra is banded LAPACK
        # (dense solves of this size are slow when BLAS threads compete for 2 busy cores)
        self.perm = np.lexsort((self.kind, self.index))
        idx = self.index[self.perm]
        reach = np.searchsorted(idx, idx + 2, side="right") - 1
        self.bandwidth = int(np.max(reach - np.arange(idx.size)))

    def _band(self, A):
        """A (symmetric stencil) permuted, in solve_banded's (l, u) storage."""
        Ap = A[np.ix_(self.perm, self.perm)]
        b = self.bandwidth
        m = Ap.shape[0]
        ab = np.zeros((2 * b + 1, m))
        for k in range(-b, b + 1):
            d = np.diagonal(Ap, k)
            if k >= 0:
                ab[b - k, k:] = d
            else:
                ab[b - k, :m + k] = d
        return ab

    def solve(self, A, rhs):
        from scipy.linalg import solve_banded
        x = np.empty_like(rhs)
        x[self.perm] = solve_banded((self.bandwidth, self.bandwidth), self._band(A),
                                    rhs[self.perm])
        return x

    def modes(self, K, mass, count=None):
        """Lowest `count` (all: None) eigenpairs of K v = omega^2 diag(mass) v, K symmetric
        banded (permuted): omega (ascending) and mass-normalized V (ndof, count)."""
        from scipy.linalg import eig_banded
        d = 1.0 / np.sqrt(mass)
        S = (0.5 * (K + K.T)) * d[:, None] * d[None, :]
        Sp = S[np.ix_(self.perm, self.perm)]
        b = self.bandwidth
        m = Sp.shape[0]
        band = np.zeros((b + 1, m))
        for k in range(b + 1):
            band[k, :m - k] = np.diagonal(Sp, -k)
        if count is None:
            w2, phi = eig_banded(band, lower=True)
        else:
            w2, phi = eig_banded(band, lower=True, select="i", select_range=(0, count - 1))
        V = np.empty((m, w2.size))
        V[self.perm] = phi
        return np.sqrt(np.abs(w2)), V * d[:, None]

    def omega_max(self, K, mass):
        from scipy.linalg import eig_banded
        d = 1.0 / np.sqrt(mass)
        S = (0.5 * (K + K.T)) * d[:, None] * d[None, :]
        Sp = S[np.ix_(self.perm, self.perm)]
        b = self.bandwidth
        m = Sp.shape[0]
        band = np.zeros((b + 1, m))
        for k in range(b + 1):
            band[k, :m - k] = np.diagonal(Sp, -k)
        w2 = eig_banded(band, lower=True, eigvals_only=True, select="i",
                        select_range=(m - 1, m - 1))
        return float(np.sqrt(w2[-1]))

    def set(self, x):
        rod, n = self.rod, self.n
        pos = self.pos0.copy()
        pos[1, 1:] += x[:n]
        pos[2, 1:] += x[n:2 * n]
        d = self.dir0.copy()
        c, s = np.cos(x[2 * n:]), np.sin(x[2 * n:])
        Q = self.dir0[:, :, 1:]   # rows: directors; rotate them by +a about world x
        d[:, 1, 1:] = Q[:, 1, :] * c - Q[:, 2, :] * s
        d[:, 2, 1:] = Q[:, 1, :] * s + Q[:, 2, :] * c
        rod.position_collection[...] = pos
        rod.director_collection[...] = d
        rod.velocity_collection[...] = 0.0
        rod.omega_collection[...] = 0.0

    def residual(self, x, gravity_scale=1.0):
        self.set(x)
        rod, n = self.rod, self.n
        rod.compute_internal_forces_and_torques(np.float64(0.0))
        force = rod.internal_forces + np.outer(np.asarray(GRAVITY) * gravity_scale, rod.mass)
        torque_x = np.einsum("ijk,ik->jk", rod.director_collection, rod.internal_torques)[0]
        return np.concatenate([force[1, 1:], force[2, 1:], torque_x[1:]])

    def jacobian(self, x, gravity_scale=1.0, h=1e-7):
        """d residual / dx by central differences, 2 * 3 * STRIDE residual calls (columns
        whose indices differ by STRIDE are perturbed together; rows reach 2 indices)."""
        s = self.STRIDE
        J = np.zeros((self.ndof, self.ndof))
        rows = np.arange(self.ndof)
        for kind in range(3):
            for c in range(s):
                cols = np.flatnonzero((self.kind == kind) & (self.index % s == c))
                if cols.size == 0:
                    continue
                e = np.zeros(self.ndof)
                e[cols] = h
                diff = (self.residual(x + e, gravity_scale)
                        - self.residual(x - e, gravity_scale)) / (2 * h)
                # the perturbed column of this group that each row sees
                target = self.index + (c - self.index + s // 2) % s - s // 2
                lookup = -np.ones(self.n + 2, int)
                lookup[self.index[cols]] = cols
                ok = (target >= 0) & (target < self.n + 2)
                col = np.where(ok, lookup[np.clip(target, 0, self.n + 1)], -1)
                keep = col >= 0
                J[rows[keep], col[keep]] = diff[keep]
        return J

    def stiffness(self, x, h=1e-7):
        """K = -d residual / dx, Richardson-extrapolated in the step, (4 J(h) - J(2h)) / 3:
        with the stiff shear (G = 100 E) the truncation error of a single central difference
        (~ h^2) would shift the lowest frequencies by 1e-3 at h = 1e-6."""
        return -(4.0 * self.jacobian(x, 1.0, h) - self.jacobian(x, 1.0, 2 * h)) / 3.0

    def equilibrium(self, load_steps=(0.25, 0.5, 0.75, 1.0), tol=1e-12, max_iter=30):
        x = np.zeros(self.ndof)
        iterations = 0
        for lam in load_steps:
            for _ in range(max_iter):
                dx = self.solve(self.jacobian(x, lam), -self.residual(x, lam))
                x += dx
                iterations += 1
                if np.max(np.abs(dx)) < tol:
                    break
            else:
                raise RuntimeError("rod equilibrium: Newton did not converge")
        return x, iterations

    def mass(self, x):
        self.set(x)
        rod = self.rod
        Q = rod.director_collection
        Jw = np.einsum("aik,abk,bjk->ijk", Q, rod.mass_second_moment_of_inertia, Q)[0, 0]
        rod.compute_internal_forces_and_torques(np.float64(0.0))   # (dilatation)
        return np.concatenate([rod.mass[1:], rod.mass[1:], (Jw / rod.dilatation)[1:]])

    def damping_matrix(self, c_section):
        """The Kelvin-Voigt damping of :func:`kelvin_voigt_damper` in these coordinates:
        1/2 (c/L0) / l_v (a_{v+1} - a_v)^2 per Voronoi node (element 0 clamped)."""
        n = self.n
        C = np.zeros((self.ndof, self.ndof))
        coef = c_section / REST_LENGTH / self.rod.rest_voronoi_lengths
        for v in range(n - 1):   # between elements v and v + 1
            idx = [2 * n + v - 1 if v >= 1 else None, 2 * n + v]
            for a, sa in zip(idx, (-1.0, 1.0)):
                for b, sb in zip(idx, (-1.0, 1.0)):
                    if a is not None and b is not None:
                        C[a, b] += coef[v] * sa * sb
        return C

    def tangential_fraction(self, x, V, mass):
        """Fraction of each mode's kinetic energy in the nodes' motion along the backbone."""
        self.set(x)
        n = self.n
        p = self.rod.position_collection
        t = np.diff(p, axis=1)
        t /= np.linalg.norm(t, axis=0)
        tn = np.empty((3, n + 1))
        tn[:, 1:-1] = t[:, 1:] + t[:, :-1]
        tn[:, -1] = t[:, -1]
        tn[:, 0] = t[:, 0]
        tn /= np.linalg.norm(tn, axis=0)
        vy, vz = V[:n], V[n:2 * n]
        m = mass[:n][:, None]
        tangential = (m * (vy * tn[1, 1:, None] + vz * tn[2, 1:, None]) ** 2).sum(axis=0)
        return tangential / np.einsum("ij,i,ij->j", V, mass, V)

    def curvature(self, x):
        """|kappa| at the Voronoi nodes and their rest arc length."""
        self.set(x)
        self.rod.compute_internal_forces_and_torques(np.float64(0.0))
        kappa = np.linalg.norm(self.rod.kappa[:2], axis=0)
        s = np.cumsum(self.rod.rest_lengths)[:-1]
        return s, kappa


N_MODES = 20   # the rod's lowest modes computed (the first axial mode is among them)


def rod_case(n_elements, EI, shear_modulus=SHEAR_MODULUS, c_section=DAMPING):
    """The rod's statics and linearized modes at n_elements."""
    t0 = time.perf_counter()
    model = PlanarRod(n_elements, EI, shear_modulus)
    x, iterations = model.equilibrium()
    model.set(x)
    pos = model.rod.position_collection.copy()
    K = model.stiffness(x)
    mass = model.mass(x)
    asym = float(np.max(np.abs(K - K.T)) / np.max(np.abs(K)))
    omega, V = model.modes(K, mass, N_MODES)
    omega_max = model.omega_max(K, mass)
    axial = model.tangential_fraction(x, V, mass) > 0.5
    C = model.damping_matrix(c_section)
    zeta = np.einsum("ij,ik,kj->j", V, C, V) / (2.0 * omega)
    mass_off = mass.copy()
    mass_off[2 * model.n:] *= ROTARY_INERTIA_OFF
    omega_off, V_off = model.modes(K, mass_off, N_MODES)
    axial_off = model.tangential_fraction(x, V_off, mass_off) > 0.5
    s, kappa = model.curvature(x)
    every = max(1, (n_elements - 1) // 100)
    result = dict(n_elements=int(n_elements), shear_modulus=float(shear_modulus),
                  newton_iterations=iterations, tip_y=float(pos[1, -1]),
                  tip_z=float(pos[2, -1]), asymmetry=asym,
                  omega_max=omega_max, dt_max=2.0 / omega_max,
                  s=s[::every].tolist(), kappa=kappa[::every].tolist(),
                  shape_yz=[[float(a), float(b)] for a, b in zip(pos[1, ::every], pos[2, ::every])],
                  static_time=time.perf_counter() - t0,
                  **_mode_summary(omega / (2 * math.pi), axial, zeta))
    off = _mode_summary(omega_off / (2 * math.pi), axial_off)
    result["no_rotary_inertia"] = off
    result["_state"] = (model, x, V, omega, axial)   # for the free-vibration check (not stored)
    return result


# ---- Kelvin-Voigt bending damping for PyElastica ------------------------------------------
_KV_KERNEL = None


def _kv_kernel():
    """The numba kernel of :func:`kelvin_voigt_damper` (compiled on first use, cached)."""
    global _KV_KERNEL
    if _KV_KERNEL is not None:
        return _KV_KERNEL
    from numba import njit

    @njit(cache=True)
    def kelvin_voigt_step(omega, directors, inertia, dilatation, tangents, coef, dt, n_fixed):
        # (A + dt C) w_new = A w_old on the free elements j = n_fixed..n-1 (world frame),
        # A_j = Q_j^T (J_j / e_j) Q_j, C block tridiagonal; block Thomas algorithm with
        # explicit 3x3 algebra (no allocation in the loops, no LAPACK calls)
        n = omega.shape[1]
        m = n - n_fixed
        D = np.zeros((m, 3, 3))
        U = np.zeros((m, 3, 3))
        b = np.zeros((m, 3))
        Dinv = np.zeros((m, 3, 3))
        for i in range(m):
            j = i + n_fixed
            e = dilatation[j]
            for a in range(3):
                for c in range(3):
                    s = 0.0
                    for p in range(3):
                        for q in range(3):
                            s += directors[p, a, j] * inertia[p, q, j] * directors[q, c, j]
                    D[i, a, c] = s / e
            for a in range(3):   # b = A w, w = Q^T omega
                s = 0.0
                for c in range(3):
                    w_c = 0.0
                    for p in range(3):
                        w_c += directors[p, c, j] * omega[p, j]
                    s += D[i, a, c] * w_c
                b[i, a] = s
        for v in range(n - 1):   # Voronoi node between elements v and v + 1
            t0 = tangents[0, v] + tangents[0, v + 1]
            t1 = tangents[1, v] + tangents[1, v + 1]
            t2 = tangents[2, v] + tangents[2, v + 1]
            norm = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            t0 /= norm
            t1 /= norm
            t2 /= norm
            k = dt * coef[v]
            for a in range(3):
                ta = t0 if a == 0 else (t1 if a == 1 else t2)
                for c in range(3):
                    tc = t0 if c == 0 else (t1 if c == 1 else t2)
                    kp = k * ((1.0 if a == c else 0.0) - ta * tc)
                    if v >= n_fixed:
                        D[v - n_fixed, a, c] += kp
                        U[v - n_fixed, a, c] = -kp
                    if v + 1 >= n_fixed:
                        D[v + 1 - n_fixed, a, c] += kp
        for i in range(m):
            if i > 0:   # D_i -= U_{i-1}^T D_{i-1}^-1 U_{i-1}, b_i -= U_{i-1}^T D_{i-1}^-1 b_{i-1}
                for a in range(3):
                    for c in range(3):
                        s = 0.0
                        for p in range(3):
                            for q in range(3):
                                s += U[i - 1, p, a] * Dinv[i - 1, p, q] * U[i - 1, q, c]
                        D[i, a, c] -= s
                for a in range(3):
                    s = 0.0
                    for p in range(3):
                        for q in range(3):
                            s += U[i - 1, p, a] * Dinv[i - 1, p, q] * b[i - 1, q]
                    b[i, a] -= s
            d = D[i]
            c00 = d[1, 1] * d[2, 2] - d[1, 2] * d[2, 1]
            c01 = d[1, 2] * d[2, 0] - d[1, 0] * d[2, 2]
            c02 = d[1, 0] * d[2, 1] - d[1, 1] * d[2, 0]
            det = d[0, 0] * c00 + d[0, 1] * c01 + d[0, 2] * c02
            Dinv[i, 0, 0] = c00 / det
            Dinv[i, 1, 0] = c01 / det
            Dinv[i, 2, 0] = c02 / det
            Dinv[i, 0, 1] = (d[0, 2] * d[2, 1] - d[0, 1] * d[2, 2]) / det
            Dinv[i, 1, 1] = (d[0, 0] * d[2, 2] - d[0, 2] * d[2, 0]) / det
            Dinv[i, 2, 1] = (d[0, 1] * d[2, 0] - d[0, 0] * d[2, 1]) / det
            Dinv[i, 0, 2] = (d[0, 1] * d[1, 2] - d[0, 2] * d[1, 1]) / det
            Dinv[i, 1, 2] = (d[0, 2] * d[1, 0] - d[0, 0] * d[1, 2]) / det
            Dinv[i, 2, 2] = (d[0, 0] * d[1, 1] - d[0, 1] * d[1, 0]) / det
        x = np.zeros((m, 3))
        r = np.zeros(3)
        for i in range(m - 1, -1, -1):
            for a in range(3):
                s = b[i, a]
                if i < m - 1:
                    for c in range(3):
                        s -= U[i, a, c] * x[i + 1, c]
                r[a] = s
            for a in range(3):
                x[i, a] = Dinv[i, a, 0] * r[0] + Dinv[i, a, 1] * r[1] + Dinv[i, a, 2] * r[2]
        for i in range(m):   # back to the material frame: omega = Q w
            j = i + n_fixed
            for p in range(3):
                omega[p, j] = (directors[p, 0, j] * x[i, 0] + directors[p, 1, j] * x[i, 1]
                               + directors[p, 2, j] * x[i, 2])

    _KV_KERNEL = kelvin_voigt_step
    return kelvin_voigt_step


def kelvin_voigt_damper():
    """A PyElastica damper class: Kelvin-Voigt damping of the bending curvature rate.

        simulator.dampen(rod).using(KV, time_step=dt, damping_per_length=c / L0,
                                    fixed_elements=1)

    Dissipation 1/2 (c/L0) |kappadot_bend|^2 per unit rest length (N m^2 s), discretized at
    the Voronoi nodes as 1/2 (c/L0) / l_v |P_v (w_{v+1} - w_v)|^2 (w: angular velocities
    in the world frame, P_v = I - t t^T: bending only, no twist). Applied after every step as
    a backward-Euler step on the angular velocities, (A + dt C) w_new = A w_old with A the
    elements' world-frame rotary inertia and C the damping matrix (block tridiagonal), so it
    is stable at any time step; the first fixed_elements elements (the clamp) stay at rest.
    """
    ea = _elastica()

    class KelvinVoigtBendingDamper(ea.DamperBase):
        def __init__(self, time_step, damping_per_length, fixed_elements=1, **kwargs):
            super().__init__(**kwargs)
            rod = self._system
            self.dt = float(time_step)
            self.n_fixed = int(fixed_elements)
            self.coef = np.ascontiguousarray(damping_per_length / rod.rest_voronoi_lengths)
            self.kernel = _kv_kernel()

        def dampen_rates(self, system, time):
            self.kernel(system.omega_collection, system.director_collection,
                        system.mass_second_moment_of_inertia, system.dilatation,
                        system.tangents, self.coef, self.dt, self.n_fixed)

    return KelvinVoigtBendingDamper


def rod_stable_step(n_elements, EI, shear_modulus=TRANSIENT_SHEAR_MODULUS):
    """2 / omega_max of the rod's planar linearization (straight, at rest): PositionVerlet's
    stability limit (the out-of-plane and twist modes are no faster for G <= E)."""
    model = PlanarRod(n_elements, EI, shear_modulus)
    x = np.zeros(model.ndof)
    return 2.0 / model.omega_max(-model.jacobian(x, gravity_scale=0.0), model.mass(x))


def _time_step(dt_max, safety=0.8):
    """The largest step <= safety * dt_max that divides the 1 ms output step."""
    return SAMPLE / math.ceil(SAMPLE / (safety * dt_max))


def rod_simulation(n_elements, EI, dt, c_section=DAMPING, state=None,
                   shear_modulus=SHEAR_MODULUS):
    """A PyElastica simulator: the clamped rod, gravity, Kelvin-Voigt damping (c > 0).
    state: optional (positions, directors) to start from (default: straight)."""
    ea = _elastica()

    class Simulator(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
        pass

    sim = Simulator()
    rod = make_rod(n_elements, EI, shear_modulus)
    if state is not None:
        rod.position_collection[...] = state[0]
        rod.director_collection[...] = state[1]
    sim.append(rod)
    sim.constrain(rod).using(ea.OneEndFixedBC, constrained_position_idx=(0,),
                             constrained_director_idx=(0,))
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array(GRAVITY))
    if c_section > 0:
        sim.dampen(rod).using(kelvin_voigt_damper(), time_step=dt,
                              damping_per_length=c_section / REST_LENGTH, fixed_elements=1)
    sim.finalize()
    return sim, rod


def run_rod(sim, rod, duration, dt):
    """Step with PositionVerlet; the tip every 1 ms; returns (t, tip (K, 3), wall time)."""
    ea = _elastica()
    stepper = ea.PositionVerlet()
    per_sample = int(round(SAMPLE / dt))
    n_samples = int(round(duration / SAMPLE))
    tips = [rod.position_collection[:, -1].copy()]
    t = np.float64(0.0)
    dt = np.float64(dt)
    t0 = time.perf_counter()
    for _ in range(n_samples):
        for _ in range(per_sample):
            t = stepper.step(sim, t, dt)
        tips.append(rod.position_collection[:, -1].copy())
    wall = time.perf_counter() - t0
    tips = np.array(tips)
    if not np.all(np.isfinite(tips)):
        raise FloatingPointError("PyElastica run diverged (time step too large?)")
    return np.arange(n_samples + 1) * SAMPLE, tips, wall


def _warm_up():
    """Compile PyElastica's and the damper's numba kernels before anything is timed."""
    sim, rod = rod_simulation(10, 1.0, 1e-5)
    run_rod(sim, rod, SAMPLE, 1e-5)


def rod_transient(n_elements, EI, duration, dt, c_section=DAMPING,
                  shear_modulus=TRANSIENT_SHEAR_MODULUS):
    """The release from straight (PositionVerlet, Kelvin-Voigt damping): tip every 1 ms."""
    sim, rod = rod_simulation(n_elements, EI, dt, c_section, shear_modulus=shear_modulus)
    t, tips, wall = run_rod(sim, rod, duration, dt)
    return dict(n_elements=int(n_elements), dt=float(dt), shear_modulus=float(shear_modulus),
                t=t.tolist(),
                tip_y=tips[:, 1].tolist(), tip_z=tips[:, 2].tolist(), wall_time=wall,
                wall_per_second=wall / duration)


def rod_free_vibration(n_elements, EI, duration, amplitude=2e-4,
                       shear_modulus=TRANSIENT_SHEAR_MODULUS):
    """Check of the linearization: an undamped small free vibration of the rod about its
    equilibrium, started from the equilibrium plus the first two bending mode shapes (each
    displacing the tip by `amplitude`), and a least-squares fit of tip y(t) with two
    sinusoids of free frequencies (started at the linearized ones)."""
    from scipy.optimize import least_squares
    case = rod_case(n_elements, EI, shear_modulus)
    model, x, V, omega, axial = case["_state"]
    bend = np.flatnonzero(~axial)[:2]
    n = model.n
    x0 = x.copy()
    for j in bend:
        x0 += amplitude * V[:, j] / abs(V[n - 1, j])
    model.set(x0)
    state = (model.rod.position_collection.copy(), model.rod.director_collection.copy())
    dt = _time_step(case["dt_max"])
    sim, rod = rod_simulation(n, EI, dt, c_section=0.0, state=state,
                              shear_modulus=shear_modulus)
    t, tips, wall = run_rod(sim, rod, duration, dt)
    y = tips[:, 1] - case["tip_y"]
    y = y / np.sqrt(np.mean(y ** 2))   # unit scale (least_squares' tolerances are absolute)

    def model_y(p):
        f1, f2 = p[:2]
        basis = np.stack([np.cos(2 * np.pi * f1 * t), np.sin(2 * np.pi * f1 * t),
                          np.cos(2 * np.pi * f2 * t), np.sin(2 * np.pi * f2 * t),
                          np.ones_like(t)], axis=1)
        coef = np.linalg.lstsq(basis, y, rcond=None)[0]
        return basis @ coef - y

    f_lin = np.array([omega[j] / (2 * math.pi) for j in bend])
    fit = least_squares(model_y, f_lin, x_scale=f_lin, xtol=1e-13, ftol=1e-15, gtol=1e-15)
    rms = float(np.sqrt(np.mean(fit.fun ** 2)))
    return dict(n_elements=int(n), shear_modulus=float(shear_modulus), duration=duration,
                dt=float(dt), f_fit=[float(f) for f in fit.x], f_linearized=f_lin.tolist(),
                relative_difference=[float(a / b - 1) for a, b in zip(fit.x, f_lin)],
                residual_rms_relative=rms, wall_time=wall)


# ==== the comparison =======================================================================
def _extrapolate(coarse, fine):
    """First-order Richardson: the rod's error is proportional to its element length."""
    return 2.0 * np.asarray(fine, float) - np.asarray(coarse, float)


def _rod_limit(rods):
    """The extrapolated rod from the two finest resolutions (and from the next pair)."""
    ns = sorted(rods)
    a, b = rods[ns[-2]], rods[ns[-1]]
    limit = dict(from_elements=[ns[-2], ns[-1]],
                 tip_y=float(_extrapolate(a["tip_y"], b["tip_y"])),
                 tip_z=float(_extrapolate(a["tip_z"], b["tip_z"])),
                 f_bend=_extrapolate(a["f_bend"], b["f_bend"]).tolist(),
                 f_axial=float(_extrapolate(a["f_axial"], b["f_axial"])),
                 zeta_bend=_extrapolate(a["zeta_bend"], b["zeta_bend"]).tolist(),
                 no_rotary_inertia=dict(
                     f_bend=_extrapolate(a["no_rotary_inertia"]["f_bend"],
                                         b["no_rotary_inertia"]["f_bend"]).tolist(),
                     f_axial=float(_extrapolate(a["no_rotary_inertia"]["f_axial"],
                                                b["no_rotary_inertia"]["f_axial"]))))
    # the curvature profile: both resolutions interpolated onto the coarse one's nodes
    s = np.asarray(a["s"])
    kb = np.interp(s, b["s"], b["kappa"])
    limit["s"] = s.tolist()
    limit["kappa"] = _extrapolate(a["kappa"], kb).tolist()
    if len(ns) >= 3:   # the previous pair, to show how far the extrapolation moved
        c = rods[ns[-3]]
        limit["previous_pair"] = dict(
            from_elements=[ns[-3], ns[-2]],
            tip_y=float(_extrapolate(c["tip_y"], a["tip_y"])),
            f_bend=_extrapolate(c["f_bend"], a["f_bend"]).tolist(),
            f_axial=float(_extrapolate(c["f_axial"], a["f_axial"])))
    return limit


def _arc_mean_error(cc, s, kappa):
    """Max over the arcs of |ccdyn's arc curvature - the rod's mean curvature over the arc|,
    relative to the rod's largest curvature (at the clamp; near the tip both vanish)."""
    s = np.asarray(s)
    kappa = np.asarray(kappa)
    edges = cc["arc_edges"]
    worst = 0.0
    for j, k_arc in enumerate(cc["kappa"]):
        grid = np.linspace(edges[j], edges[j + 1], 201)
        mean = np.trapezoid(np.interp(grid, s, kappa), grid) / (edges[j + 1] - edges[j])
        worst = max(worst, abs(k_arc - mean))
    return worst / np.max(kappa)


def _transient_error(cc_tr, rod_t, rod_y):
    t = np.asarray(cc_tr["t"])
    y = np.asarray(cc_tr["tip_y"])
    ref = np.interp(t, rod_t, rod_y)
    return dict(max_abs=float(np.max(np.abs(y - ref))),
                rms=float(np.sqrt(np.mean((y - ref) ** 2))))


def compare_variant(name, cfg, log=print, with_rod=True):
    EI = VARIANTS[name]["EI"]
    out = dict(label=VARIANTS[name]["label"], EI=EI, K_section=EI * REST_LENGTH,
               damping_section=DAMPING, damping_per_length=DAMPING / REST_LENGTH)
    out["elastica_bvp"] = elastica_sag(EI)
    out["euler_bernoulli"] = euler_bernoulli(EI)
    duration = cfg["duration"]
    transient_arcs = cfg.get("transient_arcs", cfg["arcs"])
    out["ccdyn"] = {}
    for k in cfg["arcs"]:
        cc = ccdyn_case(k, name, duration if k in transient_arcs else None)
        out["ccdyn"][str(k)] = cc
        log(f"  [{name}] ccdyn k={k}: tip y {cc['tip_y'] * 1e3:.3f} mm, f_bend "
            f"{cc['f_bend'][0]:.4f} {cc['f_bend'][1]:.3f} Hz, f_axial {cc['f_axial']:.2f} Hz"
            + "".join(f", {name} transient {tr['wall_time']:.2f} s"
                      for name, tr in cc.get("transients", {}).items()))
    if not with_rod:
        return out
    rods = {}
    for n in cfg["rod_elements"]:
        rods[n] = rod_case(n, EI)
        r = rods[n]
        log(f"  [{name}] rod n={n}: tip y {r['tip_y'] * 1e3:.3f} mm, f_bend "
            f"{r['f_bend'][0]:.4f} {r['f_bend'][1]:.3f} Hz, f_axial {r['f_axial']:.2f} Hz "
            f"({r['static_time']:.1f} s)")
    if cfg.get("free_vibration") and name == "paper":
        n_fv, dur_fv = cfg["free_vibration"]
        fv = rod_free_vibration(n_fv, EI, dur_fv)
        out["free_vibration_check"] = fv
        log(f"  [{name}] rod n={n_fv} free vibration: f fit {fv['f_fit']} vs linearized "
            f"{fv['f_linearized']} ({fv['wall_time']:.1f} s)")
    # the transients' rod (G = E): its statics and frequencies at the finest transient
    # resolution, to show what G = E instead of 100 E changes
    n_g = max(cfg["transient_elements"])
    rod_g = rod_case(n_g, EI, TRANSIENT_SHEAR_MODULUS)
    rod_g.pop("_state")
    ref_g = rods[n_g]
    out["rod_G_E"] = dict(n_elements=n_g, shear_modulus=TRANSIENT_SHEAR_MODULUS,
                          tip_y=rod_g["tip_y"], f_bend=rod_g["f_bend"], f_axial=rod_g["f_axial"],
                          relative_to_G_100E=dict(
                              tip_y=rod_g["tip_y"] / ref_g["tip_y"] - 1,
                              f_bend=[a / b - 1 for a, b in zip(rod_g["f_bend"], ref_g["f_bend"])],
                              f_axial=rod_g["f_axial"] / ref_g["f_axial"] - 1))
    transients = {}
    for n in cfg["transient_elements"]:
        dt = _time_step(rod_stable_step(n, EI))
        transients[n] = {}
        for dname, c in TRANSIENT_DAMPING.items():
            transients[n][dname] = tr = rod_transient(n, EI, duration, dt, c)
            log(f"  [{name}] rod n={n} {dname} transient (c = {c}): dt {dt:.3g} s, "
                f"{tr['wall_time']:.1f} s wall")
    for n, r in rods.items():
        r.pop("_state")
    out["rod"] = {str(n): r for n, r in rods.items()}
    out["rod_transients"] = {str(n): tr for n, tr in transients.items()}
    limit = _rod_limit(rods)
    tn = sorted(transients)
    limit["transients"] = {}
    for dname in TRANSIENT_DAMPING:
        if len(tn) >= 2:
            y = _extrapolate(transients[tn[-2]][dname]["tip_y"],
                             transients[tn[-1]][dname]["tip_y"]).tolist()
        else:
            y = transients[tn[-1]][dname]["tip_y"]
        limit["transients"][dname] = dict(from_elements=tn[-2:], t=transients[tn[-1]][dname]["t"],
                                          tip_y=y)
    out["rod_limit"] = limit
    for k, cc in out["ccdyn"].items():
        cc["errors"] = dict(
            sag=cc["tip_y"] / limit["tip_y"] - 1.0,
            f1=cc["f_bend"][0] / limit["f_bend"][0] - 1.0,
            f2=cc["f_bend"][1] / limit["f_bend"][1] - 1.0,
            f_axial=cc["f_axial"] / limit["f_axial"] - 1.0,
            f2_vs_no_rotary_inertia=(cc["f_bend"][1]
                                     / limit["no_rotary_inertia"]["f_bend"][1] - 1.0),
            arc_mean_curvature=_arc_mean_error(cc, limit["s"], limit["kappa"]))
        for dname, tr in cc.get("transients", {}).items():
            ref = limit["transients"][dname]
            cc["errors"]["transient_" + dname] = _transient_error(tr, ref["t"], ref["tip_y"])
    return out


def _pct(x):
    return f"{100 * x:+.2f}%"


def _walls(transients):
    if not transients:
        return "-"
    return " / ".join(f"{transients[d]['wall_per_second']:.2f}" if d in transients else "-"
                      for d in TRANSIENT_DAMPING)


def markdown_table(var):
    """The comparison table of one variant (markdown). Errors are against the converged rod
    ("rod, n -> inf"); transients: the max |y_tip(t) - y_tip,rod(t)| over the run."""
    lim = var["rod_limit"]
    names = " / ".join(TRANSIENT_DAMPING)
    lines = [
        "| model | tip sag (mm) | sag err | f1 bend (Hz) | err | f2 bend (Hz) | err | "
        f"f1 axial (Hz) | err | arc-mean kappa err | transient max dy_tip (mm), {names} | "
        f"wall s per simulated s, {names} |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n, r in var["rod"].items():
        lines.append(
            f"| rod, {n} elements | {-1e3 * r['tip_y']:.2f} | {_pct(r['tip_y'] / lim['tip_y'] - 1)} "
            f"| {r['f_bend'][0]:.4f} | {_pct(r['f_bend'][0] / lim['f_bend'][0] - 1)} "
            f"| {r['f_bend'][1]:.3f} | {_pct(r['f_bend'][1] / lim['f_bend'][1] - 1)} "
            f"| {r['f_axial']:.2f} | {_pct(r['f_axial'] / lim['f_axial'] - 1)} | - | - "
            f"| {_walls(var.get('rod_transients', {}).get(n))} |")
    g = var.get("rod_G_E")
    if g:
        rel = g["relative_to_G_100E"]
        lines.append(
            f"| rod, {g['n_elements']} elements, G = E (the transients' rod) | "
            f"{-1e3 * g['tip_y']:.2f} | {_pct(g['tip_y'] / lim['tip_y'] - 1)} | "
            f"{g['f_bend'][0]:.4f} | {_pct(g['f_bend'][0] / lim['f_bend'][0] - 1)} | "
            f"{g['f_bend'][1]:.3f} | {_pct(g['f_bend'][1] / lim['f_bend'][1] - 1)} | "
            f"{g['f_axial']:.2f} | {_pct(g['f_axial'] / lim['f_axial'] - 1)} | - | - | "
            f"(vs G = 100 E: sag {_pct(rel['tip_y'])}, f2 {_pct(rel['f_bend'][1])}) |")
    fe = lim["from_elements"]
    lines.append(f"| **rod, n -> inf** (from {fe[0]}, {fe[1]}) | **{-1e3 * lim['tip_y']:.2f}** | "
                 f"ref | **{lim['f_bend'][0]:.4f}** | ref | **{lim['f_bend'][1]:.3f}** | ref | "
                 f"**{lim['f_axial']:.2f}** | ref | ref | ref | - |")
    nr = lim["no_rotary_inertia"]
    lines.append(f"| rod, n -> inf, without rotary inertia | (same) | | {nr['f_bend'][0]:.4f} | "
                 f"{_pct(nr['f_bend'][0] / lim['f_bend'][0] - 1)} | {nr['f_bend'][1]:.3f} | "
                 f"{_pct(nr['f_bend'][1] / lim['f_bend'][1] - 1)} | {nr['f_axial']:.2f} | "
                 f"{_pct(nr['f_axial'] / lim['f_axial'] - 1)} | | | |")
    bvp, eb = var["elastica_bvp"], var["euler_bernoulli"]
    lines.append(f"| elastica BVP (inextensible) ; Euler-Bernoulli beam and bar without gravity | "
                 f"{-1e3 * bvp['tip_y']:.2f} | {_pct(bvp['tip_y'] / lim['tip_y'] - 1)} | "
                 f"{eb['f_bend'][0]:.4f} | {_pct(eb['f_bend'][0] / lim['f_bend'][0] - 1)} | "
                 f"{eb['f_bend'][1]:.3f} | {_pct(eb['f_bend'][1] / lim['f_bend'][1] - 1)} | "
                 f"{eb['f_axial']:.2f} | {_pct(eb['f_axial'] / lim['f_axial'] - 1)} | | | |")
    for k, cc in var["ccdyn"].items():
        e = cc["errors"]
        trs = cc.get("transients", {})
        dy = " / ".join(f"{1e3 * e['transient_' + d]['max_abs']:.2f}" if d in trs else "-"
                        for d in TRANSIENT_DAMPING) if trs else "-"
        lines.append(
            f"| ccdyn, k = {k} ({cc['n_segments']} arcs) | {-1e3 * cc['tip_y']:.2f} | "
            f"{_pct(e['sag'])} | {cc['f_bend'][0]:.4f} | {_pct(e['f1'])} | "
            f"{cc['f_bend'][1]:.3f} | {_pct(e['f2'])} | {cc['f_axial']:.2f} | "
            f"{_pct(e['f_axial'])} | {100 * e['arc_mean_curvature']:.2f}% | {dy} | "
            f"{_walls(trs)} |")
    return "\n".join(lines)


def damping_table(var):
    """Modal damping ratios of the first two bending modes for each transient's c."""
    lim = var["rod_limit"]
    head = " | ".join(f"zeta 1, 2 ({d}: c = {c})" for d, c in TRANSIENT_DAMPING.items())
    rows = [f"| model | {head} |", "|---|" + "---|" * len(TRANSIENT_DAMPING)]

    def cells(z):
        return " | ".join(f"{z[0] * c / DAMPING:.4f}, {z[1] * c / DAMPING:.3f}"
                          for c in TRANSIENT_DAMPING.values())
    rows.append(f"| rod, n -> inf | {cells(lim['zeta_bend'])} |")
    for k, cc in var["ccdyn"].items():
        rows.append(f"| ccdyn, k = {k} | {cells(cc['zeta_bend'])} |")
    return "\n".join(rows)


def done_when(var):
    """The accuracy asked of k = 4 arcs per section, against the converged rod."""
    cc = var["ccdyn"].get(str(DONE_WHEN["arcs"]))
    if cc is None:
        return None
    e = cc["errors"]
    checks = dict(sag=(e["sag"], DONE_WHEN["sag"]), f1=(e["f1"], DONE_WHEN["f1"]),
                  f2=(e["f2"], DONE_WHEN["f2"]))
    return {key: dict(error=float(err), limit=lim, passed=bool(abs(err) <= lim))
            for key, (err, lim) in checks.items()}


COLORS = {"1": "tab:red", "2": "tab:purple", "4": "tab:orange", "8": "tab:green"}


def figure(results, path):
    """Sag profile, curvature profile and the two release transients: ccdyn k = 1, 4, 8 vs
    the rod (paper stiffness)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    var = results["variants"]["paper"]
    lim = var["rod_limit"]
    finest = var["rod"][str(max(int(n) for n in var["rod"]))]
    arcs = [str(k) for k in FIGURE_ARCS if str(k) in var["ccdyn"]]
    fig, axes = plt.subplots(2, 2, figsize=(12, 8), layout="constrained")
    rod_style = dict(color="k", lw=3, alpha=0.35)
    ax = axes[0, 0]
    yz = np.array(finest["shape_yz"])
    ax.plot(yz[:, 1], 1e3 * yz[:, 0], **rod_style, label=f"rod, {finest['n_elements']} elements")
    ax.plot([lim["tip_z"]], [1e3 * lim["tip_y"]], "k*", ms=10, label="rod tip, n -> inf")
    for k in arcs:
        cc = var["ccdyn"][k]
        p = np.array(cc["shape_yz"])
        ax.plot(p[:, 1], 1e3 * p[:, 0], color=COLORS[k], lw=1.2, label=f"ccdyn, k = {k}")
        ax.plot([cc["tip_z"]], [1e3 * cc["tip_y"]], "o", color=COLORS[k], ms=4)
    inset = ax.inset_axes([0.08, 0.1, 0.35, 0.4])
    for k in arcs:
        cc = var["ccdyn"][k]
        inset.plot([cc["tip_z"]], [1e3 * cc["tip_y"]], "o", color=COLORS[k])
    inset.plot([lim["tip_z"]], [1e3 * lim["tip_y"]], "k*", ms=10)
    inset.set_title("tip", fontsize=8)
    inset.tick_params(labelsize=7)
    inset.grid(alpha=0.3)
    ax.set_xlabel("z (m)")
    ax.set_ylabel("y (mm)")
    ax.set_title("static sag under gravity")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax = axes[0, 1]
    ax.plot(lim["s"], lim["kappa"], **rod_style, label="rod, n -> inf")
    for k in arcs:
        cc = var["ccdyn"][k]
        ax.stairs(cc["kappa"], cc["arc_edges"], color=COLORS[k], lw=1.2, label=f"ccdyn, k = {k}")
    ax.set_xlabel("arc length s (m)")
    ax.set_ylabel("curvature (1/m)")
    ax.set_title("curvature profile at equilibrium")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    for ax, (dname, c) in zip(axes[1], TRANSIENT_DAMPING.items()):
        ref = lim["transients"][dname]
        ax.plot(ref["t"], 1e3 * np.asarray(ref["tip_y"]), **rod_style, label="rod, n -> inf")
        for k in arcs:
            tr = var["ccdyn"][k].get("transients", {}).get(dname)
            if tr:
                ax.plot(tr["t"], 1e3 * np.asarray(tr["tip_y"]), color=COLORS[k], lw=1.0,
                        label=f"ccdyn, k = {k}")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("tip y (mm)")
        ax.set_title(f"release from straight, Kelvin-Voigt c = {c} N m$^3$ s per section",
                     fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("ccdyn (k arcs per section) vs a PyElastica Cosserat rod, the paper's robot, "
                 + var["label"], fontsize=10)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _thin(obj):
    """Every STORED_EVERY-th sample of the transients (t, tip_y); tip_z dropped."""
    if isinstance(obj, dict):
        if isinstance(obj.get("t"), list) and isinstance(obj.get("tip_y"), list):
            obj = dict(obj)
            obj.pop("tip_z", None)
            obj["t"] = obj["t"][::STORED_EVERY]
            obj["tip_y"] = obj["tip_y"][::STORED_EVERY]
            return obj
        return {k: _thin(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_thin(v) for v in obj]
    return obj


def _dumps(results):
    """JSON with every list of numbers on one line."""
    import re
    text = json.dumps(results, indent=1)
    return re.sub(r"\[\s*([-+0-9.eE]+(?:,\s*[-+0-9.eE]+)*)\s*\]",
                  lambda m: "[" + ", ".join(p.strip() for p in m.group(1).split(",")) + "]",
                  text)


def _round(obj, digits=10):
    if isinstance(obj, float):
        return float(f"{obj:.{digits}g}")
    if isinstance(obj, dict):
        return {k: _round(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_round(v, digits) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return _round(obj.item(), digits)
    return obj


def run(quick=False, out="out/cosserat", log=print, with_rod=True, command=None):
    """The comparison; writes DIR/cosserat_results.json and DIR/figures/cosserat.png."""
    cfg = QUICK if quick else FULL
    load_before = os.getloadavg() if hasattr(os, "getloadavg") else None
    t_start = time.perf_counter()
    if with_rod:
        _elastica()
        t0 = time.perf_counter()
        _warm_up()
        log(f"PyElastica {pyelastica_version()}: kernels compiled in "
            f"{time.perf_counter() - t0:.1f} s")
    results = dict(
        meta=dict(command=command or ("python -m ccdyn_studies.cosserat" + (" --quick" if quick else "")
                                      + (f" --out {out}" if out is not None else "")),
                  quick=bool(quick), pyelastica=pyelastica_version(),
                  numpy=np.__version__, python=platform.python_version(),
                  machine=platform.machine(), cpus=os.cpu_count(),
                  load_average_before=load_before,
                  date=time.strftime("%Y-%m-%d %H:%M:%S")),
        parameters=dict(radius=RADIUS, rest_length=REST_LENGTH, youngs_modulus=YOUNGS_MODULUS,
                        bending_stiffness=BENDING_STIFFNESS, mass=MASS, damping=DAMPING,
                        gravity=list(GRAVITY), n_sections=N_SECTIONS, density=DENSITY,
                        axial_stiffness=AXIAL_STIFFNESS, shear_modulus=SHEAR_MODULUS,
                        rotary_inertia_off_factor=ROTARY_INERTIA_OFF,
                        config={k: list(v) if isinstance(v, tuple) else v
                                for k, v in cfg.items()}),
        variants={})
    for name in cfg["variants"]:
        log(f"variant {name}: {VARIANTS[name]['label']}")
        results["variants"][name] = compare_variant(name, cfg, log, with_rod)
    results["meta"]["load_average_after"] = (os.getloadavg() if hasattr(os, "getloadavg")
                                             else None)
    results["meta"]["total_wall_time"] = time.perf_counter() - t_start
    if with_rod:
        for name, var in results["variants"].items():
            var["table"] = markdown_table(var)
            var["damping_table"] = damping_table(var)
            var["done_when"] = done_when(var)
    results = _round(_thin(results))
    results["meta"]["stored_every"] = f"transients: every {STORED_EVERY} ms (errors: every 1 ms)"
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "cosserat_results.json").write_text(_dumps(results) + "\n")
        if with_rod:
            figure(results, out / "figures" / "cosserat.png")
    return results


RESULTS = Path(__file__).resolve().parents[1] / "cosserat_results.json"
SPEED_ELEMENTS = (50, 100, 200)


def speed_table(arcs=ARCS, elements=SPEED_ELEMENTS, dampings=tuple(TRANSIENT_DAMPING), repeat=3,
                file=None):
    """ccdyn on its defaults beside PyElastica rods, on the release of this comparison (the
    paper's robot straight and horizontal, at rest, under gravity, 1 s), in one run.

    Rows: ccdyn with k arcs per section (`ccdyn_robot`, simulate's defaults, wall time the
    median of `repeat` runs) and, where PyElastica is installed, the rod of 50, 100 and 200
    elements (PositionVerlet at 0.8 of its stable step, one run after the numba warm-up).
    Each with its steps, wall time, times real time, and the largest distance of the tip's y
    from the converged rod's (the extrapolation from 100 and 200 elements stored in
    docs/cosserat_results.json) at every 5 ms. Returns the rows."""
    file = sys.stdout if file is None else file
    limit = json.loads(RESULTS.read_text())["variants"]["paper"]["rod_limit"]["transients"]
    try:
        _elastica()
        have_rod = True
    except ImportError:
        have_rod = False
    EI = VARIANTS["paper"]["EI"]
    print("| model | c | steps | wall (s) | x real time | tip y vs converged rod (mm) |",
          file=file)
    print("|---|---:|---:|---:|---:|---:|", file=file)
    rows = []

    def emit(row):
        rows.append(row)
        print(f"| {row['model']} | {row['damping']:g} | {row['steps']} | {row['wall']:.3f} | "
              f"{row['real_time']:.2f} | {row['tip_error_mm']:.3f} |", file=file, flush=True)

    if have_rod:
        _warm_up()
    for name in dampings:
        c = TRANSIENT_DAMPING[name]
        t_ref = np.asarray(limit[name]["t"], dtype=float)
        y_ref = np.asarray(limit[name]["tip_y"], dtype=float)
        duration = float(t_ref[-1])
        for k in arcs:
            robot = ccdyn_robot(k, "paper", damping=c)
            u0 = np.zeros(robot.n_dof)
            u0[2::3] = robot.rest_lengths()
            robot.simulate(u0, None, 2 * SAMPLE, progress=False)   # warm-up (build, load)
            walls = []
            for _ in range(max(int(repeat), 1)):
                t0 = time.perf_counter()
                traj = robot.simulate(u0, None, duration, t_eval=t_ref, progress=False)
                walls.append(time.perf_counter() - t0)
            wall = float(np.median(walls))
            tip = robot.tip_position(traj.q)[:, 1]
            emit(dict(model=f"ccdyn, {k} arc{'s' if k > 1 else ''} per section", damping=c,
                      steps=int(traj.n_steps), wall=wall, real_time=duration / wall,
                      tip_error_mm=float(np.max(np.abs(tip - y_ref))) * 1e3))
        if not have_rod:
            continue
        for n in elements:
            dt = _time_step(rod_stable_step(n, EI))
            rod = rod_transient(n, EI, duration, dt, c_section=c)
            tip = np.asarray(rod["tip_y"])[::STORED_EVERY]
            emit(dict(model=f"PyElastica rod, {n} elements", damping=c,
                      steps=int(round(duration / dt)), wall=rod["wall_time"],
                      real_time=duration / rod["wall_time"],
                      tip_error_mm=float(np.max(np.abs(tip - y_ref))) * 1e3))
    if not have_rod:
        print("\n(PyElastica is not installed: the rod rows need the cosserat extra, "
              "pip install -e '.[cosserat]')", file=file)
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="python -m ccdyn_studies.cosserat",
        description="ccdyn (k arcs per section) vs a PyElastica Cosserat rod, paper's robot")
    parser.add_argument("--quick", action="store_true",
                        help="short version for CI: coarse rod (50, 100 elements), k = 1, 2 "
                             "(and k = 4 statics), 0.1 s transient, paper stiffness only")
    parser.add_argument("--out", default="out/cosserat",
                        help="writes OUT/cosserat_results.json and OUT/figures/cosserat.png "
                             "(default out/cosserat; the README's are from --out docs)")
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else list(argv)
    results = run(quick=args.quick, out=args.out,
                  command=" ".join(["python -m ccdyn_studies.cosserat"] + argv))
    for name, var in results["variants"].items():
        print(f"\n### {var['label']}\n")
        print(var["table"])
        print("\nModal damping ratios of the first two bending modes, Kelvin-Voigt damping "
              "(c in N m^3 s per section; projected on the undamped modes):\n")
        print(var["damping_table"])
        dw = var.get("done_when")
        if dw:
            print("\nk = 4 arcs per section: " + ", ".join(
                f"{key} {_pct(v['error'])} (limit {100 * v['limit']:.0f}%: "
                f"{'pass' if v['passed'] else 'FAIL'})" for key, v in dw.items()))
    fv = results["variants"]["paper"].get("free_vibration_check")
    if fv:
        print(f"\nLinearization check (rod, {fv['n_elements']} elements, {fv['duration']} s "
              f"undamped free vibration, fitted): f1, f2 differ from the linearized ones by "
              f"{fv['relative_difference'][0]:+.2e}, {fv['relative_difference'][1]:+.2e}")
    meta = results["meta"]
    print(f"\ntotal {meta['total_wall_time']:.0f} s; load average before "
          f"{meta['load_average_before']}, after {meta['load_average_after']} "
          f"({meta['cpus']} CPUs); wrote {Path(args.out) / 'cosserat_results.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
