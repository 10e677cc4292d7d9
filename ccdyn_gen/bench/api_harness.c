/* Times the generated C kernels called from C in a loop (used by `ccdyn bench`), on the
 * calling thread's CPU clock (what a busy neighbour on a shared machine does not inflate).
 * usage: bench_harness N_SEGMENTS CALLS REPEATS [CHART [KAPPA]]  (CHART 0 paper, 1 bending;
 *        every segment at curvature KAPPA rad/m, default 0.13, as bench.py's state: theta =
 *        0.24 KAPPA + 0.01, r = 1/KAPPA + 0.01, phi = -pi/2 + 0.01)
 * prints: <function> <median microseconds per call>  for each timed function (the dynamics,
 *         then the tip frame's pose and geometric Jacobian: ccdyn_stations at segment N, x = 1) */
#include "harness.h"

int main(int argc, char **argv)
{
    if (argc < 4 || argc > 6) return 2;
    int N = atoi(argv[1]), calls = atoi(argv[2]), repeats = atoi(argv[3]);
    int chart = argc >= 5 ? atoi(argv[4]) : CCDYN_CHART_PAPER;
    double kappa = argc == 6 ? atof(argv[5]) : 0.13;
    int n = ccdyn_n_dof(N), np_ = ccdyn_param_size(N), nw = ccdyn_work_size(N);
    if (n < 0 || calls < 1 || repeats < 1) return 2;
    double *q = malloc(sizeof(double) * n), *qd = malloc(sizeof(double) * n);
    double *qdd = malloc(sizeof(double) * n), *out = malloc(sizeof(double) * n * n);
    double *p = calloc(np_, sizeof(double)), *work = malloc(sizeof(double) * nw);
    double *t = malloc(sizeof(double) * repeats);
    double seg[6] = {0.0325, 0.24, 15e6, 0.25, 0.255, 0.05};
    p[1] = -9.8067;
    p[3] = p[7] = p[11] = 1.0;
    p[CCDYN_P_CHART] = chart;
    for (int i = 0; i < N; ++i) {
        memcpy(p + CCDYN_GLOBAL_PARAMS + CCDYN_SEGMENT_PARAMS * i, seg, sizeof seg);
        double theta = 0.24 * kappa + 0.01, r = 1.0 / kappa + 0.01, phi = -1.5707963267948966 + 0.01;
        q[3 * i] = chart ? theta * cos(phi) : theta;
        q[3 * i + 1] = chart ? theta * sin(phi) : r;
        q[3 * i + 2] = chart ? theta * r : phi;
    }
    for (int k = 0; k < n; ++k) { qd[k] = 0.1 * (k % 3); qdd[k] = 0.2 * ((k + 1) % 3); }
    const char *names[6] = {"generalized_forces", "inverse_dynamics", "mass_matrix",
                            "forward_dynamics", "tip_pose", "tip_jacobian"};
    const int tip = N - 1;
    const double x1 = 1.0;
    double *pose = malloc(sizeof(double) * 12), *jac = malloc(sizeof(double) * 6 * n);
    double *swork = malloc(sizeof(double) * ccdyn_stations_work_size(N));
    for (int f = 0; f < 6; ++f) {
        for (int r = 0; r < repeats; ++r) {
            double t0 = now();
            for (int c = 0; c < calls; ++c) {
                int s = 0;
                if (f == 0) s = ccdyn_generalized_forces(N, 1, q, qd, qdd, p, work, out);
                if (f == 1) s = ccdyn_inverse_dynamics(N, 1, q, qd, qdd, p, work, out);
                if (f == 2) s = ccdyn_mass_matrix(N, 1, q, p, work, out);
                if (f == 3) s = ccdyn_forward_dynamics(N, 1, 0, q, qd, qdd, p, work, out);
                if (f == 4)
                    s = ccdyn_stations(N, 1, 1, q, &tip, &x1, p, pose, pose + 3, NULL, swork);
                if (f == 5) {
                    s = ccdyn_stations(N, 1, 1, q, &tip, &x1, p, pose, pose + 3, jac, swork);
                    out[0] = jac[0];
                }
                if (s != 0) { fprintf(stderr, "%s failed: %d\n", names[f], s); return 1; }
                sink = out[0];
            }
            t[r] = (now() - t0) / calls * 1e6;
        }
        qsort(t, repeats, sizeof(double), cmp);
        printf("%s %.6f\n", names[f], t[repeats / 2]);
    }
    return 0;
}
