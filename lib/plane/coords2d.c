/* Coordinates in the plane, fp64: mean value coordinates for arbitrary
 * polygons (Hormann & Floater 2006) and 2D Green coordinates (Lipman, Levin
 * & Cohen-Or 2008, Appendix: the 2D case), docs/REFERENCES.md. */
#include "plane/plane.h"

#include "core/internal.h"

#include <math.h>
#include <string.h>

static double cage_scale(const cb_cage2d *c)
{
    double lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
    for (size_t i = 0; i < c->n; i++)
        for (int k = 0; k < 2; k++) {
            lo[k] = fmin(lo[k], c->xy[2 * i + k]);
            hi[k] = fmax(hi[k], c->xy[2 * i + k]);
        }
    return hypot(hi[0] - lo[0], hi[1] - lo[1]);
}

/* One point: w holds n doubles; s and r are scratch of 2n and n. */
static void mvc_point(const cb_cage2d *c, const double x[2], double scale, double *w, double *s,
                      double *r)
{
    size_t n = c->n;
    memset(w, 0, n * sizeof *w);
    for (size_t i = 0; i < n; i++) {
        s[2 * i] = c->xy[2 * i] - x[0];
        s[2 * i + 1] = c->xy[2 * i + 1] - x[1];
        r[i] = sqrt(s[2 * i] * s[2 * i] + s[2 * i + 1] * s[2 * i + 1]);
        if (r[i] <= 1e-14 * scale) {
            w[i] = 1;
            return;
        }
    }
    for (size_t i = 0; i < n; i++) {
        size_t k = (i + 1) % n;
        double det = s[2 * i] * s[2 * k + 1] - s[2 * i + 1] * s[2 * k];
        double dot = s[2 * i] * s[2 * k] + s[2 * i + 1] * s[2 * k + 1];
        if (fabs(det) <= 1e-14 * r[i] * r[k] && dot < 0) { /* on edge i */
            w[i] = r[k] / (r[i] + r[k]);
            w[k] = r[i] / (r[i] + r[k]);
            return;
        }
    }
    /* tan(alpha_i / 2) = det / (r_i r_{i+1} + dot): no cancellation away
     * from alpha = pi, which is the edge case above. */
    double sum = 0, tprev;
    {
        size_t i = n - 1, k = 0;
        double det = s[2 * i] * s[2 * k + 1] - s[2 * i + 1] * s[2 * k];
        double dot = s[2 * i] * s[2 * k] + s[2 * i + 1] * s[2 * k + 1];
        tprev = det / (r[i] * r[k] + dot);
    }
    for (size_t i = 0; i < n; i++) {
        size_t k = (i + 1) % n;
        double det = s[2 * i] * s[2 * k + 1] - s[2 * i + 1] * s[2 * k];
        double dot = s[2 * i] * s[2 * k] + s[2 * i + 1] * s[2 * k + 1];
        double t = det / (r[i] * r[k] + dot);
        w[i] = (tprev + t) / r[i];
        sum += w[i];
        tprev = t;
    }
    for (size_t i = 0; i < n; i++) w[i] /= sum;
}

cb_result cb_mvc2d(const cb_cage2d *cage, const double *pts, size_t npts, double *w,
                   cb_error *err)
{
    if (cage->n < 3) return cbi_err(err, CB_ERR_INVALID, "a 2D cage needs at least 3 vertices");
    double *s = cbi_alloc_array(3 * cage->n, sizeof *s);
    if (!s) return cbi_err(err, CB_ERR_NOMEM, "out of memory");
    double scale = cage_scale(cage);
    for (size_t p = 0; p < npts; p++)
        mvc_point(cage, pts + 2 * p, scale, w + p * cage->n, s, s + 2 * cage->n);
    free(s);
    return CB_OK;
}

/* Green coordinates of one point, the integrals of the paper's Appendix in
 * each edge's frame: u along the edge from its first vertex, h the signed
 * distance along its outward normal, theta the signed angle the edge
 * subtends (atan2: no cancellation near the boundary). On an edge (h = 0)
 * theta is the limit from inside, -pi. Returns 0 at a vertex. */
static int green_raw(const cb_cage2d *c, const double x[2], double *phi, double *psi)
{
    size_t n = c->n;
    memset(phi, 0, n * sizeof *phi);
    /* psi first holds log |v_i - x|^2, shared by the two edges at v_i */
    for (size_t i = 0; i < n; i++) {
        double dx = c->xy[2 * i] - x[0], dy = c->xy[2 * i + 1] - x[1], r2 = dx * dx + dy * dy;
        if (r2 == 0) return 0;
        psi[i] = log(r2);
    }
    double log0 = psi[0];
    for (size_t j = 0; j < n; j++) {
        size_t k = (j + 1) % n;
        const double *v0 = c->xy + 2 * j, *v1 = c->xy + 2 * k;
        double ex = v1[0] - v0[0], ey = v1[1] - v0[1], L = hypot(ex, ey);
        double dx = x[0] - v0[0], dy = x[1] - v0[1];
        double u = (dx * ex + dy * ey) / L, h = (dx * ey - dy * ex) / L;
        double a = -u, b = L - u;
        double la = psi[j], lb = k ? psi[k] : log0;
        double theta = h == 0 ? (a * b < 0 ? -M_PI : 0) : atan2((b - a) * h, h * h + a * b);
        double I1 = 0.5 * (lb - la);
        phi[j] -= (b * theta - h * I1) / (2 * M_PI * L);
        phi[k] -= (h * I1 - a * theta) / (2 * M_PI * L);
        psi[j] = -(b * lb - a * la - 2 * L + 2 * h * theta) / (4 * M_PI);
    }
    return 1;
}

cb_result cb_green2d(const cb_cage2d *cage, const double *pts, size_t npts, double *phi,
                     double *psi, cb_error *err)
{
    size_t n = cage->n;
    if (n < 3) return cbi_err(err, CB_ERR_INVALID, "a 2D cage needs at least 3 vertices");
    double scale = cage_scale(cage);
    for (size_t p = 0; p < npts; p++) {
        double x[2] = {pts[2 * p], pts[2 * p + 1]};
        double *ph = phi + p * n, *ps = psi + p * n;
        size_t j;
        double t;
        double d = cbi_cage2d_nearest(cage, x, &j, &t);
        int inside = d <= 1e-12 * scale || cbi_cage2d_inside(cage, x);
        if (!green_raw(cage, x, ph, ps)) {
            /* At a vertex: the limit from inside, along the bisector of the
             * inward normals of its two edges. */
            size_t i = t > 0.5 ? (j + 1) % n : j, h = (i + n - 1) % n, k = (i + 1) % n;
            const double *vh = cage->xy + 2 * h, *vi = cage->xy + 2 * i, *vk = cage->xy + 2 * k;
            double ax = vi[0] - vh[0], ay = vi[1] - vh[1], la = hypot(ax, ay);
            double bx = vk[0] - vi[0], by = vk[1] - vi[1], lb = hypot(bx, by);
            double nx = -ay / la - by / lb, ny = ax / la + bx / lb, ln = hypot(nx, ny);
            if (!(ln > 0)) nx = -ay / la, ny = ax / la, ln = 1;
            x[0] = vi[0] + 1e-9 * scale * nx / ln;
            x[1] = vi[1] + 1e-9 * scale * ny / ln;
            inside = 1;
            if (!green_raw(cage, x, ph, ps))
                return cbi_err(err, CB_ERR_INTERNAL, "Green coordinates: point %zu at a vertex",
                               p);
        }
        if (!inside) {
            /* Extension across edge j (op. cit. §3.4): add the similarity
             * of the edge, so identity and similarities stay exact. */
            const double *v0 = cage->xy + 2 * j, *v1 = cage->xy + 2 * ((j + 1) % n);
            double ax = v1[0] - v0[0], ay = v1[1] - v0[1], Q = ax * ax + ay * ay;
            double ex = x[0] - v0[0], ey = x[1] - v0[1];
            double al = (ex * ax + ey * ay) / Q;
            double ga = (ex * ay - ey * ax) / sqrt(Q);
            ph[j] += 1 - al;
            ph[(j + 1) % n] += al;
            ps[j] += ga;
        }
    }
    return CB_OK;
}

cb_result cb_green2d_apply(const cb_cage2d *rest, const cb_cage2d *def, const double *phi,
                           const double *psi, size_t npts, double *out, cb_error *err)
{
    size_t n = rest->n;
    if (def->n != n)
        return cbi_err(err, CB_ERR_MISMATCH,
                       "deformed cage has %zu vertices, the rest cage %zu", def->n, n);
    double *t = cbi_alloc_array(2 * n, sizeof *t);
    if (!t) return cbi_err(err, CB_ERR_NOMEM, "out of memory");
    for (size_t j = 0; j < n; j++) {
        size_t k = (j + 1) % n;
        double rx = rest->xy[2 * k] - rest->xy[2 * j],
               ry = rest->xy[2 * k + 1] - rest->xy[2 * j + 1];
        double dx = def->xy[2 * k] - def->xy[2 * j],
               dy = def->xy[2 * k + 1] - def->xy[2 * j + 1];
        /* s_j n'_j = (|d| / |r|) (dy, -dx) / |d| */
        double lr = hypot(rx, ry);
        t[2 * j] = dy / lr;
        t[2 * j + 1] = -dx / lr;
    }
    for (size_t p = 0; p < npts; p++) {
        double x = 0, y = 0;
        const double *ph = phi + p * n, *ps = psi + p * n;
        for (size_t i = 0; i < n; i++) {
            x += ph[i] * def->xy[2 * i] + ps[i] * t[2 * i];
            y += ph[i] * def->xy[2 * i + 1] + ps[i] * t[2 * i + 1];
        }
        out[2 * p] = x;
        out[2 * p + 1] = y;
    }
    free(t);
    return CB_OK;
}
