/* Harmonic coordinates: the multigrid solver steps of lib/coords/harmonic.c on the
 * device (lib/cl/harmonic_cl.c drives them). Grid values are float whatever
 * REAL is, so this file compiles the same way in the fp32 and the fp64
 * program. Values live in slots of cp
 * floats (cell-major, the C functions contiguous, padded to 16): one
 * work-item handles one float16 group of one cell, NDRange dimension 0 runs
 * over the cp/16 groups of a cell and dimension 1 over cells, so the loads
 * and stores of a work-group are contiguous float16 vectors. */

#define HARM_LOAD(slot) vload16(0, u + (size_t)(slot)*cp + k16)

/* Sum of the 6 neighbour values of unknown i (slots from nb). */
static float16 harm_nsum(__global const float *u, __global const int *nb, size_t i, size_t cp,
                         size_t k16)
{
    __global const int *n = nb + 6 * i;
    return ((HARM_LOAD(n[0]) + HARM_LOAD(n[1])) + (HARM_LOAD(n[2]) + HARM_LOAD(n[3]))) +
           (HARM_LOAD(n[4]) + HARM_LOAD(n[5]));
}

static float harm_hmax(float16 v)
{
    float8 a = fmax(v.lo, v.hi);
    float4 b = fmax(a.lo, a.hi);
    float2 c = fmax(b.lo, b.hi);
    return fmax(c.x, c.y);
}

static float harm_hsum(float16 v)
{
    float8 a = v.lo + v.hi;
    float4 b = a.lo + a.hi;
    float2 c = b.lo + b.hi;
    return c.x + c.y;
}

/* Gauss-Seidel half sweep over unknowns [first, first + count) (one
 * colour: they are not each other's neighbours), over-relaxed by omega.
 * has_f: add f (coarse levels); has_diag: divide by diag (a sub-cell
 * boundary's level 0) instead of 6. maxc (when want_max): per work-item
 * largest change. */
__kernel void harm_smooth(__global float *u, __global const float *f, int has_f,
                          __global const int *nb, uint first, uint count, uint cp16,
                          float omega, int want_max, __global float *maxc,
                          __global const float *diag, int has_diag)
{
    size_t k = get_global_id(0), j = get_global_id(1);
    if (j >= count) return;
    size_t cp = (size_t)cp16 * 16, k16 = k * 16, i = first + j;
    float16 s = harm_nsum(u, nb, i, cp, k16);
    if (has_f) s += vload16(0, f + i * cp + k16);
    s *= has_diag ? 1.0f / diag[i] : (1.0f / 6.0f);
    if (omega != 1.0f || want_max) {
        float16 old = vload16(0, u + i * cp + k16);
        if (omega != 1.0f) s = old + omega * (s - old);
        if (want_max) maxc[j * cp16 + k] = harm_hmax(fabs(s - old));
    }
    vstore16(s, 0, u + i * cp + k16);
}

/* Residual f + sum(neighbours) - diag u of unknowns first + [0, count)
 * (has_f: coarse levels; diag 6 without has_diag); store_r: into r[0,
 * count); want_part: per work-item squared sums. */
__kernel void harm_resid(__global const float *u, __global const float *f, int has_f,
                         __global const int *nb, uint first, uint count, uint cp16, int store_r,
                         __global float *r, int want_part, __global float *part,
                         __global const float *diag, int has_diag)
{
    size_t k = get_global_id(0), j = get_global_id(1);
    if (j >= count) return;
    size_t i = first + j;
    size_t cp = (size_t)cp16 * 16, k16 = k * 16;
    float16 v = harm_nsum(u, nb, i, cp, k16) - (has_diag ? diag[i] : 6.0f) * HARM_LOAD(i);
    if (has_f) v += vload16(0, f + i * cp + k16);
    if (store_r) vstore16(v, 0, r + j * cp + k16);
    if (want_part) part[j * cp16 + k] = harm_hsum(v * v);
}

/* f of the coarse unknown i = (2h)^2/h^2 * mean of its children's fine
 * residuals = 0.5 * their sum; after a black half sweep only the red
 * children (index bits 0, 3, 5, 6) have a residual, and r holds it. */
__kernel void harm_restrict(__global const float *r, __global const int *child, uint count,
                            uint cp16, __global float *fc)
{
    size_t k = get_global_id(0), i = get_global_id(1);
    if (i >= count) return;
    size_t cp = (size_t)cp16 * 16, k16 = k * 16;
    __global const int *ch = child + 8 * i;
    int c0 = ch[0], c3 = ch[3], c5 = ch[5], c6 = ch[6];
    float16 acc = (float16)(0.0f);
    if (c0 >= 0) acc += vload16(0, r + (size_t)c0 * cp + k16);
    if (c3 >= 0) acc += vload16(0, r + (size_t)c3 * cp + k16);
    if (c5 >= 0) acc += vload16(0, r + (size_t)c5 * cp + k16);
    if (c6 >= 0) acc += vload16(0, r + (size_t)c6 * cp + k16);
    vstore16(0.5f * acc, 0, fc + i * cp + k16);
}

__constant float harm_pro_w[8] = {27.f / 64, 9.f / 64, 9.f / 64, 3.f / 64,
                                  9.f / 64,  3.f / 64, 3.f / 64, 1.f / 64};

/* u of fine unknown first + j += trilinear interpolation of the coarse
 * correction (the coarse zero slot holds zeros, so it needs no test). */
__kernel void harm_prolong(__global float *uf, __global const int *pro,
                           __global const float *uc, uint first, uint count, uint cp16)
{
    size_t k = get_global_id(0), i = get_global_id(1);
    if (i >= count) return;
    i += first;
    size_t cp = (size_t)cp16 * 16, k16 = k * 16;
    __global const float *u = uc;
    float16 acc = vload16(0, uf + i * cp + k16);
    for (int b = 0; b < 8; b++) acc += harm_pro_w[b] * HARM_LOAD(pro[8 * i + (size_t)b]);
    vstore16(acc, 0, uf + i * cp + k16);
}

/* Plain Jacobi sweep un = sum of neighbours / diag (6 without has_diag) in
 * u; per work-item largest change and squared change (times diag with
 * has_diag: the residual). */
__kernel void harm_jacobi(__global const float *u, __global float *un, __global const int *nb,
                          uint count, uint cp16, __global float *maxc, __global float *d2,
                          __global const float *diag, int has_diag)
{
    size_t k = get_global_id(0), i = get_global_id(1);
    if (i >= count) return;
    size_t cp = (size_t)cp16 * 16, k16 = k * 16;
    float16 v = harm_nsum(u, nb, i, cp, k16) * (has_diag ? 1.0f / diag[i] : (1.0f / 6.0f));
    float16 d = v - HARM_LOAD(i);
    vstore16(v, 0, un + i * cp + k16);
    maxc[i * cp16 + k] = harm_hmax(fabs(d));
    if (has_diag) d *= diag[i];
    d2[i * cp16 + k] = harm_hsum(d * d);
}

/* out[g] = sum (op 0) or max (op 1) of in[g*chunk, min(n, (g+1)*chunk)). */
__kernel void harm_reduce(__global const float *in, uint n, uint chunk, int op,
                          __global float *out, uint nout)
{
    size_t g = get_global_id(0);
    if (g >= nout) return;
    size_t a = g * chunk, b = a + chunk < n ? a + chunk : n;
    float s = 0.0f, c = 0.0f; /* Kahan-compensated sum */
    for (size_t i = a; i < b; i++) {
        float x = in[i];
        if (op) {
            s = fmax(s, x);
        } else {
            float y = x - c, t = s + y;
            c = (t - s) - y;
            s = t;
        }
    }
    out[g] = s;
}
