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

/* Seconds on a monotonic clock. */
double cbi_now(void);

#endif
