/* Polygon triangulation for the mesh readers.
 *
 * A polygon is projected into the plane of its Newell normal (Newell 1972,
 * see Sutherland, Sproull & Schumacker, "A Characterization of Ten
 * Hidden-Surface Algorithms", 1974), which is the best-fit plane orientation
 * for non-planar faces and points along the polygon's winding. In that plane
 * the polygon runs counter-clockwise, so a convex polygon has only left turns
 * and turns once in total; it becomes a fan from its first corner, which is
 * what most tools do and keeps quads predictable. Anything else is
 * ear-clipped (Meisters, "Polygons have ears", 1975): an ear is a convex
 * corner whose triangle contains no reflex corner of the remaining polygon.
 * Both keep the polygon's orientation. Self-intersecting input may run out of
 * ears; the remainder is then fanned, so the result always has n - 2
 * triangles and the work stays O(n^2). */
#include "io/mesh_io_internal.h"

#include <math.h>
#include <stdlib.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

void cbio_tri_scratch_free(cbio_tri_scratch *s)
{
    free(s->uv);
    free(s->next);
    free(s->prev);
    free(s->reflex);
    s->uv = NULL;
    s->next = s->prev = NULL;
    s->reflex = NULL;
    s->cap = 0;
}

static int scratch_room(cbio_tri_scratch *s, size_t n)
{
    if (n <= s->cap) return 0;
    cbio_tri_scratch_free(s);
    s->uv = cbi_alloc_array(n, 2 * sizeof *s->uv);
    s->next = cbi_alloc_array(n, sizeof *s->next);
    s->prev = cbi_alloc_array(n, sizeof *s->prev);
    s->reflex = cbi_alloc_array(n, 1);
    if (!s->uv || !s->next || !s->prev || !s->reflex) {
        cbio_tri_scratch_free(s);
        return -1;
    }
    s->cap = n;
    return 0;
}

static double cross2(const double *a, const double *b, const double *c)
{
    return (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]);
}

/* p strictly inside or on the boundary of counter-clockwise triangle abc. */
static int in_triangle(const double *a, const double *b, const double *c, const double *p)
{
    double d1 = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    double d2 = (c[0] - b[0]) * (p[1] - b[1]) - (c[1] - b[1]) * (p[0] - b[0]);
    double d3 = (a[0] - c[0]) * (p[1] - c[1]) - (a[1] - c[1]) * (p[0] - c[0]);
    return d1 >= 0 && d2 >= 0 && d3 >= 0;
}

static int same_point(const double *a, const double *b)
{
    return a[0] == b[0] && a[1] == b[1];
}

static void fan(const uint32_t *idx, size_t n, uint32_t *out)
{
    for (size_t k = 1; k + 1 < n; k++) {
        *out++ = idx[0];
        *out++ = idx[k];
        *out++ = idx[k + 1];
    }
}

static double dist2(const double *verts, uint32_t a, uint32_t b)
{
    const double *p = verts + 3 * (size_t)a, *q = verts + 3 * (size_t)b;
    double dx = p[0] - q[0], dy = p[1] - q[1], dz = p[2] - q[2];
    return dx * dx + dy * dy + dz * dz;
}

/* The convex quad's split: along 0-2 -> (0 1 2)(0 2 3), along 1-3 ->
 * (1 2 3)(1 3 0), both in the quad's orientation. */
static void quad_split(const double *verts, const uint32_t *idx, uint32_t *out)
{
    double d02 = dist2(verts, idx[0], idx[2]), d13 = dist2(verts, idx[1], idx[3]);
    uint32_t m02 = idx[0] < idx[2] ? idx[0] : idx[2], m13 = idx[1] < idx[3] ? idx[1] : idx[3];
    int along02 = d02 < d13 || (d02 == d13 && m02 <= m13);
    int s = along02 ? 0 : 1;
    const uint32_t t[6] = {idx[s], idx[s + 1],       idx[(s + 2) % 4],
                           idx[s], idx[(s + 2) % 4], idx[(s + 3) % 4]};
    for (int k = 0; k < 6; k++) out[k] = t[k];
}

static int is_ear(const cbio_tri_scratch *s, size_t i)
{
    size_t a = s->prev[i], c = s->next[i];
    const double *pa = s->uv + 2 * a, *pb = s->uv + 2 * i, *pc = s->uv + 2 * c;
    if (s->reflex[i]) return 0;
    for (size_t j = s->next[c]; j != a; j = s->next[j]) {
        if (!s->reflex[j]) continue;
        const double *pj = s->uv + 2 * j;
        /* A corner repeated at an ear's vertex (a polygon touching itself)
         * does not block the ear. */
        if (same_point(pj, pa) || same_point(pj, pb) || same_point(pj, pc)) continue;
        if (in_triangle(pa, pb, pc, pj)) return 0;
    }
    return 1;
}

int cbio_triangulate(const double *verts, const uint32_t *idx, size_t n, int fan_quads,
                     uint32_t *out, cbio_tri_scratch *s)
{
    const double *p0 = verts + 3 * (size_t)idx[0];
    double nx = 0, ny = 0, nz = 0;
    for (size_t i = 0; i < n; i++) {
        const double *a = verts + 3 * (size_t)idx[i];
        const double *b = verts + 3 * (size_t)idx[(i + 1) % n];
        /* Relative to p0: the normal of a far-from-origin face stays exact. */
        double ay = a[1] - p0[1], az = a[2] - p0[2], ax = a[0] - p0[0];
        double by = b[1] - p0[1], bz = b[2] - p0[2], bx = b[0] - p0[0];
        nx += (ay - by) * (az + bz);
        ny += (az - bz) * (ax + bx);
        nz += (ax - bx) * (ay + by);
    }
    double len = sqrt(nx * nx + ny * ny + nz * nz);
    if (!(len > 0) || !isfinite(len)) {
        /* No plane (collinear or cancelling corners): nothing to keep. */
        fan(idx, n, out);
        return CB_TRI_FAN;
    }
    nx /= len, ny /= len, nz /= len;
    /* u: perpendicular to n and to the axis n is least aligned with. */
    double ex = 0, ey = 0, ez = 0;
    if (fabs(nx) <= fabs(ny) && fabs(nx) <= fabs(nz))
        ex = 1;
    else if (fabs(ny) <= fabs(nz))
        ey = 1;
    else
        ez = 1;
    double ux = ny * ez - nz * ey, uy = nz * ex - nx * ez, uz = nx * ey - ny * ex;
    double ul = sqrt(ux * ux + uy * uy + uz * uz);
    ux /= ul, uy /= ul, uz /= ul;
    double vx = ny * uz - nz * uy, vy = nz * ux - nx * uz, vz = nx * uy - ny * ux;
    if (scratch_room(s, n)) return -1;
    for (size_t i = 0; i < n; i++) {
        const double *a = verts + 3 * (size_t)idx[i];
        double dx = a[0] - p0[0], dy = a[1] - p0[1], dz = a[2] - p0[2];
        s->uv[2 * i] = dx * ux + dy * uy + dz * uz;
        s->uv[2 * i + 1] = dx * vx + dy * vy + dz * vz;
    }
    int convex = 1;
    double turning = 0;
    for (size_t i = 0; i < n; i++) {
        const double *a = s->uv + 2 * ((i + n - 1) % n);
        const double *b = s->uv + 2 * i;
        const double *c = s->uv + 2 * ((i + 1) % n);
        double cr = cross2(a, b, c);
        if (cr < 0) {
            convex = 0;
            break;
        }
        double dot = (b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1]);
        turning += atan2(cr, dot);
    }
    /* All left turns but winding twice (a pentagram) is not convex. */
    if (convex && fabs(turning - 2 * M_PI) > 1e-6) convex = 0;
    if (convex && n == 4 && !fan_quads) {
        quad_split(verts, idx, out);
        return CB_TRI_DIAGONAL;
    }
    if (convex) {
        fan(idx, n, out);
        return CB_TRI_FAN;
    }

    for (size_t i = 0; i < n; i++) {
        s->next[i] = (i + 1) % n;
        s->prev[i] = (i + n - 1) % n;
    }
    for (size_t i = 0; i < n; i++)
        s->reflex[i] = cross2(s->uv + 2 * s->prev[i], s->uv + 2 * i, s->uv + 2 * s->next[i]) <=
                       0;
    size_t left = n, i = 0, stall = 0;
    while (left > 3) {
        if (stall > left) {
            /* A full turn without an ear: the rest is self-intersecting or
             * degenerate, and no choice is right. Fan it from here, which
             * keeps the work quadratic on hostile input. */
            for (size_t j = s->next[i]; s->next[j] != i; j = s->next[j]) {
                *out++ = idx[i];
                *out++ = idx[j];
                *out++ = idx[s->next[j]];
            }
            return CB_TRI_EAR;
        }
        if (is_ear(s, i)) {
            size_t a = s->prev[i], c = s->next[i];
            *out++ = idx[a];
            *out++ = idx[i];
            *out++ = idx[c];
            s->next[a] = c;
            s->prev[c] = a;
            left--;
            s->reflex[a] = cross2(s->uv + 2 * s->prev[a], s->uv + 2 * a, s->uv + 2 * c) <= 0;
            s->reflex[c] = cross2(s->uv + 2 * a, s->uv + 2 * c, s->uv + 2 * s->next[c]) <= 0;
            i = a;
            stall = 0;
        } else {
            i = s->next[i];
            stall++;
        }
    }
    *out++ = idx[s->prev[i]];
    *out++ = idx[i];
    *out++ = idx[s->next[i]];
    return CB_TRI_EAR;
}
