/* POST /v1/warps: an image and a 2D cage pair in, a PNG out, with the
 * warped grid's measures in headers; bad bodies, images and cages are
 * problems with precise details. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api/harness.h"

static char *b64(const unsigned char *d, size_t n)
{
    static const char al[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    char *o = malloc(4 * (n / 3 + 1) + 1), *p = o;
    for (size_t i = 0; i < n; i += 3) {
        unsigned v = (unsigned)d[i] << 16 | (i + 1 < n ? (unsigned)d[i + 1] << 8 : 0) |
                     (i + 2 < n ? d[i + 2] : 0);
        *p++ = al[v >> 18 & 63];
        *p++ = al[v >> 12 & 63];
        *p++ = i + 1 < n ? al[v >> 6 & 63] : '=';
        *p++ = i + 2 < n ? al[v & 63] : '=';
    }
    *p = 0;
    return o;
}

/* A 64 x 64 RGB chessboard as a base64 PNG. */
static char *image_b64(void)
{
    cb_image img = {64, 64, 3, 8, malloc(64 * 64 * 3), NULL, 0, NULL};
    unsigned char *px = img.pixels;
    for (size_t i = 0; i < 64 * 64; i++)
        for (int c = 0; c < 3; c++)
            px[3 * i + (size_t)c] = (unsigned char)(((i % 64) / 8 + (i / 64) / 8) % 2
                                                        ? 30 + c
                                                        : 220 - c);
    void *png;
    size_t len;
    assert_int_equal(cb_image_write_png_memory(&img, &png, &len, NULL), CB_OK);
    char *s = b64(png, len);
    free(png);
    cb_image_free(&img);
    return s;
}

static resp post_warp(const char *body)
{
    return http("POST", "/v1/warps", body, strlen(body), "Content-Type: application/json",
                NULL);
}

static void a_warp_answers_a_png_of_the_image_with_the_grid_measures(void **state)
{
    char *img = image_b64(), body[40000];
    snprintf(body, sizeof body,
             "{\"image\": \"%s\", \"cage\": [[8, 8], [56, 8], [56, 56], [8, 56]], "
             "\"deformed\": [[8, 8], [56, 8], [56, 56], [8, 56]], \"method\": \"green\"}",
             img);
    resp r = post_warp(body);
    assert_int_equal(r.status, 200);
    char ct[64], cells[32];
    assert_non_null(header(&r, "Content-Type", ct, sizeof ct));
    assert_string_equal(ct, "image/png");
    assert_non_null(header(&r, "X-Warp-Cells", cells, sizeof cells));
    assert_true(atoi(cells) >= 121); /* the 12 x 12 cells, less those on the edge */
    cb_image out;
    assert_int_equal(cb_image_read_memory(r.body, r.len, "reply", 0, &out, NULL), CB_OK);
    assert_int_equal(out.width, 64);
    assert_int_equal(out.channels, 4);
    const unsigned char *px = out.pixels;
    assert_int_equal(px[(32 * 64 + 32) * 4 + 3], 255); /* inside: opaque */
    assert_int_equal(px[(2 * 64 + 2) * 4 + 3], 0);     /* outside: transparent */
    cb_image_free(&out);
    resp_free(&r);

    /* clockwise cages are reversed, both of them; keep_outside keeps RGB */
    snprintf(body, sizeof body,
             "{\"image\": \"%s\", \"cage\": [[8, 8], [8, 56], [56, 56], [56, 8]], "
             "\"deformed\": [[10, 8], [8, 50], [56, 56], [50, 8]], \"keep_outside\": true, "
             "\"grid\": 8, \"method\": \"harmonic\"}",
             img);
    r = post_warp(body);
    assert_int_equal(r.status, 200);
    assert_int_equal(cb_image_read_memory(r.body, r.len, "reply", 0, &out, NULL), CB_OK);
    assert_int_equal(out.channels, 3);
    cb_image_free(&out);
    resp_free(&r);
    free(img);
}

static void bad_warp_requests_are_problems_naming_the_field(void **state)
{
    char *img = image_b64(), body[40000];
    static const struct {
        const char *fmt;
        long status;
        const char *slug;
    } cases[] = {
        {"{\"image\": \"%s\", \"cage\": [[0, 0], [9, 9], [9, 0], [0, 9]], \"deformed\": [[0, "
         "0], "
         "[9, 9], [9, 0], [0, 9]]}",
         422, "cage-refused"},
        {"{\"image\": \"%s\", \"cage\": [[0, 0], [9, 0], [0, 9]], \"deformed\": [[0, 0], [9, "
         "0]]}",
         422, "cage-mismatch"},
        {"{\"image\": \"%s\", \"cage\": [[0, 0], [9, 0], [0, 9]], \"deformed\": [[0, 0], [9, "
         "0], "
         "[0, 9]], \"method\": \"cubic\"}",
         400, "bad-field"},
        {"{\"image\": \"%s\", \"cage\": [[0, 0], [9, 0], [0]], \"deformed\": []}", 400,
         "bad-field"},
        {"{\"image\": \"%s\", \"cage\": [], \"deformed\": [], \"colour\": 1}", 400,
         "unknown-field"},
        {"{\"image\": \"%s\", \"cage\": [[0, 0], [9, 0], [0, 9]], \"deformed\": [[0, 0], [9, "
         "0], "
         "[0, 9]], \"grid\": 0}",
         400, "bad-field"},
        {"{\"image\": \"%s\"}", 400, "missing-field"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
        const char *at = strstr(cases[i].fmt, "%s");
        snprintf(body, sizeof body, "%.*s%s%s", (int)(at - cases[i].fmt), cases[i].fmt, img,
                 at + 2);
        resp r = post_warp(body);
        json_t *p = assert_problem(&r, cases[i].status, cases[i].slug);
        json_decref(p);
        resp_free(&r);
    }
    const char *bodies[] = {
        "{\"image\": \"not base64!\", \"cage\": [], \"deformed\": []}",
        "{\"image\": \"R0lGODlh\", \"cage\": [[0, 0], [9, 0], [0, 9]], \"deformed\": [[0, 0], "
        "[9, "
        "0], [0, 9]]}",
        "[1, 2]",
        "{\"image\": ",
    };
    const long status[] = {400, 422, 400, 400};
    const char *slugs[] = {"bad-field", "image-parse", "malformed-json", "malformed-json"};
    for (size_t i = 0; i < 4; i++) {
        resp r = post_warp(bodies[i]);
        json_decref(assert_problem(&r, status[i], slugs[i]));
        resp_free(&r);
    }
    resp r = http("POST", "/v1/warps", "x", 1, "Content-Type: image/png", NULL);
    json_decref(assert_problem(&r, 415, "unsupported-media-type"));
    resp_free(&r);
    free(img);
}

int main(void)
{
    api_init();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(a_warp_answers_a_png_of_the_image_with_the_grid_measures),
        cmocka_unit_test(bad_warp_requests_are_problems_naming_the_field),
    };
    int failed = cmocka_run_group_tests_name("api_warp", tests, api_main_setup,
                                             api_main_teardown);
    api_done();
    return failed;
}
