/* The API tests' shared harness: see harness.h. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <curl/curl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>

#include "fixtures.h"
#include "harness.h"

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

typedef struct buf {
    char *p;
    size_t n;
} buf;

static size_t on_data(char *p, size_t sz, size_t n, void *user)
{
    buf *b = user;
    size_t k = sz * n;
    char *q = realloc(b->p, b->n + k + 1);
    if (!q) return 0;
    memcpy(q + b->n, p, k);
    b->p = q;
    b->n += k;
    b->p[b->n] = 0;
    return k;
}

char g_base[64];
char g_auth[256];

resp http(const char *method, const char *path, const void *body, size_t len, const char *h1,
          const char *h2)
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
    if (h1) hl = curl_slist_append(hl, h1);
    if (h2) hl = curl_slist_append(hl, h2);
    if (g_auth[0]) hl = curl_slist_append(hl, g_auth);
    /* A body goes with the type the caller names; else application/json
     * to POST /v1/bindings, as every client sends, and none elsewhere (the
     * server sniffs uploads), never curl's form default, which is refused. */
    int typed = (h1 && strncasecmp(h1, "Content-Type:", 13) == 0) ||
                (h2 && strncasecmp(h2, "Content-Type:", 13) == 0);
    if (body && !typed)
        hl = curl_slist_append(hl, strcmp(path, "/v1/bindings") == 0 && strcmp(method, "POS"
                                                                                       "T") == 0
                                       ? "Content-Type: application/json"
                                       : "Content-Type:");
    curl_easy_setopt(c, CURLOPT_URL, url);
    curl_easy_setopt(c, CURLOPT_CUSTOMREQUEST, method);
    if (strcmp(method, "HEAD") == 0) curl_easy_setopt(c, CURLOPT_NOBODY, 1L);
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

void resp_free(resp *r)
{
    free(r->body);
    free(r->hdrs);
}

const char *header(const resp *r, const char *name, char *out, size_t cap)
{
    size_t nl = strlen(name);
    for (const char *p = r->hdrs; p && *p;) {
        const char *e = strstr(p, "\r\n");
        if (!e) break;
        if ((size_t)(e - p) > nl && strncasecmp(p, name, nl) == 0 && p[nl] == ':') {
            const char *v = p + nl + 1;
            while (*v == ' ') v++;
            size_t k = (size_t)(e - v) < cap - 1 ? (size_t)(e - v) : cap - 1;
            memcpy(out, v, k);
            out[k] = 0;
            return out;
        }
        p = e + 2;
    }
    return NULL;
}

json_t *body_json(const resp *r)
{
    return json_loadb(r->body, r->len, 0, NULL);
}

json_t *assert_problem(const resp *r, long status, const char *slug)
{
    char ct[128];
    if (r->status != status)
        fprintf(stderr, "expected %ld, got %ld: %.*s\n", status, r->status, (int)r->len,
                r->body);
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

const char *detail_of(json_t *o)
{
    return json_string_value(json_object_get(o, "detail"));
}

const char *jstr(json_t *o, const char *k)
{
    return json_string_value(json_object_get(o, k));
}

/* --------------------------------------------------------------- servers */

void server_up(server_ctx *s)
{
    char msg[512];
    s->srv = NULL;
    assert_int_equal(cbd_server_start(&s->cfg, &s->srv, msg, sizeof msg), 0);
    snprintf(g_base, sizeof g_base, "http://127.0.0.1:%d", cbd_server_port(s->srv));
    for (int i = 0; i < 3000 && !cbd_server_ready(s->srv); i++) usleep(10000);
    assert_true(cbd_server_ready(s->srv));
}

void server_init(server_ctx *s, const char *engine, int workers)
{
    memset(s, 0, sizeof *s);
    snprintf(s->prev_base, sizeof s->prev_base, "%s", g_base);
    snprintf(s->dir, sizeof s->dir, "/tmp/cagebind-api-XXXXXX");
    assert_non_null(mkdtemp(s->dir));
    cbd_config_defaults(&s->cfg);
    s->cfg.port = 0;
    s->cfg.workers = workers;
    s->cfg.log_level = CBD_LOG_WARN;
    snprintf(s->cfg.data_dir, sizeof s->cfg.data_dir, "%s", s->dir);
    snprintf(s->cfg.engine, sizeof s->cfg.engine, "%s", engine);
}

void rm_rf(const char *dir)
{
    char cmd[400];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0) fprintf(stderr, "cannot remove %s\n", dir);
}

void server_down(server_ctx *s, int remove)
{
    cbd_server_stop(s->srv);
    s->srv = NULL;
    snprintf(g_base, sizeof g_base, "%s", s->prev_base);
    if (remove) rm_rf(s->dir);
}

server_ctx api_main;

int api_main_setup(void **state)
{
    (void)state;
    server_init(&api_main, "auto", 2);
    server_up(&api_main);
    return 0;
}

int api_main_teardown(void **state)
{
    (void)state;
    server_down(&api_main, 1);
    return 0;
}

void api_init(void)
{
    curl_global_init(CURL_GLOBAL_ALL);
    const char *only = getenv("CB_TEST_FILTER"), *skip = getenv("CB_TEST_SKIP");
    if (only && *only) cmocka_set_test_filter(only);
    if (skip && *skip) cmocka_set_skip_filter(skip);
}

void api_done(void)
{
    curl_global_cleanup();
}

/* ------------------------------------------------------------- test data */

char *obj_text(const cb_mesh *m, size_t *len)
{
    char *p = NULL;
    size_t n = 0;
    FILE *f = open_memstream(&p, &n);
    for (size_t i = 0; i < m->nverts; i++)
        fprintf(f, "v %.17g %.17g %.17g\n", m->verts[3 * i], m->verts[3 * i + 1],
                m->verts[3 * i + 2]);
    for (size_t t = 0; t < m->ntris; t++)
        fprintf(f, "f %u %u %u\n", m->tris[3 * t] + 1, m->tris[3 * t + 1] + 1,
                m->tris[3 * t + 2] + 1);
    fclose(f);
    *len = n;
    return p;
}

char *points_obj(size_t n, double h, unsigned long long seed, cb_mesh *m, size_t *len)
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

/* OBJ text of m after a comment line naming the test. */
static char *named_obj(const cb_mesh *m, const char *name, size_t *len)
{
    size_t n;
    char *body = obj_text(m, &n);
    size_t head = strlen(name) + 3;
    char *p = malloc(head + n + 1);
    assert_non_null(p);
    snprintf(p, head + 1, "# %s\n", name);
    memcpy(p + head, body, n + 1);
    free(body);
    *len = head + n;
    return p;
}

void pair_make(api_pair *p, const char *name)
{
    memset(p, 0, sizeof *p);
    /* Binding ids hash the geometry, not the files: a radius of its own per
     * test (0.5 within 1e-6, from the name) keeps bindings apart too. */
    uint32_t h = 2166136261u; /* FNV-1a */
    for (const char *c = name; *c; c++) h = (h ^ (unsigned char)*c) * 16777619u;
    double r = 0.5 * (1 + (double)(h % 1024 + 1) * 0x1p-30);
    assert_int_equal(fx_cube(&p->cage, -1, 1), CB_OK);
    assert_int_equal(fx_icosphere(&p->mesh, 1, r), CB_OK);
    p->cage_obj = named_obj(&p->cage, name, &p->cage_len);
    p->mesh_obj = named_obj(&p->mesh, name, &p->mesh_len);
}

void pair_setup(api_pair *p, const char *name)
{
    pair_make(p, name);
    upload("/v1/cages", p->cage_obj, p->cage_len, 201, p->cage_id);
    upload("/v1/meshes", p->mesh_obj, p->mesh_len, 201, p->mesh_id);
}

void pair_free(api_pair *p)
{
    cb_mesh_free(&p->cage);
    cb_mesh_free(&p->mesh);
    free(p->cage_obj);
    free(p->mesh_obj);
}

void upload(const char *route, const char *text, size_t len, long expect, char id[80])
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

int post_binding(const char *mesh, const char *cage, const char *method, const char *precision,
                 const char *params, char job[64], char loc[256])
{
    char body[512];
    snprintf(body, sizeof body,
             "{\"mesh\":\"%s\",\"cage\":\"%s\",\"method\":\"%s\","
             "\"precision\":\"%s\",\"params\":%s}",
             mesh, cage, method, precision, params);
    resp r = http("POST", "/v1/bindings", body, strlen(body), "Content-Type: application/json",
                  NULL);
    int status = (int)r.status;
    json_t *o = body_json(&r);
    if (job) {
        job[0] = 0;
        if (o && json_string_value(json_object_get(o, "id")))
            snprintf(job, 64, "%s", json_string_value(json_object_get(o, "id")));
    }
    if (loc && !header(&r, "Location", loc, 256)) loc[0] = 0;
    if (status >= 400) fprintf(stderr, "bind: %d %.*s\n", status, (int)r.len, r.body);
    json_decref(o);
    resp_free(&r);
    return status;
}

void bind_done(const api_pair *p, const char *method, const char *precision, const char *params,
               char binding[80])
{
    char job[64];
    assert_int_equal(post_binding(p->mesh_id, p->cage_id, method, precision, params, job, NULL),
                     202);
    json_t *j = wait_job(job, 60);
    assert_non_null(j);
    assert_string_equal(jstr(j, "state"), "succeeded");
    snprintf(binding, 80, "%s", jstr(j, "binding"));
    json_decref(j);
}

json_t *post_binding_json(const api_pair *p, const char *method, const char *params,
                          long *status, char loc[256])
{
    char body[768];
    snprintf(body, sizeof body,
             "{\"mesh\":\"%s\",\"cage\":\"%s\",\"method\":\"%s\",\"params\":%s}", p->mesh_id,
             p->cage_id, method, params);
    resp r = http("POST", "/v1/bindings", body, strlen(body), "Content-Type: application/json",
                  NULL);
    *status = r.status;
    if (loc && !header(&r, "Location", loc, 256)) loc[0] = 0;
    json_t *o = body_json(&r);
    resp_free(&r);
    return o;
}

json_t *wait_job(const char *job, double timeout)
{
    char path[128];
    snprintf(path, sizeof path, "/v1/jobs/%s", job);
    for (double t = 0; t < timeout; t += 0.01) {
        resp r = http("GET", path, NULL, 0, NULL, NULL);
        json_t *o = r.status == 200 ? body_json(&r) : NULL;
        resp_free(&r);
        if (!o) return NULL;
        const char *st = json_string_value(json_object_get(o, "state"));
        if (strcmp(st, "queued") && strcmp(st, "running")) return o;
        json_decref(o);
        usleep(10000);
    }
    return NULL;
}

resp get_weights(const char *binding, const char *query, const char *h1)
{
    char path[512];
    snprintf(path, sizeof path, "/v1/bindings/%s/weights%s", binding, query);
    return http("GET", path, NULL, 0, h1, NULL);
}

void delete_path(const char *what, const char *id)
{
    char path[200];
    snprintf(path, sizeof path, "/v1/%s/%s", what, id);
    resp r = http("DELETE", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 204);
    resp_free(&r);
}

static const void *find_bytes(const void *hay, size_t n, const void *needle, size_t k)
{
    for (size_t i = 0; k <= n && i <= n - k; i++)
        if (memcmp((const char *)hay + i, needle, k) == 0) return (const char *)hay + i;
    return NULL;
}

size_t npy_check(const char *data, size_t len, const char *descr, const char *shape)
{
    assert_true(len >= 16);
    assert_memory_equal(data, "\x93NUMPY", 6);
    size_t hl = data[6] == 1
                    ? (size_t)(unsigned char)data[8] | ((size_t)(unsigned char)data[9] << 8)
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

json_t *list_all(const char *first, const char *key, size_t limit)
{
    json_t *all = json_array();
    char url[1024];
    snprintf(url, sizeof url, "%s", first);
    for (int page = 0; page < 10000; page++) {
        resp r = http("GET", url, NULL, 0, NULL, NULL);
        assert_int_equal(r.status, 200);
        json_t *o = body_json(&r);
        json_t *items = json_object_get(o, key);
        assert_true(json_is_array(items));
        assert_true(json_array_size(items) <= limit);
        json_array_extend(all, items);
        json_t *next = json_object_get(o, "next");
        char link[1100], want[1100];
        const char *lh = header(&r, "Link", link, sizeof link);
        if (json_is_null(next)) {
            assert_null(lh);
        } else {
            assert_int_equal(json_array_size(items), limit);
            snprintf(want, sizeof want, "<%s>; rel=\"next\"", json_string_value(next));
            assert_non_null(lh);
            assert_string_equal(lh, want);
            snprintf(url, sizeof url, "%s", json_string_value(next));
        }
        int done = json_is_null(next);
        json_decref(o);
        resp_free(&r);
        if (done) return all;
    }
    fail_msg("listing %s does not end", first);
    return NULL;
}

long index_of(json_t *arr, const char *id)
{
    for (size_t i = 0; i < json_array_size(arr); i++) {
        const char *v = json_string_value(json_object_get(json_array_get(arr, i), "id"));
        if (v && strcmp(v, id) == 0) return (long)i;
    }
    return -1;
}
