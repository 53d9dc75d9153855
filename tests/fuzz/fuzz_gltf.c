/* libFuzzer target for the glTF reader and writer. The first byte picks the
 * container (bit 0: GLB, else .gltf JSON), the read options' skip bits
 * (bits 4 and 5) and the output container (bit 1); the rest is the file,
 * in an exact-size buffer. On success every index is in range and every
 * coordinate finite, and the mesh written back (its source patched, with
 * normals recomputed, and as a new file) reads back with the same positions
 * and triangles; on failure the mesh is zeroed and the error carries the
 * code and a message. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "cagebind.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void check_written(const cb_mesh *m, cb_format fmt, unsigned flags)
{
    cb_write_options wo = {flags};
    void *buf = NULL;
    size_t len = 0;
    cb_error err;
    cb_result r = cb_mesh_write_memory_opt(fmt, m, &wo, &buf, &len, &err);
    if (r == CB_ERR_NOMEM || r == CB_ERR_LIMIT) return;
    if (r != CB_OK) abort();
    cb_mesh back;
    if (cb_mesh_read_memory(buf, len, fmt, "rt", NULL, &back, &err) != CB_OK) abort();
    if (back.nverts != m->nverts || back.ntris != m->ntris) abort();
    if (memcmp(back.verts, m->verts, 3 * m->nverts * sizeof *m->verts)) abort();
    if (memcmp(back.tris, m->tris, 3 * m->ntris * sizeof *m->tris)) abort();
    cb_mesh_free(&back);
    free(buf);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 1) return 0;
    cb_format fmt = data[0] & 1 ? CB_FMT_GLB : CB_FMT_GLTF;
    cb_format out = data[0] & 2 ? CB_FMT_GLB : CB_FMT_GLTF;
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
        if (!m.nverts || !m.ntris || !m.verts || !m.tris) abort();
        for (size_t i = 0; i < 3 * m.ntris; i++)
            if (m.tris[i] >= m.nverts) abort();
        for (size_t i = 0; i < 3 * m.nverts; i++)
            if (!isfinite(m.verts[i])) abort();
        if (!(ro.skip & CB_READ_SKIP_ATTRIBUTES) && (!m.source || m.source_size != n)) abort();
        check_written(&m, out, CB_WRITE_FACES | CB_WRITE_NORMALS);
        check_written(&m, out, 0);
        /* Moved: the positions written are those given. */
        for (size_t i = 0; i < 3 * m.nverts; i++) m.verts[i] = -m.verts[i];
        check_written(&m, fmt, CB_WRITE_FACES);
    } else {
        if (m.nverts || m.ntris || m.verts || m.tris || m.source) abort();
        if (err.code != r || !err.message[0]) abort();
        char msg[1024];
        cb_error_format(&err, msg, sizeof msg);
    }
    cb_mesh_free(&m);
    free(copy);
    return 0;
}
