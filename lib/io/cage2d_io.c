/* 2D cage readers: the thesis's text format (a count, then "x y" lines),
 * JSON {"vertices": [[x, y], ...]} and SVG <polygon points> / <path d> with
 * straight segments (SVG 1.1 §8.3 path data: M L H V Z, absolute and
 * relative). Input is untrusted: every error names the file and line. */
#include "core/internal.h"

#include <ctype.h>
#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <string.h>
#include <strings.h>

typedef struct builder {
    double *xy;
    size_t n, cap;
} builder;

static int push(builder *b, double x, double y)
{
    if (b->n == b->cap) {
        size_t cap = b->cap ? 2 * b->cap : 16;
        double *nx = cbi_realloc_array(b->xy, 2 * cap, sizeof *nx);
        if (!nx) return 0;
        b->xy = nx;
        b->cap = cap;
    }
    b->xy[2 * b->n] = x;
    b->xy[2 * b->n + 1] = y;
    b->n++;
    return 1;
}

static long line_of(const char *s, const char *p)
{
    long line = 1;
    for (; s < p; s++)
        if (*s == '\n') line++;
    return line;
}

/* The closing vertex may repeat the first one. */
static void drop_closing(builder *b)
{
    if (b->n > 1 && b->xy[0] == b->xy[2 * b->n - 2] && b->xy[1] == b->xy[2 * b->n - 1]) b->n--;
}

/* A finite number at *p (skipping spaces, and commas when commas); *p moves
 * past it. 0: no number there. */
static int number(const char **p, int commas, double *v)
{
    const char *s = *p;
    while (*s == ' ' || *s == '\t' || *s == '\r' || *s == '\n' || (commas && *s == ',')) s++;
    /* strtod would take hex, inf and nan; none is a coordinate. */
    if (!(isdigit((unsigned char)*s) || *s == '-' || *s == '+' || *s == '.')) return 0;
    char *end;
    errno = 0;
    *v = strtod(s, &end);
    if (end == s) return 0;
    for (const char *q = s; q < end; q++)
        if (*q == 'x' || *q == 'X' || *q == 'n' || *q == 'N' || *q == 'i' || *q == 'I')
            return 0;
    *p = end;
    return 1;
}

static cb_result read_text(const char *s, const char *name, builder *b, cb_error *err)
{
    const char *p = s;
    long line = 1;
    /* Lines that are blank or start with '#' are skipped. */
    for (;;) {
        while (*p == ' ' || *p == '\t' || *p == '\r') p++;
        if (*p == '#')
            while (*p && *p != '\n') p++;
        if (*p != '\n') break;
        p++;
        line++;
    }
    if (!*p)
        return cbi_fail(err, CB_ERR_TRUNCATED, name, line, -1,
                        "empty 2D cage: no vertex count");
    char *end;
    errno = 0;
    unsigned long long count = strtoull(p, &end, 10);
    if (end == p || !isdigit((unsigned char)*p))
        return cbi_fail(err, CB_ERR_PARSE, name, line, -1, "expected a vertex count");
    if (errno || count > CB_CAGE2D_MAX_VERTS)
        return cbi_fail(err, CB_ERR_LIMIT, name, line, -1,
                        "vertex count %.20s is above the limit of %d", p, CB_CAGE2D_MAX_VERTS);
    p = end;
    while (*p == ' ' || *p == '\t' || *p == '\r') p++;
    if (*p && *p != '\n')
        return cbi_fail(err, CB_ERR_PARSE, name, line, -1,
                        "unexpected text after the vertex count");
    for (unsigned long long k = 0; k < count; k++) {
        for (;;) {
            if (*p == '\n') p++, line++;
            while (*p == ' ' || *p == '\t' || *p == '\r') p++;
            if (*p == '#')
                while (*p && *p != '\n') p++;
            if (*p != '\n') break;
        }
        if (!*p)
            return cbi_fail(err, CB_ERR_TRUNCATED, name, line, -1,
                            "file ends after %llu of %llu vertices", k, count);
        double x, y;
        const char *q = p;
        if (!number(&q, 0, &x) || !number(&q, 0, &y))
            return cbi_fail(err, CB_ERR_PARSE, name, line, -1, "expected 'x y' for vertex %llu",
                            k + 1);
        if (!isfinite(x) || !isfinite(y))
            return cbi_fail(err, CB_ERR_NONFINITE, name, line, -1,
                            "vertex %llu has a non-finite coordinate", k + 1);
        while (*q == ' ' || *q == '\t' || *q == '\r') q++;
        if (*q && *q != '\n')
            return cbi_fail(err, CB_ERR_PARSE, name, line, -1,
                            "unexpected text after vertex %llu", k + 1);
        p = q;
        if (!push(b, x, y)) return cbi_fail(err, CB_ERR_NOMEM, name, line, -1, "out of memory");
    }
    for (;;) {
        while (*p == ' ' || *p == '\t' || *p == '\r') p++;
        if (*p == '#')
            while (*p && *p != '\n') p++;
        if (*p != '\n') break;
        p++;
        line++;
    }
    if (*p)
        return cbi_fail(err, CB_ERR_PARSE, name, line, -1,
                        "text after the %llu vertices the count announced", count);
    drop_closing(b);
    return CB_OK;
}

static cb_result read_json(const char *s, size_t size, const char *name, builder *b,
                           cb_error *err)
{
    json_error_t je;
    json_t *root = cbi_json_loadb(s, size, &je);
    if (!root) {
        if (cbi_json_oom(&je)) return cbi_fail(err, CB_ERR_NOMEM, name, 0, -1, "out of memory");
        return cbi_fail(err, CB_ERR_PARSE, name, je.line > 0 ? je.line : 0, -1, "JSON: %s",
                        je.text);
    }
    cb_result r = CB_OK;
    json_t *v = json_is_object(root) ? json_object_get(root, "vertices") : NULL;
    if (!json_is_array(v)) {
        r = cbi_fail(err, CB_ERR_PARSE, name, 1, -1,
                     "expected an object with a \"vertices\" array of [x, y] pairs");
        goto out;
    }
    if (json_array_size(v) > CB_CAGE2D_MAX_VERTS) {
        r = cbi_fail(err, CB_ERR_LIMIT, name, 1, -1, "%zu vertices, more than %d",
                     json_array_size(v), CB_CAGE2D_MAX_VERTS);
        goto out;
    }
    for (size_t i = 0; i < json_array_size(v); i++) {
        json_t *e = json_array_get(v, i);
        if (!json_is_array(e) || json_array_size(e) != 2 ||
            !json_is_number(json_array_get(e, 0)) || !json_is_number(json_array_get(e, 1))) {
            r = cbi_fail(err, CB_ERR_PARSE, name, 1, -1,
                         "vertices[%zu]: expected an [x, y] pair of numbers", i);
            goto out;
        }
        double x = json_number_value(json_array_get(e, 0));
        double y = json_number_value(json_array_get(e, 1));
        if (!isfinite(x) || !isfinite(y)) {
            r = cbi_fail(err, CB_ERR_NONFINITE, name, 1, -1, "vertices[%zu] is not finite", i);
            goto out;
        }
        if (!push(b, x, y)) {
            r = cbi_fail(err, CB_ERR_NOMEM, name, 0, -1, "out of memory");
            goto out;
        }
    }
    drop_closing(b);
out:
    json_decref(root);
    return r;
}

/* The value of attribute attr of the element starting at tag (up to its
 * '>'): *val points into the text, *len its length; 0 when absent. */
static int attribute(const char *tag, const char *attr, const char **val, size_t *len)
{
    size_t al = strlen(attr);
    const char *p = tag + 1; /* past the '<': p[-1] stays inside the text */
    char quote = 0;
    for (; *p && (quote || *p != '>'); p++) {
        if (quote) {
            if (*p == quote) quote = 0;
            continue;
        }
        if (*p == '"' || *p == '\'') {
            quote = *p;
            continue;
        }
        if (isspace((unsigned char)p[-1]) && strncmp(p, attr, al) == 0) {
            const char *q = p + al;
            while (isspace((unsigned char)*q)) q++;
            if (*q != '=') continue;
            q++;
            while (isspace((unsigned char)*q)) q++;
            if (*q != '"' && *q != '\'') return 0;
            char qc = *q++;
            const char *e = strchr(q, qc);
            if (!e) return 0;
            *val = q;
            *len = (size_t)(e - q);
            return 1;
        }
    }
    return 0;
}

static cb_result svg_points(const char *s, const char *v, size_t len, const char *name,
                            builder *b, cb_error *err)
{
    long line = line_of(s, v);
    const char *p = v, *end = v + len;
    for (;;) {
        while (p < end && (isspace((unsigned char)*p) || *p == ',')) p++;
        if (p >= end) break;
        double x, y;
        if (!number(&p, 1, &x) || p > end || !number(&p, 1, &y) || p > end)
            return cbi_fail(err, CB_ERR_PARSE, name, line_of(s, p), -1,
                            "polygon points: expected an x,y pair after %zu vertices", b->n);
        if (!isfinite(x) || !isfinite(y))
            return cbi_fail(err, CB_ERR_NONFINITE, name, line, -1,
                            "polygon point %zu is not finite", b->n + 1);
        if (b->n >= CB_CAGE2D_MAX_VERTS)
            return cbi_fail(err, CB_ERR_LIMIT, name, line, -1, "more than %d vertices",
                            CB_CAGE2D_MAX_VERTS);
        if (!push(b, x, y)) return cbi_fail(err, CB_ERR_NOMEM, name, line, -1, "out of memory");
    }
    drop_closing(b);
    return CB_OK;
}

static cb_result svg_path(const char *s, const char *v, size_t len, const char *name,
                          builder *b, cb_error *err)
{
    const char *p = v, *end = v + len;
    char cmd = 0;
    int closed = 0;
    double cx = 0, cy = 0;
    for (;;) {
        while (p < end && (isspace((unsigned char)*p) || *p == ',')) p++;
        if (p >= end) break;
        long line = line_of(s, p);
        if (isalpha((unsigned char)*p)) {
            cmd = *p++;
            if (!strchr("MmLlHhVvZz", cmd))
                return cbi_fail(err, CB_ERR_FORMAT, name, line, -1,
                                "path command '%c': only straight segments (M L H V Z) make a "
                                "2D cage",
                                cmd);
            if (closed && cmd != 'Z' && cmd != 'z')
                return cbi_fail(err, CB_ERR_FORMAT, name, line, -1,
                                "path has a second subpath: a 2D cage is one closed polygon "
                                "without holes");
            if ((cmd == 'M' || cmd == 'm') && b->n)
                return cbi_fail(err, CB_ERR_FORMAT, name, line, -1,
                                "path has a second subpath: a 2D cage is one closed polygon "
                                "without holes");
            if (cmd == 'Z' || cmd == 'z') {
                if (!b->n)
                    return cbi_fail(err, CB_ERR_PARSE, name, line, -1, "path closes before M");
                closed = 1;
                continue;
            }
        } else if (!cmd) {
            return cbi_fail(err, CB_ERR_PARSE, name, line, -1, "path data must start with M");
        } else if (cmd == 'Z' || cmd == 'z') {
            return cbi_fail(err, CB_ERR_PARSE, name, line, -1, "number after Z");
        }
        if (!b->n && cmd != 'M' && cmd != 'm')
            return cbi_fail(err, CB_ERR_PARSE, name, line, -1, "path data must start with M");
        int rel = islower((unsigned char)cmd);
        double x = cx, y = cy, a, c;
        switch (cmd | 0x20) {
        case 'm':
        case 'l':
            if (!number(&p, 1, &a) || p > end || !number(&p, 1, &c) || p > end)
                return cbi_fail(err, CB_ERR_PARSE, name, line_of(s, p), -1,
                                "path '%c': expected an x,y pair", cmd);
            x = rel ? cx + a : a;
            y = rel ? cy + c : c;
            break;
        case 'h':
            if (!number(&p, 1, &a) || p > end)
                return cbi_fail(err, CB_ERR_PARSE, name, line_of(s, p), -1,
                                "path '%c': expected a number", cmd);
            x = rel ? cx + a : a;
            break;
        default: /* v */
            if (!number(&p, 1, &a) || p > end)
                return cbi_fail(err, CB_ERR_PARSE, name, line_of(s, p), -1,
                                "path '%c': expected a number", cmd);
            y = rel ? cy + a : a;
            break;
        }
        if (!isfinite(x) || !isfinite(y))
            return cbi_fail(err, CB_ERR_NONFINITE, name, line, -1,
                            "path point %zu is not finite", b->n + 1);
        if (b->n >= CB_CAGE2D_MAX_VERTS)
            return cbi_fail(err, CB_ERR_LIMIT, name, line, -1, "more than %d vertices",
                            CB_CAGE2D_MAX_VERTS);
        if (!push(b, x, y)) return cbi_fail(err, CB_ERR_NOMEM, name, line, -1, "out of memory");
        cx = x, cy = y;
        /* Pairs after a moveto are implicit linetos (SVG 1.1 §8.3.2). */
        if (cmd == 'M') cmd = 'L';
        if (cmd == 'm') cmd = 'l';
    }
    if (!b->n) return cbi_fail(err, CB_ERR_PARSE, name, line_of(s, v), -1, "empty path data");
    size_t before = b->n;
    drop_closing(b);
    if (!closed && before == b->n)
        return cbi_fail(err, CB_ERR_CAGE, name, line_of(s, v), -1,
                        "path is open: it must end with Z or at its first point");
    return CB_OK;
}

static cb_result read_svg(const char *s, const char *name, builder *b, cb_error *err)
{
    const char *poly = NULL, *path = NULL;
    for (const char *p = s; (p = strchr(p, '<')) != NULL; p++) {
        if (strncmp(p, "<polygon", 8) == 0 && (isspace((unsigned char)p[8]) || p[8] == '>')) {
            poly = p;
            break;
        }
        if (strncmp(p, "<path", 5) == 0 && (isspace((unsigned char)p[5]) || p[5] == '>')) {
            path = p;
            break;
        }
    }
    const char *el = poly ? poly : path;
    if (!el)
        return cbi_fail(err, CB_ERR_FORMAT, name, 0, -1,
                        "SVG has no <polygon> or <path> element");
    long line = line_of(s, el);
    const char *v;
    size_t len;
    if (attribute(el, "transform", &v, &len))
        return cbi_fail(err, CB_ERR_FORMAT, name, line, -1,
                        "the cage's element has a transform: apply it to the points first");
    if (!attribute(el, poly ? "points" : "d", &v, &len))
        return cbi_fail(err, CB_ERR_PARSE, name, line, -1, "<%s> without a %s attribute",
                        poly ? "polygon" : "path", poly ? "points" : "d");
    return poly ? svg_points(s, v, len, name, b, err) : svg_path(s, v, len, name, b, err);
}

cb_cage2d_format cb_cage2d_format_from_path(const char *path)
{
    const char *dot = strrchr(path, '.');
    if (dot && strcasecmp(dot, ".json") == 0) return CB_CAGE2D_JSON;
    if (dot && strcasecmp(dot, ".svg") == 0) return CB_CAGE2D_SVG;
    return CB_CAGE2D_TEXT;
}

cb_result cb_cage2d_read_memory(const void *data, size_t size, cb_cage2d_format fmt,
                                const char *name, cb_cage2d *out, cb_error *err)
{
    memset(out, 0, sizeof *out);
    if (!name) name = "";
    char *s = malloc(size + 1);
    if (!s) return cbi_fail(err, CB_ERR_NOMEM, name, 0, -1, "out of memory");
    if (size) memcpy(s, data, size);
    s[size] = 0;
    if (strlen(s) != size) {
        free(s);
        return cbi_fail(err, CB_ERR_PARSE, name,
                        line_of((const char *)data, memchr(data, 0, size)), -1,
                        "NUL byte in a text file");
    }
    if (fmt == CB_CAGE2D_AUTO) {
        const char *p = s;
        while (isspace((unsigned char)*p)) p++;
        fmt = *p == '{' ? CB_CAGE2D_JSON : *p == '<' ? CB_CAGE2D_SVG : CB_CAGE2D_TEXT;
    }
    builder b = {0};
    cb_result r;
    switch (fmt) {
    case CB_CAGE2D_JSON: r = read_json(s, size, name, &b, err); break;
    case CB_CAGE2D_SVG: r = read_svg(s, name, &b, err); break;
    case CB_CAGE2D_TEXT: r = read_text(s, name, &b, err); break;
    default:
        r = cbi_fail(err, CB_ERR_FORMAT, name, 0, -1, "unknown 2D cage format %d", (int)fmt);
    }
    free(s);
    if (r) {
        free(b.xy);
        return r;
    }
    out->xy = b.xy ? b.xy : malloc(1);
    if (!out->xy) return cbi_fail(err, CB_ERR_NOMEM, name, 0, -1, "out of memory");
    out->n = b.n;
    return CB_OK;
}

cb_result cb_cage2d_read_file(const char *path, cb_cage2d_format fmt, cb_cage2d *out,
                              cb_error *err)
{
    memset(out, 0, sizeof *out);
    void *data;
    size_t size;
    cb_result r = cbi_read_whole_file(path, &data, &size, err);
    if (r) return r;
    if (fmt == CB_CAGE2D_AUTO) fmt = cb_cage2d_format_from_path(path);
    r = cb_cage2d_read_memory(data, size, fmt, path, out, err);
    free(data);
    return r;
}
