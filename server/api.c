/* REST API v1: the route table and its handlers. Handlers validate, talk to
 * the store and the job queue, and fill a cbd_reply; the two that compute
 * (uploads: parse and validate; deform) are flagged CBD_ROUTE_OFFLOAD and
 * run on the request pool. Conventions: docs/openapi.yaml. */
#include "cbd.h"

#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <limits.h>
#include <math.h>
#include <microhttpd.h>
#include <openssl/evp.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>
#include <zlib.h>
#include <zstd.h>

#define JSON_TYPE "application/json"
#define BINDING_BODY_LIMIT 65536

/* ---------------------------------------------------------------- helpers */

static void reply_json(cbd_reply *rp, int status, json_t *o)
{
    char *s = o ? json_dumps(o, JSON_COMPACT) : NULL;
    json_decref(o);
    if (!s) {
        cbd_reply_problem(rp, NULL, 500, "internal", "out of memory");
        return;
    }
    cbd_reply_body(rp, status, JSON_TYPE, s, strlen(s));
}

static void reply_text(cbd_reply *rp, int status, const char *ctype, const char *text)
{
    char *s = strdup(text);
    if (!s) {
        cbd_reply_problem(rp, NULL, 500, "internal", "out of memory");
        return;
    }
    cbd_reply_body(rp, status, ctype, s, strlen(s));
}

static void reply_not_modified(cbd_reply *rp, const char *etag)
{
    cbd_reply_body(rp, 304, "", NULL, 0);
    cbd_reply_header(rp, MHD_HTTP_HEADER_ETAG, "\"%s\"", etag);
}

/* A store write that failed: 507 when the data directory's disk was found
 * full (cbd_store_full), else 500. */
static void reply_store_failed(cbd_request *rq, cbd_reply *rp, const char *what)
{
    if (cbd_store_full(cbd_server_store(rq->srv)))
        cbd_reply_problem(rp, rq, 507, "insufficient-storage",
                          "%s: the data directory's disk is full; DELETE meshes, cages or "
                          "bindings to free space",
                          what);
    else
        cbd_reply_problem(rp, rq, 500, "store-failed", "%s", what);
}

/* A use of a binding, for --retain-bindings (no write when it is off). */
static void touch_binding(cbd_request *rq, const char *id)
{
    /* A quarter of the retention (at most a minute) between two writes. */
    double keep = cbd_server_config(rq->srv)->retain_bindings;
    if (keep > 0) cbd_store_binding_touch(cbd_server_store(rq->srv), id, fmin(60, keep / 4));
}

/* 1 when the request's tenant may see kind/id ("mesh", "cage",
 * "binding"): its own, or anything for an admin; 0 not, -1 error. Callers
 * answer 0 exactly as for an id that does not exist. */
static int visible(const cbd_request *rq, const char *kind, const char *id)
{
    if (rq->tenant.admin) return 1;
    return cbd_store_owns(cbd_server_store(rq->srv), kind, id, rq->tenant.name);
}

/* What a user sees of a shared object is its own: "created" is when it
 * uploaded or bound it and a binding's "job" its own job, never another
 * tenant's. Takes text (JSON, malloc'ed) and returns it, rewritten for a
 * user. */
static char *own_view(const cbd_request *rq, const char *kind, const char *id, char *text)
{
    double since = 0;
    cbd_store *store = cbd_server_store(rq->srv);
    if (rq->tenant.admin || !text ||
        cbd_store_owner_since(store, kind, id, rq->tenant.name, &since) != 1)
        return text;
    json_t *o = json_loads(text, 0, NULL);
    char c[32], *out = NULL;
    cbd_rfc3339(since, c);
    if (json_is_object(o) && json_object_get(o, "created"))
        json_object_set_new(o, "created", json_string(c));
    if (json_is_object(o) && strcmp(kind, "binding") == 0 && json_object_get(o, "job")) {
        cbd_job_row j;
        if (cbd_store_job_latest_of(store, id, rq->tenant.name, &j) == 1)
            json_object_set_new(o, "job", json_string(j.id));
        cbd_job_row_free(&j);
    }
    out = json_is_object(o) ? json_dumps(o, JSON_COMPACT) : NULL;
    json_decref(o);
    if (!out) return text;
    free(text);
    return out;
}

/* The same for a job, by the tenant that submitted it. */
static int job_visible(const cbd_request *rq, const cbd_job_row *j)
{
    return rq->tenant.admin || strcmp(j->tenant, rq->tenant.name) == 0;
}

static const char *detail_text(json_t *o)
{
    const char *d = json_string_value(json_object_get(o, "detail"));
    return d ? d : "";
}

/* 0 when the tenant may take `more` bytes besides what it references now
 * (no quota, or within it); else -1 with the 507 in rp. */
static int bytes_quota(cbd_request *rq, cbd_reply *rp, double more, const char *what)
{
    const cbd_tenant *t = &rq->tenant;
    if (t->quota_bytes <= 0) return 0;
    cbd_usage u;
    if (cbd_store_usage(cbd_server_store(rq->srv), t->name, &u)) {
        cbd_reply_problem(rp, rq, 500, "store-failed", "cannot read the usage of '%s'",
                          t->name);
        return -1;
    }
    if ((double)u.bytes + more <= (double)t->quota_bytes) return 0;
    cbd_reply_problem(rp, rq, 507, "quota-exceeded",
                      "tenant '%s' references %lld bytes; %s of %.0f bytes would exceed its "
                      "quota of %lld bytes (quota_bytes; free some with DELETE, see GET "
                      "/v1/usage)",
                      t->name, u.bytes, what, more, t->quota_bytes);
    return -1;
}

static int valid_id(const char *id)
{
    if (strncmp(id, "sha256:", 7) != 0 || strlen(id) != 71) return 0;
    for (const char *p = id + 7; *p; p++)
        if (!((*p >= '0' && *p <= '9') || (*p >= 'a' && *p <= 'f'))) return 0;
    return 1;
}

static const char *format_ctype(cb_format f)
{
    switch (f) {
    case CB_FMT_OBJ: return "model/obj";
    case CB_FMT_OFF: return "model/x-off";
    case CB_FMT_PLY: return "application/ply";
    case CB_FMT_STL: return "model/stl";
    case CB_FMT_GLTF: return "model/gltf+json";
    case CB_FMT_GLB: return "model/gltf-binary";
    default: return "application/octet-stream";
    }
}

/* The format an upload declares: ?format= wins, then Content-Type. Returns
 * -1 (and a 422 reply) when ?format= names nothing we read. */
static int declared_format(cbd_request *rq, cbd_reply *rp, cb_format *fmt)
{
    const char *q = cbd_query(rq, "format");
    *fmt = CB_FMT_AUTO;
    if (q) {
        *fmt = cb_format_from_name(q);
        if (*fmt == CB_FMT_AUTO) {
            cbd_reply_problem(rp, rq, 422, "unknown-format",
                              "format=%s is not one of obj, off, ply, stl, gltf, glb", q);
            return -1;
        }
        return 0;
    }
    if (rq->content_type) {
        char ct[96];
        snprintf(ct, sizeof ct, "%s", rq->content_type);
        char *semi = strchr(ct, ';');
        if (semi) *semi = 0;
        *fmt = cb_format_from_name(ct);
    }
    return 0;
}

/* ?limit= of a listing: 50 when absent, else an integer in [1, 1000].
 * 0, or -1 with the problem in rp. */
static int parse_limit(cbd_request *rq, cbd_reply *rp, long *limit)
{
    const char *ls = cbd_query(rq, "limit");
    *limit = 50;
    if (!ls) return 0;
    char *end;
    errno = 0;
    *limit = strtol(ls, &end, 10);
    if (errno || end == ls || *end || *limit < 1 || *limit > 1000) {
        cbd_reply_problem(rp, rq, 400, "bad-parameter",
                          "limit=%s: expected an integer in [1, 1000]", ls);
        return -1;
    }
    return 0;
}

/* Answers one page of a listing: {"<table>": [...], "next": URL or null}
 * and a Link rel=next header when more follow; the next URL keeps the
 * filters (already validated, so they need no escaping). */
static void list_reply(cbd_request *rq, cbd_reply *rp, const char *table, cbd_list_query *q)
{
    cbd_list_item *items = NULL;
    int n = 0, more = 0;
    int r = cbd_store_list(cbd_server_store(rq->srv), table, q, &items, &n, &more);
    if (r == 1) {
        cbd_reply_problem(rp, rq, 400, "bad-parameter", "after=%s: no such %s", q->after,
                          strcmp(table, "meshes") == 0  ? "mesh"
                          : strcmp(table, "cages") == 0 ? "cage"
                                                        : "binding");
        return;
    }
    if (r) {
        cbd_reply_problem(rp, rq, 500, "store-failed", "cannot list %s", table);
        return;
    }
    json_t *arr = json_array();
    const char *kind = strcmp(table, "meshes") == 0  ? "mesh"
                       : strcmp(table, "cages") == 0 ? "cage"
                                                     : "binding";
    for (int i = 0; i < n; i++) {
        items[i].json = own_view(rq, kind, items[i].id, items[i].json);
        json_t *o = json_loads(items[i].json, 0, NULL);
        json_array_append_new(arr, o ? o : json_pack("{s:s}", "id", items[i].id));
    }
    json_t *next = json_null();
    if (more && n > 0) {
        char url[512];
        snprintf(url, sizeof url, "/v1/%s?limit=%d&after=%s%s%s%s%s%s%s", table, q->limit,
                 items[n - 1].id, q->mesh ? "&mesh=" : "", q->mesh ? q->mesh : "",
                 q->cage ? "&cage=" : "", q->cage ? q->cage : "", q->method ? "&method=" : "",
                 q->method ? q->method : "");
        next = json_string(url);
        cbd_reply_header(rp, "Link", "<%s>; rel=\"next\"", url);
    }
    cbd_list_items_free(items, n);
    reply_json(rp, 200, json_pack("{s:o, s:o}", table, arr, "next", next));
}

static json_t *bbox_json(const cb_mesh *m)
{
    double lo[3], hi[3];
    cb_mesh_bbox(m, lo, hi);
    return json_pack("{s:[f,f,f], s:[f,f,f]}", "min", lo[0], lo[1], lo[2], "max", hi[0], hi[1],
                     hi[2]);
}

/* ------------------------------------------------------------ operational */

static void h_livez(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)rq;
    (void)eng;
    reply_json(rp, 200, json_pack("{s:s}", "status", "ok"));
}

static void h_readyz(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    if (!cbd_server_ready(rq->srv)) {
        cbd_reply_problem(rp, rq, 503, "not-ready", "workers are still warming up");
        cbd_reply_header(rp, MHD_HTTP_HEADER_RETRY_AFTER, "1");
        return;
    }
    /* The engine binds actually run on, and whether that is a fallback
     * from the OpenCL device that was asked for. */
    cbd_engine_status es;
    cbd_server_engine(rq->srv, &es);
    json_t *o = json_pack("{s:s, s:b, s:s, s:b}", "status", "ready", "ready", 1, "engine",
                          es.engine, "fallback", es.fallback);
    if (o && es.fallback) json_object_set_new(o, "fallback_reason", json_string(es.reason));
    const char *auth = cbd_server_auth_mode(rq->srv);
    if (o) json_object_set_new(o, "auth", json_string(auth));
    if (o && strcmp(auth, "insecure") == 0)
        json_object_set_new(o, "warning",
                            json_string("authentication is off (--insecure-no-auth): every "
                                        "client that reaches this address is admin"));
    reply_json(rp, 200, o);
}

static void h_metrics(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    char *t = cbd_server_metrics_text(rq->srv);
    if (!t) {
        cbd_reply_problem(rp, rq, 500, "internal", "out of memory");
        return;
    }
    cbd_reply_body(rp, 200, "text/plain; version=0.0.4", t, strlen(t));
}

static void h_openapi(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    const char *doc = cbd_server_openapi(rq->srv);
    if (!doc) {
        cbd_reply_problem(rp, rq, 404, "not-found",
                          "the OpenAPI document was not found at startup (start with --openapi "
                          "FILE)");
        return;
    }
    reply_text(rp, 200, "application/yaml", doc);
}

static json_t *usage_json(const cbd_usage *u, const cbd_tenant *t)
{
    return json_pack("{s:s, s:s, s:I, s:I, s:I, s:I, s:I, s:I}", "tenant", u->tenant, "role",
                     t && t->admin ? "admin" : "user", "bytes", (json_int_t)u->bytes, "objects",
                     (json_int_t)u->objects, "jobs_queued", (json_int_t)u->queued,
                     "jobs_running", (json_int_t)u->running, "quota_bytes",
                     (json_int_t)(t ? t->quota_bytes : 0), "quota_jobs",
                     (json_int_t)(t ? t->quota_jobs : 0));
}

/* GET /v1/usage: what each tenant references and runs (an admin: every
 * tenant of the token file and of the store; a user: itself). */
static void h_usage(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    cbd_store *store = cbd_server_store(rq->srv);
    json_t *arr = json_array();
    char(*names)[64] = NULL;
    int n = 0;
    cbd_tokens *tok = rq->tenant.admin ? cbd_server_tokens(rq->srv) : NULL;
    if (rq->tenant.admin && cbd_store_tenants(store, &names, &n)) goto fail;
    /* The token file's tenants, then those only the store knows (tokens
     * revoked, or data from before --tokens), each once. */
    size_t nt = rq->tenant.admin ? cbd_tokens_count(tok) : 1;
    for (size_t i = 0; i < nt + (size_t)n; i++) {
        const cbd_tenant *t = rq->tenant.admin ? cbd_tokens_at(tok, i) : &rq->tenant;
        const char *name = i < nt ? t->name : names[i - nt];
        int dup = 0;
        for (size_t k = 0; i >= nt && k < nt; k++)
            dup |= strcmp(cbd_tokens_at(tok, k)->name, name) == 0;
        if (dup) continue;
        cbd_tenant none;
        if (i >= nt) {
            memset(&none, 0, sizeof none);
            none.admin = strcmp(name, CBD_ADMIN_TENANT) == 0;
            t = &none;
        }
        cbd_usage u;
        if (cbd_store_usage(store, name, &u)) goto fail;
        json_array_append_new(arr, usage_json(&u, t));
    }
    cbd_tokens_free(tok);
    free(names);
    reply_json(rp, 200, json_pack("{s:o}", "tenants", arr));
    return;
fail:
    cbd_tokens_free(tok);
    free(names);
    json_decref(arr);
    cbd_reply_problem(rp, rq, 500, "store-failed", "cannot read the usage");
}

static void h_devices(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    const cbd_config *cfg = cbd_server_config(rq->srv);
    char *arr = cbd_engine_devices_json(cfg->engine);
    json_t *devs = arr ? json_loads(arr, 0, NULL) : NULL;
    free(arr);
    reply_json(rp, 200,
               json_pack("{s:o, s:s, s:i, s:s}", "devices", devs ? devs : json_array(),
                         "engine", cfg->engine, "workers", cfg->workers, "version",
                         CB_VERSION));
}

/* ---------------------------------------------------------- meshes, cages */

static void upload(cbd_request *rq, cbd_reply *rp, int is_cage)
{
    const char *table = is_cage ? "cages" : "meshes";
    const char *kind = is_cage ? "cage" : "mesh";
    const cbd_config *cfg = cbd_server_config(rq->srv);
    cbd_store *store = cbd_server_store(rq->srv);
    void *data = NULL;
    size_t size = 0;
    char *summary = NULL, *reptext = NULL;
    cb_mesh m;
    cb_error err;
    cb_format fmt;
    memset(&m, 0, sizeof m);
    memset(&err, 0, sizeof err);
    if (declared_format(rq, rp, &fmt)) return;
    if (rq->body_size == 0) {
        cbd_reply_problem(rp, rq, 400, "empty-body",
                          "the request body is empty: send the %s file (OBJ, OFF, PLY, STL, "
                          "glTF or GLB) "
                          "as the body",
                          kind);
        return;
    }
    int have = cbd_store_object_get(store, table, rq->body_id, &summary, NULL);
    int mine = have == 1 ? visible(rq, kind, rq->body_id) : 0;
    if (have == 1 && mine == 0 && bytes_quota(rq, rp, (double)rq->body_size, "this upload"))
        goto cleanup;
    int added = 0;
    /* Content another tenant stored is this one's from now on, answered
     * as new (201): nothing tells that it was there. */
    if (have == 1 && mine >= 0)
        have = cbd_store_claim(store, kind, rq->body_id, rq->tenant.name, &added);
    if (have == 1) {
        summary = own_view(rq, kind, rq->body_id, summary);
        cbd_reply_body(rp, added ? 201 : 200, JSON_TYPE, summary, strlen(summary));
        summary = NULL;
        cbd_reply_header(rp, MHD_HTTP_HEADER_LOCATION, "/v1/%s/%s", table, rq->body_id);
        cbd_reply_header(rp, MHD_HTTP_HEADER_ETAG, "\"%s\"", rq->body_id);
        return;
    }
    if (have < 0 || mine < 0 || cbd_map_file(rq->body_path, &data, &size)) {
        cbd_reply_problem(rp, rq, 500, "store-failed", "cannot read the stored upload");
        goto cleanup;
    }
    if (bytes_quota(rq, rp, (double)rq->body_size, "this upload")) goto cleanup;
    if (fmt == CB_FMT_AUTO) fmt = cb_format_detect(data, size);
    if (fmt == CB_FMT_AUTO) {
        cbd_reply_problem(rp, rq, 415, "unsupported-format",
                          "cannot tell the format of the body (%zu bytes): send Content-Type "
                          "model/obj, "
                          "model/x-off, application/ply, model/stl, model/gltf-binary or "
                          "model/gltf+json, or ?format=",
                          size);
        goto cleanup;
    }
    char name[32];
    snprintf(name, sizeof name, "upload.%s", cb_format_name(fmt));
    cb_read_options ro;
    memset(&ro, 0, sizeof ro);
    ro.max_vertices = is_cage ? cfg->max_cage_vertices : cfg->max_vertices;
    ro.skip = cbd_read_skip(is_cage);
    cb_result r = cb_mesh_read_memory(data, size, fmt, name, &ro, &m, &err);
    if (r != CB_OK) {
        char msg[900];
        cb_error_format(&err, msg, sizeof msg);
        if (r == CB_ERR_LIMIT)
            cbd_reply_problem(rp, rq, 422, "too-large", "%s (limit: --max-%svertices %zu)", msg,
                              is_cage ? "cage-" : "", ro.max_vertices);
        else
            cbd_reply_problem(rp, rq, 422, "mesh-parse", "%s", msg);
        goto cleanup;
    }
    if (m.nverts == 0 || m.ntris == 0) {
        cbd_reply_problem(rp, rq, 422, "mesh-empty",
                          "%s: the %s has %zu vertices and %zu triangles; "
                          "at least one triangle is needed",
                          name, kind, m.nverts, m.ntris);
        goto cleanup;
    }
    /* Before the cage check, which may orient the faces: the geometry as
     * uploaded, what binding ids are made of. */
    char geometry[72];
    if (cb_mesh_geometry_id(&m, is_cage, geometry, &err) != CB_OK) {
        cbd_reply_problem(rp, rq, 500, "internal", "%s", err.message);
        goto cleanup;
    }
    json_t *report = NULL;
    if (is_cage) {
        cb_cage_report rep;
        memset(&rep, 0, sizeof rep);
        r = cb_cage_check(&m, NULL, &rep, &err);
        reptext = cb_cage_report_json(&rep);
        report = reptext ? json_loads(reptext, 0, NULL) : NULL;
        if (r != CB_OK) {
            char detail[600];
            snprintf(detail, sizeof detail, "cage refused: %s",
                     rep.reason[0] ? rep.reason : err.message);
            json_t *o = json_pack("{s:s, s:s, s:i, s:s, s:s, s:s, s:[s], s:o}", "type",
                                  "urn:cagebind:problem:cage-refused", "title",
                                  "Unprocessable Content", "status", 422, "detail", detail,
                                  "instance", rq->path, "request_id", "", "reasons",
                                  rep.reason[0] ? rep.reason : err.message, "report",
                                  report ? report : json_null());
            if (o) json_object_set_new(o, "request_id", json_string(rq->id));
            char *s = o ? json_dumps(o, JSON_COMPACT) : NULL;
            json_decref(o);
            cbd_reply_body(rp, 422, "application/problem+json", s, s ? strlen(s) : 0);
            goto cleanup;
        }
    }
    const char *ctype = rq->content_type && cb_format_from_name(rq->content_type) == fmt
                            ? rq->content_type
                            : format_ctype(fmt);
    char created[32];
    cbd_rfc3339(cbd_now(), created);
    json_t *o = json_pack("{s:s, s:s, s:s, s:s, s:I, s:I, s:I, s:o, s:s, s:s}", "id",
                          rq->body_id, "kind", kind, "format", cb_format_name(fmt),
                          "content_type", ctype, "bytes", (json_int_t)rq->body_size, "vertices",
                          (json_int_t)m.nverts, "triangles", (json_int_t)m.ntris, "bbox",
                          bbox_json(&m), "created", created, "geometry", geometry);
    if (o && is_cage)
        json_object_set_new(o, "report", report ? report : json_null());
    else
        json_decref(report);
    char *s = o ? json_dumps(o, JSON_COMPACT) : NULL;
    json_decref(o);
    if (!s || cbd_store_commit_object_for(store, table, rq->body_path, rq->body_id,
                                          rq->body_size, ctype, s, rq->tenant.name)) {
        free(s);
        reply_store_failed(rq, rp, is_cage ? "cannot store the cage" : "cannot store the mesh");
        goto cleanup;
    }
    rq->body_path[0] = 0; /* renamed into the store */
    cbd_reply_body(rp, 201, JSON_TYPE, s, strlen(s));
    cbd_reply_header(rp, MHD_HTTP_HEADER_LOCATION, "/v1/%s/%s", table, rq->body_id);
    cbd_reply_header(rp, MHD_HTTP_HEADER_ETAG, "\"%s\"", rq->body_id);
cleanup:
    free(summary);
    free(reptext);
    cb_mesh_free(&m);
    cbd_unmap_file(data, size);
}

static void h_post_mesh(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    upload(rq, rp, 0);
}

static void h_post_cage(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    upload(rq, rp, 1);
}

static void download_blob(cbd_request *rq, cbd_reply *rp, const char *id, int fd,
                          const struct stat *sb, const char *ctype);

static void get_object(cbd_request *rq, cbd_reply *rp, int is_cage)
{
    const char *table = is_cage ? "cages" : "meshes";
    const char *id = rq->params[0];
    char *summary = NULL, *ctype = NULL;
    int have = valid_id(id) ? visible(rq, is_cage ? "cage" : "mesh", id) : 0;
    if (have == 1)
        have = cbd_store_object_get(cbd_server_store(rq->srv), table, id, &summary, &ctype);
    if (have <= 0) {
        cbd_reply_problem(rp, rq, have < 0 ? 500 : 404, have < 0 ? "store-failed" : "not-found",
                          "no %s with id %s", is_cage ? "cage" : "mesh", id);
        return;
    }
    const char *dl = cbd_query(rq, "download");
    int download = dl && (strcmp(dl, "1") == 0 || strcmp(dl, "true") == 0);
    if (dl && !download && strcmp(dl, "0") != 0 && strcmp(dl, "false") != 0) {
        cbd_reply_problem(rp, rq, 400, "bad-parameter",
                          "download=%s: expected 0, 1, false or true", dl);
        free(summary);
        free(ctype);
        return;
    }
    /* The blob's mtime is when the content was first stored: uploads of
     * the same bytes find it and leave it as it was. */
    char path[1200];
    cbd_store_blob_path(cbd_server_store(rq->srv), id, path, sizeof path);
    int fd = open(path, O_RDONLY);
    struct stat sb;
    if (fd >= 0 && fstat(fd, &sb) != 0) {
        close(fd);
        fd = -1;
    }
    /* A user's copy dates from its own upload. */
    double since = 0;
    if (fd >= 0 && !rq->tenant.admin &&
        cbd_store_owner_since(cbd_server_store(rq->srv), is_cage ? "cage" : "mesh", id,
                              rq->tenant.name, &since) == 1 &&
        (time_t)since > sb.st_mtime)
        sb.st_mtime = (time_t)since;
    summary = own_view(rq, is_cage ? "cage" : "mesh", id, summary);
    if (download) {
        if (fd < 0)
            cbd_reply_problem(rp, rq, 500, "store-failed", "the blob of %s is missing", id);
        else
            download_blob(rq, rp, id, fd, &sb, ctype); /* takes fd */
        fd = -1;
    } else if (cbd_etag_matches(rq, id) ||
               (fd >= 0 && cbd_not_modified_since(rq, sb.st_mtime))) {
        reply_not_modified(rp, id);
        if (fd >= 0) cbd_reply_last_modified(rp, sb.st_mtime);
    } else {
        cbd_reply_body(rp, 200, JSON_TYPE, summary, strlen(summary));
        summary = NULL;
        cbd_reply_header(rp, MHD_HTTP_HEADER_ETAG, "\"%s\"", id);
        if (fd >= 0) cbd_reply_last_modified(rp, sb.st_mtime);
    }
    if (fd >= 0) close(fd);
    free(summary);
    free(ctype);
}

static void h_get_mesh(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    get_object(rq, rp, 0);
}

static void h_get_cage(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    get_object(rq, rp, 1);
}

/* GET /v1/{meshes,cages}/{id}/geometry: the positions and triangles a
 * viewer draws, as JSON arrays ("positions": x0, y0, z0, x1, ...; "indices":
 * three per triangle). A model's vertices are the rows of its bindings'
 * weights, in order; a cage is as binds use it (checked and oriented).
 * Reals are printed with 17 significant digits, so they read back exactly. */
static void get_geometry(cbd_request *rq, cbd_reply *rp, int is_cage)
{
    const char *id = rq->params[0];
    const char *kind = is_cage ? "cage" : "mesh";
    cbd_store *store = cbd_server_store(rq->srv);
    char *summary = NULL, *text = NULL;
    size_t len = 0;
    cb_mesh m;
    cb_error err;
    memset(&m, 0, sizeof m);
    memset(&err, 0, sizeof err);
    int have = valid_id(id) ? visible(rq, kind, id) : 0;
    if (have == 1)
        have = cbd_store_object_get(store, is_cage ? "cages" : "meshes", id, &summary, NULL);
    free(summary);
    if (have <= 0) {
        cbd_reply_problem(rp, rq, have < 0 ? 500 : 404, have < 0 ? "store-failed" : "not-found",
                          "no %s with id %s", kind, id);
        return;
    }
    char etag[100];
    snprintf(etag, sizeof etag, "%s;geometry", id);
    if (cbd_etag_matches(rq, etag)) {
        reply_not_modified(rp, etag);
        return;
    }
    if (cbd_load_mesh_opt(store, id, is_cage, 0, cbd_read_skip(is_cage), &m, NULL, &err) !=
        CB_OK) {
        cbd_reply_problem(rp, rq, 500, "store-failed", "cannot load the %s %s: %s", kind, id,
                          err.message);
        return;
    }
    FILE *f = open_memstream(&text, &len);
    int bad = !f;
    if (f) {
        fprintf(f,
                "{\"id\":\"%s\",\"kind\":\"%s\",\"vertices\":%zu,\"triangles\":%zu,"
                "\"positions\":[",
                id, kind, m.nverts, m.ntris);
        for (size_t i = 0; i < 3 * m.nverts; i++)
            fprintf(f, "%s%.17g", i ? "," : "", m.verts[i]);
        fputs("],\"indices\":[", f);
        for (size_t i = 0; i < 3 * m.ntris; i++) fprintf(f, "%s%u", i ? "," : "", m.tris[i]);
        fputs("]}", f);
        bad = ferror(f);
        bad |= fclose(f) != 0;
    }
    cb_mesh_free(&m);
    if (bad || !text) {
        free(text);
        cbd_reply_problem(rp, rq, 500, "internal", "out of memory");
        return;
    }
    cbd_reply_body(rp, 200, JSON_TYPE, text, len);
    cbd_reply_header(rp, MHD_HTTP_HEADER_ETAG, "\"%s\"", etag);
}

static void h_get_mesh_geometry(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    get_geometry(rq, rp, 0);
}

static void h_get_cage_geometry(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    get_geometry(rq, rp, 1);
}

static void delete_object(cbd_request *rq, cbd_reply *rp, int is_cage)
{
    char by[72] = "";
    const char *id = rq->params[0];
    int r = !valid_id(id) ? 1
            : rq->tenant.admin
                ? cbd_store_object_delete(cbd_server_store(rq->srv),
                                          is_cage ? "cages" : "meshes", id, by)
                : cbd_store_release(cbd_server_store(rq->srv), is_cage ? "cage" : "mesh", id,
                                    rq->tenant.name, by, NULL);
    if (r == 0)
        cbd_reply_body(rp, 204, "", NULL, 0);
    else if (r == 1)
        cbd_reply_problem(rp, rq, 404, "not-found", "no %s with id %s",
                          is_cage ? "cage" : "mesh", id);
    else if (r == 2)
        cbd_reply_problem(rp, rq, 409, "in-use",
                          "%s %s is referenced by %s; it stays while "
                          "bindings or unfinished jobs use it",
                          is_cage ? "cage" : "mesh", id, by);
    else
        reply_store_failed(rq, rp, "cannot delete it");
}

static void h_delete_mesh(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    delete_object(rq, rp, 0);
}

static void h_delete_cage(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    delete_object(rq, rp, 1);
}

static void list_objects(cbd_request *rq, cbd_reply *rp, const char *table)
{
    long limit;
    if (parse_limit(rq, rp, &limit)) return;
    cbd_list_query q = {cbd_query(rq, "after"),
                        (int)limit,
                        NULL,
                        NULL,
                        NULL,
                        rq->tenant.admin ? NULL : rq->tenant.name};
    list_reply(rq, rp, table, &q);
}

static void h_list_meshes(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    list_objects(rq, rp, "meshes");
}

static void h_list_cages(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    list_objects(rq, rp, "cages");
}

/* ------------------------------------------------------------------- jobs */

static json_t *job_json(const cbd_job_row *j, int cancel_requested)
{
    char c[32], s[32], f[32];
    cbd_rfc3339(j->created, c);
    cbd_rfc3339(j->started, s);
    cbd_rfc3339(j->finished, f);
    int succeeded = strcmp(j->state, "succeeded") == 0;
    double frac = j->total > 0 ? (double)j->done / (double)j->total : succeeded ? 1.0 : 0.0;
    json_t *params = j->params ? json_loads(j->params, 0, NULL) : NULL;
    char *problem = cbd_job_problem_text(j);
    json_t *err = problem ? json_loads(problem, 0, NULL) : NULL;
    free(problem);
    char href[128];
    snprintf(href, sizeof href, "/v1/jobs/%s", j->id);
    json_t *eta = strcmp(j->state, "running") == 0 && j->eta_s >= 0
                      ? json_real(round(j->eta_s * 10) / 10)
                      : json_null();
    return json_pack("{s:s, s:s, s:s, s:s, s:s, s:s, s:s, s:o, s:{s:f, s:s, s:I, s:I},"
                     " s:o, s:s, s:o, s:o, s:o, s:o, s:b, s:o}",
                     "id", j->id, "href", href, "state", j->state, "mesh", j->mesh, "cage",
                     j->cage, "method", j->method, "precision", j->precision, "params",
                     params ? params : json_object(), "progress", "fraction", frac, "stage",
                     j->stage, "done", (json_int_t)j->done, "total", (json_int_t)j->total,
                     "eta_s", eta, "created", c, "started",
                     j->started > 0 ? json_string(s) : json_null(), "finished",
                     j->finished > 0 ? json_string(f) : json_null(), "device",
                     j->device[0] ? json_string(j->device) : json_null(), "error",
                     err ? err : json_null(), "cancel_requested", cancel_requested, "binding",
                     j->binding[0] ? json_string(j->binding) : json_null());
}

static int job_active(const cbd_job_row *j)
{
    return strcmp(j->state, "queued") == 0 || strcmp(j->state, "running") == 0;
}

/* When to poll an unfinished job again: when the running stage should be
 * done (its eta_s), within 1..30 s; 1 s while it waits or has no estimate. */
static void retry_after(cbd_reply *rp, const cbd_job_row *j)
{
    double s = strcmp(j->state, "running") == 0 && j->eta_s >= 0 ? ceil(j->eta_s) : 1;
    cbd_reply_header(rp, MHD_HTTP_HEADER_RETRY_AFTER, "%d", s < 1 ? 1 : s > 30 ? 30 : (int)s);
}

static void h_get_job(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    cbd_job_row j;
    int r = cbd_store_job_get(cbd_server_store(rq->srv), rq->params[0], &j);
    if (r == 1 && !job_visible(rq, &j)) r = 0;
    if (r != 1) {
        cbd_reply_problem(rp, rq, r < 0 ? 500 : 404, r < 0 ? "store-failed" : "not-found",
                          "no job with id %s", rq->params[0]);
        cbd_job_row_free(&j);
        return;
    }
    int cancel = 0;
    cbd_jobs_overlay(cbd_server_jobs(rq->srv), &j, &cancel);
    if (job_active(&j)) retry_after(rp, &j);
    reply_json(rp, 200, job_json(&j, cancel));
    cbd_job_row_free(&j);
}

/* POST /v1/jobs/{id}:cancel: a queued job is canceled at once (200), a
 * running one stops at its next progress step (202, poll the job). */
static void h_cancel_job(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    cbd_job_row j;
    int have = cbd_store_job_get(cbd_server_store(rq->srv), rq->params[0], &j);
    if (have == 1 && !job_visible(rq, &j)) have = 0;
    int r = have == 1 ? cbd_jobs_cancel(cbd_server_jobs(rq->srv), rq->params[0]) : -1;
    if (r >= 0) {
        cbd_job_row_free(&j);
        have = cbd_store_job_get(cbd_server_store(rq->srv), rq->params[0], &j);
    }
    if (r < 0 && have == 1) {
        reply_store_failed(rq, rp, "cannot cancel the job");
    } else if (r < 0 || have != 1) {
        cbd_reply_problem(rp, rq, have < 0 ? 500 : 404, have < 0 ? "store-failed" : "not-found",
                          "no job with id %s", rq->params[0]);
    } else if (r == 2) {
        cbd_reply_problem(rp, rq, 409, "job-finished",
                          "job %s already %s; only queued or running "
                          "jobs can be canceled",
                          j.id, j.state);
    } else {
        int cancel = 0;
        cbd_jobs_overlay(cbd_server_jobs(rq->srv), &j, &cancel);
        if (r == 1) {
            retry_after(rp, &j);
            cbd_reply_header(rp, MHD_HTTP_HEADER_LOCATION, "/v1/jobs/%s", j.id);
        }
        reply_json(rp, r == 0 ? 200 : 202, job_json(&j, r == 1 ? 1 : cancel));
    }
    cbd_job_row_free(&j);
}

/* DELETE /v1/jobs/{id}: forgets a finished job (its binding, if any,
 * stays); an unfinished one must be canceled first. */
static void h_delete_job(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    char state[16];
    const char *id = rq->params[0];
    cbd_job_row j;
    int r = cbd_store_job_get(cbd_server_store(rq->srv), id, &j);
    if (r == 1 && !job_visible(rq, &j)) r = 0;
    cbd_job_row_free(&j);
    if (r == 1)
        r = cbd_store_job_delete(cbd_server_store(rq->srv), id, state);
    else
        r = r == 0 ? 1 : -1;
    if (r == 0)
        cbd_reply_body(rp, 204, "", NULL, 0);
    else if (r == 1)
        cbd_reply_problem(rp, rq, 404, "not-found", "no job with id %s", id);
    else if (r == 2)
        cbd_reply_problem(rp, rq, 409, "job-active",
                          "job %s is %s; cancel it first (POST /v1/jobs/%s:cancel), then "
                          "delete it once it is canceled",
                          id, state, id);
    else
        reply_store_failed(rq, rp, "cannot delete the job");
}

static void h_list_jobs(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    const char *after = cbd_query(rq, "after");
    long limit;
    if (parse_limit(rq, rp, &limit)) return;
    cbd_store *store = cbd_server_store(rq->srv);
    if (after) {
        cbd_job_row a;
        int have = cbd_store_job_get(store, after, &a);
        if (have == 1 && !job_visible(rq, &a)) have = 0;
        cbd_job_row_free(&a);
        if (have != 1) {
            cbd_reply_problem(rp, rq, 400, "bad-parameter", "after=%s: no such job", after);
            return;
        }
    }
    cbd_job_row *rows;
    int n, more;
    if (cbd_store_job_list_of(store, rq->tenant.admin ? NULL : rq->tenant.name, after,
                              (int)limit, &rows, &n, &more)) {
        free(rows);
        cbd_reply_problem(rp, rq, 500, "store-failed", "cannot list jobs");
        return;
    }
    json_t *arr = json_array();
    for (int i = 0; i < n; i++) {
        int cancel = 0;
        cbd_jobs_overlay(cbd_server_jobs(rq->srv), &rows[i], &cancel);
        json_array_append_new(arr, job_json(&rows[i], cancel));
    }
    json_t *next = json_null();
    if (more && n > 0) {
        next = json_sprintf("/v1/jobs?limit=%ld&after=%s", limit, rows[n - 1].id);
        cbd_reply_header(rp, "Link", "</v1/jobs?limit=%ld&after=%s>; rel=\"next\"", limit,
                         rows[n - 1].id);
    }
    for (int i = 0; i < n; i++) cbd_job_row_free(&rows[i]);
    free(rows);
    reply_json(rp, 200, json_pack("{s:o, s:o}", "jobs", arr, "next", next));
}

/* --------------------------------------------------------------- bindings */

static int read_small_body(const cbd_request *rq, char **out, size_t *len)
{
    void *data;
    size_t size;
    *out = NULL;
    if (cbd_map_file(rq->body_path, &data, &size)) return -1;
    *out = malloc(size + 1);
    if (*out) {
        memcpy(*out, data, size);
        (*out)[size] = 0;
        *len = size;
    }
    cbd_unmap_file(data, size);
    return *out ? 0 : -1;
}

/* Bind parameters: validated strictly by the method registry (an unknown
 * key or a bad value is a 422 naming params.<key>) and hashed in their
 * canonical form, so that {} and the explicit defaults are one binding id. */
static char *canonical_params(cb_method m, json_t *params, const char **slug, char *msg,
                              size_t cap)
{
    cb_method_params p;
    cb_error err;
    memset(&err, 0, sizeof err);
    *slug = NULL;
    char *text = params ? json_dumps(params, JSON_COMPACT) : NULL;
    if (params && !text) return NULL;
    cb_result r = cb_method_params_from_json(&p, m, text, 0, &err);
    free(text);
    if (r == CB_ERR_UNSUPPORTED || r == CB_ERR_INVALID) {
        *slug = r == CB_ERR_UNSUPPORTED ? "unknown-parameter" : "bad-parameter";
        snprintf(msg, cap, "%s%s", r == CB_ERR_UNSUPPORTED ? "field 'params': " : "",
                 err.message);
        return NULL;
    }
    return r ? NULL : cb_method_params_json(&p, CB_PARAMS_CANONICAL);
}

/* The geometry id of an uploaded mesh (is_cage 0) or cage: from its
 * summary, or for an upload stored before geometry ids, read again. 0, or
 * -1 when the blob cannot be read. */
static int object_geometry(cbd_store *store, const char *id, int is_cage, const char *summary,
                           char out[72])
{
    json_t *o = summary ? json_loads(summary, 0, NULL) : NULL;
    const char *g = json_string_value(json_object_get(o, "geometry"));
    if (g && valid_id(g)) {
        snprintf(out, 72, "%s", g);
        json_decref(o);
        return 0;
    }
    json_decref(o);
    cb_mesh m;
    cb_error err;
    memset(&err, 0, sizeof err);
    /* As upload() read it: a model without its faces, a cage with them,
     * neither checked nor oriented. */
    int rc = cbd_load_mesh_opt(store, id, 0, 0, cbd_read_skip(is_cage), &m, NULL, &err) ==
                         CB_OK &&
                     cb_mesh_geometry_id(&m, is_cage, out, &err) == CB_OK
                 ? 0
                 : -1;
    cb_mesh_free(&m);
    return rc;
}

/* Admission of a new bind, before it is queued: its weights (points x
 * columns x dtype size) against the data directory's free space (507) and
 * --max-weights (413, default half that space), and its working memory
 * against --max-memory (413): harmonic's grid (cb_harmonic_memory_bound),
 * imvc's weights held in memory before they are written. 0 admitted; else
 * the status, with the problem in adm (type slug and detail). */
typedef struct admission {
    int status;
    const char *slug;
    char detail[400];
    double bytes; /* of the weights; -1 unknown */
} admission;

static void admit_bind(cbd_request *rq, cbd_store *store, cb_method m, const char *precision,
                       const char *canon, long long npoints, const char *cage_id,
                       admission *adm)
{
    const cbd_config *cfg = cbd_server_config(rq->srv);
    cb_mesh cage;
    cb_error err;
    cb_method_params mp;
    memset(adm, 0, sizeof *adm);
    adm->bytes = -1;
    memset(&cage, 0, sizeof cage);
    memset(&err, 0, sizeof err);
    /* The cage as the job will read it: validated, so its counts are the
     * job's. A cage that does not load fails the job as it always did. */
    if (npoints < 0 || cbd_load_mesh(store, cage_id, 1, 0, &cage, &err) != CB_OK) return;
    size_t ncols = cage.nverts + (m == CB_METHOD_GREEN ? cage.ntris : 0);
    double esize = strcmp(precision, "fp32") == 0 ? 4 : 8;
    double bytes = (double)npoints * (double)ncols * esize;
    adm->bytes = bytes;
    struct statvfs vfs;
    double avail = statvfs(cfg->data_dir, &vfs) == 0
                       ? (double)vfs.f_bavail * (double)vfs.f_frsize
                       : -1;
    double limit = cfg->max_weights ? (double)cfg->max_weights : avail >= 0 ? 0.5 * avail : -1;
    if (avail >= 0 && bytes > avail) {
        adm->status = 507;
        adm->slug = "insufficient-storage";
        snprintf(adm->detail, sizeof adm->detail,
                 "the weights of this bind (%lld points x %zu columns x %.0f bytes = %.0f "
                 "bytes) exceed the %.0f bytes free in the data directory",
                 npoints, ncols, esize, bytes, avail);
    } else if (limit >= 0 && bytes > limit) {
        adm->status = 413;
        adm->slug = "weights-too-large";
        snprintf(adm->detail, sizeof adm->detail,
                 "the weights of this bind (%lld points x %zu columns x %.0f bytes = %.0f "
                 "bytes) exceed the limit of %.0f bytes (--max-weights%s)",
                 npoints, ncols, esize, bytes, limit,
                 cfg->max_weights ? "" : "; default: half the data directory's free space");
    } else if ((m == CB_METHOD_HARMONIC || m == CB_METHOD_IMVC) &&
               cb_method_params_from_json(&mp, m, canon, CB_PARAMS_LENIENT, &err) == CB_OK) {
        double mem = (double)npoints * (double)cage.nverts * 8; /* imvc: its weights */
        if (m == CB_METHOD_HARMONIC) {
            cb_harmonic_options ho;
            memset(&ho, 0, sizeof ho);
            cb_method_params_apply(&mp, NULL, &ho, NULL);
            mem = cb_harmonic_memory_bound(&cage, (size_t)npoints, &ho);
        }
        if (mem > (double)cfg->max_memory) {
            adm->status = 413;
            adm->slug = "memory-too-large";
            snprintf(adm->detail, sizeof adm->detail,
                     "this %s bind needs up to %.0f bytes of working memory (%lld points, "
                     "%zu cage vertices%s), above the limit of %zu bytes (--max-memory)",
                     cb_method_name(m), mem, npoints, cage.nverts,
                     m == CB_METHOD_HARMONIC ? ", the grid's cells x cage vertices x 4 bytes"
                                             : "",
                     cfg->max_memory);
        }
    }
    cb_mesh_free(&cage);
}

static void h_post_binding(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    char *text = NULL, *canon = NULL;
    size_t len = 0;
    json_t *root = NULL;
    json_error_t je;
    cbd_job_row req, job;
    memset(&req, 0, sizeof req);
    memset(&job, 0, sizeof job);
    cbd_store *store = cbd_server_store(rq->srv);
    if (read_small_body(rq, &text, &len)) {
        cbd_reply_problem(rp, rq, 500, "store-failed", "cannot read the request body");
        goto cleanup;
    }
    root = json_loadb(text, len, 0, &je);
    if (!root) {
        cbd_reply_problem(rp, rq, 400, "malformed-json",
                          "malformed JSON at line %d, column %d "
                          "(byte %d): %s",
                          je.line, je.column, je.position, je.text);
        goto cleanup;
    }
    if (!json_is_object(root)) {
        cbd_reply_problem(rp, rq, 400, "malformed-json",
                          "the body must be a JSON object "
                          "{mesh, cage, method, precision, params}");
        goto cleanup;
    }
    const char *key;
    json_t *val;
    json_object_foreach(root, key, val)
    {
        if (strcmp(key, "mesh") && strcmp(key, "cage") && strcmp(key, "method") &&
            strcmp(key, "precision") && strcmp(key, "params")) {
            cbd_reply_problem(rp, rq, 400, "unknown-field",
                              "unknown field '%s' (expected mesh, "
                              "cage, method, precision, params)",
                              key);
            goto cleanup;
        }
    }
    static const char *const required[] = {"mesh", "cage", "method"};
    for (int i = 0; i < 3; i++) {
        json_t *v = json_object_get(root, required[i]);
        if (!v) {
            cbd_reply_problem(rp, rq, 400, "missing-field", "missing field '%s'", required[i]);
            goto cleanup;
        }
        if (!json_is_string(v)) {
            cbd_reply_problem(rp, rq, 400, "bad-field", "field '%s' must be a string",
                              required[i]);
            goto cleanup;
        }
    }
    const char *mesh = json_string_value(json_object_get(root, "mesh"));
    const char *cage = json_string_value(json_object_get(root, "cage"));
    const char *method = json_string_value(json_object_get(root, "method"));
    json_t *pj = json_object_get(root, "precision");
    if (pj && !json_is_string(pj)) {
        cbd_reply_problem(rp, rq, 400, "bad-field", "field 'precision' must be a string");
        goto cleanup;
    }
    /* fp32 as on the command line (README: precision). */
    const char *precision = pj ? json_string_value(pj) : "fp32";
    json_t *params = json_object_get(root, "params");
    if (params && !json_is_object(params)) {
        cbd_reply_problem(rp, rq, 400, "bad-field", "field 'params' must be an object");
        goto cleanup;
    }
    cb_method m = cb_method_from_name(method);
    if (m == CB_METHOD_NONE) {
        cbd_reply_problem(rp, rq, 422, "unknown-method",
                          "field 'method': '%s' is not supported by "
                          "this server (supported: mvc, green, harmonic, imvc, qmvc)",
                          method);
        goto cleanup;
    }
    if (strcmp(precision, "fp32") && strcmp(precision, "fp64")) {
        cbd_reply_problem(rp, rq, 422, "unknown-precision",
                          "field 'precision': '%s' is not fp32 "
                          "or fp64",
                          precision);
        goto cleanup;
    }
    char pmsg[600];
    const char *pslug = NULL;
    canon = canonical_params(m, params, &pslug, pmsg, sizeof pmsg);
    if (!canon) {
        cbd_reply_problem(rp, rq, pslug ? 422 : 500, pslug ? pslug : "internal", "%s",
                          pslug ? pmsg : "out of memory");
        goto cleanup;
    }
    const char *fields[2] = {"mesh", "cage"}, *ids[2] = {mesh, cage};
    char geometry[2][72];
    long long npoints = -1;
    for (int i = 0; i < 2; i++) {
        char *summary = NULL;
        int have = valid_id(ids[i]) ? visible(rq, fields[i], ids[i]) : 0;
        if (have == 1)
            have = cbd_store_object_get(store, i ? "cages" : "meshes", ids[i], &summary, NULL);
        if (have != 1) {
            cbd_reply_problem(rp, rq, have < 0 ? 500 : 422, "unknown-reference",
                              "field '%s': no %s with id %s (upload it with POST /v1/%s)",
                              fields[i], fields[i], ids[i], i ? "cages" : "meshes");
            free(summary);
            goto cleanup;
        }
        int g = object_geometry(store, ids[i], i, summary, geometry[i]);
        if (i == 0) {
            json_t *so = summary ? json_loads(summary, 0, NULL) : NULL;
            json_t *nv = json_object_get(so, "vertices");
            if (json_is_integer(nv)) npoints = (long long)json_integer_value(nv);
            json_decref(so);
        }
        free(summary);
        if (g) {
            cbd_reply_problem(rp, rq, 500, "store-failed", "cannot read the %s %s", fields[i],
                              ids[i]);
            goto cleanup;
        }
    }
    cb_binding_id(geometry[0], geometry[1], method, precision, canon, req.binding);
    /* A binding an earlier release made of these inputs, under the id it
     * hashed from the file ids and its release, is still the binding of
     * this request. */
    char legacy[72];
    cbd_binding_row lb;
    cb_binding_id_v1(mesh, cage, method, precision, canon, legacy);
    if (cbd_store_binding_get(store, legacy, &lb) == 1 && visible(rq, "binding", legacy) == 1) {
        cbd_binding_row_free(&lb);
        cbd_reply_header(rp, MHD_HTTP_HEADER_LOCATION, "/v1/bindings/%s", legacy);
        int have_job = cbd_store_job_latest_for_binding(store, legacy, &job);
        json_t *o = json_pack("{s:s, s:o}", "binding", legacy, "job",
                              have_job == 1 ? job_json(&job, 0) : json_null());
        reply_json(rp, 303, o);
        goto cleanup;
    }
    cbd_binding_row_free(&lb);
    snprintf(req.mesh, sizeof req.mesh, "%s", mesh);
    snprintf(req.cage, sizeof req.cage, "%s", cage);
    snprintf(req.method, sizeof req.method, "%s", cb_method_name(m));
    snprintf(req.precision, sizeof req.precision, "%s", precision);
    req.params = canon;
    admission adm;
    admit_bind(rq, store, m, precision, canon, npoints, cage, &adm);
    /* A binding another tenant made is not computed again: only this
     * tenant's quota can refuse it. */
    if (adm.status) {
        cbd_binding_row eb;
        if (cbd_store_binding_get(store, req.binding, &eb) == 1) adm.status = 0;
        cbd_binding_row_free(&eb);
    }
    if (adm.status == 0 && adm.bytes > 0 && rq->tenant.quota_bytes > 0) {
        cbd_reply quota;
        memset(&quota, 0, sizeof quota);
        if (bytes_quota(rq, &quota, adm.bytes, "the weights of this bind")) {
            json_t *qo = quota.body ? json_loads(quota.body, 0, NULL) : NULL;
            adm.status = quota.status;
            adm.slug = quota.status == 507 ? "quota-exceeded" : "store-failed";
            snprintf(adm.detail, sizeof adm.detail, "%s",
                     qo ? detail_text(qo) : "the tenant's usage could not be read");
            json_decref(qo);
        }
        free(quota.body);
    }
    int r = cbd_jobs_submit_for(cbd_server_jobs(rq->srv), &req, adm.status != 0, &rq->tenant,
                                &job);
    req.params = NULL;
    switch (r) {
    case CBD_SUBMIT_NEW:
    case CBD_SUBMIT_EXISTING: {
        int cancel = 0;
        cbd_jobs_overlay(cbd_server_jobs(rq->srv), &job, &cancel);
        cbd_reply_header(rp, MHD_HTTP_HEADER_LOCATION, "/v1/jobs/%s", job.id);
        retry_after(rp, &job);
        reply_json(rp, 202, job_json(&job, cancel));
        break;
    }
    case CBD_SUBMIT_DONE: {
        cbd_reply_header(rp, MHD_HTTP_HEADER_LOCATION, "/v1/bindings/%s", req.binding);
        json_t *o = json_pack("{s:s, s:o}", "binding", req.binding, "job",
                              job.id[0] ? job_json(&job, 0) : json_null());
        reply_json(rp, 303, o);
        break;
    }
    case CBD_SUBMIT_FULL:
        cbd_reply_problem(rp, rq, 429, "queue-full",
                          "%zu bind jobs are queued, the limit "
                          "(--max-queue); retry later",
                          cbd_server_config(rq->srv)->max_queue);
        cbd_reply_header(rp, MHD_HTTP_HEADER_RETRY_AFTER, "5");
        break;
    case CBD_SUBMIT_REFUSED:
        cbd_reply_problem(rp, rq, adm.status, adm.slug, "%s", adm.detail);
        break;
    case CBD_SUBMIT_QUOTA:
        cbd_reply_problem(rp, rq, 429, "quota-exceeded",
                          "tenant '%s' has %lld bind jobs queued or running, its quota "
                          "(quota_jobs); retry when one has finished",
                          rq->tenant.name, rq->tenant.quota_jobs);
        cbd_reply_header(rp, MHD_HTTP_HEADER_RETRY_AFTER, "5");
        break;
    default: reply_store_failed(rq, rp, "cannot create the job");
    }
cleanup:
    cbd_job_row_free(&job);
    json_decref(root);
    free(canon);
    free(text);
}

static int get_binding(cbd_request *rq, cbd_reply *rp, cbd_binding_row *b)
{
    /* Callers free *b whatever the outcome, also when the id is refused
     * before the store (which would have cleared it) is asked. */
    memset(b, 0, sizeof *b);
    int r = valid_id(rq->params[0]) ? visible(rq, "binding", rq->params[0]) : 0;
    if (r == 1) r = cbd_store_binding_get(cbd_server_store(rq->srv), rq->params[0], b);
    if (r != 1)
        cbd_reply_problem(rp, rq, r < 0 ? 500 : 404, r < 0 ? "store-failed" : "not-found",
                          "no binding with id %s (bindings exist once their job succeeded)",
                          rq->params[0]);
    return r == 1 ? 0 : -1;
}

/* A binding's engine as "<device>-<precision>". Bindings stored before
 * the engine string had its meaning held the release in "engine" and the
 * device in "device" ("opencl-fp32 NAME", "cpu-fp64", "cpu (...)"). */
static void binding_engine(json_t *meta, char *out, size_t cap)
{
    const char *e = json_string_value(json_object_get(meta, "engine"));
    if (json_object_get(meta, "version") && e) {
        snprintf(out, cap, "%s", e);
        return;
    }
    const char *d = json_string_value(json_object_get(meta, "device"));
    snprintf(out, cap, "%s",
             d && strncmp(d, "opencl-fp32", 11) == 0   ? "opencl-fp32"
             : d && strncmp(d, "opencl-fp64", 11) == 0 ? "opencl-fp64"
                                                       : "cpu-fp64");
}

static void h_get_binding(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    cbd_binding_row b;
    if (get_binding(rq, rp, &b) == 0) {
        if (cbd_etag_matches(rq, b.id)) {
            reply_not_modified(rp, b.id);
        } else {
            b.meta = own_view(rq, "binding", b.id, b.meta);
            cbd_reply_body(rp, 200, JSON_TYPE, b.meta, strlen(b.meta));
            b.meta = NULL;
            cbd_reply_header(rp, MHD_HTTP_HEADER_ETAG, "\"%s\"", b.id);
        }
    }
    cbd_binding_row_free(&b);
}

/* GET /v1/bindings: pages of binding metadata, filtered by the mesh, the
 * cage and the method they were made with. */
static void h_list_bindings(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    long limit;
    if (parse_limit(rq, rp, &limit)) return;
    cbd_list_query q = {cbd_query(rq, "after"),  (int)limit,
                        cbd_query(rq, "mesh"),   cbd_query(rq, "cage"),
                        cbd_query(rq, "method"), rq->tenant.admin ? NULL : rq->tenant.name};
    const char *ids[2] = {q.mesh, q.cage}, *names[2] = {"mesh", "cage"};
    for (int i = 0; i < 2; i++)
        if (ids[i] && !valid_id(ids[i])) {
            cbd_reply_problem(rp, rq, 400, "bad-parameter",
                              "%s=%s: expected a %s id (sha256: and 64 hex digits)", names[i],
                              ids[i], names[i]);
            return;
        }
    if (q.method && cb_method_from_name(q.method) == CB_METHOD_NONE) {
        char known[128] = "";
        for (size_t i = 0; i < cb_method_count(); i++) {
            size_t l = strlen(known);
            snprintf(known + l, sizeof known - l, "%s%s", i ? ", " : "",
                     cb_method_spec_at(i)->name);
        }
        cbd_reply_problem(rp, rq, 400, "bad-parameter", "method=%s: expected one of %s",
                          q.method, known);
        return;
    }
    if (q.method) q.method = cb_method_name(cb_method_from_name(q.method));
    list_reply(rq, rp, "bindings", &q);
}

/* GET /v1/bindings/{id}/sidecar: the JSON sidecar `cagebind bind` writes
 * next to its weights, for the weights as GET .../weights?dtype= sends
 * them, with the binding id. */
static void h_get_sidecar(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    cbd_binding_row b;
    json_t *meta = NULL;
    cb_mesh cage;
    cb_error err;
    char *params = NULL, *quality = NULL, *report = NULL, *text = NULL;
    memset(&cage, 0, sizeof cage);
    memset(&err, 0, sizeof err);
    if (get_binding(rq, rp, &b)) goto cleanup;
    const char *dts = cbd_query(rq, "dtype");
    if (dts && strcmp(dts, "f32") != 0 && strcmp(dts, "f64") != 0) {
        cbd_reply_problem(rp, rq, 400, "bad-parameter", "dtype=%s: expected f32 or f64", dts);
        goto cleanup;
    }
    char etag[120];
    snprintf(etag, sizeof etag, "%s;sidecar;%s", b.id, dts ? dts : "f64");
    if (cbd_etag_matches(rq, etag)) {
        reply_not_modified(rp, etag);
        goto cleanup;
    }
    meta = json_loads(b.meta, 0, NULL);
    cb_method m = cb_method_from_name(json_string_value(json_object_get(meta, "method")));
    cb_method_params mp;
    json_t *pj = json_object_get(meta, "params");
    char *ptext = pj ? json_dumps(pj, JSON_COMPACT) : NULL;
    cb_result r = m == CB_METHOD_NONE
                      ? CB_ERR_INVALID
                      : cb_method_params_from_json(&mp, m, ptext, CB_PARAMS_LENIENT, &err);
    free(ptext);
    if (r == CB_OK) params = cb_method_params_json(&mp, CB_PARAMS_SIDECAR);
    if (!params) {
        cbd_reply_problem(rp, rq, 500, "store-failed", "binding %s has unreadable metadata",
                          b.id);
        goto cleanup;
    }
    cb_cage_report rep;
    memset(&rep, 0, sizeof rep);
    if (cbd_load_mesh_opt(cbd_server_store(rq->srv), b.cage, 1, 0, cbd_read_skip(1), &cage,
                          &rep, &err) != CB_OK) {
        cbd_reply_problem(rp, rq, 500, "store-failed", "cannot load the cage of %s: %s", b.id,
                          err.message);
        goto cleanup;
    }
    json_t *q = json_object_get(meta, "quality"), *rj = json_object_get(meta, "report");
    if (json_is_object(q)) quality = json_dumps(q, JSON_COMPACT | JSON_REAL_PRECISION(17));
    if (json_is_object(rj)) { /* as cb_bind_report_json has it: {"<method>": {...}} */
        json_t *wrap = json_pack("{s:O}", cb_method_name(m), rj);
        report = wrap ? json_dumps(wrap, JSON_COMPACT | JSON_REAL_PRECISION(17)) : NULL;
        json_decref(wrap);
    }
    char engine[32];
    binding_engine(meta, engine, sizeof engine);
    cb_binding_meta sm;
    memset(&sm, 0, sizeof sm);
    sm.method = m;
    sm.params_json = params;
    sm.engine = engine;
    snprintf(sm.mesh_hash, sizeof sm.mesh_hash, "%s", b.mesh);
    snprintf(sm.cage_hash, sizeof sm.cage_hash, "%s", b.cage);
    sm.cage = &cage;
    sm.npoints = (size_t)b.npoints;
    sm.nphi = (size_t)b.nphi;
    sm.npsi = (size_t)b.npsi;
    sm.dtype = dts && strcmp(dts, "f32") == 0 ? CB_DTYPE_F32 : CB_DTYPE_F64;
    sm.cage_report = &rep;
    sm.precision = json_string_value(json_object_get(meta, "precision"));
    sm.binding = b.id;
    sm.quality_json = quality;
    sm.report_json = report;
    /* Bindings stored before "version" had the release in "engine". */
    json_t *ver = json_object_get(meta, "version");
    sm.version = json_string_value(ver ? ver : json_object_get(meta, "engine"));
    r = cb_sidecar_json(&sm, &text, &err);
    if (r != CB_OK) {
        cbd_reply_problem(rp, rq, r == CB_ERR_NOMEM ? 507 : 500,
                          r == CB_ERR_NOMEM ? "no-memory" : "internal", "%s", err.message);
        goto cleanup;
    }
    cbd_reply_body(rp, 200, JSON_TYPE, text, strlen(text));
    text = NULL;
    cbd_reply_header(rp, MHD_HTTP_HEADER_ETAG, "\"%s\"", etag);
cleanup:
    free(text);
    free(params);
    free(quality);
    free(report);
    json_decref(meta);
    cb_mesh_free(&cage);
    cbd_binding_row_free(&b);
}

static void h_delete_binding(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    const char *id = rq->params[0];
    int gone = 1;
    int r = !valid_id(id)      ? 1
            : rq->tenant.admin ? cbd_store_binding_delete(cbd_server_store(rq->srv), id)
                               : cbd_store_release(cbd_server_store(rq->srv), "binding", id,
                                                   rq->tenant.name, NULL, &gone);
    if (r == 0 && gone) cbd_wcache_drop(cbd_server_wcache(rq->srv), id);
    if (r == 0)
        cbd_reply_body(rp, 204, "", NULL, 0);
    else if (r == 1)
        cbd_reply_problem(rp, rq, 404, "not-found", "no binding with id %s", id);
    else
        reply_store_failed(rq, rp, "cannot delete the binding");
}

/* Streams the weights: the stored rows (f64, or f32 for an fp32 binding),
 * sliced to columns [c0, c1) and converted to the requested dtype block by
 * block (f32 -> f64 is exact, f64 -> f32 rounds once), optionally through a
 * streaming zstd or gzip compressor, or only the byte range [first, first +
 * left) of the uncompressed .npy. Memory stays O(block), whatever N. */
typedef struct wstream {
    int fd;
    long long data_off;
    size_t npoints, nsrc, c0, c1;
    cb_dtype dt, sdt; /* sent, stored */
    char hdr[256];
    size_t hlen, hpos;
    size_t row; /* next source row to read */
    size_t block_rows;
    unsigned char *src; /* block_rows * nsrc values of sdt */
    unsigned char *out; /* converted block */
    size_t out_len, out_pos;
    size_t skip;   /* bytes of the next block before the range starts */
    uint64_t left; /* bytes of the .npy still to send */
    int file;      /* a stored blob as it is, from byte fpos (object downloads) */
    uint64_t fpos;
    ZSTD_CCtx *z;
    z_stream *gz;
    unsigned char *zin;
    size_t zin_cap, zin_len, zin_pos;
    int raw_eof, z_done;
} wstream;

#define WSTREAM_ZIN 131072

static void wstream_free(void *cls)
{
    wstream *w = cls;
    if (!w) return;
    if (w->fd >= 0) close(w->fd);
    free(w->src);
    free(w->out);
    free(w->zin);
    ZSTD_freeCCtx(w->z);
    if (w->gz) deflateEnd(w->gz);
    free(w->gz);
    free(w);
}

/* Starts the stream at byte first of the .npy: in the header, or in row
 * (first - hlen) / row_bytes at the byte the remainder gives. */
static void wstream_seek(wstream *w, uint64_t first)
{
    size_t esize = w->dt == CB_DTYPE_F32 ? 4 : 8, row_bytes = (w->c1 - w->c0) * esize;
    if (first < w->hlen || row_bytes == 0) {
        w->hpos = (size_t)first;
        return;
    }
    w->hpos = w->hlen;
    w->row = (size_t)((first - w->hlen) / row_bytes);
    w->skip = (size_t)((first - w->hlen) % row_bytes);
}

/* Next bytes of the uncompressed .npy; 0 at the end, -1 on error. */
static ssize_t raw_next(wstream *w, unsigned char *dst, size_t cap)
{
    size_t n = 0;
    if (cap > w->left) cap = (size_t)w->left;
    while (w->file && n < cap) {
        ssize_t r = pread(w->fd, dst + n, cap - n, (off_t)w->fpos);
        if (r < 0 && errno == EINTR) continue;
        if (r < 0) return -1;
        if (r == 0) break;
        n += (size_t)r;
        w->fpos += (uint64_t)r;
    }
    while (!w->file && n < cap) {
        if (w->hpos < w->hlen) {
            size_t k = w->hlen - w->hpos < cap - n ? w->hlen - w->hpos : cap - n;
            memcpy(dst + n, w->hdr + w->hpos, k);
            w->hpos += k;
            n += k;
            continue;
        }
        if (w->out_pos == w->out_len) {
            if (w->row >= w->npoints) break;
            size_t rows = w->npoints - w->row < w->block_rows ? w->npoints - w->row
                                                              : w->block_rows;
            size_t ssize = w->sdt == CB_DTYPE_F32 ? sizeof(float) : sizeof(double);
            size_t bytes = rows * w->nsrc * ssize, got = 0;
            off_t off = (off_t)w->data_off + (off_t)(w->row * w->nsrc * ssize);
            while (got < bytes) {
                ssize_t r = pread(w->fd, w->src + got, bytes - got, off + (off_t)got);
                if (r < 0 && errno == EINTR) continue;
                if (r <= 0) return -1;
                got += (size_t)r;
            }
            size_t nc = w->c1 - w->c0, k = 0;
            for (size_t i = 0; i < rows; i++) {
                const unsigned char *sp = w->src + (i * w->nsrc + w->c0) * ssize;
                if (w->dt == w->sdt) {
                    memcpy(w->out + k * ssize, sp, nc * ssize);
                } else if (w->dt == CB_DTYPE_F32) {
                    const double *srow = (const double *)(const void *)sp;
                    float *o = (float *)(void *)w->out + k;
                    for (size_t c = 0; c < nc; c++) o[c] = (float)srow[c];
                } else {
                    const float *srow = (const float *)(const void *)sp;
                    double *o = (double *)(void *)w->out + k;
                    for (size_t c = 0; c < nc; c++) o[c] = (double)srow[c];
                }
                k += nc;
            }
            w->out_len = k * (w->dt == CB_DTYPE_F32 ? 4 : 8);
            w->out_pos = w->skip;
            w->skip = 0;
            w->row += rows;
        }
        size_t k = w->out_len - w->out_pos < cap - n ? w->out_len - w->out_pos : cap - n;
        memcpy(dst + n, w->out + w->out_pos, k);
        w->out_pos += k;
        n += k;
    }
    w->left -= n;
    return (ssize_t)n;
}

/* Refills the compressor's input; 0, or -1 on a read error. */
static int zin_fill(wstream *w)
{
    if (w->zin_pos < w->zin_len || w->raw_eof) return 0;
    ssize_t n = raw_next(w, w->zin, w->zin_cap);
    if (n < 0) return -1;
    w->zin_len = (size_t)n;
    w->zin_pos = 0;
    if (n == 0) w->raw_eof = 1;
    return 0;
}

static ssize_t wstream_read(void *cls, uint64_t pos, char *buf, size_t max)
{
    wstream *w = cls;
    (void)pos;
    if (w->z) {
        ZSTD_outBuffer out = {buf, max, 0};
        while (out.pos == 0) {
            if (w->z_done) return MHD_CONTENT_READER_END_OF_STREAM;
            if (zin_fill(w)) return MHD_CONTENT_READER_END_WITH_ERROR;
            ZSTD_inBuffer in = {w->zin, w->zin_len, w->zin_pos};
            size_t rem = ZSTD_compressStream2(w->z, &out, &in,
                                              w->raw_eof ? ZSTD_e_end : ZSTD_e_continue);
            if (ZSTD_isError(rem)) return MHD_CONTENT_READER_END_WITH_ERROR;
            w->zin_pos = in.pos;
            if (w->raw_eof && rem == 0) w->z_done = 1;
        }
        return (ssize_t)out.pos;
    }
    if (w->gz) {
        z_stream *g = w->gz;
        g->next_out = (unsigned char *)buf;
        g->avail_out = (uInt)(max > UINT_MAX ? UINT_MAX : max);
        uInt cap = g->avail_out;
        while (g->avail_out == cap) {
            if (w->z_done) return MHD_CONTENT_READER_END_OF_STREAM;
            if (zin_fill(w)) return MHD_CONTENT_READER_END_WITH_ERROR;
            g->next_in = w->zin + w->zin_pos;
            g->avail_in = (uInt)(w->zin_len - w->zin_pos);
            int r = deflate(g, w->raw_eof ? Z_FINISH : Z_NO_FLUSH);
            w->zin_pos = w->zin_len - g->avail_in;
            if (r == Z_STREAM_END)
                w->z_done = 1;
            else if (r != Z_OK && r != Z_BUF_ERROR)
                return MHD_CONTENT_READER_END_WITH_ERROR;
        }
        return (ssize_t)(cap - g->avail_out);
    }
    ssize_t n = raw_next(w, (unsigned char *)buf, max);
    return n < 0    ? MHD_CONTENT_READER_END_WITH_ERROR
           : n == 0 ? MHD_CONTENT_READER_END_OF_STREAM
                    : n;
}

/* The compressor of the chosen coding ("zstd", "gzip"); 0, or -1 when
 * memory ran out. gzip at level 1: on f32 Green weights (200k points x 20
 * columns) level 6 was 0.4% smaller and 18% slower, and deflate, at tens of
 * MB/s, is already the bottleneck of a download; zstd 3 is both smaller and
 * an order of magnitude faster. */
static int wstream_compress(wstream *w, const char *enc, uint64_t total)
{
    w->zin_cap = WSTREAM_ZIN;
    w->zin = malloc(w->zin_cap);
    if (!w->zin) return -1;
    if (strcmp(enc, "zstd") == 0) {
        w->z = ZSTD_createCCtx();
        if (!w->z) return -1;
        ZSTD_CCtx_setParameter(w->z, ZSTD_c_compressionLevel, 3);
        ZSTD_CCtx_setPledgedSrcSize(w->z, total);
        return 0;
    }
    w->gz = calloc(1, sizeof *w->gz);
    if (!w->gz) return -1;
    if (deflateInit2(w->gz, 1, Z_DEFLATED, 16 + MAX_WBITS, 8, Z_DEFAULT_STRATEGY) != Z_OK) {
        free(w->gz);
        w->gz = NULL;
        return -1;
    }
    return 0;
}

static void h_get_weights(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    cbd_binding_row b;
    wstream *w = NULL;
    if (get_binding(rq, rp, &b)) goto cleanup;
    const char *dts = cbd_query(rq, "dtype"), *part = cbd_query(rq, "part");
    cb_dtype dt = CB_DTYPE_F64;
    if (dts && strcmp(dts, "f32") == 0)
        dt = CB_DTYPE_F32;
    else if (dts && strcmp(dts, "f64") != 0) {
        cbd_reply_problem(rp, rq, 400, "bad-parameter", "dtype=%s: expected f32 or f64", dts);
        goto cleanup;
    }
    size_t c0 = 0, c1 = (size_t)b.ncols;
    if (part && strcmp(part, "phi") == 0) {
        c1 = (size_t)b.nphi;
    } else if (part && strcmp(part, "psi") == 0) {
        if (b.npsi == 0) {
            cbd_reply_problem(rp, rq, 422, "no-psi",
                              "part=psi: binding %s has no psi columns "
                              "(only Green bindings do)",
                              b.id);
            goto cleanup;
        }
        c0 = (size_t)b.nphi;
    } else if (part) {
        cbd_reply_problem(rp, rq, 400, "bad-parameter", "part=%s: expected phi or psi", part);
        goto cleanup;
    }
    w = calloc(1, sizeof *w);
    if (!w) goto oom;
    w->fd = -1;
    char path[1200];
    cbd_store_blob_path(cbd_server_store(rq->srv), b.weights, path, sizeof path);
    w->fd = open(path, O_RDONLY);
    struct stat sb;
    if (w->fd < 0 || fstat(w->fd, &sb) != 0) {
        cbd_reply_problem(rp, rq, 500, "store-failed", "the weights blob of %s is missing",
                          b.id);
        goto cleanup;
    }
    touch_binding(rq, b.id);
    w->data_off = b.data_offset;
    w->npoints = (size_t)b.npoints;
    w->nsrc = (size_t)b.ncols;
    w->c0 = c0;
    w->c1 = c1;
    w->dt = dt;
    w->sdt = b.dtype;
    size_t shape[2] = {w->npoints, c1 - c0};
    if (cb_npy_header(dt, shape, 2, w->hdr, sizeof w->hdr, &w->hlen) != CB_OK) goto oom;
    uint64_t total = (uint64_t)w->hlen +
                     (uint64_t)w->npoints * (c1 - c0) * (dt == CB_DTYPE_F32 ? 4u : 8u);
    /* The identity representation's tag: ranges and If-Range refer to it.
     * A range is always answered in the identity coding. */
    char etag[160];
    snprintf(etag, sizeof etag, "%s;%s;%s", b.id, dt == CB_DTYPE_F32 ? "f32" : "f64",
             part ? part : "all");
    uint64_t first = 0, last = total ? total - 1 : 0;
    int range = cbd_byte_range(rq, total, etag, sb.st_mtime, &first, &last);
    const char *enc = range ? NULL : cbd_pick_encoding(rq->accept_encoding);
    if (enc) {
        size_t el = strlen(etag);
        snprintf(etag + el, sizeof etag - el, ";%s", enc);
    }
    if (cbd_etag_matches(rq, etag) || cbd_not_modified_since(rq, sb.st_mtime)) {
        reply_not_modified(rp, etag);
        cbd_reply_last_modified(rp, sb.st_mtime);
        goto cleanup;
    }
    if (range < 0) {
        cbd_reply_problem(rp, rq, 416, "range-not-satisfiable",
                          "Range: %s is outside the %llu bytes of the .npy", rq->range,
                          (unsigned long long)total);
        cbd_reply_header(rp, MHD_HTTP_HEADER_CONTENT_RANGE, "bytes */%llu",
                         (unsigned long long)total);
        cbd_reply_header(rp, MHD_HTTP_HEADER_ACCEPT_RANGES, "bytes");
        goto cleanup;
    }
    w->block_rows = w->nsrc ? 65536 / (w->nsrc * sizeof(double)) : 1;
    if (w->block_rows == 0) w->block_rows = 1;
    w->src = malloc(w->block_rows * (w->nsrc ? w->nsrc : 1) * sizeof(double));
    w->out = malloc(w->block_rows * (w->nsrc ? w->nsrc : 1) * sizeof(double));
    if (!w->src || !w->out) goto oom;
    w->left = total;
    if (range) {
        wstream_seek(w, first);
        w->left = last - first + 1;
    }
    if (enc && wstream_compress(w, enc, total)) goto oom;
    struct MHD_Response *resp = MHD_create_response_from_callback(
        enc ? MHD_SIZE_UNKNOWN : w->left, 64 * 1024, wstream_read, w, wstream_free);
    if (!resp) goto oom;
    w = NULL; /* owned by the response */
    rp->status = range ? 206 : 200;
    rp->stream = resp;
    snprintf(rp->ctype, sizeof rp->ctype, "application/x-npy");
    cbd_reply_header(rp, MHD_HTTP_HEADER_ETAG, "\"%s\"", etag);
    cbd_reply_last_modified(rp, sb.st_mtime);
    cbd_reply_header(rp, MHD_HTTP_HEADER_ACCEPT_RANGES, "bytes");
    cbd_reply_header(rp, MHD_HTTP_HEADER_VARY, "Accept-Encoding");
    cbd_reply_header(rp, "X-Uncompressed-Length", "%llu", (unsigned long long)total);
    cbd_reply_header(rp, MHD_HTTP_HEADER_CONTENT_DISPOSITION,
                     "attachment; filename=\"weights%s%s.npy\"", part ? "-" : "",
                     part ? part : "");
    if (enc) cbd_reply_header(rp, MHD_HTTP_HEADER_CONTENT_ENCODING, "%s", enc);
    if (range)
        cbd_reply_header(rp, MHD_HTTP_HEADER_CONTENT_RANGE, "bytes %llu-%llu/%llu",
                         (unsigned long long)first, (unsigned long long)last,
                         (unsigned long long)total);
    goto cleanup;
oom:
    cbd_reply_problem(rp, rq, 500, "internal", "out of memory");
cleanup:
    wstream_free(w);
    cbd_binding_row_free(&b);
}

/* ?download=1 of a mesh or cage: the stored bytes, a range of them, or
 * the whole compressed as Accept-Encoding asks. Takes fd. */
static void download_blob(cbd_request *rq, cbd_reply *rp, const char *id, int fd,
                          const struct stat *sb, const char *ctype)
{
    uint64_t size = (uint64_t)sb->st_size, first = 0, last = size ? size - 1 : 0;
    int range = cbd_byte_range(rq, size, id, sb->st_mtime, &first, &last);
    const char *enc = range ? NULL : cbd_pick_encoding(rq->accept_encoding);
    char etag[96];
    snprintf(etag, sizeof etag, "%s%s%s", id, enc ? ";" : "", enc ? enc : "");
    struct MHD_Response *resp = NULL;
    wstream *w = NULL;
    if (cbd_etag_matches(rq, etag) || cbd_not_modified_since(rq, sb->st_mtime)) {
        reply_not_modified(rp, etag);
        cbd_reply_last_modified(rp, sb->st_mtime);
        close(fd);
        return;
    }
    if (range < 0) {
        cbd_reply_problem(rp, rq, 416, "range-not-satisfiable",
                          "Range: %s is outside the %llu bytes of %s", rq->range,
                          (unsigned long long)size, id);
        cbd_reply_header(rp, MHD_HTTP_HEADER_CONTENT_RANGE, "bytes */%llu",
                         (unsigned long long)size);
    } else if (enc) {
        w = calloc(1, sizeof *w);
        if (w) {
            w->fd = fd;
            fd = -1;
            w->file = 1;
            w->left = size;
        }
        if (w && wstream_compress(w, enc, size) == 0)
            resp = MHD_create_response_from_callback(MHD_SIZE_UNKNOWN, 64 * 1024, wstream_read,
                                                     w, wstream_free);
        if (resp) w = NULL; /* the response's */
    } else {
        resp = range ? MHD_create_response_from_fd_at_offset64(last - first + 1, fd, first)
                     : MHD_create_response_from_fd(size, fd);
        if (resp) fd = -1; /* the response's */
    }
    wstream_free(w);
    if (fd >= 0) close(fd);
    if (range >= 0 && !resp) {
        cbd_reply_problem(rp, rq, 500, "internal", "out of memory");
        return;
    }
    if (resp) {
        rp->status = range ? 206 : 200;
        rp->stream = resp;
        snprintf(rp->ctype, sizeof rp->ctype, "%s", ctype ? ctype : "application/octet-stream");
        if (range)
            cbd_reply_header(rp, MHD_HTTP_HEADER_CONTENT_RANGE, "bytes %llu-%llu/%llu",
                             (unsigned long long)first, (unsigned long long)last,
                             (unsigned long long)size);
        if (enc) cbd_reply_header(rp, MHD_HTTP_HEADER_CONTENT_ENCODING, "%s", enc);
    }
    cbd_reply_header(rp, MHD_HTTP_HEADER_ACCEPT_RANGES, "bytes");
    cbd_reply_header(rp, MHD_HTTP_HEADER_VARY, "Accept-Encoding");
    cbd_reply_header(rp, MHD_HTTP_HEADER_ETAG, "\"%s\"", etag);
    cbd_reply_last_modified(rp, sb->st_mtime);
}

/* Reads the stored weights of a binding into memory, in the blob's dtype
 * (an fp32 binding's floats stay floats; cb_deform takes either). */
static int load_weights(cbd_store *store, const cbd_binding_row *b, cb_method m, cb_weights *w)
{
    char path[1200];
    memset(w, 0, sizeof *w);
    if (cb_weights_alloc_as(w, m, (size_t)b->npoints, (size_t)b->nphi, (size_t)b->npsi,
                            b->dtype) != CB_OK)
        return -1;
    cbd_store_blob_path(store, b->weights, path, sizeof path);
    int fd = open(path, O_RDONLY);
    size_t esize = b->dtype == CB_DTYPE_F32 ? sizeof(float) : sizeof(double);
    size_t bytes = (size_t)b->npoints * (size_t)b->ncols * esize, got = 0;
    char *dst = b->dtype == CB_DTYPE_F32 ? (char *)w->wf : (char *)w->w;
    while (fd >= 0 && got < bytes) {
        ssize_t r = pread(fd, dst + got, bytes - got, (off_t)(b->data_offset + (long long)got));
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) break;
        got += (size_t)r;
    }
    if (fd >= 0) close(fd);
    if (got != bytes) {
        cb_weights_free(w);
        return -1;
    }
    return 0;
}

/* Cache loader: the binding's weights (as stored) and its rest cage. */
typedef struct wload_ctx {
    cbd_store *store;
    const cbd_binding_row *b;
    cb_method method;
} wload_ctx;

static int wload(void *user, cb_weights *w, cb_mesh *cage)
{
    wload_ctx *c = user;
    cb_error err;
    if (cbd_load_mesh(c->store, c->b->cage, 1, 0, cage, &err) != CB_OK) return -1;
    if (load_weights(c->store, c->b, c->method, w)) {
        cb_mesh_free(cage);
        return -1;
    }
    return 0;
}

static int has_npy_magic(const void *data, size_t size)
{
    return size >= 6 && memcmp(data, "\x93NUMPY", 6) == 0;
}

/* The deformed cage(s) a deform request sends. */
typedef struct deform_input {
    double *frames; /* nframes x C x 3, malloc'ed */
    size_t nframes;
    int npy, ndim; /* sent as a .npy of ndim dimensions, else one mesh */
} deform_input;

/* Reads the body: a .npy of shape (F, C, 3) or (C, 3), or one cage in a
 * mesh format with C vertices. 0, or -1 with the problem in rp. */
static int read_deformed_cages(cbd_request *rq, cbd_reply *rp, const void *data, size_t size,
                               size_t C, size_t max_cage_vertices, deform_input *in)
{
    cb_error err;
    memset(&err, 0, sizeof err);
    memset(in, 0, sizeof *in);
    in->nframes = 1;
    in->ndim = 2;
    if (size == 0) {
        cbd_reply_problem(rp, rq, 400, "empty-body",
                          "the body is empty: send a deformed cage "
                          "(OBJ, OFF, PLY with %zu vertices) or a .npy of shape (F, %zu, 3)",
                          C, C);
        return -1;
    }
    in->npy = has_npy_magic(data, size);
    if (in->npy) {
        size_t shape[3];
        int ndim;
        cb_dtype dt;
        if (cb_npy_read_memory(data, size, "body.npy", &in->frames, shape, &ndim, &dt, &err) !=
            CB_OK) {
            char msg[700];
            cb_error_format(&err, msg, sizeof msg);
            cbd_reply_problem(rp, rq, 422, "npy-parse", "%s", msg);
            return -1;
        }
        in->ndim = ndim;
        int ok = (ndim == 2 && shape[0] == C && shape[1] == 3) ||
                 (ndim == 3 && shape[1] == C && shape[2] == 3 && shape[0] > 0);
        if (!ok) {
            cbd_reply_problem(rp, rq, 422, "shape-mismatch",
                              "the .npy must have shape (F, %zu, 3) "
                              "or (%zu, 3): %zu is the cage's vertex count",
                              C, C, C);
            return -1;
        }
        in->nframes = ndim == 3 ? shape[0] : 1;
        return 0;
    }
    cb_format fmt;
    if (rq->content_type) {
        char ct[96];
        snprintf(ct, sizeof ct, "%s", rq->content_type);
        char *semi = strchr(ct, ';');
        if (semi) *semi = 0;
        fmt = cb_format_from_name(ct);
    } else {
        fmt = CB_FMT_AUTO;
    }
    if (fmt == CB_FMT_AUTO) fmt = cb_format_detect(data, size);
    cb_read_options ro;
    memset(&ro, 0, sizeof ro);
    ro.max_vertices = max_cage_vertices;
    ro.skip = cbd_read_skip(0); /* only the positions are used */
    if (fmt == CB_FMT_AUTO) {
        cbd_reply_problem(rp, rq, 415, "unsupported-format",
                          "the body is neither a .npy nor "
                          "a mesh in OBJ, OFF, PLY, STL, glTF or GLB");
        return -1;
    }
    cb_mesh defm;
    memset(&defm, 0, sizeof defm);
    int rc = -1;
    if (cb_mesh_read_memory(data, size, fmt, "deformed-cage", &ro, &defm, &err) != CB_OK) {
        char msg[700];
        cb_error_format(&err, msg, sizeof msg);
        cbd_reply_problem(rp, rq, 422, "mesh-parse", "%s", msg);
    } else if (defm.nverts != C) {
        cbd_reply_problem(rp, rq, 422, "shape-mismatch",
                          "the deformed cage has %zu vertices; "
                          "the binding's cage has %zu",
                          defm.nverts, C);
    } else {
        in->frames = defm.verts;
        defm.verts = NULL;
        rc = 0;
    }
    cb_mesh_free(&defm);
    return rc;
}

/* The answer's format: ?format=, else what was sent (.npy) or the stored
 * mesh's own format. 0, or -1 with the problem in rp. */
static int deform_output_format(cbd_request *rq, cbd_reply *rp, cbd_store *store,
                                const char *mesh_id, const deform_input *in, int *out_npy,
                                cb_format *ofmt)
{
    const char *fq = cbd_query(rq, "format");
    char *msum = NULL;
    json_t *mj = NULL;
    if (cbd_store_object_get(store, "meshes", mesh_id, &msum, NULL) == 1)
        mj = json_loads(msum, 0, NULL);
    *ofmt = cb_format_from_name(json_string_value(json_object_get(mj, "format")));
    json_decref(mj);
    free(msum);
    *out_npy = in->npy;
    if (fq) {
        *out_npy = strcmp(fq, "npy") == 0;
        if (!*out_npy) {
            *ofmt = cb_format_from_name(fq);
            if (*ofmt != CB_FMT_OBJ && *ofmt != CB_FMT_OFF && *ofmt != CB_FMT_PLY &&
                *ofmt != CB_FMT_GLTF && *ofmt != CB_FMT_GLB) {
                cbd_reply_problem(rp, rq, 400, "bad-parameter",
                                  "format=%s: expected obj, off, ply, gltf, glb or npy", fq);
                return -1;
            }
        }
    }
    if (!*out_npy && *ofmt != CB_FMT_OFF && *ofmt != CB_FMT_PLY && *ofmt != CB_FMT_GLTF &&
        *ofmt != CB_FMT_GLB)
        *ofmt = CB_FMT_OBJ;
    if (!*out_npy && in->nframes > 1) {
        cbd_reply_problem(rp, rq, 422, "frames-need-npy",
                          "%zu frames need format=npy; mesh formats "
                          "hold one frame",
                          in->nframes);
        return -1;
    }
    return 0;
}

/* Deforms the binding's points by every frame and answers them as a .npy
 * of dtype dt or as the stored mesh with the deformed vertices. */
static void deform_reply(cbd_request *rq, cbd_reply *rp, cbd_engine *eng,
                         const cbd_binding_row *b, cbd_wentry *went, const deform_input *in,
                         const cb_mesh *mesh, int out_npy, cb_format ofmt, cb_dtype dt)
{
    size_t N = (size_t)b->npoints, nframes = in->nframes;
    cb_mesh outm;
    cb_error err;
    double *out = NULL;
    void *obuf = NULL;
    size_t olen = 0;
    memset(&err, 0, sizeof err);
    /* An f64 .npy answer is the header followed by the deformed points
     * themselves: deform straight into the reply buffer (the npy header
     * length is a multiple of 64, so the doubles stay aligned). */
    size_t shape[3] = {nframes, N, 3}, count = nframes * N * 3, hlen = 0;
    char hdr[256], *npybuf = NULL;
    double *dst;
    if (out_npy && cb_npy_header(dt, in->ndim == 3 ? shape : shape + 1, in->ndim == 3 ? 3 : 2,
                                 hdr, sizeof hdr, &hlen) != CB_OK)
        goto oom;
    if (out_npy && dt == CB_DTYPE_F64) {
        npybuf = malloc(hlen + count * sizeof(double));
        dst = npybuf ? (double *)(void *)(npybuf + hlen) : NULL;
    } else {
        out = malloc(count * sizeof(double));
        dst = out;
    }
    if (!dst) {
        cbd_reply_problem(rp, rq, 507, "no-memory", "cannot allocate %zu x %zu x 3 doubles",
                          nframes, N);
        goto cleanup;
    }
    if (cbd_engine_deform(eng, cbd_wentry_weights(went), cbd_wentry_cage(went), in->frames,
                          nframes, dst, &err) != CB_OK) {
        free(npybuf);
        cbd_reply_problem(rp, rq, 500, "deform-failed", "%s", err.message);
        goto cleanup;
    }
    if (out_npy) {
        if (!npybuf) { /* f32: converted */
            npybuf = malloc(hlen + count * 4);
            if (!npybuf) goto oom;
            for (size_t i = 0; i < count; i++) {
                float f = (float)out[i];
                memcpy(npybuf + hlen + 4 * i, &f, 4);
            }
        }
        memcpy(npybuf, hdr, hlen);
        cbd_reply_body(rp, 200, "application/x-npy", npybuf,
                       hlen + count * (dt == CB_DTYPE_F32 ? 4 : 8));
    } else {
        /* The uploaded mesh with the deformed positions: its faces as
         * uploaded and their attributes; only the positions change (and a
         * glTF's NORMAL, recomputed in its buffer). */
        cb_write_options wo = {CB_WRITE_FACES};
        if (ofmt == CB_FMT_GLTF || ofmt == CB_FMT_GLB) wo.flags |= CB_WRITE_NORMALS;
        outm = *mesh;
        outm.verts = out;
        if (cb_mesh_write_memory_opt(ofmt, &outm, &wo, &obuf, &olen, &err) != CB_OK) {
            cbd_reply_problem(rp, rq, 500, "write-failed", "%s", err.message);
            goto cleanup;
        }
        cbd_reply_body(rp, 200, format_ctype(ofmt), obuf, olen);
        obuf = NULL;
    }
    goto cleanup;
oom:
    cbd_reply_problem(rp, rq, 507, "no-memory", "out of memory");
cleanup:
    free(obuf);
    free(out);
}

/* The mesh a deformed mesh copies its faces and attributes from:
 * ?mesh=ID, else the binding's own. 0, or -1 with the problem in rp. */
static int deform_mesh_id(cbd_request *rq, cbd_reply *rp, cbd_store *store,
                          const cbd_binding_row *b, const char **id)
{
    const char *q = cbd_query(rq, "mesh");
    *id = q ? q : b->mesh;
    if (!q) return 0;
    int have = valid_id(q) ? visible(rq, "mesh", q) : 0;
    if (have == 1) have = cbd_store_object_get(store, "meshes", q, NULL, NULL);
    if (have != 1) {
        cbd_reply_problem(rp, rq, have < 0 ? 500 : 422, "unknown-reference",
                          "mesh=%s: no mesh with this id (upload it with POST /v1/meshes)", q);
        return -1;
    }
    return 0;
}

/* Loads mesh id (with its faces and attributes when with_faces) into
 * *mesh. Another mesh than the binding's must have the binding's points
 * exactly (same count, same positions bit for bit): the weights belong to
 * those points. Nothing is loaded for a .npy answer from the binding's own
 * mesh. 0, or -1 with the problem in rp. */
static int deform_source_mesh(cbd_request *rq, cbd_reply *rp, cbd_store *store,
                              const cbd_binding_row *b, const char *id, int with_faces,
                              size_t max_vertices, cb_mesh *mesh)
{
    cb_error err;
    memset(&err, 0, sizeof err);
    memset(mesh, 0, sizeof *mesh);
    if (!with_faces && strcmp(id, b->mesh) == 0) return 0;
    unsigned skip = with_faces ? 0u : cbd_read_skip(0);
    if (cbd_load_mesh_opt(store, id, 0, max_vertices, skip, mesh, NULL, &err) != CB_OK) {
        cbd_reply_problem(rp, rq, 500, "store-failed", "cannot load mesh %s: %s", id,
                          err.message);
        return -1;
    }
    size_t N = (size_t)b->npoints;
    if (mesh->nverts != N) {
        cbd_reply_problem(rp, rq, 422, "mesh-mismatch",
                          "mesh=%s has %zu vertices; binding %s was made for %zu (of mesh %s)",
                          id, mesh->nverts, b->id, N, b->mesh);
        goto fail;
    }
    if (strcmp(id, b->mesh) != 0) {
        cb_mesh own;
        if (cbd_load_mesh(store, b->mesh, 0, 0, &own, &err) != CB_OK || own.nverts != N) {
            cb_mesh_free(&own);
            cbd_reply_problem(rp, rq, 500, "store-failed", "cannot load the binding's mesh %s",
                              b->mesh);
            goto fail;
        }
        size_t i = 0;
        while (i < N && memcmp(own.verts + 3 * i, mesh->verts + 3 * i, 3 * sizeof(double)) == 0)
            i++;
        if (i < N) {
            const double *a = mesh->verts + 3 * i, *o = own.verts + 3 * i;
            cbd_reply_problem(rp, rq, 422, "mesh-mismatch",
                              "mesh=%s: vertex %zu (0-based) is at (%.17g, %.17g, %.17g), in "
                              "the binding's mesh %s at (%.17g, %.17g, %.17g); the weights "
                              "belong to the positions they were computed for",
                              id, i, a[0], a[1], a[2], b->mesh, o[0], o[1], o[2]);
            cb_mesh_free(&own);
            goto fail;
        }
        cb_mesh_free(&own);
    }
    return 0;
fail:
    cb_mesh_free(mesh);
    return -1;
}

static void h_deform(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    cbd_store *store = cbd_server_store(rq->srv);
    const cbd_config *cfg = cbd_server_config(rq->srv);
    cbd_binding_row b;
    cbd_wentry *went = NULL;
    void *data = NULL;
    size_t size = 0;
    json_t *meta = NULL;
    deform_input in;
    cb_mesh mesh;
    memset(&in, 0, sizeof in);
    memset(&mesh, 0, sizeof mesh);
    if (get_binding(rq, rp, &b)) goto cleanup;
    /* Checked before any work, like GET .../weights: an unknown dtype is
     * the client's mistake, not a request for f64. */
    const char *dq = cbd_query(rq, "dtype");
    if (dq && strcmp(dq, "f32") != 0 && strcmp(dq, "f64") != 0) {
        cbd_reply_problem(rp, rq, 400, "bad-parameter", "dtype=%s: expected f32 or f64", dq);
        goto cleanup;
    }
    meta = json_loads(b.meta, 0, NULL);
    cb_method method = cb_method_from_name(json_string_value(json_object_get(meta, "method")));
    size_t C = (size_t)b.nphi, N = (size_t)b.npoints;
    if (cbd_map_file(rq->body_path, &data, &size)) {
        cbd_reply_problem(rp, rq, 500, "store-failed", "cannot read the request body");
        goto cleanup;
    }
    if (read_deformed_cages(rq, rp, data, size, C, cfg->max_cage_vertices, &in)) goto cleanup;
    int out_npy;
    cb_format ofmt;
    const char *mesh_id;
    if (deform_mesh_id(rq, rp, store, &b, &mesh_id) ||
        deform_output_format(rq, rp, store, mesh_id, &in, &out_npy, &ofmt) ||
        deform_source_mesh(rq, rp, store, &b, mesh_id, !out_npy, cfg->max_vertices, &mesh))
        goto cleanup;
    size_t nframes = in.nframes;
    if (N * nframes > cfg->max_deform || (nframes && N * nframes / nframes != N)) {
        cbd_reply_problem(rp, rq, 413, "deform-too-large",
                          "%zu points x %zu frames exceeds the "
                          "synchronous limit of %zu (--max-deform); send fewer frames per "
                          "request",
                          N, nframes, cfg->max_deform);
        goto cleanup;
    }
    wload_ctx wl = {store, &b, method};
    int hit = 0;
    touch_binding(rq, b.id);
    went = cbd_wcache_acquire(cbd_server_wcache(rq->srv), b.id, b.weights, wload, &wl, &hit);
    if (!went) {
        cbd_reply_problem(rp, rq, 500, "store-failed",
                          "cannot load the binding's cage or weights");
        goto cleanup;
    }
    cbd_reply_header(rp, "X-Weights-Cache", "%s", hit ? "hit" : "miss");
    deform_reply(rq, rp, eng, &b, went, &in, &mesh, out_npy, ofmt,
                 dq && strcmp(dq, "f32") == 0 ? CB_DTYPE_F32 : CB_DTYPE_F64);
cleanup:
    cb_mesh_free(&mesh);
    json_decref(meta);
    free(in.frames);
    cbd_wcache_release(cbd_server_wcache(rq->srv), went);
    cbd_unmap_file(data, size);
    cbd_binding_row_free(&b);
}

/* ----------------------------------------------------------------- routes */

/* method, pattern, handler, body limit, flags, query parameters read. */
static const cbd_route routes[] = {
    {"GET", "/livez", h_livez, 0, CBD_ROUTE_PUBLIC, NULL},
    {"GET", "/readyz", h_readyz, 0, CBD_ROUTE_PUBLIC, NULL},
    {"GET", "/metrics", h_metrics, 0, CBD_ROUTE_ADMIN, NULL},
    {"GET", "/v1/usage", h_usage, 0, 0, NULL},
    {"GET", "/v1/openapi.yaml", h_openapi, 0, 0, NULL},
    {"GET", "/v1/devices", h_devices, 0, 0, NULL},
    {"GET", "/ui", cbd_h_ui_redirect, 0, CBD_ROUTE_PUBLIC, "binding,compare,job,test"},
    {"GET", "/ui/", cbd_h_ui_index, 0, CBD_ROUTE_PUBLIC, "binding,compare,job,test"},
    {"GET", "/ui/{file}", cbd_h_ui_file, 0, CBD_ROUTE_PUBLIC, NULL},
    {"GET", "/v1/meshes", h_list_meshes, 0, 0, "limit,after"},
    {"POST", "/v1/meshes", h_post_mesh, SIZE_MAX, CBD_ROUTE_OFFLOAD, "format"},
    {"GET", "/v1/meshes/{id}", h_get_mesh, 0, 0, "download"},
    {"HEAD", "/v1/meshes/{id}", h_get_mesh, 0, 0, "download"},
    {"DELETE", "/v1/meshes/{id}", h_delete_mesh, 0, 0, NULL},
    {"GET", "/v1/meshes/{id}/geometry", h_get_mesh_geometry, 0, CBD_ROUTE_OFFLOAD, NULL},
    {"GET", "/v1/cages", h_list_cages, 0, 0, "limit,after"},
    {"POST", "/v1/cages", h_post_cage, SIZE_MAX, CBD_ROUTE_OFFLOAD, "format"},
    {"GET", "/v1/cages/{id}", h_get_cage, 0, 0, "download"},
    {"HEAD", "/v1/cages/{id}", h_get_cage, 0, 0, "download"},
    {"DELETE", "/v1/cages/{id}", h_delete_cage, 0, 0, NULL},
    {"GET", "/v1/cages/{id}/geometry", h_get_cage_geometry, 0, CBD_ROUTE_OFFLOAD, NULL},
    {"GET", "/v1/bindings", h_list_bindings, 0, 0, "limit,after,mesh,cage,method"},
    {"POST", "/v1/bindings", h_post_binding, BINDING_BODY_LIMIT, CBD_ROUTE_JSON, NULL},
    {"GET", "/v1/bindings/{id}", h_get_binding, 0, 0, NULL},
    {"DELETE", "/v1/bindings/{id}", h_delete_binding, 0, 0, NULL},
    {"GET", "/v1/bindings/{id}/sidecar", h_get_sidecar, 0, 0, "dtype"},
    {"GET", "/v1/bindings/{id}/weights", h_get_weights, 0, 0, "dtype,part"},
    {"HEAD", "/v1/bindings/{id}/weights", h_get_weights, 0, 0, "dtype,part"},
    {"POST", "/v1/bindings/{id}/deform", h_deform, SIZE_MAX,
     CBD_ROUTE_OFFLOAD | CBD_ROUTE_HEAVY, "dtype,format,mesh"},
    {"GET", "/v1/jobs", h_list_jobs, 0, 0, "limit,after"},
    {"GET", "/v1/jobs/{id}", h_get_job, 0, 0, NULL},
    {"DELETE", "/v1/jobs/{id}", h_delete_job, 0, 0, NULL},
    {"POST", "/v1/jobs/{id}:cancel", h_cancel_job, 0, 0, NULL},
    {"POST", "/v1/warps", cbd_h_warp, SIZE_MAX, CBD_ROUTE_OFFLOAD | CBD_ROUTE_JSON, NULL},
};

const cbd_route *cbd_routes(size_t *n)
{
    *n = sizeof routes / sizeof routes[0];
    return routes;
}
