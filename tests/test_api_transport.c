/* The daemon's transport: HTTPS with a certificate made at test time,
 * requests cut at --request-timeout however steadily they trickle, uploads
 * and metadata answered while deforms fill their pool, ambiguous body
 * framing refused, and 2,000 idle connections from several addresses
 * beside a client that still gets its answers. Tests assert answers, never
 * times; bench/load/loadtest.c prints the times. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <arpa/inet.h>
#include <curl/curl.h>
#include <errno.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include "api/harness.h"
#include "fixtures.h"

/* ------------------------------------------------------------- sockets */

/* A TCP connection from source address src to the daemon on port, with
 * reads that give up after rcv_s seconds; -1 when it cannot connect. */
static int connect_from(const char *src, int port, int rcv_s)
{
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    if (fd < 0) return -1;
    struct sockaddr_in sa;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    if (inet_pton(AF_INET, src, &sa.sin_addr) != 1) goto fail;
    struct timeval tv = {rcv_s, 0};
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    if (bind(fd, (struct sockaddr *)&sa, sizeof sa)) goto fail;
    sa.sin_port = htons((uint16_t)port);
    inet_pton(AF_INET, "127.0.0.1", &sa.sin_addr);
    if (connect(fd, (struct sockaddr *)&sa, sizeof sa)) goto fail;
    return fd;
fail:
    close(fd);
    return -1;
}

/* Everything the peer sends until it closes or the receive timeout passes
 * (NUL-terminated, at most cap - 1 bytes); *closed is set on end of stream
 * or reset. */
static size_t read_all(int fd, char *out, size_t cap, int *closed)
{
    size_t n = 0;
    *closed = 0;
    for (;;) {
        ssize_t k = recv(fd, out + n, cap - 1 - n, 0);
        if (k > 0) {
            n += (size_t)k;
            if (n + 1 >= cap) break;
            continue;
        }
        if (k == 0 || errno == ECONNRESET) *closed = 1;
        break;
    }
    out[n] = 0;
    return n;
}

static int send_str(int fd, const char *s)
{
    size_t l = strlen(s);
    return send(fd, s, l, MSG_NOSIGNAL) == (ssize_t)l ? 0 : -1;
}

/* The value of a metric line "NAME VALUE" in /metrics (name with its
 * labels); -1 when absent. */
static double metric(const char *name)
{
    resp r = http("GET", "/metrics", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    char key[160];
    snprintf(key, sizeof key, "\n%s ", name);
    const char *at = strstr(r.body, key);
    double v = at ? strtod(at + strlen(key), NULL) : -1;
    resp_free(&r);
    return v;
}

/* ------------------------------------------------------------- framing */

static void conflicting_content_lengths_are_a_400_and_close_the_connection(void **state)
{
    (void)state;
    int port = cbd_server_port(api_main.srv);
    const char *cube = "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\n";
    struct {
        const char *framing, *says;
    } cases[] = {
        {"Content-Length: 5\r\nContent-Length: 40\r\n", "different values"},
        {"Content-Length: 40\r\nTransfer-Encoding: chunked\r\n", "Transfer-Encoding"},
    };
    for (int c = 0; c < 2; c++) {
        int fd = connect_from("127.0.0.1", port, 20);
        assert_true(fd >= 0);
        char req[512], got[4096];
        /* A second request follows on the same connection: a server that
         * read the body by either length would answer it too. */
        snprintf(req, sizeof req,
                 "POST /v1/cages HTTP/1.1\r\nHost: x\r\n%s\r\n%s"
                 "GET /livez HTTP/1.1\r\nHost: x\r\n\r\n",
                 cases[c].framing, cube);
        assert_int_equal(send_str(fd, req), 0);
        int closed;
        read_all(fd, got, sizeof got, &closed);
        close(fd);
        assert_true(closed);
        assert_int_equal(strncmp(got, "HTTP/1.1 400", 12), 0);
        assert_non_null(strstr(got, "urn:cagebind:problem:bad-framing"));
        assert_non_null(strstr(got, cases[c].says));
        assert_non_null(strstr(got, "\r\nConnection: close\r\n"));
        assert_null(strstr(got + 12, "HTTP/1.1 ")); /* one answer, nothing more */
    }
    /* The same length twice is one length: accepted. */
    int fd = connect_from("127.0.0.1", port, 20);
    assert_true(fd >= 0);
    char req[512], got[4096];
    snprintf(req, sizeof req,
             "GET /livez HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\nContent-Length: 0\r\n"
             "Connection: close\r\n\r\n");
    assert_int_equal(send_str(fd, req), 0);
    int closed;
    read_all(fd, got, sizeof got, &closed);
    close(fd);
    assert_int_equal(strncmp(got, "HTTP/1.1 200", 12), 0);
}

/* ------------------------------------------------------------ timeouts */

static void requests_trickling_past_the_request_timeout_are_cut(void **state)
{
    (void)state;
    cbd_config c;
    char msg[512];
    cbd_config_defaults(&c);
    assert_int_equal(c.request_timeout, 60);
    char *argv[] = {"cagebindd", "--request-timeout", "7", NULL};
    assert_int_equal(cbd_config_parse_args(&c, 3, argv, msg, sizeof msg), 0);
    assert_int_equal(c.request_timeout, 7);
    char *bad[] = {"cagebindd", "--request-timeout=0", NULL};
    assert_int_equal(cbd_config_parse_args(&c, 2, bad, msg, sizeof msg), -1);
    assert_non_null(strstr(msg, "--request-timeout"));

    server_ctx s;
    server_init(&s, "cpu", 1);
    s.cfg.request_timeout = 1;
    s.cfg.idle_timeout = 60; /* never what cuts them here */
    server_up(&s);
    int port = cbd_server_port(s.srv);
    /* A header that never ends, a byte every 100 ms: libmicrohttpd's idle
     * timeout never fires, the request deadline does. At most 30 s of
     * trickling (the deadline is 1 s). */
    const char *parts[] = {"GET /livez HTTP/1.1\r\nHost: x\r\n", "X-Slow: ", "a"};
    int fd = connect_from("127.0.0.1", port, 1);
    assert_true(fd >= 0);
    assert_int_equal(send_str(fd, parts[0]), 0);
    assert_int_equal(send_str(fd, parts[1]), 0);
    int cut = 0;
    for (int i = 0; i < 300 && !cut; i++) {
        usleep(100000);
        if (send_str(fd, parts[2])) cut = 1;
        char b;
        ssize_t k = recv(fd, &b, 1, MSG_DONTWAIT);
        if (k == 0 || (k < 0 && errno != EAGAIN && errno != EWOULDBLOCK)) cut = 1;
        assert_true(k <= 0); /* no answer to a request that never ended */
    }
    close(fd);
    assert_true(cut);

    /* A body trickling in, a byte every 100 ms of 4000 announced. */
    fd = connect_from("127.0.0.1", port, 1);
    assert_true(fd >= 0);
    assert_int_equal(
        send_str(fd, "POST /v1/cages HTTP/1.1\r\nHost: x\r\nContent-Length: 4000\r\n\r\nv"), 0);
    cut = 0;
    char got[2048] = "";
    for (int i = 0; i < 300 && !cut; i++) {
        usleep(100000);
        if (send_str(fd, " ")) cut = 1;
        ssize_t k = recv(fd, got, sizeof got - 1, MSG_DONTWAIT);
        if (k > 0) {
            got[k] = 0;
            /* If anything comes back, it is not the upload's answer. */
            assert_null(strstr(got, "HTTP/1.1 201"));
            assert_null(strstr(got, "HTTP/1.1 200"));
        }
        if (k == 0 || (k < 0 && errno != EAGAIN && errno != EWOULDBLOCK)) cut = 1;
    }
    close(fd);
    assert_true(cut);

    /* Both were counted, and a prompt client is served as ever, several
     * requests on one connection (each with a deadline of its own). */
    assert_true(metric("cagebind_request_timeouts_total") >= 2);
    fd = connect_from("127.0.0.1", port, 20);
    assert_true(fd >= 0);
    char line[4096];
    for (int i = 0; i < 2; i++) {
        assert_int_equal(send_str(fd, "GET /livez HTTP/1.1\r\nHost: x\r\n\r\n"), 0);
        ssize_t k = recv(fd, line, sizeof line - 1, 0);
        assert_true(k > 12);
        line[k] = 0;
        assert_int_equal(strncmp(line, "HTTP/1.1 200", 12), 0);
    }
    close(fd);
    server_down(&s, 1);
}

/* ---------------------------------------------------------------- pools */

typedef struct deform_client {
    char url[512];
    const char *body;
    size_t len;
    long status;
    atomic_int *done;
} deform_client;

static size_t discard(char *p, size_t sz, size_t n, void *user)
{
    (void)p;
    (void)user;
    return sz * n;
}

static void *deform_thread(void *arg)
{
    deform_client *d = arg;
    CURL *c = curl_easy_init();
    struct curl_slist *h = curl_slist_append(NULL, "Content-Type: application/x-npy");
    h = curl_slist_append(h, "Expect:");
    curl_easy_setopt(c, CURLOPT_URL, d->url);
    curl_easy_setopt(c, CURLOPT_HTTPHEADER, h);
    curl_easy_setopt(c, CURLOPT_POSTFIELDS, d->body);
    curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE_LARGE, (curl_off_t)d->len);
    curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, discard);
    curl_easy_setopt(c, CURLOPT_TIMEOUT, 600L);
    if (curl_easy_perform(c) == CURLE_OK)
        curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &d->status);
    curl_slist_free_all(h);
    curl_easy_cleanup(c);
    atomic_fetch_add(d->done, 1);
    return NULL;
}

static void uploads_and_job_listings_never_wait_behind_deforms(void **state)
{
    (void)state;
    cbd_config c;
    char msg[512];
    cbd_config_defaults(&c);
    assert_int_equal(c.upload_workers, 2);
    char *argv[] = {"cagebindd", "--upload-workers", "3", NULL};
    assert_int_equal(cbd_config_parse_args(&c, 3, argv, msg, sizeof msg), 0);
    assert_int_equal(c.upload_workers, 3);

    server_ctx s;
    server_init(&s, "cpu", 1);
    s.cfg.request_workers = 1; /* one deform at a time: the rest queue */
    server_up(&s);
    /* A 386-vertex voxel cage (an 8^3 block centred on 0) and 2,000
     * points: a deform of many frames is seconds of work for one thread. */
    enum { G = 8, NPTS = 2000, FRAMES = 400, NDEF = 8 };
    static char cells[G * G * G + 1];
    memset(cells, '#', G * G * G);
    cb_mesh cage, pts;
    assert_int_equal(fx_voxels(&cage, G, G, G, cells), CB_OK);
    for (size_t i = 0; i < 3 * cage.nverts; i++) cage.verts[i] -= G / 2.0;
    size_t clen, plen;
    char *ctext = obj_text(&cage, &clen), *ptext = points_obj(NPTS, 3.5, 17, &pts, &plen);
    char cid[80], mid[80], job[64], loc[256];
    upload("/v1/cages", ctext, clen, 201, cid);
    upload("/v1/meshes", ptext, plen, 201, mid);
    assert_int_equal(post_binding(mid, cid, "mvc", "fp32", "{}", job, loc), 202);
    json_t *o = wait_job(job, 120);
    assert_non_null(o);
    assert_string_equal(jstr(o, "state"), "succeeded");
    char binding[80];
    snprintf(binding, sizeof binding, "%s", jstr(o, "binding"));
    json_decref(o);

    /* FRAMES copies of the rest cage, as one (F, C, 3) .npy body. */
    size_t C = cage.nverts, shape[3] = {FRAMES, C, 3}, hl;
    char hdr[256];
    assert_int_equal(cb_npy_header(CB_DTYPE_F64, shape, 3, hdr, sizeof hdr, &hl), CB_OK);
    size_t blen = hl + (size_t)FRAMES * C * 3 * 8;
    char *body = malloc(blen);
    assert_non_null(body);
    memcpy(body, hdr, hl);
    for (size_t f = 0; f < FRAMES; f++) memcpy(body + hl + f * C * 24, cage.verts, C * 24);

    atomic_int done = 0;
    deform_client d[NDEF];
    pthread_t th[NDEF];
    for (int i = 0; i < NDEF; i++) {
        snprintf(d[i].url, sizeof d[i].url, "%s/v1/bindings/%s/deform?format=npy&dtype=f32",
                 g_base, binding);
        d[i].body = body;
        d[i].len = blen;
        d[i].status = 0;
        d[i].done = &done;
        assert_int_equal(pthread_create(&th[i], NULL, deform_thread, &d[i]), 0);
    }
    /* Wait (at most 120 s) until deforms wait in their pool's queue. */
    double queued = 0;
    for (int i = 0; i < 1200 && queued < 2 && atomic_load(&done) < NDEF; i++) {
        queued = metric("cagebind_pool_tasks{pool=\"deform\",state=\"queued\"}");
        if (queued < 2) usleep(100000);
    }
    assert_true(queued >= 2);
    /* A small cage upload and the job listing are answered while the
     * deforms still run and wait: neither queued behind them. */
    cb_mesh small;
    assert_int_equal(fx_cube(&small, -2, 2.5), CB_OK);
    size_t slen;
    char *stext = obj_text(&small, &slen), sid[80];
    upload("/v1/cages", stext, slen, 201, sid);
    resp r = http("GET", "/v1/jobs", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);
    double busy = metric("cagebind_pool_tasks{pool=\"deform\",state=\"queued\"}") +
                  metric("cagebind_pool_tasks{pool=\"deform\",state=\"running\"}");
    assert_true(atomic_load(&done) < NDEF);
    assert_true(busy >= 1);
    for (int i = 0; i < NDEF; i++) {
        pthread_join(th[i], NULL);
        assert_int_equal(d[i].status, 200);
    }
    free(body);
    free(stext);
    free(ctext);
    free(ptext);
    cb_mesh_free(&small);
    cb_mesh_free(&cage);
    cb_mesh_free(&pts);
    server_down(&s, 1);
}

/* ------------------------------------------------------------------ TLS */

typedef struct tls_files {
    char dir[64], cert[128], key[128], other_key[128], junk[128];
} tls_files;

/* A self-signed P-256 certificate for CN=localhost and IP 127.0.0.1, its
 * key, another key, and a file that is not PEM; 0 when openssl made them. */
static int make_tls_files(tls_files *t)
{
    snprintf(t->dir, sizeof t->dir, "/tmp/cagebind-tls-XXXXXX");
    if (!mkdtemp(t->dir)) return -1;
    snprintf(t->cert, sizeof t->cert, "%s/cert.pem", t->dir);
    snprintf(t->key, sizeof t->key, "%s/key.pem", t->dir);
    snprintf(t->other_key, sizeof t->other_key, "%s/other.pem", t->dir);
    snprintf(t->junk, sizeof t->junk, "%s/junk.pem", t->dir);
    char cmd[1024];
    snprintf(cmd, sizeof cmd,
             "openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes "
             "-keyout %s -out %s -days 2 -subj /CN=localhost "
             "-addext subjectAltName=IP:127.0.0.1 >/dev/null 2>&1 && "
             "openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out %s "
             ">/dev/null 2>&1 && echo 'not a certificate' >%s",
             t->key, t->cert, t->other_key, t->junk);
    return system(cmd) == 0 ? 0 : -1;
}

/* One request over libcurl to url; cafile NULL: the system's CAs. The
 * status (0 when no answer came) and libcurl's code. */
static long fetch(const char *method, const char *url, const char *cafile, const char *body,
                  size_t len, CURLcode *cc, char *out, size_t cap)
{
    CURL *c = curl_easy_init();
    long status = 0;
    struct curl_slist *h = curl_slist_append(NULL, "Expect:");
    h = curl_slist_append(h, "Content-Type:");
    curl_easy_setopt(c, CURLOPT_URL, url);
    curl_easy_setopt(c, CURLOPT_CUSTOMREQUEST, method);
    curl_easy_setopt(c, CURLOPT_HTTPHEADER, h);
    if (cafile) curl_easy_setopt(c, CURLOPT_CAINFO, cafile);
    if (body) {
        curl_easy_setopt(c, CURLOPT_POSTFIELDS, body);
        curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE_LARGE, (curl_off_t)len);
    }
    FILE *f = fmemopen(out, cap, "w");
    curl_easy_setopt(c, CURLOPT_WRITEDATA, f);
    curl_easy_setopt(c, CURLOPT_TIMEOUT, 30L);
    *cc = curl_easy_perform(c);
    if (*cc == CURLE_OK) curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &status);
    fclose(f);
    curl_slist_free_all(h);
    curl_easy_cleanup(c);
    return status;
}

static void https_serves_with_a_certificate_made_at_test_time(void **state)
{
    (void)state;
    tls_files t;
    assert_int_equal(make_tls_files(&t), 0);
    cbd_config c;
    char msg[512];
    cbd_config_defaults(&c);
    char *argv[] = {"cagebindd", "--tls-cert", t.cert, "--tls-key", t.key, NULL};
    assert_int_equal(cbd_config_parse_args(&c, 5, argv, msg, sizeof msg), 0);
    assert_string_equal(c.tls_cert, t.cert);
    assert_string_equal(c.tls_key, t.key);

    server_ctx s;
    server_init(&s, "cpu", 1);
    snprintf(s.cfg.tls_cert, sizeof s.cfg.tls_cert, "%s", t.cert);
    snprintf(s.cfg.tls_key, sizeof s.cfg.tls_key, "%s", t.key);
    server_up(&s);
    int port = cbd_server_port(s.srv);
    char url[128], plain[128], out[4096];
    CURLcode cc;
    snprintf(url, sizeof url, "https://127.0.0.1:%d/livez", port);
    snprintf(plain, sizeof plain, "http://127.0.0.1:%d/livez", port);
    /* Trusted through --cacert's file: answered. */
    assert_int_equal(fetch("GET", url, t.cert, NULL, 0, &cc, out, sizeof out), 200);
    assert_int_equal(cc, CURLE_OK);
    /* Without it the self-signed certificate is refused by the client. */
    assert_int_equal(fetch("GET", url, "/dev/null", NULL, 0, &cc, out, sizeof out), 0);
    assert_true(cc == CURLE_PEER_FAILED_VERIFICATION || cc == CURLE_SSL_CACERT_BADFILE);
    /* Plain HTTP to the TLS port gets no answer, and the daemon goes on. */
    for (int i = 0; i < 3; i++) {
        assert_int_equal(fetch("GET", plain, NULL, NULL, 0, &cc, out, sizeof out), 0);
        assert_int_not_equal(cc, CURLE_OK);
    }
    /* An upload and its download over TLS. */
    cb_mesh cube;
    assert_int_equal(fx_cube(&cube, -1, 1.25), CB_OK);
    size_t len;
    char *text = obj_text(&cube, &len);
    snprintf(url, sizeof url, "https://127.0.0.1:%d/v1/cages", port);
    memset(out, 0, sizeof out);
    assert_int_equal(fetch("POST", url, t.cert, text, len, &cc, out, sizeof out), 201);
    json_t *o = json_loads(out, 0, NULL);
    assert_non_null(o);
    snprintf(url, sizeof url, "https://127.0.0.1:%d/v1/cages/%s", port, jstr(o, "id"));
    json_decref(o);
    assert_int_equal(fetch("GET", url, t.cert, NULL, 0, &cc, out, sizeof out), 200);
    free(text);
    cb_mesh_free(&cube);
    server_down(&s, 1);

    /* What cannot serve is refused at start, naming the file. */
    struct {
        const char *cert, *key, *says;
    } bad[] = {
        {t.cert, "", "--tls-cert needs --tls-key"},
        {"", t.key, "--tls-key needs --tls-cert"},
        {t.cert, t.other_key, "is not the private key of the certificate"},
        {t.junk, t.key, "no PEM certificate"},
        {t.cert, t.junk, "no unencrypted PEM private key"},
        {"/nonexistent/cert.pem", t.key, "/nonexistent/cert.pem: No such file"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        server_init(&s, "cpu", 1);
        snprintf(s.cfg.tls_cert, sizeof s.cfg.tls_cert, "%s", bad[i].cert);
        snprintf(s.cfg.tls_key, sizeof s.cfg.tls_key, "%s", bad[i].key);
        assert_int_equal(cbd_server_start(&s.cfg, &s.srv, msg, sizeof msg), -1);
        if (!strstr(msg, bad[i].says)) fprintf(stderr, "%zu: %s\n", i, msg);
        assert_non_null(strstr(msg, bad[i].says));
        rm_rf(s.dir);
    }
    rm_rf(t.dir);
}

/* ---------------------------------------------------------- connections */

static void two_thousand_idle_connections_leave_livez_and_uploads_answered(void **state)
{
    (void)state;
    enum { NIDLE = 2000, NADDR = 8 };
    /* This process holds both ends of every connection. */
    struct rlimit rl;
    assert_int_equal(getrlimit(RLIMIT_NOFILE, &rl), 0);
    if (rl.rlim_max != RLIM_INFINITY && rl.rlim_max < 2 * NIDLE + 256) {
        fprintf(stderr, "# skip: the open-file hard limit %llu is below %d\n",
                (unsigned long long)rl.rlim_max, 2 * NIDLE + 256);
        return;
    }
    rl.rlim_cur = rl.rlim_max;
    assert_int_equal(setrlimit(RLIMIT_NOFILE, &rl), 0);

    server_ctx s;
    server_init(&s, "cpu", 1);
    s.cfg.idle_timeout = 300; /* held for the whole test */
    s.cfg.request_timeout = 300;
    server_up(&s);
    int port = cbd_server_port(s.srv);
    /* 250 connections from each of 127.0.0.2 .. 127.0.0.9, under the
     * per-address limit (256): the daemon holds all of them. */
    int *fds = malloc(NIDLE * sizeof *fds);
    assert_non_null(fds);
    for (int i = 0; i < NIDLE; i++) {
        char src[32];
        snprintf(src, sizeof src, "127.0.0.%d", 2 + i % NADDR);
        fds[i] = connect_from(src, port, 20);
        assert_true(fds[i] >= 0);
    }
    double open = 0;
    for (int i = 0; i < 300 && open < NIDLE; i++) {
        open = metric("cagebind_connections_open");
        if (open < NIDLE) usleep(100000);
    }
    assert_true(open >= NIDLE);
    /* A normal client from 127.0.0.1: its answers come. */
    resp r = http("GET", "/livez", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);
    cb_mesh cube;
    assert_int_equal(fx_cube(&cube, -1, 1.5), CB_OK);
    size_t len;
    char *text = obj_text(&cube, &len), id[80];
    upload("/v1/cages", text, len, 201, id);
    r = http("GET", "/v1/jobs", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);
    /* The idle connections are all still open. */
    int still = 0;
    for (int i = 0; i < NIDLE; i++) {
        char b;
        ssize_t k = recv(fds[i], &b, 1, MSG_DONTWAIT);
        still += k < 0 && (errno == EAGAIN || errno == EWOULDBLOCK);
    }
    assert_int_equal(still, NIDLE);
    for (int i = 0; i < NIDLE; i++) close(fds[i]);
    free(fds);
    free(text);
    cb_mesh_free(&cube);
    server_down(&s, 1);
}

int main(void)
{
    api_init();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(conflicting_content_lengths_are_a_400_and_close_the_connection),
        cmocka_unit_test(requests_trickling_past_the_request_timeout_are_cut),
        cmocka_unit_test(uploads_and_job_listings_never_wait_behind_deforms),
        cmocka_unit_test(https_serves_with_a_certificate_made_at_test_time),
        cmocka_unit_test(two_thousand_idle_connections_leave_livez_and_uploads_answered),
    };
    int failed = cmocka_run_group_tests_name("api_transport", tests, api_main_setup,
                                             api_main_teardown);
    api_done();
    return failed;
}
