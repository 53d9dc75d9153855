/* Per-bind state of the CPU reference (lib/coords/mvc.c, lib/coords/green.c,
 * lib/coords/bind_cpu.c). Not installed.
 *
 * Binding is O(N F). Much of a triangle's work depends only on one of its
 * vertices (e = v - p, |e|, e/|e|) or one of its edges (arc length, edge
 * cross product, Green's log term), and every vertex and edge is shared by
 * several triangles, so the contexts below compute those once per point
 * into scratch arrays sized once per bind, and keep what depends on the cage
 * alone (face normals, areas, edge lengths) from the start. */
#ifndef CB_COORDS_INTERNAL_H
#define CB_COORDS_INTERNAL_H

#include "cagebind.h"
#include "geom/geom.h"

typedef struct cbi_mvc_ctx {
    const double *verts;
    const uint32_t *tris;
    size_t nv, nt;
    cbi_edges topo;
    double *face; /* per face: N (area vector), |N|^2, |N| */
    double *vs;   /* per point, per vertex: e, |e|, e / |e| */
    double *es;   /* per point, per edge: X = e x (v_b - v_a), theta X / |X| */
} cbi_mvc_ctx;

/* The cage arrays must outlive the context. CB_ERR_NOMEM on failure. */
cb_result cbi_mvc_ctx_init(cbi_mvc_ctx *c, const double *verts, size_t nv, const uint32_t *tris,
                           size_t nt);
void cbi_mvc_ctx_free(cbi_mvc_ctx *c);
/* As cb_mvc_point, with the context's cage. */
int cbi_mvc_ctx_point(cbi_mvc_ctx *c, const double p[3], double tol, double *w, double *unnorm,
                      double *dist);

/* One triangle (a, b, c) of a cage at p: its unnormalized mean value
 * weights (the integral over its spherical projection of the barycentric
 * coordinates divided by the distance) into w. Returns 0; 1 when p is within
 * tol of it (w: its barycentric coordinates of p); -1 when it contributes
 * nothing (zero area, or p in its plane outside it; w unset). */
int cbi_mvc_triangle(const double *a, const double *b, const double *c, const double p[3],
                     double tol, double w[3]);

/* A cage as quad mean value coordinates see it (lib/coords/qmvc.c): its
 * convex quads as bilinear patches, corners in the orientation of its
 * triangles, and the triangles of its other faces. With no quads, the MVC
 * context computes every point. */
typedef struct cbi_qmvc_cage {
    const double *verts;
    size_t nv, nq, nt;
    uint32_t *quads; /* 4 * nq */
    uint32_t *tris;  /* 3 * nt */
    cbi_mvc_ctx mvc; /* nq == 0 only */
} cbi_qmvc_cage;

/* cage's arrays must outlive it. CB_ERR_NOMEM on failure. */
cb_result cbi_qmvc_cage_init(cbi_qmvc_cage *c, const cb_mesh *cage);
void cbi_qmvc_cage_free(cbi_qmvc_cage *c);
/* Normalized weights of x into w (nv); 1 when x is within tol of the cage
 * (w: the surface interpolation there), else 0. */
int cbi_qmvc_point(cbi_qmvc_cage *c, const double x[3], double tol, double *w);
/* Unnormalized weights w of x (nv, not on the cage) made final as
 * cbi_qmvc_point makes its own: normalized, linear precision restored. */
void cbi_qmvc_finish(const cbi_qmvc_cage *c, const double x[3], double *w);

typedef struct cbi_green_ctx {
    const double *verts;
    const uint32_t *tris;
    size_t nv, nt;
    cbi_edges topo;
    int degenerate; /* some face has zero area (it is skipped) */
    double *face;   /* per face: N, |N|, n, area, n x d_k (k = 0..2) */
    double *elen;   /* per edge: |v_b - v_a| and its inverse (0 for 0) */
    double *vs;     /* per point, per vertex: e, |e| */
    double *es;     /* per point, per edge: J = e x (v_a - v_b), C, e_a . e_b */
} cbi_green_ctx;

cb_result cbi_green_ctx_init(cbi_green_ctx *c, const double *verts, size_t nv,
                             const uint32_t *tris, size_t nt);
void cbi_green_ctx_free(cbi_green_ctx *c);
/* As cb_green_point. *plane_min (may be NULL) gets the least distance from p
 * to the plane of a face (rounding aside): a lower bound on the distance to
 * the surface unless c->degenerate. */
void cbi_green_ctx_point(cbi_green_ctx *c, const double p[3], double *phi, double *psi,
                         double *plane_min);

#endif
