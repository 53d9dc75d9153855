/* Binding on an OpenCL device: MVC (Ju et al. 2005) and Green coordinates
 * (Lipman et al. 2008) for chunks of points, two chunks in flight: the
 * device computes chunk k + 1 while the host finishes chunk k (its flagged
 * and exterior points, and for a streamed bind the quality figures and the
 * sink). The kernels write the final row-major rows themselves (normalized
 * for MVC), into a CL_MEM_USE_HOST_PTR buffer over out->w (fp64) or out->wf
 * (fp32 stored as floats), or over a chunk buffer of the slot for a
 * streamed bind, so on a CPU device nothing is copied or transposed by the
 * host (that took 40-50% of each chunk). They
 * handle the regular case only; every point they flag (near a cage vertex,
 * edge or face, with thresholds that depend on the precision) goes through
 * the fp64 reference, cb_bind_cpu, so the special cases have one
 * implementation. Green points outside the cage keep the device's raw
 * coordinates and get Lipman's extension across the nearest face on the
 * host, exactly as lib/coords/bind_cpu.c does. cbi_cl_mvc_unnormalized runs the MVC
 * kernel in its raw mode (rows not normalized, flagged rows left to the
 * caller) for interior-distance MVC (lib/cl/cl_imvc.c). */
#include "cl/cl_internal.h"
#include "cl/cl_stream.h"
#include "coords/stream_internal.h"
#include "geom/geom.h"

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
/* Largest chunk for the local-scratch kernels (whose memory does not grow
 * with the chunk). */
#define MAX_CHUNK_PTS ((size_t)1 << 16)

/* Kernel thresholds (see kernels/mvc.cl and kernels/green.cl), in the order
 * of the kernels' REAL arguments. fp64 flags only what is genuinely near the
 * surface or a sliver, and the reference takes those points over; fp32 flags
 * a band where single precision loses its digits. Both were chosen by
 * measuring against the reference in tests/test_cl.c. */
static int pick_thresholds(cb_precision p, int green, double diag, double tol, double t[4])
{
    const double band = p == CB_PREC_FP64 ? 1e-8 : 1e-5; /* x diag */
    t[0] = fmax(tol, band * diag);                       /* near a vertex */
    if (green) {
        t[1] = p == CB_PREC_FP64 ? 1e-9 : 1e-6; /* (R - |d|) / |d|: near an edge */
        t[2] = p == CB_PREC_FP64 ? 1e-9 : 1e-5; /* 1 - |Omega| / 2pi: near a face */
        return 3;
    }
    t[1] = fmax(tol, band * diag); /* near a triangle (in its plane, inside it) */
    /* Near a plane: m . X_k / det loses about eps d / h (h = |det| / |N| the
     * plane distance, d = min_k d_k), so fp64 hands h < 1e-5 d to the
     * reference (measured worst 4e-12 in tests/test_cl.c; 3e-11 at 1e-6,
     * 2.5e-10 with no test). fp32 keeps them (its error stays ~5e-7 x
     * diag). The earlier |det| < 1e-6 d0 d1 d2 was not scale-free: on the
     * 2000-triangle bench cage it sent 7.4% of the points to the reference
     * (0.9 s of 2.1); this sends 1.5%. lib/coords/mvc.c's own long-double switch
     * (h < 1e-3 d) would send 93%. */
    t[2] = p == CB_PREC_FP64 ? 1e-5 : 0.0;
    return 3;
}

static size_t round_up(size_t x, size_t g)
{
    return (x + g - 1) / g * g;
}

/* Recomputes the listed rows of a chunk (indices into it) with the fp64
 * reference, into dst (count x ncols, floats when f32). */
static cb_result fallback(const cb_mesh *cage, const double *pts, const size_t *idx,
                          size_t nidx, const cb_bind_options *opt, int f32, void *dst,
                          size_t ncols, cb_error *err)
{
    cb_result rc = CB_OK;
    double *sub = cbi_alloc_array(3 * (nidx < FALLBACK_BLOCK ? nidx : FALLBACK_BLOCK),
                                  sizeof *sub);
    if (!sub) return cbi_err(err, CB_ERR_NOMEM, "out of memory");
    cb_bind_options o = *opt;
    o.progress = NULL;
    o.progress_user = NULL;
    for (size_t b = 0; b < nidx; b += FALLBACK_BLOCK) {
        size_t n = nidx - b < FALLBACK_BLOCK ? nidx - b : FALLBACK_BLOCK;
        for (size_t i = 0; i < n; i++)
            memcpy(sub + 3 * i, pts + 3 * idx[b + i], 3 * sizeof *sub);
        cb_weights w = {0};
        rc = cb_bind_cpu(cage, sub, n, &o, &w, err);
        if (rc != CB_OK) break;
        for (size_t i = 0; i < n; i++) {
            const double *src = w.w + i * w.ncols;
            if (f32) {
                float *d = (float *)dst + idx[b + i] * ncols;
                for (size_t j = 0; j < ncols; j++) d[j] = (float)src[j];
            } else {
                memcpy((double *)dst + idx[b + i] * ncols, src, ncols * sizeof(double));
            }
        }
        cb_weights_free(&w);
    }
    free(sub);
    return rc;
}

static cb_result check_cage(const cb_mesh *cage, cb_error *err)
{
    if (!cage || !cage->nverts || !cage->ntris || !cage->verts || !cage->tris)
        return cbi_err(err, CB_ERR_INVALID, "bind: empty cage");
    if (cage->nverts > UINT32_MAX / 4 || cage->ntris > UINT32_MAX / 16)
        return cbi_err(err, CB_ERR_LIMIT, "bind: cage too large for the device");
    for (size_t i = 0; i < 3 * cage->ntris; i++)
        if (cage->tris[i] >= cage->nverts)
            return cbi_err(err, CB_ERR_RANGE, "bind: cage triangle %zu uses vertex %u of %zu",
                           i / 3, (unsigned)cage->tris[i], cage->nverts);
    return CB_OK;
}

/* The bind kernels' schedule (kernels/mvc.cl, green.cl): per triangle its vertices, a
 * bit per corner that is the vertex's first use, and per edge (opposite
 * corner k, from v_{k+1} to v_{k+2}) slot << 2 | flip << 1 | first. An
 * edge's data lives in a slot from its first use to its last; slots are
 * recycled after that, so tm[8 nt] (the slot count) stays near the size of
 * the front of the triangle order, not the edge count. */
static cb_result bind_schedule(const cb_mesh *cage, cl_uint *tm, cb_error *err)
{
    const size_t nt = cage->ntris, nu = 3 * nt;
    cb_result rc = CB_OK;
    cbi_edges E;
    uint32_t *last = cbi_alloc_array(nu, sizeof *last); /* per use: last triangle of its edge */
    uint32_t *group = cbi_alloc_array(nu, sizeof *group); /* per use (t, k): first use index */
    uint32_t *slot = cbi_alloc_array(nu, sizeof *slot);   /* per group head: its slot */
    uint32_t *freel = cbi_alloc_array(nu, sizeof *freel);
    unsigned char *seen = calloc(cage->nverts, 1);
    cb_result er = cbi_edges_build(&E, cage->tris, nt, 0);
    if (!last || !group || !slot || !freel || !seen || er != CB_OK) {
        rc = cbi_err(err, CB_ERR_NOMEM, "bind: out of memory");
        goto cleanup;
    }
    /* group[] maps every use to its edge's first use; last[] to its last
     * triangle. */
    for (size_t i = 0; i < E.ne; i++) {
        const uint32_t *u = E.use + E.start[i];
        size_t c = cbi_edge_nuses(&E, i);
        for (size_t q = 0; q < c; q++) {
            group[u[q]] = u[0];
            last[u[q]] = u[c - 1] / 3;
        }
    }
    size_t nfree = 0, nslots = 0;
    for (size_t t = 0; t < nt; t++) {
        cl_uint *m = tm + 8 * t, first = 0;
        for (int k = 0; k < 3; k++) {
            uint32_t v = cage->tris[3 * t + k];
            m[k] = v;
            if (!seen[v]) first |= 1u << k;
            seen[v] = 1;
        }
        m[3] = first;
        for (uint32_t k = 0; k < 3; k++) {
            uint32_t use = 3 * (uint32_t)t + k, head = group[use];
            cl_uint code;
            if (head == use) {
                slot[head] = nfree ? freel[--nfree] : (uint32_t)nslots++;
                code = (cl_uint)slot[head] << 2 | 1u;
            } else {
                /* Flipped when this triangle runs the edge the other way. */
                uint32_t ht = head / 3, hk = head % 3;
                uint32_t a0 = cage->tris[3 * ht + (hk + 1) % 3];
                uint32_t a = cage->tris[3 * t + (k + 1) % 3];
                code = (cl_uint)slot[head] << 2 | (a != a0 ? 2u : 0u);
            }
            m[4 + k] = code;
        }
        m[7] = 0;
        /* Free the slots of edges whose last triangle this is. */
        for (uint32_t k = 0; k < 3; k++) {
            uint32_t use = 3 * (uint32_t)t + k;
            if (last[use] == t && (size_t)group[use] / 3 <= t) {
                int dup = 0; /* an edge used twice by this triangle frees once */
                for (uint32_t k2 = 0; k2 < k; k2++)
                    dup |= group[3 * (uint32_t)t + k2] == group[use];
                if (!dup) freel[nfree++] = slot[group[use]];
            }
        }
    }
    tm[8 * nt] = (cl_uint)nslots;
cleanup:
    cbi_edges_free(&E);
    free(last);
    free(group);
    free(slot);
    free(freel);
    free(seen);
    return rc;
}

/* Lipman et al.'s (2008, section 4.1) exterior extension, as lib/coords/bind_cpu.c:
 * p = sum_k alpha_k v_k + beta n_t for the face t nearest to p; alpha goes
 * to phi of t's vertices, beta to psi_t. Points within tol of the surface
 * take the extension alone. */
static void green_extend(const cb_mesh *cage, const double *normals, const double p[3],
                         double tol, double *row)
{
    size_t t = 0, nv = cage->nverts;
    double dist = cb_surface_closest(cage->verts, cage->tris, cage->ntris, p, &t, NULL);
    if (dist <= tol) memset(row, 0, (nv + cage->ntris) * sizeof *row);
    const uint32_t *f = cage->tris + 3 * t;
    double alpha[3], beta;
    cbi_face_frame(cage->verts, f, normals + 3 * t, p, alpha, &beta);
    for (int k = 0; k < 3; k++) row[f[k]] += alpha[k];
    row[nv + t] += beta;
}

/* One chunk in flight: its points, its device buffers, its rows. */
typedef struct bind_slot {
    void *stage_pts; /* 3 x max_m REALs, x then y then z */
    cl_mem dpx, dpy, dpz, dflag, dout;
    void *rows;     /* streamed: the chunk's rows in the storage dtype */
    void *host_out; /* indirect: the kernel's float rows */
    cl_event kev, ev_out, ev_flag;
    void *map_out, *map_flag;
    size_t first, cnt;
} bind_slot;

/* One bind's state, shared by the steps of bind_run. */
typedef struct bind_state {
    cb_cl_engine *e;
    const cb_mesh *cage;
    const cb_bind_options *opt;
    cb_precision prec;
    cbi_cl_program *cp;
    cbi_stream *stream;      /* NULL: rows into out */
    unsigned char *raw_flag; /* MVC raw mode: flagged rows left to the caller */
    /* The output layout (see bind_layout). */
    int green, fp64, store32, wide, direct;
    size_t rs, os; /* bytes of a kernel REAL, of an output element */
    size_t nv, nt, ncols;
    const char *stage;
    double ctr[3], tol, th[4];
    int nth;
    /* Host side. */
    size_t nfd; /* REALs of per-face data per triangle */
    void *host_cage, *host_fd;
    cl_uint *ht;
    size_t *flagged, *outside; /* of the chunk being finished, indices into it */
    double *normals;
    double *extrow; /* a row as doubles, for the exterior extension of floats */
    /* Device side. */
    int local_scr;
    size_t srows, sbytes, lsz_fixed, gran, max_m, m;
    cl_mem dcv, dtri, dfd, dscr;
    cl_kernel k;
    int a_pts, a_cnt, a_out, a_flag; /* the kernel arguments set per chunk */
    bind_slot slot[2];
} bind_state;

static cb_result check_args(cb_cl_engine *e, const cb_mesh *cage, const double *pts,
                            size_t npts, const cb_bind_options *opt, cb_weights *out,
                            cb_error *err)
{
    cb_result rc = CB_OK;
    if (!e || !opt || !out || (npts && !pts))
        return cbi_err(err, CB_ERR_INVALID, "bind: NULL argument");
    if (opt->method != CB_METHOD_MVC && opt->method != CB_METHOD_GREEN)
        return cbi_err(err, CB_ERR_UNSUPPORTED,
                       "bind: method '%s' is not available on the OpenCL engine (mvc, green)",
                       cb_method_name(opt->method) ? cb_method_name(opt->method) : "none");
    rc = check_cage(cage, err);
    if (rc != CB_OK) return rc;
    for (size_t i = 0; i < 3 * npts; i++)
        if (!isfinite(pts[i]))
            return cbi_err(err, CB_ERR_NONFINITE, "bind: point %zu has a non-finite coordinate",
                           i / 3);
    return CB_OK;
}

/* The output layout, and out allocated for it (unless streamed). */
static cb_result bind_layout(bind_state *b, size_t npts, cb_weights *out, cb_error *err)
{
    cb_result rc = CB_OK;
    const cb_mesh *cage = b->cage;
    const cb_bind_options *opt = b->opt;
    const cb_precision prec = b->prec;
    const int green = b->green = opt->method == CB_METHOD_GREEN;
    /* The kernels write their rows straight into their destination: REAL
     * rows (fp64, or fp32 stored as CB_DTYPE_F32), or double rows from fp32
     * kernels on a device with doubles ('wide'). Only an fp32 bind stored as
     * doubles on a device without them goes through a float staging area
     * converted below. */
    const int fp64 = b->fp64 = prec == CB_PREC_FP64;
    const int store32 = b->store32 = !fp64 && opt->storage == CB_DTYPE_F32;
    const int wide = b->wide = !fp64 && !store32 && b->e->info.fp64;
    b->direct = fp64 || store32 || wide;
    b->rs = fp64 ? sizeof(double) : sizeof(float);
    b->os = fp64 || wide ? 8 : 4;
    const size_t nv = b->nv = cage->nverts, nt = b->nt = cage->ntris;
    const size_t ncols = b->ncols = nv + (green ? nt : 0);
    b->stage = green ? "green" : "mvc";
    if (b->stream) return CB_OK;
    rc = cb_weights_alloc_as(out, opt->method, npts, nv, green ? nt : 0,
                             store32 ? CB_DTYPE_F32 : CB_DTYPE_F64);
    if (rc != CB_OK) {
        memset(out, 0, sizeof *out);
        return cbi_err(err, rc, "bind: out of memory for %zu x %zu weights", npts, ncols);
    }
    return CB_OK;
}

/* The box centre, the tolerance and the kernel thresholds. */
static void bind_tolerances(bind_state *b)
{
    const cb_mesh *cage = b->cage;
    double lo[3], hi[3], *ctr = b->ctr;
    cb_mesh_bbox(cage, lo, hi);
    for (int k = 0; k < 3; k++) ctr[k] = 0.5 * (lo[k] + hi[k]);
    double diag = cb_mesh_diagonal(cage);
    double tol = b->tol = (b->opt->tol_rel > 0 ? b->opt->tol_rel : 1e-10) * diag;
    b->nth = pick_thresholds(b->prec, b->green, diag, tol, b->th);
}

/* Per-face data of triangle t (kernels/mvc.cl, green.cl) in f. */
static cb_result face_data(const bind_state *b, size_t t, double f[16], cb_error *err)
{
    const cb_mesh *cage = b->cage;
    const int green = b->green;
    const double *V = cage->verts;
    const double *v[3];
    for (int k = 0; k < 3; k++) v[k] = V + 3 * (size_t)cage->tris[3 * t + k];
    double a[3], bb[3], n[3];
    for (int k = 0; k < 3; k++) {
        a[k] = v[1][k] - v[0][k];
        bb[k] = v[2][k] - v[0][k];
    }
    n[0] = a[1] * bb[2] - a[2] * bb[1];
    n[1] = a[2] * bb[0] - a[0] * bb[2];
    n[2] = a[0] * bb[1] - a[1] * bb[0];
    double nn = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (!(nn > 0)) return cbi_err(err, CB_ERR_CAGE, "bind: cage triangle %zu is degenerate", t);
    if (green) {
        for (int k = 0; k < 3; k++) f[k] = n[k] / nn;
        f[3] = 0.5 * nn;
    } else {
        /* { N, |N|, |g_0|, |g_1|, |g_2| }, g_k = v_{k+2} - v_{k+1} */
        for (int k = 0; k < 3; k++) f[k] = n[k];
        f[3] = nn;
    }
    for (int k = 0; k < 3; k++) {
        const double *p1 = v[(k + 1) % 3], *p2 = v[(k + 2) % 3];
        double d[3] = {p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]};
        double dl = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        if (!green) {
            f[4 + k] = dl;
            continue;
        }
        f[4 + 3 * k] = f[1] * d[2] - f[2] * d[1];
        f[5 + 3 * k] = f[2] * d[0] - f[0] * d[2];
        f[6 + 3 * k] = f[0] * d[1] - f[1] * d[0];
        f[13 + k] = dl;
    }
    return CB_OK;
}

/* Cage data in device precision, centred on the cage's box so that fp32
 * keeps its digits for the differences v - p; the schedule. */
static cb_result bind_cage_data(bind_state *b, cb_error *err)
{
    cb_result rc = CB_OK;
    const cb_mesh *cage = b->cage;
    const int green = b->green, fp64 = b->fp64;
    const size_t nv = b->nv, nt = b->nt, rs = b->rs;
    const double *ctr = b->ctr;
    const size_t nfd = b->nfd = green ? 16 : 8;
    void *host_cage = b->host_cage = cbi_alloc_array(3 * nv, rs);
    void *host_fd = b->host_fd = cbi_alloc_array(nfd * nt, rs);
    cl_uint *ht = b->ht = cbi_alloc_array(8 * nt + 1, sizeof *ht);
    double *normals = b->normals = green ? cbi_alloc_array(3 * nt, sizeof *normals) : NULL;
    if (!host_cage || !host_fd || !ht || (green && !normals))
        return cbi_err(err, CB_ERR_NOMEM, "bind: out of memory");
    for (size_t i = 0; i < 3 * nv; i++) {
        double x = cage->verts[i] - ctr[i % 3];
        if (fp64)
            ((double *)host_cage)[i] = x;
        else
            ((float *)host_cage)[i] = (float)x;
    }
    if (green) cb_face_normals(cage->verts, cage->tris, nt, normals);
    rc = bind_schedule(cage, ht, err);
    if (rc != CB_OK) return rc;
    for (size_t t = 0; t < nt; t++) {
        double f[16] = {0};
        rc = face_data(b, t, f, err);
        if (rc != CB_OK) return rc;
        for (size_t k = 0; k < nfd; k++) {
            if (fp64)
                ((double *)host_fd)[nfd * t + k] = f[k];
            else
                ((float *)host_fd)[nfd * t + k] = (float)f[k];
        }
    }
    return CB_OK;
}

/* Scratch rows per VW points (kernels/mvc.cl, green.cl); local memory with
 * one work-item per group where it fits (CPU devices), else a global buffer
 * of rows x chunk. Then the chunk sizes: the largest the buffers allow and
 * the first. */
static void bind_chunks(bind_state *b, size_t npts)
{
    const cb_cl_engine *e = b->e;
    const cbi_cl_program *cp = b->cp;
    const size_t nv = b->nv, nt = b->nt, ncols = b->ncols, rs = b->rs, os = b->os;
    const size_t srows = b->srows = 2 * nv + 1 + (b->green ? 5 : 4) * (size_t)b->ht[8 * nt];
    const size_t sbytes = b->sbytes = srows * cp->vw * rs;
    const int local_scr = b->local_scr = !e->info.is_gpu && !e->force_global_scratch &&
                                         sbytes <= e->local_mem;
    const size_t lsz_fixed = b->lsz_fixed = local_scr ? 1 : LOCAL_SIZE;
    const size_t gran = b->gran = (size_t)cp->vw * cp->nb * lsz_fixed;
    size_t max_m = local_scr ? MAX_CHUNK_PTS : CHUNK_BYTES / (srows * rs);
    if (e->info.max_alloc && max_m > e->info.max_alloc / (ncols * os))
        max_m = (size_t)(e->info.max_alloc / (ncols * os));
    /* The float staging area of an indirect bind stays below CHUNK_BYTES,
     * a streamed bind's rows below STREAM_CHUNK_BYTES unless asked for
     * more. */
    if (!b->direct && max_m > CHUNK_BYTES / (ncols * os)) max_m = CHUNK_BYTES / (ncols * os);
    if (b->stream && !b->opt->chunk && max_m > STREAM_CHUNK_BYTES / (ncols * 8))
        max_m = STREAM_CHUNK_BYTES / (ncols * 8);
    max_m = max_m / gran * gran;
    if (max_m < gran) max_m = gran;
    if (max_m > round_up(npts, gran)) max_m = round_up(npts, gran);
    size_t m = b->opt->chunk ? round_up(b->opt->chunk, gran) : round_up(4096, gran);
    if (m > max_m) m = max_m;
    b->max_m = max_m;
    b->m = m;
}

/* Device buffers of the cage data and of the two slots, and the host
 * staging areas. */
static cb_result bind_buffers(bind_state *b, cb_error *err)
{
    cb_result rc = CB_OK;
    cl_int st;
    cb_cl_engine *e = b->e;
    const size_t nv = b->nv, nt = b->nt, nfd = b->nfd, rs = b->rs, max_m = b->max_m;
    const size_t ncols = b->ncols;
    const cl_mem_flags ro = CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR;
    b->dcv = clCreateBuffer(e->ctx, ro, 3 * nv * rs, b->host_cage, &st);
    CB_CL_ST(st, "clCreateBuffer");
    b->dtri = clCreateBuffer(e->ctx, ro, (8 * nt + 1) * sizeof *b->ht, b->ht, &st);
    CB_CL_ST(st, "clCreateBuffer");
    b->dfd = clCreateBuffer(e->ctx, ro, nfd * nt * rs, b->host_fd, &st);
    CB_CL_ST(st, "clCreateBuffer");
    if (!b->local_scr) {
        b->dscr = clCreateBuffer(e->ctx, CL_MEM_READ_WRITE, b->srows * max_m * rs, NULL, &st);
        CB_CL_ST(st, "clCreateBuffer");
    }
    b->flagged = cbi_alloc_array(max_m, sizeof *b->flagged);
    b->outside = cbi_alloc_array(max_m, sizeof *b->outside);
    b->extrow = cbi_alloc_array(ncols, sizeof *b->extrow);
    if (!b->flagged || !b->outside || !b->extrow) goto nomem;
    /* Rows in the storage dtype: floats only for store32. */
    const size_t ds = b->store32 ? sizeof(float) : sizeof(double);
    for (int i = 0; i < 2; i++) {
        bind_slot *sl = &b->slot[i];
        sl->dpx = clCreateBuffer(e->ctx, CL_MEM_READ_ONLY, max_m * rs, NULL, &st);
        CB_CL_ST(st, "clCreateBuffer");
        sl->dpy = clCreateBuffer(e->ctx, CL_MEM_READ_ONLY, max_m * rs, NULL, &st);
        CB_CL_ST(st, "clCreateBuffer");
        sl->dpz = clCreateBuffer(e->ctx, CL_MEM_READ_ONLY, max_m * rs, NULL, &st);
        CB_CL_ST(st, "clCreateBuffer");
        sl->dflag = clCreateBuffer(e->ctx, CL_MEM_WRITE_ONLY | CL_MEM_ALLOC_HOST_PTR,
                                   max_m * sizeof(cl_int), NULL, &st);
        CB_CL_ST(st, "clCreateBuffer");
        sl->stage_pts = cbi_alloc_array(3 * max_m, rs);
        if (!sl->stage_pts) goto nomem;
        if (!b->direct) {
            sl->host_out = cbi_alloc_array(max_m * ncols, b->os);
            if (!sl->host_out) goto nomem;
        }
        if (b->stream) {
            sl->rows = cbi_alloc_array(max_m * ncols, ds);
            if (!sl->rows) goto nomem;
        }
        if (b->stream || !b->direct) {
            /* The kernel's destination is the slot's own: one buffer for
             * every chunk. */
            sl->dout = clCreateBuffer(e->ctx, CL_MEM_WRITE_ONLY | CL_MEM_USE_HOST_PTR,
                                      max_m * ncols * b->os,
                                      b->direct ? sl->rows : sl->host_out, &st);
            CB_CL_ST(st, "clCreateBuffer");
        }
    }
cleanup:
    return rc;
nomem:
    return cbi_err(err, CB_ERR_NOMEM, "bind: out of memory");
}

/* The kernel and its arguments but the chunk's points, count, output and
 * flags (a_pts, a_cnt, a_out, a_flag). */
static cb_result bind_kernel_args(bind_state *b, cb_error *err)
{
    cb_result rc = CB_OK;
    const int green = b->green, local_scr = b->local_scr;
    cl_kernel k = b->k = b->cp->k[green ? (local_scr ? CB_K_GREEN : CB_K_GREEN_G)
                                        : (local_scr ? CB_K_MVC : CB_K_MVC_G)];
    cl_uint unt = (cl_uint)b->nt, unv = (cl_uint)b->nv;
    int a = 0;
    CB_CL(clSetKernelArg(k, a++, sizeof b->dcv, &b->dcv));
    CB_CL(clSetKernelArg(k, a++, sizeof b->dtri, &b->dtri));
    CB_CL(clSetKernelArg(k, a++, sizeof unt, &unt));
    CB_CL(clSetKernelArg(k, a++, sizeof unv, &unv));
    CB_CL(clSetKernelArg(k, a++, sizeof b->dfd, &b->dfd));
    b->a_pts = a;
    a += 3;
    for (int i = 0; i < b->nth; i++) {
        if (b->fp64) {
            CB_CL(clSetKernelArg(k, a++, sizeof(double), &b->th[i]));
        } else {
            float f = (float)b->th[i];
            CB_CL(clSetKernelArg(k, a++, sizeof f, &f));
        }
    }
    b->a_cnt = a++;
    if (local_scr)
        CB_CL(clSetKernelArg(k, a++, b->sbytes * b->lsz_fixed, NULL));
    else
        CB_CL(clSetKernelArg(k, a++, sizeof b->dscr, &b->dscr));
    b->a_out = a++;
    b->a_flag = a++;
    if (!green) {
        cl_uint uraw = b->raw_flag != NULL;
        CB_CL(clSetKernelArg(k, a++, sizeof uraw, &uraw));
    }
    cl_uint uwide = (cl_uint)b->wide;
    CB_CL(clSetKernelArg(k, a++, sizeof uwide, &uwide));
cleanup:
    return rc;
}

/* The rows of a slot's chunk in the storage dtype: out's own rows, or the
 * slot's. */
static void *slot_dst(const bind_state *b, const bind_slot *sl, cb_weights *out)
{
    if (b->stream) return sl->rows;
    return b->store32 ? (void *)(out->wf + sl->first * b->ncols)
                      : (void *)(out->w + sl->first * b->ncols);
}

/* Points [first, first + cnt) onto the device: their kernel, then maps of
 * the rows and flags that complete when it does. Nothing waits. */
static cb_result bind_enqueue(bind_state *b, bind_slot *sl, const double *pts, size_t first,
                              size_t cnt, cb_weights *out, cb_error *err)
{
    cb_result rc = CB_OK;
    cl_int st;
    cb_cl_engine *e = b->e;
    const cbi_cl_program *cp = b->cp;
    const int fp64 = b->fp64;
    const size_t ncols = b->ncols, rs = b->rs, os = b->os;
    const double *ctr = b->ctr;
    void *stage_pts = sl->stage_pts;
    cl_kernel k = b->k;
    sl->first = first;
    sl->cnt = cnt;
    size_t mm = round_up(cnt, b->gran);
    for (size_t i = 0; i < mm; i++) {
        const double *p = pts + 3 * (first + (i < cnt ? i : cnt - 1));
        for (int c = 0; c < 3; c++) {
            double x = p[c] - ctr[c];
            if (fp64)
                ((double *)stage_pts)[c * mm + i] = x;
            else
                ((float *)stage_pts)[c * mm + i] = (float)x;
        }
    }
    CB_CL(clEnqueueWriteBuffer(e->queue, sl->dpx, CL_FALSE, 0, mm * rs, stage_pts, 0, NULL,
                               NULL));
    CB_CL(clEnqueueWriteBuffer(e->queue, sl->dpy, CL_FALSE, 0, mm * rs,
                               (char *)stage_pts + mm * rs, 0, NULL, NULL));
    CB_CL(clEnqueueWriteBuffer(e->queue, sl->dpz, CL_FALSE, 0, mm * rs,
                               (char *)stage_pts + 2 * mm * rs, 0, NULL, NULL));
    /* In memory, the kernel writes out's own rows (zero-copy on CPU
     * devices). There, on a CPU device, the kernel's time includes the
     * first-touch faults of out's fresh pages (~1.8 GB/s per core
     * measured); float storage halves them, and a streamed bind's slots,
     * reused chunk after chunk, fault once. Tried, no gain: MADV_HUGEPAGE
     * (faults wait for compaction) and prefaulting the next chunk with
     * MADV_POPULATE_WRITE while the kernel runs. */
    if (!b->stream && b->direct) {
        sl->dout = clCreateBuffer(e->ctx, CL_MEM_WRITE_ONLY | CL_MEM_USE_HOST_PTR,
                                  cnt * ncols * os, slot_dst(b, sl, out), &st);
        CB_CL_ST(st, "clCreateBuffer");
    }
    cl_uint ucnt = (cl_uint)cnt;
    CB_CL(clSetKernelArg(k, b->a_pts, sizeof sl->dpx, &sl->dpx));
    CB_CL(clSetKernelArg(k, b->a_pts + 1, sizeof sl->dpy, &sl->dpy));
    CB_CL(clSetKernelArg(k, b->a_pts + 2, sizeof sl->dpz, &sl->dpz));
    CB_CL(clSetKernelArg(k, b->a_cnt, sizeof ucnt, &ucnt));
    CB_CL(clSetKernelArg(k, b->a_out, sizeof sl->dout, &sl->dout));
    CB_CL(clSetKernelArg(k, b->a_flag, sizeof sl->dflag, &sl->dflag));
    size_t gsz = mm / ((size_t)cp->vw * cp->nb), lsz = b->lsz_fixed;
    CB_CL(clEnqueueNDRangeKernel(e->queue, k, 1, NULL, &gsz, &lsz, 0, NULL, &sl->kev));
    sl->map_out = clEnqueueMapBuffer(e->queue, sl->dout, CL_FALSE, CL_MAP_READ | CL_MAP_WRITE,
                                     0, cnt * ncols * os, 0, NULL, &sl->ev_out, &st);
    CB_CL_ST(st, "clEnqueueMapBuffer");
    sl->map_flag = clEnqueueMapBuffer(e->queue, sl->dflag, CL_FALSE, CL_MAP_READ, 0,
                                      cnt * sizeof(cl_int), 0, NULL, &sl->ev_flag, &st);
    CB_CL_ST(st, "clEnqueueMapBuffer");
    CB_CL(clFlush(e->queue));
cleanup:
    return rc;
}

/* Seconds the kernel of an event ran (profiling), 0 when unknown. */
static double kernel_seconds(cl_event ev)
{
    cl_ulong t0 = 0, t1 = 0;
    if (clGetEventProfilingInfo(ev, CL_PROFILING_COMMAND_START, sizeof t0, &t0, NULL) ||
        clGetEventProfilingInfo(ev, CL_PROFILING_COMMAND_END, sizeof t1, &t1, NULL) || t1 < t0)
        return 0;
    return (double)(t1 - t0) * 1e-9;
}

static void release_event(cl_event *ev)
{
    if (*ev) clReleaseEvent(*ev);
    *ev = NULL;
}

/* Unmaps a slot's rows and flags (enqueued: they complete in order). */
static cb_result slot_unmap(bind_state *b, bind_slot *sl, cb_error *err)
{
    cb_result rc = CB_OK;
    cb_cl_engine *e = b->e;
    if (sl->map_out) {
        void *m = sl->map_out;
        sl->map_out = NULL;
        CB_CL(clEnqueueUnmapMemObject(e->queue, sl->dout, m, 0, NULL, NULL));
    }
    if (sl->map_flag) {
        void *m = sl->map_flag;
        sl->map_flag = NULL;
        CB_CL(clEnqueueUnmapMemObject(e->queue, sl->dflag, m, 0, NULL, NULL));
    }
cleanup:
    if (!b->stream && b->direct && sl->dout) {
        /* Freed once the unmap has run. */
        clReleaseMemObject(sl->dout);
        sl->dout = NULL;
    }
    release_event(&sl->kev);
    release_event(&sl->ev_out);
    release_event(&sl->ev_flag);
    return rc;
}

/* Green's points outside the cage in a chunk: the exterior extension on
 * the host, in double (floats widened, extended, rounded once: the same
 * floats as the doubles of a CB_DTYPE_F64 bind would round to). */
static void chunk_exterior(bind_state *b, const double *pts, size_t nout, void *dst)
{
    const size_t ncols = b->ncols;
    for (size_t i = 0; i < nout; i++) {
        const size_t r = b->outside[i];
        const double *p = pts + 3 * r;
        if (b->store32) {
            float *d = (float *)dst + r * ncols;
            for (size_t j = 0; j < ncols; j++) b->extrow[j] = d[j];
            green_extend(b->cage, b->normals, p, b->tol, b->extrow);
            for (size_t j = 0; j < ncols; j++) d[j] = (float)b->extrow[j];
        } else {
            green_extend(b->cage, b->normals, p, b->tol, (double *)dst + r * ncols);
        }
    }
}

/* Waits for a slot's chunk and finishes it on the host: its rows in the
 * storage dtype, its exterior and flagged points, the stream. */
static cb_result bind_finish(bind_state *b, bind_slot *sl, const double *pts, cb_weights *out,
                             cb_error *err)
{
    cb_result rc = CB_OK;
    cb_cl_engine *e = b->e;
    const size_t ncols = b->ncols, cnt = sl->cnt, first = sl->first;
    cl_event evs[2] = {sl->ev_out, sl->ev_flag};
    CB_CL(clWaitForEvents(2, evs));
    e->kernel_s += kernel_seconds(sl->kev);
    void *dst = slot_dst(b, sl, out);
    if (!b->direct)
        for (size_t i = 0; i < cnt * ncols; i++)
            ((double *)dst)[i] = (double)((const float *)sl->map_out)[i];
    size_t nflag = 0, nout = 0;
    const cl_int *fl = sl->map_flag;
    for (size_t i = 0; i < cnt; i++) {
        if (fl[i] == 1)
            b->flagged[nflag++] = i;
        else if (fl[i] == 2)
            b->outside[nout++] = i;
    }
    e->host_pts += nflag + nout;
    const double *cp = pts + 3 * first;
    chunk_exterior(b, cp, nout, dst);
    if (b->raw_flag) {
        for (size_t i = 0; i < nflag; i++) b->raw_flag[first + b->flagged[i]] = 1;
    } else if (nflag) {
        rc = fallback(b->cage, cp, b->flagged, nflag, b->opt, b->store32, dst, ncols, err);
        if (rc != CB_OK) goto cleanup;
    }
    if (b->stream)
        rc = cbi_stream_rows(b->stream, dst, b->store32 ? CB_DTYPE_F32 : CB_DTYPE_F64, cnt,
                             err);
cleanup:
    if (rc == CB_OK) return slot_unmap(b, sl, err);
    slot_unmap(b, sl, NULL);
    return rc;
}

/* Every point in chunks, two in flight, the next chunk's size scaled
 * towards TARGET_S per finished chunk. */
static cb_result bind_points(bind_state *b, const double *pts, size_t npts, cb_weights *out,
                             cb_error *err)
{
    cb_result rc = CB_OK;
    const cb_bind_options *opt = b->opt;
    const size_t gran = b->gran, max_m = b->max_m;
    size_t next = 0, m = b->m;
    int cur = 0;
    double t0 = cbi_cl_now();
    size_t cnt = npts < m ? npts : m;
    rc = bind_enqueue(b, &b->slot[cur], pts, 0, cnt, out, err);
    if (rc != CB_OK) return rc;
    next = cnt;
    for (;;) {
        bind_slot *sl = &b->slot[cur], *other = &b->slot[!cur];
        if (next < npts) {
            cnt = npts - next < m ? npts - next : m;
            rc = bind_enqueue(b, other, pts, next, cnt, out, err);
            if (rc != CB_OK) return rc;
            next += cnt;
        }
        rc = bind_finish(b, sl, pts, out, err);
        if (rc != CB_OK) return rc;
        const size_t done = sl->first + sl->cnt;
        double t1 = cbi_cl_now(), dt = t1 - t0;
        t0 = t1;
        if (!opt->chunk && next < npts && dt > 0) {
            /* Scale the next chunk towards TARGET_S, at most 4x per step. */
            double f = TARGET_S / dt;
            if (f > 4) f = 4;
            if (f < 0.25) f = 0.25;
            size_t want = (size_t)((double)m * f), nm = gran;
            while (nm * 2 <= want && nm * 2 <= max_m) nm *= 2;
            m = nm;
        }
        if (opt->progress && opt->progress(opt->progress_user, b->stage, done, npts))
            return cbi_err(err, CB_ERR_CANCELED, "%s bind canceled", b->stage);
        if (done == npts) return CB_OK;
        cur = !cur;
    }
}

static void bind_release(bind_state *b)
{
    cb_cl_engine *e = b->e;
    for (int i = 0; i < 2; i++) {
        bind_slot *sl = &b->slot[i];
        if (sl->map_out || sl->map_flag) {
            /* A chunk in flight when the bind stopped. */
            cl_event evs[2] = {sl->ev_out, sl->ev_flag};
            if (evs[0] && evs[1]) clWaitForEvents(2, evs);
            slot_unmap(b, sl, NULL);
        }
        release_event(&sl->kev);
        release_event(&sl->ev_out);
        release_event(&sl->ev_flag);
    }
    clFinish(e->queue);
    cl_mem bufs[] = {b->dcv, b->dtri, b->dfd, b->dscr};
    for (size_t i = 0; i < sizeof bufs / sizeof bufs[0]; i++)
        if (bufs[i]) clReleaseMemObject(bufs[i]);
    for (int i = 0; i < 2; i++) {
        bind_slot *sl = &b->slot[i];
        cl_mem sb[] = {sl->dpx, sl->dpy, sl->dpz, sl->dflag, sl->dout};
        for (size_t j = 0; j < sizeof sb / sizeof sb[0]; j++)
            if (sb[j]) clReleaseMemObject(sb[j]);
        free(sl->stage_pts);
        free(sl->host_out);
        free(sl->rows);
    }
    free(b->host_cage);
    free(b->host_fd);
    free(b->ht);
    free(b->flagged);
    free(b->outside);
    free(b->normals);
    free(b->extrow);
}

/* cb_bind_cl; with raw_flag (MVC only) the kernel's unnormalized weights:
 * rows the kernel flags are left to the caller (raw_flag[i] = 1, row zero)
 * instead of going through the reference; with stream the rows go there
 * instead of out. */
static cb_result bind_run(cb_cl_engine *e, const cb_mesh *cage, const double *pts, size_t npts,
                          const cb_bind_options *opt, cb_precision prec,
                          unsigned char *raw_flag, cbi_stream *stream, cb_weights *out,
                          cb_error *err)
{
    if (out) memset(out, 0, sizeof *out);
    cb_weights none = {0};
    cb_result rc = check_args(e, cage, pts, npts, opt, stream ? &none : out, err);
    if (rc != CB_OK) return rc;
    bind_state b = {0};
    b.e = e;
    b.cage = cage;
    b.opt = opt;
    b.prec = prec;
    b.stream = stream;
    b.raw_flag = raw_flag;
    rc = cbi_cl_program_get(e, prec, &b.cp, err);
    if (rc != CB_OK) return rc;
    rc = bind_layout(&b, npts, out, err);
    if (rc != CB_OK || npts == 0) return rc;
    if (raw_flag) memset(raw_flag, 0, npts);

    bind_tolerances(&b);
    if ((rc = bind_cage_data(&b, err)) != CB_OK) goto cleanup;
    bind_chunks(&b, npts);
    if ((rc = bind_buffers(&b, err)) != CB_OK) goto cleanup;
    if ((rc = bind_kernel_args(&b, err)) != CB_OK) goto cleanup;
    rc = bind_points(&b, pts, npts, out, err);

cleanup:
    bind_release(&b);
    if (rc != CB_OK && out) {
        cb_weights_free(out);
        memset(out, 0, sizeof *out);
    }
    return rc;
}

cb_result cb_bind_cl(cb_cl_engine *e, const cb_mesh *cage, const double *pts, size_t npts,
                     const cb_bind_options *opt, cb_precision prec, cb_weights *out,
                     cb_error *err)
{
    if (!out) return cbi_err(err, CB_ERR_INVALID, "bind: NULL argument");
    return bind_run(e, cage, pts, npts, opt, prec, NULL, NULL, out, err);
}

cb_result cbi_bind_cl_stream(cb_cl_engine *e, const cb_mesh *cage, const double *pts,
                             size_t npts, const cb_bind_options *opt, cb_precision prec,
                             const cb_row_sink *sink, cb_error *err)
{
    cb_weights shape = {0};
    cb_result rc = check_args(e, cage, pts, npts, opt, &shape, err);
    if (rc != CB_OK) return rc;
    cbi_stream s;
    const int green = opt->method == CB_METHOD_GREEN;
    rc = cbi_stream_begin(&s, sink, opt->method, cage, pts, npts, green ? cage->ntris : 0, err);
    if (rc != CB_OK) return rc;
    /* Rows stored as the sink wants them where the kernels can (fp32
     * kernels write floats or doubles; fp64 rows are rounded by the
     * stream). */
    cb_bind_options o = *opt;
    o.storage = sink->dtype;
    rc = bind_run(e, cage, pts, npts, &o, prec, NULL, &s, NULL, err);
    if (rc == CB_OK) rc = cbi_stream_end(&s, err);
    cbi_stream_free(&s);
    return rc;
}

cb_result cbi_cl_mvc_unnormalized(cb_cl_engine *e, const cb_mesh *cage, const double *pts,
                                  size_t npts, double tol_rel, cb_precision prec, double *w,
                                  unsigned char *flag, cb_error *err)
{
    if (!w || !flag) return cbi_err(err, CB_ERR_INVALID, "mvc: NULL output");
    cb_bind_options o = {0};
    o.method = CB_METHOD_MVC;
    o.tol_rel = tol_rel;
    o.storage = CB_DTYPE_F32; /* fp32: no double staging (fp64 ignores it) */
    cb_weights tmp = {0};
    cb_result rc = bind_run(e, cage, pts, npts, &o, prec, flag, NULL, &tmp, err);
    if (rc == CB_OK && npts) {
        if (tmp.dtype == CB_DTYPE_F32)
            for (size_t i = 0; i < npts * tmp.ncols; i++) w[i] = tmp.wf[i];
        else
            memcpy(w, tmp.w, npts * tmp.ncols * sizeof *w);
    }
    cb_weights_free(&tmp);
    return rc;
}
