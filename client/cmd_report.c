/* cagebind report: one model, its cage, one deformed cage and several weight
 * files; each is read with its sidecar, checked against the model and the
 * cage, measured at rest (cb_quality_compute), applied on the CPU in fp64
 * and measured as `cagebind measure` does (thesis ch. 5, docs/REFERENCES.md).
 * report_html.c lays the figures out. */
#include "report.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>

static int has_ext(const char *path, const char *ext)
{
    size_t n = strlen(path), e = strlen(ext);
    return n >= e && strcasecmp(path + n - e, ext) == 0;
}

/* The deformed cage: a mesh with the cage's vertex count or a (C, 3) .npy. */
static int read_deformed(const char *path, size_t nv, double **out)
{
    cb_error err = {0};
    cb_result r;
    if (has_ext(path, ".npy")) {
        size_t shape[3] = {0, 0, 0};
        int ndim = 0;
        cb_dtype dt;
        r = cb_npy_read(path, out, shape, &ndim, &dt, &err);
        if (r) return cli_report_error(&err, r);
        if (ndim != 2 || shape[0] != nv || shape[1] != 3) {
            fprintf(stderr, "cagebind: %s: expected shape (%zu, 3) for the deformed cage\n",
                    path, nv);
            free(*out);
            *out = NULL;
            return 2;
        }
        return 0;
    }
    cb_mesh m = {0};
    r = cb_mesh_read_file(path, CB_FMT_AUTO, cli_read_model(), &m, &err);
    if (r) return cli_report_error(&err, r);
    if (m.nverts != nv) {
        fprintf(stderr, "cagebind: %s: deformed cage has %zu vertices, the cage has %zu\n",
                path, m.nverts, nv);
        cb_mesh_free(&m);
        return 2;
    }
    *out = m.verts;
    m.verts = NULL;
    cb_mesh_free(&m);
    return 0;
}

static double tri_area(const double *v, const uint32_t *t)
{
    const double *a = v + 3 * (size_t)t[0], *b = v + 3 * (size_t)t[1],
                 *c = v + 3 * (size_t)t[2];
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double n[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                   u[0] * w[1] - u[1] * w[0]};
    return 0.5 * sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
}

/* One weight file: read, checked, measured at rest, applied and measured.
 * Returns 0 or an exit code (message printed). */
static int run_one(report_run *run, const char *mesh_path, const cb_mesh *mesh,
                   const cb_measures *rest, const char *cage_path, const cb_mesh *cage,
                   const double *cage_def, int quiet)
{
    const char *path = run->path;
    char side[4096], mh[72], ch[72];
    cb_error err = {0};
    cb_result r = CB_OK;
    cb_mesh scage = {0}, dmesh = {0};
    cb_weights w = {0};
    cb_sparse_weights sw = {0};
    double *wdata = NULL;
    size_t shape[3] = {0, 0, 0}, npoints = 0, nphi = 0, npsi = 0;
    int ndim = 0, rc = 0;

    cb_sidecar_path(path, side, sizeof side);
    if (access(side, F_OK) != 0 && errno == ENOENT) {
        fprintf(stderr,
                "cagebind: %s: no sidecar %s: the weights need the JSON that describes them "
                "(cagebind bind -o writes it next to the weights)\n",
                path, side);
        return 2;
    }
    r = cb_sidecar_read(side, &run->method, &npoints, &nphi, &npsi, &scage, mh, ch, &err);
    if (r) goto fail;
    if (nphi != cage->nverts) {
        fprintf(stderr,
                "cagebind: %s: the weights were bound on a cage of %zu vertices (sidecar %s), "
                "but %s has %zu\n",
                path, nphi, side, cage_path, cage->nverts);
        rc = 2;
        goto done;
    }
    /* The sidecar embeds the cage the weights were computed on: the given
     * cage must be that one, or the report would compare other shapes. */
    double tol = 1e-9 * cb_mesh_diagonal(&scage);
    for (size_t i = 0; i < 3 * nphi; i++)
        if (!(fabs(scage.verts[i] - cage->verts[i]) <= tol)) {
            fprintf(stderr,
                    "cagebind: %s: the cage's vertex %zu is not where it was when the weights "
                    "were bound (sidecar %s)\n",
                    path, i / 3 + 1, side);
            rc = 2;
            goto done;
        }
    run->sparse = has_ext(path, ".npz");
    if (run->sparse) {
        if (npsi) {
            fprintf(stderr,
                    "cagebind: %s: sparse weights are affine only, but the sidecar %s says "
                    "%s\n",
                    path, side, cb_method_name(run->method));
            rc = 2;
            goto done;
        }
        r = cb_npz_read_csr(path, &sw, &run->dtype, &err);
        if (r) goto fail;
        sw.method = run->method;
        ndim = 2;
        shape[0] = sw.nrows;
        shape[1] = sw.ncols;
        run->nnz = sw.nnz;
    } else {
        r = cb_npy_read(path, &wdata, shape, &ndim, &run->dtype, &err);
        if (r) goto fail;
    }
    if (ndim != 2 || shape[0] != npoints || shape[1] != nphi + npsi) {
        fprintf(stderr,
                "cagebind: %s: weights of shape (%zu, %zu) do not match their sidecar %s (%zu "
                "points, %zu columns)\n",
                path, shape[0], ndim > 1 ? shape[1] : 0, side, npoints, nphi + npsi);
        rc = 2;
        goto done;
    }
    if (npoints != mesh->nverts) {
        fprintf(stderr,
                "cagebind: %s: the weights are for %zu points, but the mesh has %zu vertices\n",
                path, npoints, mesh->nverts);
        rc = 2;
        goto done;
    }
    char file_hash[72];
    if (!quiet && mh[0] && cb_sha256_file(mesh_path, file_hash, NULL) == CB_OK &&
        strcmp(file_hash, mh) != 0)
        fprintf(stderr,
                "cagebind: warning: %s: %s is not the file the weights were bound on (vertex "
                "count matches)\n",
                path, mesh_path);
    run->ncols = nphi + npsi;
    run->pts = malloc(3 * mesh->nverts * sizeof *run->pts + 1);
    run->tri_ratio = malloc(mesh->ntris * sizeof *run->tri_ratio + 1);
    if (!run->pts || !run->tri_ratio) {
        r = CB_ERR_NOMEM;
        goto fail;
    }
    cb_deform_options dopt = {0};
    if (run->sparse) {
        r = cb_quality_compute_sparse(&sw, &scage, mesh->verts, mesh->nverts, &run->q, &err);
        if (!r)
            r = cb_deform_sparse(&sw, &scage, cage_def, 1, mesh->verts, &dopt, run->pts, &err);
    } else {
        w.method = run->method;
        w.npoints = npoints;
        w.nphi = nphi;
        w.npsi = npsi;
        w.ncols = nphi + npsi;
        w.w = wdata;
        wdata = NULL;
        r = cb_quality_compute(&w, &scage, mesh->verts, mesh->nverts, &run->q, &err);
        if (!r) r = cb_deform(&w, &scage, cage_def, 1, mesh->verts, &dopt, run->pts, &err);
    }
    if (r) goto fail;
    dmesh.nverts = mesh->nverts;
    dmesh.verts = run->pts;
    dmesh.ntris = mesh->ntris;
    dmesh.tris = mesh->tris;
    r = cb_measure(&dmesh, &run->m, &err);
    if (r) goto fail;
    cli_measure_stats_of(&run->m, &run->st);
    cli_measure_compare(mesh, rest, &dmesh, &run->m, &run->ch);
    for (size_t t = 0; t < mesh->ntris; t++) {
        double a0 = tri_area(mesh->verts, mesh->tris + 3 * t);
        run->tri_ratio[t] = a0 > 0 ? tri_area(run->pts, mesh->tris + 3 * t) / a0 : NAN;
    }
    goto done;
fail:
    rc = cli_report_error(&err, r);
done:
    free(wdata);
    cb_weights_free(&w);
    cb_sparse_weights_free(&sw);
    cb_mesh_free(&scage);
    return rc;
}

/* --weights may be given several times: taken out of argv before the other
 * options are parsed. */
static int take_weights(int argc, char **argv, char **rest, int *nrest, const char **paths,
                        size_t *npaths)
{
    *nrest = 0;
    *npaths = 0;
    for (int i = 0; i < argc; i++) {
        const char *v = NULL;
        if (strcmp(argv[i], "--") == 0) {
            while (i < argc) rest[(*nrest)++] = argv[i++];
            break;
        }
        if (strcmp(argv[i], "--weights") == 0 || strcmp(argv[i], "-w") == 0) {
            if (i + 1 >= argc) return cli_usage_error("option --weights needs a value");
            v = argv[++i];
        } else if (strncmp(argv[i], "--weights=", 10) == 0) {
            v = argv[i] + 10;
        } else {
            rest[(*nrest)++] = argv[i];
            continue;
        }
        if (*npaths == REPORT_MAX_RUNS)
            return cli_usage_error("report compares at most %d weight files", REPORT_MAX_RUNS);
        paths[(*npaths)++] = v;
    }
    return 0;
}

int cmd_report(int argc, char **argv)
{
    const char *out = NULL, *cage_path = NULL, *def_path = NULL;
    const char *wpaths[REPORT_MAX_RUNS];
    size_t nw = 0;
    int quiet = 0, nrest = 0;
    char **rest = malloc(((size_t)argc + 1) * sizeof *rest);
    if (!rest) return cli_report_error(NULL, CB_ERR_NOMEM);
    int rc = take_weights(argc, argv, rest, &nrest, wpaths, &nw);
    cli_opt opts[] = {
        {"--output", "-o", 1, &out, NULL},
        {"--cage", NULL, 1, &cage_path, NULL},
        {"--deformed", NULL, 1, &def_path, NULL},
        {"--quiet", "-q", 0, NULL, &quiet},
        {NULL, NULL, 0, NULL, NULL},
    };
    cli_args a;
    if (!rc) rc = cli_parse(nrest, rest, opts, &a);
    free(rest);
    if (rc) return rc;
    if (a.npos != 1) return cli_usage_error("report needs one MESH");
    if (!cage_path) return cli_usage_error("report needs --cage CAGE");
    if (!def_path) return cli_usage_error("report needs --deformed DEFORMED_CAGE");
    if (!nw) return cli_usage_error("report needs at least one --weights W.{npy,npz}");
    if (!out) return cli_usage_error("report needs -o REPORT.html");

    cb_error err = {0};
    cb_result r;
    cb_mesh mesh = {0}, cage = {0};
    cb_measures rest_m = {0};
    double *cage_def = NULL;
    report_run runs[REPORT_MAX_RUNS];
    memset(runs, 0, sizeof runs);
    char *tmp = NULL;
    FILE *f = NULL;

    r = cb_mesh_read_file(a.pos[0], CB_FMT_AUTO, cli_read_model(), &mesh, &err);
    if (!r) r = cb_mesh_read_file(cage_path, CB_FMT_AUTO, cli_read_cage(), &cage, &err);
    if (!r) r = cb_measure(&mesh, &rest_m, &err);
    if (r) goto fail;
    rc = read_deformed(def_path, cage.nverts, &cage_def);
    for (size_t k = 0; !rc && k < nw; k++) {
        runs[k].path = wpaths[k];
        rc = run_one(&runs[k], a.pos[0], &mesh, &rest_m, cage_path, &cage, cage_def, quiet);
    }
    if (rc) goto done;

    report rep = {a.pos[0], cage_path, def_path,
                  &mesh,    &rest_m,   {0, 0},
                  &cage,    cage_def,  cb_mesh_diagonal(&mesh),
                  nw,       runs};
    cli_measure_stats_of(&rest_m, &rep.rest_st);
    size_t n = strlen(out) + 5;
    tmp = malloc(n);
    if (!tmp) {
        r = CB_ERR_NOMEM;
        goto fail;
    }
    snprintf(tmp, n, "%s.tmp", out);
    f = fopen(tmp, "w");
    if (!f) {
        fprintf(stderr, "cagebind: %s: cannot write: %s\n", out, strerror(errno));
        rc = 2;
        goto done;
    }
    r = report_write_html(f, &rep);
    int bad = fclose(f) != 0;
    f = NULL;
    if (r == CB_OK && (bad || rename(tmp, out) != 0)) r = CB_ERR_IO;
    if (r) {
        remove(tmp);
        if (r == CB_ERR_IO) {
            fprintf(stderr, "cagebind: %s: cannot write: %s\n", out, strerror(errno));
            rc = 2;
            goto done;
        }
        goto fail;
    }
    if (!quiet)
        printf("report of %zu weight file%s on %zu vertices -> %s\n", nw, nw == 1 ? "" : "s",
               mesh.nverts, out);
    goto done;
fail:
    rc = cli_report_error(&err, r);
done:
    for (size_t k = 0; k < REPORT_MAX_RUNS; k++) {
        free(runs[k].pts);
        free(runs[k].tri_ratio);
        cb_measures_free(&runs[k].m);
    }
    free(tmp);
    free(cage_def);
    cb_measures_free(&rest_m);
    cb_mesh_free(&mesh);
    cb_mesh_free(&cage);
    return rc;
}
