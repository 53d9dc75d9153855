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
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

struct cbd_store {
    char dir[1024];
    sqlite3 *db;
    pthread_mutex_t mu;
    long long reserve; /* bytes of DIR/reserve, 0: none */
    atomic_int full;   /* a write found the disk full; space_check clears it */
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

/* Version 4: tenants. Every mesh, cage and binding has its owners (one
 * row each: identical uploads of two tenants share the object), every job
 * the tenant that submitted it; what was stored before belongs to the
 * admin tenant. */
static const char schema_v4[] =
    "CREATE TABLE owners(tenant TEXT NOT NULL, kind TEXT NOT NULL, id TEXT NOT NULL,"
    " created REAL, PRIMARY KEY(tenant, kind, id));"
    "CREATE INDEX owners_object ON owners(kind, id);"
    "INSERT INTO owners SELECT '" CBD_ADMIN_TENANT "', 'mesh', id, created FROM meshes;"
    "INSERT INTO owners SELECT '" CBD_ADMIN_TENANT "', 'cage', id, created FROM cages;"
    "INSERT INTO owners SELECT '" CBD_ADMIN_TENANT "', 'binding', id, created FROM bindings;"
    "ALTER TABLE jobs ADD COLUMN tenant TEXT NOT NULL DEFAULT '" CBD_ADMIN_TENANT "';"
    "CREATE INDEX jobs_tenant ON jobs(tenant, state);";

/* Version 5: storage life. A job counts the unclean exits it was running
 * through (a second one fails it: cbd_store_jobs_recover); a binding keeps
 * when it was last used (its weights downloaded, a deform), for
 * --retain-bindings. */
static const char schema_v5[] = "ALTER TABLE jobs ADD COLUMN interrupts INTEGER NOT NULL "
                                "DEFAULT 0;"
                                "ALTER TABLE bindings ADD COLUMN used REAL;"
                                "CREATE INDEX IF NOT EXISTS jobs_finished ON jobs(finished);";

typedef struct migration {
    const char *what;
    const char *sql;
    int (*convert)(sqlite3 *db, char *msg, size_t cap); /* after sql; may be NULL */
} migration;

static const migration migrations[] = {
    {"the first tables", schema_v1, NULL},
    {"job failures as kind, result and message", schema_v2, v2_convert},
    {"weights blobs in the binding's dtype", schema_v3, NULL},
    {"owners of objects and jobs (tenants)", schema_v4, NULL},
    {"interrupted jobs counted, bindings' last use", schema_v5, NULL},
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

static void note_sqlite(cbd_store *s, int rc)
{
    if ((rc & 0xff) == SQLITE_FULL) atomic_store(&s->full, 1);
}

/* Runs a statement that returns no rows; -1 on error. */
static int exec_done(cbd_store *s, sqlite3_stmt *st)
{
    int rc = sqlite3_step(st);
    if (rc != SQLITE_DONE) {
        note_sqlite(s, sqlite3_extended_errcode(s->db));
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

static void note_errno(cbd_store *s, int e)
{
    if (e == ENOSPC || e == EDQUOT) atomic_store(&s->full, 1);
}

static int fsync_tmp(cbd_store *s, const char *tmp_path)
{
    if (fsync_path(tmp_path, O_RDONLY) == 0) return 0;
    note_errno(s, errno);
    cbd_log(CBD_LOG_ERROR, "msg=\"fsync\" path=%s error=\"%s\"", tmp_path, strerror(errno));
    return -1;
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
        note_errno(s, errno);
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
    if (fsync_tmp(s, tmp_path)) return -1;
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
    return cbd_store_commit_object_for(s, table, tmp_path, id, size, ctype, summary,
                                       CBD_ADMIN_TENANT);
}

static int exec3(cbd_store *s, const char *sql, const char *a, const char *b, const char *c);
#define OWN_ADD_SQL                                                  \
    "INSERT OR IGNORE INTO owners(tenant, kind, id, created) VALUES" \
    "(?3, ?1, ?2, julianday('now') * 86400.0 - 210866760000.0)"

int cbd_store_commit_object_for(cbd_store *s, const char *table, const char *tmp_path,
                                const char *id, long long size, const char *ctype,
                                const char *summary, const char *tenant)
{
    if (!is_object_table(table)) return -1;
    if (fsync_tmp(s, tmp_path)) return -1;
    lock(s);
    int rc = commit_locked(s, tmp_path, id, size);
    if (rc == 0) rc = object_put_locked(s, table, id, ctype, summary);
    if (rc == 0)
        rc = exec3(s, OWN_ADD_SQL, strcmp(table, "meshes") == 0 ? "mesh" : "cage", id, tenant);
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

static int blob_unused(cbd_store *s, const char *id)
{
    return any_row(s,
                   "SELECT id FROM meshes WHERE id = ?1 UNION ALL "
                   "SELECT id FROM cages WHERE id = ?1 UNION ALL "
                   "SELECT id FROM bindings WHERE weights = ?1 LIMIT 1",
                   id, NULL) == 0;
}

static int exec_sql(cbd_store *s, const char *sql)
{
    int rc = sqlite3_exec(s->db, sql, NULL, NULL, NULL);
    if (rc != SQLITE_OK) note_sqlite(s, sqlite3_extended_errcode(s->db));
    return rc == SQLITE_OK ? 0 : -1;
}

/* One statement with id bound to ?1 that returns no rows. */
static int exec_id(cbd_store *s, const char *sql, const char *id)
{
    sqlite3_stmt *st = prep(s, sql);
    if (!st) return -1;
    bind_text(st, 1, id);
    int rc = exec_done(s, st);
    sqlite3_finalize(st);
    return rc;
}

/* ---------------------------------------------------------------- space
 *
 * DIR/reserve holds s->reserve preallocated bytes. A delete on a disk that
 * was found full unlinks it first, so the delete's own database writes
 * (the WAL grows) have room and the delete frees the space it should;
 * cbd_store_space_check puts the reserve back once the space is there. */

static void reserve_path(const cbd_store *s, char *out, size_t cap)
{
    snprintf(out, cap, "%s/reserve", s->dir);
}

static void release_reserve(cbd_store *s)
{
    char path[1100];
    reserve_path(s, path, sizeof path);
    if (unlink(path) == 0)
        cbd_log(CBD_LOG_WARN, "msg=\"disk full: reserve released\" bytes=%lld", s->reserve);
}

static long long free_bytes(const cbd_store *s)
{
    struct statvfs vfs;
    if (statvfs(s->dir, &vfs)) return -1;
    return (long long)vfs.f_bavail * (long long)vfs.f_frsize;
}

/* Space that must be free besides the reserve before it is made again. */
#define SPACE_MARGIN (1ll << 20)

void cbd_store_space_check(cbd_store *s)
{
    char path[1100];
    struct stat sb;
    reserve_path(s, path, sizeof path);
    lock(s);
    int have = stat(path, &sb) == 0 && sb.st_size >= s->reserve;
    long long avail = free_bytes(s);
    if (s->reserve > 0 && !have && avail >= s->reserve + SPACE_MARGIN) {
        int fd = open(path, O_WRONLY | O_CREAT | O_CLOEXEC, 0600);
        int e = fd < 0 ? errno : posix_fallocate(fd, 0, (off_t)s->reserve);
        if (fd >= 0) close(fd);
        if (e) {
            unlink(path);
            cbd_log(CBD_LOG_WARN, "msg=\"cannot make the reserve\" path=%s error=\"%s\"", path,
                    strerror(e));
        } else {
            have = 1;
            avail -= s->reserve;
        }
    }
    if (atomic_load(&s->full) && (have || s->reserve == 0) && avail >= SPACE_MARGIN) {
        atomic_store(&s->full, 0);
        cbd_log(CBD_LOG_INFO, "msg=\"disk space is back\" free_bytes=%lld", avail);
    }
    unlock(s);
}

void cbd_store_set_reserve(cbd_store *s, long long bytes)
{
    s->reserve = bytes > 0 ? bytes : 0;
    if (s->reserve == 0) {
        char path[1100];
        reserve_path(s, path, sizeof path);
        unlink(path);
    }
    cbd_store_space_check(s);
}

int cbd_store_full(cbd_store *s)
{
    return atomic_load(&s->full);
}

void cbd_store_note_full(cbd_store *s, int err)
{
    note_errno(s, err);
}

/* Deletes the row (sql binds id) and, when nothing else uses the blob, the
 * blob's row in one transaction, then unlinks the blob's file: a crash in
 * between leaves a file no row names, which the collector removes, never
 * a row without its file. Caller holds the lock. 0 or -1. */
static int delete_once(cbd_store *s, const char *sql, const char *id, const char *blob)
{
    if (exec_sql(s, "BEGIN IMMEDIATE")) return -1;
    int unused = 0;
    if (exec_id(s, sql, id) || (unused = blob_unused(s, blob)) < 0 ||
        (unused && exec_id(s, "DELETE FROM blobs WHERE id = ?1", blob)) ||
        exec_sql(s, "COMMIT")) {
        sqlite3_exec(s->db, "ROLLBACK", NULL, NULL, NULL);
        return -1;
    }
    if (unused) {
        char path[1200];
        cbd_store_blob_path(s, blob, path, sizeof path);
        unlink(path);
    }
    return 0;
}

/* delete_once, retried once without the reserve when the disk is full. */
static int delete_row_then_blob(cbd_store *s, const char *sql, const char *id, const char *blob)
{
    if (atomic_load(&s->full)) release_reserve(s);
    if (delete_once(s, sql, id, blob) == 0) return 0;
    if (!atomic_load(&s->full)) return -1;
    release_reserve(s);
    return delete_once(s, sql, id, blob);
}

/* Every owner row of an object (it was deleted). Caller holds the lock. */
static int drop_owners(cbd_store *s, const char *kind, const char *id)
{
    sqlite3_stmt *st = prep(s, "DELETE FROM owners WHERE kind = ? AND id = ?");
    if (!st) return -1;
    bind_text(st, 1, kind);
    bind_text(st, 2, id);
    int rc = exec_done(s, st);
    sqlite3_finalize(st);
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
    if (rc == 0) rc = drop_owners(s, is_mesh ? "mesh" : "cage", id);
done:
    unlock(s);
    if (rc == 0 && atomic_load(&s->full)) cbd_store_space_check(s);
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
    if (rc == 0) rc = drop_owners(s, "binding", id);
done:
    unlock(s);
    if (rc == 0 && atomic_load(&s->full)) cbd_store_space_check(s);
    return rc;
}

static const char *owner_kind(const char *table)
{
    return strcmp(table, "meshes") == 0  ? "mesh"
           : strcmp(table, "cages") == 0 ? "cage"
                                         : "binding";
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
             "?1), 0) AND (?6 IS NULL OR id IN (SELECT id FROM owners WHERE tenant = ?6"
             " AND kind = ?7))%s ORDER BY rowid LIMIT ?2",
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
        if (r == 1 && q->tenant) {
            sqlite3_stmt *o = prep(s, "SELECT 1 FROM owners WHERE kind = ? AND id = ?"
                                      " AND tenant = ?");
            r = -1;
            if (o) {
                bind_text(o, 1, owner_kind(table));
                bind_text(o, 2, q->after);
                bind_text(o, 3, q->tenant);
                int x = sqlite3_step(o);
                r = x == SQLITE_ROW ? 1 : x == SQLITE_DONE ? 0 : -1;
                sqlite3_finalize(o);
            }
        }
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
    bind_text(st, 6, q->tenant);
    bind_text(st, 7, owner_kind(table));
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
    if (fsync_tmp(s, tmp_path)) return -1;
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
    " done, total, created, started, finished, device, failure, result, message, tenant"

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
    col_copy(st, 19, j->tenant, sizeof j->tenant);
}

int cbd_store_job_insert(cbd_store *s, const cbd_job_row *j)
{
    lock(s);
    int rc = -1;
    sqlite3_stmt *st = prep(s, "INSERT INTO jobs(id, binding, mesh, cage, method, precision,"
                               " params, state, stage, done, total, created, tenant,"
                               " started, finished)"
                               " VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)");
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
        bind_text(st, 13, j->tenant[0] ? j->tenant : CBD_ADMIN_TENANT);
        sqlite3_bind_double(st, 14, j->started);
        sqlite3_bind_double(st, 15, j->finished);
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
    return cbd_store_job_list_of(s, NULL, after, limit, rows, n, more);
}

int cbd_store_job_list_of(cbd_store *s, const char *tenant, const char *after, int limit,
                          cbd_job_row **rows, int *n, int *more)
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
                               " AND (?3 IS NULL OR tenant = ?3) ORDER BY seq LIMIT ?2");
    if (st) {
        bind_text(st, 1, after ? after : "");
        bind_text(st, 3, tenant);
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
    if (atomic_load(&s->full)) release_reserve(s);
    rc = exec_id(s, "DELETE FROM jobs WHERE id = ?1", id);
    if (rc && atomic_load(&s->full)) {
        release_reserve(s);
        rc = exec_id(s, "DELETE FROM jobs WHERE id = ?1", id);
    }
done:
    unlock(s);
    return rc;
}

/* What a job that was running through a second unclean exit records. */
#define INTERRUPTED_TWICE                                                                  \
    "interrupted twice: the daemon exited uncleanly (a crash, SIGKILL, the out-of-memory " \
    "killer) twice while this job was running, so it is not run again; post the binding "  \
    "again to retry it"

int cbd_store_jobs_recover(cbd_store *s, char (**ids)[48], int *n)
{
    *ids = NULL;
    *n = 0;
    lock(s);
    int rc = -1, count = 0, cap = 16;
    char(*out)[48] = malloc((size_t)cap * sizeof *out);
    /* A job still running in the store was running when the daemon died (a
     * clean stop queues it again): counted, and failed at the second. One
     * statement, so a crash during recovery counts nothing twice. */
    sqlite3_stmt *st = prep(s, "SELECT id FROM jobs WHERE state = 'running' AND interrupts >= "
                               "1");
    if (!out || !st) goto done;
    while (sqlite3_step(st) == SQLITE_ROW)
        cbd_log(CBD_LOG_WARN, "msg=\"job failed: interrupted twice\" job=%s",
                (const char *)sqlite3_column_text(st, 0));
    sqlite3_finalize(st);
    st = prep(s, "UPDATE jobs SET interrupts = interrupts + 1,"
                 " state = CASE WHEN interrupts >= 1 THEN 'failed' ELSE 'queued' END,"
                 " started = CASE WHEN interrupts >= 1 THEN started ELSE 0 END,"
                 " finished = CASE WHEN interrupts >= 1 THEN ?1 ELSE finished END,"
                 " failure = CASE WHEN interrupts >= 1 THEN ?2 ELSE failure END,"
                 " result = CASE WHEN interrupts >= 1 THEN ?3 ELSE result END,"
                 " message = CASE WHEN interrupts >= 1 THEN ?4 ELSE message END"
                 " WHERE state = 'running'");
    if (!st) goto done;
    sqlite3_bind_double(st, 1, cbd_now());
    sqlite3_bind_int(st, 2, (int)CBD_JOB_INTERRUPTED);
    sqlite3_bind_int(st, 3, (int)CB_ERR_INTERNAL);
    bind_text(st, 4, INTERRUPTED_TWICE);
    if (exec_done(s, st)) goto done;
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

int cbd_store_job_interrupts(cbd_store *s, const char *id)
{
    char v[72] = "";
    lock(s);
    int r = any_row(s, "SELECT interrupts FROM jobs WHERE id = ?", id, v);
    unlock(s);
    return r == 1 ? atoi(v) : -1;
}

/* ------------------------------------------------------------ retention */

long long cbd_store_expire_jobs(cbd_store *s, double before)
{
    lock(s);
    long long n = -1;
    sqlite3_stmt *st = prep(s, "DELETE FROM jobs WHERE state IN ('succeeded', 'failed',"
                               " 'canceled') AND finished > 0 AND finished < ?");
    if (st) {
        sqlite3_bind_double(st, 1, before);
        if (exec_done(s, st) == 0) n = sqlite3_changes(s->db);
        sqlite3_finalize(st);
    }
    unlock(s);
    return n;
}

void cbd_store_binding_touch(cbd_store *s, const char *id, double gap)
{
    double now = cbd_now();
    lock(s);
    sqlite3_stmt *st = prep(s, "UPDATE bindings SET used = ?1 WHERE id = ?2 AND"
                               " COALESCE(used, created, 0) < ?1 - ?3");
    if (st) {
        sqlite3_bind_double(st, 1, now);
        bind_text(st, 2, id);
        sqlite3_bind_double(st, 3, gap);
        sqlite3_step(st);
        sqlite3_finalize(st);
    }
    unlock(s);
}

int cbd_store_bindings_unused(cbd_store *s, double before, int limit, char (**ids)[72], int *n)
{
    *ids = NULL;
    *n = 0;
    char(*out)[72] = calloc((size_t)limit, sizeof *out);
    if (!out) return -1;
    lock(s);
    int rc = -1, count = 0;
    sqlite3_stmt *st = prep(s, "SELECT id FROM bindings WHERE COALESCE(used, created, 0) < ?"
                               " ORDER BY COALESCE(used, created, 0) LIMIT ?");
    if (st) {
        sqlite3_bind_double(st, 1, before);
        sqlite3_bind_int(st, 2, limit);
        int r;
        while ((r = sqlite3_step(st)) == SQLITE_ROW && count < limit)
            col_copy(st, 0, out[count++], 72);
        rc = r == SQLITE_DONE || r == SQLITE_ROW ? 0 : -1;
        sqlite3_finalize(st);
    }
    unlock(s);
    if (rc) {
        free(out);
        return -1;
    }
    *ids = out;
    *n = count;
    return 0;
}

/* ------------------------------------------------------------ collector */

static int is_blob_name(const char *name)
{
    size_t n = 0;
    for (; name[n]; n++)
        if (!((name[n] >= '0' && name[n] <= '9') || (name[n] >= 'a' && name[n] <= 'f')))
            return 0;
    return n == 64;
}

int cbd_store_collect(cbd_store *s, cbd_collect_stats *out)
{
    char dir[1200], id[80], path[1200];
    memset(out, 0, sizeof *out);
    snprintf(dir, sizeof dir, "%s/blobs/sha256", s->dir);
    /* The listing is read without the lock; each blob is then judged and
     * removed under it, where every commit puts a blob and the rows that
     * name it in one step: a blob found unused there is unused. */
    DIR *d = opendir(dir);
    if (!d) return -1;
    size_t n = 0, cap = 0;
    char(*names)[65] = NULL;
    struct dirent *e;
    int rc = 0;
    while ((e = readdir(d))) {
        if (!is_blob_name(e->d_name)) continue;
        if (n == cap) {
            size_t nc = cap ? 2 * cap : 256;
            char(*bigger)[65] = realloc(names, nc * sizeof *names);
            if (!bigger) {
                rc = -1;
                break;
            }
            names = bigger;
            cap = nc;
        }
        memcpy(names[n++], e->d_name, 65);
    }
    closedir(d);
    for (size_t i = 0; rc == 0 && i < n; i++) {
        snprintf(id, sizeof id, "sha256:%s", names[i]);
        out->blobs++;
        lock(s);
        if (blob_unused(s, id)) {
            struct stat sb;
            cbd_store_blob_path(s, id, path, sizeof path);
            long long size = stat(path, &sb) == 0 ? (long long)sb.st_size : 0;
            if (exec_id(s, "DELETE FROM blobs WHERE id = ?1", id) == 0 && unlink(path) == 0) {
                out->removed++;
                out->bytes_freed += size;
            }
        }
        unlock(s);
    }
    free(names);
    /* Rows of blobs whose file is gone and that nothing names. */
    lock(s);
    sqlite3_stmt *st = prep(s, "DELETE FROM blobs WHERE id NOT IN (SELECT id FROM meshes)"
                               " AND id NOT IN (SELECT id FROM cages)"
                               " AND id NOT IN (SELECT weights FROM bindings)");
    if (st) {
        if (exec_done(s, st) == 0) out->rows_removed = sqlite3_changes(s->db);
        sqlite3_finalize(st);
    }
    unlock(s);
    if (out->removed) cbd_store_space_check(s);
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

/* ------------------------------------------------------------- ownership */

static const char *kind_table(const char *kind)
{
    return strcmp(kind, "mesh") == 0      ? "meshes"
           : strcmp(kind, "cage") == 0    ? "cages"
           : strcmp(kind, "binding") == 0 ? "bindings"
                                          : NULL;
}

/* 1 when the query (?1, ?2, ?3 bound to a, b, c; NULL binds NULL) has a
 * row, its first column copied into by; 0 none, -1 error. Caller holds
 * the lock. */
static int any_row3(cbd_store *s, const char *sql, const char *a, const char *b, const char *c,
                    char by[72])
{
    sqlite3_stmt *st = prep(s, sql);
    if (!st) return -1;
    bind_text(st, 1, a);
    bind_text(st, 2, b);
    bind_text(st, 3, c);
    int r = sqlite3_step(st), rc = r == SQLITE_ROW ? 1 : r == SQLITE_DONE ? 0 : -1;
    if (rc == 1 && by) col_copy(st, 0, by, 72);
    sqlite3_finalize(st);
    return rc;
}

static int exec3(cbd_store *s, const char *sql, const char *a, const char *b, const char *c)
{
    sqlite3_stmt *st = prep(s, sql);
    if (!st) return -1;
    bind_text(st, 1, a);
    bind_text(st, 2, b);
    bind_text(st, 3, c);
    int rc = exec_done(s, st);
    sqlite3_finalize(st);
    return rc;
}

#define OWNS_SQL "SELECT tenant FROM owners WHERE kind = ?1 AND id = ?2 AND tenant = ?3"
int cbd_store_owns(cbd_store *s, const char *kind, const char *id, const char *tenant)
{
    lock(s);
    int r = any_row3(s, OWNS_SQL, kind, id, tenant, NULL);
    unlock(s);
    return r;
}

int cbd_store_owner_add(cbd_store *s, const char *kind, const char *id, const char *tenant)
{
    lock(s);
    int r = exec3(s, OWN_ADD_SQL, kind, id, tenant);
    unlock(s);
    return r;
}

int cbd_store_claim(cbd_store *s, const char *kind, const char *id, const char *tenant,
                    int *added)
{
    char sql[96];
    const char *table = kind_table(kind);
    *added = 0;
    if (!table) return -1;
    snprintf(sql, sizeof sql, "SELECT id FROM %s WHERE id = ?1", table);
    lock(s);
    int r = any_row3(s, sql, id, NULL, NULL, NULL);
    if (r == 1) {
        int owned = any_row3(s, OWNS_SQL, kind, id, tenant, NULL);
        if (owned == 0) {
            owned = exec3(s, OWN_ADD_SQL, kind, id, tenant) == 0 ? 1 : -1;
            *added = owned == 1;
        }
        r = owned;
    }
    unlock(s);
    return r;
}

int cbd_store_release(cbd_store *s, const char *kind, const char *id, const char *tenant,
                      char by[72], int *gone)
{
    const char *table = kind_table(kind);
    int is_binding = strcmp(kind, "binding") == 0, rc = -1;
    if (gone) *gone = 0;
    if (!table) return -1;
    lock(s);
    /* On a full disk the owner row's delete needs room in the WAL too. */
    if (atomic_load(&s->full)) release_reserve(s);
    int r = any_row3(s, OWNS_SQL, kind, id, tenant, NULL);
    if (r != 1) {
        rc = r == 0 ? 1 : -1;
        goto done;
    }
    if (!is_binding) {
        const int mesh = strcmp(kind, "mesh") == 0;
        r = any_row3(s,
                     mesh ? "SELECT b.id FROM bindings b JOIN owners o ON o.kind = 'binding'"
                            " AND o.id = b.id AND o.tenant = ?2 WHERE b.mesh = ?1"
                          : "SELECT b.id FROM bindings b JOIN owners o ON o.kind = 'binding'"
                            " AND o.id = b.id AND o.tenant = ?2 WHERE b.cage = ?1",
                     id, tenant, NULL, by);
        if (r == 0)
            r = any_row3(s,
                         mesh ? "SELECT id FROM jobs WHERE mesh = ?1 AND tenant = ?2"
                                " AND state IN ('queued','running')"
                              : "SELECT id FROM jobs WHERE cage = ?1 AND tenant = ?2"
                                " AND state IN ('queued','running')",
                         id, tenant, NULL, by);
        if (r != 0) {
            rc = r == 1 ? 2 : -1;
            goto done;
        }
    }
    if (exec3(s, "DELETE FROM owners WHERE kind = ?1 AND id = ?2 AND tenant = ?3", kind, id,
              tenant))
        goto done;
    rc = 0;
    r = any_row3(s, "SELECT tenant FROM owners WHERE kind = ?1 AND id = ?2", kind, id, NULL,
                 NULL);
    if (r != 0) goto done; /* another tenant's still (or an error: kept) */
    char blob[72] = "";
    if (is_binding) {
        if (any_row3(s, "SELECT weights FROM bindings WHERE id = ?1", id, NULL, NULL, blob) !=
            1)
            goto done;
    } else {
        /* Kept while anything at all uses it (an ownerless binding of
         * before, a job of another tenant): the admin sees it. */
        const int mesh = strcmp(kind, "mesh") == 0;
        r = any_row3(s,
                     mesh ? "SELECT id FROM bindings WHERE mesh = ?1 UNION ALL SELECT id FROM "
                            "jobs WHERE mesh = ?1 AND state IN ('queued','running')"
                          : "SELECT id FROM bindings WHERE cage = ?1 UNION ALL SELECT id FROM "
                            "jobs WHERE cage = ?1 AND state IN ('queued','running')",
                     id, NULL, NULL, NULL);
        if (r != 0) goto done;
        snprintf(blob, sizeof blob, "%s", id);
    }
    char sql[96];
    snprintf(sql, sizeof sql, "DELETE FROM %s WHERE id = ?", table);
    if (delete_row_then_blob(s, sql, id, blob) == 0 && gone) *gone = 1;
done:
    unlock(s);
    if (rc == 0 && atomic_load(&s->full)) cbd_store_space_check(s);
    return rc;
}

int cbd_store_usage(cbd_store *s, const char *tenant, cbd_usage *out)
{
    memset(out, 0, sizeof *out);
    snprintf(out->tenant, sizeof out->tenant, "%s", tenant);
    int rc = -1;
    lock(s);
    sqlite3_stmt *st = prep(s, "SELECT COALESCE(SUM(bl.size), 0), COUNT(o.id) FROM owners o"
                               " JOIN blobs bl ON bl.id = (CASE o.kind WHEN 'binding' THEN"
                               " (SELECT weights FROM bindings WHERE id = o.id) ELSE o.id END)"
                               " WHERE o.tenant = ?");
    if (!st) goto done;
    bind_text(st, 1, tenant);
    if (sqlite3_step(st) != SQLITE_ROW) goto done;
    out->bytes = sqlite3_column_int64(st, 0);
    out->objects = sqlite3_column_int64(st, 1);
    sqlite3_finalize(st);
    st = prep(s, "SELECT COALESCE(SUM(state = 'queued'), 0), COALESCE(SUM(state = 'running'),"
                 " 0) FROM jobs WHERE tenant = ? AND state IN ('queued', 'running')");
    if (!st) goto done;
    bind_text(st, 1, tenant);
    if (sqlite3_step(st) != SQLITE_ROW) goto done;
    out->queued = sqlite3_column_int64(st, 0);
    out->running = sqlite3_column_int64(st, 1);
    rc = 0;
done:
    sqlite3_finalize(st);
    unlock(s);
    return rc;
}

int cbd_store_tenants(cbd_store *s, char (**names)[64], int *n)
{
    *names = NULL;
    *n = 0;
    int rc = -1, count = 0, cap = 8;
    char(*out)[64] = malloc((size_t)cap * sizeof *out);
    lock(s);
    sqlite3_stmt *st = out ? prep(s, "SELECT tenant FROM owners UNION SELECT tenant FROM jobs"
                                     " ORDER BY 1")
                           : NULL;
    if (!st) goto done;
    int r;
    while ((r = sqlite3_step(st)) == SQLITE_ROW) {
        if (count == cap) {
            char(*bigger)[64] = realloc(out, (size_t)cap * 2 * sizeof *out);
            if (!bigger) goto done;
            out = bigger;
            cap *= 2;
        }
        col_copy(st, 0, out[count], sizeof out[count]);
        count++;
    }
    if (r == SQLITE_DONE) {
        rc = 0;
        *names = out;
        *n = count;
        out = NULL;
    }
done:
    sqlite3_finalize(st);
    unlock(s);
    free(out);
    return rc;
}

int cbd_store_job_latest_of(cbd_store *s, const char *binding, const char *tenant,
                            cbd_job_row *out)
{
    memset(out, 0, sizeof *out);
    lock(s);
    int rc = -1;
    sqlite3_stmt *st = prep(s, "SELECT " JOB_COLS " FROM jobs WHERE binding = ?1 AND"
                               " tenant = ?2 ORDER BY seq DESC LIMIT 1");
    if (st) {
        bind_text(st, 1, binding);
        bind_text(st, 2, tenant);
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

int cbd_store_owner_since(cbd_store *s, const char *kind, const char *id, const char *tenant,
                          double *created)
{
    lock(s);
    int rc = -1;
    sqlite3_stmt *st = prep(s, "SELECT created FROM owners WHERE kind = ?1 AND id = ?2"
                               " AND tenant = ?3");
    if (st) {
        bind_text(st, 1, kind);
        bind_text(st, 2, id);
        bind_text(st, 3, tenant);
        int r = sqlite3_step(st);
        if (r == SQLITE_ROW) *created = sqlite3_column_double(st, 0);
        rc = r == SQLITE_ROW ? 1 : r == SQLITE_DONE ? 0 : -1;
        sqlite3_finalize(st);
    }
    unlock(s);
    return rc;
}
