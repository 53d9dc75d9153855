/* libFuzzer target for the mesh readers. The first byte picks the format
 * (its value mod 5: AUTO, OBJ, OFF, PLY, STL), the read options' skip bits
 * (bits 4 and 5) and the OBJ round trips (bits 6 and 7); the rest is the
 * file, passed in an exact-size buffer with no NUL terminator. Checks the
 * reader's contract: on success every index is in range and every
 * coordinate finite, the faces as read and their attributes are consistent,
 * and the mesh survives write/read round trips (triangles, and faces with
 * their attributes) unchanged; on failure the mesh is zeroed and the error
 * carries the code and a message. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "cagebind.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void check_round_trip(const cb_mesh *m, cb_format fmt)
{
    void *buf = NULL;
    size_t len = 0;
    cb_error err;
    if (cb_mesh_write_memory(fmt, m, &buf, &len, &err) != CB_OK) abort();
    cb_mesh back;
    if (cb_mesh_read_memory(buf, len, fmt, "rt", NULL, &back, &err) != CB_OK) abort();
    if (back.nverts != m->nverts || back.ntris != m->ntris) abort();
    if (memcmp(back.verts, m->verts, 3 * m->nverts * sizeof *m->verts)) abort();
    if (memcmp(back.tris, m->tris, 3 * m->ntris * sizeof *m->tris)) abort();
    cb_mesh_free(&back);
    free(buf);
}

/* The faces as read, their attributes and the extra properties agree with
 * the triangles and with each other. */
static void check_faces(const cb_mesh *m)
{
    size_t nf = cb_mesh_face_count(m);
    if (m->face_start) {
        if (m->face_start[0] || !m->corners || !m->tri_face || !m->face_rule) abort();
        for (size_t f = 0; f < nf; f++) {
            if (m->face_start[f + 1] < m->face_start[f] + 3) abort();
            size_t t0 = m->face_start[f] - 2 * f, t1 = m->face_start[f + 1] - 2 * (f + 1);
            for (size_t t = t0; t < t1; t++)
                if (t >= m->ntris || m->tri_face[t] != f) abort();
            if (m->face_rule[f] > CB_TRI_DIAGONAL) abort();
            if ((m->face_rule[f] == CB_TRI_AS_READ) != (t1 - t0 == 1)) abort();
        }
        size_t nc = m->face_start[nf];
        if (nc - 2 * nf != m->ntris) abort();
        for (size_t c = 0; c < nc; c++) {
            if (m->corners[c] >= m->nverts) abort();
            if (m->corner_texcoord && m->corner_texcoord[c] != CB_NO_INDEX &&
                m->corner_texcoord[c] >= m->ntexcoords)
                abort();
            if (m->corner_normal && m->corner_normal[c] != CB_NO_INDEX &&
                m->corner_normal[c] >= m->nnormals)
                abort();
        }
    } else if (m->nfaces || m->corners || m->tri_face || m->corner_texcoord ||
               m->corner_normal) {
        abort();
    }
    if (m->ntexcoords && (!m->texcoords || m->texcoord_dim < 1 || m->texcoord_dim > 3)) abort();
    for (size_t i = 0; i < m->texcoord_dim * m->ntexcoords; i++)
        if (!isfinite(m->texcoords[i])) abort();
    for (size_t i = 0; i < 3 * m->nnormals; i++)
        if (!isfinite(m->normals[i])) abort();
    const cb_mesh_names *names[4] = {&m->groups, &m->objects, &m->materials, &m->mtllibs};
    for (int k = 0; k < 4; k++)
        for (size_t f = 0; names[k]->count && f < nf; f++)
            if (names[k]->face[f] != CB_NO_INDEX && names[k]->face[f] >= names[k]->count)
                abort();
    for (int kind = 0; kind < 2; kind++) {
        const cb_mesh_prop *p = kind ? m->face_props : m->vert_props;
        size_t np = kind ? m->nface_props : m->nvert_props;
        size_t nrec = kind ? nf : m->nverts;
        for (size_t i = 0; i < np; i++) {
            if (!p[i].data || !cb_prop_type_size(p[i].type)) abort();
            size_t items = nrec;
            if (p[i].list_start) {
                for (size_t r = 0; r < nrec; r++)
                    if (p[i].list_start[r + 1] < p[i].list_start[r]) abort();
                items = p[i].list_start[nrec];
            }
            double sum = 0;
            for (size_t j = 0; j < items; j++) sum += cb_mesh_prop_value(&p[i], j);
            (void)sum;
        }
    }
    cb_mesh c;
    if (cb_mesh_copy(&c, m) != CB_OK) abort();
    if (cb_mesh_face_count(&c) != nf) abort();
    if (m->face_start && memcmp(c.corners, m->corners, m->face_start[nf] * sizeof *c.corners))
        abort();
    cb_mesh_free(&c);
}

static const char *face_name(const cb_mesh_names *n, size_t f)
{
    return n->count && n->face[f] != CB_NO_INDEX ? n->names[n->face[f]] : NULL;
}

/* Written with CB_WRITE_FACES and read back: the same faces, triangles and
 * rules; in OBJ the same attributes and face names, in PLY the same
 * properties. */
static void check_faces_round_trip(const cb_mesh *m, cb_format fmt)
{
    cb_write_options wo = {CB_WRITE_FACES};
    void *buf = NULL;
    size_t len = 0;
    cb_error err;
    if (cb_mesh_write_memory_opt(fmt, m, &wo, &buf, &len, &err) != CB_OK) abort();
    cb_mesh b;
    if (cb_mesh_read_memory(buf, len, fmt, "rt", NULL, &b, &err) != CB_OK) abort();
    size_t nf = cb_mesh_face_count(m);
    if (b.nverts != m->nverts || b.ntris != m->ntris || cb_mesh_face_count(&b) != nf) abort();
    if (memcmp(b.verts, m->verts, 3 * m->nverts * sizeof *m->verts)) abort();
    if (memcmp(b.tris, m->tris, 3 * m->ntris * sizeof *m->tris)) abort();
    for (size_t f = 0; f < nf; f++) {
        const uint32_t *ca, *cb;
        size_t c0a, c0b, n = cb_mesh_face(m, f, &ca, &c0a);
        if (cb_mesh_face(&b, f, &cb, &c0b) != n || memcmp(ca, cb, n * sizeof *ca)) abort();
        if (cb_mesh_face_rule(m, f) != cb_mesh_face_rule(&b, f)) abort();
        if (fmt != CB_FMT_OBJ) continue;
        for (size_t k = 0; k < n; k++) {
            uint32_t ta = m->corner_texcoord ? m->corner_texcoord[c0a + k] : CB_NO_INDEX;
            uint32_t tb = b.corner_texcoord ? b.corner_texcoord[c0b + k] : CB_NO_INDEX;
            uint32_t na = m->corner_normal ? m->corner_normal[c0a + k] : CB_NO_INDEX;
            uint32_t nb = b.corner_normal ? b.corner_normal[c0b + k] : CB_NO_INDEX;
            if (ta != tb || na != nb) abort();
        }
        const cb_mesh_names *la[4] = {&m->groups, &m->objects, &m->materials, &m->mtllibs};
        const cb_mesh_names *lb[4] = {&b.groups, &b.objects, &b.materials, &b.mtllibs};
        for (int k = 0; k < 4; k++) {
            const char *x = face_name(la[k], f), *y = face_name(lb[k], f);
            /* A run without a name after a named one keeps the name in OBJ. */
            if (x && (!y || strcmp(x, y))) abort();
        }
    }
    if (fmt == CB_FMT_OBJ &&
        (b.ntexcoords != m->ntexcoords || b.texcoord_dim != m->texcoord_dim ||
         b.nnormals != m->nnormals ||
         (m->ntexcoords && memcmp(b.texcoords, m->texcoords,
                                  m->texcoord_dim * m->ntexcoords * sizeof *m->texcoords)) ||
         (m->nnormals && memcmp(b.normals, m->normals, 3 * m->nnormals * sizeof *m->normals))))
        abort();
    if (fmt == CB_FMT_PLY) {
        if (b.nvert_props != m->nvert_props || b.nface_props != m->nface_props) abort();
        for (int kind = 0; kind < 2; kind++) {
            const cb_mesh_prop *pa = kind ? m->face_props : m->vert_props;
            const cb_mesh_prop *pb = kind ? b.face_props : b.vert_props;
            size_t nrec = kind ? nf : m->nverts;
            for (size_t i = 0; i < (kind ? m->nface_props : m->nvert_props); i++) {
                if (strcmp(pa[i].name, pb[i].name) || pa[i].type != pb[i].type ||
                    pa[i].count_type != pb[i].count_type)
                    abort();
                size_t items = nrec;
                if (pa[i].list_start) {
                    if (memcmp(pa[i].list_start, pb[i].list_start,
                               (nrec + 1) * sizeof *pa[i].list_start))
                        abort();
                    items = pa[i].list_start[nrec];
                }
                for (size_t j = 0; j < items; j++) {
                    double x = cb_mesh_prop_value(&pa[i], j), y = cb_mesh_prop_value(&pb[i], j);
                    if (x != y && !(isnan(x) && isnan(y))) abort();
                }
            }
        }
    }
    cb_mesh_free(&b);
    free(buf);
}

/* Normals recomputed for the positions: every one finite and of unit length
 * or left as read; the writer's CB_WRITE_NORMALS gives the same file. */
static void check_normals(const cb_mesh *m)
{
    cb_mesh c;
    cb_error err;
    if (cb_mesh_copy(&c, m) != CB_OK) return; /* out of memory: nothing to check */
    if (cb_mesh_recompute_normals(&c, &err) != CB_OK) abort();
    for (size_t i = 0; i < c.nnormals; i++) {
        const double *a = c.normals + 3 * i, *b = m->normals + 3 * i;
        double l = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
        if (!isfinite(l) || (fabs(l - 1) > 1e-12 && memcmp(a, b, 3 * sizeof *a))) abort();
    }
    cb_write_options wn = {CB_WRITE_FACES | CB_WRITE_NORMALS}, wf = {CB_WRITE_FACES};
    void *x = NULL, *y = NULL;
    size_t nx = 0, ny = 0;
    if (cb_mesh_write_memory_opt(CB_FMT_OBJ, m, &wn, &x, &nx, &err) != CB_OK) abort();
    if (cb_mesh_write_memory_opt(CB_FMT_OBJ, &c, &wf, &y, &ny, &err) != CB_OK) abort();
    if (nx != ny || memcmp(x, y, nx)) abort();
    free(x);
    free(y);
    cb_mesh_free(&c);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 1) return 0;
    static const cb_format fmts[] = {CB_FMT_AUTO, CB_FMT_OBJ, CB_FMT_OFF, CB_FMT_PLY,
                                     CB_FMT_STL};
    cb_format fmt = fmts[data[0] % 5];
    size_t n = size - 1;
    uint8_t *copy = malloc(n ? n : 1);
    if (!copy) return 0;
    memcpy(copy, data + 1, n);
    cb_mesh m;
    cb_error err;
    memset(&err, 0, sizeof err);
    cb_read_options ro = {0};
    ro.skip = (data[0] >> 4) & (CB_READ_SKIP_FACES | CB_READ_SKIP_ATTRIBUTES);
    cb_result r = cb_mesh_read_memory(copy, n, fmt, "fuzz", &ro, &m, &err);
    if (r == CB_OK) {
        if ((m.nverts && !m.verts) || (m.ntris && !m.tris)) abort();
        if (m.nonconvex_split > m.polys_split) abort();
        for (size_t i = 0; i < 3 * m.ntris; i++)
            if (m.tris[i] >= m.nverts) abort();
        for (size_t i = 0; i < 3 * m.nverts; i++)
            if (!isfinite(m.verts[i])) abort();
        check_faces(&m);
        check_round_trip(&m, CB_FMT_PLY);
        check_faces_round_trip(&m, CB_FMT_PLY);
        if (data[0] & 0x80) check_round_trip(&m, CB_FMT_OBJ);
        if (data[0] & 0x40) check_faces_round_trip(&m, CB_FMT_OBJ);
        if (data[0] & 0x08) check_normals(&m);
    } else {
        if (m.nverts || m.ntris || m.verts || m.tris || m.face_start || m.texcoords ||
            m.vert_props || m.groups.names)
            abort();
        if (err.code != r || !err.message[0]) abort();
        char msg[1024];
        cb_error_format(&err, msg, sizeof msg);
    }
    cb_mesh_free(&m);
    free(copy);
    return 0;
}
