/* Harmonic coordinates (Joshi, Meyer, DeRose, Green, Sanocki 2007; thesis
 * §2.3.2 and §3.2; docs/REFERENCES.md): a regular grid around the cage, cells
 * classified boundary (a cage triangle passes through them: Akenine-Möller's
 * exact triangle-box test), exterior and interior (by the winding number of
 * their centres); boundary cells hold the cage's hat functions at the
 * closest cage point to their centre; interior cells solve the 7-point
 * Laplace equation for all cage vertices at once; points read the grid
 * trilinearly. The default sub-cell boundary instead ends each stencil arm
 * where its grid edge crosses the cage (Gibou et al. 2002; docs/REFERENCES.md,
 * T3).
 *
 * Solver (docs/REFERENCES.md, T2): plain Jacobi needs O(n^2) sweeps, so the
 * default is a cell-centred geometric multigrid on the masked grid —
 * red-black Gauss-Seidel smoothing, averaged residual restriction (of the red
 * children only: the black ones have none after a black half sweep), trilinear
 * prolongation (orders 1 + 2 > 2, Trottenberg et al., "Multigrid", §2.9),
 * coarse cells unknown when most (6 of 8) of their children are; the big
 * levels' steps run on all cores (threads over index ranges). Conjugate gradients and plain
 * Jacobi (the thesis's method) stay selectable for comparison. */
#include "coords/harmonic_internal.h"
#include "geom/geom.h"
#include "geom/predicates.h"

#include <assert.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <pthread.h>
#include <unistd.h>

enum { CELL_EXTERIOR = 0, CELL_BOUNDARY = 1, CELL_INTERIOR = 2, CELL_UNSEEN = 3 };
#define MARGIN 2
#define THESIS_CHANGE 1e-6

const float cbi_hm_pro_weight[8] = {27.f / 64, 9.f / 64, 9.f / 64, 3.f / 64,
                                    9.f / 64,  3.f / 64, 3.f / 64, 1.f / 64};

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ------------------------------------------------------------------------ */
/* Geometry                                                                   */

static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross3(const double *a, const double *b, double *r)
{
    r[0] = a[1] * b[2] - a[2] * b[1];
    r[1] = a[2] * b[0] - a[0] * b[2];
    r[2] = a[0] * b[1] - a[1] * b[0];
}

/* Does the closed box centre +- half (all axes) meet triangle v0 v1 v2?
 * Separating axis test of Akenine-Möller ("Fast 3D triangle-box overlap
 * testing", 2001): box normals, triangle normal, 9 edge cross products. */
static int tri_box_overlap(const double *centre, double half, const double *t0,
                           const double *t1, const double *t2)
{
    double v[3][3], e[3][3];
    for (int k = 0; k < 3; k++) {
        v[0][k] = t0[k] - centre[k];
        v[1][k] = t1[k] - centre[k];
        v[2][k] = t2[k] - centre[k];
    }
    for (int k = 0; k < 3; k++) {
        double lo = fmin(v[0][k], fmin(v[1][k], v[2][k]));
        double hi = fmax(v[0][k], fmax(v[1][k], v[2][k]));
        if (lo > half || hi < -half) return 0;
    }
    for (int k = 0; k < 3; k++) {
        e[0][k] = v[1][k] - v[0][k];
        e[1][k] = v[2][k] - v[1][k];
        e[2][k] = v[0][k] - v[2][k];
    }
    double n[3];
    cross3(e[0], e[1], n);
    double d = dot3(n, v[0]);
    double r = half * (fabs(n[0]) + fabs(n[1]) + fabs(n[2]));
    if (d > r || d < -r) return 0;
    for (int i = 0; i < 3; i++) {     /* edge */
        for (int a = 0; a < 3; a++) { /* box axis */
            double ax[3] = {0, 0, 0}, unit[3] = {0, 0, 0};
            unit[a] = 1;
            cross3(unit, e[i], ax);
            double p0 = dot3(ax, v[0]), p1 = dot3(ax, v[1]), p2 = dot3(ax, v[2]);
            double lo = fmin(p0, fmin(p1, p2)), hi = fmax(p0, fmax(p1, p2));
            double rad = half * (fabs(ax[0]) + fabs(ax[1]) + fabs(ax[2]));
            if (lo > rad || hi < -rad) return 0;
        }
    }
    return 1;
}

/* Hat values of the cage at its closest point to p: adds the barycentric
 * weights of the closest triangle's corners into row (C doubles). */
static void nearest_hat(const cb_mesh *cage, const double *p, double *row)
{
    double best = DBL_MAX, bb[3] = {1, 0, 0};
    size_t bt = 0;
    for (size_t t = 0; t < cage->ntris; t++) {
        const uint32_t *f = cage->tris + 3 * t;
        double b[3];
        double d2 = cbi_triangle_closest(p, cage->verts + 3 * (size_t)f[0],
                                         cage->verts + 3 * (size_t)f[1],
                                         cage->verts + 3 * (size_t)f[2], b);
        if (d2 < best) {
            best = d2, bt = t;
            memcpy(bb, b, sizeof bb);
        }
    }
    for (int k = 0; k < 3; k++) row[cage->tris[3 * bt + (size_t)k]] += bb[k];
}

/* ------------------------------------------------------------------------ */
/* Grid, classification, boundary values                                      */

typedef struct grid {
    int n[3];
    double origin[3], h;
    size_t ncells;
    uint8_t *type;
    float *dist2; /* squared distance of the cell centre to the nearest
                     triangle seen in a one-cell neighbourhood */
    int32_t *tri; /* that triangle */
    size_t counts[3];
    /* Sub-cell boundary only. */
    uint8_t *unk;           /* cells whose centre (node) is an unknown */
    struct crossing *cross; /* grid edges meeting the cage, by key */
    size_t ncross;
    size_t nunk, nfixed; /* unknowns, fixed slots (one per cut arm) */
    int64_t *fix_src;    /* per fixed slot: crossing, or -1 - cell of
                            a neighbour reached without a crossing */
    float *fix_theta;    /* per fixed slot: arm length / h */
} grid;

/* Where the grid edge from a node along one of its 6 arms (-x, +x, -y, +y,
 * -z, +z) meets a cage triangle: at theta (of a cell) from the node. */
typedef struct crossing {
    uint64_t key; /* 6 * node cell + arm */
    float theta;
    int32_t tri;
    float bary[3];
} crossing;

static size_t cell_index(const grid *g, int x, int y, int z)
{
    return (size_t)x + (size_t)g->n[0] * ((size_t)y + (size_t)g->n[1] * (size_t)z);
}

static void cell_centre(const grid *g, int x, int y, int z, double *c)
{
    c[0] = g->origin[0] + ((double)x + 0.5) * g->h;
    c[1] = g->origin[1] + ((double)y + 0.5) * g->h;
    c[2] = g->origin[2] + ((double)z + 0.5) * g->h;
}

static void grid_dims(const cb_mesh *cage, int res, grid *g)
{
    double lo[3], hi[3];
    cb_mesh_bbox(cage, lo, hi);
    double ext = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
    g->h = ext / res;
    g->ncells = 1;
    for (int a = 0; a < 3; a++) {
        double side = hi[a] - lo[a];
        int n = (int)ceil(side / g->h - 1e-9);
        if (n < 1) n = 1;
        n += 2 * MARGIN;
        g->n[a] = n;
        g->origin[a] = 0.5 * (lo[a] + hi[a]) - 0.5 * n * g->h;
        g->ncells *= (size_t)n;
    }
}

/* Boundary cells and, around every triangle, the nearest triangle to each
 * cell centre. A boundary cell's centre is within half a cell diagonal of
 * the cage, and every triangle that close has the cell in its one-cell
 * dilated bounding box, so the nearest triangle found is the global one. */
static void rasterize(const cb_mesh *cage, grid *g)
{
    const double h = g->h, half = 0.5 * h, reach = 0.8660254037844387 * h * (1 + 1e-9);
    for (size_t t = 0; t < cage->ntris; t++) {
        const uint32_t *f = cage->tris + 3 * t;
        const double *a = cage->verts + 3 * (size_t)f[0], *b = cage->verts + 3 * (size_t)f[1],
                     *c = cage->verts + 3 * (size_t)f[2];
        int lo[3], hi[3];
        for (int k = 0; k < 3; k++) {
            double mn = fmin(a[k], fmin(b[k], c[k])), mx = fmax(a[k], fmax(b[k], c[k]));
            lo[k] = (int)floor((mn - g->origin[k]) / h) - 1;
            hi[k] = (int)floor((mx - g->origin[k]) / h) + 1;
            if (lo[k] < 0) lo[k] = 0;
            if (hi[k] > g->n[k] - 1) hi[k] = g->n[k] - 1;
        }
        double e1[3], e2[3], nrm[3];
        for (int k = 0; k < 3; k++) e1[k] = b[k] - a[k], e2[k] = c[k] - a[k];
        cross3(e1, e2, nrm);
        double nl = sqrt(dot3(nrm, nrm));
        for (int z = lo[2]; z <= hi[2]; z++)
            for (int y = lo[1]; y <= hi[1]; y++)
                for (int x = lo[0]; x <= hi[0]; x++) {
                    double p[3], ap[3], bary[3];
                    cell_centre(g, x, y, z, p);
                    for (int k = 0; k < 3; k++) ap[k] = p[k] - a[k];
                    if (nl > 0 && fabs(dot3(ap, nrm)) > reach * nl) continue;
                    size_t ci = cell_index(g, x, y, z);
                    double d2 = cbi_triangle_closest(p, a, b, c, bary);
                    if (d2 < (double)g->dist2[ci]) {
                        g->dist2[ci] = (float)d2;
                        g->tri[ci] = (int32_t)t;
                    }
                    if (g->type[ci] != CELL_BOUNDARY && d2 <= reach * reach &&
                        tri_box_overlap(p, half, a, b, c))
                        g->type[ci] = CELL_BOUNDARY;
                }
    }
}

/* Exterior and interior: every cell the rasterization left unseen is
 * classified by the winding number of its centre (exact ray crossings,
 * cb_classify_points). A flood fill from the grid border gives the same
 * answer wherever the boundary layer is watertight, but a face that lies on
 * a cell plane up to rounding can be missed by the closed-box test of both
 * cells it touches (axis-aligned box cages at many resolutions), and the
 * flood then leaks into the cage. An interior cell left next to an exterior
 * one by such a gap becomes a boundary cell, so the interior is always
 * enclosed by boundary cells, as the 7-point stencil needs. */
static size_t classify_chunk(const grid *g)
{
    return g->ncells < 65536 ? g->ncells : 65536;
}

static cb_result classify_cells(const cb_mesh *cage, grid *g, cb_error *err)
{
    const size_t chunk = classify_chunk(g);
    double *pts = cbi_alloc_array(3 * chunk, sizeof *pts);
    size_t *at = cbi_alloc_array(chunk, sizeof *at);
    uint8_t *cls = cbi_alloc_array(chunk, 1);
    cb_result rc = CB_OK;
    if (!pts || !at || !cls) {
        rc = cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory (classification)");
        goto done;
    }
    const int nx = g->n[0], ny = g->n[1], nz = g->n[2];
    size_t ci = 0;
    while (ci < g->ncells) {
        size_t n = 0;
        for (; ci < g->ncells && n < chunk; ci++) {
            if (g->type[ci] != CELL_UNSEEN) continue;
            cell_centre(g, (int)(ci % (size_t)nx), (int)((ci / (size_t)nx) % (size_t)ny),
                        (int)(ci / ((size_t)nx * (size_t)ny)), pts + 3 * n);
            at[n++] = ci;
        }
        if (!n) break;
        if ((rc = cb_classify_points(cage, pts, n, 0, cls, NULL, err)) != CB_OK) goto done;
        for (size_t k = 0; k < n; k++)
            g->type[at[k]] = cls[k] == CB_INSIDE    ? CELL_INTERIOR
                             : cls[k] == CB_OUTSIDE ? CELL_EXTERIOR
                                                    : CELL_BOUNDARY;
    }
    const long step[3] = {1, (long)nx, (long)nx * ny};
    for (int z = 0; z < nz; z++)
        for (int y = 0; y < ny; y++)
            for (int x = 0; x < nx; x++) {
                size_t i = cell_index(g, x, y, z);
                if (g->type[i] != CELL_INTERIOR) continue;
                int c[3] = {x, y, z}, gap = 0;
                for (int a = 0; a < 3 && !gap; a++)
                    for (int s = -1; s <= 1 && !gap; s += 2) {
                        int q = c[a] + s;
                        gap = q >= 0 && q < g->n[a] &&
                              g->type[(size_t)((long)i + s * step[a])] == CELL_EXTERIOR;
                    }
                if (!gap) continue;
                g->type[i] = CELL_BOUNDARY;
                if (g->tri[i] < 0) { /* not near any triangle's plane: take the nearest */
                    double p[3];
                    size_t t = 0;
                    cell_centre(g, x, y, z, p);
                    g->dist2[i] = (float)cb_surface_closest(cage->verts, cage->tris,
                                                            cage->ntris, p, &t, NULL);
                    g->tri[i] = (int32_t)t;
                }
            }
    g->counts[0] = g->counts[1] = g->counts[2] = 0;
    for (size_t i = 0; i < g->ncells; i++) g->counts[g->type[i]]++;
done:
    free(pts), free(at), free(cls);
    return rc;
}

/* ------------------------------------------------------------------------ */
/* Sub-cell boundary (docs/REFERENCES.md, T3): the unknowns are the nodes
 * (cell centres) inside the cage; an arm of a node's 7-point stencil that
 * crosses the cage ends at the crossing, theta h away, where the cage's value
 * is known. The stencil is Gibou et al.'s ("A second-order-accurate symmetric
 * discretization of the Poisson equation on irregular domains", J. Comput.
 * Phys. 176, 2002): a cut arm's flux is (u_c - u) / theta, so the row is
 * sum_arms (u_arm - u) / theta_arm = 0. Couplings between unknowns stay 1
 * both ways: the matrix is a symmetric M-matrix whose diagonal grows near the
 * cage, and the multigrid, CG and Jacobi steps only divide by that diagonal
 * instead of 6. Linear functions are reproduced exactly, and the solution is
 * second order in h (Shortley-Weller's unequal-arm stencil is too, but not
 * symmetric). */

/* Shortest arm: a node on the cage (theta 0) gets its value from the cage,
 * up to theta_min h of extrapolation. */
#define THETA_MIN 1e-4f

static int cross_cmp(const void *a, const void *b)
{
    const crossing *x = a, *y = b;
    if (x->key != y->key) return x->key < y->key ? -1 : 1;
    return (x->theta > y->theta) - (x->theta < y->theta);
}

static cb_result cross_push(grid *g, size_t *cap, int idx[3], int axis, long i, int arm,
                            double theta, size_t t, const double *b, cb_error *err)
{
    if (i < 0 || i >= g->n[axis]) return CB_OK;
    if (g->ncross == *cap) {
        size_t nc = *cap ? 2 * *cap : 4096;
        crossing *n = cbi_realloc_array(g->cross, nc, sizeof *n);
        if (!n) return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory (crossings)");
        g->cross = n, *cap = nc;
    }
    idx[axis] = (int)i;
    crossing *c = &g->cross[g->ncross++];
    c->key = 6 * (uint64_t)cell_index(g, idx[0], idx[1], idx[2]) + (uint64_t)arm;
    c->theta = (float)fmin(1.0, fmax(0.0, theta));
    c->tri = (int32_t)t;
    for (int k = 0; k < 3; k++) c->bary[k] = (float)b[k];
    return CB_OK;
}

/* Every grid edge (two nodes along an axis) that crosses the cage: per axis,
 * every triangle against the node lines parallel to it around its bounding
 * box, decided by cbi_axis_line_crosses. Both nodes get the crossing on
 * their arm toward it; a node exactly on the cage gets theta 0 on both arms
 * along that axis. Sorted by key, nearest crossing first. */
static cb_result find_crossings(const cb_mesh *cage, grid *g, cb_error *err)
{
    size_t cap = 0;
    const double h = g->h;
    cb_result rc = CB_OK;
    for (int a = 0; a < 3; a++) {
        const int ax[2] = {(a + 1) % 3, (a + 2) % 3};
        for (size_t t = 0; t < cage->ntris; t++) {
            const uint32_t *f = cage->tris + 3 * t;
            const double *P[3] = {cage->verts + 3 * (size_t)f[0],
                                  cage->verts + 3 * (size_t)f[1],
                                  cage->verts + 3 * (size_t)f[2]};
            int lo[2], hi[2];
            for (int k = 0; k < 2; k++) {
                const int c = ax[k];
                double mn = fmin(P[0][c], fmin(P[1][c], P[2][c]));
                double mx = fmax(P[0][c], fmax(P[1][c], P[2][c]));
                lo[k] = (int)floor((mn - g->origin[c]) / h - 0.5);
                hi[k] = (int)ceil((mx - g->origin[c]) / h - 0.5);
                if (lo[k] < 0) lo[k] = 0;
                if (hi[k] > g->n[c] - 1) hi[k] = g->n[c] - 1;
            }
            for (int jv = lo[1]; jv <= hi[1]; jv++)
                for (int ju = lo[0]; ju <= hi[0]; ju++) {
                    double p[3], b[3];
                    p[a] = 0;
                    p[ax[0]] = g->origin[ax[0]] + ((double)ju + 0.5) * h;
                    p[ax[1]] = g->origin[ax[1]] + ((double)jv + 0.5) * h;
                    if (!cbi_axis_line_crosses(a, p, P[0], P[1], P[2], b)) continue;
                    double s = b[0] * P[0][a] + b[1] * P[1][a] + b[2] * P[2][a];
                    double q = (s - g->origin[a]) / h - 0.5, fl = floor(q), fr = q - fl;
                    int idx[3];
                    idx[ax[0]] = ju, idx[ax[1]] = jv, idx[a] = 0;
                    long i0 = (long)fl;
                    if ((rc = cross_push(g, &cap, idx, a, i0, 2 * a + 1, fr, t, b, err)) ||
                        (rc = cross_push(g, &cap, idx, a, i0 + 1, 2 * a, 1 - fr, t, b, err)) ||
                        (fr == 0 &&
                         (rc = cross_push(g, &cap, idx, a, i0, 2 * a, 0, t, b, err))))
                        return rc;
                }
        }
    }
    if (g->ncross) qsort(g->cross, g->ncross, sizeof *g->cross, cross_cmp);
    return CB_OK;
}

static long cross_find(const grid *g, uint64_t key)
{
    size_t lo = 0, hi = g->ncross;
    while (lo < hi) {
        size_t m = lo + (hi - lo) / 2;
        if (g->cross[m].key < key)
            lo = m + 1;
        else
            hi = m;
    }
    return lo < g->ncross && g->cross[lo].key == key ? (long)lo : -1;
}

/* The cell one step along arm d (-x, +x, -y, +y, -z, +z), or -1 off the grid. */
static long cell_step(const grid *g, size_t ci, int d)
{
    const size_t nx = (size_t)g->n[0], ny = (size_t)g->n[1];
    const int c[3] = {(int)(ci % nx), (int)((ci / nx) % ny), (int)(ci / (nx * ny))};
    const int a = d / 2, s = d & 1 ? 1 : -1;
    if (c[a] + s < 0 || c[a] + s >= g->n[a]) return -1;
    const long step[3] = {1, (long)nx, (long)(nx * ny)};
    return (long)ci + s * step[a];
}

/* Unknowns: the nodes inside the cage, the interior cells' and, among the
 * boundary cells, those whose centre has a winding number of one. Then the
 * crossings, and the number of fixed slots: one per arm that crosses the
 * cage or reaches a node that is no unknown (when the exact crossing tests
 * of that grid line, on their perturbed line, disagree with the winding
 * number: the arm then ends at that node, with the cage's value nearest
 * to it). */
static cb_result subcell_prepare(const cb_mesh *cage, grid *g, cb_error *err)
{
    const size_t chunk = classify_chunk(g);
    double *pts = cbi_alloc_array(3 * chunk, sizeof *pts);
    size_t *at = cbi_alloc_array(chunk, sizeof *at);
    uint8_t *cls = cbi_alloc_array(chunk, 1);
    g->unk = cbi_calloc_array(g->ncells, 1);
    cb_result rc = CB_OK;
    if (!pts || !at || !cls || !g->unk) {
        rc = cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory (sub-cell boundary)");
        goto done;
    }
    const int nx = g->n[0], ny = g->n[1];
    size_t ci = 0;
    while (ci < g->ncells) {
        size_t n = 0;
        for (; ci < g->ncells && n < chunk; ci++) {
            if (g->type[ci] == CELL_INTERIOR) g->unk[ci] = 1;
            if (g->type[ci] != CELL_BOUNDARY) continue;
            cell_centre(g, (int)(ci % (size_t)nx), (int)((ci / (size_t)nx) % (size_t)ny),
                        (int)(ci / ((size_t)nx * (size_t)ny)), pts + 3 * n);
            at[n++] = ci;
        }
        if (!n) break;
        if ((rc = cb_classify_points(cage, pts, n, 0, cls, NULL, err)) != CB_OK) goto done;
        for (size_t k = 0; k < n; k++) g->unk[at[k]] = cls[k] == CB_INSIDE;
    }
    if ((rc = find_crossings(cage, g, err)) != CB_OK) goto done;
    g->nunk = g->nfixed = 0;
    for (size_t i = 0; i < g->ncells; i++) {
        if (!g->unk[i]) continue;
        g->nunk++;
        for (int d = 0; d < 6; d++) {
            long nb = cell_step(g, i, d);
            if (cross_find(g, 6 * (uint64_t)i + (uint64_t)d) >= 0 || nb < 0 || !g->unk[nb])
                g->nfixed++;
        }
    }
done:
    free(pts), free(at), free(cls);
    return rc;
}

/* ------------------------------------------------------------------------ */
/* Multigrid hierarchy                                                        */

static void level_free(cbi_hm_level *l)
{
    free(l->map);
    free(l->cellof);
    free(l->nb);
    free(l->child);
    free(l->pro);
    free(l->u);
    free(l->f);
    free(l->diag);
    memset(l, 0, sizeof *l);
}

static void problem_free(cbi_hm_problem *p)
{
    for (int i = 0; i < p->nlev; i++) level_free(&p->lev[i]);
    p->nlev = 0;
}

/* Orders a level's unknowns red then black and fills map/cellof/nb.
 * is_unknown(cell) decides; fixed slots start at nunk. */
static cb_result level_number(cbi_hm_level *l, const uint8_t *unknown,
                              size_t nfixed_before_zero, cb_error *err)
{
    size_t ncells = (size_t)l->nx * (size_t)l->ny * (size_t)l->nz;
    size_t nunk = 0;
    for (size_t i = 0; i < ncells; i++) nunk += unknown[i] != 0;
    l->nunk = nunk;
    l->zero_slot = nunk + nfixed_before_zero;
    l->nslots = l->zero_slot + 1;
    if (l->nslots > INT32_MAX || ncells > INT32_MAX)
        return cbi_err(err, CB_ERR_LIMIT, "harmonic: grid too large for 32-bit indices");
    l->map = cbi_alloc_array(ncells, sizeof *l->map);
    l->cellof = cbi_alloc_array(nunk, sizeof *l->cellof);
    l->nb = cbi_alloc_array(6 * nunk, sizeof *l->nb);
    if (!l->map || !l->cellof || !l->nb)
        return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory (grid index)");
    for (size_t i = 0; i < ncells; i++) l->map[i] = -1;
    size_t k = 0;
    for (int colour = 0; colour < 2; colour++) {
        if (colour == 1) l->nred = k;
        for (int z = 0; z < l->nz; z++)
            for (int y = 0; y < l->ny; y++)
                for (int x = 0; x < l->nx; x++) {
                    if (((x + y + z) & 1) != colour) continue;
                    size_t ci = (size_t)x +
                                (size_t)l->nx * ((size_t)y + (size_t)l->ny * (size_t)z);
                    if (!unknown[ci]) continue;
                    l->map[ci] = (int32_t)k;
                    l->cellof[k++] = (int32_t)ci;
                }
    }
    return CB_OK;
}

static void level_neighbours(cbi_hm_level *l)
{
    const int n[3] = {l->nx, l->ny, l->nz};
    const long step[3] = {1, (long)l->nx, (long)l->nx * l->ny};
    for (size_t i = 0; i < l->nunk; i++) {
        size_t ci = (size_t)l->cellof[i];
        int c[3] = {(int)(ci % (size_t)n[0]), (int)((ci / (size_t)n[0]) % (size_t)n[1]),
                    (int)(ci / ((size_t)n[0] * (size_t)n[1]))};
        for (int a = 0; a < 3; a++)
            for (int s = 0; s < 2; s++) {
                int q = c[a] + (s ? 1 : -1);
                int32_t slot = (int32_t)l->zero_slot;
                if (q >= 0 && q < n[a]) slot = l->map[(long)ci + (s ? 1 : -1) * step[a]];
                l->nb[6 * i + (size_t)(2 * a + s)] = slot;
            }
    }
}

/* Level 0 from the classified grid; boundary slots follow the unknowns. */
static cb_result build_fine(const grid *g, cbi_hm_problem *p, cb_error *err)
{
    cb_result rc = CB_OK;
    cbi_hm_level *l = &p->lev[0];
    uint8_t *unk = cbi_alloc_array(g->ncells, 1);
    if (!unk) return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory");
    for (size_t i = 0; i < g->ncells; i++) unk[i] = g->type[i] == CELL_INTERIOR;
    l->nx = g->n[0], l->ny = g->n[1], l->nz = g->n[2];
    rc = level_number(l, unk, g->counts[CELL_BOUNDARY], err);
    free(unk);
    if (rc != CB_OK) return rc;
    size_t b = l->nunk;
    for (size_t i = 0; i < g->ncells; i++) {
        if (g->type[i] == CELL_BOUNDARY)
            l->map[i] = (int32_t)b++;
        else if (g->type[i] == CELL_EXTERIOR)
            l->map[i] = (int32_t)l->zero_slot;
    }
    level_neighbours(l);
    return CB_OK;
}

/* Level 0 of a sub-cell boundary: the unknowns, then one fixed slot per cut
 * arm (in the unknowns' order), then the zero slot. */
static cb_result build_fine_subcell(grid *g, cbi_hm_problem *p, cb_error *err)
{
    cbi_hm_level *l = &p->lev[0];
    l->nx = g->n[0], l->ny = g->n[1], l->nz = g->n[2];
    cb_result rc = level_number(l, g->unk, g->nfixed, err);
    if (rc != CB_OK) return rc;
    g->fix_src = cbi_alloc_array(g->nfixed, sizeof *g->fix_src);
    g->fix_theta = cbi_alloc_array(g->nfixed, sizeof *g->fix_theta);
    l->diag = cbi_alloc_array(l->nunk, sizeof *l->diag);
    if ((g->nfixed && (!g->fix_src || !g->fix_theta)) || !l->diag)
        return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory (grid index)");
    size_t k = 0;
    for (size_t i = 0; i < l->nunk; i++) {
        const size_t ci = (size_t)l->cellof[i];
        double dg = 0;
        for (int d = 0; d < 6; d++) {
            long nb = cell_step(g, ci, d), j = cross_find(g, 6 * (uint64_t)ci + (uint64_t)d);
            int32_t slot;
            if (j < 0 && nb >= 0 && g->unk[nb]) {
                slot = l->map[nb];
                dg += 1;
            } else {
                assert(k < g->nfixed);
                float th = j >= 0 ? fmaxf(g->cross[j].theta, THETA_MIN) : 1.0f;
                g->fix_src[k] = j >= 0 ? (int64_t)j : -1 - (int64_t)(nb >= 0 ? nb : (long)ci);
                g->fix_theta[k] = th;
                slot = (int32_t)(l->nunk + k++);
                dg += 1.0 / (double)th;
            }
            l->nb[6 * i + (size_t)d] = slot;
        }
        l->diag[i] = (float)dg;
    }
    assert(k == g->nfixed);
    for (size_t i = 0; i < g->ncells; i++)
        if (l->map[i] < 0) l->map[i] = (int32_t)l->zero_slot;
    return CB_OK;
}

/* Coarse level: a cell is unknown when at least COARSE_MIN_CHILDREN of its
 * 8 children are. Measured on the star cages (V(2,2), tolerance 1e-6):
 * any child (1) made the V-cycle diverge; 4 took 9-10 cycles, 8 (only
 * cells wholly inside) 11-13, because the coarse grid then leaves a boundary
 * layer to the smoother alone; 6 takes 6-8 cycles at 32 and 64. */
#define COARSE_MIN_CHILDREN 6

static cb_result build_coarse(cbi_hm_problem *p, int li, cb_error *err)
{
    cbi_hm_level *f = &p->lev[li - 1], *l = &p->lev[li];
    l->nx = (f->nx + 1) / 2, l->ny = (f->ny + 1) / 2, l->nz = (f->nz + 1) / 2;
    size_t ncells = (size_t)l->nx * (size_t)l->ny * (size_t)l->nz;
    uint8_t *unk = cbi_calloc_array(ncells, 1);
    if (!unk) return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory");
    for (size_t i = 0; i < f->nunk; i++) {
        size_t ci = (size_t)f->cellof[i];
        size_t x = ci % (size_t)f->nx, y = (ci / (size_t)f->nx) % (size_t)f->ny,
               z = ci / ((size_t)f->nx * (size_t)f->ny);
        unk[x / 2 + (size_t)l->nx * (y / 2 + (size_t)l->ny * (z / 2))]++;
    }
    for (size_t i = 0; i < ncells; i++) unk[i] = unk[i] >= COARSE_MIN_CHILDREN;
    cb_result rc = level_number(l, unk, 0, err);
    free(unk);
    if (rc != CB_OK) return rc;
    for (size_t i = 0; i < ncells; i++)
        if (l->map[i] < 0) l->map[i] = (int32_t)l->zero_slot;
    level_neighbours(l);
    l->child = cbi_alloc_array(8 * l->nunk, sizeof *l->child);
    f->pro = cbi_alloc_array(8 * f->nunk, sizeof *f->pro);
    if (!l->child || !f->pro) return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory");
    for (size_t i = 0; i < l->nunk; i++) {
        size_t ci = (size_t)l->cellof[i];
        int X = (int)(ci % (size_t)l->nx), Y = (int)((ci / (size_t)l->nx) % (size_t)l->ny),
            Z = (int)(ci / ((size_t)l->nx * (size_t)l->ny));
        for (int b = 0; b < 8; b++) {
            int x = 2 * X + (b & 1), y = 2 * Y + ((b >> 1) & 1), z = 2 * Z + ((b >> 2) & 1);
            int32_t s = -1;
            if (x < f->nx && y < f->ny && z < f->nz) {
                int32_t fs =
                    f->map[(size_t)x + (size_t)f->nx * ((size_t)y + (size_t)f->ny * (size_t)z)];
                if (fs >= 0 && (size_t)fs < f->nunk) s = fs;
            }
            l->child[8 * i + (size_t)b] = s;
        }
    }
    for (size_t i = 0; i < f->nunk; i++) {
        size_t ci = (size_t)f->cellof[i];
        int c[3] = {(int)(ci % (size_t)f->nx), (int)((ci / (size_t)f->nx) % (size_t)f->ny),
                    (int)(ci / ((size_t)f->nx * (size_t)f->ny))};
        const int n[3] = {l->nx, l->ny, l->nz};
        int P[3], D[3];
        for (int a = 0; a < 3; a++) P[a] = c[a] / 2, D[a] = (c[a] & 1) ? 1 : -1;
        for (int b = 0; b < 8; b++) {
            int q[3], ok = 1;
            for (int a = 0; a < 3; a++) {
                q[a] = P[a] + (((b >> a) & 1) ? D[a] : 0);
                if (q[a] < 0 || q[a] >= n[a]) ok = 0;
            }
            f->pro[8 * i + (size_t)b] =
                ok ? l->map[(size_t)q[0] +
                            (size_t)n[0] * ((size_t)q[1] + (size_t)n[1] * (size_t)q[2])]
                   : (int32_t)l->zero_slot;
        }
    }
    return CB_OK;
}

/* Value arrays for every level (fine boundary slots are filled later). */
static cb_result alloc_values(cbi_hm_problem *p, cb_error *err)
{
    for (int li = 0; li < p->nlev; li++) {
        cbi_hm_level *l = &p->lev[li];
        l->u = cbi_calloc_array(l->nslots, p->cp * sizeof(float));
        if (li) l->f = cbi_calloc_array(l->nunk, p->cp * sizeof(float));
        if (!l->u || (li && !l->f))
            return cbi_err(err, CB_ERR_NOMEM,
                           "harmonic: out of memory for grid values (level %d)", li);
    }
    return CB_OK;
}

/* ------------------------------------------------------------------------ */
/* CPU solver steps. The inner loops run over 16 functions at a time with a
 * fixed trip count so that the compiler vectorizes them.                    */

/* The CPU steps are memory-bound float loops: compile them for AVX-512 and
 * AVX2 as well and let the loader pick (GCC function multiversioning). Not
 * under ThreadSanitizer: the ifunc resolvers run during relocation, before
 * the TSan runtime is initialized, and crash the program at start. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) && \
    !defined(__SANITIZE_THREAD__)
#define HOT __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define HOT
#endif

#define MAX_THREADS 16

typedef struct cpu_ctx {
    cbi_hm_problem *p;
    float *u2;      /* Jacobi's second array (level-0 slots) */
    int nthreads;   /* worker threads for the big levels (1: serial) */
    float *scratch; /* nthreads * cp floats (residual rows) */
} cpu_ctx;

/* One step over an index range [a, b) by thread t; partial results go to
 * that thread's slots (no sharing), the caller combines them. */
typedef struct par_job {
    const cpu_ctx *c;
    int level, colour, want_max;
    float omega;
    double sum[MAX_THREADS];
    float max[MAX_THREADS];
} par_job;

typedef void (*par_fn)(par_job *j, size_t a, size_t b, int t);

typedef struct par_arg {
    par_fn fn;
    par_job *job;
    size_t a, b;
    int t;
} par_arg;

static void *par_entry(void *arg)
{
    par_arg *pa = arg;
    pa->fn(pa->job, pa->a, pa->b, pa->t);
    return NULL;
}

/* Runs fn over [0, n) split in equal ranges over the context's threads;
 * small ranges (coarse levels) run on the calling thread, where starting
 * threads would cost more than it saves. A thread that cannot be started
 * is done by the caller, so the result never depends on thread count
 * beyond the order of the partial sums. */
static void par_for(const cpu_ctx *c, par_job *j, par_fn fn, size_t n)
{
    int nt = c->nthreads;
    if ((double)n * (double)c->p->cp < 262144.0 || nt < 2) nt = 1;
    if ((size_t)nt > n) nt = n ? (int)n : 1;
    pthread_t th[MAX_THREADS];
    par_arg pa[MAX_THREADS];
    int started[MAX_THREADS] = {0};
    for (int t = 0; t < nt; t++) {
        pa[t].fn = fn, pa[t].job = j, pa[t].t = t;
        pa[t].a = n * (size_t)t / (size_t)nt, pa[t].b = n * (size_t)(t + 1) / (size_t)nt;
        j->sum[t] = 0, j->max[t] = 0;
    }
    for (int t = 1; t < nt; t++)
        started[t] = pthread_create(&th[t], NULL, par_entry, &pa[t]) == 0;
    fn(j, pa[0].a, pa[0].b, 0);
    for (int t = 1; t < nt; t++) {
        if (started[t])
            pthread_join(th[t], NULL);
        else
            fn(j, pa[t].a, pa[t].b, t);
    }
    for (int t = nt; t < MAX_THREADS; t++) j->sum[t] = 0, j->max[t] = 0;
}

static double job_sum(const par_job *j)
{
    double s = 0;
    for (int t = 0; t < MAX_THREADS; t++) s += j->sum[t];
    return s;
}

static float job_max(const par_job *j)
{
    float m = 0;
    for (int t = 0; t < MAX_THREADS; t++) m = m > j->max[t] ? m : j->max[t];
    return m;
}

/* Gauss-Seidel update of unknown i, over-relaxed by omega (1: plain):
 * u += omega * ((sum of neighbours + f) / diag - u). */
static inline void smooth_one(const cbi_hm_level *l, size_t cp, size_t i, float omega,
                              float *mx)
{
    /* restrict: a cell's slot never overlaps its neighbours' slots */
    float *u = l->u;
    float *restrict ui = u + i * cp;
    const int32_t *nb = l->nb + 6 * i;
    const float *restrict n0 = u + (size_t)nb[0] * cp, *restrict n1 = u + (size_t)nb[1] * cp,
                          *restrict n2 = u + (size_t)nb[2] * cp,
                          *restrict n3 = u + (size_t)nb[3] * cp,
                          *restrict n4 = u + (size_t)nb[4] * cp,
                          *restrict n5 = u + (size_t)nb[5] * cp;
    const float *restrict fi = l->f ? l->f + i * cp : NULL;
    const float inv = l->diag ? 1.0f / l->diag[i] : 1.0f / 6.0f;
    for (size_t k0 = 0; k0 < cp; k0 += CB_HM_LANES) {
        float s[CB_HM_LANES];
        for (int j = 0; j < CB_HM_LANES; j++)
            s[j] = ((n0[k0 + j] + n1[k0 + j]) + (n2[k0 + j] + n3[k0 + j])) +
                   (n4[k0 + j] + n5[k0 + j]);
        if (fi)
            for (int j = 0; j < CB_HM_LANES; j++) s[j] += fi[k0 + j];
        for (int j = 0; j < CB_HM_LANES; j++) s[j] *= inv;
        if (omega != 1.0f)
            for (int j = 0; j < CB_HM_LANES; j++)
                s[j] = ui[k0 + j] + omega * (s[j] - ui[k0 + j]);
        if (mx)
            for (int j = 0; j < CB_HM_LANES; j++) {
                float d = fabsf(s[j] - ui[k0 + j]);
                mx[j] = mx[j] > d ? mx[j] : d;
            }
        for (int j = 0; j < CB_HM_LANES; j++) ui[k0 + j] = s[j];
    }
}

HOT static void smooth_range(par_job *j, size_t a, size_t b, int t)
{
    const cbi_hm_level *l = &j->c->p->lev[j->level];
    const size_t off = j->colour ? l->nred : 0;
    float mx[CB_HM_LANES] = {0};
    for (size_t i = off + a; i < off + b; i++)
        smooth_one(l, j->c->p->cp, i, j->omega, j->want_max ? mx : NULL);
    float m = 0;
    for (int k = 0; k < CB_HM_LANES; k++) m = m > mx[k] ? m : mx[k];
    j->max[t] = m;
}

static cb_result cpu_smooth(void *ctx, int level, int colour, float omega, float *maxc,
                            cb_error *err)
{
    cpu_ctx *c = ctx;
    const cbi_hm_level *l = &c->p->lev[level];
    par_job j;
    j.c = c, j.level = level, j.colour = colour, j.want_max = maxc != NULL, j.omega = omega;
    par_for(c, &j, smooth_range, colour ? l->nunk - l->nred : l->nred);
    if (maxc) *maxc = job_max(&j);
    return CB_OK;
}

/* r = f + sum(neighbours) - diag u at unknown i, into r[cp]. */
static inline void residual_one(const cbi_hm_level *l, size_t cp, size_t i, float *restrict r)
{
    const float *u = l->u, *restrict ui = u + i * cp;
    const int32_t *nb = l->nb + 6 * i;
    const float *restrict n0 = u + (size_t)nb[0] * cp, *restrict n1 = u + (size_t)nb[1] * cp,
                          *restrict n2 = u + (size_t)nb[2] * cp,
                          *restrict n3 = u + (size_t)nb[3] * cp,
                          *restrict n4 = u + (size_t)nb[4] * cp,
                          *restrict n5 = u + (size_t)nb[5] * cp;
    const float *restrict fi = l->f ? l->f + i * cp : NULL;
    const float dg = l->diag ? l->diag[i] : 6.0f;
    for (size_t k0 = 0; k0 < cp; k0 += CB_HM_LANES) {
        for (int j = 0; j < CB_HM_LANES; j++) {
            size_t k = k0 + (size_t)j;
            r[k] = (((n0[k] + n1[k]) + (n2[k] + n3[k])) + (n4[k] + n5[k])) - dg * ui[k];
        }
        if (fi)
            for (int j = 0; j < CB_HM_LANES; j++) r[k0 + (size_t)j] += fi[k0 + (size_t)j];
    }
}

/* Children of a coarse cell whose index bits (one per axis) have an even
 * sum: the red ones, (x + y + z) even, as the coarse cell's corner is even. */
static const int red_child[4] = {0, 3, 5, 6};

HOT static void restrict_range(par_job *j, size_t a, size_t b, int t)
{
    const size_t cp = j->c->p->cp;
    const cbi_hm_level *f = &j->c->p->lev[j->level];
    const cbi_hm_level *l = &j->c->p->lev[j->level + 1];
    float *r = j->c->scratch + (size_t)t * cp;
    for (size_t i = a; i < b; i++) {
        float *fi = l->f + i * cp;
        memset(fi, 0, cp * sizeof(float));
        for (int q4 = 0; q4 < 4; q4++) {
            int32_t ch = l->child[8 * i + (size_t)red_child[q4]];
            if (ch < 0) continue;
            residual_one(f, cp, (size_t)ch, r);
            for (size_t k = 0; k < cp; k++) fi[k] += r[k];
        }
        /* (2h)^2 / h^2 times the average of 8 children */
        for (size_t k = 0; k < cp; k++) fi[k] *= 0.5f;
    }
}

static cb_result cpu_restrict(void *ctx, int level, cb_error *err)
{
    cpu_ctx *c = ctx;
    cbi_hm_level *l = &c->p->lev[level + 1];
    memset(l->u, 0, l->nslots * c->p->cp * sizeof(float));
    par_job j;
    j.c = c, j.level = level;
    par_for(c, &j, restrict_range, l->nunk);
    return CB_OK;
}

HOT static void prolong_range(par_job *j, size_t a, size_t b, int t)
{
    const size_t cp = j->c->p->cp;
    cbi_hm_level *f = &j->c->p->lev[j->level];
    const cbi_hm_level *l = &j->c->p->lev[j->level + 1];
    for (size_t i = f->nred + a; i < f->nred + b; i++) {
        float *ui = f->u + i * cp;
        for (int q = 0; q < 8; q++) {
            int32_t s = f->pro[8 * i + (size_t)q];
            if ((size_t)s == l->zero_slot) continue;
            const float w = cbi_hm_pro_weight[q], *e = l->u + (size_t)s * cp;
            for (size_t k = 0; k < cp; k++) ui[k] += w * e[k];
        }
    }
}

static cb_result cpu_prolong(void *ctx, int level, cb_error *err)
{
    cpu_ctx *c = ctx;
    par_job j;
    j.c = c, j.level = level;
    par_for(c, &j, prolong_range, c->p->lev[level].nunk - c->p->lev[level].nred);
    return CB_OK;
}

HOT static void norm2_range(par_job *j, size_t a, size_t b, int t)
{
    const size_t cp = j->c->p->cp;
    const cbi_hm_level *l = &j->c->p->lev[0];
    float *r = j->c->scratch + (size_t)t * cp;
    double s = 0;
    for (size_t i = a; i < b; i++) {
        residual_one(l, cp, i, r);
        double si = 0;
        for (size_t k = 0; k < cp; k++) si += (double)r[k] * r[k];
        s += si;
    }
    j->sum[t] = s;
}

static cb_result cpu_norm2(void *ctx, int red_only, double *r2, cb_error *err)
{
    cpu_ctx *c = ctx;
    par_job j;
    j.c = c;
    par_for(c, &j, norm2_range, red_only ? c->p->lev[0].nred : c->p->lev[0].nunk);
    *r2 = job_sum(&j);
    return CB_OK;
}

HOT static void jacobi_range(par_job *j, size_t a, size_t b, int t)
{
    const size_t cp = j->c->p->cp;
    const cbi_hm_level *l = &j->c->p->lev[0];
    const float *u = l->u;
    float *un = j->c->u2;
    double s = 0;
    float mx = 0;
    for (size_t i = a; i < b; i++) {
        const int32_t *nb = l->nb + 6 * i;
        const float *n0 = u + (size_t)nb[0] * cp, *n1 = u + (size_t)nb[1] * cp,
                    *n2 = u + (size_t)nb[2] * cp, *n3 = u + (size_t)nb[3] * cp,
                    *n4 = u + (size_t)nb[4] * cp, *n5 = u + (size_t)nb[5] * cp;
        const float *ui = u + i * cp;
        float *o = un + i * cp;
        /* residual = diag (new - old): sc scales the change to it, except
         * for the constant 6 (applied to the sum) */
        const float inv = l->diag ? 1.0f / l->diag[i] : 1.0f / 6.0f,
                    sc = l->diag ? l->diag[i] : 1.0f;
        for (size_t k0 = 0; k0 < cp; k0 += CB_HM_LANES) {
            float m[CB_HM_LANES], d2[CB_HM_LANES];
            for (int q = 0; q < CB_HM_LANES; q++) {
                size_t k = k0 + (size_t)q;
                float v = (((n0[k] + n1[k]) + (n2[k] + n3[k])) + (n4[k] + n5[k])) * inv;
                float d = v - ui[k];
                o[k] = v;
                m[q] = fabsf(d);
                d2[q] = (sc * d) * (sc * d);
            }
            double sd = 0;
            for (int q = 0; q < CB_HM_LANES; q++) {
                mx = mx > m[q] ? mx : m[q];
                sd += d2[q];
            }
            s += sd;
        }
    }
    j->sum[t] = s;
    j->max[t] = mx;
}

static cb_result cpu_jacobi(void *ctx, double *r2, float *maxc, cb_error *err)
{
    cpu_ctx *c = ctx;
    cbi_hm_level *l = &c->p->lev[0];
    par_job j;
    j.c = c;
    par_for(c, &j, jacobi_range, l->nunk);
    /* swap arrays; the fixed slots are identical in both */
    float *un = c->u2;
    c->u2 = l->u;
    l->u = un;
    /* residual of the old iterate = 6 (new - old), or diag (new - old) */
    *r2 = (l->diag ? 1.0 : 36.0) * job_sum(&j);
    *maxc = job_max(&j);
    return CB_OK;
}

static const cbi_hm_ops cpu_ops = {cpu_smooth, cpu_restrict, cpu_prolong,
                                   cpu_norm2,  cpu_jacobi,   NULL};

/* ------------------------------------------------------------------------ */
/* Solver drivers (shared by the CPU and the device)                          */

typedef struct solve_params {
    cb_harmonic_solver solver;
    double tol;
    int max_it;
    cb_progress_fn progress;
    void *progress_user;
} solve_params;

typedef struct solve_stats {
    int iterations;
    double fine_sweeps, residual;
    float max_change;
    int thesis_it;
    double thesis_res;
} solve_stats;

/* V(pre, post) cycle parameters, measured on the star cages (C = 42, 162;
 * resolutions 32, 64) in fine-sweep equivalents to a residual of 1e-6,
 * without over-relaxation: V(2,2) 39-45; V(2,1), V(1,2) 43-47; V(1,1) 42-48
 * (10-12 cycles); V(3,2) 45. Pre and post must both be at least 1 (see
 * cbi_hm_ops). Over-relaxing some half sweeps (see vcycle) by SMOOTH_OMEGA
 * took V(2,2) from 6-8 cycles to 4-5 at 32, 64 and 128 (omega 1.5: 4-6,
 * 1.6-1.8: 4-5, 1.9 and 2.0: 5); red-black SOR as a multigrid smoother:
 * Yavneh, "On red-black SOR smoothing in multigrid", SIAM J. Sci. Comput.
 * 17 (1996). */
#define PRE_SWEEPS 2
#define POST_SWEEPS 2
#define COARSE_SWEEPS 16
#define SMOOTH_OMEGA 1.7

/* host: a serial CPU context over the same problem, for the device's
 * coarsest level (ops->sync_level moves its f and u). */
static cb_result vcycle(const cbi_hm_ops *ops, void *ctx, cbi_hm_problem *p, int li, void *host,
                        double *work, float *maxc, cb_error *err)
{
    cb_result rc;
    const double scale = (double)p->lev[li].nunk / (double)p->lev[0].nunk;
    if (li == p->nlev - 1) {
        /* Coarsest level: a few hundred unknowns, swept COARSE_SWEEPS times
         * (on the star cages at 32 and 64, 8 to 60 sweeps take the same
         * number of cycles; none at all takes 17 instead of 7). For a device
         * this runs on the host: one blocking read and one write instead of
         * 2 * COARSE_SWEEPS tiny launches. */
        const int sweeps = p->nlev == 1 ? 2 : COARSE_SWEEPS;
        const cbi_hm_ops *o = ops;
        void *x = ctx;
        if (li > 0 && ops->sync_level) {
            if ((rc = ops->sync_level(ctx, li, 1, err)) != CB_OK) return rc;
            memset(p->lev[li].u, 0, p->lev[li].nslots * p->cp * sizeof(float));
            o = &cpu_ops, x = host;
        }
        for (int s = 0; s < sweeps; s++) {
            int last = p->nlev == 1 && s == sweeps - 1;
            float m0 = 0, m1 = 0;
            if ((rc = o->smooth(x, li, 0, 1.0f, last ? &m0 : NULL, err)) != CB_OK) return rc;
            if ((rc = o->smooth(x, li, 1, 1.0f, last ? &m1 : NULL, err)) != CB_OK) return rc;
            if (last) *maxc = fmaxf(m0, m1);
        }
        if (o != ops && (rc = ops->sync_level(ctx, li, 0, err)) != CB_OK) return rc;
        *work += sweeps * scale;
        return CB_OK;
    }
    const int pre = PRE_SWEEPS, post = POST_SWEEPS;
    /* Over-relaxed: all pre-smoothing half sweeps but the last (the
     * restriction needs its zero black residual, cbi_hm_ops) and the black
     * post-smoothing ones but the last (the norm needs it). The first red
     * post-smoothing half sweep must be exact (it ignores the unprolonged
     * red values); over-relaxing the later red ones cost 2-3 cycles. */
    const float om = (float)SMOOTH_OMEGA;
    for (int s = 0; s < pre; s++) {
        if ((rc = ops->smooth(ctx, li, 0, om, NULL, err)) != CB_OK) return rc;
        if ((rc = ops->smooth(ctx, li, 1, s == pre - 1 ? 1.0f : om, NULL, err)) != CB_OK)
            return rc;
    }
    if ((rc = ops->restrict_residual(ctx, li, err)) != CB_OK) return rc;
    if ((rc = vcycle(ops, ctx, p, li + 1, host, work, maxc, err)) != CB_OK) return rc;
    if ((rc = ops->prolong(ctx, li, err)) != CB_OK) return rc;
    for (int s = 0; s < post; s++) {
        int last = li == 0 && s == post - 1;
        float m0 = 0, m1 = 0;
        if ((rc = ops->smooth(ctx, li, 0, 1.0f, last ? &m0 : NULL, err)) != CB_OK) return rc;
        if ((rc = ops->smooth(ctx, li, 1, s == post - 1 ? 1.0f : om, last ? &m1 : NULL, err)) !=
            CB_OK)
            return rc;
        if (last) *maxc = fmaxf(m0, m1);
    }
    /* sweeps, plus half a sweep each for the red-children restriction and
     * the black-only prolongation */
    *work += (pre + post + 1) * scale;
    return CB_OK;
}

static cb_result run_solver(const cbi_hm_ops *ops, void *ctx, cbi_hm_problem *p,
                            const solve_params *sp, solve_stats *st, cb_error *err)
{
    cb_result rc;
    double r2 = 0, r0;
    cpu_ctx host;
    memset(&host, 0, sizeof host);
    host.p = p;
    host.nthreads = 1;
    st->thesis_it = -1;
    st->thesis_res = 0;
    if (sp->solver == CB_SOLVER_JACOBI) {
        r0 = -1;
        for (int it = 0; it < sp->max_it; it++) {
            float mx = 0;
            if ((rc = ops->jacobi(ctx, &r2, &mx, err)) != CB_OK) return rc;
            if (r0 < 0) r0 = sqrt(r2) > 0 ? sqrt(r2) : 1;
            st->iterations = it + 1;
            st->fine_sweeps = it + 1;
            st->max_change = mx;
            st->residual = sqrt(r2) / r0; /* of the iterate before this sweep */
            if (st->thesis_it < 0 && mx < THESIS_CHANGE) {
                st->thesis_it = it + 1;
                st->thesis_res = st->residual;
            }
            if (st->residual <= sp->tol) break;
            if (sp->progress && (it & 63) == 0 &&
                sp->progress(sp->progress_user, "harmonic", (size_t)it, (size_t)sp->max_it))
                return cbi_err(err, CB_ERR_CANCELED, "harmonic: canceled");
        }
        return CB_OK;
    }
    if ((rc = ops->norm2(ctx, 0, &r2, err)) != CB_OK) return rc;
    r0 = sqrt(r2) > 0 ? sqrt(r2) : 1;
    st->fine_sweeps = 1;
    st->residual = sqrt(r2) / r0;
    for (int it = 0; it < sp->max_it && st->residual > sp->tol; it++) {
        double work = 0;
        float mx = 0;
        if ((rc = vcycle(ops, ctx, p, 0, &host, &work, &mx, err)) != CB_OK) return rc;
        /* the cycle ended with a black half sweep (or a one-level sweep) */
        if ((rc = ops->norm2(ctx, 1, &r2, err)) != CB_OK) return rc;
        st->fine_sweeps += work + 0.5;
        st->iterations = it + 1;
        st->max_change = mx;
        st->residual = sqrt(r2) / r0;
        if (sp->progress &&
            sp->progress(sp->progress_user, "harmonic", (size_t)it + 1, (size_t)sp->max_it))
            return cbi_err(err, CB_ERR_CANCELED, "harmonic: canceled");
    }
    return CB_OK;
}

/* Conjugate gradients on level 0, one independent recurrence per function
 * (CPU only), unpreconditioned. The 7-point matrix is symmetric with the
 * diagonal 6, or the sub-cell boundary's diagonal, couplings -1. */
static cb_result cpu_cg(cbi_hm_problem *p, const solve_params *sp, solve_stats *st,
                        cb_error *err)
{
    cb_result rc = CB_OK;
    cbi_hm_level *l = &p->lev[0];
    const size_t cp = p->cp, n = l->nunk;
    float *r = cbi_alloc_array(n * cp, sizeof(float));
    float *d = cbi_calloc_array(l->nslots * cp, sizeof(float)); /* fixed slots stay 0 */
    float *q = cbi_alloc_array(n * cp, sizeof(float));
    double *rr = cbi_calloc_array(cp, sizeof(double)),
           *dq = cbi_calloc_array(cp, sizeof(double)),
           *rn = cbi_calloc_array(cp, sizeof(double));
    if (!r || !d || !q || !rr || !dq || !rn) {
        rc = cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory (CG)");
        goto cleanup;
    }
    st->thesis_it = -1;
    for (size_t i = 0; i < n; i++) residual_one(l, cp, i, r + i * cp);
    memcpy(d, r, n * cp * sizeof(float));
    double r0 = 0;
    for (size_t i = 0; i < n * cp; i++) rr[i % cp] += (double)r[i] * r[i];
    for (size_t k = 0; k < cp; k++) r0 += rr[k];
    r0 = sqrt(r0) > 0 ? sqrt(r0) : 1;
    st->residual = 1;
    st->fine_sweeps = 1;
    for (int it = 0; it < sp->max_it && st->residual > sp->tol; it++) {
        memset(dq, 0, cp * sizeof(double));
        for (size_t i = 0; i < n; i++) {
            const int32_t *nb = l->nb + 6 * i;
            for (size_t k = 0; k < cp; k++) {
                float s = d[(size_t)nb[0] * cp + k] + d[(size_t)nb[1] * cp + k] +
                          d[(size_t)nb[2] * cp + k] + d[(size_t)nb[3] * cp + k] +
                          d[(size_t)nb[4] * cp + k] + d[(size_t)nb[5] * cp + k];
                float a = (l->diag ? l->diag[i] : 6.0f) * d[i * cp + k] - s;
                q[i * cp + k] = a;
                dq[k] += (double)a * d[i * cp + k];
            }
        }
        memset(rn, 0, cp * sizeof(double));
        float mx = 0;
        for (size_t i = 0; i < n; i++)
            for (size_t k = 0; k < cp; k++) {
                float alpha = dq[k] > 0 ? (float)(rr[k] / dq[k]) : 0.0f;
                float du = alpha * d[i * cp + k];
                l->u[i * cp + k] += du;
                mx = fmaxf(mx, fabsf(du));
                r[i * cp + k] -= alpha * q[i * cp + k];
                rn[k] += (double)r[i * cp + k] * r[i * cp + k];
            }
        double tot = 0;
        for (size_t k = 0; k < cp; k++) {
            float beta = rr[k] > 0 ? (float)(rn[k] / rr[k]) : 0.0f;
            rr[k] = rn[k];
            tot += rn[k];
            for (size_t i = 0; i < n; i++) d[i * cp + k] = r[i * cp + k] + beta * d[i * cp + k];
        }
        st->iterations = it + 1;
        st->fine_sweeps += 3; /* matrix product, update, direction */
        st->max_change = mx;
        st->residual = sqrt(tot) / r0;
        if (sp->progress && (it & 15) == 0 &&
            sp->progress(sp->progress_user, "harmonic", (size_t)it + 1, (size_t)sp->max_it)) {
            rc = cbi_err(err, CB_ERR_CANCELED, "harmonic: canceled");
            goto cleanup;
        }
    }
cleanup:
    free(r);
    free(d);
    free(q);
    free(rr);
    free(dq);
    free(rn);
    return rc;
}

/* ------------------------------------------------------------------------ */
/* Sampling and correction                                                    */

/* Smallest change of row (C weights) in the norm sum d_i^2 / m_i that makes
 * sum w = 1 and sum w v = p (docs/REFERENCES.md, T1): d = M A^T lambda with
 * (A M A^T) lambda = g, A's columns (1, v_i). Returns 0 when singular. */
static int exact_correct(const cb_mesh *cage, const double *p, double *row)
{
    const size_t nv = cage->nverts;
    double g[4] = {1, p[0], p[1], p[2]}, a[4][4] = {{0}}, lam[4];
    for (size_t i = 0; i < nv; i++) {
        const double *v = cage->verts + 3 * i;
        double ai[4] = {1, v[0], v[1], v[2]}, m = fabs(row[i]) + 1e-4;
        for (int r = 0; r < 4; r++) {
            g[r] -= row[i] * ai[r];
            for (int c = 0; c < 4; c++) a[r][c] += m * ai[r] * ai[c];
        }
    }
    if (!cbi_solve4(a, g, 1e-300, lam)) return 0;
    for (size_t i = 0; i < nv; i++) {
        const double *v = cage->verts + 3 * i;
        double m = fabs(row[i]) + 1e-4;
        row[i] += m * (lam[0] + lam[1] * v[0] + lam[2] * v[1] + lam[3] * v[2]);
    }
    return 1;
}

/* Sub-cell sampling: trilinear over the 8 nodes around x, those that are no
 * unknown replaced by the scheme's own extrapolation: first from each unknown
 * neighbour in the dual cell whose arm toward the node is cut, through the
 * crossing and the node one step further inside (when that arm is not cut),
 * else through the crossing and that neighbour; then, for the nodes still
 * missing, the parallelogram rule on a face of the cell (u = u1 + u2 - u12).
 * All are exact on linear functions, so sampling keeps the scheme's linear
 * precision. val holds 8 x C doubles. Returns 0 when no node is an
 * unknown. */
static int sample_subcell(const grid *g, const cbi_hm_problem *p, const double *x, double *row,
                          double *val)
{
    const cbi_hm_level *l = &p->lev[0];
    const size_t C = p->c, cp = p->cp;
    int i0[3], known[8] = {0}, nknown = 0;
    double t[3];
    size_t cell[8];
    for (int a = 0; a < 3; a++) {
        double q = (x[a] - g->origin[a]) / g->h - 0.5, fl = floor(q);
        i0[a] = (int)fl;
        t[a] = q - fl;
        if (i0[a] < 0) i0[a] = 0, t[a] = 0;
        if (i0[a] > g->n[a] - 2) i0[a] = g->n[a] - 2, t[a] = 1;
    }
    for (int b = 0; b < 8; b++) {
        cell[b] = cell_index(g, i0[0] + (b & 1), i0[1] + ((b >> 1) & 1),
                             i0[2] + ((b >> 2) & 1));
        if (!g->unk[cell[b]]) continue;
        const float *v = l->u + (size_t)l->map[cell[b]] * cp;
        for (size_t k = 0; k < C; k++) val[(size_t)b * C + k] = v[k];
        known[b] = 1, nknown++;
    }
    if (!nknown) return 0;
    for (int b = 0; b < 8; b++) {
        if (known[b]) continue;
        double *gh = val + (size_t)b * C;
        int m = 0, rough = -1; /* rough: an arm whose extrapolation was damped */
        memset(gh, 0, C * sizeof *gh);
        for (int a = 0; a < 3; a++) {
            const int bq = b ^ (1 << a);
            if (!g->unk[cell[bq]]) continue;
            const size_t iq = (size_t)l->map[cell[bq]];
            const int arm = 2 * a + ((b >> a) & 1); /* from the neighbour toward b */
            const size_t slot = (size_t)l->nb[6 * iq + (size_t)arm];
            if (slot < l->nunk) continue;
            const double th = g->fix_theta[slot - l->nunk];
            const size_t back = (size_t)l->nb[6 * iq + (size_t)(arm ^ 1)];
            const float *ub = l->u + slot * cp;
            /* Through the crossing and the node behind the neighbour, or the
             * crossing behind it (theta_b away): both exact on linear
             * functions, the gain (1 - th) / (th + behind) at most 1 for a
             * node and damped below 0.1 cell between two crossings. */
            const double thb = back < l->nunk ? 1.0 : g->fix_theta[back - l->nunk];
            const double den = th + thb;
            if (den < 0.1) {
                if (m == 0) rough = a;
                if (m > 0 || rough != a) continue;
            } else if (rough >= 0) {
                memset(gh, 0, C * sizeof *gh), m = 0, rough = -1;
            }
            const double s = (1 - th) / fmax(den, 0.1), sb = back < l->nunk ? 1.0 : thb;
            const float *u2 = l->u + back * cp;
            for (size_t k = 0; k < C; k++) {
                double gam = (double)ub[k] * th;
                gh[k] += gam + (gam - (double)u2[k] * sb) * s;
            }
            m++;
        }
        if (!m) continue;
        for (size_t k = 0; k < C; k++) gh[k] /= m;
        known[b] = 2; /* not yet usable by the parallelogram pass below */
    }
    for (int b = 0; b < 8; b++) known[b] = known[b] != 0;
    for (int pass = 0; pass < 2; pass++) {
        int add[8] = {0};
        for (int b = 0; b < 8; b++) {
            if (known[b]) continue;
            for (int a = 0; a < 3 && !add[b]; a++)
                for (int c = a + 1; c < 3 && !add[b]; c++) {
                    const int b1 = b ^ (1 << a), b2 = b ^ (1 << c), b12 = b1 ^ (1 << c);
                    if (!known[b1] || !known[b2] || !known[b12]) continue;
                    double *gh = val + (size_t)b * C;
                    for (size_t k = 0; k < C; k++)
                        gh[k] = val[(size_t)b1 * C + k] + val[(size_t)b2 * C + k] -
                                val[(size_t)b12 * C + k];
                    add[b] = 1;
                }
        }
        for (int b = 0; b < 8; b++) known[b] |= add[b];
    }
    double wsum = 0;
    for (int b = 0; b < 8; b++) {
        double w = ((b & 1) ? t[0] : 1 - t[0]) * (((b >> 1) & 1) ? t[1] : 1 - t[1]) *
                   (((b >> 2) & 1) ? t[2] : 1 - t[2]);
        if (w == 0 || !known[b]) continue;
        for (size_t k = 0; k < C; k++) row[k] += w * val[(size_t)b * C + k];
        wsum += w;
    }
    if (!(wsum > 1e-6)) return 0;
    for (size_t k = 0; k < C; k++) row[k] /= wsum;
    return 1;
}

static cb_result sample(const cb_mesh *cage, const grid *g, const cbi_hm_problem *p,
                        const double *pts, size_t npts, int correct, cb_weights *out,
                        cb_harmonic_report *rep, cb_error *err)
{
    uint8_t *cls = cbi_alloc_array(npts, 1);
    double *ghost = g->unk ? cbi_alloc_array(8 * p->c, sizeof *ghost) : NULL;
    if (!cls || (g->unk && !ghost)) {
        free(cls);
        free(ghost);
        return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory");
    }
    /* A point in an interior cell is inside (the cell meets no triangle and
     * is cut off from the border); only the others need a winding number. */
    size_t counts[3];
    cb_result rc = CB_OK;
    for (size_t i = 0; i < npts; i++) {
        int ok = 1;
        size_t idx[3];
        for (int a = 0; a < 3; a++) {
            double q = floor((pts[3 * i + (size_t)a] - g->origin[a]) / g->h);
            if (!(q >= 0 && q < g->n[a]))
                ok = 0;
            else
                idx[a] = (size_t)q;
        }
        cls[i] = 255;
        if (ok &&
            g->type[cell_index(g, (int)idx[0], (int)idx[1], (int)idx[2])] == CELL_INTERIOR)
            cls[i] = CB_INSIDE;
        else if ((rc = cb_classify_points(cage, pts + 3 * i, 1, 1e-9, cls + i, counts, err)) !=
                 CB_OK)
            break;
    }
    if (rc != CB_OK) {
        free(cls);
        free(ghost);
        return rc;
    }
    const cbi_hm_level *l = &p->lev[0];
    const size_t C = p->c, cp = p->cp;
    double diag = cb_points_diagonal(pts, npts);
    if (!(diag > 0)) diag = cb_mesh_diagonal(cage);
    size_t outside = 0;
    double drift = 0, recon = 0;
    for (size_t i = 0; i < npts; i++) {
        const double *x = pts + 3 * i;
        double *row = out->w + i * C;
        memset(row, 0, C * sizeof *row);
        int done = 0;
        if (cls[i] == CB_INSIDE && g->unk) {
            done = sample_subcell(g, p, x, row, ghost);
            if (!done) memset(row, 0, C * sizeof *row);
        } else if (cls[i] == CB_INSIDE) {
            int i0[3];
            double t[3];
            for (int a = 0; a < 3; a++) {
                double q = (x[a] - g->origin[a]) / g->h - 0.5;
                double fl = floor(q);
                i0[a] = (int)fl;
                t[a] = q - fl;
                if (i0[a] < 0) i0[a] = 0, t[a] = 0;
                if (i0[a] > g->n[a] - 2) i0[a] = g->n[a] - 2, t[a] = 1;
            }
            /* Trilinear over the non-exterior corners (exterior cells carry
             * no value), renormalized over those. */
            double wsum = 0;
            for (int b = 0; b < 8; b++) {
                int cx = i0[0] + (b & 1), cy = i0[1] + ((b >> 1) & 1),
                    cz = i0[2] + ((b >> 2) & 1);
                size_t ci = cell_index(g, cx, cy, cz);
                if (g->type[ci] == CELL_EXTERIOR) continue;
                double w = ((b & 1) ? t[0] : 1 - t[0]) * (((b >> 1) & 1) ? t[1] : 1 - t[1]) *
                           (((b >> 2) & 1) ? t[2] : 1 - t[2]);
                if (w == 0) continue;
                const float *v = l->u + (size_t)l->map[ci] * cp;
                for (size_t k = 0; k < C; k++) row[k] += w * (double)v[k];
                wsum += w;
            }
            if (wsum > 1e-6) {
                for (size_t k = 0; k < C; k++) row[k] /= wsum;
                done = 1;
            } else {
                memset(row, 0, C * sizeof *row);
            }
        }
        if (!done) {
            nearest_hat(cage, x, row);
            outside++;
        }
        double s = 0;
        for (size_t k = 0; k < C; k++) s += row[k];
        drift = fmax(drift, fabs(s - 1));
        if (s != 0)
            for (size_t k = 0; k < C; k++) row[k] /= s;
        double e[3] = {-x[0], -x[1], -x[2]};
        for (size_t k = 0; k < C; k++)
            for (int a = 0; a < 3; a++) e[a] += row[k] * cage->verts[3 * k + (size_t)a];
        recon = fmax(recon, sqrt(dot3(e, e)) / diag);
        if (correct) exact_correct(cage, x, row);
    }
    free(cls);
    free(ghost);
    rep->outside_points = outside;
    rep->drift_max = drift;
    rep->recon_err_max_rel = recon;
    return CB_OK;
}

/* ------------------------------------------------------------------------ */
/* Linear-precision boundary values                                           */

typedef struct vt_adj {
    size_t *start; /* nverts + 1 */
    uint32_t *tri; /* triangles around each vertex */
    uint32_t *stamp;
    uint32_t *set;
    double *mass;
    uint32_t now;
} vt_adj;

static cb_result adj_build(const cb_mesh *cage, vt_adj *a, cb_error *err)
{
    a->start = cbi_calloc_array(cage->nverts + 1, sizeof *a->start);
    a->tri = cbi_alloc_array(3 * cage->ntris, sizeof *a->tri);
    a->stamp = cbi_calloc_array(cage->nverts, sizeof *a->stamp);
    a->set = cbi_alloc_array(cage->nverts, sizeof *a->set);
    a->mass = cbi_alloc_array(cage->nverts, sizeof *a->mass);
    if (!a->start || !a->tri || !a->stamp || !a->set || !a->mass)
        return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory");
    for (size_t i = 0; i < 3 * cage->ntris; i++) a->start[cage->tris[i] + 1]++;
    for (size_t v = 0; v < cage->nverts; v++) a->start[v + 1] += a->start[v];
    size_t *fill = cbi_alloc_array(cage->nverts, sizeof *fill);
    if (!fill) return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory");
    memcpy(fill, a->start, cage->nverts * sizeof *fill);
    for (size_t i = 0; i < 3 * cage->ntris; i++)
        a->tri[fill[cage->tris[i]]++] = (uint32_t)(i / 3);
    free(fill);
    return CB_OK;
}

static void adj_free(vt_adj *a)
{
    free(a->start);
    free(a->tri);
    free(a->stamp);
    free(a->set);
    free(a->mass);
}

/* Solves (sum_i m_i a_i a_i^T) lambda = g over the set, a_i = (1, v_i);
 * adds d_i = m_i a_i . lambda to val. Returns 0 when singular. */
static int min_change(const cb_mesh *cage, const uint32_t *set, size_t n, const double *mass,
                      const double g[4], double scale, float *val)
{
    double a[4][4] = {{0}}, b[4], lam[4];
    for (size_t s = 0; s < n; s++) {
        const double *v = cage->verts + 3 * (size_t)set[s];
        double ai[4] = {1, v[0] / scale, v[1] / scale, v[2] / scale};
        for (int r = 0; r < 4; r++)
            for (int c = 0; c < 4; c++) a[r][c] += mass[s] * ai[r] * ai[c];
    }
    double tr = a[0][0] + a[1][1] + a[2][2] + a[3][3];
    for (int r = 0; r < 4; r++) b[r] = r ? g[r] / scale : g[0];
    if (!cbi_solve4(a, b, 1e-9 * tr, lam)) return 0;
    for (size_t s = 0; s < n; s++) {
        const double *v = cage->verts + 3 * (size_t)set[s];
        val[set[s]] += (float)(mass[s] *
                               (lam[0] +
                                (lam[1] * v[0] + lam[2] * v[1] + lam[3] * v[2]) / scale));
    }
    return 1;
}

/* Boundary value at cell centre c whose closest cage point q lies on
 * triangle t: hat(q) plus the smallest change in sum d_i^2 / m_i with
 * sum d = 0 and sum d_i v_i = c - q (docs/REFERENCES.md, T1),
 * m_i = 1 + hat_i over the vertices of the triangles around t's corners (all
 * vertices when that neighbourhood is flat). Then sum b v = c exactly, so the
 * 7-point Laplacian (exact on linear functions) reproduces every point. */
static void linear_boundary(const cb_mesh *cage, vt_adj *a, size_t t, const double *c,
                            const double *bary, double scale, float *val)
{
    const uint32_t *f = cage->tris + 3 * t;
    double q[3] = {0, 0, 0};
    for (int k = 0; k < 3; k++)
        for (int d = 0; d < 3; d++) q[d] += bary[k] * cage->verts[3 * (size_t)f[k] + (size_t)d];
    double g[4] = {0, c[0] - q[0], c[1] - q[1], c[2] - q[2]};
    if (++a->now == 0) {
        memset(a->stamp, 0, cage->nverts * sizeof *a->stamp);
        a->now = 1;
    }
    size_t n = 0;
    for (int k = 0; k < 3; k++)
        for (size_t j = a->start[f[k]]; j < a->start[f[k] + 1]; j++)
            for (int m = 0; m < 3; m++) {
                uint32_t v = cage->tris[3 * (size_t)a->tri[j] + (size_t)m];
                if (a->stamp[v] == a->now) continue;
                a->stamp[v] = a->now;
                a->set[n] = v;
                a->mass[n++] = 1;
            }
    for (size_t s = 0; s < n; s++)
        for (int k = 0; k < 3; k++)
            if (a->set[s] == f[k]) a->mass[s] += bary[k];
    if (min_change(cage, a->set, n, a->mass, g, scale, val)) return;
    for (size_t v = 0; v < cage->nverts; v++) a->set[v] = (uint32_t)v, a->mass[v] = 1;
    min_change(cage, a->set, cage->nverts, a->mass, g, scale, val);
}

/* ------------------------------------------------------------------------ */
/* Entry point                                                                */

static cb_result check_closed(const cb_mesh *cage, cb_error *err)
{
    cbi_edges e;
    cb_result rc = cbi_edges_build(&e, cage->tris, cage->ntris, 0);
    if (rc != CB_OK)
        return cbi_err(err, rc, "harmonic: %s",
                       rc == CB_ERR_NOMEM ? "out of memory" : "cage too large");
    for (size_t i = 0; i < e.ne; i++)
        if (cbi_edge_nuses(&e, i) != 2) {
            rc = cbi_err(err, CB_ERR_CAGE,
                         "harmonic: the cage is not closed: edge %u-%u is used by %zu "
                         "triangle(s), expected 2",
                         (unsigned)e.edge[2 * i], (unsigned)e.edge[2 * i + 1],
                         cbi_edge_nuses(&e, i));
            break;
        }
    cbi_edges_free(&e);
    return rc;
}

/* Options with their defaults filled in, checked, and the cage checked:
 * indices in range, finite vertices, closed. */
static cb_result harmonic_options(const cb_mesh *cage, const cb_harmonic_options *opt,
                                  cb_harmonic_options *o, cb_error *err)
{
    if (opt)
        *o = *opt;
    else
        memset(o, 0, sizeof *o);
    if (o->resolution == 0) o->resolution = 64;
    if (o->tolerance == 0) o->tolerance = 1e-6;
    if (o->max_memory == 0) o->max_memory = (size_t)2 << 30;
    if (o->max_iterations == 0)
        o->max_iterations = o->solver == CB_SOLVER_MULTIGRID ? 100
                            : o->solver == CB_SOLVER_CG      ? 5000
                                                             : 100000;
    if (o->resolution < 16 || o->resolution > 256)
        return cbi_err(err, CB_ERR_INVALID, "harmonic: resolution %d out of range 16..256",
                       o->resolution);
    if (!(o->tolerance >= 1e-12 && o->tolerance <= 0.1))
        return cbi_err(err, CB_ERR_INVALID, "harmonic: tolerance %g out of range [1e-12, 0.1]",
                       o->tolerance);
    if (o->threads < 0 || o->threads > 1024)
        return cbi_err(err, CB_ERR_INVALID, "harmonic: threads %d out of range 0..1024",
                       o->threads);
    if ((unsigned)o->solver > CB_SOLVER_JACOBI || o->max_iterations < 0)
        return cbi_err(err, CB_ERR_INVALID, "harmonic: unknown solver %d", (int)o->solver);
    if ((unsigned)o->boundary > CB_BOUNDARY_SUBCELL)
        return cbi_err(err, CB_ERR_INVALID, "harmonic: unknown boundary %d", (int)o->boundary);
    for (size_t i = 0; i < 3 * cage->ntris; i++)
        if (cage->tris[i] >= cage->nverts)
            return cbi_err(err, CB_ERR_RANGE,
                           "harmonic: cage triangle %zu uses vertex %u of %zu", i / 3,
                           (unsigned)cage->tris[i], cage->nverts);
    for (size_t i = 0; i < 3 * cage->nverts; i++)
        if (!isfinite(cage->verts[i]))
            return cbi_err(err, CB_ERR_NONFINITE,
                           "harmonic: cage vertex %zu has a non-finite coordinate", i / 3);
    return check_closed(cage, err);
}

/* Classification: the grid's cells as exterior, boundary (with their
 * nearest triangle) or interior. *scratch gets the bytes it takes. */
static cb_result classify_grid(const cb_mesh *cage, const cb_harmonic_options *o, grid *g,
                               size_t *scratch, cb_harmonic_report *rep, cb_error *err)
{
    grid_dims(cage, o->resolution, g);
    rep->nx = g->n[0], rep->ny = g->n[1], rep->nz = g->n[2];
    rep->cell = g->h;
    /* classification scratch: type, dist2, tri, level-0 map, and one chunk
     * of cell centres with their classes */
    *scratch = g->ncells * (1 + 4 + 4 + 4) + classify_chunk(g) * (24 + 8 + 1);
    rep->memory_bytes = *scratch;
    if (*scratch > o->max_memory)
        return cbi_err(err, CB_ERR_LIMIT,
                       "harmonic: a %dx%dx%d grid needs %zu MiB for classification alone, "
                       "above the limit of %zu MiB; lower the resolution",
                       g->n[0], g->n[1], g->n[2], *scratch >> 20, o->max_memory >> 20);
    g->type = cbi_alloc_array(g->ncells, 1);
    g->dist2 = cbi_alloc_array(g->ncells, sizeof *g->dist2);
    g->tri = cbi_alloc_array(g->ncells, sizeof *g->tri);
    if (!g->type || !g->dist2 || !g->tri)
        return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory for the grid");
    memset(g->type, CELL_UNSEEN, g->ncells);
    for (size_t i = 0; i < g->ncells; i++) g->dist2[i] = FLT_MAX, g->tri[i] = -1;
    rasterize(cage, g);
    cb_result rc = classify_cells(cage, g, err);
    if (rc != CB_OK) return rc;
    rep->cells_exterior = g->counts[CELL_EXTERIOR];
    rep->cells_boundary = g->counts[CELL_BOUNDARY];
    rep->cells_interior = g->counts[CELL_INTERIOR];
    if (!g->counts[CELL_INTERIOR])
        return cbi_err(err, CB_ERR_INVALID,
                       "harmonic: no interior grid cell at resolution %d (cell %g): the cage "
                       "is "
                       "thinner than about two cells; raise the resolution",
                       o->resolution, g->h);
    return CB_OK;
}

/* Memory estimate before any value array exists. Coarse levels hold at most
 * ~1/7 of the fine unknowns (plus their rim); count 1/4. */
static cb_result check_memory(const cb_harmonic_options *o, const grid *g,
                              const cbi_hm_problem *p, size_t npts, size_t scratch,
                              cb_harmonic_report *rep, cb_error *err)
{
    const int sub = g->unk != NULL;
    double vals = (double)(sub ? g->nunk + g->nfixed + 1
                               : g->counts[CELL_INTERIOR] + g->counts[CELL_BOUNDARY] + 1) *
                  (double)p->cp * 4;
    double unk = (double)(sub ? g->nunk : g->counts[CELL_INTERIOR]);
    double est = (double)scratch + vals + unk * (4 + 24 + 32);
    /* sub-cell: the unknowns' mask, the crossings, the fixed slots' sources
     * and the diagonal */
    if (sub)
        est += (double)g->ncells + (double)g->ncross * sizeof(crossing) +
               (double)g->nfixed * 12 + unk * 4;
    if (o->solver == CB_SOLVER_MULTIGRID)
        est += 0.25 * (2 * unk * (double)p->cp * 4 + unk * 64);
    if (o->solver == CB_SOLVER_JACOBI) est += vals;
    if (o->solver == CB_SOLVER_CG) est += vals + 2 * unk * (double)p->cp * 4;
    est += (double)npts * (double)p->c * 8;
    rep->memory_bytes = (size_t)est;
    if (est > (double)o->max_memory)
        return cbi_err(err, CB_ERR_LIMIT,
                       "harmonic: a %dx%dx%d grid with %zu cage vertices needs about %zu MiB, "
                       "above the limit of %zu MiB; lower the resolution or raise the limit",
                       g->n[0], g->n[1], g->n[2], p->c, (size_t)(est / 1048576),
                       o->max_memory >> 20);
    return CB_OK;
}

double cb_harmonic_memory_bound(const cb_mesh *cage, size_t npts,
                                const cb_harmonic_options *opt)
{
    cb_harmonic_options o;
    grid g;
    cbi_hm_problem p;
    cb_harmonic_report rep;
    memset(&o, 0, sizeof o);
    if (opt) o = *opt;
    if (o.resolution == 0) o.resolution = 64;
    o.max_memory = SIZE_MAX;
    if (!cage || !cage->verts || !cage->nverts || o.resolution < 16 || o.resolution > 256 ||
        (unsigned)o.solver > CB_SOLVER_JACOBI)
        return 0;
    memset(&g, 0, sizeof g);
    memset(&p, 0, sizeof p);
    grid_dims(cage, o.resolution, &g);
    p.c = cage->nverts;
    p.cp = (p.c + CB_HM_LANES - 1) / CB_HM_LANES * CB_HM_LANES;
    /* Every cell counted interior: classification only lowers the counts. */
    g.counts[CELL_INTERIOR] = g.ncells;
    size_t scratch = g.ncells * (1 + 4 + 4 + 4) + classify_chunk(&g) * (24 + 8 + 1);
    /* sub-cell: its mask and diagonal; its fixed slots stand for cells that
     * are no unknown */
    if (o.boundary == CB_BOUNDARY_SUBCELL) scratch += g.ncells * (1 + 4);
    check_memory(&o, &g, &p, npts, scratch, &rep, NULL);
    return (double)rep.memory_bytes;
}

/* Hierarchy (the fine level, and coarser ones for multigrid) and values. */
static cb_result build_levels(grid *g, cbi_hm_problem *p, const cb_harmonic_options *o,
                              cb_error *err)
{
    p->nlev = 1;
    cb_result rc = g->unk ? build_fine_subcell(g, p, err) : build_fine(g, p, err);
    if (rc != CB_OK) return rc;
    if (o->solver == CB_SOLVER_MULTIGRID) {
        while (p->nlev < CB_HM_MAX_LEVELS && p->lev[p->nlev - 1].nunk > 256) {
            const cbi_hm_level *f = &p->lev[p->nlev - 1];
            if (f->nx < 4 || f->ny < 4 || f->nz < 4) break;
            p->nlev++;
            if ((rc = build_coarse(p, p->nlev - 1, err)) != CB_OK) return rc;
        }
    }
    return alloc_values(p, err);
}

/* Mean value coordinates of x in the planar polygon q (n 2D corners; Hormann
 * and Floater, "Mean value coordinates for arbitrary planar polygons", ACM TOG
 * 25, 2006: tan(alpha_i / 2) = (r_i r_i+1 - D_i) / det_i), linear on an edge
 * x lies on, the corner's own at a corner. Into w (n doubles). */
static void polygon_mvc(const double *q, size_t n, const double x[2], double *w)
{
    double sum = 0;
    for (size_t i = 0; i < n; i++) {
        const size_t j = (i + 1) % n;
        const double s0[2] = {q[2 * i] - x[0], q[2 * i + 1] - x[1]},
                     s1[2] = {q[2 * j] - x[0], q[2 * j + 1] - x[1]};
        const double r0 = hypot(s0[0], s0[1]), r1 = hypot(s1[0], s1[1]);
        const double det = s0[0] * s1[1] - s0[1] * s1[0], dt = s0[0] * s1[0] + s0[1] * s1[1];
        if (r0 == 0 || (det == 0 && dt < 0)) { /* at corner i, or on edge i */
            memset(w, 0, n * sizeof *w);
            w[i] = r0 == 0 ? 1 : r1 / (r0 + r1);
            if (r0 != 0) w[j] = r0 / (r0 + r1);
            return;
        }
        /* tan of half the angle at x spanned by edge i, kept in w[j] for now */
        w[j] = det == 0 ? 0 : (r0 * r1 - dt) / det;
    }
    /* w[i] = (tan_{i-1} + tan_i) / r_i: tan_i sits in w[i+1], tan_{i-1} in w[i] */
    double first = w[0], prev = w[0];
    for (size_t i = 0; i < n; i++) {
        const double ti = i + 1 < n ? w[i + 1] : first,
                     r = hypot(q[2 * i] - x[0], q[2 * i + 1] - x[1]);
        w[i] = (prev + ti) / r;
        prev = ti;
        sum += w[i];
    }
    for (size_t i = 0; i < n; i++) w[i] = sum != 0 ? w[i] / sum : 1.0 / (double)n;
}

/* Adds s times the cage's value at the point of triangle t with barycentric
 * coordinates b into v: the triangle's b, or for a triangle of a polygon
 * face, the polygon's mean value coordinates after projecting it and the
 * point onto its Newell plane (non-planar polygons included). Mean value
 * coordinates are those of Blender's Mesh Deform on polygons, are linear on
 * each edge (so they agree with the neighbouring face there) and reproduce
 * linear functions on planar polygons of any degree, where bilinear values
 * would serve quads only. scratch: 3 doubles per corner of the largest face. */
static void face_value(const cb_mesh *cage, size_t t, const double b[3], float s, float *v,
                       double *scratch)
{
    const uint32_t *tri = cage->tris + 3 * t, *c = NULL;
    size_t n = cage->tri_face ? cb_mesh_face(cage, cb_mesh_tri_face(cage, t), &c, NULL) : 3;
    if (n <= 3 || !c) {
        for (int m = 0; m < 3; m++) v[tri[m]] += (float)b[m] * s;
        return;
    }
    double x[3] = {0, 0, 0}, nrm[3] = {0, 0, 0};
    for (int m = 0; m < 3; m++)
        for (int a = 0; a < 3; a++) x[a] += b[m] * cage->verts[3 * (size_t)tri[m] + (size_t)a];
    for (size_t i = 0; i < n; i++) { /* Newell */
        const double *p = cage->verts + 3 * (size_t)c[i],
                     *q = cage->verts + 3 * (size_t)c[(i + 1) % n];
        nrm[0] += (p[1] - q[1]) * (p[2] + q[2]);
        nrm[1] += (p[2] - q[2]) * (p[0] + q[0]);
        nrm[2] += (p[0] - q[0]) * (p[1] + q[1]);
    }
    double len = sqrt(dot3(nrm, nrm));
    if (!(len > 0)) {
        for (int m = 0; m < 3; m++) v[tri[m]] += (float)b[m] * s;
        return;
    }
    for (int a = 0; a < 3; a++) nrm[a] /= len;
    double e1[3], e2[3],
        ref[3] = {fabs(nrm[0]) < 0.9 ? 1.0 : 0.0, fabs(nrm[0]) < 0.9 ? 0.0 : 1.0, 0};
    cross3(nrm, ref, e1);
    double l1 = sqrt(dot3(e1, e1));
    for (int a = 0; a < 3; a++) e1[a] /= l1;
    cross3(nrm, e1, e2);
    double *q2 = scratch, *w = scratch + 2 * n, x2[2] = {dot3(x, e1), dot3(x, e2)};
    for (size_t i = 0; i < n; i++) {
        const double *p = cage->verts + 3 * (size_t)c[i];
        q2[2 * i] = dot3(p, e1), q2[2 * i + 1] = dot3(p, e2);
    }
    polygon_mvc(q2, n, x2, w);
    for (size_t i = 0; i < n; i++) v[c[i]] += (float)w[i] * s;
}

/* Sub-cell boundary values: each fixed slot holds the cage's value at its
 * crossing (face_value) divided by the arm's theta (the stencil's weight of
 * that arm); an arm that ends at a node without a crossing, the value at the
 * cage point nearest to that node. */
static cb_result subcell_values(const cb_mesh *cage, const grid *g, cbi_hm_problem *p,
                                cb_error *err)
{
    cbi_hm_level *l = &p->lev[0];
    size_t maxdeg = 3;
    for (size_t f = 0; cage->tri_face && f < cage->nfaces; f++) {
        size_t n = cage->face_start[f + 1] - cage->face_start[f];
        if (n > maxdeg) maxdeg = n;
    }
    double *scratch = cbi_alloc_array(3 * maxdeg, sizeof *scratch);
    if (!scratch) return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory");
    for (size_t k = 0; k < g->nfixed; k++) {
        float *v = l->u + (l->nunk + k) * p->cp;
        const float w = 1.0f / g->fix_theta[k];
        if (g->fix_src[k] >= 0) {
            const crossing *c = &g->cross[g->fix_src[k]];
            const double b[3] = {c->bary[0], c->bary[1], c->bary[2]};
            face_value(cage, (size_t)c->tri, b, w, v, scratch);
            continue;
        }
        const size_t ci = (size_t)(-1 - g->fix_src[k]);
        double x[3], b[3];
        size_t t = 0;
        cell_centre(g, (int)(ci % (size_t)g->n[0]),
                    (int)((ci / (size_t)g->n[0]) % (size_t)g->n[1]),
                    (int)(ci / ((size_t)g->n[0] * (size_t)g->n[1])), x);
        cb_surface_closest(cage->verts, cage->tris, cage->ntris, x, &t, b);
        face_value(cage, t, b, w, v, scratch);
    }
    free(scratch);
    return CB_OK;
}

/* Boundary values: hat functions at the closest cage point. */
static cb_result boundary_values(const cb_mesh *cage, const grid *g, cbi_hm_problem *p,
                                 const cb_harmonic_options *o, cb_error *err)
{
    cbi_hm_level *l = &p->lev[0];
    if (g->unk) return subcell_values(cage, g, p, err);
    const int linear = o->boundary == CB_BOUNDARY_LINEAR;
    vt_adj adj;
    memset(&adj, 0, sizeof adj);
    cb_result rc = CB_OK;
    if (linear && (rc = adj_build(cage, &adj, err)) != CB_OK) {
        adj_free(&adj);
        return rc;
    }
    const double scale = cb_mesh_diagonal(cage);
    for (size_t ci = 0; ci < g->ncells; ci++) {
        if (g->type[ci] != CELL_BOUNDARY) continue;
        assert(g->tri[ci] >= 0 && l->map[ci] >= 0);
        int x = (int)(ci % (size_t)g->n[0]),
            y = (int)((ci / (size_t)g->n[0]) % (size_t)g->n[1]),
            z = (int)(ci / ((size_t)g->n[0] * (size_t)g->n[1]));
        double c[3], b[3];
        cell_centre(g, x, y, z, c);
        const uint32_t *f = cage->tris + 3 * (size_t)g->tri[ci];
        cbi_triangle_closest(c, cage->verts + 3 * (size_t)f[0], cage->verts + 3 * (size_t)f[1],
                             cage->verts + 3 * (size_t)f[2], b);
        float *v = l->u + (size_t)l->map[ci] * p->cp;
        for (int k = 0; k < 3; k++) v[f[k]] += (float)b[k];
        if (linear) linear_boundary(cage, &adj, (size_t)g->tri[ci], c, b, scale, v);
    }
    adj_free(&adj);
    return CB_OK;
}

/* Solve: on the device when given one, else on the CPU's threads (cc's
 * buffers are the caller's to free). */
static cb_result solve(const cb_harmonic_options *o, const cbi_hm_device *dev,
                       cbi_hm_problem *p, cpu_ctx *cc, cb_harmonic_report *rep, cb_error *err)
{
    cb_result rc = CB_OK;
    solve_params sp = {o->solver, o->tolerance, o->max_iterations, o->progress,
                       o->progress_user};
    solve_stats st;
    memset(&st, 0, sizeof st);
    if (dev && o->solver == CB_SOLVER_CG)
        return cbi_err(err, CB_ERR_UNSUPPORTED,
                       "harmonic: conjugate gradients run on the CPU only; use the multigrid "
                       "or "
                       "Jacobi solver on the OpenCL device, or pass no engine");
    if (dev) {
        void *clctx = NULL;
        if ((rc = dev->begin(dev->dev, p, o->solver == CB_SOLVER_JACOBI, &clctx, err)) != CB_OK)
            return rc;
        rc = run_solver(dev->ops, clctx, p, &sp, &st, err);
        cb_result rc2 = dev->end(clctx, p, rc == CB_OK, rc == CB_OK ? err : NULL);
        if (rc == CB_OK) rc = rc2;
        if (rc != CB_OK) return rc;
        rep->on_device = 1;
    } else if (o->solver == CB_SOLVER_CG) {
        if ((rc = cpu_cg(p, &sp, &st, err)) != CB_OK) return rc;
    } else {
        if (o->solver == CB_SOLVER_JACOBI) {
            cc->u2 = cbi_alloc_array(p->lev[0].nslots * p->cp, sizeof(float));
            if (!cc->u2) return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory (Jacobi)");
            memcpy(cc->u2, p->lev[0].u, p->lev[0].nslots * p->cp * sizeof(float));
        }
        long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
        cc->nthreads = o->threads > 0 ? o->threads : ncpu > 0 ? (int)ncpu : 1;
        if (cc->nthreads > MAX_THREADS) cc->nthreads = MAX_THREADS;
        cc->scratch = cbi_alloc_array((size_t)cc->nthreads * p->cp, sizeof(float));
        if (!cc->scratch) return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory");
        rep->threads = cc->nthreads;
        if ((rc = run_solver(&cpu_ops, cc, p, &sp, &st, err)) != CB_OK) return rc;
    }
    rep->iterations = st.iterations;
    rep->fine_sweeps = st.fine_sweeps;
    rep->residual = st.residual;
    rep->max_change = st.max_change;
    rep->thesis_stop_iteration = st.thesis_it;
    rep->thesis_stop_residual = st.thesis_res;
    return CB_OK;
}

cb_result cbi_bind_harmonic(const cb_mesh *cage, const double *pts, size_t npts,
                            const cb_harmonic_options *opt, const cbi_hm_device *dev,
                            cb_weights *out, cb_harmonic_report *rep, cb_error *err)
{
    cb_result rc = CB_OK;
    cb_harmonic_options o;
    cb_harmonic_report rloc;
    grid g;
    cbi_hm_problem p;
    cpu_ctx cc;
    memset(&cc, 0, sizeof cc);
    cc.p = &p;
    memset(&g, 0, sizeof g);
    memset(&p, 0, sizeof p);
    if (!rep) rep = &rloc;
    memset(rep, 0, sizeof *rep);
    rep->thesis_stop_iteration = -1;
    if (!out) return cbi_err(err, CB_ERR_INVALID, "harmonic: NULL output");
    memset(out, 0, sizeof *out);
    if (!cage || !cage->verts || !cage->tris || cage->ntris < 4 || (npts && !pts))
        return cbi_err(err, CB_ERR_INVALID, "harmonic: NULL or empty cage/points");
    if ((rc = harmonic_options(cage, opt, &o, err)) != CB_OK) return rc;

    double t0 = now_s();
    p.c = cage->nverts;
    p.cp = (p.c + CB_HM_LANES - 1) / CB_HM_LANES * CB_HM_LANES;
    size_t scratch = 0;
    rc = classify_grid(cage, &o, &g, &scratch, rep, err);
    if (rc == CB_OK && o.boundary == CB_BOUNDARY_SUBCELL) rc = subcell_prepare(cage, &g, err);
    rep->t_classify = now_s() - t0;
    if (rc != CB_OK) goto cleanup;
    if ((rc = check_memory(&o, &g, &p, npts, scratch, rep, err)) != CB_OK) goto cleanup;

    double t1 = now_s();
    if ((rc = build_levels(&g, &p, &o, err)) != CB_OK) goto cleanup;
    rep->levels = p.nlev;
    if ((rc = boundary_values(cage, &g, &p, &o, err)) != CB_OK) goto cleanup;
    free(g.dist2);
    g.dist2 = NULL;
    rep->t_boundary = now_s() - t1;

    double t2 = now_s();
    if ((rc = solve(&o, dev, &p, &cc, rep, err)) != CB_OK) goto cleanup;
    rep->t_solve = now_s() - t2;

    /* Sample. */
    double t3 = now_s();
    if ((rc = cb_weights_alloc(out, CB_METHOD_HARMONIC, npts, p.c, 0)) != CB_OK) {
        rc = cbi_err(err, rc, "harmonic: cannot allocate %zu x %zu weights", npts, p.c);
        goto cleanup;
    }
    if ((rc = sample(cage, &g, &p, pts, npts, o.exact_correction, out, rep, err)) != CB_OK) {
        cb_weights_free(out);
        memset(out, 0, sizeof *out);
        goto cleanup;
    }
    rep->t_sample = now_s() - t3;
cleanup:
    free(cc.u2);
    free(cc.scratch);
    problem_free(&p);
    free(g.type);
    free(g.dist2);
    free(g.tri);
    free(g.unk);
    free(g.cross);
    free(g.fix_src);
    free(g.fix_theta);
    return rc;
}
