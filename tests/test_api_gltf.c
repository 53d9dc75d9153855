/* glTF through the REST API: a .glb model and a .gltf cage uploaded (sniffed
 * or declared), bound, and deformed into a GLB whose positions are W V' and
 * whose other bytes are the upload's; conversions by ?format= (an OBJ model
 * into a new GLB too); a glTF the
 * reader refuses answers 422 with the reader's message. One daemon for the
 * file (tests/api/harness.h). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api/harness.h"
#include "fixtures.h"

static void *write_as(cb_format fmt, const cb_mesh *m, size_t *n)
{
    void *d;
    cb_error err;
    assert_int_equal(cb_mesh_write_memory(fmt, m, &d, n, &err), CB_OK);
    return d;
}

static void upload_as(const char *route, const void *d, size_t n, const char *ctype,
                      long expect, char id[80])
{
    resp r = http("POST", route, d, n, ctype, NULL);
    if (r.status != expect)
        fprintf(stderr, "upload %s: %ld %.*s\n", route, r.status, (int)r.len, r.body);
    assert_int_equal(r.status, expect);
    json_t *o = body_json(&r);
    snprintf(id, 80, "%s", json_string_value(json_object_get(o, "id")));
    json_decref(o);
    resp_free(&r);
}

static void a_glb_model_deforms_into_a_glb_with_positions_w_times_the_cage(void **state)
{
    (void)state;
    api_pair p;
    pair_make(&p, __func__);
    size_t gn, cn;
    void *glb = write_as(CB_FMT_GLB, &p.mesh, &gn);
    void *gltf = write_as(CB_FMT_GLTF, &p.cage, &cn);
    /* The model sniffed (no Content-Type), the cage declared. */
    upload_as("/v1/meshes", glb, gn, NULL, 201, p.mesh_id);
    upload_as("/v1/cages", gltf, cn, "Content-Type: model/gltf+json", 201, p.cage_id);
    char path[512];
    snprintf(path, sizeof path, "/v1/meshes/%s", p.mesh_id);
    resp r = http("GET", path, NULL, 0, NULL, NULL);
    json_t *o = body_json(&r);
    assert_string_equal(jstr(o, "format"), "glb");
    assert_string_equal(jstr(o, "content_type"), "model/gltf-binary");
    json_decref(o);
    resp_free(&r);

    char binding[80];
    bind_done(&p, "mvc", "fp64", "{}", binding);
    /* The weights, to compute W V' here. */
    r = get_weights(binding, "?dtype=f64", NULL);
    assert_int_equal(r.status, 200);
    size_t N = p.mesh.nverts, C = p.cage.nverts;
    char sh[64];
    snprintf(sh, sizeof sh, "(%zu, %zu)", N, C);
    size_t off = npy_check(r.body, r.len, "<f8", sh);
    double *W = malloc(N * C * sizeof *W);
    memcpy(W, r.body + off, N * C * sizeof *W);
    resp_free(&r);

    /* A deformed cage: stretched along x, twisted a little. */
    double *def = malloc(3 * C * sizeof *def);
    for (size_t j = 0; j < C; j++) {
        const double *v = p.cage.verts + 3 * j;
        def[3 * j] = 1.5 * v[0] + 0.1 * v[2];
        def[3 * j + 1] = v[1] - 0.2 * v[0];
        def[3 * j + 2] = v[2] + 0.25;
    }
    cb_mesh dm = p.cage;
    dm.verts = def;
    size_t dlen;
    char *dtext = obj_text(&dm, &dlen);
    snprintf(path, sizeof path, "/v1/bindings/%s/deform", binding);
    r = http("POST", path, dtext, dlen, "Content-Type: model/obj", NULL);
    assert_int_equal(r.status, 200);
    char ct[64];
    assert_non_null(header(&r, "Content-Type", ct, sizeof ct));
    assert_string_equal(ct, "model/gltf-binary");
    cb_mesh out;
    cb_error err;
    assert_int_equal(
        cb_mesh_read_memory(r.body, r.len, CB_FMT_AUTO, "deformed.glb", NULL, &out, &err),
        CB_OK);
    assert_int_equal(out.nverts, N);
    assert_memory_equal(out.tris, p.mesh.tris, 3 * p.mesh.ntris * sizeof *out.tris);
    double diag = cb_mesh_diagonal(&p.mesh), worst = 0;
    for (size_t i = 0; i < N; i++)
        for (int k = 0; k < 3; k++) {
            double want = 0;
            for (size_t j = 0; j < C; j++) want += W[i * C + j] * def[3 * j + (size_t)k];
            double d = fabs(out.verts[3 * i + (size_t)k] - want);
            if (d > worst) worst = d;
        }
    assert_true(worst <= 1e-6 * diag);
    /* The same file but for the positions' min / max in the JSON and the
     * positions themselves (the first bufferView of the BIN chunk, which
     * ends the file). */
    const unsigned char *a = (const unsigned char *)r.body, *b = glb;
    size_t blen = 12 * N + 12 * p.mesh.ntris, abin = r.len - blen, bbin = gn - blen;
    assert_memory_equal(a, b, 8);
    assert_memory_equal(a + abin - 8, b + bbin - 8, 8);
    assert_memory_equal(a + abin + 12 * N, b + bbin + 12 * N, 12 * p.mesh.ntris);
    assert_memory_not_equal(a + abin, b + bbin, 12 * N);
    cb_mesh_free(&out);
    resp_free(&r);

    /* ?format= converts: .gltf, and OBJ with the triangles. */
    snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=gltf", binding);
    r = http("POST", path, dtext, dlen, "Content-Type: model/obj", NULL);
    assert_int_equal(r.status, 200);
    assert_string_equal(header(&r, "Content-Type", ct, sizeof ct), "model/gltf+json");
    assert_int_equal(cb_format_detect(r.body, r.len), CB_FMT_GLTF);
    resp_free(&r);
    snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=obj", binding);
    r = http("POST", path, dtext, dlen, "Content-Type: model/obj", NULL);
    assert_int_equal(r.status, 200);
    assert_int_equal(cb_mesh_read_memory(r.body, r.len, CB_FMT_OBJ, "d.obj", NULL, &out, &err),
                     CB_OK);
    assert_int_equal(out.ntris, p.mesh.ntris);
    cb_mesh_free(&out);
    resp_free(&r);
    /* The deformed cage may be a glTF too. */
    size_t dgn;
    void *dglb = write_as(CB_FMT_GLB, &dm, &dgn);
    snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=npy", binding);
    r = http("POST", path, dglb, dgn, "Content-Type: model/gltf-binary", NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);

    free(dglb);
    free(dtext);
    free(def);
    free(W);
    free(glb);
    free(gltf);
    pair_free(&p);
}

static void a_gltf_the_reader_refuses_is_422_with_its_reason(void **state)
{
    (void)state;
    fx_bytes bin, f;
    fx_gltf_tetra_bin(&bin);
    char json[4096];
    snprintf(json, sizeof json, "%s", FX_GLTF_TETRA_JSON);
    char *at = strstr(json, "{\"byteLength\":120}");
    assert_non_null(at);
    snprintf(at, sizeof json - (size_t)(at - json), "%s",
             "{\"byteLength\":120,\"uri\":\"t.bin\"}]}");
    fx_gltf(json, NULL, 0, 0, &f);
    resp r = http("POST", "/v1/meshes", f.d, f.n, "Content-Type: model/gltf+json", NULL);
    json_t *o = assert_problem(&r, 422, "mesh-parse");
    assert_non_null(strstr(detail_of(o), "upload.gltf: buffers[0].uri: external files are not "
                                         "supported"));
    json_decref(o);
    resp_free(&r);
    /* Declared GLB, but not one. */
    r = http("POST", "/v1/meshes", f.d, f.n, "Content-Type: model/gltf-binary", NULL);
    o = assert_problem(&r, 422, "mesh-parse");
    assert_non_null(strstr(detail_of(o), "not a GLB file"));
    json_decref(o);
    resp_free(&r);
    /* ?format=glb is known. */
    r = http("POST", "/v1/meshes?format=fbx", f.d, f.n, NULL, NULL);
    o = assert_problem(&r, 422, "unknown-format");
    assert_non_null(strstr(detail_of(o), "obj, off, ply, stl, gltf, glb"));
    json_decref(o);
    resp_free(&r);
}

static void an_obj_model_deforms_into_a_new_glb_on_request(void **state)
{
    (void)state;
    api_pair p;
    pair_setup(&p, __func__);
    char binding[80], path[512];
    bind_done(&p, "mvc", "fp64", "{}", binding);
    /* The cage moved by (1, 2, 3): MVC moves every point with it. */
    cb_mesh dm = p.cage;
    double *def = malloc(3 * p.cage.nverts * sizeof *def);
    for (size_t i = 0; i < 3 * p.cage.nverts; i++)
        def[i] = p.cage.verts[i] + (double)(i % 3 + 1);
    dm.verts = def;
    size_t dlen;
    char *dtext = obj_text(&dm, &dlen);
    snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=glb", binding);
    resp r = http("POST", path, dtext, dlen, "Content-Type: model/obj", NULL);
    assert_int_equal(r.status, 200);
    char ct[64];
    assert_string_equal(header(&r, "Content-Type", ct, sizeof ct), "model/gltf-binary");
    cb_mesh out;
    cb_error err;
    assert_int_equal(cb_mesh_read_memory(r.body, r.len, CB_FMT_GLB, "d.glb", NULL, &out, &err),
                     CB_OK);
    assert_int_equal(out.nverts, p.mesh.nverts);
    assert_memory_equal(out.tris, p.mesh.tris, 3 * p.mesh.ntris * sizeof *out.tris);
    for (size_t i = 0; i < 3 * out.nverts; i++)
        assert_true(fabs(out.verts[i] - (p.mesh.verts[i] + (double)(i % 3 + 1))) < 1e-6);
    cb_mesh_free(&out);
    resp_free(&r);
    snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=fbx", binding);
    r = http("POST", path, dtext, dlen, "Content-Type: model/obj", NULL);
    json_t *o = assert_problem(&r, 400, "bad-parameter");
    assert_non_null(strstr(detail_of(o), "expected obj, off, ply, gltf, glb or npy"));
    json_decref(o);
    resp_free(&r);
    free(dtext);
    free(def);
    pair_free(&p);
}

int main(void)
{
    api_init();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(a_glb_model_deforms_into_a_glb_with_positions_w_times_the_cage),
        cmocka_unit_test(an_obj_model_deforms_into_a_new_glb_on_request),
        cmocka_unit_test(a_gltf_the_reader_refuses_is_422_with_its_reason),
    };
    int failed = cmocka_run_group_tests_name("api_gltf", tests, api_main_setup,
                                             api_main_teardown);
    api_done();
    return failed;
}
