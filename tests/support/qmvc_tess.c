/* An independent evaluation of quad mean value coordinates for tests and
 * benchmarks: the quad-MVC integral by tessellation, not by quadrature. */
#include "qmvc_tess.h"

#include <math.h>
#include <stdlib.h>

/* The independent evaluation: the bilinear patch tessellated into flat
 * triangles, each integrated in closed form by MVC's triangle integral with
 * the bilinear coordinates of its corners, on a quadtree graded towards the
 * point (a leaf no larger than half its distance), each leaf then cut into
 * 2^k x 2^k cells. The error goes as 4^-k; Romberg's table over k = 2..5
 * (assuming an expansion in h^2, h^4, h^6) removes it. */

typedef struct tess {
    const double *P[4];
    const double *x;
    double *acc; /* 4 unnormalized weights */
    int k;
    int on; /* x was on a sub-triangle */
} tess;

static void bil(const tess *t, double u, double v, double q[3])
{
    for (int c = 0; c < 3; c++)
        q[c] = (1 - u) * (1 - v) * t->P[0][c] + u * (1 - v) * t->P[1][c] + u * v * t->P[2][c] +
               (1 - u) * v * t->P[3][c];
}

static void tri_add(tess *t, const double uv[3][2])
{
    double V[9], w[3], un[3];
    for (int k = 0; k < 3; k++) bil(t, uv[k][0], uv[k][1], V + 3 * k);
    const uint32_t tri[3] = {0, 1, 2};
    if (cb_mvc_point(V, 3, tri, 1, t->x, 0, w, un, NULL)) {
        t->on = 1;
        return;
    }
    for (int k = 0; k < 3; k++) {
        double u = uv[k][0], v = uv[k][1];
        t->acc[0] += un[k] * (1 - u) * (1 - v);
        t->acc[1] += un[k] * u * (1 - v);
        t->acc[2] += un[k] * u * v;
        t->acc[3] += un[k] * (1 - u) * v;
    }
}

static void leaf(tess *t, double u0, double u1, double v0, double v1)
{
    int n = 1 << t->k;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            double a = u0 + (u1 - u0) * i / n, b = u0 + (u1 - u0) * (i + 1) / n;
            double c = v0 + (v1 - v0) * j / n, d = v0 + (v1 - v0) * (j + 1) / n;
            const double t1[3][2] = {{a, c}, {b, c}, {b, d}},
                         t2[3][2] = {{a, c}, {b, d}, {a, d}};
            tri_add(t, t1);
            tri_add(t, t2);
        }
}

static void graded(tess *t, double u0, double u1, double v0, double v1, int depth)
{
    double q[4][3], m[3], R = 0;
    bil(t, u0, v0, q[0]);
    bil(t, u1, v0, q[1]);
    bil(t, u1, v1, q[2]);
    bil(t, u0, v1, q[3]);
    bil(t, (u0 + u1) / 2, (v0 + v1) / 2, m);
    for (int k = 0; k < 4; k++) {
        double d = 0;
        for (int c = 0; c < 3; c++) d += (q[k][c] - m[c]) * (q[k][c] - m[c]);
        R = fmax(R, sqrt(d));
    }
    double dm = 0;
    for (int c = 0; c < 3; c++) dm += (m[c] - t->x[c]) * (m[c] - t->x[c]);
    if (depth < 30 && 2 * R > 0.5 * (sqrt(dm) - R)) {
        double um = (u0 + u1) / 2, vm = (v0 + v1) / 2;
        graded(t, u0, um, v0, vm, depth + 1);
        graded(t, um, u1, v0, vm, depth + 1);
        graded(t, um, u1, vm, v1, depth + 1);
        graded(t, u0, um, vm, v1, depth + 1);
        return;
    }
    leaf(t, u0, u1, v0, v1);
}

/* Normalized weights of x by the tessellations (every face of m a quad);
 * *spread gets the last Romberg correction, an error estimate. */
cb_result fx_qmvc_tessellated(const cb_mesh *m, const double x[3], double *w, double *spread)
{
    enum { K0 = 2, NK = 4 };
    const size_t nv = m->nverts;
    double *T[NK] = {NULL};
    cb_result rc = CB_OK;
    for (int l = 0; l < NK && rc == CB_OK; l++) {
        T[l] = calloc(nv, sizeof *T[l]);
        if (!T[l]) {
            rc = CB_ERR_NOMEM;
            break;
        }
        for (size_t f = 0; f < cb_mesh_face_count(m) && rc == CB_OK; f++) {
            const uint32_t *c;
            if (cb_mesh_face(m, f, &c, NULL) != 4) {
                rc = CB_ERR_UNSUPPORTED;
                break;
            }
            double acc[4] = {0, 0, 0, 0};
            tess t = {{NULL}, x, acc, K0 + l, 0};
            for (int k = 0; k < 4; k++) t.P[k] = m->verts + 3 * (size_t)c[k];
            graded(&t, 0, 1, 0, 1, 0);
            if (t.on) rc = CB_ERR_INVALID;
            for (int k = 0; k < 4; k++) T[l][c[k]] += acc[k];
        }
    }
    if (rc != CB_OK) {
        for (int l = 0; l < NK; l++) free(T[l]);
        return rc;
    }
    /* Romberg: column j removes h^(2j). */
    for (int j = 1; j < NK; j++) {
        double f = pow(4, j);
        for (int l = NK - 1; l >= j; l--)
            for (size_t i = 0; i < nv; i++) T[l][i] = (f * T[l][i] - T[l - 1][i]) / (f - 1);
    }
    double s = 0, s1 = 0;
    for (size_t i = 0; i < nv; i++) s += T[NK - 1][i], s1 += T[NK - 2][i];
    *spread = 0;
    for (size_t i = 0; i < nv; i++) {
        w[i] = T[NK - 1][i] / s;
        *spread = fmax(*spread, fabs(w[i] - T[NK - 2][i] / s1));
    }
    for (int l = 0; l < NK; l++) free(T[l]);
    return CB_OK;
}
