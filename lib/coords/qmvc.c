/* Quad mean value coordinates (Thiery, Memari, Boubekeur, "Mean value
 * coordinates for quad cages in 3D", ACM TOG 37(6), 2018).
 *
 * Mean value coordinates of a point x for a closed surface interpolated by
 * phi_i (Ju, Schaefer, Warren 2005, eq. 2): w_i = integral over the unit
 * sphere around x of phi_i(sigma) / r(sigma), r the distance to the surface
 * along sigma, normalized to sum to one. A triangle carries its barycentric
 * coordinates (closed form: lib/coords/mvc.c); a quad carries the bilinear
 * interpolant of its corners on the bilinear patch through them,
 *     q(u, v) = (1-u)(1-v) p0 + u(1-v) p1 + uv p2 + (1-u)v p3,
 * which is what makes the weights independent of a diagonal. With the patch
 * as the parameter domain, dsigma = ((q - x) . n) / |q - x|^3 du dv with
 * n = q_u x q_v (signed: the part of a bent quad seen from behind counts
 * negatively, as the triangles of the MVC path do), so
 *     w_i = integral over [0,1]^2 of B_i(u,v) ((q - x) . n) / |q - x|^4 du dv.
 * n is linear in (u, v): n = a x b + u (a x c) + v (c x b) with a = p1 - p0,
 * b = p3 - p0, c = p0 - p1 + p2 - p3.
 *
 * We evaluate that integral itself: tensor Gauss-Legendre rules on a
 * quadtree of (u, v) cells, a cell split until its size is below its
 * distance from x (the rule's order picked from that ratio, so that the
 * error of each cell is about 1e-10 of its value: Gauss-Legendre converges
 * as rho^-2k for an integrand analytic in the Bernstein ellipse of
 * parameter rho, here set by the complex zeros of |q - x|^2). Then the
 * weights are normalized and the least change restoring linear precision
 * exactly is applied (a 4x4 solve; the change is of the quadrature's error).
 *
 * Special cases, with the absolute tolerance tol of the MVC path:
 *   - x within tol of a cage vertex: the delta at that vertex;
 *   - x within tol of a quad (the closest point by Newton's method on the
 *     patch, from the closest point of its two triangles): the bilinear
 *     coordinates of that point, which is the limit of the weights there;
 *     on a planar quad, bilinear interpolation is reproduced exactly;
 *   - x within tol of a triangle: its barycentric coordinates (as MVC).
 * Near a quad's plane or edges the quadtree refines towards the closest
 * point, so no special formula is needed and nothing divides by a small
 * number. Points outside the cage are handled as the MVC path handles them:
 * the same signed integrals, normalized (mean value coordinates are defined
 * everywhere but on the surface, where they extend continuously; outside,
 * where the cage is not convex, the sum can approach zero as for MVC).
 *
 * A quad that is not convex in its best-fit plane (ear-clipped by the
 * reader) folds as a bilinear patch, so it keeps its triangles, as do
 * n-gons. A cage of triangles only gets exactly the MVC path's weights. */
#include "coords/coords_internal.h"
#include "core/internal.h"

#include <math.h>
#include <string.h>

#define DEFAULT_TOL_REL 1e-10
#define DEFAULT_CHUNK 4096
#define MAX_DEPTH 52

/* Gauss-Legendre nodes on [-1, 1] and weights, orders 4, 6, 8, 12. */
static const double gl4x[4] = {-0.8611363115940526, -0.3399810435848563, 0.3399810435848563,
                               0.8611363115940526};
static const double gl4w[4] = {0.3478548451374538, 0.6521451548625461, 0.6521451548625461,
                               0.3478548451374538};
static const double gl6x[6] = {-0.9324695142031521, -0.6612093864662645, -0.2386191860831969,
                               0.2386191860831969,  0.6612093864662645,  0.9324695142031521};
static const double gl6w[6] = {0.1713244923791704, 0.3607615730481386, 0.4679139345726910,
                               0.4679139345726910, 0.3607615730481386, 0.1713244923791704};
static const double gl8x[8] = {-0.9602898564975363, -0.7966664774136267, -0.5255324099163290,
                               -0.1834346424956498, 0.1834346424956498,  0.5255324099163290,
                               0.7966664774136267,  0.9602898564975363};
static const double gl8w[8] = {0.1012285362903763, 0.2223810344533745, 0.3137066458778873,
                               0.3626837833783620, 0.3626837833783620, 0.3137066458778873,
                               0.2223810344533745, 0.1012285362903763};
static const double gl12x[12] = {-0.9815606342467192, -0.9041172563704749, -0.7699026741943047,
                                 -0.5873179542866175, -0.3678314989981802, -0.1252334085114689,
                                 0.1252334085114689,  0.3678314989981802,  0.5873179542866175,
                                 0.7699026741943047,  0.9041172563704749,  0.9815606342467192};
static const double gl12w[12] = {0.0471753363865118, 0.1069393259953184, 0.1600783285433462,
                                 0.2031674267230659, 0.2334925365383548, 0.2491470458134028,
                                 0.2491470458134028, 0.2334925365383548, 0.2031674267230659,
                                 0.1600783285433462, 0.1069393259953184, 0.0471753363865118};

/* Cell size over distance below which a cell is integrated with a rule of
 * the given order rather than split (rho^-2k about 1e-11 or below). */
static const struct {
    double ratio;
    int k;
    const double *x, *w;
} rules[4] = {
    {0.25, 4, gl4x, gl4w}, {0.5, 6, gl6x, gl6w}, {0.8, 8, gl8x, gl8w}, {1.0, 12, gl12x, gl12w}};

static void sub3(const double *a, const double *b, double *r)
{
    r[0] = a[0] - b[0], r[1] = a[1] - b[1], r[2] = a[2] - b[2];
}

static void cross3(const double *a, const double *b, double *r)
{
    r[0] = a[1] * b[2] - a[2] * b[1];
    r[1] = a[2] * b[0] - a[0] * b[2];
    r[2] = a[0] * b[1] - a[1] * b[0];
}

static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* The patch relative to x: r(u,v) = e0 + u a + v b + uv c, n(u,v) = N0 + u Nu + v Nv. */
typedef struct patch {
    double e0[3], a[3], b[3], c[3], N0[3], Nu[3], Nv[3];
} patch;

static void patch_at(const patch *P, double u, double v, double r[3])
{
    for (int i = 0; i < 3; i++) r[i] = P->e0[i] + u * P->a[i] + v * P->b[i] + u * v * P->c[i];
}

/* Accumulates the tensor rule of order rules[ri] over the cell into w[4]. */
static void cell_rule(const patch *P, int ri, double u0, double u1, double v0, double v1,
                      double w[4])
{
    const int k = rules[ri].k;
    const double *gx = rules[ri].x, *gw = rules[ri].w;
    const double hu = (u1 - u0) / 2, hv = (v1 - v0) / 2, mu = (u0 + u1) / 2, mv = (v0 + v1) / 2;
    double acc[4] = {0, 0, 0, 0};
    for (int j = 0; j < k; j++) {
        const double v = mv + hv * gx[j];
        double s[4] = {0, 0, 0, 0};
        for (int i = 0; i < k; i++) {
            const double u = mu + hu * gx[i];
            double r[3], n[3];
            for (int c = 0; c < 3; c++) {
                r[c] = P->e0[c] + u * P->a[c] + v * (P->b[c] + u * P->c[c]);
                n[c] = P->N0[c] + u * P->Nu[c] + v * P->Nv[c];
            }
            const double r2 = dot3(r, r);
            const double f = gw[i] * dot3(r, n) / (r2 * r2);
            s[0] += f * (1 - u);
            s[1] += f * u;
        }
        /* B0 = (1-u)(1-v), B1 = u(1-v), B2 = uv, B3 = (1-u)v. */
        acc[0] += gw[j] * (1 - v) * s[0];
        acc[1] += gw[j] * (1 - v) * s[1];
        acc[2] += gw[j] * v * s[1];
        acc[3] += gw[j] * v * s[0];
    }
    const double jac = hu * hv;
    for (int i = 0; i < 4; i++) w[i] += jac * acc[i];
}

static void cell(const patch *P, double u0, double u1, double v0, double v1, int depth,
                 double w[4])
{
    double q[4][3], m[3], R2 = 0;
    patch_at(P, u0, v0, q[0]);
    patch_at(P, u1, v0, q[1]);
    patch_at(P, u1, v1, q[2]);
    patch_at(P, u0, v1, q[3]);
    patch_at(P, (u0 + u1) / 2, (v0 + v1) / 2, m);
    for (int k = 0; k < 4; k++) {
        double d[3];
        sub3(q[k], m, d);
        double l2 = dot3(d, d);
        if (l2 > R2) R2 = l2;
    }
    /* The cell lies in its corners' hull, so in the ball of radius R about m;
     * r is relative to x, so |m| is the distance from x to m. */
    const double R = sqrt(R2), dist = sqrt(dot3(m, m)) - R, size = 2 * R;
    for (int ri = 0; ri < 4; ri++)
        if (size <= rules[ri].ratio * dist) {
            cell_rule(P, ri, u0, u1, v0, v1, w);
            return;
        }
    if (depth >= MAX_DEPTH) {
        cell_rule(P, 3, u0, u1, v0, v1, w);
        return;
    }
    const double um = (u0 + u1) / 2, vm = (v0 + v1) / 2;
    cell(P, u0, um, v0, vm, depth + 1, w);
    cell(P, um, u1, v0, vm, depth + 1, w);
    cell(P, um, u1, vm, v1, depth + 1, w);
    cell(P, u0, um, vm, v1, depth + 1, w);
}

/* Closest point of the patch to x (at the origin of P's frame): Newton's
 * method on |r(u,v)|^2 in [0,1]^2 from (u, v). Returns the squared distance. */
static double patch_closest(const patch *P, double *pu, double *pv)
{
    double u = *pu, v = *pv, r[3];
    for (int it = 0; it < 32; it++) {
        double ru[3], rv[3];
        patch_at(P, u, v, r);
        for (int c = 0; c < 3; c++) {
            ru[c] = P->a[c] + v * P->c[c];
            rv[c] = P->b[c] + u * P->c[c];
        }
        double gu = dot3(r, ru), gv = dot3(r, rv);
        double huu = dot3(ru, ru), hvv = dot3(rv, rv), huv = dot3(ru, rv) + dot3(r, P->c);
        double det = huu * hvv - huv * huv;
        double du, dv;
        if (det > 1e-14 * huu * hvv) {
            du = -(hvv * gu - huv * gv) / det;
            dv = -(huu * gv - huv * gu) / det;
        } else {
            /* Indefinite near a fold: a gradient step. */
            du = huu > 0 ? -gu / huu : 0;
            dv = hvv > 0 ? -gv / hvv : 0;
        }
        double nu = fmin(1, fmax(0, u + du)), nv = fmin(1, fmax(0, v + dv));
        int done = fabs(nu - u) < 1e-15 && fabs(nv - v) < 1e-15;
        u = nu, v = nv;
        if (done) break;
    }
    patch_at(P, u, v, r);
    *pu = u, *pv = v;
    return dot3(r, r);
}

static void patch_init(patch *P, const double *cverts, const uint32_t *q, const double x[3])
{
    const double *p0 = cverts + 3 * (size_t)q[0], *p1 = cverts + 3 * (size_t)q[1],
                 *p2 = cverts + 3 * (size_t)q[2], *p3 = cverts + 3 * (size_t)q[3];
    sub3(p0, x, P->e0);
    sub3(p1, p0, P->a);
    sub3(p3, p0, P->b);
    for (int i = 0; i < 3; i++) P->c[i] = p0[i] - p1[i] + p2[i] - p3[i];
    cross3(P->a, P->b, P->N0);
    cross3(P->a, P->c, P->Nu);
    cross3(P->c, P->b, P->Nv);
}

/* One quad's unnormalized weights; returns 1 when x is within tol of it (w:
 * the bilinear coordinates of the closest point). */
static int quad_weights(const double *cverts, const uint32_t *q, const double x[3], double tol,
                        double w[4])
{
    patch P;
    patch_init(&P, cverts, q, x);
    const double *p[4];
    for (int k = 0; k < 4; k++) p[k] = cverts + 3 * (size_t)q[k];
    /* The patch is within |c| / 4 of its two triangles along 0-2. */
    double b1[3], b2[3];
    double d1 = cbi_triangle_closest(x, p[0], p[1], p[2], b1);
    double d2 = cbi_triangle_closest(x, p[0], p[2], p[3], b2);
    double slack = tol + sqrt(dot3(P.c, P.c)) / 4;
    if (fmin(d1, d2) <= slack * slack) {
        /* (u, v) of the triangles' corners: (0,0) (1,0) (1,1) and (0,0) (1,1) (0,1). */
        double u, v;
        if (d1 <= d2)
            u = b1[1] + b1[2], v = b1[2];
        else
            u = b2[1], v = b2[1] + b2[2];
        if (patch_closest(&P, &u, &v) <= tol * tol) {
            w[0] = (1 - u) * (1 - v), w[1] = u * (1 - v), w[2] = u * v, w[3] = (1 - u) * v;
            return 1;
        }
    }
    memset(w, 0, 4 * sizeof *w);
    cell(&P, 0, 1, 0, 1, 0, w);
    return 0;
}

/* ------------------------------------------------------------------------ */
/* The cage: its quads (bilinear) and the triangles of its other faces        */

void cbi_qmvc_cage_free(cbi_qmvc_cage *c)
{
    if (!c) return;
    free(c->quads);
    free(c->tris);
    cbi_mvc_ctx_free(&c->mvc);
    memset(c, 0, sizeof *c);
}

/* Face f's quad in the orientation of its triangles (which an orientation
 * fix may have reversed), or 0 when it is not a convex quad of 4 distinct
 * corners. */
static int face_quad(const cb_mesh *m, size_t f, size_t t0, uint32_t q[4])
{
    const uint32_t *c;
    if (cb_mesh_face(m, f, &c, NULL) != 4) return 0;
    if (cb_mesh_face_rule(m, f) == CB_TRI_EAR) return 0;
    for (int i = 0; i < 4; i++)
        for (int j = i + 1; j < 4; j++)
            if (c[i] == c[j]) return 0;
    const uint32_t *t = m->tris + 3 * t0;
    int i = 0;
    while (i < 4 && c[i] != t[0]) i++;
    if (i == 4) return 0;
    int same = c[(i + 1) % 4] == t[1];
    for (int k = 0; k < 4; k++) q[k] = same ? c[k] : c[3 - k];
    return 1;
}

cb_result cbi_qmvc_cage_init(cbi_qmvc_cage *c, const cb_mesh *cage)
{
    memset(c, 0, sizeof *c);
    c->verts = cage->verts;
    c->nv = cage->nverts;
    size_t nf = cage->face_start ? cage->nfaces : 0;
    c->quads = cbi_alloc_array(4 * (nf ? nf : 1), sizeof *c->quads);
    c->tris = cbi_alloc_array(3 * (cage->ntris ? cage->ntris : 1), sizeof *c->tris);
    if (!c->quads || !c->tris) goto nomem;
    for (size_t f = 0; f < nf; f++) {
        size_t n = cage->face_start[f + 1] - cage->face_start[f];
        size_t t0 = cage->face_start[f] - 2 * f;
        if (n >= 3 && face_quad(cage, f, t0, c->quads + 4 * c->nq)) {
            c->nq++;
        } else {
            for (size_t k = 0; n >= 3 && k < n - 2; k++)
                memcpy(c->tris + 3 * c->nt++, cage->tris + 3 * (t0 + k), 3 * sizeof *c->tris);
        }
    }
    if (!nf) {
        memcpy(c->tris, cage->tris, 3 * cage->ntris * sizeof *c->tris);
        c->nt = cage->ntris;
    }
    if (!c->nq &&
        cbi_mvc_ctx_init(&c->mvc, cage->verts, cage->nverts, cage->tris, cage->ntris) != CB_OK)
        goto nomem;
    return CB_OK;
nomem:
    cbi_qmvc_cage_free(c);
    return CB_ERR_NOMEM;
}

/* The least change of the normalized weights w that makes sum w_i (v_i - x)
 * = 0 and sum w_i = 1 hold (lengths in units of the cage's scale s). */
static void restore_linear(const double *cverts, size_t nv, const double x[3], double s,
                           double *w)
{
    double G[4][4] = {{0}}, r[4] = {0, 0, 0, -1}, y[4];
    for (size_t i = 0; i < nv; i++) {
        const double *v = cverts + 3 * i;
        double a[4] = {(v[0] - x[0]) / s, (v[1] - x[1]) / s, (v[2] - x[2]) / s, 1};
        for (int j = 0; j < 4; j++) {
            r[j] += w[i] * a[j];
            for (int k = 0; k < 4; k++) G[j][k] += a[j] * a[k];
        }
    }
    for (int j = 0; j < 4; j++) r[j] = -r[j];
    if (!cbi_solve4(G, r, 1e-300, y)) return;
    for (size_t i = 0; i < nv; i++) {
        const double *v = cverts + 3 * i;
        w[i] += y[0] * (v[0] - x[0]) / s + y[1] * (v[1] - x[1]) / s + y[2] * (v[2] - x[2]) / s +
                y[3];
    }
}

void cbi_qmvc_finish(const cbi_qmvc_cage *c, const double x[3], double *w)
{
    const size_t nv = c->nv;
    double scale = 0, sum = 0;
    for (size_t i = 0; i < nv; i++) {
        const double *v = c->verts + 3 * i;
        double e[3];
        sub3(v, x, e);
        scale = fmax(scale, sqrt(dot3(e, e)));
        sum += w[i];
    }
    for (size_t i = 0; i < nv; i++) w[i] /= sum;
    restore_linear(c->verts, nv, x, scale, w);
}

int cbi_qmvc_point(cbi_qmvc_cage *c, const double x[3], double tol, double *w)
{
    const size_t nv = c->nv;
    const double *cv = c->verts;
    if (!(tol >= 0)) tol = 0;
    if (!c->nq) return cbi_mvc_ctx_point(&c->mvc, x, tol, w, NULL, NULL);
    double scale = 0;
    for (size_t i = 0; i < nv; i++) {
        const double *v = cv + 3 * i;
        double e[3];
        sub3(v, x, e);
        double d = sqrt(dot3(e, e));
        if (d > scale) scale = d;
        if (d <= tol) {
            memset(w, 0, nv * sizeof *w);
            w[i] = 1;
            return 1;
        }
    }
    memset(w, 0, nv * sizeof *w);
    for (size_t k = 0; k < c->nq; k++) {
        const uint32_t *q = c->quads + 4 * k;
        double wq[4];
        if (quad_weights(cv, q, x, tol, wq)) {
            memset(w, 0, nv * sizeof *w);
            for (int i = 0; i < 4; i++) w[q[i]] += wq[i];
            return 1;
        }
        for (int i = 0; i < 4; i++) w[q[i]] += wq[i];
    }
    for (size_t t = 0; t < c->nt; t++) {
        const uint32_t *f = c->tris + 3 * t;
        double wt[3];
        int r = cbi_mvc_triangle(cv + 3 * (size_t)f[0], cv + 3 * (size_t)f[1],
                                 cv + 3 * (size_t)f[2], x, tol, wt);
        if (r == 1) {
            memset(w, 0, nv * sizeof *w);
            for (int i = 0; i < 3; i++) w[f[i]] += wt[i];
            return 1;
        }
        if (r == 0)
            for (int i = 0; i < 3; i++) w[f[i]] += wt[i];
    }
    double sum = 0;
    for (size_t i = 0; i < nv; i++) sum += w[i];
    for (size_t i = 0; i < nv; i++) w[i] /= sum;
    restore_linear(cv, nv, x, scale, w);
    return 0;
}

/* ------------------------------------------------------------------------ */
/* Bind over all points                                                       */

cb_result cb_bind_qmvc(const cb_mesh *cage, const double *pts, size_t npts,
                       const cb_bind_options *opt, cb_weights *out, cb_error *err)
{
    if (out) memset(out, 0, sizeof *out);
    if (!cage || !out || (npts && !pts))
        return cbi_err(err, CB_ERR_INVALID, "bind: NULL argument");
    const cb_bind_options def = {.method = CB_METHOD_QMVC};
    if (!opt) opt = &def;
    if (!cage->nverts || !cage->ntris || !cage->verts || !cage->tris)
        return cbi_err(err, CB_ERR_INVALID, "bind: empty cage (%zu vertices, %zu triangles)",
                       cage->nverts, cage->ntris);
    if (!(opt->tol_rel >= 0 && opt->tol_rel < 1))
        return cbi_err(err, CB_ERR_INVALID,
                       "bind: tol_rel must be in (0, 1), or 0 for the default (got %g)",
                       opt->tol_rel);
    for (size_t i = 0; i < 3 * cage->ntris; i++)
        if (cage->tris[i] >= cage->nverts)
            return cbi_err(err, CB_ERR_RANGE, "bind: cage triangle %zu uses vertex %u of %zu",
                           i / 3, (unsigned)cage->tris[i], cage->nverts);
    for (size_t i = 0; i < 3 * cage->nverts; i++)
        if (!isfinite(cage->verts[i]))
            return cbi_err(err, CB_ERR_NONFINITE,
                           "bind: cage vertex %zu has a non-finite coordinate", i / 3);
    for (size_t i = 0; i < 3 * npts; i++)
        if (!isfinite(pts[i]))
            return cbi_err(err, CB_ERR_NONFINITE, "bind: point %zu has a non-finite coordinate",
                           i / 3);
    const double tol = (opt->tol_rel > 0 ? opt->tol_rel : DEFAULT_TOL_REL) *
                       cb_mesh_diagonal(cage);
    const size_t nv = cage->nverts, chunk = opt->chunk ? opt->chunk : DEFAULT_CHUNK;
    cb_result rc = cb_weights_alloc(out, CB_METHOD_QMVC, npts, nv, 0);
    if (rc != CB_OK)
        return cbi_err(err, rc, "bind: cannot allocate %zu x %zu weights", npts, nv);
    cbi_qmvc_cage c;
    if (cbi_qmvc_cage_init(&c, cage) != CB_OK) {
        cb_weights_free(out);
        return cbi_err(err, CB_ERR_NOMEM, "bind: out of memory");
    }
    for (size_t start = 0; start < npts; start += chunk) {
        size_t end = npts - start > chunk ? start + chunk : npts;
        for (size_t i = start; i < end; i++)
            cbi_qmvc_point(&c, pts + 3 * i, tol, out->w + i * nv);
        if (opt->progress && opt->progress(opt->progress_user, "qmvc", end, npts)) {
            rc = cbi_err(err, CB_ERR_CANCELED,
                         "bind: canceled by the progress callback after %zu of %zu points", end,
                         npts);
            break;
        }
    }
    cbi_qmvc_cage_free(&c);
    if (rc != CB_OK) cb_weights_free(out);
    return rc;
}
