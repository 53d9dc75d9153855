/* The REST API, end to end: a real daemon (cbd_server_start on port 0 with a
 * fresh data directory) driven over loopback with libcurl. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <curl/curl.h>
#include <dirent.h>
#include <jansson.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include <zstd.h>

#include "../server/cbd.h"
#include "fixtures.h"

#if defined(__SANITIZE_ADDRESS__)
/* LLVM inside the OpenCL stack (PoCL) replaces a worker thread's alternate
 * signal stack; ASan then fails to unmap its own when the thread exits. */
const char *__asan_default_options(void);
const char *__asan_default_options(void)
{
    return "use_sigaltstack=0";
}
#endif

/* ------------------------------------------------------------------ HTTP */

typedef struct resp {
    long status;
    char *body;
    size_t len;
    char *hdrs;
    size_t hlen;
    int curl_rc;
} resp;

typedef struct buf { char *p; size_t n; } buf;

static size_t on_data(char *p, size_t sz, size_t n, void *user)
{
    buf *b = user;
    size_t k = sz * n;
    char *q = realloc(b->p, b->n + k + 1);
    if (!q)
        return 0;
    memcpy(q + b->n, p, k);
    b->p = q;
    b->n += k;
    b->p[b->n] = 0;
    return k;
}

/* Base URL of the server under test; set before any client thread starts. */
static char g_base[64];

static resp http(const char *method, const char *path, const void *body, size_t len,
                 const char *h1, const char *h2)
{
    resp r;
    memset(&r, 0, sizeof r);
    buf b = {0}, h = {0};
    char url[512];
    snprintf(url, sizeof url, "%s%s", g_base, path);
    CURL *c = curl_easy_init();
    struct curl_slist *hl = NULL;
    if (!(h1 && strncmp(h1, "Expect", 6) == 0))
        hl = curl_slist_append(hl, "Expect:"); /* no 100-continue round trip */
    if (h1)
        hl = curl_slist_append(hl, h1);
    if (h2)
        hl = curl_slist_append(hl, h2);
    curl_easy_setopt(c, CURLOPT_URL, url);
    curl_easy_setopt(c, CURLOPT_CUSTOMREQUEST, method);
    if (strcmp(method, "HEAD") == 0)
        curl_easy_setopt(c, CURLOPT_NOBODY, 1L);
    if (body) {
        curl_easy_setopt(c, CURLOPT_POSTFIELDS, body);
        curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE_LARGE, (curl_off_t)len);
    }
    curl_easy_setopt(c, CURLOPT_HTTPHEADER, hl);
    curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, on_data);
    curl_easy_setopt(c, CURLOPT_WRITEDATA, &b);
    curl_easy_setopt(c, CURLOPT_HEADERFUNCTION, on_data);
    curl_easy_setopt(c, CURLOPT_HEADERDATA, &h);
    curl_easy_setopt(c, CURLOPT_TIMEOUT, 60L);
    r.curl_rc = curl_easy_perform(c);
    curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &r.status);
    curl_easy_cleanup(c);
    curl_slist_free_all(hl);
    r.body = b.p ? b.p : calloc(1, 1);
    r.len = b.n;
    r.hdrs = h.p ? h.p : calloc(1, 1);
    r.hlen = h.n;
    return r;
}

static void resp_free(resp *r)
{
    free(r->body);
    free(r->hdrs);
}

/* Value of a response header (copied into out), NULL when absent. */
static const char *header(const resp *r, const char *name, char *out, size_t cap)
{
    size_t nl = strlen(name);
    for (const char *p = r->hdrs; p && *p;) {
        const char *e = strstr(p, "\r\n");
        if (!e)
            break;
        if ((size_t)(e - p) > nl && strncasecmp(p, name, nl) == 0 && p[nl] == ':') {
            const char *v = p + nl + 1;
            while (*v == ' ')
                v++;
            size_t k = (size_t)(e - v) < cap - 1 ? (size_t)(e - v) : cap - 1;
            memcpy(out, v, k);
            out[k] = 0;
            return out;
        }
        p = e + 2;
    }
    return NULL;
}

static json_t *body_json(const resp *r)
{
    return json_loadb(r->body, r->len, 0, NULL);
}

/* Asserts an RFC 9457 problem with this status and a slug in its type. */
static json_t *assert_problem(const resp *r, long status, const char *slug)
{
    char ct[128];
    if (r->status != status)
        fprintf(stderr, "expected %ld, got %ld: %.*s\n", status, r->status, (int)r->len, r->body);
    assert_int_equal(r->status, status);
    assert_non_null(header(r, "Content-Type", ct, sizeof ct));
    assert_string_equal(ct, "application/problem+json");
    json_t *o = body_json(r);
    assert_non_null(o);
    char type[128];
    snprintf(type, sizeof type, "urn:cagebind:problem:%s", slug);
    assert_string_equal(json_string_value(json_object_get(o, "type")), type);
    assert_int_equal(json_integer_value(json_object_get(o, "status")), status);
    assert_true(strlen(json_string_value(json_object_get(o, "title"))) > 0);
    assert_true(strlen(json_string_value(json_object_get(o, "detail"))) > 0);
    assert_non_null(json_string_value(json_object_get(o, "instance")));
    return o;
}

static const char *detail_of(json_t *o)
{
    return json_string_value(json_object_get(o, "detail"));
}

/* --------------------------------------------------------------- servers */

typedef struct server_ctx {
    cbd_server *srv;
    char dir[256];
    cbd_config cfg;
} server_ctx;

static void server_up(server_ctx *s)
{
    char msg[512];
    s->srv = NULL;
    assert_int_equal(cbd_server_start(&s->cfg, &s->srv, msg, sizeof msg), 0);
    snprintf(g_base, sizeof g_base, "http://127.0.0.1:%d", cbd_server_port(s->srv));
    for (int i = 0; i < 3000 && !cbd_server_ready(s->srv); i++)
        usleep(10000);
    assert_true(cbd_server_ready(s->srv));
}

static void server_init(server_ctx *s, const char *engine, int workers)
{
    memset(s, 0, sizeof *s);
    snprintf(s->dir, sizeof s->dir, "/tmp/cagebind-api-XXXXXX");
    assert_non_null(mkdtemp(s->dir));
    cbd_config_defaults(&s->cfg);
    s->cfg.port = 0;
    s->cfg.workers = workers;
    s->cfg.log_level = CBD_LOG_WARN;
    snprintf(s->cfg.data_dir, sizeof s->cfg.data_dir, "%s", s->dir);
    snprintf(s->cfg.engine, sizeof s->cfg.engine, "%s", engine);
}

static void rm_rf(const char *dir)
{
    char cmd[400];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0)
        fprintf(stderr, "cannot remove %s\n", dir);
}

static void server_down(server_ctx *s, int remove)
{
    cbd_server_stop(s->srv);
    s->srv = NULL;
    if (remove)
        rm_rf(s->dir);
}

/* ------------------------------------------------------------- test data */

static char *obj_text(const cb_mesh *m, size_t *len)
{
    char *p = NULL;
    size_t n = 0;
    FILE *f = open_memstream(&p, &n);
    for (size_t i = 0; i < m->nverts; i++)
        fprintf(f, "v %.17g %.17g %.17g\n", m->verts[3 * i], m->verts[3 * i + 1], m->verts[3 * i + 2]);
    for (size_t t = 0; t < m->ntris; t++)
        fprintf(f, "f %u %u %u\n", m->tris[3 * t] + 1, m->tris[3 * t + 1] + 1, m->tris[3 * t + 2] + 1);
    fclose(f);
    *len = n;
    return p;
}

/* n points in [-h, h]^3 as an OBJ with one triangle (the first corners). */
static char *points_obj(size_t n, double h, unsigned long long seed, cb_mesh *m, size_t *len)
{
    double lo[3] = {-h, -h, -h}, hi[3] = {h, h, h};
    double *pts = fx_points_in_box(n, lo, hi, NULL, NULL, seed);
    assert_non_null(pts);
    assert_int_equal(cb_mesh_alloc(m, n, 1), CB_OK);
    memcpy(m->verts, pts, n * 3 * sizeof(double));
    free(pts);
    m->tris[0] = 0;
    m->tris[1] = 1;
    m->tris[2] = 2;
    return obj_text(m, len);
}

/* Uploads and returns the id (static buffer per call site is the caller's). */
static void upload(const char *route, const char *text, size_t len, long expect, char id[80])
{
    resp r = http("POST", route, text, len, "Content-Type: model/obj", NULL);
    if (r.status != expect)
        fprintf(stderr, "upload %s: %ld %.*s\n", route, r.status, (int)r.len, r.body);
    assert_int_equal(r.status, expect);
    json_t *o = body_json(&r);
    assert_non_null(o);
    snprintf(id, 80, "%s", json_string_value(json_object_get(o, "id")));
    json_decref(o);
    resp_free(&r);
}

static int post_binding(const char *mesh, const char *cage, const char *method,
                        const char *precision, const char *params, char job[64], char loc[256])
{
    char body[512];
    snprintf(body, sizeof body, "{\"mesh\":\"%s\",\"cage\":\"%s\",\"method\":\"%s\","
             "\"precision\":\"%s\",\"params\":%s}", mesh, cage, method, precision, params);
    resp r = http("POST", "/v1/bindings", body, strlen(body), "Content-Type: application/json", NULL);
    int status = (int)r.status;
    json_t *o = body_json(&r);
    if (job) {
        job[0] = 0;
        if (o && json_string_value(json_object_get(o, "id")))
            snprintf(job, 64, "%s", json_string_value(json_object_get(o, "id")));
    }
    if (loc && !header(&r, "Location", loc, 256))
        loc[0] = 0;
    if (status >= 400)
        fprintf(stderr, "bind: %d %.*s\n", status, (int)r.len, r.body);
    json_decref(o);
    resp_free(&r);
    return status;
}

/* Polls a job until it leaves queued/running; returns its JSON. */
static json_t *wait_job(const char *job, double timeout)
{
    char path[128];
    snprintf(path, sizeof path, "/v1/jobs/%s", job);
    for (double t = 0; t < timeout; t += 0.01) {
        resp r = http("GET", path, NULL, 0, NULL, NULL);
        json_t *o = r.status == 200 ? body_json(&r) : NULL;
        resp_free(&r);
        if (!o)
            return NULL;
        const char *st = json_string_value(json_object_get(o, "state"));
        if (strcmp(st, "queued") && strcmp(st, "running"))
            return o;
        json_decref(o);
        usleep(10000);
    }
    return NULL;
}

static const char *jstr(json_t *o, const char *k)
{
    return json_string_value(json_object_get(o, k));
}

static const void *find_bytes(const void *hay, size_t n, const void *needle, size_t k)
{
    for (size_t i = 0; k <= n && i <= n - k; i++)
        if (memcmp((const char *)hay + i, needle, k) == 0)
            return (const char *)hay + i;
    return NULL;
}

/* Parses a v1/v2 .npy header: descr and shape text; returns data offset. */
static size_t npy_check(const char *data, size_t len, const char *descr, const char *shape)
{
    assert_true(len >= 16);
    assert_memory_equal(data, "\x93NUMPY", 6);
    size_t hl = data[6] == 1 ? (size_t)(unsigned char)data[8] | ((size_t)(unsigned char)data[9] << 8)
                             : (size_t)(unsigned char)data[8] | ((size_t)(unsigned char)data[9] << 8) |
                                   ((size_t)(unsigned char)data[10] << 16);
    size_t off = (data[6] == 1 ? 10 : 12) + hl;
    assert_int_equal(off % 64, 0);
    char want[128];
    snprintf(want, sizeof want, "'descr': '%s'", descr);
    assert_non_null(find_bytes(data, off, want, strlen(want)));
    snprintf(want, sizeof want, "'shape': %s", shape);
    if (!find_bytes(data, off, want, strlen(want)))
        fprintf(stderr, "npy header: %.*s (want %s)\n", (int)off - 10, data + 10, want);
    assert_non_null(find_bytes(data, off, want, strlen(want)));
    assert_int_equal(data[off - 1], '\n');
    return off;
}

/* --------------------------------------------------- the shared server */

static server_ctx g_main;
static char g_cage[80], g_mesh[80];
static cb_mesh g_cage_mesh, g_mesh_mesh;

static int main_setup(void **state)
{
    (void)state;
    server_init(&g_main, "auto", 2);
    server_up(&g_main);
    return 0;
}

static int main_teardown(void **state)
{
    (void)state;
    server_down(&g_main, 1);
    cb_mesh_free(&g_cage_mesh);
    cb_mesh_free(&g_mesh_mesh);
    return 0;
}

static void uploads_get_content_ids_and_are_idempotent(void **state)
{
    (void)state;
    size_t clen, mlen;
    assert_int_equal(fx_cube(&g_cage_mesh, -1, 1), CB_OK);
    assert_int_equal(fx_icosphere(&g_mesh_mesh, 1, 0.5), CB_OK);
    char *ctext = obj_text(&g_cage_mesh, &clen), *mtext = obj_text(&g_mesh_mesh, &mlen);
    char expect[72], again[80];
    cb_sha256_hex(ctext, clen, expect);

    resp r = http("POST", "/v1/cages", ctext, clen, "Content-Type: model/obj", NULL);
    assert_int_equal(r.status, 201);
    json_t *o = body_json(&r);
    assert_string_equal(jstr(o, "id"), expect);
    assert_string_equal(jstr(o, "kind"), "cage");
    assert_string_equal(jstr(o, "format"), "obj");
    assert_int_equal(json_integer_value(json_object_get(o, "vertices")), 8);
    assert_int_equal(json_integer_value(json_object_get(o, "triangles")), 12);
    assert_true(json_is_true(json_object_get(json_object_get(o, "report"), "ok")));
    snprintf(g_cage, sizeof g_cage, "%s", expect);
    char loc[256];
    assert_non_null(header(&r, "Location", loc, sizeof loc));
    assert_string_equal(loc + strlen("/v1/cages/"), expect);
    json_decref(o);
    resp_free(&r);

    upload("/v1/cages", ctext, clen, 200, again); /* same bytes: 200, same id */
    assert_string_equal(again, g_cage);
    /* Sniffed format (no Content-Type) for the mesh. */
    r = http("POST", "/v1/meshes", mtext, mlen, "Content-Type: application/octet-stream", NULL);
    assert_int_equal(r.status, 201);
    o = body_json(&r);
    snprintf(g_mesh, sizeof g_mesh, "%s", jstr(o, "id"));
    assert_int_equal(json_integer_value(json_object_get(o, "vertices")), 42);
    assert_int_equal(json_integer_value(json_object_get(o, "triangles")), 80);
    json_decref(o);
    resp_free(&r);
    upload("/v1/meshes", mtext, mlen, 200, again);
    assert_string_equal(again, g_mesh);

    char path[160], etag[128], inm[160];
    snprintf(path, sizeof path, "/v1/meshes/%s", g_mesh);
    r = http("GET", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    assert_non_null(header(&r, "ETag", etag, sizeof etag));
    resp_free(&r);
    snprintf(inm, sizeof inm, "If-None-Match: %s", etag);
    r = http("GET", path, NULL, 0, inm, NULL);
    assert_int_equal(r.status, 304);
    resp_free(&r);
    r = http("HEAD", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);
    snprintf(path, sizeof path, "/v1/cages/%s?download=1", g_cage);
    r = http("GET", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    assert_int_equal(r.len, clen);
    assert_memory_equal(r.body, ctext, clen);
    char ct[64];
    assert_string_equal(header(&r, "Content-Type", ct, sizeof ct), "model/obj");
    resp_free(&r);
    free(ctext);
    free(mtext);
}

static void a_refused_cage_is_422_with_reasons_and_report(void **state)
{
    (void)state;
    const char *open_tetra = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\n";
    resp r = http("POST", "/v1/cages", open_tetra, strlen(open_tetra), "Content-Type: model/obj", NULL);
    json_t *o = assert_problem(&r, 422, "cage-refused");
    json_t *reasons = json_object_get(o, "reasons");
    assert_true(json_array_size(reasons) >= 1);
    assert_non_null(strstr(json_string_value(json_array_get(reasons, 0)), "not closed"));
    json_t *rep = json_object_get(o, "report");
    assert_true(json_is_false(json_object_get(rep, "closed")));
    assert_int_equal(json_integer_value(json_object_get(rep, "boundary_edges")), 3);
    json_decref(o);
    resp_free(&r);
}

static void a_malformed_mesh_is_422_naming_the_line(void **state)
{
    (void)state;
    const char *bad = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n";
    resp r = http("POST", "/v1/meshes", bad, strlen(bad), "Content-Type: model/obj", NULL);
    json_t *o = assert_problem(&r, 422, "mesh-parse");
    assert_non_null(strstr(detail_of(o), "upload.obj:4:"));
    json_decref(o);
    resp_free(&r);
}

/* Downloads weights and returns the raw body. */
static resp get_weights(const char *binding, const char *query, const char *h1)
{
    char path[512];
    snprintf(path, sizeof path, "/v1/bindings/%s/weights%s", binding, query);
    return http("GET", path, NULL, 0, h1, NULL);
}

static void bind_and_fetch(const char *method, char binding[80], cb_weights *ref)
{
    char job[64], loc[256];
    assert_int_equal(post_binding(g_mesh, g_cage, method, "fp64", "{}", job, loc), 202);
    char want[96];
    snprintf(want, sizeof want, "/v1/jobs/%s", job);
    assert_string_equal(loc, want);
    json_t *j = wait_job(job, 60);
    assert_non_null(j);
    assert_string_equal(jstr(j, "state"), "succeeded");
    assert_true(fabs(json_real_value(json_object_get(json_object_get(j, "progress"), "fraction")) - 1) < 1e-12);
    assert_non_null(jstr(j, "started"));
    assert_non_null(jstr(j, "finished"));
    const char *dev = jstr(j, "device");
    assert_true(strcmp(dev, "cpu-fp64") == 0 || strncmp(dev, "opencl-fp64 ", 12) == 0);
    snprintf(binding, 80, "%s", jstr(j, "binding"));
    json_decref(j);

    cb_bind_options o;
    memset(&o, 0, sizeof o);
    o.method = cb_method_from_name(method);
    assert_int_equal(cb_bind_cpu(&g_cage_mesh, g_mesh_mesh.verts, g_mesh_mesh.nverts, &o, ref, NULL),
                     CB_OK);
}

static void bind_job_weights_match_the_cpu_reference(void **state)
{
    (void)state;
    const char *methods[2] = {"mvc", "green"};
    for (int mi = 0; mi < 2; mi++) {
        char binding[80];
        cb_weights ref;
        bind_and_fetch(methods[mi], binding, &ref);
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
        if (access("/usr/bin/python3", X_OK) == 0 &&
            system("/usr/bin/python3 -c 'import numpy' 2>/dev/null") == 0) {
            char tmp[] = "/tmp/cagebind-w-XXXXXX";
            int fd = mkstemp(tmp);
            assert_true(fd >= 0);
            assert_int_equal(write(fd, r.body, r.len), (ssize_t)r.len);
            close(fd);
            char cmd[512];
            snprintf(cmd, sizeof cmd, "/usr/bin/python3 -c \"import numpy as np, sys; a=np.load('%s'); "
                     "sys.exit(0 if a.shape==(%zu,%zu) and a.dtype==np.float64 and "
                     "abs(a[:, :%zu].sum(axis=1)-1).max()<1e-9 else 1)\"", tmp, N, C, ref.nphi);
            assert_int_equal(system(cmd), 0);
            unlink(tmp);
        }

        /* The same request again points at the binding. */
        char loc[256], want[128];
        assert_int_equal(post_binding(g_mesh, g_cage, methods[mi], "fp64", "{}", NULL, loc), 303);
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
}

static void an_fp32_binding_is_close_to_the_fp64_reference(void **state)
{
    (void)state;
    char job[64];
    assert_int_equal(post_binding(g_mesh, g_cage, "mvc", "fp32", "{}", job, NULL), 202);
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
    assert_int_equal(cb_bind_cpu(&g_cage_mesh, g_mesh_mesh.verts, g_mesh_mesh.nverts, &o, &ref, NULL), CB_OK);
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
}

static void deform_round_trips_reproduce_rest_and_translation(void **state)
{
    (void)state;
    const char *methods[2] = {"mvc", "green"};
    size_t N = g_mesh_mesh.nverts, C = g_cage_mesh.nverts;
    for (int mi = 0; mi < 2; mi++) {
        char loc[256];
        assert_int_equal(post_binding(g_mesh, g_cage, methods[mi], "fp64", "{}", NULL, loc), 303);
        const char *binding = loc + strlen("/v1/bindings/");
        char path[512];
        size_t clen;
        char *ctext = obj_text(&g_cage_mesh, &clen);
        /* Identity deformation with an OBJ cage: the rest mesh comes back. */
        snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=obj", binding);
        resp r = http("POST", path, ctext, clen, "Content-Type: model/obj", NULL);
        assert_int_equal(r.status, 200);
        cb_mesh out;
        assert_int_equal(cb_mesh_read_memory(r.body, r.len, CB_FMT_OBJ, "deformed", NULL, &out, NULL), CB_OK);
        assert_int_equal(out.nverts, N);
        assert_int_equal(out.ntris, g_mesh_mesh.ntris);
        assert_memory_equal(out.tris, g_mesh_mesh.tris, out.ntris * 3 * sizeof(uint32_t));
        for (size_t i = 0; i < 3 * N; i++)
            assert_true(fabs(out.verts[i] - g_mesh_mesh.verts[i]) < 1e-9);
        cb_mesh_free(&out);
        resp_free(&r);
        free(ctext);

        /* Two frames as .npy: identity, then a translation by (1, 2, 3). */
        size_t shape[3] = {2, C, 3};
        char hdr[256];
        size_t hl;
        assert_int_equal(cb_npy_header(CB_DTYPE_F64, shape, 3, hdr, sizeof hdr, &hl), CB_OK);
        size_t blen = hl + 2 * C * 3 * 8;
        char *body = malloc(blen);
        memcpy(body, hdr, hl);
        double *fr = (double *)(void *)(body + hl);
        for (size_t i = 0; i < C; i++)
            for (int k = 0; k < 3; k++) {
                fr[3 * i + k] = g_cage_mesh.verts[3 * i + k];
                fr[3 * C + 3 * i + k] = g_cage_mesh.verts[3 * i + k] + (k + 1);
            }
        snprintf(path, sizeof path, "/v1/bindings/%s/deform", binding);
        r = http("POST", path, body, blen, "Content-Type: application/x-npy", NULL);
        assert_int_equal(r.status, 200);
        char sh[64];
        snprintf(sh, sizeof sh, "(2, %zu, 3)", N);
        size_t off = npy_check(r.body, r.len, "<f8", sh);
        assert_int_equal(r.len, off + 2 * N * 3 * 8);
        for (size_t i = 0; i < N; i++)
            for (int k = 0; k < 3; k++) {
                double a, b;
                memcpy(&a, r.body + off + 8 * (3 * i + k), 8);
                memcpy(&b, r.body + off + 8 * (3 * N + 3 * i + k), 8);
                assert_true(fabs(a - g_mesh_mesh.verts[3 * i + k]) < 1e-9);
                assert_true(fabs(b - (g_mesh_mesh.verts[3 * i + k] + (k + 1))) < 1e-9);
            }
        resp_free(&r);
        /* Two frames cannot be a mesh. */
        snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=obj", binding);
        r = http("POST", path, body, blen, NULL, NULL);
        json_decref(assert_problem(&r, 422, "frames-need-npy"));
        resp_free(&r);
        free(body);
        /* Wrong vertex count. */
        const char *tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
        snprintf(path, sizeof path, "/v1/bindings/%s/deform", binding);
        r = http("POST", path, tri, strlen(tri), "Content-Type: model/obj", NULL);
        json_t *o = assert_problem(&r, 422, "shape-mismatch");
        assert_non_null(strstr(detail_of(o), "3 vertices"));
        json_decref(o);
        resp_free(&r);
    }
}

/* Posts a binding body and returns the response JSON (status in *status). */
static json_t *post_binding_json(const char *method, const char *params, long *status, char loc[256])
{
    char body[768];
    snprintf(body, sizeof body, "{\"mesh\":\"%s\",\"cage\":\"%s\",\"method\":\"%s\",\"params\":%s}",
             g_mesh, g_cage, method, params);
    resp r = http("POST", "/v1/bindings", body, strlen(body), "Content-Type: application/json", NULL);
    *status = r.status;
    if (loc && !header(&r, "Location", loc, 256))
        loc[0] = 0;
    json_t *o = body_json(&r);
    resp_free(&r);
    return o;
}

/* Binds g_mesh to g_cage with method/params, waits, checks the weights'
 * rows sum to one, returns the binding's metadata and its weights. */
static json_t *bind_affine(const char *method, const char *params, double **wout, size_t *cols)
{
    char job[64];
    assert_int_equal(post_binding(g_mesh, g_cage, method, "fp64", params, job, NULL), 202);
    json_t *j = wait_job(job, 60);
    assert_non_null(j);
    if (strcmp(jstr(j, "state"), "succeeded"))
        fprintf(stderr, "job: %s\n", json_dumps(j, 0));
    assert_string_equal(jstr(j, "state"), "succeeded");
    char path[200];
    snprintf(path, sizeof path, "/v1/bindings/%s", jstr(j, "binding"));
    json_decref(j);
    resp rb = http("GET", path, NULL, 0, NULL, NULL);
    assert_int_equal(rb.status, 200);
    json_t *b = body_json(&rb);
    resp_free(&rb);
    assert_string_equal(jstr(b, "method"), method);
    size_t N = g_mesh_mesh.nverts, C = g_cage_mesh.nverts;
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
        for (size_t c = 0; c < C; c++)
            sum += w[i * C + c];
        assert_true(fabs(sum - 1) < 1e-9);
    }
    *wout = w;
    *cols = C;
    return b;
}

static void delete_path(const char *what, const char *id)
{
    char path[200];
    snprintf(path, sizeof path, "/v1/%s/%s", what, id);
    resp r = http("DELETE", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 204);
    resp_free(&r);
}

static void harmonic_and_imvc_bindings_are_partitions_of_unity_with_reports(void **state)
{
    (void)state;
    size_t N = g_mesh_mesh.nverts, C;
    double *w;
    /* Harmonic at a coarse grid: rows sum to one, the report is stored, and
     * the stored params hold every default. */
    json_t *b = bind_affine("harmonic", "{\"resolution\":16,\"tolerance\":1e-5}", &w, &C);
    json_t *rep = json_object_get(b, "report");
    assert_true(json_is_object(rep));
    assert_true(json_integer_value(json_array_get(json_object_get(rep, "grid"), 0)) >= 16);
    assert_true(json_integer_value(json_object_get(rep, "cells_interior")) > 0);
    assert_true(json_integer_value(json_object_get(rep, "iterations")) > 0);
    assert_true(json_real_value(json_object_get(rep, "residual")) <= 1e-5);
    json_t *pa = json_object_get(b, "params");
    assert_int_equal(json_integer_value(json_object_get(pa, "resolution")), 16);
    assert_string_equal(jstr(pa, "solver"), "multigrid");
    assert_string_equal(jstr(pa, "boundary"), "hat");
    assert_string_equal(jstr(pa, "correction"), "none");
    /* The hat boundary keeps harmonic weights in [0, 1] (maximum principle). */
    for (size_t i = 0; i < N * C; i++)
        assert_true(w[i] >= -1e-12 && w[i] <= 1 + 1e-12);
    free(w);
    delete_path("bindings", jstr(b, "id"));
    json_decref(b);

    /* IMVC with the exact correction reproduces the points themselves. */
    b = bind_affine("imvc", "{}", &w, &C);
    rep = json_object_get(b, "report");
    assert_true(json_is_object(rep));
    assert_true(json_real_value(json_object_get(rep, "err_after_max")) < 1e-9);
    assert_string_equal(jstr(json_object_get(b, "params"), "distance"), "edges");
    for (size_t i = 0; i < N; i++)
        for (int k = 0; k < 3; k++) {
            double p = 0;
            for (size_t c = 0; c < C; c++)
                p += w[i * C + c] * g_cage_mesh.verts[3 * c + k];
            assert_true(fabs(p - g_mesh_mesh.verts[3 * i + k]) < 1e-9);
        }
    free(w);
    /* {} and the explicit defaults are the same binding. */
    long st;
    char loc[256], want[160];
    json_decref(post_binding_json("imvc", "{\"correction\":\"exact\",\"distance\":\"edges\"}", &st, loc));
    assert_int_equal(st, 303);
    snprintf(want, sizeof want, "/v1/bindings/%s", jstr(b, "id"));
    assert_string_equal(loc, want);
    delete_path("bindings", jstr(b, "id"));
    json_decref(b);
}

static void harmonic_defaults_and_explicit_defaults_are_one_binding(void **state)
{
    (void)state;
    long st1, st2;
    json_t *a = post_binding_json("harmonic", "{}", &st1, NULL);
    json_t *b = post_binding_json("harmonic", "{\"solver\":\"multigrid\",\"tolerance\":1e-6,"
                                  "\"resolution\":64,\"correction\":\"none\",\"boundary\":\"hat\"}",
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
    json_t *c = post_binding_json("harmonic", "{\"resolution\":17}", &st3, NULL);
    assert_int_equal(st3, 202);
    assert_string_not_equal(jstr(c, "binding"), ba);
    const char *jobs[2] = {jstr(a, "id"), jstr(c, "id")};
    for (int i = 0; i < 2; i++) {
        char path[128];
        snprintf(path, sizeof path, "/v1/jobs/%s", jobs[i]);
        resp r = http("DELETE", path, NULL, 0, NULL, NULL);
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
}

static void a_solver_without_a_device_version_runs_on_the_cpu_and_says_so(void **state)
{
    (void)state;
    char job[64];
    assert_int_equal(post_binding(g_mesh, g_cage, "harmonic", "fp64",
                                  "{\"resolution\":16,\"solver\":\"cg\",\"tolerance\":1e-4}", job, NULL), 202);
    json_t *j = wait_job(job, 60);
    assert_non_null(j);
    assert_string_equal(jstr(j, "state"), "succeeded");
    assert_true(strncmp(jstr(j, "device"), "cpu", 3) == 0);
    char path[200];
    snprintf(path, sizeof path, "/v1/bindings/%s", jstr(j, "binding"));
    resp r = http("GET", path, NULL, 0, NULL, NULL);
    json_t *b = body_json(&r);
    assert_false(json_is_true(json_object_get(json_object_get(b, "report"), "on_device")));
    assert_int_equal(json_integer_value(json_object_get(json_object_get(b, "report"), "levels")), 1);
    json_decref(b);
    resp_free(&r);
    delete_path("bindings", jstr(j, "binding"));
    json_decref(j);
}

static void bad_method_params_are_422_naming_the_field(void **state)
{
    (void)state;
    static const struct { const char *method, *params, *slug, *detail; } cases[] = {
        {"harmonic", "{\"resolution\":8}", "bad-parameter", "params.resolution must be an integer in 16..256"},
        {"harmonic", "{\"resolution\":257}", "bad-parameter", "params.resolution must be an integer in 16..256"},
        {"harmonic", "{\"resolution\":32.5}", "bad-parameter", "params.resolution must be an integer in 16..256"},
        {"harmonic", "{\"resolution\":\"64\"}", "bad-parameter", "params.resolution must be an integer in 16..256"},
        {"harmonic", "{\"tolerance\":0.5}", "bad-parameter", "params.tolerance must be a number in [1e-12, 0.1]"},
        {"harmonic", "{\"tolerance\":0}", "bad-parameter", "params.tolerance must be a number in [1e-12, 0.1]"},
        {"harmonic", "{\"solver\":\"sor\"}", "bad-parameter", "params.solver must be one of multigrid, cg, jacobi"},
        {"harmonic", "{\"boundary\":1}", "bad-parameter", "params.boundary must be one of hat, linear"},
        {"harmonic", "{\"correction\":\"thesis\"}", "bad-parameter", "params.correction must be one of none, exact"},
        {"harmonic", "{\"distance\":\"edges\"}", "unknown-parameter", "params.distance"},
        {"imvc", "{\"distance\":\"geodesic\"}", "bad-parameter", "params.distance must be one of edges, surface"},
        {"imvc", "{\"correction\":\"none \"}", "bad-parameter", "params.correction must be one of exact, thesis, none"},
        {"imvc", "{\"resolution\":64}", "unknown-parameter", "params.resolution"},
        {"mvc", "{\"tol_rel\":2}", "bad-parameter", "params.tol_rel must be a number in (0, 1)"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char body[512];
        snprintf(body, sizeof body, "{\"mesh\":\"%s\",\"cage\":\"%s\",\"method\":\"%s\",\"params\":%s}",
                 g_mesh, g_cage, cases[i].method, cases[i].params);
        resp r = http("POST", "/v1/bindings", body, strlen(body), NULL, NULL);
        json_t *o = assert_problem(&r, 422, cases[i].slug);
        if (!strstr(detail_of(o), cases[i].detail))
            fprintf(stderr, "case %zu: %s\n", i, detail_of(o));
        assert_non_null(strstr(detail_of(o), cases[i].detail));
        json_decref(o);
        resp_free(&r);
    }
}

static void deform_reuses_cached_weights_and_head_describes_the_download(void **state)
{
    (void)state;
    char loc[256], path[300];
    assert_int_equal(post_binding(g_mesh, g_cage, "mvc", "fp64", "{}", NULL, loc), 303);
    const char *binding = loc + strlen("/v1/bindings/");
    size_t clen;
    char *ctext = obj_text(&g_cage_mesh, &clen);
    snprintf(path, sizeof path, "%s/deform?format=npy", loc);
    char hv[32];
    for (int i = 0; i < 2; i++) {
        resp r = http("POST", path, ctext, clen, "Content-Type: model/obj", NULL);
        assert_int_equal(r.status, 200);
        assert_non_null(header(&r, "X-Weights-Cache", hv, sizeof hv));
        if (i == 1) /* the first request of this test may or may not load */
            assert_string_equal(hv, "hit");
        size_t N = g_mesh_mesh.nverts;
        char sh[64];
        snprintf(sh, sizeof sh, "(%zu, 3)", N);
        size_t off = npy_check(r.body, r.len, "<f8", sh);
        for (size_t k = 0; k < 3 * N; k++) {
            double v;
            memcpy(&v, r.body + off + 8 * k, 8);
            assert_true(fabs(v - g_mesh_mesh.verts[k]) < 1e-9);
        }
        resp_free(&r);
    }
    free(ctext);
    /* HEAD: the headers of the download, no body. */
    resp g = get_weights(binding, "?dtype=f32", NULL);
    char path2[300];
    snprintf(path2, sizeof path2, "/v1/bindings/%s/weights?dtype=f32", binding);
    resp h = http("HEAD", path2, NULL, 0, NULL, NULL);
    assert_int_equal(h.status, 200);
    assert_int_equal(h.len, 0);
    char cl[32], e1[200], e2[200], ct[64];
    assert_non_null(header(&h, "Content-Length", cl, sizeof cl));
    assert_int_equal(strtoull(cl, NULL, 10), g.len);
    assert_string_equal(header(&h, "ETag", e1, sizeof e1), header(&g, "ETag", e2, sizeof e2));
    assert_string_equal(header(&h, "Content-Type", ct, sizeof ct), "application/x-npy");
    resp_free(&h);
    snprintf(path2, sizeof path2, "/v1/bindings/sha256:%064d/weights", 0);
    h = http("HEAD", path2, NULL, 0, NULL, NULL);
    assert_int_equal(h.status, 404);
    resp_free(&h);
    resp_free(&g);
}

/* The cache itself: bounded by bytes, LRU, and an evicted entry someone
 * still holds stays valid until released (ASan would see a use after free). */
typedef struct fake_load { size_t n; int calls; } fake_load;

static int fake_loader(void *user, cb_weights *w, cb_mesh *cage)
{
    fake_load *f = user;
    f->calls++;
    if (cb_weights_alloc(w, CB_METHOD_MVC, f->n, 4, 0) != CB_OK || fx_tetra(cage) != CB_OK)
        return -1;
    for (size_t i = 0; i < 4 * f->n; i++)
        w->w[i] = (double)i;
    return 0;
}

static void the_weights_cache_evicts_by_bytes_but_never_frees_held_entries(void **state)
{
    (void)state;
    fake_load f = {1000, 0}; /* 32 kB of weights per entry */
    cbd_wcache *c = cbd_wcache_create(80000);
    assert_non_null(c);
    int hit;
    cbd_wentry *a = cbd_wcache_acquire(c, "A", "blobA", fake_loader, &f, &hit);
    assert_non_null(a);
    assert_int_equal(hit, 0);
    cbd_wentry *a2 = cbd_wcache_acquire(c, "A", "blobA", fake_loader, &f, &hit);
    assert_ptr_equal(a, a2);
    assert_int_equal(hit, 1);
    assert_int_equal(f.calls, 1);
    cbd_wcache_release(c, a2);
    /* Same binding id, other blob (recomputed): a different entry. */
    cbd_wentry *b = cbd_wcache_acquire(c, "B", "blobB", fake_loader, &f, &hit);
    cbd_wentry *d = cbd_wcache_acquire(c, "D", "blobD", fake_loader, &f, &hit); /* evicts A */
    cbd_wcache_info info;
    cbd_wcache_stats(c, &info);
    assert_int_equal(info.entries, 2);
    assert_true(info.bytes <= 80000);
    assert_int_equal(info.evictions, 1);
    /* A is out of the cache but still held: its weights are intact. */
    const cb_weights *wa = cbd_wentry_weights(a);
    assert_int_equal(wa->npoints, 1000);
    assert_true(wa->w[3999] == 3999.0);
    assert_int_equal(cbd_wentry_cage(a)->nverts, 4);
    cbd_wcache_release(c, a);
    a = cbd_wcache_acquire(c, "A", "blobA", fake_loader, &f, &hit); /* loads again */
    assert_int_equal(hit, 0);
    assert_int_equal(f.calls, 4);
    cbd_wcache_release(c, a);
    /* Dropping a binding while held; an entry over the capacity is not kept. */
    cbd_wcache_drop(c, "B");
    assert_true(cbd_wentry_weights(b)->w[1] == 1.0);
    cbd_wcache_release(c, b);
    cbd_wcache_release(c, d);
    fake_load big = {20000, 0};
    cbd_wentry *e = cbd_wcache_acquire(c, "E", "blobE", fake_loader, &big, &hit);
    assert_non_null(e);
    cbd_wcache_stats(c, &info);
    assert_true(info.bytes <= 80000);
    cbd_wcache_release(c, e);
    e = cbd_wcache_acquire(c, "E", "blobE", fake_loader, &big, &hit);
    assert_int_equal(hit, 0);
    cbd_wcache_release(c, e);
    cbd_wcache_free(c);
}

static void errors_are_problem_json_with_precise_details(void **state)
{
    (void)state;
    resp r = http("GET", "/v1/nothing-here", NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 404, "not-found"));
    resp_free(&r);

    r = http("DELETE", "/v1/bindings", NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 405, "method-not-allowed"));
    char allow[64];
    assert_string_equal(header(&r, "Allow", allow, sizeof allow), "POST");
    resp_free(&r);

    const char *bad = "{\"mesh\": \"x\",\n \"cage\" 1}";
    r = http("POST", "/v1/bindings", bad, strlen(bad), NULL, NULL);
    json_t *o = assert_problem(&r, 400, "malformed-json");
    assert_non_null(strstr(detail_of(o), "line 2, column"));
    json_decref(o);
    resp_free(&r);

    char body[400];
    snprintf(body, sizeof body, "{\"mesh\":\"%s\",\"method\":\"mvc\"}", g_mesh);
    r = http("POST", "/v1/bindings", body, strlen(body), NULL, NULL);
    o = assert_problem(&r, 400, "missing-field");
    assert_string_equal(detail_of(o), "missing field 'cage'");
    json_decref(o);
    resp_free(&r);

    snprintf(body, sizeof body, "{\"mesh\":\"%s\",\"cage\":\"%s\",\"method\":\"spline\"}", g_mesh, g_cage);
    r = http("POST", "/v1/bindings", body, strlen(body), NULL, NULL);
    o = assert_problem(&r, 422, "unknown-method");
    assert_non_null(strstr(detail_of(o), "'spline'"));
    json_decref(o);
    resp_free(&r);

    snprintf(body, sizeof body, "{\"mesh\":\"sha256:%064d\",\"cage\":\"%s\",\"method\":\"mvc\"}", 0, g_cage);
    r = http("POST", "/v1/bindings", body, strlen(body), NULL, NULL);
    o = assert_problem(&r, 422, "unknown-reference");
    assert_non_null(strstr(detail_of(o), "field 'mesh'"));
    json_decref(o);
    resp_free(&r);

    snprintf(body, sizeof body, "{\"mesh\":\"%s\",\"cage\":\"%s\",\"method\":\"mvc\",\"params\":{\"k\":1}}",
             g_mesh, g_cage);
    r = http("POST", "/v1/bindings", body, strlen(body), NULL, NULL);
    o = assert_problem(&r, 422, "unknown-parameter");
    assert_non_null(strstr(detail_of(o), "'k'"));
    json_decref(o);
    resp_free(&r);

    r = http("GET", "/v1/jobs/job-nope", NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 404, "not-found"));
    resp_free(&r);
    r = http("GET", "/v1/jobs?limit=0", NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 400, "bad-parameter"));
    resp_free(&r);

    char path[200];
    snprintf(path, sizeof path, "/v1/meshes/sha256:%064d", 7);
    r = http("GET", path, NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 404, "not-found"));
    resp_free(&r);
    /* A mesh a binding uses cannot be deleted; an unused one can. */
    snprintf(path, sizeof path, "/v1/meshes/%s", g_mesh);
    r = http("DELETE", path, NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 409, "in-use"));
    resp_free(&r);
    const char *lone = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    char id[80];
    upload("/v1/meshes", lone, strlen(lone), 201, id);
    snprintf(path, sizeof path, "/v1/meshes/%s", id);
    r = http("DELETE", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 204);
    resp_free(&r);
    r = http("GET", path, NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 404, "not-found"));
    resp_free(&r);

    /* Finished jobs cannot be canceled; the list paginates. */
    r = http("GET", "/v1/jobs?limit=1", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    o = body_json(&r);
    assert_int_equal(json_array_size(json_object_get(o, "jobs")), 1);
    const char *next = jstr(o, "next");
    assert_non_null(next);
    char first[64];
    snprintf(first, sizeof first, "%s", jstr(json_array_get(json_object_get(o, "jobs"), 0), "id"));
    resp r2 = http("GET", next, NULL, 0, NULL, NULL);
    json_t *o2 = body_json(&r2);
    assert_string_not_equal(jstr(json_array_get(json_object_get(o2, "jobs"), 0), "id"), first);
    json_decref(o2);
    resp_free(&r2);
    snprintf(path, sizeof path, "/v1/jobs/%s", first);
    r2 = http("DELETE", path, NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r2, 409, "job-finished"));
    resp_free(&r2);
    json_decref(o);
    resp_free(&r);

    r = http("POST", "/v1/meshes", "", 0, NULL, NULL);
    json_decref(assert_problem(&r, 400, "empty-body"));
    resp_free(&r);
    r = http("POST", "/v1/meshes?format=fbx", lone, strlen(lone), NULL, NULL);
    json_decref(assert_problem(&r, 422, "unknown-format"));
    resp_free(&r);
}

/* ------------------------------------------------------ concurrent clients */

typedef struct client_arg {
    int index;
    char failure[256];
} client_arg;

static void *client_main(void *p)
{
    client_arg *a = p;
    cb_mesh m;
    memset(&m, 0, sizeof m);
    if (fx_icosphere(&m, 1, 0.3) != CB_OK) {
        snprintf(a->failure, sizeof a->failure, "fixture");
        return NULL;
    }
    for (size_t i = 0; i < m.nverts; i++)
        m.verts[3 * i] += 0.01 * a->index; /* distinct content per client */
    size_t len;
    char *text = obj_text(&m, &len);
    resp r = http("POST", "/v1/meshes", text, len, "Content-Type: model/obj", NULL);
    json_t *o = r.status == 201 ? body_json(&r) : NULL;
    char mesh[80] = "", job[64] = "", path[256];
    if (!o) {
        snprintf(a->failure, sizeof a->failure, "upload: %ld", r.status);
        goto done;
    }
    snprintf(mesh, sizeof mesh, "%s", jstr(o, "id"));
    json_decref(o);
    int st = post_binding(mesh, g_cage, a->index % 2 ? "green" : "mvc", "fp64", "{}", job, NULL);
    if (st != 202) {
        snprintf(a->failure, sizeof a->failure, "bind: %d", st);
        goto done;
    }
    o = wait_job(job, 60);
    if (!o || strcmp(jstr(o, "state"), "succeeded")) {
        snprintf(a->failure, sizeof a->failure, "job %s did not succeed", job);
        json_decref(o);
        goto done;
    }
    snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=obj", jstr(o, "binding"));
    json_decref(o);
    size_t clen;
    char *ctext = obj_text(&g_cage_mesh, &clen);
    resp_free(&r);
    r = http("POST", path, ctext, clen, "Content-Type: model/obj", NULL);
    free(ctext);
    cb_mesh out;
    if (r.status != 200 || cb_mesh_read_memory(r.body, r.len, CB_FMT_OBJ, "d", NULL, &out, NULL) != CB_OK) {
        snprintf(a->failure, sizeof a->failure, "deform: %ld", r.status);
        goto done;
    }
    for (size_t i = 0; i < 3 * m.nverts; i++)
        if (out.nverts != m.nverts || fabs(out.verts[i] - m.verts[i]) > 1e-9) {
            snprintf(a->failure, sizeof a->failure, "deform: vertex %zu moved", i / 3);
            break;
        }
    cb_mesh_free(&out);
done:
    resp_free(&r);
    free(text);
    cb_mesh_free(&m);
    return NULL;
}

static void sixteen_concurrent_clients_upload_bind_and_deform(void **state)
{
    (void)state;
    pthread_t th[16];
    client_arg args[16];
    for (int i = 0; i < 16; i++) {
        memset(&args[i], 0, sizeof args[i]);
        args[i].index = i + 1;
        assert_int_equal(pthread_create(&th[i], NULL, client_main, &args[i]), 0);
    }
    int failures = 0;
    for (int i = 0; i < 16; i++) {
        pthread_join(th[i], NULL);
        if (args[i].failure[0]) {
            fprintf(stderr, "client %d: %s\n", i, args[i].failure);
            failures++;
        }
    }
    assert_int_equal(failures, 0);
}

/* ------------------------------------------------ metrics and the document */

static void metrics_count_requests_and_expose_gauges(void **state)
{
    (void)state;
    resp r = http("GET", "/metrics", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    assert_non_null(strstr(r.body, "cagebind_http_requests_total{route=\"POST /v1/cages\",status=\"201\"} 1\n"));
    assert_non_null(strstr(r.body, "cagebind_http_requests_total{route=\"POST /v1/meshes\",status=\"201\"}"));
    assert_non_null(strstr(r.body, "cagebind_queue_length 0\n"));
    assert_non_null(strstr(r.body, "cagebind_store_bytes "));
    const char *cnt = strstr(r.body, "cagebind_job_duration_seconds_count ");
    assert_non_null(cnt);
    assert_true(strtol(cnt + strlen("cagebind_job_duration_seconds_count "), NULL, 10) >= 18);
    const char *sb = strstr(r.body, "\ncagebind_store_bytes ");
    assert_non_null(sb);
    assert_true(strtoll(sb + strlen("\ncagebind_store_bytes "), NULL, 10) > 0);
    resp_free(&r);
    r = http("GET", "/livez", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);
    r = http("GET", "/readyz", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);
    r = http("GET", "/v1/devices", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    json_t *o = body_json(&r);
    assert_true(json_array_size(json_object_get(o, "devices")) >= 1);
    assert_string_equal(jstr(json_array_get(json_object_get(o, "devices"), 0), "id"), "cpu");
    json_decref(o);
    resp_free(&r);
}

/* Paths and operations of the OpenAPI document, from its indentation:
 * "  /path:" then "    get:" etc. */
static int doc_has(const char *doc, const char *method, const char *pattern)
{
    char key[256];
    snprintf(key, sizeof key, "\n  %s:\n", pattern);
    const char *p = strstr(doc, key);
    if (!p)
        return 0;
    p += strlen(key);
    char lower[16];
    size_t i = 0;
    for (; method[i] && i < sizeof lower - 1; i++)
        lower[i] = (char)(method[i] | 0x20);
    lower[i] = 0;
    while (*p && !(p[0] == ' ' && p[1] == ' ' && p[2] != ' ')) { /* until the next path */
        if (strncmp(p, "    ", 4) == 0 && p[4] != ' ' && strncmp(p + 4, lower, i) == 0 && p[4 + i] == ':')
            return 1;
        const char *nl = strchr(p, '\n');
        if (!nl)
            break;
        p = nl + 1;
        if (*p != ' ')
            break;
    }
    return 0;
}

static void every_route_is_documented_and_every_documented_route_exists(void **state)
{
    (void)state;
    resp r = http("GET", "/v1/openapi.yaml", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    const char *doc = r.body;
    size_t n;
    const cbd_route *routes = cbd_routes(&n);
    for (size_t i = 0; i < n; i++) {
        if (!doc_has(doc, routes[i].method, routes[i].pattern))
            fprintf(stderr, "undocumented: %s %s\n", routes[i].method, routes[i].pattern);
        assert_true(doc_has(doc, routes[i].method, routes[i].pattern));
    }
    /* Reverse: every (path, operation) of the document is a route. */
    const char *paths = strstr(doc, "\npaths:\n");
    assert_non_null(paths);
    char cur[256] = "";
    int ops = 0;
    for (const char *p = paths + 8; *p && *p != '\n' && (*p == ' ');) {
        const char *nl = strchr(p, '\n');
        size_t ll = nl ? (size_t)(nl - p) : strlen(p);
        if (ll > 3 && p[0] == ' ' && p[1] == ' ' && p[2] == '/') {
            snprintf(cur, sizeof cur, "%.*s", (int)(ll - 3), p + 2);
        } else if (ll > 5 && strncmp(p, "    ", 4) == 0 && p[4] != ' ' && p[ll - 1] == ':') {
            char m[16];
            snprintf(m, sizeof m, "%.*s", (int)(ll - 5), p + 4);
            if (strcmp(m, "parameters") != 0) {
                int found = 0;
                for (size_t i = 0; i < n; i++)
                    found |= strcasecmp(routes[i].method, m) == 0 && strcmp(routes[i].pattern, cur) == 0;
                if (!found)
                    fprintf(stderr, "documented but not routed: %s %s\n", m, cur);
                assert_true(found);
                ops++;
            }
        }
        if (!nl)
            break;
        p = nl + 1;
    }
    assert_int_equal(ops, (int)n);
    resp_free(&r);
}

/* --------------------------------------- limits, queue, cancel, restart */

static void limits_queue_full_and_cancel(void **state)
{
    (void)state;
    server_ctx s;
    server_init(&s, "cpu", 1);
    s.cfg.max_body = 8u << 20;
    s.cfg.max_vertices = 70000;
    s.cfg.max_cage_vertices = 200;
    s.cfg.max_queue = 1;
    s.cfg.max_deform = 100;
    server_up(&s);

    /* 413: body over --max-body. */
    size_t big = (8u << 20) + 1000;
    char *junk = malloc(big);
    memset(junk, 'v', big);
    resp r = http("POST", "/v1/meshes", junk, big, NULL, NULL);
    json_decref(assert_problem(&r, 413, "payload-too-large"));
    resp_free(&r);
    /* Without a Content-Length (chunked) the limit is enforced on the way. */
    r = http("POST", "/v1/meshes", junk, big, "Transfer-Encoding: chunked", NULL);
    json_decref(assert_problem(&r, 413, "payload-too-large"));
    resp_free(&r);
    /* A client that waits for 100-continue is refused before sending. */
    r = http("POST", "/v1/meshes", junk, big, "Expect: 100-continue", NULL);
    json_t *o = assert_problem(&r, 413, "payload-too-large");
    assert_non_null(strstr(detail_of(o), "8388608"));
    json_decref(o);
    resp_free(&r);
    free(junk);

    /* 422: model and cage over their vertex limits. */
    size_t nv = 70001, len = nv * 8 + 16;
    char *many = malloc(len), *p = many;
    for (size_t i = 0; i < nv; i++, p += 8)
        memcpy(p, "v 0 0 0\n", 8);
    strcpy(p, "f 1 2 3\n");
    r = http("POST", "/v1/meshes", many, strlen(many), "Content-Type: model/obj", NULL);
    o = assert_problem(&r, 422, "too-large");
    assert_non_null(strstr(detail_of(o), "--max-vertices 70000"));
    json_decref(o);
    resp_free(&r);
    free(many);
    cb_mesh sphere3;
    assert_int_equal(fx_icosphere(&sphere3, 3, 1.0), CB_OK);
    size_t slen;
    char *stext = obj_text(&sphere3, &slen);
    r = http("POST", "/v1/cages", stext, slen, "Content-Type: model/obj", NULL);
    json_decref(assert_problem(&r, 422, "too-large"));
    resp_free(&r);
    free(stext);
    cb_mesh_free(&sphere3);

    /* A long job (CPU engine, 60k points, 320 cage faces), one queued, then 429. */
    cb_mesh cage, pts;
    assert_int_equal(fx_icosphere(&cage, 2, 1.0), CB_OK);
    char *ctext = obj_text(&cage, &slen), *ptext = points_obj(60000, 0.5, 7, &pts, &len);
    char cid[80], mid[80], job_a[64], job_b[64], path[128];
    upload("/v1/cages", ctext, slen, 201, cid);
    upload("/v1/meshes", ptext, len, 201, mid);
    assert_int_equal(post_binding(mid, cid, "mvc", "fp64", "{}", job_a, NULL), 202);
    snprintf(path, sizeof path, "/v1/jobs/%s", job_a);
    int running = 0;
    for (int i = 0; i < 2000 && !running; i++) {
        resp jr = http("GET", path, NULL, 0, NULL, NULL);
        json_t *jo = body_json(&jr);
        running = strcmp(jstr(jo, "state"), "running") == 0;
        json_decref(jo);
        resp_free(&jr);
        if (!running)
            usleep(5000);
    }
    assert_true(running);
    assert_int_equal(post_binding(mid, cid, "mvc", "fp64", "{\"tol_rel\":2e-10}", job_b, NULL), 202);
    char body[400];
    snprintf(body, sizeof body, "{\"mesh\":\"%s\",\"cage\":\"%s\",\"method\":\"mvc\",\"params\":{\"tol_rel\":3e-10}}",
             mid, cid);
    r = http("POST", "/v1/bindings", body, strlen(body), NULL, NULL);
    json_decref(assert_problem(&r, 429, "queue-full"));
    char ra[16];
    assert_non_null(header(&r, "Retry-After", ra, sizeof ra));
    assert_true(atoi(ra) >= 1);
    resp_free(&r);

    /* Cancel the queued job (at once) and the running one (asynchronously). */
    snprintf(path, sizeof path, "/v1/jobs/%s", job_b);
    r = http("DELETE", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    o = body_json(&r);
    assert_string_equal(jstr(o, "state"), "canceled");
    json_decref(o);
    resp_free(&r);
    snprintf(path, sizeof path, "/v1/jobs/%s", job_a);
    r = http("DELETE", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 202);
    o = body_json(&r);
    assert_true(json_is_true(json_object_get(o, "cancel_requested")));
    json_decref(o);
    resp_free(&r);
    o = wait_job(job_a, 30);
    assert_non_null(o);
    assert_string_equal(jstr(o, "state"), "canceled");
    snprintf(path, sizeof path, "/v1/bindings/%s", jstr(o, "binding"));
    json_decref(o);
    r = http("GET", path, NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 404, "not-found")); /* no partial binding */
    resp_free(&r);

    /* The worker is free again: a small job runs to the end. */
    const char *small_mesh = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n";
    char small_id[80], job[64];
    upload("/v1/meshes", small_mesh, strlen(small_mesh), 201, small_id);
    assert_int_equal(post_binding(small_id, cid, "mvc", "fp64", "{}", job, NULL), 202);
    o = wait_job(job, 30);
    assert_string_equal(jstr(o, "state"), "succeeded");
    json_decref(o);
    free(ctext);
    free(ptext);
    cb_mesh_free(&cage);
    cb_mesh_free(&pts);
    server_down(&s, 1);
}

static void deform_over_the_limit_is_413(void **state)
{
    (void)state;
    server_ctx s;
    server_init(&s, "cpu", 1);
    s.cfg.max_deform = 100;
    server_up(&s);
    cb_mesh cage, pts;
    size_t clen, plen;
    assert_int_equal(fx_cube(&cage, -1, 1), CB_OK);
    char *ctext = obj_text(&cage, &clen), *ptext = points_obj(101, 0.5, 3, &pts, &plen);
    char cid[80], mid[80], job[64], path[200];
    upload("/v1/cages", ctext, clen, 201, cid);
    upload("/v1/meshes", ptext, plen, 201, mid);
    assert_int_equal(post_binding(mid, cid, "mvc", "fp64", "{}", job, NULL), 202);
    json_t *o = wait_job(job, 30);
    assert_string_equal(jstr(o, "state"), "succeeded");
    snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=npy", jstr(o, "binding"));
    json_decref(o);
    resp r = http("POST", path, ctext, clen, "Content-Type: model/obj", NULL);
    o = assert_problem(&r, 413, "deform-too-large");
    assert_non_null(strstr(detail_of(o), "101 points x 1 frames"));
    json_decref(o);
    resp_free(&r);
    free(ctext);
    free(ptext);
    cb_mesh_free(&cage);
    cb_mesh_free(&pts);
    server_down(&s, 1);
}

static void a_job_that_cannot_read_its_mesh_fails_with_a_problem(void **state)
{
    (void)state;
    server_ctx s;
    server_init(&s, "cpu", 1);
    server_up(&s);
    cb_mesh cage, pts;
    size_t clen, plen;
    assert_int_equal(fx_cube(&cage, -1, 1), CB_OK);
    char *ctext = obj_text(&cage, &clen), *ptext = points_obj(50, 0.5, 5, &pts, &plen);
    char cid[80], mid[80], job[64];
    upload("/v1/cages", ctext, clen, 201, cid);
    upload("/v1/meshes", ptext, plen, 201, mid);
    server_down(&s, 0);
    /* The same store under a lower --max-vertices: the stored mesh is now
     * over the limit, and the job says so. */
    s.cfg.max_vertices = 10;
    server_up(&s);
    assert_int_equal(post_binding(mid, cid, "mvc", "fp64", "{}", job, NULL), 202);
    json_t *o = wait_job(job, 30);
    assert_non_null(o);
    assert_string_equal(jstr(o, "state"), "failed");
    json_t *e = json_object_get(o, "error");
    assert_true(json_is_object(e));
    assert_int_equal(json_integer_value(json_object_get(e, "status")), 422);
    assert_string_equal(jstr(e, "type"), "urn:cagebind:problem:mesh-unreadable");
    assert_non_null(strstr(jstr(e, "detail"), "reading the mesh"));
    char inst[96];
    snprintf(inst, sizeof inst, "/v1/jobs/%s", job);
    assert_string_equal(jstr(e, "instance"), inst);
    json_decref(o);
    /* A failed job is retried by posting again: a new job. */
    char job2[64];
    assert_int_equal(post_binding(mid, cid, "mvc", "fp64", "{}", job2, NULL), 202);
    assert_string_not_equal(job, job2);
    json_decref(wait_job(job2, 30));
    free(ctext);
    free(ptext);
    cb_mesh_free(&cage);
    cb_mesh_free(&pts);
    server_down(&s, 1);
}

static void a_job_interrupted_by_a_restart_finishes_after_it(void **state)
{
    (void)state;
    server_ctx s;
    server_init(&s, "cpu", 1);
    server_up(&s);
    cb_mesh cage, pts;
    size_t clen, plen;
    assert_int_equal(fx_icosphere(&cage, 2, 1.0), CB_OK);
    char *ctext = obj_text(&cage, &clen), *ptext = points_obj(15000, 0.5, 11, &pts, &plen);
    char cid[80], mid[80], job[64], path[128];
    upload("/v1/cages", ctext, clen, 201, cid);
    upload("/v1/meshes", ptext, plen, 201, mid);
    assert_int_equal(post_binding(mid, cid, "mvc", "fp64", "{}", job, NULL), 202);
    snprintf(path, sizeof path, "/v1/jobs/%s", job);
    int running = 0;
    long long total = 0;
    for (int i = 0; i < 2000 && !total; i++) {
        resp jr = http("GET", path, NULL, 0, NULL, NULL);
        json_t *jo = body_json(&jr);
        running = strcmp(jstr(jo, "state"), "running") == 0;
        json_t *pr = json_object_get(jo, "progress");
        if (running)
            total = json_integer_value(json_object_get(pr, "total"));
        if (running && total) {
            char ra[8];
            assert_string_equal(header(&jr, "Retry-After", ra, sizeof ra), "1");
            assert_true(json_integer_value(json_object_get(pr, "done")) <= total);
        }
        json_decref(jo);
        resp_free(&jr);
        if (!total)
            usleep(5000);
    }
    assert_true(running);
    assert_int_equal(total, 15000); /* progress counts the mesh's points */
    server_down(&s, 0);

    /* Stopped mid-job: the store holds it as queued again. */
    cbd_store *st;
    char msg[256];
    cbd_job_row row;
    assert_int_equal(cbd_store_open(s.dir, &st, msg, sizeof msg), 0);
    assert_int_equal(cbd_store_job_get(st, job, &row), 1);
    assert_string_equal(row.state, "queued");
    cbd_job_row_free(&row);
    cbd_store_close(st);

    server_up(&s);
    json_t *o = wait_job(job, 60);
    assert_non_null(o);
    assert_string_equal(jstr(o, "state"), "succeeded");
    char bpath[200];
    snprintf(bpath, sizeof bpath, "/v1/bindings/%s", jstr(o, "binding"));
    json_decref(o);
    resp r = http("GET", bpath, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    o = body_json(&r);
    assert_int_equal(json_integer_value(json_object_get(o, "points")), 15000);
    size_t cols = (size_t)json_integer_value(json_object_get(o, "columns"));
    assert_int_equal(cols, cage.nverts);
    json_decref(o);
    resp_free(&r);
    /* ... and its weights are downloadable. */
    snprintf(bpath + strlen(bpath), sizeof bpath - strlen(bpath), "/weights?dtype=f32");
    r = http("GET", bpath, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    char sh[64];
    snprintf(sh, sizeof sh, "(15000, %zu)", cols);
    size_t off = npy_check(r.body, r.len, "<f4", sh);
    assert_int_equal(r.len, off + 15000 * cols * 4);
    resp_free(&r);
    /* Uploads survived the restart too. */
    upload("/v1/cages", ctext, clen, 200, cid);
    free(ctext);
    free(ptext);
    cb_mesh_free(&cage);
    cb_mesh_free(&pts);
    server_down(&s, 1);
}

static void deleting_bindings_frees_their_mesh(void **state)
{
    (void)state;
    const char *methods[3] = {"mvc", "green", "mvc"}, *precs[3] = {"fp64", "fp64", "fp32"};
    char path[256], loc[256];
    for (int i = 0; i < 3; i++) {
        if (i == 2) { /* the fp32 binding still holds the mesh */
            snprintf(path, sizeof path, "/v1/meshes/%s", g_mesh);
            resp r = http("DELETE", path, NULL, 0, NULL, NULL);
            json_t *o = assert_problem(&r, 409, "in-use");
            json_decref(o);
            resp_free(&r);
        }
        assert_int_equal(post_binding(g_mesh, g_cage, methods[i], precs[i], "{}", NULL, loc), 303);
        snprintf(path, sizeof path, "%s", loc);
        resp r = http("DELETE", path, NULL, 0, NULL, NULL);
        assert_int_equal(r.status, 204);
        resp_free(&r);
        r = http("GET", path, NULL, 0, NULL, NULL);
        json_decref(assert_problem(&r, 404, "not-found"));
        resp_free(&r);
    }
    snprintf(path, sizeof path, "/v1/meshes/%s", g_mesh);
    resp r = http("DELETE", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 204);
    resp_free(&r);
    r = http("HEAD", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 404);
    resp_free(&r);
}

static void config_flags_and_files_set_every_limit(void **state)
{
    (void)state;
    cbd_config c;
    char msg[512], path[] = "/tmp/cagebind-conf-XXXXXX";
    cbd_config_defaults(&c);
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    const char *text = "# limits\nmax-body = 2M\nmax-vertices=1000\n workers = 3 \nlog-level = debug\n";
    assert_int_equal(write(fd, text, strlen(text)), (ssize_t)strlen(text));
    close(fd);
    char *argv[] = {"cagebindd", "--config", path, "--listen", "0.0.0.0:0", "--max-queue=5",
                    "--max-cage-vertices", "77", NULL};
    assert_int_equal(cbd_config_parse_args(&c, 8, argv, msg, sizeof msg), 0);
    assert_int_equal(c.max_body, 2u << 20);
    assert_int_equal(c.max_vertices, 1000);
    assert_int_equal(c.workers, 3);
    assert_int_equal(c.log_level, CBD_LOG_DEBUG);
    assert_string_equal(c.listen_host, "0.0.0.0");
    assert_int_equal(c.port, 0);
    assert_int_equal(c.max_queue, 5);
    assert_int_equal(c.max_cage_vertices, 77);
    assert_int_equal(c.weights_cache, (size_t)1 << 30); /* default 1G */
    char *wc[] = {"cagebindd", "--weights-cache", "64M", NULL};
    assert_int_equal(cbd_config_parse_args(&c, 3, wc, msg, sizeof msg), 0);
    assert_int_equal(c.weights_cache, (size_t)64 << 20);
    char *wc0[] = {"cagebindd", "--weights-cache=0", NULL};
    assert_int_equal(cbd_config_parse_args(&c, 2, wc0, msg, sizeof msg), 0);
    assert_int_equal(c.weights_cache, 0);
    char *wcbad[] = {"cagebindd", "--weights-cache", "-1", NULL};
    assert_int_equal(cbd_config_parse_args(&c, 3, wcbad, msg, sizeof msg), -1);
    assert_non_null(strstr(msg, "--weights-cache"));
    /* Errors name the file and line, or the flag. */
    FILE *f = fopen(path, "w");
    fputs("workers = 2\nmax-body = lots\n", f);
    fclose(f);
    assert_int_equal(cbd_config_load_file(&c, path, msg, sizeof msg), -1);
    assert_non_null(strstr(msg, ":2: --max-body"));
    char *bad[] = {"cagebindd", "--listen", "localhost", NULL};
    assert_int_equal(cbd_config_parse_args(&c, 3, bad, msg, sizeof msg), -1);
    assert_non_null(strstr(msg, "--listen"));
    char *unknown[] = {"cagebindd", "--frobnicate", "1", NULL};
    assert_int_equal(cbd_config_parse_args(&c, 3, unknown, msg, sizeof msg), -1);
    assert_non_null(strstr(msg, "frobnicate"));
    unlink(path);
}

/* 1 when this host can bind the IPv6 loopback (containers may lack it). */
static int have_ipv6_loopback(void)
{
    int fd = socket(AF_INET6, SOCK_STREAM, 0);
    struct sockaddr_in6 sa;
    memset(&sa, 0, sizeof sa);
    sa.sin6_family = AF_INET6;
    sa.sin6_addr = in6addr_loopback;
    int ok = fd >= 0 && bind(fd, (struct sockaddr *)&sa, sizeof sa) == 0;
    if (fd >= 0)
        close(fd);
    return ok;
}

static void the_daemon_listens_on_an_ipv6_address_in_brackets(void **state)
{
    (void)state;
    cbd_config c;
    char msg[512];
    cbd_config_defaults(&c);
    char *argv[] = {"cagebindd", "--listen", "[::1]:0", NULL};
    assert_int_equal(cbd_config_parse_args(&c, 3, argv, msg, sizeof msg), 0);
    assert_string_equal(c.listen_host, "::1");
    assert_int_equal(c.port, 0);
    char *bare[] = {"cagebindd", "--listen", "::1:80", NULL};
    assert_int_equal(cbd_config_parse_args(&c, 3, bare, msg, sizeof msg), -1);
    assert_non_null(strstr(msg, "[ADDR]:PORT"));
    char *nobr[] = {"cagebindd", "--listen", "[::1]80", NULL};
    assert_int_equal(cbd_config_parse_args(&c, 3, nobr, msg, sizeof msg), -1);
    if (!have_ipv6_loopback()) {
        fprintf(stderr, "no IPv6 loopback here: not starting a v6 server\n");
        return;
    }
    server_ctx s;
    server_init(&s, "cpu", 1);
    snprintf(s.cfg.listen_host, sizeof s.cfg.listen_host, "::1");
    assert_int_equal(cbd_server_start(&s.cfg, &s.srv, msg, sizeof msg), 0);
    snprintf(g_base, sizeof g_base, "http://[::1]:%d", cbd_server_port(s.srv));
    resp r = http("GET", "/livez", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);
    server_down(&s, 1);
    /* An address that is neither family is refused at start. */
    server_init(&s, "cpu", 1);
    snprintf(s.cfg.listen_host, sizeof s.cfg.listen_host, "::zz");
    assert_int_equal(cbd_server_start(&s.cfg, &s.srv, msg, sizeof msg), -1);
    assert_non_null(strstr(msg, "not an IPv6 address"));
    rm_rf(s.dir);
}

/* -------------------------------------------------------- review: inputs */

static void a_deform_with_an_unknown_dtype_is_400_before_any_work(void **state)
{
    (void)state;
    char loc[256], path[512], hv[64];
    assert_int_equal(post_binding(g_mesh, g_cage, "mvc", "fp64", "{}", NULL, loc), 303);
    size_t clen;
    char *ctext = obj_text(&g_cage_mesh, &clen);
    snprintf(path, sizeof path, "%s/deform?format=npy&dtype=f16", loc);
    resp r = http("POST", path, ctext, clen, "Content-Type: model/obj", NULL);
    json_t *o = assert_problem(&r, 400, "bad-parameter");
    assert_string_equal(detail_of(o), "dtype=f16: expected f32 or f64");
    /* Refused before the weights were looked up. */
    assert_null(header(&r, "X-Weights-Cache", hv, sizeof hv));
    json_decref(o);
    resp_free(&r);
    snprintf(path, sizeof path, "%s/deform?format=npy&dtype=f32", loc);
    r = http("POST", path, ctext, clen, "Content-Type: model/obj", NULL);
    assert_int_equal(r.status, 200);
    char shape[64];
    snprintf(shape, sizeof shape, "(%zu, 3)", g_mesh_mesh.nverts);
    size_t off = npy_check(r.body, r.len, "<f4", shape);
    assert_int_equal(r.len, off + g_mesh_mesh.nverts * 3 * 4);
    resp_free(&r);
    free(ctext);
}

static void problems_keep_their_json_body_when_the_url_is_not_utf8(void **state)
{
    (void)state;
    /* %FF decodes to a byte that is not UTF-8; the problem used to have an
     * empty body because jansson refused the detail. */
    resp r = http("GET", "/v1/jobs/%FF%C3", NULL, 0, NULL, NULL);
    json_t *o = assert_problem(&r, 404, "not-found");
    assert_string_equal(detail_of(o), "no job with id ??");
    assert_string_equal(json_string_value(json_object_get(o, "instance")), "/v1/jobs/??");
    json_decref(o);
    resp_free(&r);
    r = http("GET", "/v1/jobs?after=%E2%82%AC%ED%A0%80", NULL, 0, NULL, NULL);
    o = assert_problem(&r, 400, "bad-parameter");
    assert_string_equal(detail_of(o), "after=\xe2\x82\xac???: no such job");
    json_decref(o);
    resp_free(&r);
    /* A detail cut inside a character (the 1500-byte buffer) stays JSON. */
    char *t = cbd_problem_text(404, "not-found", "x\xe2\x82", "/a\xff\xf0\x9f\x98\x80");
    assert_non_null(t);
    o = json_loads(t, 0, NULL);
    assert_non_null(o);
    assert_string_equal(detail_of(o), "x??");
    assert_string_equal(json_string_value(json_object_get(o, "instance")), "/a?\xf0\x9f\x98\x80");
    json_decref(o);
    free(t);
}

/* Entries of DIR whose name starts with "up-" (upload temp files). */
static int count_upload_temps(const char *dir)
{
    char path[400];
    snprintf(path, sizeof path, "%s/tmp", dir);
    DIR *d = opendir(path);
    if (!d)
        return -1;
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d)))
        n += strncmp(e->d_name, "up-", 3) == 0;
    closedir(d);
    return n;
}

static void an_aborted_upload_leaves_no_temp_file_and_no_object(void **state)
{
    (void)state;
    int port = atoi(strrchr(g_base, ':') + 1);
    const char *kinds[2] = {"meshes", "cages"};
    for (int k = 0; k < 2; k++) {
        int fd = socket(AF_INET, SOCK_STREAM, 0);
        assert_true(fd >= 0);
        struct sockaddr_in sa;
        memset(&sa, 0, sizeof sa);
        sa.sin_family = AF_INET;
        sa.sin_port = htons((uint16_t)port);
        sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        assert_int_equal(connect(fd, (struct sockaddr *)&sa, sizeof sa), 0);
        char req[512];
        /* k = 0: Content-Length larger than what is sent; k = 1: chunked,
         * cut off inside a chunk. */
        int n = k == 0 ? snprintf(req, sizeof req, "POST /v1/%s HTTP/1.1\r\nHost: x\r\n"
                                  "Content-Type: model/obj\r\nContent-Length: 100000\r\n\r\n"
                                  "v 0 0 0\nv 1 0 0\n", kinds[k])
                       : snprintf(req, sizeof req, "POST /v1/%s HTTP/1.1\r\nHost: x\r\n"
                                  "Transfer-Encoding: chunked\r\n\r\n400\r\nv 0 0 0\n", kinds[k]);
        assert_int_equal(send(fd, req, (size_t)n, 0), n);
        /* The body has reached the temp file before the client goes away. */
        int seen = 0;
        for (int i = 0; i < 500 && !seen; i++) {
            seen = count_upload_temps(g_main.dir) > 0;
            if (!seen)
                usleep(2000);
        }
        assert_true(seen);
        close(fd);
        int left = 1;
        for (int i = 0; i < 500 && left; i++) {
            left = count_upload_temps(g_main.dir);
            if (left)
                usleep(10000);
        }
        assert_int_equal(left, 0);
    }
    /* The daemon still answers and stored nothing for either upload. */
    resp r = http("GET", "/v1/jobs?limit=1", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);
    char id[80], path[200];
    cb_sha256_hex("v 0 0 0\nv 1 0 0\n", 16, id);
    snprintf(path, sizeof path, "/v1/meshes/%s", id);
    r = http("HEAD", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 404);
    resp_free(&r);
}

static void ids_that_are_not_content_hashes_never_reach_the_filesystem(void **state)
{
    (void)state;
    /* A file the traversal ids would name if they were joined to the blob
     * directory: it must survive, and none of them may find it. */
    char victim[400];
    snprintf(victim, sizeof victim, "%s/victim", g_main.dir);
    FILE *f = fopen(victim, "w");
    assert_non_null(f);
    fputs("keep", f);
    fclose(f);
    const char *ids[] = {"sha256:..%2F..%2F..%2Fvictim", "..%2F..%2F..%2Fvictim",
                         "sha256:%2E%2E", "sha256:ABCDEF",
                         "sha256:000000000000000000000000000000000000000000000000000000000000000g"};
    const char *pre[] = {"/v1/meshes/", "/v1/cages/", "/v1/bindings/", "/v1/bindings/"};
    const char *post[] = {"?download=1", "?download=1", "/weights", ""};
    char path[400];
    for (size_t i = 0; i < sizeof ids / sizeof ids[0]; i++) {
        for (size_t k = 0; k < 4; k++) {
            snprintf(path, sizeof path, "%s%s%s", pre[k], ids[i], post[k]);
            resp r = http("GET", path, NULL, 0, NULL, NULL);
            assert_int_equal(r.status, 404);
            assert_null(strstr(r.body, "keep"));
            resp_free(&r);
        }
        snprintf(path, sizeof path, "/v1/bindings/%s/deform", ids[i]);
        resp r = http("POST", path, "x", 1, NULL, NULL);
        json_decref(assert_problem(&r, 404, "not-found"));
        resp_free(&r);
        snprintf(path, sizeof path, "/v1/meshes/%s", ids[i]);
        r = http("DELETE", path, NULL, 0, NULL, NULL);
        assert_int_equal(r.status, 404);
        resp_free(&r);
    }
    struct stat sb;
    assert_int_equal(stat(victim, &sb), 0);
    assert_int_equal(sb.st_size, 4);
    unlink(victim);
}

/* An upload racing a delete of the same content: the delete checks for the
 * object's row and unlinks the blob; an upload that found the blob already
 * present and inserted its row afterwards used to leave a row whose blob
 * was gone (GET answered 200, ?download=1 answered 500). */
typedef struct race_ctx {
    cbd_store *store;
    pthread_barrier_t *bar;
    const char *id;
    int put;
    int rc;
} race_ctx;

static void race_upload(race_ctx *c)
{
    char tmp[1200];
    int fd = cbd_store_temp(c->store, tmp, sizeof tmp);
    c->rc = fd < 0 || write(fd, "abc", 3) != 3;
    if (fd >= 0)
        close(fd);
    if (c->bar) /* racing: meet the delete right at the commit */
        pthread_barrier_wait(c->bar);
    if (!c->rc)
        c->rc = cbd_store_commit_object(c->store, "meshes", tmp, c->id, 3, "model/obj", "{}");
}

/* The weights blob "abc" committed with binding row id (put == 2). */
static void race_bind(race_ctx *c, const char *binding)
{
    char tmp[1200];
    cbd_binding_row b;
    memset(&b, 0, sizeof b);
    snprintf(b.id, sizeof b.id, "%s", binding);
    snprintf(b.mesh, sizeof b.mesh, "m");
    snprintf(b.cage, sizeof b.cage, "c");
    snprintf(b.weights, sizeof b.weights, "%s", c->id);
    b.meta = (char *)"{}";
    int fd = cbd_store_temp(c->store, tmp, sizeof tmp);
    c->rc = fd < 0 || write(fd, "abc", 3) != 3;
    if (fd >= 0)
        close(fd);
    if (c->bar)
        pthread_barrier_wait(c->bar);
    if (!c->rc)
        c->rc = cbd_store_commit_binding(c->store, tmp, 3, &b);
}

static void *race_main(void *p)
{
    race_ctx *c = p;
    if (!c->put)
        pthread_barrier_wait(c->bar);
    if (c->put == 2) {
        race_bind(c, "sha256:b");
    } else if (c->put == 3) {
        pthread_barrier_wait(c->bar);
        c->rc = cbd_store_binding_delete(c->store, "sha256:a") == 0 ? 0 : 1;
    } else if (c->put) {
        race_upload(c);
    } else {
        char by[72];
        c->rc = cbd_store_object_delete(c->store, "meshes", c->id, by) == 0 ? 0 : 1;
    }
    return NULL;
}

static void an_upload_racing_a_delete_never_leaves_a_row_without_its_blob(void **state)
{
    (void)state;
    char dir[] = "/tmp/cagebind-race-XXXXXX", msg[256], path[1200];
    assert_non_null(mkdtemp(dir));
    cbd_store *store = NULL;
    assert_int_equal(cbd_store_open(dir, &store, msg, sizeof msg), 0);
    const char *id = "sha256:ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
    cbd_store_blob_path(store, id, path, sizeof path);
    pthread_barrier_t bar;
    pthread_barrier_init(&bar, NULL, 2);
    int orphans = 0;
    for (int round = 0; round < 1500; round++) {
        race_ctx pre = {store, NULL, id, 1, 0};
        race_upload(&pre); /* present before the race */
        assert_int_equal(pre.rc, 0);
        race_ctx up = {store, &bar, id, 1, 0}, del = {store, &bar, id, 0, 0};
        pthread_t a, b;
        assert_int_equal(pthread_create(&a, NULL, race_main, &up), 0);
        assert_int_equal(pthread_create(&b, NULL, race_main, &del), 0);
        pthread_join(a, NULL);
        pthread_join(b, NULL);
        assert_int_equal(up.rc, 0);
        struct stat sb;
        if (cbd_store_object_get(store, "meshes", id, NULL, NULL) == 1 && stat(path, &sb) != 0)
            orphans++;
        char by[72];
        cbd_store_object_delete(store, "meshes", id, by);
    }
    assert_int_equal(orphans, 0);
    assert_int_equal(cbd_store_bytes(store), 0);
    pthread_barrier_destroy(&bar);
    cbd_store_close(store);
    rm_rf(dir);
}

/* Two bindings whose weights are byte-identical share one blob: deleting
 * one while the other's job stores its weights must not unlink the blob
 * under the new row. */
static void a_binding_stored_while_its_weights_twin_is_deleted_keeps_its_blob(void **state)
{
    (void)state;
    char dir[] = "/tmp/cagebind-race-XXXXXX", msg[256], path[1200];
    assert_non_null(mkdtemp(dir));
    cbd_store *store = NULL;
    assert_int_equal(cbd_store_open(dir, &store, msg, sizeof msg), 0);
    const char *id = "sha256:ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
    cbd_store_blob_path(store, id, path, sizeof path);
    pthread_barrier_t bar;
    pthread_barrier_init(&bar, NULL, 2);
    int orphans = 0;
    for (int round = 0; round < 1500; round++) {
        race_ctx pre = {store, NULL, id, 2, 0};
        race_bind(&pre, "sha256:a"); /* the twin, present before the race */
        assert_int_equal(pre.rc, 0);
        race_ctx put = {store, &bar, id, 2, 0}, del = {store, &bar, id, 3, 0};
        pthread_t a, b;
        assert_int_equal(pthread_create(&a, NULL, race_main, &put), 0);
        assert_int_equal(pthread_create(&b, NULL, race_main, &del), 0);
        pthread_join(a, NULL);
        pthread_join(b, NULL);
        assert_int_equal(put.rc, 0);
        assert_int_equal(del.rc, 0);
        cbd_binding_row row;
        struct stat sb;
        assert_int_equal(cbd_store_binding_get(store, "sha256:b", &row), 1);
        orphans += stat(path, &sb) != 0;
        cbd_binding_row_free(&row);
        assert_int_equal(cbd_store_binding_delete(store, "sha256:b"), 0);
        assert_int_not_equal(stat(path, &sb), 0); /* the last user took it along */
    }
    assert_int_equal(orphans, 0);
    pthread_barrier_destroy(&bar);
    cbd_store_close(store);
    rm_rf(dir);
}

int main(void)
{
    curl_global_init(CURL_GLOBAL_ALL);
    const struct CMUnitTest shared[] = {
        cmocka_unit_test(uploads_get_content_ids_and_are_idempotent),
        cmocka_unit_test(a_refused_cage_is_422_with_reasons_and_report),
        cmocka_unit_test(a_malformed_mesh_is_422_naming_the_line),
        cmocka_unit_test(bind_job_weights_match_the_cpu_reference),
        cmocka_unit_test(an_fp32_binding_is_close_to_the_fp64_reference),
        cmocka_unit_test(deform_round_trips_reproduce_rest_and_translation),
        cmocka_unit_test(a_deform_with_an_unknown_dtype_is_400_before_any_work),
        cmocka_unit_test(problems_keep_their_json_body_when_the_url_is_not_utf8),
        cmocka_unit_test(an_aborted_upload_leaves_no_temp_file_and_no_object),
        cmocka_unit_test(ids_that_are_not_content_hashes_never_reach_the_filesystem),
        cmocka_unit_test(harmonic_and_imvc_bindings_are_partitions_of_unity_with_reports),
        cmocka_unit_test(harmonic_defaults_and_explicit_defaults_are_one_binding),
        cmocka_unit_test(a_solver_without_a_device_version_runs_on_the_cpu_and_says_so),
        cmocka_unit_test(bad_method_params_are_422_naming_the_field),
        cmocka_unit_test(deform_reuses_cached_weights_and_head_describes_the_download),
        cmocka_unit_test(errors_are_problem_json_with_precise_details),
        cmocka_unit_test(sixteen_concurrent_clients_upload_bind_and_deform),
        cmocka_unit_test(metrics_count_requests_and_expose_gauges),
        cmocka_unit_test(every_route_is_documented_and_every_documented_route_exists),
        cmocka_unit_test(deleting_bindings_frees_their_mesh),
    };
    const struct CMUnitTest own[] = {
        cmocka_unit_test(config_flags_and_files_set_every_limit),
        cmocka_unit_test(the_weights_cache_evicts_by_bytes_but_never_frees_held_entries),
        cmocka_unit_test(the_daemon_listens_on_an_ipv6_address_in_brackets),
        cmocka_unit_test(limits_queue_full_and_cancel),
        cmocka_unit_test(deform_over_the_limit_is_413),
        cmocka_unit_test(a_job_that_cannot_read_its_mesh_fails_with_a_problem),
        cmocka_unit_test(a_job_interrupted_by_a_restart_finishes_after_it),
        cmocka_unit_test(an_upload_racing_a_delete_never_leaves_a_row_without_its_blob),
        cmocka_unit_test(a_binding_stored_while_its_weights_twin_is_deleted_keeps_its_blob),
    };
    int failed = cmocka_run_group_tests_name("api", shared, main_setup, main_teardown);
    failed += cmocka_run_group_tests_name("api_own_servers", own, NULL, NULL);
    curl_global_cleanup();
    return failed;
}
