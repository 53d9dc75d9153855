/* Green coordinates (Lipman, Levin, Cohen-Or, "Green Coordinates",
 * SIGGRAPH 2008), in Urago's closed form (see shared/GUIDE.md section 3).
 *
 * For a triangle (v0, v1, v2), outward unit normal n, area A, e_k = v_k - p,
 * d_k = v_{k+1} - v_{k+2} and J_k = e_{k+2} x e_{k+1}:
 *   omega = solid angle / 4 pi (Van Oosterom-Strackee atan2 form)
 *   C_k   = ln((R_k + |d_k|) / (R_k - |d_k|)) / (4 pi |d_k|),  R_k = |e_{k+1}| + |e_{k+2}|
 *   P     = -omega n + sum_k C_k (n x d_k)
 *   psi_t = -omega (n . e_0) - sum_k C_k (J_k . n)        (-3 omega V / A = -omega h)
 *   phi_k += (P . J_k) / (2A)
 * Summed over a closed cage, sum phi = sum omega = winding number, so the
 * coordinates reproduce p inside and give 0 outside.
 *
 * Numerics: J_k = e_{k+2} x d_k (edge vector, accurate near the edge), and
 * R_k - |d_k| is evaluated without cancellation when p is near the edge
 * segment: R^2 - |d|^2 = 2(|a||b| + a.b) = 2|a x b|^2 / (|a||b| - a.b).
 * A point in the triangle's plane outside it has omega = 0 (not 2 pi); on the
 * triangle omega is taken as 0 (the principal value) and a log term whose
 * edge contains p is dropped, so the raw values stay finite on the surface.
 */
#include "internal.h"

#include <math.h>
#include <string.h>

static void cross(const double a[3], const double b[3], double r[3])
{
    r[0] = a[1] * b[2] - a[2] * b[1];
    r[1] = a[2] * b[0] - a[0] * b[2];
    r[2] = a[0] * b[1] - a[1] * b[0];
}

static double dot(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* Relative plane distance below which the solid angle is taken in long
 * double: near an edge, det and the atan2 denominator are small differences
 * of O(L^3) products, and a relative error of eps L / dist in omega would
 * show directly in sum phi (= winding number). In long double the e_k are
 * exact differences of the double inputs. */
#define NEAR_PLANE 1e-3

/* Signed solid angle of the triangle at p (Van Oosterom-Strackee). Exactly
 * in the plane it is 0 outside the triangle and +-2pi (by the sign of a zero)
 * inside it, where p is on the surface: 0 there, the principal value. There
 * is no tolerance: a point 1e-10 above the plane but just beyond an edge
 * still sees an O(1) solid angle. */
static double solid_angle(const double *const v[3], const double p[3], double det,
                          const double l[3], const double e[3][3], int extended)
{
    if (!extended) {
        if (det == 0.0) return 0.0;
        double den = l[0] * l[1] * l[2] + dot(e[0], e[1]) * l[2] + dot(e[0], e[2]) * l[1] +
                     dot(e[1], e[2]) * l[0];
        return 2.0 * atan2(det, den);
    }
    long double E[3][3], L[3];
    for (int k = 0; k < 3; k++) {
        for (int c = 0; c < 3; c++) E[k][c] = (long double)v[k][c] - (long double)p[c];
        L[k] = sqrtl(E[k][0] * E[k][0] + E[k][1] * E[k][1] + E[k][2] * E[k][2]);
    }
#define LDOT(a, b) ((a)[0] * (b)[0] + (a)[1] * (b)[1] + (a)[2] * (b)[2])
    long double X[3] = {E[1][1] * E[2][2] - E[1][2] * E[2][1], E[1][2] * E[2][0] - E[1][0] * E[2][2],
                        E[1][0] * E[2][1] - E[1][1] * E[2][0]};
    long double dl = LDOT(E[0], X);
    if (dl == 0.0L) return 0.0;
    long double den = L[0] * L[1] * L[2] + LDOT(E[0], E[1]) * L[2] + LDOT(E[0], E[2]) * L[1] +
                      LDOT(E[1], E[2]) * L[0];
#undef LDOT
    return (double)(2.0L * atan2l(dl, den));
}

void cb_face_normals(const double *verts, const uint32_t *tris, size_t nt, double *normals)
{
    for (size_t t = 0; t < nt; t++) {
        const double *a = verts + 3 * (size_t)tris[3 * t], *b = verts + 3 * (size_t)tris[3 * t + 1],
                     *c = verts + 3 * (size_t)tris[3 * t + 2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double *n = normals + 3 * t;
        cross(u, v, n);
        double l = sqrt(dot(n, n));
        if (l > 0)
            for (int k = 0; k < 3; k++) n[k] /= l;
    }
}

void cb_green_stretch(const double *rest, const double *deformed, const uint32_t *tris,
                      size_t nt, double *s)
{
    for (size_t t = 0; t < nt; t++) {
        const uint32_t *f = tris + 3 * t;
        double u[3], v[3], up[3], vp[3], n[3];
        for (int k = 0; k < 3; k++) {
            u[k] = rest[3 * (size_t)f[1] + k] - rest[3 * (size_t)f[0] + k];
            v[k] = rest[3 * (size_t)f[2] + k] - rest[3 * (size_t)f[0] + k];
            up[k] = deformed[3 * (size_t)f[1] + k] - deformed[3 * (size_t)f[0] + k];
            vp[k] = deformed[3 * (size_t)f[2] + k] - deformed[3 * (size_t)f[0] + k];
        }
        cross(u, v, n);
        double area = 0.5 * sqrt(dot(n, n));
        double q = dot(up, up) * dot(v, v) - 2.0 * dot(up, vp) * dot(u, v) + dot(vp, vp) * dot(u, u);
        /* Lipman et al. 2008, eq. (9); a degenerate rest face keeps scale 1. */
        s[t] = area > 0 ? sqrt(q > 0 ? q : 0) / (sqrt(8.0) * area) : 1.0;
    }
}

void cb_green_point(const double *cverts, size_t nv, const uint32_t *tris, size_t nt,
                    const double p[3], double tol, double *phi, double *psi)
{
    const double inv4pi = 1.0 / (4.0 * M_PI);
    (void)tol; /* the raw values need no tolerance: finite everywhere */
    memset(phi, 0, nv * sizeof *phi);
    for (size_t t = 0; t < nt; t++) {
        const uint32_t *f = tris + 3 * t;
        const double *v[3] = {cverts + 3 * (size_t)f[0], cverts + 3 * (size_t)f[1],
                              cverts + 3 * (size_t)f[2]};
        double e[3][3], dk[3][3], J[3][3], l[3], n[3], N[3];
        for (int k = 0; k < 3; k++)
            for (int c = 0; c < 3; c++) {
                e[k][c] = v[k][c] - p[c];
                dk[k][c] = v[(k + 1) % 3][c] - v[(k + 2) % 3][c];
            }
        for (int k = 0; k < 3; k++) l[k] = sqrt(dot(e[k], e[k]));
        for (int k = 0; k < 3; k++) {
            /* e_{k+2} x e_{k+1} = e_{k+2} x d_k = e_{k+1} x d_k: the shorter e
             * keeps the rounding error at eps |e| |d| near a vertex. */
            int s2 = l[(k + 2) % 3] <= l[(k + 1) % 3];
            cross(e[s2 ? (k + 2) % 3 : (k + 1) % 3], dk[k], J[k]);
        }
        /* N = (v1 - v0) x (v2 - v0) = (-d2) x d1. */
        double md2[3] = {-dk[2][0], -dk[2][1], -dk[2][2]};
        cross(md2, dk[1], N);
        double nl = sqrt(dot(N, N));
        psi[t] = 0.0;
        if (!(nl > 0)) continue; /* zero area: no contribution */
        for (int c = 0; c < 3; c++) n[c] = N[c] / nl;
        double area = 0.5 * nl;
        /* e0 . (e1 x e2) = 6V = N . e_k for any k: the nearest vertex gives
         * the least rounding error. */
        int kn = l[0] <= l[1] ? (l[0] <= l[2] ? 0 : 2) : (l[1] <= l[2] ? 1 : 2);
        double det = dot(N, e[kn]);
        double h = det / nl; /* n . e_k, distance of the plane (positive inside) */
        double omega = solid_angle(v, p, det, l, e, fabs(h) < NEAR_PLANE * fmax(l[0], fmax(l[1], l[2])));
        omega *= inv4pi;
        double P[3] = {-omega * n[0], -omega * n[1], -omega * n[2]};
        double ps = -omega * h;
        for (int k = 0; k < 3; k++) {
            const double *a = e[(k + 1) % 3], *b = e[(k + 2) % 3];
            double L = sqrt(dot(dk[k], dk[k]));
            if (!(L > 0)) continue;
            double R = l[(k + 1) % 3] + l[(k + 2) % 3], ab = dot(a, b), rl;
            if (ab < 0) {
                double jj = dot(J[k], J[k]);
                double q = l[(k + 1) % 3] * l[(k + 2) % 3] - ab;
                rl = 2.0 * jj / (q * (R + L));
            } else {
                rl = R - L;
            }
            if (!(rl > 0)) continue; /* p on this edge: drop the singular term */
            double C = log((R + L) / rl) * inv4pi / L;
            double nxd[3];
            cross(n, dk[k], nxd);
            for (int c = 0; c < 3; c++) P[c] += C * nxd[c];
            ps -= C * dot(J[k], n);
        }
        psi[t] = ps;
        for (int k = 0; k < 3; k++) phi[f[k]] += dot(P, J[k]) / (2.0 * area);
    }
}
