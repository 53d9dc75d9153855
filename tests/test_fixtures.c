/* The fixtures themselves: every cage is closed, outward and of known volume. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>

#include "fixtures.h"

static double signed_volume(const cb_mesh *m)
{
    double v = 0;
    for (size_t t = 0; t < m->ntris; t++) {
        const double *a = m->verts + 3 * (size_t)m->tris[3 * t];
        const double *b = m->verts + 3 * (size_t)m->tris[3 * t + 1];
        const double *c = m->verts + 3 * (size_t)m->tris[3 * t + 2];
        v += a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
             a[2] * (b[0] * c[1] - b[1] * c[0]);
    }
    return v / 6.0;
}

/* Each directed edge appears once and its reverse once: closed and oriented. */
static void assert_closed_oriented(const cb_mesh *m)
{
    for (size_t t = 0; t < m->ntris; t++)
        for (int e = 0; e < 3; e++) {
            uint32_t a = m->tris[3 * t + e], b = m->tris[3 * t + (e + 1) % 3];
            int same = 0, rev = 0;
            for (size_t u = 0; u < m->ntris; u++)
                for (int g = 0; g < 3; g++) {
                    uint32_t c = m->tris[3 * u + g], d = m->tris[3 * u + (g + 1) % 3];
                    same += (c == a && d == b);
                    rev += (c == b && d == a);
                }
            assert_int_equal(same, 1);
            assert_int_equal(rev, 1);
        }
}

static void tetra_has_volume_one_sixth(void **state)
{
    cb_mesh m;
    assert_int_equal(fx_tetra(&m), CB_OK);
    assert_closed_oriented(&m);
    assert_true(fabs(signed_volume(&m) - 1.0 / 6.0) < 1e-15);
    cb_mesh_free(&m);
}

static void cube_and_voxel_shapes_are_closed_with_their_volume(void **state)
{
    cb_mesh m;
    assert_int_equal(fx_cube(&m, -1, 1), CB_OK);
    assert_int_equal(m.nverts, 8);
    assert_int_equal(m.ntris, 12);
    assert_closed_oriented(&m);
    assert_true(fabs(signed_volume(&m) - 8.0) < 1e-12);
    cb_mesh_free(&m);
    assert_int_equal(fx_lshape(&m), CB_OK);
    assert_closed_oriented(&m);
    assert_true(fabs(signed_volume(&m) - 5.0) < 1e-12);
    cb_mesh_free(&m);
    assert_int_equal(fx_ushape(&m), CB_OK);
    assert_closed_oriented(&m);
    assert_true(fabs(signed_volume(&m) - 7.0) < 1e-12);
    cb_mesh_free(&m);
}

static void icosphere_and_star_cage_are_closed_and_outward(void **state)
{
    cb_mesh m;
    assert_int_equal(fx_icosphere(&m, 2, 1.0), CB_OK);
    assert_int_equal(m.nverts, 162);
    assert_int_equal(m.ntris, 320);
    assert_closed_oriented(&m);
    double v = signed_volume(&m);
    assert_true(v > 4.0 && v < 4.0 * M_PI / 3.0);
    cb_mesh_free(&m);
    assert_int_equal(fx_star_cage(&m, 1, 7), CB_OK);
    assert_closed_oriented(&m);
    assert_true(signed_volume(&m) > 0);
    cb_mesh_free(&m);
}

static void inside_points_respect_their_margin(void **state)
{
    cb_mesh m;
    assert_int_equal(fx_ushape(&m), CB_OK);
    fx_inside_args a = {&m, 0.05};
    double lo[3] = {-0.5, -0.5, -0.5}, hi[3] = {3.5, 3.5, 1.5};
    double *p = fx_points_in_box(200, lo, hi, fx_keep_inside, &a, 1);
    assert_non_null(p);
    for (size_t i = 0; i < 200; i++) {
        const double *q = p + 3 * i;
        assert_true(fx_surface_distance(&m, q) >= 0.05);
        /* Never inside the gap between the legs: x in (1,2), y < 2. */
        assert_false(q[0] > 1 && q[0] < 2 && q[1] < 2);
    }
    free(p);
    cb_mesh_free(&m);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(tetra_has_volume_one_sixth),
        cmocka_unit_test(cube_and_voxel_shapes_are_closed_with_their_volume),
        cmocka_unit_test(icosphere_and_star_cage_are_closed_and_outward),
        cmocka_unit_test(inside_points_respect_their_margin),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
