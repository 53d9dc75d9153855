/* The builder every mesh reader feeds: vertices, the triangles the methods
 * use, the faces as read with the rule that triangulated each, OBJ texture
 * coordinates, normals and face names, PLY extra properties. Arrays grow by
 * doubling. A file of plain triangles stores no face arrays at all (the
 * faces are the triangles); the first polygon or attributed corner fills
 * them in for the faces before it. */
#include "io/mesh_io_internal.h"

#include <assert.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Reallocates ptr to n items of its type; jumps to oom on failure, leaving
 * ptr as it was. */
#define RESIZE(ptr, n)                                           \
    do {                                                         \
        void *q_ = cbi_realloc_array((ptr), (n), sizeof *(ptr)); \
        if (!q_) goto oom;                                       \
        (ptr) = q_;                                              \
    } while (0)

static size_t next_cap(size_t cap, size_t want, size_t min)
{
    if (cap < min) cap = min;
    while (cap < want) cap = cap > (size_t)-1 / 2 ? want : cap * 2;
    return cap;
}

void cbio_init(cbio_builder *b, const char *name, const cb_read_options *opt, cb_error *err)
{
    memset(b, 0, sizeof *b);
    b->name = name ? name : "";
    b->err = err;
    b->max_v = opt && opt->max_vertices ? opt->max_vertices : CBIO_DEFAULT_MAX_VERTICES;
    b->max_f = opt && opt->max_faces ? opt->max_faces : CBIO_DEFAULT_MAX_FACES;
    b->max_deg = opt && opt->max_face_degree ? opt->max_face_degree : CBIO_DEFAULT_MAX_DEGREE;
    b->skip = opt ? opt->skip : 0;
    /* Triangles hold uint32_t indices. */
    if (b->max_v > UINT32_MAX) b->max_v = UINT32_MAX;
    if (b->max_deg < 3) b->max_deg = 3;
    b->groups.cur = b->objects.cur = b->materials.cur = b->mtllibs.cur = CB_NO_INDEX;
}

/* Hands every array to out as is (no allocation); b keeps only scratch. */
static void move_into(cbio_builder *b, cb_mesh *out)
{
    memset(out, 0, sizeof *out);
    out->nverts = b->nv;
    out->verts = b->verts;
    out->ntris = b->nt;
    out->tris = b->tris;
    out->polys_split = b->polys_split;
    out->nonconvex_split = b->nonconvex_split;
    if (b->faces_on) {
        out->nfaces = b->nf;
        out->face_start = b->fstart;
        out->corners = b->corners;
        out->tri_face = b->tri_face;
        out->face_rule = b->frule;
        out->corner_texcoord = b->ctex;
        out->corner_normal = b->cnrm;
    }
    out->ntexcoords = b->ntex;
    out->texcoord_dim = b->texdim;
    out->texcoords = b->tex;
    out->nnormals = b->nnrm;
    out->normals = b->nrm;
    out->groups = b->groups.n;
    out->objects = b->objects.n;
    out->materials = b->materials.n;
    out->mtllibs = b->mtllibs.n;
    out->nvert_props = b->nprops[CBIO_VERT];
    out->vert_props = b->props[CBIO_VERT];
    out->nface_props = b->nprops[CBIO_FACE];
    out->face_props = b->props[CBIO_FACE];
    uint32_t *keep_poly = b->poly, *keep_vt = b->poly_vt, *keep_vn = b->poly_vn;
    char *keep_line = b->line;
    cbio_prop_fill *f0 = b->fill[0], *f1 = b->fill[1];
    cbio_tri_scratch ts = b->ts;
    const char *name = b->name;
    cb_error *err = b->err;
    memset(b, 0, sizeof *b);
    b->poly = keep_poly, b->poly_vt = keep_vt, b->poly_vn = keep_vn;
    b->line = keep_line;
    b->fill[0] = f0, b->fill[1] = f1;
    b->ts = ts;
    b->name = name;
    b->err = err;
}

void cbio_release(cbio_builder *b)
{
    cb_mesh m;
    move_into(b, &m);
    cb_mesh_free(&m);
    free(b->poly);
    free(b->poly_vt);
    free(b->poly_vn);
    free(b->line);
    free(b->fill[0]);
    free(b->fill[1]);
    cbio_tri_scratch_free(&b->ts);
    memset(b, 0, sizeof *b);
}

cb_result cbio_fail(cbio_builder *b, cb_result code, long line, long long off, const char *fmt,
                    ...)
{
    cb_error *e = b->err;
    if (!e) return code;
    char msg[sizeof e->message];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return cbi_fail(e, code, b->name, line, off, "%s", msg);
}

static cb_result grow_verts(cbio_builder *b, size_t want)
{
    if (want <= b->vcap) return CB_OK;
    size_t cap = next_cap(b->vcap, want, 64);
    double *nv = cbi_realloc_array(b->verts, cap, 3 * sizeof *nv);
    if (!nv) return cbio_fail(b, CB_ERR_NOMEM, 0, -1, "out of memory (%zu vertices)", want);
    b->verts = nv;
    b->vcap = cap;
    return CB_OK;
}

static cb_result grow_tris(cbio_builder *b, size_t want)
{
    if (want <= b->tcap) return CB_OK;
    size_t cap = next_cap(b->tcap, want, 64);
    uint32_t *nt = cbi_realloc_array(b->tris, cap, 3 * sizeof *nt);
    if (!nt) goto oom;
    b->tris = nt;
    if (b->faces_on) RESIZE(b->tri_face, cap);
    b->tcap = cap;
    return CB_OK;
oom:
    return cbio_fail(b, CB_ERR_NOMEM, 0, -1, "out of memory (%zu triangles)", want);
}

cb_result cbio_reserve(cbio_builder *b, size_t nv, size_t nt)
{
    cb_result r = grow_verts(b, nv < b->max_v ? nv : b->max_v);
    if (r) return r;
    return grow_tris(b, nt < b->max_f ? nt : b->max_f);
}

cb_result cbio_vertex(cbio_builder *b, double x, double y, double z, long line, long long off)
{
    if (!isfinite(x) || !isfinite(y) || !isfinite(z))
        return cbio_fail(b, CB_ERR_NONFINITE, line, off,
                         "vertex %zu has a non-finite coordinate (%g %g %g)", b->nv + 1, x, y,
                         z);
    if (b->nv >= b->max_v)
        return cbio_fail(b, CB_ERR_LIMIT, line, off,
                         "more than %zu vertices (the configured limit)", b->max_v);
    cb_result r = grow_verts(b, b->nv + 1);
    if (r) return r;
    double *v = b->verts + 3 * b->nv++;
    v[0] = x;
    v[1] = y;
    v[2] = z;
    return CB_OK;
}

cb_result cbio_poly_room(cbio_builder *b, size_t n, long line, long long off)
{
    if (n > b->max_deg)
        return cbio_fail(b, CB_ERR_LIMIT, line, off,
                         "face with more than %zu corners (the configured limit)", b->max_deg);
    if (n <= b->polycap) return CB_OK;
    size_t cap = next_cap(b->polycap, n, 16);
    RESIZE(b->poly, cap);
    RESIZE(b->poly_vt, cap);
    RESIZE(b->poly_vn, cap);
    b->polycap = cap;
    return CB_OK;
oom:
    return cbio_fail(b, CB_ERR_NOMEM, line, off, "out of memory");
}

/* ------------------------------------------------------------------------ */
/* Faces as read                                                              */

/* The faces so far are the triangles (nf == nt): store them as faces. */
static int faces_begin(cbio_builder *b)
{
    assert(b->nf == b->nt);
    size_t fcap = b->nf + 16, ccap = 3 * b->nf + 64;
    b->fstart = cbi_alloc_array(fcap + 1, sizeof *b->fstart);
    b->frule = cbi_alloc_array(fcap, sizeof *b->frule);
    b->corners = cbi_alloc_array(ccap, sizeof *b->corners);
    b->tri_face = cbi_alloc_array(b->tcap, sizeof *b->tri_face);
    if (!b->fstart || !b->frule || !b->corners || !b->tri_face) {
        free(b->fstart);
        free(b->frule);
        free(b->corners);
        free(b->tri_face);
        b->fstart = NULL, b->frule = NULL, b->corners = b->tri_face = NULL;
        return -1;
    }
    for (size_t f = 0; f <= b->nf; f++) b->fstart[f] = 3 * f;
    memset(b->frule, CB_TRI_AS_READ, b->nf);
    if (b->nt) memcpy(b->corners, b->tris, 3 * b->nt * sizeof *b->corners);
    for (size_t t = 0; t < b->nt; t++) b->tri_face[t] = (uint32_t)t;
    b->fcap = fcap;
    b->ccap = ccap;
    b->ncorners = 3 * b->nf;
    b->faces_on = 1;
    return 0;
}

/* A per-corner index array created for the corners so far, none set. */
static uint32_t *corner_column(const cbio_builder *b)
{
    uint32_t *c = cbi_alloc_array(b->ccap, sizeof *c);
    if (c)
        for (size_t i = 0; i < b->ncorners; i++) c[i] = CB_NO_INDEX;
    return c;
}

static int face_append(cbio_builder *b, const uint32_t *idx, const uint32_t *vt,
                       const uint32_t *vn, size_t n, size_t add, cb_tri_rule rule)
{
    if (b->nf + 1 > b->fcap) {
        size_t cap = next_cap(b->fcap, b->nf + 1, 16);
        RESIZE(b->fstart, cap + 1);
        RESIZE(b->frule, cap);
        b->fcap = cap;
    }
    if (b->ncorners + n > b->ccap) {
        size_t cap = next_cap(b->ccap, b->ncorners + n, 64);
        RESIZE(b->corners, cap);
        if (b->ctex) RESIZE(b->ctex, cap);
        if (b->cnrm) RESIZE(b->cnrm, cap);
        b->ccap = cap;
    }
    if (vt && !b->ctex && !(b->ctex = corner_column(b))) goto oom;
    if (vn && !b->cnrm && !(b->cnrm = corner_column(b))) goto oom;
    size_t c0 = b->ncorners;
    memcpy(b->corners + c0, idx, n * sizeof *idx);
    for (size_t k = 0; k < n; k++) {
        if (b->ctex) b->ctex[c0 + k] = vt ? vt[k] : CB_NO_INDEX;
        if (b->cnrm) b->cnrm[c0 + k] = vn ? vn[k] : CB_NO_INDEX;
    }
    b->fstart[b->nf + 1] = c0 + n;
    b->frule[b->nf] = (uint8_t)rule;
    for (size_t t = 0; t < add; t++) b->tri_face[b->nt + t] = (uint32_t)b->nf;
    b->ncorners = c0 + n;
    return 0;
oom:
    return -1;
}

/* Records the current name of names for face f (the next face). */
static int label_face(cbio_names *names, size_t f)
{
    if (!names->n.face) {
        if (names->cur == CB_NO_INDEX) return 0;
        size_t cap = f + 16;
        names->n.face = cbi_alloc_array(cap, sizeof *names->n.face);
        if (!names->n.face) return -1;
        for (size_t i = 0; i < f; i++) names->n.face[i] = CB_NO_INDEX;
        names->facecap = cap;
    }
    if (f + 1 > names->facecap) {
        size_t cap = next_cap(names->facecap, f + 1, 16);
        RESIZE(names->n.face, cap);
        names->facecap = cap;
    }
    names->n.face[f] = names->cur;
    return 0;
oom:
    return -1;
}

cb_result cbio_face_attr(cbio_builder *b, const uint32_t *idx, const uint32_t *vt,
                         const uint32_t *vn, size_t n, long line, long long off)
{
    if (n < 3)
        return cbio_fail(b, CB_ERR_PARSE, line, off,
                         "degenerate face with %zu corner%s (at least 3 needed)", n,
                         n == 1 ? "" : "s");
    if (n > b->max_deg)
        return cbio_fail(b, CB_ERR_LIMIT, line, off, "face with %zu corners (limit %zu)", n,
                         b->max_deg);
    size_t add = n - 2;
    if (b->nt > b->max_f || add > b->max_f - b->nt)
        return cbio_fail(b, CB_ERR_LIMIT, line, off,
                         "more than %zu triangles (the configured limit)", b->max_f);
    int keep_faces = !(b->skip & CB_READ_SKIP_FACES);
    if (keep_faces && b->nf >= UINT32_MAX)
        return cbio_fail(b, CB_ERR_LIMIT, line, off,
                         "more than %u faces (use CB_READ_SKIP_FACES)", UINT32_MAX);
    cb_result r = grow_tris(b, b->nt + add);
    if (r) return r;
    uint32_t *t = b->tris + 3 * b->nt;
    cb_tri_rule rule = CB_TRI_AS_READ;
    if (n == 3) {
        t[0] = idx[0];
        t[1] = idx[1];
        t[2] = idx[2];
    } else {
        int k = cbio_triangulate(b->verts, idx, n, !!(b->skip & CB_READ_FAN_QUADS), t, &b->ts);
        if (k < 0) return cbio_fail(b, CB_ERR_NOMEM, line, off, "out of memory");
        rule = (cb_tri_rule)k;
        b->polys_split++;
        b->nonconvex_split += rule == CB_TRI_EAR;
    }
    if (keep_faces) {
        if (!b->faces_on && (n != 3 || vt || vn) && faces_begin(b)) goto oom;
        if (b->faces_on && face_append(b, idx, vt, vn, n, add, rule)) goto oom;
    }
    /* Names label the faces as read, or the triangles when those are the faces. */
    size_t first = keep_faces ? b->nf : b->nt, count = keep_faces ? 1 : add;
    for (size_t f = first; !(b->skip & CB_READ_SKIP_ATTRIBUTES) && f < first + count; f++)
        if (label_face(&b->groups, f) || label_face(&b->objects, f) ||
            label_face(&b->materials, f) || label_face(&b->mtllibs, f))
            goto oom;
    b->nt += add;
    b->nf++;
    return CB_OK;
oom:
    return cbio_fail(b, CB_ERR_NOMEM, line, off, "out of memory");
}

cb_result cbio_face(cbio_builder *b, const uint32_t *idx, size_t n, long line, long long off)
{
    return cbio_face_attr(b, idx, NULL, NULL, n, line, off);
}

/* ------------------------------------------------------------------------ */
/* OBJ attributes and names                                                   */

cb_result cbio_texcoord(cbio_builder *b, const double *uvw, unsigned dim, long line)
{
    assert(dim >= 1 && dim <= 3);
    if (b->skip & CB_READ_SKIP_ATTRIBUTES) return CB_OK;
    for (unsigned k = 0; k < dim; k++)
        if (!isfinite(uvw[k]))
            return cbio_fail(b, CB_ERR_NONFINITE, line, -1,
                             "texture coordinate %zu has a non-finite value", b->ntex + 1);
    if (b->ntex >= b->max_v)
        return cbio_fail(b, CB_ERR_LIMIT, line, -1,
                         "more than %zu texture coordinates (the vertex limit)", b->max_v);
    if (b->ntex + 1 > b->texcap) {
        size_t cap = next_cap(b->texcap, b->ntex + 1, 64);
        double *p = cbi_realloc_array(b->tex, cap, 3 * sizeof *p);
        if (!p) return cbio_fail(b, CB_ERR_NOMEM, line, -1, "out of memory");
        b->tex = p;
        b->texcap = cap;
    }
    double *p = b->tex + 3 * b->ntex++;
    for (unsigned k = 0; k < 3; k++) p[k] = k < dim ? uvw[k] : 0.0;
    if (dim > b->texdim) b->texdim = dim;
    return CB_OK;
}

cb_result cbio_normal(cbio_builder *b, const double *n, long line)
{
    if (b->skip & CB_READ_SKIP_ATTRIBUTES) return CB_OK;
    if (!isfinite(n[0]) || !isfinite(n[1]) || !isfinite(n[2]))
        return cbio_fail(b, CB_ERR_NONFINITE, line, -1, "normal %zu has a non-finite value",
                         b->nnrm + 1);
    if (b->nnrm >= b->max_v)
        return cbio_fail(b, CB_ERR_LIMIT, line, -1, "more than %zu normals (the vertex limit)",
                         b->max_v);
    if (b->nnrm + 1 > b->nrmcap) {
        size_t cap = next_cap(b->nrmcap, b->nnrm + 1, 64);
        double *p = cbi_realloc_array(b->nrm, cap, 3 * sizeof *p);
        if (!p) return cbio_fail(b, CB_ERR_NOMEM, line, -1, "out of memory");
        b->nrm = p;
        b->nrmcap = cap;
    }
    memcpy(b->nrm + 3 * b->nnrm++, n, 3 * sizeof *n);
    return CB_OK;
}

cb_result cbio_set_name(cbio_builder *b, cbio_names *names, const char *s, const char *e,
                        long line)
{
    if (b->skip & CB_READ_SKIP_ATTRIBUTES) return CB_OK;
    size_t len = (size_t)(e - s);
    cb_mesh_names *n = &names->n;
    if (names->cur != CB_NO_INDEX && strlen(n->names[names->cur]) == len &&
        memcmp(n->names[names->cur], s, len) == 0)
        return CB_OK;
    if (n->count >= UINT32_MAX - 1)
        return cbio_fail(b, CB_ERR_LIMIT, line, -1, "too many names");
    if (n->count + 1 > names->namecap) {
        size_t cap = next_cap(names->namecap, n->count + 1, 8);
        RESIZE(n->names, cap);
        names->namecap = cap;
    }
    char *copy = cbi_alloc_array(len + 1, 1);
    if (!copy) goto oom;
    memcpy(copy, s, len);
    copy[len] = '\0';
    n->names[n->count] = copy;
    names->cur = (uint32_t)n->count++;
    return CB_OK;
oom:
    return cbio_fail(b, CB_ERR_NOMEM, line, -1, "out of memory");
}

/* ------------------------------------------------------------------------ */
/* Extra properties                                                           */

int cbio_prop_add(cbio_builder *b, int kind, const char *name, cb_prop_type type,
                  cb_prop_type count_type, size_t nrec, long line, long long off)
{
    assert(kind == CBIO_VERT || kind == CBIO_FACE);
    size_t n = b->nprops[kind];
    RESIZE(b->props[kind], n + 1);
    RESIZE(b->fill[kind], n + 1);
    cb_mesh_prop *p = &b->props[kind][n];
    cbio_prop_fill *f = &b->fill[kind][n];
    memset(p, 0, sizeof *p);
    memset(f, 0, sizeof *f);
    snprintf(p->name, sizeof p->name, "%s", name);
    p->type = type;
    p->count_type = count_type;
    b->nprops[kind] = n + 1;
    size_t sz = cb_prop_type_size(type);
    if (count_type == CB_PROP_NONE) {
        p->data = cbi_alloc_array(nrec ? nrec : 1, sz);
        if (!p->data) goto oom;
        f->cap = nrec;
    } else {
        f->rcap = 16;
        f->cap = 16;
        p->list_start = cbi_alloc_array(f->rcap, sizeof *p->list_start);
        p->data = cbi_alloc_array(f->cap, sz);
        if (!p->list_start || !p->data) goto oom;
        p->list_start[0] = 0;
    }
    return (int)n;
oom:
    cbio_fail(b, CB_ERR_NOMEM, line, off, "out of memory");
    return -1;
}

static void put_item(void *data, cb_prop_type t, size_t at, long long i, double d)
{
    switch (t) {
    case CB_PROP_I8: ((int8_t *)data)[at] = (int8_t)i; break;
    case CB_PROP_U8: ((uint8_t *)data)[at] = (uint8_t)i; break;
    case CB_PROP_I16: ((int16_t *)data)[at] = (int16_t)i; break;
    case CB_PROP_U16: ((uint16_t *)data)[at] = (uint16_t)i; break;
    case CB_PROP_I32: ((int32_t *)data)[at] = (int32_t)i; break;
    case CB_PROP_U32: ((uint32_t *)data)[at] = (uint32_t)i; break;
    case CB_PROP_F32: ((float *)data)[at] = (float)d; break;
    case CB_PROP_F64: ((double *)data)[at] = d; break;
    default: assert(0); break;
    }
}

cb_result cbio_prop_list(cbio_builder *b, int kind, int slot)
{
    cb_mesh_prop *p = &b->props[kind][slot];
    cbio_prop_fill *f = &b->fill[kind][slot];
    assert(p->count_type != CB_PROP_NONE);
    if (f->nrec + 2 > f->rcap) {
        size_t cap = next_cap(f->rcap, f->nrec + 2, 16);
        RESIZE(p->list_start, cap);
        f->rcap = cap;
    }
    f->nrec++;
    p->list_start[f->nrec] = f->nitems;
    return CB_OK;
oom:
    return cbio_fail(b, CB_ERR_NOMEM, 0, -1, "out of memory");
}

cb_result cbio_prop_item(cbio_builder *b, int kind, int slot, long long i, double d)
{
    cb_mesh_prop *p = &b->props[kind][slot];
    cbio_prop_fill *f = &b->fill[kind][slot];
    if (p->count_type == CB_PROP_NONE) {
        assert(f->nrec < f->cap);
        put_item(p->data, p->type, f->nrec++, i, d);
        return CB_OK;
    }
    if (f->nitems + 1 > f->cap) {
        size_t cap = next_cap(f->cap, f->nitems + 1, 16);
        void *q = cbi_realloc_array(p->data, cap, cb_prop_type_size(p->type));
        if (!q) return cbio_fail(b, CB_ERR_NOMEM, 0, -1, "out of memory");
        p->data = q;
        f->cap = cap;
    }
    put_item(p->data, p->type, f->nitems++, i, d);
    p->list_start[f->nrec] = f->nitems;
    return CB_OK;
}

/* ------------------------------------------------------------------------ */
/* Finish                                                                     */

cb_result cbio_finish(cbio_builder *b, cb_mesh *out)
{
    /* Callers expect non-NULL arrays even for an empty mesh. */
    if (!b->verts) b->verts = malloc(1);
    if (!b->tris) b->tris = malloc(1);
    if (!b->verts || !b->tris) return cbio_fail(b, CB_ERR_NOMEM, 0, -1, "out of memory");
    if (b->tex && b->texdim < 3) {
        /* Stored 3 per entry while the widest was unknown: pack them. */
        for (size_t i = 0; i < b->ntex; i++)
            for (unsigned k = 0; k < b->texdim; k++)
                b->tex[b->texdim * i + k] = b->tex[3 * i + k];
        double *p = cbi_realloc_array(b->tex, b->ntex, b->texdim * sizeof *p);
        if (p) b->tex = p;
    }
    cbio_names *all[4] = {&b->groups, &b->objects, &b->materials, &b->mtllibs};
    size_t nf = b->faces_on ? b->nf : b->nt;
    for (int k = 0; k < 4; k++) {
        /* Names given after the last face still get a face array. */
        if (all[k]->n.count && !all[k]->n.face) {
            all[k]->cur = CB_NO_INDEX;
            all[k]->n.face = cbi_alloc_array(nf, sizeof *all[k]->n.face);
            if (!all[k]->n.face) return cbio_fail(b, CB_ERR_NOMEM, 0, -1, "out of memory");
            for (size_t f = 0; f < nf; f++) all[k]->n.face[f] = CB_NO_INDEX;
        }
    }
    for (int kind = 0; kind < 2; kind++)
        for (size_t i = 0; i < b->nprops[kind]; i++)
            assert(b->fill[kind][i].nrec == (kind == CBIO_VERT ? b->nv : nf));
    move_into(b, out);
    return CB_OK;
}
