/* Green coordinates (Lipman, Levin, Cohen-Or 2008) in Urago's closed form,
 * VW points per work-item. Per face t the host passes fd[16 t ...] =
 * { n (3), area, n x d_0 (3), n x d_1 (3), n x d_2 (3), |d_0|, |d_1|, |d_2| }
 * with d_k = v_{k+1} - v_{k+2}. Output: one contiguous block of
 * (nv + nt + 2) x VW values per work-item, rows:
 * phi (nv rows, accumulated), psi (nt rows), then the summed solid-angle
 * fraction (the winding number up to sign: ~0 outside, the host extends those
 * points), then a flag for points the host recomputes in fp64: within tol_d
 * of a vertex, with R_k - |d_k| < eps_e |d_k| (on or very near an edge) or with |Omega| > 2 pi (1 - eps_f) (near a face). */

__kernel void cb_green(__global const REAL *cv, __global const uint *tris, uint nt,
                       uint nv, __global const REAL *fd, __global const REAL *px,
                       __global const REAL *py, __global const REAL *pz,
                       REAL tol_d, REAL eps_e, REAL eps_f, __global REAL *w)
{
    size_t g = get_global_id(0);
    /* This work-item's rows: a contiguous block (nv + nt + 2) x VW. */
    __global REAL *wb = w + g * ((size_t)nv + nt + 2) * VW;
    const REALV x = VLOADV(g, px), y = VLOADV(g, py), z = VLOADV(g, pz);
    for (uint v = 0; v < nv; v++) VSTOREV((REALV)0, v, wb);
    MASKV bad = (MASKV)0;
    const REALV one = (REALV)1, zero = (REALV)0;
    REALV wn = zero;
    const REAL inv4pi = (REAL)0.25 / CB_PI;
    const REAL faceom = (REAL)2 * CB_PI * ((REAL)1 - eps_f);

    for (uint t = 0; t < nt; t++) {
        uint i0 = tris[3 * t], i1 = tris[3 * t + 1], i2 = tris[3 * t + 2];
        __global const REAL *f = fd + 16 * (size_t)t;
        const REAL nx = f[0], ny = f[1], nz = f[2], area = f[3];
        REALV ax = cv[3 * i0] - x, ay = cv[3 * i0 + 1] - y, az = cv[3 * i0 + 2] - z;
        REALV bx = cv[3 * i1] - x, by = cv[3 * i1 + 1] - y, bz = cv[3 * i1 + 2] - z;
        REALV cx = cv[3 * i2] - x, cy = cv[3 * i2 + 1] - y, cz = cv[3 * i2 + 2] - z;
        REALV l0 = sqrt(ax * ax + ay * ay + az * az);
        REALV l1 = sqrt(bx * bx + by * by + bz * bz);
        REALV l2 = sqrt(cx * cx + cy * cy + cz * cz);
        bad |= (l0 < tol_d) | (l1 < tol_d) | (l2 < tol_d);

        /* d_k = v_{k+1} - v_{k+2}; J_k = e_{k+2} x e_{k+1} = e_{k+2} x d_k,
         * the second form stays accurate when p is near the edge. */
        const REAL d0x = cv[3 * i1] - cv[3 * i2], d0y = cv[3 * i1 + 1] - cv[3 * i2 + 1],
                   d0z = cv[3 * i1 + 2] - cv[3 * i2 + 2];
        const REAL d1x = cv[3 * i2] - cv[3 * i0], d1y = cv[3 * i2 + 1] - cv[3 * i0 + 1],
                   d1z = cv[3 * i2 + 2] - cv[3 * i0 + 2];
        const REAL d2x = cv[3 * i0] - cv[3 * i1], d2y = cv[3 * i0 + 1] - cv[3 * i1 + 1],
                   d2z = cv[3 * i0 + 2] - cv[3 * i1 + 2];
        REALV j0x = cy * d0z - cz * d0y, j0y = cz * d0x - cx * d0z, j0z = cx * d0y - cy * d0x;
        REALV j1x = ay * d1z - az * d1y, j1y = az * d1x - ax * d1z, j1z = ax * d1y - ay * d1x;
        REALV j2x = by * d2z - bz * d2y, j2y = bz * d2x - bx * d2z, j2z = bx * d2y - by * d2x;
        REALV det = -(ax * j0x + ay * j0y + az * j0z); /* e0 . (e1 x e2) */
        REALV ab0 = bx * cx + by * cy + bz * cz; /* e1 . e2 */
        REALV ab1 = cx * ax + cy * ay + cz * az; /* e2 . e0 */
        REALV ab2 = ax * bx + ay * by + az * bz; /* e0 . e1 */
        REALV den = l0 * l1 * l2 + ab2 * l2 + ab1 * l1 + ab0 * l0;
        REALV om2 = atan2(det, den); /* Omega / 2 */
        bad |= (REAL)2 * fabs(om2) > faceom;
        REALV om = om2 * ((REAL)2 * inv4pi);
        wn += om;

        /* R_k - |d_k| cancels when p nears the edge's interior (e_{k+1} and
         * e_{k+2} opposite); then use 2 |J_k|^2 / ((l l - ab)(R_k + |d_k|)). */
        REALV r0 = l1 + l2, r1 = l2 + l0, r2 = l0 + l1;
        const REAL e0 = f[13], e1 = f[14], e2 = f[15];
        REALV g0 = select(r0 - e0, (REAL)2 * (j0x * j0x + j0y * j0y + j0z * j0z) /
                                       ((l1 * l2 - ab0) * (r0 + e0)), ab0 < zero);
        REALV g1 = select(r1 - e1, (REAL)2 * (j1x * j1x + j1y * j1y + j1z * j1z) /
                                       ((l2 * l0 - ab1) * (r1 + e1)), ab1 < zero);
        REALV g2 = select(r2 - e2, (REAL)2 * (j2x * j2x + j2y * j2y + j2z * j2z) /
                                       ((l0 * l1 - ab2) * (r2 + e2)), ab2 < zero);
        MASKV edge = !(g0 > eps_e * e0) | !(g1 > eps_e * e1) | !(g2 > eps_e * e2);
        bad |= edge;
        g0 = select(g0, one, edge); g1 = select(g1, one, edge); g2 = select(g2, one, edge);
        REALV q0 = log((r0 + e0) / g0) * (inv4pi / e0);
        REALV q1 = log((r1 + e1) / g1) * (inv4pi / e1);
        REALV q2 = log((r2 + e2) / g2) * (inv4pi / e2);

        REALV pxv = -om * nx + q0 * f[4] + q1 * f[7] + q2 * f[10];
        REALV pyv = -om * ny + q0 * f[5] + q1 * f[8] + q2 * f[11];
        REALV pzv = -om * nz + q0 * f[6] + q1 * f[9] + q2 * f[12];
        REALV jn0 = j0x * nx + j0y * ny + j0z * nz;
        REALV jn1 = j1x * nx + j1y * ny + j1z * nz;
        REALV jn2 = j2x * nx + j2y * ny + j2z * nz;
        const REAL inv2a = (REAL)0.5 / area;
        REALV psi = -om * det * ((REAL)0.5 / area) - (q0 * jn0 + q1 * jn1 + q2 * jn2);
        VSTOREV(psi, nv + t, wb);
        VSTOREV(VLOADV(i0, wb) + (pxv * j0x + pyv * j0y + pzv * j0z) * inv2a, i0, wb);
        VSTOREV(VLOADV(i1, wb) + (pxv * j1x + pyv * j1y + pzv * j1z) * inv2a, i1, wb);
        VSTOREV(VLOADV(i2, wb) + (pxv * j2x + pyv * j2y + pzv * j2z) * inv2a, i2, wb);
    }
    VSTOREV(wn, nv + nt, wb);
    VSTOREV(select(zero, one, bad), nv + nt + 1, wb);
}
