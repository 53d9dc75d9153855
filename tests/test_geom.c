/* Shared geometry: edge topology, closest point on a triangle, face frames,
 * the 4x4 solver. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/internal.h"
#include "fixtures.h"
#include "geom/geom.h"
#include "geom/predicates.h"

/* Two triangles sharing the edge 0-2: five edges, the shared one listing
 * both triangles with the vertex opposite it in each. */
static void edges_of_a_fan_list_each_edge_with_its_triangles(void **state)
{
    const uint32_t tris[] = {0, 1, 2, 0, 2, 3};
    cbi_edges e;
    assert_int_equal(cbi_edges_build(&e, tris, 2, 0), CB_OK);
    const uint32_t ends[] = {0, 1, 0, 2, 0, 3, 1, 2, 2, 3};
    assert_int_equal(e.ne, 5);
    assert_int_equal(e.nuse, 6);
    assert_memory_equal(e.edge, ends, sizeof ends);
    assert_int_equal(cbi_edge_nuses(&e, 1), 2);
    for (size_t i = 0; i < e.ne; i++)
        if (i != 1) assert_int_equal(cbi_edge_nuses(&e, i), 1);
    /* Edge 0-2 is opposite v_1 = 1 in the first triangle, run 2 -> 0
     * (flipped), and opposite v_2 = 3 in the second, run 0 -> 2. */
    const uint32_t *u = e.use + e.start[1];
    assert_int_equal(u[0], 1);
    assert_int_equal(u[1], 5);
    assert_int_equal(tris[u[0]], 1);
    assert_int_equal(tris[u[1]], 3);
    assert_int_equal(e.fedge[1], 2 * 1 + 1);
    assert_int_equal(e.fedge[5], 2 * 1 + 0);
    cbi_edges_free(&e);
    cbi_edges_free(&e); /* idempotent */
}

static void edges_can_leave_out_triangles_with_a_repeated_index(void **state)
{
    const uint32_t tris[] = {0, 1, 2, 1, 1, 3};
    cbi_edges e;
    assert_int_equal(cbi_edges_build(&e, tris, 2, 1), CB_OK);
    assert_int_equal(e.ne, 3);
    assert_int_equal(e.nuse, 3);
    for (int k = 3; k < 6; k++) assert_int_equal(e.fedge[k], UINT32_MAX);
    cbi_edges_free(&e);
    /* Kept, the degenerate triangle brings the loop 1-1 and uses 1-3 twice. */
    assert_int_equal(cbi_edges_build(&e, tris, 2, 0), CB_OK);
    const uint32_t ends[] = {0, 1, 0, 2, 1, 1, 1, 2, 1, 3};
    assert_int_equal(e.ne, 5);
    assert_memory_equal(e.edge, ends, sizeof ends);
    assert_int_equal(cbi_edge_nuses(&e, 4), 2);
    cbi_edges_free(&e);
}

static void edges_of_an_empty_list_are_empty(void **state)
{
    cbi_edges e;
    assert_int_equal(cbi_edges_build(&e, NULL, 0, 0), CB_OK);
    assert_int_equal(e.ne, 0);
    assert_int_equal(e.start[0], 0);
    cbi_edges_free(&e);
}

static void check_closest(const double p[3], const double want[3], double want_d2)
{
    static const double a[3] = {0, 0, 0}, b[3] = {1, 0, 0}, c[3] = {0, 1, 0};
    double bary[3];
    double d2 = cbi_triangle_closest(p, a, b, c, bary);
    for (int k = 0; k < 3; k++) assert_true(fabs(bary[k] - want[k]) <= 1e-15);
    assert_true(fabs(d2 - want_d2) <= 1e-15);
}

/* One point in each of the seven regions of the unit right triangle. */
static void triangle_closest_reaches_every_vertex_edge_and_the_face(void **state)
{
    check_closest((double[]){0.25, 0.25, 1}, (double[]){0.5, 0.25, 0.25}, 1.0);
    check_closest((double[]){-1, -1, 0}, (double[]){1, 0, 0}, 2.0);
    check_closest((double[]){2, -1, 0}, (double[]){0, 1, 0}, 2.0);
    check_closest((double[]){-0.1, 2, 0}, (double[]){0, 0, 1}, 1.01);
    check_closest((double[]){0.5, -1, 0}, (double[]){0.5, 0.5, 0}, 1.0);
    check_closest((double[]){-1, 0.25, 0}, (double[]){0.75, 0, 0.25}, 1.0);
    check_closest((double[]){1, 1, 0}, (double[]){0, 0.5, 0.5}, 0.5);
    /* A degenerate triangle answers a point of it, not NaN. */
    static const double z[3] = {0, 0, 0};
    double bary[3];
    double d2 = cbi_triangle_closest((double[]){0, 0, 1}, z, z, z, bary);
    assert_true(d2 == 1.0 && bary[0] + bary[1] + bary[2] == 1.0);
}

/* p = sum alpha_k v_k + beta n, alpha summing to one; beta is the signed
 * distance to the face's plane. */
static void face_frame_reproduces_the_point(void **state)
{
    cb_mesh m;
    assert_int_equal(fx_icosphere(&m, 1, 1.0), CB_OK);
    double *n = malloc(3 * m.ntris * sizeof *n);
    assert_non_null(n);
    cb_face_normals(m.verts, m.tris, m.ntris, n);
    fx_rng g;
    fx_rng_seed(&g, 5);
    double worst = 0;
    for (size_t t = 0; t < m.ntris; t++) {
        double p[3], alpha[3], beta, q[3];
        for (int k = 0; k < 3; k++) p[k] = 4 * fx_uniform(&g) - 2;
        const uint32_t *f = m.tris + 3 * t;
        cbi_face_frame(m.verts, f, n + 3 * t, p, alpha, &beta);
        for (int k = 0; k < 3; k++)
            q[k] = alpha[0] * m.verts[3 * f[0] + k] + alpha[1] * m.verts[3 * f[1] + k] +
                   alpha[2] * m.verts[3 * f[2] + k] + beta * n[3 * t + k];
        for (int k = 0; k < 3; k++) worst = fmax(worst, fabs(q[k] - p[k]));
        worst = fmax(worst, fabs(alpha[0] + alpha[1] + alpha[2] - 1));
    }
    assert_true(worst <= 1e-13);
    free(n);
    cb_mesh_free(&m);
}

static void solve4_solves_with_pivoting_and_refuses_small_pivots(void **state)
{
    /* The first column's largest entry is in the last row. */
    double G[4][4] = {{0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}, {2, 0, 0, 0}};
    double b[4] = {1, 2, 3, 4}, x[4];
    assert_int_equal(cbi_solve4(G, b, 0, x), 1);
    const double want[4] = {2, 1, 2, 3};
    assert_memory_equal(x, want, sizeof want);
    double S[4][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 0x1p-40, 0}, {0, 0, 0, 1}};
    double c[4] = {1, 1, 1, 1};
    double S2[4][4], c2[4];
    memcpy(S2, S, sizeof S);
    memcpy(c2, c, sizeof c);
    assert_int_equal(cbi_solve4(S, c, 1e-9, x), 0);
    assert_int_equal(cbi_solve4(S2, c2, 0, x), 1);
    assert_true(x[2] == 0x1p40);
}

static void axis_lines_cross_a_closed_cage_an_even_number_of_times_through_edges_and_corners(
    void **state)
{
    /* The triangulated cube [-1, 1]^3 and an icosphere: lines along each
     * axis through face interiors, through the faces' diagonals, through
     * edges and corners. Every line crosses an even number of times with
     * orientations that cancel, and a line through the inside of the
     * projection exactly twice: the perturbed line never counts a shared
     * edge twice or not at all. */
    (void)state;
    for (int m = 0; m < 2; m++) {
        cb_mesh cage = {0};
        assert_int_equal(m ? fx_icosphere(&cage, 1, 1.0) : fx_cube(&cage, -1, 1), CB_OK);
        for (int a = 0; a < 3; a++)
            for (int i = -4; i <= 4; i++)
                for (int j = -4; j <= 4; j++) {
                    double p[3] = {0, 0, 0};
                    p[(a + 1) % 3] = 0.25 * i;
                    p[(a + 2) % 3] = 0.25 * j;
                    int count = 0, sum = 0;
                    for (size_t t = 0; t < cage.ntris; t++) {
                        const uint32_t *f = cage.tris + 3 * t;
                        double b[3];
                        int s = cbi_axis_line_crosses(a, p, cage.verts + 3 * (size_t)f[0],
                                                      cage.verts + 3 * (size_t)f[1],
                                                      cage.verts + 3 * (size_t)f[2], b);
                        if (!s) continue;
                        count++, sum += s;
                        assert_true(b[0] >= 0 && b[1] >= 0 && b[2] >= 0);
                        assert_true(fabs(b[0] + b[1] + b[2] - 1) < 1e-12);
                    }
                    assert_int_equal(sum, 0);
                    if (m == 0 && abs(i) < 4 && abs(j) < 4) assert_int_equal(count, 2);
                    if (m == 0 && (abs(i) > 4 || abs(j) > 4)) assert_int_equal(count, 0);
                    assert_true(count == 0 || count == 2);
                }
        cb_mesh_free(&cage);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(edges_of_a_fan_list_each_edge_with_its_triangles),
        cmocka_unit_test(edges_can_leave_out_triangles_with_a_repeated_index),
        cmocka_unit_test(edges_of_an_empty_list_are_empty),
        cmocka_unit_test(triangle_closest_reaches_every_vertex_edge_and_the_face),
        cmocka_unit_test(face_frame_reproduces_the_point),
        cmocka_unit_test(solve4_solves_with_pivoting_and_refuses_small_pivots),
        cmocka_unit_test(
            axis_lines_cross_a_closed_cage_an_even_number_of_times_through_edges_and_corners),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
