/* 2D coordinates on an OpenCL device (kernels/plane.cl): the moved
 * positions of points by MVC or Green coordinates, with every point the
 * kernel flags recomputed by the fp64 reference of lib/plane. */
#include "cl/cl_internal.h"

#include <math.h>
#include <string.h>

/* Near-vertex distance (relative to the cage size) and the angle test of
 * the kernel (r r' + dot <= tau r r': within about sqrt(2 tau) radians of
 * an edge), by precision. */
static const double EPS[2] = {1e-9, 1e-4}, TAU[2] = {1e-12, 2e-4};

cb_result cb_map2d_cl(cb_cl_engine *e, cb_precision prec, cb_method2d method,
                      const cb_cage2d *rest, const cb_cage2d *def, const double *pts,
                      size_t npts, double *out, cb_error *err)
{
    cb_result rc = CB_OK;
    if (!e) return cbi_err(err, CB_ERR_INVALID, "no OpenCL engine");
    if (method != CB_2D_MVC && method != CB_2D_GREEN)
        return cbi_err(err, CB_ERR_UNSUPPORTED, "%s has no OpenCL version in 2D",
                       cb_method2d_name(method));
    if (rest->n != def->n || rest->n < 3)
        return cbi_err(err, CB_ERR_MISMATCH, "cages of %zu and %zu vertices", rest->n, def->n);
    if (prec == CB_PREC_FP64 && !e->info.fp64)
        return cbi_err(err, CB_ERR_UNSUPPORTED, "the device has no fp64");
    if (npts > 0xffffffffu || rest->n > 0xffffffffu)
        return cbi_err(err, CB_ERR_LIMIT, "too many points for one kernel call");
    if (!npts) return CB_OK;
    cbi_cl_program *cp = NULL;
    cl_kernel k = NULL;
    cl_mem b[7] = {0};
    void *host = NULL;
    unsigned char *flag = NULL;
    rc = cbi_cl_program_get(e, prec, &cp, err);
    if (rc) return rc;
    size_t n = rest->n, rs = prec == CB_PREC_FP64 ? sizeof(double) : sizeof(float);
    double c[2] = {0, 0}, lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
    for (size_t i = 0; i < n; i++)
        for (int q = 0; q < 2; q++) {
            lo[q] = fmin(lo[q], rest->xy[2 * i + q]);
            hi[q] = fmax(hi[q], rest->xy[2 * i + q]);
        }
    c[0] = 0.5 * (lo[0] + hi[0]);
    c[1] = 0.5 * (lo[1] + hi[1]);
    double scale = hypot(hi[0] - lo[0], hi[1] - lo[1]);
    /* rest, def, scaled normals (3 x 2n), then x and y of the points */
    size_t nh = 6 * n + 2 * npts;
    host = cbi_alloc_array(nh, rs);
    flag = malloc(npts);
    if (!host || !flag) {
        rc = cbi_err(err, CB_ERR_NOMEM, "out of memory");
        goto cleanup;
    }
    double *tmp = cbi_alloc_array(6 * n, sizeof *tmp);
    if (!tmp) {
        rc = cbi_err(err, CB_ERR_NOMEM, "out of memory");
        goto cleanup;
    }
    for (size_t j = 0; j < n; j++) {
        size_t kk = (j + 1) % n;
        for (int q = 0; q < 2; q++) {
            tmp[2 * j + (size_t)q] = rest->xy[2 * j + (size_t)q] - c[q];
            tmp[2 * n + 2 * j + (size_t)q] = def->xy[2 * j + (size_t)q] - c[q];
        }
        double rx = rest->xy[2 * kk] - rest->xy[2 * j],
               ry = rest->xy[2 * kk + 1] - rest->xy[2 * j + 1];
        double dx = def->xy[2 * kk] - def->xy[2 * j],
               dy = def->xy[2 * kk + 1] - def->xy[2 * j + 1];
        double lr = hypot(rx, ry);
        tmp[4 * n + 2 * j] = dy / lr;
        tmp[4 * n + 2 * j + 1] = -dx / lr;
    }
    for (size_t i = 0; i < nh; i++) {
        double v = i < 6 * n          ? tmp[i]
                   : i < 6 * n + npts ? pts[2 * (i - 6 * n)] - c[0]
                                      : pts[2 * (i - 6 * n - npts) + 1] - c[1];
        if (prec == CB_PREC_FP64)
            ((double *)host)[i] = v;
        else
            ((float *)host)[i] = (float)v;
    }
    free(tmp);
    cl_int st;
    const size_t sz[7] = {2 * n * rs, 2 * n * rs, 2 * n * rs, npts * rs,
                          npts * rs,  npts * rs,  npts * rs};
    const size_t off[5] = {0, 2 * n * rs, 4 * n * rs, 6 * n * rs, (6 * n + npts) * rs};
    for (int i = 0; i < 7; i++) {
        b[i] = clCreateBuffer(
            e->ctx, i < 5 ? CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR : CL_MEM_WRITE_ONLY, sz[i],
            i < 5 ? (char *)host + off[i] : NULL, &st);
        CB_CL_ST(st, "clCreateBuffer");
    }
    cl_mem bflag = clCreateBuffer(e->ctx, CL_MEM_WRITE_ONLY, npts, NULL, &st);
    CB_CL_ST(st, "clCreateBuffer");
    k = clCreateKernel(cp->prog, "cb_map2d", &st);
    if (st != CL_SUCCESS) clReleaseMemObject(bflag);
    CB_CL_ST(st, "clCreateKernel(cb_map2d)");
    cl_uint um = (cl_uint)method, un = (cl_uint)n, unp = (cl_uint)npts;
    double eps = EPS[prec] * scale, tau = TAU[prec];
    float epsf = (float)eps, tauf = (float)tau;
    int a = 0;
    st = clSetKernelArg(k, a++, sizeof um, &um);
    st |= clSetKernelArg(k, a++, sizeof un, &un);
    for (int i = 0; i < 3; i++) st |= clSetKernelArg(k, a++, sizeof(cl_mem), &b[i]);
    st |= clSetKernelArg(k, a++, sizeof unp, &unp);
    for (int i = 3; i < 5; i++) st |= clSetKernelArg(k, a++, sizeof(cl_mem), &b[i]);
    st |= prec == CB_PREC_FP64 ? clSetKernelArg(k, a++, sizeof eps, &eps)
                               : clSetKernelArg(k, a++, sizeof epsf, &epsf);
    st |= prec == CB_PREC_FP64 ? clSetKernelArg(k, a++, sizeof tau, &tau)
                               : clSetKernelArg(k, a++, sizeof tauf, &tauf);
    for (int i = 5; i < 7; i++) st |= clSetKernelArg(k, a++, sizeof(cl_mem), &b[i]);
    st |= clSetKernelArg(k, a++, sizeof(cl_mem), &bflag);
    if (st != CL_SUCCESS) clReleaseMemObject(bflag);
    CB_CL_ST(st, "clSetKernelArg(cb_map2d)");
    size_t gsz = npts;
    st = clEnqueueNDRangeKernel(e->queue, k, 1, NULL, &gsz, NULL, 0, NULL, NULL);
    if (st == CL_SUCCESS)
        st = clEnqueueReadBuffer(e->queue, b[5], CL_FALSE, 0, sz[5], (char *)host + off[3], 0,
                                 NULL, NULL);
    if (st == CL_SUCCESS)
        st = clEnqueueReadBuffer(e->queue, b[6], CL_FALSE, 0, sz[6], (char *)host + off[4], 0,
                                 NULL, NULL);
    if (st == CL_SUCCESS)
        st = clEnqueueReadBuffer(e->queue, bflag, CL_TRUE, 0, npts, flag, 0, NULL, NULL);
    clReleaseMemObject(bflag);
    CB_CL_ST(st, "cb_map2d");
    size_t nflag = 0;
    for (size_t i = 0; i < npts; i++) {
        if (flag[i]) {
            nflag++;
            continue;
        }
        const double *h = NULL;
        const float *hf = NULL;
        if (prec == CB_PREC_FP64)
            h = (const double *)host + 6 * n;
        else
            hf = (const float *)host + 6 * n;
        out[2 * i] = (h ? h[i] : hf[i]) + c[0];
        out[2 * i + 1] = (h ? h[npts + i] : hf[npts + i]) + c[1];
    }
    if (nflag) {
        /* the flagged points, by the fp64 reference, a few at a time */
        double *w = cbi_alloc_array(2 * n, sizeof *w);
        if (!w) {
            rc = cbi_err(err, CB_ERR_NOMEM, "out of memory");
            goto cleanup;
        }
        for (size_t i = 0; i < npts && !rc; i++) {
            if (!flag[i]) continue;
            if (method == CB_2D_GREEN) {
                rc = cb_green2d(rest, pts + 2 * i, 1, w, w + n, err);
                if (!rc) rc = cb_green2d_apply(rest, def, w, w + n, 1, out + 2 * i, err);
            } else {
                rc = cb_mvc2d(rest, pts + 2 * i, 1, w, err);
                out[2 * i] = out[2 * i + 1] = 0;
                for (size_t v = 0; !rc && v < n; v++) {
                    out[2 * i] += w[v] * def->xy[2 * v];
                    out[2 * i + 1] += w[v] * def->xy[2 * v + 1];
                }
            }
        }
        free(w);
    }
cleanup:
    if (k) clReleaseKernel(k);
    for (int i = 0; i < 7; i++)
        if (b[i]) clReleaseMemObject(b[i]);
    free(host);
    free(flag);
    return rc;
}

cb_result cb_map2d_cl_fn(void *user, cb_method2d method, const cb_cage2d *rest,
                         const cb_cage2d *def, const double *pts, size_t npts, double *out,
                         cb_error *err)
{
    const cb_map2d_cl_ctx *c = user;
    return cb_map2d_cl(c->engine, c->precision, method, rest, def, pts, npts, out, err);
}
