/* Bind jobs: one FIFO of job ids per tenant, served round-robin (the
 * tenant after the one served last, in name order) by worker threads, each
 * owning an engine, so that one tenant's full queue does not starve
 * another's. The store is the truth (state, timestamps, errors); live progress
 * and cancel flags sit in per-worker slots under one mutex. A job that is
 * running when the daemon stops is interrupted through its progress
 * callback and left queued, so the next start runs it again. */
#define _GNU_SOURCE /* sync_file_range */
#include "cbd.h"

#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <openssl/evp.h>
#include <openssl/rand.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

typedef struct slot {
    cbd_jobs *jobs;
    int active;
    char id[48];
    char stage[32];
    long long done, total;
    /* For the estimate of the time left (cbd_mono): the first and the
     * latest progress report of the stage, and the count done at the first. */
    double t_first, t_last;
    long long done_first;
    int cancel;
    pthread_t thread;
} slot;

typedef struct qentry {
    char id[48];
    char tenant[64];
} qentry;

struct cbd_jobs {
    cbd_store *store;
    cbd_jobs_limits lim;
    char engine[16];
    cbd_job_event_fn on_event;
    void *on_event_user;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    qentry *queue; /* every tenant's, in submission order */
    size_t qlen, qcap;
    char last_tenant[64]; /* served last */
    int stopping, paused;
    int nworkers, nready, nstarted;
    slot *slots;
};

void cbd_new_job_id(char out[48])
{
    unsigned char r[12];
    if (RAND_bytes(r, sizeof r) != 1) {
        /* Fall back on time and address entropy; ids need uniqueness only. */
        double t = cbd_mono() * 1e9;
        unsigned long long x = (unsigned long long)t ^ (unsigned long long)(uintptr_t)out;
        for (int i = 0; i < 12; i++)
            r[i] = (unsigned char)(x >> (8 * (i % 8))) ^ (unsigned char)i;
    }
    int n = snprintf(out, 48, "job-");
    for (int i = 0; i < 12; i++) n += snprintf(out + n, (size_t)(48 - n), "%02x", r[i]);
}

unsigned cbd_read_skip(int is_cage)
{
    /* Models keep fanned quads, as the CLI reads them: their triangles do not
     * depend on the positions, so a deformed model measures against its rest
     * pose triangle for triangle. Cages take the shorter-diagonal rule. */
    return CB_READ_SKIP_ATTRIBUTES | (is_cage ? 0u : CB_READ_SKIP_FACES | CB_READ_FAN_QUADS);
}

cb_result cbd_load_mesh(cbd_store *s, const char *id, int is_cage, size_t max_vertices,
                        cb_mesh *out, cb_error *err)
{
    cb_cage_report rep;
    return cbd_load_mesh_opt(s, id, is_cage, max_vertices, cbd_read_skip(is_cage), out, &rep,
                             err);
}

cb_result cbd_load_mesh_opt(cbd_store *s, const char *id, int is_cage, size_t max_vertices,
                            unsigned skip, cb_mesh *out, cb_cage_report *rep, cb_error *err)
{
    char path[1200];
    void *data;
    size_t size;
    memset(out, 0, sizeof *out);
    cbd_store_blob_path(s, id, path, sizeof path);
    if (cbd_map_file(path, &data, &size)) {
        if (err) {
            memset(err, 0, sizeof *err);
            err->code = CB_ERR_IO;
            snprintf(err->message, sizeof err->message, "blob of %s is missing", id);
        }
        return CB_ERR_IO;
    }
    cb_read_options ro;
    memset(&ro, 0, sizeof ro);
    ro.max_vertices = max_vertices;
    ro.skip = skip;
    cb_result r = cb_mesh_read_memory(data, size, CB_FMT_AUTO, id, &ro, out, err);
    cbd_unmap_file(data, size);
    if (r == CB_OK && is_cage) {
        r = cb_cage_check(out, NULL, rep, err);
        if (r != CB_OK) cb_mesh_free(out);
    }
    return r;
}

/* ------------------------------------------------------------------ queue */

static int queue_push(cbd_jobs *j, const char *id, const char *tenant)
{
    if (j->qlen == j->qcap) {
        size_t cap = j->qcap ? 2 * j->qcap : 16;
        qentry *q = realloc(j->queue, cap * sizeof *q);
        if (!q) return -1;
        j->queue = q;
        j->qcap = cap;
    }
    snprintf(j->queue[j->qlen].id, sizeof j->queue[0].id, "%s", id);
    snprintf(j->queue[j->qlen].tenant, sizeof j->queue[0].tenant, "%s",
             tenant && tenant[0] ? tenant : CBD_ADMIN_TENANT);
    j->qlen++;
    return 0;
}

/* The entry to serve next: the oldest of the first tenant after the one
 * served last (names in byte order, wrapping around). Caller holds mu and
 * has qlen > 0. */
static size_t queue_next(const cbd_jobs *j)
{
    size_t after = SIZE_MAX, first = 0;
    for (size_t i = 0; i < j->qlen; i++) {
        const char *t = j->queue[i].tenant;
        if (strcmp(t, j->queue[first].tenant) < 0) first = i;
        if (strcmp(t, j->last_tenant) > 0 &&
            (after == SIZE_MAX || strcmp(t, j->queue[after].tenant) < 0))
            after = i;
    }
    return after != SIZE_MAX ? after : first;
}

static int queue_remove(cbd_jobs *j, const char *id)
{
    for (size_t i = 0; i < j->qlen; i++)
        if (strcmp(j->queue[i].id, id) == 0) {
            memmove(&j->queue[i], &j->queue[i + 1], (j->qlen - i - 1) * sizeof j->queue[0]);
            j->qlen--;
            return 1;
        }
    return 0;
}

/* ----------------------------------------------------------------- worker */

static int on_progress(void *user, const char *stage, size_t done, size_t total)
{
    slot *sl = user;
    double now = cbd_mono();
    pthread_mutex_lock(&sl->jobs->mu);
    /* A new stage, or a count that went back (a CPU fallback starts over),
     * starts a new rate measurement. */
    if (sl->t_first == 0 || strcmp(sl->stage, stage ? stage : "") != 0 ||
        (long long)done < sl->done) {
        sl->t_first = now;
        sl->done_first = (long long)done;
    }
    sl->t_last = now;
    snprintf(sl->stage, sizeof sl->stage, "%s", stage ? stage : "");
    sl->done = (long long)done;
    sl->total = (long long)total;
    int stop = sl->cancel || sl->jobs->stopping;
    pthread_mutex_unlock(&sl->jobs->mu);
    return stop;
}

/* Records why the job failed: what kind of step, the engine's code and a
 * message that says what was being done. problem.c renders them. */
static void set_error(cbd_job_row *row, cbd_job_failure failure, cb_result result,
                      const cb_error *err, const char *what)
{
    char detail[900];
    char buf[800] = "";
    if (err) cb_error_format(err, buf, sizeof buf);
    snprintf(detail, sizeof detail, "%s: %s", what, buf);
    row->failure = failure;
    row->result = result;
    free(row->message);
    row->message = strdup(detail);
}

/* The weights blob as the bind streams it: a temp file written row chunk
 * by row chunk in the binding's dtype (header first), its SHA-256 computed
 * on the way (the blob's id, which the store checks against the bytes).
 * The commit makes it durable: one fsync, then the rename. */
typedef struct blob_sink {
    cbd_store *store;
    char tmp[1200]; /* "" until begin */
    int fd;
    EVP_MD_CTX *ctx;
    cb_weights shape; /* no data */
    size_t esize;
    long long size, data_offset;
    long long flushed; /* bytes handed to writeback so far */
    int nospace;       /* a write found the disk full */
} blob_sink;

/* Writeback starts every WRITEBACK_STEP bytes while the bind computes, so
 * that the final fsync waits for the last step only instead of the whole
 * blob. */
#define WRITEBACK_STEP (32ll << 20)

static cb_result blob_fail(blob_sink *b, cb_error *err, const char *what)
{
    if (errno == ENOSPC || errno == EDQUOT) {
        b->nospace = 1;
        cbd_store_note_full(b->store, errno);
    }
    if (err) {
        memset(err, 0, sizeof *err);
        err->code = CB_ERR_IO;
        snprintf(err->message, sizeof err->message, "%s: %s", what, strerror(errno));
    }
    return CB_ERR_IO;
}

static int write_all(int fd, const void *data, size_t n)
{
    const char *p = data;
    while (n) {
        ssize_t w = write(fd, p, n);
        if (w < 0 && errno == EINTR) continue;
        if (w <= 0) return -1;
        p += w;
        n -= (size_t)w;
    }
    return 0;
}

/* Drops what was written (a cancel, a failure, or a retry starting over). */
static void blob_sink_discard(blob_sink *b)
{
    if (b->fd >= 0) close(b->fd);
    b->fd = -1;
    if (b->tmp[0]) unlink(b->tmp);
    b->tmp[0] = 0;
}

static cb_result blob_begin(void *user, const cb_weights *shape, cb_error *err)
{
    blob_sink *b = user;
    char hdr[256];
    size_t hlen = 0, dims[2] = {shape->npoints, shape->ncols};
    blob_sink_discard(b); /* a bind retried on the CPU starts over */
    b->shape = *shape;
    b->esize = b->shape.dtype == CB_DTYPE_F32 ? sizeof(float) : sizeof(double);
    if (!b->ctx) b->ctx = EVP_MD_CTX_new();
    if (!b->ctx || EVP_DigestInit_ex(b->ctx, EVP_sha256(), NULL) != 1) {
        errno = ENOMEM;
        return blob_fail(b, err, "hashing the weights");
    }
    cb_result r = cb_npy_header(b->shape.dtype, dims, 2, hdr, sizeof hdr, &hlen);
    if (r != CB_OK) return blob_fail(b, err, "the weights' .npy header");
    b->fd = cbd_store_temp(b->store, b->tmp, sizeof b->tmp);
    if (b->fd < 0) {
        b->tmp[0] = 0;
        return blob_fail(b, err, "creating the weights blob");
    }
    if (write_all(b->fd, hdr, hlen)) return blob_fail(b, err, "writing the weights blob");
    EVP_DigestUpdate(b->ctx, hdr, hlen);
    b->data_offset = (long long)hlen;
    b->size = (long long)hlen;
    b->flushed = 0;
    return CB_OK;
}

static cb_result blob_rows(void *user, size_t first, size_t count, const void *data,
                           cb_error *err)
{
    (void)first;
    blob_sink *b = user;
    size_t n = count * b->shape.ncols * b->esize;
    if (b->fd < 0 || write_all(b->fd, data, n))
        return blob_fail(b, err, "writing the weights blob");
    EVP_DigestUpdate(b->ctx, data, n);
    b->size += (long long)n;
#ifdef SYNC_FILE_RANGE_WRITE
    if (b->size - b->flushed >= WRITEBACK_STEP) {
        sync_file_range(b->fd, b->flushed, b->size - b->flushed, SYNC_FILE_RANGE_WRITE);
        b->flushed = b->size;
    }
#endif
    return CB_OK;
}

/* Closes the written blob and names it by its hash (id); the caller
 * commits it with the binding row. 0 on success. */
static int blob_finish(blob_sink *b, char id[72])
{
    unsigned char md[32];
    unsigned mdlen = 0;
    if (b->fd < 0 || EVP_DigestFinal_ex(b->ctx, md, &mdlen) != 1) return -1;
    int rc = close(b->fd);
    b->fd = -1;
    if (rc) return -1;
    int n = snprintf(id, 72, "sha256:");
    for (unsigned i = 0; i < mdlen; i++) n += snprintf(id + n, (size_t)(72 - n), "%02x", md[i]);
    return 0;
}

/* ---------------------------------------------------------------- run_job */

/* Marks a queued job running; 0 when it is not to run (not queued, or
 * canceled before it started: recorded). */
static int job_begin(cbd_jobs *jobs, slot *sl, cbd_engine *eng, cbd_job_row *row,
                     cb_precision prec)
{
    cbd_store *store = jobs->store;
    if (strcmp(row->state, "queued") != 0) return 0;
    pthread_mutex_lock(&jobs->mu);
    int canceled = sl->cancel;
    pthread_mutex_unlock(&jobs->mu);
    if (canceled) {
        snprintf(row->state, sizeof row->state, "canceled");
        row->finished = cbd_now();
        cbd_store_job_update(store, row);
        return 0;
    }
    snprintf(row->state, sizeof row->state, "running");
    snprintf(row->stage, sizeof row->stage, "load");
    snprintf(row->device, sizeof row->device, "%s", cbd_engine_device(eng, prec));
    row->started = cbd_now();
    cbd_store_job_update(store, row);
    cbd_log(CBD_LOG_INFO, "msg=\"job started\" job=%s binding=%s device=\"%s\"", row->id,
            row->binding, row->device);
    if (jobs->on_event)
        jobs->on_event(
            jobs->on_event_user, row,
            row->created > 0 && row->started > row->created ? row->started - row->created : 0);
    return 1;
}

/* Binds with the job's method and stored params (api.c validated them and
 * filled the defaults; an odd key can only come from an old store row and
 * keeps its default). */
static cb_result job_bind(cbd_engine *eng, slot *sl, cbd_job_row *row, cb_precision prec,
                          const cb_mesh *mesh, const cb_mesh *cage, const cb_row_sink *sink,
                          cb_bind_reports *reports, cb_error *err)
{
    cb_method_params p;
    cb_result r = cb_method_params_from_json(&p, cb_method_from_name(row->method), row->params,
                                             CB_PARAMS_LENIENT, err);
    if (r == CB_OK)
        r = cbd_engine_bind_stream(eng, cage, mesh->verts, mesh->nverts, &p, prec, on_progress,
                                   sl, sink, reports, err);
    snprintf(row->device, sizeof row->device, "%s", cbd_engine_last_device(eng));
    return r;
}

/* A bind stopped through its progress callback: canceled, or the daemon
 * stopping (the job is queued again for the next start). */
static void job_interrupted(cbd_jobs *jobs, slot *sl, cbd_job_row *row)
{
    pthread_mutex_lock(&jobs->mu);
    int canceled = sl->cancel;
    pthread_mutex_unlock(&jobs->mu);
    if (canceled) {
        snprintf(row->state, sizeof row->state, "canceled");
        row->finished = cbd_now();
    } else { /* daemon stopping: run again after the next start */
        snprintf(row->state, sizeof row->state, "queued");
        row->started = 0;
        row->stage[0] = 0;
        row->done = row->total = 0;
    }
    cbd_store_job_update(jobs->store, row);
    cbd_log(CBD_LOG_INFO, "msg=\"job %s\" job=%s", canceled ? "canceled" : "interrupted",
            row->id);
}

/* The binding's metadata: ids, counts, params, quality and the method's
 * report (NULL on OOM). */
static json_t *binding_meta(const cbd_job_row *row, const cbd_binding_row *b, long long size,
                            const cb_quality *q, const cb_bind_reports *reports,
                            const char *engine)
{
    char *qjson = cb_quality_json(q);
    json_t *params = json_loads(row->params ? row->params : "{}", 0, NULL);
    char created[32];
    cbd_rfc3339(cbd_now(), created);
    json_t *qobj = qjson ? json_loads(qjson, 0, NULL) : NULL;
    free(qjson);
    json_t *meta = json_pack(
        "{s:s, s:s, s:s, s:s, s:s, s:o, s:s, s:s, s:i, s:s, s:I, s:I, s:I, s:I, s:s,"
        " s:{s:s, s:s, s:I}, s:o, s:s, s:s}",
        "id", b->id, "mesh", b->mesh, "cage", b->cage, "method", row->method, "precision",
        row->precision, "params", params ? params : json_null(), "engine", engine, "version",
        CB_VERSION, "weights_version", CB_WEIGHTS_VERSION, "device", row->device, "points",
        (json_int_t)b->npoints, "columns", (json_int_t)b->ncols, "phi", (json_int_t)b->nphi,
        "psi", (json_int_t)b->npsi, "weights_blob", b->weights, "weights", "stored_dtype",
        b->dtype == CB_DTYPE_F32 ? "f32" : "f64", "href", "", "bytes", (json_int_t)size,
        "quality", qobj ? qobj : json_null(), "created", created, "job", row->id);
    if (!meta) return NULL;
    /* Harmonic and imvc say how the bind went: the report's own object. */
    if (reports->method == CB_METHOD_HARMONIC || reports->method == CB_METHOD_IMVC) {
        char *rt = cb_bind_report_json(NULL, reports, NULL);
        json_t *ro = rt ? json_loads(rt, 0, NULL) : NULL;
        free(rt);
        json_t *rep = json_object_get(ro, cb_method_name(reports->method));
        if (rep) json_object_set(meta, "report", rep);
        json_decref(ro);
    }
    json_object_set_new(meta, "triangulation", json_string(CB_TRIANGULATION_RULE));
    char href[160];
    snprintf(href, sizeof href, "/v1/bindings/%s/weights", b->id);
    json_object_set_new(json_object_get(meta, "weights"), "href", json_string(href));
    return meta;
}

/* Names the streamed blob and records the binding with its metadata; on
 * failure err says what could not be stored. The blob's temp file is
 * gone once committed (bs->tmp then ""). */
static int job_store(cbd_jobs *jobs, const cbd_job_row *row, blob_sink *bs, const cb_quality *q,
                     const cb_bind_reports *reports, const char *engine, cb_error *err)
{
    cbd_store *store = jobs->store;
    cbd_binding_row b;
    memset(&b, 0, sizeof b);
    memset(err, 0, sizeof *err);
    if (blob_finish(bs, b.weights)) {
        snprintf(err->message, sizeof err->message, "cannot write the weights blob");
        return -1;
    }
    const cb_weights *w = &bs->shape;
    snprintf(b.id, sizeof b.id, "%s", row->binding);
    snprintf(b.mesh, sizeof b.mesh, "%s", row->mesh);
    snprintf(b.cage, sizeof b.cage, "%s", row->cage);
    b.npoints = (long long)w->npoints;
    b.ncols = (long long)w->ncols;
    b.nphi = (long long)w->nphi;
    b.npsi = (long long)w->npsi;
    b.data_offset = bs->data_offset;
    b.dtype = w->dtype;
    json_t *meta = binding_meta(row, &b, bs->size, q, reports, engine);
    b.meta = meta ? json_dumps(meta, JSON_COMPACT) : NULL;
    json_decref(meta);
    /* Blob and row in one step: a concurrent delete of another binding
     * with byte-identical weights cannot unlink the blob in between. */
    if (!b.meta || cbd_store_commit_binding(store, bs->tmp, bs->size, &b)) {
        free(b.meta);
        snprintf(err->message, sizeof err->message, "cannot record the binding");
        return -1;
    }
    free(b.meta);
    bs->tmp[0] = 0; /* renamed into the store (or dropped as a duplicate) */
    return 0;
}

static void run_job(cbd_jobs *jobs, slot *sl, cbd_engine *eng)
{
    cbd_store *store = jobs->store;
    cbd_job_row row;
    cb_mesh mesh, cage;
    cb_error err;
    cb_bind_reports reports;
    cb_quality q;
    blob_sink bs; /* weights written, not yet committed */
    memset(&mesh, 0, sizeof mesh);
    memset(&cage, 0, sizeof cage);
    memset(&q, 0, sizeof q);
    memset(&bs, 0, sizeof bs);
    bs.store = store;
    bs.fd = -1;
    memset(&err, 0, sizeof err);
    memset(&reports, 0, sizeof reports);
    if (cbd_store_job_get(store, sl->id, &row) != 1) return;
    double t0 = cbd_mono();
    cb_precision prec = strcmp(row.precision, "fp32") == 0 ? CB_PREC_FP32 : CB_PREC_FP64;
    if (!job_begin(jobs, sl, eng, &row, prec)) goto cleanup;
    /* Another tenant's job made the binding meanwhile: this one is done. */
    cbd_binding_row have;
    int exists = cbd_store_binding_get(store, row.binding, &have);
    cbd_binding_row_free(&have);
    if (exists == 1) {
        if (cbd_store_owner_add(store, "binding", row.binding, row.tenant)) {
            memset(&err, 0, sizeof err);
            snprintf(err.message, sizeof err.message, "cannot record the binding's owner");
            set_error(&row, CBD_JOB_STORE_FAILED, CB_ERR_IO, &err, "storing");
            goto failed;
        }
        goto succeeded;
    }

    cb_result r = cbd_load_mesh(store, row.mesh, 0, jobs->lim.max_vertices, &mesh, &err);
    if (r != CB_OK) {
        set_error(&row, CBD_JOB_MESH_UNREADABLE, r, &err, "reading the mesh");
        goto failed;
    }
    r = cbd_load_mesh(store, row.cage, 1, jobs->lim.max_cage_vertices, &cage, &err);
    if (r != CB_OK) {
        set_error(&row, CBD_JOB_CAGE_UNREADABLE, r, &err, "reading the cage");
        goto failed;
    }
    /* The quality is that of the values as stored (the sink's rows). */
    cb_row_sink sink = {blob_begin, blob_rows, &bs,
                        prec == CB_PREC_FP32 ? CB_DTYPE_F32 : CB_DTYPE_F64, &q};
    r = job_bind(eng, sl, &row, prec, &mesh, &cage, &sink, &reports, &err);
    if (r != CB_OK) blob_sink_discard(&bs); /* gone before the job says it ended */
    if (r == CB_ERR_CANCELED) {
        job_interrupted(jobs, sl, &row);
        goto cleanup;
    }
    if (r != CB_OK && bs.nospace) {
        set_error(&row, CBD_JOB_NO_SPACE, r, &err, "writing the weights: the disk is full");
        goto failed;
    }
    if (r != CB_OK) {
        set_error(&row, CBD_JOB_BIND_FAILED, r, &err, "binding");
        goto failed;
    }

    if (job_store(jobs, &row, &bs, &q, &reports, cbd_engine_last_engine(eng), &err) ||
        cbd_store_owner_add(store, "binding", row.binding, row.tenant)) {
        int full = bs.nospace || cbd_store_full(store);
        set_error(&row, full ? CBD_JOB_NO_SPACE : CBD_JOB_STORE_FAILED, CB_ERR_IO, &err,
                  full ? "storing: the disk is full" : "storing");
        goto failed;
    }
    row.done = row.total = (long long)mesh.nverts;
succeeded:
    snprintf(row.state, sizeof row.state, "succeeded");
    snprintf(row.stage, sizeof row.stage, "done");
    row.finished = cbd_now();
    cbd_store_job_update(store, &row);
    cbd_log(CBD_LOG_INFO, "msg=\"job succeeded\" job=%s seconds=%.3f", row.id, cbd_mono() - t0);
    goto cleanup;

failed:
    blob_sink_discard(&bs);
    snprintf(row.state, sizeof row.state, "failed");
    row.finished = cbd_now();
    cbd_store_job_update(store, &row);
    cbd_log(CBD_LOG_WARN, "msg=\"job failed\" job=%s failure=%d result=%d error=\"%s\"", row.id,
            (int)row.failure, (int)row.result, row.message ? row.message : "");
cleanup:
    if (jobs->on_event && strcmp(row.state, "queued") != 0)
        jobs->on_event(jobs->on_event_user, &row, cbd_mono() - t0);
    blob_sink_discard(&bs); /* nothing left when committed */
    EVP_MD_CTX_free(bs.ctx);
    cb_mesh_free(&mesh);
    cb_mesh_free(&cage);
    cbd_job_row_free(&row);
}

static void *worker_main(void *arg)
{
    slot *sl = arg;
    cbd_jobs *jobs = sl->jobs;
    char cache[1200];
    snprintf(cache, sizeof cache, "%s/cl-cache", cbd_store_dir(jobs->store));
    cbd_engine *eng = cbd_engine_create(jobs->engine, cache);
    pthread_mutex_lock(&jobs->mu);
    jobs->nready++;
    pthread_mutex_unlock(&jobs->mu);
    if (!eng) {
        cbd_log(CBD_LOG_ERROR, "msg=\"worker has no engine (out of memory)\"");
        return NULL;
    }
    for (;;) {
        pthread_mutex_lock(&jobs->mu);
        while (!jobs->stopping && (jobs->qlen == 0 || jobs->paused))
            pthread_cond_wait(&jobs->cv, &jobs->mu);
        if (jobs->stopping) {
            pthread_mutex_unlock(&jobs->mu);
            break;
        }
        size_t next = queue_next(jobs);
        snprintf(sl->id, sizeof sl->id, "%s", jobs->queue[next].id);
        snprintf(jobs->last_tenant, sizeof jobs->last_tenant, "%s", jobs->queue[next].tenant);
        queue_remove(jobs, sl->id);
        sl->active = 1;
        sl->cancel = 0;
        sl->stage[0] = 0;
        sl->done = sl->total = 0;
        sl->t_first = sl->t_last = 0;
        sl->done_first = 0;
        pthread_mutex_unlock(&jobs->mu);
        run_job(jobs, sl, eng);
        pthread_mutex_lock(&jobs->mu);
        sl->active = 0;
        pthread_mutex_unlock(&jobs->mu);
    }
    cbd_engine_free(eng);
    return NULL;
}

cbd_jobs *cbd_jobs_start(cbd_store *store, int workers, const char *engine,
                         const cbd_jobs_limits *lim, cbd_job_event_fn on_event, void *user)
{
    cbd_jobs *j = calloc(1, sizeof *j);
    char(*ids)[48] = NULL;
    int nids = 0;
    if (!j) return NULL;
    j->store = store;
    j->lim = *lim;
    snprintf(j->engine, sizeof j->engine, "%s", engine);
    j->on_event = on_event;
    j->on_event_user = user;
    pthread_mutex_init(&j->mu, NULL);
    pthread_cond_init(&j->cv, NULL);
    j->slots = calloc((size_t)workers, sizeof *j->slots);
    if (!j->slots || cbd_store_jobs_recover(store, &ids, &nids)) {
        cbd_jobs_stop(j);
        return NULL;
    }
    for (int i = 0; i < nids; i++) {
        cbd_job_row row;
        int have = cbd_store_job_get(store, ids[i], &row);
        int bad = have < 0 || queue_push(j, ids[i], have == 1 ? row.tenant : NULL);
        cbd_job_row_free(&row);
        if (bad) {
            free(ids);
            cbd_jobs_stop(j);
            return NULL;
        }
    }
    if (nids) cbd_log(CBD_LOG_INFO, "msg=\"recovered jobs\" queued=%d", nids);
    free(ids);
    j->nworkers = workers;
    for (int i = 0; i < workers; i++) {
        j->slots[i].jobs = j;
        if (pthread_create(&j->slots[i].thread, NULL, worker_main, &j->slots[i])) {
            cbd_jobs_stop(j);
            return NULL;
        }
        j->nstarted++;
    }
    return j;
}

void cbd_jobs_interrupt(cbd_jobs *j)
{
    if (!j) return;
    pthread_mutex_lock(&j->mu);
    j->stopping = 1;
    pthread_cond_broadcast(&j->cv);
    pthread_mutex_unlock(&j->mu);
}

void cbd_jobs_stop(cbd_jobs *j)
{
    if (!j) return;
    pthread_mutex_lock(&j->mu);
    j->stopping = 1;
    pthread_cond_broadcast(&j->cv);
    pthread_mutex_unlock(&j->mu);
    for (int i = 0; i < j->nstarted; i++) pthread_join(j->slots[i].thread, NULL);
    free(j->slots);
    free(j->queue);
    pthread_cond_destroy(&j->cv);
    pthread_mutex_destroy(&j->mu);
    free(j);
}

int cbd_jobs_ready(cbd_jobs *j)
{
    pthread_mutex_lock(&j->mu);
    int r = j->nready == j->nworkers;
    pthread_mutex_unlock(&j->mu);
    return r;
}

size_t cbd_jobs_running(cbd_jobs *j)
{
    size_t n = 0;
    pthread_mutex_lock(&j->mu);
    for (int i = 0; i < j->nworkers; i++) n += j->slots[i].active != 0;
    pthread_mutex_unlock(&j->mu);
    return n;
}

size_t cbd_jobs_queue_length(cbd_jobs *j)
{
    pthread_mutex_lock(&j->mu);
    size_t n = j->qlen;
    pthread_mutex_unlock(&j->mu);
    return n;
}

int cbd_jobs_submit(cbd_jobs *jobs, const cbd_job_row *req, int refused, cbd_job_row *out)
{
    cbd_tenant admin;
    cbd_tenant_admin(&admin);
    return cbd_jobs_submit_for(jobs, req, refused, &admin, out);
}

/* The tenant's queued and running jobs; -1 on error. Caller holds mu. */
static long long active_jobs(cbd_jobs *jobs, const char *tenant)
{
    cbd_usage u;
    if (cbd_store_usage(jobs->store, tenant, &u)) return -1;
    return u.queued + u.running;
}

int cbd_jobs_submit_for(cbd_jobs *jobs, const cbd_job_row *req, int refused,
                        const cbd_tenant *who, cbd_job_row *out)
{
    memset(out, 0, sizeof *out);
    int rc = CBD_SUBMIT_ERROR;
    cbd_binding_row b;
    pthread_mutex_lock(&jobs->mu);
    /* An admin finds every tenant's jobs and bindings, as a daemon without
     * tokens always did; a user only its own. */
    int have_job = who->admin
                       ? cbd_store_job_latest_for_binding(jobs->store, req->binding, out)
                       : cbd_store_job_latest_of(jobs->store, req->binding, who->name, out);
    int have_binding = cbd_store_binding_get(jobs->store, req->binding, &b);
    cbd_binding_row_free(&b);
    int owned = have_binding == 1 && !who->admin
                    ? cbd_store_owns(jobs->store, "binding", req->binding, who->name)
                    : have_binding;
    if (have_job < 0 || have_binding < 0 || owned < 0) goto done;
    if (owned == 1) {
        if (have_job == 0) snprintf(out->binding, sizeof out->binding, "%s", req->binding);
        rc = CBD_SUBMIT_DONE;
        goto done;
    }
    if (have_job == 1 &&
        (strcmp(out->state, "queued") == 0 || strcmp(out->state, "running") == 0)) {
        rc = CBD_SUBMIT_EXISTING;
        goto done;
    }
    cbd_job_row_free(out);
    memset(out, 0, sizeof *out);
    if (refused) {
        rc = CBD_SUBMIT_REFUSED;
        goto done;
    }
    long long active = who->quota_jobs > 0 ? active_jobs(jobs, who->name) : 0;
    if (active < 0) goto done;
    if (who->quota_jobs > 0 && active >= who->quota_jobs) {
        rc = CBD_SUBMIT_QUOTA;
        goto done;
    }
    if (have_binding == 0 && jobs->qlen >= jobs->lim.max_queue) {
        rc = CBD_SUBMIT_FULL;
        goto done;
    }
    *out = *req;
    out->params = strdup(req->params ? req->params : "{}");
    out->message = NULL;
    cbd_new_job_id(out->id);
    snprintf(out->tenant, sizeof out->tenant, "%s", who->name);
    out->created = cbd_now();
    if (have_binding == 1) {
        /* Another tenant's binding: this tenant's own job, done at once,
         * answered as any new job is, so nothing tells that it existed. */
        snprintf(out->state, sizeof out->state, "succeeded");
        snprintf(out->stage, sizeof out->stage, "done");
        out->started = out->finished = out->created;
        if (!out->params || cbd_store_job_insert(jobs->store, out) ||
            cbd_store_owner_add(jobs->store, "binding", req->binding, who->name))
            goto done;
        rc = CBD_SUBMIT_NEW;
        goto done;
    }
    snprintf(out->state, sizeof out->state, "queued");
    if (!out->params || cbd_store_job_insert(jobs->store, out) ||
        queue_push(jobs, out->id, who->name))
        goto done;
    pthread_cond_signal(&jobs->cv);
    rc = CBD_SUBMIT_NEW;
done:
    pthread_mutex_unlock(&jobs->mu);
    return rc;
}

void cbd_jobs_pause(cbd_jobs *jobs, int paused)
{
    pthread_mutex_lock(&jobs->mu);
    jobs->paused = paused;
    pthread_cond_broadcast(&jobs->cv);
    pthread_mutex_unlock(&jobs->mu);
}

/* Seconds left in the slot's stage at the rate measured between its first
 * and its latest progress report; -1 until there are two. (The time from
 * taking the job to the first report would count the loading of the mesh
 * as work: on 120k points it made the first estimate 6x too long.) */
static double slot_eta(const slot *sl, double now)
{
    if (sl->total <= 0 || sl->done <= sl->done_first || sl->t_last <= sl->t_first) return -1;
    long long left = sl->total > sl->done ? sl->total - sl->done : 0;
    double rate = (double)(sl->done - sl->done_first) / (sl->t_last - sl->t_first);
    double eta = (double)left / rate - (now - sl->t_last);
    return eta > 0 ? eta : 0;
}

void cbd_jobs_overlay(cbd_jobs *jobs, cbd_job_row *row, int *cancel_requested)
{
    *cancel_requested = 0;
    row->eta_s = -1;
    double now = cbd_mono();
    pthread_mutex_lock(&jobs->mu);
    for (int i = 0; i < jobs->nworkers; i++) {
        slot *sl = &jobs->slots[i];
        if (sl->active && strcmp(sl->id, row->id) == 0) {
            if (strcmp(row->state, "running") == 0 && sl->total > 0) {
                snprintf(row->stage, sizeof row->stage, "%s", sl->stage);
                row->done = sl->done;
                row->total = sl->total;
                row->eta_s = slot_eta(sl, now);
            }
            *cancel_requested = sl->cancel;
        }
    }
    pthread_mutex_unlock(&jobs->mu);
}

int cbd_jobs_cancel(cbd_jobs *jobs, const char *id)
{
    cbd_job_row row;
    int rc = -1;
    pthread_mutex_lock(&jobs->mu);
    if (cbd_store_job_get(jobs->store, id, &row) != 1) goto done;
    if (strcmp(row.state, "queued") == 0 && queue_remove(jobs, id)) {
        snprintf(row.state, sizeof row.state, "canceled");
        row.finished = cbd_now();
        rc = cbd_store_job_update(jobs->store, &row) ? -1 : 0;
        goto done;
    }
    if (strcmp(row.state, "queued") == 0 || strcmp(row.state, "running") == 0) {
        for (int i = 0; i < jobs->nworkers; i++)
            if (jobs->slots[i].active && strcmp(jobs->slots[i].id, id) == 0) {
                jobs->slots[i].cancel = 1;
                rc = 1;
            }
        goto done;
    }
    rc = 2;
done:
    pthread_mutex_unlock(&jobs->mu);
    cbd_job_row_free(&row);
    return rc;
}
