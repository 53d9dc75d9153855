/* Quad mean value coordinates on an OpenCL device (kernels/qmvc.cl): the
 * kernel computes each point's unnormalized row in the device's precision,
 * the host normalizes it and restores linear precision in double
 * (cbi_qmvc_finish), and every point the kernel flags (near a vertex, too
 * close to a quad for its largest split, near a triangle's plane) is
 * computed by the fp64 reference, lib/coords/qmvc.c. A cage without quads
 * is MVC's bind. Chunks run one after the other; points go to the kernel
 * as x, y and z rows padded to whole vectors. */
#include "cl/cl_internal.h"
#include "coords/coords_internal.h"

#include <math.h>
#include <string.h>

#define LOCAL_SIZE 16
#define CHUNK_BYTES ((size_t)64 << 20)

static void put(void *a, int fp64, size_t i, double x)
{
    if (fp64)
        ((double *)a)[i] = x;
    else
        ((float *)a)[i] = (float)x;
}

cb_result cbi_cl_bind_qmvc(cb_cl_engine *e, const cb_mesh *cage, const double *pts, size_t npts,
                           const cb_bind_options *opt, cb_precision prec, cb_weights *out,
                           cb_error *err)
{
    cb_result rc = CB_OK;
    cbi_qmvc_cage c;
    memset(&c, 0, sizeof c);
    memset(out, 0, sizeof *out);
    void *hcv = NULL, *hqd = NULL, *hpts = NULL, *hout = NULL; /* hpts: x, y, z rows */
    cl_uint *hqi = NULL, *hti = NULL;
    cl_int *hflag = NULL;
    double *row = NULL;
    cl_mem dcv = NULL, dqd = NULL, dqi = NULL, dti = NULL, dpx = NULL, dpy = NULL, dpz = NULL,
           dout = NULL, dflag = NULL;
    cl_kernel k = NULL;
    cl_int st;
    if (!e || !cage || !opt || (npts && !pts))
        return cbi_err(err, CB_ERR_INVALID, "bind: NULL argument");
    if (!cage->nverts || !cage->ntris || !cage->verts || !cage->tris)
        return cbi_err(err, CB_ERR_INVALID, "bind: empty cage");
    if (cage->nverts > UINT32_MAX / 4 || cage->ntris > UINT32_MAX / 16)
        return cbi_err(err, CB_ERR_LIMIT, "bind: cage too large for the device");
    if (!(opt->tol_rel >= 0 && opt->tol_rel < 1))
        return cbi_err(err, CB_ERR_INVALID,
                       "bind: tol_rel must be in (0, 1), or 0 for the default (got %g)",
                       opt->tol_rel);
    for (size_t i = 0; i < 3 * cage->ntris; i++)
        if (cage->tris[i] >= cage->nverts)
            return cbi_err(err, CB_ERR_RANGE, "bind: cage triangle %zu uses vertex %u of %zu",
                           i / 3, (unsigned)cage->tris[i], cage->nverts);
    for (size_t i = 0; i < 3 * npts; i++)
        if (!isfinite(pts[i]))
            return cbi_err(err, CB_ERR_NONFINITE, "bind: point %zu has a non-finite coordinate",
                           i / 3);
    if (cbi_qmvc_cage_init(&c, cage) != CB_OK)
        return cbi_err(err, CB_ERR_NOMEM, "bind: out of memory");
    if (!c.nq) {
        /* Triangles only: QMVC is MVC. */
        cbi_qmvc_cage_free(&c);
        cb_bind_options o = *opt;
        o.method = CB_METHOD_MVC;
        rc = cb_bind_cl(e, cage, pts, npts, &o, prec, out, err);
        if (rc == CB_OK) out->method = CB_METHOD_QMVC;
        return rc;
    }
    cbi_cl_program *cp = NULL;
    rc = cbi_cl_program_get(e, prec, &cp, err);
    if (rc != CB_OK) goto cleanup;
    const int fp64 = prec == CB_PREC_FP64;
    const size_t rs = fp64 ? sizeof(double) : sizeof(float), nv = cage->nverts;
    const int f32 = !fp64 && opt->storage == CB_DTYPE_F32;
    rc = cb_weights_alloc_as(out, CB_METHOD_QMVC, npts, nv, 0,
                             f32 ? CB_DTYPE_F32 : CB_DTYPE_F64);
    if (rc != CB_OK) {
        memset(out, 0, sizeof *out);
        rc = cbi_err(err, rc, "bind: out of memory for %zu x %zu weights", npts, nv);
        goto cleanup;
    }
    double lo[3], hi[3], ctr[3];
    cb_mesh_bbox(cage, lo, hi);
    for (int i = 0; i < 3; i++) ctr[i] = (lo[i] + hi[i]) / 2;
    const double diag = cb_mesh_diagonal(cage);
    const double tol = (opt->tol_rel > 0 ? opt->tol_rel : 1e-10) * diag;
    /* The reference takes the points within this of a vertex (fp32 loses
     * its digits there) and near a triangle's plane. */
    const double tol_d = fmax(tol, (fp64 ? 1e-8 : 1e-5) * diag);
    const double thin = fp64 ? 1e-3 : 1e-2;

    const size_t vw = cp->vw, gran = vw * LOCAL_SIZE;
    size_t chunk = CHUNK_BYTES / (nv * rs);
    if (chunk > 65536) chunk = 65536;
    if (npts && chunk > npts) chunk = npts;
    chunk = (chunk + gran - 1) / gran * gran;
    hcv = cbi_alloc_array(3 * nv, rs);
    hqd = cbi_alloc_array(24 * c.nq, rs);
    hqi = cbi_alloc_array(4 * c.nq, sizeof *hqi);
    hti = cbi_alloc_array(3 * (c.nt ? c.nt : 1), sizeof *hti);
    hpts = cbi_alloc_array(3 * chunk, rs);
    hout = cbi_alloc_array(chunk * nv, rs);
    hflag = cbi_alloc_array(chunk, sizeof *hflag);
    row = cbi_alloc_array(nv, sizeof *row);
    if (!hcv || !hqd || !hqi || !hti || !hpts || !hout || !hflag || !row) {
        rc = cbi_err(err, CB_ERR_NOMEM, "bind: out of memory");
        goto cleanup;
    }
    for (size_t i = 0; i < 3 * nv; i++) put(hcv, fp64, i, cage->verts[i] - ctr[i % 3]);
    for (size_t q = 0; q < c.nq; q++) {
        const uint32_t *qq = c.quads + 4 * q;
        const double *p[4];
        for (int j = 0; j < 4; j++) p[j] = cage->verts + 3 * (size_t)qq[j];
        double d[24] = {0}, *a = d + 3, *b = d + 6, *cc = d + 9;
        for (int j = 0; j < 3; j++) {
            d[j] = p[0][j] - ctr[j];
            a[j] = p[1][j] - p[0][j];
            b[j] = p[3][j] - p[0][j];
            cc[j] = p[0][j] - p[1][j] + p[2][j] - p[3][j];
        }
        const double *A[3][2] = {{a, b}, {a, cc}, {cc, b}};
        for (int n = 0; n < 3; n++) {
            const double *x = A[n][0], *y = A[n][1];
            double *r = d + 12 + 3 * n;
            r[0] = x[1] * y[2] - x[2] * y[1];
            r[1] = x[2] * y[0] - x[0] * y[2];
            r[2] = x[0] * y[1] - x[1] * y[0];
        }
        double R2 = 0;
        for (int k2 = 0; k2 < 4; k2++) {
            double r2 = 0;
            for (int j = 0; j < 3; j++) {
                double mj = p[0][j] + a[j] / 2 + b[j] / 2 + cc[j] / 4;
                r2 += (p[k2][j] - mj) * (p[k2][j] - mj);
            }
            R2 = fmax(R2, r2);
        }
        d[21] = sqrt(R2);
        for (int j = 0; j < 24; j++) put(hqd, fp64, 24 * q + j, d[j]);
        for (int j = 0; j < 4; j++) hqi[4 * q + j] = qq[j];
    }
    for (size_t t = 0; t < 3 * c.nt; t++) hti[t] = c.tris[t];
    const cl_mem_flags ro = CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR;
    dcv = clCreateBuffer(e->ctx, ro, 3 * nv * rs, hcv, &st);
    CB_CL_ST(st, "clCreateBuffer");
    dqd = clCreateBuffer(e->ctx, ro, 24 * c.nq * rs, hqd, &st);
    CB_CL_ST(st, "clCreateBuffer");
    dqi = clCreateBuffer(e->ctx, ro, 4 * c.nq * sizeof *hqi, hqi, &st);
    CB_CL_ST(st, "clCreateBuffer");
    dti = clCreateBuffer(e->ctx, ro, 3 * (c.nt ? c.nt : 1) * sizeof *hti, hti, &st);
    CB_CL_ST(st, "clCreateBuffer");
    dpx = clCreateBuffer(e->ctx, CL_MEM_READ_ONLY, chunk * rs, NULL, &st);
    CB_CL_ST(st, "clCreateBuffer");
    dpy = clCreateBuffer(e->ctx, CL_MEM_READ_ONLY, chunk * rs, NULL, &st);
    CB_CL_ST(st, "clCreateBuffer");
    dpz = clCreateBuffer(e->ctx, CL_MEM_READ_ONLY, chunk * rs, NULL, &st);
    CB_CL_ST(st, "clCreateBuffer");
    dout = clCreateBuffer(e->ctx, CL_MEM_WRITE_ONLY, chunk * nv * rs, NULL, &st);
    CB_CL_ST(st, "clCreateBuffer");
    dflag = clCreateBuffer(e->ctx, CL_MEM_WRITE_ONLY, chunk * sizeof *hflag, NULL, &st);
    CB_CL_ST(st, "clCreateBuffer");
    k = clCreateKernel(cp->prog, "cb_qmvc_v", &st);
    CB_CL_ST(st, "clCreateKernel");
    cl_uint unv = (cl_uint)nv, unq = (cl_uint)c.nq, unt = (cl_uint)c.nt;
    double targs[2] = {tol_d, thin};
    float targsf[2] = {(float)tol_d, (float)thin};
    CB_CL(clSetKernelArg(k, 0, sizeof dcv, &dcv));
    CB_CL(clSetKernelArg(k, 1, sizeof unv, &unv));
    CB_CL(clSetKernelArg(k, 2, sizeof dqd, &dqd));
    CB_CL(clSetKernelArg(k, 3, sizeof dqi, &dqi));
    CB_CL(clSetKernelArg(k, 4, sizeof unq, &unq));
    CB_CL(clSetKernelArg(k, 5, sizeof dti, &dti));
    CB_CL(clSetKernelArg(k, 6, sizeof unt, &unt));
    CB_CL(clSetKernelArg(k, 7, sizeof dpx, &dpx));
    CB_CL(clSetKernelArg(k, 8, sizeof dpy, &dpy));
    CB_CL(clSetKernelArg(k, 9, sizeof dpz, &dpz));
    CB_CL(clSetKernelArg(k, 11, rs, fp64 ? (void *)&targs[0] : (void *)&targsf[0]));
    CB_CL(clSetKernelArg(k, 12, rs, fp64 ? (void *)&targs[1] : (void *)&targsf[1]));
    CB_CL(clSetKernelArg(k, 13, sizeof dout, &dout));
    CB_CL(clSetKernelArg(k, 14, sizeof dflag, &dflag));
    /* Quadtree depth: a point needs about log2(quad size / distance) levels;
     * fp32 stops where its cancellation in q - x (size / distance ulps)
     * would exceed the 1e-5 it is held to. */
    cl_uint maxd = fp64 ? 20 : 7;
    CB_CL(clSetKernelArg(k, 15, sizeof maxd, &maxd));
    for (size_t start = 0; start < npts; start += chunk) {
        const size_t cnt = npts - start < chunk ? npts - start : chunk;
        const size_t padded = (cnt + gran - 1) / gran * gran;
        for (size_t i = 0; i < padded; i++) {
            const double *x = pts + 3 * (start + (i < cnt ? i : cnt - 1));
            for (int c2 = 0; c2 < 3; c2++) put(hpts, fp64, c2 * chunk + i, x[c2] - ctr[c2]);
        }
        cl_uint ucnt = (cl_uint)cnt;
        CB_CL(clSetKernelArg(k, 10, sizeof ucnt, &ucnt));
        cl_mem dp[3] = {dpx, dpy, dpz};
        for (int c2 = 0; c2 < 3; c2++)
            CB_CL(clEnqueueWriteBuffer(e->queue, dp[c2], CL_FALSE, 0, padded * rs,
                                       (char *)hpts + c2 * chunk * rs, 0, NULL, NULL));
        size_t lsz = LOCAL_SIZE, gsz = padded / vw;
        double t0 = cbi_cl_now();
        CB_CL(clEnqueueNDRangeKernel(e->queue, k, 1, NULL, &gsz, &lsz, 0, NULL, NULL));
        CB_CL(clEnqueueReadBuffer(e->queue, dout, CL_FALSE, 0, padded * nv * rs, hout, 0, NULL,
                                  NULL));
        CB_CL(clEnqueueReadBuffer(e->queue, dflag, CL_TRUE, 0, cnt * sizeof *hflag, hflag, 0,
                                  NULL, NULL));
        e->kernel_s += cbi_cl_now() - t0;
        for (size_t i = 0; i < cnt; i++) {
            const double *x = pts + 3 * (start + i);
            if (hflag[i]) {
                e->host_pts++;
                cbi_qmvc_point(&c, x, tol, row);
            } else {
                const size_t base = (i / vw) * nv * vw + i % vw;
                for (size_t j = 0; j < nv; j++)
                    row[j] = fp64 ? ((double *)hout)[base + j * vw]
                                  : (double)((float *)hout)[base + j * vw];
                cbi_qmvc_finish(&c, x, row);
            }
            if (f32)
                for (size_t j = 0; j < nv; j++) out->wf[(start + i) * nv + j] = (float)row[j];
            else
                memcpy(out->w + (start + i) * nv, row, nv * sizeof *row);
        }
        if (opt->progress && opt->progress(opt->progress_user, "qmvc", start + cnt, npts)) {
            rc = cbi_err(err, CB_ERR_CANCELED,
                         "bind: canceled by the progress callback after %zu of %zu points",
                         start + cnt, npts);
            goto cleanup;
        }
    }
cleanup:
    if (k) clReleaseKernel(k);
    cl_mem bufs[9] = {dcv, dqd, dqi, dti, dpx, dpy, dpz, dout, dflag};
    for (int i = 0; i < 9; i++)
        if (bufs[i]) clReleaseMemObject(bufs[i]);
    free(hcv);
    free(hqd);
    free(hqi);
    free(hti);
    free(hpts);
    free(hout);
    free(hflag);
    free(row);
    cbi_qmvc_cage_free(&c);
    if (rc != CB_OK) cb_weights_free(out);
    return rc;
}
