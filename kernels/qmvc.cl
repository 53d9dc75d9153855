/* Quad mean value coordinates (Thiery, Memari, Boubekeur 2018) on a device,
 * VW points per work-item, as lib/coords/qmvc.c: per quad, the integral over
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
 * c = p0 - p1 + p2 - p3, N0 = a x b, Nu = a x c, Nv = c x b (3 each), the
 * radius about q(1/2, 1/2), 2 unused. qi[4 q]: the corners. ti[3 t]: the
 * triangles' corners.
 *
 * Speed: a quad far from all VW points of a work-item (the common case) is
 * one explicit-vector rule over the patch for all of them (PoCL does not
 * vectorize across work-items through the quadtree's loop); the others go
 * lane by lane. */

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

/* One quad at a far point vector: the tensor rule of order k over the whole
 * patch, every lane at once (the common case: a quad far from all VW
 * points). */
inline void cb_qm_rule_v(__global const REAL *d, REALV ex, REALV ey, REALV ez, int k,
                         __constant REAL *gx, __constant REAL *gw, REALV w[4])
{
    REALV a0 = 0, a1 = 0, a2 = 0, a3 = 0;
    for (int j = 0; j < k; j++) {
        const REAL v = (REAL)0.5 + (REAL)0.5 * gx[j];
        const REAL cxv = d[3] + v * d[9], cyv = d[4] + v * d[10], czv = d[5] + v * d[11];
        const REAL nxv = d[12] + v * d[18], nyv = d[13] + v * d[19], nzv = d[14] + v * d[20];
        const REALV bx = ex + v * d[6], by = ey + v * d[7], bz = ez + v * d[8];
        REALV s0 = 0, s1 = 0;
        for (int i = 0; i < k; i++) {
            const REAL u = (REAL)0.5 + (REAL)0.5 * gx[i];
            const REALV rx = bx + u * cxv, ry = by + u * cyv, rz = bz + u * czv;
            const REAL nx = nxv + u * d[15], ny = nyv + u * d[16], nz = nzv + u * d[17];
            const REALV r2 = rx * rx + ry * ry + rz * rz;
            const REALV f = gw[i] * (rx * nx + ry * ny + rz * nz) / (r2 * r2);
            s0 += f * (1 - u);
            s1 += f * u;
        }
        a0 += gw[j] * (1 - v) * s0;
        a1 += gw[j] * (1 - v) * s1;
        a2 += gw[j] * v * s1;
        a3 += gw[j] * v * s0;
    }
    w[0] = (REAL)0.25 * a0, w[1] = (REAL)0.25 * a1, w[2] = (REAL)0.25 * a2,
    w[3] = (REAL)0.25 * a3;
}

/* VW points per work-item: quads far from every lane by the vector rule
 * (rules and ratios as cb_qm_quad's root cell), the rest lane by lane as
 * cb_qmvc does. acc[(g nv + v) VW + l]: the unnormalized weight of vertex v
 * at point g VW + l. qd[21]: the patch's radius about its centre, qd[22..]
 * unused; px, py, pz padded to whole vectors. */
__kernel void cb_qmvc_v(__global const REAL *cv, uint nv, __global const REAL *qd,
                        __global const uint *qi, uint nq, __global const uint *ti, uint nt,
                        __global const REAL *px, __global const REAL *py,
                        __global const REAL *pz, uint cnt, REAL tol_d, REAL thin,
                        __global REAL *acc, __global int *flag, uint maxd)
{
    const size_t g = get_global_id(0);
    if (g * VW >= cnt) return;
    const REALV x = VLOADV(g, px), y = VLOADV(g, py), z = VLOADV(g, pz);
    __global REAL *ab = acc + g * (size_t)nv * VW;
    __private REAL xs[VW], ys[VW], zs[VW];
    VSTOREV(x, 0, xs);
    VSTOREV(y, 0, ys);
    VSTOREV(z, 0, zs);
    int bad[VW];
    for (int l = 0; l < VW; l++) bad[l] = 0;
    MASKV near = (MASKV)0;
    for (uint v = 0; v < nv; v++) {
        const REALV dx = cv[3 * v] - x, dy = cv[3 * v + 1] - y, dz = cv[3 * v + 2] - z;
        near |= dx * dx + dy * dy + dz * dz <= tol_d * tol_d;
        VSTOREV((REALV)0, v, ab);
    }
    {
        __private int nl[VW];
#if CB_FP64
        __private long nb[VW];
#else
        __private int nb[VW];
#endif
        VSTOREV(near, 0, nb);
        for (int l = 0; l < VW; l++) nl[l] = nb[l] != 0;
        for (int l = 0; l < VW; l++) bad[l] = nl[l];
    }
    for (uint q = 0; q < nq; q++) {
        __global const REAL *d = qd + 24 * (size_t)q;
        const REAL R = d[21];
        const REAL mx = d[0] + d[3] / 2 + d[6] / 2 + d[9] / 4;
        const REAL my = d[1] + d[4] / 2 + d[7] / 2 + d[10] / 4;
        const REAL mz = d[2] + d[5] / 2 + d[8] / 2 + d[11] / 4;
        const REALV ox = mx - x, oy = my - y, oz = mz - z;
        const REALV dist = sqrt(ox * ox + oy * oy + oz * oz) - R;
        const REAL sz = 2 * R;
        const REALV ex = d[0] - x, ey = d[1] - y, ez = d[2] - z;
        REALV w[4];
        int done = 1;
#if CB_FP64
        if (all(sz <= (REAL)0.25 * dist))
            cb_qm_rule_v(d, ex, ey, ez, 4, cb_qm_x4, cb_qm_w4, w);
        else if (all(sz <= (REAL)0.5 * dist))
            cb_qm_rule_v(d, ex, ey, ez, 6, cb_qm_x6, cb_qm_w6, w);
        else
            done = 0;
#else
        if (all(sz <= (REAL)0.08 * dist))
            cb_qm_rule_v(d, ex, ey, ez, 2, cb_qm_x2, cb_qm_w2, w);
        else if (all(sz <= (REAL)0.25 * dist))
            cb_qm_rule_v(d, ex, ey, ez, 3, cb_qm_x3, cb_qm_w3, w);
        else if (all(sz <= (REAL)0.5 * dist))
            cb_qm_rule_v(d, ex, ey, ez, 4, cb_qm_x4, cb_qm_w4, w);
        else
            done = 0;
#endif
        if (done) {
            for (int k = 0; k < 4; k++) {
                const uint v = qi[4 * q + k];
                VSTOREV(VLOADV(v, ab) + w[k], v, ab);
            }
            continue;
        }
        for (int l = 0; l < VW; l++) {
            if (bad[l] || g * VW + l >= cnt) continue;
            const cb_qm_r3 xl = (cb_qm_r3)(xs[l], ys[l], zs[l]);
            cb_qm_patch P;
            P.e0 = (cb_qm_r3)(d[0], d[1], d[2]) - xl;
            P.a = (cb_qm_r3)(d[3], d[4], d[5]);
            P.b = (cb_qm_r3)(d[6], d[7], d[8]);
            P.c = (cb_qm_r3)(d[9], d[10], d[11]);
            P.N0 = (cb_qm_r3)(d[12], d[13], d[14]);
            P.Nu = (cb_qm_r3)(d[15], d[16], d[17]);
            P.Nv = (cb_qm_r3)(d[18], d[19], d[20]);
            REAL wl[4] = {0, 0, 0, 0};
            if (!cb_qm_quad(&P, maxd, wl)) {
                bad[l] = 1;
                continue;
            }
            for (int k = 0; k < 4; k++) ab[(size_t)qi[4 * q + k] * VW + l] += wl[k];
        }
    }
    for (int l = 0; l < VW; l++) {
        if (g * VW + l >= cnt) break;
        const cb_qm_r3 xl = (cb_qm_r3)(xs[l], ys[l], zs[l]);
        for (uint t = 0; t < nt && !bad[l]; t++) {
            uint iv[3] = {ti[3 * t], ti[3 * t + 1], ti[3 * t + 2]};
            cb_qm_r3 e[3], u[3];
            REAL dmin = INFINITY;
            for (int k = 0; k < 3; k++) {
                e[k] = (cb_qm_r3)(cv[3 * iv[k]], cv[3 * iv[k] + 1], cv[3 * iv[k] + 2]) - xl;
                REAL len = length(e[k]);
                dmin = fmin(dmin, len);
                u[k] = e[k] / len;
            }
            const cb_qm_r3 N = cross(e[1] - e[0], e[2] - e[0]);
            const REAL det = dot(N, e[0]), nl2 = length(N);
            if (!(nl2 > 0)) continue;
            if (fabs(det) < thin * nl2 * dmin) {
                bad[l] = 1;
                break;
            }
            cb_qm_r3 X[3], m = (cb_qm_r3)(0, 0, 0);
            for (int k = 0; k < 3; k++) {
                const int a = (k + 1) % 3, b = (k + 2) % 3;
                X[k] = cross(e[a], e[b] - e[a]);
                const REAL hl = length(u[a] - u[b]) / 2;
                const REAL theta = 2 * asin(fmin(hl, (REAL)1));
                const REAL xl2 = length(X[k]);
                if (xl2 > 0) m += theta * X[k] / xl2;
            }
            for (int k = 0; k < 3; k++) ab[(size_t)iv[k] * VW + l] += dot(m, X[k]) / (2 * det);
        }
        ACCT s = 0;
        for (uint v = 0; v < nv && !bad[l]; v++) s += (ACCT)ab[(size_t)v * VW + l];
        flag[g * VW + l] = bad[l] || !(s != 0) || !isfinite(s);
    }
}
