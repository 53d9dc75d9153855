/* libFuzzer target for the .npy reader (deform bodies and weight files are
 * untrusted). On success the shape must account for every value, all of
 * them finite, and a write/read round trip must give the same values. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cagebind.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    uint8_t *copy = malloc(size ? size : 1);
    if (!copy) return 0;
    memcpy(copy, data, size);
    double *v = NULL;
    size_t shape[3] = {0, 0, 0};
    int ndim = 0;
    cb_dtype dt;
    cb_error err;
    memset(&err, 0, sizeof err);
    cb_result r = cb_npy_read_memory(copy, size, "fuzz.npy", &v, shape, &ndim, &dt, &err);
    free(copy);
    if (r != CB_OK) {
        if (v || err.code != r || !err.message[0]) abort();
        return 0;
    }
    if (ndim < 1 || ndim > 3 || !v) abort();
    size_t n = 1;
    for (int k = 0; k < ndim; k++) n *= shape[k];
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) abort();
    /* Small arrays only: the round trip goes through a file. */
    if (n <= 4096) {
        char path[64];
        snprintf(path, sizeof path, "/tmp/fuzz_npy_%d.npy", (int)getpid());
        if (cb_npy_write(path, CB_DTYPE_F64, v, shape, ndim, &err) != CB_OK) abort();
        double *w = NULL;
        size_t s2[3];
        int nd2;
        cb_dtype dt2;
        if (cb_npy_read(path, &w, s2, &nd2, &dt2, &err) != CB_OK) abort();
        if (nd2 != ndim || memcmp(w, v, n * sizeof *v)) abort();
        free(w);
        unlink(path);
    }
    free(v);
    return 0;
}
