"""The baseline for the benchmark: constant-curvature dynamics the way a competent user would
write it in NumPy *without* the symbolic derivation (for benchmarks and cross-checks only).

What it is
----------
A Newton-Euler (RNEA-style) recursion in the segments' local frames, with the slice integrals
of docs/model.md evaluated by 16-point Gauss-Legendre quadrature over x in [0, 1]. Everything is
hand-derived from docs/model.md's kinematics; nothing comes from ``ccdyn_kernels`` or
``ccdyn_derive``:

* Slice positions. In the base frame of segment i, and in the cylindrical basis
  (e_rho, e_phi, e_z) that is rotated by phi_i about z_i, the slice at x is
  p(x) = (rho, 0, z) with rho = r (1 - cos(theta x)) and z = r sin(theta x)
  (1 - cos is evaluated as 2 sin^2(theta x / 2), so nothing cancels near straight).
  The slice Jacobian w.r.t. the segment's own (theta, r, phi) has the columns
  (r x sin, 0, r x cos), (1 - cos, 0, sin) and (0, rho, 0), and the relative velocity and
  acceleration follow from the textbook cylindrical formulas
  v = (rho', rho phi', z'), a = (rho'' - rho phi'^2, rho phi'' + 2 rho' phi', z'') with
  rho', z', rho'', z'' differentiated by hand (d2p/dt2 = J qdd + (dJ/dt) qd).
* Forward pass (one Python loop over the N segments, plain float arithmetic on 3-vectors):
  the base frame's angular velocity omega, angular acceleration alpha and base-point
  acceleration a (gravity enters as a base acceleration of -g, as in RNEA) are carried from
  segment to segment through the tip frame, R_{i+1} = Rot(s_i, theta_i) R_i
  (= Rz(phi) Ry(theta) Rz(-phi) in the local frame).
* Slices: the absolute slice acceleration a + alpha x p + omega x (omega x p)
  + 2 omega x v + a_rel at the 16 nodes of all N segments at once (one batched matmul of
  per-segment coefficients with the node values of 1, 1 - cos, sin, cos, x sin, x cos,
  x^2 sin, x^2 cos; the trigonometric node values come from one vectorized sin call), then one
  batched matmul for the quadrature sums that give each segment's own generalized force
  int J^T a dm, resultant force int a dm and moment int p x a dm.
* Backward pass (float arithmetic again): the wrench of everything beyond segment i, carried
  to its tip, is projected onto (theta_i, r_i, phi_i) through the tip Jacobian (linear and
  angular part) and added to the segment's own wrench.
* Elastic loads (extension, bending, damping, and axial damping c_a Ldot / L0 (r, theta, 0) when
  a segment has it) by docs/model.md's formulas; both mass models
  (consistent dm = M dx and "paper" dm = M/(theta r) dx).
* Mass matrix by the composite approach, H = sum_i E_i^T K_i E_i, with K_i the 9x9 extended
  mass matrix of segment i (base-point velocity, base angular velocity, own rates), one
  quadrature (one batched matmul) for all segments at once, and E_i (the Jacobian of segment
  i's base twist) propagated along the chain by one 6x6 matmul per segment. The alternative,
  H column by column from n + 1 inverse-dynamics calls (Eq. 40), costs n + 1 recursions; the
  composite costs about one.
* Forward dynamics: H qdd = J_act^T tau - ID(q, qd, 0), with the quadrature nodes shared by the
  bias forces and H, solved by Cholesky in one LAPACK call (``scipy.linalg.lapack.dposv``,
  far less call overhead than NumPy's ``cholesky`` plus two ``solve`` calls).

Why it is what a competent user would write
-------------------------------------------
It is O(N), vectorized over the quadrature nodes and over the segments (no Python loop over
slices), and puts the remaining Python work (the 3-vector recursions) into float arithmetic,
where NumPy's per-call overhead on arrays this small would dominate.
Single states of shape (3N,) take a fast path; leading batch axes are looped over. What it
does not have is what the derivation buys: closed-form integrals (no quadrature at run time),
generated straight-line code, and C.

Accuracy
--------
The integrands are trigonometric polynomials of frequency up to 2 theta times powers of x,
which 16 Gauss-Legendre nodes integrate to rounding for theta up to several rad (the 16-point
error bound for x^4 times a frequency of 2 theta is ~4e-27 at theta = 3, ~2e-18 at theta = 6).
Against the derived closed forms (the NumPy backend), generalized forces agree to ~3e-14 and
H to ~3e-15 of the entries' scale for theta in [1e-7, 3] (tests/test_baseline.py checks 1e-9);
qdd agrees to what cond(H) ~ 1/theta^2 allows.

Only the paper's chart (theta, r, phi) and the paper's damping model are supported.
"""
import math

import numpy as np
from scipy.linalg.lapack import dposv

NODES = 16
_X, _W = np.polynomial.legendre.leggauss(NODES)
_X, _W = 0.5 * (_X + 1.0), 0.5 * _W
# one sin() call gives [sin(theta x / 2), sin(theta x), cos(theta x), 1] at the nodes
_ARG = np.concatenate([0.5 * _X, _X, _X, 0.0 * _X])
_OFFSET = np.concatenate([np.zeros(2 * NODES), np.full(2 * NODES, 0.5 * np.pi)])
# node basis [1, 1-cos, sin, cos, x sin, x cos, x^2 sin, x^2 cos] (1-cos = (sqrt2 sin(u/2))^2)
_BASIS_FROM = np.array([3, 0, 1, 2, 1, 2, 1, 2])
_BASIS_SCALE = np.stack([_X ** 0, np.sqrt(2.0) * _X ** 0, _X ** 0, _X ** 0,
                         _X, _X, _X * _X, _X * _X])
ONE, CM, SIN, COS, XSIN, XCOS, X2SIN, X2COS = range(8)
# G (9 x 3 at each node): slice velocity = G [v_base; omega_base; qd_own] in the segment's
# cylindrical basis, p = (rho, 0, z), rho = r (1-cos), z = r sin:
#   row rho: [1, 0, 0,  0,  z, 0,  r x sin, 1-cos, 0  ]
#   row phi: [0, 1, 0, -z,  0, rho, 0,      0,     rho]
#   row z:   [0, 0, 1,  0, -rho, 0, r x cos, sin,  0  ]
# as basis index and factor (a + b r) per entry, laid out (9 generalized, 3 components)
_G_ENTRIES = {(0, 0): (ONE, 1, 0), (1, 1): (ONE, 1, 0), (2, 2): (ONE, 1, 0),
              (4, 0): (SIN, 0, 1), (3, 1): (SIN, 0, -1), (5, 1): (CM, 0, 1), (4, 2): (CM, 0, -1),
              (6, 0): (XSIN, 0, 1), (6, 2): (XCOS, 0, 1), (7, 0): (CM, 1, 0), (7, 2): (SIN, 1, 0),
              (8, 1): (CM, 0, 1)}
_G_FROM = np.zeros(27, dtype=int)
_G_A, _G_B = np.zeros(27), np.zeros(27)
for (_a, _c), (_f, _ga, _gb) in _G_ENTRIES.items():
    _G_FROM[3 * _a + _c], _G_A[3 * _a + _c], _G_B[3 * _a + _c] = _f, _ga, _gb
# actuator angles beta_j = 2 pi j / 3 - pi / 6, j = 1, 2, 3
_BETA = tuple(2.0 * math.pi * j / 3.0 - math.pi / 6.0 for j in (1, 2, 3))


class QuadratureBaseline:
    """generalized_forces / mass_matrix / forward_dynamics by an O(N) recursion with
    Gauss-Legendre quadrature over the slices (see the module docstring)."""

    def __init__(self, robot):
        chart = getattr(robot, "coordinates", "paper")
        if chart != "paper":
            raise NotImplementedError(f"QuadratureBaseline supports only the paper chart "
                                      f"(theta, r, phi), not coordinates={chart!r}")
        slices = getattr(robot, "slice_inertia", "none")
        if slices != "none":
            raise NotImplementedError(f"QuadratureBaseline has translational slice inertia only "
                                      f"(the paper's A5), not slice_inertia={slices!r}")
        damping = getattr(robot, "damping_model", "paper")
        if damping != "paper":
            raise NotImplementedError(f"QuadratureBaseline supports only the paper damping "
                                      f"model (Eq. 30), not damping_model={damping!r}")
        if robot.mass_model not in ("consistent", "paper"):
            raise NotImplementedError(f"QuadratureBaseline: unknown mass model "
                                      f"{robot.mass_model!r}")
        self.n_segments = N = len(robot.segments)
        self.n_dof = 3 * N
        self._shape = (3 * N,)
        self.paper_mass = robot.mass_model == "paper"
        rotation = np.asarray(robot.base_rotation, dtype=float).reshape(3, 3)
        # gravity as the base frame's acceleration -g, in base-frame coordinates
        self.base_acceleration = (rotation.T @ -np.asarray(robot.gravity, dtype=float)).tolist()
        # per segment: R, L0, E A, K, c, c_a (axial damping)
        self.segments = [(s.radius, s.rest_length, math.pi * s.radius ** 2 * s.youngs_modulus,
                          s.bending_stiffness, s.damping, getattr(s, "axial_damping", 0.0))
                         for s in robot.segments]
        self._wm = np.array([s.mass for s in robot.segments])[:, None] * _W   # dm = M dx
        E0 = np.zeros((N, 9, N, 3))
        E0[np.arange(N), 6:, np.arange(N), :] = np.eye(3)
        self._E0, self._ar0, self._ar1 = E0, np.arange(N - 1), np.arange(1, N)

    # ---- public interface ----------------------------------------------------------------
    def generalized_forces(self, q, qd, qdd):
        """tau_load = ID(q, qd, qdd), shape (..., 3N)."""
        if self._single(q, qd, qdd):
            return self._generalized_forces(q, qd, qdd)
        return self._batched(self._generalized_forces, (q, qd, qdd), (self.n_dof,))

    def mass_matrix(self, q):
        """H(q), shape (..., 3N, 3N)."""
        if self._single(q, q, q):
            return self._mass_matrix(q)
        return self._batched(self._mass_matrix, (q,), (self.n_dof, self.n_dof))

    def forward_dynamics(self, q, qd, tau):
        """qdd from H qdd = J_act^T tau - ID(q, qd, 0), shape (..., 3N)."""
        if self._single(q, qd, tau):
            return self._forward_dynamics(q, qd, tau)
        return self._batched(self._forward_dynamics, (q, qd, tau), (self.n_dof,))

    def _single(self, a, b, c):
        """Fast path: three float arrays of shape (3N,)."""
        shape, nd = self._shape, np.ndarray
        return (type(a) is nd and type(b) is nd and type(c) is nd and a.shape == shape
                and b.shape == shape and c.shape == shape and a.dtype == b.dtype == c.dtype
                == np.float64)

    def _batched(self, fn, arrays, out_shape):
        arrays = [np.asarray(a, dtype=float) for a in arrays]
        for a in arrays:
            if a.shape[-1:] != (self.n_dof,):
                raise ValueError(f"expected arrays of shape (..., {self.n_dof}), got {a.shape}")
        if all(a.ndim == 1 for a in arrays):
            return fn(*arrays)
        shape = np.broadcast_shapes(*(a.shape[:-1] for a in arrays))
        arrays = [np.broadcast_to(a, shape + (self.n_dof,)) for a in arrays]
        out = np.empty(shape + out_shape)
        for idx in np.ndindex(*shape):
            out[idx] = fn(*(a[idx] for a in arrays))
        return out

    # ---- the quadrature nodes ------------------------------------------------------------
    def _nodes(self, q):
        """Node values (N, 8, K) of [1, 1-cos, sin, cos, x sin, x cos, x^2 sin, x^2 cos] of
        theta x for every segment, and the weights times slice mass (N, K)."""
        theta = q[0::3, None]
        Z = np.sin(theta * _ARG + _OFFSET).reshape(self.n_segments, 4, NODES)
        basis = Z.take(_BASIS_FROM, axis=1) * _BASIS_SCALE
        np.square(basis[:, CM], out=basis[:, CM])       # 1 - cos = 2 sin^2(theta x / 2)
        wm = self._wm
        if self.paper_mass:                             # dm = M / (theta r) dx
            wm = wm / (theta * q[1::3, None])
        return basis, wm

    # ---- inverse dynamics: forward pass, slices, backward pass ---------------------------
    def _inertial(self, qs, qds, qdds, basis, wm):
        """Inertia + gravity generalized forces (list of 3N floats)."""
        N = self.n_segments
        sin, cos = math.sin, math.cos
        # base frame's motion in segment 1's cylindrical basis (e_rho, e_phi, e_z), which is
        # the base frame rotated by phi_1 about z_1: omega, alpha and the base-point
        # acceleration (gravity enters as the acceleration -g)
        cp, sp = cos(qs[2]), sin(qs[2])
        a0, a1, g3 = self.base_acceleration
        g1, g2 = cp * a0 + sp * a1, cp * a1 - sp * a0
        w1 = w2 = w3 = b1 = b2 = b3 = 0.0
        coefs, geo = [], []
        phis = qs[2::3] + [0.0]
        for i, (th, r, ph, thd, rd, phd, thdd, rdd, phdd) in enumerate(zip(
                qs[0::3], qs[1::3], qs[2::3], qds[0::3], qds[1::3], qds[2::3],
                qdds[0::3], qdds[1::3], qdds[2::3])):
            St, Ct = sin(th), cos(th)
            h = sin(0.5 * th)
            Cmt = 2.0 * h * h
            rthd = r * thd
            rthd2 = rthd * thd
            k = 2.0 * rd * thd + r * thdd
            W3 = w3 + phd
            # slice acceleration a + alpha x p + omega x (omega x p) + 2 omega x v + a_rel with
            # p = (rho, 0, z), v = (rho', rho phi', z'), a_rel = (rho'' - rho phi'^2,
            # rho phi'' + 2 rho' phi', z''), as coefficients of the node basis
            # [1, 1-cos, sin, cos, x sin, x cos, x^2 sin, x^2 cos]
            c11, c12 = rdd - (w2 * w2 + W3 * W3) * r, (b2 + w1 * w3) * r + 2.0 * w2 * rd
            c21 = (b3 + w1 * w2 + phdd) * r + 2.0 * W3 * rd
            c22 = (w2 * w3 - b1) * r - 2.0 * w1 * rd
            c31 = (w1 * w3 + 2.0 * w1 * phd - b2) * r - 2.0 * w2 * rd
            c32 = rdd - (w1 * w1 + w2 * w2) * r
            c15, c24 = 2.0 * w2 * rthd, 2.0 * W3 * rthd
            c25, c34 = -2.0 * w1 * rthd, -2.0 * w2 * rthd
            coefs += (g1, c11, c12, 0.0, k, c15, 0.0, rthd2,
                      g2, c21, c22, 0.0, c24, c25, 0.0, 0.0,
                      g3, c31, c32, 0.0, c34, k, -rthd2, 0.0)
            geo.append((r, St, Ct, Cmt))
            if i == N - 1:
                break
            # tip frame's motion: the slice acceleration at x = 1, and omega_rel =
            # (-phd sin, thd, phd (1-cos)) with alpha_rel its derivative in frame i
            t1 = g1 + c11 * Cmt + (c12 + k) * St + (c15 + rthd2) * Ct
            t2 = g2 + c21 * Cmt + (c22 + c24) * St + c25 * Ct
            t3 = g3 + c31 * Cmt + (c32 + c34 - rthd2) * St + k * Ct
            o1, o2, o3 = -phd * St, thd, phd * Cmt
            e1 = b1 - phdd * St - phd * thd * (Ct + 1.0) + (w2 * o3 - w3 * o2)
            e2 = b2 + thdd - phd * phd * St + (w3 * o1 - w1 * o3)
            e3 = b3 + phdd * Cmt + phd * thd * St + (w1 * o2 - w2 * o1)
            o1, o2, o3 = w1 + o1, w2 + o2, w3 + o3
            # to the next segment's cylindrical basis: Rz(phi_i - phi_{i+1}) Ry(theta_i)^T
            dph = ph - phis[i + 1]
            cp, sp = cos(dph), sin(dph)
            y1, w3 = Ct * o1 - St * o3, St * o1 + Ct * o3
            w1, w2 = cp * y1 - sp * o2, sp * y1 + cp * o2
            y1, b3 = Ct * e1 - St * e3, St * e1 + Ct * e3
            b1, b2 = cp * y1 - sp * e2, sp * y1 + cp * e2
            y1, g3 = Ct * t1 - St * t3, St * t1 + Ct * t3
            g1, g2 = cp * y1 - sp * t2, sp * y1 + cp * t2
        # slice accelerations at the nodes of all segments, then the quadrature sums
        # I[i, c, f] = int a_c f dm for f in [1, 1-cos, sin, cos, x sin, x cos]
        acc = np.array(coefs).reshape(N, 3, 8) @ basis                  # (N, 3, K)
        I = ((acc * wm[:, None, :]) @ basis[:, :6].transpose(0, 2, 1)).tolist()
        tau = [0.0] * (3 * N)
        f1 = f2 = f3 = n1 = n2 = n3 = 0.0       # wrench of the segments beyond the tip
        for i in range(N - 1, -1, -1):
            r, St, Ct, Cmt = geo[i]
            (A0, A1, AS, _, AxS, _), (B0, B1, BS, _, _, _), (C0, C1, CS, _, _, CxC) = I[i]
            # own generalized force int J^T a dm (J = [(r x sin, 0, r x cos), (1-cos, 0, sin),
            # (0, rho, 0)]) plus the tip wrench through the tip Jacobian
            tau[3 * i] = r * (AxS + CxC + St * f1 + Ct * f3) + n2
            tau[3 * i + 1] = A1 + CS + Cmt * f1 + St * f3
            tau[3 * i + 2] = r * (B1 + Cmt * f2) - St * n1 + Cmt * n3
            if i == 0:
                break
            # the wrench about the base point: add int a dm and int p x a dm,
            # p x a = (-z a_phi, z a_rho - rho a_z, rho a_phi)
            dx, dz = r * Cmt, r * St
            n1, n2, n3 = n1 - dz * f2 - r * BS, n2 + dz * f1 - dx * f3 + r * (AS - C1), \
                n3 + dx * f2 + r * B1
            f1, f2, f3 = f1 + A0, f2 + B0, f3 + C0
            # to the previous segment's cylindrical basis: Ry(theta) Rz(phi_{i} - phi_{i-1}),
            # with the previous segment's theta
            r, St, Ct, Cmt = geo[i - 1]
            dph = qs[3 * i + 2] - qs[3 * i - 1]
            cp, sp = cos(dph), sin(dph)
            y1, f2 = cp * f1 - sp * f2, sp * f1 + cp * f2
            f1, f3 = Ct * y1 + St * f3, Ct * f3 - St * y1
            y1, n2 = cp * n1 - sp * n2, sp * n1 + cp * n2
            n1, n3 = Ct * y1 + St * n3, Ct * n3 - St * y1
        return tau

    def _elastic(self, qs, qds, tau):
        """Adds extension, bending and damping (docs/model.md) to tau (list, in place)."""
        for i, (_, L0, EA, K, c, ca) in enumerate(self.segments):
            th, r = qs[3 * i], qs[3 * i + 1]
            e = EA * (th * r - L0) / L0
            tau[3 * i] += e * r
            tau[3 * i + 1] += e * th - K / r ** 3 + c * qds[3 * i + 1] / r ** 4
            if ca != 0.0:   # axial damping: dD_ax/dqd, D_ax = c_a Ldot^2 / (2 L0)
                f = ca * (qds[3 * i] * r + th * qds[3 * i + 1]) / L0
                tau[3 * i] += f * r
                tau[3 * i + 1] += f * th
        return tau

    def _generalized_forces(self, q, qd, qdd):
        basis, wm = self._nodes(q)
        qs, qds = q.tolist(), qd.tolist()
        tau = self._inertial(qs, qds, qdd.tolist(), basis, wm)
        return np.array(self._elastic(qs, qds, tau))

    # ---- mass matrix: H = sum_i E_i^T K_i E_i ---------------------------------------------
    def _mass_matrix(self, q, basis=None, wm=None):
        if basis is None:
            basis, wm = self._nodes(q)
        N, n = self.n_segments, self.n_dof
        r = q[1::3, None]
        # K_i = int G^T G dm (9x9) for all segments at once, G at the nodes (see _G_ENTRIES)
        G = basis.take(_G_FROM, axis=1) * (_G_A + r * _G_B)[:, :, None]  # (N, 27, K)
        Gw = (G * wm[:, None, :]).reshape(N, 9, 3 * NODES)
        K = Gw @ G.reshape(N, 9, 3 * NODES).transpose(0, 2, 1)           # (N, 9, 9)
        if N == 1:
            return K[0, 6:, 6:].copy()
        # E_i = [dv_base/dqd; domega_base/dqd; dqd_own/dqd] (9 x n), in segment i's cylindrical
        # basis. From segment i to i+1, with the tip d = (r (1-cos), 0, r sin) and
        # T = Rz(phi_i - phi_{i+1}) Ry(theta_i)^T:
        #   [v; omega]_{i+1} = [[T, T S_d], [0, T]] [v; omega]_i + [T J_p; T J_w] qd_i,
        # S_d omega = omega x d, J_p = [[r sin, 1-cos, 0], [0, 0, r (1-cos)], [r cos, sin, 0]],
        # J_w = [[0, 0, -sin], [1, 0, 0], [0, 0, 1-cos]]
        qs = q.tolist()
        mats = []
        for i in range(N - 1):
            th, r_, ph = qs[3 * i:3 * i + 3]
            St, Ct = math.sin(th), math.cos(th)
            h = math.sin(0.5 * th)
            Cmt = 2.0 * h * h
            dph = ph - qs[3 * i + 5]
            cp, sp = math.cos(dph), math.sin(dph)
            dx, dz = r_ * Cmt, r_ * St
            t00, t01, t02, t10, t11, t12 = cp * Ct, -sp, -cp * St, sp * Ct, cp, -sp * St
            # M = [[T, T S_d], [0, T]] (6x6), then [T J_p; T J_w] (6x3), row by row
            mats += (t00, t01, t02, -dz * t01, dz * t00 - dx * t02, dx * t01,
                     t10, t11, t12, -dz * t11, dz * t10 - dx * t12, dx * t11,
                     St, 0.0, Ct, 0.0, dx, 0.0,
                     0.0, 0.0, 0.0, t00, t01, t02,
                     0.0, 0.0, 0.0, t10, t11, t12,
                     0.0, 0.0, 0.0, St, 0.0, Ct,
                     r_ * St * t00 + r_ * Ct * t02, Cmt * t00 + St * t02, dx * t01,
                     r_ * St * t10 + r_ * Ct * t12, Cmt * t10 + St * t12, dx * t11,
                     r_, St, 0.0,
                     t01, 0.0, Cmt * t02 - St * t00,
                     t11, 0.0, Cmt * t12 - St * t10,
                     0.0, 0.0, -Cmt)
        mats = np.array(mats).reshape(N - 1, 54)
        M = mats[:, :36].reshape(N - 1, 6, 6)
        E = self._E0.copy()                              # identity blocks for the own rates
        E[self._ar1, :6, self._ar0, :] = mats[:, 36:].reshape(N - 1, 6, 3)
        E = E.reshape(N, 9, n)
        for i in range(2, N):
            np.matmul(M[i - 1], E[i - 1, :6, :3 * i - 3], out=E[i, :6, :3 * i - 3])
        return E.reshape(9 * N, n).T @ (K @ E).reshape(9 * N, n)

    # ---- forward dynamics ----------------------------------------------------------------
    def _forward_dynamics(self, q, qd, tau):
        basis, wm = self._nodes(q)
        qs, qds, taus = q.tolist(), qd.tolist(), tau.tolist()
        bias = self._elastic(qs, qds, self._inertial(qs, qds, [0.0] * self.n_dof, basis, wm))
        rhs = []
        for i, seg in enumerate(self.segments):
            th, r, ph = qs[3 * i:3 * i + 3]
            R = seg[0]
            t1, t2, t3 = taus[3 * i:3 * i + 3]
            # J_act^T tau with l_ij = theta (r - R cos(beta_j - phi))
            c = [math.cos(b - ph) for b in _BETA]
            s = [math.sin(b - ph) for b in _BETA]
            rhs += ((t1 + t2 + t3) * r - R * (t1 * c[0] + t2 * c[1] + t3 * c[2]) - bias[3 * i],
                    th * (t1 + t2 + t3) - bias[3 * i + 1],
                    -th * R * (t1 * s[0] + t2 * s[1] + t3 * s[2]) - bias[3 * i + 2])
        H = self._mass_matrix(q, basis, wm)
        _, qdd, info = dposv(H, rhs)              # LAPACK Cholesky solve, one call
        if info:
            raise np.linalg.LinAlgError(f"mass matrix not positive definite (dposv info {info})")
        return qdd
