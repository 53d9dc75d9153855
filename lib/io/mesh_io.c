/* Mesh input: format names and sniffing, the reader entry points. The
 * formats live in mesh_obj.c, mesh_off.c, mesh_ply.c, mesh_stl.c and
 * mesh_gltf.c (which also writes glTF), the tokenizer they share in
 * mesh_text.c, the builder they feed in mesh_build.c, writers in
 * mesh_write.c. */
#include "io/mesh_io_internal.h"

#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ------------------------------------------------------------------------ */
/* Format names                                                              */

static const char *const format_names[] = {
    [CB_FMT_AUTO] = NULL, [CB_FMT_OBJ] = "obj",   [CB_FMT_OFF] = "off", [CB_FMT_PLY] = "ply",
    [CB_FMT_STL] = "stl", [CB_FMT_GLTF] = "gltf", [CB_FMT_GLB] = "glb",
};

const char *cb_format_name(cb_format f)
{
    if ((unsigned)f >= sizeof format_names / sizeof format_names[0]) return NULL;
    return format_names[f];
}

cb_format cb_format_from_name(const char *name)
{
    if (!name) return CB_FMT_AUTO;
    /* Media types: drop parameters, keep the subtype, drop x-/vnd. prefixes. */
    size_t n = strcspn(name, ";");
    while (n && isspace((unsigned char)name[n - 1])) n--;
    const char *s = name;
    const char *slash = memchr(s, '/', n);
    if (slash) {
        n -= (size_t)(slash + 1 - s);
        s = slash + 1;
    }
    if (n && s[0] == '.') s++, n--;
    if (n > 2 && cbio_token_is_nocase(s, s + 2, "x-")) s += 2, n -= 2;
    if (n > 11 && cbio_token_is_nocase(s, s + 11, "vnd.ms-pki.")) s += 11, n -= 11;
    for (size_t f = 1; f < sizeof format_names / sizeof format_names[0]; f++)
        if (cbio_token_is_nocase(s, s + n, format_names[f])) return (cb_format)f;
    if (cbio_token_is_nocase(s, s + n, "sla") || cbio_token_is_nocase(s, s + n, "stl-binary") ||
        cbio_token_is_nocase(s, s + n, "stl-ascii"))
        return CB_FMT_STL;
    if (cbio_token_is_nocase(s, s + n, "gltf-binary")) return CB_FMT_GLB;
    if (cbio_token_is_nocase(s, s + n, "gltf+json")) return CB_FMT_GLTF;
    if (cbio_token_is_nocase(s, s + n, "wavefront-obj") ||
        cbio_token_is_nocase(s, s + n, "tgif"))
        return CB_FMT_OBJ;
    return CB_FMT_AUTO;
}

cb_format cb_format_from_path(const char *path)
{
    if (!path) return CB_FMT_AUTO;
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    const char *dot = strrchr(base, '.');
    if (!dot || dot == base) return CB_FMT_AUTO;
    const char *ext = dot + 1;
    for (size_t f = 1; f < sizeof format_names / sizeof format_names[0]; f++)
        if (cbio_token_is_nocase(ext, ext + strlen(ext), format_names[f])) return (cb_format)f;
    return CB_FMT_AUTO;
}

static const char *find_bytes(const char *h, size_t hn, const char *needle)
{
    size_t nn = strlen(needle);
    for (size_t i = 0; i + nn <= hn; i++)
        if (memcmp(h + i, needle, nn) == 0) return h + i;
    return NULL;
}

cb_format cb_format_detect(const void *data, size_t size)
{
    if (!data || !size) return CB_FMT_AUTO;
    const char *s = data, *end = s + size;
    if (size >= 4 && memcmp(s, "glTF", 4) == 0) return CB_FMT_GLB;
    /* glTF JSON: an object with an "asset" member near the start. */
    size_t lead = 0;
    while (lead < size && isspace((unsigned char)s[lead])) lead++;
    if (lead < size && s[lead] == '{' &&
        find_bytes(s + lead, size - lead < 65536 ? size - lead : 65536, "\"asset\""))
        return CB_FMT_GLTF;
    if (size >= 3 && (unsigned char)s[0] == 0xEF && (unsigned char)s[1] == 0xBB &&
        (unsigned char)s[2] == 0xBF)
        s += 3;
    if (end - s >= 4 && memcmp(s, "ply", 3) == 0 && (s[3] == '\n' || s[3] == '\r'))
        return CB_FMT_PLY;
    /* Binary STL before "solid": many exporters start the 80-byte header
     * with "solid" too; the size rule is the reliable sign. */
    if (size >= 84) {
        const unsigned char *u = data;
        uint32_t n = (uint32_t)u[80] | (uint32_t)u[81] << 8 | (uint32_t)u[82] << 16 |
                     (uint32_t)u[83] << 24;
        if ((uint64_t)n * 50u + 84u == (uint64_t)size) return CB_FMT_STL;
    }
    /* First token, skipping whitespace and '#' comment lines. */
    const char *p = s;
    for (;;) {
        while (p < end && isspace((unsigned char)*p)) p++;
        if (p < end && *p == '#') {
            const char *nl = memchr(p, '\n', (size_t)(end - p));
            p = nl ? nl + 1 : end;
            continue;
        }
        break;
    }
    const char *te = p;
    while (te < end && !isspace((unsigned char)*te) && *te != '#') te++;
    if (cbio_is_off_keyword(p, (size_t)(te - p))) return CB_FMT_OFF;
    size_t scan = size < 65536 ? size : 65536;
    if ((size_t)(te - p) == 5 && cbio_token_is_nocase(p, p + 5, "solid")) {
        size_t left = (size_t)(end - te);
        size_t look = left < 4096 ? left : 4096;
        if (find_bytes(te, look, "facet") || find_bytes(te, look, "endsolid"))
            return CB_FMT_STL;
    }
    if (memchr(data, 0, scan)) return CB_FMT_AUTO;
    /* Text with a "v" or "f" statement somewhere near the start: OBJ. */
    const char *q = data, *qe = q + scan;
    while (q < qe) {
        while (q < qe && (*q == ' ' || *q == '\t')) q++;
        if (q + 1 < qe && (q[0] == 'v' || q[0] == 'f') && (q[1] == ' ' || q[1] == '\t'))
            return CB_FMT_OBJ;
        const char *nl = memchr(q, '\n', (size_t)(qe - q));
        if (!nl) break;
        q = nl + 1;
    }
    return CB_FMT_AUTO;
}

/* ------------------------------------------------------------------------ */
/* Entry points                                                               */

cb_result cb_mesh_read_memory(const void *data, size_t size, cb_format fmt, const char *name,
                              const cb_read_options *opt, cb_mesh *out, cb_error *err)
{
    cb_result r;
    cbio_builder b;
    size_t mesh_index = 0;
    memset(out, 0, sizeof *out);
    if (!name) name = "";
    cbio_init(&b, name, opt, err);
    if (!data && size) {
        r = cbio_fail(&b, CB_ERR_INVALID, 0, -1, "no data");
        goto cleanup;
    }
    if (!data) data = "";
    if (fmt == CB_FMT_AUTO) fmt = cb_format_detect(data, size);
    switch (fmt) {
    case CB_FMT_OBJ: r = cbio_read_obj(data, size, &b); break;
    case CB_FMT_OFF: r = cbio_read_off(data, size, &b); break;
    case CB_FMT_PLY: r = cbio_read_ply(data, size, &b); break;
    case CB_FMT_STL: r = cbio_read_stl(data, size, &b); break;
    case CB_FMT_GLTF:
    case CB_FMT_GLB:
        r = cbio_read_gltf(data, size, fmt == CB_FMT_GLB, opt ? opt->gltf_mesh : NULL, &b,
                           &mesh_index);
        break;
    case CB_FMT_AUTO:
        r = cbio_fail(&b, CB_ERR_FORMAT, 0, -1,
                      "cannot tell the mesh format from the content "
                      "(expected OBJ, OFF, PLY, STL, glTF or GLB)");
        break;
    default:
        r = cbio_fail(&b, CB_ERR_INVALID, 0, -1, "unknown format code %d", (int)fmt);
        break;
    }
    if (r == CB_OK) r = cbio_finish(&b, out);
    /* A glTF is written back from its own bytes: everything but the
     * positions passes through. */
    if (r == CB_OK && (fmt == CB_FMT_GLTF || fmt == CB_FMT_GLB) &&
        !(opt && (opt->skip & CB_READ_SKIP_ATTRIBUTES))) {
        out->source = malloc(size ? size : 1);
        if (!out->source) {
            cb_mesh_free(out);
            r = cbio_fail(&b, CB_ERR_NOMEM, 0, -1, "out of memory keeping the glTF");
            goto cleanup;
        }
        memcpy(out->source, data, size);
        out->source_size = size;
        out->gltf_mesh = mesh_index;
    }
cleanup:
    cbio_release(&b);
    return r;
}

cb_result cb_mesh_read_file(const char *path, cb_format fmt, const cb_read_options *opt,
                            cb_mesh *out, cb_error *err)
{
    void *data = NULL;
    size_t size = 0;
    memset(out, 0, sizeof *out);
    if (!path) return cbi_err(err, CB_ERR_INVALID, "no path");
    cb_result r = cbi_read_whole_file(path, &data, &size, err);
    if (r) return r;
    if (fmt == CB_FMT_AUTO) fmt = cb_format_from_path(path);
    r = cb_mesh_read_memory(data, size, fmt, path, opt, out, err);
    free(data);
    return r;
}
