/* The daemon's persistence: jobs that survive a restart, a store reopened
 * under other limits, and the store's own races between uploads, binds and
 * deletes of the same content. Each test has its own data directory (and
 * daemon, where it needs one: tests/api/harness.h). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "api/harness.h"
#include "fixtures.h"

static void a_job_that_cannot_read_its_mesh_fails_with_a_problem(void **state)
{
    (void)state;
    server_ctx s;
    server_init(&s, "cpu", 1);
    server_up(&s);
    cb_mesh cage, pts;
    size_t clen, plen;
    assert_int_equal(fx_cube(&cage, -1, 1), CB_OK);
    char *ctext = obj_text(&cage, &clen), *ptext = points_obj(50, 0.5, 5, &pts, &plen);
    char cid[80], mid[80], job[64];
    upload("/v1/cages", ctext, clen, 201, cid);
    upload("/v1/meshes", ptext, plen, 201, mid);
    server_down(&s, 0);
    /* The same store under a lower --max-vertices: the stored mesh is now
     * over the limit, and the job says so. */
    s.cfg.max_vertices = 10;
    server_up(&s);
    assert_int_equal(post_binding(mid, cid, "mvc", "fp64", "{}", job, NULL), 202);
    json_t *o = wait_job(job, 30);
    assert_non_null(o);
    assert_string_equal(jstr(o, "state"), "failed");
    json_t *e = json_object_get(o, "error");
    assert_true(json_is_object(e));
    assert_int_equal(json_integer_value(json_object_get(e, "status")), 422);
    assert_string_equal(jstr(e, "type"), "urn:cagebind:problem:mesh-unreadable");
    assert_non_null(strstr(jstr(e, "detail"), "reading the mesh"));
    char inst[96];
    snprintf(inst, sizeof inst, "/v1/jobs/%s", job);
    assert_string_equal(jstr(e, "instance"), inst);
    json_decref(o);
    /* A failed job is retried by posting again: a new job. */
    char job2[64];
    assert_int_equal(post_binding(mid, cid, "mvc", "fp64", "{}", job2, NULL), 202);
    assert_string_not_equal(job, job2);
    json_decref(wait_job(job2, 30));
    free(ctext);
    free(ptext);
    cb_mesh_free(&cage);
    cb_mesh_free(&pts);
    server_down(&s, 1);
}

static void a_job_interrupted_by_a_restart_finishes_after_it(void **state)
{
    (void)state;
    server_ctx s;
    server_init(&s, "cpu", 1);
    server_up(&s);
    cb_mesh cage, pts;
    size_t clen, plen;
    assert_int_equal(fx_icosphere(&cage, 2, 1.0), CB_OK);
    char *ctext = obj_text(&cage, &clen), *ptext = points_obj(15000, 0.5, 11, &pts, &plen);
    char cid[80], mid[80], job[64], path[128];
    upload("/v1/cages", ctext, clen, 201, cid);
    upload("/v1/meshes", ptext, plen, 201, mid);
    assert_int_equal(post_binding(mid, cid, "mvc", "fp64", "{}", job, NULL), 202);
    snprintf(path, sizeof path, "/v1/jobs/%s", job);
    int running = 0;
    long long total = 0;
    for (int i = 0; i < 2000 && !total; i++) {
        resp jr = http("GET", path, NULL, 0, NULL, NULL);
        json_t *jo = body_json(&jr);
        running = strcmp(jstr(jo, "state"), "running") == 0;
        json_t *pr = json_object_get(jo, "progress");
        if (running) total = json_integer_value(json_object_get(pr, "total"));
        if (running && total) {
            char ra[8];
            assert_string_equal(header(&jr, "Retry-After", ra, sizeof ra), "1");
            assert_true(json_integer_value(json_object_get(pr, "done")) <= total);
        }
        json_decref(jo);
        resp_free(&jr);
        if (!total) usleep(5000);
    }
    assert_true(running);
    assert_int_equal(total, 15000); /* progress counts the mesh's points */
    server_down(&s, 0);

    /* Stopped mid-job: the store holds it as queued again. */
    cbd_store *st;
    char msg[256];
    cbd_job_row row;
    assert_int_equal(cbd_store_open(s.dir, &st, msg, sizeof msg), 0);
    assert_int_equal(cbd_store_job_get(st, job, &row), 1);
    assert_string_equal(row.state, "queued");
    cbd_job_row_free(&row);
    cbd_store_close(st);

    server_up(&s);
    json_t *o = wait_job(job, 60);
    assert_non_null(o);
    assert_string_equal(jstr(o, "state"), "succeeded");
    char bpath[200];
    snprintf(bpath, sizeof bpath, "/v1/bindings/%s", jstr(o, "binding"));
    json_decref(o);
    resp r = http("GET", bpath, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    o = body_json(&r);
    assert_int_equal(json_integer_value(json_object_get(o, "points")), 15000);
    size_t cols = (size_t)json_integer_value(json_object_get(o, "columns"));
    assert_int_equal(cols, cage.nverts);
    json_decref(o);
    resp_free(&r);
    /* ... and its weights are downloadable. */
    snprintf(bpath + strlen(bpath), sizeof bpath - strlen(bpath), "/weights?dtype=f32");
    r = http("GET", bpath, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    char sh[64];
    snprintf(sh, sizeof sh, "(15000, %zu)", cols);
    size_t off = npy_check(r.body, r.len, "<f4", sh);
    assert_int_equal(r.len, off + 15000 * cols * 4);
    resp_free(&r);
    /* Uploads survived the restart too. */
    upload("/v1/cages", ctext, clen, 200, cid);
    free(ctext);
    free(ptext);
    cb_mesh_free(&cage);
    cb_mesh_free(&pts);
    server_down(&s, 1);
}

/* An upload racing a delete of the same content: the delete checks for the
 * object's row and unlinks the blob; an upload that found the blob already
 * present and inserted its row afterwards used to leave a row whose blob
 * was gone (GET answered 200, ?download=1 answered 500). */
typedef struct race_ctx {
    cbd_store *store;
    pthread_barrier_t *bar;
    const char *id;
    int put;
    int rc;
} race_ctx;

static void race_upload(race_ctx *c)
{
    char tmp[1200];
    int fd = cbd_store_temp(c->store, tmp, sizeof tmp);
    c->rc = fd < 0 || write(fd, "abc", 3) != 3;
    if (fd >= 0) close(fd);
    if (c->bar) /* racing: meet the delete right at the commit */
        pthread_barrier_wait(c->bar);
    if (!c->rc)
        c->rc = cbd_store_commit_object(c->store, "meshes", tmp, c->id, 3, "model/obj", "{}");
}

/* The weights blob "abc" committed with binding row id (put == 2). */
static void race_bind(race_ctx *c, const char *binding)
{
    char tmp[1200];
    cbd_binding_row b;
    memset(&b, 0, sizeof b);
    snprintf(b.id, sizeof b.id, "%s", binding);
    snprintf(b.mesh, sizeof b.mesh, "m");
    snprintf(b.cage, sizeof b.cage, "c");
    snprintf(b.weights, sizeof b.weights, "%s", c->id);
    b.meta = (char *)"{}";
    int fd = cbd_store_temp(c->store, tmp, sizeof tmp);
    c->rc = fd < 0 || write(fd, "abc", 3) != 3;
    if (fd >= 0) close(fd);
    if (c->bar) pthread_barrier_wait(c->bar);
    if (!c->rc) c->rc = cbd_store_commit_binding(c->store, tmp, 3, &b);
}

/* A scratch store for the races, on tmpfs when there is one: they commit
 * thousands of times, and with synchronous=FULL every commit waits for the
 * disk, which is not what they test. */
static void race_dir(char *dir, size_t cap)
{
    struct stat sb;
    int shm = stat("/dev/shm", &sb) == 0 && S_ISDIR(sb.st_mode) &&
              access("/dev/shm", W_OK) == 0;
    snprintf(dir, cap, "%s/cagebind-race-XXXXXX", shm ? "/dev/shm" : "/tmp");
    assert_non_null(mkdtemp(dir));
}

static void *race_main(void *p)
{
    race_ctx *c = p;
    if (!c->put) pthread_barrier_wait(c->bar);
    if (c->put == 2) {
        race_bind(c, "sha256:b");
    } else if (c->put == 3) {
        pthread_barrier_wait(c->bar);
        c->rc = cbd_store_binding_delete(c->store, "sha256:a") == 0 ? 0 : 1;
    } else if (c->put) {
        race_upload(c);
    } else {
        char by[72];
        c->rc = cbd_store_object_delete(c->store, "meshes", c->id, by) == 0 ? 0 : 1;
    }
    return NULL;
}

static void an_upload_racing_a_delete_never_leaves_a_row_without_its_blob(void **state)
{
    (void)state;
    char dir[64], msg[256], path[1200];
    race_dir(dir, sizeof dir);
    cbd_store *store = NULL;
    assert_int_equal(cbd_store_open(dir, &store, msg, sizeof msg), 0);
    const char *id = "sha256:ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
    cbd_store_blob_path(store, id, path, sizeof path);
    pthread_barrier_t bar;
    pthread_barrier_init(&bar, NULL, 2);
    int orphans = 0;
    for (int round = 0; round < 1500; round++) {
        race_ctx pre = {store, NULL, id, 1, 0};
        race_upload(&pre); /* present before the race */
        assert_int_equal(pre.rc, 0);
        race_ctx up = {store, &bar, id, 1, 0}, del = {store, &bar, id, 0, 0};
        pthread_t a, b;
        assert_int_equal(pthread_create(&a, NULL, race_main, &up), 0);
        assert_int_equal(pthread_create(&b, NULL, race_main, &del), 0);
        pthread_join(a, NULL);
        pthread_join(b, NULL);
        assert_int_equal(up.rc, 0);
        struct stat sb;
        if (cbd_store_object_get(store, "meshes", id, NULL, NULL) == 1 && stat(path, &sb) != 0)
            orphans++;
        char by[72];
        cbd_store_object_delete(store, "meshes", id, by);
    }
    assert_int_equal(orphans, 0);
    assert_int_equal(cbd_store_bytes(store), 0);
    pthread_barrier_destroy(&bar);
    cbd_store_close(store);
    rm_rf(dir);
}

/* Two bindings whose weights are byte-identical share one blob: deleting
 * one while the other's job stores its weights must not unlink the blob
 * under the new row. */
static void a_binding_stored_while_its_weights_twin_is_deleted_keeps_its_blob(void **state)
{
    (void)state;
    char dir[64], msg[256], path[1200];
    race_dir(dir, sizeof dir);
    cbd_store *store = NULL;
    assert_int_equal(cbd_store_open(dir, &store, msg, sizeof msg), 0);
    const char *id = "sha256:ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
    cbd_store_blob_path(store, id, path, sizeof path);
    pthread_barrier_t bar;
    pthread_barrier_init(&bar, NULL, 2);
    int orphans = 0;
    for (int round = 0; round < 1500; round++) {
        race_ctx pre = {store, NULL, id, 2, 0};
        race_bind(&pre, "sha256:a"); /* the twin, present before the race */
        assert_int_equal(pre.rc, 0);
        race_ctx put = {store, &bar, id, 2, 0}, del = {store, &bar, id, 3, 0};
        pthread_t a, b;
        assert_int_equal(pthread_create(&a, NULL, race_main, &put), 0);
        assert_int_equal(pthread_create(&b, NULL, race_main, &del), 0);
        pthread_join(a, NULL);
        pthread_join(b, NULL);
        assert_int_equal(put.rc, 0);
        assert_int_equal(del.rc, 0);
        cbd_binding_row row;
        struct stat sb;
        assert_int_equal(cbd_store_binding_get(store, "sha256:b", &row), 1);
        orphans += stat(path, &sb) != 0;
        cbd_binding_row_free(&row);
        assert_int_equal(cbd_store_binding_delete(store, "sha256:b"), 0);
        assert_int_not_equal(stat(path, &sb), 0); /* the last user took it along */
    }
    assert_int_equal(orphans, 0);
    pthread_barrier_destroy(&bar);
    cbd_store_close(store);
    rm_rf(dir);
}

static void the_store_syncs_every_commit_to_disk(void **state)
{
    (void)state;
    char dir[] = "/tmp/cagebind-sync-XXXXXX";
    assert_non_null(mkdtemp(dir));
    cbd_store *store = NULL;
    char msg[512];
    assert_int_equal(cbd_store_open(dir, &store, msg, sizeof msg), 0);
    /* FULL (2): WAL with NORMAL (1) may lose acknowledged commits on power
     * loss. The setting is per connection: this is the daemon's own. */
    assert_int_equal(cbd_store_synchronous(store), 2);
    cbd_store_close(store);
    /* A daemon's store, reopened as a restart does, the same. */
    server_ctx s;
    server_init(&s, "cpu", 1);
    server_up(&s);
    assert_int_equal(cbd_store_synchronous(cbd_server_store(s.srv)), 2);
    server_down(&s, 1);
    rm_rf(dir);
}

int main(void)
{
    api_init();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(a_job_interrupted_by_a_restart_finishes_after_it),
        cmocka_unit_test(a_job_that_cannot_read_its_mesh_fails_with_a_problem),
        cmocka_unit_test(an_upload_racing_a_delete_never_leaves_a_row_without_its_blob),
        cmocka_unit_test(a_binding_stored_while_its_weights_twin_is_deleted_keeps_its_blob),
        cmocka_unit_test(the_store_syncs_every_commit_to_disk),
    };
    int failed = cmocka_run_group_tests_name("api_store", tests, NULL, NULL);
    api_done();
    return failed;
}
