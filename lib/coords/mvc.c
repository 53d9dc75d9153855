/* Mean value coordinates for closed triangle meshes (Ju, Schaefer, Warren,
 * "Mean value coordinates for closed triangular meshes", SIGGRAPH 2005).
 *
 * Vector form (their section 3.2): the integral of the outward unit normal
 * of the unit sphere over the projection of triangle t is
 *     m_t = 1/2 sum_edges theta_ab n_ab,   n_ab = unit(e_a x e_b),
 * with e_k = v_k - p and theta_ab = 2 asin(|u_a - u_b| / 2) (accurate for
 * small arcs, unlike acos of a dot product). The unnormalized weights of the
 * triangle's vertices are the coefficients of m_t in the basis e_0, e_1, e_2:
 *     w_k = (m_t . (e_{k+1} x e_{k+2})) / det[e_0, e_1, e_2]
 * (Cramer's rule; equal to JSW's w_i = mu_i / d_i). All three share one
 * denominator, det = N . e_0 with N the face's area vector, so its rounding
 * error cancels when the weights are normalized: near a face, where that
 * triangle dominates, the coordinates tend to its barycentric coordinates
 * without the loss that the per-vertex s_a of the trigonometric form incurs.
 * Cross products are taken against edge vectors (e_a x (v_b - v_a)) so that
 * they stay accurate when p is near an edge.
 *
 * Special cases, with the absolute tolerance tol:
 *   - p within tol of a vertex: delta at that vertex;
 *   - p within tol of a triangle (plane distance and edge distances): the
 *     triangle's own barycentric coordinates from projected sub-triangle
 *     areas (JSW's pi - h ~ 0 case);
 *   - p nearly in the plane of a triangle but outside it: the spherical
 *     triangle is a thin sliver, m_t is a difference of O(1) terms and det is
 *     small, so the triangle is redone in long double; once its solid angle
 *     is below 1e-10 of its squared perimeter it is dropped (JSW's |s| ~ 0
 *     case: its true contribution is of that order).
 *
 * Cost: the binding context (cbi_mvc_ctx) computes e, |e| and e/|e| once per
 * cage vertex and the arc length and cross product once per cage edge for
 * each point, so a triangle costs a few dot products on the common path.
 * The two tests above need only det, |N| and the least |e_k|; when either
 * fires, the triangle is redone from scratch by face_d / face_ld, so the
 * special cases are exactly those of the per-triangle formulation.
 */
#include "coords/coords_internal.h"
#include "core/internal.h"

#include <math.h>
#include <string.h>

enum { FACE_OK, FACE_ON, FACE_THIN, FACE_SKIP };

/* Plane distance relative to the nearest vertex's distance below which the
 * triangle is redone in extended precision, and solid angle over squared
 * perimeter below which it is treated as a sliver. */
#define THIN_REL 1e-3
#define SLIVER_RATIO 1e-10

/* One triangle's contribution. Written once for double and long double.
 * Returns FACE_ON with w = barycentric coordinates when p is on it. */
#define MVC_FACE(NAME, T, SQRT, ASIN, ATAN2, EXTENDED)                                       \
    static int NAME(const double *v0, const double *v1, const double *v2, const double p[3], \
                    double tol, double w[3])                                                 \
    {                                                                                        \
        const double *v[3] = {v0, v1, v2};                                                   \
        T e[3][3], g[3][3], X[3][3], N[3], d[3], u[3][3];                                    \
        for (int k = 0; k < 3; k++)                                                          \
            for (int c = 0; c < 3; c++) {                                                    \
                e[k][c] = (T)v[k][c] - (T)p[c];                                              \
                g[k][c] = (T)v[(k + 2) % 3][c] - (T)v[(k + 1) % 3][c];                       \
            }                                                                                \
        for (int k = 0; k < 3; k++)                                                          \
            d[k] = SQRT(e[k][0] * e[k][0] + e[k][1] * e[k][1] + e[k][2] * e[k][2]);          \
        for (int k = 0; k < 3; k++) {                                                        \
            /* e_{k+1} x e_{k+2} = e_{k+1} x g_k = e_{k+2} x g_k: the shorter e              \
             * keeps the rounding error at eps |e| |g| near a vertex. */                     \
            int s1 = d[(k + 1) % 3] <= d[(k + 2) % 3];                                       \
            const T *a = e[s1 ? (k + 1) % 3 : (k + 2) % 3], *b = g[k];                       \
            X[k][0] = a[1] * b[2] - a[2] * b[1];                                             \
            X[k][1] = a[2] * b[0] - a[0] * b[2];                                             \
            X[k][2] = a[0] * b[1] - a[1] * b[0];                                             \
        }                                                                                    \
        /* N = (v1 - v0) x (v2 - v0) = g2 x (-g1). */                                        \
        N[0] = g[1][1] * g[2][2] - g[1][2] * g[2][1];                                        \
        N[1] = g[1][2] * g[2][0] - g[1][0] * g[2][2];                                        \
        N[2] = g[1][0] * g[2][1] - g[1][1] * g[2][0];                                        \
        T n2 = N[0] * N[0] + N[1] * N[1] + N[2] * N[2];                                      \
        if (!(n2 > 0)) return FACE_SKIP; /* zero area: no contribution */                    \
        T nl = SQRT(n2);                                                                     \
        /* det = N . e_k for any k; the nearest vertex gives the least error. */             \
        int kn = d[0] <= d[1] ? (d[0] <= d[2] ? 0 : 2) : (d[1] <= d[2] ? 1 : 2);             \
        T det = N[0] * e[kn][0] + N[1] * e[kn][1] + N[2] * e[kn][2];                         \
        if ((det < 0 ? -det : det) <= (T)tol * nl) {                                         \
            /* Within tol of the plane: on the triangle if within tol of it. */              \
            T b[3];                                                                          \
            int in = 1;                                                                      \
            for (int k = 0; k < 3; k++) {                                                    \
                b[k] = (N[0] * X[k][0] + N[1] * X[k][1] + N[2] * X[k][2]) / n2;              \
                T gl = SQRT(g[k][0] * g[k][0] + g[k][1] * g[k][1] + g[k][2] * g[k][2]);      \
                if (b[k] * nl < -(T)tol * gl) in = 0;                                        \
            }                                                                                \
            if (in) {                                                                        \
                T s = b[0] + b[1] + b[2];                                                    \
                for (int k = 0; k < 3; k++) w[k] = (double)(b[k] / s);                       \
                return FACE_ON;                                                              \
            }                                                                                \
        }                                                                                    \
        if (det == 0) return FACE_SKIP; /* exactly coplanar, outside */                      \
        if (!(EXTENDED) && (det < 0 ? -det : det) < (T)THIN_REL * nl * d[kn])                \
            return FACE_THIN;                                                                \
        for (int k = 0; k < 3; k++)                                                          \
            for (int c = 0; c < 3; c++) u[k][c] = e[k][c] / d[k];                            \
        T m[3] = {0, 0, 0}, perim = 0;                                                       \
        for (int k = 0; k < 3; k++) {                                                        \
            const T *a = u[(k + 1) % 3], *b = u[(k + 2) % 3];                                \
            T q[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};                                \
            T half = SQRT(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]) / 2;                      \
            T theta = 2 * ASIN(half < 1 ? half : 1);                                         \
            perim += theta;                                                                  \
            T xl = SQRT(X[k][0] * X[k][0] + X[k][1] * X[k][1] + X[k][2] * X[k][2]);          \
            if (xl > 0)                                                                      \
                for (int c = 0; c < 3; c++) m[c] += theta * X[k][c] / xl;                    \
        }                                                                                    \
        if (EXTENDED) {                                                                      \
            /* Solid angle (Van Oosterom-Strackee) against the perimeter. */                 \
            T den = d[0] * d[1] * d[2];                                                      \
            for (int k = 0; k < 3; k++) {                                                    \
                const T *a = e[(k + 1) % 3], *b = e[(k + 2) % 3];                            \
                den += (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) * d[k];                     \
            }                                                                                \
            T om = 2 * ATAN2(det, den);                                                      \
            if ((om < 0 ? -om : om) < (T)SLIVER_RATIO * perim * perim) {                     \
                /* Sliver: Cramer's rule is noise here. Take the least-norm                  \
                 * coefficients of m's in-plane part in the in-plane parts of                \
                 * e_k: they keep sum w e = m (linear precision) up to O(h^2). */            \
                T gl = SQRT(g[0][0] * g[0][0] + g[0][1] * g[0][1] + g[0][2] * g[0][2]);      \
                T t1[3] = {g[0][0] / gl, g[0][1] / gl, g[0][2] / gl}, t2[3];                 \
                t2[0] = (N[1] * t1[2] - N[2] * t1[1]) / nl;                                  \
                t2[1] = (N[2] * t1[0] - N[0] * t1[2]) / nl;                                  \
                t2[2] = (N[0] * t1[1] - N[1] * t1[0]) / nl;                                  \
                T E[2][3], mm[2], G[3] = {0, 0, 0};                                          \
                for (int k = 0; k < 3; k++) {                                                \
                    E[0][k] = t1[0] * e[k][0] + t1[1] * e[k][1] + t1[2] * e[k][2];           \
                    E[1][k] = t2[0] * e[k][0] + t2[1] * e[k][1] + t2[2] * e[k][2];           \
                    G[0] += E[0][k] * E[0][k];                                               \
                    G[1] += E[0][k] * E[1][k];                                               \
                    G[2] += E[1][k] * E[1][k];                                               \
                }                                                                            \
                mm[0] = (t1[0] * m[0] + t1[1] * m[1] + t1[2] * m[2]) / 2;                    \
                mm[1] = (t2[0] * m[0] + t2[1] * m[1] + t2[2] * m[2]) / 2;                    \
                T gd = G[0] * G[2] - G[1] * G[1];                                            \
                if (!(gd > 0)) return FACE_SKIP;                                             \
                T y0 = (G[2] * mm[0] - G[1] * mm[1]) / gd;                                   \
                T y1 = (G[0] * mm[1] - G[1] * mm[0]) / gd;                                   \
                for (int k = 0; k < 3; k++) w[k] = (double)(E[0][k] * y0 + E[1][k] * y1);    \
                return FACE_OK;                                                              \
            }                                                                                \
        }                                                                                    \
        for (int k = 0; k < 3; k++)                                                          \
            w[k] = (double)((m[0] * X[k][0] + m[1] * X[k][1] + m[2] * X[k][2]) / (2 * det)); \
        return FACE_OK;                                                                      \
    }

MVC_FACE(face_d, double, sqrt, asin, atan2, 0)
MVC_FACE(face_ld, long double, sqrtl, asinl, atan2l, 1)

/* ------------------------------------------------------------------------ */
/* The common path, from per-vertex and per-edge terms                        */

enum { VS = 8, ES = 6 };

/* vs = e, |e|, e / |e| for the vertex v and the point p. */
static void vertex_terms(const double *v, const double p[3], double *vs)
{
    double e0 = v[0] - p[0], e1 = v[1] - p[1], e2 = v[2] - p[2];
    double d = sqrt(e0 * e0 + e1 * e1 + e2 * e2);
    double inv = 1.0 / d;
    vs[0] = e0, vs[1] = e1, vs[2] = e2, vs[3] = d;
    vs[4] = e0 * inv, vs[5] = e1 * inv, vs[6] = e2 * inv;
}

/* Edge from vertex a to vertex b (vertex terms sa, sb; g = v_b - v_a):
 * X = e_a x g = e_b x g = e_a x e_b, from the shorter e (error eps |e| |g|
 * near a vertex), and theta X / |X| with theta the arc between u_a and u_b. */
static void edge_terms(const double *sa, const double *sb, const double g[3], double *es)
{
    const double *a = sa[3] <= sb[3] ? sa : sb;
    double x0 = a[1] * g[2] - a[2] * g[1];
    double x1 = a[2] * g[0] - a[0] * g[2];
    double x2 = a[0] * g[1] - a[1] * g[0];
    double q0 = sa[4] - sb[4], q1 = sa[5] - sb[5], q2 = sa[6] - sb[6];
    double half = sqrt(q0 * q0 + q1 * q1 + q2 * q2) / 2;
    double theta = 2 * asin(half < 1 ? half : 1);
    double xl = sqrt(x0 * x0 + x1 * x1 + x2 * x2);
    double s = xl > 0 ? theta / xl : 0.0;
    es[0] = x0, es[1] = x1, es[2] = x2;
    es[3] = s * x0, es[4] = s * x1, es[5] = s * x2;
}

/* One triangle from its vertex terms s[k] and edge terms x[k] (edge k runs
 * v_{k+1} -> v_{k+2} when sg[k] = 1, the other way when -1). FACE_THIN when
 * p is within tol or THIN_REL of its plane: the caller redoes it. */
static int face_fast(const double *const s[3], const double *const x[3], const double sg[3],
                     const double N[3], double n2, double nl, double tol, double w[3])
{
    if (!(n2 > 0)) return FACE_SKIP;
    int kn = s[0][3] <= s[1][3] ? (s[0][3] <= s[2][3] ? 0 : 2) : (s[1][3] <= s[2][3] ? 1 : 2);
    double det = N[0] * s[kn][0] + N[1] * s[kn][1] + N[2] * s[kn][2];
    double ad = fabs(det);
    if (!(ad > tol * nl) || ad < THIN_REL * nl * s[kn][3]) return FACE_THIN;
    double m[3];
    for (int c = 0; c < 3; c++)
        m[c] = sg[0] * x[0][3 + c] + sg[1] * x[1][3 + c] + sg[2] * x[2][3 + c];
    double inv = 1.0 / (2 * det);
    for (int k = 0; k < 3; k++)
        w[k] = sg[k] * (m[0] * x[k][0] + m[1] * x[k][1] + m[2] * x[k][2]) * inv;
    return FACE_OK;
}

/* The slow path: the triangle again from its vertices, in double and, near
 * its plane, in long double. */
static int face_slow(const double *cverts, const uint32_t *f, const double p[3], double tol,
                     double w[3])
{
    const double *a = cverts + 3 * (size_t)f[0], *b = cverts + 3 * (size_t)f[1],
                 *c = cverts + 3 * (size_t)f[2];
    int r = face_d(a, b, c, p, tol, w);
    if (r == FACE_THIN) r = face_ld(a, b, c, p, tol, w);
    return r;
}

int cbi_mvc_triangle(const double *a, const double *b, const double *c, const double p[3],
                     double tol, double w[3])
{
    int r = face_d(a, b, c, p, tol, w);
    if (r == FACE_THIN) r = face_ld(a, b, c, p, tol, w);
    return r == FACE_ON ? 1 : r == FACE_OK ? 0 : -1;
}

/* Accumulates one triangle's result; returns 1 when p is on it (w is then
 * the surface interpolation). */
static int face_add(int r, const uint32_t *f, const double wt[3], size_t nv, double *w,
                    double *acc)
{
    if (r == FACE_ON) {
        memset(w, 0, nv * sizeof *w);
        for (int k = 0; k < 3; k++) w[f[k]] += wt[k];
        return 1;
    }
    if (r == FACE_OK)
        for (int k = 0; k < 3; k++) acc[f[k]] += wt[k];
    return 0;
}

static void normalize(size_t nv, const double *acc, double *w)
{
    double sum = 0.0;
    for (size_t i = 0; i < nv; i++) sum += acc[i];
    double inv = 1.0 / sum;
    for (size_t i = 0; i < nv; i++) w[i] = acc[i] * inv;
}

/* Vertex check: 1 (and a delta in w) when p is within tol of vertex i. */
static int on_vertex(size_t nv, size_t i, double d, double tol, double *w)
{
    if (!(d <= tol)) return 0;
    memset(w, 0, nv * sizeof *w);
    w[i] = 1.0;
    return 1;
}

int cb_mvc_point(const double *cverts, size_t nv, const uint32_t *tris, size_t nt,
                 const double p[3], double tol, double *w, double *unnorm, double *dist)
{
    if (!(tol >= 0)) tol = 0;
    for (size_t i = 0; i < nv; i++) {
        const double *v = cverts + 3 * i;
        double e0 = v[0] - p[0], e1 = v[1] - p[1], e2 = v[2] - p[2];
        double d = sqrt(e0 * e0 + e1 * e1 + e2 * e2);
        if (dist) dist[i] = d;
        if (on_vertex(nv, i, d, tol, w)) return 1;
    }
    /* No scratch here (this entry point allocates nothing): the vertex and
     * edge terms are computed per triangle. cbi_mvc_ctx shares them. */
    double *acc = unnorm ? unnorm : w;
    memset(acc, 0, nv * sizeof *acc);
    for (size_t t = 0; t < nt; t++) {
        const uint32_t *f = tris + 3 * t;
        const double *v[3] = {cverts + 3 * (size_t)f[0], cverts + 3 * (size_t)f[1],
                              cverts + 3 * (size_t)f[2]};
        double vs[3][VS], es[3][ES], g[3][3], N[3], wt[3];
        const double *s[3] = {vs[0], vs[1], vs[2]}, *x[3] = {es[0], es[1], es[2]};
        const double sg[3] = {1, 1, 1};
        for (int k = 0; k < 3; k++) {
            vertex_terms(v[k], p, vs[k]);
            for (int c = 0; c < 3; c++) g[k][c] = v[(k + 2) % 3][c] - v[(k + 1) % 3][c];
        }
        for (int k = 0; k < 3; k++) edge_terms(vs[(k + 1) % 3], vs[(k + 2) % 3], g[k], es[k]);
        N[0] = g[1][1] * g[2][2] - g[1][2] * g[2][1];
        N[1] = g[1][2] * g[2][0] - g[1][0] * g[2][2];
        N[2] = g[1][0] * g[2][1] - g[1][1] * g[2][0];
        double n2 = N[0] * N[0] + N[1] * N[1] + N[2] * N[2];
        int r = face_fast(s, x, sg, N, n2, sqrt(n2), tol, wt);
        if (r == FACE_THIN) r = face_slow(cverts, f, p, tol, wt);
        if (face_add(r, f, wt, nv, w, acc)) return 1;
    }
    normalize(nv, acc, w);
    return 0;
}

/* ------------------------------------------------------------------------ */
/* Binding context                                                            */

cb_result cbi_mvc_ctx_init(cbi_mvc_ctx *c, const double *verts, size_t nv, const uint32_t *tris,
                           size_t nt)
{
    memset(c, 0, sizeof *c);
    c->verts = verts, c->tris = tris, c->nv = nv, c->nt = nt;
    cb_result rc = cbi_edges_build(&c->topo, tris, nt, 0);
    if (rc != CB_OK) goto cleanup;
    rc = CB_ERR_NOMEM;
    c->face = cbi_alloc_array(5 * nt, sizeof *c->face);
    c->vs = cbi_alloc_array(VS * nv, sizeof *c->vs);
    c->es = cbi_alloc_array(ES * c->topo.ne, sizeof *c->es);
    if (!c->face || !c->vs || !c->es) goto cleanup;
    for (size_t t = 0; t < nt; t++) {
        const uint32_t *f = tris + 3 * t;
        const double *a = verts + 3 * (size_t)f[0], *b = verts + 3 * (size_t)f[1],
                     *d = verts + 3 * (size_t)f[2];
        /* As in face_d: N = g2 x (-g1), g_k = v_{k+2} - v_{k+1}. */
        double g1[3] = {a[0] - d[0], a[1] - d[1], a[2] - d[2]};
        double g2[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double *F = c->face + 5 * t;
        F[0] = g1[1] * g2[2] - g1[2] * g2[1];
        F[1] = g1[2] * g2[0] - g1[0] * g2[2];
        F[2] = g1[0] * g2[1] - g1[1] * g2[0];
        F[3] = F[0] * F[0] + F[1] * F[1] + F[2] * F[2];
        F[4] = sqrt(F[3]);
    }
    rc = CB_OK;
cleanup:
    if (rc != CB_OK) cbi_mvc_ctx_free(c);
    return rc;
}

void cbi_mvc_ctx_free(cbi_mvc_ctx *c)
{
    if (!c) return;
    cbi_edges_free(&c->topo);
    free(c->face);
    free(c->vs);
    free(c->es);
    memset(c, 0, sizeof *c);
}

int cbi_mvc_ctx_point(cbi_mvc_ctx *c, const double p[3], double tol, double *w, double *unnorm,
                      double *dist)
{
    const size_t nv = c->nv, nt = c->nt, ne = c->topo.ne;
    const double *cverts = c->verts;
    if (!(tol >= 0)) tol = 0;
    for (size_t i = 0; i < nv; i++) {
        double *vs = c->vs + VS * i;
        vertex_terms(cverts + 3 * i, p, vs);
        if (dist) dist[i] = vs[3];
        if (on_vertex(nv, i, vs[3], tol, w)) return 1;
    }
    for (size_t e = 0; e < ne; e++) {
        uint32_t ia = c->topo.edge[2 * e], ib = c->topo.edge[2 * e + 1];
        const double *a = cverts + 3 * (size_t)ia, *b = cverts + 3 * (size_t)ib;
        double g[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        edge_terms(c->vs + VS * ia, c->vs + VS * ib, g, c->es + ES * e);
    }
    double *acc = unnorm ? unnorm : w;
    memset(acc, 0, nv * sizeof *acc);
    for (size_t t = 0; t < nt; t++) {
        const uint32_t *f = c->tris + 3 * t, *fe = c->topo.fedge + 3 * t;
        const double *s[3] = {c->vs + VS * f[0], c->vs + VS * f[1], c->vs + VS * f[2]};
        const double *x[3] = {c->es + ES * (fe[0] >> 1), c->es + ES * (fe[1] >> 1),
                              c->es + ES * (fe[2] >> 1)};
        const double sg[3] = {fe[0] & 1 ? -1.0 : 1.0, fe[1] & 1 ? -1.0 : 1.0,
                              fe[2] & 1 ? -1.0 : 1.0};
        const double *F = c->face + 5 * t;
        double wt[3];
        int r = face_fast(s, x, sg, F, F[3], F[4], tol, wt);
        if (r == FACE_THIN) r = face_slow(cverts, f, p, tol, wt);
        if (face_add(r, f, wt, nv, w, acc)) return 1;
    }
    normalize(nv, acc, w);
    return 0;
}
