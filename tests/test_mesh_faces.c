/* The faces as read next to the triangles: polygon corners in file order,
 * the triangle -> face map and the rule that made each face's triangles,
 * OBJ texture coordinates, normals and names, PLY extra properties; the
 * options that drop them; copies; every truncation of files that use them.
 * The triangles themselves must be the ones the readers always produced. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cagebind.h"
#include "fixtures.h"

/* ------------------------------------------------------------------------ */
/* Helpers                                                                    */

static cb_result read_exact(const void *data, size_t size, cb_format fmt,
                            const cb_read_options *opt, cb_mesh *m, cb_error *err)
{
    void *copy = malloc(size ? size : 1);
    assert_non_null(copy);
    if (size) memcpy(copy, data, size);
    memset(err, 0, sizeof *err);
    cb_result r = cb_mesh_read_memory(copy, size, fmt, "t", opt, m, err);
    free(copy);
    return r;
}

static void read_ok(const void *data, size_t size, cb_format fmt, const cb_read_options *opt,
                    cb_mesh *m)
{
    cb_error err;
    cb_result r = read_exact(data, size, fmt, opt, m, &err);
    if (r != CB_OK) print_error("unexpected error %d: %s\n", r, err.message);
    assert_int_equal(r, CB_OK);
}

static void read_text(const char *text, cb_format fmt, cb_mesh *m)
{
    read_ok(text, strlen(text), fmt, NULL, m);
}

static void expect_message(const char *text, cb_result code, const char *want)
{
    cb_mesh m;
    cb_error err;
    cb_result r = read_exact(text, strlen(text), CB_FMT_OBJ, NULL, &m, &err);
    if (r != code) print_error("got %d (%s), wanted %d\n", r, err.message, code);
    assert_int_equal(r, code);
    assert_null(m.verts);
    assert_null(m.face_start);
    assert_null(m.texcoords);
    char msg[800];
    cb_error_format(&err, msg, sizeof msg);
    assert_string_equal(msg, want);
}

/* Everything a reader promises about the face and attribute arrays. */
static void check_faces(const cb_mesh *m)
{
    size_t nf = cb_mesh_face_count(m);
    if (!m->face_start) {
        assert_int_equal(m->nfaces, 0);
        assert_null(m->corners);
        assert_null(m->tri_face);
        assert_null(m->face_rule);
        assert_null(m->corner_texcoord);
        assert_null(m->corner_normal);
        assert_int_equal(nf, m->ntris);
    } else {
        assert_non_null(m->corners);
        assert_non_null(m->tri_face);
        assert_non_null(m->face_rule);
        assert_int_equal(m->face_start[0], 0);
        size_t splits = 0, ears = 0;
        for (size_t f = 0; f < nf; f++) {
            size_t n = m->face_start[f + 1] - m->face_start[f];
            assert_true(m->face_start[f + 1] > m->face_start[f] + 2);
            /* Triangles of face f: [face_start[f] - 2 f, face_start[f + 1] - 2 (f + 1)). */
            size_t t0 = m->face_start[f] - 2 * f, t1 = m->face_start[f + 1] - 2 * (f + 1);
            assert_int_equal(t1 - t0, n - 2);
            for (size_t t = t0; t < t1; t++) assert_int_equal(m->tri_face[t], f);
            cb_tri_rule rule = cb_mesh_face_rule(m, f);
            if (n == 3) {
                assert_int_equal(rule, CB_TRI_AS_READ);
                assert_memory_equal(m->tris + 3 * t0, m->corners + m->face_start[f],
                                    3 * sizeof *m->tris);
            } else {
                assert_true(rule == CB_TRI_FAN || rule == CB_TRI_EAR ||
                            rule == CB_TRI_DIAGONAL);
                assert_true(rule != CB_TRI_DIAGONAL || n == 4);
                splits++;
                ears += rule == CB_TRI_EAR;
            }
            /* Every triangle corner is a corner of its face. */
            for (size_t t = t0; t < t1; t++)
                for (int k = 0; k < 3; k++) {
                    int found = 0;
                    for (size_t c = m->face_start[f]; c < m->face_start[f + 1]; c++)
                        found |= m->corners[c] == m->tris[3 * t + k];
                    assert_true(found);
                }
        }
        assert_int_equal(m->face_start[nf] - 2 * nf, m->ntris);
        assert_int_equal(splits, m->polys_split);
        assert_int_equal(ears, m->nonconvex_split);
        size_t nc = m->face_start[nf];
        for (size_t c = 0; c < nc; c++) {
            assert_true(m->corners[c] < m->nverts);
            if (m->corner_texcoord)
                assert_true(m->corner_texcoord[c] == CB_NO_INDEX ||
                            m->corner_texcoord[c] < m->ntexcoords);
            if (m->corner_normal)
                assert_true(m->corner_normal[c] == CB_NO_INDEX ||
                            m->corner_normal[c] < m->nnormals);
        }
    }
    if (m->ntexcoords) {
        assert_non_null(m->texcoords);
        assert_true(m->texcoord_dim >= 1 && m->texcoord_dim <= 3);
    }
    if (m->nnormals) assert_non_null(m->normals);
    const cb_mesh_names *names[4] = {&m->groups, &m->objects, &m->materials, &m->mtllibs};
    for (int k = 0; k < 4; k++) {
        if (!names[k]->count) {
            assert_null(names[k]->face);
            continue;
        }
        assert_non_null(names[k]->face);
        for (size_t f = 0; f < nf; f++)
            assert_true(names[k]->face[f] == CB_NO_INDEX ||
                        names[k]->face[f] < names[k]->count);
    }
    for (int kind = 0; kind < 2; kind++) {
        const cb_mesh_prop *p = kind ? m->face_props : m->vert_props;
        size_t np = kind ? m->nface_props : m->nvert_props;
        size_t nrec = kind ? nf : m->nverts;
        for (size_t i = 0; i < np; i++) {
            assert_non_null(p[i].data);
            assert_true(cb_prop_type_size(p[i].type) > 0);
            if (p[i].count_type == CB_PROP_NONE) {
                assert_null(p[i].list_start);
                continue;
            }
            assert_non_null(p[i].list_start);
            assert_int_equal(p[i].list_start[0], 0);
            for (size_t r = 0; r < nrec; r++)
                assert_true(p[i].list_start[r + 1] >= p[i].list_start[r]);
        }
    }
}

static void expect_face(const cb_mesh *m, size_t f, const uint32_t *want, size_t n)
{
    const uint32_t *c;
    size_t first;
    assert_int_equal(cb_mesh_face(m, f, &c, &first), n);
    assert_memory_equal(c, want, n * sizeof *want);
    assert_int_equal(first, m->face_start ? m->face_start[f] : 3 * f);
}

/* ------------------------------------------------------------------------ */
/* A cube of quads in every format                                            */

static const double cube_verts[] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0,
                                    0, 0, 1, 1, 0, 1, 1, 1, 1, 0, 1, 1};
static const uint32_t cube_quads[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                                          {2, 3, 7, 6}, {0, 4, 7, 3}, {1, 2, 6, 5}};

static void cube_text(char *buf, size_t cap, cb_format fmt)
{
    size_t n = 0;
    if (fmt == CB_FMT_OFF) n += (size_t)snprintf(buf + n, cap - n, "OFF\n8 6 0\n");
    if (fmt == CB_FMT_PLY)
        n += (size_t)snprintf(buf + n, cap - n,
                              "ply\nformat ascii 1.0\nelement vertex 8\nproperty double x\n"
                              "property double y\nproperty double z\nelement face 6\n"
                              "property list uchar int vertex_indices\nend_header\n");
    for (int i = 0; i < 8; i++)
        n += (size_t)snprintf(buf + n, cap - n, "%s%g %g %g\n", fmt == CB_FMT_OBJ ? "v " : "",
                              cube_verts[3 * i], cube_verts[3 * i + 1], cube_verts[3 * i + 2]);
    for (int f = 0; f < 6; f++) {
        const uint32_t *q = cube_quads[f];
        if (fmt == CB_FMT_OBJ)
            n += (size_t)snprintf(buf + n, cap - n, "f %u %u %u %u\n", q[0] + 1, q[1] + 1,
                                  q[2] + 1, q[3] + 1);
        else
            n += (size_t)snprintf(buf + n, cap - n, "4 %u %u %u %u\n", q[0], q[1], q[2], q[3]);
    }
    assert_true(n < cap);
}

static void quad_cube_keeps_six_faces_in_corner_order_in_every_format(void **state)
{
    const cb_format fmts[] = {CB_FMT_OBJ, CB_FMT_OFF, CB_FMT_PLY};
    for (size_t i = 0; i < 3; i++) {
        char text[1024];
        cube_text(text, sizeof text, fmts[i]);
        cb_mesh m;
        read_text(text, fmts[i], &m);
        check_faces(&m);
        assert_int_equal(m.nverts, 8);
        assert_memory_equal(m.verts, cube_verts, sizeof cube_verts);
        assert_int_equal(m.nfaces, 6);
        assert_int_equal(cb_mesh_face_count(&m), 6);
        assert_int_equal(m.ntris, 12);
        for (size_t f = 0; f < 6; f++) {
            expect_face(&m, f, cube_quads[f], 4);
            assert_int_equal(cb_mesh_face_rule(&m, f), CB_TRI_DIAGONAL);
            /* Square faces: both diagonals equal, so the split runs through
             * the corner of least vertex index. */
            const uint32_t *q = cube_quads[f];
            int s = 0;
            for (int k = 1; k < 4; k++)
                if (q[k] < q[s]) s = k;
            s %= 2;
            const uint32_t split[6] = {q[s], q[s + 1],       q[(s + 2) % 4],
                                       q[s], q[(s + 2) % 4], q[(s + 3) % 4]};
            assert_memory_equal(m.tris + 6 * f, split, sizeof split);
            assert_int_equal(cb_mesh_tri_face(&m, 2 * f), f);
            assert_int_equal(cb_mesh_tri_face(&m, 2 * f + 1), f);
        }
        assert_int_equal(m.polys_split, 6);
        assert_int_equal(m.nonconvex_split, 0);
        cb_mesh_free(&m);
    }
}

static void skipping_faces_leaves_the_same_triangles_and_no_face_arrays(void **state)
{
    char text[1024];
    cube_text(text, sizeof text, CB_FMT_OBJ);
    cb_mesh full, bare;
    read_text(text, CB_FMT_OBJ, &full);
    cb_read_options opt = {0};
    opt.skip = CB_READ_SKIP_FACES | CB_READ_SKIP_ATTRIBUTES;
    read_ok(text, strlen(text), CB_FMT_OBJ, &opt, &bare);
    check_faces(&bare);
    assert_null(bare.face_start);
    assert_int_equal(bare.ntris, full.ntris);
    assert_memory_equal(bare.tris, full.tris, 3 * full.ntris * sizeof *full.tris);
    assert_int_equal(bare.polys_split, full.polys_split);
    /* Without face arrays the faces are the triangles. */
    assert_int_equal(cb_mesh_face_count(&bare), 12);
    expect_face(&bare, 3, bare.tris + 9, 3);
    assert_int_equal(cb_mesh_tri_face(&bare, 7), 7);
    assert_int_equal(cb_mesh_face_rule(&bare, 7), CB_TRI_AS_READ);
    cb_mesh_free(&full);
    cb_mesh_free(&bare);
}

static void skipping_faces_alone_keeps_the_attributes_without_corners(void **state)
{
    const char *text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0.5 0.5\nvn 0 0 1\n"
                       "g a\nf 1/1/1 2/1/1 3/1/1 4/1/1\n";
    cb_read_options opt = {0};
    opt.skip = CB_READ_SKIP_FACES;
    cb_mesh m;
    read_ok(text, strlen(text), CB_FMT_OBJ, &opt, &m);
    check_faces(&m);
    assert_null(m.face_start);
    assert_null(m.corner_texcoord);
    assert_int_equal(m.ntris, 2);
    assert_int_equal(m.ntexcoords, 1);
    assert_int_equal(m.nnormals, 1);
    /* Names then label the triangles, which are the faces. */
    assert_int_equal(m.groups.count, 1);
    assert_int_equal(m.groups.face[0], 0);
    assert_int_equal(m.groups.face[1], 0);
    cb_mesh_free(&m);
}

static void a_file_of_triangles_stores_no_face_arrays(void **state)
{
    const char *text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n";
    cb_mesh m;
    read_text(text, CB_FMT_OBJ, &m);
    check_faces(&m);
    assert_null(m.face_start);
    assert_int_equal(cb_mesh_face_count(&m), 2);
    const uint32_t f1[3] = {0, 2, 3};
    expect_face(&m, 1, f1, 3);
    cb_mesh_free(&m);
}

static void triangles_before_the_first_polygon_become_faces_too(void **state)
{
    const char *text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\n"
                       "f 1 2 3\nf 3 2 5\nf 2 5 6 3\nf 4 1 3\n";
    cb_mesh m;
    read_text(text, CB_FMT_OBJ, &m);
    check_faces(&m);
    assert_int_equal(m.nfaces, 4);
    assert_int_equal(m.ntris, 5);
    const uint32_t a[3] = {0, 1, 2}, b[3] = {2, 1, 4}, c[4] = {1, 4, 5, 2}, d[3] = {3, 0, 2};
    expect_face(&m, 0, a, 3);
    expect_face(&m, 1, b, 3);
    expect_face(&m, 2, c, 4);
    expect_face(&m, 3, d, 3);
    const uint32_t tf[5] = {0, 1, 2, 2, 3};
    assert_memory_equal(m.tri_face, tf, sizeof tf);
    assert_int_equal(cb_mesh_face_rule(&m, 0), CB_TRI_AS_READ);
    assert_int_equal(cb_mesh_face_rule(&m, 2), CB_TRI_DIAGONAL);
    cb_mesh_free(&m);
}

static void a_convex_quad_splits_along_its_shorter_diagonal(void **state)
{
    (void)state;
    /* A kite: 0-2 is 4 long, 1-3 is 2 long, so 1-3 whichever corner comes first. */
    const char *text = "v 0 0 0\nv 2 -1 0\nv 4 0 0\nv 2 1 0\nf 1 2 3 4\nf 2 3 4 1\n";
    cb_mesh m;
    read_text(text, CB_FMT_OBJ, &m);
    check_faces(&m);
    const uint32_t t[12] = {1, 2, 3, 1, 3, 0, 1, 2, 3, 1, 3, 0};
    assert_memory_equal(m.tris, t, sizeof t);
    assert_int_equal(cb_mesh_face_rule(&m, 0), CB_TRI_DIAGONAL);
    assert_int_equal(cb_mesh_face_rule(&m, 1), CB_TRI_DIAGONAL);
    cb_mesh_free(&m);
    /* The same kite listed from a tip: the split still joins the near corners. */
    text = "v 0 0 0\nv 1 -2 0\nv 2 0 0\nv 1 2 0\nf 2 3 4 1\n";
    read_text(text, CB_FMT_OBJ, &m);
    const uint32_t u[6] = {2, 3, 0, 2, 0, 1};
    assert_memory_equal(m.tris, u, sizeof u);
    cb_mesh_free(&m);
    /* Models may ask for fans: triangles that do not depend on positions. */
    cb_read_options fan = {.skip = CB_READ_FAN_QUADS};
    text = "v 0 0 0\nv 2 -1 0\nv 4 0 0\nv 2 1 0\nf 1 2 3 4\n";
    cb_error err;
    assert_int_equal(
        cb_mesh_read_memory(text, strlen(text), CB_FMT_OBJ, "k.obj", &fan, &m, &err), CB_OK);
    const uint32_t f[6] = {0, 1, 2, 0, 2, 3};
    assert_memory_equal(m.tris, f, sizeof f);
    assert_int_equal(cb_mesh_face_rule(&m, 0), CB_TRI_FAN);
    cb_mesh_free(&m);
    /* A pentagon stays a fan from its first corner. */
    text = "v 0 0 0\nv 2 0 0\nv 3 1 0\nv 1 2 0\nv -1 1 0\nf 1 2 3 4 5\n";
    read_text(text, CB_FMT_OBJ, &m);
    assert_int_equal(cb_mesh_face_rule(&m, 0), CB_TRI_FAN);
    cb_mesh_free(&m);
}

static void a_nonconvex_polygon_records_ear_clipping(void **state)
{
    /* An L-shaped hexagon: the fan from corner 0 would leave the polygon. */
    const char *text = "v 0 0 0\nv 2 0 0\nv 2 1 0\nv 1 1 0\nv 1 2 0\nv 0 2 0\n"
                       "v 5 5 5\nv 6 5 5\nv 5 6 5\n"
                       "f 4 5 6 1 2 3\nf 7 8 9\n";
    cb_mesh m;
    read_text(text, CB_FMT_OBJ, &m);
    check_faces(&m);
    assert_int_equal(m.nfaces, 2);
    assert_int_equal(m.ntris, 5);
    const uint32_t hex[6] = {3, 4, 5, 0, 1, 2};
    expect_face(&m, 0, hex, 6);
    assert_int_equal(cb_mesh_face_rule(&m, 0), CB_TRI_EAR);
    assert_int_equal(cb_mesh_face_rule(&m, 1), CB_TRI_AS_READ);
    assert_int_equal(m.nonconvex_split, 1);
    for (int t = 0; t < 4; t++) assert_int_equal(cb_mesh_tri_face(&m, (size_t)t), 0);
    assert_int_equal(cb_mesh_tri_face(&m, 4), 1);
    cb_mesh_free(&m);
}

/* ------------------------------------------------------------------------ */
/* OBJ attributes and names                                                   */

static void obj_texcoords_normals_and_names_round_trip_values(void **state)
{
    const char *text = "mtllib a.mtl\n"
                       "o  body \n"
                       "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                       "vt 0 0\nvt 1 0\nvt 1 1 0.5\nvt 0.25 0.75\n"
                       "vn 0 0 1\nvn 0 0 -1.5\n"
                       "g top side\nusemtl red\n"
                       "f 1/1/1 2/2/1 3/3/1 4/4/1\n"
                       "usemtl red\n" /* same name: no new entry */
                       "f 1//2 3//2 2//2\n"
                       "g bottom\nusemtl blue\n"
                       "f -4/-4 -3/-3 -1/-1\n" /* relative, vt only */
                       "f 1 2 4\n"             /* no attributes */
                       "g tail\n";             /* names no face */
    cb_mesh m;
    read_text(text, CB_FMT_OBJ, &m);
    check_faces(&m);
    assert_int_equal(m.nfaces, 4);
    assert_int_equal(m.ntexcoords, 4);
    assert_int_equal(m.texcoord_dim, 3);
    const double tex[12] = {0, 0, 0, 1, 0, 0, 1, 1, 0.5, 0.25, 0.75, 0};
    assert_memory_equal(m.texcoords, tex, sizeof tex);
    assert_int_equal(m.nnormals, 2);
    const double nrm[6] = {0, 0, 1, 0, 0, -1.5};
    assert_memory_equal(m.normals, nrm, sizeof nrm);
    const uint32_t X = CB_NO_INDEX;
    const uint32_t ct[13] = {0, 1, 2, 3, X, X, X, 0, 1, 3, X, X, X};
    const uint32_t cn[13] = {0, 0, 0, 0, 1, 1, 1, X, X, X, X, X, X};
    assert_int_equal(m.face_start[4], 13);
    assert_memory_equal(m.corner_texcoord, ct, sizeof ct);
    assert_memory_equal(m.corner_normal, cn, sizeof cn);
    const uint32_t f2[3] = {0, 1, 3};
    expect_face(&m, 2, f2, 3);

    assert_int_equal(m.groups.count, 3);
    assert_string_equal(m.groups.names[0], "top side");
    assert_string_equal(m.groups.names[1], "bottom");
    assert_string_equal(m.groups.names[2], "tail");
    const uint32_t gf[4] = {0, 0, 1, 1};
    assert_memory_equal(m.groups.face, gf, sizeof gf);
    assert_int_equal(m.objects.count, 1);
    assert_string_equal(m.objects.names[0], "body");
    const uint32_t of[4] = {0, 0, 0, 0};
    assert_memory_equal(m.objects.face, of, sizeof of);
    assert_int_equal(m.materials.count, 2);
    assert_string_equal(m.materials.names[0], "red");
    assert_string_equal(m.materials.names[1], "blue");
    const uint32_t mf[4] = {0, 0, 1, 1};
    assert_memory_equal(m.materials.face, mf, sizeof mf);
    assert_int_equal(m.mtllibs.count, 1);
    assert_string_equal(m.mtllibs.names[0], "a.mtl");
    assert_memory_equal(m.mtllibs.face, of, sizeof of);

    /* A deep copy owns every array and holds the same values. */
    cb_mesh c;
    assert_int_equal(cb_mesh_copy(&c, &m), CB_OK);
    check_faces(&c);
    assert_true(c.corners != m.corners && c.texcoords != m.texcoords);
    assert_memory_equal(c.face_start, m.face_start, 5 * sizeof *m.face_start);
    assert_memory_equal(c.corners, m.corners, 13 * sizeof *m.corners);
    assert_memory_equal(c.tri_face, m.tri_face, m.ntris * sizeof *m.tri_face);
    assert_memory_equal(c.face_rule, m.face_rule, 4);
    assert_memory_equal(c.texcoords, tex, sizeof tex);
    assert_memory_equal(c.normals, nrm, sizeof nrm);
    assert_memory_equal(c.corner_texcoord, ct, sizeof ct);
    assert_memory_equal(c.corner_normal, cn, sizeof cn);
    assert_string_equal(c.groups.names[1], "bottom");
    assert_true(c.groups.names[1] != m.groups.names[1]);
    assert_memory_equal(c.materials.face, mf, sizeof mf);
    assert_string_equal(c.mtllibs.names[0], "a.mtl");
    cb_mesh_free(&c);
    cb_mesh_free(&m);
}

static void obj_two_value_texcoords_are_packed_two_per_entry(void **state)
{
    const char *text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.5 1\nvt 2 3\nvt 4 5\n"
                       "f 1/3 2/2 3/1\n";
    cb_mesh m;
    read_text(text, CB_FMT_OBJ, &m);
    check_faces(&m);
    /* Corner attributes need the faces: a triangle file stores them then. */
    assert_non_null(m.face_start);
    assert_int_equal(m.texcoord_dim, 2);
    const double tex[6] = {0.5, 1, 2, 3, 4, 5};
    assert_memory_equal(m.texcoords, tex, sizeof tex);
    const uint32_t ct[3] = {2, 1, 0};
    assert_memory_equal(m.corner_texcoord, ct, sizeof ct);
    assert_null(m.corner_normal);
    assert_null(m.groups.face);
    cb_mesh_free(&m);
}

static void obj_attribute_errors_name_the_line_and_the_index(void **state)
{
    expect_message("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 1\nf 1/1 2/3 3/2\n", CB_ERR_RANGE,
                   "t:6: texture coordinate index 3 out of range (file has 2)");
    expect_message("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\n\nf 1//1 2//1 3//2\n", CB_ERR_RANGE,
                   "t:6: normal index 2 out of range (file has 1)");
    expect_message("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/-1 2/-1 3/-1\nvt 0 0\n", CB_ERR_RANGE,
                   "t:4: relative texture coordinate index -1 out of range (0 defined "
                   "before this line)");
    expect_message("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/0 2/1 3/1\n", CB_ERR_RANGE,
                   "t:5: texture coordinate index 0 is invalid (OBJ indices start at 1)");
    expect_message("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1- 3/1\n", CB_ERR_PARSE,
                   "t:5: bad texture coordinate index '1-'");
    expect_message("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1/1/1/1 2 3\n", CB_ERR_PARSE,
                   "t:5: bad face corner '1/1/1/1' (more than v/vt/vn)");
    expect_message("v 0 0 0\nvt 0 x\n", CB_ERR_PARSE, "t:2: bad texture coordinate value 'x'");
    expect_message("v 0 0 0\nvt\n", CB_ERR_PARSE, "t:2: texture coordinate has no values");
    expect_message("vn 0 1\n", CB_ERR_PARSE, "t:1: normal has 2 values (3 needed)");
    expect_message("vn 0 nan 1\n", CB_ERR_NONFINITE, "t:1: normal 1 has a non-finite value");
    expect_message("vt 0 0\nvt inf 0\n", CB_ERR_NONFINITE,
                   "t:2: texture coordinate 2 has a non-finite value");
}

static void obj_corner_indices_without_vt_or_vn_lines_are_ignored_as_before(void **state)
{
    const char *text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1/7/9 2/7-/9 3//1\n";
    cb_mesh m;
    read_text(text, CB_FMT_OBJ, &m);
    check_faces(&m);
    assert_null(m.face_start);
    assert_null(m.corner_texcoord);
    assert_int_equal(m.ntexcoords, 0);
    cb_mesh_free(&m);
    /* Skipping attributes reads what was read before attributes existed. */
    const char *bad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 x\nf 1/5 2/5 3/5\ng a\n";
    cb_read_options opt = {0};
    opt.skip = CB_READ_SKIP_ATTRIBUTES;
    read_ok(bad, strlen(bad), CB_FMT_OBJ, &opt, &m);
    check_faces(&m);
    assert_null(m.face_start);
    assert_null(m.texcoords);
    assert_int_equal(m.groups.count, 0);
    assert_int_equal(m.ntris, 1);
    cb_mesh_free(&m);
}

/* ------------------------------------------------------------------------ */
/* PLY extra properties                                                       */

static void ply_ascii_keeps_extra_vertex_and_face_properties_by_name(void **state)
{
    const char *text = "ply\nformat ascii 1.0\ncomment c\n"
                       "element vertex 4\nproperty float x\nproperty uchar red\n"
                       "property float y\nproperty float z\nproperty double quality\n"
                       "property list uchar short ring\n"
                       "element face 2\nproperty int flags\n"
                       "property list uchar int vertex_indices\n"
                       "property list uchar float texcoord\n"
                       "element edge 1\nproperty int a\nproperty int b\n"
                       "end_header\n"
                       "0 255 0 0 0.5 2 -1 7\n1 0 0 0 1e-3 0\n1 7 1 0 -2 1 -32768\n"
                       "0 9 1 0 3 0\n"
                       "-5 4 0 1 2 3 8 0 0 1 0 1 1 0 1\n"
                       "2147483647 3 0 2 1 0\n"
                       "0 1\n";
    cb_mesh m;
    read_text(text, CB_FMT_PLY, &m);
    check_faces(&m);
    assert_int_equal(m.nverts, 4);
    assert_int_equal(m.nfaces, 2);
    const uint32_t q[4] = {0, 1, 2, 3}, t[3] = {0, 2, 1};
    expect_face(&m, 0, q, 4);
    expect_face(&m, 1, t, 3);

    assert_int_equal(m.nvert_props, 3);
    assert_string_equal(m.vert_props[0].name, "red");
    assert_string_equal(m.vert_props[1].name, "quality");
    assert_string_equal(m.vert_props[2].name, "ring");
    const cb_mesh_prop *red = cb_mesh_prop_find(m.vert_props, m.nvert_props, "red");
    assert_ptr_equal(red, &m.vert_props[0]);
    assert_int_equal(red->type, CB_PROP_U8);
    assert_int_equal(red->count_type, CB_PROP_NONE);
    const uint8_t reds[4] = {255, 0, 7, 9};
    assert_memory_equal(red->data, reds, 4);
    const cb_mesh_prop *qual = &m.vert_props[1];
    assert_int_equal(qual->type, CB_PROP_F64);
    assert_true(cb_mesh_prop_value(qual, 1) == 1e-3);
    assert_true(cb_mesh_prop_value(qual, 2) == -2);
    const cb_mesh_prop *ring = &m.vert_props[2];
    assert_int_equal(ring->type, CB_PROP_I16);
    assert_int_equal(ring->count_type, CB_PROP_U8);
    const size_t rs[5] = {0, 2, 2, 3, 3};
    assert_memory_equal(ring->list_start, rs, sizeof rs);
    const int16_t rv[3] = {-1, 7, -32768};
    assert_memory_equal(ring->data, rv, sizeof rv);

    assert_int_equal(m.nface_props, 2);
    const cb_mesh_prop *flags = cb_mesh_prop_find(m.face_props, m.nface_props, "flags");
    assert_non_null(flags);
    assert_int_equal(flags->type, CB_PROP_I32);
    assert_true(cb_mesh_prop_value(flags, 0) == -5);
    assert_true(cb_mesh_prop_value(flags, 1) == 2147483647.0);
    const cb_mesh_prop *tc = cb_mesh_prop_find(m.face_props, m.nface_props, "texcoord");
    assert_non_null(tc);
    assert_int_equal(tc->type, CB_PROP_F32);
    const size_t ts[3] = {0, 8, 8};
    assert_memory_equal(tc->list_start, ts, sizeof ts);
    const float tv[8] = {0, 0, 1, 0, 1, 1, 0, 1};
    assert_memory_equal(tc->data, tv, sizeof tv);
    assert_null(cb_mesh_prop_find(m.face_props, m.nface_props, "a"));
    assert_null(cb_mesh_prop_find(m.face_props, m.nface_props, "vertex_indices"));

    cb_mesh c;
    assert_int_equal(cb_mesh_copy(&c, &m), CB_OK);
    check_faces(&c);
    assert_int_equal(c.nvert_props, 3);
    assert_string_equal(c.vert_props[2].name, "ring");
    assert_memory_equal(c.vert_props[2].list_start, rs, sizeof rs);
    assert_memory_equal(c.vert_props[2].data, rv, sizeof rv);
    assert_memory_equal(c.face_props[1].data, tv, sizeof tv);
    assert_true(c.face_props[1].data != m.face_props[1].data);
    cb_mesh_free(&c);
    cb_mesh_free(&m);

    cb_read_options opt = {0};
    opt.skip = CB_READ_SKIP_ATTRIBUTES;
    read_ok(text, strlen(text), CB_FMT_PLY, &opt, &m);
    assert_int_equal(m.nvert_props, 0);
    assert_null(m.vert_props);
    assert_int_equal(m.nface_props, 0);
    assert_non_null(m.face_start);
    cb_mesh_free(&m);
    /* Face properties describe the faces as read: skipped with them. */
    opt.skip = CB_READ_SKIP_FACES;
    read_ok(text, strlen(text), CB_FMT_PLY, &opt, &m);
    check_faces(&m);
    assert_null(m.face_start);
    assert_int_equal(m.nvert_props, 3);
    assert_int_equal(m.nface_props, 0);
    cb_mesh_free(&m);
}

/* Two quads over six vertices; vertex flags uchar and a double confidence,
 * face list uchar/uint vertex_indices between a ushort and a float list. */
static void make_ply(fx_bytes *b, int big)
{
    memset(b, 0, sizeof *b);
    b->big = big;
    fx_put_text(b, big ? "ply\nformat binary_big_endian 1.0\n"
                       : "ply\nformat binary_little_endian 1.0\n");
    fx_put_text(b, "element vertex 6\nproperty float x\nproperty uchar flags\n"
                   "property float y\nproperty float z\nproperty double confidence\n"
                   "element face 2\nproperty ushort part\n"
                   "property list uchar uint vertex_indices\n"
                   "property list uchar float uv\nend_header\n");
    for (int i = 0; i < 6; i++) {
        float x = (float)(i % 3), y = (float)(i / 3), z = 0;
        uint8_t fl = (uint8_t)(0xA0 + i);
        double c = 0.125 * i;
        fx_put(b, &x, 4);
        fx_put(b, &fl, 1);
        fx_put(b, &y, 4);
        fx_put(b, &z, 4);
        fx_put(b, &c, 8);
    }
    const uint32_t f[2][4] = {{0, 1, 4, 3}, {1, 2, 5, 4}};
    for (int i = 0; i < 2; i++) {
        uint16_t part = (uint16_t)(40000 + i);
        uint8_t four = 4, nuv = (uint8_t)(2 * i);
        fx_put(b, &part, 2);
        fx_put(b, &four, 1);
        for (int k = 0; k < 4; k++) fx_put(b, &f[i][k], 4);
        fx_put(b, &nuv, 1);
        for (int k = 0; k < nuv; k++) {
            float u = 0.5f * (float)k;
            fx_put(b, &u, 4);
        }
    }
}

static void ply_binary_keeps_extra_properties_in_both_byte_orders(void **state)
{
    for (int big = 0; big < 2; big++) {
        fx_bytes b;
        make_ply(&b, big);
        cb_mesh m;
        read_ok(b.d, b.n, CB_FMT_PLY, NULL, &m);
        check_faces(&m);
        assert_int_equal(m.nfaces, 2);
        const uint32_t q0[4] = {0, 1, 4, 3}, q1[4] = {1, 2, 5, 4};
        expect_face(&m, 0, q0, 4);
        expect_face(&m, 1, q1, 4);
        assert_int_equal(m.nvert_props, 2);
        const cb_mesh_prop *fl = cb_mesh_prop_find(m.vert_props, 2, "flags");
        const cb_mesh_prop *cf = cb_mesh_prop_find(m.vert_props, 2, "confidence");
        assert_non_null(fl);
        assert_non_null(cf);
        for (int i = 0; i < 6; i++) {
            assert_int_equal(((const uint8_t *)fl->data)[i], 0xA0 + i);
            assert_true(((const double *)cf->data)[i] == 0.125 * i);
        }
        const cb_mesh_prop *part = cb_mesh_prop_find(m.face_props, m.nface_props, "part");
        assert_non_null(part);
        assert_int_equal(part->type, CB_PROP_U16);
        assert_true(cb_mesh_prop_value(part, 1) == 40001);
        const cb_mesh_prop *uv = cb_mesh_prop_find(m.face_props, m.nface_props, "uv");
        assert_non_null(uv);
        assert_int_equal(uv->list_start[1], 0);
        assert_int_equal(uv->list_start[2], 2);
        assert_true(cb_mesh_prop_value(uv, 1) == 0.5);
        cb_mesh_free(&m);
    }
}

static void a_ply_property_whose_name_holds_a_nul_byte_is_skipped(void **state)
{
    static const char text[] = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                               "property uchar a\0b\nproperty float y\nproperty float z\n"
                               "property uchar ok\nend_header\n"
                               "0 1 0 0 4\n1 2 0 0 5\n0 3 1 0 6\n";
    cb_mesh m;
    read_ok(text, sizeof text - 1, CB_FMT_PLY, NULL, &m);
    check_faces(&m);
    assert_int_equal(m.nverts, 3);
    assert_true(m.verts[6] == 0 && m.verts[7] == 1);
    assert_int_equal(m.nvert_props, 1);
    assert_string_equal(m.vert_props[0].name, "ok");
    assert_true(cb_mesh_prop_value(&m.vert_props[0], 2) == 6);
    cb_mesh_free(&m);
}

static void a_triangle_ply_keeps_face_properties_per_triangle(void **state)
{
    const char *text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                       "property float y\nproperty float z\nelement face 1\n"
                       "property list uchar int vertex_indices\nproperty uchar material\n"
                       "property list uchar int empty\n"
                       "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 6 0\n";
    cb_mesh m;
    read_text(text, CB_FMT_PLY, &m);
    check_faces(&m);
    assert_null(m.face_start);
    assert_int_equal(cb_mesh_face_count(&m), 1);
    assert_int_equal(m.nface_props, 2);
    assert_true(cb_mesh_prop_value(&m.face_props[0], 0) == 6);
    /* A list with no items at all still has its (empty) data. */
    assert_string_equal(m.face_props[1].name, "empty");
    assert_non_null(m.face_props[1].data);
    assert_int_equal(m.face_props[1].list_start[1], 0);
    cb_mesh c;
    assert_int_equal(cb_mesh_copy(&c, &m), CB_OK);
    assert_true(cb_mesh_prop_value(&c.face_props[0], 0) == 6);
    cb_mesh_free(&c);
    cb_mesh_free(&m);
}

/* ------------------------------------------------------------------------ */
/* Truncations and writers                                                    */

static void every_prefix(const void *data, size_t size, cb_format fmt, size_t *nok)
{
    for (size_t len = 0; len <= size; len++) {
        cb_mesh m;
        cb_error err;
        cb_result r = read_exact(data, len, fmt, NULL, &m, &err);
        if (r == CB_OK) {
            check_faces(&m);
            (*nok)++;
        } else {
            assert_int_equal(err.code, r);
            assert_true(err.message[0] != '\0');
            assert_null(m.verts);
            assert_null(m.face_start);
            assert_null(m.vert_props);
        }
        if (len == size) assert_int_equal(r, CB_OK);
        cb_mesh_free(&m);
    }
}

static void every_truncation_of_attributed_files_is_an_error_or_consistent(void **state)
{
    const char *obj = "o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0.5 1\n"
                      "vn 0 0 1\ng g1\nusemtl m\nf 1/1/1 2/2/1 3/1/1 4/2/1\n"
                      "f -4//1 -2//1 -1//1\ng g2\nf 1/-1 2/-2 3/-1\n";
    const char *ply = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n"
                      "property float y\nproperty float z\nproperty list uchar int adj\n"
                      "element face 2\nproperty list uchar int vertex_indices\n"
                      "property float w\nend_header\n"
                      "0 0 0 1 1\n1 0 0 0\n1 1 0 2 3 1\n0 1 0 0\n4 0 1 2 3 0.5\n3 0 2 3 2\n";
    char cube[1024];
    cube_text(cube, sizeof cube, CB_FMT_OFF);
    size_t nok = 0;
    every_prefix(obj, strlen(obj), CB_FMT_OBJ, &nok);
    every_prefix(ply, strlen(ply), CB_FMT_PLY, &nok);
    every_prefix(cube, strlen(cube), CB_FMT_OFF, &nok);
    for (int big = 0; big < 2; big++) {
        fx_bytes b;
        make_ply(&b, big);
        every_prefix(b.d, b.n, CB_FMT_PLY, &nok);
    }
    assert_true(nok > 5);
}

static void writers_ignore_the_faces_as_read_by_default(void **state)
{
    const char *text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"
                       "g a\nf 1/1/1 2/1/1 3/1/1 4/1/1\n";
    cb_mesh m;
    read_text(text, CB_FMT_OBJ, &m);
    assert_non_null(m.face_start);
    cb_mesh plain = {.nverts = m.nverts, .verts = m.verts, .ntris = m.ntris, .tris = m.tris};
    const cb_format fmts[] = {CB_FMT_OBJ, CB_FMT_OFF, CB_FMT_PLY};
    for (size_t f = 0; f < 3; f++) {
        void *a, *b;
        size_t na, nb;
        cb_error err;
        assert_int_equal(cb_mesh_write_memory(fmts[f], &m, &a, &na, &err), CB_OK);
        assert_int_equal(cb_mesh_write_memory(fmts[f], &plain, &b, &nb, &err), CB_OK);
        assert_int_equal(na, nb);
        assert_memory_equal(a, b, na);
        free(a);
        free(b);
    }
    cb_mesh_free(&m);
}

static void expect_same_faces(const cb_mesh *a, const cb_mesh *b)
{
    assert_int_equal(a->nverts, b->nverts);
    assert_memory_equal(a->verts, b->verts, 3 * a->nverts * sizeof *a->verts);
    assert_int_equal(a->ntris, b->ntris);
    assert_memory_equal(a->tris, b->tris, 3 * a->ntris * sizeof *a->tris);
    size_t nf = cb_mesh_face_count(a);
    assert_int_equal(cb_mesh_face_count(b), nf);
    for (size_t f = 0; f < nf; f++) {
        const uint32_t *ca, *cb;
        size_t n = cb_mesh_face(a, f, &ca, NULL);
        assert_int_equal(cb_mesh_face(b, f, &cb, NULL), n);
        assert_memory_equal(ca, cb, n * sizeof *ca);
        assert_int_equal(cb_mesh_face_rule(a, f), cb_mesh_face_rule(b, f));
    }
}

static void expect_same_obj_attributes(const cb_mesh *a, const cb_mesh *b)
{
    assert_int_equal(a->ntexcoords, b->ntexcoords);
    assert_int_equal(a->texcoord_dim, b->texcoord_dim);
    assert_memory_equal(a->texcoords, b->texcoords,
                        a->texcoord_dim * a->ntexcoords * sizeof *a->texcoords);
    assert_int_equal(a->nnormals, b->nnormals);
    assert_memory_equal(a->normals, b->normals, 3 * a->nnormals * sizeof *a->normals);
    size_t nc = a->face_start[a->nfaces];
    assert_memory_equal(a->corner_texcoord, b->corner_texcoord, nc * sizeof(uint32_t));
    assert_memory_equal(a->corner_normal, b->corner_normal, nc * sizeof(uint32_t));
    const cb_mesh_names *na[4] = {&a->groups, &a->objects, &a->materials, &a->mtllibs};
    const cb_mesh_names *nb[4] = {&b->groups, &b->objects, &b->materials, &b->mtllibs};
    for (int k = 0; k < 4; k++) {
        assert_int_equal(na[k]->count, nb[k]->count);
        for (size_t i = 0; i < na[k]->count; i++)
            assert_string_equal(na[k]->names[i], nb[k]->names[i]);
        if (na[k]->count)
            assert_memory_equal(na[k]->face, nb[k]->face, a->nfaces * sizeof(uint32_t));
    }
}

static void expect_same_props(const cb_mesh_prop *a, const cb_mesh_prop *b, size_t n,
                              size_t nrec)
{
    for (size_t i = 0; i < n; i++) {
        assert_string_equal(a[i].name, b[i].name);
        assert_int_equal(a[i].type, b[i].type);
        assert_int_equal(a[i].count_type, b[i].count_type);
        size_t items = nrec;
        if (a[i].list_start) {
            assert_memory_equal(a[i].list_start, b[i].list_start,
                                (nrec + 1) * sizeof *a[i].list_start);
            items = a[i].list_start[nrec];
        }
        assert_memory_equal(a[i].data, b[i].data, items * cb_prop_type_size(a[i].type));
    }
}

static void write_back(const cb_mesh *m, cb_format fmt, cb_mesh *back)
{
    cb_write_options wo = {CB_WRITE_FACES};
    void *data;
    size_t size;
    cb_error err;
    cb_result r = cb_mesh_write_memory_opt(fmt, m, &wo, &data, &size, &err);
    if (r) print_error("write: %s\n", err.message);
    assert_int_equal(r, CB_OK);
    read_ok(data, size, fmt, NULL, back);
    check_faces(back);
    free(data);
}

static void faces_and_attributes_are_written_back_in_obj_off_and_ply(void **state)
{
    const char *obj = "mtllib m.mtl\no body\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 0\n"
                      "vt 0 0 0.25\nvt 1 0\nvt -0 1e-300\nvn 0 0 1\nvn 0.1 0.2 0.3\n"
                      "g top side\nusemtl red\nf 1/1/1 2/2/1 3/2/1 5/3/2 4/1/1\n"
                      "f 1//2 3//2 2//2\ng bottom\nusemtl blue\nf 1/3 2/2 4/1\nf 1 4 3\n";
    cb_mesh m;
    read_text(obj, CB_FMT_OBJ, &m);
    assert_int_equal(cb_mesh_face_rule(&m, 0), CB_TRI_EAR);
    const cb_format fmts[] = {CB_FMT_OBJ, CB_FMT_OFF, CB_FMT_PLY};
    for (size_t f = 0; f < 3; f++) {
        cb_mesh back;
        write_back(&m, fmts[f], &back);
        expect_same_faces(&m, &back);
        if (fmts[f] == CB_FMT_OBJ) expect_same_obj_attributes(&m, &back);
        cb_mesh_free(&back);
    }
    cb_mesh_free(&m);

    const char *ply = "ply\nformat ascii 1.0\n"
                      "element vertex 4\nproperty float x\nproperty char t\n"
                      "property float y\nproperty float z\nproperty double q\n"
                      "property list ushort uint ring\n"
                      "element face 2\nproperty short flags\n"
                      "property list uchar int vertex_indices\n"
                      "property list uchar float uv\nproperty uint id\nend_header\n"
                      "0 -128 0 0 0.1 2 4294967295 7\n1 127 0 0 1e-3 0\n1 0 1 0 -2 1 0\n"
                      "0 5 1 0 3 0\n"
                      "-32768 4 0 1 2 3 2 0.1 0.2 9\n32767 3 0 2 1 0 4000000000\n";
    read_text(ply, CB_FMT_PLY, &m);
    cb_mesh back;
    write_back(&m, CB_FMT_PLY, &back);
    expect_same_faces(&m, &back);
    assert_int_equal(back.nvert_props, 3);
    assert_int_equal(back.nface_props, 3);
    expect_same_props(m.vert_props, back.vert_props, 3, 4);
    expect_same_props(m.face_props, back.face_props, 3, 2);
    cb_mesh_free(&back);
    cb_mesh_free(&m);

    /* Triangles without face arrays write as they are. */
    const char *tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    read_text(tri, CB_FMT_OBJ, &m);
    write_back(&m, CB_FMT_OBJ, &back);
    expect_same_faces(&m, &back);
    assert_null(back.face_start);
    cb_mesh_free(&back);
    cb_mesh_free(&m);
}

static void writing_faces_checks_them_first(void **state)
{
    char text[1024];
    cube_text(text, sizeof text, CB_FMT_OBJ);
    cb_mesh m;
    read_text(text, CB_FMT_OBJ, &m);
    cb_write_options wo = {CB_WRITE_FACES};
    void *data;
    size_t size;
    cb_error err;
    m.corners[5] = 8;
    assert_int_equal(cb_mesh_write_memory_opt(CB_FMT_OBJ, &m, &wo, &data, &size, &err),
                     CB_ERR_RANGE);
    assert_null(data);
    /* The triangles alone are still fine. */
    assert_int_equal(cb_mesh_write_memory(CB_FMT_OBJ, &m, &data, &size, &err), CB_OK);
    free(data);
    m.corners[5] = 1;
    m.face_start[2] = m.face_start[1] + 2;
    assert_int_equal(cb_mesh_write_memory_opt(CB_FMT_PLY, &m, &wo, &data, &size, &err),
                     CB_ERR_INVALID);
    assert_int_equal(cb_mesh_write_memory_opt(CB_FMT_STL, &m, NULL, &data, &size, &err),
                     CB_ERR_FORMAT);
    cb_mesh_free(&m);
}

/* A unit cube of quads, OBJ: "vn" per vertex (smooth) or per face (flat),
 * every normal written as (0, 0, 1) so that only recomputing fixes it. */
static void normal_cube_text(char *buf, size_t cap, int flat)
{
    static const int q[6][4] = {{1, 4, 3, 2}, {5, 6, 7, 8}, {1, 2, 6, 5},
                                {2, 3, 7, 6}, {3, 4, 8, 7}, {4, 1, 5, 8}};
    size_t n = (size_t)snprintf(buf, cap,
                                "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                                "v 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n");
    for (int k = 0; k < (flat ? 6 : 8); k++)
        n += (size_t)snprintf(buf + n, cap - n, "vn 0 0 1\n");
    for (int f = 0; f < 6; f++) {
        n += (size_t)snprintf(buf + n, cap - n, "f");
        for (int k = 0; k < 4; k++)
            n += (size_t)snprintf(buf + n, cap - n, " %d//%d", q[f][k], flat ? f + 1 : q[f][k]);
        n += (size_t)snprintf(buf + n, cap - n, "\n");
    }
    assert_true(n < cap);
}

static void recomputed_normals_follow_the_faces_and_keep_hard_edges(void **state)
{
    char text[1024];
    cb_mesh m;
    cb_error err;
    /* Smooth: each corner normal is the vertex normal, three right angles
     * of equal weight: (+-1, +-1, +-1) / sqrt 3, pointing away from the centre. */
    normal_cube_text(text, sizeof text, 0);
    read_text(text, CB_FMT_OBJ, &m);
    assert_int_equal(cb_mesh_recompute_normals(&m, &err), CB_OK);
    for (size_t i = 0; i < 8; i++)
        for (int a = 0; a < 3; a++) {
            double want = (m.verts[3 * i + a] - 0.5) * 2 / sqrt(3.0);
            assert_true(fabs(m.normals[3 * i + a] - want) < 1e-15);
        }
    cb_mesh_free(&m);
    /* Flat: one normal per face stays the face's, after a stretch too. */
    normal_cube_text(text, sizeof text, 1);
    read_text(text, CB_FMT_OBJ, &m);
    for (size_t i = 0; i < 8; i++) m.verts[3 * i] *= 3;
    cb_mesh keep;
    assert_int_equal(cb_mesh_copy(&keep, &m), CB_OK);
    cb_write_options wo = {CB_WRITE_FACES | CB_WRITE_NORMALS};
    void *data;
    size_t size;
    assert_int_equal(cb_mesh_write_memory_opt(CB_FMT_OBJ, &m, &wo, &data, &size, &err), CB_OK);
    /* The writer recomputed on a copy: the mesh given is unchanged. */
    assert_memory_equal(m.normals, keep.normals, 3 * m.nnormals * sizeof *m.normals);
    cb_mesh back;
    read_ok(data, size, CB_FMT_OBJ, NULL, &back);
    free(data);
    const double want[6][3] = {{0, 0, -1}, {0, 0, 1}, {0, -1, 0},
                               {1, 0, 0},  {0, 1, 0}, {-1, 0, 0}};
    assert_int_equal(back.nnormals, 6);
    for (size_t f = 0; f < 6; f++)
        for (int a = 0; a < 3; a++)
            assert_true(fabs(back.normals[3 * f + a] - want[f][a]) == 0);
    assert_memory_equal(back.corner_normal, m.corner_normal, 24 * sizeof *m.corner_normal);
    assert_int_equal(cb_mesh_recompute_normals(&m, &err), CB_OK);
    assert_memory_equal(m.normals, back.normals, 18 * sizeof *m.normals);
    cb_mesh_drop_normals(&m);
    assert_null(m.normals);
    assert_null(m.corner_normal);
    assert_int_equal(m.nnormals, 0);
    assert_int_equal(cb_mesh_write_memory_opt(CB_FMT_OBJ, &m, &wo, &data, &size, &err), CB_OK);
    cb_mesh_free(&back);
    read_ok(data, size, CB_FMT_OBJ, NULL, &back);
    free(data);
    assert_int_equal(back.nnormals, 0);
    assert_null(back.corner_normal);
    cb_mesh_free(&back);
    cb_mesh_free(&keep);
    cb_mesh_free(&m);
}

static void ply_nx_ny_nz_are_recomputed_and_other_properties_kept(void **state)
{
    const char *text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\n"
                       "property double y\nproperty double z\nproperty float nx\n"
                       "property float ny\nproperty double nz\nproperty uchar tag\n"
                       "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                       "0 0 0 1 0 0 7\n1 0 1 1 0 0 8\n1 1 1 1 0 0 9\n0 1 0 1 0 0 10\n"
                       "4 0 1 2 3\n";
    cb_mesh m;
    cb_error err;
    read_text(text, CB_FMT_PLY, &m);
    assert_int_equal(cb_mesh_recompute_normals(&m, &err), CB_OK);
    /* The plane z = x: normal (-1, 0, 1) / sqrt 2 at every vertex. */
    const cb_mesh_prop *nx = cb_mesh_prop_find(m.vert_props, m.nvert_props, "nx");
    const cb_mesh_prop *nz = cb_mesh_prop_find(m.vert_props, m.nvert_props, "nz");
    const cb_mesh_prop *tag = cb_mesh_prop_find(m.vert_props, m.nvert_props, "tag");
    for (size_t i = 0; i < 4; i++) {
        assert_true(cb_mesh_prop_value(nx, i) == (double)(float)(-1 / sqrt(2.0)));
        assert_true(fabs(cb_mesh_prop_value(nz, i) - 1 / sqrt(2.0)) < 1e-15);
        assert_true(cb_mesh_prop_value(tag, i) == (double)(7 + i));
    }
    cb_mesh_drop_normals(&m);
    assert_int_equal(m.nvert_props, 1);
    assert_string_equal(m.vert_props[0].name, "tag");
    assert_int_equal(cb_mesh_recompute_normals(&m, &err), CB_OK); /* none: nothing to do */
    cb_mesh_free(&m);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(quad_cube_keeps_six_faces_in_corner_order_in_every_format),
        cmocka_unit_test(skipping_faces_leaves_the_same_triangles_and_no_face_arrays),
        cmocka_unit_test(skipping_faces_alone_keeps_the_attributes_without_corners),
        cmocka_unit_test(a_file_of_triangles_stores_no_face_arrays),
        cmocka_unit_test(triangles_before_the_first_polygon_become_faces_too),
        cmocka_unit_test(a_convex_quad_splits_along_its_shorter_diagonal),
        cmocka_unit_test(a_nonconvex_polygon_records_ear_clipping),
        cmocka_unit_test(obj_texcoords_normals_and_names_round_trip_values),
        cmocka_unit_test(obj_two_value_texcoords_are_packed_two_per_entry),
        cmocka_unit_test(obj_attribute_errors_name_the_line_and_the_index),
        cmocka_unit_test(obj_corner_indices_without_vt_or_vn_lines_are_ignored_as_before),
        cmocka_unit_test(ply_ascii_keeps_extra_vertex_and_face_properties_by_name),
        cmocka_unit_test(ply_binary_keeps_extra_properties_in_both_byte_orders),
        cmocka_unit_test(a_ply_property_whose_name_holds_a_nul_byte_is_skipped),
        cmocka_unit_test(a_triangle_ply_keeps_face_properties_per_triangle),
        cmocka_unit_test(every_truncation_of_attributed_files_is_an_error_or_consistent),
        cmocka_unit_test(writers_ignore_the_faces_as_read_by_default),
        cmocka_unit_test(faces_and_attributes_are_written_back_in_obj_off_and_ply),
        cmocka_unit_test(writing_faces_checks_them_first),
        cmocka_unit_test(recomputed_normals_follow_the_faces_and_keep_hard_edges),
        cmocka_unit_test(ply_nx_ny_nz_are_recomputed_and_other_properties_kept),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
