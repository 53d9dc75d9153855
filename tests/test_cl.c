/* The OpenCL engine against the fp64 CPU reference (cb_bind_cpu, cb_deform). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "cl/cl_internal.h"
#include "fixtures.h"

static cb_cl_engine *engine;

static int setup(void **state)
{
    cb_error err = {0};
    cb_result r = cb_cl_engine_create(NULL, &engine, &err);
    if (r != CB_OK) fprintf(stderr, "engine: %s\n", err.message);
    return r == CB_OK ? 0 : -1;
}

static int teardown(void **state)
{
    cb_cl_engine_free(engine);
    return 0;
}

static double max_weight_diff(const cb_mesh *cage, const double *pts, size_t n, cb_method m,
                              cb_precision prec)
{
    cb_bind_options o = {0};
    o.method = m;
    cb_weights ref = {0}, dev = {0};
    cb_error err = {0};
    assert_int_equal(cb_bind_cpu(cage, pts, n, &o, &ref, &err), CB_OK);
    cb_result r = cb_bind_cl(engine, cage, pts, n, &o, prec, &dev, &err);
    if (r != CB_OK) fprintf(stderr, "cb_bind_cl: %s\n", err.message);
    assert_int_equal(r, CB_OK);
    assert_int_equal(dev.npoints, n);
    assert_int_equal(dev.ncols, ref.ncols);
    assert_int_equal(dev.nphi, ref.nphi);
    assert_int_equal(dev.npsi, ref.npsi);
    double worst = 0;
    for (size_t i = 0; i < n * ref.ncols; i++) {
        double d = fabs(dev.w[i] - ref.w[i]);
        if (!(d <= worst)) worst = d; /* NaN propagates */
    }
    cb_weights_free(&ref);
    cb_weights_free(&dev);
    return worst;
}

typedef cb_result (*cage_fn)(cb_mesh *);
static cb_result cube_fixture(cb_mesh *m)
{
    return fx_cube(m, -1, 1);
}
static cb_result star_fixture(cb_mesh *m)
{
    return fx_star_cage(m, 1, 7);
}

static void fixtures_match_reference(cb_method method)
{
    cage_fn cages[] = {fx_tetra, cube_fixture, fx_lshape, fx_ushape, star_fixture};
    const char *names[] = {"tetra", "cube", "L", "U", "star"};
    for (size_t c = 0; c < sizeof cages / sizeof cages[0]; c++) {
        cb_mesh cage;
        assert_int_equal(cages[c](&cage), CB_OK);
        double *pts = fx_points_near_cage(&cage, 600, 400, 0.2, 11 + (unsigned)c);
        assert_non_null(pts);
        double d = max_weight_diff(&cage, pts, 1000, method, CB_PREC_FP64);
        printf("  fp64 %s %s: max |w - w_ref| = %.3g\n", cb_method_name(method), names[c], d);
        assert_true(d <= 1e-10);
        free(pts);
        cb_mesh_free(&cage);
    }
}

static void fp64_mvc_matches_the_reference_on_every_fixture(void **state)
{
    fixtures_match_reference(CB_METHOD_MVC);
}

static void fp64_green_matches_the_reference_on_every_fixture(void **state)
{
    fixtures_match_reference(CB_METHOD_GREEN);
}

/* The kernels' global-scratch variants (what GPUs, and cages whose scratch
 * exceeds local memory, use) against the reference, both precisions, with a
 * point count that leaves a partial last vector. */
static void global_scratch_kernels_match_the_reference(void **state)
{
    cb_mesh cage;
    assert_int_equal(fx_star_cage(&cage, 1, 7), CB_OK);
    size_t n = 1001;
    double *pts = fx_points_near_cage(&cage, 700, 301, 0.2, 17);
    assert_non_null(pts);
    engine->force_global_scratch = 1;
    for (int m = 0; m < 2; m++) {
        cb_method method = m ? CB_METHOD_GREEN : CB_METHOD_MVC;
        double d64 = max_weight_diff(&cage, pts, n, method, CB_PREC_FP64);
        double d32 = max_weight_diff(&cage, pts, n, method, CB_PREC_FP32);
        printf("  global scratch %s: max |w - w_ref| fp64 %.3g, fp32 %.3g\n",
               cb_method_name(method), d64, d32);
        assert_true(d64 <= 1e-10);
        assert_true(d32 <= 1e-3);
    }
    engine->force_global_scratch = 0;
    free(pts);
    cb_mesh_free(&cage);
}

/* Green's psi goes out in blocks of faces (kernels/green.cl): rows of
 * voxels give 12 to 44 faces, whole blocks, partial last blocks and less
 * than one, against the reference in both precisions. */
static void green_rows_match_the_reference_whatever_the_faces_per_block(void **state)
{
    const char *cells = "xxxx";
    for (int nx = 1; nx <= 4; nx++) {
        cb_mesh cage;
        assert_int_equal(fx_voxels(&cage, nx, 1, 1, cells), CB_OK);
        double *pts = fx_points_near_cage(&cage, 150, 50, -0.05, 23 + (unsigned)nx);
        assert_non_null(pts);
        double d64 = max_weight_diff(&cage, pts, 200, CB_METHOD_GREEN, CB_PREC_FP64);
        double d32 = max_weight_diff(&cage, pts, 200, CB_METHOD_GREEN, CB_PREC_FP32);
        printf("  green, %zu faces: max |w - w_ref| fp64 %.3g, fp32 %.3g\n", cage.ntris, d64,
               d32);
        assert_true(d64 <= 1e-10);
        assert_true(d32 <= 1e-3);
        free(pts);
        cb_mesh_free(&cage);
    }
}

/* The roofline's throughput probes (common.cl, timed by bench_bind) are in
 * every program and keep their 8 chains in [1, 3]. */
static void throughput_probes_run_in_both_precisions(void **state)
{
    static const char *const names[] = {"cb_peak_sqrt",  "cb_peak_div",  "cb_peak_log",
                                        "cb_peak_atan2", "cb_peak_logq", "cb_peak_atan2q",
                                        "cb_peak_fma"};
    for (int p = 0; p < 1 + (int)cb_cl_engine_device(engine)->fp64; p++) {
        const cb_precision prec = p ? CB_PREC_FP64 : CB_PREC_FP32;
        cbi_cl_program *cp = NULL;
        cb_error err = {0};
        assert_int_equal(cbi_cl_program_get(engine, prec, &cp, &err), CB_OK);
        const size_t rs = p ? sizeof(double) : sizeof(float), gsz = 2;
        cl_int st;
        cl_mem out = clCreateBuffer(engine->ctx, CL_MEM_WRITE_ONLY, gsz * cp->vw * rs, NULL,
                                    &st);
        assert_int_equal(st, CL_SUCCESS);
        for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
            cl_kernel k = clCreateKernel(cp->prog, names[i], &st);
            assert_int_equal(st, CL_SUCCESS);
            cl_uint it = 5;
            assert_int_equal(clSetKernelArg(k, 0, sizeof out, &out), CL_SUCCESS);
            assert_int_equal(clSetKernelArg(k, 1, sizeof it, &it), CL_SUCCESS);
            assert_int_equal(
                clEnqueueNDRangeKernel(engine->queue, k, 1, NULL, &gsz, NULL, 0, NULL, NULL),
                CL_SUCCESS);
            double v[64];
            float f[64];
            assert_true(gsz * cp->vw <= 64);
            assert_int_equal(clEnqueueReadBuffer(engine->queue, out, CL_TRUE, 0,
                                                 gsz * cp->vw * rs, p ? (void *)v : (void *)f,
                                                 0, NULL, NULL),
                             CL_SUCCESS);
            for (size_t j = 0; j < gsz * cp->vw; j++) {
                double x = p ? v[j] : (double)f[j];
                assert_true(x >= 8 && x <= 24); /* 8 chains in [1, 3] */
            }
            clReleaseKernel(k);
        }
        clReleaseMemObject(out);
    }
}

static void fp64_matches_the_reference_on_a_50k_point_model(void **state)
{
    cb_mesh cage;
    assert_int_equal(fx_star_cage(&cage, 1, 3), CB_OK);
    size_t n = 50000;
    double *pts = fx_points_near_cage(&cage, 45000, 5000, 0.0, 5);
    assert_non_null(pts);
    double wn_out = 0;
    for (size_t i = 0; i < 2000; i++) wn_out += cb_winding_number(&cage, pts + 3 * i) < 0.5;
    assert_true(wn_out > 0); /* some points are outside */
    double dm = max_weight_diff(&cage, pts, n, CB_METHOD_MVC, CB_PREC_FP64);
    double dg = max_weight_diff(&cage, pts, n, CB_METHOD_GREEN, CB_PREC_FP64);
    printf("  fp64 50k points: mvc %.3g, green %.3g\n", dm, dg);
    assert_true(dm <= 1e-10);
    assert_true(dg <= 1e-10);
    free(pts);
    cb_mesh_free(&cage);
}

/* |sum w v (+ sum psi n) - p| for each point, split by distance to cage, in
 * both storages; MVC rows stored as doubles also sum to one to round-off. */
static void fp32_reconstruction(cb_method method)
{
    cb_mesh cage;
    assert_int_equal(fx_star_cage(&cage, 2, 9), CB_OK);
    size_t n = 12000;
    double *pts = fx_points_near_cage(&cage, 9000, 3000, -0.2, 21);
    assert_non_null(pts);
    double *nrm = malloc(3 * cage.ntris * sizeof *nrm);
    assert_non_null(nrm);
    cb_face_normals(cage.verts, cage.tris, cage.ntris, nrm);
    double diag = cb_mesh_diagonal(&cage);
    for (int st = 0; st < 2; st++) {
        cb_bind_options o = {0};
        o.method = method;
        o.storage = st ? CB_DTYPE_F64 : CB_DTYPE_F32; /* F32: the CLI's and server's */
        cb_weights w = {0};
        cb_error err = {0};
        assert_int_equal(cbi_cl_bind_qmvc(engine, &cage, pts, n, &o, CB_PREC_FP32, &w, &err),
                         CB_OK);
        assert_int_equal(w.dtype, o.storage);
        double *buf = malloc(w.ncols * sizeof *buf);
        assert_non_null(buf);
        double far_worst = 0, near_worst = 0, pou = 0;
        for (size_t i = 0; i < n; i++) {
            const double *row = cb_weights_row(&w, i, buf);
            double q[3] = {0, 0, 0}, sum = 0;
            for (size_t v = 0; v < w.nphi; v++) {
                sum += row[v];
                for (int k = 0; k < 3; k++) q[k] += row[v] * cage.verts[3 * v + k];
            }
            for (size_t t = 0; t < w.npsi; t++)
                for (int k = 0; k < 3; k++) q[k] += row[w.nphi + t] * nrm[3 * t + k];
            double e = sqrt((q[0] - pts[3 * i]) * (q[0] - pts[3 * i]) +
                            (q[1] - pts[3 * i + 1]) * (q[1] - pts[3 * i + 1]) +
                            (q[2] - pts[3 * i + 2]) * (q[2] - pts[3 * i + 2])) /
                       diag;
            if (!(e == e)) e = INFINITY;
            double dist = fx_surface_distance(&cage, pts + 3 * i);
            if (dist > 1e-3 * diag)
                far_worst = fmax(far_worst, e);
            else
                near_worst = fmax(near_worst, e);
            if (!(fabs(sum - 1) <= pou)) pou = fabs(sum - 1);
        }
        printf("  fp32 %s, %s storage: reconstruction / diag worst %.3g beyond 1e-3 diag, "
               "%.3g within; max |sum phi - 1| %.3g\n",
               cb_method_name(method), st ? "f64" : "f32", far_worst, near_worst, pou);
        assert_true(far_worst <= 1e-5);
        assert_true(near_worst <= 1e-4);
        /* Double rows are normalized in double wherever the device has it. */
        if (method == CB_METHOD_MVC)
            assert_true(pou <= (st && engine->info.fp64 ? 1e-13 : 1e-5));
        free(buf);
        cb_weights_free(&w);
    }
    free(nrm);
    free(pts);
    cb_mesh_free(&cage);
}

static void fp32_mvc_reproduces_points_within_bounds(void **state)
{
    fp32_reconstruction(CB_METHOD_MVC);
}

static void fp32_green_reproduces_points_within_bounds(void **state)
{
    fp32_reconstruction(CB_METHOD_GREEN);
}

/* An fp32 bind stored as floats holds exactly the rows of the same bind
 * stored as doubles, rounded to float: device rows, rows the fp64 reference
 * redid (near the surface) and Green's exterior rows extended on the host,
 * in both kernel variants. */
static void f32_storage_holds_the_f64_storage_rows_rounded(void **state)
{
    cb_mesh cage;
    assert_int_equal(fx_star_cage(&cage, 1, 7), CB_OK);
    size_t n = 1501;
    double *pts = fx_points_near_cage(&cage, 1000, 501, 0.2, 23);
    assert_non_null(pts);
    for (int run = 0; run < 4; run++) {
        engine->force_global_scratch = run / 2;
        cb_bind_options o = {0};
        o.method = run % 2 ? CB_METHOD_GREEN : CB_METHOD_MVC;
        cb_weights a = {0}, b = {0};
        cb_error err = {0};
        engine->host_pts = 0;
        assert_int_equal(cbi_cl_bind_qmvc(engine, &cage, pts, n, &o, CB_PREC_FP32, &a, &err),
                         CB_OK);
        size_t host = engine->host_pts;
        o.storage = CB_DTYPE_F32;
        assert_int_equal(cbi_cl_bind_qmvc(engine, &cage, pts, n, &o, CB_PREC_FP32, &b, &err),
                         CB_OK);
        assert_int_equal(a.dtype, CB_DTYPE_F64);
        assert_int_equal(b.dtype, CB_DTYPE_F32);
        assert_null(b.w);
        assert_non_null(b.wf);
        assert_int_equal(b.ncols, a.ncols);
        assert_true(host > 10); /* the host-side rows are covered */
        size_t differ = 0;
        for (size_t i = 0; i < n * a.ncols; i++) differ += b.wf[i] != (float)a.w[i];
        printf("  fp32 %s%s, float storage: %zu of %zu values differ (%zu host rows)\n",
               cb_method_name(o.method), run / 2 ? " (global scratch)" : "", differ,
               n * a.ncols, host);
        assert_int_equal(differ, 0);
        /* fp64 binds ignore the request and store doubles. */
        cb_weights c = {0};
        assert_int_equal(cbi_cl_bind_qmvc(engine, &cage, pts, 64, &o, CB_PREC_FP64, &c, &err),
                         CB_OK);
        assert_int_equal(c.dtype, CB_DTYPE_F64);
        assert_non_null(c.w);
        cb_weights_free(&a);
        cb_weights_free(&b);
        cb_weights_free(&c);
    }
    engine->force_global_scratch = 0;
    free(pts);
    cb_mesh_free(&cage);
}

static void deform_compare(cb_method method, int displacement)
{
    cb_mesh cage;
    assert_int_equal(fx_star_cage(&cage, 1, 4), CB_OK);
    size_t n = 3000, nf = 5, c3 = 3 * cage.nverts;
    double *pts = fx_points_near_cage(&cage, n, 0, 0.0, 8);
    assert_non_null(pts);
    cb_bind_options o = {0};
    o.method = method;
    cb_weights w = {0};
    assert_int_equal(cb_bind_cpu(&cage, pts, n, &o, &w, NULL), CB_OK);
    double *def = malloc(nf * c3 * sizeof *def);
    double *ref = malloc(nf * n * 3 * sizeof *ref), *dev = malloc(nf * n * 3 * sizeof *dev);
    assert_true(def && ref && dev);
    fx_rng g;
    fx_rng_seed(&g, 99);
    for (size_t f = 0; f < nf; f++)
        for (size_t i = 0; i < c3; i++)
            def[f * c3 + i] = 2.0 + 1.5 * cage.verts[i] + 0.2 * (fx_uniform(&g) - 0.5);
    cb_deform_options dopt = {displacement};
    assert_int_equal(cb_deform(&w, &cage, def, nf, pts, &dopt, ref, NULL), CB_OK);
    double scale = 0;
    for (size_t i = 0; i < nf * n * 3; i++) scale = fmax(scale, fabs(ref[i]));
    const cb_precision precs[2] = {CB_PREC_FP32, CB_PREC_FP64};
    const double tol[2] = {1e-6, 1e-12}; /* by run % 2, as precs */
    /* Both the engine's choice (OpenBLAS on CPU devices) and the device
     * kernel (what GPUs use), on whatever device this is. */
    for (int run = 0; run < 4; run++) {
        const cb_precision p = precs[run % 2];
        int kernel = run / 2;
        cb_error err = {0};
        memset(dev, 0, nf * n * 3 * sizeof *dev);
        assert_int_equal(
            kernel
                ? cbi_cl_deform_select(engine, &w, &cage, def, nf, pts, &dopt, p, 1, dev, &err)
                : cb_deform_cl(engine, &w, &cage, def, nf, pts, &dopt, p, dev, &err),
            CB_OK);
        double worst = 0;
        for (size_t i = 0; i < nf * n * 3; i++) {
            double d = fabs(dev[i] - ref[i]);
            if (!(d <= worst)) worst = d;
        }
        printf("  deform %s%s %s%s: max rel diff %.3g\n", cb_method_name(method),
               displacement ? " (displacement)" : "", p == CB_PREC_FP64 ? "fp64" : "fp32",
               kernel ? " kernel" : "", worst / scale);
        assert_true(worst <= tol[run % 2] * scale);
    }
    /* Float weights (an fp32 bind's storage) deform on the device kernel as
     * the same values held as doubles; the engine's choice on a CPU device
     * (cb_deform: sgemm in float beyond a few frames) within fp32's
     * tolerance. */
    cb_weights w32, wide;
    fx_weights_as_floats(&w, &w32, &wide);
    double *dev2 = malloc(nf * n * 3 * sizeof *dev2);
    assert_non_null(dev2);
    for (int run = 0; run < 4; run++) {
        const cb_precision p = precs[run % 2];
        int kernel = run / 2;
        const cb_weights *ws[2] = {&wide, &w32};
        double *outs[2] = {dev, dev2};
        for (int s = 0; s < 2; s++) {
            cb_error err = {0};
            assert_int_equal(kernel ? cbi_cl_deform_select(engine, ws[s], &cage, def, nf, pts,
                                                           &dopt, p, 1, outs[s], &err)
                                    : cb_deform_cl(engine, ws[s], &cage, def, nf, pts, &dopt, p,
                                                   outs[s], &err),
                             CB_OK);
        }
        double worst = 0;
        for (size_t i = 0; i < nf * n * 3; i++) {
            double d = fabs(dev[i] - dev2[i]);
            if (!(d <= worst)) worst = d;
        }
        assert_true(worst <=
                    (kernel || cb_cl_engine_device(engine)->is_gpu ? 1e-13 : 1e-6) * scale);
    }
    free(dev2);
    cb_weights_free(&w32);
    cb_weights_free(&wide);
    free(def);
    free(ref);
    free(dev);
    free(pts);
    cb_weights_free(&w);
    cb_mesh_free(&cage);
}

static void device_deformation_matches_cb_deform(void **state)
{
    deform_compare(CB_METHOD_MVC, 0);
    deform_compare(CB_METHOD_GREEN, 0);
    deform_compare(CB_METHOD_MVC, 1);
    deform_compare(CB_METHOD_GREEN, 1);
}

typedef struct progress_log {
    size_t calls, last, total, cancel_at;
    int monotone;
} progress_log;

static int on_progress(void *user, const char *stage, size_t done, size_t total)
{
    progress_log *l = user;
    l->calls++;
    if (done < l->last) l->monotone = 0;
    l->last = done;
    l->total = total;
    assert_string_equal(stage, "mvc");
    return l->cancel_at && l->calls >= l->cancel_at;
}

static void progress_is_reported_between_chunks_and_cancel_frees_everything(void **state)
{
    cb_mesh cage;
    assert_int_equal(fx_star_cage(&cage, 1, 2), CB_OK);
    size_t n = 3000;
    double *pts = fx_points_near_cage(&cage, n, 0, 0.0, 3);
    assert_non_null(pts);
    cb_bind_options o = {0};
    o.method = CB_METHOD_MVC;
    o.progress = on_progress;
    o.chunk = 256;
    progress_log l = {0, 0, 0, 0, 1};
    o.progress_user = &l;
    cb_weights w = {0};
    assert_int_equal(cbi_cl_bind_qmvc(engine, &cage, pts, n, &o, CB_PREC_FP32, &w, NULL),
                     CB_OK);
    assert_true(l.calls >= n / 256);
    assert_true(l.monotone);
    assert_int_equal(l.last, n);
    assert_int_equal(l.total, n);
    cb_weights_free(&w);

    progress_log c = {0, 0, 0, 2, 1};
    o.progress_user = &c;
    cb_error err = {0};
    assert_int_equal(cbi_cl_bind_qmvc(engine, &cage, pts, n, &o, CB_PREC_FP32, &w, &err),
                     CB_ERR_CANCELED);
    assert_int_equal(c.calls, 2);
    assert_null(w.w);
    assert_int_equal(w.npoints, 0);
    assert_int_equal(w.ncols, 0);
    assert_int_equal(err.code, CB_ERR_CANCELED);
    /* Float storage, canceled: nothing left either (the sanitizer run
     * checks that it was freed). */
    progress_log c2 = {0, 0, 0, 3, 1};
    o.progress_user = &c2;
    o.storage = CB_DTYPE_F32;
    assert_int_equal(cbi_cl_bind_qmvc(engine, &cage, pts, n, &o, CB_PREC_FP32, &w, &err),
                     CB_ERR_CANCELED);
    assert_int_equal(c2.calls, 3);
    assert_null(w.wf);
    assert_int_equal(w.dtype, CB_DTYPE_F64);
    assert_int_equal(w.npoints, 0);
    free(pts);
    cb_mesh_free(&cage);
}

static void device_listing_has_at_least_one_device(void **state)
{
    cb_cl_device_info *d = NULL;
    size_t n = 0;
    assert_int_equal(cb_cl_list_devices(&d, &n, NULL), CB_OK);
    assert_true(n >= 1);
    for (size_t i = 0; i < n; i++) {
        assert_int_equal(d[i].index, i);
        assert_true(d[i].name[0] != '\0');
        assert_true(d[i].compute_units >= 1);
        assert_true(d[i].global_mem > 0);
    }
    const cb_cl_device_info *e = cb_cl_engine_device(engine);
    assert_non_null(e);
    assert_string_equal(e->name, d[e->index].name);
    free(d);
}

static void bad_device_selector_is_a_clear_error(void **state)
{
    cb_cl_options o = {0};
    cb_cl_engine *e = (cb_cl_engine *)1;
    cb_error err = {0};
    o.device = "no-such-device-anywhere";
    assert_int_equal(cb_cl_engine_create(&o, &e, &err), CB_ERR_INVALID);
    assert_null(e);
    assert_non_null(strstr(err.message, "no-such-device-anywhere"));
    assert_non_null(strstr(err.message, "available"));
    o.device = "999";
    assert_int_equal(cb_cl_engine_create(&o, &e, &err), CB_ERR_INVALID);
    assert_non_null(strstr(err.message, "'999'"));
    /* Index 0 and a name substring both select a device. */
    o.device = "0";
    assert_int_equal(cb_cl_engine_create(&o, &e, &err), CB_OK);
    cb_cl_engine_free(e);
}

static void methods_without_a_kernel_are_unsupported(void **state)
{
    cb_mesh cage;
    assert_int_equal(fx_tetra(&cage), CB_OK);
    double p[3] = {0.1, 0.1, 0.1};
    cb_bind_options o = {0};
    o.method = CB_METHOD_HARMONIC;
    cb_weights w = {0};
    cb_error err = {0};
    assert_int_equal(cb_bind_cl(engine, &cage, p, 1, &o, CB_PREC_FP32, &w, &err),
                     CB_ERR_UNSUPPORTED);
    assert_non_null(strstr(err.message, "harmonic"));
    assert_null(w.w);
    cb_mesh_free(&cage);
}

/* Fills dir (a mkdtemp template) with the embedded kernel files, with a
 * syntax error appended to the one named broken. */
static void write_kernel_dir(char *dir, const char *broken)
{
    assert_non_null(mkdtemp(dir));
    for (const cbi_embedded_kernel *k = cbi_embedded_kernels; k->name; k++) {
        char path[256];
        snprintf(path, sizeof path, "%s/%s", dir, k->name);
        FILE *f = fopen(path, "w");
        assert_non_null(f);
        fputs(k->text, f);
        if (!strcmp(k->name, broken)) fputs("\nthis is not OpenCL;\n", f);
        fclose(f);
    }
}

static void remove_kernel_dir(const char *dir)
{
    for (const cbi_embedded_kernel *k = cbi_embedded_kernels; k->name; k++) {
        char path[256];
        snprintf(path, sizeof path, "%s/%s", dir, k->name);
        remove(path);
    }
    rmdir(dir);
}

/* A kernel directory with a syntax error in mvc.cl: the build fails and the
 * message carries the build log with the file name and line. */
static void a_broken_kernel_reports_its_file_and_line(void **state)
{
    char dir[] = "/tmp/cb_cl_kernels_XXXXXX";
    write_kernel_dir(dir, "mvc.cl");
    cb_cl_options o = {0};
    o.kernel_dir = dir;
    cb_cl_engine *e = NULL;
    cb_error err = {0};
    assert_int_equal(cb_cl_engine_create(&o, &e, &err), CB_OK);
    assert_int_equal(cb_cl_engine_warm(e, CB_PREC_FP32, &err), CB_ERR_OPENCL);
    printf("  %s\n", err.message);
    assert_non_null(strstr(err.message, "clBuildProgram"));
    assert_non_null(strstr(err.message, "mvc.cl:"));
    cb_cl_engine_free(e);
    remove_kernel_dir(dir);
}

/* A device harmonic solve on a tetrahedron through engine e. */
static cb_result harmonic_on(cb_cl_engine *e, cb_error *err)
{
    cb_mesh cage;
    assert_int_equal(fx_tetra(&cage), CB_OK);
    double p[6] = {0.2, 0.2, 0.2, 0.1, 0.3, 0.2};
    cb_harmonic_options o = {.resolution = 16, .cl_engine = e};
    cb_weights w = {0};
    cb_harmonic_report rep = {0};
    cb_result r = cb_bind_harmonic(&cage, p, 2, &o, &w, &rep, err);
    if (r == CB_OK) assert_int_equal(rep.on_device, 1);
    cb_weights_free(&w);
    cb_mesh_free(&cage);
    return r;
}

/* The harmonic solver's program is the engine's: built on the first solve
 * through the engine's build path (a broken harmonic.cl reports its file
 * and line like the other kernels), kept for the next, and independent of
 * the bind kernels (a broken mvc.cl leaves it working). */
static void the_harmonic_program_is_built_once_by_the_engine(void **state)
{
    cb_error err = {0};
    assert_int_equal(harmonic_on(engine, &err), CB_OK);
    cl_program first = engine->harmonic;
    assert_non_null(first);
    assert_int_equal(harmonic_on(engine, &err), CB_OK);
    assert_ptr_equal(engine->harmonic, first);

    const char *broken[2] = {"harmonic.cl", "mvc.cl"};
    for (int b = 0; b < 2; b++) {
        char dir[] = "/tmp/cb_cl_kernels_XXXXXX";
        write_kernel_dir(dir, broken[b]);
        cb_cl_options o = {0};
        o.kernel_dir = dir;
        cb_cl_engine *e = NULL;
        assert_int_equal(cb_cl_engine_create(&o, &e, &err), CB_OK);
        cb_result r = harmonic_on(e, &err);
        if (b == 0) {
            printf("  %s\n", err.message);
            assert_int_equal(r, CB_ERR_OPENCL);
            assert_non_null(strstr(err.message, "clBuildProgram"));
            assert_non_null(strstr(err.message, "harmonic.cl:"));
            assert_null(e->harmonic);
        } else {
            assert_int_equal(r, CB_OK);
        }
        cb_cl_engine_free(e);
        remove_kernel_dir(dir);
    }
}

static void warming_builds_both_precisions(void **state)
{
    cb_error err = {0};
    assert_int_equal(cb_cl_engine_warm(engine, CB_PREC_FP32, &err), CB_OK);
    if (cb_cl_engine_device(engine)->fp64)
        assert_int_equal(cb_cl_engine_warm(engine, CB_PREC_FP64, &err), CB_OK);
    else
        assert_int_equal(cb_cl_engine_warm(engine, CB_PREC_FP64, &err), CB_ERR_UNSUPPORTED);
}

/* Interior-distance MVC on the device (its MVC kernel, flagged points from
 * cb_mvc_point, then kernels/imvc.cl with the product from the kernel or
 * OpenBLAS) against the CPU path, all else equal: inside, outside and next
 * to the U and the star cage, with each correction. */
static double imvc_diff(cage_fn make, cb_imvc_correction corr, cb_precision prec,
                        int product_kernel, double *worst_out)
{
    cb_mesh cage = {0};
    cb_error err = {0};
    assert_int_equal(make(&cage), CB_OK);
    size_t n = 700;
    double *pts = fx_points_near_cage(&cage, 520, n - 520, 0.1, 17);
    assert_non_null(pts);
    cb_imvc_options o = {0};
    o.correction = corr;
    cb_weights ref = {0}, dev = {0};
    cb_imvc_report rr = {0}, rd = {0};
    assert_int_equal(cb_bind_imvc(&cage, pts, n, &o, &ref, &rr, &err), CB_OK);
    o.cl_engine = engine;
    o.cl_precision = prec;
    cb_result r = cbi_cl_bind_imvc_select(&cage, pts, n, &o, product_kernel, &dev, &rd, &err);
    if (r != CB_OK) fprintf(stderr, "imvc on the device: %s\n", err.message);
    assert_int_equal(r, CB_OK);
    assert_int_equal(dev.ncols, ref.ncols);
    assert_int_equal(dev.method, CB_METHOD_IMVC);
    /* The same points are on the surface (the kernel hands them over). */
    assert_int_equal(rd.surface_points, rr.surface_points);
    assert_true(rr.surface_points > 0);
    /* The rows came back from the device, and the report says so. */
    assert_true(rd.t_transfer > 0);
    assert_true(rr.t_transfer == 0);
    if (prec == CB_PREC_FP64) {
        assert_int_equal(rd.clamped, rr.clamped);
        assert_int_equal(rd.raised, rr.raised);
        assert_true(fabs(rd.err_before_max - rr.err_before_max) <= 1e-9);
        assert_true(fabs(rd.err_after_mean - rr.err_after_mean) <= 1e-9);
        assert_true(fabs(rd.pou_after_max - rr.pou_after_max) <= 1e-9);
    }
    double worst = 0;
    for (size_t i = 0; i < n * ref.ncols; i++) {
        double d = fabs(dev.w[i] - ref.w[i]);
        /* Outside the cage the interior distance comes from (D lambda)_j -
         * lambda^T D lambda / 2 with large lambda of both signs, which
         * cancels: fp32 weight errors grow there by orders of magnitude. */
        if (cb_winding_number(&cage, pts + 3 * (i / ref.ncols)) > 0.5) {
            if (!(d <= worst)) worst = d;
        } else if (!(d <= *worst_out)) {
            *worst_out = d;
        }
    }
    cb_weights_free(&ref);
    cb_weights_free(&dev);
    free(pts);
    cb_mesh_free(&cage);
    return worst;
}

static cb_result star2_fixture(cb_mesh *m)
{
    return fx_star_cage(m, 1, 5);
}

static void imvc_with_device_mvc_matches_the_cpu_imvc(void **state)
{
    (void)state;
    cage_fn cages[] = {fx_ushape, star2_fixture};
    const char *names[] = {"U", "star"};
    cb_imvc_correction corr[] = {CB_IMVC_EXACT, CB_IMVC_NONE, CB_IMVC_THESIS};
    const char *cname[] = {"exact", "no correction", "thesis"};
    int has64 = cb_cl_engine_device(engine)->fp64;
    for (int c = 0; c < 2; c++)
        for (int k = 0; k < 6; k++) {
            double o32 = 0, o64 = 0;
            int pk = k % 2;
            double d32 = imvc_diff(cages[c], corr[k / 2], CB_PREC_FP32, pk, &o32);
            double d64 = has64 ? imvc_diff(cages[c], corr[k / 2], CB_PREC_FP64, pk, &o64) : 0;
            printf("  imvc %s (%s, product %s): max |w_cl - w_cpu| inside fp32 %.3g, fp64 "
                   "%.3g; outside fp32 %.3g, fp64 %.3g\n",
                   names[c], cname[k / 2], pk ? "kernel" : "OpenBLAS", d32, d64, o32, o64);
            assert_true(d64 <= 1e-9);
            assert_true(o64 <= 1e-9);
            /* fp32 inside: measured 3.5e-6 in the U (points 1e-4 diag off a
             * face, just outside the kernel's hand-off band; 6.7e-5 with the
             * thesis correction, whose eps positions carry the fp32 error of
             * the rows), 5.5e-7 in the star; outside is reported, not
             * bounded (see imvc_diff). */
            assert_true(d32 <= 1e-4);
        }
}

/* At rest pose the device's exact correction restores partition of unity
 * and linear precision as the CPU's does (test_imvc.c), in both precisions
 * (the rows are corrected in double where the device has it) and with
 * either product. */
static void imvc_on_the_device_restores_both_identities_at_rest(void **state)
{
    (void)state;
    cage_fn cages[] = {fx_ushape, star2_fixture};
    int has64 = cb_cl_engine_device(engine)->fp64;
    for (int c = 0; c < 2; c++)
        for (int k = 0; k < 4; k++) {
            cb_precision prec = k / 2 ? CB_PREC_FP64 : CB_PREC_FP32;
            if (prec == CB_PREC_FP64 && !has64) continue;
            cb_mesh cage = {0};
            cb_error err = {0};
            assert_int_equal(cages[c](&cage), CB_OK);
            size_t n = 333; /* not a multiple of any block */
            double *pts = fx_points_near_cage(&cage, 300, n - 300, 0.0, 5);
            assert_non_null(pts);
            cb_imvc_options o = {.cl_engine = engine, .cl_precision = prec};
            cb_weights w = {0};
            cb_imvc_report rep = {0};
            assert_int_equal(cbi_cl_bind_imvc_select(&cage, pts, n, &o, k % 2, &w, &rep, &err),
                             CB_OK);
            double diag = cb_mesh_diagonal(&cage), pou = 0, lin = 0;
            for (size_t i = 0; i < n; i++) {
                double sum = 0, e[3] = {0, 0, 0};
                for (size_t j = 0; j < w.ncols; j++) {
                    double x = w.w[i * w.ncols + j];
                    sum += x;
                    for (int d = 0; d < 3; d++) e[d] += x * cage.verts[3 * j + d];
                }
                for (int d = 0; d < 3; d++) e[d] -= pts[3 * i + d];
                pou = fmax(pou, fabs(sum - 1));
                lin = fmax(lin, sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]));
            }
            printf("  imvc on the device (%s, %s): max |sum w - 1| %.3g, max |sum w v - p| "
                   "%.3g diag\n",
                   prec == CB_PREC_FP64 ? "fp64" : "fp32", k % 2 ? "kernel" : "OpenBLAS", pou,
                   lin / diag);
            assert_true(pou < 1e-9);
            assert_true(lin < 1e-9 * diag);
            assert_true(rep.err_after_max < 1e-9 * diag);
            assert_true(rep.pou_after_max < 1e-9);
            assert_true(rep.err_before_max > 1e3 * rep.err_after_max);
            cb_weights_free(&w);
            cb_mesh_free(&cage);
            free(pts);
        }
}

/* A device without doubles corrects its rows in float (ACCT): simulated on
 * this device by an engine that is told it has none before it builds. */
static void imvc_on_a_device_without_doubles_stays_within_fp32_bounds(void **state)
{
    (void)state;
    cb_cl_engine *e = NULL;
    cb_error err = {0};
    assert_int_equal(cb_cl_engine_create(NULL, &e, &err), CB_OK);
    e->info.fp64 = 0;
    cb_mesh cage = {0};
    assert_int_equal(fx_ushape(&cage), CB_OK);
    size_t n = 200;
    double *pts = fx_points_near_cage(&cage, n, 0, 0.0, 3);
    assert_non_null(pts);
    for (int k = 0; k < 2; k++) {
        cb_imvc_options o = {0};
        cb_weights ref = {0}, w = {0};
        cb_imvc_report rep = {0};
        assert_int_equal(cb_bind_imvc(&cage, pts, n, &o, &ref, NULL, &err), CB_OK);
        o.cl_engine = e;
        o.cl_precision = CB_PREC_FP32;
        assert_int_equal(cbi_cl_bind_imvc_select(&cage, pts, n, &o, k, &w, &rep, &err), CB_OK);
        double worst = 0, diag = cb_mesh_diagonal(&cage);
        for (size_t i = 0; i < n * w.ncols; i++) {
            double d = fabs(w.w[i] - ref.w[i]);
            if (cb_winding_number(&cage, pts + 3 * (i / w.ncols)) > 0.5 && !(d <= worst))
                worst = d;
        }
        printf("  imvc fp32 without doubles (%s): max |w_cl - w_cpu| inside %.3g, "
               "|sum w - 1| %.3g, error %.3g diag\n",
               k ? "kernel" : "OpenBLAS", worst, rep.pou_after_max, rep.err_after_max / diag);
        assert_true(worst <= 1e-4);
        assert_true(rep.pou_after_max <= 1e-5);
        assert_true(rep.err_after_max <= 1e-5 * diag);
        cb_weights_free(&ref);
        cb_weights_free(&w);
    }
    free(pts);
    cb_mesh_free(&cage);
    cb_cl_engine_free(e);
}

static int cancel_second(void *user, const char *stage, size_t done, size_t total)
{
    (void)stage;
    (void)done;
    (void)total;
    return ++*(int *)user >= 2;
}

/* The device path refuses what the CPU path refuses, with the same codes;
 * a cancel between chunks and a broken imvc.cl leave no weights, the
 * latter naming its file and line. */
static void imvc_on_the_device_refuses_bad_input_precisely(void **state)
{
    (void)state;
    cb_mesh cage = {0};
    cb_weights w = {0};
    cb_error err = {0};
    assert_int_equal(fx_ushape(&cage), CB_OK);
    size_t n = 5000; /* more than one chunk */
    double *pts = fx_points_near_cage(&cage, n, 0, 0.0, 9);
    assert_non_null(pts);
    cb_imvc_options o = {.cl_engine = engine, .cl_precision = CB_PREC_FP32};
    pts[3 * 17 + 1] = NAN;
    assert_int_equal(cb_bind_imvc(&cage, pts, n, &o, &w, NULL, &err), CB_ERR_NONFINITE);
    assert_non_null(strstr(err.message, "point 17"));
    assert_null(w.w);
    pts[3 * 17 + 1] = 0.5;
    o.correction = (cb_imvc_correction)7;
    assert_int_equal(cb_bind_imvc(&cage, pts, n, &o, &w, NULL, &err), CB_ERR_INVALID);
    o.correction = CB_IMVC_EXACT;
    int calls = 0;
    o.progress = cancel_second;
    o.progress_user = &calls;
    assert_int_equal(cb_bind_imvc(&cage, pts, n, &o, &w, NULL, &err), CB_ERR_CANCELED);
    assert_int_equal(calls, 2);
    assert_null(w.w);
    assert_int_equal(w.npoints, 0);
    o.progress = NULL;
    uint32_t keep = cage.tris[4];
    cage.tris[4] = (uint32_t)cage.nverts;
    assert_int_equal(cb_bind_imvc(&cage, pts, n, &o, &w, NULL, &err), CB_ERR_RANGE);
    assert_null(w.w);
    cage.tris[4] = keep;

    char dir[] = "/tmp/cb_cl_kernels_XXXXXX";
    write_kernel_dir(dir, "imvc.cl");
    cb_cl_options co = {0};
    co.kernel_dir = dir;
    cb_cl_engine *e = NULL;
    assert_int_equal(cb_cl_engine_create(&co, &e, &err), CB_OK);
    o.cl_engine = e;
    assert_int_equal(cb_bind_imvc(&cage, pts, 10, &o, &w, NULL, &err), CB_ERR_OPENCL);
    printf("  %s\n", err.message);
    assert_non_null(strstr(err.message, "imvc.cl:"));
    assert_null(w.w);
    cb_cl_engine_free(e);
    remove_kernel_dir(dir);
    free(pts);
    cb_mesh_free(&cage);
}

/* A box of quads around [-1, 1]^3 with 4 x 4 quads a side, bent (every
 * vertex moved off its face's plane by a smooth bump), and one side made of
 * triangles, so both kinds of face are on the device. */
static void bent_quad_box(cb_mesh *m, int tri_side)
{
    enum { N = 4 };
    char *text = malloc(1 << 16);
    assert_non_null(text);
    size_t len = 0, cap = 1 << 16;
    /* Vertices on the cube surface on an (N+1)^3 lattice, numbered by a
     * table; faces per side. */
    int id[N + 1][N + 1][N + 1];
    int nv = 0;
    for (int i = 0; i <= N; i++)
        for (int j = 0; j <= N; j++)
            for (int k = 0; k <= N; k++) {
                id[i][j][k] = -1;
                if (i && j && k && i < N && j < N && k < N) continue;
                double x = -1 + 2.0 * i / N, y = -1 + 2.0 * j / N, z = -1 + 2.0 * k / N;
                double b = 0.06 * sin(3 * x + 1) * cos(2 * y) * sin(2.5 * z + 0.5);
                id[i][j][k] = ++nv;
                len += (size_t)snprintf(text + len, cap - len, "v %.17g %.17g %.17g\n",
                                        x * (1 + b), y * (1 - b), z * (1 + 0.5 * b));
            }
    /* Side s: axis a fixed at 0 or N; (u, v) the two others, ordered so that
     * the quads face outward. */
    for (int a = 0; a < 3; a++)
        for (int hi = 0; hi < 2; hi++)
            for (int u = 0; u < N; u++)
                for (int v = 0; v < N; v++) {
                    int c[4][3];
                    const int du[4] = {0, 1, 1, 0}, dv[4] = {0, 0, 1, 1};
                    for (int q = 0; q < 4; q++) {
                        int g[3];
                        g[a] = hi ? N : 0;
                        g[(a + 1) % 3] = u + du[q];
                        g[(a + 2) % 3] = v + dv[q];
                        memcpy(c[q], g, sizeof g);
                    }
                    int o[4] = {0, 1, 2, 3};
                    if (!hi) o[1] = 3, o[3] = 1;
                    int f[4];
                    for (int q = 0; q < 4; q++) f[q] = id[c[o[q]][0]][c[o[q]][1]][c[o[q]][2]];
                    if (tri_side && a == 0 && hi)
                        len += (size_t)snprintf(text + len, cap - len,
                                                "f %d %d %d\nf %d %d %d\n", f[0], f[1], f[2],
                                                f[0], f[2], f[3]);
                    else
                        len += (size_t)snprintf(text + len, cap - len, "f %d %d %d %d\n", f[0],
                                                f[1], f[2], f[3]);
                }
    cb_error err;
    assert_int_equal(cb_mesh_read_memory(text, len, CB_FMT_OBJ, "box.obj", NULL, m, &err),
                     CB_OK);
    free(text);
    cb_cage_report rep;
    if (cb_cage_check(m, NULL, &rep, &err) != CB_OK) fail_msg("%s", err.message);
}

static void qmvc_on_the_device_matches_the_reference_in_both_precisions(void **state)
{
    for (int tri_side = 0; tri_side < 2; tri_side++) {
        cb_mesh cage;
        bent_quad_box(&cage, tri_side);
        const size_t n = 1500;
        double *pts = fx_points_near_cage(&cage, 1000, 500, 0.2, 5);
        assert_non_null(pts);
        cb_bind_options o = {.method = CB_METHOD_QMVC};
        cb_weights ref, d64, d32, s32;
        cb_error err;
        assert_int_equal(cb_bind_qmvc(&cage, pts, n, &o, &ref, &err), CB_OK);
        size_t host0 = engine->host_pts;
        assert_int_equal(cbi_cl_bind_qmvc(engine, &cage, pts, n, &o, CB_PREC_FP64, &d64, &err),
                         CB_OK);
        assert_int_equal(cbi_cl_bind_qmvc(engine, &cage, pts, n, &o, CB_PREC_FP32, &d32, &err),
                         CB_OK);
        size_t host = engine->host_pts - host0;
        o.storage = CB_DTYPE_F32;
        assert_int_equal(cbi_cl_bind_qmvc(engine, &cage, pts, n, &o, CB_PREC_FP32, &s32, &err),
                         CB_OK);
        assert_int_equal(d64.method, CB_METHOD_QMVC);
        assert_int_equal(s32.dtype, CB_DTYPE_F32);
        double e64 = 0, e32 = 0, es = 0;
        for (size_t i = 0; i < n * ref.ncols; i++) {
            e64 = fmax(e64, fabs(d64.w[i] - ref.w[i]));
            e32 = fmax(e32, fabs(d32.w[i] - ref.w[i]));
            es = fmax(es, fabs((double)s32.wf[i] - (float)d32.w[i]));
        }
        printf("  qmvc %s: fp64 %.3g, fp32 %.3g against the reference; %zu of %zu points "
               "by the reference\n",
               tri_side ? "quads and triangles" : "quads", e64, e32, host, 2 * n);
        assert_true(e64 <= 1e-10);
        assert_true(e32 <= 1e-5);
        assert_true(es <= 1e-7);
        assert_true(host < n); /* most points on the device */
        cb_weights_free(&ref);
        cb_weights_free(&d64);
        cb_weights_free(&d32);
        cb_weights_free(&s32);
        free(pts);
        cb_mesh_free(&cage);
    }
}

static void qmvc_on_the_device_of_a_triangle_cage_is_mvc(void **state)
{
    cb_mesh cage;
    assert_int_equal(fx_star_cage(&cage, 1, 7), CB_OK);
    double *pts = fx_points_near_cage(&cage, 300, 100, 0.2, 3);
    assert_non_null(pts);
    cb_bind_options q = {.method = CB_METHOD_QMVC}, m = {.method = CB_METHOD_MVC};
    cb_weights a, b;
    cb_error err;
    assert_int_equal(cbi_cl_bind_qmvc(engine, &cage, pts, 400, &q, CB_PREC_FP32, &a, &err),
                     CB_OK);
    assert_int_equal(cb_bind_cl(engine, &cage, pts, 400, &m, CB_PREC_FP32, &b, &err), CB_OK);
    assert_int_equal(a.method, CB_METHOD_QMVC);
    assert_memory_equal(a.w, b.w, 400 * a.ncols * sizeof *a.w);
    cb_weights_free(&a);
    cb_weights_free(&b);
    /* The registry's qmvc with an engine is this bind. */
    cb_method_params mp;
    assert_int_equal(cb_method_params_init(&mp, CB_METHOD_QMVC, &err), CB_OK);
    cb_run_options run = {0};
    run.engine = engine;
    run.precision = CB_PREC_FP32;
    assert_int_equal(cb_bind_method(&cage, pts, 400, &mp, &run, &b, NULL, &err), CB_OK);
    assert_int_equal(b.method, CB_METHOD_QMVC);
    cb_weights_free(&b);
    double bad[3] = {0, INFINITY, 0};
    assert_int_equal(cbi_cl_bind_qmvc(engine, &cage, bad, 1, &q, CB_PREC_FP32, &a, &err),
                     CB_ERR_NONFINITE);
    assert_null(a.w);
    free(pts);
    cb_mesh_free(&cage);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(device_listing_has_at_least_one_device),
        cmocka_unit_test(bad_device_selector_is_a_clear_error),
        cmocka_unit_test(warming_builds_both_precisions),
        cmocka_unit_test(methods_without_a_kernel_are_unsupported),
        cmocka_unit_test(a_broken_kernel_reports_its_file_and_line),
        cmocka_unit_test(the_harmonic_program_is_built_once_by_the_engine),
        cmocka_unit_test(fp64_mvc_matches_the_reference_on_every_fixture),
        cmocka_unit_test(fp64_green_matches_the_reference_on_every_fixture),
        cmocka_unit_test(global_scratch_kernels_match_the_reference),
        cmocka_unit_test(green_rows_match_the_reference_whatever_the_faces_per_block),
        cmocka_unit_test(throughput_probes_run_in_both_precisions),
        cmocka_unit_test(fp64_matches_the_reference_on_a_50k_point_model),
        cmocka_unit_test(fp32_mvc_reproduces_points_within_bounds),
        cmocka_unit_test(fp32_green_reproduces_points_within_bounds),
        cmocka_unit_test(f32_storage_holds_the_f64_storage_rows_rounded),
        cmocka_unit_test(device_deformation_matches_cb_deform),
        cmocka_unit_test(progress_is_reported_between_chunks_and_cancel_frees_everything),
        cmocka_unit_test(imvc_with_device_mvc_matches_the_cpu_imvc),
        cmocka_unit_test(imvc_on_the_device_restores_both_identities_at_rest),
        cmocka_unit_test(imvc_on_a_device_without_doubles_stays_within_fp32_bounds),
        cmocka_unit_test(imvc_on_the_device_refuses_bad_input_precisely),
        cmocka_unit_test(qmvc_on_the_device_matches_the_reference_in_both_precisions),
        cmocka_unit_test(qmvc_on_the_device_of_a_triangle_cage_is_mvc),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
