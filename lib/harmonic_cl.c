/* OpenCL side of the harmonic-coordinates solver: NOT IMPLEMENTED YET.
 * The solver steps are factored behind cb_hm_ops (harmonic_internal.h) so a
 * device version only has to provide the five steps (red-black smoothing
 * half sweep, residual restriction, prolongation, residual norm, Jacobi
 * sweep) on the level arrays; until then a bind that names an engine is
 * refused with CB_ERR_UNSUPPORTED rather than silently run on the CPU. */
#include "harmonic_internal.h"

cb_result cb_hm_cl_begin(void *engine, cb_hm_problem *prob, int jacobi, void **ctx,
                         cb_error *err)
{
    *ctx = NULL;
    return cb_fail(err, CB_ERR_UNSUPPORTED, "", 0, -1,
                   "harmonic: the OpenCL solver is not implemented; pass cl_engine = NULL "
                   "for the CPU solver");
}

cb_result cb_hm_cl_end(void *ctx, cb_hm_problem *prob, int download, cb_error *err)
{
    return CB_OK;
}

const cb_hm_ops cb_hm_cl_ops = {NULL, NULL, NULL, NULL, NULL};
