#include "fixtures.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

cb_result fx_tetra(cb_mesh *m)
{
    static const double v[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const uint32_t t[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
    cb_result r = cb_mesh_alloc(m, 4, 4);
    if (r) return r;
    memcpy(m->verts, v, sizeof v);
    memcpy(m->tris, t, sizeof t);
    return CB_OK;
}

cb_result fx_cube(cb_mesh *m, double lo, double hi)
{
    char cell[] = "#";
    cb_result r = fx_voxels(m, 1, 1, 1, cell);
    if (r) return r;
    for (size_t i = 0; i < 3 * m->nverts; i++) m->verts[i] = lo + (hi - lo) * m->verts[i];
    return CB_OK;
}

static int filled(int nx, int ny, int nz, const char *c, int x, int y, int z)
{
    if (x < 0 || y < 0 || z < 0 || x >= nx || y >= ny || z >= nz) return 0;
    char ch = c[x + nx * (y + ny * z)];
    return ch != ' ' && ch != '.';
}

cb_result fx_voxels(cb_mesh *m, int nx, int ny, int nz, const char *cells)
{
    memset(m, 0, sizeof *m);
    size_t gx = (size_t)nx + 1, gy = (size_t)ny + 1, gz = (size_t)nz + 1;
    size_t ng = gx * gy * gz;
    int32_t *remap = malloc(ng * sizeof *remap);
    uint32_t *tris = NULL;
    size_t nt = 0, cap = 0;
    if (!remap) return CB_ERR_NOMEM;
    for (size_t i = 0; i < ng; i++) remap[i] = -1;
    size_t nv = 0;
    /* For each filled cell and each of its 6 faces with an empty neighbour,
     * emit the face as a quad counter-clockwise seen from outside. */
    static const int dir[6][3] = {{-1, 0, 0}, {1, 0, 0},  {0, -1, 0},
                                  {0, 1, 0},  {0, 0, -1}, {0, 0, 1}};
    /* Corner offsets of each face, CCW seen from outside. */
    static const int quad[6][4][3] = {
        {{0, 0, 0}, {0, 0, 1}, {0, 1, 1}, {0, 1, 0}},
        {{1, 0, 0}, {1, 1, 0}, {1, 1, 1}, {1, 0, 1}},
        {{0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1}},
        {{0, 1, 0}, {0, 1, 1}, {1, 1, 1}, {1, 1, 0}},
        {{0, 0, 0}, {0, 1, 0}, {1, 1, 0}, {1, 0, 0}},
        {{0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}},
    };
    for (int z = 0; z < nz; z++)
        for (int y = 0; y < ny; y++)
            for (int x = 0; x < nx; x++) {
                if (!filled(nx, ny, nz, cells, x, y, z)) continue;
                for (int f = 0; f < 6; f++) {
                    if (filled(nx, ny, nz, cells, x + dir[f][0], y + dir[f][1], z + dir[f][2]))
                        continue;
                    uint32_t id[4];
                    for (int k = 0; k < 4; k++) {
                        size_t g = (size_t)(x + quad[f][k][0]) +
                                   gx * ((size_t)(y + quad[f][k][1]) +
                                         gy * (size_t)(z + quad[f][k][2]));
                        if (remap[g] < 0) remap[g] = (int32_t)nv++;
                        id[k] = (uint32_t)remap[g];
                    }
                    if (nt + 2 > cap) {
                        cap = cap ? 2 * cap : 64;
                        uint32_t *nb = realloc(tris, 3 * cap * sizeof *tris);
                        if (!nb) {
                            free(tris);
                            free(remap);
                            return CB_ERR_NOMEM;
                        }
                        tris = nb;
                    }
                    uint32_t *t = tris + 3 * nt;
                    t[0] = id[0], t[1] = id[1], t[2] = id[2];
                    t[3] = id[0], t[4] = id[2], t[5] = id[3];
                    nt += 2;
                }
            }
    cb_result r = cb_mesh_alloc(m, nv, nt);
    if (!r) {
        for (size_t g = 0; g < ng; g++) {
            if (remap[g] < 0) continue;
            size_t x = g % gx, y = (g / gx) % gy, z = g / (gx * gy);
            double *p = m->verts + 3 * (size_t)remap[g];
            p[0] = (double)x, p[1] = (double)y, p[2] = (double)z;
        }
        if (nt) memcpy(m->tris, tris, 3 * nt * sizeof *tris);
    }
    free(tris);
    free(remap);
    return r;
}

cb_result fx_lshape(cb_mesh *m)
{
    /* y = 0 row first: "###" then "#.." then "#..": an L in the xy plane. */
    return fx_voxels(m, 3, 3, 1, "####..#..");
}

cb_result fx_ushape(cb_mesh *m)
{
    /* legs at x = 0 and x = 2 for y = 0, 1; bridge along y = 2. */
    return fx_voxels(m, 3, 3, 1, "#.##.####");
}

/* Icosphere by repeated midpoint subdivision, vertices projected on the sphere. */
typedef struct edge_key {
    uint32_t a, b, mid;
} edge_key;

static uint32_t midpoint(edge_key *tab, size_t cap, double *v, size_t *nv, uint32_t a,
                         uint32_t b)
{
    if (a > b) {
        uint32_t t = a;
        a = b;
        b = t;
    }
    size_t h = ((size_t)a * 2654435761u + b) % cap;
    while (tab[h].mid != UINT32_MAX) {
        if (tab[h].a == a && tab[h].b == b) return tab[h].mid;
        h = (h + 1) % cap;
    }
    uint32_t id = (uint32_t)(*nv)++;
    double *p = v + 3 * (size_t)id;
    for (int k = 0; k < 3; k++) p[k] = 0.5 * (v[3 * (size_t)a + k] + v[3 * (size_t)b + k]);
    double l = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    for (int k = 0; k < 3; k++) p[k] /= l;
    tab[h].a = a, tab[h].b = b, tab[h].mid = id;
    return id;
}

cb_result fx_icosphere(cb_mesh *m, int subdiv, double r)
{
    memset(m, 0, sizeof *m);
    const double t = (1.0 + sqrt(5.0)) / 2.0;
    const double base[12][3] = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
    static const uint32_t faces[20][3] = {
        {0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
        {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
        {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
    size_t nf = 20;
    for (int s = 0; s < subdiv; s++) nf *= 4;
    size_t nvmax = nf / 2 + 2;
    double *v = malloc(3 * nvmax * sizeof *v);
    uint32_t *f = malloc(3 * nf * sizeof *f);
    uint32_t *g = malloc(3 * nf * sizeof *g);
    edge_key *tab = NULL;
    if (!v || !f || !g) goto nomem;
    size_t nv = 12, cur = 20;
    for (int i = 0; i < 12; i++) {
        double l = sqrt(base[i][0] * base[i][0] + base[i][1] * base[i][1] +
                        base[i][2] * base[i][2]);
        for (int k = 0; k < 3; k++) v[3 * i + k] = base[i][k] / l;
    }
    memcpy(f, faces, sizeof faces);
    for (int s = 0; s < subdiv; s++) {
        size_t cap = 4 * cur + 7;
        tab = malloc(cap * sizeof *tab);
        if (!tab) goto nomem;
        for (size_t i = 0; i < cap; i++) tab[i].mid = UINT32_MAX;
        for (size_t i = 0; i < cur; i++) {
            uint32_t a = f[3 * i], b = f[3 * i + 1], c = f[3 * i + 2];
            uint32_t ab = midpoint(tab, cap, v, &nv, a, b);
            uint32_t bc = midpoint(tab, cap, v, &nv, b, c);
            uint32_t ca = midpoint(tab, cap, v, &nv, c, a);
            uint32_t *o = g + 12 * i;
            uint32_t q[12] = {a, ab, ca, b, bc, ab, c, ca, bc, ab, bc, ca};
            memcpy(o, q, sizeof q);
        }
        free(tab);
        tab = NULL;
        uint32_t *sw = f;
        f = g;
        g = sw;
        cur *= 4;
    }
    cb_result res = cb_mesh_alloc(m, nv, cur);
    if (!res) {
        for (size_t i = 0; i < 3 * nv; i++) m->verts[i] = r * v[i];
        memcpy(m->tris, f, 3 * cur * sizeof *f);
    }
    free(v), free(f), free(g);
    return res;
nomem:
    free(v), free(f), free(g), free(tab);
    return CB_ERR_NOMEM;
}

void fx_rng_seed(fx_rng *r, unsigned long long seed)
{
    r->s = seed * 0x9E3779B97F4A7C15ull + 1;
}

double fx_uniform(fx_rng *r)
{
    unsigned long long z = (r->s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return (double)(z >> 11) * (1.0 / 9007199254740992.0);
}

cb_result fx_star_cage(cb_mesh *m, int subdiv, unsigned seed)
{
    cb_result r = fx_icosphere(m, subdiv, 1.0);
    if (r) return r;
    fx_rng g;
    fx_rng_seed(&g, seed);
    for (size_t i = 0; i < m->nverts; i++) {
        double s = 0.7 + 0.6 * fx_uniform(&g);
        for (int k = 0; k < 3; k++) m->verts[3 * i + k] *= s;
    }
    return CB_OK;
}

double *fx_points_in_box(size_t n, const double lo[3], const double hi[3],
                         int (*keep)(const double p[3], void *user), void *user,
                         unsigned long long seed)
{
    double *p = malloc((n ? 3 * n : 1) * sizeof *p);
    if (!p) return NULL;
    fx_rng g;
    fx_rng_seed(&g, seed);
    size_t got = 0, tries = 0;
    while (got < n) {
        if (++tries > 1000 * (n + 10)) {
            free(p);
            return NULL;
        }
        double q[3];
        for (int k = 0; k < 3; k++) q[k] = lo[k] + (hi[k] - lo[k]) * fx_uniform(&g);
        if (keep && !keep(q, user)) continue;
        memcpy(p + 3 * got++, q, sizeof q);
    }
    return p;
}

static double point_triangle_distance(const double p[3], const double a[3], const double b[3],
                                      const double c[3])
{
    /* Ericson, Real-Time Collision Detection, 5.1.5 (closest point on triangle). */
    double ab[3], ac[3], ap[3], q[3];
    for (int k = 0; k < 3; k++) ab[k] = b[k] - a[k], ac[k] = c[k] - a[k], ap[k] = p[k] - a[k];
#define DOT(u, v) ((u)[0] * (v)[0] + (u)[1] * (v)[1] + (u)[2] * (v)[2])
    double d1 = DOT(ab, ap), d2 = DOT(ac, ap);
    if (d1 <= 0 && d2 <= 0) {
        for (int k = 0; k < 3; k++) q[k] = a[k];
        goto done;
    }
    double bp[3];
    for (int k = 0; k < 3; k++) bp[k] = p[k] - b[k];
    double d3 = DOT(ab, bp), d4 = DOT(ac, bp);
    if (d3 >= 0 && d4 <= d3) {
        for (int k = 0; k < 3; k++) q[k] = b[k];
        goto done;
    }
    double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        double v = d1 / (d1 - d3);
        for (int k = 0; k < 3; k++) q[k] = a[k] + v * ab[k];
        goto done;
    }
    double cp[3];
    for (int k = 0; k < 3; k++) cp[k] = p[k] - c[k];
    double d5 = DOT(ab, cp), d6 = DOT(ac, cp);
    if (d6 >= 0 && d5 <= d6) {
        for (int k = 0; k < 3; k++) q[k] = c[k];
        goto done;
    }
    double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        double w = d2 / (d2 - d6);
        for (int k = 0; k < 3; k++) q[k] = a[k] + w * ac[k];
        goto done;
    }
    double va = d3 * d6 - d5 * d4;
    if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
        double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        for (int k = 0; k < 3; k++) q[k] = b[k] + w * (c[k] - b[k]);
        goto done;
    }
    {
        double den = 1.0 / (va + vb + vc);
        double v = vb * den, w = vc * den;
        for (int k = 0; k < 3; k++) q[k] = a[k] + ab[k] * v + ac[k] * w;
    }
done:;
    double d[3] = {p[0] - q[0], p[1] - q[1], p[2] - q[2]};
    return sqrt(DOT(d, d));
#undef DOT
}

double fx_surface_distance(const cb_mesh *m, const double p[3])
{
    double best = INFINITY;
    for (size_t t = 0; t < m->ntris; t++) {
        const uint32_t *f = m->tris + 3 * t;
        double d = point_triangle_distance(p, m->verts + 3 * (size_t)f[0],
                                           m->verts + 3 * (size_t)f[1],
                                           m->verts + 3 * (size_t)f[2]);
        if (d < best) best = d;
    }
    return best;
}

/* Winding number (Van Oosterom-Strackee solid angles), local to the fixtures
 * so tests do not depend on the engine's implementation they check. */
static double fx_winding(const cb_mesh *m, const double p[3])
{
    double sum = 0;
    for (size_t t = 0; t < m->ntris; t++) {
        double a[3], b[3], c[3];
        for (int k = 0; k < 3; k++) {
            a[k] = m->verts[3 * (size_t)m->tris[3 * t] + k] - p[k];
            b[k] = m->verts[3 * (size_t)m->tris[3 * t + 1] + k] - p[k];
            c[k] = m->verts[3 * (size_t)m->tris[3 * t + 2] + k] - p[k];
        }
        double la = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
        double lb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
        double lc = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
        double det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) +
                     a[2] * (b[0] * c[1] - b[1] * c[0]);
        double den = la * lb * lc + (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) * lc +
                     (a[0] * c[0] + a[1] * c[1] + a[2] * c[2]) * lb +
                     (b[0] * c[0] + b[1] * c[1] + b[2] * c[2]) * la;
        sum += 2.0 * atan2(det, den);
    }
    return sum / (4.0 * M_PI);
}

int fx_keep_inside(const double p[3], void *user)
{
    const fx_inside_args *a = user;
    if (fx_winding(a->cage, p) < 0.5) return 0;
    return fx_surface_distance(a->cage, p) >= a->margin;
}

/* The named test cages, in a fixed order. */
const char *const fx_fixture_names[FX_NFIX] = {"tetra", "cube", "lshape", "ushape", "star"};

cb_result fx_fixture(int i, cb_mesh *m)
{
    cb_result r = CB_ERR_INVALID;
    switch (i) {
    case 0: r = fx_tetra(m); break;
    case 1: r = fx_cube(m, -1.0, 1.0); break;
    case 2: r = fx_lshape(m); break;
    case 3: r = fx_ushape(m); break;
    case 4: r = fx_star_cage(m, 1, 7); break;
    }
    return r;
}

void fx_unit_normal(const cb_mesh *m, size_t t, double n[3])
{
    const double *a = m->verts + 3 * (size_t)m->tris[3 * t],
                 *b = m->verts + 3 * (size_t)m->tris[3 * t + 1],
                 *c = m->verts + 3 * (size_t)m->tris[3 * t + 2];
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]},
           v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    n[0] = u[1] * v[2] - u[2] * v[1];
    n[1] = u[2] * v[0] - u[0] * v[2];
    n[2] = u[0] * v[1] - u[1] * v[0];
    double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    for (int k = 0; k < 3; k++) n[k] /= l;
}

/* The acceptance point set of a cage: random points inside (margin 1e-3),
 * random points in a box twice the cage's size (inside and outside), points
 * 1e-6 * diag off every face (both sides), edge and vertex, and points
 * exactly on every vertex, on every edge and on every face. */
double *fx_acceptance_points(const cb_mesh *m, size_t *count, unsigned long long seed)
{
    double lo[3], hi[3], blo[3], bhi[3];
    cb_mesh_bbox(m, lo, hi);
    for (int k = 0; k < 3; k++) {
        double ext = hi[k] - lo[k];
        blo[k] = lo[k] - 0.5 * ext, bhi[k] = hi[k] + 0.5 * ext;
    }
    double diag = cb_mesh_diagonal(m), off = 1e-6 * diag;
    size_t nin = 60, nbox = 60, nt = m->ntris;
    size_t cap = nin + nbox + nt * (2 * 3 + 3 * 2 + 3 + 3 + 1) + 2 * m->nverts;
    double *p = malloc(3 * cap * sizeof *p);
    if (!p) return NULL;
    fx_inside_args ia = {m, 1e-3 * diag};
    double *in = fx_points_in_box(nin, lo, hi, fx_keep_inside, &ia, seed);
    double *box = fx_points_in_box(nbox, blo, bhi, NULL, NULL, seed + 1);
    if (!in || !box) {
        free(in), free(box), free(p);
        return NULL;
    }
    memcpy(p, in, 3 * nin * sizeof *p);
    memcpy(p + 3 * nin, box, 3 * nbox * sizeof *p);
    free(in);
    free(box);
    size_t n = nin + nbox;
    fx_rng g;
    fx_rng_seed(&g, seed + 2);
    for (size_t t = 0; t < nt; t++) {
        const double *v[3];
        for (int k = 0; k < 3; k++) v[k] = m->verts + 3 * (size_t)m->tris[3 * t + k];
        double nrm[3];
        fx_unit_normal(m, t, nrm);
        for (int s = 0; s < 3; s++) { /* face points: on, above, below */
            double a = fx_uniform(&g), b = fx_uniform(&g);
            if (a + b > 1) a = 1 - a, b = 1 - b;
            double q[3];
            for (int k = 0; k < 3; k++)
                q[k] = v[0][k] + a * (v[1][k] - v[0][k]) + b * (v[2][k] - v[0][k]);
            for (int sign = -1; sign <= 1; sign++) {
                for (int k = 0; k < 3; k++) p[3 * n + k] = q[k] + sign * off * nrm[k];
                n++;
            }
        }
        for (int e = 0; e < 3; e++) { /* edge points: on and 1e-6 off */
            const double *a = v[e], *b = v[(e + 1) % 3];
            double s = fx_uniform(&g), q[3], dir[3], l = 0;
            for (int k = 0; k < 3; k++) {
                q[k] = a[k] + s * (b[k] - a[k]);
                dir[k] = fx_uniform(&g) - 0.5;
                l += dir[k] * dir[k];
            }
            l = sqrt(l);
            for (int k = 0; k < 3; k++) p[3 * n + k] = q[k];
            n++;
            for (int k = 0; k < 3; k++) p[3 * n + k] = q[k] + off * dir[k] / l;
            n++;
        }
        for (int e = 0; e < 3; e++) { /* vertex neighbourhood */
            double dir[3], l = 0;
            for (int k = 0; k < 3; k++) dir[k] = fx_uniform(&g) - 0.5, l += dir[k] * dir[k];
            l = sqrt(l);
            for (int k = 0; k < 3; k++) p[3 * n + k] = v[e][k] + off * dir[k] / l;
            n++;
        }
        /* the exact edge midpoint */
        for (int k = 0; k < 3; k++) p[3 * n + k] = 0.5 * (v[0][k] + v[1][k]);
        n++;
    }
    for (size_t i = 0; i < m->nverts; i++) {
        memcpy(p + 3 * n, m->verts + 3 * i, 3 * sizeof *p);
        n++;
    }
    *count = n;
    return p;
}

/* R = Rz(az) Ry(ay) Rx(ax). */
void fx_rotation(double ax, double ay, double az, double R[9])
{
    double cx = cos(ax), sx = sin(ax), cy = cos(ay), sy = sin(ay), cz = cos(az), sz = sin(az);
    double Rx[9] = {1, 0, 0, 0, cx, -sx, 0, sx, cx}, Ry[9] = {cy, 0, sy, 0, 1, 0, -sy, 0, cy},
           Rz[9] = {cz, -sz, 0, sz, cz, 0, 0, 0, 1}, T[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            T[3 * i + j] = 0;
            for (int k = 0; k < 3; k++) T[3 * i + j] += Ry[3 * i + k] * Rx[3 * k + j];
        }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            R[3 * i + j] = 0;
            for (int k = 0; k < 3; k++) R[3 * i + j] += Rz[3 * i + k] * T[3 * k + j];
        }
}

void fx_apply_affine(const double A[9], const double b[3], const double *in, double *out,
                     size_t n)
{
    for (size_t i = 0; i < n; i++) {
        double q[3];
        for (int r = 0; r < 3; r++)
            q[r] = A[3 * r] * in[3 * i] + A[3 * r + 1] * in[3 * i + 1] +
                   A[3 * r + 2] * in[3 * i + 2] + b[r];
        memcpy(out + 3 * i, q, sizeof q);
    }
}

void fx_weights_as_floats(const cb_weights *w, cb_weights *f32, cb_weights *wide)
{
    size_t n = w->npoints * w->ncols;
    if (cb_weights_alloc_as(f32, w->method, w->npoints, w->nphi, w->npsi, CB_DTYPE_F32) ||
        cb_weights_alloc(wide, w->method, w->npoints, w->nphi, w->npsi))
        abort();
    for (size_t i = 0; i < n; i++) {
        f32->wf[i] = (float)w->w[i];
        wide->w[i] = f32->wf[i];
    }
}

void fx_put(fx_bytes *b, const void *v, size_t sz)
{
    if (b->n + sz > sizeof b->d) abort(); /* a test file larger than the buffer */
    const unsigned char *u = v;
    for (size_t k = 0; k < sz; k++) b->d[b->n + k] = u[b->big ? sz - 1 - k : k];
    b->n += sz;
}

void fx_put_text(fx_bytes *b, const char *s)
{
    size_t n = strlen(s);
    if (b->n + n > sizeof b->d) abort();
    memcpy(b->d + b->n, s, n);
    b->n += n;
}

void fx_gltf(const char *json, const void *bin, size_t binlen, int glb, fx_bytes *out)
{
    static const char b64[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+"
                              "/";
    memset(out, 0, sizeof *out);
    if (glb) {
        size_t jl = strlen(json), jp = (jl + 3) & ~(size_t)3, bp = (binlen + 3) & ~(size_t)3;
        uint32_t total = (uint32_t)(12 + 8 + jp + (binlen ? 8 + bp : 0)), v = 2;
        uint32_t jlen = (uint32_t)jp, jtype = 0x4E4F534Au, blen = (uint32_t)bp,
                 btype = 0x004E4942u;
        fx_put_text(out, "glTF");
        fx_put(out, &v, 4);
        fx_put(out, &total, 4);
        fx_put(out, &jlen, 4);
        fx_put(out, &jtype, 4);
        fx_put_text(out, json);
        for (size_t i = jl; i < jp; i++) fx_put_text(out, " ");
        if (!binlen) return;
        fx_put(out, &blen, 4);
        fx_put(out, &btype, 4);
        for (size_t i = 0; i < bp; i++) {
            unsigned char c = i < binlen ? ((const unsigned char *)bin)[i] : 0;
            fx_put(out, &c, 1);
        }
        return;
    }
    char enc[4096];
    size_t o = 0;
    const unsigned char *p = bin;
    for (size_t i = 0; i < binlen; i += 3) {
        uint32_t v = (uint32_t)p[i] << 16 | (i + 1 < binlen ? (uint32_t)p[i + 1] << 8 : 0) |
                     (i + 2 < binlen ? p[i + 2] : 0);
        if (o + 5 > sizeof enc) abort();
        enc[o++] = b64[v >> 18 & 63];
        enc[o++] = b64[v >> 12 & 63];
        enc[o++] = i + 1 < binlen ? b64[v >> 6 & 63] : '=';
        enc[o++] = i + 2 < binlen ? b64[v & 63] : '=';
    }
    enc[o] = 0;
    for (const char *s = json; *s;) {
        if (strncmp(s, "@BIN@", 5) == 0) {
            fx_put_text(out, enc);
            s += 5;
        } else {
            fx_put(out, s++, 1);
        }
    }
}

void fx_gltf_tetra_bin(fx_bytes *bin)
{
    static const float v[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const float n[] = {-0.57735f, -0.57735f, -0.57735f, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const uint16_t t[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
    memset(bin, 0, sizeof *bin);
    for (size_t i = 0; i < 12; i++) fx_put(bin, &v[i], 4);
    for (size_t i = 0; i < 12; i++) fx_put(bin, &n[i], 4);
    for (size_t i = 0; i < 12; i++) fx_put(bin, &t[i], 2);
}

/* Points inside, outside and near the surface of cage: n_box uniform in the
 * cage's box grown by pad (a fraction of its size; negative shrinks), then n_surf on random
 * triangles at offsets of 0, +-1e-9, +-1e-6, +-1e-4 and +-1e-2 of the diagonal along the
 * normal. */
double *fx_points_near_cage(const cb_mesh *cage, size_t n_box, size_t n_surf, double grow,
                            unsigned seed)
{
    double lo[3], hi[3];
    cb_mesh_bbox(cage, lo, hi);
    for (int k = 0; k < 3; k++) {
        double pad = grow * (hi[k] - lo[k]);
        lo[k] -= pad;
        hi[k] += pad;
    }
    double *p = malloc(3 * (n_box + n_surf) * sizeof *p);
    if (!p) return NULL;
    double *b = fx_points_in_box(n_box, lo, hi, NULL, NULL, seed);
    if (!b) {
        free(p);
        return NULL;
    }
    memcpy(p, b, 3 * n_box * sizeof *p);
    free(b);
    static const double offs[] = {0, 1e-9, -1e-9, 1e-6, -1e-6, 1e-4, -1e-4, 1e-2, -1e-2};
    double diag = cb_mesh_diagonal(cage);
    fx_rng g;
    fx_rng_seed(&g, seed + 1);
    for (size_t i = 0; i < n_surf; i++) {
        size_t t = (size_t)(fx_uniform(&g) * (double)cage->ntris) % cage->ntris;
        const double *a = cage->verts + 3 * cage->tris[3 * t];
        const double *bb = cage->verts + 3 * cage->tris[3 * t + 1];
        const double *c = cage->verts + 3 * cage->tris[3 * t + 2];
        double u = fx_uniform(&g), v = fx_uniform(&g);
        if (u + v > 1) {
            u = 1 - u;
            v = 1 - v;
        }
        double n[3];
        cb_face_normals(cage->verts, cage->tris + 3 * t, 1, n);
        double off = offs[i % (sizeof offs / sizeof offs[0])] * diag;
        for (int k = 0; k < 3; k++)
            p[3 * (n_box + i) + k] = a[k] + u * (bb[k] - a[k]) + v * (c[k] - a[k]) + off * n[k];
    }
    return p;
}
