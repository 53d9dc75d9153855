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
 */
#include "internal.h"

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
#define MVC_FACE(NAME, T, SQRT, ASIN, ATAN2, EXTENDED)                                    \
    static int NAME(const double *v0, const double *v1, const double *v2, const double p[3], \
                    double tol, double w[3])                                             \
    {                                                                                    \
        const double *v[3] = {v0, v1, v2};                                               \
        T e[3][3], g[3][3], X[3][3], N[3], d[3], u[3][3];                                \
        for (int k = 0; k < 3; k++)                                                      \
            for (int c = 0; c < 3; c++) {                                                \
                e[k][c] = (T)v[k][c] - (T)p[c];                                          \
                g[k][c] = (T)v[(k + 2) % 3][c] - (T)v[(k + 1) % 3][c];                   \
            }                                                                            \
        for (int k = 0; k < 3; k++)                                                      \
            d[k] = SQRT(e[k][0] * e[k][0] + e[k][1] * e[k][1] + e[k][2] * e[k][2]);      \
        for (int k = 0; k < 3; k++) {                                                    \
            /* e_{k+1} x e_{k+2} = e_{k+1} x g_k = e_{k+2} x g_k: the shorter e   \
             * keeps the rounding error at eps |e| |g| near a vertex. */                \
            int s1 = d[(k + 1) % 3] <= d[(k + 2) % 3];                                   \
            const T *a = e[s1 ? (k + 1) % 3 : (k + 2) % 3], *b = g[k];                   \
            X[k][0] = a[1] * b[2] - a[2] * b[1];                                         \
            X[k][1] = a[2] * b[0] - a[0] * b[2];                                         \
            X[k][2] = a[0] * b[1] - a[1] * b[0];                                         \
        }                                                                                \
        /* N = (v1 - v0) x (v2 - v0) = g2 x (-g1). */                                   \
        N[0] = g[1][1] * g[2][2] - g[1][2] * g[2][1];                                    \
        N[1] = g[1][2] * g[2][0] - g[1][0] * g[2][2];                                    \
        N[2] = g[1][0] * g[2][1] - g[1][1] * g[2][0];                                    \
        T n2 = N[0] * N[0] + N[1] * N[1] + N[2] * N[2];                                  \
        if (!(n2 > 0)) return FACE_SKIP; /* zero area: no contribution */               \
        T nl = SQRT(n2);                                                                 \
        /* det = N . e_k for any k; the nearest vertex gives the least error. */        \
        int kn = d[0] <= d[1] ? (d[0] <= d[2] ? 0 : 2) : (d[1] <= d[2] ? 1 : 2);         \
        T det = N[0] * e[kn][0] + N[1] * e[kn][1] + N[2] * e[kn][2];                     \
        if ((det < 0 ? -det : det) <= (T)tol * nl) {                                     \
            /* Within tol of the plane: on the triangle if within tol of it. */          \
            T b[3];                                                                      \
            int in = 1;                                                                  \
            for (int k = 0; k < 3; k++) {                                                \
                b[k] = (N[0] * X[k][0] + N[1] * X[k][1] + N[2] * X[k][2]) / n2;          \
                T gl = SQRT(g[k][0] * g[k][0] + g[k][1] * g[k][1] + g[k][2] * g[k][2]);  \
                if (b[k] * nl < -(T)tol * gl) in = 0;                                    \
            }                                                                            \
            if (in) {                                                                    \
                T s = b[0] + b[1] + b[2];                                                \
                for (int k = 0; k < 3; k++) w[k] = (double)(b[k] / s);                   \
                return FACE_ON;                                                          \
            }                                                                            \
        }                                                                                \
        if (det == 0) return FACE_SKIP; /* exactly coplanar, outside */                  \
        if (!(EXTENDED) && (det < 0 ? -det : det) < (T)THIN_REL * nl * d[kn])           \
            return FACE_THIN;                                                            \
        for (int k = 0; k < 3; k++)                                                      \
            for (int c = 0; c < 3; c++) u[k][c] = e[k][c] / d[k];                        \
        T m[3] = {0, 0, 0}, perim = 0;                                                   \
        for (int k = 0; k < 3; k++) {                                                    \
            const T *a = u[(k + 1) % 3], *b = u[(k + 2) % 3];                            \
            T q[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};                            \
            T half = SQRT(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]) / 2;                  \
            T theta = 2 * ASIN(half < 1 ? half : 1);                                     \
            perim += theta;                                                              \
            T xl = SQRT(X[k][0] * X[k][0] + X[k][1] * X[k][1] + X[k][2] * X[k][2]);      \
            if (xl > 0)                                                                  \
                for (int c = 0; c < 3; c++) m[c] += theta * X[k][c] / xl;                \
        }                                                                                \
        if (EXTENDED) {                                                                  \
            /* Solid angle (Van Oosterom-Strackee) against the perimeter. */            \
            T den = d[0] * d[1] * d[2];                                                  \
            for (int k = 0; k < 3; k++) {                                                \
                const T *a = e[(k + 1) % 3], *b = e[(k + 2) % 3];                        \
                den += (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) * d[k];                 \
            }                                                                            \
            T om = 2 * ATAN2(det, den);                                                  \
            if ((om < 0 ? -om : om) < (T)SLIVER_RATIO * perim * perim) {                \
                /* Sliver: Cramer's rule is noise here. Take the least-norm      \
                 * coefficients of m's in-plane part in the in-plane parts of  \
                 * e_k: they keep sum w e = m (linear precision) up to O(h^2). */ \
                T gl = SQRT(g[0][0] * g[0][0] + g[0][1] * g[0][1] + g[0][2] * g[0][2]);  \
                T t1[3] = {g[0][0] / gl, g[0][1] / gl, g[0][2] / gl}, t2[3];             \
                t2[0] = (N[1] * t1[2] - N[2] * t1[1]) / nl;                              \
                t2[1] = (N[2] * t1[0] - N[0] * t1[2]) / nl;                              \
                t2[2] = (N[0] * t1[1] - N[1] * t1[0]) / nl;                              \
                T E[2][3], mm[2], G[3] = {0, 0, 0};                                      \
                for (int k = 0; k < 3; k++) {                                            \
                    E[0][k] = t1[0] * e[k][0] + t1[1] * e[k][1] + t1[2] * e[k][2];       \
                    E[1][k] = t2[0] * e[k][0] + t2[1] * e[k][1] + t2[2] * e[k][2];       \
                    G[0] += E[0][k] * E[0][k];                                           \
                    G[1] += E[0][k] * E[1][k];                                           \
                    G[2] += E[1][k] * E[1][k];                                           \
                }                                                                        \
                mm[0] = (t1[0] * m[0] + t1[1] * m[1] + t1[2] * m[2]) / 2;                \
                mm[1] = (t2[0] * m[0] + t2[1] * m[1] + t2[2] * m[2]) / 2;                \
                T gd = G[0] * G[2] - G[1] * G[1];                                        \
                if (!(gd > 0)) return FACE_SKIP;                                         \
                T y0 = (G[2] * mm[0] - G[1] * mm[1]) / gd;                               \
                T y1 = (G[0] * mm[1] - G[1] * mm[0]) / gd;                               \
                for (int k = 0; k < 3; k++) w[k] = (double)(E[0][k] * y0 + E[1][k] * y1); \
                return FACE_OK;                                                          \
            }                                                                            \
        }                                                                                \
        for (int k = 0; k < 3; k++)                                                      \
            w[k] = (double)((m[0] * X[k][0] + m[1] * X[k][1] + m[2] * X[k][2]) / (2 * det)); \
        return FACE_OK;                                                                  \
    }

MVC_FACE(face_d, double, sqrt, asin, atan2, 0)
MVC_FACE(face_ld, long double, sqrtl, asinl, atan2l, 1)

int cb_mvc_point(const double *cverts, size_t nv, const uint32_t *tris, size_t nt,
                 const double p[3], double tol, double *w, double *unnorm, double *dist)
{
    if (!(tol >= 0)) tol = 0;
    for (size_t i = 0; i < nv; i++) {
        const double *v = cverts + 3 * i;
        double e0 = v[0] - p[0], e1 = v[1] - p[1], e2 = v[2] - p[2];
        double d = sqrt(e0 * e0 + e1 * e1 + e2 * e2);
        if (dist) dist[i] = d;
        if (d <= tol) {
            memset(w, 0, nv * sizeof *w);
            w[i] = 1.0;
            return 1;
        }
    }
    double *acc = unnorm ? unnorm : w;
    memset(acc, 0, nv * sizeof *acc);
    for (size_t t = 0; t < nt; t++) {
        const uint32_t *f = tris + 3 * t;
        const double *a = cverts + 3 * (size_t)f[0], *b = cverts + 3 * (size_t)f[1],
                     *c = cverts + 3 * (size_t)f[2];
        double wt[3];
        int r = face_d(a, b, c, p, tol, wt);
        if (r == FACE_THIN) r = face_ld(a, b, c, p, tol, wt);
        if (r == FACE_ON) {
            memset(w, 0, nv * sizeof *w);
            for (int k = 0; k < 3; k++) w[f[k]] += wt[k];
            return 1;
        }
        if (r == FACE_OK)
            for (int k = 0; k < 3; k++) acc[f[k]] += wt[k];
    }
    double sum = 0.0;
    for (size_t i = 0; i < nv; i++) sum += acc[i];
    double inv = 1.0 / sum;
    for (size_t i = 0; i < nv; i++) w[i] = acc[i] * inv;
    return 0;
}
