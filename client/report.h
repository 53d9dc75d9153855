/* cagebind report: what the command computes for each weight file (a run)
 * and the writer that lays it out as one self-contained HTML page. */
#ifndef CB_CLI_REPORT_H
#define CB_CLI_REPORT_H

#include "cli.h"

#include <stdio.h>

/* As many runs as the colour-blind-safe palette has colours (Okabe & Ito). */
#define REPORT_MAX_RUNS 8

typedef struct report_run {
    const char *path; /* the weight file, as given */
    cb_method method;
    cb_dtype dtype;
    int sparse;    /* a CSR .npz */
    size_t nnz;    /* sparse: entries stored */
    size_t ncols;  /* columns of the weights */
    cb_quality q;  /* rest-pose quality of the values as stored */
    double *pts;   /* the deformed model, 3 * nverts */
    cb_measures m; /* of the deformed model */
    cli_measure_stats st;
    cli_measure_change ch; /* against the rest pose */
    double *tri_ratio;     /* per triangle: deformed area / rest area (NaN: zero rest area) */
} report_run;

typedef struct report {
    const char *mesh_path, *cage_path, *deformed_path;
    const cb_mesh *mesh;     /* the rest pose (its triangles) */
    const cb_measures *rest; /* of the rest pose */
    cli_measure_stats rest_st;
    const cb_mesh *cage;    /* the rest cage, faces as read */
    const double *cage_def; /* the deformed cage, 3 * cage->nverts */
    double diag;            /* the rest model's bounding-box diagonal */
    size_t nruns;
    const report_run *runs;
} report;

/* Writes the page to f. Returns 0, or CB_ERR_NOMEM / CB_ERR_IO. */
cb_result report_write_html(FILE *f, const report *r);

#endif
