/*
 * ccdyn: dynamics of N-segment constant-curvature continuum robots (C99, libm only).
 *
 * The public C API. The chart table, the recursion of Algorithm 1, the mass matrix, the
 * articulated bodies, the forward dynamics, the stations and these entry points live in
 * ccdyn_charts.c, ccdyn_recursion.c, ccdyn_mass_matrix.c, ccdyn_articulated.c,
 * ccdyn_forward_dynamics.c, ccdyn_kinematics.c and ccdyn_batch.c (hand-written); the
 * per-segment kernels they call are generated from the SymPy derivation into
 * ccdyn_kernels.c / ccdyn_kernels.h (`make derive`). Compile them all:
 *
 *     cc -std=c99 -O2 -I<ccdyn_gen/backends/c/csrc> -I<generated> app.c ccdyn_charts.c \
 *        ccdyn_recursion.c ccdyn_mass_matrix.c ccdyn_articulated.c ccdyn_forward_dynamics.c \
 *        ccdyn_kinematics.c ccdyn_batch.c ccdyn_kernels.c -lm
 *
 * No allocation, no global state but a switch only the tests set (ccdyn_internal.h's
 * ccdyn_use_baseline_builds): thread-safe and re-entrant. Every function works on
 * n_batch states stored one after another and returns CCDYN_OK (0) or a negative error;
 * all states are checked first, so on CCDYN_ERR_STATE nothing has been written to out.
 *
 * Array layouts (n = 3 * n_segments):
 *   q, qd, qdd, tau : n_batch x n, three coordinates per segment, in the chart p[16] names:
 *                       chart 0 (paper):   [theta_i, r_i, phi_i]  (rad, m, rad), theta, r > 0
 *                       chart 1 (bending): [tx_i, ty_i, L_i]      (rad, rad, m),  L > 0
 *                     (tx = theta cos phi, ty = theta sin phi, L = theta r; docs/model.md,
 *                     "Generalized coordinates and charts")
 *   p               : ccdyn_param_size(n_segments) doubles, shared by the whole batch
 *     p[0..2]   gravity acceleration vector g in world coordinates (m/s^2)
 *     p[3..11]  base rotation R_base, row-major (world <- base frame of segment 1)
 *     p[12..14] base position p_base (m)
 *     p[15]     mass model: 0 consistent (dm = M dx), 1 paper's Eq. 5 (dm = M/L dx)
 *     p[16]     coordinate chart: 0 paper (theta, r, phi), 1 bending (tx, ty, L)
 *     p[17]     damping model: 0 paper (Eq. 30, D = c kappadot^2 / 2),
 *               1 isotropic (D = c |d/dt (tx, ty)/L|^2 / 2)
 *     p[18]     slice inertia model: 0 none (the paper's A5: translational inertia only),
 *               1 disk (each slice also a thin disk of radius R rotating with the slice frame:
 *               R^2/4 about the diameters, R^2/2 about the backbone, per unit mass)
 *     p[19 + 7 i + k], k = 0..6: segment i's radius R, rest length L0, Young's modulus E,
 *               bending stiffness K, mass M, damping c, axial damping c_a (N s)
 *     p[19 + 7 N + k], k = 0..3: the tip payload: mass m_p (kg, >= 0; 0: none) and its
 *               offset o from the tip point in the tip frame (m), a point mass rigidly at
 *               the tip of the last segment
 *   ext             : (the _ext functions) n_batch x 15, NULL for none, world frame: the base
 *               frame's angular velocity (3), angular acceleration (3) and the base point's
 *               linear acceleration (3) at the pose p[3..14] (a moving base), then a wrench
 *               on the robot at the tip point: force (3, N), moment (3, N m); the wrench
 *               enters the load side as -J_tip^T w
 *   work            : ccdyn_work_size(n_segments) doubles of scratch, owned by the caller
 */
#ifndef CCDYN_H
#define CCDYN_H

#define CCDYN_OK 0
#define CCDYN_ERR_SIZE (-1)      /* n_segments < 1 or n_batch < 0 (or an unknown method) */
#define CCDYN_ERR_STATE (-2)     /* outside the chart's valid region or a non-finite input */
#define CCDYN_ERR_NOT_PD (-3)    /* mass matrix not numerically positive definite */
#define CCDYN_ERR_SINGULAR (-4)  /* actuator Jacobian singular (paper chart, theta = 0) */
#define CCDYN_ERR_RANGE (-5)     /* finite input, non-finite result (float64 overflow) */
#define CCDYN_ERR_PARAM (-6)     /* p[15..18] is not one of the documented flags */

#define CCDYN_FD_DIRECT 0        /* H from Q_vv, Cholesky solve (CCDYN_FD_ABA from
                                    CCDYN_FD_ABA_FROM segments on, where it is faster) */
#define CCDYN_FD_PAPER 1         /* H by Eq. 40 (n + 1 inverse-dynamics calls), Eq. 41 */
#define CCDYN_FD_ABA 2           /* articulated bodies: O(N), no H (same qdd up to rounding) */
#define CCDYN_FD_CHOLESKY 3      /* H from Q_vv, Cholesky solve, at every N */
#define CCDYN_FD_ABA_FROM 4      /* CCDYN_FD_DIRECT takes the CCDYN_FD_ABA route from this N */

#define CCDYN_GLOBAL_PARAMS 19   /* p[0..18] above; the segments' parameters follow */
#define CCDYN_SEGMENT_PARAMS 7
#define CCDYN_TIP_PARAMS 4       /* after the segments' parameters */
#define CCDYN_EXT_SIZE 15        /* per state of ext */
#define CCDYN_P_MASS_MODEL 15
#define CCDYN_P_CHART 16
#define CCDYN_P_DAMPING_MODEL 17
#define CCDYN_P_SLICE_INERTIA 18
#define CCDYN_CHART_PAPER 0
#define CCDYN_CHART_BENDING 1

int ccdyn_n_dof(int n_segments);
int ccdyn_param_size(int n_segments);
int ccdyn_work_size(int n_segments);

/* tau_load = ID(q, qd, qdd), Eq. 3 right-hand side; out: n_batch x n */
int ccdyn_generalized_forces(int n_segments, int n_batch, const double *q, const double *qd,
                             const double *qdd, const double *p, double *work, double *out);
/* out: n_batch x 5 x n, terms in order inertia, gravity, extension, bending, damping */
int ccdyn_load_terms(int n_segments, int n_batch, const double *q, const double *qd,
                     const double *qdd, const double *p, double *work, double *out);
/* H(q); out: n_batch x n x n, row-major */
int ccdyn_mass_matrix(int n_segments, int n_batch, const double *q, const double *p,
                      double *work, double *out);
/* J_act(q) = dl/dq, block diagonal; out: n_batch x n x n, row-major */
int ccdyn_actuator_jacobian(int n_segments, int n_batch, const double *q, const double *p,
                            double *out);
/* tau_act = J_act^{-T} tau_load; out: n_batch x n */
int ccdyn_inverse_dynamics(int n_segments, int n_batch, const double *q, const double *qd,
                           const double *qdd, const double *p, double *work, double *out);
/* qdd from H qdd = J_act^T tau - ID(q, qd, 0) (Eq. 41); method CCDYN_FD_*; out: n_batch x n */
int ccdyn_forward_dynamics(int n_segments, int n_batch, int method, const double *q,
                           const double *qd, const double *tau, const double *p, double *work,
                           double *out);
/* the same with ext (moving base, tip wrench; NULL = none); load terms: n_batch x 6 x n,
   the sixth the external term -J_tip^T w */
int ccdyn_generalized_forces_ext(int n_segments, int n_batch, const double *q, const double *qd,
                                 const double *qdd, const double *ext, const double *p,
                                 double *work, double *out);
int ccdyn_load_terms_ext(int n_segments, int n_batch, const double *q, const double *qd,
                         const double *qdd, const double *ext, const double *p, double *work,
                         double *out);
int ccdyn_inverse_dynamics_ext(int n_segments, int n_batch, const double *q, const double *qd,
                               const double *qdd, const double *ext, const double *p,
                               double *work, double *out);
int ccdyn_forward_dynamics_ext(int n_segments, int n_batch, int method, const double *q,
                               const double *qd, const double *tau, const double *ext,
                               const double *p, double *work, double *out);
/* the same with gen (n_batch x n, NULL = none): generalized forces added to the right-hand
   side, H qdd = J_act^T tau - ID(q, qd, 0) + gen (loads at stations: ccdyn_station_forces) */
int ccdyn_forward_dynamics_gen(int n_segments, int n_batch, int method, const double *q,
                               const double *qd, const double *tau, const double *ext,
                               const double *gen, const double *p, double *work, double *out);
/* the residual of the equations of motion at an acceleration, with the inputs of
   ccdyn_forward_dynamics_gen: out = ID(q, qd, qdd) - J_act^T tau - gen (n_batch x n), which
   is H (qdd - FD(q, qd, tau)) and vanishes at qdd = FD; no mass matrix and no solve (the
   compiled loop's ESDIRK iterates on it in place of FD) */
int ccdyn_dynamics_residual_gen(int n_segments, int n_batch, const double *q, const double *qd,
                                const double *qdd, const double *tau, const double *ext,
                                const double *gen, const double *p, double *work, double *out);
/* out: n_batch x 2, [kinetic, potential] (fixed base; payload included) */
int ccdyn_energy(int n_segments, int n_batch, const double *q, const double *qd,
                 const double *p, double *work, double *out);

/* Stations along the backbone (ccdyn_kinematics.c): station k is segment index[k]
   (0 <= index[k] < n_segments) at the slice x[k] in [0, 1] (x = 1: its tip), the same
   stations for every state of the batch; work: ccdyn_stations_work_size doubles. World
   frame, the base pose p[3..14] included: positions n_batch x m x 3, rotations
   n_batch x m x 3 x 3 (row-major; the columns are the station frame's axes), jacobians (NULL:
   none) n_batch x m x 6 x n, the geometric Jacobian [v; w] = J qd (base at rest).
   CCDYN_ERR_SIZE for an index out of range or m < 0, CCDYN_ERR_STATE for an x outside
   [0, 1] or a state outside its chart. */
int ccdyn_stations_work_size(int n_segments);
int ccdyn_stations(int n_segments, int n_batch, int n_stations, const double *q,
                   const int *index, const double *x, const double *p, double *positions,
                   double *rotations, double *jacobians, double *work);
/* the generalized force sum_k J(s_k)^T [F_k; M_k] of n_loads wrenches (n_batch x n_loads x 6,
   force then moment about the station) at the stations (index, x), by a backward
   accumulation (no J formed); body (NULL: all world) nonzero where the wrench is given in
   the station's frame (rotated to world by its rotation first); out: n_batch x n */
int ccdyn_station_forces_work_size(int n_segments);
int ccdyn_station_forces(int n_segments, int n_batch, int n_loads, const double *q,
                         const int *index, const double *x, const double *wrench,
                         const int *body, const double *p, double *out, double *work);

#endif
