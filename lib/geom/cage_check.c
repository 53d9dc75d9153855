/* Cage validation: topology (edges, manifoldness, orientation, components,
 * genus), geometry (volume, degenerate triangles, duplicates) and exact
 * triangle-triangle intersection tests pruned by a sort-and-sweep over
 * triangle bounding boxes. */
#include "core/internal.h"
#include "geom/geom.h"
#include "geom/predicates.h"

#include <assert.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

/* ------------------------------------------------------------------------ */
/* Union-find (path halving, union by size).                                 */

typedef struct uf {
    uint32_t *parent, *size;
} uf;

static int uf_init(uf *u, size_t n)
{
    u->parent = cbi_alloc_array(n, sizeof *u->parent);
    u->size = cbi_alloc_array(n, sizeof *u->size);
    if (!u->parent || !u->size) return 0;
    for (size_t i = 0; i < n; i++) u->parent[i] = (uint32_t)i, u->size[i] = 1;
    return 1;
}

static void uf_free(uf *u)
{
    free(u->parent);
    free(u->size);
}

static uint32_t uf_find(uf *u, uint32_t x)
{
    while (u->parent[x] != x) {
        u->parent[x] = u->parent[u->parent[x]];
        x = u->parent[x];
    }
    return x;
}

/* Returns 1 when x and y were in different sets. */
static int uf_union(uf *u, uint32_t x, uint32_t y)
{
    x = uf_find(u, x), y = uf_find(u, y);
    if (x == y) return 0;
    if (u->size[x] < u->size[y]) {
        uint32_t t = x;
        x = y;
        y = t;
    }
    u->parent[y] = x;
    u->size[x] += u->size[y];
    return 1;
}

/* ------------------------------------------------------------------------ */
/* Sort keys                                                                 */

/* A spoke of a corner: corner c (3t+k) at vertex v, with neighbour x. */
typedef struct spoke {
    uint32_t v, x, c;
} spoke;

static int cmp_spoke(const void *pa, const void *pb)
{
    const spoke *s = pa, *t = pb;
    if (s->v != t->v) return s->v < t->v ? -1 : 1;
    if (s->x != t->x) return s->x < t->x ? -1 : 1;
    return (s->c > t->c) - (s->c < t->c);
}

/* qsort has no context argument: sorting vertex ids by position uses an
 * array of (pointer, id) pairs instead of a global. */
typedef struct vert_ref {
    const double *p;
    uint32_t id;
} vert_ref;

static int cmp_vert_ref(const void *pa, const void *pb)
{
    const vert_ref *x = pa, *y = pb;
    for (int k = 0; k < 3; k++)
        if (x->p[k] != y->p[k]) return x->p[k] < y->p[k] ? -1 : 1;
    return (x->id > y->id) - (x->id < y->id);
}

typedef struct box_ref {
    double lo;
    uint32_t t;
} box_ref;

static int cmp_box_ref(const void *pa, const void *pb)
{
    const box_ref *x = pa, *y = pb;
    if (x->lo != y->lo) return x->lo < y->lo ? -1 : 1;
    return (x->t > y->t) - (x->t < y->t);
}

/* ------------------------------------------------------------------------ */
/* Exact intersection tests on closed triangles (touching counts).            */

static void project(const double *p, int drop, double out[2])
{
    out[0] = p[drop == 0 ? 1 : 0];
    out[1] = p[drop == 2 ? 1 : 2];
}

/* The coordinate axis to drop so that triangle abc projects to a
 * non-degenerate 2D triangle; -1 when abc is exactly degenerate. The axis of
 * the largest normal component is tried first, but the test is exact. */
static int projection_axis(const double *a, const double *b, const double *c)
{
    double u[3], v[3], n[3];
    for (int k = 0; k < 3; k++) u[k] = b[k] - a[k], v[k] = c[k] - a[k];
    n[0] = fabs(u[1] * v[2] - u[2] * v[1]);
    n[1] = fabs(u[2] * v[0] - u[0] * v[2]);
    n[2] = fabs(u[0] * v[1] - u[1] * v[0]);
    int order[3] = {0, 1, 2};
    for (int i = 0; i < 3; i++)
        for (int j = i + 1; j < 3; j++)
            if (n[order[j]] > n[order[i]]) {
                int t = order[i];
                order[i] = order[j];
                order[j] = t;
            }
    for (int i = 0; i < 3; i++) {
        double pa[2], pb[2], pc[2];
        project(a, order[i], pa), project(b, order[i], pb), project(c, order[i], pc);
        if (cbi_orient2d(pa, pb, pc) != 0) return order[i];
    }
    return -1;
}

/* r on the closed segment pq, given that p, q, r are collinear. */
static int on_segment_2d(const double *p, const double *q, const double *r)
{
    for (int k = 0; k < 2; k++) {
        double lo = p[k] < q[k] ? p[k] : q[k], hi = p[k] < q[k] ? q[k] : p[k];
        if (r[k] < lo || r[k] > hi) return 0;
    }
    return 1;
}

static int segments_meet_2d(const double *p, const double *q, const double *a, const double *b)
{
    int d1 = cbi_orient2d(p, q, a), d2 = cbi_orient2d(p, q, b);
    int d3 = cbi_orient2d(a, b, p), d4 = cbi_orient2d(a, b, q);
    if (d1 * d2 < 0 && d3 * d4 < 0) return 1;
    if (d1 == 0 && on_segment_2d(p, q, a)) return 1;
    if (d2 == 0 && on_segment_2d(p, q, b)) return 1;
    if (d3 == 0 && on_segment_2d(a, b, p)) return 1;
    if (d4 == 0 && on_segment_2d(a, b, q)) return 1;
    return 0;
}

/* p in the closed non-degenerate 2D triangle abc. */
static int point_in_tri_2d(const double *p, const double *a, const double *b, const double *c)
{
    int o = cbi_orient2d(a, b, c);
    int s0 = cbi_orient2d(a, b, p), s1 = cbi_orient2d(b, c, p), s2 = cbi_orient2d(c, a, p);
    return s0 != -o && s1 != -o && s2 != -o;
}

/* Segment pq lying in the plane of the non-degenerate triangle abc. */
static int seg_tri_coplanar(const double *p, const double *q, const double *a, const double *b,
                            const double *c)
{
    int drop = projection_axis(a, b, c);
    if (drop < 0) return 0;
    double P[2], Q[2], A[2], B[2], C[2];
    project(p, drop, P), project(q, drop, Q);
    project(a, drop, A), project(b, drop, B), project(c, drop, C);
    return point_in_tri_2d(P, A, B, C) || point_in_tri_2d(Q, A, B, C) ||
           segments_meet_2d(P, Q, A, B) || segments_meet_2d(P, Q, B, C) ||
           segments_meet_2d(P, Q, C, A);
}

/* Closed segment pq against closed triangle abc; sp, sq are the signs of
 * p and q against the plane of abc. */
static int seg_tri(const double *p, const double *q, int sp, int sq, const double *a,
                   const double *b, const double *c)
{
    if (sp * sq > 0) return 0;
    if (sp == 0 && sq == 0) return seg_tri_coplanar(p, q, a, b, c);
    /* The line pq crosses the plane: it pierces the triangle iff it passes on
     * the same side of (or through) all three edges. */
    int s0 = cbi_orient3d(p, q, a, b), s1 = cbi_orient3d(p, q, b, c),
        s2 = cbi_orient3d(p, q, c, a);
    int pos = s0 > 0 || s1 > 0 || s2 > 0, neg = s0 < 0 || s1 < 0 || s2 < 0;
    return !(pos && neg);
}

#define V(i) (verts + 3 * (size_t)(i))

/* Two non-degenerate triangles with no common vertex: do they meet at all?
 * For non-coplanar triangles the intersection is a segment on the line of the
 * two planes whose endpoints lie on edges, so it is non-empty iff some edge of
 * one meets the other; the coplanar case reduces to the same edge tests. */
static int tri_tri_disjoint(const double *verts, const uint32_t *t, const uint32_t *u)
{
    int su[3], st[3];
    for (int k = 0; k < 3; k++) su[k] = cbi_orient3d(V(t[0]), V(t[1]), V(t[2]), V(u[k]));
    if (su[0] == su[1] && su[1] == su[2] && su[0] != 0) return 0;
    for (int k = 0; k < 3; k++) st[k] = cbi_orient3d(V(u[0]), V(u[1]), V(u[2]), V(t[k]));
    if (st[0] == st[1] && st[1] == st[2] && st[0] != 0) return 0;
    for (int k = 0; k < 3; k++) {
        int j = (k + 1) % 3;
        if (seg_tri(V(t[k]), V(t[j]), st[k], st[j], V(u[0]), V(u[1]), V(u[2]))) return 1;
        if (seg_tri(V(u[k]), V(u[j]), su[k], su[j], V(t[0]), V(t[1]), V(t[2]))) return 1;
    }
    return 0;
}

/* Triangles (v,a,b) and (v,c,d) sharing only v: do they meet elsewhere?
 * Both intersect the line of their planes in a segment starting at v; they
 * overlap beyond v iff the shorter one's far end — a point of the opposite
 * edge — lies in the other triangle. The same holds for coplanar wedges. */
static int tri_tri_one_shared(const double *verts, const uint32_t *t, int kt, const uint32_t *u,
                              int ku)
{
    uint32_t a = t[(kt + 1) % 3], b = t[(kt + 2) % 3];
    uint32_t c = u[(ku + 1) % 3], d = u[(ku + 2) % 3];
    int sa = cbi_orient3d(V(u[0]), V(u[1]), V(u[2]), V(a));
    int sb = cbi_orient3d(V(u[0]), V(u[1]), V(u[2]), V(b));
    if (seg_tri(V(a), V(b), sa, sb, V(u[0]), V(u[1]), V(u[2]))) return 1;
    int sc = cbi_orient3d(V(t[0]), V(t[1]), V(t[2]), V(c));
    int sd = cbi_orient3d(V(t[0]), V(t[1]), V(t[2]), V(d));
    return seg_tri(V(c), V(d), sc, sd, V(t[0]), V(t[1]), V(t[2]));
}

/* Triangles sharing the edge ab, third vertices c and d: non-coplanar ones
 * meet only along ab; coplanar ones overlap when folded onto the same side. */
static int tri_tri_edge_shared(const double *verts, uint32_t a, uint32_t b, uint32_t c,
                               uint32_t d)
{
    if (cbi_orient3d(V(a), V(b), V(c), V(d)) != 0) return 0;
    int drop = projection_axis(V(a), V(b), V(c));
    if (drop < 0) return 0;
    double A[2], B[2], C[2], D[2];
    project(V(a), drop, A), project(V(b), drop, B);
    project(V(c), drop, C), project(V(d), drop, D);
    return cbi_orient2d(A, B, C) * cbi_orient2d(A, B, D) > 0;
}

/* Classifies a bounding-box-overlapping pair by its shared vertex indices. */
static int tri_pair_intersects(const double *verts, const uint32_t *t, const uint32_t *u)
{
    int shared = 0, kt[3] = {0}, ku[3] = {0};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            if (t[i] == u[j]) {
                kt[shared] = i, ku[shared] = j;
                shared++;
            }
    switch (shared) {
    case 0: return tri_tri_disjoint(verts, t, u);
    case 1: return tri_tri_one_shared(verts, t, kt[0], u, ku[0]);
    case 2: {
        uint32_t c = t[3 - kt[0] - kt[1]], d = u[3 - ku[0] - ku[1]];
        return tri_tri_edge_shared(verts, t[kt[0]], t[kt[1]], c, d);
    }
    default: return 1; /* the same triangle twice */
    }
}

/* Counts intersecting pairs among the non-degenerate triangles (skip[t] = 0)
 * by sort-and-sweep along the longest axis of the bounding box. */
static cb_result count_intersections(const cb_mesh *m, const unsigned char *skip, size_t *count,
                                     size_t first[2])
{
    const double *verts = m->verts;
    size_t nt = m->ntris, n = 0;
    double *box = cbi_alloc_array(nt, 6 * sizeof *box);
    box_ref *order = cbi_alloc_array(nt, sizeof *order);
    cb_result r = CB_OK;
    if (!box || !order) {
        r = CB_ERR_NOMEM;
        goto cleanup;
    }
    double lo[3], hi[3];
    cb_mesh_bbox(m, lo, hi);
    int axis = 0;
    for (int k = 1; k < 3; k++)
        if (hi[k] - lo[k] > hi[axis] - lo[axis]) axis = k;
    for (size_t t = 0; t < nt; t++) {
        double *bx = box + 6 * t;
        const uint32_t *tri = m->tris + 3 * t;
        for (int k = 0; k < 3; k++) {
            bx[k] = bx[3 + k] = V(tri[0])[k];
            for (int j = 1; j < 3; j++) {
                double x = V(tri[j])[k];
                if (x < bx[k]) bx[k] = x;
                if (x > bx[3 + k]) bx[3 + k] = x;
            }
        }
        if (!skip[t]) order[n].lo = bx[axis], order[n].t = (uint32_t)t, n++;
    }
    qsort(order, n, sizeof *order, cmp_box_ref);
    *count = 0;
    for (size_t i = 0; i < n; i++) {
        uint32_t t = order[i].t;
        const double *bt = box + 6 * (size_t)t;
        for (size_t j = i + 1; j < n && order[j].lo <= bt[3 + axis]; j++) {
            uint32_t u = order[j].t;
            const double *bu = box + 6 * (size_t)u;
            int overlap = 1;
            for (int k = 0; k < 3 && overlap; k++)
                overlap = bt[k] <= bu[3 + k] && bu[k] <= bt[3 + k];
            if (!overlap) continue;
            if (!tri_pair_intersects(verts, m->tris + 3 * (size_t)t, m->tris + 3 * (size_t)u))
                continue;
            if (*count == 0) {
                first[0] = t < u ? t : u;
                first[1] = t < u ? u : t;
            }
            (*count)++;
        }
    }
cleanup:
    free(box);
    free(order);
    return r;
}

#undef V

/* ------------------------------------------------------------------------ */

static double signed_volume(const cb_mesh *m)
{
    /* Relative to the box centre: the same value for a closed mesh, with
     * less cancellation for cages far from the origin. */
    double lo[3], hi[3], o[3];
    cb_mesh_bbox(m, lo, hi);
    for (int k = 0; k < 3; k++) o[k] = 0.5 * (lo[k] + hi[k]);
    double v = 0.0;
    for (size_t t = 0; t < m->ntris; t++) {
        double p[3][3];
        for (int j = 0; j < 3; j++)
            for (int k = 0; k < 3; k++)
                p[j][k] = m->verts[3 * (size_t)m->tris[3 * t + j] + k] - o[k];
        v += p[0][0] * (p[1][1] * p[2][2] - p[1][2] * p[2][1]) -
             p[0][1] * (p[1][0] * p[2][2] - p[1][2] * p[2][0]) +
             p[0][2] * (p[1][0] * p[2][1] - p[1][1] * p[2][0]);
    }
    return v / 6.0;
}

static double tri_area(const double *verts, const uint32_t *t)
{
    const double *a = verts + 3 * (size_t)t[0], *b = verts + 3 * (size_t)t[1],
                 *c = verts + 3 * (size_t)t[2];
    double u[3], v[3];
    for (int k = 0; k < 3; k++) u[k] = b[k] - a[k], v[k] = c[k] - a[k];
    double x = u[1] * v[2] - u[2] * v[1], y = u[2] * v[0] - u[0] * v[2],
           z = u[0] * v[1] - u[1] * v[0];
    return 0.5 * sqrt(x * x + y * y + z * z);
}

static int repeated_index(const uint32_t *t)
{
    return t[0] == t[1] || t[1] == t[2] || t[0] == t[2];
}

#define REFUSE(...)                                                                  \
    do {                                                                             \
        if (!rep->reason[0]) snprintf(rep->reason, sizeof rep->reason, __VA_ARGS__); \
    } while (0)

/* What the passes of cb_cage_check share: the cage, the report they fill,
 * the triangles left out (skip: 1 degenerate, 2 with a repeated index, out
 * of the topology too), its edges, the triangles' union-find by shared
 * edges, and the first offender of each kind for the refusal message. */
typedef struct check_ctx {
    cb_mesh *cage;
    cb_cage_report *rep;
    double rel, diag;
    unsigned char *skip, *used;
    cbi_edges E;
    uf tuf;
    size_t first_degenerate, fn_count, first_x[2];
    uint32_t fb[2], fn[2], fm[2], first_nmv;
    unsigned base;    /* vertex and face numbers in the reason count from it */
    const char *note; /* says which */
} check_ctx;

/* A vertex or triangle index as the reason numbers it (see cb_check_options). */
static unsigned long vnum(const check_ctx *x, uint32_t v)
{
    return (unsigned long)v + x->base;
}
static unsigned long tnum(const check_ctx *x, size_t t)
{
    return (unsigned long)cb_mesh_tri_face(x->cage, t) + x->base;
}

/* Vertices: unused and duplicated positions. */
static cb_result check_vertices(check_ctx *x)
{
    const cb_mesh *cage = x->cage;
    const size_t nv = cage->nverts;
    vert_ref *vrefs = cbi_alloc_array(nv, sizeof *vrefs);
    if (!vrefs) return CB_ERR_NOMEM;
    for (size_t i = 0; i < 3 * cage->ntris; i++) x->used[cage->tris[i]] = 1;
    for (size_t v = 0; v < nv; v++) {
        x->rep->unused_verts += !x->used[v];
        vrefs[v].p = cage->verts + 3 * v, vrefs[v].id = (uint32_t)v;
    }
    qsort(vrefs, nv, sizeof *vrefs, cmp_vert_ref);
    for (size_t i = 1; i < nv; i++)
        x->rep->duplicate_verts += cmp_vert_ref(&(vert_ref){vrefs[i].p, 0},
                                                &(vert_ref){vrefs[i - 1].p, 0}) == 0;
    free(vrefs);
    return CB_OK;
}

/* Degenerate triangles: repeated indices (left out of the topology) or
 * area below rel * diag^2. */
static void find_degenerate(check_ctx *x)
{
    const cb_mesh *cage = x->cage;
    for (size_t t = 0; t < cage->ntris; t++) {
        const uint32_t *tri = cage->tris + 3 * t;
        int rep_idx = repeated_index(tri);
        if (rep_idx || tri_area(cage->verts, tri) < x->rel * x->diag * x->diag) {
            if (!x->rep->degenerate_tris) x->first_degenerate = t;
            x->rep->degenerate_tris++;
            x->skip[t] = rep_idx ? 2 : 1;
        }
    }
}

/* Edges: boundary, non-manifold and misoriented ones; triangles sharing an
 * edge join one component. */
static cb_result check_edges(check_ctx *x, cb_error *err)
{
    cb_cage_report *rep = x->rep;
    cb_result r = cbi_edges_build(&x->E, x->cage->tris, x->cage->ntris, 1);
    if (r == CB_ERR_LIMIT)
        return cbi_fail(err, r, NULL, 0, -1, "cage too large: %zu triangles", x->cage->ntris);
    if (r) return r;
    const cbi_edges *E = &x->E;
    for (size_t i = 0; i < E->ne; i++) {
        const uint32_t *u = E->use + E->start[i], *ends = E->edge + 2 * i;
        size_t c = cbi_edge_nuses(E, i);
        assert(c >= 1 && x->skip[u[0] / 3] != 2);
        rep->nedges++;
        for (size_t k = 1; k < c; k++) uf_union(&x->tuf, u[0] / 3, u[k] / 3);
        if (c == 1) {
            if (!rep->boundary_edges) x->fb[0] = ends[0], x->fb[1] = ends[1];
            rep->boundary_edges++;
        } else if (c > 2) {
            if (!rep->nonmanifold_edges)
                x->fn[0] = ends[0], x->fn[1] = ends[1], x->fn_count = c;
            rep->nonmanifold_edges++;
        } else if ((E->fedge[u[0]] & 1) == (E->fedge[u[1]] & 1)) {
            /* Both triangles run the edge the same way. */
            if (!rep->misoriented_edges) x->fm[0] = ends[0], x->fm[1] = ends[1];
            rep->misoriented_edges++;
        }
    }
    rep->closed = rep->boundary_edges == 0 && rep->nonmanifold_edges == 0;
    rep->edge_manifold = rep->nonmanifold_edges == 0;
    rep->oriented = rep->misoriented_edges == 0;
    return CB_OK;
}

/* Vertex fans (corners joined across shared edges at the vertex): one fan
 * per vertex, else the surface pinches there. fans[v] = corners - unions. */
static cb_result check_fans(check_ctx *x)
{
    const cb_mesh *cage = x->cage;
    const size_t nv = cage->nverts, nt = cage->ntris;
    cb_result r = CB_OK;
    uf cuf = {0};
    spoke *spokes = cbi_alloc_array(nt, 6 * sizeof *spokes);
    uint32_t *fans = cbi_calloc_array(nv, sizeof *fans);
    if (!spokes || !fans || !uf_init(&cuf, 3 * nt)) {
        r = CB_ERR_NOMEM;
        goto cleanup;
    }
    size_t ns = 0;
    for (size_t t = 0; t < nt; t++) {
        const uint32_t *tri = cage->tris + 3 * t;
        if (x->skip[t] == 2) continue;
        for (int k = 0; k < 3; k++) {
            uint32_t a = tri[k], b = tri[(k + 1) % 3], o = tri[(k + 2) % 3];
            uint32_t c = (uint32_t)(3 * t + (size_t)k);
            spokes[ns++] = (spoke){a, b, c};
            spokes[ns++] = (spoke){a, o, c};
            fans[a]++;
        }
    }
    qsort(spokes, ns, sizeof *spokes, cmp_spoke);
    for (size_t i = 0; i + 1 < ns; i++)
        if (spokes[i + 1].v == spokes[i].v && spokes[i + 1].x == spokes[i].x)
            fans[spokes[i].v] -= (uint32_t)uf_union(&cuf, spokes[i].c, spokes[i + 1].c);
    for (size_t v = 0; v < nv; v++)
        if (fans[v] > 1) {
            if (!x->rep->nonmanifold_vertices) x->first_nmv = (uint32_t)v;
            x->rep->nonmanifold_vertices++;
        }
    x->rep->vertex_manifold = x->rep->nonmanifold_vertices == 0;
cleanup:
    free(spokes);
    free(fans);
    uf_free(&cuf);
    return r;
}

/* Components, Euler characteristic, genus. */
static cb_result count_components(check_ctx *x)
{
    const cb_mesh *cage = x->cage;
    cb_cage_report *rep = x->rep;
    const size_t nv = cage->nverts, nt = cage->ntris;
    cb_result r = CB_OK;
    long *comp_chi = NULL;
    uint32_t *comp_id = cbi_alloc_array(nt, sizeof *comp_id);
    if (!comp_id) return CB_ERR_NOMEM;
    for (size_t t = 0; t < nt; t++) comp_id[t] = UINT32_MAX;
    for (size_t t = 0; t < nt; t++) {
        if (x->skip[t] == 2) continue;
        uint32_t root = uf_find(&x->tuf, (uint32_t)t);
        if (comp_id[root] == UINT32_MAX) comp_id[root] = (uint32_t)rep->components++;
    }
    size_t nused = nv - rep->unused_verts;
    rep->euler = (long)nused - (long)rep->nedges + (long)nt;
    int surface = rep->closed && rep->vertex_manifold && rep->oriented && rep->nedges &&
                  rep->components;
    for (size_t t = 0; t < nt && surface; t++) surface = x->skip[t] != 2;
    if (surface) {
        /* On a vertex-manifold surface all triangles at a vertex are in one
         * component, so each vertex and edge belongs to exactly one. */
        comp_chi = cbi_calloc_array(rep->components, sizeof *comp_chi);
        if (!comp_chi) {
            r = CB_ERR_NOMEM;
            goto cleanup;
        }
        for (size_t t = 0; t < nt; t++) comp_chi[comp_id[uf_find(&x->tuf, (uint32_t)t)]]++;
        for (size_t i = 0; i < x->E.ne; i++) {
            assert(cbi_edge_nuses(&x->E, i) == 2);
            comp_chi[comp_id[uf_find(&x->tuf, x->E.use[x->E.start[i]] / 3)]]--;
        }
        memset(x->used, 0, nv);
        for (size_t t = 0; t < nt; t++)
            for (int k = 0; k < 3; k++) {
                uint32_t v = cage->tris[3 * t + k];
                if (!x->used[v])
                    x->used[v] = 1, comp_chi[comp_id[uf_find(&x->tuf, (uint32_t)t)]]++;
            }
        long g = 0;
        for (size_t c = 0; c < rep->components; c++) g += (2 - comp_chi[c]) / 2;
        rep->genus = g;
    }
cleanup:
    free(comp_id);
    free(comp_chi);
    return r;
}

/* The refusal reason, first failed check first; an inverted but otherwise
 * sound cage is turned outward when fix is set. */
static void verdict(check_ctx *x, int fix)
{
    cb_mesh *cage = x->cage;
    cb_cage_report *rep = x->rep;
    const double rel = x->rel, diag = x->diag;
    const char *fw = cage->face_start ? "face" : "triangle";
    if (rep->nonmanifold_edges)
        REFUSE("cage is not edge-manifold: %zu edges in more than two triangles "
               "(first: vertices %lu-%lu, in %zu triangles; %s)",
               rep->nonmanifold_edges, vnum(x, x->fn[0]), vnum(x, x->fn[1]), x->fn_count,
               x->note);
    if (rep->boundary_edges)
        REFUSE("cage is not closed: %zu boundary edges (first: vertices %lu-%lu; %s)",
               rep->boundary_edges, vnum(x, x->fb[0]), vnum(x, x->fb[1]), x->note);
    if (rep->nonmanifold_vertices)
        REFUSE("cage is not vertex-manifold: %zu vertices join separate fans of triangles "
               "(first: vertex %lu; %s)",
               rep->nonmanifold_vertices, vnum(x, x->first_nmv), x->note);
    if (rep->misoriented_edges)
        REFUSE("cage is not consistently oriented: %zu edges traversed twice in the same "
               "direction (first: vertices %lu-%lu; %s)",
               rep->misoriented_edges, vnum(x, x->fm[0]), vnum(x, x->fm[1]), x->note);
    if (rep->degenerate_tris) {
        const uint32_t *tri = cage->tris + 3 * x->first_degenerate;
        REFUSE("cage has %zu degenerate triangles (first: %s %lu, vertices %lu %lu %lu; %s)",
               rep->degenerate_tris, fw, tnum(x, x->first_degenerate), vnum(x, tri[0]),
               vnum(x, tri[1]), vnum(x, tri[2]), x->note);
    }
    if (rep->self_intersections)
        REFUSE("cage self-intersects: %zu intersecting triangle pairs (first: %ss %lu and "
               "%lu; %s)",
               rep->self_intersections, fw, tnum(x, x->first_x[0]), tnum(x, x->first_x[1]),
               x->note);
    if (fabs(rep->volume) <= rel * diag * diag * diag)
        REFUSE("cage has zero volume (%.17g)", rep->volume);
    if (rep->inverted && !rep->reason[0]) {
        if (fix) {
            /* Swapping two corners reverses every triangle: outward again. */
            for (size_t t = 0; t < cage->ntris; t++) {
                uint32_t *tri = cage->tris + 3 * t, tmp = tri[1];
                tri[1] = tri[2], tri[2] = tmp;
            }
            rep->flipped = 1;
            rep->volume = -rep->volume;
        } else {
            REFUSE("cage is inverted (negative volume %.17g) and orientation fixing is "
                   "disabled",
                   rep->volume);
        }
    }
}

/* Planarity of each quad as read (see cb_cage_report). */
static void quad_planarity(const check_ctx *x)
{
    const cb_mesh *m = x->cage;
    cb_cage_report *rep = x->rep;
    for (size_t f = 0; f < cb_mesh_face_count(m); f++) {
        const uint32_t *c;
        if (cb_mesh_face(m, f, &c, NULL) != 4) continue;
        rep->quads++;
        const double *v[4];
        for (int k = 0; k < 4; k++) v[k] = m->verts + 3 * (size_t)c[k];
        double a[3], b[3], n[3], ctr[3];
        for (int i = 0; i < 3; i++) {
            a[i] = v[2][i] - v[0][i], b[i] = v[3][i] - v[1][i];
            ctr[i] = (v[0][i] + v[1][i] + v[2][i] + v[3][i]) / 4;
        }
        n[0] = a[1] * b[2] - a[2] * b[1];
        n[1] = a[2] * b[0] - a[0] * b[2];
        n[2] = a[0] * b[1] - a[1] * b[0];
        double nl = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        double la = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
        double lb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
        double size = la > lb ? la : lb;
        if (!(nl > 0) || !(size > 0)) continue; /* degenerate: reported as such */
        double h = 0;
        for (int k = 0; k < 4; k++) {
            double d = fabs(n[0] * (v[k][0] - ctr[0]) + n[1] * (v[k][1] - ctr[1]) +
                            n[2] * (v[k][2] - ctr[2])) /
                       nl;
            if (d > h) h = d;
        }
        double rel = h / size;
        if (rel > CB_QUAD_NONPLANAR_REL) rep->nonplanar_quads++;
        if (rel > rep->quad_planarity_max) {
            rep->quad_planarity_max = rel;
            rep->quad_planarity_face = f + (size_t)x->base;
        }
    }
}

cb_result cb_cage_check(cb_mesh *cage, const cb_check_options *opt, cb_cage_report *report,
                        cb_error *err)
{
    cb_cage_report local;
    cb_cage_report *rep = report ? report : &local;
    cb_result r = CB_OK;
    check_ctx x;
    memset(&x, 0, sizeof x);
    x.cage = cage;
    x.rep = rep;
    x.rel = opt && opt->degenerate_rel > 0 ? opt->degenerate_rel : 1e-12;
    int fix = !(opt && opt->no_fix_orientation);
    cb_format numbering = opt ? opt->numbering : CB_FMT_AUTO;
    x.base = numbering == CB_FMT_OBJ;
    x.note = numbering == CB_FMT_OBJ   ? "1-based, as in the OBJ file"
             : numbering == CB_FMT_OFF ? "0-based, as in the OFF file"
             : numbering == CB_FMT_PLY ? "0-based, as in the PLY file"
                                       : "0-based";

    memset(rep, 0, sizeof *rep);
    rep->genus = -1;
    if (!cage || (cage->nverts && !cage->verts) || (cage->ntris && !cage->tris))
        return cbi_fail(err, CB_ERR_INVALID, NULL, 0, -1, "no cage given");
    size_t nv = cage->nverts, nt = cage->ntris;
    rep->nverts = nv, rep->ntris = nt;
    if (nv > UINT32_MAX || nt > UINT32_MAX / 3)
        return cbi_fail(err, CB_ERR_LIMIT, NULL, 0, -1,
                        "cage too large: %zu vertices, %zu triangles", nv, nt);
    if (nt == 0) {
        REFUSE("cage has no triangles");
        goto done;
    }
    for (size_t i = 0; i < 3 * nt; i++)
        if (cage->tris[i] >= nv) {
            snprintf(rep->reason, sizeof rep->reason,
                     "triangle %zu has vertex index %u out of range (%zu vertices)", i / 3,
                     (unsigned)cage->tris[i], nv);
            r = cbi_fail(err, CB_ERR_RANGE, NULL, 0, -1, "%s", rep->reason);
            goto cleanup;
        }
    for (size_t i = 0; i < 3 * nv; i++)
        if (!isfinite(cage->verts[i])) {
            REFUSE("vertex %lu has a non-finite coordinate (%s)", vnum(&x, (uint32_t)(i / 3)),
                   x.note);
            goto done;
        }

    x.skip = cbi_calloc_array(nt, 1);
    x.used = cbi_calloc_array(nv, 1);
    if (!x.skip || !x.used || !uf_init(&x.tuf, nt)) {
        r = CB_ERR_NOMEM;
        goto cleanup;
    }
    x.diag = cb_mesh_diagonal(cage);
    quad_planarity(&x);
    if ((r = check_vertices(&x))) goto cleanup;
    find_degenerate(&x);
    if ((r = check_edges(&x, err))) goto cleanup;
    if ((r = check_fans(&x))) goto cleanup;
    if ((r = count_components(&x))) goto cleanup;

    /* Volume and orientation. */
    rep->volume = signed_volume(cage);
    int sound = rep->closed && rep->edge_manifold && rep->vertex_manifold && rep->oriented;
    rep->inverted = sound && rep->volume < 0;

    /* Self-intersections between non-degenerate triangles. */
    r = count_intersections(cage, x.skip, &rep->self_intersections, x.first_x);
    if (r) goto cleanup;
    verdict(&x, fix);

done:
    rep->ok = rep->reason[0] == 0;
    if (!rep->ok) r = cbi_fail(err, CB_ERR_CAGE, NULL, 0, -1, "%s", rep->reason);
cleanup:
    if (r == CB_ERR_NOMEM) {
        rep->ok = 0;
        cbi_fail(err, r, NULL, 0, -1, "out of memory checking the cage");
    }
    cbi_edges_free(&x.E);
    free(x.skip);
    free(x.used);
    uf_free(&x.tuf);
    return r;
}

#undef REFUSE

/* ------------------------------------------------------------------------ */

static int set_int(json_t *o, const char *k, long long v)
{
    return json_object_set_new(o, k, json_integer((json_int_t)v));
}

char *cb_cage_report_json(const cb_cage_report *rep)
{
    if (!rep) return NULL;
    json_t *o = json_object();
    char *s = NULL;
    if (!o) return NULL;
    int bad = 0;
    bad |= set_int(o, "vertices", (long long)rep->nverts);
    bad |= set_int(o, "triangles", (long long)rep->ntris);
    bad |= set_int(o, "edges", (long long)rep->nedges);
    bad |= json_object_set_new(o, "closed", json_boolean(rep->closed));
    bad |= set_int(o, "boundary_edges", (long long)rep->boundary_edges);
    bad |= set_int(o, "nonmanifold_edges", (long long)rep->nonmanifold_edges);
    bad |= set_int(o, "nonmanifold_vertices", (long long)rep->nonmanifold_vertices);
    bad |= json_object_set_new(o, "edge_manifold", json_boolean(rep->edge_manifold));
    bad |= json_object_set_new(o, "vertex_manifold", json_boolean(rep->vertex_manifold));
    bad |= json_object_set_new(o, "oriented", json_boolean(rep->oriented));
    bad |= set_int(o, "misoriented_edges", (long long)rep->misoriented_edges);
    /* jansson refuses non-finite reals; null says "not computed". */
    bad |= json_object_set_new(o, "volume",
                               isfinite(rep->volume) ? json_real(rep->volume) : json_null());
    bad |= json_object_set_new(o, "inverted", json_boolean(rep->inverted));
    bad |= json_object_set_new(o, "flipped", json_boolean(rep->flipped));
    bad |= set_int(o, "degenerate_tris", (long long)rep->degenerate_tris);
    bad |= set_int(o, "duplicate_verts", (long long)rep->duplicate_verts);
    bad |= set_int(o, "unused_verts", (long long)rep->unused_verts);
    bad |= set_int(o, "self_intersections", (long long)rep->self_intersections);
    bad |= set_int(o, "components", (long long)rep->components);
    bad |= set_int(o, "euler", rep->euler);
    bad |= set_int(o, "genus", rep->genus);
    bad |= json_object_set_new(o, "ok", json_boolean(rep->ok));
    bad |= json_object_set_new(o, "reason", json_string(rep->reason));
    bad |= set_int(o, "quads", (long long)rep->quads);
    if (rep->quads) {
        bad |= json_object_set_new(o, "quad_planarity_max", json_real(rep->quad_planarity_max));
        bad |= set_int(o, "quad_planarity_face", (long long)rep->quad_planarity_face);
        bad |= set_int(o, "nonplanar_quads", (long long)rep->nonplanar_quads);
    }
    if (rep->has_points) {
        bad |= set_int(o, "inside", (long long)rep->inside);
        bad |= set_int(o, "outside", (long long)rep->outside);
        bad |= set_int(o, "on", (long long)rep->on);
    }
    if (!bad)
        s = cbi_json_dumps(o, JSON_COMPACT | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(17));
    json_decref(o);
    return s;
}
