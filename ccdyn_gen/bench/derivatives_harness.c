/* Times the analytic derivatives against the dynamics they differentiate, called from C in a
 * loop (used by ccdyn_gen/bench/derivatives.py). The functions are timed in alternating
 * rounds (so a drift of the machine's speed hits every column alike), on the thread's CPU
 * clock (CLOCK_THREAD_CPUTIME_ID: time spent descheduled on a shared machine is not counted).
 * usage: bench_derivatives_harness N_SEGMENTS CALLS ROUNDS [CHART [ONLY]]  (CHART 0 paper,
 *        1 bending; ONLY: time just the function of that name, e.g. under perf record)
 * prints: <function> <median microseconds per call>  for each timed function, then
 *         ratio:<derivatives>/<dynamics> <median over the rounds of the per-round ratio> */
#include "harness.h"
#include "ccdyn_derivatives.h"

enum { F_ID, F_GF, F_ID_D, F_FD, F_FD_D, N_FUNCTIONS };

int main(int argc, char **argv)
{
    if (argc < 4 || argc > 6) return 2;
    int N = atoi(argv[1]), calls = atoi(argv[2]), rounds = atoi(argv[3]);
    int chart = argc >= 5 ? atoi(argv[4]) : CCDYN_CHART_PAPER;
    const char *only = argc == 6 ? argv[5] : NULL;
    int n = ccdyn_n_dof(N), np_ = ccdyn_param_size(N), nw = ccdyn_work_size(N);
    int nwd = ccdyn_derivatives_work_size(N);
    if (n < 0 || calls < 1 || rounds < 1) return 2;
    double *q = malloc(sizeof(double) * n), *qd = malloc(sizeof(double) * n);
    double *qdd = malloc(sizeof(double) * n), *out = malloc(sizeof(double) * 3 * n * n);
    double *p = calloc(np_, sizeof(double)), *work = malloc(sizeof(double) * nw);
    double *dwork = malloc(sizeof(double) * nwd);
    double *t = malloc(sizeof(double) * rounds * N_FUNCTIONS);
    double seg[6] = {0.0325, 0.24, 15e6, 0.25, 0.255, 0.05};
    p[1] = -9.8067;
    p[3] = p[7] = p[11] = 1.0;
    p[CCDYN_P_CHART] = chart;
    for (int i = 0; i < N; ++i) {
        memcpy(p + CCDYN_GLOBAL_PARAMS + CCDYN_SEGMENT_PARAMS * i, seg, sizeof seg);
        double theta = 0.0312 + 0.01 * i, r = 1.0 / 0.13, phi = -1.5707963 + 0.1 * i;
        q[3 * i] = chart ? theta * cos(phi) : theta;
        q[3 * i + 1] = chart ? theta * sin(phi) : r;
        q[3 * i + 2] = chart ? theta * r : phi;
    }
    for (int k = 0; k < n; ++k) { qd[k] = 0.1 * (k % 3); qdd[k] = 0.2 * ((k + 1) % 3); }
    const char *names[N_FUNCTIONS] = {"inverse_dynamics", "generalized_forces",
                                      "inverse_dynamics_derivatives", "forward_dynamics",
                                      "forward_dynamics_derivatives"};
    int timed = only == NULL;
    for (int f = 0; f < N_FUNCTIONS; ++f) timed |= only && strcmp(only, names[f]) == 0;
    if (!timed) { fprintf(stderr, "no function %s\n", only); return 2; }
    for (int r = 0; r < rounds; ++r)
        for (int f = 0; f < N_FUNCTIONS; ++f) {
            if (only && strcmp(only, names[f]) != 0) continue;
            double t0 = now();
            for (int c = 0; c < calls; ++c) {
                int s = 0;
                if (f == F_ID) s = ccdyn_inverse_dynamics(N, 1, q, qd, qdd, p, work, out);
                if (f == F_GF) s = ccdyn_generalized_forces(N, 1, q, qd, qdd, p, work, out);
                if (f == F_ID_D)
                    s = ccdyn_inverse_dynamics_derivatives(N, 1, q, qd, qdd, p, dwork, out);
                if (f == F_FD) s = ccdyn_forward_dynamics(N, 1, 0, q, qd, qdd, p, work, out);
                if (f == F_FD_D)
                    s = ccdyn_forward_dynamics_derivatives(N, 1, q, qd, qdd, p, dwork, out, NULL);
                if (s != 0) { fprintf(stderr, "%s failed: %d\n", names[f], s); return 1; }
                sink = out[0];
            }
            t[f * rounds + r] = (now() - t0) / calls * 1e6;
        }
    const int pairs[3][2] = {{F_ID_D, F_ID}, {F_ID_D, F_GF}, {F_FD_D, F_FD}};
    double *ratio = malloc(sizeof(double) * rounds);
    for (int k = 0; k < 3; ++k) {
        const int a = pairs[k][0], b = pairs[k][1];
        if (only) continue;   /* one function: no ratios */
        for (int r = 0; r < rounds; ++r) ratio[r] = t[a * rounds + r] / t[b * rounds + r];
        qsort(ratio, rounds, sizeof(double), cmp);
        printf("ratio:%s/%s %.6f\n", names[a], names[b], ratio[rounds / 2]);
    }
    for (int f = 0; f < N_FUNCTIONS; ++f) {
        if (only && strcmp(only, names[f]) != 0) continue;
        qsort(t + f * rounds, rounds, sizeof(double), cmp);
        printf("%s %.6f\n", names[f], t[f * rounds + rounds / 2]);
    }
    return 0;
}
