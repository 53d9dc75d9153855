/* The quad-MVC integral by tessellation (tests/support/qmvc_tess.c). */
#ifndef CB_QMVC_TESS_H
#define CB_QMVC_TESS_H

#include "cagebind.h"

/* Normalized quad mean value coordinates of x (m->nverts values into w)
 * for a cage whose faces as read are all quads, each the bilinear patch
 * through its corners: every patch tessellated into flat triangles on a
 * quadtree graded towards x (a leaf no larger than half its distance), each
 * leaf cut into 2^k x 2^k cells for k = 2..5, each triangle integrated in
 * closed form by MVC's triangle integral with the bilinear coordinates of
 * its corners, and Romberg's table over k (an error expansion in h^2, h^4,
 * h^6) taken to its last entry. *spread gets that entry's last correction
 * (an estimate of its error). CB_ERR_UNSUPPORTED for a face that is not a
 * quad, CB_ERR_INVALID for x on the cage, CB_ERR_NOMEM. */
cb_result fx_qmvc_tessellated(const cb_mesh *m, const double x[3], double *w, double *spread);

#endif
