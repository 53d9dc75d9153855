#include "cli.h"
#include "engine.h"

#include <jansson.h>
#include <stdlib.h>
#include <string.h>

static void print_quality(const cb_quality *q, const cb_weights *w, const char *engine,
                          const char *out, double seconds)
{
    printf("bound %zu points to %zu cage vertices", q->npoints, w->nphi);
    if (w->npsi) printf(" and %zu faces", w->npsi);
    printf(" with %s (%s) in %.3f s\n", cb_method_name(w->method), engine, seconds);
    printf("  reconstruction error  mean %.3g  max %.3g  (relative to diagonal %.3g: mean "
           "%.3g, max %.3g)\n",
           q->err_mean, q->err_max, q->diag, q->err_mean_rel, q->err_max_rel);
    printf("  partition of unity    max |sum w - 1| = %.3g\n", q->pou_max);
    printf("  negativity            min weight %.4g, %.2f%% negative entries, negative mass "
           "mean %.4g max %.4g\n",
           q->min_weight, 100.0 * q->neg_share, q->neg_mass_mean, q->neg_mass_max);
    printf("  points                %zu outside the cage, %zu on it\n", q->outside, q->on);
    if (out) printf("  weights               %s\n", out);
}

static int has_suffix(const char *s, const char *suf)
{
    size_t n = strlen(s), k = strlen(suf);
    return n >= k && strcmp(s + n - k, suf) == 0;
}

void cli_method_flags_init(cli_method_flags *mf)
{
    memset(mf, 0, sizeof *mf);
    for (size_t m = 0; m < cb_method_count(); m++) {
        const cb_method_spec *ms = cb_method_spec_at(m);
        for (size_t i = 0; i < ms->nparams; i++) {
            const char *f = cb_method_param(ms, i)->flag;
            size_t k = 0;
            while (k < mf->n && strcmp(mf->flag[k], f) != 0) k++;
            if (k == mf->n && mf->n < CLI_MAX_FLAGS) mf->flag[mf->n++] = f;
        }
    }
}

void cli_method_flags_opts(cli_method_flags *mf, cli_opt *opts)
{
    for (size_t k = 0; k < mf->n; k++)
        opts[k] = (cli_opt){mf->flag[k], NULL, 1, &mf->value[k], NULL};
}

int cli_method_params(cb_method m, const cli_method_flags *mf, cb_method_params *p)
{
    cb_error err = {0};
    if (cb_method_params_init(p, m, &err)) return cli_usage_error("%s", err.message);
    for (size_t k = 0; k < mf->n; k++)
        if (mf->value[k] && cb_method_param_set(p, mf->flag[k], mf->value[k], &err))
            return cli_usage_error("%s", err.message);
    return 0;
}

static void print_harmonic(const cb_harmonic_report *h)
{
    printf("  grid                  %d x %d x %d cells of %.4g (%zu interior, %zu boundary, "
           "%zu exterior), %.1f MiB\n",
           h->nx, h->ny, h->nz, h->cell, h->cells_interior, h->cells_boundary,
           h->cells_exterior, (double)h->memory_bytes / (1024.0 * 1024.0));
    printf("  solver                %d iterations, %.1f fine-sweep equivalents, relative "
           "residual %.3g%s\n",
           h->iterations, h->fine_sweeps, h->residual, h->on_device ? " (on the device)" : "");
    printf("  thesis criterion      largest change in the last sweep %.3g\n", h->max_change);
    printf("  sampling              %zu points outside/on the cage took hat values; sum drift "
           "%.3g before renormalizing\n",
           h->outside_points, h->drift_max);
    printf("  raw reconstruction    max %.3g of the diagonal\n", h->recon_err_max_rel);
    printf("  time                  classify %.3f s, boundary %.3f s, solve %.3f s, sample "
           "%.3f s\n",
           h->t_classify, h->t_boundary, h->t_solve, h->t_sample);
}

static void print_imvc(const cb_imvc_report *r)
{
    printf("  MDS Gram matrix       %zu negative eigenvalues (%.1f%% of the spectrum's mass)\n",
           r->negative_eigenvalues, 100.0 * r->negative_eig_mass);
    printf("  interior distances    %zu clamped, %zu raised to the Euclidean bound, %zu points "
           "on the cage\n",
           r->clamped, r->raised, r->surface_points);
    printf("  before correction     error mean %.4g max %.4g (relative %.4g / %.4g)\n",
           r->err_before_mean, r->err_before_max, r->err_before_mean_rel,
           r->err_before_max_rel);
    printf("  after correction      error mean %.3g max %.3g, max |sum w - 1| %.3g\n",
           r->err_after_mean, r->err_after_max, r->pou_after_max);
    printf("  time                  distances %.3f s, mvc %.3f s, product %.3f s, correction "
           "%.3f s\n",
           r->t_distances, r->t_mvc, r->t_product, r->t_correction);
}

static int print_json_report(const cb_quality *q, const cb_bind_reports *reps,
                             const cb_sparse_report *sr)
{
    char *text = cb_bind_report_json(q, reps, sr);
    json_t *o = text ? json_loads(text, 0, NULL) : NULL;
    free(text);
    if (!o) return cli_print_json(NULL);
    int rc = cli_print_json(json_dumps(o, JSON_INDENT(2) | JSON_REAL_PRECISION(10)));
    json_decref(o);
    return rc;
}

/* The options every method shares (bind_usage and cmd_bind). */
#define COMMON_OPTS(method_s, out, dtype_s, engine_s, prec_s, device, json, quiet)     \
    {"--method", "-m", 1, &method_s, NULL}, {"--output", "-o", 1, &out, NULL},         \
        {"--dtype", NULL, 1, &dtype_s, NULL}, {"--engine", NULL, 1, &engine_s, NULL},  \
        {"--precision", NULL, 1, &prec_s, NULL}, {"--device", NULL, 1, &device, NULL}, \
        {"--json", NULL, 0, NULL, &json},                                              \
    {                                                                                  \
        "--quiet", "-q", 0, NULL, &quiet                                               \
    }
#define NCOMMON 8

void cmd_bind_usage(FILE *f)
{
    fputs("  bind MESH CAGE [--method METHOD] [-o WEIGHTS.npy] [--dtype f32|f64]\n"
          "       [--engine cpu|opencl] [--precision fp32|fp64] [--device SEL] [--json]\n"
          "       [-q|--quiet] [--gltf-mesh NAME] [METHOD PARAMETERS]\n"
          "      compute weights of every model vertex; writes WEIGHTS.npy and a\n"
          "      WEIGHTS.json sidecar (method, parameters, hashes, cage, quality report);\n"
          "      with --sparse THRESHOLD -o WEIGHTS.npz, a SciPy CSR .npz and its sidecar\n"
          "      WEIGHTS.npz.json. The quality report is measured on the values written.\n"
          "      --quiet prints nothing on success; --json prints the report as JSON;\n"
          "      --gltf-mesh binds the glTF mesh of that name (default: the first)\n"
          "      methods and their parameters (default method mvc):\n",
          f);
    for (size_t m = 0; m < cb_method_count(); m++) {
        const cb_method_spec *ms = cb_method_spec_at(m);
        fprintf(f, "        %-9s %s\n", ms->name, ms->summary);
        for (size_t i = 0; i < ms->nparams; i++) {
            const cb_param_spec *ps = cb_method_param(ms, i);
            char def[64];
            if (ps->type == CB_PARAM_CHOICE)
                snprintf(def, sizeof def, "%s", ps->choices[(int)ps->def]);
            else if (ps->flags & CB_PARAM_CLI_ONLY)
                snprintf(def, sizeof def, "off");
            else
                snprintf(def, sizeof def, "%g", ps->def);
            fprintf(f, "          %-16s %s, default %s\n          %-16s %s\n", ps->flag,
                    ps->range, def, "", ps->help);
        }
    }
}

/* Points per chunk of a streamed bind from $CAGEBIND_CHUNK (tests use it to
 * force many chunks); 0, the engine's choice, when unset or not a count. */
static size_t env_chunk(void)
{
    const char *s = getenv("CAGEBIND_CHUNK");
    if (!s || !*s) return 0;
    char *end = NULL;
    unsigned long long v = strtoull(s, &end, 10);
    return end && !*end && v > 0 && v <= (1ull << 30) ? (size_t)v : 0;
}

static cb_result out_of_memory(cb_error *err)
{
    snprintf(err->message, sizeof err->message, "out of memory");
    err->code = CB_ERR_NOMEM;
    return CB_ERR_NOMEM;
}

/* A dense bind's rows, straight to the .npy (header first; out.tmp until
 * committed), or nowhere when there is no output: no full matrix is ever
 * held. */
typedef struct bind_sink {
    const char *path; /* NULL: the report only */
    cb_npy_writer *writer;
    cb_weights shape; /* no data */
} bind_sink;

static cb_result sink_begin(void *user, const cb_weights *shape, cb_error *err)
{
    bind_sink *s = user;
    s->shape = *shape;
    /* A bind retried on the CPU starts its file over. */
    cb_npy_writer_abort(s->writer);
    s->writer = NULL;
    if (!s->path) return CB_OK;
    size_t dims[2] = {shape->npoints, shape->ncols};
    return cb_npy_writer_open(s->path, shape->dtype, dims, 2, &s->writer, err);
}

static cb_result sink_rows(void *user, size_t first, size_t count, const void *data,
                           cb_error *err)
{
    (void)first;
    bind_sink *s = user;
    if (!s->writer) return CB_OK;
    return cb_npy_writer_write(s->writer, data, count * s->shape.ncols, err);
}

/* The bind on the chosen engine, or on the CPU when the device has nothing
 * of the method and no engine was asked for (e.g. harmonic's cg solve). */
static int fall_back_to_cpu(cb_result r, cb_run_options *run, cli_engine *eng,
                            const char *engine_s)
{
    if (r != CB_ERR_UNSUPPORTED || !run->engine || engine_s) return 0;
    run->engine = NULL;
    snprintf(eng->name, sizeof eng->name, "cpu-fp64");
    return 1;
}

static cb_result bind_streamed(const cb_mesh *cage, const cb_mesh *mesh,
                               const cb_method_params *mp, cb_run_options *run, cli_engine *eng,
                               const char *engine_s, cb_dtype dtype, bind_sink *bs,
                               cb_quality *q, cb_bind_reports *reps, cb_error *err)
{
    /* The report describes the values as written: the sink's rows are
     * rounded to floats for an f32 file. */
    cb_row_sink sink = {sink_begin, sink_rows, bs, dtype, q};
    cb_result r = cb_bind_stream(cage, mesh->verts, mesh->nverts, mp, run, &sink, reps, err);
    if (fall_back_to_cpu(r, run, eng, engine_s))
        r = cb_bind_stream(cage, mesh->verts, mesh->nverts, mp, run, &sink, reps, err);
    return r;
}

/* Sparse output needs every row to threshold and renormalize: the weights
 * in memory, then the CSR .npz. */
static cb_result bind_sparse(const cb_mesh *cage, const cb_mesh *mesh,
                             const cb_method_params *mp, cb_run_options *run, cli_engine *eng,
                             const char *engine_s, double threshold, cb_dtype dtype,
                             const char *out, cb_weights *w, cb_quality *q,
                             cb_sparse_report *srep, cb_bind_reports *reps, cb_error *err)
{
    cb_result r = cb_bind_method(cage, mesh->verts, mesh->nverts, mp, run, w, reps, err);
    if (fall_back_to_cpu(r, run, eng, engine_s))
        r = cb_bind_method(cage, mesh->verts, mesh->nverts, mp, run, w, reps, err);
    if (r) return r;
    /* The report describes the values as written: rounded to floats for an
     * f32 file, thresholded and renormalized. */
    if (dtype == CB_DTYPE_F32) r = cb_weights_convert(w, CB_DTYPE_F32, err);
    cb_sparse_weights sw = {0};
    if (!r) r = cb_weights_sparsify(w, threshold, cage, mesh->verts, &sw, srep, err);
    cb_sparse_weights_round(&sw, dtype);
    if (!r) r = cb_quality_compute_sparse(&sw, cage, mesh->verts, mesh->nverts, q, err);
    srep->recon_err_max = q->err_max;
    srep->recon_err_max_rel = q->err_max_rel;
    if (!r) r = cb_npz_write_csr(out, &sw, dtype, err);
    cb_sparse_weights_free(&sw);
    return r;
}

int cmd_bind(int argc, char **argv)
{
    const char *method_s = "mvc", *out = NULL, *dtype_s = "f32";
    const char *engine_s = NULL, *prec_s = NULL, *device = NULL;
    const char *gltf_mesh = NULL;
    int json = 0, quiet = 0;
    cli_method_flags mf;
    cli_method_flags_init(&mf);
    cli_opt opts[NCOMMON + CLI_MAX_FLAGS + 2] = {
        COMMON_OPTS(method_s, out, dtype_s, engine_s, prec_s, device, json, quiet),
    };
    cli_method_flags_opts(&mf, opts + NCOMMON);
    opts[NCOMMON + mf.n] = (cli_opt){"--gltf-mesh", NULL, 1, &gltf_mesh, NULL};
    cli_args a;
    int rc = cli_parse(argc, argv, opts, &a);
    if (rc) return rc;
    if (a.npos != 2) return cli_usage_error("bind needs MESH and CAGE");
    cb_method method = cb_method_from_name(method_s);
    if (method == CB_METHOD_NONE)
        return cli_usage_error("unknown method '%s' (use mvc, green, harmonic, imvc or qmvc)",
                               method_s);
    cb_method_params mp;
    rc = cli_method_params(method, &mf, &mp);
    if (rc) return rc;
    double sparse_threshold = 0;
    int sparse = cb_method_param_get(&mp, "sparse", &sparse_threshold) == 1;
    if (sparse && (!out || !has_suffix(out, ".npz")))
        return cli_usage_error("--sparse writes a CSR .npz: give -o WEIGHTS.npz");
    if (out && has_suffix(out, ".npz") && !sparse)
        return cli_usage_error("a .npz output needs --sparse THRESHOLD");
    cb_dtype dtype;
    if (strcmp(dtype_s, "f32") == 0)
        dtype = CB_DTYPE_F32;
    else if (strcmp(dtype_s, "f64") == 0)
        dtype = CB_DTYPE_F64;
    else
        return cli_usage_error("--dtype must be f32 or f64, not '%s'", dtype_s);
    cli_engine eng;
    rc = cli_engine_open(&eng, engine_s, prec_s, device);
    if (rc) return rc;

    cb_error err = {0};
    cb_mesh mesh = {0}, cage = {0};
    cb_cage_report rep = {0};
    cb_weights w = {0};
    cb_quality q = {0};
    char *params = NULL, *report = NULL;
    char mesh_hash[72], cage_hash[72], side[4096];
    cb_read_options mro = *cli_read_model();
    mro.gltf_mesh = gltf_mesh;
    cb_result r = cb_mesh_read_file(a.pos[0], CB_FMT_AUTO, &mro, &mesh, &err);
    if (!r) r = cb_mesh_read_file(a.pos[1], CB_FMT_AUTO, cli_read_cage(), &cage, &err);
    if (!r) r = cb_sha256_file(a.pos[0], mesh_hash, &err);
    if (!r) r = cb_sha256_file(a.pos[1], cage_hash, &err);
    if (r) {
        rc = cli_report_error(&err, r);
        goto done;
    }
    cb_check_options copt = {.numbering = cb_format_from_path(a.pos[1])};
    r = cb_cage_check(&cage, &copt, &rep, &err);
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

    cb_run_options run = {0};
    run.engine = eng.opencl ? eng.cl : NULL;
    run.precision = eng.prec;
    /* An fp32 bind written as f32 never needs its weights as doubles. */
    run.storage = dtype;
    run.progress = cli_progress;
    run.chunk = env_chunk();
    cb_bind_reports reps = {0};
    cb_sparse_report srep = {0};
    bind_sink bs = {0};
    bs.path = sparse ? NULL : out;
    cli_cancel_on_signals();
    double t0 = cli_now();
    if (sparse)
        r = bind_sparse(&cage, &mesh, &mp, &run, &eng, engine_s, sparse_threshold, dtype, out,
                        &w, &q, &srep, &reps, &err);
    else
        r = bind_streamed(&cage, &mesh, &mp, &run, &eng, engine_s, dtype, &bs, &q, &reps, &err);
    cli_progress_end();
    double seconds = cli_now() - t0;
    if (!sparse) w = bs.shape;
    if (!r && out) {
        params = cb_method_params_json(&mp, CB_PARAMS_SIDECAR);
        if (!params) r = out_of_memory(&err);
        if (!r) {
            cb_binding_meta meta = {0};
            meta.method = method;
            meta.params_json = params;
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
            meta.sparse = sparse ? &srep : NULL;
            meta.precision = eng.prec == CB_PREC_FP64 ? "fp64" : "fp32";
            if (method == CB_METHOD_HARMONIC || method == CB_METHOD_IMVC)
                report = cb_bind_report_json(NULL, &reps, NULL);
            meta.report_json = report;
            cb_sidecar_path(out, side, sizeof side);
            r = cb_sidecar_write(side, &meta, &err);
        }
        if (sparse && r) {
            /* The weights were written, their sidecar not: deform refuses
             * weights without a matching sidecar, and an older sidecar
             * would describe other weights. Leave no such pair behind. */
            remove(out);
        } else if (!sparse) {
            /* The streamed weights take their name once their sidecar is
             * written; until then they are out.tmp, removed on failure. */
            cb_npy_writer *wr = bs.writer;
            bs.writer = NULL;
            if (!r) {
                r = cb_npy_writer_commit(wr, &err);
                if (r) remove(side);
            } else {
                cb_npy_writer_abort(wr);
            }
        }
    }
    cb_npy_writer_abort(bs.writer);
    if (r == CB_ERR_CANCELED && cli_interrupted()) {
        fprintf(stderr, "cagebind: bind interrupted; no weights written\n");
        rc = 128 + cli_interrupted();
        goto done;
    }
    if (r) {
        rc = cli_report_error(&err, r);
        goto done;
    }
    if (json) {
        rc = print_json_report(&q, &reps, sparse ? &srep : NULL);
    } else if (!quiet) {
        print_quality(&q, &w, eng.name, out, seconds);
        if (method == CB_METHOD_HARMONIC) print_harmonic(&reps.harmonic);
        if (method == CB_METHOD_IMVC) print_imvc(&reps.imvc);
        if (sparse)
            printf("  sparse                kept %zu entries, %.2f%% (|w| >= %g); the figures "
                   "above are those of the sparse weights\n",
                   srep.nnz, 100.0 * srep.kept_share, sparse_threshold);
    }
done:
    free(params);
    free(report);
    if (sparse) cb_weights_free(&w);
    cb_mesh_free(&mesh);
    cb_mesh_free(&cage);
    cli_engine_close(&eng);
    return rc;
}
