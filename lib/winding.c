/* Inside/outside: generalized winding number and closest surface point.
 *
 * The winding number sums the signed solid angles of the triangles seen from
 * p (Van Oosterom and Strackee 1983, the atan2 form, accurate for small and
 * for nearly 2*pi angles); divided by 4*pi it is 1 inside a closed outward
 * cage and 0 outside (Jacobson, Kavan, Sorkine-Hornung 2013). A point in the
 * plane of a triangle but outside it gets 0 from that triangle, not 2*pi.
 *
 * Classification needs the closest-point search (O(F)) only for points that
 * some face's plane passes near: the distance to a face is at least the
 * distance to its plane, which costs a dot product next to the solid angle.
 */
#include "internal.h"

#include <math.h>
#include <string.h>

/* Signed solid angle of triangle abc at p; with N (its area vector, |N| in
 * N[3]) non-NULL, *h gets p's distance to its plane (from the nearest
 * vertex, error eps times that vertex's distance). */
static double solid_angle(const double *a, const double *b, const double *c,
                          const double p[3], const double *N, double *h)
{
    double e0[3], e1[3], e2[3];
    for (int k = 0; k < 3; k++) {
        e0[k] = a[k] - p[k];
        e1[k] = b[k] - p[k];
        e2[k] = c[k] - p[k];
    }
    double l0 = sqrt(e0[0] * e0[0] + e0[1] * e0[1] + e0[2] * e0[2]);
    double l1 = sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]);
    double l2 = sqrt(e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2]);
    if (N) {
        const double *en = l0 <= l1 ? (l0 <= l2 ? e0 : e2) : (l1 <= l2 ? e1 : e2);
        *h = fabs(N[0] * en[0] + N[1] * en[1] + N[2] * en[2]) / N[3];
    }
    double det = e0[0] * (e1[1] * e2[2] - e1[2] * e2[1]) -
                 e0[1] * (e1[0] * e2[2] - e1[2] * e2[0]) +
                 e0[2] * (e1[0] * e2[1] - e1[1] * e2[0]);
    double den = l0 * l1 * l2 +
                 (e0[0] * e1[0] + e0[1] * e1[1] + e0[2] * e1[2]) * l2 +
                 (e0[0] * e2[0] + e0[1] * e2[1] + e0[2] * e2[2]) * l1 +
                 (e1[0] * e2[0] + e1[1] * e2[1] + e1[2] * e2[2]) * l0;
    /* Coplanar: 0 outside the triangle; inside it (den < 0) p is on the
     * surface, where atan2(+-0, -x) would give +-2*pi by the sign of a zero;
     * 0 is the principal value there. */
    if (det == 0.0) return 0.0;
    return 2.0 * atan2(det, den);
}

double cb_winding_number(const cb_mesh *cage, const double p[3])
{
    double sum = 0.0;
    for (size_t t = 0; t < cage->ntris; t++) {
        const uint32_t *f = cage->tris + 3 * t;
        sum += solid_angle(cage->verts + 3 * (size_t)f[0], cage->verts + 3 * (size_t)f[1],
                           cage->verts + 3 * (size_t)f[2], p, NULL, NULL);
    }
    return sum / (4.0 * M_PI);
}

/* Closest point on triangle abc to p, as barycentric coordinates
 * (Ericson, Real-Time Collision Detection, 5.1.5). Returns squared distance. */
static double closest_on_triangle(const double p[3], const double *a, const double *b,
                                  const double *c, double bary[3])
{
#define DOT(u, v) ((u)[0] * (v)[0] + (u)[1] * (v)[1] + (u)[2] * (v)[2])
    double ab[3], ac[3], ap[3], bp[3], cp[3];
    for (int k = 0; k < 3; k++) {
        ab[k] = b[k] - a[k];
        ac[k] = c[k] - a[k];
        ap[k] = p[k] - a[k];
        bp[k] = p[k] - b[k];
        cp[k] = p[k] - c[k];
    }
    double d1 = DOT(ab, ap), d2 = DOT(ac, ap);
    double d3 = DOT(ab, bp), d4 = DOT(ac, bp);
    double d5 = DOT(ab, cp), d6 = DOT(ac, cp);
    double va = d3 * d6 - d5 * d4, vb = d5 * d2 - d1 * d6, vc = d1 * d4 - d3 * d2;
    double u, v, w;
    if (d1 <= 0 && d2 <= 0) {
        u = 1, v = 0, w = 0;
    } else if (d3 >= 0 && d4 <= d3) {
        u = 0, v = 1, w = 0;
    } else if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        v = d1 / (d1 - d3);
        u = 1 - v, w = 0;
    } else if (d6 >= 0 && d5 <= d6) {
        u = 0, v = 0, w = 1;
    } else if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        w = d2 / (d2 - d6);
        u = 1 - w, v = 0;
    } else if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        u = 0, v = 1 - w;
    } else {
        double den = va + vb + vc;
        if (!(den > 0)) { /* degenerate triangle: fall back to its first vertex */
            u = 1, v = 0, w = 0;
        } else {
            v = vb / den, w = vc / den;
            u = 1 - v - w;
        }
    }
    double d[3];
    for (int k = 0; k < 3; k++) d[k] = p[k] - (u * a[k] + v * b[k] + w * c[k]);
    bary[0] = u, bary[1] = v, bary[2] = w;
    return DOT(d, d);
#undef DOT
}

double cb_surface_closest(const double *verts, const uint32_t *tris, size_t nt,
                          const double p[3], size_t *tri, double bary[3])
{
    double best = INFINITY, bb[3] = {1, 0, 0};
    size_t bt = 0;
    for (size_t t = 0; t < nt; t++) {
        const uint32_t *f = tris + 3 * t;
        double b[3];
        double d2 = closest_on_triangle(p, verts + 3 * (size_t)f[0], verts + 3 * (size_t)f[1],
                                        verts + 3 * (size_t)f[2], b);
        if (d2 < best) {
            best = d2, bt = t;
            memcpy(bb, b, sizeof bb);
        }
    }
    if (tri) *tri = bt;
    if (bary) memcpy(bary, bb, sizeof bb);
    return sqrt(best);
}

cb_result cb_classify_points(const cb_mesh *cage, const double *pts, size_t n,
                             double tol_rel, uint8_t *cls, size_t counts[3],
                             cb_error *err)
{
    if (!cage || (n && !pts))
        return cb_fail(err, CB_ERR_INVALID, "", 0, -1, "classify: NULL argument");
    if (!cage->ntris || !cage->verts || !cage->tris)
        return cb_fail(err, CB_ERR_INVALID, "", 0, -1, "classify: the cage has no triangles");
    if (!(tol_rel >= 0) || !isfinite(tol_rel))
        return cb_fail(err, CB_ERR_INVALID, "", 0, -1,
                       "classify: tolerance must be finite and >= 0 (got %g)", tol_rel);
    for (size_t i = 0; i < 3 * cage->ntris; i++)
        if (cage->tris[i] >= cage->nverts)
            return cb_fail(err, CB_ERR_RANGE, "", 0, -1,
                           "classify: cage triangle %zu uses vertex %u of %zu", i / 3,
                           (unsigned)cage->tris[i], cage->nverts);
    for (size_t i = 0; i < 3 * n; i++)
        if (!isfinite(pts[i]))
            return cb_fail(err, CB_ERR_NONFINITE, "", 0, -1,
                           "classify: point %zu has a non-finite coordinate", i / 3);
    if (tol_rel == 0) tol_rel = 1e-10;
    double tol = tol_rel * cb_mesh_diagonal(cage);
    const size_t nt = cage->ntris;
    const double *V = cage->verts;
    /* Area vectors and their lengths; a zero-area face has no plane, so
     * with one every point is searched. */
    double *fn = cb_alloc_array(4 * nt, sizeof *fn);
    if (!fn) return cb_fail(err, CB_ERR_NOMEM, "", 0, -1, "classify: out of memory");
    int degenerate = 0;
    for (size_t t = 0; t < nt; t++) {
        const double *a = V + 3 * (size_t)cage->tris[3 * t], *b = V + 3 * (size_t)cage->tris[3 * t + 1],
                     *d = V + 3 * (size_t)cage->tris[3 * t + 2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, v[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
        double *N = fn + 4 * t;
        N[0] = u[1] * v[2] - u[2] * v[1];
        N[1] = u[2] * v[0] - u[0] * v[2];
        N[2] = u[0] * v[1] - u[1] * v[0];
        N[3] = sqrt(N[0] * N[0] + N[1] * N[1] + N[2] * N[2]);
        if (!(N[3] > 0)) degenerate = 1;
    }
    size_t c[3] = {0, 0, 0};
    for (size_t i = 0; i < n; i++) {
        const double *p = pts + 3 * i;
        double sum = 0.0, hmin = INFINITY;
        for (size_t t = 0; t < nt; t++) {
            const uint32_t *f = cage->tris + 3 * t;
            double h = INFINITY;
            sum += solid_angle(V + 3 * (size_t)f[0], V + 3 * (size_t)f[1], V + 3 * (size_t)f[2], p,
                               fn[4 * t + 3] > 0 ? fn + 4 * t : NULL, &h);
            if (h < hmin) hmin = h;
        }
        uint8_t k = sum / (4.0 * M_PI) > 0.5 ? CB_INSIDE : CB_OUTSIDE;
        /* 2 tol: a margin for the rounding of h, far below tol. */
        if ((degenerate || hmin <= 2.0 * tol) && cb_surface_closest(V, cage->tris, nt, p, NULL, NULL) <= tol)
            k = CB_ON;
        c[k]++;
        if (cls) cls[i] = k;
    }
    free(fn);
    if (counts) memcpy(counts, c, sizeof c);
    return CB_OK;
}
