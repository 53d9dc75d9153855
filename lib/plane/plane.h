/* 2D cages and image warping: engine-internal helpers shared by lib/plane. */
#ifndef CB_PLANE_H
#define CB_PLANE_H

#include "cagebind.h"

/* Distance from p to the cage boundary and the nearest edge j with the
 * parameter t in [0, 1] of the nearest point along it. */
double cbi_cage2d_nearest(const cb_cage2d *c, const double p[2], size_t *edge, double *t);

/* Nonzero when p is inside the polygon (even-odd rule; boundary points may
 * go either way). */
int cbi_cage2d_inside(const cb_cage2d *c, const double p[2]);

/* Values of k components at a node p outside the cage, whose nearest
 * boundary point is on edge `edge` at parameter t (0 at its first vertex);
 * adjacent: the node has a neighbour inside. */
typedef void (*cbi_boundary2d)(const void *ctx, const double p[2], size_t edge, double t,
                               int adjacent, double *out);

/* Harmonic interpolation on grid g of k components: nodes outside the cage
 * take the values bv gives them, the others
 * solve the 5-point Laplace equation (cascadic multigrid, SOR sweeps until
 * the largest update is below tol). vals holds nx * ny * k doubles. */
cb_result cbi_harmonic2d_solve(const cb_cage2d *c, const cb_grid2d *g, size_t k,
                               cbi_boundary2d bv, const void *ctx, double tol, double *vals,
                               cb_error *err);

/* Seconds on a monotonic clock. */
double cbi_now(void);

#endif
