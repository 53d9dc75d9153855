/* Access: bearer tokens, tenants and what each may see, quotas, the
 * per-tenant queues served round-robin, reloading the token file, and the
 * refusal to serve a non-loopback address without tokens. Each test starts
 * its own daemon with a token file of its own (tests/api/harness.h). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "api/harness.h"

/* ---------------------------------------------------------------- helpers */

typedef struct tenants {
    server_ctx s;
    char file[300];
    char admin[48], alice[48], bob[48];
} tenants;

static void add_token(const char *file, const char *name, int admin, long long qbytes,
                      long long qjobs, char token[48])
{
    cbd_tenant t;
    char msg[512];
    memset(&t, 0, sizeof t);
    snprintf(t.name, sizeof t.name, "%s", name);
    t.admin = admin;
    t.quota_bytes = qbytes;
    t.quota_jobs = qjobs;
    if (cbd_tokens_add(file, &t, token, msg, sizeof msg)) fprintf(stderr, "%s\n", msg);
    assert_true(strncmp(token, "cb_", 3) == 0 && strlen(token) == 46);
}

/* The next requests act as the tenant of this token (NULL: none). */
static void as(const char *token)
{
    if (token)
        snprintf(g_auth, sizeof g_auth, "Authorization: Bearer %s", token);
    else
        g_auth[0] = 0;
}

/* A daemon with tokens for admin, alice and bob (no quotas). */
static void tenants_up(tenants *t, int workers)
{
    memset(t, 0, sizeof *t);
    server_init(&t->s, "cpu", workers);
    snprintf(t->file, sizeof t->file, "%s/tokens", t->s.dir);
    add_token(t->file, "admin", 1, 0, 0, t->admin);
    add_token(t->file, "alice", 0, 0, 0, t->alice);
    add_token(t->file, "bob", 0, 0, 0, t->bob);
    snprintf(t->s.cfg.tokens, sizeof t->s.cfg.tokens, "%s", t->file);
    server_up(&t->s);
}

static void tenants_down(tenants *t)
{
    as(NULL);
    server_down(&t->s, 1);
}

static long status_of(const char *method, const char *path)
{
    resp r = http(method, path, NULL, 0, NULL, NULL);
    long st = r.status;
    resp_free(&r);
    return st;
}

/* Asserts the 404 an unknown id gets, with its slug. */
static void assert_not_found(const char *method, const char *path, const void *body, size_t len,
                             const char *ctype)
{
    resp r = http(method, path, body, len, ctype, NULL);
    if (r.status != 404)
        fprintf(stderr, "%s %s: %ld %.*s\n", method, path, r.status, (int)r.len, r.body);
    assert_int_equal(r.status, 404);
    if (strcmp(method, "HEAD") != 0) json_decref(assert_problem(&r, 404, "not-found"));
    resp_free(&r);
}

static json_t *get_json(const char *path, long expect)
{
    resp r = http("GET", path, NULL, 0, NULL, NULL);
    if (r.status != expect)
        fprintf(stderr, "GET %s: %ld %.*s\n", path, r.status, (int)r.len, r.body);
    assert_int_equal(r.status, expect);
    json_t *o = body_json(&r);
    resp_free(&r);
    return o;
}

static long long usage_bytes(json_t *u, const char *tenant, long long *queued);

/* ------------------------------------------------------------------ tests */

static void requests_without_a_valid_token_get_401_with_www_authenticate(void **state)
{
    (void)state;
    tenants t;
    tenants_up(&t, 1);
    char v[256];
    as(NULL);
    resp r = http("GET", "/v1/meshes", NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 401, "unauthorized"));
    assert_non_null(header(&r, "WWW-Authenticate", v, sizeof v));
    assert_true(strncmp(v, "Bearer", 6) == 0);
    resp_free(&r);
    as("cb_not-a-token");
    r = http("POST", "/v1/bindings", "{}", 2, NULL, NULL);
    json_decref(assert_problem(&r, 401, "unauthorized"));
    assert_non_null(header(&r, "WWW-Authenticate", v, sizeof v));
    assert_non_null(strstr(v, "invalid_token"));
    assert_null(strstr(r.body, "cb_not-a-token")); /* never echoed */
    resp_free(&r);
    as(NULL);
    r = http("GET", "/v1/jobs", NULL, 0, "Authorization: Basic YWxpY2U6eA==", NULL);
    json_decref(assert_problem(&r, 401, "unauthorized"));
    resp_free(&r);
    /* Probes and the viewer need none; /readyz says how access works. */
    assert_int_equal(status_of("GET", "/livez"), 200);
    json_t *o = get_json("/readyz", 200);
    assert_string_equal(jstr(o, "auth"), "tokens");
    json_decref(o);
    long ui = status_of("GET", "/ui/");
    assert_true(ui == 200 || ui == 404);
    /* /metrics is the admin's. */
    assert_int_equal(status_of("GET", "/metrics"), 401);
    as(t.alice);
    r = http("GET", "/metrics", NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 403, "forbidden"));
    resp_free(&r);
    as(t.admin);
    assert_int_equal(status_of("GET", "/metrics"), 200);
    as(t.alice);
    assert_int_equal(status_of("GET", "/v1/meshes"), 200);
    tenants_down(&t);
}

static void another_tenant_gets_404_on_every_route_of_an_object(void **state)
{
    (void)state;
    tenants t;
    tenants_up(&t, 1);
    api_pair p;
    char binding[80], job[64], path[400];
    as(t.alice);
    pair_setup(&p, "cross_tenant");
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "mvc", "fp64", "{}", job, NULL), 202);
    json_t *j = wait_job(job, 60);
    assert_non_null(j);
    snprintf(binding, sizeof binding, "%s", jstr(j, "binding"));
    json_decref(j);

    as(t.bob);
    const char *kinds[2] = {"meshes", "cages"}, *ids[2] = {p.mesh_id, p.cage_id};
    for (int i = 0; i < 2; i++) {
        snprintf(path, sizeof path, "/v1/%s/%s", kinds[i], ids[i]);
        assert_not_found("GET", path, NULL, 0, NULL);
        assert_not_found("HEAD", path, NULL, 0, NULL);
        snprintf(path, sizeof path, "/v1/%s/%s?download=1", kinds[i], ids[i]);
        assert_not_found("GET", path, NULL, 0, NULL);
        snprintf(path, sizeof path, "/v1/%s/%s/geometry", kinds[i], ids[i]);
        assert_not_found("GET", path, NULL, 0, NULL);
        snprintf(path, sizeof path, "/v1/%s/%s", kinds[i], ids[i]);
        assert_not_found("DELETE", path, NULL, 0, NULL);
    }
    const char *sub[] = {"", "/sidecar", "/weights"};
    for (int i = 0; i < 3; i++) {
        snprintf(path, sizeof path, "/v1/bindings/%s%s", binding, sub[i]);
        assert_not_found("GET", path, NULL, 0, NULL);
    }
    snprintf(path, sizeof path, "/v1/bindings/%s/weights", binding);
    assert_not_found("HEAD", path, NULL, 0, NULL);
    snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=obj", binding);
    assert_not_found("POST", path, p.cage_obj, p.cage_len, "Content-Type: model/obj");
    snprintf(path, sizeof path, "/v1/bindings/%s", binding);
    assert_not_found("DELETE", path, NULL, 0, NULL);
    snprintf(path, sizeof path, "/v1/jobs/%s", job);
    assert_not_found("GET", path, NULL, 0, NULL);
    assert_not_found("DELETE", path, NULL, 0, NULL);
    snprintf(path, sizeof path, "/v1/jobs/%s:cancel", job);
    assert_not_found("POST", path, NULL, 0, NULL);
    /* A reference to them is one to nothing; listings hold none of them,
     * and a cursor naming one is as unknown as any. */
    char body[400];
    snprintf(body, sizeof body, "{\"mesh\":\"%s\",\"cage\":\"%s\",\"method\":\"mvc\"}",
             p.mesh_id, p.cage_id);
    resp r = http("POST", "/v1/bindings", body, strlen(body), NULL, NULL);
    json_decref(assert_problem(&r, 422, "unknown-reference"));
    resp_free(&r);
    const char *lists[4][2] = {{"/v1/meshes", "meshes"},
                               {"/v1/cages", "cages"},
                               {"/v1/bindings", "bindings"},
                               {"/v1/jobs", "jobs"}};
    for (int i = 0; i < 4; i++) {
        json_t *o = get_json(lists[i][0], 200);
        assert_int_equal(json_array_size(json_object_get(o, lists[i][1])), 0);
        json_decref(o);
    }
    snprintf(path, sizeof path, "/v1/jobs?after=%s", job);
    assert_int_equal(status_of("GET", path), 400);
    snprintf(path, sizeof path, "/v1/meshes?after=%s", p.mesh_id);
    assert_int_equal(status_of("GET", path), 400);

    /* Nothing bob tried changed alice's data; the admin sees it all. */
    as(t.alice);
    snprintf(path, sizeof path, "/v1/bindings/%s", binding);
    assert_int_equal(status_of("GET", path), 200);
    snprintf(path, sizeof path, "/v1/jobs/%s", job);
    assert_int_equal(status_of("GET", path), 200);
    json_t *o = get_json("/v1/meshes", 200);
    assert_int_equal(index_of(json_object_get(o, "meshes"), p.mesh_id), 0);
    json_decref(o);
    as(t.admin);
    o = get_json("/v1/jobs", 200);
    assert_true(index_of(json_object_get(o, "jobs"), job) >= 0);
    json_decref(o);
    snprintf(path, sizeof path, "/v1/bindings/%s/weights", binding);
    assert_int_equal(status_of("GET", path), 200);
    pair_free(&p);
    tenants_down(&t);
}

static void identical_content_is_new_to_each_tenant(void **state)
{
    (void)state;
    tenants t;
    tenants_up(&t, 1);
    api_pair p;
    char id[80], binding[80], job[64], path[400];
    pair_make(&p, "shared_content");
    as(t.alice);
    upload("/v1/meshes", p.mesh_obj, p.mesh_len, 201, p.mesh_id);
    upload("/v1/cages", p.cage_obj, p.cage_len, 201, p.cage_id);
    upload("/v1/meshes", p.mesh_obj, p.mesh_len, 200, id);
    bind_done(&p, "mvc", "fp64", "{}", binding);

    usleep(20000); /* bob's upload is later by the clock's milliseconds */
    as(t.bob);
    upload("/v1/meshes", p.mesh_obj, p.mesh_len, 201, id);
    assert_string_equal(id, p.mesh_id);
    upload("/v1/meshes", p.mesh_obj, p.mesh_len, 200, id);
    upload("/v1/cages", p.cage_obj, p.cage_len, 201, id);
    /* The binding exists, alice's: bob gets a job of his own, not a 303. */
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "mvc", "fp64", "{}", job, NULL), 202);
    json_t *j = wait_job(job, 60);
    assert_non_null(j);
    assert_string_equal(jstr(j, "state"), "succeeded");
    assert_string_equal(jstr(j, "binding"), binding);
    json_decref(j);
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "mvc", "fp64", "{}", NULL, NULL), 303);
    /* What he reads is his: his job, his time of upload. */
    snprintf(path, sizeof path, "/v1/bindings/%s", binding);
    json_t *meta = get_json(path, 200);
    assert_string_equal(jstr(meta, "job"), job);
    json_decref(meta);
    json_t *bl = get_json("/v1/bindings", 200);
    assert_string_equal(jstr(json_array_get(json_object_get(bl, "bindings"), 0), "job"), job);
    json_decref(bl);
    as(t.alice);
    snprintf(path, sizeof path, "/v1/meshes/%s", p.mesh_id);
    json_t *am = get_json(path, 200);
    as(t.bob);
    json_t *bm = get_json(path, 200);
    assert_true(strcmp(jstr(bm, "created"), jstr(am, "created")) > 0);
    json_decref(am);
    json_decref(bm);
    snprintf(path, sizeof path, "/v1/bindings/%s/weights", binding);
    assert_int_equal(status_of("GET", path), 200);
    /* His delete is his: in use by his binding first, then gone for him
     * alone. */
    snprintf(path, sizeof path, "/v1/meshes/%s", p.mesh_id);
    resp r = http("DELETE", path, NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 409, "in-use"));
    resp_free(&r);
    delete_path("bindings", binding);
    delete_path("meshes", p.mesh_id);
    assert_int_equal(status_of("GET", path), 404);
    snprintf(path, sizeof path, "/v1/bindings/%s", binding);
    assert_int_equal(status_of("GET", path), 404);

    as(t.alice);
    snprintf(path, sizeof path, "/v1/meshes/%s", p.mesh_id);
    assert_int_equal(status_of("GET", path), 200);
    snprintf(path, sizeof path, "/v1/bindings/%s/weights", binding);
    assert_int_equal(status_of("GET", path), 200);
    /* Alice's deletes take the objects and their blobs away. */
    delete_path("bindings", binding);
    delete_path("meshes", p.mesh_id);
    as(t.admin);
    snprintf(path, sizeof path, "/v1/meshes/%s", p.mesh_id);
    assert_int_equal(status_of("GET", path), 404);
    char blob[400];
    cbd_store_blob_path(cbd_server_store(t.s.srv), p.mesh_id, blob, sizeof blob);
    assert_int_equal(access(blob, F_OK), -1);
    pair_free(&p);
    tenants_down(&t);
}

static void another_tenants_queued_bind_is_not_shared_but_run_for_each(void **state)
{
    (void)state;
    tenants t;
    tenants_up(&t, 1);
    api_pair p;
    char aj[64], bj[64], id[80];
    pair_make(&p, "queued_twice");
    as(t.alice);
    upload("/v1/meshes", p.mesh_obj, p.mesh_len, 201, p.mesh_id);
    upload("/v1/cages", p.cage_obj, p.cage_len, 201, p.cage_id);
    as(t.bob);
    upload("/v1/meshes", p.mesh_obj, p.mesh_len, 201, id);
    upload("/v1/cages", p.cage_obj, p.cage_len, 201, id);
    cbd_jobs_pause(cbd_server_jobs(t.s.srv), 1);
    as(t.alice);
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "green", "fp64", "{}", aj, NULL), 202);
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "green", "fp64", "{}", id, NULL), 202);
    assert_string_equal(id, aj); /* her own queued job, found again */
    as(t.bob);
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "green", "fp64", "{}", bj, NULL), 202);
    assert_string_not_equal(bj, aj);
    json_t *u = get_json("/v1/usage", 200);
    long long queued = -1;
    usage_bytes(u, "bob", &queued);
    assert_int_equal(queued, 1);
    json_decref(u);
    cbd_jobs_pause(cbd_server_jobs(t.s.srv), 0);
    json_t *j = wait_job(bj, 60);
    assert_non_null(j);
    assert_string_equal(jstr(j, "state"), "succeeded");
    json_decref(j);
    as(t.alice);
    j = wait_job(aj, 60);
    assert_non_null(j);
    assert_string_equal(jstr(j, "state"), "succeeded");
    json_decref(j);
    pair_free(&p);
    tenants_down(&t);
}

static void a_binding_another_tenant_made_is_not_refused_as_too_large(void **state)
{
    (void)state;
    tenants t;
    tenants_up(&t, 1);
    api_pair p;
    char binding[80], job[64];
    as(t.alice);
    pair_setup(&p, "admitted_once");
    bind_done(&p, "mvc", "fp64", "{}", binding);
    as(t.bob);
    upload("/v1/meshes", p.mesh_obj, p.mesh_len, 201, p.mesh_id);
    upload("/v1/cages", p.cage_obj, p.cage_len, 201, p.cage_id);
    server_down(&t.s, 0);
    t.s.cfg.max_weights = 8; /* below any bind's weights */
    server_up(&t.s);
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "mvc", "fp64", "{}", job, NULL), 202);
    json_t *j = wait_job(job, 60);
    assert_string_equal(jstr(j, "state"), "succeeded");
    json_decref(j);
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "green", "fp64", "{}", NULL, NULL),
                     413);
    pair_free(&p);
    tenants_down(&t);
}

static long long usage_bytes(json_t *u, const char *tenant, long long *queued)
{
    json_t *arr = json_object_get(u, "tenants"), *e;
    size_t i;
    json_array_foreach(arr, i, e) if (strcmp(jstr(e, "tenant"), tenant) == 0)
    {
        if (queued) *queued = json_integer_value(json_object_get(e, "jobs_queued"));
        return json_integer_value(json_object_get(e, "bytes"));
    }
    return -1;
}

static void usage_charges_each_tenant_all_it_references(void **state)
{
    (void)state;
    tenants t;
    tenants_up(&t, 1);
    api_pair p;
    pair_make(&p, "usage");
    as(t.alice);
    upload("/v1/meshes", p.mesh_obj, p.mesh_len, 201, p.mesh_id);
    upload("/v1/cages", p.cage_obj, p.cage_len, 201, p.cage_id);
    as(t.bob);
    upload("/v1/meshes", p.mesh_obj, p.mesh_len, 201, p.mesh_id);
    json_t *u = get_json("/v1/usage", 200);
    assert_int_equal(json_array_size(json_object_get(u, "tenants")), 1);
    assert_int_equal(usage_bytes(u, "bob", NULL), (long long)p.mesh_len);
    assert_int_equal(usage_bytes(u, "alice", NULL), -1); /* not his to see */
    json_decref(u);
    as(t.admin);
    u = get_json("/v1/usage", 200);
    assert_int_equal(usage_bytes(u, "alice", NULL), (long long)(p.mesh_len + p.cage_len));
    assert_int_equal(usage_bytes(u, "bob", NULL), (long long)p.mesh_len); /* shared, in full */
    assert_int_equal(usage_bytes(u, "admin", NULL), 0);
    json_decref(u);
    pair_free(&p);
    tenants_down(&t);
}

static void quotas_answer_507_for_bytes_and_429_for_jobs(void **state)
{
    (void)state;
    tenants t;
    memset(&t, 0, sizeof t);
    server_init(&t.s, "cpu", 1);
    char carol[48], dave[48], path[200];
    snprintf(t.file, sizeof t.file, "%s/tokens", t.s.dir);
    add_token(t.file, "carol", 0, 2000, 0, carol);
    add_token(t.file, "dave", 0, 0, 1, dave);
    snprintf(t.s.cfg.tokens, sizeof t.s.cfg.tokens, "%s", t.file);
    server_up(&t.s);
    api_pair p;
    pair_make(&p, "quotas");
    assert_true(p.mesh_len > 2000 && p.cage_len < 2000);
    as(carol);
    resp r = http("POST", "/v1/meshes", p.mesh_obj, p.mesh_len, "Content-Type: model/obj",
                  NULL);
    json_t *o = assert_problem(&r, 507, "quota-exceeded");
    assert_non_null(strstr(detail_of(o), "quota of 2000 bytes"));
    json_decref(o);
    resp_free(&r);
    upload("/v1/cages", p.cage_obj, p.cage_len, 201, p.cage_id);
    assert_int_equal(status_of("GET", "/v1/meshes"), 200);

    /* One job at a time for dave: the second waits behind a paused queue. */
    as(dave);
    upload("/v1/meshes", p.mesh_obj, p.mesh_len, 201, p.mesh_id);
    upload("/v1/cages", p.cage_obj, p.cage_len, 201, p.cage_id);
    cbd_jobs_pause(cbd_server_jobs(t.s.srv), 1);
    char job[64];
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "mvc", "fp64", "{}", job, NULL), 202);
    assert_int_equal(post_binding(p.mesh_id, p.cage_id, "mvc", "fp64", "{}", NULL, NULL), 202);
    char body[400], v[64];
    snprintf(body, sizeof body,
             "{\"mesh\":\"%s\",\"cage\":\"%s\",\"method\":\"green\",\"precision\":\"fp64\"}",
             p.mesh_id, p.cage_id);
    r = http("POST", "/v1/bindings", body, strlen(body), NULL, NULL);
    o = assert_problem(&r, 429, "quota-exceeded");
    assert_non_null(strstr(detail_of(o), "quota"));
    assert_non_null(header(&r, "Retry-After", v, sizeof v));
    json_decref(o);
    resp_free(&r);
    cbd_jobs_pause(cbd_server_jobs(t.s.srv), 0);
    json_decref(wait_job(job, 60));
    r = http("POST", "/v1/bindings", body, strlen(body), NULL, NULL);
    assert_int_equal(r.status, 202);
    resp_free(&r);
    snprintf(path, sizeof path, "/v1/meshes/%s", p.mesh_id);
    assert_int_equal(status_of("GET", path), 200);
    pair_free(&p);
    tenants_down(&t);
}

static void one_tenants_full_queue_does_not_starve_another(void **state)
{
    (void)state;
    tenants t;
    tenants_up(&t, 1);
    cbd_jobs_pause(cbd_server_jobs(t.s.srv), 1);
    /* alice queues three, then bob two: served alice, bob, alice, bob, alice. */
    const char *who[5] = {t.alice, t.alice, t.alice, t.bob, t.bob};
    const char *method[5] = {"mvc", "green", "mvc", "mvc", "green"};
    const char *prec[5] = {"fp64", "fp64", "fp32", "fp64", "fp64"};
    char jobs[5][64];
    api_pair pa, pb;
    as(t.alice);
    pair_setup(&pa, "rr_alice");
    as(t.bob);
    pair_setup(&pb, "rr_bob");
    for (int i = 0; i < 5; i++) {
        as(who[i]);
        const api_pair *p = i < 3 ? &pa : &pb;
        assert_int_equal(
            post_binding(p->mesh_id, p->cage_id, method[i], prec[i], "{}", jobs[i], NULL), 202);
    }
    cbd_jobs_pause(cbd_server_jobs(t.s.srv), 0);
    as(t.admin);
    long long seq[5];
    for (int i = 0; i < 5; i++) {
        json_t *j = wait_job(jobs[i], 60);
        assert_non_null(j);
        assert_string_equal(jstr(j, "state"), "succeeded");
        json_decref(j);
        cbd_job_row row;
        assert_int_equal(cbd_store_job_get(cbd_server_store(t.s.srv), jobs[i], &row), 1);
        seq[i] = (long long)(row.started * 1e6);
        cbd_job_row_free(&row);
    }
    /* Start order: alice 0, bob 3, alice 1, bob 4, alice 2. */
    const int order[5] = {0, 3, 1, 4, 2};
    for (int k = 1; k < 5; k++) {
        if (seq[order[k - 1]] >= seq[order[k]])
            fprintf(stderr, "job %d started at %lld, before job %d at %lld\n", order[k],
                    seq[order[k]], order[k - 1], seq[order[k - 1]]);
        assert_true(seq[order[k - 1]] < seq[order[k]]);
    }
    pair_free(&pa);
    pair_free(&pb);
    tenants_down(&t);
}

static void a_reloaded_token_file_takes_effect_and_a_broken_one_changes_nothing(void **state)
{
    (void)state;
    tenants t;
    tenants_up(&t, 1);
    char msg[512], erin[48];
    as(t.bob);
    assert_int_equal(status_of("GET", "/v1/meshes"), 200);
    assert_int_equal(cbd_tokens_revoke(t.file, "bob", msg, sizeof msg), 0);
    add_token(t.file, "erin", 0, 0, 0, erin);
    assert_int_equal(status_of("GET", "/v1/meshes"), 200); /* not read yet */
    assert_int_equal(cbd_server_reload_tokens(t.s.srv, msg, sizeof msg), 0);
    assert_int_equal(status_of("GET", "/v1/meshes"), 401);
    as(erin);
    assert_int_equal(status_of("GET", "/v1/meshes"), 200);
    /* A broken file is reported with its line; the tokens in use stay. */
    FILE *f = fopen(t.file, "a");
    assert_non_null(f);
    fputs("mallory boss 0 0 sha256:00\n", f);
    fclose(f);
    assert_int_equal(cbd_server_reload_tokens(t.s.srv, msg, sizeof msg), -1);
    assert_non_null(strstr(msg, ":5: "));
    assert_int_equal(status_of("GET", "/v1/meshes"), 200);
    tenants_down(&t);
}

static void the_token_file_keeps_hashes_only_with_mode_0600(void **state)
{
    (void)state;
    char dir[] = "/tmp/cagebind-tokens-XXXXXX", file[300], tok[48], tok2[48], msg[512];
    assert_non_null(mkdtemp(dir));
    snprintf(file, sizeof file, "%s/tokens", dir);
    add_token(file, "alice", 0, 5, 6, tok);
    add_token(file, "root", 1, 0, 0, tok2);
    assert_string_not_equal(tok, tok2);
    struct stat sb;
    assert_int_equal(stat(file, &sb), 0);
    assert_int_equal(sb.st_mode & 0777, 0600);
    FILE *f = fopen(file, "r");
    char text[4096];
    size_t n = fread(text, 1, sizeof text - 1, f);
    fclose(f);
    text[n] = 0;
    assert_null(strstr(text, tok + 3));
    assert_non_null(strstr(text, "alice user 5 6 sha256:"));
    cbd_tenant who, again;
    memset(&who, 0, sizeof who);
    snprintf(who.name, sizeof who.name, "alice");
    assert_int_equal(cbd_tokens_add(file, &who, tok2, msg, sizeof msg), -1);
    assert_non_null(strstr(msg, "already has a token"));
    cbd_tokens *t;
    assert_int_equal(cbd_tokens_load(file, &t, msg, sizeof msg), 0);
    assert_int_equal(cbd_tokens_lookup(t, tok, &again), 1);
    assert_string_equal(again.name, "alice");
    assert_int_equal(again.quota_bytes, 5);
    assert_int_equal(cbd_tokens_lookup(t, "cb_wrong", &again), 0);
    cbd_tokens_free(t);
    assert_int_equal(cbd_tokens_revoke(file, "nobody", msg, sizeof msg), -1);
    assert_non_null(strstr(msg, "no token named 'nobody'"));
    rm_rf(dir);
}

static void without_tokens_only_loopback_is_served_unless_insecure(void **state)
{
    (void)state;
    server_ctx s;
    char msg[1024];
    cbd_server *srv = NULL;
    const char *open_hosts[] = {"0.0.0.0", "::", "192.0.2.1"};
    server_init(&s, "cpu", 1);
    for (int i = 0; i < 3; i++) {
        snprintf(s.cfg.listen_host, sizeof s.cfg.listen_host, "%s", open_hosts[i]);
        assert_int_equal(cbd_server_start(&s.cfg, &srv, msg, sizeof msg), -1);
        assert_null(srv);
        assert_non_null(strstr(msg, "without authentication"));
        assert_non_null(strstr(msg, "--insecure-no-auth"));
        assert_non_null(strstr(msg, "--tokens"));
    }
    /* Any 127/8 address is loopback: no token needed, everyone is admin. */
    snprintf(s.cfg.listen_host, sizeof s.cfg.listen_host, "127.0.0.1");
    server_up(&s);
    json_t *o = get_json("/readyz", 200);
    assert_string_equal(jstr(o, "auth"), "loopback");
    assert_null(json_object_get(o, "warning"));
    json_decref(o);
    server_down(&s, 0);
    s.cfg.insecure_no_auth = 1;
    server_up(&s);
    o = get_json("/readyz", 200);
    assert_string_equal(jstr(o, "auth"), "insecure");
    assert_non_null(strstr(jstr(o, "warning"), "--insecure-no-auth"));
    json_decref(o);
    assert_int_equal(status_of("GET", "/metrics"), 200);
    server_down(&s, 1);
}

static void data_stored_before_tokens_belongs_to_the_admin(void **state)
{
    (void)state;
    tenants t;
    memset(&t, 0, sizeof t);
    server_init(&t.s, "cpu", 1);
    api_pair p;
    char binding[80], path[300];
    as(NULL);
    server_up(&t.s);
    pair_setup(&p, "before_tokens");
    bind_done(&p, "mvc", "fp64", "{}", binding);
    server_down(&t.s, 0);
    snprintf(t.file, sizeof t.file, "%s/tokens", t.s.dir);
    add_token(t.file, "admin", 1, 0, 0, t.admin);
    add_token(t.file, "alice", 0, 0, 0, t.alice);
    snprintf(t.s.cfg.tokens, sizeof t.s.cfg.tokens, "%s", t.file);
    server_up(&t.s);
    snprintf(path, sizeof path, "/v1/bindings/%s", binding);
    as(t.alice);
    assert_int_equal(status_of("GET", path), 404);
    upload("/v1/meshes", p.mesh_obj, p.mesh_len, 201, p.mesh_id);
    as(t.admin);
    assert_int_equal(status_of("GET", path), 200);
    json_t *u = get_json("/v1/usage", 200);
    assert_true(usage_bytes(u, "admin", NULL) > (long long)(p.mesh_len + p.cage_len));
    json_decref(u);
    pair_free(&p);
    tenants_down(&t);
}

int main(void)
{
    api_init();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(requests_without_a_valid_token_get_401_with_www_authenticate),
        cmocka_unit_test(another_tenant_gets_404_on_every_route_of_an_object),
        cmocka_unit_test(identical_content_is_new_to_each_tenant),
        cmocka_unit_test(another_tenants_queued_bind_is_not_shared_but_run_for_each),
        cmocka_unit_test(usage_charges_each_tenant_all_it_references),
        cmocka_unit_test(a_binding_another_tenant_made_is_not_refused_as_too_large),
        cmocka_unit_test(quotas_answer_507_for_bytes_and_429_for_jobs),
        cmocka_unit_test(one_tenants_full_queue_does_not_starve_another),
        cmocka_unit_test(a_reloaded_token_file_takes_effect_and_a_broken_one_changes_nothing),
        cmocka_unit_test(the_token_file_keeps_hashes_only_with_mode_0600),
        cmocka_unit_test(without_tokens_only_loopback_is_served_unless_insecure),
        cmocka_unit_test(data_stored_before_tokens_belongs_to_the_admin),
    };
    int rc = cmocka_run_group_tests_name("api_auth", tests, NULL, NULL);
    api_done();
    return rc;
}
