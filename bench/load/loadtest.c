/* make loadtest: a load bench against a real cagebindd (a bench, not a
 * test: it prints times, it asserts nothing).
 *
 *   loadtest BUILD_DIR        (LOADTEST_SECONDS, default 60; LOADTEST_ENGINE,
 *                              default cpu)
 *
 * Starts BUILD_DIR/cagebindd on a free loopback port with a temporary data
 * directory, binds a 5,000-point model to a 98-vertex cage, then runs 64
 * keep-alive connections for the given time: 24 poll a job, 12 download
 * the weights, 24 deform (4 frames) and 4 upload a small new cage each
 * time. It prints requests per second, p50 / p99 per route, errors, the
 * daemon's resident memory before the load, after its first tenth (caches
 * and buffers warm) and at the end, the upload p99 while the deforms run,
 * and then
 * /livez and an upload with 2,000 idle connections held from 127.0.0.2 ..
 * 127.0.0.9. */
#include <arpa/inet.h>
#include <curl/curl.h>
#include <errno.h>
#include <netinet/in.h>
#include <pthread.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

enum { ROUTE_POLL, ROUTE_WEIGHTS, ROUTE_DEFORM, ROUTE_UPLOAD, NROUTES };
static const char *const route_names[NROUTES] = {
    "GET /v1/jobs/{id}", "GET /v1/bindings/{id}/weights", "POST /v1/bindings/{id}/deform",
    "POST /v1/cages"};

static const int route_conns[NROUTES] = {24, 12, 24, 4};
enum { NCONN = 64, NIDLE = 2000, NADDR = 8, LIVEZ_N = 200, GRID = 4, NPTS = 5000, FRAMES = 4 };

static char g_base[64];
static char g_job[64], g_binding[96];
static char *g_cage_obj; /* the bound cage */
static size_t g_cage_len;
static char *g_deform_body; /* FRAMES copies of the cage, a (F, C, 3) .npy */
static size_t g_deform_len;

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ----------------------------------------------------------------- HTTP */

typedef struct buf {
    char *p;
    size_t n, cap;
    int keep; /* 0: count the bytes only */
} buf;

static size_t on_data(char *p, size_t sz, size_t n, void *user)
{
    buf *b = user;
    size_t k = sz * n;
    if (b->keep) {
        if (b->n + k + 1 > b->cap) {
            size_t cap = b->cap ? b->cap * 2 : 4096;
            while (cap < b->n + k + 1) cap *= 2;
            char *q = realloc(b->p, cap);
            if (!q) return 0;
            b->p = q;
            b->cap = cap;
        }
        memcpy(b->p + b->n, p, k);
        b->p[b->n + k] = 0;
    }
    b->n += k;
    return k;
}

/* One request on the handle c (kept alive between calls); the status, 0
 * when no answer came. The body is kept in out when out->keep. */
static long request(CURL *c, const char *method, const char *path, const char *ctype,
                    const char *body, size_t len, buf *out)
{
    char url[512], ct[128];
    snprintf(url, sizeof url, "%s%s", g_base, path);
    struct curl_slist *h = curl_slist_append(NULL, "Expect:");
    snprintf(ct, sizeof ct, "Content-Type:%s%s", ctype ? " " : "", ctype ? ctype : "");
    h = curl_slist_append(h, ct);
    curl_easy_setopt(c, CURLOPT_URL, url);
    curl_easy_setopt(c, CURLOPT_CUSTOMREQUEST, method);
    curl_easy_setopt(c, CURLOPT_HTTPHEADER, h);
    curl_easy_setopt(c, CURLOPT_POSTFIELDS, body);
    curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE_LARGE, (curl_off_t)(body ? len : 0));
    if (!body) curl_easy_setopt(c, CURLOPT_HTTPGET, 1L);
    curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, on_data);
    curl_easy_setopt(c, CURLOPT_WRITEDATA, out);
    curl_easy_setopt(c, CURLOPT_TIMEOUT, 120L);
    out->n = 0;
    long status = 0;
    if (curl_easy_perform(c) == CURLE_OK) curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &status);
    curl_slist_free_all(h);
    return status;
}

/* The string value of "key" in a JSON text (the first one), into out. */
static int json_str(const char *json, const char *key, char *out, size_t cap)
{
    char pat[64];
    snprintf(pat, sizeof pat, "\"%s\":\"", key);
    const char *p = json ? strstr(json, pat) : NULL;
    if (!p) return -1;
    p += strlen(pat);
    size_t n = strcspn(p, "\"");
    if (n >= cap) return -1;
    memcpy(out, p, n);
    out[n] = 0;
    return 0;
}

/* --------------------------------------------------------------- inputs */

/* The boundary of a GRID^3 block of unit voxels centred on 0, as OBJ text:
 * (GRID+1)^3 - (GRID-1)^3 vertices, 12 GRID^2 triangles. offset moves it
 * (a new upload each time). */
static char *block_obj(double offset, size_t *len, double **verts, size_t *nverts)
{
    int g = GRID, n = g + 1;
    int *index = malloc(sizeof(int) * (size_t)(n * n * n));
    double *v = malloc(sizeof(double) * 3 * (size_t)(n * n * n));
    size_t cap = 1 << 16, used = 0, nv = 0;
    char *s = malloc(cap);
    for (int z = 0; z < n; z++)
        for (int y = 0; y < n; y++)
            for (int x = 0; x < n; x++) {
                int i = x + n * (y + n * z);
                index[i] = -1;
                if (x && y && z && x < g && y < g && z < g) continue;
                index[i] = (int)++nv;
                v[3 * (nv - 1)] = x - g / 2.0 + offset;
                v[3 * (nv - 1) + 1] = y - g / 2.0;
                v[3 * (nv - 1) + 2] = z - g / 2.0;
                used += (size_t)snprintf(s + used, cap - used, "v %.9g %.9g %.9g\n",
                                         v[3 * (nv - 1)], v[3 * (nv - 1) + 1],
                                         v[3 * (nv - 1) + 2]);
            }
#define IX(x, y, z) index[(x) + n * ((y) + n * (z))]
    /* Each face of the block as g x g outward squares, two triangles each. */
    for (int a = 0; a < g; a++)
        for (int b = 0; b < g; b++) {
            int q[6][4] = {
                {IX(a, b, 0), IX(a, b + 1, 0), IX(a + 1, b + 1, 0), IX(a + 1, b, 0)},
                {IX(a, b, g), IX(a + 1, b, g), IX(a + 1, b + 1, g), IX(a, b + 1, g)},
                {IX(a, 0, b), IX(a + 1, 0, b), IX(a + 1, 0, b + 1), IX(a, 0, b + 1)},
                {IX(a, g, b), IX(a, g, b + 1), IX(a + 1, g, b + 1), IX(a + 1, g, b)},
                {IX(0, a, b), IX(0, a, b + 1), IX(0, a + 1, b + 1), IX(0, a + 1, b)},
                {IX(g, a, b), IX(g, a + 1, b), IX(g, a + 1, b + 1), IX(g, a, b + 1)},
            };
            for (int f = 0; f < 6; f++) {
                if (cap - used < 128) {
                    cap *= 2;
                    s = realloc(s, cap);
                }
                used += (size_t)snprintf(s + used, cap - used, "f %d %d %d\nf %d %d %d\n",
                                         q[f][0], q[f][1], q[f][2], q[f][0], q[f][2], q[f][3]);
            }
        }
#undef IX
    free(index);
    *len = used;
    if (verts) {
        *verts = v;
        *nverts = nv;
    } else {
        free(v);
    }
    return s;
}

/* NPTS points inside the block, as OBJ text with one triangle. */
static char *points_obj(size_t *len)
{
    size_t cap = (size_t)NPTS * 64 + 64, used = 0;
    char *s = malloc(cap);
    unsigned long long x = 88172645463325252ull;
    for (int i = 0; i < NPTS; i++) {
        double p[3];
        for (int k = 0; k < 3; k++) {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            p[k] = ((double)(x >> 11) / 9007199254740992.0 - 0.5) * (GRID - 0.5);
        }
        used += (size_t)snprintf(s + used, cap - used, "v %.9g %.9g %.9g\n", p[0], p[1], p[2]);
    }
    used += (size_t)snprintf(s + used, cap - used, "f 1 2 3\n");
    *len = used;
    return s;
}

static char *deform_npy(const double *v, size_t nv, size_t *len)
{
    char hdr[128];
    int hl = snprintf(hdr, sizeof hdr,
                      "{'descr': '<f8', 'fortran_order': False, 'shape': (%d, %zu, 3), }",
                      FRAMES, nv);
    size_t total = 10 + (size_t)hl + 1;
    size_t pad = (64 - total % 64) % 64;
    size_t hlen = (size_t)hl + pad + 1;
    size_t data = (size_t)FRAMES * nv * 24;
    char *b = malloc(10 + hlen + data);
    memcpy(b, "\x93NUMPY\x01\x00", 8);
    b[8] = (char)(hlen & 0xff);
    b[9] = (char)(hlen >> 8);
    memcpy(b + 10, hdr, (size_t)hl);
    memset(b + 10 + hl, ' ', pad);
    b[10 + hlen - 1] = '\n';
    for (int f = 0; f < FRAMES; f++) {
        double *out = (double *)(void *)(b + 10 + hlen + (size_t)f * nv * 24);
        for (size_t i = 0; i < 3 * nv; i++) out[i] = v[i] * (1 + 0.05 * f);
    }
    *len = 10 + hlen + data;
    return b;
}

/* ------------------------------------------------------------ the daemon */

static pid_t g_daemon = -1;
static char g_data[64];

static int start_daemon(const char *build, const char *engine)
{
    snprintf(g_data, sizeof g_data, "/tmp/cagebind-load-XXXXXX");
    if (!mkdtemp(g_data)) return -1;
    int out[2];
    if (pipe(out)) return -1;
    char exe[1024], dir[128], log[128];
    snprintf(exe, sizeof exe, "%s/cagebindd", build);
    snprintf(dir, sizeof dir, "%s/data", g_data);
    snprintf(log, sizeof log, "%s/daemon.log", g_data);
    g_daemon = fork();
    if (g_daemon < 0) return -1;
    if (g_daemon == 0) {
        dup2(out[1], 1);
        FILE *e = freopen(log, "w", stderr);
        (void)e;
        close(out[0]);
        execl(exe, exe, "--listen", "127.0.0.1:0", "--data-dir", dir, "--engine", engine,
              "--log-level", "warn", "--idle-timeout", "600", "--request-timeout", "600",
              "--max-queue", "1000", (char *)NULL);
        _exit(127);
    }
    close(out[1]);
    char line[256];
    size_t n = 0;
    while (n + 1 < sizeof line) {
        ssize_t k = read(out[0], line + n, 1);
        if (k <= 0) break;
        if (line[n++] == '\n') break;
    }
    line[n] = 0;
    close(out[0]);
    const char *u = strstr(line, "http://");
    if (!u) {
        fprintf(stderr, "loadtest: %s printed no address (see %s)\n", exe, log);
        return -1;
    }
    snprintf(g_base, sizeof g_base, "%.*s", (int)strcspn(u, "\r\n"), u);
    return 0;
}

static void stop_daemon(void)
{
    if (g_daemon > 0) {
        kill(g_daemon, SIGTERM);
        waitpid(g_daemon, NULL, 0);
        g_daemon = -1;
    }
    if (g_data[0]) {
        char cmd[128];
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", g_data);
        if (system(cmd)) fprintf(stderr, "loadtest: cannot remove %s\n", g_data);
    }
}

/* The daemon's resident memory in MiB (VmRSS). */
static double daemon_rss_mib(void)
{
    char path[64], line[256];
    snprintf(path, sizeof path, "/proc/%d/status", (int)g_daemon);
    FILE *f = fopen(path, "r");
    double kb = 0;
    while (f && fgets(line, sizeof line, f))
        if (strncmp(line, "VmRSS:", 6) == 0) kb = strtod(line + 6, NULL);
    if (f) fclose(f);
    return kb / 1024;
}

/* ------------------------------------------------------------- the load */

typedef struct samples {
    double *v;
    size_t n, cap;
} samples;

static void add(samples *s, double x)
{
    if (s->n == s->cap) {
        s->cap = s->cap ? 2 * s->cap : 1024;
        s->v = realloc(s->v, s->cap * sizeof *s->v);
    }
    s->v[s->n++] = x;
}

typedef struct worker {
    int route;
    double until;
    samples lat;
    size_t errors;
} worker;

static atomic_int g_uploads;

static void *worker_main(void *arg)
{
    worker *w = arg;
    CURL *c = curl_easy_init();
    buf b = {0};
    char path[256];
    while (now() < w->until) {
        double t0 = now();
        long st = 0;
        switch (w->route) {
        case ROUTE_POLL:
            snprintf(path, sizeof path, "/v1/jobs/%s", g_job);
            st = request(c, "GET", path, NULL, NULL, 0, &b);
            break;
        case ROUTE_WEIGHTS:
            snprintf(path, sizeof path, "/v1/bindings/%s/weights", g_binding);
            st = request(c, "GET", path, NULL, NULL, 0, &b);
            break;
        case ROUTE_DEFORM:
            snprintf(path, sizeof path, "/v1/bindings/%s/deform?format=npy", g_binding);
            st = request(c, "POST", path, "application/x-npy", g_deform_body, g_deform_len, &b);
            break;
        case ROUTE_UPLOAD: {
            int k = atomic_fetch_add(&g_uploads, 1);
            size_t len;
            char *obj = block_obj(10.0 + 1e-6 * k, &len, NULL, NULL);
            st = request(c, "POST", "/v1/cages", "model/obj", obj, len, &b);
            free(obj);
            break;
        }
        }
        double dt = now() - t0;
        if (st < 200 || st > 299) w->errors++;
        add(&w->lat, dt);
    }
    free(b.p);
    curl_easy_cleanup(c);
    return NULL;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static double pct(samples *s, double p)
{
    if (!s->n) return 0;
    size_t i = (size_t)(p * (double)(s->n - 1) + 0.5);
    return s->v[i];
}

/* --------------------------------------------------- idle connections */

static int connect_from(const char *src, int port)
{
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    if (fd < 0) return -1;
    struct sockaddr_in sa;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    inet_pton(AF_INET, src, &sa.sin_addr);
    if (bind(fd, (struct sockaddr *)&sa, sizeof sa)) goto fail;
    sa.sin_port = htons((uint16_t)port);
    inet_pton(AF_INET, "127.0.0.1", &sa.sin_addr);
    if (connect(fd, (struct sockaddr *)&sa, sizeof sa)) goto fail;
    return fd;
fail:
    close(fd);
    return -1;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: loadtest BUILD_DIR (LOADTEST_SECONDS, LOADTEST_ENGINE)\n");
        return 2;
    }
    const char *secs_env = getenv("LOADTEST_SECONDS");
    const char *engine = getenv("LOADTEST_ENGINE");
    double secs = secs_env ? strtod(secs_env, NULL) : 60;
    if (!(secs > 0) || secs > 3600) secs = 60;
    signal(SIGPIPE, SIG_IGN);
    struct rlimit rl;
    if (getrlimit(RLIMIT_NOFILE, &rl) == 0) {
        rl.rlim_cur = rl.rlim_max;
        setrlimit(RLIMIT_NOFILE, &rl);
    }
    curl_global_init(CURL_GLOBAL_DEFAULT);
    if (start_daemon(argv[1], engine && *engine ? engine : "cpu")) {
        stop_daemon();
        return 1;
    }
    int rc = 1;
    CURL *c = curl_easy_init();
    buf b = {.keep = 1};
    char cage_id[96], mesh_id[96], body[512], path[256], state[32] = "";
    double *cv = NULL;
    size_t nv = 0, plen;
    /* Setup: wait until ready, upload, bind, wait for the job. */
    for (int i = 0; i < 600 && request(c, "GET", "/readyz", NULL, NULL, 0, &b) != 200; i++)
        usleep(100000);
    g_cage_obj = block_obj(0, &g_cage_len, &cv, &nv);
    char *pts = points_obj(&plen);
    if (request(c, "POST", "/v1/cages", "model/obj", g_cage_obj, g_cage_len, &b) / 100 != 2 ||
        json_str(b.p, "id", cage_id, sizeof cage_id) ||
        request(c, "POST", "/v1/meshes", "model/obj", pts, plen, &b) / 100 != 2 ||
        json_str(b.p, "id", mesh_id, sizeof mesh_id)) {
        fprintf(stderr, "loadtest: the setup uploads failed\n");
        goto done;
    }
    snprintf(body, sizeof body,
             "{\"mesh\":\"%s\",\"cage\":\"%s\",\"method\":\"mvc\",\"precision\":\"fp32\"}",
             mesh_id, cage_id);
    if (request(c, "POST", "/v1/bindings", "application/json", body, strlen(body), &b) != 202 ||
        json_str(b.p, "id", g_job, sizeof g_job)) {
        fprintf(stderr, "loadtest: the bind was not accepted: %s\n", b.p ? b.p : "");
        goto done;
    }
    snprintf(path, sizeof path, "/v1/jobs/%s", g_job);
    for (int i = 0; i < 1200; i++) {
        request(c, "GET", path, NULL, NULL, 0, &b);
        json_str(b.p, "state", state, sizeof state);
        if (strcmp(state, "queued") && strcmp(state, "running")) break;
        usleep(100000);
    }
    if (strcmp(state, "succeeded") || json_str(b.p, "binding", g_binding, sizeof g_binding)) {
        fprintf(stderr, "loadtest: the bind job ended %s\n", state);
        goto done;
    }
    g_deform_body = deform_npy(cv, nv, &g_deform_len);

    /* The mixed load. */
    double rss0 = daemon_rss_mib();
    worker w[NCONN];
    pthread_t th[NCONN];
    double t0 = now();
    for (int i = 0, r = 0, k = 0; i < NCONN; i++) {
        while (k == route_conns[r]) r++, k = 0;
        k++;
        memset(&w[i], 0, sizeof w[i]);
        w[i].route = r;
        w[i].until = t0 + secs;
        pthread_create(&th[i], NULL, worker_main, &w[i]);
    }
    double warm = secs / 10 < 2 ? 2 : secs / 10;
    while (now() < t0 + warm && now() < t0 + secs) usleep(50000);
    double rss_warm = daemon_rss_mib();
    for (int i = 0; i < NCONN; i++) pthread_join(th[i], NULL);
    double elapsed = now() - t0;
    double rss1 = daemon_rss_mib();
    samples per[NROUTES];
    size_t err[NROUTES] = {0}, total = 0, errors = 0;
    memset(per, 0, sizeof per);
    for (int i = 0; i < NCONN; i++) {
        for (size_t k = 0; k < w[i].lat.n; k++) add(&per[w[i].route], w[i].lat.v[k]);
        err[w[i].route] += w[i].errors;
        free(w[i].lat.v);
    }
    printf("cagebindd load: %d connections (%d polls, %d weights, %d deforms, %d uploads) "
           "for %.0f s, engine %s, %s\n",
           NCONN, route_conns[0], route_conns[1], route_conns[2], route_conns[3], elapsed,
           engine && *engine ? engine : "cpu", g_base);
    printf("model %d points, cage %zu vertices; deform %d frames; upload a %zu-byte cage\n\n",
           NPTS, nv, FRAMES, g_cage_len);
    printf("| route | connections | requests | req/s | p50 ms | p99 ms | errors |\n"
           "|---|---|---|---|---|---|---|\n");
    for (int r = 0; r < NROUTES; r++) {
        qsort(per[r].v, per[r].n, sizeof(double), cmp_double);
        printf("| %s | %d | %zu | %.1f | %.2f | %.2f | %zu |\n", route_names[r], route_conns[r],
               per[r].n, (double)per[r].n / elapsed, 1e3 * pct(&per[r], 0.5),
               1e3 * pct(&per[r], 0.99), err[r]);
        total += per[r].n;
        errors += err[r];
    }
    printf("| all | %d | %zu | %.1f | | | %zu |\n\n", NCONN, total, (double)total / elapsed,
           errors);
    printf("daemon RSS: %.1f MiB before the load, %.1f MiB after %.0f s, %.1f MiB at the end "
           "(%+.1f%% since %.0f s)\n",
           rss0, rss_warm, warm, rss1, rss_warm > 0 ? 100 * (rss1 - rss_warm) / rss_warm : 0,
           warm);
    printf("upload p99 while %d connections deform: %.2f ms\n\n", route_conns[ROUTE_DEFORM],
           1e3 * pct(&per[ROUTE_UPLOAD], 0.99));
    for (int r = 0; r < NROUTES; r++) free(per[r].v);

    /* 2,000 idle connections, then /livez and uploads from 127.0.0.1. */
    int port = atoi(strrchr(g_base, ':') + 1);
    int *fds = malloc(NIDLE * sizeof *fds), held = 0;
    for (int i = 0; i < NIDLE; i++) {
        char src[32];
        snprintf(src, sizeof src, "127.0.0.%d", 2 + i % NADDR);
        fds[i] = connect_from(src, port);
        held += fds[i] >= 0;
    }
    usleep(500000); /* let the daemon accept them */
    samples lz = {0}, up = {0};
    size_t lz_err = 0, up_err = 0;
    for (int i = 0; i < LIVEZ_N; i++) {
        CURL *fresh = curl_easy_init(); /* a new connection each time */
        double a = now();
        long st = request(fresh, "GET", "/livez", NULL, NULL, 0, &b);
        add(&lz, now() - a);
        lz_err += st != 200;
        curl_easy_cleanup(fresh);
    }
    for (int i = 0; i < LIVEZ_N / 4; i++) {
        size_t len;
        char *obj = block_obj(20.0 + 1e-6 * i, &len, NULL, NULL);
        double a = now();
        long st = request(c, "POST", "/v1/cages", "model/obj", obj, len, &b);
        add(&up, now() - a);
        up_err += st / 100 != 2;
        free(obj);
    }
    qsort(lz.v, lz.n, sizeof(double), cmp_double);
    qsort(up.v, up.n, sizeof(double), cmp_double);
    printf("with %d idle connections held (from 127.0.0.2-127.0.0.%d):\n", held, 1 + NADDR);
    printf("| request | n | p50 ms | p99 ms | max ms | errors |\n|---|---|---|---|---|---|\n");
    printf("| GET /livez (new connection) | %zu | %.2f | %.2f | %.2f | %zu |\n", lz.n,
           1e3 * pct(&lz, 0.5), 1e3 * pct(&lz, 0.99), 1e3 * lz.v[lz.n - 1], lz_err);
    printf("| POST /v1/cages | %zu | %.2f | %.2f | %.2f | %zu |\n", up.n, 1e3 * pct(&up, 0.5),
           1e3 * pct(&up, 0.99), 1e3 * up.v[up.n - 1], up_err);
    printf("daemon RSS with them: %.1f MiB\n", daemon_rss_mib());
    for (int i = 0; i < NIDLE; i++)
        if (fds[i] >= 0) close(fds[i]);
    free(fds);
    free(lz.v);
    free(up.v);
    rc = 0;
done:
    free(b.p);
    free(pts);
    free(cv);
    free(g_cage_obj);
    free(g_deform_body);
    curl_easy_cleanup(c);
    stop_daemon();
    curl_global_cleanup();
    return rc;
}
