/* Harmonic coordinates internals shared by lib/coords/harmonic.c (grid, CPU solver,
 * sampling) and lib/cl/harmonic_cl.c (the same solver steps on an OpenCL
 * device, handed to harmonic.c as a cbi_hm_device). Not installed. */
#ifndef CB_HARMONIC_INTERNAL_H
#define CB_HARMONIC_INTERNAL_H

#include "core/internal.h"

#include <stdint.h>

/* Functions per cell are padded to a multiple of this (float16 lanes). */
#define CB_HM_LANES 16
#define CB_HM_MAX_LEVELS 12

/* One level of the masked grid. Values live in "slots" of cp floats:
 * [0, nunk) the unknowns (interior cells), red cells ((x+y+z) even) first,
 * black after nred; then fixed slots: on level 0 one per boundary cell
 * (hat values) followed by a zero slot, on coarser levels just the zero
 * slot (the error equation has homogeneous Dirichlet values). */
typedef struct cbi_hm_level {
    int nx, ny, nz;
    size_t nunk, nred, nslots, zero_slot;
    int32_t *map;    /* nx*ny*nz cells -> slot (exterior: zero_slot) */
    int32_t *cellof; /* nunk: linear cell index x + nx*(y + ny*z) */
    int32_t *nb;     /* 6*nunk neighbour slots (-x,+x,-y,+y,-z,+z) */
    int32_t *child;  /* levels > 0: 8*nunk fine unknowns or -1 */
    int32_t *pro;    /* levels < last: 8*nunk coarse slots for trilinear
                        prolongation, bit b of the index = step along axis b */
    float *u;        /* nslots*cp */
    float *f;        /* nunk*cp right-hand side; NULL on level 0 (Laplace) */
    float *diag;     /* level 0 of a sub-cell boundary: nunk diagonal entries
                        (sum of the arms' 1 / theta; its fixed slots hold
                        boundary values / theta); else NULL: 6 */
} cbi_hm_level;

typedef struct cbi_hm_problem {
    size_t c, cp; /* functions (cage vertices), padded count */
    int nlev;
    cbi_hm_level lev[CB_HM_MAX_LEVELS];
} cbi_hm_problem;

/* Trilinear cell-centred prolongation weights by pro index bit pattern. */
extern const float cbi_hm_pro_weight[8];

/* The solver steps, implemented on the CPU (harmonic.c) and on a device
 * (harmonic_cl.c). ctx is the implementation's state.
 *
 * Red-black Gauss-Seidel leaves the residual of the colour it just updated
 * at zero (in exact arithmetic: u = (sum of neighbours + f) / diag there), and
 * a red update does not read the old red value. The V-cycle exploits both:
 * pre-smoothing ends with a black half sweep, so the restriction needs the
 * residuals of red children only; post-smoothing starts with a red half
 * sweep, so the prolongation corrects black unknowns only; the residual
 * norm after a cycle (which ends black) sums red unknowns only. Each of
 * these is then half a fine sweep instead of a whole one. */
typedef struct cbi_hm_ops {
    /* One Gauss-Seidel half sweep over one colour of a level, over-relaxed
     * by omega (1: plain); when maxc is non-NULL it receives the largest
     * change of a value. */
    cb_result (*smooth)(void *ctx, int level, int colour, float omega, float *maxc,
                        cb_error *err);
    /* f of level+1 = restricted residual of level (red children only:
     * called after a black half sweep); u of level+1 = 0. */
    cb_result (*restrict_residual)(void *ctx, int level, cb_error *err);
    /* u of level += trilinear prolongation of u of level+1, on the black
     * unknowns only (a red half sweep follows). */
    cb_result (*prolong)(void *ctx, int level, cb_error *err);
    /* Squared 2-norm of the level-0 residual, summed over all functions;
     * red_only: over red unknowns (after a black half sweep). */
    cb_result (*norm2)(void *ctx, int red_only, double *r2, cb_error *err);
    /* One plain Jacobi sweep on level 0; r2 gets the squared residual
     * norm of the iterate before the sweep, maxc the largest change. */
    cb_result (*jacobi)(void *ctx, double *r2, float *maxc, cb_error *err);
    /* Device only (NULL on the CPU): copy f of a level to the host arrays
     * (to_host) or u of the level from them, so that the tiny coarsest
     * level is swept on the host instead of by a hundred kernel launches. */
    cb_result (*sync_level)(void *ctx, int level, int to_host, cb_error *err);
} cbi_hm_ops;

/* A device the solver runs on, supplied by the layer above (lib/cl builds
 * one from an OpenCL engine): begin uploads prob and returns a context for
 * ops; end downloads level-0 values into prob (when download) and releases
 * everything. */
typedef struct cbi_hm_device {
    void *dev;
    const cbi_hm_ops *ops;
    cb_result (*begin)(void *dev, cbi_hm_problem *prob, int jacobi, void **ctx, cb_error *err);
    cb_result (*end)(void *ctx, cbi_hm_problem *prob, int download, cb_error *err);
} cbi_hm_device;

/* cb_bind_harmonic with the device made explicit: dev NULL solves on the
 * CPU's threads; opt->cl_engine is not read. */
cb_result cbi_bind_harmonic(const cb_mesh *cage, const double *pts, size_t npts,
                            const cb_harmonic_options *opt, const cbi_hm_device *dev,
                            cb_weights *out, cb_harmonic_report *rep, cb_error *err);

#endif
