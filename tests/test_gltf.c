/* glTF 2.0 in and out: .glb and .gltf with embedded buffers built here,
 * every way a file can be refused with its precise message, every
 * truncation, and the writer's promise: only the positions (and normals)
 * change, min / max follow them, the rest passes through byte for byte. */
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

static const double tetra_v[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
static const uint32_t tetra_t[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};

/* json with the first occurrence of from replaced by to (static buffer). */
static const char *edit(const char *json, const char *from, const char *to)
{
    static char out[8192];
    char in[8192];
    snprintf(in, sizeof in, "%s", json);
    const char *at = strstr(in, from);
    assert_non_null(at);
    snprintf(out, sizeof out, "%.*s%s%s", (int)(at - in), in, to, at + strlen(from));
    return out;
}

static void make(const char *json, int glb, fx_bytes *out)
{
    fx_bytes bin;
    fx_gltf_tetra_bin(&bin);
    if (!glb)
        json = edit(json, "{\"byteLength\":120}",
                    "{\"byteLength\":120,\"uri\":\"data:application/"
                    "octet-stream;base64,@BIN@\"}");
    char copy[8192];
    snprintf(copy, sizeof copy, "%s", json);
    fx_gltf(copy, bin.d, bin.n, glb, out);
}

/* Reads from an exact-size heap copy, so ASan sees any read past the end. */
static cb_result read_exact(const void *data, size_t size, cb_format fmt,
                            const cb_read_options *opt, cb_mesh *m, cb_error *err)
{
    void *copy = malloc(size ? size : 1);
    assert_non_null(copy);
    if (size) memcpy(copy, data, size);
    memset(err, 0, sizeof *err);
    cb_result r = cb_mesh_read_memory(copy, size, fmt, "t.glb", opt, m, err);
    free(copy);
    return r;
}

static void read_ok(const fx_bytes *f, cb_format fmt, const cb_read_options *opt, cb_mesh *m)
{
    cb_error err;
    cb_result r = read_exact(f->d, f->n, fmt, opt, m, &err);
    if (r != CB_OK) print_error("unexpected error %d: %s\n", r, err.message);
    assert_int_equal(r, CB_OK);
}

static void expect_tetra(const cb_mesh *m)
{
    assert_int_equal(m->nverts, 4);
    assert_int_equal(m->ntris, 4);
    for (size_t i = 0; i < 12; i++) assert_true(m->verts[i] == tetra_v[i]);
    for (size_t i = 0; i < 12; i++) assert_int_equal(m->tris[i], tetra_t[i]);
}

/* Reading json (as GLB when glb, else .gltf) fails with code and a message
 * containing want. */
static void expect_error_in(const fx_bytes *f, cb_format fmt, const cb_read_options *opt,
                            cb_result code, const char *want)
{
    cb_mesh m;
    cb_error err;
    cb_result r = read_exact(f->d, f->n, fmt, opt, &m, &err);
    char msg[1024];
    cb_error_format(&err, msg, sizeof msg);
    if (r != code || !strstr(msg, want))
        print_error("got %d '%s', expected %d with '%s'\n", r, msg, code, want);
    assert_int_equal(r, code);
    assert_non_null(strstr(msg, want));
    assert_null(m.verts);
    assert_null(m.source);
}

static void expect_error(const char *json, int glb, cb_result code, const char *want)
{
    fx_bytes f;
    make(json, glb, &f);
    expect_error_in(&f, glb ? CB_FMT_GLB : CB_FMT_GLTF, NULL, code, want);
}

/* ------------------------------------------------------------------------ */

static void glb_reads_positions_and_indices_of_the_first_primitive(void **state)
{
    (void)state;
    fx_bytes f;
    make(FX_GLTF_TETRA_JSON, 1, &f);
    assert_int_equal(cb_format_detect(f.d, f.n), CB_FMT_GLB);
    cb_mesh m;
    read_ok(&f, CB_FMT_AUTO, NULL, &m);
    expect_tetra(&m);
    /* The file is kept to be written back; node transforms are ignored. */
    assert_int_equal(m.source_size, f.n);
    assert_memory_equal(m.source, f.d, f.n);
    cb_mesh_free(&m);
    cb_read_options ro = {.skip = CB_READ_SKIP_ATTRIBUTES};
    read_ok(&f, CB_FMT_GLB, &ro, &m);
    expect_tetra(&m);
    assert_null(m.source);
    cb_mesh_free(&m);
}

static void gltf_with_a_base64_data_uri_reads_the_same(void **state)
{
    (void)state;
    fx_bytes f;
    make(FX_GLTF_TETRA_JSON, 0, &f);
    assert_int_equal(cb_format_detect(f.d, f.n), CB_FMT_GLTF);
    cb_mesh m;
    read_ok(&f, CB_FMT_AUTO, NULL, &m);
    expect_tetra(&m);
    cb_mesh_free(&m);
    /* The glTF buffer media type, and no padding. */
    fx_bytes bin, g;
    fx_gltf_tetra_bin(&bin);
    const char *j = edit(FX_GLTF_TETRA_JSON, "{\"byteLength\":120}",
                         "{\"byteLength\":119,\"uri\":\"data:application/"
                         "gltf-buffer;base64,@BIN@\"}");
    char copy[8192];
    snprintf(copy, sizeof copy, "%s", j);
    fx_gltf(copy, bin.d, 119, 0, &g);
    /* 119 bytes: the last index is cut, which the accessor bounds see. */
    expect_error_in(&g, CB_FMT_GLTF, NULL, CB_ERR_TRUNCATED, "bufferViews[2]: bytes 96 + 24");
}

static void an_escaped_data_uri_reads_and_writes_back(void **state)
{
    (void)state;
    /* "\/" and "\t" escapes in the URI, as some JSON writers make. */
    fx_bytes bin, f;
    fx_gltf_tetra_bin(&bin);
    const char *j = edit(FX_GLTF_TETRA_JSON, "{\"byteLength\":120}",
                         "{\"byteLength\":120,\"uri\":\"data:application\\/octet-stream;x=\\t;"
                         "base64,@BIN@\"}");
    char copy[8192];
    snprintf(copy, sizeof copy, "%s", j);
    fx_gltf(copy, bin.d, bin.n, 0, &f);
    cb_mesh m, back;
    read_ok(&f, CB_FMT_GLTF, NULL, &m);
    expect_tetra(&m);
    m.verts[0] = -1;
    cb_write_options wo = {CB_WRITE_FACES};
    void *data;
    size_t n;
    cb_error err;
    assert_int_equal(cb_mesh_write_memory_opt(CB_FMT_GLTF, &m, &wo, &data, &n, &err), CB_OK);
    assert_int_equal(read_exact(data, n, CB_FMT_GLTF, NULL, &back, &err), CB_OK);
    assert_true(back.verts[0] == -1);
    char *js = strndup(data, n);
    assert_non_null(strstr(js, "\"uri\":\"data:application/octet-stream;x=\\u0009;base64,"));
    free(js);
    free(data);
    cb_mesh_free(&back);
    cb_mesh_free(&m);
}

static void index_types_and_non_indexed_primitives_give_the_same_triangles(void **state)
{
    (void)state;
    /* u8 and u32 indices: same bytes reinterpreted through a new view. */
    fx_bytes bin;
    fx_gltf_tetra_bin(&bin);
    bin.n = 96;
    for (size_t i = 0; i < 12; i++) {
        unsigned char c = (unsigned char)tetra_t[i];
        fx_put(&bin, &c, 1);
    }
    for (size_t i = 0; i < 12; i++) fx_put(&bin, &tetra_t[i], 4);
    const char *j = edit(FX_GLTF_TETRA_JSON, "\"componentType\":5123",
                         "\"componentType\":5121");
    char a[8192], b[8192];
    snprintf(a, sizeof a, "%s", edit(j, "\"byteLength\":120}]", "\"byteLength\":156}]"));
    snprintf(b, sizeof b, "%s", edit(a, "\"byteLength\":24", "\"byteLength\":12"));
    fx_bytes f;
    fx_gltf(b, bin.d, bin.n, 1, &f);
    cb_mesh m;
    read_ok(&f, CB_FMT_GLB, NULL, &m);
    expect_tetra(&m);
    cb_mesh_free(&m);
    j = edit(FX_GLTF_TETRA_JSON, "\"componentType\":5123", "\"componentType\":5125");
    snprintf(a, sizeof a, "%s", edit(j, "\"byteLength\":120}]", "\"byteLength\":156}]"));
    snprintf(
        b, sizeof b, "%s",
        edit(a, "\"byteOffset\":96,\"byteLength\":24", "\"byteOffset\":108,\"byteLength\":48"));
    fx_gltf(b, bin.d, bin.n, 1, &f);
    read_ok(&f, CB_FMT_GLB, NULL, &m);
    expect_tetra(&m);
    cb_mesh_free(&m);
    /* No indices: every three positions are a triangle. */
    fx_bytes nb = {.n = 0};
    for (size_t i = 0; i < 12; i++)
        for (int k = 0; k < 3; k++) {
            float x = (float)tetra_v[3 * tetra_t[i] + (size_t)k];
            fx_put(&nb, &x, 4);
        }
    const char *json = "{\"asset\":{\"version\":\"2.0\"},\"meshes\":[{\"primitives\":[{"
                       "\"attributes\":{\"POSITION\":0}}]}],\"accessors\":[{\"bufferView\":0,"
                       "\"componentType\":5126,\"count\":12,\"type\":\"VEC3\"}],"
                       "\"bufferViews\":[{\"buffer\":0,\"byteLength\":144}],"
                       "\"buffers\":[{\"byteLength\":144}]}";
    fx_gltf(json, nb.d, nb.n, 1, &f);
    read_ok(&f, CB_FMT_GLB, NULL, &m);
    assert_int_equal(m.nverts, 12);
    assert_int_equal(m.ntris, 4);
    for (uint32_t i = 0; i < 12; i++) assert_int_equal(m.tris[i], i);
    for (size_t i = 0; i < 12; i++)
        for (int k = 0; k < 3; k++)
            assert_true(m.verts[3 * i + (size_t)k] == tetra_v[3 * tetra_t[i] + (size_t)k]);
    cb_mesh_free(&m);
}

static void interleaved_positions_follow_the_byte_stride(void **state)
{
    (void)state;
    /* Positions and normals interleaved, 24 bytes a vertex. */
    fx_bytes bin, src;
    fx_gltf_tetra_bin(&src);
    memset(&bin, 0, sizeof bin);
    for (size_t i = 0; i < 4; i++) {
        memcpy(bin.d + bin.n, src.d + 12 * i, 12);
        memcpy(bin.d + bin.n + 12, src.d + 48 + 12 * i, 12);
        bin.n += 24;
    }
    memcpy(bin.d + bin.n, src.d + 96, 24);
    bin.n += 24;
    const char *j = edit(
        FX_GLTF_TETRA_JSON, "{\"buffer\":0,\"byteLength\":48,\"target\":34962},",
        "{\"buffer\":0,\"byteLength\":96,\"byteStride\":24,\"target\":34962},");
    char a[8192];
    snprintf(a, sizeof a, "%s",
             edit(j, "{\"bufferView\":1,\"componentType\":5126,\"count\":4,",
                  "{\"bufferView\":0,\"byteOffset\":12,\"componentType\":5126,\"count\":4,"));
    fx_bytes f;
    fx_gltf(a, bin.d, bin.n, 1, &f);
    cb_mesh m;
    read_ok(&f, CB_FMT_GLB, NULL, &m);
    expect_tetra(&m);
    /* Written back after a move: the normals between the positions stay
     * where they were, recomputed. */
    for (size_t i = 0; i < 12; i++) m.verts[i] *= 2;
    cb_write_options wo = {CB_WRITE_FACES | CB_WRITE_NORMALS};
    void *out;
    size_t n;
    cb_error err;
    assert_int_equal(cb_mesh_write_memory_opt(CB_FMT_GLB, &m, &wo, &out, &n, &err), CB_OK);
    cb_mesh back;
    assert_int_equal(read_exact(out, n, CB_FMT_GLB, NULL, &back, &err), CB_OK);
    for (size_t i = 0; i < 12; i++) assert_true(back.verts[i] == 2 * tetra_v[i]);
    cb_mesh_free(&back);
    free(out);
    cb_mesh_free(&m);
}

static void required_extensions_that_leave_the_geometry_alone_are_kept(void **state)
{
    (void)state;
    fx_bytes f;
    make(edit(FX_GLTF_TETRA_JSON, "\"scene\":0",
              "\"extensionsUsed\":[\"KHR_materials_unlit\"],"
              "\"extensionsRequired\":[\"KHR_materials_unlit\"],\"scene\":0"),
         1, &f);
    cb_mesh m;
    read_ok(&f, CB_FMT_GLB, NULL, &m);
    expect_tetra(&m);
    cb_mesh_free(&m);
}

static void a_mesh_is_chosen_by_name(void **state)
{
    (void)state;
    /* A first mesh of lines, the tetrahedron second under its name. */
    const char *j = edit(FX_GLTF_TETRA_JSON, "\"meshes\":[",
                         "\"meshes\":[{\"name\":\"Wire\",\"primitives\":[{\"attributes\":"
                         "{\"POSITION\":0},\"mode\":1}]},");
    fx_bytes f;
    make(j, 1, &f);
    expect_error_in(&f, CB_FMT_GLB, NULL, CB_ERR_FORMAT,
                    "meshes[0].primitives[0].mode is 1 (LINES): only TRIANGLES (4) is read");
    cb_read_options ro = {.gltf_mesh = "Tet"};
    cb_mesh m;
    read_ok(&f, CB_FMT_GLB, &ro, &m);
    expect_tetra(&m);
    assert_int_equal(m.gltf_mesh, 1);
    cb_mesh_free(&m);
    ro.gltf_mesh = "Nope";
    expect_error_in(&f, CB_FMT_GLB, &ro, CB_ERR_INVALID,
                    "no mesh named \"Nope\" (meshes: \"Wire\", \"Tet\")");
}

static void bad_files_are_refused_with_the_place_and_the_reason(void **state)
{
    (void)state;
    const char *J = FX_GLTF_TETRA_JSON;
    expect_error(edit(J, "{\"byteLength\":120}", "{\"byteLength\":120,\"uri\":\"tet.bin\"}"), 1,
                 CB_ERR_FORMAT, "buffers[0].uri: external files are not supported");
    expect_error(edit(J, "\"mode\":4", "\"mode\":5"), 1, CB_ERR_FORMAT,
                 "meshes[0].primitives[0].mode is 5 (TRIANGLE_STRIP): only TRIANGLES (4)");
    expect_error(edit(J, "\"count\":4,\"type\":\"VEC3\",\"min\"",
                      "\"count\":4294967295,\"type\":\"VEC3\",\"min\""),
                 1, CB_ERR_LIMIT,
                 "accessors[0].count 4294967295 is above the limit of 50000000");
    expect_error(edit(J, "\"count\":4,\"type\":\"VEC3\",\"min\"",
                      "\"count\":5,\"type\":\"VEC3\",\"min\""),
                 1, CB_ERR_TRUNCATED,
                 "accessors[0]: 5 elements of 12 bytes every 12 from byte 0 run past the end "
                 "of "
                 "bufferViews[0] (48 bytes)");
    expect_error(
        edit(J, "\"byteOffset\":96,\"byteLength\":24", "\"byteOffset\":100,\"byteLength\":24"),
        1, CB_ERR_TRUNCATED,
        "bufferViews[2]: bytes 100 + 24 run past the end of buffers[0] (120 bytes)");
    expect_error(edit(J, "\"byteOffset\":96,\"byteLength\":24",
                      "\"byteOffset\":9223372036854775807,\"byteLength\":24"),
                 1, CB_ERR_TRUNCATED, "bufferViews[2]: bytes 9223372036854775807 + 24");
    expect_error(edit(J, "\"indices\":2", "\"indices\":7"), 1, CB_ERR_RANGE,
                 "accessors[7] does not exist (the file has 3)");
    expect_error(edit(J, "\"count\":12,", "\"count\":11,"), 1, CB_ERR_PARSE,
                 "meshes[0].primitives[0]: 11 indices do not make whole triangles");
    expect_error(edit(J, "\"componentType\":5123", "\"componentType\":5122"), 1, CB_ERR_FORMAT,
                 "accessors[2] (indices): must be SCALAR of unsigned byte, short or int");
    expect_error(edit(J, "\"componentType\":5126,\"count\":4,\"type\":\"VEC3\",\"min\"",
                      "\"componentType\":5123,\"count\":4,\"type\":\"VEC3\",\"min\""),
                 1, CB_ERR_FORMAT, "positions must be float VEC3");
    expect_error(
        edit(J, "\"type\":\"VEC3\",\"min\"", "\"type\":\"VEC3\",\"sparse\":{},\"min\""), 1,
        CB_ERR_FORMAT, "accessors[0].sparse: sparse accessors are not supported");
    expect_error(edit(J, "\"byteLength\":48,\"target\"",
                      "\"byteLength\":48,\"byteStride\":8,\"target\""),
                 1, CB_ERR_PARSE, "bufferViews[0].byteStride 8 is less than the 12 bytes");
    expect_error(edit(J, "\"byteLength\":48,\"target\"",
                      "\"byteLength\":48,\"byteStride\":14,\"target\""),
                 1, CB_ERR_PARSE, "bufferViews[0].byteStride 14 is not a multiple of 4");
    expect_error(
        edit(J, "\"byteOffset\":96,\"byteLength\":24", "\"byteOffset\":95,\"byteLength\":25"),
        1, CB_ERR_PARSE, "accessors[2]: data at byte 95 of buffers[0] is not aligned");
    expect_error(edit(J, "\"version\":\"2.0\"", "\"version\":\"1.0\""), 1, CB_ERR_FORMAT,
                 "asset.version \"1.0\": only glTF 2.0 is read");
    expect_error(
        edit(J, "\"scene\":0", "\"extensionsRequired\":[\"KHR_draco_mesh_compression\"]"), 1,
        CB_ERR_FORMAT, "extensionsRequired: \"KHR_draco_mesh_compression\" is not");
    expect_error(edit(J, "\"scene\":0",
                      "\"extensionsRequired\":[\"KHR_materials_unlit\",\"KHR_mesh_"
                      "quantization\"]"),
                 1, CB_ERR_FORMAT, "extensionsRequired: \"KHR_mesh_quantization\" is not");
    expect_error(edit(J, "\"POSITION\":0,", ""), 1, CB_ERR_FORMAT,
                 "meshes[0].primitives[0].attributes.POSITION: missing");
    expect_error(edit(J, "\"scene\":0", "\"scene\":0,\"scene\":1"), 1, CB_ERR_PARSE,
                 "t.glb: byte ");
    expect_error(edit(J, "\"meshes\":[{\"name\":\"Tet\",", "\"mesh\":[{\"name\":\"Tet\","), 1,
                 CB_ERR_FORMAT, "meshes: the file has no mesh");
    expect_error(edit(J, "\"NORMAL\":1", "\"NORMAL\":2"), 1, CB_ERR_FORMAT,
                 "accessors[2] (NORMAL): normals must be float VEC3 with one per position (4)");
    /* Writing the positions must not change the normals or the indices. */
    expect_error(edit(J, "\"NORMAL\":1", "\"NORMAL\":0"), 1, CB_ERR_FORMAT,
                 "accessors[0] (NORMAL) shares bytes with accessors[0] (POSITION)");
    expect_error(edit(J, "{\"bufferView\":2,", "{\"bufferView\":0,\"byteOffset\":24,"), 1,
                 CB_ERR_FORMAT,
                 "accessors[2] (indices) shares bytes with accessors[0] (POSITION)");
    expect_error(edit(J, "{\"bufferView\":2,", "{\"bufferView\":1,"), 1, CB_ERR_FORMAT,
                 "accessors[2] (indices) shares bytes with accessors[1] (NORMAL)");
    expect_error(edit(J, "\"NORMAL\":1", "\"TEXCOORD_0\":0"), 1, CB_ERR_FORMAT,
                 "accessors[0] (TEXCOORD_0) shares bytes with accessors[0] (POSITION)");
    expect_error(edit(J, "\"NORMAL\":1", "\"NORMAL\":1,\"COLOR_0\":9"), 1, CB_ERR_RANGE,
                 "COLOR_0: accessors[9] does not exist (the file has 3)");
    /* .gltf: a JSON syntax error names its line; bad base64. */
    fx_bytes bin, f;
    fx_gltf("{\"asset\":{\"version\":\"2.0\"},\n\"meshes\":[,]}", NULL, 0, 0, &f);
    expect_error_in(&f, CB_FMT_GLTF, NULL, CB_ERR_PARSE, "t.glb:2: JSON: ");
    expect_error(edit(J, "{\"byteLength\":120}",
                      "{\"byteLength\":120,\"uri\":\"data:application/"
                      "octet-stream;base64,AA*A\"}"),
                 1, CB_ERR_PARSE, "buffers[0].uri: invalid base64 at character 39");
    expect_error(edit(J, "{\"byteLength\":120}",
                      "{\"byteLength\":120,\"uri\":\"data:text/plain,hello\"}"),
                 1, CB_ERR_FORMAT, "buffers[0].uri: only base64 data: URIs are read");
    expect_error(edit(J, "{\"byteLength\":120}", "{\"byteLength\":121}"), 1, CB_ERR_TRUNCATED,
                 "buffers[0].byteLength is 121 but the BIN chunk holds 120 bytes");
    /* A NUL byte inside the JSON (trailing ones are GLB padding). */
    make(FX_GLTF_TETRA_JSON, 0, &f);
    char *zero = strstr((char *)f.d, "\"count\":4,") + 9;
    memmove(zero + 1, zero, f.n - (size_t)(zero - (char *)f.d));
    *zero = 0;
    f.n++;
    expect_error_in(&f, CB_FMT_GLTF, NULL, CB_ERR_PARSE, "t.glb:1: JSON: a NUL byte");
    /* NaN position. */
    fx_gltf_tetra_bin(&bin);
    float nan = NAN;
    memcpy(bin.d + 16, &nan, 4);
    fx_gltf(J, bin.d, bin.n, 1, &f);
    expect_error_in(&f, CB_FMT_GLB, NULL, CB_ERR_NONFINITE,
                    "accessors[0] (POSITION): vertex 1 (0-based) is (1, nan, 0), not finite");
    fx_gltf_tetra_bin(&bin);
    memcpy(bin.d + 48 + 36 + 8, &nan, 4);
    fx_gltf(J, bin.d, bin.n, 1, &f);
    expect_error_in(&f, CB_FMT_GLB, NULL, CB_ERR_NONFINITE,
                    "accessors[1] (NORMAL): normal 3 (0-based) is not finite");
    /* An index past the vertices. */
    fx_gltf_tetra_bin(&bin);
    uint16_t nine = 9;
    memcpy(bin.d + 96 + 8, &nine, 2);
    fx_gltf(J, bin.d, bin.n, 1, &f);
    expect_error_in(&f, CB_FMT_GLB, NULL, CB_ERR_RANGE,
                    "accessors[2] (indices): index 4 (0-based) is 9, but POSITION has 4 "
                    "vertices");
}

static void glb_container_errors_name_the_byte(void **state)
{
    (void)state;
    fx_bytes f;
    make(FX_GLTF_TETRA_JSON, 1, &f);
    fx_bytes g = f;
    g.d[3] = 'X';
    expect_error_in(&g, CB_FMT_GLB, NULL, CB_ERR_FORMAT,
                    "t.glb: byte 0: not a GLB file: it does not start with the magic \"glTF\"");
    g = f;
    g.d[4] = 1;
    expect_error_in(&g, CB_FMT_GLB, NULL, CB_ERR_FORMAT, "byte 4: GLB version 1");
    g = f;
    g.d[12] += 4; /* JSON chunk longer than it is: the next header is wrong */
    expect_error_in(&g, CB_FMT_GLB, NULL, CB_ERR_TRUNCATED,
                    "chunk 1 of 5130562 bytes runs past");
    g = f;
    g.d[12] = 0xff;
    g.d[13] = 0xff;
    expect_error_in(&g, CB_FMT_GLB, NULL, CB_ERR_TRUNCATED,
                    "the JSON chunk of 65535 bytes runs past the end of the file");
    g = f;
    g.n -= 4; /* the header's length no longer matches */
    expect_error_in(&g, CB_FMT_GLB, NULL, CB_ERR_TRUNCATED, "the GLB header says");
    g.d[8] -= 4; /* ...and with it fixed, the BIN chunk is cut */
    expect_error_in(&g, CB_FMT_GLB, NULL, CB_ERR_TRUNCATED,
                    "chunk 1 of 120 bytes runs past the end of the file (116 bytes left)");
}

static void every_truncation_of_a_valid_file_is_an_error_not_a_crash(void **state)
{
    (void)state;
    for (int glb = 0; glb < 2; glb++) {
        fx_bytes f;
        make(FX_GLTF_TETRA_JSON, glb, &f);
        for (size_t n = 0; n < f.n; n++) {
            cb_mesh m;
            cb_error err;
            cb_result r = read_exact(f.d, n, glb ? CB_FMT_GLB : CB_FMT_GLTF, NULL, &m, &err);
            if (r == CB_OK) print_error("prefix of %zu bytes read\n", n);
            assert_int_not_equal(r, CB_OK);
            assert_true(err.message[0] != 0);
            assert_null(m.verts);
        }
    }
}

/* The JSON of a GLB (its first chunk), as a string. */
static char *glb_json(const void *data, size_t n)
{
    const unsigned char *u = data;
    assert_true(n >= 20);
    uint32_t jl = (uint32_t)u[12] | (uint32_t)u[13] << 8 | (uint32_t)u[14] << 16;
    char *s = malloc(jl + 1);
    memcpy(s, u + 20, jl);
    s[jl] = 0;
    return s;
}

static void written_back_unchanged_the_file_is_the_same_bytes(void **state)
{
    (void)state;
    for (int glb = 0; glb < 2; glb++) {
        fx_bytes f;
        make(FX_GLTF_TETRA_JSON, glb, &f);
        cb_mesh m;
        read_ok(&f, CB_FMT_AUTO, NULL, &m);
        cb_write_options wo = {CB_WRITE_FACES};
        void *out;
        size_t n;
        cb_error err;
        assert_int_equal(
            cb_mesh_write_memory_opt(glb ? CB_FMT_GLB : CB_FMT_GLTF, &m, &wo, &out, &n, &err),
            CB_OK);
        assert_int_equal(n, f.n);
        assert_memory_equal(out, f.d, n);
        free(out);
        cb_mesh_free(&m);
    }
}

static void identity_cage_deformation_round_trips_the_positions(void **state)
{
    (void)state;
    fx_bytes f;
    make(FX_GLTF_TETRA_JSON, 1, &f);
    cb_mesh m, cage, back;
    read_ok(&f, CB_FMT_GLB, NULL, &m);
    /* A cage around the model, left where it is. */
    assert_int_equal(fx_cube(&cage, -0.5, 1.5), CB_OK);
    cb_weights w;
    cb_error err;
    cb_bind_options bo = {.method = CB_METHOD_MVC};
    assert_int_equal(cb_bind_cpu(&cage, m.verts, m.nverts, &bo, &w, &err), CB_OK);
    double *out = malloc(3 * m.nverts * sizeof *out);
    assert_int_equal(cb_deform(&w, &cage, cage.verts, 1, NULL, NULL, out, &err), CB_OK);
    free(m.verts);
    m.verts = out;
    cb_write_options wo = {CB_WRITE_FACES | CB_WRITE_NORMALS};
    void *data;
    size_t n;
    assert_int_equal(cb_mesh_write_memory_opt(CB_FMT_GLB, &m, &wo, &data, &n, &err), CB_OK);
    assert_int_equal(read_exact(data, n, CB_FMT_AUTO, NULL, &back, &err), CB_OK);
    /* The same positions, up to the deformation's rounding (a coordinate
     * of 0 may come back as 1e-17, which a float holds). */
    assert_int_equal(back.nverts, 4);
    for (size_t i = 0; i < 12; i++) assert_true(fabs(back.verts[i] - tetra_v[i]) < 1e-12);
    for (size_t i = 0; i < 12; i++) assert_int_equal(back.tris[i], tetra_t[i]);
    cb_mesh_free(&back);
    free(data);
    cb_weights_free(&w);
    cb_mesh_free(&cage);
    cb_mesh_free(&m);
}

static void a_moved_mesh_gets_new_min_max_and_normals_and_keeps_everything_else(void **state)
{
    (void)state;
    for (int glb = 0; glb < 2; glb++) {
        fx_bytes f;
        make(FX_GLTF_TETRA_JSON, glb, &f);
        cb_mesh m, back;
        read_ok(&f, CB_FMT_AUTO, NULL, &m);
        /* Stretched along x and moved: (0,0,0) -> (1,2,3), x scaled by 3. */
        for (size_t i = 0; i < 4; i++) {
            m.verts[3 * i] = 3 * m.verts[3 * i] + 1;
            m.verts[3 * i + 1] += 2;
            m.verts[3 * i + 2] += 3;
        }
        cb_write_options wo = {CB_WRITE_FACES | CB_WRITE_NORMALS};
        void *data;
        size_t n;
        cb_error err;
        cb_format fmt = glb ? CB_FMT_GLB : CB_FMT_GLTF;
        assert_int_equal(cb_mesh_write_memory_opt(fmt, &m, &wo, &data, &n, &err), CB_OK);
        assert_int_equal(read_exact(data, n, fmt, NULL, &back, &err), CB_OK);
        for (size_t i = 0; i < 12; i++) assert_true(back.verts[i] == m.verts[i]);
        for (size_t i = 0; i < 12; i++) assert_int_equal(back.tris[i], tetra_t[i]);
        cb_mesh_free(&back);
        char *js = glb ? glb_json(data, n) : strndup(data, n);
        for (size_t l = strlen(js); l && js[l - 1] == ' ';) js[--l] = 0;
        /* The JSON is the source's but for min and max (and, in .gltf, the
         * buffer's data). */
        assert_non_null(strstr(js, "\"min\":[1,2,3],\"max\":[4,3,4]}"));
        const char *orig = glb ? FX_GLTF_TETRA_JSON : (const char *)f.d;
        const char *mm = strstr(orig, "\"min\":[0,0,0],\"max\":[1,1,1]");
        size_t head = (size_t)(mm - orig);
        assert_memory_equal(js, orig, head);
        if (glb) {
            assert_string_equal(js + head + strlen("\"min\":[1,2,3],\"max\":[4,3,4]"),
                                mm + strlen("\"min\":[0,0,0],\"max\":[1,1,1]"));
            /* The BIN chunk: positions and normals new, the indices the same. */
            fx_bytes bin;
            fx_gltf_tetra_bin(&bin);
            const unsigned char *b = (const unsigned char *)data + n - 120;
            assert_memory_equal(b + 96, bin.d + 96, 24);
            float nx[12];
            memcpy(nx, b + 48, 48);
            /* Vertex 1 = (4,2,3): faces 0-1-3 ((0,-1,0) ... ) give a unit normal. */
            for (size_t i = 0; i < 4; i++) {
                double l = sqrt((double)nx[3 * i] * nx[3 * i] +
                                (double)nx[3 * i + 1] * nx[3 * i + 1] +
                                (double)nx[3 * i + 2] * nx[3 * i + 2]);
                assert_true(fabs(l - 1) < 1e-6);
            }
            /* Vertex 3 = (1,2,4): its faces' normals are -y, -x and the slanted
             * face (1,3,1)/sqrt(11) now, no longer (1,1,1)/sqrt(3). */
            assert_true(nx[9] != nx[11]);
        }
        free(js);
        free(data);
        cb_mesh_free(&m);
    }
}

static void containers_convert_both_ways_keeping_the_document(void **state)
{
    (void)state;
    for (int glb = 0; glb < 2; glb++) {
        fx_bytes f;
        make(FX_GLTF_TETRA_JSON, glb, &f);
        cb_mesh m, back;
        read_ok(&f, CB_FMT_AUTO, NULL, &m);
        m.verts[0] = 0.25;
        cb_write_options wo = {CB_WRITE_FACES};
        void *data;
        size_t n;
        cb_error err;
        cb_format to = glb ? CB_FMT_GLTF : CB_FMT_GLB;
        assert_int_equal(cb_mesh_write_memory_opt(to, &m, &wo, &data, &n, &err), CB_OK);
        assert_int_equal(cb_format_detect(data, n), to);
        assert_int_equal(read_exact(data, n, to, NULL, &back, &err), CB_OK);
        assert_true(back.verts[0] == 0.25);
        assert_int_equal(back.ntris, 4);
        /* The node and its translation come along. */
        char *js = to == CB_FMT_GLB ? glb_json(data, n) : strndup(data, n);
        assert_non_null(strstr(js, "\"translation\":[5,0,0]"));
        assert_non_null(strstr(js, "\"min\":[0,0,0],\"max\":[1,1,1]"));
        free(js);
        cb_mesh_free(&back);
        free(data);
        cb_mesh_free(&m);
    }
}

static void other_meshes_are_written_as_a_new_gltf(void **state)
{
    (void)state;
    cb_mesh m, back;
    assert_int_equal(fx_tetra(&m), CB_OK);
    m.verts[3] = 0.1; /* not a float: rounded */
    for (int glb = 0; glb < 2; glb++) {
        void *data;
        size_t n;
        cb_error err;
        cb_format fmt = glb ? CB_FMT_GLB : CB_FMT_GLTF;
        assert_int_equal(cb_mesh_write_memory(fmt, &m, &data, &n, &err), CB_OK);
        assert_int_equal(read_exact(data, n, CB_FMT_AUTO, NULL, &back, &err), CB_OK);
        assert_int_equal(back.nverts, 4);
        assert_true(back.verts[3] == (double)0.1f);
        for (size_t i = 0; i < 12; i++) assert_int_equal(back.tris[i], tetra_t[i]);
        cb_mesh_free(&back);
        free(data);
    }
    cb_mesh_free(&m);
    cb_mesh empty = {0};
    void *data;
    size_t n;
    cb_error err;
    assert_int_equal(cb_mesh_write_memory(CB_FMT_GLB, &empty, &data, &n, &err), CB_ERR_INVALID);
}

static void format_names_and_media_types_name_gltf(void **state)
{
    (void)state;
    assert_int_equal(cb_format_from_name("glb"), CB_FMT_GLB);
    assert_int_equal(cb_format_from_name("model/gltf-binary"), CB_FMT_GLB);
    assert_int_equal(cb_format_from_name("model/gltf+json"), CB_FMT_GLTF);
    assert_int_equal(cb_format_from_name("gltf"), CB_FMT_GLTF);
    assert_int_equal(cb_format_from_path("a/b.GLB"), CB_FMT_GLB);
    assert_int_equal(cb_format_from_path("b.gltf"), CB_FMT_GLTF);
    assert_string_equal(cb_format_name(CB_FMT_GLB), "glb");
    assert_string_equal(cb_format_name(CB_FMT_GLTF), "gltf");
    assert_int_equal(cb_format_detect("  {\"asset\":{}}", 15), CB_FMT_GLTF);
    assert_int_equal(cb_format_detect("{\"a\":1}", 7), CB_FMT_AUTO);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(glb_reads_positions_and_indices_of_the_first_primitive),
        cmocka_unit_test(gltf_with_a_base64_data_uri_reads_the_same),
        cmocka_unit_test(an_escaped_data_uri_reads_and_writes_back),
        cmocka_unit_test(index_types_and_non_indexed_primitives_give_the_same_triangles),
        cmocka_unit_test(interleaved_positions_follow_the_byte_stride),
        cmocka_unit_test(required_extensions_that_leave_the_geometry_alone_are_kept),
        cmocka_unit_test(a_mesh_is_chosen_by_name),
        cmocka_unit_test(bad_files_are_refused_with_the_place_and_the_reason),
        cmocka_unit_test(glb_container_errors_name_the_byte),
        cmocka_unit_test(every_truncation_of_a_valid_file_is_an_error_not_a_crash),
        cmocka_unit_test(written_back_unchanged_the_file_is_the_same_bytes),
        cmocka_unit_test(identity_cage_deformation_round_trips_the_positions),
        cmocka_unit_test(a_moved_mesh_gets_new_min_max_and_normals_and_keeps_everything_else),
        cmocka_unit_test(containers_convert_both_ways_keeping_the_document),
        cmocka_unit_test(other_meshes_are_written_as_a_new_gltf),
        cmocka_unit_test(format_names_and_media_types_name_gltf),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
