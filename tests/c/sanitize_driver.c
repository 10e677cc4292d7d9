/* Drives every exported function of the generated C library over random valid and invalid
 * inputs; built with -fsanitize=address,undefined by tests/test_validation.py.
 * Arrays are allocated at exactly the documented sizes so that any out-of-bounds access
 * is caught by AddressSanitizer. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_cvode.h"   /* ccdyn_contact_forces, _derivatives (ccdyn_contact.c, linked beside) */

static double uniform(double lo, double hi) { return lo + (hi - lo) * (rand() / (double)RAND_MAX); }

int main(void)
{
    srand(7);
    long calls = 0, errors = 0;
    for (int trial = 0; trial < 300; ++trial) {
        int N = 1 + trial % 6, B = 1 + (trial / 6) % 3, n = 3 * N;
        double *q = malloc(sizeof(double) * n * B), *qd = malloc(sizeof(double) * n * B);
        double *qdd = malloc(sizeof(double) * n * B), *p = malloc(sizeof(double) * ccdyn_param_size(N));
        double *work = malloc(sizeof(double) * ccdyn_work_size(N));
        double *out = malloc(sizeof(double) * 5 * n * n * B);
        memset(p, 0, sizeof(double) * ccdyn_param_size(N));
        const int bending = (trial / 2) % 2;
        p[1] = -9.8067; p[3] = p[7] = p[11] = 1.0; p[CCDYN_P_MASS_MODEL] = trial % 2;
        p[CCDYN_P_CHART] = bending; p[CCDYN_P_DAMPING_MODEL] = (trial / 4) % 2;
        p[CCDYN_P_SLICE_INERTIA] = (trial / 8) % 2;   /* rotating slices every other 8 */
        for (int i = 0; i < N; ++i) {
            double seg[6] = {0.0325, 0.24, 15e6, 0.25, 0.255, 0.05};
            memcpy(p + CCDYN_GLOBAL_PARAMS + CCDYN_SEGMENT_PARAMS * i, seg, sizeof seg);
        }
        double *tip = p + CCDYN_GLOBAL_PARAMS + CCDYN_SEGMENT_PARAMS * N;
        if ((trial / 3) % 2) { tip[0] = 0.2; tip[1] = 0.01; tip[3] = 0.03; }   /* a payload */
        double *ext = malloc(sizeof(double) * CCDYN_EXT_SIZE * B);
        for (int k = 0; k < CCDYN_EXT_SIZE * B; ++k) ext[k] = uniform(-1, 1);
        for (int k = 0; k < n * B; ++k) {
            int c = k % 3;
            if (bending)   /* tx, ty (some exactly straight), L */
                q[k] = c == 2 ? uniform(0.05, 2.0) : (k / 3) % 3 == 0 ? 0.0 : uniform(-3, 3);
            else
                q[k] = c == 0 ? pow(10.0, uniform(-8, 0.5)) : c == 1 ? uniform(0.05, 50.0) : uniform(-4, 4);
            qd[k] = uniform(-2, 2);
            qdd[k] = uniform(-2, 2);
        }
        if (trial % 10 == 3) q[n * (B - 1) + 3 * (N - 1) + 2 * bending] = -0.1; /* theta or L */
        if (trial % 10 == 5) qd[n * B - 1] = NAN;                          /* invalid rate */
        if (trial % 10 == 7) q[1 + bending] = 0.0;                         /* invalid r or L */
        int s[9];
        s[0] = ccdyn_generalized_forces(N, B, q, qd, qdd, p, work, out);
        s[1] = ccdyn_load_terms(N, B, q, qd, qdd, p, work, out);
        s[2] = ccdyn_mass_matrix(N, B, q, p, work, out);
        s[3] = ccdyn_actuator_jacobian(N, B, q, p, out);
        s[4] = ccdyn_inverse_dynamics(N, B, q, qd, qdd, p, work, out);
        s[5] = ccdyn_forward_dynamics(N, B, trial % 4, q, qd, qdd, p, work, out);   /* 2: aba */
        const int s_ext = ccdyn_forward_dynamics_ext(N, B, CCDYN_FD_ABA, q, qd, qdd, ext, p,
                                                     work, out);
        if ((trial % 10 == 3 || trial % 10 == 5 || trial % 10 == 7) && s_ext != CCDYN_ERR_STATE) {
            fprintf(stderr, "invalid input accepted by forward_dynamics_ext (aba)\n");
            return 1;
        }
        if (ccdyn_forward_dynamics(N, B, 4, q, qd, qdd, p, work, out) != CCDYN_ERR_SIZE) {
            fprintf(stderr, "forward dynamics method 4 accepted\n");
            return 1;
        }
        s[6] = ccdyn_energy(N, B, q, qd, p, work, out);
        {   /* the stations (ccdyn_kinematics.c): 3 per state, exact output sizes */
            const int M = 3, idx[3] = {0, N - 1, (trial / 5) % N};
            const double xs[3] = {0.0, 1.0, uniform(0, 1)};
            const int body[3] = {0, 1, trial % 2};
            double *pos = malloc(sizeof(double) * 3 * M * B);
            double *rot = malloc(sizeof(double) * 9 * M * B);
            double *jac = malloc(sizeof(double) * 6 * n * M * B);
            double *gen = malloc(sizeof(double) * n * B);
            double *wrench = malloc(sizeof(double) * 6 * M * B);
            double *swork = malloc(sizeof(double) * ccdyn_stations_work_size(N));
            for (int k = 0; k < 6 * M * B; ++k) wrench[k] = uniform(-1, 1);
            const int st = ccdyn_stations(N, B, M, q, idx, xs, p, pos, rot, jac, swork);
            const int sf = ccdyn_station_forces(N, B, M, q, idx, xs, wrench, body, p, gen, swork);
            const int sg = ccdyn_forward_dynamics_gen(N, B, CCDYN_FD_ABA, q, qd, qdd, ext, gen,
                                                      p, work, out);
            const int bad_idx[1] = {N}, neg_idx[1] = {-1};
            const double bad_x[1] = {1.5};
            if ((trial % 10 == 3 || trial % 10 == 7)
                && (st != CCDYN_ERR_STATE || sf != CCDYN_ERR_STATE)) {
                fprintf(stderr, "invalid state accepted by the stations\n");
                return 1;
            }
            if ((trial % 10 == 3 || trial % 10 == 5 || trial % 10 == 7) && sg != CCDYN_ERR_STATE) {
                fprintf(stderr, "invalid input accepted by forward_dynamics_gen\n");
                return 1;
            }
            if (ccdyn_stations(N, B, 1, q, bad_idx, xs, p, pos, rot, NULL, swork)
                    != CCDYN_ERR_SIZE
                || ccdyn_stations(N, B, 1, q, neg_idx, xs, p, pos, rot, NULL, swork)
                    != CCDYN_ERR_SIZE
                || ccdyn_stations(N, B, 1, q, idx, bad_x, p, pos, rot, jac, swork)
                    != CCDYN_ERR_STATE) {
                fprintf(stderr, "a bad station accepted\n");
                return 1;
            }
            calls += 3;
            errors += (st != 0) + (sf != 0) + (sg != 0);
            free(pos); free(rot); free(jac); free(gen); free(wrench); free(swork);
        }
        {   /* contact (ccdyn_contact.c): the four obstacles near the base, 5 stations per
               state (some inside), exact output sizes; then a bad obstacle and a bad law */
            const int M = 5, K = 5;
            int idx[5];
            double xs[5], radius[5];
            for (int k = 0; k < M; ++k) {
                idx[k] = (k + trial) % N;
                xs[k] = k == 0 ? 0.0 : k == 1 ? 1.0 : uniform(0, 1);
                radius[k] = uniform(0.0, 0.05);
            }
            double obstacles[5 * CCDYN_OBSTACLE_STRIDE] = {
                CCDYN_OBSTACLE_PLANE, 0, 0, 0.1, 0, 0, 1, 0, 0,
                CCDYN_OBSTACLE_SPHERE, 0.02, 0, 0.1, 0, 0, 0, 0.08, 0,
                CCDYN_OBSTACLE_CYLINDER, 0, 0, 0, 0, 0, 1, 0.03, 0,
                CCDYN_OBSTACLE_CYLINDER, 0.02, -0.1, 0.05, 0, 1, 0, 0.04, 0.2,
                CCDYN_OBSTACLE_TUBE, 0, 0, 0, 0, 0, 1, 0.05, 0};
            double law[CCDYN_CONTACT_LAW_SIZE] = {2e5, 1.5, 1.0, trial % 2 ? 0.3 : 0.0, 0.01};
            double *gen = malloc(sizeof(double) * n * B);
            double *force = malloc(sizeof(double) * 3 * M * B);
            double *fn = malloc(sizeof(double) * K * M * B), *gap = malloc(sizeof(double) * K * M * B);
            double *cwork = malloc(sizeof(double) * ccdyn_contact_work_size(N, K, M));
            const int sc = ccdyn_contact_forces(N, B, q, qd, p, K, obstacles, law, M, idx, xs,
                                                radius, gen, force, fn, gap, cwork);
            const int sn = ccdyn_contact_forces(N, B, q, qd, p, K, obstacles, law, M, idx, xs,
                                                radius, gen, NULL, NULL, NULL, cwork);
            if ((trial % 10 == 3 || trial % 10 == 5 || trial % 10 == 7)
                && (sc != CCDYN_ERR_STATE || sn != CCDYN_ERR_STATE)) {
                fprintf(stderr, "invalid state accepted by the contact\n");
                return 1;
            }
            {   /* the derivatives (ccdyn_contact_derivatives), the same states */
                double *dq = malloc(sizeof(double) * n * n * B);
                double *dqd = malloc(sizeof(double) * n * n * B);
                const int sd = ccdyn_contact_derivatives(N, B, q, qd, p, K, obstacles, law, M,
                                                         idx, xs, radius, gen, dq, dqd, cwork);
                if ((trial % 10 == 3 || trial % 10 == 5 || trial % 10 == 7)
                    && sd != CCDYN_ERR_STATE) {
                    fprintf(stderr, "invalid state accepted by the contact's derivatives\n");
                    return 1;
                }
                calls += 1;
                errors += sd != 0;
                free(dq); free(dqd);
            }
            obstacles[0] = 9.0;
            const int bad_kind = ccdyn_contact_forces(N, B, q, qd, p, K, obstacles, law, M, idx,
                                                      xs, radius, gen, NULL, NULL, NULL, cwork);
            obstacles[0] = CCDYN_OBSTACLE_PLANE;
            law[1] = 0.5;
            const int bad_law = ccdyn_contact_forces(N, B, q, qd, p, K, obstacles, law, M, idx,
                                                     xs, radius, gen, NULL, NULL, NULL, cwork);
            if (bad_kind != CCDYN_ERR_PARAM || bad_law != CCDYN_ERR_PARAM) {
                fprintf(stderr, "a bad obstacle or contact law accepted\n");
                return 1;
            }
            calls += 4;
            errors += (sc != 0) + (sn != 0) + 2;
            free(gen); free(force); free(fn); free(gap); free(cwork);
        }
        s[7] = ccdyn_generalized_forces(0, B, q, qd, qdd, p, work, out);  /* bad size */
        if (s[7] != CCDYN_ERR_SIZE) { fprintf(stderr, "n_segments = 0 accepted\n"); return 1; }
        p[CCDYN_P_CHART] = 2.0;                                            /* bad flag */
        s[8] = ccdyn_mass_matrix(N, B, q, p, work, out);
        p[CCDYN_P_CHART] = bending;
        if (s[8] != CCDYN_ERR_PARAM) { fprintf(stderr, "chart flag 2 accepted\n"); return 1; }
        const double slice_flag = p[CCDYN_P_SLICE_INERTIA];
        p[CCDYN_P_SLICE_INERTIA] = 0.5;                                    /* bad flag */
        if (ccdyn_mass_matrix(N, B, q, p, work, out) != CCDYN_ERR_PARAM) {
            fprintf(stderr, "slice inertia flag 0.5 accepted\n");
            return 1;
        }
        p[CCDYN_P_SLICE_INERTIA] = slice_flag;
        for (int k = 0; k < 7; ++k) {
            calls++;
            if (s[k] != 0) errors++;
            if ((trial % 10 == 3 || trial % 10 == 5 || trial % 10 == 7) && s[k] != CCDYN_ERR_STATE
                && !(trial % 10 == 5 && (k == 2 || k == 3))) {  /* those take no qd */
                fprintf(stderr, "invalid input accepted by function %d (status %d)\n", k, s[k]);
                return 1;
            }
        }
        free(q); free(qd); free(qdd); free(p); free(work); free(out); free(ext);
    }
    printf("calls %ld errors %ld\n", calls, errors);
    return 0;
}
