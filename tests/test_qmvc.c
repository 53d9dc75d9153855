/* Quad mean value coordinates (CPU reference), against an independent
 * evaluation of the quad-MVC integral and the properties of Thiery, Memari,
 * Boubekeur 2018. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "coords/coords_internal.h"
#include "fixtures.h"
#include "qmvc_tess.h"

/* A box of quads [0,sx]x[0,sy]x[0,sz], outward, with its corners moved by
 * bend (x, y, z per corner, may be NULL) and each quad listed from corner
 * start[f] (may be NULL). */
static void quad_box(cb_mesh *m, const double *bend, const int *start)
{
    static const double box[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                     {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
    static const int quads[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                                    {2, 3, 7, 6}, {0, 4, 7, 3}, {1, 2, 6, 5}};
    char text[2048];
    size_t n = 0;
    for (int i = 0; i < 8; i++)
        n += (size_t)snprintf(text + n, sizeof text - n, "v %.17g %.17g %.17g\n",
                              box[i][0] + (bend ? bend[3 * i] : 0),
                              box[i][1] + (bend ? bend[3 * i + 1] : 0),
                              box[i][2] + (bend ? bend[3 * i + 2] : 0));
    for (int f = 0; f < 6; f++) {
        int s = start ? start[f] : 0;
        n += (size_t)snprintf(text + n, sizeof text - n, "f %d %d %d %d\n", quads[f][s % 4] + 1,
                              quads[f][(s + 1) % 4] + 1, quads[f][(s + 2) % 4] + 1,
                              quads[f][(s + 3) % 4] + 1);
    }
    cb_error err;
    if (cb_mesh_read_memory(text, n, CB_FMT_OBJ, "box.obj", NULL, m, &err) != CB_OK)
        fail_msg("%s", err.message);
    cb_cage_report rep;
    if (cb_cage_check(m, NULL, &rep, &err) != CB_OK) fail_msg("%s", err.message);
}

/* A bent box: every corner moved by up to 0.15, so no quad is planar. */
static const double bent[24] = {0.05,  -0.1, 0.02,  0.1,   0.05,  -0.08, -0.04, 0.12,
                                0.1,   0.03, -0.05, -0.12, -0.07, 0.02,  0.15,  0.04,
                                -0.09, 0.06, 0.11,  0.08,  -0.03, -0.06, -0.02, 0.13};

static void qmvc(const cb_mesh *m, const double *p, size_t n, cb_weights *w)
{
    cb_error err = {0};
    if (cb_bind_qmvc(m, p, n, NULL, w, &err) != CB_OK) fail_msg("bind: %s", err.message);
    assert_int_equal(w->ncols, m->nverts);
}

/* max |sum w - 1| and max |sum w v - p| / diag over the rows. */
static void affine_errors(const cb_mesh *m, const double *p, const cb_weights *w, double *pou,
                          double *lin)
{
    double diag = cb_mesh_diagonal(m);
    *pou = *lin = 0;
    for (size_t i = 0; i < w->npoints; i++) {
        const double *row = w->w + i * w->ncols;
        double s = 0, q[3] = {0, 0, 0};
        for (size_t j = 0; j < w->ncols; j++) {
            assert_true(isfinite(row[j]));
            s += row[j];
            for (int c = 0; c < 3; c++) q[c] += row[j] * m->verts[3 * j + c];
        }
        *pou = fmax(*pou, fabs(s - 1));
        for (int c = 0; c < 3; c++) *lin = fmax(*lin, fabs(q[c] - p[3 * i + c]) / diag);
    }
}

static double *random_points(size_t n, double lo, double hi, unsigned long long seed)
{
    fx_rng r;
    fx_rng_seed(&r, seed);
    double *p = malloc(3 * n * sizeof *p);
    assert_non_null(p);
    for (size_t i = 0; i < 3 * n; i++) p[i] = lo + (hi - lo) * fx_uniform(&r);
    return p;
}

/* A point of the bent box at distance about h * diag from its surface:
 * inside, along the inward normal of a random spot of a random face. */
static void near_surface(const cb_mesh *m, fx_rng *r, double h, double x[3])
{
    size_t f = (size_t)(fx_uniform(r) * 6) % 6;
    const uint32_t *c;
    cb_mesh_face(m, f, &c, NULL);
    double u = 0.1 + 0.8 * fx_uniform(r), v = 0.1 + 0.8 * fx_uniform(r), q[3], n[3];
    const double *P[4];
    for (int k = 0; k < 4; k++) P[k] = m->verts + 3 * (size_t)c[k];
    double qu[3], qv[3];
    for (int i = 0; i < 3; i++) {
        q[i] = (1 - u) * (1 - v) * P[0][i] + u * (1 - v) * P[1][i] + u * v * P[2][i] +
               (1 - u) * v * P[3][i];
        qu[i] = (1 - v) * (P[1][i] - P[0][i]) + v * (P[2][i] - P[3][i]);
        qv[i] = (1 - u) * (P[3][i] - P[0][i]) + u * (P[2][i] - P[1][i]);
    }
    n[0] = qu[1] * qv[2] - qu[2] * qv[1];
    n[1] = qu[2] * qv[0] - qu[0] * qv[2];
    n[2] = qu[0] * qv[1] - qu[1] * qv[0];
    double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]), d = h * cb_mesh_diagonal(m);
    for (int i = 0; i < 3; i++) x[i] = q[i] - d * n[i] / l;
}

static void weights_are_the_quad_mvc_integral(void **state)
{
    (void)state;
    cb_mesh m;
    quad_box(&m, bent, NULL);
    fx_rng r;
    fx_rng_seed(&r, 16);
    /* Random interior points >= 1% of the diagonal from the surface, then
     * closer in (reported, not held to 1e-7). */
    const double hs[6] = {0.2, 0.05, 0.02, 0.01, 1e-3, 1e-4};
    double w[8], t[8], spread;
    for (int hi = 0; hi < 6; hi++) {
        double worst = 0, worst_spread = 0;
        for (int rep = 0; rep < (hs[hi] >= 0.01 ? 4 : 2); rep++) {
            double x[3];
            near_surface(&m, &r, hs[hi], x);
            cb_weights W;
            qmvc(&m, x, 1, &W);
            memcpy(w, W.w, sizeof w);
            cb_weights_free(&W);
            assert_int_equal(fx_qmvc_tessellated(&m, x, t, &spread), CB_OK);
            for (int i = 0; i < 8; i++) worst = fmax(worst, fabs(w[i] - t[i]));
            worst_spread = fmax(worst_spread, spread);
        }
        print_message("qmvc vs tessellated integral at %g diag: max |dw| %.3g (estimate's own "
                      "error %.3g)\n",
                      hs[hi], worst, worst_spread);
        if (hs[hi] >= 0.01) assert_true(worst <= 1e-7);
    }
    cb_mesh_free(&m);
}

static void partition_of_unity_and_linear_precision_inside_and_outside(void **state)
{
    (void)state;
    for (int b = 0; b < 2; b++) {
        cb_mesh m;
        quad_box(&m, b ? bent : NULL, NULL);
        const size_t n = 300;
        double *p = random_points(n, -0.6, 1.6, 7 + b);
        cb_weights w;
        qmvc(&m, p, n, &w);
        double pou, lin;
        affine_errors(&m, p, &w, &pou, &lin);
        assert_true(pou <= 1e-10);
        assert_true(lin <= 1e-10);
        cb_weights_free(&w);
        free(p);
        cb_mesh_free(&m);
    }
}

static void points_on_a_planar_quad_get_its_bilinear_interpolation(void **state)
{
    (void)state;
    /* A box with one sheared (still planar, not a parallelogram) face: z = 0
     * with corners (0,0) (1.3,0) (1,1) (0,1); the face lists 0 3 2 1. */
    double shear[24] = {0};
    shear[3] = 0.3;
    cb_mesh m;
    quad_box(&m, shear, NULL);
    const double *P[4] = {m.verts + 0, m.verts + 3, m.verts + 6, m.verts + 9};
    fx_rng r;
    fx_rng_seed(&r, 3);
    for (int i = 0; i < 50; i++) {
        double u = fx_uniform(&r), v = fx_uniform(&r), x[3];
        for (int c = 0; c < 3; c++)
            x[c] = (1 - u) * (1 - v) * P[0][c] + u * (1 - v) * P[1][c] + u * v * P[2][c] +
                   (1 - u) * v * P[3][c];
        const double B[4] = {(1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v};
        /* On the face, then 1e-8 and 1e-5 of the diagonal inside: the
         * weights tend to the bilinear ones. */
        const double off[3] = {0, 1e-8, 1e-5}, tolw[3] = {1e-12, 1e-6, 1e-3};
        for (int o = 0; o < 3; o++) {
            double y[3] = {x[0], x[1], x[2] + off[o] * cb_mesh_diagonal(&m)};
            cb_weights w;
            qmvc(&m, y, 1, &w);
            for (int k = 0; k < 4; k++) assert_true(fabs(w.w[k] - B[k]) <= tolw[o]);
            for (int k = 4; k < 8; k++) assert_true(fabs(w.w[k]) <= tolw[o]);
            cb_weights_free(&w);
        }
    }
    cb_mesh_free(&m);
}

static void near_a_quad_its_plane_and_its_edges_the_weights_stay_finite(void **state)
{
    (void)state;
    cb_mesh m;
    quad_box(&m, bent, NULL);
    double diag = cb_mesh_diagonal(&m);
    /* Towards the middle of face 1's edge 4-5, towards corner 6, and in the
     * plane of the bottom face beyond its edge (outside the cage), from 1e-2
     * down to 1e-14 of the diagonal, from both sides. */
    const double *v = m.verts;
    double targets[3][3], dirs[3][3] = {{0, -1, 1}, {1, 1, 1}, {-1, 0, 0}};
    for (int c = 0; c < 3; c++) {
        targets[0][c] = (v[12 + c] + v[15 + c]) / 2;
        targets[1][c] = v[18 + c];
        targets[2][c] = (v[0 + c] + v[9 + c]) / 2;
    }
    for (int t = 0; t < 3; t++)
        for (int e = 2; e <= 14; e++)
            for (int s = -1; s <= 1; s += 2) {
                double h = pow(10, -e) * diag * s, x[3];
                for (int c = 0; c < 3; c++) x[c] = targets[t][c] + h * dirs[t][c];
                cb_weights w;
                qmvc(&m, x, 1, &w);
                double pou, lin;
                affine_errors(&m, x, &w, &pou, &lin);
                assert_true(pou <= 1e-10);
                assert_true(lin <= 1e-9);
                cb_weights_free(&w);
            }
    cb_mesh_free(&m);
}

static void random_points_anywhere_give_finite_affine_weights(void **state)
{
    (void)state;
    cb_mesh m;
    quad_box(&m, bent, NULL);
    fx_rng r;
    fx_rng_seed(&r, 99);
    const size_t n = 400;
    double *p = malloc(3 * n * sizeof *p);
    assert_non_null(p);
    for (size_t i = 0; i < n; i++) {
        /* Half uniform in a box around the cage, half snapped to within
         * 10^-k of a random cage vertex, edge midpoint or face centre. */
        double *x = p + 3 * i;
        if (i % 2 == 0) {
            for (int c = 0; c < 3; c++) x[c] = -0.5 + 2 * fx_uniform(&r);
            continue;
        }
        size_t a = (size_t)(fx_uniform(&r) * 8) % 8, b = (size_t)(fx_uniform(&r) * 8) % 8;
        double t = i % 4 == 1 ? 0 : 0.5, k = pow(10, -(double)(2 + (i % 13)));
        for (int c = 0; c < 3; c++)
            x[c] = (1 - t) * m.verts[3 * a + c] + t * m.verts[3 * b + c] +
                   k * (2 * fx_uniform(&r) - 1);
    }
    cb_weights w;
    qmvc(&m, p, n, &w);
    double pou, lin;
    affine_errors(&m, p, &w, &pou, &lin);
    assert_true(pou <= 1e-10);
    assert_true(lin <= 1e-9);
    cb_weights_free(&w);
    free(p);
    cb_mesh_free(&m);
}

static void a_cage_of_triangles_gets_exactly_mvc(void **state)
{
    (void)state;
    cb_mesh m;
    for (int f = 0; f < 2; f++) {
        assert_int_equal(f ? fx_icosphere(&m, 1, 1.0) : fx_tetra(&m), CB_OK);
        const size_t n = 200;
        double *p = random_points(n, -1.2, 1.2, 5);
        cb_weights q, w;
        qmvc(&m, p, n, &q);
        cb_bind_options o = {.method = CB_METHOD_MVC};
        cb_error err;
        assert_int_equal(cb_bind_cpu(&m, p, n, &o, &w, &err), CB_OK);
        assert_memory_equal(q.w, w.w, n * m.nverts * sizeof *q.w);
        cb_weights_free(&q);
        cb_weights_free(&w);
        free(p);
        cb_mesh_free(&m);
    }
}

static void the_weights_do_not_depend_on_which_corner_a_quad_starts_at(void **state)
{
    (void)state;
    /* Unlike a triangulation's: MVC of the same cage changes with the split. */
    const int starts[6] = {1, 2, 3, 1, 2, 3};
    cb_mesh a, b;
    quad_box(&a, bent, NULL);
    quad_box(&b, bent, starts);
    const size_t n = 60;
    double *p = random_points(n, 0.05, 0.95, 11);
    cb_weights wa, wb, ma, mb;
    qmvc(&a, p, n, &wa);
    qmvc(&b, p, n, &wb);
    double d = 0;
    for (size_t i = 0; i < n * 8; i++) d = fmax(d, fabs(wa.w[i] - wb.w[i]));
    assert_true(d <= 1e-9);
    /* The same cages as triangles only (the faces dropped): MVC sees two
     * different triangulations wherever the shorter diagonal differs; here
     * the rule picks the same one, so to see the dependence, fan both. */
    cb_mesh ta = {0}, tb = {0};
    assert_int_equal(cb_mesh_alloc(&ta, 8, 12), CB_OK);
    assert_int_equal(cb_mesh_alloc(&tb, 8, 12), CB_OK);
    memcpy(ta.verts, a.verts, 24 * sizeof *ta.verts);
    memcpy(tb.verts, a.verts, 24 * sizeof *tb.verts);
    for (size_t f = 0; f < 6; f++) {
        const uint32_t *ca, *cb;
        cb_mesh_face(&a, f, &ca, NULL);
        cb_mesh_face(&b, f, &cb, NULL);
        const uint32_t fa[6] = {ca[0], ca[1], ca[2], ca[0], ca[2], ca[3]};
        const uint32_t fb[6] = {cb[0], cb[1], cb[2], cb[0], cb[2], cb[3]};
        memcpy(ta.tris + 6 * f, fa, sizeof fa);
        memcpy(tb.tris + 6 * f, fb, sizeof fb);
    }
    cb_bind_options o = {.method = CB_METHOD_MVC};
    cb_error err;
    assert_int_equal(cb_bind_cpu(&ta, p, n, &o, &ma, &err), CB_OK);
    assert_int_equal(cb_bind_cpu(&tb, p, n, &o, &mb, &err), CB_OK);
    double dm = 0;
    for (size_t i = 0; i < n * 8; i++) dm = fmax(dm, fabs(ma.w[i] - mb.w[i]));
    assert_true(dm > 1e-4);
    cb_weights_free(&wa);
    cb_weights_free(&wb);
    cb_weights_free(&ma);
    cb_weights_free(&mb);
    cb_mesh_free(&ta);
    cb_mesh_free(&tb);
    free(p);
    cb_mesh_free(&a);
    cb_mesh_free(&b);
}

static void the_weights_are_invariant_under_similarity(void **state)
{
    (void)state;
    cb_mesh a, b;
    quad_box(&a, bent, NULL);
    quad_box(&b, bent, NULL);
    double R[9], t[3] = {3, -2, 7}, A[9];
    fx_rotation(0.3, -1.1, 0.7, R);
    for (int i = 0; i < 9; i++) A[i] = 2.5 * R[i];
    fx_apply_affine(A, t, a.verts, b.verts, 8);
    const size_t n = 40;
    double *p = random_points(n, -0.3, 1.3, 21), *q = malloc(3 * n * sizeof *q);
    assert_non_null(q);
    fx_apply_affine(A, t, p, q, n);
    cb_weights wa, wb;
    qmvc(&a, p, n, &wa);
    qmvc(&b, q, n, &wb);
    for (size_t i = 0; i < n * 8; i++) assert_true(fabs(wa.w[i] - wb.w[i]) <= 1e-9);
    cb_weights_free(&wa);
    cb_weights_free(&wb);
    free(p);
    free(q);
    cb_mesh_free(&a);
    cb_mesh_free(&b);
}

static void a_reversed_cage_gets_the_same_weights_after_its_orientation_fix(void **state)
{
    (void)state;
    /* The faces listed clockwise: the check flips the triangles, the quads
     * follow them. */
    cb_mesh a, b;
    quad_box(&a, bent, NULL);
    char text[2048];
    size_t n = 0;
    for (size_t i = 0; i < 8; i++)
        n += (size_t)snprintf(text + n, sizeof text - n, "v %.17g %.17g %.17g\n",
                              a.verts[3 * i], a.verts[3 * i + 1], a.verts[3 * i + 2]);
    for (size_t f = 0; f < 6; f++) {
        const uint32_t *c;
        cb_mesh_face(&a, f, &c, NULL);
        n += (size_t)snprintf(text + n, sizeof text - n, "f %u %u %u %u\n", c[3] + 1, c[2] + 1,
                              c[1] + 1, c[0] + 1);
    }
    cb_error err;
    assert_int_equal(cb_mesh_read_memory(text, n, CB_FMT_OBJ, "rev.obj", NULL, &b, &err),
                     CB_OK);
    cb_cage_report rep;
    assert_int_equal(cb_cage_check(&b, NULL, &rep, &err), CB_OK);
    assert_true(rep.flipped);
    double *p = random_points(30, 0.1, 0.9, 2);
    cb_weights wa, wb;
    qmvc(&a, p, 30, &wa);
    qmvc(&b, p, 30, &wb);
    for (size_t i = 0; i < 30 * 8; i++) assert_true(fabs(wa.w[i] - wb.w[i]) <= 1e-9);
    for (size_t i = 0; i < 30 * 8; i++) assert_true(wa.w[i] > 0);
    cb_weights_free(&wa);
    cb_weights_free(&wb);
    free(p);
    cb_mesh_free(&a);
    cb_mesh_free(&b);
}

static void bad_input_is_refused_with_a_message(void **state)
{
    (void)state;
    cb_mesh m;
    quad_box(&m, NULL, NULL);
    double p[3] = {0.5, NAN, 0.5};
    cb_weights w;
    cb_error err;
    assert_int_equal(cb_bind_qmvc(&m, p, 1, NULL, &w, &err), CB_ERR_NONFINITE);
    assert_non_null(strstr(err.message, "point 0"));
    assert_null(w.w);
    cb_bind_options o = {.tol_rel = 2};
    p[1] = 0.5;
    assert_int_equal(cb_bind_qmvc(&m, p, 1, &o, &w, &err), CB_ERR_INVALID);
    assert_non_null(strstr(err.message, "tol_rel"));
    cb_mesh_free(&m);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(weights_are_the_quad_mvc_integral),
        cmocka_unit_test(partition_of_unity_and_linear_precision_inside_and_outside),
        cmocka_unit_test(points_on_a_planar_quad_get_its_bilinear_interpolation),
        cmocka_unit_test(near_a_quad_its_plane_and_its_edges_the_weights_stay_finite),
        cmocka_unit_test(random_points_anywhere_give_finite_affine_weights),
        cmocka_unit_test(a_cage_of_triangles_gets_exactly_mvc),
        cmocka_unit_test(the_weights_do_not_depend_on_which_corner_a_quad_starts_at),
        cmocka_unit_test(the_weights_are_invariant_under_similarity),
        cmocka_unit_test(a_reversed_cage_gets_the_same_weights_after_its_orientation_fix),
        cmocka_unit_test(bad_input_is_refused_with_a_message),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
