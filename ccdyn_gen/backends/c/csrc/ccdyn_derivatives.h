/*
 * ccdyn derivatives: analytic derivatives of the inverse and forward dynamics.
 *
 * The recursion of Algorithm 1 with tangents (ccdyn_recursion_derivatives.c, and
 * ccdyn_forward_dynamics_derivatives.c and ccdyn_batch_derivatives.c, hand-written), over the
 * per-segment derivative kernels generated from the SymPy derivation (ccdyn_kernels.h,
 * `make derive`): a forward pass carries the frames' motion and its derivatives by every
 * coordinate and rate of the segments before, a backward pass the wrenches and theirs, so
 * each column costs O(N). Same conventions as ccdyn.h (charts p[16], mass model p[15],
 * damping model p[17], segment and tip-payload parameters), same status codes, no
 * allocation, no global state; compile those three files with the rest of the library
 * (ccdyn.h lists it):
 *
 *     cc -std=c99 -O2 -I<ccdyn_gen/backends/c/csrc> -I<generated> app.c \
 *        <the .c files of ccdyn.h's line> ccdyn_recursion_derivatives.c \
 *        ccdyn_forward_dynamics_derivatives.c ccdyn_batch_derivatives.c \
 *        ccdyn_kernels_lanes.c -lm
 *
 * Layouts (n = 3 * n_segments, all matrices row-major n x n, M[r * n + c] = d y_r / d x_c):
 *   q, qd, qdd, tau : n_batch x n, as in ccdyn.h (the chart p[16] names the coordinates)
 *   out (inverse dynamics derivatives): n_batch x 3 x n x n, per state
 *       out[0 .. n^2)       d tau_load / d q
 *       out[n^2 .. 2 n^2)   d tau_load / d qd
 *       out[2 n^2 .. 3 n^2) d tau_load / d qdd = H(q), equal to ccdyn_mass_matrix's bit for bit
 *     of tau_load = ID(q, qd, qdd) (ccdyn_generalized_forces).
 *   out (forward dynamics derivatives): n_batch x 3 x n x n, per state
 *       d qdd / d q, d qdd / d qd, d qdd / d tau
 *     of qdd = FD(q, qd, tau) (ccdyn_forward_dynamics, method CCDYN_FD_DIRECT), from
 *     H dqdd/dq = d(J_act^T tau)/dq - dID/dq, H dqdd/dqd = -dID/dqd, H dqdd/dtau = J_act^T,
 *     the ID derivatives taken at qdd = FD(q, qd, tau) (Carpentier & Mansard, RSS 2018).
 *   work: ccdyn_derivatives_work_size(n_segments) doubles of scratch, owned by the caller.
 *
 * Loads (the _ext variants): ext is NULL (fixed base, no tip wrench) or n_batch x 15 per
 * state as in ccdyn.h: the base frame's angular velocity, angular acceleration and linear
 * acceleration, then the tip wrench w = [force, moment] on the robot at the tip point, all in
 * the world frame. The derivatives are those of ccdyn_generalized_forces_ext and
 * ccdyn_forward_dynamics_ext (method CCDYN_FD_DIRECT) with that ext, held fixed (the base
 * motion and w are not functions of q). out_wrench: NULL, or n_batch x n x 6 per state,
 * out_wrench[r * 6 + k] = d y_r / d w_k:
 *       inverse dynamics: d tau_load / d w = -J_tip^T   (J_tip: qd -> the tip point's velocity
 *                         and the tip frame's angular velocity, world frame, 6 x n)
 *       forward dynamics: d qdd / d w = H^-1 J_tip^T
 * (both linear in w, so independent of w itself). The tip payload p[19 + 7 N ..] is included, and
 * so is the slices' rotation (slice inertia model "disk", p[18] = 1: its own derivative kernels).
 *
 * Straight segments (bending chart, tx = ty = 0). Every derivative is exact and finite there,
 * except for the "paper" damping model (p[17] = 0), whose force contains the unit bending
 * direction n = (tx, ty)/theta: for theta > 0 its derivatives are exact (they grow like
 * 1/theta near straight); at theta = 0 exactly the force is 0 for every rate and every L, and
 * the kernels return 0 for all its derivatives: exact for the rates and L, a convention for
 * tx, ty (the force jumps, it has no derivative by them there).
 *
 * Status: CCDYN_OK, CCDYN_ERR_SIZE, CCDYN_ERR_STATE (nothing written), CCDYN_ERR_PARAM,
 * CCDYN_ERR_RANGE (non-finite result), and for the forward dynamics CCDYN_ERR_NOT_PD.
 */
#ifndef CCDYN_DERIVATIVES_H
#define CCDYN_DERIVATIVES_H

int ccdyn_derivatives_work_size(int n_segments);

/* d tau_load / d (q, qd, qdd) at (q, qd, qdd); out: n_batch x 3 x n x n */
int ccdyn_inverse_dynamics_derivatives(int n_segments, int n_batch, const double *q,
                                       const double *qd, const double *qdd, const double *p,
                                       double *work, double *out);

/* d qdd / d (q, qd, tau) of the forward dynamics at (q, qd, tau); out: n_batch x 3 x n x n;
   qdd_out: NULL, or n_batch x n for qdd = FD(q, qd, tau) itself */
int ccdyn_forward_dynamics_derivatives(int n_segments, int n_batch, const double *q,
                                       const double *qd, const double *tau, const double *p,
                                       double *work, double *out, double *qdd_out);

/* the same with loads: ext NULL or n_batch x CCDYN_EXT_SIZE (ccdyn.h); out_wrench NULL or
   n_batch x n x 6, the derivatives by the tip wrench w = ext[9 .. 15) */
int ccdyn_inverse_dynamics_derivatives_ext(int n_segments, int n_batch, const double *q,
                                           const double *qd, const double *qdd,
                                           const double *ext, const double *p, double *work,
                                           double *out, double *out_wrench);
int ccdyn_forward_dynamics_derivatives_ext(int n_segments, int n_batch, const double *q,
                                           const double *qd, const double *tau,
                                           const double *ext, const double *p, double *work,
                                           double *out, double *qdd_out, double *out_wrench);

/* The forward-dynamics derivatives before H^-1: per state (out: n_batch x 3 x n x n) K, C and
   H, with dqdd/dq = -H^-1 K, dqdd/dqd = -H^-1 C (K = d(ID(q, qd, qdd) - J_act^T tau)/dq and
   C = dID/dqd at qdd = FD(q, qd, tau)) and H the mass matrix: what a Newton matrix of the form
   H + gamma C + gamma^2 K needs, without the O(n^3) solves; ext as above */
int ccdyn_forward_dynamics_terms_ext(int n_segments, int n_batch, const double *q,
                                     const double *qd, const double *tau, const double *ext,
                                     const double *p, double *work, double *out);
/* the same terms with n more generalized forces gen (n_batch x n) on the right-hand side,
   qdd = FD(q, qd, tau) + H^-1 gen, held constant (their derivatives are not included: the
   compiled loop subtracts its station loads' and contact's, ccdyn_loop_stations.c) */
int ccdyn_forward_dynamics_terms_gen(int n_segments, int n_batch, const double *q,
                                     const double *qd, const double *tau, const double *ext,
                                     const double *gen, const double *p, double *work,
                                     double *out);

#endif
