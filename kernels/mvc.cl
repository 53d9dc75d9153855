/* Mean value coordinates in 3D (Ju, Schaefer, Warren 2005), VW points per
 * work-item, in the vector form of their section 3.2 (as lib/mvc.c): the
 * integral of the sphere's normal over the projected triangle is
 * m = sum_k theta_k X_k / |X_k| (times 1/2), X_k = e_{k+1} x e_{k+2} taken
 * as e_{k+1} x (v_{k+2} - v_{k+1}) so it stays accurate near an edge,
 * theta_k = 2 asin(|u_{k+1} - u_{k+2}| / 2), and the unnormalized weights are
 * w_k = m . X_k / (2 det), det = N . e_0. The three asin are the only
 * transcendental calls, so the explicit vectors map onto SIMD.
 *
 * Output: each work-item writes one contiguous block of (nv + 1) x VW values
 * (cache- and TLB-friendly accumulation): nv rows of unnormalized weights
 * (the host normalizes), then one row of flags. A flagged point is recomputed by
 * the host in fp64 with the reference: within tol_d of a vertex, within
 * eps_on of a triangle's plane inside it (the surface), or seeing a triangle
 * as a sliver, |det| < tau_flag d0 d1 d2, where this form cancels. Slivers
 * thinner than tau_drop add nothing (their true contribution is of that
 * order, JSW's |s| ~ 0 case). */

__kernel void cb_mvc(__global const REAL *cv, __global const uint *tris, uint nt,
                     uint nv, __global const REAL *px, __global const REAL *py,
                     __global const REAL *pz, REAL tol_d, REAL eps_on,
                     REAL tau_flag, REAL tau_drop, __global REAL *w)
{
    size_t g = get_global_id(0);
    /* This work-item's rows: a contiguous block (nv + 1) x VW. */
    __global REAL *wb = w + g * ((size_t)nv + 1) * VW;
    const REALV x = VLOADV(g, px), y = VLOADV(g, py), z = VLOADV(g, pz);
    for (uint v = 0; v < nv; v++) VSTOREV((REALV)0, v, wb);
    MASKV bad = (MASKV)0;
    const REALV one = (REALV)1, zero = (REALV)0;

    for (uint t = 0; t < nt; t++) {
        uint i0 = tris[3 * t], i1 = tris[3 * t + 1], i2 = tris[3 * t + 2];
        const REAL v0x = cv[3 * i0], v0y = cv[3 * i0 + 1], v0z = cv[3 * i0 + 2];
        const REAL v1x = cv[3 * i1], v1y = cv[3 * i1 + 1], v1z = cv[3 * i1 + 2];
        const REAL v2x = cv[3 * i2], v2y = cv[3 * i2 + 1], v2z = cv[3 * i2 + 2];
        /* g_k = v_{k+2} - v_{k+1}; N = (v1 - v0) x (v2 - v0). */
        const REAL g0x = v2x - v1x, g0y = v2y - v1y, g0z = v2z - v1z;
        const REAL g1x = v0x - v2x, g1y = v0y - v2y, g1z = v0z - v2z;
        const REAL g2x = v1x - v0x, g2y = v1y - v0y, g2z = v1z - v0z;
        const REAL nx = g2y * (-g1z) - g2z * (-g1y);
        const REAL ny = g2z * (-g1x) - g2x * (-g1z);
        const REAL nz = g2x * (-g1y) - g2y * (-g1x);
        const REAL nl = sqrt(nx * nx + ny * ny + nz * nz);

        REALV ax = v0x - x, ay = v0y - y, az = v0z - z;
        REALV bx = v1x - x, by = v1y - y, bz = v1z - z;
        REALV cx = v2x - x, cy = v2y - y, cz = v2z - z;
        REALV d0 = sqrt(ax * ax + ay * ay + az * az);
        REALV d1 = sqrt(bx * bx + by * by + bz * bz);
        REALV d2 = sqrt(cx * cx + cy * cy + cz * cz);
        MASKV near = (d0 < tol_d) | (d1 < tol_d) | (d2 < tol_d);

        /* X_0 = e1 x g0, X_1 = e2 x g1, X_2 = e0 x g2. */
        REALV x0x = by * g0z - bz * g0y, x0y = bz * g0x - bx * g0z, x0z = bx * g0y - by * g0x;
        REALV x1x = cy * g1z - cz * g1y, x1y = cz * g1x - cx * g1z, x1z = cx * g1y - cy * g1x;
        REALV x2x = ay * g2z - az * g2y, x2y = az * g2x - ax * g2z, x2z = ax * g2y - ay * g2x;
        REALV det = nx * ax + ny * ay + nz * az;
        REALV adet = fabs(det);
        /* On the triangle: in its plane and inside all three edges. */
        REALV b0 = nx * x0x + ny * x0y + nz * x0z;
        REALV b1 = nx * x1x + ny * x1y + nz * x1z;
        REALV b2 = nx * x2x + ny * x2y + nz * x2z;
        REALV slack = (REALV)(eps_on * nl);
        MASKV on = (adet <= eps_on * nl) & (b0 >= -slack * sqrt(g0x * g0x + g0y * g0y + g0z * g0z)) &
                   (b1 >= -slack * sqrt(g1x * g1x + g1y * g1y + g1z * g1z)) &
                   (b2 >= -slack * sqrt(g2x * g2x + g2y * g2y + g2z * g2z));
        REALV vol = d0 * d1 * d2;
        MASKV thin = adet < tau_flag * vol;
        bad |= near | on | thin;
        MASKV skip = near | on | (adet <= tau_drop * vol);

        REALV r0 = one / select(d0, one, near), r1 = one / select(d1, one, near),
              r2 = one / select(d2, one, near);
        REALV u0x = ax * r0, u0y = ay * r0, u0z = az * r0;
        REALV u1x = bx * r1, u1y = by * r1, u1z = bz * r1;
        REALV u2x = cx * r2, u2y = cy * r2, u2z = cz * r2;
        REALV qx = u1x - u2x, qy = u1y - u2y, qz = u1z - u2z;
        REALV th0 = (REAL)2 * asin(min((REAL)0.5 * sqrt(qx * qx + qy * qy + qz * qz), one));
        qx = u2x - u0x; qy = u2y - u0y; qz = u2z - u0z;
        REALV th1 = (REAL)2 * asin(min((REAL)0.5 * sqrt(qx * qx + qy * qy + qz * qz), one));
        qx = u0x - u1x; qy = u0y - u1y; qz = u0z - u1z;
        REALV th2 = (REAL)2 * asin(min((REAL)0.5 * sqrt(qx * qx + qy * qy + qz * qz), one));
        REALV l0 = sqrt(x0x * x0x + x0y * x0y + x0z * x0z);
        REALV l1 = sqrt(x1x * x1x + x1y * x1y + x1z * x1z);
        REALV l2 = sqrt(x2x * x2x + x2y * x2y + x2z * x2z);
        th0 = select(th0 / l0, zero, l0 <= zero);
        th1 = select(th1 / l1, zero, l1 <= zero);
        th2 = select(th2 / l2, zero, l2 <= zero);
        REALV mx = th0 * x0x + th1 * x1x + th2 * x2x;
        REALV my = th0 * x0y + th1 * x1y + th2 * x2y;
        REALV mz = th0 * x0z + th1 * x1z + th2 * x2z;
        REALV inv = (REAL)0.5 / select(det, one, skip);
        REALV w0 = select((mx * x0x + my * x0y + mz * x0z) * inv, zero, skip);
        REALV w1 = select((mx * x1x + my * x1y + mz * x1z) * inv, zero, skip);
        REALV w2 = select((mx * x2x + my * x2y + mz * x2z) * inv, zero, skip);
        VSTOREV(VLOADV(i0, wb) + w0, i0, wb);
        VSTOREV(VLOADV(i1, wb) + w1, i1, wb);
        VSTOREV(VLOADV(i2, wb) + w2, i2, wb);
    }
    VSTOREV(select(zero, one, bad), nv, wb);
}
