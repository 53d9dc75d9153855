#include "cli.h"
#include "engine.h"

#include <stdlib.h>
#include <string.h>

static void print_quality(const cb_quality *q, const cb_weights *w, const char *engine,
                          const char *out, double seconds)
{
    printf("bound %zu points to %zu cage vertices", q->npoints, w->nphi);
    if (w->npsi) printf(" and %zu faces", w->npsi);
    printf(" with %s (%s) in %.3f s\n", cb_method_name(w->method), engine, seconds);
    printf("  reconstruction error  mean %.3g  max %.3g  (relative to diagonal %.3g: mean %.3g, max %.3g)\n",
           q->err_mean, q->err_max, q->diag, q->err_mean_rel, q->err_max_rel);
    printf("  partition of unity    max |sum w - 1| = %.3g\n", q->pou_max);
    printf("  negativity            min weight %.4g, %.2f%% negative entries, negative mass mean %.4g max %.4g\n",
           q->min_weight, 100.0 * q->neg_share, q->neg_mass_mean, q->neg_mass_max);
    printf("  points                %zu outside the cage, %zu on it\n", q->outside, q->on);
    if (out) printf("  weights               %s\n", out);
}

int cmd_bind(int argc, char **argv)
{
    const char *method_s = "mvc", *out = NULL, *dtype_s = "f32";
    const char *engine_s = NULL, *prec_s = NULL, *device = NULL;
    int json = 0, quiet = 0;
    cli_opt opts[] = {
        {"--method", "-m", 1, &method_s, NULL},
        {"--output", "-o", 1, &out, NULL},
        {"--dtype", NULL, 1, &dtype_s, NULL},
        {"--engine", NULL, 1, &engine_s, NULL},
        {"--precision", NULL, 1, &prec_s, NULL},
        {"--device", NULL, 1, &device, NULL},
        {"--json", NULL, 0, NULL, &json},
        {"--quiet", "-q", 0, NULL, &quiet},
        {NULL, NULL, 0, NULL, NULL},
    };
    cli_args a;
    int rc = cli_parse(argc, argv, opts, &a);
    if (rc) return rc;
    if (a.npos != 2) return cli_usage_error("bind needs MESH and CAGE");
    cb_method method = cb_method_from_name(method_s);
    if (method != CB_METHOD_MVC && method != CB_METHOD_GREEN)
        return cli_usage_error("unknown or unsupported method '%s' (use mvc or green)", method_s);
    cb_dtype dtype;
    if (strcmp(dtype_s, "f32") == 0) dtype = CB_DTYPE_F32;
    else if (strcmp(dtype_s, "f64") == 0) dtype = CB_DTYPE_F64;
    else return cli_usage_error("--dtype must be f32 or f64, not '%s'", dtype_s);
    cli_engine eng;
    rc = cli_engine_open(&eng, engine_s, prec_s, device);
    if (rc) return rc;

    cb_error err = {0};
    cb_mesh mesh = {0}, cage = {0};
    cb_cage_report rep = {0};
    cb_weights w = {0};
    cb_quality q = {0};
    char mesh_hash[72], cage_hash[72], side[4096];
    cb_result r = cb_mesh_read_file(a.pos[0], CB_FMT_AUTO, NULL, &mesh, &err);
    if (!r) r = cb_mesh_read_file(a.pos[1], CB_FMT_AUTO, NULL, &cage, &err);
    if (!r) r = cb_sha256_file(a.pos[0], mesh_hash, &err);
    if (!r) r = cb_sha256_file(a.pos[1], cage_hash, &err);
    if (r) {
        rc = cli_report_error(&err, r);
        goto done;
    }
    r = cb_cage_check(&cage, NULL, &rep, &err);
    if (r == CB_ERR_CAGE) {
        fprintf(stderr, "cagebind: %s: cage refused: %s\n", a.pos[1], rep.reason);
        rc = 2;
        goto done;
    }
    if (r) {
        rc = cli_report_error(&err, r);
        goto done;
    }
    if (rep.flipped && !quiet)
        fprintf(stderr, "cagebind: %s: cage was inside out; triangles flipped\n", a.pos[1]);

    cb_bind_options bo = {0};
    bo.method = method;
    bo.progress = cli_progress;
    double t0 = cli_now();
    r = cli_engine_bind(&eng, &cage, mesh.verts, mesh.nverts, &bo, &w, &err);
    cli_progress_end();
    double seconds = cli_now() - t0;
    if (r) {
        rc = cli_report_error(&err, r);
        goto done;
    }
    r = cb_quality_compute(&w, &cage, mesh.verts, mesh.nverts, &q, &err);
    if (r) {
        rc = cli_report_error(&err, r);
        goto done;
    }
    if (out) {
        size_t shape[2] = {w.npoints, w.ncols};
        r = cb_npy_write(out, dtype, w.w, shape, 2, &err);
        if (!r) {
            cb_binding_meta meta = {0};
            meta.method = method;
            meta.params_json = "{}";
            meta.engine = eng.name;
            memcpy(meta.mesh_hash, mesh_hash, sizeof mesh_hash);
            memcpy(meta.cage_hash, cage_hash, sizeof cage_hash);
            meta.cage = &cage;
            meta.npoints = w.npoints;
            meta.nphi = w.nphi;
            meta.npsi = w.npsi;
            meta.dtype = dtype;
            meta.quality = &q;
            meta.cage_report = &rep;
            cb_sidecar_path(out, side, sizeof side);
            r = cb_sidecar_write(side, &meta, &err);
        }
        if (r) {
            rc = cli_report_error(&err, r);
            goto done;
        }
    }
    if (json)
        rc = cli_print_json(cb_quality_json(&q));
    else if (!quiet)
        print_quality(&q, &w, eng.name, out, seconds);
done:
    cb_weights_free(&w);
    cb_mesh_free(&mesh);
    cb_mesh_free(&cage);
    cli_engine_close(&eng);
    return rc;
}
