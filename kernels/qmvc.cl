/* Quad mean value coordinates (Thiery, Memari, Boubekeur 2018) on a device,
 * one point per work-item, as lib/coords/qmvc.c: per quad, the integral over
 * the bilinear patch of B_i ((q - x) . n) / |q - x|^4 by tensor
 * Gauss-Legendre rules on the reference's quadtree (a cell split until it
 * is no larger than 0.8 of its distance, its rule's order, 4, 6 or 8,
 * picked from that ratio), at most maxd levels deep; triangles by MVC's vector form (Ju et al.
 * 2005). The rows are unnormalized; the host normalizes them and restores linear precision in
 * double. flag[i] = 1 hands a point to the fp64 reference: within tol_d of a vertex, closer to
 * a quad than maxd levels resolve, near a triangle's plane (|det| < thin |N| min |e|), or a
 * zero or non-finite sum.
 *
 * Quad data qd[24 q]: p0 (3, centred), a = p1 - p0, b = p3 - p0,
 * c = p0 - p1 + p2 - p3, N0 = a x b, Nu = a x c, Nv = c x b (3 each), then
 * 3 unused. qi[4 q]: the corners. ti[3 t]: the triangles' corners. */

__constant REAL cb_qm_x2[2] = {-0.5773502691896258, 0.5773502691896258};
__constant REAL cb_qm_w2[2] = {1, 1};
__constant REAL cb_qm_x3[3] = {-0.7745966692414834, 0, 0.7745966692414834};
__constant REAL cb_qm_w3[3] = {0.5555555555555556, 0.8888888888888888, 0.5555555555555556};
__constant REAL cb_qm_x4[4] = {-0.8611363115940526, -0.3399810435848563, 0.3399810435848563,
                               0.8611363115940526};
__constant REAL cb_qm_w4[4] = {0.3478548451374538, 0.6521451548625461, 0.6521451548625461,
                               0.3478548451374538};
__constant REAL cb_qm_x6[6] = {-0.9324695142031521, -0.6612093864662645, -0.2386191860831969,
                               0.2386191860831969,  0.6612093864662645,  0.9324695142031521};
__constant REAL cb_qm_w6[6] = {0.1713244923791704, 0.3607615730481386, 0.4679139345726910,
                               0.4679139345726910, 0.3607615730481386, 0.1713244923791704};
__constant REAL cb_qm_x8[8] = {-0.9602898564975363, -0.7966664774136267, -0.5255324099163290,
                               -0.1834346424956498, 0.1834346424956498,  0.5255324099163290,
                               0.7966664774136267,  0.9602898564975363};
__constant REAL cb_qm_w8[8] = {0.1012285362903763, 0.2223810344533745, 0.3137066458778873,
                               0.3626837833783620, 0.3626837833783620, 0.3137066458778873,
                               0.2223810344533745, 0.1012285362903763};

#if CB_FP64
typedef double3 cb_qm_r3;
#else
typedef float3 cb_qm_r3;
#endif

typedef struct cb_qm_patch {
    cb_qm_r3 e0, a, b, c, N0, Nu, Nv;
} cb_qm_patch;

inline cb_qm_r3 cb_qm_at(const cb_qm_patch *P, REAL u, REAL v)
{
    return P->e0 + u * P->a + v * (P->b + u * P->c);
}

/* The cell's ball: centre distance minus radius, and its size (diameter). */
inline void cb_qm_ball(const cb_qm_patch *P, REAL u0, REAL u1, REAL v0, REAL v1, REAL *dist,
                       REAL *size)
{
    cb_qm_r3 m = cb_qm_at(P, (u0 + u1) / 2, (v0 + v1) / 2);
    REAL R2 = 0;
    cb_qm_r3 q = cb_qm_at(P, u0, v0) - m;
    R2 = fmax(R2, dot(q, q));
    q = cb_qm_at(P, u1, v0) - m;
    R2 = fmax(R2, dot(q, q));
    q = cb_qm_at(P, u1, v1) - m;
    R2 = fmax(R2, dot(q, q));
    q = cb_qm_at(P, u0, v1) - m;
    R2 = fmax(R2, dot(q, q));
    REAL R = sqrt(R2);
    *dist = length(m) - R;
    *size = 2 * R;
}

inline void cb_qm_rule(const cb_qm_patch *P, int k, __constant REAL *gx, __constant REAL *gw,
                       REAL u0, REAL u1, REAL v0, REAL v1, REAL w[4])
{
    const REAL hu = (u1 - u0) / 2, hv = (v1 - v0) / 2, mu = (u0 + u1) / 2, mv = (v0 + v1) / 2;
    REAL a0 = 0, a1 = 0, a2 = 0, a3 = 0;
    for (int j = 0; j < k; j++) {
        const REAL v = mv + hv * gx[j];
        const cb_qm_r3 bv = P->e0 + v * P->b, cv = P->a + v * P->c, nv = P->N0 + v * P->Nv;
        REAL s0 = 0, s1 = 0;
        for (int i = 0; i < k; i++) {
            const REAL u = mu + hu * gx[i];
            const cb_qm_r3 r = bv + u * cv, n = nv + u * P->Nu;
            const REAL r2 = dot(r, r);
            const REAL f = gw[i] * dot(r, n) / (r2 * r2);
            s0 += f * (1 - u);
            s1 += f * u;
        }
        a0 += gw[j] * (1 - v) * s0;
        a1 += gw[j] * (1 - v) * s1;
        a2 += gw[j] * v * s1;
        a3 += gw[j] * v * s0;
    }
    const REAL jac = hu * hv;
    w[0] += jac * a0;
    w[1] += jac * a1;
    w[2] += jac * a2;
    w[3] += jac * a3;
}

/* 1 when the patch was integrated into w, 0 when x is too close for it:
 * the reference's quadtree (a cell split until it is no larger than 0.8 of
 * its distance), walked with an explicit stack down to maxd levels. */
#define CB_QM_STACK (3 * 24 + 1)
inline int cb_qm_quad(const cb_qm_patch *P, uint maxd, REAL w[4])
{
    REAL su[CB_QM_STACK], sv[CB_QM_STACK];
    uint sd[CB_QM_STACK];
    int top = 0;
    su[0] = 0, sv[0] = 0, sd[0] = 0;
    while (top >= 0) {
        const REAL u0 = su[top], v0 = sv[top];
        const uint dep = sd[top];
        top--;
        const REAL h = (REAL)1 / (REAL)(1u << dep), u1 = u0 + h, v1 = v0 + h;
        REAL d, s;
        cb_qm_ball(P, u0, u1, v0, v1, &d, &s);
#if !CB_FP64
        /* fp32 is held to 1e-5, so far cells take shorter rules: the error
         * of order k at size / distance r is about (r / 4)^2k of the cell's
         * value, 1e-6 or below for these. */
        if (s <= (REAL)0.08 * d)
            cb_qm_rule(P, 2, cb_qm_x2, cb_qm_w2, u0, u1, v0, v1, w);
        else if (s <= (REAL)0.25 * d)
            cb_qm_rule(P, 3, cb_qm_x3, cb_qm_w3, u0, u1, v0, v1, w);
        else if (s <= (REAL)0.5 * d)
            cb_qm_rule(P, 4, cb_qm_x4, cb_qm_w4, u0, u1, v0, v1, w);
        else if (s <= (REAL)0.8 * d)
            cb_qm_rule(P, 6, cb_qm_x6, cb_qm_w6, u0, u1, v0, v1, w);
#else
        if (s <= (REAL)0.25 * d)
            cb_qm_rule(P, 4, cb_qm_x4, cb_qm_w4, u0, u1, v0, v1, w);
        else if (s <= (REAL)0.5 * d)
            cb_qm_rule(P, 6, cb_qm_x6, cb_qm_w6, u0, u1, v0, v1, w);
        else if (s <= (REAL)0.8 * d)
            cb_qm_rule(P, 8, cb_qm_x8, cb_qm_w8, u0, u1, v0, v1, w);
#endif
        else if (dep >= maxd || top + 4 >= CB_QM_STACK)
            return 0;
        else {
            const REAL hh = h / 2;
            for (int c = 0; c < 4; c++) {
                top++;
                su[top] = u0 + (c & 1 ? hh : 0);
                sv[top] = v0 + (c & 2 ? hh : 0);
                sd[top] = dep + 1;
            }
        }
    }
    return 1;
}

__kernel void cb_qmvc(__global const REAL *cv, uint nv, __global const REAL *qd,
                      __global const uint *qi, uint nq, __global const uint *ti, uint nt,
                      __global const REAL *pts, uint cnt, REAL tol_d, REAL thin,
                      __global REAL *out, __global int *flag, uint maxd)
{
    const size_t i = get_global_id(0);
    if (i >= cnt) return;
    const cb_qm_r3 x = (cb_qm_r3)(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
    __global REAL *row = out + i * (size_t)nv;
    int bad = 0;
    for (uint v = 0; v < nv; v++) {
        const cb_qm_r3 e = (cb_qm_r3)(cv[3 * v], cv[3 * v + 1], cv[3 * v + 2]) - x;
        bad |= dot(e, e) <= tol_d * tol_d;
        row[v] = 0;
    }
    for (uint q = 0; q < nq && !bad; q++) {
        __global const REAL *d = qd + 24 * (size_t)q;
        cb_qm_patch P;
        P.e0 = (cb_qm_r3)(d[0], d[1], d[2]) - x;
        P.a = (cb_qm_r3)(d[3], d[4], d[5]);
        P.b = (cb_qm_r3)(d[6], d[7], d[8]);
        P.c = (cb_qm_r3)(d[9], d[10], d[11]);
        P.N0 = (cb_qm_r3)(d[12], d[13], d[14]);
        P.Nu = (cb_qm_r3)(d[15], d[16], d[17]);
        P.Nv = (cb_qm_r3)(d[18], d[19], d[20]);
        REAL w[4] = {0, 0, 0, 0};
        if (!cb_qm_quad(&P, maxd, w)) {
            bad = 1;
            break;
        }
        for (int k = 0; k < 4; k++) row[qi[4 * q + k]] += w[k];
    }
    for (uint t = 0; t < nt && !bad; t++) {
        uint iv[3] = {ti[3 * t], ti[3 * t + 1], ti[3 * t + 2]};
        cb_qm_r3 e[3], u[3];
        REAL dmin = INFINITY;
        for (int k = 0; k < 3; k++) {
            e[k] = (cb_qm_r3)(cv[3 * iv[k]], cv[3 * iv[k] + 1], cv[3 * iv[k] + 2]) - x;
            REAL l = length(e[k]);
            dmin = fmin(dmin, l);
            u[k] = e[k] / l;
        }
        const cb_qm_r3 N = cross(e[1] - e[0], e[2] - e[0]);
        const REAL det = dot(N, e[0]), nl = length(N);
        if (!(nl > 0)) continue;
        if (fabs(det) < thin * nl * dmin) {
            bad = 1;
            break;
        }
        cb_qm_r3 X[3], m = (cb_qm_r3)(0, 0, 0);
        for (int k = 0; k < 3; k++) {
            const int a = (k + 1) % 3, b = (k + 2) % 3;
            X[k] = cross(e[a], e[b] - e[a]);
            const REAL hl = length(u[a] - u[b]) / 2;
            const REAL theta = 2 * asin(fmin(hl, (REAL)1));
            const REAL xl = length(X[k]);
            if (xl > 0) m += theta * X[k] / xl;
        }
        for (int k = 0; k < 3; k++) row[iv[k]] += dot(m, X[k]) / (2 * det);
    }
    ACCT s = 0;
    for (uint v = 0; v < nv && !bad; v++) s += (ACCT)row[v];
    flag[i] = bad || !(s != 0) || !isfinite(s);
}
