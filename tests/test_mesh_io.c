/* Mesh readers and writers: every format and variant on hand-written inputs
 * with exact expected vertices and triangles, triangulation, error codes and
 * messages, every truncation of valid files, size limits, round trips. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <dirent.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "cagebind.h"
#include "fixtures.h"

/* ------------------------------------------------------------------------ */
/* Helpers                                                                    */

/* Reads from an exact-size heap copy, so ASan sees any read past the end. */
static cb_result read_exact(const void *data, size_t size, cb_format fmt, const char *name,
                            const cb_read_options *opt, cb_mesh *m, cb_error *err)
{
    void *copy = malloc(size ? size : 1);
    assert_non_null(copy);
    if (size) memcpy(copy, data, size);
    memset(err, 0, sizeof *err);
    cb_result r = cb_mesh_read_memory(copy, size, fmt, name, opt, m, err);
    free(copy);
    return r;
}

static void read_ok(const char *text, cb_format fmt, cb_mesh *m)
{
    cb_error err;
    cb_result r = read_exact(text, strlen(text), fmt, "t", NULL, m, &err);
    if (r != CB_OK) print_error("unexpected error %d: %s\n", r, err.message);
    assert_int_equal(r, CB_OK);
}

static void expect_verts(const cb_mesh *m, const double *v, size_t n)
{
    assert_int_equal(m->nverts, n);
    for (size_t i = 0; i < 3 * n; i++) assert_true(m->verts[i] == v[i]);
}

static void expect_tris(const cb_mesh *m, const uint32_t *t, size_t n)
{
    assert_int_equal(m->ntris, n);
    for (size_t i = 0; i < 3 * n; i++) assert_int_equal(m->tris[i], t[i]);
}

/* Reads text expecting code; returns the formatted "file:line: message". */
static void expect_error(const char *text, size_t len, cb_format fmt, const char *name,
                         const cb_read_options *opt, cb_result code, char *msg, size_t cap,
                         cb_error *err_out)
{
    cb_mesh m;
    cb_error err;
    cb_result r = read_exact(text, len, fmt, name, opt, &m, &err);
    if (r != code) print_error("got %d (%s), wanted %d\n", r, err.message, code);
    assert_int_equal(r, code);
    assert_int_equal(err.code, code);
    assert_int_equal(m.nverts, 0);
    assert_null(m.verts);
    assert_null(m.tris);
    cb_error_format(&err, msg, cap);
    if (err_out) *err_out = err;
}

static const double unit_square_verts[] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};

/* ------------------------------------------------------------------------ */
/* Format names and detection                                                 */

static void format_names_map_both_ways(void **state)
{
    assert_string_equal(cb_format_name(CB_FMT_OBJ), "obj");
    assert_string_equal(cb_format_name(CB_FMT_OFF), "off");
    assert_string_equal(cb_format_name(CB_FMT_PLY), "ply");
    assert_string_equal(cb_format_name(CB_FMT_STL), "stl");
    assert_null(cb_format_name(CB_FMT_AUTO));
    assert_null(cb_format_name((cb_format)99));
    assert_int_equal(cb_format_from_name("obj"), CB_FMT_OBJ);
    assert_int_equal(cb_format_from_name("OFF"), CB_FMT_OFF);
    assert_int_equal(cb_format_from_name("model/obj"), CB_FMT_OBJ);
    assert_int_equal(cb_format_from_name("application/ply"), CB_FMT_PLY);
    assert_int_equal(cb_format_from_name("model/stl"), CB_FMT_STL);
    assert_int_equal(cb_format_from_name("application/vnd.ms-pki.stl"), CB_FMT_STL);
    assert_int_equal(cb_format_from_name("model/x-ply; charset=binary"), CB_FMT_PLY);
    assert_int_equal(cb_format_from_name("fbx"), CB_FMT_AUTO);
    assert_int_equal(cb_format_from_name(NULL), CB_FMT_AUTO);
    assert_int_equal(cb_format_from_path("a/b/cage.OBJ"), CB_FMT_OBJ);
    assert_int_equal(cb_format_from_path("x.off"), CB_FMT_OFF);
    assert_int_equal(cb_format_from_path("x.tar.ply"), CB_FMT_PLY);
    assert_int_equal(cb_format_from_path("dir.stl/model"), CB_FMT_AUTO);
    assert_int_equal(cb_format_from_path(".obj"), CB_FMT_AUTO);
    assert_int_equal(cb_format_from_path("noext"), CB_FMT_AUTO);
}

static void detection_recognises_each_format_by_content(void **state)
{
    const char *ply = "ply\nformat ascii 1.0\n";
    const char *off = "# comment\nCOFF\n0 0 0\n";
    const char *stl = "solid x\n facet normal 0 0 1\n";
    const char *obj = "# hi\nmtllib a.mtl\nv 0 0 0\n";
    assert_int_equal(cb_format_detect(ply, strlen(ply)), CB_FMT_PLY);
    assert_int_equal(cb_format_detect(off, strlen(off)), CB_FMT_OFF);
    assert_int_equal(cb_format_detect(stl, strlen(stl)), CB_FMT_STL);
    assert_int_equal(cb_format_detect(obj, strlen(obj)), CB_FMT_OBJ);
    unsigned char bin[84 + 50] = "solid but binary";
    bin[80] = 1;
    assert_int_equal(cb_format_detect(bin, sizeof bin), CB_FMT_STL);
    assert_int_equal(cb_format_detect("hello world", 11), CB_FMT_AUTO);
    assert_int_equal(cb_format_detect("", 0), CB_FMT_AUTO);
    char msg[600];
    expect_error("hello", 5, CB_FMT_AUTO, "x", NULL, CB_ERR_FORMAT, msg, sizeof msg, NULL);
}

/* ------------------------------------------------------------------------ */
/* OBJ                                                                        */

static void obj_reads_all_corner_forms_and_ignores_other_statements(void **state)
{
    const char *text = "# a comment\r\n"
                       "mtllib x.mtl\r\n"
                       "o thing\r\n"
                       "\r\n"
                       "v 0 0 0 1\r\n"           /* with w */
                       "v 1 0 0 0.5 0.5 0.5\r\n" /* with colour */
                       "v 1 1 0\r\n"
                       "  v\t0 1 0   # trailing comment\r\n"
                       "vt 0 0\r\nvn 0 0 1\r\nvp 0.5\r\n"
                       "g group\r\nusemtl m\r\ns off\r\nl 1 2\r\np 1\r\n"
                       "f 1/1 2/1/1 3//1\r\n"
                       "f 1/1/1 3/1/1 4/1/1\r\n";
    cb_mesh m;
    read_ok(text, CB_FMT_OBJ, &m);
    expect_verts(&m, unit_square_verts, 4);
    const uint32_t t[] = {0, 1, 2, 0, 2, 3};
    expect_tris(&m, t, 2);
    assert_int_equal(m.polys_split, 0);
    cb_mesh_free(&m);
}

static void obj_negative_indices_count_back_from_the_current_vertex(void **state)
{
    const char *text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nf -3 -2 -1\n"
                       "v 0 1 0\nf -4 -2 -1\n";
    cb_mesh m;
    read_ok(text, CB_FMT_OBJ, &m);
    const uint32_t t[] = {0, 1, 2, 0, 2, 3};
    expect_tris(&m, t, 2);
    cb_mesh_free(&m);
}

static void obj_faces_may_refer_to_later_vertices_and_unused_vertices_stay(void **state)
{
    const char *text = "f 1 2 3\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 5 5 5\n";
    cb_mesh m;
    read_ok(text, CB_FMT_OBJ, &m);
    assert_int_equal(m.nverts, 5);
    const uint32_t t[] = {0, 1, 2};
    expect_tris(&m, t, 1);
    assert_true(m.verts[12] == 5.0);
    cb_mesh_free(&m);
}

static void obj_backslash_continues_a_line(void **state)
{
    const char *text = "v 0 0 0\nv 1 0 \\\n 0\nv 1 1 0\nf 1 \\\r\n2 3\n";
    cb_mesh m;
    read_ok(text, CB_FMT_OBJ, &m);
    assert_int_equal(m.nverts, 3);
    assert_true(m.verts[3] == 1 && m.verts[4] == 0 && m.verts[5] == 0);
    const uint32_t t[] = {0, 1, 2};
    expect_tris(&m, t, 1);
    cb_mesh_free(&m);
}

static void obj_square_splits_along_the_diagonal_through_its_least_vertex(void **state)
{
    /* Equal diagonals: 1-3 (corners 2 and 4) holds vertex 0. */
    const char *text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 2 3 4 1\n";
    cb_mesh m;
    read_ok(text, CB_FMT_OBJ, &m);
    const uint32_t t[] = {2, 3, 0, 2, 0, 1};
    expect_tris(&m, t, 2);
    assert_int_equal(m.polys_split, 1);
    assert_int_equal(m.nonconvex_split, 0);
    cb_mesh_free(&m);
}

static void check_valid_indices(const cb_mesh *m)
{
    for (size_t i = 0; i < 3 * m->ntris; i++) assert_true(m->tris[i] < m->nverts);
}

/* Area of a 2D polygon (shoelace) and point-in-polygon (even-odd). */
static double poly_area(const double (*p)[2], int n)
{
    double a = 0;
    for (int i = 0; i < n; i++) {
        int j = (i + 1) % n;
        a += p[i][0] * p[j][1] - p[j][0] * p[i][1];
    }
    return a / 2;
}

static int in_poly(const double (*p)[2], int n, double x, double y)
{
    int in = 0;
    for (int i = 0, j = n - 1; i < n; j = i++)
        if ((p[i][1] > y) != (p[j][1] > y) &&
            x < (p[j][0] - p[i][0]) * (y - p[i][1]) / (p[j][1] - p[i][1]) + p[i][0])
            in = !in;
    return in;
}

/* The L-shaped hexagon, written in the plane z = 0 and, rotated, in a tilted
 * plane: 4 triangles, all counter-clockwise like the polygon, areas summing
 * to the polygon's, every triangle's centroid inside the polygon. */
static void check_lshape(const double (*l2)[2], int n, const double rot[9])
{
    char text[2048];
    size_t len = 0;
    for (int i = 0; i < n; i++) {
        double q[3] = {l2[i][0], l2[i][1], 0};
        double r[3];
        for (int k = 0; k < 3; k++)
            r[k] = rot[3 * k] * q[0] + rot[3 * k + 1] * q[1] + rot[3 * k + 2] * q[2];
        len += (size_t)snprintf(text + len, sizeof text - len, "v %.17g %.17g %.17g\n", r[0],
                                r[1], r[2]);
    }
    len += (size_t)snprintf(text + len, sizeof text - len, "f");
    for (int i = 0; i < n; i++)
        len += (size_t)snprintf(text + len, sizeof text - len, " %d", i + 1);
    snprintf(text + len, sizeof text - len, "\n");
    cb_mesh m;
    read_ok(text, CB_FMT_OBJ, &m);
    assert_int_equal(m.ntris, (size_t)n - 2);
    assert_int_equal(m.polys_split, 1);
    assert_int_equal(m.nonconvex_split, 1);
    double total = 0;
    for (size_t t = 0; t < m.ntris; t++) {
        const double *a = l2[m.tris[3 * t]], *b = l2[m.tris[3 * t + 1]],
                     *c = l2[m.tris[3 * t + 2]];
        double area = ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])) / 2;
        assert_true(area > 0);
        total += area;
        assert_true(in_poly(l2, n, (a[0] + b[0] + c[0]) / 3, (a[1] + b[1] + c[1]) / 3));
    }
    assert_true(fabs(total - poly_area(l2, n)) < 1e-12);
    cb_mesh_free(&m);
}

static void obj_nonconvex_hexagon_is_ear_clipped_inside_the_polygon(void **state)
{
    /* Reflex corner at (1,1); starting the polygon there makes the fan wrong. */
    const double l2[6][2] = {{1, 1}, {1, 2}, {0, 2}, {0, 0}, {2, 0}, {2, 1}};
    const double id[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    check_lshape(l2, 6, id);
    const double c = cos(0.7), s = sin(0.7);
    const double tilt[9] = {1, 0, 0, 0, c, -s, 0, s, c};
    check_lshape(l2, 6, tilt);
    /* A comb (a U with a deep notch): several reflex corners. */
    const double u2[8][2] = {{0, 0}, {3, 0}, {3, 3}, {2, 3}, {2, 1}, {1, 1}, {1, 3}, {0, 3}};
    check_lshape(u2, 8, id);
}

static void obj_errors_name_the_line_and_the_problem(void **state)
{
    char msg[600];
    const char *range = "v 0 0 0\nv 1 0 0\nv 0 1 0\n# c\nf 1 2 9\n";
    expect_error(range, strlen(range), CB_FMT_OBJ, "cage.obj", NULL, CB_ERR_RANGE, msg,
                 sizeof msg, NULL);
    assert_string_equal(msg, "cage.obj:5: face index 9 out of range (file has 3 vertices)");
    const char *zero = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n";
    expect_error(zero, strlen(zero), CB_FMT_OBJ, "z.obj", NULL, CB_ERR_RANGE, msg, sizeof msg,
                 NULL);
    assert_non_null(strstr(msg, "z.obj:4: face index 0"));
    const char *rel = "v 0 0 0\nv 1 0 0\nf -1 -2 -3\nv 0 1 0\n";
    expect_error(rel, strlen(rel), CB_FMT_OBJ, "r.obj", NULL, CB_ERR_RANGE, msg, sizeof msg,
                 NULL);
    assert_string_equal(msg, "r.obj:3: relative face index -3 out of range (2 vertices "
                             "defined before this line)");
    const char *deg = "v 0 0 0\nv 1 0 0\n\nf 1 2\n";
    expect_error(deg, strlen(deg), CB_FMT_OBJ, "d.obj", NULL, CB_ERR_PARSE, msg, sizeof msg,
                 NULL);
    assert_string_equal(msg, "d.obj:4: degenerate face with 2 corners (at least 3 needed)");
    const char *bad = "v 0 0 0\nv 1 x 0\n";
    expect_error(bad, strlen(bad), CB_FMT_OBJ, "b.obj", NULL, CB_ERR_PARSE, msg, sizeof msg,
                 NULL);
    assert_string_equal(msg, "b.obj:2: bad vertex coordinate 'x'");
    const char *shortv = "v 0 0\n";
    expect_error(shortv, strlen(shortv), CB_FMT_OBJ, "s.obj", NULL, CB_ERR_PARSE, msg,
                 sizeof msg, NULL);
    assert_string_equal(msg, "s.obj:1: vertex has 2 coordinates (3 needed)");
    const char *corner = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3a\n";
    expect_error(corner, strlen(corner), CB_FMT_OBJ, "c.obj", NULL, CB_ERR_PARSE, msg,
                 sizeof msg, NULL);
    assert_string_equal(msg, "c.obj:4: bad face corner '3a'");
    const char nul[] = "v 0 0 0\n\0v 1 1 1\n";
    expect_error(nul, sizeof nul - 1, CB_FMT_OBJ, "n.obj", NULL, CB_ERR_PARSE, msg, sizeof msg,
                 NULL);
}

static void nan_and_inf_coordinates_are_refused_in_every_text_format(void **state)
{
    char msg[600];
    const char *o = "v 0 0 0\nv nan 0 0\n";
    expect_error(o, strlen(o), CB_FMT_OBJ, "x.obj", NULL, CB_ERR_NONFINITE, msg, sizeof msg,
                 NULL);
    assert_non_null(strstr(msg, "x.obj:2: vertex 2 has a non-finite coordinate"));
    const char *o2 = "v 0 1e999 0\n";
    expect_error(o2, strlen(o2), CB_FMT_OBJ, "x.obj", NULL, CB_ERR_NONFINITE, msg, sizeof msg,
                 NULL);
    const char *f = "OFF\n1 0 0\n0 0 -inf\n";
    expect_error(f, strlen(f), CB_FMT_OFF, "x.off", NULL, CB_ERR_NONFINITE, msg, sizeof msg,
                 NULL);
    assert_non_null(strstr(msg, "x.off:3:"));
    const char *p = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                    "property float y\nproperty float z\nend_header\n0 NaN 0\n";
    expect_error(p, strlen(p), CB_FMT_PLY, "x.ply", NULL, CB_ERR_NONFINITE, msg, sizeof msg,
                 NULL);
    assert_non_null(strstr(msg, "x.ply:8:"));
    const char *s = "solid a\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
                    "vertex 1 0 0\nvertex inf 1 0\nendloop\nendfacet\nendsolid a\n";
    expect_error(s, strlen(s), CB_FMT_STL, "x.stl", NULL, CB_ERR_NONFINITE, msg, sizeof msg,
                 NULL);
    assert_non_null(strstr(msg, "x.stl:6:"));
}

static void limits_refuse_too_many_vertices_faces_or_corners(void **state)
{
    char msg[600];
    const char *text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nf 1 2 3 4 5\n";
    cb_read_options o = {.max_vertices = 4};
    expect_error(text, strlen(text), CB_FMT_OBJ, "l", &o, CB_ERR_LIMIT, msg, sizeof msg, NULL);
    assert_string_equal(msg, "l:5: more than 4 vertices (the configured limit)");
    cb_read_options d = {.max_face_degree = 4};
    expect_error(text, strlen(text), CB_FMT_OBJ, "l", &d, CB_ERR_LIMIT, msg, sizeof msg, NULL);
    assert_non_null(strstr(msg, "l:6: face with more than 4 corners"));
    cb_read_options f = {.max_faces = 2};
    expect_error(text, strlen(text), CB_FMT_OBJ, "l", &f, CB_ERR_LIMIT, msg, sizeof msg, NULL);
    assert_non_null(strstr(msg, "l:6: more than 2 triangles"));
    cb_read_options ok = {.max_vertices = 5, .max_faces = 3, .max_face_degree = 5};
    cb_mesh m;
    cb_error err;
    assert_int_equal(read_exact(text, strlen(text), CB_FMT_OBJ, "l", &ok, &m, &err), CB_OK);
    assert_int_equal(m.ntris, 3);
    cb_mesh_free(&m);
}

/* ------------------------------------------------------------------------ */
/* OFF                                                                        */

static void off_reads_header_variants_comments_and_colour_columns(void **state)
{
    const uint32_t t[] = {0, 1, 2, 0, 2, 3};
    const char *plain = "OFF\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n";
    const char *inline_counts = "OFF 4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
    const char *coff = "# made by hand\nCOFF\n# counts\n4 2 5\n"
                       "0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n"
                       "1 1 0 0 0 255 255 # blue\n0 1 0 1 1 1 1\n\n"
                       "3 0 1 2 255 0 0\n3 0 2 3 0.1 0.2 0.3 1\n";
    const char *noff = "NOFF\r\n4 2 0\r\n0 0 0 0 0 1\r\n1 0 0 0 0 1\r\n1 1 0 0 0 1\r\n"
                       "0 1 0 0 0 1\r\n3 0 1 2\r\n3 0 2 3\r\n";
    const char *stoff = "STCOFF\n4 2 0\n0 0 0 0 0 1 1 1 1 0\n1 0 0 0 0 1 1 1 1 0\n"
                        "1 1 0 0 0 1 1 1 1 0\n0 1 0 0 0 1 1 1 1 0\n3 0 1 2\n3 0 2 3\n";
    const char *noheader = "4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3";
    const char *all[] = {plain, inline_counts, coff, noff, stoff, noheader};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++) {
        cb_mesh m;
        read_ok(all[i], CB_FMT_OFF, &m);
        expect_verts(&m, unit_square_verts, 4);
        expect_tris(&m, t, 2);
        assert_int_equal(m.polys_split, i == 1);
        cb_mesh_free(&m);
    }
    assert_int_equal(cb_format_detect(stoff, strlen(stoff)), CB_FMT_OFF);
}

static void off_errors_have_codes_and_lines(void **state)
{
    char msg[600];
    const char *range = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n";
    expect_error(range, strlen(range), CB_FMT_OFF, "m.off", NULL, CB_ERR_RANGE, msg, sizeof msg,
                 NULL);
    assert_string_equal(msg, "m.off:6: face index 3 out of range (file has 3 vertices)");
    const char *few = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n";
    expect_error(few, strlen(few), CB_FMT_OFF, "m.off", NULL, CB_ERR_PARSE, msg, sizeof msg,
                 NULL);
    assert_string_equal(msg, "m.off:6: face declares 3 corners but the line is too short");
    const char *few2 = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3  0   1\n";
    expect_error(few2, strlen(few2), CB_FMT_OFF, "m.off", NULL, CB_ERR_PARSE, msg, sizeof msg,
                 NULL);
    assert_string_equal(msg, "m.off:6: face lists 2 of its 3 corners");
    const char *trunc = "OFF\n3 1 0\n0 0 0\n1 0 0\n";
    expect_error(trunc, strlen(trunc), CB_FMT_OFF, "m.off", NULL, CB_ERR_TRUNCATED, msg,
                 sizeof msg, NULL);
    assert_non_null(strstr(msg, "file ends after 2 of 3 vertices"));
    const char *huge = "OFF\n4000000000 1 0\n0 0 0\n";
    expect_error(huge, strlen(huge), CB_FMT_OFF, "m.off", NULL, CB_ERR_LIMIT, msg, sizeof msg,
                 NULL);
    assert_string_equal(msg, "m.off:2: header declares 4000000000 vertices (limit 50000000)");
    const char *big = "OFF\n1000000 1 0\n0 0 0\n";
    expect_error(big, strlen(big), CB_FMT_OFF, "m.off", NULL, CB_ERR_TRUNCATED, msg, sizeof msg,
                 NULL);
    const char *four = "4OFF\n1 0 0\n0 0 0 0\n";
    expect_error(four, strlen(four), CB_FMT_OFF, "m.off", NULL, CB_ERR_FORMAT, msg, sizeof msg,
                 NULL);
    const char *binary = "OFF BINARY\n";
    expect_error(binary, strlen(binary), CB_FMT_OFF, "m.off", NULL, CB_ERR_FORMAT, msg,
                 sizeof msg, NULL);
    const char *deg = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n";
    expect_error(deg, strlen(deg), CB_FMT_OFF, "m.off", NULL, CB_ERR_PARSE, msg, sizeof msg,
                 NULL);
    assert_string_equal(msg, "m.off:6: degenerate face with 2 corners (at least 3 needed)");
}

/* ------------------------------------------------------------------------ */
/* PLY                                                                        */

static void ply_ascii_reads_any_property_order_and_skips_extra_elements(void **state)
{
    const char *text = "ply\r\n"
                       "format ascii 1.0\r\n"
                       "comment hand made\r\n"
                       "obj_info nothing\r\n"
                       "element material 2\r\n"
                       "property uchar r\r\n"
                       "property list uchar float coeffs\r\n"
                       "element vertex 4\r\n"
                       "property float nx\r\n"
                       "property double z\r\n"
                       "property uchar red\r\n"
                       "property int y\r\n"
                       "property short x\r\n"
                       "element face 1\r\n"
                       "property int flags\r\n"
                       "property list ushort uint vertex_index\r\n"
                       "property list uchar float texcoord\r\n"
                       "element edge 1\r\n"
                       "property int vertex1\r\n"
                       "property int vertex2\r\n"
                       "end_header\r\n"
                       "7 2 0.5 0.25\r\n"
                       "8 0\r\n"
                       "0.1 0 255 0 0\r\n"
                       "0.2 0 1 0 1\r\n"
                       "0.3 0 2 1 1\r\n"
                       "0.4 0 3 1 0\r\n"
                       "9 4 0 1 2 3 2 0.5 0.5\r\n"
                       "0 1\r\n";
    cb_mesh m;
    read_ok(text, CB_FMT_PLY, &m);
    expect_verts(&m, unit_square_verts, 4);
    const uint32_t t[] = {0, 1, 2, 0, 2, 3};
    expect_tris(&m, t, 2);
    cb_mesh_free(&m);
}

/* A little binary PLY writer for the tests, either endianness. */
static void put_f32(fx_bytes *b, float f)
{
    fx_put(b, &f, 4);
}
static void put_f64(fx_bytes *b, double f)
{
    fx_put(b, &f, 8);
}
static void put_u8(fx_bytes *b, uint8_t v)
{
    fx_put(b, &v, 1);
}
static void put_i16(fx_bytes *b, int16_t v)
{
    fx_put(b, &v, 2);
}
static void put_u32(fx_bytes *b, uint32_t v)
{
    fx_put(b, &v, 4);
}
static void put_i32(fx_bytes *b, int32_t v)
{
    fx_put(b, &v, 4);
}

/* A square as two faces (a quad and nothing else would hide the index
 * types); vertex x float, flags uchar, y double, z short; face list
 * uchar/uint vertex_indices with a float texcoord list and an int after it;
 * an edge element at the end. little-endian is the host order assumed. */
static void make_binary_ply(fx_bytes *b, int big, uint32_t bad_index)
{
    memset(b, 0, sizeof *b);
    b->big = big;
    fx_put_text(b, big ? "ply\nformat binary_big_endian 1.0\n"
                       : "ply\nformat binary_little_endian 1.0\n");
    fx_put_text(b, "element vertex 4\nproperty float x\nproperty uchar flags\n"
                   "property double y\nproperty short z\n"
                   "element face 2\nproperty list uchar uint vertex_indices\n"
                   "property list uchar float texcoord\nproperty int tag\n"
                   "element edge 1\nproperty int a\nproperty int b\nend_header\n");
    for (int i = 0; i < 4; i++) {
        put_f32(b, (float)unit_square_verts[3 * i]);
        put_u8(b, 0xAB);
        put_f64(b, unit_square_verts[3 * i + 1]);
        put_i16(b, 0);
    }
    const uint32_t f[2][3] = {{0, 1, 2}, {0, 2, bad_index}};
    for (int i = 0; i < 2; i++) {
        put_u8(b, 3);
        for (int k = 0; k < 3; k++) put_u32(b, f[i][k]);
        put_u8(b, 2);
        put_f32(b, 0.5f);
        put_f32(b, 0.25f);
        put_i32(b, -1);
    }
    put_i32(b, 0);
    put_i32(b, 1);
}

static void ply_binary_both_endians_read_mixed_types(void **state)
{
    const uint32_t t[] = {0, 1, 2, 0, 2, 3};
    for (int big = 0; big < 2; big++) {
        fx_bytes b;
        make_binary_ply(&b, big, 3);
        cb_mesh m;
        cb_error err;
        assert_int_equal(read_exact(b.d, b.n, CB_FMT_AUTO, "b.ply", NULL, &m, &err), CB_OK);
        expect_verts(&m, unit_square_verts, 4);
        expect_tris(&m, t, 2);
        cb_mesh_free(&m);
    }
}

static void ply_binary_errors_report_byte_offsets(void **state)
{
    char msg[600];
    for (int big = 0; big < 2; big++) {
        fx_bytes b;
        make_binary_ply(&b, big, 4);
        cb_error err;
        expect_error((const char *)b.d, b.n, CB_FMT_PLY, "b.ply", NULL, CB_ERR_RANGE, msg,
                     sizeof msg, &err);
        assert_int_equal(err.line, 0);
        assert_true(err.offset > 0);
        assert_non_null(strstr(msg, "face 2: vertex index 4 out of range (file has 4 "
                                    "vertices)"));
        /* The index sits in the second face record, after the header. */
        assert_true((size_t)err.offset < b.n);
    }
}

static void ply_huge_counts_fail_fast_without_allocating(void **state)
{
    char msg[600];
    const char *huge = "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\n"
                       "property float x\nproperty float y\nproperty float z\nend_header\n";
    clock_t c0 = clock();
    expect_error(huge, strlen(huge), CB_FMT_PLY, "h.ply", NULL, CB_ERR_LIMIT, msg, sizeof msg,
                 NULL);
    assert_non_null(strstr(msg, "header declares 4000000000 vertices"));
    /* Past the limit check, the size check must still refuse it. */
    cb_read_options wide = {.max_vertices = (size_t)8000000000ull};
    expect_error(huge, strlen(huge), CB_FMT_PLY, "h.ply", &wide, CB_ERR_TRUNCATED, msg,
                 sizeof msg, NULL);
    assert_non_null(strstr(msg, "element 'vertex' declares 4000000000 records"));
    const char *faces = "ply\nformat binary_big_endian 1.0\nelement vertex 0\n"
                        "property float x\nproperty float y\nproperty float z\n"
                        "element face 90000000\nproperty list uchar int vertex_indices\n"
                        "end_header\n";
    expect_error(faces, strlen(faces), CB_FMT_PLY, "h.ply", NULL, CB_ERR_TRUNCATED, msg,
                 sizeof msg, NULL);
    const char *other = "ply\nformat ascii 1.0\nelement junk 3000000000\nproperty int a\n"
                        "end_header\n1\n";
    expect_error(other, strlen(other), CB_FMT_PLY, "h.ply", NULL, CB_ERR_TRUNCATED, msg,
                 sizeof msg, NULL);
    const char *list = "ply\nformat binary_little_endian 1.0\nelement vertex 3\n"
                       "property float x\nproperty float y\nproperty float z\n"
                       "element face 1\nproperty list int int vertex_indices\nend_header\n";
    fx_bytes b;
    memset(&b, 0, sizeof b);
    fx_put_text(&b, list);
    for (int i = 0; i < 9; i++) put_f32(&b, 0);
    put_i32(&b, 2000000000);
    cb_read_options deg = {.max_face_degree = 2000000000};
    expect_error((const char *)b.d, b.n, CB_FMT_PLY, "h.ply", &deg, CB_ERR_TRUNCATED, msg,
                 sizeof msg, NULL);
    expect_error((const char *)b.d, b.n, CB_FMT_PLY, "h.ply", NULL, CB_ERR_LIMIT, msg,
                 sizeof msg, NULL);
    /* All of the above together well under a second: nothing was allocated
     * for the declared counts (ASan would also report gigabyte requests). */
    assert_true((double)(clock() - c0) / CLOCKS_PER_SEC < 2.0);
}

static void ply_header_errors_are_precise(void **state)
{
    char msg[600];
    const char *noend = "ply\nformat ascii 1.0\nelement vertex 0\n";
    expect_error(noend, strlen(noend), CB_FMT_PLY, "p", NULL, CB_ERR_TRUNCATED, msg, sizeof msg,
                 NULL);
    const char *noxyz = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                        "property float y\nend_header\n0 0\n";
    expect_error(noxyz, strlen(noxyz), CB_FMT_PLY, "p", NULL, CB_ERR_FORMAT, msg, sizeof msg,
                 NULL);
    const char *type = "ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n";
    expect_error(type, strlen(type), CB_FMT_PLY, "p", NULL, CB_ERR_PARSE, msg, sizeof msg,
                 NULL);
    assert_string_equal(msg, "p:4: unknown property type 'quad'");
    const char *range = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                        "property float y\nproperty float z\nelement face 1\n"
                        "property list uchar int vertex_indices\nend_header\n"
                        "0 0 0\n1 0 0\n0 1 0\n3 0 1 -1\n";
    expect_error(range, strlen(range), CB_FMT_PLY, "p.ply", NULL, CB_ERR_RANGE, msg, sizeof msg,
                 NULL);
    assert_string_equal(msg, "p.ply:13: face 1: vertex index -1 out of range (file has 3 "
                             "vertices)");
    const char *fit = "ply\nformat ascii 1.0\nelement vertex 1\nproperty uchar x\n"
                      "property float y\nproperty float z\nend_header\n256 0 0\n";
    expect_error(fit, strlen(fit), CB_FMT_PLY, "p", NULL, CB_ERR_PARSE, msg, sizeof msg, NULL);
    assert_string_equal(msg, "p:8: integer '256' does not fit its declared type");
}

static void ply_empty_elements_without_properties_are_accepted(void **state)
{
    /* Found by the fuzzer: a zero-count element with no properties once
     * divided by zero while sizing the element. */
    const char *text = "ply\nformat ascii 1.0\nelement edge 0\nelement vertex 1\n"
                       "property float x\nproperty float y\nproperty float z\n"
                       "element nothing 0\nend_header\n1 2 3\n";
    cb_mesh m;
    read_ok(text, CB_FMT_PLY, &m);
    const double v[] = {1, 2, 3};
    expect_verts(&m, v, 1);
    cb_mesh_free(&m);
    char msg[600];
    const char *bad = "ply\nformat ascii 1.0\nelement edge 5\nend_header\n1 2 3\n";
    expect_error(bad, strlen(bad), CB_FMT_PLY, "e.ply", NULL, CB_ERR_PARSE, msg, sizeof msg,
                 NULL);
    assert_string_equal(msg, "e.ply:5: element 'edge' has records but no properties");
}

static void self_intersecting_polygons_still_give_n_minus_2_triangles(void **state)
{
    /* A pentagram (all left turns, winding twice: ear-clipped) and a bow-tie
     * hexagon whose two lobes cancel, so it has no plane and is fanned. */
    const char *text = "v 0 1 0\nv 0.588 -0.809 0\nv -0.951 0.309 0\nv 0.951 0.309 0\n"
                       "v -0.588 -0.809 0\nf 1 2 3 4 5\n"
                       "v 0 0 0\nv 2 2 0\nv 2 0 0\nv 0 2 0\nv 1 3 0\nv 1 -1 0\n"
                       "f 6 11 8 9 10 7\n";
    cb_mesh m;
    read_ok(text, CB_FMT_OBJ, &m);
    assert_int_equal(m.ntris, 3 + 4);
    assert_int_equal(m.polys_split, 2);
    assert_int_equal(m.nonconvex_split, 1);
    check_valid_indices(&m);
    cb_mesh_free(&m);
}

/* ------------------------------------------------------------------------ */
/* STL                                                                        */

static const char stl_ascii_square[] = "solid square\n"
                                       "  facet normal 0 0 1\n    outer loop\n"
                                       "      vertex 0 0 0\n      vertex 1 0 0\n      vertex 1 "
                                       "1 0\n"
                                       "    endloop\n  endfacet\n"
                                       "  FACET NORMAL 0 0 1\n    OUTER LOOP\n"
                                       "      VERTEX -0 0 0\n      VERTEX 1 1 0\n      VERTEX "
                                       "0 1 0\n"
                                       "    ENDLOOP\n  ENDFACET\n"
                                       "endsolid square\n";

static void make_binary_stl(fx_bytes *b, const char *header, float nan_at)
{
    memset(b, 0, sizeof *b);
    memcpy(b->d, header, strlen(header));
    b->n = 80;
    put_u32(b, 2);
    const double tri[2][9] = {{0, 0, 0, 1, 0, 0, 1, 1, 0}, {-0.0, 0, 0, 1, 1, 0, 0, 1, 0}};
    for (int t = 0; t < 2; t++) {
        for (int k = 0; k < 3; k++) put_f32(b, k == 2 ? 1.0f : 0.0f);
        for (int k = 0; k < 9; k++) put_f32(b, t == 1 && k == 4 ? nan_at : (float)tri[t][k]);
        uint8_t attr[2] = {0, 0};
        fx_put(b, attr, 2);
    }
}

static void stl_ascii_and_binary_weld_identical_corners_in_order(void **state)
{
    const uint32_t t[] = {0, 1, 2, 0, 2, 3};
    cb_mesh m;
    read_ok(stl_ascii_square, CB_FMT_AUTO, &m);
    expect_verts(&m, unit_square_verts, 4);
    expect_tris(&m, t, 2);
    cb_mesh_free(&m);
    const char *headers[] = {"binary", "solid pretending to be ascii"};
    for (int h = 0; h < 2; h++) {
        fx_bytes b;
        make_binary_stl(&b, headers[h], 1.0f);
        cb_error err;
        assert_int_equal(read_exact(b.d, b.n, CB_FMT_AUTO, "b.stl", NULL, &m, &err), CB_OK);
        expect_verts(&m, unit_square_verts, 4);
        expect_tris(&m, t, 2);
        cb_mesh_free(&m);
        assert_int_equal(read_exact(b.d, b.n, CB_FMT_STL, "b.stl", NULL, &m, &err), CB_OK);
        assert_int_equal(m.nverts, 4);
        cb_mesh_free(&m);
    }
}

static void stl_welding_scales_to_many_distinct_corners(void **state)
{
    /* A 40x40 grid of squares: 1681 distinct corners out of 9600. */
    const int g = 40;
    size_t n = (size_t)g * g * 2;
    size_t size = 84 + 50 * n;
    unsigned char *d = calloc(1, size);
    assert_non_null(d);
    uint32_t cnt = (uint32_t)n;
    memcpy(d + 80, &cnt, 4);
    size_t t = 0;
    for (int y = 0; y < g; y++)
        for (int x = 0; x < g; x++)
            for (int h = 0; h < 2; h++, t++) {
                float c[9] = {(float)x,         (float)y,     0, (float)x + 1, (float)y + h, 0,
                              (float)x + 1 - h, (float)y + 1, 0};
                memcpy(d + 84 + 50 * t + 12, c, sizeof c);
            }
    cb_mesh m;
    cb_error err;
    assert_int_equal(read_exact(d, size, CB_FMT_STL, "g.stl", NULL, &m, &err), CB_OK);
    assert_int_equal(m.nverts, (size_t)(g + 1) * (g + 1));
    assert_int_equal(m.ntris, n);
    for (size_t i = 0; i < 3 * n; i++) {
        const double *v = m.verts + 3 * m.tris[i];
        float c[3];
        memcpy(c, d + 84 + 50 * (i / 3) + 12 + 12 * (i % 3), sizeof c);
        assert_true(v[0] == c[0] && v[1] == c[1] && v[2] == c[2]);
    }
    cb_mesh_free(&m);
    free(d);
}

static void stl_errors_have_codes(void **state)
{
    char msg[600];
    fx_bytes b;
    make_binary_stl(&b, "bin", NAN);
    cb_error err;
    expect_error((const char *)b.d, b.n, CB_FMT_STL, "n.stl", NULL, CB_ERR_NONFINITE, msg,
                 sizeof msg, &err);
    /* Second triangle (at 84 + 50), its second corner (after the normal). */
    assert_int_equal(err.offset, 84 + 50 + 12 + 12);
    unsigned char hdr[84] = {0};
    hdr[83] = 0x10; /* 268 million triangles declared, no data */
    expect_error((const char *)hdr, sizeof hdr, CB_FMT_STL, "h.stl", NULL, CB_ERR_LIMIT, msg,
                 sizeof msg, NULL);
    hdr[83] = 0;
    hdr[82] = 0x10; /* 1 million */
    expect_error((const char *)hdr, sizeof hdr, CB_FMT_STL, "h.stl", NULL, CB_ERR_TRUNCATED,
                 msg, sizeof msg, NULL);
    const char *bad = "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nendloop\n";
    expect_error(bad, strlen(bad), CB_FMT_STL, "a.stl", NULL, CB_ERR_PARSE, msg, sizeof msg,
                 NULL);
    assert_string_equal(msg, "a.stl:5: 'vertex' expected, found 'endloop'");
}

/* ------------------------------------------------------------------------ */
/* Every truncation                                                           */

static void check_valid(const cb_mesh *m)
{
    for (size_t i = 0; i < 3 * m->ntris; i++) assert_true(m->tris[i] < m->nverts);
    for (size_t i = 0; i < 3 * m->nverts; i++) assert_true(isfinite(m->verts[i]));
}

static void every_prefix(const void *data, size_t size, cb_format fmt, size_t *nok)
{
    for (size_t len = 0; len <= size; len++) {
        cb_mesh m;
        cb_error err;
        cb_result r = read_exact(data, len, fmt, "t", NULL, &m, &err);
        if (r == CB_OK) {
            check_valid(&m);
            (*nok)++;
        } else {
            assert_int_equal(err.code, r);
            assert_true(err.message[0] != '\0');
            assert_null(m.verts);
        }
        if (len == size) assert_int_equal(r, CB_OK);
        cb_mesh_free(&m);
    }
}

static void every_truncation_is_an_error_or_a_valid_mesh(void **state)
{
    const char *obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1 2/2 3/3 4/4\nf -4 -2 -1\n";
    const char *off = "COFF\n4 2 0\n0 0 0 1 1 1 1\n1 0 0 1 1 1 1\n1 1 0 1 1 1 1\n"
                      "0 1 0 1 1 1 1\n4 0 1 2 3 9\n3 0 2 3\n";
    const char *ply = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n"
                      "property float y\nproperty float z\nelement face 1\n"
                      "property list uchar int vertex_indices\nend_header\n"
                      "0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
    size_t nok = 0;
    every_prefix(obj, strlen(obj), CB_FMT_OBJ, &nok);
    every_prefix(off, strlen(off), CB_FMT_OFF, &nok);
    every_prefix(ply, strlen(ply), CB_FMT_PLY, &nok);
    every_prefix(stl_ascii_square, strlen(stl_ascii_square), CB_FMT_STL, &nok);
    fx_bytes b;
    for (int big = 0; big < 2; big++) {
        make_binary_ply(&b, big, 3);
        every_prefix(b.d, b.n, CB_FMT_PLY, &nok);
    }
    make_binary_stl(&b, "x", 1.0f);
    every_prefix(b.d, b.n, CB_FMT_STL, &nok);
    /* Some prefixes of the text files are complete meshes (OBJ stops at any
     * line), so more than the 7 full files read. */
    assert_true(nok > 7);
}

/* ------------------------------------------------------------------------ */
/* Writers                                                                    */

static void perturbed_icosphere(cb_mesh *m)
{
    assert_int_equal(fx_icosphere(m, 1, 1.0), CB_OK);
    fx_rng r;
    fx_rng_seed(&r, 7);
    /* Coordinates with all 53 bits in use, and a signed zero. */
    for (size_t i = 0; i < 3 * m->nverts; i++) m->verts[i] += (fx_uniform(&r) - 0.5) * 1e-3;
    m->verts[0] = -0.0;
    m->verts[1] = 1e-300;
    m->verts[2] = -123456789.123456789;
}

static void writers_round_trip_exactly_in_every_format(void **state)
{
    cb_mesh m;
    perturbed_icosphere(&m);
    const cb_format fmts[] = {CB_FMT_OBJ, CB_FMT_OFF, CB_FMT_PLY};
    for (size_t f = 0; f < 3; f++) {
        void *data = NULL;
        size_t size = 0;
        cb_error err;
        assert_int_equal(cb_mesh_write_memory(fmts[f], &m, &data, &size, &err), CB_OK);
        assert_int_equal(cb_format_detect(data, size), fmts[f]);
        cb_mesh back;
        assert_int_equal(read_exact(data, size, CB_FMT_AUTO, "rt", NULL, &back, &err), CB_OK);
        assert_int_equal(back.nverts, m.nverts);
        assert_int_equal(back.ntris, m.ntris);
        assert_memory_equal(back.verts, m.verts, 3 * m.nverts * sizeof *m.verts);
        assert_memory_equal(back.tris, m.tris, 3 * m.ntris * sizeof *m.tris);
        cb_mesh_free(&back);
        free(data);
    }
    void *data;
    size_t size;
    cb_error err;
    assert_int_equal(cb_mesh_write_memory(CB_FMT_STL, &m, &data, &size, &err), CB_ERR_FORMAT);
    assert_null(data);
    m.tris[5] = (uint32_t)m.nverts;
    assert_int_equal(cb_mesh_write_memory(CB_FMT_OBJ, &m, &data, &size, &err), CB_ERR_RANGE);
    m.tris[5] = 0;
    m.verts[4] = NAN;
    assert_int_equal(cb_mesh_write_memory(CB_FMT_PLY, &m, &data, &size, &err),
                     CB_ERR_NONFINITE);
    cb_mesh_free(&m);
}

static void obj_writer_uses_one_based_faces(void **state)
{
    cb_mesh m;
    assert_int_equal(fx_tetra(&m), CB_OK);
    void *data;
    size_t size;
    cb_error err;
    assert_int_equal(cb_mesh_write_memory(CB_FMT_OBJ, &m, &data, &size, &err), CB_OK);
    char line[64];
    snprintf(line, sizeof line, "\nf %u %u %u\n", m.tris[0] + 1, m.tris[1] + 1, m.tris[2] + 1);
    assert_non_null(strstr((const char *)data, "\nv 1 0 0\n"));
    assert_non_null(strstr((const char *)data, line));
    free(data);
    cb_mesh_free(&m);
}

static void files_round_trip_and_the_extension_picks_the_format(void **state)
{
    char dir[] = "/tmp/cb_mesh_io_XXXXXX";
    assert_non_null(mkdtemp(dir));
    cb_mesh m;
    perturbed_icosphere(&m);
    const char *names[] = {"a.obj", "a.off", "a.ply"};
    char path[512];
    for (int i = 0; i < 3; i++) {
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        cb_error err;
        assert_int_equal(cb_mesh_write_file(path, CB_FMT_AUTO, &m, &err), CB_OK);
        cb_mesh back;
        assert_int_equal(cb_mesh_read_file(path, CB_FMT_AUTO, NULL, &back, &err), CB_OK);
        assert_memory_equal(back.verts, m.verts, 3 * m.nverts * sizeof *m.verts);
        assert_memory_equal(back.tris, m.tris, 3 * m.ntris * sizeof *m.tris);
        cb_mesh_free(&back);
        unlink(path);
    }
    /* No known extension: content detection. */
    snprintf(path, sizeof path, "%s/mesh.data", dir);
    cb_error err;
    assert_int_equal(cb_mesh_write_file(path, CB_FMT_OFF, &m, &err), CB_OK);
    cb_mesh back;
    assert_int_equal(cb_mesh_read_file(path, CB_FMT_AUTO, NULL, &back, &err), CB_OK);
    assert_int_equal(back.ntris, m.ntris);
    cb_mesh_free(&back);
    unlink(path);
    assert_int_equal(cb_mesh_write_file(path, CB_FMT_AUTO, &m, &err), CB_ERR_FORMAT);
    assert_int_equal(cb_mesh_read_file(path, CB_FMT_AUTO, NULL, &back, &err), CB_ERR_IO);
    assert_string_equal(err.file, path);
    /* Errors from a file name the path. */
    snprintf(path, sizeof path, "%s/bad.obj", dir);
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs("v 0 0 0\nf 1 1 2\n", f);
    fclose(f);
    assert_int_equal(cb_mesh_read_file(path, CB_FMT_AUTO, NULL, &back, &err), CB_ERR_RANGE);
    assert_string_equal(err.file, path);
    assert_int_equal(err.line, 2);
    unlink(path);
    rmdir(dir);
    cb_mesh_free(&m);
}

/* ------------------------------------------------------------------------ */
/* Real data: the OFF meshes of Debian's libcgal-demo, when installed.        */

static int find_file(const char *dir, const char *name, char *out, size_t cap, int depth)
{
    DIR *d = opendir(dir);
    if (!d) return 0;
    struct dirent *e;
    int found = 0;
    while (!found && (e = readdir(d))) {
        if (e->d_name[0] == '.') continue;
        char p[1024];
        snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
        struct stat st;
        if (stat(p, &st)) continue;
        if (S_ISDIR(st.st_mode) && depth < 6)
            found = find_file(p, name, out, cap, depth + 1);
        else if (strcmp(e->d_name, name) == 0)
            snprintf(out, cap, "%s", p), found = 1;
    }
    closedir(d);
    return found;
}

static void read_off_tree(const char *dir, size_t *nread, int depth)
{
    DIR *d = opendir(dir);
    if (!d) return;
    struct dirent *e;
    while ((e = readdir(d))) {
        if (e->d_name[0] == '.') continue;
        char p[1024];
        snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
        struct stat st;
        if (stat(p, &st)) continue;
        size_t n = strlen(e->d_name);
        if (S_ISDIR(st.st_mode) && depth < 8) {
            read_off_tree(p, nread, depth + 1);
        } else if (n > 4 && strcmp(e->d_name + n - 4, ".off") == 0) {
            cb_mesh m;
            cb_error err;
            cb_result r = cb_mesh_read_file(p, CB_FMT_AUTO, NULL, &m, &err);
            if (r) {
                char msg[800];
                cb_error_format(&err, msg, sizeof msg);
                print_error("%s\n", msg);
            }
            assert_int_equal(r, CB_OK);
            check_valid(&m);
            assert_true(m.nverts > 0);
            cb_mesh_free(&m);
            (*nread)++;
        }
    }
    closedir(d);
}

static void cgal_demo_off_meshes_all_read(void **state)
{
    /* scripts/fetch-meshes.sh unpacks them without installing the package. */
    const char *mesh_dir = getenv("CB_MESH_DIR");
    struct stat md;
    if (mesh_dir && stat(mesh_dir, &md) == 0 && S_ISDIR(md.st_mode)) {
        size_t nd = 0;
        read_off_tree(mesh_dir, &nd, 0);
        print_message("read %zu CGAL OFF meshes from %s\n", nd, mesh_dir);
        assert_true(nd > 100);
        return;
    }
    char tarball[1024];
    if (!find_file("/usr/share/doc/libcgal-demo", "data.tar.gz", tarball, sizeof tarball, 0)) {
        print_message("libcgal-demo data not installed: skipped\n");
        skip();
    }
    char dir[] = "/tmp/cb_cgal_XXXXXX";
    assert_non_null(mkdtemp(dir));
    char cmd[2200];
    snprintf(cmd, sizeof cmd, "tar -xzf '%s' -C '%s'", tarball, dir);
    assert_int_equal(system(cmd), 0);
    size_t n = 0;
    read_off_tree(dir, &n, 0);
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    assert_int_equal(system(cmd), 0);
    print_message("read %zu CGAL OFF meshes\n", n);
    assert_true(n > 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(format_names_map_both_ways),
        cmocka_unit_test(detection_recognises_each_format_by_content),
        cmocka_unit_test(obj_reads_all_corner_forms_and_ignores_other_statements),
        cmocka_unit_test(obj_negative_indices_count_back_from_the_current_vertex),
        cmocka_unit_test(obj_faces_may_refer_to_later_vertices_and_unused_vertices_stay),
        cmocka_unit_test(obj_backslash_continues_a_line),
        cmocka_unit_test(obj_square_splits_along_the_diagonal_through_its_least_vertex),
        cmocka_unit_test(obj_nonconvex_hexagon_is_ear_clipped_inside_the_polygon),
        cmocka_unit_test(obj_errors_name_the_line_and_the_problem),
        cmocka_unit_test(nan_and_inf_coordinates_are_refused_in_every_text_format),
        cmocka_unit_test(limits_refuse_too_many_vertices_faces_or_corners),
        cmocka_unit_test(off_reads_header_variants_comments_and_colour_columns),
        cmocka_unit_test(off_errors_have_codes_and_lines),
        cmocka_unit_test(ply_ascii_reads_any_property_order_and_skips_extra_elements),
        cmocka_unit_test(ply_binary_both_endians_read_mixed_types),
        cmocka_unit_test(ply_binary_errors_report_byte_offsets),
        cmocka_unit_test(ply_huge_counts_fail_fast_without_allocating),
        cmocka_unit_test(ply_header_errors_are_precise),
        cmocka_unit_test(ply_empty_elements_without_properties_are_accepted),
        cmocka_unit_test(self_intersecting_polygons_still_give_n_minus_2_triangles),
        cmocka_unit_test(stl_ascii_and_binary_weld_identical_corners_in_order),
        cmocka_unit_test(stl_welding_scales_to_many_distinct_corners),
        cmocka_unit_test(stl_errors_have_codes),
        cmocka_unit_test(every_truncation_is_an_error_or_a_valid_mesh),
        cmocka_unit_test(writers_round_trip_exactly_in_every_format),
        cmocka_unit_test(obj_writer_uses_one_based_faces),
        cmocka_unit_test(files_round_trip_and_the_extension_picks_the_format),
        cmocka_unit_test(cgal_demo_off_meshes_all_read),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
