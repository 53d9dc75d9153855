/* Mean value coordinates in 3D (Ju, Schaefer, Warren 2005), VW points per
 * work-item, in the vector form of their section 3.2 (as lib/mvc.c): the
 * integral of the sphere's normal over the projected triangle is
 * m = sum_k theta_k X_k / |X_k| (times 1/2), X_k = e_{k+1} x e_{k+2} taken
 * as e_{k+1} x (v_{k+2} - v_{k+1}) so it stays accurate near an edge,
 * theta_k = 2 asin(|u_{k+1} - u_{k+2}| / 2), and the unnormalized weights are
 * w_k = m . X_k / (2 det), det = N . e_0.
 *
 * Sharing: 1/|e| depends on a vertex and X, theta / |X| on an edge, so each
 * is computed once per point and kept in the work-item's scratch (the host
 * orders the work: tm[8 t + 3] has bit k set where corner k is the vertex's
 * first use, tm[8 t + 4 + k] = slot << 2 | flip << 1 | first for the edge
 * opposite corner k; an edge's slot is reused once its triangles are done, so
 * the live edges stay few and in cache). This leaves 1.5 asin per triangle
 * (one per edge) and one division, and the explicit vectors map onto SIMD.
 *
 * Scratch rows (VW values each): nv weights, nv inverse distances, the
 * flags, then 4 per edge slot (tm[8 nt] slots) (X, theta / |X|). At the end each point's row is
 * normalized and written row-major (OUTT, ncols = nv per point) into out,
 * with flag[i] = 1 for a point the host recomputes in fp64 with the
 * reference: within tol_d of a vertex, within eps_on of a triangle's plane
 * inside it (the surface), seeing a triangle as a sliver
 * (|det| < tau_flag d0 d1 d2, where this form cancels), or with a zero or
 * non-finite sum. tf[8 t] = { N (3), |N|, |g_0|, |g_1|, |g_2|, 0 }. */

__kernel void CB_KN(cb_mvc)(__global const REAL *cv, __global const uint *tm, uint nt,
                            uint nv, __global const REAL *tf, __global const REAL *px,
                            __global const REAL *py, __global const REAL *pz, REAL tol_d,
                            REAL eps_on, REAL tau_flag, uint cnt, CB_SCR REAL *scr,
                            __global OUTT *out, __global int *flag)
{
    size_t g = get_global_id(0);
    CB_SCR REAL *wb = scr + CB_SCR_OFFSET(2 * (size_t)nv + 1 + 4 * (size_t)tm[8 * nt]);
    CB_SCR REAL *rb = wb + (size_t)nv * VW, *fb = rb + (size_t)nv * VW, *eb = fb + VW;
    const REALV x = VLOADV(g, px), y = VLOADV(g, py), z = VLOADV(g, pz);
    for (uint v = 0; v < nv; v++) VSTOREV((REALV)0, v, wb);
    MASKV bad = (MASKV)0;
    const REALV one = (REALV)1, zero = (REALV)0;

    for (uint t = 0; t < nt; t++) {
        __global const uint *m8 = tm + 8 * (size_t)t;
        __global const REAL *f = tf + 8 * (size_t)t;
        const uint iv[3] = {m8[0], m8[1], m8[2]};
        const uint first = m8[3];
        REALV ex[3], ey[3], ez[3], r[3];
        for (int k = 0; k < 3; k++) {
            ex[k] = cv[3 * iv[k]] - x;
            ey[k] = cv[3 * iv[k] + 1] - y;
            ez[k] = cv[3 * iv[k] + 2] - z;
            if (first & (1u << k)) {
                REALV d = sqrt(ex[k] * ex[k] + ey[k] * ey[k] + ez[k] * ez[k]);
                bad |= d < tol_d;
                r[k] = one / d;
                VSTOREV(r[k], iv[k], rb);
            } else {
                r[k] = VLOADV(iv[k], rb);
            }
        }
        const REAL nx = f[0], ny = f[1], nz = f[2];
        REALV det = nx * ex[0] + ny * ey[0] + nz * ez[0];
        REALV adet = fabs(det);

        REALV Xx[3], Xy[3], Xz[3], q[3];
        for (int k = 0; k < 3; k++) {
            const uint code = m8[4 + k];
            CB_SCR REAL *es = eb + (size_t)(code >> 2) * 4 * VW;
            if (code & 1u) {
                const int a = (k + 1) % 3, b = (k + 2) % 3;
                const REAL gx = cv[3 * iv[b]] - cv[3 * iv[a]];
                const REAL gy = cv[3 * iv[b] + 1] - cv[3 * iv[a] + 1];
                const REAL gz = cv[3 * iv[b] + 2] - cv[3 * iv[a] + 2];
                REALV cx = ey[a] * gz - ez[a] * gy, cy = ez[a] * gx - ex[a] * gz,
                      cz = ex[a] * gy - ey[a] * gx;
                REALV qx = ex[a] * r[a] - ex[b] * r[b], qy = ey[a] * r[a] - ey[b] * r[b],
                      qz = ez[a] * r[a] - ez[b] * r[b];
                REALV th = (REAL)2 * asin(min((REAL)0.5 * sqrt(qx * qx + qy * qy + qz * qz), one));
                REALV l = sqrt(cx * cx + cy * cy + cz * cz);
                REALV qq = select(th / l, zero, l <= zero);
                VSTOREV(cx, 0, es); VSTOREV(cy, 1, es); VSTOREV(cz, 2, es); VSTOREV(qq, 3, es);
                Xx[k] = cx; Xy[k] = cy; Xz[k] = cz; q[k] = qq;
            } else {
                Xx[k] = VLOADV(0, es); Xy[k] = VLOADV(1, es); Xz[k] = VLOADV(2, es);
                q[k] = VLOADV(3, es);
            }
            if (code & 2u) { Xx[k] = -Xx[k]; Xy[k] = -Xy[k]; Xz[k] = -Xz[k]; }
        }
        /* On the triangle: in its plane and inside all three edges (rare:
         * tested only when some lane is near the plane). */
        const REAL slack = eps_on * f[3];
        MASKV inplane = adet <= slack;
        MASKV skip = det == zero;
        if (any(inplane)) {
            MASKV on = inplane;
            for (int k = 0; k < 3; k++)
                on &= nx * Xx[k] + ny * Xy[k] + nz * Xz[k] >= -slack * f[4 + k];
            bad |= on;
            skip |= on;
        }
        if (tau_flag > (REAL)0) bad |= adet * (r[0] * r[1] * r[2]) < tau_flag;

        REALV mx = q[0] * Xx[0] + q[1] * Xx[1] + q[2] * Xx[2];
        REALV my = q[0] * Xy[0] + q[1] * Xy[1] + q[2] * Xy[2];
        REALV mz = q[0] * Xz[0] + q[1] * Xz[1] + q[2] * Xz[2];
        REALV inv = select((REAL)0.5 / select(det, one, skip), zero, skip);
        for (int k = 0; k < 3; k++)
            VSTOREV(VLOADV(iv[k], wb) + (mx * Xx[k] + my * Xy[k] + mz * Xz[k]) * inv, iv[k], wb);
    }

    /* Normalize and write this work-item's points row-major. */
    VSTOREV(select(zero, one, bad), 0, fb);
    for (uint l = 0; l < VW; l++) {
        size_t i = g * VW + l;
        if (i >= cnt) break;
        OUTT s = 0;
        for (uint v = 0; v < nv; v++) s += (OUTT)wb[v * VW + l];
        int fl = fb[l] != (REAL)0 || !(s != 0) || !isfinite(s);
        OUTT rs = fl ? (OUTT)0 : (OUTT)1 / s;
        __global OUTT *o = out + i * nv;
        for (uint v = 0; v < nv; v++) o[v] = (OUTT)wb[v * VW + l] * rs;
        flag[i] = fl;
    }
}
