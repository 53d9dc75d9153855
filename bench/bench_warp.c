/* The 2D warp's targets (thesis §3.4): identity (every pixel within one
 * level inside the cage), Green under a similarity (PSNR against a direct
 * resampling), the bent chessboard's angle deviation per method, and the
 * speed of a large RGBA image with a 64-vertex cage (coordinates on the
 * grid and rasterization; no file I/O). CB_BENCH_WARP_SIZE sets the large
 * image's side (default 4096). */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cagebind.h"

static cb_image chess(size_t n, int channels)
{
    cb_image img = {n, n, channels, 8, malloc(n * n * (size_t)channels), NULL, 0, NULL};
    unsigned char *p = img.pixels;
    for (size_t y = 0; y < n; y++)
        for (size_t x = 0; x < n; x++)
            for (int c = 0; c < channels; c++) {
                int dark = ((x * 8 / n) + (y * 8 / n)) % 2;
                double v = (dark ? 40 : 220) + 25 * sin(0.02 * (double)(x + y) + c);
                p[(y * n + x) * (size_t)channels + (size_t)c] = c == 3 ? 255 : (unsigned char)v;
            }
    return img;
}

/* k vertices on each side of the square [a, b]^2, counter-clockwise. */
static cb_cage2d square_cage(double a, double b, size_t k)
{
    cb_cage2d c = {4 * k, malloc(8 * k * sizeof(double))};
    for (size_t i = 0; i < k; i++) {
        double t = a + (b - a) * (double)i / (double)k;
        double *v = c.xy;
        v[2 * i] = t, v[2 * i + 1] = a;
        v[2 * (k + i)] = b, v[2 * (k + i) + 1] = t;
        v[2 * (2 * k + i)] = a + b - t, v[2 * (2 * k + i) + 1] = b;
        v[2 * (3 * k + i)] = a, v[2 * (3 * k + i) + 1] = a + b - t;
    }
    cb_cage2d_report rep;
    cb_cage2d_check(&c, &rep, NULL);
    return c;
}

static double bilinear(const cb_image *img, double sx, double sy, int c)
{
    double u = sx - 0.5, v = sy - 0.5, fu = floor(u), fv = floor(v), a = u - fu, b = v - fv;
    long x0 = (long)fu, y0 = (long)fv, W = (long)img->width, H = (long)img->height;
    const unsigned char *p = img->pixels;
    double s = 0;
    for (int dy = 0; dy < 2; dy++)
        for (int dx = 0; dx < 2; dx++) {
            long x = x0 + dx, y = y0 + dy;
            x = x < 0 ? 0 : x >= W ? W - 1 : x;
            y = y < 0 ? 0 : y >= H ? H - 1 : y;
            s += (dx ? a : 1 - a) * (dy ? b : 1 - b) *
                 p[((size_t)y * img->width + (size_t)x) * (size_t)img->channels + (size_t)c];
        }
    return s;
}

int main(void)
{
    static const char *names[3] = {"mvc", "green", "harmonic"};
    size_t n = 512;
    cb_image img = chess(n, 3);
    cb_cage2d cage = square_cage(64, 448, 4), def;

    printf("identity, %zu x %zu RGB, 16-vertex cage, grid 4 px: largest difference inside the "
           "cage\n",
           n, n);
    printf("  %-9s %-9s %s\n", "method", "mode", "max |out - in| (8-bit levels)");
    for (int m = 0; m < 3; m++)
        for (int bw = 0; bw < 2; bw++) {
            cb_warp_options o = {.method = (cb_method2d)m, .backward = bw};
            cb_image out;
            if (cb_warp_image(&img, &cage, &cage, &o, &out, NULL, NULL)) return 1;
            int worst = 0;
            const unsigned char *a = img.pixels, *b = out.pixels;
            for (size_t y = 66; y < 446; y++)
                for (size_t x = 66; x < 446; x++)
                    for (int c = 0; c < 3; c++) {
                        int d = abs(a[(y * n + x) * 3 + (size_t)c] -
                                    b[(y * n + x) * 4 + (size_t)c]);
                        if (d > worst) worst = d;
                    }
            printf("  %-9s %-9s %d\n", names[m], bw ? "backward" : "forward", worst);
            cb_image_free(&out);
        }

    double ang = 0.35, s = 0.8, ca = cos(ang), sa = sin(ang), c0 = 256;
    cb_cage2d_copy(&cage, &def, NULL);
    for (size_t i = 0; i < def.n; i++) {
        double x = cage.xy[2 * i] - c0, y = cage.xy[2 * i + 1] - c0;
        def.xy[2 * i] = c0 + s * (ca * x - sa * y);
        def.xy[2 * i + 1] = c0 + s * (sa * x + ca * y);
    }
    printf("\nsimilarity (20 deg, scale 0.8): PSNR against a direct resampling, inside the "
           "cage\n");
    for (int m = 0; m < 3; m++) {
        cb_warp_options o = {.method = (cb_method2d)m};
        cb_image out;
        if (cb_warp_image(&img, &cage, &def, &o, &out, NULL, NULL)) return 1;
        double se = 0;
        size_t cnt = 0;
        for (size_t y = 0; y < n; y++)
            for (size_t x = 0; x < n; x++) {
                double px = (double)x + 0.5 - c0, py = (double)y + 0.5 - c0;
                double sx = c0 + (ca * px + sa * py) / s, sy = c0 + (-sa * px + ca * py) / s;
                if (sx < 70 || sx > 442 || sy < 70 || sy > 442) continue;
                const unsigned char *q = (const unsigned char *)out.pixels + (y * n + x) * 4;
                for (int c = 0; c < 3; c++) {
                    double e = q[c] - bilinear(&img, sx, sy, c);
                    se += e * e;
                }
                cnt += 3;
            }
        printf("  %-9s %.1f dB\n", names[m], 10 * log10(255.0 * 255 / (se / (double)cnt)));
        cb_image_free(&out);
    }
    cb_cage2d_free(&def);

    cb_cage2d_copy(&cage, &def, NULL);
    for (size_t i = 0; i < def.n; i++) {
        double t = (cage.xy[2 * i] - c0) / 192;
        def.xy[2 * i + 1] += 0.22 * (double)n * (1 - t * t);
    }
    printf("\nbent chessboard (figure 3.19): the warped grid's cells inside the cage\n");
    printf("  %-9s %-12s %-12s %s\n", "method", "angle dev", "max", "area ratio min..max");
    for (int m = 0; m < 3; m++) {
        cb_warp_options o = {.method = (cb_method2d)m};
        cb_image out;
        cb_warp_stats st;
        if (cb_warp_image(&img, &cage, &def, &o, &out, &st, NULL)) return 1;
        printf("  %-9s %-12.3f %-12.3f %.3f..%.3f\n", names[m], st.measures.angle_dev_mean,
               st.measures.angle_dev_max, st.measures.area_ratio_min,
               st.measures.area_ratio_max);
        cb_image_free(&out);
    }
    cb_cage2d_free(&def);
    cb_cage2d_free(&cage);
    cb_image_free(&img);

    const char *env = getenv("CB_BENCH_WARP_SIZE");
    size_t big = env ? (size_t)strtoul(env, NULL, 10) : 4096;
    if (big < 64) big = 64;
    img = chess(big, 4);
    cage = square_cage((double)big / 8, (double)big * 7 / 8, 16);
    cb_cage2d_copy(&cage, &def, NULL);
    for (size_t i = 0; i < def.n; i++) {
        double t = (cage.xy[2 * i] - (double)big / 2) / ((double)big * 3 / 8);
        def.xy[2 * i + 1] += 0.15 * (double)big * (1 - t * t);
    }
    printf("\nspeed: %zu x %zu RGBA, %zu-vertex cage, grid 4 px, forward; raster on the CPU "
           "(all cores)\n",
           big, big, cage.n);
    printf("  %-9s %-9s %-12s %-12s %s\n", "method", "engine", "coords (s)", "raster (s)",
           "total (s)");
    cb_cl_engine *e = NULL;
    cb_error err = {0};
    if (cb_cl_engine_create(NULL, &e, &err)) {
        printf("  (no OpenCL engine: %s)\n", err.message);
        e = NULL;
    }
    static const char *engines[3] = {"cpu-fp64", "cl-fp32", "cl-fp64"};
    for (int m = 0; m < 3; m++)
        for (int k = 0; k < (m == CB_2D_HARMONIC || !e ? 1 : 3); k++) {
            cb_map2d_cl_ctx ctx = {e, k == 2 ? CB_PREC_FP64 : CB_PREC_FP32};
            cb_warp_options o = {.method = (cb_method2d)m};
            if (k) {
                o.map = cb_map2d_cl_fn;
                o.map_user = &ctx;
                /* the first call builds the program: not timed */
                double one[2] = {(double)big / 2, (double)big / 2}, o2[2];
                if (cb_map2d_cl(e, ctx.precision, (cb_method2d)m, &cage, &def, one, 1, o2,
                                &err))
                    continue;
            }
            cb_image out;
            cb_warp_stats st;
            if (cb_warp_image(&img, &cage, &def, &o, &out, &st, &err)) {
                printf("  %-9s %-9s failed: %s\n", names[m], engines[k], err.message);
                continue;
            }
            printf("  %-9s %-9s %-12.3f %-12.3f %.3f\n", names[m], engines[k], st.coords_s,
                   st.raster_s, st.coords_s + st.raster_s);
            cb_image_free(&out);
        }
    cb_cl_engine_free(e);
    cb_cage2d_free(&def);
    cb_cage2d_free(&cage);
    cb_image_free(&img);
    return 0;
}
