/* Times inverse dynamics and the forward-dynamics methods called from C in a loop (used by
 * `ccdyn bench`, the forward-dynamics table), on the calling thread's CPU clock, in
 * alternating rounds so that a drift of the machine's speed hits every method alike.
 * usage: fd_harness N_SEGMENTS CALLS REPEATS  (paper chart, the bench state of api_harness.c)
 * prints: <name> <median microseconds per call>  for inverse_dynamics and fd_<method> */
#include "harness.h"

#define N_TIMED 4

int main(int argc, char **argv)
{
    if (argc != 4) return 2;
    int N = atoi(argv[1]), calls = atoi(argv[2]), repeats = atoi(argv[3]);
    int n = ccdyn_n_dof(N), np_ = ccdyn_param_size(N), nw = ccdyn_work_size(N);
    if (n < 0 || calls < 1 || repeats < 1) return 2;
    double *q = malloc(sizeof(double) * n), *qd = malloc(sizeof(double) * n);
    double *qdd = malloc(sizeof(double) * n), *out = malloc(sizeof(double) * n);
    double *p = calloc(np_, sizeof(double)), *work = malloc(sizeof(double) * nw);
    double *t = malloc(sizeof(double) * repeats * N_TIMED);
    double seg[6] = {0.0325, 0.24, 15e6, 0.25, 0.255, 0.05}, kappa = 0.13;
    p[1] = -9.8067;
    p[3] = p[7] = p[11] = 1.0;
    for (int i = 0; i < N; ++i) {
        memcpy(p + CCDYN_GLOBAL_PARAMS + CCDYN_SEGMENT_PARAMS * i, seg, sizeof seg);
        q[3 * i] = 0.24 * kappa + 0.01;
        q[3 * i + 1] = 1.0 / kappa + 0.01;
        q[3 * i + 2] = -1.5707963267948966 + 0.01;
    }
    for (int k = 0; k < n; ++k) { qd[k] = 0.1 * (k % 3); qdd[k] = 0.2 * ((k + 1) % 3); }
    const char *names[N_TIMED] = {"inverse_dynamics", "fd_cholesky", "fd_aba", "fd_direct"};
    const int methods[N_TIMED] = {-1, CCDYN_FD_CHOLESKY, CCDYN_FD_ABA, CCDYN_FD_DIRECT};
    for (int r = 0; r < repeats; ++r)
        for (int f = 0; f < N_TIMED; ++f) {
            double t0 = now();
            for (int c = 0; c < calls; ++c) {
                int s = methods[f] < 0
                            ? ccdyn_inverse_dynamics(N, 1, q, qd, qdd, p, work, out)
                            : ccdyn_forward_dynamics(N, 1, methods[f], q, qd, qdd, p, work, out);
                if (s != 0) { fprintf(stderr, "%s failed: %d\n", names[f], s); return 1; }
                sink = out[0];
            }
            t[f * repeats + r] = (now() - t0) / calls * 1e6;
        }
    for (int f = 0; f < N_TIMED; ++f) {
        qsort(t + f * repeats, repeats, sizeof(double), cmp);
        printf("%s %.6f\n", names[f], t[f * repeats + repeats / 2]);
    }
    return 0;
}
