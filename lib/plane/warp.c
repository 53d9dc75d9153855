/* Image warping by a cage pair (thesis §3.4): coordinates at the nodes of a
 * grid over the image, nodes moved by the deformed cage, each moved cell
 * (two triangles) rasterized with its pixels sampled bilinearly from the
 * rest cell. The backward mode refines each pixel's source point with
 * Newton steps on the exact map, the triangle's affine map as Jacobian. */
#include "plane/plane.h"

#include "core/internal.h"

#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <string.h>
#include <unistd.h>

void cb_image_free(cb_image *img)
{
    if (!img) return;
    free(img->pixels);
    free(img->icc);
    free(img->icc_name);
    memset(img, 0, sizeof *img);
}

int cb_method2d_from_name(const char *name)
{
    if (strcmp(name, "mvc") == 0) return CB_2D_MVC;
    if (strcmp(name, "green") == 0) return CB_2D_GREEN;
    if (strcmp(name, "harmonic") == 0) return CB_2D_HARMONIC;
    return -1;
}

const char *cb_method2d_name(cb_method2d m)
{
    switch (m) {
    case CB_2D_MVC: return "mvc";
    case CB_2D_GREEN: return "green";
    case CB_2D_HARMONIC: return "harmonic";
    }
    return "?";
}

/* ---- a small parallel for ---------------------------------------------- */

typedef struct task {
    void (*fn)(void *ctx, size_t lo, size_t hi, int worker);
    void *ctx;
    size_t n;
    int nthreads, worker;
} task;

static void *task_main(void *arg)
{
    task *t = arg;
    size_t lo = t->n * (size_t)t->worker / (size_t)t->nthreads;
    size_t hi = t->n * (size_t)(t->worker + 1) / (size_t)t->nthreads;
    if (lo < hi) t->fn(t->ctx, lo, hi, t->worker);
    return NULL;
}

#define MAX_THREADS 16

static int thread_count(void)
{
    long c = sysconf(_SC_NPROCESSORS_ONLN);
    return c < 1 ? 1 : c > MAX_THREADS ? MAX_THREADS : (int)c;
}

static void parallel_for(size_t n, int nthreads, void (*fn)(void *, size_t, size_t, int),
                         void *ctx)
{
    task t[MAX_THREADS];
    pthread_t th[MAX_THREADS];
    int started[MAX_THREADS] = {0};
    for (int i = 0; i < nthreads; i++) {
        t[i] = (task){fn, ctx, n, nthreads, i};
        if (i > 0) started[i] = pthread_create(&th[i], NULL, task_main, &t[i]) == 0;
    }
    task_main(&t[0]);
    for (int i = 1; i < nthreads; i++) {
        if (started[i])
            pthread_join(th[i], NULL);
        else
            task_main(&t[i]); /* no thread: run its share here */
    }
}

/* ---- moving the grid nodes --------------------------------------------- */

#define CHUNK 256

typedef struct map_ctx {
    const cb_cage2d *rest, *def;
    cb_method2d method;
    const double *pts;
    double *out;
    double *scratch[MAX_THREADS]; /* 2 * CHUNK * n per worker */
    cb_result r[MAX_THREADS];
} map_ctx;

static void map_range(void *arg, size_t lo, size_t hi, int worker)
{
    map_ctx *m = arg;
    size_t n = m->rest->n;
    double *a = m->scratch[worker], *b = a + CHUNK * n;
    for (size_t p = lo; p < hi && !m->r[worker]; p += CHUNK) {
        size_t k = hi - p < CHUNK ? hi - p : CHUNK;
        if (m->method == CB_2D_GREEN) {
            m->r[worker] = cb_green2d(m->rest, m->pts + 2 * p, k, a, b, NULL);
            if (!m->r[worker])
                m->r[worker] = cb_green2d_apply(m->rest, m->def, a, b, k, m->out + 2 * p, NULL);
        } else {
            m->r[worker] = cb_mvc2d(m->rest, m->pts + 2 * p, k, a, NULL);
            for (size_t q = 0; q < k; q++) {
                double x = 0, y = 0;
                const double *w = a + q * n;
                for (size_t i = 0; i < n; i++) {
                    x += w[i] * m->def->xy[2 * i];
                    y += w[i] * m->def->xy[2 * i + 1];
                }
                m->out[2 * (p + q)] = x;
                m->out[2 * (p + q) + 1] = y;
            }
        }
    }
}

/* pts -> out (2 * npts each) by MVC or Green, on nthreads threads. */
static cb_result map_points(const cb_cage2d *rest, const cb_cage2d *def, cb_method2d method,
                            const double *pts, size_t npts, double *out, int nthreads,
                            cb_error *err)
{
    map_ctx m = {rest, def, method, pts, out, {0}, {0}};
    cb_result r = CB_OK;
    for (int i = 0; i < nthreads; i++) {
        m.scratch[i] = cbi_alloc_array(2 * CHUNK * rest->n, sizeof(double));
        if (!m.scratch[i]) r = cbi_err(err, CB_ERR_NOMEM, "out of memory");
    }
    if (!r) parallel_for(npts, nthreads, map_range, &m);
    for (int i = 0; i < nthreads; i++) {
        if (!r && m.r[i]) r = cbi_err(err, m.r[i], "computing coordinates at the grid nodes");
        free(m.scratch[i]);
    }
    return r;
}

typedef struct disp_ctx {
    const cb_cage2d *rest, *def;
    double *w; /* n scratch doubles */
} disp_ctx;

/* Outside nodes next to the inside take the MVC extension of the cage's
 * displacement (linear precision across the staircase of the grid, so
 * affine maps stay exact); the others that of their nearest boundary point. */
static void displacement(const void *ctx, const double p[2], size_t edge, double t,
                         int adjacent, double *out)
{
    const disp_ctx *d = ctx;
    size_t n = d->rest->n, k = (edge + 1) % n;
    if (adjacent && d->w && cb_mvc2d(d->rest, p, 1, d->w, NULL) == CB_OK) {
        out[0] = out[1] = 0;
        for (size_t i = 0; i < n; i++)
            for (int q = 0; q < 2; q++)
                out[q] += d->w[i] * (d->def->xy[2 * i + q] - d->rest->xy[2 * i + q]);
        return;
    }
    for (int q = 0; q < 2; q++)
        out[q] = (1 - t) * (d->def->xy[2 * edge + q] - d->rest->xy[2 * edge + q]) +
                 t * (d->def->xy[2 * k + q] - d->rest->xy[2 * k + q]);
}

/* ---- pixels ------------------------------------------------------------- */

/* Inside mask of the cage at pixel centres (even-odd, scanlines). */
static unsigned char *cage_mask(const cb_cage2d *c, size_t w, size_t h)
{
    unsigned char *m = calloc(w * h > 0 ? w * h : 1, 1);
    double *xs = cbi_alloc_array(c->n, sizeof *xs);
    if (!m || !xs) {
        free(m);
        free(xs);
        return NULL;
    }
    for (size_t y = 0; y < h; y++) {
        double py = (double)y + 0.5;
        size_t k = 0;
        for (size_t i = 0, j = c->n - 1; i < c->n; j = i++) {
            const double *a = c->xy + 2 * i, *b = c->xy + 2 * j;
            if ((a[1] > py) != (b[1] > py))
                xs[k++] = a[0] + (py - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
        }
        for (size_t i = 1; i < k; i++) /* insertion sort: few crossings */
            for (size_t j = i; j > 0 && xs[j - 1] > xs[j]; j--) {
                double t = xs[j];
                xs[j] = xs[j - 1];
                xs[j - 1] = t;
            }
        for (size_t i = 0; i + 1 < k; i += 2) {
            double x0 = ceil(xs[i] - 0.5),
                   x1 = ceil(xs[i + 1] - 0.5); /* centres in [xs_i, xs_i+1) */
            if (x0 < 0) x0 = 0;
            if (x1 > (double)w) x1 = (double)w;
            for (double x = x0; x < x1; x++) m[y * w + (size_t)x] = 1;
        }
    }
    free(xs);
    return m;
}

typedef struct raster {
    const cb_image *in;
    cb_image *out;
    const unsigned char *mask;
    const double *P, *Q; /* rest and moved nodes */
    const unsigned char *cell_used;
    size_t nx, ny;
    int in_alpha, out_alpha; /* channel index of alpha, or -1 */
    /* backward mode */
    int backward;
    const cb_cage2d *rest, *def;
    cb_method2d method;
    double *scratch[MAX_THREADS];
} raster;

static void sample(const cb_image *img, double sx, double sy, double *v)
{
    double u = sx - 0.5, t = sy - 0.5;
    double fu = floor(u), ft = floor(t);
    double a = u - fu, b = t - ft;
    long x0 = (long)fu, y0 = (long)ft, x1 = x0 + 1, y1 = y0 + 1;
    long W = (long)img->width, H = (long)img->height;
    x0 = x0 < 0 ? 0 : x0 >= W ? W - 1 : x0;
    x1 = x1 < 0 ? 0 : x1 >= W ? W - 1 : x1;
    y0 = y0 < 0 ? 0 : y0 >= H ? H - 1 : y0;
    y1 = y1 < 0 ? 0 : y1 >= H ? H - 1 : y1;
    size_t c = (size_t)img->channels;
    size_t i00 = ((size_t)y0 * img->width + (size_t)x0) * c,
           i10 = ((size_t)y0 * img->width + (size_t)x1) * c;
    size_t i01 = ((size_t)y1 * img->width + (size_t)x0) * c,
           i11 = ((size_t)y1 * img->width + (size_t)x1) * c;
    double w00 = (1 - a) * (1 - b), w10 = a * (1 - b), w01 = (1 - a) * b, w11 = a * b;
    if (img->depth == 16) {
        const uint16_t *p = img->pixels;
        for (size_t q = 0; q < c; q++)
            v[q] = w00 * p[i00 + q] + w10 * p[i10 + q] + w01 * p[i01 + q] + w11 * p[i11 + q];
    } else {
        const unsigned char *p = img->pixels;
        for (size_t q = 0; q < c; q++)
            v[q] = w00 * p[i00 + q] + w10 * p[i10 + q] + w01 * p[i01 + q] + w11 * p[i11 + q];
    }
}

static void store(const raster *r, size_t x, size_t y, const double *v)
{
    cb_image *o = r->out;
    size_t c = (size_t)o->channels, ci = (size_t)r->in->channels, base = (y * o->width + x) * c;
    double maxv = o->depth == 16 ? 65535 : 255;
    for (size_t q = 0; q < c; q++) {
        double s = q < ci ? v[q] : maxv; /* an added alpha channel: opaque */
        s = s < 0 ? 0 : s > maxv ? maxv : s;
        if (o->depth == 16)
            ((uint16_t *)o->pixels)[base + q] = (uint16_t)(s + 0.5);
        else
            ((unsigned char *)o->pixels)[base + q] = (unsigned char)(s + 0.5);
    }
}

/* The exact map at s (MVC or Green), or the grid's bilinear map (harmonic). */
static void exact_map(const raster *r, const double s[2], double *scratch, double f[2])
{
    if (r->method == CB_2D_HARMONIC) {
        double gx = s[0] / (r->P[2] - r->P[0]), gy = s[1] / (r->P[2 * r->nx + 1] - r->P[1]);
        double fx = floor(gx), fy = floor(gy);
        if (fx < 0) fx = 0;
        if (fy < 0) fy = 0;
        if (fx > (double)r->nx - 2) fx = (double)r->nx - 2;
        if (fy > (double)r->ny - 2) fy = (double)r->ny - 2;
        double a = gx - fx, b = gy - fy;
        size_t i = (size_t)fx, j = (size_t)fy, n00 = j * r->nx + i;
        const double *Q = r->Q;
        for (int q = 0; q < 2; q++)
            f[q] = (1 - a) * (1 - b) * Q[2 * n00 + q] + a * (1 - b) * Q[2 * (n00 + 1) + q] +
                   (1 - a) * b * Q[2 * (n00 + r->nx) + q] +
                   a * b * Q[2 * (n00 + r->nx + 1) + q];
        return;
    }
    size_t n = r->rest->n;
    if (r->method == CB_2D_GREEN) {
        cb_green2d(r->rest, s, 1, scratch, scratch + n, NULL);
        cb_green2d_apply(r->rest, r->def, scratch, scratch + n, 1, f, NULL);
        return;
    }
    cb_mvc2d(r->rest, s, 1, scratch, NULL);
    f[0] = f[1] = 0;
    for (size_t i = 0; i < n; i++) {
        f[0] += scratch[i] * r->def->xy[2 * i];
        f[1] += scratch[i] * r->def->xy[2 * i + 1];
    }
}

/* Draws triangle (a, b, c) of rest nodes pa, pb, pc moved to qa, qb, qc,
 * over output rows [y0, y1). */
static void draw_triangle(const raster *r, const double *pa, const double *pb, const double *pc,
                          const double *qa, const double *qb, const double *qc, size_t y0,
                          size_t y1, double *scratch)
{
    double minx = fmin(qa[0], fmin(qb[0], qc[0])), maxx = fmax(qa[0], fmax(qb[0], qc[0]));
    double miny = fmin(qa[1], fmin(qb[1], qc[1])), maxy = fmax(qa[1], fmax(qb[1], qc[1]));
    double W = (double)r->out->width;
    /* pixel centres x + 0.5 in [minx, maxx] */
    double xs = ceil(minx - 0.5), xe = floor(maxx - 0.5);
    double ys = ceil(miny - 0.5), ye = floor(maxy - 0.5);
    if (xs < 0) xs = 0;
    if (xe > W - 1) xe = W - 1;
    if (ys < (double)y0) ys = (double)y0;
    if (ye > (double)y1 - 1) ye = (double)y1 - 1;
    if (xs > xe || ys > ye) return;
    double det = (qb[0] - qa[0]) * (qc[1] - qa[1]) - (qc[0] - qa[0]) * (qb[1] - qa[1]);
    if (det == 0 || !isfinite(det)) return;
    double inv = 1 / det, eps = 1e-9;
    /* d source / d target: the inverse affine map of the triangle */
    double J[4] = {0};
    if (r->backward) {
        double A[4] = {qb[0] - qa[0], qc[0] - qa[0], qb[1] - qa[1], qc[1] - qa[1]};
        double B[4] = {pb[0] - pa[0], pc[0] - pa[0], pb[1] - pa[1], pc[1] - pa[1]};
        double Ai[4] = {A[3] * inv, -A[1] * inv, -A[2] * inv, A[0] * inv};
        J[0] = B[0] * Ai[0] + B[1] * Ai[2];
        J[1] = B[0] * Ai[1] + B[1] * Ai[3];
        J[2] = B[2] * Ai[0] + B[3] * Ai[2];
        J[3] = B[2] * Ai[1] + B[3] * Ai[3];
    }
    const cb_image *in = r->in;
    double v[5];
    for (double y = ys; y <= ye; y++) {
        double cy = y + 0.5;
        for (double x = xs; x <= xe; x++) {
            double cx = x + 0.5;
            double l1 = ((cx - qa[0]) * (qc[1] - qa[1]) - (qc[0] - qa[0]) * (cy - qa[1])) * inv;
            double l2 = ((qb[0] - qa[0]) * (cy - qa[1]) - (cx - qa[0]) * (qb[1] - qa[1])) * inv;
            double l0 = 1 - l1 - l2;
            if (l0 < -eps || l1 < -eps || l2 < -eps) continue;
            double s[2] = {l0 * pa[0] + l1 * pb[0] + l2 * pc[0],
                           l0 * pa[1] + l1 * pb[1] + l2 * pc[1]};
            if (r->backward) {
                for (int it = 0; it < 4; it++) {
                    double f[2];
                    exact_map(r, s, scratch, f);
                    double ex = f[0] - cx, ey = f[1] - cy;
                    s[0] -= J[0] * ex + J[1] * ey;
                    s[1] -= J[2] * ex + J[3] * ey;
                    if (ex * ex + ey * ey < 1e-8) break;
                }
            }
            if (!(s[0] >= 0 && s[1] >= 0 && s[0] < (double)in->width &&
                  s[1] < (double)in->height))
                continue;
            if (!r->mask[(size_t)s[1] * in->width + (size_t)s[0]]) continue;
            sample(in, s[0], s[1], v);
            store(r, (size_t)x, (size_t)y, v);
        }
    }
}

static void raster_rows(void *arg, size_t lo, size_t hi, int worker)
{
    const raster *r = arg;
    size_t nx = r->nx;
    for (size_t j = 0; j + 1 < r->ny; j++)
        for (size_t i = 0; i + 1 < nx; i++) {
            if (!r->cell_used[j * (nx - 1) + i]) continue;
            size_t a = j * nx + i, b = a + 1, c = a + nx + 1, d = a + nx;
            const double *P = r->P, *Q = r->Q;
            draw_triangle(r, P + 2 * a, P + 2 * b, P + 2 * c, Q + 2 * a, Q + 2 * b, Q + 2 * c,
                          lo, hi, r->scratch[worker]);
            draw_triangle(r, P + 2 * a, P + 2 * c, P + 2 * d, Q + 2 * a, Q + 2 * c, Q + 2 * d,
                          lo, hi, r->scratch[worker]);
        }
}

/* ---- measures ---------------------------------------------------------- */

static double corner_dev(const double *p, const double *a, const double *b)
{
    double ux = a[0] - p[0], uy = a[1] - p[1], vx = b[0] - p[0], vy = b[1] - p[1];
    double ang = atan2(fabs(ux * vy - uy * vx), ux * vx + uy * vy);
    return fabs(ang * 180 / M_PI - 90);
}

static double quad_area(const double *a, const double *b, const double *c, const double *d)
{
    return 0.5 * ((a[0] * b[1] - b[0] * a[1]) + (b[0] * c[1] - c[0] * b[1]) +
                  (c[0] * d[1] - d[0] * c[1]) + (d[0] * a[1] - a[0] * d[1]));
}

void cb_grid2d_measure(const double *rest, const double *moved, size_t nx, size_t ny,
                       const unsigned char *mask, cb_grid2d_measures *m)
{
    memset(m, 0, sizeof *m);
    double sum_r = 0, sum_a = 0;
    m->area_ratio_min = INFINITY;
    m->area_ratio_max = -INFINITY;
    for (size_t j = 0; j + 1 < ny; j++)
        for (size_t i = 0; i + 1 < nx; i++) {
            size_t a = j * nx + i, b = a + 1, c = a + nx + 1, d = a + nx;
            if (mask && !(mask[a] && mask[b] && mask[c] && mask[d])) continue;
            const double *A = moved + 2 * a, *B = moved + 2 * b, *C = moved + 2 * c,
                         *D = moved + 2 * d;
            double ar = quad_area(rest + 2 * a, rest + 2 * b, rest + 2 * c, rest + 2 * d);
            if (ar == 0) continue;
            double ratio = quad_area(A, B, C, D) / ar;
            double dev[4] = {corner_dev(A, B, D), corner_dev(B, C, A), corner_dev(C, D, B),
                             corner_dev(D, A, C)};
            for (int k = 0; k < 4; k++) {
                sum_a += dev[k];
                if (dev[k] > m->angle_dev_max) m->angle_dev_max = dev[k];
            }
            sum_r += ratio;
            m->area_ratio_min = fmin(m->area_ratio_min, ratio);
            m->area_ratio_max = fmax(m->area_ratio_max, ratio);
            m->cells++;
        }
    if (m->cells) {
        m->area_ratio_mean = sum_r / (double)m->cells;
        m->angle_dev_mean = sum_a / (4.0 * (double)m->cells);
    } else {
        m->area_ratio_min = m->area_ratio_max = NAN;
        m->area_ratio_mean = m->angle_dev_mean = NAN;
    }
}

/* ---- the warp ----------------------------------------------------------- */

cb_result cb_warp_image(const cb_image *in, const cb_cage2d *rest, const cb_cage2d *def,
                        const cb_warp_options *opt, cb_image *out, cb_warp_stats *stats,
                        cb_error *err)
{
    cb_warp_options o = opt ? *opt : (cb_warp_options){0};
    memset(out, 0, sizeof *out);
    if (stats) memset(stats, 0, sizeof *stats);
    if (rest->n != def->n)
        return cbi_err(err, CB_ERR_MISMATCH,
                       "the deformed cage has %zu vertices, the rest cage %zu", def->n,
                       rest->n);
    if (rest->n < 3) return cbi_err(err, CB_ERR_INVALID, "a 2D cage needs at least 3 vertices");
    if (in->channels < 1 || in->channels > 4 || (in->depth != 8 && in->depth != 16) ||
        !in->width || !in->height || !in->pixels)
        return cbi_err(err, CB_ERR_INVALID, "unsupported image: %d channels, %d bit",
                       in->channels, in->depth);
    if ((int)o.method < 0 || o.method > CB_2D_HARMONIC)
        return cbi_err(err, CB_ERR_INVALID, "unknown 2D method %d", (int)o.method);
    double g = o.grid > 0 ? o.grid : 4;
    if (!(g >= 1 && g <= 4096))
        return cbi_err(err, CB_ERR_INVALID, "grid cell of %g pixels: must be in [1, 4096]", g);
    for (size_t i = 0; i < 2 * def->n; i++)
        if (!isfinite(def->xy[i]))
            return cbi_err(err, CB_ERR_NONFINITE, "deformed cage vertex %zu is not finite",
                           i / 2);

    size_t W = in->width, H = in->height;
    size_t nx = (size_t)ceil((double)W / g) + 1, ny = (size_t)ceil((double)H / g) + 1;
    size_t nn = nx * ny;
    int nthreads = thread_count();
    cb_result r = CB_OK;
    double *P = cbi_alloc_array(2 * nn, sizeof *P), *Q = cbi_alloc_array(2 * nn, sizeof *Q);
    unsigned char *mask = cage_mask(rest, W, H), *node_in = malloc(nn);
    unsigned char *cell_used = calloc((nx - 1) * (ny - 1), 1);
    raster ras = {0};
    if (!P || !Q || !mask || !node_in || !cell_used) {
        r = cbi_err(err, CB_ERR_NOMEM, "out of memory (warp grid of %zu x %zu nodes)", nx, ny);
        goto done;
    }
    for (size_t j = 0; j < ny; j++)
        for (size_t i = 0; i < nx; i++) {
            P[2 * (j * nx + i)] = (double)i * g;
            P[2 * (j * nx + i) + 1] = (double)j * g;
        }
    for (size_t y = 0; y < H; y++) {
        size_t j = (size_t)((double)y / g);
        for (size_t x = 0; x < W; x++)
            if (mask[y * W + x]) cell_used[j * (nx - 1) + (size_t)((double)x / g)] = 1;
    }
    double t0 = cbi_now();
    if (o.method == CB_2D_HARMONIC) {
        disp_ctx dc = {rest, def, cbi_alloc_array(rest->n, sizeof(double))};
        if (!dc.w) {
            r = cbi_err(err, CB_ERR_NOMEM, "out of memory");
            goto done;
        }
        double lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
        for (size_t i = 0; i < rest->n; i++)
            for (int k = 0; k < 2; k++) {
                lo[k] = fmin(lo[k], rest->xy[2 * i + k]);
                hi[k] = fmax(hi[k], rest->xy[2 * i + k]);
            }
        double tol = (o.harmonic_tol > 0 ? o.harmonic_tol : 1e-6) *
                     hypot(hi[0] - lo[0], hi[1] - lo[1]);
        cb_grid2d grid = {nx, ny, 0, 0, g};
        /* Displacement form: the undeformed cage moves nothing, exactly. */
        r = cbi_harmonic2d_solve(rest, &grid, 2, displacement, &dc, tol, Q, err);
        free(dc.w);
        for (size_t i = 0; !r && i < 2 * nn; i++) Q[i] += P[i];
    } else {
        /* Only the corners of cells that draw something: node_in marks
         * them for now, the rest stay where they are. */
        size_t m = 0;
        memset(node_in, 0, nn);
        for (size_t j = 0; j + 1 < ny; j++)
            for (size_t i = 0; i + 1 < nx; i++)
                if (cell_used[j * (nx - 1) + i]) {
                    size_t a = j * nx + i;
                    node_in[a] = node_in[a + 1] = node_in[a + nx] = node_in[a + nx + 1] = 1;
                }
        for (size_t i = 0; i < nn; i++)
            if (node_in[i]) {
                Q[2 * m] = P[2 * i];
                Q[2 * m + 1] = P[2 * i + 1];
                m++;
            }
        double *moved = cbi_alloc_array(2 * (m ? m : 1), sizeof *moved);
        if (!moved) {
            r = cbi_err(err, CB_ERR_NOMEM, "out of memory (warp grid)");
            goto done;
        }
        if (o.map)
            r = o.map(o.map_user, o.method, rest, def, Q, m, moved, err);
        else
            r = map_points(rest, def, o.method, Q, m, moved, nthreads, err);
        for (size_t i = 0, k = 0; i < nn; i++) {
            const double *src = node_in[i] ? moved + 2 * k++ : P + 2 * i;
            Q[2 * i] = src[0];
            Q[2 * i + 1] = src[1];
        }
        free(moved);
    }
    if (r) goto done;
    double t1 = cbi_now();
    for (size_t i = 0; i < nn; i++)
        node_in[i] = (unsigned char)cbi_cage2d_inside(rest, P + 2 * i);

    int in_alpha = in->channels == 2 || in->channels == 4;
    out->width = W;
    out->height = H;
    out->depth = in->depth;
    out->channels = o.keep_outside || in_alpha ? in->channels : in->channels + 1;
    size_t bytes_px = (size_t)out->channels * (size_t)(in->depth / 8);
    out->pixels = o.keep_outside ? cbi_alloc_array(W * H, bytes_px)
                                 : cbi_calloc_array(W * H, bytes_px);
    if (!out->pixels) {
        r = cbi_err(err, CB_ERR_NOMEM, "out of memory (output image)");
        goto done;
    }
    if (o.keep_outside) memcpy(out->pixels, in->pixels, W * H * bytes_px);
    if (in->icc) {
        out->icc = malloc(in->icc_size);
        out->icc_name = in->icc_name ? strdup(in->icc_name) : NULL;
        if (!out->icc || (in->icc_name && !out->icc_name)) {
            r = cbi_err(err, CB_ERR_NOMEM, "out of memory");
            goto done;
        }
        memcpy(out->icc, in->icc, in->icc_size);
        out->icc_size = in->icc_size;
    }
    ras = (raster){in,
                   out,
                   mask,
                   P,
                   Q,
                   cell_used,
                   nx,
                   ny,
                   in_alpha ? in->channels - 1 : -1,
                   out->channels == 2 || out->channels == 4 ? out->channels - 1 : -1,
                   o.backward,
                   rest,
                   def,
                   o.method,
                   {0}};
    for (int i = 0; i < nthreads; i++) {
        ras.scratch[i] = cbi_alloc_array(2 * rest->n, sizeof(double));
        if (!ras.scratch[i]) {
            r = cbi_err(err, CB_ERR_NOMEM, "out of memory");
            goto done;
        }
    }
    parallel_for(H, nthreads, raster_rows, &ras);
    double t2 = cbi_now();
    if (stats) {
        stats->grid = (cb_grid2d){nx, ny, 0, 0, g};
        stats->coords_s = t1 - t0;
        stats->raster_s = t2 - t1;
        cb_grid2d_measure(P, Q, nx, ny, node_in, &stats->measures);
    }
done:
    for (int i = 0; i < MAX_THREADS; i++) free(ras.scratch[i]);
    free(P);
    free(Q);
    free(mask);
    free(node_in);
    free(cell_used);
    if (r) cb_image_free(out);
    return r;
}
