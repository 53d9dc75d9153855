/* The store: content-addressed blobs (DIR/blobs/sha256/<hex>) and a SQLite
 * database in WAL mode (DIR/cagebind.db) with the meshes, cages, bindings
 * and jobs tables. One connection, serialized by a mutex: every call is a
 * short statement, so a connection per thread would buy nothing. Blobs are
 * written to DIR/tmp, fsync'ed, then renamed, so a blob path either does not
 * exist or holds complete content. */
#include "cbd.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

struct cbd_store {
    char dir[1024];
    sqlite3 *db;
    pthread_mutex_t mu;
};

/* ------------------------------------------------------------- migrations
 *
 * PRAGMA user_version is the number of steps a store has been through; at
 * open the missing steps run in order in one transaction. A step, once
 * released, never changes: a new column or table is a new step at the end,
 * tested on a store written by the release before it. */

/* Version 1: the tables as the releases before versions made them; they
 * left user_version 0. */
static const char schema_v1[] =
    "CREATE TABLE IF NOT EXISTS blobs(id TEXT PRIMARY KEY, size INTEGER NOT NULL);"
    "CREATE TABLE IF NOT EXISTS meshes(id TEXT PRIMARY KEY, ctype TEXT,"
    " summary TEXT NOT NULL, created REAL);"
    "CREATE TABLE IF NOT EXISTS cages(id TEXT PRIMARY KEY, ctype TEXT,"
    " summary TEXT NOT NULL, created REAL);"
    "CREATE TABLE IF NOT EXISTS bindings(id TEXT PRIMARY KEY, mesh TEXT NOT NULL,"
    " cage TEXT NOT NULL, weights TEXT NOT NULL, npoints INTEGER, ncols INTEGER,"
    " nphi INTEGER, npsi INTEGER, data_offset INTEGER, meta TEXT NOT NULL, created REAL);"
    "CREATE TABLE IF NOT EXISTS jobs(seq INTEGER PRIMARY KEY AUTOINCREMENT,"
    " id TEXT UNIQUE NOT NULL, binding TEXT NOT NULL, mesh TEXT NOT NULL,"
    " cage TEXT NOT NULL, method TEXT NOT NULL, precision TEXT NOT NULL,"
    " params TEXT NOT NULL, state TEXT NOT NULL, stage TEXT, done INTEGER,"
    " total INTEGER, created REAL, started REAL, finished REAL, device TEXT,"
    " error TEXT);"
    "CREATE INDEX IF NOT EXISTS jobs_binding ON jobs(binding);"
    "CREATE INDEX IF NOT EXISTS bindings_mesh ON bindings(mesh);"
    "CREATE INDEX IF NOT EXISTS bindings_cage ON bindings(cage);";

/* Version 2: a failed job keeps its failure kind (cbd_job_failure), the
 * engine's cb_result (its number) and the message; the problem document is
 * rendered from them (problem.c) instead of being stored. */
static const char schema_v2[] = "ALTER TABLE jobs RENAME COLUMN error TO message;"
                                "ALTER TABLE jobs ADD COLUMN failure INTEGER NOT NULL DEFAULT "
                                "0;"
                                "ALTER TABLE jobs ADD COLUMN result INTEGER NOT NULL DEFAULT "
                                "0;";

/* Version 1 stored a failed job's problem document as its error. Its type
 * names the failure; it did not record the engine's code, so a code that
 * renders the same status stands in for it. Text that is not such a
 * document (none was written) is kept and renders no error, as before. */
static int v2_job_failure(const char *text, cbd_job_failure *failure, cb_result *result,
                          char **message)
{
    static const struct {
        const char *type;
        cbd_job_failure failure;
    } types[] = {
        {"urn:cagebind:problem:mesh-unreadable", CBD_JOB_MESH_UNREADABLE},
        {"urn:cagebind:problem:cage-unreadable", CBD_JOB_CAGE_UNREADABLE},
        {"urn:cagebind:problem:bind-failed", CBD_JOB_BIND_FAILED},
        {"urn:cagebind:problem:store-failed", CBD_JOB_STORE_FAILED},
    };
    *failure = CBD_JOB_OK;
    *result = CB_OK;
    *message = NULL;
    if (!text) return -1;
    json_t *o = json_loads(text, 0, NULL);
    const char *type = json_string_value(json_object_get(o, "type"));
    const char *detail = json_string_value(json_object_get(o, "detail"));
    json_int_t status = json_integer_value(json_object_get(o, "status"));
    for (size_t i = 0; type && detail && i < sizeof types / sizeof types[0]; i++)
        if (strcmp(type, types[i].type) == 0) {
            *failure = types[i].failure;
            *result = status == 507 ? CB_ERR_NOMEM : status == 422 ? CB_ERR_INVALID : CB_ERR_IO;
        }
    *message = strdup(*failure != CBD_JOB_OK ? detail : text);
    json_decref(o);
    return *message ? 0 : -1;
}

static int v2_convert(sqlite3 *db, char *msg, size_t cap)
{
    sqlite3_stmt *next = NULL, *set = NULL;
    int rc = -1;
    if (sqlite3_prepare_v2(db,
                           "SELECT seq, message FROM jobs WHERE message IS NOT NULL"
                           " AND seq > ? ORDER BY seq LIMIT 1",
                           -1, &next, NULL) != SQLITE_OK ||
        sqlite3_prepare_v2(db,
                           "UPDATE jobs SET failure = ?, result = ?, message = ?"
                           " WHERE seq = ?",
                           -1, &set, NULL) != SQLITE_OK)
        goto done;
    sqlite3_int64 seq = 0;
    for (;;) {
        sqlite3_bind_int64(next, 1, seq);
        int r = sqlite3_step(next);
        if (r == SQLITE_DONE) break;
        if (r != SQLITE_ROW) goto done;
        seq = sqlite3_column_int64(next, 0);
        cbd_job_failure failure;
        cb_result result;
        char *message;
        if (v2_job_failure((const char *)sqlite3_column_text(next, 1), &failure, &result,
                           &message)) {
            snprintf(msg, cap, "out of memory");
            goto done;
        }
        sqlite3_reset(next);
        sqlite3_bind_int(set, 1, (int)failure);
        sqlite3_bind_int(set, 2, (int)result);
        sqlite3_bind_text(set, 3, message, -1, free);
        sqlite3_bind_int64(set, 4, seq);
        r = sqlite3_step(set);
        sqlite3_reset(set);
        if (r != SQLITE_DONE) goto done;
    }
    rc = 0;
done:
    if (rc && !msg[0]) snprintf(msg, cap, "%s", sqlite3_errmsg(db));
    sqlite3_finalize(next);
    sqlite3_finalize(set);
    return rc;
}

/* Version 3: a binding's weights blob holds its precision (f32 for fp32
 * binds); the blobs stored before hold f64 and say so. */
static const char schema_v3[] = "ALTER TABLE bindings ADD COLUMN dtype TEXT NOT NULL DEFAULT "
                                "'f64';";

typedef struct migration {
    const char *what;
    const char *sql;
    int (*convert)(sqlite3 *db, char *msg, size_t cap); /* after sql; may be NULL */
} migration;

static const migration migrations[] = {
    {"the first tables", schema_v1, NULL},
    {"job failures as kind, result and message", schema_v2, v2_convert},
    {"weights blobs in the binding's dtype", schema_v3, NULL},
};

#define STORE_VERSION ((int)(sizeof migrations / sizeof migrations[0]))

static int user_version(sqlite3 *db, int *v)
{
    sqlite3_stmt *st = NULL;
    int rc = -1;
    if (sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &st, NULL) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
        *v = sqlite3_column_int(st, 0);
        rc = 0;
    }
    sqlite3_finalize(st);
    return rc;
}

static int has_table(sqlite3 *db, const char *name)
{
    sqlite3_stmt *st = NULL;
    int found = 0;
    if (sqlite3_prepare_v2(db, "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?",
                           -1, &st, NULL) == SQLITE_OK) {
        sqlite3_bind_text(st, 1, name, -1, SQLITE_STATIC);
        found = sqlite3_step(st) == SQLITE_ROW;
    }
    sqlite3_finalize(st);
    return found;
}

static int newer_than_known(sqlite3 *db, const char *path, char *msg, size_t cap)
{
    int v = 0;
    if (user_version(db, &v)) {
        snprintf(msg, cap, "%s: reading the store version: %s", path, sqlite3_errmsg(db));
        return 1;
    }
    if (v > STORE_VERSION) {
        snprintf(msg, cap,
                 "%s: store version %d is newer than this cagebindd knows (%d);"
                 " left as it is: run the release that wrote it, or a newer one",
                 path, v, STORE_VERSION);
        return 1;
    }
    return 0;
}

/* Brings the store to STORE_VERSION: every missing step, and the new
 * version number, in one transaction, so a failed step changes nothing. */
static int migrate(sqlite3 *db, const char *path, char *msg, size_t cap)
{
    char *emsg = NULL, sql[64];
    int stamped = 0, v, step = -1;
    msg[0] = 0;
    if (sqlite3_exec(db, "BEGIN IMMEDIATE", NULL, NULL, &emsg) != SQLITE_OK) goto fail;
    if (newer_than_known(db, path, msg, cap)) {
        sqlite3_exec(db, "ROLLBACK", NULL, NULL, NULL);
        return -1;
    }
    user_version(db, &stamped);
    v = stamped;
    if (v == 0 && has_table(db, "jobs")) v = 1; /* written before versions */
    for (step = v; step < STORE_VERSION; step++) {
        const migration *m = &migrations[step];
        if (sqlite3_exec(db, m->sql, NULL, NULL, &emsg) != SQLITE_OK ||
            (m->convert && m->convert(db, msg, cap)))
            goto fail;
    }
    snprintf(sql, sizeof sql, "PRAGMA user_version = %d", STORE_VERSION);
    if ((stamped != STORE_VERSION && sqlite3_exec(db, sql, NULL, NULL, &emsg) != SQLITE_OK) ||
        sqlite3_exec(db, "COMMIT", NULL, NULL, &emsg) != SQLITE_OK)
        goto fail;
    if (v > 0 && v < STORE_VERSION)
        cbd_log(CBD_LOG_INFO, "msg=\"store migrated\" from=%d to=%d", v, STORE_VERSION);
    return 0;
fail:;
    char why[512];
    snprintf(why, sizeof why, "%s", emsg ? emsg : msg[0] ? msg : sqlite3_errmsg(db));
    if (step >= 0 && step < STORE_VERSION)
        snprintf(msg, cap, "%s: migrating the store to version %d (%s): %s", path, step + 1,
                 migrations[step].what, why);
    else
        snprintf(msg, cap, "%s: store version: %s", path, why);
    sqlite3_free(emsg);
    sqlite3_exec(db, "ROLLBACK", NULL, NULL, NULL);
    return -1;
}

static int mkdir_p(const char *path)
{
    char tmp[1100];
    snprintf(tmp, sizeof tmp, "%s", path);
    for (char *p = tmp + 1; *p; p++)
        if (*p == '/') {
            *p = 0;
            if (mkdir(tmp, 0755) && errno != EEXIST) return -1;
            *p = '/';
        }
    if (mkdir(tmp, 0755) && errno != EEXIST) return -1;
    return 0;
}

/* Uploads interrupted by a crash leave temp files; nothing refers to them. */
static void clean_tmp(const char *tmpdir)
{
    DIR *d = opendir(tmpdir);
    if (!d) return;
    struct dirent *e;
    char path[1600];
    while ((e = readdir(d)))
        if (strncmp(e->d_name, "up-", 3) == 0) {
            snprintf(path, sizeof path, "%s/%s", tmpdir, e->d_name);
            unlink(path);
        }
    closedir(d);
}

int cbd_store_open(const char *dir, cbd_store **out, char *msg, size_t cap)
{
    *out = NULL;
    cbd_store *s = calloc(1, sizeof *s);
    char path[1200];
    char *emsg = NULL;
    if (!s) {
        snprintf(msg, cap, "out of memory");
        return -1;
    }
    snprintf(s->dir, sizeof s->dir, "%s", dir);
    pthread_mutex_init(&s->mu, NULL);
    snprintf(path, sizeof path, "%s/blobs/sha256", dir);
    if (mkdir_p(path)) {
        snprintf(msg, cap, "%s: %s", path, strerror(errno));
        goto fail;
    }
    snprintf(path, sizeof path, "%s/tmp", dir);
    if (mkdir_p(path)) {
        snprintf(msg, cap, "%s: %s", path, strerror(errno));
        goto fail;
    }
    clean_tmp(path);
    snprintf(path, sizeof path, "%s/cagebind.db", dir);
    if (sqlite3_open_v2(path, &s->db,
                        SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
                        NULL) != SQLITE_OK) {
        snprintf(msg, cap, "%s: %s", path, s->db ? sqlite3_errmsg(s->db) : "cannot open");
        goto fail;
    }
    sqlite3_busy_timeout(s->db, 5000);
    /* A newer store is refused before anything, the journal mode included,
     * is written to it. */
    if (newer_than_known(s->db, path, msg, cap)) goto fail;
    /* In WAL mode NORMAL syncs only at checkpoints: a power loss may undo
     * the last commits, writes already answered 201 or 202. FULL syncs the
     * log at every commit (https://sqlite.org/pragma.html#pragma_synchronous). */
    if (sqlite3_exec(s->db, "PRAGMA journal_mode=WAL; PRAGMA synchronous=FULL;", NULL, NULL,
                     &emsg) != SQLITE_OK) {
        snprintf(msg, cap, "%s: journal: %s", path, emsg ? emsg : "?");
        sqlite3_free(emsg);
        goto fail;
    }
    if (migrate(s->db, path, msg, cap)) goto fail;
    *out = s;
    return 0;
fail:
    cbd_store_close(s);
    return -1;
}

void cbd_store_close(cbd_store *s)
{
    if (!s) return;
    if (s->db) sqlite3_close(s->db);
    pthread_mutex_destroy(&s->mu);
    free(s);
}

const char *cbd_store_dir(const cbd_store *s)
{
    return s->dir;
}

void cbd_store_blob_path(const cbd_store *s, const char *id, char *out, size_t cap)
{
    const char *hex = strncmp(id, "sha256:", 7) == 0 ? id + 7 : id;
    snprintf(out, cap, "%s/blobs/sha256/%s", s->dir, hex);
}

int cbd_store_temp(const cbd_store *s, char *path, size_t cap)
{
    snprintf(path, cap, "%s/tmp/up-XXXXXX", s->dir);
    return mkstemp(path);
}

static void lock(cbd_store *s)
{
    pthread_mutex_lock(&s->mu);
}
static void unlock(cbd_store *s)
{
    pthread_mutex_unlock(&s->mu);
}

static sqlite3_stmt *prep(cbd_store *s, const char *sql)
{
    sqlite3_stmt *st = NULL;
    if (sqlite3_prepare_v2(s->db, sql, -1, &st, NULL) != SQLITE_OK) {
        cbd_log(CBD_LOG_ERROR, "msg=\"sqlite prepare\" sql=\"%s\" error=\"%s\"", sql,
                sqlite3_errmsg(s->db));
        return NULL;
    }
    return st;
}

static void bind_text(sqlite3_stmt *st, int i, const char *v)
{
    if (v)
        sqlite3_bind_text(st, i, v, -1, SQLITE_TRANSIENT);
    else
        sqlite3_bind_null(st, i);
}

static char *col_dup(sqlite3_stmt *st, int i)
{
    const unsigned char *t = sqlite3_column_text(st, i);
    return t ? strdup((const char *)t) : NULL;
}

static void col_copy(sqlite3_stmt *st, int i, char *dst, size_t cap)
{
    const unsigned char *t = sqlite3_column_text(st, i);
    snprintf(dst, cap, "%s", t ? (const char *)t : "");
}

/* Runs a statement that returns no rows; -1 on error. */
static int exec_done(cbd_store *s, sqlite3_stmt *st)
{
    int rc = sqlite3_step(st);
    if (rc != SQLITE_DONE) {
        cbd_log(CBD_LOG_ERROR, "msg=\"sqlite step\" error=\"%s\"", sqlite3_errmsg(s->db));
        return -1;
    }
    return 0;
}

static int is_object_table(const char *t)
{
    return strcmp(t, "meshes") == 0 || strcmp(t, "cages") == 0;
}

static int fsync_path(const char *path, int flags)
{
    int fd = open(path, flags);
    if (fd < 0) return -1;
    int rc = fsync(fd);
    close(fd);
    return rc;
}

/* Moves the temp file to the blob of id (or drops it when the blob is
 * already there) and records the size. Caller holds the lock, so that a
 * delete (which checks references and unlinks under the lock) cannot slip
 * in between "the blob exists" and the rows that refer to it. */
static int commit_locked(cbd_store *s, const char *tmp_path, const char *id, long long size)
{
    char path[1200];
    struct stat sb;
    cbd_store_blob_path(s, id, path, sizeof path);
    if (stat(path, &sb) == 0) {
        unlink(tmp_path); /* same content already there */
    } else if (rename(tmp_path, path)) {
        cbd_log(CBD_LOG_ERROR, "msg=\"rename\" path=%s error=\"%s\"", path, strerror(errno));
        return -1;
    }
    int rc = -1;
    sqlite3_stmt *st = prep(s, "INSERT OR IGNORE INTO blobs(id, size) VALUES(?, ?)");
    if (st) {
        bind_text(st, 1, id);
        sqlite3_bind_int64(st, 2, size);
        rc = exec_done(s, st);
        sqlite3_finalize(st);
    }
    return rc;
}

static int object_put_locked(cbd_store *s, const char *table, const char *id, const char *ctype,
                             const char *summary)
{
    char sql[160];
    snprintf(sql, sizeof sql,
             "INSERT OR IGNORE INTO %s(id, ctype, summary, created) VALUES(?, ?, ?, ?)", table);
    int rc = -1;
    sqlite3_stmt *st = prep(s, sql);
    if (st) {
        bind_text(st, 1, id);
        bind_text(st, 2, ctype);
        bind_text(st, 3, summary);
        sqlite3_bind_double(st, 4, cbd_now());
        rc = exec_done(s, st);
        sqlite3_finalize(st);
    }
    return rc;
}

static void fsync_blob_dir(const cbd_store *s)
{
    char dir[1200];
    snprintf(dir, sizeof dir, "%s/blobs/sha256", s->dir);
    fsync_path(dir, O_RDONLY | O_DIRECTORY);
}

int cbd_store_commit_blob(cbd_store *s, const char *tmp_path, const char *id, long long size)
{
    if (fsync_path(tmp_path, O_RDONLY)) {
        cbd_log(CBD_LOG_ERROR, "msg=\"fsync\" path=%s error=\"%s\"", tmp_path, strerror(errno));
        return -1;
    }
    lock(s);
    int rc = commit_locked(s, tmp_path, id, size);
    unlock(s);
    if (rc == 0) fsync_blob_dir(s);
    return rc;
}

int cbd_store_commit_object(cbd_store *s, const char *table, const char *tmp_path,
                            const char *id, long long size, const char *ctype,
                            const char *summary)
{
    if (!is_object_table(table)) return -1;
    if (fsync_path(tmp_path, O_RDONLY)) {
        cbd_log(CBD_LOG_ERROR, "msg=\"fsync\" path=%s error=\"%s\"", tmp_path, strerror(errno));
        return -1;
    }
    lock(s);
    int rc = commit_locked(s, tmp_path, id, size);
    if (rc == 0) rc = object_put_locked(s, table, id, ctype, summary);
    unlock(s);
    if (rc == 0) fsync_blob_dir(s);
    return rc;
}

int cbd_store_synchronous(cbd_store *s)
{
    int v = -1;
    lock(s);
    sqlite3_stmt *st = prep(s, "PRAGMA synchronous");
    if (st && sqlite3_step(st) == SQLITE_ROW) v = sqlite3_column_int(st, 0);
    sqlite3_finalize(st);
    unlock(s);
    return v;
}

long long cbd_store_bytes(cbd_store *s)
{
    long long total = 0;
    lock(s);
    sqlite3_stmt *st = prep(s, "SELECT COALESCE(SUM(size), 0) FROM blobs");
    if (st && sqlite3_step(st) == SQLITE_ROW) total = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    unlock(s);
    return total;
}

int cbd_store_object_get(cbd_store *s, const char *table, const char *id, char **summary,
                         char **ctype)
{
    char sql[128];
    if (!is_object_table(table)) return -1;
    snprintf(sql, sizeof sql, "SELECT summary, ctype FROM %s WHERE id = ?", table);
    lock(s);
    int rc = -1;
    sqlite3_stmt *st = prep(s, sql);
    if (st) {
        bind_text(st, 1, id);
        int r = sqlite3_step(st);
        if (r == SQLITE_ROW) {
            if (summary) *summary = col_dup(st, 0);
            if (ctype) *ctype = col_dup(st, 1);
            rc = 1;
        } else if (r == SQLITE_DONE) {
            rc = 0;
        }
        sqlite3_finalize(st);
    }
    unlock(s);
    return rc;
}

int cbd_store_object_put(cbd_store *s, const char *table, const char *id, const char *ctype,
                         const char *summary)
{
    if (!is_object_table(table)) return -1;
    lock(s);
    int rc = object_put_locked(s, table, id, ctype, summary);
    unlock(s);
    return rc;
}

/* Returns 1 when one row matches the query with id bound to ?1; copies the
 * first column into by. Caller holds the lock. */
static int any_row(cbd_store *s, const char *sql, const char *id, char by[72])
{
    sqlite3_stmt *st = prep(s, sql);
    if (!st) return -1;
    bind_text(st, 1, id);
    int r = sqlite3_step(st), rc = r == SQLITE_ROW ? 1 : r == SQLITE_DONE ? 0 : -1;
    if (rc == 1 && by) col_copy(st, 0, by, 72);
    sqlite3_finalize(st);
    return rc;
}

/* Drops a blob nothing refers to any more. Caller holds the lock. */
static void drop_blob_if_unused(cbd_store *s, const char *id)
{
    if (any_row(s,
                "SELECT id FROM meshes WHERE id = ?1 UNION ALL "
                "SELECT id FROM cages WHERE id = ?1 UNION ALL "
                "SELECT id FROM bindings WHERE weights = ?1",
                id, NULL) != 0)
        return;
    char path[1200];
    cbd_store_blob_path(s, id, path, sizeof path);
    unlink(path);
    sqlite3_stmt *st = prep(s, "DELETE FROM blobs WHERE id = ?");
    if (st) {
        bind_text(st, 1, id);
        exec_done(s, st);
        sqlite3_finalize(st);
    }
}

/* Deletes the row (sql binds id) and then the blob if nothing else uses it.
 * Called with the store lock held. Returns 0 or -1. */
static int delete_row_then_blob(cbd_store *s, const char *sql, const char *id, const char *blob)
{
    sqlite3_stmt *st = prep(s, sql);
    if (!st) return -1;
    bind_text(st, 1, id);
    int rc = exec_done(s, st);
    sqlite3_finalize(st);
    if (rc == 0) drop_blob_if_unused(s, blob);
    return rc;
}

int cbd_store_object_delete(cbd_store *s, const char *table, const char *id, char by[72])
{
    char sql[160];
    if (!is_object_table(table)) return -1;
    int rc = -1;
    const int is_mesh = strcmp(table, "meshes") == 0;
    lock(s);
    snprintf(sql, sizeof sql, "SELECT id FROM %s WHERE id = ?", table);
    int r = any_row(s, sql, id, NULL);
    if (r <= 0) {
        rc = r == 0 ? 1 : -1;
        goto done;
    }
    r = any_row(s,
                is_mesh ? "SELECT id FROM bindings WHERE mesh = ?"
                        : "SELECT id FROM bindings WHERE cage = ?",
                id, by);
    if (r == 0)
        r = any_row(
            s,
            is_mesh ? "SELECT id FROM jobs WHERE mesh = ? AND state IN ('queued','running')"
                    : "SELECT id FROM jobs WHERE cage = ? AND state IN ('queued','running')",
            id, by);
    if (r != 0) {
        rc = r == 1 ? 2 : -1;
        goto done;
    }
    snprintf(sql, sizeof sql, "DELETE FROM %s WHERE id = ?", table);
    rc = delete_row_then_blob(s, sql, id, id);
done:
    unlock(s);
    return rc;
}

int cbd_store_binding_delete(cbd_store *s, const char *id)
{
    char weights[72] = "";
    int rc = -1;
    lock(s);
    int r = any_row(s, "SELECT weights FROM bindings WHERE id = ?", id, weights);
    if (r != 1) {
        rc = r == 0 ? 1 : -1;
        goto done;
    }
    rc = delete_row_then_blob(s, "DELETE FROM bindings WHERE id = ?", id, weights);
done:
    unlock(s);
    return rc;
}

void cbd_list_items_free(cbd_list_item *items, int n)
{
    for (int i = 0; items && i < n; i++) free(items[i].json);
    free(items);
}

int cbd_store_list(cbd_store *s, const char *table, const cbd_list_query *q,
                   cbd_list_item **items, int *n, int *more)
{
    const int bindings = strcmp(table, "bindings") == 0;
    *items = NULL;
    *n = 0;
    *more = 0;
    if (!bindings && !is_object_table(table)) return -1;
    cbd_list_item *out = calloc((size_t)q->limit + 1, sizeof *out);
    if (!out) return -1;
    /* Upload order is rowid order; the cursor is the last id of a page. */
    char sql[512];
    snprintf(sql, sizeof sql,
             "SELECT id, %s FROM %s WHERE rowid > COALESCE((SELECT rowid FROM %s WHERE id = "
             "?1), 0)%s ORDER BY rowid LIMIT ?2",
             bindings ? "meta" : "summary", table, table,
             bindings ? " AND (?3 IS NULL OR mesh = ?3) AND (?4 IS NULL OR cage = ?4)"
                        " AND (?5 IS NULL OR json_extract(meta, '$.method') = ?5)"
                      : "");
    int rc = -1, count = 0;
    lock(s);
    if (q->after) {
        char exists[160];
        snprintf(exists, sizeof exists, "SELECT id FROM %s WHERE id = ?", table);
        int r = any_row(s, exists, q->after, NULL);
        if (r != 1) {
            rc = r == 0 ? 1 : -1;
            goto done;
        }
    }
    sqlite3_stmt *st = prep(s, sql);
    if (!st) goto done;
    bind_text(st, 1, q->after ? q->after : "");
    sqlite3_bind_int(st, 2, q->limit + 1);
    if (bindings) {
        bind_text(st, 3, q->mesh);
        bind_text(st, 4, q->cage);
        bind_text(st, 5, q->method);
    }
    int r;
    while ((r = sqlite3_step(st)) == SQLITE_ROW && count <= q->limit) {
        col_copy(st, 0, out[count].id, sizeof out[count].id);
        out[count].json = col_dup(st, 1);
        if (!out[count++].json) {
            r = SQLITE_NOMEM;
            break;
        }
    }
    rc = r == SQLITE_DONE || r == SQLITE_ROW ? 0 : -1;
    sqlite3_finalize(st);
done:
    unlock(s);
    if (rc) {
        cbd_list_items_free(out, count);
        return rc;
    }
    if (count > q->limit) {
        free(out[q->limit].json);
        count = q->limit;
        *more = 1;
    }
    *items = out;
    *n = count;
    return 0;
}

void cbd_binding_row_free(cbd_binding_row *r)
{
    if (r) {
        free(r->meta);
        r->meta = NULL;
    }
}

int cbd_store_binding_get(cbd_store *s, const char *id, cbd_binding_row *out)
{
    memset(out, 0, sizeof *out);
    lock(s);
    int rc = -1;
    sqlite3_stmt *st = prep(s, "SELECT id, mesh, cage, weights, npoints, ncols, nphi, npsi,"
                               " data_offset, meta, dtype FROM bindings WHERE id = ?");
    if (st) {
        bind_text(st, 1, id);
        int r = sqlite3_step(st);
        if (r == SQLITE_ROW) {
            col_copy(st, 0, out->id, sizeof out->id);
            col_copy(st, 1, out->mesh, sizeof out->mesh);
            col_copy(st, 2, out->cage, sizeof out->cage);
            col_copy(st, 3, out->weights, sizeof out->weights);
            out->npoints = sqlite3_column_int64(st, 4);
            out->ncols = sqlite3_column_int64(st, 5);
            out->nphi = sqlite3_column_int64(st, 6);
            out->npsi = sqlite3_column_int64(st, 7);
            out->data_offset = sqlite3_column_int64(st, 8);
            out->meta = col_dup(st, 9);
            const unsigned char *dt = sqlite3_column_text(st, 10);
            out->dtype = dt && strcmp((const char *)dt, "f32") == 0 ? CB_DTYPE_F32
                                                                    : CB_DTYPE_F64;
            rc = out->meta ? 1 : -1;
        } else if (r == SQLITE_DONE) {
            rc = 0;
        }
        sqlite3_finalize(st);
    }
    unlock(s);
    return rc;
}

static int binding_put_locked(cbd_store *s, const cbd_binding_row *b)
{
    int rc = -1;
    sqlite3_stmt *st = prep(s,
                            "INSERT OR REPLACE INTO bindings(id, mesh, cage, weights, npoints,"
                            " ncols, nphi, npsi, data_offset, meta, created, dtype)"
                            " VALUES(?,?,?,?,?,?,?,?,?,?,?,?)");
    if (st) {
        bind_text(st, 1, b->id);
        bind_text(st, 2, b->mesh);
        bind_text(st, 3, b->cage);
        bind_text(st, 4, b->weights);
        sqlite3_bind_int64(st, 5, b->npoints);
        sqlite3_bind_int64(st, 6, b->ncols);
        sqlite3_bind_int64(st, 7, b->nphi);
        sqlite3_bind_int64(st, 8, b->npsi);
        sqlite3_bind_int64(st, 9, b->data_offset);
        bind_text(st, 10, b->meta);
        sqlite3_bind_double(st, 11, cbd_now());
        bind_text(st, 12, b->dtype == CB_DTYPE_F32 ? "f32" : "f64");
        rc = exec_done(s, st);
        sqlite3_finalize(st);
    }
    return rc;
}

int cbd_store_binding_put(cbd_store *s, const cbd_binding_row *b)
{
    lock(s);
    int rc = binding_put_locked(s, b);
    unlock(s);
    return rc;
}

int cbd_store_commit_binding(cbd_store *s, const char *tmp_path, long long size,
                             const cbd_binding_row *b)
{
    if (fsync_path(tmp_path, O_RDONLY)) {
        cbd_log(CBD_LOG_ERROR, "msg=\"fsync\" path=%s error=\"%s\"", tmp_path, strerror(errno));
        return -1;
    }
    lock(s);
    int rc = commit_locked(s, tmp_path, b->weights, size);
    if (rc == 0) rc = binding_put_locked(s, b);
    unlock(s);
    if (rc == 0) fsync_blob_dir(s);
    return rc;
}

void cbd_job_row_free(cbd_job_row *r)
{
    if (!r) return;
    free(r->params);
    free(r->message);
    r->params = r->message = NULL;
}

#define JOB_COLS                                                             \
    "seq, id, binding, mesh, cage, method, precision, params, state, stage," \
    " done, total, created, started, finished, device, failure, result, message"

static void read_job(sqlite3_stmt *st, cbd_job_row *j)
{
    memset(j, 0, sizeof *j);
    j->seq = sqlite3_column_int64(st, 0);
    col_copy(st, 1, j->id, sizeof j->id);
    col_copy(st, 2, j->binding, sizeof j->binding);
    col_copy(st, 3, j->mesh, sizeof j->mesh);
    col_copy(st, 4, j->cage, sizeof j->cage);
    col_copy(st, 5, j->method, sizeof j->method);
    col_copy(st, 6, j->precision, sizeof j->precision);
    j->params = col_dup(st, 7);
    col_copy(st, 8, j->state, sizeof j->state);
    col_copy(st, 9, j->stage, sizeof j->stage);
    j->done = sqlite3_column_int64(st, 10);
    j->total = sqlite3_column_int64(st, 11);
    j->created = sqlite3_column_double(st, 12);
    j->started = sqlite3_column_double(st, 13);
    j->finished = sqlite3_column_double(st, 14);
    col_copy(st, 15, j->device, sizeof j->device);
    j->failure = (cbd_job_failure)sqlite3_column_int(st, 16);
    j->result = (cb_result)sqlite3_column_int(st, 17);
    j->message = col_dup(st, 18);
}

int cbd_store_job_insert(cbd_store *s, const cbd_job_row *j)
{
    lock(s);
    int rc = -1;
    sqlite3_stmt *st = prep(s, "INSERT INTO jobs(id, binding, mesh, cage, method, precision,"
                               " params, state, stage, done, total, created)"
                               " VALUES(?,?,?,?,?,?,?,?,?,?,?,?)");
    if (st) {
        bind_text(st, 1, j->id);
        bind_text(st, 2, j->binding);
        bind_text(st, 3, j->mesh);
        bind_text(st, 4, j->cage);
        bind_text(st, 5, j->method);
        bind_text(st, 6, j->precision);
        bind_text(st, 7, j->params ? j->params : "{}");
        bind_text(st, 8, j->state);
        bind_text(st, 9, j->stage);
        sqlite3_bind_int64(st, 10, j->done);
        sqlite3_bind_int64(st, 11, j->total);
        sqlite3_bind_double(st, 12, j->created);
        rc = exec_done(s, st);
        sqlite3_finalize(st);
    }
    unlock(s);
    return rc;
}

static int job_query_one(cbd_store *s, const char *sql, const char *arg, cbd_job_row *out)
{
    memset(out, 0, sizeof *out);
    lock(s);
    int rc = -1;
    sqlite3_stmt *st = prep(s, sql);
    if (st) {
        bind_text(st, 1, arg);
        int r = sqlite3_step(st);
        if (r == SQLITE_ROW) {
            read_job(st, out);
            rc = 1;
        } else if (r == SQLITE_DONE) {
            rc = 0;
        }
        sqlite3_finalize(st);
    }
    unlock(s);
    return rc;
}

int cbd_store_job_get(cbd_store *s, const char *id, cbd_job_row *out)
{
    return job_query_one(s, "SELECT " JOB_COLS " FROM jobs WHERE id = ?", id, out);
}

int cbd_store_job_latest_for_binding(cbd_store *s, const char *binding, cbd_job_row *out)
{
    return job_query_one(s,
                         "SELECT " JOB_COLS " FROM jobs WHERE binding = ?"
                         " ORDER BY seq DESC LIMIT 1",
                         binding, out);
}

int cbd_store_job_update(cbd_store *s, const cbd_job_row *j)
{
    lock(s);
    int rc = -1;
    sqlite3_stmt *st = prep(s,
                            "UPDATE jobs SET state = ?, stage = ?, done = ?, total = ?,"
                            " started = ?, finished = ?, device = ?, failure = ?, result = ?,"
                            " message = ? WHERE id = ?");
    if (st) {
        bind_text(st, 1, j->state);
        bind_text(st, 2, j->stage);
        sqlite3_bind_int64(st, 3, j->done);
        sqlite3_bind_int64(st, 4, j->total);
        sqlite3_bind_double(st, 5, j->started);
        sqlite3_bind_double(st, 6, j->finished);
        bind_text(st, 7, j->device);
        sqlite3_bind_int(st, 8, (int)j->failure);
        sqlite3_bind_int(st, 9, (int)j->result);
        bind_text(st, 10, j->message);
        bind_text(st, 11, j->id);
        rc = exec_done(s, st);
        sqlite3_finalize(st);
    }
    unlock(s);
    return rc;
}

int cbd_store_job_list(cbd_store *s, const char *after, int limit, cbd_job_row **rows, int *n,
                       int *more)
{
    *rows = NULL;
    *n = 0;
    *more = 0;
    cbd_job_row *out = calloc((size_t)limit + 1, sizeof *out);
    if (!out) return -1;
    lock(s);
    int rc = -1, count = 0;
    sqlite3_stmt *st = prep(s, "SELECT " JOB_COLS " FROM jobs WHERE seq >"
                               " COALESCE((SELECT seq FROM jobs WHERE id = ?1), 0)"
                               " ORDER BY seq LIMIT ?2");
    if (st) {
        bind_text(st, 1, after ? after : "");
        sqlite3_bind_int(st, 2, limit + 1);
        int r;
        while ((r = sqlite3_step(st)) == SQLITE_ROW && count <= limit)
            read_job(st, &out[count++]);
        rc = r == SQLITE_DONE || r == SQLITE_ROW ? 0 : -1;
        sqlite3_finalize(st);
    }
    unlock(s);
    if (count > limit) {
        cbd_job_row_free(&out[limit]);
        count = limit;
        *more = 1;
    }
    *rows = out;
    *n = count;
    return rc;
}

int cbd_store_job_delete(cbd_store *s, const char *id, char state[16])
{
    char st_now[72] = "";
    int rc = -1;
    state[0] = 0;
    lock(s);
    int r = any_row(s, "SELECT state FROM jobs WHERE id = ?", id, st_now);
    if (r != 1) {
        rc = r == 0 ? 1 : -1;
        goto done;
    }
    snprintf(state, 16, "%.15s", st_now);
    if (strcmp(st_now, "queued") == 0 || strcmp(st_now, "running") == 0) {
        rc = 2;
        goto done;
    }
    sqlite3_stmt *st = prep(s, "DELETE FROM jobs WHERE id = ?");
    if (st) {
        bind_text(st, 1, id);
        rc = exec_done(s, st);
        sqlite3_finalize(st);
    }
done:
    unlock(s);
    return rc;
}

int cbd_store_jobs_recover(cbd_store *s, char (**ids)[48], int *n)
{
    *ids = NULL;
    *n = 0;
    lock(s);
    int rc = -1, count = 0, cap = 16;
    char(*out)[48] = malloc((size_t)cap * sizeof *out);
    sqlite3_stmt *st = prep(s, "UPDATE jobs SET state = 'queued', started = 0 WHERE state = "
                               "'running'");
    if (!out || !st || exec_done(s, st)) goto done;
    sqlite3_finalize(st);
    st = prep(s, "SELECT id FROM jobs WHERE state = 'queued' ORDER BY seq");
    if (!st) goto done;
    int r;
    while ((r = sqlite3_step(st)) == SQLITE_ROW) {
        if (count == cap) {
            char(*bigger)[48] = realloc(out, (size_t)cap * 2 * sizeof *out);
            if (!bigger) goto done;
            out = bigger;
            cap *= 2;
        }
        col_copy(st, 0, out[count], sizeof out[count]);
        count++;
    }
    if (r == SQLITE_DONE) {
        rc = 0;
        *ids = out;
        *n = count;
        out = NULL;
    }
done:
    sqlite3_finalize(st);
    unlock(s);
    free(out);
    return rc;
}

int cbd_map_file(const char *path, void **data, size_t *size)
{
    static char empty[1];
    *data = NULL;
    *size = 0;
    int fd = open(path, O_RDONLY);
    if (fd < 0) return -1;
    struct stat sb;
    if (fstat(fd, &sb)) {
        close(fd);
        return -1;
    }
    if (sb.st_size == 0) {
        close(fd);
        *data = empty;
        return 0;
    }
    void *p = mmap(NULL, (size_t)sb.st_size, PROT_READ, MAP_PRIVATE, fd, 0);
    close(fd);
    if (p == MAP_FAILED) return -1;
    *data = p;
    *size = (size_t)sb.st_size;
    return 0;
}

void cbd_unmap_file(void *data, size_t size)
{
    if (data && size) munmap(data, size);
}
