/* Mesh writers: OBJ and OFF as text with %.17g (round-trip exact doubles),
 * PLY as binary little endian with double coordinates. The mesh is checked
 * first (finite coordinates, indices in range) so that nothing is written
 * that the readers would refuse. By default the triangles are written; with
 * CB_WRITE_FACES the faces as read and their attributes. */
#include "io/mesh_io_internal.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

typedef struct wbuf {
    char *p;
    size_t len, cap;
    int oom;
} wbuf;

static int wb_room(wbuf *b, size_t n)
{
    if (b->oom) return -1;
    if (n <= b->cap - b->len) return 0;
    size_t cap = b->cap ? b->cap : 4096;
    while (cap - b->len < n) {
        if (cap > (size_t)-1 / 2) {
            b->oom = 1;
            return -1;
        }
        cap *= 2;
    }
    char *np = realloc(b->p, cap);
    if (!np) {
        b->oom = 1;
        return -1;
    }
    b->p = np;
    b->cap = cap;
    return 0;
}

static void wb_bytes(wbuf *b, const void *d, size_t n)
{
    if (wb_room(b, n)) return;
    memcpy(b->p + b->len, d, n);
    b->len += n;
}

static void wb_printf(wbuf *b, const char *fmt, ...) CB_PRINTF(2, 3);
static void wb_printf(wbuf *b, const char *fmt, ...)
{
    char tmp[256];
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(tmp, sizeof tmp, fmt, ap);
    va_end(ap);
    if (n < 0 || (size_t)n >= sizeof tmp) {
        b->oom = 1; /* never happens with the formats used here */
        return;
    }
    wb_bytes(b, tmp, (size_t)n);
}

static void wb_le32(wbuf *b, uint32_t v)
{
    unsigned char u[4] = {(unsigned char)v, (unsigned char)(v >> 8), (unsigned char)(v >> 16),
                          (unsigned char)(v >> 24)};
    wb_bytes(b, u, 4);
}

static void wb_le64(wbuf *b, uint64_t v)
{
    unsigned char u[8];
    for (int k = 0; k < 8; k++) u[k] = (unsigned char)(v >> (8 * k));
    wb_bytes(b, u, 8);
}

static cb_result check_mesh(const cb_mesh *m, cb_error *err)
{
    if (!m || (m->nverts && !m->verts) || (m->ntris && !m->tris))
        return cbi_err(err, CB_ERR_INVALID, "no mesh to write");
    for (size_t i = 0; i < 3 * m->nverts; i++)
        if (!isfinite(m->verts[i]))
            return cbi_err(err, CB_ERR_NONFINITE, "vertex %zu has a non-finite coordinate",
                           i / 3 + 1);
    for (size_t i = 0; i < 3 * m->ntris; i++)
        if (m->tris[i] >= m->nverts)
            return cbi_err(err, CB_ERR_RANGE,
                           "triangle %zu: index %u out of range (%zu vertices)", i / 3,
                           m->tris[i], m->nverts);
    return CB_OK;
}

/* ------------------------------------------------------------------------ */
/* Faces as read and their attributes (CB_WRITE_FACES)                        */

static const char *const ply_type_name[] = {
    [CB_PROP_I8] = "char",    [CB_PROP_U8] = "uchar",   [CB_PROP_I16] = "short",
    [CB_PROP_U16] = "ushort", [CB_PROP_I32] = "int",    [CB_PROP_U32] = "uint",
    [CB_PROP_F32] = "float",  [CB_PROP_F64] = "double",
};

static int valid_type(cb_prop_type t)
{
    return t >= CB_PROP_I8 && t <= CB_PROP_F64;
}

/* The longest list a count type can give. */
static size_t count_max(cb_prop_type t)
{
    switch (t) {
    case CB_PROP_I8: return 127;
    case CB_PROP_U8: return 255;
    case CB_PROP_I16: return 32767;
    case CB_PROP_U16: return 65535;
    case CB_PROP_I32: return 2147483647u;
    case CB_PROP_U32: return 4294967295u;
    default: return 0;
    }
}

static cb_result check_names(const cb_mesh_names *n, const char *what, size_t nf, cb_error *err)
{
    if (!n->count) return CB_OK;
    if (!n->names || !n->face)
        return cbi_err(err, CB_ERR_INVALID, "%s names without their arrays", what);
    for (size_t i = 0; i < n->count; i++)
        if (!n->names[i] || strpbrk(n->names[i], "\n#"))
            return cbi_err(err, CB_ERR_INVALID,
                           "%s name %zu is missing or holds a newline or '#'", what, i);
    for (size_t f = 0; f < nf; f++)
        if (n->face[f] != CB_NO_INDEX && n->face[f] >= n->count)
            return cbi_err(err, CB_ERR_RANGE, "face %zu: %s index %u out of range (%zu names)",
                           f, what, n->face[f], n->count);
    return CB_OK;
}

static cb_result check_props(const cb_mesh_prop *p, size_t np, size_t nrec, const char *what,
                             cb_error *err)
{
    if (np && !p) return cbi_err(err, CB_ERR_INVALID, "no %s properties", what);
    for (size_t i = 0; i < np; i++) {
        const char *nm = p[i].name;
        size_t len = strnlen(nm, sizeof p[i].name);
        int bad = len == 0 || len == sizeof p[i].name;
        for (size_t k = 0; k < len && !bad; k++) bad = strchr(" \t\r\v\f\n", nm[k]) != NULL;
        if (bad)
            return cbi_err(err, CB_ERR_INVALID, "%s property %zu: a PLY name is one word", what,
                           i);
        if (!valid_type(p[i].type) || !p[i].data)
            return cbi_err(err, CB_ERR_INVALID, "%s property '%s' has no type or data", what,
                           nm);
        if (p[i].count_type == CB_PROP_NONE) continue;
        if (!count_max(p[i].count_type) || !p[i].list_start || p[i].list_start[0])
            return cbi_err(err, CB_ERR_INVALID,
                           "%s property '%s': a list needs an integer count type and offsets",
                           what, nm);
        for (size_t r = 0; r < nrec; r++) {
            size_t n = p[i].list_start[r + 1] - p[i].list_start[r];
            if (p[i].list_start[r + 1] < p[i].list_start[r] || n > count_max(p[i].count_type))
                return cbi_err(err, CB_ERR_RANGE,
                               "%s property '%s': record %zu has a bad length", what, nm, r);
        }
    }
    return CB_OK;
}

static cb_result check_faces(const cb_mesh *m, cb_error *err)
{
    size_t nf = cb_mesh_face_count(m);
    size_t nc = 3 * nf;
    if (m->face_start) {
        if (!m->corners || m->face_start[0])
            return cbi_err(err, CB_ERR_INVALID, "faces without corners");
        for (size_t f = 0; f < nf; f++)
            if (m->face_start[f + 1] < m->face_start[f] + 3)
                return cbi_err(err, CB_ERR_INVALID, "face %zu has fewer than 3 corners", f);
        nc = m->face_start[nf];
        for (size_t c = 0; c < nc; c++)
            if (m->corners[c] >= m->nverts)
                return cbi_err(err, CB_ERR_RANGE,
                               "corner %zu: index %u out of range (%zu vertices)", c,
                               m->corners[c], m->nverts);
    } else if (m->corner_texcoord || m->corner_normal) {
        return cbi_err(err, CB_ERR_INVALID, "corner attributes without faces");
    }
    if (m->ntexcoords && (!m->texcoords || m->texcoord_dim < 1 || m->texcoord_dim > 3))
        return cbi_err(err, CB_ERR_INVALID, "texture coordinates need 1 to 3 values");
    for (size_t i = 0; i < m->texcoord_dim * m->ntexcoords; i++)
        if (!isfinite(m->texcoords[i]))
            return cbi_err(err, CB_ERR_NONFINITE,
                           "texture coordinate %zu has a non-finite value",
                           i / m->texcoord_dim + 1);
    if (m->nnormals && !m->normals) return cbi_err(err, CB_ERR_INVALID, "no normals");
    for (size_t i = 0; i < 3 * m->nnormals; i++)
        if (!isfinite(m->normals[i]))
            return cbi_err(err, CB_ERR_NONFINITE, "normal %zu has a non-finite value",
                           i / 3 + 1);
    for (size_t c = 0; c < nc; c++) {
        if (m->corner_texcoord && m->corner_texcoord[c] != CB_NO_INDEX &&
            m->corner_texcoord[c] >= m->ntexcoords)
            return cbi_err(err, CB_ERR_RANGE,
                           "corner %zu: texture coordinate %u out of range (%zu)", c,
                           m->corner_texcoord[c], m->ntexcoords);
        if (m->corner_normal && m->corner_normal[c] != CB_NO_INDEX &&
            m->corner_normal[c] >= m->nnormals)
            return cbi_err(err, CB_ERR_RANGE, "corner %zu: normal %u out of range (%zu)", c,
                           m->corner_normal[c], m->nnormals);
    }
    cb_result r;
    if ((r = check_names(&m->objects, "object", nf, err)) ||
        (r = check_names(&m->groups, "group", nf, err)) ||
        (r = check_names(&m->materials, "material", nf, err)) ||
        (r = check_names(&m->mtllibs, "material library", nf, err)) ||
        (r = check_props(m->vert_props, m->nvert_props, m->nverts, "vertex", err)) ||
        (r = check_props(m->face_props, m->nface_props, nf, "face", err)))
        return r;
    return CB_OK;
}

/* "mtllib", "o", "g", "usemtl" before face f when its name differs from face f - 1's. */
static void obj_name(wbuf *b, const cb_mesh_names *n, const char *kw, size_t f)
{
    if (!n->count) return;
    uint32_t cur = n->face[f];
    if (cur == CB_NO_INDEX || (f > 0 && n->face[f - 1] == cur)) return;
    size_t len = strlen(n->names[cur]);
    wb_printf(b, "%s ", kw);
    wb_bytes(b, n->names[cur], len);
    /* A final backslash would join the next line. */
    if (len && n->names[cur][len - 1] == '\\') wb_bytes(b, " ", 1);
    wb_bytes(b, "\n", 1);
}

static void write_obj_faces(wbuf *b, const cb_mesh *m)
{
    size_t nf = cb_mesh_face_count(m);
    wb_printf(b, "# cagebind %s: %zu vertices, %zu faces\n", CB_VERSION, m->nverts, nf);
    /* The library of the first face at the top, where OBJ files have it. */
    int lib_on_top = nf && m->mtllibs.count && m->mtllibs.face[0] != CB_NO_INDEX;
    if (lib_on_top) obj_name(b, &m->mtllibs, "mtllib", 0);
    const double *v = m->verts;
    for (size_t i = 0; i < m->nverts && !b->oom; i++)
        wb_printf(b, "v %.17g %.17g %.17g\n", v[3 * i], v[3 * i + 1], v[3 * i + 2]);
    for (size_t i = 0; i < m->ntexcoords && !b->oom; i++) {
        wb_printf(b, "vt");
        for (unsigned k = 0; k < m->texcoord_dim; k++)
            wb_printf(b, " %.17g", m->texcoords[m->texcoord_dim * i + k]);
        wb_bytes(b, "\n", 1);
    }
    for (size_t i = 0; i < m->nnormals && !b->oom; i++)
        wb_printf(b, "vn %.17g %.17g %.17g\n", m->normals[3 * i], m->normals[3 * i + 1],
                  m->normals[3 * i + 2]);
    for (size_t f = 0; f < nf && !b->oom; f++) {
        if (f || !lib_on_top) obj_name(b, &m->mtllibs, "mtllib", f);
        obj_name(b, &m->objects, "o", f);
        obj_name(b, &m->groups, "g", f);
        obj_name(b, &m->materials, "usemtl", f);
        const uint32_t *c;
        size_t c0, n = cb_mesh_face(m, f, &c, &c0);
        wb_bytes(b, "f", 1);
        for (size_t k = 0; k < n; k++) {
            uint32_t t = m->corner_texcoord ? m->corner_texcoord[c0 + k] : CB_NO_INDEX;
            uint32_t nn = m->corner_normal ? m->corner_normal[c0 + k] : CB_NO_INDEX;
            unsigned long vi = (unsigned long)c[k] + 1;
            if (t == CB_NO_INDEX && nn == CB_NO_INDEX)
                wb_printf(b, " %lu", vi);
            else if (nn == CB_NO_INDEX)
                wb_printf(b, " %lu/%lu", vi, (unsigned long)t + 1);
            else if (t == CB_NO_INDEX)
                wb_printf(b, " %lu//%lu", vi, (unsigned long)nn + 1);
            else
                wb_printf(b, " %lu/%lu/%lu", vi, (unsigned long)t + 1, (unsigned long)nn + 1);
        }
        wb_bytes(b, "\n", 1);
    }
}

static void write_off_faces(wbuf *b, const cb_mesh *m)
{
    size_t nf = cb_mesh_face_count(m);
    wb_printf(b, "OFF\n%zu %zu 0\n", m->nverts, nf);
    const double *v = m->verts;
    for (size_t i = 0; i < m->nverts && !b->oom; i++)
        wb_printf(b, "%.17g %.17g %.17g\n", v[3 * i], v[3 * i + 1], v[3 * i + 2]);
    for (size_t f = 0; f < nf && !b->oom; f++) {
        const uint32_t *c;
        size_t n = cb_mesh_face(m, f, &c, NULL);
        wb_printf(b, "%zu", n);
        for (size_t k = 0; k < n; k++) wb_printf(b, " %u", (unsigned)c[k]);
        wb_bytes(b, "\n", 1);
    }
}

static void ply_header_props(wbuf *b, const cb_mesh_prop *p, size_t np)
{
    for (size_t i = 0; i < np; i++) {
        if (p[i].count_type != CB_PROP_NONE)
            wb_printf(b, "property list %s %s %s\n", ply_type_name[p[i].count_type],
                      ply_type_name[p[i].type], p[i].name);
        else
            wb_printf(b, "property %s %s\n", ply_type_name[p[i].type], p[i].name);
    }
}

/* One value of type t, little endian (a double holds every type exactly). */
static void ply_value(wbuf *b, cb_prop_type t, double d)
{
    switch (t) {
    case CB_PROP_I8:
    case CB_PROP_U8: {
        unsigned char u = (unsigned char)(t == CB_PROP_I8 ? (int8_t)d : (uint8_t)d);
        wb_bytes(b, &u, 1);
        break;
    }
    case CB_PROP_I16:
    case CB_PROP_U16: {
        uint16_t w = t == CB_PROP_I16 ? (uint16_t)(int16_t)d : (uint16_t)d;
        unsigned char u[2] = {(unsigned char)w, (unsigned char)(w >> 8)};
        wb_bytes(b, u, 2);
        break;
    }
    case CB_PROP_I32: wb_le32(b, (uint32_t)(int32_t)d); break;
    case CB_PROP_U32: wb_le32(b, (uint32_t)d); break;
    case CB_PROP_F32: {
        float f = (float)d;
        uint32_t w;
        memcpy(&w, &f, 4);
        wb_le32(b, w);
        break;
    }
    default: {
        uint64_t w;
        memcpy(&w, &d, 8);
        wb_le64(b, w);
        break;
    }
    }
}

static void ply_record_props(wbuf *b, const cb_mesh_prop *p, size_t np, size_t r)
{
    for (size_t i = 0; i < np; i++) {
        if (p[i].count_type == CB_PROP_NONE) {
            ply_value(b, p[i].type, cb_mesh_prop_value(&p[i], r));
            continue;
        }
        size_t s = p[i].list_start[r], e = p[i].list_start[r + 1];
        ply_value(b, p[i].count_type, (double)(e - s));
        for (size_t k = s; k < e; k++) ply_value(b, p[i].type, cb_mesh_prop_value(&p[i], k));
    }
}

static void write_ply_faces(wbuf *b, const cb_mesh *m)
{
    size_t nf = cb_mesh_face_count(m), maxdeg = 3;
    for (size_t f = 0; m->face_start && f < nf; f++)
        if (m->face_start[f + 1] - m->face_start[f] > maxdeg)
            maxdeg = m->face_start[f + 1] - m->face_start[f];
    wb_printf(b,
              "ply\nformat binary_little_endian 1.0\ncomment cagebind %s\n"
              "element vertex %zu\nproperty double x\nproperty double y\n"
              "property double z\n",
              CB_VERSION, m->nverts);
    ply_header_props(b, m->vert_props, m->nvert_props);
    wb_printf(b, "element face %zu\nproperty list %s int vertex_indices\n", nf,
              maxdeg > 255 ? "int" : "uchar");
    ply_header_props(b, m->face_props, m->nface_props);
    wb_printf(b, "end_header\n");
    for (size_t i = 0; i < m->nverts && !b->oom; i++) {
        for (int k = 0; k < 3; k++) ply_value(b, CB_PROP_F64, m->verts[3 * i + k]);
        ply_record_props(b, m->vert_props, m->nvert_props, i);
    }
    for (size_t f = 0; f < nf && !b->oom; f++) {
        const uint32_t *c;
        size_t n = cb_mesh_face(m, f, &c, NULL);
        ply_value(b, maxdeg > 255 ? CB_PROP_I32 : CB_PROP_U8, (double)n);
        for (size_t k = 0; k < n; k++) wb_le32(b, c[k]);
        ply_record_props(b, m->face_props, m->nface_props, f);
    }
}

cb_result cb_mesh_write_memory(cb_format fmt, const cb_mesh *m, void **data, size_t *size,
                               cb_error *err)
{
    return cb_mesh_write_memory_opt(fmt, m, NULL, data, size, err);
}

cb_result cb_mesh_write_memory_opt(cb_format fmt, const cb_mesh *m, const cb_write_options *opt,
                                   void **data, size_t *size, cb_error *err)
{
    *data = NULL;
    *size = 0;
    cb_result r = check_mesh(m, err);
    if (r) return r;
    if (fmt == CB_FMT_GLTF || fmt == CB_FMT_GLB)
        return cbio_write_gltf(fmt, m, opt ? opt->flags : 0, data, size, err);
    if (opt && (opt->flags & CB_WRITE_NORMALS)) {
        cb_mesh copy;
        if (cb_mesh_copy(&copy, m) != CB_OK)
            return cbi_err(err, CB_ERR_NOMEM, "out of memory copying the mesh");
        cb_write_options o = {opt->flags & ~CB_WRITE_NORMALS};
        r = check_faces(&copy, err);
        if (!r) r = cb_mesh_recompute_normals(&copy, err);
        if (!r) r = cb_mesh_write_memory_opt(fmt, &copy, &o, data, size, err);
        cb_mesh_free(&copy);
        return r;
    }
    wbuf b = {NULL, 0, 0, 0};
    int faces = opt && (opt->flags & CB_WRITE_FACES);
    if (faces && (r = check_faces(m, err))) return r;
    if (faces && fmt == CB_FMT_PLY && m->nverts > 2147483647u)
        return cbi_err(err, CB_ERR_LIMIT, "%zu vertices do not fit PLY int indices", m->nverts);
    if (faces && (fmt == CB_FMT_OBJ || fmt == CB_FMT_OFF || fmt == CB_FMT_PLY)) {
        if (fmt == CB_FMT_OBJ)
            write_obj_faces(&b, m);
        else if (fmt == CB_FMT_OFF)
            write_off_faces(&b, m);
        else
            write_ply_faces(&b, m);
        goto done;
    }
    const double *v = m->verts;
    const uint32_t *t = m->tris;
    switch (fmt) {
    case CB_FMT_OBJ:
        wb_printf(&b, "# cagebind %s: %zu vertices, %zu triangles\n", CB_VERSION, m->nverts,
                  m->ntris);
        for (size_t i = 0; i < m->nverts && !b.oom; i++)
            wb_printf(&b, "v %.17g %.17g %.17g\n", v[3 * i], v[3 * i + 1], v[3 * i + 2]);
        for (size_t i = 0; i < m->ntris && !b.oom; i++)
            wb_printf(&b, "f %lu %lu %lu\n", (unsigned long)t[3 * i] + 1,
                      (unsigned long)t[3 * i + 1] + 1, (unsigned long)t[3 * i + 2] + 1);
        break;
    case CB_FMT_OFF:
        wb_printf(&b, "OFF\n%zu %zu 0\n", m->nverts, m->ntris);
        for (size_t i = 0; i < m->nverts && !b.oom; i++)
            wb_printf(&b, "%.17g %.17g %.17g\n", v[3 * i], v[3 * i + 1], v[3 * i + 2]);
        for (size_t i = 0; i < m->ntris && !b.oom; i++)
            wb_printf(&b, "3 %u %u %u\n", (unsigned)t[3 * i], (unsigned)t[3 * i + 1],
                      (unsigned)t[3 * i + 2]);
        break;
    case CB_FMT_PLY:
        /* "int" indices: what most PLY tools expect. */
        if (m->nverts > 2147483647u)
            return cbi_err(err, CB_ERR_LIMIT, "%zu vertices do not fit PLY int indices",
                           m->nverts);
        wb_printf(&b,
                  "ply\nformat binary_little_endian 1.0\ncomment cagebind %s\n"
                  "element vertex %zu\nproperty double x\nproperty double y\n"
                  "property double z\nelement face %zu\n"
                  "property list uchar int vertex_indices\nend_header\n",
                  CB_VERSION, m->nverts, m->ntris);
        for (size_t i = 0; i < 3 * m->nverts && !b.oom; i++) {
            uint64_t bits;
            memcpy(&bits, &v[i], sizeof bits);
            wb_le64(&b, bits);
        }
        for (size_t i = 0; i < m->ntris && !b.oom; i++) {
            unsigned char three = 3;
            wb_bytes(&b, &three, 1);
            for (int k = 0; k < 3; k++) wb_le32(&b, t[3 * i + k]);
        }
        break;
    default:
        return cbi_err(err, CB_ERR_FORMAT, "cannot write format '%s'",
                       cb_format_name(fmt) ? cb_format_name(fmt) : "auto");
    }
done:
    if (b.oom) {
        free(b.p);
        return cbi_err(err, CB_ERR_NOMEM, "out of memory writing the mesh");
    }
    if (!b.p) b.p = malloc(1);
    if (!b.p) return cbi_err(err, CB_ERR_NOMEM, "out of memory");
    *data = b.p;
    *size = b.len;
    return CB_OK;
}

cb_result cb_mesh_write_file(const char *path, cb_format fmt, const cb_mesh *m, cb_error *err)
{
    return cb_mesh_write_file_opt(path, fmt, m, NULL, err);
}

cb_result cb_mesh_write_file_opt(const char *path, cb_format fmt, const cb_mesh *m,
                                 const cb_write_options *opt, cb_error *err)
{
    if (!path) return cbi_err(err, CB_ERR_INVALID, "no path");
    if (fmt == CB_FMT_AUTO) fmt = cb_format_from_path(path);
    if (fmt == CB_FMT_AUTO)
        return cbi_fail(err, CB_ERR_FORMAT, path, 0, -1,
                        "cannot tell the format from the extension (use .obj, .off, .ply, "
                        ".gltf or "
                        ".glb)");
    void *data = NULL;
    size_t size = 0;
    cb_result r = cb_mesh_write_memory_opt(fmt, m, opt, &data, &size, err);
    if (r) {
        if (err) snprintf(err->file, sizeof err->file, "%s", path);
        return r;
    }
    FILE *f = fopen(path, "wb");
    if (!f) {
        r = cbi_fail(err, CB_ERR_IO, path, 0, -1, "cannot create: %s", strerror(errno));
        goto cleanup;
    }
    int ok = fwrite(data, 1, size, f) == size;
    int saved = errno;
    if (fclose(f) != 0) {
        if (ok) saved = errno;
        ok = 0;
    }
    if (!ok) {
        r = cbi_fail(err, CB_ERR_IO, path, 0, -1, "write failed: %s", strerror(saved));
        remove(path);
    }
cleanup:
    free(data);
    return r;
}
