/* libFuzzer target for the 2D cage readers. The first byte picks the format
 * (its value mod 4: AUTO, TEXT, JSON, SVG); the rest is the file, in an
 * exact-size buffer with no NUL terminator. Checks the reader's contract
 * (on success finite coordinates and a count within the limit; on failure
 * a zeroed cage and an error message), then validation and, for a usable
 * cage, mean value coordinates of its centroid summing to one. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "cagebind.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 1) return 0;
    cb_cage2d_format fmt = (cb_cage2d_format)(data[0] % 4);
    void *buf = malloc(size - 1 ? size - 1 : 1);
    if (!buf) return 0;
    memcpy(buf, data + 1, size - 1);
    cb_cage2d c;
    cb_error err;
    cb_result r = cb_cage2d_read_memory(buf, size - 1, fmt, "fuzz", &c, &err);
    free(buf);
    if (r != CB_OK) {
        if (c.xy || c.n || !err.message[0] || err.code != r) abort();
        return 0;
    }
    if (c.n > CB_CAGE2D_MAX_VERTS) abort();
    for (size_t i = 0; i < 2 * c.n; i++)
        if (!isfinite(c.xy[i])) abort();
    cb_cage2d_report rep;
    r = cb_cage2d_check(&c, &rep, &err);
    if (r != CB_OK && r != CB_ERR_CAGE && r != CB_ERR_LIMIT) abort();
    if (r == CB_OK && c.n <= 256) {
        double mean[2] = {0, 0}, w[256], s = 0;
        for (size_t i = 0; i < c.n; i++) mean[0] += c.xy[2 * i] / (double)c.n;
        for (size_t i = 0; i < c.n; i++) mean[1] += c.xy[2 * i + 1] / (double)c.n;
        if (cb_mvc2d(&c, mean, 1, w, &err) != CB_OK) abort();
        for (size_t i = 0; i < c.n; i++) s += w[i];
        /* far from degenerate cages only: huge or tiny coordinates overflow */
        if (rep.area > 1e-6 && rep.area < 1e12 && isfinite(s) && fabs(s - 1) > 1e-6) abort();
    }
    cb_cage2d_free(&c);
    return 0;
}
