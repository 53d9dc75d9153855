/* Storage life: jobs that crashed the daemon twice fail instead of running
 * forever, finished jobs and unused bindings expire, and the collector
 * deletes the blobs nothing names, never one in use, even racing uploads,
 * binds and deletes. Each test has its own data directory. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <dirent.h>
#include <fcntl.h>
#include <openssl/evp.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "api/harness.h"
#include "fixtures.h"

static void sha256_id(const void *data, size_t n, char out[80])
{
    unsigned char md[32];
    unsigned len = 0;
    EVP_Digest(data, n, md, &len, EVP_sha256(), NULL);
    int k = snprintf(out, 80, "sha256:");
    for (unsigned i = 0; i < len; i++) k += snprintf(out + k, (size_t)(80 - k), "%02x", md[i]);
}

/* The sha256 id of a file's bytes; 0 when it could be read. */
static int file_id(const char *path, char out[80])
{
    void *data;
    size_t size;
    if (cbd_map_file(path, &data, &size)) return -1;
    sha256_id(data, size, out);
    cbd_unmap_file(data, size);
    return 0;
}

static cbd_store *open_store(const char *dir)
{
    cbd_store *st = NULL;
    char msg[512] = "";
    if (cbd_store_open(dir, &st, msg, sizeof msg)) fail_msg("%s", msg);
    return st;
}

static void insert_job(cbd_store *st, const char *id, const char *state, double finished)
{
    cbd_job_row j;
    memset(&j, 0, sizeof j);
    snprintf(j.id, sizeof j.id, "%s", id);
    snprintf(j.binding, sizeof j.binding, "sha256:%s", id);
    snprintf(j.mesh, sizeof j.mesh, "sha256:m");
    snprintf(j.cage, sizeof j.cage, "sha256:c");
    snprintf(j.method, sizeof j.method, "mvc");
    snprintf(j.precision, sizeof j.precision, "fp64");
    snprintf(j.state, sizeof j.state, "queued");
    j.created = cbd_now() - 1000;
    assert_int_equal(cbd_store_job_insert(st, &j), 0);
    snprintf(j.state, sizeof j.state, "%s", state);
    j.finished = finished;
    if (strcmp(state, "running") == 0) j.started = cbd_now();
    assert_int_equal(cbd_store_job_update(st, &j), 0);
}

static void set_state(cbd_store *st, const char *id, const char *state)
{
    cbd_job_row j;
    assert_int_equal(cbd_store_job_get(st, id, &j), 1);
    snprintf(j.state, sizeof j.state, "%s", state);
    assert_int_equal(cbd_store_job_update(st, &j), 0);
    cbd_job_row_free(&j);
}

/* Reopens the store as a start after an exit does; returns how many jobs
 * are queued and whether id is among them. */
static int restart(const char *dir, cbd_store **st, const char *id, int *queued)
{
    cbd_store_close(*st);
    *st = open_store(dir);
    char(*ids)[48] = NULL;
    int n = 0;
    assert_int_equal(cbd_store_jobs_recover(*st, &ids, &n), 0);
    *queued = 0;
    for (int i = 0; i < n; i++) *queued |= strcmp(ids[i], id) == 0;
    free(ids);
    return n;
}

static void a_job_running_through_two_unclean_exits_fails_interrupted_twice(void **state)
{
    (void)state;
    server_ctx s;
    server_init(&s, "cpu", 1);
    cbd_store *st = open_store(s.dir);
    const char *poison = "job-000000000000000000000001", *calm = "job-000000000000000000000002";
    insert_job(st, poison, "running", 0);
    insert_job(st, calm, "running", 0);
    int queued;
    /* The first unclean exit (the store still says running): queued again. */
    restart(s.dir, &st, poison, &queued);
    assert_true(queued);
    assert_int_equal(cbd_store_job_interrupts(st, poison), 1);
    assert_int_equal(cbd_store_job_interrupts(st, calm), 1);
    /* A clean stop queues a running job itself: that exit is not counted. */
    set_state(st, poison, "running");
    set_state(st, calm, "running");
    set_state(st, calm, "queued");
    restart(s.dir, &st, poison, &queued);
    assert_false(queued);
    assert_int_equal(cbd_store_job_interrupts(st, calm), 1);
    cbd_job_row j;
    assert_int_equal(cbd_store_job_get(st, poison, &j), 1);
    assert_string_equal(j.state, "failed");
    assert_int_equal(j.failure, CBD_JOB_INTERRUPTED);
    assert_true(j.finished > 0);
    assert_non_null(strstr(j.message, "interrupted twice"));
    char *pt = cbd_job_problem_text(&j);
    assert_non_null(strstr(pt, "urn:cagebind:problem:interrupted"));
    free(pt);
    cbd_job_row_free(&j);
    assert_int_equal(cbd_store_job_get(st, calm, &j), 1);
    assert_string_equal(j.state, "queued");
    cbd_job_row_free(&j);
    cbd_store_close(st);
    /* The daemon answers it as failed (its mesh does not exist, so the calm
     * job fails for that reason once it runs). */
    server_up(&s);
    char path[96];
    snprintf(path, sizeof path, "/v1/jobs/%s", poison);
    resp r = http("GET", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    json_t *o = body_json(&r);
    assert_string_equal(jstr(o, "state"), "failed");
    json_t *e = json_object_get(o, "error");
    assert_string_equal(jstr(e, "type"), "urn:cagebind:problem:interrupted");
    assert_int_equal(json_integer_value(json_object_get(e, "status")), 500);
    assert_non_null(strstr(jstr(e, "detail"), "interrupted twice"));
    json_decref(o);
    resp_free(&r);
    server_down(&s, 1);
}

static void the_store_writes_with_synchronous_full(void **state)
{
    (void)state;
    char dir[] = "/tmp/cagebind-sync-XXXXXX";
    assert_non_null(mkdtemp(dir));
    cbd_store *st = open_store(dir);
    assert_int_equal(cbd_store_synchronous(st), 2); /* FULL */
    cbd_store_close(st);
    rm_rf(dir);
}

static void finished_jobs_expire_after_retain_jobs_and_unfinished_ones_stay(void **state)
{
    (void)state;
    char dir[] = "/tmp/cagebind-retain-XXXXXX";
    assert_non_null(mkdtemp(dir));
    cbd_store *st = open_store(dir);
    double now = cbd_now();
    insert_job(st, "job-old-succeeded", "succeeded", now - 7200);
    insert_job(st, "job-old-failed", "failed", now - 7200);
    insert_job(st, "job-old-canceled", "canceled", now - 7200);
    insert_job(st, "job-recent", "succeeded", now - 60);
    insert_job(st, "job-queued", "queued", 0);
    insert_job(st, "job-running", "running", 0);
    cbd_config cfg;
    cbd_config_defaults(&cfg);
    char msg[256];
    assert_int_equal(cbd_config_set(&cfg, "retain-jobs", "1h", msg, sizeof msg), 0);
    assert_true(cfg.retain_jobs == 3600);
    cbd_collect_once(st, NULL, &cfg);
    const char *gone[] = {"job-old-succeeded", "job-old-failed", "job-old-canceled"};
    const char *kept[] = {"job-recent", "job-queued", "job-running"};
    cbd_job_row j;
    for (int i = 0; i < 3; i++) {
        assert_int_equal(cbd_store_job_get(st, gone[i], &j), 0);
        assert_int_equal(cbd_store_job_get(st, kept[i], &j), 1);
        cbd_job_row_free(&j);
    }
    /* 0 keeps them forever. */
    insert_job(st, "job-ancient", "succeeded", 1);
    assert_int_equal(cbd_config_set(&cfg, "retain-jobs", "0", msg, sizeof msg), 0);
    cbd_collect_once(st, NULL, &cfg);
    assert_int_equal(cbd_store_job_get(st, "job-ancient", &j), 1);
    cbd_job_row_free(&j);
    cbd_store_close(st);
    rm_rf(dir);
}

static void durations_take_the_suffixes_s_m_h_d_and_refuse_others(void **state)
{
    (void)state;
    cbd_config c;
    cbd_config_defaults(&c);
    assert_true(c.retain_jobs == 7 * 86400 && c.retain_bindings == 0);
    char msg[256];
    const struct {
        const char *v;
        double secs;
    } good[] = {{"90s", 90}, {"30m", 1800}, {"12h", 43200}, {"30d", 2592000}, {"45", 45}};
    for (size_t i = 0; i < sizeof good / sizeof good[0]; i++) {
        assert_int_equal(cbd_config_set(&c, "retain-bindings", good[i].v, msg, sizeof msg), 0);
        assert_true(c.retain_bindings == good[i].secs);
    }
    const char *bad[] = {"", "5x", "-1d", "d", "1dd", "1 d", "nan"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        assert_int_equal(cbd_config_set(&c, "retain-jobs", bad[i], msg, sizeof msg), -1);
        assert_non_null(strstr(msg, "--retain-jobs: expected a duration"));
    }
    assert_int_equal(cbd_config_set(&c, "collect-every", "0", msg, sizeof msg), -1);
    assert_int_equal(cbd_config_set(&c, "reserve", "0", msg, sizeof msg), 0);
    assert_int_equal(c.reserve, 0);
    assert_int_equal(cbd_config_set(&c, "reserve", "4M", msg, sizeof msg), 0);
    assert_int_equal(c.reserve, 4u << 20);
}

static void bindings_unused_past_retain_bindings_are_evicted_and_used_ones_stay(void **state)
{
    (void)state;
    server_ctx s;
    server_init(&s, "cpu", 1);
    s.cfg.retain_bindings = 2;
    server_up(&s);
    api_pair a, b;
    pair_setup(&a, "retained");
    pair_setup(&b, "evicted");
    char ba[80], bb[80], path[1200];
    bind_done(&a, "mvc", "fp64", "{}", ba);
    bind_done(&b, "mvc", "fp64", "{}", bb);
    cbd_binding_row row;
    cbd_store *st = cbd_server_store(s.srv);
    assert_int_equal(cbd_store_binding_get(st, bb, &row), 1);
    cbd_store_blob_path(st, row.weights, path, sizeof path);
    cbd_binding_row_free(&row);
    usleep(1200000);
    resp r = get_weights(ba, "", NULL); /* a use */
    assert_int_equal(r.status, 200);
    resp_free(&r);
    usleep(1200000);
    cbd_collect_once(st, cbd_server_wcache(s.srv), cbd_server_config(s.srv));
    char p[200];
    snprintf(p, sizeof p, "/v1/bindings/%s", bb);
    r = http("GET", p, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 404);
    resp_free(&r);
    struct stat sb;
    assert_int_not_equal(stat(path, &sb), 0); /* its weights went with it */
    snprintf(p, sizeof p, "/v1/bindings/%s", ba);
    r = http("GET", p, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);
    /* Only the binding goes: its mesh and cage stay. */
    snprintf(p, sizeof p, "/v1/meshes/%s", b.mesh_id);
    r = http("GET", p, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);
    pair_free(&a);
    pair_free(&b);
    server_down(&s, 1);
}

/* A blob file no row names (a crash between the rename and the row) goes;
 * the blobs of rows stay. */
static void the_collector_deletes_orphan_blobs_and_keeps_named_ones(void **state)
{
    (void)state;
    char dir[] = "/tmp/cagebind-collect-XXXXXX", tmp[1200], path[1200], id[80], oid[80];
    assert_non_null(mkdtemp(dir));
    cbd_store *st = open_store(dir);
    int fd = cbd_store_temp(st, tmp, sizeof tmp);
    assert_true(fd >= 0);
    assert_int_equal(write(fd, "kept", 4), 4);
    close(fd);
    sha256_id("kept", 4, id);
    assert_int_equal(cbd_store_commit_object(st, "meshes", tmp, id, 4, "model/obj", "{}"), 0);
    sha256_id("orphan", 6, oid);
    cbd_store_blob_path(st, oid, path, sizeof path);
    fd = open(path, O_WRONLY | O_CREAT, 0644);
    assert_true(fd >= 0);
    assert_int_equal(write(fd, "orphan", 6), 6);
    close(fd);
    cbd_collect_stats cs;
    assert_int_equal(cbd_store_collect(st, &cs), 0);
    assert_int_equal(cs.blobs, 2);
    assert_int_equal(cs.removed, 1);
    assert_int_equal(cs.bytes_freed, 6);
    struct stat sb;
    assert_int_not_equal(stat(path, &sb), 0);
    cbd_store_blob_path(st, id, path, sizeof path);
    assert_int_equal(stat(path, &sb), 0);
    assert_int_equal(cbd_store_bytes(st), 4);
    cbd_store_close(st);
    rm_rf(dir);
}

/* ------------------------------------------- the collector in a race */

typedef struct race {
    cbd_store *st;
    atomic_int done, failures;
    int passes;
} race;

#define RACE_ROUNDS 400
#define RACE_CONTENTS 24

static int commit_bytes(cbd_store *st, const char *text, char id[80], const char *binding)
{
    char tmp[1200];
    size_t n = strlen(text);
    int fd = cbd_store_temp(st, tmp, sizeof tmp);
    if (fd < 0) return -1;
    int bad = write(fd, text, n) != (ssize_t)n;
    close(fd);
    sha256_id(text, n, id);
    if (bad) return -1;
    if (!binding)
        return cbd_store_commit_object(st, "meshes", tmp, id, (long long)n, "x", "{}");
    cbd_binding_row b;
    memset(&b, 0, sizeof b);
    snprintf(b.id, sizeof b.id, "%s", binding);
    snprintf(b.mesh, sizeof b.mesh, "sha256:m");
    snprintf(b.cage, sizeof b.cage, "sha256:c");
    snprintf(b.weights, sizeof b.weights, "%s", id);
    b.meta = (char *)"{}";
    return cbd_store_commit_binding(st, tmp, (long long)n, &b);
}

static void *race_uploads(void *p)
{
    race *r = p;
    char text[64], id[80], binding[80];
    for (int i = 0; i < RACE_ROUNDS; i++) {
        snprintf(text, sizeof text, "mesh %d", i % RACE_CONTENTS);
        atomic_fetch_add(&r->failures, commit_bytes(r->st, text, id, NULL) != 0);
        /* Weights of two bindings share content, and meshes' too. */
        snprintf(text, sizeof text, "%s %d", i % 3 ? "weights" : "mesh", i % RACE_CONTENTS);
        snprintf(binding, sizeof binding, "sha256:binding-%d", i % (2 * RACE_CONTENTS));
        atomic_fetch_add(&r->failures, commit_bytes(r->st, text, id, binding) != 0);
    }
    return NULL;
}

static void *race_deletes(void *p)
{
    race *r = p;
    char text[64], id[80], by[72], binding[80];
    unsigned seed = 7;
    for (int i = 0; i < RACE_ROUNDS; i++) {
        snprintf(text, sizeof text, "mesh %d", rand_r(&seed) % RACE_CONTENTS);
        sha256_id(text, strlen(text), id);
        cbd_store_object_delete(r->st, "meshes", id, by);
        snprintf(binding, sizeof binding, "sha256:binding-%d",
                 rand_r(&seed) % (2 * RACE_CONTENTS));
        cbd_store_binding_delete(r->st, binding);
        /* What a crash leaves: a blob file without its row. */
        snprintf(text, sizeof text, "orphan %d", i);
        sha256_id(text, strlen(text), id);
        char path[1200];
        cbd_store_blob_path(r->st, id, path, sizeof path);
        int fd = open(path, O_WRONLY | O_CREAT, 0644);
        if (fd >= 0) {
            atomic_fetch_add(&r->failures,
                             write(fd, text, strlen(text)) != (ssize_t)strlen(text));
            close(fd);
        }
    }
    return NULL;
}

static void *race_collector(void *p)
{
    race *r = p;
    cbd_collect_stats cs;
    while (!atomic_load(&r->done) && r->passes < 100000) {
        atomic_fetch_add(&r->failures, cbd_store_collect(r->st, &cs) != 0);
        r->passes++;
    }
    return NULL;
}

/* Every row's blob exists with the bytes its id names; *named gets the
 * blob ids the rows name (at most cap). */
static int check_rows(cbd_store *st, char (*named)[80], int cap)
{
    int n = 0;
    const char *tables[] = {"meshes", "bindings"};
    for (int t = 0; t < 2; t++) {
        cbd_list_item *items;
        int count, more;
        cbd_list_query q = {.limit = 1000};
        assert_int_equal(cbd_store_list(st, tables[t], &q, &items, &count, &more), 0);
        for (int i = 0; i < count; i++) {
            char blob[80], path[1200], got[80];
            if (t == 0) {
                snprintf(blob, sizeof blob, "%s", items[i].id);
            } else {
                cbd_binding_row b;
                assert_int_equal(cbd_store_binding_get(st, items[i].id, &b), 1);
                snprintf(blob, sizeof blob, "%s", b.weights);
                cbd_binding_row_free(&b);
            }
            cbd_store_blob_path(st, blob, path, sizeof path);
            if (file_id(path, got))
                fail_msg("%s %s: its blob %s is missing", tables[t], items[i].id, blob);
            assert_string_equal(got, blob);
            if (n < cap) snprintf(named[n++], 80, "%s", blob);
        }
        cbd_list_items_free(items, count);
    }
    return n;
}

static void the_collector_racing_uploads_binds_and_deletes_never_takes_a_blob_in_use(
    void **state)
{
    (void)state;
    char dir[] = "/tmp/cagebind-collect-XXXXXX";
    assert_non_null(mkdtemp(dir));
    race r;
    memset(&r, 0, sizeof r);
    r.st = open_store(dir);
    pthread_t up, del, col;
    assert_int_equal(pthread_create(&col, NULL, race_collector, &r), 0);
    assert_int_equal(pthread_create(&up, NULL, race_uploads, &r), 0);
    assert_int_equal(pthread_create(&del, NULL, race_deletes, &r), 0);
    pthread_join(up, NULL);
    pthread_join(del, NULL);
    atomic_store(&r.done, 1);
    pthread_join(col, NULL);
    assert_int_equal(atomic_load(&r.failures), 0);
    assert_true(r.passes > 0);
    static char named[4 * RACE_CONTENTS + 8][80];
    check_rows(r.st, named, 4 * RACE_CONTENTS + 8);
    /* After a last pass, only named blobs are left. */
    cbd_collect_stats cs;
    assert_int_equal(cbd_store_collect(r.st, &cs), 0);
    int n = check_rows(r.st, named, 4 * RACE_CONTENTS + 8);
    char bdir[1200];
    snprintf(bdir, sizeof bdir, "%s/blobs/sha256", dir);
    DIR *d = opendir(bdir);
    assert_non_null(d);
    struct dirent *e;
    int files = 0;
    while ((e = readdir(d))) {
        if (e->d_name[0] == '.') continue;
        files++;
        char id[80];
        snprintf(id, sizeof id, "sha256:%.64s", e->d_name);
        int found = 0;
        for (int i = 0; i < n && !found; i++) found = strcmp(named[i], id) == 0;
        if (!found) fail_msg("orphan blob %s after the last collection", id);
    }
    closedir(d);
    assert_true(files > 0);
    cbd_store_close(r.st);
    rm_rf(dir);
}

int main(void)
{
    api_init();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(a_job_running_through_two_unclean_exits_fails_interrupted_twice),
        cmocka_unit_test(the_store_writes_with_synchronous_full),
        cmocka_unit_test(finished_jobs_expire_after_retain_jobs_and_unfinished_ones_stay),
        cmocka_unit_test(durations_take_the_suffixes_s_m_h_d_and_refuse_others),
        cmocka_unit_test(bindings_unused_past_retain_bindings_are_evicted_and_used_ones_stay),
        cmocka_unit_test(the_collector_deletes_orphan_blobs_and_keeps_named_ones),
        cmocka_unit_test(
            the_collector_racing_uploads_binds_and_deletes_never_takes_a_blob_in_use),
    };
    int failed = cmocka_run_group_tests_name("api_storage", tests, NULL, NULL);
    api_done();
    return failed;
}
