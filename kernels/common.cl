/* Shared by every kernel. The host prepends a prelude that defines
 *   REAL, REALV (REAL vector of VW lanes), MASKV (the matching integer
 *   vector), VW, VLOADV, VSTOREV and CB_FP64,
 * so one source serves fp32 and fp64. Kernels process VW points per
 * work-item with explicit vectors: PoCL (LLVM 15) does not vectorize across
 * work-items when a kernel calls asin/log/atan2, but it does map vector
 * math calls onto SIMD (SLEEF), which is where the speed comes from. Point
 * coordinates come as separate x/y/z arrays and outputs are stored
 * column-major (one row of the chunk per cage vertex or face) so that every
 * load and store is a contiguous vector. */

#define CB_PI ((REAL)3.14159265358979323846)

/* The bind kernels' row stores: the nl values of row (ACCT) go to
 * out[base + l * stride]. OUTT is REAL; fp32 kernels on a device with
 * doubles write double rows instead when their argument wide is set (what
 * cb_weights holds unless an fp32 bind asks for float storage), from the
 * same ACCT values, so either storage holds the same numbers. */
#if CB_HAS64 && !CB_FP64
#define CB_STORE_ROW(base, stride, row, nl)                                         \
    do {                                                                            \
        if (wide) {                                                                 \
            __global double *d_ = (__global double *)out + (base);                  \
            for (uint l_ = 0; l_ < (nl); l_++) d_[(size_t)l_ * (stride)] = row[l_]; \
        } else {                                                                    \
            __global OUTT *d_ = out + (base);                                       \
            for (uint l_ = 0; l_ < (nl); l_++)                                      \
                d_[(size_t)l_ * (stride)] = (OUTT)row[l_];                          \
        }                                                                           \
    } while (0)
#else
#define CB_STORE_ROW(base, stride, row, nl)                                         \
    do {                                                                            \
        __global OUTT *d_ = out + (base);                                           \
        for (uint l_ = 0; l_ < (nl); l_++) d_[(size_t)l_ * (stride)] = (OUTT)row[l_]; \
    } while (0)
#endif

/* Peak-rate probe: 4 independent FMA chains of REALV per work-item. */
__kernel void cb_fma_peak(__global REAL *out, uint iters)
{
    size_t g = get_global_id(0);
    REALV a = (REALV)((REAL)g * (REAL)1e-7), b = a + (REAL)1, c = a + (REAL)2,
          d = a + (REAL)3;
    const REALV m = (REALV)((REAL)0.999999), s = (REALV)((REAL)1e-7);
    for (uint i = 0; i < iters; i++) {
        a = fma(a, m, s); b = fma(b, m, s); c = fma(c, m, s); d = fma(d, m, s);
        a = fma(a, m, s); b = fma(b, m, s); c = fma(c, m, s); d = fma(d, m, s);
    }
    REALV r = a + b + c + d;
    VSTOREV(r, g, out);
}

/* Bandwidth probe: dst = src, VW elements per work-item. */
__kernel void cb_copy(__global const REAL *src, __global REAL *dst)
{
    size_t g = get_global_id(0);
    VSTOREV(VLOADV(g, src), g, dst);
}
