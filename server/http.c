/* libmicrohttpd plumbing. Routing is table-driven (api.c: method, pattern,
 * handler, body limit, flags, query parameters). Request state is allocated on the first
 * callback, bodies are streamed chunk by chunk into a temp file while being
 * hashed (decoded first when sent with Content-Encoding zstd or gzip: the
 * hash, and so an upload's id, is that of the decoded bytes), the answer is
 * queued on the last call and everything is released
 * in the completion callback. Handlers flagged CBD_ROUTE_OFFLOAD (parsing
 * uploads, deforming) run on the request pool: the connection is suspended
 * and resumed when the handler is done, so no computation ever happens on a
 * libmicrohttpd thread. */
#include "cbd.h"

#include <arpa/inet.h>
#include <errno.h>
#include <jansson.h>
#include <limits.h>
#include <microhttpd.h>
#include <netinet/in.h>
#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/random.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>
#include <zstd.h>

/* One open connection, for its request deadline (--request-timeout):
 * libmicrohttpd's own timeout is idle-based, so a client trickling a byte
 * now and then would hold a connection for ever. Registered when the
 * connection opens (MHD_OPTION_NOTIFY_CONNECTION), armed while a request is
 * coming in, disarmed from its last byte to the end of its answer, and cut
 * (shutdown of its socket, which the daemon then closes) by the sweeper. */
typedef struct conn_track {
    struct conn_track *prev, *next;
    int fd;
    double deadline; /* cbd_mono() time; 0 while a request is being answered */
    int cut;
    char client[64];
} conn_track;

struct cbd_server {
    cbd_config cfg;
    cbd_store *store;
    cbd_jobs *jobs;
    cbd_pool *pool;        /* deforms (--request-workers) */
    cbd_pool *upload_pool; /* uploads and geometry (--upload-workers) */
    char *tls_cert_pem, *tls_key_pem;
    pthread_mutex_t conn_mu; /* guards conns and their deadlines */
    pthread_cond_t sweep_cv;
    conn_track *conns;
    size_t nconns;
    int sweep_stop, sweeper_started;
    pthread_t sweeper;
    atomic_ullong request_timeouts;
    cbd_wcache *wcache;
    cbd_collector *collector;
    struct MHD_Daemon *mhd;
    int port;
    char *openapi;
    pthread_mutex_t pool_mu; /* guards pool against stop */
    int stopping;
    atomic_ullong next_rid;
    unsigned long long rid_prefix; /* random per start: ids never repeat */
    size_t nroutes;
    cbd_metrics *metrics;
    /* The token file's tenants (NULL: no authentication), replaced whole
     * on reload; readers copy what they need under the lock. */
    pthread_rwlock_t tokens_mu;
    cbd_tokens *tokens;
};

typedef struct conn_state {
    cbd_server *srv;
    struct MHD_Connection *conn;
    const cbd_route *route;
    size_t route_index;
    cbd_request rq;
    cbd_reply rp;
    double t0;
    int fd;
    EVP_MD_CTX *md;
    size_t limit;
    int has_body;
    int too_large;
    int write_failed;
    /* Content-Encoding of the body, decoded on arrival into dbuf. */
    int coding; /* CODING_* */
    ZSTD_DCtx *zd;
    z_stream *zs;
    unsigned char *dbuf;
    unsigned long long raw_size; /* bytes received, before decoding */
    size_t zstd_left;            /* 0 when the zstd input ends at a frame end */
    int gz_end;                  /* the last gzip member is complete */
    int bad_stream;
    char bad_msg[160];
    int phase; /* 0 collecting, 1 offloaded, 2 reply ready, 3 queued */
    conn_track *track;
} conn_state;

cbd_store *cbd_server_store(cbd_server *s)
{
    return s->store;
}
cbd_jobs *cbd_server_jobs(cbd_server *s)
{
    return s->jobs;
}
cbd_wcache *cbd_server_wcache(cbd_server *s)
{
    return s->wcache;
}
cbd_metrics *cbd_server_metrics(cbd_server *s)
{
    return s->metrics;
}
void cbd_server_engine(cbd_server *s, cbd_engine_status *out)
{
    char cache[1100];
    /* The directory the job workers give their engines (jobs.c). */
    snprintf(cache, sizeof cache, "%s/cl-cache", cbd_store_dir(s->store));
    if (!cbd_engine_status_of(cache, out)) {
        memset(out, 0, sizeof *out);
        snprintf(out->engine, sizeof out->engine, "cpu");
    }
}
const cbd_config *cbd_server_config(cbd_server *s)
{
    return &s->cfg;
}
void cbd_server_transport(cbd_server *s, cbd_transport_info *out)
{
    memset(out, 0, sizeof *out);
    cbd_pool_load(s->pool, &out->deform_queued, &out->deform_running);
    cbd_pool_load(s->upload_pool, &out->upload_queued, &out->upload_running);
    out->request_timeouts = atomic_load(&s->request_timeouts);
    pthread_mutex_lock(&s->conn_mu);
    out->connections = s->nconns;
    pthread_mutex_unlock(&s->conn_mu);
    out->tls = s->tls_cert_pem != NULL;
}
int cbd_server_port(const cbd_server *s)
{
    return s->port;
}

const char *cbd_server_auth_mode(cbd_server *s)
{
    return s->cfg.tokens[0] ? "tokens" : s->cfg.insecure_no_auth ? "insecure" : "loopback";
}

cbd_tokens *cbd_server_tokens(cbd_server *s)
{
    pthread_rwlock_rdlock(&s->tokens_mu);
    cbd_tokens *t = cbd_tokens_dup(s->tokens);
    pthread_rwlock_unlock(&s->tokens_mu);
    return t;
}

int cbd_server_reload_tokens(cbd_server *s, char *msg, size_t cap)
{
    if (!s->cfg.tokens[0]) {
        snprintf(msg, cap, "no --tokens file to read");
        return -1;
    }
    cbd_tokens *t;
    if (cbd_tokens_load(s->cfg.tokens, &t, msg, cap)) return -1;
    pthread_rwlock_wrlock(&s->tokens_mu);
    cbd_tokens *old = s->tokens;
    s->tokens = t;
    pthread_rwlock_unlock(&s->tokens_mu);
    cbd_tokens_free(old);
    cbd_log(CBD_LOG_INFO, "msg=\"tokens loaded\" file=%s tenants=%zu", s->cfg.tokens,
            cbd_tokens_count(t));
    return 0;
}

/* Who the request acts for, from its Authorization header (RFC 6750
 * 2.1). 0 when it may go on; -1 with a 401 or 403 in st->rp. */
static int authenticate(conn_state *st)
{
    cbd_server *srv = st->srv;
    cbd_tenant_admin(&st->rq.tenant);
    if (!srv->cfg.tokens[0]) return 0; /* loopback or --insecure-no-auth: all admin */
    const cbd_route *r = st->route;
    if (r->flags & CBD_ROUTE_PUBLIC) return 0;
    const char *h = MHD_lookup_connection_value(st->conn, MHD_HEADER_KIND,
                                                MHD_HTTP_HEADER_AUTHORIZATION);
    const char *tok = NULL;
    if (h && strncasecmp(h, "Bearer ", 7) == 0) {
        tok = h + 7;
        while (*tok == ' ') tok++;
    }
    cbd_tenant t;
    int ok = 0;
    if (tok && *tok) {
        pthread_rwlock_rdlock(&srv->tokens_mu);
        ok = cbd_tokens_lookup(srv->tokens, tok, &t);
        pthread_rwlock_unlock(&srv->tokens_mu);
    }
    if (!ok) {
        memset(&st->rq.tenant, 0, sizeof st->rq.tenant);
        snprintf(st->rq.tenant.name, sizeof st->rq.tenant.name, "-");
        cbd_reply_problem(&st->rp, &st->rq, 401, "unauthorized",
                          tok && *tok ? "the bearer token is not valid (unknown or revoked)"
                          : h         ? "the Authorization header is not 'Bearer TOKEN'"
                              : "this server needs a token: send Authorization: Bearer TOKEN");
        if (tok && *tok)
            cbd_reply_header(&st->rp, "WWW-Authenticate",
                             "Bearer realm=\"cagebind\", error=\"invalid_token\"");
        else
            cbd_reply_header(&st->rp, "WWW-Authenticate", "Bearer realm=\"cagebind\"");
        return -1;
    }
    st->rq.tenant = t;
    if ((r->flags & CBD_ROUTE_ADMIN) && !t.admin) {
        cbd_reply_problem(&st->rp, &st->rq, 403, "forbidden",
                          "%s %s needs an admin token; tenant '%s' is a user", st->rq.method,
                          r->pattern, t.name);
        return -1;
    }
    return 0;
}

int cbd_server_ready(cbd_server *s)
{
    return s->jobs && cbd_jobs_ready(s->jobs);
}

enum { CODING_NONE = 0, CODING_ZSTD, CODING_GZIP };
static const char *const coding_names[] = {"identity", "zstd", "gzip"};
#define DECODE_CHUNK 65536

/* ---------------------------------------------------------------- replies */

void cbd_reply_header(cbd_reply *rp, const char *name, const char *fmt, ...)
{
    if (rp->nhdr >= CBD_MAX_HDR) return;
    snprintf(rp->hname[rp->nhdr], sizeof rp->hname[0], "%s", name);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(rp->hvalue[rp->nhdr], sizeof rp->hvalue[0], fmt, ap);
    va_end(ap);
    rp->nhdr++;
}

void cbd_reply_body(cbd_reply *rp, int status, const char *ctype, char *body, size_t len)
{
    free(rp->body);
    rp->status = status;
    snprintf(rp->ctype, sizeof rp->ctype, "%s", ctype ? ctype : "");
    rp->body = body;
    rp->len = len;
}

/* Length of the valid UTF-8 sequence at p (1..4), or 0 when it is not one
 * (stray continuation, overlong form, surrogate, above U+10FFFF, cut off). */
static size_t utf8_seq(const unsigned char *p)
{
    unsigned char c = p[0];
    if (c < 0x80) return 1;
    size_t n = c >= 0xC2 && c <= 0xDF   ? 2
               : c >= 0xE0 && c <= 0xEF ? 3
               : c >= 0xF0 && c <= 0xF4 ? 4
                                        : 0;
    if (n == 0) return 0;
    unsigned char lo = 0x80, hi = 0xBF;
    if (c == 0xE0) lo = 0xA0;
    if (c == 0xED) hi = 0x9F;
    if (c == 0xF0) lo = 0x90;
    if (c == 0xF4) hi = 0x8F;
    if (p[1] < lo || p[1] > hi) return 0;
    for (size_t i = 2; i < n; i++)
        if (p[i] < 0x80 || p[i] > 0xBF) return 0;
    return n;
}

/* A copy of s with every byte that is not part of valid UTF-8 replaced by
 * '?': paths and query values are client bytes (%FF decodes to 0xFF), a
 * detail may be cut inside a character, and jansson refuses invalid UTF-8,
 * which would leave the problem without a body. */
static char *utf8_copy(const char *s)
{
    char *out = strdup(s ? s : "");
    if (!out) return NULL;
    unsigned char *p = (unsigned char *)out;
    while (*p) {
        size_t n = utf8_seq(p);
        if (n == 0) {
            *p++ = '?';
            continue;
        }
        p += n;
    }
    return out;
}

char *cbd_problem_text(int status, const char *slug, const char *detail, const char *instance)
{
    char type[128];
    char *s = NULL, *d = utf8_copy(detail), *in = utf8_copy(instance);
    json_t *o = NULL;
    if (!d || !in) goto cleanup;
    snprintf(type, sizeof type, "urn:cagebind:problem:%s", slug);
    const char *title = MHD_get_reason_phrase_for((unsigned)status);
    o = json_pack("{s:s, s:s, s:i, s:s, s:s}", "type", type, "title",
                  title && *title ? title : "Error", "status", status, "detail", d, "instance",
                  in);
    s = o ? json_dumps(o, JSON_COMPACT) : NULL;
cleanup:
    json_decref(o);
    free(d);
    free(in);
    return s;
}

void cbd_reply_problem(cbd_reply *rp, const cbd_request *rq, int status, const char *slug,
                       const char *fmt, ...)
{
    char detail[1500];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(detail, sizeof detail, fmt, ap);
    va_end(ap);
    char *t = cbd_problem_text(status, slug, detail, rq ? rq->path : "");
    json_t *o = t ? json_loads(t, 0, NULL) : NULL;
    free(t);
    if (o && rq) json_object_set_new(o, "request_id", json_string(rq->id));
    char *body = o ? json_dumps(o, JSON_COMPACT) : NULL;
    json_decref(o);
    cbd_reply_body(rp, status, "application/problem+json", body, body ? strlen(body) : 0);
}

const char *cbd_query(const cbd_request *rq, const char *key)
{
    for (int i = 0; i < rq->nquery; i++)
        if (strcmp(rq->query[i].key, key) == 0)
            return rq->query[i].value ? rq->query[i].value : "";
    return NULL;
}

int cbd_etag_matches(const cbd_request *rq, const char *etag)
{
    const char *h = rq->if_none_match;
    if (!h) return 0;
    size_t el = strlen(etag);
    /* A list of entity tags, quoted or not, possibly weak (W/). */
    while (*h) {
        while (*h == ' ' || *h == ',' || *h == '\t') h++;
        if (*h == '*') return 1;
        if (h[0] == 'W' && h[1] == '/') h += 2;
        int quoted = *h == '"';
        if (quoted) h++;
        const char *end = h;
        while (*end && *end != (quoted ? '"' : ',')) end++;
        if ((size_t)(end - h) == el && strncmp(h, etag, el) == 0) return 1;
        h = *end ? end + 1 : end;
    }
    return 0;
}

static const char *const wdays[] = {"Sun", "Mon", "Tue", "Wed", "Thu", "Fri", "Sat"};
static const char *const months[] = {"Jan", "Feb", "Mar", "Apr", "May", "Jun",
                                     "Jul", "Aug", "Sep", "Oct", "Nov", "Dec"};

static void http_date(time_t t, char out[32])
{
    struct tm tm;
    gmtime_r(&t, &tm);
    snprintf(out, 32, "%s, %02d %s %04d %02d:%02d:%02d GMT", wdays[tm.tm_wday % 7], tm.tm_mday,
             months[tm.tm_mon % 12], tm.tm_year + 1900, tm.tm_hour, tm.tm_min, tm.tm_sec);
}

/* An IMF-fixdate ("Sun, 06 Nov 1994 08:49:37 GMT"); -1 when it is not one
 * (the obsolete RFC 850 and asctime forms are not read: a client that sends
 * them gets full answers, never a wrong 304). */
static time_t parse_http_date(const char *s)
{
    char wd[4], mon[4], gmt[4];
    int d, y, hh, mm, ss;
    if (!s ||
        sscanf(s, " %3[A-Za-z], %2d %3[A-Za-z] %4d %2d:%2d:%2d %3s", wd, &d, mon, &y, &hh, &mm,
               &ss, gmt) != 8 ||
        strcmp(gmt, "GMT") != 0)
        return -1;
    struct tm tm;
    memset(&tm, 0, sizeof tm);
    tm.tm_mon = -1;
    for (int i = 0; i < 12; i++)
        if (strcmp(mon, months[i]) == 0) tm.tm_mon = i;
    if (tm.tm_mon < 0 || d < 1 || d > 31 || hh > 23 || mm > 59 || ss > 60 || y < 1970)
        return -1;
    tm.tm_mday = d;
    tm.tm_year = y - 1900;
    tm.tm_hour = hh;
    tm.tm_min = mm;
    tm.tm_sec = ss;
    return timegm(&tm);
}

void cbd_reply_last_modified(cbd_reply *rp, time_t mtime)
{
    char d[32];
    http_date(mtime, d);
    cbd_reply_header(rp, MHD_HTTP_HEADER_LAST_MODIFIED, "%s", d);
}

int cbd_not_modified_since(const cbd_request *rq, time_t mtime)
{
    if (rq->if_none_match || (strcmp(rq->method, "GET") && strcmp(rq->method, "HEAD")))
        return 0;
    time_t ims = parse_http_date(rq->if_modified_since);
    return ims >= 0 && mtime <= ims;
}

/* The q-value of coding in an Accept-Encoding list: -1 when the list does
 * not name it (nor "*"). */
static double coding_q(const char *ae, const char *coding)
{
    double star = -1;
    size_t cl = strlen(coding);
    for (const char *p = ae; *p;) {
        while (*p == ' ' || *p == '\t' || *p == ',') p++;
        const char *tok = p;
        while (*p && *p != ',' && *p != ';' && *p != ' ' && *p != '\t') p++;
        size_t tl = (size_t)(p - tok);
        double q = 1;
        while (*p && *p != ',') { /* parameters: only q matters */
            while (*p == ' ' || *p == '\t' || *p == ';') p++;
            if ((p[0] == 'q' || p[0] == 'Q') && p[1] == '=') q = strtod(p + 2, NULL);
            while (*p && *p != ',' && *p != ';') p++;
        }
        if (tl == 0) continue;
        if (tl == cl && strncasecmp(tok, coding, cl) == 0) return q;
        if (strcmp(coding, "gzip") == 0 && tl == 6 && strncasecmp(tok, "x-gzip", 6) == 0)
            return q;
        if (tl == 1 && *tok == '*') star = q;
    }
    return star;
}

const char *cbd_pick_encoding(const char *accept_encoding)
{
    if (!accept_encoding) return NULL;
    double qz = coding_q(accept_encoding, "zstd"), qg = coding_q(accept_encoding, "gzip");
    if (qz <= 0 && qg <= 0) return NULL;
    return qz >= qg ? "zstd" : "gzip";
}

/* A decimal byte position; -1 when there is none or it overflows. */
static long long range_pos(const char **p)
{
    if (**p < '0' || **p > '9') return -1;
    unsigned long long v = 0;
    while (**p >= '0' && **p <= '9') {
        if (v > (ULLONG_MAX - 9) / 10) return -1;
        v = v * 10 + (unsigned long long)(**p - '0');
        (*p)++;
    }
    return v > (unsigned long long)LLONG_MAX ? -1 : (long long)v;
}

int cbd_byte_range(const cbd_request *rq, uint64_t size, const char *etag, time_t mtime,
                   uint64_t *first, uint64_t *last)
{
    const char *p = rq->range;
    if (!p || strcmp(rq->method, "GET") != 0) return 0;
    if (rq->if_range) {
        /* A strong entity tag or the exact Last-Modified date (RFC 9110 13.1.5). */
        const char *ir = rq->if_range;
        size_t el = strlen(etag);
        if (ir[0] == '"') {
            if (strncmp(ir + 1, etag, el) != 0 || ir[1 + el] != '"' || ir[2 + el]) return 0;
        } else if (parse_http_date(ir) != mtime) {
            return 0;
        }
    }
    while (*p == ' ') p++;
    if (strncasecmp(p, "bytes=", 6) != 0) return 0;
    p += 6;
    while (*p == ' ') p++;
    long long a = -1, b = -1;
    if (*p == '-') {
        p++;
        long long n = range_pos(&p);
        if (n < 0) return 0;
        while (*p == ' ') p++;
        if (*p) return 0; /* several ranges, or junk: ignored */
        if (n == 0 || size == 0) return -1;
        *first = (uint64_t)n >= size ? 0 : size - (uint64_t)n;
        *last = size - 1;
        return 1;
    }
    a = range_pos(&p);
    if (a < 0 || *p++ != '-') return 0;
    if (*p >= '0' && *p <= '9') {
        b = range_pos(&p);
        if (b < 0 || b < a) return 0;
    }
    while (*p == ' ') p++;
    if (*p) return 0;
    if ((uint64_t)a >= size) return -1;
    *first = (uint64_t)a;
    *last = b < 0 || (uint64_t)b >= size ? size - 1 : (uint64_t)b;
    return 1;
}

/* ---------------------------------------------------------------- routing */

/* Matches "/v1/meshes/{id}" against a path; captures point into path_copy
 * with their lengths. A capture ends at '/' or, when the pattern goes on
 * with a literal right after the '}' ("/v1/jobs/{id}:cancel"), at the first
 * occurrence of that literal's first character. */
static int route_match(const char *pattern, char *path, char **caps, size_t *lens, int *ncaps)
{
    *ncaps = 0;
    const char *p = pattern;
    char *q = path;
    while (*p && *q) {
        if (*p == '{') {
            const char *pe = strchr(p, '}');
            if (!pe) return 0;
            const char stops[3] = {'/', pe[1], 0};
            size_t len = strcspn(q, stops);
            if (len == 0 || *ncaps >= 4) return 0;
            caps[*ncaps] = q;
            lens[(*ncaps)++] = len;
            p = pe + 1;
            q += len;
            continue;
        }
        if (*p != *q) return 0;
        p++;
        q++;
    }
    return *p == 0 && *q == 0;
}

/* Characters of a pattern outside its captures. */
static size_t pattern_literals(const char *p)
{
    size_t n = 0;
    for (; *p; p++) {
        if (*p == '{') {
            const char *e = strchr(p, '}');
            if (!e) break;
            p = e;
            continue;
        }
        n++;
    }
    return n;
}

/* Finds the route of (method, path). Returns the index, or -1 with *allow
 * listing the methods of the path (405) or empty (404). When several
 * patterns match ("/v1/jobs/{id}" and "/v1/jobs/{id}:cancel" both match
 * "/v1/jobs/J:cancel"), the one with the most literal characters is the
 * path's resource, and only its routes count. */
static long find_route(const char *method, const char *path, char *allow, size_t cap,
                       char **params, int *nparams, char *scratch, size_t scap)
{
    size_t n;
    const cbd_route *routes = cbd_routes(&n);
    allow[0] = 0;
    size_t best = 0;
    int any = 0;
    for (size_t i = 0; i < n; i++) {
        char *caps[4];
        size_t lens[4];
        int nc;
        snprintf(scratch, scap, "%s", path);
        if (!route_match(routes[i].pattern, scratch, caps, lens, &nc)) continue;
        size_t lit = pattern_literals(routes[i].pattern);
        if (!any || lit > best) best = lit;
        any = 1;
    }
    for (size_t i = 0; any && i < n; i++) {
        char *caps[4];
        size_t lens[4];
        int nc;
        snprintf(scratch, scap, "%s", path);
        if (pattern_literals(routes[i].pattern) != best ||
            !route_match(routes[i].pattern, scratch, caps, lens, &nc))
            continue;
        if (strcmp(routes[i].method, method) == 0) {
            for (int k = 0; k < nc; k++) params[k] = strndup(caps[k], lens[k]);
            *nparams = nc;
            return (long)i;
        }
        if (!strstr(allow, routes[i].method)) {
            size_t l = strlen(allow);
            snprintf(allow + l, cap - l, "%s%s", l ? ", " : "", routes[i].method);
        }
    }
    return -1;
}

/* ------------------------------------------------------------ connections */

static enum MHD_Result copy_arg(void *cls, enum MHD_ValueKind kind, const char *key,
                                const char *value)
{
    cbd_request *rq = cls;
    (void)kind;
    if (rq->nquery >= CBD_MAX_KV) return MHD_NO;
    rq->query[rq->nquery].key = strdup(key);
    rq->query[rq->nquery].value = value ? strdup(value) : NULL;
    rq->nquery++;
    return MHD_YES;
}

/* The peer's address as text: "?" when libmicrohttpd has none. */
static void client_address(struct MHD_Connection *c, char *out, size_t cap)
{
    const union MHD_ConnectionInfo *ci = MHD_get_connection_info(
        c, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
    const struct sockaddr *sa = ci ? ci->client_addr : NULL;
    snprintf(out, cap, "?");
    if (sa && sa->sa_family == AF_INET)
        inet_ntop(AF_INET, &((const struct sockaddr_in *)(const void *)sa)->sin_addr, out,
                  (socklen_t)cap);
    else if (sa && sa->sa_family == AF_INET6)
        inet_ntop(AF_INET6, &((const struct sockaddr_in6 *)(const void *)sa)->sin6_addr, out,
                  (socklen_t)cap);
}

/* ------------------------------------------------------ request deadlines */

static void track_arm(cbd_server *srv, conn_track *t, int on)
{
    if (!t) return;
    pthread_mutex_lock(&srv->conn_mu);
    t->deadline = on ? cbd_mono() + srv->cfg.request_timeout : 0;
    pthread_mutex_unlock(&srv->conn_mu);
}

/* 1 when the request of t is past its deadline (counted once). */
static int track_expired(cbd_server *srv, conn_track *t)
{
    if (!t) return 0;
    pthread_mutex_lock(&srv->conn_mu);
    int late = t->deadline > 0 && cbd_mono() > t->deadline;
    int first = late && !t->cut;
    if (late) t->cut = 1;
    pthread_mutex_unlock(&srv->conn_mu);
    if (first) atomic_fetch_add(&srv->request_timeouts, 1);
    return late;
}

static void on_connection(void *cls, struct MHD_Connection *conn, void **socket_context,
                          enum MHD_ConnectionNotificationCode code)
{
    cbd_server *srv = cls;
    if (code == MHD_CONNECTION_NOTIFY_STARTED) {
        conn_track *t = calloc(1, sizeof *t);
        const union MHD_ConnectionInfo *ci = MHD_get_connection_info(
            conn, MHD_CONNECTION_INFO_CONNECTION_FD);
        *socket_context = t;
        if (!t) return; /* no deadline for this one; the idle timeout still holds */
        t->fd = ci ? ci->connect_fd : -1;
        client_address(conn, t->client, sizeof t->client);
        pthread_mutex_lock(&srv->conn_mu);
        t->deadline = cbd_mono() + srv->cfg.request_timeout;
        t->next = srv->conns;
        if (srv->conns) srv->conns->prev = t;
        srv->conns = t;
        srv->nconns++;
        pthread_mutex_unlock(&srv->conn_mu);
        return;
    }
    /* Closed: notified before libmicrohttpd closes the socket, so the
     * sweeper, which holds the lock while it shuts one down, never touches
     * a descriptor that was closed and reused. */
    conn_track *t = *socket_context;
    if (!t) return;
    pthread_mutex_lock(&srv->conn_mu);
    if (t->prev) t->prev->next = t->next;
    if (t->next) t->next->prev = t->prev;
    if (srv->conns == t) srv->conns = t->next;
    srv->nconns--;
    pthread_mutex_unlock(&srv->conn_mu);
    free(t);
    *socket_context = NULL;
}

/* Cuts the connections whose request is late: in its header (no request
 * callback has run yet) or trickling its body between two chunks. */
static void *sweeper_main(void *arg)
{
    cbd_server *srv = arg;
    double period = srv->cfg.request_timeout < 4 ? 0.25 : 1.0;
    pthread_mutex_lock(&srv->conn_mu);
    while (!srv->sweep_stop) {
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        long ns = ts.tv_nsec + (long)(period * 1e9);
        ts.tv_sec += ns / 1000000000L;
        ts.tv_nsec = ns % 1000000000L;
        pthread_cond_timedwait(&srv->sweep_cv, &srv->conn_mu, &ts);
        double now = cbd_mono();
        for (conn_track *t = srv->conns; t && !srv->sweep_stop; t = t->next) {
            if (t->cut || t->deadline <= 0 || now <= t->deadline || t->fd < 0) continue;
            t->cut = 1;
            shutdown(t->fd, SHUT_RDWR);
            atomic_fetch_add(&srv->request_timeouts, 1);
            cbd_log(CBD_LOG_WARN,
                    "msg=\"request not received in time; connection closed\" client=%s "
                    "request_timeout_s=%d",
                    t->client, srv->cfg.request_timeout);
        }
    }
    pthread_mutex_unlock(&srv->conn_mu);
    return NULL;
}

static char *header_dup(struct MHD_Connection *c, const char *name)
{
    const char *v = MHD_lookup_connection_value(c, MHD_HEADER_KIND, name);
    return v ? strdup(v) : NULL;
}

static void state_free(conn_state *st)
{
    if (!st) return;
    if (st->fd >= 0) close(st->fd);
    if (st->rq.body_path[0]) unlink(st->rq.body_path);
    EVP_MD_CTX_free(st->md);
    ZSTD_freeDCtx(st->zd);
    if (st->zs) inflateEnd(st->zs);
    free(st->zs);
    free(st->dbuf);
    free(st->rq.path);
    for (int i = 0; i < st->rq.nparams; i++) free(st->rq.params[i]);
    for (int i = 0; i < st->rq.nquery; i++) {
        free(st->rq.query[i].key);
        free(st->rq.query[i].value);
    }
    free(st->rq.content_type);
    free(st->rq.if_none_match);
    free(st->rq.accept_encoding);
    free(st->rq.range);
    free(st->rq.if_range);
    free(st->rq.if_modified_since);
    free(st->rp.body);
    if (st->rp.stream) MHD_destroy_response(st->rp.stream);
    free(st);
}

static enum MHD_Result queue_reply(conn_state *st)
{
    cbd_reply *rp = &st->rp;
    struct MHD_Response *resp = rp->stream;
    rp->stream = NULL;
    if (!resp) {
        resp = MHD_create_response_from_buffer(rp->len, rp->body ? rp->body : (void *)"",
                                               rp->body ? MHD_RESPMEM_MUST_FREE
                                                        : MHD_RESPMEM_PERSISTENT);
        if (resp) rp->body = NULL;
    }
    if (!resp) return MHD_NO;
    if (rp->ctype[0]) MHD_add_response_header(resp, MHD_HTTP_HEADER_CONTENT_TYPE, rp->ctype);
    MHD_add_response_header(resp, "X-Request-Id", st->rq.id);
    for (int i = 0; i < rp->nhdr; i++)
        MHD_add_response_header(resp, rp->hname[i], rp->hvalue[i]);
    enum MHD_Result r = MHD_queue_response(st->conn, (unsigned)rp->status, resp);
    MHD_destroy_response(resp);
    st->phase = 3;
    return r;
}

static void run_offloaded(void *arg, cbd_engine *eng)
{
    conn_state *st = arg;
    st->route->fn(&st->rq, &st->rp, eng);
    st->phase = 2;
    MHD_resume_connection(st->conn);
}

static void finish_body(conn_state *st)
{
    if (!st->has_body) return;
    unsigned char md[32];
    unsigned mdlen = 0;
    if (st->fd >= 0) {
        if (close(st->fd)) st->write_failed = 1;
        st->fd = -1;
    }
    if (st->md && EVP_DigestFinal_ex(st->md, md, &mdlen) == 1) {
        int n = snprintf(st->rq.body_id, sizeof st->rq.body_id, "sha256:");
        for (unsigned i = 0; i < mdlen; i++)
            n += snprintf(st->rq.body_id + n, sizeof st->rq.body_id - (size_t)n, "%02x", md[i]);
    }
}

/* Appends bytes of the (decoded) body to the temp file and the hash. */
static void store_bytes(conn_state *st, const void *data, size_t n)
{
    if ((unsigned long long)st->rq.body_size + n > st->limit) {
        st->too_large = 1;
        close(st->fd);
        st->fd = -1;
        return;
    }
    const char *p = data;
    size_t left = n;
    while (left) {
        ssize_t w = write(st->fd, p, left);
        if (w < 0 && errno == EINTR) continue;
        if (w <= 0) {
            st->write_failed = 1;
            if (w < 0) cbd_store_note_full(st->srv->store, errno);
            return;
        }
        p += w;
        left -= (size_t)w;
    }
    EVP_DigestUpdate(st->md, data, n);
    st->rq.body_size += (long long)n;
}

static void bad_stream(conn_state *st, const char *why)
{
    st->bad_stream = 1;
    snprintf(st->bad_msg, sizeof st->bad_msg, "%s", why);
}

/* Decodes one received chunk, DECODE_CHUNK bytes of output at a time, so
 * a small body that expands past the limit stops at the limit. */
static void decode_bytes(conn_state *st, const void *data, size_t n)
{
    if (st->coding == CODING_ZSTD) {
        ZSTD_inBuffer in = {data, n, 0};
        for (;;) {
            ZSTD_outBuffer out = {st->dbuf, DECODE_CHUNK, 0};
            size_t before = in.pos;
            size_t r = ZSTD_decompressStream(st->zd, &out, &in);
            if (ZSTD_isError(r)) {
                bad_stream(st, ZSTD_getErrorName(r));
                return;
            }
            /* A call without progress after a frame's end reports the
             * header of a next frame that may never come. */
            if (out.pos || in.pos != before) st->zstd_left = r;
            if (out.pos) store_bytes(st, st->dbuf, out.pos);
            if (st->too_large || st->write_failed) return;
            if (in.pos == in.size && (out.pos < out.size || r == 0)) return;
        }
    }
    z_stream *z = st->zs;
    z->next_in = (unsigned char *)(uintptr_t)data;
    z->avail_in = (uInt)n;
    for (;;) {
        if (st->gz_end) { /* another member follows (RFC 1952 2.2) */
            if (z->avail_in == 0) return;
            inflateReset(z);
            st->gz_end = 0;
        }
        z->next_out = st->dbuf;
        z->avail_out = DECODE_CHUNK;
        int r = inflate(z, Z_NO_FLUSH);
        size_t got = DECODE_CHUNK - z->avail_out;
        if (r != Z_OK && r != Z_STREAM_END && r != Z_BUF_ERROR) {
            bad_stream(st, z->msg ? z->msg : zError(r));
            return;
        }
        if (got) store_bytes(st, st->dbuf, got);
        if (st->too_large || st->write_failed) return;
        if (r == Z_STREAM_END) {
            st->gz_end = 1;
            continue;
        }
        if (z->avail_in == 0 && z->avail_out != 0) return;
        if (r == Z_BUF_ERROR && got == 0) return;
    }
}

/* The coding of a Content-Encoding value: CODING_*, or -1 for one this
 * server does not decode (a list of several included). */
static int parse_coding(const char *v)
{
    char t[32];
    if (!v) return CODING_NONE;
    while (*v == ' ' || *v == '\t') v++;
    size_t n = strcspn(v, " \t");
    if (n >= sizeof t || v[n + strspn(v + n, " \t")]) return -1;
    memcpy(t, v, n);
    t[n] = 0;
    if (n == 0 || strcasecmp(t, "identity") == 0) return CODING_NONE;
    if (strcasecmp(t, "zstd") == 0) return CODING_ZSTD;
    if (strcasecmp(t, "gzip") == 0 || strcasecmp(t, "x-gzip") == 0) return CODING_GZIP;
    return -1;
}

/* The decoder of st->coding; 0, or -1 when memory ran out. */
static int decoder_init(conn_state *st)
{
    st->dbuf = malloc(DECODE_CHUNK);
    if (!st->dbuf) return -1;
    if (st->coding == CODING_ZSTD) {
        /* A 16 MiB window covers every level up to 19; a frame asking for
         * more (--long, --ultra) would cost that much memory per request
         * and is refused as a bad stream. */
        st->zd = ZSTD_createDCtx();
        return st->zd && !ZSTD_isError(ZSTD_DCtx_setParameter(st->zd, ZSTD_d_windowLogMax, 24))
                   ? 0
                   : -1;
    }
    st->zs = calloc(1, sizeof *st->zs);
    if (!st->zs) return -1;
    if (inflateInit2(st->zs, 16 + MAX_WBITS) != Z_OK) { /* gzip wrapper only */
        free(st->zs);
        st->zs = NULL;
        return -1;
    }
    return 0;
}

/* The first query parameter the route does not read, or NULL. */
static const char *unknown_param(const cbd_route *r, const cbd_request *rq)
{
    for (int i = 0; i < rq->nquery; i++) {
        const char *k = rq->query[i].key;
        size_t kl = strlen(k);
        int ok = 0;
        for (const char *p = r->params; p && *p && !ok;) {
            size_t l = strcspn(p, ",");
            ok = l == kl && strncmp(p, k, l) == 0;
            p += l + (p[l] == ',');
        }
        if (!ok) return k;
    }
    return NULL;
}

/* 1 when the media type of a Content-Type value (parameters and case
 * aside) is type. */
static int media_type_is(const char *v, const char *type)
{
    while (*v == ' ' || *v == '\t') v++;
    size_t n = strcspn(v, ";");
    while (n && (v[n - 1] == ' ' || v[n - 1] == '\t')) n--;
    return n == strlen(type) && strncasecmp(v, type, n) == 0;
}

/* Cross-site request forgery: a page on any site can make a browser send
 * a POST with one of these types and no CORS preflight (the Fetch
 * standard's CORS-safelisted Content-Type values), so no state-changing
 * route accepts them. Other types (application/json, model/obj) cost a
 * preflight, which this server never answers. 0 when the request may go
 * on, else -1 with the 415 in st->rp. */
static int content_type_refused(conn_state *st, const char *method)
{
    static const char *const form_types[] = {"text/plain", "application/x-www-form-urlencoded",
                                             "multipart/form-data"};
    const char *ct = st->rq.content_type;
    const cbd_route *r = st->route;
    /* Routes without a body (DELETE, :cancel) name an object by an id the
     * forging page cannot read, and ignore any body: they take any type. */
    if (strcmp(method, "GET") == 0 || strcmp(method, "HEAD") == 0 || !r->body_limit) return 0;
    if (r->flags & CBD_ROUTE_JSON) {
        if (ct && media_type_is(ct, "application/json")) return 0;
        cbd_reply_problem(&st->rp, &st->rq, 415, "unsupported-media-type",
                          "%s %s takes Content-Type: application/json; the request has %s%s",
                          method, r->pattern, ct ? "Content-Type: " : "none", ct ? ct : "");
        cbd_reply_header(&st->rp, MHD_HTTP_HEADER_ACCEPT, "application/json");
        return -1;
    }
    for (size_t i = 0; ct && i < sizeof form_types / sizeof form_types[0]; i++)
        if (media_type_is(ct, form_types[i])) {
            int deform = strstr(r->pattern, "/deform") != NULL;
            cbd_reply_problem(
                &st->rp, &st->rq, 415, "unsupported-media-type",
                "Content-Type: %s is what an HTML form sends and is refused on %s %s "
                "(cross-site requests); %s",
                ct, method, r->pattern,
                deform ? "send the body's own type: application/x-npy, model/obj, "
                         "model/x-off, application/ply, model/stl or "
                         "application/octet-stream"
                       : "send the body's own type: model/obj, model/x-off, "
                         "application/ply, model/stl or application/octet-stream");
            return -1;
        }
    return 0;
}

/* Answers on the first call, before any body is read: at once when the
 * client waits for 100-continue, otherwise after reading and dropping the
 * body, so that the client sees the answer rather than a reset. */
static enum MHD_Result early_problem(conn_state *st)
{
    const char *expect = MHD_lookup_connection_value(st->conn, MHD_HEADER_KIND,
                                                     MHD_HTTP_HEADER_EXPECT);
    st->phase = 2;
    if (st->route && st->route->body_limit && expect && strcasecmp(expect, "100-continue") == 0)
        return queue_reply(st);
    return MHD_YES;
}

typedef struct framing {
    int ncl, differ, te;
    char first[32];
} framing;

static enum MHD_Result count_framing(void *cls, enum MHD_ValueKind kind, const char *key,
                                     const char *value)
{
    framing *f = cls;
    (void)kind;
    if (strcasecmp(key, MHD_HTTP_HEADER_TRANSFER_ENCODING) == 0) f->te = 1;
    if (strcasecmp(key, MHD_HTTP_HEADER_CONTENT_LENGTH) != 0) return MHD_YES;
    if (f->ncl++ == 0)
        snprintf(f->first, sizeof f->first, "%s", value ? value : "");
    else if (strcmp(f->first, value ? value : ""))
        f->differ = 1;
    return MHD_YES;
}

/* Where a body ends must be beyond doubt (RFC 9112 6.3): two different
 * Content-Length fields, or one with Transfer-Encoding, are what request
 * smuggling through a proxy that reads them otherwise is made of. 0 when
 * the framing is plain, else -1 with the 400 in st->rp. */
static int framing_refused(conn_state *st)
{
    framing f;
    memset(&f, 0, sizeof f);
    MHD_get_connection_values(st->conn, MHD_HEADER_KIND, count_framing, &f);
    if (!f.differ && !(f.te && f.ncl)) return 0;
    if (f.differ)
        cbd_reply_problem(&st->rp, &st->rq, 400, "bad-framing",
                          "the request has %d Content-Length fields with different values; "
                          "send one",
                          f.ncl);
    else
        cbd_reply_problem(&st->rp, &st->rq, 400, "bad-framing",
                          "the request has both Content-Length and Transfer-Encoding; send "
                          "one of them");
    /* The body's end is unknown: nothing more is read on this connection. */
    cbd_reply_header(&st->rp, MHD_HTTP_HEADER_CONNECTION, "close");
    return -1;
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *conn, const char *url,
                                  const char *method, const char *version,
                                  const char *upload_data, size_t *upload_size, void **con_cls)
{
    cbd_server *srv = cls;
    conn_state *st = *con_cls;
    (void)version;
    if (!st) {
        st = calloc(1, sizeof *st);
        if (!st) return MHD_NO;
        st->fd = -1;
        st->srv = srv;
        st->conn = conn;
        st->t0 = cbd_mono();
        st->rq.srv = srv;
        st->rq.rid = atomic_fetch_add(&srv->next_rid, 1) + 1;
        snprintf(st->rq.id, sizeof st->rq.id, "req-%016llx-%llu", srv->rid_prefix, st->rq.rid);
        client_address(conn, st->rq.client, sizeof st->rq.client);
        snprintf(st->rq.method, sizeof st->rq.method, "%s", method);
        st->rq.path = strdup(url);
        st->route_index = srv->nroutes; /* unmatched until found */
        const union MHD_ConnectionInfo *sc = MHD_get_connection_info(
            conn, MHD_CONNECTION_INFO_SOCKET_CONTEXT);
        st->track = sc ? sc->socket_context : NULL;
        *con_cls = st;
        if (!st->rq.path) return MHD_NO;
        MHD_get_connection_values(conn, MHD_GET_ARGUMENT_KIND, copy_arg, &st->rq);
        st->rq.content_type = header_dup(conn, MHD_HTTP_HEADER_CONTENT_TYPE);
        st->rq.if_none_match = header_dup(conn, MHD_HTTP_HEADER_IF_NONE_MATCH);
        st->rq.accept_encoding = header_dup(conn, MHD_HTTP_HEADER_ACCEPT_ENCODING);
        st->rq.range = header_dup(conn, MHD_HTTP_HEADER_RANGE);
        st->rq.if_range = header_dup(conn, MHD_HTTP_HEADER_IF_RANGE);
        st->rq.if_modified_since = header_dup(conn, MHD_HTTP_HEADER_IF_MODIFIED_SINCE);

        if (framing_refused(st)) {
            st->phase = 2;
            return queue_reply(st);
        }
        char allow[128], scratch[2048];
        if (strlen(url) >= sizeof scratch) {
            cbd_reply_problem(&st->rp, &st->rq, 414, "uri-too-long",
                              "the path has %zu bytes, at most %zu are accepted", strlen(url),
                              sizeof scratch - 1);
            st->phase = 2;
            return MHD_YES;
        }
        long ri = find_route(method, url, allow, sizeof allow, st->rq.params, &st->rq.nparams,
                             scratch, sizeof scratch);
        if (ri < 0) {
            if (allow[0]) {
                cbd_reply_problem(&st->rp, &st->rq, 405, "method-not-allowed",
                                  "%s is not allowed on %s; allowed: %s", method, url, allow);
                cbd_reply_header(&st->rp, MHD_HTTP_HEADER_ALLOW, "%s", allow);
            } else {
                cbd_reply_problem(&st->rp, &st->rq, 404, "not-found", "no route for %s %s",
                                  method, url);
            }
            st->phase = 2;
            return MHD_YES;
        }
        size_t nr;
        st->route = &cbd_routes(&nr)[ri];
        st->route_index = (size_t)ri;
        if (authenticate(st)) return early_problem(st);
        int nargs = MHD_get_connection_values(conn, MHD_GET_ARGUMENT_KIND, NULL, NULL);
        const char *unknown = unknown_param(st->route, &st->rq);
        if (nargs > CBD_MAX_KV || unknown) {
            char accepted[128] = "";
            for (const char *p = st->route->params; p && *p;) {
                size_t l = strcspn(p, ","), al = strlen(accepted);
                snprintf(accepted + al, sizeof accepted - al, "%s%.*s", al ? ", " : "", (int)l,
                         p);
                p += l + (p[l] == ',');
            }
            if (nargs > CBD_MAX_KV)
                cbd_reply_problem(&st->rp, &st->rq, 400, "unknown-parameter",
                                  "%d query parameters; at most %d are read", nargs,
                                  CBD_MAX_KV);
            else
                cbd_reply_problem(&st->rp, &st->rq, 400, "unknown-parameter",
                                  "unknown query parameter '%s': %s %s %s%s", unknown, method,
                                  st->route->pattern,
                                  accepted[0] ? "accepts only " : "takes no query parameters",
                                  accepted);
            return early_problem(st);
        }
        if (content_type_refused(st, method)) return early_problem(st);
        st->limit = st->route->body_limit == SIZE_MAX ? srv->cfg.max_body
                                                      : st->route->body_limit;
        if (st->route->body_limit) {
            const char *ce = MHD_lookup_connection_value(conn, MHD_HEADER_KIND,
                                                         MHD_HTTP_HEADER_CONTENT_ENCODING);
            st->coding = parse_coding(ce);
            if (st->coding < 0) {
                st->coding = CODING_NONE;
                cbd_reply_problem(&st->rp, &st->rq, 415, "unsupported-encoding",
                                  "Content-Encoding: %s is not decoded here; send the body "
                                  "as it is, or compressed with one of zstd, gzip",
                                  ce);
                cbd_reply_header(&st->rp, MHD_HTTP_HEADER_ACCEPT_ENCODING, "zstd, gzip");
                return early_problem(st);
            }
            st->has_body = 1;
            const char *cl = MHD_lookup_connection_value(conn, MHD_HEADER_KIND,
                                                         MHD_HTTP_HEADER_CONTENT_LENGTH);
            const char *expect = MHD_lookup_connection_value(conn, MHD_HEADER_KIND,
                                                             MHD_HTTP_HEADER_EXPECT);
            if (cl && strtoull(cl, NULL, 10) > st->limit) {
                st->too_large = 1;
                /* Refuse before the body is sent when the client waits for
                 * 100-continue; otherwise read and drop it so the client
                 * sees the answer rather than a reset. */
                if (expect && strcasecmp(expect, "100-continue") == 0) {
                    cbd_reply_problem(&st->rp, &st->rq, 413, "payload-too-large",
                                      "the body has %s bytes; this route accepts at most %zu "
                                      "(--max-body)",
                                      cl, st->limit);
                    st->phase = 2;
                    return queue_reply(st);
                }
                return MHD_YES;
            }
            st->fd = cbd_store_temp(srv->store, st->rq.body_path, sizeof st->rq.body_path);
            st->md = EVP_MD_CTX_new();
            if (st->fd < 0 || !st->md || EVP_DigestInit_ex(st->md, EVP_sha256(), NULL) != 1 ||
                (st->coding && decoder_init(st))) {
                cbd_log(CBD_LOG_ERROR, "msg=\"cannot create upload temp file\" error=\"%s\"",
                        strerror(errno));
                if (st->fd < 0) st->rq.body_path[0] = 0;
                st->write_failed = 1;
            }
        }
        return MHD_YES;
    }

    if (*upload_size) {
        size_t n = *upload_size;
        *upload_size = 0;
        /* A body trickling in past --request-timeout is cut here, at its
         * next chunk; a silent one by the sweeper. */
        if (track_expired(srv, st->track)) {
            cbd_log(CBD_LOG_WARN,
                    "msg=\"request body not received in time; connection closed\" req=%s "
                    "client=%s received=%llu request_timeout_s=%d",
                    st->rq.id, st->rq.client, st->raw_size + n, srv->cfg.request_timeout);
            return MHD_NO;
        }
        if (st->phase != 0 || !st->has_body || st->too_large || st->write_failed)
            return MHD_YES; /* dropped: an answer is already decided */
        st->raw_size += n;
        if (st->raw_size > st->limit) { /* e.g. zstd skippable frames: never stored */
            st->too_large = 1;
            return MHD_YES;
        }
        if (st->bad_stream) return MHD_YES;
        if (st->coding)
            decode_bytes(st, upload_data, n);
        else
            store_bytes(st, upload_data, n);
        return MHD_YES;
    }

    /* The last call: the body is complete. */
    if (st->phase == 3) return MHD_YES;
    track_arm(srv, st->track, 0); /* answering: no deadline until it is sent */
    if (st->phase == 2) return queue_reply(st);
    if (st->phase == 1) return MHD_YES; /* spurious call while suspended */
    finish_body(st);
    if (st->too_large) {
        cbd_reply_problem(&st->rp, &st->rq, 413, "payload-too-large",
                          "the %sbody exceeds %zu bytes, the limit of this route (--max-body)",
                          st->coding ? "decoded " : "", st->limit);
        return queue_reply(st);
    }
    if (!st->bad_stream && st->raw_size > 0 &&
        (st->coding == CODING_ZSTD ? st->zstd_left != 0
                                   : st->coding == CODING_GZIP && !st->gz_end))
        bad_stream(st, "the stream ends before its end marker (truncated)");
    if (st->bad_stream) {
        cbd_reply_problem(&st->rp, &st->rq, 400, "bad-encoding",
                          "the body is not valid %s (Content-Encoding: %s): %s, after %lld "
                          "decoded bytes",
                          coding_names[st->coding], coding_names[st->coding], st->bad_msg,
                          st->rq.body_size);
        return queue_reply(st);
    }
    if (st->write_failed) {
        cbd_reply_problem(&st->rp, &st->rq, 507, "store-failed",
                          "the upload could not be written to the data directory");
        return queue_reply(st);
    }
    if (st->route->flags & CBD_ROUTE_OFFLOAD) {
        st->phase = 1;
        MHD_suspend_connection(conn);
        pthread_mutex_lock(&srv->pool_mu);
        /* Deforms have their own pool: an upload never queues behind them. */
        cbd_pool *pool = st->route->flags & CBD_ROUTE_HEAVY ? srv->pool : srv->upload_pool;
        int rc = srv->stopping || !pool ? -1 : cbd_pool_submit(pool, run_offloaded, st);
        pthread_mutex_unlock(&srv->pool_mu);
        if (rc) {
            cbd_reply_problem(&st->rp, &st->rq, 503, "stopping", "the server is shutting down");
            st->phase = 2;
            MHD_resume_connection(conn);
        }
        return MHD_YES;
    }
    st->route->fn(&st->rq, &st->rp, NULL);
    return queue_reply(st);
}

static void on_completed(void *cls, struct MHD_Connection *conn, void **con_cls,
                         enum MHD_RequestTerminationCode toe)
{
    cbd_server *srv = cls;
    conn_state *st = *con_cls;
    (void)conn;
    if (!st) return;
    int status = st->phase == 3 ? st->rp.status : 0;
    cbd_metrics_request(srv->metrics, st->route_index, status, cbd_mono() - st->t0);
    track_arm(srv, st->track, 1); /* the next request on this connection */
    int level = status >= 500 || status == 0 ? CBD_LOG_WARN : CBD_LOG_INFO;
    if (cbd_log_enabled(level)) {
        /* Client bytes are quoted and escaped: a decoded %0A cannot forge
         * a line, a '"' cannot end the value. */
        char method[80], path[1200];
        cbd_log_escape(st->rq.method, method, sizeof method);
        cbd_log_escape(st->rq.path ? st->rq.path : "?", path, sizeof path);
        cbd_log(level,
                "req=%s client=%s method=\"%s\" path=\"%s\" status=%d ms=%.2f tenant=%s%s",
                st->rq.id, st->rq.client, method, path, status, (cbd_mono() - st->t0) * 1e3,
                st->rq.tenant.name[0] ? st->rq.tenant.name : "-",
                toe == MHD_REQUEST_TERMINATED_COMPLETED_OK ? "" : " aborted=1");
    }
    state_free(st);
    *con_cls = NULL;
}

/* ----------------------------------------------------------- start / stop */

static char *load_openapi(const cbd_config *cfg)
{
    char cands[5][1200];
    int n = 0;
    if (cfg->openapi[0]) {
        snprintf(cands[n++], sizeof cands[0], "%s", cfg->openapi);
    } else {
        const char *src = getenv("CB_SOURCE_DIR");
        if (src) snprintf(cands[n++], sizeof cands[0], "%s/docs/openapi.yaml", src);
        char exe[1024];
        ssize_t len = readlink("/proc/self/exe", exe, sizeof exe - 1);
        if (len > 0) {
            exe[len] = 0;
            char *slash = strrchr(exe, '/');
            if (slash) *slash = 0;
            /* PREFIX/bin/cagebindd as make install lays it out */
            snprintf(cands[n++], sizeof cands[0], "%s/../share/cagebind/openapi.yaml", exe);
            /* build/<cfg>/cagebindd or build/<cfg>/tests/test_api */
            snprintf(cands[n++], sizeof cands[0], "%s/../../docs/openapi.yaml", exe);
            snprintf(cands[n++], sizeof cands[0], "%s/../../../docs/openapi.yaml", exe);
        }
        snprintf(cands[n++], sizeof cands[0], "docs/openapi.yaml");
    }
    for (int i = 0; i < n; i++) {
        FILE *f = fopen(cands[i], "rb");
        if (!f) continue;
        char *buf = NULL;
        if (fseek(f, 0, SEEK_END) == 0) {
            long sz = ftell(f);
            if (sz >= 0 && fseek(f, 0, SEEK_SET) == 0 && (buf = malloc((size_t)sz + 1))) {
                if (fread(buf, 1, (size_t)sz, f) != (size_t)sz) {
                    free(buf);
                    buf = NULL;
                } else {
                    buf[sz] = 0;
                }
            }
        }
        fclose(f);
        if (buf) return buf;
    }
    cbd_log(CBD_LOG_WARN, "msg=\"openapi.yaml not found; /v1/openapi.yaml answers 404\" "
                          "hint=\"--openapi FILE\"");
    return NULL;
}

const char *cbd_server_openapi(cbd_server *s)
{
    return s->openapi;
}

/* Raises the soft limit of open files to the hard one: each connection
 * holds a descriptor, and the default soft limit (1024) is below
 * --max-connections. Returns the limit now in force (0 unknown). */
static unsigned long long raise_fd_limit(void)
{
    struct rlimit rl;
    if (getrlimit(RLIMIT_NOFILE, &rl)) return 0;
    if (rl.rlim_cur < rl.rlim_max) {
        rlim_t was = rl.rlim_cur;
        rl.rlim_cur = rl.rlim_max;
        if (setrlimit(RLIMIT_NOFILE, &rl)) rl.rlim_cur = was;
    }
    return rl.rlim_cur == RLIM_INFINITY ? ULLONG_MAX : (unsigned long long)rl.rlim_cur;
}

/* 127.0.0.0/8, ::1 and ::ffff:127.x.y.z: only this host can connect. 1
 * loopback, 0 not, -1 not an address (refused later, as such). */
static int loopback_address(const char *host)
{
    struct in_addr a4;
    struct in6_addr a6;
    if (inet_pton(AF_INET, host, &a4) == 1) return (ntohl(a4.s_addr) >> 24) == 127;
    if (inet_pton(AF_INET6, host, &a6) != 1) return -1;
    if (IN6_IS_ADDR_LOOPBACK(&a6)) return 1;
    return IN6_IS_ADDR_V4MAPPED(&a6) && a6.s6_addr[12] == 127;
}

/* A whole PEM file (NUL-terminated, malloc'ed) into *out; 0, or -1 with
 * the reason in msg. */
static int read_pem(const char *flag, const char *path, char **out, char *msg, size_t cap)
{
    *out = NULL;
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(msg, cap, "%s %s: %s", flag, path, strerror(errno));
        return -1;
    }
    size_t n = 0, sz = 0;
    char *buf = NULL;
    for (;;) {
        if (n + 4097 > sz) {
            if (sz >= (1u << 20)) { /* a certificate chain is kilobytes */
                snprintf(msg, cap, "%s %s: larger than 1 MiB, not a PEM file", flag, path);
                goto fail;
            }
            sz = sz ? 2 * sz : 8192;
            char *nb = realloc(buf, sz);
            if (!nb) {
                snprintf(msg, cap, "%s %s: out of memory", flag, path);
                goto fail;
            }
            buf = nb;
        }
        size_t k = fread(buf + n, 1, sz - n - 1, f);
        n += k;
        if (k == 0) break;
    }
    if (ferror(f)) {
        snprintf(msg, cap, "%s %s: %s", flag, path, strerror(errno));
        goto fail;
    }
    fclose(f);
    buf[n] = 0;
    *out = buf;
    return 0;
fail:
    fclose(f);
    free(buf);
    return -1;
}

/* Loads --tls-cert and --tls-key and checks them before libmicrohttpd
 * sees them, whose own failure says only that the daemon did not start:
 * a PEM certificate, a PEM private key, and the key of that certificate. */
static int load_tls(cbd_server *s, char *msg, size_t cap)
{
    const cbd_config *c = &s->cfg;
    if (!c->tls_cert[0] && !c->tls_key[0]) return 0;
    if (!c->tls_cert[0] || !c->tls_key[0]) {
        snprintf(msg, cap, "%s needs %s as well", c->tls_cert[0] ? "--tls-cert" : "--tls-key",
                 c->tls_cert[0] ? "--tls-key" : "--tls-cert");
        return -1;
    }
    if (MHD_is_feature_supported(MHD_FEATURE_TLS) != MHD_YES) {
        snprintf(msg, cap, "--tls-cert: this libmicrohttpd was built without TLS (GnuTLS)");
        return -1;
    }
    if (read_pem("--tls-cert", c->tls_cert, &s->tls_cert_pem, msg, cap) ||
        read_pem("--tls-key", c->tls_key, &s->tls_key_pem, msg, cap))
        return -1;
    int rc = -1;
    BIO *bc = BIO_new_mem_buf(s->tls_cert_pem, -1), *bk = BIO_new_mem_buf(s->tls_key_pem, -1);
    X509 *x = bc ? PEM_read_bio_X509(bc, NULL, NULL, NULL) : NULL;
    EVP_PKEY *k = bk ? PEM_read_bio_PrivateKey(bk, NULL, NULL, (void *)"") : NULL;
    unsigned long e = ERR_peek_last_error();
    char why[256];
    ERR_error_string_n(e, why, sizeof why);
    if (!x)
        snprintf(msg, cap, "--tls-cert %s: no PEM certificate in it (%s)", c->tls_cert, why);
    else if (!k)
        snprintf(msg, cap,
                 "--tls-key %s: no unencrypted PEM private key in it (%s); a key with a "
                 "passphrase is not read",
                 c->tls_key, why);
    else if (X509_check_private_key(x, k) != 1)
        snprintf(msg, cap, "--tls-key %s is not the private key of the certificate in %s",
                 c->tls_key, c->tls_cert);
    else
        rc = 0;
    ERR_clear_error();
    X509_free(x);
    EVP_PKEY_free(k);
    BIO_free(bc);
    BIO_free(bk);
    return rc;
}

/* 64 random bits (getrandom; the clock and pid when it fails). */
static unsigned long long random_u64(void)
{
    unsigned long long v = 0;
    if (getrandom(&v, sizeof v, 0) == (ssize_t)sizeof v) return v;
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ((unsigned long long)ts.tv_sec * 1000000007ull) ^ (unsigned long long)ts.tv_nsec ^
           ((unsigned long long)getpid() << 40);
}

int cbd_server_start(const cbd_config *cfg, cbd_server **out, char *msg, size_t cap)
{
    *out = NULL;
    cbd_server *s = calloc(1, sizeof *s);
    if (!s) {
        snprintf(msg, cap, "out of memory");
        return -1;
    }
    s->cfg = *cfg;
    cbd_log_set_level(cfg->log_level);
    s->rid_prefix = random_u64();
    pthread_mutex_init(&s->pool_mu, NULL);
    pthread_rwlock_init(&s->tokens_mu, NULL);
    pthread_mutex_init(&s->conn_mu, NULL);
    pthread_cond_init(&s->sweep_cv, NULL);
    if (load_tls(s, msg, cap)) goto fail;
    cbd_routes(&s->nroutes);
    s->metrics = cbd_metrics_create(s->nroutes);
    if (!s->metrics) {
        snprintf(msg, cap, "out of memory");
        goto fail;
    }
    if (!cfg->tokens[0] && !cfg->insecure_no_auth && loopback_address(cfg->listen_host) == 0) {
        snprintf(msg, cap,
                 "refusing to listen on %s without authentication: anyone who can reach it "
                 "could read and delete every upload and binding. Make a token file "
                 "(cagebindd token add --tokens FILE NAME --role admin) and start with "
                 "--tokens FILE, listen on 127.0.0.1, or, on a network you trust, give "
                 "--insecure-no-auth",
                 cfg->listen_host);
        goto fail;
    }
    if (cfg->tokens[0] && cbd_tokens_load(cfg->tokens, &s->tokens, msg, cap)) goto fail;
    if (cfg->insecure_no_auth && !cfg->tokens[0])
        cbd_log(CBD_LOG_WARN,
                "msg=\"authentication is off (--insecure-no-auth): every client "
                "is admin\" addr=%s",
                cfg->listen_host);
    if (cbd_store_open(cfg->data_dir, &s->store, msg, cap)) goto fail;
    cbd_store_set_reserve(s->store, (long long)cfg->reserve);
    /* What a crash left (blobs no row names) goes before the first request. */
    cbd_collect_once(s->store, NULL, cfg);
    cbd_jobs_limits lim = {cfg->max_vertices, cfg->max_cage_vertices, cfg->max_queue};
    s->jobs = cbd_jobs_start(s->store, cfg->workers, cfg->engine, &lim, cbd_metrics_job_event,
                             s->metrics);
    s->pool = cbd_pool_create(cfg->request_workers, cfg->engine);
    s->upload_pool = cbd_pool_create(cfg->upload_workers, cfg->engine);
    s->wcache = cbd_wcache_create(cfg->weights_cache);
    s->collector = s->wcache ? cbd_collector_start(s->store, s->wcache, cfg) : NULL;
    if (!s->jobs || !s->pool || !s->upload_pool || !s->wcache || !s->collector) {
        snprintf(msg, cap, "cannot start worker threads");
        goto fail;
    }
    s->openapi = load_openapi(cfg);

    struct sockaddr_in sa;
    struct sockaddr_in6 sa6;
    unsigned flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_ALLOW_SUSPEND_RESUME;
    int v6 = strchr(cfg->listen_host, ':') != NULL;
    memset(&sa, 0, sizeof sa);
    memset(&sa6, 0, sizeof sa6);
    sa.sin_family = AF_INET;
    sa.sin_port = htons((uint16_t)cfg->port);
    sa6.sin6_family = AF_INET6;
    sa6.sin6_port = htons((uint16_t)cfg->port);
    if (v6 ? inet_pton(AF_INET6, cfg->listen_host, &sa6.sin6_addr) != 1
           : inet_pton(AF_INET, cfg->listen_host, &sa.sin_addr) != 1) {
        snprintf(msg, cap, "--listen: '%s' is not an %s address", cfg->listen_host,
                 v6 ? "IPv6" : "IPv4");
        goto fail;
    }
    unsigned long long fd_limit = raise_fd_limit();
    /* Descriptors beyond the connections: data files, the database, the
     * OpenCL stack, the pools' pipes. */
    if (fd_limit && fd_limit < (unsigned long long)cfg->max_connections + 64)
        cbd_log(CBD_LOG_WARN,
                "msg=\"the open-file limit is below --max-connections; connections past it "
                "are refused\" fd_limit=%llu max_connections=%d",
                fd_limit, cfg->max_connections);
    if (v6) flags |= MHD_USE_IPv6;
    /* select() cannot watch descriptors past FD_SETSIZE (1024): without
     * epoll, connections stop being served long before --max-connections. */
    if (MHD_is_feature_supported(MHD_FEATURE_EPOLL) == MHD_YES)
        flags |= MHD_USE_EPOLL;
    else if (cfg->max_connections > 1000)
        cbd_log(CBD_LOG_WARN,
                "msg=\"libmicrohttpd has no epoll here; beyond about 1000 connections new "
                "ones are refused\" max_connections=%d",
                cfg->max_connections);
    if (cbd_log_enabled(CBD_LOG_DEBUG)) flags |= MHD_USE_ERROR_LOG;
    struct MHD_OptionItem tls_ops[3] = {{MHD_OPTION_END, 0, NULL}};
    if (s->tls_cert_pem) {
        flags |= MHD_USE_TLS;
        tls_ops[0] = (struct MHD_OptionItem){MHD_OPTION_HTTPS_MEM_CERT, 0, s->tls_cert_pem};
        tls_ops[1] = (struct MHD_OptionItem){MHD_OPTION_HTTPS_MEM_KEY, 0, s->tls_key_pem};
        tls_ops[2] = (struct MHD_OptionItem){MHD_OPTION_END, 0, NULL};
    }
    if (pthread_create(&s->sweeper, NULL, sweeper_main, s)) {
        snprintf(msg, cap, "cannot start the request-timeout thread");
        goto fail;
    }
    s->sweeper_started = 1;
    s->mhd = MHD_start_daemon(
        flags, 0, NULL, NULL, on_request, s, MHD_OPTION_ARRAY, tls_ops,
        MHD_OPTION_NOTIFY_CONNECTION, on_connection, s, MHD_OPTION_THREAD_POOL_SIZE,
        (unsigned)cfg->http_threads, MHD_OPTION_SOCK_ADDR,
        v6 ? (struct sockaddr *)&sa6 : (struct sockaddr *)&sa, MHD_OPTION_NOTIFY_COMPLETED,
        on_completed, s, MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)cfg->idle_timeout,
        MHD_OPTION_CONNECTION_LIMIT, (unsigned)cfg->max_connections,
        MHD_OPTION_PER_IP_CONNECTION_LIMIT, (unsigned)cfg->max_connections_per_ip,
        MHD_OPTION_END);
    if (!s->mhd) {
        snprintf(msg, cap, "cannot listen on %s%s%s:%d: %s", v6 ? "[" : "", cfg->listen_host,
                 v6 ? "]" : "", cfg->port, strerror(errno));
        goto fail;
    }
    const union MHD_DaemonInfo *info = MHD_get_daemon_info(s->mhd, MHD_DAEMON_INFO_BIND_PORT);
    s->port = info && info->port ? info->port : cfg->port;
    cbd_log(CBD_LOG_INFO,
            "msg=\"listening\" addr=%s%s%s:%d scheme=%s data_dir=%s workers=%d engine=%s "
            "max_connections=%d max_connections_per_ip=%d idle_timeout_s=%d "
            "request_timeout_s=%d fd_limit=%llu epoll=%d sqlite_synchronous=%d auth=%s "
            "tenants=%zu",
            v6 ? "[" : "", cfg->listen_host, v6 ? "]" : "", s->port,
            s->tls_cert_pem ? "https" : "http", cfg->data_dir, cfg->workers, cfg->engine,
            cfg->max_connections, cfg->max_connections_per_ip, cfg->idle_timeout,
            cfg->request_timeout, fd_limit, (flags & MHD_USE_EPOLL) != 0,
            cbd_store_synchronous(s->store), cbd_server_auth_mode(s),
            cbd_tokens_count(s->tokens));
    *out = s;
    return 0;
fail:
    cbd_server_stop(s);
    return -1;
}

void cbd_server_stop(cbd_server *s)
{
    if (!s) return;
    /* No MHD_quiesce_daemon: with epoll and a thread pool it races with the
     * workers' own epoll updates in 0.9.75 ("Failed to remove listen FD
     * from epoll set" panic). Requests that arrive from here on get 503 for
     * offloaded routes. */
    cbd_jobs_interrupt(s->jobs); /* running binds stop within one chunk */
    /* Offloaded requests finish and resume their connections; afterwards no
     * connection is suspended, which MHD_stop_daemon requires. */
    pthread_mutex_lock(&s->pool_mu);
    s->stopping = 1;
    pthread_mutex_unlock(&s->pool_mu);
    cbd_pool_destroy(s->pool);
    cbd_pool_destroy(s->upload_pool);
    s->pool = s->upload_pool = NULL;
    if (s->mhd) MHD_stop_daemon(s->mhd);
    if (s->sweeper_started) {
        pthread_mutex_lock(&s->conn_mu);
        s->sweep_stop = 1;
        pthread_cond_signal(&s->sweep_cv);
        pthread_mutex_unlock(&s->conn_mu);
        pthread_join(s->sweeper, NULL);
    }
    cbd_jobs_stop(s->jobs);
    cbd_collector_stop(s->collector);
    cbd_wcache_free(s->wcache); /* after the pool: no deform holds an entry */
    cbd_store_close(s->store);
    free(s->openapi);
    cbd_metrics_free(s->metrics); /* after the jobs: no worker reports */
    pthread_mutex_destroy(&s->pool_mu);
    cbd_tokens_free(s->tokens);
    pthread_rwlock_destroy(&s->tokens_mu);
    pthread_mutex_destroy(&s->conn_mu);
    pthread_cond_destroy(&s->sweep_cv);
    free(s->tls_cert_pem);
    free(s->tls_key_pem);
    free(s);
}
