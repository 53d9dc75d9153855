/* Images (PNG, JPEG) and the 2D warp: identity, similarities with Green
 * coordinates, the bent chessboard's angles, pixel limits and profiles. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cagebind.h"

static cb_image make_image(size_t w, size_t h, int channels, int depth)
{
    cb_image img = {w, h, channels, depth, NULL, NULL, 0, NULL};
    size_t ns = w * h * (size_t)channels;
    img.pixels = malloc(ns * (size_t)(depth / 8));
    for (size_t y = 0; y < h; y++)
        for (size_t x = 0; x < w; x++)
            for (int c = 0; c < channels; c++) {
                size_t i = (y * w + x) * (size_t)channels + (size_t)c;
                /* a chessboard with gradients */
                double v = ((x / 8 + y / 8) % 2 ? 0.2 : 0.8) +
                           0.15 * sin(0.05 * (double)(x + 3 * c)) + 0.02 * (double)c;
                if (c == 3 || (channels == 2 && c == 1)) v = 1;
                if (depth == 16)
                    ((uint16_t *)img.pixels)[i] = (uint16_t)(v * 65535);
                else
                    ((unsigned char *)img.pixels)[i] = (unsigned char)(v * 255);
            }
    return img;
}

/* An ICC profile libpng accepts: the 128-byte header (ICC.1:2010 §7.2:
 * size, version, class, colour space, PCS, 'acsp', the D50 illuminant), one
 * tag (the media white point) and incompressible padding, since libpng 1.6
 * drops an iCCP chunk shorter than its keyword buffer. */
static void *icc_profile(int grey, size_t *size)
{
    enum { N = 600 };
    unsigned char *p = calloc(N, 1);
    p[2] = N >> 8, p[3] = N & 0xFF;
    p[8] = 2, p[9] = 0x10;
    memcpy(p + 12, "mntr", 4);
    memcpy(p + 16, grey ? "GRAY" : "RGB ", 4);
    memcpy(p + 20, "XYZ ", 4);
    memcpy(p + 36, "acsp", 4);
    static const unsigned char d50[12] = {0, 0, 0xF6, 0xD6, 0, 1, 0, 0, 0, 0, 0xD3, 0x2D};
    memcpy(p + 68, d50, 12);
    p[131] = 1;
    memcpy(p + 132, "wtpt", 4);
    p[139] = 144, p[143] = 20;
    memcpy(p + 144, "XYZ ", 4);
    memcpy(p + 152, d50, 12);
    for (unsigned i = 164; i < N; i++) p[i] = (unsigned char)((i * 2654435761u) >> 13);
    *size = N;
    return p;
}

static void png_round_trip_keeps_8_and_16_bit_samples_and_the_profile(void **state)
{
    const int ch[4] = {1, 2, 3, 4};
    for (int d = 8; d <= 16; d += 8)
        for (int k = 0; k < 4; k++) {
            cb_image img = make_image(19, 7, ch[k], d);
            img.icc = icc_profile(ch[k] < 3, &img.icc_size);
            img.icc_name = strdup("test");
            void *data;
            size_t size;
            cb_error err = {0};
            if (cb_image_write_png_memory(&img, &data, &size, &err))
                fail_msg("write: %s", err.message);
            cb_image back;
            assert_int_equal(cb_image_read_memory(data, size, "t.png", 0, &back, &err), CB_OK);
            assert_int_equal(back.width, 19);
            assert_int_equal(back.height, 7);
            assert_int_equal(back.channels, ch[k]);
            assert_int_equal(back.depth, d);
            assert_memory_equal(back.pixels, img.pixels,
                                19 * 7 * (size_t)ch[k] * (size_t)(d / 8));
            assert_int_equal(back.icc_size, img.icc_size);
            assert_memory_equal(back.icc, img.icc, img.icc_size);
            assert_string_equal(back.icc_name, "test");
            /* every truncation is refused cleanly */
            for (size_t len = 0; len < size; len += 1 + len / 16) {
                cb_image t;
                cb_result r = cb_image_read_memory(data, len, "t.png", 0, &t, &err);
                assert_true(r == CB_ERR_PARSE || r == CB_ERR_FORMAT);
                assert_null(t.pixels);
            }
            cb_image_free(&back);
            cb_image_free(&img);
            free(data);
        }
}

static void jpeg_round_trip_is_close_and_keeps_the_profile(void **state)
{
    cb_image img = make_image(40, 24, 3, 8);
    img.icc = malloc(100);
    memset(img.icc, 'q', 100);
    img.icc_size = 100;
    char path[] = "/tmp/cb_test_warp_XXXXXX.jpg";
    int fd = mkstemps(path, 4);
    assert_true(fd >= 0);
    close(fd);
    cb_error err = {0};
    assert_int_equal(cb_image_write_file(path, &img, &err), CB_OK);
    cb_image back;
    assert_int_equal(cb_image_read_file(path, 0, &back, &err), CB_OK);
    assert_int_equal(back.channels, 3);
    assert_int_equal(back.depth, 8);
    assert_int_equal(back.icc_size, 100);
    assert_memory_equal(back.icc, img.icc, 100);
    double se = 0;
    const unsigned char *a = img.pixels, *b = back.pixels;
    for (size_t i = 0; i < 40 * 24 * 3; i++) se += (a[i] - b[i]) * (double)(a[i] - b[i]);
    assert_true(10 * log10(255.0 * 255.0 / (se / (40 * 24 * 3))) > 30);
    /* 16-bit samples have no JPEG form */
    cb_image d16 = make_image(4, 4, 3, 16);
    assert_int_equal(cb_image_write_file(path, &d16, &err), CB_ERR_UNSUPPORTED);
    unlink(path);
    cb_image_free(&img);
    cb_image_free(&back);
    cb_image_free(&d16);
}

static void images_above_the_pixel_limit_are_refused_from_the_header(void **state)
{
    cb_image img = make_image(100, 60, 3, 8);
    void *data;
    size_t size;
    cb_error err = {0};
    assert_int_equal(cb_image_write_png_memory(&img, &data, &size, &err), CB_OK);
    cb_image back;
    assert_int_equal(cb_image_read_memory(data, size, "big.png", 5999, &back, &err),
                     CB_ERR_LIMIT);
    assert_null(back.pixels);
    assert_non_null(strstr(err.message, "100 x 60"));
    assert_int_equal(cb_image_read_memory(data, size, "big.png", 6000, &back, &err), CB_OK);
    cb_image_free(&back);
    assert_int_equal(cb_image_read_memory("GIF89a", 6, "x.gif", 0, &back, &err), CB_ERR_FORMAT);
    free(data);
    cb_image_free(&img);
}

/* A 24-vertex polygon around the image centre (a wavy disc). */
static cb_cage2d blob_cage(double cx, double cy, double r)
{
    cb_cage2d c = {24, malloc(48 * sizeof(double))};
    for (int i = 0; i < 24; i++) {
        double a = 2 * M_PI * i / 24.0, rr = r * (1 + 0.12 * cos(3 * a));
        c.xy[2 * i] = cx + rr * cos(a);
        c.xy[2 * i + 1] = cy + rr * sin(a);
    }
    cb_cage2d_report rep;
    assert_int_equal(cb_cage2d_check(&c, &rep, NULL), CB_OK);
    return c;
}

static void the_undeformed_cage_gives_the_input_inside_the_cage_for_every_method(void **state)
{
    cb_image img = make_image(96, 80, 3, 8);
    cb_cage2d cage = blob_cage(48, 40, 30);
    for (int m = 0; m <= CB_2D_HARMONIC; m++)
        for (int bw = 0; bw < 2; bw++) {
            cb_warp_options o = {.method = (cb_method2d)m, .backward = bw};
            cb_image out;
            cb_warp_stats st;
            cb_error err = {0};
            cb_result r = cb_warp_image(&img, &cage, &cage, &o, &out, &st, &err);
            if (r) fail_msg("%s: %s", cb_method2d_name((cb_method2d)m), err.message);
            assert_int_equal(out.channels, 4);
            const unsigned char *a = img.pixels, *b = out.pixels;
            size_t inside = 0, outside_clear = 0;
            for (size_t y = 0; y < 80; y++)
                for (size_t x = 0; x < 96; x++) {
                    double dx = (double)x + 0.5 - 48, dy = (double)y + 0.5 - 40;
                    double d = hypot(dx, dy);
                    const unsigned char *p = a + (y * 96 + x) * 3, *q = b + (y * 96 + x) * 4;
                    if (d < 24) {
                        inside++;
                        for (int c = 0; c < 3; c++)
                            if (abs(p[c] - q[c]) > 1)
                                fail_msg("%s%s: pixel %zu %zu channel %d: %d vs %d",
                                         cb_method2d_name((cb_method2d)m),
                                         bw ? " backward" : "", x, y, c, p[c], q[c]);
                        assert_int_equal(q[3], 255);
                    } else if (d > 40) {
                        outside_clear += q[3] == 0;
                    }
                }
            assert_true(inside > 1000);
            assert_true(outside_clear > 500);
            assert_true(fabs(st.measures.area_ratio_mean - 1) < 1e-6);
            /* harmonic: the displacement solve stops at its tolerance */
            assert_true(st.measures.angle_dev_max < (m == CB_2D_HARMONIC ? 1e-3 : 1e-6));
            cb_image_free(&out);
        }
    cb_cage2d_free(&cage);
    cb_image_free(&img);
}

static double bilinear(const cb_image *img, double sx, double sy, int c)
{
    double u = sx - 0.5, v = sy - 0.5, fu = floor(u), fv = floor(v), a = u - fu, b = v - fv;
    long x0 = (long)fu, y0 = (long)fv;
    const unsigned char *p = img->pixels;
    long W = (long)img->width, H = (long)img->height;
#define AT(x, y)                     \
    p[((size_t)((y) < 0    ? 0       \
                : (y) >= H ? H - 1   \
                           : (y)) *  \
           img->width +              \
       (size_t)((x) < 0    ? 0       \
                : (x) >= W ? W - 1   \
                           : (x))) * \
          (size_t)img->channels +    \
      (size_t)c]
    return (1 - a) * (1 - b) * AT(x0, y0) + a * (1 - b) * AT(x0 + 1, y0) +
           (1 - a) * b * AT(x0, y0 + 1) + a * b * AT(x0 + 1, y0 + 1);
#undef AT
}

static void green_warps_a_similarity_of_the_cage_into_the_similar_image(void **state)
{
    cb_image img = make_image(128, 128, 3, 8);
    cb_cage2d cage = blob_cage(64, 64, 40), def;
    cb_cage2d_copy(&cage, &def, NULL);
    double ang = 0.35, s = 0.85, c = cos(ang), sn = sin(ang);
    for (size_t i = 0; i < def.n; i++) {
        double x = cage.xy[2 * i] - 64, y = cage.xy[2 * i + 1] - 64;
        def.xy[2 * i] = 64 + s * (c * x - sn * y);
        def.xy[2 * i + 1] = 64 + s * (sn * x + c * y);
    }
    for (int bw = 0; bw < 2; bw++) {
        cb_warp_options o = {.method = CB_2D_GREEN, .backward = bw};
        cb_image out;
        cb_error err = {0};
        assert_int_equal(cb_warp_image(&img, &cage, &def, &o, &out, NULL, &err), CB_OK);
        double se = 0;
        size_t n = 0;
        for (size_t y = 0; y < 128; y++)
            for (size_t x = 0; x < 128; x++) {
                double px = (double)x + 0.5 - 64, py = (double)y + 0.5 - 64;
                double sx = 64 + (c * px + sn * py) / s, sy = 64 + (-sn * px + c * py) / s;
                if (hypot(sx - 64, sy - 64) > 32) continue; /* well inside the cage */
                const unsigned char *q = (const unsigned char *)out.pixels + (y * 128 + x) * 4;
                for (int k = 0; k < 3; k++) {
                    double e = q[k] - bilinear(&img, sx, sy, k);
                    se += e * e;
                }
                n += 3;
            }
        double psnr = 10 * log10(255.0 * 255.0 / (se / (double)n));
        if (psnr < 35)
            fail_msg("Green similarity%s: PSNR %.1f dB", bw ? " backward" : "", psnr);
        cb_image_free(&out);
    }
    cb_cage2d_free(&cage);
    cb_cage2d_free(&def);
    cb_image_free(&img);
}

static void green_keeps_the_bent_chessboard_squares_closest_to_right_angles(void **state)
{
    cb_image img = make_image(128, 128, 1, 8);
    cb_cage2d cage = {16, malloc(32 * sizeof(double))}, def;
    for (int k = 0; k < 4; k++) {
        double t = 16 + 96 * k / 4.0;
        double *v = cage.xy;
        v[2 * k] = t, v[2 * k + 1] = 16;                     /* top */
        v[2 * (4 + k)] = 112, v[2 * (4 + k) + 1] = t;        /* right */
        v[2 * (8 + k)] = 128 - t, v[2 * (8 + k) + 1] = 112;  /* bottom */
        v[2 * (12 + k)] = 16, v[2 * (12 + k) + 1] = 128 - t; /* left */
    }
    cb_cage2d_report rep;
    assert_int_equal(cb_cage2d_check(&cage, &rep, NULL), CB_OK);
    cb_cage2d_copy(&cage, &def, NULL);
    for (size_t i = 0; i < def.n; i++) {
        double t = (cage.xy[2 * i] - 64) / 48;
        def.xy[2 * i + 1] += 28 * (1 - t * t);
    }
    double dev[3];
    for (int m = 0; m < 3; m++) {
        cb_warp_options o = {.method = (cb_method2d)m};
        cb_image out;
        cb_warp_stats st;
        assert_int_equal(cb_warp_image(&img, &cage, &def, &o, &out, &st, NULL), CB_OK);
        assert_int_equal(out.channels, 2); /* grey + alpha */
        assert_true(st.measures.cells > 400);
        dev[m] = st.measures.angle_dev_mean;
        cb_image_free(&out);
    }
    if (!(dev[CB_2D_GREEN] < dev[CB_2D_MVC] && dev[CB_2D_GREEN] < dev[CB_2D_HARMONIC]))
        fail_msg("angle deviation: mvc %.3f, green %.3f, harmonic %.3f", dev[0], dev[1],
                 dev[2]);
    cb_cage2d_free(&cage);
    cb_cage2d_free(&def);
    cb_image_free(&img);
}

static void keep_outside_keeps_the_pixels_outside_and_bad_calls_are_refused(void **state)
{
    cb_image img = make_image(64, 64, 4, 16);
    cb_cage2d cage = blob_cage(32, 32, 20), other = blob_cage(32, 32, 10);
    cb_warp_options o = {.method = CB_2D_MVC, .keep_outside = 1, .grid = 3};
    cb_image out;
    cb_error err = {0};
    assert_int_equal(cb_warp_image(&img, &cage, &other, &o, &out, NULL, &err), CB_OK);
    assert_int_equal(out.channels, 4);
    assert_int_equal(out.depth, 16);
    const uint16_t *a = img.pixels, *b = out.pixels;
    for (size_t i = 0; i < 4 * 5 * 64; i++) assert_int_equal(a[i], b[i]); /* top rows */
    cb_image_free(&out);
    other.n = 5;
    assert_int_equal(cb_warp_image(&img, &cage, &other, &o, &out, NULL, &err), CB_ERR_MISMATCH);
    other.n = 24;
    o.grid = 0.5;
    assert_int_equal(cb_warp_image(&img, &cage, &other, &o, &out, NULL, &err), CB_ERR_INVALID);
    assert_null(out.pixels);
    cb_cage2d_free(&cage);
    cb_cage2d_free(&other);
    cb_image_free(&img);
}

static void opencl_mvc_and_green_match_the_fp64_reference_in_both_precisions(void **state)
{
    cb_cl_engine *e = NULL;
    cb_error err = {0};
    if (cb_cl_engine_create(NULL, &e, &err)) fail_msg("OpenCL engine: %s", err.message);
    cb_cage2d cage = blob_cage(500, 400, 300), def;
    cb_cage2d_copy(&cage, &def, NULL);
    for (size_t i = 0; i < def.n; i++) {
        def.xy[2 * i] += 40 * sin(0.3 * (double)i);
        def.xy[2 * i + 1] += 0.1 * def.xy[2 * i];
    }
    /* a grid over the cage and around it, with nodes on vertices and edges */
    enum { G = 41 };
    size_t np = G * G + 2 * cage.n;
    double *p = malloc(2 * np * sizeof *p), *ref = malloc(2 * np * sizeof *p);
    double *dev = malloc(2 * np * sizeof *p), *w = malloc(2 * cage.n * sizeof *w);
    for (size_t j = 0; j < G; j++)
        for (size_t i = 0; i < G; i++) {
            p[2 * (j * G + i)] = 100 + 20.0 * (double)i;
            p[2 * (j * G + i) + 1] = 0 + 20.0 * (double)j;
        }
    for (size_t v = 0; v < cage.n; v++) {
        size_t k = (v + 1) % cage.n, q = G * G + 2 * v;
        p[2 * q] = cage.xy[2 * v], p[2 * q + 1] = cage.xy[2 * v + 1];
        p[2 * q + 2] = 0.5 * (cage.xy[2 * v] + cage.xy[2 * k]);
        p[2 * q + 3] = 0.5 * (cage.xy[2 * v + 1] + cage.xy[2 * k + 1]);
    }
    for (int m = 0; m < 2; m++) {
        for (size_t q = 0; q < np; q++) {
            if (m == CB_2D_GREEN) {
                assert_int_equal(cb_green2d(&cage, p + 2 * q, 1, w, w + cage.n, NULL), CB_OK);
                cb_green2d_apply(&cage, &def, w, w + cage.n, 1, ref + 2 * q, NULL);
            } else {
                assert_int_equal(cb_mvc2d(&cage, p + 2 * q, 1, w, NULL), CB_OK);
                ref[2 * q] = ref[2 * q + 1] = 0;
                for (size_t v = 0; v < cage.n; v++) {
                    ref[2 * q] += w[v] * def.xy[2 * v];
                    ref[2 * q + 1] += w[v] * def.xy[2 * v + 1];
                }
            }
        }
        for (int prec = 0; prec < 2; prec++) {
            cb_result r = cb_map2d_cl(e, (cb_precision)prec, (cb_method2d)m, &cage, &def, p, np,
                                      dev, &err);
            if (r == CB_ERR_UNSUPPORTED && prec == CB_PREC_FP64) continue;
            if (r) fail_msg("%s", err.message);
            double worst = 0;
            for (size_t q = 0; q < np; q++)
                worst = fmax(worst,
                             hypot(dev[2 * q] - ref[2 * q], dev[2 * q + 1] - ref[2 * q + 1]));
            /* pixels: fp64 to rounding, fp32 well under a hundredth of one */
            double tol = prec == CB_PREC_FP64 ? 1e-8 : 1e-2;
            if (worst > tol)
                fail_msg("%s %s: off by %g px", cb_method2d_name((cb_method2d)m),
                         prec ? "fp32" : "fp64", worst);
        }
    }
    assert_int_equal(cb_map2d_cl(e, CB_PREC_FP32, CB_2D_HARMONIC, &cage, &def, p, 1, dev, &err),
                     CB_ERR_UNSUPPORTED);
    /* the warp on the device equals the warp on the CPU to a level */
    cb_image img = make_image(96, 80, 3, 8), a, b;
    cb_cage2d small = blob_cage(48, 40, 30), sdef;
    cb_cage2d_copy(&small, &sdef, NULL);
    for (size_t i = 0; i < sdef.n; i++) sdef.xy[2 * i + 1] += 0.05 * sdef.xy[2 * i];
    cb_map2d_cl_ctx ctx = {e, CB_PREC_FP32};
    cb_warp_options o = {.method = CB_2D_GREEN};
    assert_int_equal(cb_warp_image(&img, &small, &sdef, &o, &a, NULL, NULL), CB_OK);
    o.map = cb_map2d_cl_fn;
    o.map_user = &ctx;
    assert_int_equal(cb_warp_image(&img, &small, &sdef, &o, &b, NULL, NULL), CB_OK);
    size_t off = 0;
    for (size_t i = 0; i < 96 * 80 * 4; i++)
        off += abs(((unsigned char *)a.pixels)[i] - ((unsigned char *)b.pixels)[i]) > 1;
    assert_true(off < 20); /* a few edge pixels may flip */
    cb_image_free(&a);
    cb_image_free(&b);
    cb_image_free(&img);
    cb_cage2d_free(&small);
    cb_cage2d_free(&sdef);
    free(p), free(ref), free(dev), free(w);
    cb_cage2d_free(&cage);
    cb_cage2d_free(&def);
    cb_cl_engine_free(e);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(png_round_trip_keeps_8_and_16_bit_samples_and_the_profile),
        cmocka_unit_test(jpeg_round_trip_is_close_and_keeps_the_profile),
        cmocka_unit_test(images_above_the_pixel_limit_are_refused_from_the_header),
        cmocka_unit_test(the_undeformed_cage_gives_the_input_inside_the_cage_for_every_method),
        cmocka_unit_test(green_warps_a_similarity_of_the_cage_into_the_similar_image),
        cmocka_unit_test(green_keeps_the_bent_chessboard_squares_closest_to_right_angles),
        cmocka_unit_test(keep_outside_keeps_the_pixels_outside_and_bad_calls_are_refused),
        cmocka_unit_test(opencl_mvc_and_green_match_the_fp64_reference_in_both_precisions),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
