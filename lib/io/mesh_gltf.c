/* glTF 2.0 meshes (Khronos glTF 2.0 Specification, docs/REFERENCES.md):
 * .glb containers and .gltf JSON whose buffers are embedded as base64
 * data: URIs. Debian packages no C glTF library and nothing outside it may
 * be vendored, so this is the project's own reader, fuzzed as the others
 * are; JSON goes through jansson. The first primitive of the first (or the
 * named) mesh is read: float VEC3 positions and u8 / u16 / u32 indices (or
 * none), mode TRIANGLES, in the mesh's local space (node transforms are not
 * applied). The writer gives a read file back with the POSITION (and
 * NORMAL) accessor's values and min / max replaced, every other byte kept,
 * or makes a new file from the triangles. */
#include "io/mesh_io_internal.h"

#include <assert.h>
#include <jansson.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define GLB_JSON 0x4E4F534Au /* "JSON" */
#define GLB_BIN 0x004E4942u  /* "BIN\0" */
#define GL_FLOAT 5126

typedef struct gl_buf {
    int loaded;
    unsigned char *p; /* the buffer's bytes (owned: decoded; else into the file) */
    size_t n;         /* byteLength */
    unsigned char *owned;
    int is_bin;      /* the GLB BIN chunk */
    const char *hdr; /* data: URI: its "data:...;base64," (hdr_len bytes) */
    size_t hdr_len;
} gl_buf;

typedef struct gl_doc {
    const char *name;
    cb_error *err;
    int glb;
    const unsigned char *file;
    size_t size;
    const char *json;
    size_t json_len, json_at; /* the JSON text and its offset in the file */
    size_t json_end;          /* GLB: end of the JSON chunk */
    unsigned char *bin;       /* GLB BIN chunk data (into file, or a copy) */
    size_t bin_len, bin_at;
    json_t *root;
    size_t nbuf;
    gl_buf *bufs;
} gl_doc;

/* An accessor resolved to bytes: element i at p + i * stride. */
typedef struct gl_acc {
    size_t index, count, ncomp, csize, stride, buffer;
    int ctype;
    unsigned char *p;
    long long file_at; /* offset of element 0 in the file, -1 when encoded */
    int has_min, has_max;
} gl_acc;

static cb_result gfail(gl_doc *d, cb_result code, long line, long long off, const char *fmt,
                       ...) CB_PRINTF(5, 6);
static cb_result gfail(gl_doc *d, cb_result code, long line, long long off, const char *fmt,
                       ...)
{
    char msg[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return cbi_fail(d->err, code, d->name, line, off, "%s", msg);
}

static uint32_t le32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static void put_le32(unsigned char *p, uint32_t v)
{
    for (int k = 0; k < 4; k++) p[k] = (unsigned char)(v >> (8 * k));
}

static float get_f32(const unsigned char *p)
{
    uint32_t u = le32(p);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

static void put_f32(unsigned char *p, float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    put_le32(p, u);
}

/* ------------------------------------------------------------------------ */
/* Base64 (RFC 4648, standard alphabet, padding optional)                     */

static int b64_value(unsigned char c)
{
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
}

/* Decodes s[0..n) into out (room for 3 * (n / 4 + 1) bytes); returns the
 * length, or -1 - (index of the first bad character). */
static long long b64_decode(const char *s, size_t n, unsigned char *out)
{
    size_t o = 0, end = n;
    while (end > 0 && s[end - 1] == '=' && n - end < 2) end--;
    uint32_t acc = 0;
    int bits = 0;
    for (size_t i = 0; i < end; i++) {
        int v = b64_value((unsigned char)s[i]);
        if (v < 0) return -1 - (long long)i;
        acc = acc << 6 | (uint32_t)v;
        bits += 6;
        if (bits >= 8) {
            bits -= 8;
            out[o++] = (unsigned char)(acc >> bits);
        }
    }
    if (bits >= 6 || (acc & ((1u << bits) - 1))) return -1 - (long long)(end ? end - 1 : 0);
    return (long long)o;
}

static const char b64_chars[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789"
                                "+/";

/* Encodes p[0..n) with padding into out (4 * ((n + 2) / 3) bytes). */
static void b64_encode(const unsigned char *p, size_t n, char *out)
{
    size_t o = 0;
    for (size_t i = 0; i < n; i += 3) {
        uint32_t v = (uint32_t)p[i] << 16;
        if (i + 1 < n) v |= (uint32_t)p[i + 1] << 8;
        if (i + 2 < n) v |= p[i + 2];
        out[o++] = b64_chars[v >> 18 & 63];
        out[o++] = b64_chars[v >> 12 & 63];
        out[o++] = i + 1 < n ? b64_chars[v >> 6 & 63] : '=';
        out[o++] = i + 2 < n ? b64_chars[v & 63] : '=';
    }
}

/* ------------------------------------------------------------------------ */
/* JSON values                                                                 */

/* obj[key] as an integer in [lo, hi]: 0, 1 when absent (*out = def), or
 * the error's code. */
static cb_result get_int(gl_doc *d, json_t *obj, const char *key, const char *path,
                         long long lo, long long hi, int required, long long def,
                         long long *out)
{
    json_t *v = json_object_get(obj, key);
    *out = def;
    if (!v) {
        if (required) return gfail(d, CB_ERR_PARSE, 0, -1, "%s.%s: missing", path, key);
        return CB_OK;
    }
    if (!json_is_integer(v) || json_integer_value(v) < lo || json_integer_value(v) > hi)
        return gfail(d, CB_ERR_PARSE, 0, -1, "%s.%s must be an integer from %lld to %lld", path,
                     key, lo, hi);
    *out = json_integer_value(v);
    return CB_OK;
}

/* root[key][i] as an object. */
static cb_result get_item(gl_doc *d, const char *key, long long i, const char *from,
                          json_t **out)
{
    json_t *a = json_object_get(d->root, key);
    size_t n = json_is_array(a) ? json_array_size(a) : 0;
    if (a && !json_is_array(a))
        return gfail(d, CB_ERR_PARSE, 0, -1, "%s must be an array", key);
    if (i < 0 || (size_t)i >= n)
        return gfail(d, CB_ERR_RANGE, 0, -1, "%s: %s[%lld] does not exist (the file has %zu)",
                     from, key, i, n);
    *out = json_array_get(a, (size_t)i);
    if (!json_is_object(*out))
        return gfail(d, CB_ERR_PARSE, 0, -1, "%s[%lld] must be an object", key, i);
    return CB_OK;
}

/* ------------------------------------------------------------------------ */
/* The JSON text: locating values to replace                                   */

static size_t js_ws(const char *s, size_t n, size_t i)
{
    while (i < n && (s[i] == ' ' || s[i] == '\t' || s[i] == '\n' || s[i] == '\r')) i++;
    return i;
}

static size_t js_string_end(const char *s, size_t n, size_t i)
{
    for (i++; i < n; i++) {
        if (s[i] == '\\')
            i++;
        else if (s[i] == '"')
            return i + 1;
    }
    return n;
}

/* The end of the value at i (text already validated by jansson). */
static size_t js_skip(const char *s, size_t n, size_t i)
{
    i = js_ws(s, n, i);
    if (i >= n) return n;
    if (s[i] == '"') return js_string_end(s, n, i);
    if (s[i] == '{' || s[i] == '[') {
        int depth = 0;
        for (; i < n; i++) {
            if (s[i] == '"') {
                i = js_string_end(s, n, i) - 1;
            } else if (s[i] == '{' || s[i] == '[') {
                depth++;
            } else if (s[i] == '}' || s[i] == ']') {
                if (--depth == 0) return i + 1;
            }
        }
        return n;
    }
    while (i < n && s[i] && !strchr(",]} \t\r\n", s[i])) i++;
    return i;
}

static int js_key_is(const char *k, size_t len, const char *key)
{
    if (len < 2) return 0;
    if (!memchr(k, '\\', len))
        return len - 2 == strlen(key) && memcmp(k + 1, key, len - 2) == 0;
    json_t *v = json_loadb(k, len, JSON_DECODE_ANY, NULL);
    int eq = v && json_is_string(v) && strcmp(json_string_value(v), key) == 0;
    json_decref(v);
    return eq;
}

/* Object at i: the span of member key's value; -1 when absent. */
static int js_member(const char *s, size_t n, size_t i, const char *key, size_t *vs, size_t *ve)
{
    i = js_ws(s, n, i);
    if (i >= n || s[i] != '{') return -1;
    for (i++;;) {
        i = js_ws(s, n, i);
        if (i >= n || s[i] != '"') return -1;
        size_t ks = i, ke = js_string_end(s, n, i);
        i = js_ws(s, n, ke);
        if (i >= n || s[i] != ':') return -1;
        size_t v0 = js_ws(s, n, i + 1), v1 = js_skip(s, n, v0);
        if (js_key_is(s + ks, ke - ks, key)) {
            *vs = v0;
            *ve = v1;
            return 0;
        }
        i = js_ws(s, n, v1);
        if (i >= n || s[i] != ',') return -1;
        i++;
    }
}

/* Array at i: the span of element k. */
static int js_element(const char *s, size_t n, size_t i, size_t k, size_t *vs, size_t *ve)
{
    i = js_ws(s, n, i);
    if (i >= n || s[i] != '[') return -1;
    for (size_t e = 0, at = i + 1;; e++) {
        size_t v0 = js_ws(s, n, at);
        if (v0 >= n || s[v0] == ']') return -1;
        size_t v1 = js_skip(s, n, v0);
        if (e == k) {
            *vs = v0;
            *ve = v1;
            return 0;
        }
        at = js_ws(s, n, v1);
        if (at >= n || s[at] != ',') return -1;
        at++;
    }
}

/* root.key[k]: the span of that object. */
static int js_item(const gl_doc *d, const char *key, size_t k, size_t *vs, size_t *ve)
{
    size_t a0, a1;
    if (js_member(d->json, d->json_len, 0, key, &a0, &a1)) return -1;
    return js_element(d->json, d->json_len, a0, k, vs, ve);
}

/* ------------------------------------------------------------------------ */
/* Container and document                                                      */

static void gl_close(gl_doc *d)
{
    json_decref(d->root);
    for (size_t i = 0; d->bufs && i < d->nbuf; i++) free(d->bufs[i].owned);
    free(d->bufs);
    memset(d, 0, sizeof *d);
}

static cb_result gl_open(gl_doc *d, const void *data, size_t size, int want_glb,
                         const char *name, cb_error *err)
{
    memset(d, 0, sizeof *d);
    d->name = name;
    d->err = err;
    d->file = data;
    d->size = size;
    const unsigned char *u = data;
    int is_glb = size >= 4 && memcmp(u, "glTF", 4) == 0;
    if (want_glb && !is_glb)
        return gfail(d, CB_ERR_FORMAT, 0, 0,
                     "not a GLB file: it does not start with the magic \"glTF\"");
    if (is_glb) {
        d->glb = 1;
        if (size < 20)
            return gfail(d, CB_ERR_TRUNCATED, 0, (long long)size,
                         "the GLB header and first chunk header need 20 bytes, the file has "
                         "%zu",
                         size);
        if (le32(u + 4) != 2)
            return gfail(d, CB_ERR_FORMAT, 0, 4, "GLB version %u: only version 2 is read",
                         (unsigned)le32(u + 4));
        uint32_t total = le32(u + 8);
        if (total > size)
            return gfail(d, CB_ERR_TRUNCATED, 0, (long long)size,
                         "the GLB header says %u bytes, the file has %zu", (unsigned)total,
                         size);
        if (total < size)
            return gfail(d, CB_ERR_PARSE, 0, (long long)total,
                         "%zu bytes after the end of the GLB (its header says %u bytes)",
                         size - total, (unsigned)total);
        uint32_t jlen = le32(u + 12);
        if (le32(u + 16) != GLB_JSON)
            return gfail(d, CB_ERR_PARSE, 0, 16, "the first GLB chunk is not of type JSON");
        if (jlen > size - 20)
            return gfail(d, CB_ERR_TRUNCATED, 0, (long long)size,
                         "the JSON chunk of %u bytes runs past the end of the file (%zu bytes "
                         "left)",
                         (unsigned)jlen, size - 20);
        d->json = (const char *)u + 20;
        d->json_at = 20;
        d->json_len = jlen;
        d->json_end = 20 + (size_t)jlen;
        size_t at = d->json_end;
        for (int chunk = 1; at < size; chunk++) {
            if (size - at < 8)
                return gfail(d, CB_ERR_TRUNCATED, 0, (long long)size,
                             "chunk %d: its 8-byte header is cut off at the end of the file",
                             chunk);
            uint32_t clen = le32(u + at), ctype = le32(u + at + 4);
            if (clen > size - at - 8)
                return gfail(d, CB_ERR_TRUNCATED, 0, (long long)size,
                             "chunk %d of %u bytes runs past the end of the file (%zu bytes "
                             "left)",
                             chunk, (unsigned)clen, size - at - 8);
            if (ctype == GLB_BIN) {
                if (chunk != 1)
                    return gfail(d, CB_ERR_PARSE, 0, (long long)at,
                                 "a BIN chunk may only be the second chunk");
                /* Written only through the copy write_patched makes. */
                d->bin = (unsigned char *)(uintptr_t)(u + at + 8);
                d->bin_len = clen;
                d->bin_at = at + 8;
            }
            at += 8 + (size_t)clen;
        }
    } else {
        d->json = data;
        d->json_len = size;
    }
    /* NUL padding some exporters write instead of spaces. Any other NUL is
     * not JSON (jansson 2.14 lets one pass after a number). */
    while (d->json_len && d->json[d->json_len - 1] == 0) d->json_len--;
    const char *nul = memchr(d->json, 0, d->json_len);
    if (nul)
        return gfail(d, CB_ERR_PARSE, d->glb ? 0 : cbio_line_of(d->json, nul),
                     d->glb ? (long long)(d->json_at + (size_t)(nul - d->json)) : -1,
                     "JSON: a NUL byte");
    json_error_t je;
    d->root = json_loadb(d->json, d->json_len, JSON_REJECT_DUPLICATES, &je);
    if (!d->root) d->root = json_loadb(d->json, d->json_len, JSON_REJECT_DUPLICATES, &je);
    if (!d->root) {
        if (cbi_json_oom(&je))
            return gfail(d, CB_ERR_NOMEM, 0, -1, "out of memory reading JSON");
        if (d->glb)
            return gfail(d, CB_ERR_PARSE, 0, (long long)d->json_at + je.position, "JSON: %s",
                         je.text);
        return gfail(d, CB_ERR_PARSE, je.line > 0 ? je.line : 1, -1, "JSON: %s", je.text);
    }
    if (!json_is_object(d->root))
        return gfail(d, CB_ERR_PARSE, 0, -1, "the glTF JSON is not an object");
    json_t *asset = json_object_get(d->root, "asset");
    const char *ver = json_string_value(json_object_get(asset, "version"));
    if (!ver) return gfail(d, CB_ERR_PARSE, 0, -1, "asset.version: missing (a string)");
    if (strncmp(ver, "2.", 2) != 0)
        return gfail(d, CB_ERR_FORMAT, 0, -1, "asset.version \"%.32s\": only glTF 2.0 is read",
                     ver);
    const char *minv = json_string_value(json_object_get(asset, "minVersion"));
    if (minv && strcmp(minv, "2.0") != 0)
        return gfail(d, CB_ERR_FORMAT, 0, -1,
                     "asset.minVersion \"%.32s\": only glTF 2.0 is read", minv);
    /* Required extensions that change how buffers or attributes are read;
     * others (materials, lights, ...) pass through. */
    json_t *req = json_object_get(d->root, "extensionsRequired");
    for (size_t i = 0; i < json_array_size(req); i++) {
        const char *x = json_string_value(json_array_get(req, i));
        if (!x)
            return gfail(d, CB_ERR_PARSE, 0, -1, "extensionsRequired[%zu] must be a string", i);
        if (strstr(x, "compression") || strstr(x, "quantization"))
            return gfail(d, CB_ERR_FORMAT, 0, -1,
                         "extensionsRequired: \"%.64s\" is not supported (its meshes cannot be "
                         "read without it)",
                         x);
    }
    json_t *bufs = json_object_get(d->root, "buffers");
    if (bufs && !json_is_array(bufs))
        return gfail(d, CB_ERR_PARSE, 0, -1, "buffers must be an array");
    d->nbuf = json_array_size(bufs);
    d->bufs = calloc(d->nbuf ? d->nbuf : 1, sizeof *d->bufs);
    if (!d->bufs) return gfail(d, CB_ERR_NOMEM, 0, -1, "out of memory");
    return CB_OK;
}

/* Buffer i's bytes, decoded on first use. */
static cb_result gl_buffer(gl_doc *d, long long i, const char *from, gl_buf **out)
{
    json_t *bo;
    cb_result r = get_item(d, "buffers", i, from, &bo);
    if (r) return r;
    gl_buf *b = &d->bufs[i];
    *out = b;
    if (b->loaded) return CB_OK;
    char path[48];
    snprintf(path, sizeof path, "buffers[%lld]", i);
    long long len;
    if ((r = get_int(d, bo, "byteLength", path, 1, LLONG_MAX, 1, 0, &len))) return r;
    json_t *uri = json_object_get(bo, "uri");
    if (!uri) {
        if (!d->glb || i != 0 || !d->bin)
            return gfail(d, CB_ERR_PARSE, 0, -1,
                         "%s: no uri, and only the first buffer of a .glb with a BIN chunk "
                         "may have none",
                         path);
        if ((unsigned long long)len > d->bin_len)
            return gfail(d, CB_ERR_TRUNCATED, 0, (long long)d->bin_at,
                         "%s.byteLength is %lld but the BIN chunk holds %zu bytes", path, len,
                         d->bin_len);
        b->p = d->bin;
        b->is_bin = 1;
    } else {
        if (!json_is_string(uri))
            return gfail(d, CB_ERR_PARSE, 0, -1, "%s.uri must be a string", path);
        /* The URI's own text: jansson 2.14 may cut a long string short when
         * an allocation fails, which would read as another URI. */
        const char *s = json_string_value(uri);
        size_t n = json_string_length(uri), o0, o1, u0, u1;
        if (js_item(d, "buffers", (size_t)i, &o0, &o1) == 0 &&
            js_member(d->json, d->json_len, o0, "uri", &u0, &u1) == 0 && u1 - u0 >= 2 &&
            !memchr(d->json + u0, '\\', u1 - u0)) {
            s = d->json + u0 + 1;
            n = u1 - u0 - 2;
        }
        const char *comma = memchr(s, ',', n);
        if (n < 5 || memcmp(s, "data:", 5) != 0)
            return gfail(d, CB_ERR_FORMAT, 0, -1,
                         "%s.uri: external files are not supported (embed the buffer as a "
                         "data: URI or use .glb)",
                         path);
        if (!comma || comma - s < 12 || memcmp(comma - 7, ";base64", 7) != 0)
            return gfail(d, CB_ERR_FORMAT, 0, -1,
                         "%s.uri: only base64 data: URIs are read (\"data:...;base64,\")",
                         path);
        size_t h = (size_t)(comma + 1 - s), enc = n - h;
        b->owned = malloc(enc / 4 * 3 + 3);
        if (!b->owned) return gfail(d, CB_ERR_NOMEM, 0, -1, "out of memory decoding %s", path);
        long long got = b64_decode(comma + 1, enc, b->owned);
        if (got < 0)
            return gfail(d, CB_ERR_PARSE, 0, -1,
                         "%s.uri: invalid base64 at character %lld (0-based) of the URI", path,
                         -got - 1 + (long long)h);
        if ((unsigned long long)got < (unsigned long long)len)
            return gfail(d, CB_ERR_TRUNCATED, 0, -1,
                         "%s.byteLength is %lld but its data: URI holds %lld bytes", path, len,
                         got);
        b->p = b->owned;
        b->hdr = s;
        b->hdr_len = h;
    }
    b->n = (size_t)len;
    b->loaded = 1;
    return CB_OK;
}

static size_t ncomp_of(const char *type)
{
    static const struct {
        const char *name;
        size_t n;
    } t[] = {{"SCALAR", 1}, {"VEC2", 2}, {"VEC3", 3}, {"VEC4", 4},
             {"MAT2", 4},   {"MAT3", 9}, {"MAT4", 16}};
    for (size_t i = 0; type && i < sizeof t / sizeof t[0]; i++)
        if (strcmp(type, t[i].name) == 0) return t[i].n;
    return 0;
}

static size_t csize_of(long long ct)
{
    switch (ct) {
    case 5120:
    case 5121: return 1;
    case 5122:
    case 5123: return 2;
    case 5125:
    case 5126: return 4;
    default: return 0;
    }
}

/* Accessor ai (what: "POSITION", "indices", ...) resolved and bounds-checked
 * against its bufferView and buffer; at most max_count elements. */
static cb_result gl_accessor(gl_doc *d, long long ai, const char *from, size_t max_count,
                             gl_acc *a)
{
    json_t *ao, *vo;
    cb_result r = get_item(d, "accessors", ai, from, &ao);
    if (r) return r;
    char path[48], vpath[48];
    snprintf(path, sizeof path, "accessors[%lld]", ai);
    memset(a, 0, sizeof *a);
    a->index = (size_t)ai;
    long long ct, count, aoff, vi, voff, vlen, stride;
    if ((r = get_int(d, ao, "componentType", path, 0, 99999, 1, 0, &ct))) return r;
    a->csize = csize_of(ct);
    if (!a->csize)
        return gfail(d, CB_ERR_PARSE, 0, -1,
                     "%s.componentType %lld is not a glTF component type", path, ct);
    a->ctype = (int)ct;
    const char *type = json_string_value(json_object_get(ao, "type"));
    a->ncomp = ncomp_of(type);
    if (!a->ncomp)
        return gfail(d, CB_ERR_PARSE, 0, -1,
                     "%s.type must be SCALAR, VEC2, VEC3, VEC4, MAT2, MAT3 or MAT4", path);
    if ((r = get_int(d, ao, "count", path, 1, LLONG_MAX, 1, 0, &count))) return r;
    if ((unsigned long long)count > max_count)
        return gfail(d, CB_ERR_LIMIT, 0, -1, "%s.count %lld is above the limit of %zu (%s)",
                     path, count, max_count, from);
    a->count = (size_t)count;
    if (json_object_get(ao, "sparse"))
        return gfail(d, CB_ERR_FORMAT, 0, -1, "%s.sparse: sparse accessors are not supported",
                     path);
    if ((r = get_int(d, ao, "byteOffset", path, 0, LLONG_MAX, 0, 0, &aoff))) return r;
    if (!json_object_get(ao, "bufferView"))
        return gfail(d, CB_ERR_FORMAT, 0, -1,
                     "%s.bufferView: missing (an accessor of zeros is not a usable %s)", path,
                     from);
    if ((r = get_int(d, ao, "bufferView", path, 0, LLONG_MAX, 1, 0, &vi))) return r;
    if ((r = get_item(d, "bufferViews", vi, path, &vo))) return r;
    snprintf(vpath, sizeof vpath, "bufferViews[%lld]", vi);
    long long bi;
    if ((r = get_int(d, vo, "buffer", vpath, 0, LLONG_MAX, 1, 0, &bi))) return r;
    if ((r = get_int(d, vo, "byteOffset", vpath, 0, LLONG_MAX, 0, 0, &voff))) return r;
    if ((r = get_int(d, vo, "byteLength", vpath, 1, LLONG_MAX, 1, 0, &vlen))) return r;
    if ((r = get_int(d, vo, "byteStride", vpath, 4, 252, 0, 0, &stride))) return r;
    if (stride % 4)
        return gfail(d, CB_ERR_PARSE, 0, -1, "%s.byteStride %lld is not a multiple of 4", vpath,
                     stride);
    gl_buf *b;
    if ((r = gl_buffer(d, bi, vpath, &b))) return r;
    if ((unsigned long long)voff > b->n || (unsigned long long)vlen > b->n - (size_t)voff)
        return gfail(d, CB_ERR_TRUNCATED, 0, -1,
                     "%s: bytes %lld + %lld run past the end of buffers[%lld] (%zu bytes)",
                     vpath, voff, vlen, bi, b->n);
    size_t elem = a->ncomp * a->csize;
    a->stride = stride ? (size_t)stride : elem;
    if (a->stride < elem)
        return gfail(d, CB_ERR_PARSE, 0, -1,
                     "%s.byteStride %zu is less than the %zu bytes of one element of %s", vpath,
                     a->stride, elem, path);
    size_t room = (size_t)vlen;
    if ((unsigned long long)aoff > room || elem > room - (size_t)aoff ||
        (a->count - 1) > (room - (size_t)aoff - elem) / a->stride)
        return gfail(d, CB_ERR_TRUNCATED, 0, -1,
                     "%s: %zu elements of %zu bytes every %zu from byte %lld run past "
                     "the end of %s (%lld bytes)",
                     path, a->count, elem, a->stride, aoff, vpath, vlen);
    if ((size_t)(voff + aoff) % a->csize)
        return gfail(d, CB_ERR_PARSE, 0, -1,
                     "%s: data at byte %lld of buffers[%lld] is not aligned to its %zu-byte "
                     "components",
                     path, voff + aoff, bi, a->csize);
    a->buffer = (size_t)bi;
    a->p = b->p + voff + aoff;
    a->file_at = b->is_bin ? (long long)(d->bin_at + (size_t)voff + (size_t)aoff) : -1;
    a->has_min = json_object_get(ao, "min") != NULL;
    a->has_max = json_object_get(ao, "max") != NULL;
    return CB_OK;
}

/* Whether two accessors' elements share a byte (writing one would change
 * the other). */
static int acc_overlap(const gl_acc *a, const gl_acc *b)
{
    if (!a->p || !b->p || a->buffer != b->buffer) return 0;
    if (a->p > b->p) {
        const gl_acc *t = a;
        a = b;
        b = t;
    }
    size_t ea = a->ncomp * a->csize, eb = b->ncomp * b->csize;
    size_t a1 = (a->count - 1) * a->stride + ea, gap = (size_t)(b->p - a->p);
    if (gap >= a1) return 0;
    if (a->stride != b->stride) return 1;
    size_t d = gap % a->stride;
    return d < ea || d + eb > a->stride;
}

/* The primitive read: meshes[mi].primitives[0], mi the mesh named mesh_name
 * or else index. */
static cb_result gl_primitive(gl_doc *d, const char *mesh_name, size_t index, size_t *mi,
                              json_t **prim, char *path, size_t cap)
{
    json_t *meshes = json_object_get(d->root, "meshes");
    if (meshes && !json_is_array(meshes))
        return gfail(d, CB_ERR_PARSE, 0, -1, "meshes must be an array");
    size_t n = json_array_size(meshes);
    if (!n) return gfail(d, CB_ERR_FORMAT, 0, -1, "meshes: the file has no mesh");
    size_t i = index;
    if (i >= n) return gfail(d, CB_ERR_RANGE, 0, -1, "meshes[%zu] does not exist", i);
    if (mesh_name) {
        for (i = 0; i < n; i++) {
            const char *nm = json_string_value(json_object_get(json_array_get(meshes, i), "nam"
                                                                                          "e"));
            if (nm && strcmp(nm, mesh_name) == 0) break;
        }
        if (i == n) {
            char names[256] = "";
            size_t len = 0;
            for (size_t k = 0; k < n && len + 4 < sizeof names; k++) {
                const char *nm = json_string_value(
                    json_object_get(json_array_get(meshes, k), "name"));
                int w = snprintf(names + len, sizeof names - len, "%s\"%s\"", k ? ", " : "",
                                 nm ? nm : "");
                if (w < 0) break;
                len += (size_t)w < sizeof names - len ? (size_t)w : sizeof names - len - 1;
            }
            return gfail(d, CB_ERR_INVALID, 0, -1, "no mesh named \"%.64s\" (meshes: %s)",
                         mesh_name, names);
        }
    }
    json_t *mo = json_array_get(meshes, i);
    if (!json_is_object(mo))
        return gfail(d, CB_ERR_PARSE, 0, -1, "meshes[%zu] must be an object", i);
    json_t *prims = json_object_get(mo, "primitives");
    if (!json_is_array(prims) || !json_array_size(prims))
        return gfail(d, CB_ERR_PARSE, 0, -1, "meshes[%zu].primitives: missing or empty", i);
    snprintf(path, cap, "meshes[%zu].primitives[0]", i);
    *prim = json_array_get(prims, 0);
    if (!json_is_object(*prim))
        return gfail(d, CB_ERR_PARSE, 0, -1, "%s must be an object", path);
    *mi = i;
    long long mode;
    cb_result r = get_int(d, *prim, "mode", path, 0, 6, 0, 4, &mode);
    if (r) return r;
    static const char *const modes[] = {"POINTS",      "LINES",     "LINE_LOOP",
                                        "LINE_STRIP",  "TRIANGLES", "TRIANGLE_STRIP",
                                        "TRIANGLE_FAN"};
    if (mode != 4)
        return gfail(d, CB_ERR_FORMAT, 0, -1,
                     "%s.mode is %lld (%s): only TRIANGLES (4) is read", path, mode,
                     modes[mode]);
    if (!json_is_object(json_object_get(*prim, "attributes")))
        return gfail(d, CB_ERR_PARSE, 0, -1, "%s.attributes: missing (an object)", path);
    return CB_OK;
}

/* attributes[name] of the primitive: 0 with *ai, 1 when absent. */
static cb_result gl_attribute(gl_doc *d, json_t *prim, const char *path, const char *name,
                              int required, long long *ai)
{
    char ap[96];
    snprintf(ap, sizeof ap, "%s.attributes", path);
    json_t *attrs = json_object_get(prim, "attributes");
    if (!json_object_get(attrs, name)) {
        *ai = -1;
        if (required) return gfail(d, CB_ERR_FORMAT, 0, -1, "%s.%s: missing", ap, name);
        return CB_OK;
    }
    return get_int(d, attrs, name, ap, 0, LLONG_MAX, 1, 0, ai);
}

static cb_result gl_positions(gl_doc *d, json_t *prim, const char *path, size_t max_v,
                              gl_acc *a)
{
    long long ai;
    cb_result r = gl_attribute(d, prim, path, "POSITION", 1, &ai);
    if (!r) r = gl_accessor(d, ai, "POSITION", max_v, a);
    if (r) return r;
    if (a->ctype != GL_FLOAT || a->ncomp != 3)
        return gfail(d, CB_ERR_FORMAT, 0, -1,
                     "accessors[%zu] (POSITION): componentType %d with %zu components: "
                     "positions must be float VEC3 (quantized positions are not read)",
                     a->index, a->ctype, a->ncomp);
    return CB_OK;
}

/* NORMAL of the primitive, when it has one (a->p NULL otherwise). */
static cb_result gl_normals(gl_doc *d, json_t *prim, const char *path, const gl_acc *pa,
                            gl_acc *a)
{
    size_t nv = pa->count;
    long long ai;
    memset(a, 0, sizeof *a);
    cb_result r = gl_attribute(d, prim, path, "NORMAL", 0, &ai);
    if (r || ai < 0) return r;
    if ((r = gl_accessor(d, ai, "NORMAL", (size_t)-1, a))) return r;
    if (a->ctype != GL_FLOAT || a->ncomp != 3 || a->count != nv)
        return gfail(d, CB_ERR_FORMAT, 0, -1,
                     "accessors[%zu] (NORMAL): normals must be float VEC3 with one per "
                     "position (%zu)",
                     a->index, nv);
    if (acc_overlap(a, pa))
        return gfail(d, CB_ERR_FORMAT, 0, -1,
                     "accessors[%zu] (NORMAL) shares bytes with accessors[%zu] (POSITION)",
                     a->index, pa->index);
    /* Kept where no face gives a vertex a new one: they must be numbers. */
    for (size_t i = 0; i < 3 * nv; i++) {
        float f = get_f32(a->p + i / 3 * a->stride + 4 * (i % 3));
        if (!isfinite(f))
            return gfail(d, CB_ERR_NONFINITE, 0,
                         a->file_at >= 0 ? a->file_at + (long long)(i / 3 * a->stride) : -1,
                         "accessors[%zu] (NORMAL): normal %zu (0-based) is not finite",
                         a->index, i / 3);
    }
    return CB_OK;
}

/* What a write changes (the positions, the normals) must share no byte with
 * anything else the primitive reads: its other attributes, its indices. */
static cb_result gl_no_aliasing(gl_doc *d, json_t *prim, const char *path, const gl_acc *pa,
                                const gl_acc *na, const gl_acc *ia)
{
    const gl_acc *w[2] = {pa, na};
    const char *wname[2] = {"POSITION", "NORMAL"};
    json_t *attrs = json_object_get(prim, "attributes"), *v;
    const char *key;
    json_object_foreach(attrs, key, v)
    {
        if (strcmp(key, "POSITION") == 0 || strcmp(key, "NORMAL") == 0) continue;
        if (!json_is_integer(v))
            return gfail(d, CB_ERR_PARSE, 0, -1, "%s.attributes.%.64s must be an integer", path,
                         key);
        gl_acc o;
        cb_result r = gl_accessor(d, json_integer_value(v), key, (size_t)-1, &o);
        if (r) return r;
        for (int k = 0; k < 2; k++)
            if (acc_overlap(&o, w[k]))
                return gfail(d, CB_ERR_FORMAT, 0, -1,
                             "accessors[%zu] (%.64s) shares bytes with accessors[%zu] (%s)",
                             o.index, key, w[k]->index, wname[k]);
    }
    for (int k = 0; k < 2; k++)
        if (acc_overlap(ia, w[k]))
            return gfail(d, CB_ERR_FORMAT, 0, -1,
                         "accessors[%zu] (indices) shares bytes with accessors[%zu] (%s)",
                         ia->index, w[k]->index, wname[k]);
    return CB_OK;
}

cb_result cbio_read_gltf(const char *data, size_t size, int glb, const char *mesh_name,
                         cbio_builder *b, size_t *mesh_index)
{
    gl_doc d;
    gl_acc pa, ia, na;
    json_t *prim;
    char path[64];
    cb_result r = gl_open(&d, data, size, glb, b->name, b->err);
    if (!r) r = gl_primitive(&d, mesh_name, 0, mesh_index, &prim, path, sizeof path);
    if (!r) r = gl_positions(&d, prim, path, b->max_v, &pa);
    if (r) goto done;
    /* Checked whatever is kept: a file reads the same with every option. */
    if ((r = gl_normals(&d, prim, path, &pa, &na))) goto done;
    memset(&ia, 0, sizeof ia);
    size_t nidx = pa.count;
    int indexed = json_object_get(prim, "indices") != NULL;
    if (indexed) {
        long long ai;
        size_t max_i = b->max_f > (size_t)-1 / 3 ? (size_t)-1 : 3 * b->max_f;
        if ((r = get_int(&d, prim, "indices", path, 0, LLONG_MAX, 1, 0, &ai)) ||
            (r = gl_accessor(&d, ai, "indices", max_i, &ia)))
            goto done;
        if (ia.ncomp != 1 || (ia.ctype != 5121 && ia.ctype != 5123 && ia.ctype != 5125)) {
            r = gfail(&d, CB_ERR_FORMAT, 0, -1,
                      "accessors[%zu] (indices): must be SCALAR of unsigned byte, short or int "
                      "(componentType 5121, 5123 or 5125), not componentType %d with %zu "
                      "components",
                      ia.index, ia.ctype, ia.ncomp);
            goto done;
        }
        nidx = ia.count;
    }
    if ((r = gl_no_aliasing(&d, prim, path, &pa, &na, &ia))) goto done;
    if (nidx % 3) {
        r = gfail(&d, CB_ERR_PARSE, 0, -1, "%s: %zu %s do not make whole triangles", path, nidx,
                  indexed ? "indices" : "vertices (no indices)");
        goto done;
    }
    if ((r = cbio_reserve(b, pa.count, nidx / 3))) goto done;
    for (size_t i = 0; i < pa.count; i++) {
        const unsigned char *p = pa.p + i * pa.stride;
        double x = get_f32(p), y = get_f32(p + 4), z = get_f32(p + 8);
        long long off = pa.file_at >= 0 ? pa.file_at + (long long)(i * pa.stride) : -1;
        if (!isfinite(x) || !isfinite(y) || !isfinite(z)) {
            r = gfail(&d, CB_ERR_NONFINITE, 0, off,
                      "accessors[%zu] (POSITION): vertex %zu (0-based) is (%g, %g, %g), not "
                      "finite",
                      pa.index, i, x, y, z);
            goto done;
        }
        if ((r = cbio_vertex(b, x, y, z, 0, off))) goto done;
    }
    for (size_t t = 0; t < nidx / 3; t++) {
        uint32_t tri[3];
        for (int k = 0; k < 3; k++) {
            size_t e = 3 * t + (size_t)k;
            if (!indexed) {
                tri[k] = (uint32_t)e;
                continue;
            }
            const unsigned char *p = ia.p + e * ia.stride;
            tri[k] = ia.csize == 1   ? p[0]
                     : ia.csize == 2 ? (uint32_t)(p[0] | p[1] << 8)
                                     : le32(p);
            if (tri[k] >= pa.count) {
                r = gfail(&d, CB_ERR_RANGE, 0,
                          ia.file_at >= 0 ? ia.file_at + (long long)(e * ia.stride) : -1,
                          "accessors[%zu] (indices): index %zu (0-based) is %u, but POSITION "
                          "has "
                          "%zu vertices",
                          ia.index, e, (unsigned)tri[k], pa.count);
                goto done;
            }
        }
        if ((r = cbio_face(b, tri, 3, 0, -1))) goto done;
    }
done:
    gl_close(&d);
    return r;
}

typedef struct gl_edit {
    size_t at, end; /* replaced span [at, end); at == end inserts */
    char *text;
} gl_edit;

typedef struct gl_edits {
    gl_edit e[8];
    size_t n;
    int oom;
    int lost; /* a member jansson has that the text scan did not find */
} gl_edits;

static void edit_add(gl_edits *E, size_t at, size_t end, char *text)
{
    if (!text || E->n == sizeof E->e / sizeof E->e[0]) {
        free(text);
        E->oom = 1;
        return;
    }
    E->e[E->n++] = (gl_edit){at, end, text};
}

/* Sets member key of the object at [o0, o1) to text: replaced when it
 * exists (as jansson read it), else inserted first. */
static void edit_member(gl_edits *E, const gl_doc *d, size_t o0, const char *key,
                        const char *text, int exists)
{
    size_t vs, ve, tl = strlen(text);
    char *t;
    if (js_member(d->json, d->json_len, o0, key, &vs, &ve) == 0) {
        t = malloc(tl + 1);
        if (t) memcpy(t, text, tl + 1);
        edit_add(E, vs, ve, t);
        return;
    }
    if (exists) {
        E->lost = 1;
        return;
    }
    size_t at = js_ws(d->json, d->json_len, o0) + 1;
    size_t kl = strlen(key);
    t = malloc(kl + tl + 5);
    if (t) snprintf(t, kl + tl + 5, "\"%s\":%s,", key, text);
    edit_add(E, at, at, t);
}

static void edits_free(gl_edits *E)
{
    for (size_t i = 0; i < E->n; i++) free(E->e[i].text);
    E->n = 0;
}

static int edit_cmp(const void *a, const void *b)
{
    const gl_edit *x = a, *y = b;
    return x->at < y->at ? -1 : x->at > y->at;
}

/* The JSON with the edits applied, or NULL when out of memory. */
static char *edits_apply(gl_edits *E, const char *s, size_t n, size_t *len)
{
    qsort(E->e, E->n, sizeof E->e[0], edit_cmp);
    size_t total = n;
    for (size_t i = 0; i < E->n; i++) total += strlen(E->e[i].text);
    char *o = malloc(total + 1);
    if (!o) return NULL;
    size_t at = 0, w = 0;
    for (size_t i = 0; i < E->n; i++) {
        assert(E->e[i].at >= at);
        memcpy(o + w, s + at, E->e[i].at - at);
        w += E->e[i].at - at;
        size_t tl = strlen(E->e[i].text);
        memcpy(o + w, E->e[i].text, tl);
        w += tl;
        at = E->e[i].end;
    }
    memcpy(o + w, s + at, n - at);
    w += n - at;
    *len = w;
    return o;
}

/* ------------------------------------------------------------------------ */
/* Writing                                                                     */

static char *vec3_text(const float v[3])
{
    char *t = malloc(64);
    if (t) snprintf(t, 64, "[%.9g,%.9g,%.9g]", v[0], v[1], v[2]);
    return t;
}

static void minmax_edits(gl_edits *E, const gl_doc *d, const gl_acc *a, const float lo[3],
                         const float hi[3], int always)
{
    size_t o0, o1;
    if (js_item(d, "accessors", a->index, &o0, &o1)) {
        E->lost = 1; /* jansson found the accessor */
        return;
    }
    char *t;
    if (always || a->has_min) {
        t = vec3_text(lo);
        if (t)
            edit_member(E, d, o0, "min", t, a->has_min);
        else
            E->oom = 1;
        free(t);
    }
    if (always || a->has_max) {
        t = vec3_text(hi);
        if (t)
            edit_member(E, d, o0, "max", t, a->has_max);
        else
            E->oom = 1;
        free(t);
    }
}

/* "data:...;base64," (hdr, as decoded: escaped again here) + the buffer
 * encoded, as a JSON string. */
static char *uri_text(const char *hdr, size_t hl, const unsigned char *p, size_t n)
{
    if (n > (size_t)-1 / 2) return NULL;
    size_t enc = 4 * ((n + 2) / 3);
    if (hl > ((size_t)-1 - enc - 3) / 6) return NULL;
    char *t = malloc(6 * hl + enc + 3);
    if (!t) return NULL;
    size_t w = 0;
    t[w++] = '"';
    for (size_t i = 0; i < hl; i++) {
        unsigned char c = (unsigned char)hdr[i];
        if (c == '"' || c == '\\') {
            t[w++] = '\\';
            t[w++] = (char)c;
        } else if (c < 0x20) {
            snprintf(t + w, 7, "\\u%04x", c);
            w += 6;
        } else {
            t[w++] = (char)c;
        }
    }
    b64_encode(p, n, t + w);
    w += enc;
    t[w++] = '"';
    t[w] = 0;
    return t;
}

/* Angle-weighted vertex normals (Thürmer and Wüthrich 1998) of the
 * triangles; a vertex no triangle with an area touches keeps old. */
static void vertex_normals(const cb_mesh *m, double *n, unsigned char *touched)
{
    memset(n, 0, 3 * m->nverts * sizeof *n);
    for (size_t t = 0; t < m->ntris; t++) {
        const uint32_t *c = m->tris + 3 * t;
        const double *p[3] = {m->verts + 3 * c[0], m->verts + 3 * c[1], m->verts + 3 * c[2]};
        double e1[3], e2[3], fn[3];
        for (int k = 0; k < 3; k++) e1[k] = p[1][k] - p[0][k], e2[k] = p[2][k] - p[0][k];
        fn[0] = e1[1] * e2[2] - e1[2] * e2[1];
        fn[1] = e1[2] * e2[0] - e1[0] * e2[2];
        fn[2] = e1[0] * e2[1] - e1[1] * e2[0];
        double l = sqrt(fn[0] * fn[0] + fn[1] * fn[1] + fn[2] * fn[2]);
        if (!(l > 0)) continue;
        for (int j = 0; j < 3; j++) {
            const double *a = p[j], *b = p[(j + 1) % 3], *cc = p[(j + 2) % 3];
            double u[3], v[3];
            for (int k = 0; k < 3; k++) u[k] = b[k] - a[k], v[k] = cc[k] - a[k];
            double lu = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
            double lv = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
            if (!(lu > 0 && lv > 0)) continue;
            double cs = (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) / (lu * lv);
            double ang = acos(cs < -1 ? -1 : cs > 1 ? 1 : cs);
            for (int k = 0; k < 3; k++) n[3 * c[j] + k] += ang * fn[k] / l;
            touched[c[j]] = 1;
        }
    }
}

static cb_result write_new(cb_format fmt, const cb_mesh *m, void **data, size_t *size,
                           cb_error *err)
{
    if (!m->nverts || !m->ntris)
        return cbi_err(err, CB_ERR_INVALID, "a glTF mesh needs at least one triangle");
    if (m->nverts > UINT32_MAX / 16 || m->ntris > UINT32_MAX / 16)
        return cbi_err(err, CB_ERR_LIMIT, "%zu vertices and %zu triangles do not fit a glTF",
                       m->nverts, m->ntris);
    size_t pbytes = 12 * m->nverts, ibytes = 12 * m->ntris, blen = pbytes + ibytes;
    unsigned char *bin = malloc(blen + 3);
    char *uri = NULL, *js = NULL;
    json_t *doc = NULL;
    cb_result r = CB_ERR_NOMEM;
    if (!bin) goto done;
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < 3 * m->nverts; i++) {
        float f = (float)m->verts[i];
        if (!isfinite(f)) {
            r = cbi_err(err, CB_ERR_NONFINITE, "vertex %zu (0-based): %g does not fit a float",
                        i / 3, m->verts[i]);
            goto done;
        }
        if (f < lo[i % 3]) lo[i % 3] = f;
        if (f > hi[i % 3]) hi[i % 3] = f;
        put_f32(bin + 4 * i, f);
    }
    for (size_t i = 0; i < 3 * m->ntris; i++) put_le32(bin + pbytes + 4 * i, m->tris[i]);
    memset(bin + blen, 0, 3);
    char gen[64];
    snprintf(gen, sizeof gen, "cagebind %s", CB_VERSION);
    doc = json_pack(
        "{s:{s:s,s:s}, s:i, s:[{s:[i]}], s:[{s:i}], s:[{s:[{s:{s:i}, s:i, s:i}]}],"
        " s:[{s:i,s:i,s:I,s:i}, {s:i,s:I,s:I,s:i}],"
        " s:[{s:i,s:i,s:I,s:s,s:[f,f,f],s:[f,f,f]}, {s:i,s:i,s:I,s:s}],"
        " s:[{s:I}]}",
        "asset", "version", "2.0", "generator", gen, "scene", 0, "scenes", "nodes", 0, "nodes",
        "mesh", 0, "meshes", "primitives", "attributes", "POSITION", 0, "indices", 1, "mode", 4,
        "bufferViews", "buffer", 0, "byteOffset", 0, "byteLength", (json_int_t)pbytes, "target",
        34962, "buffer", 0, "byteOffset", (json_int_t)pbytes, "byteLength", (json_int_t)ibytes,
        "target", 34963, "accessors", "bufferView", 0, "componentType", GL_FLOAT, "count",
        (json_int_t)m->nverts, "type", "VEC3", "min", (double)lo[0], (double)lo[1],
        (double)lo[2], "max", (double)hi[0], (double)hi[1], (double)hi[2], "bufferView", 1,
        "componentType", 5125, "count", (json_int_t)(3 * m->ntris), "type", "SCALAR", "buffers",
        "byteLength", (json_int_t)blen);
    if (!doc) goto done;
    if (fmt == CB_FMT_GLTF) {
        static const char hdr[] = "data:application/octet-stream;base64,";
        uri = uri_text(hdr, sizeof hdr - 1, bin, blen);
        if (!uri) goto done;
        uri[strlen(uri) - 1] = 0; /* without the quotes: jansson adds them */
        json_t *s = json_string(uri + 1);
        if (!s ||
            json_object_set_new(json_array_get(json_object_get(doc, "buffers"), 0), "uri", s))
            goto done;
    }
    js = cbi_json_dumps(doc, JSON_COMPACT | JSON_REAL_PRECISION(9));
    if (!js) goto done;
    size_t jl = strlen(js);
    if (fmt == CB_FMT_GLTF) {
        *data = js;
        *size = jl;
        js = NULL;
        r = CB_OK;
        goto done;
    }
    size_t jp = (jl + 3) & ~(size_t)3, bp = (blen + 3) & ~(size_t)3;
    size_t total = 12 + 8 + jp + 8 + bp;
    if (total > UINT32_MAX) {
        r = cbi_err(err, CB_ERR_LIMIT, "the GLB would need %zu bytes (more than 4 GiB)", total);
        goto done;
    }
    unsigned char *o = malloc(total);
    if (!o) goto done;
    memcpy(o, "glTF", 4);
    put_le32(o + 4, 2);
    put_le32(o + 8, (uint32_t)total);
    put_le32(o + 12, (uint32_t)jp);
    put_le32(o + 16, GLB_JSON);
    memcpy(o + 20, js, jl);
    memset(o + 20 + jl, ' ', jp - jl);
    put_le32(o + 20 + jp, (uint32_t)bp);
    put_le32(o + 24 + jp, GLB_BIN);
    memcpy(o + 28 + jp, bin, bp);
    *data = o;
    *size = total;
    r = CB_OK;
done:
    if (r == CB_ERR_NOMEM) cbi_err(err, r, "out of memory writing the glTF");
    json_decref(doc);
    free(bin);
    free(uri);
    free(js);
    return r;
}

/* m's source with the positions (and normals) replaced. */
static cb_result write_patched(cb_format fmt, const cb_mesh *m, unsigned flags, void **data,
                               size_t *size, cb_error *err)
{
    gl_doc d;
    gl_acc pa, na;
    gl_edits E = {.n = 0};
    json_t *prim;
    char path[64];
    size_t mi;
    unsigned char *tail = NULL, *out = NULL;
    char *js = NULL;
    double *nrm = NULL;
    unsigned char *touched = NULL;
    size_t tail_len = 0;
    cb_result r = gl_open(&d, m->source, m->source_size, 0, "glTF source", err);
    if (r) goto done;
    /* The bytes after the JSON chunk (BIN and any other chunk) are written
     * back from a copy the positions go into. */
    if (d.glb) {
        tail_len = d.size - d.json_end;
        tail = malloc(tail_len ? tail_len : 1);
        if (!tail) goto oom;
        memcpy(tail, d.file + d.json_end, tail_len);
        if (d.bin) d.bin = tail + (d.bin_at - d.json_end);
    }
    if ((r = gl_primitive(&d, NULL, m->gltf_mesh, &mi, &prim, path, sizeof path))) goto done;
    if ((r = gl_positions(&d, prim, path, (size_t)-1, &pa))) goto done;
    if (pa.count != m->nverts) {
        r = cbi_err(err, CB_ERR_MISMATCH,
                    "the mesh has %zu vertices, its glTF source's POSITION accessor %zu",
                    m->nverts, pa.count);
        goto done;
    }
    memset(&na, 0, sizeof na);
    if ((flags & CB_WRITE_NORMALS) && (r = gl_normals(&d, prim, path, &pa, &na))) goto done;
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < m->nverts; i++)
        for (int k = 0; k < 3; k++) {
            float f = (float)m->verts[3 * i + (size_t)k];
            if (!isfinite(f)) {
                r = cbi_err(err, CB_ERR_NONFINITE,
                            "vertex %zu (0-based): %g does not fit a glTF float", i,
                            m->verts[3 * i + (size_t)k]);
                goto done;
            }
            if (f < lo[k]) lo[k] = f;
            if (f > hi[k]) hi[k] = f;
            put_f32(pa.p + i * pa.stride + 4 * (size_t)k, f);
        }
    minmax_edits(&E, &d, &pa, lo, hi, 1);
    if (na.p) {
        nrm = malloc(3 * m->nverts * sizeof *nrm + 1);
        touched = calloc(m->nverts + 1, 1);
        if (!nrm || !touched) goto oom;
        vertex_normals(m, nrm, touched);
        float nlo[3] = {INFINITY, INFINITY, INFINITY},
              nhi[3] = {-INFINITY, -INFINITY, -INFINITY};
        for (size_t i = 0; i < m->nverts; i++) {
            unsigned char *p = na.p + i * na.stride;
            double *v = nrm + 3 * i, l = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
            for (int k = 0; k < 3; k++) {
                float f = touched[i] && l > 0 ? (float)(v[k] / l) : get_f32(p + 4 * (size_t)k);
                if (f < nlo[k]) nlo[k] = f;
                if (f > nhi[k]) nhi[k] = f;
                put_f32(p + 4 * (size_t)k, f);
            }
        }
        minmax_edits(&E, &d, &na, nlo, nhi, 0);
    }
    /* Buffers given as data: URIs that changed; a GLB's BIN chunk written as
     * .gltf becomes one. */
    int want_glb = fmt == CB_FMT_GLB;
    json_t *bufs = json_object_get(d.root, "buffers");
    for (size_t i = 0; i < d.nbuf; i++) {
        int changed = i == pa.buffer || (na.p && i == na.buffer);
        json_t *uo = json_object_get(json_array_get(bufs, i), "uri");
        int bin0 = d.glb && i == 0 && d.bin && !uo;
        if (bin0 ? want_glb : !changed) continue;
        gl_buf *b;
        if ((r = gl_buffer(&d, (long long)i, "writing", &b))) goto done;
        static const char hdr[] = "data:application/octet-stream;base64,";
        const char *h = bin0 ? hdr : b->hdr;
        size_t hl = bin0 ? sizeof hdr - 1 : b->hdr_len;
        size_t o0, o1;
        if (js_item(&d, "buffers", i, &o0, &o1)) {
            E.lost = 1;
            continue;
        }
        char *t = uri_text(h, hl, b->p, b->n);
        if (!t) goto oom;
        edit_member(&E, &d, o0, "uri", t, !bin0);
        free(t);
    }
    if (E.oom) goto oom;
    if (E.lost) {
        r = cbi_err(err, CB_ERR_INTERNAL, "cannot find a member of the glTF JSON to replace");
        goto done;
    }
    size_t jl;
    js = edits_apply(&E, d.json, d.json_len, &jl);
    if (!js) goto oom;
    if (!want_glb) {
        *data = js;
        *size = jl;
        js = NULL;
        goto done;
    }
    while (jl && (js[jl - 1] == ' ' || js[jl - 1] == '\n' || js[jl - 1] == '\r' ||
                  js[jl - 1] == '\t'))
        jl--;
    size_t jp = (jl + 3) & ~(size_t)3;
    size_t keep = d.glb ? tail_len : 0; /* a .gltf source as GLB: no BIN chunk */
    size_t total = 20 + jp + keep;
    if (total > UINT32_MAX) {
        r = cbi_err(err, CB_ERR_LIMIT, "the GLB would need %zu bytes (more than 4 GiB)", total);
        goto done;
    }
    out = malloc(total);
    if (!out) goto oom;
    memcpy(out, "glTF", 4);
    put_le32(out + 4, 2);
    put_le32(out + 8, (uint32_t)total);
    put_le32(out + 12, (uint32_t)jp);
    put_le32(out + 16, GLB_JSON);
    memcpy(out + 20, js, jl);
    memset(out + 20 + jl, ' ', jp - jl);
    if (keep) memcpy(out + 20 + jp, tail, keep);
    *data = out;
    *size = total;
    out = NULL;
    goto done;
oom:
    r = cbi_err(err, CB_ERR_NOMEM, "out of memory writing the glTF");
done:
    edits_free(&E);
    gl_close(&d);
    free(tail);
    free(out);
    free(js);
    free(nrm);
    free(touched);
    return r;
}

cb_result cbio_write_gltf(cb_format fmt, const cb_mesh *m, unsigned flags, void **data,
                          size_t *size, cb_error *err)
{
    *data = NULL;
    *size = 0;
    if (m->source && (flags & CB_WRITE_FACES))
        return write_patched(fmt, m, flags, data, size, err);
    return write_new(fmt, m, data, size, err);
}
