/* Harmonic coordinates bench: an icosphere model (40,962 vertices) inside
 * star cages of 42 and 162 vertices, at grid resolutions 32, 64, 128.
 * Prints the time split, multigrid work to a relative residual of 1e-6,
 * plain Jacobi capped at 2000 sweeps (and the multigrid work to reach the
 * residual Jacobi reached), the raw reconstruction error relative to the
 * model diagonal and the rest-pose surface-area change of the model
 * (p' = W V with the rest cage; docs/REFERENCES.md, T3), with the thesis's
 * hat boundary values ("hat") and the linear-precision boundary values
 * ("lin"). Each configuration runs on the CPU solver (all cores) and on the
 * OpenCL solver (the default device; rows "cl"), side by side; the CPU path
 * skips the 128 "lin" rows to keep the bench short. Set CB_BENCH_QUICK=1 for
 * 32 and 64 only. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fixtures.h"

static double mesh_area(const double *v, const uint32_t *t, size_t nt)
{
    double a = 0;
    for (size_t i = 0; i < nt; i++) {
        const double *p = v + 3 * t[3 * i], *q = v + 3 * t[3 * i + 1],
                     *r = v + 3 * t[3 * i + 2];
        double e1[3], e2[3];
        for (int k = 0; k < 3; k++) e1[k] = q[k] - p[k], e2[k] = r[k] - p[k];
        double c[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                       e1[0] * e2[1] - e1[1] * e2[0]};
        a += 0.5 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
    }
    return a;
}

static int run(const cb_mesh *cage, const cb_mesh *model, int res, cb_harmonic_solver s,
               int max_it, double tol, int lin, cb_cl_engine *eng, cb_harmonic_report *r,
               double *area_change, double *minw)
{
    cb_harmonic_options o = {.resolution = res,
                             .solver = s,
                             .max_iterations = max_it,
                             .tolerance = tol,
                             .boundary = (cb_harmonic_boundary)lin,
                             .cl_engine = eng};
    cb_weights w;
    cb_error e;
    if (cb_bind_harmonic(cage, model->verts, model->nverts, &o, &w, r, &e) != CB_OK) {
        fprintf(stderr, "bind failed: %s\n", e.message);
        return 1;
    }
    if (minw) {
        *minw = 0;
        for (size_t i = 0; i < w.npoints * w.ncols; i++) *minw = fmin(*minw, w.w[i]);
    }
    if (area_change) {
        double *out = malloc(3 * model->nverts * sizeof *out);
        if (!out || cb_deform(&w, cage, cage->verts, 1, NULL, NULL, out, &e) != CB_OK) {
            fprintf(stderr, "deform failed\n");
            free(out);
            cb_weights_free(&w);
            return 1;
        }
        double a0 = mesh_area(model->verts, model->tris, model->ntris);
        double a1 = mesh_area(out, model->tris, model->ntris);
        *area_change = (a1 - a0) / a0;
        free(out);
    }
    cb_weights_free(&w);
    return 0;
}

int main(void)
{
    int quick = getenv("CB_BENCH_QUICK") != NULL;
    cb_mesh model = {0}, cages[2] = {{0}, {0}};
    if (fx_icosphere(&model, 6, 0.55) != CB_OK || fx_star_cage(&cages[0], 1, 7) != CB_OK ||
        fx_star_cage(&cages[1], 2, 7) != CB_OK) {
        fprintf(stderr, "fixtures failed\n");
        return 1;
    }
    cb_cl_engine *eng = NULL;
    cb_error ee;
    if (cb_cl_engine_create(NULL, &eng, &ee) != CB_OK) {
        printf("no OpenCL engine (%s): CPU rows only\n", ee.message);
        eng = NULL;
    } else {
        /* warm-up: the first build of the harmonic program is not timed */
        cb_harmonic_report rw;
        if (run(&cages[0], &model, 16, CB_SOLVER_MULTIGRID, 0, 1e-3, 0, eng, &rw, NULL, NULL))
            return 1;
        printf("OpenCL device: %s\n", cb_cl_engine_device(eng)->name);
    }
    printf("model: icosphere r=0.55, %zu vertices; star cages of %zu and %zu vertices; "
           "dev: cpu = CPU solver (threads), cl = OpenCL solver\n",
           model.nverts, cages[0].nverts, cages[1].nverts);
    printf("%4s %4s %4s %3s %12s %8s %7s %6s %7s %7s %7s %7s %7s %5s %7s %9s %9s %8s %9s\n",
           "C", "res", "bnd", "dev", "grid", "interior", "MiB", "cycles", "sweeps", "t_cls",
           "t_bnd", "t_solve", "t_smp", "out", "total", "recon_rel", "area_chg", "drift",
           "min_w");
    const int resl[3] = {32, 64, 128};
    for (int ci = 0; ci < 2; ci++)
        for (int ri = 0; ri < (quick ? 2 : 3); ri++)
            for (int lin = 0; lin < 2; lin++)
                for (int dev = 0; dev < 2; dev++) {
                    if (dev && !eng) continue;
                    if (!dev && lin && resl[ri] == 128) continue;
                    cb_harmonic_report r;
                    double ac = 0, mw = 0;
                    if (run(&cages[ci], &model, resl[ri], CB_SOLVER_MULTIGRID, 0, 1e-6, lin,
                            dev ? eng : NULL, &r, &ac, &mw))
                        return 1;
                    char g[32];
                    snprintf(g, sizeof g, "%dx%dx%d", r.nx, r.ny, r.nz);
                    printf("%4zu %4d %4s %3s %12s %8zu %7.1f %6d %7.1f %7.3f %7.3f %7.3f %7.3f "
                           "%5zu %7.3f %9.2e %+8.3f%% %8.1e %9.1e\n",
                           cages[ci].nverts, resl[ri], lin ? "lin" : "hat",
                           r.on_device ? "cl" : "cpu", g, r.cells_interior,
                           r.memory_bytes / 1048576.0, r.iterations, r.fine_sweeps,
                           r.t_classify, r.t_boundary, r.t_solve, r.t_sample, r.outside_points,
                           r.t_classify + r.t_boundary + r.t_solve + r.t_sample,
                           r.recon_err_max_rel, 100 * ac, r.drift_max, mw);
                    fflush(stdout);
                }
    printf("\nplain Jacobi (thesis) capped at 2000 sweeps vs multigrid to the same residual\n");
    printf("%4s %4s %3s %8s %10s %9s %12s %10s %9s %8s\n", "C", "res", "dev", "sweeps",
           "residual", "t_solve", "thesis_stop", "at_resid", "mg_sweeps", "ratio");
    const struct {
        int c, res;
    } jc[3] = {{0, 32}, {1, 32}, {0, 64}};
    for (int k = 0; k < 3; k++)
        for (int dev = 0; dev < 2; dev++) {
            if (dev && !eng) continue;
            cb_harmonic_report rj, rm;
            const cb_mesh *cage = &cages[jc[k].c];
            cb_cl_engine *e = dev ? eng : NULL;
            if (run(cage, &model, jc[k].res, CB_SOLVER_JACOBI, 2000, 1e-6, 0, e, &rj, NULL,
                    NULL))
                return 1;
            double target = rj.residual > 1e-6 ? rj.residual : 1e-6;
            if (run(cage, &model, jc[k].res, CB_SOLVER_MULTIGRID, 0, target, 0, e, &rm, NULL,
                    NULL))
                return 1;
            printf("%4zu %4d %3s %8d %10.2e %9.3f %12d %10.2e %9.1f %7.1fx\n", cage->nverts,
                   jc[k].res, rj.on_device ? "cl" : "cpu", rj.iterations, rj.residual,
                   rj.t_solve, rj.thesis_stop_iteration, rj.thesis_stop_residual,
                   rm.fine_sweeps, rj.fine_sweeps / rm.fine_sweeps);
            fflush(stdout);
        }
    cb_cl_engine_free(eng);
    cb_mesh_free(&model);
    cb_mesh_free(&cages[0]);
    cb_mesh_free(&cages[1]);
    return 0;
}
