/* POST /v1/warps: one image warped by a 2D cage pair, answered as a PNG.
 * The body is JSON: the image in base64 (PNG or JPEG), the rest and the
 * deformed cage as [[x, y], ...] in the image's pixels, the method and the
 * warp's options (README, docs/openapi.yaml). */
#include "cbd.h"

#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* A server answers for its memory: images above this many pixels are 413
 * before any pixel is decoded (the CLI's default is 256 Mi). */
#define WARP_MAX_PIXELS ((size_t)64 << 20)

static int b64v(unsigned char c)
{
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+' || c == '-') return 62;
    if (c == '/' || c == '_') return 63;
    return -1;
}

/* RFC 4648 base64 (either alphabet, padding optional, no whitespace):
 * malloc'ed bytes, or NULL when the text is not base64 (or no memory:
 * *oom). */
static unsigned char *b64_decode(const char *s, size_t len, size_t *out_len, int *oom)
{
    *oom = 0;
    while (len && s[len - 1] == '=') len--;
    if (len % 4 == 1) return NULL;
    unsigned char *out = malloc(len / 4 * 3 + 3);
    if (!out) {
        *oom = 1;
        return NULL;
    }
    size_t o = 0;
    unsigned acc = 0;
    int bits = 0;
    for (size_t i = 0; i < len; i++) {
        int v = b64v((unsigned char)s[i]);
        if (v < 0) {
            free(out);
            return NULL;
        }
        acc = (acc << 6) | (unsigned)v;
        bits += 6;
        if (bits >= 8) {
            bits -= 8;
            out[o++] = (unsigned char)(acc >> bits);
        }
    }
    *out_len = o;
    return out;
}

/* A cage field: [[x, y], ...] of finite numbers. 0, or -1 with a reply. */
static int cage_field(cbd_request *rq, cbd_reply *rp, json_t *v, const char *name, cb_cage2d *c)
{
    if (!json_is_array(v)) {
        cbd_reply_problem(rp, rq, 400, "bad-field", "%s: expected an array of [x, y] pairs",
                          name);
        return -1;
    }
    size_t n = json_array_size(v);
    if (n > CB_CAGE2D_MAX_VERTS) {
        cbd_reply_problem(rp, rq, 422, "too-large", "%s: %zu vertices, more than %d", name, n,
                          CB_CAGE2D_MAX_VERTS);
        return -1;
    }
    c->xy = malloc(2 * (n ? n : 1) * sizeof *c->xy);
    if (!c->xy) {
        cbd_reply_problem(rp, rq, 500, "out-of-memory", "out of memory");
        return -1;
    }
    c->n = n;
    for (size_t i = 0; i < n; i++) {
        json_t *e = json_array_get(v, i);
        json_t *x = json_array_get(e, 0), *y = json_array_get(e, 1);
        if (!json_is_array(e) || json_array_size(e) != 2 || !json_is_number(x) ||
            !json_is_number(y)) {
            cbd_reply_problem(rp, rq, 400, "bad-field", "%s[%zu]: expected an [x, y] pair",
                              name, i);
            return -1;
        }
        c->xy[2 * i] = json_number_value(x);
        c->xy[2 * i + 1] = json_number_value(y);
    }
    return 0;
}

void cbd_h_warp(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    void *data = NULL, *png = NULL;
    size_t size = 0, png_len = 0, raw_len = 0;
    unsigned char *raw = NULL;
    json_t *root = NULL;
    json_error_t je;
    cb_image in = {0}, out = {0};
    cb_cage2d rest = {0}, def = {0};
    cb_error err = {0};
    if (cbd_map_file(rq->body_path, &data, &size)) {
        cbd_reply_problem(rp, rq, 500, "store-failed", "cannot read the request body");
        goto cleanup;
    }
    root = json_loadb(data, size, 0, &je);
    if (!root || !json_is_object(root)) {
        if (root)
            cbd_reply_problem(rp, rq, 400, "malformed-json",
                              "the body must be a JSON object {image, cage, deformed, ...}");
        else
            cbd_reply_problem(rp, rq, 400, "malformed-json",
                              "malformed JSON at line %d, column %d (byte %d): %s", je.line,
                              je.column, je.position, je.text);
        goto cleanup;
    }
    static const char *const fields[] = {"image", "cage",         "deformed", "method",
                                         "grid",  "keep_outside", "backward"};
    const char *key;
    json_t *val;
    json_object_foreach(root, key, val)
    {
        size_t i = 0;
        while (i < sizeof fields / sizeof *fields && strcmp(key, fields[i])) i++;
        if (i == sizeof fields / sizeof *fields) {
            cbd_reply_problem(rp, rq, 400, "unknown-field",
                              "unknown field '%s' (expected image, cage, deformed, method, "
                              "grid, keep_outside, backward)",
                              key);
            goto cleanup;
        }
    }
    json_t *jimg = json_object_get(root, "image"), *jm = json_object_get(root, "method");
    json_t *jg = json_object_get(root, "grid"), *jk = json_object_get(root, "keep_outside");
    json_t *jb = json_object_get(root, "backward");
    if (!json_is_string(jimg) || !json_object_get(root, "cage") ||
        !json_object_get(root, "deformed")) {
        cbd_reply_problem(rp, rq, 400, "missing-field",
                          "image (a base64 string), cage and deformed are required");
        goto cleanup;
    }
    cb_warp_options wo = {0};
    if (jm) {
        int m = json_is_string(jm) ? cb_method2d_from_name(json_string_value(jm)) : -1;
        if (m < 0) {
            cbd_reply_problem(rp, rq, 400, "bad-field",
                              "method: expected \"mvc\", \"green\" or \"harmonic\"");
            goto cleanup;
        }
        wo.method = (cb_method2d)m;
    }
    if (jg) {
        double g = json_is_number(jg) ? json_number_value(jg) : NAN;
        if (!(g >= 1 && g <= 4096)) {
            cbd_reply_problem(rp, rq, 400, "bad-field",
                              "grid: a cell size in pixels in [1, 4096]");
            goto cleanup;
        }
        wo.grid = g;
    }
    if ((jk && !json_is_boolean(jk)) || (jb && !json_is_boolean(jb))) {
        cbd_reply_problem(rp, rq, 400, "bad-field", "keep_outside and backward are booleans");
        goto cleanup;
    }
    wo.keep_outside = jk && json_is_true(jk);
    wo.backward = jb && json_is_true(jb);
    int oom;
    raw = b64_decode(json_string_value(jimg), json_string_length(jimg), &raw_len, &oom);
    if (!raw) {
        if (oom)
            cbd_reply_problem(rp, rq, 500, "out-of-memory", "out of memory");
        else
            cbd_reply_problem(rp, rq, 400, "bad-field", "image: not base64 text");
        goto cleanup;
    }
    if (cage_field(rq, rp, json_object_get(root, "cage"), "cage", &rest) ||
        cage_field(rq, rp, json_object_get(root, "deformed"), "deformed", &def))
        goto cleanup;
    cb_result r = cb_image_read_memory(raw, raw_len, "image", WARP_MAX_PIXELS, &in, &err);
    if (r == CB_ERR_LIMIT) {
        cbd_reply_problem(rp, rq, 413, "image-too-large", "%s", err.message);
        goto cleanup;
    }
    if (r == CB_ERR_NOMEM) {
        cbd_reply_problem(rp, rq, 500, "out-of-memory", "%s", err.message);
        goto cleanup;
    }
    if (r) {
        cbd_reply_problem(rp, rq, 422, "image-parse", "%s", err.message);
        goto cleanup;
    }
    cb_cage2d_report rep;
    r = cb_cage2d_check(&rest, &rep, &err);
    if (r) {
        cbd_reply_problem(rp, rq, 422, "cage-refused", "cage refused: %s",
                          rep.reason[0] ? rep.reason : err.message);
        goto cleanup;
    }
    if (def.n != rest.n) {
        cbd_reply_problem(rp, rq, 422, "cage-mismatch",
                          "deformed has %zu vertices, cage has %zu", def.n, rest.n);
        goto cleanup;
    }
    if (rep.flipped) cb_cage2d_reverse(&def);
    cb_warp_stats st;
    r = cb_warp_image(&in, &rest, &def, &wo, &out, &st, &err);
    if (!r) r = cb_image_write_png_memory(&out, &png, &png_len, &err);
    if (r) {
        int status = r == CB_ERR_NOMEM || r == CB_ERR_INTERNAL ? 500 : 422;
        cbd_reply_problem(rp, rq, status, status == 500 ? "warp-failed" : "bad-warp", "%s",
                          err.message);
        goto cleanup;
    }
    cbd_reply_header(rp, "X-Warp-Cells", "%zu", st.measures.cells);
    if (st.measures.cells) {
        cbd_reply_header(rp, "X-Warp-Angle-Deviation", "%.6g", st.measures.angle_dev_mean);
        cbd_reply_header(rp, "X-Warp-Area-Ratio", "%.6g", st.measures.area_ratio_mean);
    }
    cbd_reply_body(rp, 200, "image/png", png, png_len);
    png = NULL;
cleanup:
    free(png);
    free(raw);
    json_decref(root);
    cb_image_free(&in);
    cb_image_free(&out);
    cb_cage2d_free(&rest);
    cb_cage2d_free(&def);
    if (data) cbd_unmap_file(data, size);
}
