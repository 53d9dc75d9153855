/* What the web viewer needs from the daemon: its static files under /ui/
 * (types, ETags, no path outside the embedded table) and the geometry of
 * meshes and cages. One daemon for the file (tests/api/harness.h); each test
 * uploads its own objects. The page itself is tested in a browser:
 * tests/browser/test_ui.py. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "api/harness.h"

/* The status of a request sent byte for byte as given (curl would resolve
 * "..": the daemon must see them). */
static long raw_status(const char *target)
{
    int port = atoi(strrchr(g_base, ':') + 1);
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    assert_true(fd >= 0);
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons((unsigned short)port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    assert_int_equal(connect(fd, (struct sockaddr *)&a, sizeof a), 0);
    char req[512];
    int n = snprintf(req, sizeof req, "GET %s HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
                     target);
    assert_int_equal(write(fd, req, (size_t)n), n);
    char buf[64] = "";
    ssize_t got = read(fd, buf, sizeof buf - 1);
    close(fd);
    assert_true(got > 12);
    buf[got] = 0;
    assert_memory_equal(buf, "HTTP/1.1 ", 9);
    return atol(buf + 9);
}

static void the_viewer_is_served_with_its_types_and_etags(void **state)
{
    (void)state;
    static const struct {
        const char *path, *ctype, *needle;
    } files[] = {
        {"/ui/", "text/html; charset=utf-8", "<script src=\"app.js\""},
        {"/ui/index.html", "text/html; charset=utf-8", "<script src=\"three.min.js\""},
        {"/ui/app.js", "text/javascript; charset=utf-8", "window.__cagebind"},
        {"/ui/style.css", "text/css; charset=utf-8", ".panel"},
        {"/ui/three.min.js", "text/javascript; charset=utf-8", "REVISION=\"111\""},
        {"/ui/OrbitControls.js", "text/javascript; charset=utf-8", "OrbitControls"},
    };
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        resp r = http("GET", files[i].path, NULL, 0, NULL, NULL);
        assert_int_equal(r.status, 200);
        char v[256], etag[64], inm[96];
        assert_string_equal(header(&r, "Content-Type", v, sizeof v), files[i].ctype);
        assert_non_null(strstr(r.body, files[i].needle));
        assert_string_equal(header(&r, "Cache-Control", v, sizeof v), "no-cache");
        assert_string_equal(header(&r, "X-Content-Type-Options", v, sizeof v), "nosniff");
        assert_non_null(header(&r, "Content-Security-Policy", v, sizeof v));
        assert_non_null(strstr(v, "default-src 'self'"));
        assert_non_null(header(&r, "ETag", etag, sizeof etag));
        assert_int_equal(strlen(etag), strlen("\"ui-\"") + 16);
        resp_free(&r);
        snprintf(inm, sizeof inm, "If-None-Match: %s", etag);
        r = http("GET", files[i].path, NULL, 0, inm, NULL);
        assert_int_equal(r.status, 304);
        assert_int_equal(r.len, 0);
        assert_string_equal(header(&r, "ETag", v, sizeof v), etag);
        resp_free(&r);
    }
    /* Different files, different tags. */
    char e1[64], e2[64];
    resp a = http("GET", "/ui/app.js", NULL, 0, NULL, NULL),
         b = http("GET", "/ui/style.css", NULL, 0, NULL, NULL);
    assert_string_not_equal(header(&a, "ETag", e1, sizeof e1),
                            header(&b, "ETag", e2, sizeof e2));
    resp_free(&a);
    resp_free(&b);
}

static void the_viewer_reads_its_deep_links_and_refuses_other_parameters(void **state)
{
    (void)state;
    resp r = http("GET", "/ui/?binding=sha256:00&test=1", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);
    r = http("GET", "/ui/?compare=a,b&job=job-1", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    resp_free(&r);
    r = http("GET", "/ui/?token=x", NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 400, "unknown-parameter"));
    resp_free(&r);
    /* Without the slash: 308 to /ui/, the query kept (encoded again). */
    r = http("GET", "/ui?compare=a,b&binding=x%20y", NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 308);
    char loc[256];
    assert_string_equal(header(&r, "Location", loc, sizeof loc), "/ui/"
                                                                 "?compare=a,b&binding=x%20y");
    resp_free(&r);
    r = http("POST", "/ui/", "x", 1, "Content-Type: text/plain", NULL);
    json_decref(assert_problem(&r, 405, "method-not-allowed"));
    resp_free(&r);
}

static void no_path_outside_the_viewer_files_is_served(void **state)
{
    (void)state;
    const char *bad[] = {"/ui/nothing.js", "/ui/app.js.bak", "/ui/APP.JS", "/ui/%2e%2e"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        resp r = http("GET", bad[i], NULL, 0, NULL, NULL);
        json_t *o = assert_problem(&r, 404, "not-found");
        json_decref(o);
        resp_free(&r);
    }
    /* libmicrohttpd decodes %00 and the name ends there: the file named
     * before it, with its own type, never what the suffix claims. */
    resp r = http("GET", "/ui/app.js%00.html", NULL, 0, NULL, NULL);
    char v[128];
    assert_int_equal(r.status, 200);
    assert_string_equal(header(&r, "Content-Type", v, sizeof v), "text/javascript; "
                                                                 "charset=utf-8");
    resp_free(&r);
    /* Sent as is: dot segments and encoded slashes never reach a file. */
    const char *raw[] = {"/ui/.",
                         "/ui/..",
                         "/ui/../v1/devices",
                         "/ui/../../etc/passwd",
                         "/ui/..%2f..%2fetc%2fpasswd",
                         "/ui/%2e%2e/%2e%2e/server/ui.c",
                         "/ui/./app.js/..",
                         "/ui//etc/passwd"};
    for (size_t i = 0; i < sizeof raw / sizeof raw[0]; i++) {
        long st = raw_status(raw[i]);
        if (st != 404) fprintf(stderr, "GET %s: %ld\n", raw[i], st);
        assert_int_equal(st, 404);
    }
    assert_int_equal(raw_status("/ui/app.js"), 200);
}

static void json_reals(json_t *arr, double *out, size_t n)
{
    assert_true(json_is_array(arr));
    assert_int_equal(json_array_size(arr), n);
    for (size_t i = 0; i < n; i++) out[i] = json_number_value(json_array_get(arr, i));
}

static void geometry_gives_positions_bit_for_bit_and_the_triangles(void **state)
{
    (void)state;
    api_pair p;
    pair_setup(&p, __func__);
    char path[200];
    snprintf(path, sizeof path, "/v1/meshes/%s/geometry", p.mesh_id);
    resp r = http("GET", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    json_t *o = body_json(&r);
    assert_string_equal(jstr(o, "id"), p.mesh_id);
    assert_string_equal(jstr(o, "kind"), "mesh");
    assert_int_equal(json_integer_value(json_object_get(o, "vertices")), p.mesh.nverts);
    assert_int_equal(json_integer_value(json_object_get(o, "triangles")), p.mesh.ntris);
    double *v = malloc(3 * p.mesh.nverts * sizeof *v);
    assert_non_null(v);
    json_reals(json_object_get(o, "positions"), v, 3 * p.mesh.nverts);
    assert_memory_equal(v, p.mesh.verts, 3 * p.mesh.nverts * sizeof *v);
    free(v);
    json_t *idx = json_object_get(o, "indices");
    assert_int_equal(json_array_size(idx), 3 * p.mesh.ntris);
    for (size_t i = 0; i < 3 * p.mesh.ntris; i++)
        assert_int_equal(json_integer_value(json_array_get(idx, i)), p.mesh.tris[i]);
    json_decref(o);
    char etag[120], inm[140];
    assert_non_null(header(&r, "ETag", etag, sizeof etag));
    char want[120];
    snprintf(want, sizeof want, "\"%s;geometry\"", p.mesh_id);
    assert_string_equal(etag, want);
    resp_free(&r);
    snprintf(inm, sizeof inm, "If-None-Match: %s", etag);
    r = http("GET", path, NULL, 0, inm, NULL);
    assert_int_equal(r.status, 304);
    resp_free(&r);

    /* The cage: 8 corners, 12 triangles, outward (a positive volume). */
    snprintf(path, sizeof path, "/v1/cages/%s/geometry", p.cage_id);
    r = http("GET", path, NULL, 0, NULL, NULL);
    assert_int_equal(r.status, 200);
    o = body_json(&r);
    assert_string_equal(jstr(o, "kind"), "cage");
    assert_int_equal(json_integer_value(json_object_get(o, "vertices")), 8);
    assert_int_equal(json_integer_value(json_object_get(o, "triangles")), 12);
    double cv[24];
    json_reals(json_object_get(o, "positions"), cv, 24);
    idx = json_object_get(o, "indices");
    double vol = 0;
    for (size_t t = 0; t < 12; t++) {
        const double *a = cv + 3 * json_integer_value(json_array_get(idx, 3 * t)),
                     *b = cv + 3 * json_integer_value(json_array_get(idx, 3 * t + 1)),
                     *c = cv + 3 * json_integer_value(json_array_get(idx, 3 * t + 2));
        vol += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
                a[2] * (b[0] * c[1] - b[1] * c[0])) /
               6.0;
    }
    assert_true(vol > 7.99 && vol < 8.01);
    json_decref(o);
    resp_free(&r);
    pair_free(&p);
}

static void geometry_of_an_unknown_or_malformed_id_is_404(void **state)
{
    (void)state;
    const char *paths[] = {
        "/v1/meshes/sha256:0000000000000000000000000000000000000000000000000000000000000000/"
        "geometry",
        "/v1/cages/sha256:0000000000000000000000000000000000000000000000000000000000000000/"
        "geometry",
        "/v1/meshes/not-an-id/geometry",
        "/v1/cages/..%2f..%2fcagebind.db/geometry",
    };
    for (size_t i = 0; i < sizeof paths / sizeof paths[0]; i++) {
        resp r = http("GET", paths[i], NULL, 0, NULL, NULL);
        json_t *o = assert_problem(&r, 404, "not-found");
        /* The last decodes to a path of no route. */
        if (i < 3)
            assert_non_null(
                strstr(detail_of(o), i % 2 ? "no cage with id" : "no mesh with id"));
        json_decref(o);
        resp_free(&r);
    }
    resp r = http("GET", "/v1/meshes/not-an-id/geometry?x=1", NULL, 0, NULL, NULL);
    json_decref(assert_problem(&r, 400, "unknown-parameter"));
    resp_free(&r);
}

int main(void)
{
    api_init();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(the_viewer_is_served_with_its_types_and_etags),
        cmocka_unit_test(the_viewer_reads_its_deep_links_and_refuses_other_parameters),
        cmocka_unit_test(no_path_outside_the_viewer_files_is_served),
        cmocka_unit_test(geometry_gives_positions_bit_for_bit_and_the_triangles),
        cmocka_unit_test(geometry_of_an_unknown_or_malformed_id_is_404),
    };
    int failed = cmocka_run_group_tests_name("api_ui", tests, api_main_setup,
                                             api_main_teardown);
    api_done();
    return failed;
}
