/* Binding on an OpenCL device: MVC (Ju et al. 2005) and Green coordinates
 * (Lipman et al. 2008) for chunks of points, transposed into the row-major
 * double layout of cb_weights. The kernels handle the regular case only;
 * every point they flag (near a cage vertex, edge or face, with thresholds
 * that depend on the precision) and every Green point outside the cage goes
 * through the fp64 reference, cb_bind_cpu, so the special cases have one
 * implementation. */
#include "cl_internal.h"

#include <math.h>
#include <string.h>

/* Chunk sizing: aim for ~100 ms per chunk; the device buffer of one chunk
 * stays below CHUNK_BYTES. */
#define TARGET_S 0.1
#define CHUNK_BYTES ((size_t)96 << 20)
#define FALLBACK_BLOCK 512
/* Work-items per group, fixed: PoCL compiles one work-group function per
 * local size, so letting the driver pick (it follows the global size) cost
 * a ~0.3 s compile whenever the chunk size changed. Chunk sizes are powers
 * of two times the granularity for the same reason. */
#define LOCAL_SIZE 16

/* Kernel thresholds (see kernels/mvc.cl and kernels/green.cl), in the order
 * of the kernels' REAL arguments. fp64 flags only what is genuinely near the
 * surface or a sliver, and the reference takes those points over; fp32 flags
 * a band where single precision loses its digits. Both were chosen by
 * measuring against the reference in tests/test_cl.c. */
static int pick_thresholds(cb_precision p, int green, double diag, double tol, double t[4])
{
    const double band = p == CB_PREC_FP64 ? 1e-8 : 1e-5; /* x diag */
    t[0] = fmax(tol, band * diag);   /* near a vertex */
    if (green) {
        t[1] = p == CB_PREC_FP64 ? 1e-9 : 1e-6; /* (R - |d|) / |d|: near an edge */
        t[2] = p == CB_PREC_FP64 ? 1e-9 : 1e-5; /* 1 - |Omega| / 2pi: near a face */
        return 3;
    }
    t[1] = fmax(tol, band * diag);   /* near a triangle (in its plane, inside it) */
    /* Slivers: fp64 hands |det| < 1e-6 d0 d1 d2 to the reference (it redoes
     * them in long double; without this, 2.5e-10 differences were measured);
     * fp32 keeps them (its error stays ~5e-7 x diag). None are dropped:
     * dropping even at 1e-4 cost 3e-4 x diag. */
    t[2] = p == CB_PREC_FP64 ? 1e-6 : 0.0;
    t[3] = 0.0;
    return 4;
}

static size_t round_up(size_t x, size_t g)
{
    return (x + g - 1) / g * g;
}

/* Copies chunk points [0, cnt) from the kernels' blocked layout (per block
 * of vw points, rows x vw values) into dst (row-major, ncols per row). */
static void transpose_chunk(const void *buf, int fp64, size_t vw, size_t rows, size_t cnt,
                            size_t ncols, double *dst)
{
    for (size_t i0 = 0; i0 < cnt; i0 += vw) {
        size_t n = cnt - i0 < vw ? cnt - i0 : vw;
        size_t base = i0 * rows;
        double *d = dst + i0 * ncols;
        if (fp64) {
            const double *src = (const double *)buf + base;
            for (size_t v = 0; v < ncols; v++)
                for (size_t l = 0; l < n; l++) d[l * ncols + v] = src[v * vw + l];
        } else {
            const float *src = (const float *)buf + base;
            for (size_t v = 0; v < ncols; v++)
                for (size_t l = 0; l < n; l++) d[l * ncols + v] = (double)src[v * vw + l];
        }
    }
}

static double aux_value(const void *buf, int fp64, size_t vw, size_t rows, size_t row, size_t i)
{
    size_t at = (i / vw) * rows * vw + row * vw + i % vw;
    return fp64 ? ((const double *)buf)[at] : (double)((const float *)buf)[at];
}

/* Recomputes listed rows with the fp64 reference, in blocks so that a
 * cancel is seen. */
static cb_result fallback(const cb_mesh *cage, const double *pts, const size_t *idx,
                          size_t nidx, const cb_bind_options *opt, size_t *done,
                          size_t total, const char *stage, cb_weights *out, cb_error *err)
{
    cb_result rc = CB_OK;
    double *sub = cb_alloc_array(3 * (nidx < FALLBACK_BLOCK ? nidx : FALLBACK_BLOCK),
                                 sizeof *sub);
    if (!sub) return cb_fail(err, CB_ERR_NOMEM, "", 0, -1, "out of memory");
    cb_bind_options o = *opt;
    o.progress = NULL;
    o.progress_user = NULL;
    for (size_t b = 0; b < nidx; b += FALLBACK_BLOCK) {
        size_t n = nidx - b < FALLBACK_BLOCK ? nidx - b : FALLBACK_BLOCK;
        for (size_t i = 0; i < n; i++) memcpy(sub + 3 * i, pts + 3 * idx[b + i], 3 * sizeof *sub);
        cb_weights w = {0};
        rc = cb_bind_cpu(cage, sub, n, &o, &w, err);
        if (rc != CB_OK) break;
        for (size_t i = 0; i < n; i++)
            memcpy(out->w + idx[b + i] * out->ncols, w.w + i * w.ncols,
                   out->ncols * sizeof *out->w);
        cb_weights_free(&w);
        *done += n;
        if (opt->progress && opt->progress(opt->progress_user, stage, *done, total)) {
            rc = cb_fail(err, CB_ERR_CANCELED, "", 0, -1, "%s bind canceled", stage);
            break;
        }
    }
    free(sub);
    return rc;
}

static cb_result check_cage(const cb_mesh *cage, cb_error *err)
{
    if (!cage || !cage->nverts || !cage->ntris || !cage->verts || !cage->tris)
        return cb_fail(err, CB_ERR_INVALID, "", 0, -1, "bind: empty cage");
    if (cage->nverts > UINT32_MAX / 4 || cage->ntris > UINT32_MAX / 16)
        return cb_fail(err, CB_ERR_LIMIT, "", 0, -1, "bind: cage too large for the device");
    for (size_t i = 0; i < 3 * cage->ntris; i++)
        if (cage->tris[i] >= cage->nverts)
            return cb_fail(err, CB_ERR_RANGE, "", 0, -1,
                           "bind: cage triangle %zu uses vertex %u of %zu", i / 3,
                           (unsigned)cage->tris[i], cage->nverts);
    return CB_OK;
}

cb_result cb_bind_cl(cb_cl_engine *e, const cb_mesh *cage, const double *pts, size_t npts,
                     const cb_bind_options *opt, cb_precision prec, cb_weights *out,
                     cb_error *err)
{
    cb_result rc = CB_OK;
    cl_int st;
    cl_mem dcv = NULL, dtri = NULL, dfd = NULL, dpx = NULL, dpy = NULL, dpz = NULL, dw = NULL;
    void *stage_pts = NULL, *host_cage = NULL, *host_fd = NULL;
    size_t *flagged = NULL;
    size_t nflag = 0;
    void *mapped = NULL;

    if (out) memset(out, 0, sizeof *out);
    if (!e || !opt || !out || (npts && !pts))
        return cb_fail(err, CB_ERR_INVALID, "", 0, -1, "bind: NULL argument");
    if (opt->method != CB_METHOD_MVC && opt->method != CB_METHOD_GREEN)
        return cb_fail(err, CB_ERR_UNSUPPORTED, "", 0, -1,
                       "bind: method '%s' is not available on the OpenCL engine (mvc, green)",
                       cb_method_name(opt->method) ? cb_method_name(opt->method) : "none");
    rc = check_cage(cage, err);
    if (rc != CB_OK) return rc;
    for (size_t i = 0; i < 3 * npts; i++)
        if (!isfinite(pts[i]))
            return cb_fail(err, CB_ERR_NONFINITE, "", 0, -1,
                           "bind: point %zu has a non-finite coordinate", i / 3);
    cb_cl_program *cp;
    rc = cb_cl_program_get(e, prec, &cp, err);
    if (rc != CB_OK) return rc;

    const int green = opt->method == CB_METHOD_GREEN;
    const int fp64 = prec == CB_PREC_FP64;
    const size_t rs = fp64 ? sizeof(double) : sizeof(float);
    const size_t nv = cage->nverts, nt = cage->ntris;
    const size_t ncols = nv + (green ? nt : 0), rows = ncols + (green ? 2 : 1);
    const char *stage = green ? "green" : "mvc";
    rc = cb_weights_alloc(out, opt->method, npts, nv, green ? nt : 0);
    if (rc != CB_OK) {
        memset(out, 0, sizeof *out);
        return cb_fail(err, rc, "", 0, -1, "bind: out of memory for %zu x %zu weights", npts,
                       ncols);
    }
    if (npts == 0) return CB_OK;

    double lo[3], hi[3], ctr[3];
    cb_mesh_bbox(cage, lo, hi);
    for (int k = 0; k < 3; k++) ctr[k] = 0.5 * (lo[k] + hi[k]);
    double diag = cb_mesh_diagonal(cage);
    double tol = (opt->tol_rel > 0 ? opt->tol_rel : 1e-10) * diag;
    double th[4];
    int nth = pick_thresholds(prec, green, diag, tol, th);

    /* Cage data in device precision, centred on the cage's box so that
     * fp32 keeps its digits for the differences v - p. */
    host_cage = cb_alloc_array(3 * nv, rs);
    host_fd = green ? cb_alloc_array(16 * nt, rs) : NULL;
    flagged = cb_alloc_array(npts, sizeof *flagged);
    if (!host_cage || (green && !host_fd) || !flagged) {
        rc = cb_fail(err, CB_ERR_NOMEM, "", 0, -1, "bind: out of memory");
        goto cleanup;
    }
    for (size_t i = 0; i < 3 * nv; i++) {
        double x = cage->verts[i] - ctr[i % 3];
        if (fp64) ((double *)host_cage)[i] = x;
        else ((float *)host_cage)[i] = (float)x;
    }
    if (green) {
        const double *V = cage->verts;
        for (size_t t = 0; t < nt; t++) {
            double f[16];
            const double *v[3];
            for (int k = 0; k < 3; k++) v[k] = V + 3 * (size_t)cage->tris[3 * t + k];
            double a[3], b[3], n[3];
            for (int k = 0; k < 3; k++) {
                a[k] = v[1][k] - v[0][k];
                b[k] = v[2][k] - v[0][k];
            }
            n[0] = a[1] * b[2] - a[2] * b[1];
            n[1] = a[2] * b[0] - a[0] * b[2];
            n[2] = a[0] * b[1] - a[1] * b[0];
            double nn = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
            if (!(nn > 0)) {
                rc = cb_fail(err, CB_ERR_CAGE, "", 0, -1, "bind: cage triangle %zu is degenerate",
                             t);
                goto cleanup;
            }
            for (int k = 0; k < 3; k++) f[k] = n[k] / nn;
            f[3] = 0.5 * nn;
            for (int k = 0; k < 3; k++) {
                const double *p1 = v[(k + 1) % 3], *p2 = v[(k + 2) % 3];
                double d[3] = {p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]};
                f[4 + 3 * k] = f[1] * d[2] - f[2] * d[1];
                f[5 + 3 * k] = f[2] * d[0] - f[0] * d[2];
                f[6 + 3 * k] = f[0] * d[1] - f[1] * d[0];
                f[13 + k] = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            }
            for (int k = 0; k < 16; k++) {
                if (fp64) ((double *)host_fd)[16 * t + k] = f[k];
                else ((float *)host_fd)[16 * t + k] = (float)f[k];
            }
        }
    }

    const size_t gran = (size_t)cp->vw * LOCAL_SIZE;
    size_t max_m = CHUNK_BYTES / (rows * rs);
    if (e->info.max_alloc && max_m > e->info.max_alloc / (rows * rs))
        max_m = (size_t)(e->info.max_alloc / (rows * rs));
    max_m = max_m / gran * gran;
    if (max_m < gran) max_m = gran;
    if (max_m > round_up(npts, gran)) max_m = round_up(npts, gran);
    size_t m = opt->chunk ? round_up(opt->chunk, gran) : round_up(4096, gran);
    if (m > max_m) m = max_m;

    const cl_mem_flags ro = CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR;
    dcv = clCreateBuffer(e->ctx, ro, 3 * nv * rs, host_cage, &st);
    CB_CL_ST(st, "clCreateBuffer");
    cl_uint *ht = cb_alloc_array(3 * nt, sizeof *ht);
    if (!ht) {
        rc = cb_fail(err, CB_ERR_NOMEM, "", 0, -1, "bind: out of memory");
        goto cleanup;
    }
    for (size_t i = 0; i < 3 * nt; i++) ht[i] = cage->tris[i];
    dtri = clCreateBuffer(e->ctx, ro, 3 * nt * sizeof *ht, ht, &st);
    free(ht);
    CB_CL_ST(st, "clCreateBuffer");
    if (green) {
        dfd = clCreateBuffer(e->ctx, ro, 16 * nt * rs, host_fd, &st);
        CB_CL_ST(st, "clCreateBuffer");
    }
    dpx = clCreateBuffer(e->ctx, CL_MEM_READ_ONLY, max_m * rs, NULL, &st);
    CB_CL_ST(st, "clCreateBuffer");
    dpy = clCreateBuffer(e->ctx, CL_MEM_READ_ONLY, max_m * rs, NULL, &st);
    CB_CL_ST(st, "clCreateBuffer");
    dpz = clCreateBuffer(e->ctx, CL_MEM_READ_ONLY, max_m * rs, NULL, &st);
    CB_CL_ST(st, "clCreateBuffer");
    dw = clCreateBuffer(e->ctx, CL_MEM_READ_WRITE | CL_MEM_ALLOC_HOST_PTR, rows * max_m * rs,
                        NULL, &st);
    CB_CL_ST(st, "clCreateBuffer");
    stage_pts = cb_alloc_array(3 * max_m, rs);
    if (!stage_pts) {
        rc = cb_fail(err, CB_ERR_NOMEM, "", 0, -1, "bind: out of memory");
        goto cleanup;
    }

    cl_kernel k = cp->k[green ? CB_K_GREEN : CB_K_MVC];
    cl_uint unt = (cl_uint)nt, unv = (cl_uint)nv;
    int a = 0;
    CB_CL(clSetKernelArg(k, a++, sizeof dcv, &dcv));
    CB_CL(clSetKernelArg(k, a++, sizeof dtri, &dtri));
    CB_CL(clSetKernelArg(k, a++, sizeof unt, &unt));
    CB_CL(clSetKernelArg(k, a++, sizeof unv, &unv));
    if (green) CB_CL(clSetKernelArg(k, a++, sizeof dfd, &dfd));
    CB_CL(clSetKernelArg(k, a++, sizeof dpx, &dpx));
    CB_CL(clSetKernelArg(k, a++, sizeof dpy, &dpy));
    CB_CL(clSetKernelArg(k, a++, sizeof dpz, &dpz));
    for (int i = 0; i < nth; i++) {
        if (fp64) {
            CB_CL(clSetKernelArg(k, a++, sizeof(double), &th[i]));
        } else {
            float f = (float)th[i];
            CB_CL(clSetKernelArg(k, a++, sizeof f, &f));
        }
    }
    CB_CL(clSetKernelArg(k, a++, sizeof dw, &dw));

    size_t done = 0, reported = 0;
    while (done < npts) {
        size_t cnt = npts - done < m ? npts - done : m;
        size_t mm = round_up(cnt, gran);
        double t0 = cb_cl_now();
        for (size_t i = 0; i < mm; i++) {
            const double *p = pts + 3 * (done + (i < cnt ? i : cnt - 1));
            for (int c = 0; c < 3; c++) {
                double x = p[c] - ctr[c];
                if (fp64) ((double *)stage_pts)[c * mm + i] = x;
                else ((float *)stage_pts)[c * mm + i] = (float)x;
            }
        }
        CB_CL(clEnqueueWriteBuffer(e->queue, dpx, CL_FALSE, 0, mm * rs, stage_pts, 0, NULL, NULL));
        CB_CL(clEnqueueWriteBuffer(e->queue, dpy, CL_FALSE, 0, mm * rs,
                                   (char *)stage_pts + mm * rs, 0, NULL, NULL));
        CB_CL(clEnqueueWriteBuffer(e->queue, dpz, CL_FALSE, 0, mm * rs,
                                   (char *)stage_pts + 2 * mm * rs, 0, NULL, NULL));
        size_t gsz = mm / cp->vw, lsz = LOCAL_SIZE;
        CB_CL(clEnqueueNDRangeKernel(e->queue, k, 1, NULL, &gsz, &lsz, 0, NULL, NULL));
        mapped = clEnqueueMapBuffer(e->queue, dw, CL_TRUE, CL_MAP_READ, 0, rows * mm * rs, 0,
                                    NULL, NULL, &st);
        CB_CL_ST(st, "clEnqueueMapBuffer");
        double *dst = out->w + done * ncols;
        transpose_chunk(mapped, fp64, cp->vw, rows, cnt, ncols, dst);
        for (size_t i = 0; i < cnt; i++) {
            double *row = dst + i * ncols;
            int bad = aux_value(mapped, fp64, cp->vw, rows, green ? ncols + 1 : ncols, i) != 0;
            if (green && !bad) bad = fabs(aux_value(mapped, fp64, cp->vw, rows, ncols, i)) < 0.5;
            double s = 0, all = 0;
            if (!bad) {
                for (size_t v = 0; v < nv; v++) s += row[v];
                for (size_t v = nv; v < ncols; v++) all += row[v];
                bad = !isfinite(s) || !isfinite(all) || (!green && s == 0);
            }
            if (bad) {
                flagged[nflag++] = done + i;
            } else if (!green) {
                double r = 1.0 / s;
                for (size_t v = 0; v < nv; v++) row[v] *= r;
            }
        }
        CB_CL(clEnqueueUnmapMemObject(e->queue, dw, mapped, 0, NULL, NULL));
        mapped = NULL;
        done += cnt;
        double dt = cb_cl_now() - t0;
        if (!opt->chunk && done < npts && dt > 0) {
            /* Scale the next chunk towards TARGET_S, at most 4x per step. */
            double f = TARGET_S / dt;
            if (f > 4) f = 4;
            if (f < 0.25) f = 0.25;
            size_t want = (size_t)((double)m * f), nm = gran;
            while (nm * 2 <= want && nm * 2 <= max_m) nm *= 2;
            m = nm;
        }
        reported = done - nflag;
        if (opt->progress && opt->progress(opt->progress_user, stage, reported, npts)) {
            rc = cb_fail(err, CB_ERR_CANCELED, "", 0, -1, "%s bind canceled", stage);
            goto cleanup;
        }
    }
    CB_CL(clFinish(e->queue));
    if (nflag) rc = fallback(cage, pts, flagged, nflag, opt, &reported, npts, stage, out, err);

cleanup:
    if (mapped) {
        clEnqueueUnmapMemObject(e->queue, dw, mapped, 0, NULL, NULL);
        clFinish(e->queue);
    }
    cl_mem bufs[] = {dcv, dtri, dfd, dpx, dpy, dpz, dw};
    for (size_t i = 0; i < sizeof bufs / sizeof bufs[0]; i++)
        if (bufs[i]) clReleaseMemObject(bufs[i]);
    free(stage_pts);
    free(host_cage);
    free(host_fd);
    free(flagged);
    if (rc != CB_OK) {
        cb_weights_free(out);
        memset(out, 0, sizeof *out);
    }
    return rc;
}
