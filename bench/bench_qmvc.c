/* Quad mean value coordinates against MVC on the triangulated cage: a model
 * (default build/data/meshes/armadillo.off, 26k vertices; else an
 * icosphere of 41k) in a box cage of N x N bent quads a side (default 5:
 * 150 quads), bound by the fp64 CPU reference (one thread) and on the
 * OpenCL device in fp32 and fp64; then the accuracy of each against the
 * quad-MVC integral as tests/support/qmvc_tess.c evaluates it (a
 * tessellation extrapolated by Romberg's table), on a sample of the points,
 * and the deformation difference QMVC vs MVC for a twisted cage.
 *
 *   bench_qmvc [MESH] [N] [SAMPLE]
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cl/cl_internal.h"
#include "fixtures.h"
#include "qmvc_tess.h"

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

#define CHECK(call)                                                                   \
    do {                                                                              \
        cb_result r_ = (call);                                                        \
        if (r_) {                                                                     \
            fprintf(stderr, "%s:%d: %s failed: %s (%s)\n", __FILE__, __LINE__, #call, \
                    cb_strerror(r_), err.message);                                    \
            exit(1);                                                                  \
        }                                                                             \
    } while (0)

/* The box [lo, hi] as n x n quads a side, each vertex moved by a smooth
 * bump (up to 4% of the box) so that no quad is planar, as OBJ text. */
static char *quad_box(const double lo[3], const double hi[3], int n, size_t *len)
{
    size_t cap = (size_t)64 << 20, l = 0;
    char *text = malloc(cap);
    int *id = malloc(sizeof *id * (size_t)(n + 1) * (n + 1) * (n + 1));
    if (!text || !id) exit(1);
    int nv = 0;
    double ext = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
#define ID(i, j, k) id[((i) * (n + 1) + (j)) * (n + 1) + (k)]
    for (int i = 0; i <= n; i++)
        for (int j = 0; j <= n; j++)
            for (int k = 0; k <= n; k++) {
                ID(i, j, k) = 0;
                if (i && j && k && i < n && j < n && k < n) continue;
                double t[3] = {(double)i / n, (double)j / n, (double)k / n}, p[3];
                double b = 0.04 * ext * sin(7 * t[0] + 1) * cos(5 * t[1]) * sin(6 * t[2] + 2);
                for (int c = 0; c < 3; c++) p[c] = lo[c] + t[c] * (hi[c] - lo[c]) + b;
                ID(i, j, k) = ++nv;
                l += (size_t)snprintf(text + l, cap - l, "v %.17g %.17g %.17g\n", p[0], p[1],
                                      p[2]);
            }
    for (int a = 0; a < 3; a++)
        for (int h = 0; h < 2; h++)
            for (int u = 0; u < n; u++)
                for (int v = 0; v < n; v++) {
                    const int du[4] = {0, 1, 1, 0}, dv[4] = {0, 0, 1, 1};
                    int f[4];
                    for (int q = 0; q < 4; q++) {
                        int qq = h ? q : (4 - q) % 4, g[3];
                        g[a] = h ? n : 0;
                        g[(a + 1) % 3] = u + du[qq];
                        g[(a + 2) % 3] = v + dv[qq];
                        f[q] = ID(g[0], g[1], g[2]);
                    }
                    l += (size_t)snprintf(text + l, cap - l, "f %d %d %d %d\n", f[0], f[1],
                                          f[2], f[3]);
                }
#undef ID
    free(id);
    *len = l;
    return text;
}

typedef struct row {
    const char *method, *engine;
    double t;
    cb_weights w;
} row;

int main(int argc, char **argv)
{
    cb_error err = {0};
    const char *path = argc > 1 ? argv[1] : "build/data/meshes/armadillo.off";
    int n = argc > 2 ? atoi(argv[2]) : 5;
    size_t sample = argc > 3 ? (size_t)atol(argv[3]) : 40;
    cb_mesh model = {0};
    cb_read_options ro = {.skip = CB_READ_SKIP_FACES | CB_READ_SKIP_ATTRIBUTES};
    if (cb_mesh_read_file(path, CB_FMT_AUTO, &ro, &model, &err) != CB_OK) {
        fprintf(stderr, "bench_qmvc: %s: %s; using an icosphere\n", path, err.message);
        CHECK(fx_icosphere(&model, 6, 1.0));
        path = "icosphere(6)";
    }
    double lo[3], hi[3];
    cb_mesh_bbox(&model, lo, hi);
    for (int c = 0; c < 3; c++) {
        double g = 0.12 * (hi[c] - lo[c]);
        lo[c] -= g, hi[c] += g;
    }
    size_t len;
    char *text = quad_box(lo, hi, n, &len);
    cb_mesh cage;
    CHECK(cb_mesh_read_memory(text, len, CB_FMT_OBJ, "box.obj", NULL, &cage, &err));
    free(text);
    cb_cage_report rep;
    CHECK(cb_cage_check(&cage, NULL, &rep, &err));
    const double *pts = model.verts;
    const size_t np = model.nverts, nv = cage.nverts;
    printf("model %s: %zu points; cage: %zu quads, %zu vertices, %zu triangles "
           "(least planar quad %.3g of its size)\n",
           path, np, rep.quads, nv, cage.ntris, rep.quad_planarity_max);

    cb_cl_engine *e = NULL;
    if (cb_cl_engine_create(NULL, &e, &err) != CB_OK) {
        fprintf(stderr, "bench_qmvc: no OpenCL device (%s): CPU rows only\n", err.message);
        e = NULL;
    }
    row rows[6];
    int nr = 0;
    cb_bind_options q = {.method = CB_METHOD_QMVC}, m = {.method = CB_METHOD_MVC};
    /* Warm the programs so that the timings are the binds'. */
    if (e) {
        cb_weights tmp;
        for (int p = 0; p < 2; p++) {
            CHECK(cbi_cl_bind_qmvc(e, &cage, pts, 64, &q, p ? CB_PREC_FP32 : CB_PREC_FP64, &tmp,
                                   &err));
            cb_weights_free(&tmp);
        }
    }
    const struct {
        const char *method, *engine;
        int cl;
        cb_precision p;
        const cb_bind_options *o;
    } plan[6] = {{"qmvc", "cpu-fp64 (1 thread)", 0, CB_PREC_FP64, &q},
                 {"qmvc", "opencl-fp32", 1, CB_PREC_FP32, &q},
                 {"qmvc", "opencl-fp64", 1, CB_PREC_FP64, &q},
                 {"mvc", "cpu-fp64 (1 thread)", 0, CB_PREC_FP64, &m},
                 {"mvc", "opencl-fp32", 1, CB_PREC_FP32, &m},
                 {"mvc", "opencl-fp64", 1, CB_PREC_FP64, &m}};
    size_t host[6] = {0};
    for (int i = 0; i < 6; i++) {
        if (plan[i].cl && !e) continue;
        row *r = &rows[nr++];
        r->method = plan[i].method;
        r->engine = plan[i].engine;
        size_t h0 = e ? e->host_pts : 0;
        double t0 = now_s();
        if (plan[i].cl)
            CHECK(plan[i].o->method == CB_METHOD_QMVC
                      ? cbi_cl_bind_qmvc(e, &cage, pts, np, plan[i].o, plan[i].p, &r->w, &err)
                      : cb_bind_cl(e, &cage, pts, np, plan[i].o, plan[i].p, &r->w, &err));
        else if (plan[i].o->method == CB_METHOD_QMVC)
            CHECK(cb_bind_qmvc(&cage, pts, np, plan[i].o, &r->w, &err));
        else
            CHECK(cb_bind_cpu(&cage, pts, np, plan[i].o, &r->w, &err));
        r->t = now_s() - t0;
        host[nr - 1] = e ? e->host_pts - h0 : 0;
    }

    /* Accuracy against the tessellated integral, on every (np / sample)-th
     * point; fp32 also against fp64 over all points. */
    double *ref = malloc(sample * nv * sizeof *ref);
    size_t *idx = malloc(sample * sizeof *idx);
    if (!ref || !idx) return 1;
    double worst_spread = 0;
    double t0 = now_s();
    for (size_t s = 0; s < sample; s++) {
        idx[s] = s * (np / sample);
        double spread;
        CHECK(fx_qmvc_tessellated(&cage, pts + 3 * idx[s], ref + s * nv, &spread));
        worst_spread = fmax(worst_spread, spread);
    }
    double t_tess = now_s() - t0;
    printf("\n%zu points x %zu cage vertices; accuracy on %zu sample points against the "
           "tessellated quad-MVC integral (%.1f s; its own error estimate %.2g)\n\n",
           np, nv, sample, t_tess, worst_spread);
    printf("| method | engine | time s | points/s | x CPU ref | vs qmvc integral: max | mean "
           "| vs qmvc cpu-fp64: max | host pts |\n");
    printf("|---|---|---|---|---|---|---|---|---|\n");
    const cb_weights *qref = &rows[0].w;
    for (int i = 0; i < nr; i++) {
        const row *r = &rows[i];
        double mx = 0, mean = 0, dq = 0;
        double *buf = malloc(nv * sizeof *buf);
        for (size_t s = 0; s < sample; s++) {
            const double *wr = cb_weights_row(&r->w, idx[s], buf);
            for (size_t j = 0; j < nv; j++) {
                double d = fabs(wr[j] - ref[s * nv + j]);
                mx = fmax(mx, d);
                mean += d;
            }
        }
        mean /= (double)(sample * nv);
        for (size_t p = 0; p < np; p++) {
            const double *wr = cb_weights_row(&r->w, p, buf);
            for (size_t j = 0; j < nv; j++) dq = fmax(dq, fabs(wr[j] - qref->w[p * nv + j]));
        }
        free(buf);
        const double base = strcmp(r->method, "qmvc") ? rows[3].t : rows[0].t;
        printf("| %s | %s | %.3f | %.0f | %.3f | %.2e | %.2e | %.2e | %zu |\n", r->method,
               r->engine, r->t, (double)np / r->t, r->t / base, mx, mean, dq, host[i]);
    }
    if (nr == 6) {
        printf("\nqmvc opencl-fp32 / its cpu reference: %.3f (target <= 0.1); / mvc "
               "opencl-fp32 on the triangulated cage: %.2f (target <= 4)\n",
               rows[1].t / rows[0].t, rows[1].t / rows[4].t);
        printf("qmvc opencl-fp64 / mvc opencl-fp64: %.2f\n", rows[2].t / rows[5].t);
    }

    /* What the quads change: the cage twisted about z by 20 degrees at the
     * top, deformed by both methods. */
    double *def = malloc(3 * nv * sizeof *def), *pq = malloc(3 * np * sizeof *pq),
           *pm = malloc(3 * np * sizeof *pm);
    if (!def || !pq || !pm) return 1;
    for (size_t i = 0; i < nv; i++) {
        const double *v = cage.verts + 3 * i;
        double t = (v[2] - lo[2]) / (hi[2] - lo[2]), a = t * 20 * 3.141592653589793 / 180;
        double cx = (lo[0] + hi[0]) / 2, cy = (lo[1] + hi[1]) / 2;
        def[3 * i] = cx + cos(a) * (v[0] - cx) - sin(a) * (v[1] - cy);
        def[3 * i + 1] = cy + sin(a) * (v[0] - cx) + cos(a) * (v[1] - cy);
        def[3 * i + 2] = v[2];
    }
    cb_deform_options dopt = {0};
    CHECK(cb_deform(&rows[0].w, &cage, def, 1, NULL, &dopt, pq, &err));
    CHECK(cb_deform(&rows[nr > 3 ? 3 : 1].w, &cage, def, 1, NULL, &dopt, pm, &err));
    double dmax = 0, dmean = 0, diag = cb_mesh_diagonal(&model);
    for (size_t p = 0; p < np; p++) {
        double d = 0;
        for (int c = 0; c < 3; c++)
            d += (pq[3 * p + c] - pm[3 * p + c]) * (pq[3 * p + c] - pm[3 * p + c]);
        d = sqrt(d);
        dmax = fmax(dmax, d);
        dmean += d;
    }
    printf("twisted cage (20 deg): qmvc vs mvc on the triangulation, mean %.2e max %.2e x "
           "model diagonal\n",
           dmean / (double)np / diag, dmax / diag);
    free(def);
    free(pq);
    free(pm);
    free(ref);
    free(idx);
    for (int i = 0; i < nr; i++) cb_weights_free(&rows[i].w);
    cb_cl_engine_free(e);
    cb_mesh_free(&cage);
    cb_mesh_free(&model);
    return 0;
}
