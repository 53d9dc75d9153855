/* Each method's bind for cb_bind_method: the run options on top of the
 * options the parameters filled, then the method's own entry point. */
#include "core/internal.h"
#include "cl/cl_internal.h"
#include "cl/cl_stream.h"
#include "coords/stream_internal.h"
#include "methods_internal.h"

static cb_bind_options affine_options(const method_options *o)
{
    const cb_run_options *run = o->run;
    cb_bind_options b = o->bind;
    b.progress = run->progress;
    b.progress_user = run->progress_user;
    b.chunk = run->chunk;
    b.storage = run->storage;
    return b;
}

cb_result cbi_method_bind_affine(const cb_mesh *cage, const double *pts, size_t npts,
                                 const method_options *o, cb_weights *out, cb_bind_reports *rep,
                                 cb_error *err)
{
    (void)rep;
    const cb_run_options *run = o->run;
    cb_bind_options b = affine_options(o);
    if (run->engine)
        return cb_bind_cl(run->engine, cage, pts, npts, &b, run->precision, out, err);
    return cb_bind_cpu(cage, pts, npts, &b, out, err);
}

cb_result cbi_method_stream_affine(const cb_mesh *cage, const double *pts, size_t npts,
                                   const method_options *o, const cb_row_sink *sink,
                                   cb_bind_reports *rep, cb_error *err)
{
    (void)rep;
    const cb_run_options *run = o->run;
    cb_bind_options b = affine_options(o);
    if (run->engine)
        return cbi_bind_cl_stream(run->engine, cage, pts, npts, &b, run->precision, sink, err);
    return cbi_bind_cpu_stream(cage, pts, npts, &b, sink, err);
}

cb_result cbi_method_bind_harmonic(const cb_mesh *cage, const double *pts, size_t npts,
                                   const method_options *o, cb_weights *out,
                                   cb_bind_reports *rep, cb_error *err)
{
    cb_harmonic_options h = o->harmonic;
    h.progress = o->run->progress;
    h.progress_user = o->run->progress_user;
    h.cl_engine = o->run->engine;
    return cb_bind_harmonic(cage, pts, npts, &h, out, &rep->harmonic, err);
}

cb_result cbi_method_bind_imvc(const cb_mesh *cage, const double *pts, size_t npts,
                               const method_options *o, cb_weights *out, cb_bind_reports *rep,
                               cb_error *err)
{
    cb_imvc_options m = o->imvc;
    m.progress = o->run->progress;
    m.progress_user = o->run->progress_user;
    m.cl_engine = o->run->engine;
    m.cl_precision = o->run->precision;
    return cb_bind_imvc(cage, pts, npts, &m, out, &rep->imvc, err);
}

cb_result cbi_method_bind_qmvc(const cb_mesh *cage, const double *pts, size_t npts,
                               const method_options *o, cb_weights *out, cb_bind_reports *rep,
                               cb_error *err)
{
    (void)rep;
    const cb_run_options *run = o->run;
    cb_bind_options b = affine_options(o);
    b.method = CB_METHOD_QMVC;
    if (run->engine)
        return cbi_cl_bind_qmvc(run->engine, cage, pts, npts, &b, run->precision, out, err);
    return cb_bind_qmvc(cage, pts, npts, &b, out, err);
}
