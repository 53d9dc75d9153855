/* 2D coordinates at points, applied to a deformed cage: one point per
 * work-item, the moved position out (the warp needs no weight rows).
 * method 0: mean value coordinates (Hormann & Floater 2006, tan(a/2) =
 * det / (r r' + dot)); 1: Green coordinates in the plane (Lipman, Levin &
 * Cohen-Or 2008, the edge integrals in each edge's frame). Coordinates are
 * relative to the cage's centre (the host subtracts it). Green's points
 * outside the cage add the similarity of their nearest edge (the extension
 * of op. cit. §3.4). A point near a vertex or an edge is flagged for the
 * host's fp64 path. */

__kernel void cb_map2d(uint method, uint n, __global const REAL *rest, __global const REAL *def,
                       __global const REAL *tn, uint np, __global const REAL *px,
                       __global const REAL *py, REAL eps, REAL tau, __global REAL *ox,
                       __global REAL *oy, __global uchar *flag)
{
    uint i = get_global_id(0);
    if (i >= np) return;
    REAL x = px[i], y = py[i];
    REAL fx = 0, fy = 0;
    uchar bad = 0;
    if (method == 0) {
        REAL sxl = rest[2 * (n - 1)] - x, syl = rest[2 * (n - 1) + 1] - y;
        REAL sx = rest[0] - x, sy = rest[1] - y;
        REAL rl = sqrt(sxl * sxl + syl * syl), r = sqrt(sx * sx + sy * sy);
        REAL den = rl * r + sxl * sx + syl * sy;
        if (rl < eps || r < eps || den <= tau * rl * r) bad = 1;
        REAL tprev = (sxl * sy - syl * sx) / den, sum = 0;
        for (uint j = 0; j < n && !bad; j++) {
            uint k = j + 1 == n ? 0 : j + 1;
            REAL kx = rest[2 * k] - x, ky = rest[2 * k + 1] - y;
            REAL rk = sqrt(kx * kx + ky * ky);
            REAL d = r * rk + sx * kx + sy * ky;
            if (rk < eps || d <= tau * r * rk) bad = 1;
            REAL t = (sx * ky - sy * kx) / d;
            REAL w = (tprev + t) / r;
            sum += w;
            fx += w * def[2 * j];
            fy += w * def[2 * j + 1];
            tprev = t;
            sx = kx, sy = ky, r = rk;
        }
        fx /= sum;
        fy /= sum;
    } else {
        REAL dx0 = rest[0] - x, dy0 = rest[1] - y;
        REAL l0 = log(dx0 * dx0 + dy0 * dy0), la = l0, dmin = INFINITY, d2 = INFINITY;
        REAL nu = 0, nh = 0, nl = 1;
        uint nj = 0;
        int crossings = 0;
        for (uint j = 0; j < n; j++) {
            uint k = j + 1 == n ? 0 : j + 1;
            REAL ax = rest[2 * j], ay = rest[2 * j + 1], bx = rest[2 * k], by = rest[2 * k + 1];
            if ((ay > y) != (by > y) && x < (bx - ax) * (y - ay) / (by - ay) + ax) crossings++;
            REAL ex = bx - ax, ey = by - ay, L = sqrt(ex * ex + ey * ey);
            REAL qx = x - ax, qy = y - ay;
            REAL u = (qx * ex + qy * ey) / L, h = (qx * ey - qy * ex) / L;
            REAL uc = clamp(u, (REAL)0, L);
            REAL dist = sqrt((u - uc) * (u - uc) + h * h);
            if (dist < dmin)
                d2 = dmin, dmin = dist, nj = j, nu = u, nh = h, nl = L;
            else if (dist < d2)
                d2 = dist;
            REAL a = -u, b = L - u;
            REAL kx = bx - x, ky = by - y;
            REAL lb = k ? log(kx * kx + ky * ky) : l0;
            REAL th = atan2((b - a) * h, h * h + a * b);
            REAL I1 = (REAL)0.5 * (lb - la);
            REAL pj = -(b * th - h * I1) / (2 * CB_PI * L);
            REAL pk = -(h * I1 - a * th) / (2 * CB_PI * L);
            REAL ps = -(b * lb - a * la - 2 * L + 2 * h * th) / (4 * CB_PI);
            fx += pj * def[2 * j] + pk * def[2 * k] + ps * tn[2 * j];
            fy += pj * def[2 * j + 1] + pk * def[2 * k + 1] + ps * tn[2 * j + 1];
            la = lb;
        }
        if (dmin < eps) bad = 1;
        /* Outside, the extension is that of the nearest edge: where two
         * edges are about as near (a vertex's region, the medial axis) the
         * host decides, so that both engines pick the same one. */
        if (!(crossings & 1) && (nu <= 0 || nu >= nl || d2 - dmin <= (REAL)1e-4 * dmin))
            bad = 1;
        if (!(crossings & 1)) {
            uint nk = nj + 1 == n ? 0 : nj + 1;
            REAL al = nu / nl;
            fx += (1 - al) * def[2 * nj] + al * def[2 * nk] + nh * tn[2 * nj];
            fy += (1 - al) * def[2 * nj + 1] + al * def[2 * nk + 1] + nh * tn[2 * nj + 1];
        }
    }
    ox[i] = fx;
    oy[i] = fy;
    flag[i] = bad;
}
