/* 2D cages: validation with exact predicates, orientation, copies. */
#include "plane/plane.h"

#include "core/internal.h"
#include "geom/predicates.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

double cbi_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void cb_cage2d_free(cb_cage2d *c)
{
    if (!c) return;
    free(c->xy);
    c->xy = NULL;
    c->n = 0;
}

cb_result cb_cage2d_copy(const cb_cage2d *src, cb_cage2d *dst, cb_error *err)
{
    memset(dst, 0, sizeof *dst);
    dst->xy = cbi_alloc_array(2 * src->n, sizeof *dst->xy);
    if (!dst->xy) return cbi_err(err, CB_ERR_NOMEM, "out of memory copying a 2D cage");
    if (src->n) memcpy(dst->xy, src->xy, 2 * src->n * sizeof *dst->xy);
    dst->n = src->n;
    return CB_OK;
}

void cb_cage2d_flip_y(cb_cage2d *c, double height)
{
    for (size_t i = 0; i < c->n; i++) c->xy[2 * i + 1] = height - c->xy[2 * i + 1];
}

void cb_cage2d_reverse(cb_cage2d *c)
{
    for (size_t i = 0, k = c->n ? c->n - 1 : 0; i < k; i++, k--) {
        double t0 = c->xy[2 * i], t1 = c->xy[2 * i + 1];
        c->xy[2 * i] = c->xy[2 * k];
        c->xy[2 * i + 1] = c->xy[2 * k + 1];
        c->xy[2 * k] = t0;
        c->xy[2 * k + 1] = t1;
    }
}

static const double *V(const cb_cage2d *c, size_t i)
{
    return c->xy + 2 * (i % c->n);
}

/* p on the closed segment ab, given that a, b, p are collinear. */
static int on_segment(const double a[2], const double b[2], const double p[2])
{
    return fmin(a[0], b[0]) <= p[0] && p[0] <= fmax(a[0], b[0]) && fmin(a[1], b[1]) <= p[1] &&
           p[1] <= fmax(a[1], b[1]);
}

/* Closed segments ab and cd share a point (exact). */
static int segments_touch(const double a[2], const double b[2], const double c[2],
                          const double d[2])
{
    if (fmax(a[0], b[0]) < fmin(c[0], d[0]) || fmax(c[0], d[0]) < fmin(a[0], b[0]) ||
        fmax(a[1], b[1]) < fmin(c[1], d[1]) || fmax(c[1], d[1]) < fmin(a[1], b[1]))
        return 0;
    int o1 = cbi_orient2d(a, b, c), o2 = cbi_orient2d(a, b, d);
    int o3 = cbi_orient2d(c, d, a), o4 = cbi_orient2d(c, d, b);
    if (o1 * o2 < 0 && o3 * o4 < 0) return 1;
    return (o1 == 0 && on_segment(a, b, c)) || (o2 == 0 && on_segment(a, b, d)) ||
           (o3 == 0 && on_segment(c, d, a)) || (o4 == 0 && on_segment(c, d, b));
}

cb_result cb_cage2d_check(cb_cage2d *c, cb_cage2d_report *rep, cb_error *err)
{
    memset(rep, 0, sizeof *rep);
    rep->nverts = c->n;
    if (c->n < 3) {
        snprintf(rep->reason, sizeof rep->reason,
                 "a polygon needs at least 3 vertices, got %zu", c->n);
        return cbi_err(err, CB_ERR_CAGE, "2D cage refused: %s", rep->reason);
    }
    if (c->n > CB_CAGE2D_MAX_VERTS)
        return cbi_err(err, CB_ERR_LIMIT, "2D cage has %zu vertices, more than %d", c->n,
                       CB_CAGE2D_MAX_VERTS);
    size_t n = c->n, first_deg = n, first_a = n, first_b = n;
    for (size_t i = 0; i < n; i++) {
        const double *a = V(c, i), *b = V(c, i + 1), *d = V(c, i + 2);
        int zero = a[0] == b[0] && a[1] == b[1];
        /* Turning back: b -> d runs along a -> b the other way. */
        int back = !zero && cbi_orient2d(a, b, d) == 0 &&
                   (a[0] - b[0]) * (d[0] - b[0]) + (a[1] - b[1]) * (d[1] - b[1]) > 0;
        if (zero || back) {
            if (!rep->degenerate_edges) first_deg = i;
            rep->degenerate_edges++;
        }
    }
    for (size_t i = 0; i < n; i++)
        for (size_t j = i + 2; j < n; j++) {
            if (i == 0 && j == n - 1) continue; /* adjacent through vertex 0 */
            if (segments_touch(V(c, i), V(c, i + 1), V(c, j), V(c, j + 1))) {
                if (!rep->self_intersections) first_a = i, first_b = j;
                rep->self_intersections++;
            }
        }
    double area = 0;
    for (size_t i = 0; i < n; i++) {
        const double *a = V(c, i), *b = V(c, i + 1);
        area += a[0] * b[1] - a[1] * b[0];
    }
    area *= 0.5;
    if (rep->degenerate_edges)
        snprintf(rep->reason, sizeof rep->reason,
                 "%zu degenerate edges (first: edge %zu, vertices %zu-%zu, has zero length or "
                 "turns back)",
                 rep->degenerate_edges, first_deg, first_deg, (first_deg + 1) % n);
    else if (rep->self_intersections)
        snprintf(rep->reason, sizeof rep->reason,
                 "not simple: %zu pairs of edges intersect (first: edges %zu and %zu)",
                 rep->self_intersections, first_a, first_b);
    else if (!(area != 0) || !isfinite(area))
        snprintf(rep->reason, sizeof rep->reason, "zero or non-finite area");
    if (rep->reason[0]) {
        rep->area = area;
        return cbi_err(err, CB_ERR_CAGE, "2D cage refused: %s", rep->reason);
    }
    if (area < 0) {
        cb_cage2d_reverse(c);
        area = -area;
        rep->flipped = 1;
    }
    rep->area = area;
    rep->ok = 1;
    return CB_OK;
}

double cbi_cage2d_nearest(const cb_cage2d *c, const double p[2], size_t *edge, double *t)
{
    double best = INFINITY;
    for (size_t j = 0; j < c->n; j++) {
        const double *a = V(c, j), *b = V(c, j + 1);
        double ex = b[0] - a[0], ey = b[1] - a[1], L2 = ex * ex + ey * ey;
        double s = L2 > 0 ? ((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / L2 : 0;
        s = s < 0 ? 0 : s > 1 ? 1 : s;
        double dx = a[0] + s * ex - p[0], dy = a[1] + s * ey - p[1], d2 = dx * dx + dy * dy;
        if (d2 < best) {
            best = d2;
            *edge = j;
            *t = s;
        }
    }
    return sqrt(best);
}

int cbi_cage2d_inside(const cb_cage2d *c, const double p[2])
{
    int in = 0;
    for (size_t i = 0, j = c->n - 1; i < c->n; j = i++) {
        const double *a = c->xy + 2 * i, *b = c->xy + 2 * j;
        if ((a[1] > p[1]) != (b[1] > p[1]) &&
            p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0])
            in = !in;
    }
    return in;
}
