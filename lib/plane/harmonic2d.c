/* Harmonic coordinates in the plane on a regular grid (Joshi, Meyer,
 * DeRose, Green & Sanocki 2007), docs/REFERENCES.md: the cage's boundary
 * values on the nodes outside it, the 5-point Laplacian inside, solved
 * coarse to fine (a cascadic multigrid: each level starts from the
 * bilinear prolongation of the one above) with SOR sweeps. */
#include "plane/plane.h"

#include "core/internal.h"

#include <math.h>
#include <string.h>

static cb_result level(const cb_cage2d *c, const cb_grid2d *g, size_t k, cbi_boundary2d bv,
                       const void *ctx, double tol, double *vals, cb_error *err)
{
    size_t nx = g->nx, ny = g->ny, nn = nx * ny;
    unsigned char *fixed = malloc(nn);
    if (!fixed) return cbi_err(err, CB_ERR_NOMEM, "out of memory (harmonic grid)");
    for (size_t j = 0; j < ny; j++)
        for (size_t i = 0; i < nx; i++) {
            double p[2] = {g->x0 + (double)i * g->h, g->y0 + (double)j * g->h};
            int border = i == 0 || j == 0 || i == nx - 1 || j == ny - 1;
            fixed[j * nx + i] = border || !cbi_cage2d_inside(c, p);
        }
    for (size_t j = 0; j < ny; j++)
        for (size_t i = 0; i < nx; i++) {
            size_t id = j * nx + i, e;
            if (!fixed[id]) continue;
            int adj = (i > 0 && !fixed[id - 1]) || (i + 1 < nx && !fixed[id + 1]) ||
                      (j > 0 && !fixed[id - nx]) || (j + 1 < ny && !fixed[id + nx]);
            double p[2] = {g->x0 + (double)i * g->h, g->y0 + (double)j * g->h}, t;
            cbi_cage2d_nearest(c, p, &e, &t);
            bv(ctx, p, e, t, adj, vals + id * k);
        }
    cb_result r = CB_OK;
    if (nx > 9 && ny > 9) {
        cb_grid2d cg = {(nx - 1 + 1) / 2 + 1, (ny - 1 + 1) / 2 + 1, g->x0, g->y0, 2 * g->h};
        double *cv = cbi_alloc_array(cg.nx * cg.ny * k, sizeof *cv);
        if (!cv) {
            free(fixed);
            return cbi_err(err, CB_ERR_NOMEM, "out of memory (harmonic grid)");
        }
        r = level(c, &cg, k, bv, ctx, tol, cv, err);
        for (size_t j = 0; r == CB_OK && j < ny; j++)
            for (size_t i = 0; i < nx; i++) {
                size_t id = j * nx + i;
                if (fixed[id]) continue;
                size_t ci = i / 2, cj = j / 2, ci1 = ci + (i & 1), cj1 = cj + (j & 1);
                if (ci1 >= cg.nx) ci1 = cg.nx - 1;
                if (cj1 >= cg.ny) cj1 = cg.ny - 1;
                const double *a = cv + (cj * cg.nx + ci) * k, *b = cv + (cj * cg.nx + ci1) * k;
                const double *d = cv + (cj1 * cg.nx + ci) * k,
                             *e = cv + (cj1 * cg.nx + ci1) * k;
                for (size_t q = 0; q < k; q++)
                    vals[id * k + q] = 0.25 * (a[q] + b[q] + d[q] + e[q]);
            }
        free(cv);
    } else {
        for (size_t id = 0; id < nn; id++)
            if (!fixed[id])
                for (size_t q = 0; q < k; q++) vals[id * k + q] = 1.0 / (double)k;
    }
    if (r) {
        free(fixed);
        return r;
    }
    /* SOR with the optimal factor of the model problem on this grid. */
    double omega = 2 / (1 + sin(M_PI / (double)(nx > ny ? nx : ny)));
    size_t max_sweeps = 50 * (nx + ny) + 1000;
    for (size_t sweep = 0; sweep < max_sweeps; sweep++) {
        double worst = 0;
        for (size_t j = 1; j + 1 < ny; j++)
            for (size_t i = 1; i + 1 < nx; i++) {
                size_t id = j * nx + i;
                if (fixed[id]) continue;
                double *v = vals + id * k;
                const double *l = v - k, *rr = v + k, *u = v - nx * k, *dn = v + nx * k;
                for (size_t q = 0; q < k; q++) {
                    double nv = 0.25 * (l[q] + rr[q] + u[q] + dn[q]);
                    double d = omega * (nv - v[q]);
                    v[q] += d;
                    if (fabs(d) > worst) worst = fabs(d);
                }
            }
        if (worst < tol) break;
    }
    free(fixed);
    return CB_OK;
}

cb_result cbi_harmonic2d_solve(const cb_cage2d *c, const cb_grid2d *g, size_t k,
                               cbi_boundary2d bv, const void *ctx, double tol, double *vals,
                               cb_error *err)
{
    if (g->nx < 2 || g->ny < 2 || !(g->h > 0))
        return cbi_err(err, CB_ERR_INVALID,
                       "harmonic grid needs 2 x 2 nodes and a positive step");
    return level(c, g, k, bv, ctx, tol > 0 ? tol : 1e-6, vals, err);
}

typedef struct hat_ctx {
    size_t n;
} hat_ctx;

static void hat(const void *ctx, const double p[2], size_t edge, double t, int adjacent,
                double *out)
{
    size_t n = ((const hat_ctx *)ctx)->n;
    memset(out, 0, n * sizeof *out);
    out[edge] = 1 - t;
    out[(edge + 1) % n] += t;
}

cb_result cb_harmonic2d(const cb_cage2d *cage, const cb_grid2d *grid, double tol, double *w,
                        cb_error *err)
{
    if (cage->n < 3) return cbi_err(err, CB_ERR_INVALID, "a 2D cage needs at least 3 vertices");
    hat_ctx ctx = {cage->n};
    cb_result r = cbi_harmonic2d_solve(cage, grid, cage->n, hat, &ctx, tol, w, err);
    if (r) return r;
    /* The sweeps stop at tol: renormalise the rows to an exact partition of
     * unity. */
    size_t nn = grid->nx * grid->ny;
    for (size_t id = 0; id < nn; id++) {
        double s = 0, *row = w + id * cage->n;
        for (size_t i = 0; i < cage->n; i++) s += row[i];
        for (size_t i = 0; i < cage->n; i++) row[i] /= s;
    }
    return CB_OK;
}
