/* OpenCL side of the harmonic-coordinates solver: the solver steps of
 * cbi_hm_ops (red-black smoothing half sweep, residual restriction,
 * prolongation, residual norm, Jacobi sweep, coarsest-level transfer) as
 * kernels of kernels/harmonic.cl on the level arrays of a cbi_hm_problem;
 * lib/coords/harmonic.c keeps classification, boundary values, the V-cycle driver
 * (it sweeps the tiny coarsest level on the host) and sampling. The kernels
 * (float whatever REAL is) are a program of their own, built once per
 * engine and owned by it (cbi_cl_harmonic_program). All steps are enqueued
 * without waiting; a V-cycle blocks twice, for the coarsest level's
 * right-hand side and for the residual norm. Reductions (largest change, residual norm) run
 * in two steps: per work-item values, then chunked sums on the device, and
 * the last few thousand partial sums in double on the host.
 *
 * The public cb_bind_harmonic lives here rather than in lib/coords: it hands
 * these steps, as a cbi_hm_device, to the solver in harmonic.c (none when
 * the options carry no engine), and only this layer may see both the engine
 * and lib/coords. */
#include "coords/harmonic_internal.h"

#include "cl/cl_internal.h"

#include <stdlib.h>

enum { HK_SMOOTH, HK_RESID, HK_RESTRICT, HK_PROLONG, HK_JACOBI, HK_REDUCE, HK_COUNT };
static const char *const hk_names[HK_COUNT] = {"harm_smooth",  "harm_resid",  "harm_restrict",
                                               "harm_prolong", "harm_jacobi", "harm_reduce"};
#define REDUCE_CHUNK 256u

typedef struct hm_cl {
    cb_cl_engine *e;
    cbi_hm_problem *p;
    cl_program prog; /* the engine's */
    cl_kernel k[HK_COUNT];
    cl_mem u[CB_HM_MAX_LEVELS], f[CB_HM_MAX_LEVELS], nb[CB_HM_MAX_LEVELS];
    cl_mem child[CB_HM_MAX_LEVELS], pro[CB_HM_MAX_LEVELS];
    cl_mem u2, part, part2, red, dummy, r;
    cl_mem diag;     /* level 0's diagonal (sub-cell boundary), else NULL */
    size_t part_n;   /* floats in part / part2 */
    float *red_host; /* part_n / REDUCE_CHUNK + 1 */
    cl_uint cp16;
    size_t lwy; /* cells per work-group (dimension 1); 0: runtime's choice */
} hm_cl;

static void release_all(hm_cl *c)
{
    for (int i = 0; i < HK_COUNT; i++)
        if (c->k[i]) clReleaseKernel(c->k[i]);
    for (int l = 0; l < CB_HM_MAX_LEVELS; l++) {
        cl_mem *m[5] = {&c->u[l], &c->f[l], &c->nb[l], &c->child[l], &c->pro[l]};
        for (int j = 0; j < 5; j++)
            if (*m[j]) clReleaseMemObject(*m[j]);
    }
    cl_mem extra[7] = {c->u2, c->part, c->part2, c->red, c->dummy, c->r, c->diag};
    for (int j = 0; j < 7; j++)
        if (extra[j]) clReleaseMemObject(extra[j]);
    free(c->red_host);
    free(c);
}

/* A device buffer of bytes (at least 64: OpenCL refuses empty buffers),
 * initialised from host when non-NULL. */
static cb_result make_buf(hm_cl *c, size_t bytes, const void *host, cl_mem *out, cb_error *err)
{
    cb_result rc = CB_OK;
    cl_int st;
    size_t n = bytes < 64 ? 64 : bytes;
    *out = clCreateBuffer(c->e->ctx, CL_MEM_READ_WRITE, n, NULL, &st);
    CB_CL_ST(st, "clCreateBuffer");
    if (host && bytes)
        CB_CL(clEnqueueWriteBuffer(c->e->queue, *out, CL_FALSE, 0, bytes, host, 0, NULL, NULL));
cleanup:
    return rc;
}

static cb_result zero_buf(hm_cl *c, cl_mem m, size_t bytes, cb_error *err)
{
    cb_result rc = CB_OK;
    const float zero = 0.0f;
    if (bytes)
        CB_CL(clEnqueueFillBuffer(c->e->queue, m, &zero, sizeof zero, 0, bytes, 0, NULL, NULL));
cleanup:
    return rc;
}

/* Runs kernel k over count cells (all cp/16 groups of each). */
static cb_result launch(hm_cl *c, int k, size_t count, cb_error *err)
{
    cb_result rc = CB_OK;
    if (!count) return CB_OK;
    size_t gws[2] = {c->cp16, count}, lws[2] = {c->cp16, c->lwy};
    if (c->lwy) gws[1] = (count + c->lwy - 1) / c->lwy * c->lwy;
    CB_CL(clEnqueueNDRangeKernel(c->e->queue, c->k[k], 2, NULL, gws, c->lwy ? lws : NULL, 0,
                                 NULL, NULL));
cleanup:
    return rc;
}

#define ARG(kern, i, v) CB_CL(clSetKernelArg(c->k[kern], i, sizeof(v), &(v)))

/* Sum (op 0) or max (op 1) of the first n floats of buf. */
static cb_result reduce(hm_cl *c, cl_mem buf, size_t n, int op, double *out, cb_error *err)
{
    cb_result rc = CB_OK;
    cl_uint nn = (cl_uint)n, chunk = REDUCE_CHUNK,
            nout = (cl_uint)((n + REDUCE_CHUNK - 1) / REDUCE_CHUNK);
    cl_int cop = op;
    *out = 0;
    if (!n) return CB_OK;
    ARG(HK_REDUCE, 0, buf);
    ARG(HK_REDUCE, 1, nn);
    ARG(HK_REDUCE, 2, chunk);
    ARG(HK_REDUCE, 3, cop);
    ARG(HK_REDUCE, 4, c->red);
    ARG(HK_REDUCE, 5, nout);
    size_t gws = (nout + 63) / 64 * 64;
    CB_CL(clEnqueueNDRangeKernel(c->e->queue, c->k[HK_REDUCE], 1, NULL, &gws, NULL, 0, NULL,
                                 NULL));
    CB_CL(clEnqueueReadBuffer(c->e->queue, c->red, CL_TRUE, 0, nout * sizeof(float),
                              c->red_host, 0, NULL, NULL));
    double s = 0;
    for (size_t i = 0; i < nout; i++) {
        double v = c->red_host[i];
        s = op ? (v > s ? v : s) : s + v;
    }
    *out = s;
cleanup:
    return rc;
}

static cb_result cl_begin(void *engine, cbi_hm_problem *prob, int jacobi, void **ctx,
                          cb_error *err)
{
    cb_result rc = CB_OK;
    cb_cl_engine *e = engine;
    cl_int st;
    *ctx = NULL;
    hm_cl *c = calloc(1, sizeof *c);
    if (!c) return cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory");
    c->e = e;
    c->p = prob;
    c->cp16 = (cl_uint)(prob->cp / 16);
    if ((rc = cbi_cl_harmonic_program(e, &c->prog, err)) != CB_OK) goto cleanup;
    size_t wgmax = 256;
    for (int k = 0; k < HK_COUNT; k++) {
        c->k[k] = clCreateKernel(c->prog, hk_names[k], &st);
        CB_CL_ST(st, "clCreateKernel");
        size_t w = 0;
        CB_CL(clGetKernelWorkGroupInfo(c->k[k], e->device, CL_KERNEL_WORK_GROUP_SIZE, sizeof w,
                                       &w, NULL));
        if (w < wgmax) wgmax = w;
    }
    /* Work-groups of about 256 work-items, a whole number of cells each:
     * contiguous memory per group. */
    c->lwy = c->cp16 <= wgmax ? wgmax / c->cp16 : 0;
    if (c->lwy > 64) c->lwy = 64;
    const size_t cp = prob->cp;
    for (int l = 0; l < prob->nlev; l++) {
        const cbi_hm_level *L = &prob->lev[l];
        if ((rc = make_buf(c, L->nslots * cp * sizeof(float), L->u, &c->u[l], err)) != CB_OK)
            goto cleanup;
        if ((rc = make_buf(c, 6 * L->nunk * sizeof(int32_t), L->nb, &c->nb[l], err)) != CB_OK)
            goto cleanup;
        if (l && (rc = make_buf(c, L->nunk * cp * sizeof(float), NULL, &c->f[l], err)) != CB_OK)
            goto cleanup;
        if (l && (rc = make_buf(c, 8 * L->nunk * sizeof(int32_t), L->child, &c->child[l],
                                err)) != CB_OK)
            goto cleanup;
        if (l < prob->nlev - 1 &&
            (rc = make_buf(c, 8 * L->nunk * sizeof(int32_t), L->pro, &c->pro[l], err)) != CB_OK)
            goto cleanup;
    }
    c->part_n = prob->lev[0].nunk * c->cp16;
    /* red residuals of the largest level (coarse levels have fewer) */
    if ((rc = make_buf(c, prob->lev[0].nred * cp * sizeof(float), NULL, &c->r, err)) != CB_OK)
        goto cleanup;
    if ((rc = make_buf(c, c->part_n * sizeof(float), NULL, &c->part, err)) != CB_OK)
        goto cleanup;
    if ((rc = make_buf(c, (c->part_n / REDUCE_CHUNK + 1) * sizeof(float), NULL, &c->red,
                       err)) != CB_OK)
        goto cleanup;
    if ((rc = make_buf(c, 64, NULL, &c->dummy, err)) != CB_OK) goto cleanup;
    if (prob->lev[0].diag && (rc = make_buf(c, prob->lev[0].nunk * sizeof(float),
                                            prob->lev[0].diag, &c->diag, err)) != CB_OK)
        goto cleanup;
    c->red_host = malloc((c->part_n / REDUCE_CHUNK + 1) * sizeof(float));
    if (!c->red_host) {
        rc = cbi_err(err, CB_ERR_NOMEM, "harmonic: out of memory");
        goto cleanup;
    }
    if (jacobi) {
        const size_t bytes = prob->lev[0].nslots * cp * sizeof(float);
        if ((rc = make_buf(c, bytes, NULL, &c->u2, err)) != CB_OK) goto cleanup;
        CB_CL(clEnqueueCopyBuffer(e->queue, c->u[0], c->u2, 0, 0, bytes, 0, NULL, NULL));
        if ((rc = make_buf(c, c->part_n * sizeof(float), NULL, &c->part2, err)) != CB_OK)
            goto cleanup;
    }
    CB_CL(clFinish(e->queue));
    *ctx = c;
    c = NULL;
cleanup:
    if (c) release_all(c);
    return rc;
}

static cb_result cl_end(void *ctx, cbi_hm_problem *prob, int download, cb_error *err)
{
    cb_result rc = CB_OK;
    hm_cl *c = ctx;
    if (!c) return CB_OK;
    if (download)
        CB_CL(clEnqueueReadBuffer(c->e->queue, c->u[0], CL_TRUE, 0,
                                  prob->lev[0].nslots * prob->cp * sizeof(float),
                                  prob->lev[0].u, 0, NULL, NULL));
cleanup:
    clFinish(c->e->queue);
    release_all(c);
    return rc;
}

static cb_result cl_smooth(void *ctx, int level, int colour, float omega, float *maxc,
                           cb_error *err)
{
    cb_result rc = CB_OK;
    hm_cl *c = ctx;
    const cbi_hm_level *L = &c->p->lev[level];
    cl_uint first = (cl_uint)(colour ? L->nred : 0);
    cl_uint count = (cl_uint)(colour ? L->nunk - L->nred : L->nred);
    cl_int has_f = level > 0, want = maxc != NULL;
    cl_mem f = level ? c->f[level] : c->dummy;
    ARG(HK_SMOOTH, 0, c->u[level]);
    ARG(HK_SMOOTH, 1, f);
    ARG(HK_SMOOTH, 2, has_f);
    ARG(HK_SMOOTH, 3, c->nb[level]);
    ARG(HK_SMOOTH, 4, first);
    ARG(HK_SMOOTH, 5, count);
    ARG(HK_SMOOTH, 6, c->cp16);
    ARG(HK_SMOOTH, 7, omega);
    ARG(HK_SMOOTH, 8, want);
    ARG(HK_SMOOTH, 9, c->part);
    cl_int has_diag = level == 0 && c->diag;
    cl_mem diag = has_diag ? c->diag : c->dummy;
    ARG(HK_SMOOTH, 10, diag);
    ARG(HK_SMOOTH, 11, has_diag);
    if ((rc = launch(c, HK_SMOOTH, count, err)) != CB_OK) goto cleanup;
    if (maxc) {
        double m;
        if ((rc = reduce(c, c->part, (size_t)count * c->cp16, 1, &m, err)) != CB_OK)
            goto cleanup;
        *maxc = (float)m;
    }
cleanup:
    return rc;
}

/* Residual of unknowns first + [0, count) of a level: into c->r (store_r)
 * and/or per work-item squares into c->part (want_part). */
static cb_result cl_resid(hm_cl *c, int level, size_t first, size_t count, int store_r,
                          int want_part, cb_error *err)
{
    cb_result rc = CB_OK;
    cl_uint n = (cl_uint)count, f0 = (cl_uint)first;
    cl_int has_f = level > 0, sr = store_r, wp = want_part;
    cl_mem f = level ? c->f[level] : c->dummy;
    ARG(HK_RESID, 0, c->u[level]);
    ARG(HK_RESID, 1, f);
    ARG(HK_RESID, 2, has_f);
    ARG(HK_RESID, 3, c->nb[level]);
    ARG(HK_RESID, 4, f0);
    ARG(HK_RESID, 5, n);
    ARG(HK_RESID, 6, c->cp16);
    ARG(HK_RESID, 7, sr);
    ARG(HK_RESID, 8, c->r);
    ARG(HK_RESID, 9, wp);
    ARG(HK_RESID, 10, c->part);
    cl_int has_diag = level == 0 && c->diag;
    cl_mem diag = has_diag ? c->diag : c->dummy;
    ARG(HK_RESID, 11, diag);
    ARG(HK_RESID, 12, has_diag);
    rc = launch(c, HK_RESID, count, err);
cleanup:
    return rc;
}

static cb_result cl_restrict(void *ctx, int level, cb_error *err)
{
    cb_result rc = CB_OK;
    hm_cl *c = ctx;
    const cbi_hm_level *L = &c->p->lev[level + 1];
    cl_uint count = (cl_uint)L->nunk;
    if ((rc = zero_buf(c, c->u[level + 1], L->nslots * c->p->cp * sizeof(float), err)) != CB_OK)
        goto cleanup;
    if ((rc = cl_resid(c, level, 0, c->p->lev[level].nred, 1, 0, err)) != CB_OK) goto cleanup;
    ARG(HK_RESTRICT, 0, c->r);
    ARG(HK_RESTRICT, 1, c->child[level + 1]);
    ARG(HK_RESTRICT, 2, count);
    ARG(HK_RESTRICT, 3, c->cp16);
    ARG(HK_RESTRICT, 4, c->f[level + 1]);
    rc = launch(c, HK_RESTRICT, count, err);
cleanup:
    return rc;
}

static cb_result cl_prolong(void *ctx, int level, cb_error *err)
{
    cb_result rc = CB_OK;
    hm_cl *c = ctx;
    const cbi_hm_level *L = &c->p->lev[level];
    cl_uint first = (cl_uint)L->nred, count = (cl_uint)(L->nunk - L->nred);
    ARG(HK_PROLONG, 0, c->u[level]);
    ARG(HK_PROLONG, 1, c->pro[level]);
    ARG(HK_PROLONG, 2, c->u[level + 1]);
    ARG(HK_PROLONG, 3, first);
    ARG(HK_PROLONG, 4, count);
    ARG(HK_PROLONG, 5, c->cp16);
    rc = launch(c, HK_PROLONG, count, err);
cleanup:
    return rc;
}

static cb_result cl_norm2(void *ctx, int red_only, double *r2, cb_error *err)
{
    cb_result rc = CB_OK;
    hm_cl *c = ctx;
    const cbi_hm_level *L = &c->p->lev[0];
    size_t count = red_only ? L->nred : L->nunk;
    if ((rc = cl_resid(c, 0, 0, count, 0, 1, err)) != CB_OK) goto cleanup;
    rc = reduce(c, c->part, count * c->cp16, 0, r2, err);
cleanup:
    return rc;
}

/* The coarsest level's f to the host (blocking: the host sweeps it next),
 * or its u back (not blocking: the host array is next written after the
 * following cycle's blocking read, which the in-order queue orders after
 * this write). */
static cb_result cl_sync_level(void *ctx, int level, int to_host, cb_error *err)
{
    cb_result rc = CB_OK;
    hm_cl *c = ctx;
    cbi_hm_level *L = &c->p->lev[level];
    const size_t cp = c->p->cp;
    if (to_host)
        CB_CL(clEnqueueReadBuffer(c->e->queue, c->f[level], CL_TRUE, 0,
                                  L->nunk * cp * sizeof(float), L->f, 0, NULL, NULL));
    else
        CB_CL(clEnqueueWriteBuffer(c->e->queue, c->u[level], CL_FALSE, 0,
                                   L->nslots * cp * sizeof(float), L->u, 0, NULL, NULL));
cleanup:
    return rc;
}

static cb_result cl_jacobi(void *ctx, double *r2, float *maxc, cb_error *err)
{
    cb_result rc = CB_OK;
    hm_cl *c = ctx;
    cl_uint count = (cl_uint)c->p->lev[0].nunk;
    double s = 0, m = 0;
    ARG(HK_JACOBI, 0, c->u[0]);
    ARG(HK_JACOBI, 1, c->u2);
    ARG(HK_JACOBI, 2, c->nb[0]);
    ARG(HK_JACOBI, 3, count);
    ARG(HK_JACOBI, 4, c->cp16);
    ARG(HK_JACOBI, 5, c->part);
    ARG(HK_JACOBI, 6, c->part2);
    cl_int has_diag = c->diag != NULL;
    cl_mem diag = has_diag ? c->diag : c->dummy;
    ARG(HK_JACOBI, 7, diag);
    ARG(HK_JACOBI, 8, has_diag);
    if ((rc = launch(c, HK_JACOBI, count, err)) != CB_OK) goto cleanup;
    if ((rc = reduce(c, c->part, c->part_n, 1, &m, err)) != CB_OK) goto cleanup;
    if ((rc = reduce(c, c->part2, c->part_n, 0, &s, err)) != CB_OK) goto cleanup;
    /* swap: the fixed slots are identical in both arrays */
    cl_mem t = c->u[0];
    c->u[0] = c->u2;
    c->u2 = t;
    /* residual of the old iterate = 6 (new - old), or diag (new - old) */
    *r2 = (c->diag ? 1.0 : 36.0) * s;
    *maxc = (float)m;
cleanup:
    return rc;
}

static const cbi_hm_ops cl_ops = {cl_smooth, cl_restrict, cl_prolong,
                                  cl_norm2,  cl_jacobi,   cl_sync_level};

cb_result cb_bind_harmonic(const cb_mesh *cage, const double *pts, size_t npts,
                           const cb_harmonic_options *opt, cb_weights *out,
                           cb_harmonic_report *rep, cb_error *err)
{
    cbi_hm_device dev = {opt ? opt->cl_engine : NULL, &cl_ops, cl_begin, cl_end};
    return cbi_bind_harmonic(cage, pts, npts, opt, dev.dev ? &dev : NULL, out, rep, err);
}
