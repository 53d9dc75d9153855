/* The method registry's table rows (lib/methods). Not installed. */
#ifndef CB_METHODS_INTERNAL_H
#define CB_METHODS_INTERNAL_H

#include "cagebind.h"

/* Which option struct a parameter fills (cb_method_params_apply). */
enum { CB_TARGET_NONE = 0, CB_TARGET_BIND, CB_TARGET_HARMONIC, CB_TARGET_IMVC };
/* The field's type: int (integers, choices as their enum value), double. */
enum { CB_FIELD_INT = 0, CB_FIELD_DOUBLE };

typedef struct param_row {
    cb_param_spec spec;
    int target;    /* CB_TARGET_* */
    size_t offset; /* of the field in the target struct */
    int field;     /* CB_FIELD_* */
} param_row;

/* A bind's options, filled from the parameters and the run options by
 * cb_bind_method before it calls the method's bind function, so that the
 * bind functions need nothing of the table (no cycle between the files). */
typedef struct method_options {
    cb_bind_options bind; /* mvc, green */
    cb_harmonic_options harmonic;
    cb_imvc_options imvc;
    const cb_run_options *run;
} method_options;

typedef cb_result (*method_bind_fn)(const cb_mesh *cage, const double *pts, size_t npts,
                                    const method_options *o, cb_weights *out,
                                    cb_bind_reports *rep, cb_error *err);

/* A bind whose rows go to sink a chunk at a time (cb_bind_stream). */
typedef cb_result (*method_stream_fn)(const cb_mesh *cage, const double *pts, size_t npts,
                                      const method_options *o, const cb_row_sink *sink,
                                      cb_bind_reports *rep, cb_error *err);

typedef struct method_entry {
    cb_method_spec spec; /* spec.nparams rows */
    const param_row *rows;
    method_bind_fn bind;
    method_stream_fn stream; /* NULL: bind in memory, then hand the rows over */
} method_entry;

/* NULL for CB_METHOD_NONE and unknown values. */
const method_entry *cbi_method_entry_of(cb_method m);

/* The table's bind functions (lib/methods/binders.c); rep is non-NULL. */
cb_result cbi_method_bind_affine(const cb_mesh *cage, const double *pts, size_t npts,
                                 const method_options *o, cb_weights *out, cb_bind_reports *rep,
                                 cb_error *err);
cb_result cbi_method_stream_affine(const cb_mesh *cage, const double *pts, size_t npts,
                                   const method_options *o, const cb_row_sink *sink,
                                   cb_bind_reports *rep, cb_error *err);
cb_result cbi_method_bind_harmonic(const cb_mesh *cage, const double *pts, size_t npts,
                                   const method_options *o, cb_weights *out,
                                   cb_bind_reports *rep, cb_error *err);
cb_result cbi_method_bind_imvc(const cb_mesh *cage, const double *pts, size_t npts,
                               const method_options *o, cb_weights *out, cb_bind_reports *rep,
                               cb_error *err);
cb_result cbi_method_bind_qmvc(const cb_mesh *cage, const double *pts, size_t npts,
                               const method_options *o, cb_weights *out, cb_bind_reports *rep,
                               cb_error *err);

#endif
