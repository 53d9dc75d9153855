/* The REST API's bindings: jobs that bind a mesh to a cage, the weights they
 * store (checked against the CPU reference), method parameters and their
 * canonical form, reports, deletion. One daemon for the file
 * (tests/api/harness.h); each test uploads and binds its own objects. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <zstd.h>

#include "api/harness.h"

static void bind_and_fetch(const api_pair *p, const char *method, char binding[80],
                           cb_weights *ref)
{
    char job[64], loc[256];
    assert_int_equal(post_binding(p->mesh_id, p->cage_id, method, "fp64", "{}", job, loc), 202);
    char want[96];
    snprintf(want, sizeof want, "/v1/jobs/%s", job);
    assert_string_equal(loc, want);
    json_t *j = wait_job(job, 60);
    assert_non_null(j);
    assert_string_equal(jstr(j, "state"), "succeeded");
    assert_true(fabs(json_real_value(json_object_get(json_object_get(j, "progress"), "fractio"
                                                                                     "n")) -
                     1) < 1e-12);
    assert_non_null(jstr(j, "started"));
    assert_non_null(jstr(j, "finished"));
    const char *dev = jstr(j, "device");
    assert_true(strcmp(dev, "cpu-fp64") == 0 || strncmp(dev, "opencl-fp64 ", 12) == 0);
    snprintf(binding, 80, "%s", jstr(j, "binding"));
    json_decref(j);

    cb_bind_options o;
    memset(&o, 0, sizeof o);
    o.method = cb_method_from_name(method);
    assert_int_equal(cb_bind_cpu(&p->cage, p->mesh.verts, p->mesh.nverts, &o, ref, NULL),
                     CB_OK);
}

static void bind_job_weights_match_the_cpu_reference(void **state)
{
    (void)state;
    api_pair p;
    pair_setup(&p, __func__);
    const char *methods[2] = {"mvc", "green"};
    for (int mi = 0; mi < 2; mi++) {
        char binding[80];
        cb_weights ref;
        bind_and_fetch(&p, methods[mi], binding, &ref);
        size_t N = ref.npoints, C = ref.ncols;

        resp r = get_weights(binding, "?dtype=f64", NULL);
        assert_int_equal(r.status, 200);
        char shape[64], cl[32];
        snprintf(shape, sizeof shape, "(%zu, %zu)", N, C);
        size_t off = npy_check(r.body, r.len, "<f8", shape);
        assert_int_equal(r.len, off + N * C * 8);
        assert_non_null(header(&r, "Content-Length", cl, sizeof cl));
        assert_int_equal(strtoull(cl, NULL, 10), r.len);
        double maxdiff = 0;
        for (size_t i = 0; i < N * C; i++) {
            double v;
            memcpy(&v, r.body + off + 8 * i, 8);
            maxdiff = fmax(maxdiff, fabs(v - ref.w[i]));
        }
        assert_true(maxdiff < 1e-8);

        /* f32 is the same numbers, rounded. */
        resp r32 = get_weights(binding, "?dtype=f32", NULL);
        assert_int_equal(r32.status, 200);
        size_t off32 = npy_check(r32.body, r32.len, "<f4", shape);
        for (size_t i = 0; i < N * C; i++) {
            float f;
            double d;
            memcpy(&f, r32.body + off32 + 4 * i, 4);
            memcpy(&d, r.body + off + 8 * i, 8);
            assert_true(f == (float)d);
        }
        /* zstd: the same bytes once decompressed. */
        resp rz = get_weights(binding, "?dtype=f32", "Accept-Encoding: zstd");
        char enc[32];
        assert_int_equal(rz.status, 200);
        assert_string_equal(header(&rz, "Content-Encoding", enc, sizeof enc), "zstd");
        char *plain = malloc(r32.len + 16);
        size_t got = ZSTD_decompress(plain, r32.len + 16, rz.body, rz.len);
        assert_false(ZSTD_isError(got));
        assert_int_equal(got, r32.len);
        assert_memory_equal(plain, r32.body, r32.len);
        free(plain);

        if (ref.npsi) {
            resp rp = get_weights(binding, "?dtype=f64&part=psi", NULL);
            snprintf(shape, sizeof shape, "(%zu, %zu)", N, ref.npsi);
            size_t po = npy_check(rp.body, rp.len, "<f8", shape);
            for (size_t i = 0; i < N; i++)
                for (size_t k = 0; k < ref.npsi; k++) {
                    double v;
                    memcpy(&v, rp.body + po + 8 * (i * ref.npsi + k), 8);
                    assert_true(fabs(v - ref.w[i * C + ref.nphi + k]) < 1e-8);
                }
            resp_free(&rp);
        } else {
            resp rp = get_weights(binding, "?part=psi", NULL);
            json_decref(assert_problem(&rp, 422, "no-psi"));
            resp_free(&rp);
        }

        /* numpy.load is the real client. */
        if (access("/usr/bin/python3", X_OK) == 0 && system("/usr/bin/python3 -c 'import "
                                                            "numpy' 2>/dev/null") == 0) {
            char tmp[] = "/tmp/cagebind-w-XXXXXX";
            int fd = mkstemp(tmp);
            assert_true(fd >= 0);
            assert_int_equal(write(fd, r.body, r.len), (ssize_t)r.len);
            close(fd);
            char cmd[512];
            snprintf(cmd, sizeof cmd,
                     "/usr/bin/python3 -c \"import numpy as np, sys; a=np.load('%s'); "
                     "sys.exit(0 if a.shape==(%zu,%zu) and a.dtype==np.float64 and "
                     "abs(a[:, :%zu].sum(axis=1)-1).max()<1e-9 else 1)\"",
                     tmp, N, C, ref.nphi);
            assert_int_equal(system(cmd), 0);
            unlink(tmp);
        }

        /* The same request again points at the binding. */
        char loc[256], want[128];
        assert_int_equal(
            post_binding(p.mesh_id, p.cage_id, methods[mi], "fp64", "{}", NULL, loc), 303);
        snprintf(want, sizeof want, "/v1/bindings/%s", binding);
        assert_string_equal(loc, want);
        char path[160];
        snprintf(path, sizeof path, "/v1/bindings/%s", binding);
        resp rb = http("GET", path, NULL, 0, NULL, NULL);
        assert_int_equal(rb.status, 200);
        json_t *b = body_json(&rb);
        assert_int_equal(json_integer_value(json_object_get(b, "points")), N);
        assert_int_equal(json_integer_value(json_object_get(b, "columns")), C);
        json_t *q = json_object_get(b, "quality");
        assert_true(json_is_object(q));
        json_decref(b);
        resp_free(&rb);
        resp_free(&r);
        resp_free(&r32);
        resp_free(&rz);
        cb_weights_free(&ref);
    }
    pair_free(&p);
}

/* The size of a file, -1 when it cannot be read. */
static long long file_size(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) return -1;
    fseek(f, 0, SEEK_END);
    long long n = ftell(f);
    fclose(f);
    return n;
}

/* An fp32 binding's blob holds its floats (<f4): half the bytes of the
 * fp64 binding's; every download dtype, a byte range of a converted one and
 * a compressed one are the stored values, widened exactly or as stored. */
static void an_fp32_binding_stores_f32_weights_in_half_the_bytes(void **state)
{
    (void)state;
    api_pair p;
    pair_setup(&p, __func__);
    char b32[80], b64[80], path[512];
    bind_done(&p, "green", "fp32", "{}", b32);
    bind_done(&p, "green", "fp64", "{}", b64);
    long long blob_bytes[2];
    const char *ids[2] = {b32, b64};
    for (int i = 0; i < 2; i++) {
        snprintf(path, sizeof path, "/v1/bindings/%s", ids[i]);
        resp r = http("GET", path, NULL, 0, NULL, NULL);
        json_t *o = body_json(&r);
        json_t *w = json_object_get(o, "weights");
        assert_string_equal(jstr(w, "stored_dtype"), i ? "f64" : "f32");
        const char *blob = jstr(o, "weights_blob");
        snprintf(path, sizeof path, "%s/blobs/sha256/%s", api_main.dir, blob + 7);
        blob_bytes[i] = file_size(path);
        assert_int_equal(blob_bytes[i], json_integer_value(json_object_get(w, "bytes")));
        json_decref(o);
        resp_free(&r);
    }
    size_t N = p.mesh.nverts, C = p.cage.nverts + p.cage.ntris;
    resp r32 = get_weights(b32, "?dtype=f32", NULL), r64 = get_weights(b32, "?dtype=f64", NULL);
    assert_int_equal(r32.status, 200);
    assert_int_equal(r64.status, 200);
    char shape[64];
    snprintf(shape, sizeof shape, "(%zu, %zu)", N, C);
    size_t off32 = npy_check(r32.body, r32.len, "<f4", shape),
           off64 = npy_check(r64.body, r64.len, "<f8", shape);
    assert_int_equal(r32.len, off32 + N * C * 4);
    assert_int_equal(r64.len, off64 + N * C * 8);
    /* On disk: the f32 download as it is, header included. */
    assert_int_equal(blob_bytes[0], (long long)r32.len);
    assert_true(blob_bytes[1] - (long long)off64 == 2 * (blob_bytes[0] - (long long)off32));
    const float *f = (const float *)(const void *)(r32.body + off32);
    const double *d = (const double *)(const void *)(r64.body + off64);
    for (size_t i = 0; i < N * C; i++) assert_true(d[i] == (double)f[i]);
    /* A range of the converted download: its bytes, length known up front. */
    char range[64], cr[96];
    snprintf(range, sizeof range, "Range: bytes=%zu-%zu", off64 + 8, off64 + 8 * 7 - 1);
    resp rr = get_weights(b32, "?dtype=f64", range);
    assert_int_equal(rr.status, 206);
    assert_int_equal(rr.len, 8 * 6);
    assert_memory_equal(rr.body, r64.body + off64 + 8, 8 * 6);
    assert_non_null(header(&rr, "Content-Range", cr, sizeof cr));
    char want[96];
    snprintf(want, sizeof want, "bytes %zu-%zu/%zu", off64 + 8, off64 + 8 * 7 - 1, r64.len);
    assert_string_equal(cr, want);
    resp_free(&rr);
    resp rz = get_weights(b32, "?dtype=f64", "Accept-Encoding: zstd");
    assert_int_equal(rz.status, 200);
    char *plain = malloc(r64.len + 16);
    assert_int_equal(ZSTD_decompress(plain, r64.len + 16, rz.body, rz.len), r64.len);
    assert_memory_equal(plain, r64.body, r64.len);
    free(plain);
    resp_free(&rz);
    /* The fp32 binding deforms from its floats: the rest cage gives the
     * mesh back. */
    size_t clen;
    char *ctext = obj_text(&p.cage, &clen);
    snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=obj", b32);
    resp rd = http("POST", path, ctext, clen, "Content-Type: model/obj", NULL);
    assert_int_equal(rd.status, 200);
    cb_mesh got;
    cb_read_options ro;
    memset(&ro, 0, sizeof ro);
    assert_int_equal(cb_mesh_read_memory(rd.body, rd.len, CB_FMT_OBJ, "d", &ro, &got, NULL),
                     CB_OK);
    assert_int_equal(got.nverts, N);
    for (size_t i = 0; i < 3 * N; i++) assert_true(fabs(got.verts[i] - p.mesh.verts[i]) < 1e-5);
    cb_mesh_free(&got);
    resp_free(&rd);
    free(ctext);
    resp_free(&r32);
    resp_free(&r64);
    pair_free(&p);
}

static void an_fp32_binding_is_close_to_the_fp64_reference(void **state)
{
    (void)state;
    api_pair p;
    pair_setup(&p, __func__);
    char job[64];
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "mvc", "fp32", "{}", job, NULL), 202);
    json_t *j = wait_job(job, 60);
    assert_non_null(j);
    assert_string_equal(jstr(j, "state"), "succeeded");
    assert_string_equal(jstr(j, "precision"), "fp32");
    const char *dev = jstr(j, "device");
    assert_true(strcmp(dev, "cpu-fp64") == 0 || strncmp(dev, "opencl-fp32 ", 12) == 0);
    char binding[80];
    snprintf(binding, sizeof binding, "%s", jstr(j, "binding"));
    json_decref(j);
    cb_bind_options o;
    cb_weights ref;
    memset(&o, 0, sizeof o);
    o.method = CB_METHOD_MVC;
    assert_int_equal(cb_bind_cpu(&p.cage, p.mesh.verts, p.mesh.nverts, &o, &ref, NULL), CB_OK);
    resp r = get_weights(binding, "", NULL);
    assert_int_equal(r.status, 200);
    char shape[64];
    snprintf(shape, sizeof shape, "(%zu, %zu)", ref.npoints, ref.ncols);
    size_t off = npy_check(r.body, r.len, "<f8", shape);
    for (size_t i = 0; i < ref.npoints * ref.ncols; i++) {
        double v;
        memcpy(&v, r.body + off + 8 * i, 8);
        assert_true(fabs(v - ref.w[i]) < 1e-4);
    }
    resp_free(&r);
    cb_weights_free(&ref);
    pair_free(&p);
}

/* Binds the pair's mesh to its cage with method/params, waits, checks the weights'
 * rows sum to one, returns the binding's metadata and its weights. */
static json_t *bind_affine(const api_pair *p, const char *method, const char *params,
                           double **wout, size_t *cols)
{
    char job[64];
    assert_int_equal(post_binding(p->mesh_id, p->cage_id, method, "fp64", params, job, NULL),
                     202);
    json_t *j = wait_job(job, 60);
    assert_non_null(j);
    if (strcmp(jstr(j, "state"), "succeeded")) fprintf(stderr, "job: %s\n", json_dumps(j, 0));
    assert_string_equal(jstr(j, "state"), "succeeded");
    char path[200];
    snprintf(path, sizeof path, "/v1/bindings/%s", jstr(j, "binding"));
    json_decref(j);
    resp rb = http("GET", path, NULL, 0, NULL, NULL);
    assert_int_equal(rb.status, 200);
    json_t *b = body_json(&rb);
    resp_free(&rb);
    assert_string_equal(jstr(b, "method"), method);
    size_t N = p->mesh.nverts, C = p->cage.nverts;
    assert_int_equal(json_integer_value(json_object_get(b, "points")), N);
    assert_int_equal(json_integer_value(json_object_get(b, "columns")), C);
    resp r = get_weights(jstr(b, "id"), "", NULL);
    assert_int_equal(r.status, 200);
    char shape[64];
    snprintf(shape, sizeof shape, "(%zu, %zu)", N, C);
    size_t off = npy_check(r.body, r.len, "<f8", shape);
    double *w = malloc(N * C * sizeof *w);
    memcpy(w, r.body + off, N * C * sizeof *w);
    resp_free(&r);
    for (size_t i = 0; i < N; i++) {
        double sum = 0;
        for (size_t c = 0; c < C; c++) sum += w[i * C + c];
        assert_true(fabs(sum - 1) < 1e-9);
    }
    *wout = w;
    *cols = C;
    return b;
}

static void harmonic_and_imvc_bindings_are_partitions_of_unity_with_reports(void **state)
{
    (void)state;
    api_pair p;
    pair_setup(&p, __func__);
    size_t N = p.mesh.nverts, C;
    double *w;
    /* Harmonic at a coarse grid: rows sum to one, the report is stored, and
     * the stored params hold every default. */
    json_t *b = bind_affine(&p, "harmonic", "{\"resolution\":16,\"tolerance\":1e-5}", &w, &C);
    json_t *rep = json_object_get(b, "report");
    assert_true(json_is_object(rep));
    assert_true(json_integer_value(json_array_get(json_object_get(rep, "grid"), 0)) >= 16);
    assert_true(json_integer_value(json_object_get(rep, "cells_interior")) > 0);
    assert_true(json_integer_value(json_object_get(rep, "iterations")) > 0);
    assert_true(json_real_value(json_object_get(rep, "residual")) <= 1e-5);
    json_t *pa = json_object_get(b, "params");
    assert_int_equal(json_integer_value(json_object_get(pa, "resolution")), 16);
    assert_string_equal(jstr(pa, "solver"), "multigrid");
    assert_string_equal(jstr(pa, "boundary"), "subcell");
    assert_string_equal(jstr(pa, "correction"), "exact");
    /* The defaults reproduce the rest pose, with small negative weights at
     * most. */
    for (size_t i = 0; i < N; i++)
        for (int k = 0; k < 3; k++) {
            double x = 0;
            for (size_t c = 0; c < C; c++) x += w[i * C + c] * p.cage.verts[3 * c + k];
            assert_true(fabs(x - p.mesh.verts[3 * i + k]) < 1e-9);
        }
    for (size_t i = 0; i < N * C; i++) assert_true(w[i] >= -1e-2);
    free(w);
    delete_path("bindings", jstr(b, "id"));
    json_decref(b);
    /* The hat boundary keeps harmonic weights in [0, 1] (maximum principle). */
    b = bind_affine(&p, "harmonic",
                    "{\"resolution\":16,\"tolerance\":1e-5,\"boundary\":\"hat\","
                    "\"correction\":\"none\"}",
                    &w, &C);
    for (size_t i = 0; i < N * C; i++) assert_true(w[i] >= -1e-12 && w[i] <= 1 + 1e-12);
    free(w);
    delete_path("bindings", jstr(b, "id"));
    json_decref(b);

    /* IMVC with the exact correction reproduces the points themselves. */
    b = bind_affine(&p, "imvc", "{}", &w, &C);
    rep = json_object_get(b, "report");
    assert_true(json_is_object(rep));
    assert_true(json_real_value(json_object_get(rep, "err_after_max")) < 1e-9);
    assert_string_equal(jstr(json_object_get(b, "params"), "distance"), "edges");
    for (size_t i = 0; i < N; i++)
        for (int k = 0; k < 3; k++) {
            double x = 0;
            for (size_t c = 0; c < C; c++) x += w[i * C + c] * p.cage.verts[3 * c + k];
            assert_true(fabs(x - p.mesh.verts[3 * i + k]) < 1e-9);
        }
    free(w);
    /* {} and the explicit defaults are the same binding. */
    char loc[256], want[160];
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "imvc", "fp64",
                                  "{\"correction\":\"exact\",\"distance\":\"edges\"}", NULL,
                                  loc),
                     303);
    snprintf(want, sizeof want, "/v1/bindings/%s", jstr(b, "id"));
    assert_string_equal(loc, want);
    delete_path("bindings", jstr(b, "id"));
    json_decref(b);
    pair_free(&p);
}

static void harmonic_defaults_and_explicit_defaults_are_one_binding(void **state)
{
    (void)state;
    api_pair p;
    pair_setup(&p, __func__);
    long st1, st2;
    json_t *a = post_binding_json(&p, "harmonic", "{}", &st1, NULL);
    json_t *b = post_binding_json(&p, "harmonic",
                                  "{\"solver\":\"multigrid\",\"tolerance\":1e-6,"
                                  "\"resolution\":64,\"correction\":\"exact\",\"boundary\":"
                                  "\"subcell\"}",
                                  &st2, NULL);
    assert_int_equal(st1, 202);
    assert_true(st2 == 202 || st2 == 303);
    const char *ba = jstr(a, "binding");
    const char *bb = jstr(b, "binding"); /* 202 job and 303 body both carry it */
    assert_non_null(ba);
    assert_non_null(bb);
    assert_string_equal(ba, bb);
    /* A different value is a different binding. */
    long st3;
    json_t *c = post_binding_json(&p, "harmonic", "{\"resolution\":17}", &st3, NULL);
    assert_int_equal(st3, 202);
    assert_string_not_equal(jstr(c, "binding"), ba);
    const char *jobs[2] = {jstr(a, "id"), jstr(c, "id")};
    for (int i = 0; i < 2; i++) {
        char path[128];
        snprintf(path, sizeof path, "/v1/jobs/%s:cancel", jobs[i]);
        resp r = http("POST", path, NULL, 0, NULL, NULL);
        resp_free(&r);
        json_t *j = wait_job(jobs[i], 60);
        assert_non_null(j);
        if (strcmp(jstr(j, "state"), "succeeded") == 0)
            delete_path("bindings", jstr(j, "binding"));
        json_decref(j);
    }
    json_decref(a);
    json_decref(b);
    json_decref(c);
    pair_free(&p);
}

static void a_solver_without_a_device_version_runs_on_the_cpu_and_says_so(void **state)
{
    (void)state;
    api_pair p;
    pair_setup(&p, __func__);
    char job[64];
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "harmonic", "fp64",
                                  "{\"resolution\":16,\"solver\":\"cg\",\"tolerance\":1e-4}",
                                  job, NULL),
                     202);
    json_t *j = wait_job(job, 60);
    assert_non_null(j);
    assert_string_equal(jstr(j, "state"), "succeeded");
    assert_true(strncmp(jstr(j, "device"), "cpu", 3) == 0);
    char path[200];
    snprintf(path, sizeof path, "/v1/bindings/%s", jstr(j, "binding"));
    resp r = http("GET", path, NULL, 0, NULL, NULL);
    json_t *b = body_json(&r);
    assert_false(json_is_true(json_object_get(json_object_get(b, "report"), "on_device")));
    assert_int_equal(
        json_integer_value(json_object_get(json_object_get(b, "report"), "levels")), 1);
    json_decref(b);
    resp_free(&r);
    delete_path("bindings", jstr(j, "binding"));
    json_decref(j);
    pair_free(&p);
}

static void bad_method_params_are_422_naming_the_field(void **state)
{
    (void)state;
    api_pair p;
    pair_setup(&p, __func__);
    static const struct {
        const char *method, *params, *slug, *detail;
    } cases[] = {
        {"harmonic", "{\"resolution\":8}", "bad-parameter",
         "params.resolution must be an integer in 16..256"},
        {"harmonic", "{\"resolution\":257}", "bad-parameter",
         "params.resolution must be an integer in 16..256"},
        {"harmonic", "{\"resolution\":32.5}", "bad-parameter",
         "params.resolution must be an integer in 16..256"},
        {"harmonic", "{\"resolution\":\"64\"}", "bad-parameter",
         "params.resolution must be an integer in 16..256"},
        {"harmonic", "{\"tolerance\":0.5}", "bad-parameter",
         "params.tolerance must be a number in [1e-12, 0.1]"},
        {"harmonic", "{\"tolerance\":0}", "bad-parameter",
         "params.tolerance must be a number in [1e-12, 0.1]"},
        {"harmonic", "{\"solver\":\"sor\"}", "bad-parameter",
         "params.solver must be one of multigrid, cg, jacobi"},
        {"harmonic", "{\"boundary\":1}", "bad-parameter",
         "params.boundary must be one of hat, linear"},
        {"harmonic", "{\"correction\":\"thesis\"}", "bad-parameter",
         "params.correction must be one of none, exact"},
        {"harmonic", "{\"distance\":\"edges\"}", "unknown-parameter", "params.distance"},
        {"imvc", "{\"distance\":\"geodesic\"}", "bad-parameter",
         "params.distance must be one of edges, surface"},
        {"imvc", "{\"correction\":\"none \"}", "bad-parameter",
         "params.correction must be one of exact, thesis, none"},
        {"imvc", "{\"resolution\":64}", "unknown-parameter", "params.resolution"},
        {"mvc", "{\"tol_rel\":2}", "bad-parameter",
         "params.tol_rel must be a number in (0, 1)"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char body[512];
        snprintf(body, sizeof body,
                 "{\"mesh\":\"%s\",\"cage\":\"%s\",\"method\":\"%s\",\"params\":%s}", p.mesh_id,
                 p.cage_id, cases[i].method, cases[i].params);
        resp r = http("POST", "/v1/bindings", body, strlen(body), NULL, NULL);
        json_t *o = assert_problem(&r, 422, cases[i].slug);
        if (!strstr(detail_of(o), cases[i].detail))
            fprintf(stderr, "case %zu: %s\n", i, detail_of(o));
        assert_non_null(strstr(detail_of(o), cases[i].detail));
        json_decref(o);
        resp_free(&r);
    }
    pair_free(&p);
}

/* A cube [-1, 1]^3 of six outward quads, after a comment naming the test. */
static char *quad_cube_obj(const char *name)
{
    char *t = malloc(512);
    assert_non_null(t);
    snprintf(t, 512,
             "# %s\n"
             "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\n"
             "v -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n"
             "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 3 4 8 7\nf 1 5 8 4\nf 2 3 7 6\n",
             name);
    return t;
}

static json_t *get_ok_json(const char *path)
{
    resp r = http("GET", path, NULL, 0, NULL, NULL);
    if (r.status != 200)
        fprintf(stderr, "GET %s: %ld %.*s\n", path, r.status, (int)r.len, r.body);
    assert_int_equal(r.status, 200);
    json_t *o = body_json(&r);
    assert_non_null(o);
    resp_free(&r);
    return o;
}

static void the_sidecar_route_serves_the_local_sidecar_with_the_cage_as_bound(void **state)
{
    (void)state;
    api_pair p;
    pair_setup(&p, __func__);
    char *qcage = quad_cube_obj(__func__), cage_id[80], job[64], path[256];
    upload("/v1/cages", qcage, strlen(qcage), 201, cage_id);
    assert_int_equal(post_binding(p.mesh_id, cage_id, "green", "fp64", "{}", job, NULL), 202);
    json_t *j = wait_job(job, 60);
    assert_non_null(j);
    assert_string_equal(jstr(j, "state"), "succeeded");
    char binding[80];
    snprintf(binding, sizeof binding, "%s", jstr(j, "binding"));
    json_decref(j);

    snprintf(path, sizeof path, "/v1/bindings/%s/sidecar", binding);
    json_t *sc = get_ok_json(path);
    assert_string_equal(jstr(sc, "format"), "cagebind-weights");
    assert_int_equal(json_integer_value(json_object_get(sc, "format_version")), 2);
    assert_string_equal(jstr(sc, "version"), CB_VERSION);
    assert_int_equal(json_integer_value(json_object_get(sc, "weights_version")),
                     CB_WEIGHTS_VERSION);
    assert_string_equal(jstr(sc, "binding"), binding);
    assert_string_equal(jstr(sc, "method"), "green");
    assert_string_equal(jstr(sc, "precision"), "fp64");
    const char *engine = jstr(sc, "engine");
    assert_true(strcmp(engine, "cpu-fp64") == 0 || strcmp(engine, "opencl-fp64") == 0);
    assert_true(json_is_object(json_object_get(sc, "params")));
    assert_string_equal(jstr(sc, "dtype"), "float64");
    assert_int_equal(json_integer_value(json_object_get(sc, "points")), p.mesh.nverts);
    assert_string_equal(jstr(json_object_get(sc, "mesh"), "sha256"), p.mesh_id);
    assert_true(json_is_object(json_object_get(sc, "quality")));
    assert_true(json_is_object(json_object_get(sc, "cage_report")));
    assert_null(json_object_get(sc, "server"));
    /* The cage as bound: its 8 vertices and the 12 triangles the server made
     * of its quads, the ones the psi columns follow. */
    json_t *cage = json_object_get(sc, "cage");
    assert_string_equal(jstr(cage, "sha256"), cage_id);
    cb_mesh local;
    cb_cage_report rep;
    assert_int_equal(
        cb_mesh_read_memory(qcage, strlen(qcage), CB_FMT_OBJ, "q", NULL, &local, NULL), CB_OK);
    assert_int_equal(cb_cage_check(&local, NULL, &rep, NULL), CB_OK);
    json_t *tv = json_object_get(cage, "vertices"), *tt = json_object_get(cage, "triangles");
    assert_int_equal(json_array_size(tv), 8);
    assert_int_equal(json_array_size(tt), 12);
    for (size_t t = 0; t < 12; t++)
        for (size_t k = 0; k < 3; k++)
            assert_int_equal(json_integer_value(json_array_get(json_array_get(tt, t), k)),
                             local.tris[3 * t + k]);
    json_t *cols = json_object_get(sc, "columns");
    assert_int_equal(json_integer_value(json_object_get(cols, "phi")), 8);
    assert_int_equal(json_integer_value(json_object_get(cols, "psi")), 12);
    /* Green's rest-pose stretch terms: every half of a 2 x 2 face has area 2,
     * and its two edges from the first corner are a side (length 2) and a
     * side or a diagonal. */
    json_t *g = json_object_get(sc, "green");
    json_t *area = json_object_get(g, "rest_area"), *gram = json_object_get(g, "rest_gram");
    assert_int_equal(json_array_size(area), 12);
    assert_int_equal(json_array_size(gram), 12);
    for (size_t t = 0; t < 12; t++) {
        assert_true(fabs(json_real_value(json_array_get(area, t)) - 2) < 1e-12);
        json_t *gt = json_array_get(gram, t);
        double uu = json_real_value(json_array_get(gt, 0));
        double uv = json_real_value(json_array_get(gt, 1));
        double vv = json_real_value(json_array_get(gt, 2));
        assert_true(fabs(uu * vv - uv * uv - 16) < 1e-9); /* |u x v|^2 = (2A)^2 */
    }
    /* It is a sidecar as cagebind reads it. */
    char *text = json_dumps(sc, JSON_COMPACT);
    char file[128];
    snprintf(file, sizeof file, "/tmp/cb-sidecar-%d.json", (int)getpid());
    assert_int_equal(cb_sidecar_write_json(file, text, NULL), CB_OK);
    cb_mesh back;
    cb_method m;
    size_t np, nc, nf;
    char mh[72], ch[72];
    assert_int_equal(cb_sidecar_read(file, &m, &np, &nc, &nf, &back, mh, ch, NULL), CB_OK);
    assert_int_equal(m, CB_METHOD_GREEN);
    assert_int_equal(nf, 12);
    assert_memory_equal(back.tris, local.tris, 36 * sizeof(uint32_t));
    assert_string_equal(ch, cage_id);
    unlink(file);
    cb_mesh_free(&back);
    free(text);
    json_decref(sc);

    /* ?dtype= describes the weights as downloaded; a bad one is a 400. */
    snprintf(path, sizeof path, "/v1/bindings/%s/sidecar?dtype=f32", binding);
    sc = get_ok_json(path);
    assert_string_equal(jstr(sc, "dtype"), "float32");
    json_decref(sc);
    snprintf(path, sizeof path, "/v1/bindings/%s/sidecar?dtype=f16", binding);
    resp r = http("GET", path, NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 400, "bad-parameter"));
    resp_free(&r);
    /* Its ETag answers a conditional GET. */
    snprintf(path, sizeof path, "/v1/bindings/%s/sidecar", binding);
    r = http("GET", path, NULL, 0, NULL, NULL);
    char etag[200], inm[240];
    assert_non_null(header(&r, "ETag", etag, sizeof etag));
    resp_free(&r);
    snprintf(inm, sizeof inm, "If-None-Match: %s", etag);
    r = http("GET", path, NULL, 0, inm, NULL);
    assert_int_equal(r.status, 304);
    resp_free(&r);
    r = http("GET",
             "/v1/bindings/"
             "sha256:0000000000000000000000000000000000000000000000000000000000000000"
             "/sidecar",
             NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 404, "not-found"));
    resp_free(&r);
    delete_path("bindings", binding);
    cb_mesh_free(&local);
    free(qcage);
    pair_free(&p);
}

static void a_binding_without_precision_is_fp32_and_names_its_engine_and_version(void **state)
{
    (void)state;
    api_pair p;
    pair_setup(&p, __func__);
    long st;
    json_t *job = post_binding_json(&p, "mvc", "{}", &st, NULL);
    assert_int_equal(st, 202);
    assert_string_equal(jstr(job, "precision"), "fp32");
    json_t *j = wait_job(jstr(job, "id"), 60);
    assert_non_null(j);
    assert_string_equal(jstr(j, "state"), "succeeded");
    char path[160];
    snprintf(path, sizeof path, "/v1/bindings/%s", jstr(j, "binding"));
    json_t *b = get_ok_json(path);
    assert_string_equal(jstr(b, "precision"), "fp32");
    const char *engine = jstr(b, "engine");
    assert_true(strcmp(engine, "cpu-fp64") == 0 || strcmp(engine, "opencl-fp32") == 0);
    assert_string_equal(jstr(b, "version"), CB_VERSION);
    /* The device names the same engine first. */
    assert_int_equal(strncmp(jstr(b, "device"), engine, strlen(engine)), 0);
    delete_path("bindings", jstr(b, "id"));
    json_decref(b);
    json_decref(j);
    json_decref(job);
    pair_free(&p);
}

static void upload_as(const char *text, size_t len, const char *ctype, const char *route,
                      char id[80], char geometry[80])
{
    char h[96];
    snprintf(h, sizeof h, "Content-Type: %s", ctype);
    resp r = http("POST", route, text, len, h, NULL);
    assert_int_equal(r.status, 201);
    json_t *o = body_json(&r);
    snprintf(id, 80, "%s", jstr(o, "id"));
    snprintf(geometry, 80, "%s", jstr(o, "geometry"));
    json_decref(o);
    resp_free(&r);
}

/* Binding ids hash the geometry: the same positions (and for a cage the
 * same polygons) in another file, another format, with a comment, are the
 * same binding; the uploads keep their file ids. */
static void the_same_geometry_in_another_file_is_the_same_binding(void **state)
{
    (void)state;
    api_pair p;
    pair_make(&p, __func__);
    char mesh[3][80], mgeo[3][80], cage[2][80], cgeo[2][80];
    upload_as(p.mesh_obj, p.mesh_len, "model/obj", "/v1/meshes", mesh[0], mgeo[0]);
    upload_as(p.cage_obj, p.cage_len, "model/obj", "/v1/cages", cage[0], cgeo[0]);
    /* The same OBJ with one more comment line. */
    size_t n = p.mesh_len + 17;
    char *commented = malloc(n + 1);
    assert_non_null(commented);
    snprintf(commented, n + 1, "# exported again\n%s", p.mesh_obj);
    upload_as(commented, strlen(commented), "model/obj", "/v1/meshes", mesh[1], mgeo[1]);
    /* The mesh as ASCII PLY (doubles written to round trip) and the cage as
     * OFF. */
    char *ply = NULL, *off = NULL;
    size_t plen = 0, olen = 0;
    FILE *f = open_memstream(&ply, &plen);
    fprintf(f,
            "ply\nformat ascii 1.0\nelement vertex %zu\nproperty double x\nproperty double y\n"
            "property double z\nelement face %zu\nproperty list uchar int vertex_indices\n"
            "end_header\n",
            p.mesh.nverts, p.mesh.ntris);
    for (size_t i = 0; i < p.mesh.nverts; i++)
        fprintf(f, "%.17g %.17g %.17g\n", p.mesh.verts[3 * i], p.mesh.verts[3 * i + 1],
                p.mesh.verts[3 * i + 2]);
    for (size_t t = 0; t < p.mesh.ntris; t++)
        fprintf(f, "3 %u %u %u\n", p.mesh.tris[3 * t], p.mesh.tris[3 * t + 1],
                p.mesh.tris[3 * t + 2]);
    fclose(f);
    f = open_memstream(&off, &olen);
    fprintf(f, "OFF\n# %s\n%zu %zu 0\n", __func__, p.cage.nverts, p.cage.ntris);
    for (size_t i = 0; i < p.cage.nverts; i++)
        fprintf(f, "%.17g %.17g %.17g\n", p.cage.verts[3 * i], p.cage.verts[3 * i + 1],
                p.cage.verts[3 * i + 2]);
    for (size_t t = 0; t < p.cage.ntris; t++)
        fprintf(f, "3 %u %u %u\n", p.cage.tris[3 * t], p.cage.tris[3 * t + 1],
                p.cage.tris[3 * t + 2]);
    fclose(f);
    upload_as(ply, plen, "application/ply", "/v1/meshes", mesh[2], mgeo[2]);
    upload_as(off, olen, "model/x-off", "/v1/cages", cage[1], cgeo[1]);
    for (int i = 1; i < 3; i++) {
        assert_string_not_equal(mesh[i], mesh[0]);
        assert_string_equal(mgeo[i], mgeo[0]);
    }
    assert_string_not_equal(cage[1], cage[0]);
    assert_string_equal(cgeo[1], cgeo[0]);
    assert_string_not_equal(mgeo[0], cgeo[0]);

    char job[64], loc[256], want[160], binding[80];
    assert_int_equal(post_binding(mesh[0], cage[0], "mvc", "fp64", "{}", job, NULL), 202);
    json_t *j = wait_job(job, 60);
    assert_non_null(j);
    assert_string_equal(jstr(j, "state"), "succeeded");
    snprintf(binding, sizeof binding, "%s", jstr(j, "binding"));
    json_decref(j);
    snprintf(want, sizeof want, "/v1/bindings/%s", binding);
    for (int mi = 0; mi < 3; mi++)
        for (int ci = 0; ci < 2; ci++) {
            if (mi + ci == 0) continue;
            assert_int_equal(post_binding(mesh[mi], cage[ci], "mvc", "fp64", "{}", NULL, loc),
                             303);
            assert_string_equal(loc, want);
        }
    json_t *b = get_ok_json(want);
    assert_string_equal(jstr(b, "mesh"), mesh[0]);
    json_decref(b);
    /* The cage's polygons in another order are another cage: another
     * binding. */
    char *rev = NULL;
    size_t rlen = 0;
    f = open_memstream(&rev, &rlen);
    fprintf(f, "# %s reversed\n", __func__);
    for (size_t i = 0; i < p.cage.nverts; i++)
        fprintf(f, "v %.17g %.17g %.17g\n", p.cage.verts[3 * i], p.cage.verts[3 * i + 1],
                p.cage.verts[3 * i + 2]);
    for (size_t t = p.cage.ntris; t-- > 0;)
        fprintf(f, "f %u %u %u\n", p.cage.tris[3 * t] + 1, p.cage.tris[3 * t + 1] + 1,
                p.cage.tris[3 * t + 2] + 1);
    fclose(f);
    char rcage[80], rgeo[80];
    upload_as(rev, rlen, "model/obj", "/v1/cages", rcage, rgeo);
    assert_string_not_equal(rgeo, cgeo[0]);
    assert_int_equal(post_binding(mesh[0], rcage, "mvc", "fp64", "{}", job, NULL), 202);
    j = wait_job(job, 60);
    assert_non_null(j);
    assert_string_not_equal(jstr(j, "binding"), binding);
    if (strcmp(jstr(j, "state"), "succeeded") == 0) delete_path("bindings", jstr(j, "binding"));
    json_decref(j);
    delete_path("bindings", binding);
    free(rev);
    free(commented);
    free(ply);
    free(off);
    pair_free(&p);
}

static void deleting_bindings_frees_their_mesh(void **state)
{
    (void)state;
    api_pair p;
    pair_setup(&p, __func__);
    const char *methods[3] = {"mvc", "green", "mvc"}, *precs[3] = {"fp64", "fp64", "fp32"};
    char path[256], loc[256], binding[80];
    for (int i = 0; i < 3; i++) /* the three bindings it deletes */
        bind_done(&p, methods[i], precs[i], "{}", binding);
    for (int i = 0; i < 3; i++) {
        if (i == 2) { /* the fp32 binding still holds the mesh */
            snprintf(path, sizeof path, "/v1/meshes/%s", p.mesh_id);
            resp r = http("DELETE", path, NULL, 0, NULL, NULL);
            json_t *o = assert_problem(&r, 409, "in-use");
            json_decref(o);
            resp_free(&r);
        }
        assert_int_equal(
            post_binding(p.mesh_id, p.cage_id, methods[i], precs[i], "{}", NULL, loc), 303);
        snprintf(path, sizeof path, "%s", loc);
        resp r = http("DELETE", path, NULL, 0, NULL, NULL);
        assert_int_equal(r.status, 204);
        resp_free(&r);
        r = http("GET", path, NULL, 0, NULL, NULL);
        json_decref(assert_problem(&r, 404, "not-found"));
        resp_free(&r);
    }
    snprintf(path, sizeof path, "/v1/meshes/%s", p.mesh_id);
    resp r = http("DELETE", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 204);
    resp_free(&r);
    r = http("HEAD", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 404);
    resp_free(&r);
    pair_free(&p);
}

/* Ids of the bindings GET path lists (all pages of limit items). */
static json_t *binding_ids(const char *path, size_t limit)
{
    json_t *all = list_all(path, "bindings", limit), *ids = json_array();
    for (size_t i = 0; i < json_array_size(all); i++)
        json_array_append_new(ids, json_string(jstr(json_array_get(all, i), "id")));
    json_decref(all);
    return ids;
}

static int has_id(json_t *ids, const char *id)
{
    for (size_t i = 0; i < json_array_size(ids); i++)
        if (strcmp(json_string_value(json_array_get(ids, i)), id) == 0) return 1;
    return 0;
}

static void bindings_list_filters_by_mesh_cage_and_method(void **state)
{
    (void)state;
    api_pair p, q;
    pair_setup(&p, __func__);
    /* q: the same cage, another mesh: one more point (bindings are named
     * by geometry, so a mere comment would give the same ones). */
    q = p;
    char *text = malloc(p.mesh_len + 16);
    memcpy(text, p.mesh_obj, p.mesh_len);
    memcpy(text + p.mesh_len, "\nv 0 0 0\n", 9);
    upload("/v1/meshes", text, p.mesh_len + 9, 201, q.mesh_id);
    free(text);
    char mvc[80], green[80], other[80];
    bind_done(&p, "mvc", "fp64", "{}", mvc);
    bind_done(&p, "green", "fp64", "{}", green);
    bind_done(&q, "mvc", "fp64", "{}", other);

    char path[512];
    snprintf(path, sizeof path, "/v1/bindings?mesh=%s", p.mesh_id);
    json_t *ids = binding_ids(path, 50);
    assert_int_equal(json_array_size(ids), 2);
    assert_true(has_id(ids, mvc) && has_id(ids, green));
    json_decref(ids);
    snprintf(path, sizeof path, "/v1/bindings?mesh=%s&method=green", p.mesh_id);
    ids = binding_ids(path, 50);
    assert_int_equal(json_array_size(ids), 1);
    assert_true(has_id(ids, green));
    json_decref(ids);
    /* Pages of one keep the filter in their next links. */
    snprintf(path, sizeof path, "/v1/bindings?limit=1&cage=%s", p.cage_id);
    ids = binding_ids(path, 1);
    assert_int_equal(json_array_size(ids), 3);
    assert_string_equal(json_string_value(json_array_get(ids, 0)), mvc);
    assert_string_equal(json_string_value(json_array_get(ids, 2)), other);
    json_decref(ids);
    snprintf(path, sizeof path, "/v1/bindings?cage=%s&method=mvc&mesh=%s", p.cage_id,
             q.mesh_id);
    ids = binding_ids(path, 50);
    assert_int_equal(json_array_size(ids), 1);
    assert_true(has_id(ids, other));
    json_decref(ids);
    /* Unfiltered, every one is there, with the metadata GET answers. */
    json_t *all = list_all("/v1/bindings?limit=3", "bindings", 3);
    long at = index_of(all, green);
    assert_true(at >= 0 && index_of(all, mvc) >= 0 && index_of(all, other) >= 0);
    assert_string_equal(jstr(json_array_get(all, (size_t)at), "method"), "green");
    assert_non_null(json_object_get(json_array_get(all, (size_t)at), "quality"));
    json_decref(all);

    /* An unknown method, a malformed id or cursor is a 400 naming it. */
    resp r = http("GET", "/v1/bindings?method=spline", NULL, 0, NULL, NULL);
    json_t *o = assert_problem(&r, 400, "bad-parameter");
    assert_non_null(strstr(detail_of(o), "method=spline"));
    assert_non_null(strstr(detail_of(o), "mvc, green, harmonic, imvc, qmvc"));
    json_decref(o);
    resp_free(&r);
    r = http("GET", "/v1/bindings?mesh=cube.obj", NULL, 0, NULL, NULL);
    o = assert_problem(&r, 400, "bad-parameter");
    assert_non_null(strstr(detail_of(o), "mesh=cube.obj"));
    json_decref(o);
    resp_free(&r);
    snprintf(path, sizeof path, "/v1/bindings?after=%s", p.mesh_id);
    r = http("GET", path, NULL, 0, NULL, NULL);
    o = assert_problem(&r, 400, "bad-parameter");
    assert_non_null(strstr(detail_of(o), "no such binding"));
    json_decref(o);
    resp_free(&r);
    /* A well-formed id that nothing uses lists nothing. */
    snprintf(path, sizeof path, "/v1/bindings?cage=sha256:%064d", 0);
    ids = binding_ids(path, 50);
    assert_int_equal(json_array_size(ids), 0);
    json_decref(ids);
    pair_free(&p);
}

int main(void)
{
    api_init();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(bind_job_weights_match_the_cpu_reference),
        cmocka_unit_test(an_fp32_binding_is_close_to_the_fp64_reference),
        cmocka_unit_test(the_sidecar_route_serves_the_local_sidecar_with_the_cage_as_bound),
        cmocka_unit_test(a_binding_without_precision_is_fp32_and_names_its_engine_and_version),
        cmocka_unit_test(the_same_geometry_in_another_file_is_the_same_binding),
        cmocka_unit_test(harmonic_and_imvc_bindings_are_partitions_of_unity_with_reports),
        cmocka_unit_test(harmonic_defaults_and_explicit_defaults_are_one_binding),
        cmocka_unit_test(a_solver_without_a_device_version_runs_on_the_cpu_and_says_so),
        cmocka_unit_test(bad_method_params_are_422_naming_the_field),
        cmocka_unit_test(deleting_bindings_frees_their_mesh),
        cmocka_unit_test(bindings_list_filters_by_mesh_cage_and_method),
        cmocka_unit_test(an_fp32_binding_stores_f32_weights_in_half_the_bytes),
    };
    int failed = cmocka_run_group_tests_name("api_bindings", tests, api_main_setup,
                                             api_main_teardown);
    api_done();
    return failed;
}
