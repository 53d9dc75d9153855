/* Exact orientation predicates: a static floating-point filter (Shewchuk 1997,
 * error bounds of stage A) and, when it cannot decide, the determinant
 * evaluated exactly as a floating-point expansion. The exact stage translates
 * with error-free differences (two terms each) and multiplies expansions with
 * error-free products; products use fma(), which is exact by definition.
 * Relies on IEEE-754 double arithmetic in round-to-nearest without extended
 * precision or contraction (C11 on x86-64/aarch64 with -std=c11). */
#include "geom/predicates.h"

#include <math.h>

/* Largest expansions: a 2-term difference times a 16-term 2x2 minor is at
 * most 2 * 2 * 16 = 64 terms; three of them sum to at most 192. */
#define EXP_MAX 192

static void two_sum(double a, double b, double *x, double *y)
{
    double s = a + b;
    double bv = s - a;
    double av = s - bv;
    *x = s;
    *y = (a - av) + (b - bv);
}

static void two_diff(double a, double b, double *x, double *y)
{
    double s = a - b;
    double bv = a - s;
    double av = s + bv;
    *x = s;
    *y = (a - av) + (bv - b);
}

static void fast_two_sum(double a, double b, double *x, double *y)
{
    double s = a + b;
    *x = s;
    *y = b - (s - a);
}

static void two_product(double a, double b, double *x, double *y)
{
    double p = a * b;
    *x = p;
    *y = fma(a, b, -p);
}

/* h = e + b; h may alias e. Shewchuk's GROW-EXPANSION with zero elimination. */
static int grow_expansion(int elen, const double *e, double b, double *h)
{
    double q = b, qn, hh;
    int hi = 0;
    for (int i = 0; i < elen; i++) {
        double en = e[i];
        two_sum(q, en, &qn, &hh);
        q = qn;
        if (hh != 0.0) h[hi++] = hh;
    }
    if (q != 0.0 || hi == 0) h[hi++] = q;
    return hi;
}

/* h = e * b (h must not alias e). SCALE-EXPANSION with zero elimination. */
static int scale_expansion(int elen, const double *e, double b, double *h)
{
    double q, hh, p1, p0, sum;
    int hi = 0;
    two_product(e[0], b, &q, &hh);
    if (hh != 0.0) h[hi++] = hh;
    for (int i = 1; i < elen; i++) {
        two_product(e[i], b, &p1, &p0);
        two_sum(q, p0, &sum, &hh);
        if (hh != 0.0) h[hi++] = hh;
        fast_two_sum(p1, sum, &q, &hh);
        if (hh != 0.0) h[hi++] = hh;
    }
    if (q != 0.0 || hi == 0) h[hi++] = q;
    return hi;
}

/* h += f (h holds hlen terms and has room for hlen + flen). */
static int add_expansion(int hlen, double *h, int flen, const double *f)
{
    for (int i = 0; i < flen; i++) hlen = grow_expansion(hlen, h, f[i], h);
    return hlen;
}

/* h = e * f, h has room for 2 * elen * flen terms. */
static int mul_expansion(int elen, const double *e, int flen, const double *f, double *h)
{
    double t[2 * EXP_MAX];
    int hlen = 0;
    for (int i = 0; i < flen; i++) {
        int tlen = scale_expansion(elen, e, f[i], t);
        hlen = add_expansion(hlen, h, tlen, t);
    }
    return hlen;
}

static void negate(int n, double *e)
{
    for (int i = 0; i < n; i++) e[i] = -e[i];
}

static int expansion_sign(int n, const double *e)
{
    /* Zero-eliminated, increasing magnitude: the last term carries the sign. */
    double top = e[n - 1];
    return (top > 0.0) - (top < 0.0);
}

/* Exact a*d - b*c for 2-term expansions; out has room for 16 terms. */
static int minor2(const double *a, const double *b, const double *c, const double *d,
                  double *out)
{
    double p[8], q[8];
    int plen = mul_expansion(2, a, 2, d, p);
    int qlen = mul_expansion(2, b, 2, c, q);
    negate(qlen, q);
    for (int i = 0; i < plen; i++) out[i] = p[i];
    return add_expansion(plen, out, qlen, q);
}

static void diff2(double a, double b, double e[2])
{
    double x, y;
    two_diff(a, b, &x, &y);
    e[0] = y; /* smaller first */
    e[1] = x;
}

static int orient3d_exact(const double *a, const double *b, const double *c, const double *d)
{
    double ad[3][2], bd[3][2], cd[3][2];
    for (int k = 0; k < 3; k++) {
        diff2(a[k], d[k], ad[k]);
        diff2(b[k], d[k], bd[k]);
        diff2(c[k], d[k], cd[k]);
    }
    double m[16], t[64], det[EXP_MAX];
    int dlen = 0;
    /* ad.x (bd.y cd.z - bd.z cd.y) + bd.x (cd.y ad.z - cd.z ad.y)
     * + cd.x (ad.y bd.z - ad.z bd.y) */
    int mlen = minor2(bd[1], bd[2], cd[1], cd[2], m);
    int tlen = mul_expansion(2, ad[0], mlen, m, t);
    dlen = add_expansion(dlen, det, tlen, t);
    mlen = minor2(cd[1], cd[2], ad[1], ad[2], m);
    tlen = mul_expansion(2, bd[0], mlen, m, t);
    dlen = add_expansion(dlen, det, tlen, t);
    mlen = minor2(ad[1], ad[2], bd[1], bd[2], m);
    tlen = mul_expansion(2, cd[0], mlen, m, t);
    dlen = add_expansion(dlen, det, tlen, t);
    return expansion_sign(dlen, det);
}

int cbi_orient3d(const double a[3], const double b[3], const double c[3], const double d[3])
{
    /* Stage-A bound of Shewchuk's orient3d: (7 + 56 eps) eps * permanent. */
    static const double eps = 0x1p-53;
    const double errbound = (7.0 + 56.0 * eps) * eps;
    double adx = a[0] - d[0], ady = a[1] - d[1], adz = a[2] - d[2];
    double bdx = b[0] - d[0], bdy = b[1] - d[1], bdz = b[2] - d[2];
    double cdx = c[0] - d[0], cdy = c[1] - d[1], cdz = c[2] - d[2];
    double bdxcdy = bdx * cdy, cdxbdy = cdx * bdy;
    double cdxady = cdx * ady, adxcdy = adx * cdy;
    double adxbdy = adx * bdy, bdxady = bdx * ady;
    double det = adz * (bdxcdy - cdxbdy) + bdz * (cdxady - adxcdy) + cdz * (adxbdy - bdxady);
    double perm = (fabs(bdxcdy) + fabs(cdxbdy)) * fabs(adz) +
                  (fabs(cdxady) + fabs(adxcdy)) * fabs(bdz) +
                  (fabs(adxbdy) + fabs(bdxady)) * fabs(cdz);
    double bound = errbound * perm;
    if (det > bound) return 1;
    if (-det > bound) return -1;
    return orient3d_exact(a, b, c, d);
}

int cbi_orient2d(const double a[2], const double b[2], const double c[2])
{
    static const double eps = 0x1p-53;
    const double errbound = (3.0 + 16.0 * eps) * eps;
    double l = (a[0] - c[0]) * (b[1] - c[1]);
    double r = (a[1] - c[1]) * (b[0] - c[0]);
    double det = l - r;
    double bound = errbound * (fabs(l) + fabs(r));
    if (det > bound) return 1;
    if (-det > bound) return -1;
    double ac[2][2], bc[2][2], m[16];
    diff2(a[0], c[0], ac[0]);
    diff2(a[1], c[1], ac[1]);
    diff2(b[0], c[0], bc[0]);
    diff2(b[1], c[1], bc[1]);
    int mlen = minor2(ac[0], ac[1], bc[0], bc[1], m);
    return expansion_sign(mlen, m);
}

/* orient2d(a, b, p + (eps, eps^2)): the determinant is linear in p, so a zero
 * is broken by its derivative along the first coordinate, a1 - b1, then along
 * the second, b0 - a0 (signs of differences of doubles are exact). */
static int orient2d_sos(const double a[2], const double b[2], const double p[2])
{
    int s = cbi_orient2d(a, b, p);
    if (s) return s;
    if (a[1] != b[1]) return a[1] > b[1] ? 1 : -1;
    if (a[0] != b[0]) return b[0] > a[0] ? 1 : -1;
    return 0;
}

int cbi_axis_line_crosses(int axis, const double p[3], const double t0[3], const double t1[3],
                          const double t2[3], double bary[3])
{
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    const double a[2] = {t0[u], t0[v]}, b[2] = {t1[u], t1[v]}, c[2] = {t2[u], t2[v]};
    const double q[2] = {p[u], p[v]};
    int s0 = orient2d_sos(b, c, q), s1 = orient2d_sos(c, a, q), s2 = orient2d_sos(a, b, q);
    if (!s0 || s0 != s1 || s0 != s2) return 0;
    double w[3] = {(b[0] - q[0]) * (c[1] - q[1]) - (b[1] - q[1]) * (c[0] - q[0]),
                   (c[0] - q[0]) * (a[1] - q[1]) - (c[1] - q[1]) * (a[0] - q[0]),
                   (a[0] - q[0]) * (b[1] - q[1]) - (a[1] - q[1]) * (b[0] - q[0])};
    double sum = 0;
    for (int k = 0; k < 3; k++) {
        w[k] = s0 > 0 ? fmax(w[k], 0.0) : fmax(-w[k], 0.0);
        sum += w[k];
    }
    for (int k = 0; k < 3; k++) bary[k] = sum > 0 ? w[k] / sum : 1.0 / 3;
    return s0;
}
