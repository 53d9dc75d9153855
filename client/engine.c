#include "engine.h"
#include "cli.h"

#include <stdio.h>
#include <string.h>
#include <time.h>

double cli_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int cli_engine_open(cli_engine *e, const char *engine, const char *precision,
                    const char *device)
{
    memset(e, 0, sizeof *e);
    if (engine && strcmp(engine, "cpu") != 0 && strcmp(engine, "opencl") != 0)
        return cli_usage_error("--engine must be cpu or opencl, not '%s'", engine);
    if (precision && strcmp(precision, "fp32") != 0 && strcmp(precision, "fp64") != 0)
        return cli_usage_error("--precision must be fp32 or fp64, not '%s'", precision);
    if (engine && strcmp(engine, "opencl") == 0) {
        fprintf(stderr, "cagebind: the OpenCL engine is not available in this build\n");
        return 2;
    }
    (void)device;
    snprintf(e->name, sizeof e->name, "cpu-fp64");
    return 0;
}

void cli_engine_close(cli_engine *e) { memset(e, 0, sizeof *e); }

cb_result cli_engine_bind(cli_engine *e, const cb_mesh *cage, const double *pts,
                          size_t npts, const cb_bind_options *opt, cb_weights *out,
                          cb_error *err)
{
    return cb_bind_cpu(cage, pts, npts, opt, out, err);
}

cb_result cli_engine_deform(cli_engine *e, const cb_weights *w, const cb_mesh *rest_cage,
                            const double *deformed, size_t nframes, const double *rest_pts,
                            const cb_deform_options *opt, double *out, cb_error *err)
{
    return cb_deform(w, rest_cage, deformed, nframes, rest_pts, opt, out, err);
}
