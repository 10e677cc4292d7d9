/*
 * ccdyn_cvode: the simulation loop in C. SUNDIALS CVODE integrates y = [q, qd] (2n doubles,
 * n = 3 N) with qdd = ccdyn_forward_dynamics(N, 1, method, q, qd, tau, p, work, qdd): no
 * Python in the loop. Hand-written (not generated); links against the CVODE shared
 * libraries that the scikit-sundae wheel ships (see ccdyn_gen/backends/c/integrator.py).
 *
 * One run = one handle: ccdyn_cvode_create, then ccdyn_cvode_advance as often as wanted
 * (chunks: each call integrates up to a target time and writes the output samples on the
 * way), then ccdyn_cvode_free. A handle owns its CVODE memory, SUNDIALS context and kernel
 * scratch: handles are independent, so threads may run one handle each concurrently.
 * The chunking does not change the result (output times never change CVODE's steps).
 *
 * The integrator's options (tolerances, step limits, ...) go to ccdyn_cvode_create as one flat
 * array of doubles whose entries each integrator names (ccdyn_cvode_options) and checks.
 * Set after ccdyn_cvode_create and before the first ccdyn_cvode_advance:
 * ccdyn_cvode_set_loads (a tip wrench and a moving base: ccdyn_forward_dynamics_ext, the base
 * pose updated per evaluation) and ccdyn_cvode_set_jacobian (the analytic Jacobian of the
 * right-hand side from ccdyn_forward_dynamics_derivatives instead of difference quotients),
 * and, separately, ccdyn_cvode_set_station_loads (constant wrenches at stations along the
 * backbone), ccdyn_cvode_set_contact (contact with obstacles at stations, ccdyn_contact.c)
 * and ccdyn_cvode_set_generalized_force (a callback adding n generalized forces).
 *
 * Flat ABI (ints, doubles, pointers to double arrays), friendly to cffi.
 */
#ifndef CCDYN_CVODE_H
#define CCDYN_CVODE_H

/* the method: CVODE's linear multistep methods (values as CVODE's), or the loop's own
 * L-stable ESDIRKs (ccdyn_esdirk.h), of third (ESDIRK) and fourth order (ESDIRK4), which need
 * the Newton solver and the analytic Jacobian (ccdyn_cvode_set_jacobian) and always solve by
 * blocks */
#define CCDYN_CVODE_ADAMS 1
#define CCDYN_CVODE_BDF 2
#define CCDYN_CVODE_ESDIRK 3
#define CCDYN_CVODE_ESDIRK4 4

/* the values of the option nonlinear, the solver of the implicit corrector */
#define CCDYN_CVODE_NEWTON 0       /* Newton, dense linear solver, difference-quotient Jacobian */
#define CCDYN_CVODE_FIXED_POINT 1  /* functional iteration (no Jacobian) */
/* the values of the option linear_solver, how Newton's systems are solved */
#define CCDYN_LINEAR_DENSE 0       /* SUNDIALS' dense solver of the 2n x 2n matrix */
#define CCDYN_LINEAR_BLOCK 1       /* by blocks, with the analytic Jacobian (ccdyn_cvode.c) */

/* run status (ccdyn_cvode_advance's return value and ccdyn_cvode_status) */
#define CCDYN_RUN_OK 0               /* reached the target time */
#define CCDYN_RUN_EVENT 1            /* stopped by a terminal event (ccdyn_cvode_stop) */
#define CCDYN_RUN_DYNAMICS_FAILED (-1) /* ccdyn_forward_dynamics returned an error */
#define CCDYN_RUN_SOLVER_FAILED (-2)   /* CVODE failed (too much work, error test, ...) */
#define CCDYN_RUN_ACTUATION_FAILED (-3) /* the actuation callback returned nonzero */
#define CCDYN_RUN_BAD_ARGUMENT (-4)    /* bad arguments, setup failure, out of memory */
#define CCDYN_RUN_LOADS_FAILED (-5)    /* the loads callback returned nonzero */
#define CCDYN_RUN_INTERRUPTED (-6)     /* the interrupt flag was set (ccdyn_cvode_set_interrupt) */
#define CCDYN_RUN_GENERALIZED_FORCE_FAILED (-7) /* the generalized-force callback returned
                                                   nonzero */

/* the Jacobian of the right-hand side for Newton's method (ccdyn_cvode_set_jacobian) */
#define CCDYN_JACOBIAN_DIFFERENCE 0  /* CVODE's dense difference quotients (2n rhs per Jacobian) */
#define CCDYN_JACOBIAN_ANALYTIC 1    /* [[0, I], [dqdd/dq, dqdd/dqd]], ccdyn_derivatives.h */

/* the base pose in the loads callback: R_base (row-major 3x3) then p_base, as p[3..14] */
#define CCDYN_POSE_SIZE 12

/* entries of ccdyn_cvode_stats (doubles) */
#define CCDYN_STAT_STEPS 0           /* accepted steps */
#define CCDYN_STAT_RHS 1             /* rhs evaluations by the integrator */
#define CCDYN_STAT_RHS_JAC 2         /* rhs evaluations for difference-quotient Jacobians */
#define CCDYN_STAT_ERR_TEST_FAILS 3  /* local error test failures */
#define CCDYN_STAT_NONLIN_ITERS 4    /* nonlinear (corrector) iterations */
#define CCDYN_STAT_NONLIN_FAILS 5    /* nonlinear convergence failures */
#define CCDYN_STAT_JAC_EVALS 6       /* Jacobian evaluations */
#define CCDYN_STAT_LIN_SETUPS 7      /* linear solver setups */
#define CCDYN_STAT_ROOT_EVALS 8      /* root (event) function evaluations */
#define CCDYN_STAT_LAST_ORDER 9      /* method order of the last step */
#define CCDYN_STAT_LAST_STEP 10      /* size of the last step (s) */
#define CCDYN_STAT_T_CURRENT 11      /* time the integrator reached (s) */
#define CCDYN_STAT_DYNAMICS_CALLS 12 /* ccdyn_forward_dynamics calls (all of the above) */
#define CCDYN_STAT_DERIVATIVE_CALLS 13 /* ccdyn_forward_dynamics_derivatives calls (analytic) */
#define CCDYN_STAT_NEWTON_COORDINATES 14 /* ESDIRK: the coordinates of its Newton systems at
                                            the end (n, fewer for a motion in a plane); 0 */
#define CCDYN_STAT_COUNT 15

typedef struct ccdyn_cvode ccdyn_cvode;

/* tau(t, q, qd): write n actuator forces to tau; return 0, or nonzero to stop the run */
typedef int (*ccdyn_actuation_fn)(double t, const double *q, const double *qd, double *tau,
                                  void *user_data);

/*
 * loads(t, q, qd, pose, ext): the base pose (CCDYN_POSE_SIZE: R_base row-major, p_base, world
 * frame) and ext (CCDYN_EXT_SIZE, ccdyn.h: base angular velocity, angular acceleration, linear
 * acceleration, tip force, tip moment, world frame) at this evaluation. Both arrive filled
 * with the run's constant values (the pose of p, the constant ext of ccdyn_cvode_set_loads);
 * the callback overwrites what it changes. Return 0, or nonzero to stop the run.
 */
typedef int (*ccdyn_loads_fn)(double t, const double *q, const double *qd, double *pose,
                              double *ext, void *user_data);

/* gen(t, q, qd): write n generalized forces to gen (added to the right-hand side, H qdd =
   J_act^T tau - ID(q, qd, 0) + gen); return 0, or nonzero to stop the run */
typedef int (*ccdyn_generalized_force_fn)(double t, const double *q, const double *qd,
                                          double *gen, void *user_data);

/*
 * A new run, or NULL (then message, message_size > 0, says why).
 *   n_segments, fd_method : as for ccdyn_forward_dynamics (CCDYN_FD_DIRECT, CCDYN_FD_PAPER)
 *   p, p_size             : the parameter vector (copied); p_size must equal
 *                           ccdyn_param_size(n_segments)
 *   method                : CCDYN_CVODE_ADAMS / _BDF / _ESDIRK / _ESDIRK4 (the integrator that runs)
 *   rtol, atol            : relative tolerance (> 0), 2n absolute tolerances (>= 0; > 0 for
 *                           the ESDIRK)
 *   n_options, options    : the method's own options, one double each, in the order of the
 *                           names ccdyn_cvode_options gives (each integrator's file defines
 *                           and checks them: ccdyn_cvode.c for Adams and BDF, nonlinear,
 *                           max_steps, first_step, max_step, max_order, linear_solver;
 *                           ccdyn_loop_esdirk.c for the ESDIRK)
 *   n_roots, root_index, root_threshold : terminal events: the run stops where
 *                           y[root_index[k]] falls through root_threshold[k] (k < n_roots)
 *   t0, y0 (2n), t_stop   : initial time and state; CVODE never steps past t_stop
 *   tau (n)               : constant actuation (copied), used when actuation is NULL
 *   actuation, user_data  : else tau(t, q, qd) from this callback at every rhs evaluation
 */
ccdyn_cvode *ccdyn_cvode_create(int n_segments, int fd_method, const double *p, int p_size,
                                int method, double rtol, const double *atol, int n_options,
                                const double *options, int n_roots, const int *root_index,
                                const double *root_threshold, double t0, const double *y0,
                                double t_stop, const double *tau, ccdyn_actuation_fn actuation,
                                void *user_data, char *message, int message_size);

/*
 * External loads and a moving base for this run (before its first ccdyn_cvode_advance): the
 * right-hand side becomes ccdyn_forward_dynamics_ext with ext = the constant ext
 * (CCDYN_EXT_SIZE doubles, copied; NULL: zeros), and, when loads is not NULL, the pose and ext
 * that loads(t, q, qd, pose, ext, user_data) writes at each evaluation (the pose goes into the
 * run's copy of p[3..14], so gravity in the base frame follows a rotating base). Returns 0,
 * or CCDYN_RUN_BAD_ARGUMENT (then see ccdyn_cvode_message).
 */
int ccdyn_cvode_set_loads(ccdyn_cvode *run, const double *ext, ccdyn_loads_fn loads,
                          void *user_data);

/*
 * The names of a method's options (the entries of ccdyn_cvode_create's options, in order):
 * the number of them, the first min(size, number) written to names (static strings), or -1
 * for an unknown method. The Python side fills the options by these names.
 */
int ccdyn_cvode_options(int method, const char **names, int size);

/* 1 when the run solves Newton's systems by blocks: with the analytic Jacobian, whose top
 * half is exactly [0, I], the 2n x 2n system reduced to an n x n one (ccdyn_cvode.c; the
 * option linear_solver of Adams and BDF, always for the ESDIRK), else 0 */
int ccdyn_cvode_block_newton(const ccdyn_cvode *run);

/*
 * Constant wrenches at stations along the backbone for this run (before its first
 * ccdyn_cvode_advance; a second call replaces the first; n_loads = 0 removes them): load k
 * acts at segment index[k] (0 <= index[k] < n_segments), slice x[k] in [0, 1], with the
 * wrench[6 k .. 6 k + 5] = [force (N), moment (N m) about the station], world frame, or the
 * station's own frame where body[k] is nonzero (body NULL: all world). At each evaluation
 * the right-hand side adds sum_k J(s_k)^T [F_k; M_k] (ccdyn_station_forces, at the run's
 * base pose). All copied. The analytic Jacobian takes them: the inverse dynamics'
 * derivatives are taken at the qdd with the loads, and their stiffness d gen / dq is added
 * by central differences of ccdyn_station_forces in C (ccdyn_loop_stations.c; exact to those
 * differences, about 1e-10 relative). Returns 0, or CCDYN_RUN_BAD_ARGUMENT (then see
 * ccdyn_cvode_message).
 */
int ccdyn_cvode_set_station_loads(ccdyn_cvode *run, int n_loads, const int *index,
                                  const double *x, const double *wrench, const int *body);

/*
 * Contact with obstacles (ccdyn_contact.c; the model of ccdyn_gen/model/contact/,
 * docs/contact.md). An obstacle is CCDYN_OBSTACLE_STRIDE doubles [kind, c (3), a (3), R, h]:
 * kind CCDYN_OBSTACLE_PLANE (the half-space below the plane through c with the unit outward
 * normal a), _SPHERE (centre c, radius R), _CYLINDER (a solid peg about the line through c
 * along the unit axis a, radius R: infinite when h = 0, else capped from c to c + h a), _TUBE
 * (the wall of an infinite tube of inner radius R about that line; the robot inside); the
 * entries a kind does not use are ignored (any finite value). The law is
 * CCDYN_CONTACT_LAW_SIZE doubles [k, p, b, mu, v_s] (law.py's Contact: stiffness > 0,
 * exponent >= 1, damping >= 0, friction >= 0, slip_velocity > 0). Station k (segment
 * index[k], slice x[k]) carries a sphere of radius[k] (>= 0, m); each station and obstacle
 * make one contact, f = f_n n + f_t (Hunt-Crossley normal force, regularized Coulomb
 * friction), at the station's velocity J_v qd (the base at rest).
 */
#define CCDYN_OBSTACLE_PLANE 0
#define CCDYN_OBSTACLE_SPHERE 1
#define CCDYN_OBSTACLE_CYLINDER 2
#define CCDYN_OBSTACLE_TUBE 3
#define CCDYN_OBSTACLE_STRIDE 9
#define CCDYN_CONTACT_LAW_SIZE 5

/* the scratch ccdyn_contact_forces needs (doubles), or CCDYN_ERR_SIZE */
int ccdyn_contact_work_size(int n_segments, int n_obstacles, int n_stations);

/*
 * The contact for n_batch states (q, qd: n_batch x n, n = 3 n_segments) of the robot of
 * parameters p: the generalized force Q_c = sum_k J_v(s_k)^T f_k into gen (n_batch x n) and,
 * each when not NULL, the stations' total contact forces (world frame, N) into force
 * (n_batch x m x 3), the normal force f_n of each obstacle on each station into
 * normal_force and the signed gaps (m; negative: penetration) into gap (n_batch x
 * n_obstacles x m each). work: ccdyn_contact_work_size doubles. Only the stations of a
 * negative gap take their Jacobian (J_v qd, J_v^T f). Returns CCDYN_OK,
 * CCDYN_ERR_SIZE (bad sizes or pointers, a station's index out of range), CCDYN_ERR_PARAM
 * (an obstacle, the law or a radius refused: ccdyn_cvode_set_contact says why),
 * CCDYN_ERR_STATE (a station's x outside [0, 1], a non-finite or out-of-chart state) or
 * CCDYN_ERR_RANGE.
 */
int ccdyn_contact_forces(int n_segments, int n_batch, const double *q, const double *qd,
                         const double *p, int n_obstacles, const double *obstacles,
                         const double *law, int n_stations, const int *index, const double *x,
                         const double *radius, double *gen, double *force, double *normal_force,
                         double *gap, double *work);

/*
 * The contact's generalized force and its derivatives for n_batch states, the arguments as
 * for ccdyn_contact_forces: Q_c into gen (n_batch x n), dQ_c/dq into dgen_dq and dQ_c/dqd
 * into dgen_dqd (n_batch x n x n each, row-major), the loop's analytic Jacobian's: dQ_c/dqd
 * = sum_k J_v^T (df/dv) J_v and dQ_c/dq = sum_k J_v^T (df/dx) J_v + J_v^T (df/dv) (dJ_v/dq qd)
 * + (dJ_v/dq)^T f_k over the touching stations, the law's derivatives analytic (exact on the
 * active set at any penetration) and dJ_v/dq analytic (from the frames' derivative kernels,
 * as the NumPy backend's jacobian_derivative). work: ccdyn_contact_work_size doubles.
 * Returns as ccdyn_contact_forces.
 */
int ccdyn_contact_derivatives(int n_segments, int n_batch, const double *q, const double *qd,
                              const double *p, int n_obstacles, const double *obstacles,
                              const double *law, int n_stations, const int *index,
                              const double *x, const double *radius, double *gen,
                              double *dgen_dq, double *dgen_dqd, double *work);

/*
 * Contact for this run (before its first ccdyn_cvode_advance; n_obstacles or n_stations 0
 * removes it): the obstacles, law and stations as for ccdyn_contact_forces, all copied. At
 * each evaluation the right-hand side adds Q_c(q, qd) beside the station loads. The analytic
 * Jacobian takes it, so the stiff default (ESDIRK, block solver) keeps its fast path: the
 * inverse dynamics' derivatives at the qdd with the contact, and dQ_c/dq and dQ_c/dqd as
 * ccdyn_contact_derivatives gives them (the law's derivatives analytic at the touching
 * stations; beside the station loads' stiffness by central differences). Returns 0, or
 * CCDYN_RUN_BAD_ARGUMENT (then see ccdyn_cvode_message).
 */
int ccdyn_cvode_set_contact(ccdyn_cvode *run, int n_obstacles, const double *obstacles,
                            const double *law, int n_stations, const int *index,
                            const double *x, const double *radius);

/*
 * A generalized force from a callback for this run (before its first ccdyn_cvode_advance;
 * NULL removes it): gen(t, q, qd, gen, user_data) at each evaluation, added to the station
 * loads'. Its derivatives are unknown, so it takes no analytic Jacobian (the run then uses
 * difference quotients: CCDYN_JACOBIAN_DIFFERENCE). Returns 0, or CCDYN_RUN_BAD_ARGUMENT.
 */
int ccdyn_cvode_set_generalized_force(ccdyn_cvode *run, ccdyn_generalized_force_fn gen,
                                      void *user_data);

/*
 * The Jacobian Newton's method uses (before the first ccdyn_cvode_advance):
 * CCDYN_JACOBIAN_DIFFERENCE (the default) or CCDYN_JACOBIAN_ANALYTIC, J = [[0, I],
 * [dqdd/dq, dqdd/dqd]] from ccdyn_forward_dynamics_derivatives at the run's constant tau.
 * The analytic Jacobian needs the Newton solver, a constant actuation (no actuation
 * callback: dtau/dq is unknown), no loads callback and no generalized-force callback
 * (constant loads and station loads are taken). Returns 0, or CCDYN_RUN_BAD_ARGUMENT (then
 * see ccdyn_cvode_message).
 */
int ccdyn_cvode_set_jacobian(ccdyn_cvode *run, int kind);

/*
 * An interrupt flag for this run (NULL: none, the default): the loop reads *flag at every
 * evaluation of the right-hand side and of the derivatives, and once it is nonzero the run
 * stops at once with CCDYN_RUN_INTERRUPTED (the state of the last accepted step kept, as for
 * a failure). Another thread (or a signal handler) sets it while ccdyn_cvode_advance runs;
 * the flag must outlive the run. Several runs may share one flag. Returns 0.
 */
int ccdyn_cvode_set_interrupt(ccdyn_cvode *run, const volatile int *flag);

/*
 * Ctrl-C for runs on the calling thread without a helper thread: with flag not NULL, SIGINT
 * sets *flag (give it to the runs with ccdyn_cvode_set_interrupt) in place of the process's
 * handler, until a call with NULL puts that handler back. Returns 1 when it did so, 0 when
 * it did nothing (no sigaction on this platform, the handler could not be set, a flag held
 * already, or NULL with none held). The flag must outlive the hold; one flag at a time.
 */
int ccdyn_cvode_catch_sigint(volatile int *flag);

/*
 * The run's right-hand side at (t, y): ydot (2n) = [qd, qdd] (with its actuation and loads),
 * and, when jac is not NULL, the Jacobian Newton's method would use there, row-major
 * 2n x 2n (jac[r * 2n + c] = d ydot_r / d y_c), computed by the very functions CVODE calls;
 * jac needs the analytic Jacobian (ccdyn_cvode_set_jacobian). For checks: it does not touch
 * the integration (but counts in the statistics). Returns 0, CCDYN_RUN_DYNAMICS_FAILED (the
 * dynamics failed; ccdyn_cvode_message says how), CCDYN_RUN_ACTUATION_FAILED,
 * CCDYN_RUN_LOADS_FAILED or CCDYN_RUN_BAD_ARGUMENT.
 */
int ccdyn_cvode_evaluate(ccdyn_cvode *run, double t, const double *y, double *ydot,
                         double *jac);

/*
 * Integrate up to t_target, writing the state at each of the n_out increasing output times
 * t_out[k] (all <= t_target, after the previous call's) to y_out[k * 2n .. k * 2n + 2n - 1].
 * *n_written: how many were written (all unless the run stopped). Returns CCDYN_RUN_OK, or
 * the reason the run stopped (then see ccdyn_cvode_stop); calls after a stop do nothing.
 */
int ccdyn_cvode_advance(ccdyn_cvode *run, double t_target, int n_out, const double *t_out,
                        double *y_out, int *n_written);

/*
 * Where a stopped run ended: *t and y (2n) at the event (CCDYN_RUN_EVENT; *event = index
 * of the event in root_index), or at the last accepted step before a failure (*event =
 * -1). *dynamics_status: the ccdyn error code when the dynamics failed (else 0), and
 * *t_failure: the time of the failing evaluation. Returns the run status.
 */
int ccdyn_cvode_stop(const ccdyn_cvode *run, double *t, double *y, int *event,
                     int *dynamics_status, double *t_failure);

/*
 * The stepper (ccdyn_gen/simulation/stepper.py): one run advanced by fixed steps with its
 * integrator's state kept between them, the input held constant over each step (zero-order
 * hold). Per step: ccdyn_cvode_set_actuation (the new input), ccdyn_cvode_set_stop_time
 * (t + dt: the integrator never steps past it, so no step straddles a jump of the input),
 * then ccdyn_cvode_advance to t + dt; ccdyn_cvode_step_batch does all three for B runs in
 * one call, ccdyn_cvode_step_one for one run (with the paper-chart rows of its state).
 */

/* From now on never step past t_stop (finite, after the time the run reached): a stepper
 * sets it again before every step. Returns 0, the status of a stopped run, or
 * CCDYN_RUN_BAD_ARGUMENT (then see ccdyn_cvode_message; the run goes on). */
int ccdyn_cvode_set_stop_time(ccdyn_cvode *run, double t_stop);

/*
 * A new constant actuation tau (n; NULL: keep it) and constant ext (CCDYN_EXT_SIZE, as for
 * ccdyn_cvode_set_loads; NULL: keep it) from the time the run reached on, for a run that
 * takes them from no callback (the analytic Jacobian follows them). At a change the
 * integrator is told: the ESDIRK evaluates f at the current state again for its next first
 * stage (its step size carries over); CVODE's Adams and BDF continue without a restart
 * (ccdyn_cvode.c says why). All copied, all finite. Returns 0, the status of a stopped run,
 * or CCDYN_RUN_BAD_ARGUMENT (then see ccdyn_cvode_message; the run goes on).
 */
int ccdyn_cvode_set_actuation(ccdyn_cvode *run, const double *tau, const double *ext);

/*
 * One step of n_runs runs of the same robot (n coordinates each), run b to t_target[b]:
 * ccdyn_cvode_set_actuation(tau + b n, ext + b CCDYN_EXT_SIZE) (tau or ext NULL: keep
 * each run's), ccdyn_cvode_set_stop_time(t_target[b]) and ccdyn_cvode_advance to
 * t_target[b], writing the state there to y_out[b 2n .. b 2n + 2n - 1] and the status to
 * status[b] (CCDYN_RUN_OK, or why the run stopped: then y_out holds ccdyn_cvode_stop's state
 * and later calls leave it there). Returns how many runs are not CCDYN_RUN_OK, or -1 for
 * bad pointers.
 */
int ccdyn_cvode_step_batch(ccdyn_cvode *const *runs, int n_runs, const double *t_target,
                           const double *tau, const double *ext, double *y_out, int *status);

/*
 * One step of one run of a robot in the bending chart (tx, ty, L per segment) with a
 * constant tau (n) and no ext: ccdyn_cvode_step_batch's for n_runs = 1, except that a tau
 * ccdyn_cvode_set_actuation refuses (not finite) returns CCDYN_RUN_BAD_ARGUMENT with nothing
 * stepped and y_out untouched. When paper_out is not NULL it also gets the state's
 * paper-chart rows (q, qd) = ((theta, r, phi), their rates) per segment, 2n, all NaN when a
 * segment is straight (theta = 0), as ccdyn_gen/simulation/stepper_rows.py has them.
 * Returns the status (CCDYN_RUN_OK, or why the run stopped: y_out then holds
 * ccdyn_cvode_stop's state).
 */
int ccdyn_cvode_step_one(ccdyn_cvode *run, double t_target, const double *tau, double *y_out,
                         double *paper_out);

/* CCDYN_STAT_COUNT statistics (counters as doubles) */
void ccdyn_cvode_stats(const ccdyn_cvode *run, double *stats);

/* the last message (CVODE's error, or why the run stopped); never NULL */
const char *ccdyn_cvode_message(const ccdyn_cvode *run);

void ccdyn_cvode_free(ccdyn_cvode *run);

/* the SUNDIALS version the library runs with, e.g. "7.9.0" (0 on success) */
int ccdyn_cvode_sundials_version(char *buffer, int size);

#endif
