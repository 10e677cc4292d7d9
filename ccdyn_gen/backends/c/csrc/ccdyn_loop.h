/*
 * ccdyn_loop: the compiled simulation loop's driver and the interface of its integrators.
 * Internal to the loop (ccdyn_loop.c, ccdyn_loop_stations.c, ccdyn_cvode.c,
 * ccdyn_loop_esdirk.c), not part of its cffi interface (that is ccdyn_cvode.h). Hand-written,
 * not generated.
 *
 * The driver (ccdyn_loop.c) owns the run: its parameters, actuation and loads, the
 * right-hand side and the derivative terms with the callbacks into Python, the output loop,
 * the events' thresholds, the statistics it counts itself, the interrupt flag, and why a run
 * stopped. It does not care which integrator runs: each integrator is a ccdyn_integrator, a
 * table of the functions below, chosen by the run's method (CCDYN_CVODE_ADAMS and _BDF:
 * ccdyn_cvode_integrator, SUNDIALS CVODE in ccdyn_cvode.c; CCDYN_CVODE_ESDIRK:
 * ccdyn_esdirk_integrator, ccdyn_loop_esdirk.c over ccdyn_esdirk.c). A new integrator is
 * one more table and one more method value.
 */
#ifndef CCDYN_LOOP_H
#define CCDYN_LOOP_H

#include "ccdyn.h"
#include "ccdyn_cvode.h"

/* what ccdyn_integrator.advance returns */
#define CCDYN_STEP_REACHED 0   /* the state at tout */
#define CCDYN_STEP_ROOT 1      /* a terminal event before tout: the state at the event */
#define CCDYN_STEP_FAILED (-1) /* the integrator or a callback failed (see failed below) */

typedef struct ccdyn_integrator ccdyn_integrator;

struct ccdyn_cvode {
    int n_segments, n, fd_method, status, dynamics_status, event, started, n_roots;
    int has_loads, jacobian, block_solver;
    int method;             /* CCDYN_CVODE_ADAMS, _BDF, _ESDIRK or _ESDIRK4 */
    int n_options;          /* the integrator's options (ccdyn_cvode_create, copied): */
    double *options;        /* its own file names and reads them (ccdyn_loop_option) */
    long dynamics_calls, derivative_calls;
    double t0, t_stop, t_end, t_failure, rtol;
    double *p, *work, *tau, *tau_buf, *root_threshold, *y0, *y_end, *atol;
    double *y;              /* 2n: the integrator's output (advance writes it) */
    double ext[CCDYN_EXT_SIZE], ext_buf[CCDYN_EXT_SIZE], pose[CCDYN_POSE_SIZE];
    double *dwork, *dout;   /* analytic Jacobian: derivative scratch, 3 n^2 output (the
                               block solver's K, C, H) */
    double *dfull;          /* 3 n^2: dqdd/d(q, qd, tau) for the whole Jacobian */
    int *root_index;
    ccdyn_actuation_fn actuation;
    void *user_data;
    ccdyn_loads_fn loads;
    void *loads_data;
    const volatile int *interrupt;   /* ccdyn_cvode_set_interrupt (NULL: none) */
    const ccdyn_integrator *integrator;
    void *state;            /* the integrator's own (its create makes it, its free frees it) */
    char message[512];
    /* loads at stations (ccdyn_cvode_set_station_loads) and the generalized-force callback
       (ccdyn_cvode_set_generalized_force): gen (n) is their sum at the last evaluation */
    int n_station_loads, *station_index, *station_body;
    double *station_x, *station_wrench, *station_work, *gen, *gen_buf, *gen_scratch;
    ccdyn_generalized_force_fn generalized_force;
    void *generalized_force_data;
    /* contact with obstacles (ccdyn_cvode_set_contact, ccdyn_contact.c): n_contact stations
       (0: none), their segment index, slice x and radius, the obstacle table, the law, the
       evaluation's scratch (also dQ_c/dq's: ccdyn_contact_stiffness), Q_c (n) and
       dQ_c/dqd (n^2) */
    int n_contact, n_obstacles, *contact_index;
    double *contact_obstacles, contact_law[CCDYN_CONTACT_LAW_SIZE], *contact_x, *contact_radius;
    double *contact_work, *contact_gen, *contact_dqd;
};

/*
 * An integrator of the loop. Each function takes the run; the integrator keeps its own data
 * in run->state and reads its tolerances and events from the run, and its options from
 * run->options (checked by its create with ccdyn_loop_option: the driver only copies them).
 */
struct ccdyn_integrator {
    const char *name;
    /* its options: how many, and their names (the entries of run->options, in order) */
    int n_options;
    const char *const *option_names;
    /* make run->state for y(t0) = run->y0 (or later, at the first advance): NULL, or why
       not (the driver adds run->message when set) */
    const char *(*create)(ccdyn_cvode *run);
    /* kind CCDYN_JACOBIAN_*, after the driver's checks (and, for the analytic one, its
       scratch run->dwork, dout, dfull): 0, or CCDYN_RUN_BAD_ARGUMENT with run->message */
    int (*set_jacobian)(ccdyn_cvode *run, int kind);
    /* step on towards tout (never past run->t_stop) and write y(tout) (or the state at an
       event) to run->y and the time to *tret: CCDYN_STEP_*; a failure keeps its own flag */
    int (*advance)(ccdyn_cvode *run, double tout, double *tret);
    /* the last accepted step: 1 and (*t, y 2n), or 0 when there is none */
    int (*current)(ccdyn_cvode *run, double *t, double *y);
    /* the index into run->root_index of the event that stopped the run */
    int (*event)(ccdyn_cvode *run);
    /* after a failure that was not a callback's: run->message says how; returns the run
       status (CCDYN_RUN_SOLVER_FAILED, or CCDYN_RUN_BAD_ARGUMENT for a setup failure) */
    int (*failed)(ccdyn_cvode *run);
    /* its entries of the CCDYN_STAT_* statistics (zeroed before; the driver fills
       CCDYN_STAT_DYNAMICS_CALLS and _DERIVATIVE_CALLS) */
    void (*stats)(const ccdyn_cvode *run, double *stats);
    void (*free)(ccdyn_cvode *run);
    /* the stepper's (ccdyn_cvode_set_stop_time): never step past t_stop from now on (t_stop
       after the time the run reached; before the first advance the create's t_stop is
       run->t_stop): 0, or CCDYN_RUN_BAD_ARGUMENT with run->message */
    int (*set_stop)(ccdyn_cvode *run, double t_stop);
    /* the stepper's (ccdyn_cvode_set_actuation): the constant actuation or loads changed at
       the time the run reached (after its first advance); what the integrator does at the
       jump of its input. A failure of the dynamics there is kept and ends the next advance */
    void (*input_changed)(ccdyn_cvode *run);
};

extern const ccdyn_integrator ccdyn_cvode_integrator;
extern const ccdyn_integrator ccdyn_esdirk_integrator;

/* ---- the driver's functions the integrators call ----------------------------------------- */

/* ydot = [qd, qdd] at (t, y): 0, or -1 (the run's status or dynamics_status says why) */
int ccdyn_loop_rhs(double t, const double *y, double *ydot, void *run);
/* the residual ID(q, qd, qdd) - J_act^T tau - gen at (t, y) and qdd, with ccdyn_loop_rhs's
   inputs (the ESDIRK's Newton iteration: ccdyn_esdirk_set_residual) */
int ccdyn_loop_residual(double t, const double *y, const double *qdd, double *res, void *run);
/* K, C, H of the derivatives at (t, y) into terms (3 n^2, column-major): 0 or -1 */
int ccdyn_loop_terms(double t, const double *y, double *terms, void *run);
/* J = [[0, I], [dqdd/dq, dqdd/dqd]] at (t, y) into a (2n x 2n, column-major): 0 or -1 */
int ccdyn_loop_jacobian(double t, const double *y, double *a, ccdyn_cvode *run);
void ccdyn_loop_message(ccdyn_cvode *run, const char *text);
/* the integrator's option run->options[slot], checked: a number (no NaN) in [lo, hi] and,
   when whole, an integer, into *value: 0, or -1 with run->message naming the option and
   the rule it broke */
int ccdyn_loop_option(ccdyn_cvode *run, int slot, double lo, double hi, int whole,
                      double *value);
/* a new array of count doubles, a copy of src when not NULL; NULL when out of memory */
double *ccdyn_loop_doubles(const double *src, int count);

/* the generalized forces at stations beyond the actuation: station loads or contact (their
   derivatives then take the station path of ccdyn_loop_stations.c) */
static inline int ccdyn_loop_has_stations(const ccdyn_cvode *run)
{
    return run->n_station_loads > 0 || run->n_contact > 0;
}

/* ccdyn_loop_stations.c: gen (n) = the station loads' + the callback's generalized force at
   (t, y): CCDYN_OK, a ccdyn status, or 1 when the callback failed (run->status says so) */
int ccdyn_loop_generalized_force(ccdyn_cvode *run, double t, const double *y, double *gen);
/* d gen / dq at y = [q, qd] of the station loads and the contact (n x n, row-major; *dgen
   points into the run's scratch): CCDYN_OK or a ccdyn status */
int ccdyn_loop_station_stiffness(ccdyn_cvode *run, const double *y, double **dgen);
/* K, C, H (3 n^2, row-major) of the forward dynamics with the station loads: their qdd and
   their stiffness included */
int ccdyn_loop_station_terms(ccdyn_cvode *run, const double *y, double *terms);
/* dqdd/dq, dqdd/dqd (n x n each) into run->dfull from ccdyn_loop_station_terms */
int ccdyn_loop_station_derivatives(ccdyn_cvode *run, const double *y);
/* run->gen and the scratch the station path needs (once): 0, or -1 out of memory */
int ccdyn_loop_gen_buffers(ccdyn_cvode *run);
/* free run->gen when nothing adds to it any more (no station loads, contact or callback) */
void ccdyn_loop_release_gen(ccdyn_cvode *run);

/* ccdyn_contact.c: one state's contact (ccdyn_cvode.h's ccdyn_contact_forces) */
typedef struct {
    int n_obstacles, n_stations;
    const double *obstacles, *law;   /* CCDYN_OBSTACLE_STRIDE per obstacle; the law */
    const int *index;
    const double *x, *radius;
} ccdyn_contact_spec;
/* NULL, or why the obstacle table, the law or the radii are refused */
const char *ccdyn_contact_check(int n_obstacles, const double *obstacles, const double *law,
                                int n_stations, const double *radius);
/* Q_c (n) into gen and, when not NULL, dQ_c/dqd (n x n, row-major), the stations' forces
   (m x 3), f_n and the gaps (n_obstacles x m); work: ccdyn_contact_work_size doubles */
int ccdyn_contact_one(const ccdyn_contact_spec *spec, int N, const double *q, const double *qd,
                      const double *p, double *gen, double *dgen_dqd, double *force,
                      double *normal_force, double *gap, double *work);
/* dQ_c/dq (n x n, row-major) added into dgen_dq: the law's derivatives and the station
   Jacobians' analytic (ccdyn_contact.c); work: ccdyn_contact_work_size doubles */
int ccdyn_contact_stiffness(const ccdyn_contact_spec *spec, int N, const double *q,
                            const double *qd, const double *p, double *dgen_dq, double *work);
/* ccdyn_loop_stations.c: the run's contact, Q_c at (q, qd) into gen and dQ_c/dqd into
   dgen_dqd unless NULL; and its release */
int ccdyn_loop_contact_force(ccdyn_cvode *run, const double *q, const double *qd,
                             double *gen, double *dgen_dqd);
void ccdyn_loop_free_contact(ccdyn_cvode *run);

/* ccdyn_batch_derivatives.c (the library's declaration is in ccdyn_internal.h, which the
   loop does not include): the forward dynamics' derivatives of one state for the loop's dense
   Jacobian, the slices' rotation taken (an iteration matrix, not the exact derivatives) */
int ccdyn_loop_forward_dynamics_derivatives(int n_segments, const double *q, const double *qd,
                                            const double *tau, const double *ext,
                                            const double *p, double *work, double *out);

#endif
