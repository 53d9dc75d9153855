/* 2D cages: readers, validation, mean value and Green coordinates in the
 * plane, harmonic coordinates on a grid, grid measures. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cagebind.h"

static cb_cage2d read_ok(const char *text, cb_cage2d_format fmt)
{
    cb_cage2d c;
    cb_error err = {0};
    cb_result r = cb_cage2d_read_memory(text, strlen(text), fmt, "t", &c, &err);
    if (r) fail_msg("read failed: %s (line %ld)", err.message, err.line);
    return c;
}

static void read_fails(const char *text, cb_cage2d_format fmt, cb_result code, long line)
{
    cb_cage2d c;
    cb_error err = {0};
    cb_result r = cb_cage2d_read_memory(text, strlen(text), fmt, "bad.txt", &c, &err);
    if (r != code) fail_msg("'%s': got %d (%s), want %d", text, r, err.message, code);
    assert_null(c.xy);
    assert_int_equal(c.n, 0);
    assert_string_equal(err.file, "bad.txt");
    assert_true(err.message[0] != 0);
    if (line >= 0 && err.line != line)
        fail_msg("'%s': line %ld, want %ld", text, err.line, line);
}

static void expect_square(const cb_cage2d *c)
{
    static const double sq[8] = {0, 0, 10, 0, 10, 10, 0, 10};
    assert_int_equal(c->n, 4);
    for (int i = 0; i < 8; i++) assert_true(c->xy[i] == sq[i]);
}

static void text_json_and_svg_cages_read_the_same_square(void **state)
{
    const char *texts[] = {
        "4\n0 0\n10 0\n10 10\n0 10\n",
        "# a square\n4\n0 0\n\n10 0\n10 10\n0 10",
        "5\n0 0\n10 0\n10 10\n0 10\n0 0\n", /* closing vertex repeated */
        "{\"vertices\": [[0, 0], [10, 0], [10, 10], [0, 10]]}",
        "<svg><polygon points=\"0,0 10,0 10,10 0,10\"/></svg>",
        "<svg>\n<path fill=\"red\" d=\"M0 0 L10 0 L10 10 L0 10 Z\"/></svg>",
        "<svg><path d='M0,0 H10 V10 H0 z'/></svg>",
        "<svg><path d='m0 0 10 0 0 10 -10 0z'/></svg>",
        "<svg><path d='M0 0 h10 v10 h-10 L0 0'/></svg>",
    };
    for (size_t i = 0; i < sizeof texts / sizeof *texts; i++) {
        cb_cage2d c = read_ok(texts[i], CB_CAGE2D_AUTO);
        expect_square(&c);
        cb_cage2d_free(&c);
    }
}

static void an_svg_element_at_the_very_start_of_the_text_is_read(void **state)
{
    /* the attribute scan once looked one byte before the text */
    cb_cage2d c = read_ok("<path d='M0 0 L10 0 L10 10 Z'/>", CB_CAGE2D_SVG);
    assert_int_equal(c.n, 3);
    cb_cage2d_free(&c);
}

static void bad_cage_files_fail_with_the_line(void **state)
{
    read_fails("", CB_CAGE2D_TEXT, CB_ERR_TRUNCATED, 1);
    read_fails("x\n", CB_CAGE2D_TEXT, CB_ERR_PARSE, 1);
    read_fails("3\n0 0\n1 0\n", CB_CAGE2D_TEXT, CB_ERR_TRUNCATED, 4);
    read_fails("3\n0 0\n1 zero\n0 1\n", CB_CAGE2D_TEXT, CB_ERR_PARSE, 3);
    read_fails("3\n0 0\n1 0 7\n0 1\n", CB_CAGE2D_TEXT, CB_ERR_PARSE, 3);
    read_fails("3\n0 0\n1 0\n0 1\n5 5\n", CB_CAGE2D_TEXT, CB_ERR_PARSE, 5);
    read_fails("3\n0 0\n1 nan\n0 1\n", CB_CAGE2D_TEXT, CB_ERR_PARSE, 3);
    read_fails("3\n0 0\n1 1e999\n0 1\n", CB_CAGE2D_TEXT, CB_ERR_NONFINITE, 3);
    read_fails("99999999\n", CB_CAGE2D_TEXT, CB_ERR_LIMIT, 1);
    read_fails("{\"vertices\": [[0, 0], [1]]}", CB_CAGE2D_JSON, CB_ERR_PARSE, -1);
    read_fails("{\"vertices\": \n[[0, 0], [1, 2]", CB_CAGE2D_JSON, CB_ERR_PARSE, 2);
    read_fails("{\"points\": []}", CB_CAGE2D_JSON, CB_ERR_PARSE, -1);
    read_fails("<svg></svg>", CB_CAGE2D_SVG, CB_ERR_FORMAT, -1);
    read_fails("<svg>\n\n<path d='M0 0 C1 1 2 2 3 3 Z'/></svg>", CB_CAGE2D_SVG, CB_ERR_FORMAT,
               3);
    read_fails("<svg><path d='M0 0 L1 0 L1 1'/></svg>", CB_CAGE2D_SVG, CB_ERR_CAGE, 1);
    read_fails("<svg><path d='M0 0 L1 0 L1 1 Z M5 5 L6 5 L6 6 Z'/></svg>", CB_CAGE2D_SVG,
               CB_ERR_FORMAT, 1);
    read_fails("<svg><path d='L1 0 L1 1 Z'/></svg>", CB_CAGE2D_SVG, CB_ERR_PARSE, 1);
    read_fails("<svg><polygon points='0,0 1,0 1'/></svg>", CB_CAGE2D_SVG, CB_ERR_PARSE, 1);
    read_fails("<svg><polygon transform='scale(2)' points='0,0 1,0 1,1'/></svg>", CB_CAGE2D_SVG,
               CB_ERR_FORMAT, 1);
}

static void every_truncation_of_a_cage_file_is_read_or_refused_cleanly(void **state)
{
    const char *texts[] = {
        "4\n0 0\n10 0\n10 10\n0 10\n",
        "{\"vertices\": [[0, 0], [10, 0], [10, 10], [0, 10]]}",
        "<svg><path d='M0,0 H10 V10 H0 z'/></svg>",
        "<svg><polygon points=\"0,0 10,0 10,10 0,10\"/></svg>",
    };
    for (size_t i = 0; i < sizeof texts / sizeof *texts; i++)
        for (size_t len = 0; len < strlen(texts[i]); len++) {
            cb_cage2d c;
            cb_error err = {0};
            cb_result r = cb_cage2d_read_memory(texts[i], len, CB_CAGE2D_AUTO, "t", &c, &err);
            if (r) {
                assert_null(c.xy);
                assert_true(err.message[0]);
            } else {
                cb_cage2d_report rep;
                cb_result v = cb_cage2d_check(&c, &rep, &err);
                assert_true(v == CB_OK || v == CB_ERR_CAGE);
            }
            cb_cage2d_free(&c);
        }
}

static void validation_flips_clockwise_cages_and_refuses_bad_ones(void **state)
{
    cb_cage2d c = read_ok("4\n0 0\n0 10\n10 10\n10 0\n", CB_CAGE2D_TEXT);
    cb_cage2d_report rep;
    cb_error err = {0};
    assert_int_equal(cb_cage2d_check(&c, &rep, &err), CB_OK);
    assert_true(rep.ok && rep.flipped);
    assert_true(rep.area == 100);
    assert_true(c.xy[0] == 10 && c.xy[1] == 0); /* reversed */
    cb_cage2d_free(&c);

    const char *bad[] = {
        "4\n0 0\n10 10\n10 0\n0 10\n",      /* bow tie */
        "4\n0 0\n10 0\n10 0\n0 10\n",       /* zero-length edge */
        "4\n0 0\n10 0\n5 0\n0 10\n",        /* turns back along itself */
        "5\n0 0\n10 0\n10 10\n5 0\n0 10\n", /* a vertex on another edge */
        "3\n0 0\n1 1\n2 2\n",               /* no area */
        "2\n0 0\n1 1\n",                    /* too few */
    };
    for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
        c = read_ok(bad[i], CB_CAGE2D_TEXT);
        cb_result r = cb_cage2d_check(&c, &rep, &err);
        if (r != CB_ERR_CAGE) fail_msg("cage %zu: got %d", i, r);
        assert_false(rep.ok);
        assert_true(rep.reason[0]);
        cb_cage2d_free(&c);
    }
    c = read_ok("4\n0 0\n10 10\n10 0\n0 10\n", CB_CAGE2D_TEXT);
    cb_cage2d_check(&c, &rep, &err);
    assert_int_equal(rep.self_intersections, 1);
    assert_non_null(strstr(rep.reason, "edges 0 and 2"));
    cb_cage2d_free(&c);
}

static void flip_y_mirrors_in_the_image_height(void **state)
{
    cb_cage2d c = read_ok("3\n1 2\n5 2\n1 8\n", CB_CAGE2D_TEXT);
    cb_cage2d_flip_y(&c, 10);
    assert_true(c.xy[1] == 8 && c.xy[3] == 8 && c.xy[5] == 2);
    cb_cage2d_free(&c);
}

/* A star-shaped, non-convex cage (counter-clockwise in these coordinates). */
static cb_cage2d star_cage(size_t n)
{
    cb_cage2d c = {n, malloc(2 * n * sizeof(double))};
    for (size_t i = 0; i < n; i++) {
        double a = 2 * M_PI * (double)i / (double)n, r = i % 2 ? 4 : 10;
        c.xy[2 * i] = 20 + r * cos(a);
        c.xy[2 * i + 1] = 20 + r * sin(a);
    }
    return c;
}

static void mvc_has_partition_of_unity_and_linear_precision_inside_outside_and_on_edges(
    void **state)
{
    cb_cage2d c = star_cage(12);
    cb_cage2d_report rep;
    assert_int_equal(cb_cage2d_check(&c, &rep, NULL), CB_OK);
    enum { NP = 400 };
    double *p = malloc(2 * NP * sizeof *p), *w = malloc(NP * c.n * sizeof *w);
    for (int i = 0; i < NP; i++) {
        p[2 * i] = 20 + 30 * (((unsigned)i * 2654435761u) % 1000 / 1000.0 - 0.5);
        p[2 * i + 1] = 20 + 30 * (((unsigned)i * 40503u + 7) % 1000 / 1000.0 - 0.5);
    }
    /* vertices and edge midpoints */
    p[0] = c.xy[0], p[1] = c.xy[1];
    p[2] = 0.5 * (c.xy[2] + c.xy[4]), p[3] = 0.5 * (c.xy[3] + c.xy[5]);
    assert_int_equal(cb_mvc2d(&c, p, NP, w, NULL), CB_OK);
    for (int i = 0; i < NP; i++) {
        double s = 0, x = 0, y = 0;
        for (size_t j = 0; j < c.n; j++) {
            double v = w[i * c.n + j];
            assert_true(isfinite(v));
            s += v, x += v * c.xy[2 * j], y += v * c.xy[2 * j + 1];
        }
        assert_true(fabs(s - 1) < 1e-12);
        if (hypot(x - p[2 * i], y - p[2 * i + 1]) > 1e-10)
            fail_msg("point %d (%g %g): reproduced %g %g", i, p[2 * i], p[2 * i + 1], x, y);
    }
    assert_true(w[0] == 1);
    assert_true(fabs(w[c.n + 1] - 0.5) < 1e-15 && fabs(w[c.n + 2] - 0.5) < 1e-15);
    free(p), free(w);
    cb_cage2d_free(&c);
}

static void mvc_of_a_triangle_are_barycentric_coordinates(void **state)
{
    double tri[6] = {1, 1, 9, 2, 3, 7};
    cb_cage2d c = {3, tri};
    double p[6] = {4, 3, 2, 2, 20, -5}, w[9];
    assert_int_equal(cb_mvc2d(&c, p, 3, w, NULL), CB_OK);
    for (int i = 0; i < 3; i++) {
        const double *x = p + 2 * i;
        double d = (tri[2] - tri[0]) * (tri[5] - tri[1]) -
                   (tri[4] - tri[0]) * (tri[3] - tri[1]);
        double b1 = ((x[0] - tri[0]) * (tri[5] - tri[1]) -
                     (tri[4] - tri[0]) * (x[1] - tri[1])) /
                    d;
        double b2 = ((tri[2] - tri[0]) * (x[1] - tri[1]) -
                     (x[0] - tri[0]) * (tri[3] - tri[1])) /
                    d;
        double b0 = 1 - b1 - b2;
        assert_true(fabs(w[3 * i] - b0) < 1e-12);
        assert_true(fabs(w[3 * i + 1] - b1) < 1e-12);
        assert_true(fabs(w[3 * i + 2] - b2) < 1e-12);
    }
}

static void similarity(const cb_cage2d *c, double ang, double sc, double tx, double ty,
                       cb_cage2d *out)
{
    cb_cage2d_copy(c, out, NULL);
    for (size_t i = 0; i < c->n; i++) {
        double x = c->xy[2 * i], y = c->xy[2 * i + 1];
        out->xy[2 * i] = sc * (cos(ang) * x - sin(ang) * y) + tx;
        out->xy[2 * i + 1] = sc * (sin(ang) * x + cos(ang) * y) + ty;
    }
}

static void green_reproduces_similarities_exactly_inside_and_outside(void **state)
{
    cb_cage2d c = star_cage(10), d;
    cb_cage2d_report rep;
    assert_int_equal(cb_cage2d_check(&c, &rep, NULL), CB_OK);
    similarity(&c, 0.6, 1.7, 5, -3, &d);
    enum { NP = 300 };
    double *p = malloc(2 * NP * sizeof *p), *phi = malloc(NP * c.n * sizeof *phi);
    double *psi = malloc(NP * c.n * sizeof *psi), *out = malloc(2 * NP * sizeof *out);
    for (int i = 0; i < NP; i++) {
        p[2 * i] = 20 + 28 * (((unsigned)i * 2654435761u) % 1000 / 1000.0 - 0.5);
        p[2 * i + 1] = 20 + 28 * (((unsigned)i * 40503u + 7) % 1000 / 1000.0 - 0.5);
    }
    p[0] = c.xy[0], p[1] = c.xy[1]; /* a vertex */
    p[2] = 0.5 * (c.xy[2] + c.xy[4]), p[3] = 0.5 * (c.xy[3] + c.xy[5]);
    assert_int_equal(cb_green2d(&c, p, NP, phi, psi, NULL), CB_OK);
    assert_int_equal(cb_green2d_apply(&c, &d, phi, psi, NP, out, NULL), CB_OK);
    double worst = 0;
    for (int i = 0; i < NP; i++) {
        double x = p[2 * i], y = p[2 * i + 1];
        double ex = 1.7 * (cos(0.6) * x - sin(0.6) * y) + 5;
        double ey = 1.7 * (sin(0.6) * x + cos(0.6) * y) - 3;
        double e = hypot(out[2 * i] - ex, out[2 * i + 1] - ey);
        if (e > worst) worst = e;
    }
    /* A vertex is approached from 1e-9 of the cage size inside. */
    if (worst > 1e-7) fail_msg("Green: similarity off by %g", worst);
    free(p), free(phi), free(psi), free(out);
    cb_cage2d_free(&c);
    cb_cage2d_free(&d);
}

static void harmonic_weights_are_non_negative_sum_to_one_and_are_nearly_linear(void **state)
{
    cb_cage2d c = star_cage(8);
    cb_cage2d_report rep;
    assert_int_equal(cb_cage2d_check(&c, &rep, NULL), CB_OK);
    cb_grid2d g = {81, 81, 0, 0, 0.5};
    double *w = malloc(g.nx * g.ny * c.n * sizeof *w);
    cb_error err = {0};
    assert_int_equal(cb_harmonic2d(&c, &g, 1e-9, w, &err), CB_OK);
    double worst_lp = 0;
    for (size_t j = 0; j < g.ny; j++)
        for (size_t i = 0; i < g.nx; i++) {
            const double *row = w + (j * g.nx + i) * c.n;
            double s = 0, x = 0, y = 0, p[2] = {g.x0 + (double)i * g.h, g.y0 + (double)j * g.h};
            for (size_t v = 0; v < c.n; v++) {
                if (!(row[v] >= -1e-9)) fail_msg("node %zu %zu: w[%zu] = %g", i, j, v, row[v]);
                s += row[v], x += row[v] * c.xy[2 * v], y += row[v] * c.xy[2 * v + 1];
            }
            assert_true(fabs(s - 1) < 1e-12);
            double mvcw[8];
            cb_mvc2d(&c, p, 1, mvcw, NULL);
            int inside = 1;
            for (size_t v = 0; v < c.n; v++) inside &= mvcw[v] > 0.02;
            if (inside) {
                double e = hypot(x - p[0], y - p[1]);
                if (e > worst_lp) worst_lp = e;
            }
        }
    /* The boundary is a staircase of the grid: linear precision to about a step. */
    if (worst_lp > g.h) fail_msg("harmonic: linear precision off by %g", worst_lp);
    free(w);
    cb_cage2d_free(&c);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(text_json_and_svg_cages_read_the_same_square),
        cmocka_unit_test(an_svg_element_at_the_very_start_of_the_text_is_read),
        cmocka_unit_test(bad_cage_files_fail_with_the_line),
        cmocka_unit_test(every_truncation_of_a_cage_file_is_read_or_refused_cleanly),
        cmocka_unit_test(validation_flips_clockwise_cages_and_refuses_bad_ones),
        cmocka_unit_test(flip_y_mirrors_in_the_image_height),
        cmocka_unit_test(
            mvc_has_partition_of_unity_and_linear_precision_inside_outside_and_on_edges),
        cmocka_unit_test(mvc_of_a_triangle_are_barycentric_coordinates),
        cmocka_unit_test(green_reproduces_similarities_exactly_inside_and_outside),
        cmocka_unit_test(harmonic_weights_are_non_negative_sum_to_one_and_are_nearly_linear),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
