/* The daemon's metrics and their Prometheus text exposition format
 * (https://prometheus.io/docs/instrumenting/exposition_formats/): request
 * counts and latency per route, bind jobs per method (run time, time
 * queued, final states), gauges read at scrape time, and the process
 * metrics of the Prometheus client libraries, read from /proc/self. */
#include "cbd.h"

#include <assert.h>
#include <dirent.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <unistd.h>

#define MAX_STATUS_SLOTS 24

/* Upper bounds of the buckets, in seconds (+Inf follows). */
static const double http_bounds[] = {0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1,
                                     0.25,  0.5,    1,     2.5,  5,     10,   30};
static const double job_bounds[] = {0.01, 0.05, 0.1, 0.5, 1, 5, 10, 60, 300, 1800};
#define NHTTP (sizeof http_bounds / sizeof http_bounds[0])
#define NJOB (sizeof job_bounds / sizeof job_bounds[0])
#define NMAX (NHTTP > NJOB ? NHTTP : NJOB)

typedef struct hist {
    unsigned long long bucket[NMAX + 1]; /* per bucket, not cumulative; last: +Inf */
    double sum;
    unsigned long long count;
} hist;

typedef struct status_count {
    int status;
    unsigned long long n;
} status_count;

static const char *const job_states[3] = {"succeeded", "failed", "canceled"};

struct cbd_metrics {
    pthread_mutex_t mu;
    size_t nroutes;
    status_count (*counts)[MAX_STATUS_SLOTS]; /* nroutes + 1 (unmatched) */
    hist *latency;                            /* nroutes + 1 */
    /* Per method of the registry, and one more for a name it lacks (a job
     * row written by another release). */
    size_t nmethods;
    hist *job_run, *job_wait;
    unsigned long long (*job_end)[3]; /* by job_states */
};

cbd_metrics *cbd_metrics_create(size_t nroutes)
{
    cbd_metrics *m = calloc(1, sizeof *m);
    if (!m) return NULL;
    pthread_mutex_init(&m->mu, NULL);
    m->nroutes = nroutes;
    m->nmethods = cb_method_count() + 1;
    m->counts = calloc(nroutes + 1, sizeof *m->counts);
    m->latency = calloc(nroutes + 1, sizeof *m->latency);
    m->job_run = calloc(m->nmethods, sizeof *m->job_run);
    m->job_wait = calloc(m->nmethods, sizeof *m->job_wait);
    m->job_end = calloc(m->nmethods, sizeof *m->job_end);
    if (!m->counts || !m->latency || !m->job_run || !m->job_wait || !m->job_end) {
        cbd_metrics_free(m);
        return NULL;
    }
    return m;
}

void cbd_metrics_free(cbd_metrics *m)
{
    if (!m) return;
    free(m->counts);
    free(m->latency);
    free(m->job_run);
    free(m->job_wait);
    free(m->job_end);
    pthread_mutex_destroy(&m->mu);
    free(m);
}

static void observe(hist *h, const double *bounds, size_t nb, double v)
{
    size_t b = 0;
    while (b < nb && v > bounds[b]) b++;
    h->bucket[b]++;
    h->sum += v;
    h->count++;
}

void cbd_metrics_request(cbd_metrics *m, size_t route, int status, double secs)
{
    assert(route <= m->nroutes);
    pthread_mutex_lock(&m->mu);
    status_count *row = m->counts[route];
    for (int i = 0; i < MAX_STATUS_SLOTS; i++)
        if (row[i].status == status || row[i].status == 0) {
            row[i].status = status;
            row[i].n++;
            break;
        }
    observe(&m->latency[route], http_bounds, NHTTP, secs);
    pthread_mutex_unlock(&m->mu);
}

static size_t method_index(const cbd_metrics *m, const char *name)
{
    for (size_t i = 0; i + 1 < m->nmethods; i++)
        if (strcmp(cb_method_spec_at(i)->name, name) == 0) return i;
    return m->nmethods - 1;
}

void cbd_metrics_job_event(void *user, const cbd_job_row *row, double secs)
{
    cbd_metrics *m = user;
    size_t k = method_index(m, row->method);
    pthread_mutex_lock(&m->mu);
    if (strcmp(row->state, "running") == 0) {
        observe(&m->job_wait[k], job_bounds, NJOB, secs);
    } else {
        observe(&m->job_run[k], job_bounds, NJOB, secs);
        for (int s = 0; s < 3; s++)
            if (strcmp(row->state, job_states[s]) == 0) m->job_end[k][s]++;
    }
    pthread_mutex_unlock(&m->mu);
}

/* ------------------------------------------------------------------- text */

typedef struct sbuf {
    char *p;
    size_t len, cap;
    int oom;
} sbuf;

static void sb_printf(sbuf *b, const char *fmt, ...) CBD_PRINTF(2, 3);
static void sb_printf(sbuf *b, const char *fmt, ...)
{
    if (b->oom) return;
    for (;;) {
        va_list ap;
        va_start(ap, fmt);
        int n = vsnprintf(b->p ? b->p + b->len : NULL, b->p ? b->cap - b->len : 0, fmt, ap);
        va_end(ap);
        if (n < 0) {
            b->oom = 1;
            return;
        }
        if (b->p && b->len + (size_t)n < b->cap) {
            b->len += (size_t)n;
            return;
        }
        size_t cap = (b->cap ? b->cap * 2 : 4096) + (size_t)n;
        char *p = realloc(b->p, cap);
        if (!p) {
            b->oom = 1;
            return;
        }
        b->p = p;
        b->cap = cap;
    }
}

/* The series of one histogram: name_bucket{label,le}, name_sum, name_count;
 * label is 'key="value"'. */
static void put_hist(sbuf *b, const char *name, const char *label, const hist *h,
                     const double *bounds, size_t nb)
{
    unsigned long long cum = 0;
    for (size_t i = 0; i < nb; i++) {
        cum += h->bucket[i];
        sb_printf(b, "%s_bucket{%s,le=\"%g\"} %llu\n", name, label, bounds[i], cum);
    }
    cum += h->bucket[nb];
    sb_printf(b, "%s_bucket{%s,le=\"+Inf\"} %llu\n%s_sum{%s} %.6f\n%s_count{%s} %llu\n", name,
              label, cum, name, label, h->sum, name, label, h->count);
}

static const char *method_label(const cbd_metrics *m, size_t k)
{
    return k + 1 < m->nmethods ? cb_method_spec_at(k)->name : "other";
}

static void put_requests(sbuf *b, const cbd_metrics *m)
{
    size_t n;
    const cbd_route *routes = cbd_routes(&n);
    char label[160];
    sb_printf(b, "# HELP cagebind_http_requests_total HTTP requests by route and status.\n"
                 "# TYPE cagebind_http_requests_total counter\n");
    for (size_t r = 0; r <= n; r++)
        for (int i = 0; i < MAX_STATUS_SLOTS && m->counts[r][i].status; i++)
            sb_printf(b, "cagebind_http_requests_total{route=\"%s %s\",status=\"%d\"} %llu\n",
                      r < n ? routes[r].method : "ANY", r < n ? routes[r].pattern : "unmatched",
                      m->counts[r][i].status, m->counts[r][i].n);
    sb_printf(b, "# HELP cagebind_http_request_duration_seconds Time from a request's first "
                 "byte to its last answered one, by route.\n"
                 "# TYPE cagebind_http_request_duration_seconds histogram\n");
    for (size_t r = 0; r <= n; r++) {
        if (!m->latency[r].count) continue;
        snprintf(label, sizeof label, "route=\"%s %s\"", r < n ? routes[r].method : "ANY",
                 r < n ? routes[r].pattern : "unmatched");
        put_hist(b, "cagebind_http_request_duration_seconds", label, &m->latency[r],
                 http_bounds, NHTTP);
    }
}

static void put_jobs(sbuf *b, const cbd_metrics *m)
{
    char label[64];
    sb_printf(b, "# HELP cagebind_job_duration_seconds Bind job run time (finished jobs), by "
                 "method.\n# TYPE cagebind_job_duration_seconds histogram\n");
    for (size_t k = 0; k < m->nmethods; k++) {
        if (k + 1 == m->nmethods && !m->job_run[k].count) continue;
        snprintf(label, sizeof label, "method=\"%s\"", method_label(m, k));
        put_hist(b, "cagebind_job_duration_seconds", label, &m->job_run[k], job_bounds, NJOB);
    }
    sb_printf(b, "# HELP cagebind_job_queue_wait_seconds Time bind jobs waited for a worker "
                 "(jobs that started), by method.\n"
                 "# TYPE cagebind_job_queue_wait_seconds histogram\n");
    for (size_t k = 0; k < m->nmethods; k++) {
        if (k + 1 == m->nmethods && !m->job_wait[k].count) continue;
        snprintf(label, sizeof label, "method=\"%s\"", method_label(m, k));
        put_hist(b, "cagebind_job_queue_wait_seconds", label, &m->job_wait[k], job_bounds,
                 NJOB);
    }
    sb_printf(b, "# HELP cagebind_jobs_total Finished bind jobs by method and final state.\n"
                 "# TYPE cagebind_jobs_total counter\n");
    for (size_t k = 0; k < m->nmethods; k++) {
        unsigned long long any = m->job_end[k][0] + m->job_end[k][1] + m->job_end[k][2];
        if (k + 1 == m->nmethods && !any) continue;
        for (int s = 0; s < 3; s++)
            sb_printf(b, "cagebind_jobs_total{method=\"%s\",state=\"%s\"} %llu\n",
                      method_label(m, k), job_states[s], m->job_end[k][s]);
    }
}

/* Field `field` (1-based, as proc(5) counts) of /proc/self/stat, read past
 * the command name, which may hold spaces and parentheses. */
static int proc_stat_field(int field, unsigned long long *out)
{
    char buf[1024];
    FILE *f = fopen("/proc/self/stat", "r");
    if (!f) return -1;
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    fclose(f);
    buf[n] = 0;
    char *p = strrchr(buf, ')');
    if (!p) return -1;
    p++;
    for (int i = 3; i <= field; i++) { /* p is before field i */
        char *end;
        while (*p == ' ') p++;
        if (i == field) {
            *out = strtoull(p, &end, 10);
            return end == p ? -1 : 0;
        }
        p = strchr(p, ' ');
        if (!p) return -1;
    }
    return -1;
}

static void put_process(sbuf *b)
{
    long page = sysconf(_SC_PAGESIZE), ticks = sysconf(_SC_CLK_TCK);
    unsigned long long vsize = 0, rss = 0;
    FILE *f = fopen("/proc/self/statm", "r");
    if (f) {
        if (fscanf(f, "%llu %llu", &vsize, &rss) == 2 && page > 0)
            sb_printf(b,
                      "# HELP process_resident_memory_bytes Resident memory size in bytes.\n"
                      "# TYPE process_resident_memory_bytes gauge\n"
                      "process_resident_memory_bytes %llu\n"
                      "# HELP process_virtual_memory_bytes Virtual memory size in bytes.\n"
                      "# TYPE process_virtual_memory_bytes gauge\n"
                      "process_virtual_memory_bytes %llu\n",
                      rss * (unsigned long long)page, vsize * (unsigned long long)page);
        fclose(f);
    }
    struct rusage ru;
    if (getrusage(RUSAGE_SELF, &ru) == 0)
        sb_printf(b,
                  "# HELP process_cpu_seconds_total Total user and system CPU time spent in "
                  "seconds.\n# TYPE process_cpu_seconds_total counter\n"
                  "process_cpu_seconds_total %.6f\n",
                  (double)ru.ru_utime.tv_sec + (double)ru.ru_stime.tv_sec +
                      ((double)ru.ru_utime.tv_usec + (double)ru.ru_stime.tv_usec) * 1e-6);
    DIR *d = opendir("/proc/self/fd");
    if (d) {
        long nfd = -1; /* the directory's own descriptor is listed too */
        struct dirent *e;
        while ((e = readdir(d)))
            if (e->d_name[0] != '.') nfd++;
        closedir(d);
        sb_printf(b,
                  "# HELP process_open_fds Number of open file descriptors.\n"
                  "# TYPE process_open_fds gauge\nprocess_open_fds %ld\n",
                  nfd);
    }
    struct rlimit rl;
    if (getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY)
        sb_printf(b,
                  "# HELP process_max_fds Maximum number of open file descriptors.\n"
                  "# TYPE process_max_fds gauge\nprocess_max_fds %llu\n",
                  (unsigned long long)rl.rlim_cur);
    /* Start time: clock ticks after boot (proc(5), field 22) plus the boot
     * time of /proc/stat. */
    unsigned long long start = 0, btime = 0;
    char line[256];
    f = fopen("/proc/stat", "r");
    while (f && fgets(line, sizeof line, f))
        if (strncmp(line, "btime ", 6) == 0) btime = strtoull(line + 6, NULL, 10);
    if (f) fclose(f);
    if (btime && ticks > 0 && proc_stat_field(22, &start) == 0)
        sb_printf(b,
                  "# HELP process_start_time_seconds Start time of the process since unix "
                  "epoch in seconds.\n# TYPE process_start_time_seconds gauge\n"
                  "process_start_time_seconds %.2f\n",
                  (double)btime + (double)start / (double)ticks);
}

char *cbd_server_metrics_text(cbd_server *s)
{
    cbd_metrics *m = cbd_server_metrics(s);
    sbuf b = {0};
    pthread_mutex_lock(&m->mu);
    put_requests(&b, m);
    put_jobs(&b, m);
    pthread_mutex_unlock(&m->mu);
    cbd_jobs *jobs = cbd_server_jobs(s);
    sb_printf(&b,
              "# HELP cagebind_queue_length Bind jobs waiting for a worker.\n"
              "# TYPE cagebind_queue_length gauge\ncagebind_queue_length %zu\n"
              "# HELP cagebind_jobs_running Bind jobs a worker is running.\n"
              "# TYPE cagebind_jobs_running gauge\ncagebind_jobs_running %zu\n",
              cbd_jobs_queue_length(jobs), cbd_jobs_running(jobs));
    /* Label values escape \\, " and newlines (Prometheus text format). */
    cbd_engine_status es;
    cbd_server_engine(s, &es);
    char label[2 * sizeof es.engine];
    size_t ln = 0;
    for (const char *p = es.engine; *p && ln + 2 < sizeof label; p++) {
        if (*p == '\\' || *p == '"' || *p == '\n') label[ln++] = '\\';
        label[ln++] = *p == '\n' ? 'n' : *p;
    }
    label[ln] = 0;
    sb_printf(&b,
              "# HELP cagebind_engine_info The engine binds run on; fallback=\"1\" when it is "
              "the CPU although OpenCL was asked for.\n"
              "# TYPE cagebind_engine_info gauge\n"
              "cagebind_engine_info{engine=\"%s\",fallback=\"%d\"} 1\n",
              label, es.fallback);
    sb_printf(&b,
              "# HELP cagebind_store_bytes Bytes of stored blobs.\n"
              "# TYPE cagebind_store_bytes gauge\ncagebind_store_bytes %lld\n",
              cbd_store_bytes(cbd_server_store(s)));
    cbd_wcache_info wi;
    cbd_wcache_stats(cbd_server_wcache(s), &wi);
    sb_printf(
        &b,
        "# HELP cagebind_weights_cache_bytes Bytes of weights held by the deform cache.\n"
        "# TYPE cagebind_weights_cache_bytes gauge\ncagebind_weights_cache_bytes %zu\n"
        "# HELP cagebind_weights_cache_entries Bindings held by the deform cache.\n"
        "# TYPE cagebind_weights_cache_entries gauge\ncagebind_weights_cache_entries %zu\n"
        "# HELP cagebind_weights_cache_requests_total Deform cache lookups by result.\n"
        "# TYPE cagebind_weights_cache_requests_total counter\n"
        "cagebind_weights_cache_requests_total{result=\"hit\"} %llu\n"
        "cagebind_weights_cache_requests_total{result=\"miss\"} %llu\n"
        "# HELP cagebind_weights_cache_evictions_total Entries evicted from the deform cache.\n"
        "# TYPE cagebind_weights_cache_evictions_total counter\n"
        "cagebind_weights_cache_evictions_total %llu\n",
        wi.bytes, wi.entries, wi.hits, wi.misses, wi.evictions);
    cbd_transport_info ti;
    cbd_server_transport(s, &ti);
    sb_printf(&b,
              "# HELP cagebind_pool_tasks Offloaded requests by pool (deform, upload) and "
              "state.\n"
              "# TYPE cagebind_pool_tasks gauge\n"
              "cagebind_pool_tasks{pool=\"deform\",state=\"queued\"} %zu\n"
              "cagebind_pool_tasks{pool=\"deform\",state=\"running\"} %zu\n"
              "cagebind_pool_tasks{pool=\"upload\",state=\"queued\"} %zu\n"
              "cagebind_pool_tasks{pool=\"upload\",state=\"running\"} %zu\n"
              "# HELP cagebind_request_timeouts_total Connections cut because their request "
              "had not arrived within --request-timeout.\n"
              "# TYPE cagebind_request_timeouts_total counter\n"
              "cagebind_request_timeouts_total %llu\n"
              "# HELP cagebind_connections_open Client connections open now.\n"
              "# TYPE cagebind_connections_open gauge\n"
              "cagebind_connections_open %zu\n",
              ti.deform_queued, ti.deform_running, ti.upload_queued, ti.upload_running,
              ti.request_timeouts, ti.connections);
    sb_printf(&b,
              "# HELP cagebind_ready 1 once the workers are warmed up.\n"
              "# TYPE cagebind_ready gauge\ncagebind_ready %d\n"
              "# HELP cagebind_build_info The release of this cagebindd (always 1).\n"
              "# TYPE cagebind_build_info gauge\ncagebind_build_info{version=\"%s\"} 1\n",
              cbd_server_ready(s), CB_VERSION);
    put_process(&b);
    if (b.oom) {
        free(b.p);
        return NULL;
    }
    return b.p;
}
