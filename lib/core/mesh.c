#include "core/internal.h"

#include <assert.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

cb_result cb_mesh_alloc(cb_mesh *m, size_t nverts, size_t ntris)
{
    memset(m, 0, sizeof *m);
    if (nverts > (size_t)-1 / 3 || ntris > (size_t)-1 / 3) return CB_ERR_NOMEM;
    m->verts = cbi_alloc_array(3 * nverts, sizeof *m->verts);
    m->tris = cbi_alloc_array(3 * ntris, sizeof *m->tris);
    if (!m->verts || !m->tris) {
        cb_mesh_free(m);
        return CB_ERR_NOMEM;
    }
    m->nverts = nverts;
    m->ntris = ntris;
    return CB_OK;
}

/* A copy of n items of sz bytes, or NULL for NULL; sets *fail on failure. */
static void *dup_array(const void *src, size_t n, size_t sz, int *fail)
{
    if (!src) return NULL;
    void *p = cbi_alloc_array(n, sz);
    if (!p) {
        *fail = 1;
        return NULL;
    }
    if (n) memcpy(p, src, n * sz);
    return p;
}

static void names_free(cb_mesh_names *n)
{
    for (size_t i = 0; n->names && i < n->count; i++) free(n->names[i]);
    free(n->names);
    free(n->face);
    memset(n, 0, sizeof *n);
}

static void props_free(cb_mesh_prop *p, size_t n)
{
    for (size_t i = 0; p && i < n; i++) {
        free(p[i].list_start);
        free(p[i].data);
    }
    free(p);
}

static void names_copy(cb_mesh_names *dst, const cb_mesh_names *src, size_t nfaces, int *fail)
{
    memset(dst, 0, sizeof *dst);
    if (!src->count || !src->names) return;
    dst->names = cbi_alloc_array(src->count, sizeof *dst->names);
    if (!dst->names) {
        *fail = 1;
        return;
    }
    /* count covers the names copied so far, so a failure (this copy's or an
     * earlier one's: *fail may be set already) frees them all. */
    for (size_t i = 0; i < src->count; i++) {
        dst->names[i] = cbi_alloc_array(strlen(src->names[i]) + 1, 1);
        if (!dst->names[i]) {
            *fail = 1;
            return;
        }
        memcpy(dst->names[i], src->names[i], strlen(src->names[i]) + 1);
        dst->count = i + 1;
    }
    dst->count = src->count;
    dst->face = dup_array(src->face, nfaces, sizeof *src->face, fail);
}

static cb_mesh_prop *props_copy(const cb_mesh_prop *src, size_t n, size_t nrec, int *fail)
{
    if (!src || !n) return NULL;
    cb_mesh_prop *dst = cbi_calloc_array(n, sizeof *dst);
    if (!dst) {
        *fail = 1;
        return NULL;
    }
    for (size_t i = 0; i < n && !*fail; i++) {
        const cb_mesh_prop *p = &src[i];
        memcpy(dst[i].name, p->name, sizeof p->name);
        dst[i].type = p->type;
        dst[i].count_type = p->count_type;
        size_t items = nrec;
        if (p->list_start) {
            dst[i].list_start = dup_array(p->list_start, nrec + 1, sizeof *p->list_start, fail);
            items = p->list_start[nrec];
        }
        dst[i].data = dup_array(p->data, items, cb_prop_type_size(p->type), fail);
    }
    return dst;
}

cb_result cb_mesh_copy(cb_mesh *dst, const cb_mesh *src)
{
    cb_result r = cb_mesh_alloc(dst, src->nverts, src->ntris);
    if (r) return r;
    memcpy(dst->verts, src->verts, 3 * src->nverts * sizeof *src->verts);
    memcpy(dst->tris, src->tris, 3 * src->ntris * sizeof *src->tris);
    dst->polys_split = src->polys_split;
    dst->nonconvex_split = src->nonconvex_split;
    int fail = 0;
    size_t nf = cb_mesh_face_count(src);
    if (src->face_start) {
        size_t nc = src->face_start[src->nfaces];
        dst->nfaces = src->nfaces;
        dst->face_start = dup_array(src->face_start, nf + 1, sizeof *src->face_start, &fail);
        dst->corners = dup_array(src->corners, nc, sizeof *src->corners, &fail);
        dst->tri_face = dup_array(src->tri_face, src->ntris, sizeof *src->tri_face, &fail);
        dst->face_rule = dup_array(src->face_rule, nf, sizeof *src->face_rule, &fail);
        dst->corner_texcoord = dup_array(src->corner_texcoord, nc, sizeof *src->corner_texcoord,
                                         &fail);
        dst->corner_normal = dup_array(src->corner_normal, nc, sizeof *src->corner_normal,
                                       &fail);
    }
    dst->ntexcoords = src->ntexcoords;
    dst->texcoord_dim = src->texcoord_dim;
    dst->texcoords = dup_array(src->texcoords, src->ntexcoords,
                               src->texcoord_dim * sizeof *src->texcoords, &fail);
    dst->nnormals = src->nnormals;
    dst->normals = dup_array(src->normals, src->nnormals, 3 * sizeof *src->normals, &fail);
    names_copy(&dst->groups, &src->groups, nf, &fail);
    names_copy(&dst->objects, &src->objects, nf, &fail);
    names_copy(&dst->materials, &src->materials, nf, &fail);
    names_copy(&dst->mtllibs, &src->mtllibs, nf, &fail);
    dst->vert_props = props_copy(src->vert_props, src->nvert_props, src->nverts, &fail);
    if (dst->vert_props) dst->nvert_props = src->nvert_props;
    dst->face_props = props_copy(src->face_props, src->nface_props, nf, &fail);
    if (dst->face_props) dst->nface_props = src->nface_props;
    dst->source = dup_array(src->source, src->source_size, 1, &fail);
    if (dst->source) dst->source_size = src->source_size;
    dst->gltf_mesh = src->gltf_mesh;
    if (fail) {
        cb_mesh_free(dst);
        return CB_ERR_NOMEM;
    }
    return CB_OK;
}

void cb_mesh_free(cb_mesh *m)
{
    if (!m) return;
    free(m->verts);
    free(m->tris);
    free(m->face_start);
    free(m->corners);
    free(m->tri_face);
    free(m->face_rule);
    free(m->texcoords);
    free(m->normals);
    free(m->corner_texcoord);
    free(m->corner_normal);
    names_free(&m->groups);
    names_free(&m->objects);
    names_free(&m->materials);
    names_free(&m->mtllibs);
    props_free(m->vert_props, m->nvert_props);
    props_free(m->face_props, m->nface_props);
    free(m->source);
    memset(m, 0, sizeof *m);
}

size_t cb_mesh_face_count(const cb_mesh *m)
{
    return m->face_start ? m->nfaces : m->ntris;
}

size_t cb_mesh_face(const cb_mesh *m, size_t f, const uint32_t **corners, size_t *first_corner)
{
    assert(f < cb_mesh_face_count(m));
    if (!m->face_start) {
        *corners = m->tris + 3 * f;
        if (first_corner) *first_corner = 3 * f;
        return 3;
    }
    *corners = m->corners + m->face_start[f];
    if (first_corner) *first_corner = m->face_start[f];
    return m->face_start[f + 1] - m->face_start[f];
}

size_t cb_mesh_tri_face(const cb_mesh *m, size_t t)
{
    assert(t < m->ntris);
    return m->tri_face ? m->tri_face[t] : t;
}

cb_tri_rule cb_mesh_face_rule(const cb_mesh *m, size_t f)
{
    assert(f < cb_mesh_face_count(m));
    return m->face_rule ? (cb_tri_rule)m->face_rule[f] : CB_TRI_AS_READ;
}

size_t cb_prop_type_size(cb_prop_type t)
{
    static const size_t size[] = {0, 1, 1, 2, 2, 4, 4, 4, 8};
    return (unsigned)t < sizeof size / sizeof size[0] ? size[t] : 0;
}

double cb_mesh_prop_value(const cb_mesh_prop *p, size_t i)
{
    switch (p->type) {
    case CB_PROP_I8: return ((const int8_t *)p->data)[i];
    case CB_PROP_U8: return ((const uint8_t *)p->data)[i];
    case CB_PROP_I16: return ((const int16_t *)p->data)[i];
    case CB_PROP_U16: return ((const uint16_t *)p->data)[i];
    case CB_PROP_I32: return ((const int32_t *)p->data)[i];
    case CB_PROP_U32: return ((const uint32_t *)p->data)[i];
    case CB_PROP_F32: return ((const float *)p->data)[i];
    case CB_PROP_F64: return ((const double *)p->data)[i];
    default: return NAN;
    }
}

const cb_mesh_prop *cb_mesh_prop_find(const cb_mesh_prop *props, size_t n, const char *name)
{
    for (size_t i = 0; props && name && i < n; i++)
        if (strcmp(props[i].name, name) == 0) return &props[i];
    return NULL;
}

static void bbox_points(const double *p, size_t n, double lo[3], double hi[3])
{
    if (!n) {
        for (int k = 0; k < 3; k++) lo[k] = hi[k] = 0.0;
        return;
    }
    for (int k = 0; k < 3; k++) lo[k] = hi[k] = p[k];
    for (size_t i = 1; i < n; i++)
        for (int k = 0; k < 3; k++) {
            double v = p[3 * i + k];
            if (v < lo[k]) lo[k] = v;
            if (v > hi[k]) hi[k] = v;
        }
}

void cb_mesh_bbox(const cb_mesh *m, double lo[3], double hi[3])
{
    bbox_points(m->verts, m->nverts, lo, hi);
}

double cb_points_diagonal(const double *pts, size_t n)
{
    double lo[3], hi[3];
    bbox_points(pts, n, lo, hi);
    double dx = hi[0] - lo[0], dy = hi[1] - lo[1], dz = hi[2] - lo[2];
    return sqrt(dx * dx + dy * dy + dz * dz);
}

double cb_mesh_diagonal(const cb_mesh *m)
{
    return cb_points_diagonal(m->verts, m->nverts);
}

static const char *const method_names[] = {
    [CB_METHOD_NONE] = NULL,           [CB_METHOD_MVC] = "mvc",   [CB_METHOD_GREEN] = "green",
    [CB_METHOD_HARMONIC] = "harmonic", [CB_METHOD_IMVC] = "imvc", [CB_METHOD_QMVC] = "qmvc",
};

const char *cb_method_name(cb_method m)
{
    if ((unsigned)m >= sizeof method_names / sizeof method_names[0]) return NULL;
    return method_names[m];
}

cb_method cb_method_from_name(const char *s)
{
    if (!s) return CB_METHOD_NONE;
    for (size_t i = 1; i < sizeof method_names / sizeof method_names[0]; i++)
        if (method_names[i] && strcmp(s, method_names[i]) == 0) return (cb_method)i;
    return CB_METHOD_NONE;
}

cb_result cb_weights_alloc_as(cb_weights *w, cb_method m, size_t npoints, size_t nphi,
                              size_t npsi, cb_dtype dt)
{
    memset(w, 0, sizeof *w);
    size_t ncols = nphi + npsi;
    if (ncols && npoints > (size_t)-1 / ncols) return CB_ERR_NOMEM;
    if (dt == CB_DTYPE_F32) {
        w->wf = cbi_alloc_array(npoints * ncols, sizeof *w->wf);
        if (!w->wf) return CB_ERR_NOMEM;
    } else {
        w->w = cbi_alloc_array(npoints * ncols, sizeof *w->w);
        if (!w->w) return CB_ERR_NOMEM;
    }
    w->dtype = dt == CB_DTYPE_F32 ? CB_DTYPE_F32 : CB_DTYPE_F64;
    w->method = m;
    w->npoints = npoints;
    w->ncols = ncols;
    w->nphi = nphi;
    w->npsi = npsi;
    return CB_OK;
}

cb_result cb_weights_alloc(cb_weights *w, cb_method m, size_t npoints, size_t nphi, size_t npsi)
{
    return cb_weights_alloc_as(w, m, npoints, nphi, npsi, CB_DTYPE_F64);
}

const double *cb_weights_row(const cb_weights *w, size_t r, double *buf)
{
    if (w->dtype != CB_DTYPE_F32) return w->w + r * w->ncols;
    const float *src = w->wf + r * w->ncols;
    for (size_t j = 0; j < w->ncols; j++) buf[j] = src[j];
    return buf;
}

int cb_weights_have_data(const cb_weights *w)
{
    return w->dtype == CB_DTYPE_F32 ? w->wf != NULL : w->w != NULL;
}

cb_result cb_weights_convert(cb_weights *w, cb_dtype dt, cb_error *err)
{
    if (!w) return cbi_err(err, CB_ERR_INVALID, "weights: NULL argument");
    dt = dt == CB_DTYPE_F32 ? CB_DTYPE_F32 : CB_DTYPE_F64;
    if (w->dtype == dt) return CB_OK;
    if (!cb_weights_have_data(w)) return cbi_err(err, CB_ERR_INVALID, "weights: no data");
    size_t n = w->npoints * w->ncols; /* allocated, so no overflow */
    if (dt == CB_DTYPE_F32) {
        float *f = cbi_alloc_array(n, sizeof *f);
        if (!f) return cbi_err(err, CB_ERR_NOMEM, "weights: out of memory for %zu floats", n);
        for (size_t i = 0; i < n; i++) f[i] = (float)w->w[i];
        free(w->w);
        w->w = NULL;
        w->wf = f;
    } else {
        double *d = cbi_alloc_array(n, sizeof *d);
        if (!d) return cbi_err(err, CB_ERR_NOMEM, "weights: out of memory for %zu doubles", n);
        for (size_t i = 0; i < n; i++) d[i] = w->wf[i];
        free(w->wf);
        w->wf = NULL;
        w->w = d;
    }
    w->dtype = dt;
    return CB_OK;
}

void cb_weights_free(cb_weights *w)
{
    if (!w) return;
    free(w->w);
    free(w->wf);
    memset(w, 0, sizeof *w);
}
