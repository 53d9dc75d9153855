/* Remote mode: the same commands against a cagebindd server (libcurl).
 *
 *   bind MESH CAGE ...        uploads what the server lacks (HEAD by content
 *                             id first), submits, polls the job with a
 *                             progress bar, downloads the weights
 *   deform --binding ID DEFORMED_CAGE -o OUT
 *   check CAGE, jobs, cancel ID, devices */
#include "cli.h"

#include <curl/curl.h>
#include <jansson.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <time.h>
#include <unistd.h>

typedef struct buf {
    char *data;
    size_t len, cap;
} buf;

typedef struct resp {
    long status;
    buf body;
    char location[1024];
    FILE *sink; /* when set, the body goes to this file */
} resp;

static size_t on_body(char *p, size_t sz, size_t n, void *user)
{
    resp *r = user;
    size_t len = sz * n;
    if (r->sink) return fwrite(p, 1, len, r->sink);
    if (r->body.len + len + 1 > r->body.cap) {
        size_t cap = r->body.cap ? r->body.cap : 4096;
        while (cap < r->body.len + len + 1) cap *= 2;
        char *nd = realloc(r->body.data, cap);
        if (!nd) return 0;
        r->body.data = nd;
        r->body.cap = cap;
    }
    memcpy(r->body.data + r->body.len, p, len);
    r->body.len += len;
    r->body.data[r->body.len] = '\0';
    return len;
}

static size_t on_header(char *p, size_t sz, size_t n, void *user)
{
    resp *r = user;
    size_t len = sz * n;
    if (len > 9 && strncasecmp(p, "Location:", 9) == 0) {
        const char *v = p + 9;
        while (*v == ' ') v++;
        size_t l = len - (size_t)(v - p);
        while (l && (v[l - 1] == '\r' || v[l - 1] == '\n')) l--;
        if (l >= sizeof r->location) l = sizeof r->location - 1;
        memcpy(r->location, v, l);
        r->location[l] = '\0';
    }
    return len;
}

/* One request. body/bodylen or upload_path (streamed from a file) may be set.
 * Returns 0 when the transfer completed (any HTTP status), else prints why. */
static int request(const char *server, const char *method, const char *path,
                   const char *content_type, const char *body, size_t bodylen,
                   const char *upload_path, resp *r)
{
    char url[2048];
    snprintf(url, sizeof url, "%s%s", server, path);
    CURL *c = curl_easy_init();
    if (!c) return -1;
    struct curl_slist *h = NULL;
    FILE *up = NULL;
    char ct[256];
    if (content_type) {
        snprintf(ct, sizeof ct, "Content-Type: %s", content_type);
        h = curl_slist_append(h, ct);
    }
    h = curl_slist_append(h, "Expect:");
    curl_easy_setopt(c, CURLOPT_URL, url);
    curl_easy_setopt(c, CURLOPT_HTTPHEADER, h);
    curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, on_body);
    curl_easy_setopt(c, CURLOPT_WRITEDATA, r);
    curl_easy_setopt(c, CURLOPT_HEADERFUNCTION, on_header);
    curl_easy_setopt(c, CURLOPT_HEADERDATA, r);
    curl_easy_setopt(c, CURLOPT_CONNECTTIMEOUT, 10L);
    const char *cacert = getenv("CAGEBIND_CACERT"); /* --cacert (main.c) */
    if (cacert && cacert[0]) curl_easy_setopt(c, CURLOPT_CAINFO, cacert);
    const char *token = getenv("CAGEBIND_TOKEN");
    char auth[512];
    if (token && token[0]) {
        snprintf(auth, sizeof auth, "Authorization: Bearer %s", token);
        h = curl_slist_append(h, auth);
        curl_easy_setopt(c, CURLOPT_HTTPHEADER, h);
    }
    if (upload_path) {
        up = fopen(upload_path, "rb");
        if (!up) {
            fprintf(stderr, "cagebind: cannot open %s\n", upload_path);
            curl_slist_free_all(h);
            curl_easy_cleanup(c);
            return -1;
        }
        fseek(up, 0, SEEK_END);
        long sz = ftell(up);
        fseek(up, 0, SEEK_SET);
        curl_easy_setopt(c, CURLOPT_POST, 1L);
        curl_easy_setopt(c, CURLOPT_READDATA, up);
        curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE_LARGE, (curl_off_t)(sz < 0 ? 0 : sz));
    } else if (body) {
        curl_easy_setopt(c, CURLOPT_POSTFIELDS, body);
        curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE_LARGE, (curl_off_t)bodylen);
    }
    /* Downloads in any coding libcurl decodes (the daemon answers weights
     * in zstd, an order of magnitude faster than gzip and smaller than the
     * raw .npy); the bytes handed to on_body are always the decoded ones. */
    if (strcmp(method, "GET") == 0) curl_easy_setopt(c, CURLOPT_ACCEPT_ENCODING, "");
    if (strcmp(method, "HEAD") == 0)
        curl_easy_setopt(c, CURLOPT_NOBODY, 1L);
    else if (strcmp(method, "GET") != 0 && strcmp(method, "POST") != 0)
        curl_easy_setopt(c, CURLOPT_CUSTOMREQUEST, method);
    CURLcode cc = curl_easy_perform(c);
    if (cc == CURLE_OK)
        curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &r->status);
    else
        fprintf(stderr, "cagebind: %s %s: %s\n", method, url, curl_easy_strerror(cc));
    if (up) fclose(up);
    curl_slist_free_all(h);
    curl_easy_cleanup(c);
    return cc == CURLE_OK ? 0 : -1;
}

static void resp_free(resp *r)
{
    free(r->body.data);
    memset(r, 0, sizeof *r);
}

/* Prints a problem+json (or any) error body; returns the exit code. */
static int http_error(const char *what, resp *r)
{
    json_t *j = r->body.data ? json_loads(r->body.data, 0, NULL) : NULL;
    const char *title = j ? json_string_value(json_object_get(j, "title")) : NULL;
    const char *detail = j ? json_string_value(json_object_get(j, "detail")) : NULL;
    fprintf(stderr, "cagebind: %s: HTTP %ld%s%s%s%s\n", what, r->status, title ? " " : "",
            title ? title : "", detail ? ": " : "",
            detail ? detail : (j ? "" : (r->body.data ? r->body.data : "")));
    json_decref(j);
    return r->status >= 400 && r->status < 500 ? 2 : 1;
}

static const char *content_type_for(const char *path)
{
    switch (cb_format_from_path(path)) {
    case CB_FMT_OBJ: return "model/obj";
    case CB_FMT_OFF: return "model/off";
    case CB_FMT_PLY: return "model/ply";
    case CB_FMT_STL: return "model/stl";
    case CB_FMT_GLTF: return "model/gltf+json";
    case CB_FMT_GLB: return "model/gltf-binary";
    default: return "application/octet-stream";
    }
}

/* Uploads path to /v1/<kind> unless the server already has its content id.
 * On success writes the id into id (72 bytes) and returns 0. */
static int upload(const char *server, const char *kind, const char *path, char id[72],
                  json_t **summary)
{
    cb_error err = {0};
    cb_result rr = cb_sha256_file(path, id, &err);
    if (rr) return cli_report_error(&err, rr);
    char p[256];
    resp r = {0};
    snprintf(p, sizeof p, "/v1/%s/%s", kind, id);
    if (!summary && request(server, "HEAD", p, NULL, NULL, 0, NULL, &r) == 0 &&
        r.status == 200) {
        resp_free(&r);
        return 0;
    }
    resp_free(&r);
    snprintf(p, sizeof p, "/v1/%s", kind);
    if (request(server, "POST", p, content_type_for(path), NULL, 0, path, &r)) return 1;
    if (r.status != 200 && r.status != 201) {
        char what[1100];
        snprintf(what, sizeof what, "upload of %s", path);
        int rc = http_error(what, &r);
        if (summary && r.body.data) *summary = json_loads(r.body.data, 0, NULL);
        resp_free(&r);
        return rc;
    }
    json_t *j = json_loads(r.body.data ? r.body.data : "", 0, NULL);
    const char *sid = j ? json_string_value(json_object_get(j, "id")) : NULL;
    if (sid && strlen(sid) < 72) snprintf(id, 72, "%s", sid);
    if (summary)
        *summary = j;
    else
        json_decref(j);
    resp_free(&r);
    return 0;
}

static int get_json(const char *server, const char *path, json_t **out, resp *keep)
{
    resp r = {0};
    if (request(server, "GET", path, NULL, NULL, 0, NULL, &r)) return 1;
    if (r.status != 200) {
        int rc = http_error(path, &r);
        resp_free(&r);
        return rc;
    }
    *out = json_loads(r.body.data ? r.body.data : "", 0, NULL);
    if (keep)
        *keep = r;
    else
        resp_free(&r);
    if (!*out) {
        fprintf(stderr, "cagebind: %s: the server sent invalid JSON\n", path);
        return 1;
    }
    return 0;
}

static int download(const char *server, const char *path, const char *out)
{
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s.part", out);
    FILE *f = fopen(tmp, "wb");
    if (!f) {
        fprintf(stderr, "cagebind: cannot write %s\n", tmp);
        return 2;
    }
    resp r = {0};
    r.sink = f;
    int t = request(server, "GET", path, NULL, NULL, 0, NULL, &r);
    int bad = fclose(f) != 0;
    if (t || r.status != 200 || bad) {
        r.sink = NULL;
        int rc = t ? 1 : bad ? 1 : http_error(path, &r);
        unlink(tmp);
        resp_free(&r);
        return rc;
    }
    resp_free(&r);
    if (rename(tmp, out) != 0) {
        fprintf(stderr, "cagebind: cannot rename %s to %s\n", tmp, out);
        unlink(tmp);
        return 1;
    }
    return 0;
}

static void sleep_ms(long ms)
{
    struct timespec ts = {ms / 1000, (ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

/* Fetches the binding's sidecar for weights of dtype, adds the server's
 * URL and writes it next to out. */
static int write_sidecar(const char *server, const char *binding, const char *dtype,
                         const char *out)
{
    char path[512], side[4096];
    json_t *sc = NULL;
    snprintf(path, sizeof path, "/v1/bindings/%s/sidecar?dtype=%s", binding, dtype);
    int rc = get_json(server, path, &sc, NULL);
    if (rc) {
        unlink(out); /* no weights without their sidecar, as in local mode */
        return rc;
    }
    char *text = NULL;
    if (json_object_set_new(sc, "server", json_string(server)) == 0)
        text = json_dumps(sc, JSON_COMPACT | JSON_REAL_PRECISION(17));
    json_decref(sc);
    if (!text) {
        fprintf(stderr, "cagebind: out of memory\n");
        unlink(out);
        return 1;
    }
    cb_error err = {0};
    cb_sidecar_path(out, side, sizeof side);
    cb_result r = cb_sidecar_write_json(side, text, &err);
    free(text);
    if (r) {
        unlink(out);
        return cli_report_error(&err, r);
    }
    return 0;
}

static int remote_bind(const char *server, int argc, char **argv)
{
    const char *method = "mvc", *out = NULL, *dtype = "f32", *engine = NULL, *prec = "fp32",
               *device = NULL;
    int json = 0, quiet = 0;
    cli_method_flags mf;
    cli_method_flags_init(&mf);
    cli_opt opts[8 + CLI_MAX_FLAGS + 1] = {
        {"--method", "-m", 1, &method, NULL},  {"--output", "-o", 1, &out, NULL},
        {"--dtype", NULL, 1, &dtype, NULL},    {"--engine", NULL, 1, &engine, NULL},
        {"--precision", NULL, 1, &prec, NULL}, {"--device", NULL, 1, &device, NULL},
        {"--json", NULL, 0, NULL, &json},      {"--quiet", "-q", 0, NULL, &quiet},
    };
    cli_method_flags_opts(&mf, opts + 8);
    cli_args a;
    int rc = cli_parse(argc, argv, opts, &a);
    if (rc) return rc;
    if (a.npos != 2) return cli_usage_error("bind needs MESH and CAGE");
    if (strcmp(dtype, "f32") != 0 && strcmp(dtype, "f64") != 0)
        return cli_usage_error("--dtype must be f32 or f64, not '%s'", dtype);
    if (engine || device)
        return cli_usage_error("--engine and --device are chosen by the server in remote mode");
    cb_method meth = cb_method_from_name(method);
    if (meth == CB_METHOD_NONE)
        return cli_usage_error("unknown method '%s' (use mvc, green, harmonic, imvc or qmvc)",
                               method);
    /* The given parameters only: the server fills in the defaults. */
    cb_method_params mp;
    if ((rc = cli_method_params(meth, &mf, &mp))) return rc;
    double thr;
    if (cb_method_param_get(&mp, "sparse", &thr) == 1)
        return cli_usage_error("--sparse is not available in remote mode");
    char *ptext = cb_method_params_json(&mp, CB_PARAMS_GIVEN);
    json_t *params = ptext ? json_loads(ptext, 0, NULL) : NULL;
    free(ptext);
    if (!params) return 1;
    char mesh_id[72], cage_id[72];
    if ((rc = upload(server, "meshes", a.pos[0], mesh_id, NULL)) ||
        (rc = upload(server, "cages", a.pos[1], cage_id, NULL))) {
        json_decref(params);
        return rc;
    }
    json_t *req = json_pack("{s:s,s:s,s:s,s:s,s:o}", "mesh", mesh_id, "cage", cage_id, "method",
                            method, "precision", prec, "params", params);
    char *body = req ? json_dumps(req, JSON_COMPACT) : NULL;
    json_decref(req);
    if (!body) return 1;
    resp r = {0};
    int t = request(server, "POST", "/v1/bindings", "application/json", body, strlen(body),
                    NULL, &r);
    free(body);
    if (t) return 1;
    if (r.status != 200 && r.status != 201 && r.status != 202 && r.status != 303) {
        rc = http_error("bind", &r);
        resp_free(&r);
        return rc;
    }
    json_t *job = json_loads(r.body.data ? r.body.data : "", 0, NULL);
    char job_path[1024] = "";
    const char *jid = job ? json_string_value(json_object_get(job, "id")) : NULL;
    if (r.location[0] && strstr(r.location, "/v1/jobs/"))
        snprintf(job_path, sizeof job_path, "%s", strstr(r.location, "/v1/jobs/"));
    else if (jid)
        snprintf(job_path, sizeof job_path, "/v1/jobs/%s", jid);
    char binding[128] = "";
    if (r.status == 303) {
        /* The binding exists already: {"binding": ID, "job": ...} and
         * Location: /v1/bindings/ID; there is no job to wait for. */
        const char *bid = job ? json_string_value(json_object_get(job, "binding")) : NULL;
        const char *loc = strstr(r.location, "/v1/bindings/");
        if (!bid && loc) bid = loc + strlen("/v1/bindings/");
        if (bid) snprintf(binding, sizeof binding, "%s", bid);
    }
    resp_free(&r);
    while (!binding[0]) {
        const char *state = job ? json_string_value(json_object_get(job, "state")) : NULL;
        const char *bid = job ? json_string_value(json_object_get(job, "binding")) : NULL;
        if (!state && job && json_object_get(job, "quality"))
            state = "succeeded"; /* a binding */
        if (!state) {
            fprintf(stderr, "cagebind: unexpected answer from the server\n");
            json_decref(job);
            return 1;
        }
        json_t *pr = json_object_get(job, "progress");
        if (pr)
            cli_progress(NULL, json_string_value(json_object_get(pr, "stage")),
                         (size_t)json_integer_value(json_object_get(pr, "done")),
                         (size_t)json_integer_value(json_object_get(pr, "total")));
        if (strcmp(state, "succeeded") == 0) {
            if (!bid) bid = json_string_value(json_object_get(job, "id"));
            if (bid) snprintf(binding, sizeof binding, "%s", bid);
            break;
        }
        if (strcmp(state, "failed") == 0 || strcmp(state, "canceled") == 0) {
            cli_progress_end();
            json_t *e = json_object_get(job, "error");
            const char *d = e ? json_string_value(json_object_get(e, "detail")) : NULL;
            fprintf(stderr, "cagebind: bind %s%s%s\n", state, d ? ": " : "", d ? d : "");
            json_decref(job);
            return 2;
        }
        if (!job_path[0]) {
            fprintf(stderr, "cagebind: the server gave no job to follow\n");
            json_decref(job);
            return 1;
        }
        json_decref(job);
        job = NULL;
        sleep_ms(200);
        if ((rc = get_json(server, job_path, &job, NULL))) return rc;
    }
    cli_progress_end();
    json_decref(job);
    char path[512];
    json_t *meta = NULL;
    snprintf(path, sizeof path, "/v1/bindings/%s", binding);
    if ((rc = get_json(server, path, &meta, NULL))) return rc;
    if (out) {
        snprintf(path, sizeof path, "/v1/bindings/%s/weights?dtype=%s", binding, dtype);
        if ((rc = download(server, path, out))) {
            json_decref(meta);
            return rc;
        }
        /* The sidecar lets a local `cagebind deform` use the downloaded file:
         * the server's, the same document a local bind writes, plus the
         * server it came from. */
        if ((rc = write_sidecar(server, binding, dtype, out))) {
            json_decref(meta);
            return rc;
        }
    }
    if (json) {
        rc = cli_print_json(json_dumps(meta, JSON_INDENT(2)));
    } else if (!quiet) {
        printf("bound %s to %s with %s: binding %s\n", a.pos[0], a.pos[1], method, binding);
        json_t *q = json_object_get(meta, "quality");
        if (q) {
            char *qs = json_dumps(q, JSON_INDENT(2));
            if (qs) printf("quality %s\n", qs);
            free(qs);
        }
        if (out) printf("weights %s\n", out);
    }
    json_decref(meta);
    return rc;
}

static char *slurp(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    char *d = malloc(65537);
    size_t n = d ? fread(d, 1, 65536, f) : 0;
    fclose(f);
    if (d) d[n] = '\0';
    return d;
}

static int remote_deform(const char *server, int argc, char **argv)
{
    const char *binding = NULL, *out = NULL;
    int quiet = 0;
    cli_opt opts[] = {
        {"--binding", "-b", 1, &binding, NULL},
        {"--output", "-o", 1, &out, NULL},
        {"--quiet", "-q", 0, NULL, &quiet},
        {NULL, NULL, 0, NULL, NULL},
    };
    cli_args a;
    int rc = cli_parse(argc, argv, opts, &a);
    if (rc) return rc;
    if (!binding || a.npos != 1 || !out)
        return cli_usage_error("remote deform needs --binding ID DEFORMED_CAGE -o OUT");
    const char *fmt = strrchr(out, '.');
    fmt = fmt ? fmt + 1 : "obj";
    char path[512];
    snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=%s", binding, fmt);
    const char *ct = cb_format_from_path(a.pos[0]) != CB_FMT_AUTO ? content_type_for(a.pos[0])
                                                                  : "application/x-npy";
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s.part", out);
    FILE *f = fopen(tmp, "wb");
    if (!f) {
        fprintf(stderr, "cagebind: cannot write %s\n", tmp);
        return 2;
    }
    resp r = {0};
    r.sink = f;
    int t = request(server, "POST", path, ct, NULL, 0, a.pos[0], &r);
    fclose(f);
    if (t || r.status != 200) {
        r.sink = NULL;
        /* The error body went to the file: read it back for the message. */
        if (!t) r.body.data = slurp(tmp);
        rc = t ? 1 : http_error("deform", &r);
        unlink(tmp);
        resp_free(&r);
        return rc;
    }
    resp_free(&r);
    if (rename(tmp, out) != 0) {
        unlink(tmp);
        return 1;
    }
    if (!quiet) printf("deformed with binding %s -> %s\n", binding, out);
    return 0;
}

static int simple_get(const char *server, const char *path)
{
    json_t *j = NULL;
    int rc = get_json(server, path, &j, NULL);
    if (rc) return rc;
    rc = cli_print_json(json_dumps(j, JSON_INDENT(2)));
    json_decref(j);
    return rc;
}

int cli_remote(const char *server, const char *cmd, int argc, char **argv)
{
    curl_global_init(CURL_GLOBAL_DEFAULT);
    char base[1024];
    snprintf(base, sizeof base, "%s", server);
    size_t n = strlen(base);
    while (n && base[n - 1] == '/') base[--n] = '\0';
    int rc;
    if (strcmp(cmd, "bind") == 0)
        rc = remote_bind(base, argc, argv);
    else if (strcmp(cmd, "deform") == 0)
        rc = remote_deform(base, argc, argv);
    else if (strcmp(cmd, "jobs") == 0)
        rc = simple_get(base, "/v1/jobs");
    else if (strcmp(cmd, "devices") == 0)
        rc = simple_get(base, "/v1/devices");
    else if (strcmp(cmd, "cancel") == 0) {
        if (argc != 1)
            rc = cli_usage_error("cancel needs a job id");
        else {
            char path[512];
            snprintf(path, sizeof path, "/v1/jobs/%s:cancel", argv[0]);
            resp r = {0};
            rc = request(base, "POST", path, NULL, "", 0, NULL, &r) ? 1 : 0; /* empty body */
            if (!rc && r.status >= 300)
                rc = http_error("cancel", &r);
            else if (!rc)
                printf(r.status == 202 ? "cancel requested for %s (running; it stops at its "
                                         "next step)\n"
                                       : "canceled %s\n",
                       argv[0]);
            resp_free(&r);
        }
    } else if (strcmp(cmd, "check") == 0) {
        if (argc != 1)
            rc = cli_usage_error("check needs exactly one CAGE file");
        else {
            char id[72];
            json_t *s = NULL;
            rc = upload(base, "cages", argv[0], id, &s);
            if (s) {
                json_t *rep = json_object_get(s, "report");
                char *t = json_dumps(rep ? rep : s, JSON_INDENT(2));
                if (t) puts(t);
                free(t);
                json_decref(s);
            }
        }
    } else
        rc = cli_usage_error("command '%s' is not available in remote mode", cmd);
    curl_global_cleanup();
    return rc;
}
