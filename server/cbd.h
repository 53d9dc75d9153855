/* cagebindd internals: one header for the daemon's modules (not installed).
 *
 *   log.c      level-gated key=value logging
 *   auth.c     API tokens (the token file, lookups, `cagebindd token`)
 *   config.c   flags and key=value config files
 *   store.c    content-addressed blobs + SQLite (WAL) metadata
 *   engine.c   the one seam to the engine: bind / deform (CPU now, OpenCL later)
 *   pool.c     worker threads for offloaded request work (parse, deform)
 *   jobs.c     the bind job queue and its workers
 *   wcache.c   in-memory LRU of loaded weights (deform requests)
 *   http.c     libmicrohttpd plumbing: routing, uploads, replies
 *   metrics.c  request, job and process metrics; the Prometheus text
 *   problem.c  status codes and problem documents for what jobs report
 *   api.c      the REST v1 handlers and the route table
 *
 * Everything non-static here starts with cbd_. */
#ifndef CBD_H
#define CBD_H

#include "cagebind.h"

#include <pthread.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <time.h>

#if defined(__GNUC__)
#define CBD_PRINTF(a, b) __attribute__((format(printf, a, b)))
#else
#define CBD_PRINTF(a, b)

/* ------------------------------------------------------------ problem.c */

/* The HTTP status of a job failure: the daemon's fault (500), the store's
 * space (507) or the inputs', which the client may change (422). */
int cbd_job_failure_status(cbd_job_failure f, cb_result r);
/* The problem object text of a failed job (malloc'ed); NULL when the job
 * has no failure or memory ran out. */
char *cbd_job_problem_text(const cbd_job_row *j);

#endif

/* ---------------------------------------------------------------- log.c */

enum { CBD_LOG_ERROR = 0, CBD_LOG_WARN, CBD_LOG_INFO, CBD_LOG_DEBUG };

/* The level is set once at startup, before any thread exists; it is stored
 * atomically so that a second in-process server (tests) may change it. */
void cbd_log_set_level(int level);
int cbd_log_level_from_name(const char *name); /* -1 if unknown */
int cbd_log_enabled(int level);
void cbd_log(int level, const char *fmt, ...) CBD_PRINTF(2, 3);
/* Where lines go (NULL: stderr, the default); tests capture them. */
void cbd_log_set_stream(FILE *f);
/* Copies s into out (cap bytes, always terminated) for a quoted log value:
 * \n \r \t \" \\ and \xNN for the other control bytes, so that a client's
 * bytes (a decoded %0A in a path) can never end the line or the quotes.
 * Returns the length written; a value too long is cut between escapes. */
size_t cbd_log_escape(const char *s, char *out, size_t cap);

/* Wall clock in seconds since the epoch, and a monotonic clock. */
double cbd_now(void);
double cbd_mono(void);
/* RFC 3339 UTC with milliseconds ("2024-05-01T12:00:00.123Z"). */
void cbd_rfc3339(double t, char out[32]);

/* --------------------------------------------------------------- auth.c */

/* The tenant that owns what was stored without tokens (and before them),
 * and every request of a daemon started without --tokens. */
#define CBD_ADMIN_TENANT "admin"

/* Who a request acts for: a token file entry. Quotas of 0 are no limit. */
typedef struct cbd_tenant {
    char name[64];
    int admin; /* sees and may change every tenant's data */
    long long quota_bytes, quota_jobs;
} cbd_tenant;

typedef struct cbd_tokens cbd_tokens;

void cbd_tenant_admin(cbd_tenant *t);
/* 1 when name is 1..63 of [A-Za-z0-9._-]. */
int cbd_tenant_name_ok(const char *name);
/* Reads a token file; errors name the file and line. 0 on success. */
int cbd_tokens_load(const char *path, cbd_tokens **out, char *msg, size_t cap);
void cbd_tokens_free(cbd_tokens *t);
cbd_tokens *cbd_tokens_dup(const cbd_tokens *t); /* NULL: t is NULL or no memory */
size_t cbd_tokens_count(const cbd_tokens *t);
const cbd_tenant *cbd_tokens_at(const cbd_tokens *t, size_t i);
/* 1 and *out when token is one of t's (t may be NULL), else 0. Constant
 * time in the token's value. */
int cbd_tokens_lookup(const cbd_tokens *t, const char *token, cbd_tenant *out);
/* Adds who with a new random token (written to token, printed by the
 * caller once), creating the file; 0 on success. */
int cbd_tokens_add(const char *path, const cbd_tenant *who, char token[48], char *msg,
                   size_t cap);
int cbd_tokens_revoke(const char *path, const char *name, char *msg, size_t cap);
/* `cagebindd token ...` (argv[0] is "token"); returns the exit status. */
int cbd_token_main(int argc, char **argv);

/* ------------------------------------------------------------- config.c */

typedef struct cbd_config {
    char listen_host[64]; /* IPv4 dotted quad or IPv6 address (no brackets) */
    int port;             /* 0 = pick a free port */
    char data_dir[1024];
    int workers;                /* bind job workers */
    int request_workers;        /* offloaded request work (deform) */
    int http_threads;           /* libmicrohttpd thread pool */
    int max_connections;        /* open connections, all clients together */
    int max_connections_per_ip; /* open connections of one client address */
    int idle_timeout;           /* seconds a connection may stay silent */
    int request_timeout;        /* seconds to receive one request's header and body */
    int upload_workers;         /* offloaded upload parsing, apart from deforms */
    char tls_cert[1024];        /* PEM certificate chain; "" = plain HTTP */
    char tls_key[1024];         /* PEM private key of tls_cert */
    size_t max_body;            /* bytes of one request body */
    size_t max_vertices;        /* model mesh vertices */
    size_t max_cage_vertices;
    size_t max_queue;     /* queued (not running) bind jobs */
    size_t max_deform;    /* points x frames of one synchronous deform */
    size_t weights_cache; /* bytes of loaded weights kept (0 = no cache) */
    size_t max_weights;   /* bytes of one binding's weights; 0 = half the data
                             directory's free space at submission */
    size_t max_memory;    /* bytes of one bind's working memory (harmonic's
                             grid); 0 = half the machine's memory */
    int log_level;
    char openapi[1024];     /* path of openapi.yaml; "" = search */
    char engine[16];        /* "auto" | "cpu" | "opencl" */
    int quiet;              /* do not print the "listening on" line */
    double retain_jobs;     /* seconds a finished job is kept; 0 = forever */
    double retain_bindings; /* seconds an unused binding is kept; 0 = forever */
    double collect_every;   /* seconds between two collector passes */
    size_t reserve;         /* bytes of DATA/reserve, released on a full disk */
    char tokens[1024];      /* token file: "" = no authentication */
    int insecure_no_auth;   /* serve a non-loopback address without tokens */
} cbd_config;

/* "90s", "30m", "12h", "30d" (or bare seconds) into seconds; 0 on success. */
int cbd_parse_duration(const char *v, double *out);

void cbd_config_defaults(cbd_config *c);
/* Sets one key (flag name without dashes). 0 on success, else -1 and msg. */
int cbd_config_set(cbd_config *c, const char *key, const char *value, char *msg, size_t cap);
int cbd_config_load_file(cbd_config *c, const char *path, char *msg, size_t cap);
/* Parses argv. Returns 0 to run, 1 when --help was printed, -1 on error. */
int cbd_config_parse_args(cbd_config *c, int argc, char **argv, char *msg, size_t cap);
void cbd_config_usage(FILE *f);

/* -------------------------------------------------------------- store.c */

typedef struct cbd_store cbd_store;

/* Why a job failed. Stored in the jobs table: append, never renumber. */
typedef enum cbd_job_failure {
    CBD_JOB_OK = 0,
    CBD_JOB_MESH_UNREADABLE = 1, /* the stored mesh does not load */
    CBD_JOB_CAGE_UNREADABLE = 2, /* the stored cage does not load or validate */
    CBD_JOB_BIND_FAILED = 3,     /* the engine refused or failed the bind */
    CBD_JOB_STORE_FAILED = 4,    /* the weights or the binding were not stored */
    CBD_JOB_INTERRUPTED = 5,     /* running through two unclean exits of the daemon */
    CBD_JOB_NO_SPACE = 6         /* the data directory's disk was full */
} cbd_job_failure;

typedef struct cbd_job_row {
    char id[48];
    long long seq;
    char binding[72];
    char mesh[72];
    char cage[72];
    char method[16];
    char precision[8];
    char *params;   /* canonical JSON text, malloc'ed */
    char state[16]; /* queued | running | succeeded | failed | canceled */
    char stage[32];
    long long done, total;
    double created, started, finished; /* 0 = unset */
    char device[64];
    cbd_job_failure failure; /* CBD_JOB_OK unless state is failed */
    cb_result result;        /* the engine's code behind failure */
    char *message;           /* what failed, for people; NULL or malloc'ed */
    double eta_s;            /* live, not stored: see cbd_jobs_overlay */
    char tenant[64];         /* who submitted it */
} cbd_job_row;

void cbd_job_row_free(cbd_job_row *r);

int cbd_store_open(const char *dir, cbd_store **out, char *msg, size_t cap);
void cbd_store_close(cbd_store *s);
const char *cbd_store_dir(const cbd_store *s);

/* Blob path for "sha256:<hex>" into out. */
void cbd_store_blob_path(const cbd_store *s, const char *id, char *out, size_t cap);
/* A fresh temp file path under DIR/tmp; fd returned (or -1). */
int cbd_store_temp(const cbd_store *s, char *path, size_t cap);
/* fsyncs the temp file, renames it to the blob of id (or drops it when the
 * blob already exists) and records the size. 0 on success. A blob no row
 * names is the collector's (cbd_store_collect): commit_object and
 * commit_binding put the blob and its row in one step. */
int cbd_store_commit_blob(cbd_store *s, const char *tmp_path, const char *id, long long size);
/* commit_blob and the object row of table in one step under the store lock:
 * a concurrent delete of the same content sees both or neither, so no row
 * ever outlives its blob. 0 on success. */
int cbd_store_commit_object(cbd_store *s, const char *table, const char *tmp_path,
                            const char *id, long long size, const char *ctype,
                            const char *summary);
/* The same, with tenant as an owner of the object (in the same step). */
int cbd_store_commit_object_for(cbd_store *s, const char *table, const char *tmp_path,
                                const char *id, long long size, const char *ctype,
                                const char *summary, const char *tenant);
long long cbd_store_bytes(cbd_store *s);
/* PRAGMA synchronous of the store's connection: 2 (FULL) once opened, so
 * every acknowledged write is on disk; -1 on error. */
int cbd_store_synchronous(cbd_store *s);

/* table is "meshes" or "cages" (never user input). summary is JSON text.
 * get returns 1 found (fills *summary, *ctype malloc'ed, either may be NULL),
 * 0 absent, -1 error. */
int cbd_store_object_get(cbd_store *s, const char *table, const char *id, char **summary,
                         char **ctype);
int cbd_store_object_put(cbd_store *s, const char *table, const char *id, const char *ctype,
                         const char *summary);
/* 0 deleted, 1 absent, 2 referenced (by a binding or an unfinished job;
 * *by gets the referencing id), -1 error. */
int cbd_store_object_delete(cbd_store *s, const char *table, const char *id, char by[72]);

typedef struct cbd_binding_row {
    char id[72];
    char mesh[72], cage[72];
    char weights[72]; /* blob id of the .npy: its SHA-256, computed as written */
    long long npoints, ncols, nphi, npsi, data_offset;
    cb_dtype dtype; /* of the blob's values: f32 for fp32 binds, f64 otherwise
                       (and for every blob stored before version 3) */
    char *meta;     /* JSON text, malloc'ed */
} cbd_binding_row;

int cbd_store_binding_get(cbd_store *s, const char *id, cbd_binding_row *out);
int cbd_store_binding_put(cbd_store *s, const cbd_binding_row *row);
/* The weights blob (temp file tmp_path, named row->weights) and the row in
 * one step under the store lock, like cbd_store_commit_object. */
int cbd_store_commit_binding(cbd_store *s, const char *tmp_path, long long size,
                             const cbd_binding_row *row);
/* 0 deleted (with its weights blob), 1 absent, -1 error. */
int cbd_store_binding_delete(cbd_store *s, const char *id);
void cbd_binding_row_free(cbd_binding_row *r);

/* One page of a listing: rows after the row `after` (NULL: from the
 * start) in the order they were stored, at most limit (>= 1) of them;
 * mesh, cage and method (NULL: any) filter the bindings table only. */
typedef struct cbd_list_query {
    const char *after;
    int limit;
    const char *mesh, *cage, *method;
    const char *tenant; /* only rows this tenant owns; NULL: all */
} cbd_list_query;

typedef struct cbd_list_item {
    char id[72];
    char *json; /* the object's summary or the binding's meta, malloc'ed */
} cbd_list_item;

/* table is "meshes", "cages" or "bindings" (never user input). *items is a
 * malloc'ed array of *n items (free with cbd_list_items_free); *more is set
 * when rows follow the page. 0 on success, 1 when `after` names no row of
 * the table, -1 on error. */
int cbd_store_list(cbd_store *s, const char *table, const cbd_list_query *q,
                   cbd_list_item **items, int *n, int *more);
void cbd_list_items_free(cbd_list_item *items, int n);

int cbd_store_job_insert(cbd_store *s, const cbd_job_row *j);
int cbd_store_job_get(cbd_store *s, const char *id, cbd_job_row *out);
/* The newest job of a binding (1 found, 0 none, -1 error). */
int cbd_store_job_latest_for_binding(cbd_store *s, const char *binding, cbd_job_row *out);
/* Updates state-related columns from j (state, stage, done, total, started,
 * finished, device, failure, result, message). */
int cbd_store_job_update(cbd_store *s, const cbd_job_row *j);
/* Jobs ordered by seq after the job `after` (NULL = from the start).
 * *rows malloc'ed array of *n rows; *more set when more exist. */
int cbd_store_job_list(cbd_store *s, const char *after, int limit, cbd_job_row **rows, int *n,
                       int *more);
/* Removes the record of a finished job (succeeded, failed, canceled): 0
 * deleted, 1 absent, 2 still queued or running (left as it is), -1 error.
 * state gets the job's state when it exists. */
int cbd_store_job_delete(cbd_store *s, const char *id, char state[16]);
/* The jobs of one tenant (NULL: all), otherwise as cbd_store_job_list. */
int cbd_store_job_list_of(cbd_store *s, const char *tenant, const char *after, int limit,
                          cbd_job_row **rows, int *n, int *more);
/* The newest job of a binding submitted by tenant (1 found, 0 none, -1). */
int cbd_store_job_latest_of(cbd_store *s, const char *binding, const char *tenant,
                            cbd_job_row *out);

/* Ownership: kind is "mesh", "cage" or "binding" (never user input). A
 * stored object may have several owners (identical uploads share a blob);
 * each sees it as its own. owns: 1 yes, 0 no, -1 error. */
int cbd_store_owns(cbd_store *s, const char *kind, const char *id, const char *tenant);
int cbd_store_owner_add(cbd_store *s, const char *kind, const char *id, const char *tenant);
/* Adds tenant as an owner when the object exists, in one step with the
 * check: 1 owned now (*added: 1 when it was not before), 0 no such object,
 * -1 error. */
int cbd_store_claim(cbd_store *s, const char *kind, const char *id, const char *tenant,
                    int *added);
/* When tenant became an owner (seconds since the epoch): 1, 0 not an
 * owner, -1 error. */
int cbd_store_owner_since(cbd_store *s, const char *kind, const char *id, const char *tenant,
                          double *created);
/* A tenant's delete: its ownership goes, and the object with its blob when
 * no owner is left and nothing uses it. 0 released, 1 not owned, 2 in use
 * by one of the tenant's own bindings or unfinished jobs (*by), -1 error.
 * *gone (may be NULL) is set when the object itself was deleted. */
int cbd_store_release(cbd_store *s, const char *kind, const char *id, const char *tenant,
                      char by[72], int *gone);
/* What a tenant holds: bytes of the blobs it references (each counted in
 * full, shared or not) and its queued and running jobs. */
typedef struct cbd_usage {
    char tenant[64];
    long long bytes, objects, queued, running;
} cbd_usage;
int cbd_store_usage(cbd_store *s, const char *tenant, cbd_usage *out);
/* Names of every tenant that owns something or has a job (malloc'ed). */
int cbd_store_tenants(cbd_store *s, char (**names)[64], int *n);

/* Jobs the store holds as running were running when the daemon exited
 * uncleanly (a clean stop queues them again): each counts the exit, and
 * becomes queued, or failed (CBD_JOB_INTERRUPTED, "interrupted twice") at
 * its second. Ids of all queued jobs (by seq) returned. */
int cbd_store_jobs_recover(cbd_store *s, char (**ids)[48], int *n);
/* The unclean exits a job ran through; -1 when it does not exist. */
int cbd_store_job_interrupts(cbd_store *s, const char *id);

/* Storage life. Finished jobs that finished before `before` (cbd_now
 * seconds) are deleted: their count, or -1. */
long long cbd_store_expire_jobs(cbd_store *s, double before);
/* Records a use of a binding (weights read, deform) for --retain-bindings;
 * written only when the last one is more than gap seconds old, so that
 * reads mostly stay reads. */
void cbd_store_binding_touch(cbd_store *s, const char *id, double gap);
/* Up to limit bindings last used (or made) before `before`, oldest first:
 * *ids malloc'ed. 0 or -1. */
int cbd_store_bindings_unused(cbd_store *s, double before, int limit, char (**ids)[72], int *n);
typedef struct cbd_collect_stats {
    long long blobs;   /* blob files looked at */
    long long removed; /* of them, named by no mesh, cage or binding: deleted */
    long long bytes_freed;
    long long rows_removed; /* blob rows without a user */
} cbd_collect_stats;
/* Deletes every blob no mesh, cage or binding names (an upload or a bind
 * interrupted between its blob and its row, a delete between its commit
 * and its unlink). Never one in use: a commit's blob and rows, and each
 * blob's check and unlink here, happen under the store lock. 0 or -1. */
int cbd_store_collect(cbd_store *s, cbd_collect_stats *out);

/* The disk of the data directory. The reserve (DATA/reserve, bytes; 0:
 * none) is preallocated room that a delete on a full disk releases, so
 * that DELETE always works; cbd_store_space_check makes it again and
 * clears the full state once the space is back. cbd_store_full: 1 after a
 * write found the disk full (ENOSPC, SQLITE_FULL) until then, so that the
 * failure is answered 507; cbd_store_note_full records an errno seen
 * outside the store. */
void cbd_store_set_reserve(cbd_store *s, long long bytes);
void cbd_store_space_check(cbd_store *s);
int cbd_store_full(cbd_store *s);
void cbd_store_note_full(cbd_store *s, int err);

/* Maps a whole file read-only (size 0 gives a non-NULL dummy). 0 on success. */
int cbd_map_file(const char *path, void **data, size_t *size);
void cbd_unmap_file(void *data, size_t size);

/* ------------------------------------------------------------- engine.c */

/* The daemon's only contact with computation. Each worker thread owns one
 * engine; an engine is never shared between threads. */
typedef struct cbd_engine cbd_engine;

/* pref: "auto" | "cpu" | "opencl"; cache_dir for compiled programs (NULL:
 * the engine's default). An engine made with a cache_dir is a bind
 * engine: what it came up as is recorded (cbd_engine_status_of). */
cbd_engine *cbd_engine_create(const char *pref, const char *cache_dir);
void cbd_engine_free(cbd_engine *e);
/* What bind(precision) would run on, e.g. "cpu-fp64". */
const char *cbd_engine_device(const cbd_engine *e, cb_precision p);
/* What the last cbd_engine_bind_method actually ran on (after any CPU fallback). */
const char *cbd_engine_last_device(const cbd_engine *e);
/* The same as an engine string, "<device>-<precision>" ("opencl-fp32",
 * "cpu-fp64"), as the command line and sidecars name it. */
const char *cbd_engine_last_engine(const cbd_engine *e);
/* Binds with any method of the registry (cb_bind_method): on the engine's
 * OpenCL device when it has one that fits the method and precision, else
 * (and after a device failure) on the CPU. */
cb_result cbd_engine_bind_method(cbd_engine *e, const cb_mesh *cage, const double *pts,
                                 size_t npts, const cb_method_params *p, cb_precision prec,
                                 cb_progress_fn progress, void *user, cb_weights *out,
                                 cb_bind_reports *rep, cb_error *err);
/* The same bind streamed to sink (cb_bind_stream): a CPU retry after a
 * device failure calls sink->begin again, and the rows start over. */
cb_result cbd_engine_bind_stream(cbd_engine *e, const cb_mesh *cage, const double *pts,
                                 size_t npts, const cb_method_params *p, cb_precision prec,
                                 cb_progress_fn progress, void *user, const cb_row_sink *sink,
                                 cb_bind_reports *rep, cb_error *err);
cb_result cbd_engine_deform(cbd_engine *e, const cb_weights *w, const cb_mesh *rest_cage,
                            const double *deformed, size_t nframes, double *out, cb_error *err);
/* JSON array text of the devices this build can use (malloc'ed). */
char *cbd_engine_devices_json(const char *pref);
/* What the engines created with a cache directory (a server's
 * DATA/cl-cache) run binds on: "opencl-fp32 on <device>" or "cpu";
 * fallback is set when OpenCL was asked for ("opencl", or "auto" on a
 * host that has a device) and the CPU runs instead, with the reason. The
 * change is logged when it happens (a fallback at level warn). 1 when an
 * engine of that directory was created, else 0. */
typedef struct cbd_engine_status {
    char engine[224];
    int fallback;
    char reason[512];
} cbd_engine_status;
int cbd_engine_status_of(const char *cache_dir, cbd_engine_status *out);

/* --------------------------------------------------------------- pool.c */

typedef struct cbd_pool cbd_pool;
typedef void (*cbd_task_fn)(void *arg, cbd_engine *eng);

cbd_pool *cbd_pool_create(int nthreads, const char *engine_pref);
/* 0 when queued. */
int cbd_pool_submit(cbd_pool *p, cbd_task_fn fn, void *arg);
/* Runs every queued task, then joins the threads. */
void cbd_pool_destroy(cbd_pool *p);
/* Tasks waiting for a thread and tasks running now (NULL pool: 0, 0). */
void cbd_pool_load(cbd_pool *p, size_t *queued, size_t *running);

/* --------------------------------------------------------------- jobs.c */

typedef struct cbd_jobs cbd_jobs;

typedef struct cbd_jobs_limits {
    size_t max_vertices, max_cage_vertices, max_queue;
} cbd_jobs_limits;

/* Job observer (metrics), called by workers: when a job starts (state
 * "running"; secs: the time it was queued) and when it ends (its final
 * state; secs: its run time). */
typedef void (*cbd_job_event_fn)(void *user, const cbd_job_row *row, double secs);

cbd_jobs *cbd_jobs_start(cbd_store *store, int workers, const char *engine,
                         const cbd_jobs_limits *lim, cbd_job_event_fn on_event, void *user);
/* Stops workers; running jobs are interrupted and stay queued for the next
 * start. */
void cbd_jobs_stop(cbd_jobs *j);
/* Asks running jobs to stop at their next progress step (they stay queued)
 * and idle workers to exit; cbd_jobs_stop then joins them. */
void cbd_jobs_interrupt(cbd_jobs *j);
int cbd_jobs_ready(cbd_jobs *j);
size_t cbd_jobs_queue_length(cbd_jobs *j);
/* Jobs a worker holds (running, or about to start). */
size_t cbd_jobs_running(cbd_jobs *j);

enum {
    CBD_SUBMIT_NEW = 0,
    CBD_SUBMIT_EXISTING,
    CBD_SUBMIT_DONE,
    CBD_SUBMIT_FULL,
    CBD_SUBMIT_ERROR,
    CBD_SUBMIT_REFUSED,
    CBD_SUBMIT_QUOTA
};
/* Creates (or finds) the job of a binding. j holds the request fields
 * (binding, mesh, cage, method, precision, params); on return *out is the
 * job row (NEW, EXISTING, DONE: the succeeded job). refused: the caller's
 * admission turned a new job down; an existing job or binding is still
 * found (EXISTING, DONE), else REFUSED and nothing is queued. */
int cbd_jobs_submit(cbd_jobs *jobs, const cbd_job_row *req, int refused, cbd_job_row *out);
/* The same for a tenant. A binding that exists but is not the tenant's
 * becomes its own through a new job that has succeeded at once (NEW), and
 * another tenant's unfinished job is never returned: the tenant gets its
 * own. QUOTA: the tenant's quota_jobs is reached; nothing is queued. */
int cbd_jobs_submit_for(cbd_jobs *jobs, const cbd_job_row *req, int refused,
                        const cbd_tenant *who, cbd_job_row *out);
/* While paused, workers take no new job (tests order the queue). */
void cbd_jobs_pause(cbd_jobs *jobs, int paused);
/* Overlays live progress on a row read from the store, with row->eta_s:
 * the seconds the running stage still needs at the rate measured so far
 * (-1 when unknown: not running, or no chunk done yet). */
void cbd_jobs_overlay(cbd_jobs *jobs, cbd_job_row *row, int *cancel_requested);
/* 0 canceled now (queued), 1 cancel requested (running), 2 already
 * finished, -1 unknown job / error. */
int cbd_jobs_cancel(cbd_jobs *jobs, const char *id);

/* Reads a stored mesh or cage (a cage is validated again, which orients it
 * exactly as at upload). max_vertices 0 = no limit. */
cb_result cbd_load_mesh(cbd_store *s, const char *id, int is_cage, size_t max_vertices,
                        cb_mesh *out, cb_error *err);
/* The same with what to skip (cb_read_options.skip) and, for a cage, the
 * validation's report in *rep. */
cb_result cbd_load_mesh_opt(cbd_store *s, const char *id, int is_cage, size_t max_vertices,
                            unsigned skip, cb_mesh *out, cb_cage_report *rep, cb_error *err);
/* What the daemon's mesh reads leave out (cb_read_options.skip): the
 * attributes always, so uploads are validated as they always were; the
 * faces as read for models, whose weights need only the triangles. */
unsigned cbd_read_skip(int is_cage);
/* A fresh job id ("job-" and 24 hex digits). */
void cbd_new_job_id(char out[48]);

/* ------------------------------------------------------------- wcache.c */

typedef struct cbd_wcache cbd_wcache;
typedef struct cbd_wentry cbd_wentry;

typedef struct cbd_wcache_info {
    size_t capacity, bytes, entries;
    unsigned long long hits, misses, evictions;
} cbd_wcache_info;

/* Fills the weights and the rest cage of a binding; 0 on success. */
typedef int (*cbd_wload_fn)(void *user, cb_weights *w, cb_mesh *cage);

cbd_wcache *cbd_wcache_create(size_t cap_bytes);
/* All references must have been released. */
void cbd_wcache_free(cbd_wcache *c);
/* A referenced entry for (binding, weights blob), loading it on a miss
 * (outside the lock). NULL when loading failed. *hit: 1 when cached. */
cbd_wentry *cbd_wcache_acquire(cbd_wcache *c, const char *binding, const char *blob,
                               cbd_wload_fn load, void *user, int *hit);
const cb_weights *cbd_wentry_weights(const cbd_wentry *e);
const cb_mesh *cbd_wentry_cage(const cbd_wentry *e);
/* Returns the reference; an evicted entry is freed with its last one. */
void cbd_wcache_release(cbd_wcache *c, cbd_wentry *e);
/* Evicts the entries of a binding (it was deleted). */
void cbd_wcache_drop(cbd_wcache *c, const char *binding);
void cbd_wcache_stats(cbd_wcache *c, cbd_wcache_info *out);

/* ------------------------------------------------------------ collect.c */

/* The collector: a thread that every cfg->collect_every seconds expires
 * finished jobs (--retain-jobs), evicts unused bindings
 * (--retain-bindings; their cached weights dropped from wc), deletes blobs
 * nothing uses and puts the reserve back. cbd_collect_once is one pass. */
typedef struct cbd_collector cbd_collector;
void cbd_collect_once(cbd_store *s, cbd_wcache *wc, const cbd_config *cfg);
cbd_collector *cbd_collector_start(cbd_store *s, cbd_wcache *wc, const cbd_config *cfg);
void cbd_collector_stop(cbd_collector *c);

/* ------------------------------------------------------------ metrics.c */

typedef struct cbd_metrics cbd_metrics;

/* Counters for nroutes routes (index nroutes: requests that matched none). */
cbd_metrics *cbd_metrics_create(size_t nroutes);
void cbd_metrics_free(cbd_metrics *m);
/* One answered request: its route index, status (0: none was sent) and
 * time from its first byte to its completion. */
void cbd_metrics_request(cbd_metrics *m, size_t route, int status, double secs);
/* A cbd_job_event_fn; user is the cbd_metrics. */
void cbd_metrics_job_event(void *user, const cbd_job_row *row, double secs);

/* --------------------------------------------------------------- http.c */

typedef struct cbd_server cbd_server;

int cbd_server_start(const cbd_config *cfg, cbd_server **out, char *msg, size_t cap);
int cbd_server_port(const cbd_server *s);
int cbd_server_ready(cbd_server *s);
void cbd_server_stop(cbd_server *s);
/* Reads the token file again (SIGHUP); on an error the tokens in use stay.
 * 0 on success. */
int cbd_server_reload_tokens(cbd_server *s, char *msg, size_t cap);
/* "tokens", "loopback" (no tokens, loopback only) or "insecure" (no
 * tokens, --insecure-no-auth). */
const char *cbd_server_auth_mode(cbd_server *s);
/* A copy of the tenants of the token file (NULL without one; free with
 * cbd_tokens_free). */
cbd_tokens *cbd_server_tokens(cbd_server *s);

/* A request as handlers see it: copied out of libmicrohttpd on the first
 * callback so that offloaded handlers may run on another thread. */
#define CBD_MAX_KV 16
typedef struct cbd_kv {
    char *key, *value;
} cbd_kv;

typedef struct cbd_request {
    cbd_server *srv;
    unsigned long long rid;
    /* "req-<16 hex digits of a random per-start prefix>-<rid>": unique
     * across restarts; X-Request-Id, problem bodies and the log use it. */
    char id[48];
    char client[64];   /* the peer's address ("127.0.0.1", "::1"), "?" unknown */
    cbd_tenant tenant; /* who it acts for (the admin tenant without --tokens) */
    char method[16];
    char *path;
    char *params[4]; /* {x} captures in pattern order */
    int nparams;
    cbd_kv query[CBD_MAX_KV];
    int nquery;
    char *content_type, *if_none_match, *accept_encoding;
    char *range, *if_range, *if_modified_since;
    /* Body (routes with a body limit): a temp file, its size and hash. A
     * body sent with Content-Encoding zstd or gzip is decoded on arrival:
     * the file, size and hash are those of the decoded bytes. */
    char body_path[1100];
    long long body_size;
    char body_id[72];
} cbd_request;

#define CBD_MAX_HDR 12
typedef struct cbd_reply {
    int status;
    char ctype[96];
    char *body; /* malloc'ed */
    size_t len;
    void *stream; /* a prebuilt struct MHD_Response * (weights) */
    int nhdr;
    char hname[CBD_MAX_HDR][32];
    char hvalue[CBD_MAX_HDR][224];
} cbd_reply;

typedef void (*cbd_handler_fn)(cbd_request *rq, cbd_reply *rp, cbd_engine *eng);

/* OFFLOAD: runs on the upload pool (--upload-workers), or with HEAVY on the
 * deform pool (--request-workers), so uploads never queue behind deforms.
 * JSON: the body must be application/json (415 otherwise); without it any
 * type is taken except the three an HTML form sends (see http.c). PUBLIC:
 * answered without a token; ADMIN: an admin token only (403). */
enum {
    CBD_ROUTE_OFFLOAD = 1,
    CBD_ROUTE_JSON = 2,
    CBD_ROUTE_PUBLIC = 4,
    CBD_ROUTE_ADMIN = 8,
    CBD_ROUTE_HEAVY = 16
};
typedef struct cbd_route {
    const char *method;
    const char *pattern; /* "/v1/meshes/{id}" */
    cbd_handler_fn fn;
    size_t body_limit; /* 0: no body; SIZE_MAX: the configured max_body */
    int flags;
    /* The query parameters the handler reads, comma-separated ("limit,after");
     * NULL: none. Any other parameter is a 400 before the handler runs. */
    const char *params;
} cbd_route;

const cbd_route *cbd_routes(size_t *n);
/* POST /v1/warps (warp.c): an image warped by a 2D cage pair. */
void cbd_h_warp(cbd_request *rq, cbd_reply *rp, cbd_engine *eng);

/* ----------------------------------------------------------------- ui.c */

/* A file of the web viewer, embedded at build time (lib/tools/embed_files.c
 * writes the table, which ends with a NULL name). */
typedef struct cbd_static_file {
    const char *name; /* "app.js": the part of the path after /ui/ */
    const char *ctype;
    const unsigned char *data;
    size_t size;
    const char *etag; /* 16 hex digits of the bytes' FNV-1a 64 */
} cbd_static_file;
extern const cbd_static_file cbd_static_files[];

/* GET /ui (308 to /ui/), /ui/ (index.html) and /ui/{file}. */
void cbd_h_ui_redirect(cbd_request *rq, cbd_reply *rp, cbd_engine *eng);
void cbd_h_ui_index(cbd_request *rq, cbd_reply *rp, cbd_engine *eng);
void cbd_h_ui_file(cbd_request *rq, cbd_reply *rp, cbd_engine *eng);

const char *cbd_query(const cbd_request *rq, const char *key);
void cbd_reply_header(cbd_reply *rp, const char *name, const char *fmt, ...) CBD_PRINTF(3, 4);
/* Takes ownership of body (malloc'ed). */
void cbd_reply_body(cbd_reply *rp, int status, const char *ctype, char *body, size_t len);
/* RFC 9457 problem; slug names the type ("urn:cagebind:problem:<slug>"). */
void cbd_reply_problem(cbd_reply *rp, const cbd_request *rq, int status, const char *slug,
                       const char *fmt, ...) CBD_PRINTF(5, 6);
/* Problem object text (malloc'ed) for job errors and replies. */
char *cbd_problem_text(int status, const char *slug, const char *detail, const char *instance);
/* 1 when If-None-Match matches etag (an id, unquoted). */
int cbd_etag_matches(const cbd_request *rq, const char *etag);
/* 1 when the request may be answered 304 for a representation last
 * modified at mtime: If-Modified-Since is at or after it and the request
 * has no If-None-Match (which takes precedence, RFC 9110 13.1.3). */
int cbd_not_modified_since(const cbd_request *rq, time_t mtime);
/* Adds Last-Modified (an IMF-fixdate, RFC 9110 5.6.7). */
void cbd_reply_last_modified(cbd_reply *rp, time_t mtime);
/* The content coding to answer with from Accept-Encoding (RFC 9110
 * 12.5.3, q-values honoured): "zstd", "gzip", or NULL for identity. On
 * equal q the server prefers zstd. */
const char *cbd_pick_encoding(const char *accept_encoding);
/* The single byte range a Range header asks of a representation of size
 * bytes (RFC 9110 14.2): 1 with [*first, *last] (inclusive), 0 when the
 * request has none or it is to be ignored (another unit, several ranges,
 * bad syntax, an If-Range that does not match etag / mtime), -1 when it
 * cannot be satisfied (answer 416 with Content-Range: bytes / size). */
int cbd_byte_range(const cbd_request *rq, uint64_t size, const char *etag, time_t mtime,
                   uint64_t *first, uint64_t *last);

/* Accessors for handlers. */
cbd_store *cbd_server_store(cbd_server *s);
cbd_jobs *cbd_server_jobs(cbd_server *s);
cbd_wcache *cbd_server_wcache(cbd_server *s);
const cbd_config *cbd_server_config(cbd_server *s);
cbd_metrics *cbd_server_metrics(cbd_server *s);
/* The bind engine in use (cbd_engine_status_of its data directory's
 * cl-cache); "cpu" and no fallback before any worker created one. */
void cbd_server_engine(cbd_server *s, cbd_engine_status *out);
/* The request pools' load and the connections cut at --request-timeout. */
typedef struct cbd_transport_info {
    size_t deform_queued, deform_running, upload_queued, upload_running;
    unsigned long long request_timeouts;
    size_t connections; /* open now */
    int tls;
} cbd_transport_info;
void cbd_server_transport(cbd_server *s, cbd_transport_info *out);
/* The Prometheus text of /metrics (malloc'ed; NULL when out of memory). */
char *cbd_server_metrics_text(cbd_server *s);
const char *cbd_server_openapi(cbd_server *s); /* NULL when not found */

/* ------------------------------------------------------------ problem.c */

/* The HTTP status of a job failure: the daemon's fault (500), the store's
 * space (507) or the inputs', which the client may change (422). */
int cbd_job_failure_status(cbd_job_failure f, cb_result r);
/* The problem object text of a failed job (malloc'ed); NULL when the job
 * has no failure or memory ran out. */
char *cbd_job_problem_text(const cbd_job_row *j);

#endif
