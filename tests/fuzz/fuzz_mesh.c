/* libFuzzer target for the mesh readers. The first byte picks the format
 * (AUTO, OBJ, OFF, PLY, STL); the rest is the file, passed in an exact-size
 * buffer with no NUL terminator. Checks the reader's contract: on success
 * every index is in range and every coordinate finite, and the mesh survives
 * a write/read round trip unchanged; on failure the mesh is zeroed and the
 * error carries the code and a message. */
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
    cb_result r = cb_mesh_read_memory(copy, n, fmt, "fuzz", NULL, &m, &err);
    if (r == CB_OK) {
        if ((m.nverts && !m.verts) || (m.ntris && !m.tris)) abort();
        if (m.nonconvex_split > m.polys_split) abort();
        for (size_t i = 0; i < 3 * m.ntris; i++)
            if (m.tris[i] >= m.nverts) abort();
        for (size_t i = 0; i < 3 * m.nverts; i++)
            if (!isfinite(m.verts[i])) abort();
        check_round_trip(&m, CB_FMT_PLY);
        if (data[0] & 0x80) check_round_trip(&m, CB_FMT_OBJ);
    } else {
        if (m.nverts || m.ntris || m.verts || m.tris) abort();
        if (err.code != r || !err.message[0]) abort();
        char msg[1024];
        cb_error_format(&err, msg, sizeof msg);
    }
    cb_mesh_free(&m);
    free(copy);
    return 0;
}
